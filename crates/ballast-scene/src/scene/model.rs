//! The validated scene: plain structs with every default resolved, every material reference
//! resolved to an index into [`Scene::materials`], every polygon validated. The simulator
//! builder reads these and nothing else.
//!
//! Frames and units: SI throughout. The box interior is `0 <= x <= width`, `0 <= y <= height`
//! (floor surface at `y = 0`, open at the top); gravity points along `-y` by default.
//!
//! Body ids: explicit `[[body]]` entries are `0 .. bodies.len()` in file order, sleepers follow
//! (`bodies.len() ..`), generated stones come last ([`Scene::first_stone_id`]). Walls of the box
//! are not numbered bodies.

use ballast_contact::{ContactMaterial, NormalDamping};
use ballast_geom::{Polygon, Vec2};
use serde::Deserialize;

/// A validated scene.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The optional top-level `description`.
    pub description: Option<String>,
    /// `[simulation]`.
    pub simulation: Simulation,
    /// `[output]` (all defaults when the section is absent).
    pub output: Output,
    /// `[[material]]`, in file order; everything else refers to these by index.
    pub materials: Vec<Material>,
    /// `[container]`, if any.
    pub container: Option<Container>,
    /// `[[body]]`, in file order; `bodies[i].id == i`.
    pub bodies: Vec<Body>,
    /// `[fill]`, if any.
    pub fill: Option<Fill>,
    /// `[[sleeper]]`, in file order.
    pub sleepers: Vec<Sleeper>,
    /// Things that are allowed but probably not meant, one line each, for `ballast check`.
    pub warnings: Vec<String>,
}

impl Scene {
    /// Id of the first generated stone: after the explicit bodies and the sleepers.
    pub fn first_stone_id(&self) -> usize {
        self.bodies.len() + self.sleepers.len()
    }

    /// Number of bodies with ids known before filling: explicit bodies, sleepers, and the
    /// stones of a fill by `count` (`None` when the fill is by target height, whose stone count
    /// is only known once it has run).
    pub fn known_body_count(&self) -> Option<usize> {
        let stones = match &self.fill {
            None => 0,
            Some(fill) => match fill.target {
                FillTarget::Count(n) => n,
                FillTarget::Height(_) => return None,
            },
        };
        Some(self.first_stone_id() + stones)
    }
}

/// Time integration method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Integrator {
    /// Park's stiffly stable implicit method with Newton iterations (the paper's method).
    Park,
    /// Explicit symplectic (semi-implicit) Euler, conditionally stable: see
    /// [`crate::scene::explicit_stability_limit`].
    Explicit,
}

/// What happens after a step had to be retried as halves (`[simulation] step_control`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum StepControl {
    /// The next step is the whole `dt` again (default).
    #[default]
    Retry,
    /// The step stays subdivided until it has gone calmly, then coarsens again, never beyond
    /// `dt` (`ballast_integrate::StepControl`).
    Adaptive,
}

/// Which Jacobian of the contact forces Newton uses with [`Integrator::Park`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Jacobian {
    /// Block-diagonal: each body's own 3x3 blocks only (the paper's simplification).
    Block,
    /// The full sparse Jacobian, with the coupling blocks between bodies in contact.
    Full,
    /// The full Jacobian matrix-free, solved by BiCGSTAB preconditioned by the block diagonal.
    Krylov,
    /// No contact Jacobian (mass matrix only: a fixed-point iteration).
    None,
}

impl Jacobian {
    /// Its name in a scene file (`jacobian = "..."`).
    pub fn name(self) -> &'static str {
        match self {
            Jacobian::Block => "block",
            Jacobian::Full => "full",
            Jacobian::Krylov => "krylov",
            Jacobian::None => "none",
        }
    }
}

/// `[simulation]`, resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct Simulation {
    /// Simulated time after filling, s (> 0).
    pub duration: f64,
    /// Time step, s (> 0): the given one, or the derived one when `dt = "auto"`.
    pub dt: f64,
    /// Whether `dt` was derived (`dt = "auto"` or absent).
    pub dt_is_auto: bool,
    /// Integration method (default Park).
    pub integrator: Integrator,
    /// Newton Jacobian (default block).
    pub jacobian: Jacobian,
    /// Gravity, m/s^2 (default `[0, -9.81]`).
    pub gravity: Vec2,
    /// Seed of every random choice (default 0).
    pub seed: u64,
    /// Worker threads, 0 = all cores (default 0).
    pub threads: usize,
    /// Newton stops when the largest residual, as an acceleration (force over mass; torque over
    /// inertia times the bounding radius), is below this, m/s^2 (default 1e-3) ...
    pub newton_tolerance: f64,
    /// ... and the largest position increment of the last iteration (angle increments times the
    /// bounding radius) is below this, m (default 1e-9).
    pub newton_increment_tolerance: f64,
    /// Iteration cap per step (default 50); a step that does not converge is a fault.
    pub max_newton_iterations: usize,
    /// Density (mass) scaling `s >= 1` for quasi-static loading (default 1: none): the inertia
    /// of every dynamic body is `s` times its mass in Newton's law, its weight and loads are not
    /// (`ballast_integrate::World::set_density_scaling`).
    pub density_scaling: f64,
    /// What follows a retried step (default [`StepControl::Retry`]).
    pub step_control: StepControl,
    /// How many times a step may be halved (default 3: down to `dt / 8`; at most 20).
    pub max_halvings: u32,
}

/// What the particles are coloured by in frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ColorBy {
    /// Speed of the centroid.
    Velocity,
    /// Sum of the contact force magnitudes on the body ("contact power factor").
    Force,
}

/// `[output]`, resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct Output {
    /// Time between samples, s (default `duration / 100`).
    pub every: f64,
    /// Write PNG frames at each sample (default false).
    pub frames: bool,
    /// Colouring of frames (default velocity).
    pub color: ColorBy,
    /// Body ids whose trajectories are written (default none), in the order given, no repeats.
    pub track: Vec<usize>,
    /// Write VTK files at each sample (default false).
    pub vtk: bool,
    /// Side of the square window of local porosity, m (default 3 mean stone sizes).
    pub porosity_window: f64,
    /// Write an animated GIF of the frames (default false).
    pub gif: bool,
    /// Width of the GIF, px (default [`Output::DEFAULT_GIF_WIDTH`]); frames are scaled down.
    pub gif_width: u32,
    /// Every how many frames one goes into the GIF (default 1: all).
    pub gif_frame_step: usize,
    /// Colours of the GIF's one palette (default [`Output::DEFAULT_GIF_COLORS`]).
    pub gif_colors: u32,
    /// Most bytes of output a run may be expected to write, B (default
    /// [`Output::DEFAULT_MAX_BYTES`]): `ballast run` refuses a scene whose estimate is larger.
    pub max_bytes: f64,
}

impl Output {
    /// Default `gif_width`, px.
    pub const DEFAULT_GIF_WIDTH: u32 = 560;
    /// Default `max_bytes`: 2 GB.
    pub const DEFAULT_MAX_BYTES: f64 = 2e9;
    /// Default `gif_colors`.
    pub const DEFAULT_GIF_COLORS: u32 = 64;
    /// Allowed `gif_width`, px.
    pub const GIF_WIDTH_RANGE: (u32, u32) = (64, 4096);
    /// Allowed `gif_colors` (one palette entry is kept for transparency).
    pub const GIF_COLORS_RANGE: (u32, u32) = (2, 255);
}

/// One `[[material]]`, resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct Material {
    /// Unique name.
    pub name: String,
    /// Density, kg/m^3 (> 0).
    pub density: f64,
    /// Out-of-plane thickness of bodies of this material, m (> 0, default 1): mass is
    /// `density * thickness * area`.
    pub thickness: f64,
    /// Normal stiffness `k_n` of one vertex-edge contact, N/m (> 0; per contact, does not
    /// scale with thickness).
    pub normal_stiffness: f64,
    /// Normal damping: a dashpot `c_n` (N s/m) or a target restitution `e` in (0, 1]
    /// (`Coefficient(0.0)` when neither is given).
    pub normal_damping: NormalDamping,
    /// Coulomb friction coefficient (>= 0).
    pub friction: f64,
    /// Tangential (sticking) stiffness `k_t`, N/m (default `0.5 * normal_stiffness`).
    pub tangential_stiffness: f64,
    /// Tangential damping `c_t`, N s/m (default 0).
    pub tangential_damping: f64,
    /// Depth of sensitivity `d` of the edge cells, m (> 0; default 0.1 times the smallest
    /// body made of this material, 5 mm if none is).
    pub sensitivity_depth: f64,
}

impl Material {
    /// The contact-law parameters of this material, for `ballast_contact::ContactLaw::between`.
    pub fn contact_material(&self) -> ContactMaterial {
        ContactMaterial {
            normal_stiffness: self.normal_stiffness,
            normal_damping: self.normal_damping,
            friction: self.friction,
            tangential_stiffness: self.tangential_stiffness,
            tangential_damping: self.tangential_damping,
        }
    }

    /// The simulator's material (contact law, density, thickness, depth of sensitivity).
    pub fn to_simulator(&self) -> ballast_integrate::Material {
        ballast_integrate::Material {
            name: self.name.clone(),
            density: self.density,
            thickness: self.thickness,
            contact: self.contact_material(),
            sensitivity_depth: self.sensitivity_depth,
        }
    }

    /// Mass of a body of this material with cross-section `area` (m^2), kg.
    pub fn mass_of_area(&self, area: f64) -> f64 {
        self.density * self.thickness * area
    }
}

/// Direction(s) of a vibration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VibrationMode {
    /// Along y.
    Vertical,
    /// Along x.
    Horizontal,
    /// Both; the horizontal one lags the vertical one by `phase`.
    Combined,
}

/// A harmonic vibration with a smooth start and stop:
/// `u(t) = A s(t) sin(omega (t - start))` along the mode's direction (for `Combined`,
/// `u_y` as written and `u_x = A s(t) sin(omega (t - start) - phase)`), `omega = 2 pi f`.
/// The envelope `s(t)` is 0 before `start` and after `stop`, 1 between the ramps, and follows
/// half a cosine, `(1 - cos(pi u)) / 2`, over `ramp` seconds after `start` and before `stop`,
/// so that displacement and velocity are continuous when `ramp > 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vibration {
    /// Direction(s).
    pub mode: VibrationMode,
    /// Amplitude `A`, m (> 0).
    pub amplitude: f64,
    /// Frequency `f`, Hz (> 0).
    pub frequency: f64,
    /// Lag of the horizontal behind the vertical component, rad (default pi/2: a circle for
    /// `Combined`; unused by the other modes).
    pub phase: f64,
    /// Start time, s (default 0).
    pub start: f64,
    /// Ramp length at each end, s (default 0).
    pub ramp: f64,
    /// Stop time, s (default: the end of the simulation).
    pub stop: f64,
}

impl Vibration {
    /// `omega = 2 pi f`, rad/s.
    pub fn angular_frequency(&self) -> f64 {
        std::f64::consts::TAU * self.frequency
    }

    /// Peak acceleration `A omega^2` of the steady part, m/s^2.
    pub fn peak_acceleration(&self) -> f64 {
        self.amplitude * self.angular_frequency().powi(2)
    }

    /// Amplitudes along x and y, m: `(0, A)` vertical, `(A, 0)` horizontal, `(A, A)` combined.
    pub fn amplitude_vector(&self) -> Vec2 {
        match self.mode {
            VibrationMode::Vertical => Vec2::new(0.0, self.amplitude),
            VibrationMode::Horizontal => Vec2::new(self.amplitude, 0.0),
            VibrationMode::Combined => Vec2::splat(self.amplitude),
        }
    }

    /// Lag of the x component behind the y component, rad: `phase` for combined, else 0.
    pub fn lag(&self) -> f64 {
        match self.mode {
            VibrationMode::Combined => self.phase,
            _ => 0.0,
        }
    }

    /// The simulator's vibration: the same envelope and phase convention, one implementation.
    pub fn to_simulator(&self) -> ballast_integrate::Vibration {
        ballast_integrate::Vibration {
            amplitude: self.amplitude_vector(),
            frequency: self.frequency,
            lag: self.lag(),
            start: self.start,
            ramp: self.ramp,
            stop: self.stop,
        }
    }

    /// Displacement, velocity and acceleration at `t` from the rest position.
    pub fn kinematics(&self, t: f64) -> ballast_integrate::Kinematics {
        self.to_simulator().kinematics(t)
    }

    /// Displacement from the rest position at `t`, m.
    pub fn displacement(&self, t: f64) -> Vec2 {
        self.kinematics(t).displacement
    }

    /// Velocity at `t`, m/s.
    pub fn velocity(&self, t: f64) -> Vec2 {
        self.kinematics(t).velocity
    }

    /// Acceleration at `t`, m/s^2.
    pub fn acceleration(&self, t: f64) -> Vec2 {
        self.kinematics(t).acceleration
    }
}

/// A prescribed (kinematic) motion from the body's initial pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion {
    /// Constant velocity and angular velocity.
    Constant {
        /// m/s.
        velocity: Vec2,
        /// rad/s.
        angular_velocity: f64,
    },
    /// A vibration of the centroid, without rotation.
    Vibration(Vibration),
}

impl Motion {
    /// Displacement of the centroid and rotation from the initial pose at `t` (m, rad).
    pub fn offset(&self, t: f64) -> (Vec2, f64) {
        match self {
            Self::Constant {
                velocity,
                angular_velocity,
            } => (*velocity * t, angular_velocity * t),
            Self::Vibration(v) => (v.displacement(t), 0.0),
        }
    }

    /// Velocity and angular velocity at `t` (m/s, rad/s).
    pub fn velocity(&self, t: f64) -> (Vec2, f64) {
        match self {
            Self::Constant {
                velocity,
                angular_velocity,
            } => (*velocity, *angular_velocity),
            Self::Vibration(v) => (v.velocity(t), 0.0),
        }
    }

    /// Acceleration and angular acceleration at `t` (m/s^2, rad/s^2).
    pub fn acceleration(&self, t: f64) -> (Vec2, f64) {
        match self {
            Self::Constant { .. } => (Vec2::ZERO, 0.0),
            Self::Vibration(v) => (v.acceleration(t), 0.0),
        }
    }
}

/// A wall of the box: a fixed (or, with `vibration`, kinematic) rectangle.
#[derive(Debug, Clone, PartialEq)]
pub struct Wall {
    /// `"floor"`, `"left"` or `"right"`.
    pub name: &'static str,
    /// The rectangle in its body frame (centroid at the origin).
    pub shape: Polygon,
    /// Its centroid at rest, m.
    pub position: Vec2,
}

/// `[container]`, resolved: a rigid box open at the top, interior `[0, width] x [0, height]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Container {
    /// Inner width, m.
    pub width: f64,
    /// Inner height (of the side walls above the floor), m.
    pub height: f64,
    /// Thickness of floor and walls, m (default `0.1 * width`).
    pub wall_thickness: f64,
    /// Material index of the walls.
    pub material: usize,
    /// Vibration of the whole box, if any.
    pub vibration: Option<Vibration>,
    /// Floor (`[0, width] x [-t, 0]`), left wall (`[-t, 0] x [-t, height]`) and right wall
    /// (`[width, width + t] x [-t, height]`), in that order.
    pub walls: Vec<Wall>,
}

/// How an explicit body moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Drive {
    /// Free under gravity, contacts and a constant applied force, N.
    Free {
        /// Constant force on the centroid, N (default zero).
        force: Vec2,
    },
    /// Never moves.
    Fixed,
    /// Kinematic: follows the motion whatever the forces.
    Prescribed(Motion),
}

/// One `[[body]]`, resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    /// Its id (its index in file order).
    pub id: usize,
    /// The polygon in the body frame: the given vertices minus their centroid, CCW, in the
    /// orientation given (initial angle 0).
    pub shape: Polygon,
    /// Centroid at t = 0, m.
    pub position: Vec2,
    /// Initial velocity of the centroid, m/s (a prescribed motion's at t = 0).
    pub velocity: Vec2,
    /// Initial angular velocity, rad/s.
    pub angular_velocity: f64,
    /// Material index.
    pub material: usize,
    /// Mass, kg.
    pub mass: f64,
    /// Moment of inertia about the centroid, kg m^2.
    pub inertia: f64,
    /// How it moves.
    pub drive: Drive,
}

/// How stones are put into the box.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FillMethod {
    /// Dropped from above the box in random positions and orientations, settling under gravity.
    Rain,
    /// Placed on a regular lattice above the floor, then settling under gravity.
    Lattice,
}

/// When the filling stops adding stones.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FillTarget {
    /// This many stones (>= 1).
    Count(usize),
    /// Until the settled bed reaches this height above the floor, m.
    Height(f64),
}

/// A grading curve: percent passing by mass against sieve size.
#[derive(Debug, Clone, PartialEq)]
pub struct Grading {
    /// Sieve sizes, m, strictly increasing (at least two).
    pub sieves: Vec<f64>,
    /// Fraction passing by mass at each sieve, in [0, 1], non-decreasing, from 0 to 1.
    pub passing: Vec<f64>,
}

impl Grading {
    /// The smallest sieve: no stone is smaller, m.
    pub fn smallest(&self) -> f64 {
        self.sieves.first().copied().unwrap_or(0.0)
    }

    /// The largest sieve: every stone passes it, m.
    pub fn largest(&self) -> f64 {
        self.sieves.last().copied().unwrap_or(0.0)
    }

    /// Mass-weighted mean stone size, m: the middle of each sieve interval weighted by the
    /// mass fraction in it.
    pub fn mean_size(&self) -> f64 {
        self.sieves
            .windows(2)
            .zip(self.passing.windows(2))
            .map(|(s, p)| (p[1] - p[0]) * 0.5 * (s[0] + s[1]))
            .sum()
    }
}

/// Shape statistics of generated stones.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StoneShape {
    /// Fewest vertices (>= 3, default 5).
    pub min_vertices: usize,
    /// Most vertices (>= min, default 10).
    pub max_vertices: usize,
    /// Smallest elongation, length over width (>= 1, default 1).
    pub min_elongation: f64,
    /// Largest elongation (>= min, default 1.8).
    pub max_elongation: f64,
    /// Irregularity in [0, 1): 0 gives regular polygons stretched to the elongation; larger
    /// values perturb vertex angles and radii more (default 0.3).
    pub irregularity: f64,
    /// Only convex stones (default true).
    pub convex: bool,
}

/// `[fill]`, resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct Fill {
    /// Rain or lattice (default rain).
    pub method: FillMethod,
    /// Stone count or bed height.
    pub target: FillTarget,
    /// The grading curve.
    pub grading: Grading,
    /// Stone shapes.
    pub shape: StoneShape,
    /// Material index of the stones.
    pub material: usize,
    /// Settled when the total kinetic energy of the stones is below this, J (default: the
    /// estimated stone count times the kinetic energy of a mean stone at 1 cm/s).
    pub settle_kinetic_energy: f64,
    /// ... or when this much filling time has passed, s (default 10).
    pub settle_max_time: f64,
    /// Estimated number of stones (exact for a count target), for defaults and checks.
    pub estimated_count: usize,
    /// The fill's integration method (`integrator`, default: the scene's). A rain of stones is
    /// impact-dominated; the loading after it may not be.
    pub integrator: Integrator,
    /// The Jacobian of the fill's Park method (`jacobian`, default: the scene's).
    pub jacobian: Jacobian,
    /// The fill's time step, s (`dt`): the scene's when the method is the scene's and its step
    /// was given, otherwise `"auto"` for the fill's method.
    pub dt: f64,
    /// Whether the fill's step was chosen automatically.
    pub dt_is_auto: bool,
    /// The fill's density scaling (`density_scaling`, default 1: none, whatever the main
    /// phase's): a rain is a fall, and scaled inertia makes a fall `s` times slower in
    /// acceleration; scaling is for the quasi-static loading after it.
    pub density_scaling: f64,
}

/// How a sleeper moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SleeperDrive {
    /// A free rigid body under gravity, a constant downward `load` (N) on its centroid or, with
    /// `load_cycle`, a cyclic one, and, with `exciter`, the harmonic force `m * a(t)` of an
    /// unbalanced-mass vibrator, `a(t)` the acceleration of that vibration (the force that would
    /// shake the sleeper alone in the air with the vibration's amplitude).
    Free {
        /// Downward load, N (>= 0, default 0; 0 with `load_cycle`).
        load: f64,
        /// Cyclic downward load, if any (instead of `load`).
        load_cycle: Option<ballast_integrate::LoadCycle>,
        /// Vibrator, if any.
        exciter: Option<Vibration>,
    },
    /// Kinematic, from its resting pose on the bed.
    Prescribed(Motion),
}

/// How a free sleeper is guided, as rails fastened to it guide it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum SleeperGuidance {
    /// Vertical translation only (x and angle held): a sleeper fastened to two stiff rails.
    #[default]
    Vertical,
    /// Vertical translation and free rotation (x held).
    VerticalRotating,
    /// Vertical translation, rotation against a rotational spring standing for the rails'
    /// bending (x held): a torque `-stiffness (theta - theta_0)`, `theta_0` the angle at
    /// placement.
    RotationalSpring {
        /// N m/rad (> 0), per `thickness` of the sleeper's material like its load.
        stiffness: f64,
    },
    /// No guide: a free rigid body with 3 DOF.
    Free,
}

impl SleeperGuidance {
    /// The simulator's guidance (the spring's rest angle is set when the sleeper is placed).
    pub fn to_simulator(&self) -> ballast_integrate::Guidance {
        match *self {
            Self::Vertical => ballast_integrate::Guidance::Vertical,
            Self::VerticalRotating => ballast_integrate::Guidance::VerticalRotating,
            Self::RotationalSpring { stiffness } => ballast_integrate::Guidance::RotationalSpring {
                stiffness,
                rest_angle: 0.0,
            },
            Self::Free => ballast_integrate::Guidance::Free,
        }
    }
}

/// One `[[sleeper]]`, resolved: a rectangle placed on top of the settled bed.
#[derive(Debug, Clone, PartialEq)]
pub struct Sleeper {
    /// Its body id (`bodies.len()` + its index).
    pub id: usize,
    /// Width, m.
    pub width: f64,
    /// Height, m.
    pub height: f64,
    /// x of its centre, m (box frame); y is found by placing it on the bed.
    pub x: f64,
    /// Material index.
    pub material: usize,
    /// The rectangle in its body frame.
    pub shape: Polygon,
    /// Mass, kg.
    pub mass: f64,
    /// Moment of inertia about the centroid, kg m^2.
    pub inertia: f64,
    /// How it moves.
    pub drive: SleeperDrive,
    /// How it is guided (a free sleeper; default vertical; [`SleeperGuidance::Free`] for a
    /// sleeper with a prescribed motion, which ignores it).
    pub guidance: SleeperGuidance,
}
