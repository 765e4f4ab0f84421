//! `ballast study` through the binary: the output volume it refuses before anything runs (a
//! run over its limit, named by its point; all the runs together over the study's limit), and
//! one study at a time in an output directory (an OS lock, released when the holder is killed).

mod common;

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn tiny_scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/scenes/study-tiny.toml")
}

/// A temporary folder with the tiny base scene as `base.toml`, its `[output]` table followed
/// by `output_keys`, and `study` as `study.toml`.
fn study_dir(output_keys: &str, study: &str) -> (tempfile::TempDir, PathBuf) {
    let temp = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(tiny_scene()).unwrap();
    let base = base.replacen("[output]\n", &format!("[output]\n{output_keys}"), 1);
    std::fs::write(temp.path().join("base.toml"), base).unwrap();
    let file = temp.path().join("study.toml");
    std::fs::write(&file, study).unwrap();
    (temp, file)
}

/// `ballast study FILE --out OUT --quiet EXTRA...`.
fn study(file: &Path, out: &Path, extra: &[&str]) -> Output {
    study_command(file, out, extra)
        .output()
        .expect("the ballast binary runs")
}

fn study_command(file: &Path, out: &Path, extra: &[&str]) -> Command {
    let mut command = Command::new(common::binary());
    command
        .arg("study")
        .arg(file)
        .arg("--out")
        .arg(out)
        .arg("--quiet")
        .args(extra);
    command
}

/// Asserts a refusal: exit code 2, one line on stderr holding every one of `parts`, and no
/// output directory.
fn assert_refused(output: &Output, out: &Path, parts: &[&str]) -> String {
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert_eq!(output.status.code(), Some(2), "stderr: {stderr}");
    assert_eq!(stderr.lines().count(), 1, "one line: {stderr}");
    for part in parts {
        assert!(stderr.contains(part), "`{part}` missing from: {stderr}");
    }
    assert!(!out.exists(), "nothing written: {}", out.display());
    stderr
}

/// Two frictions, two seeds: four runs of the tiny scene (about 540 kB each, estimated).
const FOUR_RUNS: &str = r#"
base = "base.toml"
seeds = 2
[[axis]]
key = "material.granite.friction"
values = [0.4, 0.8]
"#;

#[test]
fn a_run_over_its_output_limit_is_refused_by_its_point_and_nothing_written() {
    // The second value samples every step (about 12,000 samples): about 3.6 MB, over the
    // base scene's limit of 2 MB.
    let (temp, file) = study_dir(
        "max_bytes = 2e6\n",
        "base = \"base.toml\"\nseeds = 2\n[[axis]]\nkey = \"output.every\"\nvalues = [0.01, 1e-6]\n",
    );
    let out = temp.path().join("out");
    let stderr = assert_refused(
        &study(&file, &out, &[]),
        &out,
        &[
            "error: ",
            "study.toml: point every = 0.000001, seed 1 (run every-0.000001_seed-1): the run would write ",
            "more than the limit of 2.0 MB (output.max_bytes)",
            "or --max-output BYTES",
        ],
    );
    assert!(
        !stderr.contains("every = 0.01"),
        "the first point is within its limit: {stderr}"
    );
    // --max-output overrides the scene's limit, as for `ballast run`: under it, the first
    // point's runs are refused too.
    assert_refused(
        &study(&file, &out, &["--max-output", "1e5"]),
        &out,
        &[
            "point every = 0.01, seed 1",
            "more than the limit of 100 kB (--max-output)",
        ],
    );
    // The same with --slurm: nothing written, no script.
    assert_refused(
        &study(&file, &out, &["--slurm", "--dry-run"]),
        &out,
        &["point every = 0.000001, seed 1"],
    );
}

#[test]
fn a_study_over_its_total_output_limit_is_refused_and_the_flag_or_key_raises_it() {
    let (temp, file) = study_dir("", FOUR_RUNS);
    let out = temp.path().join("out");
    // Four runs of about 540 kB: 2.1 MB together.
    assert_refused(
        &study(&file, &out, &["--max-study-output", "2e6"]),
        &out,
        &[
            "study.toml: the 4 runs would write about 2.1 MB together, more than the study's limit of 2.0 MB (--max-study-output)",
            "max_study_output = BYTES in the study file or --max-study-output BYTES",
        ],
    );
    // The study file's key, and the flag above it.
    let keyed = format!("max_study_output = 2e6\n{FOUR_RUNS}");
    std::fs::write(&file, &keyed).unwrap();
    assert_refused(
        &study(&file, &out, &[]),
        &out,
        &["more than the study's limit of 2.0 MB (max_study_output)"],
    );
    let raised = study(&file, &out, &["--max-study-output", "3e6", "--max-output", "1e6"]);
    assert!(
        raised.status.success(),
        "{}",
        String::from_utf8_lossy(&raised.stderr)
    );
    let csv = std::fs::read_to_string(out.join("study.csv")).unwrap();
    assert_eq!(csv.matches(",completed,").count(), 4, "{csv}");
    // --max-output reaches the runs of a Slurm script.
    let slurm_out = temp.path().join("slurm");
    let written = study(
        &file,
        &slurm_out,
        &[
            "--max-study-output",
            "3e6",
            "--max-output",
            "1e6",
            "--slurm",
            "--dry-run",
        ],
    );
    assert!(
        written.status.success(),
        "{}",
        String::from_utf8_lossy(&written.stderr)
    );
    let script = std::fs::read_to_string(slurm_out.join("slurm.sh")).unwrap();
    assert!(script.contains("--quiet --max-output 1000000 >>"), "{script}");
}

#[test]
fn the_default_total_limit_is_20_gb() {
    // Frames of every step: about 0.84 GB per run, under a per-run limit raised to 1 TB;
    // thirty seeds make 25 GB, over the default 20 GB.
    let (temp, file) = study_dir(
        "max_bytes = 1e12\nframes = true\n",
        "base = \"base.toml\"\nseeds = 30\n[[axis]]\nkey = \"output.every\"\nvalues = [1e-6]\n",
    );
    let out = temp.path().join("out");
    // With --slurm --dry-run (the same validation), so that a broken check writes a script, not
    // 25 GB.
    assert_refused(
        &study(&file, &out, &["--slurm", "--dry-run"]),
        &out,
        &[
            "the 30 runs would write about ",
            "more than the study's limit of 20.0 GB (the default)",
        ],
    );
}

#[test]
fn a_bad_limit_is_one_line_exit_2() {
    let (temp, file) = study_dir("", &format!("max_study_output = 0\n{FOUR_RUNS}"));
    let out = temp.path().join("out");
    assert_refused(
        &study(&file, &out, &[]),
        &out,
        &["study.toml:1:20: key `max_study_output`: must be a positive number of bytes"],
    );
    std::fs::write(&file, FOUR_RUNS).unwrap();
    for flag in ["--max-output", "--max-study-output"] {
        assert_refused(
            &study(&file, &out, &[flag, "-1"]),
            &out,
            &[&format!(
                "error: {flag}: must be a positive number of bytes, got -1"
            )],
        );
    }
}

/// kill -9 of the process group that `child` leads (a study and its runs).
fn kill_group(child: &std::process::Child) {
    let status = Command::new("kill")
        .args(["-KILL", "--", &format!("-{}", child.id())])
        .status()
        .unwrap();
    assert!(status.success(), "kill -KILL -{}", child.id());
}

/// The lock file of a study's output directory.
const LOCK_FILE: &str = "study.lock";

#[test]
fn a_study_on_a_directory_whose_lock_is_held_is_refused_and_writes_nothing() {
    let (temp, file) = study_dir("", FOUR_RUNS);
    let out = temp.path().join("out");
    std::fs::create_dir(&out).unwrap();
    let lock = std::fs::File::create(out.join(LOCK_FILE)).unwrap();
    fs4::FileExt::lock(&lock).unwrap();
    for extra in [&[][..], &["--slurm", "--dry-run"][..]] {
        let output = study(&file, &out, extra);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{extra:?}: {stderr}");
        assert_eq!(
            stderr.trim_end(),
            format!(
                "error: {}: another `ballast study` is running in this directory (it holds study.lock); wait for it to finish, stop it, or use another --out",
                out.display()
            )
        );
        let entries: Vec<_> = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(entries, [LOCK_FILE], "{extra:?}: nothing but the lock");
    }
    drop(lock);
    let output = study(&file, &out, &["--slurm", "--dry-run"]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
}

#[test]
fn a_running_study_holds_its_directory_until_it_is_killed() {
    let (temp, file) = study_dir("", FOUR_RUNS);
    let out = temp.path().join("out");
    // Runs of 100 s of simulated time: still running when the test kills them. Its own
    // process group, so that the study and its runs are killed together.
    let mut first = study_command(&file, &out, &["--duration", "100"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .process_group(0)
        .spawn()
        .unwrap();
    // The manifest is written once the lock is held.
    let manifest = out.join("study.json");
    for _ in 0..600 {
        if manifest.exists() || first.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    assert!(manifest.exists(), "the first study did not start");
    assert!(first.try_wait().unwrap().is_none(), "the first study ended early");
    // The second must be refused at once; if it is not, it would run the same 100 s runs:
    // stopped (with its runs) after a minute.
    let mut second = study_command(&file, &out, &["--duration", "100"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .process_group(0)
        .spawn()
        .unwrap();
    let mut exited = None;
    for _ in 0..600 {
        exited = second.try_wait().unwrap();
        if exited.is_some() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    if exited.is_none() {
        kill_group(&second);
        kill_group(&first);
    }
    let second = second.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert_eq!(
        second.status.code(),
        Some(2),
        "the second study was not refused: {stderr}"
    );
    assert!(
        stderr.contains("another `ballast study` is running in this directory"),
        "{stderr}"
    );
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    // kill -9 of the study and its runs: the OS releases the lock.
    kill_group(&first);
    first.wait().unwrap();
    // The next study gets past the lock to the directory's own check (its runs were made with
    // another --duration).
    let third = study(&file, &out, &["--duration", "0.01"]);
    let stderr = String::from_utf8_lossy(&third.stderr);
    assert_eq!(third.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("its runs were made with --duration 100 s, this study asks for 0.01 s"),
        "{stderr}"
    );
}
