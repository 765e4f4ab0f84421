//! `World::set_kind`: a body's kind changed in place, keeping its pose, its contact elements and
//! their history; the degrees of freedom, the dashpots and the prescribed motion follow.

use ballast_contact::NormalDamping;
use ballast_geom::Vec2;
use ballast_integrate::*;

mod common;
use common::{body, rectangle};

const G: f64 = 9.81;
const K: f64 = 1e7;

fn material() -> Material {
    common::stone(2600.0, K, NormalDamping::Restitution(0.5), 0.5, 0.005)
}

/// A fixed floor (body 0) and two 100 mm blocks (1 and 2) resting on it side by side, sunk by
/// their static sink and pushed sideways, after 200 explicit steps so that their contacts
/// carry tangential history.
fn bed() -> (World, Integrator, f64) {
    let mut world = World::new(vec![material()], Vec2::new(0.0, -G), DetectionSettings::default()).unwrap();
    world
        .add_body(body(rectangle(-1.0, -0.2, 1.0, 0.0), BodyKind::Fixed, Vec2::ZERO))
        .unwrap();
    let sink = 2600.0 * 0.01 * G / (2.0 * K);
    for x in [-0.2, 0.2] {
        world
            .add_body(body(
                rectangle(x - 0.05, -sink, x + 0.05, 0.1 - sink),
                BodyKind::Dynamic,
                Vec2::new(0.01, 0.0),
            ))
            .unwrap();
    }
    let mut integrator = Integrator::new(Method::Explicit, NewtonSettings::default());
    let h = 2e-5;
    for _ in 0..200 {
        integrator.step(&mut world, h).unwrap();
    }
    (world, integrator, h)
}

fn vibration() -> Vibration {
    Vibration {
        amplitude: Vec2::new(0.0, 0.007),
        frequency: 45.0,
        lag: 0.0,
        start: 0.0,
        ramp: 0.0,
        stop: f64::INFINITY,
    }
}

#[test]
fn a_floor_that_starts_to_vibrate_stays_where_it_is_and_keeps_its_contacts() {
    let (mut world, mut integrator, h) = bed();
    let before = world.states()[0];
    let elements: Vec<_> = world.elements().as_slice().to_vec();
    assert!(!elements.is_empty() && elements.iter().any(|e| e.spring != 0.0));
    let revision = world.dof_revision();

    let motion = PrescribedMotion::vibrating(vibration());
    world.set_kind(0, BodyKind::Driven(Box::new(motion)));

    // No jump in position; the velocity is the vibration's at the world's time.
    let t = world.time();
    let now = world.states()[0];
    assert_eq!((now.position, now.angle), (before.position, before.angle));
    let expected = vibration().kinematics(t).velocity;
    assert_eq!(now.velocity, expected);
    assert!(
        expected.y.abs() > 0.1,
        "the vibration moves at {expected} at t = {t}"
    );
    // The elements and their springs are kept; the degrees of freedom changed.
    let keys =
        |e: &[ballast_contact::ContactElement]| e.iter().map(|e| (e.key, e.spring)).collect::<Vec<_>>();
    assert_eq!(keys(world.elements().as_slice()), keys(&elements));
    assert_ne!(world.dof_revision(), revision);
    assert_eq!(world.dof_bodies(), &[1, 2]);

    // Stepped on, the floor follows its base plus the vibration's displacement since then.
    let base = before.position - vibration().kinematics(t).displacement;
    // One step on, detected again: the same contacts, each spring carried on from its value
    // (a new element would start from zero and hold one step's slip, about 2e-7 m).
    integrator.step(&mut world, h).unwrap();
    for old in elements.iter().filter(|e| e.spring.abs() > 1e-6) {
        let now = world
            .elements()
            .as_slice()
            .iter()
            .find(|e| e.key == old.key)
            .expect("kept");
        assert!(
            (now.spring - old.spring).abs() < 0.5 * old.spring.abs(),
            "spring {} -> {}",
            old.spring,
            now.spring
        );
    }
    assert!(
        elements.iter().any(|e| e.spring.abs() > 1e-6),
        "no spring to carry"
    );
    for _ in 0..99 {
        integrator.step(&mut world, h).unwrap();
    }
    let later = world.time();
    let expected = base + vibration().kinematics(later).displacement;
    assert!(
        (world.states()[0].position - expected).length() < 1e-15,
        "the floor is at {} instead of {expected}",
        world.states()[0].position
    );
}

#[test]
fn a_frozen_stone_stops_holds_still_and_falls_again_once_released() {
    let (mut world, mut integrator, h) = bed();
    // Lift the floor's partner out of contact: stone 2 is raised 10 mm above the floor.
    world.states_mut()[2].position.y += 0.01;
    world.invalidate_contacts();
    let law_with_dynamic_partner = |world: &World, body: u32| {
        world
            .elements()
            .as_slice()
            .iter()
            .find(|e| e.key.vertex_body == body || e.key.edge_body == body)
            .map(|e| e.law.normal_damping)
    };
    let resting_damping = law_with_dynamic_partner(&world, 1).expect("stone 1 rests on the floor");

    world.set_kind(2, BodyKind::Fixed);
    assert_eq!(world.dof_bodies(), &[1]);
    assert_eq!(world.states()[2].velocity, Vec2::ZERO);
    let held = world.states()[2];
    for _ in 0..500 {
        integrator.step(&mut world, h).unwrap();
    }
    // Fixed in the air: neither gravity nor anything else moves it.
    assert_eq!(world.states()[2], held);
    // Stone 1's dashpot did not change: its partner, the floor, was fixed all along.
    assert_eq!(law_with_dynamic_partner(&world, 1), Some(resting_damping));

    world.set_kind(2, BodyKind::Dynamic);
    assert_eq!(world.dof_bodies(), &[1, 2]);
    for _ in 0..500 {
        integrator.step(&mut world, h).unwrap();
    }
    // Released, it falls: 10 ms of free fall is g t^2 / 2 = 0.49 mm (symplectic Euler adds
    // g h t / 2 = 1e-6 m).
    let (t, fall) = (500.0 * h, held.position.y - world.states()[2].position.y);
    assert!((fall - 0.5 * G * t * t).abs() < G * h * t, "it fell {fall} m");
}

#[test]
fn a_stone_made_fixed_changes_the_dashpots_of_its_contacts() {
    // Two stones touching each other: their pair's effective mass is m / 2; with one fixed it
    // is m, so the dashpot sized for a restitution, c = 2 zeta sqrt(k m), grows by sqrt(2).
    let mut world = World::new(vec![material()], Vec2::ZERO, DetectionSettings::default()).unwrap();
    for x in [0.0, 0.0999] {
        world
            .add_body(body(
                rectangle(x - 0.05, 0.0, x + 0.05, 0.1),
                BodyKind::Dynamic,
                Vec2::ZERO,
            ))
            .unwrap();
    }
    // Stone 1 turned a little so that its corners enter stone 0's side cells.
    world.states_mut()[1].angle = 0.01;
    world.invalidate_contacts();
    world.detect_contacts();
    let damping = |world: &World| {
        let elements = world.elements().as_slice();
        assert!(!elements.is_empty(), "the stones touch");
        elements[0].law.normal_damping
    };
    let both_dynamic = damping(&world);
    world.set_kind(0, BodyKind::Fixed);
    let one_fixed = damping(&world);
    assert!(
        (one_fixed / both_dynamic - 2f64.sqrt()).abs() < 1e-12,
        "dashpot {both_dynamic} -> {one_fixed}"
    );
}

#[test]
fn a_body_made_driven_keeps_its_angle_and_turns_from_it() {
    // A lone body in zero gravity, turned and moving; then driven at 0.2 m/s and 3 rad/s.
    let mut world = World::new(vec![material()], Vec2::ZERO, DetectionSettings::default()).unwrap();
    world
        .add_body(body(
            rectangle(0.0, 0.0, 0.1, 0.05),
            BodyKind::Dynamic,
            Vec2::new(0.5, 0.0),
        ))
        .unwrap();
    world.states_mut()[0].angular_velocity = -1.0;
    let mut integrator = Integrator::new(Method::Explicit, NewtonSettings::default());
    let h = 1e-3;
    for _ in 0..100 {
        integrator.step(&mut world, h).unwrap();
    }
    let before = world.states()[0];
    let motion = PrescribedMotion {
        base: ballast_geom::Pose::default(),
        velocity: Vec2::new(0.2, 0.0),
        angular_velocity: 3.0,
        vibration: None,
    };
    world.set_kind(0, BodyKind::Driven(Box::new(motion)));
    let now = world.states()[0];
    assert_eq!((now.position, now.angle), (before.position, before.angle));
    assert_eq!((now.velocity, now.angular_velocity), (Vec2::new(0.2, 0.0), 3.0));
    for _ in 0..100 {
        integrator.step(&mut world, h).unwrap();
    }
    let after = world.states()[0];
    let elapsed = 100.0 * h;
    assert!((after.position - (before.position + Vec2::new(0.2 * elapsed, 0.0))).length() < 1e-12);
    assert!(
        (after.angle - (before.angle + 3.0 * elapsed)).abs() < 1e-12,
        "angle {} from {}",
        after.angle,
        before.angle
    );
}

#[test]
fn a_guided_body_made_dynamic_again_is_held_by_its_guide() {
    let (mut world, _, _) = bed();
    world.set_guidance(
        1,
        Guidance::RotationalSpring {
            stiffness: 10.0,
            rest_angle: 0.0,
        },
    );
    world.set_kind(1, BodyKind::Fixed);
    // Moved and turned while fixed, then released: held in x from now on, the spring at rest
    // at its angle now.
    world.states_mut()[1].angle = 0.1;
    world.states_mut()[1].velocity = Vec2::new(0.3, 0.0);
    world.set_kind(1, BodyKind::Dynamic);
    assert_eq!(world.states()[1].velocity.x, 0.0);
    assert_eq!(
        world.bodies()[1].guidance,
        Guidance::RotationalSpring {
            stiffness: 10.0,
            rest_angle: 0.1
        }
    );
}
