//! Checkpoint and resume with a deterministic stop (issue 13, point 1).
//!
//! The test hook `BALLAST_TEST_STOP_AFTER_CHECKPOINTS=k` makes `ballast run` (or `resume`) exit
//! right after writing its k-th checkpoint, without writing anything more, as a SIGKILL there
//! would; its exit code says that the hook stopped it, so a run that ended first fails the test.
//! Here, with Park (block Jacobian) and the explicit method, on `tests/scenes/checkpoint.toml`
//! with a checkpoint every 0.05 s (7 in the fill, from -0.35 s to -0.05 s on the fill's clock,
//! which the Park fill uses up and the explicit one nearly, and 5 in the main phase, 0.05 s to
//! 0.25 s):
//!
//! - a run stopped after its 1st and 3rd checkpoint (in the fill) and after its 8th and 12th
//!   (the first and last of the main phase), resumed, ends bitwise like the uninterrupted run;
//! - a resumed run stopped again and resumed again ends the same;
//! - the stopped run's checkpoint, decoded, with one body's velocity changed in the world's
//!   state (and Park's history) and encoded again, resumes to different bodies and to different samples after the
//!   checkpoint, but to the same samples before it: the state comes from the checkpoint, not
//!   from re-running its scene text.
//!
//! `resume_checkpoints.rs` covers the other side: SIGKILL from outside on a polled checkpoint,
//! and the last checkpoint of a completed run changed byte by byte (Park's history too).

use ballast_cli::run::{TEST_STOP_AFTER_CHECKPOINTS, TEST_STOP_EXIT_CODE, checkpoint_with_changed_velocity};
mod common;

use common::{assert_same_outputs, binary};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Checkpoint interval of these tests, s of simulated time.
const EVERY: &str = "0.05";
/// Checkpoints of the fill at `EVERY` (the fill is cut at its 0.4 s allowance, at t = 0).
const FILL_CHECKPOINTS: u64 = 7;
/// Checkpoints of the main phase at `EVERY` (0.3 s; none at the end).
const MAIN_CHECKPOINTS: u64 = 5;
/// `fill.settle_max_time` of tests/scenes/checkpoint.toml, s: the fill's clock starts at minus it.
const FILL_ALLOWANCE: f64 = 0.4;
/// Id of the tracked body of tests/scenes/checkpoint.toml (`output.track`).
const TRACKED: u32 = 3;

/// `tests/scenes/checkpoint.toml` with the given integrator, written into `dir`.
fn scene(dir: &Path, integrator: &str) -> PathBuf {
    let text = std::fs::read_to_string(common::checkpoint_scene()).unwrap();
    assert!(text.contains("integrator = \"park\""));
    let text = match integrator {
        "explicit" => text
            .replace("integrator = \"park\"", "integrator = \"explicit\"")
            .replace("jacobian = \"block\"\n", ""),
        _ => text,
    };
    let path = dir.join(format!("{integrator}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs `ballast ARGS`, stopped by the hook after checkpoint `stop_after` if given; returns the
/// exit code and stderr.
fn ballast(args: &[&str], stop_after: Option<u64>) -> (Option<i32>, String) {
    let mut command = Command::new(binary());
    command.args(args).env_remove(TEST_STOP_AFTER_CHECKPOINTS);
    if let Some(k) = stop_after {
        command.env(TEST_STOP_AFTER_CHECKPOINTS, k.to_string());
    }
    let output = command.output().unwrap();
    (
        output.status.code(),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

fn succeeds(args: &[&str]) {
    let (code, stderr) = ballast(args, None);
    assert_eq!(code, Some(0), "ballast {args:?} failed: {stderr}");
}

/// `ballast run` with checkpoints every [`EVERY`], or without any.
fn run_args<'a>(scene: &'a Path, out: &'a Path, checkpoints: bool) -> Vec<&'a str> {
    let mut args = vec![
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ];
    if checkpoints {
        args.extend(["--checkpoint-every", EVERY]);
    }
    args
}

fn resume_args(dir: &Path) -> Vec<&str> {
    vec!["resume", dir.to_str().unwrap(), "--quiet"]
}

/// Runs `args` with the hook set to `k` and checks that the hook stopped it there: its exit
/// code (a run that ended first fails), no final outputs, and the last sample of the time series
/// written with the checkpoint in `phase`.
fn stop_after_checkpoint(args: &[&str], out: &Path, k: u64, phase: &str) {
    let (code, stderr) = ballast(args, Some(k));
    assert_eq!(
        code,
        Some(TEST_STOP_EXIT_CODE),
        "ballast {args:?} was to stop after checkpoint {k}; it ended otherwise: {stderr}"
    );
    assert!(
        stderr.contains(&format!("stopped after checkpoint {k}")),
        "{stderr}"
    );
    assert!(
        !out.join("bodies.csv").exists(),
        "the stopped run wrote its final outputs"
    );
    assert!(
        !out.join("summary.json").exists(),
        "the stopped run wrote its summary"
    );
    assert_eq!(
        last_phase(out).as_deref(),
        Some(phase),
        "checkpoint {k} is not in the {phase}"
    );
}

/// Phase (`fill` or `main`) of the last sample in `dir/timeseries.csv`.
fn last_phase(dir: &Path) -> Option<String> {
    let text = std::fs::read_to_string(dir.join("timeseries.csv")).ok()?;
    let header: Vec<&str> = text.lines().next()?.split(',').collect();
    let column = header.iter().position(|h| *h == "phase")?;
    let last = text.lines().skip(1).filter(|l| !l.is_empty()).last()?;
    last.split(',').nth(column).map(str::to_string)
}

/// The checkpoint of the stopped run in `stopped`, decoded, with the tracked body's x velocity
/// raised by 0.05 m/s, resumed in a copy of the directory: different final bodies, the same
/// `track.csv` rows up to the checkpoint and different ones after it.
fn assert_checkpoint_state_is_resumed(reference: &Path, stopped: &Path, label: &str) {
    let altered = stopped.with_extension("altered");
    std::fs::create_dir(&altered).unwrap();
    for entry in std::fs::read_dir(stopped).unwrap() {
        let entry = entry.unwrap();
        if entry.file_type().unwrap().is_file() {
            std::fs::copy(entry.path(), altered.join(entry.file_name())).unwrap();
        }
    }
    let checkpoint = std::fs::read(stopped.join("checkpoint.bin")).unwrap();
    let (changed, world_time) = checkpoint_with_changed_velocity(&checkpoint, TRACKED, 0.05).unwrap();
    std::fs::write(altered.join("checkpoint.bin"), changed).unwrap();
    succeeds(&resume_args(&altered));
    let read = |dir: &Path, file: &str| std::fs::read_to_string(dir.join(file)).unwrap();
    assert_ne!(
        read(reference, "bodies.csv"),
        read(&altered, "bodies.csv"),
        "{label}: a changed velocity in the checkpoint did not change the result"
    );
    // The fill's samples are restamped at its end (world time minus the time at which it
    // ended), which the change may move: the rows are placed on the world clock by the
    // reference's end of the fill, and compared without their time.
    let summary: serde_json::Value = serde_json::from_str(&read(reference, "summary.json")).unwrap();
    let fill_end = summary["fill_time"].as_f64().unwrap() - FILL_ALLOWANCE;
    let (reference_track, altered_track) = (read(reference, "track.csv"), read(&altered, "track.csv"));
    let mut before = 0;
    let mut changed_after = 0;
    for (a, b) in reference_track.lines().zip(altered_track.lines()).skip(1) {
        let t: f64 = a.split(',').next().unwrap().parse().unwrap();
        let world_t = if t < 0.0 { t + fill_end } else { t };
        let state = |row: &str| row.split_once(',').unwrap().1.to_owned();
        if world_t <= world_time {
            assert_eq!(
                state(a),
                state(b),
                "{label}: a sample before the checkpoint (t = {world_time}) changed"
            );
            before += 1;
        } else if a != b {
            changed_after += 1;
        }
    }
    assert!(
        before > 0,
        "{label}: no sample before the checkpoint at t = {world_time}"
    );
    assert!(
        changed_after > 0,
        "{label}: no sample after the checkpoint changed"
    );
}

/// Stops a run after each checkpoint of `stops` (with the phase it must be in), resumes it and
/// compares with the uninterrupted run; proves on each stop that its checkpoint's state is used.
fn stopped_runs_resume_bitwise(integrator: &str, stops: &[(u64, &str)]) {
    let temp = tempfile::tempdir().unwrap();
    let scene = scene(temp.path(), integrator);
    let reference = temp.path().join("reference");
    succeeds(&run_args(&scene, &reference, false));
    for &(k, phase) in stops {
        let label = format!("{integrator}, stopped after checkpoint {k} ({phase})");
        let stopped = temp.path().join(format!("stopped-{k}"));
        stop_after_checkpoint(&run_args(&scene, &stopped, true), &stopped, k, phase);
        assert_checkpoint_state_is_resumed(&reference, &stopped, &label);
        succeeds(&resume_args(&stopped));
        assert_same_outputs(&reference, &stopped, &label);
    }
}

#[test]
fn park_runs_stopped_after_a_checkpoint_of_the_fill_or_the_main_phase_resume_bitwise() {
    stopped_runs_resume_bitwise(
        "park",
        &[
            (1, "fill"),
            (3, "fill"),
            (FILL_CHECKPOINTS + 1, "main"),
            (FILL_CHECKPOINTS + MAIN_CHECKPOINTS, "main"),
        ],
    );
}

#[test]
fn explicit_runs_stopped_after_a_checkpoint_of_the_fill_or_the_main_phase_resume_bitwise() {
    stopped_runs_resume_bitwise("explicit", &[(3, "fill"), (FILL_CHECKPOINTS + 1, "main")]);
}

/// A resume stopped again by the hook (after its own 4th checkpoint, the first of the main
/// phase), then resumed, still ends bitwise like the uninterrupted run.
#[test]
fn a_resumed_run_stopped_again_resumes_bitwise() {
    let temp = tempfile::tempdir().unwrap();
    let scene = scene(temp.path(), "park");
    let reference = temp.path().join("reference");
    succeeds(&run_args(&scene, &reference, false));
    let stopped = temp.path().join("stopped");
    stop_after_checkpoint(&run_args(&scene, &stopped, true), &stopped, 4, "fill");
    stop_after_checkpoint(&resume_args(&stopped), &stopped, 4, "main");
    succeeds(&resume_args(&stopped));
    assert_same_outputs(&reference, &stopped, "stopped twice");
}

#[test]
fn resume_without_checkpoint_is_a_clear_error() {
    let temp = tempfile::tempdir().unwrap();
    let (code, stderr) = ballast(&["resume", temp.path().to_str().unwrap()], None);
    assert_eq!(code, Some(2));
    assert!(stderr.contains("no checkpoint"), "{stderr}");
    assert_eq!(stderr.lines().count(), 1);
}
