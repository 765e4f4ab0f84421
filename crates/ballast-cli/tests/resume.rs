//! Checkpoint and resume: a run killed with SIGKILL at a random point and resumed ends bitwise
//! identical to the uninterrupted run (bodies, time series, tracks, and the summary apart from
//! the wall time).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn binary() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_ballast"))
}

fn scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/scenes/checkpoint.toml")
}

fn summary_without_wall_time(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("summary.json"))
        .unwrap()
        .lines()
        .filter(|l| !l.contains("wall_time_s"))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn killed_and_resumed_run_is_bitwise_identical() {
    let temp = tempfile::tempdir().unwrap();
    let reference = temp.path().join("reference");
    let status = Command::new(binary())
        .args([
            "run",
            scene().to_str().unwrap(),
            "--out",
            reference.to_str().unwrap(),
            "--quiet",
        ])
        .status()
        .unwrap();
    assert!(status.success());

    // Kill points spread over the run: a pseudo-random fraction of the reference's wall time
    // (from the clock, so each test run kills at a different point).
    let started = Instant::now();
    let wall = {
        let s = std::fs::read_to_string(reference.join("summary.json")).unwrap();
        let v: serde_json::Value = serde_json::from_str(&s).unwrap();
        v["wall_time_s"].as_f64().unwrap()
    };
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos();
    let fraction = 0.3 + 0.5 * (nanos % 1000) as f64 / 1000.0;
    let killed = temp.path().join("killed");
    let mut child = Command::new(binary())
        .args([
            "run",
            scene().to_str().unwrap(),
            "--out",
            killed.to_str().unwrap(),
            "--quiet",
            "--checkpoint-every",
            "0.01",
        ])
        .spawn()
        .unwrap();
    let kill_at = Duration::from_secs_f64(wall * fraction);
    while started.elapsed() < kill_at {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let finished_before_kill = child.try_wait().unwrap().is_some();
    let _ = child.kill(); // SIGKILL on Unix
    let _ = child.wait();
    if !finished_before_kill {
        assert!(
            killed.join("checkpoint.bin").exists(),
            "no checkpoint after {kill_at:?}"
        );
        assert!(
            !killed.join("bodies.csv").exists(),
            "the killed run should not have finished"
        );
        let status = Command::new(binary())
            .args(["resume", killed.to_str().unwrap(), "--quiet"])
            .status()
            .unwrap();
        assert!(status.success());
    }
    for file in ["bodies.csv", "timeseries.csv", "track.csv"] {
        let a = std::fs::read(reference.join(file)).unwrap();
        let b = std::fs::read(killed.join(file)).unwrap();
        assert!(
            a == b,
            "{file} differs after resume (killed at {fraction:.2} of the run)"
        );
    }
    assert_eq!(
        summary_without_wall_time(&reference),
        summary_without_wall_time(&killed)
    );
}

#[test]
fn resume_without_checkpoint_is_a_clear_error() {
    let temp = tempfile::tempdir().unwrap();
    let out = Command::new(binary())
        .args(["resume", temp.path().to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("no checkpoint"), "{stderr}");
    assert_eq!(stderr.lines().count(), 1);
}
