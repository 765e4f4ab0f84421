//! Density (mass) scaling: the inertia of Newton's law is `s` times the mass, the weight is
//! not. A free fall therefore accelerates at `g / s`; a block resting on a floor presses on it
//! with its real weight; the kinetic energy reported uses the real mass.

use ballast_contact::NormalDamping;
use ballast_geom::{Polygon, Vec2};
use ballast_integrate::*;

mod common;

fn material() -> Material {
    common::stone(2600.0, 1e8, NormalDamping::Restitution(0.3), 0.6, 0.005)
}

fn block(x0: f64, y0: f64, w: f64, h: f64, kind: BodyKind) -> BodyDef {
    let shape = Polygon::try_new(vec![
        Vec2::new(x0, y0),
        Vec2::new(x0 + w, y0),
        Vec2::new(x0 + w, y0 + h),
        Vec2::new(x0, y0 + h),
    ])
    .unwrap();
    BodyDef::new(shape, 0, kind)
}

fn world(scaling: f64) -> World {
    let mut world = World::new(
        vec![material()],
        Vec2::new(0.0, -9.81),
        DetectionSettings::default(),
    )
    .unwrap();
    world.set_density_scaling(scaling);
    world
}

const METHODS: [Method; 2] = [Method::Explicit, Method::Park(JacobianMode::Block)];

#[test]
fn a_free_fall_accelerates_at_g_over_the_scaling() {
    for method in METHODS {
        for scaling in [1.0, 4.0, 100.0] {
            let mut world = world(scaling);
            world
                .add_body(block(0.0, 0.0, 0.1, 0.05, BodyKind::Dynamic))
                .unwrap();
            let y0 = world.states()[0].position.y;
            let mut integrator = Integrator::new(method, NewtonSettings::default());
            let (h, steps) = (1e-3, 200);
            for _ in 0..steps {
                integrator.step(&mut world, h).unwrap();
            }
            let t = h * steps as f64;
            let drop = y0 - world.states()[0].position.y;
            let expected = 0.5 * 9.81 / scaling * t * t;
            // Symplectic Euler falls h g t / 2 further than the exact parabola.
            let tolerance = 0.5 * 9.81 / scaling * h * t + 1e-12;
            assert!(
                (drop - expected).abs() <= tolerance,
                "{method}, s = {scaling}: fell {drop} m, expected {expected} m"
            );
            // Kinetic energy with the real mass: m v^2 / 2 at v = g t / s.
            let mass = world.bodies()[0].mass;
            let v = world.states()[0].velocity.y;
            assert!((world.kinetic_energy() - 0.5 * mass * v * v).abs() <= 1e-12 * mass);
            assert!(
                (v + 9.81 / scaling * t).abs() < 1e-6 * 9.81 * t,
                "{method}, s = {scaling}: v = {v} m/s"
            );
        }
    }
}

#[test]
fn a_block_at_rest_on_a_floor_presses_with_its_real_weight() {
    for method in METHODS {
        let scaling = 100.0;
        let mut world = world(scaling);
        world
            .add_body(block(-0.5, -0.2, 1.0, 0.2, BodyKind::Fixed))
            .unwrap();
        world
            .add_body(block(-0.05, 1e-5, 0.1, 0.05, BodyKind::Dynamic))
            .unwrap();
        let weight = world.bodies()[1].mass * 9.81;
        let mut integrator = Integrator::new(method, NewtonSettings::default());
        integrator.max_halvings = ballast_integrate::DEFAULT_MAX_HALVINGS;
        // With s = 100 the contact's period is 10 times longer: 1e-4 s is 0.12 of it.
        let h = 1e-4;
        for _ in 0..3000 {
            integrator.step(&mut world, h).unwrap();
        }
        let mut evaluation = Evaluation::default();
        world.evaluate(
            world.states(),
            world.time(),
            h,
            Jacobians::ForcesOnly,
            &mut evaluation,
        );
        let carried: f64 = evaluation.contact_forces.iter().map(|f| f.force.y.abs()).sum();
        assert!(
            (carried - weight).abs() < 0.01 * weight,
            "{method}: the floor carries {carried} N of a {weight} N weight"
        );
    }
}

#[test]
fn scaling_set_after_contacts_formed_sizes_their_dashpots_for_the_scaled_mass() {
    let mut world = world(1.0);
    world
        .add_body(block(-1.0, -0.2, 2.0, 0.2, BodyKind::Fixed))
        .unwrap();
    // Resting 0.1 mm into the floor: both bottom corners are in contact.
    world
        .add_body(block(-0.05, -1e-4, 0.1, 0.05, BodyKind::Dynamic))
        .unwrap();
    world.refresh_contacts(&mut StepProfile::default()).unwrap();
    let dashpots = |world: &World| -> Vec<f64> {
        world
            .elements()
            .as_slice()
            .iter()
            .map(|e| e.law.normal_damping)
            .collect()
    };
    let before = dashpots(&world);
    assert_eq!(before.len(), 2, "both corners touch");
    world.set_density_scaling(100.0);
    let after = dashpots(&world);
    // c = 2 zeta sqrt(k m): ten times the damping for a hundred times the mass, so the
    // restitution the material asks for holds in the scaled main phase.
    for (b, a) in before.iter().zip(&after) {
        assert!((a / b - 10.0).abs() < 1e-12, "{a} against {b}");
    }
}
