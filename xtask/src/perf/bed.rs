//! Dense beds of generated ballast stones in a box, built directly rather than by simulation.
//!
//! Settling tens of thousands of stones by simulation takes longer than the whole benchmark
//! budget, so the beds are *deposited*: stones from the generator (the grading, shapes and
//! material of `examples/vibro-vertical.toml`) are placed one after the other, left to right in
//! passes, each dropped vertically from above the bed onto what is already there (an exact
//! translational distance between polygons: the first vertex-edge event along the direction),
//! then turned about its contact the way gravity would turn it (an exact separating-axis overlap
//! test, bisection on the angle) until it rests on two contacts on either side of its centroid.
//! No two stones overlap. Finally every stone is inflated about its centroid by a tenth of the
//! static penetration under the stones above it (`m g (1 + rows above) / (2 k_n)`), so that the
//! touching pairs become contacts of sub-micrometre depth, with zero velocities and gravity on.
//!
//! Such a bed has about two contacts per stone, like a settled one, but it is not in
//! equilibrium: the contact forces are what the overlaps give, not what the loads need, and
//! within a few milliseconds the bed compresses, stones slide and a third of the contacts open.
//! The benchmarks therefore measure every bed over the same few steps right after it is built.
//! [`settle`] runs the simulator until the bed is at rest when a really settled bed is needed
//! (the reference 1000-stone bed, the vibrated beds).

use std::collections::VecDeque;

use anyhow::{Context, bail, ensure};
use ballast_geom::{Aabb, GradingCurve, Polygon, ShapeParams, StoneGenerator, Vec2, cross};
use ballast_integrate::{
    BodyDef, BodyKind, DetectionSettings, Integrator, Method, NewtonSettings, PrescribedMotion, Vibration,
    World,
};
use ballast_scene::scene;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// Density of the stones and walls, kg/m^3 (granite).
pub const DENSITY: f64 = 2700.0;
/// Out-of-plane thickness, m (masses per metre of depth).
pub const THICKNESS: f64 = 1.0;
/// Normal contact stiffness, N/m.
pub const NORMAL_STIFFNESS: f64 = 2.0e7;
/// Tangential (sticking) stiffness, N/m.
pub const TANGENTIAL_STIFFNESS: f64 = 1.0e7;
/// Normal restitution.
pub const RESTITUTION: f64 = 0.3;
/// Coulomb friction.
pub const FRICTION: f64 = 0.6;
/// Depth of sensitivity, m.
pub const SENSITIVITY_DEPTH: f64 = 0.0015;
/// Sieve sizes of the grading, mm (AREMA No. 4 mid-points without the fines below 19 mm, as in
/// `examples/vibro-vertical.toml`: the fines would set a four times smaller explicit step).
pub const SIEVES_MM: [f64; 4] = [19.0, 25.4, 38.1, 50.8];
/// Percent passing each sieve.
pub const PASSING_PERCENT: [f64; 4] = [0.0, 37.5, 95.0, 100.0];
/// Vertex counts of the stones.
pub const VERTICES: (usize, usize) = (5, 10);
/// Elongation range.
pub const ELONGATION: (f64, f64) = (1.0, 1.6);
/// Irregularity of the outlines.
pub const IRREGULARITY: f64 = 0.3;
/// Thickness of the floor and walls, m.
pub const WALL_THICKNESS: f64 = 0.1;
/// Gravity, m/s^2.
pub const GRAVITY: f64 = 9.81;
/// Contacts carrying each stone's weight in the deposit (two supports).
const SUPPORTS: f64 = 2.0;
/// Fraction of the static penetration given to the contacts at the start.
const OVERLAP_FRACTION: f64 = 0.1;
/// Area fraction the deposit reaches (measured: 0.74-0.78), used to size the box.
const EXPECTED_AREA_FRACTION: f64 = 0.76;
/// Room above the bed inside the box, m.
const HEADROOM: f64 = 0.3;
/// Stones remembered per column bucket of the deposit: older ones are buried.
const BUCKET_DEPTH: usize = 24;

/// The vibration of the seed paper's Figure 2: vertical, 7 mm, 45 Hz, from `t = 0` with a
/// 20 ms cosine ramp.
pub fn paper_vibration() -> Vibration {
    Vibration {
        amplitude: Vec2::new(0.0, 0.007),
        frequency: 45.0,
        lag: 0.0,
        start: 0.0,
        ramp: 0.02,
        stop: f64::INFINITY,
    }
}

/// What to build.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BedOptions {
    /// Number of stones.
    pub stones: usize,
    /// Seed of shapes, sizes and placement.
    pub seed: u64,
    /// Width of the bed over its height.
    pub aspect: f64,
    /// Vibration of the box (`None`: fixed walls).
    pub vibration: Option<Vibration>,
}

impl BedOptions {
    /// A fixed box, four times wider than the bed is high.
    pub fn resting(stones: usize, seed: u64) -> Self {
        Self {
            stones,
            seed,
            aspect: 4.0,
            vibration: None,
        }
    }
}

/// A bed of stones in a box.
#[derive(Debug, Clone)]
pub struct Bed {
    /// The world: floor (body 0), left and right walls (1, 2), then the stones.
    pub world: World,
    /// Inner width of the box, m.
    pub width: f64,
    /// Height of the walls above the floor, m.
    pub wall_height: f64,
    /// Mean sieve size of the stones (by number), m.
    pub mean_size: f64,
    /// Time steps `dt = "auto"` gives this scene (explicit, Park), s.
    pub auto_dt: AutoSteps,
}

/// World index of the floor.
pub const FLOOR: usize = 0;
/// World index of the first stone.
pub const FIRST_STONE: usize = 3;

/// The automatic time steps of the CLI for the bed's scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutoSteps {
    /// The CLI's automatic explicit step (`AUTO_EXPLICIT_FRACTION` of `h_crit`), s.
    pub explicit: f64,
    /// Park's automatic step, s: `h omega = 0.25` in a vibrating box (impacts), that of the
    /// block Jacobian in a quasi-static scene in a fixed one (3).
    pub park: f64,
    /// The explicit stability limit `h_crit`, s.
    pub critical: f64,
    /// Angular frequency of the stiffest contact, rad/s.
    pub omega: f64,
}

/// The benchmarks' granite as a scene material (what a `[[material]]` of these values parses
/// to).
fn scene_material() -> scene::Material {
    scene::Material {
        name: "granite".to_owned(),
        density: DENSITY,
        thickness: THICKNESS,
        normal_stiffness: NORMAL_STIFFNESS,
        normal_damping: ballast_contact::NormalDamping::Restitution(RESTITUTION),
        friction: FRICTION,
        tangential_stiffness: TANGENTIAL_STIFFNESS,
        tangential_damping: 0.0,
        sensitivity_depth: SENSITIVITY_DEPTH,
    }
}

/// The automatic steps of the CLI for a bed of the benchmarks' stones in a box, fixed or
/// vibrating: the library's rule ([`scene::auto_time_step_with`]) on the stiffest contact
/// the bed can have (its smallest stone against another or against a wall,
/// [`scene::stiffest_contact_among`]), with Park's `h omega` of the regime (impacts in a
/// vibrating box, quasi-static in a fixed one, [`scene::auto_park_h_omega`]), as `ballast run`
/// chooses them for such a scene.
pub fn auto_steps(vibration: Option<&Vibration>) -> anyhow::Result<AutoSteps> {
    let materials = [scene_material()];
    let many = true;
    // As the scene parser converts the smallest sieve.
    let smallest = SIEVES_MM[0] * 1e-3;
    let moving = vec![scene::MovingBody::smallest_stone(&materials, 0, smallest, many)];
    let walls = vec![scene::ImmovableBody {
        material: 0,
        description: "the box walls".to_owned(),
    }];
    let stiffest =
        scene::stiffest_contact_among(&materials, moving, walls).context("the bed has no contact")?;
    let regime = match vibration {
        Some(_) => scene::StepRegime::Impacts("the container vibrates".to_owned()),
        None => scene::StepRegime::QuasiStatic,
    };
    let frequency = vibration.map(|v| v.frequency);
    let step = |integrator| {
        let h_omega = scene::auto_park_h_omega(&regime, scene::Jacobian::Block);
        scene::auto_time_step_with(
            Some(&stiffest),
            integrator,
            h_omega,
            frequency,
            None,
            f64::INFINITY,
        )
        .0
    };
    Ok(AutoSteps {
        explicit: step(scene::Integrator::Explicit),
        park: step(scene::Integrator::Park),
        critical: stiffest.critical_step,
        omega: stiffest.omega,
    })
}

/// The stone generator of the benchmarks.
pub fn generator() -> anyhow::Result<StoneGenerator> {
    let grading = GradingCurve::try_from_mm(&SIEVES_MM, &PASSING_PERCENT).context("grading")?;
    let shape = ShapeParams::try_new(
        VERTICES.0..=VERTICES.1,
        ELONGATION.0..=ELONGATION.1,
        IRREGULARITY,
        true,
    )
    .context("shape")?;
    Ok(StoneGenerator::new(grading, shape))
}

/// Builds a deposited bed (module docs): stones at rest with micrometre contacts, walls fixed
/// or vibrating. Fails if the deposit left a vertex deeper than the depth of sensitivity (a bug
/// of the deposit, not a property of the bed).
pub fn build(options: &BedOptions) -> anyhow::Result<Bed> {
    ensure!(options.stones > 0, "a bed needs stones");
    let generator = generator()?;
    let mut rng = Pcg64Mcg::seed_from_u64(options.seed);
    let shapes: Vec<(Polygon, f64)> = (0..options.stones)
        .map(|_| {
            let stone = generator.generate(&mut rng);
            let size = stone.sieve_size();
            (stone.into_polygon(), size)
        })
        .collect();
    let total_area: f64 = shapes.iter().map(|(p, _)| p.area()).sum();
    let mean_size = shapes.iter().map(|(_, s)| s).sum::<f64>() / shapes.len() as f64;
    let largest_radius = shapes
        .iter()
        .map(|(p, _)| p.bounding_radius())
        .fold(0.0, f64::max);
    let bed_area = total_area / EXPECTED_AREA_FRACTION;
    let width = (options.aspect * bed_area).sqrt().max(6.0 * largest_radius);
    let mut deposit = Deposit::new(width, largest_radius);
    for (polygon, _) in &shapes {
        deposit.place(polygon, &mut rng);
    }
    let top = deposit.top();
    let wall_height = top + HEADROOM;
    let auto_dt = auto_steps(options.vibration.as_ref())?;
    let mut world = World::new(
        vec![scene_material().to_simulator()],
        Vec2::new(0.0, -GRAVITY),
        DetectionSettings::default(),
    )
    .context("world")?;
    let kind = match options.vibration {
        Some(v) => BodyKind::Driven(Box::new(PrescribedMotion::vibrating(v))),
        None => BodyKind::Fixed,
    };
    for wall in walls(width, wall_height)? {
        world.add_body(body(wall, kind.clone())).context("wall")?;
    }
    // The static penetration under the weight a stone carries grows with the stones above it:
    // `delta(y) = m g (1 + rows above) / (supports k_n)`; a pair of touching stones overlaps by
    // about the sum of their inflations, so each is inflated by half of that.
    let mean_mass = DENSITY * THICKNESS * total_area / shapes.len() as f64;
    let per_row = mean_mass * GRAVITY / (SUPPORTS * NORMAL_STIFFNESS);
    world.reserve_bodies(deposit.placed.len());
    for placed in &deposit.placed {
        let height = centroid(placed).y;
        let rows_above = ((top - height) / mean_size).max(0.0);
        let overlap = OVERLAP_FRACTION * 0.5 * per_row * (1.0 + rows_above);
        let polygon = Polygon::try_new(inflate(placed, overlap)).context("inflated stone")?;
        world
            .add_body(body(polygon, BodyKind::Dynamic))
            .context("stone")?;
    }
    let report = world.detect_contacts();
    if report.deep_vertices > 0 {
        bail!(
            "the deposit left {} vertices deeper than the depth of sensitivity (pair {:?})",
            report.deep_vertices,
            report.deep_pair
        );
    }
    Ok(Bed {
        world,
        width,
        wall_height,
        mean_size,
        auto_dt,
    })
}

fn body(shape: Polygon, kind: BodyKind) -> BodyDef {
    BodyDef {
        shape,
        material: 0,
        kind,
        velocity: Vec2::ZERO,
        angular_velocity: 0.0,
        applied_force: Vec2::ZERO,
        exciter: None,
    }
}

/// Floor `[0, w] x [-t, 0]` and side walls `[-t, 0] x [-t, h]`, `[w, w + t] x [-t, h]`, as in
/// the CLI's `[container]`.
fn walls(width: f64, height: f64) -> anyhow::Result<[Polygon; 3]> {
    let t = WALL_THICKNESS;
    let rect = |x0: f64, y0: f64, x1: f64, y1: f64| {
        Polygon::try_new(vec![
            Vec2::new(x0, y0),
            Vec2::new(x1, y0),
            Vec2::new(x1, y1),
            Vec2::new(x0, y1),
        ])
        .context("wall rectangle")
    };
    Ok([
        rect(0.0, -t, width, 0.0)?,
        rect(-t, -t, 0.0, height)?,
        rect(width, -t, width + t, height)?,
    ])
}

/// The polygon scaled about its vertex mean so that its bounding radius grows by `by` m.
fn inflate(vertices: &[Vec2], by: f64) -> Vec<Vec2> {
    let centre = vertices.iter().copied().sum::<Vec2>() / vertices.len() as f64;
    let radius = vertices
        .iter()
        .map(|v| (*v - centre).length())
        .fold(0.0, f64::max);
    let scale = 1.0 + by / radius.max(1e-12);
    vertices.iter().map(|v| centre + (*v - centre) * scale).collect()
}

/// Distance along the unit vector `u` from `p` to the edge `[a, b]` of a counter-clockwise
/// polygon, if the ray meets it going in (against the outward normal). A point on the edge
/// (touching, up to `TOUCH` of round-off on either side) is at distance 0; edges the ray would
/// leave through never block, so a touching pair can still separate.
#[inline]
fn ray_to_segment(p: Vec2, u: Vec2, a: Vec2, b: Vec2) -> f64 {
    const TOUCH: f64 = 1e-9;
    let e = b - a;
    // cross(u, e) = u . (e.y, -e.x), the outward normal of a CCW edge: negative going in.
    let denominator = cross(u, e);
    if denominator >= 0.0 {
        return f64::INFINITY;
    }
    let ap = a - p;
    let t = cross(ap, e) / denominator;
    let s = cross(ap, u) / denominator;
    if (0.0..=1.0).contains(&s) && t >= -TOUCH {
        t.max(0.0)
    } else {
        f64::INFINITY
    }
}

/// How far polygon `moving` can translate along `u` before touching `fixed`, and where they
/// touch (infinite distance if never): the first vertex-edge event of either polygon against
/// the other.
fn translation_limit(moving: &[Vec2], fixed: &[Vec2], u: Vec2) -> (f64, Vec2) {
    let mut limit = (f64::INFINITY, Vec2::ZERO);
    for (vertices, edges, direction, moves) in [(moving, fixed, u, true), (fixed, moving, -u, false)] {
        for &p in vertices {
            for j in 0..edges.len() {
                let (a, b) = (edges[j], edges[(j + 1) % edges.len()]);
                let t = ray_to_segment(p, direction, a, b);
                if t < limit.0 {
                    // The contact point in the fixed polygon's (final) position.
                    limit = (t, if moves { p + t * u } else { p });
                }
            }
        }
    }
    limit
}

/// Penetration depth of two convex polygons by the separating-axis test, m (<= 0: apart or
/// touching).
fn overlap_depth(a: &[Vec2], b: &[Vec2]) -> f64 {
    let mut depth = f64::INFINITY;
    for polygon in [a, b] {
        for j in 0..polygon.len() {
            let e = polygon[(j + 1) % polygon.len()] - polygon[j];
            let n = Vec2::new(e.y, -e.x) / e.length();
            let range = |p: &[Vec2]| {
                p.iter()
                    .map(|v| v.dot(n))
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                        (lo.min(x), hi.max(x))
                    })
            };
            let ((a0, a1), (b0, b1)) = (range(a), range(b));
            depth = depth.min(a1.min(b1) - a0.max(b0));
            if depth <= 0.0 {
                return depth;
            }
        }
    }
    depth
}

/// Distance from `p` to the segment `[a, b]`, m.
fn distance_to_segment(p: Vec2, a: Vec2, b: Vec2) -> f64 {
    let e = b - a;
    let s = ((p - a).dot(e) / e.length_squared()).clamp(0.0, 1.0);
    (a + s * e - p).length()
}

/// The closest vertex-to-boundary point between two touching polygons, ignoring points within
/// `exclude_radius` of `exclude` (the pivot, which touches too): where the new contact is.
fn contact_point(a: &[Vec2], b: &[Vec2], exclude: Vec2, exclude_radius: f64) -> Option<Vec2> {
    let mut best: Option<(f64, Vec2)> = None;
    for (vertices, edges) in [(a, b), (b, a)] {
        for &p in vertices {
            if (p - exclude).length() < exclude_radius {
                continue;
            }
            let d = (0..edges.len())
                .map(|j| distance_to_segment(p, edges[j], edges[(j + 1) % edges.len()]))
                .fold(f64::INFINITY, f64::min);
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, p));
            }
        }
    }
    best.map(|(_, p)| p)
}

/// Area centroid of a simple polygon.
fn centroid(polygon: &[Vec2]) -> Vec2 {
    let (mut area, mut sum) = (0.0, Vec2::ZERO);
    for j in 0..polygon.len() {
        let (p, q) = (polygon[j], polygon[(j + 1) % polygon.len()]);
        let w = cross(p, q);
        area += w;
        sum += (p + q) * w;
    }
    sum / (3.0 * area)
}

fn rotated(polygon: &[Vec2], pivot: Vec2, angle: f64) -> Vec<Vec2> {
    let r = Vec2::from_angle(angle);
    polygon.iter().map(|v| pivot + r.rotate(*v - pivot)).collect()
}

/// The deposit in progress: placed stones (world vertices), their boxes, and column buckets of
/// the most recent stones over each stretch of the floor.
struct Deposit {
    width: f64,
    walls: Vec<Vec<Vec2>>,
    placed: Vec<Vec<Vec2>>,
    boxes: Vec<Aabb>,
    bucket_width: f64,
    buckets: Vec<VecDeque<u32>>,
    bucket_top: Vec<f64>,
    stamp: Vec<u32>,
    generation: u32,
    cursor: f64,
    candidates: Vec<u32>,
}

/// Tolerance of the overlap tests, m: penetrations below it are touching.
const TOUCH_DEPTH: f64 = 1e-9;
/// Angle of the coarse scan of a pivoting stone, rad.
const PIVOT_SCAN: f64 = 0.05;
/// Largest pivot of a stone about one contact, rad.
const PIVOT_MAX: f64 = 1.6;
/// Pivots per stone before it is left where it is.
const PIVOTS: usize = 6;

impl Deposit {
    fn new(width: f64, largest_radius: f64) -> Self {
        let bucket_width = 2.0 * largest_radius;
        let count = ((width / bucket_width).ceil() as usize).max(1);
        let far = 1e3;
        let t = WALL_THICKNESS;
        let rect = |x0: f64, y0: f64, x1: f64, y1: f64| {
            vec![
                Vec2::new(x0, y0),
                Vec2::new(x1, y0),
                Vec2::new(x1, y1),
                Vec2::new(x0, y1),
            ]
        };
        Self {
            width,
            walls: vec![
                rect(-t, -t, width + t, 0.0),
                rect(-t, -t, 0.0, far),
                rect(width, -t, width + t, far),
            ],
            placed: Vec::new(),
            boxes: Vec::new(),
            bucket_width,
            buckets: vec![VecDeque::new(); count],
            bucket_top: vec![0.0; count],
            stamp: Vec::new(),
            generation: 0,
            cursor: 0.0,
            candidates: Vec::new(),
        }
    }

    fn top(&self) -> f64 {
        self.bucket_top.iter().copied().fold(0.0, f64::max)
    }

    fn bucket_range(&self, min_x: f64, max_x: f64) -> std::ops::RangeInclusive<usize> {
        let last = self.buckets.len() - 1;
        let index = |x: f64| ((x / self.bucket_width).floor().max(0.0) as usize).min(last);
        index(min_x)..=index(max_x)
    }

    /// Stones of the buckets under `region` whose boxes meet it.
    fn gather(&mut self, region: &Aabb) {
        self.generation = self.generation.wrapping_add(1);
        self.candidates.clear();
        for b in self.bucket_range(region.min.x, region.max.x) {
            for &id in &self.buckets[b] {
                let i = id as usize;
                if self.stamp[i] == self.generation {
                    continue;
                }
                self.stamp[i] = self.generation;
                let other = &self.boxes[i];
                let meets = other.min.x <= region.max.x
                    && other.max.x >= region.min.x
                    && other.min.y <= region.max.y
                    && other.max.y >= region.min.y;
                if meets {
                    self.candidates.push(id);
                }
            }
        }
    }

    /// The obstacle polygons gathered last: walls first, then stones.
    fn obstacles(&self) -> impl Iterator<Item = &[Vec2]> {
        self.walls.iter().map(|w| w.as_slice()).chain(
            self.candidates
                .iter()
                .map(|&id| self.placed[id as usize].as_slice()),
        )
    }

    /// Drops `polygon` vertically onto the bed; returns the contact point.
    fn drop(&mut self, polygon: &mut [Vec2]) -> Vec2 {
        let lowest = polygon.iter().map(|v| v.y).fold(f64::INFINITY, f64::min);
        let max = lowest + WALL_THICKNESS;
        let here = Aabb::from_points(polygon);
        let swept = Aabb {
            min: here.min - Vec2::new(0.0, max),
            max: here.max,
        };
        self.gather(&swept);
        let mut limit = (max, Vec2::new(0.0, -WALL_THICKNESS));
        for other in self.obstacles() {
            let hit = translation_limit(polygon, other, Vec2::NEG_Y);
            if hit.0 < limit.0 {
                limit = hit;
            }
        }
        let distance = limit.0.max(0.0);
        for v in polygon.iter_mut() {
            v.y -= distance;
        }
        limit.1
    }

    /// Whether `polygon` overlaps any gathered obstacle deeper than [`TOUCH_DEPTH`].
    fn overlaps(&self, polygon: &[Vec2]) -> bool {
        self.obstacles()
            .any(|other| overlap_depth(polygon, other) > TOUCH_DEPTH)
    }

    /// Turns `polygon` about `pivot` in the sense `sign` (+1 counter-clockwise) until it touches
    /// something else; returns the turned polygon and the new contact, or `None` if nothing is
    /// met within [`PIVOT_MAX`].
    fn pivot(&mut self, polygon: &[Vec2], pivot: Vec2, sign: f64) -> Option<(Vec<Vec2>, Vec2)> {
        let reach = polygon.iter().map(|v| (*v - pivot).length()).fold(0.0, f64::max);
        let region = Aabb {
            min: pivot - Vec2::splat(reach),
            max: pivot + Vec2::splat(reach),
        };
        self.gather(&region);
        // The pivot itself touches; only a deeper overlap is a new contact.
        let mut free = 0.0;
        let mut angle = PIVOT_SCAN;
        let mut blocked = None;
        while angle <= PIVOT_MAX {
            if self.overlaps(&rotated(polygon, pivot, sign * angle)) {
                blocked = Some(angle);
                break;
            }
            free = angle;
            angle += PIVOT_SCAN;
        }
        let mut blocked = blocked?;
        for _ in 0..40 {
            let mid = 0.5 * (free + blocked);
            if self.overlaps(&rotated(polygon, pivot, sign * mid)) {
                blocked = mid;
            } else {
                free = mid;
            }
            if blocked - free < 1e-9 {
                break;
            }
        }
        let turned = rotated(polygon, pivot, sign * free);
        let touching = self
            .obstacles()
            .filter(|other| overlap_depth(&rotated(polygon, pivot, sign * blocked), other) > TOUCH_DEPTH)
            .filter_map(|other| contact_point(&turned, other, pivot, 1e-6))
            .next()?;
        Some((turned, touching))
    }

    /// Places one stone (body frame, random orientation already): dropped from above the bed,
    /// then turned about its lowest contact, as gravity would turn it, until it rests on two
    /// contacts on either side of its centroid.
    fn place(&mut self, shape: &Polygon, rng: &mut Pcg64Mcg) {
        let bounds = shape.local_bounds();
        let radius = shape.bounding_radius();
        let span = bounds.max.x - bounds.min.x;
        if self.cursor + span > self.width {
            self.cursor = 0.0;
        }
        let gap = rng.random_range(0.0..0.3) * radius;
        let x = (self.cursor + gap - bounds.min.x).min(self.width - bounds.max.x);
        let columns = self.bucket_range(x + bounds.min.x, x + bounds.max.x);
        let floor_top = columns.map(|b| self.bucket_top[b]).fold(0.0, f64::max);
        let y = floor_top - bounds.min.y + 0.01;
        let mut polygon: Vec<Vec2> = shape.vertices().iter().map(|v| *v + Vec2::new(x, y)).collect();
        let mut pivot = self.drop(&mut polygon);
        let dropped = polygon.clone();
        let mut previous: Option<Vec2> = None;
        for _ in 0..PIVOTS {
            let g = centroid(&polygon);
            if let Some(other) = previous
                && (other.x - g.x) * (pivot.x - g.x) <= 0.0
            {
                break;
            }
            // Gravity turns the stone about the pivot towards the side its centroid is on.
            let sign = if g.x > pivot.x { -1.0 } else { 1.0 };
            match self.pivot(&polygon, pivot, sign) {
                Some((turned, contact)) => {
                    polygon = turned;
                    previous = Some(pivot);
                    pivot = contact;
                }
                None => break,
            }
        }
        // The scan could in principle step over a thin overlap: keep the plain drop then.
        let bounds = Aabb::from_points(&polygon);
        self.gather(&bounds);
        if self.overlaps(&polygon) {
            polygon = dropped;
        }
        let bounds = Aabb::from_points(&polygon);
        let id = self.placed.len() as u32;
        for b in self.bucket_range(bounds.min.x, bounds.max.x) {
            let bucket = &mut self.buckets[b];
            bucket.push_back(id);
            if bucket.len() > BUCKET_DEPTH {
                bucket.pop_front();
            }
            self.bucket_top[b] = self.bucket_top[b].max(bounds.max.y);
        }
        self.cursor = bounds.max.x;
        self.placed.push(polygon);
        self.boxes.push(bounds);
        self.stamp.push(0);
    }
}

/// Runs the bed with the explicit method at its automatic step until the stones' kinetic
/// energy falls below `speed^2 / 2` per kilogram (e.g. 1 cm/s) or `max_time` s have passed;
/// returns the simulated time. The settling runs at negative times, before any vibration starts
/// (vibrations are zero before their `start >= 0`), as the CLI's fill does; the clock is at 0
/// and the stones at rest afterwards.
pub fn settle(bed: &mut Bed, speed: f64, max_time: f64) -> anyhow::Result<f64> {
    let h = bed.auto_dt.explicit;
    let mass: f64 = bed.world.bodies()[FIRST_STONE..].iter().map(|b| b.mass).sum();
    let threshold = 0.5 * mass * speed * speed;
    let mut integrator = Integrator::new(Method::Explicit, NewtonSettings::default());
    integrator.max_halvings = 2;
    let start = -(max_time + 1.0);
    bed.world.set_time(start);
    let steps_per_check = (0.005 / h).ceil() as usize;
    let mut time = 0.0;
    while time < max_time {
        for _ in 0..steps_per_check {
            integrator.step(&mut bed.world, h).context("settling")?;
        }
        time += steps_per_check as f64 * h;
        // At least 20 ms, so that the first compression of the deposit has happened.
        if time > 0.02 && bed.world.kinetic_energy() < threshold {
            break;
        }
    }
    bed.world.set_time(0.0);
    for state in &mut bed.world.states_mut()[FIRST_STONE..] {
        state.velocity = Vec2::ZERO;
        state.angular_velocity = 0.0;
    }
    bed.world.invalidate_contacts();
    Ok(time)
}

/// The same bed with its box fixed or vibrating from now on (`World::set_kind`: the walls stay
/// where they are, the stones keep their velocities, contacts and friction history).
pub fn rebox(bed: &Bed, vibration: Option<Vibration>) -> anyhow::Result<Bed> {
    let mut world = bed.world.clone();
    for wall in 0..FIRST_STONE {
        let kind = match vibration {
            Some(v) => BodyKind::Driven(Box::new(PrescribedMotion::vibrating(v))),
            None => BodyKind::Fixed,
        };
        world.set_kind(wall, kind);
    }
    world.detect_contacts();
    Ok(Bed {
        world,
        auto_dt: auto_steps(vibration.as_ref())?,
        ..bed.clone()
    })
}

/// Height of the bed above the floor, m: the mean, over columns one mean stone wide, of the
/// highest stone top in the column (the CLI's definition).
pub fn bed_height(world: &World, width: f64, mean_size: f64) -> f64 {
    let floor_y = world.states()[FLOOR].position.y + 0.5 * WALL_THICKNESS;
    let left = world.states()[FLOOR].position.x - 0.5 * width;
    let columns = ((width / mean_size).floor() as usize).max(1);
    let mut top = vec![0.0f64; columns];
    for i in FIRST_STONE..world.bodies().len() {
        let aabb = world.bodies()[i].shape.aabb(&world.pose(i));
        let c = ((0.5 * (aabb.min.x + aabb.max.x) - left) / width * columns as f64).floor();
        if c >= 0.0 && (c as usize) < columns {
            let t = &mut top[c as usize];
            *t = t.max(aabb.max.y - floor_y);
        }
    }
    top.iter().sum::<f64>() / columns as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The scene a user would write for a bed of `width` x `height`: the automatic steps and
    /// the material the bench computes without a scene must be the CLI's for it, bitwise.
    fn scene_text(width: f64, height: f64, vibration: Option<&Vibration>, integrator: &str) -> String {
        let sieves = SIEVES_MM.map(|s| s.to_string()).join(", ");
        let passing = PASSING_PERCENT.map(|p| p.to_string()).join(", ");
        let mut text = format!(
            r#"[simulation]
duration = 1.0
integrator = "{integrator}"

[[material]]
name = "granite"
density = {DENSITY:?}
thickness = {THICKNESS:?}
normal_stiffness = {NORMAL_STIFFNESS:e}
restitution = {RESTITUTION:?}
friction = {FRICTION:?}
tangential_stiffness = {TANGENTIAL_STIFFNESS:e}
sensitivity_depth = {SENSITIVITY_DEPTH:?}

[container]
width = {width:?}
height = {height:?}
wall_thickness = {WALL_THICKNESS:?}

[fill]
method = "lattice"
count = 10

[fill.grading]
sieves_mm = [{sieves}]
passing_percent = [{passing}]

[fill.shape]
vertices = [{}, {}]
elongation = [{:?}, {:?}]
irregularity = {IRREGULARITY:?}
convex = true
"#,
            VERTICES.0, VERTICES.1, ELONGATION.0, ELONGATION.1
        );
        if let Some(v) = vibration {
            text.push_str(&format!(
                "\n[container.vibration]\nmode = \"vertical\"\namplitude = {:?}\nfrequency = {:?}\nstart = {:?}\nramp = {:?}\n",
                v.amplitude.y, v.frequency, v.start, v.ramp
            ));
        }
        text
    }

    #[test]
    fn the_beds_steps_and_material_are_the_clis_for_the_same_scene() {
        for vibration in [None, Some(paper_vibration())] {
            let parse = |integrator| {
                scene::parse_scene(&scene_text(1.2, 0.6, vibration.as_ref(), integrator), "bed.toml").unwrap()
            };
            let (explicit, park) = (parse("explicit"), parse("park"));
            let stiffest = scene::stiffest_contact(&explicit).unwrap();
            let ours = auto_steps(vibration.as_ref()).unwrap();
            assert_eq!(
                ours,
                AutoSteps {
                    explicit: scene::auto_time_step(&explicit),
                    park: scene::auto_time_step(&park),
                    critical: stiffest.critical_step,
                    omega: stiffest.omega,
                }
            );
            assert_eq!(explicit.materials, [scene_material()]);
        }
        // The regimes differ: Park's step is 12 times larger in the fixed box.
        let (fixed, vibrated) = (
            auto_steps(None).unwrap(),
            auto_steps(Some(&paper_vibration())).unwrap(),
        );
        assert!(
            (fixed.park / vibrated.park - 12.0).abs() < 1e-9,
            "{fixed:?} {vibrated:?}"
        );
    }

    /// Largest depth of a vertex of one placed stone inside another, m.
    fn deepest_overlap(deposit: &Deposit) -> (f64, usize, usize) {
        let mut worst = (0.0, 0, 0);
        for i in 0..deposit.placed.len() {
            for j in 0..deposit.placed.len() {
                let (a, b) = (&deposit.boxes[i], &deposit.boxes[j]);
                if i == j || a.max.x < b.min.x || b.max.x < a.min.x || a.max.y < b.min.y || b.max.y < a.min.y
                {
                    continue;
                }
                let polygon = Polygon::try_new(deposit.placed[j].clone()).unwrap();
                for &p in &deposit.placed[i] {
                    if polygon.contains_point(p) {
                        let n = polygon.len();
                        let depth = (0..n)
                            .map(|k| {
                                let (a, b) = (polygon.vertex(k), polygon.vertex((k + 1) % n));
                                cross(b - a, p - a) / (b - a).length()
                            })
                            .fold(f64::INFINITY, f64::min);
                        if depth > worst.0 {
                            worst = (depth, i, j);
                        }
                    }
                }
            }
        }
        worst
    }

    fn square(x: f64, y: f64) -> Vec<Vec2> {
        vec![
            Vec2::new(x, y),
            Vec2::new(x + 1.0, y),
            Vec2::new(x + 1.0, y + 1.0),
            Vec2::new(x, y + 1.0),
        ]
    }

    #[test]
    fn exact_casts_and_overlaps_of_squares() {
        // A unit square 0.5 above another, shifted sideways: it falls exactly 0.5.
        let (t, point) = translation_limit(&square(0.3, 1.5), &square(0.0, 0.0), Vec2::NEG_Y);
        assert!((t - 0.5).abs() < 1e-12, "{t}");
        assert!((point.y - 1.0).abs() < 1e-12);
        // Moving away, or past it sideways, never touches.
        assert!(
            translation_limit(&square(0.3, 1.5), &square(0.0, 0.0), Vec2::Y)
                .0
                .is_infinite()
        );
        assert!(
            translation_limit(&square(2.5, 1.5), &square(0.0, 0.0), Vec2::NEG_Y)
                .0
                .is_infinite()
        );
        // Touching squares can separate but not approach.
        assert_eq!(
            translation_limit(&square(0.0, 1.0), &square(0.0, 0.0), Vec2::NEG_Y).0,
            0.0
        );
        assert!(
            translation_limit(&square(0.0, 1.0), &square(0.0, 0.0), Vec2::Y)
                .0
                .is_infinite()
        );
        assert!((overlap_depth(&square(0.0, 0.9), &square(0.0, 0.0)) - 0.1).abs() < 1e-12);
        assert!(overlap_depth(&square(0.0, 1.2), &square(0.0, 0.0)) < 0.0);
        let c = centroid(&square(2.0, 3.0));
        assert!((c - Vec2::new(2.5, 3.5)).length() < 1e-12);
    }

    #[test]
    fn deposit_leaves_no_overlap() {
        let generator = generator().unwrap();
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        let stones: Vec<Polygon> = (0..300)
            .map(|_| generator.generate(&mut rng).into_polygon())
            .collect();
        let largest = stones.iter().map(|p| p.bounding_radius()).fold(0.0, f64::max);
        let mut deposit = Deposit::new(1.0, largest);
        for s in &stones {
            deposit.place(s, &mut rng);
        }
        let (depth, i, j) = deepest_overlap(&deposit);
        assert!(depth < 1e-6, "stones {i} and {j} overlap by {depth} m");
    }
}
