//! Small plotting helpers on `plotters` for the CLI and the xtask charts: line/marker charts
//! with optional logarithmic axes ([`line_chart`]), a gridded field with a colour bar
//! ([`heatmap`], e.g. local porosity) and quantities stacked on one time axis with shaded
//! phases ([`panels_chart`], `timeseries.png`).
//!
//! Text uses the DejaVu Sans font bundled by the `dejavu` crate, registered once with
//! plotters' `ab_glyph` font backend, so no system font or fontconfig is needed. The output
//! format follows the file extension: `.png` (drawn into memory with `BitMapBackend` and
//! encoded with `image`, because plotters' own encoder would pull a second `image` version) or
//! `.svg`. Files are written atomically.

use std::io;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ballast_geom::Vec2;
use image::codecs::png::PngEncoder;
use image::{ExtendedColorType, ImageEncoder};
use plotters::coord::Shift;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use thiserror::Error;

use crate::atomic::write_atomic;
use crate::render::{format_tick, nice_ticks, viridis};

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SeriesStyle {
    /// A polyline through the points in the given order.
    #[default]
    Line,
    /// Filled circles only (measurements, scatter).
    Markers,
    /// Both a polyline and markers.
    LineAndMarkers,
}

/// One named data series of a [`ChartSpec`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Series {
    /// Legend entry; series with an empty name get no legend entry.
    pub name: String,
    /// `(x, y)` points; non-finite points, and non-positive ones on a log axis, are skipped.
    pub points: Vec<(f64, f64)>,
    /// Line, markers or both.
    pub style: SeriesStyle,
    /// Colour override (RGB); by default series take the colours of a ten-colour palette in
    /// order.
    pub color: Option<[u8; 3]>,
}

impl Series {
    /// A line series.
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series {
            name: name.into(),
            points,
            style: SeriesStyle::Line,
            color: None,
        }
    }

    /// A marker-only series.
    pub fn markers(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series {
            name: name.into(),
            points,
            style: SeriesStyle::Markers,
            color: None,
        }
    }
}

/// Which corner of the plot area holds the legend.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LegendCorner {
    /// Top left (default: free for rising curves).
    #[default]
    UpperLeft,
    /// Top right (free for falling curves).
    UpperRight,
    /// Bottom left.
    LowerLeft,
    /// Bottom right.
    LowerRight,
}

impl From<LegendCorner> for SeriesLabelPosition {
    fn from(corner: LegendCorner) -> Self {
        match corner {
            LegendCorner::UpperLeft => SeriesLabelPosition::UpperLeft,
            LegendCorner::UpperRight => SeriesLabelPosition::UpperRight,
            LegendCorner::LowerLeft => SeriesLabelPosition::LowerLeft,
            LegendCorner::LowerRight => SeriesLabelPosition::LowerRight,
        }
    }
}

/// What [`line_chart`] draws.
#[derive(Debug, Clone, PartialEq)]
pub struct ChartSpec {
    /// Caption above the plot.
    pub title: String,
    /// Horizontal axis label, with unit, e.g. "time (s)".
    pub x_label: String,
    /// Vertical axis label, with unit.
    pub y_label: String,
    /// Logarithmic horizontal axis.
    pub log_x: bool,
    /// Logarithmic vertical axis.
    pub log_y: bool,
    /// Fixed horizontal range; by default the data's range plus a small margin.
    pub x_range: Option<(f64, f64)>,
    /// Fixed vertical range; by default the data's range plus a small margin.
    pub y_range: Option<(f64, f64)>,
    /// The data.
    pub series: Vec<Series>,
    /// Image size in pixels (width, height).
    pub size_px: (u32, u32),
    /// Where the legend goes (only drawn when a series has a name).
    pub legend_at: LegendCorner,
}

impl ChartSpec {
    /// A linear-axes chart of 900 x 560 pixels with no series yet.
    pub fn new(title: impl Into<String>, x_label: impl Into<String>, y_label: impl Into<String>) -> Self {
        ChartSpec {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            log_x: false,
            log_y: false,
            x_range: None,
            y_range: None,
            series: Vec::new(),
            size_px: (900, 560),
            legend_at: LegendCorner::UpperLeft,
        }
    }
}

/// What [`heatmap`] draws: a `rows x cols` grid of values covering the world box
/// `[world_min, world_max]`.
#[derive(Debug, Clone, PartialEq)]
pub struct HeatmapSpec {
    /// Caption above the map.
    pub title: String,
    /// Colour bar label, with unit, e.g. "porosity (-)".
    pub value_label: String,
    /// Number of cell rows (along y).
    pub rows: usize,
    /// Number of cell columns (along x).
    pub cols: usize,
    /// Row-major values, `values[row * cols + col]`; row 0 is the *bottom* row (smallest y),
    /// as in world coordinates. Non-finite cells (no data) are drawn light grey.
    pub values: Vec<f64>,
    /// Lower-left corner of the gridded box (m).
    pub world_min: Vec2,
    /// Upper-right corner of the gridded box (m).
    pub world_max: Vec2,
    /// Colour range; by default the range of the finite values.
    pub value_range: Option<(f64, f64)>,
    /// Image width in pixels; the height follows from the box's aspect ratio.
    pub width_px: u32,
    /// World y of the row boundaries, `rows + 1` increasing values from `world_min.y` to
    /// `world_max.y`, for rows of unequal height (a top row cut at a surface); empty for
    /// equal rows.
    pub row_edges: Vec<f64>,
    /// Cells drawn white instead of coloured (`values` order); empty for none.
    pub masked: Vec<bool>,
    /// What a white cell means, added to the x axis caption when a cell is masked.
    pub masked_label: Option<String>,
}

/// One panel of a [`panels_chart`]: a quantity against the shared x axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// Y axis caption, with unit.
    pub y_label: String,
    /// Logarithmic y axis (non-positive points are left out).
    pub log_y: bool,
    /// The points, in x order; non-finite points are left out.
    pub points: Vec<(f64, f64)>,
}

/// A shaded stretch of the x axis across every panel, e.g. a phase of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    /// Start and end, in x units.
    pub x_range: (f64, f64),
    /// What it is, written at its top in the first panel.
    pub label: String,
    /// Fill colour (drawn light).
    pub rgb: [u8; 3],
}

/// What [`panels_chart`] draws: panels stacked on one x axis, with shaded bands.
#[derive(Debug, Clone, PartialEq)]
pub struct PanelsSpec {
    /// Caption above the panels.
    pub title: String,
    /// X axis caption, with unit (under the last panel).
    pub x_label: String,
    /// The panels, top to bottom.
    pub panels: Vec<Panel>,
    /// Shaded stretches of x.
    pub bands: Vec<Band>,
    /// Image width, px.
    pub width_px: u32,
    /// Height of each panel, px.
    pub panel_height_px: u32,
}

/// Draws `spec` to `path` (`.png` or `.svg`), atomically: every panel on the x range of all
/// points, y ranges from each panel's own points.
pub fn panels_chart(path: &Path, spec: &PanelsSpec) -> Result<(), ChartError> {
    ensure_font()?;
    if spec.panels.is_empty() {
        return Err(ChartError::NoData);
    }
    let points: Vec<Vec<(f64, f64)>> = spec
        .panels
        .iter()
        .map(|p| {
            p.points
                .iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite() && (!p.log_y || *y > 0.0))
                .collect()
        })
        .collect();
    let xs = points.iter().flatten().map(|p| p.0);
    let (low, high) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
        (lo.min(x), hi.max(x))
    });
    if low > high {
        return Err(ChartError::NoData);
    }
    let x_range = widen_if_flat((low, high), false);
    let title_px = (font_size_for(spec.width_px) * 2.2) as u32;
    let height = title_px as u64 + spec.panel_height_px as u64 * spec.panels.len() as u64;
    let height = height.min(u64::from(u32::MAX)) as u32;
    check_size(spec.width_px, height)?;
    let job = Job::Panels {
        spec,
        points,
        x_range,
        title_px,
    };
    render_to_file(path, (spec.width_px, height), &job)
}

fn draw_panels<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    spec: &PanelsSpec,
    points: &[Vec<(f64, f64)>],
    x_range: (f64, f64),
    title_px: u32,
) -> Result<(), ChartError>
where
    DB::ErrorType: 'static,
{
    let font = font_size_for(spec.width_px);
    let (title_area, body) = root.split_vertically(title_px);
    title_area
        .draw_text(
            &spec.title,
            &TextStyle::from((FONT_FAMILY, font * 1.25).into_font())
                .pos(Pos::new(HPos::Center, VPos::Center)),
            ((spec.width_px / 2) as i32, (title_px / 2) as i32),
        )
        .map_err(drawing_error)?;
    let areas = body.split_evenly((spec.panels.len(), 1));
    let last = spec.panels.len() - 1;
    let line_width = ((font / 8.0).round() as u32).max(2);
    for (k, ((panel, area), pts)) in spec.panels.iter().zip(&areas).zip(points).enumerate() {
        let y_range = if pts.is_empty() {
            if panel.log_y { (0.1, 10.0) } else { (0.0, 1.0) }
        } else {
            let (lo, hi) = pts
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                    (lo.min(p.1), hi.max(p.1))
                });
            let (lo, hi) = widen_if_flat((lo, hi), panel.log_y);
            if panel.log_y {
                (lo / 1.5, hi * 1.5)
            } else {
                let margin = 0.05 * (hi - lo);
                (lo - margin, hi + margin)
            }
        };
        let (x_axis, y_axis) = (Axis::new(x_range, false), Axis::new(y_range, panel.log_y));
        let mut chart = ChartBuilder::on(area)
            .margin_left((font * 0.8) as u32)
            .margin_right((font * 1.2) as u32)
            .margin_top((font * 0.4) as u32)
            .x_label_area_size(if k == last {
                (font * 3.2) as u32
            } else {
                (font * 0.6) as u32
            })
            .y_label_area_size((font * 5.0) as u32)
            .build_cartesian_2d(x_axis, y_axis)
            .map_err(drawing_error)?;
        for band in &spec.bands {
            let [r, g, b] = band.rgb;
            let (from, to) = (band.x_range.0.max(x_range.0), band.x_range.1.min(x_range.1));
            if to > from {
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(from, y_range.0), (to, y_range.1)],
                        RGBColor(r, g, b).mix(0.18).filled(),
                    )))
                    .map_err(drawing_error)?;
                if k == 0 {
                    chart
                        .draw_series(std::iter::once(Text::new(
                            band.label.clone(),
                            (from, y_range.1),
                            TextStyle::from((FONT_FAMILY, font * 0.8).into_font())
                                .pos(Pos::new(HPos::Left, VPos::Top)),
                        )))
                        .map_err(drawing_error)?;
                }
            }
        }
        let x_formatter = |value: &f64| {
            if k == last {
                x_axis.label(*value)
            } else {
                String::new()
            }
        };
        let y_formatter = |value: &f64| y_axis.label(*value);
        let mut mesh = chart.configure_mesh();
        mesh.y_desc(&panel.y_label)
            .x_label_formatter(&x_formatter)
            .y_label_formatter(&y_formatter)
            .label_style((FONT_FAMILY, font * 0.8))
            .axis_desc_style((FONT_FAMILY, font * 0.85))
            .x_labels(AXIS_LABELS)
            .y_labels(4)
            .max_light_lines(0)
            .bold_line_style(RGBColor(225, 225, 225));
        if k == last {
            mesh.x_desc(&spec.x_label);
        }
        mesh.draw().map_err(drawing_error)?;
        let [r, g, b] = PALETTE[k % PALETTE.len()];
        chart
            .draw_series(LineSeries::new(
                pts.iter().copied(),
                RGBColor(r, g, b).stroke_width(line_width),
            ))
            .map_err(drawing_error)?;
    }
    Ok(())
}

/// Colour of a masked cell of a heatmap.
const MASKED_CELL: RGBColor = RGBColor(255, 255, 255);

/// Errors of the chart writers.
#[derive(Debug, Error)]
pub enum ChartError {
    /// No drawable point or cell (all empty, non-finite or non-positive on a log axis).
    #[error("nothing to plot: no finite data (positive, on logarithmic axes)")]
    NoData,
    /// An explicit axis or colour range is unusable.
    #[error("invalid range ({min}, {max}) for {what}")]
    InvalidRange {
        /// Which range.
        what: &'static str,
        /// Lower end given.
        min: f64,
        /// Upper end given.
        max: f64,
    },
    /// The heatmap grid does not match its values or world box.
    #[error("invalid grid: {0}")]
    InvalidGrid(String),
    /// The image size is outside the supported range.
    #[error("invalid image size {width} x {height} px")]
    InvalidSize {
        /// Width asked for.
        width: u32,
        /// Height asked for or derived.
        height: u32,
    },
    /// The output extension is neither `png` nor `svg`.
    #[error("unsupported chart file extension {0:?}: use .png or .svg")]
    UnsupportedFormat(String),
    /// The bundled font could not be registered (should not happen).
    #[error("the bundled DejaVu font could not be registered with plotters")]
    Font,
    /// plotters reported a drawing error.
    #[error("drawing failed: {0}")]
    Drawing(String),
    /// PNG encoding failed.
    #[error("PNG encoding failed: {0}")]
    Image(#[from] image::ImageError),
    /// Writing the file failed.
    #[error("I/O error on {path}: {source}")]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: io::Error,
    },
}

/// Largest chart side in pixels.
pub const MAX_CHART_SIDE_PX: u32 = 8192;

const FONT_FAMILY: &str = "sans-serif";
const BACKGROUND: RGBColor = WHITE;
const NO_DATA_CELL: RGBColor = RGBColor(215, 215, 215);

/// Ten distinguishable colours (matplotlib "tab10"); also the study plots' colours.
pub const PALETTE: [[u8; 3]; 10] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
    [188, 189, 34],
    [23, 190, 207],
];

/// Registers DejaVu Sans as plotters' "sans-serif" font, once per process. Without it the
/// `ab_glyph` backend fails with `FontUnavailable` on the first text.
pub fn ensure_font() -> Result<(), ChartError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let registered = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, dejavu::sans::regular()).is_ok()
    });
    if registered { Ok(()) } else { Err(ChartError::Font) }
}

/// Number of labelled ticks asked for on every axis; the light grid lines subdivide them.
const AXIS_LABELS: usize = 10;

/// An axis that is either linear or logarithmic (base 10), so one drawing routine serves the
/// four combinations of `log_x` and `log_y`. It chooses its own ticks (plotters' log axis
/// labels nothing on ranges narrower than a decade, e.g. sieve sizes 22.4 to 63 mm) and
/// [`Axis::label`] formats them with the decimals the tick spacing needs.
#[derive(Debug, Clone, Copy)]
struct Axis {
    low: f64,
    high: f64,
    log: bool,
}

impl Axis {
    fn new((low, high): (f64, f64), log: bool) -> Self {
        Axis { low, high, log }
    }

    /// Ticks for at most about `max_points` labels.
    fn ticks(&self, max_points: usize) -> Vec<f64> {
        if self.log {
            log_ticks(self.low, self.high, max_points)
        } else {
            nice_ticks(self.low, self.high, max_points).0
        }
    }

    /// The label of a bold (labelled) tick.
    fn label(&self, value: f64) -> String {
        if self.log {
            log_label(value)
        } else {
            let (_, step) = nice_ticks(self.low, self.high, AXIS_LABELS);
            format_tick(value, step)
        }
    }
}

impl Ranged for Axis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        let fraction = if self.log {
            (value.ln() - self.low.ln()) / (self.high.ln() - self.low.ln())
        } else {
            (value - self.low) / (self.high - self.low)
        };
        let pixels = f64::from(limit.1 - limit.0) * fraction;
        // Far-off points (clipped by plotters anyway) must not overflow the i32 conversion.
        limit.0 + pixels.clamp(-1e7, 1e7).round() as i32
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        // No finer than the ticks [`Axis::label`] formats for, so labels never repeat.
        self.ticks(hint.max_num_points().min(AXIS_LABELS))
    }

    fn range(&self) -> Range<f64> {
        self.low..self.high
    }
}

/// Ticks on a log axis: the densest of {decades}, {1, 2, 5} x decades and {1..9} x decades
/// that gives at most `max_points` ticks; linear "nice" ticks when none gives two.
fn log_ticks(low: f64, high: f64, max_points: usize) -> Vec<f64> {
    if !(low > 0.0 && high > low && high.is_finite()) {
        return Vec::new();
    }
    let first_decade = low.log10().floor() as i32;
    let last_decade = high.log10().ceil() as i32;
    let mantissa_sets: [&[f64]; 3] = [
        &[1.0],
        &[1.0, 2.0, 5.0],
        &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0],
    ];
    let mut best: Vec<f64> = Vec::new();
    for mantissas in mantissa_sets {
        let ticks: Vec<f64> = (first_decade..=last_decade)
            .flat_map(|decade| mantissas.iter().map(move |m| m * 10f64.powi(decade)))
            .filter(|tick| *tick >= low * (1.0 - 1e-12) && *tick <= high * (1.0 + 1e-12))
            .collect();
        if ticks.len() > max_points.max(1) {
            break;
        }
        best = ticks;
    }
    if best.len() >= 2 {
        best
    } else {
        nice_ticks(low, high, max_points).0
    }
}

/// Draws `spec` as a line/marker chart to `path` (`.png` or `.svg`), atomically.
pub fn line_chart(path: &Path, spec: &ChartSpec) -> Result<(), ChartError> {
    ensure_font()?;
    let (width, height) = spec.size_px;
    check_size(width, height)?;
    let series = drawable_series(spec);
    if series.iter().all(|points| points.is_empty()) {
        return Err(ChartError::NoData);
    }
    let all_points = || series.iter().flatten();
    let x_range = axis_range(
        spec.x_range,
        all_points().map(|point| point.0),
        spec.log_x,
        "x axis",
    )?;
    let y_range = axis_range(
        spec.y_range,
        all_points().map(|point| point.1),
        spec.log_y,
        "y axis",
    )?;
    let job = Job::Line {
        spec,
        series: &series,
        ranges: (x_range, y_range),
    };
    render_to_file(path, (width, height), &job)
}

/// Draws `spec` as a colour map with axes in metres and a colour bar to `path` (`.png` or
/// `.svg`), atomically. The plot area keeps the world box's aspect ratio.
pub fn heatmap(path: &Path, spec: &HeatmapSpec) -> Result<(), ChartError> {
    ensure_font()?;
    let size = spec.world_max - spec.world_min;
    if spec.rows == 0 || spec.cols == 0 || spec.values.len() != spec.rows * spec.cols {
        return Err(ChartError::InvalidGrid(format!(
            "{} values for {} rows x {} cols",
            spec.values.len(),
            spec.rows,
            spec.cols
        )));
    }
    if !(size.is_finite() && size.x > 0.0 && size.y > 0.0) {
        return Err(ChartError::InvalidGrid(format!(
            "world box {:?} .. {:?} must be finite with positive extent",
            spec.world_min, spec.world_max
        )));
    }
    if !spec.masked.is_empty() && spec.masked.len() != spec.values.len() {
        return Err(ChartError::InvalidGrid(format!(
            "{} masked flags for {} values",
            spec.masked.len(),
            spec.values.len()
        )));
    }
    if !spec.row_edges.is_empty() {
        let edges = &spec.row_edges;
        let tolerance = 1e-9 * size.y;
        if edges.len() != spec.rows + 1
            || edges
                .windows(2)
                .any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
            || (edges[0] - spec.world_min.y).abs() > tolerance
            || (edges[spec.rows] - spec.world_max.y).abs() > tolerance
        {
            return Err(ChartError::InvalidGrid(format!(
                "{} row edges for {} rows must rise from {} to {}",
                edges.len(),
                spec.rows,
                spec.world_min.y,
                spec.world_max.y
            )));
        }
    }
    let value_range = match spec.value_range {
        Some(range) => checked_range(range, "colour range")?,
        None => {
            let finite = spec.values.iter().copied().filter(|value| value.is_finite());
            let (low, high) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            });
            if low > high {
                return Err(ChartError::NoData);
            }
            widen_if_flat((low, high), false)
        }
    };
    let layout = HeatmapLayout::new(spec.width_px, size.y / size.x);
    check_size(layout.width, layout.height)?;
    let job = Job::Heatmap {
        spec,
        value_range,
        layout: &layout,
    };
    render_to_file(path, (layout.width, layout.height), &job)
}

fn check_size(width: u32, height: u32) -> Result<(), ChartError> {
    let ok = |side: u32| (64..=MAX_CHART_SIDE_PX).contains(&side);
    if ok(width) && ok(height) {
        Ok(())
    } else {
        Err(ChartError::InvalidSize { width, height })
    }
}

fn checked_range(range: (f64, f64), what: &'static str) -> Result<(f64, f64), ChartError> {
    if range.0.is_finite() && range.1.is_finite() && range.0 < range.1 {
        Ok(range)
    } else {
        Err(ChartError::InvalidRange {
            what,
            min: range.0,
            max: range.1,
        })
    }
}

/// Each series' points that can be drawn on the chosen axes.
fn drawable_series(spec: &ChartSpec) -> Vec<Vec<(f64, f64)>> {
    let keep = |value: f64, log: bool| value.is_finite() && (!log || value > 0.0);
    spec.series
        .iter()
        .map(|series| {
            series
                .points
                .iter()
                .copied()
                .filter(|&(x, y)| keep(x, spec.log_x) && keep(y, spec.log_y))
                .collect()
        })
        .collect()
}

/// The explicit range if given (checked), else the data range with a 4 % margin (a factor of
/// 10^0.04 per side on a log axis) so points do not sit on the frame.
fn axis_range(
    explicit: Option<(f64, f64)>,
    values: impl Iterator<Item = f64>,
    log: bool,
    what: &'static str,
) -> Result<(f64, f64), ChartError> {
    if let Some(range) = explicit {
        let range = checked_range(range, what)?;
        if log && range.0 <= 0.0 {
            return Err(ChartError::InvalidRange {
                what,
                min: range.0,
                max: range.1,
            });
        }
        return Ok(range);
    }
    let (low, high) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if low > high {
        return Err(ChartError::NoData);
    }
    let (low, high) = widen_if_flat((low, high), log);
    Ok(if log {
        let factor = (high / low).powf(0.04);
        (low / factor, high * factor)
    } else {
        let margin = 0.04 * (high - low);
        (low - margin, high + margin)
    })
}

/// Gives a zero-width range some extent: a factor 2 each way on a log axis, else ±10 % of the
/// value (±1 around zero).
fn widen_if_flat((low, high): (f64, f64), log: bool) -> (f64, f64) {
    if high > low {
        return (low, high);
    }
    if log {
        (low / 2.0, high * 2.0)
    } else {
        let pad = if low == 0.0 { 1.0 } else { 0.1 * low.abs() };
        (low - pad, high + pad)
    }
}

/// Tick label for a log axis: three significant digits, plain between 0.001 and 10^4.
fn log_label(value: f64) -> String {
    let rounded: f64 = format!("{value:.2e}").parse().unwrap_or(value);
    if (1e-3..1e4).contains(&rounded.abs()) {
        format!("{rounded}")
    } else {
        let text = format!("{rounded:e}");
        text.replace(".0e", "e")
    }
}

/// Maps a plotters drawing error (generic over the backend) to [`ChartError`].
fn drawing_error<E: std::error::Error + Send + Sync>(error: DrawingAreaErrorKind<E>) -> ChartError {
    ChartError::Drawing(error.to_string())
}

/// One chart to draw, on whichever backend the file extension selects.
enum Job<'a> {
    Line {
        spec: &'a ChartSpec,
        series: &'a [Vec<(f64, f64)>],
        ranges: ((f64, f64), (f64, f64)),
    },
    Heatmap {
        spec: &'a HeatmapSpec,
        value_range: (f64, f64),
        layout: &'a HeatmapLayout,
    },
    Panels {
        spec: &'a PanelsSpec,
        points: Vec<Vec<(f64, f64)>>,
        x_range: (f64, f64),
        title_px: u32,
    },
}

impl Job<'_> {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), ChartError>
    where
        DB::ErrorType: 'static,
    {
        match self {
            Job::Line { spec, series, ranges } => {
                draw_line_chart(root, spec, series, *ranges, spec.size_px.0)
            }
            Job::Heatmap {
                spec,
                value_range,
                layout,
            } => draw_heatmap(root, spec, *value_range, layout),
            Job::Panels {
                spec,
                points,
                x_range,
                title_px,
            } => draw_panels(root, spec, points, *x_range, *title_px),
        }
    }
}

/// Draws `job` on a PNG or SVG backend depending on the extension of `path`, then writes the
/// result atomically.
fn render_to_file(path: &Path, (width, height): (u32, u32), job: &Job<'_>) -> Result<(), ChartError> {
    let extension = path
        .extension()
        .and_then(|extension| extension.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    let bytes = match extension.as_str() {
        "png" => {
            let mut rgb = vec![0u8; width as usize * height as usize * 3];
            {
                let backend = BitMapBackend::with_buffer(&mut rgb, (width, height));
                let root = backend.into_drawing_area();
                root.fill(&BACKGROUND).map_err(drawing_error)?;
                job.draw(root.clone())?;
                root.present().map_err(drawing_error)?;
            }
            let mut encoded = Vec::new();
            PngEncoder::new(&mut encoded).write_image(&rgb, width, height, ExtendedColorType::Rgb8)?;
            encoded
        }
        "svg" => {
            let mut svg = String::new();
            {
                let backend = SVGBackend::with_string(&mut svg, (width, height));
                let root = backend.into_drawing_area();
                root.fill(&BACKGROUND).map_err(drawing_error)?;
                job.draw(root.clone())?;
                root.present().map_err(drawing_error)?;
            }
            svg.into_bytes()
        }
        other => return Err(ChartError::UnsupportedFormat(other.to_string())),
    };
    write_atomic(path, &bytes).map_err(|source| ChartError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn font_size_for(width: u32) -> f64 {
    (f64::from(width) / 45.0).clamp(12.0, 28.0)
}

fn draw_line_chart<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    spec: &ChartSpec,
    series: &[Vec<(f64, f64)>],
    (x_range, y_range): ((f64, f64), (f64, f64)),
    width: u32,
) -> Result<(), ChartError>
where
    DB::ErrorType: 'static,
{
    let font = font_size_for(width);
    let mut chart = ChartBuilder::on(&root)
        .caption(&spec.title, (FONT_FAMILY, font * 1.25))
        .margin((font * 0.8) as u32)
        .x_label_area_size((font * 3.2) as u32)
        .y_label_area_size((font * 4.4) as u32)
        .build_cartesian_2d(Axis::new(x_range, spec.log_x), Axis::new(y_range, spec.log_y))
        .map_err(drawing_error)?;
    let (x_axis, y_axis) = (Axis::new(x_range, spec.log_x), Axis::new(y_range, spec.log_y));
    let x_formatter = |value: &f64| x_axis.label(*value);
    let y_formatter = |value: &f64| y_axis.label(*value);
    chart
        .configure_mesh()
        .x_desc(&spec.x_label)
        .y_desc(&spec.y_label)
        .x_label_formatter(&x_formatter)
        .y_label_formatter(&y_formatter)
        .label_style((FONT_FAMILY, font * 0.85))
        .axis_desc_style((FONT_FAMILY, font))
        .x_labels(AXIS_LABELS)
        .y_labels(AXIS_LABELS)
        .max_light_lines(4)
        .light_line_style(RGBColor(240, 240, 240))
        .bold_line_style(RGBColor(205, 205, 205))
        .draw()
        .map_err(drawing_error)?;

    let line_width = ((font / 8.0).round() as u32).max(2);
    let marker_radius = ((font / 4.0).round() as i32).max(3);
    let mut any_legend = false;
    for (index, (description, points)) in spec.series.iter().zip(series).enumerate() {
        let [r, g, b] = description.color.unwrap_or(PALETTE[index % PALETTE.len()]);
        let color = RGBColor(r, g, b);
        let line_style = color.stroke_width(line_width);
        let draws_line = description.style != SeriesStyle::Markers;
        let draws_markers = description.style != SeriesStyle::Line;
        if draws_line {
            let annotation = chart
                .draw_series(LineSeries::new(points.iter().copied(), line_style))
                .map_err(drawing_error)?;
            if !description.name.is_empty() {
                any_legend = true;
                annotation
                    .label(&description.name)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], line_style));
            }
        }
        if draws_markers {
            let annotation = chart
                .draw_series(
                    points
                        .iter()
                        .map(|point| Circle::new(*point, marker_radius, color.filled())),
                )
                .map_err(drawing_error)?;
            if !description.name.is_empty() && !draws_line {
                any_legend = true;
                annotation
                    .label(&description.name)
                    .legend(move |(x, y)| Circle::new((x + 11, y), marker_radius, color.filled()));
            }
        }
    }
    if any_legend {
        chart
            .configure_series_labels()
            .label_font((FONT_FAMILY, font * 0.85))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(120, 120, 120))
            .position(spec.legend_at.into())
            .draw()
            .map_err(drawing_error)?;
    }
    Ok(())
}

/// Pixel layout of a heatmap: a title band, the map with its axes, and a colour bar panel on
/// the right. The map's plot area is sized so one metre is as many pixels along x as along y.
struct HeatmapLayout {
    width: u32,
    height: u32,
    font: f64,
    title_px: u32,
    margin_px: u32,
    x_label_px: u32,
    y_label_px: u32,
    bar_panel_px: u32,
}

impl HeatmapLayout {
    fn new(width: u32, aspect: f64) -> Self {
        let font = font_size_for(width);
        let title_px = (font * 2.2) as u32;
        let margin_px = (font * 0.8) as u32;
        let x_label_px = (font * 3.2) as u32;
        let y_label_px = (font * 4.6) as u32;
        let bar_panel_px = (font * 7.5) as u32;
        let plot_width = i64::from(width) - i64::from(y_label_px + bar_panel_px + 2 * margin_px);
        let plot_height = (plot_width.max(1) as f64 * aspect).round();
        let height =
            (plot_height + f64::from(title_px + x_label_px + 2 * margin_px)).min(f64::from(u32::MAX)) as u32;
        HeatmapLayout {
            width,
            height: if plot_width > 0 { height } else { 0 },
            font,
            title_px,
            margin_px,
            x_label_px,
            y_label_px,
            bar_panel_px,
        }
    }
}

fn draw_heatmap<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    spec: &HeatmapSpec,
    value_range: (f64, f64),
    layout: &HeatmapLayout,
) -> Result<(), ChartError>
where
    DB::ErrorType: 'static,
{
    let font = layout.font;
    let (title_area, body) = root.split_vertically(layout.title_px);
    title_area
        .draw_text(
            &spec.title,
            &TextStyle::from((FONT_FAMILY, font * 1.25).into_font())
                .pos(Pos::new(HPos::Center, VPos::Center)),
            ((layout.width / 2) as i32, (layout.title_px / 2) as i32),
        )
        .map_err(drawing_error)?;
    let (map_area, bar_area) = body.split_horizontally(layout.width - layout.bar_panel_px);

    let (x0, y0, x1, y1) = (
        spec.world_min.x,
        spec.world_min.y,
        spec.world_max.x,
        spec.world_max.y,
    );
    let mut chart = ChartBuilder::on(&map_area)
        .margin(layout.margin_px)
        .x_label_area_size(layout.x_label_px)
        .y_label_area_size(layout.y_label_px)
        .build_cartesian_2d(Axis::new((x0, x1), false), Axis::new((y0, y1), false))
        .map_err(drawing_error)?;
    let (x_axis, y_axis) = (Axis::new((x0, x1), false), Axis::new((y0, y1), false));
    let x_formatter = |value: &f64| x_axis.label(*value);
    let y_formatter = |value: &f64| y_axis.label(*value);
    let x_desc = match &spec.masked_label {
        Some(label) if spec.masked.iter().any(|m| *m) => format!("x (m); white: {label}"),
        _ => "x (m)".to_owned(),
    };
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(x_desc)
        .y_desc("y (m)")
        .x_label_formatter(&x_formatter)
        .y_label_formatter(&y_formatter)
        .label_style((FONT_FAMILY, font * 0.85))
        .axis_desc_style((FONT_FAMILY, font))
        .draw()
        .map_err(drawing_error)?;
    let cell_width = (x1 - x0) / spec.cols as f64;
    let cell_height = (y1 - y0) / spec.rows as f64;
    let row_bottom = |row: usize| {
        if spec.row_edges.is_empty() {
            y0 + row as f64 * cell_height
        } else {
            spec.row_edges[row]
        }
    };
    let span = value_range.1 - value_range.0;
    let cells = spec.values.iter().enumerate().map(|(index, value)| {
        let (row, col) = (index / spec.cols, index % spec.cols);
        let left = x0 + col as f64 * cell_width;
        let color = if spec.masked.get(index).copied().unwrap_or(false) {
            MASKED_CELL
        } else if value.is_finite() {
            let [r, g, b] = viridis(((value - value_range.0) / span).clamp(0.0, 1.0));
            RGBColor(r, g, b)
        } else {
            NO_DATA_CELL
        };
        Rectangle::new(
            [(left, row_bottom(row)), (left + cell_width, row_bottom(row + 1))],
            color.filled(),
        )
    });
    chart.draw_series(cells).map_err(drawing_error)?;

    // Colour bar: a narrow chart whose y axis is the value, filled with thin viridis slabs.
    let bar_top = layout.margin_px;
    let bar_bottom = layout.x_label_px + layout.margin_px;
    let mut bar = ChartBuilder::on(&bar_area)
        .margin_top(bar_top)
        .margin_bottom(bar_bottom)
        .margin_left((font * 0.6) as u32)
        .margin_right((font * 0.4) as u32)
        .right_y_label_area_size((font * 4.8) as u32)
        .build_cartesian_2d(Axis::new((0.0, 1.0), false), Axis::new(value_range, false))
        .map_err(drawing_error)?;
    let bar_axis = Axis::new(value_range, false);
    let bar_formatter = |value: &f64| bar_axis.label(*value);
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(&spec.value_label)
        .y_labels(AXIS_LABELS)
        .y_label_formatter(&bar_formatter)
        .label_style((FONT_FAMILY, font * 0.85))
        .axis_desc_style((FONT_FAMILY, font))
        .draw()
        .map_err(drawing_error)?;
    const SLABS: usize = 256;
    let slab_height = span / SLABS as f64;
    bar.draw_series((0..SLABS).map(|slab| {
        let low = value_range.0 + slab as f64 * slab_height;
        let [r, g, b] = viridis((slab as f64 + 0.5) / SLABS as f64);
        Rectangle::new([(0.0, low), (1.0, low + slab_height)], RGBColor(r, g, b).filled())
    }))
    .map_err(drawing_error)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_ticks_cover_narrow_and_wide_ranges() {
        // Less than a decade: 1..9 mantissas.
        assert_eq!(log_ticks(22.4, 63.0, 10), vec![30.0, 40.0, 50.0, 60.0]);
        // Six decades with ten labels: decades only.
        assert_eq!(log_ticks(1e-6, 1.0, 10).len(), 7);
        // Two decades: 1, 2, 5.
        assert_eq!(
            log_ticks(1.0, 100.0, 10),
            vec![1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0]
        );
        // Very narrow: falls back to linear nice ticks.
        let narrow = log_ticks(41.0, 44.0, 10);
        assert!(narrow.len() >= 2 && narrow.iter().all(|t| (41.0..=44.0).contains(t)));
        assert!(log_ticks(-1.0, 10.0, 10).is_empty());
    }

    #[test]
    fn axis_maps_ends_to_limits() {
        let linear = Axis::new((2.0, 4.0), false);
        assert_eq!(linear.map(&3.0, (0, 100)), 50);
        assert_eq!(linear.map(&2.0, (400, 0)), 400);
        let log = Axis::new((1.0, 100.0), true);
        assert_eq!(log.map(&10.0, (0, 100)), 50);
        assert_eq!(log.map(&100.0, (0, 100)), 100);
    }

    #[test]
    fn labels_of_the_ticks_do_not_repeat() {
        // A bed 0.52 m high asked for 11 ticks by plotters' mesh: 0.05 apart, but labels
        // formatted for the 0.1 step of 10 labels read 0.1, 0.1, 0.2, 0.2 without the cap.
        for (low, high) in [(0.0, 0.52), (0.0, 0.3), (0.0, 0.37), (-0.02, 0.41), (0.0, 1.6)] {
            for hint in [11usize, 20] {
                let axis = Axis::new((low, high), false);
                let labels: Vec<String> = axis.key_points(hint).iter().map(|v| axis.label(*v)).collect();
                let mut unique = labels.clone();
                unique.dedup();
                assert_eq!(unique, labels, "{low} .. {high}, {hint} ticks");
            }
        }
    }

    #[test]
    fn log_labels_are_short() {
        assert_eq!(log_label(0.001), "0.001");
        assert_eq!(log_label(100.0), "100");
        assert_eq!(log_label(1e-5), "1e-5");
        assert_eq!(log_label(2.0000001e6), "2e6");
    }

    #[test]
    fn automatic_ranges_have_margins_and_handle_flat_data() {
        let (low, high) = axis_range(None, [1.0, 3.0].into_iter(), false, "x").expect("range");
        assert!(low < 1.0 && high > 3.0);
        let (low, high) = axis_range(None, [2.0, 2.0].into_iter(), false, "x").expect("range");
        assert!(low < 2.0 && high > 2.0);
        let (low, high) = axis_range(None, [1e-3, 1e2].into_iter(), true, "x").expect("range");
        assert!(low < 1e-3 && low > 0.0 && high > 1e2);
        assert!(matches!(
            axis_range(None, std::iter::empty(), false, "x"),
            Err(ChartError::NoData)
        ));
        assert!(matches!(
            axis_range(Some((0.0, 1.0)), std::iter::empty(), true, "x"),
            Err(ChartError::InvalidRange { .. })
        ));
    }
}
