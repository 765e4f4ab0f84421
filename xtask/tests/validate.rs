//! The quick validation suite as tests: each case of `cargo xtask validate --quick` is one test
//! that fails when any of its checks does (the checks compare simulated figures with closed
//! forms, see docs/validation.md).
//!
//! At the end, `known_*` tests reproduce simulator problems found while writing the suite: three
//! were bugs and are fixed (the tests stay as regressions); one is a limitation of creating an
//! element at the end of the step, `#[ignore]`d and run with `-- --ignored`.

use ballast_contact::material::{ContactLaw, DASHPOT_CAP, restitution};
use ballast_contact::{BodyState, ContactGeometry, ContactInput, NormalDamping, contact_force};
use ballast_geom::Vec2;
use ballast_integrate::{Integrator, JacobianMode, Method, NewtonSettings, StepError};
use xtask::scenes::{self, ContactParams};
use xtask::validate::{self, CaseReport, Mode};

fn assert_passes(report: anyhow::Result<CaseReport>) {
    let report = report.expect("the case ran");
    let failed: Vec<String> = report
        .checks
        .iter()
        .filter(|c| !c.passes())
        .map(|c| {
            format!(
                "{}: measured {} vs {} ({})",
                c.case, c.measured, c.reference, c.tolerance
            )
        })
        .collect();
    assert!(!report.checks.is_empty(), "no checks");
    assert!(
        failed.is_empty(),
        "failed checks:\n{}\nnotes:\n{}",
        failed.join("\n"),
        report.notes.join("\n")
    );
}

#[test]
fn oscillator_converges_with_order_two_and_stays_bounded_at_large_steps() {
    assert_passes(validate::oscillator(Mode::Quick));
}

#[test]
fn explicit_stability_limit_is_two() {
    assert_passes(validate::explicit_limit(Mode::Quick));
}

#[test]
fn restitution_and_contact_duration_match_the_laws_own_relation() {
    assert_passes(validate::restitution(Mode::Quick));
}

#[test]
fn block_slides_and_sticks_on_an_incline() {
    assert_passes(validate::incline(Mode::Quick));
}

#[test]
fn resting_block_sinks_by_the_static_penetration() {
    assert_passes(validate::resting(Mode::Quick));
}

#[test]
fn energy_is_conserved_by_elastic_stones_in_a_box() {
    assert_passes(validate::energy_box(Mode::Quick));
}

#[test]
fn newton_modes_agree_on_a_stack() {
    assert_passes(validate::stack_newton(Mode::Quick));
}

#[test]
fn checks_can_fail() {
    // The verdict comes from the numbers: a NaN or an out-of-tolerance figure fails.
    let bad = validate::Check {
        case: "x".into(),
        reference: 1.0,
        measured: 1.2,
        tolerance: validate::Tolerance::Relative(0.1),
    };
    assert!(!bad.passes());
    let nan = validate::Check {
        measured: f64::NAN,
        tolerance: validate::Tolerance::AtMost(1.0),
        ..bad.clone()
    };
    assert!(!nan.passes());
    let good = validate::Check {
        measured: 1.05,
        ..bad
    };
    assert!(good.passes());
}

#[test]
fn stability_sweep_finds_the_explicit_limit_of_the_impact() {
    // `cargo xtask stability` on the impact scene only. Linear theory brackets the explicit
    // method's limit: every `h omega` below the damped limit 2 (sqrt(1 + zeta^2) - zeta) = 1.31
    // (zeta = 0.40 for e = 0.5) is stable, and an undamped oscillator is unstable above 2
    // (damping only lowers that). The impact lasts a few steps, too few for an instability just
    // above 1.31 to grow, so the sweep finds the limit between the two: measured 1.467 stable,
    // 1.600 failed (the bisection's bracket), asserted to within 5 %.
    let setups = xtask::stability::setups(true).expect("scenes");
    let impact = setups.iter().find(|s| s.name == "impact").expect("impact scene");
    let (limit, trials) = xtask::stability::sweep(impact, Method::Explicit, &mut |_| {});
    let stable = limit.stable.expect("a stable step");
    let failed = limit.failed.expect("a failed step below the cap");
    assert!(stable.h < failed.h);
    assert!(
        stable.h_omega >= 1.31 && failed.h_omega <= 2.0,
        "theory: stable {} below 1.31 or failed {} above 2 ({} trials)",
        stable.h_omega,
        failed.h_omega,
        trials.len()
    );
    assert!(
        (stable.h_omega - 1.467).abs() <= 0.05 * 1.467 && (failed.h_omega - 1.6).abs() <= 0.05 * 1.6,
        "largest stable h omega {}, smallest failed {}: measured 1.467 and 1.600",
        stable.h_omega,
        failed.h_omega
    );
}

// ---------------------------------------------------------------------------------------------
// Regressions of simulator bugs found by the suite (fixed), and one known limitation (ignored).
// ---------------------------------------------------------------------------------------------

/// A vertex `gap` m outside a horizontal edge, approaching it at `speed` m/s.
fn approaching(gap: f64, speed: f64) -> (ContactGeometry, BodyState, BodyState) {
    let geometry = ContactGeometry {
        vertex_local: Vec2::ZERO,
        edge_start_local: Vec2::new(1.0, 0.0),
        // Edge from (1, 0) to (-1, 0): outward normal (t.y, -t.x) = (0, 1), pointing up.
        edge_direction_local: Vec2::new(-1.0, 0.0),
    };
    let vertex = BodyState {
        position: Vec2::new(0.0, gap),
        velocity: Vec2::new(0.0, -speed),
        ..Default::default()
    };
    (geometry, vertex, BodyState::default())
}

/// Regression (fixed: the normal force is gated on `delta > 0`). Was a bug in
/// crates/ballast-contact/src/force_law.rs, `force_from_kinematics`: the normal
/// force `max(0, k_n delta + c_n delta')` is not gated on `delta > 0`, so with a cell margin
/// (`DetectionSettings::margin_fraction > 0`, documented as "zero force until they do [touch]")
/// a vertex approaching faster than `k_n |delta| / c_n` is pushed back before it touches. In the
/// corner drop this lowered `e` by 0.03 at zeta = 0.5. Gating alone made the force
/// discontinuous at `delta = 0` (a jump of `c_n delta'`), which stalled Newton; the dashpot is
/// now also capped at the spring force (`ballast_contact::DASHPOT_CAP`), so the force is
/// continuous there.
#[test]
fn known_dashpot_pushes_a_vertex_that_has_not_touched() {
    let law = ContactLaw {
        normal_stiffness: 1e6,
        normal_damping: 1000.0,
        ..Default::default()
    };
    // 0.1 mm outside, approaching at 1 m/s: k delta + c delta' = -100 + 1000 = 900 N.
    let (geometry, vertex, edge) = approaching(1e-4, 1.0);
    let f = contact_force(&ContactInput::new(&law, &geometry, 0.0, 1e-4, &vertex, &edge));
    assert!(f.depth < 0.0, "the vertex is outside: depth {}", f.depth);
    assert_eq!(f.normal_force, 0.0, "no force before touching");
}

/// Regression (fixed: the reset is `xi = -(F_t + c_t v_t) / k_t`). Was a bug in force_law.rs,
/// sliding branch: on slip the spring is reset to
/// `xi = -sign(F_t*) mu F_n / k_t`, attributing the whole capped force to the spring even when
/// the dashpot `c_t v_t` carried part of it. Luding (2008) (and LAMMPS' granular history) reset
/// it so that the capped force is reproduced by spring *and* dashpot:
/// `-k_t xi - c_t v_t = F_t`, i.e. `xi = -(F_t + c_t v_t) / k_t`. With `c_t > 0` the spring then
/// stores more than friction left, and a block on an incline that slipped at one corner during
/// its start transient settles 5 % short of `m g sin(beta) / sum(k_t)` (mu = 0.5, beta = 20 deg;
/// the validation uses mu = 0.8 to stay clear of it).
#[test]
fn known_spring_reset_ignores_the_tangential_dashpot() {
    let law = ContactLaw {
        normal_stiffness: 1e6,
        normal_damping: 0.0,
        tangential_stiffness: 5e5,
        tangential_damping: 2000.0,
        friction: 0.5,
        dashpot_cap: f64::INFINITY,
    };
    // 1 mm deep (F_n = 1000 N, cap 500 N), sliding along the edge at 0.5 m/s.
    let (geometry, mut vertex, edge) = approaching(-1e-3, 0.0);
    vertex.velocity = Vec2::new(-0.5, 0.0);
    let f = contact_force(&ContactInput::new(&law, &geometry, 0.0, 1e-3, &vertex, &edge));
    assert_eq!(f.mode, ballast_contact::FrictionMode::Sliding);
    let reproduced = -law.tangential_stiffness * f.spring - law.tangential_damping * f.sliding_velocity;
    assert!(
        (reproduced - f.tangential_force).abs() <= 1e-9 * f.tangential_force.abs(),
        "spring + dashpot give {reproduced} N after the reset, the capped force is {} N",
        f.tangential_force
    );
}

/// Regression (fixed: the deep vertex's owner is reported). Was a bug in
/// crates/ballast-integrate/src/world.rs, `find_contacts`: a deep vertex is reported
/// as the heap pair `(a, b)` with `a < b`, not as `(vertex body, edge body)` as
/// `DetectionReport::deep_pair` and `StepError::DeepPenetration` document. Here the stone's
/// corner (body 1) goes deep into the floor (body 0); the error names body 0 as the vertex body.
#[test]
fn known_deep_penetration_names_the_vertex_body() {
    let contact = ContactParams::elastic(1e6, 0.01);
    // 1 m/s with h = 20 ms: the corner ends the first step 2 cm deep (d = 1 cm).
    let mut scene = scenes::corner_drop(&contact, 0.05, 0.001, 1.0).expect("scene");
    let mut integrator = Integrator::new(Method::Explicit, NewtonSettings::default());
    match integrator.step(&mut scene.world, 0.02) {
        Err(StepError::DeepPenetration {
            vertex_body,
            edge_body,
            ..
        }) => assert_eq!(
            (vertex_body, edge_body),
            (scene.stone, 0),
            "the stone's corner went into the floor"
        ),
        other => panic!("expected a deep penetration, got {other:?}"),
    }
}

/// Regression (fixed: Park detects with an outward cell margin, and the dashpot is capped at the
/// spring force). With the paper's cells (no margin) a contact element existed only from the end
/// of the step in which its vertex entered, so the force of the first fraction of a step was
/// lost: Park's restitution error was first order in `h`, up to +0.023 at 50 steps per contact
/// (zeta = 0.5), and the brief's "within 0.01 from 50 steps per contact" held only from about
/// 120 steps. With the margin and the dashpot ramp it was 0.0072; with the cap it is 0.0004
/// (`cargo xtask validate`), judged here at 0.002.
#[test]
fn park_restitution_within_0_002_at_50_steps_per_contact() {
    let zeta = 0.5;
    let mass = scenes::corner_drop(&ContactParams::elastic(1e6, 0.01), 0.05, 0.0, 0.0)
        .expect("scene")
        .mass;
    let damping = NormalDamping::Coefficient(2.0 * zeta * (1e6 * mass).sqrt());
    let e_ref = restitution(zeta, DASHPOT_CAP);
    let worst = validate::worst_impact(Method::Park(JacobianMode::Block), damping, zeta, e_ref, 50.0)
        .expect("ran")
        .expect("no step error");
    assert!(
        (worst.restitution - e_ref).abs() <= 0.002,
        "e = {} against {e_ref}",
        worst.restitution
    );
}
