//! Ballast stone generator: random polygons from a grading curve and shape statistics.
//!
//! # What a generated stone is
//!
//! A [`Stone`] is a valid simple [`Polygon`] in its body frame (centroid at the origin, random
//! orientation) with its *sieve size*. The generator, for each stone:
//!
//! 1. draws the sieve size `s` from the [`GradingCurve`] by number so that the sample's *mass*
//!    follows the curve (see [`crate::grading`]), the vertex count `n` uniformly in its range, a
//!    target elongation `A` uniformly in its range and an orientation uniformly in `[0, 2 pi)`;
//! 2. builds a star-shaped outline around the origin: `n` vertices at angles
//!    `2 pi (k + j_k) / n` with jitter `|j_k| <= 0.4 irregularity` (angles stay increasing, so the
//!    outline is simple) and radii `1 - 0.3 irregularity u_k`, `u_k` uniform in `[0, 1)`.
//!    *Convex* stones retry (with a shrinking radial amplitude) until the outline is convex.
//!    *Non-convex* stones get one to `max(1, n / 4)` inward dents at non-adjacent vertices: the
//!    vertex is pulled towards the origin to 75-95 % of the distance at which the ray through it
//!    meets the chord of its two neighbours, which makes it a reflex vertex;
//! 3. maps the outline affinely so that its second-moment tensor of area becomes
//!    `R diag(A^2, 1) R^T` (up to scale): rotate to the principal axes, scale each axis by
//!    `lambda^-1/2` (which makes the tensor isotropic, removing any accidental elongation), stretch
//!    by `A` along one axis and rotate by the orientation. Affine maps keep simple polygons simple
//!    and convex ones convex (and reflex vertices reflex);
//! 4. scales the polygon uniformly so that its minimum Feret width equals `s`, and moves the
//!    centroid to the origin ([`Polygon::centered`]).
//!
//! # Size, sieve and mass conventions
//!
//! * **Sieve size = minimum Feret (caliper) width.** A stone passes a square sieve of opening
//!   `s` when it can be turned to pass narrow side first; in the plane this is when its minimum
//!   width over all directions is `<= s` ([`min_feret_width`]).
//! * **Elongation** is `sqrt(lambda_max / lambda_min)` of the second-moment tensor of area about
//!   the centroid: the aspect ratio of the ellipse with the same inertia ([`elongation`]). It is
//!   exactly `a / b` for an `a x b` rectangle and 1 for regular polygons, and affine stretching
//!   sets it exactly, so the generator meets the target to round-off.
//! * **Mass** in the 2D model is `density * thickness * area` (constant out-of-plane
//!   thickness), so sieve analyses weight stones by area ([`sieve_analysis_of`]).
//!
//! Generation is deterministic for a given random stream: [`StoneGenerator::generate_sample`]
//! seeds a `Pcg64Mcg` from its `seed`.

use std::f64::consts::TAU;
use std::ops::RangeInclusive;

use rand::{Rng, RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use thiserror::Error;

use crate::grading::{GradingCurve, SieveAnalysisError, sieve_analysis};
use crate::hull::convex_hull;
use crate::math::{Vec2, cross};
use crate::polygon::Polygon;

/// Largest vertex count a stone may have (validation is quadratic in the vertex count).
pub const MAX_VERTICES: usize = 256;

/// Angular jitter of the outline vertices, as a fraction of the mean spacing, at irregularity 1.
const ANGLE_JITTER: f64 = 0.4;
/// Radial variation of the outline, as a fraction of the radius, at irregularity 1.
const RADIAL_VARIATION: f64 = 0.3;
/// Range of the dent depth: the dented vertex sits at this fraction of the chord distance.
const DENT_DEPTH: std::ops::Range<f64> = 0.75..0.95;
/// Outlines tried before falling back to a regular polygon.
const MAX_ATTEMPTS: u32 = 64;
/// Factor by which the radial amplitude shrinks at each retry of a convex outline.
const AMPLITUDE_DECAY: f64 = 0.85;

/// Why a set of shape parameters is invalid.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ShapeError {
    /// The smallest vertex count is below 3.
    #[error("stones need at least 3 vertices, the range starts at {min}")]
    TooFewVertices {
        /// The smallest vertex count asked for.
        min: usize,
    },
    /// Non-convex stones need a vertex to dent besides a triangle.
    #[error("non-convex stones need at least 4 vertices, the range starts at {min}")]
    NonConvexNeedsFourVertices {
        /// The smallest vertex count asked for.
        min: usize,
    },
    /// The largest vertex count is above [`MAX_VERTICES`].
    #[error("at most {MAX_VERTICES} vertices per stone, the range ends at {max}")]
    TooManyVertices {
        /// The largest vertex count asked for.
        max: usize,
    },
    /// The vertex-count range is empty.
    #[error("empty vertex-count range {min}..={max}")]
    EmptyVertexRange {
        /// Start of the range.
        min: usize,
        /// End of the range.
        max: usize,
    },
    /// The elongation range is not finite, starts below 1, or is empty.
    #[error("elongation range {min}..={max} must be finite, start at 1 or more and not be empty")]
    InvalidElongation {
        /// Start of the range.
        min: f64,
        /// End of the range.
        max: f64,
    },
    /// The irregularity is outside `[0, 1]` or NaN.
    #[error("irregularity {value} is outside [0, 1]")]
    InvalidIrregularity {
        /// The value given.
        value: f64,
    },
}

/// Validated shape statistics of generated stones.
#[derive(Debug, Clone, PartialEq)]
pub struct ShapeParams {
    vertex_count: RangeInclusive<usize>,
    elongation: RangeInclusive<f64>,
    irregularity: f64,
    convex: bool,
}

impl ShapeParams {
    /// Shape parameters: vertex-count range (3..=[`MAX_VERTICES`], at least 4 when non-convex),
    /// elongation range (finite, `>= 1`, see the module docs), irregularity in `[0, 1]` (0 gives
    /// regular outlines before stretching) and whether stones must be convex.
    pub fn try_new(
        vertex_count: RangeInclusive<usize>,
        elongation: RangeInclusive<f64>,
        irregularity: f64,
        convex: bool,
    ) -> Result<Self, ShapeError> {
        let (min, max) = (*vertex_count.start(), *vertex_count.end());
        if min < 3 {
            return Err(ShapeError::TooFewVertices { min });
        }
        if !convex && min < 4 {
            return Err(ShapeError::NonConvexNeedsFourVertices { min });
        }
        if min > max {
            return Err(ShapeError::EmptyVertexRange { min, max });
        }
        if max > MAX_VERTICES {
            return Err(ShapeError::TooManyVertices { max });
        }
        let (e_min, e_max) = (*elongation.start(), *elongation.end());
        if !(e_min.is_finite() && e_max.is_finite() && e_min >= 1.0 && e_min <= e_max) {
            return Err(ShapeError::InvalidElongation {
                min: e_min,
                max: e_max,
            });
        }
        if !(0.0..=1.0).contains(&irregularity) {
            return Err(ShapeError::InvalidIrregularity { value: irregularity });
        }
        Ok(Self {
            vertex_count,
            elongation,
            irregularity,
            convex,
        })
    }

    /// The same parameters for non-convex stones (fails if fewer than 4 vertices are allowed).
    pub fn non_convex(self) -> Result<Self, ShapeError> {
        Self::try_new(self.vertex_count, self.elongation, self.irregularity, false)
    }

    /// Range of the vertex count.
    pub fn vertex_count(&self) -> RangeInclusive<usize> {
        self.vertex_count.clone()
    }

    /// Range of the elongation.
    pub fn elongation(&self) -> RangeInclusive<f64> {
        self.elongation.clone()
    }

    /// Irregularity in `[0, 1]`.
    pub fn irregularity(&self) -> f64 {
        self.irregularity
    }

    /// Whether stones are convex.
    pub fn convex(&self) -> bool {
        self.convex
    }
}

impl Default for ShapeParams {
    /// Convex stones of 5 to 10 vertices, elongation 1 to 2, irregularity 0.5: the range of 2D
    /// polygon ballast models (5-12 vertices, aspect ratio 1-2).
    fn default() -> Self {
        Self {
            vertex_count: 5..=10,
            elongation: 1.0..=2.0,
            irregularity: 0.5,
            convex: true,
        }
    }
}

/// A generated stone: its polygon in the body frame (centroid at the origin) and its sieve size.
#[derive(Debug, Clone, PartialEq)]
pub struct Stone {
    polygon: Polygon,
    sieve_size: f64,
}

impl Stone {
    /// The polygon, body frame (centroid at the origin), m.
    pub fn polygon(&self) -> &Polygon {
        &self.polygon
    }

    /// The polygon, by value.
    pub fn into_polygon(self) -> Polygon {
        self.polygon
    }

    /// Sieve size, m: the minimum Feret width of the polygon.
    pub fn sieve_size(&self) -> f64 {
        self.sieve_size
    }

    /// Area, m^2: the mass per unit density and unit thickness.
    pub fn area(&self) -> f64 {
        self.polygon.area()
    }

    /// Mass, kg, for a density (kg/m^3) and an out-of-plane thickness (m).
    pub fn mass(&self, density: f64, thickness: f64) -> f64 {
        density * thickness * self.polygon.area()
    }

    /// Elongation (aspect ratio of the equal-inertia ellipse), see [`elongation`].
    pub fn elongation(&self) -> f64 {
        elongation(&self.polygon)
    }
}

/// Makes stones from a grading curve and shape statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct StoneGenerator {
    grading: GradingCurve,
    shape: ShapeParams,
}

impl StoneGenerator {
    /// A generator for a (validated) grading curve and shape statistics.
    pub fn new(grading: GradingCurve, shape: ShapeParams) -> Self {
        Self { grading, shape }
    }

    /// The grading curve.
    pub fn grading(&self) -> &GradingCurve {
        &self.grading
    }

    /// The shape statistics.
    pub fn shape(&self) -> &ShapeParams {
        &self.shape
    }

    /// One stone from the random stream `rng` (module docs for the construction).
    pub fn generate<R: Rng + ?Sized>(&self, rng: &mut R) -> Stone {
        let size = self.grading.sample_size(rng);
        let vertex_count = rng.random_range(self.shape.vertex_count.clone());
        let target_elongation = rng.random_range(self.shape.elongation.clone());
        let orientation = rng.random_range(0.0..TAU);
        let mut amplitude = RADIAL_VARIATION * self.shape.irregularity;
        for _ in 0..MAX_ATTEMPTS {
            let outline = self.outline(vertex_count, amplitude, rng);
            if let Some(stone) = self.finish(outline, size, target_elongation, orientation) {
                return stone;
            }
            if self.shape.convex {
                amplitude *= AMPLITUDE_DECAY;
            }
        }
        // Extremely unlikely: the regular polygon (convex, simple, isotropic) always works.
        let regular = (0..vertex_count)
            .map(|k| Vec2::from_angle(TAU * k as f64 / vertex_count as f64))
            .collect();
        self.finish(regular, size, target_elongation, orientation)
            .expect("a stretched regular polygon with at least 3 vertices is a valid convex stone")
    }

    /// `count` stones from a `Pcg64Mcg` seeded with `seed`: the same seed gives the same sample.
    pub fn generate_sample(&self, count: usize, seed: u64) -> Vec<Stone> {
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        (0..count).map(|_| self.generate(&mut rng)).collect()
    }

    /// The star-shaped outline of step 2 (module docs), unit radius, before normalisation.
    fn outline<R: Rng + ?Sized>(&self, n: usize, amplitude: f64, rng: &mut R) -> Vec<Vec2> {
        let spacing = TAU / n as f64;
        let jitter = ANGLE_JITTER * self.shape.irregularity;
        let start = rng.random_range(0.0..TAU);
        let mut angles = Vec::with_capacity(n);
        let mut radii = Vec::with_capacity(n);
        for k in 0..n {
            let j = if jitter > 0.0 {
                rng.random_range(-jitter..=jitter)
            } else {
                0.0
            };
            angles.push(start + spacing * (k as f64 + j));
            radii.push(1.0 - amplitude * rng.random::<f64>());
        }
        if !self.shape.convex {
            self.dent(&angles, &mut radii, rng);
        }
        angles
            .iter()
            .zip(&radii)
            .map(|(a, r)| *r * Vec2::from_angle(*a))
            .collect()
    }

    /// Pulls one to `max(1, n / 4)` non-adjacent vertices inwards past the chord of their
    /// neighbours, making them reflex.
    fn dent<R: Rng + ?Sized>(&self, angles: &[f64], radii: &mut [f64], rng: &mut R) {
        let n = angles.len();
        let dents = rng.random_range(1..=(n / 4).max(1));
        // Random visiting order (Fisher-Yates), so dents land anywhere.
        let mut order: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            order.swap(i, rng.random_range(0..=i));
        }
        let mut dented = vec![false; n];
        let mut made = 0;
        for &k in &order {
            if made == dents {
                break;
            }
            let (prev, next) = ((k + n - 1) % n, (k + 1) % n);
            if dented[prev] || dented[next] {
                continue;
            }
            let a = radii[prev] * Vec2::from_angle(angles[prev]);
            let b = radii[next] * Vec2::from_angle(angles[next]);
            let ray = Vec2::from_angle(angles[k]);
            let chord = b - a;
            // Distance t along the ray to the chord: cross(t ray - a, chord) = 0. A non-positive
            // denominator means the neighbours span half a turn or more: no chord to dent past.
            let denominator = cross(ray, chord);
            if denominator <= 0.0 {
                continue;
            }
            let t = cross(a, chord) / denominator;
            if t <= 0.0 {
                continue;
            }
            radii[k] = radii[k].min(t * rng.random_range(DENT_DEPTH));
            dented[k] = true;
            made += 1;
        }
    }

    /// Steps 3 and 4 (module docs): validate, normalise the inertia, stretch, rotate, scale to
    /// the sieve size, centre. `None` when the outline is invalid or not convex as required.
    fn finish(
        &self,
        outline: Vec<Vec2>,
        size: f64,
        target_elongation: f64,
        orientation: f64,
    ) -> Option<Stone> {
        let raw = Polygon::try_new(outline).ok()?;
        if self.shape.convex && !raw.is_convex() {
            return None;
        }
        let centroid = raw.centroid();
        let tensor = AreaTensor::of(&raw);
        let (lambda_major, lambda_minor, axis) = tensor.principal();
        if lambda_minor.is_nan() || lambda_minor <= 0.0 {
            return None;
        }
        // To principal axes (rotate by -axis), isotropic (scale by lambda^-1/2), stretched by the
        // target along x, then turned to the orientation.
        let to_axes = Vec2::from_angle(-axis);
        let scale = Vec2::new(target_elongation / lambda_major.sqrt(), 1.0 / lambda_minor.sqrt());
        let turn = Vec2::from_angle(orientation);
        let stretched: Vec<Vec2> = raw
            .vertices()
            .iter()
            .map(|v| turn.rotate(to_axes.rotate(*v - centroid) * scale))
            .collect();
        let width = min_feret_width_of_points(&stretched);
        if !(width > 0.0 && width.is_finite()) {
            return None;
        }
        let factor = size / width;
        let scaled: Vec<Vec2> = stretched.iter().map(|v| *v * factor).collect();
        let polygon = Polygon::try_new(scaled).ok()?;
        if self.shape.convex && !polygon.is_convex() {
            return None;
        }
        let (polygon, _) = polygon.centered();
        Some(Stone {
            polygon,
            sieve_size: size,
        })
    }
}

/// Second moments of area about the centroid, m^4: `xx = ∫ x^2 dA`, `yy = ∫ y^2 dA`,
/// `xy = ∫ x y dA` (`xx + yy` is the polar moment `J`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AreaTensor {
    /// `∫ x^2 dA` about the centroid.
    pub xx: f64,
    /// `∫ y^2 dA` about the centroid.
    pub yy: f64,
    /// `∫ x y dA` about the centroid.
    pub xy: f64,
}

impl AreaTensor {
    /// The tensor of a polygon about its centroid, exactly, by the triangle fan about the
    /// centroid: with `c_i = x_i y_{i+1} - x_{i+1} y_i`,
    /// `∫ x^2 = (1/12) sum c_i (x_i^2 + x_i x_{i+1} + x_{i+1}^2)` and
    /// `∫ x y = (1/24) sum c_i (x_i y_{i+1} + 2 x_i y_i + 2 x_{i+1} y_{i+1} + x_{i+1} y_i)`.
    pub fn of(polygon: &Polygon) -> Self {
        let c = polygon.centroid();
        let v = polygon.vertices();
        let n = v.len();
        let (mut xx, mut yy, mut xy) = (0.0, 0.0, 0.0);
        for i in 0..n {
            let a = v[i] - c;
            let b = v[(i + 1) % n] - c;
            let w = cross(a, b);
            xx += w * (a.x * a.x + a.x * b.x + b.x * b.x);
            yy += w * (a.y * a.y + a.y * b.y + b.y * b.y);
            xy += w * (a.x * b.y + 2.0 * a.x * a.y + 2.0 * b.x * b.y + b.x * a.y);
        }
        Self {
            xx: xx / 12.0,
            yy: yy / 12.0,
            xy: xy / 24.0,
        }
    }

    /// Eigenvalues (major, minor) and the angle of the major axis, rad.
    pub fn principal(&self) -> (f64, f64, f64) {
        let mean = 0.5 * (self.xx + self.yy);
        let half_difference = 0.5 * (self.xx - self.yy);
        let radius = half_difference.hypot(self.xy);
        let axis = 0.5 * self.xy.atan2(half_difference);
        (mean + radius, mean - radius, axis)
    }
}

/// Elongation of a polygon: `sqrt(lambda_max / lambda_min)` of its second-moment tensor of area
/// about the centroid, the aspect ratio of the ellipse with the same inertia (`a / b` for an
/// `a x b` rectangle, 1 for any regular polygon).
pub fn elongation(polygon: &Polygon) -> f64 {
    let (major, minor, _) = AreaTensor::of(polygon).principal();
    (major / minor).sqrt()
}

/// Minimum Feret (caliper) width of a polygon, m: the smallest distance between two parallel
/// lines enclosing it. It is attained with one line through an edge of the convex hull, so it is
/// the minimum over hull edges of the largest distance of a hull vertex from the edge's line.
/// A stone passes a sieve of opening `s` when this width is `<= s`.
pub fn min_feret_width(polygon: &Polygon) -> f64 {
    min_feret_width_of_points(polygon.vertices())
}

/// [`min_feret_width`] of a point set; 0 for fewer than three non-collinear points.
fn min_feret_width_of_points(points: &[Vec2]) -> f64 {
    let hull = convex_hull(points);
    let n = hull.len();
    if n < 3 {
        return 0.0;
    }
    (0..n)
        .map(|i| {
            let origin = hull[i];
            let direction = (hull[(i + 1) % n] - origin).normalize();
            hull.iter()
                .map(|p| cross(direction, *p - origin))
                .fold(0.0, f64::max)
        })
        .fold(f64::INFINITY, f64::min)
}

/// Sieve analysis of stones: percent of the total area (mass at constant density and
/// thickness) passing each sieve opening (m), by sieve size.
pub fn sieve_analysis_of(stones: &[Stone], sieves: &[f64]) -> Result<Vec<f64>, SieveAnalysisError> {
    let sizes: Vec<f64> = stones.iter().map(Stone::sieve_size).collect();
    let areas: Vec<f64> = stones.iter().map(Stone::area).collect();
    sieve_analysis(&sizes, &areas, sieves)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn rectangle_width_elongation_and_tensor() {
        let r = Polygon::rectangle(3.0, 1.0).unwrap();
        assert_relative_eq!(min_feret_width(&r), 1.0, epsilon = 1e-14);
        assert_relative_eq!(elongation(&r), 3.0, epsilon = 1e-12);
        let t = AreaTensor::of(&r);
        assert_relative_eq!(t.xx + t.yy, r.second_moment(), epsilon = 1e-13);
        // integral of x^2 over a 3 x 1 rectangle: h w^3 / 12.
        assert_relative_eq!(t.xx, 27.0 / 12.0, epsilon = 1e-13);
        assert_relative_eq!(t.xy, 0.0, epsilon = 1e-13);
    }

    #[test]
    fn rotated_square_tensor_is_isotropic_and_triangle_width_is_its_height() {
        let sq = Polygon::regular(4, 1.0).unwrap();
        assert_relative_eq!(elongation(&sq), 1.0, epsilon = 1e-12);
        assert_relative_eq!(min_feret_width(&sq), 2f64.sqrt(), epsilon = 1e-14);
        let tri = Polygon::try_new(vec![
            Vec2::new(0.0, 0.0),
            Vec2::new(4.0, 0.0),
            Vec2::new(1.0, 1.0),
        ])
        .unwrap();
        // The shortest altitude is the one onto the longest side.
        assert_relative_eq!(min_feret_width(&tri), 1.0, epsilon = 1e-14);
        // Product of inertia of a triangle about the origin: (A/12)(sum x_i y_i + 9 cx cy);
        // about the centroid (5/3, 1/3) subtract A cx cy (parallel axes).
        let a = 2.0;
        let (cx, cy) = (5.0 / 3.0, 1.0 / 3.0);
        let sum_xy = 1.0; // only (1, 1) contributes
        let expected = a / 12.0 * (sum_xy + 9.0 * cx * cy) - a * cx * cy;
        assert_relative_eq!(AreaTensor::of(&tri).xy, expected, epsilon = 1e-13);
    }

    #[test]
    // Empty ranges are the point: they must be rejected.
    #[allow(clippy::reversed_empty_ranges)]
    fn bad_shape_params_have_their_errors() {
        assert_eq!(
            ShapeParams::try_new(2..=6, 1.0..=2.0, 0.5, true),
            Err(ShapeError::TooFewVertices { min: 2 })
        );
        assert_eq!(
            ShapeParams::try_new(3..=6, 1.0..=2.0, 0.5, false),
            Err(ShapeError::NonConvexNeedsFourVertices { min: 3 })
        );
        assert_eq!(
            ShapeParams::try_new(7..=6, 1.0..=2.0, 0.5, true),
            Err(ShapeError::EmptyVertexRange { min: 7, max: 6 })
        );
        assert_eq!(
            ShapeParams::try_new(5..=1000, 1.0..=2.0, 0.5, true),
            Err(ShapeError::TooManyVertices { max: 1000 })
        );
        assert!(matches!(
            ShapeParams::try_new(5..=6, 0.9..=2.0, 0.5, true),
            Err(ShapeError::InvalidElongation { .. })
        ));
        assert!(matches!(
            ShapeParams::try_new(5..=6, 2.0..=1.5, 0.5, true),
            Err(ShapeError::InvalidElongation { .. })
        ));
        assert!(matches!(
            ShapeParams::try_new(5..=6, 1.0..=f64::INFINITY, 0.5, true),
            Err(ShapeError::InvalidElongation { .. })
        ));
        assert!(matches!(
            ShapeParams::try_new(5..=6, 1.0..=2.0, 1.5, true),
            Err(ShapeError::InvalidIrregularity { .. })
        ));
        assert!(matches!(
            ShapeParams::try_new(5..=6, 1.0..=2.0, f64::NAN, true),
            Err(ShapeError::InvalidIrregularity { .. })
        ));
        assert!(ShapeParams::default().non_convex().is_ok());
    }

    #[test]
    fn stone_meets_its_targets() {
        let shape = ShapeParams::try_new(6..=6, 1.5..=1.5, 0.3, true).unwrap();
        let generator = StoneGenerator::new(GradingCurve::arema_no4_midpoints(), shape);
        for stone in generator.generate_sample(50, 3) {
            assert_eq!(stone.polygon().len(), 6);
            assert_relative_eq!(stone.elongation(), 1.5, max_relative = 1e-9);
            assert_relative_eq!(
                min_feret_width(stone.polygon()),
                stone.sieve_size(),
                max_relative = 1e-12
            );
            assert!(stone.polygon().centroid().length() < 1e-12 * stone.sieve_size());
            assert_relative_eq!(stone.mass(2700.0, 0.1), 270.0 * stone.area());
        }
    }
}
