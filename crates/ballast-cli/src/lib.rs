//! # ballast-cli
//!
//! The `ballast` program as a library: scene files, building the simulated world from them,
//! running, and writing outputs (CSV, JSON, pictures, VTK).

pub mod atomic;
pub mod chart;
pub mod render;
pub mod scene;
pub mod vtk;
