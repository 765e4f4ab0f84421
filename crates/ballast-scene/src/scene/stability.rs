//! The stiffest contact of a scene, the explicit stability limit, and the automatic time step.
//!
//! A contact between a vertex and an edge is a spring-dashpot `k_n`, `c_n` between the two
//! bodies. Its frequency uses the effective mass of the pair at the contact point,
//! `1 / m_eff = 1/m_1 + r_1^2/I_1 + 1/m_2 + r_2^2/I_2` (the terms of a fixed or prescribed body
//! vanish), with the lever arm `r` bounded by the body's bounding radius, so rotation raises the
//! frequency. `omega = sqrt(k / m_eff)`, `zeta = c / (2 sqrt(k m_eff))`, and central differences
//! with the dashpot on the lagged velocity are stable for
//! `h <= h_crit = 2 (sqrt(1 + zeta^2) - zeta) / omega` (see
//! /work/shared/notes/reference-data.md, "Explicit stability of a spring-dashpot contact").
//!
//! Bodies considered: each free explicit body and free sleeper with its real mass, inertia and
//! bounding radius; for a fill, the lightest stone the grading allows: area
//! `0.6 s_min^2` (`s_min` the smallest sieve), modelled as a rectangle, for which
//! `r^2 / I = 3 / m` whatever its elongation. Every pair of those (two stones of a fill
//! included) and each of them against every fixed or prescribed material (walls, fixed bodies,
//! driven sleepers) is a candidate. The pair's law is the contact crate's [`PairLaw::between`],
//! which turns a restitution into a damping ratio by the exact no-tension relation of Schwager &
//! Poschel rather than the textbook `zeta = -ln e / sqrt(pi^2 + ln^2 e)`, so the limit matches what
//! the simulator integrates; the stiffness used is the larger of `k_n` and `k_t`. The smallest
//! `h_crit` over the candidates is the limit. It is the limit of one contact: a stone held by
//! several contacts at once has a higher frequency, hence the safety factor of the automatic step.

use ballast_contact::material::PairLaw;
use ballast_contact::{ContactLaw, DASHPOT_CAP};

use super::model::{Drive, FillTarget, Integrator, Jacobian, Material, Scene, SleeperDrive};

/// Area of the smallest stone the grading allows, as a multiple of the smallest sieve size
/// squared.
pub const SMALLEST_STONE_AREA_FACTOR: f64 = 0.6;

/// `m r^2 / I` of the model stone: 3 for any rectangle (`I = m (a^2 + b^2) / 12`,
/// `r^2 = (a^2 + b^2) / 4`).
pub const MODEL_STONE_LEVER_FACTOR: f64 = 3.0;

/// `dt = "auto"` with the explicit integrator: this fraction of the stability limit.
///
/// The usual DEM choice is 0.1-0.2; it was 0.2 here until the dashpots were fitted to the
/// explicit step (`ballast_integrate::World::fit_dashpots_to_step`), because at 0.5 the lagged
/// dashpot no longer gave the requested restitution: the README's main example (three seeds)
/// ended 0.0007-0.0067 off the 0.2 runs' porosities, one seed outside their 0.0053 spread. With
/// the fit all three end within it (docs/performance.md, "Explicit restitution at the step").
/// The limit is that of one contact with rotation, and a body held by several contacts has a
/// higher frequency: the factor 2 is the margin for that (the measured scene limits of `cargo
/// xtask stability` are in `docs/validation.md`; their ratio to this step was not computed).
pub const AUTO_EXPLICIT_FRACTION: f64 = 0.5;

/// `dt = "auto"` with Park's method: `h omega` of the stiffest contact. Chosen so that an impact
/// is resolved: validation case 8 (a stiff, overdamped steel block dropped flat on its two
/// corners) rebounds with the law's restitution (0.135) when `h omega <= 0.28` of one contact
/// (`h omega0 <= 0.4` of the pair); at 0.32 of one contact it came back at 0.19, at 0.7 at 0.38:
/// an unresolved contact comes back livelier than its law. A quasi-static scene whose contacts
/// need not be resolved can take a larger `dt` (docs/dynamics.md).
pub const AUTO_PARK_STEP_TIMES_OMEGA: f64 = 0.25;

/// `dt = "auto"` with Park's method in a quasi-static scene ([`StepRegime::QuasiStatic`]): `h
/// omega` of the stiffest contact for each Jacobian. These are the largest steps of the stiff
/// scenes of `cargo xtask chart` (a settling bed and a sleeper under a 3 Hz load, `k_n = 1e9`
/// N/m; docs/performance.md, "The stiff scenes (d) and (e)") at which Newton converged with few
/// retries and the answer stayed within the issue's bounds: porosity within 1.2e-4 of the
/// reference, settlement within the 8.5 % chaos floor. Block-Jacobi Newton needs 6 iterations
/// per step at 3 and 15 at 7 on the bed (10 and 25 on the sleeper), the coupled solves 3-5 at 7. Without a Jacobian the
/// fixed-point iteration fails above about 0.3 (28 410 retries at 1), so it keeps
/// [`AUTO_PARK_STEP_TIMES_OMEGA`].
pub fn quasi_static_park_h_omega(jacobian: Jacobian) -> f64 {
    match jacobian {
        Jacobian::None => AUTO_PARK_STEP_TIMES_OMEGA,
        Jacobian::Block => 3.0,
        Jacobian::Krylov | Jacobian::Full => 7.0,
    }
}

/// `dt = "auto"` never exceeds a load cycle's period divided by this (quasi-static scenes).
pub const AUTO_STEPS_PER_LOAD_PERIOD: f64 = 20.0;

/// `dt = "auto"` never exceeds a vibration period divided by this.
pub const AUTO_STEPS_PER_VIBRATION_PERIOD: f64 = 20.0;

/// `dt = "auto"` in a scene without any possible contact: the duration divided by this.
pub const AUTO_STEPS_WITHOUT_CONTACT: f64 = 1000.0;

/// The contact that limits the explicit time step.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactFrequency {
    /// Undamped angular frequency `omega = sqrt(k / m_eff)`, rad/s.
    pub omega: f64,
    /// Damping ratio `zeta`.
    pub damping_ratio: f64,
    /// Effective mass at the contact point, kg.
    pub effective_mass: f64,
    /// Stiffness used, N/m.
    pub stiffness: f64,
    /// Explicit stability limit `h_crit`, s.
    pub critical_step: f64,
    /// Which bodies, in words (for `ballast check`).
    pub description: String,
    /// Its dashpot, when it is fitted to a restitution (for the explicit step's refit,
    /// [`explicit_dashpot_fit`]).
    pub restitution_dashpot: Option<RestitutionDashpot>,
}

/// A contact's dashpot fitted to a restitution, as the world sizes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestitutionDashpot {
    /// The restitution requested.
    pub restitution: f64,
    /// `k_n`, N/m.
    pub normal_stiffness: f64,
    /// The effective mass the dashpot is sized with (translational, `m1 m2 / (m1 + m2)`), kg.
    pub mass: f64,
}

/// How the explicit method's dashpot of a contact is fitted to its step
/// (`ballast_integrate::World::fit_dashpots_to_step`), for `ballast check`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExplicitDashpotFit {
    /// The restitution requested.
    pub restitution: f64,
    /// `h sqrt(k_n / m)` of the dashpot's mass.
    pub h_omega: f64,
    /// The continuous law's damping ratio for the restitution.
    pub continuous_damping_ratio: f64,
    /// The damping ratio fitted to the step.
    pub fitted_damping_ratio: f64,
    /// Whether the explicit map reaches the restitution at this step (false: it rebounds
    /// livelier whatever the dashpot).
    pub reached: bool,
    /// The map's restitution with the fitted damping ratio.
    pub achieved_restitution: f64,
}

/// The fit of `contact`'s dashpot to the explicit step `dt` (`None` when its dashpot is a
/// coefficient, which is not refitted).
pub fn explicit_dashpot_fit(contact: &ContactFrequency, dt: f64) -> Option<ExplicitDashpotFit> {
    use ballast_contact::step_fitted_damping::explicit_map_restitution;
    let dashpot = contact.restitution_dashpot?;
    let fit = ballast_contact::StepFittedDamping::fit(dashpot.restitution, DASHPOT_CAP).ok()?;
    let h_omega = ballast_contact::StepFittedDamping::scaled_step(dt, dashpot.normal_stiffness, dashpot.mass);
    let fitted = fit.damping_ratio(h_omega);
    Some(ExplicitDashpotFit {
        restitution: dashpot.restitution,
        h_omega,
        continuous_damping_ratio: fit.damping_ratio(0.0),
        fitted_damping_ratio: fitted,
        reached: fit.reached(h_omega),
        achieved_restitution: explicit_map_restitution(fitted, DASHPOT_CAP, h_omega),
    })
}

/// A body that moves under forces, reduced to what its contact frequency needs.
#[derive(Debug, Clone, PartialEq)]
pub struct MovingBody {
    /// Material index.
    pub material: usize,
    /// `1/m + r^2/I`, 1/kg.
    pub inverse_mass: f64,
    /// `1/m`, 1/kg.
    pub inverse_translational_mass: f64,
    /// Whether there are several bodies like it (a fill): it can then meet its own kind.
    pub many: bool,
    /// Which body, in words.
    pub description: String,
}

impl MovingBody {
    /// A free rigid body: a contact at its farthest vertex (`radius` from the centroid) sees
    /// the largest inverse mass, `1 / m + r^2 / I`.
    pub fn free(material: usize, mass: f64, inertia: f64, radius: f64, description: String) -> Self {
        Self {
            material,
            inverse_mass: 1.0 / mass + radius * radius / inertia,
            inverse_translational_mass: 1.0 / mass,
            many: false,
            description,
        }
    }

    /// The lightest stone of a fill of material `material` (an index into `materials`) whose
    /// smallest sieve is `smallest_sieve` m: area [`SMALLEST_STONE_AREA_FACTOR`] `s_min^2`, a
    /// rectangle ([`MODEL_STONE_LEVER_FACTOR`]); `many` when the fill has more than one stone.
    pub fn smallest_stone(materials: &[Material], material: usize, smallest_sieve: f64, many: bool) -> Self {
        let s = smallest_sieve;
        let mass = materials[material].mass_of_area(SMALLEST_STONE_AREA_FACTOR * s * s);
        Self {
            material,
            inverse_mass: (1.0 + MODEL_STONE_LEVER_FACTOR) / mass,
            inverse_translational_mass: 1.0 / mass,
            many,
            description: format!("the smallest fill stone ({:.1} mm)", s * 1e3),
        }
    }
}

/// A material that some non-moving (fixed or prescribed) body is made of.
#[derive(Debug, Clone, PartialEq)]
pub struct ImmovableBody {
    /// Material index.
    pub material: usize,
    /// Which body, in words.
    pub description: String,
}

fn moving_bodies(scene: &Scene) -> Vec<MovingBody> {
    let mut out = Vec::new();
    for body in &scene.bodies {
        if let Drive::Free { .. } = body.drive {
            let r = body.shape.bounding_radius();
            out.push(MovingBody::free(
                body.material,
                body.mass,
                body.inertia,
                r,
                format!("body {}", body.id),
            ));
        }
    }
    for sleeper in &scene.sleepers {
        if let SleeperDrive::Free { .. } = sleeper.drive {
            let r = sleeper.shape.bounding_radius();
            let description = format!("sleeper {}", sleeper.id);
            out.push(MovingBody::free(
                sleeper.material,
                sleeper.mass,
                sleeper.inertia,
                r,
                description,
            ));
        }
    }
    if let Some(fill) = &scene.fill {
        out.push(MovingBody::smallest_stone(
            &scene.materials,
            fill.material,
            fill.grading.smallest(),
            !matches!(fill.target, FillTarget::Count(1)),
        ));
    }
    out
}

fn immovable_bodies(scene: &Scene) -> Vec<ImmovableBody> {
    let mut out = Vec::new();
    if let Some(container) = &scene.container {
        out.push(ImmovableBody {
            material: container.material,
            description: "the box walls".to_owned(),
        });
    }
    for body in &scene.bodies {
        if !matches!(body.drive, Drive::Free { .. }) {
            out.push(ImmovableBody {
                material: body.material,
                description: format!("body {}", body.id),
            });
        }
    }
    for sleeper in &scene.sleepers {
        if let SleeperDrive::Prescribed(_) = sleeper.drive {
            out.push(ImmovableBody {
                material: sleeper.material,
                description: format!("sleeper {}", sleeper.id),
            });
        }
    }
    out
}

/// The contact of the scene with the smallest explicit stability limit, or `None` when no
/// contact can occur (no moving body, or one moving body and nothing to hit).
///
/// With `density_scaling = s` the moving bodies' inertia is `s` times their mass (and the
/// dashpots are sized for it), so every frequency is `sqrt(s)` times lower.
pub fn stiffest_contact(scene: &Scene) -> Option<ContactFrequency> {
    stiffest_contact_with_scaling(scene, scene.simulation.density_scaling)
}

/// [`stiffest_contact`] with the moving bodies' inertia scaled by `s` instead of the main
/// phase's scaling (the fill's own, `[fill] density_scaling`).
pub fn stiffest_contact_with_scaling(scene: &Scene, s: f64) -> Option<ContactFrequency> {
    let mut moving = moving_bodies(scene);
    for body in &mut moving {
        body.inverse_mass /= s;
        body.inverse_translational_mass /= s;
    }
    stiffest_contact_among(&scene.materials, moving, immovable_bodies(scene))
}

/// The stiffest contact among the pairs of `moving` bodies (each with itself when it is one of
/// many) and of each against each `immovable` material (module docs), without a scene: for
/// callers that build worlds themselves (the benchmark beds of xtask).
pub fn stiffest_contact_among(
    materials: &[Material],
    mut moving: Vec<MovingBody>,
    mut immovable: Vec<ImmovableBody>,
) -> Option<ContactFrequency> {
    // Per material, only the two lightest matter: the worst pair of two materials is made of
    // their lightest bodies. This keeps the pair loop small for scenes with many bodies.
    moving.sort_by(|a, b| {
        a.material
            .cmp(&b.material)
            .then(b.inverse_mass.total_cmp(&a.inverse_mass))
    });
    let mut kept: Vec<MovingBody> = Vec::new();
    for m in moving {
        let same = kept.iter().filter(|k| k.material == m.material).count();
        if same < 2 {
            kept.push(m);
        }
    }
    let moving = kept;
    immovable.sort_by_key(|i| i.material);
    immovable.dedup_by_key(|i| i.material);
    let mut best: Option<ContactFrequency> = None;
    let mut consider = |a: usize, b: usize, inverse: (f64, f64), description: String| {
        let (inverse_mass, inverse_translational_mass) = inverse;
        let pair = PairLaw::between(&materials[a].contact_material(), &materials[b].contact_material());
        // Restitutions are range-checked during validation, so the law exists; a scene built by
        // hand with an impossible one simply contributes no candidate.
        let Ok(pair) = pair else { return };
        // The builder sizes a restitution's dashpot with the translational effective mass
        // (m1 m2 / (m1 + m2)); the mode that limits the step also rotates the bodies, so its
        // damping ratio is that dashpot measured against the smaller rotational effective mass.
        let law = pair.law(1.0 / inverse_translational_mass);
        let mut frequency = contact_frequency(&law, 1.0 / inverse_mass, description);
        frequency.restitution_dashpot = pair.restitution().map(|restitution| RestitutionDashpot {
            restitution,
            normal_stiffness: law.normal_stiffness,
            mass: 1.0 / inverse_translational_mass,
        });
        if best
            .as_ref()
            .is_none_or(|b| frequency.critical_step < b.critical_step)
        {
            best = Some(frequency);
        }
    };
    for (i, first) in moving.iter().enumerate() {
        let own = (first.inverse_mass, first.inverse_translational_mass);
        if first.many {
            consider(
                first.material,
                first.material,
                (2.0 * own.0, 2.0 * own.1),
                format!("{} against another", first.description),
            );
        }
        for second in &moving[i + 1..] {
            consider(
                first.material,
                second.material,
                (
                    own.0 + second.inverse_mass,
                    own.1 + second.inverse_translational_mass,
                ),
                format!("{} against {}", first.description, second.description),
            );
        }
        for wall in &immovable {
            consider(
                first.material,
                wall.material,
                own,
                format!("{} against {}", first.description, wall.description),
            );
        }
    }
    best
}

/// Frequency, damping ratio and explicit limit of one contact law at an effective mass: the
/// smaller of the limits of the law's two branches, the spring-dashpot ([`critical_step`]) and,
/// near first touch, the spring of `(1 + kappa) k_n` the capped dashpot adds up to (only if the
/// law has a dashpot).
pub fn contact_frequency(law: &ContactLaw, effective_mass: f64, description: String) -> ContactFrequency {
    let stiffness = law.normal_stiffness.max(law.tangential_stiffness);
    let omega = (stiffness / effective_mass).sqrt();
    let zeta = law.damping_ratio(effective_mass);
    ContactFrequency {
        omega,
        damping_ratio: zeta,
        effective_mass,
        stiffness,
        critical_step: if law.normal_damping > 0.0 {
            // The capped dashpot's branch is an undamped spring of (1 + kappa) k_n (force_law
            // docs); without a dashpot there is no such branch.
            let capped = (law.normal_stiffness * (1.0 + law.dashpot_cap) / effective_mass).sqrt();
            critical_step(omega, zeta).min(critical_step(capped, 0.0))
        } else {
            critical_step(omega, zeta)
        },
        description,
        restitution_dashpot: None,
    }
}

/// `h_crit = 2 (sqrt(1 + zeta^2) - zeta) / omega`, s (infinite for `omega = 0`).
pub fn critical_step(omega: f64, zeta: f64) -> f64 {
    // sqrt(1 + z^2) - z = 1 / (sqrt(1 + z^2) + z): the second form does not cancel for large z.
    2.0 / ((1.0 + zeta * zeta).sqrt() + zeta) / omega
}

/// The explicit stability limit of the scene, s: the smallest `h_crit` over its possible
/// contacts; infinite when no contact can occur.
pub fn explicit_stability_limit(scene: &Scene) -> f64 {
    stiffest_contact(scene).map_or(f64::INFINITY, |c| c.critical_step)
}

/// What the motion of a scene's main phase asks of Park's automatic step.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StepRegime {
    /// Impacts must be resolved so that they rebound with the law's restitution: the reason
    /// (a vibration, a prescribed motion, a body that starts moving or in flight).
    Impacts(String),
    /// Loads change slowly and bodies start at rest in contact (or on a filled bed, whose fill
    /// has its own step): nothing needs a contact resolved in time, so the step is what Newton
    /// converges at ([`quasi_static_park_h_omega`]).
    QuasiStatic,
}

/// The regime of a scene's main phase (docs/dynamics.md, section 9): impacts when the container
/// vibrates, a body or sleeper is prescribed or vibrated, or an explicit `[[body]]` starts
/// moving, or free and apart from every other body and wall (it will fall onto them: its
/// square hull, grown by its depth of sensitivity, overlaps none of theirs); quasi-static
/// otherwise. A sleeper placed on the bed counts as at rest (it is placed 1 mm above it).
pub fn step_regime(scene: &Scene) -> StepRegime {
    use ballast_geom::{Aabb, Pose};
    if scene.container.as_ref().is_some_and(|c| c.vibration.is_some()) {
        return StepRegime::Impacts("the container vibrates".into());
    }
    for sleeper in &scene.sleepers {
        if matches!(
            sleeper.drive,
            SleeperDrive::Prescribed(_) | SleeperDrive::Free { exciter: Some(_), .. }
        ) {
            return StepRegime::Impacts(format!("sleeper {} is driven or vibrated", sleeper.id));
        }
    }
    let hull = |shape: &ballast_geom::Polygon, position| shape.aabb(&Pose::new(position, 0.0));
    let obstacles: Vec<(Option<usize>, Aabb)> = scene
        .bodies
        .iter()
        .map(|b| (Some(b.id), hull(&b.shape, b.position)))
        .chain(
            scene
                .container
                .iter()
                .flat_map(|c| c.walls.iter().map(|w| (None, hull(&w.shape, w.position)))),
        )
        .collect();
    for body in &scene.bodies {
        match body.drive {
            Drive::Prescribed(_) => {
                return StepRegime::Impacts(format!("body {} moves as prescribed", body.id));
            }
            Drive::Fixed => continue,
            Drive::Free { .. } => {}
        }
        if body.velocity != ballast_geom::Vec2::ZERO || body.angular_velocity != 0.0 {
            return StepRegime::Impacts(format!("body {} starts moving", body.id));
        }
        let depth = scene.materials[body.material].sensitivity_depth;
        let own = hull(&body.shape, body.position).expanded(depth);
        let touches = obstacles
            .iter()
            .any(|(id, other)| *id != Some(body.id) && own.overlaps(other));
        if !touches {
            return StepRegime::Impacts(format!(
                "body {} starts apart from every other body and wall and will fall onto them",
                body.id
            ));
        }
    }
    StepRegime::QuasiStatic
}

/// Park's `h omega` for `dt = "auto"` in a regime: [`quasi_static_park_h_omega`] when
/// quasi-static, [`AUTO_PARK_STEP_TIMES_OMEGA`] with impacts.
pub fn auto_park_h_omega(regime: &StepRegime, jacobian: Jacobian) -> f64 {
    match regime {
        StepRegime::QuasiStatic => quasi_static_park_h_omega(jacobian),
        StepRegime::Impacts(_) => AUTO_PARK_STEP_TIMES_OMEGA,
    }
}

/// The time step `dt = "auto"` stands for, s: from the stiffest contact and the method
/// ([`AUTO_EXPLICIT_FRACTION`] of the limit for explicit; for Park, `h omega =`
/// [`AUTO_PARK_STEP_TIMES_OMEGA`] where there are impacts and [`quasi_static_park_h_omega`] of
/// the Jacobian in a quasi-static scene, [`step_regime`]), at most
/// 1/[`AUTO_STEPS_PER_VIBRATION_PERIOD`] of the shortest vibration period and
/// 1/[`AUTO_STEPS_PER_LOAD_PERIOD`] of the shortest load cycle, and
/// `duration / `[`AUTO_STEPS_WITHOUT_CONTACT`] without contacts.
pub fn auto_time_step(scene: &Scene) -> f64 {
    auto_time_step_of_scene(scene).0
}

/// [`auto_time_step`] with what limited it and the regime it was chosen for.
pub fn auto_time_step_of_scene(scene: &Scene) -> (f64, AutoStepLimit, StepRegime) {
    let regime = step_regime(scene);
    let (step, limit) = auto_time_step_with(
        stiffest_contact(scene).as_ref(),
        scene.simulation.integrator,
        auto_park_h_omega(&regime, scene.simulation.jacobian),
        highest_frequency(scene),
        highest_load_frequency(scene),
        scene.simulation.duration,
    );
    (step, limit, regime)
}

/// The rule of [`auto_time_step`] on its ingredients, without a scene, where impacts must be
/// resolved: the `stiffest` contact (`None`: no contact can occur), the `integrator`, the
/// highest vibration frequency (Hz) and the duration (s).
pub fn auto_time_step_of(
    stiffest: Option<&ContactFrequency>,
    integrator: Integrator,
    highest_frequency: Option<f64>,
    duration: f64,
) -> f64 {
    auto_time_step_limited_by(stiffest, integrator, highest_frequency, duration).0
}

/// What set an automatic step ([`auto_time_step_limited_by`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AutoStepLimit {
    /// The stiffest contact (the explicit stability limit, or Park's `h omega`).
    Contact,
    /// The vibration of this frequency, Hz.
    Vibration(f64),
    /// The load cycle of this frequency, Hz.
    LoadCycle(f64),
    /// No contact can occur: a thousandth of the duration.
    NoContact,
    /// The duration itself.
    Duration,
}

/// [`auto_time_step_of`] with what limited it.
pub fn auto_time_step_limited_by(
    stiffest: Option<&ContactFrequency>,
    integrator: Integrator,
    highest_frequency: Option<f64>,
    duration: f64,
) -> (f64, AutoStepLimit) {
    auto_time_step_with(
        stiffest,
        integrator,
        AUTO_PARK_STEP_TIMES_OMEGA,
        highest_frequency,
        None,
        duration,
    )
}

/// The automatic step with Park's `h omega` given (`park_h_omega`), and the load cycle's
/// frequency (Hz) as a limit beside the vibration's.
pub fn auto_time_step_with(
    stiffest: Option<&ContactFrequency>,
    integrator: Integrator,
    park_h_omega: f64,
    highest_frequency: Option<f64>,
    load_frequency: Option<f64>,
    duration: f64,
) -> (f64, AutoStepLimit) {
    let mut step = match stiffest {
        None => (duration / AUTO_STEPS_WITHOUT_CONTACT, AutoStepLimit::NoContact),
        Some(c) => match integrator {
            Integrator::Explicit => (AUTO_EXPLICIT_FRACTION * c.critical_step, AutoStepLimit::Contact),
            Integrator::Park => (park_h_omega / c.omega, AutoStepLimit::Contact),
        },
    };
    if let Some(f) = highest_frequency {
        let vibration = 1.0 / (f * AUTO_STEPS_PER_VIBRATION_PERIOD);
        if vibration < step.0 {
            step = (vibration, AutoStepLimit::Vibration(f));
        }
    }
    if let Some(f) = load_frequency {
        let load = 1.0 / (f * AUTO_STEPS_PER_LOAD_PERIOD);
        if load < step.0 {
            step = (load, AutoStepLimit::LoadCycle(f));
        }
    }
    if duration < step.0 {
        step = (duration, AutoStepLimit::Duration);
    }
    step
}

/// Why the scene's automatic step is what it is, in one line for `ballast check` (`None` when
/// the step was given).
pub fn auto_step_explanation(scene: &Scene) -> Option<String> {
    if !scene.simulation.dt_is_auto {
        return None;
    }
    let (_, limit, regime) = auto_time_step_of_scene(scene);
    Some(match (limit, scene.simulation.integrator, regime) {
        (AutoStepLimit::Contact, Integrator::Explicit, _) => format!(
            "why: {AUTO_EXPLICIT_FRACTION} of the explicit stability limit of the stiffest contact, \
             with the dashpots fitted to the step (docs/dynamics.md, section 7)"
        ),
        (AutoStepLimit::Contact, Integrator::Park, StepRegime::Impacts(reason)) => format!(
            "why: {reason}, so impacts must be resolved: h omega = {AUTO_PARK_STEP_TIMES_OMEGA} of the \
             stiffest contact, at which an impact rebounds with its restitution (docs/dynamics.md, \
             section 9)"
        ),
        (AutoStepLimit::Contact, Integrator::Park, StepRegime::QuasiStatic) => format!(
            "why: a quasi-static scene (no vibration, no prescribed motion, bodies at rest in \
             contact or on a filled bed): h omega = {} of the stiffest contact for jacobian = \
             \"{}\", the largest step at which Newton converged with few retries and the answer \
             stayed within bounds on the stiff scenes of `cargo xtask chart` (docs/dynamics.md, \
             section 9); impacts at this step rebound livelier than their restitution",
            quasi_static_park_h_omega(scene.simulation.jacobian),
            scene.simulation.jacobian.name()
        ),
        (AutoStepLimit::Vibration(f), _, _) => format!(
            "why: 1/{AUTO_STEPS_PER_VIBRATION_PERIOD} of the period of the {f} Hz vibration, \
             shorter than what the contacts need"
        ),
        (AutoStepLimit::LoadCycle(f), _, _) => format!(
            "why: 1/{AUTO_STEPS_PER_LOAD_PERIOD} of the period of the {f} Hz load cycle, \
             shorter than what the contacts need"
        ),
        (AutoStepLimit::NoContact, _, _) => {
            format!("why: no contact can occur, so 1/{AUTO_STEPS_WITHOUT_CONTACT} of the duration")
        }
        (AutoStepLimit::Duration, _, _) => "why: the whole duration in one step".to_string(),
    })
}

/// The highest frequency of a sleeper's load cycle in the scene, Hz.
pub fn highest_load_frequency(scene: &Scene) -> Option<f64> {
    scene
        .sleepers
        .iter()
        .filter_map(|s| match &s.drive {
            SleeperDrive::Free {
                load_cycle: Some(c), ..
            } => Some(c.frequency),
            _ => None,
        })
        .reduce(f64::max)
}

/// The highest vibration frequency in the scene, Hz.
pub fn highest_frequency(scene: &Scene) -> Option<f64> {
    use super::model::Motion;
    let mut frequencies = Vec::new();
    if let Some(v) = scene.container.as_ref().and_then(|c| c.vibration) {
        frequencies.push(v.frequency);
    }
    for body in &scene.bodies {
        if let Drive::Prescribed(Motion::Vibration(v)) = body.drive {
            frequencies.push(v.frequency);
        }
    }
    for sleeper in &scene.sleepers {
        match sleeper.drive {
            SleeperDrive::Free { exciter: Some(v), .. } | SleeperDrive::Prescribed(Motion::Vibration(v)) => {
                frequencies.push(v.frequency)
            }
            _ => {}
        }
    }
    frequencies.into_iter().reduce(f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_automatic_step_names_what_limited_it() {
        let contact = contact_frequency(
            &ContactLaw {
                normal_stiffness: 1e8,
                ..Default::default()
            },
            1.0,
            "a stone on the floor".into(),
        );
        let omega = contact.omega;
        let park = |f, duration| auto_time_step_limited_by(Some(&contact), Integrator::Park, f, duration);
        assert_eq!(
            park(None, 1.0),
            (AUTO_PARK_STEP_TIMES_OMEGA / omega, AutoStepLimit::Contact)
        );
        // A 45 Hz vibration allows 1/900 s, far above 0.25 / 1e4 s: the contact still limits.
        assert_eq!(park(Some(45.0), 1.0).1, AutoStepLimit::Contact);
        // A vibration fast enough to need shorter steps than the contact limits instead.
        let fast = 1.0 / (AUTO_STEPS_PER_VIBRATION_PERIOD * 0.5 * AUTO_PARK_STEP_TIMES_OMEGA / omega);
        assert_eq!(park(Some(fast), 1.0).1, AutoStepLimit::Vibration(fast));
        assert_eq!(park(None, 1e-6), (1e-6, AutoStepLimit::Duration));
        assert_eq!(
            auto_time_step_limited_by(None, Integrator::Explicit, None, 2.0),
            (2.0 / AUTO_STEPS_WITHOUT_CONTACT, AutoStepLimit::NoContact)
        );
        let explicit = auto_time_step_limited_by(Some(&contact), Integrator::Explicit, None, 1.0);
        assert_eq!(
            explicit,
            (
                AUTO_EXPLICIT_FRACTION * contact.critical_step,
                AutoStepLimit::Contact
            )
        );
    }

    /// The rule without a scene gives, bit for bit, what a scene file of the same bodies
    /// gives: a fill of one granite against the walls of a vibrated box (the benchmark beds of
    /// xtask build their worlds this way and need the CLI's step).
    #[test]
    fn the_rule_without_a_scene_is_the_rule_of_the_scene() {
        let text = r#"
[simulation]
duration = 1.0
integrator = "explicit"

[[material]]
name = "granite"
density = 2700.0
normal_stiffness = 2e7
restitution = 0.3
friction = 0.6
tangential_stiffness = 1e7
sensitivity_depth = 0.0015

[container]
width = 1.0
height = 0.5
wall_thickness = 0.1

[container.vibration]
mode = "vertical"
amplitude = 0.007
frequency = 45.0

[fill]
method = "lattice"
count = 10

[fill.grading]
sieves_mm = [19.0, 25.4, 38.1, 50.8]
passing_percent = [0.0, 37.5, 95.0, 100.0]
"#;
        let explicit = crate::scene::parse_scene(text, "bed.toml").expect("scene");
        let park =
            crate::scene::parse_scene(&text.replace("\"explicit\"", "\"park\""), "bed.toml").expect("scene");
        let materials = &explicit.materials;
        let stiffest = stiffest_contact_among(
            materials,
            vec![MovingBody::smallest_stone(materials, 0, 19.0 * 1e-3, true)],
            vec![ImmovableBody {
                material: 0,
                description: "the box walls".into(),
            }],
        )
        .expect("a contact");
        assert_eq!(Some(&stiffest), stiffest_contact(&explicit).as_ref());
        for (scene, integrator) in [(&explicit, Integrator::Explicit), (&park, Integrator::Park)] {
            let without = auto_time_step_of(Some(&stiffest), integrator, Some(45.0), 1.0);
            assert_eq!(
                without.to_bits(),
                auto_time_step(scene).to_bits(),
                "{integrator:?}"
            );
            assert_eq!(without.to_bits(), scene.simulation.dt.to_bits(), "{integrator:?}");
        }
    }

    fn example(name: &str) -> String {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../examples")
            .join(name);
        std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
    }

    fn parsed(text: &str) -> Scene {
        crate::scene::parse_scene(text, "scene.toml").unwrap_or_else(|e| panic!("{e}"))
    }

    /// The incline's block starts at rest on the slope: quasi-static. Moving, vibrated or in
    /// flight, the same scene has impacts, and each says why.
    #[test]
    fn the_regime_sees_what_makes_impacts() {
        let incline = example("incline.toml");
        assert_eq!(step_regime(&parsed(&incline)), StepRegime::QuasiStatic);
        let moving = incline.replace("track = [1]", "track = [1]\n") + "velocity = [0.1, 0.0]\n";
        assert_eq!(
            step_regime(&parsed(&moving)),
            StepRegime::Impacts("body 1 starts moving".into())
        );
        // The block lifted 0.5 m above the slope's square hull: it will fall onto it.
        let lifted = incline
            .replace("[[0.389736432, 0.224956699]", "[[0.389736432, 1.224956699]")
            .replace("[0.476338972, 0.274956699]", "[0.476338972, 1.274956699]")
            .replace("[0.451338972, 0.318257969]", "[0.451338972, 1.318257969]")
            .replace("[0.364736432, 0.268257969]", "[0.364736432, 1.268257969]");
        assert_ne!(lifted, incline);
        assert!(matches!(step_regime(&parsed(&lifted)), StepRegime::Impacts(r) if r.contains("apart")));
        let sleeper = example("sleeper-cyclic.toml");
        assert_eq!(step_regime(&parsed(&sleeper)), StepRegime::QuasiStatic);
        let vibrated = example("vibro-vertical.toml");
        assert_eq!(
            step_regime(&parsed(&vibrated)),
            StepRegime::Impacts("the container vibrates".into())
        );
    }

    /// Park's automatic step of a quasi-static scene is the Jacobian's `h omega`; the fill that
    /// shares its method keeps the impact step (a rain of stones is impacts); explicit is
    /// unchanged; a fast load cycle limits the step.
    #[test]
    fn a_quasi_static_scene_gets_the_step_newton_converges_at() {
        let incline = example("incline.toml");
        let omega = |scene: &Scene| stiffest_contact(scene).unwrap().omega;
        for (jacobian, h_omega) in [("block", 3.0), ("krylov", 7.0), ("full", 7.0), ("none", 0.25)] {
            let scene =
                parsed(&incline.replace("jacobian = \"block\"", &format!("jacobian = \"{jacobian}\"")));
            assert_eq!(scene.simulation.jacobian.name(), jacobian);
            assert_eq!(scene.simulation.dt, h_omega / omega(&scene), "{jacobian}");
            assert_eq!(quasi_static_park_h_omega(scene.simulation.jacobian), h_omega);
        }
        let explicit = parsed(&incline.replace("integrator = \"park\"", "integrator = \"explicit\""));
        let stiffest = stiffest_contact(&explicit).unwrap();
        assert_eq!(
            explicit.simulation.dt,
            AUTO_EXPLICIT_FRACTION * stiffest.critical_step
        );

        // The example with Park (the default, block, Jacobian) for its main phase and its fill.
        let sleeper = example("sleeper-cyclic.toml")
            .replacen("jacobian = \"krylov\"\n", "", 1)
            .replace("integrator = \"explicit\"", "integrator = \"park\"");
        assert!(!sleeper.contains("explicit\"") && !sleeper.contains("krylov"));
        let scene = parsed(&sleeper);
        let fill = scene.fill.as_ref().unwrap();
        assert_eq!(scene.simulation.dt, 3.0 / omega(&scene));
        assert_eq!(fill.dt, AUTO_PARK_STEP_TIMES_OMEGA / omega(&scene));
        assert!(auto_step_explanation(&scene).unwrap().contains("quasi-static"));

        let fast = parsed(&sleeper.replace("frequency = 3.0", "frequency = 5000.0"));
        assert_eq!(highest_load_frequency(&fast), Some(5000.0));
        assert_eq!(fast.simulation.dt, 1.0 / (5000.0 * AUTO_STEPS_PER_LOAD_PERIOD));
        assert!(
            auto_step_explanation(&fast)
                .unwrap()
                .contains("5000 Hz load cycle")
        );
    }

    #[test]
    fn undamped_limit_is_two_over_omega_and_damping_lowers_it() {
        assert!((critical_step(100.0, 0.0) - 0.02).abs() < 1e-15);
        assert!(critical_step(100.0, 0.3) < critical_step(100.0, 0.1));
        // Large zeta: h omega -> 1 / zeta.
        let h = critical_step(1.0, 1e6);
        assert!((h * 1e6 - 1.0).abs() < 1e-6);
    }

    #[test]
    fn the_capped_dashpots_branch_bounds_the_limit_of_a_lightly_damped_contact() {
        let law = |normal_damping| ContactLaw {
            normal_stiffness: 1e4,
            normal_damping,
            dashpot_cap: 1.0,
            ..ContactLaw::default()
        };
        // m = 4 kg (not 1, where dividing by the mass and multiplying by it agree): omega = 50
        // rad/s. Lightly damped, the capped branch (2 k_n) governs: sqrt(2)/50; without a dashpot
        // there is no cap and the limit is 2/50.
        let light = contact_frequency(&law(1.0), 4.0, String::new());
        assert_eq!(light.omega, 50.0);
        assert!((light.critical_step - 2f64.sqrt() / 50.0).abs() < 1e-15);
        let undamped = contact_frequency(&law(0.0), 4.0, String::new());
        assert_eq!(undamped.critical_step, critical_step(50.0, 0.0));
        // zeta = 0.5 (c_n = 200 N s/m): the spring-dashpot's 1.236/50 is below it.
        let heavy = contact_frequency(&law(200.0), 4.0, String::new());
        assert_eq!(heavy.critical_step, critical_step(50.0, 0.5));
    }

    /// The explicit step's refit of the stiffest contact's dashpot: at the example's automatic
    /// step the restitution is reached with a slightly heavier dashpot; at a step the map cannot
    /// damp enough (`h omega = 0.7` for `e = 0.3`, below its floor) it is not, and the map's
    /// restitution is reported; a dashpot given as a coefficient is not refitted.
    #[test]
    fn the_explicit_dashpot_fit_says_when_the_step_cannot_give_the_restitution() {
        let scene =
            super::super::parse_scene(&example("vibro-vertical.toml"), "vibro-vertical.toml").unwrap();
        let stiffest = stiffest_contact(&scene).unwrap();
        let fit = explicit_dashpot_fit(&stiffest, scene.simulation.dt).unwrap();
        assert_eq!(fit.restitution, 0.3);
        assert!(fit.reached);
        assert!(fit.fitted_damping_ratio > fit.continuous_damping_ratio, "{fit:?}");
        assert!((fit.achieved_restitution - 0.3).abs() < 1e-3, "{fit:?}");
        let dashpot = stiffest.restitution_dashpot.unwrap();
        let omega = (dashpot.normal_stiffness / dashpot.mass).sqrt();
        let coarse = explicit_dashpot_fit(&stiffest, 0.7 / omega).unwrap();
        assert!(!coarse.reached, "{coarse:?}");
        assert!(coarse.achieved_restitution > 0.4, "{coarse:?}");
        let coefficient = ContactFrequency {
            restitution_dashpot: None,
            ..stiffest
        };
        assert_eq!(explicit_dashpot_fit(&coefficient, scene.simulation.dt), None);
    }
}
