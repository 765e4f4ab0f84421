//! The order of contact element keys (`ElementKey`'s docs): pair first, then which body of the
//! pair owns the vertex, then vertex and edge. Found untested by mutation testing
//! (docs/testing.md): a key that forgot which body owns the vertex compared two different
//! elements as equal.

use ballast_contact::ElementKey;
use std::cmp::Ordering;

fn key(vertex_body: u32, vertex: u32, edge_body: u32, edge: u32) -> ElementKey {
    ElementKey::new(vertex_body, vertex, edge_body, edge)
}

#[test]
fn keys_of_one_pair_order_the_lower_bodys_vertices_first() {
    // The same indices with the bodies' roles swapped are two different elements.
    let lower_owns = key(1, 3, 2, 0);
    let higher_owns = key(2, 3, 1, 0);
    assert_eq!(lower_owns.cmp(&higher_owns), Ordering::Less);
    assert_eq!(higher_owns.cmp(&lower_owns), Ordering::Greater);
    // Ownership before vertex index: the lower body's vertex 7 before the higher body's vertex 0.
    assert!(key(1, 7, 2, 5) < key(2, 0, 1, 0));
    // Pair before everything: (1, 2) before (1, 3) whoever owns the vertex.
    assert!(key(2, 9, 1, 9) < key(1, 0, 3, 0));

    let mut keys = vec![
        key(2, 0, 1, 0),
        key(1, 7, 2, 5),
        key(1, 3, 2, 1),
        key(1, 3, 2, 0),
        key(3, 0, 1, 0),
        key(2, 3, 1, 0),
    ];
    keys.sort();
    assert_eq!(
        keys,
        vec![
            key(1, 3, 2, 0),
            key(1, 3, 2, 1),
            key(1, 7, 2, 5),
            key(2, 0, 1, 0),
            key(2, 3, 1, 0),
            key(3, 0, 1, 0),
        ]
    );
}
