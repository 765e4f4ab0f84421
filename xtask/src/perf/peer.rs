//! The same bed in Rapier (`rapier2d-f64` 0.36.1), the peer of the speed comparison.
//!
//! Same polygons (each stone's body-frame vertices as a convex collider, placed at the stone's
//! pose), same box (floor and walls as cuboid colliders of one fixed body, or of one kinematic
//! position-based body that follows the same vibration as ballast's driven walls), same density,
//! friction and restitution, same gravity, f64 throughout. Sleeping is off for every stone
//! (`can_sleep(false)`), so a resting pile costs Rapier what it costs ballast, which has no
//! sleeping. Everything else is Rapier's default: `num_solver_iterations = 4` (the substeps of its
//! soft-constraint TGS solver), contact softness 30 Hz / 60 Hz against fixed bodies, damping
//! ratio 10, speculative contacts, contact recycling. `length_unit` is set to the mean stone
//! size, as Rapier's documentation asks for objects that are not about a metre: its
//! tolerances (5 mm slop, 2 cm prediction distance at the default of 1) scale with it.
//!
//! Rapier is built without its `parallel` feature (xtask's Cargo.toml takes the default
//! features), so it runs on one thread.

use ballast_geom::Vec2;
use ballast_integrate::{Vibration, World};
use rapier2d_f64::prelude::*;

use crate::perf::bed::{self, Bed, DENSITY, FRICTION, RESTITUTION, WALL_THICKNESS};

/// The Rapier model of a bed.
pub struct Peer {
    /// Rapier's world.
    pub world: PhysicsWorld,
    /// The box body.
    pub container: RigidBodyHandle,
    /// Rest position of the box body.
    pub container_rest: Vector,
    /// The box vibration, if any.
    pub vibration: Option<Vibration>,
    /// Simulated time, s.
    pub time: f64,
    /// Stones.
    pub stones: Vec<RigidBodyHandle>,
}

fn v(p: Vec2) -> Vector {
    Vector::new(p.x, p.y)
}

impl Peer {
    /// Rapier's model of `bed` in its current state, stepping at `dt` with the given
    /// `length_unit` (module docs).
    pub fn of(bed: &Bed, dt: f64, length_unit: f64, vibration: Option<Vibration>) -> anyhow::Result<Self> {
        let world_in = &bed.world;
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, -bed::GRAVITY);
        world.integration_parameters.dt = dt;
        world.integration_parameters.length_unit = length_unit;
        let t = WALL_THICKNESS;
        let (w, h) = (bed.width, bed.wall_height);
        let rest = Vector::new(0.0, 0.0);
        let builder = if vibration.is_some() {
            RigidBodyBuilder::kinematic_position_based()
        } else {
            RigidBodyBuilder::fixed()
        };
        let container = world.insert_body(builder.translation(rest));
        // Floor [0, w] x [-t, 0], walls [-t, 0] x [-t, h] and [w, w + t] x [-t, h].
        for (centre, half) in [
            (Vec2::new(0.5 * w, -0.5 * t), Vec2::new(0.5 * w, 0.5 * t)),
            (
                Vec2::new(-0.5 * t, 0.5 * (h - t)),
                Vec2::new(0.5 * t, 0.5 * (h + t)),
            ),
            (
                Vec2::new(w + 0.5 * t, 0.5 * (h - t)),
                Vec2::new(0.5 * t, 0.5 * (h + t)),
            ),
        ] {
            let collider = ColliderBuilder::cuboid(half.x, half.y)
                .translation(v(centre))
                .friction(FRICTION)
                .restitution(RESTITUTION)
                .density(DENSITY);
            world.insert_collider(collider, Some(container));
        }
        let mut stones = Vec::new();
        for (body, state) in world_in
            .bodies()
            .iter()
            .zip(world_in.states())
            .skip(bed::FIRST_STONE)
        {
            let points: Vec<Vector> = body.shape.vertices().iter().map(|p| v(*p)).collect();
            let collider = ColliderBuilder::convex_hull(&points)
                .ok_or_else(|| anyhow::anyhow!("Rapier refused a stone's convex hull"))?
                .friction(FRICTION)
                .restitution(RESTITUTION)
                .density(DENSITY * bed::THICKNESS);
            let rigid = RigidBodyBuilder::dynamic()
                .translation(v(state.position))
                .rotation(state.angle)
                .linvel(v(state.velocity))
                .angvel(state.angular_velocity)
                .can_sleep(false);
            let (handle, _) = world.insert(rigid, collider);
            stones.push(handle);
        }
        Ok(Self {
            world,
            container,
            container_rest: rest,
            vibration,
            time: 0.0,
            stones,
        })
    }

    /// One step of Rapier (the box moved to its vibration at the step's end first).
    pub fn step(&mut self) {
        let dt = self.world.integration_parameters.dt;
        if let Some(vibration) = self.vibration {
            let u = vibration.kinematics(self.time + dt).displacement;
            if let Some(body) = self.world.bodies.get_mut(self.container) {
                body.set_next_kinematic_translation(self.container_rest + v(u));
            }
        }
        self.world.step();
        self.time += dt;
    }

    /// Kinetic energy of the stones, J.
    pub fn kinetic_energy(&self) -> f64 {
        self.stones
            .iter()
            .filter_map(|h| self.world.bodies.get(*h))
            .map(|b| {
                let m = b.mass();
                let w = b.angvel();
                0.5 * m * b.linvel().length_squared()
                    + 0.5 * b.mass_properties().effective_angular_inertia() * w * w
            })
            .sum()
    }

    /// Contact points in Rapier's narrow phase with a positive impulse or negative distance.
    pub fn contact_points(&self) -> usize {
        self.world
            .narrow_phase
            .contact_pairs()
            .flat_map(|pair| pair.manifolds().iter())
            .map(|m| m.points.iter().filter(|p| p.dist < 0.0).count())
            .sum()
    }

    /// Mean y of the stones' centroids, m (a coarse bed-level measure for sanity checks).
    pub fn mean_height(&self) -> f64 {
        let heights: Vec<f64> = self
            .stones
            .iter()
            .filter_map(|h| self.world.bodies.get(*h))
            .map(|b| b.translation().y)
            .collect();
        heights.iter().sum::<f64>() / heights.len().max(1) as f64
    }
}

/// Mean y of the stones' centroids in a ballast world, m (to compare with [`Peer::mean_height`]).
pub fn mean_height(world: &World) -> f64 {
    let states = &world.states()[bed::FIRST_STONE..];
    states.iter().map(|s| s.position.y).sum::<f64>() / states.len().max(1) as f64
}
