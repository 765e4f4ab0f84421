//! The numerical core tested where it lives: Park's start-up and its restart on a change of
//! step against a scalar transcription of the method (docs/dynamics.md), the restoring of its
//! history, the retry by halving, the explicit method's fault checks, and the contract of the
//! world's stages (find, synchronise, evaluate, accept).

use ballast_contact::NormalDamping;
use ballast_geom::{Polygon, Vec2};
use ballast_integrate::*;

mod common;
use common::{body, rectangle};

const G: f64 = 9.81;
const K: f64 = 1e6;

fn material(depth: f64) -> Material {
    common::stone(2600.0, K, NormalDamping::Coefficient(0.0), 0.0, depth)
}

/// A 50 x 100 mm block standing on a floor, sunk by 1.5 times its static sink: it bounces on
/// its two frictionless, undamped corner contacts, a linear oscillator
/// `y'' = -g + (2 k / m) (h_b / 2 - y)` while both stay in contact.
fn block_on_floor() -> World {
    let mut world = World::new(
        vec![material(0.01)],
        Vec2::new(0.0, -G),
        DetectionSettings::default(),
    )
    .unwrap();
    world
        .add_body(body(rectangle(-1.0, -0.2, 1.0, 0.0), BodyKind::Fixed, Vec2::ZERO))
        .unwrap();
    let mass = 2600.0 * 0.05 * 0.1;
    let sink = 1.5 * mass * G / (2.0 * K);
    world
        .add_body(body(
            rectangle(-0.025, -sink, 0.025, 0.1 - sink),
            BodyKind::Dynamic,
            Vec2::ZERO,
        ))
        .unwrap();
    world
}

/// What the scalar transcription does when the step size changes.
#[derive(Clone, Copy)]
enum OnChange {
    /// Starts up again from the current state.
    Restart,
    /// Carries the history over a halving (interpolated: the Hermite midpoint of positions,
    /// the quadratic through three velocities) or a doubling (every other point of five), and
    /// restarts on any other change (docs/dynamics.md, section 6).
    Carry,
    /// Goes on with the old points and the new weights (not a method: a control).
    Ignore,
}

/// Park's method (with its trapezoidal start-up of `startup` steps, and `on_change` at every
/// change of step size) on the block's vertical oscillator, solved exactly: each step's
/// implicit equation `alpha (alpha q + b_v) + b_a = f(q)` is linear in q.
fn scalar_park(world: &World, steps: &[f64], startup: usize, on_change: OnChange) -> Vec<f64> {
    let mass = world.bodies()[1].mass;
    let omega2 = 2.0 * K / mass;
    let centre = 0.05; // y of the centroid when the corners touch the floor
    let f = |q: f64| -G - omega2 * (q - centre);
    let mut q = vec![world.states()[1].position.y];
    let mut v = vec![0.0];
    let mut a = f(q[0]);
    let (mut history, mut last_h) = (0, f64::NAN);
    let mut out = Vec::new();
    for &h in steps {
        if h != last_h && !last_h.is_nan() {
            let n = q.len() - 1;
            match on_change {
                OnChange::Carry if h == 0.5 * last_h && history >= 3 => {
                    let q_mid = 0.5 * (q[n] + q[n - 1]) + 0.125 * last_h * (v[n - 1] - v[n]);
                    let v_mid = 0.375 * v[n] + 0.75 * v[n - 1] - 0.125 * v[n - 2];
                    (q, v) = (vec![q[n - 1], q_mid, q[n]], vec![v[n - 1], v_mid, v[n]]);
                    history = 3;
                }
                OnChange::Carry if h == 2.0 * last_h && history >= 5 => {
                    (q, v) = (vec![q[n - 4], q[n - 2], q[n]], vec![v[n - 4], v[n - 2], v[n]]);
                    history = 3;
                }
                OnChange::Carry | OnChange::Restart => {
                    history = 0;
                    // The history restarts from the current state only.
                    q = vec![q[n]];
                    v = vec![v[n]];
                }
                OnChange::Ignore => {}
            }
        }
        last_h = h;
        let n = q.len() - 1;
        let (alpha, b_v, b_a) = if history < startup {
            let alpha = 2.0 / h;
            (alpha, -alpha * q[n] - v[n], -alpha * v[n] - a)
        } else {
            let s = 1.0 / (6.0 * h);
            (
                10.0 * s,
                s * (-15.0 * q[n] + 6.0 * q[n - 1] - q[n - 2]),
                s * (-15.0 * v[n] + 6.0 * v[n - 1] - v[n - 2]),
            )
        };
        let q_new = (-G + omega2 * centre - alpha * b_v - b_a) / (alpha * alpha + omega2);
        let v_new = alpha * q_new + b_v;
        a = alpha * v_new + b_a;
        q.push(q_new);
        v.push(v_new);
        history += 1;
        out.push(q_new);
    }
    out
}

fn park_positions(steps: &[f64]) -> Vec<f64> {
    let mut world = block_on_floor();
    let mut integrator = Integrator::new(Method::Park(JacobianMode::Block), NewtonSettings::default());
    steps
        .iter()
        .map(|&h| {
            integrator.step(&mut world, h).unwrap();
            assert_eq!(world.elements().len(), 2, "both corners stay in contact");
            world.states()[1].position.y
        })
        .collect()
}

/// Largest difference between two position sequences, relative to the oscillation's amplitude.
fn relative_gap(a: &[f64], b: &[f64]) -> f64 {
    let amplitude = 0.5 * 2600.0 * 0.05 * 0.1 * G / (2.0 * K);
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max) / amplitude
}

#[test]
fn park_starts_up_with_two_trapezoidal_steps() {
    let world = block_on_floor();
    let omega = (2.0 * K / world.bodies()[1].mass).sqrt();
    // A coarse step (h omega = 0.5) so that the start-up's choice shows in the trajectory.
    let steps = vec![0.5 / omega; 30];
    let positions = park_positions(&steps);
    let expected = scalar_park(&world, &steps, 2, OnChange::Restart);
    let gap = relative_gap(&positions, &expected);
    assert!(
        gap < 1e-6,
        "Park differs from its scalar transcription by {gap:e} of the amplitude"
    );
    // The comparison can tell start-ups apart: three trapezoidal steps (Park's formula needs
    // three points of history, so two is the least) give another trajectory by far more than
    // the tolerance.
    let gap = relative_gap(&positions, &scalar_park(&world, &steps, 3, OnChange::Restart));
    assert!(gap > 1e-3, "3 start-up steps are indistinguishable ({gap:e})");
}

#[test]
fn park_carries_its_history_over_a_halving_and_a_doubling_and_restarts_at_other_changes() {
    let world = block_on_floor();
    let h = 0.4 / (2.0 * K / world.bodies()[1].mass).sqrt();
    let mut steps = vec![h; 8];
    steps.extend([0.5 * h; 7]);
    steps.extend([h; 6]);
    // Another change restarts; then four steps are too few to double (five points needed),
    // and the four after that enough to halve (three needed).
    let third = 0.3 * h;
    steps.extend([third; 4]);
    steps.extend([2.0 * third; 4]);
    steps.extend([third; 3]);
    let positions = park_positions(&steps);
    let gap = relative_gap(&positions, &scalar_park(&world, &steps, 2, OnChange::Carry));
    assert!(gap < 1e-6, "{gap:e}");
    // The comparison tells the three ways apart.
    for (other, name) in [(OnChange::Restart, "a restart"), (OnChange::Ignore, "no change")] {
        let gap = relative_gap(&positions, &scalar_park(&world, &steps, 2, other));
        assert!(
            gap > 1e-3,
            "carrying the history and {name} are indistinguishable ({gap:e})"
        );
    }
}

/// A pile of 12 blocks falling into a box: contacts appear and vanish, friction springs load.
fn pile() -> World {
    let mut material = material(0.004);
    material.contact.friction = 0.5;
    material.contact.normal_damping = NormalDamping::Restitution(0.5);
    material.contact.normal_stiffness = 2e5;
    let mut world = World::new(vec![material], Vec2::new(0.0, -G), DetectionSettings::default()).unwrap();
    for wall in [
        rectangle(-0.05, -0.05, 0.35, 0.0),
        rectangle(-0.05, 0.0, 0.0, 0.4),
        rectangle(0.3, 0.0, 0.35, 0.4),
    ] {
        world.add_body(body(wall, BodyKind::Fixed, Vec2::ZERO)).unwrap();
    }
    for k in 0..12 {
        let (x, y) = (0.03 + 0.06 * (k % 4) as f64, 0.03 + 0.05 * (k / 4) as f64);
        let shape = Polygon::regular(5 + k % 3, 0.022).unwrap();
        let moved =
            Polygon::try_new(shape.vertices().iter().map(|&p| p + Vec2::new(x, y)).collect()).unwrap();
        let mut body = body(
            moved,
            BodyKind::Dynamic,
            Vec2::new(0.2 * (k as f64 - 5.5) / 5.5, -0.5),
        );
        body.angular_velocity = 3.0 - k as f64 * 0.5;
        world.add_body(body).unwrap();
    }
    world
}

fn state_bits(world: &World) -> Vec<[u64; 6]> {
    world
        .states()
        .iter()
        .map(|s| {
            [
                s.position.x.to_bits(),
                s.position.y.to_bits(),
                s.angle.to_bits(),
                s.velocity.x.to_bits(),
                s.velocity.y.to_bits(),
                s.angular_velocity.to_bits(),
            ]
        })
        .collect()
}

#[test]
fn a_restored_history_continues_bitwise_and_a_lost_one_does_not() {
    let h = 2e-4;
    let method = Method::Park(JacobianMode::Block);
    let mut world = pile();
    let mut integrator = Integrator::new(method, NewtonSettings::default());
    for _ in 0..4000 {
        integrator.step(&mut world, h).unwrap();
        if world.elements().len() > 5 {
            break;
        }
    }
    assert!(world.elements().len() > 5, "the pile must be in contact");
    let saved_world = world.clone();
    let saved_history = integrator.history();
    for _ in 0..200 {
        integrator.step(&mut world, h).unwrap();
    }
    let continued = state_bits(&world);

    // Restored into a fresh integrator that has a history of its own (from another world).
    let mut other = Integrator::new(method, NewtonSettings::default());
    let mut elsewhere = pile();
    for _ in 0..3 {
        other.step(&mut elsewhere, h).unwrap();
    }
    other.restore_history(saved_history.clone());
    assert_eq!(other.history(), saved_history);
    let mut restored_world = saved_world.clone();
    for _ in 0..200 {
        other.step(&mut restored_world, h).unwrap();
    }
    assert!(
        state_bits(&restored_world) == continued,
        "the restored run differs"
    );

    // Without the history Park starts up again: a different trajectory.
    let mut fresh = Integrator::new(method, NewtonSettings::default());
    let mut fresh_world = saved_world;
    for _ in 0..200 {
        fresh.step(&mut fresh_world, h).unwrap();
    }
    assert!(
        state_bits(&fresh_world) != continued,
        "the history made no difference"
    );
}

/// A 20 mm square 0.5 mm above a floor, falling at 1 m/s: one step of 10 ms takes its corners
/// 9.5 mm deep, past the 6 mm depth of sensitivity, while half steps land them inside the cells.
fn falling_square() -> World {
    let mut world = World::new(vec![material(0.006)], Vec2::ZERO, DetectionSettings::default()).unwrap();
    world
        .add_body(body(rectangle(-1.0, -0.2, 1.0, 0.0), BodyKind::Fixed, Vec2::ZERO))
        .unwrap();
    world
        .add_body(body(
            rectangle(-0.01, 0.0005, 0.01, 0.0205),
            BodyKind::Dynamic,
            Vec2::new(0.0, -1.0),
        ))
        .unwrap();
    world
}

#[test]
fn a_faulty_step_is_retried_as_halves_and_otherwise_leaves_the_world_unchanged() {
    let h = 0.01;
    for method in [Method::Explicit, Method::Park(JacobianMode::Block)] {
        // Without retries the step fails and nothing changes.
        let mut world = falling_square();
        let before = state_bits(&world);
        let mut integrator = Integrator::new(method, NewtonSettings::default());
        match integrator.step(&mut world, h) {
            Err(StepError::DeepPenetration {
                count,
                vertex_body,
                edge_body,
                time,
            }) => {
                assert_eq!((count, vertex_body, edge_body), (2, 1, 0), "{method}");
                assert!((time - h).abs() < 1e-15, "{method}: {time}");
            }
            other => panic!("{method}: expected a deep penetration, got {other:?}"),
        }
        assert_eq!(
            state_bits(&world),
            before,
            "{method}: a failed step changed the world"
        );
        assert_eq!(world.time(), 0.0);
        assert!(world.elements().is_empty());

        // With one halving the step is taken as two halves.
        let mut world = falling_square();
        let mut integrator = Integrator::new(method, NewtonSettings::default());
        integrator.max_halvings = 1;
        let report = integrator.step(&mut world, h).unwrap();
        assert_eq!((report.retries, report.substeps), (1, 2), "{method}: {report:?}");
        assert_eq!(world.time(), 0.5 * h + 0.5 * h);
        assert!(
            state_bits(&world) != before,
            "{method}: the retried step did not move"
        );
        if method == Method::Explicit {
            // The explicit method has no history: the retried step is bitwise two half steps.
            let mut halves = falling_square();
            let mut plain = Integrator::new(method, NewtonSettings::default());
            plain.step(&mut halves, 0.5 * h).unwrap();
            plain.step(&mut halves, 0.5 * h).unwrap();
            assert_eq!(state_bits(&world), state_bits(&halves));
        }
    }
}

/// Flying squares (no gravity, nothing to hit) at the given speeds.
fn flying(speeds: &[f64]) -> World {
    let mut world = World::new(vec![material(0.001)], Vec2::ZERO, DetectionSettings::default()).unwrap();
    for (k, &speed) in speeds.iter().enumerate() {
        let x = k as f64;
        world
            .add_body(body(
                rectangle(x, 0.0, x + 0.02, 0.02),
                BodyKind::Dynamic,
                Vec2::new(speed, 0.0),
            ))
            .unwrap();
    }
    world
}

#[test]
fn the_explicit_method_reports_the_lowest_non_finite_body_in_any_pool() {
    for threads in [1, 2, 8] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            // Bodies 1 and 3 overflow their position in the first step of 1 s at 1e308 m/s...
            let mut world = flying(&[1.0, 1e308, 2.0, 1e308]);
            world.states_mut()[1].position.x = f64::MAX;
            world.states_mut()[3].position.x = f64::MAX;
            let before = state_bits(&world);
            let mut integrator = Integrator::new(Method::Explicit, NewtonSettings::default());
            let error = integrator.step(&mut world, 1.0).unwrap_err();
            assert_eq!(
                error,
                StepError::NonFinite {
                    time: 1.0,
                    body: Some(1)
                },
                "{threads} threads"
            );
            assert_eq!(state_bits(&world), before);
            // ...and a state made non-finite from outside is refused before integrating, at
            // the step's start.
            let mut world = flying(&[1.0, 2.0, 3.0]);
            world.states_mut()[2].angular_velocity = f64::NAN;
            let error = integrator.step(&mut world, 1.0).unwrap_err();
            assert_eq!(
                error,
                StepError::NonFinite {
                    time: 0.0,
                    body: Some(2)
                },
                "{threads} threads"
            );
        });
    }
}

#[test]
fn the_stages_find_then_accept_and_evaluate_the_same_forces_in_every_mode() {
    let mut world = pile();
    let mut integrator = Integrator::new(Method::Explicit, NewtonSettings::default());
    for _ in 0..3000 {
        integrator.step(&mut world, 1e-4).unwrap();
    }
    assert!(world.elements().len() > 5, "the pile must be in contact");
    assert!(world.contacts_are_current());

    // find_contacts on other states does not touch the world: dropping the detection rejects.
    let elements = world.elements().as_slice().to_vec();
    let states_before = world.states().to_vec();
    let mut moved = world.states().to_vec();
    for s in moved.iter_mut().skip(3) {
        s.position.y += 0.003;
    }
    let mut profile = StepProfile::default();
    let detection = world.find_contacts(moved.clone(), &mut profile);
    assert_eq!(detection.states(), moved.as_slice());
    assert_eq!(world.elements().as_slice(), elements.as_slice());
    assert_eq!(world.states(), states_before.as_slice());
    assert_eq!(detection.report.deep_vertices, 0);
    drop(detection);

    // detect_contacts equals find_contacts + synchronize_elements, and after invalidation the
    // next detection finds the same set.
    world.invalidate_contacts();
    assert!(!world.contacts_are_current());
    let report = world.detect_contacts();
    assert!(world.contacts_are_current());
    assert_eq!(report.changes.created + report.changes.destroyed, 0, "{report:?}");
    assert_eq!(world.elements().as_slice(), elements.as_slice());

    // Both evaluation modes give bitwise the same forces; the stiffness one gives one
    // stiffness per element, nonzero where the contact pushes.
    let mut forces_only = Evaluation::default();
    let mut with_stiffness = Evaluation::default();
    let states = world.states().to_vec();
    let t = world.time();
    world.evaluate(&states, t, 1e-4, Jacobians::ForcesOnly, &mut forces_only);
    world.evaluate(
        &states,
        t,
        1e-4,
        Jacobians::Stiffness { alpha: 1e4 },
        &mut with_stiffness,
    );
    assert_eq!(forces_only.body_forces, with_stiffness.body_forces);
    assert_eq!(forces_only.contact_forces, with_stiffness.contact_forces);
    assert_eq!(forces_only.contact_forces.len(), world.elements().len());
    assert_eq!(with_stiffness.stiffness.len(), world.elements().len());
    for (f, k) in with_stiffness
        .contact_forces
        .iter()
        .zip(&with_stiffness.stiffness)
    {
        assert_eq!(f.normal_force > 0.0, k.normal_stiffness > 0.0, "{f:?} {k:?}");
    }
    // Newton's third law across each element, and gravity on the dynamic bodies only: the
    // forces on all bodies sum to the total weight.
    let total: Vec2 = forces_only
        .body_forces
        .iter()
        .fold(Vec2::ZERO, |sum, f| sum + Vec2::new(f[0], f[1]));
    let weight: f64 = world
        .bodies()
        .iter()
        .filter(|b| b.is_dynamic())
        .map(|b| b.mass * G)
        .sum();
    assert!(
        total.x.abs() < 1e-9 * weight && (total.y + weight).abs() < 1e-9 * weight,
        "{total}"
    );
    assert!(forces_only.contact_forces.iter().any(|f| f.normal_force > 0.0));
}
