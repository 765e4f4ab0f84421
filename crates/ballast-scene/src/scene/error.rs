//! The typed error of scene loading, printed as one line that points at the file, the line and
//! column, and the key.

use std::fmt;

use thiserror::Error;

/// A 1-based line and column (in characters) of the scene file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Position {
    /// Line, from 1.
    pub line: usize,
    /// Column, in characters from 1.
    pub column: usize,
}

impl Position {
    /// The position of byte `offset` of `text` (clamped to the text and to a character
    /// boundary).
    pub fn of_offset(text: &str, offset: usize) -> Self {
        let mut offset = offset.min(text.len());
        while !text.is_char_boundary(offset) {
            offset -= 1;
        }
        let before = &text[..offset];
        let line_start = before.rfind('\n').map_or(0, |i| i + 1);
        Self {
            line: before.matches('\n').count() + 1,
            column: before[line_start..].chars().count() + 1,
        }
    }
}

impl fmt::Display for Position {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.line, self.column)
    }
}

/// What kind of defect a scene has, for programs that react to it (the message says the rest).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ErrorKind {
    /// Not valid TOML.
    Syntax,
    /// A key the format does not have.
    UnknownKey,
    /// A required key or section is absent.
    MissingKey,
    /// A value of the wrong TOML type (string for a number, table for an array, ...), or an
    /// array of the wrong length.
    WrongType,
    /// A value out of its range: negative, zero, not finite, not one of the allowed words, ...
    InvalidValue,
    /// Keys that exclude each other are both given, or a key needs another one.
    Conflict,
    /// A name (of a material) that is not defined.
    UnknownName,
    /// A name defined twice, or an id listed twice.
    Duplicate,
    /// A polygon that is not simple, has zero area or too few vertices.
    Geometry,
    /// Bodies that start overlapping deeper than the depth of sensitivity.
    Overlap,
    /// Things that do not fit: stones in the box, sleepers on the bed.
    DoesNotFit,
    /// An explicit time step above the stability limit.
    Unstable,
}

/// Why a scene file cannot be used. Its `Display` is one line:
/// `FILE:LINE:COL: key `path.to.key`: what is wrong` when the position is known,
/// `FILE: key `path.to.key`: what is wrong` when it is not.
#[derive(Debug, Error)]
pub enum SceneError {
    /// The file could not be read.
    #[error("{file}: cannot read the scene file: {source}")]
    Read {
        /// The file name as given.
        file: String,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The file is read but is not a valid scene.
    #[error("{}", Located { file, position, key: key.as_deref(), message })]
    Invalid {
        /// The file name as given.
        file: String,
        /// Where in the file, when known.
        position: Option<Position>,
        /// Dotted path of the offending key (`material[1].density`), when there is one; array
        /// indices are 0-based in file order.
        key: Option<String>,
        /// The kind of defect.
        kind: ErrorKind,
        /// What is wrong, one line.
        message: String,
    },
}

impl SceneError {
    /// The kind of defect (`None` for a file that could not be read).
    pub fn kind(&self) -> Option<ErrorKind> {
        match self {
            Self::Read { .. } => None,
            Self::Invalid { kind, .. } => Some(*kind),
        }
    }

    /// The dotted path of the offending key, if any.
    pub fn key(&self) -> Option<&str> {
        match self {
            Self::Read { .. } => None,
            Self::Invalid { key, .. } => key.as_deref(),
        }
    }

    /// The position in the file, if known.
    pub fn position(&self) -> Option<Position> {
        match self {
            Self::Read { .. } => None,
            Self::Invalid { position, .. } => *position,
        }
    }
}

/// Formats the one-line message of [`SceneError::Invalid`].
struct Located<'a> {
    file: &'a str,
    position: &'a Option<Position>,
    key: Option<&'a str>,
    message: &'a str,
}

impl fmt::Display for Located<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some(position) = self.position {
            write!(f, ":{position}")?;
        }
        if let Some(key) = self.key {
            write!(f, ": key `{key}`")?;
        }
        // Messages are built single-line, but one quoted from the TOML parser or from serde
        // could in principle hold a line break; the promise is one line.
        write!(f, ": {}", one_line(self.message))
    }
}

/// `text` with every run of line breaks (and the spaces around them) replaced by "; ".
pub(crate) fn one_line(text: &str) -> String {
    let parts: Vec<&str> = text.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
    parts.join("; ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_count_lines_and_characters() {
        let text = "a = 1\nbé = 2\n";
        assert_eq!(Position::of_offset(text, 0), Position { line: 1, column: 1 });
        // 'é' is two bytes: the '=' after "bé " is at byte 10, character column 4.
        let eq = text.rfind('=').unwrap();
        assert_eq!(Position::of_offset(text, eq), Position { line: 2, column: 4 });
        assert_eq!(Position::of_offset(text, 10_000).line, 3);
    }

    #[test]
    fn display_is_one_line() {
        let e = SceneError::Invalid {
            file: "s.toml".into(),
            position: Some(Position { line: 3, column: 7 }),
            key: Some("material[0].density".into()),
            kind: ErrorKind::InvalidValue,
            message: "must be positive,\n got -1".into(),
        };
        assert_eq!(
            e.to_string(),
            "s.toml:3:7: key `material[0].density`: must be positive,; got -1"
        );
        let e = SceneError::Invalid {
            file: "s.toml".into(),
            position: None,
            key: None,
            kind: ErrorKind::Syntax,
            message: "oops".into(),
        };
        assert_eq!(e.to_string(), "s.toml: oops");
    }
}
