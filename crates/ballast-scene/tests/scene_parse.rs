//! Scene files: the bad-scene corpus (`tests/bad-scenes`, one defect per file, expected message
//! fragments in `expected.txt`) and a few good scenes with their resolved defaults.

use std::path::{Path, PathBuf};

use ballast_contact::NormalDamping;
use ballast_contact::material::damping_ratio_for_restitution;
use ballast_scene::scene::{
    self, ColorBy, Drive, ErrorKind, FillMethod, FillTarget, Integrator, Jacobian, Motion, Scene, SceneError,
    SleeperDrive, VibrationMode, explicit_stability_limit, parse_scene, stiffest_contact,
};

fn corpus_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/bad-scenes")
}

/// `(file name, fragment)` pairs of `expected.txt`.
fn expectations() -> Vec<(String, String)> {
    let text = std::fs::read_to_string(corpus_dir().join("expected.txt")).unwrap();
    text.lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| {
            let (file, fragment) = l
                .split_once('\t')
                .unwrap_or_else(|| panic!("expected.txt line without a TAB: {l:?}"));
            (file.to_owned(), fragment.to_owned())
        })
        .collect()
}

fn parse(text: &str) -> Scene {
    match parse_scene(text, "inline.toml") {
        Ok(scene) => scene,
        Err(e) => panic!("scene should parse: {e}"),
    }
}

fn parse_err(text: &str) -> SceneError {
    match parse_scene(text, "inline.toml") {
        Ok(_) => panic!("scene should not parse:\n{text}"),
        Err(e) => e,
    }
}

#[test]
fn every_bad_scene_fails_with_its_expected_one_line_message() {
    let expected = expectations();
    assert!(expected.len() >= 35, "corpus too small: {}", expected.len());
    let mut failures = Vec::new();
    for (file, fragment) in &expected {
        let path = corpus_dir().join(file);
        let shown = format!("tests/bad-scenes/{file}");
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{shown}: {e}"));
        match parse_scene(&text, &shown) {
            Ok(_) => failures.push(format!("{file}: parsed without error")),
            Err(e) => {
                let line = e.to_string();
                if !line.contains(fragment.as_str()) {
                    failures.push(format!("{file}: `{line}` lacks `{fragment}`"));
                }
                if line.contains('\n') {
                    failures.push(format!("{file}: message is not one line: {line:?}"));
                }
                if !line.starts_with(&format!("{shown}:")) {
                    failures.push(format!("{file}: message does not start with the file: {line}"));
                }
                if e.kind().is_none() {
                    failures.push(format!("{file}: no error kind"));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn corpus_and_expectations_list_the_same_files() {
    let mut listed: Vec<String> = expectations().into_iter().map(|(f, _)| f).collect();
    listed.sort();
    let before = listed.len();
    listed.dedup();
    assert_eq!(before, listed.len(), "a file is listed twice in expected.txt");
    let mut present: Vec<String> = std::fs::read_dir(corpus_dir())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".toml"))
        .collect();
    present.sort();
    assert_eq!(listed, present);
}

#[test]
fn load_scene_reads_files_and_reports_missing_ones() {
    let path = corpus_dir().join("negative-density.toml");
    let e = scene::load_scene(&path).unwrap_err();
    assert_eq!(e.kind(), Some(ErrorKind::InvalidValue));
    assert_eq!(e.key(), Some("material[0].density"));
    assert!(e.to_string().starts_with(&path.display().to_string()));

    let missing = corpus_dir().join("no-such-scene.toml");
    let e = scene::load_scene(&missing).unwrap_err();
    assert!(matches!(e, SceneError::Read { .. }));
    assert!(e.to_string().contains("no-such-scene.toml: cannot read"));
}

#[test]
fn positions_point_at_the_offending_value_or_key() {
    let text = "[simulation]\nduration = 1.0\n\n[[material]]\nname = \"a\"\ndensity =   -5\n\
                normal_stiffness = 1e6\nfriction = 0.5\n";
    let e = parse_err(text);
    assert_eq!(e.position(), Some(scene::Position { line: 6, column: 13 }));
    assert_eq!(
        e.to_string(),
        "inline.toml:6:13: key `material[0].density`: must be positive, got -5"
    );

    // Unknown keys point at the key itself.
    let e = parse_err("[simulation]\nduration = 1.0\n  dtt = 0.1\n");
    assert_eq!(e.kind(), Some(ErrorKind::UnknownKey));
    assert_eq!(
        e.to_string(),
        "inline.toml:3:3: key `simulation.dtt`: unknown key `dtt`; did you mean `dt`?"
    );

    // A missing key points at its table's header.
    let e = parse_err("description = \"x\"\n[simulation]\nseed = 3\n");
    assert_eq!(e.kind(), Some(ErrorKind::MissingKey));
    assert_eq!(e.position().map(|p| p.line), Some(2));
    assert_eq!(e.key(), Some("simulation.duration"));
}

#[test]
fn a_minimal_scene_gets_every_default() {
    let scene = parse("[simulation]\nduration = 2.0\n");
    let sim = &scene.simulation;
    assert_eq!(sim.duration, 2.0);
    assert!(sim.dt_is_auto);
    // No body, hence no contact: the step only follows the duration.
    assert_eq!(sim.dt, 2.0 / scene::AUTO_STEPS_WITHOUT_CONTACT);
    assert_eq!(sim.integrator, Integrator::Park);
    assert_eq!(sim.jacobian, Jacobian::Block);
    assert_eq!(sim.gravity.to_array(), [0.0, -9.81]);
    assert_eq!((sim.seed, sim.threads), (0, 0));
    assert_eq!(sim.newton_tolerance, 1e-3);
    assert_eq!(sim.newton_increment_tolerance, 1e-9);
    assert_eq!(sim.max_newton_iterations, 50);
    let out = &scene.output;
    assert_eq!(out.every, 0.02);
    assert!(!out.frames && !out.vtk && !out.gif);
    assert_eq!(out.color, ColorBy::Velocity);
    assert!(out.track.is_empty());
    assert!(scene.materials.is_empty() && scene.bodies.is_empty() && scene.sleepers.is_empty());
    assert!(scene.container.is_none() && scene.fill.is_none());
    assert!(stiffest_contact(&scene).is_none());
    assert_eq!(explicit_stability_limit(&scene), f64::INFINITY);
}

const FULL: &str = r#"
description = "vibrocompaction of a small box"

[simulation]
duration = 0.5
seed = 7
gravity = [0.0, -9.8]

[output]
track = [0, 3, 10]
frames = true

[[material]]
name = "stone"
density = 2700
thickness = 0.05
normal_stiffness = 1e7
normal_damping = 0.0
friction = 0.6

[[material]]
name = "steel"
density = 7800
thickness = 0.05
normal_stiffness = 1e7
normal_damping = 0.0
friction = 0.4
sensitivity_depth = 0.004

[container]
width = 0.6
height = 0.5
material = "steel"
wall_thickness = 0.05

[container.vibration]
mode = "combined"
amplitude = 0.007
frequency = 45
start = 0.1
ramp = 0.05

# A heavy steel block resting left of the centre, just touching nothing.
[[body]]
vertices = [[0.10, 0.30], [0.20, 0.30], [0.20, 0.40], [0.10, 0.40]]
material = "steel"
velocity = [0.5, 0.0]

[[body]]
vertices = [[0.30, 0.30], [0.40, 0.30], [0.40, 0.35]]
material = "steel"
fixed = true

[[body]]
vertices = [[0.45, 0.30], [0.55, 0.30], [0.55, 0.40], [0.45, 0.40]]
material = "steel"
motion = { velocity = [0.0, -0.1], angular_velocity = 0.5 }

[[sleeper]]
width = 0.2
height = 0.1
x = 0.3
material = "steel"
load = 2000.0

[fill]
method = "lattice"
count = 40
material = "stone"
grading = { sieves_mm = [30, 40, 50], passing_percent = [0, 40, 100] }
shape = { vertices = [6, 8] }
"#;

#[test]
fn a_full_scene_resolves_names_ids_masses_and_defaults() {
    let scene = parse(FULL);
    assert_eq!(
        scene.description.as_deref(),
        Some("vibrocompaction of a small box")
    );
    assert_eq!(scene.simulation.seed, 7);
    assert_eq!(scene.simulation.gravity.to_array(), [0.0, -9.8]);

    let stone = &scene.materials[0];
    let steel = &scene.materials[1];
    assert_eq!(stone.tangential_stiffness, 0.5 * stone.normal_stiffness);
    assert_eq!(stone.tangential_damping, 0.0);
    assert_eq!(stone.normal_damping, NormalDamping::Coefficient(0.0));
    assert_eq!(steel.normal_damping, NormalDamping::Coefficient(0.0));
    // Default depth: a tenth of the smallest stone (the smallest sieve).
    assert!((stone.sensitivity_depth - 0.003).abs() < 1e-15);
    assert_eq!(steel.sensitivity_depth, 0.004);

    let container = scene.container.as_ref().unwrap();
    assert_eq!(container.material, 1);
    assert_eq!(container.walls.len(), 3);
    let floor = &container.walls[0];
    assert_eq!(floor.position.to_array(), [0.3, -0.025]);
    assert!((floor.shape.area() - 0.6 * 0.05).abs() < 1e-12);
    let vibration = container.vibration.unwrap();
    assert_eq!(vibration.mode, VibrationMode::Combined);
    assert_eq!(vibration.phase, std::f64::consts::FRAC_PI_2);
    assert_eq!(vibration.stop, 0.5);

    assert_eq!(scene.bodies.len(), 3);
    let block = &scene.bodies[0];
    assert_eq!(block.id, 0);
    assert!((block.position - ballast_geom::Vec2::new(0.15, 0.35)).length() < 1e-12);
    assert!((block.mass - 7800.0 * 0.05 * 0.01).abs() < 1e-9);
    // I = m (a^2 + b^2) / 12 for a square of side a = b = 0.1.
    assert!((block.inertia - block.mass * 0.02 / 12.0).abs() < 1e-12);
    assert_eq!(block.velocity.to_array(), [0.5, 0.0]);
    assert_eq!(
        block.drive,
        Drive::Free {
            force: ballast_geom::Vec2::ZERO
        }
    );
    assert_eq!(scene.bodies[1].drive, Drive::Fixed);
    match scene.bodies[2].drive {
        Drive::Prescribed(Motion::Constant {
            velocity,
            angular_velocity,
        }) => {
            assert_eq!(velocity.to_array(), [0.0, -0.1]);
            assert_eq!(angular_velocity, 0.5);
        }
        other => panic!("unexpected drive {other:?}"),
    }
    assert_eq!(scene.bodies[2].velocity.to_array(), [0.0, -0.1]);

    let sleeper = &scene.sleepers[0];
    assert_eq!(sleeper.id, 3);
    assert_eq!(
        sleeper.drive,
        SleeperDrive::Free {
            load: 2000.0,
            load_cycle: None,
            exciter: None
        }
    );
    assert!((sleeper.mass - 7800.0 * 0.05 * 0.02).abs() < 1e-9);
    assert_eq!(scene.first_stone_id(), 4);
    assert_eq!(scene.known_body_count(), Some(44));

    let fill = scene.fill.as_ref().unwrap();
    assert_eq!(fill.method, FillMethod::Lattice);
    assert_eq!(fill.target, FillTarget::Count(40));
    assert_eq!(fill.material, 0);
    assert_eq!(fill.grading.sieves, vec![0.03, 0.04, 0.05]);
    assert_eq!(fill.grading.passing, vec![0.0, 0.4, 1.0]);
    // Mass-weighted mean: 0.4 * 35 mm + 0.6 * 45 mm.
    assert!((fill.grading.mean_size() - 0.041).abs() < 1e-12);
    assert_eq!((fill.shape.min_vertices, fill.shape.max_vertices), (6, 8));
    assert_eq!(fill.shape.max_elongation, 1.8);
    assert!(fill.shape.convex);
    assert_eq!(fill.settle_max_time, scene::DEFAULT_SETTLE_MAX_TIME);
    let mean_mass = 2700.0 * 0.05 * 0.8 * 0.041f64.powi(2);
    let expected_energy = 40.0 * 0.5 * mean_mass * 0.01f64.powi(2);
    assert!((fill.settle_kinetic_energy - expected_energy).abs() < 1e-12 * expected_energy);

    assert_eq!(scene.output.track, vec![0, 3, 10]);
    assert!(scene.output.frames);
    assert!((scene.output.porosity_window - 3.0 * 0.041).abs() < 1e-12);
}

/// A box with one sleeper whose keys are `sleeper_keys`.
fn sleeper_scene(sleeper_keys: &str) -> String {
    format!(
        r#"
[simulation]
duration = 1.0

[[material]]
name = "stone"
density = 2700
normal_stiffness = 1e7
restitution = 0.5
friction = 0.6

[container]
width = 0.5
height = 0.5

[[sleeper]]
width = 0.25
height = 0.15
x = 0.25
{sleeper_keys}
"#
    )
}

#[test]
fn a_load_cycle_resolves_and_follows_its_formula() {
    let scene = parse(&sleeper_scene(
        "load_cycle = { min = 5000.0, max = 50000.0, frequency = 3.0, start = 0.2 }",
    ));
    let SleeperDrive::Free {
        load,
        load_cycle: Some(cycle),
        ..
    } = scene.sleepers[0].drive
    else {
        panic!("a free sleeper with a load cycle: {:?}", scene.sleepers[0].drive);
    };
    assert_eq!(load, 0.0);
    assert_eq!(
        (cycle.min, cycle.max, cycle.frequency, cycle.start),
        (5000.0, 50000.0, 3.0, 0.2)
    );
    // min + (max - min) (1 - cos(2 pi f (t - start))) / 2 after start, min before.
    let expected = |t: f64| {
        if t < 0.2 {
            5000.0
        } else {
            5000.0 + 45000.0 * 0.5 * (1.0 - (std::f64::consts::TAU * 3.0 * (t - 0.2)).cos())
        }
    };
    for t in [0.0, 0.1, 0.2, 0.25, 0.2 + 1.0 / 6.0, 0.2 + 1.0 / 3.0, 0.9] {
        assert!(
            (cycle.at(t) - expected(t)).abs() < 1e-9,
            "t = {t}: {}",
            cycle.at(t)
        );
    }
    assert!((cycle.at(0.2 + 1.0 / 6.0) - 50000.0).abs() < 1e-9);
    // `start` defaults to 0.
    let scene = parse(&sleeper_scene(
        "load_cycle = { min = 0.0, max = 1.0, frequency = 1.0 }",
    ));
    let SleeperDrive::Free {
        load_cycle: Some(cycle),
        ..
    } = scene.sleepers[0].drive
    else {
        panic!("a load cycle");
    };
    assert_eq!(cycle.start, 0.0);
    // A motion ignores forces: a load cycle with it is refused where it is.
    let e = parse_err(&sleeper_scene(
        "motion = { velocity = [0.0, -0.1] }\nload_cycle = { min = 0.0, max = 1.0, frequency = 1.0 }",
    ));
    assert!(
        e.to_string()
            .contains("key `sleeper[0].load_cycle`: a sleeper with a prescribed `motion`"),
        "{e}"
    );
    // An unknown key in the table is named.
    let e = parse_err(&sleeper_scene(
        "load_cycle = { min = 0.0, max = 1.0, frequncy = 1.0 }",
    ));
    assert!(e.to_string().contains("frequncy"), "{e}");
}

#[test]
fn guidance_defaults_to_vertical_and_takes_its_words_or_a_spring() {
    use scene::SleeperGuidance;
    let guidance = |keys: &str| parse(&sleeper_scene(keys)).sleepers[0].guidance;
    assert_eq!(guidance(""), SleeperGuidance::Vertical);
    assert_eq!(guidance("guidance = \"vertical\""), SleeperGuidance::Vertical);
    assert_eq!(
        guidance("guidance = \"vertical-rotating\""),
        SleeperGuidance::VerticalRotating
    );
    assert_eq!(guidance("guidance = \"free\""), SleeperGuidance::Free);
    assert_eq!(
        guidance("guidance = { rotational_stiffness = 2e5 }"),
        SleeperGuidance::RotationalSpring { stiffness: 2e5 }
    );
    // A driven sleeper ignores forces, guides included.
    assert_eq!(
        guidance("motion = { velocity = [0.0, -0.1] }"),
        SleeperGuidance::Free
    );
    for (keys, fragment) in [
        (
            "guidance = \"vertikal\"",
            "key `sleeper[0].guidance`: unknown value \"vertikal\"; did you mean \"vertical\"?",
        ),
        (
            "guidance = { rotational_stiffness = -1.0 }",
            "key `sleeper[0].guidance.rotational_stiffness`: must be positive, got -1",
        ),
        (
            "guidance = { stiffness = 1.0 }",
            "key `sleeper[0].guidance`: unknown key `stiffness`; the keys here are `rotational_stiffness`",
        ),
        ("guidance = {}", "required key `rotational_stiffness` is missing"),
        ("guidance = 3", "key `sleeper[0].guidance`: wrong type"),
        (
            "guidance = \"free\"\nmotion = { velocity = [0.0, -0.1] }",
            "key `sleeper[0].guidance`: a sleeper with a prescribed `motion` ignores forces",
        ),
    ] {
        let e = parse_err(&sleeper_scene(keys)).to_string();
        assert!(e.contains(fragment), "{keys}: `{e}` lacks `{fragment}`");
    }
}

#[test]
fn density_scaling_lengthens_the_automatic_steps_by_its_square_root() {
    for integrator in ["explicit", "park"] {
        let scene_with = |scaling: &str| {
            let text = sleeper_scene("").replace(
                "duration = 1.0\n",
                &format!("duration = 1.0\nintegrator = \"{integrator}\"\n{scaling}"),
            );
            parse(&text)
        };
        let plain = scene_with("");
        assert_eq!(plain.simulation.density_scaling, 1.0);
        let scaled = scene_with("density_scaling = 100.0\n");
        assert_eq!(scaled.simulation.density_scaling, 100.0);
        let ratio = scaled.simulation.dt / plain.simulation.dt;
        assert!((ratio - 10.0).abs() < 1e-9, "{integrator}: {ratio}");
        let (a, b) = (
            stiffest_contact(&plain).expect("a contact"),
            stiffest_contact(&scaled).expect("a contact"),
        );
        assert!((a.omega / b.omega - 10.0).abs() < 1e-9);
        // The damping ratio does not change: the dashpot is sized for the scaled mass.
        assert!((a.damping_ratio - b.damping_ratio).abs() < 1e-12);
    }
    for (value, fragment) in [
        ("0.5", "key `simulation.density_scaling`: must be at least 1"),
        (
            "nan",
            "key `simulation.density_scaling`: must be a finite number, got nan",
        ),
    ] {
        let text = sleeper_scene("").replace(
            "duration = 1.0\n",
            &format!("duration = 1.0\ndensity_scaling = {value}\n"),
        );
        let e = parse_err(&text).to_string();
        assert!(e.contains(fragment), "`{e}` lacks `{fragment}`");
    }
}

#[test]
fn the_stiffest_contact_is_two_small_stones_and_sets_the_limits() {
    let scene = parse(FULL);
    // Two of the smallest stones (30 mm, area 0.6 s^2, rectangle model r^2/I = 3/m) meet: each
    // contributes 1/m + r^2/I = 4/m, undamped (c_n = 0). A stone against a steel body or the
    // walls has only one light body, hence a lower frequency.
    let m = 2700.0 * 0.05 * 0.6 * 0.03f64.powi(2);
    let omega = (1e7 / (m / 8.0)).sqrt();
    let contact = stiffest_contact(&scene).unwrap();
    assert!((contact.omega - omega).abs() < 1e-9 * omega, "{contact:?}");
    assert_eq!(contact.damping_ratio, 0.0);
    let limit = explicit_stability_limit(&scene);
    assert!((limit - 2.0 / omega).abs() < 1e-12 * limit);
    // Park's automatic step: h omega = AUTO_PARK_STEP_TIMES_OMEGA unless a vibration period is
    // shorter.
    let expected = (ballast_scene::scene::AUTO_PARK_STEP_TIMES_OMEGA / omega).min(1.0 / (45.0 * 20.0));
    assert!((scene.simulation.dt - expected).abs() < 1e-15);

    // Explicit: "auto" is a fraction of the limit; a dt just below passes, just above fails.
    let explicit = FULL.replace("seed = 7", "seed = 7\nintegrator = \"explicit\"");
    let auto = parse(&explicit);
    assert!((auto.simulation.dt - 0.5 * limit).abs() < 1e-15);
    assert_eq!(explicit_stability_limit(&auto), limit);
    let below = explicit.replace("seed = 7", &format!("seed = 7\ndt = {}", 0.999 * limit));
    assert_eq!(parse(&below).simulation.dt, 0.999 * limit);
    assert!(!parse(&below).simulation.dt_is_auto);
    let above = explicit.replace("seed = 7", &format!("seed = 7\ndt = {}", 1.001 * limit));
    let e = parse_err(&above);
    assert_eq!(e.kind(), Some(ErrorKind::Unstable));
    assert!(e.to_string().contains(&format!("{limit:.4e}")), "{e}");
}

#[test]
fn damping_lowers_the_explicit_limit_as_the_formula_says() {
    // One free square on the floor of a box: the only contact is square against wall.
    let text = |damping: &str| {
        format!(
            "[simulation]\nduration = 1.0\nintegrator = \"explicit\"\n\
             [[material]]\nname = \"s\"\ndensity = 2000\nthickness = 0.1\n\
             normal_stiffness = 4e6\nfriction = 0.5\ntangential_stiffness = 1e6\n{damping}\n\
             [container]\nwidth = 1.0\nheight = 1.0\n\
             [[body]]\nvertices = [[0.4, 0.0], [0.6, 0.0], [0.6, 0.1], [0.4, 0.1]]\n"
        )
    };
    let scene = parse(&text("normal_damping = 50.0"));
    let body = &scene.bodies[0];
    let (a, b) = (0.2f64, 0.1f64);
    let m = 2000.0 * 0.1 * a * b;
    let inertia = m * (a * a + b * b) / 12.0;
    let r2 = (a * a + b * b) / 4.0;
    assert!((body.mass - m).abs() < 1e-12 && (body.inertia - inertia).abs() < 1e-12);
    let effective = 1.0 / (1.0 / m + r2 / inertia);
    let omega = (4e6 / effective).sqrt();
    let zeta = 50.0 / (2.0 * (4e6 * effective).sqrt());
    // Lightly damped (zeta = 0.02): the capped dashpot's spring of 2 k_n near first touch sets
    // the limit, below the spring-dashpot's 2 (sqrt(1 + zeta^2) - zeta) / omega.
    let h = 2.0 / (2f64.sqrt() * omega);
    assert!(h < 2.0 * ((1.0 + zeta * zeta).sqrt() - zeta) / omega);
    let contact = stiffest_contact(&scene).unwrap();
    assert!((contact.damping_ratio - zeta).abs() < 1e-12);
    assert!((explicit_stability_limit(&scene) - h).abs() < 1e-12 * h);
    assert!(contact.description.contains("body 0") && contact.description.contains("walls"));

    // A restitution: the dashpot is sized on the translational mass m (the builder's rule) with
    // the exact no-tension damping ratio, then measured against the rotational mass.
    let scene = parse(&text("restitution = 0.5"));
    let zeta0 = damping_ratio_for_restitution(0.5, ballast_contact::material::DASHPOT_CAP).unwrap();
    let zeta = zeta0 * (m / effective).sqrt();
    // Heavier damped (zeta = 0.54): the spring-dashpot's limit is below the cap's branch.
    let h = 2.0 * ((1.0 + zeta * zeta).sqrt() - zeta) / omega;
    assert!(h < 2.0 / (2f64.sqrt() * omega));
    assert!((explicit_stability_limit(&scene) - h).abs() < 1e-12 * h);
    assert!(h < 2.0 / omega);
}

#[test]
fn vibration_velocity_and_acceleration_are_derivatives_of_displacement() {
    let scene = parse(FULL);
    let v = scene.container.unwrap().vibration.unwrap();
    assert!(v.displacement(0.05).length() == 0.0, "nothing before start");
    let h = 1e-6;
    for t in [0.11, 0.13, 0.2, 0.33, 0.47, 0.49] {
        let numeric = (v.displacement(t + h) - v.displacement(t - h)) / (2.0 * h);
        assert!(
            (numeric - v.velocity(t)).length() < 1e-6,
            "t = {t}: {numeric} vs {}",
            v.velocity(t)
        );
        let numeric = (v.velocity(t + h) - v.velocity(t - h)) / (2.0 * h);
        assert!((numeric - v.acceleration(t)).length() < 1e-3 * v.peak_acceleration());
    }
    // Steady part: amplitude A on each axis, horizontal a quarter period behind.
    let omega = v.angular_frequency();
    let t = 0.2;
    let expected_y = 0.007 * (omega * (t - 0.1)).sin();
    let expected_x = 0.007 * (omega * (t - 0.1) - std::f64::consts::FRAC_PI_2).sin();
    let d = v.displacement(t);
    assert!((d.y - expected_y).abs() < 1e-15 && (d.x - expected_x).abs() < 1e-15);
    assert_eq!(v.displacement(0.51).length(), 0.0, "nothing after stop");
}

#[test]
fn height_fills_estimate_their_stone_count_and_leave_ids_open() {
    let text = FULL.replace("count = 40", "height = 0.2");
    let scene = parse(&text);
    let fill = scene.fill.as_ref().unwrap();
    assert_eq!(fill.target, FillTarget::Height(0.2));
    let area = 0.8 * 0.041f64.powi(2);
    assert_eq!(fill.estimated_count, (0.8 * 0.6 * 0.2 / area).ceil() as usize);
    assert_eq!(scene.known_body_count(), None);
    // Track ids beyond the known bodies cannot be checked before filling: accepted.
    let text = text.replace("track = [0, 3, 10]", "track = [0, 3, 500]");
    assert_eq!(parse(&text).output.track, vec![0, 3, 500]);
}

#[test]
fn only_material_is_the_default_and_warnings_flag_doubtful_settings() {
    let scene = parse(
        "[simulation]\nduration = 1.0\nintegrator = \"explicit\"\njacobian = \"full\"\n\
         [[material]]\nname = \"m\"\ndensity = 1000\nnormal_stiffness = 1e5\nfriction = 0.3\n\
         [[material]]\nname = \"unused\"\ndensity = 1000\nnormal_stiffness = 1e5\nfriction = 0.3\n\
         restitution = 0.9\n\
         [[body]]\nvertices = [[0, 0], [1, 0], [0, 1]]\nmaterial = \"m\"\n",
    );
    assert_eq!(scene.bodies[0].material, 0);
    let all = scene.warnings.join("\n");
    assert!(all.contains("explicit integrator uses no Jacobian"), "{all}");
    assert!(all.contains("`unused` is not used"), "{all}");
    assert!(all.contains("perfectly elastic"), "{all}");
    assert!(scene.warnings.iter().all(|w| !w.contains('\n')));

    let scene = parse(
        "[simulation]\nduration = 1.0\n\
         [[material]]\nname = \"m\"\ndensity = 1000\nnormal_stiffness = 1e5\nfriction = 0.3\n\
         [[body]]\nvertices = [[0, 0], [1, 0], [0, 1]]\n",
    );
    assert_eq!(scene.bodies[0].material, 0);
}

#[test]
fn the_example_of_the_format_documentation_is_a_valid_scene() {
    let doc =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/scene-format.md"))
            .unwrap();
    let start = doc.find("```toml\n").expect("a toml example") + "```toml\n".len();
    let end = start + doc[start..].find("```").unwrap();
    let scene = parse(&doc[start..end]);
    let fill = scene.fill.as_ref().unwrap();
    assert_eq!(fill.target, FillTarget::Height(0.3));
    assert_eq!(fill.material, 0);
    assert_eq!(scene.container.as_ref().unwrap().material, 1);
    assert!(scene.simulation.dt > 0.0 && scene.simulation.dt_is_auto);
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
}
