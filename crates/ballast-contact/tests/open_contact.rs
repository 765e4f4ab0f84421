//! An open contact (a vertex in the cell's outward margin, not yet touching) exerts nothing but
//! still reports where it is and how it moves: its negative depth, its sliding velocity, and the
//! sliding mode an open contact counts as (`ContactStatus::of`). Found unchecked by mutation
//! testing (docs/testing.md): the law's open branch could drop either field unnoticed.

use ballast_contact::{BodyState, ContactGeometry, ContactInput, ContactLaw, FrictionMode, contact_force};
use ballast_geom::Vec2;

#[test]
fn an_open_contact_reports_its_gap_and_sliding_velocity_and_no_force() {
    let law = ContactLaw {
        normal_stiffness: 1e6,
        normal_damping: 150.0,
        tangential_stiffness: 5e5,
        tangential_damping: 20.0,
        friction: 0.6,
        dashpot_cap: f64::INFINITY,
    };
    // The edge body's bottom edge runs along +x from (-1, 0), its outward normal is -y; the
    // vertex sits 1 mm below it (outside), sliding at 0.3 m/s along the edge.
    let geometry = ContactGeometry {
        vertex_local: Vec2::ZERO,
        edge_start_local: Vec2::new(-1.0, 0.0),
        edge_direction_local: Vec2::X,
    };
    let edge = BodyState::default();
    let vertex = BodyState {
        position: Vec2::new(0.2, -0.001),
        velocity: Vec2::new(0.3, 0.0),
        ..BodyState::default()
    };
    let f = contact_force(&ContactInput::new(&law, &geometry, 0.0, 1e-4, &vertex, &edge));
    assert_eq!(f.normal_force, 0.0);
    assert_eq!(f.force, Vec2::ZERO);
    assert!((f.depth + 0.001).abs() < 1e-12, "depth {}", f.depth);
    assert!(
        (f.sliding_velocity - 0.3).abs() < 1e-12,
        "sliding velocity {}",
        f.sliding_velocity
    );
    assert_eq!(f.mode, FrictionMode::Sliding);
    assert_eq!(f.spring, 0.0);
}
