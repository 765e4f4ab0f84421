//! Fixtures shared by the integration tests of ballast-integrate (each test file that uses them
//! declares `mod common;`). Each test crate uses some of them, hence the `allow`.
#![allow(dead_code)]

use ballast_contact::{ContactMaterial, NormalDamping};
use ballast_geom::{Polygon, Vec2};
use ballast_integrate::{BodyDef, BodyKind, Material};

/// A stone material 1 m thick of `density` (kg/m^3) whose contacts have the normal stiffness
/// `k` (N/m), the tangential stiffness `k / 2` without tangential damping, the normal `damping`,
/// the `friction` coefficient and the depth of sensitivity `depth` (m).
pub fn stone(density: f64, k: f64, damping: NormalDamping, friction: f64, depth: f64) -> Material {
    Material {
        name: "stone".into(),
        density,
        thickness: 1.0,
        contact: ContactMaterial {
            normal_stiffness: k,
            normal_damping: damping,
            friction,
            tangential_stiffness: 0.5 * k,
            tangential_damping: 0.0,
        },
        sensitivity_depth: depth,
    }
}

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
        velocity,
        ..BodyDef::new(shape, 0, kind)
    }
}

/// A 0.1 x 0.05 m steel block (k_n = `stiffness`, the dashpot for `restitution`, no friction,
/// depth of sensitivity `depth`), flat, 1.7 mm above a fixed floor and moving down at `speed`,
/// no gravity; detected as Park detects (with its margin).
pub fn thrown_steel_block(
    stiffness: f64,
    restitution: f64,
    depth: f64,
    speed: f64,
) -> ballast_integrate::World {
    use ballast_contact::{ContactMaterial, NormalDamping};
    use ballast_integrate::{DetectionSettings, JacobianMode, Material, Method, World};
    let material = Material {
        name: "steel".into(),
        density: 7850.0,
        thickness: 1.0,
        contact: ContactMaterial {
            normal_stiffness: stiffness,
            normal_damping: NormalDamping::Restitution(restitution),
            friction: 0.0,
            tangential_stiffness: 0.5 * stiffness,
            tangential_damping: 0.0,
        },
        sensitivity_depth: depth,
    };
    let detection = DetectionSettings::for_method(Method::Park(JacobianMode::Full));
    let mut world = World::new(vec![material], Vec2::ZERO, detection).unwrap();
    world
        .add_body(body(rectangle(-1.0, -0.2, 1.0, 0.0), BodyKind::Fixed, Vec2::ZERO))
        .unwrap();
    world
        .add_body(body(
            rectangle(-0.05, 0.0017, 0.05, 0.0517),
            BodyKind::Dynamic,
            Vec2::new(0.0, -speed),
        ))
        .unwrap();
    world
}
