//! # ballast-geom
//!
//! Planar geometry for the ballast discrete-element simulator: validated simple polygons
//! (convex or not) with their edge frames and inner bisectors, exact mass properties, the
//! square (axis-aligned box) and circle hulls used by the far level of collision detection,
//! convex hulls of point sets, and a generator of ballast stones from a grading curve and shape
//! statistics.
//!
//! Units are SI throughout: metres, radians. Mass properties are per unit out-of-plane
//! thickness (m^2 and m^4); multiply by density (kg/m^3) and thickness (m) to get kg and kg m^2.

pub mod clip;
pub mod error;
pub mod grading;
pub mod hull;
pub mod math;
pub mod polygon;
pub mod stone;

pub use clip::overlap_area;
pub use error::PolygonError;
pub use grading::{
    AREMA_NO4_MM, GradingBand, GradingCurve, GradingError, SieveAnalysisError, sieve_analysis,
};
pub use hull::{Aabb, BoundingCircle, convex_hull};
pub use math::{Pose, Vec2, cross, perp};
pub use polygon::Polygon;
pub use stone::{
    AreaTensor, ShapeError, ShapeParams, Stone, StoneGenerator, elongation, min_feret_width,
    sieve_analysis_of,
};
