//! Scenes (d) and (e) of `cargo xtask chart`: the stiff, slow scenes where an implicit method
//! should pay (issue 15), as smaller copies of the shipped examples so that a reference and a
//! chaos floor fit in minutes.
//!
//! * **(d) stiff settling bed**: `examples/settle-stiff.toml` (k_n = 1e9 N/m) with fewer stones
//!   in a narrower box, rained with its explicit fill for a fixed time, then settling. Errors
//!   against the reference run: the final porosity (absolute difference, the CLI's measure) and
//!   the bed height (RMS over the samples, in mean stone sizes).
//! * **(e) stiff sleeper**: `examples/sleeper-cyclic.toml` on the same kind of bed: the guided
//!   sleeper placed on the filled bed and loaded 2-12 kN at 3 Hz. Errors: the residual settlement
//!   after the last cycle and the settlement's RMS over the samples, both relative to the
//!   reference's residual settlement.
//!
//! Every variant starts from the same filled bed (the fill is run once per scene, here, as
//! `ballast run` runs it: the scene's fill method and step, for the fill time). The references
//! are explicit at 0.05 h_crit (d) and 0.1 h_crit (e); the chaos floor is explicit at its
//! automatic step against the same with the first stone moved by 1 nm. Fixed steps retry a
//! failed step as halves and the adaptive variant subdivides, both down to `dt / 2^3` (the
//! default `max_halvings`).

use std::fmt::Write as _;

use anyhow::{Context, bail};
use ballast_integrate::{JacobianMode, Method, NewtonSettings, World};
use ballast_scene::build::{self, Built};
use ballast_scene::measure;
use ballast_scene::porosity::porosity_in;
use ballast_scene::scene::{self, Scene as SceneFile};

use super::{Scene, Variant};

/// Samples per load cycle of the sleeper scene.
const SAMPLES_PER_CYCLE: usize = 12;

/// Which of the two stiff examples a scene copies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum StiffKind {
    /// (d) `examples/settle-stiff.toml`.
    Settle,
    /// (e) `examples/sleeper-cyclic.toml`.
    Sleeper,
}

/// The size of a stiff scene's copy.
#[derive(Debug, Clone, Copy)]
pub(super) struct StiffSize {
    /// Stones of the fill.
    pub stones: usize,
    /// Box width, m.
    pub width: f64,
    /// Fill time, s (the fill runs this long: `settle_max_time` without the settle rule).
    pub fill_time: f64,
    /// Simulated time after the fill, s (the sleeper: whole load cycles when it is a multiple
    /// of the period).
    pub duration: f64,
}

/// A filled stiff scene, ready to be run by every variant.
pub(super) struct StiffScene {
    kind: StiffKind,
    scene: SceneFile,
    filled: Built,
    duration: f64,
    spacing: f64,
    /// World index of the sleeper and its height when placed, m.
    sleeper: Option<(usize, f64)>,
    mean_size: f64,
    /// Explicit stability limit of the stiffest contact at real inertia, s.
    pub critical: f64,
    /// Angular frequency of the stiffest contact, rad/s.
    pub omega: f64,
}

fn example_path(kind: StiffKind) -> std::path::PathBuf {
    let name = match kind {
        StiffKind::Settle => "settle-stiff.toml",
        StiffKind::Sleeper => "sleeper-cyclic.toml",
    };
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../examples")
        .join(name)
}

/// The example's scene with the copy's size: stone count, box width (the sleeper stays in the
/// middle), fill time and duration, no frames.
fn resized(kind: StiffKind, size: &StiffSize) -> anyhow::Result<SceneFile> {
    let path = example_path(kind);
    let text = std::fs::read_to_string(&path).with_context(|| path.display().to_string())?;
    let mut table: toml::Table = text.parse().with_context(|| path.display().to_string())?;
    let section = |table: &mut toml::Table, key: &str| -> anyhow::Result<toml::Table> {
        match table.remove(key) {
            Some(toml::Value::Table(t)) => Ok(t),
            _ => bail!("{}: no [{key}] table", path.display()),
        }
    };
    let mut fill = section(&mut table, "fill")?;
    fill.insert("count".into(), toml::Value::Integer(size.stones as i64));
    fill.insert("settle_max_time".into(), toml::Value::Float(size.fill_time));
    table.insert("fill".into(), toml::Value::Table(fill));
    let mut container = section(&mut table, "container")?;
    container.insert("width".into(), toml::Value::Float(size.width));
    table.insert("container".into(), toml::Value::Table(container));
    let mut simulation = section(&mut table, "simulation")?;
    simulation.insert("duration".into(), toml::Value::Float(size.duration));
    table.insert("simulation".into(), toml::Value::Table(simulation));
    let mut output = section(&mut table, "output")?;
    output.insert("frames".into(), toml::Value::Boolean(false));
    table.insert("output".into(), toml::Value::Table(output));
    if let Some(toml::Value::Array(sleepers)) = table.get_mut("sleeper") {
        for s in sleepers.iter_mut() {
            if let toml::Value::Table(s) = s {
                s.insert("x".into(), toml::Value::Float(0.5 * size.width));
            }
        }
    }
    let text = toml::to_string(&table)?;
    scene::parse_scene(&text, &path.display().to_string()).map_err(|e| anyhow::anyhow!("{e}"))
}

impl StiffScene {
    /// Parses and resizes the example, runs its fill for `size.fill_time` (the scene's fill
    /// method and step, on one thread) and places the sleeper, as `ballast run` starts its main
    /// phase.
    pub fn new(kind: StiffKind, size: &StiffSize) -> anyhow::Result<Self> {
        let scene = resized(kind, size)?;
        let fill = scene.fill.as_ref().context("the stiff examples have a fill")?;
        let mut filled = build::build(&scene).map_err(|e| anyhow::anyhow!("{e}"))?;
        let mut integrator = build::fill_integrator_of(&scene);
        filled.world.set_time(-size.fill_time);
        let steps = (size.fill_time / fill.dt).round() as usize;
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
        pool.install(|| -> anyhow::Result<()> {
            for _ in 0..steps {
                integrator
                    .step(&mut filled.world, fill.dt)
                    .map_err(|e| anyhow::anyhow!("the fill of {kind:?}: {e}"))?;
            }
            Ok(())
        })?;
        filled.world.set_time(0.0);
        build::place_sleepers(&scene, &mut filled).map_err(|e| anyhow::anyhow!("{e}"))?;
        filled.world.invalidate_contacts();
        let sleeper = filled
            .ids
            .role
            .iter()
            .position(|r| *r == build::Role::Sleeper)
            .map(|i| (i, filled.world.states()[i].position.y));
        let cycle = scene.sleepers.first().and_then(|s| match &s.drive {
            scene::SleeperDrive::Free {
                load_cycle: Some(c), ..
            } => Some(c.frequency),
            _ => None,
        });
        let spacing = match (kind, cycle) {
            (StiffKind::Sleeper, Some(frequency)) => 1.0 / (frequency * SAMPLES_PER_CYCLE as f64),
            (StiffKind::Sleeper, None) => bail!("the sleeper example has no load cycle"),
            (StiffKind::Settle, _) => size.duration / 30.0,
        };
        let stiffest = scene::stiffest_contact(&scene).context("the scene has contacts")?;
        let (mean_size, _) = measure::surface_scales(&scene);
        Ok(Self {
            kind,
            duration: size.duration,
            spacing,
            sleeper,
            mean_size,
            critical: stiffest.critical_step,
            omega: stiffest.omega,
            scene,
            filled,
        })
    }

    /// The explicit stability limit at `density_scaling` (the contact frequency falls with
    /// `sqrt(s)`), s.
    pub fn critical_at(&self, density_scaling: f64) -> f64 {
        scene::stiffest_contact_with_scaling(&self.scene, density_scaling)
            .map_or(self.critical, |c| c.critical_step)
    }

    /// The variants and steps of the chart (`quick`: one or two of each).
    pub fn jobs(&self, quick: bool) -> Vec<(Variant, f64)> {
        let explicit = Variant::plain(Method::Explicit);
        let scaled = |s| Variant {
            density_scaling: s,
            ..explicit
        };
        let park = |mode| Variant::plain(Method::Park(mode));
        let adaptive = Variant {
            adaptive: true,
            ..park(JacobianMode::Krylov)
        };
        let mut jobs: Vec<(Variant, f64)> = if quick {
            vec![
                (explicit, 0.2),
                (scaled(10.0), 0.2),
                (park(JacobianMode::Krylov), 7.0),
            ]
        } else {
            let mut j = vec![(explicit, 0.1), (explicit, 0.2), (explicit, 0.4), (explicit, 0.5)];
            j.extend([10.0, 100.0].map(|s| (scaled(s), 0.2)));
            j.extend([0.25, 1.0].map(|s| (park(JacobianMode::None), s)));
            j.extend([1.0, 3.0, 7.0].map(|s| (park(JacobianMode::Block), s)));
            j.extend([2.0, 7.0, 14.0].map(|s| (park(JacobianMode::Krylov), s)));
            j.extend([14.0, 28.0].map(|s| (adaptive, s)));
            j.extend([2.0, 7.0].map(|s| (park(JacobianMode::Full), s)));
            j
        };
        // The sleeper's settlement is the slow part: its fastest variants first would leave a
        // worker idle at the end, so the longest (small steps) go first.
        jobs.sort_by(|a, b| self.step_of(a.0, a.1).total_cmp(&self.step_of(b.0, b.1)));
        jobs
    }

    /// The step `h` of a variant at its step label (`h / h_crit` of its own inertia for
    /// explicit, `h omega` for Park), s.
    pub fn step_of(&self, variant: Variant, label: f64) -> f64 {
        match variant.method {
            Method::Explicit => label * self.critical_at(variant.density_scaling),
            Method::Park(_) => label / self.omega,
        }
    }

    /// The scene's errors of `samples` against `reference` (module docs).
    pub fn errors(&self, samples: &[Vec<f64>], reference: &[Vec<f64>]) -> Vec<f64> {
        let (Some(value), Some(against)) = (self.final_value(samples), self.final_value(reference)) else {
            return vec![f64::NAN, f64::NAN];
        };
        let rms = super::rms_difference(samples, reference, Some(0));
        let rms = match self.kind {
            StiffKind::Settle => rms,
            StiffKind::Sleeper => rms / against.abs(),
        };
        vec![self.answer_difference(value, against), rms]
    }

    /// How far a final value is from another: absolute for the porosity, relative to `against`
    /// for the settlement (the bounds: 0.002 of porosity, 5 % of settlement).
    pub fn answer_difference(&self, value: f64, against: f64) -> f64 {
        match self.kind {
            StiffKind::Settle => (value - against).abs(),
            StiffKind::Sleeper => (value - against).abs() / against.abs(),
        }
    }

    /// The names of [`StiffScene::errors`], for the table.
    pub fn error_names(&self) -> [&'static str; 2] {
        match self.kind {
            StiffKind::Settle => ["final porosity (absolute)", "bed height, RMS (stone sizes)"],
            StiffKind::Sleeper => [
                "residual settlement, last cycle (relative)",
                "settlement, RMS (relative)",
            ],
        }
    }

    /// The reference's value of the first measure at the end (final porosity, or residual
    /// settlement in m).
    pub fn final_value(&self, samples: &[Vec<f64>]) -> Option<f64> {
        let last = samples.last()?;
        Some(match self.kind {
            StiffKind::Settle => last[2],
            StiffKind::Sleeper => last[0],
        })
    }

    /// Stones in the copy.
    pub fn stones(&self) -> usize {
        self.filled.ids.stones().count()
    }

    /// The scene's simulated time after the fill, s.
    pub fn simulated(&self) -> f64 {
        self.duration
    }

    fn built_with(&self, world: &World) -> Built {
        Built {
            world: world.clone(),
            ids: self.filled.ids.clone(),
            box_origin: self.filled.box_origin,
            floor: self.filled.floor,
        }
    }
}

impl Scene for StiffScene {
    fn world(&self) -> anyhow::Result<World> {
        Ok(self.filled.world.clone())
    }
    fn duration(&self) -> f64 {
        self.duration
    }
    fn sample_times(&self) -> Vec<f64> {
        super::evenly_spaced(self.duration, self.spacing)
    }
    /// (d): bed height (stone sizes), kinetic energy (J), porosity; (e): settlement (m),
    /// kinetic energy (J).
    fn observe(&self, world: &World) -> Vec<f64> {
        match (self.kind, self.sleeper) {
            (StiffKind::Sleeper, Some((i, y0))) => {
                vec![y0 - world.states()[i].position.y, world.kinetic_energy()]
            }
            _ => {
                let built = self.built_with(world);
                let (columns, height) = measure::bed_region(&self.scene, &built);
                let porosity = porosity_in(&columns, &measure::stone_vertices(&built));
                vec![height / self.mean_size, world.kinetic_energy(), porosity]
            }
        }
    }
    fn newton(&self) -> NewtonSettings {
        build::newton_of(&self.scene)
    }
    fn perturbed_body(&self) -> usize {
        self.filled.ids.stones().next().unwrap_or(0)
    }
}

/// The sizes of (d) and (e): full or `quick`.
fn sizes(quick: bool) -> (StiffSize, StiffSize) {
    let bed = |stones, width, fill_time, duration| StiffSize {
        stones,
        width,
        fill_time,
        duration,
    };
    if quick {
        (bed(40, 0.3, 0.3, 0.03), bed(40, 0.3, 0.3, 0.05))
    } else {
        // Two whole cycles of the 3 Hz load for (e).
        (bed(120, 0.45, 0.5, 0.3), bed(120, 0.45, 0.5, 2.0 / 3.0))
    }
}

/// The bound of the "same answer" on the first measure: 0.002 of porosity, 5 % of
/// residual settlement.
fn answer_bound(kind: StiffKind) -> f64 {
    match kind {
        StiffKind::Settle => 0.002,
        StiffKind::Sleeper => 0.05,
    }
}

/// Runs (d) and (e): fills both (in parallel), runs every variant, returns the tables and
/// writes the figures into `figures` when given.
pub(super) fn run(
    quick: bool,
    jobs_at_once: usize,
    figures: Option<&std::path::Path>,
) -> anyhow::Result<String> {
    let started = std::time::Instant::now();
    let (settle_size, sleeper_size) = sizes(quick);
    eprintln!("chart: filling the stiff beds ({} stones)", settle_size.stones);
    let (settle, sleeper) = std::thread::scope(|s| {
        let a = s.spawn(|| StiffScene::new(StiffKind::Settle, &settle_size));
        let b = s.spawn(|| StiffScene::new(StiffKind::Sleeper, &sleeper_size));
        (a.join(), b.join())
    });
    let settle = settle.map_err(|_| anyhow::anyhow!("the fill of (d) panicked"))??;
    let sleeper = sleeper.map_err(|_| anyhow::anyhow!("the fill of (e) panicked"))??;
    let scenes: [&StiffScene; 2] = [&settle, &sleeper];
    let dyn_scenes: [&dyn Scene; 2] = [&settle, &sleeper];
    let explicit = Variant::plain(Method::Explicit);
    let reference_steps = [0.05, 0.1];
    let floor_step = 0.2;
    // References and floors first (the longest runs), then the curves.
    let mut jobs = Vec::new();
    for (k, scene) in scenes.iter().enumerate() {
        let job = |variant, step, perturb| super::Job {
            scene: k,
            variant,
            step,
            h: scene.step_of(variant, step),
            perturb,
        };
        jobs.push(job(explicit, reference_steps[k], 0.0));
        jobs.push(job(explicit, floor_step, 1e-9));
    }
    let specials = jobs.len();
    for (k, scene) in scenes.iter().enumerate() {
        for (variant, step) in scene.jobs(quick) {
            jobs.push(super::Job {
                scene: k,
                variant,
                step,
                h: scene.step_of(variant, step),
                perturb: 0.0,
            });
        }
    }
    let mut points = super::run_points(&dyn_scenes, &jobs, jobs_at_once)?;
    let mut curves = points.split_off(specials);
    let mut text = format!(
        "Produced by `cargo xtask chart{}` in {:.0} s ({jobs_at_once} runs at a time, each on one thread; times are on-CPU seconds of the run's thread; the fills are not counted).\n\n",
        if quick { " --quick" } else { "" },
        started.elapsed().as_secs_f64(),
    );
    for (k, scene) in scenes.iter().enumerate() {
        let samples = |p: &super::Point| p.outcome.as_ref().ok().map(|o| o.samples.clone());
        let reference =
            samples(&points[2 * k].1).with_context(|| format!("the reference of stiff scene {k} failed"))?;
        let floor_run = samples(&points[2 * k + 1].1);
        for (_, p) in curves.iter_mut().filter(|(s, _)| *s == k) {
            if let Ok(o) = &p.outcome {
                p.errors = scene.errors(&o.samples, &reference);
            }
        }
        let twin = curves
            .iter()
            .find(|(s, p)| *s == k && p.variant == explicit && p.step == floor_step)
            .and_then(|(_, p)| samples(p));
        let chaos_floor = match (&floor_run, &twin) {
            (Some(a), Some(b)) => Some(scene.errors(a, b)),
            _ => None,
        };
        let [first, second] = scene.error_names();
        let header = super::table_header(
            "variant",
            "step (explicit: h / h_crit of its inertia; Park: h omega)",
            &[first, second],
        );
        // Grouped by variant (the jobs ran longest step first), each group by its step.
        let mut points: Vec<&super::Point> = curves.iter().filter(|(s, _)| *s == k).map(|(_, p)| p).collect();
        points.sort_by_cached_key(|p| p.variant.to_string());
        let rows: Vec<Vec<String>> = points.into_iter().map(|p| super::point_row(p, 2)).collect();
        let (title, what) = match scene.kind {
            StiffKind::Settle => (
                "(d) stiff settling bed",
                format!(
                    "`examples/settle-stiff.toml` with {} stones in a {} m box, filled for {} s, then {} s of settling",
                    scene.stones(),
                    settle_size.width,
                    settle_size.fill_time,
                    scene.simulated()
                ),
            ),
            StiffKind::Sleeper => (
                "(e) stiff sleeper",
                format!(
                    "`examples/sleeper-cyclic.toml` on {} stones in a {} m box, filled for {} s, then {:.3} s of the 2-12 kN, 3 Hz load",
                    scene.stones(),
                    sleeper_size.width,
                    sleeper_size.fill_time,
                    scene.simulated()
                ),
            ),
        };
        let reference_value = scene.final_value(&reference).unwrap_or(f64::NAN);
        let _ = writeln!(
            text,
            "**{title}**: {what}; reference explicit at {} h_crit (final {} {:.5}); h_crit = {:.3e} s, omega = {:.0} rad/s.\n",
            reference_steps[k],
            match scene.kind {
                StiffKind::Settle => "porosity",
                StiffKind::Sleeper => "residual settlement (m)",
            },
            reference_value,
            scene.critical,
            scene.omega
        );
        text.push_str(&crate::report::table(&header, &rows));
        if let Some(f) = &chaos_floor {
            let _ = writeln!(
                text,
                "\nChaos floor (explicit at {floor_step} h_crit against the same with the first stone moved by 1 nm): {first} {:.2e}, {second} {:.2e}.",
                f[0], f[1]
            );
        }
        let _ = writeln!(text, "\n{}\n", verdict(scene, &curves, k, chaos_floor.as_deref()));
        if let Some(dir) = figures {
            let name = match scene.kind {
                StiffKind::Settle => "work-precision-settle-stiff.png",
                StiffKind::Sleeper => "work-precision-sleeper-stiff.png",
            };
            super::chart(
                &dir.join(name),
                &format!("{title}: {first}"),
                first,
                &curves,
                (k, 0),
                chaos_floor.as_ref().map(|f| f[0]),
            )?;
        }
    }
    Ok(text)
}

/// The target on a stiff scene: the cheapest run of each variant whose first measure is
/// within the bound of explicit at its automatic step (or of the chaos floor, when that is
/// larger), and its speed-up on that explicit run.
fn verdict(scene: &StiffScene, curves: &[(usize, super::Point)], k: usize, floor: Option<&[f64]>) -> String {
    let explicit = Variant::plain(Method::Explicit);
    let find = |variant: Variant, step: f64| {
        curves
            .iter()
            .find(|(s, p)| *s == k && p.variant == variant && p.step == step)
            .and_then(|(_, p)| Some((p.outcome.as_ref().ok()?, p)))
    };
    let Some((auto, _)) = find(explicit, 0.2) else {
        return "No explicit run at 0.2 h_crit: no verdict.".into();
    };
    // Explicit at its automatic step since its dashpots are fitted to the step (0.5 h_crit),
    // a second reference for the speed-ups beside the 0.2 h_crit.
    let automatic = find(explicit, 0.5).map(|(o, _)| o.cpu);
    let Some(auto_value) = scene.final_value(&auto.samples) else {
        return "The explicit run at 0.2 h_crit has no samples: no verdict.".into();
    };
    let bound = answer_bound(scene.kind);
    // The floor is in the scene's error units: absolute porosity, or relative settlement.
    let chaos = floor.and_then(|f| f.first().copied()).unwrap_or(0.0);
    let tolerance = bound.max(chaos);
    let off =
        |o: &super::RunOutcome| Some(scene.answer_difference(scene.final_value(&o.samples)?, auto_value));
    let mut families: Vec<Variant> = Vec::new();
    for (_, p) in curves.iter().filter(|(s, _)| *s == k) {
        if !families.contains(&p.variant) && p.variant != explicit {
            families.push(p.variant);
        }
    }
    let parts: Vec<String> = families
        .iter()
        .map(|&variant| {
            let best = curves
                .iter()
                .filter(|(s, p)| *s == k && p.variant == variant)
                .filter_map(|(_, p)| {
                    let o = p.outcome.as_ref().ok()?;
                    (off(o)? <= tolerance).then_some((o.cpu, p.step, off(o)?))
                })
                .min_by(|a, b| a.0.total_cmp(&b.0));
            match best {
                Some((cpu, step, off)) => format!(
                    "{variant} at {step}: {cpu:.1} CPU s, {:.2}x{}, off by {off:.2e}",
                    auto.cpu / cpu,
                    automatic.map_or(String::new(), |a| format!(
                        " ({:.2}x against explicit at 0.5 h_crit)",
                        a / cpu
                    ))
                ),
                None => format!("{variant}: no run within the bound"),
            }
        })
        .collect();
    format!(
        "**Same answer as explicit at 0.2 h_crit ({:.1} CPU s), within {tolerance:.3}{} ({}): cheapest run and speed-up (target 5x)**: {}.",
        auto.cpu,
        if scene.kind == StiffKind::Sleeper {
            " relative"
        } else {
            ""
        },
        if chaos > bound {
            "the chaos floor, larger than the issue's bound"
        } else {
            "the issue's bound"
        },
        parts.join("; ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_copies_are_the_examples_resized() {
        let size = StiffSize {
            stones: 37,
            width: 0.35,
            fill_time: 0.25,
            duration: 0.125,
        };
        for kind in [StiffKind::Settle, StiffKind::Sleeper] {
            let scene = resized(kind, &size).unwrap();
            let fill = scene.fill.as_ref().unwrap();
            assert_eq!(fill.settle_max_time, 0.25);
            assert_eq!(fill.estimated_count, 37);
            assert_eq!(scene.container.as_ref().unwrap().width, 0.35);
            assert_eq!(scene.simulation.duration, 0.125);
            assert!(!scene.output.frames);
            // The stiffness of the example is kept: that is what the scene is about.
            assert_eq!(scene.materials[0].normal_stiffness, 1.0e9);
            match kind {
                StiffKind::Settle => assert!(scene.sleepers.is_empty()),
                StiffKind::Sleeper => assert_eq!(scene.sleepers[0].x, 0.175),
            }
        }
    }
}
