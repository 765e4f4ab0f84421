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
///
/// The pose carries its unit rotation `(cos angle, sin angle)`, computed once in
/// [`Pose::new`] (as parry's `Isometry` and Box2D's `b2Rot` do): a body tested against
/// several neighbours, or evaluated at several contacts, pays one sine and cosine per pose, not
/// one per use. The angle and the rotation are private so they cannot disagree; serialised,
/// a pose is its position and angle only.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
#[serde(from = "PoseRecord", into = "PoseRecord")]
pub struct Pose {
    /// World position of the body-frame origin (the centroid for bodies), m.
    pub position: Vec2,
    /// Rotation angle, rad, counter-clockwise.
    angle: f64,
    /// `(cos angle, sin angle)`.
    rotation: Vec2,
}

/// The serialised form of a [`Pose`]: the rotation is recomputed on reading.
#[derive(serde::Serialize, serde::Deserialize)]
struct PoseRecord {
    position: Vec2,
    angle: f64,
}

impl From<PoseRecord> for Pose {
    fn from(record: PoseRecord) -> Self {
        Pose::new(record.position, record.angle)
    }
}

impl From<Pose> for PoseRecord {
    fn from(pose: Pose) -> Self {
        PoseRecord {
            position: pose.position,
            angle: pose.angle,
        }
    }
}

impl Default for Pose {
    /// The identity: at the origin, not rotated.
    fn default() -> Self {
        Pose::new(Vec2::ZERO, 0.0)
    }
}

impl Pose {
    /// A pose from a position and an angle (one sine and cosine).
    #[inline]
    pub fn new(position: Vec2, angle: f64) -> Self {
        Self {
            position,
            angle,
            rotation: Vec2::from_angle(angle),
        }
    }

    /// Rotation angle, rad, counter-clockwise.
    #[inline]
    pub fn angle(&self) -> f64 {
        self.angle
    }

    /// The unit rotation `(cos angle, sin angle)`, to be used with [`Vec2::rotate`].
    #[inline]
    pub fn rotation(&self) -> Vec2 {
        self.rotation
    }

    /// Maps a body-frame point to the world.
    #[inline]
    pub fn transform_point(&self, local: Vec2) -> Vec2 {
        self.position + self.rotation.rotate(local)
    }

    /// Maps a body-frame direction to the world (rotation only).
    #[inline]
    pub fn transform_vector(&self, local: Vec2) -> Vec2 {
        self.rotation.rotate(local)
    }

    /// Maps a world point into the body frame.
    #[inline]
    pub fn inverse_transform_point(&self, world: Vec2) -> Vec2 {
        self.inverse_transform_vector(world - self.position)
    }

    /// Maps a world direction into the body frame.
    #[inline]
    pub fn inverse_transform_vector(&self, world: Vec2) -> Vec2 {
        let r = self.rotation;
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
    fn the_rotation_is_the_angles_and_survives_serialisation() {
        let pose = Pose::new(Vec2::new(1.0, -2.0), 0.7);
        assert_eq!(pose.rotation(), Vec2::new(0.7f64.cos(), 0.7f64.sin()));
        let text = serde_json::to_string(&pose).unwrap();
        assert_eq!(text, r#"{"position":[1.0,-2.0],"angle":0.7}"#);
        let back: Pose = serde_json::from_str(&text).unwrap();
        assert_eq!(back, pose);
        assert_eq!(Pose::default().rotation(), Vec2::X);
    }

    #[test]
    fn cross_and_perp() {
        let a = Vec2::new(1.0, 0.0);
        let b = Vec2::new(0.0, 1.0);
        assert_eq!(cross(a, b), 1.0);
        assert_eq!(perp(a), b);
    }
}
