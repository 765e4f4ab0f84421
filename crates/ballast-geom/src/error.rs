//! Typed errors of polygon construction: each failure names the offending vertex or edge.

use thiserror::Error;

/// Why a list of vertices is not a valid ballast polygon.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum PolygonError {
    /// Fewer than three vertices.
    #[error("a polygon needs at least 3 vertices, got {count}")]
    TooFewVertices {
        /// Number of vertices given.
        count: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("vertex {index} has a non-finite coordinate ({x}, {y})")]
    NonFiniteVertex {
        /// Index of the vertex.
        index: usize,
        /// Its x coordinate.
        x: f64,
        /// Its y coordinate.
        y: f64,
    },
    /// Two vertices coincide (within a relative tolerance of the polygon's size).
    #[error("vertices {first} and {second} coincide")]
    RepeatedVertex {
        /// The first of the two.
        first: usize,
        /// The second of the two.
        second: usize,
    },
    /// Two non-adjacent edges intersect, or adjacent edges fold back onto each other.
    #[error("edge {first} intersects edge {second}: the polygon is not simple")]
    SelfIntersection {
        /// The first edge (from vertex `first` to `first + 1`).
        first: usize,
        /// The second edge.
        second: usize,
    },
    /// The enclosed area is zero (all vertices collinear).
    #[error("the polygon has zero area")]
    ZeroArea,
    /// The coordinates are so large or so small that the area, centroid or second moment of
    /// area overflow or underflow in f64.
    #[error("coordinates out of range: the {quantity} is not a finite positive number (use metres)")]
    OutOfRange {
        /// `area`, `centroid` or `second moment of area`.
        quantity: &'static str,
    },
}
