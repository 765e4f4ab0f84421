//! Measurements of a built world that the run loop, its outputs and xtask share: the bed
//! surface and the measured region (docs/porosity.md), the free-fall time that a settling bed
//! waits for, the power of the external loads, and the contact statistics of a sample.
//!
//! Each is written once here. Some belong in `ballast-integrate` (the external power, the
//! contact statistics), since they read only the world and an evaluation; they live here until
//! the library has them.

use crate::build::{self, Built};
use crate::scene::Scene;
use ballast_contact::FrictionMode;
use ballast_geom::{Aabb, Vec2};
use ballast_integrate::{Evaluation, World};

/// Mean stone size assumed without a fill (for the columns of the surface), m.
pub const MEAN_SIZE_WITHOUT_FILL: f64 = 0.04;
/// Box width assumed without a container, m.
pub const WIDTH_WITHOUT_CONTAINER: f64 = 1.0;

/// The bed surface by columns: the box width cut into columns about one mean stone wide, and the
/// height above the floor of the highest stone top whose centre lies in each (0 for none), m.
pub fn column_tops(built: &Built, mean_size: f64, width: f64) -> Vec<f64> {
    let floor_y = build::floor_level(built);
    let columns = ((width / mean_size.max(1e-9)).floor() as usize).max(1);
    let mut top = vec![0.0f64; columns];
    let x0 = build::box_x(built);
    for i in built.ids.stones() {
        let aabb = built.world.bodies()[i].shape.aabb(&built.world.pose(i));
        let c = (((aabb.min.x + aabb.max.x) * 0.5 - x0) / width * columns as f64).floor();
        if c >= 0.0 && (c as usize) < columns {
            let t = &mut top[c as usize];
            *t = t.max(aabb.max.y - floor_y);
        }
    }
    top
}

/// Height of a bed surface above the floor: the mean of its column tops, m.
pub fn mean_height(tops: &[f64]) -> f64 {
    tops.iter().sum::<f64>() / tops.len() as f64
}

/// Height of the bed surface above the box floor, m: the mean of [`column_tops`].
pub fn bed_height(built: &Built, mean_size: f64, width: f64) -> f64 {
    mean_height(&column_tops(built, mean_size, width))
}

/// The mean stone size and box width of a scene, for the bed surface: the fill's mass-weighted
/// mean size and the container's width, or [`MEAN_SIZE_WITHOUT_FILL`] and
/// [`WIDTH_WITHOUT_CONTAINER`].
pub fn surface_scales(scene: &Scene) -> (f64, f64) {
    let mean = scene
        .fill
        .as_ref()
        .map_or(MEAN_SIZE_WITHOUT_FILL, |f| f.grading.mean_size());
    let width = scene
        .container
        .as_ref()
        .map_or(WIDTH_WITHOUT_CONTAINER, |c| c.width);
    (mean, width)
}

/// The measured region of the bed, in the moving box frame (docs/porosity.md): per column of
/// the surface, from the floor to one mean stone size below that column's top. Returns the
/// column boxes and the mean bed height.
pub fn bed_region(scene: &Scene, built: &Built) -> (Vec<Aabb>, f64) {
    let (mean, width) = surface_scales(scene);
    let tops = column_tops(built, mean, width);
    let height = mean_height(&tops);
    let x0 = build::box_x(built);
    let y0 = build::floor_level(built);
    let w = width / tops.len() as f64;
    // Below the surface layer, so its roughness (heaps, stones resting on top) is not pore space.
    let columns = tops
        .iter()
        .enumerate()
        .filter(|(_, t)| **t > mean)
        .map(|(k, t)| Aabb {
            min: Vec2::new(x0 + k as f64 * w, y0),
            max: Vec2::new(x0 + (k + 1) as f64 * w, y0 + t - mean),
        })
        .collect();
    (columns, height)
}

/// The box interior up to `height` above the floor, for the local porosity grid.
pub fn bed_box(scene: &Scene, built: &Built, height: f64) -> Aabb {
    let (_, width) = surface_scales(scene);
    let (x0, y0) = (build::box_x(built), build::floor_level(built));
    Aabb {
        min: Vec2::new(x0, y0),
        max: Vec2::new(x0 + width, y0 + height),
    }
}

/// World vertices of every stone.
pub fn stone_vertices(built: &Built) -> Vec<Vec<Vec2>> {
    built
        .ids
        .stones()
        .map(|i| {
            let mut v = Vec::new();
            built.world.world_vertices(i, &mut v);
            v
        })
        .collect()
}

/// Time to fall `drop` metres from rest under gravity of magnitude `gravity`, s:
/// `sqrt(2 drop / g)`. A bed at rest before its stones have had this long is not settled, it
/// has not started to fall.
pub fn free_fall_time(drop: f64, gravity: f64) -> f64 {
    (2.0 * drop / gravity.max(1e-9)).sqrt()
}

/// Whether a filling bed has settled: its kinetic energy `kinetic_energy` is below the fill's
/// `threshold` and the `elapsed` filling time is at least the `min_fall_time` its highest
/// stones need to land.
pub fn is_settled(kinetic_energy: f64, threshold: f64, elapsed: f64, min_fall_time: f64) -> bool {
    kinetic_energy < threshold && elapsed >= min_fall_time
}

/// Power of the external loads on the bodies at the world's states, W: the work rate of the
/// driven bodies on the rest through the contacts of `evaluation`, plus that of the applied
/// forces and exciters of the dynamic bodies (gravity is potential energy, not input).
pub fn external_power(world: &World, evaluation: &Evaluation) -> f64 {
    let mut power = world.driven_power(world.states(), evaluation);
    for (b, s) in world.bodies().iter().zip(world.states()) {
        power += b.applied_load(world.time()).dot(s.velocity);
    }
    power
}

/// The contact network of one evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactStatistics {
    /// Elements with a positive normal force.
    pub active: usize,
    /// Mean number of touching partners per dynamic body.
    pub coordination: f64,
    /// Share of the active elements with friction that slide (0 without active elements).
    pub sliding_fraction: f64,
    /// Deepest penetration of any element, m.
    pub max_penetration: f64,
}

/// Contact statistics of the world's elements with the forces of `evaluation` (in element
/// order).
pub fn contact_statistics(world: &World, evaluation: &Evaluation) -> ContactStatistics {
    let elements = world.elements().as_slice();
    let forces = &evaluation.contact_forces;
    let mut active = 0;
    let mut sliding = 0;
    let mut max_depth: f64 = 0.0;
    let mut partners: Vec<(u32, u32)> = Vec::new();
    for (e, f) in elements.iter().zip(forces) {
        max_depth = max_depth.max(f.depth);
        if f.normal_force > 0.0 {
            active += 1;
            if f.mode == FrictionMode::Sliding && world.law_of(e).friction > 0.0 {
                sliding += 1;
            }
            let (a, b) = (
                e.key.vertex_body.min(e.key.edge_body),
                e.key.vertex_body.max(e.key.edge_body),
            );
            partners.push((a, b));
        }
    }
    partners.sort_unstable();
    partners.dedup();
    let dynamic = world.dof_bodies().len().max(1);
    let touching: usize = partners
        .iter()
        .map(|&(a, b)| {
            world.bodies()[a as usize].is_dynamic() as usize
                + world.bodies()[b as usize].is_dynamic() as usize
        })
        .sum();
    ContactStatistics {
        active,
        coordination: touching as f64 / dynamic as f64,
        sliding_fraction: if active > 0 {
            sliding as f64 / active as f64
        } else {
            0.0
        },
        max_penetration: max_depth,
    }
}
