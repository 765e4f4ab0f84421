//! Scalar and vector conventions: `f64` everywhere, `glam::DVec2` as the 2-vector, and a rigid
//! planar pose (translation plus rotation angle).

/// The 2-vector used throughout (metres for positions).
pub type Vec2 = glam::DVec2;

/// z-component of the planar cross product `a x b` (the oriented area of the pair).
#[inline]
pub fn cross(a: Vec2, b: Vec2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// `z x v`: `v` rotated by +90 degrees. The velocity of a point at lever arm `v` on a body
/// spinning at unit rate is `perp(v)`.
#[inline]
pub fn perp(v: Vec2) -> Vec2 {
    Vec2::new(-v.y, v.x)
}

/// A rigid planar pose: a body-frame point `p` sits at `position + R(angle) p` in the world.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// World position of the body-frame origin (the centroid for bodies), m.
    pub position: Vec2,
    /// Rotation angle, rad, counter-clockwise.
    pub angle: f64,
}

impl Pose {
    /// A pose from a position and an angle.
    pub fn new(position: Vec2, angle: f64) -> Self {
        Self { position, angle }
    }

    /// The unit rotation `(cos angle, sin angle)`, to be used with [`Vec2::rotate`].
    #[inline]
    pub fn rotation(&self) -> Vec2 {
        Vec2::from_angle(self.angle)
    }

    /// Maps a body-frame point to the world.
    #[inline]
    pub fn transform_point(&self, local: Vec2) -> Vec2 {
        self.position + self.rotation().rotate(local)
    }

    /// Maps a body-frame direction to the world (rotation only).
    #[inline]
    pub fn transform_vector(&self, local: Vec2) -> Vec2 {
        self.rotation().rotate(local)
    }

    /// Maps a world point into the body frame.
    #[inline]
    pub fn inverse_transform_point(&self, world: Vec2) -> Vec2 {
        let r = self.rotation();
        let w = world - self.position;
        Vec2::new(r.x * w.x + r.y * w.y, -r.y * w.x + r.x * w.y)
    }

    /// Maps a world direction into the body frame.
    #[inline]
    pub fn inverse_transform_vector(&self, world: Vec2) -> Vec2 {
        let r = self.rotation();
        Vec2::new(r.x * world.x + r.y * world.y, -r.y * world.x + r.x * world.y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn pose_round_trip() {
        let pose = Pose::new(Vec2::new(1.0, -2.0), 0.7);
        let p = Vec2::new(0.3, 0.4);
        let back = pose.inverse_transform_point(pose.transform_point(p));
        assert_relative_eq!(back.x, p.x, epsilon = 1e-14);
        assert_relative_eq!(back.y, p.y, epsilon = 1e-14);
    }

    #[test]
    fn cross_and_perp() {
        let a = Vec2::new(1.0, 0.0);
        let b = Vec2::new(0.0, 1.0);
        assert_eq!(cross(a, b), 1.0);
        assert_eq!(perp(a), b);
    }
}
