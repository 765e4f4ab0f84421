//! Dashpots fitted to the explicit step (`World::fit_dashpots_to_step`,
//! `ballast_contact::step_fitted_damping`): a 5 cm square dropped corner first onto a fixed
//! floor (one contact through its centroid, `m_eff = m`), no gravity, frictionless, integrated
//! explicitly at 10 steps per contact duration, touching at four phases of a step. With the
//! dashpot fitted to the step the rebound is the requested restitution within 0.01 at every
//! phase; with the continuous law's fit it comes back livelier, the more so the heavier the
//! damping.

use ballast_contact::material::{contact_duration, damping_ratio_for_restitution};
use ballast_contact::{DASHPOT_CAP, NormalDamping};
use ballast_geom::{Polygon, Vec2};
use ballast_integrate::*;

mod common;
use common::{body, rectangle, stone};

const K: f64 = 1e6;
const SIDE: f64 = 0.05;
const SPEED: f64 = 0.5;
const STEPS_PER_CONTACT: f64 = 10.0;

/// The rebound speed over the approach speed of the corner drop with restitution `e`, the
/// corner touching at `phase` of the third step, the dashpots fitted to the step or not.
fn rebound(e: f64, phase: f64, fitted: bool) -> f64 {
    let material = stone(2600.0, K, NormalDamping::Restitution(e), 0.0, 0.005);
    let mut world = World::new(
        vec![material],
        Vec2::ZERO,
        DetectionSettings::for_method(Method::Explicit),
    )
    .unwrap();
    world
        .add_body(body(rectangle(-1.0, -0.1, 1.0, 0.0), BodyKind::Fixed, Vec2::ZERO))
        .unwrap();
    let r = SIDE / std::f64::consts::SQRT_2;
    let mass = 2600.0 * SIDE * SIDE;
    let zeta = damping_ratio_for_restitution(e, DASHPOT_CAP).unwrap();
    let h = contact_duration(zeta, DASHPOT_CAP) / (K / mass).sqrt() / STEPS_PER_CONTACT;
    let y = r + (2.0 + phase) * SPEED * h;
    let square = Polygon::try_new(vec![
        Vec2::new(0.0, y - r),
        Vec2::new(r, y),
        Vec2::new(0.0, y + r),
        Vec2::new(-r, y),
    ])
    .unwrap();
    world
        .add_body(body(square, BodyKind::Dynamic, Vec2::new(0.0, -SPEED)))
        .unwrap();
    world.fit_dashpots_to_step(fitted.then_some(h));
    let mut integrator = Integrator::new(Method::Explicit, NewtonSettings::default());
    let mut touched = false;
    for _ in 0..(10.0 * STEPS_PER_CONTACT) as usize {
        integrator.step(&mut world, h).unwrap();
        touched |= !world.elements().is_empty();
        if touched && world.elements().is_empty() {
            return world.states()[1].velocity.y / SPEED;
        }
    }
    panic!("e {e}, phase {phase}: the square did not rebound");
}

const PHASES: [f64; 4] = [0.02, 0.27, 0.52, 0.77];

#[test]
fn fitted_to_the_step_the_rebound_is_the_requested_restitution_at_ten_steps_per_contact() {
    for e in [0.9, 0.7, 0.5, 0.3] {
        for phase in PHASES {
            let got = rebound(e, phase, true);
            assert!((got - e).abs() <= 0.01, "e {e}, phase {phase}: {got}");
        }
    }
}

#[test]
fn fitted_to_the_continuous_law_a_heavily_damped_rebound_is_livelier() {
    let mean = |fitted: bool| PHASES.iter().map(|&p| rebound(0.3, p, fitted)).sum::<f64>() / 4.0;
    let (continuous, fitted) = (mean(false), mean(true));
    assert!(continuous - 0.3 > 0.007, "continuous fit: {continuous}");
    assert!((fitted - 0.3).abs() < 0.003, "step fit: {fitted}");
}

#[test]
fn the_fit_follows_the_step_and_can_be_undone() {
    // A live element's dashpot is sized again when the fit is set and when it is undone.
    let material = stone(2600.0, K, NormalDamping::Restitution(0.3), 0.0, 0.005);
    let mut world = World::new(
        vec![material],
        Vec2::ZERO,
        DetectionSettings::for_method(Method::Explicit),
    )
    .unwrap();
    world
        .add_body(body(rectangle(-1.0, -0.1, 1.0, 0.0), BodyKind::Fixed, Vec2::ZERO))
        .unwrap();
    // A block resting 0.1 mm deep on the floor: two live elements.
    world
        .add_body(body(
            rectangle(-0.05, -1e-4, 0.05, 0.05),
            BodyKind::Dynamic,
            Vec2::ZERO,
        ))
        .unwrap();
    world.detect_contacts();
    let dashpot = |world: &World| world.elements().as_slice()[0].law.normal_damping;
    let continuous = dashpot(&world);
    assert!(continuous > 0.0 && world.elements().len() == 2);
    assert_eq!(world.dashpot_step(), None);
    let h = 0.4 / (K / (2600.0 * 0.1 * 0.05)).sqrt();
    world.fit_dashpots_to_step(Some(h));
    assert_eq!(world.dashpot_step(), Some(h));
    assert!(
        dashpot(&world) > 1.01 * continuous,
        "{} against {continuous}",
        dashpot(&world)
    );
    world.fit_dashpots_to_step(None);
    assert_eq!(world.dashpot_step(), None);
    assert_eq!(dashpot(&world), continuous);
}
