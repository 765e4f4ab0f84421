//! # ballast-scene
//!
//! The scene side of ballast, without the program: scene files ([`scene`]: the TOML format, its
//! parsing and validation with located one-line diagnostics, the explicit stability limit and
//! the automatic time step), building the simulated world from a scene and the integrator
//! settings it asks for ([`build`]), the measurements a run samples ([`measure`]: bed surface,
//! measured region, settling, external power, contact statistics) and porosity by exact
//! clipping ([`porosity`]).
//!
//! Users who drive the simulator from their own code, `xtask` and the fuzz targets depend on
//! this crate; the `ballast` program (crate `ballast-cli`) adds the run loop, the output files
//! and the pictures. Dependencies point one way: geom <- contact <- integrate <- scene <- cli.

pub mod build;
pub mod measure;
pub mod porosity;
pub mod scene;
