//! Exact area of a polygon inside an axis-aligned window, for local porosity.
//!
//! Sutherland-Hodgman clipping of the polygon against the window's four half-planes. The clip
//! region is convex, so the result's signed area is exact even for a non-convex polygon (the
//! degenerate connecting edges the algorithm may leave between separate pieces enclose no area).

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

    #[test]
    fn u_shape_split_in_two_pieces_keeps_exact_area() {
        // U-shape: a window across the top of both arms cuts it into two separate pieces.
        let u = [
            Vec2::new(0.0, 0.0),
            Vec2::new(3.0, 0.0),
            Vec2::new(3.0, 3.0),
            Vec2::new(2.0, 3.0),
            Vec2::new(2.0, 1.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(1.0, 3.0),
            Vec2::new(0.0, 3.0),
        ];
        let w = Aabb {
            min: Vec2::new(-1.0, 2.0),
            max: Vec2::new(4.0, 4.0),
        };
        let mut s = Default::default();
        assert_relative_eq!(area_in_window(&u, &w, &mut s), 2.0, epsilon = 1e-14);
    }
}
