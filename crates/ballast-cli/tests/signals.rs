//! SIGINT and SIGTERM through the binary (issue 12, "Runs that survive being stopped").
//!
//! A real signal, sent with `kill` at points of the run that the test waits for on disk (not
//! after a wall time): after the first checkpoint of the fill, after the third, in the main
//! phase, and in a run without `--checkpoint-every`. The run must exit with 130 (SIGINT) or
//! 143 (SIGTERM), say how to resume, leave a summary that says it was interrupted and every
//! output for the time reached, and `ballast resume` must then end bitwise like the
//! uninterrupted run. A run that ends before the signal fails the test. A second signal, sent
//! while the stopping run waits after its checkpoint (a test hook), ends it at once with the
//! same code and leaves a checkpoint that resumes bitwise.

use ballast_cli::run::TEST_PAUSE_AFTER_STOP_CHECKPOINT;
mod common;

use common::{assert_same_outputs, binary, run_args, succeeds};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// The last sample of `dir/timeseries.csv`: phase and time (the fill's on its own clock,
/// from -0.4 s).
fn last_sample(dir: &Path) -> Option<(String, f64)> {
    let text = std::fs::read_to_string(dir.join("timeseries.csv")).ok()?;
    let header: Vec<&str> = text.lines().next()?.split(',').collect();
    let phase = header.iter().position(|h| *h == "phase")?;
    let last: Vec<&str> = text
        .lines()
        .skip(1)
        .filter(|l| !l.is_empty())
        .last()?
        .split(',')
        .collect();
    Some((last.get(phase)?.to_string(), last.first()?.parse().ok()?))
}

/// Sends `signal` (`INT`, `TERM`) to the child with the `kill` command.
fn send(child: &Child, signal: &str) {
    let status = Command::new("kill")
        .args([format!("-{signal}"), child.id().to_string()])
        .status()
        .expect("the kill command");
    assert!(status.success(), "kill -{signal} failed");
}

/// Where in the run the signal is sent, as seen on disk.
#[derive(Debug, Clone, Copy)]
enum When {
    /// Once `checkpoint.bin` exists.
    FirstCheckpoint,
    /// Once the time series written with the checkpoints reaches this time of the fill's clock.
    FillReached(f64),
    /// Once the time series has a sample of the main phase.
    MainPhase,
}

impl When {
    fn has_come(self, out: &Path) -> bool {
        match self {
            When::FirstCheckpoint => out.join("checkpoint.bin").exists(),
            When::FillReached(t) => last_sample(out).is_some_and(|(_, at)| at >= t),
            When::MainPhase => last_sample(out).is_some_and(|(phase, _)| phase == "main"),
        }
    }
}

/// Starts the run, waits for `when`, sends `signal` and returns the exit code and stderr. Fails
/// if the run ends before.
fn interrupt(args: &[String], out: &Path, when: When, signal: &str) -> (Option<i32>, String) {
    let mut child = Command::new(binary())
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    while !when.has_come(out) {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the run ended ({status}) before {when:?}");
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    send(&child, signal);
    let output = child.wait_with_output().unwrap();
    (
        output.status.code(),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// The interrupted run's exit code, its lines, and its outputs for the time reached: a
/// summary that says so, at the time of `final_state.csv`.
fn assert_interrupted(out: &Path, code: Option<i32>, stderr: &str, signal: &str, label: &str) {
    let expected = if signal == "INT" { 130 } else { 143 };
    assert_eq!(code, Some(expected), "{label}: exit code; stderr: {stderr}");
    let resume_line = format!("continue with: ballast resume {}", out.display());
    let last = stderr.lines().last().unwrap_or_default();
    assert!(
        last.starts_with(&format!("interrupted by SIG{signal} at t = ")) && last.ends_with(&resume_line),
        "{label}: the last line says how to resume: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{label}: {stderr}");
    let status = summary(out)["status"].as_str().unwrap().to_string();
    assert!(
        status.starts_with(&format!("interrupted: SIG{signal} at t = ")),
        "{label}: {status}"
    );
    for file in [
        "bodies.csv",
        "timeseries.csv",
        "track.csv",
        "final_state.csv",
        "contacts.csv",
        "checkpoint.bin",
    ] {
        assert!(out.join(file).is_file(), "{label}: no {file} after the stop");
    }
    // summary.json, final_state.csv and the checkpoint are of the same time.
    let final_state = std::fs::read_to_string(out.join("final_state.csv")).unwrap();
    let time: f64 = final_state
        .lines()
        .next()
        .unwrap()
        .trim_start_matches("# t = ")
        .parse()
        .unwrap();
    assert!(
        status.ends_with(&format!("t = {time:.6} s")),
        "{label}: {status} against {time}"
    );
    assert!(
        last.contains(&format!("t = {time:.6} s")),
        "{label}: {last} against {time}"
    );
}

/// Every stop of `stops` (when, signal, with checkpoints every ...), resumed, against the
/// uninterrupted run.
fn interrupted_runs_resume_bitwise(stops: &[(When, &str, Option<&str>)]) {
    let temp = tempfile::tempdir().unwrap();
    let reference = temp.path().join("reference");
    succeeds(&run_args(&reference, None));
    assert_eq!(summary(&reference)["status"], "completed");
    for (i, &(when, signal, every)) in stops.iter().enumerate() {
        let label = format!("SIG{signal} at {when:?}, checkpoints every {every:?}");
        let out = temp.path().join(format!("stopped-{i}"));
        let (code, stderr) = interrupt(&run_args(&out, every), &out, when, signal);
        assert_interrupted(&out, code, &stderr, signal, &label);
        succeeds(&["resume", out.to_str().unwrap(), "--quiet"]);
        assert_eq!(summary(&out)["status"], "completed", "{label}");
        assert_same_outputs(&reference, &out, &label);
    }
}

#[test]
fn sigint_in_the_fill_stops_with_130_and_resumes_bitwise() {
    interrupted_runs_resume_bitwise(&[
        (When::FirstCheckpoint, "INT", Some("0.05")),
        (When::FillReached(-0.25), "INT", Some("0.05")),
    ]);
}

#[test]
fn sigterm_in_the_fill_and_the_main_phase_stops_with_143_and_resumes_bitwise() {
    interrupted_runs_resume_bitwise(&[
        (When::FillReached(-0.25), "TERM", Some("0.05")),
        (When::MainPhase, "TERM", Some("0.05")),
    ]);
}

/// Without `--checkpoint-every` the stop still writes the checkpoint (the time series of 50
/// samples, written in the main phase at t = 0.1 s, says the run is there).
#[test]
fn sigint_without_periodic_checkpoints_still_writes_one_and_resumes_bitwise() {
    interrupted_runs_resume_bitwise(&[(When::MainPhase, "INT", None)]);
}

/// A second SIGINT while the stopping run waits after its checkpoint (the test hook) ends it at
/// once: exit 130, no summary, no final outputs; the checkpoint it wrote resumes bitwise.
#[test]
fn a_second_sigint_stops_at_once_and_leaves_a_checkpoint_that_resumes_bitwise() {
    let temp = tempfile::tempdir().unwrap();
    let reference = temp.path().join("reference");
    succeeds(&run_args(&reference, None));
    let out = temp.path().join("stopped");
    let mut child = Command::new(binary())
        .args(run_args(&out, Some("0.05")))
        .env(TEST_PAUSE_AFTER_STOP_CHECKPOINT, "1")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    while !When::FirstCheckpoint.has_come(&out) {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before its first checkpoint"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    send(&child, "INT");
    let mut stderr = BufReader::new(child.stderr.take().unwrap());
    let mut lines = Vec::new();
    loop {
        let mut line = String::new();
        assert!(
            stderr.read_line(&mut line).unwrap() > 0,
            "stderr ended: {lines:?}"
        );
        lines.push(line.trim_end().to_string());
        if line.contains("paused after the checkpoint") {
            break;
        }
    }
    assert!(lines.iter().any(|l| l.starts_with("SIGINT at t = ")), "{lines:?}");
    // (The stop's checkpoint may be of the same step as the periodic one, when the signal
    // came while that one was being written.)
    send(&child, "INT");
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "the second SIGINT");
    for file in ["summary.json", "bodies.csv", "final_state.csv"] {
        assert!(
            !out.join(file).exists(),
            "{file}: the second signal did not stop at once"
        );
    }
    succeeds(&["resume", out.to_str().unwrap(), "--quiet"]);
    assert_same_outputs(&reference, &out, "after a second SIGINT");
}
