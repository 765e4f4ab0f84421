//! Contact materials and the law of one contact between two of them, including the conversion
//! from a coefficient of restitution to a normal damping coefficient.
//!
//! Normal damping from restitution. For the linear spring-dashpot `m_eff d'' + c d' + k d = 0`
//! with `omega0 = sqrt(k / m_eff)`, `zeta = c / (2 sqrt(k m_eff))`, `beta = zeta omega0`,
//! `omega_d = omega0 sqrt(1 - zeta^2)`:
//!
//! - If the contact were allowed to pull, it would end when `d` returns to zero, at
//!   `t_c = pi / omega_d`, with `e = exp(-zeta pi / sqrt(1 - zeta^2))` (the textbook relation).
//! - A DEM force never pulls: the contact ends when `k d + c d' = 0`, earlier, at
//!   `t_c = (pi - atan2(2 beta omega_d, omega_d^2 - beta^2)) / omega_d`, and
//!   `e = -d'(t_c) / v0` with `d'(t) = v0 exp(-beta t) (cos(omega_d t) - beta/omega_d sin(omega_d t))`
//!   (Schwager & Poschel 2007, Granular Matter 9). This is the relation the simulator uses.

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
    /// no-tension relation and the pair's effective mass.
    Restitution(f64),
}

/// The force-law parameters of one contact, resolved for a pair of materials and masses.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Default)]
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
    /// Depth over which the normal dashpot is ramped in from zero, m (0: no ramp, the dashpot
    /// acts in full from first touch). See `force_law`: the ramp makes the normal force
    /// continuous at first touch.
    #[serde(default)]
    pub damping_ramp_depth: f64,
}

/// The dashpot's ramp depth as a fraction of the pair's depth of sensitivity `d`
/// ([`ContactLaw::damping_ramp_depth`]). Small against the penetrations that carry a bed
/// (about 1e-3 of them at the examples' 1.5 mm cells: 1.5 um against 1-100 um of static and
/// impact penetration), so the restitution of an impact moves by less than 0.005 (validation
/// case 3, docs/dynamics.md), yet the force has a root for every load near first touch.
pub const DAMPING_RAMP_FRACTION: f64 = 1e-3;

/// A restitution that no damping ratio below 1 reaches.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
#[error("restitution {0} is outside the range (0, 1] a linear dashpot can give")]
pub struct RestitutionOutOfRange(pub f64);

/// The law of a pair of materials before the pair's effective mass is known: restitution-based
/// damping needs the mass, so its damping ratio is solved once per material pair and the dashpot
/// follows per contact as `c_n = 2 zeta sqrt(k_n m_eff)`.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct PairLaw {
    base: ContactLaw,
    damping_ratio: Option<f64>,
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
        let (normal_damping, damping_ratio) = match (a.normal_damping, b.normal_damping) {
            (NormalDamping::Coefficient(x), NormalDamping::Coefficient(y)) => (series(x, y), None),
            (NormalDamping::Restitution(x), NormalDamping::Restitution(y)) => {
                (0.0, Some(damping_ratio_for_restitution(x.min(y))?))
            }
            (NormalDamping::Restitution(e), _) | (_, NormalDamping::Restitution(e)) => {
                (0.0, Some(damping_ratio_for_restitution(e)?))
            }
        };
        Ok(Self {
            base: ContactLaw {
                normal_stiffness: series(a.normal_stiffness, b.normal_stiffness),
                normal_damping,
                tangential_stiffness: series(a.tangential_stiffness, b.tangential_stiffness),
                tangential_damping: series(a.tangential_damping, b.tangential_damping),
                friction: a.friction.min(b.friction),
                // Set per pair by the world from the pair's depth of sensitivity.
                damping_ramp_depth: 0.0,
            },
            damping_ratio,
        })
    }

    /// The law of one contact of this pair with effective mass `effective_mass`, kg
    /// (`m1 m2 / (m1 + m2)`, or the moving body's mass against a fixed or driven one).
    #[inline]
    pub fn law(&self, effective_mass: f64) -> ContactLaw {
        match self.damping_ratio {
            None => self.base,
            Some(zeta) => ContactLaw {
                normal_damping: 2.0 * zeta * (self.base.normal_stiffness * effective_mass).sqrt(),
                ..self.base
            },
        }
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

/// The damping ratio whose no-tension restitution is `e`, by bisection (the relation is
/// monotone). `e = 1` gives 0.
pub fn damping_ratio_for_restitution(e: f64) -> Result<f64, RestitutionOutOfRange> {
    let lowest = restitution_no_tension(1.0 - 1e-12);
    if !(e > lowest && e <= 1.0) {
        return Err(RestitutionOutOfRange(e));
    }
    if e == 1.0 {
        return Ok(0.0);
    }
    let (mut lo, mut hi) = (0.0, 1.0 - 1e-12);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if restitution_no_tension(mid) > e {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-15 {
            break;
        }
    }
    Ok(0.5 * (lo + hi))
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
            assert_relative_eq!(damping_ratio_for_restitution(e).unwrap(), zeta, epsilon = 1e-4);
        }
    }

    #[test]
    fn restitution_range_is_checked() {
        assert!(damping_ratio_for_restitution(0.0).is_err());
        assert!(damping_ratio_for_restitution(1.2).is_err());
        assert!(damping_ratio_for_restitution(f64::NAN).is_err());
        assert_eq!(damping_ratio_for_restitution(1.0).unwrap(), 0.0);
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
        assert_relative_eq!(
            restitution_no_tension(law.damping_ratio(2.0)),
            0.5,
            epsilon = 1e-9
        );
        let wall = ContactMaterial {
            friction: 0.3,
            ..stone
        };
        assert_eq!(PairLaw::between(&stone, &wall).unwrap().law(2.0).friction, 0.3);
    }
}
