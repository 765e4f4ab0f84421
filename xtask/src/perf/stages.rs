//! Timed stepping of a world in interleaved blocks, with the library's own stage profile.
//!
//! Each [`Run`] steps one world with the public [`Integrator::step`] (the figure a user gets),
//! or with Rapier's model of the same bed. The breakdown by stage of the paper's loop (neighbour
//! list, near level, elements, forces, Jacobian, linear solve, update, accept) and the counts
//! (force evaluations, Newton iterations, Jacobian updates, retries, list rebuilds) are the
//! integrator's [`StepProfile`], switched on for the timed steps: nothing here re-implements a
//! stage.

use std::time::Instant;

use crate::perf::sys::CpuClock;
use crate::report::median;

use ballast_integrate::{Integrator, StepProfile, World};

/// One way of stepping a world.
pub enum Stepper {
    /// The public integrator.
    Integrator(Box<Integrator>),
    /// Rapier's model of the same bed (the run's `world` is then only a copy of the start).
    Rapier(Box<crate::perf::peer::Peer>),
}

/// Counts over the timed steps.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepCounts {
    /// Steps taken.
    pub steps: usize,
    /// Newton iterations.
    pub newton: usize,
    /// Force evaluations.
    pub evaluations: usize,
    /// Faulty steps retried with halves.
    pub retries: usize,
}

/// A world being stepped in timed blocks.
pub struct Run {
    /// Label for the tables.
    pub label: String,
    /// Worker threads.
    pub threads: usize,
    /// Time step, s.
    pub h: f64,
    /// The world.
    pub world: World,
    /// How it is stepped.
    pub stepper: Stepper,
    /// Wall-clock seconds per step of each block.
    pub block_seconds: Vec<f64>,
    /// On-CPU seconds per step of each block (the stepping thread only).
    pub block_cpu: Vec<f64>,
    /// Counts.
    pub counts: StepCounts,
    /// The integrator's step profile over the timed steps (wall clock), summed.
    pub profile: StepProfile,
}

impl Run {
    /// A run of `world` with `stepper` at step `h` on `threads` threads.
    /// An integrator's world detects with its method's cell margin, as the product's scenes do
    /// (`DetectionSettings::for_method`).
    pub fn new(label: impl Into<String>, threads: usize, h: f64, mut world: World, stepper: Stepper) -> Self {
        if let Stepper::Integrator(integrator) = &stepper {
            let margin_fraction =
                ballast_integrate::DetectionSettings::for_method(integrator.method()).margin_fraction;
            if world.detection_settings().margin_fraction != margin_fraction {
                world.set_detection_settings(ballast_integrate::DetectionSettings {
                    margin_fraction,
                    ..world.detection_settings()
                });
            }
        }
        Self {
            label: label.into(),
            threads,
            h,
            world,
            stepper,
            block_seconds: Vec::new(),
            block_cpu: Vec::new(),
            counts: StepCounts::default(),
            profile: StepProfile::default(),
        }
    }

    /// Takes one untimed step, then `steps` timed steps (to be called inside the run's thread
    /// pool). The untimed step brings the run's own data back into the caches after the other
    /// runs of the interleaving have evicted it, as in a simulation that steps one world; every
    /// run gets one, so runs of the same method stay in step.
    pub fn block(&mut self, steps: usize) -> anyhow::Result<()> {
        let (mut wall, mut cpu) = (0.0, 0.0);
        for k in 0..=steps {
            let timed = k > 0;
            if let Stepper::Integrator(integrator) = &mut self.stepper {
                // The untimed step is not profiled: the profile starts afresh at the first
                // timed step.
                if k <= 1 {
                    integrator.set_profiling(timed);
                }
            }
            let clock = Instant::now();
            let cpu_clock = CpuClock::start();
            let (newton, evaluations, retries) = match &mut self.stepper {
                Stepper::Integrator(integrator) => {
                    let report = integrator.step(&mut self.world, self.h)?;
                    (report.newton_iterations, report.force_evaluations, report.retries)
                }
                Stepper::Rapier(peer) => {
                    peer.step();
                    (0, 0, 0)
                }
            };
            if timed {
                cpu += cpu_clock.seconds();
                wall += clock.elapsed().as_secs_f64();
                self.counts.steps += 1;
                self.counts.newton += newton;
                self.counts.evaluations += evaluations;
                self.counts.retries += retries;
            }
        }
        if let Stepper::Integrator(integrator) = &mut self.stepper {
            self.profile.absorb(integrator.profile());
            integrator.set_profiling(false);
        }
        let steps_f = steps.max(1) as f64;
        self.block_seconds.push(wall / steps_f);
        self.block_cpu.push(cpu / steps_f);
        Ok(())
    }

    /// Adds the blocks, counts and profile of `other` (a repetition of this run from the same
    /// start) and keeps its final world.
    pub fn absorb(&mut self, other: Run) {
        self.block_seconds.extend(other.block_seconds);
        self.block_cpu.extend(other.block_cpu);
        self.counts.steps += other.counts.steps;
        self.counts.newton += other.counts.newton;
        self.counts.evaluations += other.counts.evaluations;
        self.counts.retries += other.counts.retries;
        self.profile.absorb(&other.profile);
        self.world = other.world;
    }

    /// Median wall-clock seconds per step over the blocks.
    pub fn seconds_per_step(&self) -> f64 {
        median(&self.block_seconds).unwrap_or(0.0)
    }

    /// Median on-CPU seconds per step over the blocks.
    pub fn cpu_per_step(&self) -> f64 {
        median(&self.block_cpu).unwrap_or(0.0)
    }
}

/// Runs `runs` round-robin in blocks of `block` steps until each has taken `steps` (so that the
/// load of a shared machine falls on all of them alike), each inside a pool of its thread
/// count.
pub fn interleave(
    runs: &mut [Run],
    pools: &[(usize, rayon::ThreadPool)],
    steps: usize,
    block: usize,
) -> anyhow::Result<()> {
    let blocks = steps.div_ceil(block.max(1));
    for _ in 0..blocks {
        for run in runs.iter_mut() {
            let pool = pools
                .iter()
                .find(|(t, _)| *t == run.threads)
                .map(|(_, p)| p)
                .ok_or_else(|| anyhow::anyhow!("no pool of {} threads", run.threads))?;
            pool.install(|| run.block(block))
                .map_err(|e| e.context(format!("run {}", run.label)))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perf::bed::{self, BedOptions};
    use ballast_integrate::{Method, NewtonSettings, Stage};

    #[test]
    fn a_profiled_run_steps_as_an_unprofiled_one_and_times_every_stage_it_runs() {
        let bed = bed::build(&BedOptions::resting(60, 4)).unwrap();
        let h = bed.auto_dt.explicit;
        let integrator = || Box::new(Integrator::new(Method::Explicit, NewtonSettings::default()));
        let mut profiled = Run::new("p", 1, h, bed.world.clone(), Stepper::Integrator(integrator()));
        let mut plain = bed.world.clone();
        let mut reference = integrator();
        profiled.block(19).unwrap();
        for _ in 0..20 {
            reference.step(&mut plain, h).unwrap();
        }
        assert_eq!(profiled.world.states(), plain.states());
        let p = profiled.profile;
        assert_eq!((p.steps, p.force_evaluations), (19, 19));
        for stage in [
            Stage::NeighbourList,
            Stage::NearLevel,
            Stage::Forces,
            Stage::Update,
        ] {
            assert!(p.time(stage) > std::time::Duration::ZERO, "{stage:?}");
        }
        assert_eq!(p.time(Stage::LinearSolve), std::time::Duration::ZERO);
    }
}
