//! Contact materials and the law of one contact between two of them, including the conversion
//! from a coefficient of restitution to a normal damping coefficient.
//!
//! Normal damping from restitution. In time scaled by `omega0 = sqrt(k / m_eff)` and
//! penetration scaled by `v0 / omega0` (`v0` the approach speed), an impact of the normal law
//! of `force_law` is the one-degree-of-freedom problem
//!
//! ```text
//! x'' = -f,   f = x + min(2 zeta x', kappa x),   x(0) = 0, x'(0) = 1,
//! ```
//!
//! (`zeta = c / (2 sqrt(k m_eff))`, `kappa` the dashpot cap), which ends when `f` reaches zero
//! (the law never pulls; after that the bodies separate at constant speed), with
//! `e = -x'(t_c)`. It has no `v0` in it: the restitution is a function `e(zeta, kappa)` of the
//! law alone, the same at every impact speed, which is what makes a damping fitted to a target
//! restitution hold at every impact. Solved in two phases ([`restitution`]):
//!
//! - While `2 zeta x' > kappa x` (from first touch) the dashpot is capped and
//!   `x'' = -(1 + kappa) x`: `x = sin(W t) / W`, `x' = cos(W t)`, `W = sqrt(1 + kappa)`, until
//!   `tan(W t) = 2 zeta W / kappa`. Once the dashpot is below its cap it stays there (on the
//!   boundary `d/dt (2 zeta x' - kappa x) = -2 zeta x - (4 zeta^2 + kappa) x' < 0`).
//! - Then the linear spring-dashpot `x'' = -x - 2 zeta x'`, integrated by the classical
//!   Runge-Kutta method with a small step until `f = 0`, located by bisection within the step.
//!
//! Without a cap (`kappa = inf`) this is the linear law with the no-tension criterion, whose
//! closed form (Schwager & Poschel 2007, Granular Matter 9) [`restitution_no_tension`] gives:
//! the contact ends when `k d + c d' = 0` at
//! `t_c = (pi - atan2(2 beta omega_d, omega_d^2 - beta^2)) / omega_d`, with
//! `e = -d'(t_c) / v0`, `d'(t) = v0 exp(-beta t) (cos(omega_d t) - beta/omega_d sin(omega_d t))`,
//! `beta = zeta omega0`, `omega_d = omega0 sqrt(1 - zeta^2)`; the tests check the integration
//! against it. With the cap `e -> 0` as `zeta -> inf`; the fit reaches down to
//! [`smallest_fitted_restitution`] (0.0035), where the uncapped law cannot go below its
//! critically damped value (0.1353).

use thiserror::Error;

/// A contact material: the parameters of the force law of the paper (linear visco-elastic normal
/// force, dry friction with sticking and sliding).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct ContactMaterial {
    /// Normal stiffness `k_n` of one vertex-edge contact, N/m (does not scale with thickness).
    pub normal_stiffness: f64,
    /// How the normal damping is given.
    pub normal_damping: NormalDamping,
    /// Coulomb friction coefficient `mu` (0 disables friction entirely).
    pub friction: f64,
    /// Stiffness `k_t` of the sticking spring, N/m.
    pub tangential_stiffness: f64,
    /// Damping `c_t` of the sticking dashpot, N s/m.
    pub tangential_damping: f64,
}

/// Normal damping, either directly or from a target coefficient of restitution.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub enum NormalDamping {
    /// The dashpot coefficient `c_n`, N s/m.
    Coefficient(f64),
    /// Target normal coefficient of restitution `e` in (0, 1]; `c_n` follows per pair from the
    /// law's restitution relation (module docs) and the pair's effective mass.
    Restitution(f64),
}

/// The force-law parameters of one contact, resolved for a pair of materials and masses.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct ContactLaw {
    /// `k_n`, N/m.
    pub normal_stiffness: f64,
    /// `c_n`, N s/m.
    pub normal_damping: f64,
    /// `k_t`, N/m.
    pub tangential_stiffness: f64,
    /// `c_t`, N s/m.
    pub tangential_damping: f64,
    /// `mu`.
    pub friction: f64,
    /// `kappa`: the normal dashpot's force is capped at `kappa k_n delta` (`f64::INFINITY`: no
    /// cap). See `force_law`: the cap makes the normal force continuous at first touch.
    pub dashpot_cap: f64,
}

impl Default for ContactLaw {
    /// No force at all: every coefficient zero, the dashpot uncapped.
    fn default() -> Self {
        Self {
            normal_stiffness: 0.0,
            normal_damping: 0.0,
            tangential_stiffness: 0.0,
            tangential_damping: 0.0,
            friction: 0.0,
            dashpot_cap: f64::INFINITY,
        }
    }
}

/// The dashpot cap `kappa` of every contact ([`ContactLaw::dashpot_cap`]).
pub const DASHPOT_CAP: f64 = 1.0;

/// A restitution outside what [`damping_ratio_for_restitution`] fits: not in
/// ([`smallest_fitted_restitution`], 1].
#[derive(Debug, Clone, Copy, PartialEq, Error)]
#[error("restitution {0} is outside the range the contact law's dashpot is fitted to")]
pub struct RestitutionOutOfRange(pub f64);

/// The law of a pair of materials before the pair's effective mass is known: restitution-based
/// damping needs the mass, so its damping ratio is solved once per material pair and the dashpot
/// follows per contact as `c_n = 2 zeta sqrt(k_n m_eff)`.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct PairLaw {
    base: ContactLaw,
    damping_ratio: Option<f64>,
    /// The restitution the damping ratio is fitted to (`None`: the dashpot is a coefficient).
    #[serde(default)]
    restitution: Option<f64>,
}

impl PairLaw {
    /// The law between materials `a` and `b`.
    ///
    /// Combination rules (stated, since the paper gives none): stiffnesses and dashpots in series
    /// scaled so that equal materials give their own value (`2 k1 k2 / (k1 + k2)`); friction the
    /// smaller of the two (the weaker surface governs); restitution the smaller of the two; if one
    /// material gives a dashpot and the other a restitution, the restitution governs.
    pub fn between(a: &ContactMaterial, b: &ContactMaterial) -> Result<Self, RestitutionOutOfRange> {
        let series = |x: f64, y: f64| {
            if x + y > 0.0 { 2.0 * x * y / (x + y) } else { 0.0 }
        };
        let (normal_damping, damping_ratio, restitution) = match (a.normal_damping, b.normal_damping) {
            (NormalDamping::Coefficient(x), NormalDamping::Coefficient(y)) => (series(x, y), None, None),
            (NormalDamping::Restitution(x), NormalDamping::Restitution(y)) => {
                let e = x.min(y);
                (0.0, Some(damping_ratio_for_restitution(e, DASHPOT_CAP)?), Some(e))
            }
            (NormalDamping::Restitution(e), _) | (_, NormalDamping::Restitution(e)) => {
                (0.0, Some(damping_ratio_for_restitution(e, DASHPOT_CAP)?), Some(e))
            }
        };
        Ok(Self {
            base: ContactLaw {
                normal_stiffness: series(a.normal_stiffness, b.normal_stiffness),
                normal_damping,
                tangential_stiffness: series(a.tangential_stiffness, b.tangential_stiffness),
                tangential_damping: series(a.tangential_damping, b.tangential_damping),
                friction: a.friction.min(b.friction),
                dashpot_cap: DASHPOT_CAP,
            },
            damping_ratio,
            restitution,
        })
    }

    /// `k_n` of the pair, N/m.
    pub fn normal_stiffness(&self) -> f64 {
        self.base.normal_stiffness
    }

    /// The pair's law with its own dashpot coefficient (0 where the dashpot is fitted to a
    /// restitution per contact: [`PairLaw::law`]).
    pub fn base(&self) -> &ContactLaw {
        &self.base
    }

    /// The restitution the pair's dashpot is fitted to, if it is given as one.
    pub fn restitution(&self) -> Option<f64> {
        self.restitution
    }

    /// The law of one contact of this pair with effective mass `effective_mass` (kg) and the
    /// dashpot of damping ratio `zeta` instead of the pair's own (for a restitution refitted to
    /// the explicit step, [`crate::step_fitted_damping`]); a pair whose dashpot is a coefficient
    /// keeps it.
    pub fn law_with_damping_ratio(&self, effective_mass: f64, zeta: f64) -> ContactLaw {
        match self.damping_ratio {
            None => self.base,
            Some(_) => ContactLaw {
                normal_damping: 2.0 * zeta * (self.base.normal_stiffness * effective_mass).sqrt(),
                ..self.base
            },
        }
    }

    /// The law of one contact of this pair with effective mass `effective_mass`, kg
    /// (`m1 m2 / (m1 + m2)`, or the moving body's mass against a fixed or driven one).
    #[inline]
    pub fn law(&self, effective_mass: f64) -> ContactLaw {
        self.law_with_damping_ratio(effective_mass, self.damping_ratio.unwrap_or(0.0))
    }
}

impl ContactLaw {
    /// Damping ratio `zeta = c_n / (2 sqrt(k_n m_eff))` of this law for `effective_mass`.
    pub fn damping_ratio(&self, effective_mass: f64) -> f64 {
        self.normal_damping / (2.0 * (self.normal_stiffness * effective_mass).sqrt())
    }
}

/// Contact duration times `omega0` for the no-tension criterion (force reaches zero), for a
/// damping ratio `0 <= zeta < 1` (Schwager & Poschel 2007).
pub fn contact_duration_no_tension(zeta: f64) -> f64 {
    let beta = zeta;
    let omega_d = (1.0 - zeta * zeta).sqrt();
    (std::f64::consts::PI - (2.0 * beta * omega_d).atan2(omega_d * omega_d - beta * beta)) / omega_d
}

/// Coefficient of restitution for the no-tension criterion, `0 <= zeta < 1`
/// (Schwager & Poschel 2007). Time and rates are scaled by `omega0`.
pub fn restitution_no_tension(zeta: f64) -> f64 {
    if zeta <= 0.0 {
        return 1.0;
    }
    if zeta >= 1.0 {
        return restitution_no_tension(1.0 - 1e-12);
    }
    let beta = zeta;
    let omega_d = (1.0 - zeta * zeta).sqrt();
    let t = contact_duration_no_tension(zeta);
    let rate = (-beta * t).exp() * ((omega_d * t).cos() - beta / omega_d * (omega_d * t).sin());
    -rate
}

/// The textbook relation `e = exp(-zeta pi / sqrt(1 - zeta^2))`, valid only if the contact may
/// pull (kept for comparison and documentation).
pub fn restitution_with_tension(zeta: f64) -> f64 {
    (-zeta * std::f64::consts::PI / (1.0 - zeta * zeta).sqrt()).exp()
}

/// The most Runge-Kutta steps [`impact`] takes before it gives up on the contact ending (every
/// contact of the law ends within a few `1 / omega0`, a few hundred steps; this only bounds the
/// loop).
const MOST_IMPACT_STEPS: usize = 1_000_000;

/// The largest damping ratio [`damping_ratio_for_restitution`] considers with a cap (its
/// restitution is 0.0035 at `kappa = 1`; beyond it `x + 2 zeta x'` loses its digits).
pub const LARGEST_CAPPED_DAMPING_RATIO: f64 = 100.0;

/// The end of the scaled impact of the module docs for damping ratio `zeta >= 0` and dashpot cap
/// `cap` (`kappa`, `f64::INFINITY` for none): `(omega0 t_c, e)`.
fn impact(zeta: f64, cap: f64) -> (f64, f64) {
    if zeta <= 0.0 {
        // No dashpot: half a period of the spring, elastic.
        return (std::f64::consts::PI, 1.0);
    }
    // Phase 1, the capped dashpot, in closed form.
    let (mut t, mut x, mut v) = if cap.is_finite() {
        let w = (1.0 + cap).sqrt();
        let t1 = (2.0 * zeta * w / cap).atan() / w;
        (t1, (w * t1).sin() / w, (w * t1).cos())
    } else {
        (0.0, 0.0, 1.0)
    };
    // Phase 2, the linear spring-dashpot, by RK4 with a step resolving both the oscillation and
    // the fast overdamped mode (`2 zeta`): its error, about `h^4 / 120` per unit time, is below
    // 1e-9.
    let end = |x: f64, v: f64| x + 2.0 * zeta * v;
    let accel = |x: f64, v: f64| -x - 2.0 * zeta * v;
    let rk4 = |x: f64, v: f64, h: f64| {
        let (k1x, k1v) = (v, accel(x, v));
        let (k2x, k2v) = (v + 0.5 * h * k1v, accel(x + 0.5 * h * k1x, v + 0.5 * h * k1v));
        let (k3x, k3v) = (v + 0.5 * h * k2v, accel(x + 0.5 * h * k2x, v + 0.5 * h * k2v));
        let (k4x, k4v) = (v + h * k3v, accel(x + h * k3x, v + h * k3v));
        (
            x + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x),
            v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v),
        )
    };
    let h = 1e-2 / zeta.max(1.0);
    for _ in 0..MOST_IMPACT_STEPS {
        let (x1, v1) = rk4(x, v, h);
        if end(x1, v1) <= 0.0 {
            let (mut lo, mut hi) = (0.0, h);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                let (xm, vm) = rk4(x, v, mid);
                if end(xm, vm) <= 0.0 {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            let (_, v_end) = rk4(x, v, hi);
            return (t + hi, -v_end);
        }
        (x, v, t) = (x1, v1, t + h);
    }
    (t, -v)
}

/// The upper end of `u` for the bisection of [`damping_ratio_for_restitution`], which runs over
/// `u` with `zeta = u / (1 - u)`: up to [`LARGEST_CAPPED_DAMPING_RATIO`] with a cap, below 1
/// without (where the linear law's relation ends).
fn largest_fitted_u(cap: f64) -> f64 {
    if cap.is_finite() {
        LARGEST_CAPPED_DAMPING_RATIO / (1.0 + LARGEST_CAPPED_DAMPING_RATIO)
    } else {
        0.5 - 1e-13
    }
}

/// `zeta = u / (1 - u)`.
fn damping_ratio_of(u: f64) -> f64 {
    u / (1.0 - u)
}

/// The smallest restitution [`damping_ratio_for_restitution`] fits under the cap `cap` (that of
/// its largest damping ratio; a restitution must lie above it).
pub fn smallest_fitted_restitution(cap: f64) -> f64 {
    restitution(damping_ratio_of(largest_fitted_u(cap)), cap)
}

/// The coefficient of restitution of the normal law (module docs) with damping ratio
/// `zeta >= 0` and dashpot cap `cap` (`f64::INFINITY`: none, [`restitution_no_tension`]).
pub fn restitution(zeta: f64, cap: f64) -> f64 {
    impact(zeta, cap).1
}

/// The contact duration times `omega0` of the normal law (module docs) with damping ratio
/// `zeta >= 0` and dashpot cap `cap`.
pub fn contact_duration(zeta: f64, cap: f64) -> f64 {
    impact(zeta, cap).0
}

/// The damping ratio whose restitution under the dashpot cap `cap` is `e` (module docs), by
/// bisection (the relation is monotone). `e = 1` gives 0. Without a cap a restitution below
/// that of a critically damped contact is out of range; with one, everything down to that of
/// [`LARGEST_CAPPED_DAMPING_RATIO`].
pub fn damping_ratio_for_restitution(e: f64, cap: f64) -> Result<f64, RestitutionOutOfRange> {
    let lowest = smallest_fitted_restitution(cap);
    if !(e > lowest && e <= 1.0) {
        return Err(RestitutionOutOfRange(e));
    }
    if e == 1.0 {
        return Ok(0.0);
    }
    let (mut lo, mut hi) = (0.0, largest_fitted_u(cap));
    for _ in 0..52 {
        let mid = 0.5 * (lo + hi);
        if restitution(damping_ratio_of(mid), cap) > e {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(damping_ratio_of(0.5 * (lo + hi)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// Schwager & Poschel's table, via /work/shared/notes/reference-data.md: zeta, omega0 t_c
    /// (d = 0), e (d = 0), omega0 t_c (F = 0), e (F = 0).
    const TABLE: [(f64, f64, f64, f64, f64); 5] = [
        (0.05, 3.14553, 0.85447, 3.04536, 0.85876),
        (0.10, 3.15742, 0.72925, 2.95608, 0.74408),
        (0.20, 3.20637, 0.52662, 2.79535, 0.57174),
        (0.30, 3.29328, 0.37233, 2.65447, 0.45098),
        (0.50, 3.62760, 0.16303, 2.41840, 0.29844),
    ];

    #[test]
    fn no_tension_relation_matches_published_table() {
        for (zeta, tc_pull, e_pull, tc, e) in TABLE {
            assert_relative_eq!(contact_duration_no_tension(zeta), tc, epsilon = 1e-5);
            assert_relative_eq!(restitution_no_tension(zeta), e, epsilon = 1e-5);
            assert_relative_eq!(restitution_with_tension(zeta), e_pull, epsilon = 1e-5);
            let omega_d = (1.0 - zeta * zeta).sqrt();
            assert_relative_eq!(std::f64::consts::PI / omega_d, tc_pull, epsilon = 1e-5);
            assert_relative_eq!(
                damping_ratio_for_restitution(e, f64::INFINITY).unwrap(),
                zeta,
                epsilon = 1e-4
            );
            // The two-phase integration without a cap is the closed form.
            assert_relative_eq!(contact_duration(zeta, f64::INFINITY), tc, epsilon = 1e-5);
            assert_relative_eq!(restitution(zeta, f64::INFINITY), e, epsilon = 1e-5);
            assert_relative_eq!(
                restitution(zeta, f64::INFINITY),
                restitution_no_tension(zeta),
                epsilon = 1e-9
            );
        }
    }

    #[test]
    fn restitution_range_is_checked() {
        for cap in [DASHPOT_CAP, f64::INFINITY] {
            assert!(damping_ratio_for_restitution(0.0, cap).is_err());
            assert!(damping_ratio_for_restitution(1.2, cap).is_err());
            assert!(damping_ratio_for_restitution(f64::NAN, cap).is_err());
            assert_eq!(damping_ratio_for_restitution(1.0, cap).unwrap(), 0.0);
            // The floor itself is out of range, just above it is fitted.
            let floor = smallest_fitted_restitution(cap);
            assert!(damping_ratio_for_restitution(floor, cap).is_err());
            assert!(damping_ratio_for_restitution(floor * (1.0 + 1e-9), cap).is_ok());
        }
        // Below the critically damped linear law's 0.1353 only the capped law reaches.
        assert!(damping_ratio_for_restitution(0.05, f64::INFINITY).is_err());
        let zeta = damping_ratio_for_restitution(0.05, DASHPOT_CAP).unwrap();
        assert_relative_eq!(restitution(zeta, DASHPOT_CAP), 0.05, epsilon = 1e-9);
    }

    #[test]
    fn pair_law_combines_materials() {
        let stone = ContactMaterial {
            normal_stiffness: 1e6,
            normal_damping: NormalDamping::Restitution(0.5),
            friction: 0.6,
            tangential_stiffness: 5e5,
            tangential_damping: 0.0,
        };
        let law = PairLaw::between(&stone, &stone).unwrap().law(2.0);
        assert_relative_eq!(law.normal_stiffness, 1e6);
        // Every contact's dashpot is capped, as its restitution was fitted.
        assert_eq!(law.dashpot_cap, DASHPOT_CAP);
        assert_relative_eq!(
            restitution(law.damping_ratio(2.0), DASHPOT_CAP),
            0.5,
            epsilon = 1e-9
        );
        let wall = ContactMaterial {
            friction: 0.3,
            ..stone
        };
        assert_eq!(PairLaw::between(&stone, &wall).unwrap().law(2.0).friction, 0.3);
    }

    /// The scaled impact of the module docs integrated directly, with the `min` of the cap in the
    /// right-hand side and a fine fixed step: an independent check of the two-phase solution.
    fn brute_force_impact(zeta: f64, cap: f64) -> (f64, f64) {
        let force = |x: f64, v: f64| x + (2.0 * zeta * v).min(cap * x);
        let (mut t, mut x, mut v, h) = (0.0, 0.0, 1.0, 1e-6);
        // Semi-implicit Euler is first order: 1e-6 is close enough for a 1e-5 comparison.
        loop {
            v -= h * force(x, v);
            x += h * v;
            t += h;
            if t > 1e-3 && force(x, v) <= 0.0 {
                return (t, -v);
            }
        }
    }

    #[test]
    fn the_capped_law_restitution_matches_a_direct_integration() {
        for zeta in [0.05, 0.2, 0.5, 0.9, 1.5, 4.0] {
            for cap in [DASHPOT_CAP, 0.5, 3.0] {
                let (tc, e) = brute_force_impact(zeta, cap);
                assert_relative_eq!(restitution(zeta, cap), e, epsilon = 2e-5);
                assert_relative_eq!(contact_duration(zeta, cap), tc, epsilon = 2e-5);
            }
        }
    }

    #[test]
    fn the_cap_dissipates_less_and_restitution_falls_with_damping() {
        let mut previous = 1.0;
        for i in 1..=40 {
            let zeta = 0.05 * f64::from(i) * f64::from(i);
            let e = restitution(zeta, DASHPOT_CAP);
            assert!(e < previous, "e({zeta}) = {e} is not below {previous}");
            if zeta < 1.0 {
                // The cap only takes dissipation away, near first touch.
                assert!(e > restitution_no_tension(zeta));
            }
            previous = e;
        }
        assert!(previous < 0.05, "e = {previous} at zeta = 80");
        let floor = smallest_fitted_restitution(DASHPOT_CAP);
        assert!(floor > 0.0 && floor < 0.01, "{floor}");
    }
}
