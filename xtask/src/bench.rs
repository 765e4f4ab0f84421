//! `cargo xtask bench`: the speed of ballast on dense beds of generated stones.
//!
//! Four measurements, all in one run so that their ratios are measured side by side on the same
//! (shared) machine:
//!
//! 1. **Scaling.** Deposited beds ([`crate::perf::bed`]) of 1k, 4k, 16k, 64k and 100k stones, at
//!    rest in a fixed box, stepped with the explicit method (at its `dt = "auto"`, 0.2 of the
//!    stability limit) and with Park-block (at its `dt = "auto"`, `h omega = 1`): time per step
//!    and per body-step, broken down by stage (far level, near level, forces and Jacobian
//!    blocks, linear solve, update, elements), Newton iterations per step, heap bytes per stone.
//! 2. **Threads.** The same runs on 1 and 2 threads (rayon pools), interleaved block by block.
//! 3. **Peer.** The same beds in Rapier ([`crate::perf::peer`]): body-steps per second of a
//!    resting pile, and the wall time per simulated second of a settled 1000-stone bed in a box
//!    vibrated at 7 mm, 45 Hz, Rapier at `dt = 1/900` s against ballast at its automatic steps.
//! 4. **The paper's claim** on the block-diagonal Jacobian: cost of a Newton iteration and of a
//!    step of Park-block against Park-none, and the largest step each converges at on the
//!    vibrated bed with the time to simulate a fixed interval.
//!
//! Tables go to stdout as Markdown and, unless `--quick` or `--no-write`, into the generated
//! sections of `docs/performance.md`.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use ballast_cli::chart::{ChartSpec, LegendCorner, Series, SeriesStyle, line_chart};
use ballast_geom::Pose;
use ballast_integrate::{
    BodyDef, DetectionSettings, Integrator, JacobianMode, Method, NewtonSettings, Stage, StepProfile, World,
};

use crate::perf::bed::{self, Bed, BedOptions};
use crate::perf::peer::{self, Peer};
use crate::perf::stages::{Run, Stepper, interleave};
use crate::perf::{alloc, sys};
use crate::report::{replace_section, table};

/// Options of `cargo xtask bench`.
#[derive(clap::Args)]
pub struct Args {
    /// Small beds and short runs, to check that the benchmark runs (CI); writes no docs.
    #[arg(long)]
    quick: bool,
    /// Bed sizes (stones) of the scaling runs, instead of 1000,4000,16000,64000,100000.
    #[arg(long, value_delimiter = ',')]
    sizes: Option<Vec<usize>>,
    /// Largest bed also run in Rapier (body-steps per second of the resting pile).
    #[arg(long, default_value_t = 16_000)]
    peer_max: usize,
    /// Seed of the beds.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Seconds of stepping per run and bed (the step count follows, within limits).
    #[arg(long)]
    budget: Option<f64>,
    /// Do not write docs/performance.md.
    #[arg(long)]
    no_write: bool,
    /// Only the scaling beds (no settled/vibrated bed, no claim); writes no docs.
    #[arg(long)]
    scaling_only: bool,
    /// Only step the first bed of `--sizes` with this method (`explicit`, `park-none`,
    /// `park-block`, `park-full`, `park-krylov`) on one thread for `--budget` seconds, for a profiler
    /// (`perf record -g target/release/xtask bench --profile explicit --sizes 16000`).
    #[arg(long)]
    profile: Option<String>,
    /// With `--profile`: the neighbour list's skin as a fraction of the depth of sensitivity
    /// (default: the simulator's).
    #[arg(long)]
    skin: Option<f64>,
    /// With `--profile`: vibrate the box at the paper's 7 mm, 45 Hz.
    #[arg(long)]
    vibrate: bool,
    /// With `--profile`: stop after this many steps (or the budget), so that two builds compare
    /// over the same steps, e.g. by instruction counts under `valgrind --tool=callgrind`.
    #[arg(long)]
    steps: Option<usize>,
    /// The Markdown file whose generated sections are replaced.
    #[arg(long, default_value = "docs/performance.md")]
    doc: PathBuf,
    /// Skip the LAMMPS peer (`cargo xtask bench-peer`; also skipped with `--quick`).
    #[arg(long)]
    no_peer: bool,
}

/// Step and duration settings of one invocation.
struct Plan {
    sizes: Vec<usize>,
    budget: f64,
    /// Steps of each run in one round (the same for every bed).
    round_steps: usize,
    /// Most rounds on a bed.
    max_rounds: usize,
    vibrated_time: f64,
    claim_time: f64,
    claim_steps: Vec<f64>,
}

impl Plan {
    fn of(args: &Args) -> Self {
        let sizes = args.sizes.clone().unwrap_or_else(|| {
            if args.quick {
                vec![1_000, 4_000]
            } else {
                vec![1_000, 4_000, 16_000, 64_000, 100_000]
            }
        });
        if args.quick {
            Self {
                sizes,
                budget: args.budget.unwrap_or(0.5),
                round_steps: 8,
                max_rounds: 3,
                vibrated_time: 0.01,
                claim_time: 0.004,
                claim_steps: vec![0.5, 1.0, 2.0],
            }
        } else {
            Self {
                sizes,
                budget: args.budget.unwrap_or(5.0),
                round_steps: 20,
                max_rounds: 20,
                vibrated_time: 0.1,
                claim_time: 0.02,
                claim_steps: vec![0.25, 0.5, 1.0, 2.0, 4.0, 8.0],
            }
        }
    }
}

/// Everything measured, for the tables.
#[derive(Default)]
struct Results {
    scaling: Vec<SizeResult>,
    vibrated: Option<VibratedResult>,
    claim: Option<ClaimResult>,
    /// `(stones, LAMMPS CPU / ballast CPU)` of the LAMMPS peer, when it ran.
    lammps: Option<Vec<(usize, f64)>>,
    /// Wall time of the whole bench, s (set before the targets table).
    seconds: f64,
}

/// One bed.
struct SizeResult {
    stones: usize,
    /// "deposit" or "settled".
    kind: &'static str,
    build_seconds: f64,
    /// Contact elements at the start and at the end of the explicit run.
    contacts: (usize, usize),
    listed_pairs: usize,
    h_explicit: f64,
    h_park: f64,
    memory: Memory,
    runs: Vec<RunSummary>,
    /// The library's step profile of the explicit run on 1 thread, summed over its timed steps.
    explicit_profile: StepProfile,
    /// The same on 2 threads.
    explicit_profile_two_threads: StepProfile,
    /// The step profile of the Park-block run on 1 thread.
    park_profile: StepProfile,
}

/// Wall seconds per step of `stage` in a profile.
fn per_step(profile: &StepProfile, stage: Stage) -> f64 {
    profile.time(stage).as_secs_f64() / profile.steps.max(1) as f64
}

/// One Park-block Newton iteration (a force evaluation with the Jacobian blocks, the blocks'
/// assembly, the linear solve and the iteration's update) over one plain force evaluation of
/// the explicit run on the same bed, both from the library's step profile.
fn iteration_ratio(s: &SizeResult) -> f64 {
    let (p, e) = (&s.park_profile, &s.explicit_profile);
    let seconds = |stage| p.time(stage).as_secs_f64();
    let iteration = seconds(Stage::Forces) / p.force_evaluations.max(1) as f64
        + (seconds(Stage::Jacobian) + seconds(Stage::LinearSolve) + seconds(Stage::Update))
            / p.newton_iterations.max(1) as f64;
    let evaluation = e.time(Stage::Forces).as_secs_f64() / e.force_evaluations.max(1) as f64;
    iteration / evaluation.max(f64::MIN_POSITIVE)
}

/// Heap bytes per stone.
#[derive(Debug, Clone, Copy, Default)]
struct Memory {
    /// Bodies (shapes, mass properties, states).
    bodies: f64,
    /// What the first contact detection adds (bound lists, heap, elements).
    detection: f64,
    /// Peak added by three explicit steps (integrator buffers, temporaries).
    explicit: f64,
    /// Peak added by three Park-block steps.
    park: f64,
    /// Allocations per step over the steps after those three, explicit and Park-block (the
    /// steady state: a step that allocates nothing there shows 0).
    allocations_per_step: [f64; 2],
}

impl Memory {
    fn total(&self, park: bool) -> f64 {
        self.bodies + self.detection + if park { self.park } else { self.explicit }
    }
}

#[derive(Clone)]
struct RunSummary {
    label: String,
    threads: usize,
    seconds: f64,
    cpu: f64,
    newton: f64,
    steps: usize,
    retries: usize,
}

impl RunSummary {
    fn of(run: &Run) -> Self {
        let steps = run.counts.steps.max(1) as f64;
        Self {
            label: run.label.clone(),
            threads: run.threads,
            seconds: run.seconds_per_step(),
            cpu: run.cpu_per_step(),
            newton: run.counts.newton as f64 / steps,
            steps: run.counts.steps,
            retries: run.counts.retries,
        }
    }
}

impl SizeResult {
    fn run(&self, label: &str, threads: usize) -> Option<&RunSummary> {
        self.runs
            .iter()
            .find(|r| r.label == label && r.threads == threads)
    }
}

/// The vibrated 1000-stone bed.
struct VibratedResult {
    stones: usize,
    settle_time: f64,
    simulated: f64,
    /// (label, dt, wall seconds per simulated second, steps, KE at end, mean height change).
    rows: Vec<VibratedRow>,
}

struct VibratedRow {
    label: String,
    dt: f64,
    wall_per_second: f64,
    cpu_per_second: f64,
    steps: usize,
    kinetic_energy: f64,
    rise: f64,
    iterations: f64,
}

/// The claim on the block-diagonal Jacobian.
struct ClaimResult {
    interval: f64,
    omega: f64,
    /// (mode, h omega, outcome).
    rows: Vec<ClaimRow>,
}

struct ClaimRow {
    mode: &'static str,
    h_omega: f64,
    h: f64,
    outcome: Result<ClaimOutcome, String>,
}

struct ClaimOutcome {
    wall: f64,
    steps: usize,
    iterations: f64,
    max_iterations: usize,
    retries: usize,
}

const EXPLICIT: &str = "explicit";
/// Steps after the first three over which the allocations of a step are counted.
const STEADY_STEPS: usize = 10;
/// Rapier's step in the comparison, s.
const RAPIER_DT: f64 = 1.0 / 900.0;
const PARK_BLOCK: &str = "park-block";
const RAPIER: &str = "rapier";

fn pools() -> anyhow::Result<Vec<(usize, rayon::ThreadPool)>> {
    [1usize, 2]
        .into_iter()
        .map(|t| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build()
                .map(|p| (t, p))
                .context("thread pool")
        })
        .collect()
}

/// An integrator as the CLI sets it up: default Newton settings, a faulty step retried as two
/// halves up to 3 times nested (`ballast run` does the same); retries are counted.
fn integrator(method: Method) -> Integrator {
    let mut integrator = Integrator::new(method, NewtonSettings::default());
    integrator.max_halvings = ballast_integrate::DEFAULT_MAX_HALVINGS;
    integrator
}

/// Runs the benchmark.
pub fn run(args: Args) -> anyhow::Result<()> {
    let plan = Plan::of(&args);
    if let Some(method) = &args.profile {
        return profile(method, &plan, args.seed, args.skin, args.vibrate, args.steps);
    }
    let started = Instant::now();
    let load_before = sys::load_average();
    let pools = pools()?;
    let mut results = Results::default();
    for &n in &plan.sizes {
        eprintln!("bench: bed of {n} stones");
        results
            .scaling
            .push(bench_size(n, args.seed, &plan, &pools, n <= args.peer_max)?);
    }
    if !args.scaling_only {
        eprintln!("bench: settled and vibrated 1000-stone bed");
        let (settled, vibrated, claim) = bench_vibrated(args.seed, &plan, &pools)?;
        results.scaling.push(settled);
        results.vibrated = Some(vibrated);
        results.claim = Some(claim);
    }
    // The peer before the tables, so that the targets table has its figures.
    if !(args.no_peer || args.quick) {
        let write = !(args.no_write || args.scaling_only);
        results.lammps = crate::perf::lammps::append_to_bench(args.seed, write.then_some(args.doc.as_path()));
    }
    results.seconds = started.elapsed().as_secs_f64();
    let load_after = sys::load_average();
    let command = if args.quick {
        "cargo xtask bench --quick".to_string()
    } else {
        "cargo xtask bench".to_string()
    };
    let context = format!(
        "Produced by `{command}` in {:.0} s; load average {} before, {} after (2 cores); peak resident set {} MiB.",
        started.elapsed().as_secs_f64(),
        load_before.map_or("?".into(), |l| format!("{l:.2}")),
        load_after.map_or("?".into(), |l| format!("{l:.2}")),
        sys::status_kib("VmHWM").map_or("?".into(), |k| format!("{:.0}", k as f64 / 1024.0)),
    );
    let sections = [
        ("bench-scaling", scaling_tables(&results, &context)),
        ("bench-peer", peer_tables(&results)),
        ("bench-claim", claim_tables(&results)),
        ("bench-targets", target_table(&results)),
    ];
    for (name, text) in &sections {
        println!("<!-- {name} -->\n{text}");
    }
    if !(args.quick || args.no_write || args.scaling_only) {
        for (name, text) in &sections {
            replace_section(&args.doc, name, text)?;
        }
        let figures = args
            .doc
            .parent()
            .map_or(PathBuf::from("figures"), |d| d.join("figures"));
        std::fs::create_dir_all(&figures)?;
        scaling_chart(&results, &figures.join("scaling.png"))?;
        scaling_stage_chart(&results, &figures.join("scaling-stages.png"))?;
        eprintln!("bench: wrote {}", args.doc.display());
    }
    Ok(())
}

/// Steps one deposited bed with one method for the budget (for profilers), and prints the rate.
fn profile(
    method: &str,
    plan: &Plan,
    seed: u64,
    skin: Option<f64>,
    vibrate: bool,
    max_steps: Option<usize>,
) -> anyhow::Result<()> {
    let method = match method {
        "explicit" => Method::Explicit,
        "park-none" => Method::Park(JacobianMode::None),
        "park-block" => Method::Park(JacobianMode::Block),
        "park-full" => Method::Park(JacobianMode::Full),
        "park-krylov" => Method::Park(JacobianMode::Krylov),
        other => anyhow::bail!(
            "unknown method `{other}` (explicit, park-none, park-block, park-full, park-krylov)"
        ),
    };
    let n = plan.sizes.first().copied().unwrap_or(16_000);
    let bed = bed::build(&BedOptions {
        vibration: vibrate.then(bed::paper_vibration),
        ..BedOptions::resting(n, seed ^ n as u64)
    })?;
    let h = if method == Method::Explicit {
        bed.auto_dt.explicit
    } else {
        bed.auto_dt.park
    };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    pool.install(|| {
        let mut world = bed.world.clone();
        if let Some(skin_fraction) = skin {
            world.set_detection_settings(ballast_integrate::DetectionSettings {
                skin_fraction,
                ..world.detection_settings()
            });
        }
        let mut integrator = integrator(method);
        integrator.set_profiling(true);
        let clock = sys::CpuClock::start();
        let mut steps = 0usize;
        while clock.seconds() < plan.budget && max_steps.is_none_or(|m| steps < m) {
            integrator.step(&mut world, h)?;
            steps += 1;
        }
        let seconds = clock.seconds();
        println!(
            "{method}: {n} stones, {steps} steps of {h:.2e} s, {:.0} CPU ns per body-step",
            seconds * 1e9 / (steps * n) as f64
        );
        let list = world.neighbour_stats();
        println!(
            "  neighbour list: {} builds in {} detections ({:.0} ns per stone and build); {:.2} listed pairs and {:.2} candidate vertices per stone",
            list.builds,
            list.refreshes,
            list.build_time.as_secs_f64() * 1e9 / (list.builds.max(1) * n as u64) as f64,
            list.pairs as f64 / n as f64,
            list.candidates as f64 / n as f64,
        );
        let profile = integrator.profile();
        let stages: Vec<String> = Stage::ALL
            .iter()
            .map(|&stage| format!("{} {:.0}", stage.name(), per_step(profile, stage) * 1e9 / n as f64))
            .collect();
        println!("  wall ns per body-step by stage: {}", stages.join(", "));
        let per = |count: usize| count as f64 / profile.steps.max(1) as f64;
        println!(
            "  per step: {:.2} force evaluations, {:.2} Newton iterations, {:.2} Newton matrices formed, {:.3} retries; {:.0} ns per force evaluation and body",
            per(profile.force_evaluations),
            per(profile.newton_iterations),
            per(profile.jacobian_updates),
            per(profile.retries),
            profile.time(Stage::Forces).as_secs_f64() * 1e9 / (profile.force_evaluations.max(1) * n) as f64,
        );
        Ok(())
    })
}

/// Warms a copy of the bed up with `method` for a few steps.
fn warmed(world: &World, method: Method, h: f64, steps: usize) -> anyhow::Result<World> {
    let mut world = world.clone();
    let mut integrator = integrator(method);
    for _ in 0..steps {
        integrator.step(&mut world, h).context("warm-up")?;
    }
    Ok(world)
}

/// Heap bytes per stone of a world like `world` (rebuilt body by body, so the figure is the
/// world's own), after its first detection, and the peaks three steps of each method add.
fn memory(world: &World, h_e: f64, h_p: f64, stones: usize) -> anyhow::Result<Memory> {
    let per = |bytes: usize| bytes as f64 / stones as f64;
    let base = alloc::live_bytes();
    let mut copy = World::new(
        world.materials().to_vec(),
        world.gravity(),
        DetectionSettings::default(),
    )?;
    copy.reserve_bodies(world.bodies().len());
    for (body, state) in world.bodies().iter().zip(world.states()) {
        let pose = Pose::new(state.position, state.angle);
        copy.add_body(BodyDef {
            shape: body.shape.transformed(&pose),
            material: body.material,
            kind: body.kind.clone(),
            velocity: state.velocity,
            angular_velocity: state.angular_velocity,
            applied_force: body.applied_force,
            exciter: body.exciter.as_deref().copied(),
        })?;
    }
    let bodies = alloc::live_bytes().saturating_sub(base);
    copy.detect_contacts();
    let detected = alloc::live_bytes();
    let detection = detected.saturating_sub(base + bodies);
    let mut peaks = [0usize; 2];
    let mut allocations = [0.0; 2];
    for (k, (method, h)) in [(Method::Explicit, h_e), (Method::Park(JacobianMode::Block), h_p)]
        .into_iter()
        .enumerate()
    {
        let mut world = copy.clone();
        let cloned = alloc::live_bytes();
        alloc::reset_peak();
        let mut integrator = integrator(method);
        for _ in 0..3 {
            integrator.step(&mut world, h)?;
        }
        peaks[k] = alloc::peak_bytes().saturating_sub(cloned);
        let before = alloc::allocations();
        for _ in 0..STEADY_STEPS {
            integrator.step(&mut world, h)?;
        }
        allocations[k] = (alloc::allocations() - before) as f64 / STEADY_STEPS as f64;
    }
    Ok(Memory {
        bodies: per(bodies),
        detection: per(detection),
        explicit: per(peaks[0]),
        park: per(peaks[1]),
        allocations_per_step: allocations,
    })
}

fn bench_size(
    n: usize,
    seed: u64,
    plan: &Plan,
    pools: &[(usize, rayon::ThreadPool)],
    with_peer: bool,
) -> anyhow::Result<SizeResult> {
    let clock = Instant::now();
    let bed = bed::build(&BedOptions::resting(n, seed ^ n as u64))?;
    let build_seconds = clock.elapsed().as_secs_f64();
    bench_bed(&bed, "deposit", build_seconds, plan, pools, with_peer)
}

/// Times one bed: explicit and Park-block at 1 and 2 threads, and Rapier if asked, interleaved
/// block by block.
fn bench_bed(
    bed: &Bed,
    kind: &'static str,
    build_seconds: f64,
    plan: &Plan,
    pools: &[(usize, rayon::ThreadPool)],
    with_peer: bool,
) -> anyhow::Result<SizeResult> {
    let n = bed.world.bodies().len() - bed::FIRST_STONE;
    let (h_e, h_p) = (bed.auto_dt.explicit, bed.auto_dt.park);
    let park = Method::Park(JacobianMode::Block);
    let single = &pools[0].1;
    let (explicit_world, park_world) = single.install(|| -> anyhow::Result<_> {
        // A few steps: Park's trapezoidal start-up is over after two.
        Ok((
            warmed(&bed.world, Method::Explicit, h_e, 4)?,
            warmed(&bed.world, park, h_p, 4)?,
        ))
    })?;
    let memory = single.install(|| memory(&bed.world, h_e, h_p, n))?;
    let contacts_start = explicit_world.elements().len();
    // Calibrate the step count on the slowest run.
    let calibration = single.install(|| -> anyhow::Result<f64> {
        let mut world = park_world.clone();
        let mut integrator = integrator(park);
        let clock = sys::CpuClock::start();
        for _ in 0..3 {
            integrator.step(&mut world, h_p)?;
        }
        Ok(clock.seconds() / 3.0)
    })?;
    // Every bed takes the same steps from the same start, repeated in rounds for the budget, so
    // that all sizes are measured over the same stretch of their (slightly evolving) state.
    let steps = plan.round_steps;
    let round_cost = 2.0 * steps as f64 * (calibration * 1.2 + 0.3 * calibration);
    let rounds = ((plan.budget * 4.0 / round_cost).floor() as usize).clamp(1, plan.max_rounds);
    let block = (steps / 4).max(1);
    let make_runs = || -> anyhow::Result<Vec<Run>> {
        let explicit = || Stepper::Integrator(Box::new(integrator(Method::Explicit)));
        let mut runs = vec![
            Run::new(EXPLICIT, 1, h_e, explicit_world.clone(), explicit()),
            Run::new(
                PARK_BLOCK,
                1,
                h_p,
                park_world.clone(),
                Stepper::Integrator(Box::new(integrator(park))),
            ),
            Run::new(EXPLICIT, 2, h_e, explicit_world.clone(), explicit()),
            Run::new(
                PARK_BLOCK,
                2,
                h_p,
                park_world.clone(),
                Stepper::Integrator(Box::new(integrator(park))),
            ),
        ];
        if with_peer {
            let peer = Peer::of(bed, RAPIER_DT, bed.mean_size, None)?;
            runs.push(Run::new(
                RAPIER,
                1,
                RAPIER_DT,
                explicit_world.clone(),
                Stepper::Rapier(Box::new(peer)),
            ));
        }
        Ok(runs)
    };
    eprintln!(
        "bench:   {n} stones ({kind}), {contacts_start} contacts, {rounds} rounds of {steps} steps per run (park-block {:.1} ms/step)",
        calibration * 1e3
    );
    let mut runs = make_runs()?;
    interleave(&mut runs, pools, steps, block)?;
    for _ in 1..rounds {
        let mut again = make_runs()?;
        interleave(&mut again, pools, steps, block)?;
        for (run, repeat) in runs.iter_mut().zip(again) {
            run.absorb(repeat);
        }
    }
    let listed_pairs = runs[0].world.neighbour_stats().pairs;
    Ok(SizeResult {
        stones: n,
        kind,
        build_seconds,
        contacts: (contacts_start, runs[0].world.elements().len()),
        listed_pairs,
        h_explicit: h_e,
        h_park: h_p,
        memory,
        runs: runs.iter().map(RunSummary::of).collect(),
        explicit_profile: runs[0].profile,
        explicit_profile_two_threads: runs[2].profile,
        park_profile: runs[1].profile,
    })
}

/// The settled, vibrated 1000-stone bed: wall time per simulated second of each engine, and the
/// step sweep of the claim.
fn bench_vibrated(
    seed: u64,
    plan: &Plan,
    pools: &[(usize, rayon::ThreadPool)],
) -> anyhow::Result<(SizeResult, VibratedResult, ClaimResult)> {
    let single = &pools[0].1;
    let n = 1000;
    let options = BedOptions {
        stones: n,
        seed,
        aspect: 3.0,
        vibration: None,
    };
    let clock = Instant::now();
    let mut resting = bed::build(&options)?;
    let settle_time = single.install(|| bed::settle(&mut resting, 0.01, 1.0))?;
    let settled = bench_bed(
        &resting,
        "settled",
        clock.elapsed().as_secs_f64(),
        plan,
        pools,
        true,
    )?;
    let vibration = bed::paper_vibration();
    let bed = bed::rebox(&resting, Some(vibration))?;
    let omega = bed.auto_dt.omega;
    let start_height = peer::mean_height(&bed.world);
    // (label, method, h) of ballast; Rapier added separately.
    let configs: Vec<(String, Option<Method>, f64)> = vec![
        (
            "ballast explicit, dt auto".to_string(),
            Some(Method::Explicit),
            bed.auto_dt.explicit,
        ),
        (
            "ballast explicit, dt = 0.5 h_crit".to_string(),
            Some(Method::Explicit),
            0.5 * bed.auto_dt.critical,
        ),
        (
            "ballast explicit, dt = 0.9 h_crit".to_string(),
            Some(Method::Explicit),
            0.9 * bed.auto_dt.critical,
        ),
        (
            "ballast park-block, dt auto".to_string(),
            Some(Method::Park(JacobianMode::Block)),
            bed.auto_dt.park,
        ),
        (
            "ballast park-block, h omega = 2".to_string(),
            Some(Method::Park(JacobianMode::Block)),
            2.0 / omega,
        ),
        ("Rapier, dt = 1/900 s".to_string(), None, RAPIER_DT),
    ];
    let mut runs: Vec<Run> = Vec::new();
    for (label, method, h) in &configs {
        let stepper = match method {
            Some(m) => Stepper::Integrator(Box::new(integrator(*m))),
            None => Stepper::Rapier(Box::new(Peer::of(&bed, *h, bed.mean_size, Some(vibration))?)),
        };
        runs.push(Run::new(label.clone(), 1, *h, bed.world.clone(), stepper));
    }
    // Interleave by chunks of simulated time, so each engine sees the same machine load.
    let chunks = 10;
    let chunk = plan.vibrated_time / chunks as f64;
    let mut wall = vec![0.0; runs.len()];
    let mut cpu = vec![0.0; runs.len()];
    for _ in 0..chunks {
        for (k, run) in runs.iter_mut().enumerate() {
            let steps = (chunk / run.h).round().max(1.0) as usize;
            single.install(|| -> anyhow::Result<()> {
                let watch = sys::Stopwatch::start();
                run.block(steps)?;
                wall[k] += watch.wall();
                cpu[k] += watch.cpu();
                Ok(())
            })?;
        }
    }
    let simulated: Vec<f64> = runs.iter().map(|r| r.counts.steps as f64 * r.h).collect();
    let rows = runs
        .iter()
        .enumerate()
        .map(|(k, run)| {
            let (ke, rise) = match &run.stepper {
                Stepper::Rapier(p) => (p.kinetic_energy(), p.mean_height() - start_height),
                _ => (
                    run.world.kinetic_energy(),
                    peer::mean_height(&run.world) - start_height,
                ),
            };
            VibratedRow {
                label: run.label.clone(),
                dt: run.h,
                wall_per_second: wall[k] / simulated[k],
                cpu_per_second: cpu[k] / simulated[k],
                steps: run.counts.steps,
                kinetic_energy: ke,
                rise,
                iterations: run.counts.newton as f64 / run.counts.steps.max(1) as f64,
            }
        })
        .collect();
    let vibrated = VibratedResult {
        stones: n,
        settle_time,
        simulated: plan.vibrated_time,
        rows,
    };

    // The claim: Park-none against Park-block over a fixed interval of the vibration, from the
    // settled bed, at steps h omega = plan.claim_steps; no retries, so a failure is a failure.
    eprintln!("bench: Park-none against Park-block");
    let mut claim_rows = Vec::new();
    for (mode, name) in [
        (JacobianMode::None, "park-none"),
        (JacobianMode::Block, "park-block"),
    ] {
        for &h_omega in &plan.claim_steps {
            let h = h_omega / omega;
            let steps = (plan.claim_time / h).round().max(1.0) as usize;
            let mut world = bed.world.clone();
            // With the CLI's retries, counted: a step that needed halving did not converge at h.
            let mut integrator = integrator(Method::Park(mode));
            let outcome = single.install(|| -> Result<ClaimOutcome, String> {
                let clock = sys::CpuClock::start();
                let (mut iterations, mut worst, mut retries) = (0usize, 0usize, 0usize);
                for _ in 0..steps {
                    let report = integrator.step(&mut world, h).map_err(|e| e.to_string())?;
                    iterations += report.newton_iterations;
                    worst = worst.max(report.newton_iterations);
                    retries += report.retries;
                }
                Ok(ClaimOutcome {
                    wall: clock.seconds(),
                    steps,
                    iterations: iterations as f64 / steps as f64,
                    max_iterations: worst,
                    retries,
                })
            });
            claim_rows.push(ClaimRow {
                mode: name,
                h_omega,
                h,
                outcome,
            });
        }
    }
    Ok((
        settled,
        vibrated,
        ClaimResult {
            interval: plan.claim_time,
            omega,
            rows: claim_rows,
        },
    ))
}

/// CPU ns per body-step against the bed size, one curve per engine (1 thread, deposited beds).
fn scaling_chart(results: &Results, path: &std::path::Path) -> anyhow::Result<()> {
    let mut spec = ChartSpec::new(
        "Cost per body-step on resting beds (1 thread)",
        "stones",
        "CPU ns per body-step",
    );
    spec.log_x = true;
    spec.log_y = true;
    spec.legend_at = LegendCorner::LowerRight;
    for label in [EXPLICIT, PARK_BLOCK, RAPIER] {
        let points: Vec<(f64, f64)> = results
            .scaling
            .iter()
            .filter(|s| s.kind == "deposit")
            .filter_map(|s| Some((s.stones as f64, s.run(label, 1)?.cpu * 1e9 / s.stones as f64)))
            .collect();
        if !points.is_empty() {
            spec.series.push(Series {
                name: if label == RAPIER {
                    "Rapier (dt 1/900 s)".into()
                } else {
                    label.to_string()
                },
                points,
                style: SeriesStyle::LineAndMarkers,
                color: None,
            });
        }
    }
    line_chart(path, &spec).with_context(|| format!("chart {}", path.display()))
}

/// The explicit step's stages per body-step against the bed size.
fn scaling_stage_chart(results: &Results, path: &std::path::Path) -> anyhow::Result<()> {
    let mut spec = ChartSpec::new(
        "Explicit step by stage (1 thread)",
        "stones",
        "wall ns per body-step",
    );
    spec.log_x = true;
    spec.legend_at = LegendCorner::UpperLeft;
    let deposits: Vec<&SizeResult> = results.scaling.iter().filter(|s| s.kind == "deposit").collect();
    let stages = [
        Stage::NeighbourList,
        Stage::NearLevel,
        Stage::Elements,
        Stage::Forces,
        Stage::Update,
        Stage::Accept,
    ];
    for stage in stages {
        spec.series.push(Series {
            name: stage.name().into(),
            points: deposits
                .iter()
                .map(|s| {
                    let ns = per_step(&s.explicit_profile, stage) * 1e9 / s.stones as f64;
                    (s.stones as f64, ns)
                })
                .collect(),
            style: SeriesStyle::LineAndMarkers,
            color: None,
        });
    }
    line_chart(path, &spec).with_context(|| format!("chart {}", path.display()))
}

/// The first clause of an error message.
fn short(e: &str) -> String {
    e.split(';').next().unwrap_or(e).chars().take(90).collect()
}

fn ms(seconds: f64) -> String {
    format!("{:.3}", seconds * 1e3)
}

/// `N` or `N (settled)`.
fn bed_label(s: &SizeResult) -> String {
    if s.kind == "deposit" {
        s.stones.to_string()
    } else {
        format!("{} ({})", s.stones, s.kind)
    }
}

fn scaling_tables(results: &Results, context: &str) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "{context}\n");
    let _ = writeln!(
        out,
        "**Per step.** Medians over blocks of steps. `CPU ns/body` is the on-CPU time of the stepping thread per stone and step (the figure that does not count waiting for a core on a loaded machine); `wall` is wall-clock. Speed-up = wall time on 1 thread / wall time on 2 threads, measured interleaved.\n"
    );
    let mut rows = Vec::new();
    for size in &results.scaling {
        for label in [EXPLICIT, PARK_BLOCK, RAPIER] {
            for threads in [1, 2] {
                let Some(r) = size.run(label, threads) else {
                    continue;
                };
                let speedup = size
                    .run(label, 1)
                    .filter(|_| threads == 2)
                    .map_or(String::new(), |one| format!("{:.2}x", one.seconds / r.seconds));
                let dt = match label {
                    RAPIER => RAPIER_DT,
                    EXPLICIT => size.h_explicit,
                    _ => size.h_park,
                };
                rows.push(vec![
                    bed_label(size),
                    label.to_string(),
                    threads.to_string(),
                    format!("{dt:.2e}"),
                    ms(r.seconds),
                    if threads == 1 {
                        format!("{:.0}", r.cpu * 1e9 / size.stones as f64)
                    } else {
                        "-".into()
                    },
                    format!("{:.0}", r.seconds * 1e9 / size.stones as f64),
                    if label == PARK_BLOCK {
                        format!("{:.2}", r.newton)
                    } else {
                        "-".into()
                    },
                    speedup,
                    r.steps.to_string(),
                    r.retries.to_string(),
                ]);
            }
        }
    }
    out.push_str(&table(
        &[
            "stones",
            "method",
            "threads",
            "dt (s)",
            "wall ms/step",
            "CPU ns/body",
            "wall ns/body",
            "Newton it./step",
            "speed-up",
            "steps",
            "retried steps",
        ],
        &rows,
    ));
    let _ = writeln!(
        out,
        "\n**Threads.** Measured speed-ups (wall time on 1 thread / on 2 threads), and per stage of the explicit step from the library's step profile (wall time per step on 1 thread over that on 2 threads). A stage at 1.0x runs serially:\n"
    );
    let rows: Vec<Vec<String>> = results
        .scaling
        .iter()
        .filter_map(|s| {
            let e = s.run(EXPLICIT, 1)?.seconds / s.run(EXPLICIT, 2)?.seconds;
            let p = s.run(PARK_BLOCK, 1)?.seconds / s.run(PARK_BLOCK, 2)?.seconds;
            let (one, two) = (&s.explicit_profile, &s.explicit_profile_two_threads);
            let ratio = |stage| {
                let (a, b) = (per_step(one, stage), per_step(two, stage));
                format!("{:.2}x", a / b.max(f64::MIN_POSITIVE))
            };
            Some(vec![
                bed_label(s),
                format!("{e:.2}x"),
                format!("{p:.2}x"),
                ratio(Stage::NeighbourList),
                ratio(Stage::NearLevel),
                ratio(Stage::Forces),
                ratio(Stage::Update),
                ratio(Stage::Elements),
            ])
        })
        .collect();
    out.push_str(&table(
        &[
            "stones",
            "explicit 2 threads",
            "park-block 2 threads",
            "neighbour list",
            "near level",
            "forces",
            "update",
            "elements",
        ],
        &rows,
    ));
    let _ = writeln!(
        out,
        "\n**Beds and memory.** Contacts per stone at the start and the end of the timed steps; heap bytes per stone counted by the allocator: the bodies, what the first contact detection adds, and the peak three steps of each method add on top; allocations per step (calls to the allocator, every thread) over the ten steps after those three: 0 means a step that allocates nothing once warmed up.\n"
    );
    let rows: Vec<Vec<String>> = results
        .scaling
        .iter()
        .map(|s| {
            let m = &s.memory;
            vec![
                bed_label(s),
                format!("{:.1}", s.build_seconds),
                format!(
                    "{:.2} -> {:.2}",
                    s.contacts.0 as f64 / s.stones as f64,
                    s.contacts.1 as f64 / s.stones as f64
                ),
                format!("{:.2}", s.listed_pairs as f64 / s.stones as f64),
                format!("{:.0}", m.bodies),
                format!("{:.0}", m.detection),
                format!("{:.0}", m.explicit),
                format!("{:.0}", m.park),
                format!("{:.0}", m.total(false)),
                format!("{:.0}", m.total(true)),
                format!("{:.1}", m.allocations_per_step[0]),
                format!("{:.1}", m.allocations_per_step[1]),
            ]
        })
        .collect();
    out.push_str(&table(
        &[
            "stones",
            "build (s)",
            "contacts/stone",
            "listed pairs/stone",
            "B bodies",
            "B detection",
            "B explicit steps",
            "B park-block steps",
            "B/stone explicit",
            "B/stone park-block",
            "allocations/step explicit",
            "allocations/step park-block",
        ],
        &rows,
    ));
    let _ = writeln!(
        out,
        "\n**Explicit step by stage** (1 thread, wall ns per body-step, from the library's step profile, `Integrator::profile`):\n"
    );
    let stage_columns = |profile: &StepProfile, stones: usize| -> Vec<String> {
        let per = |x: f64| format!("{:.0}", x * 1e9 / stones as f64);
        let mut row: Vec<String> = Stage::ALL
            .iter()
            .map(|&stage| per(per_step(profile, stage)))
            .collect();
        row.push(per(profile.total().as_secs_f64() / profile.steps.max(1) as f64));
        row
    };
    let mut stage_headers = vec!["stones", "list rebuilds per 100 steps"];
    stage_headers.extend(Stage::ALL.iter().map(|stage| stage.name()));
    stage_headers.push("total");
    let rows: Vec<Vec<String>> = results
        .scaling
        .iter()
        .map(|s| {
            let p = &s.explicit_profile;
            let mut row = vec![
                bed_label(s),
                format!("{:.1}", 100.0 * p.list_rebuilds as f64 / p.steps.max(1) as f64),
            ];
            row.extend(stage_columns(p, s.stones));
            row
        })
        .collect();
    out.push_str(&table(&stage_headers, &rows));
    let _ = writeln!(
        out,
        "\n**Park-block step by stage** (1 thread, wall ns per body-step, from the library's step profile; the last columns are the force evaluations and Newton iterations per step, and one Newton iteration (an evaluation with the Jacobian blocks, their assembly, the solve and the update) over one plain force evaluation of the explicit run):\n"
    );
    let rows: Vec<Vec<String>> = results
        .scaling
        .iter()
        .map(|s| {
            let p = &s.park_profile;
            let mut row = vec![
                bed_label(s),
                format!("{:.1}", 100.0 * p.list_rebuilds as f64 / p.steps.max(1) as f64),
            ];
            row.extend(stage_columns(p, s.stones));
            let steps = p.steps.max(1) as f64;
            row.push(format!("{:.2}", p.force_evaluations as f64 / steps));
            row.push(format!("{:.2}", p.newton_iterations as f64 / steps));
            row.push(format!("{:.2}", iteration_ratio(s)));
            row
        })
        .collect();
    let mut park_headers = stage_headers.clone();
    park_headers.extend(["evaluations/step", "Newton it./step", "iteration / evaluation"]);
    out.push_str(&table(&park_headers, &rows));
    out
}

fn peer_tables(results: &Results) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "**Resting pile, body-steps per second** (1 thread, on-CPU time, the same bed, interleaved; Rapier at dt = 1/900 s with 4 substeps, ballast at its automatic steps):\n"
    );
    let mut rows = Vec::new();
    for s in &results.scaling {
        let Some(rapier) = s.run(RAPIER, 1) else { continue };
        let rate = |r: &RunSummary| s.stones as f64 / r.cpu;
        let e = s.run(EXPLICIT, 1).map(rate).unwrap_or(f64::NAN);
        let p = s.run(PARK_BLOCK, 1).map(rate).unwrap_or(f64::NAN);
        let q = rate(rapier);
        rows.push(vec![
            bed_label(s),
            format!("{e:.2e}"),
            format!("{p:.2e}"),
            format!("{q:.2e}"),
            format!("{:.1}x", e / q),
            format!("{:.1}x", p / q),
            format!("{:.1}", e * s.h_explicit / (q * RAPIER_DT) * 100.0),
        ]);
    }
    out.push_str(&table(
        &[
            "stones",
            "ballast explicit",
            "ballast park-block",
            "Rapier",
            "explicit / Rapier",
            "park-block / Rapier",
            "simulated time per CPU s, explicit / Rapier (%)",
        ],
        &rows,
    ));
    if let Some(v) = &results.vibrated {
        let _ = writeln!(
            out,
            "\n**Vibrated bed** ({} stones settled for {:.2} s, then the box vibrated vertically at 7 mm, 45 Hz with a 20 ms ramp, {:.2} s simulated, 1 thread, interleaved in ten chunks of simulated time):\n",
            v.stones, v.settle_time, v.simulated
        );
        let rows: Vec<Vec<String>> = v
            .rows
            .iter()
            .map(|r| {
                vec![
                    r.label.clone(),
                    format!("{:.2e}", r.dt),
                    r.steps.to_string(),
                    if r.label.contains("park") {
                        format!("{:.2}", r.iterations)
                    } else {
                        "-".into()
                    },
                    format!("{:.2}", r.wall_per_second),
                    format!("{:.2}", r.cpu_per_second),
                    format!("{:.2}", r.kinetic_energy),
                    format!("{:+.2}", r.rise * 1e3),
                ]
            })
            .collect();
        out.push_str(&table(
            &[
                "engine",
                "dt (s)",
                "steps",
                "Newton it./step",
                "wall s per simulated s",
                "CPU s per simulated s",
                "KE at end (J)",
                "mean stone rise (mm)",
            ],
            &rows,
        ));
    }
    out
}

fn claim_tables(results: &Results) -> String {
    let mut out = String::new();
    let Some(c) = &results.claim else { return out };
    let _ = writeln!(
        out,
        "**Park-none against Park-block** on the vibrated 1000-stone bed, {:.3} s of vibration from the settled bed, 1 thread, with the CLI's retries (a faulty step is redone as two halves, up to 3 levels; omega = {:.0} rad/s of the stiffest contact):\n",
        c.interval, c.omega
    );
    let rows: Vec<Vec<String>> = c
        .rows
        .iter()
        .map(|r| match &r.outcome {
            Ok(o) => vec![
                r.mode.to_string(),
                format!("{:.2}", r.h_omega),
                format!("{:.2e}", r.h),
                o.steps.to_string(),
                format!("{:.2}", o.iterations),
                o.max_iterations.to_string(),
                o.retries.to_string(),
                ms(o.wall / o.steps as f64),
                ms(o.wall / (o.steps as f64 * o.iterations.max(1e-9))),
                format!("{:.2}", o.wall),
            ],
            Err(e) => vec![
                r.mode.to_string(),
                format!("{:.2}", r.h_omega),
                format!("{:.2e}", r.h),
                "-".into(),
                "-".into(),
                "-".into(),
                "-".into(),
                "-".into(),
                "-".into(),
                format!("failed: {}", short(e)),
            ],
        })
        .collect();
    out.push_str(&table(
        &[
            "Jacobian",
            "h omega",
            "h (s)",
            "steps",
            "Newton it./step",
            "max it.",
            "retried steps",
            "CPU ms/step",
            "CPU ms/iteration",
            "CPU s for the interval",
        ],
        &rows,
    ));
    out
}

fn target_table(results: &Results) -> String {
    let mut rows = Vec::new();
    let verdict = |ok: bool| if ok { "met" } else { "missed" }.to_string();
    let deposits: Vec<&SizeResult> = results.scaling.iter().filter(|s| s.kind == "deposit").collect();
    let size = |n: usize| deposits.iter().copied().find(|s| s.stones == n);
    let cpu_per_body = |s: &SizeResult, label: &str| s.run(label, 1).map(|r| r.cpu / s.stones as f64);
    for (stones, goal) in [(16_000, 0.15), (1_000, 0.12)] {
        if let Some(us) = size(stones)
            .and_then(|s| cpu_per_body(s, EXPLICIT))
            .map(|x| x * 1e6)
        {
            rows.push(vec![
                format!("explicit step, {}k bed, 1 thread", stones / 1000),
                format!("<= {goal} us/body-step"),
                format!("{us:.3} us"),
                verdict(us <= goal),
            ]);
        }
    }
    // "3.6x (1000), 4.5x (4000)": a speed ratio per bed.
    let listed = |ratios: &[(String, f64)]| {
        ratios
            .iter()
            .map(|(n, r)| format!("{r:.1}x ({n})"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let lammps: Vec<(String, f64)> = results
        .lammps
        .iter()
        .flatten()
        .map(|&(n, r)| (n.to_string(), r))
        .collect();
    let lammps_name = "body-steps/s, explicit / LAMMPS body/rounded/polygon";
    let lammps_goal = ">= 10x at 1k, 4k, 16k";
    rows.push(if lammps.is_empty() {
        vec![
            lammps_name.into(),
            lammps_goal.into(),
            "the peer did not run (`--no-peer`, `--quick`, or no Python)".into(),
            "-".into(),
        ]
    } else {
        let worst = lammps.iter().map(|r| r.1).fold(f64::INFINITY, f64::min);
        vec![
            lammps_name.into(),
            lammps_goal.into(),
            listed(&lammps),
            verdict(worst >= 10.0 && lammps.len() >= 3),
        ]
    });
    let ratios: Vec<(String, f64)> = results
        .scaling
        .iter()
        .filter_map(|s| Some((bed_label(s), s.run(RAPIER, 1)?.cpu / s.run(EXPLICIT, 1)?.cpu)))
        .collect();
    if let Some(worst) = ratios.iter().map(|r| r.1).reduce(f64::min) {
        rows.push(vec![
            "body-steps/s, explicit / Rapier".into(),
            ">= 10x".into(),
            listed(&ratios),
            verdict(worst >= 10.0),
        ]);
    }
    if let Some(v) = &results.vibrated {
        let rapier = v.rows.iter().find(|r| r.label.starts_with("Rapier"));
        let best = v
            .rows
            .iter()
            .filter(|r| r.label.starts_with("ballast"))
            .min_by(|a, b| a.cpu_per_second.total_cmp(&b.cpu_per_second));
        if let (Some(rapier), Some(best)) = (rapier, best) {
            rows.push(vec![
                "vibrated 1k bed, CPU s per simulated s".into(),
                "<= Rapier at dt 1/900".into(),
                format!(
                    "{:.2} ({}) vs {:.2}",
                    best.cpu_per_second, best.label, rapier.cpu_per_second
                ),
                verdict(best.cpu_per_second <= rapier.cpu_per_second),
            ]);
        }
    }
    let iteration: Vec<(String, f64)> = results
        .scaling
        .iter()
        .map(|s| (bed_label(s), iteration_ratio(s)))
        .collect();
    if let Some(worst) = iteration.iter().map(|r| r.1).reduce(f64::max) {
        rows.push(vec![
            "Park-block Newton iteration / force evaluation".into(),
            "<= 1.2x".into(),
            iteration
                .iter()
                .map(|(n, r)| format!("{r:.1} ({n})"))
                .collect::<Vec<_>>()
                .join(", "),
            verdict(worst <= 1.2),
        ]);
    }
    rows.push(vec![
        "Park-block time to solution, vibrated bed, equal accuracy".into(),
        "<= 1/3 of explicit".into(),
        "see the work-precision section (`cargo xtask chart`)".into(),
        "-".into(),
    ]);
    if let (Some(small), Some(large)) = (size(1_000), size(64_000)) {
        for label in [EXPLICIT, PARK_BLOCK] {
            if let (Some(a), Some(b)) = (cpu_per_body(small, label), cpu_per_body(large, label)) {
                rows.push(vec![
                    format!("{label}: cost per body-step, 64k / 1k"),
                    "<= 1.3x".into(),
                    format!("{:.2}x", b / a),
                    verdict(b / a <= 1.3),
                ]);
            }
        }
    }
    let speedups: Vec<(String, f64, f64)> = deposits
        .iter()
        .filter_map(|s| {
            Some((
                bed_label(s),
                s.run(EXPLICIT, 1)?.seconds / s.run(EXPLICIT, 2)?.seconds,
                s.run(PARK_BLOCK, 1)?.seconds / s.run(PARK_BLOCK, 2)?.seconds,
            ))
        })
        .collect();
    // Met only if every bed of 16 000 stones or more reaches it with both methods (on the
    // small beds a step is too short for two threads to pay).
    let large: Vec<&(String, f64, f64)> = speedups
        .iter()
        .filter(|s| s.0.parse::<usize>().is_ok_and(|n| n >= 16_000))
        .collect();
    let all_large_meet = !large.is_empty() && large.iter().all(|s| s.1.min(s.2) >= 1.8);
    rows.push(vec![
        "speed-up on 2 threads (explicit / park-block), every bed >= 16k".into(),
        ">= 1.8x".into(),
        speedups
            .iter()
            .map(|(n, e, p)| format!("{e:.2}/{p:.2} ({n})"))
            .collect::<Vec<_>>()
            .join(", "),
        verdict(all_large_meet),
    ]);
    for (park, name) in [(false, "explicit"), (true, "park-block")] {
        let largest = deposits
            .iter()
            .map(|s| s.memory.total(park))
            .reduce(f64::max)
            .unwrap_or(0.0);
        rows.push(vec![
            format!("heap per stone (world + integrator), {name}"),
            "<= 2 KiB".into(),
            format!("{largest:.0} B (largest over the deposited beds)"),
            verdict(largest <= 2048.0),
        ]);
    }
    rows.push(vec![
        "the README's main job (1000 stones, 1 s at 7 mm, 45 Hz), wall".into(),
        "<= 20 s".into(),
        "not run by the bench: measured from `summary.json` (the section \"The near level reports keys only; a listed pair keeps its cell\")".into(),
        "-".into(),
    ]);
    let with_peer = results.lammps.as_ref().is_some_and(|r| !r.is_empty());
    rows.push(vec![
        "`cargo xtask bench` with the peer, wall".into(),
        "<= 10 min".into(),
        format!(
            "{:.0} s{}",
            results.seconds,
            if with_peer { "" } else { " (without the peer)" }
        ),
        if with_peer {
            verdict(results.seconds <= 600.0)
        } else {
            "-".into()
        },
    ]);
    table(&["target", "goal", "measured", "verdict"], &rows)
}
