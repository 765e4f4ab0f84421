//! `ballast study FILE --slurm`: the study's run folders and a Slurm job-array batch script,
//! `DIR/slurm.sh`, one array task per run, submitted with `sbatch` (`--dry-run` only writes
//! it). Each task runs `ballast run` on its folder, or `ballast resume` when the folder has a
//! checkpoint, and skips a finished run. The script asks Slurm for SIGTERM some time before the
//! time limit (`--signal`), passes it to the run (which checkpoints, with `checkpoint_every`)
//! and requeues the task, which then resumes (`--requeue` also lets Slurm requeue a preempted
//! task). `ballast study collect DIR` gathers when the tasks are done.

use super::runner::{StudyOptions, claim, manifest_of, output_dir};
use super::spec::StudySpec;
use super::{
    LOG_FILE, RUNS_FOLDER, RunState, RunStatus, SCENE_FILE, STATUS_FILE, StudyError, io_error, summary_status,
};
use crate::atomic::write_atomic;
use std::path::{Path, PathBuf};

/// File name of the batch script in the study's output directory.
pub const BATCH_SCRIPT: &str = "slurm.sh";

/// The Slurm options of `ballast study --slurm` (also its command-line flags, each requiring
/// `--slurm`).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct SlurmOptions {
    /// With --slurm: only write the script, do not call sbatch.
    #[arg(long, requires = "slurm")]
    pub dry_run: bool,
    /// With --slurm: most array tasks at once (`--array=...%N`).
    #[arg(long, requires = "slurm")]
    pub array_throttle: Option<usize>,
    /// With --slurm: time limit per task (Slurm's --time, e.g. 00:30:00).
    #[arg(long, requires = "slurm")]
    pub time: Option<String>,
    /// With --slurm: memory per task (Slurm's --mem, e.g. 2G).
    #[arg(long, requires = "slurm")]
    pub mem: Option<String>,
    /// With --slurm: the partition.
    #[arg(long, requires = "slurm")]
    pub partition: Option<String>,
    /// With --slurm: the account.
    #[arg(long, requires = "slurm")]
    pub account: Option<String>,
    /// With --slurm: cores (threads) per task (default 1).
    #[arg(long, requires = "slurm")]
    pub cpus_per_task: Option<usize>,
    /// With --slurm: seconds before the time limit at which Slurm sends SIGTERM, so that the
    /// run checkpoints and the task is requeued (default 120).
    #[arg(long = "signal-lead", requires = "slurm", value_name = "SIGNAL_LEAD")]
    pub signal_lead_s: Option<u32>,
}

/// What [`submit`] did.
#[derive(Debug, Clone)]
pub struct Submitted {
    /// The script written.
    pub script: PathBuf,
    /// Array tasks (one per run).
    pub tasks: usize,
    /// Runs already finished (their tasks exit at once).
    pub finished: usize,
    /// What `sbatch` printed (`None` with `--dry-run`).
    pub sbatch: Option<String>,
}

/// A value for an `#SBATCH` line: letters, digits and `_ . : - +` only, so that no value can
/// end the line or add a command.
fn sbatch_value(flag: &str, value: &str) -> Result<String, StudyError> {
    let fine = !value.is_empty()
        && value
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | ':' | '-' | '+'));
    if fine {
        Ok(value.to_owned())
    } else {
        Err(StudyError::Input(format!(
            "{flag}: `{value}` is not a Slurm value (letters, digits, _ . : - + only)"
        )))
    }
}

/// `text` in single quotes for bash.
fn quoted(text: &str) -> String {
    format!("'{}'", text.replace('\'', r"'\''"))
}

/// `path` made absolute (the tasks run in Slurm's working directory).
fn absolute(path: &Path) -> Result<PathBuf, StudyError> {
    std::path::absolute(path).map_err(|e| io_error(path, e))
}

/// Writes the run folders and the batch script of the study `file`, then submits it with
/// `sbatch` unless `--dry-run`.
pub fn submit(file: &Path, options: &StudyOptions, slurm: &SlurmOptions) -> Result<Submitted, StudyError> {
    let spec = StudySpec::load(file, options.duration)?;
    let threads = slurm.cpus_per_task.unwrap_or(1).max(1);
    let runs = spec.plan(threads, options.duration)?;
    let dir = output_dir(&spec, options);
    let manifest = manifest_of(&spec, &runs, options);
    let mut lines = vec![
        "#!/bin/bash".to_owned(),
        format!(
            "# Written by `ballast study {} --slurm`: one array task per run (docs/studies.md).",
            spec.file.display()
        ),
    ];
    let stem = spec
        .file
        .file_stem()
        .map_or("study".into(), |s| s.to_string_lossy().into_owned());
    lines.push(format!(
        "#SBATCH --job-name=ballast-{}",
        super::spec::sanitise_component(&stem)
    ));
    let throttle = slurm
        .array_throttle
        .map_or(String::new(), |n| format!("%{}", n.max(1)));
    lines.push(format!(
        "#SBATCH --array=0-{}{throttle}",
        runs.len().saturating_sub(1)
    ));
    lines.push(format!("#SBATCH --cpus-per-task={threads}"));
    for (flag, value) in [
        ("--time", &slurm.time),
        ("--mem", &slurm.mem),
        ("--partition", &slurm.partition),
        ("--account", &slurm.account),
    ] {
        if let Some(v) = value {
            lines.push(format!("#SBATCH {flag}={}", sbatch_value(flag, v)?));
        }
    }
    let lead = slurm.signal_lead_s.unwrap_or(120);
    lines.push(format!("#SBATCH --signal=B:TERM@{lead}"));
    lines.push("#SBATCH --requeue".to_owned());
    lines.push("#SBATCH --open-mode=append".to_owned());
    let _lock = claim(&spec, &dir, &manifest, &runs, threads, options)?;
    let runs_dir = dir.join(RUNS_FOLDER);
    let runs_abs = absolute(&runs_dir)?;
    lines.push(format!(
        "#SBATCH --output={}",
        runs_abs.join("slurm-%A_%a.log").display()
    ));
    manifest.write(&dir)?;
    let mut finished = 0;
    for run in &runs {
        let folder = runs_dir.join(&run.folder);
        if summary_status(&folder).as_deref() == Some("completed") {
            finished += 1;
            continue;
        }
        std::fs::create_dir_all(&folder).map_err(|e| io_error(&folder, e))?;
        let scene = folder.join(SCENE_FILE);
        write_atomic(&scene, run.scene_text.as_bytes()).map_err(|e| io_error(&scene, e))?;
        if RunStatus::read(&folder).is_none() {
            RunStatus {
                state: RunState::Pending,
                exit_code: None,
                attempts: 0,
                wall_time_s: 0.0,
                message: None,
            }
            .write(&folder)?;
        }
    }
    let program = match &options.program {
        Some(p) => absolute(p)?,
        None => std::env::current_exe().map_err(|e| io_error(Path::new("ballast"), e))?,
    };
    let mut run_flags = String::new();
    for (flag, value) in [
        ("--duration", options.duration),
        ("--max-fill-time", options.max_fill_time),
        (
            "--checkpoint-every",
            options.checkpoint_every.or(spec.checkpoint_every),
        ),
        ("--max-output", options.max_output),
    ] {
        if let Some(v) = value {
            run_flags.push_str(&format!(" {flag} {v}"));
        }
    }
    lines.push("set -u".to_owned());
    lines.push(format!("BALLAST={}", quoted(&program.display().to_string())));
    lines.push(format!("RUNS_DIR={}", quoted(&runs_abs.display().to_string())));
    lines.push("RUNS=(".to_owned());
    lines.extend(runs.iter().map(|r| format!("  {}", quoted(&r.folder))));
    lines.push(")".to_owned());
    lines.push(r#"FOLDER="$RUNS_DIR/${RUNS[$SLURM_ARRAY_TASK_ID]}""#.to_owned());
    lines.push(r#"export RAYON_NUM_THREADS="${SLURM_CPUS_PER_TASK:-1}""#.to_owned());
    lines.push("# A finished run is not run again.".to_owned());
    lines.push(r#"if grep -qs '"status": "completed"' "$FOLDER/summary.json"; then exit 0; fi"#.to_owned());
    lines.push(format!(
        "# {STATUS_FILE} as `ballast study status` reads it, written atomically: state, exit code, wall time."
    ));
    lines.push(format!(
        r#"status() {{ printf '{{"state":"%s","exit_code":%s,"attempts":1,"wall_time_s":%s,"message":null}}\n' "$1" "$2" "$3" > "$FOLDER/.{STATUS_FILE}.slurm" && mv "$FOLDER/.{STATUS_FILE}.slurm" "$FOLDER/{STATUS_FILE}"; }}"#
    ));
    lines.push("start=$SECONDS".to_owned());
    lines.push("status running null 0".to_owned());
    lines.push("# A run with a checkpoint (stopped at the time limit, preempted) resumes.".to_owned());
    lines.push(r#"if [ -f "$FOLDER/checkpoint.bin" ]; then"#.to_owned());
    lines.push(format!(
        r#"  "$BALLAST" resume "$FOLDER" --quiet >> "$FOLDER/{LOG_FILE}" 2>&1 &"#
    ));
    lines.push("else".to_owned());
    lines.push(format!(
        r#"  "$BALLAST" run "$FOLDER/{SCENE_FILE}" --out "$FOLDER" --force --quiet{run_flags} >> "$FOLDER/{LOG_FILE}" 2>&1 &"#
    ));
    lines.push("fi".to_owned());
    lines.push("child=$!".to_owned());
    lines.push(format!(
        "# Slurm's SIGTERM {lead} s before the time limit: the run checkpoints and stops; the task is requeued and resumes."
    ));
    lines.push(
        r#"trap 'kill -TERM "$child"; wait "$child"; status interrupted $? $((SECONDS - start)); scontrol requeue "${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}"; exit 0' TERM"#
            .to_owned(),
    );
    lines.push(r#"wait "$child"; code=$?"#.to_owned());
    lines.push(
        "case $code in 0) state=completed ;; 130|143) state=interrupted ;; *) state=failed ;; esac"
            .to_owned(),
    );
    lines.push(r#"status "$state" "$code" $((SECONDS - start))"#.to_owned());
    lines.push(r#"exit "$code""#.to_owned());
    let script = dir.join(BATCH_SCRIPT);
    let mut text = lines.join("\n");
    text.push('\n');
    write_atomic(&script, text.as_bytes()).map_err(|e| io_error(&script, e))?;
    let sbatch = if slurm.dry_run {
        None
    } else {
        let output = std::process::Command::new("sbatch")
            .arg(&script)
            .output()
            .map_err(|e| StudyError::Output {
                path: PathBuf::from("sbatch"),
                message: format!("cannot run sbatch ({e}); the script is {}", script.display()),
            })?;
        if !output.status.success() {
            return Err(StudyError::Output {
                path: PathBuf::from("sbatch"),
                message: String::from_utf8_lossy(&output.stderr).trim().replace('\n', "; "),
            });
        }
        Some(String::from_utf8_lossy(&output.stdout).trim().to_owned())
    };
    Ok(Submitted {
        script,
        tasks: runs.len(),
        finished,
        sbatch,
    })
}
