//! Grading curves (sieve sizes and percent passing by mass), grading bands such as AREMA No. 4,
//! sieve analysis of a sample, and drawing stone sizes so that a sample follows a curve.
//!
//! # Interpolation between sieves
//!
//! Between two sieves `a < b` the percent passing is taken as linear in `ln(size)`, the usual
//! reading of a grading chart drawn on a logarithmic size axis:
//! `P(s) = P(a) + (P(b) - P(a)) ln(s / a) / ln(b / a)`. Inside an interval the mass is therefore
//! spread uniformly over `ln(size)`.
//!
//! # The pan (mass below the smallest sieve)
//!
//! A curve whose smallest sieve passes more than 0 % (AREMA No. 4 passes up to 5 % at 3/8") has
//! material below that sieve. It is placed, with the same log-linear rule, between the smallest
//! sieve `s_0` and a *minimum size* at which 0 % passes: `s_0 * DEFAULT_PAN_RATIO` unless set with
//! [`GradingCurve::with_minimum_size`].
//!
//! # Drawing sizes by number so that the mass follows the curve
//!
//! A grading curve is a distribution of *mass*; a generator makes stones one at a time, i.e. it
//! samples by *number*. In the 2D model the mass of a stone is `density * thickness * area` and
//! its area is `c * s^2`, with `s` its sieve size and `c` a shape factor that does not depend on
//! `s` (the shape statistics are the same in every size class). So the expected mass of a stone
//! of size `s` is proportional to `s^2`.
//!
//! Inside an interval `[a, b]` the mass density per unit `ln s` is uniform, so the mass density
//! per unit `s` is proportional to `1/s` and the *number* density to `s^-3`. Drawn from
//! `f(s) ∝ s^-3` on `[a, b]`, a stone has the mean square size
//!
//! ```text
//! E[s^2] = ∫ s^-1 ds / ∫ s^-3 ds = 2 ln(b/a) a^2 b^2 / (b^2 - a^2)
//! ```
//!
//! and the interval is chosen with probability proportional to its mass fraction divided by
//! `E[s^2]` (the expected number of stones needed to carry that mass). The expected mass
//! fraction of every interval, and of every sub-interval, is then exactly the curve's. A size is
//! drawn in two steps: the interval by its number weight, then `s` by inverting the cumulative
//! distribution of `s^-3`: `s = (a^-2 - u (a^-2 - b^-2))^(-1/2)`, `u` uniform in `[0, 1)`.

use rand::{Rng, RngExt};
use thiserror::Error;

/// Ratio of the default minimum size to the smallest sieve, for curves whose smallest sieve
/// passes more than 0 %: the pan holds stones between half the smallest opening and the opening.
pub const DEFAULT_PAN_RATIO: f64 = 0.5;

/// Tolerance, in percent, on "the largest sieve passes 100 %".
const FULL_TOLERANCE: f64 = 1e-9;

/// The AREMA No. 4 grading band, as `(sieve opening mm, lower %, upper %)`: 2" (50.8 mm) 100;
/// 1 1/2" (38.1) 90-100; 1" (25.4) 20-55; 3/4" (19.0) 0-15; 3/8" (9.5) 0-5.
pub const AREMA_NO4_MM: [(f64, f64, f64); 5] = [
    (9.5, 0.0, 5.0),
    (19.0, 0.0, 15.0),
    (25.4, 20.0, 55.0),
    (38.1, 90.0, 100.0),
    (50.8, 100.0, 100.0),
];

/// Why a grading curve or band is invalid. Each variant names the offending sieve.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum GradingError {
    /// No sieve was given.
    #[error("a grading needs at least one sieve")]
    NoSieves,
    /// The size and percent lists have different lengths.
    #[error("{sizes} sieve sizes but {percents} percentages")]
    LengthMismatch {
        /// Number of sizes.
        sizes: usize,
        /// Number of percentages.
        percents: usize,
    },
    /// A sieve size is zero, negative, NaN or infinite.
    #[error("sieve {index} has size {size} m: sizes must be positive and finite")]
    InvalidSize {
        /// Index of the sieve.
        index: usize,
        /// Its size, m.
        size: f64,
    },
    /// Sieve sizes do not strictly increase.
    #[error("sieve {index} ({size} m) is not larger than the sieve before it ({previous} m)")]
    SizesNotIncreasing {
        /// Index of the sieve.
        index: usize,
        /// Its size, m.
        size: f64,
        /// Size of sieve `index - 1`, m.
        previous: f64,
    },
    /// A percentage is outside `[0, 100]` or NaN.
    #[error("sieve {index} ({size} m): {percent} % is outside [0, 100]")]
    PercentOutOfRange {
        /// Index of the sieve.
        index: usize,
        /// Its size, m.
        size: f64,
        /// The percentage.
        percent: f64,
    },
    /// The percent passing decreases with size.
    #[error("sieve {index} ({size} m) passes {percent} %, less than the {previous} % of the smaller sieve")]
    PercentDecreasing {
        /// Index of the sieve.
        index: usize,
        /// Its size, m.
        size: f64,
        /// Its percentage.
        percent: f64,
        /// Percentage of sieve `index - 1`.
        previous: f64,
    },
    /// The largest sieve does not pass everything.
    #[error("the largest sieve {index} ({size} m) passes {percent} %, not 100 %")]
    LargestNotFull {
        /// Index of the largest sieve.
        index: usize,
        /// Its size, m.
        size: f64,
        /// Its percentage.
        percent: f64,
    },
    /// The minimum size is not positive, not finite, or not below the smallest sieve.
    #[error("minimum size {size} m must be positive and below the smallest sieve ({smallest} m)")]
    InvalidMinimumSize {
        /// The minimum size given, m.
        size: f64,
        /// The smallest sieve, m.
        smallest: f64,
    },
    /// A band's lower limit is above its upper limit.
    #[error("sieve {index} ({size} m): lower limit {lower} % is above upper limit {upper} %")]
    BandLimitsCrossed {
        /// Index of the sieve.
        index: usize,
        /// Its size, m.
        size: f64,
        /// Lower limit, %.
        lower: f64,
        /// Upper limit, %.
        upper: f64,
    },
}

/// Why a sieve analysis cannot be made.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum SieveAnalysisError {
    /// The size and mass lists have different lengths.
    #[error("{sizes} stone sizes but {masses} masses")]
    LengthMismatch {
        /// Number of sizes.
        sizes: usize,
        /// Number of masses.
        masses: usize,
    },
    /// A stone size is negative, NaN or infinite.
    #[error("stone {index} has size {size} m: sizes must be finite and non-negative")]
    InvalidStoneSize {
        /// Index of the stone.
        index: usize,
        /// Its size, m.
        size: f64,
    },
    /// A stone mass is negative, NaN or infinite.
    #[error("stone {index} has mass {mass}: masses must be finite and non-negative")]
    InvalidMass {
        /// Index of the stone.
        index: usize,
        /// Its mass.
        mass: f64,
    },
    /// A sieve opening is not positive and finite.
    #[error("sieve {index} has opening {size} m: openings must be positive and finite")]
    InvalidSieve {
        /// Index of the sieve.
        index: usize,
        /// Its opening, m.
        size: f64,
    },
    /// The total mass is zero (no stones, or all massless).
    #[error("the sample has zero total mass")]
    ZeroTotalMass,
}

/// Checks sizes (positive, finite, strictly increasing) and one percent column (in `[0, 100]`,
/// non-decreasing with size).
fn validate_columns(sizes: &[f64], percents: &[f64]) -> Result<(), GradingError> {
    if sizes.is_empty() {
        return Err(GradingError::NoSieves);
    }
    if sizes.len() != percents.len() {
        return Err(GradingError::LengthMismatch {
            sizes: sizes.len(),
            percents: percents.len(),
        });
    }
    for (index, (&size, &percent)) in sizes.iter().zip(percents).enumerate() {
        if !(size.is_finite() && size > 0.0) {
            return Err(GradingError::InvalidSize { index, size });
        }
        if index > 0 && size <= sizes[index - 1] {
            return Err(GradingError::SizesNotIncreasing {
                index,
                size,
                previous: sizes[index - 1],
            });
        }
        if !(0.0..=100.0).contains(&percent) {
            return Err(GradingError::PercentOutOfRange { index, size, percent });
        }
        if index > 0 && percent < percents[index - 1] {
            return Err(GradingError::PercentDecreasing {
                index,
                size,
                percent,
                previous: percents[index - 1],
            });
        }
    }
    Ok(())
}

/// One sieve interval `[lower, upper]` with its share of the mass and its cumulative number
/// probability (for drawing an interval by number, see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Interval {
    lower: f64,
    upper: f64,
    mass_fraction: f64,
    cumulative_number: f64,
}

/// A validated grading curve: sieve openings (m, strictly increasing) and the percent of the mass
/// passing each, non-decreasing, 100 % at the largest sieve.
#[derive(Debug, Clone, PartialEq)]
pub struct GradingCurve {
    sizes: Vec<f64>,
    percent_passing: Vec<f64>,
    minimum_size: f64,
    intervals: Vec<Interval>,
}

impl GradingCurve {
    /// A curve from sieve openings in metres and percent passing by mass.
    ///
    /// Fails with a [`GradingError`] naming the sieve when a size is not positive and finite,
    /// the sizes do not strictly increase, a percentage is outside `[0, 100]` or decreases, or the
    /// largest sieve does not pass 100 %.
    pub fn try_new(sizes: Vec<f64>, percent_passing: Vec<f64>) -> Result<Self, GradingError> {
        validate_columns(&sizes, &percent_passing)?;
        let last = sizes.len() - 1;
        if (percent_passing[last] - 100.0).abs() > FULL_TOLERANCE {
            return Err(GradingError::LargestNotFull {
                index: last,
                size: sizes[last],
                percent: percent_passing[last],
            });
        }
        let minimum_size = sizes[0] * DEFAULT_PAN_RATIO;
        let mut curve = Self {
            sizes,
            percent_passing,
            minimum_size,
            intervals: Vec::new(),
        };
        curve.intervals = curve.build_intervals();
        Ok(curve)
    }

    /// A curve from sieve openings in millimetres (converted to metres) and percent passing.
    pub fn try_from_mm(sizes_mm: &[f64], percent_passing: &[f64]) -> Result<Self, GradingError> {
        Self::try_new(
            sizes_mm.iter().map(|s| s * 1e-3).collect(),
            percent_passing.to_vec(),
        )
    }

    /// The AREMA No. 4 curve through the mid-points of the band (100, 95, 37.5, 7.5, 2.5 % at
    /// 50.8, 38.1, 25.4, 19.0, 9.5 mm).
    pub fn arema_no4_midpoints() -> Self {
        GradingBand::arema_no4()
            .midpoint_curve()
            .expect("the AREMA No. 4 constants end at 100-100 %, so their mid-points are a curve")
    }

    /// The same curve with the pan (see the module docs) reaching down to `size` m instead of
    /// `DEFAULT_PAN_RATIO` times the smallest sieve. Only matters when the smallest sieve passes
    /// more than 0 %.
    pub fn with_minimum_size(mut self, size: f64) -> Result<Self, GradingError> {
        if !(size.is_finite() && size > 0.0 && size < self.sizes[0]) {
            return Err(GradingError::InvalidMinimumSize {
                size,
                smallest: self.sizes[0],
            });
        }
        self.minimum_size = size;
        self.intervals = self.build_intervals();
        Ok(self)
    }

    /// The intervals that hold mass, with their number weights (module docs).
    fn build_intervals(&self) -> Vec<Interval> {
        let mut points: Vec<(f64, f64)> = Vec::with_capacity(self.sizes.len() + 1);
        if self.percent_passing[0] > 0.0 {
            points.push((self.minimum_size, 0.0));
        }
        points.extend(
            self.sizes
                .iter()
                .copied()
                .zip(self.percent_passing.iter().copied()),
        );
        let mut intervals: Vec<Interval> = points
            .windows(2)
            .filter(|w| w[1].1 > w[0].1)
            .map(|w| Interval {
                lower: w[0].0,
                upper: w[1].0,
                mass_fraction: (w[1].1 - w[0].1) / 100.0,
                cumulative_number: 0.0,
            })
            .collect();
        let mut total = 0.0;
        for interval in &mut intervals {
            total += interval.mass_fraction / mean_square_size(interval.lower, interval.upper);
            interval.cumulative_number = total;
        }
        for interval in &mut intervals {
            interval.cumulative_number /= total;
        }
        intervals
    }

    /// Sieve openings, m, increasing.
    pub fn sizes(&self) -> &[f64] {
        &self.sizes
    }

    /// Percent passing each sieve.
    pub fn percent_passing(&self) -> &[f64] {
        &self.percent_passing
    }

    /// Size at which 0 % passes, m: the lower end of the first interval holding mass.
    pub fn minimum_size(&self) -> f64 {
        self.intervals.first().map_or(self.minimum_size, |i| i.lower)
    }

    /// The largest sieve, m: every stone passes it.
    pub fn maximum_size(&self) -> f64 {
        self.sizes[self.sizes.len() - 1]
    }

    /// Percent passing a sieve of opening `size` m, interpolated linearly in `ln(size)` between
    /// sieves (and through the pan below the smallest sieve); 0 below the minimum size, 100 above
    /// the largest sieve.
    pub fn percent_passing_at(&self, size: f64) -> f64 {
        if size.is_nan() || size <= self.minimum_size() {
            return 0.0;
        }
        let mut below = 0.0;
        for interval in &self.intervals {
            if size <= interval.upper {
                if size <= interval.lower {
                    return 100.0 * below;
                }
                let t = (size / interval.lower).ln() / (interval.upper / interval.lower).ln();
                return 100.0 * (below + t * interval.mass_fraction);
            }
            below += interval.mass_fraction;
        }
        100.0
    }

    /// Draws one stone size, m, by number, such that a sample's mass distribution follows the
    /// curve when stone mass is proportional to `size^2` (module docs).
    pub fn sample_size<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        let pick: f64 = rng.random();
        // Construction guarantees at least one interval (the largest sieve passes 100 %, so
        // some interval, possibly the pan, holds mass).
        let chosen = self
            .intervals
            .iter()
            .position(|i| pick < i.cumulative_number)
            .unwrap_or(self.intervals.len() - 1);
        let interval = self.intervals[chosen];
        let u: f64 = rng.random();
        let (a2, b2) = (interval.lower.powi(-2), interval.upper.powi(-2));
        let size = (a2 - u * (a2 - b2)).powf(-0.5);
        size.clamp(interval.lower, interval.upper)
    }
}

/// Mean of `s^2` under the number density `s^-3` on `[a, b]`: `2 ln(b/a) a^2 b^2 / (b^2 - a^2)`.
fn mean_square_size(a: f64, b: f64) -> f64 {
    2.0 * (b / a).ln() * a * a * b * b / (b * b - a * a)
}

/// A grading band: for each sieve (m, strictly increasing) a lower and an upper limit of the
/// percent passing, each non-decreasing with size, lower <= upper.
#[derive(Debug, Clone, PartialEq)]
pub struct GradingBand {
    sizes: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl GradingBand {
    /// A band from sieve openings in metres and the lower and upper percent passing limits.
    pub fn try_new(sizes: Vec<f64>, lower: Vec<f64>, upper: Vec<f64>) -> Result<Self, GradingError> {
        validate_columns(&sizes, &lower)?;
        validate_columns(&sizes, &upper)?;
        for (index, ((&size, &lo), &hi)) in sizes.iter().zip(&lower).zip(&upper).enumerate() {
            if lo > hi {
                return Err(GradingError::BandLimitsCrossed {
                    index,
                    size,
                    lower: lo,
                    upper: hi,
                });
            }
        }
        Ok(Self { sizes, lower, upper })
    }

    /// The AREMA No. 4 band ([`AREMA_NO4_MM`]).
    pub fn arema_no4() -> Self {
        Self {
            sizes: AREMA_NO4_MM.iter().map(|r| r.0 * 1e-3).collect(),
            lower: AREMA_NO4_MM.iter().map(|r| r.1).collect(),
            upper: AREMA_NO4_MM.iter().map(|r| r.2).collect(),
        }
    }

    /// Sieve openings, m.
    pub fn sizes(&self) -> &[f64] {
        &self.sizes
    }

    /// Lower limits, %.
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// Upper limits, %.
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// The curve through the mid-points of the band; fails if the largest sieve's mid-point is
    /// not 100 %.
    pub fn midpoint_curve(&self) -> Result<GradingCurve, GradingError> {
        GradingCurve::try_new(
            self.sizes.clone(),
            self.lower
                .iter()
                .zip(&self.upper)
                .map(|(lo, hi)| 0.5 * (lo + hi))
                .collect(),
        )
    }

    /// Indices of the sieves at which `percent_passing` (one value per sieve of the band) falls
    /// outside `[lower, upper]`. A list of the wrong length is reported as all sieves failing.
    pub fn violations(&self, percent_passing: &[f64]) -> Vec<usize> {
        if percent_passing.len() != self.sizes.len() {
            return (0..self.sizes.len()).collect();
        }
        (0..self.sizes.len())
            .filter(|&i| !(self.lower[i]..=self.upper[i]).contains(&percent_passing[i]))
            .collect()
    }

    /// Whether `percent_passing` (one value per sieve) lies inside the band at every sieve.
    pub fn contains(&self, percent_passing: &[f64]) -> bool {
        self.violations(percent_passing).is_empty()
    }
}

/// Sieve analysis: the percent of the total mass passing each sieve, a stone passing a sieve of
/// opening `s` when its size is `<= s`. `sizes` (m) and `masses` (any unit) are per stone; the
/// sieves (m) may come in any order and the result follows it.
pub fn sieve_analysis(sizes: &[f64], masses: &[f64], sieves: &[f64]) -> Result<Vec<f64>, SieveAnalysisError> {
    if sizes.len() != masses.len() {
        return Err(SieveAnalysisError::LengthMismatch {
            sizes: sizes.len(),
            masses: masses.len(),
        });
    }
    if let Some((index, &size)) = sizes
        .iter()
        .enumerate()
        .find(|(_, s)| !(s.is_finite() && **s >= 0.0))
    {
        return Err(SieveAnalysisError::InvalidStoneSize { index, size });
    }
    if let Some((index, &mass)) = masses
        .iter()
        .enumerate()
        .find(|(_, m)| !(m.is_finite() && **m >= 0.0))
    {
        return Err(SieveAnalysisError::InvalidMass { index, mass });
    }
    if let Some((index, &size)) = sieves
        .iter()
        .enumerate()
        .find(|(_, s)| !(s.is_finite() && **s > 0.0))
    {
        return Err(SieveAnalysisError::InvalidSieve { index, size });
    }
    let total: f64 = masses.iter().sum();
    if total <= 0.0 {
        return Err(SieveAnalysisError::ZeroTotalMass);
    }
    Ok(sieves
        .iter()
        .map(|&opening| {
            let passing: f64 = sizes
                .iter()
                .zip(masses)
                .filter(|(s, _)| **s <= opening)
                .map(|(_, m)| m)
                .sum();
            100.0 * passing / total
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use rand::SeedableRng;
    use rand_pcg::Pcg64Mcg;

    #[test]
    fn arema_midpoints_and_interpolation() {
        let curve = GradingCurve::arema_no4_midpoints();
        assert_eq!(curve.percent_passing(), &[2.5, 7.5, 37.5, 95.0, 100.0]);
        for (s, p) in curve.sizes().iter().zip(curve.percent_passing()) {
            assert_relative_eq!(curve.percent_passing_at(*s), *p, epsilon = 1e-9);
        }
        // Half-way in ln(size) between 25.4 and 38.1 mm.
        let mid = (25.4e-3f64 * 38.1e-3).sqrt();
        assert_relative_eq!(curve.percent_passing_at(mid), 66.25, epsilon = 1e-9);
        assert_relative_eq!(curve.minimum_size(), 4.75e-3, epsilon = 1e-15);
        assert_eq!(curve.percent_passing_at(1e-3), 0.0);
        assert_eq!(curve.percent_passing_at(0.1), 100.0);
    }

    #[test]
    fn mean_square_size_matches_quadrature() {
        let (a, b) = (0.02, 0.035);
        let n = 200_000;
        let (mut num, mut den) = (0.0, 0.0);
        for k in 0..n {
            let s = a + (b - a) * (k as f64 + 0.5) / n as f64;
            num += s.powi(-1);
            den += s.powi(-3);
        }
        assert_relative_eq!(mean_square_size(a, b), num / den, max_relative = 1e-9);
    }

    #[test]
    fn sampled_mass_follows_the_curve_in_every_interval() {
        // Mass proportional to size^2, many samples: the mass fraction between consecutive
        // points of the curve must match within sampling noise.
        let curve = GradingCurve::try_from_mm(&[10.0, 20.0, 40.0], &[0.0, 30.0, 100.0]).unwrap();
        let mut rng = Pcg64Mcg::seed_from_u64(7);
        let sizes: Vec<f64> = (0..200_000).map(|_| curve.sample_size(&mut rng)).collect();
        let masses: Vec<f64> = sizes.iter().map(|s| s * s).collect();
        let sieves = [0.01, 0.015, 0.02, 0.03, 0.04];
        let passing = sieve_analysis(&sizes, &masses, &sieves).unwrap();
        for (s, p) in sieves.iter().zip(&passing) {
            assert!(
                (p - curve.percent_passing_at(*s)).abs() < 0.6,
                "sieve {s}: {p} vs {}",
                curve.percent_passing_at(*s)
            );
        }
        assert!(sizes.iter().all(|s| (0.01..=0.04).contains(s)));
    }

    #[test]
    fn each_bad_curve_has_its_error() {
        let mm = GradingCurve::try_from_mm;
        assert_eq!(mm(&[], &[]), Err(GradingError::NoSieves));
        assert_eq!(
            mm(&[1.0, 2.0], &[100.0]),
            Err(GradingError::LengthMismatch {
                sizes: 2,
                percents: 1
            })
        );
        assert!(matches!(
            mm(&[1.0, -2.0], &[0.0, 100.0]),
            Err(GradingError::InvalidSize { index: 1, .. })
        ));
        assert!(matches!(
            mm(&[1.0, f64::NAN], &[0.0, 100.0]),
            Err(GradingError::InvalidSize { index: 1, .. })
        ));
        assert!(matches!(
            mm(&[1.0, 3.0, 2.0], &[0.0, 50.0, 100.0]),
            Err(GradingError::SizesNotIncreasing { index: 2, .. })
        ));
        assert!(matches!(
            mm(&[1.0, 2.0], &[-1.0, 100.0]),
            Err(GradingError::PercentOutOfRange { index: 0, .. })
        ));
        assert!(matches!(
            mm(&[1.0, 2.0, 3.0], &[50.0, 40.0, 100.0]),
            Err(GradingError::PercentDecreasing { index: 1, .. })
        ));
        assert!(matches!(
            mm(&[1.0, 2.0], &[0.0, 90.0]),
            Err(GradingError::LargestNotFull { index: 1, .. })
        ));
        let ok = mm(&[10.0, 20.0], &[10.0, 100.0]).unwrap();
        assert!(matches!(
            ok.clone().with_minimum_size(0.02),
            Err(GradingError::InvalidMinimumSize { .. })
        ));
        assert_relative_eq!(ok.with_minimum_size(0.002).unwrap().minimum_size(), 0.002);
    }

    #[test]
    fn band_validation_and_membership() {
        let band = GradingBand::arema_no4();
        assert!(band.contains(&[2.5, 7.5, 37.5, 95.0, 100.0]));
        assert_eq!(band.violations(&[6.0, 7.5, 37.5, 80.0, 100.0]), vec![0, 3]);
        assert!(matches!(
            GradingBand::try_new(vec![0.01, 0.02], vec![0.0, 60.0], vec![50.0, 40.0]),
            Err(GradingError::PercentDecreasing { index: 1, .. })
        ));
        assert!(matches!(
            GradingBand::try_new(vec![0.01, 0.02], vec![10.0, 100.0], vec![5.0, 100.0]),
            Err(GradingError::BandLimitsCrossed { index: 0, .. })
        ));
        let open = GradingBand::try_new(vec![0.01, 0.02], vec![0.0, 80.0], vec![10.0, 90.0]).unwrap();
        assert!(matches!(
            open.midpoint_curve(),
            Err(GradingError::LargestNotFull { index: 1, .. })
        ));
    }

    #[test]
    fn sieve_analysis_rejects_bad_samples() {
        assert!(matches!(
            sieve_analysis(&[0.01], &[1.0, 2.0], &[0.02]),
            Err(SieveAnalysisError::LengthMismatch { .. })
        ));
        assert!(matches!(
            sieve_analysis(&[0.01, -0.01], &[1.0, 2.0], &[0.02]),
            Err(SieveAnalysisError::InvalidStoneSize { index: 1, .. })
        ));
        assert!(matches!(
            sieve_analysis(&[0.01], &[f64::INFINITY], &[0.02]),
            Err(SieveAnalysisError::InvalidMass { index: 0, .. })
        ));
        assert!(matches!(
            sieve_analysis(&[0.01], &[1.0], &[0.02, 0.0]),
            Err(SieveAnalysisError::InvalidSieve { index: 1, .. })
        ));
        assert_eq!(
            sieve_analysis(&[], &[], &[0.02]),
            Err(SieveAnalysisError::ZeroTotalMass)
        );
        let p = sieve_analysis(&[0.01, 0.02, 0.03], &[1.0, 1.0, 2.0], &[0.025, 0.01]).unwrap();
        assert_eq!(p, vec![50.0, 25.0]);
    }
}
