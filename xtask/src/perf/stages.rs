//! Timed stepping of a world, with a breakdown by stage of the paper's loop.
//!
//! Two ways of stepping are timed:
//!
//! * [`Stepper::Integrator`]: the public [`Integrator::step`], the figure a user gets.
//! * [`Stepper::StagedExplicit`]: the explicit step rebuilt from the world's public stages, with
//!   a clock around each: forces ([`World::evaluate`]), update (symplectic Euler on a copy of the
//!   states), contact detection at the new states ([`World::find_contacts`]: square hulls, far
//!   level, near level) and elements ([`World::accept_step`]: friction commit, state copy,
//!   element synchronisation). It is the same arithmetic as `Integrator::step` with the explicit
//!   method; the benchmark checks that the two stay bitwise identical.
//!
//! Inside `find_contacts` the world clocks its neighbour list (placements, and when a body has
//! moved too far the hulls, far level and candidate vertices) and its near level
//! ([`World::detection_timings`]); the on-CPU time of `find_contacts` is split in their
//! proportion, and the list's rebuilds are counted.
//!
//! Park's Newton loop is private to the integrator, so for Park the breakdown comes from
//! [`probe`]: single force evaluations with and without Jacobian blocks and a replica of the
//! block-diagonal linear solve, timed on the current states, multiplied by the iteration counts
//! the integrator reports.

use std::time::Instant;

use crate::perf::sys::CpuClock;

use ballast_contact::BodyState;
use ballast_integrate::{BlockDiagonal, Evaluation, Integrator, Jacobians, StepError, World};

/// Seconds spent in each stage, summed over the steps taken.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    /// Force evaluation.
    pub forces: f64,
    /// Integration of the states.
    pub update: f64,
    /// `find_contacts` at the new states (far + near level).
    pub detection: f64,
    /// `accept_step` (commit, copy, element synchronisation).
    pub elements: f64,
    /// The neighbour list's share of `detection` (placements; hulls, far level and candidate
    /// vertices when rebuilt).
    pub list: f64,
    /// Rebuilds of the neighbour list.
    pub list_builds: f64,
}

impl StageTimes {
    /// The near level: `find_contacts` without its neighbour list.
    pub fn near_level(&self) -> f64 {
        (self.detection - self.list).max(0.0)
    }
}

impl std::ops::AddAssign for StageTimes {
    fn add_assign(&mut self, o: Self) {
        self.forces += o.forces;
        self.update += o.update;
        self.detection += o.detection;
        self.elements += o.elements;
        self.list += o.list;
        self.list_builds += o.list_builds;
    }
}

/// The explicit step from the world's public stages (module docs).
#[derive(Debug, Default)]
pub struct StagedExplicit {
    /// Time the stages by the wall clock instead of the stepping thread's CPU time (for runs on
    /// more than one thread, whose other threads the CPU clock does not see).
    wall_clock: bool,
    evaluation: Evaluation,
    next: Vec<BodyState>,
    /// Per DOF body: `(id, m, I)`.
    mass: Vec<(usize, f64, f64)>,
}

impl StagedExplicit {
    /// Buffers for `world`.
    pub fn new(world: &World) -> Self {
        let mass = world
            .dof_bodies()
            .iter()
            .map(|&b| {
                let body = &world.bodies()[b as usize];
                (b as usize, body.mass, body.inertia)
            })
            .collect();
        Self {
            wall_clock: false,
            evaluation: Evaluation::default(),
            next: Vec::new(),
            mass,
        }
    }

    /// The same, timed by the wall clock (for runs on more than one thread).
    pub fn timed_by_wall_clock(mut self) -> Self {
        self.wall_clock = true;
        self
    }

    fn seconds(&self, clock: &CpuClock) -> f64 {
        if self.wall_clock {
            clock.wall_seconds()
        } else {
            clock.seconds()
        }
    }

    /// One step of length `h`, adding the stage times to `times`.
    pub fn step(&mut self, world: &mut World, h: f64, times: &mut StageTimes) -> Result<(), StepError> {
        if !world.contacts_are_current() {
            world.detect_contacts();
        }
        let t = world.time();
        let clock = CpuClock::start();
        world.evaluate(world.states(), t, h, Jacobians::ForcesOnly, &mut self.evaluation);
        let forces = self.seconds(&clock);

        // Symplectic Euler, exactly as `ballast_integrate::explicit`: v += h F / m, q += h v.
        let clock = CpuClock::start();
        self.next.clear();
        self.next.extend_from_slice(world.states());
        for &(b, mass, inertia) in &self.mass {
            let f = self.evaluation.body_forces[b];
            let s = &mut self.next[b];
            s.velocity.x += h * f[0] / mass;
            s.velocity.y += h * f[1] / mass;
            s.angular_velocity += h * f[2] / inertia;
            s.position += h * s.velocity;
            s.angle += h * s.angular_velocity;
            if !(s.position.is_finite() && s.velocity.is_finite()) {
                return Err(StepError::NonFinite {
                    time: t + h,
                    body: Some(b as u32),
                });
            }
        }
        world.apply_prescribed(&mut self.next, t + h);
        let update = self.seconds(&clock);

        let before = world.detection_timings();
        let clock = CpuClock::start();
        let detection_report = world.find_contacts(&self.next);
        let detection = self.seconds(&clock);
        let after = world.detection_timings();
        let list_wall = (after.neighbour_list - before.neighbour_list).as_secs_f64();
        let near_wall = (after.near_level - before.near_level).as_secs_f64();
        let list_share = list_wall / (list_wall + near_wall).max(f64::MIN_POSITIVE);
        if detection_report.deep_vertices > 0 {
            let (vertex_body, edge_body) = detection_report.deep_pair.unwrap_or((u32::MAX, u32::MAX));
            return Err(StepError::DeepPenetration {
                time: t + h,
                count: detection_report.deep_vertices,
                vertex_body,
                edge_body,
            });
        }
        let clock = CpuClock::start();
        world.accept_step(&self.next, t + h, &self.evaluation.contact_forces);
        let elements = self.seconds(&clock);
        *times += StageTimes {
            forces,
            update,
            detection,
            elements,
            list: detection * list_share,
            list_builds: (after.list.builds - before.list.builds) as f64,
        };
        Ok(())
    }
}

/// Costs of the primitives of a step on one state, on-CPU seconds (each the median of a few
/// runs).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Probe {
    /// `find_contacts` on the current states.
    pub detection: f64,
    /// One force evaluation without Jacobians.
    pub forces: f64,
    /// One force evaluation with each body's own 3x3 blocks.
    pub forces_blocks: f64,
    /// Assembly and solution of the block-diagonal Newton system (replica of the integrator's).
    pub block_solve: f64,
    /// The diagonal (mass-only) Newton solve of Park-none (replica).
    pub diagonal_solve: f64,
    /// Contact elements.
    pub elements: usize,
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values.get(values.len() / 2).copied().unwrap_or(0.0)
}

fn time_median(reps: usize, mut f: impl FnMut()) -> f64 {
    median(
        (0..reps.max(1))
            .map(|_| {
                let clock = CpuClock::start();
                f();
                clock.seconds()
            })
            .collect(),
    )
}

/// Times the primitives of a step on the world's current states (module docs). Leaves the world
/// as it was: `find_contacts` on the current states recomputes the contacts the last accepted
/// step already found.
pub fn probe(world: &mut World, h: f64, reps: usize) -> Probe {
    let states = world.states().to_vec();
    let t = world.time();
    let detection = time_median(reps, || {
        world.find_contacts(&states);
    });
    let mut evaluation = Evaluation::default();
    let forces = time_median(reps, || {
        world.evaluate(&states, t, h, Jacobians::ForcesOnly, &mut evaluation)
    });
    // alpha of Park's formula at a constant step.
    let alpha = 10.0 / (6.0 * h);
    let forces_blocks = time_median(reps, || {
        world.evaluate(&states, t, h, Jacobians::OwnBlocks { alpha }, &mut evaluation)
    });
    let mut solver = BlockSolve::new(world);
    let block_solve = time_median(reps, || solver.block(world, &evaluation, alpha));
    let diagonal_solve = time_median(reps, || solver.diagonal(&evaluation, alpha));
    Probe {
        detection,
        forces,
        forces_blocks,
        block_solve,
        diagonal_solve,
        elements: world.elements().len(),
    }
}

/// The Newton linear solves of `ballast_integrate::newton`, for timing: the block-diagonal one
/// is the simulator's own [`BlockDiagonal`] (assembly of `alpha^2 M - K` from the elements' own
/// blocks and a 3x3 solve per body); the mass-only solve of Park-none is one division per DOF,
/// replicated here.
struct BlockSolve {
    slot: Vec<u32>,
    /// `(m, m, I)` per dynamic body, flattened.
    mass: Vec<f64>,
    bodies: Vec<usize>,
    /// The residual stand-in: the generalised forces of the dynamic bodies, flattened.
    residual: Vec<f64>,
    blocks: BlockDiagonal,
    increment: Vec<f64>,
}

impl BlockSolve {
    fn new(world: &World) -> Self {
        let mut slot = vec![u32::MAX; world.bodies().len()];
        let mut mass = Vec::new();
        let mut bodies = Vec::new();
        for (k, &b) in world.dof_bodies().iter().enumerate() {
            slot[b as usize] = k as u32;
            let body = &world.bodies()[b as usize];
            mass.extend([body.mass, body.mass, body.inertia]);
            bodies.push(b as usize);
        }
        Self {
            slot,
            residual: vec![0.0; mass.len()],
            increment: vec![0.0; mass.len()],
            blocks: BlockDiagonal::default(),
            mass,
            bodies,
        }
    }

    fn gather_residual(&mut self, evaluation: &Evaluation) {
        for (k, &b) in self.bodies.iter().enumerate() {
            self.residual[3 * k..3 * k + 3].copy_from_slice(&evaluation.body_forces[b]);
        }
    }

    fn block(&mut self, world: &World, evaluation: &Evaluation, alpha: f64) {
        self.gather_residual(evaluation);
        self.blocks
            .assemble(world, evaluation, &self.mass, &self.slot, alpha);
        self.blocks.solve(&self.residual, &mut self.increment);
        std::hint::black_box(&self.increment);
    }

    fn diagonal(&mut self, evaluation: &Evaluation, alpha: f64) {
        self.gather_residual(evaluation);
        let a2 = alpha * alpha;
        for (i, (g, m)) in self.residual.iter().zip(&self.mass).enumerate() {
            self.increment[i] = -g / (a2 * m);
        }
        std::hint::black_box(&self.increment);
    }
}

/// One way of stepping a world.
pub enum Stepper {
    /// The public integrator.
    Integrator(Box<Integrator>),
    /// The explicit step from public stages.
    StagedExplicit(StagedExplicit),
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
    /// Stage times (staged explicit only), summed.
    pub stages: StageTimes,
    /// Probes taken along the run.
    pub probes: Vec<Probe>,
}

impl Run {
    /// A run of `world` with `stepper` at step `h` on `threads` threads.
    pub fn new(label: impl Into<String>, threads: usize, h: f64, world: World, stepper: Stepper) -> Self {
        Self {
            label: label.into(),
            threads,
            h,
            world,
            stepper,
            block_seconds: Vec::new(),
            block_cpu: Vec::new(),
            counts: StepCounts::default(),
            stages: StageTimes::default(),
            probes: Vec::new(),
        }
    }

    /// Takes one untimed step, then `steps` timed steps (to be called inside the run's thread
    /// pool). The untimed step brings the run's own data back into the caches after the other
    /// runs of the interleaving have evicted it, as in a simulation that steps one world; every
    /// run gets one, so runs of the same method stay in step.
    pub fn block(&mut self, steps: usize) -> anyhow::Result<()> {
        let (mut wall, mut cpu) = (0.0, 0.0);
        let mut untimed = StageTimes::default();
        for k in 0..=steps {
            let timed = k > 0;
            let clock = Instant::now();
            let cpu_clock = CpuClock::start();
            let stages = if timed { &mut self.stages } else { &mut untimed };
            let (newton, evaluations, retries) = match &mut self.stepper {
                Stepper::Integrator(integrator) => {
                    let report = integrator.step(&mut self.world, self.h)?;
                    (report.newton_iterations, report.force_evaluations, report.retries)
                }
                Stepper::StagedExplicit(staged) => {
                    staged.step(&mut self.world, self.h, stages)?;
                    (0, 1, 0)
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
        let steps_f = steps.max(1) as f64;
        self.block_seconds.push(wall / steps_f);
        self.block_cpu.push(cpu / steps_f);
        Ok(())
    }

    /// Adds the blocks, counts, stage times and probes of `other` (a repetition of this run
    /// from the same start) and keeps its final world.
    pub fn absorb(&mut self, other: Run) {
        self.block_seconds.extend(other.block_seconds);
        self.block_cpu.extend(other.block_cpu);
        self.probes.extend(other.probes);
        self.counts.steps += other.counts.steps;
        self.counts.newton += other.counts.newton;
        self.counts.evaluations += other.counts.evaluations;
        self.counts.retries += other.counts.retries;
        self.stages += other.stages;
        self.world = other.world;
    }

    /// Median wall-clock seconds per step over the blocks.
    pub fn seconds_per_step(&self) -> f64 {
        median(self.block_seconds.clone())
    }

    /// Median on-CPU seconds per step over the blocks.
    pub fn cpu_per_step(&self) -> f64 {
        median(self.block_cpu.clone())
    }

    /// Median of each probe field.
    pub fn probe_median(&self) -> Probe {
        let field = |f: fn(&Probe) -> f64| median(self.probes.iter().map(f).collect());
        Probe {
            detection: field(|p| p.detection),
            forces: field(|p| p.forces),
            forces_blocks: field(|p| p.forces_blocks),
            block_solve: field(|p| p.block_solve),
            diagonal_solve: field(|p| p.diagonal_solve),
            elements: self
                .probes
                .last()
                .map_or(self.world.elements().len(), |p| p.elements),
        }
    }
}

/// Runs `runs` round-robin in blocks of `block` steps until each has taken `steps` (so that the
/// load of a shared machine falls on all of them alike), each inside a pool of its thread
/// count. A run with `probe_every > 0` is probed after every `probe_every`-th block.
pub fn interleave(
    runs: &mut [Run],
    pools: &[(usize, rayon::ThreadPool)],
    steps: usize,
    block: usize,
    probe_every: usize,
) -> anyhow::Result<()> {
    let blocks = steps.div_ceil(block.max(1));
    for b in 0..blocks {
        for run in runs.iter_mut() {
            let pool = pools
                .iter()
                .find(|(t, _)| *t == run.threads)
                .map(|(_, p)| p)
                .ok_or_else(|| anyhow::anyhow!("no pool of {} threads", run.threads))?;
            pool.install(|| -> anyhow::Result<()> {
                run.block(block)?;
                let probed = !matches!(run.stepper, Stepper::Rapier(_));
                if probed && probe_every > 0 && (b + 1) % probe_every == 0 && run.threads == 1 {
                    let h = run.h;
                    let probe = probe(&mut run.world, h, 3);
                    run.probes.push(probe);
                }
                Ok(())
            })
            .map_err(|e| e.context(format!("run {}", run.label)))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perf::bed::{self, BedOptions};
    use ballast_integrate::{Method, NewtonSettings};

    #[test]
    fn staged_explicit_step_is_the_integrators_step() {
        let bed = bed::build(&BedOptions::resting(60, 4)).unwrap();
        let h = bed.auto_dt.explicit;
        let (mut a, mut b) = (bed.world.clone(), bed.world.clone());
        let mut integrator = Integrator::new(Method::Explicit, NewtonSettings::default());
        let mut staged = StagedExplicit::new(&b);
        let mut times = StageTimes::default();
        for _ in 0..20 {
            integrator.step(&mut a, h).unwrap();
            staged.step(&mut b, h, &mut times).unwrap();
        }
        assert!(a.time() > 0.0 && a.time() == b.time());
        assert_eq!(a.states(), b.states());
        assert_eq!(a.elements().len(), b.elements().len());
        assert!(times.forces > 0.0 && times.detection > 0.0);
    }
}
