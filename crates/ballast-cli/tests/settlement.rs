//! `settlement.csv` and `settlement.png` of a sleeper under a cyclic load.

use std::path::Path;
use std::process::Command;

/// The 40-stone determinism box, explicit, with a guided sleeper under a 50 Hz cyclic load.
fn scene() -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/scenes/determinism.toml");
    let text = std::fs::read_to_string(path).unwrap();
    let text = text
        .replace(
            "integrator = \"park\"\njacobian = \"block\"",
            "integrator = \"explicit\"",
        )
        .replace("dt = 2.5e-4", "dt = \"auto\"")
        .replace("every = 0.01", "every = 0.001");
    // No box vibration: the load cycle is the excitation.
    let start = text.find("[container.vibration]").unwrap();
    let end = text.find("[fill]").unwrap();
    let text = format!("{}{}", &text[..start], &text[end..]);
    format!(
        "{text}\n[[sleeper]]\nwidth = 0.1\nheight = 0.05\nx = 0.15\nguidance = \"vertical\"\n\
         load_cycle = {{ min = 200.0, max = 2000.0, frequency = 50.0, start = 0.0 }}\n"
    )
}

#[test]
fn a_cyclically_loaded_sleeper_gets_its_settlement_per_cycle() {
    let tmp = tempfile::tempdir().unwrap();
    let scene_path = tmp.path().join("scene.toml");
    std::fs::write(&scene_path, scene()).unwrap();
    let out = tmp.path().join("out");
    let output = Command::new(env!("CARGO_BIN_EXE_ballast"))
        .args([
            "run".as_ref(),
            scene_path.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
            "--quiet".as_ref(),
        ])
        .args(["--duration", "0.1", "--max-fill-time", "0.2"])
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let text = std::fs::read_to_string(out.join("settlement.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("cycle,peak_settlement,residual_settlement"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    // Five cycles of 20 ms in 0.1 s; the last ends exactly at the end of the run.
    assert!(rows.len() >= 4, "{text}");
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(row[0], (k + 1) as f64);
        // The peak is under the axle load, the residual back at the preload: never deeper.
        assert!(
            row[1] >= row[2],
            "cycle {}: peak {} below residual {}",
            k + 1,
            row[1],
            row[2]
        );
    }
    // The residual is the last sampled settlement of the cycle (t <= 0.02 s for the first).
    let series = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let header: Vec<&str> = series.lines().next().unwrap().split(',').collect();
    let column = header.iter().position(|h| *h == "sleeper_settlement").unwrap();
    let at_end_of_first = series
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[1] == "main" && f[0].parse::<f64>().unwrap() <= 0.02)
        .last()
        .expect("samples in the first cycle");
    assert_eq!(at_end_of_first[column].parse::<f64>().unwrap(), rows[0][2]);
    assert!(out.join("settlement.png").exists());
    // summary.json: the settlement at the end is the last sample's.
    let last = series.lines().last().unwrap().split(',').collect::<Vec<_>>();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    // (The CSV holds the number to 16 significant digits.)
    let at_end = summary["sleeper_settlement"].as_f64().expect("a settlement");
    let sampled = last[column].parse::<f64>().unwrap();
    assert!(
        (at_end - sampled).abs() <= 1e-12 * sampled.abs(),
        "{at_end} against {sampled}"
    );
    assert_eq!(summary["late_arrivals"].as_u64(), Some(0), "{summary}");
}
