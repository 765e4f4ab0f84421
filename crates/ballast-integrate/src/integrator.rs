//! The public stepper: one accepted step = propose with the chosen method, find the contacts at
//! the proposed end, reject it on a fault, otherwise accept it (commit friction state, states and
//! contact elements). Faulty steps can be retried with smaller steps. [`Integrator::try_step`]
//! is the list of the stages, in the paper's order; each is timed into a [`StepProfile`].

use crate::error::StepError;
use crate::explicit::Explicit;
use crate::newton::{DofData, JacobianMode, NewtonSettings};
use crate::park::Park;
use crate::profile::StepProfile;
use crate::world::{DetectionReport, Evaluation, World};
use ballast_contact::{BodyState, ElementChanges};

/// The retry policy a simulation should use unless it has a reason not to: a faulty step
/// (a vertex deeper than `d`, Newton not converged) is retried as two halves, three times
/// nested (down to an eighth of the step).
pub const DEFAULT_MAX_HALVINGS: u32 = 3;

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
            Method::Park(JacobianMode::Krylov) => write!(f, "park-krylov"),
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
    /// Late arrivals accepted (Park only, [`crate::world::LateArrivals`]): at the deepest retry,
    /// or with [`Integrator::retry_late_arrivals`] off.
    pub late_arrivals: usize,
    /// The deepest of them, as a fraction of the depth of sensitivity.
    pub deepest_late_arrival: f64,
}

/// Integrates a [`World`] with one method.
#[derive(Debug)]
pub struct Integrator {
    method: Method,
    dofs: Option<DofData>,
    explicit: Explicit,
    park: Park,
    profile: StepProfile,
    /// Retry a faulty step as two halves, at most this many times nested (0 = no retry).
    pub max_halvings: u32,
    /// Treat a late arrival of an implicit step as a fault to retry as halves (while
    /// `max_halvings` allows): the step near an impact then shrinks until each vertex moves
    /// less than the detection margin per step, which keeps an impact's restitution (on by
    /// default).
    pub retry_late_arrivals: bool,
    /// Keep a step that had to be retried subdivided until it has gone calmly, instead of
    /// returning to the whole step at once ([`StepControl`]; off by default).
    pub adaptive: bool,
    control: StepControl,
}

/// Adaptive step control: the caller's step `h` is taken as `2^level` substeps of
/// `h / 2^level`. A failed substep raises the level (the substep is retried as halves, as the
/// plain retry does, but the level stays), and after `patience` substeps in a row without a
/// failure the level falls by one at the next point where a substep twice as long ends on the
/// same grid, so the caller's step always ends where it asked. A failure soon after a
/// coarsening (within `patience` substeps of it) doubles the patience, up to
/// [`StepControl::MAX_PATIENCE`]; a coarsening that holds halves it again, down to
/// [`StepControl::MIN_PATIENCE`]. Park carries its history over each halving and doubling
/// (`crate::park`), so a change of level costs no start-up. It is the automatic incrementation
/// of implicit structural codes (Abaqus halves an increment that did not converge and enlarges
/// it again after increments that converged easily), on a power-of-two grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct StepControl {
    /// Substeps are `h / 2^level`.
    pub level: u32,
    /// Substeps accepted at this level since it was reached or since the last failure.
    pub calm: u32,
    /// Calm substeps needed before coarsening.
    pub patience: u32,
    /// Whether the current level was reached by coarsening (a failure there doubles the
    /// patience).
    pub coarsened: bool,
}

impl StepControl {
    /// Fewest calm substeps before a coarsening (Park needs five steps of history at a step to
    /// double it).
    pub const MIN_PATIENCE: u32 = 8;
    /// Most calm substeps asked for before a coarsening.
    pub const MAX_PATIENCE: u32 = 1024;
    /// Most levels the control uses, whatever `max_halvings` says (a substep of `h / 2^40`).
    pub const MAX_LEVELS: u32 = 40;
}

impl Default for StepControl {
    fn default() -> Self {
        Self {
            level: 0,
            calm: 0,
            patience: Self::MIN_PATIENCE,
            coarsened: false,
        }
    }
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
            profile: StepProfile::default(),
            max_halvings: 0,
            retry_late_arrivals: true,
            adaptive: false,
            control: StepControl::default(),
        }
    }

    /// The method.
    pub fn method(&self) -> Method {
        self.method
    }

    /// The integrator's own state (Park's history, the step control) for a checkpoint.
    pub fn history(&self) -> crate::park::ParkHistory {
        let mut history = self.park.history();
        history.control = self.control;
        history
    }

    /// Restores a checkpointed history (the world is restored separately).
    pub fn restore_history(&mut self, history: crate::park::ParkHistory) {
        self.control = history.control;
        self.park.restore(history);
    }

    /// The adaptive step control's state (its level 0 without [`Integrator::adaptive`]).
    pub fn step_control(&self) -> StepControl {
        self.control
    }

    /// Forgets Park's history (the next step starts up again) and the step control's level.
    pub fn restart(&mut self) {
        self.park.restart();
        self.control = StepControl::default();
    }

    /// The step profile: time per stage and work counts since the last reset.
    pub fn profile(&self) -> &StepProfile {
        &self.profile
    }

    /// Switches the timing of the stages on or off (off by default; the counts are kept
    /// either way) and zeroes the profile.
    pub fn set_profiling(&mut self, enabled: bool) {
        self.profile = StepProfile::default();
        self.profile.set_enabled(enabled);
    }

    /// Zeroes the profile's sums and counts.
    pub fn reset_profile(&mut self) {
        self.profile.reset();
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
        if self.adaptive {
            self.step_adaptive(world, h, &mut report)?;
        } else {
            self.step_recursive(world, h, self.max_halvings, &mut report)?;
        }
        self.profile.steps += 1;
        self.profile.substeps += report.substeps;
        self.profile.retries += report.retries;
        self.profile.newton_iterations += report.newton_iterations;
        self.profile.force_evaluations += report.force_evaluations;
        Ok(report)
    }

    fn step_recursive(
        &mut self,
        world: &mut World,
        h: f64,
        halvings: u32,
        report: &mut StepReport,
    ) -> Result<(), StepError> {
        match self.try_step(world, h, halvings > 0, report) {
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

    /// `h` in substeps of the adaptive step control ([`StepControl`]), at most `max_halvings`
    /// (and [`StepControl::MAX_LEVELS`]) levels deep. On failure at the deepest level the world is left at the last accepted
    /// substep.
    fn step_adaptive(&mut self, world: &mut World, h: f64, report: &mut StepReport) -> Result<(), StepError> {
        let deepest = self.max_halvings.min(StepControl::MAX_LEVELS);
        let control = &mut self.control;
        control.level = control.level.min(deepest);
        // Progress through `h` in units of the deepest substep.
        let whole = 1u64 << deepest;
        let mut done = 0u64;
        while done < whole {
            let level = self.control.level;
            let substep = h / (1u64 << level) as f64;
            match self.try_step(world, substep, level < deepest, report) {
                Ok(()) => {
                    done += 1 << (deepest - level);
                    let control = &mut self.control;
                    control.calm += 1;
                    if control.coarsened && control.calm >= control.patience {
                        // The coarsening held.
                        control.patience = (control.patience / 2).max(StepControl::MIN_PATIENCE);
                        control.coarsened = false;
                    }
                    let coarser = 1u64 << (deepest - level + 1);
                    if level > 0 && control.calm >= control.patience && done.is_multiple_of(coarser) {
                        control.level -= 1;
                        control.calm = 0;
                        control.coarsened = true;
                    }
                }
                Err(_) if level < deepest => {
                    report.retries += 1;
                    let control = &mut self.control;
                    if control.coarsened {
                        control.patience = (2 * control.patience).min(StepControl::MAX_PATIENCE);
                    }
                    control.level += 1;
                    control.calm = 0;
                    control.coarsened = false;
                }
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }

    /// One attempt, as the stages of the paper's loop: the world changes only if the step is
    /// accepted.
    fn try_step(
        &mut self,
        world: &mut World,
        h: f64,
        can_retry: bool,
        report: &mut StepReport,
    ) -> Result<(), StepError> {
        let profile = &mut self.profile;
        // The degrees of freedom changed (a body added, a kind or a guidance changed, the
        // density scaling set): the DOF tables are built again and Park's history restarts.
        if self
            .dofs
            .as_ref()
            .is_none_or(|d| d.revision != world.dof_revision())
        {
            // Even where their number stays (a guidance set, a body frozen and another
            // released) the DOFs may be others: the history must start again.
            if self.dofs.is_some() {
                self.park.restart();
            }
            self.dofs = Some(DofData::of(world));
        }
        let dofs = self.dofs.as_ref().expect("set above");
        // Stages 1-4 for states set from outside (checked for non-finite values: Park's history
        // would hide them).
        world.refresh_contacts(profile)?;
        let t_new = world.time() + h;

        // Stage 5: integrate — forces of the elements, the method's update (and for Park the
        // Newton iterations with their Jacobian blocks and linear solves).
        let (end_states, forces) = match self.method {
            Method::Explicit => {
                self.explicit.propose(world, dofs, h, profile)?;
                report.force_evaluations += 1;
                (
                    std::mem::take(&mut self.explicit.next),
                    &self.explicit.evaluation.contact_forces,
                )
            }
            Method::Park(_) => {
                let outcome = self.park.propose(world, dofs, h, profile)?;
                report.newton_iterations += outcome.iterations;
                report.force_evaluations += outcome.evaluations;
                (
                    std::mem::take(&mut self.park.solver.trial),
                    &self.park.solver.evaluation.contact_forces,
                )
            }
        };

        // Stages 1-3 at the proposed end: neighbour list (hulls, bound lists, far level,
        // candidates), near level.
        let detection = world.find_contacts(end_states, profile);
        if detection.is_faulty() {
            let found = detection.report;
            let (vertex_body, edge_body) = found.deep_pair.unwrap_or((u32::MAX, u32::MAX));
            let states = world.reject(detection);
            self.give_back(states);
            return Err(StepError::DeepPenetration {
                time: t_new,
                count: found.deep_vertices,
                vertex_body,
                edge_body,
            });
        }
        // An implicit step must not let a contact arrive unseen (the margin's condition).
        if let Method::Park(_) = self.method {
            let late = world.late_arrivals(&detection);
            if late.count > 0 {
                if self.retry_late_arrivals && can_retry {
                    let states = world.reject(detection);
                    self.give_back(states);
                    return Err(StepError::LateArrival {
                        time: t_new,
                        count: late.count,
                        deepest_fraction: late.deepest_fraction,
                    });
                }
                report.late_arrivals += late.count;
                report.deepest_late_arrival = report.deepest_late_arrival.max(late.deepest_fraction);
            }
        }
        report.detection = detection.report;

        // Accept, and stage 4: commit friction and states, create and destroy elements.
        let (changes, previous_states) = world.accept_step(detection, t_new, forces, profile);
        if let Method::Park(_) = self.method {
            self.park.accept(dofs, world.states());
        }
        report.changes = changes;
        report.detection.changes = changes;
        self.give_back(previous_states);
        report.substeps += 1;
        Ok(())
    }

    /// Returns a states buffer to the method that proposes into it.
    fn give_back(&mut self, states: Vec<BodyState>) {
        match self.method {
            Method::Explicit => self.explicit.next = states,
            Method::Park(_) => self.park.solver.trial = states,
        }
    }
}
