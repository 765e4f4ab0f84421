//! The world: bodies, their states, materials, and the stages of the paper's loop that come
//! before integration.
//!
//! Each step of Agapov, Pogorelov & Bidulya runs, in this order:
//! 1. [`World::detect_contacts`] builds the square hulls and updates the sorted bound lists;
//! 2. the far level gives the collision heap (optionally shortened by circle hulls);
//! 3. the near level tests the heap's pairs with sensitivity cells;
//! 4. contact force elements are created for new vertex-in-cell events, kept for continuing ones
//!    and destroyed for broken ones ([`ballast_contact::ContactElements::synchronize`]);
//! 5. the integrator (`crate::explicit`, `crate::park`) advances the states, evaluating forces
//!    through [`World::evaluate`], which calls the force law of every element.

use crate::body::{Body, BodyKind};
use crate::motion::Vibration;
use ballast_contact::far_level::SweepAndPrune;
use ballast_contact::{
    BodyState, CellParams, ContactElements, ContactForce, ContactGeometry, ContactJacobian, ContactMaterial,
    DetectedContact, ElementChanges, ElementKey, JacobianColumns, PairLaw, Placement, VertexOwner,
    contact_force_and_jacobian_rotated, contact_force_rotated, detect_pair_placed,
};
use ballast_geom::{Aabb, BoundingCircle, Polygon, Pose, Vec2};
use rayon::prelude::*;
use thiserror::Error;

/// Contacts found in one chunk of the heap, deep vertices, and one pair with a deep vertex.
type NearLevelChunk = (Vec<DetectedContact>, usize, Option<(u32, u32)>);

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
}

impl Default for DetectionSettings {
    fn default() -> Self {
        Self {
            circle_filter: true,
            margin_fraction: 0.0,
        }
    }
}

/// What one contact detection found.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DetectionReport {
    /// Pairs in the collision heap (after the circle filter if on).
    pub heap_pairs: usize,
    /// Element changes.
    pub changes: ElementChanges,
    /// Vertices found deeper than the depth of sensitivity (a fault).
    pub deep_vertices: usize,
    /// One pair `(vertex body, edge body)` with a deep vertex, for diagnostics.
    pub deep_pair: Option<(u32, u32)>,
}

/// Forces of one evaluation, reused between evaluations.
#[derive(Debug, Clone, Default)]
pub struct Evaluation {
    /// Per element, in element order.
    pub contact_forces: Vec<ContactForce>,
    /// Per element, when a Jacobian was asked for.
    pub jacobians: Vec<ContactJacobian>,
    /// Generalised force `(F_x, F_y, torque)` on every body: contacts, plus gravity and applied
    /// loads on dynamic bodies.
    pub body_forces: Vec<[f64; 3]>,
    /// Unit rotation of every body at the evaluated states (scratch).
    rotations: Vec<Vec2>,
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
    far_level: SweepAndPrune,
    #[serde(skip)]
    boxes: Vec<Aabb>,
    #[serde(skip)]
    circles: Vec<BoundingCircle>,
    #[serde(skip)]
    placements: Vec<Placement>,
    #[serde(skip)]
    heap: Vec<(u32, u32)>,
    #[serde(skip)]
    detected: Vec<DetectedContact>,
    elements: ContactElements,
    #[serde(skip)]
    detected_once: bool,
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
            far_level: SweepAndPrune::new(),
            boxes: Vec::new(),
            circles: Vec::new(),
            placements: Vec::new(),
            heap: Vec::new(),
            detected: Vec::new(),
            elements: ContactElements::new(),
            detected_once: false,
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
            exciter: def.exciter,
        });
        self.states.push(state);
        self.detected_once = false;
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

    /// Sensitivity cell of a pair: the smaller depth of the two materials.
    fn cell_params(&self, a: usize, b: usize) -> CellParams {
        let depth = self.materials[self.bodies[a].material]
            .sensitivity_depth
            .min(self.materials[self.bodies[b].material].sensitivity_depth);
        CellParams {
            depth,
            margin: self.detection.margin_fraction * depth,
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
        let states = self.states.clone();
        let mut report = self.find_contacts(&states);
        report.changes = self.synchronize_elements();
        report
    }

    /// Stages 1-3 for `states` (the current states, or the end of a step not yet accepted): the
    /// contacts found are kept until [`World::synchronize_elements`], so a step whose end is
    /// faulty (a vertex deeper than `d`) can be rejected with the world unchanged.
    pub fn find_contacts(&mut self, states: &[BodyState]) -> DetectionReport {
        // 1. Square hulls (and circle hulls), enlarged by the cell margin so that a vertex
        // within the margin is still seen by the far level. One sine and cosine per body.
        let n = self.bodies.len();
        self.boxes.clear();
        self.circles.clear();
        self.placements.clear();
        let max_margin = self
            .materials
            .iter()
            .map(|m| m.sensitivity_depth)
            .fold(0.0, f64::max)
            * self.detection.margin_fraction;
        for (body, state) in self.bodies.iter().zip(states) {
            let place = Placement {
                position: state.position,
                rotation: Vec2::from_angle(state.angle),
            };
            let mut min = Vec2::splat(f64::INFINITY);
            let mut max = Vec2::splat(f64::NEG_INFINITY);
            for v in body.shape.vertices() {
                let w = place.position + place.rotation.rotate(*v);
                min = min.min(w);
                max = max.max(w);
            }
            self.boxes.push(Aabb { min, max }.expanded(max_margin));
            // Body frames have the centroid at the origin.
            self.circles.push(BoundingCircle {
                center: state.position,
                radius: body.shape.bounding_radius() + max_margin,
            });
            self.placements.push(place);
        }
        // 2. Far level: incremental sort and sweep; the collision heap.
        self.far_level.update(&self.boxes);
        self.heap.clear();
        if self.detection.circle_filter {
            self.far_level
                .pairs_with_circle_filter(&self.circles, &mut self.heap);
        } else {
            self.heap.extend_from_slice(self.far_level.pairs());
        }
        let bodies = &self.bodies;
        self.heap
            .retain(|&(a, b)| bodies[a as usize].is_dynamic() || bodies[b as usize].is_dynamic());
        debug_assert!(n == 0 || self.heap.iter().all(|&(a, b)| (b as usize) < n && a < b));

        // 3. Near level, in parallel over chunks of the heap; chunk results are concatenated in
        // heap order so the outcome does not depend on the thread count.
        let this = &*self;
        let chunks: Vec<NearLevelChunk> = this
            .heap
            .par_chunks(256)
            .map(|chunk| {
                let mut found = Vec::new();
                let mut raw = Vec::new();
                let mut deep = 0;
                let mut deep_pair = None;
                for &(a, b) in chunk {
                    let (a, b) = (a as usize, b as usize);
                    raw.clear();
                    let counts = detect_pair_placed(
                        &this.bodies[a].shape,
                        &this.placements[a],
                        &this.bodies[b].shape,
                        &this.placements[b],
                        this.cell_params(a, b),
                        &mut raw,
                    );
                    if counts.deep_vertices > 0 {
                        deep += counts.deep_vertices;
                        // Named (vertex body, edge body), as DetectionReport::deep_pair says.
                        let pair = match counts.first_deep_owner {
                            Some(VertexOwner::Second) => (b as u32, a as u32),
                            _ => (a as u32, b as u32),
                        };
                        deep_pair.get_or_insert(pair);
                    }
                    let law = this.pair_laws
                        [this.bodies[a].material * this.materials.len() + this.bodies[b].material]
                        .law(this.effective_mass(a, b));
                    for c in &raw {
                        let (vb, eb) = match c.owner {
                            VertexOwner::First => (a, b),
                            VertexOwner::Second => (b, a),
                        };
                        let edge_shape = &this.bodies[eb].shape;
                        found.push(DetectedContact {
                            key: ElementKey {
                                vertex_body: vb as u32,
                                vertex: c.vertex,
                                edge_body: eb as u32,
                                edge: c.edge,
                            },
                            geometry: ContactGeometry {
                                vertex_local: this.bodies[vb].shape.vertex(c.vertex as usize),
                                edge_start_local: edge_shape.vertex(c.edge as usize),
                                edge_direction_local: edge_shape.edge_direction(c.edge as usize),
                            },
                            law,
                        });
                    }
                }
                (found, deep, deep_pair)
            })
            .collect();
        let mut report = DetectionReport {
            heap_pairs: self.heap.len(),
            ..Default::default()
        };
        self.detected.clear();
        for (found, deep, deep_pair) in chunks {
            self.detected.extend_from_slice(&found);
            report.deep_vertices += deep;
            if report.deep_pair.is_none() {
                report.deep_pair = deep_pair;
            }
        }
        // The heap is sorted and each pair reports its contacts owner by owner, vertex by
        // vertex: already in element-key order (see `ElementKey`).
        debug_assert!(self.detected.windows(2).all(|w| w[0].key < w[1].key));
        report
    }

    /// Stage 4: creates, keeps (with history) and destroys force elements from the contacts of
    /// the last [`World::find_contacts`], which must have been run on the current states.
    pub fn synchronize_elements(&mut self) -> ElementChanges {
        self.detected_once = true;
        self.elements.synchronize(&self.detected)
    }

    /// Evaluates all contact forces (and, if `columns` is given, their Jacobians) for `states`
    /// at time `t`, with `h` the step over which the friction springs accumulate, and sums the
    /// generalised forces per body (adding gravity and applied loads to dynamic bodies).
    pub fn evaluate(
        &self,
        states: &[BodyState],
        t: f64,
        h: f64,
        columns: Option<JacobianColumns>,
        out: &mut Evaluation,
    ) {
        let elements = self.elements.as_slice();
        out.contact_forces.resize(elements.len(), ContactForce::default());
        // One sine and cosine per body, not per contact.
        out.rotations.clear();
        out.rotations
            .extend(states.iter().map(|s| Vec2::from_angle(s.angle)));
        let rotations = &out.rotations;
        let rot = |e: &ballast_contact::ContactElement| {
            (
                rotations[e.key.vertex_body as usize],
                rotations[e.key.edge_body as usize],
            )
        };
        match columns {
            None => {
                out.jacobians.clear();
                out.contact_forces
                    .par_iter_mut()
                    .zip(elements.par_iter())
                    .with_min_len(256)
                    .for_each(|(f, e)| {
                        *f = contact_force_rotated(
                            &e.law,
                            &e.geometry,
                            e.spring,
                            h,
                            &states[e.key.vertex_body as usize],
                            &states[e.key.edge_body as usize],
                            rot(e),
                        );
                    });
            }
            Some(columns) => {
                out.jacobians.resize(elements.len(), ContactJacobian::default());
                out.contact_forces
                    .par_iter_mut()
                    .zip(out.jacobians.par_iter_mut())
                    .zip(elements.par_iter())
                    .with_min_len(128)
                    .for_each(|((f, j), e)| {
                        (*f, *j) = contact_force_and_jacobian_rotated(
                            &e.law,
                            &e.geometry,
                            e.spring,
                            h,
                            &states[e.key.vertex_body as usize],
                            &states[e.key.edge_body as usize],
                            rot(e),
                            columns,
                        );
                    });
            }
        }
        out.body_forces.clear();
        out.body_forces.extend(self.bodies.iter().map(|b| {
            if b.is_dynamic() {
                let excitation = b.exciter.map_or(Vec2::ZERO, |v| b.mass * v.kinematics(t).2);
                let w = b.mass * self.gravity + b.applied_force + excitation;
                [w.x, w.y, 0.0]
            } else {
                [0.0; 3]
            }
        }));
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
