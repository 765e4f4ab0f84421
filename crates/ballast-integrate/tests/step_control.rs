//! Adaptive step control (`ballast_integrate::StepControl`): after a retried step the
//! integrator stays at the smaller substep until it has gone calmly, then coarsens again, and
//! the caller's step always ends where it asked. A stiff block thrown at a floor so fast that
//! the whole step carries its corners through the detection margin: the impact forces retries,
//! the flight away from the floor lets the step coarsen again.

use ballast_integrate::*;

mod common;
use common::thrown_steel_block;

const K: f64 = 1e9;
const RESTITUTION: f64 = 0.3;
const DEPTH: f64 = 0.002;
const SPEED: f64 = 5.0;

/// The block of `late_arrivals.rs`.
fn thrown_block() -> World {
    thrown_steel_block(K, RESTITUTION, DEPTH, SPEED)
}

/// Each step moves the block by twice the depth of sensitivity, eight times the margin: only
/// an eighth of it (the deepest level) moves a corner less than the margin.
const H: f64 = 2.0 * DEPTH / SPEED;

struct Flight {
    /// Rebound speed over impact speed.
    restitution: f64,
    retries: usize,
    substeps: usize,
    /// The step control's level after each step.
    levels: Vec<u32>,
}

/// Throws the block with Park-full for `steps` steps of [`H`].
fn throw(adaptive: bool, steps: usize) -> (Flight, World, Integrator) {
    let mut world = thrown_block();
    let mut integrator = Integrator::new(Method::Park(JacobianMode::Full), NewtonSettings::default());
    integrator.max_halvings = DEFAULT_MAX_HALVINGS;
    integrator.adaptive = adaptive;
    let mut flight = Flight {
        restitution: 0.0,
        retries: 0,
        substeps: 0,
        levels: Vec::new(),
    };
    for n in 1..=steps {
        let report = integrator.step(&mut world, H).unwrap();
        flight.retries += report.retries;
        flight.substeps += report.substeps;
        flight.levels.push(integrator.step_control().level);
        // The caller's step ends where it asked, whatever the substeps were.
        let t = world.time();
        assert!(
            (t - n as f64 * H).abs() <= 1e-12 * n as f64 * H,
            "step {n} ends at t = {t}, not {}",
            n as f64 * H
        );
        let s = world.states()[1];
        if flight.restitution == 0.0 && s.position.y - 0.025 > 0.0015 && s.velocity.y > 0.0 {
            flight.restitution = s.velocity.y / SPEED;
        }
    }
    (flight, world, integrator)
}

#[test]
fn after_a_retry_the_step_stays_subdivided_and_coarsens_again_in_flight() {
    let (flight, _, _) = throw(true, 400);
    let first_retry = flight
        .levels
        .iter()
        .position(|&l| l > 0)
        .expect("the impact forced a retry");
    // The level held for the next step: it was not the whole step again at once.
    assert!(
        flight.levels[first_retry + 1] > 0,
        "levels {:?}",
        &flight.levels[..first_retry + 4]
    );
    // In flight, after the rebound, the whole step came back.
    assert_eq!(flight.levels.last(), Some(&0), "levels {:?}", flight.levels);
    assert!(flight.restitution > 0.0, "the block rebounded");
    // Park damps what its step does not resolve: never livelier than the law.
    assert!(
        flight.restitution <= RESTITUTION + 0.02,
        "e = {}",
        flight.restitution
    );
}

#[test]
fn the_plain_retry_returns_to_the_whole_step_mid_impact_and_the_adaptive_one_does_not() {
    let (adaptive, _, _) = throw(true, 400);
    let (plain, _, _) = throw(false, 400);
    assert!(
        plain.levels.iter().all(|&l| l == 0),
        "the plain retry keeps no level"
    );
    // One impact: each finds the deepest level it needs once (a retry per level).
    assert_eq!(adaptive.retries, DEFAULT_MAX_HALVINGS as usize);
    assert_eq!(plain.retries, DEFAULT_MAX_HALVINGS as usize);
    // The adaptive control stays subdivided for its patience after the impact, the plain one
    // returns to the whole step at once ...
    assert!(
        adaptive.substeps > plain.substeps + StepControl::MIN_PATIENCE as usize,
        "substeps: adaptive {}, plain {}",
        adaptive.substeps,
        plain.substeps
    );
    // ... while the block is still in contact, at h omega = 5.7. The law says 0.24 for this
    // flat block (the fitted zeta acts as sqrt(2) zeta on two corners, docs/dynamics.md
    // section 3); the adaptive control, at substeps of h omega 0.7-1.4, gives 0.31 (Park a
    // little livelier than the law where a contact spans two steps); the plain retry 0.62 (1.01
    // with the dashpot ramp of before). It is the kept small step that matters: the adaptive
    // control with a restart of Park at each change of level instead of the carried history
    // passes this too (tried).
    let law = ballast_contact::material::restitution(
        std::f64::consts::SQRT_2
            * ballast_contact::material::damping_ratio_for_restitution(
                RESTITUTION,
                ballast_contact::DASHPOT_CAP,
            )
            .unwrap(),
        ballast_contact::DASHPOT_CAP,
    );
    assert!((law - 0.236).abs() < 0.001, "the law's flat-block e = {law}");
    assert!(
        (adaptive.restitution - law).abs() < 0.1,
        "e = {} adaptive, law {law}",
        adaptive.restitution
    );
    assert!(
        plain.restitution > law + 0.3,
        "e = {} plain, law {law}",
        plain.restitution
    );
}

#[test]
fn the_step_control_is_part_of_the_restored_history() {
    // Stop in the middle of the impact, where the level is above 0.
    let (impact, _, _) = throw(true, 400);
    let first_retry = impact.levels.iter().position(|&l| l > 0).unwrap();
    let (flight, world, integrator) = throw(true, first_retry + 1);
    let level = *flight.levels.last().unwrap();
    assert!(level > 0, "levels {:?}", flight.levels);
    let history = integrator.history();
    let mut continued = (world.clone(), integrator);
    let mut restored = (world, {
        let mut other = Integrator::new(Method::Park(JacobianMode::Full), NewtonSettings::default());
        other.max_halvings = DEFAULT_MAX_HALVINGS;
        other.adaptive = true;
        other.restore_history(history);
        other
    });
    assert_eq!(restored.1.step_control(), continued.1.step_control());
    for _ in 0..60 {
        continued.1.step(&mut continued.0, H).unwrap();
        restored.1.step(&mut restored.0, H).unwrap();
    }
    let bits = |w: &World| -> Vec<u64> {
        w.states()
            .iter()
            .flat_map(|s| {
                [
                    s.position.x.to_bits(),
                    s.position.y.to_bits(),
                    s.velocity.y.to_bits(),
                ]
            })
            .collect()
    };
    assert_eq!(bits(&restored.0), bits(&continued.0), "the restored run differs");
}
