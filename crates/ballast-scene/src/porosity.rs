//! Global and local porosity from exact polygon/window clipping.
//!
//! Definitions (2D, so "porosity" is the void area fraction):
//! - global: `n = 1 - A_s / A_R` over the measured region `R`, moving with the box: the box
//!   width cut into columns about one mean stone wide, each from the floor up to one mean stone
//!   size below the highest stone top in that column ([`crate::measure::column_tops`]), so a
//!   sloped or heaped surface and its roughness are not counted as pores. `A_s` is the stone area
//!   inside `R`, clipped exactly.
//! - local: the same on a grid of square windows of side `w` (default a few mean stone sizes)
//!   covering `R`; windows reaching above the surface are reported for the part below it.
//!
//! Stones are clipped with Sutherland-Hodgman against each window ([`ballast_geom::clip`]),
//! exact for any simple polygon since the windows are convex.

use ballast_geom::clip::area_in_window;
use ballast_geom::{Aabb, Vec2};

/// Local porosity on a grid.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalPorosity {
    /// Window side, m.
    pub window: f64,
    /// Rows (from the floor up) and columns.
    pub rows: usize,
    /// Columns (from the left wall).
    pub cols: usize,
    /// Lower-left corner of the grid, m.
    pub origin: Vec2,
    /// Height of the region (top of the last row is clipped to it), m.
    pub height: f64,
    /// Porosity per window, row-major from the bottom row.
    pub values: Vec<f64>,
}

/// Porosity `1 - A_s / A_R` of the region made of the disjoint boxes `region`, for stones given
/// as world vertex lists.
pub fn porosity_in(region: &[Aabb], stones: &[Vec<Vec2>]) -> f64 {
    let area: f64 = region.iter().map(|r| r.size().x * r.size().y).sum();
    if area <= 0.0 {
        return f64::NAN;
    }
    let mut scratch = Default::default();
    let mut solid = 0.0;
    for v in stones {
        let b = Aabb::from_points(v);
        for r in region.iter().filter(|r| b.overlaps(r)) {
            solid += area_in_window(v, r, &mut scratch);
        }
    }
    1.0 - solid / area
}

/// Local porosity of `region` on windows of side `window`.
pub fn local_porosity(region: &Aabb, window: f64, stones: &[Vec<Vec2>]) -> LocalPorosity {
    let size = region.size();
    let cols = ((size.x / window).round() as usize).max(1);
    let rows = ((size.y / window).ceil() as usize).max(1);
    let wx = size.x / cols as f64;
    let mut solid = vec![0.0; rows * cols];
    let mut scratch = Default::default();
    let boxes: Vec<Aabb> = stones.iter().map(|v| Aabb::from_points(v)).collect();
    for (v, b) in stones.iter().zip(&boxes) {
        // Only the windows the stone's box touches.
        let c0 = (((b.min.x - region.min.x) / wx).floor().max(0.0) as usize).min(cols);
        let c1 = (((b.max.x - region.min.x) / wx).floor().max(-1.0) + 1.0).min(cols as f64) as usize;
        let r0 = (((b.min.y - region.min.y) / window).floor().max(0.0) as usize).min(rows);
        let r1 = (((b.max.y - region.min.y) / window).floor().max(-1.0) + 1.0).min(rows as f64) as usize;
        for r in r0..r1 {
            for c in c0..c1 {
                let w = window_box(region, r, c, wx, window);
                solid[r * cols + c] += area_in_window(v, &w, &mut scratch);
            }
        }
    }
    let values = (0..rows * cols)
        .map(|i| {
            let w = window_box(region, i / cols, i % cols, wx, window);
            let a = w.size().x * w.size().y;
            if a > 0.0 { 1.0 - solid[i] / a } else { f64::NAN }
        })
        .collect();
    LocalPorosity {
        window,
        rows,
        cols,
        origin: region.min,
        height: size.y,
        values,
    }
}

fn window_box(region: &Aabb, row: usize, col: usize, wx: f64, wy: f64) -> Aabb {
    let min = region.min + Vec2::new(col as f64 * wx, row as f64 * wy);
    let max = Vec2::new((min.x + wx).min(region.max.x), (min.y + wy).min(region.max.y));
    Aabb { min, max }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x: f64, y: f64, s: f64) -> Vec<Vec2> {
        vec![
            Vec2::new(x, y),
            Vec2::new(x + s, y),
            Vec2::new(x + s, y + s),
            Vec2::new(x, y + s),
        ]
    }

    #[test]
    fn porosity_of_a_known_packing() {
        // Four unit squares in a 4 x 2 region: half full.
        let stones = vec![
            square(0.0, 0.0, 1.0),
            square(2.0, 0.0, 1.0),
            square(1.0, 1.0, 1.0),
            square(3.0, 1.0, 1.0),
        ];
        let region = Aabb {
            min: Vec2::ZERO,
            max: Vec2::new(4.0, 2.0),
        };
        assert!((porosity_in(&[region], &stones) - 0.5).abs() < 1e-14);
        // The same region as two columns.
        let halves = [
            Aabb {
                min: Vec2::ZERO,
                max: Vec2::new(2.0, 2.0),
            },
            Aabb {
                min: Vec2::new(2.0, 0.0),
                max: Vec2::new(4.0, 2.0),
            },
        ];
        assert!((porosity_in(&halves, &stones) - 0.5).abs() < 1e-14);
        let local = local_porosity(&region, 1.0, &stones);
        assert_eq!((local.rows, local.cols), (2, 4));
        assert_eq!(local.values, vec![0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0, 0.0]);
        // A stone straddling windows is split exactly.
        let local = local_porosity(&region, 2.0, &[square(1.5, 0.5, 1.0)]);
        assert_eq!(local.values, vec![0.875, 0.875]);
    }
}
