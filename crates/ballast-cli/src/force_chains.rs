//! Where the force-chain picture draws each contact of `contacts.csv` (issue 14, point 8):
//! between the centroids of two free bodies (stones, free sleepers), and from the free body's
//! centroid to the contact point when the other body is a wall or another body that is not
//! free (fixed or driven), whose centroid says nothing about where it is touched (the floor's
//! centroid lies under the middle of the box).

use crate::render::DrawnContact;
use crate::rows::{BodyRef, ContactRow, ShapeRow, StateRow};
use ballast_geom::Vec2;
use std::collections::HashMap;

/// The segment of one contact between bodies `a` and `b` touching at `point`: centroid to
/// centroid when both are free, else from the free body's centroid to `point` (from `point`
/// to itself when neither is free).
pub fn contact_segment(a: (Vec2, bool), b: (Vec2, bool), point: Vec2) -> (Vec2, Vec2) {
    match (a, b) {
        ((from, true), (to, true)) => (from, to),
        ((from, true), (_, false)) | ((_, false), (from, true)) => (from, point),
        _ => (point, point),
    }
}

/// The drawn contacts of a saved final state: `shapes` and `state` by world index (the rows of
/// `shapes.csv` and `final_state.csv`), `contacts` the rows of `contacts.csv`, whose ends name
/// bodies by scene id or wall name (checked by the reader; a contact naming a body the shapes
/// do not hold is not drawn).
pub fn force_chain_segments(
    shapes: &[ShapeRow],
    state: &[StateRow],
    contacts: &[ContactRow],
) -> Vec<DrawnContact> {
    let index: HashMap<&BodyRef, usize> = shapes.iter().enumerate().map(|(i, s)| (&s.id, i)).collect();
    let end = |body: &BodyRef| {
        index.get(body).map(|&i| {
            (
                Vec2::new(state[i].x, state[i].y),
                !shapes[i].fixed && !shapes[i].driven,
            )
        })
    };
    contacts
        .iter()
        .filter_map(|c| {
            let (from, to) = contact_segment(end(&c.from)?, end(&c.to)?, Vec2::new(c.x, c.y));
            Some(DrawnContact {
                from,
                to,
                force: c.force,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wall_contacts_end_at_the_contact_point() {
        let (stone, other, wall, point) = (
            Vec2::new(0.0, 1.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(5.0, -1.0),
            Vec2::new(0.1, 0.9),
        );
        assert_eq!(
            contact_segment((stone, true), (other, true), point),
            (stone, other)
        );
        assert_eq!(
            contact_segment((stone, true), (wall, false), point),
            (stone, point)
        );
        assert_eq!(
            contact_segment((wall, false), (stone, true), point),
            (stone, point)
        );
    }
}
