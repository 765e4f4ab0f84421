//! Output that cannot fill a disk by accident (issue 12): `ballast check` prints the expected
//! output volume, and `ballast run` refuses, before writing anything, a scene whose estimate
//! exceeds `output.max_bytes` (2 GB by default) or `--max-output`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn binary() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_ballast"))
}

fn ballast(args: &[&str]) -> Output {
    Command::new(binary()).args(args).output().unwrap()
}

/// tests/scenes/checkpoint.toml (43 bodies with the walls) with `[output]` replaced by `output`.
fn scene(dir: &Path, name: &str, output: &str) -> PathBuf {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/scenes/checkpoint.toml");
    let text = std::fs::read_to_string(path).unwrap();
    let text = text.replace(
        "[output]\nevery = 0.01\ntrack = [3]\n",
        &format!("[output]\n{output}\n"),
    );
    assert!(text.contains(output), "the scene's [output] was replaced");
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// The `expected output:` line of `ballast check`: samples, state files, frames and bytes.
fn expected_output(scene: &Path) -> (u64, u64, u64, f64) {
    let output = ballast(&["check", scene.to_str().unwrap()]);
    assert!(output.status.success());
    let stdout = String::from_utf8_lossy(&output.stdout);
    let line = stdout
        .lines()
        .find_map(|l| l.trim().strip_prefix("expected output: "))
        .unwrap_or_else(|| panic!("no expected output line: {stdout}"))
        .to_string();
    let number_before = |word: &str| -> u64 {
        let end = line.find(word).unwrap_or_else(|| panic!("{word} in {line}"));
        line[..end]
            .trim_end()
            .rsplit([' ', '('])
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    let (size, unit) = line.rsplit_once("about ").unwrap().1.split_once(' ').unwrap();
    let scale = match unit.split(';').next().unwrap() {
        "B" => 1.0,
        "kB" => 1e3,
        "MB" => 1e6,
        "GB" => 1e9,
        "TB" => 1e12,
        other => panic!("unit {other}"),
    };
    (
        number_before(" samples"),
        number_before(" state files"),
        number_before(" frames"),
        size.parse::<f64>().unwrap() * scale,
    )
}

fn bytes_under(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            if e.file_type().unwrap().is_dir() {
                bytes_under(&e.path())
            } else {
                e.metadata().unwrap().len()
            }
        })
        .sum()
}

/// The estimate bounds what a run writes: samples, state files and frames are at least those
/// written, and the bytes are above the real ones and within a factor of 20 of them.
#[test]
fn check_prints_an_estimate_that_bounds_what_the_run_writes() {
    let temp = tempfile::tempdir().unwrap();
    let scene = scene(
        temp.path(),
        "frames.toml",
        "every = 0.02\nframes = true\ntrack = [3]",
    );
    let (samples, states, frames, bytes) = expected_output(&scene);
    // The fill's 0.4 s and the main phase's 0.3 s at 0.02 s, each with its first sample.
    assert_eq!((samples, states, frames), (21 + 16, 37, 37));
    let out = temp.path().join("out");
    let run = ballast(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let rows = std::fs::read_to_string(out.join("timeseries.csv"))
        .unwrap()
        .lines()
        .count() as u64
        - 1;
    let count = |folder: &str| std::fs::read_dir(out.join(folder)).unwrap().count() as u64;
    assert!(
        rows <= samples && rows + 2 >= samples,
        "{rows} rows against {samples} samples"
    );
    assert!(count("states") <= states && count("frames") <= frames);
    let written = bytes_under(&out) as f64;
    assert!(
        written <= bytes && bytes <= 20.0 * written,
        "estimate {bytes} B against {written} B written"
    );
}

/// A fine `output.every` with frames on is refused in one line, nothing written; the scene's
/// `max_bytes` and `--max-output` raise or lower the limit.
#[test]
fn run_refuses_a_scene_that_would_write_more_than_the_limit() {
    let temp = tempfile::tempdir().unwrap();
    let fine = scene(
        temp.path(),
        "fine.toml",
        "every = 1e-6\nframes = true\nvtk = true",
    );
    let (_, _, _, bytes) = expected_output(&fine);
    assert!(bytes > 2e9, "the fine scene is estimated at {bytes} B");
    let check = ballast(&["check", fine.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&check.stdout).contains("`ballast run` refuses it"));
    let out = temp.path().join("out");
    let refused = ballast(&[
        "run",
        fine.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(refused.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&refused.stderr);
    let errors: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error: ")).collect();
    assert_eq!(errors.len(), 1, "{stderr}");
    for part in [
        "fine.toml",
        "would write",
        "frames",
        "more than the limit of 2.0 GB",
        "output.max_bytes",
        "--max-output",
    ] {
        assert!(errors[0].contains(part), "{part} in {}", errors[0]);
    }
    assert!(!out.exists(), "a refused run created its output folder");

    // A small limit in the scene refuses a normal scene; --max-output lets it run.
    let small = scene(temp.path(), "small.toml", "every = 0.02\nmax_bytes = 1000");
    let refused = ballast(&[
        "run",
        small.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(
        refused.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&refused.stderr)
    );
    assert!(String::from_utf8_lossy(&refused.stderr).contains("limit of 1.0 kB (output.max_bytes)"));
    let raised = ballast(&[
        "run",
        small.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
        "--max-output",
        "1e9",
        "--duration",
        "0.01",
        "--max-fill-time",
        "0.01",
    ]);
    assert!(
        raised.status.success(),
        "{}",
        String::from_utf8_lossy(&raised.stderr)
    );
    // And a raised key accepts the fine scene (checked only, not run).
    let raised_key = scene(
        temp.path(),
        "raised.toml",
        "every = 1e-6\nframes = true\nvtk = true\nmax_bytes = 1e15",
    );
    let check = ballast(&["check", raised_key.to_str().unwrap()]);
    assert!(!String::from_utf8_lossy(&check.stdout).contains("refuses"));
}
