//! Plausibility warnings of `ballast check` (issue 14, point 11): sizes, amplitudes and
//! accelerations far outside what ballast is get a warning naming the unit probably meant, and
//! an EN 13450 sieve result with stones through its smallest sieve is refused with the smaller
//! sieve to add.

use std::path::Path;
use std::process::{Command, Output};

fn check(dir: &Path, name: &str, scene: &str) -> Output {
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, scene).expect("write scene");
    Command::new(env!("CARGO_BIN_EXE_ballast"))
        .args(["check".as_ref(), path.as_os_str()])
        .output()
        .expect("run ballast")
}

fn warnings(output: &Output) -> Vec<String> {
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8_lossy(&output.stderr)
        .lines()
        .filter(|l| l.starts_with("warning: "))
        .map(str::to_owned)
        .collect()
}

/// A scene with a box `width x height`, its vibration `amplitude` at `frequency` and a fill
/// through `sieves` (mm).
fn scene(width: f64, height: f64, amplitude: f64, frequency: f64, sieves: &str) -> String {
    format!(
        r#"
[simulation]
duration = 0.1

[[material]]
name = "granite"
density = 2700.0
normal_stiffness = 2.0e7
restitution = 0.3
friction = 0.6

[container]
width = {width}
height = {height}

[container.vibration]
mode = "vertical"
amplitude = {amplitude}
frequency = {frequency}

[fill]
count = 50

[fill.grading]
sieves_mm = {sieves}
passing_percent = [0.0, 100.0]
"#
    )
}

const SIEVES: &str = "[22.4, 63.0]";

fn has(warnings: &[String], parts: &[&str]) -> bool {
    warnings.iter().any(|w| parts.iter().all(|p| w.contains(p)))
}

#[test]
fn values_far_outside_ballast_are_warned_with_the_likely_unit() {
    let dir = tempfile::tempdir().expect("temp dir");
    let plausible = warnings(&check(
        dir.path(),
        "plausible",
        &scene(1.6, 0.8, 0.007, 45.0, SIEVES),
    ));
    assert!(plausible.iter().all(|w| !w.contains("far")), "{plausible:#?}");

    // Millimetres typed as metres: a 600 x 400 m box.
    let found = warnings(&check(
        dir.path(),
        "box",
        &scene(600.0, 400.0, 0.007, 45.0, SIEVES),
    ));
    assert!(
        has(
            &found,
            &[
                "container.width",
                "600 m",
                "0.05 to 20 m",
                "millimetres typed as metres",
                "0.6 m"
            ]
        ),
        "{found:#?}"
    );
    assert!(has(&found, &["container.height", "0.4 m"]), "{found:#?}");

    // Sieves in metres: "mean size 0.0 mm".
    let found = warnings(&check(
        dir.path(),
        "sieves",
        &scene(1.6, 0.8, 0.007, 45.0, "[0.0224, 0.063]"),
    ));
    assert!(
        has(
            &found,
            &[
                "fill.grading.sieves_mm[0]",
                "0.0224 mm",
                "metres typed as millimetres",
                "22.4 mm"
            ]
        ),
        "{found:#?}"
    );

    // A 7 m amplitude (57,000 m/s^2).
    let found = warnings(&check(
        dir.path(),
        "amplitude",
        &scene(1.6, 0.8, 7.0, 45.0, SIEVES),
    ));
    assert!(
        has(
            &found,
            &[
                "container.vibration.amplitude",
                "7 m",
                "millimetres typed as metres",
                "0.007 m"
            ]
        ),
        "{found:#?}"
    );
    assert!(has(&found, &["peak acceleration", "m/s^2"]), "{found:#?}");

    // A plausible amplitude at a frequency that makes 1100 g.
    let found = warnings(&check(
        dir.path(),
        "acceleration",
        &scene(1.6, 0.8, 0.007, 200.0, SIEVES),
    ));
    assert!(
        has(
            &found,
            &["container.vibration", "peak acceleration", "far above", "100 g"]
        ),
        "{found:#?}"
    );
}

#[test]
fn the_examples_are_plausible() {
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples");
    for entry in std::fs::read_dir(&examples).expect("examples") {
        let path = entry.expect("entry").path();
        // Study files (docs/studies.md) are not scenes; their base scene, `study-base.toml`, is.
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if name.starts_with("study-") && name != "study-base.toml" {
            continue;
        }
        let output = Command::new(env!("CARGO_BIN_EXE_ballast"))
            .args(["check".as_ref(), path.as_os_str()])
            .output()
            .expect("run ballast");
        let found = warnings(&output);
        assert!(
            found.iter().all(|w| !w.contains("far ")),
            "{}: {found:#?}",
            path.display()
        );
    }
}

#[test]
fn a_sieve_result_through_the_smallest_sieve_gets_the_sieve_to_add() {
    let dir = tempfile::tempdir().expect("temp dir");
    let text = scene(1.6, 0.8, 0.007, 45.0, "[22.4, 31.5, 40.0, 50.0, 63.0]").replace(
        "passing_percent = [0.0, 100.0]",
        "passing_percent = [3.0, 20.0, 60.0, 90.0, 100.0]",
    );
    let output = check(dir.path(), "en13450", &text);
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    for part in [
        "passing_percent[0]",
        "add a smaller sieve at 0 %",
        "sieves_mm = [16, 22.4, 31.5, 40, 50, 63]",
        "passing_percent = [0, 3, 20, 60, 90, 100]",
    ] {
        assert!(stderr.contains(part), "no `{part}` in {stderr}");
    }
}
