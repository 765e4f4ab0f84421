//! `ballast study` through the binary (`CARGO_BIN_EXE_ballast`): every validation error is one
//! line with exit code 2 and writes nothing; a 2 x 2 grid with 2 seeds on a tiny scene runs,
//! a rerun skips its finished runs (their files untouched), resumes a checkpointed one and
//! keeps a failed one unless `--retry-failed`; `collect` regathers byte for byte; and a run of
//! the study equals its scene run alone with `ballast run`.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn ballast(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ballast"))
        .args(args)
        .output()
        .expect("the ballast binary runs")
}

fn tiny_scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/scenes/study-tiny.toml")
}

/// A temporary folder with the tiny base scene as `base.toml` and `study` as `study.toml`.
fn study_dir(study: &str) -> (tempfile::TempDir, PathBuf) {
    let temp = tempfile::tempdir().unwrap();
    std::fs::copy(tiny_scene(), temp.path().join("base.toml")).unwrap();
    let file = temp.path().join("study.toml");
    std::fs::write(&file, study).unwrap();
    (temp, file)
}

fn stderr_of(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `ballast study FILE --out OUT --quiet EXTRA...`.
fn study(file: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args: Vec<&std::ffi::OsStr> = vec![
        "study".as_ref(),
        file.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ];
    args.extend(extra.iter().map(|a| std::ffi::OsStr::new(*a)));
    ballast(&args)
}

const GRID: &str = r#"
base = "base.toml"
seeds = 2
checkpoint_every = 0.02
[[axis]]
key = "material.granite.friction"
values = [0.4, 0.8]
[[axis]]
key = "container.vibration.frequency"
values = [30, 50]
"#;

#[test]
fn every_validation_error_is_one_located_line_exit_2_and_nothing_written() {
    let axis = |key: &str, values: &str| {
        format!("base = \"base.toml\"\n[[axis]]\nkey = \"{key}\"\nvalues = {values}\n")
    };
    let cases: Vec<(String, &str)> = vec![
        // An unknown key path, with the scene parser's suggestion; line 3, column 7 is the key.
        (
            axis("container.vibration.frequncy", "[30]"),
            "study.toml:3:7: key `container.vibration.frequncy`: not a scene key: unknown key `frequncy`; did you mean `frequency`?",
        ),
        (axis("material.basalt.friction", "[0.4]"), "study.toml:3:7: key `axis[0].key`: the base scene has no `material` named `basalt`"),
        // A value of the wrong type, at the value (line 4, column 15).
        (
            axis("container.vibration.frequency", "[30, \"fast\"]"),
            "study.toml:4:15: key `container.vibration.frequency`: value \"fast\": wrong type: expected a number, found string \"fast\"",
        ),
        // A point whose resolved scene is invalid, named by its parameters: a box narrower than
        // the largest stone (the error is about the fill, not the axis's key).
        (axis("container.width", "[0.3, 0.03]"), "study.toml: point width = 0.03: the resolved scene is invalid:"),
        // The study file's own keys and values.
        ("base = \"base.toml\"\nseed = 3\n[[axis]]\nkey = \"fill.count\"\nvalues = [5]\n".into(), "study.toml:2:1: unknown key `seed`; did you mean `seeds`?"),
        (
            "base = \"base.toml\"\nmode = \"zip\"\n[[axis]]\nkey = \"fill.count\"\nvalues = [5, 6]\n[[axis]]\nkey = \"material.granite.friction\"\nvalues = [0.5]\n".into(),
            "study.toml:8:11: key `axis[1].values`: mode = \"zip\" needs lists of equal length",
        ),
        (
            "base = \"base.toml\"\noutputs = [\"final_porosty\"]\n[[axis]]\nkey = \"fill.count\"\nvalues = [5]\n".into(),
            "study.toml:2:12: key `outputs[0]`: `final_porosty` is not a number of summary.json; did you mean `final_porosity`?",
        ),
        ("base = \"missing.toml\"\n[[axis]]\nkey = \"fill.count\"\nvalues = [5]\n".into(), "study.toml:1:8: key `base`: cannot read the base scene"),
    ];
    for (text, expected) in cases {
        let (temp, file) = study_dir(&text);
        let out = temp.path().join("out");
        let o = study(&file, &out, &[]);
        let err = stderr_of(&o);
        assert_eq!(o.status.code(), Some(2), "{text}\n{err}");
        assert!(err.contains(expected), "expected `{expected}` in:\n{err}");
        assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
        assert!(!out.exists(), "nothing written for {text}");
    }
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn json(path: &Path) -> Value {
    serde_json::from_slice(&read(path)).unwrap()
}

fn table(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut reader = csv::Reader::from_path(path).unwrap();
    let header = reader.headers().unwrap().iter().map(str::to_owned).collect();
    let rows = reader
        .records()
        .map(|r| r.unwrap().iter().map(str::to_owned).collect())
        .collect();
    (header, rows)
}

/// The summary's fields that do not depend on the machine or the process (wall times, threads,
/// the step profile: `report::MACHINE_KEYS`; and the path).
fn reproducible(summary: &Value) -> Vec<(String, Value)> {
    summary
        .as_object()
        .unwrap()
        .iter()
        .filter(|(k, _)| !ballast_cli::report::MACHINE_KEYS.contains(&k.as_str()) && *k != "scene")
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect()
}

#[test]
fn a_grid_study_runs_skips_resumes_retries_collects_and_equals_its_runs_alone() {
    let (temp, file) = study_dir(GRID);
    let out = temp.path().join("out");
    let o = study(&file, &out, &["--jobs", "2"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr_of(&o));

    // study.csv: a row per run (2 x 2 points x 2 seeds), the parameters, seed, status and
    // every scalar of summary.json.
    let (header, rows) = table(&out.join("study.csv"));
    assert_eq!(rows.len(), 8);
    for column in [
        "run",
        "material.granite.friction",
        "container.vibration.frequency",
        "seed",
        "status",
        "run_wall_time_s",
    ] {
        assert!(header.iter().any(|h| h == column), "{column} in {header:?}");
    }
    let first_summary = json(&out.join("runs").join(&rows[0][0]).join("summary.json"));
    for (key, value) in first_summary.as_object().unwrap() {
        if !value.is_array() && !value.is_object() {
            assert!(
                header.iter().any(|h| h == key),
                "summary scalar {key} in study.csv"
            );
        }
    }
    let column = |name: &str| header.iter().position(|h| h == name).unwrap();
    assert!(rows.iter().all(|r| r[column("status")] == "completed"));
    let seeds: Vec<&str> = rows.iter().map(|r| r[column("seed")].as_str()).collect();
    assert_eq!(seeds, ["1", "2", "1", "2", "1", "2", "1", "2"]);
    assert_eq!(rows[2][column("material.granite.friction")], "0.4");
    assert_eq!(rows[2][column("container.vibration.frequency")], "50");
    // Every name `outputs` accepts is a number of a real summary.json.
    for name in ballast_cli::study::spec::SUMMARY_NUMBERS {
        assert!(first_summary.get(name).is_some(), "{name} in summary.json");
    }
    // study_summary.csv: a row per point, n = 2, the mean and sample spread of the seeds.
    let (s_header, s_rows) = table(&out.join("study_summary.csv"));
    assert_eq!(s_rows.len(), 4);
    let n = s_header.iter().position(|h| h == "n").unwrap();
    assert!(s_rows.iter().all(|r| r[n] == "2"));
    let mean = s_header.iter().position(|h| h == "final_porosity_mean").unwrap();
    let spread = s_header.iter().position(|h| h == "final_porosity_std").unwrap();
    let p: Vec<f64> = rows[..2]
        .iter()
        .map(|r| r[column("final_porosity")].parse().unwrap())
        .collect();
    let expected_mean = (p[0] + p[1]) / 2.0;
    let expected_spread = ((p[0] - expected_mean).powi(2) + (p[1] - expected_mean).powi(2)).sqrt();
    assert_eq!(s_rows[0][mean].parse::<f64>().unwrap(), expected_mean);
    assert!((s_rows[0][spread].parse::<f64>().unwrap() - expected_spread).abs() <= 1e-15);
    assert!(out.join("plots/final_porosity_vs_friction.png").exists());
    assert!(out.join("plots/final_porosity_vs_frequency.png").exists());
    assert!(out.join("plots/timeseries_porosity.png").exists());

    // A run equals its scene run alone: the same numbers, bit for bit.
    let first = out.join("runs").join(&rows[0][0]);
    let alone = temp.path().join("alone");
    let o = ballast(&[
        "run".as_ref(),
        first.join("scene.toml").as_os_str(),
        "--out".as_ref(),
        alone.as_os_str(),
        "--quiet".as_ref(),
        "--checkpoint-every".as_ref(),
        "0.02".as_ref(),
    ]);
    assert!(o.status.success(), "{}", stderr_of(&o));
    let alone_summary = json(&alone.join("summary.json"));
    assert_eq!(reproducible(&alone_summary), reproducible(&first_summary));
    let in_table: f64 = rows[0][column("final_porosity")].parse().unwrap();
    assert_eq!(
        in_table.to_bits(),
        alone_summary["final_porosity"].as_f64().unwrap().to_bits()
    );
    assert_eq!(
        read(&alone.join("timeseries.csv")),
        read(&first.join("timeseries.csv"))
    );

    // A rerun skips every finished run: their files are untouched.
    let summaries: Vec<(PathBuf, Vec<u8>, std::time::SystemTime)> = rows
        .iter()
        .map(|r| {
            let path = out.join("runs").join(&r[0]).join("summary.json");
            let modified = std::fs::metadata(&path).unwrap().modified().unwrap();
            (path.clone(), read(&path), modified)
        })
        .collect();
    let study_csv = read(&out.join("study.csv"));
    let summary_csv = read(&out.join("study_summary.csv"));
    let o = study(&file, &out, &["--jobs", "2"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr_of(&o));
    for (path, bytes, modified) in &summaries {
        assert!(read(path) == *bytes, "{} rewritten", path.display());
        assert_eq!(
            &std::fs::metadata(path).unwrap().modified().unwrap(),
            modified,
            "{}",
            path.display()
        );
    }
    assert_eq!(read(&out.join("study.csv")), study_csv);

    // collect regathers byte for byte.
    std::fs::remove_file(out.join("study.csv")).unwrap();
    std::fs::remove_file(out.join("study_summary.csv")).unwrap();
    let o = ballast(&["study".as_ref(), "collect".as_ref(), out.as_os_str()]);
    assert!(o.status.success(), "{}", stderr_of(&o));
    assert_eq!(read(&out.join("study.csv")), study_csv);
    assert_eq!(read(&out.join("study_summary.csv")), summary_csv);

    // A run with a checkpoint and no summary is resumed (one more attempt, not a fresh start)
    // to the same numbers.
    let resumed = out.join("runs").join(&rows[1][0]);
    let before = json(&resumed.join("summary.json"));
    assert!(resumed.join("checkpoint.bin").exists());
    std::fs::remove_file(resumed.join("summary.json")).unwrap();
    let o = study(&file, &out, &[]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr_of(&o));
    let status = json(&resumed.join("status.json"));
    assert_eq!(status["attempts"], 2, "resumed, not restarted: {status}");
    assert_eq!(
        reproducible(&json(&resumed.join("summary.json"))),
        reproducible(&before)
    );
    for (path, bytes, _) in summaries.iter().filter(|(p, _, _)| !p.starts_with(&resumed)) {
        assert!(read(path) == *bytes, "{} rewritten", path.display());
    }

    // A failed run stays failed (exit 1) until --retry-failed reruns it from the start.
    let failed = out.join("runs").join(&rows[3][0]);
    std::fs::remove_file(failed.join("summary.json")).unwrap();
    let mut status: Value = json(&failed.join("status.json"));
    status["state"] = "failed".into();
    std::fs::write(failed.join("status.json"), serde_json::to_vec(&status).unwrap()).unwrap();
    let o = study(&file, &out, &[]);
    assert_eq!(o.status.code(), Some(1));
    assert!(!failed.join("summary.json").exists());
    let (_, rows_now) = table(&out.join("study.csv"));
    assert_eq!(rows_now[3][column("status")], "failed");
    let o = ballast(&["study".as_ref(), "status".as_ref(), out.as_os_str()]);
    assert!(
        String::from_utf8_lossy(&o.stdout)
            .contains("8 runs: 0 pending, 0 running, 7 completed, 1 failed, 0 interrupted")
    );
    let o = study(&file, &out, &["--retry-failed"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr_of(&o));
    assert_eq!(
        json(&failed.join("status.json"))["attempts"],
        1,
        "rerun from the start"
    );
    assert_eq!(
        reproducible(&json(&failed.join("summary.json"))),
        reproducible(&json(&summaries[3].0))
    );
}

#[test]
fn a_folder_holding_another_scene_or_other_run_options_is_refused() {
    let (temp, file) =
        study_dir("base = \"base.toml\"\n[[axis]]\nkey = \"material.granite.friction\"\nvalues = [0.5]\n");
    let out = temp.path().join("out");
    let o = study(&file, &out, &[]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr_of(&o));
    let o = study(&file, &out, &["--duration", "0.02"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr_of(&o).contains("--duration"), "{}", stderr_of(&o));
    // The base scene changes under the same folder name.
    let base = temp.path().join("base.toml");
    let text = std::fs::read_to_string(&base)
        .unwrap()
        .replace("count = 12", "count = 11");
    std::fs::write(&base, text).unwrap();
    let o = study(&file, &out, &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr_of(&o).contains("holds another scene"), "{}", stderr_of(&o));
}

#[test]
fn slurm_dry_run_writes_the_folders_and_a_job_array_script_that_runs_a_task() {
    let (temp, file) = study_dir(GRID);
    let out = temp.path().join("out");
    let o = study(
        &file,
        &out,
        &[
            "--slurm",
            "--dry-run",
            "--array-throttle",
            "3",
            "--time",
            "00:10:00",
            "--mem",
            "1G",
            "--partition",
            "debug",
            "--account",
            "proj-1",
            "--signal-lead",
            "90",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr_of(&o));
    let script = std::fs::read_to_string(out.join("slurm.sh")).unwrap();
    for line in [
        "#SBATCH --array=0-7%3",
        "#SBATCH --cpus-per-task=1",
        "#SBATCH --time=00:10:00",
        "#SBATCH --mem=1G",
        "#SBATCH --partition=debug",
        "#SBATCH --account=proj-1",
        "#SBATCH --signal=B:TERM@90",
        "#SBATCH --requeue",
        "  'friction-0.4_frequency-30_seed-1'",
        "  'friction-0.8_frequency-50_seed-2'",
    ] {
        assert!(script.lines().any(|l| l == line), "`{line}` in\n{script}");
    }
    assert!(script.contains("--checkpoint-every 0.02"), "{script}");
    assert!(script.contains(r#""$BALLAST" resume "$FOLDER""#), "{script}");
    assert!(script.contains("scontrol requeue"), "{script}");
    let runs = out.join("runs");
    assert_eq!(
        std::fs::read_dir(&runs)
            .unwrap()
            .filter(|e| e.as_ref().unwrap().path().is_dir())
            .count(),
        8
    );
    assert!(
        !runs
            .join("friction-0.4_frequency-30_seed-1/summary.json")
            .exists(),
        "nothing ran"
    );
    let o = ballast(&["study".as_ref(), "status".as_ref(), out.as_os_str()]);
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("8 runs: 8 pending"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    // The script's task 0, run by bash as Slurm would (without Slurm), runs its run.
    let o = Command::new("bash")
        .arg(out.join("slurm.sh"))
        .env("SLURM_ARRAY_TASK_ID", "0")
        .env("SLURM_ARRAY_JOB_ID", "1")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let summary = json(&runs.join("friction-0.4_frequency-30_seed-1/summary.json"));
    assert_eq!(summary["status"], "completed");
    assert_eq!(
        json(&runs.join("friction-0.4_frequency-30_seed-1/status.json"))["state"],
        "completed"
    );
    let o = ballast(&["study".as_ref(), "status".as_ref(), out.as_os_str()]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("8 runs: 7 pending, 0 running, 1 completed"));
    // A value that could add a line to the script is refused.
    let o = study(
        &file,
        &temp.path().join("other"),
        &["--slurm", "--dry-run", "--time", "1\n#SBATCH --x"],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(!temp.path().join("other").exists());
}
