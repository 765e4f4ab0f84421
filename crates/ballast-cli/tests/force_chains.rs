//! The force-chain picture draws each contact where it is (issue 14, point 8): stone to stone
//! from centroid to centroid, stone to wall from the stone's centroid to the contact point.
//! Two square blocks stacked on the floor of a box, whose contact points are their corners.

use ballast_cli::force_chains::force_chain_segments;
use ballast_cli::rows::{self, BodyRef, ContactRow, ShapeRow};
use ballast_geom::Vec2;
use std::process::Command;

const SCENE: &str = r#"
[simulation]
duration = 0.02
integrator = "explicit"

[output]
every = 0.01
frames = true

[[material]]
name = "granite"
density = 2700.0
normal_stiffness = 2.0e7
restitution = 0.3
friction = 0.6

[container]
width = 0.5
height = 0.3
wall_thickness = 0.05

# The lower block on the floor, the upper one shifted right by 2 cm.
[[body]]
vertices = [[0.2, 0.0], [0.3, 0.0], [0.3, 0.1], [0.2, 0.1]]

[[body]]
vertices = [[0.22, 0.1], [0.32, 0.1], [0.32, 0.2], [0.22, 0.2]]
"#;

#[test]
fn contacts_are_drawn_where_they_are() {
    let dir = tempfile::tempdir().expect("temp dir");
    let scene = dir.path().join("stack.toml");
    std::fs::write(&scene, SCENE).expect("write scene");
    let out = dir.path().join("out");
    let run = Command::new(env!("CARGO_BIN_EXE_ballast"))
        .args([
            "run".as_ref(),
            scene.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
            "--quiet".as_ref(),
        ])
        .output()
        .expect("run ballast");
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    assert!(out.join("force_chains.png").exists());

    let shapes: Vec<ShapeRow> = rows::read_table(&out.join("shapes.csv")).expect("shapes");
    let (_, state) = rows::read_state_table(&out.join("final_state.csv")).expect("final state");
    let contacts: Vec<ContactRow> = rows::read_table(&out.join("contacts.csv")).expect("contacts");
    let segments = force_chain_segments(&shapes, &state, &contacts);
    let index_of = |id: &BodyRef| shapes.iter().position(|s| &s.id == id).expect("body");
    let (lower, upper) = (index_of(&BodyRef::Body(0)), index_of(&BodyRef::Body(1)));
    let centroid = |i: usize| Vec2::new(state[i].x, state[i].y);
    let near = |a: Vec2, b: Vec2| (a - b).length() < 2e-3;

    let mut floor_points = Vec::new();
    let mut stone_pairs = 0;
    for (c, s) in contacts.iter().zip(&segments) {
        let (from, to) = (index_of(&c.from), index_of(&c.to));
        let pair = (from.min(to), from.max(to));
        if pair == (lower.min(upper), lower.max(upper)) {
            // Stone on stone: centroid to centroid.
            let ends = [s.from, s.to];
            assert!(ends.iter().any(|e| near(*e, centroid(lower))), "{s:?}");
            assert!(ends.iter().any(|e| near(*e, centroid(upper))), "{s:?}");
            stone_pairs += 1;
        } else {
            // Stone on the floor: from the lower block's centroid to a bottom corner at y = 0.
            assert!(from == lower || to == lower, "{c:?}");
            assert!(near(s.from, centroid(lower)), "{s:?}");
            assert!(
                s.to.y.abs() < 2e-3,
                "the floor contact ends at {:?}, not on the floor",
                s.to
            );
            floor_points.push(s.to.x);
        }
    }
    assert!(stone_pairs >= 2, "{contacts:?}");
    floor_points.sort_by(f64::total_cmp);
    assert_eq!(floor_points.len(), 2, "{contacts:?}");
    assert!(
        (floor_points[0] - 0.2).abs() < 2e-3 && (floor_points[1] - 0.3).abs() < 2e-3,
        "{floor_points:?}"
    );
}
