//! The validated simple polygon: the shape of every stone, wall and sleeper.
//!
//! Vertices are stored counter-clockwise (CCW). For each edge `j` (from vertex `j` to vertex
//! `j + 1`, indices modulo `n`) the polygon keeps the unit direction `e_j`, the length and the
//! outward normal `n_j = (e_j.y, -e_j.x)` (interior on the left of `e_j`). For each vertex `j` it
//! keeps the inner bisector `b_j` of the angle between edges `j - 1` and `j`, the vector the
//! sensitivity cells of Agapov, Pogorelov & Bidulya are bounded by, and whether the vertex is
//! reflex (interior angle above 180 degrees).

use crate::error::PolygonError;
use crate::hull::{Aabb, BoundingCircle};
use crate::math::{Pose, Vec2, cross, perp};

/// Relative tolerance, against the polygon's size, under which two vertices count as the same
/// point and a signed area counts as zero.
const RELATIVE_TOLERANCE: f64 = 1e-12;

/// A simple (non-self-intersecting) polygon with at least three distinct vertices and non-zero
/// area, convex or not, stored counter-clockwise, with its edge frames, inner bisectors and exact
/// mass properties precomputed.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
pub struct Polygon {
    /// The vertices, then the edge directions, then the inner bisectors, `n` of each in one
    /// allocation: the near level reads all three for every tested point, so they share cache
    /// lines and one stream instead of three.
    points: Vec<Vec2>,
    area: f64,
    centroid: Vec2,
    second_moment: f64,
    bounding_radius: f64,
    convex: bool,
    bounds: Aabb,
}

impl Polygon {
    /// Validates `vertices` and builds the polygon.
    ///
    /// Fails with a [`PolygonError`] naming the offending vertex or edge when there are fewer
    /// than 3 vertices, a coordinate is not finite, two vertices coincide, two edges intersect, or
    /// the area is zero. A clockwise list is reversed into counter-clockwise order, keeping vertex
    /// 0 first: `[v0, v1, ..., vn-1]` becomes `[v0, vn-1, ..., v1]`.
    pub fn try_new(vertices: Vec<Vec2>) -> Result<Self, PolygonError> {
        let mut vertices = vertices;
        let n = vertices.len();
        if n < 3 {
            return Err(PolygonError::TooFewVertices { count: n });
        }
        if let Some((index, v)) = vertices.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(PolygonError::NonFiniteVertex {
                index,
                x: v.x,
                y: v.y,
            });
        }
        let scale = vertices.iter().map(|v| v.abs().max_element()).fold(0.0, f64::max);
        let size = {
            let aabb = Aabb::from_points(&vertices);
            (aabb.max - aabb.min).max_element()
        };
        let point_tolerance = RELATIVE_TOLERANCE * scale.max(size).max(f64::MIN_POSITIVE);
        for i in 0..n {
            for j in i + 1..n {
                if vertices[i].distance(vertices[j]) <= point_tolerance {
                    return Err(PolygonError::RepeatedVertex { first: i, second: j });
                }
            }
        }
        // All vertices on one line: zero area is the clearer message than the fold-backs it
        // implies.
        let hull = crate::hull::convex_hull(&vertices);
        if hull.len() < 3 || signed_area(&hull).abs() <= RELATIVE_TOLERANCE * size * size {
            return Err(PolygonError::ZeroArea);
        }
        if let Some((first, second)) = first_self_intersection(&vertices) {
            return Err(PolygonError::SelfIntersection { first, second });
        }
        let signed_area = signed_area(&vertices);
        if signed_area.abs() <= RELATIVE_TOLERANCE * size * size {
            return Err(PolygonError::ZeroArea);
        }
        if signed_area < 0.0 {
            vertices[1..].reverse();
        }
        let polygon = Self::from_ccw_unchecked(vertices);
        let quantity = if !(polygon.area.is_finite() && polygon.area > 0.0) {
            Some("area")
        } else if !polygon.centroid.is_finite() {
            Some("centroid")
        } else if !(polygon.second_moment.is_finite() && polygon.second_moment > 0.0) {
            Some("second moment of area")
        } else if polygon
            .edge_directions()
            .iter()
            .chain(polygon.bisectors())
            .any(|v| !v.is_finite())
        {
            Some("edge direction")
        } else {
            None
        };
        match quantity {
            Some(quantity) => Err(PolygonError::OutOfRange { quantity }),
            None => Ok(polygon),
        }
    }

    /// Builds the derived data of an already validated CCW vertex list.
    fn from_ccw_unchecked(vertices: Vec<Vec2>) -> Self {
        let n = vertices.len();
        let mut edge_directions = Vec::with_capacity(n);
        for j in 0..n {
            let d = vertices[(j + 1) % n] - vertices[j];
            edge_directions.push(d / d.length());
        }
        let mut bisectors = Vec::with_capacity(n);
        let mut convex = true;
        for j in 0..n {
            let incoming = edge_directions[(j + n - 1) % n];
            let outgoing = edge_directions[j];
            // The sum of the two inward normals bisects the interior angle, convex or reflex;
            // it only vanishes for a 360-degree spike, which simplicity excludes.
            bisectors.push((perp(incoming) + perp(outgoing)).normalize());
            // Reflex flags are not stored: `is_reflex` recomputes this from the directions.
            convex &= cross(incoming, outgoing) >= 0.0;
        }
        let (area, centroid, second_moment) = mass_properties(&vertices);
        let bounding_radius = vertices.iter().map(|v| v.distance(centroid)).fold(0.0, f64::max);
        let bounds = Aabb::from_points(&vertices);
        let mut points = vertices;
        points.reserve_exact(2 * n);
        points.extend_from_slice(&edge_directions);
        points.extend_from_slice(&bisectors);
        Self {
            points,
            area,
            centroid,
            second_moment,
            bounding_radius,
            convex,
            bounds,
        }
    }

    /// A regular `n`-gon of circumradius `radius` centred at the origin, vertex 0 on +x.
    pub fn regular(n: usize, radius: f64) -> Result<Self, PolygonError> {
        let vertices = (0..n)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / n as f64;
                Vec2::new(radius * a.cos(), radius * a.sin())
            })
            .collect();
        Self::try_new(vertices)
    }

    /// An axis-aligned rectangle of the given width and height centred at the origin.
    pub fn rectangle(width: f64, height: f64) -> Result<Self, PolygonError> {
        let (w, h) = (0.5 * width, 0.5 * height);
        Self::try_new(vec![
            Vec2::new(-w, -h),
            Vec2::new(w, -h),
            Vec2::new(w, h),
            Vec2::new(-w, h),
        ])
    }

    /// The same polygon translated so that its centroid is the origin (the body frame), with
    /// the centroid it had.
    pub fn centered(&self) -> (Self, Vec2) {
        let c = self.centroid;
        let mut moved = self.clone();
        let n = moved.len();
        for v in &mut moved.points[..n] {
            *v -= c;
        }
        moved.centroid = Vec2::ZERO;
        moved.bounds = Aabb {
            min: moved.bounds.min - c,
            max: moved.bounds.max - c,
        };
        (moved, c)
    }

    /// Number of vertices (and of edges).
    #[inline]
    pub fn len(&self) -> usize {
        self.points.len() / 3
    }

    /// Always false: a valid polygon has at least three vertices.
    #[inline]
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The vertices, counter-clockwise.
    #[inline]
    pub fn vertices(&self) -> &[Vec2] {
        &self.points[..self.len()]
    }

    /// Vertex `j` (modulo the vertex count).
    #[inline]
    pub fn vertex(&self, j: usize) -> Vec2 {
        self.points[j % self.len()]
    }

    /// Unit direction `e_j` of edge `j`, from vertex `j` to vertex `j + 1`.
    #[inline]
    pub fn edge_direction(&self, j: usize) -> Vec2 {
        self.edge_directions()[j]
    }

    /// All edge directions.
    #[inline]
    pub fn edge_directions(&self) -> &[Vec2] {
        let n = self.len();
        &self.points[n..2 * n]
    }

    /// Length of edge `j`, m (computed: polygons keep only what the step reads).
    #[inline]
    pub fn edge_length(&self, j: usize) -> f64 {
        (self.vertex(j + 1) - self.vertex(j)).length()
    }

    /// Outward unit normal of edge `j`: `e_j` rotated by -90 degrees.
    #[inline]
    pub fn edge_normal(&self, j: usize) -> Vec2 {
        let e = self.edge_direction(j);
        Vec2::new(e.y, -e.x)
    }

    /// Inner unit bisector `b_j` of the interior angle at vertex `j`.
    #[inline]
    pub fn bisector(&self, j: usize) -> Vec2 {
        self.bisectors()[j]
    }

    /// All inner bisectors.
    #[inline]
    pub fn bisectors(&self) -> &[Vec2] {
        let n = self.len();
        &self.points[2 * n..]
    }

    /// Whether vertex `j` is reflex (interior angle above 180 degrees).
    #[inline]
    pub fn is_reflex(&self, j: usize) -> bool {
        let directions = self.edge_directions();
        let n = directions.len();
        cross(directions[(j + n - 1) % n], directions[j]) < 0.0
    }

    /// Indices of the reflex vertices.
    pub fn reflex_vertices(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.len()).filter(|&j| self.is_reflex(j))
    }

    /// Whether the polygon is convex (no reflex vertex).
    #[inline]
    pub fn is_convex(&self) -> bool {
        self.convex
    }

    /// Axis-aligned box of the vertices in the polygon's own frame.
    #[inline]
    pub fn local_bounds(&self) -> Aabb {
        self.bounds
    }

    /// Area, m^2.
    #[inline]
    pub fn area(&self) -> f64 {
        self.area
    }

    /// Centroid, m, in the frame the vertices are given in.
    #[inline]
    pub fn centroid(&self) -> Vec2 {
        self.centroid
    }

    /// Polar second moment of area about the centroid, `J = integral of |r - c|^2 dA`, m^4.
    /// The moment of inertia is `density * thickness * J`.
    #[inline]
    pub fn second_moment(&self) -> f64 {
        self.second_moment
    }

    /// Largest distance from the centroid to a vertex, m: the radius of the circle hull.
    #[inline]
    pub fn bounding_radius(&self) -> f64 {
        self.bounding_radius
    }

    /// Diameter of the circle of equal area, m.
    pub fn equivalent_diameter(&self) -> f64 {
        (4.0 * self.area / std::f64::consts::PI).sqrt()
    }

    /// World positions of the vertices of this (body-frame) polygon at `pose`, into `out`.
    pub fn world_vertices_into(&self, pose: &Pose, out: &mut Vec<Vec2>) {
        out.clear();
        let r = pose.rotation();
        out.extend(self.vertices().iter().map(|v| pose.position + r.rotate(*v)));
    }

    /// The polygon moved rigidly to `pose` (vertices mapped by `pose`).
    pub fn transformed(&self, pose: &Pose) -> Self {
        let mut out = Vec::with_capacity(self.len());
        self.world_vertices_into(pose, &mut out);
        Self::from_ccw_unchecked(out)
    }

    /// Exact axis-aligned box ("square hull") of the polygon at `pose`.
    pub fn aabb(&self, pose: &Pose) -> Aabb {
        let r = pose.rotation();
        let mut min = Vec2::splat(f64::INFINITY);
        let mut max = Vec2::splat(f64::NEG_INFINITY);
        for v in self.vertices() {
            let w = pose.position + r.rotate(*v);
            min = min.min(w);
            max = max.max(w);
        }
        Aabb { min, max }
    }

    /// Circle hull at `pose`: the centroid moved by the pose, with the bounding radius. O(1)
    /// under rigid motion.
    pub fn bounding_circle(&self, pose: &Pose) -> BoundingCircle {
        BoundingCircle {
            center: pose.transform_point(self.centroid),
            radius: self.bounding_radius,
        }
    }

    /// Whether `point` (same frame as the vertices) lies strictly inside, by the crossing rule.
    pub fn contains_point(&self, point: Vec2) -> bool {
        let n = self.len();
        let mut inside = false;
        let mut j = n - 1;
        for i in 0..n {
            let (a, b) = (self.points[i], self.points[j]);
            if (a.y > point.y) != (b.y > point.y) {
                let x = a.x + (point.y - a.y) * (b.x - a.x) / (b.y - a.y);
                if point.x < x {
                    inside = !inside;
                }
            }
            j = i;
        }
        inside
    }
}

/// Signed area (shoelace), positive for counter-clockwise vertices.
pub fn signed_area(vertices: &[Vec2]) -> f64 {
    let n = vertices.len();
    let o = vertices[0];
    let mut twice = 0.0;
    for i in 1..n - 1 {
        twice += cross(vertices[i] - o, vertices[i + 1] - o);
    }
    0.5 * twice
}

/// Area, centroid and polar second moment about the centroid of a CCW polygon, exactly, by
/// the triangle-fan decomposition about vertex 0 (for round-off: coordinates relative to it).
fn mass_properties(vertices: &[Vec2]) -> (f64, Vec2, f64) {
    let o = vertices[0];
    let n = vertices.len();
    let mut area = 0.0;
    let mut first = Vec2::ZERO;
    let mut second = 0.0;
    for i in 0..n {
        let a = vertices[i] - o;
        let b = vertices[(i + 1) % n] - o;
        let c = cross(a, b);
        area += c;
        first += (a + b) * c;
        second += c * (a.dot(a) + a.dot(b) + b.dot(b));
    }
    area *= 0.5;
    let centroid_rel = first / (6.0 * area);
    let polar_about_o = second / 12.0;
    let polar = polar_about_o - area * centroid_rel.length_squared();
    (area, o + centroid_rel, polar)
}

/// The first pair of edges `(i, j)` that intersect where they should not: non-adjacent edges
/// touching or crossing, or adjacent edges that overlap (fold back).
fn first_self_intersection(vertices: &[Vec2]) -> Option<(usize, usize)> {
    let n = vertices.len();
    for i in 0..n {
        let (a0, a1) = (vertices[i], vertices[(i + 1) % n]);
        for j in i + 1..n {
            let (b0, b1) = (vertices[j], vertices[(j + 1) % n]);
            let adjacent = j == i + 1 || (i == 0 && j == n - 1);
            if adjacent {
                // Shared vertex: only a fold-back (collinear, opposite directions) is invalid.
                let (shared, a_other, b_other) = if j == i + 1 { (a1, a0, b1) } else { (a0, a1, b0) };
                let u = a_other - shared;
                let v = b_other - shared;
                if cross(u, v).abs() <= RELATIVE_TOLERANCE * u.length() * v.length() && u.dot(v) > 0.0 {
                    return Some((i, j));
                }
            } else if segments_intersect(a0, a1, b0, b1) {
                return Some((i, j));
            }
        }
    }
    None
}

/// Closed segments `[p0, p1]` and `[q0, q1]` share at least one point.
fn segments_intersect(p0: Vec2, p1: Vec2, q0: Vec2, q1: Vec2) -> bool {
    let d1 = cross(p1 - p0, q0 - p0);
    let d2 = cross(p1 - p0, q1 - p0);
    let d3 = cross(q1 - q0, p0 - q0);
    let d4 = cross(q1 - q0, p1 - q0);
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    let on = |a: Vec2, b: Vec2, p: Vec2, d: f64| {
        d == 0.0 && p.x >= a.x.min(b.x) && p.x <= a.x.max(b.x) && p.y >= a.y.min(b.y) && p.y <= a.y.max(b.y)
    };
    on(p0, p1, q0, d1) || on(p0, p1, q1, d2) || on(q0, q1, p0, d3) || on(q0, q1, p1, d4)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn v(x: f64, y: f64) -> Vec2 {
        Vec2::new(x, y)
    }

    #[test]
    fn rectangle_mass_properties_are_exact() {
        let p = Polygon::try_new(vec![v(1.0, 1.0), v(3.0, 1.0), v(3.0, 2.0), v(1.0, 2.0)]).unwrap();
        assert_relative_eq!(p.area(), 2.0, epsilon = 1e-14);
        assert_relative_eq!(p.centroid().x, 2.0, epsilon = 1e-14);
        assert_relative_eq!(p.centroid().y, 1.5, epsilon = 1e-14);
        // J = A (w^2 + h^2) / 12 for a w x h rectangle.
        assert_relative_eq!(p.second_moment(), 2.0 * (4.0 + 1.0) / 12.0, epsilon = 1e-14);
        assert!(p.is_convex());
    }

    #[test]
    fn triangle_second_moment() {
        // Right triangle with legs a, b: J_c = A (a^2 + b^2) / 18.
        let p = Polygon::try_new(vec![v(0.0, 0.0), v(3.0, 0.0), v(0.0, 2.0)]).unwrap();
        assert_relative_eq!(p.second_moment(), 3.0 * 13.0 / 18.0, epsilon = 1e-13);
    }

    #[test]
    fn clockwise_input_is_reoriented() {
        let p = Polygon::try_new(vec![v(0.0, 0.0), v(0.0, 1.0), v(1.0, 1.0), v(1.0, 0.0)]).unwrap();
        assert_eq!(p.vertex(0), v(0.0, 0.0));
        assert_eq!(p.vertex(1), v(1.0, 0.0));
        assert!(signed_area(p.vertices()) > 0.0);
    }

    #[test]
    fn each_failure_has_its_own_error() {
        assert_eq!(
            Polygon::try_new(vec![v(0.0, 0.0), v(1.0, 0.0)]),
            Err(PolygonError::TooFewVertices { count: 2 })
        );
        assert!(matches!(
            Polygon::try_new(vec![v(0.0, 0.0), v(f64::NAN, 0.0), v(0.0, 1.0)]),
            Err(PolygonError::NonFiniteVertex { index: 1, .. })
        ));
        assert_eq!(
            Polygon::try_new(vec![v(0.0, 0.0), v(1.0, 0.0), v(1.0, 1.0), v(1.0, 0.0)]),
            Err(PolygonError::RepeatedVertex { first: 1, second: 3 })
        );
        assert_eq!(
            Polygon::try_new(vec![v(0.0, 0.0), v(1.0, 0.0), v(2.0, 0.0)]),
            Err(PolygonError::ZeroArea)
        );
        // Bow tie: edge 0 (0,0)-(1,1) crosses edge 2 (1,0)-(0,1).
        assert_eq!(
            Polygon::try_new(vec![v(0.0, 0.0), v(1.0, 1.0), v(1.0, 0.0), v(0.0, 1.0)]),
            Err(PolygonError::SelfIntersection { first: 0, second: 2 })
        );
    }

    #[test]
    fn non_convex_polygon_knows_its_reflex_vertex() {
        // An L-shape; vertex 3 at (1, 1) is reflex.
        let p = Polygon::try_new(vec![
            v(0.0, 0.0),
            v(2.0, 0.0),
            v(2.0, 1.0),
            v(1.0, 1.0),
            v(1.0, 2.0),
            v(0.0, 2.0),
        ])
        .unwrap();
        assert!(!p.is_convex());
        assert_eq!(p.reflex_vertices().collect::<Vec<_>>(), vec![3]);
        assert_relative_eq!(p.area(), 3.0, epsilon = 1e-14);
        // The inner bisector at the reflex vertex points into the material, towards (0, 0).
        let b = p.bisector(3);
        assert_relative_eq!(b.x, -std::f64::consts::FRAC_1_SQRT_2, epsilon = 1e-14);
        assert_relative_eq!(b.y, -std::f64::consts::FRAC_1_SQRT_2, epsilon = 1e-14);
        assert!(p.contains_point(p.vertex(3) + 0.1 * b));
    }

    #[test]
    fn bisectors_and_normals_of_a_square() {
        let p = Polygon::rectangle(2.0, 2.0).unwrap();
        for j in 0..4 {
            let b = p.bisector(j);
            // Points from the corner to the centre.
            assert_relative_eq!(b.dot(-p.vertex(j).normalize()), 1.0, epsilon = 1e-14);
            let n = p.edge_normal(j);
            let mid = 0.5 * (p.vertex(j) + p.vertex(j + 1));
            assert_relative_eq!(n.dot(mid), 1.0, epsilon = 1e-14);
        }
    }

    #[test]
    fn aabb_and_circle_follow_the_pose() {
        let (p, _) = Polygon::rectangle(2.0, 1.0).unwrap().centered();
        let pose = Pose::new(v(5.0, 1.0), std::f64::consts::FRAC_PI_2);
        let b = p.aabb(&pose);
        assert_relative_eq!(b.min.x, 4.5, epsilon = 1e-12);
        assert_relative_eq!(b.max.y, 2.0, epsilon = 1e-12);
        let c = p.bounding_circle(&pose);
        assert_relative_eq!(c.radius, (1.25f64).sqrt(), epsilon = 1e-14);
        assert_eq!(c.center, pose.position);
    }
}
