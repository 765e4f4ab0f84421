//! Late arrivals (`ballast_integrate::LateArrivals`): a Park step that moves a vertex past the
//! detection margin and into its edge lets the contact start a step late. A stiff block thrown
//! at a floor so fast that one step carries its corners through the margin: with the retry on,
//! those steps are retried as halves until the corners' elements exist before they touch; with
//! it off the late arrivals are counted.
//!
//! (With the dashpot ramped in over a fixed depth, the late arrivals also made the rebound
//! livelier, 0.05 and more; with the capped dashpot, which is zero at first touch whatever the
//! rate, they do not: e = 0.604 without the retry, 0.611 with it. Both are far above the law's
//! 0.24 for this flat block, because after the retried arrival the plain retry goes back to
//! 1.5 steps per contact; keeping the step small through the impact is the adaptive step
//! control's job, tests/step_control.rs.)

use ballast_integrate::*;

mod common;
use common::thrown_steel_block;

const K: f64 = 1e9;
const RESTITUTION: f64 = 0.3;
const DEPTH: f64 = 0.002;
const SPEED: f64 = 5.0;

/// A 0.1 x 0.05 m steel block, flat, 1.7 mm above a fixed floor (so that a step of 1 mm ends
/// 0.7 mm above it, outside the 0.5 mm margin, and the next 0.3 mm inside), moving down at [`SPEED`], no
/// gravity; and its contact frequency on its two corners.
fn thrown_block() -> (World, f64) {
    let world = thrown_steel_block(K, RESTITUTION, DEPTH, SPEED);
    let mass = 7850.0 * 0.1 * 0.05;
    (world, (2.0 * K / mass).sqrt())
}

struct Throw {
    late_arrivals: usize,
    deepest: f64,
    retries: usize,
}

/// Throws the block with Park-full at `h omega = 1.4` (each step moves it 0.5 d, twice the
/// margin) until it rebounds.
fn throw(retry_late_arrivals: bool) -> Throw {
    let (mut world, omega) = thrown_block();
    let mut integrator = Integrator::new(Method::Park(JacobianMode::Full), NewtonSettings::default());
    integrator.max_halvings = DEFAULT_MAX_HALVINGS;
    integrator.retry_late_arrivals = retry_late_arrivals;
    let h = 0.5 * DEPTH / SPEED;
    assert!((h * omega - 1.43).abs() < 0.01, "h omega = {}", h * omega);
    let mut out = Throw {
        late_arrivals: 0,
        deepest: 0.0,
        retries: 0,
    };
    for _ in 0..200 {
        let report = integrator.step(&mut world, h).unwrap();
        out.late_arrivals += report.late_arrivals;
        out.deepest = out.deepest.max(report.deepest_late_arrival);
        out.retries += report.retries;
        let s = world.states()[1];
        if s.position.y - 0.025 > 0.0015 && s.velocity.y > 0.0 {
            return out;
        }
    }
    panic!("the block did not rebound");
}

#[test]
fn a_contact_that_would_arrive_within_a_step_is_retried_until_its_element_exists() {
    let retried = throw(true);
    assert_eq!(retried.late_arrivals, 0, "every late arrival was retried");
    assert!(retried.retries > 0, "the impact step was retried as halves");
}

#[test]
fn without_the_retry_late_arrivals_are_counted() {
    let accepted = throw(false);
    assert_eq!(accepted.late_arrivals, 2, "both bottom corners arrive late");
    assert!(
        accepted.deepest > 0.0 && accepted.deepest < 1.0,
        "deepest {}",
        accepted.deepest
    );
}
