//! Contact at aligned faces and corners (docs/near-level.md, "Support rule"): bodies that meet
//! face to face push each other and never pass through. Every test here but the last (which
//! shows the model's limit, seen by the overlap guard) failed with the paper's cells alone,
//! which hand a corner entering a face exactly on the line of the neighbouring edge to that
//! edge's cell at depth 0.

use ballast_contact::NormalDamping;
use ballast_contact::material::{DASHPOT_CAP, damping_ratio_for_restitution, restitution};
use ballast_geom::{Polygon, Vec2};
use ballast_integrate::*;
use proptest::prelude::*;

mod common;
use common::{body, rectangle};

const GRAVITY: f64 = 9.81;

/// A world of granite (k_n = `k`, restitution `e`, friction `mu`, depth of sensitivity `d`)
/// under gravity `g`, detected as the explicit method detects (no margin).
fn granite_world(k: f64, e: f64, mu: f64, d: f64, g: f64) -> World {
    let material = common::stone(2600.0, k, NormalDamping::Restitution(e), mu, d);
    World::new(
        vec![material],
        Vec2::new(0.0, -g),
        DetectionSettings::for_method(Method::Explicit),
    )
    .unwrap()
}

fn add(world: &mut World, shape: Polygon, kind: BodyKind, velocity: Vec2) -> usize {
    world.add_body(body(shape, kind, velocity)).unwrap() as usize
}

/// Steps `world` explicitly by `h` for `duration`, calling `each` after every step.
fn run(world: &mut World, h: f64, duration: f64, mut each: impl FnMut(&World)) {
    let mut integrator = Integrator::new(Method::Explicit, NewtonSettings::default());
    let steps = (duration / h).round() as usize;
    for _ in 0..steps {
        integrator.step(world, h).unwrap();
        each(world);
    }
}

/// The largest overlap share seen, checked every `every` steps.
fn overlap_now(world: &World) -> f64 {
    largest_overlap(world).map_or(0.0, |o| o.share)
}

/// The restitution of an impact carried by `n` equal elements in parallel: their stiffness
/// adds up to `n k_n` and their dashpots to `n c_n`, so the damping ratio is `sqrt(n) zeta`.
fn restitution_of_parallel_elements(e: f64, n: f64) -> f64 {
    let zeta = damping_ratio_for_restitution(e, DASHPOT_CAP).unwrap();
    restitution(n.sqrt() * zeta, DASHPOT_CAP)
}

/// A floor 1.2 m wide and, on it, a 0.1 m box at x = 0.30-0.40 m sliding at 1 m/s towards +x;
/// returns the box's index.
fn floor_and_sliding_box(world: &mut World) -> usize {
    add(
        world,
        rectangle(-0.1, -0.1, 1.1, 0.0),
        BodyKind::Fixed,
        Vec2::ZERO,
    );
    add(
        world,
        rectangle(0.30, 0.0, 0.40, 0.1),
        BodyKind::Dynamic,
        Vec2::new(1.0, 0.0),
    )
}

/// The scene: two equal 0.1 m granite boxes side by side on the floor, at the same
/// height; the left one slides at 1 m/s into the right one. The struck box takes the momentum
/// and they part with the restitution of four parallel elements (both corners of each face in
/// the other's edge), e(2 zeta).
#[test]
fn two_boxes_meeting_face_to_face_push_each_other() {
    let mut world = granite_world(1e8, 0.5, 0.0, 0.01, GRAVITY);
    let a = floor_and_sliding_box(&mut world);
    let b = add(
        &mut world,
        rectangle(0.45, 0.0, 0.55, 0.1),
        BodyKind::Dynamic,
        Vec2::ZERO,
    );
    let mut closest = f64::INFINITY;
    let mut largest_overlap_share = 0.0f64;
    run(&mut world, 1e-5, 0.2, |w| {
        let s = w.states();
        closest = closest.min(s[b].position.x - s[a].position.x);
        largest_overlap_share = largest_overlap_share.max(overlap_now(w));
    });
    let s = world.states();
    // Never closer than a box width less the depth of sensitivity.
    assert!(closest > 0.1 - 0.01, "centres came within {closest} m");
    assert!(largest_overlap_share < 0.05, "overlap {largest_overlap_share}");
    let (va, vb) = (s[a].velocity.x, s[b].velocity.x);
    // Frictionless: the momentum of the pair along x is kept (equal masses).
    assert!((va + vb - 1.0).abs() < 1e-6, "momentum {va} + {vb}");
    let e = vb - va;
    let expected = restitution_of_parallel_elements(0.5, 4.0);
    assert!(
        (e - expected).abs() < 0.02 * expected,
        "restitution {e}, expected {expected}"
    );
    assert!(vb > 0.5, "the struck box moves on: {vb}");
}

/// A box sliding on the floor into a wall that stands on the same floor: its leading corners
/// enter the wall's face at the wall's corner and on the floor's line. It stops and rebounds.
#[test]
fn a_box_sliding_into_a_wall_rebounds() {
    let mut world = granite_world(1e8, 0.5, 0.0, 0.01, GRAVITY);
    let a = floor_and_sliding_box(&mut world);
    add(
        &mut world,
        rectangle(0.6, 0.0, 0.7, 0.5),
        BodyKind::Fixed,
        Vec2::ZERO,
    );
    let mut furthest = f64::NEG_INFINITY;
    let mut tilt = 0.0f64;
    run(&mut world, 1e-5, 0.4, |w| {
        furthest = furthest.max(w.states()[a].position.x);
        tilt = tilt.max(w.states()[a].angle.abs());
    });
    assert!(furthest < 0.55 + 0.01, "the box reached x = {furthest}");
    let v = world.states()[a].velocity.x;
    eprintln!("wall: rebound {v}, tilt {tilt}");
    // The box's corners bear on the wall's face and the wall's bottom corner on the box's face,
    // balanced: the box rebounds square, at a restitution of parallel elements.
    assert!(tilt < 1e-3, "the box tilted by {tilt} rad");
    assert!(v < -0.2, "the box did not rebound: {v}");
}

/// A stack of five equal boxes and, beside it, a row of five touching boxes that the first
/// pushes along the floor: the stack stands on its aligned faces and the row passes the
/// momentum on without any box entering another.
#[test]
fn stacks_and_rows_of_boxes_hold() {
    let mut world = granite_world(1e8, 0.5, 0.0, 0.01, GRAVITY);
    add(
        &mut world,
        rectangle(-1.0, -0.1, 3.0, 0.0),
        BodyKind::Fixed,
        Vec2::ZERO,
    );
    let stack: Vec<usize> = (0..5)
        .map(|k| {
            let y = 0.1 * k as f64;
            add(
                &mut world,
                rectangle(-0.5, y, -0.4, y + 0.1),
                BodyKind::Dynamic,
                Vec2::ZERO,
            )
        })
        .collect();
    let row: Vec<usize> = (0..5)
        .map(|k| {
            let x = 0.1 * k as f64;
            let v = if k == 0 { Vec2::new(1.0, 0.0) } else { Vec2::ZERO };
            add(&mut world, rectangle(x, 0.0, x + 0.1, 0.1), BodyKind::Dynamic, v)
        })
        .collect();
    let mut largest = 0.0f64;
    let mut step = 0;
    run(&mut world, 1e-5, 0.3, |w| {
        step += 1;
        if step % 100 == 0 {
            largest = largest.max(overlap_now(w));
        }
    });
    let s = world.states();
    for (k, &i) in stack.iter().enumerate() {
        let expected = 0.05 + 0.1 * k as f64;
        assert!(
            (s[i].position.y - expected).abs() < 1e-3,
            "stack box {k} at y = {}",
            s[i].position.y
        );
        assert!(
            (s[i].position.x + 0.45).abs() < 1e-6,
            "stack box {k} at x = {}",
            s[i].position.x
        );
    }
    for pair in row.windows(2) {
        assert!(
            s[pair[1]].position.x - s[pair[0]].position.x > 0.1 - 0.01,
            "row boxes crossed"
        );
    }
    // The momentum has reached the last box of the row.
    let last = *row.last().unwrap();
    assert!(
        s[last].velocity.x > 0.3,
        "last box of the row at {}",
        s[last].velocity.x
    );
    assert!(largest < 0.02, "overlap {largest}");
}

/// Box2D's `large_pyramid` laid out in 1 m granite boxes (`rows` rows, each box on the joint of
/// two below, neighbours in a row touching face to face): the largest sideways shift from the
/// boxes' starting places and the largest overlap share after `duration` s.
pub fn pyramid(rows: usize, duration: f64, h: f64) -> (f64, f64) {
    let mut world = granite_world(1e8, 0.5, 0.6, 0.05, GRAVITY);
    let half = 0.5;
    let base = rows as f64;
    add(
        &mut world,
        rectangle(-base - 1.0, -1.0, base + 1.0, 0.0),
        BodyKind::Fixed,
        Vec2::ZERO,
    );
    let mut start = Vec::new();
    for i in 0..rows {
        let y = (2 * i + 1) as f64 * half;
        for j in i..rows {
            let x = (i as f64 + 1.0) * half + 2.0 * (j - i) as f64 * half - half * base;
            let id = add(
                &mut world,
                rectangle(x - half, y - half, x + half, y + half),
                BodyKind::Dynamic,
                Vec2::ZERO,
            );
            start.push((id, x));
        }
    }
    run(&mut world, h, duration, |_| {});
    let shift = start
        .iter()
        .map(|&(id, x)| (world.states()[id].position.x - x).abs())
        .fold(0.0, f64::max);
    (shift, overlap_now(&world))
}

#[test]
fn a_pyramid_of_boxes_stands() {
    // 30 rows for 3 s: the paper's cells alone let a box of it move 3.5 mm sideways.
    let rows = std::env::var("PYRAMID_ROWS").map_or(30, |v| v.parse().unwrap());
    let duration = std::env::var("PYRAMID_T").map_or(3.0, |v| v.parse().unwrap());
    let (shift, overlap) = pyramid(rows, duration, 1e-4);
    eprintln!("pyramid {rows} rows {duration} s: shift {shift} overlap {overlap}");
    assert!(shift < 1.5e-3, "a box moved {shift} m sideways");
    assert!(overlap < 0.01, "overlap {overlap}");
}

/// A regular polygon of `n` vertices and circumradius `r`, or for `n == 4` a rectangle of
/// aspect `aspect`, centred at the origin with a face pointing along -x (its edge normal).
fn shape(n: usize, r: f64, aspect: f64) -> Polygon {
    if n == 4 {
        return rectangle(-r, -r * aspect, r, r * aspect);
    }
    // Rotate so that one edge's outward normal is -x: that edge's midpoint lies at angle pi.
    let turn = std::f64::consts::PI - std::f64::consts::PI / n as f64;
    let vertices = (0..n)
        .map(|i| r * Vec2::from_angle(turn + std::f64::consts::TAU * i as f64 / n as f64))
        .collect();
    Polygon::try_new(vertices).unwrap()
}

/// The rigid motion of `p` by `angle` about the origin, then `shift`.
fn placed(p: &Polygon, angle: f64, shift: Vec2) -> Polygon {
    let rot = Vec2::from_angle(angle);
    Polygon::try_new(p.vertices().iter().map(|v| shift + rot.rotate(*v)).collect()).unwrap()
}

proptest! {
    // A fixed seed: the same encounters on every run, so that CI cannot draw a new one.
    #![proptest_config(ProptestConfig {
        rng_seed: proptest::test_runner::RngSeed::Fixed(31),
        ..ProptestConfig::with_cases(96)
    })]

    /// Random face-to-face and near-aligned encounters of rectangles and regular polygons, at
    /// random angles, offsets and speeds, without gravity: the faces never pass through each
    /// other, and the bodies part. Both bodies have corners of 90 degrees or more: a face that
    /// enters another near an acute corner is the limit of the model (the last test).
    #[test]
    fn face_to_face_encounters_never_pass_through(
        n_a in prop::sample::select(vec![4usize, 4, 5, 6, 8]),
        n_other in prop::sample::select(vec![4usize, 4, 5, 6, 8]),
        aspect_a in 0.3f64..1.5,
        aspect_other in 0.3f64..1.5,
        same_shape in any::<bool>(),
        tilt in prop::sample::select(vec![0.0f64, 0.0, 0.01, -0.02, 0.05, -0.08]),
        alignment in 0usize..3,
        offset in -0.08f64..0.08,
        speed in 0.1f64..2.0,
        heading in prop::sample::select(vec![0.0f64, 0.0, 0.1, -0.3]),
        frame in 0.0f64..std::f64::consts::TAU,
    ) {
        let r = 0.05;
        let (n_b, aspect_b) = if same_shape { (n_a, aspect_a) } else { (n_other, aspect_other) };
        let mut world = granite_world(1e7, 0.5, 0.0, 0.01, 0.0);
        // In a frame turned by `frame`: B's face towards A has its outward normal along -x, and
        // A is its own shape turned by pi (plus the tilt), its face towards B along +x.
        let b_shape = shape(n_b, r, aspect_b);
        let a_shape = shape(n_a, r, aspect_a);
        let b_face = b_shape.vertices().iter().map(|v| v.x).fold(f64::INFINITY, f64::min);
        let a_face = -a_shape.vertices().iter().map(|v| v.x).fold(f64::INFINITY, f64::min);
        // Aligned offsets put A's corners exactly on the lines of B's neighbouring edges: both
        // corners for centred faces of equal length, one corner for faces lined up at one end
        // (the cases the paper's cells miss).
        let half_face = |p: &Polygon| {
            let x = p.vertices().iter().map(|v| v.x).fold(f64::INFINITY, f64::min);
            p.vertices().iter().filter(|v| (v.x - x).abs() < 1e-12).map(|v| v.y).fold(0.0, f64::max)
        };
        let lateral = match alignment {
            0 => offset,
            1 => 0.0,
            _ => half_face(&b_shape) - half_face(&a_shape),
        };
        let gap = 0.002 + 1.5 * tilt.abs() * r;
        let a_centre = Vec2::new(b_face - gap - a_face, lateral);
        let a_poly = placed(&placed(&a_shape, std::f64::consts::PI + tilt, a_centre), frame, Vec2::ZERO);
        let b = add(&mut world, placed(&b_shape, frame, Vec2::ZERO), BodyKind::Dynamic, Vec2::ZERO);
        let towards_b = Vec2::from_angle(frame);
        let a = add(&mut world, a_poly, BodyKind::Dynamic, speed * Vec2::from_angle(frame + heading));
        let mut largest = 0.0f64;
        let mut step = 0;
        run(&mut world, 1e-5, gap / (speed * heading.cos()) + 0.01, |w| {
            step += 1;
            if step % 20 == 0 {
                largest = largest.max(overlap_now(w));
            }
        });
        largest = largest.max(overlap_now(&world));
        prop_assert!(largest < 0.05, "overlap share {}", largest);
        // Free bodies: the momentum is kept (to the explicit method's round-off).
        let s = world.states();
        let mass = |i: usize| world.bodies()[i].mass;
        let momentum = s[a].velocity * mass(a) + s[b].velocity * mass(b);
        let before = speed * mass(a);
        prop_assert!((momentum - before * Vec2::from_angle(frame + heading)).length() < 1e-9 * before);
        // A head-on encounter of centred faces parts: A no longer closes on B along B's face
        // normal. (An offset or tilted one may turn the bodies and slide them past each other.)
        if alignment == 1 && tilt == 0.0 && heading == 0.0 {
            let closing = (s[a].velocity - s[b].velocity).dot(towards_b);
            prop_assert!(closing <= 0.0, "still closing at {} m/s", closing);
        }
    }
}

/// The limit of vertex-to-edge contact: two equal triangles (corners of 60 degrees) meeting
/// face to face, centred. Each corner enters the other's face where the other triangle is
/// narrower than the penetration, so no vertex is ever inside the other body and no element
/// forms (case 5 of docs/near-level.md, crossing corners). The overlap guard sees it.
#[test]
fn equal_triangles_face_to_face_are_seen_by_the_overlap_guard() {
    let mut world = granite_world(1e7, 0.5, 0.0, 0.01, 0.0);
    let triangle = shape(3, 0.05, 1.0);
    let face = -triangle
        .vertices()
        .iter()
        .map(|v| v.x)
        .fold(f64::INFINITY, f64::min);
    add(&mut world, triangle.clone(), BodyKind::Dynamic, Vec2::ZERO);
    let a_centre = Vec2::new(-2.0 * face - 0.002, 0.0);
    let a_poly = placed(&triangle, std::f64::consts::PI, a_centre);
    add(&mut world, a_poly, BodyKind::Dynamic, Vec2::new(1.0, 0.0));
    run(&mut world, 1e-5, 0.006, |_| {});
    assert!(world.elements().is_empty());
    assert!(overlap_now(&world) > 0.05, "overlap {}", overlap_now(&world));
}
