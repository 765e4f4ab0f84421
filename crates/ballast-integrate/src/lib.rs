//! # ballast-integrate
//!
//! Bodies and the time integration of the ballast DEM: the [`World`] holds bodies, states,
//! materials and contact elements and runs the detection stages of the paper's loop; the
//! [`Integrator`] advances it with Park's stiffly stable method (Newton with no, block-diagonal
//! or full sparse Jacobian) or with the explicit reference (symplectic Euler).
//!
//! Where each stage lives: bound lists, far level, near level and element creation/destruction
//! in [`World::find_contacts`] / [`World::synchronize_elements`]; forces in [`World::evaluate`]
//! (calling [`ballast_contact::contact_force`]); the step in [`Integrator::step`].

pub mod body;
pub mod error;
mod explicit;
pub mod integrator;
pub mod motion;
mod newton;
pub mod park;
pub mod world;

pub use body::{Body, BodyKind};
pub use error::StepError;
pub use integrator::{Integrator, Method, StepReport};
pub use motion::{PrescribedMotion, Vibration};
pub use newton::{BlockDiagonal, JacobianMode, NewtonSettings, solve3};
pub use park::ParkHistory;
pub use world::{
    BodyDef, DEFAULT_SKIN_FRACTION, DetectionReport, DetectionSettings, DetectionTimings, Evaluation,
    Jacobians, Material, World, WorldError,
};
