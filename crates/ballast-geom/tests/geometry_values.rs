//! Values the contact and integration crates rely on but that ballast-geom's own tests did not
//! check (found by mutation testing, docs/testing.md): a circle's square hull, the inverse
//! rotation of a direction, a polygon's bounding radius and point membership, the regular
//! outline of a stone without irregularity, and the angular jitter of an irregular one.

use ballast_geom::{BoundingCircle, GradingCurve, Polygon, Pose, ShapeParams, StoneGenerator, Vec2, cross};

fn close(a: Vec2, b: Vec2) -> bool {
    (a - b).length() < 1e-12
}

#[test]
fn a_circles_square_hull_spans_one_radius_each_way() {
    let circle = BoundingCircle {
        center: Vec2::new(2.0, -1.0),
        radius: 0.5,
    };
    let aabb = circle.aabb();
    assert!(close(aabb.min, Vec2::new(1.5, -1.5)), "{aabb:?}");
    assert!(close(aabb.max, Vec2::new(2.5, -0.5)), "{aabb:?}");
}

#[test]
fn the_inverse_rotation_of_a_direction_undoes_the_rotation() {
    let pose = Pose::new(Vec2::new(1.0, -2.0), 0.7);
    for v in [Vec2::new(0.3, 0.4), Vec2::new(-1.0, 2.5), Vec2::new(0.0, 1.0)] {
        let back = pose.inverse_transform_vector(pose.transform_vector(v));
        assert!(close(back, v), "{v:?} -> {back:?}");
        // A direction maps as the difference of two points.
        let world = Vec2::new(0.2, -0.9);
        let as_points =
            pose.inverse_transform_point(world + pose.position) - pose.inverse_transform_point(pose.position);
        assert!(close(pose.inverse_transform_vector(world), as_points));
    }
}

fn square(half: f64) -> Polygon {
    Polygon::try_new(vec![
        Vec2::new(-half, -half),
        Vec2::new(half, -half),
        Vec2::new(half, half),
        Vec2::new(-half, half),
    ])
    .unwrap()
}

#[test]
fn a_squares_bounding_radius_reaches_its_corners() {
    assert!((square(1.0).bounding_radius() - 2f64.sqrt()).abs() < 1e-12);
    let offset = Polygon::try_new(vec![
        Vec2::new(0.0, 0.0),
        Vec2::new(4.0, 0.0),
        Vec2::new(0.0, 3.0),
    ])
    .unwrap();
    // Centroid (4/3, 1); the farthest vertex is (4, 0).
    let expected = Vec2::new(4.0 - 4.0 / 3.0, -1.0).length();
    assert!((offset.bounding_radius() - expected).abs() < 1e-12);
}

#[test]
fn a_point_outside_a_polygon_is_not_contained() {
    let polygon = square(1.0);
    assert!(polygon.contains_point(Vec2::new(0.2, -0.3)));
    for outside in [
        Vec2::new(3.0, 0.0),
        Vec2::new(-3.0, 0.0),
        Vec2::new(0.0, 1.5),
        Vec2::new(1.2, 1.2),
    ] {
        assert!(!polygon.contains_point(outside), "{outside:?}");
    }
}

#[test]
fn stones_without_irregularity_or_elongation_are_regular_polygons() {
    let curve = GradingCurve::try_from_mm(&[20.0, 40.0], &[0.0, 100.0]).unwrap();
    let shape = ShapeParams::try_new(6..=6, 1.0..=1.0, 0.0, true).unwrap();
    for stone in StoneGenerator::new(curve, shape).generate_sample(20, 5) {
        let radii: Vec<f64> = stone.polygon().vertices().iter().map(|v| v.length()).collect();
        let (lo, hi) = radii
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(lo, hi), r| (lo.min(*r), hi.max(*r)));
        assert!(hi - lo < 1e-9 * hi, "radii {radii:?}");
    }
}

/// Where the lines through `p0, p1` and `q0, q1` meet.
fn intersection(p0: Vec2, p1: Vec2, q0: Vec2, q1: Vec2) -> Vec2 {
    let t = cross(q0 - p0, q1 - q0) / cross(p1 - p0, q1 - q0);
    p0 + t * (p1 - p0)
}

#[test]
fn irregular_hexagons_have_their_vertex_angles_jittered() {
    // Without the angular jitter of the outline (module docs of `stone`, step 2) the vertices k
    // and k + 3 of a hexagon would lie on one ray pair through the outline's centre, so the
    // three long diagonals would meet in one point; the affine map and the scaling keep lines
    // and their meeting points. With the jitter (up to 0.4 of the spacing) they do not.
    let curve = GradingCurve::try_from_mm(&[20.0, 40.0], &[0.0, 100.0]).unwrap();
    let shape = ShapeParams::try_new(6..=6, 1.0..=1.5, 1.0, true).unwrap();
    let stones = StoneGenerator::new(curve, shape).generate_sample(20, 11);
    let jittered = stones
        .iter()
        .filter(|stone| {
            let v = stone.polygon().vertices();
            let meet = intersection(v[0], v[3], v[1], v[4]);
            let third = v[5] - v[2];
            let miss = cross(third, meet - v[2]).abs() / third.length();
            miss > 1e-4 * stone.sieve_size()
        })
        .count();
    assert!(
        jittered >= 15,
        "only {jittered} of 20 hexagons have non-concurrent long diagonals"
    );
}

#[test]
fn a_grown_box_moves_both_of_its_corners_out() {
    let aabb = square(1.0).aabb(&Pose::default()).expanded(0.25);
    assert!(close(aabb.min, Vec2::new(-1.25, -1.25)), "{aabb:?}");
    assert!(close(aabb.max, Vec2::new(1.25, 1.25)), "{aabb:?}");
}

#[test]
fn a_centred_polygons_own_box_is_moved_with_it() {
    let moved = Polygon::try_new(vec![
        Vec2::new(3.0, 5.0),
        Vec2::new(5.0, 5.0),
        Vec2::new(5.0, 6.0),
        Vec2::new(3.0, 6.0),
    ])
    .unwrap();
    let (centred, centroid) = moved.centered();
    assert!(close(centroid, Vec2::new(4.0, 5.5)));
    let bounds = centred.local_bounds();
    assert!(close(bounds.min, Vec2::new(-1.0, -0.5)), "{bounds:?}");
    assert!(close(bounds.max, Vec2::new(1.0, 0.5)), "{bounds:?}");
}

#[test]
fn the_equivalent_diameter_is_that_of_the_circle_of_equal_area() {
    // A square of area 4: the circle of area 4 has the diameter 4 / sqrt(pi).
    let d = square(1.0).equivalent_diameter();
    assert!((d - 4.0 / std::f64::consts::PI.sqrt()).abs() < 1e-12, "{d}");
}

#[test]
fn self_intersections_are_found_in_either_orientation_and_where_they_are() {
    use ballast_geom::PolygonError;
    let v = Vec2::new;
    // A bow tie and its mirror image: edge 0 crosses edge 2 with either sign of the crossing.
    for vertices in [
        vec![v(0.0, 0.0), v(1.0, 1.0), v(1.0, 0.0), v(0.0, 1.0)],
        vec![v(0.0, 0.0), v(1.0, 1.0), v(0.0, 1.0), v(1.0, 0.0)],
    ] {
        assert_eq!(
            Polygon::try_new(vertices.clone()),
            Err(PolygonError::SelfIntersection { first: 0, second: 2 }),
            "{vertices:?}"
        );
    }
    // A fold-back at vertex 1: edge 1 runs back along edge 0. The adjacent pair is named, not
    // the later pair (0, 2) that the fold also makes touch.
    assert_eq!(
        Polygon::try_new(vec![v(0.0, 0.0), v(2.0, 0.0), v(1.0, 0.0), v(1.0, 1.0)]),
        Err(PolygonError::SelfIntersection { first: 0, second: 1 })
    );
}

#[test]
fn shape_parameters_read_back_and_non_convex_stones_may_have_four_vertices() {
    let shape =
        ShapeParams::try_new(4..=6, 1.0..=1.5, 0.3, false).expect("four vertices suffice for a notch");
    assert_eq!(shape.vertex_count(), 4..=6);
    assert_eq!(shape.irregularity(), 0.3);
    assert!(ShapeParams::try_new(3..=6, 1.0..=1.5, 0.3, false).is_err());
}
