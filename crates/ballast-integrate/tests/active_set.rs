//! The frozen active set (docs/dynamics.md, "Newton"): a block sliding to a stop on a floor
//! within one large Park step. With the friction status chosen afresh at every iterate, the
//! iteration overshoots the sliding velocity across zero, the sliding force flips with it, and
//! Newton cycles between the two directions; holding the status while iterating and holding a
//! reversed contact sticking solves the step.

use ballast_contact::NormalDamping;
use ballast_geom::Vec2;
use ballast_integrate::*;

mod common;
use common::{body, rectangle};

const G: f64 = 9.81;
const K: f64 = 1e6;
const FRICTION: f64 = 0.5;

/// A 50 x 100 mm block resting at its static sink on a fixed floor, sliding at `speed`.
fn sliding_block(speed: f64) -> (World, f64) {
    let material = common::stone(2600.0, K, NormalDamping::Restitution(0.5), FRICTION, 0.01);
    let detection = DetectionSettings::for_method(Method::Park(JacobianMode::Full));
    let mut world = World::new(vec![material], Vec2::new(0.0, -G), detection).unwrap();
    world
        .add_body(body(rectangle(-1.0, -0.2, 1.0, 0.0), BodyKind::Fixed, Vec2::ZERO))
        .unwrap();
    let mass = 2600.0 * 0.05 * 0.1;
    let sink = mass * G / (2.0 * K);
    world
        .add_body(body(
            rectangle(-0.025, -sink, 0.025, 0.1 - sink),
            BodyKind::Dynamic,
            Vec2::new(speed, 0.0),
        ))
        .unwrap();
    // omega of the block on its two corner contacts.
    (world, (2.0 * K / mass).sqrt())
}

/// Runs `steps` Park-full steps of `h omega = h_omega` without retries.
fn run(active_set: bool, h_omega: f64, steps: usize) -> (Result<(), StepError>, World) {
    let (mut world, omega) = sliding_block(0.01);
    let settings = NewtonSettings {
        active_set,
        ..NewtonSettings::default()
    };
    let mut integrator = Integrator::new(Method::Park(JacobianMode::Full), settings);
    let h = h_omega / omega;
    for _ in 0..steps {
        if let Err(e) = integrator.step(&mut world, h) {
            return (Err(e), world);
        }
    }
    (Ok(()), world)
}

#[test]
fn a_block_sliding_to_a_stop_within_a_step_is_solved_with_the_status_held() {
    let (outcome, world) = run(true, 3.0, 30);
    outcome.expect("Park-full at h omega = 3 with the frozen active set");
    let block = world.states()[1];
    // It stopped (sticking) after sliding at most v0^2 / (2 mu g) = 10 um, plus what the
    // tangential spring yields.
    assert!(
        block.velocity.x.abs() < 1e-4,
        "still sliding at {} m/s",
        block.velocity.x
    );
    assert!(
        block.position.x > 0.0 && block.position.x < 1e-4,
        "x = {}",
        block.position.x
    );
}

#[test]
fn without_the_active_set_the_same_step_cycles() {
    // The finding the active set answers: the plain iteration does not converge here.
    let (outcome, _) = run(false, 3.0, 30);
    assert!(
        matches!(outcome, Err(StepError::NewtonFailed { .. })),
        "expected Newton to fail without the active set, got {outcome:?}"
    );
}

/// Runs the thrown pile of `common::throw_pile` for `steps` Park-Krylov steps of 3e-4 s with
/// `early` early active-set updates: the states and the Newton iterations and retries.
fn thrown_pile(early: usize, steps: usize, residual_tolerance: f64) -> (World, usize, usize) {
    let material = common::stone(2700.0, 2e6, NormalDamping::Restitution(0.5), 0.6, 0.004);
    let method = Method::Park(JacobianMode::Krylov);
    let mut world = World::new(
        vec![material],
        Vec2::new(0.0, -G),
        DetectionSettings::for_method(method),
    )
    .unwrap();
    common::throw_pile(&mut world);
    let settings = NewtonSettings {
        early_status_updates: early,
        residual_tolerance,
        ..NewtonSettings::default()
    };
    let mut integrator = Integrator::new(method, settings);
    for _ in 0..steps {
        integrator.step(&mut world, 3e-4).unwrap();
    }
    let p = integrator.profile();
    (world, p.newton_iterations, p.retries)
}

/// Choosing the statuses again at the first iterates (`early_status_updates`) saves the solves
/// to convergence on the predictor's statuses that the check would discard: fewer Newton
/// iterations on a pile whose contacts open, close and slide, and the same solution (both
/// iterations are converged tightly, so their states agree far below a stone's motion).
#[test]
fn an_early_status_update_saves_iterations_and_finds_the_same_solution() {
    let early = NewtonSettings::default().early_status_updates;
    assert!(early > 0);
    let (with, iterations_with, retries_with) = thrown_pile(early, 150, 1e-7);
    let (without, iterations_without, retries_without) = thrown_pile(0, 150, 1e-7);
    assert_eq!((retries_with, retries_without), (0, 0));
    assert!(
        (iterations_with as f64) < 0.9 * iterations_without as f64,
        "{iterations_with} Newton iterations with the early update, {iterations_without} without"
    );
    let largest_difference = with
        .states()
        .iter()
        .zip(without.states())
        .map(|(a, b)| (a.position - b.position).length())
        .fold(0.0, f64::max);
    assert!(
        largest_difference < 1e-9,
        "states differ by {largest_difference} m"
    );
}
