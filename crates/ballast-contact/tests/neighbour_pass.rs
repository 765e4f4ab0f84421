//! The neighbour list and the near-level pass over it, tested in their own crate (until mutation
//! testing, docs/testing.md, only ballast-integrate's tests ran them): the pass finds exactly the
//! contacts of the near level over all pairs, the list holds only the pairs whose boxes grown by
//! the margin and half the skin overlap, it is reused while no body has moved 0.45 skin off the
//! bodies' common translation, a translation alone beyond that rebuilds it, and its counts say so.

use ballast_contact::near_level::{CellParams, detect_pair};
use ballast_contact::{ElementKey, ListInputs, NearPass, NeighbourList};
use ballast_geom::{Polygon, Pose, Vec2};

const MARGIN: f64 = 0.002;
const SKIN: f64 = 0.01;
const CELL: CellParams = CellParams {
    depth: 0.02,
    margin: MARGIN,
};

fn square(half: f64) -> Polygon {
    Polygon::try_new(vec![
        Vec2::new(-half, -half),
        Vec2::new(half, -half),
        Vec2::new(half, half),
        Vec2::new(-half, half),
    ])
    .unwrap()
}

/// A row of eight 100 mm squares, each overlapping the next by 5 mm and offset up and down by
/// 10 mm (so that no corner lies on an edge line), and two squares far away from the row and
/// from each other.
fn scene() -> (Vec<Polygon>, Vec<Pose>) {
    let mut poses: Vec<Pose> = (0..8)
        .map(|i| Pose::new(Vec2::new(0.095 * i as f64, 0.01 * (i % 2) as f64), 0.0))
        .collect();
    poses.push(Pose::new(Vec2::new(5.0, 0.0), 0.3));
    poses.push(Pose::new(Vec2::new(6.0, 0.0), 0.0));
    let shapes = poses.iter().map(|_| square(0.05)).collect();
    (shapes, poses)
}

fn refresh(list: &mut NeighbourList, shapes: &[Polygon], poses: &[Pose]) -> bool {
    list.refresh(ListInputs {
        poses,
        shape: |i: usize| &shapes[i],
        margin: MARGIN,
        circle_filter: true,
        keep_pair: |_: u32, _: u32| true,
        cell: |_: u32, _: u32| CELL,
    })
}

/// The near level over every pair, as element keys.
fn brute_force(shapes: &[Polygon], poses: &[Pose]) -> Vec<ElementKey> {
    let mut keys = Vec::new();
    for a in 0..shapes.len() {
        for b in a + 1..shapes.len() {
            let mut raw = Vec::new();
            detect_pair(&shapes[a], &poses[a], &shapes[b], &poses[b], CELL, &mut raw);
            keys.extend(raw.iter().map(|c| c.key(a as u32, b as u32)));
        }
    }
    keys.sort();
    keys
}

#[test]
fn the_pass_over_the_list_finds_the_contacts_of_all_pairs() {
    let (shapes, poses) = scene();
    let mut list = NeighbourList::new(SKIN);
    assert!(refresh(&mut list, &shapes, &poses));
    let mut keys = Vec::new();
    let outcome = NearPass::new().run(&list, &poses, |i| &shapes[i], &mut keys);
    let expected = brute_force(&shapes, &poses);
    // Each overlap puts two corners of one square into the other's cells.
    assert_eq!(expected.len(), 14, "{expected:?}");
    assert_eq!(keys, expected);
    assert_eq!(outcome.pairs_tested, 7);
    assert_eq!(outcome.deep_vertices, 0);
}

#[test]
fn the_list_holds_only_the_pairs_within_reach_and_counts_its_builds() {
    let (shapes, poses) = scene();
    let mut list = NeighbourList::new(SKIN);
    assert!(refresh(&mut list, &shapes, &poses));
    // Only neighbours in the row: the squares two apart are 90 mm apart, far beyond the margin
    // and the skin, and so are the two far squares.
    assert_eq!(
        list.pairs(),
        (0..7u32).map(|i| (i, i + 1)).collect::<Vec<_>>().as_slice()
    );
    let stats = list.stats();
    assert_eq!((stats.builds, stats.refreshes), (1, 1));
    assert_eq!(stats.heap_pairs, 7);
    assert_eq!(stats.pairs, 7);
    assert!(stats.candidates > 0);

    // The same poses, then a move of 0.4 skin: the list still holds.
    assert!(!refresh(&mut list, &shapes, &poses));
    let mut moved = poses.clone();
    moved[3].position.x += 0.4 * SKIN;
    assert!(!refresh(&mut list, &shapes, &moved));
    assert_eq!((list.stats().builds, list.stats().refreshes), (1, 3));

    // A translation (no rotation) of 0.8 skin of one body: 0.4 skin from the centre of all
    // displacements (the common translation), so the list still holds; of 1 skin, rebuilt.
    moved[3].position.x += 0.4 * SKIN;
    assert!(!refresh(&mut list, &shapes, &moved));
    moved[3].position.x += 0.2 * SKIN;
    assert!(refresh(&mut list, &shapes, &moved));
    assert_eq!((list.stats().builds, list.stats().refreshes), (2, 5));
}

#[test]
fn a_translation_of_every_body_keeps_the_list_and_its_contacts() {
    let (shapes, poses) = scene();
    let mut list = NeighbourList::new(SKIN);
    assert!(refresh(&mut list, &shapes, &poses));
    // The whole scene carried 120 skins away (a bed riding on its vibrating box), with body 2
    // moved a further 0.4 skin (the common translation is then 0.2 skin off everyone's) and
    // body 5 turned so that its corners move 0.2 skin more.
    let mut moved: Vec<Pose> = poses
        .iter()
        .map(|p| Pose::new(p.position + Vec2::new(100.0 * SKIN, -70.0 * SKIN), p.angle()))
        .collect();
    moved[2].position.y += 0.4 * SKIN;
    let reach = shapes[5].bounding_radius() + MARGIN;
    moved[5] = Pose::new(moved[5].position, 0.2 * SKIN / reach);
    assert!(
        !refresh(&mut list, &shapes, &moved),
        "rebuilt after a common translation"
    );
    assert_eq!(list.stats().builds, 1);
    let mut keys = Vec::new();
    NearPass::new().run(&list, &moved, |i| &shapes[i], &mut keys);
    assert_eq!(keys, brute_force(&shapes, &moved));
    // Body 2 a further 0.6 skin off the common motion: 1.0 skin against its neighbours.
    moved[2].position.y += 0.6 * SKIN;
    assert!(refresh(&mut list, &shapes, &moved));
}
