//! The world: bodies, their states, materials, and the stages of the paper's loop that come
//! before integration.
//!
//! Each step of Agapov, Pogorelov & Bidulya runs, in this order (all in
//! [`World::find_contacts`], then [`World::synchronize_elements`]):
//! 1. square hulls and the sorted bound lists, 2. the far level's collision heap (optionally
//!    shortened by circle hulls) and the candidate vertices of each pair: both in
//!    [`ballast_contact::NeighbourList::refresh`], which runs them with a skin and only when
//!    some body has moved far enough to need it (the results are those of running them every
//!    step);
//! 3. the near level tests the candidates with sensitivity cells;
//! 4. contact force elements are created for new vertex-in-cell events, kept for continuing ones
//!    and destroyed for broken ones ([`ballast_contact::ContactElements::synchronize`]);
//! 5. the integrator (`crate::explicit`, `crate::park`) advances the states, evaluating forces
//!    through [`World::evaluate`], which calls the force law of every element.

use crate::body::{Body, BodyKind};
use crate::motion::Vibration;
use ballast_contact::{
    BodyState, CellParams, ContactElement, ContactElements, ContactForce, ContactGeometry, ContactJacobian,
    ContactLaw, ContactMaterial, ElementChanges, ElementKey, ListInputs, NeighbourList, NeighbourStats,
    OwnBlocks, PairLaw, Placement, VertexEdgeContact, VertexOwner, contact_force_and_jacobian_rotated,
    contact_force_and_own_blocks, contact_force_rotated, detect_candidates,
};
use ballast_geom::{Polygon, Pose, Vec2};
use rayon::prelude::*;
use std::time::{Duration, Instant};
use thiserror::Error;

/// Pairs of the neighbour list per parallel chunk of the near level.
const NEAR_CHUNK: usize = 256;

/// Scratch of one chunk of the near level, reused from step to step.
#[derive(Debug, Clone, Default)]
struct NearChunk {
    /// Keys of the contacts found, in key order.
    keys: Vec<ElementKey>,
    /// The contacts of the pair being tested.
    raw: Vec<VertexEdgeContact>,
    /// Vertices deeper than the depth of sensitivity.
    deep: usize,
    /// One pair `(vertex body, edge body)` with a deep vertex.
    deep_pair: Option<(u32, u32)>,
}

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

/// Where contact detection has spent its time, summed over all calls of
/// [`World::find_contacts`] (wall clock).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DetectionTimings {
    /// Placements and the neighbour list (hulls, far level, candidates), when it is rebuilt.
    pub neighbour_list: Duration,
    /// The near level over the candidates.
    pub near_level: Duration,
    /// Element synchronisation.
    pub elements: Duration,
    /// Counts of the neighbour list.
    pub list: NeighbourStats,
}

/// What one contact detection found.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DetectionReport {
    /// Pairs of the neighbour list the near level tested (those with candidate vertices).
    pub heap_pairs: usize,
    /// Whether the neighbour list was rebuilt for this detection.
    pub list_rebuilt: bool,
    /// Element changes.
    pub changes: ElementChanges,
    /// Vertices found deeper than the depth of sensitivity (a fault).
    pub deep_vertices: usize,
    /// One pair `(vertex body, edge body)` with a deep vertex, for diagnostics.
    pub deep_pair: Option<(u32, u32)>,
}

/// Which derivatives an evaluation computes besides the forces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Jacobians {
    /// Forces only.
    ForcesOnly,
    /// Each body's own 3x3 blocks of `dF/dq + alpha dF/dv` (the block-diagonal Jacobian of the
    /// Park method, whose Newton matrix is `alpha^2 M - K`), in [`Evaluation::own_blocks`].
    OwnBlocks {
        /// `alpha` of the implicit formula (`v = alpha q + b_v`), 1/s.
        alpha: f64,
    },
    /// The full 6x6 `dF/dq` and `dF/dv` of every contact, in [`Evaluation::jacobians`].
    All,
}

/// Forces of one evaluation, reused between evaluations.
#[derive(Debug, Clone, Default)]
pub struct Evaluation {
    /// Per element, in element order.
    pub contact_forces: Vec<ContactForce>,
    /// Per element, with [`Jacobians::All`].
    pub jacobians: Vec<ContactJacobian>,
    /// Per element, with [`Jacobians::OwnBlocks`].
    pub own_blocks: Vec<OwnBlocks>,
    /// Generalised force `(F_x, F_y, torque)` on every body: contacts, plus gravity and applied
    /// loads on dynamic bodies.
    pub body_forces: Vec<[f64; 3]>,
    /// Unit rotation of every body at the evaluated states (scratch).
    rotations: Vec<Vec2>,
}

/// Evaluates every element's force and one derivative record (`derivatives`, one per element)
/// in parallel, in element order.
fn evaluate_with<D: Send + Copy + Default>(
    elements: &[ContactElement],
    forces: &mut [ContactForce],
    derivatives: &mut Vec<D>,
    evaluate: impl Fn(&ContactElement) -> (ContactForce, D) + Sync,
) {
    derivatives.resize(elements.len(), D::default());
    forces
        .par_iter_mut()
        .zip(derivatives.par_iter_mut())
        .zip(elements.par_iter())
        .with_min_len(128)
        .for_each(|((f, d), e)| (*f, *d) = evaluate(e));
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
    placements: Vec<Placement>,
    /// Whether `placements` are those of `states` (so evaluations at the current states reuse
    /// their rotations instead of a second sine and cosine per body).
    #[serde(skip)]
    placements_are_current: bool,
    #[serde(skip)]
    near_chunks: Vec<NearChunk>,
    #[serde(skip)]
    detected: Vec<ElementKey>,
    elements: ContactElements,
    #[serde(skip)]
    detected_once: bool,
    #[serde(skip)]
    timings: DetectionTimings,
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
            placements: Vec::new(),
            placements_are_current: false,
            near_chunks: Vec::new(),
            detected: Vec::new(),
            elements: ContactElements::new(),
            detected_once: false,
            timings: DetectionTimings::default(),
        })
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
                angle: pose.angle,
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
        });
        self.states.push(state);
        self.detected_once = false;
        self.placements_are_current = false;
        self.neighbours.invalidate();
        Ok(id as u32)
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

    /// Mutable states (for setting initial conditions and restoring checkpoints).
    pub fn states_mut(&mut self) -> &mut [BodyState] {
        self.placements_are_current = false;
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

    /// Mutable contact elements (integrators commit friction state; checkpoints restore).
    pub fn elements_mut(&mut self) -> &mut ContactElements {
        &mut self.elements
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
        self.detected_once
    }

    /// Marks the detected contacts stale (after states were changed from outside).
    pub fn invalidate_contacts(&mut self) {
        self.detected_once = false;
        self.placements_are_current = false;
        self.neighbours.invalidate();
    }

    /// Where contact detection has spent its time so far, and the neighbour list's counts.
    pub fn detection_timings(&self) -> DetectionTimings {
        DetectionTimings {
            list: self.neighbours.stats(),
            ..self.timings
        }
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
                    angle: pose.angle,
                    velocity,
                    angular_velocity,
                };
            }
        }
    }

    /// Effective mass of a pair, kg: `m1 m2 / (m1 + m2)`, or the dynamic body's mass against a
    /// fixed or driven one.
    fn effective_mass(&self, a: usize, b: usize) -> f64 {
        match (self.bodies[a].is_dynamic(), self.bodies[b].is_dynamic()) {
            (true, true) => {
                let (ma, mb) = (self.bodies[a].mass, self.bodies[b].mass);
                ma * mb / (ma + mb)
            }
            (true, false) => self.bodies[a].mass,
            (false, true) => self.bodies[b].mass,
            (false, false) => 0.0,
        }
    }

    /// Stages 1-4 of the loop for the current states: square hulls and bound lists, far level,
    /// near level, creation and destruction of contact elements.
    pub fn detect_contacts(&mut self) -> DetectionReport {
        let states = std::mem::take(&mut self.states);
        let mut report = self.find_contacts(&states);
        self.states = states;
        self.placements_are_current = true;
        report.changes = self.synchronize_elements();
        report
    }

    /// Stages 1-3 for `states` (the current states, or the end of a step not yet accepted): the
    /// contacts found are kept until [`World::synchronize_elements`], so a step whose end is
    /// faulty (a vertex deeper than `d`) can be rejected with the world unchanged.
    pub fn find_contacts(&mut self, states: &[BodyState]) -> DetectionReport {
        let clock = Instant::now();
        self.placements_are_current = false;
        // One sine and cosine per body per step.
        states
            .par_iter()
            .with_min_len(1024)
            .map(|s| Placement {
                position: s.position,
                rotation: Vec2::from_angle(s.angle),
            })
            .collect_into_vec(&mut self.placements);
        // 1-2. Square hulls, bound lists, far level and candidate vertices: the neighbour list,
        // rebuilt only when a body has moved too far for the last one. Hulls are grown by the
        // cell margin so that a vertex within the margin is still seen.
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
            placements: &self.placements,
            shape: |i: usize| &bodies[i].shape,
            margin: max_depth * detection.margin_fraction,
            circle_filter: detection.circle_filter,
            keep_pair: |a, b| bodies[a as usize].is_dynamic() || bodies[b as usize].is_dynamic(),
            cell: |a, b| cell(a as usize, b as usize),
        });
        let listed = clock.elapsed();

        // 3. Near level over the candidates, in parallel over chunks of the list; chunk results
        // are concatenated in list order so the outcome does not depend on the thread count.
        let clock = Instant::now();
        let pairs = self.neighbours.pairs();
        let chunks = pairs.len().div_ceil(NEAR_CHUNK);
        self.near_chunks.resize_with(chunks, NearChunk::default);
        let (neighbours, placements) = (&self.neighbours, &self.placements);
        self.near_chunks[..chunks]
            .par_iter_mut()
            .enumerate()
            .for_each(|(c, chunk)| {
                chunk.keys.clear();
                chunk.deep = 0;
                chunk.deep_pair = None;
                let start = c * NEAR_CHUNK;
                for (k, &(a, b)) in pairs.iter().enumerate().skip(start).take(NEAR_CHUNK) {
                    let (a, b) = (a as usize, b as usize);
                    chunk.raw.clear();
                    let counts = detect_candidates(
                        &bodies[a].shape,
                        &placements[a],
                        &bodies[b].shape,
                        &placements[b],
                        cell(a, b),
                        neighbours.candidates(k),
                        &mut chunk.raw,
                    );
                    if counts.deep_vertices > 0 {
                        chunk.deep += counts.deep_vertices;
                        // Named (vertex body, edge body), as DetectionReport::deep_pair says.
                        let pair = match counts.first_deep_owner {
                            Some(VertexOwner::Second) => (b as u32, a as u32),
                            _ => (a as u32, b as u32),
                        };
                        chunk.deep_pair.get_or_insert(pair);
                    }
                    chunk.keys.extend(chunk.raw.iter().map(|c| {
                        let (vertex_body, edge_body) = match c.owner {
                            VertexOwner::First => (a, b),
                            VertexOwner::Second => (b, a),
                        };
                        ElementKey {
                            vertex_body: vertex_body as u32,
                            vertex: c.vertex,
                            edge_body: edge_body as u32,
                            edge: c.edge,
                        }
                    }));
                }
            });
        let mut report = DetectionReport {
            heap_pairs: pairs.len(),
            list_rebuilt,
            ..Default::default()
        };
        self.detected.clear();
        for chunk in &self.near_chunks[..chunks] {
            self.detected.extend_from_slice(&chunk.keys);
            report.deep_vertices += chunk.deep;
            if report.deep_pair.is_none() {
                report.deep_pair = chunk.deep_pair;
            }
        }
        // The list is sorted and each pair reports its contacts owner by owner, vertex by
        // vertex: already in element-key order (see `ElementKey`).
        debug_assert!(self.detected.windows(2).all(|w| w[0] < w[1]));
        self.timings.neighbour_list += listed;
        self.timings.near_level += clock.elapsed();
        report
    }

    /// Where a new contact element sits on its bodies and which force law it follows: both
    /// depend on its key alone.
    fn describe(&self, key: &ElementKey) -> (ContactGeometry, ContactLaw) {
        let (vb, eb) = (key.vertex_body as usize, key.edge_body as usize);
        let edge_shape = &self.bodies[eb].shape;
        let geometry = ContactGeometry {
            vertex_local: self.bodies[vb].shape.vertex(key.vertex as usize),
            edge_start_local: edge_shape.vertex(key.edge as usize),
            edge_direction_local: edge_shape.edge_direction(key.edge as usize),
        };
        // The pair law is symmetric in its materials; index it lower body first as before.
        let (a, b) = (vb.min(eb), vb.max(eb));
        let law = self.pair_laws[self.bodies[a].material * self.materials.len() + self.bodies[b].material]
            .law(self.effective_mass(a, b));
        (geometry, law)
    }

    /// Stage 4: creates, keeps (with history) and destroys force elements from the contacts of
    /// the last [`World::find_contacts`], which must have been run on the current states.
    pub fn synchronize_elements(&mut self) -> ElementChanges {
        let clock = Instant::now();
        self.detected_once = true;
        let mut elements = std::mem::take(&mut self.elements);
        let changes = elements.synchronize(&self.detected, |key| self.describe(key));
        self.elements = elements;
        self.timings.elements += clock.elapsed();
        changes
    }

    /// Evaluates all contact forces (and the derivatives `jacobians` asks for) for `states`
    /// at time `t`, with `h` the step over which the friction springs accumulate, and sums the
    /// generalised forces per body (adding gravity and applied loads to dynamic bodies).
    pub fn evaluate(&self, states: &[BodyState], t: f64, h: f64, jacobians: Jacobians, out: &mut Evaluation) {
        let elements = self.elements.as_slice();
        out.contact_forces.resize(elements.len(), ContactForce::default());
        // One sine and cosine per body, not per contact; none at all at the current states,
        // whose rotations the last detection computed.
        let at_current_states = self.placements_are_current
            && std::ptr::eq(states.as_ptr(), self.states.as_ptr())
            && states.len() == self.placements.len();
        if at_current_states {
            out.rotations.clear();
        } else {
            states
                .par_iter()
                .with_min_len(1024)
                .map(|s| Vec2::from_angle(s.angle))
                .collect_into_vec(&mut out.rotations);
        }
        let (rotations, placements) = (&out.rotations, &self.placements);
        let rotation_of = |b: u32| {
            if at_current_states {
                placements[b as usize].rotation
            } else {
                rotations[b as usize]
            }
        };
        let rot = |e: &ContactElement| (rotation_of(e.key.vertex_body), rotation_of(e.key.edge_body));
        let vertex_edge = |e: &ContactElement| {
            (
                &states[e.key.vertex_body as usize],
                &states[e.key.edge_body as usize],
            )
        };
        out.jacobians.clear();
        out.own_blocks.clear();
        match jacobians {
            Jacobians::ForcesOnly => {
                out.contact_forces
                    .par_iter_mut()
                    .zip(elements.par_iter())
                    .with_min_len(256)
                    .for_each(|(f, e)| {
                        let (v, w) = vertex_edge(e);
                        *f = contact_force_rotated(&e.law, &e.geometry, e.spring, h, v, w, rot(e));
                    });
            }
            Jacobians::OwnBlocks { alpha } => {
                evaluate_with(elements, &mut out.contact_forces, &mut out.own_blocks, |e| {
                    let (v, w) = vertex_edge(e);
                    contact_force_and_own_blocks(&e.law, &e.geometry, e.spring, h, v, w, rot(e), alpha)
                });
            }
            Jacobians::All => {
                evaluate_with(elements, &mut out.contact_forces, &mut out.jacobians, |e| {
                    let (v, w) = vertex_edge(e);
                    contact_force_and_jacobian_rotated(&e.law, &e.geometry, e.spring, h, v, w, rot(e))
                });
            }
        }
        let gravity = self.gravity;
        self.bodies
            .par_iter()
            .with_min_len(1024)
            .map(|b| {
                if b.is_dynamic() {
                    let excitation = b
                        .exciter
                        .as_ref()
                        .map_or(Vec2::ZERO, |v| b.mass * v.kinematics(t).2);
                    let w = b.mass * gravity + b.applied_force + excitation;
                    [w.x, w.y, 0.0]
                } else {
                    [0.0; 3]
                }
            })
            .collect_into_vec(&mut out.body_forces);
        // Serial scatter in element order: deterministic whatever the thread count.
        for (e, f) in elements.iter().zip(&out.contact_forces) {
            let v = &mut out.body_forces[e.key.vertex_body as usize];
            v[0] += f.force.x;
            v[1] += f.force.y;
            v[2] += f.torque_vertex;
            let w = &mut out.body_forces[e.key.edge_body as usize];
            w[0] -= f.force.x;
            w[1] -= f.force.y;
            w[2] += f.torque_edge;
        }
    }

    /// Accepts a step: commits the friction state of its final force evaluation (`forces`, in
    /// element order), replaces the states and the time, and synchronises the elements with the
    /// contacts found at the new states (which [`World::find_contacts`] must have been given).
    pub fn accept_step(
        &mut self,
        states: &[BodyState],
        time: f64,
        forces: &[ContactForce],
    ) -> ElementChanges {
        self.elements.commit(forces);
        self.states.copy_from_slice(states);
        self.time = time;
        // By contract the last detection was given these states.
        self.placements_are_current = true;
        self.synchronize_elements()
    }

    /// Kinetic energy of the dynamic bodies, J.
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

    /// Elastic energy stored in the contact springs, J, from an evaluation at the current states.
    pub fn elastic_energy(&self, evaluation: &Evaluation) -> f64 {
        self.elements
            .as_slice()
            .iter()
            .zip(&evaluation.contact_forces)
            .map(|(e, f)| {
                let d = f.depth.max(0.0);
                0.5 * e.law.normal_stiffness * d * d + 0.5 * e.law.tangential_stiffness * f.spring * f.spring
            })
            .sum()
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
