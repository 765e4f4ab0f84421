//! Fixtures shared by the integration tests of ballast-integrate (each test file that uses them
//! declares `mod common;`). Each test crate uses some of them, hence the `allow`.
#![allow(dead_code)]

use ballast_geom::{Polygon, Vec2};
use ballast_integrate::{BodyDef, BodyKind};

/// The axis-aligned rectangle from `(x0, y0)` to `(x1, y1)`, counter-clockwise.
pub fn rectangle(x0: f64, y0: f64, x1: f64, y1: f64) -> Polygon {
    Polygon::try_new(vec![
        Vec2::new(x0, y0),
        Vec2::new(x1, y0),
        Vec2::new(x1, y1),
        Vec2::new(x0, y1),
    ])
    .unwrap()
}

/// A body of material 0 with `shape`, `kind` and `velocity`: no spin, load or exciter.
pub fn body(shape: Polygon, kind: BodyKind, velocity: Vec2) -> BodyDef {
    BodyDef {
        shape,
        material: 0,
        kind,
        velocity,
        angular_velocity: 0.0,
        applied_force: Vec2::ZERO,
        exciter: None,
    }
}
