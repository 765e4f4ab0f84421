//! # ballast-contact
//!
//! Contact detection and contact forces between polygonal stones, after Agapov, Pogorelov &
//! Bidulya, "Simulation of track ballast". The stages of the paper's loop live here:
//!
//! - [`far_level`]: square hulls (axis-aligned boxes) in persistent sorted bound lists per axis,
//!   updated by insertion sort (sort and sweep, "linked linear lists" of Muth, Eberhard & Luding
//!   2002), maintaining the collision heap of overlapping pairs; optional circle-hull filter.
//! - [`neighbour_list`]: the far level and the candidate vertices of each pair, run with a skin
//!   and reused until some body has moved too far (Verlet lists), without changing any result.
//! - [`near_level`]: the sensitivity cells of each edge, tested against the other polygon's
//!   vertices, both ways; [`near_pass`] runs it over a whole neighbour list.
//! - [`elements`]: contact force elements created when a vertex enters a cell, kept with their
//!   friction history while the contact lasts, destroyed when it breaks.
//! - [`force_law`]: the linear visco-elastic normal force and two-mode dry friction of one
//!   element, with its analytic Jacobian.
//! - [`incidence`]: which elements act on each body, for the per-body sums of forces.
//! - [`buffers`]: how the step's reused per-contact buffers grow.
//! - [`material`]: contact materials, pair laws and the restitution-to-damping relation.
//! - [`step_fitted_damping`]: the explicit method's own restitution at its step, and a dashpot
//!   fitted to it.

pub mod buffers;
pub mod elements;
pub mod far_level;
pub mod force_law;
pub mod incidence;
pub mod material;
pub mod near_level;
pub mod near_pass;
pub mod neighbour_list;
pub mod step_fitted_damping;

pub use buffers::reserve_with_slack;
pub use elements::{ContactElement, ContactElements, ElementChanges, ElementKey, ElementLaw};
pub use force_law::{
    BodyState, ContactForce, ContactGeometry, ContactInput, ContactJacobian, ContactStatus, ContactStiffness,
    FrictionMode, OwnBlocks, contact_force, contact_force_and_jacobian, contact_force_and_stiffness,
};
pub use incidence::{BodyIncidence, Side};
pub use material::{ContactLaw, ContactMaterial, DASHPOT_CAP, NormalDamping, PairLaw};
pub use near_level::{
    CandidateVertex, CellHit, CellParams, NearLevelCounts, VertexCorner, VertexEdgeContact, VertexOwner,
    detect_candidate_keys, detect_pair, pair_candidates,
};
pub use near_pass::{NearPass, NearPassOutcome};
pub use neighbour_list::{ListInputs, NeighbourList, NeighbourStats};
pub use step_fitted_damping::StepFittedDamping;
