//! The explicit method's own restitution, and a normal dashpot fitted to it.
//!
//! [`crate::material`] fits the dashpot to a requested restitution for the continuous law. The
//! explicit integrator (symplectic Euler with the dashpot on the lagged velocity,
//! docs/dynamics.md section 7) does not integrate that law exactly: in the time and penetration
//! scaling of [`crate::material`] (`H = h omega0`), one contact is the map
//!
//! ```text
//! f_n     = max(0, x_n + min(2 zeta v_n, kappa x_n))   while x_n > 0 (0 outside),
//! v_{n+1} = v_n - H f_n,
//! x_{n+1} = x_n + H v_{n+1},
//! ```
//!
//! entered at `x_0 = -phase H`, `v_0 = 1`, and left when `x_n <= 0` again, with `e = -v`. Its
//! restitution depends on `H` and on where within a step the vertex arrives (`phase`): at
//! `zeta = 0.824` (the law's `e = 0.3`) the mean over phases is 0.3029 at `H = 0.1`, 0.307 at
//! 0.2 and 0.338 at 0.5 (the dashpot lags, so it removes less energy the larger the step).
//! [`StepFittedDamping`] tabulates, over `H`, the damping ratio whose mean restitution over
//! [`ENTRY_PHASES`] equally spaced phases is the requested one, so that each element, sized
//! with its own `H = h sqrt(k_n / m_eff)`, rebounds as the scene asks at the step actually used.
//!
//! The map cannot give every restitution at every step: as `zeta` grows its mean restitution
//! falls to a floor and then rises again (the lagged dashpot over-corrects), and the floor rises
//! with `H` (about 0.21 at `H = 0.3`, 0.33 at 0.5, 0.45 at 0.7). Where the requested value is
//! below the floor the table holds the damping ratio of the floor, the closest the map comes,
//! and [`StepFittedDamping::reached`] says so.

use crate::material::{RestitutionOutOfRange, damping_ratio_for_restitution};

/// Entry phases the mean restitution of the map is taken over (midpoints of equal intervals).
pub const ENTRY_PHASES: usize = 16;

/// Spacing of the table in `H = h omega0`.
pub const H_OMEGA_SPACING: f64 = 0.025;

/// The largest `H` tabulated; beyond it the table's last value holds (the explicit step is then
/// within a factor 1.4 of its undamped stability limit `H = 2`, which the scene's automatic step
/// never comes near).
pub const LARGEST_TABULATED_H_OMEGA: f64 = 1.0;

/// Damping ratios scanned for the floor of the map's restitution at one `H`.
const FLOOR_SCAN_POINTS: usize = 32;

/// The restitution of one impact under the explicit map (module docs) with damping ratio `zeta`,
/// dashpot cap `cap`, scaled step `h_omega > 0`, entered at `phase` (0..1) of a step.
pub fn explicit_map_restitution_at_phase(zeta: f64, cap: f64, h_omega: f64, phase: f64) -> f64 {
    let mut x = -phase * h_omega;
    let mut v = 1.0_f64;
    let mut touched = false;
    // A contact lasts at most a few `1 / omega0` (module docs of `material`); the bound only
    // stops a map that does not end (unstable steps).
    let most_steps = (100.0 / h_omega) as usize + 100;
    for _ in 0..most_steps {
        let f = if x > 0.0 {
            touched = true;
            (x + (2.0 * zeta * v).min(cap * x)).max(0.0)
        } else if touched {
            return -v;
        } else {
            0.0
        };
        v -= h_omega * f;
        x += h_omega * v;
    }
    f64::INFINITY
}

/// The mean restitution of the explicit map over [`ENTRY_PHASES`] entry phases.
pub fn explicit_map_restitution(zeta: f64, cap: f64, h_omega: f64) -> f64 {
    let n = ENTRY_PHASES as f64;
    (0..ENTRY_PHASES)
        .map(|i| explicit_map_restitution_at_phase(zeta, cap, h_omega, (i as f64 + 0.5) / n))
        .sum::<f64>()
        / n
}

/// The largest damping ratio at which the explicit map is stable at `h_omega`:
/// `H = 2 (sqrt(1 + zeta^2) - zeta)` solved for `zeta`.
fn largest_stable_damping_ratio(h_omega: f64) -> f64 {
    (1.0 - h_omega * h_omega / 4.0) / h_omega
}

/// A normal damping ratio fitted, over the scaled step `H = h omega0`, so that the explicit map
/// gives a requested restitution (module docs).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
pub struct StepFittedDamping {
    /// The restitution it is fitted to.
    restitution: f64,
    /// Damping ratios at `H = i H_OMEGA_SPACING`; entry 0 is the continuous law's.
    damping_ratios: Vec<f64>,
    /// Whether the map reaches the restitution at each `H` (false: the floor's damping ratio).
    reached: Vec<bool>,
}

impl StepFittedDamping {
    /// The table for restitution `e` under dashpot cap `cap`.
    pub fn fit(e: f64, cap: f64) -> Result<Self, RestitutionOutOfRange> {
        let continuous = damping_ratio_for_restitution(e, cap)?;
        let nodes = (LARGEST_TABULATED_H_OMEGA / H_OMEGA_SPACING).round() as usize;
        let mut damping_ratios = vec![continuous];
        let mut reached = vec![true];
        for i in 1..=nodes {
            let h_omega = i as f64 * H_OMEGA_SPACING;
            let (zeta, ok) = fit_at(e, cap, h_omega);
            damping_ratios.push(zeta);
            reached.push(ok);
        }
        Ok(Self {
            restitution: e,
            damping_ratios,
            reached,
        })
    }

    /// The restitution it is fitted to.
    pub fn restitution(&self) -> f64 {
        self.restitution
    }

    /// The damping ratio for scaled step `h_omega >= 0`, interpolated linearly between the
    /// table's nodes, its last value beyond them.
    pub fn damping_ratio(&self, h_omega: f64) -> f64 {
        let s = (h_omega / H_OMEGA_SPACING).max(0.0);
        let last = self.damping_ratios.len() - 1;
        let i = s.floor() as usize;
        if i >= last {
            return self.damping_ratios[last];
        }
        let w = s - i as f64;
        (1.0 - w) * self.damping_ratios[i] + w * self.damping_ratios[i + 1]
    }

    /// The scaled step `H = h sqrt(k_n / m)` of a contact of stiffness `normal_stiffness` (N/m)
    /// whose dashpot is sized with `mass` (kg), stepped at `step` (s).
    pub fn scaled_step(step: f64, normal_stiffness: f64, mass: f64) -> f64 {
        step * (normal_stiffness / mass).sqrt()
    }

    /// Whether the map reaches the restitution at `h_omega` (at both neighbouring nodes).
    pub fn reached(&self, h_omega: f64) -> bool {
        let s = (h_omega / H_OMEGA_SPACING).max(0.0);
        let last = self.reached.len() - 1;
        let i = (s.floor() as usize).min(last);
        self.reached[i] && self.reached[(i + 1).min(last)]
    }
}

/// The damping ratio at one `h_omega`: by bisection below the floor's damping ratio, where the
/// map's mean restitution falls monotonically; the floor's own when `e` is below it.
fn fit_at(e: f64, cap: f64, h_omega: f64) -> (f64, bool) {
    let top = largest_stable_damping_ratio(h_omega);
    let (mut floor_zeta, mut floor_e) = (0.0, 1.0);
    for k in 1..=FLOOR_SCAN_POINTS {
        let zeta = top * k as f64 / (FLOOR_SCAN_POINTS + 1) as f64;
        let r = explicit_map_restitution(zeta, cap, h_omega);
        if r < floor_e {
            (floor_zeta, floor_e) = (zeta, r);
        } else {
            break;
        }
    }
    if e <= floor_e {
        return (floor_zeta, false);
    }
    let (mut lo, mut hi) = (0.0, floor_zeta);
    for _ in 0..48 {
        let mid = 0.5 * (lo + hi);
        if explicit_map_restitution(mid, cap, h_omega) > e {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (0.5 * (lo + hi), true)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::{DASHPOT_CAP, restitution};
    use approx::assert_relative_eq;

    #[test]
    fn a_small_step_gives_the_continuous_restitution() {
        for zeta in [0.05, 0.3267, 0.8244, 2.0] {
            let law = restitution(zeta, DASHPOT_CAP);
            assert_relative_eq!(
                explicit_map_restitution(zeta, DASHPOT_CAP, 1e-3),
                law,
                epsilon = 2e-3
            );
        }
    }

    #[test]
    fn without_a_dashpot_the_map_is_elastic_on_average() {
        // Symplectic Euler conserves a modified energy: no systematic gain or loss.
        assert_relative_eq!(
            explicit_map_restitution(0.0, DASHPOT_CAP, 0.3),
            1.0,
            epsilon = 2e-3
        );
    }

    #[test]
    fn a_larger_step_rebounds_livelier_with_the_continuous_fit() {
        let zeta = damping_ratio_for_restitution(0.3, DASHPOT_CAP).unwrap();
        let e1 = explicit_map_restitution(zeta, DASHPOT_CAP, 0.1);
        let e5 = explicit_map_restitution(zeta, DASHPOT_CAP, 0.5);
        assert!(e1 > 0.301 && e1 < 0.306, "{e1}");
        assert!(e5 > 0.33 && e5 < 0.35, "{e5}");
    }

    #[test]
    fn the_fitted_damping_gives_the_requested_restitution_at_every_node() {
        for e in [0.9, 0.5, 0.3] {
            let fit = StepFittedDamping::fit(e, DASHPOT_CAP).unwrap();
            assert_eq!(
                fit.damping_ratio(0.0),
                damping_ratio_for_restitution(e, DASHPOT_CAP).unwrap()
            );
            for h_omega in [0.05, 0.1, 0.2, 0.3, 0.4] {
                assert!(fit.reached(h_omega), "e {e} at {h_omega}");
                let zeta = fit.damping_ratio(h_omega);
                assert_relative_eq!(
                    explicit_map_restitution(zeta, DASHPOT_CAP, h_omega),
                    e,
                    epsilon = 1e-6
                );
            }
            // Between nodes the interpolation stays close.
            let between = 0.5 * (0.1 + 0.125);
            let r = explicit_map_restitution(fit.damping_ratio(between), DASHPOT_CAP, between);
            assert!((r - e).abs() < 1e-3, "e {e}: {r} between nodes");
        }
    }

    #[test]
    fn below_the_maps_floor_the_fit_says_it_is_not_reached() {
        // e = 0.3 at H = 0.7: the floor is about 0.45.
        let fit = StepFittedDamping::fit(0.3, DASHPOT_CAP).unwrap();
        assert!(!fit.reached(0.7));
        let zeta = fit.damping_ratio(0.7);
        let r = explicit_map_restitution(zeta, DASHPOT_CAP, 0.7);
        assert!(r > 0.4 && r < 0.5, "{r}");
        // A livelier restitution is reached there.
        assert!(StepFittedDamping::fit(0.7, DASHPOT_CAP).unwrap().reached(0.7));
    }

    #[test]
    fn out_of_range_restitutions_are_refused() {
        assert!(StepFittedDamping::fit(1.5, DASHPOT_CAP).is_err());
        assert!(StepFittedDamping::fit(0.0, DASHPOT_CAP).is_err());
    }
}
