//! Contact force elements: created when the near level reports a vertex in a sensitivity cell,
//! kept with their friction history while the contact lasts, destroyed when it breaks (items 3
//! and 4 of the paper's loop).
//!
//! An element is keyed by `(vertex body, vertex, edge body, edge)`, so the same vertex in the same
//! cell on the next step finds its element and its tangential spring. When the vertex slides
//! across a corner onto a neighbouring edge of the same body the key changes; the history is then
//! transferred deliberately: the new element inherits the spring projected onto its own tangent,
//! `xi_new = xi_old (t_old . t_new)`. Keeping the displacement (rather than resetting it) keeps a
//! stone that sticks on a corner from losing its hold for one step; projecting it keeps the
//! stored energy from growing (`|t_old . t_new| <= 1`).

use crate::force_law::{ContactForce, ContactGeometry, FrictionMode};
use crate::material::ContactLaw;
use rayon::prelude::*;

/// Identity of a contact element.
///
/// Keys are ordered pair first, `(lower body, higher body, which of the two owns the vertex,
/// vertex, edge)`, which is exactly the order in which the near level reports contacts when it
/// walks the sorted collision heap: the detected list needs no sorting.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct ElementKey {
    /// Body owning the vertex.
    pub vertex_body: u32,
    /// Vertex index in that body's polygon.
    pub vertex: u32,
    /// Body owning the edge.
    pub edge_body: u32,
    /// Edge index in that body's polygon.
    pub edge: u32,
}

impl ElementKey {
    /// Vertex `vertex` of `vertex_body` in the cell of edge `edge` of `edge_body`.
    pub fn new(vertex_body: u32, vertex: u32, edge_body: u32, edge: u32) -> Self {
        Self {
            vertex_body,
            vertex,
            edge_body,
            edge,
        }
    }

    /// `(lower body, higher body, vertex owned by the higher body, vertex)`: the part shared by
    /// the elements of one vertex against one body.
    fn prefix(&self) -> (u32, u32, bool, u32) {
        let (lo, hi) = (
            self.vertex_body.min(self.edge_body),
            self.vertex_body.max(self.edge_body),
        );
        (lo, hi, self.vertex_body > self.edge_body, self.vertex)
    }
}

impl Ord for ElementKey {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.prefix()
            .cmp(&other.prefix())
            .then(self.edge.cmp(&other.edge))
    }
}

impl PartialOrd for ElementKey {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

/// Which force law an element follows: its pair of materials' law, by index, with the normal
/// dashpot sized for this element's bodies. Only the dashpot depends on the element (on its
/// effective mass, and for the explicit method on the step); the stiffnesses, the friction and
/// the cap are the pair's, kept once in the owner's table instead of in every element (an
/// element is 96 bytes instead of 128; tested below).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, Default, PartialEq)]
pub struct ElementLaw {
    /// Index of the pair's law in the table of the world the element belongs to
    /// (`ballast_integrate::World`: materials `a <= b` at `a * materials + b`).
    pub pair: u32,
    /// `c_n` of this element, N s/m.
    pub normal_damping: f64,
}

impl ElementLaw {
    /// The element's full law: `pair_law` (the law of its pair, the table's entry
    /// [`ElementLaw::pair`]) with this element's dashpot.
    #[inline]
    pub fn resolve(&self, pair_law: &ContactLaw) -> ContactLaw {
        ContactLaw {
            normal_damping: self.normal_damping,
            ..*pair_law
        }
    }
}

/// A live contact force element with its committed state.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, Default, PartialEq)]
pub struct ContactElement {
    /// Its key.
    pub key: ElementKey,
    /// Where it sits on both bodies.
    pub geometry: ContactGeometry,
    /// Its force law: the pair's, with its own dashpot.
    pub law: ElementLaw,
    /// Committed tangential spring displacement `xi`, m.
    pub spring: f64,
    /// Committed friction mode.
    pub mode: FrictionMode,
}

/// What one synchronisation did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ElementChanges {
    /// Elements that continued from the previous step.
    pub kept: usize,
    /// New elements.
    pub created: usize,
    /// New elements that took over a neighbouring edge's spring.
    pub transferred: usize,
    /// Elements whose contact broke.
    pub destroyed: usize,
}

/// The set of live contact elements, sorted by key (so iteration order is deterministic).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Default)]
pub struct ContactElements {
    elements: Vec<ContactElement>,
    #[serde(skip)]
    previous: Vec<ContactElement>,
    /// Which set of keys this is ([`ContactElements::revision`]).
    #[serde(skip)]
    revision: u64,
}

/// Source of [`ContactElements::revision`]: unique in the process, so that two sets that differ
/// never share one.
static NEXT_REVISION: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

impl ContactElements {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// The live elements, sorted by key.
    pub fn as_slice(&self) -> &[ContactElement] {
        &self.elements
    }

    /// A number that names this set of keys: it changes at every synchronisation that changes
    /// the keys, and sets with the same nonzero revision (a set and its clones) hold the same
    /// keys in the same order. 0
    /// means unknown (a new or deserialised set): a cache keyed by it must be rebuilt.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// Number of live elements.
    pub fn len(&self) -> usize {
        self.elements.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.elements.is_empty()
    }

    /// Replaces the live set by this step's detections (keys sorted, without duplicates),
    /// keeping the history of continuing contacts, transferring it across corners, and
    /// destroying the rest. `describe` gives the geometry and force law of a new element; a
    /// continuing element keeps its own, which depend on the key alone (the vertex and edge in
    /// their body frames, the pair's materials and masses). Uses internal buffers: no allocation
    /// in steady state.
    ///
    /// Every detected key gives exactly one element, so element `i` of the new set comes from
    /// key `i`: the keys are merged with the old set in chunks, in parallel, each chunk writing
    /// its own slice of the result. The outcome does not depend on the thread count.
    pub fn synchronize(
        &mut self,
        detected: &[ElementKey],
        describe: impl Fn(&ElementKey) -> (ContactGeometry, ElementLaw) + Sync,
    ) -> ElementChanges {
        debug_assert!(detected.windows(2).all(|w| w[0] < w[1]));
        std::mem::swap(&mut self.elements, &mut self.previous);
        // Reuse the buffer of two steps ago as it is: every slot is overwritten below.
        let n = detected.len();
        self.elements.truncate(n);
        crate::buffers::reserve_with_slack(&mut self.elements, n);
        self.elements.resize(n, ContactElement::default());
        let old = &self.previous;
        let mut changes = self
            .elements
            .par_chunks_mut(SYNCHRONIZE_CHUNK)
            .zip(detected.par_chunks(SYNCHRONIZE_CHUNK))
            .map(|(out, keys)| merge_chunk(old, detected, keys, out, &describe))
            .reduce(ElementChanges::default, |a, b| ElementChanges {
                kept: a.kept + b.kept,
                created: a.created + b.created,
                transferred: a.transferred + b.transferred,
                destroyed: 0,
            });
        changes.destroyed = old.len() - changes.kept;
        // Every old key kept and no other: the same keys in the same order keep their revision
        // (a bed at rest keeps its set for many steps, and the caches keyed by it stay valid).
        let same_keys = changes.kept == n && old.len() == n;
        if !same_keys || self.revision == 0 {
            self.revision = NEXT_REVISION.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
        changes
    }

    /// Gives every live element the law `law(key)`, keeping its geometry and history (for a
    /// change of the pair laws, e.g. dashpots sized for new masses).
    pub fn set_laws(&mut self, law: impl Fn(&ElementKey) -> ElementLaw) {
        for element in &mut self.elements {
            element.law = law(&element.key);
        }
    }

    /// The keys of `detected` (sorted, as for [`ContactElements::synchronize`]) that are
    /// *arrivals*: a vertex touching a body it had no element with in the live set. A key that
    /// differs from a live one only by its edge is the same vertex sliding onto a neighbouring
    /// edge of the same body (its history is transferred), not an arrival.
    pub fn arrivals<'a>(&'a self, detected: &'a [ElementKey]) -> impl Iterator<Item = &'a ElementKey> + 'a {
        let live = &self.elements;
        let mut cursor = 0;
        detected.iter().filter(move |key| {
            let prefix = key.prefix();
            while cursor < live.len() && live[cursor].key.prefix() < prefix {
                cursor += 1;
            }
            !(cursor < live.len() && live[cursor].key.prefix() == prefix)
        })
    }

    /// Commits the state of an accepted step: `forces[i]` is the evaluation of element `i`.
    pub fn commit(&mut self, forces: &[ContactForce]) {
        debug_assert_eq!(forces.len(), self.elements.len());
        self.elements
            .par_iter_mut()
            .zip(forces.par_iter())
            .with_min_len(4096)
            .for_each(|(e, f)| {
                e.spring = f.spring;
                e.mode = f.mode;
            });
    }
}

/// Detected keys per chunk of a parallel synchronisation.
const SYNCHRONIZE_CHUNK: usize = 4096;

/// Merges one chunk of the sorted detected keys with the old elements, writing element `i` of
/// `out` for `keys[i]`; `detected` is the whole list (a corner transfer needs to know whether an
/// old element's key is still detected anywhere).
fn merge_chunk(
    old: &[ContactElement],
    detected: &[ElementKey],
    keys: &[ElementKey],
    out: &mut [ContactElement],
    describe: &impl Fn(&ElementKey) -> (ContactGeometry, ElementLaw),
) -> ElementChanges {
    let mut changes = ElementChanges::default();
    let Some(first) = keys.first() else {
        return changes;
    };
    let mut cursor = old.partition_point(|e| e.key < *first);
    let mut next = 0;
    while next < keys.len() {
        let key = &keys[next];
        while cursor < old.len() && old[cursor].key < *key {
            cursor += 1;
        }
        if cursor < old.len() && old[cursor].key == *key {
            // A run of continuing elements is copied as a block, history and all.
            let (run_start, out_start) = (cursor, next);
            while next < keys.len() && cursor < old.len() && old[cursor].key == keys[next] {
                next += 1;
                cursor += 1;
            }
            out[out_start..next].copy_from_slice(&old[run_start..cursor]);
            changes.kept += cursor - run_start;
            continue;
        }
        let (geometry, law) = describe(key);
        let mut element = ContactElement {
            key: *key,
            geometry,
            law,
            spring: 0.0,
            mode: FrictionMode::Sticking,
        };
        // A vertex that has slid onto another edge of the same body: an old element with the
        // same (vertex body, vertex, edge body) whose own key is no longer detected.
        let start = old.partition_point(|e| e.key.prefix() < key.prefix());
        let end = old.partition_point(|e| e.key.prefix() <= key.prefix());
        if let Some(source) = old[start..end]
            .iter()
            .find(|e| detected.binary_search(&e.key).is_err())
        {
            let projection = source
                .geometry
                .edge_direction_local
                .dot(element.geometry.edge_direction_local);
            element.spring = source.spring * projection;
            element.mode = source.mode;
            changes.transferred += 1;
        }
        out[next] = element;
        next += 1;
        changes.created += 1;
    }
    changes
}

#[cfg(test)]
mod tests {
    use super::*;
    use ballast_geom::Vec2;

    fn key(vertex_body: u32, vertex: u32, edge_body: u32, edge: u32) -> ElementKey {
        ElementKey::new(vertex_body, vertex, edge_body, edge)
    }

    #[test]
    fn arrivals_are_vertices_new_to_a_body_not_corner_transfers() {
        let mut elements = ContactElements::new();
        elements.synchronize(&[key(0, 1, 1, 0), key(2, 0, 1, 3)], along(Vec2::X));
        // (0,1) against body 1 slides onto edge 1 (a transfer); vertex 2 of body 0 and the
        // vertex of body 2 against body 3 arrive; (2,0) against body 1 continues.
        let mut detected = vec![key(0, 1, 1, 1), key(0, 2, 1, 0), key(2, 0, 1, 3), key(2, 0, 3, 0)];
        detected.sort();
        let arrivals: Vec<ElementKey> = elements.arrivals(&detected).copied().collect();
        assert_eq!(arrivals, vec![key(0, 2, 1, 0), key(2, 0, 3, 0)]);
        assert_eq!(elements.arrivals(&[]).count(), 0);
        assert_eq!(ContactElements::new().arrivals(&detected).count(), detected.len());
    }

    #[test]
    fn the_revision_changes_with_the_keys_and_only_with_them() {
        let mut elements = ContactElements::new();
        assert_eq!(elements.revision(), 0);
        let keys = [key(0, 1, 1, 0), key(2, 0, 1, 3)];
        elements.synchronize(&keys, along(Vec2::X));
        let first = elements.revision();
        assert_ne!(first, 0);
        // The same keys again: the same set, the same revision (caches keyed by it stay).
        elements.synchronize(&keys, along(Vec2::X));
        assert_eq!(elements.revision(), first);
        // One key dropped, one moved to another edge, one added: a new revision each time.
        elements.synchronize(&keys[..1], along(Vec2::X));
        let dropped = elements.revision();
        assert_ne!(dropped, first);
        elements.synchronize(&[key(0, 1, 1, 1)], along(Vec2::X));
        let moved = elements.revision();
        assert_ne!(moved, dropped);
        elements.synchronize(&[key(0, 1, 1, 1), key(2, 0, 1, 3)], along(Vec2::X));
        assert_ne!(elements.revision(), moved);
        // A set that lost its revision (deserialised) gets a new one even with the same keys.
        let mut restored: ContactElements = elements.clone();
        restored.revision = 0;
        restored.synchronize(&[key(0, 1, 1, 1), key(2, 0, 1, 3)], along(Vec2::X));
        assert_ne!(restored.revision(), 0);
    }

    /// The size docs/performance.md's memory figures count on ("The element's law by
    /// reference"): the law kept by reference made the element 96 bytes, from 128.
    #[test]
    fn an_element_is_96_bytes() {
        assert_eq!(std::mem::size_of::<ContactElement>(), 96);
    }

    #[test]
    fn an_element_law_is_its_pairs_law_with_its_own_dashpot() {
        let pair = ContactLaw {
            normal_stiffness: 1e9,
            normal_damping: 0.0,
            tangential_stiffness: 5e8,
            tangential_damping: 3.0,
            friction: 0.6,
            dashpot_cap: 1.0,
        };
        let law = ElementLaw {
            pair: 7,
            normal_damping: 250.0,
        }
        .resolve(&pair);
        assert_eq!(
            law,
            ContactLaw {
                normal_damping: 250.0,
                ..pair
            }
        );
    }

    /// Gives every new element the edge direction `direction`.
    fn along(direction: Vec2) -> impl Fn(&ElementKey) -> (ContactGeometry, ElementLaw) + Sync {
        move |_| {
            (
                ContactGeometry {
                    vertex_local: Vec2::ZERO,
                    edge_start_local: Vec2::ZERO,
                    edge_direction_local: direction,
                },
                ElementLaw::default(),
            )
        }
    }

    fn force_with_spring(spring: f64) -> ContactForce {
        ContactForce {
            spring,
            mode: FrictionMode::Sticking,
            ..Default::default()
        }
    }

    #[test]
    fn history_survives_and_broken_contacts_go() {
        let mut set = ContactElements::new();
        let a = key(0, 1, 2, 3);
        let b = key(1, 0, 2, 0);
        let c = set.synchronize(&[a, b], along(Vec2::X));
        assert_eq!((c.created, c.kept, c.destroyed), (2, 0, 0));
        set.commit(&[force_with_spring(1e-4), force_with_spring(2e-4)]);
        let c = set.synchronize(&[a], |_| panic!("a continuing element is not described again"));
        assert_eq!((c.created, c.kept, c.destroyed), (0, 1, 1));
        assert_eq!(set.as_slice()[0].spring, 1e-4);
    }

    #[test]
    fn sliding_across_a_corner_transfers_the_projected_spring() {
        let mut set = ContactElements::new();
        let before = key(0, 1, 2, 3);
        set.synchronize(&[before], along(Vec2::X));
        set.commit(&[force_with_spring(1e-3)]);
        // The vertex moved onto edge 4, turned by 60 degrees.
        let after = key(0, 1, 2, 4);
        let c = set.synchronize(&[after], along(Vec2::from_angle(std::f64::consts::FRAC_PI_3)));
        assert_eq!((c.created, c.transferred, c.destroyed), (1, 1, 1));
        approx::assert_relative_eq!(set.as_slice()[0].spring, 0.5e-3, epsilon = 1e-15);
        // A contact of another vertex does not inherit it.
        let mut set2 = ContactElements::new();
        set2.synchronize(&[before], along(Vec2::X));
        set2.commit(&[force_with_spring(1e-3)]);
        set2.synchronize(&[key(0, 2, 2, 4)], along(Vec2::X));
        assert_eq!(set2.as_slice()[0].spring, 0.0);
    }
}
