//! Neighbour lists with a skin (Verlet lists), between the far level and the near level.
//!
//! The far level of the paper (square hulls in sorted bound lists, optionally circle hulls) and a
//! first cut of the near level (which vertices of a pair can reach a cell of the other body) are
//! run with every body grown by a *skin* `s`, and then reused while no body has moved enough to
//! invalidate them. With `u_i = |x_i - x_i^ref - T| + (R_i + m) |rot_i - rot_i^ref|` the largest
//! displacement of any point of body `i` within its grown circle hull since the list was built,
//! less a translation `T` common to all bodies (`R_i` the circle hull's radius, `m` the cell
//! margin, `rot = (cos, sin)`: a point at distance `r` from the centroid moves by exactly
//! `r |rot - rot^ref|` under rotation), the list is rebuilt as soon as some `u_i > 0.45 s`. Until
//! then every vertex has moved less than `0.9 s` relative to any other body (the common
//! translation cancels in a relative displacement, and every test below is invariant under a
//! translation of all bodies), so:
//!
//! * a pair whose margin-grown boxes (and circles) overlap now had overlapping boxes grown by
//!   `m + s / 2` when the list was built: it is in the list;
//! * a vertex in a cell now (or deeper than `d`) was within `s` of the places a cell can hold
//!   (see [`crate::near_level::pair_candidates`]): it is a candidate.
//!
//! The near level over the list's candidates therefore finds exactly the contacts, in the same
//! order, that it finds over the whole collision heap of this step's boxes: the skin changes
//! cost, never results. Verlet (1967) for molecular dynamics; the skin of DEM codes
//! (LIGGGHTS' `neighbor` skin) is the same device. A skin of zero rebuilds every step.
//!
//! `T` may be any vector, chosen afresh at each check; it is the centre of the box of all
//! displacements, which makes the largest `|x_i - x_i^ref - T|` at most `sqrt(2)` times the
//! smallest possible. With `T = 0` (the usual Verlet test) a bed riding on its vibrating box
//! would count the box's own motion (up to 2 m/s at 7 mm and 45 Hz) against the skin; the
//! README's vibrated bed, thrown off its box at every cycle, still rebuilds about every 12 steps
//! with `T`, 9 % less often than without (docs/performance.md).

use crate::far_level::{BodyPair, SweepAndPrune};
use crate::near_level::{CandidateVertex, CellParams, pair_candidates};
use ballast_geom::{Aabb, BoundingCircle, Polygon, Pose, Vec2};
use rayon::prelude::*;

/// Share of the skin a body may move before the list is rebuilt: half the skin for each body
/// of a pair, less 10 % kept against rounding.
const REBUILD_SHARE: f64 = 0.45;

/// Pairs per parallel chunk of a rebuild.
const CHUNK: usize = 256;

/// Counts of a neighbour list.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NeighbourStats {
    /// Times the list was built.
    pub builds: u64,
    /// Times it was asked to be current.
    pub refreshes: u64,
    /// Pairs in the collision heap of the last build (grown boxes, after the circle filter and
    /// the pair filter).
    pub heap_pairs: usize,
    /// Pairs with at least one candidate vertex (the list the near level walks).
    pub pairs: usize,
    /// Candidate vertices.
    pub candidates: usize,
    /// Wall-clock time spent building the list (hulls, far level, candidates).
    pub build_time: std::time::Duration,
}

/// What a rebuild needs to know about the world.
pub struct ListInputs<'a, S, K, C> {
    /// Pose of every body now.
    pub poses: &'a [Pose],
    /// Shape of body `i`, in its body frame.
    pub shape: S,
    /// Largest outward cell margin of any material, m.
    pub margin: f64,
    /// Shorten the heap with circle hulls.
    pub circle_filter: bool,
    /// Whether a far-level pair can ever have contacts (e.g. not two fixed bodies).
    pub keep_pair: K,
    /// Cell parameters of a pair.
    pub cell: C,
}

/// What one chunk of a rebuild lists: its pairs with candidates, their cells, how many candidates
/// each has, and the candidates.
#[derive(Debug, Clone, Default)]
struct ChunkScratch {
    pairs: Vec<BodyPair>,
    cells: Vec<CellParams>,
    counts: Vec<u32>,
    candidates: Vec<CandidateVertex>,
}

impl ChunkScratch {
    fn clear(&mut self) {
        self.pairs.clear();
        self.cells.clear();
        self.counts.clear();
        self.candidates.clear();
    }
}

/// The neighbour list (module docs).
#[derive(Debug, Clone, Default)]
pub struct NeighbourList {
    skin: f64,
    far_level: SweepAndPrune,
    boxes: Vec<Aabb>,
    circles: Vec<BoundingCircle>,
    heap: Vec<BodyPair>,
    /// Poses at the last build.
    reference: Vec<Pose>,
    /// Per body, `R_i + m`: how far from its centroid a point that matters can be.
    reach: Vec<f64>,
    /// Pairs with candidates, sorted.
    pairs: Vec<BodyPair>,
    /// The sensitivity cell of each pair, fixed when it was listed (its candidates depend on
    /// it): the near level reads it in list order instead of looking up two bodies' materials.
    cells: Vec<CellParams>,
    /// `candidates[offsets[k]..offsets[k + 1]]` belong to `pairs[k]`.
    offsets: Vec<u32>,
    candidates: Vec<CandidateVertex>,
    /// Per chunk of a rebuild: what it lists, concatenated in heap order afterwards.
    scratch: Vec<ChunkScratch>,
    built: bool,
    stats: NeighbourStats,
}

impl NeighbourList {
    /// An empty list with skin `skin` (m, >= 0).
    pub fn new(skin: f64) -> Self {
        Self {
            skin: skin.max(0.0),
            ..Self::default()
        }
    }

    /// The skin, m.
    pub fn skin(&self) -> f64 {
        self.skin
    }

    /// Forgets the list: the next [`NeighbourList::refresh`] rebuilds it (after bodies were
    /// added or states were changed from outside).
    pub fn invalidate(&mut self) {
        self.built = false;
    }

    /// Counts.
    pub fn stats(&self) -> NeighbourStats {
        self.stats
    }

    /// The pairs that have candidates, sorted `(i, j)`, `i < j`.
    pub fn pairs(&self) -> &[BodyPair] {
        &self.pairs
    }

    /// The sensitivity cell of `pairs()[k]`.
    pub fn cell(&self, k: usize) -> CellParams {
        self.cells[k]
    }

    /// Candidate vertices of `pairs()[k]`, in the near level's order.
    pub fn candidates(&self, k: usize) -> &[CandidateVertex] {
        &self.candidates[self.offsets[k] as usize..self.offsets[k + 1] as usize]
    }

    /// Whether the list built for the reference poses still holds for `poses`: every body's
    /// displacement since the build, less the bodies' common translation `T`, within the share
    /// of the skin (module docs). `T` is the centre of the box of all displacements, so that a
    /// bed moving with its vibrating box keeps its list; min and max are exact in any order, so
    /// the answer does not depend on the thread count.
    fn holds_for(&self, poses: &[Pose]) -> bool {
        if !self.built || self.reference.len() != poses.len() {
            return false;
        }
        let displacements = self
            .reference
            .par_iter()
            .zip(poses.par_iter())
            .with_min_len(4096)
            .map(|(old, now)| {
                let d = now.position - old.position;
                (d, d)
            });
        let (low, high) = displacements.reduce(
            || (Vec2::splat(f64::INFINITY), Vec2::splat(f64::NEG_INFINITY)),
            |a, b| (a.0.min(b.0), a.1.max(b.1)),
        );
        let common = 0.5 * (low + high);
        if !common.is_finite() {
            return false;
        }
        let limit = REBUILD_SHARE * self.skin;
        self.reference
            .par_iter()
            .zip(&self.reach)
            .zip(poses.par_iter())
            .with_min_len(4096)
            .all(|((old, reach), now)| {
                let moved = (now.position - old.position - common).length()
                    + reach * (now.rotation() - old.rotation()).length();
                moved <= limit
            })
    }

    /// Makes the list valid for `inputs.poses`, rebuilding it if some body has moved too
    /// far. Returns whether it was rebuilt. The result does not depend on the thread count.
    pub fn refresh<'a, S, K, C>(&mut self, inputs: ListInputs<'a, S, K, C>) -> bool
    where
        S: Fn(usize) -> &'a Polygon + Sync,
        K: Fn(u32, u32) -> bool,
        C: Fn(u32, u32) -> CellParams + Sync,
    {
        self.stats.refreshes += 1;
        let clock = std::time::Instant::now();
        let ListInputs {
            poses,
            shape,
            margin,
            circle_filter,
            keep_pair,
            cell,
        } = inputs;
        if self.holds_for(poses) {
            return false;
        }
        // 1. Square and circle hulls grown by the margin and half the skin.
        let grow = margin + 0.5 * self.skin;
        poses
            .par_iter()
            .enumerate()
            .with_min_len(1024)
            .map(|(i, pose)| shape(i).aabb(pose).expanded(grow))
            .collect_into_vec(&mut self.boxes);
        self.circles.clear();
        self.circles.extend(
            poses
                .iter()
                .enumerate()
                .map(|(i, pose)| shape(i).bounding_circle(pose).expanded(grow)),
        );
        // 2. Far level: incremental sort and sweep of the bound lists; the collision heap.
        self.far_level.update(&self.boxes);
        self.heap.clear();
        if circle_filter {
            self.far_level
                .pairs_with_circle_filter(&self.circles, &mut self.heap);
        } else {
            self.heap.extend_from_slice(self.far_level.pairs());
        }
        self.heap.retain(|&(a, b)| keep_pair(a, b));
        // 3. Candidate vertices per pair, in parallel over chunks; concatenated in heap order.
        let chunks = self.heap.len().div_ceil(CHUNK);
        self.scratch.resize_with(chunks, Default::default);
        let skin = self.skin;
        self.heap
            .par_chunks(CHUNK)
            .zip(self.scratch.par_iter_mut())
            .for_each(|(heap, chunk)| {
                chunk.clear();
                for &(a, b) in heap {
                    let (i, j) = (a as usize, b as usize);
                    let pair_cell = cell(a, b);
                    let found = pair_candidates(
                        shape(i),
                        &poses[i],
                        shape(j),
                        &poses[j],
                        pair_cell,
                        skin,
                        &mut chunk.candidates,
                    );
                    if found > 0 {
                        chunk.pairs.push((a, b));
                        chunk.cells.push(pair_cell);
                        chunk.counts.push(found as u32);
                    }
                }
            });
        self.pairs.clear();
        self.cells.clear();
        self.candidates.clear();
        self.offsets.clear();
        self.offsets.push(0);
        for ChunkScratch {
            pairs,
            cells,
            counts,
            candidates,
        } in &self.scratch[..chunks]
        {
            self.pairs.extend_from_slice(pairs);
            self.cells.extend_from_slice(cells);
            self.candidates.extend_from_slice(candidates);
            let mut end = *self.offsets.last().unwrap_or(&0);
            for &c in counts {
                end += c;
                self.offsets.push(end);
            }
        }
        self.reference.clear();
        self.reference.extend_from_slice(poses);
        self.reach.clear();
        self.reach
            .extend((0..poses.len()).map(|i| shape(i).bounding_radius() + margin));
        self.built = true;
        self.stats.builds += 1;
        self.stats.heap_pairs = self.heap.len();
        self.stats.pairs = self.pairs.len();
        self.stats.candidates = self.candidates.len();
        self.stats.build_time += clock.elapsed();
        true
    }
}
