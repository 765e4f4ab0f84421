//! VTK XML output for ParaView: one PolyData file (`.vtp`) per snapshot and a collection file
//! (`.pvd`) that lists the snapshots with their times.
//!
//! Each body is one polygon cell (`<Polys>`); points are the body's world vertices with
//! z = 0, not shared between bodies. The walls of the box follow the bodies as cells of their
//! own ([`write_vtp_with_walls`]), so the box is visible in ParaView (and moves when it
//! vibrates). Cell data: `id` (Int64, -1 for a wall), `wall` (Int64, 1 for a wall, 0 for a
//! body), `velocity` (Float64, 3 components, z = 0, m/s), `angular_velocity` (Float64, rad/s)
//! and `force` (Float64, N; 0 for walls).
//! The format is the "VTK XML file formats" specification of Kitware (VTKFile type="PolyData",
//! version 1.0), in ASCII: numbers are written with Rust's shortest round-trip representation
//! in scientific notation, so values read back bit for bit. Files are written atomically.

use std::io::{self, Write};
use std::path::{Path, PathBuf};

use ballast_geom::Vec2;
use thiserror::Error;

use crate::atomic::write_atomic_with;

/// One stone as written to VTK.
#[derive(Debug, Clone, PartialEq)]
pub struct VtkBody {
    /// World vertices (m), in order around the outline.
    pub vertices: Vec<Vec2>,
    /// Stable body identifier (must fit in a signed 64-bit integer).
    pub id: u64,
    /// Velocity of the centroid (m/s).
    pub velocity: Vec2,
    /// Angular velocity (rad/s, counter-clockwise positive).
    pub angular_velocity: f64,
    /// Magnitude of the resultant contact force on the body (N).
    pub force: f64,
}

/// Errors of the VTK writers.
#[derive(Debug, Error)]
pub enum VtkError {
    /// A body has fewer than three vertices and is not a polygon.
    #[error("body {body} has {vertices} vertices; a polygon needs at least 3")]
    DegenerateBody {
        /// Index of the body in the input slice.
        body: usize,
        /// Number of vertices it has.
        vertices: usize,
    },
    /// A coordinate or field value is NaN or infinite.
    #[error("body {body}: {field} is not finite")]
    NonFinite {
        /// Index of the body in the input slice.
        body: usize,
        /// Which quantity.
        field: &'static str,
    },
    /// A body id does not fit VTK's Int64.
    #[error("body {body}: id {id} does not fit in Int64")]
    IdOutOfRange {
        /// Index of the body in the input slice.
        body: usize,
        /// The id given.
        id: u64,
    },
    /// A collection entry has a non-finite time.
    #[error("collection entry {index}: time {time} is not finite")]
    NonFiniteTime {
        /// Index of the entry.
        index: usize,
        /// The time given (s).
        time: f64,
    },
    /// Writing the file failed.
    #[error("I/O error on {path}: {source}")]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: io::Error,
    },
}

/// One wall of the box as written to VTK.
#[derive(Debug, Clone, PartialEq)]
pub struct VtkWall {
    /// World vertices (m), in order around the outline.
    pub vertices: Vec<Vec2>,
    /// Velocity of the wall (m/s): zero unless the box vibrates.
    pub velocity: Vec2,
}

/// Writes the bodies as one VTK XML PolyData file (`.vtp`), atomically.
///
/// Nothing is written if any body is invalid (fewer than 3 vertices, non-finite values, id
/// above `i64::MAX`).
pub fn write_vtp(path: &Path, bodies: &[VtkBody]) -> Result<(), VtkError> {
    write_vtp_with_walls(path, bodies, &[])
}

/// [`write_vtp`] with the walls of the box after the bodies (`id` -1, `wall` 1).
pub fn write_vtp_with_walls(path: &Path, bodies: &[VtkBody], walls: &[VtkWall]) -> Result<(), VtkError> {
    validate(bodies)?;
    let wall_bodies: Vec<VtkBody> = walls
        .iter()
        .map(|w| VtkBody {
            vertices: w.vertices.clone(),
            id: 0,
            velocity: w.velocity,
            angular_velocity: 0.0,
            force: 0.0,
        })
        .collect();
    validate(&wall_bodies)?;
    let ids: Vec<i64> = bodies
        .iter()
        .map(|b| b.id as i64)
        .chain(walls.iter().map(|_| -1))
        .collect();
    let is_wall: Vec<bool> = bodies
        .iter()
        .map(|_| false)
        .chain(walls.iter().map(|_| true))
        .collect();
    let all: Vec<VtkBody> = bodies.iter().cloned().chain(wall_bodies).collect();
    let bodies = &all[..];
    let point_count: usize = bodies.iter().map(|body| body.vertices.len()).sum();
    write_atomic_with(path, |out| -> io::Result<()> {
        writeln!(out, r#"<?xml version="1.0"?>"#)?;
        writeln!(
            out,
            r#"<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" header_type="UInt64">"#
        )?;
        writeln!(out, "  <PolyData>")?;
        writeln!(
            out,
            r#"    <Piece NumberOfPoints="{point_count}" NumberOfVerts="0" NumberOfLines="0" NumberOfStrips="0" NumberOfPolys="{}">"#,
            bodies.len()
        )?;

        writeln!(out, "      <Points>")?;
        writeln!(
            out,
            r#"        <DataArray type="Float64" Name="Points" NumberOfComponents="3" format="ascii">"#
        )?;
        for body in bodies {
            for vertex in &body.vertices {
                writeln!(out, "          {:e} {:e} 0", vertex.x, vertex.y)?;
            }
        }
        writeln!(out, "        </DataArray>")?;
        writeln!(out, "      </Points>")?;

        writeln!(out, "      <Polys>")?;
        writeln!(
            out,
            r#"        <DataArray type="Int64" Name="connectivity" format="ascii">"#
        )?;
        let mut next_point = 0usize;
        for body in bodies {
            write!(out, "         ")?;
            for _ in &body.vertices {
                write!(out, " {next_point}")?;
                next_point += 1;
            }
            writeln!(out)?;
        }
        writeln!(out, "        </DataArray>")?;
        writeln!(
            out,
            r#"        <DataArray type="Int64" Name="offsets" format="ascii">"#
        )?;
        // `offsets[i]` is the end (exclusive) of cell i's run in `connectivity`.
        let mut offset = 0usize;
        for body in bodies {
            offset += body.vertices.len();
            writeln!(out, "          {offset}")?;
        }
        writeln!(out, "        </DataArray>")?;
        writeln!(out, "      </Polys>")?;

        writeln!(out, r#"      <CellData Scalars="force" Vectors="velocity">"#)?;
        writeln!(
            out,
            r#"        <DataArray type="Int64" Name="id" format="ascii">"#
        )?;
        for id in &ids {
            writeln!(out, "          {id}")?;
        }
        writeln!(out, "        </DataArray>")?;
        writeln!(
            out,
            r#"        <DataArray type="Int64" Name="wall" format="ascii">"#
        )?;
        for wall in &is_wall {
            writeln!(out, "          {}", u8::from(*wall))?;
        }
        writeln!(out, "        </DataArray>")?;
        writeln!(
            out,
            r#"        <DataArray type="Float64" Name="velocity" NumberOfComponents="3" format="ascii">"#
        )?;
        for body in bodies {
            writeln!(out, "          {:e} {:e} 0", body.velocity.x, body.velocity.y)?;
        }
        writeln!(out, "        </DataArray>")?;
        for (name, value) in [
            (
                "angular_velocity",
                (|body: &VtkBody| body.angular_velocity) as fn(&VtkBody) -> f64,
            ),
            ("force", |body: &VtkBody| body.force),
        ] {
            writeln!(
                out,
                r#"        <DataArray type="Float64" Name="{name}" format="ascii">"#
            )?;
            for body in bodies {
                writeln!(out, "          {:e}", value(body))?;
            }
            writeln!(out, "        </DataArray>")?;
        }
        writeln!(out, "      </CellData>")?;
        writeln!(out, "    </Piece>")?;
        writeln!(out, "  </PolyData>")?;
        writeln!(out, "</VTKFile>")?;
        Ok(())
    })
    .map_err(|source| VtkError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes a ParaView collection (`.pvd`) listing `(time in s, file path relative to the .pvd)`
/// entries, atomically. ParaView animates the listed files in time order.
pub fn write_pvd(path: &Path, entries: &[(f64, String)]) -> Result<(), VtkError> {
    if let Some((index, (time, _))) = entries
        .iter()
        .enumerate()
        .find(|(_, (time, _))| !time.is_finite())
    {
        return Err(VtkError::NonFiniteTime { index, time: *time });
    }
    write_atomic_with(path, |out| -> io::Result<()> {
        writeln!(out, r#"<?xml version="1.0"?>"#)?;
        writeln!(
            out,
            r#"<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">"#
        )?;
        writeln!(out, "  <Collection>")?;
        for (time, file) in entries {
            writeln!(
                out,
                r#"    <DataSet timestep="{time:e}" group="" part="0" file="{}"/>"#,
                escape_attribute(file)
            )?;
        }
        writeln!(out, "  </Collection>")?;
        writeln!(out, "</VTKFile>")?;
        Ok(())
    })
    .map_err(|source| VtkError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn validate(bodies: &[VtkBody]) -> Result<(), VtkError> {
    for (index, body) in bodies.iter().enumerate() {
        if body.vertices.len() < 3 {
            return Err(VtkError::DegenerateBody {
                body: index,
                vertices: body.vertices.len(),
            });
        }
        let non_finite = |field| VtkError::NonFinite { body: index, field };
        if body.vertices.iter().any(|vertex| !vertex.is_finite()) {
            return Err(non_finite("a vertex"));
        }
        if !body.velocity.is_finite() {
            return Err(non_finite("velocity"));
        }
        if !body.angular_velocity.is_finite() {
            return Err(non_finite("angular_velocity"));
        }
        if !body.force.is_finite() {
            return Err(non_finite("force"));
        }
        if i64::try_from(body.id).is_err() {
            return Err(VtkError::IdOutOfRange {
                body: index,
                id: body.id,
            });
        }
    }
    Ok(())
}

/// Escapes the five XML special characters for use inside a double-quoted attribute.
fn escape_attribute(text: &str) -> String {
    let mut escaped = String::with_capacity(text.len());
    for character in text.chars() {
        match character {
            '&' => escaped.push_str("&amp;"),
            '<' => escaped.push_str("&lt;"),
            '>' => escaped.push_str("&gt;"),
            '"' => escaped.push_str("&quot;"),
            '\'' => escaped.push_str("&apos;"),
            other => escaped.push(other),
        }
    }
    escaped
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_attribute_specials() {
        assert_eq!(
            escape_attribute(r#"a&b<"c">'"#),
            "a&amp;b&lt;&quot;c&quot;&gt;&apos;"
        );
    }

    #[test]
    fn rejects_bad_bodies_before_writing() {
        let triangle = vec![Vec2::ZERO, Vec2::X, Vec2::Y];
        let body = |vertices: Vec<Vec2>, force: f64, id: u64| VtkBody {
            vertices,
            id,
            velocity: Vec2::ZERO,
            angular_velocity: 0.0,
            force,
        };
        let path = std::env::temp_dir().join("ballast-vtk-never-written.vtp");
        let _ = std::fs::remove_file(&path);
        assert!(matches!(
            write_vtp(&path, &[body(vec![Vec2::ZERO, Vec2::X], 0.0, 1)]),
            Err(VtkError::DegenerateBody { body: 0, vertices: 2 })
        ));
        assert!(matches!(
            write_vtp(&path, &[body(triangle.clone(), f64::NAN, 1)]),
            Err(VtkError::NonFinite {
                body: 0,
                field: "force"
            })
        ));
        assert!(matches!(
            write_vtp(&path, &[body(triangle, 1.0, u64::MAX)]),
            Err(VtkError::IdOutOfRange { .. })
        ));
        assert!(!path.exists());
    }
}
