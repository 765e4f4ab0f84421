//! `porosity_local.csv` and `porosity_local.png` from one list of windows, so that the picture
//! shows what the file holds (issue 14, point 9): each row at the height of its windows (the
//! top row is cut at the bed surface), a colour scale reaching the largest porosity, the
//! windows' real size in the title, and windows mostly above the free surface marked as
//! outside the bed rather than coloured (docs/porosity.md).

use crate::chart::{self, ChartError, HeatmapSpec};
use crate::porosity::LocalPorosity;
use crate::rows::PorosityRow;
use ballast_geom::{Aabb, Vec2};
use std::path::Path;

/// A window is outside the bed when more than this share of its area lies above the free
/// surface.
pub const OUTSIDE_BED_AREA_SHARE: f64 = 0.5;

/// One column of the free surface: `[x_min, x_max]` and the height `top` of its highest stone
/// top, all in world coordinates, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceColumn {
    /// Left edge, m.
    pub x_min: f64,
    /// Right edge, m.
    pub x_max: f64,
    /// World y of the surface in this column, m.
    pub top: f64,
}

/// The surface columns of [`crate::measure::column_tops`]: `tops` heights above the floor at
/// `floor_y`, the columns cutting `[x0, x0 + width]` evenly.
pub fn surface_columns(tops: &[f64], x0: f64, width: f64, floor_y: f64) -> Vec<SurfaceColumn> {
    let w = width / tops.len().max(1) as f64;
    tops.iter()
        .enumerate()
        .map(|(k, t)| SurfaceColumn {
            x_min: x0 + k as f64 * w,
            x_max: x0 + (k + 1) as f64 * w,
            top: floor_y + t,
        })
        .collect()
}

/// Share of `window`'s area above the free surface `surface` (outside every column counts as
/// above).
pub fn share_above_surface(window: &Aabb, surface: &[SurfaceColumn]) -> f64 {
    let size = window.size();
    let area = size.x * size.y;
    if area <= 0.0 {
        return 1.0;
    }
    let mut below = 0.0;
    for c in surface {
        let overlap = window.max.x.min(c.x_max) - window.min.x.max(c.x_min);
        if overlap > 0.0 {
            below += overlap * (c.top.min(window.max.y) - window.min.y).max(0.0);
        }
    }
    (1.0 - below / area).clamp(0.0, 1.0)
}

/// The rows of `porosity_local.csv`: the windows of `local` over `region`, each marked in the
/// bed or not by [`share_above_surface`].
pub fn porosity_rows(region: &Aabb, local: &LocalPorosity, surface: &[SurfaceColumn]) -> Vec<PorosityRow> {
    let wx = region.size().x / local.cols as f64;
    let mut rows = Vec::with_capacity(local.rows * local.cols);
    for r in 0..local.rows {
        for c in 0..local.cols {
            let min = Vec2::new(
                region.min.x + c as f64 * wx,
                region.min.y + r as f64 * local.window,
            );
            let max = Vec2::new(min.x + wx, (min.y + local.window).min(region.max.y));
            let window = Aabb { min, max };
            rows.push(PorosityRow {
                row: r,
                col: c,
                x_min: min.x,
                y_min: min.y,
                x_max: max.x,
                y_max: max.y,
                porosity: local.values[r * local.cols + c],
                in_bed: share_above_surface(&window, surface) <= OUTSIDE_BED_AREA_SHARE,
            });
        }
    }
    rows
}

/// Top of the colour scale: the largest porosity of a window in the bed, rounded up to 0.05,
/// and at least 0.5 (so that beds of one run compare on most scenes).
pub fn colour_top(rows: &[PorosityRow]) -> f64 {
    let highest = rows
        .iter()
        .filter(|r| r.in_bed && r.porosity.is_finite())
        .map(|r| r.porosity)
        .fold(0.0, f64::max);
    ((highest * 20.0 - 1e-9).ceil() / 20.0).max(0.5)
}

/// The picture of `rows` (the rows of `porosity_local.csv`, row-major from the floor up) at
/// time `t`: cells at the windows' own heights, windows outside the bed masked.
pub fn porosity_spec(rows: &[PorosityRow], t: f64) -> Result<HeatmapSpec, ChartError> {
    let cols = rows.iter().map(|r| r.col + 1).max().unwrap_or(0);
    let grid_rows = rows.iter().map(|r| r.row + 1).max().unwrap_or(0);
    if cols == 0 || rows.len() != cols * grid_rows {
        return Err(ChartError::InvalidGrid(format!(
            "{} windows are not a full grid",
            rows.len()
        )));
    }
    let first = rows[0];
    let mut row_edges: Vec<f64> = rows.iter().step_by(cols).map(|r| r.y_min).collect();
    row_edges.push(rows[rows.len() - 1].y_max);
    let world_min = Vec2::new(first.x_min, first.y_min);
    let world_max = Vec2::new(rows[cols - 1].x_max, rows[rows.len() - 1].y_max);
    let window_mm = |a: f64, b: f64| format!("{:.0}", (b - a) * 1e3);
    Ok(HeatmapSpec {
        title: format!(
            "local porosity, windows of {} x {} mm, t = {:.3} s",
            window_mm(first.x_min, first.x_max),
            window_mm(first.y_min, first.y_max),
            t
        ),
        value_label: "porosity".into(),
        rows: grid_rows,
        cols,
        values: rows.iter().map(|r| r.porosity).collect(),
        world_min,
        world_max,
        value_range: Some((0.0, colour_top(rows))),
        width_px: 800,
        row_edges,
        masked: rows.iter().map(|r| !r.in_bed).collect(),
        masked_label: Some("outside the bed".into()),
    })
}

/// Writes `porosity_local.png` at `path` from the rows of `porosity_local.csv`.
pub fn write_porosity_map(path: &Path, rows: &[PorosityRow], t: f64) -> Result<(), ChartError> {
    chart::heatmap(path, &porosity_spec(rows, t)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn aabb(x0: f64, y0: f64, x1: f64, y1: f64) -> Aabb {
        Aabb {
            min: Vec2::new(x0, y0),
            max: Vec2::new(x1, y1),
        }
    }

    #[test]
    fn windows_mostly_above_the_surface_are_outside() {
        let surface = surface_columns(&[0.3, 0.1], 0.0, 1.0, 0.0);
        // Under the high column: in the bed.
        assert_eq!(share_above_surface(&aabb(0.0, 0.0, 0.5, 0.2), &surface), 0.0);
        // Over the low column, from 0 to 0.4: three quarters above.
        assert!((share_above_surface(&aabb(0.5, 0.0, 1.0, 0.4), &surface) - 0.75).abs() < 1e-12);
        // Straddling both columns, 0.2 to 0.4: (0.5 * 0.1) below of 0.2.
        assert!((share_above_surface(&aabb(0.0, 0.2, 1.0, 0.4), &surface) - 0.75).abs() < 1e-12);
    }

    #[test]
    fn colour_scale_reaches_the_largest_porosity() {
        let row = |porosity, in_bed| PorosityRow {
            row: 0,
            col: 0,
            x_min: 0.0,
            y_min: 0.0,
            x_max: 1.0,
            y_max: 1.0,
            porosity,
            in_bed,
        };
        assert_eq!(colour_top(&[row(0.2, true)]), 0.5);
        assert_eq!(colour_top(&[row(0.849, true), row(0.99, false)]), 0.85);
    }
}
