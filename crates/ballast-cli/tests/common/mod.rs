//! Helpers shared by the tests that stop runs and resume them (`resume.rs`,
//! `resume_checkpoints.rs`, `signals.rs`, `disk_errors.rs`).
#![allow(dead_code)] // each test binary uses its own part

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The `ballast` binary under test.
pub fn binary() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_ballast"))
}

/// `tests/scenes/checkpoint.toml`: 40 stones rained for 0.4 s, then 0.3 s of vertical vibration.
pub fn checkpoint_scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/scenes/checkpoint.toml")
}

/// `ballast run` of [`checkpoint_scene`] into `out`, quiet, with a checkpoint every
/// `checkpoint_every` seconds of simulated time when given.
pub fn run_args(out: &Path, checkpoint_every: Option<&str>) -> Vec<String> {
    let mut args: Vec<String> = [
        "run",
        checkpoint_scene().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]
    .map(String::from)
    .to_vec();
    if let Some(every) = checkpoint_every {
        args.extend(["--checkpoint-every".to_string(), every.to_string()]);
    }
    args
}

/// Runs `ballast ARGS` and fails with its stderr unless it succeeds.
pub fn succeeds<S: AsRef<OsStr> + std::fmt::Debug>(args: &[S]) {
    let output = Command::new(binary()).args(args).output().unwrap();
    assert!(
        output.status.success(),
        "ballast {args:?} failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
}

/// `summary.json` of `dir` without what depends on the clock or on the process that ran it (the
/// wall times and the main phase's step profile: `report::MACHINE_KEYS` but the thread count),
/// pretty-printed.
pub fn summary_without_wall_time(dir: &Path) -> String {
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    let mut summary: serde_json::Value = serde_json::from_str(&text).unwrap();
    let map = summary.as_object_mut().expect("summary.json is an object");
    for key in ballast_cli::report::MACHINE_KEYS
        .iter()
        .filter(|k| **k != "threads")
    {
        map.remove(*key);
    }
    serde_json::to_string_pretty(&summary).unwrap()
}

/// The outputs of `resumed` that must equal the uninterrupted run's in `reference` byte for
/// byte, and its summary without the wall times.
pub fn assert_same_outputs(reference: &Path, resumed: &Path, label: &str) {
    for file in [
        "bodies.csv",
        "timeseries.csv",
        "track.csv",
        "final_state.csv",
        "contacts.csv",
    ] {
        let a = std::fs::read(reference.join(file)).unwrap();
        let b = std::fs::read(resumed.join(file)).unwrap_or_else(|e| panic!("{label}: {file}: {e}"));
        assert!(a == b, "{label}: {file} differs from the uninterrupted run");
    }
    assert_eq!(
        summary_without_wall_time(reference),
        summary_without_wall_time(resumed),
        "{label}: summary.json"
    );
}
