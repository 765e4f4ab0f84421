//! Exact areas by clipping: of a polygon inside an axis-aligned window, for local porosity, and
//! of the overlap of two polygons, for the interpenetration guard (docs/near-level.md).
//!
//! Sutherland-Hodgman clipping of the polygon against the half-planes of a convex region. The
//! clip region is convex, so the result's signed area is exact even for a non-convex polygon (the
//! degenerate connecting edges the algorithm may leave between separate pieces enclose no area).
//! A non-convex clip region is cut into the signed triangles of a fan from its first vertex,
//! whose signed indicators add up to the region's (the shoelace formula's decomposition).

use crate::hull::Aabb;
use crate::math::Vec2;
use crate::polygon::signed_area;

/// Area, m^2, of the polygon given by `vertices` (any simple polygon, either orientation) that
/// lies inside `window`. `scratch` buffers are reused between calls to avoid allocation.
pub fn area_in_window(vertices: &[Vec2], window: &Aabb, scratch: &mut (Vec<Vec2>, Vec<Vec2>)) -> f64 {
    let (a, b) = scratch;
    a.clear();
    a.extend_from_slice(vertices);
    // (axis, bound, keep the side below the bound?)
    let planes = [
        (0, window.min.x, false),
        (0, window.max.x, true),
        (1, window.min.y, false),
        (1, window.max.y, true),
    ];
    for (axis, bound, keep_below) in planes {
        b.clear();
        let inside = |p: &Vec2| {
            if keep_below {
                p[axis] <= bound
            } else {
                p[axis] >= bound
            }
        };
        let n = a.len();
        for i in 0..n {
            let cur = a[i];
            let prev = a[(i + n - 1) % n];
            let (cur_in, prev_in) = (inside(&cur), inside(&prev));
            if cur_in != prev_in {
                let t = (bound - prev[axis]) / (cur[axis] - prev[axis]);
                b.push(prev + (cur - prev) * t);
            }
            if cur_in {
                b.push(cur);
            }
        }
        std::mem::swap(a, b);
        if a.len() < 3 {
            return 0.0;
        }
    }
    signed_area(a).abs()
}

/// Area, m^2, of the overlap of polygons `a` and `b` (world vertices, counter-clockwise, each
/// simple; `b_is_convex` says whether `b` is convex). Exact up to round-off: `a` is clipped by
/// `b`'s edges when `b` is convex, and otherwise by each triangle of a fan over `b`, the pieces
/// counted with the sign of their triangle's orientation.
pub fn overlap_area(a: &[Vec2], b: &[Vec2], b_is_convex: bool, scratch: &mut (Vec<Vec2>, Vec<Vec2>)) -> f64 {
    if b_is_convex {
        return clipped_area(a, b, scratch);
    }
    let mut area = 0.0;
    for i in 1..b.len().saturating_sub(1) {
        let (p, q, r) = (b[0], b[i], b[i + 1]);
        let orientation = crate::cross(q - p, r - p);
        if orientation == 0.0 {
            continue;
        }
        let triangle = if orientation > 0.0 { [p, q, r] } else { [p, r, q] };
        area += orientation.signum() * clipped_area(a, &triangle, scratch);
    }
    area.max(0.0)
}

/// Area of `polygon` inside the convex counter-clockwise polygon `region`.
fn clipped_area(polygon: &[Vec2], region: &[Vec2], scratch: &mut (Vec<Vec2>, Vec<Vec2>)) -> f64 {
    let (a, b) = scratch;
    a.clear();
    a.extend_from_slice(polygon);
    let m = region.len();
    for j in 0..m {
        let start = region[j];
        let direction = region[(j + 1) % m] - start;
        // Signed distance (times the edge length) on the region's side of the edge: >= 0 kept.
        let side = |p: Vec2| crate::cross(direction, p - start);
        b.clear();
        let n = a.len();
        for i in 0..n {
            let cur = a[i];
            let prev = a[(i + n - 1) % n];
            let (s_cur, s_prev) = (side(cur), side(prev));
            if (s_cur >= 0.0) != (s_prev >= 0.0) {
                let t = s_prev / (s_prev - s_cur);
                b.push(prev + (cur - prev) * t);
            }
            if s_cur >= 0.0 {
                b.push(cur);
            }
        }
        std::mem::swap(a, b);
        if a.len() < 3 {
            return 0.0;
        }
    }
    signed_area(a).abs()
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn l_shape_clipped_by_window() {
        // L-shape of area 3; the window [0.5, 1.5] x [0.5, 1.5] covers 0.75 of it.
        let l = [
            Vec2::new(0.0, 0.0),
            Vec2::new(2.0, 0.0),
            Vec2::new(2.0, 1.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(1.0, 2.0),
            Vec2::new(0.0, 2.0),
        ];
        let w = Aabb {
            min: Vec2::splat(0.5),
            max: Vec2::splat(1.5),
        };
        let mut s = Default::default();
        assert_relative_eq!(area_in_window(&l, &w, &mut s), 0.75, epsilon = 1e-14);
        let all = Aabb {
            min: Vec2::splat(-1.0),
            max: Vec2::splat(3.0),
        };
        assert_relative_eq!(area_in_window(&l, &all, &mut s), 3.0, epsilon = 1e-14);
        let none = Aabb {
            min: Vec2::splat(5.0),
            max: Vec2::splat(6.0),
        };
        assert_eq!(area_in_window(&l, &none, &mut s), 0.0);
    }

    /// A U of area 7: a 3 x 3 square less the notch [1, 2] x [1, 3].
    fn u_shape() -> [Vec2; 8] {
        [
            Vec2::new(0.0, 0.0),
            Vec2::new(3.0, 0.0),
            Vec2::new(3.0, 3.0),
            Vec2::new(2.0, 3.0),
            Vec2::new(2.0, 1.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(1.0, 3.0),
            Vec2::new(0.0, 3.0),
        ]
    }

    #[test]
    fn u_shape_split_in_two_pieces_keeps_exact_area() {
        // U-shape: a window across the top of both arms cuts it into two separate pieces.
        let u = u_shape();
        let w = Aabb {
            min: Vec2::new(-1.0, 2.0),
            max: Vec2::new(4.0, 4.0),
        };
        let mut s = Default::default();
        assert_relative_eq!(area_in_window(&u, &w, &mut s), 2.0, epsilon = 1e-14);
    }

    fn square(x: f64, y: f64, side: f64) -> Vec<Vec2> {
        vec![
            Vec2::new(x, y),
            Vec2::new(x + side, y),
            Vec2::new(x + side, y + side),
            Vec2::new(x, y + side),
        ]
    }

    #[test]
    fn overlap_of_two_squares_is_their_common_rectangle() {
        let mut s = Default::default();
        let a = square(0.0, 0.0, 1.0);
        let b = square(0.75, 0.5, 1.0);
        assert_relative_eq!(overlap_area(&a, &b, true, &mut s), 0.25 * 0.5, epsilon = 1e-15);
        assert_relative_eq!(overlap_area(&b, &a, true, &mut s), 0.25 * 0.5, epsilon = 1e-15);
        // Touching along a face: no area.
        assert_eq!(overlap_area(&a, &square(1.0, 0.0, 1.0), true, &mut s), 0.0);
        assert_eq!(overlap_area(&a, &square(3.0, 0.0, 1.0), true, &mut s), 0.0);
    }

    #[test]
    fn overlap_with_a_non_convex_polygon_is_exact() {
        // The U of the test above (area 7) against a square over its notch and right arm:
        // [1.5, 3.5] x [0.5, 2.5] covers of the U the right arm's [2, 3] x [1, 2.5] (1.5) and
        // the base's [1.5, 3] x [0.5, 1] (0.75).
        let u = u_shape();
        let sq = square(1.5, 0.5, 2.0);
        let mut s = Default::default();
        assert_relative_eq!(overlap_area(&sq, &u, false, &mut s), 2.25, epsilon = 1e-14);
        assert_relative_eq!(overlap_area(&u, &sq, true, &mut s), 2.25, epsilon = 1e-14);
        // A polygon with itself: its own area.
        assert_relative_eq!(overlap_area(&u, &u, false, &mut s), 7.0, epsilon = 1e-13);
    }
}
