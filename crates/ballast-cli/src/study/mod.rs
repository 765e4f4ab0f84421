//! `ballast study`: parameter sweeps with seed replicas (issue 12, `docs/studies.md`).
//!
//! A study file names a base scene, the scene keys to vary and the seeds ([`spec`]). Every run's
//! resolved scene is validated before anything runs; then each run gets its own folder under
//! `DIR/runs/` holding its `scene.toml`, a `status.json` and the outputs of `ballast run`, run
//! as a child process of this program by a pool of `--jobs` ([`runner`]). A study whose runs
//! would write more than their limits is refused before anything runs ([`limits`]), and one
//! output directory holds one running study at a time ([`lock`]). A rerun skips
//! finished runs, resumes checkpointed ones and reruns failed ones only when asked. The results
//! are gathered into `study.csv`, `study_summary.csv` and plots ([`gather`]), also by
//! `ballast study collect DIR`. On a cluster, `--slurm` writes the run folders and a job-array
//! batch script instead ([`slurm`]).

pub mod gather;
pub mod limits;
pub mod lock;
pub mod runner;
pub mod slurm;
pub mod spec;

use crate::atomic::write_atomic;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;

pub use gather::{Gathered, collect, status};
pub use runner::{StudyOptions, StudyReport, run_study};
pub use slurm::{SlurmOptions, Submitted, submit};

/// File name of the study's manifest in its output directory.
pub const MANIFEST_FILE: &str = "study.json";
/// File name of a run's status in its folder.
pub const STATUS_FILE: &str = "status.json";
/// File name of a run's resolved scene in its folder.
pub const SCENE_FILE: &str = "scene.toml";
/// File name of a run's captured output (stdout and stderr of its process) in its folder.
pub const LOG_FILE: &str = "run.log";
/// The folder of the runs under the output directory.
pub const RUNS_FOLDER: &str = "runs";

/// Why a study cannot be run or gathered.
#[derive(Debug, Error)]
pub enum StudyError {
    /// Bad input (the study file, its base scene, a point, the options, an output directory
    /// that holds another study): one line, exit code 2, nothing written.
    #[error("{0}")]
    Input(String),
    /// A file could not be written or read.
    #[error("{path}: {message}")]
    Output {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// A [`StudyError::Output`] for `path`.
pub(crate) fn io_error(path: &Path, e: impl std::fmt::Display) -> StudyError {
    StudyError::Output {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// One axis as recorded in the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManifestAxis {
    /// The scene key as written in the study file.
    pub key: String,
    /// Its short label.
    pub label: String,
    /// The values' texts.
    pub values: Vec<String>,
    /// The values as numbers, when they are.
    pub numbers: Vec<Option<f64>>,
}

/// One run as recorded in the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManifestRun {
    /// Its folder under `runs/`.
    pub folder: String,
    /// Index of its point.
    pub point: usize,
    /// Index of each axis's value.
    pub values: Vec<usize>,
    /// Its seed.
    pub seed: u64,
}

/// `study.json`: what `ballast study collect` needs without the study file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The study file as given.
    pub study_file: String,
    /// Its description.
    pub description: Option<String>,
    /// The base scene.
    pub base: String,
    /// Grid or zip.
    pub mode: spec::Mode,
    /// The axes.
    pub axes: Vec<ManifestAxis>,
    /// Scalars of summary.json plotted against each axis.
    pub outputs: Vec<String>,
    /// Columns of timeseries.csv plotted against time.
    pub timeseries: Vec<String>,
    /// `--duration` of the runs, s.
    pub duration: Option<f64>,
    /// `--max-fill-time` of the runs, s.
    pub max_fill_time: Option<f64>,
    /// The runs, point by point, seed by seed.
    pub runs: Vec<ManifestRun>,
}

impl Manifest {
    /// Reads `study.json` of `dir`.
    pub fn read(dir: &Path) -> Result<Self, StudyError> {
        let path = dir.join(MANIFEST_FILE);
        let bytes = std::fs::read(&path).map_err(|e| {
            if e.kind() == std::io::ErrorKind::NotFound {
                StudyError::Input(format!(
                    "{}: no study here ({MANIFEST_FILE} is missing)",
                    dir.display()
                ))
            } else {
                io_error(&path, e)
            }
        })?;
        serde_json::from_slice(&bytes)
            .map_err(|e| StudyError::Input(format!("{}: not a study manifest: {e}", path.display())))
    }

    /// Writes `study.json` into `dir`, atomically.
    pub fn write(&self, dir: &Path) -> Result<(), StudyError> {
        let path = dir.join(MANIFEST_FILE);
        let json = serde_json::to_vec_pretty(self).map_err(|e| io_error(&path, e))?;
        write_atomic(&path, &json).map_err(|e| io_error(&path, e))
    }

    /// `label = value, ...` of the run `run`.
    pub fn describe(&self, run: &ManifestRun) -> String {
        self.axes
            .iter()
            .zip(&run.values)
            .map(|(a, &k)| format!("{} = {}", a.label, a.values[k]))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// Where a run stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RunState {
    /// Not started.
    Pending,
    /// Its process is (or was, when the study was stopped) running.
    Running,
    /// Finished: `summary.json` says `completed`.
    Completed,
    /// Its process exited with an error, or stopped on a numerical fault.
    Failed,
    /// Stopped by a signal (exit 130 or 143, or killed): resumed or rerun next time.
    Interrupted,
}

impl RunState {
    /// The word in `study.csv`.
    pub fn word(self) -> &'static str {
        match self {
            RunState::Pending => "pending",
            RunState::Running => "running",
            RunState::Completed => "completed",
            RunState::Failed => "failed",
            RunState::Interrupted => "interrupted",
        }
    }
}

/// `status.json` of a run folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunStatus {
    /// Where the run stands.
    pub state: RunState,
    /// Exit code of its last process, when it exited.
    pub exit_code: Option<i32>,
    /// Processes started for it (runs and resumes) since it was last started afresh.
    pub attempts: u32,
    /// Wall time of those processes, s.
    pub wall_time_s: f64,
    /// What went wrong, one line (the last `error:` line of `run.log`).
    pub message: Option<String>,
}

impl RunStatus {
    /// Reads `status.json` of `folder`; `None` when there is none or it does not parse.
    pub fn read(folder: &Path) -> Option<Self> {
        let bytes = std::fs::read(folder.join(STATUS_FILE)).ok()?;
        serde_json::from_slice(&bytes).ok()
    }

    /// Writes `status.json` into `folder`, atomically.
    pub fn write(&self, folder: &Path) -> Result<(), StudyError> {
        let path = folder.join(STATUS_FILE);
        let json = serde_json::to_vec_pretty(self).map_err(|e| io_error(&path, e))?;
        write_atomic(&path, &json).map_err(|e| io_error(&path, e))
    }
}

/// The `status` of a run's `summary.json` when it has a complete one.
pub fn summary_status(folder: &Path) -> Option<String> {
    let bytes = std::fs::read(folder.join("summary.json")).ok()?;
    let value: serde_json::Value = serde_json::from_slice(&bytes).ok()?;
    value.get("status")?.as_str().map(str::to_owned)
}
