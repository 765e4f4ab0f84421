//! Bodies: a validated polygon in its body frame (centroid at the origin), its material and mass
//! properties, and how it moves.
//!
//! A 2D body is a prism of out-of-plane thickness `t`: mass `m = rho t A` (kg) and moment of
//! inertia `I = rho t J` (kg m^2), with `A` the area and `J` the polar second moment of area about
//! the centroid. Only dynamic bodies carry degrees of freedom (x, y, angle); fixed and driven
//! bodies are boundary conditions, which keeps a scene from paying for what it does not model.

use crate::motion::PrescribedMotion;
use ballast_geom::{Polygon, Vec2};

/// How a body moves.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
pub enum BodyKind {
    /// Free rigid body with 3 DOF, under gravity, contacts and its applied load.
    Dynamic,
    /// Never moves (walls, floors, inclines).
    Fixed,
    /// Follows a prescribed trajectory (a vibrating box, a driven sleeper).
    Driven(Box<PrescribedMotion>),
}

/// How a dynamic body is guided: which of its degrees of freedom `(x, y, theta)` a guide holds
/// (a sleeper fastened to rails moves only vertically). Held DOFs are constrained, not sprung:
/// the integrators keep their velocity and acceleration at zero, and the guide's reaction on
/// them is what balances the other forces there ([`crate::World::guide_reaction`]).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub enum Guidance {
    /// No guide: 3 free DOFs.
    #[default]
    Free,
    /// Vertical translation only: x and the angle held.
    Vertical,
    /// Vertical translation and free rotation: x held.
    VerticalRotating,
    /// Vertical translation, rotation against a rotational spring (the rails' bending): x held,
    /// a torque `-stiffness (theta - rest_angle)` applied on the body.
    RotationalSpring {
        /// Rotational stiffness, N m/rad (> 0).
        stiffness: f64,
        /// Angle at which the spring exerts nothing, rad.
        rest_angle: f64,
    },
}

impl Guidance {
    /// Which of `(x, y, theta)` the guide holds.
    pub fn held(&self) -> [bool; 3] {
        match self {
            Self::Free => [false; 3],
            Self::Vertical => [true, false, true],
            Self::VerticalRotating | Self::RotationalSpring { .. } => [true, false, false],
        }
    }

    /// Whether the guide holds any DOF.
    pub fn is_guided(&self) -> bool {
        *self != Self::Free
    }

    /// Torque of the guide's rotational spring at `angle`, N m (0 without one).
    pub fn spring_torque(&self, angle: f64) -> f64 {
        match self {
            Self::RotationalSpring {
                stiffness,
                rest_angle,
            } => -stiffness * (angle - rest_angle),
            _ => 0.0,
        }
    }

    /// Stiffness of the rotational spring, N m/rad (0 without one): `-d torque / d theta`.
    pub fn rotational_stiffness(&self) -> f64 {
        match self {
            Self::RotationalSpring { stiffness, .. } => *stiffness,
            _ => 0.0,
        }
    }
}

/// A body of the world.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
pub struct Body {
    /// Shape in the body frame, centroid at the origin.
    pub shape: Polygon,
    /// Index of its material in the world's material table.
    pub material: usize,
    /// Mass, kg.
    pub mass: f64,
    /// Moment of inertia about the centroid, kg m^2.
    pub inertia: f64,
    /// How it moves.
    pub kind: BodyKind,
    /// Constant applied force on the centroid (besides gravity), N.
    pub applied_force: Vec2,
    /// Unbalanced-mass vibrator: adds `mass * a(t)` of this vibration.
    pub exciter: Option<Box<crate::motion::Vibration>>,
    /// A cyclic load along `-y` on the centroid besides `applied_force` (a sleeper under
    /// traffic), N.
    #[serde(default)]
    pub load_cycle: Option<crate::motion::LoadCycle>,
    /// Which DOFs a guide holds (dynamic bodies only).
    #[serde(default)]
    pub guidance: Guidance,
}

impl Body {
    /// Whether the body has degrees of freedom.
    #[inline]
    pub fn is_dynamic(&self) -> bool {
        matches!(self.kind, BodyKind::Dynamic)
    }

    /// The force applied on the centroid at `t` besides gravity, N: the constant applied force,
    /// the cyclic load and the exciter's force (zero on fixed and driven bodies, whose motion
    /// is prescribed).
    pub fn applied_load(&self, t: f64) -> Vec2 {
        if !self.is_dynamic() {
            return Vec2::ZERO;
        }
        let excitation = self
            .exciter
            .as_ref()
            .map_or(Vec2::ZERO, |v| self.mass * v.kinematics(t).acceleration);
        self.load_at(t) + excitation
    }

    /// The load on the centroid at `t` without the exciter, N: the constant applied force plus
    /// the cyclic load (what a sleeper carries from the track).
    pub fn load_at(&self, t: f64) -> Vec2 {
        let cycle = self
            .load_cycle
            .as_ref()
            .map_or(Vec2::ZERO, |c| Vec2::new(0.0, -c.at(t)));
        self.applied_force + cycle
    }
}
