//! Park's stiffly stable method (Park 1975, J. Appl. Mech. 42), with the trapezoidal start-up.
//!
//! ```text
//! v_{n+1} = (10 q_{n+1} - 15 q_n + 6 q_{n-1} - q_{n-2}) / (6 h)
//! a_{n+1} = (10 v_{n+1} - 15 v_n + 6 v_{n-1} - v_{n-2}) / (6 h)
//! ```
//!
//! i.e. `v = alpha q + b_v`, `a = alpha v + b_a` with `alpha = 10 / (6 h)` (the weights average
//! BDF2 and BDF3; the method is second order, unconditionally stable for linear problems, and
//! damps unresolved stiff modes). It is not self-starting: two trapezoidal steps
//! (`v = 2/h (q_{n+1} - q_n) - v_n`, `a = 2/h (v_{n+1} - v_n) - a_n`) build the history, and the
//! start-up is repeated whenever the step size changes (OpenSees `ParkLMS3` does the same) —
//! except when it halves or doubles with enough history (adaptive step control), where the
//! history is carried over to the new step instead ([`Park::change_step`]): halving
//! interpolates the two missing points (a cubic Hermite for positions, a quadratic through
//! three velocities), doubling takes every other point of five kept. The trapezoidal rule does
//! not damp a stiff mode, so carrying the history over spares a change of step the two
//! undamped start-up steps (a property of the rule; no measurement here isolates its effect).

use crate::error::StepError;
use crate::newton::{
    DofData, ImplicitForm, JacobianMode, NewtonOutcome, NewtonSettings, NewtonSolver, gather,
};
use crate::profile::{Stage, StepProfile};
use crate::world::World;
use ballast_contact::BodyState;

/// Points of history kept: Park's formula uses three, doubling the step needs five.
const HISTORY: usize = 5;

/// History and solver of Park's method.
#[derive(Debug)]
pub(crate) struct Park {
    pub solver: NewtonSolver,
    /// Positions at n, n-1, ..., n-4 (DOF vectors; Park's formula uses the first three, a
    /// doubling of the step the rest).
    q_hist: [Vec<f64>; HISTORY],
    /// Velocities at n, n-1, ..., n-4.
    v_hist: [Vec<f64>; HISTORY],
    /// Acceleration at n.
    a_now: Vec<f64>,
    /// Step size of the history, and how many steps of it exist (0 = restart).
    h: f64,
    steps_in_history: usize,
    b_v: Vec<f64>,
    b_a: Vec<f64>,
    predictor: Vec<f64>,
    alpha: f64,
}

/// The history of Park's method, for checkpoints.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct ParkHistory {
    q_hist: [Vec<f64>; HISTORY],
    v_hist: [Vec<f64>; HISTORY],
    a_now: Vec<f64>,
    h: f64,
    steps_in_history: usize,
    /// The integrator's adaptive step control, which belongs to the same memory.
    pub(crate) control: crate::integrator::StepControl,
}

impl Park {
    /// The history (positions, velocities, acceleration, step) to checkpoint.
    pub fn history(&self) -> ParkHistory {
        ParkHistory {
            q_hist: self.q_hist.clone(),
            v_hist: self.v_hist.clone(),
            a_now: self.a_now.clone(),
            h: self.h,
            steps_in_history: self.steps_in_history,
            control: Default::default(),
        }
    }

    /// Restores a checkpointed history.
    pub fn restore(&mut self, history: ParkHistory) {
        self.q_hist = history.q_hist;
        self.v_hist = history.v_hist;
        self.a_now = history.a_now;
        self.h = history.h;
        self.steps_in_history = history.steps_in_history;
    }

    pub fn new(mode: JacobianMode, settings: NewtonSettings) -> Self {
        Self {
            solver: NewtonSolver::new(mode, settings),
            q_hist: Default::default(),
            v_hist: Default::default(),
            a_now: Vec::new(),
            h: 0.0,
            steps_in_history: 0,
            b_v: Vec::new(),
            b_a: Vec::new(),
            predictor: Vec::new(),
            alpha: 0.0,
        }
    }

    /// Forgets the history: the next step starts up with trapezoidal steps again.
    pub fn restart(&mut self) {
        self.steps_in_history = 0;
    }

    /// Proposes one step of length `h` (into `self.solver.trial` and `self.solver.evaluation`),
    /// leaving the world and the history unchanged; returns the Newton outcome. Contacts must
    /// be current. [`Park::accept`] then records it.
    pub fn propose(
        &mut self,
        world: &World,
        dofs: &DofData,
        h: f64,
        profile: &mut StepProfile,
    ) -> Result<NewtonOutcome, StepError> {
        let n = dofs.len();
        if self.q_hist[0].len() != n {
            self.steps_in_history = 0;
        } else if h != self.h {
            self.change_step(h);
        }
        if self.steps_in_history == 0 {
            // Fresh history from the current state; a_n from the forces now. Every slot of the
            // history gets its capacity now, so that the steps that fill it allocate nothing.
            self.h = h;
            for slot in self.q_hist.iter_mut().chain(self.v_hist.iter_mut()) {
                // (Emptied first: `reserve` counts from the length, and the slots are refilled.)
                slot.clear();
                slot.reserve(n);
            }
            gather(world.states(), dofs, true, &mut self.q_hist[0]);
            gather(world.states(), dofs, false, &mut self.v_hist[0]);
            let clock = profile.start();
            world.evaluate_current(
                world.time(),
                h,
                crate::world::Jacobians::ForcesOnly,
                &mut self.solver.evaluation,
            );
            profile.stop(Stage::Forces, clock);
            self.a_now.clear();
            for (k, &b) in dofs.bodies.iter().enumerate() {
                let f = self.solver.evaluation.body_forces[b as usize];
                // A held DOF does not accelerate (its guide's reaction cancels `f`).
                self.a_now.extend((0..3).map(|c| {
                    if dofs.held[3 * k + c] {
                        0.0
                    } else {
                        f[c] / dofs.mass[3 * k + c]
                    }
                }));
            }
        }
        let t_new = world.time() + h;
        self.b_v.resize(n, 0.0);
        self.b_a.resize(n, 0.0);
        let (q, v, a) = (&self.q_hist, &self.v_hist, &self.a_now);
        let alpha = if self.steps_in_history < 2 {
            let alpha = 2.0 / h;
            for i in 0..n {
                self.b_v[i] = -alpha * q[0][i] - v[0][i];
                self.b_a[i] = -alpha * v[0][i] - a[i];
            }
            alpha
        } else {
            let s = 1.0 / (6.0 * h);
            for i in 0..n {
                self.b_v[i] = s * (-15.0 * q[0][i] + 6.0 * q[1][i] - q[2][i]);
                self.b_a[i] = s * (-15.0 * v[0][i] + 6.0 * v[1][i] - v[2][i]);
            }
            10.0 * s
        };
        // Predictor: second-order Taylor from the current state.
        self.predictor.clear();
        self.predictor
            .extend((0..n).map(|i| q[0][i] + h * v[0][i] + 0.5 * h * h * a[i]));
        let form = ImplicitForm {
            alpha,
            b_v: &self.b_v,
            b_a: &self.b_a,
            predictor: &self.predictor,
        };
        let outcome = self.solver.solve(world, dofs, h, t_new, &form, profile)?;
        self.alpha = alpha;
        Ok(outcome)
    }

    /// Carries the history over to a step `h` half or twice the history's (module docs), or
    /// restarts when it is another change or there is not enough history. Exact comparisons:
    /// halving and doubling are exact in binary floating point.
    fn change_step(&mut self, h: f64) {
        let old = self.h;
        if h == 0.5 * old && self.steps_in_history >= 3 {
            // New points at t_n - h (new) = t_n - old/2, and t_n - 2h = the old n-1.
            let (q, v) = (&mut self.q_hist, &mut self.v_hist);
            for i in 0..q[0].len() {
                // Cubic Hermite midpoint of [t_{n-1}, t_n].
                let q_mid = 0.5 * (q[0][i] + q[1][i]) + 0.125 * old * (v[1][i] - v[0][i]);
                // Quadratic through v_n, v_{n-1}, v_{n-2} at s = -1/2 (Lagrange weights).
                let v_mid = 0.375 * v[0][i] + 0.75 * v[1][i] - 0.125 * v[2][i];
                q[2][i] = q[1][i];
                v[2][i] = v[1][i];
                q[1][i] = q_mid;
                v[1][i] = v_mid;
            }
            self.steps_in_history = 3;
        } else if h == 2.0 * old && self.steps_in_history >= HISTORY {
            // Every other point: n, n-2, n-4.
            self.q_hist.swap(1, 2);
            self.q_hist.swap(2, 4);
            self.v_hist.swap(1, 2);
            self.v_hist.swap(2, 4);
            self.steps_in_history = 3;
        } else {
            self.steps_in_history = 0;
        }
        self.h = h;
    }

    /// Records the proposed step, whose end states are `end`, in the history (the caller
    /// accepts it into the world).
    pub fn accept(&mut self, dofs: &DofData, end: &[BodyState]) {
        let (n, alpha) = (dofs.len(), self.alpha);
        self.q_hist.rotate_right(1);
        self.v_hist.rotate_right(1);
        gather(end, dofs, true, &mut self.q_hist[0]);
        gather(end, dofs, false, &mut self.v_hist[0]);
        for i in 0..n {
            self.a_now[i] = alpha * self.v_hist[0][i] + self.b_a[i];
        }
        self.steps_in_history += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A trajectory that is a cubic in time (positions) and its derivative.
    fn q(t: f64) -> f64 {
        t * t * t - 2.0 * t * t + 0.5 * t + 0.1
    }
    fn v(t: f64) -> f64 {
        3.0 * t * t - 4.0 * t + 0.5
    }

    /// A Park with `points` steps of exact history of the cubic at step `h`, ending at t = 0.
    fn with_history(h: f64, points: usize) -> Park {
        let mut park = Park::new(JacobianMode::Block, NewtonSettings::default());
        park.h = h;
        park.steps_in_history = points;
        for k in 0..HISTORY {
            let t = -(k as f64) * h;
            park.q_hist[k] = vec![q(t)];
            park.v_hist[k] = vec![v(t)];
        }
        park
    }

    #[test]
    fn halving_interpolates_the_history_of_a_cubic_exactly() {
        // The Hermite midpoint is exact for a cubic, the quadratic through three velocities
        // for its quadratic derivative.
        let h = 0.1;
        let mut park = with_history(h, 3);
        park.change_step(0.5 * h);
        assert_eq!((park.h, park.steps_in_history), (0.5 * h, 3));
        for k in 0..3 {
            let t = -(k as f64) * 0.5 * h;
            assert!((park.q_hist[k][0] - q(t)).abs() < 1e-15, "q at {t}");
            assert!((park.v_hist[k][0] - v(t)).abs() < 1e-15, "v at {t}");
        }
    }

    #[test]
    fn doubling_takes_every_other_point_of_five() {
        let h = 0.1;
        let mut park = with_history(h, HISTORY);
        park.change_step(2.0 * h);
        assert_eq!((park.h, park.steps_in_history), (2.0 * h, 3));
        for k in 0..3 {
            let t = -(k as f64) * 2.0 * h;
            assert_eq!(park.q_hist[k][0], q(t), "q at {t}");
            assert_eq!(park.v_hist[k][0], v(t), "v at {t}");
        }
    }

    #[test]
    fn other_changes_or_too_little_history_restart() {
        let h = 0.1;
        for (points, new_h) in [(2, 0.5 * h), (4, 2.0 * h), (HISTORY, 0.3 * h), (HISTORY, 4.0 * h)] {
            let mut park = with_history(h, points);
            park.change_step(new_h);
            assert_eq!(park.steps_in_history, 0, "{points} points, h -> {new_h}");
            assert_eq!(park.h, new_h);
        }
    }
}
