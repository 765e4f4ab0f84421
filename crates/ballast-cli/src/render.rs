//! Pictures of the granular assembly: coloured frames, force-chain pictures and animated GIFs.
//!
//! The module takes plain data ([`DrawnBody`], [`DrawnContact`]) so it does not depend on the
//! simulator's internals. Drawing is done with `tiny-skia` (anti-aliased paths); text is
//! rasterised with `ab_glyph` from the DejaVu Sans font bundled by the `dejavu` crate, so no
//! system font is needed. Every file is written through [`crate::atomic`].
//!
//! Geometry: the world has y up, the image has y down. A [`FrameView`] maps the world box
//! `[world_min, world_max]` to a `width_px` wide strip of pixels with one scale for both axes
//! (aspect preserved); the strip's height follows from the box's aspect ratio. The picture adds
//! a header band above the world strip (time stamp) and, for [`render_frame`], a footer band
//! below it (colour bar), so the image is `width_px` wide and taller than the world strip.

use std::io;
use std::path::{Path, PathBuf};

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};
use ballast_geom::Vec2;
use image::codecs::gif::{GifEncoder, Repeat};
use image::codecs::png::PngEncoder;
use image::{Delay, ExtendedColorType, ImageEncoder, RgbaImage};
use thiserror::Error;
use tiny_skia::{FillRule, LineCap, LineJoin, Paint, PathBuilder, Pixmap, Rect, Stroke, Transform};

use crate::atomic::write_atomic;
use rayon::prelude::*;

/// One stone as drawn: world vertices (m) and the scalar it is coloured by.
#[derive(Debug, Clone, PartialEq)]
pub struct DrawnBody {
    /// Vertices in world coordinates (m), in order around the outline (either orientation).
    /// Two vertices draw a thick segment (a wall given as a line); fewer is an error.
    pub vertices: Vec<Vec2>,
    /// The scalar the body is coloured by (unit given by [`ColorBy`]); ignored for fixed bodies.
    /// A non-finite value is drawn in a neutral "no data" colour.
    pub value: f64,
    /// Bodies that are not free (walls, floor, fixed and driven bodies) are drawn grey and
    /// have no value.
    pub fixed: bool,
    /// Of those, the driven ones (a vibrating box, a body or sleeper on a prescribed motion)
    /// are drawn in [`DRIVEN_BODY_RGB`] instead of grey.
    pub driven: bool,
}

/// One contact for the force-chain picture: the two bodies' centroids and the force magnitude (N).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrawnContact {
    /// Centroid of the first body (m).
    pub from: Vec2,
    /// Centroid of the second body (m).
    pub to: Vec2,
    /// Magnitude of the contact force (N); non-positive or non-finite forces are not drawn.
    pub force: f64,
}

/// Which world box is drawn and how large: the world box `[world_min, world_max]` maps onto a
/// strip `width_px` wide whose height follows from the aspect ratio.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameView {
    /// Lower-left corner of the drawn world box (m).
    pub world_min: Vec2,
    /// Upper-right corner of the drawn world box (m).
    pub world_max: Vec2,
    /// Width of the world strip, and of the whole image, in pixels.
    pub width_px: u32,
}

/// The quantity stones are coloured by; it sets the colour bar's label.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColorBy {
    /// Speed of the body's centroid, m/s.
    Velocity,
    /// Magnitude of the resultant contact force on the body, N.
    Force,
}

impl ColorBy {
    /// The colour bar label, quantity and unit.
    pub fn label(self) -> &'static str {
        match self {
            ColorBy::Velocity => "speed (m/s)",
            ColorBy::Force => "contact force (N)",
        }
    }
}

/// Errors of the picture writers.
#[derive(Debug, Error)]
pub enum RenderError {
    /// The view's world box or pixel size cannot be drawn.
    #[error("invalid view: {0}")]
    InvalidView(String),
    /// The colour range is not a finite, ordered pair.
    #[error("invalid value range ({min}, {max}): need finite min <= max")]
    InvalidValueRange {
        /// Lower end given.
        min: f64,
        /// Upper end given.
        max: f64,
    },
    /// A body has a NaN or infinite vertex coordinate (usually a diverged simulation).
    #[error("body {body} has a non-finite vertex coordinate")]
    NonFiniteVertex {
        /// Index of the body in the input slice.
        body: usize,
    },
    /// A body has fewer than two vertices.
    #[error("body {body} has {vertices} vertices; at least 2 are needed to draw it")]
    DegenerateBody {
        /// Index of the body in the input slice.
        body: usize,
        /// Number of vertices it has.
        vertices: usize,
    },
    /// The bundled font could not be parsed (should not happen).
    #[error("the bundled DejaVu font could not be loaded")]
    Font,
    /// An animation was requested with no frames.
    #[error("an animation needs at least one frame")]
    NoFrames,
    /// Frames of one animation differ in size.
    #[error("frame {index} is {found:?} pixels but the first frame is {expected:?}")]
    FrameSizeMismatch {
        /// Index of the offending frame.
        index: usize,
        /// Size (width, height) of the first frame.
        expected: (u32, u32),
        /// Size (width, height) of this frame.
        found: (u32, u32),
    },
    /// Encoding or decoding an image failed.
    #[error("image encoding or decoding failed: {0}")]
    Image(#[from] image::ImageError),
    /// Reading or writing a file failed.
    #[error("I/O error on {path}: {source}")]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: io::Error,
    },
}

/// A rendered picture in straight (not premultiplied) 8-bit RGBA, row-major from the top row.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbaFrame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 4` bytes, R G B A per pixel.
    pub rgba: Vec<u8>,
}

impl RgbaFrame {
    /// The colour of pixel `(x, y)` (y down from the top), or `None` outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 4]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let start = (y as usize * self.width as usize + x as usize) * 4;
        let bytes = self.rgba.get(start..start + 4)?;
        Some([bytes[0], bytes[1], bytes[2], bytes[3]])
    }

    /// The frame as an `image` buffer (its bytes moved, not copied).
    pub fn into_image(self) -> RgbaImage {
        RgbaImage::from_raw(self.width, self.height, self.rgba).expect("width x height x 4 bytes")
    }

    /// Encodes the frame as PNG and writes it atomically.
    pub fn write_png(&self, path: &Path) -> Result<(), RenderError> {
        let mut encoded = Vec::new();
        PngEncoder::new(&mut encoded).write_image(
            &self.rgba,
            self.width,
            self.height,
            ExtendedColorType::Rgba8,
        )?;
        write_atomic(path, &encoded).map_err(|source| io_error(path, source))
    }

    fn from_pixmap(pixmap: Pixmap) -> Self {
        RgbaFrame {
            width: pixmap.width(),
            height: pixmap.height(),
            rgba: pixmap.take_demultiplied(),
        }
    }
}

/// Largest image side drawn, in pixels; bigger requests are refused rather than allocated.
pub const MAX_IMAGE_SIDE_PX: u32 = 16_384;

/// Colour of fixed bodies (walls) in the coloured frames.
pub const FIXED_BODY_RGB: [u8; 3] = [150, 150, 150];
/// Colour of driven bodies (prescribed motion: a vibrating box, a driven sleeper; brick, outside
/// the viridis scale of the free bodies) in the
/// coloured frames.
pub const DRIVEN_BODY_RGB: [u8; 3] = [176, 112, 84];
/// Colour of driven bodies in the force-chain picture.
pub const CHAIN_DRIVEN_FILL_RGB: [u8; 3] = [232, 204, 190];
/// Colour of bodies whose value is not finite.
pub const NO_DATA_RGB: [u8; 3] = [230, 200, 210];

const BACKGROUND_RGB: [u8; 3] = [255, 255, 255];
const TEXT_RGB: [u8; 3] = [20, 20, 20];
const CHAIN_RGB: [u8; 3] = [25, 25, 25];
const OVERLAY_RGB: [u8; 3] = [250, 250, 250];
const CHAIN_STONE_FILL_RGB: [u8; 3] = [242, 242, 242];
const CHAIN_STONE_OUTLINE_RGB: [u8; 3] = [175, 175, 175];
const CHAIN_FIXED_FILL_RGB: [u8; 3] = [205, 205, 205];

/// Largest force-chain segment width as a fraction of the mean stone size in pixels.
pub const CHAIN_MAX_WIDTH_FRACTION: f64 = 0.4;
/// Same for the optional contact overlay on coloured frames (thinner, to keep the colours).
const OVERLAY_MAX_WIDTH_FRACTION: f64 = 0.2;

impl FrameView {
    /// Creates a view of the world box `[world_min, world_max]`, `width_px` pixels wide.
    pub fn new(world_min: Vec2, world_max: Vec2, width_px: u32) -> Self {
        FrameView {
            world_min,
            world_max,
            width_px,
        }
    }

    /// A view of the bounding box of all `bodies`' vertices, enlarged on every side by
    /// `margin_fraction` of its larger side. `None` if there is no finite vertex.
    pub fn fit(bodies: &[DrawnBody], margin_fraction: f64, width_px: u32) -> Option<Self> {
        let mut points = bodies
            .iter()
            .flat_map(|body| body.vertices.iter())
            .filter(|vertex| vertex.is_finite());
        let first = *points.next()?;
        let (low, high) = points.fold((first, first), |(low, high), point| {
            (low.min(*point), high.max(*point))
        });
        let margin = (high - low).max_element() * margin_fraction.max(0.0);
        let margin = if margin > 0.0 { margin } else { 1.0 };
        Some(FrameView::new(
            low - Vec2::splat(margin),
            high + Vec2::splat(margin),
            width_px,
        ))
    }

    /// Pixels per metre (same on both axes).
    pub fn pixels_per_metre(&self) -> f64 {
        f64::from(self.width_px) / (self.world_max.x - self.world_min.x)
    }

    /// Height of the world strip in pixels, from the box's aspect ratio.
    pub fn height_px(&self) -> Result<u32, RenderError> {
        self.validate().map(|mapping| mapping.height_px)
    }

    fn validate(&self) -> Result<WorldToPixel, RenderError> {
        let size = self.world_max - self.world_min;
        if !self.world_min.is_finite() || !self.world_max.is_finite() {
            return Err(RenderError::InvalidView(
                "world box corners must be finite".into(),
            ));
        }
        if size.x <= 0.0 || size.y <= 0.0 {
            return Err(RenderError::InvalidView(format!(
                "world box must have positive width and height, got {} x {} m",
                size.x, size.y
            )));
        }
        if self.width_px < 16 || self.width_px > MAX_IMAGE_SIDE_PX {
            return Err(RenderError::InvalidView(format!(
                "width {} px outside 16..={MAX_IMAGE_SIDE_PX}",
                self.width_px
            )));
        }
        let scale = f64::from(self.width_px) / size.x;
        let height = (size.y * scale).round();
        if !(1.0..=f64::from(MAX_IMAGE_SIDE_PX)).contains(&height) {
            return Err(RenderError::InvalidView(format!(
                "world aspect ratio gives a height of {height} px, outside 1..={MAX_IMAGE_SIDE_PX}"
            )));
        }
        Ok(WorldToPixel {
            scale,
            min_x: self.world_min.x,
            max_y: self.world_max.y,
            top_px: 0.0,
            height_px: height as u32,
        })
    }
}

/// The affine map from world metres (y up) to image pixels (y down), with the world strip
/// starting `top_px` below the image's top edge.
#[derive(Debug, Clone, Copy)]
struct WorldToPixel {
    scale: f64,
    min_x: f64,
    max_y: f64,
    top_px: f64,
    height_px: u32,
}

impl WorldToPixel {
    fn map(&self, point: Vec2) -> (f32, f32) {
        let x = (point.x - self.min_x) * self.scale;
        let y = self.top_px + (self.max_y - point.y) * self.scale;
        (x as f32, y as f32)
    }
}

/// Viridis colormap (van der Walt and Smith, matplotlib), sampled at t = 0, 0.1, ..., 1; the
/// values in between are interpolated linearly in sRGB, which is how the sampled table is
/// meant to be used. Perceptually uniform and readable in grey scale.
const VIRIDIS_STOPS: [[u8; 3]; 11] = [
    [0x44, 0x01, 0x54],
    [0x48, 0x24, 0x75],
    [0x41, 0x44, 0x87],
    [0x35, 0x5f, 0x8d],
    [0x2a, 0x78, 0x8e],
    [0x21, 0x91, 0x8c],
    [0x22, 0xa8, 0x84],
    [0x44, 0xbf, 0x70],
    [0x7a, 0xd1, 0x51],
    [0xbd, 0xdf, 0x26],
    [0xfd, 0xe7, 0x25],
];

/// The viridis colour at `t` in [0, 1] (clamped; NaN gives the low end).
pub fn viridis(t: f64) -> [u8; 3] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let position = t * (VIRIDIS_STOPS.len() - 1) as f64;
    let lower = (position.floor() as usize).min(VIRIDIS_STOPS.len() - 2);
    let fraction = position - lower as f64;
    let (a, b) = (VIRIDIS_STOPS[lower], VIRIDIS_STOPS[lower + 1]);
    std::array::from_fn(|channel| {
        let value = f64::from(a[channel]) * (1.0 - fraction) + f64::from(b[channel]) * fraction;
        value.round() as u8
    })
}

/// The colour of `value` on the viridis scale spanning `range` (values outside are clamped);
/// [`NO_DATA_RGB`] for a non-finite value.
pub fn color_for_value(value: f64, range: (f64, f64)) -> [u8; 3] {
    if !value.is_finite() {
        return NO_DATA_RGB;
    }
    let span = range.1 - range.0;
    if span > 0.0 {
        viridis((value - range.0) / span)
    } else {
        viridis(0.5)
    }
}

/// "Nice" tick positions (1, 2 or 5 times a power of ten apart) inside `[low, high]`, at most
/// about `max_ticks` of them. Returns the ticks and their spacing; empty for a bad range.
pub fn nice_ticks(low: f64, high: f64, max_ticks: usize) -> (Vec<f64>, f64) {
    if !(low.is_finite() && high.is_finite()) || high <= low || max_ticks == 0 {
        return (Vec::new(), 0.0);
    }
    let raw_step = (high - low) / max_ticks.max(1) as f64;
    let magnitude = 10f64.powf(raw_step.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|mantissa| mantissa * magnitude)
        .find(|step| *step >= raw_step)
        .unwrap_or(10.0 * magnitude);
    let first = (low / step).ceil() as i64;
    let last = (high / step).floor() as i64;
    // A relative tolerance keeps ticks that are at the ends up to round-off.
    let ticks = (first..=last)
        .map(|index| index as f64 * step)
        .filter(|tick| *tick >= low - 1e-9 * step && *tick <= high + 1e-9 * step)
        .collect();
    (ticks, step)
}

/// Formats a tick value with as many decimals as the tick spacing `step` needs; scientific
/// notation for very large or very small magnitudes.
pub fn format_tick(value: f64, step: f64) -> String {
    let value = if value.abs() < step.abs() * 1e-9 {
        0.0
    } else {
        value
    };
    let magnitude = value.abs().max(step.abs());
    if magnitude != 0.0 && !(1e-3..1e5).contains(&magnitude) {
        let mantissa_digits = if step > 0.0 && value != 0.0 {
            ((value.abs().log10().floor() - step.log10().floor()).max(0.0) as usize).min(6)
        } else {
            0
        };
        return format!("{value:.mantissa_digits$e}");
    }
    let decimals = if step > 0.0 {
        (-step.log10().floor()).max(0.0) as usize
    } else {
        0
    };
    format!("{value:.decimals$}")
}

/// Horizontal text alignment relative to the given x.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Align {
    Left,
    Center,
    Right,
}

/// Lays out and rasterises single lines of DejaVu Sans onto a pixmap.
struct TextPainter {
    font: FontRef<'static>,
}

impl TextPainter {
    fn new() -> Result<Self, RenderError> {
        FontRef::try_from_slice(dejavu::sans::regular())
            .map(|font| TextPainter { font })
            .map_err(|_| RenderError::Font)
    }

    /// Advance width of `text` at `size_px`, kerning included.
    fn width(&self, text: &str, size_px: f32) -> f32 {
        let scaled = self.font.as_scaled(PxScale::from(size_px));
        let mut caret = 0.0;
        let mut previous = None;
        for character in text.chars() {
            let id = scaled.glyph_id(character);
            if let Some(previous) = previous {
                caret += scaled.kern(previous, id);
            }
            caret += scaled.h_advance(id);
            previous = Some(id);
        }
        caret
    }

    /// Draws `text` with its baseline at `baseline_y`, aligned to `x` as `align` says.
    fn draw(
        &self,
        pixmap: &mut Pixmap,
        text: &str,
        (x, baseline_y): (f32, f32),
        size_px: f32,
        align: Align,
        rgb: [u8; 3],
    ) {
        let scale = PxScale::from(size_px);
        let scaled = self.font.as_scaled(scale);
        let width = self.width(text, size_px);
        let mut caret = match align {
            Align::Left => x,
            Align::Center => x - width / 2.0,
            Align::Right => x - width,
        };
        let (image_width, image_height) = (pixmap.width() as i64, pixmap.height() as i64);
        let data = pixmap.data_mut();
        let mut previous = None;
        for character in text.chars() {
            let id = scaled.glyph_id(character);
            if let Some(previous) = previous {
                caret += scaled.kern(previous, id);
            }
            let glyph = id.with_scale_and_position(scale, point(caret, baseline_y));
            caret += scaled.h_advance(id);
            previous = Some(id);
            let Some(outlined) = self.font.outline_glyph(glyph) else {
                continue; // spaces have no outline
            };
            let bounds = outlined.px_bounds();
            outlined.draw(|glyph_x, glyph_y, coverage| {
                let px = bounds.min.x as i64 + i64::from(glyph_x);
                let py = bounds.min.y as i64 + i64::from(glyph_y);
                if px < 0 || py < 0 || px >= image_width || py >= image_height {
                    return;
                }
                let start = ((py * image_width + px) * 4) as usize;
                blend_premultiplied(&mut data[start..start + 4], rgb, coverage);
            });
        }
    }
}

/// Source-over blend of an opaque colour with coverage `alpha` into one premultiplied pixel.
fn blend_premultiplied(pixel: &mut [u8], rgb: [u8; 3], alpha: f32) {
    let alpha = alpha.clamp(0.0, 1.0);
    for channel in 0..3 {
        let blended = f32::from(rgb[channel]) * alpha + f32::from(pixel[channel]) * (1.0 - alpha);
        pixel[channel] = blended.round() as u8;
    }
    let blended_alpha = 255.0 * alpha + f32::from(pixel[3]) * (1.0 - alpha);
    pixel[3] = blended_alpha.round() as u8;
}

/// Sizes of the text and bands, all proportional to the image width so pictures of different
/// resolutions look alike.
#[derive(Debug, Clone, Copy)]
struct Layout {
    font_px: f32,
    header_px: u32,
    footer_px: u32,
}

/// Image widths, px, between which the text and bands are exactly proportional to the width
/// (outside, the font stays readable at 11 px or stops growing at 30 px).
const PROPORTIONAL_WIDTHS_PX: std::ops::RangeInclusive<u32> = 528..=1440;

/// Whether a picture drawn at `width_px` looks like one drawn at `other_px` scaled: both widths
/// lay out text and bands in proportion. Then an animation's frames are drawn at its own width
/// instead of scaled down from larger frames.
pub fn layouts_are_proportional(width_px: u32, other_px: u32) -> bool {
    PROPORTIONAL_WIDTHS_PX.contains(&width_px) && PROPORTIONAL_WIDTHS_PX.contains(&other_px)
}

impl Layout {
    fn for_width(width_px: u32, with_colour_bar: bool) -> Self {
        let font_px = (width_px as f32 / 48.0).clamp(11.0, 30.0);
        let header_px = (font_px * 1.9).ceil() as u32;
        // Colour bar: gap, bar, tick marks, tick labels, gap, quantity name, gap.
        let footer_px = if with_colour_bar {
            (font_px * 5.2).ceil() as u32
        } else {
            0
        };
        Layout {
            font_px,
            header_px,
            footer_px,
        }
    }
}

/// Which picture a [`PictureGeometry`] describes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PictureKind {
    /// A coloured frame from [`render_frame`]: header, world strip, colour bar footer.
    Frame,
    /// A force-chain picture from [`render_force_chains`]: header and world strip.
    ForceChains,
}

/// Where things are in a picture drawn for a [`FrameView`]: band sizes in pixels and the
/// world-to-pixel map (for callers that annotate or crop pictures, and for tests).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PictureGeometry {
    /// Image width (= the view's `width_px`).
    pub width_px: u32,
    /// Image height: header + world strip + footer.
    pub height_px: u32,
    /// Height of the header band holding the time stamp.
    pub header_px: u32,
    /// Height of the world strip.
    pub world_height_px: u32,
    /// Height of the footer band holding the colour bar (0 for force chains).
    pub footer_px: u32,
    /// Pixels per metre on both axes.
    pub pixels_per_metre: f64,
    /// World x at the left image edge (m).
    pub world_left: f64,
    /// World y at the top of the world strip (m).
    pub world_top: f64,
}

impl PictureGeometry {
    /// Image position (pixels, y down, fractional) of a world point (m, y up).
    pub fn to_pixel(&self, point: Vec2) -> (f64, f64) {
        (
            (point.x - self.world_left) * self.pixels_per_metre,
            f64::from(self.header_px) + (self.world_top - point.y) * self.pixels_per_metre,
        )
    }
}

/// The layout of the picture of kind `kind` drawn for `view`.
pub fn picture_geometry(view: &FrameView, kind: PictureKind) -> Result<PictureGeometry, RenderError> {
    let mapping = view.validate()?;
    let layout = Layout::for_width(view.width_px, kind == PictureKind::Frame);
    let height_px = layout.header_px + mapping.height_px + layout.footer_px;
    if height_px > MAX_IMAGE_SIDE_PX {
        return Err(RenderError::InvalidView(format!(
            "image height {height_px} px exceeds {MAX_IMAGE_SIDE_PX}"
        )));
    }
    Ok(PictureGeometry {
        width_px: view.width_px,
        height_px,
        header_px: layout.header_px,
        world_height_px: mapping.height_px,
        footer_px: layout.footer_px,
        pixels_per_metre: mapping.scale,
        world_left: mapping.min_x,
        world_top: mapping.max_y,
    })
}

/// Strokes `path` in one colour.
fn stroke_solid(pixmap: &mut Pixmap, path: &tiny_skia::Path, rgb: [u8; 3], alpha: u8, stroke: &Stroke) {
    pixmap.stroke_path(
        path,
        &solid_paint(rgb, alpha),
        stroke,
        Transform::identity(),
        None,
    );
}

fn solid_paint(rgb: [u8; 3], alpha: u8) -> Paint<'static> {
    let mut paint = Paint::default();
    paint.set_color_rgba8(rgb[0], rgb[1], rgb[2], alpha);
    paint.anti_alias = true;
    paint
}

fn new_pixmap(width: u32, height: u32) -> Result<Pixmap, RenderError> {
    if height > MAX_IMAGE_SIDE_PX {
        return Err(RenderError::InvalidView(format!(
            "image height {height} px exceeds {MAX_IMAGE_SIDE_PX}"
        )));
    }
    let mut pixmap = Pixmap::new(width, height)
        .ok_or_else(|| RenderError::InvalidView(format!("cannot allocate a {width} x {height} image")))?;
    let [r, g, b] = BACKGROUND_RGB;
    pixmap.fill(tiny_skia::Color::from_rgba8(r, g, b, 255));
    Ok(pixmap)
}

fn fill_band(pixmap: &mut Pixmap, top: f32, height: f32, rgb: [u8; 3]) {
    if let Some(rect) = Rect::from_xywh(0.0, top, pixmap.width() as f32, height) {
        let mut paint = solid_paint(rgb, 255);
        paint.anti_alias = false;
        pixmap.fill_rect(rect, &paint, Transform::identity(), None);
    }
}

/// Checks that every body can be drawn before anything is drawn.
fn validate_bodies(bodies: &[DrawnBody]) -> Result<(), RenderError> {
    for (index, body) in bodies.iter().enumerate() {
        if body.vertices.len() < 2 {
            return Err(RenderError::DegenerateBody {
                body: index,
                vertices: body.vertices.len(),
            });
        }
        if body.vertices.iter().any(|vertex| !vertex.is_finite()) {
            return Err(RenderError::NonFiniteVertex { body: index });
        }
    }
    Ok(())
}

fn validate_range(range: (f64, f64)) -> Result<(f64, f64), RenderError> {
    let (min, max) = range;
    if !(min.is_finite() && max.is_finite()) || min > max {
        return Err(RenderError::InvalidValueRange { min, max });
    }
    // A constant field still needs a bar with some extent; widen it upwards.
    if max == min {
        let pad = if min == 0.0 { 1.0 } else { min.abs() };
        return Ok((min, min + pad));
    }
    Ok((min, max))
}

/// Fills and outlines one body. Two-vertex bodies are drawn as a thick segment.
fn draw_body(
    pixmap: &mut Pixmap,
    body: &DrawnBody,
    mapping: &WorldToPixel,
    fill_rgb: [u8; 3],
    outline: Option<([u8; 3], u8, f32)>,
) {
    let mut builder = PathBuilder::new();
    for (index, vertex) in body.vertices.iter().enumerate() {
        let (x, y) = mapping.map(*vertex);
        if index == 0 {
            builder.move_to(x, y);
        } else {
            builder.line_to(x, y);
        }
    }
    let is_segment = body.vertices.len() == 2;
    if !is_segment {
        builder.close();
    }
    // `finish` refuses paths with zero extent (all vertices on one pixel point): skip them.
    let Some(path) = builder.finish() else {
        return;
    };
    if is_segment {
        let stroke = Stroke {
            width: 3.0,
            line_cap: LineCap::Round,
            ..Stroke::default()
        };
        stroke_solid(pixmap, &path, fill_rgb, 255, &stroke);
        return;
    }
    pixmap.fill_path(
        &path,
        &solid_paint(fill_rgb, 255),
        FillRule::Winding,
        Transform::identity(),
        None,
    );
    if let Some((rgb, alpha, width)) = outline {
        let stroke = Stroke {
            width,
            line_join: LineJoin::Round,
            ..Stroke::default()
        };
        stroke_solid(pixmap, &path, rgb, alpha, &stroke);
    }
}

/// Mean equivalent-circle diameter of the movable polygons, in pixels; used to size the
/// force-chain segments. Falls back to 1 % of the image width when there are none.
fn mean_stone_size_px(bodies: &[DrawnBody], mapping: &WorldToPixel, width_px: u32) -> f64 {
    let (sum, count) = bodies
        .iter()
        .filter(|body| !body.fixed && body.vertices.len() >= 3)
        .map(|body| polygon_area(&body.vertices))
        .filter(|area| *area > 0.0)
        .fold((0.0, 0usize), |(sum, count), area| {
            (sum + 2.0 * (area / std::f64::consts::PI).sqrt(), count + 1)
        });
    if count == 0 {
        0.01 * f64::from(width_px)
    } else {
        sum / count as f64 * mapping.scale
    }
}

/// Unsigned shoelace area (m^2).
fn polygon_area(vertices: &[Vec2]) -> f64 {
    let twice_area: f64 = vertices
        .iter()
        .zip(vertices.iter().cycle().skip(1))
        .map(|(a, b)| a.perp_dot(*b))
        .sum();
    0.5 * twice_area.abs()
}

/// Draws one segment per contact, width proportional to its force (largest = `max_width_px`)
/// plus `extra_width_px` (used to draw a dark halo under a light line). Returns the largest
/// force drawn.
fn draw_force_segments(
    pixmap: &mut Pixmap,
    contacts: &[DrawnContact],
    mapping: &WorldToPixel,
    (max_width_px, extra_width_px): (f64, f64),
    rgb: [u8; 3],
    alpha: u8,
) -> f64 {
    let drawable = |contact: &&DrawnContact| {
        contact.force.is_finite() && contact.force > 0.0 && contact.from.is_finite() && contact.to.is_finite()
    };
    let max_force = contacts
        .iter()
        .filter(drawable)
        .map(|contact| contact.force)
        .fold(0.0, f64::max);
    if max_force <= 0.0 {
        return 0.0;
    }
    let paint = solid_paint(rgb, alpha);
    for contact in contacts.iter().filter(drawable) {
        let mut builder = PathBuilder::new();
        let (x0, y0) = mapping.map(contact.from);
        let (x1, y1) = mapping.map(contact.to);
        builder.move_to(x0, y0);
        builder.line_to(x1, y1);
        let Some(path) = builder.finish() else {
            continue;
        };
        // Width proportional to force, as in force-chain pictures of granular media; a floor
        // of a quarter pixel keeps weak contacts faintly visible instead of vanishing.
        let width = ((max_width_px * contact.force / max_force).max(0.25) + extra_width_px) as f32;
        let stroke = Stroke {
            width,
            line_cap: LineCap::Round,
            ..Stroke::default()
        };
        pixmap.stroke_path(&path, &paint, &stroke, Transform::identity(), None);
    }
    max_force
}

/// Draws the horizontal colour bar, its ticks and the quantity name in the footer band.
fn draw_colour_bar(
    pixmap: &mut Pixmap,
    text: &TextPainter,
    layout: &Layout,
    footer_top: f32,
    range: (f64, f64),
    label: &str,
) {
    let width = pixmap.width() as f32;
    let font = layout.font_px;
    let bar_left = (width * 0.12).round();
    let bar_right = (width * 0.88).round();
    let bar_top = (footer_top + font * 0.8).round();
    let bar_height = (font * 1.0).round();
    let columns = (bar_right - bar_left) as u32;
    for column in 0..columns {
        let t = (f64::from(column) + 0.5) / f64::from(columns);
        let mut paint = solid_paint(viridis(t), 255);
        paint.anti_alias = false;
        if let Some(rect) = Rect::from_xywh(bar_left + column as f32, bar_top, 1.0, bar_height) {
            pixmap.fill_rect(rect, &paint, Transform::identity(), None);
        }
    }
    let outline_width = (font / 14.0).max(1.0);
    if let Some(rect) = Rect::from_xywh(bar_left, bar_top, bar_right - bar_left, bar_height) {
        let path = PathBuilder::from_rect(rect);
        let stroke = Stroke {
            width: outline_width,
            ..Stroke::default()
        };
        stroke_solid(pixmap, &path, TEXT_RGB, 255, &stroke);
    }
    // Room for a label of about five characters per tick.
    let max_ticks = (((bar_right - bar_left) / (font * 4.5)) as usize).clamp(2, 8);
    let (ticks, step) = nice_ticks(range.0, range.1, max_ticks);
    let tick_bottom = bar_top + bar_height + font * 0.4;
    for tick in ticks {
        let x = bar_left + ((tick - range.0) / (range.1 - range.0)) as f32 * (bar_right - bar_left);
        let mut builder = PathBuilder::new();
        builder.move_to(x, bar_top + bar_height);
        builder.line_to(x, tick_bottom);
        if let Some(path) = builder.finish() {
            let stroke = Stroke {
                width: outline_width,
                ..Stroke::default()
            };
            stroke_solid(pixmap, &path, TEXT_RGB, 255, &stroke);
        }
        text.draw(
            pixmap,
            &format_tick(tick, step),
            (x, tick_bottom + font * 1.0),
            font * 0.9,
            Align::Center,
            TEXT_RGB,
        );
    }
    text.draw(
        pixmap,
        label,
        (width / 2.0, tick_bottom + font * 2.5),
        font,
        Align::Center,
        TEXT_RGB,
    );
}

fn time_label(time_s: f64) -> String {
    format!("t = {time_s:.3} s")
}

/// A picture being drawn: the world's mapping placed below the header, the layout, the text
/// painter and the pixmap (with the colour bar's footer when the picture has one).
struct Canvas {
    mapping: WorldToPixel,
    layout: Layout,
    text: TextPainter,
    pixmap: Pixmap,
}

impl Canvas {
    /// The canvas for `bodies` in `mapping` (the view's, validated), after checking the bodies.
    fn new(
        view: &FrameView,
        mut mapping: WorldToPixel,
        bodies: &[DrawnBody],
        with_colour_bar: bool,
    ) -> Result<Self, RenderError> {
        validate_bodies(bodies)?;
        let layout = Layout::for_width(view.width_px, with_colour_bar);
        let text = TextPainter::new()?;
        mapping.top_px = f64::from(layout.header_px);
        let pixmap = new_pixmap(
            view.width_px,
            layout.header_px + mapping.height_px + layout.footer_px,
        )?;
        Ok(Self {
            mapping,
            layout,
            text,
            pixmap,
        })
    }
}

/// Fills every body by its kind, `(driven, fixed, stone(body))`, and outlines it with
/// `(rgb, alpha, width)`.
fn draw_bodies(
    pixmap: &mut Pixmap,
    bodies: &[DrawnBody],
    mapping: &WorldToPixel,
    fills: ([u8; 3], [u8; 3], impl Fn(&DrawnBody) -> [u8; 3]),
    outline: ([u8; 3], u8, f32),
) {
    let (driven, fixed, stone) = fills;
    for body in bodies {
        let fill = if body.driven {
            driven
        } else if body.fixed {
            fixed
        } else {
            stone(body)
        };
        draw_body(pixmap, body, mapping, fill, Some(outline));
    }
}

/// Draws a coloured frame into memory; see [`render_frame`].
pub fn draw_frame(
    bodies: &[DrawnBody],
    contacts: Option<&[DrawnContact]>,
    view: &FrameView,
    color_by: ColorBy,
    value_range: (f64, f64),
    time_s: f64,
) -> Result<RgbaFrame, RenderError> {
    let mapping = view.validate()?;
    let range = validate_range(value_range)?;
    let Canvas {
        mapping,
        layout,
        text,
        mut pixmap,
    } = Canvas::new(view, mapping, bodies, true)?;

    // A thin dark outline separates touching stones of similar colour.
    let outline_width = (view.width_px as f32 / 1200.0).clamp(0.6, 2.0);
    draw_bodies(
        &mut pixmap,
        bodies,
        &mapping,
        (DRIVEN_BODY_RGB, FIXED_BODY_RGB, |body| {
            color_for_value(body.value, range)
        }),
        ([0, 0, 0], 150, outline_width),
    );
    if let Some(contacts) = contacts {
        let max_width = OVERLAY_MAX_WIDTH_FRACTION * mean_stone_size_px(bodies, &mapping, view.width_px);
        // A light line on a dark halo stays visible on both ends of the colormap.
        let halo = (4.0 * f64::from(outline_width)).max(3.0);
        draw_force_segments(&mut pixmap, contacts, &mapping, (max_width, halo), [0, 0, 0], 230);
        draw_force_segments(
            &mut pixmap,
            contacts,
            &mapping,
            (max_width, 0.0),
            OVERLAY_RGB,
            255,
        );
    }

    // Header and footer are painted after the stones so anything outside the world box is
    // clipped by them.
    let world_bottom = (layout.header_px + mapping.height_px) as f32;
    fill_band(&mut pixmap, 0.0, layout.header_px as f32, BACKGROUND_RGB);
    fill_band(&mut pixmap, world_bottom, layout.footer_px as f32, BACKGROUND_RGB);
    text.draw(
        &mut pixmap,
        &time_label(time_s),
        (layout.font_px * 0.6, layout.header_px as f32 * 0.72),
        layout.font_px,
        Align::Left,
        TEXT_RGB,
    );
    draw_colour_bar(&mut pixmap, &text, &layout, world_bottom, range, color_by.label());
    Ok(RgbaFrame::from_pixmap(pixmap))
}

/// Renders the bodies coloured by `value` on a viridis scale spanning `value_range` (fixed
/// bodies grey), optionally with the contact network drawn over them (thin dark segments
/// between centroids, width proportional to force), a colour bar with ticks and the quantity
/// name below, and the time stamp `t = 0.123 s` above. Writes a PNG atomically.
///
/// Use one `value_range` for all frames of a run so colours compare across frames.
pub fn render_frame(
    bodies: &[DrawnBody],
    contacts: Option<&[DrawnContact]>,
    view: &FrameView,
    color_by: ColorBy,
    value_range: (f64, f64),
    time_s: f64,
    path: &Path,
) -> Result<(), RenderError> {
    draw_frame(bodies, contacts, view, color_by, value_range, time_s)?.write_png(path)
}

/// Draws a force-chain picture into memory; see [`render_force_chains`].
pub fn draw_force_chains(
    bodies: &[DrawnBody],
    contacts: &[DrawnContact],
    view: &FrameView,
    time_s: f64,
) -> Result<RgbaFrame, RenderError> {
    let Canvas {
        mapping,
        layout,
        text,
        mut pixmap,
    } = Canvas::new(view, view.validate()?, bodies, false)?;

    let outline_width = (view.width_px as f32 / 1000.0).clamp(0.75, 2.5);
    draw_bodies(
        &mut pixmap,
        bodies,
        &mapping,
        (CHAIN_DRIVEN_FILL_RGB, CHAIN_FIXED_FILL_RGB, |_| {
            CHAIN_STONE_FILL_RGB
        }),
        (CHAIN_STONE_OUTLINE_RGB, 255, outline_width),
    );
    let max_width = CHAIN_MAX_WIDTH_FRACTION * mean_stone_size_px(bodies, &mapping, view.width_px);
    let max_force = draw_force_segments(&mut pixmap, contacts, &mapping, (max_width, 0.0), CHAIN_RGB, 255);

    fill_band(&mut pixmap, 0.0, layout.header_px as f32, BACKGROUND_RGB);
    let baseline = layout.header_px as f32 * 0.72;
    text.draw(
        &mut pixmap,
        &time_label(time_s),
        (layout.font_px * 0.6, baseline),
        layout.font_px,
        Align::Left,
        TEXT_RGB,
    );
    let legend = if max_force > 0.0 {
        format!(
            "line width \u{221d} contact force, max {} N",
            format_significant(max_force)
        )
    } else {
        "no loaded contacts".to_string()
    };
    text.draw(
        &mut pixmap,
        &legend,
        (view.width_px as f32 - layout.font_px * 0.6, baseline),
        layout.font_px * 0.9,
        Align::Right,
        TEXT_RGB,
    );
    Ok(RgbaFrame::from_pixmap(pixmap))
}

/// Renders the force network: stones as light grey outlines, one dark segment between the
/// centroids of every pair of touching stones with width proportional to the contact force
/// (the largest force gets [`CHAIN_MAX_WIDTH_FRACTION`] of the mean stone size), and the time
/// stamp. Writes a PNG atomically.
pub fn render_force_chains(
    bodies: &[DrawnBody],
    contacts: &[DrawnContact],
    view: &FrameView,
    time_s: f64,
    path: &Path,
) -> Result<(), RenderError> {
    draw_force_chains(bodies, contacts, view, time_s)?.write_png(path)
}

/// Three significant digits, scientific notation outside [0.01, 1e5).
fn format_significant(value: f64) -> String {
    if value != 0.0 && !(0.01..1e5).contains(&value.abs()) {
        format!("{value:.2e}")
    } else {
        let digits = (2 - value.abs().log10().floor() as i32).max(0) as usize;
        format!("{value:.digits$}")
    }
}

/// Writes an animated GIF (looping forever) from in-memory frames, each shown `delay_ms`
/// milliseconds (GIF stores centiseconds, so the delay is rounded down to 10 ms). All frames
/// must have the size of the first. Written atomically.
pub fn write_gif(frames: &[RgbaFrame], delay_ms: u32, path: &Path) -> Result<(), RenderError> {
    let images = frames.iter().map(|frame| {
        RgbaImage::from_raw(frame.width, frame.height, frame.rgba.clone()).ok_or_else(|| {
            RenderError::InvalidView(format!(
                "frame buffer of {} bytes does not match {} x {} pixels",
                frame.rgba.len(),
                frame.width,
                frame.height
            ))
        })
    });
    encode_gif(images, delay_ms, path)
}

/// Writes an animated GIF (looping forever) from image files (PNG frames written by
/// [`render_frame`]), decoding one at a time so long runs do not need all frames in memory.
/// Same rules as [`write_gif`].
pub fn write_gif_from_files<P: AsRef<Path>>(
    frame_paths: &[P],
    delay_ms: u32,
    path: &Path,
) -> Result<(), RenderError> {
    let images = frame_paths.iter().map(|frame_path| {
        let frame_path = frame_path.as_ref();
        let reader = image::ImageReader::open(frame_path)
            .map_err(|source| io_error(frame_path, source))?
            .with_guessed_format()
            .map_err(|source| io_error(frame_path, source))?;
        Ok(reader.decode()?.into_rgba8())
    });
    encode_gif(images, delay_ms, path)
}

/// NeuQuant speed for GIF palette quantisation: 1 is best and very slow, 30 fastest; 10 is
/// visually indistinguishable on these flat-coloured pictures and several times faster.
const GIF_QUANTISATION_SPEED: i32 = 10;

fn encode_gif<I>(images: I, delay_ms: u32, path: &Path) -> Result<(), RenderError>
where
    I: IntoIterator<Item = Result<RgbaImage, RenderError>>,
{
    let mut encoded = Vec::new();
    {
        let mut encoder = GifEncoder::new_with_speed(&mut encoded, GIF_QUANTISATION_SPEED);
        encoder.set_repeat(Repeat::Infinite)?;
        let mut expected = None;
        for (index, image) in images.into_iter().enumerate() {
            let image = image?;
            let found = image.dimensions();
            match expected {
                None => expected = Some(found),
                Some(expected) if expected != found => {
                    return Err(RenderError::FrameSizeMismatch {
                        index,
                        expected,
                        found,
                    });
                }
                Some(_) => {}
            }
            let delay = Delay::from_numer_denom_ms(delay_ms, 1);
            encoder.encode_frame(image::Frame::from_parts(image, 0, 0, delay))?;
        }
        if expected.is_none() {
            return Err(RenderError::NoFrames);
        }
    }
    write_atomic(path, &encoded).map_err(|source| io_error(path, source))
}

/// How [`write_animation_from`] makes an animation from a run's frames (`[output]` `gif_width`,
/// `gif_frame_step`, `gif_colors`, docs/scene-format.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GifOptions {
    /// Width of the animation, px: its frames are drawn at this width (at most the frames'
    /// own; aspect kept).
    pub width_px: u32,
    /// Every how many frames one is kept (the last frame always is).
    pub frame_step: usize,
    /// Colours of the one palette of all frames, at most 255 (one index is transparency).
    pub colors: u32,
    /// Time each kept frame is shown, ms (GIF stores centiseconds).
    pub delay_ms: u32,
}

/// Frames of an animation decoded, indexed and encoded in parallel at a time (their index
/// buffers are kept until the batch is written).
const GIF_BATCH: usize = 16;

/// Samples of the NeuQuant palette training: 1 is best and slowest, 30 fastest.
const PALETTE_SAMPLE_FACTOR: i32 = 10;

/// `image` scaled down to `width_px` (triangle filter, aspect kept); as it is when not wider.
pub fn scaled_to_width(image: RgbaImage, width_px: u32) -> RgbaImage {
    let (w, h) = image.dimensions();
    if w <= width_px {
        return image;
    }
    let height = ((f64::from(h) * f64::from(width_px) / f64::from(w)).round() as u32).max(1);
    image::imageops::resize(&image, width_px, height, image::imageops::FilterType::Triangle)
}

/// Writes an animated GIF (looping forever) of the frames `frame(0..count)`, small: the kept
/// frames ([`GifOptions::frame_step`]; `frame` is called for those only, each the size of the
/// first), one palette of [`GifOptions::colors`] colours trained (NeuQuant) on the first,
/// middle and last frames, and every frame after the first stored as the rectangle of pixels
/// that changed, the unchanged ones transparent (the settled bed of a compaction run changes
/// little between samples). `frame` makes the picture at the animation's size: a run draws its
/// states at [`GifOptions::width_px`] directly ([`RgbaFrame::into_image`]) where that looks
/// like its frames scaled ([`layouts_are_proportional`]), which costs less than scaling them
/// down ([`scaled_to_width`]). Returns the size of the file, bytes. Written atomically.
pub fn write_animation_from(
    count: usize,
    frame: impl Fn(usize) -> Result<RgbaImage, RenderError> + Sync,
    options: &GifOptions,
    path: &Path,
) -> Result<u64, RenderError> {
    let step = options.frame_step.max(1);
    let mut kept: Vec<usize> = (0..count).step_by(step).collect();
    if count > 0 && !(count - 1).is_multiple_of(step) {
        kept.push(count - 1);
    }
    if kept.is_empty() {
        return Err(RenderError::NoFrames);
    }
    let colors = options.colors.clamp(2, 255) as usize;
    let mut training = Vec::new();
    for k in [0, kept.len() / 2, kept.len() - 1] {
        training.extend_from_slice(frame(kept[k])?.as_raw());
    }
    let quantiser = color_quant::NeuQuant::new(PALETTE_SAMPLE_FACTOR, colors, &training);
    let mut palette = quantiser.color_map_rgb();
    let transparent = (palette.len() / 3) as u8;
    palette.extend_from_slice(&[255, 255, 255]);
    let delay = (options.delay_ms / 10).min(u32::from(u16::MAX)) as u16;

    let gif_error = |e: gif::EncodingError| RenderError::InvalidView(format!("GIF encoding: {e}"));
    let first = frame(kept[0])?;
    let (w, h) = first.dimensions();
    let (Ok(gif_width), Ok(gif_height)) = (u16::try_from(w), u16::try_from(h)) else {
        return Err(RenderError::InvalidView(format!(
            "{w} x {h} px is too large for a GIF"
        )));
    };
    // Each frame's palette indices, its changed rectangle and its LZW code depend on itself and
    // the frame before only, so they are made in parallel, a batch at a time (memory bounded),
    // and written in order: the same file as one frame after the other.
    let index_frame = |index: usize, image: RgbaImage| -> Result<Vec<u8>, RenderError> {
        if image.dimensions() != (w, h) {
            return Err(RenderError::FrameSizeMismatch {
                index,
                expected: (w, h),
                found: image.dimensions(),
            });
        }
        // A fast hash: the cache only spares the palette searches (SipHash took 9 % of a run's
        // rendering here).
        let mut cache =
            std::collections::HashMap::<[u8; 4], u8, _>::with_hasher(foldhash::fast::FixedState::default());
        Ok(image
            .pixels()
            .map(|p| *cache.entry(p.0).or_insert_with(|| quantiser.index_of(&p.0) as u8))
            .collect())
    };
    let encode_frame = |indices: &[u8], previous: Option<&[u8]>| -> gif::Frame<'static> {
        let mut frame = gif::Frame {
            delay,
            dispose: gif::DisposalMethod::Keep,
            ..gif::Frame::default()
        };
        match previous {
            None => {
                frame.width = gif_width;
                frame.height = gif_height;
                frame.buffer = std::borrow::Cow::Owned(indices.to_vec());
            }
            Some(previous) => {
                // The rectangle of changed pixels (one transparent pixel when none changed).
                let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
                for y in 0..h {
                    for x in 0..w {
                        let i = (y * w + x) as usize;
                        if indices[i] != previous[i] {
                            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x + 1), y1.max(y + 1));
                        }
                    }
                }
                if x0 >= x1 {
                    (x0, y0, x1, y1) = (0, 0, 1, 1);
                }
                let mut buffer = Vec::with_capacity(((x1 - x0) * (y1 - y0)) as usize);
                for y in y0..y1 {
                    for x in x0..x1 {
                        let i = (y * w + x) as usize;
                        buffer.push(if indices[i] == previous[i] {
                            transparent
                        } else {
                            indices[i]
                        });
                    }
                }
                // Within the u16 image size, so these fit.
                frame.left = x0 as u16;
                frame.top = y0 as u16;
                frame.width = (x1 - x0) as u16;
                frame.height = (y1 - y0) as u16;
                frame.transparent = Some(transparent);
                frame.buffer = std::borrow::Cow::Owned(buffer);
            }
        }
        frame.make_lzw_pre_encoded();
        frame
    };
    let mut encoded = Vec::new();
    {
        let mut encoder =
            gif::Encoder::new(&mut encoded, gif_width, gif_height, &palette).map_err(gif_error)?;
        encoder.set_repeat(gif::Repeat::Infinite).map_err(gif_error)?;
        let mut first = Some(first);
        let mut previous: Option<Vec<u8>> = None;
        for (batch_index, batch) in kept.chunks(GIF_BATCH).enumerate() {
            let base = batch_index * GIF_BATCH;
            let indices: Vec<Result<Vec<u8>, RenderError>> = batch
                .par_iter()
                .enumerate()
                .map(|(j, &frame_index)| {
                    let image = match (base + j, &first) {
                        (0, Some(image)) => image.clone(),
                        _ => frame(frame_index)?,
                    };
                    index_frame(base + j, image)
                })
                .collect();
            first = None;
            let indices = indices.into_iter().collect::<Result<Vec<_>, _>>()?;
            let frames: Vec<gif::Frame<'static>> = (0..indices.len())
                .into_par_iter()
                .map(|j| {
                    let before = if j == 0 {
                        previous.as_deref()
                    } else {
                        Some(indices[j - 1].as_slice())
                    };
                    encode_frame(&indices[j], before)
                })
                .collect();
            for frame in &frames {
                encoder.write_lzw_pre_encoded_frame(frame).map_err(gif_error)?;
            }
            previous = indices.into_iter().last();
        }
    }
    write_atomic(path, &encoded).map_err(|source| io_error(path, source))?;
    Ok(encoded.len() as u64)
}

fn io_error(path: &Path, source: io::Error) -> RenderError {
    RenderError::Io {
        path: path.to_path_buf(),
        source,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viridis_ends_and_middle_match_table() {
        assert_eq!(viridis(0.0), [0x44, 0x01, 0x54]);
        assert_eq!(viridis(1.0), [0xfd, 0xe7, 0x25]);
        assert_eq!(viridis(0.5), [0x21, 0x91, 0x8c]);
        assert_eq!(viridis(-3.0), viridis(0.0));
        assert_eq!(viridis(7.0), viridis(1.0));
        // Halfway between two stops is the rounded mean.
        let mid = viridis(0.05);
        assert_eq!(mid, [0x46, 0x13, 0x65]);
    }

    #[test]
    fn viridis_lightness_increases() {
        // Perceptual maps increase monotonically in lightness; use Rec. 709 luma as a proxy.
        let luma = |c: [u8; 3]| 0.2126 * c[0] as f64 + 0.7152 * c[1] as f64 + 0.0722 * c[2] as f64;
        let mut previous = -1.0;
        for step in 0..=100 {
            let current = luma(viridis(step as f64 / 100.0));
            assert!(current >= previous - 0.5, "luma dropped at {step}");
            previous = current;
        }
    }

    #[test]
    fn nice_ticks_are_round_and_inside() {
        let (ticks, step) = nice_ticks(0.0, 0.37, 5);
        assert_eq!(step, 0.1);
        assert_eq!(ticks.len(), 4);
        assert!((ticks[3] - 0.3).abs() < 1e-12);
        let (ticks, step) = nice_ticks(-1234.0, 5678.0, 6);
        assert_eq!(step, 2000.0);
        assert_eq!(ticks, vec![0.0, 2000.0, 4000.0]);
        assert!(nice_ticks(1.0, 1.0, 5).0.is_empty());
        assert!(nice_ticks(f64::NAN, 1.0, 5).0.is_empty());
    }

    #[test]
    fn tick_labels() {
        assert_eq!(format_tick(0.2, 0.1), "0.2");
        assert_eq!(format_tick(3.0000000001, 1.0), "3");
        assert_eq!(format_tick(-1e-17, 0.05), "0.00");
        assert_eq!(format_tick(2.5e6, 5e5), "2.5e6");
        assert_eq!(format_tick(2e-4, 1e-4), "2e-4");
    }

    #[test]
    fn mapping_flips_y_and_keeps_aspect() {
        let view = FrameView::new(Vec2::new(-1.0, 0.0), Vec2::new(1.0, 0.5), 400);
        let mapping = view.validate().expect("valid view");
        assert_eq!(mapping.height_px, 100);
        assert_eq!(mapping.map(Vec2::new(-1.0, 0.5)), (0.0, 0.0));
        assert_eq!(mapping.map(Vec2::new(1.0, 0.0)), (400.0, 100.0));
        assert_eq!(mapping.map(Vec2::new(0.0, 0.25)), (200.0, 50.0));
    }

    /// A frame drawn at 560 px looks like the same frame drawn at 800 px and scaled down (what
    /// lets an animation draw its frames at its own width), and at 200 px, where the text stays
    /// readable, it does not.
    #[test]
    fn a_frame_drawn_at_a_proportional_width_is_the_larger_frame_scaled() {
        let bodies: Vec<DrawnBody> = (0..40)
            .map(|k| {
                let c = Vec2::new(0.05 * (k % 8) as f64, 0.05 * (k / 8) as f64);
                DrawnBody {
                    vertices: [(-0.02, -0.015), (0.02, -0.02), (0.018, 0.02), (-0.015, 0.017)]
                        .map(|(x, y)| c + Vec2::new(x, y))
                        .to_vec(),
                    value: k as f64 / 40.0,
                    fixed: k < 8,
                    driven: false,
                }
            })
            .collect();
        let differing = |width: u32| {
            let large = FrameView::fit(&bodies, 0.03, 800).expect("view");
            let small = FrameView::fit(&bodies, 0.03, width).expect("view");
            let draw = |view: &FrameView| {
                draw_frame(&bodies, None, view, ColorBy::Velocity, (0.0, 1.0), 0.5)
                    .expect("frame")
                    .into_image()
            };
            let direct = draw(&small);
            let scaled = scaled_to_width(draw(&large), width);
            // The heights may differ by the rounding of the scaled one; more, and the layouts
            // differ.
            assert_eq!(direct.width(), scaled.width());
            if direct.height().abs_diff(scaled.height()) > 1 {
                return None;
            }
            let height = direct.height().min(scaled.height());
            let pixels = (width * height) as usize;
            let count = (0..height)
                .flat_map(|y| (0..width).map(move |x| (x, y)))
                .filter(|&(x, y)| {
                    let (a, b) = (direct.get_pixel(x, y), scaled.get_pixel(x, y));
                    a.0.iter().zip(&b.0).any(|(p, q)| p.abs_diff(*q) > 40)
                })
                .count();
            Some((count, pixels))
        };
        // Outlines are antialiased at the small size instead of blurred by the filter: a few
        // percent of the pixels, along the edges.
        assert!(layouts_are_proportional(560, 800));
        let (count, pixels) = differing(560).expect("the same layout");
        assert!(count * 20 < pixels, "{count} of {pixels} pixels differ at 560 px");
        assert!(!layouts_are_proportional(200, 800));
        if let Some((count, pixels)) = differing(200) {
            assert!(
                count * 5 > pixels,
                "only {count} of {pixels} pixels differ at 200 px"
            );
        }
    }

    #[test]
    fn bad_views_are_errors() {
        let flat = FrameView::new(Vec2::ZERO, Vec2::new(1.0, 0.0), 400);
        assert!(matches!(flat.validate(), Err(RenderError::InvalidView(_))));
        let tall = FrameView::new(Vec2::ZERO, Vec2::new(1.0, 1000.0), 400);
        assert!(matches!(tall.validate(), Err(RenderError::InvalidView(_))));
        let nan = FrameView::new(Vec2::new(f64::NAN, 0.0), Vec2::ONE, 400);
        assert!(matches!(nan.validate(), Err(RenderError::InvalidView(_))));
    }

    #[test]
    fn text_width_grows_with_length_and_size() {
        let painter = TextPainter::new().expect("font");
        let short = painter.width("t = 1", 16.0);
        let long = painter.width("t = 1.000 s", 16.0);
        assert!(short > 10.0 && long > short);
        assert!((painter.width("t = 1", 32.0) - 2.0 * short).abs() < 1.0);
    }
}
