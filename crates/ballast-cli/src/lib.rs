//! # ballast-cli
//!
//! The `ballast` program as a library: scene files ([`scene`]), building the simulated world
//! from them ([`build`]), running ([`run`]), porosity ([`porosity`]) and writing outputs (CSV,
//! JSON, pictures, VTK).
//!
//! Following one step from the command line to the force law: `main` -> [`run::run`] ->
//! `ballast_integrate::Integrator::step` -> `World::find_contacts` (bound lists, far level,
//! near level) and `World::evaluate` -> `ballast_contact::contact_force`.

pub mod atomic;
pub mod build;
pub mod chart;
pub mod porosity;
pub mod render;
pub mod run;
pub mod scene;
pub mod vtk;
