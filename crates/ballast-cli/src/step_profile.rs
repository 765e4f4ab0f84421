//! A phase's step profile as `summary.json` reports it (`fill_profile`, `main_profile`): the
//! library's own measurement of the paper's loop (`ballast_integrate::StepProfile`), stage by
//! stage, and the work counts that say what a step cost (force evaluations, Newton and Krylov
//! iterations, Newton matrices formed, retries, neighbour-list rebuilds).
//!
//! It covers the phase's steps taken by this process: a run resumed from a checkpoint reports
//! the steps after the resume.

use ballast_integrate::{Stage, StepProfile};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A phase's step profile (module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhaseProfile {
    /// Accepted steps.
    pub steps: usize,
    /// Accepted substeps (more than `steps` when faulty steps were retried as halves).
    pub substeps: usize,
    /// Force evaluations (the explicit method makes one a step).
    pub force_evaluations: usize,
    /// Newton iterations (Park: one linear solve each).
    pub newton_iterations: usize,
    /// Newton matrices formed (fewer than the iterations when one is reused).
    pub jacobian_updates: usize,
    /// Inner iterations of the Krylov solves (`jacobian = "krylov"`).
    pub inner_iterations: usize,
    /// Steps retried as two halves after a fault.
    pub retries: usize,
    /// Rebuilds of the neighbour list (far level and candidate vertices).
    pub list_rebuilds: usize,
    /// Wall-clock seconds per stage of the step, by the stage's name
    /// (`ballast_integrate::Stage::name`).
    pub stage_wall_s: BTreeMap<String, f64>,
}

impl PhaseProfile {
    /// The figures of `profile`.
    pub fn of(profile: &StepProfile) -> Self {
        Self {
            steps: profile.steps,
            substeps: profile.substeps,
            force_evaluations: profile.force_evaluations,
            newton_iterations: profile.newton_iterations,
            jacobian_updates: profile.jacobian_updates,
            inner_iterations: profile.inner_iterations,
            retries: profile.retries,
            list_rebuilds: profile.list_rebuilds,
            stage_wall_s: Stage::ALL
                .iter()
                .map(|&stage| (stage.name().to_string(), profile.time(stage).as_secs_f64()))
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_stage_is_named_and_the_counts_are_carried() {
        let mut profile = StepProfile::enabled();
        profile.steps = 7;
        profile.newton_iterations = 21;
        profile.inner_iterations = 130;
        let start = profile.start();
        std::thread::sleep(std::time::Duration::from_millis(1));
        profile.stop(Stage::LinearSolve, start);
        let main = PhaseProfile::of(&profile);
        assert_eq!(main.stage_wall_s.len(), Stage::ALL.len());
        assert!(main.stage_wall_s["linear solve"] >= 1e-3, "{main:?}");
        assert_eq!(main.stage_wall_s["forces"], 0.0);
        assert_eq!(
            (main.steps, main.newton_iterations, main.inner_iterations),
            (7, 21, 130)
        );
    }
}
