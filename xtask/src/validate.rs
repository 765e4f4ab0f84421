//! `cargo xtask validate`: the dynamics of ballast against closed-form results.
//!
//! Seven cases (docs/validation.md gives the closed forms and the figures):
//!
//! 1. [`oscillator`]: a tall block on two frictionless, undamped contacts oscillates vertically
//!    at `omega = sqrt(2 k_n / m)`; Park's global error converges with order 2, and for
//!    `h omega` up to 1000 the solution stays bounded and decays (Newton converging).
//! 2. [`explicit_limit`]: the largest stable `h omega` of the explicit method on the same
//!    oscillator is 2 (undamped) and `2 (sqrt(1 + zeta^2) - zeta)` with the dashpot.
//! 3. [`restitution`]: a square dropped corner first (one contact, no lever arm) rebounds with
//!    the no-tension restitution of Schwager & Poschel and stays in contact for their duration.
//! 4. [`incline`]: a block slides down an incline at `g (sin beta - mu cos beta)` when
//!    `tan beta > mu` and sticks, within the spring displacement `m g sin beta / sum k_t`,
//!    otherwise.
//! 5. [`resting`]: a block at rest on a floor sinks by `m g / (n k_n)` and does not drift.
//! 6. [`energy_box`]: elastic, frictionless, undamped stones in a closed box conserve the total
//!    energy over at least 1000 contacts.
//! 7. [`stack_newton`]: the three Jacobian modes of Newton give the same motion of a stack of
//!    10 blocks, with different iteration counts.
//! 8. [`steel_drop`]: a stiff, overdamped steel block dropped flat onto a fixed floor rebounds
//!    no livelier than its contact law says, under either method at a fine step and under Park
//!    at its automatic step (three steps per contact).
//!
//! Each case returns [`Check`]s, each a reference, a measured value and a [`Tolerance`]; the
//! verdict is computed from the numbers. `--quick` shortens durations and sweeps but runs every
//! case (CI and `xtask/tests/validate.rs`).

use std::f64::consts::TAU;
use std::time::Instant;

use anyhow::bail;
use ballast_contact::NormalDamping;
use ballast_contact::material::{self, DASHPOT_CAP, contact_duration, damping_ratio_for_restitution};
use ballast_geom::Vec2;
use ballast_integrate::{
    DetectionSettings, Evaluation, Integrator, JacobianMode, Method, NewtonSettings, StepError, StepReport,
    World,
};

use crate::scenes::{self, ContactParams, G};

/// Options of `cargo xtask validate`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Shorter durations and sweeps (every case still runs); for CI, well under a minute.
    #[arg(long)]
    pub quick: bool,
    /// Run only the cases whose name contains this text.
    #[arg(long)]
    pub only: Option<String>,
}

/// How long the cases run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Short durations and sweeps.
    Quick,
    /// The full suite.
    Full,
}

impl Mode {
    fn pick<T>(self, quick: T, full: T) -> T {
        match self {
            Mode::Quick => quick,
            Mode::Full => full,
        }
    }
}

/// How a measured value is judged against its reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Tolerance {
    /// `|measured - reference| <= tol`.
    Absolute(f64),
    /// `|measured - reference| <= tol |reference|`.
    Relative(f64),
    /// `measured <= bound` (the reference is shown for context).
    AtMost(f64),
    /// `measured >= bound`.
    AtLeast(f64),
}

impl std::fmt::Display for Tolerance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Tolerance::Absolute(t) => write!(f, "± {}", short(*t)),
            Tolerance::Relative(t) => write!(f, "± {} %", short(100.0 * t)),
            Tolerance::AtMost(b) => write!(f, "≤ {}", short(*b)),
            Tolerance::AtLeast(b) => write!(f, "≥ {}", short(*b)),
        }
    }
}

/// One judged figure of a case.
#[derive(Debug, Clone, PartialEq)]
pub struct Check {
    /// What is measured, with the method and parameters.
    pub case: String,
    /// The closed-form (or required) value.
    pub reference: f64,
    /// The simulated value (NaN when the run failed).
    pub measured: f64,
    /// How they are compared.
    pub tolerance: Tolerance,
}

impl Check {
    fn new(case: impl Into<String>, reference: f64, measured: f64, tolerance: Tolerance) -> Self {
        Self {
            case: case.into(),
            reference,
            measured,
            tolerance,
        }
    }

    /// Whether the measured value is within the tolerance (never for a NaN).
    pub fn passes(&self) -> bool {
        let (m, r) = (self.measured, self.reference);
        if !m.is_finite() {
            return false;
        }
        match self.tolerance {
            Tolerance::Absolute(t) => (m - r).abs() <= t,
            Tolerance::Relative(t) => (m - r).abs() <= t * r.abs(),
            Tolerance::AtMost(b) => m <= b,
            Tolerance::AtLeast(b) => m >= b,
        }
    }
}

/// The checks of one case and lines of information (iteration counts, step sizes).
#[derive(Debug, Clone, Default)]
pub struct CaseReport {
    /// Judged figures.
    pub checks: Vec<Check>,
    /// Unjudged information.
    pub notes: Vec<String>,
}

impl CaseReport {
    fn check(&mut self, case: impl Into<String>, reference: f64, measured: f64, tol: Tolerance) {
        self.checks.push(Check::new(case, reference, measured, tol));
    }

    /// A run that ended in a step error: a failing check that names it.
    fn failed(&mut self, case: impl Into<String>, error: &StepError) {
        let case = case.into();
        self.notes.push(format!("{case}: {error}"));
        self.checks
            .push(Check::new(case, 0.0, f64::NAN, Tolerance::Absolute(0.0)));
    }

    /// Whether every check passes (and there is at least one).
    pub fn passes(&self) -> bool {
        !self.checks.is_empty() && self.checks.iter().all(Check::passes)
    }
}

/// A validation case.
#[derive(Debug, Clone, Copy)]
pub struct Case {
    /// Short name (for `--only`).
    pub name: &'static str,
    /// Runs it.
    pub run: fn(Mode) -> anyhow::Result<CaseReport>,
}

/// All cases, in the order of the table.
pub const CASES: [Case; 9] = [
    Case {
        name: "oscillator",
        run: oscillator,
    },
    Case {
        name: "explicit-limit",
        run: explicit_limit,
    },
    Case {
        name: "restitution",
        run: restitution,
    },
    Case {
        name: "incline",
        run: incline,
    },
    Case {
        name: "resting",
        run: resting,
    },
    Case {
        name: "energy-box",
        run: energy_box,
    },
    Case {
        name: "stack-newton",
        run: stack_newton,
    },
    Case {
        name: "steel-drop",
        run: steel_drop,
    },
    Case {
        name: "face-contact",
        run: face_contact,
    },
];

/// Runs `cargo xtask validate`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mode = if args.quick { Mode::Quick } else { Mode::Full };
    let started = Instant::now();
    let mut all = Vec::new();
    let mut notes = Vec::new();
    for case in CASES {
        if let Some(only) = &args.only
            && !case.name.contains(only.as_str())
        {
            continue;
        }
        let t = Instant::now();
        let report = (case.run)(mode)?;
        eprintln!(
            "{:<15} {} checks in {:.1} s",
            case.name,
            report.checks.len(),
            t.elapsed().as_secs_f64()
        );
        notes.extend(report.notes.iter().map(|n| format!("{}: {n}", case.name)));
        all.extend(report.checks);
    }
    print!("{}", table(&all));
    if !notes.is_empty() {
        println!();
        for note in &notes {
            println!("- {note}");
        }
    }
    let failed = all.iter().filter(|c| !c.passes()).count();
    println!(
        "\n{} checks, {} failed ({} mode, {:.1} s)",
        all.len(),
        failed,
        if args.quick { "quick" } else { "full" },
        started.elapsed().as_secs_f64()
    );
    if failed > 0 || all.is_empty() {
        bail!("{failed} validation check(s) failed");
    }
    Ok(())
}

/// The checks as a Markdown table.
pub fn table(checks: &[Check]) -> String {
    let rows: Vec<Vec<String>> = checks
        .iter()
        .map(|c| {
            vec![
                c.case.to_string(),
                short(c.reference),
                short(c.measured),
                c.tolerance.to_string(),
                if c.passes() { "yes" } else { "**NO**" }.to_string(),
            ]
        })
        .collect();
    crate::report::table(&["case", "reference", "measured", "tolerance", "pass"], &rows)
}

/// A number in 5 significant digits without trailing zeros, in exponent form when very small
/// or large.
fn short(x: f64) -> String {
    if x == 0.0 {
        "0".into()
    } else if !x.is_finite() {
        format!("{x}")
    } else if x.abs() < 1e-3 || x.abs() >= 1e5 {
        format!("{x:.3e}")
    } else {
        let digits = (4 - x.abs().log10().floor() as i32).max(0) as usize;
        let text = format!("{x:.digits$}");
        if text.contains('.') {
            text.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            text
        }
    }
}

const PARK_BLOCK: Method = Method::Park(JacobianMode::Block);
const PARK_FULL: Method = Method::Park(JacobianMode::Full);
const PARK_NONE: Method = Method::Park(JacobianMode::None);

fn integrator(method: Method) -> Integrator {
    Integrator::new(method, NewtonSettings::default())
}

/// Advances `steps` steps of `h`, calling `observe(world, step_number, report)` after each.
fn advance(
    world: &mut World,
    integrator: &mut Integrator,
    h: f64,
    steps: usize,
    mut observe: impl FnMut(&World, usize, &StepReport),
) -> Result<(), StepError> {
    for n in 1..=steps {
        let report = integrator.step(world, h)?;
        observe(world, n, &report);
    }
    Ok(())
}

/// Slope of the least-squares line through `(ln x, ln y)`.
fn log_log_slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let (mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0);
    for &(x, y) in points {
        let (lx, ly) = (x.ln(), y.ln());
        sx += lx;
        sy += ly;
        sxx += lx * lx;
        sxy += lx * ly;
    }
    (n * sxy - sx * sy) / (n * sxx - sx * sx)
}

/// Slope of the least-squares line through `points`.
fn linear_slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let (mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0);
    for &(x, y) in points {
        sx += x;
        sy += y;
        sxx += x * x;
        sxy += x * y;
    }
    (n * sxy - sx * sy) / (n * sxx - sx * sx)
}

// ---------------------------------------------------------------------------------------------
// 1. Free linear oscillator
// ---------------------------------------------------------------------------------------------

/// Contacts of the oscillator: `k_n = 1e6 N/m`, undamped, frictionless, `d = 1 cm`.
fn oscillator_contact() -> ContactParams {
    ContactParams::elastic(1e6, 0.01)
}

/// The 5 cm x 10 cm block of the oscillator (height > sqrt(2) width, so the rocking mode,
/// `omega_r^2 ~ 6 k_n w^2 / (m (w^2 + H^2))`, is softer than the vertical one), starting at rest
/// `amplitude_factor` static penetrations deeper than equilibrium.
fn oscillator_block(amplitude_factor: f64) -> anyhow::Result<scenes::BlockOnFloor> {
    let contact = oscillator_contact();
    let probe = scenes::block_on_floor(&contact, Vec2::new(0.0, -G), 0.05, 0.1, 0.0)?;
    let depth = probe.static_depth * (1.0 + amplitude_factor);
    scenes::block_on_floor(&contact, Vec2::new(0.0, -G), 0.05, 0.1, depth)
}

/// Case 1: Park's order of convergence and its behaviour at large `h omega`.
///
/// The block starts at rest half a static penetration below equilibrium, so
/// `y(t) = y_eq - A cos(omega t)` exactly, `A = m g / (4 k_n)`, and it never lifts off. The
/// global error is the largest `|y_n - y(t_n)|` over two periods; its log-log slope against `h`
/// must be 2 ± 0.1. For `h omega` from 1 to 1000 (100 steps each) the step must converge, the
/// deviation from equilibrium must never exceed `A` and must decay.
pub fn oscillator(mode: Mode) -> anyhow::Result<CaseReport> {
    let mut report = CaseReport::default();
    let h_omegas: &[f64] = mode.pick(&[0.2, 0.1, 0.05], &[0.4, 0.2, 0.1, 0.05, 0.025]);
    for method in [PARK_BLOCK, PARK_FULL] {
        let mut errors = Vec::new();
        for &h_omega in h_omegas {
            let mut scene = oscillator_block(0.5)?;
            let amplitude = 0.5 * scene.static_depth;
            let omega = scene.omega;
            let h = h_omega / omega;
            let steps = (2.0 * TAU / h_omega).round() as usize;
            let mut integrator = integrator(method);
            let (block, y_eq) = (scene.block as usize, scene.equilibrium_y);
            let mut max_error: f64 = 0.0;
            let result = advance(&mut scene.world, &mut integrator, h, steps, |w, n, _| {
                let exact = y_eq - amplitude * (omega * n as f64 * h).cos();
                max_error = max_error.max((w.states()[block].position.y - exact).abs());
            });
            if let Err(e) = result {
                report.failed(format!("oscillator {method} h omega = {h_omega}"), &e);
                continue;
            }
            report.notes.push(format!(
                "{method}: h omega = {h_omega}: global error {:.3e} of the amplitude",
                max_error / amplitude
            ));
            errors.push((h, max_error));
        }
        if errors.len() == h_omegas.len() {
            report.check(
                format!(
                    "oscillator {method}: order of the global error, h omega {}..{}",
                    h_omegas[h_omegas.len() - 1],
                    h_omegas[0]
                ),
                2.0,
                log_log_slope(&errors),
                Tolerance::Absolute(0.1),
            );
        }
    }
    let large: &[f64] = mode.pick(&[10.0, 1000.0], &[1.0, 10.0, 100.0, 1000.0]);
    for method in [PARK_BLOCK, PARK_FULL] {
        for &h_omega in large {
            let mut scene = oscillator_block(0.5)?;
            let amplitude = 0.5 * scene.static_depth;
            let h = h_omega / scene.omega;
            let steps = 100;
            let mut integrator = integrator(method);
            let (block, y_eq) = (scene.block as usize, scene.equilibrium_y);
            let mut deviations = Vec::with_capacity(steps);
            let mut iterations = 0;
            let result = advance(&mut scene.world, &mut integrator, h, steps, |w, _, r| {
                let s = w.states()[block];
                deviations.push((s.position.y - y_eq).abs().max(s.position.x.abs()));
                iterations = iterations.max(r.newton_iterations);
            });
            let name = format!("oscillator {method} h omega = {h_omega}");
            if let Err(e) = result {
                report.failed(name, &e);
                continue;
            }
            let peak = deviations.iter().copied().fold(0.0, f64::max);
            let tail = deviations[3 * steps / 4..].iter().copied().fold(0.0, f64::max);
            report.check(
                format!("{name}: peak deviation / A"),
                1.0,
                peak / amplitude,
                Tolerance::AtMost(1.0 + 1e-9),
            );
            report.check(
                format!("{name}: deviation / A over the last 25 steps"),
                0.0,
                tail / amplitude,
                Tolerance::AtMost(0.5),
            );
            report.notes.push(format!(
                "{name}: at most {iterations} Newton iterations per step, final deviation {:.2e} A",
                deviations[steps - 1] / amplitude
            ));
        }
    }
    Ok(report)
}

// ---------------------------------------------------------------------------------------------
// 2. Explicit stability limit
// ---------------------------------------------------------------------------------------------

/// Whether the explicit method stays bounded on the oscillator at `h omega` with the vertical
/// mode's damping ratio `zeta` (each of the two dashpots `c = zeta sqrt(2 k_n m)`): the block
/// starts 1e-3 static penetrations off equilibrium and must stay within 100 times that (far from
/// lifting off) over 3000 steps.
fn explicit_bounded(h_omega: f64, zeta: f64) -> anyhow::Result<bool> {
    let amplitude_factor = 1e-3;
    let probe = oscillator_block(amplitude_factor)?;
    let mut contact = oscillator_contact();
    contact.normal_damping =
        NormalDamping::Coefficient(zeta * (2.0 * contact.normal_stiffness * probe.mass).sqrt());
    let depth = probe.static_depth * (1.0 + amplitude_factor);
    let mut scene = scenes::block_on_floor(&contact, Vec2::new(0.0, -G), 0.05, 0.1, depth)?;
    let bound = 100.0 * amplitude_factor * scene.static_depth;
    let h = h_omega / scene.omega;
    let mut integrator = integrator(Method::Explicit);
    let (block, y_eq) = (scene.block as usize, scene.equilibrium_y);
    for _ in 0..3000 {
        if integrator.step(&mut scene.world, h).is_err() {
            return Ok(false);
        }
        if (scene.world.states()[block].position.y - y_eq).abs() > bound {
            return Ok(false);
        }
    }
    Ok(true)
}

/// Case 2: bisection on `h omega` for the explicit method's stability limit, undamped (2) and
/// with the dashpot on the lagged velocity (`2 (sqrt(1 + zeta^2) - zeta)`).
pub fn explicit_limit(mode: Mode) -> anyhow::Result<CaseReport> {
    let mut report = CaseReport::default();
    let zetas: &[f64] = mode.pick(&[0.0, 0.2], &[0.0, 0.1, 0.2, 0.5]);
    for &zeta in zetas {
        let (mut lo, mut hi) = (0.5, 3.0);
        if !explicit_bounded(lo, zeta)? || explicit_bounded(hi, zeta)? {
            bail!("explicit limit: the bracket [{lo}, {hi}] does not bracket the limit");
        }
        while hi - lo > 1e-4 {
            let mid = 0.5 * (lo + hi);
            if explicit_bounded(mid, zeta)? {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let closed_form = 2.0 * ((1.0 + zeta * zeta).sqrt() - zeta);
        report.check(
            format!("explicit stability limit h omega, zeta = {zeta}"),
            closed_form,
            0.5 * (lo + hi),
            Tolerance::Relative(0.02),
        );
    }
    Ok(report)
}

// ---------------------------------------------------------------------------------------------
// 3. Restitution and contact duration
// ---------------------------------------------------------------------------------------------

/// What one corner-first impact gave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Impact {
    /// Coefficient of restitution: rebound speed over impact speed.
    pub restitution: f64,
    /// Contact duration times `omega0`.
    pub duration: f64,
    /// Most contact elements seen at once.
    pub elements: usize,
}

/// Impact speed of [`impact`], m/s.
pub const IMPACT_SPEED: f64 = 0.5;

/// Drops the 5 cm square corner first at [`IMPACT_SPEED`] onto the floor (`k_n = 1e6 N/m`,
/// mass 6.5 kg, `omega0 = 392 rad/s`) with `damping` (whose damping ratio is `zeta`), taking
/// `h = tau(zeta) / (omega0 steps_per_contact)`, and measures the rebound. The corner touches
/// the floor at `phase` (0..1) of the third step, so it is `(1 - phase) v0 h` deep when the
/// step ends and its contact element is created.
///
/// Start and end of the contact are interpolated linearly between steps: the start where the
/// corner's depth crosses zero, the end where the unclipped force `k_n delta + c_n delta'`
/// does (the no-tension criterion), both computed from the states. The rebound speed is read
/// 40 steps after separation (Park's velocity is a difference formula over past positions; its
/// transient after a kink decays like `0.32^n`).
pub fn impact(
    method: Method,
    damping: NormalDamping,
    zeta: f64,
    steps_per_contact: f64,
    phase: f64,
) -> anyhow::Result<Result<Impact, StepError>> {
    let speed = IMPACT_SPEED;
    let mut contact = oscillator_contact();
    contact.normal_damping = damping;
    contact.margin_fraction = DetectionSettings::for_method(method).margin_fraction;
    let probe = scenes::corner_drop(&contact, 0.05, 0.0, speed)?;
    let h = contact_duration(zeta, DASHPOT_CAP) / probe.omega0 / steps_per_contact;
    let mut scene = scenes::corner_drop(&contact, 0.05, (2.0 + phase) * speed * h, speed)?;
    fit_dashpots_as_the_cli_does(&mut scene.world, method, h);
    let k = contact.normal_stiffness;
    let mut c = match damping {
        NormalDamping::Coefficient(c) => c,
        NormalDamping::Restitution(_) => 2.0 * zeta * (k * scene.mass).sqrt(),
    };
    let (stone, r) = (scene.stone as usize, scene.half_diagonal);
    let mut integrator = integrator(method);
    // (time, depth, unclipped force) of the previous step.
    let mut previous = (0.0, r - scene.world.states()[stone].position.y, 0.0);
    let (mut start, mut end) = (None, None);
    let (mut elements, mut separated) = (0, 0);
    let max_steps = (4.0 * steps_per_contact) as usize + 100;
    for n in 1..=max_steps {
        if let Err(e) = integrator.step(&mut scene.world, h) {
            return Ok(Err(e));
        }
        elements = elements.max(scene.world.elements().len());
        if let Some(element) = scene.world.elements().as_slice().first() {
            // The dashpot the element has (fitted to the explicit step, `ballast run`'s).
            c = element.law.normal_damping;
        }
        let s = scene.world.states()[stone];
        let t = n as f64 * h;
        let depth = r - s.position.y;
        let force = k * depth - c * s.velocity.y;
        if start.is_none() && previous.1 <= 0.0 && depth > 0.0 {
            start = Some(previous.0 + h * (-previous.1) / (depth - previous.1));
        }
        if start.is_some() && end.is_none() && previous.2 > 0.0 && force <= 0.0 {
            end = Some(previous.0 + h * previous.2 / (previous.2 - force));
        }
        previous = (t, depth, if depth > 0.0 { force } else { 0.0 });
        if end.is_some() && depth < 0.0 && scene.world.elements().is_empty() {
            separated += 1;
            if separated == 40 {
                break;
            }
        }
    }
    let (Some(start), Some(end)) = (start, end) else {
        bail!("impact {method}: the contact did not start and end in {max_steps} steps");
    };
    Ok(Ok(Impact {
        restitution: scene.world.states()[stone].velocity.y / speed,
        duration: (end - start) * scene.omega0,
        elements,
    }))
}

/// The dashpots fitted to the step as `ballast run` fits them (`ballast_scene::build::
/// dashpot_step_for`): to `h` under the explicit method, to the continuous law under Park.
fn fit_dashpots_as_the_cli_does(world: &mut World, method: Method, h: f64) {
    world.fit_dashpots_to_step(ballast_scene::build::dashpot_step_for(method, h));
}

/// Crossing phases of [`impact`] tried for every damping: the figure reported is the worst.
pub const IMPACT_PHASES: [f64; 4] = [0.02, 0.27, 0.52, 0.77];

/// Steps per contact duration of the judged impacts, for both methods: the 50 the brief asks
/// for. Park meets it since its elements exist before they touch (the implicit cell margin,
/// `ballast_integrate::IMPLICIT_MARGIN_FRACTION`); without the margin its error was first order
/// in `h`, 0.023 at 50 (docs/validation.md).
pub const IMPACT_STEPS_PER_CONTACT: f64 = 50.0;

/// Steps per contact duration of case 3's explicit impacts at a large step, whose dashpots
/// are fitted to it (`ballast_contact::step_fitted_damping`).
pub const EXPLICIT_FITTED_STEPS_PER_CONTACT: f64 = 10.0;

/// One damping of case 3.
struct ImpactDamping {
    label: String,
    damping: NormalDamping,
    /// Its damping ratio for the square's mass.
    zeta: f64,
    /// The coefficient of restitution it must give: the no-tension value of `zeta`, or the
    /// requested one.
    e_ref: f64,
}

/// The dampings of case 3: damping ratios (dashpots from `c = 2 zeta sqrt(k_n m)`) and
/// requested restitutions.
fn impact_dampings(mode: Mode) -> anyhow::Result<Vec<ImpactDamping>> {
    let zetas: &[f64] = mode.pick(&[0.05, 0.3], &[0.05, 0.1, 0.2, 0.3, 0.5]);
    let targets: &[f64] = mode.pick(&[0.5], &[0.9, 0.7, 0.5, 0.3]);
    let k = oscillator_contact().normal_stiffness;
    let mass = scenes::corner_drop(&oscillator_contact(), 0.05, 0.0, 0.0)?.mass;
    let mut runs = Vec::new();
    for &zeta in zetas {
        runs.push(ImpactDamping {
            label: format!("zeta {zeta}"),
            damping: NormalDamping::Coefficient(2.0 * zeta * (k * mass).sqrt()),
            zeta,
            e_ref: material::restitution(zeta, DASHPOT_CAP),
        });
    }
    for &e in targets {
        runs.push(ImpactDamping {
            label: format!("Restitution({e})"),
            damping: NormalDamping::Restitution(e),
            zeta: damping_ratio_for_restitution(e, DASHPOT_CAP)?,
            e_ref: e,
        });
    }
    Ok(runs)
}

/// The impact of `damping` at every phase of [`IMPACT_PHASES`]: the restitution and duration
/// farthest from the references, and the most elements at once; `Err` on a step error.
pub fn worst_impact(
    method: Method,
    damping: NormalDamping,
    zeta: f64,
    e_ref: f64,
    steps_per_contact: f64,
) -> anyhow::Result<Result<Impact, StepError>> {
    let tau = contact_duration(zeta, DASHPOT_CAP);
    let mut worst: Option<Impact> = None;
    for phase in IMPACT_PHASES {
        let outcome = match impact(method, damping, zeta, steps_per_contact, phase)? {
            Ok(o) => o,
            Err(e) => return Ok(Err(e)),
        };
        worst = Some(match worst {
            None => outcome,
            Some(w) => Impact {
                restitution: if (outcome.restitution - e_ref).abs() > (w.restitution - e_ref).abs() {
                    outcome.restitution
                } else {
                    w.restitution
                },
                duration: if (outcome.duration - tau).abs() > (w.duration - tau).abs() {
                    outcome.duration
                } else {
                    w.duration
                },
                elements: w.elements.max(outcome.elements),
            },
        });
    }
    worst.ok_or_else(|| anyhow::anyhow!("no impact phases")).map(Ok)
}

/// A 10 cm x 5 cm block dropped flat (both bottom corners at once) at [`IMPACT_SPEED`] with
/// `NormalDamping::Restitution(e)`, frictionless, no gravity, `steps_per_contact` steps over the
/// expected duration: the rebound speed over the impact speed.
///
/// Each of the two contacts gets the dashpot `c = 2 zeta sqrt(k_n m)` for the body's whole mass
/// (`m_eff = m` against a fixed floor), so the pair acts as one spring `2 k_n` with dashpot
/// `2 c` on `m`: damping ratio `sqrt(2) zeta` and frequency `sqrt(2) omega0`. The rebound
/// follows the no-tension relation at `sqrt(2) zeta`, not the requested `e`.
pub fn flat_impact(method: Method, e: f64, steps_per_contact: f64) -> anyhow::Result<Result<f64, StepError>> {
    let mut contact = oscillator_contact();
    contact.normal_damping = NormalDamping::Restitution(e);
    contact.margin_fraction = DetectionSettings::for_method(method).margin_fraction;
    let zeta = std::f64::consts::SQRT_2 * damping_ratio_for_restitution(e, DASHPOT_CAP)?;
    let (w, hgt) = (0.1, 0.05);
    let mass = scenes::DENSITY * scenes::THICKNESS * w * hgt;
    let omega = (2.0 * contact.normal_stiffness / mass).sqrt();
    let h = contact_duration(zeta, DASHPOT_CAP) / omega / steps_per_contact;
    let mut world = scenes::empty_world(&contact, Vec2::ZERO)?;
    scenes::add_floor(&mut world, 2.0)?;
    let gap = 2.5 * IMPACT_SPEED * h;
    let shape = scenes::rectangle_at(Vec2::new(0.0, gap + 0.5 * hgt), w, hgt)?;
    let block = world.add_body(scenes::dynamic(shape, Vec2::new(0.0, -IMPACT_SPEED)))? as usize;
    fit_dashpots_as_the_cli_does(&mut world, method, h);
    let mut integrator = integrator(method);
    let (mut touched, mut separated) = (false, 0);
    for _ in 0..(4.0 * steps_per_contact) as usize + 100 {
        if let Err(err) = integrator.step(&mut world, h) {
            return Ok(Err(err));
        }
        touched |= !world.elements().is_empty();
        if touched && world.elements().is_empty() {
            separated += 1;
            if separated == 40 {
                break;
            }
        }
    }
    Ok(Ok(world.states()[block].velocity.y / IMPACT_SPEED))
}

/// Case 3: coefficient of restitution and contact duration of a single-vertex impact against
/// the no-tension closed form (Schwager & Poschel 2007), dashpots given by damping ratio and by
/// target restitution (the measured `e` must then equal the requested one). Every figure is
/// the worst over four phases of the first touch within a step.
pub fn restitution(mode: Mode) -> anyhow::Result<CaseReport> {
    let mut report = CaseReport::default();
    let runs = impact_dampings(mode)?;
    for method in [Method::Explicit, PARK_BLOCK] {
        let steps = IMPACT_STEPS_PER_CONTACT;
        for run in &runs {
            let name = format!("impact {method} {}, {steps} steps/contact", run.label);
            let (zeta, e_ref) = (run.zeta, run.e_ref);
            let outcome = match worst_impact(method, run.damping, zeta, e_ref, steps)? {
                Ok(o) => o,
                Err(e) => {
                    report.failed(name, &e);
                    continue;
                }
            };
            report.check(
                format!("{name}: e"),
                e_ref,
                outcome.restitution,
                Tolerance::Absolute(0.01),
            );
            report.check(
                format!("{name}: omega0 t_c"),
                contact_duration(zeta, DASHPOT_CAP),
                outcome.duration,
                Tolerance::Relative(0.02),
            );
            report.check(
                format!("{name}: elements at once"),
                1.0,
                outcome.elements as f64,
                Tolerance::AtMost(1.0),
            );
        }
    }
    // The explicit method at a fifth of the steps, its dashpots fitted to the step
    // (docs/dynamics.md, section 7): the requested restitution within 0.01 from 10 steps per
    // contact.
    for run in runs
        .iter()
        .filter(|run| matches!(run.damping, NormalDamping::Restitution(_)))
    {
        let steps = EXPLICIT_FITTED_STEPS_PER_CONTACT;
        let name = format!(
            "impact explicit {}, {steps} steps/contact, dashpot fitted to the step",
            run.label
        );
        match worst_impact(Method::Explicit, run.damping, run.zeta, run.e_ref, steps)? {
            Ok(outcome) => report.check(
                format!("{name}: e"),
                run.e_ref,
                outcome.restitution,
                Tolerance::Absolute(0.01),
            ),
            Err(e) => report.failed(name, &e),
        }
    }
    // Flat impact: two simultaneous contacts, each damped for the whole mass (docs/dynamics.md).
    for method in [Method::Explicit, PARK_BLOCK] {
        let steps = IMPACT_STEPS_PER_CONTACT;
        let e = 0.5;
        let name = format!("flat impact {method} Restitution({e}), two corners, {steps} steps/contact");
        match flat_impact(method, e, steps)? {
            Ok(measured) => {
                let zeta = damping_ratio_for_restitution(e, DASHPOT_CAP)?;
                report.check(
                    format!("{name}: e against e(sqrt(2) zeta)"),
                    material::restitution(std::f64::consts::SQRT_2 * zeta, DASHPOT_CAP),
                    measured,
                    Tolerance::Absolute(0.01),
                );
            }
            Err(err) => report.failed(name, &err),
        }
    }
    report.notes.push(format!(
        "5 cm square, {:.2} kg, k_n = 1e6 N/m, {IMPACT_SPEED} m/s, worst of touch phases {IMPACT_PHASES:?}",
        scenes::corner_drop(&oscillator_contact(), 0.05, 0.0, 0.0)?.mass
    ));
    Ok(report)
}

// ---------------------------------------------------------------------------------------------
// 4. Incline
// ---------------------------------------------------------------------------------------------

/// Contacts of the incline and resting cases: `k_n = 1e6`, `k_t = 5e5 N/m`, restitution 0.5,
/// friction `mu`, tangential dashpot critical for the pair (`c_t = sqrt(2 k_t m)` per contact).
fn frictional_contact(mu: f64, mass: f64) -> ContactParams {
    let k_t = 5e5;
    ContactParams {
        normal_stiffness: 1e6,
        normal_damping: NormalDamping::Restitution(0.5),
        friction: mu,
        tangential_stiffness: k_t,
        tangential_damping: (2.0 * k_t * mass).sqrt(),
        sensitivity_depth: 0.01,
        margin_fraction: 0.0,
    }
}

/// A 10 cm x 5 cm block (wide, so it does not tip) on a floor under gravity tilted by `beta`:
/// `g = G (sin beta, -cos beta)`, so "down the slope" is +x. Starts at rest at the static
/// normal penetration.
fn block_on_incline(beta: f64, mu: f64) -> anyhow::Result<(scenes::BlockOnFloor, ContactParams)> {
    let (w, hgt) = (0.1, 0.05);
    let mass = scenes::DENSITY * scenes::THICKNESS * w * hgt;
    let contact = frictional_contact(mu, mass);
    let gravity = G * Vec2::new(beta.sin(), -beta.cos());
    let depth = mass * G * beta.cos() / (2.0 * contact.normal_stiffness);
    Ok((scenes::block_on_floor(&contact, gravity, w, hgt, depth)?, contact))
}

/// Case 4: sliding acceleration and sticking displacement on an incline.
///
/// Sliding (`tan beta > mu`): the acceleration is the slope of the least-squares line through
/// `v_x(t)` over the last three quarters of the run. Sticking: the displacement is the mean
/// along-slope displacement of the two bottom corners (the vertices whose springs hold the
/// block; the centroid also moves by the small rocking `theta H / 2`), which must stay below
/// `m g sin beta / (2 k_t)`, settle to it, and not creep.
pub fn incline(mode: Mode) -> anyhow::Result<CaseReport> {
    let mut report = CaseReport::default();
    let h: f64 = 2e-4;
    let slide_time = mode.pick(1.0, 2.0);
    let stick_time = mode.pick(2.0, 10.0);
    let methods = [PARK_BLOCK, Method::Explicit];
    for method in methods {
        for (beta_deg, mu) in [(30.0_f64, 0.5), (20.0, 0.3)] {
            let beta = beta_deg.to_radians();
            let (mut scene, _) = block_on_incline(beta, mu)?;
            let block = scene.block as usize;
            let steps = (slide_time / h).round() as usize;
            let mut samples = Vec::new();
            let mut integrator = integrator(method);
            let result = advance(&mut scene.world, &mut integrator, h, steps, |w, n, _| {
                if n > steps / 4 {
                    samples.push((n as f64 * h, w.states()[block].velocity.x));
                }
            });
            let name = format!("incline {method} beta {beta_deg} deg, mu {mu}");
            if let Err(e) = result {
                report.failed(name, &e);
                continue;
            }
            report.check(
                format!("{name}: sliding acceleration (m/s^2)"),
                G * (beta.sin() - mu * beta.cos()),
                linear_slope(&samples),
                Tolerance::Relative(0.01),
            );
        }
        // mu = 0.8, not just above tan(beta) = 0.36: the friction moment unloads the uphill
        // corner (F_t / F_n = 0.47 there at rest), so with mu = 0.5 that corner slips during the
        // start transient (a real partial slip, which the closed form, assuming both corners
        // stick, does not have): measured 1.12 of m g sin(beta) / sum(k_t) with mu = 0.5.
        let (beta_deg, mu) = (20.0_f64, 0.8);
        let beta = beta_deg.to_radians();
        let (mut scene, contact) = block_on_incline(beta, mu)?;
        let block = scene.block as usize;
        let limit = scene.mass * G * beta.sin() / (2.0 * contact.tangential_stiffness);
        let mut corners = Vec::new();
        scene.world.world_vertices(block, &mut corners);
        let start: f64 = bottom_corner_mean_x(&corners);
        let steps = (stick_time / h).round() as usize;
        let (mut peak, mut at_half, mut last) = (f64::NEG_INFINITY, 0.0, 0.0);
        let mut integrator = integrator(method);
        let result = advance(&mut scene.world, &mut integrator, h, steps, |w, n, _| {
            w.world_vertices(block, &mut corners);
            let d = bottom_corner_mean_x(&corners) - start;
            peak = peak.max(d);
            if n == steps / 2 {
                at_half = d;
            }
            last = d;
        });
        let name = format!("incline {method} beta {beta_deg} deg, mu {mu}, {stick_time} s");
        if let Err(e) = result {
            report.failed(name, &e);
            continue;
        }
        report.check(
            format!("{name}: peak displacement / (m g sin beta / sum k_t)"),
            1.0,
            peak / limit,
            Tolerance::AtMost(1.0),
        );
        report.check(
            format!("{name}: final displacement / (m g sin beta / sum k_t)"),
            1.0,
            last / limit,
            Tolerance::Relative(0.01),
        );
        report.check(
            format!("{name}: creep over the second half / limit"),
            0.0,
            (last - at_half).abs() / limit,
            Tolerance::AtMost(1e-3),
        );
    }
    Ok(report)
}

/// Mean x of the two lowest corners.
fn bottom_corner_mean_x(corners: &[Vec2]) -> f64 {
    let mut sorted: Vec<Vec2> = corners.to_vec();
    sorted.sort_by(|a, b| a.y.total_cmp(&b.y));
    0.5 * (sorted[0].x + sorted[1].x)
}

// ---------------------------------------------------------------------------------------------
// 5. Resting block
// ---------------------------------------------------------------------------------------------

/// Case 5: a 10 cm x 5 cm block dropped onto a floor from half its static penetration settles at
/// `m g / (2 k_n)` per corner and stays there.
pub fn resting(mode: Mode) -> anyhow::Result<CaseReport> {
    let mut report = CaseReport::default();
    let duration = mode.pick(2.0, 10.0);
    let h: f64 = 2e-4;
    for method in [PARK_BLOCK, Method::Explicit] {
        let (w, hgt) = (0.1, 0.05);
        let mass = scenes::DENSITY * scenes::THICKNESS * w * hgt;
        let contact = frictional_contact(0.5, mass);
        let probe = scenes::block_on_floor(&contact, Vec2::new(0.0, -G), w, hgt, 0.0)?;
        let mut scene =
            scenes::block_on_floor(&contact, Vec2::new(0.0, -G), w, hgt, 0.5 * probe.static_depth)?;
        let static_depth = scene.static_depth;
        let block = scene.block;
        let steps = (duration / h).round() as usize;
        let window = (0.5 / h).round() as usize;
        let mut buffer = Vec::new();
        let (mut mid_sum, mut end_sum, mut worst) = (0.0, 0.0, 0.0_f64);
        let mut x_drift = 0.0_f64;
        let mut integrator = integrator(method);
        let result = advance(&mut scene.world, &mut integrator, h, steps, |w, n, _| {
            let depths = scenes::corner_depths(w, block, &mut buffer);
            let mean = if depths.is_empty() {
                0.0
            } else {
                depths.iter().sum::<f64>() / depths.len() as f64
            };
            if n > steps / 2 {
                worst = worst.max((mean - static_depth).abs());
            }
            if n > steps / 2 - window && n <= steps / 2 {
                mid_sum += mean;
            }
            if n > steps - window {
                end_sum += mean;
            }
            x_drift = x_drift.max(w.states()[block as usize].position.x.abs());
        });
        let name = format!("resting {method}, {duration} s");
        if let Err(e) = result {
            report.failed(name, &e);
            continue;
        }
        let (mid, end) = (mid_sum / window as f64, end_sum / window as f64);
        report.check(
            format!("{name}: penetration (m), mean of the last 0.5 s"),
            static_depth,
            end,
            Tolerance::Relative(0.01),
        );
        report.check(
            format!("{name}: drift of the mean penetration over the second half / static"),
            0.0,
            (end - mid).abs() / static_depth,
            Tolerance::AtMost(1e-3),
        );
        report.check(
            format!("{name}: largest deviation over the second half / static"),
            0.0,
            worst / static_depth,
            Tolerance::AtMost(0.01),
        );
        report.check(
            format!("{name}: largest horizontal drift / static"),
            0.0,
            x_drift / static_depth,
            Tolerance::AtMost(1e-3),
        );
    }
    Ok(report)
}

// ---------------------------------------------------------------------------------------------
// 6. Energy in a closed box
// ---------------------------------------------------------------------------------------------

/// Case 6: elastic, frictionless, undamped stones in a closed box under gravity: the total
/// energy (kinetic + potential above the floor + elastic in the contact springs) stays within
/// 0.5 % of its initial value while at least 1000 contact elements are created.
pub fn energy_box(mode: Mode) -> anyhow::Result<CaseReport> {
    let mut report = CaseReport::default();
    // Stiff enough that the fastest impacts (about 3 m/s after falling through the box) stay
    // well inside the depth of sensitivity: v sqrt(m_eff / k_n) ~ 1 mm < d = 5 mm.
    let contact = ContactParams::elastic(4e6, 0.005);
    // Park dissipates energy at contact events, roughly in proportion to h (-5 % over 3000
    // contacts at h omega = 0.02, -1.5 % at 0.005, -0.9 % at 0.0025; docs/validation.md), so it
    // is judged at a smaller step and over the 1000 contacts of the brief.
    let runs: Vec<(Method, f64, usize, bool)> = match mode {
        Mode::Quick => vec![
            (Method::Explicit, 0.02, 1000, true),
            (PARK_BLOCK, 0.0025, 1000, true),
        ],
        Mode::Full => vec![
            (Method::Explicit, 0.02, 3000, true),
            (PARK_BLOCK, 0.0025, 1000, true),
            (PARK_BLOCK, 0.02, 1000, false),
            (PARK_BLOCK, 0.005, 1000, false),
        ],
    };
    for (method, h_omega, contacts_wanted, judged) in runs {
        let mut scene = scenes::stones_in_box(&contact, Vec2::new(0.0, -G), 40, 0.6, 0.05, 1.5, 7)?;
        let omega = (contact.normal_stiffness / scene.smallest_effective_mass).sqrt();
        let h = h_omega / omega;
        let mut buffer = Evaluation::default();
        let e0 = scenes::mechanical_energy(&scene.world, h, &mut buffer);
        let mut integrator = integrator(method);
        let (mut created, mut worst, mut steps) = (0usize, 0.0_f64, 0usize);
        let max_steps = 5_000_000;
        let mut failure = None;
        while created < contacts_wanted && steps < max_steps {
            match integrator.step(&mut scene.world, h) {
                Ok(r) => created += r.changes.created,
                Err(e) => {
                    failure = Some(e);
                    break;
                }
            }
            steps += 1;
            if steps % 10 == 0 {
                let e = scenes::mechanical_energy(&scene.world, h, &mut buffer);
                worst = worst.max((e - e0).abs() / e0);
            }
        }
        let final_change = scenes::mechanical_energy(&scene.world, h, &mut buffer) / e0 - 1.0;
        let name = format!("energy box {method}, h omega = {h_omega}");
        if let Some(e) = failure {
            report.failed(name, &e);
            continue;
        }
        report.notes.push(format!(
            "{name}: 40 stones, {created} contacts created in {steps} steps of {h:.3e} s ({:.3} s), E0 = {e0:.3} J, largest |E - E0| / E0 = {worst:.2e}, final E / E0 - 1 = {final_change:+.2e}{}",
            steps as f64 * h,
            if judged { "" } else { " (not judged)" }
        ));
        if !judged {
            continue;
        }
        report.check(
            format!("{name}: contacts created"),
            contacts_wanted as f64,
            created as f64,
            Tolerance::AtLeast(contacts_wanted as f64),
        );
        report.check(
            format!("{name}: largest deviation of E from E0, / E0"),
            0.0,
            worst,
            Tolerance::AtMost(0.005),
        );
    }
    Ok(report)
}

// ---------------------------------------------------------------------------------------------
// 7. Newton modes on a stack
// ---------------------------------------------------------------------------------------------

/// The stack of case 7: 10 blocks of 10 cm (and 8 cm) x 5 cm, friction 0.5, restitution 0.5,
/// released half a static penetration high with the top block sliding sideways at 5 cm/s.
pub fn stack_scene() -> anyhow::Result<(scenes::Stack, ContactParams)> {
    let contact = ContactParams {
        normal_stiffness: 1e6,
        normal_damping: NormalDamping::Restitution(0.5),
        friction: 0.5,
        tangential_stiffness: 5e5,
        tangential_damping: 0.0,
        sensitivity_depth: 0.01,
        margin_fraction: 0.0,
    };
    Ok((scenes::stack(&contact, 10, 0.1, 0.05, 0.5, 0.05)?, contact))
}

/// Largest difference of the positions of two worlds with the same bodies, m (rotations times
/// the bounding radius).
fn position_difference(a: &World, b: &World) -> f64 {
    a.states()
        .iter()
        .zip(b.states())
        .zip(a.bodies())
        .map(|((x, y), body)| {
            (x.position - y.position)
                .abs()
                .max_element()
                .max((x.angle - y.angle).abs() * body.shape.bounding_radius())
        })
        .fold(0.0, f64::max)
}

/// Case 7: the stack integrated with Park and the three Jacobian modes at `h omega = 0.2`
/// (`omega = sqrt(k_n / m_eff)` of the lightest block pair): the positions must agree, because
/// Newton converges to the same root whatever the matrix; only the iteration counts differ.
///
/// Each converged step may differ from another mode's by about the increment tolerance, and the
/// stack's neutral modes (sticking offsets, rocking) keep such differences, so they accumulate
/// roughly like `steps x tolerance`. The agreement is therefore judged with a tight tolerance
/// (1e-12 m, residual 1e-6 m/s^2): at most 1e-8 m after the run. The default settings (1e-9 m)
/// give the iteration counts, and their differences are shown against `steps x 1e-9 m x 2`.
pub fn stack_newton(mode: Mode) -> anyhow::Result<CaseReport> {
    let mut report = CaseReport::default();
    let duration = mode.pick(0.1, 0.5);
    let (probe, contact) = stack_scene()?;
    let omega = (contact.normal_stiffness / probe.smallest_effective_mass).sqrt();
    // At h omega = 0.3 the mode without Jacobian already fails to converge on this stack
    // (docs/validation.md, stability); 0.2 is where all three complete.
    let h_omega = 0.2;
    let h = h_omega / omega;
    let steps = (duration / h).round() as usize;
    let tight = NewtonSettings {
        residual_tolerance: 1e-6,
        increment_tolerance: 1e-12,
        ..NewtonSettings::default()
    };
    for (settings, label) in [(NewtonSettings::default(), "default"), (tight, "tight")] {
        let mut finals: Vec<(Method, World)> = Vec::new();
        for method in [PARK_FULL, PARK_BLOCK, PARK_NONE] {
            let (mut scene, _) = stack_scene()?;
            let mut integrator = Integrator::new(method, settings);
            let (mut iterations, mut most) = (0usize, 0usize);
            let started = Instant::now();
            let result = advance(&mut scene.world, &mut integrator, h, steps, |_, _, r| {
                iterations += r.newton_iterations;
                most = most.max(r.newton_iterations);
            });
            if let Err(e) = result {
                report.failed(format!("stack {method} ({label} tolerances)"), &e);
                continue;
            }
            report.notes.push(format!(
                "{method}, {label} tolerances: {:.2} Newton iterations per step (at most {most}), {steps} steps of {h:.3e} s (h omega = {h_omega}), {:.2} s",
                iterations as f64 / steps as f64,
                started.elapsed().as_secs_f64()
            ));
            finals.push((method, scene.world));
        }
        let Some((_, reference)) = finals.first() else {
            continue;
        };
        let bound = match label {
            "tight" => 1e-8,
            _ => 1e-5,
        };
        for (method, world) in &finals[1..] {
            report.check(
                format!("stack of 10, {duration} s, {label} tolerances: largest position difference {method} vs park-full (m)"),
                0.0,
                position_difference(world, reference),
                Tolerance::AtMost(bound),
            );
        }
        if label == "default" {
            let top = reference.states().len() - 1;
            let s = reference.states()[top];
            report.notes.push(format!(
                "top block at x = {:.6} m, y = {:.6} m after {duration} s",
                s.position.x, s.position.y
            ));
        }
    }
    Ok(report)
}

// ---------------------------------------------------------------------------------------------
// 8. A stiff block dropped on a floor
// ---------------------------------------------------------------------------------------------

/// The steel block of case 8: 0.1 m x 0.05 m, 7850 kg/m^3 (39.25 kg per metre of thickness),
/// `k_n = 1e9 N/m` and a dashpot of `c_n = 2.8e5 N s/m` per contact, frictionless, `d = 2 mm`.
const STEEL_DENSITY: f64 = 7850.0;
const STEEL_STIFFNESS: f64 = 1e9;
const STEEL_DASHPOT: f64 = 2.8e5;
/// Heights of the drop (bottom face above the floor), m: 10 mm, and three more a fraction of a
/// step apart at Park's automatic step, so that the first touch falls at different phases of
/// a step; the figure judged is the worst.
const STEEL_DROP_HEIGHTS: [f64; 4] = [0.01, 0.01002, 0.01004, 0.01006];

/// Drops the steel block flat from `height` under gravity with step `h` and returns the
/// rebound speed over the impact speed, read once the block has left the floor.
fn steel_drop_restitution(method: Method, h: f64, height: f64) -> anyhow::Result<Result<f64, StepError>> {
    let contact = ContactParams {
        normal_damping: NormalDamping::Coefficient(STEEL_DASHPOT),
        margin_fraction: DetectionSettings::for_method(method).margin_fraction,
        ..ContactParams::elastic(STEEL_STIFFNESS, 0.002)
    };
    let mut material = contact.material();
    material.density = STEEL_DENSITY;
    let detection = DetectionSettings {
        margin_fraction: contact.margin_fraction,
        ..DetectionSettings::default()
    };
    let mut world = World::new(vec![material], Vec2::new(0.0, -G), detection)?;
    scenes::add_floor(&mut world, 1.0)?;
    let (w, hgt) = (0.1, 0.05);
    let shape = scenes::rectangle_at(Vec2::new(0.0, height + 0.5 * hgt), w, hgt)?;
    let block = world.add_body(scenes::dynamic(shape, Vec2::ZERO))? as usize;
    let impact_speed = (2.0 * G * height).sqrt();
    let mut integrator = integrator(method);
    let (mut touched, mut rebound) = (false, None);
    // Free fall (45 ms), contact (well under 1 ms) and 5 ms of flight after it.
    let steps = (0.06 / h) as usize;
    for _ in 0..steps {
        if let Err(err) = integrator.step(&mut world, h) {
            return Ok(Err(err));
        }
        let s = world.states()[block];
        let bottom = s.position.y - 0.5 * hgt;
        touched |= bottom < 0.0;
        // Left the floor: the largest upward speed over the flight's first steps (gravity slows
        // it by g h per step, negligible here).
        if touched && bottom > 0.0 {
            let up = s.velocity.y / impact_speed;
            rebound = Some(rebound.map_or(up, |r: f64| r.max(up)));
        }
        if touched && bottom > 1e-3 {
            break;
        }
    }
    Ok(Ok(rebound.unwrap_or(0.0)))
}

/// Case 8: the steel block of [`steel_drop_restitution`]. The two bottom corners act as one
/// spring `2 k_n` and dashpot `2 c_n` on the block: damping ratio `c_n / sqrt(2 k_n m) = 0.9994`,
/// whose no-tension restitution is the law's. A fine step (`h omega0 = 0.05`) must give it; at
/// Park's automatic step the block may come back deader (Park damps what it does not resolve),
/// never livelier than the law plus 0.02.
pub fn steel_drop(_mode: Mode) -> anyhow::Result<CaseReport> {
    let mut report = CaseReport::default();
    let mass = STEEL_DENSITY * scenes::THICKNESS * 0.1 * 0.05;
    let zeta = STEEL_DASHPOT / (2.0 * STEEL_STIFFNESS * mass).sqrt();
    let law_e = material::restitution(zeta, DASHPOT_CAP);
    let omega = (2.0 * STEEL_STIFFNESS / mass).sqrt();
    // `dt = "auto"` for Park: the product's rule on the stiffest contact (one corner on the
    // floor, the block's whole mass).
    let single = ballast_scene::scene::contact_frequency(
        &ballast_contact::ContactLaw {
            normal_stiffness: STEEL_STIFFNESS,
            normal_damping: STEEL_DASHPOT,
            ..Default::default()
        },
        mass,
        "steel block on the floor".into(),
    );
    let auto_park = ballast_scene::scene::auto_time_step_of(
        Some(&single),
        ballast_scene::scene::Integrator::Park,
        None,
        1.0,
    );
    let fine = 0.05 / omega;
    for (method, h, label) in [
        (Method::Explicit, fine, "fine step"),
        (PARK_BLOCK, fine, "fine step"),
        (PARK_BLOCK, auto_park, "dt auto"),
    ] {
        let name = format!(
            "steel drop {method}, {label} (h = {h:.2e} s, h omega0 = {:.2})",
            h * omega
        );
        let mut worst: Option<f64> = None;
        let mut failure = None;
        for height in STEEL_DROP_HEIGHTS {
            match steel_drop_restitution(method, h, height)? {
                Ok(e) => {
                    worst = Some(worst.map_or(e, |w: f64| {
                        if (e - law_e).abs() > (w - law_e).abs() {
                            e
                        } else {
                            w
                        }
                    }))
                }
                Err(err) => failure = Some(err),
            }
        }
        match (failure, worst) {
            (Some(err), _) => report.failed(name, &err),
            (None, Some(e)) if label == "fine step" => {
                report.check(format!("{name}: e"), law_e, e, Tolerance::Absolute(0.02));
            }
            (None, Some(e)) => report.check(
                format!("{name}: e"),
                law_e + 0.02,
                e,
                Tolerance::AtMost(law_e + 0.02),
            ),
            (None, None) => bail!("steel drop: no heights"),
        }
    }
    report.notes.push(format!(
        "0.1 x 0.05 m steel block, {mass:.2} kg, k_n = 1e9 N/m, c_n = 2.8e5 N s/m per corner, dropped {STEEL_DROP_HEIGHTS:?} m (worst reported): the law's e = {law_e:.4} (zeta of the pair {zeta:.4})"
    ));
    Ok(report)
}

/// Case 9: two equal 0.1 m boxes side by side on a floor at the same height, the left sliding
/// at 1 m/s into the right (docs/near-level.md, "Support rule"), explicit and Park-block at
/// the same fine step: the corners enter the struck box on the lines of its top and bottom
/// edges. The struck box takes the momentum (frictionless: the pair's is kept), they part with
/// the restitution of the four parallel elements of two aligned faces, `e(2 zeta)`, and the
/// overlap guard (`ballast_integrate::largest_overlap`) sees the pressed faces' overlap and
/// stays below its warning share.
pub fn face_contact(_mode: Mode) -> anyhow::Result<CaseReport> {
    let mut report = CaseReport::default();
    let e = 0.5;
    let params = ContactParams {
        normal_damping: NormalDamping::Restitution(e),
        ..ContactParams::elastic(1e8, 0.01)
    };
    let zeta = damping_ratio_for_restitution(e, DASHPOT_CAP)?;
    let parallel_e = material::restitution(2.0 * zeta, DASHPOT_CAP);
    let h: f64 = 1e-5;
    for method in [Method::Explicit, PARK_BLOCK] {
        let mut world = World::new(
            vec![params.material()],
            Vec2::new(0.0, -G),
            DetectionSettings::for_method(method),
        )?;
        world.add_body(scenes::fixed(scenes::rectangle_at(
            Vec2::new(0.5, -0.05),
            1.2,
            0.1,
        )?))?;
        let a = world.add_body(scenes::dynamic(
            scenes::rectangle_at(Vec2::new(0.35, 0.05), 0.1, 0.1)?,
            Vec2::new(1.0, 0.0),
        ))? as usize;
        let b = world.add_body(scenes::dynamic(
            scenes::rectangle_at(Vec2::new(0.5, 0.05), 0.1, 0.1)?,
            Vec2::ZERO,
        ))? as usize;
        let mut integrator = integrator(method);
        let mut largest = 0.0f64;
        let mut failure = None;
        for step in 0..(0.2 / h).round() as usize {
            if let Err(err) = integrator.step(&mut world, h) {
                failure = Some(err);
                break;
            }
            if step % 100 == 0 {
                largest = largest.max(ballast_integrate::largest_overlap(&world).map_or(0.0, |o| o.share));
            }
        }
        let name = format!("two boxes face to face, {method} (h = {h:.0e} s)");
        if let Some(err) = failure {
            report.failed(name, &err);
            continue;
        }
        let (va, vb) = (world.states()[a].velocity.x, world.states()[b].velocity.x);
        report.check(
            format!("{name}: momentum after / before"),
            1.0,
            va + vb,
            Tolerance::Absolute(1e-6),
        );
        report.check(
            format!("{name}: e against e(2 zeta)"),
            parallel_e,
            vb - va,
            Tolerance::Relative(0.02),
        );
        report.check(
            format!("{name}: largest overlap share"),
            0.0,
            largest,
            Tolerance::AtMost(ballast_integrate::OVERLAP_WARNING_SHARE),
        );
        // The pressed faces do overlap (by the contact's depth): a guard that saw nothing would
        // be blind, not reassuring.
        report.check(
            format!("{name}: the guard sees the pressed faces' overlap"),
            0.0,
            largest,
            Tolerance::AtLeast(1e-6),
        );
    }
    Ok(report)
}
