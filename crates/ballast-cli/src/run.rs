//! `ballast run`: fill, settle, place sleepers, run the main phase, sample and write outputs.
//!
//! Time: one clock, continuous and monotonic, on which the fill ends at `t = 0`. The fill
//! steps the world from `-settle_max_time` until the bed has settled (total kinetic energy
//! below `settle_kinetic_energy`) or the allowance is used up at `t = 0` (checked every step, so
//! it never runs past 0); its samples are then restamped by minus the clock at its end, so that
//! they run from `-fill_time` (the fill's actual duration) to at most 0, and the main phase runs
//! from 0 for `duration`. The world's clock stays below 0 during the whole fill and vibrations
//! are zero before their `start >= 0`, so the box is at rest while it is being filled and at
//! main-phase `t = 0` (`u(0) = 0`).
//!
//! The loop is three units: the [`FillController`] (sampling, the settle rule, topping up a
//! height target), the [`MainPhase`] (fixed steps of `h` from 0 to `duration`, samples,
//! progress, checkpoints) and [`finish`] (the summary and the final outputs, also after a
//! fault). [`Phase`] says which one is running; it is saved in checkpoints.
//!
//! Outputs are written atomically (temporary file, then rename) into the output directory
//! ([`crate::outputs`]); the time series is rewritten every few samples so that a killed run
//! keeps what it had.

use crate::atomic::write_atomic;
use crate::build::{self, Built, Role};
use crate::measure;
use crate::outputs::{self, write_shapes, write_timeseries};
use crate::porosity::porosity_in;
use crate::rows::{TableError, TrackRow};
use crate::scene::{self, Scene};
use ballast_integrate::{Integrator, StepError};
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, LazyLock};
use std::time::Instant;
use thiserror::Error;

pub use ballast_scene::build::{method_of, newton_of};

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
    /// A CSV output could not be written, or a saved one read back (bad input for `render`).
    #[error("{0}")]
    Table(#[from] TableError),
    /// The scene could not be built.
    #[error("{0}")]
    Build(#[from] build::BuildError),
    /// The scene is not valid with the duration override.
    #[error("{0}")]
    Scene(#[from] scene::SceneError),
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
    /// An output could not be written while running (a full disk, an output folder that has
    /// become unwritable): the run stopped at once, leaving the last checkpoint as it was.
    #[error("{error}; {checkpoint}")]
    Unwritable {
        /// The write that failed ([`RunError::Output`] or [`RunError::Table`]).
        error: Box<RunError>,
        /// What became of the last checkpoint, in words.
        checkpoint: String,
    },
    /// Stopped by SIGINT or SIGTERM between two steps: a checkpoint and every output for the
    /// time reached were written; `ballast resume DIR` continues.
    #[error(
        "interrupted by {} at t = {time:.6} s: a checkpoint and the outputs up to there are in {}; continue with: ballast resume {}",
        signal.name(), dir.display(), dir.display()
    )]
    Interrupted {
        /// The signal.
        signal: StopSignal,
        /// The time reached, s (negative in the fill).
        time: f64,
        /// The output directory.
        dir: PathBuf,
    },
}

/// A signal that asks a run to stop between two steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopSignal {
    /// SIGINT (Ctrl-C).
    Interrupt,
    /// SIGTERM (`kill`, a batch scheduler's warning).
    Terminate,
}

impl StopSignal {
    /// The signal's name, `SIGINT` or `SIGTERM`.
    pub fn name(self) -> &'static str {
        match self {
            StopSignal::Interrupt => "SIGINT",
            StopSignal::Terminate => "SIGTERM",
        }
    }

    /// The signal's number.
    fn number(self) -> i32 {
        match self {
            StopSignal::Interrupt => signal_hook::consts::SIGINT,
            StopSignal::Terminate => signal_hook::consts::SIGTERM,
        }
    }

    /// The exit code of a run it stopped: 128 plus the signal's number, as a shell reports a
    /// process killed by it (130 for SIGINT, 143 for SIGTERM).
    pub fn exit_code(self) -> u8 {
        (128 + self.number()) as u8
    }
}

/// Number of the signal that asked the run to stop (0: none), set by the handlers that
/// [`install_stop_handlers`] registers and read by the run loop between steps.
static STOP_REQUESTED: LazyLock<Arc<AtomicUsize>> = LazyLock::new(|| Arc::new(AtomicUsize::new(0)));

/// Set by the first SIGINT or SIGTERM: it arms the immediate exit on the second.
static STOP_ARMED: LazyLock<Arc<AtomicBool>> = LazyLock::new(|| Arc::new(AtomicBool::new(false)));

/// Registers the handlers of SIGINT and SIGTERM for `ballast run` and `resume`. The first
/// signal only sets a flag: the run finishes its step, writes a checkpoint and its outputs and
/// returns [`RunError::Interrupted`]. A second one ends the process at once (`_exit`) with that
/// signal's exit code; the files already written stay whole, since every write is a temporary
/// file renamed over its target ([`crate::atomic`]). Without these handlers (the library used
/// from elsewhere) a run never stops on its own.
pub fn install_stop_handlers() -> std::io::Result<()> {
    use signal_hook::flag;
    for signal in [StopSignal::Interrupt, StopSignal::Terminate] {
        let number = signal.number();
        // The order matters: the exit is registered first, so the first signal finds it
        // unarmed and the second armed (signal_hook::flag::register_conditional_shutdown).
        flag::register_conditional_shutdown(number, i32::from(signal.exit_code()), Arc::clone(&STOP_ARMED))?;
        flag::register(number, Arc::clone(&STOP_ARMED))?;
        flag::register_usize(number, Arc::clone(&STOP_REQUESTED), number as usize)?;
    }
    Ok(())
}

/// The signal that asked the run to stop, if any.
fn stop_requested() -> Option<StopSignal> {
    let number = STOP_REQUESTED.load(Ordering::SeqCst) as i32;
    [StopSignal::Interrupt, StopSignal::Terminate]
        .into_iter()
        .find(|s| s.number() == number)
}

/// A [`RunError::Output`] for `path`.
pub(crate) fn output_error(path: &Path, e: impl std::fmt::Display) -> RunError {
    RunError::Output {
        path: path.to_path_buf(),
        message: crate::atomic::without_path_prefix(&e.to_string(), path),
    }
}

/// One row of `timeseries.csv`.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Sample {
    /// Time, s: from `-fill_time` to 0 while filling, then from 0 to `duration`.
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
    /// Largest overlap area of two bodies as a share of the smaller one's area, by exact
    /// clipping (the interpenetration guard, `ballast_integrate::largest_overlap`; 0 for none).
    #[serde(default)]
    pub max_overlap: f64,
    /// Displacement of the box from rest, m.
    pub box_x: f64,
    /// Displacement of the box from rest, m.
    pub box_y: f64,
    /// Mean settlement of the sleepers since placement, m (empty without sleepers).
    pub sleeper_settlement: Option<f64>,
    /// Downward load the sleepers carry now (constant or cyclic, without their weight and
    /// exciters), summed over the sleepers, N (empty without sleepers).
    pub sleeper_load: Option<f64>,
    /// Horizontal force each sleeper's guide (the rails) exerts on it, N, one per sleeper in id
    /// order (0 for a free sleeper).
    pub guide_force_x: crate::rows::PerSleeper,
    /// Moment each sleeper's guide exerts on it, N m (the held rotation's reaction, or the
    /// rotational spring's torque; 0 for a free or freely rotating sleeper).
    pub guide_moment: crate::rows::PerSleeper,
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
    /// Wall-clock time of the whole run, s, including writing the final outputs (only
    /// summary.json and the report pages are written after it is taken).
    pub wall_time_s: f64,
    /// Wall-clock time of the fill's steps, s (`null` without a fill, or when the run was
    /// resumed after its fill).
    pub fill_wall_time_s: Option<f64>,
    /// Wall-clock time of the main phase's steps in this process, s.
    pub main_wall_time_s: f64,
    /// Wall-clock time of writing the final outputs (frames, animation, tables, plots), s;
    /// part of `wall_time_s`.
    pub output_wall_time_s: f64,
    /// Porosity after filling.
    pub fill_porosity: f64,
    /// Whether the fill ended by the settle rule (`false`: cut by `settle_max_time` or
    /// `--max-fill-time` with the bed still moving; `null` without a fill).
    pub fill_settled: Option<bool>,
    /// Kinetic energy of the dynamic bodies at the end of the fill, J (`null` without a fill).
    pub fill_kinetic_energy: Option<f64>,
    /// What the run warned about while running (a fill cut short, sleepers on an unsettled
    /// bed), one line each, as printed.
    pub warnings: Vec<String>,
    /// Porosity at the end.
    pub final_porosity: f64,
    /// Bed height at the end, m.
    pub final_bed_height: f64,
    /// Deepest penetration seen, m.
    pub max_penetration: f64,
    /// Largest overlap of two bodies seen at a sample, as a share of the smaller one's area
    /// (the interpenetration guard; 0 for none).
    pub max_overlap: f64,
    /// Where and when that overlap was seen (`null` for none).
    pub max_overlap_at: Option<OverlapSeen>,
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
    /// Contacts that arrived within one Park step even at the deepest retry, so that their force
    /// started a step late (docs/dynamics.md, section 9; 0 for the explicit method).
    pub late_arrivals: u64,
    /// Mean settlement of the sleepers at the end, m (`null` without sleepers): the last sample
    /// of `timeseries.csv`'s `sleeper_settlement`.
    pub sleeper_settlement: Option<f64>,
    /// Integrator.
    pub integrator: String,
    /// Jacobian mode (Park).
    pub jacobian: String,
    /// Time step, s.
    pub dt: f64,
    /// Whether dt was chosen automatically.
    pub dt_auto: bool,
    /// The fill's method (`explicit`, `park-block`, ...; `null` without a fill).
    pub fill_method: Option<String>,
    /// The fill's time step, s (`null` without a fill).
    pub fill_dt: Option<f64>,
    /// The fill's step profile in this process: time per stage of the paper's loop and the
    /// work counts, for the fill's steps this process ran (`step_profile::PhaseProfile`; `null`
    /// without a fill or when resumed after it).
    pub fill_profile: Option<crate::step_profile::PhaseProfile>,
    /// The main phase's step profile in this process (`null` when no main-phase step ran).
    pub main_profile: Option<crate::step_profile::PhaseProfile>,
    /// Worker threads.
    pub threads: usize,
    /// Seed.
    pub seed: u64,
    /// How the run ended: `completed`, `stopped: ` and the fault, or `interrupted: ` and the
    /// signal with the time reached.
    pub status: String,
}

/// One line on stderr. A closed stderr (`ballast run ... 2>&1 | head`) is no reason to stop a
/// run: `eprintln!` panics when the write fails, which lost the whole run.
pub fn say(line: std::fmt::Arguments<'_>) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr().lock(), "{line}");
}

/// The largest overlap of two bodies a run has seen (summary.json `max_overlap_at`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct OverlapSeen {
    /// Overlap area over the smaller body's area.
    pub share: f64,
    /// Overlap area, m^2 per metre of thickness.
    pub area: f64,
    /// Time of the sample, s.
    pub t: f64,
    /// The two bodies, by scene id (walls by name).
    pub bodies: [String; 2],
}

/// Everything the loop tracks between samples.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Tracker {
    samples: Vec<Sample>,
    track: Vec<TrackRow>,
    steps: u64,
    newton: u64,
    evaluations: u64,
    retries: u64,
    /// Late arrivals accepted at the deepest retry (`ballast_integrate::LateArrivals`).
    late_arrivals: u64,
    max_contacts: usize,
    max_penetration: f64,
    /// The largest overlap of two bodies seen at a sample.
    #[serde(default)]
    max_overlap: Option<OverlapSeen>,
    /// Work of driven bodies, applied loads and exciters so far, J.
    energy_input: f64,
    /// Kinetic plus potential energy at the start, J.
    initial_energy: f64,
    /// Kinetic plus potential energy brought in by bodies placed during the run (stones of a
    /// top-up round, sleepers), J: a placed body enters the books, it is not dissipation.
    placed_energy: f64,
    sleeper_rest: Vec<(usize, f64)>,
    frame_index: usize,
    pvd: Vec<(f64, String)>,
}

/// Which part of the run is running (not the stages of the paper's step: those are inside
/// every step of both phases).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
enum Phase {
    /// Filling and settling (negative times).
    Fill(FillController),
    /// The main phase.
    Main(MainPhase),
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
    phase: Phase,
    fill_time: f64,
    fill_porosity: f64,
    /// Whether the fill ended by the settle rule (`None` without a fill, or while filling).
    fill_settled: Option<bool>,
    /// Kinetic energy at the end of the fill, J.
    fill_kinetic_energy: Option<f64>,
    /// The run's warnings so far (printed when they arose).
    warnings: Vec<String>,
    /// Wall time of the fill, s, when this process ran it to its end.
    fill_wall_time_s: Option<f64>,
    /// Wall time of the main phase's steps in this process, s.
    main_wall_time_s: f64,
    /// The fill's step profile in this process, once it has ended (not checkpointed: a
    /// resumed run reports its own steps).
    #[serde(skip)]
    fill_profile: Option<crate::step_profile::PhaseProfile>,
    /// The main phase's step profile in this process (not checkpointed, as the fill's).
    #[serde(skip)]
    main_profile: Option<crate::step_profile::PhaseProfile>,
}

impl RunState {
    /// Whether a checkpoint is due at time `t` (`tolerance` absorbs the main clock's round-off);
    /// if so, the next one is scheduled.
    fn checkpoint_due(&mut self, t: f64, tolerance: f64) -> bool {
        let due = t >= self.next_checkpoint - tolerance;
        if due {
            self.next_checkpoint += self.checkpoint_every.unwrap_or(f64::INFINITY);
        }
        due
    }
}

/// File name of the checkpoint in the output directory.
pub const CHECKPOINT_FILE: &str = "checkpoint.bin";

/// The first bytes of a checkpoint file.
pub const CHECKPOINT_MAGIC: &[u8; 19] = b"ballast checkpoint\n";

/// Version of the checkpoint's layout: the postcard encoding of [`RunState`]. Raised whenever
/// that state changes shape, so that an older or newer checkpoint is refused in one line
/// instead of decoding into nonsense. (Format 0 was bincode 1.3 without a header.)
pub const CHECKPOINT_FORMAT: u32 = 6;

/// A checkpoint file: [`CHECKPOINT_MAGIC`], [`CHECKPOINT_FORMAT`] as 4 little-endian bytes, the
/// writing program's version (one length byte, then UTF-8), then the run state in postcard
/// (`docs/reliability.md` says why postcard).
fn encode_checkpoint(state: &RunState) -> Result<Vec<u8>, postcard::Error> {
    let version = env!("CARGO_PKG_VERSION").as_bytes();
    let mut bytes = CHECKPOINT_MAGIC.to_vec();
    bytes.extend_from_slice(&CHECKPOINT_FORMAT.to_le_bytes());
    bytes.push(version.len() as u8);
    bytes.extend_from_slice(version);
    bytes.extend_from_slice(&postcard::to_allocvec(state)?);
    Ok(bytes)
}

/// Reads what [`encode_checkpoint`] wrote; the error says in one phrase what is wrong.
fn decode_checkpoint(bytes: &[u8]) -> Result<RunState, String> {
    let Some(rest) = bytes.strip_prefix(CHECKPOINT_MAGIC.as_slice()) else {
        return Err(
            "not a ballast checkpoint (damaged, or written before checkpoints had a format \
             version); rerun the scene"
                .to_owned(),
        );
    };
    let damaged = |what: &str| format!("damaged checkpoint: {what}");
    let (format, rest) = rest
        .split_first_chunk::<4>()
        .ok_or_else(|| damaged("cut short in its header"))?;
    let (&length, rest) = rest
        .split_first()
        .ok_or_else(|| damaged("cut short in its header"))?;
    let (version, payload) = rest
        .split_at_checked(usize::from(length))
        .ok_or_else(|| damaged("cut short in its header"))?;
    let version = String::from_utf8_lossy(version);
    let format = u32::from_le_bytes(*format);
    if format != CHECKPOINT_FORMAT {
        return Err(format!(
            "checkpoint format {format} (written by ballast {version}); this ballast ({}) reads \
             format {CHECKPOINT_FORMAT}: rerun the scene, or resume with the ballast that wrote it",
            env!("CARGO_PKG_VERSION")
        ));
    }
    let (state, trailing) = postcard::take_from_bytes::<RunState>(payload)
        .map_err(|e| damaged(&format!("the run state does not decode ({e})")))?;
    if !trailing.is_empty() {
        return Err(damaged(&format!(
            "{} bytes after the end of the run state",
            trailing.len()
        )));
    }
    Ok(state)
}

/// Test helper (issue 13, point 1): the checkpoint `bytes` decoded, with the x velocity of the
/// body of scene id `body` raised by `delta` m/s in the world's state and in Park's history of
/// velocities (where Park takes it from; not in the samples the checkpoint carries), encoded
/// again; and the time of the checkpoint, s, on the world clock. A resume that ignored the
/// checkpoint's state would not see the change.
#[doc(hidden)]
pub fn checkpoint_with_changed_velocity(
    bytes: &[u8],
    body: u32,
    delta: f64,
) -> Result<(Vec<u8>, f64), String> {
    let mut state = decode_checkpoint(bytes)?;
    let world_index = state
        .built
        .ids
        .world_of_scene(body)
        .ok_or_else(|| format!("no body {body} in the checkpoint"))?;
    let velocity = &mut state.built.world.states_mut()[world_index].velocity.x;
    let (old, new) = (*velocity, *velocity + delta);
    *velocity = new;
    // Park's history is private to ballast-integrate; postcard writes its numbers as 8
    // little-endian bytes, so the body's velocity is changed where its bits occur there.
    let mut history = postcard::to_allocvec(&state.history).map_err(|e| e.to_string())?;
    let mut at = 0;
    while at + 8 <= history.len() {
        if history[at..at + 8] == old.to_le_bytes() {
            history[at..at + 8].copy_from_slice(&new.to_le_bytes());
            at += 8;
        } else {
            at += 1;
        }
    }
    state.history = postcard::from_bytes(&history).map_err(|e| e.to_string())?;
    let time = state.built.world.time();
    Ok((encode_checkpoint(&state).map_err(|e| e.to_string())?, time))
}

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
    // A duration override moves every default derived from the duration: the scene is
    // validated again with it (unless the caller already did, as `ballast run` does).
    let overridden;
    let scene = match options.duration {
        Some(duration) if duration != scene.simulation.duration => {
            overridden = scene::parse_scene_with_duration(
                &scene_text,
                &scene_path.display().to_string(),
                Some(duration),
            )?;
            &overridden
        }
        _ => scene,
    };
    std::fs::create_dir_all(out).map_err(|e| output_error(out, e))?;
    let scene = effective_scene(scene, options.max_fill_time);
    let mut built = build::build(&scene)?;
    // The fill may use its own method and step (`[fill] integrator`, `dt`).
    let integrator = if scene.fill.is_some() {
        build::fill_integrator_of(&scene)
    } else {
        build::integrator_of(&scene)
    };
    let tracker = Tracker {
        samples: Vec::new(),
        track: Vec::new(),
        steps: 0,
        newton: 0,
        evaluations: 0,
        retries: 0,
        late_arrivals: 0,
        max_contacts: 0,
        max_penetration: 0.0,
        max_overlap: None,
        energy_input: 0.0,
        initial_energy: 0.0,
        placed_energy: 0.0,
        sleeper_rest: Vec::new(),
        frame_index: 0,
        pvd: Vec::new(),
    };
    write_shapes(out, &scene, &built)?;
    let phase = match &scene.fill {
        Some(fill) => Phase::Fill(FillController::start(&scene, fill, &mut built)),
        None => Phase::Main(MainPhase {
            step: 0,
            steps_total: 0,
            next_sample: 0.0,
        }),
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
        phase,
        fill_time: 0.0,
        fill_porosity: f64::NAN,
        fill_settled: None,
        fill_kinetic_energy: None,
        warnings: Vec::new(),
        fill_wall_time_s: None,
        main_wall_time_s: 0.0,
        fill_profile: None,
        main_profile: None,
    };
    state.tracker.initial_energy = mechanical_energy(&state.built);
    if let Phase::Main { .. } = state.phase {
        // Without a fill there is nothing to warn about and no progress yet.
        let progress = Progress::new(true, state.duration, 0, Instant::now());
        start_main_phase(&scene, &mut state, out, &progress)?;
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
    let state = decode_checkpoint(&bytes).map_err(bad)?;
    let file_scene =
        scene::parse_scene_with_duration(&state.scene_text, &state.scene_path, Some(state.duration))
            .map_err(|e| bad(format!("its scene no longer parses: {e}")))?;
    let scene = effective_scene(&file_scene, state.max_fill_time);
    let mut integrator = if matches!(state.phase, Phase::Fill(_)) {
        build::fill_integrator_of(&scene)
    } else {
        build::integrator_of(&scene)
    };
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
    let bytes = encode_checkpoint(state).map_err(|e| output_error(&path, e))?;
    write_atomic(&path, &bytes).map_err(|e| output_error(&path, e))?;
    // Keep the time series on disk in step with the checkpoint.
    write_timeseries(out, &state.tracker.samples)?;
    stop_if_test_hook_says_so();
    Ok(())
}

/// Test hook (issue 13, point 1): with `BALLAST_TEST_STOP_AFTER_CHECKPOINTS=k` in the
/// environment, `ballast run` and `ballast resume` exit at once right after writing the k-th
/// checkpoint of the process (and its time series), as if killed with SIGKILL there: no
/// destructor runs and nothing more is written. The exit code is [`TEST_STOP_EXIT_CODE`], so a
/// test can tell this stop from a run that ended first. Not for users.
#[doc(hidden)]
pub const TEST_STOP_AFTER_CHECKPOINTS: &str = "BALLAST_TEST_STOP_AFTER_CHECKPOINTS";

/// Exit code of the [`TEST_STOP_AFTER_CHECKPOINTS`] hook's stop.
#[doc(hidden)]
pub const TEST_STOP_EXIT_CODE: i32 = 86;

/// Test hook: with `BALLAST_TEST_PAUSE_AFTER_STOP_CHECKPOINT` set, a run stopped by a signal
/// waits (at most a minute) after writing its checkpoint and before its other outputs, after
/// saying so on stderr, so that a test can send the second signal at a known point. Not for
/// users.
#[doc(hidden)]
pub const TEST_PAUSE_AFTER_STOP_CHECKPOINT: &str = "BALLAST_TEST_PAUSE_AFTER_STOP_CHECKPOINT";

/// Waits if [`TEST_PAUSE_AFTER_STOP_CHECKPOINT`] is set (a second signal ends the wait and the
/// process).
fn pause_if_test_hook_says_so() {
    if std::env::var_os(TEST_PAUSE_AFTER_STOP_CHECKPOINT).is_some() {
        eprintln!("{TEST_PAUSE_AFTER_STOP_CHECKPOINT}: paused after the checkpoint");
        std::thread::sleep(std::time::Duration::from_secs(60));
    }
}

/// Checkpoints written by this process (for [`TEST_STOP_AFTER_CHECKPOINTS`]).
static CHECKPOINTS_WRITTEN: AtomicU64 = AtomicU64::new(0);

/// Exits the process if this checkpoint is the one [`TEST_STOP_AFTER_CHECKPOINTS`] names.
fn stop_if_test_hook_says_so() {
    let written = CHECKPOINTS_WRITTEN.fetch_add(1, Ordering::SeqCst) + 1;
    let stop_after = std::env::var(TEST_STOP_AFTER_CHECKPOINTS)
        .ok()
        .and_then(|v| v.trim().parse::<u64>().ok());
    if stop_after == Some(written) {
        eprintln!("{TEST_STOP_AFTER_CHECKPOINTS}: stopped after checkpoint {written}");
        // `exit` runs no destructor of any thread: what is on disk is what a SIGKILL leaves.
        std::process::exit(TEST_STOP_EXIT_CODE);
    }
}

/// Restamps what the fill sampled so far (time series, tracked bodies, VTK collection, state
/// files) by `shift`, s: the fill's samples are taken on the world clock, which starts at
/// `-settle_max_time`; shifted by minus the clock at the fill's end, they run from minus the
/// fill's actual duration to at most 0, where the main phase continues the same clock.
fn restamp_fill(tracker: &mut Tracker, shift: f64, out: &Path) -> Result<(), RunError> {
    for sample in &mut tracker.samples {
        sample.t += shift;
    }
    for row in &mut tracker.track {
        row.t += shift;
    }
    for (t, _) in &mut tracker.pvd {
        *t += shift;
    }
    outputs::restamp_states(out, tracker.frame_index, shift)
}

/// From the settled fill (or the initial state) to the start of the main phase: sleepers,
/// the main clock at 0 and the first sample.
fn start_main_phase(
    scene: &Scene,
    state: &mut RunState,
    out: &Path,
    progress: &Progress,
) -> Result<(), RunError> {
    if !scene.sleepers.is_empty() && state.fill_settled == Some(false) {
        progress.warn(
            &mut state.warnings,
            format!(
                "the sleepers are placed on a bed that has not settled (kinetic energy {:.3e} J)",
                state.fill_kinetic_energy.unwrap_or(f64::NAN)
            ),
        );
    }
    let built = &mut state.built;
    let before = mechanical_energy(built);
    build::place_sleepers(scene, built)?;
    state.tracker.placed_energy += mechanical_energy(built) - before;
    if !scene.sleepers.is_empty() {
        built.world.invalidate_contacts();
        write_shapes(out, scene, built)?;
    }
    // Ids of stones of a fill by height exist only once it has run, and sleepers once placed
    // (docs/scene-format.md): a tracked id that does not exist now never will.
    for &id in &scene.output.track {
        if built.ids.world_of_scene(id as u32).is_none() {
            let stones = built.ids.stones().count();
            progress.warn(
                &mut state.warnings,
                format!(
                    "output.track: body {id} does not exist after the fill ({stones} stones placed); it is not tracked"
                ),
            );
        }
    }
    let built = &mut state.built;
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
    state.phase = Phase::Main(MainPhase {
        step: 0,
        steps_total: (state.duration / h).round() as u64,
        next_sample: scene.output.every.max(h),
    });
    if let Some(every) = state.checkpoint_every {
        state.next_checkpoint = every;
    }
    Ok(())
}

/// The outcome of one step of the loop: `Err` of the outer result stops the run at once (an
/// output could not be written); a [`StepError`] that retries did not cure ends it with the
/// outputs of the last good state.
type Stepped = Result<Result<(), StepError>, RunError>;

/// The progress bar and the figures it shows.
struct Progress {
    bar: ProgressBar,
    started: Instant,
    steps_before: u64,
    duration: f64,
}

impl Progress {
    fn new(quiet: bool, duration: f64, steps_before: u64, started: Instant) -> Self {
        let bar = if quiet {
            ProgressBar::hidden()
        } else {
            let bar = ProgressBar::new(1000);
            bar.set_style(
                ProgressStyle::with_template("{spinner} [{elapsed_precise} ETA {eta}] {bar:30} {msg}")
                    .expect("valid template"),
            );
            bar.set_message(format!("duration {duration} s"));
            bar
        };
        Self {
            bar,
            started,
            steps_before,
            duration,
        }
    }

    /// The fill's own clock: `elapsed` seconds of at most `allowance` (its rows are stamped
    /// once it has ended, so that it ends at t = 0).
    /// Prints `warning` (one line on stderr, also when quiet) and keeps it for the summary.
    fn warn(&self, warnings: &mut Vec<String>, warning: String) {
        self.bar.suspend(|| say(format_args!("warning: {warning}")));
        warnings.push(warning);
    }

    fn filling(&self, elapsed: f64, allowance: f64, built: &Built) {
        self.bar.set_message(format!(
            "filling  {elapsed:.3} s (at most {allowance} s)  KE = {:.3e} J",
            built.world.kinetic_energy()
        ));
        self.bar.tick();
    }

    fn main_sample(&self, t: f64, tracker: &Tracker) {
        let last = tracker.samples.last().expect("just sampled");
        self.bar.set_position((t / self.duration * 1000.0) as u64);
        self.bar.set_message(format!(
            "t = {t:.3} s  {:.0} steps/s  KE = {:.3e} J  porosity = {:.4}",
            (tracker.steps - self.steps_before) as f64 / self.started.elapsed().as_secs_f64(),
            last.kinetic_energy,
            last.porosity
        ));
    }
}

/// The run loop from `state` to the end, then the final outputs. An output that cannot be
/// written (a full disk, a folder gone or read-only) stops the run at once; the error then says
/// whether the last checkpoint is intact.
fn drive(
    scene: &Scene,
    state: RunState,
    integrator: Integrator,
    options: &RunOptions,
) -> Result<Summary, RunError> {
    drive_to_the_end(scene, state, integrator, options).map_err(|e| match e {
        RunError::Output { .. } | RunError::Table(_) => RunError::Unwritable {
            error: Box::new(e),
            checkpoint: last_checkpoint(&options.out_dir),
        },
        other => other,
    })
}

/// What [`RunError::Unwritable`] says of the checkpoint in `dir`: intact (it decodes) and of
/// which time, or missing.
fn last_checkpoint(dir: &Path) -> String {
    let path = dir.join(CHECKPOINT_FILE);
    match std::fs::read(&path) {
        Ok(bytes) => match decode_checkpoint(&bytes) {
            Ok(state) => format!(
                "the last checkpoint, {} (t = {:.6} s), is intact: once the folder can be written, `ballast resume {}` continues from it",
                path.display(),
                state.built.world.time(),
                dir.display()
            ),
            Err(e) => format!("{}: {e}", path.display()),
        },
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            "there is no checkpoint (--checkpoint-every keeps one)".to_owned()
        }
        Err(e) => format!("no checkpoint could be read at {} ({e})", path.display()),
    }
}

fn drive_to_the_end(
    scene: &Scene,
    mut state: RunState,
    mut integrator: Integrator,
    options: &RunOptions,
) -> Result<Summary, RunError> {
    let started = Instant::now();
    let out = &options.out_dir;
    let progress = Progress::new(options.quiet, state.duration, state.tracker.steps, started);
    // The step profile measures each phase (`summary.json`'s `fill_profile` and
    // `main_profile`): two clock readings per stage; the README's fill took 14.25-17.27 s timed
    // against 14.27-17.03 s untimed, in alternate runs (docs/performance.md, 2026-12-18).
    let main_from_start = !matches!(state.phase, Phase::Fill(_));
    integrator.set_profiling(true);
    // Wall time of the fill (when this process ran it to its end) and of the main phase.
    let mut fill_ended = None;
    let ending = loop {
        let filling = matches!(state.phase, Phase::Fill(_));
        let stepped = match state.phase {
            Phase::Done => break Ending::Completed,
            Phase::Fill(mut fill) => fill.step(scene, &mut state, &mut integrator, out, &progress),
            Phase::Main(mut main) => main.step(scene, &mut state, &mut integrator, out, &progress),
        };
        if filling && !matches!(state.phase, Phase::Fill(_)) {
            fill_ended = Some(started.elapsed());
            state.fill_profile = Some(crate::step_profile::PhaseProfile::of(integrator.profile()));
            // The main phase's method and inertia from here on (the fill may have had its own).
            if let Some(main) = build::main_phase_settings(&mut state.built.world, scene) {
                integrator = main;
            }
            // The main phase's profile starts from zero.
            integrator.set_profiling(true);
        }
        if let Err(fault) = stepped? {
            break Ending::Fault(fault);
        }
        if let Some(signal) = stop_requested()
            && !matches!(state.phase, Phase::Done)
        {
            // Between two steps: the state is whole, and a checkpoint of it resumes bitwise.
            let time = state.built.world.time();
            progress.bar.suspend(|| {
                say(format_args!(
                    "{} at t = {time:.6} s: writing a checkpoint and the outputs (a second signal stops at once)",
                    signal.name()
                ))
            });
            write_checkpoint(&mut state, &integrator, out)?;
            pause_if_test_hook_says_so();
            break Ending::Interrupted(signal);
        }
    };
    let stepping = started.elapsed();
    state.fill_wall_time_s = fill_ended.map(|t| t.as_secs_f64());
    state.main_wall_time_s = (stepping - fill_ended.unwrap_or_default()).as_secs_f64();
    if matches!(state.phase, Phase::Fill(_)) {
        // Stopped or interrupted while filling.
        state.fill_profile = Some(crate::step_profile::PhaseProfile::of(integrator.profile()));
    } else {
        state.main_profile = (main_from_start || fill_ended.is_some())
            .then(|| crate::step_profile::PhaseProfile::of(integrator.profile()));
    }
    // Writing the frames and encoding the animation can take longer than a short run: say so,
    // in one line that also reaches a log file (the bar is drawn only on a terminal).
    if !options.quiet {
        progress.bar.suspend(|| {
            say(format_args!(
                "t = {:.6} s reached after {:.1} s of stepping; writing the final outputs (frames, animation, report)",
                state.built.world.time().max(0.0),
                stepping.as_secs_f64()
            ))
        });
    }
    let finished = finish(scene, state, ending, started, out);
    progress.bar.finish_and_clear();
    finished
}

/// The fill: steps at negative times until the bed has settled or the fill time is up,
/// sampling every `output.every`; a fill by target height is topped up with more stones when
/// the settled bed is too low.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
struct FillController {
    next_sample: f64,
    next_check: f64,
    /// Top-up rounds so far.
    rounds: u32,
    /// Filling time the stones need to land (free fall from the highest), s.
    min_fall_time: f64,
}

impl FillController {
    /// Time between two checks of the settle rule, s.
    const CHECK_EVERY: f64 = 0.01;
    /// Most top-up rounds of a fill by target height.
    const MAX_ROUNDS: u32 = 8;
    /// No top-up once the fill clock is past this, s (the new stones would not settle).
    const LAST_ROUND_BEFORE: f64 = -0.2;

    /// Starts the fill clock at `-settle_max_time`.
    fn start(scene: &Scene, fill: &scene::Fill, built: &mut Built) -> Self {
        built.world.set_time(-fill.settle_max_time);
        let highest = built
            .ids
            .stones()
            .map(|i| built.world.states()[i].position.y)
            .fold(0.0, f64::max);
        let min_fall_time = measure::free_fall_time(
            (highest - build::floor_level(built)).max(0.0),
            scene.simulation.gravity.length(),
        );
        Self {
            next_sample: built.world.time(),
            next_check: built.world.time(),
            rounds: 0,
            min_fall_time,
        }
    }

    /// One step of the fill; on the last one, the start of the main phase.
    fn step(
        &mut self,
        scene: &Scene,
        state: &mut RunState,
        integrator: &mut Integrator,
        out: &Path,
        progress: &Progress,
    ) -> Stepped {
        let fill = scene.fill.as_ref().expect("a fill phase has a fill");
        let h = fill.dt;
        if let Err(e) = advance(&mut state.built, integrator, h, &mut state.tracker) {
            return Ok(Err(e));
        }
        let t = state.built.world.time();
        // The allowance is used up at t = 0 (checked every step, so that the fill never runs
        // past 0, where the vibrations start).
        let capped = t > -0.5 * h;
        let finished = if capped {
            true
        } else {
            t >= self.next_check
                && self.check(scene, fill, &mut state.built, &mut state.tracker.placed_energy, t)?
        };
        // The state at the end of the fill is the main phase's first sample (t = 0).
        if !finished && t >= self.next_sample - 1e-12 {
            sample(scene, &state.built, &mut state.tracker, "fill", out)?;
            self.next_sample += scene.output.every.max(h);
        }
        progress.filling(t + fill.settle_max_time, fill.settle_max_time, &state.built);
        state.phase = Phase::Fill(*self);
        if finished {
            state.fill_time = t + fill.settle_max_time;
            let kinetic_energy = state.built.world.kinetic_energy();
            let settled = measure::is_settled(
                kinetic_energy,
                fill.settle_kinetic_energy,
                state.fill_time,
                self.min_fall_time,
            );
            state.fill_settled = Some(settled);
            state.fill_kinetic_energy = Some(kinetic_energy);
            if !settled {
                let cap = match state.max_fill_time {
                    Some(cap) if cap <= fill.settle_max_time => "--max-fill-time",
                    _ => "fill.settle_max_time",
                };
                progress.warn(
                    &mut state.warnings,
                    format!(
                        "the fill was cut at {} s ({cap}) before the bed settled: kinetic energy \
                         {kinetic_energy:.3e} J, settled below {:.3e} J (fill.settle_kinetic_energy)",
                        fill.settle_max_time, fill.settle_kinetic_energy
                    ),
                );
            }
            restamp_fill(&mut state.tracker, -t, out)?;
            state.built.world.set_time(0.0);
            integrator.restart();
            start_main_phase(scene, state, out, progress)?;
        } else if state.checkpoint_due(t, 0.0) {
            write_checkpoint(state, integrator, out)?;
        }
        Ok(Ok(()))
    }

    /// The settle rule at time `t`: whether the fill is finished. A bed at rest before the
    /// stones have had time to fall is not settled; a fill by height whose settled bed is too
    /// low gets more stones (up to [`Self::MAX_ROUNDS`] times, their energy added to
    /// `placed_energy`) and goes on.
    fn check(
        &mut self,
        scene: &Scene,
        fill: &scene::Fill,
        built: &mut Built,
        placed_energy: &mut f64,
        t: f64,
    ) -> Result<bool, RunError> {
        self.next_check += Self::CHECK_EVERY;
        let elapsed = t + fill.settle_max_time;
        let settled = measure::is_settled(
            built.world.kinetic_energy(),
            fill.settle_kinetic_energy,
            elapsed,
            self.min_fall_time,
        );
        if !settled {
            return Ok(false);
        }
        if let scene::FillTarget::Height(target) = fill.target {
            let (mean_size, width) = measure::surface_scales(scene);
            let height = measure::bed_height(built, mean_size, width);
            if height < target && self.rounds < Self::MAX_ROUNDS && t < Self::LAST_ROUND_BEFORE {
                self.rounds += 1;
                let missing = ((target - height) / target * fill.estimated_count as f64).ceil() as usize;
                let before = mechanical_energy(built);
                build::add_stones(scene, built, missing.max(1), height + fill.grading.largest())?;
                *placed_energy += mechanical_energy(built) - before;
                self.min_fall_time =
                    elapsed + measure::free_fall_time(height, scene.simulation.gravity.length());
                built.world.invalidate_contacts();
                return Ok(false);
            }
        }
        Ok(true)
    }
}

/// The main phase: `steps_total` steps of `h`, the clock at `step * h`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
struct MainPhase {
    step: u64,
    steps_total: u64,
    next_sample: f64,
}

impl MainPhase {
    /// One step of the main phase, or its end.
    fn step(
        &mut self,
        scene: &Scene,
        state: &mut RunState,
        integrator: &mut Integrator,
        out: &Path,
        progress: &Progress,
    ) -> Stepped {
        if self.step >= self.steps_total {
            state.phase = Phase::Done;
            return Ok(Ok(()));
        }
        let h = scene.simulation.dt;
        if let Err(e) = advance(&mut state.built, integrator, h, &mut state.tracker) {
            return Ok(Err(e));
        }
        self.step += 1;
        // The clock of the main phase is step * h (no accumulated round-off).
        let t = self.step as f64 * h;
        state.built.world.set_time(t);
        if t >= self.next_sample - 1e-9 * h || self.step == self.steps_total {
            sample(scene, &state.built, &mut state.tracker, "main", out)?;
            self.next_sample += scene.output.every.max(h);
            progress.main_sample(t, &state.tracker);
            if state.tracker.samples.len().is_multiple_of(50) {
                write_timeseries(out, &state.tracker.samples)?;
            }
        }
        state.phase = Phase::Main(*self);
        if self.step < self.steps_total && state.checkpoint_due(t, 1e-9 * h) {
            write_checkpoint(state, integrator, out)?;
        }
        Ok(Ok(()))
    }
}

/// How the run loop ended.
enum Ending {
    /// At the end of the main phase.
    Completed,
    /// On a numerical fault that retries did not cure.
    Fault(StepError),
    /// On a signal, with a checkpoint written.
    Interrupted(StopSignal),
}

/// The end of a run, completed, stopped by a fault or interrupted: the summary, the final
/// outputs and `summary.json`.
fn finish(
    scene: &Scene,
    state: RunState,
    ending: Ending,
    started: Instant,
    out: &Path,
) -> Result<Summary, RunError> {
    let RunState {
        built,
        tracker,
        fill_time,
        fill_porosity,
        fill_settled,
        fill_kinetic_energy,
        warnings,
        scene_path,
        fill_wall_time_s,
        main_wall_time_s,
        fill_profile,
        main_profile,
        ..
    } = state;
    let outputs_started = Instant::now();
    let time = built.world.time();
    let status = match &ending {
        Ending::Fault(e) => format!("stopped: {}", describe_fault(e, &built.ids)),
        Ending::Interrupted(signal) => format!("interrupted: {} at t = {time:.6} s", signal.name()),
        Ending::Completed => String::from("completed"),
    };
    // The final outputs first, so that the wall time includes writing them (the animation's
    // encoding can take longer than a short run); only summary.json and the pages come after.
    crate::settings::RunSettings::of(scene).write(out)?;
    outputs::write_final_outputs(scene, &built, &tracker.samples, &tracker.track, &tracker.pvd, out)?;
    // A sleeper under a cyclic load: its settlement cycle by cycle.
    let load_cycle = scene.sleepers.iter().find_map(|s| match &s.drive {
        scene::SleeperDrive::Free { load_cycle, .. } => *load_cycle,
        _ => None,
    });
    if let Some(load) = load_cycle {
        let rows = crate::settlement::per_cycle(&tracker.samples, &load);
        crate::settlement::write_settlement(out, &rows)?;
    }
    let last = tracker.samples.last().cloned();
    let mut warnings = warnings;
    if let Some(seen) = tracker
        .max_overlap
        .as_ref()
        .filter(|o| o.share > ballast_integrate::OVERLAP_WARNING_SHARE)
    {
        let warning = format!(
            "bodies {} and {} overlapped by {:.1} % of the smaller one's area at t = {:.6} s, \
             more than the {:.0} % a vertex-to-edge contact of depth below d leaves: they may \
             have passed through each other (summary.json max_overlap; docs/near-level.md)",
            seen.bodies[0],
            seen.bodies[1],
            100.0 * seen.share,
            seen.t,
            100.0 * ballast_integrate::OVERLAP_WARNING_SHARE
        );
        say(format_args!("warning: {warning}"));
        warnings.push(warning);
    }
    if tracker.late_arrivals > 0 {
        warnings.push(format!(
            "{} contact(s) arrived within one step even at an eighth of dt: their force started a \
             step late, and an impact may have rebounded livelier than its restitution; a smaller \
             dt avoids it (summary.json late_arrivals; docs/dynamics.md, section 9)",
            tracker.late_arrivals
        ));
    }
    let summary = Summary {
        scene: scene_path,
        bodies: built.ids.scene_of_world.iter().filter(|s| s.is_some()).count(),
        stones: built.ids.stones().count(),
        steps: tracker.steps,
        sim_time: built.world.time().max(0.0),
        fill_time,
        wall_time_s: started.elapsed().as_secs_f64(),
        fill_wall_time_s,
        main_wall_time_s,
        output_wall_time_s: outputs_started.elapsed().as_secs_f64(),
        fill_porosity,
        fill_settled,
        fill_kinetic_energy,
        warnings,
        final_porosity: last.as_ref().map_or(f64::NAN, |s| s.porosity),
        final_bed_height: last.as_ref().map_or(f64::NAN, |s| s.bed_height),
        max_penetration: tracker.max_penetration,
        max_overlap: tracker.max_overlap.as_ref().map_or(0.0, |o| o.share),
        max_overlap_at: tracker.max_overlap.clone(),
        newton_iterations_total: tracker.newton,
        force_evaluations_total: tracker.evaluations,
        max_contacts: tracker.max_contacts,
        lost_bodies: lost_bodies(scene, &built),
        retries: tracker.retries,
        late_arrivals: tracker.late_arrivals,
        sleeper_settlement: last.as_ref().and_then(|s| s.sleeper_settlement),
        integrator: match scene.simulation.integrator {
            scene::Integrator::Park => "park".into(),
            scene::Integrator::Explicit => "explicit".into(),
        },
        jacobian: format!("{:?}", scene.simulation.jacobian).to_lowercase(),
        dt: scene.simulation.dt,
        dt_auto: scene.simulation.dt_is_auto,
        fill_method: scene
            .fill
            .as_ref()
            .map(|_| build::fill_method_of(scene).to_string()),
        fill_dt: scene.fill.as_ref().map(|f| f.dt),
        fill_profile,
        main_profile,
        threads: rayon::current_num_threads(),
        seed: scene.simulation.seed,
        status,
    };
    let json = serde_json::to_vec_pretty(&summary).map_err(|e| output_error(out, e))?;
    let path = out.join("summary.json");
    write_atomic(&path, &json).map_err(|e| output_error(&path, e))?;
    crate::report::write_pages(out)?;
    match ending {
        Ending::Fault(e) => Err(RunError::Fault(describe_fault(&e, &built.ids), out.to_path_buf())),
        Ending::Interrupted(signal) => Err(RunError::Interrupted {
            signal,
            time,
            dir: out.to_path_buf(),
        }),
        Ending::Completed => Ok(summary),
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

/// Kinetic plus potential energy of the dynamic bodies, J.
fn mechanical_energy(built: &Built) -> f64 {
    built.world.kinetic_energy() + built.world.potential_energy()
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
    tracker.late_arrivals += report.late_arrivals as u64;
    tracker.max_contacts = tracker.max_contacts.max(built.world.elements().len());
    let evaluation = integrator.last_evaluation();
    // Work of driven bodies on the rest, and of applied loads and exciters (rectangle rule).
    tracker.energy_input += measure::external_power(&built.world, evaluation) * h;
    for f in &evaluation.contact_forces {
        tracker.max_penetration = tracker.max_penetration.max(f.depth);
    }
    Ok(())
}

/// Stones outside the box: left of the left wall, right of the right wall or below the floor
/// (walls `wall_thickness` thick).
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

/// One sample: a row of the time series, the tracked bodies and, with frames or VTK, the
/// state files of this sample.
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
    let evaluation = outputs::current_evaluation(built, scene.simulation.dt);
    let (columns, bed_height) = measure::bed_region(scene, built);
    let porosity = if scene.fill.is_some() {
        porosity_in(&columns, &measure::stone_vertices(built))
    } else {
        f64::NAN
    };
    let contacts = measure::contact_statistics(world, &evaluation);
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
    let sleeper_load = (!tracker.sleeper_rest.is_empty()).then(|| {
        tracker
            .sleeper_rest
            .iter()
            .map(|&(i, _)| -world.bodies()[i].load_at(t).y)
            .sum::<f64>()
    });
    let reactions: Vec<(f64, f64)> = tracker
        .sleeper_rest
        .iter()
        .map(|&(i, _)| world.guide_reaction(i, &evaluation).unwrap_or((0.0, 0.0)))
        .collect();
    let stored = world.kinetic_energy() + world.potential_energy() + world.elastic_energy(&evaluation);
    let overlap = ballast_integrate::largest_overlap(world);
    if let Some(o) = overlap
        && tracker
            .max_overlap
            .as_ref()
            .is_none_or(|seen| o.share > seen.share)
    {
        let refs = outputs::body_refs(scene, built);
        tracker.max_overlap = Some(OverlapSeen {
            share: o.share,
            area: o.area,
            t,
            bodies: [o.bodies.0, o.bodies.1].map(|i| refs[i as usize].to_string()),
        });
    }
    tracker.samples.push(Sample {
        t,
        phase: phase.to_string(),
        kinetic_energy: world.kinetic_energy(),
        porosity,
        bed_height,
        contacts: contacts.active,
        coordination: contacts.coordination,
        sliding_fraction: contacts.sliding_fraction,
        max_penetration: contacts.max_penetration,
        max_overlap: overlap.map_or(0.0, |o| o.share),
        box_x,
        box_y,
        sleeper_settlement,
        sleeper_load,
        guide_force_x: crate::rows::PerSleeper(reactions.iter().map(|r| r.0).collect()),
        guide_moment: crate::rows::PerSleeper(reactions.iter().map(|r| r.1).collect()),
        dissipated_energy: tracker.initial_energy + tracker.placed_energy + tracker.energy_input - stored,
        steps: tracker.steps,
    });
    for &id in &scene.output.track {
        if let Some(i) = built.ids.world_of_scene(id as u32) {
            let s = &world.states()[i];
            tracker.track.push(TrackRow {
                t,
                id,
                x: s.position.x,
                y: s.position.y,
                angle: s.angle,
                vx: s.velocity.x,
                vy: s.velocity.y,
                omega: s.angular_velocity,
            });
        }
    }
    if scene.output.frames || scene.output.vtk {
        outputs::write_state(out, scene, built, &evaluation, tracker.frame_index)?;
    }
    if scene.output.vtk {
        let name = outputs::write_vtk_frame(out, built, &evaluation, tracker.frame_index)?;
        tracker.pvd.push((t, name));
    }
    tracker.frame_index += 1;
    Ok(())
}
