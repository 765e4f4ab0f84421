//! Rules of the scene validator that a bad value of one key does not reach (found unchecked by
//! mutation testing, docs/testing.md): the overlap check's verdict and its message, the
//! sleeper's extent on both sides of the box, the walls' placement, the warning on a depth of
//! sensitivity too large for the bodies, and the step a fill shares with its scene.

use ballast_geom::{Pose, Vec2};
use ballast_scene::scene::{Scene, parse_scene};

/// The stone every scene here is made of.
const STONE: &str = r#"
[[material]]
name = "stone"
density = 2700
thickness = 0.05
normal_stiffness = 1e7
restitution = 0.5
friction = 0.6
"#;

fn parsed(text: &str) -> Result<Scene, String> {
    parse_scene(text, "scene.toml").map_err(|e| e.to_string())
}

/// A one-second scene of stone: `simulation` lines added to its section, then `rest`.
fn scene(simulation: &str, rest: &str) -> String {
    format!("[simulation]\nduration = 1.0\n{simulation}\n{STONE}\n{rest}")
}

fn with_bodies(bodies: &str) -> String {
    scene("", bodies)
}

#[test]
fn bodies_whose_boxes_overlap_but_which_are_apart_are_accepted() {
    // Two right triangles facing each other across a 10 mm diagonal gap: their square hulls
    // overlap on a large square, their edges do not cross and no vertex is near the other.
    let scene = with_bodies(
        r#"
[[body]]
vertices = [[0.0, 0.0], [0.2, 0.0], [0.0, 0.2]]

[[body]]
vertices = [[0.21, 0.01], [0.21, 0.21], [0.01, 0.21]]
"#,
    );
    parsed(&scene).expect("two bodies apart are a valid scene");
}

#[test]
fn bars_crossing_shallower_than_the_depth_are_refused_as_crossing_not_as_deep() {
    // A plus sign of 2 mm bars: no vertex of one is inside the other, and no point of either
    // boundary is more than 1 mm inside the other, less than d = 5 mm.
    let scene = with_depth_of(
        0.005,
        &with_bodies(
            r#"
[[body]]
vertices = [[-0.5, -0.001], [0.5, -0.001], [0.5, 0.001], [-0.5, 0.001]]

[[body]]
vertices = [[-0.001, -0.5], [0.001, -0.5], [0.001, 0.5], [-0.001, 0.5]]
"#,
        ),
    );
    let message = parsed(&scene).expect_err("crossing bars");
    assert!(
        message.contains("key `body[1].vertices`")
            && message.contains("body 1 starts crossing body 0 with no vertex inside the other"),
        "{message}"
    );
}

fn with_sleeper_at(x: f64) -> String {
    format!(
        r#"[simulation]
duration = 1.0
{STONE}
[container]
width = 0.5
height = 0.5

[fill]
count = 50
grading = {{ sieves_mm = [30, 40, 50], passing_percent = [0, 50, 100] }}

[[sleeper]]
width = 0.25
height = 0.15
x = {x}
load = 5000.0
"#
    )
}

#[test]
fn a_sleeper_must_fit_the_box_on_both_sides() {
    parsed(&with_sleeper_at(0.25)).expect("a centred sleeper fits");
    let message = parsed(&with_sleeper_at(0.1)).expect_err("sticks out on the left");
    assert!(
        message.contains("key `sleeper[0].x`")
            && message
                .contains("the sleeper spans x = -0.025 to 0.225 m, outside the box interior 0 to 0.5 m"),
        "{message}"
    );
    let message = parsed(&with_sleeper_at(0.4)).expect_err("sticks out on the right");
    assert!(message.contains("key `sleeper[0].x`"), "{message}");
}

#[test]
fn the_walls_enclose_the_interior_from_the_floor_to_the_top() {
    let scene = parsed(&format!(
        "[simulation]\nduration = 1.0\n{STONE}\n[container]\nwidth = 0.6\nheight = 0.4\nwall_thickness = 0.03\n"
    ))
    .unwrap();
    let container = scene.container.expect("a container");
    let bounds: Vec<_> = container
        .walls
        .iter()
        .map(|w| (w.name, w.shape.aabb(&Pose::new(w.position, 0.0))))
        .collect();
    let close = |a: Vec2, b: Vec2| (a - b).length() < 1e-12;
    let expected = [
        ("floor", Vec2::new(0.0, -0.03), Vec2::new(0.6, 0.0)),
        ("left", Vec2::new(-0.03, -0.03), Vec2::new(0.0, 0.4)),
        ("right", Vec2::new(0.6, -0.03), Vec2::new(0.63, 0.4)),
    ];
    assert_eq!(bounds.len(), expected.len());
    for ((name, aabb), (want, min, max)) in bounds.iter().zip(expected) {
        assert_eq!(*name, want);
        assert!(
            close(aabb.min, min) && close(aabb.max, max),
            "{name} wall spans {:?} to {:?}, expected {min:?} to {max:?}",
            aabb.min,
            aabb.max
        );
    }
}

/// `scene` with the stone's depth of sensitivity given.
fn with_depth_of(depth: f64, scene: &str) -> String {
    scene.replacen(
        "friction = 0.6",
        &format!("friction = 0.6\nsensitivity_depth = {depth}"),
        1,
    )
}

fn with_depth(depth: f64) -> String {
    with_depth_of(
        depth,
        &with_bodies("[[body]]\nvertices = [[0.0, 0.0], [0.1, 0.0], [0.1, 0.1], [0.0, 0.1]]\n"),
    )
}

#[test]
fn a_depth_of_sensitivity_over_a_quarter_of_the_smallest_body_is_warned_about() {
    let warned =
        |depth: f64| {
            parsed(&with_depth(depth)).unwrap().warnings.iter().any(|w| {
                w.contains("key `material[0].sensitivity_depth`") && w.contains("more than a quarter")
            })
        };
    assert!(warned(0.03), "0.03 m on a 0.1 m body");
    assert!(!warned(0.02), "0.02 m on a 0.1 m body");
}

#[test]
fn an_explicit_fill_shares_the_scenes_automatic_step_even_where_the_vibration_limits_it() {
    // Soft contacts: the vibration's 20 steps per period (1.1 ms at 45 Hz) are shorter than
    // 0.5 h_crit, so the scene's automatic step is the vibration's, and the fill, with the same
    // method, takes it as it is.
    let vibrated = filled_box(
        "",
        "count = 50",
        "[container.vibration]\nmode = \"vertical\"\namplitude = 0.007\nfrequency = 45.0\n",
    );
    let scene = parsed(&vibrated.replace("normal_stiffness = 1e7", "normal_stiffness = 1e2")).unwrap();
    let fill = scene.fill.as_ref().unwrap();
    assert!(
        (scene.simulation.dt - 1.0 / (45.0 * 20.0)).abs() < 1e-15,
        "the vibration limits the step: {}",
        scene.simulation.dt
    );
    assert_eq!((fill.dt, fill.dt_is_auto), (scene.simulation.dt, true));
}

/// A box of stones: `simulation` and `fill` lines added to their sections, `extra` at the end.
fn filled_box(simulation: &str, fill: &str, extra: &str) -> String {
    let rest = format!(
        "[container]\nwidth = 0.5\nheight = 0.5\n\n[fill]\n\
         grading = {{ sieves_mm = [30, 40, 50], passing_percent = [0, 50, 100] }}\n{fill}\n{extra}\n"
    );
    scene(simulation, &rest)
}

#[test]
fn integer_and_exact_limits_are_inclusive() {
    // The deepest allowed subdivision, and one more.
    let halvings = |n: u32| parsed(&filled_box(&format!("max_halvings = {n}"), "count = 10", ""));
    halvings(ballast_scene::scene::MAX_HALVINGS).expect("the largest allowed max_halvings");
    let message = halvings(ballast_scene::scene::MAX_HALVINGS + 1).expect_err("one more");
    assert!(message.contains("key `simulation.max_halvings`"), "{message}");
    // A grading of two sieves, the fewest there can be.
    let two_sieves = filled_box("", "count = 10", "").replace(
        "grading = { sieves_mm = [30, 40, 50], passing_percent = [0, 50, 100] }",
        "grading = { sieves_mm = [30, 50], passing_percent = [0, 100] }",
    );
    parsed(&two_sieves).expect("a grading of two sieves");
    // A bed as high as the box.
    parsed(&filled_box("", "height = 0.5", "")).expect("a bed as high as the box");
    let message = parsed(&filled_box("", "height = 0.51", "")).expect_err("above the box");
    assert!(message.contains("key `fill.height`"), "{message}");
}

#[test]
fn the_fill_stones_can_be_tracked_up_to_the_last() {
    // Ids: the walls are not bodies; the two `[[body]]`s are 0 and 1, the 10 fill stones 2 to 11.
    let bodies = r#"
[[body]]
vertices = [[0.1, 0.4], [0.15, 0.4], [0.15, 0.45], [0.1, 0.45]]

[[body]]
vertices = [[0.3, 0.4], [0.35, 0.4], [0.35, 0.45], [0.3, 0.45]]
"#;
    let track = |id: u32| {
        parsed(&filled_box(
            "",
            "count = 10",
            &format!("{bodies}\n[output]\ntrack = [{id}]"),
        ))
    };
    track(11).expect("the last fill stone");
    let message = track(12).expect_err("past the last stone");
    assert!(message.contains("key `output.track"), "{message}");
}

#[test]
fn a_fill_sharing_a_given_park_step_warns_about_it_once() {
    // A given Park step far beyond the stiffest contact's resolution: one warning, from the
    // scene's own check; the fill, with the same method and inertia, adds none.
    let scene = parsed(&filled_box("integrator = \"park\"\ndt = 1e-3", "count = 10", "")).unwrap();
    let unresolved = scene
        .warnings
        .iter()
        .filter(|w| w.contains("key `simulation.dt`: dt * omega"))
        .count();
    assert_eq!(unresolved, 1, "{:?}", scene.warnings);
}

#[test]
fn sleepers_may_touch_each_other_and_the_walls() {
    let sleepers = |positions: &[f64]| {
        let mut text = with_sleeper_at(positions[0]);
        for x in &positions[1..] {
            text.push_str(&format!(
                "\n[[sleeper]]\nwidth = 0.25\nheight = 0.15\nx = {x}\nload = 5000.0\n"
            ));
        }
        parsed(&text)
    };
    // Flush with both walls and with each other (0.25 m sleepers in a 0.5 m box).
    sleepers(&[0.125, 0.375]).expect("two sleepers side by side, flush with the walls");
    let message = sleepers(&[0.125, 0.3]).expect_err("overlapping sleepers");
    assert!(message.contains("overlaps sleeper[0]"), "{message}");
}

#[test]
fn a_sample_interval_shorter_than_the_step_is_warned_about() {
    let warned = |every: f64| {
        parsed(&filled_box(
            "dt = 1e-5",
            "count = 10",
            &format!("[output]\nevery = {every}"),
        ))
        .unwrap()
        .warnings
        .iter()
        .any(|w| w.contains("key `output.every`") && w.contains("every step is a sample"))
    };
    assert!(warned(1e-6));
    assert!(!warned(1e-3));
}

#[test]
fn a_grading_without_its_zero_sieve_is_told_the_next_smaller_standard_sieve() {
    let scene = filled_box("", "count = 10", "").replace(
        "grading = { sieves_mm = [30, 40, 50], passing_percent = [0, 50, 100] }",
        "grading = { sieves_mm = [31.5, 40, 50], passing_percent = [3, 50, 100] }",
    );
    let message = parsed(&scene).expect_err("3 % through the smallest sieve");
    assert!(
        message.contains("sieves_mm = [22.4, 31.5, 40, 50], passing_percent = [0, 3, 50, 100]"),
        "{message}"
    );
}

#[test]
fn stones_may_have_one_elongation() {
    let shape = |elongation: &str| {
        parsed(&filled_box(
            "",
            &format!("count = 10\nshape = {{ elongation = {elongation} }}"),
            "",
        ))
    };
    let scene = shape("[1.5, 1.5]").expect("a single elongation");
    let fill = scene.fill.unwrap();
    assert_eq!((fill.shape.min_elongation, fill.shape.max_elongation), (1.5, 1.5));
    let message = shape("[1.6, 1.5]").expect_err("min above max");
    assert!(message.contains("min = 1.6 > max = 1.5"), "{message}");
}

#[test]
fn a_body_without_any_material_defined_is_told_to_add_one() {
    let scene = r#"
[simulation]
duration = 1.0

[[body]]
vertices = [[0.0, 0.0], [0.1, 0.0], [0.1, 0.1], [0.0, 0.1]]
"#;
    let message = parsed(scene).expect_err("no material");
    assert!(message.contains("no [[material]] is defined"), "{message}");
}

#[test]
fn a_fill_with_another_jacobian_takes_its_own_step() {
    // The scene's given Park step with the block Jacobian; the fill's full Jacobian is another
    // method, so the fill's step is its own automatic one, not the scene's dt.
    let scene = parsed(&filled_box(
        "integrator = \"park\"\njacobian = \"block\"\ndt = 1e-4",
        "count = 10\njacobian = \"full\"",
        "",
    ))
    .unwrap();
    let fill = scene.fill.as_ref().unwrap();
    assert!(
        fill.dt_is_auto && fill.dt != 1e-4,
        "fill step {} (auto: {})",
        fill.dt,
        fill.dt_is_auto
    );
    // The same Jacobian shares the scene's step.
    let scene = parsed(&filled_box(
        "integrator = \"park\"\njacobian = \"block\"\ndt = 1e-4",
        "count = 10\njacobian = \"block\"",
        "",
    ))
    .unwrap();
    let fill = scene.fill.as_ref().unwrap();
    assert_eq!((fill.dt, fill.dt_is_auto), (1e-4, false));
}

#[test]
fn a_sleeper_has_the_mass_and_moment_of_inertia_of_its_rectangle() {
    let scene = parsed(&with_sleeper_at(0.25)).unwrap();
    let sleeper = &scene.sleepers[0];
    let (w, h) = (0.25, 0.15);
    let mass = 2700.0 * 0.05 * w * h;
    assert!((sleeper.mass - mass).abs() < 1e-9 * mass, "{}", sleeper.mass);
    let inertia = mass * (w * w + h * h) / 12.0;
    assert!(
        (sleeper.inertia - inertia).abs() < 1e-9 * inertia,
        "{}",
        sleeper.inertia
    );
}

#[test]
fn triangles_are_allowed_as_convex_stones() {
    let scene = parsed(&filled_box("", "count = 10\nshape = { vertices = [3, 5] }", "")).unwrap();
    assert_eq!(scene.fill.unwrap().shape.min_vertices, 3);
}

#[test]
fn a_sample_interval_equal_to_the_step_is_not_warned_about() {
    let scene = parsed(&filled_box("dt = 1e-5", "count = 10", "[output]\nevery = 1e-5")).unwrap();
    assert!(
        !scene.warnings.iter().any(|w| w.contains("key `output.every`")),
        "{:?}",
        scene.warnings
    );
}

#[test]
fn a_vibration_phase_is_warned_about_only_where_it_is_unused() {
    let warned = |mode: &str| {
        let extra = format!(
            "[container.vibration]\nmode = \"{mode}\"\namplitude = 0.007\nfrequency = 45.0\nphase = 0.5\n"
        );
        parsed(&filled_box("", "count = 10", &extra))
            .unwrap()
            .warnings
            .iter()
            .any(|w| w.contains("`phase` is only used by mode = \"combined\""))
    };
    assert!(warned("vertical"));
    assert!(!warned("combined"));
}

#[test]
fn a_grading_may_pass_the_same_share_at_two_sieves() {
    // No stone between 40 and 45 mm: a plateau of the curve.
    let scene = filled_box("", "count = 10", "").replace(
        "grading = { sieves_mm = [30, 40, 50], passing_percent = [0, 50, 100] }",
        "grading = { sieves_mm = [30, 40, 45, 50], passing_percent = [0, 50, 50, 100] }",
    );
    parsed(&scene).expect("a plateau");
}

#[test]
fn a_free_body_sunk_into_a_fixed_one_listed_after_it_is_refused() {
    let scene = with_bodies(
        r#"
[[body]]
vertices = [[0.0, 0.08], [0.1, 0.08], [0.1, 0.18], [0.0, 0.18]]

[[body]]
vertices = [[0.05, 0.0], [1.0, 0.0], [1.0, 0.1], [0.05, 0.1]]
fixed = true
"#,
    );
    // The free body 0 reaches 20 mm into the fixed body 1, more than d = 0.1 of 0.1 m; its box
    // starts left of the fixed one's, so the overlap sweep meets it first.
    let message = parsed(&scene).expect_err("sunk 20 mm");
    assert!(message.contains("body 0 starts overlapping body 1"), "{message}");
}

#[test]
fn a_depth_of_exactly_a_quarter_of_the_wall_is_not_warned_about() {
    // The walls, 40 mm thick, are the smallest bodies of the stone; 10 mm is a quarter of them.
    let warned = |depth: f64| {
        parsed(&with_depth_of(
            depth,
            &scene(
                "",
                "[container]\nwidth = 0.5\nheight = 0.5\nwall_thickness = 0.04\n",
            ),
        ))
        .unwrap()
        .warnings
        .iter()
        .any(|w| w.contains("more than a quarter"))
    };
    assert!(!warned(0.01));
    assert!(warned(0.0101));
}

#[test]
fn a_body_placed_exactly_the_depth_deep_is_accepted() {
    // A free square whose bottom is 10 mm (= d) inside a fixed slab, and one 11 mm inside.
    let sunk = |bottom: f64| {
        with_depth_of(
            0.01,
            &with_bodies(&format!(
                "[[body]]\nvertices = [[-0.5, 0.0], [0.5, 0.0], [0.5, 0.1], [-0.5, 0.1]]\nfixed = true\n\n\
                 [[body]]\nvertices = [[0.0, {bottom}], [0.1, {bottom}], [0.1, {top}], [0.0, {top}]]\n",
                top = bottom + 0.1
            )),
        )
    };
    parsed(&sunk(0.09)).expect("exactly d deep");
    let message = parsed(&sunk(0.089)).expect_err("deeper than d");
    assert!(
        message.contains("body 1 starts overlapping body 0 deeper"),
        "{message}"
    );
}
