//! `ballast check` prints every warning `ballast run` prints (issue 14, point 3): the same
//! lines, from the one list of `ballast_scene::scene::warnings`.

use std::path::Path;
use std::process::{Command, Output};

fn ballast(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ballast"))
        .args(args)
        .output()
        .expect("run ballast")
}

/// The `warning:` lines of a command's stderr.
fn warning_lines(output: &Output) -> Vec<String> {
    String::from_utf8_lossy(&output.stderr)
        .lines()
        .filter(|l| l.starts_with("warning: "))
        .map(str::to_owned)
        .collect()
}

/// The `note:` lines of a command's stderr.
fn note_lines(output: &Output) -> Vec<String> {
    String::from_utf8_lossy(&output.stderr)
        .lines()
        .filter(|l| l.starts_with("note: "))
        .map(str::to_owned)
        .collect()
}

/// Checks `scene` and runs it briefly; returns the warnings of both.
fn check_and_run(dir: &Path, name: &str, scene: &str) -> (Vec<String>, Vec<String>) {
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, scene).expect("write scene");
    let check = ballast(&["check".as_ref(), path.as_os_str()]);
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stderr)
    );
    let out = dir.join(name);
    let run = ballast(&[
        "run".as_ref(),
        path.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ]);
    assert_ne!(
        run.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    (warning_lines(&check), warning_lines(&run))
}

const MATERIALS: &str = r#"
[[material]]
name = "granite"
density = 2700.0
normal_stiffness = 2.0e9
restitution = 0.3
friction = 0.6
sensitivity_depth = 0.05

[[material]]
name = "steel"
density = 7800.0
normal_stiffness = 2.0e8
restitution = 0.5
friction = 0.3
"#;

#[test]
fn check_prints_the_warnings_of_run() {
    let dir = tempfile::tempdir().expect("temp dir");
    let park = format!(
        r#"
[simulation]
duration = 0.01
dt = 0.005
integrator = "park"
{MATERIALS}
[container]
width = 0.5
height = 0.3
wall_thickness = 0.05
material = "granite"

[container.vibration]
mode = "vertical"
amplitude = 0.002
frequency = 20.0
phase = 1.0
start = 0.5

[[body]]
vertices = [[0.2, 0.0], [0.3, 0.0], [0.3, 0.1], [0.2, 0.1]]
material = "granite"
"#
    );
    let (check, run) = check_and_run(dir.path(), "park", &park);
    assert_eq!(check, run);
    for expected in [
        "material `steel` is not used",
        "dt * omega = ",
        "more than a quarter of the smallest body",
        "`phase` is only used by mode = \"combined\"",
        "the vibration starts at 0.5 s, not before the end",
    ] {
        assert!(
            check.iter().any(|w| w.contains(expected)),
            "no warning with `{expected}` in {check:#?}"
        );
    }

    let explicit = format!(
        r#"
[simulation]
duration = 0.001
integrator = "explicit"
jacobian = "full"
{MATERIALS}
[[body]]
vertices = [[0.2, 0.0], [0.3, 0.0], [0.3, 0.1], [0.2, 0.1]]
material = "steel"
"#
    );
    let (check, run) = check_and_run(dir.path(), "explicit", &explicit);
    assert_eq!(check, run);
    assert!(
        check
            .iter()
            .any(|w| w.contains("the explicit integrator uses no Jacobian")),
        "{check:#?}"
    );
}

/// A fill whose initial column of stones is taller than the box stretches the side walls: said
/// by `check` (and `run`) as a note (issue 14, point 10). A `track` id beyond the stones a fill by
/// height placed is said once the fill has run.
#[test]
fn stretched_walls_and_missing_tracked_stones_are_warned_about() {
    let dir = tempfile::tempdir().expect("temp dir");
    let fill = |target: &str, track: &str| {
        format!(
            r#"
[simulation]
duration = 0.005
integrator = "explicit"
[[material]]
name = "granite"
density = 2700.0
normal_stiffness = 2.0e7
restitution = 0.3
friction = 0.6
sensitivity_depth = 0.0015

[container]
width = 0.4
height = 0.1
wall_thickness = 0.05
material = "granite"

[fill]
method = "rain"
{target}
material = "granite"
settle_max_time = 0.02

[fill.grading]
sieves_mm = [19.0, 25.4, 38.1, 50.8]
passing_percent = [0.0, 37.5, 95.0, 100.0]

[output]
track = {track}
"#
        )
    };
    let path = dir.path().join("tall.toml");
    std::fs::write(&path, fill("count = 40", "[]")).expect("write scene");
    let check = ballast(&["check".as_ref(), path.as_os_str()]);
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stderr)
    );
    let notes = note_lines(&check);
    assert!(
        notes.iter().any(|w| w.contains("the side walls are extended to")),
        "{notes:#?}"
    );
    assert!(
        !warning_lines(&check).iter().any(|w| w.contains("side walls")),
        "a note, not a warning"
    );
    let (check, run) = check_and_run(dir.path(), "height", &fill("height = 0.05", "[0, 4000]"));
    let missing = "output.track: body 4000 does not exist after the fill";
    assert!(!check.iter().any(|w| w.contains(missing)), "{check:#?}");
    assert!(run.iter().any(|w| w.contains(missing)), "{run:#?}");
}

#[test]
fn check_notes_that_density_scaling_is_on() {
    let dir = tempfile::tempdir().unwrap();
    let scene = |scaling: &str| {
        format!(
            "[simulation]\nduration = 0.01\nintegrator = \"explicit\"\n{scaling}\n\
             [[material]]\nname = \"granite\"\ndensity = 2700.0\nnormal_stiffness = 1e7\n\
             restitution = 0.5\nfriction = 0.5\n\
             [[body]]\nvertices = [[0, 0], [0.1, 0], [0.1, 0.1], [0, 0.1]]\n"
        )
    };
    for (scaling, noted) in [("", false), ("density_scaling = 100.0", true)] {
        let path = dir.path().join("scaled.toml");
        std::fs::write(&path, scene(scaling)).expect("write scene");
        let check = ballast(&["check".as_ref(), path.as_os_str()]);
        assert!(
            check.status.success(),
            "{}",
            String::from_utf8_lossy(&check.stderr)
        );
        let notes = note_lines(&check);
        assert_eq!(
            notes.iter().any(|n| n
                .contains("simulation.density_scaling = 100: every body's inertia is 100 times")
                && n.contains("10 times lower")),
            noted,
            "{scaling}: {notes:#?}"
        );
    }
}

/// `ballast check` names a Jacobian only for Park: the cyclic sleeper's explicit fill under a
/// Park main phase printed "Explicit integrator, Block Jacobian".
#[test]
fn check_names_the_jacobian_only_for_park() {
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/sleeper-cyclic.toml");
    let text = std::fs::read_to_string(example).expect("example");
    // The example's main phase is Park-Krylov: the Block Jacobian must be named as such.
    let park = text.replacen("jacobian = \"krylov\"", "jacobian = \"block\"", 1);
    assert_ne!(park, text);
    let dir = tempfile::tempdir().expect("tempdir");
    let scene = dir.path().join("scene.toml");
    std::fs::write(&scene, park).expect("scene");
    let output = ballast(&["check".as_ref(), scene.as_os_str()]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    let line = |prefix: &str| {
        stdout
            .lines()
            .find(|l| l.trim_start().starts_with(prefix))
            .unwrap_or_else(|| panic!("no `{prefix}` line in {stdout}"))
            .to_string()
    };
    assert!(
        line("chosen step:").ends_with("Park integrator, Block Jacobian"),
        "{stdout}"
    );
    assert!(line("fill step:").ends_with("Explicit integrator"), "{stdout}");
}

/// `ballast check` of an explicit scene says how the dashpots are fitted to its step.
#[test]
fn check_prints_the_explicit_dashpot_fit() {
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/vibro-vertical.toml");
    let output = ballast(&["check".as_ref(), example.as_os_str()]);
    assert!(output.status.success());
    let stdout = String::from_utf8_lossy(&output.stdout);
    let line = stdout
        .lines()
        .find(|l| {
            l.trim_start()
                .starts_with("dashpots: fitted to the explicit step")
        })
        .unwrap_or_else(|| panic!("no dashpot line in {stdout}"));
    assert!(line.contains("restitution 0.3 at h omega = "), "{line}");
    assert!(!stdout.contains("cannot damp an impact"), "{stdout}");
}
