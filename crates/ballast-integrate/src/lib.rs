//! Bodies and integrators.
