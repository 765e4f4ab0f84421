//! Faults of a step: each names the time and, where known, the bodies and the cause.

use thiserror::Error;

/// Why a step could not be accepted.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum StepError {
    /// A position, velocity or force became NaN or infinite.
    #[error("t = {time:.6} s: non-finite state{}", body.map(|b| format!(" at body {b}")).unwrap_or_default())]
    NonFinite {
        /// Time of the step's end, s.
        time: f64,
        /// A body where it was seen.
        body: Option<u32>,
    },
    /// A vertex went deeper than the depth of sensitivity: its contact would be lost.
    #[error(
        "t = {time:.6} s: {count} vertex(es) deeper than the sensitivity depth (e.g. body {vertex_body} into body {edge_body})"
    )]
    DeepPenetration {
        /// Time, s.
        time: f64,
        /// Number of such vertices.
        count: usize,
        /// A body whose vertex went too deep.
        vertex_body: u32,
        /// The body it went into.
        edge_body: u32,
    },
    /// Newton did not converge.
    #[error(
        "t = {time:.6} s: Newton did not converge in {iterations} iterations (residual {residual:.3e} m/s^2, last increment {increment:.3e} m)"
    )]
    NewtonFailed {
        /// Time, s.
        time: f64,
        /// Iterations made.
        iterations: usize,
        /// Last residual, m/s^2.
        residual: f64,
        /// Last increment, m.
        increment: f64,
    },
    /// A new contact's vertex was already inside its edge at the end of an implicit step, so
    /// its force started a step late (`crate::world::LateArrivals`); retried as halves while
    /// the retry depth allows, accepted and counted after that.
    #[error(
        "t = {time:.6} s: {count} contact(s) arrived within one step, the deepest at {deepest_fraction:.3} of the sensitivity depth"
    )]
    LateArrival {
        /// Time, s.
        time: f64,
        /// Late arrivals.
        count: usize,
        /// The deepest, as a fraction of the depth of sensitivity.
        deepest_fraction: f64,
    },
    /// The sparse linear solver failed.
    #[error("sparse linear solve failed: {0}")]
    LinearSolve(String),
}
