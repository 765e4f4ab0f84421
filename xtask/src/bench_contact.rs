//! `cargo xtask bench-contact`: timings of the far level (incremental sort-and-sweep update,
//! rebuild, brute force, circle filter) and of the near level over the collision heap, on dense
//! random beds of convex stones.
//!
//! The bed is a jittered grid, four times wider than deep, of random convex stones (hulls of
//! 5-10 points at 12-20 mm from the centre, about 30 mm wide) at a spacing slightly below their
//! width, so that neighbours touch or overlap a little as in a packed bed. Between two timed
//! updates every stone moves by up to 1 % of the 40 mm size scale and turns a little, the motion
//! of one integration step; a second series uses a tenth of that motion. Every timing is the median of several
//! repetitions measured with [`std::time::Instant`]. The heap of each timed update is checked
//! against a rebuild (and against brute force where that is timed), so the figures are for
//! correct results.

use std::hint::black_box;
use std::time::{Duration, Instant};

use anyhow::bail;
use ballast_contact::far_level::{BodyPair, SweepAndPrune, UpdateStats, brute_force_pairs};
use ballast_contact::{CellParams, VertexEdgeContact, detect_pair};
use ballast_geom::{Aabb, BoundingCircle, Polygon, Pose, Vec2, convex_hull};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// Circumradius scale of a stone, m (stones are about twice this across).
const STONE_RADIUS: f64 = 0.02;
/// Grid spacing of the bed, m: a little below the typical stone width, so neighbours touch.
const SPACING: f64 = 0.027;
/// Random offset of each stone from its grid node, m (each coordinate, uniform +-).
const JITTER: f64 = 0.002;
/// Displacement per step, m (each coordinate, uniform +-): about 1 % of the stone size.
const STEP_MOTION: f64 = 0.01 * 2.0 * STONE_RADIUS;
/// Rotation per step, rad (uniform +-): moves a vertex by up to 0.1 mm.
const STEP_ROTATION: f64 = 0.005;
/// Depth of sensitivity of the near level, m.
const DEPTH_OF_SENSITIVITY: f64 = 0.004;
/// Largest bed on which the `O(N^2)` brute force is timed.
const BRUTE_FORCE_MAX: usize = 10_000;

/// Options of `cargo xtask bench-contact`.
#[derive(clap::Args)]
pub struct Args {
    /// Smaller beds (2,000 and 10,000 stones) and fewer repetitions, for a CI smoke test.
    #[arg(long)]
    quick: bool,
    /// Seed of the random bed and motion.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

/// Repetitions of each measurement.
struct Repetitions {
    updates: usize,
    rebuilds: usize,
    brute_force: usize,
    near_level: usize,
}

/// Builds the beds, times every stage and prints one table per bed.
pub fn run(args: Args) -> anyhow::Result<()> {
    let (sizes, reps): (&[usize], _) = if args.quick {
        (
            &[2_000, 10_000],
            Repetitions {
                updates: 10,
                rebuilds: 3,
                brute_force: 1,
                near_level: 3,
            },
        )
    } else {
        (
            &[10_000, 100_000],
            Repetitions {
                updates: 50,
                rebuilds: 10,
                brute_force: 3,
                near_level: 10,
            },
        )
    };
    println!(
        "bench-contact: stones ~{:.0} mm on a {:.0} mm jittered grid (4:1 bed), motion +-{:.1} mm \
         and +-{:.3} rad per step, depth of sensitivity {:.0} mm, seed {}",
        2e3 * STONE_RADIUS,
        1e3 * SPACING,
        1e3 * STEP_MOTION,
        STEP_ROTATION,
        1e3 * DEPTH_OF_SENSITIVITY,
        args.seed
    );
    for &n in sizes {
        bench_bed(n, &reps, args.seed)?;
    }
    Ok(())
}

/// A bed of stones: shapes in their body frames and poses.
struct Bed {
    stones: Vec<Polygon>,
    poses: Vec<Pose>,
    columns: usize,
    rows: usize,
}

impl Bed {
    /// `n` random convex stones on a jittered grid four times wider than deep.
    fn random(n: usize, rng: &mut Pcg64Mcg) -> anyhow::Result<Self> {
        let rows = ((n as f64 / 4.0).sqrt().ceil() as usize).max(1);
        let columns = n.div_ceil(rows);
        let mut stones = Vec::with_capacity(n);
        let mut poses = Vec::with_capacity(n);
        for k in 0..n {
            stones.push(random_stone(rng)?);
            let node = Vec2::new((k % columns) as f64, (k / columns) as f64) * SPACING;
            let offset = Vec2::new(
                rng.random_range(-JITTER..JITTER),
                rng.random_range(-JITTER..JITTER),
            );
            poses.push(Pose::new(
                node + offset,
                rng.random_range(0.0..std::f64::consts::TAU),
            ));
        }
        Ok(Self {
            stones,
            poses,
            columns,
            rows,
        })
    }

    /// One step of small random motion of every stone, `scale` times the standard step.
    fn step(&mut self, rng: &mut Pcg64Mcg, scale: f64) {
        let (motion, rotation) = (scale * STEP_MOTION, scale * STEP_ROTATION);
        for pose in &mut self.poses {
            pose.position += Vec2::new(
                rng.random_range(-motion..motion),
                rng.random_range(-motion..motion),
            );
            *pose = Pose::new(
                pose.position,
                pose.angle() + rng.random_range(-rotation..rotation),
            );
        }
    }

    fn boxes_into(&self, out: &mut Vec<Aabb>) {
        out.clear();
        out.extend(self.stones.iter().zip(&self.poses).map(|(s, p)| s.aabb(p)));
    }

    fn circles_into(&self, out: &mut Vec<BoundingCircle>) {
        out.clear();
        out.extend(
            self.stones
                .iter()
                .zip(&self.poses)
                .map(|(s, p)| s.bounding_circle(p)),
        );
    }

    /// The near level over `pairs`; returns the number of contacts.
    fn near_level(&self, pairs: &[BodyPair], contacts: &mut Vec<VertexEdgeContact>) -> usize {
        contacts.clear();
        let cell = CellParams::with_depth(DEPTH_OF_SENSITIVITY);
        let mut count = 0;
        for &(i, j) in pairs {
            let (i, j) = (i as usize, j as usize);
            count += detect_pair(
                &self.stones[i],
                &self.poses[i],
                &self.stones[j],
                &self.poses[j],
                cell,
                contacts,
            )
            .contacts;
        }
        count
    }
}

/// A convex stone: the hull of 5-10 random points at 0.6-1.0 `STONE_RADIUS` from the centre,
/// moved to its centroid.
fn random_stone(rng: &mut Pcg64Mcg) -> anyhow::Result<Polygon> {
    for _ in 0..100 {
        let count = rng.random_range(5..=10);
        let points: Vec<Vec2> = (0..count)
            .map(|_| {
                Vec2::from_angle(rng.random_range(0.0..std::f64::consts::TAU))
                    * STONE_RADIUS
                    * rng.random_range(0.6..1.0)
            })
            .collect();
        if let Ok(polygon) = Polygon::try_new(convex_hull(&points)) {
            return Ok(polygon.centered().0);
        }
    }
    bail!("no valid convex stone in 100 draws")
}

/// Median of the durations (the upper one of the two middle values for an even count).
fn median(times: Vec<Duration>) -> Duration {
    crate::report::median(&times).unwrap_or_default()
}

/// Runs `f` `reps` times (at least once) and returns the median time and the last result.
fn time_median<T>(reps: usize, mut f: impl FnMut() -> T) -> (Duration, T) {
    let start = Instant::now();
    let mut last = black_box(f());
    let mut times = vec![start.elapsed()];
    for _ in 1..reps {
        let start = Instant::now();
        last = black_box(f());
        times.push(start.elapsed());
    }
    (median(times), last)
}

/// One row of the table.
fn row(stage: &str, time: Duration, n: usize, notes: &str) {
    let ms = time.as_secs_f64() * 1e3;
    let ns_per_body = time.as_secs_f64() * 1e9 / n.max(1) as f64;
    println!("  {stage:<32} {ms:>10.3} ms {ns_per_body:>10.1} ns/body   {notes}");
}

/// Builds a bed of `n` stones and times all stages on it.
fn bench_bed(n: usize, reps: &Repetitions, seed: u64) -> anyhow::Result<()> {
    let mut rng = Pcg64Mcg::seed_from_u64(seed ^ n as u64);
    let mut bed = Bed::random(n, &mut rng)?;
    let mut boxes = Vec::with_capacity(n);
    let mut circles = Vec::with_capacity(n);
    bed.boxes_into(&mut boxes);
    println!();
    println!(
        "bed of {n} stones ({} columns x {} rows), median of {} updates, {} rebuilds, {} near-level passes",
        bed.columns, bed.rows, reps.updates, reps.rebuilds, reps.near_level
    );
    println!("  {:<32} {:>13} {:>18}   notes", "stage", "median", "per body");

    let mut far = SweepAndPrune::new();
    far.update(&boxes);
    let mut reference = SweepAndPrune::new();

    // Incremental updates after one step of small motion each: the motion of the brief (1 %
    // of the stone size), then a tenth of it, closer to an explicit DEM time step.
    let mut box_times = Vec::with_capacity(reps.updates);
    for (label, scale) in [("far update, 1 % motion", 1.0), ("far update, 0.1 % motion", 0.1)] {
        let mut update_times = Vec::with_capacity(reps.updates);
        let mut totals = UpdateStats::default();
        for _ in 0..reps.updates {
            bed.step(&mut rng, scale);
            let start = Instant::now();
            bed.boxes_into(&mut boxes);
            box_times.push(start.elapsed());
            let start = Instant::now();
            let stats = black_box(far.update(&boxes));
            update_times.push(start.elapsed());
            if stats.rebuilt {
                bail!("small motion made the update rebuild ({stats:?})");
            }
            totals.swaps += stats.swaps;
            totals.entered += stats.entered;
            totals.left += stats.left;
            reference.rebuild(&boxes);
            if far.pairs() != reference.pairs() {
                bail!("incremental heap differs from the rebuilt heap");
            }
        }
        let steps = reps.updates.max(1);
        row(
            label,
            median(update_times),
            n,
            &format!(
                "per step: {} swaps ({:.1}/body), {} pairs entered, {} left",
                totals.swaps / steps,
                totals.swaps as f64 / (steps * n) as f64,
                totals.entered / steps,
                totals.left / steps
            ),
        );
    }
    row(
        "square hulls (Polygon::aabb)",
        median(box_times),
        n,
        "input of the far level, for scale",
    );
    let (time, stats) = time_median(reps.updates, || far.update(&boxes));
    row(
        "far update, no motion",
        time,
        n,
        &format!("{} swaps (the O(N) pass alone)", stats.swaps),
    );

    let mut fresh = SweepAndPrune::new();
    let (time, _) = time_median(reps.rebuilds, || fresh.rebuild(&boxes));
    let heap_len = far.pairs().len();
    row(
        "far rebuild (sort + sweep)",
        time,
        n,
        &format!("{heap_len} pairs in the heap"),
    );
    if fresh.pairs() != far.pairs() {
        bail!("rebuild differs from the incremental heap");
    }

    if n <= BRUTE_FORCE_MAX {
        let (time, brute) = time_median(reps.brute_force, || brute_force_pairs(&boxes));
        row("brute force O(N^2)", time, n, &format!("{} pairs", brute.len()));
        if brute != far.pairs() {
            bail!("brute force differs from the heap");
        }
    }

    bed.circles_into(&mut circles);
    let mut filtered = Vec::with_capacity(heap_len);
    let (time, ()) = time_median(reps.near_level, || {
        filtered.clear();
        far.pairs_with_circle_filter(&circles, &mut filtered);
    });
    row(
        "circle-hull filter",
        time,
        n,
        &format!("{heap_len} -> {} pairs", filtered.len()),
    );

    let mut contacts = Vec::new();
    let (time, on_heap) = time_median(reps.near_level, || bed.near_level(far.pairs(), &mut contacts));
    row(
        "near level over the heap",
        time,
        n,
        &format!(
            "{heap_len} pairs, {on_heap} contacts ({:.0} ns/pair)",
            time.as_secs_f64() * 1e9 / heap_len.max(1) as f64
        ),
    );
    let (time, on_filtered) = time_median(reps.near_level, || bed.near_level(&filtered, &mut contacts));
    row(
        "near level over filtered heap",
        time,
        n,
        &format!("{} pairs, {on_filtered} contacts", filtered.len()),
    );
    if on_filtered != on_heap {
        bail!("the circle filter changed the contacts ({on_heap} -> {on_filtered})");
    }
    let per_stone = on_heap as f64 / n as f64;
    println!("  contacts per stone: {per_stone:.2}");
    if on_heap == 0 {
        // A bed without contacts measures nothing useful.
        bail!("no contacts in the bed; the spacing is too wide for the stones");
    }
    Ok(())
}
