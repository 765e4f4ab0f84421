//! Prescribed (kinematic) motion and harmonic excitation.
//!
//! A vibrating box or a driven sleeper follows a given trajectory and carries no degrees of
//! freedom in the system; a sleeper with an unbalanced-mass vibrator is a dynamic body with the
//! harmonic force of its [`Vibration`].

use ballast_geom::{Pose, Vec2};

/// A harmonic vibration with a smooth start and stop:
/// `u_y(t) = a_y s(t) sin(w tau)`, `u_x(t) = a_x s(t) sin(w tau - lag)`, `tau = t - start`,
/// `w = 2 pi frequency`. The envelope `s(t)` is 0 before `start` and after `stop`, 1 between
/// the ramps, and follows half a cosine `(1 - cos(pi u)) / 2` over `ramp` seconds after `start`
/// and before `stop`, so displacement and velocity are continuous when `ramp > 0`.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct Vibration {
    /// Amplitudes along x and y, m (vertical: `(0, A)`, horizontal: `(A, 0)`, combined: both).
    pub amplitude: Vec2,
    /// Frequency, Hz.
    pub frequency: f64,
    /// Lag of the horizontal component behind the vertical one, rad.
    pub lag: f64,
    /// Start time, s.
    pub start: f64,
    /// Ramp duration at both ends, s (0 for an abrupt start and stop).
    pub ramp: f64,
    /// Stop time, s (`f64::INFINITY` for never).
    pub stop: f64,
}

impl Vibration {
    /// The envelope and its first two time derivatives at `t`.
    fn envelope(&self, t: f64) -> (f64, f64, f64) {
        if t < self.start || t > self.stop {
            return (0.0, 0.0, 0.0);
        }
        if self.ramp <= 0.0 {
            return (1.0, 0.0, 0.0);
        }
        let rate = std::f64::consts::PI / self.ramp;
        let (rise, fall) = (t - self.start, self.stop - t);
        if rise < self.ramp {
            let a = rate * rise;
            (
                0.5 * (1.0 - a.cos()),
                0.5 * rate * a.sin(),
                0.5 * rate * rate * a.cos(),
            )
        } else if fall < self.ramp {
            let a = rate * fall;
            (
                0.5 * (1.0 - a.cos()),
                -0.5 * rate * a.sin(),
                0.5 * rate * rate * a.cos(),
            )
        } else {
            (1.0, 0.0, 0.0)
        }
    }

    /// Displacement, velocity and acceleration at `t` from the rest position.
    pub fn kinematics(&self, t: f64) -> Kinematics {
        let (s, ds, dds) = self.envelope(t);
        if s == 0.0 && ds == 0.0 && dds == 0.0 {
            return Kinematics::default();
        }
        let w = std::f64::consts::TAU * self.frequency;
        let tau = t - self.start;
        // d^k/dt^k of a s(t) sin(w tau - lag), by the product rule.
        let component = |a: f64, lag: f64| {
            let (sin, cos) = (w * tau - lag).sin_cos();
            (
                a * s * sin,
                a * (ds * sin + s * w * cos),
                a * (dds * sin + 2.0 * ds * w * cos - s * w * w * sin),
            )
        };
        let (ux, vx, ax) = component(self.amplitude.x, self.lag);
        let (uy, vy, ay) = component(self.amplitude.y, 0.0);
        Kinematics {
            displacement: Vec2::new(ux, uy),
            velocity: Vec2::new(vx, vy),
            acceleration: Vec2::new(ax, ay),
        }
    }

    /// Peak acceleration of the steady vibration, m/s^2 (`A w^2`, the larger axis).
    pub fn peak_acceleration(&self) -> f64 {
        let w = std::f64::consts::TAU * self.frequency;
        self.amplitude.max_element() * w * w
    }
}

/// Where a vibrated body is at one time, relative to its rest position.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Kinematics {
    /// Displacement, m.
    pub displacement: Vec2,
    /// Velocity, m/s.
    pub velocity: Vec2,
    /// Acceleration, m/s^2.
    pub acceleration: Vec2,
}

/// A load that cycles between a preload and a peak (a train's axles passing over a sleeper):
/// `F(t) = min + (max - min) (1 - cos(2 pi f (t - start))) / 2` for `t >= start`, `min` before,
/// so it rises smoothly from the preload (zero rate at `start`) to `max` at `start + 1/(2f)` and
/// is back at `min` after each period.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct LoadCycle {
    /// Preload, N (>= 0).
    pub min: f64,
    /// Peak load, N (>= min).
    pub max: f64,
    /// Frequency, Hz (> 0).
    pub frequency: f64,
    /// Start of the first cycle, s.
    pub start: f64,
}

impl LoadCycle {
    /// The load's magnitude at `t`, N.
    pub fn at(&self, t: f64) -> f64 {
        if t <= self.start {
            return self.min;
        }
        let phase = std::f64::consts::TAU * self.frequency * (t - self.start);
        self.min + (self.max - self.min) * 0.5 * (1.0 - phase.cos())
    }
}

/// The trajectory of a driven body: a base pose moving at constant velocity and angular
/// velocity plus an optional vibration of the centroid.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct PrescribedMotion {
    /// Pose at `t = 0` (set by the world to the body's initial pose).
    pub base: Pose,
    /// Constant drift velocity, m/s.
    pub velocity: Vec2,
    /// Constant angular velocity, rad/s.
    pub angular_velocity: f64,
    /// Optional vibration about the drifting pose.
    pub vibration: Option<Vibration>,
}

impl PrescribedMotion {
    /// A vibration about the initial pose.
    pub fn vibrating(vibration: Vibration) -> Self {
        Self {
            base: Pose::default(),
            velocity: Vec2::ZERO,
            angular_velocity: 0.0,
            vibration: Some(vibration),
        }
    }

    /// Pose, velocity and angular velocity at time `t`.
    pub fn at(&self, t: f64) -> (Pose, Vec2, f64) {
        let Kinematics {
            displacement: s,
            velocity: v,
            ..
        } = self.vibration.map(|vib| vib.kinematics(t)).unwrap_or_default();
        (
            Pose::new(
                self.base.position + self.velocity * t + s,
                self.base.angle() + self.angular_velocity * t,
            ),
            self.velocity + v,
            self.angular_velocity,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn a_load_cycle_rises_from_the_preload_to_the_peak_and_back() {
        let cycle = LoadCycle {
            min: 5000.0,
            max: 50000.0,
            frequency: 4.0,
            start: 0.5,
        };
        // Before the start and at it: the preload.
        assert_eq!(cycle.at(0.0), 5000.0);
        assert_eq!(cycle.at(0.5), 5000.0);
        // A quarter period in: half way; half a period: the peak; a full period: back.
        assert_relative_eq!(cycle.at(0.5 + 0.0625), 27500.0, max_relative = 1e-12);
        assert_relative_eq!(cycle.at(0.5 + 0.125), 50000.0, max_relative = 1e-12);
        assert_relative_eq!(cycle.at(0.5 + 0.25), 5000.0, max_relative = 1e-12);
        assert_relative_eq!(cycle.at(0.5 + 10.125), 50000.0, max_relative = 1e-9);
        // A smooth start: the rise over the first 1 % of a period is second order.
        assert!(cycle.at(0.5 + 0.0025) - 5000.0 < 0.01 * 45000.0);
    }

    #[test]
    fn velocity_and_acceleration_are_derivatives_of_displacement() {
        let vib = Vibration {
            amplitude: Vec2::new(0.007, 0.007),
            frequency: 45.0,
            lag: 0.5,
            start: 0.1,
            ramp: 0.05,
            stop: 1.0,
        };
        for t in [0.12, 0.2, 0.5, 0.97] {
            let eps = 1e-7;
            let (plus, minus, now) = (
                vib.kinematics(t + eps),
                vib.kinematics(t - eps),
                vib.kinematics(t),
            );
            let (sp, vp) = (plus.displacement, plus.velocity);
            let (sm, vm) = (minus.displacement, minus.velocity);
            let (v, a) = (now.velocity, now.acceleration);
            let fd = (sp - sm) / (2.0 * eps);
            let fa = (vp - vm) / (2.0 * eps);
            assert_relative_eq!(fd.x, v.x, epsilon = 1e-5);
            assert_relative_eq!(fd.y, v.y, epsilon = 1e-5);
            assert_relative_eq!(fa.x, a.x, epsilon = 1e-2, max_relative = 1e-6);
            assert_relative_eq!(fa.y, a.y, epsilon = 1e-2, max_relative = 1e-6);
        }
        assert_eq!(vib.kinematics(0.05).displacement, Vec2::ZERO);
        assert_eq!(vib.kinematics(1.5).displacement, Vec2::ZERO);
        assert_relative_eq!(
            vib.peak_acceleration(),
            0.007 * (std::f64::consts::TAU * 45.0).powi(2)
        );
    }
}
