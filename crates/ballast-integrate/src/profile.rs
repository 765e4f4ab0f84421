//! The step profile: where a step spends its time, stage by stage of the paper's loop, and how
//! much work it did (force evaluations, Newton iterations, retries), measured by the library
//! itself (as Box2D's `b2Profile` and Rapier's pipeline counters are).
//!
//! Off by default, and then it costs one branch per stage: [`StepProfile::start`] returns `None`
//! without reading the clock. Times are wall-clock, summed over every step since the last
//! [`StepProfile::reset`]; with several threads a stage's time is the time until its slowest
//! worker finished.

use std::time::{Duration, Instant};

/// The stages of one step, in the order a step runs them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stage {
    /// Stages 1-2 of the paper: poses, square hulls, bound lists, far level and the
    /// candidate vertices of each pair (the neighbour list; rebuilt only when a body has moved
    /// too far, but its check runs every step).
    NeighbourList,
    /// Stage 3: the near level (sensitivity cells) over the candidates.
    NearLevel,
    /// Stage 4: creating, keeping and destroying contact force elements.
    Elements,
    /// Force evaluations (the force law of every element and the per-body sums), including any
    /// derivatives computed in the same pass.
    Forces,
    /// Assembly of the Newton matrix from the contacts' derivatives (Park block and full).
    Jacobian,
    /// The linear solve of each Newton iteration (factorisation included).
    LinearSolve,
    /// The update of the states: the explicit method's map, Park's history and Newton's
    /// increments.
    Update,
    /// Accepting the step: friction commit and the swap of the states.
    Accept,
}

impl Stage {
    /// Every stage, in step order.
    pub const ALL: [Stage; 8] = [
        Stage::NeighbourList,
        Stage::NearLevel,
        Stage::Elements,
        Stage::Forces,
        Stage::Jacobian,
        Stage::LinearSolve,
        Stage::Update,
        Stage::Accept,
    ];

    /// A short name for tables.
    pub fn name(self) -> &'static str {
        match self {
            Stage::NeighbourList => "neighbour list",
            Stage::NearLevel => "near level",
            Stage::Elements => "elements",
            Stage::Forces => "forces",
            Stage::Jacobian => "jacobian",
            Stage::LinearSolve => "linear solve",
            Stage::Update => "update",
            Stage::Accept => "accept",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// Time per stage and work counts, summed over the steps since the last reset.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepProfile {
    enabled: bool,
    times: [Duration; 8],
    /// Accepted steps (calls of `Integrator::step` that succeeded).
    pub steps: usize,
    /// Accepted substeps (more than `steps` when faulty steps were retried as halves).
    pub substeps: usize,
    /// Force evaluations.
    pub force_evaluations: usize,
    /// Newton iterations (linear solves).
    pub newton_iterations: usize,
    /// Newton matrices formed (fewer than the iterations when they are reused).
    pub jacobian_updates: usize,
    /// Inner iterations of the Krylov solves (Park-Krylov).
    pub inner_iterations: usize,
    /// Faulty steps retried as two halves.
    pub retries: usize,
    /// Rebuilds of the neighbour list (far level and candidates).
    pub list_rebuilds: usize,
}

impl StepProfile {
    /// A profile that measures.
    pub fn enabled() -> Self {
        Self {
            enabled: true,
            ..Self::default()
        }
    }

    /// Whether it measures times (the counts are kept either way).
    pub fn is_enabled(&self) -> bool {
        self.enabled
    }

    /// Switches time measurement on or off (the sums are kept).
    pub fn set_enabled(&mut self, enabled: bool) {
        self.enabled = enabled;
    }

    /// Zeroes the sums and counts, keeping the switch.
    pub fn reset(&mut self) {
        *self = Self {
            enabled: self.enabled,
            ..Self::default()
        };
    }

    /// Starts timing a stage: `None` (no clock read) when the profile is off.
    #[inline]
    pub fn start(&self) -> Option<Instant> {
        self.enabled.then(Instant::now)
    }

    /// Adds the time since `start` to `stage`.
    #[inline]
    pub fn stop(&mut self, stage: Stage, start: Option<Instant>) {
        if let Some(start) = start {
            self.times[stage.index()] += start.elapsed();
        }
    }

    /// The time spent in `stage`.
    pub fn time(&self, stage: Stage) -> Duration {
        self.times[stage.index()]
    }

    /// The time of all stages together.
    pub fn total(&self) -> Duration {
        self.times.iter().sum()
    }

    /// Adds the sums and counts of `other`.
    pub fn absorb(&mut self, other: &StepProfile) {
        for (t, o) in self.times.iter_mut().zip(&other.times) {
            *t += *o;
        }
        self.steps += other.steps;
        self.substeps += other.substeps;
        self.force_evaluations += other.force_evaluations;
        self.newton_iterations += other.newton_iterations;
        self.jacobian_updates += other.jacobian_updates;
        self.inner_iterations += other.inner_iterations;
        self.retries += other.retries;
        self.list_rebuilds += other.list_rebuilds;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_off_profile_reads_no_clock_and_adds_nothing() {
        let mut p = StepProfile::default();
        let start = p.start();
        assert!(start.is_none());
        std::thread::sleep(Duration::from_millis(2));
        p.stop(Stage::Forces, start);
        assert_eq!(p.total(), Duration::ZERO);
    }

    #[test]
    fn an_on_profile_sums_each_stage_apart() {
        let mut p = StepProfile::enabled();
        let start = p.start();
        std::thread::sleep(Duration::from_millis(2));
        p.stop(Stage::NearLevel, start);
        assert!(p.time(Stage::NearLevel) >= Duration::from_millis(2));
        assert_eq!(p.time(Stage::Forces), Duration::ZERO);
        let mut q = StepProfile::enabled();
        q.absorb(&p);
        q.absorb(&p);
        assert_eq!(q.time(Stage::NearLevel), 2 * p.time(Stage::NearLevel));
        q.reset();
        assert!(q.is_enabled() && q.total() == Duration::ZERO);
    }
}
