//! Which contact elements act on each body, in element order: the per-body lists that let the
//! generalised forces be summed per body in parallel and still in the order of the serial
//! scatter (element by element), so the sums are bitwise the same on any number of threads.
//!
//! Stored compressed (CSR): `offsets[b]..offsets[b + 1]` indexes `entries`, each entry an element
//! index shifted left by one with the low bit telling the side (0: the body owns the vertex, 1:
//! the edge). Built by counting, so each body's entries come in increasing element order.

use crate::elements::ContactElement;

/// Per-body lists of the elements acting on it (module docs).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct BodyIncidence {
    offsets: Vec<u32>,
    entries: Vec<u32>,
    /// Fill cursor per body while building (kept to avoid allocating).
    cursor: Vec<u32>,
}

/// Which side of an element a body is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// The body owns the element's vertex.
    Vertex,
    /// The body owns the element's edge.
    Edge,
}

impl BodyIncidence {
    /// Builds the lists of `elements` for `bodies` bodies (every element's bodies must be below
    /// `bodies`). Reuses its buffers: no allocation once they have grown.
    pub fn rebuild(&mut self, elements: &[ContactElement], bodies: usize) {
        self.offsets.clear();
        self.offsets.resize(bodies + 1, 0);
        for e in elements {
            self.offsets[e.key.vertex_body as usize + 1] += 1;
            self.offsets[e.key.edge_body as usize + 1] += 1;
        }
        for b in 0..bodies {
            self.offsets[b + 1] += self.offsets[b];
        }
        self.cursor.clear();
        self.cursor.extend_from_slice(&self.offsets[..bodies]);
        self.entries.clear();
        crate::buffers::reserve_with_slack(&mut self.entries, 2 * elements.len());
        self.entries.resize(2 * elements.len(), 0);
        for (i, e) in elements.iter().enumerate() {
            let i = i as u32;
            for (body, side) in [(e.key.vertex_body, 0), (e.key.edge_body, 1)] {
                let slot = &mut self.cursor[body as usize];
                self.entries[*slot as usize] = (i << 1) | side;
                *slot += 1;
            }
        }
    }

    /// The number of bodies it was built for.
    pub fn bodies(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// The elements acting on body `b`, in increasing element order, with the body's side.
    pub fn of(&self, b: usize) -> impl Iterator<Item = (usize, Side)> + '_ {
        let range = self.offsets[b] as usize..self.offsets[b + 1] as usize;
        self.entries[range].iter().map(|&entry| {
            let side = if entry & 1 == 0 { Side::Vertex } else { Side::Edge };
            ((entry >> 1) as usize, side)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::elements::ElementKey;

    fn element(vertex_body: u32, edge_body: u32) -> ContactElement {
        ContactElement {
            key: ElementKey::new(vertex_body, 0, edge_body, 0),
            ..ContactElement::default()
        }
    }

    #[test]
    fn each_body_lists_its_elements_in_element_order_with_its_side() {
        let elements = [element(0, 1), element(2, 0), element(1, 2), element(0, 2)];
        let mut incidence = BodyIncidence::default();
        incidence.rebuild(&elements, 4);
        assert_eq!(incidence.bodies(), 4);
        let of = |b| incidence.of(b).collect::<Vec<_>>();
        assert_eq!(of(0), vec![(0, Side::Vertex), (1, Side::Edge), (3, Side::Vertex)]);
        assert_eq!(of(1), vec![(0, Side::Edge), (2, Side::Vertex)]);
        assert_eq!(of(2), vec![(1, Side::Vertex), (2, Side::Edge), (3, Side::Edge)]);
        assert_eq!(of(3), vec![]);
        // Rebuilt for fewer elements, nothing of the old lists is left.
        incidence.rebuild(&elements[..1], 3);
        assert_eq!(incidence.bodies(), 3);
        assert_eq!(incidence.of(0).collect::<Vec<_>>(), vec![(0, Side::Vertex)]);
        assert_eq!(incidence.of(2).count(), 0);
    }
}
