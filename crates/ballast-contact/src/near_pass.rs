//! Stage 3 of the paper's loop over a whole world: the near level (sensitivity cells) run on
//! every pair of a [`NeighbourList`] with the pair's candidate vertices, giving the keys of the
//! contacts found, in element-key order, and the vertices found deeper than `d` (a fault).
//!
//! The pairs are split into chunks tested in parallel; each chunk keeps its own scratch from step
//! to step and the chunks' keys are concatenated in list order, so the outcome does not depend on
//! the thread count. The list is sorted and each pair reports its contacts owner by owner,
//! vertex by vertex, so the concatenation is already sorted by [`ElementKey`].

use crate::elements::ElementKey;
use crate::near_level::{VertexOwner, detect_candidate_keys};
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

    /// Tests every pair of `list` (current for `poses`) in the sensitivity cell it was listed
    /// with, and writes the keys of the contacts found into `keys`, sorted. `shape(i)` is body
    /// `i`'s polygon in its frame.
    pub fn run<'a, S>(
        &mut self,
        list: &NeighbourList,
        poses: &[Pose],
        shape: S,
        keys: &mut Vec<ElementKey>,
    ) -> NearPassOutcome
    where
        S: Fn(usize) -> &'a Polygon + Sync,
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
                    let counts = detect_candidate_keys(
                        shape(a as usize),
                        &poses[a as usize],
                        shape(b as usize),
                        &poses[b as usize],
                        list.cell(k),
                        list.candidates(k),
                        (a, b),
                        &mut chunk.keys,
                    );
                    if counts.deep_vertices > 0 {
                        chunk.deep += counts.deep_vertices;
                        // Named (vertex body, edge body), as `NearPassOutcome::deep_pair` says.
                        let pair = match counts.first_deep_owner {
                            Some(VertexOwner::Second) => (b, a),
                            _ => (a, b),
                        };
                        chunk.deep_pair.get_or_insert(pair);
                    }
                }
            });
        let mut outcome = NearPassOutcome {
            pairs_tested: pairs.len(),
            ..Default::default()
        };
        keys.clear();
        let found: usize = self.chunks[..chunks].iter().map(|c| c.keys.len()).sum();
        crate::buffers::reserve_with_slack(keys, found);
        for chunk in &self.chunks[..chunks] {
            keys.extend_from_slice(&chunk.keys);
            outcome.deep_vertices += chunk.deep;
            outcome.deep_pair = outcome.deep_pair.or(chunk.deep_pair);
        }
        debug_assert!(keys.windows(2).all(|w| w[0] < w[1]));
        outcome
    }
}
