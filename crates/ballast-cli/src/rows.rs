//! The CSV files of an output directory, each one serde row type read and written through the
//! `csv` crate: `shapes.csv` ([`ShapeRow`]), `states/NNNNN.csv` and `final_state.csv`
//! ([`StateRow`], after a `# t = T` line), `bodies.csv` ([`BodyRow`]), `contacts.csv`
//! ([`ContactRow`]), `track.csv` ([`TrackRow`]) and `porosity_local.csv` ([`PorosityRow`]).
//! (`timeseries.csv` is [`crate::run::Sample`].)
//!
//! Numbers are written as Rust's `Display` writes an `f64` (the shortest text that reads back to
//! the same bits, never an exponent), so a file reads back bitwise. Every file is written
//! atomically ([`crate::atomic`]); a write error is returned, never dropped. Reading stops at
//! the first damaged row with a [`TableError`] naming the file, the row and the field.

use crate::atomic::write_atomic_from_vec;
use ballast_geom::Vec2;
use ballast_scene::build::Role;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Writes an `f64` as `Display` does (`1`, not `1.0`; `0.0001`, not `1e-4`) in text formats;
/// binary ones (the checkpoint's postcard) get the number itself.
fn plain<S: Serializer>(value: &f64, serializer: S) -> Result<S::Ok, S::Error> {
    if serializer.is_human_readable() {
        serializer.collect_str(value)
    } else {
        serializer.serialize_f64(*value)
    }
}

/// Between a field name and the message in a custom deserialization error (csv does not say
/// which field a custom error came from).
const FIELD_SEPARATOR: &str = ": ";

/// The body-frame outline of a body in `shapes.csv`: `x y` pairs separated by `;`.
#[derive(Debug, Clone, PartialEq)]
pub struct Outline(pub Vec<Vec2>);

impl fmt::Display for Outline {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (k, v) in self.0.iter().enumerate() {
            if k > 0 {
                f.write_str(";")?;
            }
            write!(f, "{} {}", v.x, v.y)?;
        }
        Ok(())
    }
}

impl Serialize for Outline {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Outline {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        let mut vertices = Vec::new();
        for (k, pair) in text.split(';').enumerate() {
            let mut xy = pair.split(' ').map(str::parse::<f64>);
            match (xy.next(), xy.next(), xy.next()) {
                (Some(Ok(x)), Some(Ok(y)), None) => vertices.push(Vec2::new(x, y)),
                _ => {
                    // Named, since csv locates the field only of its own parse errors.
                    return Err(serde::de::Error::custom(format!(
                        "vertices{FIELD_SEPARATOR}vertex {k}: `{pair}` is not two numbers `x y`"
                    )));
                }
            }
        }
        Ok(Self(vertices))
    }
}

/// One number per sleeper in one field of `timeseries.csv`, in sleeper id order, separated by
/// `;` (one sleeper: the bare number; no sleepers: empty).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PerSleeper(pub Vec<f64>);

impl fmt::Display for PerSleeper {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (k, v) in self.0.iter().enumerate() {
            if k > 0 {
                f.write_str(";")?;
            }
            write!(f, "{v}")?;
        }
        Ok(())
    }
}

impl Serialize for PerSleeper {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        if serializer.is_human_readable() {
            serializer.collect_str(self)
        } else {
            self.0.serialize(serializer)
        }
    }
}

impl<'de> Deserialize<'de> for PerSleeper {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        if !deserializer.is_human_readable() {
            return Vec::<f64>::deserialize(deserializer).map(Self);
        }
        let text = String::deserialize(deserializer)?;
        if text.is_empty() {
            return Ok(Self(Vec::new()));
        }
        text.split(';')
            .map(|v| {
                v.parse::<f64>()
                    .map_err(|e| serde::de::Error::custom(format!("`{v}` is not a number ({e})")))
            })
            .collect::<Result<Vec<f64>, D::Error>>()
            .map(Self)
    }
}

/// A body as the output files name it: its scene id (`[[body]]` entries, then sleepers, then
/// stones, as `docs/scene-format.md` numbers them), or, for a wall of the box, the wall's name
/// (`floor`, `left`, `right`). Written as the bare number or name.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum BodyRef {
    /// A body with a scene id.
    Body(u32),
    /// A wall of the box, by name.
    Wall(String),
}

impl fmt::Display for BodyRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Body(id) => write!(f, "{id}"),
            Self::Wall(name) => f.write_str(name),
        }
    }
}

impl Serialize for BodyRef {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for BodyRef {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        // A number is an id (one that no body has is found by the reader's checks); a word is
        // a wall's name.
        Ok(match text.parse::<u32>() {
            Ok(id) => Self::Body(id),
            Err(_) => Self::Wall(text),
        })
    }
}

/// One row of `shapes.csv`: every world body, walls included, so that saved states can be
/// redrawn.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShapeRow {
    /// Index of the body in the world (the row of the state files).
    pub world_index: usize,
    /// Scene id, or the wall's name.
    pub id: BodyRef,
    /// What it is.
    pub role: Role,
    /// Whether it never moves (walls of a box that does not vibrate, fixed bodies).
    pub fixed: bool,
    /// Body-frame vertices, m.
    pub vertices: Outline,
    /// Whether it moves on a prescribed path (the walls of a vibrating box, bodies and sleepers
    /// with a `motion`).
    pub driven: bool,
}

/// One row of a state file: the pose, velocity and summed contact force of a world body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateRow {
    /// Index of the body in the world.
    pub world_index: usize,
    /// Centroid x, m.
    #[serde(serialize_with = "plain")]
    pub x: f64,
    /// Centroid y, m.
    #[serde(serialize_with = "plain")]
    pub y: f64,
    /// Angle, rad.
    #[serde(serialize_with = "plain")]
    pub angle: f64,
    /// Velocity x, m/s.
    #[serde(serialize_with = "plain")]
    pub vx: f64,
    /// Velocity y, m/s.
    #[serde(serialize_with = "plain")]
    pub vy: f64,
    /// Angular velocity, rad/s.
    #[serde(serialize_with = "plain")]
    pub omega: f64,
    /// Sum of the contact force magnitudes on the body, N.
    #[serde(serialize_with = "plain")]
    pub force: f64,
    /// Scene id, or the wall's name (last, so that the numbers keep their columns).
    pub id: BodyRef,
}

/// One row of `bodies.csv`: the final state of a body with a scene id.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BodyRow {
    /// Scene id.
    pub id: u32,
    /// Centroid x, m.
    #[serde(serialize_with = "plain")]
    pub x: f64,
    /// Centroid y, m.
    #[serde(serialize_with = "plain")]
    pub y: f64,
    /// Angle, rad.
    #[serde(serialize_with = "plain")]
    pub angle: f64,
    /// Velocity x, m/s.
    #[serde(serialize_with = "plain")]
    pub vx: f64,
    /// Velocity y, m/s.
    #[serde(serialize_with = "plain")]
    pub vy: f64,
    /// Angular velocity, rad/s.
    #[serde(serialize_with = "plain")]
    pub omega: f64,
    /// Area, m^2.
    #[serde(serialize_with = "plain")]
    pub area: f64,
}

/// One row of `contacts.csv`: an active contact element of the final state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContactRow {
    /// The body owning the vertex.
    pub from: BodyRef,
    /// The body owning the edge.
    pub to: BodyRef,
    /// Magnitude of the contact force, N.
    #[serde(serialize_with = "plain")]
    pub force: f64,
    /// The contact point (the vertex), x, m.
    #[serde(serialize_with = "plain")]
    pub x: f64,
    /// The contact point (the vertex), y, m.
    #[serde(serialize_with = "plain")]
    pub y: f64,
}

/// One row of `track.csv`: a tracked body at one sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrackRow {
    /// Time, s.
    #[serde(serialize_with = "plain")]
    pub t: f64,
    /// Scene id.
    pub id: usize,
    /// Centroid x, m.
    #[serde(serialize_with = "plain")]
    pub x: f64,
    /// Centroid y, m.
    #[serde(serialize_with = "plain")]
    pub y: f64,
    /// Angle, rad.
    #[serde(serialize_with = "plain")]
    pub angle: f64,
    /// Velocity x, m/s.
    #[serde(serialize_with = "plain")]
    pub vx: f64,
    /// Velocity y, m/s.
    #[serde(serialize_with = "plain")]
    pub vy: f64,
    /// Angular velocity, rad/s.
    #[serde(serialize_with = "plain")]
    pub omega: f64,
}

/// One row of `porosity_local.csv`: a window of the local porosity grid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PorosityRow {
    /// Row of the grid, from the floor up.
    pub row: usize,
    /// Column, from the left wall.
    pub col: usize,
    /// Window, m.
    #[serde(serialize_with = "plain")]
    pub x_min: f64,
    /// Window, m.
    #[serde(serialize_with = "plain")]
    pub y_min: f64,
    /// Window, m.
    #[serde(serialize_with = "plain")]
    pub x_max: f64,
    /// Window, m.
    #[serde(serialize_with = "plain")]
    pub y_max: f64,
    /// Porosity of the window.
    #[serde(serialize_with = "plain")]
    pub porosity: f64,
    /// Whether the window is in the bed: at most half of it above the free surface
    /// (docs/porosity.md); the picture leaves the others white.
    pub in_bed: bool,
}

/// A row type of one CSV file, with the header line of that file.
pub trait Table: Serialize + DeserializeOwned {
    /// The column names, in order (the serde field names).
    const HEADER: &'static [&'static str];
}

impl Table for ShapeRow {
    const HEADER: &'static [&'static str] = &["world_index", "id", "role", "fixed", "vertices", "driven"];
}

impl Table for StateRow {
    const HEADER: &'static [&'static str] = &[
        "world_index",
        "x",
        "y",
        "angle",
        "vx",
        "vy",
        "omega",
        "force",
        "id",
    ];
}

impl Table for BodyRow {
    const HEADER: &'static [&'static str] = &["id", "x", "y", "angle", "vx", "vy", "omega", "area"];
}

impl Table for ContactRow {
    const HEADER: &'static [&'static str] = &["from", "to", "force", "x", "y"];
}

impl Table for TrackRow {
    const HEADER: &'static [&'static str] = &["t", "id", "x", "y", "angle", "vx", "vy", "omega"];
}

impl Table for PorosityRow {
    const HEADER: &'static [&'static str] = &[
        "row", "col", "x_min", "y_min", "x_max", "y_max", "porosity", "in_bed",
    ];
}

/// A table that could not be written or read.
#[derive(Debug, Error)]
pub enum TableError {
    /// The file could not be opened, read or written.
    #[error("{}: {message}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A row is damaged or cut short.
    #[error("{}: row {row} (line {line}), field `{field}`: {message}", path.display())]
    Row {
        /// The file.
        path: PathBuf,
        /// Data row, from 1 (the header is not counted).
        row: u64,
        /// Line of the file, from 1.
        line: u64,
        /// Name of the field (its column header).
        field: String,
        /// What is wrong.
        message: String,
    },
    /// The header line is not the one this file has.
    #[error("{}: line {line}: expected the header `{expected}`, found `{found}`", path.display())]
    Header {
        /// The file.
        path: PathBuf,
        /// Line of the header, from 1.
        line: u64,
        /// The header of the row type.
        expected: String,
        /// The header in the file.
        found: String,
    },
}

fn io_error(path: &Path, e: impl fmt::Display) -> TableError {
    TableError::Io {
        path: path.to_path_buf(),
        message: crate::atomic::without_path_prefix(&e.to_string(), path),
    }
}

/// The bytes of a table: the verbatim `preamble` (the `# t = T` line of the state files; empty
/// for the others), the header (also for no rows) and the rows.
pub fn table_bytes<R: Table>(preamble: &str, rows: &[R]) -> Result<Vec<u8>, csv::Error> {
    let mut buffer = preamble.as_bytes().to_vec();
    let mut writer = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(&mut buffer);
    writer.write_record(R::HEADER)?;
    for row in rows {
        writer.serialize(row)?;
    }
    writer.flush()?;
    drop(writer);
    Ok(buffer)
}

/// Writes [`table_bytes`] to `path` atomically.
pub fn write_table<R: Table>(path: &Path, preamble: &str, rows: &[R]) -> Result<(), TableError> {
    write_atomic_from_vec(path, |buffer| -> Result<(), std::io::Error> {
        *buffer = table_bytes(preamble, rows).map_err(std::io::Error::other)?;
        Ok(())
    })
    .map_err(|e| io_error(path, e))
}

/// Reads the rows of `text` (the content of `path` after its first `skipped_lines` lines),
/// checking the header.
pub fn parse_table<R: Table>(path: &Path, text: &str, skipped_lines: u64) -> Result<Vec<R>, TableError> {
    let header = R::HEADER;
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_reader(text.as_bytes());
    let found = reader.headers().map_err(|e| io_error(path, e))?.clone();
    if found.iter().ne(header.iter().copied()) {
        return Err(TableError::Header {
            path: path.to_path_buf(),
            line: skipped_lines + 1,
            expected: header.join(","),
            found: found.iter().collect::<Vec<_>>().join(","),
        });
    }
    let mut rows = Vec::new();
    for (k, record) in reader.deserialize::<R>().enumerate() {
        let row = k as u64 + 1;
        match record {
            Ok(r) => rows.push(r),
            Err(e) => return Err(row_error(path, skipped_lines, row, header, e)),
        }
    }
    Ok(rows)
}

/// A csv error of data row `row` in the words of [`TableError::Row`].
fn row_error(path: &Path, skipped_lines: u64, row: u64, header: &[&str], e: csv::Error) -> TableError {
    let line = e.position().map_or(row + 1, |p| p.line()) + skipped_lines;
    let (field, message) = match e.kind() {
        csv::ErrorKind::Deserialize { err, .. } => {
            if let (None, csv::DeserializeErrorKind::Message(m)) = (err.field(), err.kind())
                && let Some((name, rest)) = m.split_once(FIELD_SEPARATOR)
                && header.contains(&name)
            {
                return TableError::Row {
                    path: path.to_path_buf(),
                    row,
                    line,
                    field: name.to_owned(),
                    message: rest.to_owned(),
                };
            }
            let index = err.field().map_or(0, |f| f as usize);
            let message = match err.kind() {
                csv::DeserializeErrorKind::ParseFloat(_) => "not a number".to_owned(),
                csv::DeserializeErrorKind::ParseInt(_) => "not an integer".to_owned(),
                csv::DeserializeErrorKind::ParseBool(_) => "not `true` or `false`".to_owned(),
                csv::DeserializeErrorKind::Message(m) => m.clone(),
                other => other.to_string(),
            };
            (index, message)
        }
        csv::ErrorKind::UnequalLengths { len, .. } if (*len as usize) < header.len() => {
            (*len as usize, "missing (the row is cut short)".to_owned())
        }
        csv::ErrorKind::UnequalLengths { len, .. } => (
            header.len().saturating_sub(1),
            format!("{len} fields, expected {}", header.len()),
        ),
        other => (0, format!("{other:?}")),
    };
    TableError::Row {
        path: path.to_path_buf(),
        row,
        line,
        field: header.get(field).copied().unwrap_or("?").to_owned(),
        message,
    }
}

/// Reads a whole table file.
pub fn read_table<R: Table>(path: &Path) -> Result<Vec<R>, TableError> {
    let text = std::fs::read_to_string(path).map_err(|e| io_error(path, e))?;
    parse_table(path, &text, 0)
}

/// The first line of a state file.
pub const TIME_PREFIX: &str = "# t = ";

/// The `# t = T` line that starts a state file at time `t`.
pub fn time_line(t: f64) -> String {
    format!("{TIME_PREFIX}{t}\n")
}

/// Reads a state file: its time and its rows.
pub fn read_state_table(path: &Path) -> Result<(f64, Vec<StateRow>), TableError> {
    let text = std::fs::read_to_string(path).map_err(|e| io_error(path, e))?;
    let (first, rest) = text.split_once('\n').unwrap_or((&text, ""));
    let t = first
        .strip_prefix(TIME_PREFIX)
        .and_then(|v| v.parse::<f64>().ok())
        .ok_or_else(|| io_error(path, "line 1: missing time header `# t = T`"))?;
    Ok((t, parse_table(path, rest, 1)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Awkward numbers: tiny, huge, negative zero, many digits, integers.
    const NUMBERS: [f64; 6] = [1e-300, 1.7976931348623157e308, -0.0, 0.1 + 0.2, 3.0, -2.5e-7];

    fn state(k: usize) -> StateRow {
        let n = |j: usize| NUMBERS[(k + j) % NUMBERS.len()];
        StateRow {
            world_index: k,
            x: n(0),
            y: n(1),
            angle: n(2),
            vx: n(3),
            vy: n(4),
            omega: n(5),
            force: n(6),
            id: if k == 0 {
                BodyRef::Wall("floor".into())
            } else {
                BodyRef::Body(k as u32)
            },
        }
    }

    fn bits(rows: &[StateRow]) -> Vec<[u64; 7]> {
        rows.iter()
            .map(|r| [r.x, r.y, r.angle, r.vx, r.vy, r.omega, r.force].map(f64::to_bits))
            .collect()
    }

    fn round_trip<R: Table + PartialEq + fmt::Debug>(rows: &[R]) {
        let bytes = table_bytes("", rows).expect("write");
        let text = String::from_utf8(bytes).expect("utf-8");
        let back: Vec<R> = parse_table(Path::new("t.csv"), &text, 0).expect("read back");
        assert_eq!(back, rows, "{text}");
    }

    #[test]
    fn every_row_type_reads_back_what_it_wrote() {
        let states: Vec<StateRow> = (0..6).map(state).collect();
        let bytes = table_bytes(&time_line(-0.125), &states).expect("write");
        let text = String::from_utf8(bytes).expect("utf-8");
        let (first, rest) = text.split_once('\n').expect("two lines");
        assert_eq!(first, "# t = -0.125");
        let back: Vec<StateRow> = parse_table(Path::new("s.csv"), rest, 1).expect("read back");
        assert_eq!(bits(&back), bits(&states), "bitwise");
        round_trip(&[ShapeRow {
            world_index: 0,
            id: BodyRef::Wall("left".into()),
            role: Role::Wall,
            fixed: true,
            driven: false,
            vertices: Outline(vec![
                Vec2::new(0.1, -0.2),
                Vec2::new(1e-9, 3.0),
                Vec2::new(-1.5, 2.0),
            ]),
        }]);
        round_trip(&[BodyRow {
            id: 7,
            x: 0.1,
            y: 0.2,
            angle: -3.0,
            vx: 1e-12,
            vy: 0.0,
            omega: 2.5,
            area: 0.0004,
        }]);
        round_trip(&[
            ContactRow {
                from: BodyRef::Body(3),
                to: BodyRef::Wall("floor".into()),
                force: 12.5,
                x: 0.25,
                y: -0.001,
            },
            ContactRow {
                from: BodyRef::Wall("right".into()),
                to: BodyRef::Body(0),
                force: 1e-3,
                x: 1.0,
                y: 0.5,
            },
        ]);
        round_trip(&[TrackRow {
            t: -0.01,
            id: 2,
            x: 0.5,
            y: 0.25,
            angle: 0.0,
            vx: 1.0,
            vy: -1.0,
            omega: 0.5,
        }]);
        round_trip(&[PorosityRow {
            row: 1,
            col: 2,
            x_min: 0.0,
            y_min: 0.1,
            x_max: 0.2,
            y_max: 0.3,
            porosity: 0.375,
            in_bed: true,
        }]);
        // No rows: the header alone, as `contacts.csv` of a bed without contacts.
        assert_eq!(
            table_bytes::<ContactRow>("", &[]).expect("write"),
            b"from,to,force,x,y\n"
        );
    }

    /// The files keep the text they had when written with `Display` (no `1.0`, no exponent).
    #[test]
    fn numbers_are_written_as_display_writes_them() {
        let row = ContactRow {
            from: BodyRef::Body(1),
            to: BodyRef::Wall("floor".into()),
            force: 3.0,
            x: 0.5,
            y: 0.0,
        };
        let small = ContactRow {
            force: 1e-7,
            ..row.clone()
        };
        let text = String::from_utf8(table_bytes("", &[row, small]).expect("write")).expect("utf-8");
        assert_eq!(
            text,
            "from,to,force,x,y\n1,floor,3,0.5,0\n1,floor,0.0000001,0.5,0\n"
        );
    }

    fn error_of(text: &str) -> String {
        match parse_table::<StateRow>(Path::new("out/states/00003.csv"), text, 1) {
            Ok(rows) => panic!("read {} rows of a damaged table", rows.len()),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn a_damaged_row_names_the_file_the_row_and_the_field() {
        let header = "world_index,x,y,angle,vx,vy,omega,force,id\n";
        let good = "0,0,0,0,0,0,0,0,floor\n";
        assert_eq!(
            error_of(&format!("{header}{good}1,0,0.5,0,x,0,0,0,3\n")),
            "out/states/00003.csv: row 2 (line 4), field `vx`: not a number"
        );
        // Cut short in the middle of a row.
        assert_eq!(
            error_of(&format!("{header}{good}1,0,0.5")),
            "out/states/00003.csv: row 2 (line 4), field `angle`: missing (the row is cut short)"
        );
        assert_eq!(
            error_of(&format!("{header}-1,0,0,0,0,0,0,0,3\n")),
            "out/states/00003.csv: row 1 (line 3), field `world_index`: not an integer"
        );
        assert_eq!(
            error_of("world_index,x,y\n0,0,0\n"),
            "out/states/00003.csv: line 2: expected the header `world_index,x,y,angle,vx,vy,omega,force,id`, \
             found `world_index,x,y`"
        );
        let outline = parse_table::<ShapeRow>(
            Path::new("shapes.csv"),
            "world_index,id,role,fixed,vertices,driven\n0,floor,wall,true,0 0;1 x;1 1,false\n",
            0,
        )
        .expect_err("a bad vertex");
        assert_eq!(
            outline.to_string(),
            "shapes.csv: row 1 (line 2), field `vertices`: vertex 1: `1 x` is not two numbers `x y`"
        );
    }
}
