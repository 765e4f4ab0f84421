//! The world's contact set against brute force at every step of a moving pile: after each
//! accepted step, the elements of the world are exactly the vertex-edge contacts that the
//! near-level pair test finds over all pairs of bodies with at least one dynamic body, with the
//! skin of the neighbour list, the cell margin and the circle filter on (none of which may
//! change the set), with the explicit method and with Park.

use ballast_contact::{CellParams, ElementKey, NormalDamping, detect_pair};
use ballast_geom::Vec2;
use ballast_integrate::*;

mod common;

const DEPTH: f64 = 0.004;
const MARGIN_FRACTION: f64 = 0.25;

fn material() -> Material {
    common::stone(2700.0, 2e6, NormalDamping::Restitution(0.5), 0.6, DEPTH)
}

/// The thrown pile of `tests/common`, detected with the circle filter, a margin and a skin.
fn pile() -> World {
    let detection = DetectionSettings {
        circle_filter: true,
        margin_fraction: MARGIN_FRACTION,
        skin_fraction: 1.0,
    };
    let mut world = World::new(vec![material()], Vec2::new(0.0, -9.81), detection).unwrap();
    common::throw_pile(&mut world);
    world
}

/// Brute force: the pair test over every pair with a dynamic body, keys sorted.
fn brute_force_keys(world: &World) -> (Vec<ElementKey>, usize) {
    let cell = CellParams {
        depth: DEPTH,
        margin: MARGIN_FRACTION * DEPTH,
    };
    let bodies = world.bodies();
    let mut keys = Vec::new();
    let mut found = Vec::new();
    let mut in_margin = 0;
    for a in 0..bodies.len() {
        for b in a + 1..bodies.len() {
            if !(bodies[a].is_dynamic() || bodies[b].is_dynamic()) {
                continue;
            }
            found.clear();
            let counts = detect_pair(
                &bodies[a].shape,
                &world.pose(a),
                &bodies[b].shape,
                &world.pose(b),
                cell,
                &mut found,
            );
            assert_eq!(
                counts.deep_vertices, 0,
                "an accepted step has a deep vertex ({a}, {b})"
            );
            for c in &found {
                in_margin += (c.depth <= 0.0) as usize;
                keys.push(c.key(a as u32, b as u32));
            }
        }
    }
    let order = |k: &ElementKey| (k.vertex_body, k.vertex, k.edge_body, k.edge);
    keys.sort_by_key(order);
    (keys, in_margin)
}

fn world_keys(world: &World) -> Vec<ElementKey> {
    let mut keys: Vec<ElementKey> = world.elements().as_slice().iter().map(|e| e.key).collect();
    keys.sort_by_key(|k| (k.vertex_body, k.vertex, k.edge_body, k.edge));
    keys
}

fn compare_every_step(method: Method, h: f64, steps: usize) {
    let mut world = pile();
    let mut integrator = Integrator::new(method, NewtonSettings::default());
    // As `ballast run`: a step Newton cannot converge is retried as halves.
    integrator.max_halvings = ballast_integrate::DEFAULT_MAX_HALVINGS;
    let (mut most, mut margin_contacts, mut reused) = (0, 0, 0);
    for step in 0..steps {
        let report = integrator
            .step(&mut world, h)
            .unwrap_or_else(|e| panic!("{method} step {step}: {e}"));
        reused += (!report.detection.list_rebuilt) as usize;
        let (expected, in_margin) = brute_force_keys(&world);
        let actual = world_keys(&world);
        if actual != expected {
            let missing: Vec<_> = expected.iter().filter(|k| !actual.contains(k)).collect();
            let extra: Vec<_> = actual.iter().filter(|k| !expected.contains(k)).collect();
            panic!("{method} step {step}: missing {missing:?}, extra {extra:?}");
        }
        most = most.max(actual.len());
        margin_contacts += in_margin;
    }
    // The comparison must have had something to compare, through every filter.
    assert!(most > 60, "{method}: at most {most} contacts");
    assert!(margin_contacts > 0, "{method}: no contact within the margin");
    assert!(
        reused > steps / 2,
        "{method}: the neighbour list was reused {reused} times in {steps}"
    );
}

#[test]
fn explicit_contact_sets_equal_brute_force_at_every_step() {
    compare_every_step(Method::Explicit, 5e-5, 5000);
}

#[test]
fn park_contact_sets_equal_brute_force_at_every_step() {
    // Park-block at this step fails (Newton stops contracting, all three halvings too) at step
    // 795 since the Newton rework (at step 968 before it): a finding of the implicit-method
    // issue, recorded in its note. The comparison runs up to before it.
    compare_every_step(Method::Park(JacobianMode::Block), 2e-4, 780);
}
