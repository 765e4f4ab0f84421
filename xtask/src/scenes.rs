//! Scene builders shared by `cargo xtask validate` and `cargo xtask stability`: a block on a
//! floor (oscillator, incline, resting), a square dropped corner first, a stack of blocks, stones
//! bouncing in a closed box and a bed of stones settling in a box.
//!
//! All scenes are SI: lengths in m, masses in kg (`rho t A` with density `DENSITY` kg/m^3 and
//! thickness `THICKNESS` m), stiffnesses in N/m per contact. Fixed bodies (floors, walls) have
//! their top or inner faces at known coordinates, so penetrations and potential energies can be
//! read from the states directly. Every builder is deterministic (random scenes take a seed).

use anyhow::{Context, ensure};
use ballast_contact::{ContactMaterial, NormalDamping};
use ballast_geom::{GradingCurve, Polygon, Pose, ShapeParams, StoneGenerator, Vec2};
use ballast_integrate::{BodyDef, BodyKind, DetectionSettings, Evaluation, Material, World};

/// Density of every body, kg/m^3 (granite-like ballast).
pub const DENSITY: f64 = 2600.0;
/// Out-of-plane thickness of every body, m (mass per metre of thickness).
pub const THICKNESS: f64 = 1.0;
/// Gravity, m/s^2.
pub const G: f64 = 9.81;

/// Contact parameters of the single material of a scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactParams {
    /// Normal stiffness `k_n` per contact, N/m.
    pub normal_stiffness: f64,
    /// Normal damping (a dashpot or a restitution).
    pub normal_damping: NormalDamping,
    /// Coulomb coefficient (0: frictionless).
    pub friction: f64,
    /// Tangential stiffness `k_t`, N/m.
    pub tangential_stiffness: f64,
    /// Tangential damping `c_t`, N s/m.
    pub tangential_damping: f64,
    /// Depth of sensitivity `d`, m.
    pub sensitivity_depth: f64,
    /// Outward margin of the sensitivity cells as a fraction of `d` (0: elements appear only
    /// once a vertex is inside, as in the paper).
    pub margin_fraction: f64,
}

impl ContactParams {
    /// Elastic, frictionless, undamped contacts of stiffness `k_n` and depth of sensitivity `d`.
    pub fn elastic(normal_stiffness: f64, sensitivity_depth: f64) -> Self {
        Self {
            normal_stiffness,
            normal_damping: NormalDamping::Coefficient(0.0),
            friction: 0.0,
            tangential_stiffness: 0.0,
            tangential_damping: 0.0,
            sensitivity_depth,
            margin_fraction: 0.0,
        }
    }

    /// The world material with these contact parameters.
    pub fn material(&self) -> Material {
        Material {
            name: "validation".into(),
            density: DENSITY,
            thickness: THICKNESS,
            contact: ContactMaterial {
                normal_stiffness: self.normal_stiffness,
                normal_damping: self.normal_damping,
                friction: self.friction,
                tangential_stiffness: self.tangential_stiffness,
                tangential_damping: self.tangential_damping,
            },
            sensitivity_depth: self.sensitivity_depth,
        }
    }
}

/// Mass of a body of this shape, kg.
pub fn mass_of(shape: &Polygon) -> f64 {
    DENSITY * THICKNESS * shape.area()
}

/// An axis-aligned rectangle with its centre at `center`.
pub fn rectangle_at(center: Vec2, width: f64, height: f64) -> anyhow::Result<Polygon> {
    let shape = Polygon::rectangle(width, height).context("rectangle")?;
    Ok(shape.transformed(&Pose::new(center, 0.0)))
}

/// A fixed body.
pub fn fixed(shape: Polygon) -> BodyDef {
    BodyDef::new(shape, 0, BodyKind::Fixed)
}

/// A dynamic body starting with `velocity`.
pub fn dynamic(shape: Polygon, velocity: Vec2) -> BodyDef {
    BodyDef {
        velocity,
        ..BodyDef::new(shape, 0, BodyKind::Dynamic)
    }
}

/// A world with one material and gravity.
pub fn empty_world(contact: &ContactParams, gravity: Vec2) -> anyhow::Result<World> {
    let detection = DetectionSettings {
        margin_fraction: contact.margin_fraction,
        ..DetectionSettings::default()
    };
    World::new(vec![contact.material()], gravity, detection).context("world")
}

/// Adds a fixed floor, `length` long and 0.2 m thick, whose top face is the line `y = 0`.
pub fn add_floor(world: &mut World, length: f64) -> anyhow::Result<u32> {
    let floor = rectangle_at(Vec2::new(0.0, -0.1), length, 0.2)?;
    world.add_body(fixed(floor)).context("floor")
}

/// A rectangular block resting on a fixed floor (top face `y = 0`) on its two bottom corners.
#[derive(Debug, Clone)]
pub struct BlockOnFloor {
    /// The world (floor is body 0, the block body 1).
    pub world: World,
    /// Id of the block.
    pub block: u32,
    /// Mass of the block, kg.
    pub mass: f64,
    /// Static penetration of each corner under the normal component of gravity, m:
    /// `m g_n / (2 k_n)`.
    pub static_depth: f64,
    /// Frequency of the vertical mode on the two contacts, rad/s: `sqrt(2 k_n / m)`.
    pub omega: f64,
    /// Centroid height at static equilibrium, m.
    pub equilibrium_y: f64,
}

/// A `width` x `height` block on a 10 m floor under `gravity`, starting at rest with both bottom
/// corners `initial_depth` below the floor's top face.
pub fn block_on_floor(
    contact: &ContactParams,
    gravity: Vec2,
    width: f64,
    height: f64,
    initial_depth: f64,
) -> anyhow::Result<BlockOnFloor> {
    let mut world = empty_world(contact, gravity)?;
    add_floor(&mut world, 10.0)?;
    let shape = rectangle_at(Vec2::new(0.0, 0.5 * height - initial_depth), width, height)?;
    let mass = mass_of(&shape);
    let block = world.add_body(dynamic(shape, Vec2::ZERO))?;
    let static_depth = mass * (-gravity.y) / (2.0 * contact.normal_stiffness);
    Ok(BlockOnFloor {
        world,
        block,
        mass,
        static_depth,
        omega: (2.0 * contact.normal_stiffness / mass).sqrt(),
        equilibrium_y: 0.5 * height - static_depth,
    })
}

/// Depths of the corners of body `id` below the line `y = 0` that are currently below it, m.
pub fn corner_depths(world: &World, id: u32, buffer: &mut Vec<Vec2>) -> Vec<f64> {
    world.world_vertices(id as usize, buffer);
    buffer.iter().filter(|v| v.y < 0.0).map(|v| -v.y).collect()
}

/// A square dropped corner first (rotated by 45 degrees) onto a fixed floor without gravity.
#[derive(Debug, Clone)]
pub struct CornerDrop {
    /// The world (floor body 0, square body 1).
    pub world: World,
    /// Id of the square.
    pub stone: u32,
    /// Its mass, kg (the effective mass of the single contact: no lever arm, fixed floor).
    pub mass: f64,
    /// Undamped frequency of the contact, rad/s: `sqrt(k_n / m)`.
    pub omega0: f64,
    /// Distance from the centroid to the lowest corner, m.
    pub half_diagonal: f64,
}

/// A square of side `side`, corner down, `gap` m above a fixed floor, moving down at `speed` m/s
/// with zero gravity. The lowest corner lies on the vertical through the centroid, so the normal
/// force has no lever arm and the contact is a one-degree-of-freedom spring-dashpot.
pub fn corner_drop(contact: &ContactParams, side: f64, gap: f64, speed: f64) -> anyhow::Result<CornerDrop> {
    let mut world = empty_world(contact, Vec2::ZERO)?;
    add_floor(&mut world, 2.0)?;
    let r = side / std::f64::consts::SQRT_2;
    let y = gap + r;
    // Written out (not rotated) so the corner is exactly below the centroid.
    let shape = Polygon::try_new(vec![
        Vec2::new(0.0, y - r),
        Vec2::new(r, y),
        Vec2::new(0.0, y + r),
        Vec2::new(-r, y),
    ])
    .context("square")?;
    let mass = mass_of(&shape);
    let stone = world.add_body(dynamic(shape, Vec2::new(0.0, -speed)))?;
    Ok(CornerDrop {
        world,
        stone,
        mass,
        omega0: (contact.normal_stiffness / mass).sqrt(),
        half_diagonal: r,
    })
}

/// A stack of blocks on a fixed floor.
#[derive(Debug, Clone)]
pub struct Stack {
    /// The world (floor body 0, blocks 1..=n from the bottom).
    pub world: World,
    /// Mass of the lightest block, kg.
    pub lightest: f64,
    /// Smallest effective mass of a contact, kg: `m1 m2 / (m1 + m2)` over neighbouring blocks,
    /// and the bottom block's mass against the floor.
    pub smallest_effective_mass: f64,
}

/// `count` blocks of height `height`, alternately `width` and `0.8 width` wide (so every
/// interface has two clean vertex-edge contacts, not corner on corner), each interface starting
/// at `depth_factor` times its static penetration, the top block moving sideways at
/// `top_speed` m/s.
pub fn stack(
    contact: &ContactParams,
    count: usize,
    width: f64,
    height: f64,
    depth_factor: f64,
    top_speed: f64,
) -> anyhow::Result<Stack> {
    let mut world = empty_world(contact, Vec2::new(0.0, -G))?;
    add_floor(&mut world, 4.0)?;
    let widths: Vec<f64> = (0..count)
        .map(|i| if i % 2 == 0 { width } else { 0.8 * width })
        .collect();
    let masses: Vec<f64> = widths.iter().map(|w| DENSITY * THICKNESS * w * height).collect();
    let mut bottom = 0.0;
    for i in 0..count {
        // Interface below block i carries the weight of blocks i.. on two contacts.
        let load: f64 = masses[i..].iter().sum::<f64>() * G;
        let depth = depth_factor * load / (2.0 * contact.normal_stiffness);
        bottom -= depth;
        let shape = rectangle_at(Vec2::new(0.0, bottom + 0.5 * height), widths[i], height)?;
        let velocity = if i + 1 == count {
            Vec2::new(top_speed, 0.0)
        } else {
            Vec2::ZERO
        };
        world.add_body(dynamic(shape, velocity))?;
        bottom += height;
    }
    let smallest_effective_mass = masses
        .windows(2)
        .map(|w| w[0] * w[1] / (w[0] + w[1]))
        .chain(masses.first().copied())
        .fold(f64::INFINITY, f64::min);
    Ok(Stack {
        world,
        lightest: masses.iter().copied().fold(f64::INFINITY, f64::min),
        smallest_effective_mass,
    })
}

/// Inner size of a closed box and its four fixed walls (thickness 0.1 m), inner floor at `y = 0`,
/// inner walls at `x = 0` and `x = width`, ceiling at `y = height`.
pub fn add_closed_box(world: &mut World, width: f64, height: f64) -> anyhow::Result<()> {
    let t = 0.1;
    // The floor and ceiling span the full outer width; the side walls fit between them, so no
    // two walls overlap.
    let walls = [
        rectangle_at(Vec2::new(0.5 * width, -0.5 * t), width + 2.0 * t, t)?,
        rectangle_at(Vec2::new(0.5 * width, height + 0.5 * t), width + 2.0 * t, t)?,
        rectangle_at(Vec2::new(-0.5 * t, 0.5 * height), t, height)?,
        rectangle_at(Vec2::new(width + 0.5 * t, 0.5 * height), t, height)?,
    ];
    for wall in walls {
        world.add_body(fixed(wall)).context("wall")?;
    }
    Ok(())
}

/// Stones of the grading 25-50 mm (sieve sizes; half the mass below 38 mm), convex, 5 to 10
/// vertices, elongation 1 to 1.6, from `seed`.
pub fn stones(count: usize, seed: u64) -> anyhow::Result<Vec<Polygon>> {
    let grading =
        GradingCurve::try_new(vec![0.025, 0.038, 0.05], vec![0.0, 50.0, 100.0]).context("grading")?;
    let shape = ShapeParams::try_new(5..=10, 1.0..=1.6, 0.5, true).context("shape")?;
    Ok(StoneGenerator::new(grading, shape)
        .generate_sample(count, seed)
        .into_iter()
        .map(|s| s.into_polygon())
        .collect())
}

/// Stones in a closed box, placed on a grid.
#[derive(Debug, Clone)]
pub struct StonesInBox {
    /// The world (walls are bodies 0..4, stones after).
    pub world: World,
    /// Smallest effective mass of a stone-stone contact, kg: `m1 m2 / (m1 + m2)` of the two
    /// lightest stones.
    pub smallest_effective_mass: f64,
    /// Inner width and height of the box, m.
    pub size: Vec2,
}

/// `count` stones on a grid of square cells in a closed box `width` wide, rows from the floor
/// up, each stone with a random velocity of magnitude up to `speed` (from `seed`) and random
/// spin up to `speed / 0.02` rad/s. The box is as tall as the grid plus `headroom` m.
pub fn stones_in_box(
    contact: &ContactParams,
    gravity: Vec2,
    count: usize,
    width: f64,
    headroom: f64,
    speed: f64,
    seed: u64,
) -> anyhow::Result<StonesInBox> {
    use rand::{RngExt, SeedableRng};
    let shapes = stones(count, seed)?;
    let cell = shapes
        .iter()
        .map(|s| 2.0 * s.bounding_radius())
        .fold(0.0, f64::max)
        + 0.002;
    let columns = ((width / cell).floor() as usize).max(1);
    let rows = count.div_ceil(columns);
    let height = rows as f64 * cell + headroom;
    ensure!(columns as f64 * cell <= width, "box too narrow");
    let mut world = empty_world(contact, gravity)?;
    add_closed_box(&mut world, width, height)?;
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed ^ 0x5eed_ba11);
    let mut masses = Vec::with_capacity(count);
    let margin = 0.5 * (width - columns as f64 * cell);
    for (i, shape) in shapes.into_iter().enumerate() {
        let (row, column) = (i / columns, i % columns);
        let center = Vec2::new(margin + (column as f64 + 0.5) * cell, (row as f64 + 0.5) * cell);
        let placed = shape.transformed(&Pose::new(center, 0.0));
        masses.push(mass_of(&placed));
        let direction = rng.random_range(0.0..std::f64::consts::TAU);
        let magnitude = speed * rng.random_range(0.0..1.0);
        let spin = speed / 0.02 * rng.random_range(-1.0..1.0);
        let mut def = dynamic(placed, magnitude * Vec2::from_angle(direction));
        def.angular_velocity = spin;
        world.add_body(def)?;
    }
    masses.sort_by(f64::total_cmp);
    let smallest_effective_mass = if masses.len() >= 2 {
        masses[0] * masses[1] / (masses[0] + masses[1])
    } else {
        masses.first().copied().unwrap_or(0.0)
    };
    Ok(StonesInBox {
        world,
        smallest_effective_mass,
        size: Vec2::new(width, height),
    })
}

/// `count` stones at rest packed in rows in a closed box `width` wide: each row is filled left
/// to right by the stones' own boxes with `gap` m between them, rows `gap` apart, the first on
/// the floor; the box is as tall as the rows plus `headroom`. Denser than [`stones_in_box`]'s
/// grid, so a settling bed falls only a few centimetres.
pub fn stone_bed(
    contact: &ContactParams,
    count: usize,
    width: f64,
    gap: f64,
    headroom: f64,
    seed: u64,
) -> anyhow::Result<StonesInBox> {
    let shapes = stones(count, seed)?;
    let mut placed = Vec::with_capacity(count);
    let (mut x, mut y, mut row_height) = (gap, gap, 0.0_f64);
    for shape in shapes {
        let b = shape.aabb(&Pose::new(Vec2::ZERO, 0.0));
        let size = b.size();
        ensure!(size.x + 2.0 * gap <= width, "box narrower than a stone");
        if x + size.x + gap > width {
            x = gap;
            y += row_height + gap;
            row_height = 0.0;
        }
        placed.push(shape.transformed(&Pose::new(Vec2::new(x - b.min.x, y - b.min.y), 0.0)));
        x += size.x + gap;
        row_height = row_height.max(size.y);
    }
    let height = y + row_height + headroom;
    let mut world = empty_world(contact, Vec2::new(0.0, -G))?;
    add_closed_box(&mut world, width, height)?;
    let mut masses = Vec::with_capacity(count);
    for shape in placed {
        masses.push(mass_of(&shape));
        world.add_body(dynamic(shape, Vec2::ZERO))?;
    }
    masses.sort_by(f64::total_cmp);
    let smallest_effective_mass = match masses.as_slice() {
        [a, b, ..] => a * b / (a + b),
        [a] => *a,
        [] => 0.0,
    };
    Ok(StonesInBox {
        world,
        smallest_effective_mass,
        size: Vec2::new(width, height),
    })
}

/// Total mechanical energy, J: kinetic plus potential in gravity (zero at the origin, which the
/// scenes put on the floor) plus the elastic energy of the contact springs, evaluated at the
/// current states (`buffer` is reused; `h` is the step over which friction springs would
/// accumulate, which only matters with friction).
pub fn mechanical_energy(world: &World, h: f64, buffer: &mut Evaluation) -> f64 {
    world.evaluate(
        world.states(),
        world.time(),
        h,
        ballast_integrate::Jacobians::ForcesOnly,
        buffer,
    );
    world.kinetic_energy() + world.potential_energy() + world.elastic_energy(buffer)
}
