//! # ballast-integrate
//!
//! Bodies and the time integration of the ballast DEM: the [`World`] holds bodies, states,
//! materials and contact elements and runs the detection stages of the paper's loop; the
//! [`Integrator`] advances it with Park's stiffly stable method (Newton with no, block-diagonal
//! or full sparse Jacobian) or with the explicit reference (symplectic Euler).
//!
//! Where each stage lives: the step is [`Integrator::step`], whose attempt lists the stages in
//! the paper's order; bound lists, far level and near level in [`World::find_contacts`];
//! element creation/destruction in [`World::accept_step`]; forces in [`World::evaluate`]
//! (calling [`ballast_contact::contact_force`]). [`StepProfile`] times each of them.

pub mod body;
pub mod error;
mod explicit;
pub mod integrator;
mod krylov;
pub mod motion;
mod newton;
pub mod overlap;
pub mod park;
pub mod profile;
pub mod world;

pub use body::{Body, BodyKind, Guidance};
pub use error::StepError;
pub use integrator::{DEFAULT_MAX_HALVINGS, Integrator, Method, StepControl, StepReport};
pub use motion::{Kinematics, LoadCycle, PrescribedMotion, Vibration};
pub use newton::{BlockDiagonal, JacobianMode, NewtonSettings, solve3};
pub use overlap::{OVERLAP_WARNING_SHARE, PairOverlap, largest_overlap};
pub use park::ParkHistory;
pub use profile::{Stage, StepProfile};
pub use world::{
    BodyDef, DEFAULT_SKIN_FRACTION, Detection, DetectionReport, DetectionSettings, Evaluation,
    IMPLICIT_MARGIN_FRACTION, Jacobians, LATE_ARRIVAL_DEPTH_FRACTION, LateArrivals, Material, World,
    WorldError,
};
