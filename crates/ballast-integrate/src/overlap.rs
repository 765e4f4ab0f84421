//! The interpenetration guard: the largest overlap of two bodies, by exact clipping, as a share
//! of the smaller body's area (docs/near-level.md, "The overlap guard").
//!
//! Vertex-to-edge contact sees a penetration only through vertices in sensitivity cells; two
//! bodies whose faces or corners pass through each other without a vertex in a cell exert no
//! force and raise no fault. This measure does not rely on the cells: it clips the polygons of
//! every pair whose square hulls overlap (a fresh sort-and-sweep, so it needs nothing of the
//! detection it checks) and reports the pair with the largest overlap area relative to the
//! smaller of the two. Pairs of two bodies without degrees of freedom (walls that meet at the
//! box's corners) are not counted.

use crate::World;
use ballast_contact::far_level::SweepAndPrune;
use ballast_geom::{Aabb, Vec2, overlap_area};

/// Overlap share of two bodies above which a run warns and `cargo xtask validate` fails: more
/// than a contact the cells hold leaves (one shallower than `d`, 5-15 % of a stone's width).
pub const OVERLAP_WARNING_SHARE: f64 = 0.05;

/// The largest overlap of a world's pairs.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct PairOverlap {
    /// The two bodies (world indices, the smaller first).
    pub bodies: (u32, u32),
    /// Overlap area, m^2 (per unit thickness).
    pub area: f64,
    /// Overlap area over the smaller body's area.
    pub share: f64,
}

/// The pair of `world` whose polygons overlap most, as a share of the smaller one's area, or
/// `None` when no two bodies (one of them with degrees of freedom) overlap by any area.
pub fn largest_overlap(world: &World) -> Option<PairOverlap> {
    let bodies = world.bodies();
    let mut start = Vec::with_capacity(bodies.len() + 1);
    let mut vertices: Vec<Vec2> = Vec::new();
    let mut scratch = Vec::new();
    let mut boxes = Vec::with_capacity(bodies.len());
    for i in 0..bodies.len() {
        start.push(vertices.len());
        world.world_vertices(i, &mut scratch);
        boxes.push(Aabb::from_points(&scratch));
        vertices.extend_from_slice(&scratch);
    }
    start.push(vertices.len());
    let mut far = SweepAndPrune::new();
    far.rebuild(&boxes);
    let polygon = |i: usize| &vertices[start[i]..start[i + 1]];
    let mut clip = Default::default();
    let mut largest: Option<PairOverlap> = None;
    for &(i, j) in far.pairs() {
        let (a, b) = (i as usize, j as usize);
        if !bodies[a].is_dynamic() && !bodies[b].is_dynamic() {
            continue;
        }
        let area = overlap_area(polygon(a), polygon(b), bodies[b].shape.is_convex(), &mut clip);
        if area <= 0.0 {
            continue;
        }
        let share = area / bodies[a].shape.area().min(bodies[b].shape.area());
        if largest.is_none_or(|l| share > l.share) {
            largest = Some(PairOverlap {
                bodies: (i, j),
                area,
                share,
            });
        }
    }
    largest
}
