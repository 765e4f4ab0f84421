//! The near level on non-convex stones and on convex stones of more than 16 vertices, judged
//! against a brute-force classifier written from the paper's definition of the sensitivity
//! cell (docs/near-level.md): the point is in the cell of edge `j` when `-margin < d_e <= d`,
//! `d_b <= 0` and `d_b_next < 0`; of all cells that hold it the shallowest counts; a point
//! inside the polygon, in no cell and further than `d` from the boundary is deep.
//!
//! The brute force derives its own inner bisectors from the interior angle (the product sums
//! the two inward normals), so the two agree only through the geometry, not through shared
//! code. Points within round-off of a cell boundary are skipped.

use ballast_contact::near_level::classify_point;
use ballast_contact::{CellHit, CellParams, VertexOwner, detect_pair};
use ballast_geom::{Polygon, Pose, Vec2, cross};
use proptest::prelude::*;
use std::f64::consts::TAU;

fn v(x: f64, y: f64) -> Vec2 {
    Vec2::new(x, y)
}

fn polygon(points: &[(f64, f64)]) -> Polygon {
    Polygon::try_new(points.iter().map(|&(x, y)| v(x, y)).collect()).expect("valid test polygon")
}

/// The brute-force answer, or `None` when the point lies within `tolerance` of a boundary of
/// some cell (or of the polygon, or of the depth `d` from the boundary), where round-off may
/// legitimately decide either way, or where the definition does not apply (see below).
///
/// Outside the polygon a cell holds only the band of its own edge's margin (`-margin < d_e <=
/// 0`, within `margin` of the edge segment): beyond the far side of a part thinner than `d`,
/// where the three distances alone would put the point in the cell of the near edge, it is in
/// no cell (`a_vertex_just_outside_a_part_thinner_than_d_touches_nothing`). Left undecided:
/// the margin band along an edge line past a sharp vertex, where the band between diverging
/// bisectors reaches beyond the polygon's box grown by the margin (which bounds every cell,
/// `test_vertices`), and for a convex polygon with a margin an outside point that only a cell
/// with `d_e > 0` holds (the convex paths judge an outside point by the edge lines alone: one
/// it lies outside by the margin makes it outside, else the shallowest cell holds it).
fn brute_force(polygon: &Polygon, point: Vec2, cell: CellParams, tolerance: f64) -> Option<CellHit> {
    let vertices = polygon.vertices();
    let n = vertices.len();
    let direction = |j: usize| (vertices[(j + 1) % n] - vertices[j]).normalize();
    // Inner bisector at vertex j: the outgoing edge turned counter-clockwise (towards the
    // interior of a counter-clockwise polygon) by half the interior angle.
    let bisector = |j: usize| {
        let incoming = direction((j + n - 1) % n);
        let outgoing = direction(j);
        let turn = cross(incoming, outgoing).atan2(incoming.dot(outgoing));
        let half_interior = 0.5 * (std::f64::consts::PI - turn);
        Vec2::from_angle(half_interior).rotate(outgoing)
    };
    let distance = distance_to_boundary(vertices, point);
    if distance <= tolerance || (distance - cell.depth).abs() <= tolerance {
        return None;
    }
    let inside = winding_inside(vertices, point);
    let mut best: Option<(usize, f64)> = None;
    for j in 0..n {
        let k = (j + 1) % n;
        let d_e = cross(direction(j), point - vertices[j]);
        let d_b = cross(bisector(j), point - vertices[j]);
        let d_b_next = -cross(bisector(k), point - vertices[k]);
        let near = |value: f64, threshold: f64| (value - threshold).abs() <= tolerance;
        // Only a cell whose other conditions hold can be decided by a near-threshold distance.
        let in_range = d_e > -cell.margin - tolerance && d_e <= cell.depth + tolerance;
        let in_wedge = d_b <= tolerance && d_b_next < tolerance;
        // Outside the polygon the sign of d_e decides too (on an edge line past its vertex).
        let near_zero_outside = !inside && cell.margin > 0.0 && near(d_e, 0.0);
        if (in_wedge && (near(d_e, -cell.margin) || near(d_e, cell.depth) || near_zero_outside))
            || (in_range
                && (near(d_b, 0.0) && d_b_next < tolerance || near(d_b_next, 0.0) && d_b <= tolerance))
        {
            return None;
        }
        let inside_cell = d_e > -cell.margin && d_e <= cell.depth && d_b <= 0.0 && d_b_next < 0.0;
        if !inside_cell {
            continue;
        }
        if !inside {
            if d_e > 0.0 {
                if polygon.is_convex() && cell.margin > 0.0 {
                    return None; // the convex paths' reading, see above
                }
                continue; // beyond the far side of a thin part: not this cell
            }
            let segment = distance_to_segment(vertices[j], vertices[k], point);
            if segment >= cell.margin - tolerance {
                return None; // outside the polygon, not in the edge's own margin band
            }
        }
        if let Some((_, depth)) = best
            && (depth - d_e).abs() <= tolerance
        {
            return None; // two cells at the same depth: either is right
        }
        if best.is_none_or(|(_, depth)| d_e < depth) {
            best = Some((j, d_e));
        }
    }
    if let Some((edge, depth)) = best {
        return Some(CellHit::Cell { edge, depth });
    }
    Some(if inside && distance > cell.depth {
        CellHit::Deep
    } else {
        CellHit::Outside
    })
}

fn distance_to_segment(a: Vec2, b: Vec2, point: Vec2) -> f64 {
    let t = ((point - a).dot(b - a) / (b - a).length_squared()).clamp(0.0, 1.0);
    point.distance(a + t * (b - a))
}

/// Distance from `point` to the nearest edge segment.
fn distance_to_boundary(vertices: &[Vec2], point: Vec2) -> f64 {
    let n = vertices.len();
    (0..n)
        .map(|j| distance_to_segment(vertices[j], vertices[(j + 1) % n], point))
        .fold(f64::INFINITY, f64::min)
}

/// Point in polygon by the winding number (the product uses the crossing rule).
fn winding_inside(vertices: &[Vec2], point: Vec2) -> bool {
    let n = vertices.len();
    let mut winding = 0i32;
    for j in 0..n {
        let (a, b) = (vertices[j], vertices[(j + 1) % n]);
        let side = cross(b - a, point - a);
        if a.y <= point.y {
            if b.y > point.y && side > 0.0 {
                winding += 1;
            }
        } else if b.y <= point.y && side < 0.0 {
            winding -= 1;
        }
    }
    winding != 0
}

fn assert_same(product: CellHit, expected: CellHit, label: &str) {
    match (product, expected) {
        (CellHit::Cell { edge: a, depth: da }, CellHit::Cell { edge: b, depth: db }) => {
            assert_eq!(a, b, "{label}: edge");
            assert!(
                (da - db).abs() <= 1e-12 * (1.0 + db.abs()),
                "{label}: depth {da} vs {db}"
            );
        }
        (a, b) => assert_eq!(a, b, "{label}"),
    }
}

// ---------------------------------------------------------------------------------------------
// Hand-made cases

/// An L-shaped stone whose foot is `t` thick: 1 m long, the upright 0.2 m wide and 0.5 m high.
/// Edge 0 is the bottom of the foot, edge 2 its top (from (1, t) to (0.2, t)).
fn thin_footed_l(t: f64) -> Polygon {
    polygon(&[(0.0, 0.0), (1.0, 0.0), (1.0, t), (0.2, t), (0.2, 0.5), (0.0, 0.5)])
}

#[test]
fn in_a_part_thinner_than_twice_the_depth_a_vertex_takes_its_shallowest_cell() {
    // Foot 10 mm thick, depth of sensitivity 8 mm: the cells of the foot's top and bottom
    // overlap in the middle 6 mm.
    let (t, d) = (0.01, 0.008);
    let l = thin_footed_l(t);
    assert!(!l.is_convex());
    let cell = CellParams::with_depth(d);
    for (y, edge, depth) in [
        (0.003, 0, 0.003),
        (0.007, 2, 0.003),
        (0.0045, 0, 0.0045),
        (0.0058, 2, 0.0042),
    ] {
        let point = v(0.6, y);
        let hit = classify_point(&l, point, cell);
        assert_same(hit, CellHit::Cell { edge, depth }, &format!("y = {y}"));
        assert_same(
            hit,
            brute_force(&l, point, cell, 1e-12).unwrap(),
            &format!("brute y = {y}"),
        );
    }
    // Through a whole pair: a small square with one vertex in the overlap reports exactly one
    // contact for that vertex, against the shallower edge, pushing it out downwards.
    let pebble = Polygon::rectangle(0.004, 0.004).unwrap();
    let tip = Pose::new(v(0.6, 0.0029 - 0.002), 0.0); // top corners at (0.598 / 0.602, 0.0029)
    let mut out = Vec::new();
    let counts = detect_pair(&l, &Pose::default(), &pebble, &tip, cell, &mut out);
    let from_pebble: Vec<_> = out.iter().filter(|c| c.owner == VertexOwner::Second).collect();
    assert_eq!(counts.deep_vertices, 0);
    let corner = from_pebble
        .iter()
        .find(|c| c.position.distance(v(0.598, 0.0029)) < 1e-12)
        .expect("the top-left corner is in a cell");
    assert_eq!(corner.edge, 0, "{out:?}");
    assert!((corner.depth - 0.0029).abs() < 1e-12);
    assert!(corner.normal.distance(v(0.0, -1.0)) < 1e-12);
    assert_eq!(
        from_pebble.iter().filter(|c| c.vertex == corner.vertex).count(),
        1,
        "one contact per vertex"
    );
}

/// In a non-convex stone a part thinner than the depth of sensitivity lets the cell of its far
/// edge reach through it by the three distances alone: a vertex just outside the near edge
/// (1 mm below a 10 mm foot, d = 15 mm) would be 11 mm deep in the cell of the foot's top edge,
/// whose normal pushes it up into the stone, a contact without touching. It touches nothing;
/// within the margin it is in the margin band of the foot's bottom edge.
#[test]
fn a_vertex_just_outside_a_part_thinner_than_d_touches_nothing() {
    let l = thin_footed_l(0.01);
    let cell = CellParams::with_depth(0.015);
    let point = v(0.6, -0.001);
    assert_eq!(classify_point(&l, point, cell), CellHit::Outside);
    assert_eq!(brute_force(&l, point, cell, 1e-12), Some(CellHit::Outside));
    let with_margin = CellParams {
        depth: 0.015,
        margin: 0.002,
    };
    let hit = classify_point(&l, point, with_margin);
    assert_same(
        hit,
        CellHit::Cell {
            edge: 0,
            depth: -0.001,
        },
        "margin band",
    );
    assert_same(
        hit,
        brute_force(&l, point, with_margin, 1e-12).unwrap(),
        "brute, margin",
    );
    // Through a pair: a square hanging 1 mm below the foot has no contact with it.
    let pebble = Polygon::rectangle(0.004, 0.004).unwrap();
    let below = Pose::new(v(0.6, -0.001 - 0.002), 0.0);
    let mut out = Vec::new();
    let counts = detect_pair(&l, &Pose::default(), &pebble, &below, cell, &mut out);
    assert_eq!((counts.contacts, counts.deep_vertices), (0, 0), "{out:?}");
}

#[test]
fn a_vertex_deeper_than_the_depth_in_a_non_convex_stone_is_deep() {
    // A U-shaped stone with thick walls; the middle of its base is 0.15 m from every edge.
    let u = polygon(&[
        (0.0, 0.0),
        (1.0, 0.0),
        (1.0, 1.0),
        (0.6, 1.0),
        (0.6, 0.3),
        (0.4, 0.3),
        (0.4, 1.0),
        (0.0, 1.0),
    ]);
    let cell = CellParams::with_depth(0.1);
    let point = v(0.2, 0.15);
    assert_eq!(classify_point(&u, point, cell), CellHit::Deep);
    assert_eq!(brute_force(&u, point, cell, 1e-12), Some(CellHit::Deep));
    // The same vertex through a pair, a needle pointing up into the base from below: counted
    // as deep, no contact.
    let needle = polygon(&[(0.0, 0.0), (0.1, 0.0), (0.05, 0.3)]);
    let needle_pose = Pose::new(point - needle.vertex(2), 0.0);
    let mut out = Vec::new();
    let counts = detect_pair(&needle, &needle_pose, &u, &Pose::default(), cell, &mut out);
    assert_eq!(counts.deep_vertices, 1, "{out:?}");
    assert_eq!(counts.first_deep_owner, Some(VertexOwner::First));
    assert!(out.iter().all(|c| c.vertex != 2 || c.owner != VertexOwner::First));
}

#[test]
fn a_vertex_in_a_notch_within_depth_of_both_sides_touches_nothing() {
    // The notch of a U is 0.2 m wide; the depth of sensitivity (0.15 m) reaches across it, and
    // a point in the notch is within d of the lines of the tops of both arms, but it lies
    // outside the stone and outside every cell's bisector wedge.
    let u = polygon(&[
        (0.0, 0.0),
        (1.0, 0.0),
        (1.0, 1.0),
        (0.6, 1.0),
        (0.6, 0.3),
        (0.4, 0.3),
        (0.4, 1.0),
        (0.0, 1.0),
    ]);
    let cell = CellParams::with_depth(0.15);
    for point in [v(0.5, 0.95), v(0.5, 0.5), v(0.45, 0.35), v(0.59, 0.9)] {
        assert_eq!(classify_point(&u, point, cell), CellHit::Outside, "{point}");
        assert_eq!(
            brute_force(&u, point, cell, 1e-12),
            Some(CellHit::Outside),
            "{point}"
        );
    }
    // Just inside the notch's right wall the wall's cell holds the point.
    let hit = classify_point(&u, v(0.61, 0.6), cell);
    assert_same(hit, CellHit::Cell { edge: 3, depth: 0.01 }, "right wall");
    // A needle poking into the notch without touching its walls or bottom: no contact.
    let needle = polygon(&[(0.0, 0.0), (0.05, -0.5), (0.1, 0.0)]);
    let needle_pose = Pose::new(v(0.45, 1.2), 0.0); // tip at (0.5, 0.7)
    let mut out = Vec::new();
    let counts = detect_pair(&needle, &needle_pose, &u, &Pose::default(), cell, &mut out);
    assert_eq!((counts.contacts, counts.deep_vertices), (0, 0), "{out:?}");
}

// ---------------------------------------------------------------------------------------------
// Property tests

/// A star-shaped polygon (simple by construction), vertices at angles spaced in proportion to
/// `gaps` and at `scale * radii[i]` from the origin, centred on its centroid.
fn star(scale: f64, gaps: &[f64], radii: &[f64]) -> Option<Polygon> {
    let total: f64 = gaps.iter().sum();
    let mut angle = 0.0;
    let vertices = gaps
        .iter()
        .zip(radii)
        .map(|(gap, r)| {
            let p = scale * r * Vec2::from_angle(angle);
            angle += TAU * gap / total;
            p
        })
        .collect();
    Polygon::try_new(vertices).ok().map(|p| p.centered().0)
}

/// A convex polygon of `n` vertices: points of an ellipse at sorted random angles.
fn convex(n: usize, scale: f64, aspect: f64, gaps: &[f64]) -> Option<Polygon> {
    let total: f64 = gaps.iter().sum();
    let mut angle = 0.0f64;
    let vertices = gaps[..n]
        .iter()
        .map(|gap| {
            let p = scale * v(angle.cos(), aspect * angle.sin());
            angle += TAU * gap / total;
            p
        })
        .collect();
    Polygon::try_new(vertices)
        .ok()
        .filter(Polygon::is_convex)
        .map(|p| p.centered().0)
}

/// Width of a convex polygon: the smallest, over its edges, of the largest distance of a vertex
/// from the edge's line.
fn width(polygon: &Polygon) -> f64 {
    let vertices = polygon.vertices();
    let n = vertices.len();
    (0..n)
        .map(|j| {
            let direction = (vertices[(j + 1) % n] - vertices[j]).normalize();
            vertices
                .iter()
                .map(|&p| cross(direction, p - vertices[j]))
                .fold(0.0, f64::max)
        })
        .fold(f64::INFINITY, f64::min)
}

/// Points spread over the polygon's box grown by a quarter of its size, in the box's
/// coordinates `(0..1, 0..1)`.
fn points() -> impl Strategy<Value = Vec<(f64, f64)>> {
    prop::collection::vec((0.0f64..1.0, 0.0f64..1.0), 200)
}

/// Checks every point and returns how many were judged (not skipped) and how many landed in
/// a cell, so a test can require that it exercised the rule.
fn check_points(polygon: &Polygon, cell: CellParams, unit_points: &[(f64, f64)]) -> (usize, usize, usize) {
    let bounds = polygon.local_bounds();
    let grow = 0.25 * (bounds.max - bounds.min) + Vec2::splat(cell.margin);
    let (lo, hi) = (bounds.min - grow, bounds.max + grow);
    let tolerance = 1e-9 * polygon.bounding_radius();
    let (mut judged, mut in_cell, mut deep) = (0, 0, 0);
    for &(a, b) in unit_points {
        let point = v(lo.x + a * (hi.x - lo.x), lo.y + b * (hi.y - lo.y));
        let Some(expected) = brute_force(polygon, point, cell, tolerance) else {
            continue;
        };
        judged += 1;
        match expected {
            CellHit::Cell { .. } => in_cell += 1,
            CellHit::Deep => deep += 1,
            CellHit::Outside => {}
        }
        let product = classify_point(polygon, point, cell);
        match (product, expected) {
            (CellHit::Cell { edge: a, depth: da }, CellHit::Cell { edge: b, depth: db }) => {
                assert_eq!(a, b, "point {point} in {polygon:?} with {cell:?}");
                assert!((da - db).abs() <= tolerance, "point {point}: depth {da} vs {db}");
            }
            (a, b) => assert_eq!(a, b, "point {point} in {polygon:?} with {cell:?}"),
        }
    }
    (judged, in_cell, deep)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    /// Non-convex stars of 4 to 24 vertices with depths up to half the bounding radius, so that
    /// the cells of opposite edges of thin parts overlap.
    #[test]
    fn non_convex_classification_matches_brute_force(
        n in 4usize..24,
        scale in 0.01f64..1.0,
        gaps in prop::collection::vec(0.2f64..1.0, 24),
        radii in prop::collection::vec(0.15f64..1.0, 24),
        depth in 0.02f64..0.5,
        margin in prop_oneof![2 => Just(0.0), 1 => 0.0f64..0.3],
        unit_points in points(),
    ) {
        let Some(stone) = star(scale, &gaps[..n], &radii[..n]) else { return Ok(()) };
        prop_assume!(!stone.is_convex());
        let d = depth * stone.bounding_radius();
        let cell = CellParams { depth: d, margin: margin * d };
        let (judged, _, _) = check_points(&stone, cell, &unit_points);
        prop_assert!(judged > 150);
    }

    /// Convex polygons of 17 to 64 vertices take the general path of `classify_point`, those of
    /// 3 to 16 its fast path: both must give the brute force's answer.
    #[test]
    fn convex_classification_matches_brute_force_on_both_paths(
        n in 3usize..=64,
        scale in 0.01f64..1.0,
        aspect in 0.3f64..1.0,
        gaps in prop::collection::vec(0.3f64..1.0, 64),
        depth in 0.02f64..0.6,
        margin in prop_oneof![2 => Just(0.0), 1 => 0.0f64..0.3],
        unit_points in points(),
    ) {
        let Some(stone) = convex(n, scale, aspect, &gaps) else { return Ok(()) };
        // With a margin, a depth beyond half the stone's width leaves the points past its far
        // side undecided (the brute force's note), too many of them to judge 150 of 200; the
        // depth is kept below half the width there, as docs/near-level.md asks of scenes.
        let mut d = depth * stone.bounding_radius();
        if margin > 0.0 {
            d = d.min(0.45 * width(&stone));
        }
        let cell = CellParams { depth: d, margin: margin * d };
        let (judged, _, _) = check_points(&stone, cell, &unit_points);
        prop_assert!(judged > 150);
    }
}

/// The property tests above must really reach cells and deep points on both polygon kinds
/// (a generator that never produced them would pass vacuously).
#[test]
fn the_random_cases_reach_cells_and_deep_points() {
    let gaps: Vec<f64> = (0..64)
        .map(|k| 0.3 + 0.7 * ((k * 37 % 64) as f64 / 64.0))
        .collect();
    let radii: Vec<f64> = (0..24)
        .map(|k| 0.3 + 0.7 * ((k * 11 % 24) as f64 / 24.0))
        .collect();
    let grid: Vec<(f64, f64)> = (0..40)
        .flat_map(|i| (0..40).map(move |j| ((i as f64 + 0.5) / 40.0, (j as f64 + 0.5) / 40.0)))
        .collect();
    let star = star(0.3, &gaps[..20], &radii[..20]).unwrap();
    assert!(!star.is_convex());
    let (_, in_cell, deep) = check_points(&star, CellParams::with_depth(0.05), &grid);
    assert!(in_cell > 50 && deep > 10, "{in_cell} {deep}");
    for n in [12, 40, 64] {
        let polygon = Polygon::regular(n, 0.3).unwrap();
        let (_, in_cell, deep) = check_points(&polygon, CellParams::with_depth(0.05), &grid);
        assert!(in_cell > 50 && deep > 10, "{n}: {in_cell} {deep}");
    }
}
