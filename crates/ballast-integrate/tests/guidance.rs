//! Guided bodies (sleepers held by rails): held DOFs are constrained, not sprung. A sleeper set
//! with one corner on a support that slopes down to the right (10 degrees) tips over and slides
//! off it as a free body; guided vertically it stays upright and at its x with every method,
//! and the guide's reaction balances the contact force on the held DOFs.

use ballast_contact::NormalDamping;
use ballast_geom::{Polygon, Vec2};
use ballast_integrate::*;

mod common;

fn material() -> Material {
    common::stone(2600.0, 1e8, NormalDamping::Restitution(0.3), 0.6, 0.005)
}

fn body(vertices: &[[f64; 2]], kind: BodyKind) -> BodyDef {
    let shape = Polygon::try_new(vertices.iter().map(|v| Vec2::new(v[0], v[1])).collect()).unwrap();
    BodyDef::new(shape, 0, kind)
}

/// Slope of the support's top face (down to the right).
const SLOPE: f64 = 0.176_326_980_708_464_97; // tan 10 degrees

/// Id of the sleeper.
const SLEEPER: usize = 1;

/// A fixed support whose top face runs from (-0.3, 0) down to the right to x = 0.02, and a
/// 0.25 m x 0.1 m sleeper centred at x = 0 whose bottom-left corner is 0.1 mm above that face.
fn scene(guidance: Guidance) -> World {
    let mut world = World::new(
        vec![material()],
        Vec2::new(0.0, -9.81),
        DetectionSettings::default(),
    )
    .unwrap();
    let top = |x: f64| -SLOPE * (x + 0.3);
    world
        .add_body(body(
            &[[-0.3, -0.3], [0.02, -0.3], [0.02, top(0.02)], [-0.3, 0.0]],
            BodyKind::Fixed,
        ))
        .unwrap();
    let bottom = top(-0.125) + 1e-4;
    world
        .add_body(body(
            &[
                [-0.125, bottom],
                [0.125, bottom],
                [0.125, bottom + 0.1],
                [-0.125, bottom + 0.1],
            ],
            BodyKind::Dynamic,
        ))
        .unwrap();
    world.set_guidance(SLEEPER, guidance);
    world
}

/// Runs `duration` seconds at step `h`; returns the world and an evaluation at its end.
fn run(guidance: Guidance, method: Method, h: f64, duration: f64) -> (World, Evaluation) {
    let mut world = scene(guidance);
    let settings = NewtonSettings {
        residual_tolerance: 1e-6,
        increment_tolerance: 1e-12,
        ..NewtonSettings::default()
    };
    let mut integrator = Integrator::new(method, settings);
    integrator.max_halvings = ballast_integrate::DEFAULT_MAX_HALVINGS;
    let steps = (duration / h).round() as usize;
    for _ in 0..steps {
        integrator
            .step(&mut world, h)
            .unwrap_or_else(|e| panic!("{method}: {e}"));
    }
    let mut evaluation = Evaluation::default();
    world.evaluate(
        world.states(),
        world.time(),
        h,
        Jacobians::ForcesOnly,
        &mut evaluation,
    );
    (world, evaluation)
}

/// Sum of the contact forces on the sleeper (force, torque about its centroid), from the
/// elements themselves.
fn contact_force_on_sleeper(world: &World, evaluation: &Evaluation) -> (Vec2, f64) {
    let (mut force, mut torque) = (Vec2::ZERO, 0.0);
    for (e, f) in world.elements().as_slice().iter().zip(&evaluation.contact_forces) {
        if e.key.vertex_body as usize == SLEEPER {
            force += f.force;
            torque += f.torque_vertex;
        }
        if e.key.edge_body as usize == SLEEPER {
            force -= f.force;
            torque += f.torque_edge;
        }
    }
    (force, torque)
}

fn methods() -> [(Method, f64); 5] {
    [
        (Method::Explicit, 2e-5),
        (Method::Park(JacobianMode::None), 5e-5),
        (Method::Park(JacobianMode::Block), 1e-4),
        (Method::Park(JacobianMode::Full), 1e-4),
        (Method::Park(JacobianMode::Krylov), 1e-4),
    ]
}

#[test]
fn a_free_sleeper_on_the_slope_tips_over() {
    for (method, h) in [methods()[0], methods()[2]] {
        let (world, _) = run(Guidance::Free, method, h, 0.15);
        let s = world.states()[SLEEPER];
        assert!(s.angle < -0.05, "{method}: angle {} rad", s.angle);
        assert!(world.guide_reaction(SLEEPER, &Evaluation::default()).is_none());
    }
}

#[test]
fn a_vertically_guided_sleeper_stays_upright_at_its_x_and_the_guide_balances_the_contacts() {
    let x0 = scene(Guidance::Vertical).states()[SLEEPER].position.x;
    let weight = 2600.0 * 0.025 * 9.81;
    for (method, h) in methods() {
        let (world, evaluation) = run(Guidance::Vertical, method, h, 0.15);
        let s = world.states()[SLEEPER];
        // Held exactly, not nearly: constrained DOFs, not a stiff spring.
        assert_eq!(s.position.x, x0, "{method}");
        assert_eq!(s.angle, 0.0, "{method}");
        assert_eq!((s.velocity.x, s.angular_velocity), (0.0, 0.0), "{method}");
        // It came down onto the corner and rests there (the vertical DOF is free).
        assert!(
            s.velocity.y.abs() < 1e-3,
            "{method}: still moving at {} m/s",
            s.velocity.y
        );
        let (force, torque) = contact_force_on_sleeper(&world, &evaluation);
        assert!(
            (force.y - weight).abs() < 0.02 * weight,
            "{method}: the contacts carry {} N of a {weight} N weight",
            force.y
        );
        // The slope pushes it to the right and turns it clockwise; the guide holds both.
        assert!(
            force.x > 0.05 * weight,
            "{method}: horizontal contact force {} N",
            force.x
        );
        assert!(torque < -1.0, "{method}: contact torque {torque} N m");
        let (reaction_x, moment) = world.guide_reaction(SLEEPER, &evaluation).expect("guided");
        assert!(
            (reaction_x + force.x).abs() <= 1e-9 * weight,
            "{method}: reaction {reaction_x} N against contacts {} N",
            force.x
        );
        assert!(
            (moment + torque).abs() <= 1e-9 * weight,
            "{method}: moment {moment} N m against contacts {torque} N m"
        );
    }
}

#[test]
fn a_guided_rotating_sleeper_keeps_its_x_and_turns_and_a_spring_resists_the_turn() {
    let x0 = scene(Guidance::Free).states()[SLEEPER].position.x;
    let mut angles = Vec::new();
    for guidance in [
        Guidance::VerticalRotating,
        Guidance::RotationalSpring {
            stiffness: 2e4,
            rest_angle: 0.0,
        },
    ] {
        let (method, h) = methods()[2];
        let (world, evaluation) = run(guidance, method, h, 0.15);
        let s = world.states()[SLEEPER];
        assert_eq!(s.position.x, x0, "{guidance:?}");
        assert_eq!(s.velocity.x, 0.0, "{guidance:?}");
        let (reaction_x, moment) = world.guide_reaction(SLEEPER, &evaluation).expect("guided");
        let (force, _) = contact_force_on_sleeper(&world, &evaluation);
        assert!(
            (reaction_x + force.x).abs() <= 1e-9 * force.x.abs().max(1.0),
            "{guidance:?}"
        );
        assert_eq!(moment, guidance.spring_torque(s.angle), "{guidance:?}");
        angles.push(s.angle);
    }
    // Free to turn, it turns clockwise; against the spring less so, and the spring's moment
    // is what it says.
    assert!(angles[0] < -0.05, "rotating: {angles:?}");
    assert!(
        angles[1] < 0.0 && angles[1] > 0.5 * angles[0],
        "spring: {angles:?}"
    );
}

#[test]
fn the_rotational_spring_stores_its_energy_in_the_books() {
    let guidance = Guidance::RotationalSpring {
        stiffness: 2e4,
        rest_angle: 0.0,
    };
    let mut world = scene(guidance);
    world.states_mut()[SLEEPER].angle = 0.01;
    let mut evaluation = Evaluation::default();
    world.evaluate(world.states(), 0.0, 1e-4, Jacobians::ForcesOnly, &mut evaluation);
    // No contact yet: the spring alone, 0.5 k theta^2, and its torque on the body.
    assert!((world.elastic_energy(&evaluation) - 0.5 * 2e4 * 1e-4).abs() < 1e-12);
    assert!((evaluation.body_forces[SLEEPER][2] + 2e4 * 0.01).abs() < 1e-9);
}
