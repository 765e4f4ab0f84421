//! Quick physical checks of the step loop (the full validation suite is `cargo xtask validate`).

use ballast_contact::NormalDamping;
use ballast_geom::{Polygon, Vec2};
use ballast_integrate::*;

mod common;

fn material(k: f64, damping: NormalDamping, friction: f64) -> Material {
    common::stone(2600.0, k, damping, friction, 0.01)
}

fn block_on_floor(method: Method, k: f64, gravity: f64) -> (World, Integrator, f64) {
    let mut world = World::new(
        vec![material(k, NormalDamping::Coefficient(0.0), 0.0)],
        Vec2::new(0.0, -gravity),
        DetectionSettings::default(),
    )
    .unwrap();
    let floor = Polygon::try_new(vec![
        Vec2::new(-1.0, -0.2),
        Vec2::new(1.0, -0.2),
        Vec2::new(1.0, 0.0),
        Vec2::new(-1.0, 0.0),
    ])
    .unwrap();
    world
        .add_body(BodyDef {
            shape: floor,
            material: 0,
            kind: BodyKind::Fixed,
            velocity: Vec2::ZERO,
            angular_velocity: 0.0,
            applied_force: Vec2::ZERO,
            exciter: None,
        })
        .unwrap();
    let (w, hgt) = (0.05, 0.1);
    let mass = 2600.0 * w * hgt;
    let sink = 1.5 * mass * gravity / (2.0 * k);
    let block = Polygon::try_new(vec![
        Vec2::new(-w / 2.0, -sink),
        Vec2::new(w / 2.0, -sink),
        Vec2::new(w / 2.0, hgt - sink),
        Vec2::new(-w / 2.0, hgt - sink),
    ])
    .unwrap();
    world
        .add_body(BodyDef {
            shape: block,
            material: 0,
            kind: BodyKind::Dynamic,
            velocity: Vec2::ZERO,
            angular_velocity: 0.0,
            applied_force: Vec2::ZERO,
            exciter: None,
        })
        .unwrap();
    let omega = (2.0 * k / mass).sqrt();
    (world, Integrator::new(method, NewtonSettings::default()), omega)
}

#[test]
fn block_oscillates_on_its_two_contacts_at_the_analytic_frequency() {
    for method in [
        Method::Explicit,
        Method::Park(JacobianMode::Block),
        Method::Park(JacobianMode::Full),
        Method::Park(JacobianMode::None),
    ] {
        let (mut world, mut integrator, omega) = block_on_floor(method, 1e6, 9.81);
        let h = 0.02 / omega;
        let y0 = world.states()[1].position.y;
        let mass = world.bodies()[1].mass;
        let amplitude = 0.5 * mass * 9.81 / (2.0 * 1e6);
        let y_eq = y0 + amplitude;
        let steps = (std::f64::consts::TAU / omega / h).round() as usize * 3;
        let mut max_err: f64 = 0.0;
        for n in 1..=steps {
            integrator
                .step(&mut world, h)
                .unwrap_or_else(|e| panic!("{method}: {e}"));
            let t = n as f64 * h;
            let exact = y_eq - amplitude * (omega * t).cos();
            max_err = max_err.max((world.states()[1].position.y - exact).abs());
        }
        assert_eq!(world.elements().len(), 2, "{method}");
        println!("{method}: max error {:.3e} of amplitude", max_err / amplitude);
        // Symplectic Euler's staggered start costs O(h omega) in amplitude; Park's period
        // elongation (h omega)^2 / 6 per radian gives about 1.3e-3 after three periods.
        let tolerance = if method == Method::Explicit { 2e-2 } else { 3e-3 };
        assert!(
            max_err < tolerance * amplitude,
            "{method}: max error {max_err} m (mass {mass})"
        );
    }
}
