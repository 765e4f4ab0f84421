//! Prescribed (kinematic) motion: a vibrating box or a driven sleeper follows a given trajectory
//! and carries no degrees of freedom in the system.

use ballast_geom::{Pose, Vec2};

/// A sinusoidal vibration with a start, a linear ramp of the amplitude, and a stop.
///
/// Displacement from the base pose: `s(t) = A(t) (a_x sin(w tau + phase), a_y sin(w tau))`,
/// `tau = t - start`, `w = 2 pi frequency`, with the envelope `A(t)` rising linearly from 0 to 1
/// over `ramp` after `start` and falling back to 0 over `ramp` before `stop`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vibration {
    /// Amplitudes along x and y, m (vertical: `(0, A)`, horizontal: `(A, 0)`, combined: both).
    pub amplitude: Vec2,
    /// Frequency, Hz.
    pub frequency: f64,
    /// Phase of the horizontal component relative to the vertical one, rad.
    pub phase: f64,
    /// Start time, s.
    pub start: f64,
    /// Ramp duration at both ends, s (0 for an abrupt start and stop).
    pub ramp: f64,
    /// Stop time, s (`f64::INFINITY` for never).
    pub stop: f64,
}

impl Vibration {
    /// Envelope value and its rate at time `t`.
    fn envelope(&self, t: f64) -> (f64, f64) {
        if t <= self.start || t >= self.stop {
            return (0.0, 0.0);
        }
        if self.ramp <= 0.0 {
            return (1.0, 0.0);
        }
        let up = (t - self.start) / self.ramp;
        let down = (self.stop - t) / self.ramp;
        if up < 1.0 && up <= down {
            (up, 1.0 / self.ramp)
        } else if down < 1.0 {
            (down, -1.0 / self.ramp)
        } else {
            (1.0, 0.0)
        }
    }

    /// Displacement and velocity at time `t`.
    pub fn displacement_and_velocity(&self, t: f64) -> (Vec2, Vec2) {
        let (env, env_rate) = self.envelope(t);
        if env == 0.0 && env_rate == 0.0 {
            return (Vec2::ZERO, Vec2::ZERO);
        }
        let w = std::f64::consts::TAU * self.frequency;
        let tau = t - self.start;
        let shape = Vec2::new(
            self.amplitude.x * (w * tau + self.phase).sin(),
            self.amplitude.y * (w * tau).sin(),
        );
        let shape_rate = Vec2::new(
            self.amplitude.x * w * (w * tau + self.phase).cos(),
            self.amplitude.y * w * (w * tau).cos(),
        );
        (env * shape, env_rate * shape + env * shape_rate)
    }

    /// Peak acceleration of the steady vibration, m/s^2 (`A w^2` per axis, the larger).
    pub fn peak_acceleration(&self) -> f64 {
        let w = std::f64::consts::TAU * self.frequency;
        self.amplitude.max_element() * w * w
    }
}

/// The trajectory of a driven body: a base pose moving at constant velocity plus an optional
/// vibration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrescribedMotion {
    /// Pose at `t = 0`.
    pub base: Pose,
    /// Constant drift velocity, m/s.
    pub velocity: Vec2,
    /// Optional vibration about the drifting pose.
    pub vibration: Option<Vibration>,
}

impl PrescribedMotion {
    /// Pose, velocity and angular velocity at time `t`.
    pub fn at(&self, t: f64) -> (Pose, Vec2) {
        let (s, v) = self.vibration.map_or((Vec2::ZERO, Vec2::ZERO), |vib| {
            vib.displacement_and_velocity(t)
        });
        (
            Pose::new(self.base.position + self.velocity * t + s, self.base.angle),
            self.velocity + v,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn velocity_is_the_derivative_of_displacement() {
        let vib = Vibration {
            amplitude: Vec2::new(0.007, 0.007),
            frequency: 45.0,
            phase: 0.5,
            start: 0.1,
            ramp: 0.05,
            stop: 1.0,
        };
        for t in [0.12, 0.2, 0.5, 0.97] {
            let eps = 1e-7;
            let (sp, _) = vib.displacement_and_velocity(t + eps);
            let (sm, _) = vib.displacement_and_velocity(t - eps);
            let (_, v) = vib.displacement_and_velocity(t);
            let fd = (sp - sm) / (2.0 * eps);
            assert_relative_eq!(fd.x, v.x, epsilon = 1e-5);
            assert_relative_eq!(fd.y, v.y, epsilon = 1e-5);
        }
        assert_eq!(
            vib.displacement_and_velocity(0.05),
            (Vec2::ZERO, Vec2::ZERO)
        );
        assert_eq!(vib.displacement_and_velocity(1.5), (Vec2::ZERO, Vec2::ZERO));
        assert_relative_eq!(
            vib.peak_acceleration(),
            0.007 * (std::f64::consts::TAU * 45.0).powi(2)
        );
    }
}
