//! Far level of collision detection: sort and sweep over persistent sorted bound lists.
//!
//! Every body is enclosed in its square hull, an axis-aligned box [`Aabb`]. Following Agapov,
//! Pogorelov & Bidulya, who use the "linked linear list" method of B. Muth, P. Eberhard and
//! S. Luding ("Contact simulation for many particles considering adhesion", *Mechanics of
//! Structures and Machines*, 2002), the lower and upper bounds of all boxes are kept, for each
//! axis, in one list sorted by coordinate, and the pairs whose boxes overlap form the *collision
//! heap* that the near level ([`crate::near_level`]) examines.
//!
//! ## Overlap from the order of the bounds
//!
//! Two closed boxes overlap when, on both axes, `a.min <= b.max` and `b.min <= a.max`. In a list
//! ordered by coordinate, with a lower bound placed before an upper bound of equal coordinate,
//! `a.min <= b.max` holds exactly when `a.min` comes before `b.max`. Touching boxes therefore
//! overlap, as in [`Aabb::overlaps`].
//!
//! ## Incremental update by insertion sort
//!
//! The lists persist from step to step (the sweep and prune of Cohen, Lin, Manocha & Ponamgi,
//! "I-COLLIDE", 1995; Yade's `InsertionSortCollider` is the reference implementation for granular
//! media). Each step writes the new bounds into the lists in their old order and restores the
//! order by insertion sort. Bodies move little per step, so the lists are nearly sorted and the
//! sort costs `O(N + S)` for `S` swaps. Insertion sort swaps exactly the pairs of entries whose
//! relative order changed, each once, so every change of an `a.min`-versus-`b.max` relation is
//! seen as one swap event of two bounds of different bodies:
//!
//! - a lower bound moving before an upper bound: the pair may start to overlap. It *enters* the
//!   heap if its boxes now overlap on both axes;
//! - an upper bound moving before a lower bound: the pair stops overlapping on this axis. It
//!   *leaves* the heap if its boxes overlapped on both axes at the last update (it was in it);
//! - two lower or two upper bounds: no relation changes.
//!
//! This keeps the heap exact: a pair that overlaps now has all four relations in the
//! "lower before upper" state, so it saw no leaving event, and it either was in the heap already
//! (no event at all) or saw an entering event. A pair that does not overlap now has a relation
//! in the "upper before lower" state, which either changed this step (a leaving event, which
//! removes it if it was in) or already held last step (it was not in). The heap is never
//! rebuilt: the events of a step are sorted and merged into the sorted heap in one linear pass,
//! and a step without events leaves it untouched.
//!
//! Each bound carries its body's interval on the other axis, both this step's and the last
//! update's, coarsened to 32-bit keys (a conservative test: it never rejects an overlap). The
//! many swaps between bodies that are far apart on the other axis (a dense bed projects whole
//! rows of bodies onto nearly the same coordinates) are so dismissed without looking up the
//! bodies; only the few remaining candidates are checked on the exact boxes, this step's for
//! entering and the last update's for leaving.
//!
//! A step with large motion can cost `O(N^2)` swaps; once the swaps of a step exceed
//! [`SWAP_BUDGET_PER_BOUND`] per bound the update falls back to [`SweepAndPrune::rebuild`].
//! Callers who want the heap to stay valid for several steps (Yade's "Verlet distance") pass
//! enlarged boxes ([`Aabb::expanded`]).
//!
//! ## Rebuild
//!
//! [`SweepAndPrune::rebuild`] sorts both lists from scratch and sweeps once along the axis with
//! fewer one-dimensional overlaps (counted in a linear pass over each sorted list), keeping the
//! boxes open on that axis in an active set and testing the other axis directly. The pairs are
//! then bucketed by first body, which sorts them in `O(N + P)`.
//!
//! ## Circle hulls
//!
//! [`SweepAndPrune::pairs_with_circle_filter`] drops the heap pairs whose bounding circles are
//! disjoint, the paper's "additional use of circle hulls". A circle hull contains its polygon, so
//! only pairs that cannot touch are dropped.
//!
//! ## Exactness and determinism
//!
//! Coordinates are compared through an order-preserving map of `f64` to `u64` (with `-0.0`
//! folded into `+0.0`), so comparisons are exact and cheap. A box that has a NaN coordinate or a
//! lower bound above its upper bound on either axis is *improper*: it takes part in no pair, here
//! and in [`brute_force_pairs`]. No hashing is used: the heap is a sorted vector of `(i, j)` with
//! `i < j`, the same for the same sequence of boxes on every run and platform.

use ballast_geom::{Aabb, BoundingCircle};

/// A pair of body indices `(i, j)` with `i < j`, the indices into the box slice.
pub type BodyPair = (u32, u32);

/// Swaps allowed per bound (two bounds per body and axis) in one [`SweepAndPrune::update`]
/// before it gives up on insertion sort and rebuilds. A rebuild costs about as much as this many
/// swaps: `O(N log N)` for the sorts plus the sweep.
pub const SWAP_BUDGET_PER_BOUND: usize = 16;

/// Most bodies handled: indices are `u32`, and `u32::MAX` marks "not in the active set".
/// Boxes beyond this count are ignored.
const MAX_BODIES: usize = u32::MAX as usize;

/// Keys `[min, max]` of one box on one axis.
type Interval = [u64; 2];

/// Keys of one box: `[x, y]` intervals.
type BoxKeys = [Interval; 2];

/// An interval with coarsened keys ([`coarse`]), for a quick conservative overlap test.
type CoarseInterval = [u32; 2];

/// Keys of an improper box: the lower bound after and the upper bound before every proper
/// bound, on both axes, so that it overlaps nothing.
const IMPROPER: BoxKeys = [[u64::MAX, 0], [u64::MAX, 0]];

/// What one [`SweepAndPrune::update`] or [`SweepAndPrune::rebuild`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct UpdateStats {
    /// Whether the lists were rebuilt from scratch: an explicit rebuild, a change of body count
    /// or a step whose swaps exceeded the budget.
    pub rebuilt: bool,
    /// Swaps of adjacent bounds made by insertion sort, both axes (0 for a rebuild).
    pub swaps: usize,
    /// Pairs that entered the heap.
    pub entered: usize,
    /// Pairs that left the heap.
    pub left: usize,
}

/// One bound of one box in the sorted list of an axis.
#[derive(Debug, Clone, Copy)]
struct Bound {
    /// Order-preserving key of the coordinate ([`ordered_key`]).
    key: u64,
    /// The body.
    body: u32,
    /// Upper bound (`true`) or lower bound.
    is_max: bool,
    /// The body's interval on the other axis at this update, coarsened ([`coarse`]).
    other: CoarseInterval,
    /// The body's interval on the other axis at the last update, coarsened.
    other_before: CoarseInterval,
}

impl Bound {
    /// Whether `self` sorts strictly before `other`: by coordinate, a lower bound before an
    /// upper bound at equal coordinate (closed intervals: touching boxes overlap).
    #[inline(always)]
    fn precedes(&self, other: &Bound) -> bool {
        self.key < other.key || (self.key == other.key && !self.is_max && other.is_max)
    }
}

/// An entry of the active set of the rebuild sweep: a box open on the sweep axis, with its
/// interval on the other axis.
#[derive(Debug, Clone, Copy)]
struct Active {
    other: Interval,
    body: u32,
}

/// Sort and sweep with persistent sorted bound lists and an incrementally maintained collision
/// heap (see the [module documentation](self)).
///
/// ```
/// use ballast_contact::far_level::SweepAndPrune;
/// use ballast_geom::{Aabb, Vec2};
///
/// let unit = |x: f64| Aabb { min: Vec2::new(x, 0.0), max: Vec2::new(x + 1.0, 1.0) };
/// let mut far = SweepAndPrune::new();
/// far.update(&[unit(0.0), unit(1.0), unit(3.0)]);
/// assert_eq!(far.pairs(), &[(0, 1)]);
/// far.update(&[unit(0.0), unit(2.5), unit(3.0)]);
/// assert_eq!(far.pairs(), &[(1, 2)]);
/// ```
#[derive(Debug, Clone, Default)]
pub struct SweepAndPrune {
    /// Per body: keys of this update's box.
    keys: Vec<BoxKeys>,
    /// Per body: keys of the last update's box (the one the heap was made for).
    keys_before: Vec<BoxKeys>,
    /// Per axis: all bounds, sorted by [`Bound::precedes`].
    bounds: [Vec<Bound>; 2],
    /// The collision heap, sorted, `i < j`.
    pairs: Vec<BodyPair>,
    /// Pairs that entered during the current update (possibly repeated).
    entered: Vec<BodyPair>,
    /// Pairs that left during the current update (possibly repeated).
    left: Vec<BodyPair>,
    /// Merge output, and the previous heap during a rebuild.
    scratch: Vec<BodyPair>,
    /// Unsorted pairs of the rebuild sweep.
    raw: Vec<BodyPair>,
    /// Bucket boundaries of the rebuild's counting sort, one per body plus one.
    buckets: Vec<usize>,
    /// Per body: position in `active`, or `u32::MAX`.
    active_slot: Vec<u32>,
    /// Active set of the rebuild sweep.
    active: Vec<Active>,
}

impl SweepAndPrune {
    /// An empty far level (no bodies, empty heap).
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of bodies of the last update.
    pub fn body_count(&self) -> usize {
        self.keys.len()
    }

    /// Updates the lists and the heap to this step's boxes, one per body.
    ///
    /// With the same body count as the last call, the bounds are re-sorted by insertion sort and
    /// the heap is changed by the swap events only. A different body count (or a first call, or
    /// a step with more than [`SWAP_BUDGET_PER_BOUND`] swaps per bound) rebuilds instead.
    pub fn update(&mut self, boxes: &[Aabb]) -> UpdateStats {
        let n = boxes.len().min(MAX_BODIES);
        if n != self.body_count() || self.bounds[0].len() != 2 * n {
            return self.rebuild(boxes);
        }
        std::mem::swap(&mut self.keys, &mut self.keys_before);
        load_keys(&mut self.keys, &boxes[..n]);
        self.entered.clear();
        self.left.clear();
        let budget = SWAP_BUDGET_PER_BOUND * 4 * n + 64;
        let mut swaps = 0;
        for axis in 0..2 {
            let events = Events {
                keys: &self.keys,
                keys_before: &self.keys_before,
                entered: &mut self.entered,
                left: &mut self.left,
            };
            match insertion_sort(&mut self.bounds[axis], axis, events, budget - swaps) {
                Some(axis_swaps) => swaps += axis_swaps,
                None => {
                    // Too much motion for insertion sort to pay off: the partly sorted lists
                    // are discarded and rebuilt from this update's keys.
                    return self.rebuild_from_keys();
                }
            }
        }
        let (entered, left) = self.merge_events();
        UpdateStats {
            rebuilt: false,
            swaps,
            entered,
            left,
        }
    }

    /// Rebuilds the lists and the heap from scratch (sort and one sweep), one box per body.
    /// Used for a change of body count, and as the reference for [`SweepAndPrune::update`].
    pub fn rebuild(&mut self, boxes: &[Aabb]) -> UpdateStats {
        let n = boxes.len().min(MAX_BODIES);
        load_keys(&mut self.keys, &boxes[..n]);
        self.rebuild_from_keys()
    }

    /// The collision heap: the pairs `(i, j)`, `i < j`, whose boxes overlap (closed boxes, so
    /// touching counts), sorted.
    pub fn pairs(&self) -> &[BodyPair] {
        &self.pairs
    }

    /// Appends to `out`, in the heap's sorted order, the heap pairs whose circle hulls are not
    /// disjoint. `circles[i]` must contain body `i`; a pair whose circles are missing (`circles`
    /// too short) or not comparable (NaN) is kept, so the filter only removes pairs that cannot
    /// touch.
    pub fn pairs_with_circle_filter(&self, circles: &[BoundingCircle], out: &mut Vec<BodyPair>) {
        out.extend(self.pairs.iter().copied().filter(|&(i, j)| {
            match (circles.get(i as usize), circles.get(j as usize)) {
                (Some(a), Some(b)) => !circles_disjoint(a, b),
                _ => true,
            }
        }));
    }

    /// Sorts both lists from this update's keys, sweeps, and replaces the heap.
    fn rebuild_from_keys(&mut self) -> UpdateStats {
        let n = self.body_count();
        for axis in 0..2 {
            let list = &mut self.bounds[axis];
            list.clear();
            list.reserve(2 * n);
            for (body, keys) in self.keys.iter().enumerate() {
                let body = body as u32;
                let other = coarse(keys[1 - axis]);
                for is_max in [false, true] {
                    list.push(Bound {
                        key: keys[axis][is_max as usize],
                        body,
                        is_max,
                        other,
                        other_before: other,
                    });
                }
            }
            // A total order (body as the last key) so the lists do not depend on the sort.
            list.sort_unstable_by_key(|b| (b.key, b.is_max, b.body));
        }
        let sweep_axis = if count_axis_overlaps(&self.bounds[1], &self.keys, 1)
            < count_axis_overlaps(&self.bounds[0], &self.keys, 0)
        {
            1
        } else {
            0
        };
        self.sweep(sweep_axis);
        std::mem::swap(&mut self.pairs, &mut self.scratch);
        bucket_sort_pairs(&self.raw, n, &mut self.buckets, &mut self.pairs);
        let (entered, left) = count_differences(&self.scratch, &self.pairs);
        UpdateStats {
            rebuilt: true,
            swaps: 0,
            entered,
            left,
        }
    }

    /// One sweep along `axis` over its sorted list into `raw` (unsorted pairs, `i < j`).
    fn sweep(&mut self, axis: usize) {
        self.raw.clear();
        self.active.clear();
        self.active_slot.clear();
        self.active_slot.resize(self.body_count(), u32::MAX);
        for bound in &self.bounds[axis] {
            let body = bound.body as usize;
            let [axis_min, axis_max] = self.keys[body][axis];
            if axis_min > axis_max {
                // Improper boxes have lower key > upper key on both axes and take part in nothing.
                continue;
            }
            if bound.is_max {
                let slot = self.active_slot[body] as usize;
                self.active.swap_remove(slot);
                if let Some(moved) = self.active.get(slot) {
                    self.active_slot[moved.body as usize] = slot as u32;
                }
                self.active_slot[body] = u32::MAX;
            } else {
                let other = self.keys[body][1 - axis];
                for open in &self.active {
                    if intervals_overlap(open.other, other) {
                        self.raw.push(ordered_pair(open.body, bound.body));
                    }
                }
                self.active_slot[body] = self.active.len() as u32;
                self.active.push(Active {
                    other,
                    body: bound.body,
                });
            }
        }
    }

    /// Sorts and deduplicates this update's events and merges them into the heap in one pass.
    /// Returns the numbers of pairs that entered and left.
    fn merge_events(&mut self) -> (usize, usize) {
        if self.entered.is_empty() && self.left.is_empty() {
            return (0, 0);
        }
        self.entered.sort_unstable();
        self.entered.dedup();
        self.left.sort_unstable();
        self.left.dedup();
        let (entered, left) = (&self.entered, &self.left);
        let out = &mut self.scratch;
        out.clear();
        out.reserve(self.pairs.len() + entered.len());
        let (mut e, mut l) = (0, 0);
        for &pair in &self.pairs {
            while e < entered.len() && entered[e] < pair {
                out.push(entered[e]);
                e += 1;
            }
            if e < entered.len() && entered[e] == pair {
                // Cannot happen (an entering pair did not overlap before); kept once if it does.
                e += 1;
            }
            while l < left.len() && left[l] < pair {
                l += 1;
            }
            if l < left.len() && left[l] == pair {
                l += 1;
                continue;
            }
            out.push(pair);
        }
        out.extend_from_slice(&entered[e..]);
        std::mem::swap(&mut self.pairs, &mut self.scratch);
        (self.entered.len(), self.left.len())
    }
}

/// The collision heap by testing all `N (N - 1) / 2` pairs with [`Aabb::overlaps`]: the
/// reference for [`SweepAndPrune`]. Improper boxes (a NaN, or a lower bound above the upper
/// bound) take part in no pair. Sorted, `i < j`.
pub fn brute_force_pairs(boxes: &[Aabb]) -> Vec<BodyPair> {
    let boxes = &boxes[..boxes.len().min(MAX_BODIES)];
    let mut pairs = Vec::new();
    for (i, a) in boxes.iter().enumerate() {
        if !is_proper(a) {
            continue;
        }
        for (j, b) in boxes.iter().enumerate().skip(i + 1) {
            if is_proper(b) && a.overlaps(b) {
                pairs.push((i as u32, j as u32));
            }
        }
    }
    pairs
}

/// Whether the box has no NaN and its lower bound is at most its upper bound on both axes.
#[inline]
fn is_proper(b: &Aabb) -> bool {
    b.min.x <= b.max.x && b.min.y <= b.max.y
}

/// Whether two circle hulls are certainly disjoint (false for NaN, so such pairs are kept).
#[inline]
fn circles_disjoint(a: &BoundingCircle, b: &BoundingCircle) -> bool {
    let reach = a.radius + b.radius;
    a.center.distance_squared(b.center) > reach * reach
}

/// Maps a non-NaN `f64` to a `u64` with the same order (`-0.0` and `+0.0` both map to the key
/// of `+0.0`, so that they compare equal as in `f64`). Positive numbers get the sign bit set;
/// negative numbers have all bits flipped, which reverses their order of magnitude.
#[inline]
fn ordered_key(value: f64) -> u64 {
    let bits = (value + 0.0).to_bits();
    if bits >> 63 == 1 { !bits } else { bits | (1 << 63) }
}

/// Writes the keys of `boxes` (resizing to their count); improper boxes get keys that overlap
/// nothing.
fn load_keys(keys: &mut Vec<BoxKeys>, boxes: &[Aabb]) {
    keys.clear();
    keys.extend(boxes.iter().map(|b| {
        if is_proper(b) {
            [
                [ordered_key(b.min.x), ordered_key(b.max.x)],
                [ordered_key(b.min.y), ordered_key(b.max.y)],
            ]
        } else {
            IMPROPER
        }
    }));
}

/// Whether two closed intervals (keys, exact or coarse) overlap.
#[inline(always)]
fn intervals_overlap<K: PartialOrd>(a: [K; 2], b: [K; 2]) -> bool {
    a[0] <= b[1] && b[0] <= a[1]
}

/// The upper 32 bits of the keys (sign, exponent and 20 mantissa bits: a relative resolution of
/// about `1e-6`). The map is monotone, so `a <= b` implies `coarse(a) <= coarse(b)`: coarse
/// intervals overlap whenever the exact ones do, and the coarse test only ever lets through
/// extra candidates, which the exact test then rejects. Bounds stay at 32 bytes.
#[inline(always)]
fn coarse(interval: Interval) -> CoarseInterval {
    [(interval[0] >> 32) as u32, (interval[1] >> 32) as u32]
}

/// Whether two boxes (keys) overlap on both axes.
#[inline(always)]
fn boxes_overlap(a: &BoxKeys, b: &BoxKeys) -> bool {
    intervals_overlap(a[0], b[0]) && intervals_overlap(a[1], b[1])
}

#[inline(always)]
fn ordered_pair(a: u32, b: u32) -> BodyPair {
    if a < b { (a, b) } else { (b, a) }
}

/// What the insertion sort of one axis reads (box keys) and writes (heap events).
struct Events<'a> {
    keys: &'a [BoxKeys],
    keys_before: &'a [BoxKeys],
    entered: &'a mut Vec<BodyPair>,
    left: &'a mut Vec<BodyPair>,
}

/// Writes this update's keys into the list of `axis` in its old order and restores the order
/// by insertion sort, recording the swap events (see the module documentation). Returns the
/// number of swaps, or `None` (list left partly sorted) once they exceed `budget`.
fn insertion_sort(list: &mut [Bound], axis: usize, events: Events<'_>, budget: usize) -> Option<usize> {
    let Events {
        keys,
        keys_before,
        entered,
        left,
    } = events;
    let other_axis = 1 - axis;
    // The new keys are written in a pass of their own: its lookups by body index are
    // independent of each other, so their cache misses overlap.
    for bound in list.iter_mut() {
        let body_keys = &keys[bound.body as usize];
        bound.key = body_keys[axis][bound.is_max as usize];
        bound.other_before = bound.other;
        bound.other = coarse(body_keys[other_axis]);
    }
    let mut swaps = 0;
    for i in 1..list.len() {
        let moving = list[i];
        // Scan down to the insertion point, reading only; the passed entries are then shifted
        // up by one in a single move.
        let mut hole = i;
        while hole > 0 && moving.precedes(&list[hole - 1]) {
            let passed = &list[hole - 1];
            if moving.is_max != passed.is_max {
                // The cached other-axis intervals dismiss most swaps; the full boxes are looked
                // up only for pairs that overlap there.
                let (a, b) = (moving.body as usize, passed.body as usize);
                if !moving.is_max {
                    if intervals_overlap(moving.other, passed.other)
                        && a != b
                        && boxes_overlap(&keys[a], &keys[b])
                    {
                        entered.push(ordered_pair(moving.body, passed.body));
                    }
                } else if intervals_overlap(moving.other_before, passed.other_before)
                    && a != b
                    && boxes_overlap(&keys_before[a], &keys_before[b])
                {
                    left.push(ordered_pair(moving.body, passed.body));
                }
            }
            hole -= 1;
        }
        if hole < i {
            list.copy_within(hole..i, hole + 1);
            list[hole] = moving;
            swaps += i - hole;
            if swaps > budget {
                return None;
            }
        }
    }
    Some(swaps)
}

/// Number of pairs of proper boxes whose intervals overlap on `axis` (the work of a sweep along
/// it), from its sorted list in one pass.
fn count_axis_overlaps(list: &[Bound], keys: &[BoxKeys], axis: usize) -> u64 {
    let (mut open, mut overlaps) = (0u64, 0u64);
    for bound in list {
        let [min, max] = keys[bound.body as usize][axis];
        if min > max {
            continue;
        }
        if bound.is_max {
            open -= 1;
        } else {
            overlaps += open;
            open += 1;
        }
    }
    overlaps
}

/// Sorts `raw` pairs (`i < j`, first index below `n`, no duplicates) into `out`: counting sort
/// by `i`, then a sort of each (short) bucket by `j`.
fn bucket_sort_pairs(raw: &[BodyPair], n: usize, buckets: &mut Vec<usize>, out: &mut Vec<BodyPair>) {
    buckets.clear();
    buckets.resize(n + 1, 0);
    for &(i, _) in raw {
        buckets[i as usize + 1] += 1;
    }
    for k in 1..=n {
        buckets[k] += buckets[k - 1];
    }
    out.clear();
    out.resize(raw.len(), (0, 0));
    // buckets[i] is the next free slot of bucket i; after placement it is the end of bucket i.
    for &pair in raw {
        let slot = &mut buckets[pair.0 as usize];
        out[*slot] = pair;
        *slot += 1;
    }
    let mut start = 0;
    for &end in &buckets[..n] {
        out[start..end].sort_unstable();
        start = end;
    }
}

/// Numbers of pairs only in `new` and only in `old`, both sorted.
fn count_differences(old: &[BodyPair], new: &[BodyPair]) -> (usize, usize) {
    let (mut o, mut n) = (0, 0);
    let (mut only_new, mut only_old) = (0, 0);
    while o < old.len() && n < new.len() {
        match old[o].cmp(&new[n]) {
            std::cmp::Ordering::Less => {
                only_old += 1;
                o += 1;
            }
            std::cmp::Ordering::Greater => {
                only_new += 1;
                n += 1;
            }
            std::cmp::Ordering::Equal => {
                o += 1;
                n += 1;
            }
        }
    }
    (only_new + new.len() - n, only_old + old.len() - o)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ballast_geom::Vec2;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64Mcg;

    fn aabb(x0: f64, y0: f64, x1: f64, y1: f64) -> Aabb {
        Aabb {
            min: Vec2::new(x0, y0),
            max: Vec2::new(x1, y1),
        }
    }

    #[test]
    fn ordered_key_preserves_order_and_folds_signed_zero() {
        let values = [
            f64::NEG_INFINITY,
            -1e300,
            -1.0,
            -f64::MIN_POSITIVE,
            -0.0,
            0.0,
            f64::MIN_POSITIVE,
            1.0,
            1e300,
            f64::INFINITY,
        ];
        for a in values {
            for b in values {
                assert_eq!(
                    a.partial_cmp(&b).unwrap(),
                    ordered_key(a).cmp(&ordered_key(b)),
                    "{a} vs {b}"
                );
            }
        }
        assert!(ordered_key(f64::INFINITY) < IMPROPER[0][0]);
        assert!(ordered_key(f64::NEG_INFINITY) > IMPROPER[0][1]);
    }

    #[test]
    fn coarse_keys_are_monotone() {
        let mut rng = Pcg64Mcg::seed_from_u64(5);
        for _ in 0..10_000 {
            let a = rng.random_range(-100.0..100.0);
            let b = a + rng.random_range(0.0..1e-5);
            let (ka, kb) = (ordered_key(a), ordered_key(b));
            assert!(ka <= kb);
            let [ca, cb] = coarse([ka, kb]);
            assert!(ca <= cb, "{a} {b}");
        }
    }

    #[test]
    fn gaps_below_the_coarse_resolution_are_resolved_exactly() {
        // On x the boxes are apart by one ulp (same coarse key), touching, or overlapping by
        // one ulp; on y they slide through each other, so every pair gets swap events whose
        // coarse x test passes and the exact test decides.
        let gap = 1.0 + f64::EPSILON;
        let columns = [(0.0, 1.0), (gap, 2.0), (1.0, 2.0), (1.0 - f64::EPSILON, 2.0)];
        let mut far = SweepAndPrune::new();
        for step in 0..60 {
            let boxes: Vec<Aabb> = columns
                .iter()
                .enumerate()
                .map(|(k, &(x0, x1))| {
                    let y = if k % 2 == 0 { 0.1 } else { -0.1 } * (step as f64 - 30.0);
                    aabb(x0, y, x1, y + 0.5)
                })
                .collect();
            far.update(&boxes);
            assert_eq!(far.pairs(), brute_force_pairs(&boxes).as_slice(), "{step}");
        }
    }

    #[test]
    fn touching_boxes_overlap_and_separated_do_not() {
        let boxes = [
            aabb(0.0, 0.0, 1.0, 1.0),
            aabb(1.0, 1.0, 2.0, 2.0), // touches 0 at a corner
            aabb(2.0 + 1e-12, 0.0, 3.0, 1.0),
        ];
        let mut far = SweepAndPrune::new();
        far.update(&boxes);
        assert_eq!(far.pairs(), &[(0, 1)]);
        assert_eq!(far.pairs(), brute_force_pairs(&boxes).as_slice());
    }

    #[test]
    fn improper_boxes_take_part_in_nothing() {
        let boxes = [
            aabb(0.0, 0.0, 10.0, 10.0),
            aabb(5.0, 5.0, 4.0, 6.0), // inverted in x, inside box 0
            aabb(f64::NAN, 1.0, 2.0, 2.0),
            Aabb::from_points(&[]),
            aabb(1.0, 1.0, 2.0, 2.0),
            aabb(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::INFINITY),
        ];
        let mut far = SweepAndPrune::new();
        far.update(&boxes);
        let expected = vec![(0, 4), (0, 5), (4, 5)];
        assert_eq!(far.pairs(), expected.as_slice());
        assert_eq!(brute_force_pairs(&boxes), expected);
        // Boxes turning improper and back are handled by the incremental path too.
        let mut moved = boxes;
        moved.swap(1, 4);
        let stats = far.update(&moved);
        assert!(!stats.rebuilt);
        assert_eq!(far.pairs(), brute_force_pairs(&moved).as_slice());
    }

    #[test]
    fn no_motion_costs_no_swaps_and_exact_shift_keeps_order() {
        let mut rng = Pcg64Mcg::seed_from_u64(7);
        let boxes: Vec<Aabb> = (0..300)
            .map(|_| {
                let x = rng.random_range(0.0..10.0);
                let y = rng.random_range(0.0..10.0);
                aabb(x, y, x + rng.random_range(0.1..1.0), y + 0.5)
            })
            .collect();
        let mut far = SweepAndPrune::new();
        assert!(far.update(&boxes).rebuilt);
        let before = far.pairs().to_vec();
        let stats = far.update(&boxes);
        assert_eq!(
            stats,
            UpdateStats {
                rebuilt: false,
                swaps: 0,
                entered: 0,
                left: 0
            }
        );
        // A shift by a power of two is exact for these magnitudes: the order cannot change.
        let shifted: Vec<Aabb> = boxes
            .iter()
            .map(|b| aabb(b.min.x + 16.0, b.min.y - 32.0, b.max.x + 16.0, b.max.y - 32.0))
            .collect();
        assert_eq!(far.update(&shifted).swaps, 0);
        assert_eq!(far.pairs(), before.as_slice());
    }

    #[test]
    fn incremental_events_match_rebuild_and_brute_force() {
        let mut rng = Pcg64Mcg::seed_from_u64(11);
        let n = 200;
        // Coordinates on a coarse lattice, so equal bounds and touching boxes are frequent.
        let lattice = |v: f64| (v * 4.0).round() / 4.0;
        let mut centres: Vec<Vec2> = (0..n)
            .map(|_| Vec2::new(rng.random_range(0.0..8.0), rng.random_range(0.0..8.0)))
            .collect();
        let half = 0.25;
        let mut far = SweepAndPrune::new();
        let mut reference = SweepAndPrune::new();
        for step in 0..200 {
            for c in &mut centres {
                *c += Vec2::new(rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3));
            }
            let boxes: Vec<Aabb> = centres
                .iter()
                .map(|c| {
                    let (x, y) = (lattice(c.x), lattice(c.y));
                    aabb(x - half, y - half, x + half, y + half)
                })
                .collect();
            let stats = far.update(&boxes);
            assert_eq!(stats.rebuilt, step == 0);
            reference.rebuild(&boxes);
            let brute = brute_force_pairs(&boxes);
            assert_eq!(far.pairs(), brute.as_slice(), "step {step}");
            assert_eq!(reference.pairs(), brute.as_slice(), "step {step}");
        }
    }

    #[test]
    fn stats_count_entering_and_leaving_pairs() {
        let mut far = SweepAndPrune::new();
        let start = [aabb(0.0, 0.0, 1.0, 1.0), aabb(2.0, 0.0, 3.0, 1.0)];
        far.update(&start);
        assert!(far.pairs().is_empty());
        let together = [aabb(0.0, 0.0, 1.0, 1.0), aabb(0.5, 0.0, 1.5, 1.0)];
        let stats = far.update(&together);
        assert_eq!((stats.entered, stats.left), (1, 0));
        assert_eq!(far.pairs(), &[(0, 1)]);
        let stats = far.update(&start);
        assert_eq!((stats.entered, stats.left), (0, 1));
        assert!(far.pairs().is_empty());
        let stats = far.rebuild(&together);
        assert_eq!((stats.rebuilt, stats.entered, stats.left), (true, 1, 0));
    }

    #[test]
    fn large_motion_falls_back_to_rebuild() {
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        let random_boxes = |rng: &mut Pcg64Mcg| -> Vec<Aabb> {
            (0..500)
                .map(|_| {
                    let x = rng.random_range(0.0..20.0);
                    let y = rng.random_range(0.0..20.0);
                    aabb(x, y, x + 0.7, y + 0.7)
                })
                .collect::<Vec<_>>()
        };
        let mut far = SweepAndPrune::new();
        far.update(&random_boxes(&mut rng));
        let fresh = random_boxes(&mut rng);
        let stats = far.update(&fresh);
        assert!(stats.rebuilt, "{stats:?}");
        assert_eq!(far.pairs(), brute_force_pairs(&fresh).as_slice());
    }

    #[test]
    fn circle_filter_keeps_pairs_it_cannot_exclude() {
        let boxes = [
            aabb(0.0, 0.0, 2.0, 2.0),
            aabb(1.5, 1.5, 3.5, 3.5),
            aabb(1.0, 0.0, 3.0, 2.0),
        ];
        let circles: Vec<BoundingCircle> = boxes
            .iter()
            .map(|b| BoundingCircle {
                center: (b.min + b.max) / 2.0,
                radius: 1.0,
            })
            .collect();
        let mut far = SweepAndPrune::new();
        far.update(&boxes);
        assert_eq!(far.pairs(), &[(0, 1), (0, 2), (1, 2)]);
        let mut out = vec![(7, 9)];
        far.pairs_with_circle_filter(&circles, &mut out);
        // Corner pair (0, 1): centres 1.5 * sqrt(2) = 2.12 apart > 2 radii: dropped.
        assert_eq!(out, vec![(7, 9), (0, 2), (1, 2)]);
        out.clear();
        far.pairs_with_circle_filter(&circles[..1], &mut out);
        assert_eq!(out, far.pairs());
    }
}
