//! Reliability of the `ballast` program, run as a user runs it (the real binary, through
//! `CARGO_BIN_EXE_ballast`): bad input, determinism, numerical faults, lost bodies, `check`
//! and `render`. What each test guarantees is written up in `docs/reliability.md`.
//!
//! The scenes are in `tests/scenes/` (one purpose each, explained in their header comments)
//! and `tests/bad-scenes/` (one defect each, with the expected message in `expected.txt`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use ballast_cli::build;
use ballast_cli::run::{method_of, newton_of};
use ballast_cli::scene::{self, parse_scene};
use ballast_contact::{ContactMaterial, NormalDamping};
use ballast_geom::{Polygon, Vec2};
use ballast_integrate::{
    BodyDef, BodyKind, DetectionSettings, Integrator, JacobianMode, Material, Method, NewtonSettings,
    StepError, World,
};
use serde_json::Value;

// ---------------------------------------------------------------------------------------------
// Helpers

/// The repository root (two levels above this crate).
fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A scene of `tests/scenes/`.
fn scene_path(name: &str) -> PathBuf {
    repo_root().join("tests/scenes").join(name)
}

/// The text of a scene of `tests/scenes/`.
fn scene_text(name: &str) -> String {
    let path = scene_path(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// `ballast ARGS...` run in `cwd`, waited for.
fn ballast(cwd: &Path, args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ballast"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("the ballast binary runs")
}

/// `ballast run SCENE --out OUT --quiet`.
fn run_scene(scene: &Path, out: &Path) -> Output {
    let cwd = out.parent().expect("out has a parent");
    ballast(
        cwd,
        &[
            "run".as_ref(),
            scene.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
            "--quiet".as_ref(),
        ],
    )
}

fn stderr_of(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

fn stdout_of(output: &Output) -> String {
    String::from_utf8_lossy(&output.stdout).into_owned()
}

/// Writes `text` as `name` in `dir` and returns its path.
fn write_scene(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).expect("write scene");
    path
}

/// `text` with `from` replaced by `to`, which must occur (a silent no-op would make a variant
/// identical to its original and the comparison vacuous).
fn replaced(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "scene text lacks `{from}`");
    text.replacen(from, to, 1)
}

fn read_summary(dir: &Path) -> Value {
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// One CSV file as a header and rows of fields (the files are plain: no quoting).
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header = lines
        .next()
        .expect("header")
        .split(',')
        .map(str::to_owned)
        .collect();
    let rows = lines.map(|l| l.split(',').map(str::to_owned).collect()).collect();
    (header, rows)
}

/// The named columns of a CSV file as numbers (empty fields are skipped).
fn csv_columns(path: &Path, names: &[&str]) -> BTreeMap<String, Vec<f64>> {
    let (header, rows) = read_csv(path);
    let mut out = BTreeMap::new();
    for name in names {
        let c = header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("{}: no column `{name}` in {header:?}", path.display()));
        let values = rows
            .iter()
            .filter(|r| !r[c].is_empty())
            .map(|r| {
                r[c].parse::<f64>()
                    .unwrap_or_else(|e| panic!("{}: `{}`: {e}", path.display(), r[c]))
            })
            .collect();
        out.insert((*name).to_owned(), values);
    }
    out
}

/// `bodies.csv` as `id -> (x, y, vx, vy)`.
fn final_bodies(dir: &Path) -> BTreeMap<u64, [f64; 4]> {
    let (header, rows) = read_csv(&dir.join("bodies.csv"));
    assert_eq!(header, ["id", "x", "y", "angle", "vx", "vy", "omega", "area"]);
    rows.iter()
        .map(|r| {
            let f = |i: usize| r[i].parse::<f64>().expect("number");
            (r[0].parse().expect("id"), [f(1), f(2), f(4), f(5)])
        })
        .collect()
}

/// The `error:` lines of a run's stderr; every other line must be a `warning:`.
fn error_lines(stderr: &str) -> Vec<&str> {
    for line in stderr.lines() {
        assert!(
            line.starts_with("error: ") || line.starts_with("warning: "),
            "unexpected stderr line: {line:?}\n{stderr}"
        );
    }
    stderr.lines().filter(|l| l.starts_with("error: ")).collect()
}

/// The time `t = ... s` a fault diagnostic names.
fn fault_time(line: &str) -> f64 {
    let rest = line
        .split_once("t = ")
        .unwrap_or_else(|| panic!("no `t = ` in {line:?}"))
        .1;
    let number = rest
        .split_once(" s")
        .unwrap_or_else(|| panic!("no ` s` after the time in {line:?}"))
        .0;
    number
        .parse()
        .unwrap_or_else(|e| panic!("time `{number}` in {line:?}: {e}"))
}

/// `(file name, fragment)` pairs of `tests/bad-scenes/expected.txt`.
fn bad_scene_expectations() -> Vec<(String, String)> {
    let path = repo_root().join("tests/bad-scenes/expected.txt");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| {
            let (file, fragment) = l
                .split_once('\t')
                .unwrap_or_else(|| panic!("expected.txt line without a TAB: {l:?}"));
            (file.to_owned(), fragment.to_owned())
        })
        .collect()
}

/// Entries of a directory (none if it does not exist).
fn entries(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default()
}

// ---------------------------------------------------------------------------------------------
// Bad input

/// Every bad scene: `run` and `check` exit with 2, print exactly one line on stderr that names
/// the file and contains the expected fragment, do not panic and write nothing.
#[test]
fn every_bad_scene_is_refused_by_run_and_check_in_one_line_without_output() {
    let expected = bad_scene_expectations();
    assert!(
        expected.len() >= 70,
        "bad-scene corpus too small: {}",
        expected.len()
    );
    let mut failures = Vec::new();
    for (file, fragment) in &expected {
        let scene = repo_root().join("tests/bad-scenes").join(file);
        let tmp = tempfile::tempdir().expect("tempdir");
        let out = tmp.path().join("out");
        let run = ballast(
            tmp.path(),
            &[
                "run".as_ref(),
                scene.as_os_str(),
                "--out".as_ref(),
                out.as_os_str(),
                "--quiet".as_ref(),
            ],
        );
        let check = ballast(tmp.path(), &["check".as_ref(), scene.as_os_str()]);
        for (command, output) in [("run", &run), ("check", &check)] {
            let stderr = stderr_of(output);
            let lines: Vec<&str> = stderr.lines().collect();
            if output.status.code() != Some(2) {
                failures.push(format!(
                    "{command} {file}: exit code {:?}, not 2",
                    output.status.code()
                ));
            }
            if stderr.contains("panicked") {
                failures.push(format!("{command} {file}: panicked: {stderr}"));
            }
            if lines.len() != 1 {
                failures.push(format!(
                    "{command} {file}: {} lines on stderr: {stderr:?}",
                    lines.len()
                ));
                continue;
            }
            if !lines[0].contains(fragment.as_str()) {
                failures.push(format!("{command} {file}: `{}` lacks `{fragment}`", lines[0]));
            }
            if !lines[0].contains(file.as_str()) {
                failures.push(format!("{command} {file}: `{}` does not name the file", lines[0]));
            }
        }
        if stderr_of(&run) != stderr_of(&check) {
            failures.push(format!(
                "{file}: run and check differ: {:?} / {:?}",
                stderr_of(&run),
                stderr_of(&check)
            ));
        }
        if !stdout_of(&check).is_empty() {
            failures.push(format!(
                "check {file}: printed on stdout: {:?}",
                stdout_of(&check)
            ));
        }
        if out.exists() {
            failures.push(format!("run {file}: the output directory was created"));
        }
        let left = entries(tmp.path());
        if !left.is_empty() {
            failures.push(format!("{file}: files left in the working directory: {left:?}"));
        }
    }
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// Input that is not a scene file at all: a missing file, a directory, binary bytes, an empty
/// file, a bad `--duration`, and `render` of a directory that is not a run's output.
#[test]
fn unreadable_or_absurd_input_is_refused_in_one_line_with_code_2() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    let binary = dir.join("binary.toml");
    std::fs::write(&binary, [0xff, 0xfe, 0x00, 0x9f, 0x92, 0x96, b'\n', 0x00]).expect("write");
    let empty = write_scene(dir, "empty.toml", "");
    let good = scene_path("retry-cured.toml");
    let out = dir.join("out");
    let cases: Vec<(&str, Vec<&std::ffi::OsStr>, &str)> = vec![
        (
            "missing file",
            vec!["check".as_ref(), "no-such-scene.toml".as_ref()],
            "no-such-scene.toml",
        ),
        (
            "a directory",
            vec!["run".as_ref(), dir.as_os_str(), "--out".as_ref(), out.as_os_str()],
            "cannot read",
        ),
        (
            "binary bytes",
            vec!["check".as_ref(), binary.as_os_str()],
            "binary.toml",
        ),
        (
            "empty file",
            vec!["check".as_ref(), empty.as_os_str()],
            "simulation",
        ),
        (
            "negative duration",
            vec![
                "run".as_ref(),
                good.as_os_str(),
                "--out".as_ref(),
                out.as_os_str(),
                "--duration=-1".as_ref(),
            ],
            "--duration",
        ),
        (
            "NaN duration",
            vec![
                "run".as_ref(),
                good.as_os_str(),
                "--out".as_ref(),
                out.as_os_str(),
                "--duration=NaN".as_ref(),
            ],
            "--duration",
        ),
        (
            "render of a non-output",
            vec!["render".as_ref(), dir.as_os_str()],
            "shapes.csv",
        ),
        (
            "resume without a checkpoint",
            vec!["resume".as_ref(), dir.as_os_str()],
            "no checkpoint",
        ),
    ];
    let mut failures = Vec::new();
    for (what, args, fragment) in &cases {
        let output = ballast(dir, args);
        let stderr = stderr_of(&output);
        let errors: Vec<&str> = stderr.lines().filter(|l| !l.starts_with("warning: ")).collect();
        if output.status.code() != Some(2) {
            failures.push(format!("{what}: exit code {:?}: {stderr}", output.status.code()));
        }
        if stderr.contains("panicked") {
            failures.push(format!("{what}: panicked: {stderr}"));
        }
        if errors.len() != 1 || !errors[0].contains(fragment) {
            failures.push(format!(
                "{what}: expected one line with `{fragment}`, got {stderr:?}"
            ));
        }
        if out.exists() {
            failures.push(format!("{what}: the output directory was created"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// PRODUCT BUG found by the `polygon` fuzz target (issue "Reliability: determinism, checkpoint
/// and resume, numerical faults, bad input, fuzzing"; reported to the lead): a body whose
/// coordinates are finite but so large that their products overflow (1e200 m) passes the scene
/// validator; its area, mass and centroid are NaN, and `ballast run` (Park) completes with exit
/// code 0 and NaN in `bodies.csv`. Such a scene is bad input: refused in one line naming the
/// key, code 2, nothing written.
#[test]
fn a_body_with_overflowing_coordinates_is_refused() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let text = "[simulation]\nduration = 0.01\ndt = 1e-3\n\n[output]\nevery = 1e-3\n\n[[material]]\n\
                name = \"granite\"\ndensity = 2700.0\nnormal_stiffness = 1.0e7\nrestitution = 0.5\n\
                friction = 0.5\n\n[[body]]\nvertices = [[0.0, 0.0], [1e200, 2e200], [2e200, 1e200]]\n";
    let scene = write_scene(tmp.path(), "huge.toml", text);
    let out = tmp.path().join("out");
    for args in [
        vec!["check".as_ref(), scene.as_os_str()],
        vec![
            "run".as_ref(),
            scene.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
            "--quiet".as_ref(),
        ],
    ] {
        let output = ballast(tmp.path(), &args);
        let stderr = stderr_of(&output);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        let lines: Vec<&str> = stderr.lines().collect();
        assert!(
            lines.len() == 1 && lines[0].contains("body[0].vertices"),
            "{args:?}: {stderr:?}"
        );
        assert!(!out.exists(), "{args:?}: outputs were written");
    }
}

/// A damaged checkpoint (random bytes, cut short, empty) is refused in one line naming it,
/// without a panic and without outputs. (Checkpoints themselves are tested in `resume.rs`.)
#[test]
fn a_damaged_checkpoint_is_refused_in_one_line() {
    let tmp = tempfile::tempdir().expect("tempdir");
    // Deterministic noise: the top bytes of a linear congruential sequence.
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    let noise: Vec<u8> = (0..4096)
        .map(|_| {
            x = x
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (x >> 56) as u8
        })
        .collect();
    for (what, bytes) in [
        ("noise", &noise[..]),
        ("one byte", &b"x"[..]),
        ("empty", &b""[..]),
    ] {
        let dir = tmp.path().join(what.replace(' ', "-"));
        std::fs::create_dir_all(&dir).expect("dir");
        std::fs::write(dir.join("checkpoint.bin"), bytes).expect("write");
        let output = ballast(
            tmp.path(),
            &["resume".as_ref(), dir.as_os_str(), "--quiet".as_ref()],
        );
        let stderr = stderr_of(&output);
        assert!(
            !output.status.success(),
            "{what}: a damaged checkpoint was accepted"
        );
        assert!(!stderr.contains("panicked"), "{what}: {stderr}");
        let lines: Vec<&str> = stderr.lines().collect();
        assert_eq!(lines.len(), 1, "{what}: {stderr:?}");
        assert!(
            lines[0].starts_with("error: ") && lines[0].contains("checkpoint.bin"),
            "{what}: {stderr:?}"
        );
        assert!(!dir.join("summary.json").exists(), "{what}: outputs were written");
    }
}

// ---------------------------------------------------------------------------------------------
// Determinism

/// Runs `text` with `threads = 1` twice and `threads = 2` once; the final states and the time
/// series must be byte-identical and the summaries equal apart from the wall time, the thread
/// count and the scene path. Returns the summary.
fn assert_deterministic(dir: &Path, label: &str, text: &str) -> Value {
    assert!(
        text.contains("threads = 1\n"),
        "{label}: the scene must say threads = 1"
    );
    let one = write_scene(dir, &format!("{label}-1.toml"), text);
    let two = write_scene(
        dir,
        &format!("{label}-2.toml"),
        &replaced(text, "threads = 1\n", "threads = 2\n"),
    );
    let runs = [(&one, "a"), (&one, "b"), (&two, "c")];
    let mut outs = Vec::new();
    for (scene, tag) in runs {
        let out = dir.join(format!("{label}-out-{tag}"));
        let output = run_scene(scene, &out);
        assert!(output.status.success(), "{label} {tag}: {}", stderr_of(&output));
        outs.push(out);
    }
    let summaries: Vec<Value> = outs.iter().map(|o| read_summary(o)).collect();
    assert_eq!(summaries[0]["threads"], 1, "{label}");
    assert_eq!(summaries[2]["threads"], 2, "{label}");
    for file in ["bodies.csv", "timeseries.csv", "final_state.csv"] {
        let bytes: Vec<Vec<u8>> = outs
            .iter()
            .map(|o| std::fs::read(o.join(file)).expect(file))
            .collect();
        assert!(
            bytes[0] == bytes[1],
            "{label}: {file} differs between two runs with 1 thread"
        );
        assert!(
            bytes[0] == bytes[2],
            "{label}: {file} differs between 1 and 2 threads"
        );
    }
    let strip = |v: &Value| {
        let mut v = v.clone();
        let map = v.as_object_mut().expect("summary is an object");
        for key in [
            "wall_time_s",
            "fill_wall_time_s",
            "main_wall_time_s",
            "output_wall_time_s",
            "threads",
            "scene",
        ] {
            assert!(map.remove(key).is_some(), "summary lacks `{key}`");
        }
        // The step profiles' counts are the simulation's; their stage times are the clock's.
        for phase in ["fill_profile", "main_profile"] {
            let profile = map
                .get_mut(phase)
                .and_then(Value::as_object_mut)
                .unwrap_or_else(|| panic!("summary lacks `{phase}`"));
            assert!(
                profile.remove("stage_wall_s").is_some(),
                "{phase} lacks its stage times"
            );
        }
        v
    };
    assert_eq!(
        strip(&summaries[0]),
        strip(&summaries[1]),
        "{label}: summaries of two runs differ"
    );
    assert_eq!(
        strip(&summaries[0]),
        strip(&summaries[2]),
        "{label}: summaries with 1 and 2 threads differ"
    );
    summaries[0].clone()
}

/// The same scene gives the same outputs whatever the thread count and however often it is run,
/// with Park (block Jacobian) and with the explicit method.
#[test]
fn runs_are_identical_across_thread_counts_and_repeats() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let park = scene_text("determinism.toml");
    let summary = assert_deterministic(tmp.path(), "park", &park);
    // The comparison only means something if the run did what the scene says: a fill, many
    // steps, contacts, Newton work, and a completed main phase.
    assert_eq!(summary["status"], "completed", "{summary}");
    assert_eq!(summary["integrator"], "park");
    assert!(summary["stones"].as_u64() == Some(40), "{summary}");
    assert!(summary["steps"].as_u64().unwrap_or(0) > 300, "{summary}");
    assert!(summary["max_contacts"].as_u64().unwrap_or(0) > 20, "{summary}");
    assert!(
        summary["newton_iterations_total"].as_u64().unwrap_or(0) > 0,
        "{summary}"
    );
    // The main phase's step profile: its steps and work are the main phase's share of the run's.
    let profile = &summary["main_profile"];
    let count = |key: &str| {
        profile[key]
            .as_u64()
            .unwrap_or_else(|| panic!("main_profile.{key}: {profile}"))
    };
    assert!(
        count("steps") > 0 && count("steps") < summary["steps"].as_u64().unwrap(),
        "{summary}"
    );
    assert!(count("newton_iterations") > 0, "{summary}");
    assert!(
        count("newton_iterations") < summary["newton_iterations_total"].as_u64().unwrap(),
        "{summary}"
    );
    assert!(count("force_evaluations") > count("steps"), "{summary}");
    assert!(count("list_rebuilds") > 0, "{summary}");
    // The fill's profile holds the other steps, and its stages were timed.
    let fill = &summary["fill_profile"];
    assert_eq!(
        fill["steps"].as_u64().map(|s| s + count("steps")),
        summary["steps"].as_u64(),
        "{summary}"
    );
    assert!(fill["list_rebuilds"].as_u64() > Some(0), "{summary}");
    assert!(
        fill["stage_wall_s"]["near level"].as_f64() > Some(0.0),
        "{summary}"
    );

    let explicit = replaced(&park, "integrator = \"park\"", "integrator = \"explicit\"");
    let explicit = replaced(&explicit, "jacobian = \"block\"\n", "");
    // 5e-5 s is below the explicit stability limit of this scene (8.8e-5 s, `ballast check`).
    let explicit = replaced(&explicit, "dt = 2.5e-4", "dt = 5e-5");
    let summary = assert_deterministic(tmp.path(), "explicit", &explicit);
    assert_eq!(summary["status"], "completed", "{summary}");
    assert_eq!(summary["integrator"], "explicit");
    assert!(summary["max_contacts"].as_u64().unwrap_or(0) > 20, "{summary}");
    let park_bodies = std::fs::read(tmp.path().join("park-out-a/bodies.csv")).expect("park bodies");
    let explicit_bodies =
        std::fs::read(tmp.path().join("explicit-out-a/bodies.csv")).expect("explicit bodies");
    assert!(
        park_bodies != explicit_bodies,
        "Park and explicit gave the same bytes: the variant did not change"
    );
}

/// PRODUCT BUG (issue "Reliability: determinism, checkpoint and resume, numerical faults, bad
/// input, fuzzing"; reported to the lead): the contact figures of `timeseries.csv` (`contacts`,
/// `coordination`, `sliding_fraction`, `max_penetration`) and `contacts.csv` read as zero
/// whenever the contact elements changed in the last step, because `sample` uses the forces of
/// the last evaluation only if their count equals the number of elements after the step (in
/// the 1000-stone soak, 418 of 506 main-phase samples say 0 contacts). A settled bed of 40
/// stones rests on at least 40 active contacts at every sample, with a mean coordination near 2
/// (above 1.5: a rocking stone lowers it for a moment; the bug gave 0).
#[test]
fn settled_bed_samples_report_its_contacts() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let park = scene_text("determinism.toml");
    let explicit = replaced(&park, "integrator = \"park\"", "integrator = \"explicit\"");
    let explicit = replaced(&explicit, "dt = 2.5e-4", "dt = 5e-5");
    let mut failures = Vec::new();
    for (label, text) in [("park", park), ("explicit", explicit)] {
        let scene = write_scene(tmp.path(), &format!("{label}.toml"), &text);
        let out = tmp.path().join(label);
        let output = run_scene(&scene, &out);
        assert!(output.status.success(), "{label}: {}", stderr_of(&output));
        let (header, rows) = read_csv(&out.join("timeseries.csv"));
        let col = |name: &str| header.iter().position(|h| h == name).expect("column");
        let (phase, ke, contacts, coordination) = (
            col("phase"),
            col("kinetic_energy"),
            col("contacts"),
            col("coordination"),
        );
        // Settled: after the lattice has fallen (the fill runs from t = -0.4 s; the stones land
        // by -0.25 s), the 40 stones (about 20 kg) moving at less than 0.14 m/s on average.
        let settled: Vec<&Vec<String>> = rows
            .iter()
            .filter(|r| {
                let number = |c: usize| r[c].parse::<f64>().expect("number");
                r[phase] == "fill" && number(0) > -0.2 && number(ke) < 0.2
            })
            .collect();
        assert!(settled.len() >= 5, "{label}: the fill did not settle");
        for r in settled {
            let (n, z): (usize, f64) = (
                r[contacts].parse().expect("contacts"),
                r[coordination].parse().expect("z"),
            );
            if n < 40 || z < 1.5 {
                failures.push(format!("{label}: t = {}: {n} contacts, coordination {z}", r[0]));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} settled samples without their contacts:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

// ---------------------------------------------------------------------------------------------
// Numerical faults

/// What a run stopped by a fault must leave: exit code 1, one `error:` line naming the time and
/// `cause`, and summary, bodies and time series written with the last good state. Returns the
/// fault time and the output directory's summary.
fn assert_stopped_by_fault(scene: &str, cause: &str, out: &Path) -> (f64, Value) {
    let output = run_scene(&scene_path(scene), out);
    let stderr = stderr_of(&output);
    assert_eq!(output.status.code(), Some(1), "{scene}: {stderr}");
    assert!(!stderr.contains("panicked"), "{scene}: {stderr}");
    let errors = error_lines(&stderr);
    assert_eq!(errors.len(), 1, "{scene}: {stderr}");
    let line = errors[0];
    assert!(
        line.contains(scene),
        "{scene}: the diagnostic does not name the scene: {line}"
    );
    assert!(line.contains("simulation stopped"), "{line}");
    assert!(
        line.contains(cause),
        "{scene}: the diagnostic lacks `{cause}`: {line}"
    );
    assert!(
        line.contains(&out.display().to_string()),
        "the diagnostic does not say where the outputs are: {line}"
    );
    let time = fault_time(line);
    for file in ["summary.json", "bodies.csv", "timeseries.csv", "final_state.csv"] {
        assert!(out.join(file).is_file(), "{scene}: {file} was not written");
    }
    let summary = read_summary(out);
    let status = summary["status"].as_str().expect("status");
    assert!(
        status.starts_with("stopped: ") && status.contains(cause),
        "{scene}: status {status:?}"
    );
    // The last good state: every number of bodies.csv and of the time series is finite (the
    // porosity column is NaN by definition in a scene without a fill).
    for (id, b) in final_bodies(out) {
        assert!(
            b.iter().all(|v| v.is_finite()),
            "{scene}: body {id} has a non-finite final state {b:?}"
        );
    }
    let series = csv_columns(
        &out.join("timeseries.csv"),
        &["t", "kinetic_energy", "max_penetration"],
    );
    for (name, values) in &series {
        assert!(!values.is_empty(), "{scene}: empty time series");
        assert!(
            values.iter().all(|v| v.is_finite()),
            "{scene}: non-finite {name} in the time series"
        );
    }
    let last_sample = *series["t"].last().expect("a sample");
    assert!(
        last_sample <= time,
        "{scene}: a sample at t = {last_sample} after the fault at {time}"
    );
    (time, summary)
}

/// (a) A stone fired at 20 m/s into a wall goes deeper than the depth of sensitivity (0.1 mm)
/// even with halved steps.
#[test]
fn penetration_beyond_the_sensitivity_depth_stops_the_run_with_the_last_good_state() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("out");
    let (time, _) = assert_stopped_by_fault(
        "fault-deep-penetration.toml",
        "deeper than the sensitivity depth",
        &out,
    );
    // The stone's face (x = 0.11 m at t = 0) reaches the wall (x = 0.2 m) at 0.09 / 20 s; the
    // fault is within the step that crosses it.
    let arrival = 0.09 / 20.0;
    assert!(
        time > arrival && time <= arrival + 1e-3,
        "fault at {time} s, arrival at {arrival} s"
    );
    let bodies = final_bodies(&out);
    let [x, _, vx, _] = bodies[&1];
    let depth = 1e-4;
    assert!(
        x + 0.01 <= 0.2 + depth,
        "the saved stone is already deep in the wall: x = {x}"
    );
    assert!(
        x + 0.01 > 0.2 - 20.0 * 1e-3,
        "the saved state is not the last one before the wall: x = {x}"
    );
    assert!(
        (vx - 20.0).abs() < 1e-9,
        "a free flight keeps its speed: vx = {vx}"
    );
}

/// The deep-penetration diagnostic names the body whose vertex went too deep first: here the
/// stone's corner (body 1) goes into the wall (body 0), which has no vertex near the stone.
/// (It named the pair in the far level's order, "body 0 into body 1", until 73cb1fd.)
#[test]
fn deep_penetration_diagnostic_names_the_penetrating_body() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("out");
    let output = run_scene(&scene_path("fault-deep-penetration.toml"), &out);
    let stderr = stderr_of(&output);
    assert!(stderr.contains("(e.g. body 1 into body 0)"), "{stderr}");
}

/// (b) One Newton iteration with the mass matrix alone cannot resolve a stiff landing.
#[test]
fn newton_failure_stops_the_run_with_the_last_good_state() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("out");
    let (time, summary) = assert_stopped_by_fault(
        "fault-newton.toml",
        "Newton did not converge in 1 iterations",
        &out,
    );
    // Free fall of 1 mm takes sqrt(2 * 0.001 / 9.81) = 14.3 ms: the fault is at the landing.
    let landing = (2.0 * 1e-3 / 9.81_f64).sqrt();
    assert!(
        time > landing && time <= landing + 3e-3,
        "fault at {time} s, landing at {landing} s"
    );
    assert!(summary["steps"].as_u64().unwrap_or(0) >= 14, "{summary}");
    let [_, y, _, vy] = final_bodies(&out)[&1];
    // Saved at touch-down: the square's bottom (centroid - 0.01 m) is at most one step of
    // its fall below the floor surface, far from the depth of sensitivity (2 mm).
    assert!(
        y - 0.01 > -vy.abs() * 1e-3 - 1e-12,
        "the saved square has sunk into the floor: y = {y}"
    );
    assert!(
        vy < 0.0 && vy > -0.2,
        "the saved square should be falling at about 0.14 m/s: vy = {vy}"
    );
}

/// (c) A legal scene whose weight overflows a double: the first step's velocity is infinite.
#[test]
fn non_finite_state_stops_the_run_with_the_initial_state() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("out");
    let (time, summary) =
        assert_stopped_by_fault("fault-non-finite.toml", "non-finite state at body 0", &out);
    assert!(
        time > 0.0 && time <= 1e-3,
        "the very first step overflows: t = {time}"
    );
    assert_eq!(summary["steps"], 0, "{summary}");
    let [x, y, vx, vy] = final_bodies(&out)[&0];
    assert_eq!(
        [x, y, vx, vy],
        [0.0, 0.0, 0.0, 0.0],
        "the last good state is the initial one"
    );
}

/// A world with one 20 mm square flying at `speed` m/s (no gravity, nothing to hit).
fn flying_square(speed: f64) -> (World, u32) {
    let material = Material {
        name: "m".into(),
        density: 2700.0,
        thickness: 1.0,
        contact: ContactMaterial {
            normal_stiffness: 1e7,
            normal_damping: NormalDamping::Restitution(0.5),
            friction: 0.5,
            tangential_stiffness: 5e6,
            tangential_damping: 0.0,
        },
        sensitivity_depth: 1e-3,
    };
    let mut world = World::new(vec![material], Vec2::ZERO, DetectionSettings::default()).expect("world");
    let square = Polygon::rectangle(0.02, 0.02).expect("square");
    let id = world
        .add_body(BodyDef {
            shape: square,
            material: 0,
            kind: BodyKind::Dynamic,
            velocity: Vec2::new(speed, 0.0),
            angular_velocity: 0.0,
            applied_force: Vec2::ZERO,
            exciter: None,
        })
        .expect("body");
    (world, id)
}

/// Steps `world` with `method` (3 halvings, as `ballast run`) by `h` until a step fails, at
/// most `limit` steps; every accepted step must leave finite states. Returns the accepted steps
/// and the error.
fn step_until_fault(world: &mut World, method: Method, h: f64, limit: usize) -> (usize, StepError) {
    let mut integrator = Integrator::new(method, NewtonSettings::default());
    integrator.max_halvings = build::RETRY_HALVINGS;
    for accepted in 0..limit {
        if let Err(e) = integrator.step(world, h) {
            return (accepted, e);
        }
        for (i, s) in world.states().iter().enumerate() {
            assert!(
                s.position.is_finite()
                    && s.velocity.is_finite()
                    && s.angle.is_finite()
                    && s.angular_velocity.is_finite(),
                "{method}: step {} was accepted with a non-finite state of body {i}: {s:?}",
                accepted + 1
            );
        }
    }
    panic!("{method}: no fault in {limit} steps");
}

/// (c) at the library level, in mid-run: a body at 1e307 m/s overflows its position after
/// about 18 steps of 1 s. The explicit integrator must report the non-finite state with the
/// time and the body (after trying halved steps), and leave the world at its last accepted,
/// finite state.
#[test]
fn integrator_reports_a_non_finite_state_in_mid_run_and_keeps_the_last_good_state() {
    let speed = 1e307;
    let h = 1.0;
    let (mut world, id) = flying_square(speed);
    let (accepted, error) = step_until_fault(&mut world, Method::Explicit, h, 100);
    // x = n h v overflows f64::MAX = 1.797e308 at n = 18.
    assert_eq!(accepted, (f64::MAX / (speed * h)).floor() as usize, "{error}");
    match &error {
        StepError::NonFinite { time, body } => {
            assert_eq!(*body, Some(id));
            assert!(
                *time > world.time() && *time <= world.time() + h,
                "fault at {time}, world at {}",
                world.time()
            );
        }
        other => panic!("expected a non-finite state, got {other}"),
    }
    let message = error.to_string();
    assert!(
        message.starts_with("t = ") && message.contains("non-finite state at body 0"),
        "{message}"
    );
    let state = world.states()[id as usize];
    assert!(
        state.position.x >= accepted as f64 * h * speed * (1.0 - 1e-12),
        "{state:?}"
    );
}

/// The same overflow stops Park too, with every Jacobian mode, and no accepted step has a
/// non-finite state.
#[test]
fn park_reports_an_overflowing_state() {
    for mode in [JacobianMode::Block, JacobianMode::None, JacobianMode::Full] {
        let (mut world, id) = flying_square(1e307);
        let (accepted, error) = step_until_fault(&mut world, Method::Park(mode), 1.0, 40);
        assert!(
            matches!(error, StepError::NonFinite { body: Some(b), .. } if b == id),
            "Park({mode:?}): expected a non-finite state of body {id}, got {error}"
        );
        // Park's iteration works with multiples of the state (alpha q, alpha^2 q), which
        // overflow a few steps before the state itself; still in mid-run.
        assert!(accepted >= 1, "Park({mode:?}): fault at the first step");
    }
}

/// PRODUCT BUG (issue "Reliability: determinism, checkpoint and resume, numerical faults, bad
/// input, fuzzing"; reported to the lead): Park accepts NaN states. Its Newton loop takes the
/// residual norm (and the increment) with `f64::max`, which drops NaN (`f64::max(0.0, NaN) ==
/// 0.0`), so a NaN residual reads as converged and the step is accepted: the fault is never
/// reported and NaN spreads to the outputs (seen with a body of NaN mass, see
/// `a_body_with_overflowing_coordinates_is_refused`). The explicit method tests the states
/// themselves and reports it. Here a NaN velocity is put into the state of a flying square:
/// every method must stop with a non-finite-state fault naming the body.
#[test]
fn a_nan_state_is_reported_by_every_method() {
    for method in [
        Method::Explicit,
        Method::Park(JacobianMode::Block),
        Method::Park(JacobianMode::None),
        Method::Park(JacobianMode::Full),
    ] {
        let (mut world, id) = flying_square(1.0);
        let mut integrator = Integrator::new(method, NewtonSettings::default());
        integrator.max_halvings = build::RETRY_HALVINGS;
        for _ in 0..3 {
            integrator.step(&mut world, 1e-3).expect("a free flight");
        }
        world.states_mut()[id as usize].velocity.y = f64::NAN;
        world.invalidate_contacts();
        let outcome = integrator.step(&mut world, 1e-3);
        assert!(
            matches!(outcome, Err(StepError::NonFinite { body: Some(b), .. }) if b == id),
            "{method}: a NaN velocity gave {outcome:?}"
        );
    }
}

/// A fault that a retry cures does not stop the run: Newton with the mass matrix alone diverges
/// on a stiff landing at the full step and converges at half of it. The run completes, counts
/// the retries, and the square ends resting on the floor.
#[test]
fn a_fault_cured_by_halving_the_step_is_counted_and_does_not_stop_the_run() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("out");
    let output = run_scene(&scene_path("retry-cured.toml"), &out);
    assert!(output.status.success(), "{}", stderr_of(&output));
    let summary = read_summary(&out);
    assert_eq!(summary["status"], "completed", "{summary}");
    let retries = summary["retries"].as_u64().expect("retries");
    assert!(
        retries > 0,
        "no retry: the scene no longer provokes the fault it is about ({summary})"
    );
    assert_eq!(summary["steps"], 200, "{summary}");
    let [_, y, _, vy] = final_bodies(&out)[&1];
    assert!(
        (y - 0.01).abs() < 1e-4 && vy.abs() < 1e-3,
        "the square should rest on the floor: y = {y}, vy = {vy}"
    );

    // The retries are what cured it: the same world without retries stops at the landing.
    let scene = parse_scene(&scene_text("retry-cured.toml"), "retry-cured.toml").expect("scene");
    let step_until_fault = |halvings: u32| -> (usize, usize, Option<StepError>) {
        let mut built = build::build(&scene).expect("build");
        let mut integrator = Integrator::new(method_of(&scene), newton_of(&scene));
        integrator.max_halvings = halvings;
        let (mut steps, mut retries) = (0, 0);
        for _ in 0..200 {
            match integrator.step(&mut built.world, scene.simulation.dt) {
                Ok(report) => {
                    steps += 1;
                    retries += report.retries;
                }
                Err(e) => return (steps, retries, Some(e)),
            }
        }
        (steps, retries, None)
    };
    let (steps, _, error) = step_until_fault(0);
    assert!(
        matches!(error, Some(StepError::NewtonFailed { .. })),
        "without retries the landing should fail Newton, got {error:?} after {steps} steps"
    );
    let (steps, library_retries, error) = step_until_fault(build::RETRY_HALVINGS);
    assert!(error.is_none(), "with retries: {error:?} after {steps} steps");
    assert_eq!(
        library_retries as u64, retries,
        "summary.json counts the retries of the integrator"
    );
}

// ---------------------------------------------------------------------------------------------
// Lost bodies

/// Stones outside the box by the rule of `summary.json`: left of the left wall, right of the
/// right wall or below the floor (walls `thickness` thick), for a box at rest at the origin.
fn count_outside(bodies: &BTreeMap<u64, [f64; 4]>, width: f64, thickness: f64) -> usize {
    bodies
        .values()
        .filter(|[x, y, _, _]| *x < -thickness || *x > width + thickness || *y < -thickness)
        .count()
}

/// Stones thrown out of a shaken open-top box are counted in `lost_bodies`; those that stay
/// are not.
#[test]
fn stones_thrown_out_of_the_box_are_counted_as_lost() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("out");
    let output = run_scene(&scene_path("lost-stone.toml"), &out);
    assert!(output.status.success(), "{}", stderr_of(&output));
    let summary = read_summary(&out);
    assert_eq!(summary["status"], "completed", "{summary}");
    let lost = summary["lost_bodies"].as_u64().expect("lost_bodies") as usize;
    let bodies = final_bodies(&out);
    assert_eq!(bodies.len(), 10);
    // The vibration stopped at 0.5 s, so the box is back at rest at the origin.
    let outside = count_outside(&bodies, 0.25, 0.02);
    assert!(
        outside >= 1 && outside < bodies.len(),
        "the scene should throw some stones out, not all: {outside}"
    );
    assert_eq!(
        lost, outside,
        "lost_bodies disagrees with the final positions in bodies.csv"
    );
}

/// PRODUCT BUG (reported to the lead; issue "Reliability: determinism, checkpoint and resume,
/// numerical faults, bad input, fuzzing"): when every stone has left the box, the bed height is
/// 0 and writing `porosity_local.png` fails ("invalid grid: world box ... must be finite with
/// positive extent"), so the run exits 1 without `summary.json`. A run that lost all its stones
/// has still completed and must say how many it lost.
#[test]
fn a_box_that_loses_every_stone_still_completes_and_counts_them() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("out");
    let output = run_scene(&scene_path("lost-all.toml"), &out);
    assert!(
        output.status.success(),
        "exit {:?}: {}",
        output.status.code(),
        stderr_of(&output)
    );
    let summary = read_summary(&out);
    assert_eq!(summary["status"], "completed", "{summary}");
    let bodies = final_bodies(&out);
    assert_eq!(
        count_outside(&bodies, 0.25, 0.02),
        4,
        "the scene should throw all four stones out"
    );
    assert_eq!(summary["lost_bodies"], 4, "{summary}");
}

// ---------------------------------------------------------------------------------------------
// check and render

/// The number printed after `label` on a line of `text`, up to the next space.
fn printed_number(text: &str, label: &str) -> f64 {
    let rest = text
        .split_once(label)
        .unwrap_or_else(|| panic!("no `{label}` in:\n{text}"))
        .1;
    let token = rest.split_whitespace().next().expect("a number");
    token
        .parse()
        .unwrap_or_else(|e| panic!("`{token}` after `{label}`: {e}"))
}

/// The same landing with `step_control = "adaptive"`: the plain retry fails the whole step and
/// retries it at every step the square rests on the floor, the adaptive control stays at the
/// step that converges and tries the whole one again only after a growing patience. The run
/// completes with far fewer retries, samples at the same times, the square at rest; and
/// `ballast check` says which control the scene uses.
#[test]
fn the_adaptive_step_control_stops_the_retry_storm_of_a_resting_contact() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let plain_out = tmp.path().join("plain");
    let output = run_scene(&scene_path("retry-cured.toml"), &plain_out);
    assert!(output.status.success(), "{}", stderr_of(&output));
    let text = replaced(
        &scene_text("retry-cured.toml"),
        "jacobian = \"none\"\n",
        "jacobian = \"none\"\nstep_control = \"adaptive\"\n",
    );
    let scene = write_scene(tmp.path(), "adaptive.toml", &text);
    let adaptive_out = tmp.path().join("adaptive");
    let output = run_scene(&scene, &adaptive_out);
    assert!(output.status.success(), "{}", stderr_of(&output));
    let (plain, adaptive) = (read_summary(&plain_out), read_summary(&adaptive_out));
    assert_eq!(adaptive["status"], "completed", "{adaptive}");
    let retries = |s: &Value| s["retries"].as_u64().expect("retries");
    assert!(
        // Measured: 67 and 7.
        retries(&plain) > 50 && 5 * retries(&adaptive) < retries(&plain),
        "retries: plain {}, adaptive {}",
        retries(&plain),
        retries(&adaptive)
    );
    assert_eq!(adaptive["steps"], 200, "{adaptive}");
    let times = |dir: &Path| -> Vec<String> {
        std::fs::read_to_string(dir.join("timeseries.csv"))
            .expect("timeseries.csv")
            .lines()
            .skip(1)
            .map(|l| l.split(',').next().unwrap_or_default().to_owned())
            .collect()
    };
    assert_eq!(times(&adaptive_out), times(&plain_out), "the samples moved");
    let [_, y, _, vy] = final_bodies(&adaptive_out)[&1];
    assert!(
        (y - 0.01).abs() < 1e-4 && vy.abs() < 1e-3,
        "the square should rest on the floor: y = {y}, vy = {vy}"
    );
    let output = ballast(tmp.path(), &["check".as_ref(), scene.as_os_str()]);
    assert!(
        stdout_of(&output).contains("step control: adaptive, substeps from 1.250e-4 s (dt / 2^3)"),
        "{}",
        stdout_of(&output)
    );
    let output = ballast(
        tmp.path(),
        &["check".as_ref(), scene_path("retry-cured.toml").as_os_str()],
    );
    assert!(
        stdout_of(&output).contains("step control: retry"),
        "{}",
        stdout_of(&output)
    );
}

/// `ballast check` on a good scene prints the explicit stability limit and the chosen step,
/// the same numbers as the library computes, and writes nothing.
#[test]
fn check_prints_the_stability_limit_and_the_chosen_step() {
    let tmp = tempfile::tempdir().expect("tempdir");
    for name in ["determinism.toml", "lost-stone.toml"] {
        let path = scene_path(name);
        let output = ballast(tmp.path(), &["check".as_ref(), path.as_os_str()]);
        assert!(output.status.success(), "{name}: {}", stderr_of(&output));
        let stdout = stdout_of(&output);
        assert!(stdout.contains(": valid"), "{stdout}");
        let scene = scene::load_scene(&path).expect("scene");
        let limit = printed_number(&stdout, "explicit stability limit: ");
        let step = printed_number(&stdout, "chosen step: ");
        let expected_limit = scene::explicit_stability_limit(&scene);
        // Printed with 4 significant digits.
        assert!(
            (limit - expected_limit).abs() <= 1e-3 * expected_limit,
            "{name}: {limit} vs {expected_limit}"
        );
        assert!(
            (step - scene.simulation.dt).abs() <= 1e-3 * scene.simulation.dt,
            "{name}: {step}"
        );
        assert!(entries(tmp.path()).is_empty(), "check wrote files");
    }
    // Given and automatic steps are told apart.
    let output = ballast(
        tmp.path(),
        &["check".as_ref(), scene_path("determinism.toml").as_os_str()],
    );
    assert!(stdout_of(&output).contains("(given;"));
    let output = ballast(
        tmp.path(),
        &["check".as_ref(), scene_path("lost-stone.toml").as_os_str()],
    );
    assert!(stdout_of(&output).contains("(auto;"));
}

/// `ballast render DIR` remakes the frames of a run with `frames = true` from its saved states.
#[test]
fn render_makes_frames_from_a_run_output() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let text = replaced(
        &scene_text("retry-cured.toml"),
        "every = 0.002\n",
        "every = 0.05\nframes = true\n",
    );
    let text = replaced(&text, "duration = 0.2", "duration = 0.1");
    let scene = write_scene(tmp.path(), "frames.toml", &text);
    let out = tmp.path().join("out");
    let output = run_scene(&scene, &out);
    assert!(output.status.success(), "{}", stderr_of(&output));
    let states = entries(&out.join("states")).len();
    assert!(states >= 3, "states written: {states}");
    std::fs::remove_dir_all(out.join("frames")).expect("the run made frames");
    let output = ballast(tmp.path(), &["render".as_ref(), out.as_os_str()]);
    assert!(output.status.success(), "{}", stderr_of(&output));
    let first = out.join("frames/00000.png");
    assert!(first.is_file(), "no {}", first.display());
    let picture = image::open(&first).expect("a readable PNG");
    assert!(picture.width() > 100 && picture.height() > 100);
    let stdout = stdout_of(&output);
    assert!(stdout.starts_with(&format!("{states} frames in")), "{stdout}");
    assert_eq!(entries(&out.join("frames")).len(), states);
}

// ---------------------------------------------------------------------------------------------
// The output directory belongs to one run; unusable paths and flags exit 2 (issue 14)

/// `retry-cured.toml` with frames and VTK, sampled every 0.05 s for `duration` seconds.
fn frames_scene(dir: &Path, name: &str, duration: &str) -> PathBuf {
    let text = replaced(
        &scene_text("retry-cured.toml"),
        "every = 0.002\n",
        "every = 0.05\nframes = true\nvtk = true\n",
    );
    let text = replaced(&text, "duration = 0.2", &format!("duration = {duration}"));
    write_scene(dir, name, &text)
}

/// The names of the program's numbered outputs in `out/folder`.
fn numbered(out: &Path, folder: &str) -> Vec<String> {
    entries(&out.join(folder))
        .into_iter()
        .filter(|n| n.starts_with(|c: char| c.is_ascii_digit()))
        .collect()
}

#[test]
fn an_output_directory_of_another_run_is_refused_unless_force_which_clears_only_its_outputs() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let long = frames_scene(tmp.path(), "long.toml", "0.2");
    let short = frames_scene(tmp.path(), "short.toml", "0.1");
    let out = tmp.path().join("out");
    let output = run_scene(&long, &out);
    assert!(output.status.success(), "{}", stderr_of(&output));
    let long_states = numbered(&out, "states").len();
    // The user's own files in the folder and in one of its subfolders.
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    std::fs::write(out.join("frames/keep.txt"), "mine too").unwrap();
    let summary_before = std::fs::read(out.join("summary.json")).unwrap();

    let refused = run_scene(&short, &out);
    assert_eq!(refused.status.code(), Some(2), "{}", stderr_of(&refused));
    let stderr = stderr_of(&refused);
    let errors = error_lines(&stderr);
    assert_eq!(errors.len(), 1, "{stderr}");
    assert!(
        errors[0].starts_with(&format!(
            "error: {}: holds the outputs of another run",
            out.display()
        )) && errors[0].contains("--force"),
        "{stderr}"
    );
    assert_eq!(
        std::fs::read(out.join("summary.json")).unwrap(),
        summary_before,
        "a refused run touched the other run's outputs"
    );

    let cwd = out.parent().unwrap();
    let forced = ballast(
        cwd,
        &[
            "run".as_ref(),
            short.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
            "--quiet".as_ref(),
            "--force".as_ref(),
        ],
    );
    assert!(forced.status.success(), "{}", stderr_of(&forced));
    // Only the new run's frames, states and VTK files: none left over from the longer run.
    let samples = read_csv(&out.join("timeseries.csv")).1.len();
    assert!(
        samples < long_states,
        "{samples} samples, the longer run had {long_states}"
    );
    for folder in ["states", "frames", "vtk"] {
        assert_eq!(numbered(&out, folder).len(), samples, "{folder}/ after --force");
    }
    assert_eq!(std::fs::read_to_string(out.join("notes.txt")).unwrap(), "mine");
    assert_eq!(
        std::fs::read_to_string(out.join("frames/keep.txt")).unwrap(),
        "mine too"
    );
    // And `render` draws this run only.
    let rendered = ballast(cwd, &["render".as_ref(), out.as_os_str()]);
    assert!(rendered.status.success(), "{}", stderr_of(&rendered));
    assert!(stdout_of(&rendered).starts_with(&format!("{samples} frames in")));
}

/// A directory that cannot be written into, even by root: read-only permissions and, where
/// root ignores them, the immutable attribute. Returns a guard that makes it writable again.
struct ReadOnlyDir(PathBuf);

impl ReadOnlyDir {
    fn new(path: PathBuf) -> Self {
        use std::os::unix::fs::PermissionsExt;
        std::fs::create_dir(&path).unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o555)).unwrap();
        let guard = Self(path);
        if guard.writable() {
            let status = Command::new("chattr").arg("+i").arg(&guard.0).status();
            assert!(
                status.is_ok_and(|s| s.success()) && !guard.writable(),
                "cannot make {} read-only (root without chattr): the test would not test",
                guard.0.display()
            );
        }
        guard
    }

    fn writable(&self) -> bool {
        let probe = self.0.join("probe");
        let ok = std::fs::write(&probe, b"").is_ok();
        let _ = std::fs::remove_file(probe);
        ok
    }
}

impl Drop for ReadOnlyDir {
    fn drop(&mut self) {
        use std::os::unix::fs::PermissionsExt;
        let _ = Command::new("chattr").arg("-i").arg(&self.0).status();
        let _ = std::fs::set_permissions(&self.0, std::fs::Permissions::from_mode(0o755));
    }
}

#[test]
fn unusable_paths_and_bad_flags_exit_2_with_one_line_naming_the_users_path() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    let good = scene_path("retry-cured.toml");
    let file = dir.join("a-file");
    std::fs::write(&file, "not a directory").unwrap();
    let read_only = ReadOnlyDir::new(dir.join("read-only"));
    let missing = dir.join("no-such-run");
    let run_into = |out: &Path, extra: &[&str]| {
        let mut args: Vec<&std::ffi::OsStr> = vec![
            "run".as_ref(),
            good.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
            "--quiet".as_ref(),
        ];
        args.extend(extra.iter().map(|a| std::ffi::OsStr::new(*a)));
        ballast(dir, &args)
    };
    let fresh = dir.join("fresh");
    let cases: Vec<(&str, Output, String)> = vec![
        (
            "--out is a file",
            run_into(&file, &[]),
            format!("error: {}: --out is a file, not a directory", file.display()),
        ),
        (
            "--out is read-only",
            run_into(&read_only.0, &[]),
            format!(
                "error: {}: the output directory is not writable",
                read_only.0.display()
            ),
        ),
        (
            "--duration -1 (as two words)",
            run_into(&fresh, &["--duration", "-1"]),
            "error: --duration: must be a positive number of seconds, got -1".to_owned(),
        ),
        (
            "--max-fill-time -0.5",
            run_into(&fresh, &["--max-fill-time", "-0.5"]),
            "error: --max-fill-time: must be a positive number of seconds, got -0.5".to_owned(),
        ),
        (
            "resume on a missing folder",
            ballast(dir, &["resume".as_ref(), missing.as_os_str()]),
            format!("error: {}: no such output directory", missing.display()),
        ),
        (
            "resume on a file",
            ballast(dir, &["resume".as_ref(), file.as_os_str()]),
            format!("error: {}: not a directory", file.display()),
        ),
    ];
    let mut failures = Vec::new();
    for (what, output, expected) in &cases {
        let stderr = stderr_of(output);
        if output.status.code() != Some(2) {
            failures.push(format!("{what}: exit code {:?}: {stderr}", output.status.code()));
        }
        let lines: Vec<&str> = stderr.lines().collect();
        if lines.len() != 1 || !lines[0].starts_with(expected.as_str()) {
            failures.push(format!(
                "{what}: expected one line `{expected}...`, got {stderr:?}"
            ));
        }
        if stderr.contains(".tmp.") || stderr.contains("probe") {
            failures.push(format!("{what}: names an internal file: {stderr}"));
        }
    }
    assert!(!fresh.exists(), "a refused flag created the output directory");
    assert!(!missing.exists(), "resume created the directory");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

// ---------------------------------------------------------------------------------------------
// The checkpoint format (issue 14)

#[test]
fn a_checkpoint_of_another_format_or_damaged_gets_one_line_and_exit_2() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let text = replaced(
        &scene_text("checkpoint.toml"),
        "duration = 0.3",
        "duration = 0.05",
    );
    let scene = write_scene(tmp.path(), "checkpoint.toml", &text);
    let out = tmp.path().join("out");
    let cwd = out.parent().unwrap();
    let output = ballast(
        cwd,
        &[
            "run".as_ref(),
            scene.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
            "--quiet".as_ref(),
            "--checkpoint-every".as_ref(),
            "0.02".as_ref(),
        ],
    );
    assert!(output.status.success(), "{}", stderr_of(&output));
    let checkpoint = std::fs::read(out.join("checkpoint.bin")).expect("a checkpoint");
    let magic = ballast_cli::run::CHECKPOINT_MAGIC.as_slice();
    assert!(
        checkpoint.starts_with(magic),
        "the checkpoint starts with its magic"
    );
    let format_at = magic.len();
    assert_eq!(
        checkpoint[format_at..format_at + 4],
        ballast_cli::run::CHECKPOINT_FORMAT.to_le_bytes(),
        "the format version follows the magic"
    );
    // The intact checkpoint resumes.
    let intact = tmp.path().join("intact");
    std::fs::create_dir(&intact).unwrap();
    std::fs::write(intact.join("checkpoint.bin"), &checkpoint).unwrap();
    let resumed = ballast(cwd, &["resume".as_ref(), intact.as_os_str(), "--quiet".as_ref()]);
    assert!(resumed.status.success(), "{}", stderr_of(&resumed));

    let mut other_format = checkpoint.clone();
    other_format[format_at..format_at + 4].copy_from_slice(&99u32.to_le_bytes());
    let mut trailing = checkpoint.clone();
    trailing.extend_from_slice(b"junk");
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "another format",
            other_format,
            "checkpoint format 99 (written by ballast",
        ),
        (
            "cut short",
            checkpoint[..checkpoint.len() / 2].to_vec(),
            "damaged checkpoint",
        ),
        (
            "cut in its header",
            checkpoint[..magic.len() + 2].to_vec(),
            "damaged checkpoint: cut short in its header",
        ),
        (
            "trailing bytes",
            trailing,
            "damaged checkpoint: 4 bytes after the end",
        ),
        (
            "no header (bincode)",
            checkpoint[magic.len() + 4..].to_vec(),
            "not a ballast checkpoint",
        ),
    ];
    let mut failures = Vec::new();
    for (what, bytes, expected) in cases {
        let dir = tmp.path().join(what.replace(' ', "-"));
        std::fs::create_dir(&dir).unwrap();
        let path = dir.join("checkpoint.bin");
        std::fs::write(&path, bytes).unwrap();
        let output = ballast(cwd, &["resume".as_ref(), dir.as_os_str(), "--quiet".as_ref()]);
        let stderr = stderr_of(&output);
        if output.status.code() != Some(2) {
            failures.push(format!("{what}: exit code {:?}: {stderr}", output.status.code()));
        }
        let lines: Vec<&str> = stderr.lines().collect();
        let start = format!("error: {}: not a usable checkpoint: {expected}", path.display());
        if lines.len() != 1 || !lines[0].starts_with(&start) {
            failures.push(format!("{what}: expected one line `{start}...`, got {stderr:?}"));
        }
        if dir.join("summary.json").exists() {
            failures.push(format!("{what}: outputs were written"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// A run whose stdout and stderr are closed pipes (`ballast run ... 2>&1 | head -0`) completes
/// and writes its outputs: its warning in the fill, its progress lines and its closing line
/// fail to be written, and that is no reason to stop (`eprintln!` panicked there, which lost
/// the whole run).
#[test]
fn a_run_with_closed_output_streams_completes() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_ballast"))
        .args(["run".as_ref(), scene_path("determinism.toml").as_os_str()])
        .args(["--out".as_ref(), out.as_os_str()])
        // The fill is cut while the stones still move: a warning is printed mid-run.
        .args(["--max-fill-time", "0.01", "--duration", "0.02"])
        .current_dir(tmp.path())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("the ballast binary runs");
    // Close the reading ends before the run writes anything.
    drop(child.stdout.take());
    drop(child.stderr.take());
    let status = child.wait().expect("waited for");
    assert!(status.success(), "{status}");
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary.json"))
            .expect("json");
    assert_eq!(summary["status"], "completed", "{summary}");
    let warnings = summary["warnings"].as_array().expect("warnings");
    assert!(
        warnings
            .iter()
            .any(|w| w.as_str().unwrap_or("").contains("fill was cut")),
        "the run must have tried to print a warning: {summary}"
    );
}

// ---------------------------------------------------------------------------------------------
// The overlap guard (docs/near-level.md, "The overlap guard")

/// The two boxes of `tests/scenes/two-boxes-face-to-face.toml` push each other: the struck box
/// moves off, and the run's largest overlap is the small one of a held contact, with no warning.
/// Two equal triangles face to face, which no vertex cell sees, pass through each other: the
/// guard measures it and the run warns on stderr and in summary.json.
#[test]
fn the_overlap_guard_is_in_every_run_and_warns_on_a_pass_through() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("boxes");
    let output = run_scene(&scene_path("two-boxes-face-to-face.toml"), &out);
    assert!(output.status.success(), "{}", stderr_of(&output));
    let summary: Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let share = summary["max_overlap"].as_f64().unwrap();
    assert!(share > 0.0 && share < 0.05, "{share}");
    assert_eq!(summary["warnings"], serde_json::json!([]));
    let series = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    assert!(series.lines().next().unwrap().contains("max_overlap"));
    let last = std::fs::read_to_string(out.join("bodies.csv")).unwrap();
    let x_of = |id: &str| -> f64 {
        let row = last.lines().find(|l| l.starts_with(&format!("{id},"))).unwrap();
        row.split(',').nth(1).unwrap().parse().unwrap()
    };
    assert!(x_of("1") - x_of("0") > 0.09, "the boxes crossed: {last}");

    // Equal triangles (corners of 60 degrees), centred, face to face at 1 m/s.
    let triangles = scene_text("two-boxes-face-to-face.toml")
        .replace(
            "vertices = [[0.30, 0.0], [0.40, 0.0], [0.40, 0.1], [0.30, 0.1]]",
            "vertices = [[0.30, 0.05], [0.40, -0.0077350269], [0.40, 0.1077350269]]",
        )
        .replace(
            "vertices = [[0.45, 0.0], [0.55, 0.0], [0.55, 0.1], [0.45, 0.1]]",
            "vertices = [[0.41, 0.1077350269], [0.41, -0.0077350269], [0.51, 0.05]]",
        )
        .replace(
            "[container]\nwidth = 1.0\nheight = 0.5\nmaterial = \"granite\"\n",
            "",
        )
        .replace("duration = 0.3", "duration = 0.05\ngravity = [0.0, 0.0]");
    let scene = write_scene(dir.path(), "triangles.toml", &triangles);
    let out = dir.path().join("triangles");
    let output = run_scene(&scene, &out);
    assert!(output.status.success(), "{}", stderr_of(&output));
    let summary: Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert!(summary["max_overlap"].as_f64().unwrap() > 0.05, "{summary}");
    let warnings = summary["warnings"].as_array().unwrap();
    assert!(
        warnings
            .iter()
            .any(|w| w.as_str().unwrap().contains("overlapped")),
        "{warnings:?}"
    );
    assert!(
        stderr_of(&output).contains("overlapped"),
        "{}",
        stderr_of(&output)
    );
}
