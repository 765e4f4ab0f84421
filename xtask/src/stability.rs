//! `cargo xtask stability`: the largest step each method takes on three scenes before it fails.
//!
//! Methods: the explicit reference and Park's method with the three Jacobian modes (`none`,
//! `block`, `full`). Scenes: (a) a single corner-first impact, (b) the stack of 10 blocks of
//! the validation suite, (c) a bed of stones (500; 60 with `--quick`) settling in a closed box.
//!
//! For each scene and method the step is swept upwards by factors of 2 from a small
//! `h omega`, until a trial fails or `h omega` reaches [`MAX_H_OMEGA`] (a trial runs at least
//! [`MIN_STEPS`] steps, stretching its duration for the largest steps); the bracket
//! between the last stable and the first failed step is then narrowed three times by geometric
//! bisection (so the limit is known within a factor `2^(1/8)`, 9 %). A trial runs the scene
//! from its initial state for a fixed simulated duration and fails on:
//!
//! - a non-finite state (`StepError::NonFinite`, or a non-finite energy),
//! - energy growth: the total energy (kinetic + potential above the floor + elastic) at the end
//!   of the run exceeding its initial value by more than [`ENERGY_GROWTH`], or exceeding twice
//!   its initial value at any time (every scene is dissipative, so growth is numerical). The
//!   end value is judged rather than the peak because a contact element is created only once
//!   its vertex is inside, up to `v h` deep: its spring starts with `k_n (v h)^2 / 2`, a
//!   transient of relative size `(h omega)^2` at every impact whatever the integrator, which a
//!   dissipative method removes again;
//! - a vertex deeper than the depth of sensitivity `d` (`StepError::DeepPenetration`),
//! - Newton not converging (`StepError::NewtonFailed`) or its linear solve failing.
//!
//! Steps are given in seconds and as `h omega` with `omega = sqrt(k_n / m_eff)` of the stiffest
//! contact of the scene (smallest effective mass `m1 m2 / (m1 + m2)`, or the body's mass against
//! a fixed one; rotation, which can raise the frequency of a vertex contact, is not included).
//!
//! Outputs: `stability.csv` (every trial), `stability.svg` (the limits), and the Markdown table
//! printed and, in the full run, written into docs/validation.md between the markers
//! `<!-- BEGIN stability-table -->` and `<!-- END stability-table -->`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use ballast_cli::chart::{ChartSpec, Series, SeriesStyle, line_chart};
use ballast_contact::NormalDamping;
use ballast_integrate::{
    DetectionSettings, Evaluation, Integrator, JacobianMode, Method, NewtonSettings, StepError, World,
};

use crate::scenes::{self, ContactParams};

/// Options of `cargo xtask stability`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Small bed (60 stones) and shorter runs, for smoke tests; writes to target/ only.
    #[arg(long)]
    pub quick: bool,
    /// Directory for stability.csv and stability.svg (default: docs/figures, or
    /// target/xtask-stability with --quick).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Do not write the table into docs/validation.md.
    #[arg(long)]
    pub no_docs: bool,
}

/// Geometric bisections of the bracket after the doubling sweep: the limit is known within a
/// factor `2^(1/2^REFINEMENTS)` (9 %).
pub const REFINEMENTS: usize = 3;

/// The sweep stops at this `h omega` (the stiff end of the map).
pub const MAX_H_OMEGA: f64 = 100.0;

/// A trial runs at least this many steps (its duration is stretched for the largest steps).
pub const MIN_STEPS: usize = 20;

/// Largest allowed relative growth of the total energy in a trial.
pub const ENERGY_GROWTH: f64 = 0.05;

/// The methods, in table order.
pub const METHODS: [Method; 5] = [
    Method::Explicit,
    Method::Park(JacobianMode::None),
    Method::Park(JacobianMode::Block),
    Method::Park(JacobianMode::Full),
    Method::Park(JacobianMode::Krylov),
];

/// A scene to sweep: its initial world and how long a trial runs.
#[derive(Debug, Clone)]
pub struct Setup {
    /// Short name.
    pub name: String,
    /// Initial state of every trial.
    pub world: World,
    /// Frequency of the stiffest contact, rad/s.
    pub omega: f64,
    /// Simulated duration of a trial, s.
    pub duration: f64,
    /// `h omega` of the first trial.
    pub start_h_omega: f64,
}

/// The three scenes. `quick` shrinks the bed and the durations.
pub fn setups(quick: bool) -> anyhow::Result<Vec<Setup>> {
    let mut out = Vec::new();
    // (a) A 5 cm square (6.5 kg) falling corner first at 0.5 m/s onto a fixed floor, no
    // gravity, restitution 0.5; 1 mm gap. k_n = 1e6 N/m, d = 1 cm: omega = 392 rad/s.
    let impact_contact = ContactParams {
        normal_damping: NormalDamping::Restitution(0.5),
        ..ContactParams::elastic(1e6, 0.01)
    };
    let impact = scenes::corner_drop(&impact_contact, 0.05, 0.001, 0.5)?;
    out.push(Setup {
        name: "impact".into(),
        omega: impact.omega0,
        world: impact.world,
        duration: if quick { 0.1 } else { 0.4 },
        start_h_omega: 0.025,
    });
    // (b) The stack of case 7 of the validation suite.
    let (stack, stack_contact) = crate::validate::stack_scene()?;
    out.push(Setup {
        name: "stack of 10".into(),
        omega: (stack_contact.normal_stiffness / stack.smallest_effective_mass).sqrt(),
        world: stack.world,
        duration: if quick { 0.2 } else { 1.0 },
        start_h_omega: 0.025,
    });
    // (c) Stones of 25-50 mm (sieve size) at rest in rows, settling under gravity in a box,
    // friction 0.5, restitution 0.5, d = 5 mm. Stiff enough (k_n = 4e6 N/m) that the stones
    // falling as the loose rows compact (up to about 2.5 m/s) penetrate about 2 mm, well inside
    // d: with 1e6 N/m they reach d physically, whatever the step.
    let bed_contact = ContactParams {
        normal_stiffness: 4e6,
        normal_damping: NormalDamping::Restitution(0.5),
        friction: 0.5,
        tangential_stiffness: 2e6,
        tangential_damping: 0.0,
        sensitivity_depth: 0.005,
        margin_fraction: 0.0,
    };
    let (count, width) = if quick { (60, 0.4) } else { (500, 1.5) };
    let bed = scenes::stone_bed(&bed_contact, count, width, 0.002, 0.05, 11)?;
    out.push(Setup {
        name: format!("bed of {count}"),
        omega: (bed_contact.normal_stiffness / bed.smallest_effective_mass).sqrt(),
        world: bed.world,
        duration: if quick { 0.1 } else { 0.4 },
        start_h_omega: if quick { 0.2 } else { 0.1 },
    });
    Ok(out)
}

/// How a trial ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Ran the whole duration.
    Stable,
    /// Non-finite state or energy.
    NonFinite,
    /// Energy grew by more than [`ENERGY_GROWTH`].
    EnergyGrowth,
    /// A vertex went deeper than the depth of sensitivity.
    DeepPenetration,
    /// Newton did not converge.
    NewtonFailed,
    /// Another step error (linear solve).
    Other(String),
}

impl Outcome {
    fn of(error: &StepError) -> Self {
        match error {
            StepError::NonFinite { .. } => Outcome::NonFinite,
            StepError::DeepPenetration { .. } => Outcome::DeepPenetration,
            StepError::NewtonFailed { .. } => Outcome::NewtonFailed,
            other => Outcome::Other(other.to_string()),
        }
    }

    /// Short label for tables.
    pub fn label(&self) -> &str {
        match self {
            Outcome::Stable => "stable",
            Outcome::NonFinite => "non-finite",
            Outcome::EnergyGrowth => "energy growth",
            Outcome::DeepPenetration => "deeper than d",
            Outcome::NewtonFailed => "Newton failed",
            Outcome::Other(_) => "solver error",
        }
    }
}

/// One run of a scene with one method and step.
#[derive(Debug, Clone)]
pub struct Trial {
    /// Scene name.
    pub scene: String,
    /// Method.
    pub method: Method,
    /// Step, s.
    pub h: f64,
    /// Step times the stiffest contact frequency.
    pub h_omega: f64,
    /// How it ended.
    pub outcome: Outcome,
    /// Simulated time reached, s.
    pub time: f64,
    /// Accepted steps.
    pub steps: usize,
    /// Mean Newton iterations per accepted step (0 for the explicit method).
    pub iterations_per_step: f64,
    /// Largest total energy over the initial one.
    pub energy_ratio: f64,
    /// Total energy at the end (or at the failure) over the initial one.
    pub final_energy_ratio: f64,
    /// Wall-clock time, s.
    pub wall: f64,
    /// The step error's message, if the trial ended in one.
    pub detail: String,
}

/// Runs `setup` with `method` and step `h` for the setup's duration.
pub fn trial(setup: &Setup, method: Method, h: f64) -> Trial {
    let started = Instant::now();
    let mut world = setup.world.clone();
    // Each method detects as a scene run with it would (Park with its outward margin).
    world.set_detection_settings(DetectionSettings {
        circle_filter: world.detection_settings().circle_filter,
        ..DetectionSettings::for_method(method)
    });
    // ... and with the dashpots `ballast run` gives it (fitted to the explicit step).
    world.fit_dashpots_to_step(ballast_scene::build::dashpot_step_for(method, h));
    let mut integrator = Integrator::new(method, NewtonSettings::default());
    let steps = ((setup.duration / h).ceil() as usize).max(MIN_STEPS);
    let check_every = (steps / 200).clamp(1, 10);
    let mut buffer = Evaluation::default();
    let e0 = scenes::mechanical_energy(&world, h, &mut buffer);
    let (mut energy_ratio, mut final_energy_ratio): (f64, f64) = (1.0, 1.0);
    let (mut done, mut iterations) = (0, 0);
    let mut outcome = Outcome::Stable;
    let mut detail = String::new();
    for n in 1..=steps {
        match integrator.step(&mut world, h) {
            Ok(report) => {
                done += 1;
                iterations += report.newton_iterations;
            }
            Err(e) => {
                outcome = Outcome::of(&e);
                detail = e.to_string();
                break;
            }
        }
        if n % check_every == 0 || n == steps {
            let e = scenes::mechanical_energy(&world, h, &mut buffer);
            if !e.is_finite() {
                outcome = Outcome::NonFinite;
                break;
            }
            energy_ratio = energy_ratio.max(e / e0);
            final_energy_ratio = e / e0;
            if e > 2.0 * e0 || (n == steps && e > e0 * (1.0 + ENERGY_GROWTH)) {
                outcome = Outcome::EnergyGrowth;
                break;
            }
        }
    }
    Trial {
        scene: setup.name.clone(),
        method,
        h,
        h_omega: h * setup.omega,
        outcome,
        time: world.time(),
        steps: done,
        iterations_per_step: if done > 0 {
            iterations as f64 / done as f64
        } else {
            0.0
        },
        energy_ratio,
        final_energy_ratio,
        wall: started.elapsed().as_secs_f64(),
        detail,
    }
}

/// The result of sweeping one method on one scene.
#[derive(Debug, Clone)]
pub struct Limit {
    /// Scene name.
    pub scene: String,
    /// Method.
    pub method: Method,
    /// The stiffest contact frequency of the scene, rad/s.
    pub omega: f64,
    /// The largest stable trial, if any.
    pub stable: Option<Trial>,
    /// The smallest failed trial above it, if any (none: the sweep reached its cap).
    pub failed: Option<Trial>,
}

/// Sweeps `method` on `setup` (see the module docs); returns the limit and every trial.
pub fn sweep(setup: &Setup, method: Method, log: &mut dyn FnMut(&Trial)) -> (Limit, Vec<Trial>) {
    let mut trials = Vec::new();
    let h_cap = MAX_H_OMEGA / setup.omega;
    let mut h = setup.start_h_omega / setup.omega;
    let (mut stable, mut failed): (Option<Trial>, Option<Trial>) = (None, None);
    // If the first step already fails, halve it (at most 6 times) to find a stable one.
    for _ in 0..6 {
        let t = trial(setup, method, h);
        log(&t);
        trials.push(t.clone());
        if t.outcome == Outcome::Stable {
            stable = Some(t);
            h *= 2.0;
            break;
        }
        failed = Some(t);
        h *= 0.5;
    }
    while stable.is_some() && h <= h_cap && failed.as_ref().is_none_or(|f| f.h > h) {
        let t = trial(setup, method, h);
        log(&t);
        trials.push(t.clone());
        if t.outcome == Outcome::Stable {
            stable = Some(t);
            h *= 2.0;
        } else {
            failed = Some(t);
            break;
        }
    }
    // Narrow the bracket by geometric bisection.
    if let (Some(_), Some(_)) = (&stable, &failed) {
        for _ in 0..REFINEMENTS {
            let (lo, hi) = (
                stable.as_ref().map_or(0.0, |t| t.h),
                failed.as_ref().map_or(0.0, |t| t.h),
            );
            let t = trial(setup, method, (lo * hi).sqrt());
            log(&t);
            trials.push(t.clone());
            if t.outcome == Outcome::Stable {
                stable = Some(t);
            } else {
                failed = Some(t);
            }
        }
    }
    (
        Limit {
            scene: setup.name.clone(),
            method,
            omega: setup.omega,
            stable,
            failed,
        },
        trials,
    )
}

/// Runs `cargo xtask stability`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let root = workspace_root();
    let out = args.out.clone().unwrap_or_else(|| {
        if args.quick {
            root.join("target/xtask-stability")
        } else {
            root.join("docs/figures")
        }
    });
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let started = Instant::now();
    let mut limits = Vec::new();
    let mut trials = Vec::new();
    for setup in setups(args.quick)? {
        eprintln!(
            "{}: {} bodies, omega = {:.0} rad/s, {} s per trial",
            setup.name,
            setup.world.bodies().len(),
            setup.omega,
            setup.duration
        );
        for method in METHODS {
            let mut log = |t: &Trial| {
                eprintln!(
                    "  {:<10} h = {:.3e} s (h omega {:>7.3}): {:<13} t = {:.3} s, {:.2} it/step, E/E0 max {:.3} end {:.3}, {:.1} s",
                    t.method.to_string(),
                    t.h,
                    t.h_omega,
                    t.outcome.label(),
                    t.time,
                    t.iterations_per_step,
                    t.energy_ratio,
                    t.final_energy_ratio,
                    t.wall
                );
            };
            let (limit, mut done) = sweep(&setup, method, &mut log);
            limits.push(limit);
            trials.append(&mut done);
        }
    }
    let csv_path = out.join("stability.csv");
    write_csv(&csv_path, &trials)?;
    let svg_path = out.join("stability.svg");
    write_chart(&svg_path, &limits)?;
    let command = if args.quick {
        "cargo xtask stability --quick"
    } else {
        "cargo xtask stability"
    };
    let table = table(&limits, command);
    print!("{table}");
    println!(
        "\nwrote {} and {} ({:.0} s)",
        csv_path.display(),
        svg_path.display(),
        started.elapsed().as_secs_f64()
    );
    if !args.quick && !args.no_docs {
        let doc = root.join("docs/validation.md");
        crate::report::replace_section(&doc, "stability-table", &table)?;
        println!("updated {}", doc.display());
    }
    if limits.iter().all(|l| l.stable.is_none()) {
        bail!("no method was stable at any step");
    }
    Ok(())
}

/// The workspace root (the parent of this crate's manifest directory).
fn workspace_root() -> PathBuf {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    manifest.parent().unwrap_or(manifest).to_path_buf()
}

/// Every trial as CSV.
fn write_csv(path: &Path, trials: &[Trial]) -> anyhow::Result<()> {
    let mut writer = csv::Writer::from_path(path).with_context(|| format!("{}", path.display()))?;
    writer.write_record([
        "scene",
        "method",
        "h_s",
        "h_omega",
        "outcome",
        "time_reached_s",
        "steps",
        "newton_iterations_per_step",
        "max_energy_ratio",
        "final_energy_ratio",
        "wall_s",
        "detail",
    ])?;
    for t in trials {
        writer.write_record([
            t.scene.clone(),
            t.method.to_string(),
            format!("{:.6e}", t.h),
            format!("{:.5}", t.h_omega),
            t.outcome.label().to_string(),
            format!("{:.6}", t.time),
            t.steps.to_string(),
            format!("{:.3}", t.iterations_per_step),
            format!("{:.5}", t.energy_ratio),
            format!("{:.5}", t.final_energy_ratio),
            format!("{:.3}", t.wall),
            t.detail.clone(),
        ])?;
    }
    writer.flush()?;
    Ok(())
}

/// Largest stable `h omega` per method against the scene number.
fn write_chart(path: &Path, limits: &[Limit]) -> anyhow::Result<()> {
    let scenes: Vec<String> = {
        let mut names: Vec<String> = limits.iter().map(|l| l.scene.clone()).collect();
        names.dedup();
        names
    };
    let x_label = scenes
        .iter()
        .enumerate()
        .map(|(i, s)| format!("{} {s}", i + 1))
        .collect::<Vec<_>>()
        .join(", ");
    let mut spec = ChartSpec::new(
        "Largest stable step (failure: non-finite, energy growth, deeper than d, Newton)",
        format!("scene ({x_label})"),
        "largest stable h omega (stiffest contact)",
    );
    spec.log_y = true;
    spec.x_range = Some((0.7, scenes.len() as f64 + 0.3));
    // Room above the data for the legend.
    spec.y_range = Some((0.1, 10.0));
    for method in METHODS {
        let points: Vec<(f64, f64)> = scenes
            .iter()
            .enumerate()
            .filter_map(|(i, s)| {
                limits
                    .iter()
                    .find(|l| &l.scene == s && l.method == method)
                    .and_then(|l| l.stable.as_ref())
                    .map(|t| ((i + 1) as f64, t.h_omega))
            })
            .collect();
        spec.series.push(Series {
            name: method.to_string(),
            points,
            style: SeriesStyle::LineAndMarkers,
            color: None,
        });
    }
    line_chart(path, &spec).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// The limits as a Markdown table, with the command that produced it.
pub fn table(limits: &[Limit], command: &str) -> String {
    let mut rows = Vec::new();
    for l in limits {
        let (h, hw, it) = match &l.stable {
            Some(t) => (
                format!("{:.3e}", t.h),
                format!("{:.3}", t.h_omega),
                match t.method {
                    Method::Explicit => "-".to_string(),
                    Method::Park(_) => format!("{:.2}", t.iterations_per_step),
                },
            ),
            None => ("none".into(), "-".into(), "-".into()),
        };
        let (fail_hw, fail) = match &l.failed {
            Some(t) => (format!("{:.3}", t.h_omega), t.outcome.label().to_string()),
            None => ("-".into(), "none up to h omega = 100".into()),
        };
        rows.push(vec![
            format!("{} (omega {:.0} rad/s)", l.scene, l.omega),
            l.method.to_string(),
            h,
            hw,
            it,
            fail_hw,
            fail,
        ]);
    }
    let header = [
        "scene",
        "method",
        "largest stable h (s)",
        "h omega",
        "Newton it/step there",
        "first failure at h omega",
        "failure",
    ];
    format!(
        "Produced by `{command}` (largest stable step within a factor 2^(1/8); `omega` of the stiffest contact).\n\n{}",
        crate::report::table(&header, &rows)
    )
}
