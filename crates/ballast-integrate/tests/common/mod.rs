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

/// Fills `world` (whose material 0 the stones use) with a box of three fixed walls, 0.5 m wide
/// and 0.6 m high, and 40 irregular stones of 4 to 9 vertices (every third with a dent at every
/// other vertex: non-convex) in a loose grid, thrown in at 1.5 m/s with some spin: a pile that
/// comes into contact, bounces and settles, its contacts opening, closing and sliding.
pub fn throw_pile(world: &mut ballast_integrate::World) {
    let wall = rectangle;
    for w in [
        wall(-0.05, -0.05, 0.55, 0.0),
        wall(-0.05, 0.0, 0.0, 0.6),
        wall(0.5, 0.0, 0.55, 0.6),
    ] {
        world.add_body(body(w, BodyKind::Fixed, Vec2::ZERO)).unwrap();
    }
    for k in 0..40u32 {
        let (col, row) = (k % 8, k / 8);
        let n = 4 + (k % 6) as usize;
        let centre = Vec2::new(0.04 + 0.06 * col as f64, 0.05 + 0.07 * row as f64);
        let vertices = (0..n)
            .map(|i| {
                let angle = std::f64::consts::TAU * (i as f64 + 0.3 * ((k + i as u32) % 3) as f64) / n as f64;
                let dent = if k % 3 == 0 && i % 2 == 1 && n >= 6 {
                    0.55
                } else {
                    1.0
                };
                let radius = dent * (0.022 + 0.004 * (((k * 7 + i as u32) % 5) as f64 / 4.0));
                centre + radius * Vec2::from_angle(angle + 0.1 * k as f64)
            })
            .collect();
        let velocity = Vec2::new(0.3 * ((k % 3) as f64 - 1.0), -1.5);
        let mut def = body(Polygon::try_new(vertices).unwrap(), BodyKind::Dynamic, velocity);
        def.angular_velocity = 2.0 * ((k % 4) as f64 - 1.5);
        world.add_body(def).unwrap();
    }
}
