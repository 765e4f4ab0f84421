//! Determinism across thread counts on a bed large enough that every parallel path of a step
//! splits into several chunks: 2,100 stones pressed into a lattice, so that the element merge
//! holds more than one chunk of 4,096 keys, the near level more than two chunks of 256 pairs,
//! and the neighbour list, the poses and Newton's block solves more than 1,024 bodies.
//! The same steps in rayon pools of 1, 2 and 8 threads must give bitwise the same states,
//! elements and forces (docs/reliability.md).

use ballast_contact::NormalDamping;
use ballast_geom::{Polygon, Vec2};
use ballast_integrate::*;

mod common;

const COLUMNS: usize = 50;
const ROWS: usize = 42;
/// Mean circumradius of the stones and the lattice spacing (0.9 of a diameter: neighbours
/// overlap by up to 2 mm, within the 4 mm depth of sensitivity).
const RADIUS: f64 = 0.01;
const SPACING: f64 = 0.018;

/// A small deterministic pseudo-random sequence (SplitMix64), so the bed needs no extra crate.
struct Sequence(u64);

impl Sequence {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

fn material() -> Material {
    common::stone(2700.0, 1e5, NormalDamping::Restitution(0.4), 0.5, 0.004)
}

/// The pressed bed: stones of 5 to 9 vertices on a jittered lattice with random spin and
/// velocity, the circle filter on, a cell margin and a skin.
fn bed() -> World {
    let detection = DetectionSettings {
        circle_filter: true,
        margin_fraction: 0.1,
        skin_fraction: 0.5,
    };
    let mut world = World::new(vec![material()], Vec2::new(0.0, -9.81), detection).unwrap();
    let mut random = Sequence(2026);
    for row in 0..ROWS {
        for column in 0..COLUMNS {
            let centre = Vec2::new(column as f64 * SPACING, row as f64 * SPACING)
                + Vec2::new(random.range(-3e-4, 3e-4), random.range(-3e-4, 3e-4));
            let n = 5 + (random.next() * 5.0) as usize;
            let turn = random.range(0.0, std::f64::consts::TAU);
            let vertices = (0..n)
                .map(|i| {
                    let angle =
                        turn + std::f64::consts::TAU * (i as f64 + random.range(-0.2, 0.2)) / n as f64;
                    centre + RADIUS * random.range(0.95, 1.05) * Vec2::from_angle(angle)
                })
                .collect();
            world
                .add_body(BodyDef {
                    shape: Polygon::try_new(vertices).unwrap(),
                    material: 0,
                    kind: BodyKind::Dynamic,
                    velocity: Vec2::new(random.range(-0.05, 0.05), random.range(-0.05, 0.05)),
                    angular_velocity: random.range(-2.0, 2.0),
                    applied_force: Vec2::ZERO,
                    exciter: None,
                })
                .unwrap();
        }
    }
    world
}

/// Everything a step produces, as bits.
#[derive(Debug, PartialEq, Eq)]
struct Outcome {
    states: Vec<[u64; 6]>,
    elements: Vec<(u32, u32, u32, u32, u64)>,
    body_forces: Vec<[u64; 3]>,
    max_elements: usize,
    max_pairs: usize,
}

/// `steps` steps of `method` from the same bed, inside a pool of `threads` threads.
fn run(method: Method, steps: usize, threads: usize) -> Outcome {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut world = bed();
        let mut integrator = Integrator::new(method, NewtonSettings::default());
        let (mut max_elements, mut max_pairs) = (0, 0);
        for step in 0..steps {
            let report = integrator
                .step(&mut world, 1e-4)
                .unwrap_or_else(|e| panic!("{method} step {step}: {e}"));
            max_elements = max_elements.max(world.elements().len());
            max_pairs = max_pairs.max(report.detection.pairs_tested);
        }
        let bits = |v: Vec2| [v.x.to_bits(), v.y.to_bits()];
        Outcome {
            states: world
                .states()
                .iter()
                .map(|s| {
                    let [px, py] = bits(s.position);
                    let [vx, vy] = bits(s.velocity);
                    [px, py, s.angle.to_bits(), vx, vy, s.angular_velocity.to_bits()]
                })
                .collect(),
            elements: world
                .elements()
                .as_slice()
                .iter()
                .map(|e| {
                    (
                        e.key.vertex_body,
                        e.key.vertex,
                        e.key.edge_body,
                        e.key.edge,
                        e.spring.to_bits(),
                    )
                })
                .collect(),
            body_forces: integrator
                .last_evaluation()
                .body_forces
                .iter()
                .map(|f| f.map(f64::to_bits))
                .collect(),
            max_elements,
            max_pairs,
        }
    })
}

fn assert_same_in_every_pool(method: Method, steps: usize) {
    let serial = run(method, steps, 1);
    // The bed must be big enough for every parallel path to split (see the module comment).
    assert!(serial.states.len() > 2 * 1024, "{} bodies", serial.states.len());
    assert!(
        serial.max_elements > 4096,
        "{method}: {} elements",
        serial.max_elements
    );
    assert!(serial.max_pairs > 2 * 256, "{method}: {} pairs", serial.max_pairs);
    for threads in [2, 8] {
        let parallel = run(method, steps, threads);
        assert!(
            parallel == serial,
            "{method}: {threads} threads differ from 1 (first differing body: {:?}, elements {} vs {})",
            parallel
                .states
                .iter()
                .zip(&serial.states)
                .position(|(a, b)| a != b),
            parallel.elements.len(),
            serial.elements.len(),
        );
    }
}

#[test]
fn explicit_steps_are_bitwise_the_same_in_pools_of_1_2_and_8_threads() {
    assert_same_in_every_pool(Method::Explicit, 12);
}

#[test]
fn park_block_steps_are_bitwise_the_same_in_pools_of_1_2_and_8_threads() {
    assert_same_in_every_pool(Method::Park(JacobianMode::Block), 5);
}

#[test]
fn park_full_steps_are_bitwise_the_same_in_pools_of_1_2_and_8_threads() {
    assert_same_in_every_pool(Method::Park(JacobianMode::Full), 3);
}
