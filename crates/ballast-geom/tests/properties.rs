//! Properties of polygons and hulls on random input (proptest): orientation and area after
//! construction, invariance of the mass properties under rigid motion, and convex hulls that
//! contain their points. See `docs/reliability.md`.

use ballast_geom::polygon::signed_area;
use ballast_geom::{Polygon, Pose, Vec2, convex_hull, cross};
use proptest::prelude::*;
use std::f64::consts::TAU;

/// Round-off bound of a quantity of dimension `length^power` computed from `n` vertices whose
/// coordinates are at most `reach` in magnitude and span `size`: each coordinate carries an
/// error of about `eps * reach`, which enters `power` factors of size `size`, summed over `n`
/// terms; the factor 64 leaves room for the constant of each formula.
fn round_off(n: usize, reach: f64, size: f64, power: i32) -> f64 {
    64.0 * n as f64 * f64::EPSILON * reach * size.powi(power - 1)
}

/// Round-off bound of `cross(u, w)` for differences `u`, `w` of coordinates at most 10 in
/// magnitude: the product's own error plus that of the two subtractions (exact on a grid).
fn cross_round_off(u: Vec2, w: Vec2) -> f64 {
    4.0 * f64::EPSILON * (u.length() * w.length() + 10.0 * (u.length() + w.length()))
}

/// The largest coordinate magnitude of a vertex list.
fn reach_of(vertices: &[Vec2]) -> f64 {
    vertices.iter().map(|v| v.abs().max_element()).fold(0.0, f64::max)
}

/// A star-shaped polygon about `centre`: one vertex per entry of `gaps`, at increasing angles
/// spaced in proportion to `gaps`, at distance `scale * radii[i]` from the centre, listed counter-clockwise or, if
/// `clockwise`, the other way round. Such a polygon is simple by construction.
fn star(centre: Vec2, scale: f64, gaps: &[f64], radii: &[f64], clockwise: bool) -> Vec<Vec2> {
    let total: f64 = gaps.iter().sum();
    let mut angle = 0.0;
    let mut vertices: Vec<Vec2> = gaps
        .iter()
        .zip(radii)
        .map(|(gap, r)| {
            let v = centre + scale * r * Vec2::from_angle(angle);
            angle += TAU * gap / total;
            v
        })
        .collect();
    if clockwise {
        vertices.reverse();
    }
    vertices
}

/// Strategy: the inputs of [`star`] with 3 to 24 vertices.
fn star_polygon() -> impl Strategy<Value = Vec<Vec2>> {
    (3usize..24)
        .prop_flat_map(|n| {
            (
                (-100.0f64..100.0, -100.0f64..100.0),
                prop_oneof![Just(1.0), 1e-3f64..1e3],
                prop::collection::vec(0.2f64..1.0, n),
                prop::collection::vec(0.2f64..1.0, n),
                any::<bool>(),
            )
        })
        .prop_map(|((cx, cy), scale, gaps, radii, clockwise)| {
            star(Vec2::new(cx, cy), scale, &gaps, &radii, clockwise)
        })
}

/// Strategy: a convex polygon, the vertices of [`star`] on a circle (random angular gaps).
fn convex_polygon() -> impl Strategy<Value = Vec<Vec2>> {
    (3usize..24)
        .prop_flat_map(|n| {
            (
                (-100.0f64..100.0, -100.0f64..100.0),
                1e-3f64..1e3,
                prop::collection::vec(0.2f64..1.0, n),
            )
        })
        .prop_map(|((cx, cy), scale, gaps)| {
            star(Vec2::new(cx, cy), scale, &gaps, &vec![1.0; gaps.len()], false)
        })
}

/// Strategy: a rigid pose anywhere within 1 km, any angle.
fn pose() -> impl Strategy<Value = Pose> {
    (-1e3f64..1e3, -1e3f64..1e3, -TAU..TAU).prop_map(|(x, y, a)| Pose::new(Vec2::new(x, y), a))
}

/// Size of a vertex list: the largest coordinate extent.
fn extent(vertices: &[Vec2]) -> f64 {
    let (min, max) = vertices.iter().fold(
        (Vec2::splat(f64::INFINITY), Vec2::splat(f64::NEG_INFINITY)),
        |(lo, hi), v| (lo.min(*v), hi.max(*v)),
    );
    (max - min).max_element()
}

/// Polar second moment about `about` by the triangle fan from `about` itself (a different
/// decomposition from the library's fan from vertex 0).
fn second_moment_about(vertices: &[Vec2], about: Vec2) -> f64 {
    let n = vertices.len();
    (0..n)
        .map(|i| {
            let (a, b) = (vertices[i] - about, vertices[(i + 1) % n] - about);
            cross(a, b) * (a.dot(a) + a.dot(b) + b.dot(b)) / 12.0
        })
        .sum()
}

/// The construction's checks on a polygon built from `input`.
fn check_constructed(p: &Polygon, input: &[Vec2]) -> Result<(), TestCaseError> {
    let v = p.vertices();
    let n = v.len();
    let size = extent(input);
    let reach = reach_of(input);
    prop_assert_eq!(n, input.len());
    // Counter-clockwise, and the area is the shoelace value of the input, whatever its order.
    prop_assert!(signed_area(v) > 0.0, "not counter-clockwise: {:?}", v);
    prop_assert!(p.area() > 0.0);
    let shoelace = signed_area(input).abs();
    prop_assert!(
        (p.area() - shoelace).abs() <= round_off(n, reach, size, 2),
        "area {} vs |shoelace| {}",
        p.area(),
        shoelace
    );
    // Same vertices, vertex 0 kept first, the rest in the input's order or reversed.
    prop_assert_eq!(v[0], input[0]);
    let same = v == input;
    let reversed = v[1..].iter().eq(input[1..].iter().rev());
    prop_assert!(
        same || reversed,
        "vertices are not the input's: {:?} / {:?}",
        v,
        input
    );
    // Edges: unit directions joining consecutive vertices; outward normals on their right.
    for j in 0..n {
        let d = v[(j + 1) % n] - v[j];
        prop_assert!((p.edge_length(j) - d.length()).abs() <= round_off(1, reach, size, 1));
        prop_assert!((p.edge_direction(j).length() - 1.0).abs() <= 1e-14);
        prop_assert!(cross(p.edge_direction(j), d).abs() <= round_off(1, reach, size, 1));
        prop_assert!(cross(p.edge_direction(j), p.edge_normal(j)) < 0.0);
    }
    // The second moment matches a fan from the centroid (another decomposition), and the
    // parallel axis theorem J_o = J_c + A |c - o|^2 holds about vertex 0.
    let j_c = second_moment_about(v, p.centroid());
    prop_assert!(p.second_moment() > 0.0);
    prop_assert!(
        (p.second_moment() - j_c).abs() <= round_off(n, reach, size, 4),
        "J {} vs fan {}",
        p.second_moment(),
        j_c
    );
    let o = v[0];
    let j_o = second_moment_about(v, o);
    let shifted = p.second_moment() + p.area() * (p.centroid() - o).length_squared();
    prop_assert!(
        (j_o - shifted).abs() <= round_off(n, reach, size, 4),
        "parallel axes: {} vs {}",
        j_o,
        shifted
    );
    // The centroid of a simple polygon lies within its bounding box.
    let c = p.centroid();
    let (lo, hi) = v.iter().fold(
        (Vec2::splat(f64::INFINITY), Vec2::splat(f64::NEG_INFINITY)),
        |(lo, hi), w| (lo.min(*w), hi.max(*w)),
    );
    prop_assert!(
        c.cmpge(lo - round_off(n, reach, size, 1)).all() && c.cmple(hi + round_off(n, reach, size, 1)).all()
    );
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// Valid polygons given in either orientation come out counter-clockwise, with the area of
    /// the shoelace formula and consistent edges and moments.
    #[test]
    fn star_polygons_are_stored_ccw_with_the_shoelace_area(input in star_polygon()) {
        let p = Polygon::try_new(input.clone());
        prop_assume!(p.is_ok(), "rejected: {:?}", p.err());
        check_constructed(&p.expect("assumed"), &input)?;
    }

    /// Arbitrary vertex lists: construction either fails with a typed error or gives a polygon
    /// that satisfies every property of a constructed one.
    #[test]
    fn arbitrary_vertex_lists_give_an_error_or_a_valid_polygon(
        points in prop::collection::vec((-10.0f64..10.0, -10.0f64..10.0), 0..9)
    ) {
        let input: Vec<Vec2> = points.into_iter().map(|(x, y)| Vec2::new(x, y)).collect();
        if let Ok(p) = Polygon::try_new(input.clone()) {
            check_constructed(&p, &input)?;
        }
    }

    /// Reversing the input gives the same polygon up to the start vertex.
    #[test]
    fn orientation_of_the_input_does_not_matter(input in star_polygon()) {
        let forward = Polygon::try_new(input.clone());
        prop_assume!(forward.is_ok());
        let forward = forward.expect("assumed");
        let mut backward_input = input.clone();
        backward_input.reverse();
        let backward = Polygon::try_new(backward_input).expect("the reversed list is as valid");
        let (n, size, reach) = (input.len(), extent(&input), reach_of(&input));
        prop_assert!((forward.area() - backward.area()).abs() <= round_off(n, reach, size, 2));
        prop_assert!(forward.centroid().distance(backward.centroid()) <= round_off(n, reach, size, 1));
        prop_assert!((forward.second_moment() - backward.second_moment()).abs() <= round_off(n, reach, size, 4));
    }

    /// Area, second moment, bounding radius and edge lengths do not change under a rigid
    /// motion, the centroid and the vertices move with it, and the orientation stays
    /// counter-clockwise.
    #[test]
    fn mass_properties_are_invariant_under_rigid_motion(input in star_polygon(), pose in pose()) {
        let p = Polygon::try_new(input.clone());
        prop_assume!(p.is_ok());
        let p = p.expect("assumed");
        let q = p.transformed(&pose);
        let n = p.len();
        let size = extent(&input);
        // Coordinates before and after the motion.
        let reach = reach_of(&input).max(reach_of(q.vertices()));
        prop_assert!(signed_area(q.vertices()) > 0.0);
        prop_assert!((q.area() - p.area()).abs() <= round_off(n, reach, size, 2), "{} vs {}", q.area(), p.area());
        prop_assert!(
            (q.second_moment() - p.second_moment()).abs() <= round_off(n, reach, size, 4),
            "{} vs {}", q.second_moment(), p.second_moment()
        );
        prop_assert!(q.centroid().distance(pose.transform_point(p.centroid())) <= round_off(n, reach, size, 1));
        prop_assert!((q.bounding_radius() - p.bounding_radius()).abs() <= round_off(n, reach, size, 1));
        prop_assert_eq!(q.is_convex(), p.is_convex());
        for j in 0..n {
            prop_assert!((q.edge_length(j) - p.edge_length(j)).abs() <= round_off(1, reach, size, 1));
            prop_assert!(q.vertex(j).distance(pose.transform_point(p.vertex(j))) <= round_off(1, reach, size, 1));
        }
        // Centred copies (what bodies store) have the centroid at the origin and equal moments.
        let (c, at) = p.centered();
        prop_assert!(c.centroid().length() <= round_off(n, reach, size, 1));
        prop_assert!(at.distance(p.centroid()) <= round_off(n, reach, size, 1));
        prop_assert!((c.second_moment() - p.second_moment()).abs() <= round_off(n, reach, size, 4));
    }

    /// The convex hull is counter-clockwise and strictly convex, made of input points, and
    /// contains every input point (on or inside each hull edge).
    #[test]
    fn convex_hull_contains_all_points(
        points in prop::collection::vec(
            prop_oneof![
                // Continuous points, and points on a coarse grid (duplicates and collinear runs).
                (-10.0f64..10.0, -10.0f64..10.0),
                (-3i32..4, -3i32..4).prop_map(|(x, y)| (x as f64, y as f64)),
            ],
            0..60,
        )
    ) {
        let points: Vec<Vec2> = points.into_iter().map(|(x, y)| Vec2::new(x, y)).collect();
        let hull = convex_hull(&points);
        for h in &hull {
            prop_assert!(points.contains(h), "hull point {} is not an input point", h);
        }
        if hull.len() >= 3 {
            let n = hull.len();
            for j in 0..n {
                let (a, b, c) = (hull[j], hull[(j + 1) % n], hull[(j + 2) % n]);
                prop_assert!(cross(b - a, c - b) > 0.0, "hull not strictly convex at {}", b);
                let edge = b - a;
                for p in &points {
                    prop_assert!(
                        cross(edge, *p - a) >= -cross_round_off(edge, *p - a),
                        "point {} outside hull edge {} -> {}", p, a, b
                    );
                }
            }
            let polygon = Polygon::try_new(hull.clone()).expect("a hull of three or more points is a polygon");
            prop_assert!(polygon.is_convex());
        } else {
            // Fewer than three hull points: all input points are collinear (or fewer than 3).
            let distinct: Vec<Vec2> = {
                let mut d = points.clone();
                d.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
                d.dedup();
                d
            };
            if distinct.len() >= 3 {
                let (a, b) = (distinct[0], distinct[distinct.len() - 1]);
                for p in &distinct {
                    prop_assert!(cross(b - a, *p - a).abs() <= cross_round_off(b - a, *p - a), "{} is off the line {} -> {}", p, a, b);
                }
            }
        }
    }

    /// The hull of a convex polygon's vertices is the polygon itself.
    #[test]
    fn hull_of_a_convex_polygon_is_its_vertex_set(input in convex_polygon()) {
        let p = Polygon::try_new(input);
        prop_assume!(p.is_ok());
        let p = p.expect("assumed");
        prop_assert!(p.is_convex(), "points on a circle make a convex polygon: {:?}", p.vertices());
        let hull = convex_hull(p.vertices());
        // The hull drops exactly collinear vertices only, which leave the area unchanged.
        prop_assert!(hull.len() <= p.len());
        for h in &hull {
            prop_assert!(p.vertices().contains(h));
        }
        let hull_polygon = Polygon::try_new(hull).expect("hull");
        let (size, reach) = (extent(p.vertices()), reach_of(p.vertices()));
        prop_assert!((hull_polygon.area() - p.area()).abs() <= round_off(p.len(), reach, size, 2));
    }
}

#[test]
fn rectangle_second_moment_matches_the_closed_form() {
    // A check of the property helpers themselves against a closed form: J = A (w^2 + h^2) / 12.
    for (w, h) in [(1.0, 1.0), (2.0, 0.5), (1e-3, 3e-3)] {
        let r = Polygon::rectangle(w, h).expect("rectangle");
        let closed = w * h * (w * w + h * h) / 12.0;
        assert!(
            (r.second_moment() - closed).abs() <= 1e-12 * closed,
            "{} vs {closed}",
            r.second_moment()
        );
        let fan = second_moment_about(r.vertices(), Vec2::ZERO);
        assert!((fan - closed).abs() <= 1e-12 * closed, "{fan} vs {closed}");
    }
}

/// PRODUCT BUG found by the `polygon` fuzz target (issue "Reliability: determinism, checkpoint
/// and resume, numerical faults, bad input, fuzzing"; reported to the lead): `Polygon::try_new`
/// accepts vertex lists whose cross products overflow, and the polygon it returns has a NaN or
/// infinite area, centroid or second moment. A body of it has a NaN mass; the scene validator
/// accepts it and `ballast run` completes with NaN in `bodies.csv`. Construction must either
/// refuse such coordinates with a typed error or give finite quantities. (The inputs are also in
/// `fuzz/regressions/polygon/`.)
#[test]
fn coordinates_whose_products_overflow_are_refused_or_give_finite_quantities() {
    let v = Vec2::new;
    let cases = [
        // Found by the fuzzer: |coordinates| about 3e231, cross products inf - inf = NaN.
        vec![
            v(0.0, 1.942745e-318),
            v(-3.105412256145535e231, -3.110342642924755e231),
            v(-3.105036184601461e231, -3.1050361874932516e231),
        ],
        // Minimal: both products of a cross product overflow to +inf, so the area is NaN.
        vec![v(0.0, 0.0), v(1e200, 2e200), v(2e200, 1e200)],
        // The area (5e159 m^2) is finite but the second moment (about 1e320 m^4) is not.
        vec![v(0.0, 0.0), v(1e80, 0.0), v(0.0, 1e80)],
        // The area is finite but the first moment, and so the centroid, overflow.
        vec![v(0.0, 0.0), v(1e117, 0.0), v(0.0, 1e117)],
        // Tiny: the area (5e-181 m^2) is positive but the second moment underflows to 0.
        vec![v(0.0, 0.0), v(1e-90, 0.0), v(0.0, 1e-90)],
    ];
    let mut failures = Vec::new();
    for input in &cases {
        if let Ok(p) = Polygon::try_new(input.clone()) {
            let finite = p.area().is_finite()
                && p.area() > 0.0
                && p.centroid().is_finite()
                && p.second_moment().is_finite()
                && p.second_moment() > 0.0
                && p.bounding_radius().is_finite();
            if !finite {
                failures.push(format!(
                    "{input:?}: accepted with area {:e}, centroid [{:e}, {:e}], second moment {:e}",
                    p.area(),
                    p.centroid().x,
                    p.centroid().y,
                    p.second_moment()
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
