//! The neighbour list's skin changes cost, never results: a pile of stones falling into a box
//! and bouncing follows bitwise the same trajectory with a skin of 0 (far level and candidate
//! vertices rebuilt every step) and with skins that let the list live for many steps.

use ballast_contact::NormalDamping;
use ballast_geom::{Polygon, Vec2};
use ballast_integrate::*;

mod common;
use common::body;

fn material() -> Material {
    common::stone(2700.0, 2e6, NormalDamping::Restitution(0.5), 0.6, 0.004)
}

/// A box of three walls and 40 irregular polygons in a loose grid, thrown in with some spin.
fn pile(skin_fraction: f64) -> World {
    let detection = DetectionSettings {
        skin_fraction,
        ..DetectionSettings::default()
    };
    let mut world = World::new(vec![material()], Vec2::new(0.0, -9.81), detection).unwrap();
    let wall = common::rectangle;
    for w in [
        wall(-0.05, -0.05, 0.55, 0.0),
        wall(-0.05, 0.0, 0.0, 0.6),
        wall(0.5, 0.0, 0.55, 0.6),
    ] {
        world.add_body(body(w, BodyKind::Fixed, Vec2::ZERO)).unwrap();
    }
    for k in 0..40u32 {
        let (col, row) = (k % 8, k / 8);
        let n = 4 + (k % 5) as usize;
        let centre = Vec2::new(0.04 + 0.06 * col as f64, 0.05 + 0.07 * row as f64);
        let vertices = (0..n)
            .map(|i| {
                let angle = std::f64::consts::TAU * (i as f64 + 0.3 * ((k + i as u32) % 3) as f64) / n as f64;
                let radius = 0.022 + 0.004 * (((k * 7 + i as u32) % 5) as f64 / 4.0);
                centre + radius * Vec2::from_angle(angle + 0.1 * k as f64)
            })
            .collect();
        let velocity = Vec2::new(0.3 * ((k % 3) as f64 - 1.0), -1.5);
        let mut def = body(Polygon::try_new(vertices).unwrap(), BodyKind::Dynamic, velocity);
        def.angular_velocity = 2.0 * ((k % 4) as f64 - 1.5);
        world.add_body(def).unwrap();
    }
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
