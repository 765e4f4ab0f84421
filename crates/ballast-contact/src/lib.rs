//! # ballast-contact
//!
//! Contact detection and contact forces between polygonal stones, after Agapov, Pogorelov &
//! Bidulya, "Simulation of track ballast":
//!
//! - [`far_level`]: square hulls (axis-aligned boxes) in persistent sorted bound lists per axis,
//!   updated by insertion sort (sort and sweep, "linked linear lists" of Muth, Eberhard & Luding
//!   2002), maintaining the collision heap of overlapping pairs; optional circle-hull filter.
//! - [`near_level`]: the sensitivity cells of each edge, tested against the other polygon's
//!   vertices, both ways.

pub mod far_level;
pub mod near_level;

pub use near_level::{
    CellHit, CellParams, NearLevelCounts, VertexEdgeContact, VertexOwner, detect_pair,
};
