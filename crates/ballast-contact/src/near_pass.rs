//! Stage 3 of the paper's loop over a whole world: the near level (sensitivity cells) run on
//! every pair of a [`NeighbourList`] with the pair's candidate vertices, giving the keys of the
//! contacts found, in element-key order, and the vertices found deeper than `d` (a fault).
//!
//! The pairs are split into chunks tested in parallel; each chunk keeps its own scratch from step
//! to step and the chunks' keys are concatenated in list order, so the outcome does not depend on
//! the thread count. The list is sorted and each pair reports its contacts owner by owner,
//! vertex by vertex, so the concatenation is already sorted by [`ElementKey`].

use crate::elements::ElementKey;
use crate::near_level::{CellParams, VertexEdgeContact, VertexOwner, detect_candidates};
use crate::neighbour_list::NeighbourList;
use ballast_geom::{Polygon, Pose};
use rayon::prelude::*;

/// Pairs of the neighbour list per parallel chunk.
const CHUNK: usize = 256;

/// Scratch of one chunk, reused from step to step.
#[derive(Debug, Clone, Default)]
struct Chunk {
    /// Keys of the contacts found, in key order.
    keys: Vec<ElementKey>,
    /// The contacts of the pair being tested.
    raw: Vec<VertexEdgeContact>,
    /// Vertices deeper than the depth of sensitivity.
    deep: usize,
    /// One pair `(vertex body, edge body)` with a deep vertex.
    deep_pair: Option<(u32, u32)>,
}

/// What a near-level pass found besides the keys.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NearPassOutcome {
    /// Pairs tested (those of the neighbour list with candidate vertices).
    pub pairs_tested: usize,
    /// Vertices found deeper than the depth of sensitivity (a fault for the dynamics).
    pub deep_vertices: usize,
    /// The first pair `(vertex body, edge body)` in list order with a deep vertex.
    pub deep_pair: Option<(u32, u32)>,
}

/// The workspace of the near level over a world (module docs).
#[derive(Debug, Clone, Default)]
pub struct NearPass {
    chunks: Vec<Chunk>,
}

impl NearPass {
    /// A workspace with no scratch yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Tests every pair of `list` (current for `poses`) and writes the keys of the
    /// contacts found into `keys`, sorted. `shape(i)` is body `i`'s polygon in its frame and
    /// `cell(a, b)` the sensitivity cell of a pair.
    pub fn run<'a, S, C>(
        &mut self,
        list: &NeighbourList,
        poses: &[Pose],
        shape: S,
        cell: C,
        keys: &mut Vec<ElementKey>,
    ) -> NearPassOutcome
    where
        S: Fn(usize) -> &'a Polygon + Sync,
        C: Fn(usize, usize) -> CellParams + Sync,
    {
        let pairs = list.pairs();
        let chunks = pairs.len().div_ceil(CHUNK);
        self.chunks.resize_with(chunks, Chunk::default);
        self.chunks[..chunks]
            .par_iter_mut()
            .enumerate()
            .for_each(|(c, chunk)| {
                chunk.keys.clear();
                chunk.deep = 0;
                chunk.deep_pair = None;
                let start = c * CHUNK;
                for (k, &(a, b)) in pairs.iter().enumerate().skip(start).take(CHUNK) {
                    let (a, b) = (a as usize, b as usize);
                    chunk.raw.clear();
                    let counts = detect_candidates(
                        shape(a),
                        &poses[a],
                        shape(b),
                        &poses[b],
                        cell(a, b),
                        list.candidates(k),
                        &mut chunk.raw,
                    );
                    if counts.deep_vertices > 0 {
                        chunk.deep += counts.deep_vertices;
                        // Named (vertex body, edge body), as `NearPassOutcome::deep_pair` says.
                        let pair = match counts.first_deep_owner {
                            Some(VertexOwner::Second) => (b as u32, a as u32),
                            _ => (a as u32, b as u32),
                        };
                        chunk.deep_pair.get_or_insert(pair);
                    }
                    chunk
                        .keys
                        .extend(chunk.raw.iter().map(|c| c.key(a as u32, b as u32)));
                }
            });
        let mut outcome = NearPassOutcome {
            pairs_tested: pairs.len(),
            ..Default::default()
        };
        keys.clear();
        for chunk in &self.chunks[..chunks] {
            keys.extend_from_slice(&chunk.keys);
            outcome.deep_vertices += chunk.deep;
            outcome.deep_pair = outcome.deep_pair.or(chunk.deep_pair);
        }
        debug_assert!(keys.windows(2).all(|w| w[0] < w[1]));
        outcome
    }
}
