//! The `ballast` program: `run` a scene, `check` it without running, `render` saved output,
//! `study` a sweep of runs.
//!
//! Errors are reported in one line (`file:line:column: key ...: what is wrong` for scenes) with
//! exit code 2 for bad input and 1 for a run that stopped on a numerical fault (its outputs up
//! to the last good state are written).

use ballast_cli::run::{self, RunOptions};
use ballast_cli::scene::{self, Scene};
use ballast_cli::study;
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "ballast",
    version,
    about = "2D DEM simulator of railway track ballast"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene and write its outputs.
    Run {
        /// The scene file (TOML).
        scene: PathBuf,
        /// Output directory (default: out/<scene name>). A run owns it: a directory holding
        /// another run's outputs is refused unless --force.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Clear another run's outputs from the output directory first (only the files ballast
        /// writes; anything else there is left alone).
        #[arg(long)]
        force: bool,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        #[command(flatten)]
        limits: RunLimits,
    },
    /// Continue a run from the checkpoint in its output directory.
    Resume {
        /// The output directory of the interrupted run.
        dir: PathBuf,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Validate a scene and print what it would build, without running it.
    Check {
        /// The scene file (TOML).
        scene: PathBuf,
    },
    /// Make the pictures (frames, force chains, GIF) from a run's saved output.
    Render {
        /// The output directory of a run.
        dir: PathBuf,
        /// Colour by contact force instead of speed.
        #[arg(long)]
        force: bool,
        /// Also write an animated GIF.
        #[arg(long)]
        gif: bool,
    },
    /// Run a parameter study: every run of a sweep over scene keys and seeds, in parallel,
    /// gathered into study.csv, study_summary.csv and plots (docs/studies.md). A rerun skips
    /// finished runs and resumes checkpointed ones. The run limits (--duration,
    /// --max-fill-time, --checkpoint-every, --max-output) apply to every run, as `ballast run`
    /// takes them; --checkpoint-every overrides the study file's `checkpoint_every`.
    #[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
    Study {
        #[command(subcommand)]
        action: Option<StudyAction>,
        /// The study file (TOML).
        #[arg(required = true)]
        study: Option<PathBuf>,
        /// Output directory (default: the study file's `out`, else out/<study file name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Runs at once; each run gets cores / jobs threads (at least 1).
        #[arg(long, default_value_t = 1)]
        jobs: usize,
        /// No progress display.
        #[arg(long)]
        quiet: bool,
        #[command(flatten)]
        limits: RunLimits,
        /// Most bytes of output all the runs together may be expected to write (default: the
        /// study file's `max_study_output`, else 2e10).
        #[arg(long, allow_negative_numbers = true, value_name = "BYTES")]
        max_study_output: Option<f64>,
        /// Rerun the runs that failed in an earlier invocation.
        #[arg(long)]
        retry_failed: bool,
        /// Write the run folders and a Slurm job-array script (DIR/slurm.sh, one task per run)
        /// and submit it with sbatch, instead of running here.
        #[arg(long)]
        slurm: bool,
        #[command(flatten)]
        slurm_options: Box<study::SlurmOptions>,
    },
}

#[derive(Subcommand)]
enum StudyAction {
    /// Regather a study's tables and plots from its output directory, without running.
    Collect {
        /// The study's output directory.
        dir: PathBuf,
    },
    /// Say how many of a study's runs are done, running, failed, pending (writes nothing).
    Status {
        /// The study's output directory.
        dir: PathBuf,
    },
}

/// The limits a run takes from the command line (of `ballast run`, and of every run of a
/// `ballast study`).
#[derive(clap::Args)]
struct RunLimits {
    /// Override the scene's main-phase duration, s. Every default derived from the
    /// duration follows: a vibration's `stop`, `output.every` (duration / 100), and the
    /// automatic step of a scene without contacts.
    #[arg(long, allow_negative_numbers = true)]
    duration: Option<f64>,
    /// Cap the fill's settling time, s (a quick look at a scene, or CI).
    #[arg(long, allow_negative_numbers = true)]
    max_fill_time: Option<f64>,
    /// Write a checkpoint (DIR/checkpoint.bin, atomically) every this many seconds of
    /// simulated time; `ballast resume DIR` continues from it (a study resumes its runs from
    /// theirs; for a study this overrides the study file's `checkpoint_every`).
    #[arg(long, allow_negative_numbers = true)]
    checkpoint_every: Option<f64>,
    /// Most bytes of output a run may be expected to write (default: the scene's
    /// `output.max_bytes`, 2e9); `ballast check` prints the estimate.
    #[arg(long, allow_negative_numbers = true, value_name = "BYTES")]
    max_output: Option<f64>,
}

impl RunLimits {
    /// Refuses a `--duration`, `--max-fill-time` or `--checkpoint-every` that is not a positive
    /// number of seconds, and a `--max-output` that is not a positive number of bytes.
    fn check(&self) -> Result<(), ExitCode> {
        for (flag, value) in [
            ("--duration", self.duration),
            ("--max-fill-time", self.max_fill_time),
            ("--checkpoint-every", self.checkpoint_every),
        ] {
            if let Some(d) = value
                && !(d.is_finite() && d > 0.0)
            {
                eprintln!("error: {flag}: must be a positive number of seconds, got {d}");
                return Err(ExitCode::from(2));
            }
        }
        check_bytes("--max-output", self.max_output)
    }
}

/// Refuses a byte limit that is not a positive number.
fn check_bytes(flag: &str, value: Option<f64>) -> Result<(), ExitCode> {
    if let Some(bytes) = value
        && !(bytes.is_finite() && bytes > 0.0)
    {
        eprintln!("error: {flag}: must be a positive number of bytes, got {bytes}");
        return Err(ExitCode::from(2));
    }
    Ok(())
}

fn load(path: &Path, duration: Option<f64>) -> Result<Scene, ExitCode> {
    scene::load_scene_with_duration(path, duration).map_err(|e| {
        eprintln!("error: {e}");
        ExitCode::from(2)
    })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Run {
            scene: path,
            out,
            force,
            quiet,
            limits,
        } => {
            if let Err(code) = limits.check() {
                return code;
            }
            let scene = match load(&path, limits.duration) {
                Ok(s) => s,
                Err(code) => return code,
            };
            // Before anything is written: a run that would fill a disk is refused.
            let estimate = ballast_cli::outputs::estimate_output(&scene, limits.max_fill_time);
            let (limit, source) = match limits.max_output {
                Some(bytes) => (bytes, "--max-output"),
                None => (scene.output.max_bytes, "output.max_bytes"),
            };
            if estimate.bytes > limit {
                eprintln!(
                    "error: {}: the run would write {}, more than the limit of {} ({source}); \
                     sample less often (output.every), drop frames or vtk, or raise the limit with \
                     [output] max_bytes or --max-output BYTES",
                    path.display(),
                    estimate.describe(),
                    ballast_cli::outputs::human_bytes(limit),
                );
                return ExitCode::from(2);
            }
            scene::warnings::print_warnings(&scene);
            let stem = path
                .file_stem()
                .map_or("run".into(), |s| s.to_string_lossy().into_owned());
            let out_dir = out.unwrap_or_else(|| PathBuf::from("out").join(stem));
            let threads = scene.simulation.threads;
            let pool = match rayon::ThreadPoolBuilder::new().num_threads(threads).build() {
                Ok(p) => p,
                Err(e) => {
                    eprintln!("error: {}: key `simulation.threads`: {e}", path.display());
                    return ExitCode::from(2);
                }
            };
            if let Err(e) = ballast_cli::outputs::claim_output_dir(&out_dir, force) {
                eprintln!("error: {e}");
                return ExitCode::from(2);
            }
            if let Err(code) = install_stop_handlers() {
                return code;
            }
            let options = RunOptions {
                out_dir: out_dir.clone(),
                quiet,
                duration: limits.duration,
                max_fill_time: limits.max_fill_time,
                checkpoint_every: limits.checkpoint_every,
            };
            report(
                &path,
                &out_dir,
                quiet,
                pool.install(|| run::run(&scene, &path, &options)),
            )
        }
        Command::Resume { dir, quiet } => {
            if !dir.is_dir() {
                let what = if dir.exists() {
                    "not a directory"
                } else {
                    "no such output directory"
                };
                eprintln!("error: {}: {what}", dir.display());
                return ExitCode::from(2);
            }
            let checkpoint = dir.join(run::CHECKPOINT_FILE);
            if !checkpoint.exists() {
                eprintln!(
                    "error: {}: no checkpoint (run with --checkpoint-every)",
                    checkpoint.display()
                );
                return ExitCode::from(2);
            }
            if let Err(code) = install_stop_handlers() {
                return code;
            }
            // The thread count does not change the numbers; use all cores.
            match run::resume(&dir, quiet) {
                Err(e @ run::RunError::Checkpoint { .. }) => {
                    eprintln!("error: {e}");
                    ExitCode::from(2)
                }
                result => report(&checkpoint, &dir, quiet, result),
            }
        }
        Command::Study {
            action,
            study,
            out,
            jobs,
            quiet,
            limits,
            max_study_output,
            retry_failed,
            slurm,
            slurm_options,
        } => {
            if let Err(code) = limits
                .check()
                .and_then(|()| check_bytes("--max-study-output", max_study_output))
            {
                return code;
            }
            let options = study::StudyOptions {
                out,
                jobs,
                quiet,
                duration: limits.duration,
                max_fill_time: limits.max_fill_time,
                checkpoint_every: limits.checkpoint_every,
                max_output: limits.max_output,
                max_study_output,
                retry_failed,
                program: None,
            };
            if slurm {
                return slurm_command(study.as_deref(), &options, &slurm_options);
            }
            study_command(action, study, &options)
        }
        Command::Check { scene: path } => {
            let scene = match load(&path, None) {
                Ok(s) => s,
                Err(code) => return code,
            };
            print_check(&path, &scene);
            scene::warnings::print_warnings(&scene);
            ExitCode::SUCCESS
        }
        Command::Render { dir, force, gif } => {
            match ballast_cli::replay::render_directory(&dir, force, gif)
                .and_then(|n| ballast_cli::report::write_pages(&dir).map(|()| n))
            {
                Ok(n) => {
                    println!("{n} frames in {}", dir.join("frames").display());
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(2)
                }
            }
        }
    }
}

/// `ballast study FILE --slurm`: the folders and the batch script, submitted unless
/// `--dry-run`.
fn slurm_command(
    file: Option<&Path>,
    options: &study::StudyOptions,
    slurm: &study::SlurmOptions,
) -> ExitCode {
    let Some(file) = file else {
        eprintln!("error: --slurm: give the study file");
        return ExitCode::from(2);
    };
    match study::submit(file, options, slurm) {
        Ok(s) => {
            println!(
                "{}: {} array tasks ({} runs already finished){}",
                s.script.display(),
                s.tasks,
                s.finished,
                s.sbatch.map_or(" written (--dry-run)".to_owned(), |out| format!(
                    "; sbatch: {out}"
                ))
            );
            ExitCode::SUCCESS
        }
        Err(e) => study_failure(e),
    }
}

/// Prints a study's error; exit code 2 for bad input, 1 for a file that could not be written.
fn study_failure(e: study::StudyError) -> ExitCode {
    eprintln!("error: {e}");
    ExitCode::from(match e {
        study::StudyError::Input(_) => 2,
        study::StudyError::Output { .. } => 1,
    })
}

/// `ballast study FILE` or `ballast study collect DIR`: exit 2 for bad input (nothing
/// written), 1 when a run failed or a file could not be written.
fn study_command(
    action: Option<StudyAction>,
    file: Option<PathBuf>,
    options: &study::StudyOptions,
) -> ExitCode {
    let failed = study_failure;
    if let Some(StudyAction::Status { dir }) = &action {
        return match study::status(dir) {
            Ok(counts) => {
                let total: usize = counts.iter().map(|(_, n)| n).sum();
                let parts: Vec<String> = counts.iter().map(|(s, n)| format!("{n} {}", s.word())).collect();
                println!("{}: {total} runs: {}", dir.display(), parts.join(", "));
                ExitCode::SUCCESS
            }
            Err(e) => failed(e),
        };
    }
    if let Some(StudyAction::Collect { dir }) = action {
        return match study::collect(&dir) {
            Ok(g) => {
                println!(
                    "{}: {} runs ({} completed, {} failed, {} unfinished); {} plots",
                    dir.display(),
                    g.runs,
                    g.completed,
                    g.failed,
                    g.unfinished,
                    g.plots.len()
                );
                ExitCode::SUCCESS
            }
            Err(e) => failed(e),
        };
    }
    let file = file.expect("clap requires the study file");
    match study::run_study(&file, options) {
        Ok(r) => {
            if !options.quiet {
                println!(
                    "{}: {} runs ({} skipped as finished, {} completed now, {} failed, {} interrupted; {} threads each) in {:.1} s; study.csv, study_summary.csv and plots/ in {}",
                    file.display(),
                    r.total,
                    r.skipped,
                    r.completed,
                    r.failed,
                    r.interrupted,
                    r.threads,
                    r.wall_time_s,
                    r.dir.display()
                );
            }
            if r.failed > 0 {
                eprintln!(
                    "error: {} of {} runs failed (their run.log and status.json say why); rerun with --retry-failed",
                    r.failed, r.total
                );
                ExitCode::from(1)
            } else {
                ExitCode::SUCCESS
            }
        }
        Err(e) => failed(e),
    }
}

fn report(path: &Path, out_dir: &Path, quiet: bool, result: Result<run::Summary, run::RunError>) -> ExitCode {
    use std::io::Write;
    // The run is over and its outputs are written: a closed stdout or stderr (`| head`) must not
    // turn it into a panic, so write errors are ignored here (`run::say` on stderr).
    match result {
        Ok(summary) => {
            if !quiet {
                let _ = writeln!(
                    std::io::stdout().lock(),
                    "{}: {} bodies, {} steps, {:.3} s simulated in {:.1} s; porosity {:.4} -> {:.4}; outputs in {}",
                    path.display(),
                    summary.bodies,
                    summary.steps,
                    summary.sim_time,
                    summary.wall_time_s,
                    summary.fill_porosity,
                    summary.final_porosity,
                    out_dir.display()
                );
            }
            ExitCode::SUCCESS
        }
        Err(e @ run::RunError::Interrupted { signal, .. }) => {
            // Not an error: the line says where the outputs are and how to continue.
            run::say(format_args!("{e}"));
            ExitCode::from(signal.exit_code())
        }
        Err(e) => {
            run::say(format_args!("error: {}: {e}", path.display()));
            ExitCode::from(1)
        }
    }
}

/// SIGINT and SIGTERM stop a run between two steps with a checkpoint (`run::install_stop_handlers`).
fn install_stop_handlers() -> Result<(), ExitCode> {
    run::install_stop_handlers().map_err(|e| {
        eprintln!("error: cannot install the handlers of SIGINT and SIGTERM: {e}");
        ExitCode::from(1)
    })
}

fn print_check(path: &Path, scene: &Scene) {
    println!("{}: valid", path.display());
    if let Some(d) = &scene.description {
        println!("  {d}");
    }
    println!(
        "  materials: {}",
        scene
            .materials
            .iter()
            .map(|m| m.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    if let Some(c) = &scene.container {
        println!(
            "  box: {} x {} m, walls {} m{}",
            c.width,
            c.height,
            c.wall_thickness,
            c.vibration.map_or(String::new(), |v| format!(
                ", vibration {:?} {} mm at {} Hz (peak {:.0} m/s^2)",
                v.mode,
                v.amplitude * 1e3,
                v.frequency,
                v.peak_acceleration()
            ))
        );
    }
    println!(
        "  explicit bodies: {}, sleepers: {}",
        scene.bodies.len(),
        scene.sleepers.len()
    );
    if let Some(f) = &scene.fill {
        println!(
            "  fill: {:?}, about {} stones of mean size {:.1} mm",
            f.method,
            f.estimated_count,
            f.grading.mean_size() * 1e3
        );
    }
    match scene::stiffest_contact(scene) {
        Some(c) => {
            println!(
                "  stiffest contact: omega = {:.1} rad/s ({:.1} Hz), zeta = {:.3}",
                c.omega,
                c.omega / std::f64::consts::TAU,
                c.damping_ratio
            );
            println!("  stiffest pair: {}", c.description);
            println!("  explicit stability limit: {:.3e} s", c.critical_step);
            println!(
                "  chosen step: {:.3e} s ({}; h omega = {:.3}), {}",
                scene.simulation.dt,
                if scene.simulation.dt_is_auto {
                    "auto"
                } else {
                    "given"
                },
                scene.simulation.dt * c.omega,
                method_label(scene.simulation.integrator, scene.simulation.jacobian)
            );
        }
        None => println!("  no contact can occur; step {:.3e} s", scene.simulation.dt),
    }
    if let Some(why) = scene::auto_step_explanation(scene) {
        println!("    {why}");
    }
    if let Some(c) = scene::stiffest_contact(scene)
        && scene.simulation.integrator == scene::Integrator::Explicit
    {
        print_dashpot_fit(&c, scene.simulation.dt);
    }
    let halvings = scene.simulation.max_halvings;
    let shortest = scene.simulation.dt / f64::from(1u32 << halvings);
    match scene.simulation.step_control {
        scene::StepControl::Adaptive => println!(
            "  step control: adaptive, substeps from {:.3e} s (dt / 2^{halvings}) to dt; a retried step stays \
             subdivided until calm",
            shortest
        ),
        scene::StepControl::Retry => println!(
            "  step control: retry, a failed step is retried as halves down to {:.3e} s (dt / 2^{halvings})",
            shortest
        ),
    }
    if let Some(f) = &scene.fill {
        // The fill's frequency with its own inertia (`[fill] density_scaling`).
        let omega = scene::stiffest_contact_with_scaling(scene, f.density_scaling).map_or(0.0, |c| c.omega);
        println!(
            "  fill step: {:.3e} s ({}; h omega = {:.3}), {}{}",
            f.dt,
            if f.dt_is_auto { "auto" } else { "given" },
            f.dt * omega,
            method_label(f.integrator, f.jacobian),
            if f.density_scaling == 1.0 {
                String::new()
            } else {
                format!(", density scaling {}", f.density_scaling)
            }
        );
    }
    println!(
        "  steps: {} for {} s",
        (scene.simulation.duration / scene.simulation.dt).round(),
        scene.simulation.duration
    );
    let estimate = ballast_cli::outputs::estimate_output(scene, None);
    println!(
        "  expected output: {}{}",
        estimate.describe(),
        if estimate.bytes > scene.output.max_bytes {
            format!(
                "; more than output.max_bytes ({}): `ballast run` refuses it",
                ballast_cli::outputs::human_bytes(scene.output.max_bytes)
            )
        } else {
            String::new()
        }
    );
}

/// The explicit step's refit of the stiffest contact's dashpot (`World::fit_dashpots_to_step`),
/// and a warning when the step is too large for the restitution asked.
fn print_dashpot_fit(contact: &scene::ContactFrequency, dt: f64) {
    let Some(fit) = scene::explicit_dashpot_fit(contact, dt) else {
        return;
    };
    println!(
        "  dashpots: fitted to the explicit step (docs/dynamics.md, section 7): the stiffest pair's \
         restitution {} at h omega = {:.3} of its dashpot's mass takes zeta = {:.4} (the continuous law's {:.4})",
        fit.restitution, fit.h_omega, fit.fitted_damping_ratio, fit.continuous_damping_ratio
    );
    if !fit.reached {
        println!(
            "  warning: at this step the explicit method cannot damp an impact to restitution {}: it \
             rebounds with {:.3} whatever the dashpot; a smaller dt (or dt = \"auto\") gives the restitution asked",
            fit.restitution, fit.achieved_restitution
        );
    }
}

/// "Explicit integrator", or "Park integrator, Block Jacobian" (the Jacobian only where it is
/// used).
fn method_label(integrator: scene::Integrator, jacobian: scene::Jacobian) -> String {
    match integrator {
        scene::Integrator::Explicit => "Explicit integrator".into(),
        scene::Integrator::Park => format!("Park integrator, {jacobian:?} Jacobian"),
    }
}
