//! The world: bodies, their states, materials, and the stages of the paper's loop that come
//! before integration.
//!
//! Each step of Agapov, Pogorelov & Bidulya runs, in this order (the list is
//! `crate::Integrator::try_step`):
//! 1. square hulls and the sorted bound lists, 2. the far level's collision heap (optionally
//!    shortened by circle hulls) and the candidate vertices of each pair: both in
//!    [`ballast_contact::NeighbourList::refresh`], which runs them with a skin and only when
//!    some body has moved far enough to need it (the results are those of running them every
//!    step), called by [`World::find_contacts`];
//! 3. the near level tests the candidates with sensitivity cells
//!    ([`ballast_contact::NearPass`], also from [`World::find_contacts`], which returns the
//!    [`Detection`] of the proposed step's end);
//! 4. contact force elements are created for new vertex-in-cell events, kept for continuing ones
//!    and destroyed for broken ones ([`ballast_contact::ContactElements::synchronize`], when
//!    [`World::accept_step`] consumes the detection);
//! 5. the integrator (`crate::explicit`, `crate::park`) advances the states, evaluating forces
//!    through [`World::evaluate`], which calls the force law of every element.

use crate::body::{Body, BodyKind, Guidance};
use crate::error::StepError;
use crate::motion::Vibration;
use crate::profile::{Stage, StepProfile};
use ballast_contact::{
    BodyIncidence, BodyState, CellParams, ContactElement, ContactElements, ContactForce, ContactGeometry,
    ContactInput, ContactLaw, ContactMaterial, ContactStatus, ContactStiffness, ElementChanges, ElementKey,
    ElementLaw, ListInputs, NearPass, NeighbourList, NeighbourStats, PairLaw, Side, StepFittedDamping,
    contact_force, contact_force_and_stiffness, reserve_with_slack,
};
use ballast_geom::{Polygon, Pose, Vec2};
use rayon::prelude::*;
use thiserror::Error;

/// A material of the world: bulk properties and its contact parameters.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
pub struct Material {
    /// Name, for messages.
    pub name: String,
    /// Density, kg/m^3.
    pub density: f64,
    /// Out-of-plane thickness of bodies made of it, m.
    pub thickness: f64,
    /// Contact parameters.
    pub contact: ContactMaterial,
    /// Depth of sensitivity `d` of the edges of bodies made of it, m.
    pub sensitivity_depth: f64,
}

/// A body to add: its shape in world coordinates at `t = 0` and how it moves.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyDef {
    /// Shape, world coordinates at t = 0 (any orientation; it is validated already).
    pub shape: Polygon,
    /// Material index.
    pub material: usize,
    /// How it moves. For `Driven` the motion's base pose is replaced by the shape's centroid.
    pub kind: BodyKind,
    /// Initial velocity of the centroid, m/s.
    pub velocity: Vec2,
    /// Initial angular velocity, rad/s.
    pub angular_velocity: f64,
    /// Constant applied force, N.
    pub applied_force: Vec2,
    /// An unbalanced-mass vibrator on a dynamic body: adds the force `m a(t)`, `a(t)` the
    /// acceleration of this vibration (the force that would shake the body alone in the air
    /// with the vibration's amplitude).
    pub exciter: Option<Vibration>,
}

impl BodyDef {
    /// A body of `material` with `shape` and `kind`, at rest: no velocity, spin, applied force
    /// or exciter (set those with struct update syntax, `BodyDef { velocity, ..BodyDef::new(..) }`).
    pub fn new(shape: Polygon, material: usize, kind: BodyKind) -> Self {
        Self {
            shape,
            material,
            kind,
            velocity: Vec2::ZERO,
            angular_velocity: 0.0,
            applied_force: Vec2::ZERO,
            exciter: None,
        }
    }
}

/// Errors of building a world.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum WorldError {
    /// A body names a material index that does not exist.
    #[error("body {body}: material index {material} does not exist")]
    UnknownMaterial {
        /// The body.
        body: usize,
        /// The index.
        material: usize,
    },
    /// A material's parameters are unusable.
    #[error("material `{name}`: {reason}")]
    BadMaterial {
        /// Its name.
        name: String,
        /// What is wrong.
        reason: String,
    },
}

/// Settings of contact detection.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct DetectionSettings {
    /// Shorten the collision heap with circle hulls.
    pub circle_filter: bool,
    /// Outward margin of the cells as a fraction of the depth of sensitivity: elements are
    /// created this far before touching, with zero force until they do.
    pub margin_fraction: f64,
    /// Skin of the neighbour list as a fraction of the largest depth of sensitivity: the far
    /// level and the candidate vertices are rebuilt when a body has moved 0.45 of it. It changes
    /// cost only, never results (`ballast_contact::neighbour_list`); 0 rebuilds every step.
    #[serde(default = "default_skin_fraction")]
    pub skin_fraction: f64,
}

/// Default of [`DetectionSettings::skin_fraction`] (chosen by `cargo xtask bench`, see
/// docs/performance.md).
pub const DEFAULT_SKIN_FRACTION: f64 = 0.5;

fn default_skin_fraction() -> f64 {
    DEFAULT_SKIN_FRACTION
}

impl Default for DetectionSettings {
    fn default() -> Self {
        Self {
            circle_filter: true,
            margin_fraction: 0.0,
            skin_fraction: DEFAULT_SKIN_FRACTION,
        }
    }
}

/// Outward cell margin, as a fraction of the depth of sensitivity, with which implicit methods
/// detect ([`DetectionSettings::for_method`]). An implicit step solves for the end of the step
/// with the elements that exist at its start: without a margin a vertex that arrives during the
/// step has no element until the step after, so its force starts a step late and Park's
/// restitution error is first order in `h` (0.023 at 50 steps per contact). With the margin the
/// element is there, exerting nothing, when the vertex arrives, as long as a step moves a vertex
/// less than the margin relative to the edge (otherwise its element starts a step late, as
/// without a margin; nothing checks this yet).
pub const IMPLICIT_MARGIN_FRACTION: f64 = 0.25;

impl DetectionSettings {
    /// The defaults for `method`: no margin for the explicit method (it evaluates forces where
    /// it detected them, so an element before touching would change nothing and cost time), the
    /// margin [`IMPLICIT_MARGIN_FRACTION`] for Park's.
    pub fn for_method(method: crate::integrator::Method) -> Self {
        let margin_fraction = match method {
            crate::integrator::Method::Explicit => 0.0,
            crate::integrator::Method::Park(_) => IMPLICIT_MARGIN_FRACTION,
        };
        Self {
            margin_fraction,
            ..Self::default()
        }
    }
}

/// What one contact detection found.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DetectionReport {
    /// Pairs of the neighbour list the near level tested (those with candidate vertices).
    pub pairs_tested: usize,
    /// Whether the neighbour list was rebuilt for this detection.
    pub list_rebuilt: bool,
    /// Element changes (after the detection was accepted).
    pub changes: ElementChanges,
    /// Vertices found deeper than the depth of sensitivity (a fault).
    pub deep_vertices: usize,
    /// One pair `(vertex body, edge body)` with a deep vertex, for diagnostics.
    pub deep_pair: Option<(u32, u32)>,
}

/// Depth, as a fraction of the depth of sensitivity `d`, below which a new contact found inside
/// its edge is not a late arrival ([`LateArrivals`]).
pub const LATE_ARRIVAL_DEPTH_FRACTION: f64 = 0.01;

/// New contacts whose vertex was already inside its edge at the end of the step that found them
/// (depth > 0). Park's step solves with the elements that exist at its start, so such a contact
/// exerted no force during that step: its onset is a step late and the energy `k delta^2 / 2` it
/// stores was never paid for by the approach (a dropped stiff block then rebounds livelier than
/// its restitution). The implicit margin ([`IMPLICIT_MARGIN_FRACTION`]) prevents that as long as a
/// step moves a vertex less than the margin relative to its edge; a late arrival says it moved
/// more.
///
/// Only arrivals deeper than [`LATE_ARRIVAL_DEPTH_FRACTION`] of `d` count: in a bed at rest,
/// vertices barely inside an edge (1e-8 m on a resting 1000-stone bed) are found as new contacts
/// when a corner contact changes which body's vertex carries it, with no motion behind them and
/// negligible energy; retrying those made Park-Krylov retry four times per step there.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LateArrivals {
    /// Late arrivals.
    pub count: usize,
    /// The deepest of them, as a fraction of its pair's depth of sensitivity `d`.
    pub deepest_fraction: f64,
}

/// The contacts found at the end of a proposed step (stages 1-3), holding the states they were
/// found for: [`World::accept_step`] consumes it, so a step can only be accepted with the
/// contacts of its own end; dropping it rejects the step.
#[derive(Debug)]
pub struct Detection {
    states: Vec<BodyState>,
    poses: Vec<Pose>,
    keys: Vec<ElementKey>,
    /// What was found.
    pub report: DetectionReport,
}

impl Detection {
    /// The states the contacts were found for.
    pub fn states(&self) -> &[BodyState] {
        &self.states
    }

    /// Whether a vertex was found deeper than the depth of sensitivity (the step must be
    /// rejected).
    pub fn is_faulty(&self) -> bool {
        self.report.deep_vertices > 0
    }
}

/// Which derivatives an evaluation computes besides the forces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Jacobians {
    /// Forces only.
    ForcesOnly,
    /// Every contact's part of `K = dF/dq + alpha dF/dv` (the Park method's Newton matrix is
    /// `alpha^2 M - K`), in [`Evaluation::stiffness`]: the block-diagonal, full and Krylov
    /// Newton matrices are all formed from it.
    Stiffness {
        /// `alpha` of the implicit formula (`v = alpha q + b_v`), 1/s.
        alpha: f64,
    },
}

/// Forces of one evaluation, reused between evaluations.
#[derive(Debug, Clone, Default)]
pub struct Evaluation {
    /// Per element, in element order.
    pub contact_forces: Vec<ContactForce>,
    /// Per element, with [`Jacobians::Stiffness`].
    pub stiffness: Vec<ContactStiffness>,
    /// Generalised force `(F_x, F_y, torque)` on every body: contacts, plus gravity and applied
    /// loads on dynamic bodies.
    pub body_forces: Vec<[f64; 3]>,
    /// Unit rotation of every body at the evaluated states (scratch).
    rotations: Vec<Vec2>,
    /// The elements acting on each body, for the per-body sums.
    incidence: BodyIncidence,
    /// The elements' revision the incidence was built for (0: none).
    incidence_revision: u64,
}

impl Evaluation {
    /// The elements acting on each body, in element order (`ballast_contact::BodyIncidence`),
    /// for the elements this evaluation was made with.
    pub fn incidence(&self) -> &BodyIncidence {
        &self.incidence
    }
}

/// The external force on a body (`World::external_force`).
fn external_force_on(body: &Body, gravity: Vec2, t: f64) -> Vec2 {
    if !body.is_dynamic() {
        return Vec2::ZERO;
    }
    body.mass * gravity + body.applied_load(t)
}

/// The force law's input for element `e` with its resolved law `law` ([`World::law_of`]) at
/// `states`.
#[inline]
fn element_input<'a>(
    e: &'a ContactElement,
    law: &'a ContactLaw,
    states: &'a [BodyState],
    h: f64,
    rotation_of: &impl Fn(u32) -> Vec2,
) -> ContactInput<'a> {
    ContactInput {
        law,
        geometry: &e.geometry,
        spring: e.spring,
        h,
        vertex: &states[e.key.vertex_body as usize],
        edge: &states[e.key.edge_body as usize],
        rotations: (rotation_of(e.key.vertex_body), rotation_of(e.key.edge_body)),
        frozen: None,
    }
}

/// `input` held to element `i`'s status when the evaluation holds statuses.
#[inline]
fn held<'a>(input: ContactInput<'a>, frozen: Option<&[ContactStatus]>, i: usize) -> ContactInput<'a> {
    match frozen {
        Some(statuses) => input.frozen(statuses[i]),
        None => input,
    }
}

/// Sensitivity cell of a pair of bodies: the smaller depth of their two materials.
fn pair_cell_params(
    materials: &[Material],
    bodies: &[Body],
    detection: DetectionSettings,
    a: usize,
    b: usize,
) -> CellParams {
    let depth = materials[bodies[a].material]
        .sensitivity_depth
        .min(materials[bodies[b].material].sensitivity_depth);
    CellParams {
        depth,
        margin: detection.margin_fraction * depth,
    }
}

/// The simulated world.
/// Serialisable for checkpoints: the detection caches are skipped and rebuilt (the far level
/// rebuilds exactly the same sorted heap, contacts are re-detected on the next step).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone)]
pub struct World {
    materials: Vec<Material>,
    pair_laws: Vec<PairLaw>,
    bodies: Vec<Body>,
    /// States of all bodies at [`World::time`].
    states: Vec<BodyState>,
    time: f64,
    gravity: Vec2,
    detection: DetectionSettings,
    dof_bodies: Vec<u32>,
    #[serde(skip)]
    neighbours: NeighbourList,
    #[serde(skip)]
    near_pass: NearPass,
    /// Poses of `states`, from their detection (valid unless `contacts_stale`): evaluations
    /// at the current states reuse their rotations instead of a second sine and cosine per body.
    #[serde(skip)]
    poses: Vec<Pose>,
    /// Buffers of the next detection.
    #[serde(skip)]
    spare_poses: Vec<Pose>,
    #[serde(skip)]
    spare_keys: Vec<ElementKey>,
    elements: ContactElements,
    /// Changes whenever the degrees of freedom change (a body added, a kind changed, a guidance
    /// set, the density scaling set), so that integrators know when to rebuild their DOF tables.
    #[serde(default)]
    dof_revision: u64,
    /// Factor on the inertia (mass and moment of inertia) of every dynamic body in Newton's law,
    /// `>= 1` (1: none); weights and loads keep the real mass ([`World::set_density_scaling`]).
    #[serde(default = "no_scaling")]
    density_scaling: f64,
    /// The explicit step the dashpots given by a restitution are fitted to
    /// ([`World::fit_dashpots_to_step`]); `None`: the continuous law's fit.
    #[serde(default)]
    dashpot_step: Option<f64>,
    /// Per pair of materials (as `pair_laws`), the damping ratio over the scaled step for a
    /// pair given by a restitution; empty until the first fit.
    #[serde(default)]
    step_fits: Vec<Option<StepFittedDamping>>,
    /// Whether the states changed (bodies added, states set from outside, a checkpoint
    /// restored) since contacts were last detected for them.
    #[serde(skip, default = "stale")]
    contacts_stale: bool,
}

fn stale() -> bool {
    true
}

fn no_scaling() -> f64 {
    1.0
}

impl World {
    /// An empty world with these materials and gravity (m/s^2).
    pub fn new(
        materials: Vec<Material>,
        gravity: Vec2,
        detection: DetectionSettings,
    ) -> Result<Self, WorldError> {
        let n = materials.len();
        let mut pair_laws = Vec::with_capacity(n * n);
        for a in &materials {
            if !(a.density > 0.0 && a.thickness > 0.0 && a.sensitivity_depth > 0.0) {
                return Err(WorldError::BadMaterial {
                    name: a.name.clone(),
                    reason: "density, thickness and sensitivity depth must be positive".into(),
                });
            }
            for b in &materials {
                pair_laws.push(PairLaw::between(&a.contact, &b.contact).map_err(|e| {
                    WorldError::BadMaterial {
                        name: a.name.clone(),
                        reason: e.to_string(),
                    }
                })?);
            }
        }
        Ok(Self {
            materials,
            pair_laws,
            bodies: Vec::new(),
            states: Vec::new(),
            time: 0.0,
            gravity,
            detection,
            dof_bodies: Vec::new(),
            neighbours: NeighbourList::new(0.0),
            near_pass: NearPass::new(),
            poses: Vec::new(),
            spare_poses: Vec::new(),
            spare_keys: Vec::new(),
            elements: ContactElements::new(),
            dof_revision: 0,
            density_scaling: 1.0,
            dashpot_step: None,
            step_fits: Vec::new(),
            contacts_stale: true,
        })
    }

    /// Makes room for `additional` more bodies, so that adding a known number of them leaves no
    /// spare capacity behind (a vector grown by doubling keeps up to a third of its bodies'
    /// memory unused: 80 bytes per stone on a 100 000-stone bed).
    pub fn reserve_bodies(&mut self, additional: usize) {
        self.bodies.reserve_exact(additional);
        self.states.reserve_exact(additional);
        self.dof_bodies.reserve_exact(additional);
    }

    /// Adds a body; returns its id (ids are consecutive from 0 in insertion order).
    pub fn add_body(&mut self, def: BodyDef) -> Result<u32, WorldError> {
        let id = self.bodies.len();
        let material = self
            .materials
            .get(def.material)
            .ok_or(WorldError::UnknownMaterial {
                body: id,
                material: def.material,
            })?;
        let (shape, centroid) = def.shape.centered();
        let scale = material.density * material.thickness;
        let mass = scale * shape.area();
        let inertia = scale * shape.second_moment();
        let kind = match def.kind {
            BodyKind::Driven(mut motion) => {
                motion.base = Pose::new(centroid, 0.0);
                BodyKind::Driven(motion)
            }
            other => other,
        };
        let mut state = BodyState {
            position: centroid,
            angle: 0.0,
            velocity: def.velocity,
            angular_velocity: def.angular_velocity,
        };
        if let BodyKind::Driven(motion) = &kind {
            let (pose, velocity, angular_velocity) = motion.at(self.time);
            state = BodyState {
                position: pose.position,
                angle: pose.angle(),
                velocity,
                angular_velocity,
            };
        } else if matches!(kind, BodyKind::Fixed) {
            state.velocity = Vec2::ZERO;
            state.angular_velocity = 0.0;
        }
        if matches!(kind, BodyKind::Dynamic) {
            self.dof_bodies.push(id as u32);
        }
        self.bodies.push(Body {
            shape,
            material: def.material,
            mass,
            inertia,
            kind,
            applied_force: def.applied_force,
            exciter: def.exciter.map(Box::new),
            load_cycle: None,
            guidance: Guidance::Free,
        });
        self.states.push(state);
        self.dof_revision += 1;
        self.invalidate_contacts();
        Ok(id as u32)
    }

    /// Changes the kind of body `id` in place, keeping its pose, its contact elements and their
    /// tangential springs (a box that was fixed while a bed settled starts to vibrate, a stone
    /// is frozen):
    /// - to [`BodyKind::Fixed`]: its velocities become zero;
    /// - to [`BodyKind::Driven`]: the motion's base pose is chosen so that the motion puts the
    ///   body where it is now at the world's time (`base = pose - motion's displacement by
    ///   then`), and its velocities become the motion's (a velocity jump, no position jump);
    /// - to [`BodyKind::Dynamic`]: it keeps its velocities and gains its DOFs; a guidance it
    ///   had holds again, as [`World::set_guidance`] sets it (held DOFs at rest, a rotational
    ///   spring's rest angle the body's angle now).
    ///
    /// The dashpots of its elements are sized again (the effective mass of a pair with a
    /// non-dynamic body is the dynamic one's mass), the degrees of freedom change
    /// ([`World::dof_revision`]) and the contacts are detected again before the next step.
    pub fn set_kind(&mut self, id: usize, kind: BodyKind) {
        let state = &mut self.states[id];
        let kind = match kind {
            BodyKind::Driven(mut motion) => {
                let (reached, velocity, angular_velocity) = motion.at(self.time);
                motion.base = Pose::new(
                    motion.base.position + (state.position - reached.position),
                    motion.base.angle() + (state.angle - reached.angle()),
                );
                state.velocity = velocity;
                state.angular_velocity = angular_velocity;
                BodyKind::Driven(motion)
            }
            BodyKind::Fixed => {
                state.velocity = Vec2::ZERO;
                state.angular_velocity = 0.0;
                BodyKind::Fixed
            }
            BodyKind::Dynamic => BodyKind::Dynamic,
        };
        let id32 = id as u32;
        let listed = self.dof_bodies.binary_search(&id32);
        match (matches!(kind, BodyKind::Dynamic), listed) {
            (true, Err(at)) => self.dof_bodies.insert(at, id32),
            (false, Ok(at)) => {
                self.dof_bodies.remove(at);
            }
            _ => {}
        }
        let made_dynamic = matches!(kind, BodyKind::Dynamic) && !self.bodies[id].is_dynamic();
        self.bodies[id].kind = kind;
        if made_dynamic {
            // Its guidance holds again: the held DOFs at rest, a spring's rest angle from now.
            let guidance = self.bodies[id].guidance;
            self.set_guidance(id, guidance);
        }
        self.dof_revision += 1;
        let mut elements = std::mem::take(&mut self.elements);
        elements.set_laws(|key| self.describe(key).1);
        self.elements = elements;
        self.invalidate_contacts();
    }

    /// Gives body `id` a cyclic load along `-y` (or removes it with `None`), besides its
    /// constant applied force.
    pub fn set_load_cycle(&mut self, id: usize, cycle: Option<crate::motion::LoadCycle>) {
        self.bodies[id].load_cycle = cycle;
    }

    /// Guides dynamic body `id` (does nothing to a fixed or driven body). The velocities of the
    /// held DOFs are set to zero; a rotational spring's rest angle is the body's angle now.
    pub fn set_guidance(&mut self, id: usize, guidance: Guidance) {
        if !self.bodies[id].is_dynamic() {
            return;
        }
        let state = &mut self.states[id];
        let guidance = match guidance {
            Guidance::RotationalSpring { stiffness, .. } => Guidance::RotationalSpring {
                stiffness,
                rest_angle: state.angle,
            },
            other => other,
        };
        let held = guidance.held();
        if held[0] {
            state.velocity.x = 0.0;
        }
        if held[1] {
            state.velocity.y = 0.0;
        }
        if held[2] {
            state.angular_velocity = 0.0;
        }
        self.bodies[id].guidance = guidance;
        self.dof_revision += 1;
        self.invalidate_contacts();
    }

    /// Density (mass) scaling for quasi-static loading (PFC's mass scaling, Yade's
    /// `densityScaling`): the integrators use `scaling` times every dynamic body's mass and
    /// moment of inertia in Newton's law, `s m a = F`, and the dashpots sized from a
    /// restitution use the scaled masses too, so that an impact still has the restitution the
    /// material asks for. Gravity, applied loads and exciters keep the real mass (the weight is
    /// `m g`), so a static equilibrium is unchanged while every motion is `sqrt(scaling)` times
    /// slower and a free fall accelerates at `g / scaling`; the explicit stable step grows by
    /// `sqrt(scaling)`. The energies reported ([`World::kinetic_energy`]) use the real masses.
    /// May be called at any time: the live elements' dashpots are sized again for the new
    /// masses (a fill without scaling followed by a scaled main phase).
    pub fn set_density_scaling(&mut self, scaling: f64) {
        self.density_scaling = scaling;
        self.dof_revision += 1;
        let mut elements = std::mem::take(&mut self.elements);
        elements.set_laws(|key| self.describe(key).1);
        self.elements = elements;
    }

    /// The density scaling (1: none).
    pub fn density_scaling(&self) -> f64 {
        self.density_scaling
    }

    /// Fits the dashpots given by a restitution to the explicit method's step `step` (s), so that
    /// an impact integrated by it rebounds with the requested restitution, or back to the
    /// continuous law's fit (`None`, for Park, whose impacts follow the continuous law).
    ///
    /// The explicit map removes less energy than the law it integrates, the more so the larger
    /// `h omega` (`ballast_contact::step_fitted_damping`): each element's damping ratio is taken
    /// at its own `h sqrt(k_n / m_eff)` from a table per pair, built on the first call. A step
    /// retried as halves keeps the fit of `step` (its impacts come out a little more damped).
    /// May be called at any time: the live elements' dashpots are sized again.
    pub fn fit_dashpots_to_step(&mut self, step: Option<f64>) {
        if step.is_some() && self.step_fits.is_empty() {
            let mut fitted: Vec<(f64, StepFittedDamping)> = Vec::new();
            self.step_fits = self
                .pair_laws
                .iter()
                .map(|pair| {
                    let e = pair.restitution()?;
                    if let Some((_, fit)) = fitted.iter().find(|(x, _)| *x == e) {
                        return Some(fit.clone());
                    }
                    // The pair law fitted the same restitution already, so this cannot fail.
                    let fit = StepFittedDamping::fit(e, ballast_contact::DASHPOT_CAP).ok()?;
                    fitted.push((e, fit.clone()));
                    Some(fit)
                })
                .collect();
        }
        self.dashpot_step = step;
        let mut elements = std::mem::take(&mut self.elements);
        elements.set_laws(|key| self.describe(key).1);
        self.elements = elements;
    }

    /// The explicit step the dashpots are fitted to ([`World::fit_dashpots_to_step`]).
    pub fn dashpot_step(&self) -> Option<f64> {
        self.dashpot_step
    }

    /// A number that changes whenever the degrees of freedom change (bodies added, a kind
    /// changed, guidance set, density scaling set).
    pub fn dof_revision(&self) -> u64 {
        self.dof_revision
    }

    /// The guide's reaction on body `id` from an evaluation at the current states: the force
    /// along x (N) and the moment (N m) the guide exerts, `(None)` for an unguided body. On a held
    /// DOF the acceleration is zero, so the reaction is `m a - F = -F`, minus the net contact and
    /// external force there; a rotational spring's moment is its torque.
    pub fn guide_reaction(&self, id: usize, evaluation: &Evaluation) -> Option<(f64, f64)> {
        let body = &self.bodies[id];
        if !body.is_dynamic() || !body.guidance.is_guided() {
            return None;
        }
        let held = body.guidance.held();
        let f = evaluation.body_forces[id];
        // `0.0 - f`, not `-f`: no reaction of `-0` in the output files.
        let force_x = if held[0] { 0.0 - f[0] } else { 0.0 };
        let moment = if held[2] {
            0.0 - f[2]
        } else {
            body.guidance.spring_torque(self.states[id].angle)
        };
        Some((force_x, moment))
    }

    /// The bodies.
    pub fn bodies(&self) -> &[Body] {
        &self.bodies
    }

    /// The materials.
    pub fn materials(&self) -> &[Material] {
        &self.materials
    }

    /// States of all bodies at the current time.
    pub fn states(&self) -> &[BodyState] {
        &self.states
    }

    /// Mutable states (for setting initial conditions and restoring checkpoints): contacts are
    /// detected afresh, and the states checked, before the next step.
    pub fn states_mut(&mut self) -> &mut [BodyState] {
        self.invalidate_contacts();
        &mut self.states
    }

    /// Ids of the bodies with degrees of freedom, ascending.
    pub fn dof_bodies(&self) -> &[u32] {
        &self.dof_bodies
    }

    /// Current simulated time, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Sets the time (for integrators and checkpoint restore).
    pub fn set_time(&mut self, time: f64) {
        self.time = time;
    }

    /// Gravity, m/s^2.
    pub fn gravity(&self) -> Vec2 {
        self.gravity
    }

    /// The live contact elements.
    pub fn elements(&self) -> &ContactElements {
        &self.elements
    }

    /// Pose of body `id` now.
    pub fn pose(&self, id: usize) -> Pose {
        Pose::new(self.states[id].position, self.states[id].angle)
    }

    /// World vertices of body `id` now.
    pub fn world_vertices(&self, id: usize, out: &mut Vec<Vec2>) {
        self.bodies[id].shape.world_vertices_into(&self.pose(id), out);
    }

    /// Whether contacts were detected for the current states.
    pub fn contacts_are_current(&self) -> bool {
        !self.contacts_stale
    }

    /// Marks the detected contacts stale (after states were changed from outside).
    pub fn invalidate_contacts(&mut self) {
        self.contacts_stale = true;
        self.neighbours.invalidate();
    }

    /// The neighbour list's counts (builds, pairs, candidates, build time).
    pub fn neighbour_stats(&self) -> NeighbourStats {
        self.neighbours.stats()
    }

    /// The detection settings.
    pub fn detection_settings(&self) -> DetectionSettings {
        self.detection
    }

    /// Changes the detection settings; contacts are detected afresh on the next step.
    pub fn set_detection_settings(&mut self, detection: DetectionSettings) {
        self.detection = detection;
        self.invalidate_contacts();
    }

    /// Overwrites the states of driven and fixed bodies with their prescribed motion at `t`.
    pub fn apply_prescribed(&self, states: &mut [BodyState], t: f64) {
        for (body, state) in self.bodies.iter().zip(states.iter_mut()) {
            if let BodyKind::Driven(motion) = &body.kind {
                let (pose, velocity, angular_velocity) = motion.at(t);
                *state = BodyState {
                    position: pose.position,
                    angle: pose.angle(),
                    velocity,
                    angular_velocity,
                };
            }
        }
    }

    /// Effective mass of a pair, kg: `m1 m2 / (m1 + m2)`, or the dynamic body's mass against a
    /// fixed or driven one.
    /// With density scaling, the scaled (inertial) masses: the dashpot that gives a
    /// restitution is sized for the inertia it acts on.
    fn effective_mass(&self, a: usize, b: usize) -> f64 {
        let s = self.density_scaling;
        match (self.bodies[a].is_dynamic(), self.bodies[b].is_dynamic()) {
            (true, true) => {
                let (ma, mb) = (s * self.bodies[a].mass, s * self.bodies[b].mass);
                ma * mb / (ma + mb)
            }
            (true, false) => s * self.bodies[a].mass,
            (false, true) => s * self.bodies[b].mass,
            (false, false) => 0.0,
        }
    }

    /// Stages 1-4 of the loop for the current states (square hulls and bound lists, far level,
    /// near level, creation and destruction of contact elements), when they are stale: after
    /// bodies were added or states were changed from outside. Also checks the states that came
    /// in for non-finite values (the integrators check what they produce themselves).
    pub fn refresh_contacts(&mut self, profile: &mut StepProfile) -> Result<(), StepError> {
        if !self.contacts_stale {
            return Ok(());
        }
        if let Some(b) = self.states.par_iter().with_min_len(4096).position_first(|s| {
            !(s.position.is_finite()
                && s.velocity.is_finite()
                && s.angle.is_finite()
                && s.angular_velocity.is_finite())
        }) {
            return Err(StepError::NonFinite {
                time: self.time,
                body: Some(b as u32),
            });
        }
        self.detect_contacts_profiled(profile);
        Ok(())
    }

    /// Stages 1-4 of the loop for the current states, whether stale or not.
    pub fn detect_contacts(&mut self) -> DetectionReport {
        self.detect_contacts_profiled(&mut StepProfile::default())
    }

    fn detect_contacts_profiled(&mut self, profile: &mut StepProfile) -> DetectionReport {
        let states = std::mem::take(&mut self.states);
        let detection = self.find_contacts(states, profile);
        let report = detection.report;
        // The previous states were taken above: what comes back is an empty buffer.
        let (changes, _) = self.install(detection, profile);
        DetectionReport { changes, ..report }
    }

    /// Stages 1-3 for `states` (the end of a proposed step): poses, the neighbour list
    /// (square hulls, bound lists, far level, candidate vertices; rebuilt only when a body has
    /// moved too far for the last one) and the near level. The world is not changed: the
    /// [`Detection`] is accepted with [`World::accept_step`] or dropped (a step whose end is
    /// faulty, a vertex deeper than `d`, is rejected with the world unchanged).
    pub fn find_contacts(&mut self, states: Vec<BodyState>, profile: &mut StepProfile) -> Detection {
        let clock = profile.start();
        // One sine and cosine per body per step.
        let mut poses = std::mem::take(&mut self.spare_poses);
        states
            .par_iter()
            .with_min_len(1024)
            .map(|s| Pose::new(s.position, s.angle))
            .collect_into_vec(&mut poses);
        // Hulls are grown by the cell margin so that a vertex within the margin is still seen.
        let max_depth = self
            .materials
            .iter()
            .map(|m| m.sensitivity_depth)
            .fold(0.0, f64::max);
        let skin = self.detection.skin_fraction.max(0.0) * max_depth;
        if self.neighbours.skin() != skin {
            self.neighbours = NeighbourList::new(skin);
        }
        let (bodies, materials, detection) = (&self.bodies, &self.materials, self.detection);
        let cell = |a: usize, b: usize| pair_cell_params(materials, bodies, detection, a, b);
        let list_rebuilt = self.neighbours.refresh(ListInputs {
            poses: &poses,
            shape: |i: usize| &bodies[i].shape,
            margin: max_depth * detection.margin_fraction,
            circle_filter: detection.circle_filter,
            keep_pair: |a, b| bodies[a as usize].is_dynamic() || bodies[b as usize].is_dynamic(),
            cell: |a, b| cell(a as usize, b as usize),
        });
        profile.stop(Stage::NeighbourList, clock);
        profile.list_rebuilds += usize::from(list_rebuilt);

        let clock = profile.start();
        let mut keys = std::mem::take(&mut self.spare_keys);
        let found = self
            .near_pass
            .run(&self.neighbours, &poses, |i: usize| &bodies[i].shape, &mut keys);
        profile.stop(Stage::NearLevel, clock);
        Detection {
            states,
            poses,
            keys,
            report: DetectionReport {
                pairs_tested: found.pairs_tested,
                list_rebuilt,
                changes: ElementChanges::default(),
                deep_vertices: found.deep_vertices,
                deep_pair: found.deep_pair,
            },
        }
    }

    /// Element `e`'s full force law: its pair's with its own dashpot.
    #[inline]
    pub fn law_of(&self, e: &ContactElement) -> ContactLaw {
        self.resolve_law(&e.law)
    }

    /// The full force law of an element whose law is `law`.
    #[inline]
    fn resolve_law(&self, law: &ElementLaw) -> ContactLaw {
        law.resolve(self.pair_laws[law.pair as usize].base())
    }

    /// Where a new contact element sits on its bodies and which force law it follows: both
    /// depend on its key alone.
    fn describe(&self, key: &ElementKey) -> (ContactGeometry, ElementLaw) {
        let (vb, eb) = (key.vertex_body as usize, key.edge_body as usize);
        let edge_shape = &self.bodies[eb].shape;
        let geometry = ContactGeometry {
            vertex_local: self.bodies[vb].shape.vertex(key.vertex as usize),
            edge_start_local: edge_shape.vertex(key.edge as usize),
            edge_direction_local: edge_shape.edge_direction(key.edge as usize),
        };
        // The pair law is symmetric in its materials; index it lower body first as before.
        let (a, b) = (vb.min(eb), vb.max(eb));
        let pair = self.bodies[a].material * self.materials.len() + self.bodies[b].material;
        let effective_mass = self.effective_mass(a, b);
        let law = match (
            self.dashpot_step,
            self.step_fits.get(pair).and_then(Option::as_ref),
        ) {
            (Some(h), Some(fit)) if effective_mass > 0.0 => {
                let pair_law = &self.pair_laws[pair];
                let h_omega = StepFittedDamping::scaled_step(h, pair_law.normal_stiffness(), effective_mass);
                pair_law.law_with_damping_ratio(effective_mass, fit.damping_ratio(h_omega))
            }
            _ => self.pair_laws[pair].law(effective_mass),
        };
        let law = ElementLaw {
            pair: pair as u32,
            normal_damping: law.normal_damping,
        };
        (geometry, law)
    }

    /// The late arrivals of a detection (see [`LateArrivals`]): its new contacts (not corner
    /// transfers of a live one) whose vertex is already inside the edge. Costs one force-law
    /// evaluation per new contact.
    pub fn late_arrivals(&self, detection: &Detection) -> LateArrivals {
        let states = &detection.states;
        let mut late = LateArrivals::default();
        for key in self.elements.arrivals(&detection.keys) {
            let (geometry, law) = self.describe(key);
            let law = self.resolve_law(&law);
            let (vb, eb) = (key.vertex_body as usize, key.edge_body as usize);
            let input = ContactInput::new(&law, &geometry, 0.0, 0.0, &states[vb], &states[eb]);
            let depth = contact_force(&input).depth;
            if depth > 0.0 {
                let (a, b) = (vb.min(eb), vb.max(eb));
                let d = pair_cell_params(&self.materials, &self.bodies, self.detection, a, b).depth;
                if depth <= LATE_ARRIVAL_DEPTH_FRACTION * d {
                    continue;
                }
                late.count += 1;
                late.deepest_fraction = late.deepest_fraction.max(depth / d);
            }
        }
        late
    }

    /// Stage 4 for a detection: creates, keeps (with history) and destroys force elements, and
    /// makes the detection's states and poses the world's. Returns the changes and the
    /// world's previous states (a buffer for the caller's next step).
    fn install(
        &mut self,
        detection: Detection,
        profile: &mut StepProfile,
    ) -> (ElementChanges, Vec<BodyState>) {
        let Detection {
            states, poses, keys, ..
        } = detection;
        let clock = profile.start();
        let mut elements = std::mem::take(&mut self.elements);
        let changes = elements.synchronize(&keys, |key| self.describe(key));
        self.elements = elements;
        profile.stop(Stage::Elements, clock);
        self.spare_keys = keys;
        self.spare_poses = std::mem::replace(&mut self.poses, poses);
        self.contacts_stale = false;
        (changes, std::mem::replace(&mut self.states, states))
    }

    /// Evaluates all contact forces (and the derivatives `jacobians` asks for) for `states`
    /// at time `t`, with `h` the step over which the friction springs accumulate, and sums the
    /// generalised forces per body (adding gravity and applied loads to dynamic bodies).
    pub fn evaluate(&self, states: &[BodyState], t: f64, h: f64, jacobians: Jacobians, out: &mut Evaluation) {
        self.evaluate_at(states, false, t, h, jacobians, None, out);
    }

    /// [`World::evaluate`] with each element's law held to `statuses[i]` (element order; the
    /// frozen active set of an implicit step, `ballast_contact::force_law` module docs).
    pub fn evaluate_held(
        &self,
        states: &[BodyState],
        t: f64,
        h: f64,
        jacobians: Jacobians,
        statuses: &[ContactStatus],
        out: &mut Evaluation,
    ) {
        self.evaluate_at(states, false, t, h, jacobians, Some(statuses), out);
    }

    /// [`World::evaluate`] at the world's current states, reusing the rotations their detection
    /// computed (no sine or cosine at all).
    pub fn evaluate_current(&self, t: f64, h: f64, jacobians: Jacobians, out: &mut Evaluation) {
        self.evaluate_at(&self.states, !self.contacts_stale, t, h, jacobians, None, out);
    }

    // The one kernel behind the three public evaluations, each of which fixes some arguments.
    #[allow(clippy::too_many_arguments)]
    fn evaluate_at(
        &self,
        states: &[BodyState],
        poses_are_current: bool,
        t: f64,
        h: f64,
        jacobians: Jacobians,
        frozen: Option<&[ContactStatus]>,
        out: &mut Evaluation,
    ) {
        let elements = self.elements.as_slice();
        debug_assert!(frozen.is_none_or(|f| f.len() == elements.len()));
        reserve_with_slack(&mut out.contact_forces, elements.len());
        out.contact_forces.resize(elements.len(), ContactForce::default());
        // One sine and cosine per body, not per contact; none at all at the current states,
        // whose rotations the last detection computed.
        if poses_are_current {
            out.rotations.clear();
        } else {
            states
                .par_iter()
                .with_min_len(1024)
                .map(|s| Vec2::from_angle(s.angle))
                .collect_into_vec(&mut out.rotations);
        }
        let (rotations, poses) = (&out.rotations, &self.poses);
        let rotation_of = |b: u32| {
            if poses_are_current {
                poses[b as usize].rotation()
            } else {
                rotations[b as usize]
            }
        };
        match jacobians {
            Jacobians::ForcesOnly => {
                out.stiffness.clear();
                out.contact_forces
                    .par_iter_mut()
                    .zip(elements.par_iter())
                    .enumerate()
                    .with_min_len(256)
                    .for_each(|(i, (f, e))| {
                        let law = self.law_of(e);
                        *f = contact_force(&held(element_input(e, &law, states, h, &rotation_of), frozen, i))
                    });
            }
            Jacobians::Stiffness { alpha } => {
                // Every entry is written below: a buffer of the right length (the Krylov
                // solver hands its last one back) is not cleared first.
                reserve_with_slack(&mut out.stiffness, elements.len());
                out.stiffness.resize(elements.len(), ContactStiffness::default());
                out.contact_forces
                    .par_iter_mut()
                    .zip(out.stiffness.par_iter_mut())
                    .zip(elements.par_iter())
                    .enumerate()
                    .with_min_len(128)
                    .for_each(|(i, ((f, k), e))| {
                        (*f, *k) = contact_force_and_stiffness(
                            &held(
                                element_input(e, &self.law_of(e), states, h, &rotation_of),
                                frozen,
                                i,
                            ),
                            alpha,
                        )
                    });
            }
        }
        // The per-body lists change only when the elements do: once per step, however many
        // times Newton evaluates within it.
        let revision = self.elements.revision();
        if revision == 0 || revision != out.incidence_revision || out.incidence.bodies() != self.bodies.len()
        {
            out.incidence.rebuild(elements, self.bodies.len());
            out.incidence_revision = revision;
        }
        // Each body sums its external force and then its elements' forces in element order, the
        // order of a serial scatter: bitwise the same sums whatever the thread count.
        let gravity = self.gravity;
        let (incidence, forces) = (&out.incidence, &out.contact_forces);
        self.bodies
            .par_iter()
            .zip(states.par_iter())
            .enumerate()
            .with_min_len(1024)
            .map(|(id, (b, s))| {
                let w = external_force_on(b, gravity, t);
                let mut sum = [w.x, w.y, b.guidance.spring_torque(s.angle)];
                for (element, side) in incidence.of(id) {
                    let f = &forces[element];
                    match side {
                        Side::Vertex => {
                            sum[0] += f.force.x;
                            sum[1] += f.force.y;
                            sum[2] += f.torque_vertex;
                        }
                        Side::Edge => {
                            sum[0] -= f.force.x;
                            sum[1] -= f.force.y;
                            sum[2] += f.torque_edge;
                        }
                    }
                }
                sum
            })
            .collect_into_vec(&mut out.body_forces);
    }

    /// Rejects a detection (its step is retried or failed): its pose and key buffers go back to
    /// the world for the next detection, so that a retry allocates nothing, and its states are
    /// given back for the caller's next proposal.
    pub fn reject(&mut self, detection: Detection) -> Vec<BodyState> {
        let Detection {
            states, poses, keys, ..
        } = detection;
        self.spare_keys = keys;
        self.spare_poses = poses;
        states
    }

    /// Accepts a step: commits the friction state of its final force evaluation (`forces`, in
    /// element order), makes the detection's states (the step's end) and `time` the world's,
    /// and synchronises the elements with the contacts found there (stage 4). Returns the
    /// element changes and the previous states (a buffer for the caller's next step).
    pub fn accept_step(
        &mut self,
        detection: Detection,
        time: f64,
        forces: &[ContactForce],
        profile: &mut StepProfile,
    ) -> (ElementChanges, Vec<BodyState>) {
        let clock = profile.start();
        self.elements.commit(forces);
        self.time = time;
        profile.stop(Stage::Accept, clock);
        self.install(detection, profile)
    }

    /// The external force on body `id` at time `t`, N: its weight, applied load, cyclic load and
    /// the force of its exciter (zero on fixed and driven bodies, whose motion is prescribed).
    pub fn external_force(&self, id: usize, t: f64) -> Vec2 {
        external_force_on(&self.bodies[id], self.gravity, t)
    }

    /// Kinetic energy of the dynamic bodies, J, with their real masses (not the scaled inertia
    /// of [`World::set_density_scaling`]).
    pub fn kinetic_energy(&self) -> f64 {
        self.bodies
            .iter()
            .zip(&self.states)
            .filter(|(b, _)| b.is_dynamic())
            .map(|(b, s)| {
                0.5 * b.mass * s.velocity.length_squared() + 0.5 * b.inertia * s.angular_velocity.powi(2)
            })
            .sum()
    }

    /// Potential energy of the dynamic bodies in gravity, J (zero at the origin).
    pub fn potential_energy(&self) -> f64 {
        self.bodies
            .iter()
            .zip(&self.states)
            .filter(|(b, _)| b.is_dynamic())
            .map(|(b, s)| -b.mass * self.gravity.dot(s.position))
            .sum()
    }

    /// Elastic energy stored in the contact springs and the guides' rotational springs, J, from
    /// an evaluation at the current states.
    pub fn elastic_energy(&self, evaluation: &Evaluation) -> f64 {
        let contacts: f64 = self
            .elements
            .as_slice()
            .iter()
            .zip(&evaluation.contact_forces)
            .map(|(e, f)| {
                let d = f.depth.max(0.0);
                let law = self.pair_laws[e.law.pair as usize].base();
                0.5 * law.normal_stiffness * d * d + 0.5 * law.tangential_stiffness * f.spring * f.spring
            })
            .sum();
        let guides: f64 = self
            .bodies
            .iter()
            .zip(&self.states)
            .map(|(b, s)| {
                let torque = b.guidance.spring_torque(s.angle);
                let k = b.guidance.rotational_stiffness();
                if k > 0.0 { 0.5 * torque * torque / k } else { 0.0 }
            })
            .sum();
        contacts + guides
    }

    /// Power delivered to the bodies by driven bodies through contacts, W, for an evaluation at
    /// `states` (used to book the energy a vibrating box puts in).
    pub fn driven_power(&self, states: &[BodyState], evaluation: &Evaluation) -> f64 {
        self.bodies
            .iter()
            .zip(states)
            .zip(&evaluation.body_forces)
            .filter(|((b, _), _)| matches!(b.kind, BodyKind::Driven(_)))
            .map(|((_, s), f)| -(f[0] * s.velocity.x + f[1] * s.velocity.y + f[2] * s.angular_velocity))
            .sum()
    }
}
