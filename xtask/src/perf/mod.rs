//! Shared machinery of `cargo xtask bench` and `cargo xtask chart`: dense beds of generated
//! ballast stones ([`bed`]), the same bed in Rapier ([`peer`]) and in LAMMPS ([`lammps`]), allocation counting and process
//! probes ([`alloc`], [`sys`]) and step timing with the library's stage profile ([`stages`]).
//! The tables they print and the doc sections they regenerate use [`crate::report`].

pub mod alloc;
pub mod bed;
pub mod lammps;
pub mod peer;
pub mod stages;
pub mod sys;
