//! The public stepper: one accepted step = propose with the chosen method, find the contacts at
//! the proposed end, reject it on a fault, otherwise accept it (commit friction state, states and
//! contact elements). Faulty steps can be retried with smaller steps.

use crate::error::StepError;
use crate::explicit::Explicit;
use crate::newton::{DofData, JacobianMode, NewtonSettings};
use crate::park::Park;
use crate::world::{DetectionReport, Evaluation, World};
use ballast_contact::{BodyState, ElementChanges};
use rayon::prelude::*;

/// The integration method.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Symplectic Euler, the explicit reference.
    Explicit,
    /// Park's stiffly stable method with the given Jacobian simplification.
    Park(JacobianMode),
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Method::Explicit => write!(f, "explicit"),
            Method::Park(JacobianMode::None) => write!(f, "park-none"),
            Method::Park(JacobianMode::Block) => write!(f, "park-block"),
            Method::Park(JacobianMode::Full) => write!(f, "park-full"),
        }
    }
}

/// What an accepted step did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepReport {
    /// Newton iterations (linear solves) over the accepted (sub)steps.
    pub newton_iterations: usize,
    /// Force evaluations.
    pub force_evaluations: usize,
    /// Contact detection at the step's end.
    pub detection: DetectionReport,
    /// Element changes at the step's end.
    pub changes: ElementChanges,
    /// Substeps taken (1 without retries).
    pub substeps: usize,
    /// Faults that were recovered by retrying with smaller steps.
    pub retries: usize,
}

/// Integrates a [`World`] with one method.
#[derive(Debug)]
pub struct Integrator {
    method: Method,
    dofs: Option<DofData>,
    explicit: Explicit,
    park: Park,
    end_states: Vec<BodyState>,
    /// Retry a faulty step as two halves, at most this many times nested (0 = no retry).
    pub max_halvings: u32,
}

impl std::fmt::Debug for DofData {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DofData")
            .field("dynamic_bodies", &self.bodies.len())
            .finish()
    }
}

impl Integrator {
    /// An integrator with `method` and Newton settings (ignored by the explicit method).
    pub fn new(method: Method, newton: NewtonSettings) -> Self {
        let mode = match method {
            Method::Park(mode) => mode,
            Method::Explicit => JacobianMode::Block,
        };
        Self {
            method,
            dofs: None,
            explicit: Explicit::default(),
            park: Park::new(mode, newton),
            end_states: Vec::new(),
            max_halvings: 0,
        }
    }

    /// The method.
    pub fn method(&self) -> Method {
        self.method
    }

    /// The integrator's own state (Park's history) for a checkpoint.
    pub fn history(&self) -> crate::park::ParkHistory {
        self.park.history()
    }

    /// Restores a checkpointed history (the world is restored separately).
    pub fn restore_history(&mut self, history: crate::park::ParkHistory) {
        self.park.restore(history);
    }

    /// Forgets Park's history (the next step starts up again).
    pub fn restart(&mut self) {
        self.park.restart();
    }

    /// Symbolic factorisations built and reused (full Jacobian mode).
    pub fn symbolic_counts(&self) -> (usize, usize) {
        self.park.solver.symbolic_counts()
    }

    /// The forces of the last accepted step's final evaluation (explicit: at the step's start;
    /// Park: at its end).
    pub fn last_evaluation(&self) -> &Evaluation {
        match self.method {
            Method::Explicit => &self.explicit.evaluation,
            Method::Park(_) => &self.park.solver.evaluation,
        }
    }

    /// Advances `world` by `h`, retrying a faulty step as two halves up to `max_halvings` deep
    /// (Park restarts its start-up at each change of step). On failure the world is left at the
    /// last accepted state.
    pub fn step(&mut self, world: &mut World, h: f64) -> Result<StepReport, StepError> {
        let mut report = StepReport::default();
        self.step_recursive(world, h, self.max_halvings, &mut report)?;
        Ok(report)
    }

    fn step_recursive(
        &mut self,
        world: &mut World,
        h: f64,
        halvings: u32,
        report: &mut StepReport,
    ) -> Result<(), StepError> {
        match self.try_step(world, h, report) {
            Ok(()) => Ok(()),
            Err(_) if halvings > 0 => {
                report.retries += 1;
                self.park.restart();
                self.step_recursive(world, 0.5 * h, halvings - 1, report)?;
                self.step_recursive(world, 0.5 * h, halvings - 1, report)?;
                self.park.restart();
                Ok(())
            }
            Err(e) => Err(e),
        }
    }

    /// One attempt: the world changes only if the step is accepted.
    fn try_step(&mut self, world: &mut World, h: f64, report: &mut StepReport) -> Result<(), StepError> {
        let stale = self
            .dofs
            .as_ref()
            .is_none_or(|d| d.slot.len() != world.bodies().len());
        if stale {
            // Bodies are only ever appended, so the history of the existing dynamic bodies
            // stays valid; Park restarts by itself when the number of DOFs changes.
            self.dofs = Some(DofData::of(world));
        }
        // A state made non-finite from outside (or by a bug) must not be integrated: Park's
        // history would hide it.
        if let Some(b) = world.states().par_iter().with_min_len(4096).position_first(|s| {
            !(s.position.is_finite()
                && s.velocity.is_finite()
                && s.angle.is_finite()
                && s.angular_velocity.is_finite())
        }) {
            return Err(StepError::NonFinite {
                time: world.time(),
                body: Some(b as u32),
            });
        }
        if !world.contacts_are_current() {
            world.detect_contacts();
        }
        let dofs = self.dofs.as_ref().expect("set above");
        let t_new = world.time() + h;
        let (states, forces) = match self.method {
            Method::Explicit => {
                self.explicit.propose(world, dofs, h)?;
                report.force_evaluations += 1;
                (&self.explicit.next, &self.explicit.evaluation.contact_forces)
            }
            Method::Park(_) => {
                let iterations = self.park.propose(world, dofs, h)?;
                report.newton_iterations += iterations;
                report.force_evaluations += iterations + 1;
                (
                    &self.park.solver.trial,
                    &self.park.solver.evaluation.contact_forces,
                )
            }
        };
        self.end_states.clear();
        self.end_states.extend_from_slice(states);
        let detection = world.find_contacts(&self.end_states);
        if detection.deep_vertices > 0 {
            let (vertex_body, edge_body) = detection.deep_pair.unwrap_or((u32::MAX, u32::MAX));
            return Err(StepError::DeepPenetration {
                time: t_new,
                count: detection.deep_vertices,
                vertex_body,
                edge_body,
            });
        }
        report.changes = world.accept_step(&self.end_states, t_new, forces);
        if let Method::Park(_) = self.method {
            self.park.accept(dofs);
        }
        report.detection = detection;
        report.substeps += 1;
        Ok(())
    }
}
