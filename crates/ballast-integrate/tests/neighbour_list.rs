//! The neighbour list's skin changes cost, never results: a pile of stones falling into a box
//! and bouncing follows bitwise the same trajectory with a skin of 0 (far level and candidate
//! vertices rebuilt every step) and with skins that let the list live for many steps.

use ballast_contact::NormalDamping;
use ballast_geom::Vec2;
use ballast_integrate::*;

mod common;

fn material() -> Material {
    common::stone(2700.0, 2e6, NormalDamping::Restitution(0.5), 0.6, 0.004)
}

/// The thrown pile of `tests/common` with a neighbour list of skin `skin_fraction d`.
fn pile(skin_fraction: f64) -> World {
    let detection = DetectionSettings {
        skin_fraction,
        ..DetectionSettings::default()
    };
    let mut world = World::new(vec![material()], Vec2::new(0.0, -9.81), detection).unwrap();
    common::throw_pile(&mut world);
    world
}

fn run(skin_fraction: f64, steps: usize) -> (World, usize) {
    let mut world = pile(skin_fraction);
    let mut integrator = Integrator::new(Method::Explicit, NewtonSettings::default());
    let mut contacts = 0;
    for _ in 0..steps {
        integrator.step(&mut world, 2e-5).expect("step");
        contacts = contacts.max(world.elements().len());
    }
    (world, contacts)
}

#[test]
fn the_skin_changes_cost_not_results() {
    let steps = 15_000;
    let (reference, contacts) = run(0.0, steps);
    assert!(
        contacts > 40,
        "the pile must come into contact ({contacts} contacts at most)"
    );
    let rebuilt_every_step = reference.neighbour_stats();
    assert_eq!(rebuilt_every_step.builds, rebuilt_every_step.refreshes);
    for skin_fraction in [0.25, 1.0, 4.0] {
        let (world, _) = run(skin_fraction, steps);
        assert_eq!(
            world.states(),
            reference.states(),
            "skin {skin_fraction} d changed the trajectory"
        );
        assert_eq!(world.elements().as_slice(), reference.elements().as_slice());
        let list = world.neighbour_stats();
        assert!(
            list.builds * 5 < list.refreshes,
            "skin {skin_fraction} d: {} builds in {} steps",
            list.builds,
            list.refreshes
        );
    }
}
