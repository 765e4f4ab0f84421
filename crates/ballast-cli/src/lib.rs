//! # ballast-cli
//!
//! The `ballast` program as a library: running a scene ([`run`]: the fill controller, the main
//! phase and the finishing outputs), the output files ([`outputs`] writes a run's directory,
//! [`rows`] holds the serde row type of each CSV file), redrawing a run's pictures from its
//! saved states ([`replay`]), the pictures themselves ([`render`], [`chart`]), VTK ([`vtk`])
//! and atomic writes ([`atomic`]); parameter studies over many runs ([`study`]).
//!
//! The scene side (format, validation, building, porosity, the automatic step) is the crate
//! `ballast-scene`; its modules are re-exported here ([`scene`], [`build`], [`measure`],
//! [`porosity`]) so that `ballast_cli::scene::...` names the same items.
//!
//! Following one step from the command line to the force law: `main` -> [`run::run`] ->
//! `ballast_integrate::Integrator::step` -> `World::find_contacts` (bound lists, far level,
//! near level) and `World::evaluate` -> `ballast_contact::contact_force`.

pub mod atomic;
pub mod chart;
pub mod force_chains;
pub mod outputs;
pub mod porosity_map;
pub mod render;
pub mod replay;
pub mod report;
pub mod rows;
pub mod run;
pub mod settings;
pub mod settlement;
pub mod step_profile;
pub mod study;
pub mod timeseries_plot;
pub mod vtk;

pub use ballast_scene::{build, measure, porosity, scene};
