//! The checks of the ballast fuzz targets, as plain functions so that they also run without
//! libFuzzer: as unit tests over the seed corpora and the saved regressions (`cargo test
//! --manifest-path fuzz/Cargo.toml`, stable toolchain), and under `cargo +nightly fuzz run`.
//!
//! - [`check_scene_bytes`] (target `scene_parser`): any bytes given to the scene parser give a
//!   scene or one error line; never a panic.
//! - [`check_polygon_bytes`] (target `polygon`): any coordinates given to `Polygon::try_new`
//!   give a typed error, or a polygon whose derived quantities are finite, with a positive area
//!   and second moment, that the near level can test against a unit square.
//!
//! A check that fails panics with what was wrong: that is what libFuzzer records as a crash.

use ballast_contact::{CellParams, detect_pair};
use ballast_geom::{Polygon, Pose, Vec2};
use ballast_scene::scene::{self, parse_scene};

/// The file name the scene parser is given in error messages.
pub const SCENE_FILE_NAME: &str = "fuzz.toml";

/// Vertices decoded per polygon at most: `Polygon::try_new` is quadratic in the count and
/// stones have at most 64 vertices.
pub const MAX_POLYGON_VERTICES: usize = 64;

/// Bytes per vertex in the `polygon` target's input: two little-endian `f64`.
pub const BYTES_PER_VERTEX: usize = 16;

/// Parses `data` (decoded as UTF-8, invalid sequences replaced) as a scene file. An error must
/// be a single line that starts with the file name, as `docs/scene-format.md` promises; a valid
/// scene must survive the stability computations `ballast check` makes from it.
pub fn check_scene_bytes(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    match parse_scene(&text, SCENE_FILE_NAME) {
        Ok(scene) => {
            let limit = scene::explicit_stability_limit(&scene);
            assert!(!limit.is_nan(), "NaN stability limit for a valid scene");
            let dt = scene.simulation.dt;
            assert!(dt.is_finite() && dt > 0.0, "a valid scene has the time step {dt}");
            if let Some(c) = scene::stiffest_contact(&scene) {
                assert!(
                    !c.omega.is_nan() && !c.critical_step.is_nan(),
                    "NaN contact frequency: {c:?}"
                );
            }
        }
        Err(e) => {
            let line = e.to_string();
            assert!(!line.contains('\n'), "the error is not one line: {line:?}");
            assert!(
                line.starts_with(SCENE_FILE_NAME),
                "the error does not start with the file: {line:?}"
            );
        }
    }
}

/// Decodes vertices from `data`: 16 bytes each (x, y as little-endian `f64`, so NaN, infinities,
/// subnormals and huge values all occur), at most [`MAX_POLYGON_VERTICES`]; trailing bytes are
/// ignored.
pub fn polygon_from_bytes(data: &[u8]) -> Vec<Vec2> {
    data.chunks_exact(BYTES_PER_VERTEX)
        .take(MAX_POLYGON_VERTICES)
        .map(|chunk| {
            let (x, y) = chunk.split_at(8);
            let f = |b: &[u8]| f64::from_le_bytes(b.try_into().expect("8 bytes"));
            Vec2::new(f(x), f(y))
        })
        .collect()
}

/// The inverse of [`polygon_from_bytes`], for seed corpora and regressions.
pub fn polygon_bytes(vertices: &[Vec2]) -> Vec<u8> {
    vertices
        .iter()
        .flat_map(|v| v.x.to_le_bytes().into_iter().chain(v.y.to_le_bytes()))
        .collect()
}

/// Builds a polygon from the coordinates in `data` and checks it (see [`check_polygon`]).
pub fn check_polygon_bytes(data: &[u8]) {
    let vertices = polygon_from_bytes(data);
    match Polygon::try_new(vertices.clone()) {
        Ok(polygon) => check_polygon(&polygon, &vertices),
        Err(e) => {
            let message = e.to_string();
            assert!(!message.is_empty() && !message.contains('\n'), "{message:?}");
        }
    }
}

/// What a constructed polygon must satisfy: finite derived quantities, positive area and second
/// moment (a body of it has a mass and an inertia), and a near-level test against a unit square
/// that does not panic and reports finite depths within the cell.
pub fn check_polygon(p: &Polygon, input: &[Vec2]) {
    let area = p.area();
    assert!(area.is_finite() && area > 0.0, "area {area} of {input:?}");
    assert!(p.centroid().is_finite(), "centroid {} of {input:?}", p.centroid());
    let moment = p.second_moment();
    assert!(
        moment.is_finite() && moment > 0.0,
        "second moment {moment} of {input:?}"
    );
    assert!(
        p.bounding_radius().is_finite(),
        "bounding radius {} of {input:?}",
        p.bounding_radius()
    );
    for j in 0..p.len() {
        let length = p.edge_length(j);
        assert!(
            length.is_finite() && length > 0.0,
            "edge {j} length {length} of {input:?}"
        );
        assert!(p.edge_direction(j).is_finite(), "edge {j} direction of {input:?}");
        assert!(p.bisector(j).is_finite(), "bisector {j} of {input:?}");
    }
    let square = Polygon::rectangle(1.0, 1.0).expect("the unit square is a polygon");
    let (centred, _) = p.centered();
    let cell = CellParams {
        depth: 0.05,
        margin: 0.01,
    };
    let mut contacts = Vec::new();
    // As given (world coordinates, identity pose), and centred on the square's top edge.
    for (shape, pose) in [
        (p, Pose::default()),
        (&centred, Pose::new(Vec2::new(0.1, 0.5), 0.3)),
    ] {
        contacts.clear();
        let counts = detect_pair(shape, &pose, &square, &Pose::default(), cell, &mut contacts);
        assert_eq!(counts.contacts, contacts.len());
        for c in &contacts {
            assert!(
                c.depth.is_finite() && c.depth > -cell.margin && c.depth <= cell.depth,
                "contact depth {} outside the cell for {input:?}",
                c.depth
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::{Path, PathBuf};

    fn repo() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
    }

    /// Files of `dir` (sorted), none if it does not exist.
    fn files(dir: &Path) -> Vec<PathBuf> {
        let mut out: Vec<PathBuf> = std::fs::read_dir(dir)
            .map(|rd| {
                rd.filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.is_file())
                    .collect()
            })
            .unwrap_or_default();
        out.sort();
        out
    }

    #[test]
    fn scene_seeds_and_regressions_pass_the_scene_check() {
        let mut count = 0;
        for dir in [
            "tests/scenes",
            "tests/bad-scenes",
            "examples",
            "fuzz/regressions/scene_parser",
        ] {
            for path in files(&repo().join(dir)) {
                let bytes = std::fs::read(&path).expect("read");
                check_scene_bytes(&bytes);
                // Truncations are the commonest mutation: every tenth of the file.
                for k in 1..10 {
                    check_scene_bytes(&bytes[..bytes.len() * k / 10]);
                }
                count += 1;
            }
        }
        assert!(count > 70, "only {count} seed files");
    }

    #[test]
    fn polygon_seeds_and_regressions_pass_the_polygon_check() {
        let v = Vec2::new;
        let seeds: Vec<Vec<Vec2>> = vec![
            vec![v(0.0, 0.0), v(1.0, 0.0), v(1.0, 1.0), v(0.0, 1.0)],
            vec![v(0.0, 0.0), v(0.0, 1.0), v(1.0, 0.0)],
            vec![
                v(0.0, 0.0),
                v(2.0, 0.0),
                v(2.0, 1.0),
                v(1.0, 1.0),
                v(1.0, 2.0),
                v(0.0, 2.0),
            ],
            vec![v(0.0, 0.0), v(1.0, 1.0), v(1.0, 0.0), v(0.0, 1.0)],
            vec![v(0.0, 0.0), v(1.0, 0.0), v(2.0, 0.0)],
            vec![v(f64::NAN, 0.0), v(1.0, 0.0), v(0.0, 1.0)],
            vec![v(0.02, 0.48), v(0.03, 0.49), v(0.01, 0.52)],
        ];
        for s in &seeds {
            let bytes = polygon_bytes(s);
            assert_eq!(polygon_from_bytes(&bytes).len(), s.len());
            check_polygon_bytes(&bytes);
        }
        for path in files(&repo().join("fuzz/regressions/polygon")) {
            check_polygon_bytes(&std::fs::read(&path).expect("read"));
        }
    }

    #[test]
    fn polygon_bytes_round_trip() {
        let vs = vec![Vec2::new(1.5, -2.0), Vec2::new(f64::INFINITY, 0.0)];
        let back = polygon_from_bytes(&polygon_bytes(&vs));
        assert_eq!(back, vs);
        assert!(polygon_from_bytes(&[0u8; 15]).is_empty());
    }
}
