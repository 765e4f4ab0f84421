//! The correctness of a run as a user reads it from the output directory (issue 14): one clock
//! that ends the fill at t = 0, energy books in which placing a body is not dissipation, the
//! flag of a fill that never settled, and `--duration` moving every default derived from the
//! duration. Each test runs the real binary on a small scene written into a fresh directory.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

/// A 0.3 m box of 40 lattice-filled stones, vibrated vertically (3 mm, 40 Hz, no ramp, from
/// t = 0), Park with the block Jacobian, 0.1 s main phase, sampled every 0.01 s. The fill has
/// 2 s to settle and needs about 0.5 s.
const VIBRATED: &str = r#"
[simulation]
duration = 0.1
dt = 2.5e-4
integrator = "park"
jacobian = "block"
seed = 11
threads = 1

[output]
every = 0.01
vtk = true
track = [1]

[[material]]
name = "granite"
density = 2700.0
thickness = 1.0
normal_stiffness = 1.0e7
restitution = 0.4
friction = 0.6
sensitivity_depth = 0.002

[container]
width = 0.3
height = 0.3
wall_thickness = 0.03

[container.vibration]
mode = "vertical"
amplitude = 0.003
frequency = 40.0
start = 0.0

[fill]
method = "lattice"
count = 40
settle_max_time = 2.0

[fill.grading]
sieves_mm = [19.0, 25.0, 31.5]
passing_percent = [0.0, 50.0, 100.0]

[fill.shape]
vertices = [5, 8]
"#;

const AMPLITUDE: f64 = 0.003;
const FREQUENCY: f64 = 40.0;

/// Writes `text` as `dir/NAME.toml`.
fn write_scene(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).expect("write scene");
    path
}

/// `ballast ARGS...`.
fn ballast(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ballast"))
        .args(args)
        .output()
        .expect("the ballast binary runs")
}

/// `ballast run SCENE --out OUT --quiet EXTRA...`, which must succeed.
fn run_ok(scene: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ];
    args.extend_from_slice(extra);
    let output = ballast(&args);
    assert!(
        output.status.success(),
        "ballast {args:?} failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    output
}

fn summary(dir: &Path) -> Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("summary.json is JSON")
}

fn number(summary: &Value, key: &str) -> f64 {
    summary[key]
        .as_f64()
        .unwrap_or_else(|| panic!("summary.json: `{key}` is not a number: {}", summary[key]))
}

/// The rows of a CSV file (after `skip` lines) as maps from column name to text.
fn csv_rows(path: &Path, skip: usize) -> Vec<BTreeMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines().skip(skip);
    let header: Vec<String> = lines
        .next()
        .expect("header")
        .split(',')
        .map(str::to_owned)
        .collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(str::to_owned))
                .collect()
        })
        .collect()
}

fn field(row: &BTreeMap<String, String>, name: &str) -> f64 {
    row.get(name)
        .unwrap_or_else(|| panic!("no column `{name}`"))
        .parse()
        .unwrap_or_else(|e| panic!("`{name}` = {:?}: {e}", row[name]))
}

fn times(rows: &[BTreeMap<String, String>]) -> Vec<f64> {
    rows.iter().map(|r| field(r, "t")).collect()
}

fn assert_increasing(label: &str, t: &[f64]) {
    for pair in t.windows(2) {
        assert!(
            pair[1] > pair[0],
            "{label}: time runs backwards or stalls: {pair:?} in {t:?}"
        );
    }
}

/// The times of `timeseries.csv`, `track.csv`, `ballast.pvd` and `states/*.csv` are one
/// increasing clock; the fill's rows run from `-fill_time` to at most 0 and the main phase's
/// from 0; the box is at rest at t = 0 and then at `u(t) = A sin(omega t)`. Returns the fill
/// time.
fn assert_one_clock(dir: &Path, label: &str) -> f64 {
    let fill_time = number(&summary(dir), "fill_time");
    let series = csv_rows(&dir.join("timeseries.csv"), 0);
    let t = times(&series);
    assert_increasing(&format!("{label}: timeseries.csv"), &t);
    let every = 0.01;
    let fill: Vec<f64> = series
        .iter()
        .filter(|r| r["phase"] == "fill")
        .map(|r| field(r, "t"))
        .collect();
    assert!(fill.len() > 5, "{label}: {} fill rows", fill.len());
    assert!(
        fill[0] >= -fill_time - 1e-9 && fill[0] <= -fill_time + every,
        "{label}: the first fill row is at {}, the fill took {fill_time} s",
        fill[0]
    );
    assert!(
        *fill.last().unwrap() <= 0.0,
        "{label}: the last fill row is at {} > 0",
        fill.last().unwrap()
    );
    let main: Vec<&BTreeMap<String, String>> = series.iter().filter(|r| r["phase"] == "main").collect();
    assert_eq!(
        field(main[0], "t"),
        0.0,
        "{label}: the main phase starts at t = 0"
    );
    // The vibration's phase is the clock's: at rest at 0, then A sin(omega t).
    let omega = std::f64::consts::TAU * FREQUENCY;
    for row in &main {
        let (t, y) = (field(row, "t"), field(row, "box_y"));
        let expected = AMPLITUDE * (omega * t).sin();
        assert!(
            (y - expected).abs() < 1e-9,
            "{label}: box_y = {y} m at t = {t} s, expected u(t) = {expected} m"
        );
    }
    for row in series.iter().filter(|r| r["phase"] == "fill") {
        assert_eq!(field(row, "box_y"), 0.0, "{label}: the box moved while filling");
    }
    // The other files on the same clock.
    assert_increasing(
        &format!("{label}: track.csv"),
        &times(&csv_rows(&dir.join("track.csv"), 0)),
    );
    assert_eq!(
        times(&csv_rows(&dir.join("track.csv"), 0)),
        t,
        "{label}: track.csv and timeseries.csv"
    );
    let pvd = std::fs::read_to_string(dir.join("ballast.pvd")).expect("ballast.pvd");
    let pvd_times: Vec<f64> = pvd
        .split("timestep=\"")
        .skip(1)
        .map(|rest| rest.split('"').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(pvd_times, t, "{label}: ballast.pvd and timeseries.csv");
    let mut state_files: Vec<PathBuf> = std::fs::read_dir(dir.join("states"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    state_files.sort();
    let state_times: Vec<f64> = state_files
        .iter()
        .map(|p| {
            let text = std::fs::read_to_string(p).unwrap();
            text.lines()
                .next()
                .unwrap()
                .strip_prefix("# t = ")
                .unwrap()
                .parse()
                .unwrap()
        })
        .collect();
    assert_eq!(state_times, t, "{label}: states/*.csv and timeseries.csv");
    fill_time
}

#[test]
fn the_fill_ends_at_zero_on_one_clock_settled_or_capped() {
    let temp = tempfile::tempdir().unwrap();
    let scene = write_scene(temp.path(), "vibrated", VIBRATED);
    let settled = temp.path().join("settled");
    run_ok(&scene, &settled, &[]);
    let fill_time = assert_one_clock(&settled, "settled fill");
    assert!(
        fill_time < 1.0,
        "the fill took {fill_time} s of its 2 s: the test needs a fill that settles early"
    );
    // Capped at 0.057 s, a time the fill's settle checks (every 0.01 s) do not land on.
    let capped = temp.path().join("capped");
    run_ok(&scene, &capped, &["--max-fill-time", "0.057"]);
    let fill_time = assert_one_clock(&capped, "capped fill");
    assert!(
        (fill_time - 0.057).abs() < 2.5e-4,
        "the capped fill took {fill_time} s, not its 0.057 s"
    );
}

/// The vibrated scene without its vibration and with a free 40.5 kg sleeper (0.15 m x 0.1 m of
/// granite) placed on the bed at t = 0, sampled every 5 ms.
fn sleeper_scene() -> String {
    let text = VIBRATED.replace("every = 0.01\nvtk = true\ntrack = [1]\n", "every = 0.005\n");
    let (before, vibration) = text.split_once("[container.vibration]").expect("a vibration");
    let (_, fill) = vibration.split_once("[fill]").expect("a fill");
    format!("{before}[fill]{fill}\n[[sleeper]]\nwidth = 0.15\nheight = 0.1\nx = 0.15\n")
}

/// `dissipated_energy` of `timeseries.csv` never decreases: by round-off and the O(h) error of
/// the books (the input is a rectangle rule, the stored elastic energy that of the linear law)
/// at most 0.1 % of its final value; it starts at 0. Returns (last fill row, first main row).
fn assert_books_never_gain(dir: &Path, label: &str) -> (f64, f64) {
    let series = csv_rows(&dir.join("timeseries.csv"), 0);
    let dissipated: Vec<f64> = series.iter().map(|r| field(r, "dissipated_energy")).collect();
    let last = *dissipated.last().unwrap();
    assert!(
        last > 1.0,
        "{label}: only {last} J dissipated: the test needs a real run"
    );
    let tolerance = 1e-3 * last;
    for (k, pair) in dissipated.windows(2).enumerate() {
        assert!(
            pair[1] >= pair[0] - tolerance,
            "{label}: dissipated energy falls from {} J to {} J at t = {} s",
            pair[0],
            pair[1],
            series[k + 1]["t"]
        );
    }
    assert!(
        dissipated[0].abs() <= tolerance,
        "{label}: starts at {} J",
        dissipated[0]
    );
    let main = series
        .iter()
        .position(|r| r["phase"] == "main")
        .expect("a main phase");
    (dissipated[main - 1], dissipated[main])
}

#[test]
fn placing_a_sleeper_adds_its_energy_to_the_books_and_dissipation_never_decreases() {
    let temp = tempfile::tempdir().unwrap();
    let scene = write_scene(temp.path(), "sleeper", &sleeper_scene());
    for (label, extra) in [("settled", &[][..]), ("capped", &["--max-fill-time", "0.05"][..])] {
        let out = temp.path().join(label);
        run_ok(&scene, &out, extra);
        let (fill_end, main_start) = assert_books_never_gain(&out, label);
        // The sleeper's m g y (40.5 kg about 0.2 m up: 80 J) is not dissipated at t = 0.
        assert!(
            (main_start - fill_end).abs() < 1.0,
            "{label}: placing the sleeper changed the dissipated energy from {fill_end} J to {main_start} J"
        );
    }
    // A vibrated box (work done by a driven body) keeps the same books.
    let vibrated = write_scene(temp.path(), "vibrated", VIBRATED);
    let out = temp.path().join("vibrated");
    run_ok(&vibrated, &out, &[]);
    assert_books_never_gain(&out, "vibrated");
}

/// `text` with `from` replaced by `to`, which must occur.
fn replaced(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "scene text lacks `{from}`");
    text.replacen(from, to, 1)
}

fn warning_lines(output: &Output) -> Vec<String> {
    String::from_utf8_lossy(&output.stderr)
        .lines()
        .filter(|l| l.starts_with("warning: "))
        .map(str::to_owned)
        .collect()
}

#[test]
fn a_fill_that_never_settled_is_flagged_and_warned_about() {
    let temp = tempfile::tempdir().unwrap();
    let scene = write_scene(temp.path(), "sleeper", &sleeper_scene());
    let settled = temp.path().join("settled");
    let output = run_ok(&scene, &settled, &[]);
    assert_eq!(
        warning_lines(&output),
        Vec::<String>::new(),
        "a settled fill warns"
    );
    let summary_settled = summary(&settled);
    assert_eq!(summary_settled["fill_settled"], Value::Bool(true));
    // Each phase's wall time: both ran here, and together they fit in the whole run's.
    let (fill_wall, main_wall) = (
        number(&summary_settled, "fill_wall_time_s"),
        number(&summary_settled, "main_wall_time_s"),
    );
    let wall = number(&summary_settled, "wall_time_s");
    assert!(
        fill_wall > 0.0 && main_wall > 0.0,
        "fill {fill_wall} s, main {main_wall} s"
    );
    assert!(
        fill_wall + main_wall <= wall,
        "fill {fill_wall} + main {main_wall} > run {wall} s"
    );
    let settled_energy = number(&summary_settled, "fill_kinetic_energy");

    // Cut by --max-fill-time, and by the scene's own settle_max_time.
    let cut_scene = write_scene(
        temp.path(),
        "cut",
        &replaced(
            &sleeper_scene(),
            "settle_max_time = 2.0",
            "settle_max_time = 0.05",
        ),
    );
    for (label, scene, extra, cap) in [
        (
            "capped",
            &scene,
            &["--max-fill-time", "0.05"][..],
            "--max-fill-time",
        ),
        ("cut", &cut_scene, &[][..], "fill.settle_max_time"),
    ] {
        let out = temp.path().join(label);
        let output = run_ok(scene, &out, extra);
        let warnings = warning_lines(&output);
        assert_eq!(warnings.len(), 2, "{label}: {warnings:?}");
        assert!(
            warnings[0].starts_with("warning: the fill was cut at 0.05 s (")
                && warnings[0].contains(cap)
                && warnings[0].contains("before the bed settled"),
            "{label}: {}",
            warnings[0]
        );
        assert!(
            warnings[1].contains("sleepers are placed on a bed that has not settled"),
            "{label}: {}",
            warnings[1]
        );
        let s = summary(&out);
        assert_eq!(s["fill_settled"], Value::Bool(false), "{label}");
        let energy = number(&s, "fill_kinetic_energy");
        assert!(
            energy > 100.0 * settled_energy,
            "{label}: kinetic energy at the end of the fill {energy} J, settled {settled_energy} J"
        );
        let kept: Vec<String> = s["warnings"]
            .as_array()
            .expect("warnings")
            .iter()
            .map(|w| format!("warning: {}", w.as_str().unwrap()))
            .collect();
        assert_eq!(kept, warnings, "{label}: summary.json keeps the printed warnings");
    }
}

#[test]
fn duration_override_moves_the_vibration_stop_and_the_sampling_interval() {
    let temp = tempfile::tempdir().unwrap();
    // No `every`: the default is duration / 100; the vibration has no `stop`: the default is
    // the end of the simulation.
    let text = replaced(VIBRATED, "every = 0.01\n", "");
    let scene = write_scene(temp.path(), "defaults", &text);
    let out = temp.path().join("longer");
    run_ok(&scene, &out, &["--duration", "0.2", "--max-fill-time", "0.02"]);
    let series = csv_rows(&out.join("timeseries.csv"), 0);
    let main: Vec<&BTreeMap<String, String>> = series.iter().filter(|r| r["phase"] == "main").collect();
    assert_eq!(
        main.len(),
        101,
        "sampled every 0.2 s / 100 from 0 to 0.2 s, not every 0.1 s / 100"
    );
    let omega = std::f64::consts::TAU * FREQUENCY;
    let mut shaken_after_old_end = 0;
    for row in &main {
        let (t, y) = (field(row, "t"), field(row, "box_y"));
        let expected = AMPLITUDE * (omega * t).sin();
        assert!(
            (y - expected).abs() < 1e-9,
            "box_y = {y} m at t = {t} s, expected {expected} m: the vibration stopped early"
        );
        if t > 0.1 && y.abs() > 1e-4 {
            shaken_after_old_end += 1;
        }
    }
    assert!(
        shaken_after_old_end > 10,
        "the box shakes after the scene's own duration"
    );
    let help = ballast(&["run", "--help"]);
    let help = String::from_utf8_lossy(&help.stdout);
    assert!(
        help.contains("Every default derived from the") && help.contains("`stop`"),
        "--help says what --duration moves: {help}"
    );
}

#[test]
fn contacts_and_final_state_name_bodies_by_id_and_walls_by_name() {
    let temp = tempfile::tempdir().unwrap();
    let scene = write_scene(temp.path(), "sleeper", &sleeper_scene());
    let out = temp.path().join("out");
    // Long enough for the sleeper, dropped onto the bed, to have come to rest on it.
    run_ok(&scene, &out, &["--duration", "0.1"]);
    // bodies.csv: by scene id; the sleeper is id 0 (no [[body]] entries), the stones 1..=40.
    let bodies: BTreeMap<String, (f64, f64)> = csv_rows(&out.join("bodies.csv"), 0)
        .iter()
        .map(|r| (r["id"].clone(), (field(r, "x"), field(r, "y"))))
        .collect();
    assert_eq!(bodies.len(), 41);
    let walls = ["floor", "left", "right"];
    // final_state.csv: every body's row carries its id (walls their names), at the position
    // bodies.csv gives that id.
    let state = csv_rows(&out.join("final_state.csv"), 1);
    let mut named_walls = Vec::new();
    for row in &state {
        let id = &row["id"];
        match bodies.get(id) {
            Some(&(x, y)) => assert_eq!(
                (field(row, "x"), field(row, "y")),
                (x, y),
                "final_state.csv and bodies.csv disagree on body {id}"
            ),
            None => {
                assert!(
                    walls.contains(&id.as_str()),
                    "final_state.csv: unknown body `{id}`"
                );
                named_walls.push(id.clone());
            }
        }
    }
    assert_eq!(named_walls, walls, "the walls by name");
    // contacts.csv: both ends by id or wall name; the sleeper (id 0) rests on stones; every
    // contact with the floor is at the floor's top face (y = 0), not at its centroid.
    let contacts = csv_rows(&out.join("contacts.csv"), 0);
    assert!(contacts.len() > 20, "{} contacts", contacts.len());
    let mut on_floor = 0;
    let mut on_sleeper = 0;
    for c in &contacts {
        for end in [&c["from"], &c["to"]] {
            assert!(
                bodies.contains_key(end) || walls.contains(&end.as_str()),
                "contacts.csv: `{end}` is neither a body id nor a wall"
            );
        }
        if c["to"] == "floor" || c["from"] == "floor" {
            on_floor += 1;
            assert!(field(c, "y").abs() < 0.002, "a floor contact at y = {}", c["y"]);
        }
        if c["to"] == "0" || c["from"] == "0" {
            on_sleeper += 1;
        }
    }
    assert!(
        on_floor > 0 && on_sleeper > 0,
        "floor {on_floor}, sleeper {on_sleeper}"
    );
}

#[test]
fn a_cyclic_sleeper_load_is_recorded_in_the_time_series_and_booked_as_input() {
    let temp = tempfile::tempdir().unwrap();
    // 0.5 to 2 kN at 20 Hz from t = 0.02 s: two cycles in the 0.1 s main phase.
    let text = format!(
        "{}load_cycle = {{ min = 500.0, max = 2000.0, frequency = 20.0, start = 0.02 }}\n",
        sleeper_scene()
    );
    let scene = write_scene(temp.path(), "cyclic", &text);
    let out = temp.path().join("cyclic");
    run_ok(&scene, &out, &["--max-fill-time", "0.05"]);
    let series = csv_rows(&out.join("timeseries.csv"), 0);
    let expected = |t: f64| {
        if t <= 0.02 {
            500.0
        } else {
            500.0 + 1500.0 * 0.5 * (1.0 - (std::f64::consts::TAU * 20.0 * (t - 0.02)).cos())
        }
    };
    let mut main_rows = 0;
    let mut peak: f64 = 0.0;
    for row in &series {
        if row["phase"] == "fill" {
            assert_eq!(row["sleeper_load"], "", "no sleeper during the fill");
            continue;
        }
        main_rows += 1;
        let (t, load) = (field(row, "t"), field(row, "sleeper_load"));
        assert!((load - expected(t)).abs() < 1e-6, "t = {t} s: load {load} N");
        peak = peak.max(load);
        // The sleeper is guided vertically (the default): one reaction of its rails each.
        for column in ["guide_force_x", "guide_moment"] {
            let value = field(row, column);
            assert!(value.is_finite(), "t = {t} s: {column} = {value}");
        }
    }
    assert!(main_rows >= 20, "{main_rows} main rows");
    // The samples see the peak (t = 0.045 s) within a few per cent.
    assert!(peak > 1900.0, "peak {peak} N");
    // The load's work enters the books: dissipation still never decreases.
    assert_books_never_gain(&out, "cyclic");
}
