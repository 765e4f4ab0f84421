//! The same resting bed in LAMMPS's 2D polygon DEM (`pair_style body/rounded/polygon`), a
//! speed anchor beside Rapier: `cargo xtask bench-peer`, and a table appended to
//! `cargo xtask bench` unless `--no-peer`.
//!
//! LAMMPS comes from PyPI (`lammps`, which ships the BODY package, with `mpich` beside it) in a
//! venv of its own under the target folder, made with `python3 -m venv` on first use. A missing
//! `python3` or a failed install is a one-line skip, not a failure.
//!
//! The model, stone for stone (see `docs/performance.md`, "LAMMPS body/rounded/polygon peer",
//! for what differs in the contact models):
//!
//! * `atom_style body rounded/polygon`: every stone of [`bed::build`]'s resting bed, with its
//!   mass and moment of inertia, at its pose. A rounded polygon is its vertex polygon grown by a
//!   disc of the rounding radius, so the vertex polygon written is ballast's stone offset inward
//!   by that radius ([`inset`]): the faces are ballast's, the corners are rounded off.
//! * The box: the floor and side walls of ballast's box as chains of frozen rectangular bodies
//!   of type 2 (no `fix nve/body`, `neigh_modify exclude type 2 2`), about a stone long each, so
//!   that the neighbour cutoff stays that of the stones. `fix wall/body/polygon` is not used:
//!   its force changes sign once a vertex is deeper than the rounding radius and it crashed at
//!   4000 stones when this peer was first tried (issue 11).
//! * Contact: `pair_style body/rounded/polygon c_n c_t mu delta_ua cutoff` with
//!   `pair_coeff * * k_n 0`: ballast's `k_n`, no cohesion (`cutoff = 0`, `k_na = 0`), `mu = 0`
//!   (in the installed version `mu` adds `mu` times the elastic force along the normal, a
//!   stiffer normal spring, not friction), `c_n` from the restitution for two stones of the
//!   mean mass, `c_t = c_n` (the only tangential force LAMMPS has), `delta_ua` so large that
//!   the contact-length factor `j_a` stays 1 (it scales the whole normal force in the installed
//!   version).
//! * `fix nve/body` on the stones, `fix enforce2d`, `fix gravity`, the explicit method's
//!   automatic step of ballast, 1 MPI task and 1 OpenMP thread.
//! * Units `lj` with lengths in mm, masses in kg, times in s (so forces in mN and `k_n` in N/m
//!   keeps its number): the pair style's geometric tolerance is a hard-coded `1e-3` length
//!   units, a millimetre in SI units but a micrometre here.
//!
//! Both engines step the same bed, interleaved in chunks, ballast's explicit method on a rayon
//! pool of 1 thread. LAMMPS runs in a Python process driven through its standard input, so its
//! bed stays loaded between chunks; its on-CPU time is the process's CPU time around each `run`,
//! its breakdown (Pair, Neigh, Comm, Output, Modify, Other) comes from its log. Contacts per
//! stone in LAMMPS are counted from its final vertex positions (`compute body/local`) with its
//! rule: a vertex whose rounded disc reaches an edge or vertex of another body's rounded outline.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write as _};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

use anyhow::{Context, bail, ensure};
use ballast_geom::{Vec2, cross};
use ballast_integrate::{Integrator, Method, NewtonSettings};

use crate::perf::bed::{self, Bed, BedOptions};
use crate::perf::sys::{self, CpuClock};
use crate::report::{replace_section, table};

/// Rounding radius of every stone and wall body, m. The penetration LAMMPS's vertex-edge
/// contact can take is the sum of the two radii (past it the unsigned distance to the edge line
/// grows again and the force reverses), and the static overlap at the bottom of a 16k bed is
/// some 40 um on average, so 0.1 mm leaves a margin of about two. The corners it rounds off
/// (`r (1 / sin(theta / 2) - 1)`, 2-12 um at the interior angles of these stones) are longer
/// than the deposit's overlaps, so the LAMMPS bed first sinks onto them: see [`Args::settle`].
pub const ROUNDING_RADIUS: f64 = 5.0e-5;
/// LAMMPS length unit, m (module docs).
const LENGTH_UNIT: f64 = 1.0e-3;
/// Section of `docs/performance.md` holding the measured tables.
pub const SECTION: &str = "bench-lammps";
/// Sections of LAMMPS's timing breakdown, in its order.
const SECTIONS: [&str; 6] = ["Pair", "Neigh", "Comm", "Output", "Modify", "Other"];
/// Python driver of LAMMPS: loads the input, then runs what standard input asks.
const DRIVER: &str = r#"import sys, time
from lammps import lammps
script, log = sys.argv[1], sys.argv[2]
lmp = lammps(cmdargs=["-log", log, "-screen", "none", "-nocite"])
if not lmp.has_package("BODY"):
    print("error the installed LAMMPS has no BODY package", flush=True)
    sys.exit(3)
try:
    lmp.file(script)
except Exception as e:
    print("error " + " ".join(str(e).split()), flush=True)
    sys.exit(4)
print("ready " + str(lmp.version()), flush=True)
for line in sys.stdin:
    words = line.split(maxsplit=1)
    if not words:
        continue
    if words[0] == "quit":
        break
    cpu, wall = time.process_time(), time.perf_counter()
    try:
        lmp.command(words[1].strip())
    except Exception as e:
        print("error " + " ".join(str(e).split()), flush=True)
        sys.exit(4)
    print("done %.9f %.9f" % (time.process_time() - cpu, time.perf_counter() - wall), flush=True)
lmp.close()
"#;

/// Options of `cargo xtask bench-peer`.
#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// Bed sizes (stones).
    #[arg(long, value_delimiter = ',', default_value = "1000,4000,16000")]
    pub sizes: Vec<usize>,
    /// Seed of the beds (the bed of `n` stones uses `seed ^ n`, as `cargo xtask bench`).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Timed steps of each engine on each bed.
    #[arg(long, default_value_t = 200)]
    pub steps: usize,
    /// Chunks the steps are interleaved in.
    #[arg(long, default_value_t = 4)]
    pub chunks: usize,
    /// Simulated time each engine steps the deposit untimed first, s: in LAMMPS every contact
    /// of the deposit opens by the rounded-off corner (up to 12 um), the columns sink by the sum
    /// of these gaps (a few tenths of a millimetre at 16k stones) and close them again.
    #[arg(long, default_value_t = 0.015)]
    pub settle: f64,
    /// The venv holding LAMMPS (default: `lammps-venv` in the target folder).
    #[arg(long)]
    pub venv: Option<PathBuf>,
    /// Do not write docs/performance.md.
    #[arg(long)]
    pub no_write: bool,
    /// The Markdown file whose section `bench-lammps` is replaced.
    #[arg(long, default_value = "docs/performance.md")]
    pub doc: PathBuf,
}

impl Args {
    /// The defaults, with another seed.
    pub fn with_seed(seed: u64) -> Self {
        Self {
            sizes: vec![1_000, 4_000, 16_000],
            seed,
            steps: 200,
            chunks: 4,
            settle: 0.015,
            venv: None,
            no_write: true,
            doc: PathBuf::from("docs/performance.md"),
        }
    }
}

/// `cargo xtask bench-peer`: runs the comparison, prints the tables and writes them into the
/// doc. A missing Python or a failed install prints one line and succeeds.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Some(PeerOutcome { text, .. }) = measure(&args)? else {
        return Ok(());
    };
    println!("<!-- {SECTION} -->\n{text}");
    if !args.no_write {
        replace_section(&args.doc, SECTION, &text)?;
        eprintln!("bench-peer: wrote {}", args.doc.display());
    }
    Ok(())
}

/// What the comparison measured: its tables, and per bed (stones) LAMMPS's CPU time over
/// ballast's for the same body-steps.
pub struct PeerOutcome {
    /// The Markdown tables.
    pub text: String,
    /// `(stones, LAMMPS CPU / ballast CPU)` per bed.
    pub speed_ratios: Vec<(usize, f64)>,
}

/// The peer's tables for `cargo xtask bench`: measured with the defaults, printed, and written
/// into `doc` if given; returns the speed ratios for the targets table. Any failure is one line
/// on stderr, never an error of the bench.
pub fn append_to_bench(seed: u64, doc: Option<&Path>) -> Option<Vec<(usize, f64)>> {
    let args = Args::with_seed(seed);
    match measure(&args) {
        Ok(Some(outcome)) => {
            println!("<!-- {SECTION} -->\n{}", outcome.text);
            if let Some(doc) = doc
                && let Err(e) = replace_section(doc, SECTION, &outcome.text)
            {
                eprintln!("bench: LAMMPS peer: {e:#}");
            }
            Some(outcome.speed_ratios)
        }
        Ok(None) => None,
        Err(e) => {
            eprintln!("bench: LAMMPS peer failed: {e:#}");
            None
        }
    }
}

/// Everything measured on one bed.
#[derive(Debug, Clone, Default)]
struct SizeResult {
    stones: usize,
    /// Untimed steps before the timing.
    settle_steps: usize,
    steps: usize,
    step_seconds: f64,
    ballast_cpu: f64,
    lammps_cpu: f64,
    lammps_wall: f64,
    /// LAMMPS's breakdown: section -> seconds (average over tasks, summed over the runs).
    breakdown: BTreeMap<String, f64>,
    /// LAMMPS's loop time over the timed runs, s.
    lammps_loop: f64,
    neighbour_builds: usize,
    ballast_contacts: (usize, usize),
    lammps_contacts: usize,
    wall_bodies: usize,
}

/// Runs the comparison; `None` if LAMMPS is not available (the reason printed).
fn measure(args: &Args) -> anyhow::Result<Option<PeerOutcome>> {
    ensure!(
        args.chunks > 0 && args.steps >= args.chunks,
        "need at least one step per chunk"
    );
    let venv = args
        .venv
        .clone()
        .unwrap_or_else(|| target_dir().join("lammps-venv"));
    let python = match prepare_venv(&venv) {
        Ok(python) => python,
        Err(reason) => {
            eprintln!("bench-peer: skipped, LAMMPS unavailable: {reason}");
            return Ok(None);
        }
    };
    let work = target_dir().join("lammps-peer");
    std::fs::create_dir_all(&work).with_context(|| format!("creating {}", work.display()))?;
    let load_before = sys::load_average();
    let started = std::time::Instant::now();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let mut results = Vec::new();
    let mut version = String::new();
    for &n in &args.sizes {
        eprintln!("bench-peer: bed of {n} stones");
        let bed = bed::build(&BedOptions::resting(n, args.seed ^ n as u64))?;
        let (result, v) = pool.install(|| compare(&bed, &python, &venv, &work, args))?;
        version = v;
        eprintln!(
            "bench-peer:   ballast {:.3} us, LAMMPS {:.3} us per body-step",
            result.ballast_cpu * 1e6 / (n * result.steps) as f64,
            result.lammps_cpu * 1e6 / (n * result.steps) as f64
        );
        results.push(result);
    }
    let context = format!(
        "Produced by `cargo xtask bench-peer` (LAMMPS {version} from PyPI, 1 MPI task, 1 OpenMP thread; ballast explicit on a rayon pool of 1 thread) in {:.0} s; load average {} before, {} after (2 cores, shared).",
        started.elapsed().as_secs_f64(),
        load_before.map_or("?".into(), |l| format!("{l:.2}")),
        sys::load_average().map_or("?".into(), |l| format!("{l:.2}")),
    );
    Ok(Some(PeerOutcome {
        text: tables(&results, &context),
        speed_ratios: results
            .iter()
            .map(|r| (r.stones, r.lammps_cpu / r.ballast_cpu.max(f64::MIN_POSITIVE)))
            .collect(),
    }))
}

/// The target folder: `CARGO_TARGET_DIR`, else the workspace's `target`.
fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../target"))
}

/// The venv's Python with LAMMPS importable, creating the venv and installing `lammps` and
/// `mpich` where missing; the error is the one-line reason to skip.
fn prepare_venv(venv: &Path) -> Result<PathBuf, String> {
    let python = venv.join("bin").join("python");
    let importable = |python: &Path| {
        Command::new(python)
            .args(["-c", "import lammps"])
            .env("LD_LIBRARY_PATH", venv.join("lib"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    };
    if python.exists() && importable(&python) {
        return Ok(python);
    }
    if !python.exists() {
        let made = Command::new("python3")
            .args(["-m", "venv"])
            .arg(venv)
            .status()
            .map_err(|e| format!("no python3 on PATH ({e})"))?;
        if !made.success() {
            return Err(format!("`python3 -m venv {}` failed", venv.display()));
        }
    }
    eprintln!("bench-peer: installing lammps and mpich into {}", venv.display());
    let installed = Command::new(&python)
        .args(["-m", "pip", "install", "--quiet", "lammps", "mpich"])
        .status()
        .map_err(|e| format!("cannot run {} ({e})", python.display()))?;
    if !installed.success() || !importable(&python) {
        return Err("`pip install lammps mpich` failed or LAMMPS does not import".into());
    }
    Ok(python)
}

/// The polygon `vertices` (convex, counter-clockwise) with every edge moved inward by `r`: its
/// vertices are the intersections of the offset lines of adjacent edges. `None` if an edge
/// vanishes or turns around (`r` too large for the shape).
pub fn inset(vertices: &[Vec2], r: f64) -> Option<Vec<Vec2>> {
    let n = vertices.len();
    let normal = |i: usize| {
        let e = vertices[(i + 1) % n] - vertices[i];
        Vec2::new(e.y, -e.x) / e.length()
    };
    let out: Vec<Vec2> = (0..n)
        .map(|j| {
            let (a, b) = (normal((j + n - 1) % n), normal(j));
            let (ca, cb) = (a.dot(vertices[j]) - r, b.dot(vertices[j]) - r);
            let det = cross(a, b);
            Vec2::new(ca * b.y - cb * a.y, a.x * cb - b.x * ca) / det
        })
        .collect();
    let keeps_edges = (0..n).all(|i| {
        let (old, new) = (vertices[(i + 1) % n] - vertices[i], out[(i + 1) % n] - out[i]);
        new.dot(old) > 0.0 && cross(old, new).abs() <= 1e-9 * old.length_squared()
    });
    (keeps_edges && out.iter().all(|p| p.is_finite())).then_some(out)
}

/// The largest rounding radius up to [`ROUNDING_RADIUS`] that [`inset`] accepts for the shape,
/// and the inset vertices.
fn rounded(vertices: &[Vec2]) -> anyhow::Result<(f64, Vec<Vec2>)> {
    let mut r = ROUNDING_RADIUS;
    while r > 1e-3 * ROUNDING_RADIUS {
        if let Some(inner) = inset(vertices, r) {
            return Ok((r, inner));
        }
        r *= 0.5;
    }
    bail!("a stone has an edge too short for any rounding radius")
}

/// A body of the LAMMPS data file: type, mass (kg), moment of inertia (kg m^2), centre of mass
/// and vertices relative to it (m), rounding radius (m).
struct DataBody {
    kind: u8,
    mass: f64,
    inertia: f64,
    centre: Vec2,
    vertices: Vec<Vec2>,
    radius: f64,
}

/// The stones of `world` (their current poses), then the frozen wall slabs of the box.
fn data_bodies(bed: &Bed) -> anyhow::Result<Vec<DataBody>> {
    let world = &bed.world;
    let mut bodies = Vec::new();
    let mut sizes = 0.0;
    for i in bed::FIRST_STONE..world.bodies().len() {
        let body = &world.bodies()[i];
        let pose = world.pose(i);
        let (radius, inner) = rounded(body.shape.vertices())?;
        sizes += 2.0 * body.shape.bounding_radius();
        bodies.push(DataBody {
            kind: 1,
            mass: body.mass,
            inertia: body.inertia,
            centre: pose.position,
            vertices: inner.iter().map(|v| pose.transform_vector(*v)).collect(),
            radius,
        });
    }
    // Slabs about one stone long and half a stone thick: their enclosing radius stays below the
    // stones', so they do not widen the neighbour cutoff. Only their inner faces are touched.
    let stone_count = bodies.len().max(1);
    let length = sizes / stone_count as f64;
    let thickness = 0.5 * length;
    let (w, h) = (bed.width, bed.wall_height);
    let mut slab = |x0: f64, y0: f64, x1: f64, y1: f64| -> anyhow::Result<()> {
        let centre = Vec2::new(0.5 * (x0 + x1), 0.5 * (y0 + y1));
        let (hx, hy) = (0.5 * (x1 - x0), 0.5 * (y1 - y0));
        let corners = [
            Vec2::new(-hx, -hy),
            Vec2::new(hx, -hy),
            Vec2::new(hx, hy),
            Vec2::new(-hx, hy),
        ];
        let (radius, vertices) = rounded(&corners)?;
        let mass = bed::DENSITY * bed::THICKNESS * 4.0 * hx * hy;
        bodies.push(DataBody {
            kind: 2,
            mass,
            inertia: mass * (hx * hx + hy * hy) / 3.0,
            centre,
            vertices,
            radius,
        });
        Ok(())
    };
    let along = (w / length).ceil().max(1.0) as usize;
    for k in 0..along {
        let (x0, x1) = (w * k as f64 / along as f64, w * (k + 1) as f64 / along as f64);
        slab(x0, -thickness, x1, 0.0)?;
    }
    let up = ((h + thickness) / length).ceil().max(1.0) as usize;
    for k in 0..up {
        let y0 = -thickness + (h + thickness) * k as f64 / up as f64;
        let y1 = -thickness + (h + thickness) * (k + 1) as f64 / up as f64;
        slab(-thickness, y0, 0.0, y1)?;
        slab(w, y0, w + thickness, y1)?;
    }
    Ok(bodies)
}

/// The LAMMPS data file of `bodies` (module docs: lengths in mm), in a box with room around
/// the walls: `Atoms` lines `id type bodyflag mass x y z`, `Bodies` entries `id 1 M`, `N`,
/// `ixx iyy izz ixy ixz iyz`, `N` vertex lines, rounding diameter (LAMMPS's Howto body page).
fn data_file(bodies: &[DataBody], bed: &Bed) -> String {
    use std::fmt::Write as _;
    let mm = 1.0 / LENGTH_UNIT;
    let margin = 0.5;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "LAMMPS data file: ballast's resting bed of {} stones and its box (lengths mm, masses kg)\n",
        bodies.iter().filter(|b| b.kind == 1).count()
    );
    let _ = writeln!(
        out,
        "{} atoms\n{} bodies\n2 atom types\n",
        bodies.len(),
        bodies.len()
    );
    let t = bed::WALL_THICKNESS;
    let _ = writeln!(
        out,
        "{:.6} {:.6} xlo xhi",
        (-t - margin) * mm,
        (bed.width + t + margin) * mm
    );
    let _ = writeln!(
        out,
        "{:.6} {:.6} ylo yhi",
        (-t - margin) * mm,
        (bed.wall_height + 2.0 * margin) * mm
    );
    let _ = writeln!(out, "-0.5 0.5 zlo zhi\n\nAtoms\n");
    for (k, b) in bodies.iter().enumerate() {
        let _ = writeln!(
            out,
            "{} {} 1 {:.17e} {:.17e} {:.17e} 0",
            k + 1,
            b.kind,
            b.mass,
            b.centre.x * mm,
            b.centre.y * mm
        );
    }
    let _ = writeln!(out, "\nBodies\n");
    for (k, b) in bodies.iter().enumerate() {
        // A lamina: Ixx + Iyy = Izz; only Izz matters in 2D.
        let izz = b.inertia * mm * mm;
        let _ = writeln!(out, "{} 1 {}", k + 1, 6 + 3 * b.vertices.len() + 1);
        let _ = writeln!(out, "{}", b.vertices.len());
        let _ = writeln!(out, "{:.17e} {:.17e} {:.17e} 0 0 0", 0.5 * izz, 0.5 * izz, izz);
        for v in &b.vertices {
            let _ = writeln!(out, "{:.17e} {:.17e} 0", v.x * mm, v.y * mm);
        }
        let _ = writeln!(out, "{:.17e}", 2.0 * b.radius * mm);
    }
    out
}

/// Damping coefficient giving restitution `e` to a linear contact of stiffness `k` between
/// two bodies of mass `m` (effective mass `m / 2`): `c = 2 zeta sqrt(k m_eff)` with the textbook
/// `zeta = -ln e / sqrt(pi^2 + ln^2 e)`, the inverse of `e = exp(-zeta pi / sqrt(1 - zeta^2))`.
/// That relation holds for a contact that may pull, as LAMMPS's may (its dashpot force is not
/// clipped); ballast's elements use the no-tension relation instead.
fn damping(k: f64, m: f64, e: f64) -> f64 {
    let ln = e.ln();
    let zeta = -ln / (std::f64::consts::PI.powi(2) + ln * ln).sqrt();
    2.0 * zeta * (k * 0.5 * m).sqrt()
}

/// The LAMMPS input: model of the module docs, then `run 0` (setup).
fn input_script(bodies: &[DataBody], data: &Path, h: f64, mean_mass: f64) -> String {
    let max_vertices = bodies.iter().map(|b| b.vertices.len()).max().unwrap_or(4);
    let min_vertices = bodies.iter().map(|b| b.vertices.len()).min().unwrap_or(4);
    // Force unit mN, velocity unit mm/s: a damping coefficient in N s/m keeps its number.
    let c_n = damping(bed::NORMAL_STIFFNESS, mean_mass, bed::RESTITUTION);
    let skin = bed::SENSITIVITY_DEPTH / LENGTH_UNIT;
    format!(
        "# ballast's resting bed in LAMMPS (xtask/src/perf/lammps.rs)
units lj
dimension 2
boundary f f p
atom_style body rounded/polygon {min_vertices} {max_vertices}
atom_modify map array
read_data {data}
group stones type 1
pair_style body/rounded/polygon {c_n:e} {c_n:e} 0.0 1.0e6 0.0
pair_coeff * * {k_n:e} 0.0
comm_modify vel yes
neighbor {skin} bin
neigh_modify every 1 delay 0 check yes exclude type 2 2
timestep {h:e}
fix integrate stones nve/body
fix plane all enforce2d
fix weight stones gravity {g} vector 0 -1 0
thermo_style custom step ke
thermo 0
run 0
",
        data = data.display(),
        k_n = bed::NORMAL_STIFFNESS,
        g = bed::GRAVITY / LENGTH_UNIT,
    )
}

/// LAMMPS running in its Python driver.
struct Lammps {
    child: Child,
    input: ChildStdin,
    output: BufReader<ChildStdout>,
    stderr: PathBuf,
}

impl Lammps {
    fn start(
        python: &Path,
        venv: &Path,
        work: &Path,
        script: &Path,
        log: &Path,
    ) -> anyhow::Result<(Self, String)> {
        let driver = work.join("driver.py");
        std::fs::write(&driver, DRIVER)?;
        let stderr = work.join("driver.stderr");
        let mut child = Command::new(python)
            .arg(&driver)
            .arg(script)
            .arg(log)
            .env("LD_LIBRARY_PATH", venv.join("lib"))
            .env("OMP_NUM_THREADS", "1")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&stderr)?)
            .spawn()
            .with_context(|| format!("starting {}", python.display()))?;
        let input = child.stdin.take().context("driver stdin")?;
        let output = BufReader::new(child.stdout.take().context("driver stdout")?);
        let mut lammps = Self {
            child,
            input,
            output,
            stderr,
        };
        let ready = lammps.reply()?;
        let version = ready
            .strip_prefix("ready ")
            .with_context(|| format!("LAMMPS driver: unexpected `{ready}`"))?
            .to_string();
        Ok((lammps, version))
    }

    fn reply(&mut self) -> anyhow::Result<String> {
        let mut line = String::new();
        self.output.read_line(&mut line)?;
        let line = line.trim().to_string();
        if line.is_empty() || line.starts_with("error") {
            let stderr = std::fs::read_to_string(&self.stderr).unwrap_or_default();
            let last = stderr.lines().last().unwrap_or("");
            bail!(
                "LAMMPS: {} {last}",
                if line.is_empty() { "driver exited" } else { &line }
            );
        }
        Ok(line)
    }

    /// Runs one LAMMPS command; returns (process CPU, wall) seconds it took.
    fn command(&mut self, command: &str) -> anyhow::Result<(f64, f64)> {
        writeln!(self.input, "do {command}")?;
        self.input.flush()?;
        let reply = self.reply()?;
        let mut words = reply.split_whitespace().skip(1).map(str::parse::<f64>);
        match (words.next(), words.next()) {
            (Some(Ok(cpu)), Some(Ok(wall))) => Ok((cpu, wall)),
            _ => bail!("LAMMPS driver: unexpected `{reply}`"),
        }
    }

    fn quit(mut self) -> anyhow::Result<()> {
        writeln!(self.input, "quit")?;
        self.input.flush()?;
        let status = self.child.wait()?;
        ensure!(status.success(), "LAMMPS driver exited with {status}");
        Ok(())
    }
}

/// Steps `bed` in both engines, interleaved (call inside the 1-thread pool).
fn compare(
    bed: &Bed,
    python: &Path,
    venv: &Path,
    work: &Path,
    args: &Args,
) -> anyhow::Result<(SizeResult, String)> {
    let n = bed.world.bodies().len() - bed::FIRST_STONE;
    let h = bed.auto_dt.explicit;
    let bodies = data_bodies(bed)?;
    let mean_mass = bed.world.bodies()[bed::FIRST_STONE..]
        .iter()
        .map(|b| b.mass)
        .sum::<f64>()
        / n.max(1) as f64;
    let data = work.join(format!("bed-{n}.data"));
    let script = work.join(format!("in.bed-{n}"));
    let log = work.join(format!("log.bed-{n}"));
    let vertices = work.join(format!("vertices-{n}.dump"));
    std::fs::write(&data, data_file(&bodies, bed))?;
    std::fs::write(&script, input_script(&bodies, &data, h, mean_mass))?;
    let _ = std::fs::remove_file(&vertices);
    let (mut lammps, version) = Lammps::start(python, venv, work, &script, &log)?;

    let mut world = bed.world.clone();
    let mut integrator = Integrator::new(Method::Explicit, NewtonSettings::default());
    integrator.max_halvings = ballast_integrate::DEFAULT_MAX_HALVINGS;
    // Untimed steps in each first: the settling of `--settle`, and at least a few for the
    // allocations and LAMMPS's first neighbour list.
    let warm_up = ((args.settle / h).ceil() as usize).max(4);
    lammps.command(&format!("run {warm_up} pre yes post no"))?;
    for _ in 0..warm_up {
        integrator.step(&mut world, h)?;
    }
    let contacts_start = world.elements().len();
    let mut result = SizeResult {
        stones: n,
        settle_steps: warm_up,
        steps: 0,
        step_seconds: h,
        wall_bodies: bodies.len() - n,
        ..SizeResult::default()
    };
    let first_timed_run = 2; // log runs: `run 0` of the script, the warm-up
    for chunk in 0..args.chunks {
        let steps = args.steps / args.chunks + usize::from(chunk < args.steps % args.chunks);
        let (cpu, wall) = lammps.command(&format!("run {steps} pre no post yes"))?;
        result.lammps_cpu += cpu;
        result.lammps_wall += wall;
        let clock = CpuClock::start();
        for _ in 0..steps {
            integrator.step(&mut world, h)?;
        }
        result.ballast_cpu += clock.seconds();
        result.steps += steps;
    }
    lammps.command("compute outline all body/local id 1 2 3")?;
    lammps.command(&format!(
        "dump outline all local 1 {} index c_outline[1] c_outline[2] c_outline[3] c_outline[4]",
        vertices.display()
    ))?;
    lammps.command("run 0 post no")?;
    lammps.command("undump outline")?;
    lammps.quit()?;

    let log_text = std::fs::read_to_string(&log).with_context(|| format!("reading {}", log.display()))?;
    let runs = parse_log(&log_text);
    ensure!(
        runs.len() >= first_timed_run + args.chunks,
        "{}: {} timed runs in the log, expected {}",
        log.display(),
        runs.len().saturating_sub(first_timed_run),
        args.chunks
    );
    for run in &runs[first_timed_run..first_timed_run + args.chunks] {
        result.lammps_loop += run.loop_time;
        for (name, seconds) in &run.sections {
            *result.breakdown.entry(name.clone()).or_default() += seconds;
        }
    }
    result.neighbour_builds = runs[first_timed_run..first_timed_run + args.chunks]
        .iter()
        .map(|r| r.neighbour_builds)
        .sum();
    result.ballast_contacts = (contacts_start, world.elements().len());
    let dumped =
        std::fs::read_to_string(&vertices).with_context(|| format!("reading {}", vertices.display()))?;
    let outlines = parse_outlines(&dumped, bodies.len())?;
    let radii: Vec<f64> = bodies.iter().map(|b| b.radius / LENGTH_UNIT).collect();
    result.lammps_contacts = count_contacts(&outlines, &radii, n);
    Ok((result, version))
}

/// One `run` of a LAMMPS log.
#[derive(Debug, Clone, Default, PartialEq)]
struct LogRun {
    steps: usize,
    loop_time: f64,
    sections: Vec<(String, f64)>,
    neighbour_builds: usize,
}

/// The runs of a LAMMPS log: `Loop time of T on P procs for N steps ...`, the `Section | min |
/// avg | max | %varavg | %total` table (average column kept) and `Neighbor list builds = K`.
fn parse_log(text: &str) -> Vec<LogRun> {
    let mut runs: Vec<LogRun> = Vec::new();
    for line in text.lines() {
        if let Some(rest) = line.strip_prefix("Loop time of ") {
            let words: Vec<&str> = rest.split_whitespace().collect();
            let loop_time = words.first().and_then(|w| w.parse().ok()).unwrap_or(0.0);
            let steps = words
                .iter()
                .position(|w| *w == "for")
                .and_then(|p| words.get(p + 1))
                .and_then(|w| w.parse().ok())
                .unwrap_or(0);
            runs.push(LogRun {
                steps,
                loop_time,
                ..LogRun::default()
            });
        } else if let Some(run) = runs.last_mut() {
            let fields: Vec<&str> = line.split('|').map(str::trim).collect();
            if fields.len() >= 3 && SECTIONS.contains(&fields[0]) {
                if let Ok(avg) = fields[2].parse::<f64>() {
                    run.sections.push((fields[0].to_string(), avg));
                }
            } else if let Some(builds) = line.trim().strip_prefix("Neighbor list builds =") {
                run.neighbour_builds = builds.trim().parse().unwrap_or(0);
            }
        }
    }
    runs
}

/// World outlines (vertex lists, mm) of bodies `1..=count` from a `dump local` of `compute
/// body/local id 1 2 3`: rows `index id x y z` after `ITEM: ENTRIES`.
fn parse_outlines(text: &str, count: usize) -> anyhow::Result<Vec<Vec<Vec2>>> {
    let mut outlines = vec![Vec::new(); count];
    let mut entries = false;
    for line in text.lines() {
        if line.starts_with("ITEM:") {
            entries = line.starts_with("ITEM: ENTRIES");
            continue;
        }
        if !entries {
            continue;
        }
        let words: Vec<f64> = line
            .split_whitespace()
            .map(str::parse)
            .collect::<Result<_, _>>()
            .with_context(|| format!("vertex dump: bad row `{line}`"))?;
        ensure!(words.len() >= 4, "vertex dump: short row `{line}`");
        let id = words[1] as usize;
        ensure!((1..=count).contains(&id), "vertex dump: body {id} out of range");
        outlines[id - 1].push(Vec2::new(words[2], words[3]));
    }
    ensure!(
        outlines.iter().all(|o| !o.is_empty()),
        "vertex dump: some bodies have no vertices"
    );
    Ok(outlines)
}

/// Distance from `p` to the segment `[a, b]`, and whether the closest point is inside it.
fn segment_distance(p: Vec2, a: Vec2, b: Vec2) -> (f64, bool) {
    let e = b - a;
    let t = (p - a).dot(e) / e.length_squared().max(f64::MIN_POSITIVE);
    if (0.0..=1.0).contains(&t) {
        ((p - (a + t * e)).length(), true)
    } else {
        ((p - if t < 0.0 { a } else { b }).length(), false)
    }
}

/// Contacts by LAMMPS's rule: each vertex of a body whose rounded disc reaches the rounded
/// outline of another body (distance to one of its edges below the two radii) is one contact;
/// a vertex-vertex contact, seen from both bodies, counts once. Pairs of wall bodies (all but
/// the first `stones`) are skipped, as LAMMPS excludes them. Body pairs found by a sweep over x.
fn count_contacts(outlines: &[Vec<Vec2>], radii: &[f64], stones: usize) -> usize {
    let boxes: Vec<(f64, f64, f64, f64)> = outlines
        .iter()
        .zip(radii)
        .map(|(o, r)| {
            let (mut x0, mut y0, mut x1, mut y1) =
                (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
            for p in o {
                x0 = x0.min(p.x);
                y0 = y0.min(p.y);
                x1 = x1.max(p.x);
                y1 = y1.max(p.y);
            }
            (x0 - r, y0 - r, x1 + r, y1 + r)
        })
        .collect();
    let mut order: Vec<usize> = (0..outlines.len()).collect();
    order.sort_by(|&a, &b| boxes[a].0.total_cmp(&boxes[b].0));
    let mut contacts = 0;
    // Vertices of `i` reaching `j`'s outline; vertex-vertex ones only when `i < j`.
    let one_way = |i: usize, j: usize| {
        let reach = radii[i] + radii[j];
        let edges = &outlines[j];
        outlines[i]
            .iter()
            .filter(|&&p| {
                let (d, on_edge) = (0..edges.len())
                    .map(|k| segment_distance(p, edges[k], edges[(k + 1) % edges.len()]))
                    .min_by(|a, b| a.0.total_cmp(&b.0))
                    .unwrap_or((f64::INFINITY, true));
                d < reach && (on_edge || i < j)
            })
            .count()
    };
    for (k, &i) in order.iter().enumerate() {
        for &j in &order[k + 1..] {
            if boxes[j].0 > boxes[i].2 {
                break;
            }
            if (i >= stones && j >= stones) || boxes[j].1 > boxes[i].3 || boxes[i].1 > boxes[j].3 {
                continue;
            }
            contacts += one_way(i, j) + one_way(j, i);
        }
    }
    contacts
}

fn tables(results: &[SizeResult], context: &str) -> String {
    let mut out = format!("{context}\n\n");
    let per = |seconds: f64, r: &SizeResult| seconds * 1e6 / (r.stones * r.steps.max(1)) as f64;
    let rows: Vec<Vec<String>> = results
        .iter()
        .map(|r| {
            vec![
                r.stones.to_string(),
                format!("{} + {} x {:.2e} s", r.settle_steps, r.steps, r.step_seconds),
                format!("{:.3}", per(r.ballast_cpu, r)),
                format!("{:.3}", per(r.lammps_cpu, r)),
                format!("{:.3}", per(r.lammps_wall, r)),
                format!("{:.1}x", r.lammps_cpu / r.ballast_cpu.max(f64::MIN_POSITIVE)),
                format!(
                    "{:.2} -> {:.2}",
                    r.ballast_contacts.0 as f64 / r.stones as f64,
                    r.ballast_contacts.1 as f64 / r.stones as f64
                ),
                format!("{:.2}", r.lammps_contacts as f64 / r.stones as f64),
            ]
        })
        .collect();
    out.push_str(&table(
        &[
            "stones",
            "steps (untimed + timed)",
            "ballast explicit, CPU us/body-step",
            "LAMMPS, CPU us/body-step",
            "LAMMPS, wall us/body-step",
            "ballast's body-steps/s over LAMMPS's",
            "ballast contacts/stone (timed start -> end)",
            "LAMMPS contacts/stone (end)",
        ],
        &rows,
    ));
    out.push_str("\nLAMMPS's own timing breakdown over the same runs (share of its loop time; `Neighbor list builds` summed):\n\n");
    let rows: Vec<Vec<String>> = results
        .iter()
        .map(|r| {
            let mut row = vec![r.stones.to_string(), format!("{:.3}", per(r.lammps_loop, r))];
            for name in SECTIONS {
                let seconds = r.breakdown.get(name).copied().unwrap_or(0.0);
                row.push(format!(
                    "{:.1} %",
                    100.0 * seconds / r.lammps_loop.max(f64::MIN_POSITIVE)
                ));
            }
            row.push(r.neighbour_builds.to_string());
            row.push(r.wall_bodies.to_string());
            row
        })
        .collect();
    let mut header = vec!["stones", "loop, wall us/body-step"];
    header.extend(SECTIONS);
    header.extend(["neighbour builds", "wall slabs"]);
    out.push_str(&table(&header, &rows));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inset_moves_every_edge_inward_by_the_radius() {
        let square = [
            Vec2::new(0.0, 0.0),
            Vec2::new(2.0, 0.0),
            Vec2::new(2.0, 2.0),
            Vec2::new(0.0, 2.0),
        ];
        let inner = inset(&square, 0.25).unwrap();
        assert!((inner[0] - Vec2::new(0.25, 0.25)).length() < 1e-12);
        assert!((inner[2] - Vec2::new(1.75, 1.75)).length() < 1e-12);
        // A triangle: every inset edge lies at distance r inside its edge.
        let triangle = [Vec2::new(0.0, 0.0), Vec2::new(3.0, 0.0), Vec2::new(1.0, 2.0)];
        let inner = inset(&triangle, 0.1).unwrap();
        for i in 0..3 {
            let (a, b) = (triangle[i], triangle[(i + 1) % 3]);
            let n = Vec2::new((b - a).y, -(b - a).x).normalize();
            for p in [inner[i], inner[(i + 1) % 3]] {
                assert!(((a - p).dot(n) - 0.1).abs() < 1e-12);
            }
        }
        // Too large a radius turns edges around.
        assert!(inset(&square, 1.5).is_none());
    }

    #[test]
    fn parses_loop_times_breakdown_and_builds() {
        let log = "Loop time of 1.5 on 1 procs for 50 steps with 1100 atoms\n\n\
            Section |  min time  |  avg time  |  max time  |%varavg| %total\n\
            ---------------------------------------------------------------\n\
            Pair    | 1.4        | 1.4        | 1.4        |   0.0 | 93.33\n\
            Neigh   | 0.05       | 0.05       | 0.05       |   0.0 |  3.33\n\
            Other   |            | 0.05       |            |       |  3.33\n\n\
            Neighbor list builds = 2\nDangerous builds = 0\n\
            Loop time of 0 on 1 procs for 0 steps with 1100 atoms\n";
        let runs = parse_log(log);
        assert_eq!(runs.len(), 2);
        assert_eq!(runs[0].steps, 50);
        assert_eq!(runs[0].loop_time, 1.5);
        assert_eq!(
            runs[0].sections,
            vec![
                ("Pair".into(), 1.4),
                ("Neigh".into(), 0.05),
                ("Other".into(), 0.05)
            ]
        );
        assert_eq!(runs[0].neighbour_builds, 2);
        assert_eq!(runs[1].steps, 0);
    }

    #[test]
    fn counts_vertex_edge_and_vertex_vertex_contacts_once() {
        let square = |x: f64, y: f64| {
            vec![
                Vec2::new(x, y),
                Vec2::new(x + 1.0, y),
                Vec2::new(x + 1.0, y + 1.0),
                Vec2::new(x, y + 1.0),
            ]
        };
        // Resting face to face (gap 0.1 < 0.2): two vertices of each reach the other's edge.
        assert_eq!(
            count_contacts(&[square(0.0, 0.0), square(0.3, 1.1)], &[0.1, 0.1], 2),
            2
        );
        // Corner to corner: one vertex-vertex contact.
        assert_eq!(
            count_contacts(&[square(0.0, 0.0), square(1.1, 1.1)], &[0.1, 0.1], 2),
            1
        );
        // Apart.
        assert_eq!(
            count_contacts(&[square(0.0, 0.0), square(0.0, 1.3)], &[0.1, 0.1], 2),
            0
        );
    }

    #[test]
    fn damping_gives_the_restitution_of_a_linear_dashpot() {
        let (k, m, e) = (2.0e7, 3.0, 0.3);
        let c = damping(k, m, e);
        let zeta = c / (2.0 * (k * 0.5 * m).sqrt());
        let back = ballast_contact::material::restitution_with_tension(zeta);
        assert!((back - e).abs() < 1e-12, "{back}");
    }
}
