//! The explicit reference integrator: symplectic (semi-implicit) Euler,
//!
//! ```text
//! v_{n+1} = v_n + h M^{-1} F(q_n, v_n, t_n)
//! q_{n+1} = q_n + h v_{n+1}
//! ```
//!
//! Why this one: it needs one force evaluation per step (as velocity Verlet does, but without a
//! second velocity-dependent evaluation, which Verlet cannot do consistently with a dashpot);
//! it is the leapfrog/central-difference scheme, symplectic for conservative forces, stable for
//! `h omega <= 2` undamped and `h omega <= 2 (sqrt(1 + zeta^2) - zeta)` with the dashpot acting on
//! the lagged velocity. Friction springs accumulate `xi += h v_t(q_n, v_n)`.

use crate::error::StepError;
use crate::newton::DofData;
use crate::profile::{Stage, StepProfile};
use crate::world::{Evaluation, Jacobians, World};
use ballast_contact::BodyState;
use rayon::prelude::*;

/// Buffers of the explicit integrator.
#[derive(Debug, Default)]
pub(crate) struct Explicit {
    /// Forces of the step (at its start).
    pub evaluation: Evaluation,
    /// States proposed for the step's end.
    pub next: Vec<BodyState>,
}

impl Explicit {
    /// Proposes one step of length `h` into `self.next`, leaving the world unchanged. Contacts
    /// must be current for the world's states.
    pub fn propose(
        &mut self,
        world: &World,
        dofs: &DofData,
        h: f64,
        profile: &mut StepProfile,
    ) -> Result<(), StepError> {
        let t = world.time();
        let clock = profile.start();
        world.evaluate_current(t, h, Jacobians::ForcesOnly, &mut self.evaluation);
        profile.stop(Stage::Forces, clock);
        let clock = profile.start();
        self.next.clear();
        self.next.extend_from_slice(world.states());
        // Each body's update is independent: parallel over bodies, the same arithmetic in any
        // order. The first non-finite body (lowest id) is reported.
        let forces = &self.evaluation.body_forces;
        let first_bad = self
            .next
            .par_iter_mut()
            .enumerate()
            .with_min_len(1024)
            .filter_map(|(b, s)| {
                let k = dofs.slot[b];
                if k == u32::MAX {
                    return None;
                }
                let k = k as usize;
                let f = forces[b];
                // A held DOF (a guided sleeper) neither accelerates nor moves: the guide's
                // reaction cancels the force on it.
                let accelerated = |c: usize, v: f64| {
                    if dofs.held[3 * k + c] {
                        0.0
                    } else {
                        v + h * f[c] / dofs.mass[3 * k + c]
                    }
                };
                s.velocity.x = accelerated(0, s.velocity.x);
                s.velocity.y = accelerated(1, s.velocity.y);
                s.angular_velocity = accelerated(2, s.angular_velocity);
                s.position += h * s.velocity;
                s.angle += h * s.angular_velocity;
                let finite = s.position.is_finite()
                    && s.velocity.is_finite()
                    && s.angle.is_finite()
                    && s.angular_velocity.is_finite();
                (!finite).then_some(b as u32)
            })
            .min();
        profile.stop(Stage::Update, clock);
        if let Some(b) = first_bad {
            return Err(StepError::NonFinite {
                time: t + h,
                body: Some(b),
            });
        }
        world.apply_prescribed(&mut self.next, t + h);
        Ok(())
    }
}
