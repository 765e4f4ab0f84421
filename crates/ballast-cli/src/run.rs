//! `ballast run`: fill, settle, place sleepers, run the main phase, sample and write outputs.
//!
//! Time: the fill runs at negative times, from `-settle_max_time` until the bed has settled
//! (total kinetic energy below `settle_kinetic_energy`) or `t = 0`; the clock then jumps to 0
//! and the main phase runs for `duration`. Vibrations are zero before their `start >= 0`, so
//! the box is still while it is being filled.
//!
//! Outputs are written atomically (temporary file, then rename) into the output directory; the
//! time series is rewritten every few samples so that a killed run keeps what it had.

use crate::atomic::{write_atomic, write_atomic_from_vec};
use crate::build::{self, Built, Role};
use crate::porosity::{local_porosity, porosity_in};
use crate::render::{self, DrawnBody, DrawnContact, FrameView};
use crate::scene::{self, Scene};
use crate::vtk::{self, VtkBody};
use ballast_contact::FrictionMode;
use ballast_geom::{Aabb, Vec2};
use ballast_integrate::{Evaluation, Integrator, JacobianMode, Method, NewtonSettings, StepError};
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;
use thiserror::Error;

/// Options of a run from the command line.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Output directory.
    pub out_dir: PathBuf,
    /// No progress bar.
    pub quiet: bool,
    /// Override of the scene's duration, s (for CI's shortened examples).
    pub duration: Option<f64>,
    /// Cap on the fill's settling time, s (for CI's shortened examples).
    pub max_fill_time: Option<f64>,
    /// Write a checkpoint every this many seconds of simulated time.
    pub checkpoint_every: Option<f64>,
}

/// Why a run stopped early.
#[derive(Debug, Error)]
pub enum RunError {
    /// An output could not be written.
    #[error("{path}: {message}")]
    Output {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The scene could not be built.
    #[error("{0}")]
    Build(#[from] build::BuildError),
    /// A checkpoint could not be read (bad input: exit code 2).
    #[error("{path}: not a usable checkpoint: {message}")]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A numerical fault that retries did not cure; the outputs up to the last good state were
    /// written.
    #[error("simulation stopped: {0}; outputs up to the last good state are in {1}")]
    Fault(String, PathBuf),
}

fn output_error(path: &Path, e: impl std::fmt::Display) -> RunError {
    RunError::Output {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// One row of `timeseries.csv`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Sample {
    /// Time, s (negative while filling).
    pub t: f64,
    /// `fill` or `main`.
    pub phase: String,
    /// Kinetic energy of the dynamic bodies, J.
    pub kinetic_energy: f64,
    /// Global porosity of the bed.
    pub porosity: f64,
    /// Bed height above the floor, m.
    pub bed_height: f64,
    /// Contact elements with a positive normal force.
    pub contacts: usize,
    /// Mean number of touching partners per dynamic body.
    pub coordination: f64,
    /// Share of active contacts that slide.
    pub sliding_fraction: f64,
    /// Deepest penetration, m.
    pub max_penetration: f64,
    /// Displacement of the box from rest, m.
    pub box_x: f64,
    /// Displacement of the box from rest, m.
    pub box_y: f64,
    /// Mean settlement of the sleepers since placement, m (empty without sleepers).
    pub sleeper_settlement: Option<f64>,
    /// Energy dissipated so far (input minus stored), J.
    pub dissipated_energy: f64,
    /// Accepted steps so far.
    pub steps: u64,
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Scene file.
    pub scene: String,
    /// Number of bodies with an id (explicit, sleepers, stones).
    pub bodies: usize,
    /// Generated stones.
    pub stones: usize,
    /// Accepted steps (fill and main phase).
    pub steps: u64,
    /// Simulated time of the main phase, s.
    pub sim_time: f64,
    /// Simulated time of the fill, s.
    pub fill_time: f64,
    /// Wall-clock time, s.
    pub wall_time_s: f64,
    /// Porosity after filling.
    pub fill_porosity: f64,
    /// Porosity at the end.
    pub final_porosity: f64,
    /// Bed height at the end, m.
    pub final_bed_height: f64,
    /// Deepest penetration seen, m.
    pub max_penetration: f64,
    /// Newton iterations over the run.
    pub newton_iterations_total: u64,
    /// Force evaluations over the run.
    pub force_evaluations_total: u64,
    /// Most contact elements at once.
    pub max_contacts: usize,
    /// Stones that left the box.
    pub lost_bodies: usize,
    /// Steps retried after a fault.
    pub retries: u64,
    /// Integrator.
    pub integrator: String,
    /// Jacobian mode (Park).
    pub jacobian: String,
    /// Time step, s.
    pub dt: f64,
    /// Whether dt was chosen automatically.
    pub dt_auto: bool,
    /// Worker threads.
    pub threads: usize,
    /// Seed.
    pub seed: u64,
    /// How the run ended: `completed` or the fault.
    pub status: String,
}

/// The integration method of a scene.
pub fn method_of(scene: &Scene) -> Method {
    match scene.simulation.integrator {
        scene::Integrator::Explicit => Method::Explicit,
        scene::Integrator::Park => Method::Park(match scene.simulation.jacobian {
            scene::Jacobian::Block => JacobianMode::Block,
            scene::Jacobian::Full => JacobianMode::Full,
            scene::Jacobian::None => JacobianMode::None,
        }),
    }
}

/// Newton settings of a scene: the scene's residual tolerance is a fraction of each body's load
/// (for a body carrying only its weight, a fraction of g).
pub fn newton_of(scene: &Scene) -> NewtonSettings {
    NewtonSettings {
        residual_tolerance: scene.simulation.newton_tolerance,
        increment_tolerance: scene.simulation.newton_increment_tolerance,
        max_iterations: scene.simulation.max_newton_iterations,
        ..NewtonSettings::default()
    }
}

/// Everything the loop tracks between samples.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Tracker {
    samples: Vec<Sample>,
    track_rows: String,
    steps: u64,
    newton: u64,
    evaluations: u64,
    retries: u64,
    max_contacts: usize,
    max_penetration: f64,
    energy_input: f64,
    initial_energy: f64,
    sleeper_rest: Vec<(usize, f64)>,
    frame_index: usize,
    pvd: Vec<(f64, String)>,
}

/// Where the run loop is.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
enum Stage {
    /// Filling and settling (negative times).
    Fill {
        next_sample: f64,
        next_check: f64,
        rounds: u32,
        min_fall_time: f64,
    },
    /// The main phase, at step `step` of `steps_total`.
    Main {
        step: u64,
        steps_total: u64,
        next_sample: f64,
    },
    /// Finished.
    Done,
}

/// The whole state of a run: what a checkpoint holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct RunState {
    scene_path: String,
    scene_text: String,
    duration: f64,
    max_fill_time: Option<f64>,
    checkpoint_every: Option<f64>,
    next_checkpoint: f64,
    built: Built,
    history: ballast_integrate::ParkHistory,
    tracker: Tracker,
    stage: Stage,
    fill_time: f64,
    fill_porosity: f64,
}

/// File name of the checkpoint in the output directory.
pub const CHECKPOINT_FILE: &str = "checkpoint.bin";

/// The scene as run: the file's scene with the command line's caps applied.
fn effective_scene(scene: &Scene, max_fill_time: Option<f64>) -> Scene {
    let mut capped = scene.clone();
    if let (Some(cap), Some(fill)) = (max_fill_time, capped.fill.as_mut()) {
        fill.settle_max_time = fill.settle_max_time.min(cap);
    }
    capped
}

/// Runs a validated scene; returns the summary (also written to `summary.json`).
pub fn run(scene: &Scene, scene_path: &Path, options: &RunOptions) -> Result<Summary, RunError> {
    let out = &options.out_dir;
    let scene_text = std::fs::read_to_string(scene_path).map_err(|e| output_error(scene_path, e))?;
    std::fs::create_dir_all(out).map_err(|e| output_error(out, e))?;
    let scene = effective_scene(scene, options.max_fill_time);
    let mut built = build::build(&scene)?;
    let integrator = Integrator::new(method_of(&scene), newton_of(&scene));
    let tracker = Tracker {
        samples: Vec::new(),
        track_rows: String::from("t,id,x,y,angle,vx,vy,omega\n"),
        steps: 0,
        newton: 0,
        evaluations: 0,
        retries: 0,
        max_contacts: 0,
        max_penetration: 0.0,
        energy_input: 0.0,
        initial_energy: 0.0,
        sleeper_rest: Vec::new(),
        frame_index: 0,
        pvd: Vec::new(),
    };
    write_shapes(out, &built)?;
    let stage = match &scene.fill {
        Some(fill) => {
            built.world.set_time(-fill.settle_max_time);
            let highest = built
                .ids
                .stones()
                .map(|i| built.world.states()[i].position.y)
                .fold(0.0, f64::max);
            let min_fall_time = (2.0 * (highest - build::floor_level(&built)).max(0.0)
                / scene.simulation.gravity.length().max(1e-9))
            .sqrt();
            Stage::Fill {
                next_sample: built.world.time(),
                next_check: built.world.time(),
                rounds: 0,
                min_fall_time,
            }
        }
        None => Stage::Main {
            step: 0,
            steps_total: 0,
            next_sample: 0.0,
        },
    };
    let mut state = RunState {
        scene_path: scene_path.display().to_string(),
        scene_text,
        duration: options.duration.unwrap_or(scene.simulation.duration),
        max_fill_time: options.max_fill_time,
        checkpoint_every: options.checkpoint_every,
        next_checkpoint: built.world.time() + options.checkpoint_every.unwrap_or(f64::INFINITY),
        built,
        history: integrator.history(),
        tracker,
        stage,
        fill_time: 0.0,
        fill_porosity: f64::NAN,
    };
    state.tracker.initial_energy = state.built.world.kinetic_energy() + state.built.world.potential_energy();
    if let Stage::Main { .. } = state.stage {
        start_main_phase(&scene, &mut state, out)?;
    }
    drive(&scene, state, integrator, options)
}

/// `ballast resume DIR`: continues a run from its last checkpoint; the result is bitwise the
/// one the run would have given uninterrupted.
pub fn resume(dir: &Path, quiet: bool) -> Result<Summary, RunError> {
    let path = dir.join(CHECKPOINT_FILE);
    let bad = |message: String| RunError::Checkpoint {
        path: path.clone(),
        message,
    };
    let bytes = std::fs::read(&path).map_err(|e| bad(e.to_string()))?;
    let state: RunState = bincode::deserialize(&bytes).map_err(|e| {
        bad(format!(
            "cannot decode it ({e}); was it written by this version of ballast?"
        ))
    })?;
    let file_scene = scene::parse_scene(&state.scene_text, &state.scene_path)
        .map_err(|e| bad(format!("its scene no longer parses: {e}")))?;
    let scene = effective_scene(&file_scene, state.max_fill_time);
    let mut integrator = Integrator::new(method_of(&scene), newton_of(&scene));
    integrator.restore_history(state.history.clone());
    let options = RunOptions {
        out_dir: dir.to_path_buf(),
        quiet,
        duration: Some(state.duration),
        max_fill_time: state.max_fill_time,
        checkpoint_every: state.checkpoint_every,
    };
    drive(&scene, state, integrator, &options)
}

fn write_checkpoint(state: &mut RunState, integrator: &Integrator, out: &Path) -> Result<(), RunError> {
    state.history = integrator.history();
    let path = out.join(CHECKPOINT_FILE);
    let bytes = bincode::serialize(&*state).map_err(|e| output_error(&path, e))?;
    write_atomic(&path, &bytes).map_err(|e| output_error(&path, e))?;
    // Keep the time series on disk in step with the checkpoint.
    write_timeseries(out, &state.tracker.samples)
}

/// From the settled fill (or the initial state) to the start of the main phase: sleepers,
/// the main clock at 0 and the first sample.
fn start_main_phase(scene: &Scene, state: &mut RunState, out: &Path) -> Result<(), RunError> {
    let built = &mut state.built;
    build::place_sleepers(scene, built)?;
    if !scene.sleepers.is_empty() {
        built.world.invalidate_contacts();
        write_shapes(out, built)?;
    }
    for (i, role) in built.ids.role.iter().enumerate() {
        if *role == Role::Sleeper {
            state
                .tracker
                .sleeper_rest
                .push((i, built.world.states()[i].position.y));
        }
    }
    built.world.set_time(0.0);
    sample(scene, built, &mut state.tracker, "main", out)?;
    state.fill_porosity = state.tracker.samples.last().map_or(f64::NAN, |s| s.porosity);
    let h = scene.simulation.dt;
    state.stage = Stage::Main {
        step: 0,
        steps_total: (state.duration / h).round() as u64,
        next_sample: scene.output.every.max(h),
    };
    if let Some(every) = state.checkpoint_every {
        state.next_checkpoint = every;
    }
    Ok(())
}

/// The run loop from `state` to the end, then the final outputs.
fn drive(
    scene: &Scene,
    mut state: RunState,
    mut integrator: Integrator,
    options: &RunOptions,
) -> Result<Summary, RunError> {
    let started = Instant::now();
    let out = &options.out_dir;
    integrator.max_halvings = 3;
    let h = scene.simulation.dt;
    let every = scene.output.every.max(h);
    let duration = state.duration;
    let progress = progress_bar(options.quiet, duration);
    let mut fault = None;
    let steps_before = state.tracker.steps;
    loop {
        match state.stage {
            Stage::Done => break,
            Stage::Fill {
                mut next_sample,
                mut next_check,
                mut rounds,
                mut min_fall_time,
            } => {
                let fill = scene.fill.as_ref().expect("a fill stage has a fill");
                if let Err(e) = advance(&mut state.built, &mut integrator, h, &mut state.tracker) {
                    fault = Some(e);
                    break;
                }
                let built = &mut state.built;
                let t = built.world.time();
                if t >= next_sample - 1e-12 {
                    sample(scene, built, &mut state.tracker, "fill", out)?;
                    next_sample += every;
                }
                let mut finished = false;
                if t >= next_check {
                    next_check += 0.01;
                    // A bed at rest before the stones have had time to fall is not settled: wait
                    // at least the free-fall time from the highest stone.
                    let elapsed = t + fill.settle_max_time;
                    let settled =
                        built.world.kinetic_energy() < fill.settle_kinetic_energy && elapsed >= min_fall_time;
                    if settled || t >= -h {
                        finished = true;
                        if let scene::FillTarget::Height(target) = fill.target {
                            let width = scene.container.as_ref().map_or(1.0, |c| c.width);
                            let height = build::bed_height(built, fill.grading.mean_size(), width);
                            if height < target && rounds < 8 && t < -0.2 {
                                rounds += 1;
                                let missing = ((target - height) / target * fill.estimated_count as f64)
                                    .ceil() as usize;
                                build::add_stones(
                                    scene,
                                    built,
                                    missing.max(1),
                                    height + fill.grading.largest(),
                                )?;
                                min_fall_time = elapsed
                                    + (2.0 * height / scene.simulation.gravity.length().max(1e-9)).sqrt();
                                built.world.invalidate_contacts();
                                finished = false;
                            }
                        }
                    }
                }
                progress.set_message(format!(
                    "filling  t = {t:.3} s  KE = {:.3e} J",
                    built.world.kinetic_energy()
                ));
                progress.tick();
                state.stage = Stage::Fill {
                    next_sample,
                    next_check,
                    rounds,
                    min_fall_time,
                };
                if finished {
                    state.fill_time = built.world.time() + fill.settle_max_time;
                    built.world.set_time(0.0);
                    integrator.restart();
                    start_main_phase(scene, &mut state, out)?;
                } else if t >= state.next_checkpoint {
                    state.next_checkpoint += state.checkpoint_every.unwrap_or(f64::INFINITY);
                    write_checkpoint(&mut state, &integrator, out)?;
                }
            }
            Stage::Main {
                step,
                steps_total,
                mut next_sample,
            } => {
                if step >= steps_total {
                    state.stage = Stage::Done;
                    continue;
                }
                if let Err(e) = advance(&mut state.built, &mut integrator, h, &mut state.tracker) {
                    fault = Some(e);
                    break;
                }
                let step = step + 1;
                // The clock of the main phase is step * h (no accumulated round-off).
                let t = step as f64 * h;
                state.built.world.set_time(t);
                if t >= next_sample - 1e-9 * h || step == steps_total {
                    sample(scene, &state.built, &mut state.tracker, "main", out)?;
                    next_sample += every;
                    let last = state.tracker.samples.last().expect("just sampled");
                    progress.set_position((t / duration * 1000.0) as u64);
                    progress.set_message(format!(
                        "t = {t:.3} s  {:.0} steps/s  KE = {:.3e} J  porosity = {:.4}",
                        (state.tracker.steps - steps_before) as f64 / started.elapsed().as_secs_f64(),
                        last.kinetic_energy,
                        last.porosity
                    ));
                    if state.tracker.samples.len().is_multiple_of(50) {
                        write_timeseries(out, &state.tracker.samples)?;
                    }
                }
                state.stage = Stage::Main {
                    step,
                    steps_total,
                    next_sample,
                };
                if t >= state.next_checkpoint - 1e-9 * h && step < steps_total {
                    state.next_checkpoint += state.checkpoint_every.unwrap_or(f64::INFINITY);
                    write_checkpoint(&mut state, &integrator, out)?;
                }
            }
        }
    }
    let RunState {
        built,
        tracker,
        fill_time,
        fill_porosity,
        scene_path,
        ..
    } = state;
    let mut status = String::from("completed");
    let wall_started = started;
    progress.finish_and_clear();
    if let Some(e) = &fault {
        status = format!("stopped: {}", describe_fault(e, &built.ids));
    }
    let started = wall_started;
    let last = tracker.samples.last().cloned();
    let summary = Summary {
        scene: scene_path,
        bodies: built.ids.scene_of_world.iter().filter(|s| s.is_some()).count(),
        stones: built.ids.stones().count(),
        steps: tracker.steps,
        sim_time: built.world.time().max(0.0),
        fill_time,
        wall_time_s: started.elapsed().as_secs_f64(),
        fill_porosity,
        final_porosity: last.as_ref().map_or(f64::NAN, |s| s.porosity),
        final_bed_height: last.as_ref().map_or(f64::NAN, |s| s.bed_height),
        max_penetration: tracker.max_penetration,
        newton_iterations_total: tracker.newton,
        force_evaluations_total: tracker.evaluations,
        max_contacts: tracker.max_contacts,
        lost_bodies: lost_bodies(scene, &built),
        retries: tracker.retries,
        integrator: match scene.simulation.integrator {
            scene::Integrator::Park => "park".into(),
            scene::Integrator::Explicit => "explicit".into(),
        },
        jacobian: format!("{:?}", scene.simulation.jacobian).to_lowercase(),
        dt: h,
        dt_auto: scene.simulation.dt_is_auto,
        threads: rayon::current_num_threads(),
        seed: scene.simulation.seed,
        status,
    };
    write_final_outputs(scene, &built, &tracker, out)?;
    let json = serde_json::to_vec_pretty(&summary).map_err(|e| output_error(out, e))?;
    let path = out.join("summary.json");
    write_atomic(&path, &json).map_err(|e| output_error(&path, e))?;
    match fault {
        Some(e) => Err(RunError::Fault(describe_fault(&e, &built.ids), out.clone())),
        None => Ok(summary),
    }
}

/// A fault in the words of the output files: bodies by their scene id (walls by name).
fn describe_fault(e: &StepError, ids: &build::BodyIds) -> String {
    let name = |world: u32| match ids.scene_of_world.get(world as usize) {
        Some(Some(id)) => format!("body {id}"),
        Some(None) => "a wall of the box".to_string(),
        None => format!("world body {world}"),
    };
    match e {
        StepError::DeepPenetration {
            time,
            count,
            vertex_body,
            edge_body,
        } => format!(
            "t = {time:.6} s: {count} vertex(es) deeper than the sensitivity depth (e.g. {} into {})",
            name(*vertex_body),
            name(*edge_body)
        ),
        StepError::NonFinite { time, body: Some(b) } => {
            format!("t = {time:.6} s: non-finite state at {}", name(*b))
        }
        other => other.to_string(),
    }
}

fn progress_bar(quiet: bool, duration: f64) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(1000);
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise} ETA {eta}] {bar:30} {msg}")
            .expect("valid template"),
    );
    bar.set_message(format!("duration {duration} s"));
    bar
}

/// One accepted step (with retries) and the bookkeeping of energy input and counters.
fn advance(
    built: &mut Built,
    integrator: &mut Integrator,
    h: f64,
    tracker: &mut Tracker,
) -> Result<(), StepError> {
    let report = integrator.step(&mut built.world, h)?;
    tracker.steps += 1;
    tracker.newton += report.newton_iterations as u64;
    tracker.evaluations += report.force_evaluations as u64;
    tracker.retries += report.retries as u64;
    tracker.max_contacts = tracker.max_contacts.max(built.world.elements().len());
    let evaluation = integrator.last_evaluation();
    let world = &built.world;
    // Work of driven bodies on the rest, and of applied loads and exciters (rectangle rule).
    let mut power = world.driven_power(world.states(), evaluation);
    for (b, s) in world.bodies().iter().zip(world.states()) {
        if b.is_dynamic() {
            let excitation = b
                .exciter
                .as_ref()
                .map_or(Vec2::ZERO, |v| b.mass * v.kinematics(world.time()).2);
            power += (b.applied_force + excitation).dot(s.velocity);
        }
    }
    tracker.energy_input += power * h;
    for f in &evaluation.contact_forces {
        tracker.max_penetration = tracker.max_penetration.max(f.depth);
    }
    Ok(())
}

/// The measured region of the bed, in the moving box frame (docs/porosity.md): per column of
/// the surface, from the floor to one mean stone size below that column's top. Returns the
/// column boxes and the mean bed height.
fn bed_region(scene: &Scene, built: &Built) -> (Vec<Aabb>, f64) {
    let mean = scene.fill.as_ref().map_or(0.04, |f| f.grading.mean_size());
    let width = scene.container.as_ref().map_or(1.0, |c| c.width);
    let tops = build::column_tops(built, mean, width);
    let height = tops.iter().sum::<f64>() / tops.len() as f64;
    let x0 = build::box_x(built);
    let y0 = build::floor_level(built);
    let w = width / tops.len() as f64;
    // Below the surface layer, so its roughness (heaps, stones resting on top) is not pore space.
    let columns = tops
        .iter()
        .enumerate()
        .filter(|(_, t)| **t > mean)
        .map(|(k, t)| Aabb {
            min: Vec2::new(x0 + k as f64 * w, y0),
            max: Vec2::new(x0 + (k + 1) as f64 * w, y0 + t - mean),
        })
        .collect();
    (columns, height)
}

/// The box interior up to the mean bed height, for the local porosity grid.
fn bed_box(scene: &Scene, built: &Built, height: f64) -> Aabb {
    let width = scene.container.as_ref().map_or(1.0, |c| c.width);
    let (x0, y0) = (build::box_x(built), build::floor_level(built));
    Aabb {
        min: Vec2::new(x0, y0),
        max: Vec2::new(x0 + width, y0 + height),
    }
}

fn stone_vertices(built: &Built) -> Vec<Vec<Vec2>> {
    built
        .ids
        .stones()
        .map(|i| {
            let mut v = Vec::new();
            built.world.world_vertices(i, &mut v);
            v
        })
        .collect()
}

fn sample(
    scene: &Scene,
    built: &Built,
    tracker: &mut Tracker,
    phase: &'static str,
    out: &Path,
) -> Result<(), RunError> {
    let world = &built.world;
    let t = world.time();
    // Forces of the elements as they are now (the integrator's last evaluation belongs to the
    // element set before the end-of-step synchronisation).
    let evaluation = current_evaluation(built, scene.simulation.dt);
    let (columns, bed_height) = bed_region(scene, built);
    let porosity = if scene.fill.is_some() {
        porosity_in(&columns, &stone_vertices(built))
    } else {
        f64::NAN
    };
    let elements = world.elements().as_slice();
    let forces = &evaluation.contact_forces;
    let mut active = 0;
    let mut sliding = 0;
    let mut max_depth: f64 = 0.0;
    let mut partners: Vec<(u32, u32)> = Vec::new();
    for (e, f) in elements.iter().zip(forces) {
        max_depth = max_depth.max(f.depth);
        if f.normal_force > 0.0 {
            active += 1;
            if f.mode == FrictionMode::Sliding && e.law.friction > 0.0 {
                sliding += 1;
            }
            let (a, b) = (
                e.key.vertex_body.min(e.key.edge_body),
                e.key.vertex_body.max(e.key.edge_body),
            );
            partners.push((a, b));
        }
    }
    partners.sort_unstable();
    partners.dedup();
    let dynamic = world.dof_bodies().len().max(1);
    let touching: usize = partners
        .iter()
        .map(|&(a, b)| {
            world.bodies()[a as usize].is_dynamic() as usize
                + world.bodies()[b as usize].is_dynamic() as usize
        })
        .sum();
    let (box_x, box_y) = built
        .floor
        .map_or((0.0, 0.0), |_| (build::box_x(built), build::floor_level(built)));
    let sleeper_settlement = if tracker.sleeper_rest.is_empty() {
        None
    } else {
        Some(
            tracker
                .sleeper_rest
                .iter()
                .map(|&(i, y0)| y0 - world.states()[i].position.y)
                .sum::<f64>()
                / tracker.sleeper_rest.len() as f64,
        )
    };
    let stored = world.kinetic_energy() + world.potential_energy() + world.elastic_energy(&evaluation);
    tracker.samples.push(Sample {
        t,
        phase: phase.to_string(),
        kinetic_energy: world.kinetic_energy(),
        porosity,
        bed_height,
        contacts: active,
        coordination: touching as f64 / dynamic as f64,
        sliding_fraction: if active > 0 {
            sliding as f64 / active as f64
        } else {
            0.0
        },
        max_penetration: max_depth,
        box_x,
        box_y,
        sleeper_settlement,
        dissipated_energy: tracker.initial_energy + tracker.energy_input - stored,
        steps: tracker.steps,
    });
    for &id in &scene.output.track {
        if let Some(i) = built.ids.world_of_scene(id as u32) {
            let s = &world.states()[i];
            let _ = writeln!(
                tracker.track_rows,
                "{t},{id},{},{},{},{},{},{}",
                s.position.x, s.position.y, s.angle, s.velocity.x, s.velocity.y, s.angular_velocity
            );
        }
    }
    if scene.output.frames || scene.output.vtk {
        write_state(out, built, &evaluation, tracker.frame_index, t)?;
    }
    if scene.output.vtk {
        let name = format!("vtk/{:05}.vtp", tracker.frame_index);
        let path = out.join(&name);
        std::fs::create_dir_all(out.join("vtk")).map_err(|e| output_error(&path, e))?;
        let force = body_force_magnitudes(built, &evaluation);
        let bodies: Vec<VtkBody> = (0..world.bodies().len())
            .filter_map(|i| {
                let id = built.ids.scene_of_world[i]?;
                let mut v = Vec::new();
                world.world_vertices(i, &mut v);
                let s = &world.states()[i];
                Some(VtkBody {
                    vertices: v,
                    id: id as u64,
                    velocity: s.velocity,
                    angular_velocity: s.angular_velocity,
                    force: force[i],
                })
            })
            .collect();
        vtk::write_vtp(&path, &bodies).map_err(|e| output_error(&path, e))?;
        tracker.pvd.push((t, name));
    }
    tracker.frame_index += 1;
    Ok(())
}

/// Sum of contact force magnitudes on each world body (the paper's "contact power factor").
fn body_force_magnitudes(built: &Built, evaluation: &Evaluation) -> Vec<f64> {
    let mut force = vec![0.0; built.world.bodies().len()];
    for (e, f) in built
        .world
        .elements()
        .as_slice()
        .iter()
        .zip(&evaluation.contact_forces)
    {
        let m = f.force.length();
        force[e.key.vertex_body as usize] += m;
        force[e.key.edge_body as usize] += m;
    }
    force
}

/// The contact forces of the current elements at the current states.
fn current_evaluation(built: &Built, h: f64) -> Evaluation {
    let mut evaluation = Evaluation::default();
    built.world.evaluate(
        built.world.states(),
        built.world.time(),
        h,
        ballast_integrate::Jacobians::ForcesOnly,
        &mut evaluation,
    );
    evaluation
}

/// `shapes.csv`: scene id, role and body-frame vertices of every body (walls with id -1), so
/// that `ballast render` can redraw saved states.
fn write_shapes(out: &Path, built: &Built) -> Result<(), RunError> {
    let mut text = String::from("world_index,id,role,fixed,vertices\n");
    for (i, body) in built.world.bodies().iter().enumerate() {
        let id = built.ids.scene_of_world[i].map_or(-1, |s| s as i64);
        let role = format!("{:?}", built.ids.role[i]).to_lowercase();
        let vs: Vec<String> = body
            .shape
            .vertices()
            .iter()
            .map(|v| format!("{} {}", v.x, v.y))
            .collect();
        let _ = writeln!(text, "{i},{id},{role},{},{}", !body.is_dynamic(), vs.join(";"));
    }
    let path = out.join("shapes.csv");
    write_atomic(&path, text.as_bytes()).map_err(|e| output_error(&path, e))
}

/// `states/NNNNN.csv`: the pose, velocity and contact force of every body at one sample.
fn write_state(
    out: &Path,
    built: &Built,
    evaluation: &Evaluation,
    index: usize,
    t: f64,
) -> Result<(), RunError> {
    let dir = out.join("states");
    std::fs::create_dir_all(&dir).map_err(|e| output_error(&dir, e))?;
    let force = body_force_magnitudes(built, evaluation);
    let mut text = format!("# t = {t}\nworld_index,x,y,angle,vx,vy,omega,force\n");
    for (i, s) in built.world.states().iter().enumerate() {
        let _ = writeln!(
            text,
            "{i},{},{},{},{},{},{},{}",
            s.position.x, s.position.y, s.angle, s.velocity.x, s.velocity.y, s.angular_velocity, force[i]
        );
    }
    let path = dir.join(format!("{index:05}.csv"));
    write_atomic(&path, text.as_bytes()).map_err(|e| output_error(&path, e))
}

fn write_timeseries(out: &Path, samples: &[Sample]) -> Result<(), RunError> {
    let path = out.join("timeseries.csv");
    write_atomic_from_vec(&path, |buffer| -> Result<(), std::io::Error> {
        let mut w = csv::Writer::from_writer(buffer);
        for s in samples {
            w.serialize(s).map_err(std::io::Error::other)?;
        }
        w.flush()?;
        Ok(())
    })
    .map_err(|e| output_error(&path, e))
}

fn lost_bodies(scene: &Scene, built: &Built) -> usize {
    let Some(container) = &scene.container else {
        return 0;
    };
    let (x0, y0) = (build::box_x(built), build::floor_level(built));
    let t = container.wall_thickness;
    built
        .ids
        .stones()
        .filter(|&i| {
            let p = built.world.states()[i].position;
            p.x < x0 - t || p.x > x0 + container.width + t || p.y < y0 - t
        })
        .count()
}

fn write_final_outputs(scene: &Scene, built: &Built, tracker: &Tracker, out: &Path) -> Result<(), RunError> {
    write_timeseries(out, &tracker.samples)?;
    let world = &built.world;
    let mut bodies = String::from("id,x,y,angle,vx,vy,omega,area\n");
    let mut rows: Vec<(u32, usize)> = built
        .ids
        .scene_of_world
        .iter()
        .enumerate()
        .filter_map(|(i, s)| s.map(|s| (s, i)))
        .collect();
    rows.sort_unstable();
    for (id, i) in rows {
        let s = &world.states()[i];
        let _ = writeln!(
            bodies,
            "{id},{},{},{},{},{},{},{}",
            s.position.x,
            s.position.y,
            s.angle,
            s.velocity.x,
            s.velocity.y,
            s.angular_velocity,
            world.bodies()[i].shape.area()
        );
    }
    let path = out.join("bodies.csv");
    write_atomic(&path, bodies.as_bytes()).map_err(|e| output_error(&path, e))?;
    if !scene.output.track.is_empty() {
        let path = out.join("track.csv");
        write_atomic(&path, tracker.track_rows.as_bytes()).map_err(|e| output_error(&path, e))?;
    }
    // Contacts of the final state, for the force-chain picture.
    let mut contacts = String::from("from,to,force\n");
    let evaluation = current_evaluation(built, scene.simulation.dt);
    for (e, f) in world.elements().as_slice().iter().zip(&evaluation.contact_forces) {
        if f.normal_force > 0.0 {
            let _ = writeln!(
                contacts,
                "{},{},{}",
                e.key.vertex_body,
                e.key.edge_body,
                f.force.length()
            );
        }
    }
    let path = out.join("contacts.csv");
    write_atomic(&path, contacts.as_bytes()).map_err(|e| output_error(&path, e))?;
    write_state(out, built, &evaluation, usize::MAX, world.time()).ok();
    std::fs::rename(
        out.join("states").join(format!("{:05}.csv", usize::MAX)),
        out.join("final_state.csv"),
    )
    .map_err(|e| output_error(&out.join("final_state.csv"), e))?;
    if scene.fill.is_some() {
        let (_, height) = bed_region(scene, built);
        let region = bed_box(scene, built, height);
        let window = scene.output.porosity_window;
        let local = local_porosity(&region, window, &stone_vertices(built));
        let mut text = String::from("row,col,x_min,y_min,x_max,y_max,porosity\n");
        for r in 0..local.rows {
            for c in 0..local.cols {
                let wx = region.size().x / local.cols as f64;
                let (x_min, y_min) = (region.min.x + c as f64 * wx, region.min.y + r as f64 * window);
                let _ = writeln!(
                    text,
                    "{r},{c},{x_min},{y_min},{},{},{}",
                    x_min + wx,
                    (y_min + window).min(region.max.y),
                    local.values[r * local.cols + c]
                );
            }
        }
        let path = out.join("porosity_local.csv");
        write_atomic(&path, text.as_bytes()).map_err(|e| output_error(&path, e))?;
        let path = out.join("porosity_local.png");
        if !(region.size().y > 0.0 && region.size().x > 0.0) {
            // No bed (every stone lost, or none settled on the floor): the CSV has no windows
            // and there is no picture to draw.
            return write_rest_of_outputs(scene, tracker, out);
        }
        let spec = crate::chart::HeatmapSpec {
            title: format!(
                "local porosity, windows of {:.0} mm, t = {:.3} s",
                window * 1e3,
                world.time()
            ),
            value_label: "porosity".into(),
            rows: local.rows,
            cols: local.cols,
            values: local.values.clone(),
            world_min: region.min,
            world_max: region.max,
            value_range: Some((0.0, 0.5)),
            width_px: 800,
        };
        crate::chart::heatmap(&path, &spec).map_err(|e| output_error(&path, e))?;
    }
    write_rest_of_outputs(scene, tracker, out)
}

/// The VTK collection and the pictures: last, since they are made from files already written.
fn write_rest_of_outputs(scene: &Scene, tracker: &Tracker, out: &Path) -> Result<(), RunError> {
    if scene.output.vtk {
        let path = out.join("ballast.pvd");
        vtk::write_pvd(&path, &tracker.pvd).map_err(|e| output_error(&path, e))?;
    }
    if scene.output.frames {
        render_directory(out, scene.output.color == scene::ColorBy::Force, scene.output.gif)?;
    }
    Ok(())
}

/// Reads `shapes.csv` of an output directory.
fn read_shapes(dir: &Path) -> Result<Vec<(i64, bool, Vec<Vec2>)>, RunError> {
    let path = dir.join("shapes.csv");
    let text = std::fs::read_to_string(&path).map_err(|e| output_error(&path, e))?;
    let mut shapes = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        let parts: Vec<&str> = line.splitn(5, ',').collect();
        let bad = || output_error(&path, format!("line {}: malformed", n + 1));
        if parts.len() != 5 {
            return Err(bad());
        }
        let id: i64 = parts[1].parse().map_err(|_| bad())?;
        let fixed = parts[3] == "true";
        let mut vs = Vec::new();
        for p in parts[4].split(';') {
            let mut xy = p.split(' ').map(str::parse::<f64>);
            match (xy.next(), xy.next()) {
                (Some(Ok(x)), Some(Ok(y))) => vs.push(Vec2::new(x, y)),
                _ => return Err(bad()),
            }
        }
        shapes.push((id, fixed, vs));
    }
    Ok(shapes)
}

/// One saved state: time and per world body (x, y, angle, speed, force).
fn read_state(path: &Path) -> Result<(f64, Vec<[f64; 5]>), RunError> {
    let text = std::fs::read_to_string(path).map_err(|e| output_error(path, e))?;
    let mut lines = text.lines();
    let t = lines
        .next()
        .and_then(|l| l.strip_prefix("# t = "))
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| output_error(path, "missing time header"))?;
    let mut rows = Vec::new();
    for line in lines.skip(1) {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap_or(f64::NAN)).collect();
        if v.len() != 8 {
            return Err(output_error(path, "malformed row"));
        }
        rows.push([v[1], v[2], v[3], (v[4] * v[4] + v[5] * v[5]).sqrt(), v[7]]);
    }
    Ok((t, rows))
}

/// `ballast render DIR`: frames `frames/NNNNN.png` from the saved states (coloured by speed or
/// by contact force), the force-chain picture of the final state and, optionally, a GIF.
pub fn render_directory(dir: &Path, by_force: bool, gif: bool) -> Result<usize, RunError> {
    let shapes = read_shapes(dir)?;
    let mut states: Vec<PathBuf> = std::fs::read_dir(dir.join("states"))
        .map_err(|e| output_error(&dir.join("states"), e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .collect();
    states.sort();
    let frames_dir = dir.join("frames");
    std::fs::create_dir_all(&frames_dir).map_err(|e| output_error(&frames_dir, e))?;
    let loaded: Vec<(f64, Vec<[f64; 5]>)> = states.iter().map(|p| read_state(p)).collect::<Result<_, _>>()?;
    // One colour range for all frames so they compare.
    let value = |r: &[f64; 5]| if by_force { r[4] } else { r[3] };
    let mut values: Vec<f64> = loaded
        .iter()
        .flat_map(|(_, rows)| {
            rows.iter()
                .zip(&shapes)
                .filter(|(_, s)| !s.1)
                .map(|(r, _)| value(r))
        })
        .filter(|v| v.is_finite())
        .collect();
    values.sort_by(f64::total_cmp);
    let high = values
        .get(values.len().saturating_sub(1) * 99 / 100)
        .copied()
        .unwrap_or(1.0)
        .max(1e-9);
    let draw = |rows: &[[f64; 5]]| -> Vec<DrawnBody> {
        shapes
            .iter()
            .zip(rows)
            .map(|((_, fixed, vs), r)| {
                let pose = ballast_geom::Pose::new(Vec2::new(r[0], r[1]), r[2]);
                DrawnBody {
                    vertices: vs.iter().map(|v| pose.transform_point(*v)).collect(),
                    value: value(r),
                    fixed: *fixed,
                }
            })
            .collect()
    };
    let mut view = None;
    let mut paths = Vec::new();
    let color = if by_force {
        render::ColorBy::Force
    } else {
        render::ColorBy::Velocity
    };
    for (k, (t, rows)) in loaded.iter().enumerate() {
        let bodies = draw(rows);
        if view.is_none() {
            view = FrameView::fit(&bodies, 0.03, 800);
        }
        let Some(v) = view else { break };
        let path = frames_dir.join(format!("{k:05}.png"));
        render::render_frame(&bodies, None, &v, color, (0.0, high), *t, &path)
            .map_err(|e| output_error(&path, e))?;
        paths.push(path);
    }
    if gif && !paths.is_empty() {
        let path = dir.join("animation.gif");
        render::write_gif_from_files(&paths, 80, &path).map_err(|e| output_error(&path, e))?;
    }
    // Force chains of the final state.
    let final_state = dir.join("final_state.csv");
    if final_state.exists() {
        let (t, rows) = read_state(&final_state)?;
        let bodies = draw(&rows);
        let text = std::fs::read_to_string(dir.join("contacts.csv")).unwrap_or_default();
        let contacts: Vec<DrawnContact> = text
            .lines()
            .skip(1)
            .filter_map(|l| {
                let v: Vec<&str> = l.split(',').collect();
                let (a, b, f) = (
                    v.first()?.parse::<usize>().ok()?,
                    v.get(1)?.parse::<usize>().ok()?,
                    v.get(2)?.parse().ok()?,
                );
                Some(DrawnContact {
                    from: Vec2::new(rows.get(a)?[0], rows.get(a)?[1]),
                    to: Vec2::new(rows.get(b)?[0], rows.get(b)?[1]),
                    force: f,
                })
            })
            .collect();
        if let Some(v) = view.or_else(|| FrameView::fit(&bodies, 0.03, 800)) {
            let path = dir.join("force_chains.png");
            render::render_force_chains(&bodies, &contacts, &v, t, &path)
                .map_err(|e| output_error(&path, e))?;
        }
    }
    Ok(paths.len())
}
