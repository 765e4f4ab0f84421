//! Properties of contact detection on random input (proptest): the far level equals brute
//! force over random motion sequences (including degenerate and improper boxes and changes of
//! body count), the near level is symmetric in the order of the pair, and every reported depth
//! is the geometric distance of the vertex below the edge line, recomputed in world
//! coordinates. See `docs/reliability.md`.

use ballast_contact::far_level::{SweepAndPrune, brute_force_pairs};
use ballast_contact::{
    CellParams, ElementKey, VertexCorner, VertexEdgeContact, VertexOwner, detect_candidate_keys, detect_pair,
    pair_candidates,
};
use ballast_geom::{Aabb, BoundingCircle, Polygon, Pose, Vec2, cross, perp};
use proptest::prelude::*;
use std::f64::consts::TAU;

// ---------------------------------------------------------------------------------------------
// Far level

/// A box given by centre and half sizes; `snap` puts everything on a 0.25 grid so that boxes
/// share coordinates (touching boxes count as overlapping) and zero sizes occur.
fn make_box(cx: f64, cy: f64, hx: f64, hy: f64, snap: bool) -> Aabb {
    let (cx, cy, hx, hy) = if snap {
        let s = |v: f64| (v * 4.0).round() / 4.0;
        (s(cx), s(cy), s(hx), s(hy))
    } else {
        (cx, cy, hx, hy)
    };
    Aabb {
        min: Vec2::new(cx - hx, cy - hy),
        max: Vec2::new(cx + hx, cy + hy),
    }
}

/// What happens to one body in one step.
#[derive(Debug, Clone, Copy)]
enum Motion {
    /// A small move (most steps of a simulation).
    Small(f64, f64),
    /// A jump anywhere in the domain (a rebuild or many swaps).
    Jump(f64, f64),
    /// The box turns improper: a NaN coordinate.
    NotANumber,
    /// The box turns improper: lower bound above upper bound.
    Inverted,
    /// The box collapses to its centre (zero size).
    Collapse,
}

fn motion() -> impl Strategy<Value = Motion> {
    prop_oneof![
        12 => (-0.1f64..0.1, -0.1f64..0.1).prop_map(|(x, y)| Motion::Small(x, y)),
        2 => (0.0f64..5.0, 0.0f64..5.0).prop_map(|(x, y)| Motion::Jump(x, y)),
        1 => Just(Motion::NotANumber),
        1 => Just(Motion::Inverted),
        1 => Just(Motion::Collapse),
    ]
}

/// One step: a motion per body (the list is cycled if the body count grew) and a change of
/// the body count (bodies added at the end or removed from it).
type Step = (Vec<Motion>, i8);

fn steps() -> impl Strategy<Value = Vec<Step>> {
    prop::collection::vec(
        (
            prop::collection::vec(motion(), 1..48),
            prop_oneof![8 => Just(0i8), 1 => -3i8..4],
        ),
        1..12,
    )
}

fn apply(b: &Aabb, m: Motion) -> Aabb {
    let centre = 0.5 * (b.min + b.max);
    let half = 0.5 * (b.max - b.min);
    match m {
        Motion::Small(x, y) => Aabb {
            min: b.min + Vec2::new(x, y),
            max: b.max + Vec2::new(x, y),
        },
        Motion::Jump(x, y) => {
            let half = if half.is_finite() && half.min_element() >= 0.0 {
                half
            } else {
                Vec2::splat(0.2)
            };
            Aabb {
                min: Vec2::new(x, y) - half,
                max: Vec2::new(x, y) + half,
            }
        }
        Motion::NotANumber => Aabb {
            min: Vec2::new(f64::NAN, b.min.y),
            max: b.max,
        },
        Motion::Inverted => Aabb {
            min: b.max + Vec2::splat(0.01),
            max: b.min,
        },
        Motion::Collapse => Aabb {
            min: centre,
            max: centre,
        },
    }
}

/// The circle around a box (centre and half diagonal), as the world gives bodies.
fn circle_of(b: &Aabb) -> BoundingCircle {
    BoundingCircle {
        center: 0.5 * (b.min + b.max),
        radius: 0.5 * (b.max - b.min).length(),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Over random motion sequences the incrementally maintained heap is exactly the set of
    /// overlapping proper boxes found by testing all pairs, and the circle filter keeps exactly
    /// the heap pairs whose circles meet.
    #[test]
    fn far_level_equals_brute_force(
        initial in prop::collection::vec((0.0f64..5.0, 0.0f64..5.0, 0.0f64..0.6, 0.0f64..0.6), 0..40),
        snap in any::<bool>(),
        steps in steps(),
    ) {
        let mut boxes: Vec<Aabb> =
            initial.iter().map(|&(cx, cy, hx, hy)| make_box(cx, cy, hx, hy, snap)).collect();
        let mut far = SweepAndPrune::new();
        for (k, (motions, change)) in steps.iter().enumerate() {
            far.update(&boxes);
            let brute = brute_force_pairs(&boxes);
            prop_assert_eq!(far.pairs(), brute.as_slice(), "step {} with {} boxes", k, boxes.len());
            prop_assert_eq!(far.body_count(), boxes.len());

            let circles: Vec<BoundingCircle> = boxes.iter().map(circle_of).collect();
            let mut filtered = Vec::new();
            far.pairs_with_circle_filter(&circles, &mut filtered);
            let expected: Vec<(u32, u32)> = brute
                .iter()
                .copied()
                // The discs' own test (squared distances): at an exact tie, which snapped boxes
                // produce, `distance <= r1 + r2` and the squared form can round differently.
                .filter(|&(i, j)| circles[i as usize].overlaps(&circles[j as usize]))
                .collect();
            prop_assert_eq!(filtered, expected, "circle filter at step {}", k);

            for (i, b) in boxes.iter_mut().enumerate() {
                let m = motions[i % motions.len()];
                *b = apply(b, if snap { snapped(m) } else { m });
            }
            if *change > 0 {
                for i in 0..*change as usize {
                    let x = (i as f64 * 0.37 + k as f64 * 0.11) % 5.0;
                    boxes.push(make_box(x, 5.0 - x, 0.3, 0.2, snap));
                }
            } else {
                let keep = boxes.len().saturating_sub(change.unsigned_abs() as usize);
                boxes.truncate(keep);
            }
        }
    }
}

/// Motions on the 0.25 grid of snapped scenes (NaN and inversions stay as they are).
fn snapped(m: Motion) -> Motion {
    let s = |v: f64| (v * 4.0).round() / 4.0;
    match m {
        Motion::Small(x, y) => Motion::Small(s(x * 5.0), s(y * 5.0)),
        Motion::Jump(x, y) => Motion::Jump(s(x), s(y)),
        other => other,
    }
}

// ---------------------------------------------------------------------------------------------
// Near level

/// A star-shaped polygon (simple by construction) centred on its centroid: vertices at angles
/// spaced in proportion to `gaps`, at `scale * radii[i]` from the origin.
fn star(scale: f64, gaps: &[f64], radii: &[f64]) -> Option<Polygon> {
    let total: f64 = gaps.iter().sum();
    let mut angle = 0.0;
    let vertices = gaps
        .iter()
        .zip(radii)
        .map(|(gap, r)| {
            let v = scale * r * Vec2::from_angle(angle);
            angle += TAU * gap / total;
            v
        })
        .collect();
    Polygon::try_new(vertices).ok().map(|p| p.centered().0)
}

/// Strategy: a stone-like star polygon of 3 to 16 vertices and size 1 cm to 1 m; convex (all
/// radii equal) one time in three.
fn stone() -> impl Strategy<Value = Polygon> {
    (3usize..16, 0.01f64..1.0, 0u8..3)
        .prop_flat_map(|(n, scale, kind)| {
            (
                Just(scale),
                prop::collection::vec(0.3f64..1.0, n),
                prop::collection::vec(0.3f64..1.0, n),
                Just(kind == 0),
            )
        })
        .prop_filter_map("invalid star", |(scale, gaps, radii, convex)| {
            let radii = if convex { vec![1.0; radii.len()] } else { radii };
            star(scale, &gaps, &radii)
        })
}

/// Two stones with a vertex of the second placed `depth` below (positive) or above (negative)
/// the middle part of an edge of the first, everything else random.
#[derive(Debug, Clone)]
struct Placement {
    first: Polygon,
    first_pose: Pose,
    second: Polygon,
    second_pose: Pose,
    cell: CellParams,
    /// The edge of `first` and the vertex of `second` that were placed.
    edge: usize,
    vertex: usize,
    /// Where the vertex was put: depth below the edge line, m.
    depth: f64,
}

fn placement() -> impl Strategy<Value = Placement> {
    (
        stone(),
        stone(),
        (-5.0f64..5.0, -5.0f64..5.0, -TAU..TAU),
        -TAU..TAU,
        (
            any::<prop::sample::Index>(),
            any::<prop::sample::Index>(),
            0.05f64..0.95,
        ),
        (
            0.01f64..0.3,
            prop_oneof![3 => Just(0.0), 1 => 0.0f64..0.5],
            -0.5f64..1.0,
        ),
    )
        .prop_map(
            |(first, second, (x, y, a), b, (edge, vertex, t), (d, m, depth))| {
                let first_pose = Pose::new(Vec2::new(x, y), a);
                let edge = edge.index(first.len());
                let vertex = vertex.index(second.len());
                let cell_depth = d * first.bounding_radius();
                let cell = CellParams {
                    depth: cell_depth,
                    margin: m * cell_depth,
                };
                // `depth` in (-margin, d] as a fraction of d (negative only with a margin).
                let depth = if cell.margin > 0.0 {
                    depth * cell_depth
                } else {
                    depth.abs() * cell_depth
                };
                let e0 = first_pose.transform_point(first.vertex(edge));
                let e1 = first_pose.transform_point(first.vertex((edge + 1) % first.len()));
                let direction = (e1 - e0).normalize();
                // Interior on the left of a counter-clockwise edge: perp points inside.
                let target = e0 + t * (e1 - e0) + depth * perp(direction);
                let rotation = Vec2::from_angle(b);
                let second_pose = Pose::new(target - rotation.rotate(second.vertex(vertex)), b);
                Placement {
                    first,
                    first_pose,
                    second,
                    second_pose,
                    cell,
                    edge,
                    vertex,
                    depth,
                }
            },
        )
}

fn detect(
    first: &Polygon,
    fp: &Pose,
    second: &Polygon,
    sp: &Pose,
    cell: CellParams,
) -> Vec<VertexEdgeContact> {
    let mut out = Vec::new();
    let counts = detect_pair(first, fp, second, sp, cell, &mut out);
    assert_eq!(counts.contacts, out.len());
    out
}

/// Round-off allowed on a world-frame recomputation of a length measured from an edge of
/// length `edge_length`, at `lever` from its start. Coordinates are at most about 7 m here, so
/// each transformed point carries an error of about `eps * 10`; the world edge direction, from
/// the difference of two such points, an error of about `eps * 10 / edge_length`, which the
/// lever multiplies. The factor 64 leaves room for the constants.
fn round_off(edge_length: f64, lever: f64) -> f64 {
    64.0 * f64::EPSILON * 10.0 * (1.0 + lever / edge_length)
}

/// The world geometry of edge `edge` of `polygon` at `pose`: start, end, unit direction.
fn world_edge(polygon: &Polygon, pose: &Pose, edge: usize) -> (Vec2, Vec2, Vec2) {
    let e0 = pose.transform_point(polygon.vertex(edge));
    let e1 = pose.transform_point(polygon.vertex((edge + 1) % polygon.len()));
    (e0, e1, (e1 - e0).normalize())
}

/// Where `point` stands against the bisectors bounding the cell of `edge` (world frame): the
/// two oriented distances of the module documentation, `<= 0` and `< 0` inside.
fn bisector_distances(polygon: &Polygon, pose: &Pose, edge: usize, point: Vec2) -> (f64, f64) {
    let next = (edge + 1) % polygon.len();
    let (e0, e1, _) = world_edge(polygon, pose, edge);
    let b0 = pose.transform_vector(polygon.bisector(edge));
    let b1 = pose.transform_vector(polygon.bisector(next));
    (cross(b0, point - e0), -cross(b1, point - e1))
}

/// Whether vertex `vertex` of `polygon` (at `pose`) can bear on an edge of world direction
/// `direction` (the support rule, docs/near-level.md).
fn supports(polygon: &Polygon, pose: &Pose, vertex: usize, direction: Vec2) -> bool {
    VertexCorner::of(polygon, vertex, pose.rotation()).supports(direction)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// Swapping the two bodies of a pair swaps the owners and nothing else: the same vertices in
    /// the same cells at the same depths, normals and positions.
    #[test]
    fn near_level_is_symmetric_in_the_order_of_the_pair(p in placement()) {
        let forward = detect(&p.first, &p.first_pose, &p.second, &p.second_pose, p.cell);
        let backward = detect(&p.second, &p.second_pose, &p.first, &p.first_pose, p.cell);
        let flip = |o: VertexOwner| match o {
            VertexOwner::First => VertexOwner::Second,
            VertexOwner::Second => VertexOwner::First,
        };
        let key = |c: &VertexEdgeContact| (c.owner, c.vertex, c.edge);
        let mut swapped: Vec<VertexEdgeContact> =
            backward.iter().map(|c| VertexEdgeContact { owner: flip(c.owner), ..*c }).collect();
        let mut forward = forward;
        forward.sort_by_key(key);
        swapped.sort_by_key(key);
        prop_assert_eq!(forward.len(), swapped.len());
        for (f, s) in forward.iter().zip(&swapped) {
            prop_assert_eq!(key(f), key(s));
            prop_assert_eq!(f.depth, s.depth, "depths differ for {:?}", key(f));
            prop_assert_eq!(f.normal, s.normal);
            prop_assert_eq!(f.position, s.position);
        }
        let mut out = Vec::new();
        let a = detect_pair(&p.first, &p.first_pose, &p.second, &p.second_pose, p.cell, &mut out);
        let b = detect_pair(&p.second, &p.second_pose, &p.first, &p.first_pose, p.cell, &mut out);
        prop_assert_eq!(a.contacts, b.contacts);
        prop_assert_eq!(a.deep_vertices, b.deep_vertices, "deep vertices differ");
        // The owner of the first deep vertex depends on which polygon is tested first; it is
        // known exactly when there is a deep vertex.
        prop_assert_eq!(a.first_deep_owner.is_some(), a.deep_vertices > 0);
        prop_assert_eq!(b.first_deep_owner.is_some(), b.deep_vertices > 0);
    }

    /// Every reported contact is geometrically what it says, recomputed in world coordinates:
    /// the depth is the signed distance of the vertex below the edge's line, within the cell's
    /// range, the vertex lies between the cell's bisectors or (when it can bear on the edge) over
    /// the edge's span, the position is the vertex and the normal the edge's outward unit normal.
    #[test]
    fn reported_depths_are_distances_to_the_edge_line(p in placement()) {
        let contacts = detect(&p.first, &p.first_pose, &p.second, &p.second_pose, p.cell);
        for c in &contacts {
            let (vertex_polygon, vertex_pose, edge_polygon, edge_pose) = match c.owner {
                VertexOwner::First => (&p.first, &p.first_pose, &p.second, &p.second_pose),
                VertexOwner::Second => (&p.second, &p.second_pose, &p.first, &p.first_pose),
            };
            let vertex = vertex_pose.transform_point(vertex_polygon.vertex(c.vertex as usize));
            let (e0, _, direction) = world_edge(edge_polygon, edge_pose, c.edge as usize);
            let distance = cross(direction, vertex - e0);
            let length = edge_polygon.edge_length(c.edge as usize);
            let tol = round_off(length, vertex.distance(e0));
            prop_assert!((c.depth - distance).abs() <= tol, "depth {} vs distance {}", c.depth, distance);
            prop_assert!(c.depth > -p.cell.margin - tol && c.depth <= p.cell.depth + tol);
            prop_assert!(c.position.distance(vertex) <= tol);
            prop_assert!((c.normal.length() - 1.0).abs() <= 1e-14);
            // Outward: the vertex is `depth` behind the normal.
            prop_assert!((c.normal.dot(vertex - e0) + distance).abs() <= tol, "normal does not point out");
            prop_assert!(c.normal.dot(direction).abs() <= round_off(length, 1.0), "normal not perpendicular to the edge");
            let (d_b, d_b_next) = bisector_distances(edge_polygon, edge_pose, c.edge as usize, vertex);
            let along = direction.dot(vertex - e0);
            let over_the_span = along >= -tol && along <= length + tol;
            let bears = supports(vertex_polygon, vertex_pose, c.vertex as usize, direction);
            prop_assert!(
                (d_b <= tol && d_b_next <= tol) || (bears && over_the_span),
                "outside the cell's wedge ({} {}) and not a supported contact over the span", d_b, d_b_next
            );
        }
    }

    /// A vertex put inside a cell (between its bisectors, at a depth within the cell's range) is
    /// reported, in that cell at the depth it was put, or in a shallower cell of the same polygon,
    /// or (when it cannot bear on that cell's edge) in a deeper cell whose edge it bears on.
    #[test]
    fn a_vertex_placed_in_a_cell_is_found_at_its_depth(p in placement()) {
        let target = p.second_pose.transform_point(p.second.vertex(p.vertex));
        let (d_b, d_b_next) = bisector_distances(&p.first, &p.first_pose, p.edge, target);
        let length = p.first.edge_length(p.edge);
        let tol = round_off(length, length + p.depth.abs());
        // Only cases clearly inside the cell: away from its bisectors and its depth limits.
        let clear = 1e3 * tol;
        prop_assume!(d_b < -clear && d_b_next < -clear);
        prop_assume!(p.depth > -p.cell.margin + clear && p.depth < p.cell.depth - clear);
        prop_assume!(p.depth.abs() > clear);
        let contacts = detect(&p.first, &p.first_pose, &p.second, &p.second_pose, p.cell);
        let found = contacts.iter().find(|c| c.owner == VertexOwner::Second && c.vertex as usize == p.vertex);
        prop_assert!(found.is_some(), "vertex {} at depth {} in cell {} not reported: {:?}", p.vertex, p.depth, p.edge, contacts);
        let c = found.expect("asserted");
        if c.edge as usize == p.edge {
            prop_assert!((c.depth - p.depth).abs() <= tol, "depth {} placed at {}", c.depth, p.depth);
        } else {
            let (_, _, placed) = world_edge(&p.first, &p.first_pose, p.edge);
            let (_, _, reported) = world_edge(&p.first, &p.first_pose, c.edge as usize);
            let bears = |direction| supports(&p.second, &p.second_pose, p.vertex, direction);
            if bears(placed) {
                prop_assert!(c.depth <= p.depth + tol, "cell {} at {} is deeper than the placed {}", c.edge, c.depth, p.depth);
            }
            if c.depth > p.depth + tol {
                prop_assert!(bears(reported) && !bears(placed), "cell {} at {} is deeper than the placed {} without the support rule", c.edge, c.depth, p.depth);
            }
        }
    }
}

/// The property generator exercises the near level: over a fixed sample (measured: 491 of 500
/// touch, 247 both ways), most placements have contacts and many have contacts of both owners.
/// A rigid motion of a body whose points within `radius` of its centroid each move by at most
/// `bound`: a translation and a turn sharing the bound in proportion `share`.
fn moved(pose: &Pose, radius: f64, bound: f64, share: f64, direction: f64, turn_sign: f64) -> Pose {
    let shift = share * bound * Vec2::from_angle(direction);
    // A point at distance r moves by 2 r sin(|turn| / 2) <= r |turn|.
    let turn = turn_sign * (1.0 - share) * bound / radius;
    Pose::new(pose.position + shift, pose.angle() + turn)
}

/// The element keys of contacts found between bodies 0 and 1, in their order.
fn keys_of(contacts: &[VertexEdgeContact]) -> Vec<ElementKey> {
    contacts.iter().map(|c| c.key(0, 1)).collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1024))]

    /// The neighbour list's promise (`ballast_contact::neighbour_list`): candidates listed with
    /// reach `s`, then both bodies moved so that no point within the cells' reach moves by more
    /// than `0.45 s`, give exactly the contacts (and deep vertices) of the whole near level at the
    /// new placements, in the same order. A candidate list computed with a smaller reach than
    /// the motion must, at least sometimes, miss contacts (so the test can fail).
    #[test]
    fn candidates_give_the_whole_near_level_after_motion_within_the_skin(
        p in placement(),
        skin_fraction in 0.0f64..2.0,
        (share_a, dir_a, sign_a) in (0.0f64..=1.0, -TAU..TAU, prop_oneof![Just(-1.0), Just(1.0)]),
        (share_b, dir_b, sign_b) in (0.0f64..=1.0, -TAU..TAU, prop_oneof![Just(-1.0), Just(1.0)]),
        use_of_bound in 0.0f64..=1.0,
    ) {
        let skin = skin_fraction * p.cell.depth;
        let mut candidates = Vec::new();
        pair_candidates(
            &p.first, &p.first_pose, &p.second, &p.second_pose, p.cell, skin,
            &mut candidates,
        );
        let bound = 0.45 * skin * use_of_bound;
        let ra = p.first.bounding_radius() + p.cell.margin;
        let rb = p.second.bounding_radius() + p.cell.margin;
        let first_pose = moved(&p.first_pose, ra, bound, share_a, dir_a, sign_a);
        let second_pose = moved(&p.second_pose, rb, bound, share_b, dir_b, sign_b);
        let (fa, fb) = (first_pose, second_pose);
        let mut whole = Vec::new();
        let all = detect_pair(&p.first, &fa, &p.second, &fb, p.cell, &mut whole);
        let mut listed = Vec::new();
        let some = detect_candidate_keys(
            &p.first, &fa, &p.second, &fb, p.cell, &candidates, (0, 1), &mut listed,
        );
        prop_assert_eq!(&keys_of(&whole), &listed);
        prop_assert_eq!(all, some);
    }
}

#[test]
fn a_candidate_list_without_skin_misses_contacts_after_motion() {
    // A vertex 1 mm outside a square, listed with no skin, then moved 2 mm in: the whole near
    // level finds it, the stale list does not.
    let square = Polygon::rectangle(0.1, 0.1).unwrap();
    let tri = Polygon::try_new(vec![
        Vec2::new(-0.02, 0.0),
        Vec2::new(0.02, 0.0),
        Vec2::new(0.0, -0.03),
    ])
    .unwrap()
    .centered()
    .0;
    let cell = CellParams::with_depth(0.005);
    // Counter-clockwise order puts the tip at index 1.
    let tip = tri.vertex(1);
    assert!(tip.y < tri.vertex(0).y && tip.y < tri.vertex(2).y);
    let before = Pose::new(Vec2::new(0.0, 0.051) - tip, 0.0);
    let after = Pose::new(before.position - Vec2::new(0.0, 0.002), 0.0);
    let mut candidates = Vec::new();
    pair_candidates(
        &tri,
        &before,
        &square,
        &Pose::default(),
        cell,
        0.0,
        &mut candidates,
    );
    let (mut whole, mut listed) = (Vec::new(), Vec::new());
    detect_pair(&tri, &after, &square, &Pose::default(), cell, &mut whole);
    let listed_keys = |candidates: &[_], listed: &mut Vec<ElementKey>| {
        detect_candidate_keys(
            &tri,
            &after,
            &square,
            &Pose::default(),
            cell,
            candidates,
            (0, 1),
            listed,
        )
    };
    listed_keys(&candidates, &mut listed);
    assert_eq!(whole.len(), 1);
    assert!(listed.is_empty());
    // With a skin of 5 mm the same motion is covered.
    candidates.clear();
    pair_candidates(
        &tri,
        &before,
        &square,
        &Pose::default(),
        cell,
        0.005,
        &mut candidates,
    );
    listed.clear();
    listed_keys(&candidates, &mut listed);
    assert_eq!(keys_of(&whole), listed);
}

#[test]
fn placements_produce_contacts_of_both_owners() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::{Config, TestRng, TestRunner};
    let mut runner = TestRunner::new_with_rng(
        Config::default(),
        TestRng::deterministic_rng(proptest::test_runner::RngAlgorithm::ChaCha),
    );
    let (mut with_contacts, mut both_owners) = (0, 0);
    let cases = 500;
    for _ in 0..cases {
        let p = placement().new_tree(&mut runner).expect("a placement").current();
        let contacts = detect(&p.first, &p.first_pose, &p.second, &p.second_pose, p.cell);
        with_contacts += usize::from(!contacts.is_empty());
        let owners = |o: VertexOwner| contacts.iter().any(|c| c.owner == o);
        both_owners += usize::from(owners(VertexOwner::First) && owners(VertexOwner::Second));
    }
    assert!(
        with_contacts * 10 > cases * 8,
        "only {with_contacts} of {cases} placements touch"
    );
    assert!(
        both_owners * 10 > cases,
        "only {both_owners} of {cases} placements have contacts both ways"
    );
}
