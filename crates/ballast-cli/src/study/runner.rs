//! Running a study: plan and validate every run, claim the output directory, then a pool of
//! `--jobs` child processes of this program (`ballast run` or `ballast resume` on each run's
//! folder, `--quiet`), with one progress line for the whole study.
//!
//! A child process per run isolates the runs (a fault or a crash ends one run, not the study)
//! and makes resuming and signals those of `ballast run`: a run killed with the study leaves
//! its checkpoint (with `--checkpoint-every`), which the next `ballast study` resumes.

use super::lock::{self, StudyLock};
use super::spec::{PlannedRun, StudySpec};
use super::{
    LOG_FILE, MANIFEST_FILE, Manifest, ManifestAxis, ManifestRun, RUNS_FOLDER, RunState, RunStatus,
    SCENE_FILE, StudyError, io_error, summary_status,
};
use crate::atomic::write_atomic;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Options of `ballast study`.
#[derive(Debug, Clone, Default)]
pub struct StudyOptions {
    /// Output directory (default: the study file's `out`, else `out/<study file stem>`).
    pub out: Option<PathBuf>,
    /// Runs at once (at least 1).
    pub jobs: usize,
    /// No progress display and no closing line.
    pub quiet: bool,
    /// `--duration` for every run, s.
    pub duration: Option<f64>,
    /// `--max-fill-time` for every run, s.
    pub max_fill_time: Option<f64>,
    /// `--checkpoint-every` for every run, s (overrides the study file's `checkpoint_every`).
    pub checkpoint_every: Option<f64>,
    /// `--max-output` for every run, B (default: each run's `output.max_bytes`).
    pub max_output: Option<f64>,
    /// Most bytes all the runs together may be expected to write, B (overrides the study
    /// file's `max_study_output`).
    pub max_study_output: Option<f64>,
    /// Rerun the runs that failed before.
    pub retry_failed: bool,
    /// The program to run for each run (default: this executable).
    pub program: Option<PathBuf>,
}

/// What a study run did.
#[derive(Debug, Clone, Default)]
pub struct StudyReport {
    /// The output directory.
    pub dir: PathBuf,
    /// Runs of the study.
    pub total: usize,
    /// Runs finished before (skipped).
    pub skipped: usize,
    /// Runs completed by this invocation.
    pub completed: usize,
    /// Runs that failed (now or before, unless retried).
    pub failed: usize,
    /// Runs left interrupted.
    pub interrupted: usize,
    /// Threads of each run.
    pub threads: usize,
    /// Wall time of this invocation, s.
    pub wall_time_s: f64,
}

/// What to do with an existing run folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Action {
    /// Finished: nothing.
    Skip,
    /// Failed before and not retried.
    KeepFailed,
    /// Continue from its checkpoint.
    Resume,
    /// Run from the start (clearing outputs of an earlier attempt).
    Start,
}

/// The output directory of a study: `--out`, else the file's `out`, else `out/<stem>`.
pub fn output_dir(spec: &StudySpec, options: &StudyOptions) -> PathBuf {
    options
        .out
        .clone()
        .or_else(|| spec.out.clone())
        .unwrap_or_else(|| {
            let stem = spec
                .file
                .file_stem()
                .map_or("study".into(), |s| s.to_string_lossy().into_owned());
            PathBuf::from("out").join(stem)
        })
}

/// Threads per run so that `jobs x threads` fits the machine's cores.
pub fn threads_per_run(jobs: usize) -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    (cores / jobs.max(1)).max(1)
}

/// `ballast study FILE`: validates every run, runs those not finished, and gathers.
pub fn run_study(file: &Path, options: &StudyOptions) -> Result<StudyReport, StudyError> {
    let started = Instant::now();
    if options.jobs == 0 {
        return Err(StudyError::Input("--jobs: must be at least 1".into()));
    }
    let spec = StudySpec::load(file, options.duration)?;
    let threads = threads_per_run(options.jobs);
    let runs = spec.plan(threads, options.duration)?;
    let dir = output_dir(&spec, options);
    let manifest = manifest_of(&spec, &runs, options);
    let _lock = claim(&spec, &dir, &manifest, &runs, threads, options)?;
    let runs_dir = dir.join(RUNS_FOLDER);
    manifest.write(&dir)?;
    let mut report = StudyReport {
        dir: dir.clone(),
        total: runs.len(),
        threads,
        ..StudyReport::default()
    };
    let mut queue: Vec<(usize, Action)> = Vec::new();
    for (i, run) in runs.iter().enumerate() {
        let folder = runs_dir.join(&run.folder);
        match action_for(&folder, options.retry_failed) {
            Action::Skip => report.skipped += 1,
            Action::KeepFailed => report.failed += 1,
            action => queue.push((i, action)),
        }
    }
    let checkpoint_every = options.checkpoint_every.or(spec.checkpoint_every);
    let program = match &options.program {
        Some(p) => p.clone(),
        None => std::env::current_exe().map_err(|e| io_error(Path::new("ballast"), e))?,
    };
    let progress = Progress::new(
        options.quiet,
        runs.len() as u64,
        (report.skipped + report.failed) as u64,
    );
    let mut pending = queue.into_iter();
    let mut running: Vec<Running> = Vec::new();
    let mut finished_walls: Vec<f64> = Vec::new();
    loop {
        while running.len() < options.jobs {
            let Some((i, action)) = pending.next() else { break };
            let run = &runs[i];
            let folder = runs_dir.join(&run.folder);
            running.push(start(
                &program,
                run,
                &folder,
                action,
                threads,
                checkpoint_every,
                options,
            )?);
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
        let mut k = 0;
        while k < running.len() {
            match running[k].child.try_wait() {
                Ok(None) => k += 1,
                Ok(Some(exit)) => {
                    let done = running.swap_remove(k);
                    let state = finish(&done, exit.code())?;
                    finished_walls.push(done.started.elapsed().as_secs_f64());
                    match state {
                        RunState::Completed => report.completed += 1,
                        RunState::Interrupted => report.interrupted += 1,
                        _ => report.failed += 1,
                    }
                    progress.bar.inc(1);
                }
                Err(e) => return Err(io_error(&running[k].folder, e)),
            }
        }
        let left = running.len() + pending.len();
        progress.update(running.len(), report.failed, left, &finished_walls, options.jobs);
    }
    progress.bar.finish_and_clear();
    super::gather::collect(&dir)?;
    report.wall_time_s = started.elapsed().as_secs_f64();
    Ok(report)
}

/// The last checks before anything is written, then the output directory made and held: the
/// study's output volume ([`super::limits`]), the lock of a directory that exists (another
/// study running in it is refused), the directory's earlier runs ([`check_directory`]). Returns
/// the lock, to be held while the study writes.
pub(crate) fn claim(
    spec: &StudySpec,
    dir: &Path,
    manifest: &Manifest,
    runs: &[PlannedRun],
    threads: usize,
    options: &StudyOptions,
) -> Result<StudyLock, StudyError> {
    super::limits::check_output(spec, runs, options)?;
    let held = if dir.is_dir() {
        Some(lock::hold(dir)?)
    } else {
        None
    };
    check_directory(dir, manifest, runs, threads)?;
    // Valid: from here on files are written.
    let runs_dir = dir.join(RUNS_FOLDER);
    std::fs::create_dir_all(&runs_dir).map_err(|e| io_error(&runs_dir, e))?;
    match held {
        Some(l) => Ok(l),
        // Made just now: another study starting at the same moment may have made it too.
        None => lock::hold(dir),
    }
}

/// The manifest of a planned study.
pub(crate) fn manifest_of(spec: &StudySpec, runs: &[PlannedRun], options: &StudyOptions) -> Manifest {
    Manifest {
        study_file: spec.file.display().to_string(),
        description: spec.description.clone(),
        base: spec.base.display().to_string(),
        mode: spec.mode,
        axes: spec
            .axes
            .iter()
            .map(|a| ManifestAxis {
                key: a.key.clone(),
                label: a.label.clone(),
                values: a.values.iter().map(|v| v.text.clone()).collect(),
                numbers: a.values.iter().map(|v| v.number).collect(),
            })
            .collect(),
        outputs: spec.outputs.clone(),
        timeseries: spec.timeseries.clone(),
        duration: options.duration,
        max_fill_time: options.max_fill_time,
        runs: runs
            .iter()
            .map(|r| ManifestRun {
                folder: r.folder.clone(),
                point: r.point,
                values: r.value_index.clone(),
                seed: r.seed,
            })
            .collect(),
    }
}

/// Refuses (before anything is written) an output directory that holds another study's runs:
/// runs made with other `--duration` or `--max-fill-time`, or a run folder whose scene
/// differs from the one planned for it (beyond its thread count).
fn check_directory(
    dir: &Path,
    manifest: &Manifest,
    runs: &[PlannedRun],
    threads: usize,
) -> Result<(), StudyError> {
    if dir.exists() && !dir.is_dir() {
        return Err(StudyError::Input(format!(
            "{}: the output directory is a file",
            dir.display()
        )));
    }
    if dir.join(MANIFEST_FILE).exists() {
        let old = Manifest::read(dir)?;
        for (flag, before, now) in [
            ("--duration", old.duration, manifest.duration),
            ("--max-fill-time", old.max_fill_time, manifest.max_fill_time),
        ] {
            if before != now {
                let say = |v: Option<f64>| v.map_or("none".to_owned(), |v| format!("{v} s"));
                return Err(StudyError::Input(format!(
                    "{}: its runs were made with {flag} {}, this study asks for {}; use the same {flag} or another --out",
                    dir.display(),
                    say(before),
                    say(now)
                )));
            }
        }
    }
    for run in runs {
        let path = dir.join(RUNS_FOLDER).join(&run.folder).join(SCENE_FILE);
        let Ok(stored) = std::fs::read_to_string(&path) else {
            continue;
        };
        if !same_scene(&stored, &run.scene_text, threads) {
            return Err(StudyError::Input(format!(
                "{}: holds another scene than this study's for that run (the base scene or the study changed); use another --out or remove the folder",
                path.display()
            )));
        }
    }
    Ok(())
}

/// Whether the stored resolved scene is `planned` apart from `simulation.threads`.
fn same_scene(stored: &str, planned: &str, threads: usize) -> bool {
    let Ok(mut doc) = stored.parse::<toml_edit::DocumentMut>() else {
        return false;
    };
    if let Some(simulation) = doc.get_mut("simulation").and_then(|s| s.as_table_like_mut())
        && let Some(toml_edit::Item::Value(v)) = simulation.get_mut("threads")
    {
        let decor = v.decor().clone();
        *v = toml_edit::Value::from(threads as i64);
        *v.decor_mut() = decor;
    }
    doc.to_string() == planned
}

/// What to do with the run in `folder`.
fn action_for(folder: &Path, retry_failed: bool) -> Action {
    let failed = match summary_status(folder) {
        Some(status) if status == "completed" => return Action::Skip,
        Some(_) => true,
        None => RunStatus::read(folder).is_some_and(|s| s.state == RunState::Failed),
    };
    if failed {
        return if retry_failed {
            Action::Start
        } else {
            Action::KeepFailed
        };
    }
    if folder.join(crate::run::CHECKPOINT_FILE).exists() {
        Action::Resume
    } else {
        Action::Start
    }
}

/// A run's process.
struct Running {
    child: Child,
    folder: PathBuf,
    started: Instant,
    status: RunStatus,
}

/// Starts the run `run` in `folder`.
fn start(
    program: &Path,
    run: &PlannedRun,
    folder: &Path,
    action: Action,
    threads: usize,
    checkpoint_every: Option<f64>,
    options: &StudyOptions,
) -> Result<Running, StudyError> {
    std::fs::create_dir_all(folder).map_err(|e| io_error(folder, e))?;
    let mut status = RunStatus::read(folder).unwrap_or(RunStatus {
        state: RunState::Pending,
        exit_code: None,
        attempts: 0,
        wall_time_s: 0.0,
        message: None,
    });
    let mut command = Command::new(program);
    if action == Action::Resume {
        command.arg("resume").arg(folder);
    } else {
        let scene = folder.join(SCENE_FILE);
        write_atomic(&scene, run.scene_text.as_bytes()).map_err(|e| io_error(&scene, e))?;
        status.attempts = 0;
        status.wall_time_s = 0.0;
        command
            .arg("run")
            .arg(&scene)
            .arg("--out")
            .arg(folder)
            .arg("--force");
        for (flag, value) in [
            ("--duration", options.duration),
            ("--max-fill-time", options.max_fill_time),
            ("--checkpoint-every", checkpoint_every),
            ("--max-output", options.max_output),
        ] {
            if let Some(v) = value {
                command.arg(flag).arg(v.to_string());
            }
        }
    }
    command.arg("--quiet");
    // `ballast resume` uses rayon's global pool; `run` the scene's `simulation.threads`.
    command.env("RAYON_NUM_THREADS", threads.to_string());
    let log_path = folder.join(LOG_FILE);
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .map_err(|e| io_error(&log_path, e))?;
    let log_err = log.try_clone().map_err(|e| io_error(&log_path, e))?;
    command.stdin(Stdio::null()).stdout(log).stderr(log_err);
    status.state = RunState::Running;
    status.exit_code = None;
    status.message = None;
    status.attempts += 1;
    status.write(folder)?;
    let child = command.spawn().map_err(|e| io_error(program, e))?;
    Ok(Running {
        child,
        folder: folder.to_path_buf(),
        started: Instant::now(),
        status,
    })
}

/// Records how the run's process ended; returns its state.
fn finish(run: &Running, code: Option<i32>) -> Result<RunState, StudyError> {
    let mut status = run.status.clone();
    status.wall_time_s += run.started.elapsed().as_secs_f64();
    status.exit_code = code;
    status.state = match code {
        Some(0) if summary_status(&run.folder).as_deref() == Some("completed") => RunState::Completed,
        // Stopped by SIGINT or SIGTERM (the shell's 128 + signal), or killed by a signal.
        Some(130) | Some(143) | None => RunState::Interrupted,
        _ => RunState::Failed,
    };
    if status.state != RunState::Completed {
        status.message = last_error_line(&run.folder.join(LOG_FILE));
    }
    status.write(&run.folder)?;
    Ok(status.state)
}

/// The last line of `log` that starts with `error:`.
fn last_error_line(log: &Path) -> Option<String> {
    let text = std::fs::read_to_string(log).ok()?;
    text.lines()
        .rev()
        .find(|l| l.starts_with("error:"))
        .map(str::to_owned)
}

/// The study's one progress line on stderr.
struct Progress {
    bar: ProgressBar,
}

impl Progress {
    fn new(quiet: bool, total: u64, done: u64) -> Self {
        let bar = if quiet {
            ProgressBar::hidden()
        } else {
            let bar = ProgressBar::new(total);
            bar.set_style(
                ProgressStyle::with_template(
                    "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} runs done  {msg}",
                )
                .expect("valid template"),
            );
            bar
        };
        bar.set_position(done);
        Progress { bar }
    }

    /// `running N, failed N, ETA`: the mean wall time of the runs finished so far times the
    /// runs left, over the jobs.
    fn update(&self, running: usize, failed: usize, left: usize, walls: &[f64], jobs: usize) {
        let eta = if walls.is_empty() {
            "ETA after the first run".to_owned()
        } else {
            let mean = walls.iter().sum::<f64>() / walls.len() as f64;
            let seconds = (mean * left as f64 / jobs as f64).round() as u64;
            format!("ETA {}:{:02}", seconds / 60, seconds % 60)
        };
        self.bar
            .set_message(format!("running {running}, failed {failed}, {eta}"));
        self.bar.tick();
    }
}
