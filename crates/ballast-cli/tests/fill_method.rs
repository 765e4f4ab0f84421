//! `[fill] integrator`, `jacobian` and `dt`: the fill may use its own method and step, and the
//! main phase continues with the scene's from the filled bed.

use std::path::{Path, PathBuf};
use std::process::Command;

use ballast_cli::scene::{self, Integrator, Jacobian, explicit_stability_limit, parse_scene};
use serde_json::Value;

fn scene_text() -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/scenes/determinism.toml");
    std::fs::read_to_string(path).unwrap()
}

/// The determinism scene (Park-block, dt = 2.5e-4 s) with `lines` added to its `[fill]`.
fn with_fill_keys(lines: &str) -> String {
    scene_text().replace(
        "settle_max_time = 0.4\n",
        &format!("settle_max_time = 0.4\n{lines}\n"),
    )
}

#[test]
fn the_fill_takes_the_scenes_method_and_step_by_default() {
    let scene = parse_scene(&scene_text(), "inline.toml").unwrap();
    let fill = scene.fill.as_ref().unwrap();
    assert_eq!(
        (fill.integrator, fill.jacobian),
        (Integrator::Park, Jacobian::Block)
    );
    assert_eq!(fill.dt, scene.simulation.dt);
    assert!(!fill.dt_is_auto);
}

#[test]
fn a_fill_of_another_method_gets_that_methods_automatic_step() {
    let scene = parse_scene(&with_fill_keys("integrator = \"explicit\""), "inline.toml").unwrap();
    let fill = scene.fill.as_ref().unwrap();
    assert_eq!(fill.integrator, Integrator::Explicit);
    assert!(fill.dt_is_auto);
    let limit = explicit_stability_limit(&scene);
    let expected = scene::AUTO_EXPLICIT_FRACTION * limit;
    assert!(
        (fill.dt - expected).abs() <= 1e-12 * expected,
        "{} against {expected}",
        fill.dt
    );
    // The main phase keeps its own.
    assert_eq!(scene.simulation.integrator, Integrator::Park);
    assert_eq!(scene.simulation.dt, 2.5e-4);
    let given = parse_scene(
        &with_fill_keys("integrator = \"explicit\"\ndt = 1e-6"),
        "inline.toml",
    )
    .unwrap();
    let fill = given.fill.as_ref().unwrap();
    assert_eq!((fill.dt, fill.dt_is_auto), (1e-6, false));
}

#[test]
fn an_unstable_fill_step_is_refused_naming_its_key() {
    let error = parse_scene(
        &with_fill_keys("integrator = \"explicit\"\ndt = 1e-3"),
        "inline.toml",
    )
    .unwrap_err();
    let line = error.to_string();
    assert!(
        line.contains("fill.dt") && line.contains("stability limit"),
        "{line}"
    );
    let error = parse_scene(&with_fill_keys("dt = -1.0"), "inline.toml").unwrap_err();
    assert!(error.to_string().contains("fill.dt"), "{error}");
}

fn run(text: &str, dir: &Path) -> Value {
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, text).unwrap();
    let out: PathBuf = dir.join("out");
    let output = Command::new(env!("CARGO_BIN_EXE_ballast"))
        .args([
            "run".as_ref(),
            scene.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
            "--quiet".as_ref(),
        ])
        .args(["--duration", "0.03", "--max-fill-time", "0.05"])
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    serde_json::from_str(&summary).unwrap()
}

#[test]
fn a_run_fills_with_the_fills_method_and_continues_with_the_scenes() {
    let tmp = tempfile::tempdir().unwrap();
    let (same_dir, own_dir) = (tmp.path().join("same"), tmp.path().join("own"));
    std::fs::create_dir_all(&same_dir).unwrap();
    std::fs::create_dir_all(&own_dir).unwrap();
    let same = run(&scene_text(), &same_dir);
    let own = run(&with_fill_keys("integrator = \"explicit\""), &own_dir);
    assert_eq!(same["fill_method"], "park-block", "{same}");
    assert_eq!(own["fill_method"], "explicit", "{own}");
    assert_eq!(own["integrator"], "park", "{own}");
    assert_eq!(own["dt"], 2.5e-4);
    // The explicit fill takes many more, smaller steps than Park's: the step counts say which
    // method filled.
    let fill_dt = own["fill_dt"].as_f64().unwrap();
    assert!(fill_dt < 2.5e-4, "fill_dt {fill_dt}");
    let steps = |s: &Value| s["steps"].as_u64().unwrap();
    assert!(
        steps(&own) > steps(&same),
        "{} steps against {}",
        steps(&own),
        steps(&same)
    );
    // Park-block's Newton iterations are counted only in its phases: the explicit fill has none.
    let iterations = |s: &Value| s["newton_iterations_total"].as_u64().unwrap();
    assert!(iterations(&own) < iterations(&same));
}

#[test]
fn a_scaled_main_phase_starts_from_the_bed_an_unscaled_fill_made() {
    let tmp = tempfile::tempdir().unwrap();
    let (plain_dir, scaled_dir) = (tmp.path().join("plain"), tmp.path().join("scaled"));
    std::fs::create_dir_all(&plain_dir).unwrap();
    std::fs::create_dir_all(&scaled_dir).unwrap();
    let scaled_text = scene_text().replace("seed =", "density_scaling = 100.0\nseed =");
    assert_ne!(scaled_text, scene_text());
    let parsed = parse_scene(&scaled_text, "inline.toml").unwrap();
    assert_eq!(parsed.fill.as_ref().unwrap().density_scaling, 1.0);
    let plain = run(&scene_text(), &plain_dir);
    let scaled = run(&scaled_text, &scaled_dir);
    // The fill is the same rain, bitwise: it kept the real inertia.
    for key in ["fill_porosity", "fill_time", "stone_count"] {
        assert_eq!(plain[key], scaled[key], "{key}: {plain} against {scaled}");
    }
    // The main phase moved with the scaled inertia.
    assert_ne!(plain["final_porosity"], scaled["final_porosity"]);
    // With the fill scaled too, the fill itself changes.
    let both_dir = tmp.path().join("both");
    std::fs::create_dir_all(&both_dir).unwrap();
    let both = run(
        &scaled_text.replace(
            "settle_max_time = 0.4\n",
            "settle_max_time = 0.4\ndensity_scaling = 100.0\n",
        ),
        &both_dir,
    );
    assert_ne!(plain["fill_porosity"], both["fill_porosity"], "{both}");
}
