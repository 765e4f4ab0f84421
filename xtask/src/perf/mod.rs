//! Shared machinery of `cargo xtask bench` and `cargo xtask chart`: dense beds of generated
//! ballast stones ([`bed`]), the same bed in Rapier ([`peer`]), allocation counting and process
//! probes ([`alloc`], [`sys`]), step timing with a breakdown by stage ([`stages`]) and the
//! regeneration of the tables in `docs/performance.md` ([`doc`]).

pub mod alloc;
pub mod bed;
pub mod doc;
pub mod lammps;
pub mod peer;
pub mod stages;
pub mod sys;
