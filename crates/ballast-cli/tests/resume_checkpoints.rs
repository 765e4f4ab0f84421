//! Checkpoint and resume, checked so that a resume which ignored the checkpoint would fail:
//!
//! - a run SIGKILLed right after its first checkpoint (during the fill) and one killed right
//!   after its first checkpoint of the main phase, resumed, end bitwise like the uninterrupted
//!   run; the test fails (never skips) if the run ends before it could be killed;
//! - the last checkpoint of a run, alone in a fresh directory, resumes to the uninterrupted
//!   run's outputs, and the same checkpoint with one velocity changed resumes to different
//!   outputs: the state comes from the checkpoint, not from re-running its scene text;
//! - with Park (block Jacobian) and with the explicit method, from a checkpoint in the fill and
//!   from one in the main phase.

mod common;

use common::summary_without_wall_time;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

fn binary() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_ballast"))
}

fn base_scene() -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/scenes/checkpoint.toml");
    std::fs::read_to_string(path).expect("tests/scenes/checkpoint.toml")
}

/// The checkpoint scene with the given integrator, written into `dir`.
fn scene(dir: &Path, integrator: &str) -> PathBuf {
    let text = base_scene();
    assert!(text.contains("integrator = \"park\""));
    let text = if integrator == "explicit" {
        text.replace("integrator = \"park\"", "integrator = \"explicit\"")
            .replace("jacobian = \"block\"\n", "")
    } else {
        text
    };
    let path = dir.join(format!("{integrator}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

fn ballast(args: &[&str]) {
    let output = Command::new(binary()).args(args).output().unwrap();
    assert!(
        output.status.success(),
        "ballast {args:?} failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
}

fn run(scene: &Path, out: &Path, extra: &[&str]) {
    let mut args = vec![
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ];
    args.extend_from_slice(extra);
    ballast(&args);
}

fn resume(dir: &Path) {
    ballast(&["resume", dir.to_str().unwrap(), "--quiet"]);
}

/// The outputs of `dir` that must equal the uninterrupted run's, byte for byte.
fn outputs(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<(String, Vec<u8>)> = ["bodies.csv", "timeseries.csv", "track.csv"]
        .iter()
        .map(|f| {
            (
                f.to_string(),
                std::fs::read(dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}")),
            )
        })
        .collect();
    files.push(("summary.json".into(), summary_without_wall_time(dir).into_bytes()));
    files
}

fn assert_same_outputs(reference: &Path, resumed: &Path, label: &str) {
    for ((file, a), (_, b)) in outputs(reference).iter().zip(outputs(resumed)) {
        assert!(*a == b, "{label}: {file} differs from the uninterrupted run");
    }
}

/// Phase (`fill` or `main`) of the last sample in `dir/timeseries.csv`, if any.
fn last_phase(dir: &Path) -> Option<String> {
    let text = std::fs::read_to_string(dir.join("timeseries.csv")).ok()?;
    let header: Vec<&str> = text.lines().next()?.split(',').collect();
    let column = header.iter().position(|h| *h == "phase")?;
    let last = text.lines().skip(1).filter(|l| !l.is_empty()).last()?;
    last.split(',').nth(column).map(str::to_string)
}

/// Starts a run with a checkpoint every 0.01 s and SIGKILLs it as soon as a checkpoint exists
/// whose time series ends in `phase`: right after its first checkpoint of that phase (the poll
/// takes a millisecond; the checkpoints are 0.01 s of simulated time, many steps, apart). Fails
/// if the run finishes first.
fn kill_after_first_checkpoint_of(scene: &Path, out: &Path, phase: &str) {
    let mut child = Command::new(binary())
        .args([
            "run",
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
            "--checkpoint-every",
            "0.01",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("{phase}: the run ended ({status}) before a checkpoint of its {phase} phase was seen");
        }
        if out.join("checkpoint.bin").exists() && last_phase(out).as_deref() == Some(phase) {
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    child.kill().unwrap(); // SIGKILL on Unix
    let status = child.wait().unwrap();
    assert!(
        !status.success(),
        "{phase}: the run had finished when it was killed"
    );
    assert!(
        !out.join("bodies.csv").exists(),
        "{phase}: the killed run wrote its final outputs"
    );
}

fn killed_runs_resume_to_the_uninterrupted_outputs(integrator: &str) {
    let temp = tempfile::tempdir().unwrap();
    let scene = scene(temp.path(), integrator);
    let reference = temp.path().join("reference");
    run(&scene, &reference, &[]);
    for phase in ["fill", "main"] {
        let killed = temp.path().join(format!("killed-{phase}"));
        kill_after_first_checkpoint_of(&scene, &killed, phase);
        resume(&killed);
        assert_same_outputs(
            &reference,
            &killed,
            &format!("{integrator}, killed in the {phase}"),
        );
    }
}

#[test]
fn park_runs_killed_in_the_fill_and_in_the_main_phase_resume_bitwise() {
    killed_runs_resume_to_the_uninterrupted_outputs("park");
}

#[test]
fn explicit_runs_killed_in_the_fill_and_in_the_main_phase_resume_bitwise() {
    killed_runs_resume_to_the_uninterrupted_outputs("explicit");
}

// ---------------------------------------------------------------------------------------------
// The checkpoint's state is the one resumed

/// Rows `(t, x, y, vx)` of the tracked body in `track.csv`, as written (shortest round-trip
/// decimal, so each parses to the exact f64 of the state).
fn track_rows(dir: &Path) -> Vec<[f64; 4]> {
    std::fs::read_to_string(dir.join("track.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|line| {
            let f: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
            [f[0], f[2], f[3], f[5]]
        })
        .collect()
}

fn positions_of(haystack: &[u8], value: f64) -> Vec<usize> {
    let needle = value.to_le_bytes();
    haystack
        .windows(8)
        .enumerate()
        .filter(|(_, w)| *w == needle)
        .map(|(i, _)| i)
        .collect()
}

/// Id of the tracked body of tests/scenes/checkpoint.toml (`output.track`).
const TRACKED: u8 = 3;

/// Whether the 8 bytes at `at` are the `vx` of a stored `track.csv` row of the tracked body with
/// centroid x `x`: postcard writes a `TrackRow` as `t`, the id (a one-byte varint below 128),
/// `x`, `y`, `angle`, `vx`, ... (plain little-endian f64). The stored `t` is not the one of the
/// output in the fill (the fill's samples are restamped at its end), so only its plausibility
/// is checked. In the world's states and Park's history the byte before `x` is the last byte
/// of the previous body's angular velocity, its sign and high exponent bits (never 3 for a
/// velocity above 1e-290 rad/s).
fn is_in_stored_track_row(checkpoint: &[u8], at: usize, x: f64) -> bool {
    let Some(x_at) = at.checked_sub(24).filter(|&x_at| x_at >= 9) else {
        return false;
    };
    let t = f64::from_le_bytes(checkpoint[x_at - 9..x_at - 1].try_into().unwrap());
    checkpoint[x_at..x_at + 8] == x.to_le_bytes()
        && checkpoint[x_at - 1] == TRACKED
        && t.is_finite()
        && t.abs() < 10.0
}

/// The checkpoint with the tracked body's x velocity raised by 0.05 m/s wherever the state is
/// stored (the world's state, and Park's velocity history, which postcard writes as plain
/// little-endian f64), but not in the samples of `track.csv` the checkpoint carries: those were
/// written before the checkpoint and must come out unchanged. The sample is found as the latest
/// tracked row whose x, y and vx all occur in the checkpoint: the state the checkpoint was
/// written at.
fn with_changed_velocity(checkpoint: &[u8], rows: &[[f64; 4]]) -> (Vec<u8>, f64) {
    let row = rows
        .iter()
        .rev()
        .find(|[_, x, y, vx]| {
            *vx != 0.0
                && [x, y, vx]
                    .iter()
                    .all(|v| !positions_of(checkpoint, **v).is_empty())
        })
        .expect("the tracked body's state at the checkpoint is in track.csv and in the checkpoint");
    let mut changed = checkpoint.to_vec();
    let state_positions: Vec<usize> = positions_of(checkpoint, row[3])
        .into_iter()
        .filter(|&at| {
            // A body in free flight keeps its velocity bitwise from sample to sample: the
            // velocity of every stored row is left alone, not only that of the last.
            !rows
                .iter()
                .any(|&[_, x, _, vx]| vx == row[3] && is_in_stored_track_row(checkpoint, at, x))
        })
        .collect();
    assert!(
        !state_positions.is_empty(),
        "the velocity occurs in the checkpoint outside its stored samples"
    );
    for at in state_positions {
        changed[at..at + 8].copy_from_slice(&(row[3] + 0.05).to_le_bytes());
    }
    (changed, row[0])
}

/// From a run's last checkpoint, copied alone into fresh directories: unchanged it resumes to
/// the uninterrupted outputs, with one velocity changed to different ones (bodies, and the time
/// series after the checkpoint but not before it).
fn checkpoint_state_is_used(integrator: &str, phase: &str) {
    let temp = tempfile::tempdir().unwrap();
    let scene = scene(temp.path(), integrator);
    // In the fill: a checkpoint every 0.01 s and a main phase shorter than that, so the last
    // checkpoint is the fill's last. In the main phase: checkpoints at 0.1 and 0.2 s of 0.3 s.
    let (every, duration) = match phase {
        "fill" => ("0.01", Some("0.005")),
        _ => ("0.1", None),
    };
    let mut caps = Vec::new();
    if let Some(d) = duration {
        caps.extend(["--duration", d]);
    }
    let reference = temp.path().join("reference");
    run(&scene, &reference, &caps);
    let checkpointed = temp.path().join("checkpointed");
    let mut args = caps.clone();
    args.extend(["--checkpoint-every", every]);
    run(&scene, &checkpointed, &args);
    let checkpoint = std::fs::read(checkpointed.join("checkpoint.bin")).expect("a checkpoint");

    let alone = temp.path().join("alone");
    std::fs::create_dir(&alone).unwrap();
    std::fs::write(alone.join("checkpoint.bin"), &checkpoint).unwrap();
    resume(&alone);
    let label = format!("{integrator}, checkpoint in the {phase}");
    assert_same_outputs(&reference, &alone, &label);

    let (changed, at) = with_changed_velocity(&checkpoint, &track_rows(&reference));
    match phase {
        "fill" => assert!(at < 0.0, "{label}: the checkpoint is at t = {at}"),
        // The first step at or after 0.2 s (the automatic step does not divide 0.2 s).
        _ => assert!(
            (0.2..0.201).contains(&at),
            "{label}: the checkpoint is at t = {at}"
        ),
    }
    let altered = temp.path().join("altered");
    std::fs::create_dir(&altered).unwrap();
    std::fs::write(altered.join("checkpoint.bin"), changed).unwrap();
    resume(&altered);
    let read = |dir: &Path, file: &str| std::fs::read_to_string(dir.join(file)).unwrap();
    assert_ne!(
        read(&reference, "bodies.csv"),
        read(&altered, "bodies.csv"),
        "{label}: a changed velocity in the checkpoint did not change the result"
    );
    // The samples up to the checkpoint come from the checkpoint itself, unchanged.
    let (reference_track, altered_track) = (read(&reference, "track.csv"), read(&altered, "track.csv"));
    let (before, after): (Vec<_>, Vec<_>) = reference_track
        .lines()
        .zip(altered_track.lines())
        .skip(1)
        .map(|(a, b)| (a.split(',').next().unwrap().parse::<f64>().unwrap(), a, b))
        .partition(|(t, _, _)| *t <= at);
    if let Some((_, a, b)) = before.iter().find(|(_, a, b)| a != b) {
        panic!("{label}: a sample before the checkpoint (t = {at}) changed:\n{a}\n{b}");
    }
    assert!(
        after.iter().any(|(_, a, b)| a != b),
        "{label}: no sample after the checkpoint changed"
    );
}

#[test]
fn park_resumes_the_state_of_its_checkpoint_in_the_fill() {
    checkpoint_state_is_used("park", "fill");
}

#[test]
fn park_resumes_the_state_of_its_checkpoint_in_the_main_phase() {
    checkpoint_state_is_used("park", "main");
}

#[test]
fn explicit_resumes_the_state_of_its_checkpoint_in_the_fill() {
    checkpoint_state_is_used("explicit", "fill");
}

#[test]
fn explicit_resumes_the_state_of_its_checkpoint_in_the_main_phase() {
    checkpoint_state_is_used("explicit", "main");
}
