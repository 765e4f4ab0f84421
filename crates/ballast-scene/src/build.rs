//! From a validated [`Scene`] to a [`World`]: materials, the box, explicit bodies, generated
//! stones placed by one of the two filling methods, and sleepers placed on the settled bed.
//!
//! Body numbering. The world holds the box walls first (they have no scene id), then explicit
//! bodies, then stones, then sleepers (added after the bed has settled). Scene ids (the ids in
//! every output file) are: explicit bodies `0..`, sleepers next, generated stones last;
//! [`BodyIds`] maps between the two.

use crate::scene::{self, Drive, FillMethod, Scene, SleeperDrive};
use ballast_geom::{GradingCurve, Polygon, Pose, ShapeParams, StoneGenerator, Vec2};
use ballast_integrate::{
    BodyDef, BodyKind, DetectionSettings, Integrator, JacobianMode, Material, Method, NewtonSettings,
    PrescribedMotion, Vibration, World,
};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use thiserror::Error;

/// Failures of building a world from a valid scene (inconsistent combinations the validator
/// cannot see without generating the stones).
#[derive(Debug, Error)]
pub enum BuildError {
    /// The simulator refused a material or body.
    #[error("{0}")]
    World(#[from] ballast_integrate::WorldError),
    /// The grading or shape cannot drive the stone generator.
    #[error("key `fill`: {0}")]
    Fill(String),
}

/// What each world body is in the scene (written in lower case in `shapes.csv`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// A wall of the box (no scene id).
    Wall,
    /// An explicit `[[body]]`.
    Explicit,
    /// A generated stone.
    Stone,
    /// A `[[sleeper]]`.
    Sleeper,
}

/// Mapping between world indices and scene ids.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct BodyIds {
    /// Scene id of each world body (`None` for walls).
    pub scene_of_world: Vec<Option<u32>>,
    /// Role of each world body.
    pub role: Vec<Role>,
}

impl BodyIds {
    fn push(&mut self, scene_id: Option<u32>, role: Role) {
        self.scene_of_world.push(scene_id);
        self.role.push(role);
    }

    /// World index of scene id `id`.
    pub fn world_of_scene(&self, id: u32) -> Option<usize> {
        self.scene_of_world.iter().position(|s| *s == Some(id))
    }

    /// World indices of the stones.
    pub fn stones(&self) -> impl Iterator<Item = usize> + '_ {
        self.role
            .iter()
            .enumerate()
            .filter(|(_, r)| **r == Role::Stone)
            .map(|(i, _)| i)
    }
}

/// The world of a scene and how its bodies are numbered.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Built {
    /// The world.
    pub world: World,
    /// Numbering.
    pub ids: BodyIds,
    /// Rest position of the box floor's top-left inner corner (the box origin), m.
    pub box_origin: Vec2,
    /// World index of the floor, if there is a box.
    pub floor: Option<usize>,
}

/// Halvings of a failed step that `ballast run` tries before it stops on the fault (a step of
/// `h` is retried at `h/2`, `h/4`, `h/8`; the retries are counted in `summary.json`).
pub const RETRY_HALVINGS: u32 = ballast_integrate::DEFAULT_MAX_HALVINGS;

/// The integration method of a scene's main phase.
pub fn method_of(scene: &Scene) -> Method {
    method(scene.simulation.integrator, scene.simulation.jacobian)
}

/// The integration method of a scene's fill (`[fill] integrator`, `jacobian`; the main
/// phase's without a fill).
pub fn fill_method_of(scene: &Scene) -> Method {
    scene
        .fill
        .as_ref()
        .map_or(method_of(scene), |fill| method(fill.integrator, fill.jacobian))
}

fn method(integrator: scene::Integrator, jacobian: scene::Jacobian) -> Method {
    match integrator {
        scene::Integrator::Explicit => Method::Explicit,
        scene::Integrator::Park => Method::Park(match jacobian {
            scene::Jacobian::Block => JacobianMode::Block,
            scene::Jacobian::Full => JacobianMode::Full,
            scene::Jacobian::Krylov => JacobianMode::Krylov,
            scene::Jacobian::None => JacobianMode::None,
        }),
    }
}

/// Newton settings of a scene: the scene's residual tolerance is a fraction of each body's
/// external load (for a free stone, a fraction of g).
pub fn newton_of(scene: &Scene) -> NewtonSettings {
    NewtonSettings {
        residual_tolerance: scene.simulation.newton_tolerance,
        increment_tolerance: scene.simulation.newton_increment_tolerance,
        max_iterations: scene.simulation.max_newton_iterations,
        ..NewtonSettings::default()
    }
}

/// The integrator `ballast run` steps a scene with: its method and Newton settings, and
/// [`RETRY_HALVINGS`] retries of a failed step.
pub fn integrator_of(scene: &Scene) -> Integrator {
    integrator_with(method_of(scene), scene)
}

/// [`integrator_of`] for the fill, with the fill's method.
pub fn fill_integrator_of(scene: &Scene) -> Integrator {
    integrator_with(fill_method_of(scene), scene)
}

fn integrator_with(method: Method, scene: &Scene) -> Integrator {
    let mut integrator = Integrator::new(method, newton_of(scene));
    integrator.max_halvings = scene.simulation.max_halvings;
    integrator.adaptive = scene.simulation.step_control == scene::StepControl::Adaptive;
    integrator
}

/// The density scaling the world starts with: the fill's when there is one, else the scene's.
pub fn fill_density_scaling_of(scene: &Scene) -> f64 {
    scene
        .fill
        .as_ref()
        .map_or(scene.simulation.density_scaling, |fill| fill.density_scaling)
}

/// The step of a scene's fill (`[fill] dt`; the main phase's without a fill), s.
pub fn fill_step_of(scene: &Scene) -> f64 {
    scene.fill.as_ref().map_or(scene.simulation.dt, |fill| fill.dt)
}

/// The step the dashpots are fitted to under `method` stepping at `dt`
/// (`World::fit_dashpots_to_step`): `dt` for the explicit method, whose impacts depend on it,
/// none for Park.
pub fn dashpot_step_for(method: Method, dt: f64) -> Option<f64> {
    (method == Method::Explicit).then_some(dt)
}

/// Switches `world` from the fill's settings to the main phase's (detection margin of the
/// main method, density scaling, dashpots fitted to its step) when the fill had its own;
/// returns the main phase's integrator when its method differs from the fill's.
pub fn main_phase_settings(world: &mut ballast_integrate::World, scene: &Scene) -> Option<Integrator> {
    if world.density_scaling() != scene.simulation.density_scaling {
        world.set_density_scaling(scene.simulation.density_scaling);
    }
    let dashpot_step = dashpot_step_for(method_of(scene), scene.simulation.dt);
    if world.dashpot_step() != dashpot_step {
        world.fit_dashpots_to_step(dashpot_step);
    }
    (fill_method_of(scene) != method_of(scene)).then(|| {
        detect_for(world, method_of(scene));
        integrator_of(scene)
    })
}

/// Makes `world` detect as `method` does (Park with its outward margin), keeping the other
/// detection settings.
pub fn detect_for(world: &mut ballast_integrate::World, method: Method) {
    let current = world.detection_settings();
    let wanted = DetectionSettings {
        margin_fraction: DetectionSettings::for_method(method).margin_fraction,
        ..current
    };
    if wanted != current {
        world.set_detection_settings(wanted);
    }
}

/// Converts a scene vibration into the simulator's.
pub fn vibration_of(v: &scene::Vibration) -> Vibration {
    v.to_simulator()
}

fn motion_of(m: &scene::Motion) -> PrescribedMotion {
    match m {
        scene::Motion::Constant {
            velocity,
            angular_velocity,
        } => PrescribedMotion {
            base: Pose::default(),
            velocity: *velocity,
            angular_velocity: *angular_velocity,
            vibration: None,
        },
        scene::Motion::Vibration(v) => PrescribedMotion::vibrating(vibration_of(v)),
    }
}

/// The simulator's material table of the scene.
pub fn materials_of(scene: &Scene) -> Vec<Material> {
    scene
        .materials
        .iter()
        .map(scene::Material::to_simulator)
        .collect()
}

fn def(shape: Polygon, material: usize, kind: BodyKind) -> BodyDef {
    BodyDef::new(shape, material, kind)
}

/// Builds the world up to (not including) the settling of the fill: walls, explicit bodies and
/// the initial placement of the stones. Sleepers are added by [`place_sleepers`] once the bed
/// has settled.
pub fn build(scene: &Scene) -> Result<Built, BuildError> {
    // The world starts with the fill (when there is one) and detects as its method does.
    let detection = DetectionSettings::for_method(fill_method_of(scene));
    let mut world = World::new(materials_of(scene), scene.simulation.gravity, detection)?;
    // ... and with the fill's inertia (`[fill] density_scaling`, the main phase's is set when it
    // starts: `main_phase_settings`).
    world.set_density_scaling(fill_density_scaling_of(scene));
    // ... and with dashpots fitted to the fill's explicit step.
    world.fit_dashpots_to_step(dashpot_step_for(fill_method_of(scene), fill_step_of(scene)));
    let mut ids = BodyIds::default();
    let mut floor = None;
    let mut box_origin = Vec2::ZERO;
    if let Some(container) = &scene.container {
        box_origin = Vec2::ZERO;
        let stack_height = scene
            .fill
            .as_ref()
            .map_or(0.0, |f| initial_stack_height(scene, f));
        for wall in &container.walls {
            // Side walls are extended upwards when the initial stone column is taller than the
            // box, so stones released above it fall in rather than over.
            let mut shape = wall.shape.transformed(&Pose::new(wall.position, 0.0));
            if wall.name != "floor" && stack_height > container.height {
                let extra = stack_height - container.height + container.wall_thickness;
                let vs: Vec<Vec2> = shape
                    .vertices()
                    .iter()
                    .map(|v| {
                        if v.y > 0.5 * container.height {
                            Vec2::new(v.x, v.y + extra)
                        } else {
                            *v
                        }
                    })
                    .collect();
                shape = Polygon::try_new(vs).expect("stretching a rectangle keeps it valid");
            }
            let kind = match &container.vibration {
                Some(v) => BodyKind::Driven(Box::new(PrescribedMotion::vibrating(vibration_of(v)))),
                None => BodyKind::Fixed,
            };
            let id = world.add_body(def(shape, container.material, kind))?;
            if wall.name == "floor" {
                floor = Some(id as usize);
            }
            ids.push(None, Role::Wall);
        }
    }
    for body in &scene.bodies {
        let kind = match &body.drive {
            Drive::Free { .. } => BodyKind::Dynamic,
            Drive::Fixed => BodyKind::Fixed,
            Drive::Prescribed(m) => BodyKind::Driven(Box::new(motion_of(m))),
        };
        let mut d = def(
            body.shape.transformed(&Pose::new(body.position, 0.0)),
            body.material,
            kind,
        );
        d.velocity = body.velocity;
        d.angular_velocity = body.angular_velocity;
        if let Drive::Free { force } = body.drive {
            d.applied_force = force;
        }
        world.add_body(d)?;
        ids.push(Some(body.id as u32), Role::Explicit);
    }
    let mut built = Built {
        world,
        ids,
        box_origin,
        floor,
    };
    if let Some(fill) = &scene.fill {
        let count = match fill.target {
            scene::FillTarget::Count(n) => n,
            scene::FillTarget::Height(_) => fill.estimated_count.max(1),
        };
        add_stones(scene, &mut built, count, 0.0)?;
    }
    Ok(built)
}

/// The stone generator of the fill.
fn generator(fill: &scene::Fill) -> Result<StoneGenerator, BuildError> {
    let curve = GradingCurve::try_new(
        fill.grading.sieves.clone(),
        fill.grading.passing.iter().map(|p| 100.0 * p).collect(),
    )
    .map_err(|e| BuildError::Fill(e.to_string()))?;
    let shape = ShapeParams::try_new(
        fill.shape.min_vertices..=fill.shape.max_vertices,
        fill.shape.min_elongation..=fill.shape.max_elongation,
        fill.shape.irregularity,
        fill.shape.convex,
    )
    .map_err(|e| BuildError::Fill(e.to_string()))?;
    Ok(StoneGenerator::new(curve, shape))
}

/// Stones of a fill, generated in order from the scene's seed and the number already placed.
fn generate(
    scene: &Scene,
    fill: &scene::Fill,
    count: usize,
    placed: u64,
) -> Result<Vec<ballast_geom::Stone>, BuildError> {
    let generator = generator(fill)?;
    let mut rng = Pcg64Mcg::seed_from_u64(scene.simulation.seed ^ placed.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    Ok((0..count).map(|_| generator.generate(&mut rng)).collect())
}

/// Shelf packing of circles of the given radii into rows of `width`: centre (x, y) of each,
/// rows stacked upwards from 0, with a small gap. Returns the centres and the stack height.
fn shelf_pack(radii: &[f64], width: f64, gap: f64) -> (Vec<Vec2>, f64) {
    let mut centres = Vec::with_capacity(radii.len());
    let (mut x, mut row_bottom, mut row_height) = (0.0, 0.0, 0.0f64);
    for &r in radii {
        let d = 2.0 * r + gap;
        if x + d > width && x > 0.0 {
            row_bottom += row_height;
            x = 0.0;
            row_height = 0.0;
        }
        centres.push(Vec2::new(x + 0.5 * d, row_bottom + 0.5 * d));
        x += d;
        row_height = row_height.max(d);
    }
    (centres, row_bottom + row_height)
}

pub(crate) fn initial_stack_height(scene: &Scene, fill: &scene::Fill) -> f64 {
    let width = scene.container.as_ref().map_or(1.0, |c| c.width);
    let count = match fill.target {
        scene::FillTarget::Count(n) => n,
        scene::FillTarget::Height(_) => fill.estimated_count.max(1),
    };
    match generate(scene, fill, count, 0) {
        Ok(stones) => {
            let radii: Vec<f64> = stones.iter().map(|s| s.polygon().bounding_radius()).collect();
            let spread = if fill.method == FillMethod::Rain { 1.6 } else { 1.0 };
            spread * shelf_pack(&radii, width, 0.1 * fill.grading.smallest()).1 + fill.grading.largest()
        }
        Err(_) => 0.0,
    }
}

/// Adds `count` stones above height `above` (m, box frame), shelf-packed in rows by their
/// circle hulls with random orientations: evenly spaced ("lattice"), or with the spare room of
/// each row spread at random between the stones, random vertical offsets and random downward
/// speeds, so that they arrive as a rain of layers ("rain"). Deterministic for the scene's seed
/// and the number of stones already placed.
pub fn add_stones(scene: &Scene, built: &mut Built, count: usize, above: f64) -> Result<(), BuildError> {
    let Some(fill) = &scene.fill else { return Ok(()) };
    let placed = built.ids.stones().count() as u64;
    let stones = generate(scene, fill, count, placed)?;
    let mut rng = Pcg64Mcg::seed_from_u64(
        scene.simulation.seed.wrapping_add(1) ^ placed.wrapping_mul(0xD1B5_4A32_D192_ED03),
    );
    let width = scene.container.as_ref().map_or(1.0, |c| c.width);
    let gap = 0.1 * fill.grading.smallest();
    let radii: Vec<f64> = stones.iter().map(|s| s.polygon().bounding_radius()).collect();
    let (centres, _) = shelf_pack(&radii, width, gap);
    let first_scene_id = scene.first_stone_id() as u32 + placed as u32;
    built.world.reserve_bodies(stones.len());
    for (k, (stone, mut centre)) in stones.iter().zip(centres).enumerate() {
        let r = radii[k];
        let angle = rng.random_range(0.0..std::f64::consts::TAU);
        let mut velocity = Vec2::ZERO;
        if fill.method == FillMethod::Rain {
            // Rows are spread 1.6 times further apart and each stone is lifted by up to 0.6 of
            // its radius in the room that makes: layers that do not touch, arriving one by one.
            let slack = 0.5 * gap;
            centre.x += rng.random_range(-slack..=slack);
            centre.y = 1.6 * centre.y + rng.random_range(0.0..=0.6 * r);
            velocity = Vec2::new(rng.random_range(-0.05..0.05), -rng.random_range(0.2..0.6));
        }
        centre.x = centre.x.clamp(r + 0.5 * gap, width - r - 0.5 * gap);
        let position = built.box_origin + Vec2::new(centre.x, above + gap + centre.y);
        let shape = stone.polygon().transformed(&Pose::new(position, angle));
        let mut d = def(shape, fill.material, BodyKind::Dynamic);
        d.velocity = velocity;
        built.world.add_body(d)?;
        built.ids.push(Some(first_scene_id + k as u32), Role::Stone);
    }
    Ok(())
}

/// Current y of the top of the box floor (it moves with a vibrating box), m.
pub fn floor_level(built: &Built) -> f64 {
    built.floor.map_or(built.box_origin.y, |f| {
        built.box_origin.y + built.world.states()[f].position.y - rest_floor_y(built)
    })
}

fn rest_floor_y(built: &Built) -> f64 {
    built.floor.map_or(0.0, |f| match &built.world.bodies()[f].kind {
        BodyKind::Driven(m) => m.base.position.y,
        _ => built.world.states()[f].position.y,
    })
}

/// Current x of the inner face of the left wall (it moves with a vibrating box), m.
pub fn box_x(built: &Built) -> f64 {
    built.floor.map_or(built.box_origin.x, |f| {
        let rest = match &built.world.bodies()[f].kind {
            BodyKind::Driven(m) => m.base.position.x,
            _ => built.world.states()[f].position.x,
        };
        built.box_origin.x + built.world.states()[f].position.x - rest
    })
}

/// Places the sleepers on top of the bed (1 mm above the highest stone under each footprint)
/// and adds them to the world.
pub fn place_sleepers(scene: &Scene, built: &mut Built) -> Result<(), BuildError> {
    for sleeper in &scene.sleepers {
        let (x0, x1) = (sleeper.x - 0.5 * sleeper.width, sleeper.x + 0.5 * sleeper.width);
        let mut top = floor_level(built);
        for i in built.ids.stones() {
            let aabb = built.world.bodies()[i].shape.aabb(&built.world.pose(i));
            if aabb.max.x > x0 && aabb.min.x < x1 {
                top = top.max(aabb.max.y);
            }
        }
        let centre = Vec2::new(box_x(built) + sleeper.x, top + 1e-3 + 0.5 * sleeper.height);
        let shape = sleeper.shape.transformed(&Pose::new(centre, 0.0));
        let mut d = def(shape, sleeper.material, BodyKind::Dynamic);
        match &sleeper.drive {
            SleeperDrive::Free { load, exciter, .. } => {
                d.applied_force = Vec2::new(0.0, -load);
                d.exciter = exciter.as_ref().map(vibration_of);
            }
            SleeperDrive::Prescribed(m) => d.kind = BodyKind::Driven(Box::new(motion_of(m))),
        }
        let id = built.world.add_body(d)? as usize;
        if let SleeperDrive::Free { load_cycle, .. } = &sleeper.drive {
            built.world.set_load_cycle(id, *load_cycle);
            built.world.set_guidance(id, sleeper.guidance.to_simulator());
        }
        built.ids.push(Some(sleeper.id as u32), Role::Sleeper);
    }
    Ok(())
}
