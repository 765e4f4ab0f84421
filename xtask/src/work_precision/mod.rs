//! `cargo xtask chart`: work-precision diagrams, error against CPU time, one curve per method
//! (explicit, Park-none, Park-block, Park-full, Park-Krylov) over a range of steps, on three
//! scenes here and on the two stiff scenes of [`stiff`] ((d) settling bed and (e) sleeper, with
//! explicit density scaling and adaptive Park-Krylov as curves of their own):
//!
//! * **(a) oscillator**: a 5 x 10 cm block released at 1.5 static penetrations on its two
//!   frictionless, undamped floor contacts (the scene of the integrate crate's smoke test). The
//!   error is the largest deviation of the block's height from the closed form
//!   `y_eq - A cos(omega t)` over three periods, over the amplitude `A`.
//! * **(b) stack**: the 10-block stack of the validation suite (friction 0.5, restitution 0.5,
//!   top block sliding at 5 cm/s, released at half its static penetrations) settling for 0.5 s.
//!   The error is the RMS over 100 sample times and all blocks of the position difference from
//!   a reference run (x, y and the angle times the half-diagonal), over the block height.
//! * **(c) vibrated bed**: 500 generated stones settled in a box, then vibrated vertically at
//!   7 mm, 45 Hz for 0.5 s. Individual stones in a granular bed diverge chaotically (a nanometre
//!   today is a stone size tomorrow), so position errors saturate; the errors are those of
//!   aggregate curves against the reference run, sampled 11 times per vibration period and
//!   averaged over each period (the instantaneous bed height of a vibrated bed jumps with every
//!   throw): the bed height (CLI definition: mean over columns of the highest stone top), RMS
//!   difference of the period means over the mean stone size; the kinetic energy, RMS
//!   difference of the period means over their RMS in the reference; and the final settlement,
//!   the mean bed height over the last five periods. The *chaos floor* is the same measure
//!   between two runs at the same step whose initial states differ by one nanometre: no method
//!   can be more accurate than that against any reference.
//!
//! Every run is set up as `ballast run` sets up its main phase: the method's detection margin
//! (Park detects with an outward margin), the variant's inertia, a failed step retried as halves.
//! References: Park-block at `h omega = 0.005` for (b), explicit at 0.05 of its stability limit
//! for (c). Times are on-CPU seconds of the thread that runs the scene (each run on its own
//! 1-thread pool; two runs at a time on the 2 cores). Figures go to
//! `docs/figures/work-precision-*.png`, tables to a generated section of `docs/performance.md`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::Context;
use ballast_cli::chart::{ChartSpec, LegendCorner, Series, SeriesStyle, line_chart};
use ballast_geom::Vec2;
use ballast_integrate::{Integrator, JacobianMode, Method, NewtonSettings, World};

use crate::perf::bed::{self, BedOptions};
use crate::perf::sys::CpuClock;
use crate::report::{replace_section, table};
use crate::scenes::{self, ContactParams, G};

mod stiff;

/// Which scenes `cargo xtask chart` runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SceneSet {
    /// All five.
    All,
    /// (a)-(c): oscillator, stack, vibrated bed.
    Classic,
    /// (d)-(e): the stiff settling bed and the stiff sleeper.
    Stiff,
}

/// Options of `cargo xtask chart`.
#[derive(clap::Args)]
pub struct Args {
    /// Shorter runs and a smaller bed (CI); writes no docs or figures.
    #[arg(long)]
    quick: bool,
    /// Seed of the bed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Do not write docs/performance.md and the figures.
    #[arg(long)]
    no_write: bool,
    /// The Markdown file whose generated section is replaced.
    #[arg(long, default_value = "docs/performance.md")]
    doc: PathBuf,
    /// Directory of the figures.
    #[arg(long, default_value = "docs/figures")]
    figures: PathBuf,
    /// Runs at a time (each on one thread).
    #[arg(long, default_value_t = 2)]
    jobs: usize,
    /// Which scenes to run (each writes its own section of the doc).
    #[arg(long, value_enum, default_value = "all")]
    scenes: SceneSet,
}

/// Samples of the vibrated bed per vibration period; its errors compare period means.
const SAMPLES_PER_PERIOD: usize = 11;
/// Periods at the end of the vibrated run whose mean bed height is the final settlement.
const FINAL_PERIODS: usize = 5;

const METHODS: [Method; 5] = [
    Method::Explicit,
    Method::Park(JacobianMode::None),
    Method::Park(JacobianMode::Block),
    Method::Park(JacobianMode::Full),
    Method::Park(JacobianMode::Krylov),
];

/// What a curve runs: a method, with the inertia scaled or not, on a fixed or adaptive step.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Variant {
    method: Method,
    /// Mass and inertia multiplied by this (`[simulation] density_scaling`; 1: real inertia).
    density_scaling: f64,
    /// `step_control = "adaptive"` (`ballast_integrate::StepControl`) instead of the plain retry.
    adaptive: bool,
}

impl Variant {
    /// `method` at real inertia on a fixed step, as `ballast run` steps by default.
    const fn plain(method: Method) -> Self {
        Self {
            method,
            density_scaling: 1.0,
            adaptive: false,
        }
    }
}

impl std::fmt::Display for Variant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.method)?;
        if self.density_scaling != 1.0 {
            write!(f, ", density x{}", self.density_scaling)?;
        }
        if self.adaptive {
            write!(f, ", adaptive")?;
        }
        Ok(())
    }
}

/// One run of a scene: what it cost and what it sampled.
#[derive(Debug, Clone)]
struct RunOutcome {
    cpu: f64,
    steps: usize,
    newton: usize,
    /// Sampled values at the sample times (scene-specific).
    samples: Vec<Vec<f64>>,
    /// Largest error against a closed form (the oscillator only).
    closed_form_error: f64,
    /// Steps that were redone as halves after a fault.
    retries: usize,
}

/// One point of a work-precision curve.
#[derive(Debug, Clone)]
struct Point {
    variant: Variant,
    /// The step as the scene states it (`h omega`, or `h / h_crit`).
    step: f64,
    h: f64,
    outcome: Result<RunOutcome, String>,
    /// Errors (scene-specific measures), filled after the reference is known.
    errors: Vec<f64>,
}

/// A scene to run at many steps.
trait Scene: Sync {
    /// A fresh world at `t = 0`.
    fn world(&self) -> anyhow::Result<World>;
    /// Simulated time, s.
    fn duration(&self) -> f64;
    /// Sample times, s.
    fn sample_times(&self) -> Vec<f64>;
    /// The sampled quantities of the world now.
    fn observe(&self, world: &World) -> Vec<f64>;
    /// Error against the closed form at the world's time, if the scene has one.
    fn closed_form_error(&self, _world: &World) -> f64 {
        0.0
    }
    /// Newton's settings (the scene's own where it has a scene file).
    fn newton(&self) -> NewtonSettings {
        NewtonSettings::default()
    }
    /// The body the chaos floor's run displaces by a nanometre.
    fn perturbed_body(&self) -> usize {
        bed::FIRST_STONE
    }
}

/// Runs `scene` with `variant` at step `h` (a faulty step is retried as halves, as `ballast run`
/// does, and counted; a fault after the last halving is a failed point), sampling by linear
/// interpolation between the two steps around each sample time.
fn run_scene(scene: &dyn Scene, variant: Variant, h: f64, perturb: f64) -> Result<RunOutcome, String> {
    let mut world = scene.world().map_err(|e| e.to_string())?;
    // As `ballast run` sets up its main phase: the method's detection margin and the inertia.
    ballast_scene::build::detect_for(&mut world, variant.method);
    if world.density_scaling() != variant.density_scaling {
        world.set_density_scaling(variant.density_scaling);
    }
    if perturb != 0.0 {
        if let Some(state) = world.states_mut().get_mut(scene.perturbed_body()) {
            state.position.x += perturb;
        }
        world.invalidate_contacts();
    }
    let mut integrator = Integrator::new(variant.method, scene.newton());
    integrator.max_halvings = ballast_integrate::DEFAULT_MAX_HALVINGS;
    integrator.adaptive = variant.adaptive;
    let times = scene.sample_times();
    let steps = (scene.duration() / h).round().max(1.0) as usize;
    let mut samples: Vec<Vec<f64>> = Vec::with_capacity(times.len());
    let (mut next, mut newton, mut worst, mut retries) = (0usize, 0usize, 0.0f64, 0usize);
    let start = world.time();
    let clock = CpuClock::start();
    let mut sampling = 0.0;
    for n in 0..steps {
        let t0 = world.time() - start;
        let crosses = next < times.len() && t0 + h >= times[next] - 1e-12;
        let before = if crosses {
            let c = CpuClock::start();
            let v = scene.observe(&world);
            sampling += c.seconds();
            Some(v)
        } else {
            None
        };
        let report = integrator.step(&mut world, h).map_err(|e| format!("{e}"))?;
        newton += report.newton_iterations;
        retries += report.retries;
        let c = CpuClock::start();
        worst = worst.max(scene.closed_form_error(&world));
        if let Some(before) = before {
            let after = scene.observe(&world);
            let t1 = (n + 1) as f64 * h;
            while next < times.len() && times[next] <= t1 + 1e-12 {
                let w = ((times[next] - t0) / h).clamp(0.0, 1.0);
                samples.push(before.iter().zip(&after).map(|(a, b)| a + w * (b - a)).collect());
                next += 1;
            }
        }
        sampling += c.seconds();
    }
    Ok(RunOutcome {
        cpu: (clock.seconds() - sampling).max(0.0),
        steps,
        newton,
        samples,
        closed_form_error: worst,
        retries,
    })
}

/// RMS over samples (those both runs have) and components (or one component) of `a - b`.
fn rms_difference(a: &[Vec<f64>], b: &[Vec<f64>], component: Option<usize>) -> f64 {
    let mut sum = 0.0;
    let mut count = 0usize;
    for (x, y) in a.iter().zip(b) {
        for (k, (p, q)) in x.iter().zip(y).enumerate() {
            if component.is_none_or(|c| c == k) {
                sum += (p - q).powi(2);
                count += 1;
            }
        }
    }
    // A run may end a rounding short of the last sample time; more missing is a bug.
    let common = a.len().min(b.len());
    if count == 0 || common + 2 < a.len().max(b.len()) {
        f64::NAN
    } else {
        (sum / count as f64).sqrt()
    }
}

/// Means of consecutive windows of `per_window` samples (the last partial window dropped).
fn window_means(samples: &[Vec<f64>], per_window: usize) -> Vec<Vec<f64>> {
    samples
        .chunks_exact(per_window.max(1))
        .map(|w| {
            let mut mean = vec![0.0; w[0].len()];
            for s in w {
                for (m, x) in mean.iter_mut().zip(s) {
                    *m += x / w.len() as f64;
                }
            }
            mean
        })
        .collect()
}

/// The errors of the vibrated bed against `reference` (module docs): RMS of the period means of
/// the bed height (stone sizes) and of the kinetic energy (over the RMS of the reference's), and
/// the difference of the final settlement (mean bed height over the last periods, stone sizes).
fn bed_errors(samples: &[Vec<f64>], reference: &[Vec<f64>]) -> Vec<f64> {
    let (a, b) = (
        window_means(samples, SAMPLES_PER_PERIOD),
        window_means(reference, SAMPLES_PER_PERIOD),
    );
    let energy_scale = (b.iter().map(|s| s[1] * s[1]).sum::<f64>() / b.len().max(1) as f64).sqrt();
    let n = a.len().min(b.len());
    let tail = |w: &[Vec<f64>]| {
        let last = &w[n.saturating_sub(FINAL_PERIODS)..n];
        last.iter().map(|s| s[0]).sum::<f64>() / last.len().max(1) as f64
    };
    vec![
        rms_difference(&a, &b, Some(0)),
        rms_difference(&a, &b, Some(1)) / energy_scale,
        (tail(&a) - tail(&b)).abs(),
    ]
}

// ---------------------------------------------------------------------------------------------
// (a) oscillator
// ---------------------------------------------------------------------------------------------

struct Oscillator {
    world: World,
    omega: f64,
    equilibrium: f64,
    amplitude: f64,
    periods: f64,
}

impl Oscillator {
    fn new() -> anyhow::Result<Self> {
        let contact = ContactParams::elastic(1e6, 0.01);
        let probe = scenes::block_on_floor(&contact, Vec2::new(0.0, -G), 0.05, 0.1, 0.0)?;
        let block =
            scenes::block_on_floor(&contact, Vec2::new(0.0, -G), 0.05, 0.1, 1.5 * probe.static_depth)?;
        let y0 = block.world.states()[block.block as usize].position.y;
        Ok(Self {
            omega: block.omega,
            equilibrium: block.equilibrium_y,
            amplitude: block.equilibrium_y - y0,
            world: block.world,
            periods: 3.0,
        })
    }
}

impl Scene for Oscillator {
    fn world(&self) -> anyhow::Result<World> {
        Ok(self.world.clone())
    }
    fn duration(&self) -> f64 {
        self.periods * std::f64::consts::TAU / self.omega
    }
    fn sample_times(&self) -> Vec<f64> {
        Vec::new()
    }
    fn observe(&self, _: &World) -> Vec<f64> {
        Vec::new()
    }
    fn closed_form_error(&self, world: &World) -> f64 {
        let exact = self.equilibrium - self.amplitude * (self.omega * world.time()).cos();
        (world.states()[1].position.y - exact).abs() / self.amplitude
    }
}

// ---------------------------------------------------------------------------------------------
// (b) stack
// ---------------------------------------------------------------------------------------------

struct StackScene {
    world: World,
    omega: f64,
    duration: f64,
    height: f64,
}

impl StackScene {
    fn new(duration: f64) -> anyhow::Result<Self> {
        // The same stack as validation case 7.
        let (stack, contact) = crate::validate::stack_scene()?;
        Ok(Self {
            omega: (2.0 * contact.normal_stiffness / stack.lightest).sqrt(),
            world: stack.world,
            duration,
            height: 0.05,
        })
    }
}

impl Scene for StackScene {
    fn world(&self) -> anyhow::Result<World> {
        Ok(self.world.clone())
    }
    fn duration(&self) -> f64 {
        self.duration
    }
    fn sample_times(&self) -> Vec<f64> {
        (1..=100).map(|k| k as f64 * self.duration / 100.0).collect()
    }
    fn observe(&self, world: &World) -> Vec<f64> {
        world
            .states()
            .iter()
            .zip(world.bodies())
            .filter(|(_, b)| b.is_dynamic())
            .flat_map(|(s, b)| {
                let r = b.shape.bounding_radius();
                [
                    s.position.x / self.height,
                    s.position.y / self.height,
                    s.angle * r / self.height,
                ]
            })
            .collect()
    }
}

// ---------------------------------------------------------------------------------------------
// (c) vibrated bed
// ---------------------------------------------------------------------------------------------

struct VibratedBed {
    bed: bed::Bed,
    duration: f64,
    spacing: f64,
}

impl VibratedBed {
    fn new(stones: usize, seed: u64, duration: f64) -> anyhow::Result<Self> {
        let mut resting = bed::build(&BedOptions {
            stones,
            seed,
            aspect: 2.0,
            vibration: None,
        })?;
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
        pool.install(|| bed::settle(&mut resting, 0.01, 1.0))?;
        let vibrated = bed::rebox(&resting, Some(bed::paper_vibration()))?;
        Ok(Self {
            bed: vibrated,
            duration,
            spacing: 1.0 / (bed::paper_vibration().frequency * SAMPLES_PER_PERIOD as f64),
        })
    }
}

impl Scene for VibratedBed {
    fn world(&self) -> anyhow::Result<World> {
        Ok(self.bed.world.clone())
    }
    fn duration(&self) -> f64 {
        self.duration
    }
    fn sample_times(&self) -> Vec<f64> {
        evenly_spaced(self.duration, self.spacing)
    }
    fn observe(&self, world: &World) -> Vec<f64> {
        vec![
            bed::bed_height(world, self.bed.width, self.bed.mean_size) / self.bed.mean_size,
            world.kinetic_energy(),
        ]
    }
}

// ---------------------------------------------------------------------------------------------
// Driver
// ---------------------------------------------------------------------------------------------

/// A run to do: scene index, method, step label, step, initial perturbation.
#[derive(Debug, Clone, Copy)]
struct Job {
    scene: usize,
    variant: Variant,
    step: f64,
    h: f64,
    perturb: f64,
}

/// Runs a job, repeated until it has used at least 50 ms of CPU (at most 2000 times) so that
/// the tiny scenes get a measurable time; the CPU time is the mean of the repetitions.
fn repeated(scene: &dyn Scene, job: &Job) -> Result<RunOutcome, String> {
    let mut outcome = run_scene(scene, job.variant, job.h, job.perturb)?;
    let (mut total, mut runs) = (outcome.cpu, 1usize);
    while total < 0.05 && runs < 2000 {
        total += run_scene(scene, job.variant, job.h, job.perturb)?.cpu;
        runs += 1;
    }
    outcome.cpu = total / runs as f64;
    Ok(outcome)
}

/// Runs the jobs `jobs` at a time, each on its own 1-thread pool; results in job order.
fn run_jobs(
    scenes: &[&dyn Scene],
    jobs: &[Job],
    parallel: usize,
) -> anyhow::Result<Vec<Result<RunOutcome, String>>> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<RunOutcome, String>>>> = Mutex::new(vec![None; jobs.len()]);
    let failure: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..parallel.max(1) {
            scope.spawn(|| {
                let pool = match rayon::ThreadPoolBuilder::new().num_threads(1).build() {
                    Ok(p) => p,
                    Err(e) => {
                        *failure.lock().unwrap_or_else(|p| p.into_inner()) = Some(e.into());
                        return;
                    }
                };
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(job) = jobs.get(k) else { break };
                    let outcome = pool.install(|| repeated(scenes[job.scene], job));
                    eprintln!(
                        "chart: scene {} {} step {:.3}: {}",
                        job.scene,
                        job.variant,
                        job.step,
                        match &outcome {
                            Ok(o) => format!("{:.3e} CPU s", o.cpu),
                            Err(e) => format!("failed ({e})"),
                        }
                    );
                    results.lock().unwrap_or_else(|p| p.into_inner())[k] = Some(outcome);
                }
            });
        }
    });
    if let Some(e) = failure.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(e);
    }
    Ok(results
        .into_inner()
        .unwrap_or_else(|p| p.into_inner())
        .into_iter()
        .map(|r| r.unwrap_or_else(|| Err("not run".into())))
        .collect())
}

/// Runs the jobs ([`run_jobs`]) and makes each a point of its scene, errors still empty.
fn run_points(scenes: &[&dyn Scene], jobs: &[Job], parallel: usize) -> anyhow::Result<Vec<(usize, Point)>> {
    let outcomes = run_jobs(scenes, jobs, parallel)?;
    Ok(jobs
        .iter()
        .zip(outcomes)
        .map(|(j, outcome)| {
            (
                j.scene,
                Point {
                    variant: j.variant,
                    step: j.step,
                    h: j.h,
                    outcome,
                    errors: Vec::new(),
                },
            )
        })
        .collect())
}

/// Steps of each method in each scene.
struct Steps {
    oscillator: Vec<f64>,
    stack: Vec<f64>,
    bed_explicit: Vec<f64>,
    bed_park: Vec<f64>,
    bed_park_none: Vec<f64>,
    bed_park_full: Vec<f64>,
}

/// Runs the work-precision study.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.scenes != SceneSet::Stiff {
        run_classic(&args)?;
    }
    if args.scenes != SceneSet::Classic {
        let write = !(args.quick || args.no_write);
        if write {
            std::fs::create_dir_all(&args.figures)?;
        }
        let text = stiff::run(args.quick, args.jobs, write.then_some(args.figures.as_path()))?;
        println!("{text}");
        if write {
            replace_section(&args.doc, "chart-stiff-scenes", &text)?;
            eprintln!("chart: wrote the stiff scenes' section of {}", args.doc.display());
        }
    }
    Ok(())
}

/// Scenes (a)-(c).
fn run_classic(args: &Args) -> anyhow::Result<()> {
    let quick = args.quick;
    let (stack_time, stones, bed_time) = if quick { (0.1, 150, 0.04) } else { (0.5, 500, 0.5) };
    let steps = if quick {
        Steps {
            oscillator: vec![0.05, 0.2, 1.0],
            stack: vec![0.1, 0.5, 2.0],
            bed_explicit: vec![0.2, 0.8],
            bed_park: vec![0.5, 2.0],
            bed_park_none: vec![0.5],
            bed_park_full: vec![1.0],
        }
    } else {
        Steps {
            oscillator: vec![0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 1.5],
            stack: vec![0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 4.0],
            bed_explicit: vec![0.1, 0.2, 0.4, 0.7, 0.9],
            bed_park: vec![0.25, 0.5, 1.0, 2.0, 4.0],
            bed_park_none: vec![0.25, 0.5, 1.0],
            bed_park_full: vec![0.5, 1.0, 2.0],
        }
    };
    let started = std::time::Instant::now();
    let oscillator = Oscillator::new()?;
    let stack = StackScene::new(stack_time)?;
    eprintln!("chart: settling the {stones}-stone bed");
    let vibrated = VibratedBed::new(stones, args.seed, bed_time)?;
    let scenes: [&dyn Scene; 3] = [&oscillator, &stack, &vibrated];
    let critical = vibrated.bed.auto_dt.critical;
    let bed_omega = vibrated.bed.auto_dt.omega;

    let mut jobs = Vec::new();
    let job = |scene, method, step, h| Job {
        scene,
        variant: Variant::plain(method),
        step,
        h,
        perturb: 0.0,
    };
    // The expensive references first, so that the two workers end together.
    let stack_reference = job(1, Method::Park(JacobianMode::Block), 0.005, 0.005 / stack.omega);
    let bed_reference = job(2, Method::Explicit, 0.05, 0.05 * critical);
    let floor_step = steps.bed_explicit[0];
    let bed_floor = Job {
        perturb: 1e-9,
        ..job(2, Method::Explicit, floor_step, floor_step * critical)
    };
    jobs.extend([bed_reference, stack_reference, bed_floor]);
    for method in METHODS {
        let bed_steps: &[f64] = match method {
            Method::Explicit => &steps.bed_explicit,
            Method::Park(JacobianMode::None) => &steps.bed_park_none,
            Method::Park(JacobianMode::Block) => &steps.bed_park,
            Method::Park(JacobianMode::Full | JacobianMode::Krylov) => &steps.bed_park_full,
        };
        for &s in bed_steps {
            let h = if method == Method::Explicit {
                s * critical
            } else {
                s / bed_omega
            };
            jobs.push(job(2, method, s, h));
        }
        for &s in &steps.stack {
            jobs.push(job(1, method, s, s / stack.omega));
        }
        for &s in &steps.oscillator {
            jobs.push(job(0, method, s, s / oscillator.omega));
        }
    }
    let mut points = run_points(&scenes, &jobs, args.jobs)?;
    let (reference_stack, reference_bed, floor) =
        (points[1].1.clone(), points[0].1.clone(), points[2].1.clone());
    let reference_samples = |p: &Point| p.outcome.as_ref().ok().map(|o| o.samples.clone());
    let stack_ref = reference_samples(&reference_stack).context("the stack reference failed")?;
    let bed_ref = reference_samples(&reference_bed).context("the bed reference failed")?;
    for (scene, point) in points.iter_mut() {
        let Ok(outcome) = &point.outcome else { continue };
        point.errors = match scene {
            0 => vec![outcome.closed_form_error],
            1 => vec![rms_difference(&outcome.samples, &stack_ref, None)],
            _ => bed_errors(&outcome.samples, &bed_ref),
        };
    }
    // The chaos floor: the perturbed run against its unperturbed twin among the curves.
    let twin = points[3..]
        .iter()
        .find(|(s, p)| *s == 2 && p.variant == Variant::plain(Method::Explicit) && p.step == floor_step)
        .map(|(_, p)| p.clone());
    let chaos_floor = match (&floor.outcome, twin.as_ref().map(|t| &t.outcome)) {
        (Ok(a), Some(Ok(b))) => Some(bed_errors(&a.samples, &b.samples)),
        _ => None,
    };
    // Leave the references and the floor run out of the curves.
    let curves: Vec<(usize, Point)> = points.split_off(3);

    let mut text = String::new();
    let _ = writeln!(
        text,
        "Produced by `cargo xtask chart{}` in {:.0} s ({} runs at a time, each on one thread; times are on-CPU seconds of the run's thread).\n",
        if quick { " --quick" } else { "" },
        started.elapsed().as_secs_f64(),
        args.jobs
    );
    let names = ["oscillator", "stack", "vibrated bed"];
    for (scene, name) in names.iter().enumerate() {
        let step_name = if scene == 2 {
            "step (h omega; explicit: h / h_crit)"
        } else {
            "h omega"
        };
        let errors: &[&str] = if scene == 2 {
            &[
                "bed height, period means (stone sizes)",
                "KE, period means (relative)",
                "final settlement (stone sizes)",
            ]
        } else {
            &["error"]
        };
        let header = table_header("method", step_name, errors);
        let rows: Vec<Vec<String>> = curves
            .iter()
            .filter(|(s, _)| *s == scene)
            .map(|(_, p)| point_row(p, errors.len()))
            .collect();
        let _ = writeln!(text, "**({}) {name}**\n", ["a", "b", "c"][scene]);
        text.push_str(&table(&header, &rows));
        if scene == 2 {
            if let Some(f) = &chaos_floor {
                let _ = writeln!(
                    text,
                    "\nChaos floor (two explicit runs at {floor_step} h_crit whose initial states differ by 1 nm, same measures): bed height {:.2e} stone sizes, KE {:.2e}, final settlement {:.2e} stone sizes. Reference: explicit at 0.05 h_crit; h_crit = {critical:.2e} s, omega = {bed_omega:.0} rad/s.",
                    f[0], f[1], f[2]
                );
            }
            if let Some(line) = equal_accuracy(&curves, chaos_floor.as_deref()) {
                let _ = writeln!(text, "\n{line}");
            }
        }
        text.push('\n');
    }
    println!("{text}");
    if !(args.quick || args.no_write) {
        std::fs::create_dir_all(&args.figures)?;
        let dir = &args.figures;
        let floor = |k: usize| chaos_floor.as_ref().and_then(|f| f.get(k).copied());
        chart(
            &dir.join("work-precision-oscillator.png"),
            "(a) oscillator: block on two contacts, 3 periods",
            "largest error / amplitude",
            &curves,
            (0, 0),
            None,
        )?;
        chart(
            &dir.join("work-precision-stack.png"),
            "(b) 10-block stack settling, 0.5 s",
            "RMS position error / block height",
            &curves,
            (1, 0),
            None,
        )?;
        chart(
            &dir.join("work-precision-vibrated.png"),
            "(c) 500-stone bed, 7 mm 45 Hz, 0.5 s: bed height",
            "RMS error of period-mean bed height / stone size",
            &curves,
            (2, 0),
            floor(0),
        )?;
        chart(
            &dir.join("work-precision-vibrated-energy.png"),
            "(c) 500-stone bed, 7 mm 45 Hz, 0.5 s: kinetic energy",
            "RMS error of period-mean KE / RMS KE",
            &curves,
            (2, 1),
            floor(1),
        )?;
        replace_section(&args.doc, "chart-work-precision", &text)?;
        eprintln!(
            "chart: wrote {} and the figures in {}",
            args.doc.display(),
            args.figures.display()
        );
    }
    Ok(())
}

/// The header of a table of points: the variant, its step, the run's figures and `errors`.
fn table_header<'a>(variant: &'a str, step: &'a str, errors: &[&'a str]) -> Vec<&'a str> {
    let mut header = vec![
        variant,
        step,
        "h (s)",
        "steps",
        "retried",
        "Newton it./step",
        "CPU s",
    ];
    header.extend_from_slice(errors);
    header
}

/// A point's row under [`table_header`] with `errors` error columns.
fn point_row(p: &Point, errors: usize) -> Vec<String> {
    let mut row = vec![
        p.variant.to_string(),
        format!("{}", p.step),
        format!("{:.2e}", p.h),
    ];
    match &p.outcome {
        Ok(o) => {
            row.push(o.steps.to_string());
            row.push(o.retries.to_string());
            row.push(if matches!(p.variant.method, Method::Park(_)) {
                format!("{:.2}", o.newton as f64 / o.steps as f64)
            } else {
                "-".into()
            });
            row.push(format!("{:.3e}", o.cpu));
            row.extend(p.errors.iter().map(|e| format!("{e:.2e}")));
        }
        Err(e) => {
            row.extend(["-", "-", "-", "-"].map(String::from));
            row.push(format!("failed: {}", short(e)));
            row.extend((1..errors).map(|_| "-".to_string()));
        }
    }
    row
}

/// Sample times every `spacing` up to `duration` (the last at `duration` when it is a multiple).
fn evenly_spaced(duration: f64, spacing: f64) -> Vec<f64> {
    let n = (duration / spacing).round() as usize;
    (1..=n).map(|k| k as f64 * spacing).collect()
}

/// The first clause of an error message.
fn short(e: &str) -> String {
    e.split(';').next().unwrap_or(e).chars().take(80).collect()
}

/// The target "Park-block time to solution on the vibrated bed <= 1/3 of explicit at equal
/// accuracy". On the vibrated bed the errors of all methods are of the order of the chaos
/// floor, so "equal accuracy" is a threshold rather than a curve crossing: a run is accurate
/// when both its period-mean errors (bed height, kinetic energy) are within the larger of twice
/// the chaos floor and the explicit method's errors at 0.2 h_crit (its automatic step until
/// its dashpots were fitted to the step; 0.5 since). The time to solution of a method is its cheapest accurate run.
fn equal_accuracy(curves: &[(usize, Point)], floor: Option<&[f64]>) -> Option<String> {
    let auto = curves.iter().find(|(s, p)| {
        *s == 2 && p.variant == Variant::plain(Method::Explicit) && (p.step - 0.2).abs() < 1e-9
    })?;
    let threshold: Vec<f64> = (0..2)
        .map(|k| {
            let own = auto.1.errors.get(k).copied().unwrap_or(f64::NAN);
            let chaos = floor.and_then(|f| f.get(k)).map_or(0.0, |f| 2.0 * f);
            own.max(chaos)
        })
        .collect();
    let cheapest = |method: Method| {
        curves
            .iter()
            .filter(|(s, p)| *s == 2 && p.variant == Variant::plain(method))
            .filter_map(|(_, p)| {
                let o = p.outcome.as_ref().ok()?;
                let accurate = (0..2).all(|k| p.errors.get(k).is_some_and(|e| *e <= threshold[k]));
                accurate.then_some((o.cpu, p.step))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
    };
    let explicit = cheapest(Method::Explicit)?;
    let mut parts = vec![format!(
        "Accuracy threshold: period-mean bed height within {:.2e} stone sizes and KE within {:.2e} (the larger of twice the chaos floor and the explicit errors at 0.2 h_crit). Cheapest accurate run: explicit {:.2} CPU s (at {} h_crit)",
        threshold[0], threshold[1], explicit.0, explicit.1
    )];
    for method in [
        Method::Park(JacobianMode::None),
        Method::Park(JacobianMode::Block),
        Method::Park(JacobianMode::Full),
        Method::Park(JacobianMode::Krylov),
    ] {
        parts.push(match cheapest(method) {
            Some((t, step)) => format!(
                "{method} {t:.2} CPU s (h omega = {step}, {:.2}x explicit)",
                t / explicit.0
            ),
            None => format!("{method}: no accurate run"),
        });
    }
    let verdict = match cheapest(Method::Park(JacobianMode::Block)) {
        Some((t, _)) if t <= explicit.0 / 3.0 => "met",
        _ => "missed",
    };
    Some(format!(
        "**Equal accuracy (target: Park-block time to solution <= 1/3 of explicit: {verdict}).** {}.",
        parts.join("; ")
    ))
}

fn chart(
    path: &Path,
    title: &str,
    y_label: &str,
    curves: &[(usize, Point)],
    (scene, measure): (usize, usize),
    floor: Option<f64>,
) -> anyhow::Result<()> {
    let mut spec = ChartSpec::new(title, "CPU time (s)", y_label);
    spec.log_x = true;
    spec.log_y = true;
    spec.legend_at = LegendCorner::UpperRight;
    // One curve per variant of the scene, in the order the jobs were made.
    let mut variants: Vec<Variant> = Vec::new();
    for (_, p) in curves.iter().filter(|(s, _)| *s == scene) {
        if !variants.contains(&p.variant) {
            variants.push(p.variant);
        }
    }
    for variant in variants {
        let mut points: Vec<(f64, f64)> = curves
            .iter()
            .filter(|(s, p)| *s == scene && p.variant == variant)
            .filter_map(|(_, p)| Some((p.outcome.as_ref().ok()?.cpu, *p.errors.get(measure)?)))
            .filter(|(t, e)| *t > 0.0 && *e > 0.0 && e.is_finite())
            .collect();
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        if points.is_empty() {
            continue;
        }
        spec.series.push(Series {
            name: variant.to_string(),
            points,
            style: SeriesStyle::LineAndMarkers,
            color: None,
        });
    }
    if let Some(floor) = floor.filter(|f| *f > 0.0) {
        let times = spec.series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
        let (lo, hi) = times.fold((f64::INFINITY, 0.0f64), |(lo, hi), t| (lo.min(t), hi.max(t)));
        if lo < hi {
            spec.series.push(Series {
                name: "chaos floor (1 nm perturbation)".into(),
                points: vec![(lo, floor), (hi, floor)],
                style: SeriesStyle::Line,
                // Black: the palette's own grey (its eighth colour) is a variant's.
                color: Some([0, 0, 0]),
            });
        }
    }
    line_chart(path, &spec).with_context(|| format!("chart {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn period_means_and_rms_differences() {
        let a: Vec<Vec<f64>> = (0..6).map(|k| vec![k as f64, 1.0]).collect();
        let means = window_means(&a, 3);
        assert_eq!(means, vec![vec![1.0, 1.0], vec![4.0, 1.0]]);
        let b: Vec<Vec<f64>> = a.iter().map(|s| vec![s[0] + 2.0, s[1]]).collect();
        assert!((rms_difference(&a, &b, Some(0)) - 2.0).abs() < 1e-12);
        assert_eq!(rms_difference(&a, &b, Some(1)), 0.0);
        assert!((rms_difference(&a, &b, None) - 2.0f64.sqrt()).abs() < 1e-12);
        // Series of very different lengths are not comparable.
        assert!(rms_difference(&a[..2], &b, None).is_nan());
    }
}
