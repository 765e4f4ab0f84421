//! `cargo xtask soak`: endurance run of the real pipeline (not in CI). A thousand stones are
//! rained into a box that is then vibrated for 10 s on a circle of 7 mm at 45 Hz (the seed
//! paper's combined vibration); `--quick` runs 200 stones for 1 s. The scene is run by
//! `ballast_cli::run::run` exactly as `ballast run` runs it, then the outputs are checked:
//!
//! - the run completes (no numerical fault stops it);
//! - no stone escapes (`lost_bodies == 0` in `summary.json`);
//! - every number in `bodies.csv` and `timeseries.csv` is finite;
//! - the kinetic energy of the main phase stays below `2 M v_box^2`: every stone moving at twice
//!   the box's peak speed `v_box = A omega sqrt(1 + |cos phase|)`, the speed a stone gets from
//!   an elastic bounce off a wall moving at `v_box` (M the total mass of the stones);
//! - the deepest penetration stays below the depth of sensitivity.
//!
//! It prints its figures (steps, wall time, retries, energies, porosity) as a table.

use anyhow::{Context, bail};
use ballast_cli::run::{self, RunOptions};
use ballast_scene::scene::parse_scene;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Options.
#[derive(clap::Args)]
pub struct Args {
    /// 200 stones for 1 s of vibration instead of 1000 stones for 10 s.
    #[arg(long)]
    pub quick: bool,
    /// Number of stones (overrides the preset).
    #[arg(long)]
    pub stones: Option<usize>,
    /// Seconds of vibration (overrides the preset).
    #[arg(long)]
    pub seconds: Option<f64>,
    /// `park` or `explicit`.
    #[arg(long, default_value = "explicit")]
    pub integrator: String,
    /// Output directory (default `target/soak/quick` or `target/soak/full`).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Vibration amplitude (m), frequency (Hz), horizontal lag (rad) and start (s) of the soak.
const AMPLITUDE: f64 = 0.007;
const FREQUENCY: f64 = 45.0;
const PHASE: f64 = std::f64::consts::FRAC_PI_2;
const START: f64 = 0.1;
/// Density (kg/m^3) and thickness (m) of the stones.
const DENSITY: f64 = 2700.0;
const THICKNESS: f64 = 1.0;
/// Contact stiffness, N/m, and depth of sensitivity, m. Under this vibration the box floor and
/// walls must give the whole bed about `M A omega^2` (1e6 N for 1000 stones) through the stones
/// touching them; with the examples' `k = 2e7 N/m` and `d = 1.5 mm` the deepest penetration of
/// 1000 stones reached `d` after 0.79 s (a fault). `k = 5e7 N/m` and `d = 4 mm` (a fifth of the
/// smallest sieve) keep it well inside the cells.
const STIFFNESS: f64 = 5.0e7;
const SENSITIVITY_DEPTH: f64 = 0.004;
/// Factor of `M v_box^2` the kinetic energy must stay below.
const ENERGY_FACTOR: f64 = 2.0;

/// The soak scene: `stones` stones of AREMA No. 4 grading rained into a box `width` wide and
/// `height` high, vibrated from `START` for `seconds`.
fn scene_text(stones: usize, seconds: f64, width: f64, height: f64, integrator: &str) -> String {
    format!(
        r#"# Soak scene written by `cargo xtask soak`.
description = "soak: {stones} stones, {seconds} s of combined vibration, 7 mm at 45 Hz"

[simulation]
duration = {duration}
dt = "auto"
integrator = "{integrator}"
seed = 2024
threads = 0

[output]
every = 0.02

[[material]]
name = "granite"
density = {DENSITY}
thickness = {THICKNESS}
normal_stiffness = {STIFFNESS:e}
restitution = 0.3
friction = 0.6
tangential_stiffness = {tangential:e}
sensitivity_depth = {SENSITIVITY_DEPTH}

[container]
width = {width}
height = {height}
wall_thickness = 0.1

[container.vibration]
mode = "combined"
amplitude = {AMPLITUDE}
frequency = {FREQUENCY}
phase = {PHASE}
start = {START}
ramp = 0.05

[fill]
method = "rain"
count = {stones}
settle_max_time = 1.5

[fill.grading]
sieves_mm = [19.0, 25.4, 38.1, 50.8]
passing_percent = [0.0, 37.5, 95.0, 100.0]

[fill.shape]
vertices = [5, 9]
elongation = [1.0, 1.6]
irregularity = 0.3
convex = true
"#,
        duration = START + seconds,
        tangential = 0.5 * STIFFNESS,
    )
}

/// Rows of a CSV file as `(header, rows)`.
fn read_csv(path: &Path) -> anyhow::Result<(Vec<String>, Vec<Vec<String>>)> {
    let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
    let mut lines = text.lines();
    let header = lines
        .next()
        .context("empty file")?
        .split(',')
        .map(str::to_owned)
        .collect();
    Ok((
        header,
        lines.map(|l| l.split(',').map(str::to_owned).collect()).collect(),
    ))
}

/// Fields of a CSV file that are not finite numbers (empty fields and the `skip` columns are
/// left out), as `row:column=value`.
fn non_finite_fields(path: &Path, skip: &[&str]) -> anyhow::Result<Vec<String>> {
    let (header, rows) = read_csv(path)?;
    let mut bad = Vec::new();
    for (r, row) in rows.iter().enumerate() {
        for (name, value) in header.iter().zip(row) {
            if skip.contains(&name.as_str()) || value.is_empty() {
                continue;
            }
            if !value.parse::<f64>().is_ok_and(f64::is_finite) {
                bad.push(format!("{}:{} {name}={value}", path.display(), r + 2));
            }
        }
    }
    Ok(bad)
}

fn column(header: &[String], name: &str) -> anyhow::Result<usize> {
    header
        .iter()
        .position(|h| h == name)
        .with_context(|| format!("no column `{name}`"))
}

/// Runs the task.
pub fn run(args: Args) -> anyhow::Result<()> {
    // Presets: a bed about as deep as it is wide (200 stones: 0.33 m deep, 1000: about 1 m),
    // which shares the load of the vibration between floor and walls, and walls well above it
    // so that the vibration does not throw stones over them.
    let (preset_stones, seconds, preset_width, height) = match args.quick {
        true => (200, 1.0, 0.7, 0.8),
        false => (1000, 10.0, 1.2, 1.6),
    };
    let stones = args.stones.unwrap_or(preset_stones);
    let seconds = args.seconds.unwrap_or(seconds);
    // Another count keeps the bed as deep as the preset's.
    let width = (preset_width * stones as f64 / preset_stones as f64).max(0.4);
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = args.out.unwrap_or_else(|| {
        root.join("target/soak")
            .join(if args.quick { "quick" } else { "full" })
    });
    std::fs::create_dir_all(&out).with_context(|| out.display().to_string())?;
    let text = scene_text(stones, seconds, width, height, &args.integrator);
    let scene_path = out.join("soak.toml");
    std::fs::write(&scene_path, &text).with_context(|| scene_path.display().to_string())?;
    let scene = parse_scene(&text, &scene_path.display().to_string()).map_err(|e| anyhow::anyhow!("{e}"))?;
    println!(
        "soak: {stones} stones, box {width:.2} x {height} m, {seconds} s of combined vibration ({} mm, {} Hz), {} dt = {:.3e} s -> {}",
        AMPLITUDE * 1e3,
        FREQUENCY,
        args.integrator,
        scene.simulation.dt,
        out.display()
    );
    // Outputs of an earlier soak must not pass for this one's.
    for file in ["summary.json", "bodies.csv", "timeseries.csv"] {
        let path = out.join(file);
        if path.exists() {
            std::fs::remove_file(&path).with_context(|| path.display().to_string())?;
        }
    }
    let started = Instant::now();
    let options = RunOptions {
        out_dir: out.clone(),
        quiet: false,
        duration: None,
        max_fill_time: None,
        checkpoint_every: None,
    };
    let outcome = run::run(&scene, &scene_path, &options);
    let wall = started.elapsed().as_secs_f64();
    let mut failures = Vec::new();
    if let Err(e) = &outcome {
        failures.push(format!("the run did not complete: {e}"));
    }
    let summary: serde_json::Value = {
        let path = out.join("summary.json");
        let text = std::fs::read_to_string(&path).with_context(|| path.display().to_string())?;
        serde_json::from_str(&text).with_context(|| path.display().to_string())?
    };
    let number = |key: &str| summary[key].as_f64().unwrap_or(f64::NAN);
    if summary["lost_bodies"].as_u64() != Some(0) {
        failures.push(format!("{} stones escaped the box", summary["lost_bodies"]));
    }
    for (file, skip) in [("bodies.csv", &[][..]), ("timeseries.csv", &["phase"][..])] {
        let bad = non_finite_fields(&out.join(file), skip)?;
        if !bad.is_empty() {
            failures.push(format!(
                "{} non-finite values, first: {}",
                bad.len(),
                bad[..bad.len().min(5)].join("; ")
            ));
        }
    }
    // Total mass of the stones from their areas.
    let (header, rows) = read_csv(&out.join("bodies.csv"))?;
    let area = column(&header, "area")?;
    let mass: f64 = rows
        .iter()
        .filter_map(|r| r[area].parse::<f64>().ok())
        .sum::<f64>()
        * DENSITY
        * THICKNESS;
    let omega = std::f64::consts::TAU * FREQUENCY;
    let box_speed = AMPLITUDE * omega * (1.0 + PHASE.cos().abs()).sqrt();
    let bound = ENERGY_FACTOR * mass * box_speed * box_speed;
    let (header, rows) = read_csv(&out.join("timeseries.csv"))?;
    let (phase, ke) = (column(&header, "phase")?, column(&header, "kinetic_energy")?);
    let (t_col, porosity_col) = (column(&header, "t")?, column(&header, "porosity")?);
    let main: Vec<(f64, f64, f64)> = rows
        .iter()
        .filter(|r| r[phase] == "main")
        .map(|r| {
            let f = |c: usize| r[c].parse::<f64>().unwrap_or(f64::NAN);
            (f(t_col), f(ke), f(porosity_col))
        })
        .collect();
    let (peak_t, peak) = main.iter().fold(
        (f64::NAN, 0.0f64),
        |acc, &(t, k, _)| if k > acc.1 { (t, k) } else { acc },
    );
    let vibrating: Vec<f64> = main
        .iter()
        .filter(|(t, _, _)| *t > START + 0.05)
        .map(|(_, k, _)| *k)
        .collect();
    let mean = vibrating.iter().sum::<f64>() / vibrating.len().max(1) as f64;
    // NaN fails too.
    if peak.is_nan() || peak >= bound {
        failures.push(format!(
            "kinetic energy {peak:.3} J at t = {peak_t:.3} s exceeds the bound {bound:.3} J"
        ));
    }
    let penetration = number("max_penetration");
    if penetration.is_nan() || penetration >= SENSITIVITY_DEPTH {
        failures.push(format!(
            "penetration {penetration:.3e} m reached the depth of sensitivity"
        ));
    }
    let steps = number("steps");
    println!("\n| figure | value |");
    println!("|---|---:|");
    let rows: Vec<(&str, String)> = vec![
        ("stones", format!("{}", summary["stones"])),
        ("status", format!("{}", summary["status"])),
        ("steps (fill + main)", format!("{steps}")),
        ("time step, s", format!("{:.3e}", number("dt"))),
        ("fill time, s", format!("{:.3}", number("fill_time"))),
        ("simulated main phase, s", format!("{:.3}", number("sim_time"))),
        ("wall time, s", format!("{wall:.1}")),
        ("steps per second", format!("{:.0}", steps / wall)),
        ("retries", format!("{}", summary["retries"])),
        ("lost stones", format!("{}", summary["lost_bodies"])),
        ("most contacts", format!("{}", summary["max_contacts"])),
        (
            "deepest penetration, mm",
            format!(
                "{:.3} (depth of sensitivity {:.1})",
                penetration * 1e3,
                SENSITIVITY_DEPTH * 1e3
            ),
        ),
        ("stone mass M, kg", format!("{mass:.1}")),
        ("box peak speed v_box, m/s", format!("{box_speed:.3}")),
        ("energy bound 2 M v_box^2, J", format!("{bound:.1}")),
        (
            "peak kinetic energy (main), J",
            format!(
                "{peak:.2} at t = {peak_t:.2} s ({:.1} % of the bound)",
                100.0 * peak / bound
            ),
        ),
        ("mean kinetic energy while vibrated, J", format!("{mean:.2}")),
        (
            "porosity after fill -> end",
            format!(
                "{:.4} -> {:.4}",
                number("fill_porosity"),
                number("final_porosity")
            ),
        ),
    ];
    for (name, value) in rows {
        println!("| {name} | {value} |");
    }
    if failures.is_empty() {
        println!("\nsoak passed");
        Ok(())
    } else {
        bail!("soak failed:\n- {}", failures.join("\n- "))
    }
}
