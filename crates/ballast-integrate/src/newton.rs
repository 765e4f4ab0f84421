//! Newton iterations of an implicit step, shared by Park's method and its trapezoidal start-up.
//!
//! Both write the new velocity and acceleration as linear functions of the new positions,
//! `v = alpha q + b_v` and `a = alpha v + b_a`, so the step solves
//!
//! ```text
//! G(q) = M (alpha^2 q + alpha b_v + b_a) - F(q, alpha q + b_v, t_{n+1}) = 0
//! J    = dG/dq = alpha^2 M - dF/dq - alpha dF/dv
//! ```
//!
//! (Park 1975; OpenSees `ParkLMS3`: `K + c2 C + c3 M` with `c2 = alpha`, `c3 = alpha^2`). The
//! Jacobian is simplified in one of three ways ([`JacobianMode`]); the converged answer does not
//! depend on the choice, only the number of iterations does.
//!
//! Stopping test (Hairer & Wanner, *Solving ODEs II*, section IV.8): with `Delta_k` the k-th
//! increment (max norm over the DOFs, rotations times the body's radius) and
//! `theta_k = |Delta_k| / |Delta_{k-1}|` the observed contraction, the error still to come is
//! about `theta_k / (1 - theta_k) |Delta_k|` (taken never below `|Delta_k|` itself). The
//! iteration has converged when that is below the increment tolerance (a length, m) *and* every
//! body's residual force (torque over its radius) is below the residual tolerance times the
//! body's external load (weight, applied load, exciter; never below its weight in 1 m/s^2).
//! Judging a body against the contact forces it carries as well (as Abaqus judges residuals
//! against the time-averaged force) was tried: on a settling 40-stone bed Park's fill then kept
//! ten times the kinetic energy at the same time (0.85 J against 0.05-0.3 J), so it is not used.
//! The iteration gives up as soon as it has stopped contracting (`theta >= 1` twice) instead of
//! running to the cap, so that the step is retried as halves at once.
//!
//! Modified Newton: in block and full modes the Newton matrix is formed at the first iteration
//! and kept while no contact changes status (closed/open, sticking/sliding) and the iteration
//! keeps contracting (Project Chrono's penalty contacts and CVODE reuse Jacobians the same way).
//! A block-Jacobi iteration converges linearly anyway, at a rate set by the coupling it drops, so
//! a matrix a few iterations old costs almost nothing in rate and saves the derivatives.

use crate::error::StepError;
use crate::krylov::{KrylovSolver, OuterTolerances};
use crate::profile::{Stage, StepProfile};
use crate::world::{Evaluation, Jacobians, World};
use ballast_contact::{BodyState, ContactForce, ContactStatus, FrictionMode};
use faer::sparse::linalg::solvers::{Lu, SymbolicLu};
use faer::sparse::{Argsort, Pair, SparseColMat, SymbolicSparseColMat};
use rayon::prelude::*;

/// How the Newton matrix is formed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum JacobianMode {
    /// No contact Jacobian: `J = alpha^2 M` (the iteration the paper compares against).
    None,
    /// Each body's own 3x3 block of `dF/dq` and `dF/dv`, solved body by body in parallel: the
    /// block-diagonal method of the paper.
    #[default]
    Block,
    /// All blocks including the coupling between touching bodies, as a sparse matrix solved by
    /// LU (faer), reusing the symbolic factorisation while the contact pattern is unchanged.
    Full,
    /// The same matrix, matrix-free from the per-contact blocks, solved inexactly by BiCGSTAB
    /// preconditioned by the block diagonal (`crate::krylov`).
    Krylov,
}

/// Newton settings (scene settings with defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewtonSettings {
    /// Residual tolerance as a fraction of each body's external load (dimensionless; module docs).
    pub residual_tolerance: f64,
    /// Tolerance of the position error still to come, m (rotations scaled by the body's
    /// bounding radius), estimated from the contraction of the increments (module docs).
    pub increment_tolerance: f64,
    /// Iterations after which the step is declared not converged.
    pub max_iterations: usize,
    /// Keep the Newton matrix while no contact changes status (modified Newton; module docs).
    pub reuse_jacobian: bool,
    /// Hold every contact's status (open/closed, sticking/sliding and its direction) fixed
    /// while iterating, check it after convergence and solve again where it changed (the
    /// frozen active set; docs/dynamics.md). Used with the full and Krylov Jacobians only.
    pub active_set: bool,
    /// With `reuse_jacobian`: after an iterate at which a contact's change of status made the
    /// matrix be formed again (not one at which it was due anyway), evaluate the next iterate's
    /// derivatives with its forces, in one pass, instead of the forces alone and the
    /// derivatives in a second pass if a status changes again. The iterates are the same
    /// either way; only the number of evaluations differs (fewer on large beds, where some
    /// contact changes at nearly every iterate).
    pub derivatives_after_a_change: bool,
    /// With `active_set`: at the first this many iterates after the first solve, the plain law
    /// is evaluated instead of the held one and the statuses it chooses (with the reversal rule
    /// of the checks) are held from there: active-set updates before convergence
    /// (docs/dynamics.md, "The frozen active set"). Most contacts that change status in a step
    /// do so within the first increments, so choosing again there saves the solves to
    /// convergence on the predictor's statuses that a check would then discard; after them the
    /// statuses are frozen, since updating at every iterate cycles. Where the law chooses the
    /// held statuses the plain and the held forces are the same, so an update costs no
    /// evaluation.
    pub early_status_updates: usize,
}

impl Default for NewtonSettings {
    fn default() -> Self {
        Self {
            residual_tolerance: 1e-3,
            increment_tolerance: 1e-9,
            max_iterations: 50,
            reuse_jacobian: true,
            active_set: true,
            derivatives_after_a_change: true,
            early_status_updates: 5,
        }
    }
}

/// Observed contraction above which the iteration counts as not contracting.
const NOT_CONTRACTING: f64 = 1.0;

/// Most halvings of increments per step in the line search across a contact's kink.
const MAX_BACKTRACKS: usize = 12;

/// Frozen-active-set passes (solves with a held status followed by a check that changed it)
/// before the iteration lets the law choose the status itself.
const MAX_ACTIVE_SET_PASSES: usize = 6;

/// Fingerprints of the status of every contact, in element order: of which contacts are closed,
/// and of the friction mode and sliding direction of each. The Newton matrix is refreshed when
/// either changes.
fn status_signature(statuses: impl Iterator<Item = ContactStatus>) -> (u64, u64) {
    // FNV-1a over (index, flags).
    let mix = |hash: u64, value: u64| (hash ^ value).wrapping_mul(0x0000_0100_0000_01b3);
    let seed = 0xcbf2_9ce4_8422_2325_u64;
    statuses
        .enumerate()
        .fold((seed, seed), |(closed, friction), (i, s)| {
            let index = (i as u64) << 3;
            let sliding = u64::from(s.mode == FrictionMode::Sliding);
            let direction = u64::from(s.direction > 0.0) << 1 | u64::from(s.direction < 0.0) << 2;
            (
                mix(closed, index | u64::from(s.closed)),
                mix(friction, index | sliding | direction),
            )
        })
}

/// The status to hold in the next active-set pass, from the one held and the one the law chose
/// at the converged iterate. A sliding contact whose direction reversed is held sticking: its
/// sliding velocity crossed zero between the two solves, and holding either direction makes
/// the next solve overshoot to the other (the cycle of a plain active-set update on Coulomb
/// friction; sticking is the status between them).
fn next_held_status(held: ContactStatus, chosen: ContactStatus) -> ContactStatus {
    let reversed = held.closed
        && chosen.closed
        && held.mode == FrictionMode::Sliding
        && chosen.mode == FrictionMode::Sliding
        && held.direction != chosen.direction;
    if reversed {
        ContactStatus {
            mode: FrictionMode::Sticking,
            direction: 0.0,
            ..chosen
        }
    } else {
        chosen
    }
}

/// The statuses of evaluated contacts.
fn statuses_of(forces: &[ContactForce]) -> impl Iterator<Item = ContactStatus> + '_ {
    forces.iter().map(ContactStatus::of)
}

/// The linear form of the new velocity and acceleration in the new positions, and the
/// predictor Newton starts from.
pub(crate) struct ImplicitForm<'a> {
    pub alpha: f64,
    pub b_v: &'a [f64],
    pub b_a: &'a [f64],
    pub predictor: &'a [f64],
}

/// Outcome of a converged solve.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct NewtonOutcome {
    /// Linear solves.
    pub iterations: usize,
    /// Force evaluations: one per iterate, plus the derivatives evaluated again where a contact
    /// changed status, the held forces after an early update that reversed a contact, and the
    /// frozen active set's checks.
    pub evaluations: usize,
}

/// The symbolic LU kept while the contact pattern does not change.
#[derive(Default)]
struct SparseCache {
    coupling: Vec<(u32, u32)>,
    pattern: Option<(SymbolicSparseColMat<usize>, Argsort<usize>, SymbolicLu<usize>)>,
    indices: Vec<Pair<usize, usize>>,
    values: Vec<f64>,
    /// The numeric factorisation of the last matrix formed (reused across iterations).
    numeric: Option<Lu<usize, f64>>,
    symbolic_reuses: usize,
    symbolic_builds: usize,
}

/// Newton solver state and buffers (reused from step to step: no allocation in steady state
/// except the sparse factorisation).
pub(crate) struct NewtonSolver {
    pub mode: JacobianMode,
    pub settings: NewtonSettings,
    /// Forces at the accepted iterate.
    pub evaluation: Evaluation,
    /// States at the accepted iterate (all bodies).
    pub trial: Vec<BodyState>,
    q: Vec<f64>,
    residual: Vec<f64>,
    increment: Vec<f64>,
    /// Per DOF, the weight of its residual: `1 / (length scale x load)`, with the load of its
    /// body the residual is judged against (N; `NewtonSolver::compute_weights`).
    weights: Vec<f64>,
    /// The statuses held while iterating (frozen active set), in element order.
    held: Vec<ContactStatus>,
    /// The Newton matrix's diagonal without contacts (`DofData::newton_diagonal`).
    diagonal: Vec<f64>,
    blocks: BlockDiagonal,
    sparse: SparseCache,
    krylov: KrylovSolver,
}

/// The block-diagonal Newton matrix of the paper's simplified Jacobian: per dynamic body
/// `B_k = alpha^2 M_k - K_k`, with `K_k` the sum over its contacts of their own blocks of
/// `dF/dq + alpha dF/dv` ([`Jacobians::Stiffness`]), and its solve, body by body.
#[derive(Debug, Clone, Default)]
pub struct BlockDiagonal {
    /// The inverse of each block (a solve is then a 3x3 product); the blocks themselves are
    /// not kept.
    inverses: Vec<[[f64; 3]; 3]>,
}

impl BlockDiagonal {
    /// Assembles the blocks from an evaluation with [`Jacobians::Stiffness`] at `alpha`.
    /// `diagonal` is the matrix's diagonal without contacts, `alpha^2 (m, m, I)` (plus any
    /// external spring's stiffness) per dynamic body, flattened; `held` marks the DOFs a guide
    /// holds (empty: none); `bodies[k]` is the body of DOF slot `k`. Each body sums its own
    /// blocks over its contacts in element order (the evaluation's per-body incidence), in
    /// parallel over the bodies, and inverts its block in the same pass: the same sums as a
    /// serial scatter in element order ([`BlockDiagonal::assemble_from`]), whatever the thread
    /// count, with no per-contact blocks stored.
    pub fn assemble(&mut self, evaluation: &Evaluation, diagonal: &[f64], held: &[bool], bodies: &[u32]) {
        let (incidence, stiffness) = (evaluation.incidence(), &evaluation.stiffness);
        self.inverses.resize(bodies.len(), [[0.0; 3]; 3]);
        self.inverses
            .par_iter_mut()
            .enumerate()
            .with_min_len(256)
            .for_each(|(k, inverse)| {
                let d = &diagonal[3 * k..3 * k + 3];
                let mut block = [[d[0], 0.0, 0.0], [0.0, d[1], 0.0], [0.0, 0.0, d[2]]];
                for (element, side) in incidence.of(bodies[k] as usize) {
                    let own = stiffness[element].own_block(side);
                    for (row, own_row) in block.iter_mut().zip(&own) {
                        for (b, o) in row.iter_mut().zip(own_row) {
                            *b -= o;
                        }
                    }
                }
                if !held.is_empty() {
                    hold_rows_and_columns(&mut block, &held[3 * k..3 * k + 3]);
                }
                *inverse = inverse3(&block);
            });
    }

    /// Assembles `diag(diagonal) - sum K` from `(DOF slot, own block K)` contributions in a
    /// fixed order (slot `u32::MAX`: a body without DOFs, skipped), replaces the rows and
    /// columns of `held` DOFs (empty: none) by the identity's, so that their increment is zero
    /// and the free DOFs' solve is the reduced system's, and forms the inverses: the serial
    /// reference [`BlockDiagonal::assemble`] is tested against (it allocates its blocks).
    // Row and column indices mirror the block notation.
    #[allow(clippy::needless_range_loop)]
    pub fn assemble_from(
        &mut self,
        diagonal: &[f64],
        held: &[bool],
        own_blocks: impl Iterator<Item = (u32, [[f64; 3]; 3])>,
    ) {
        let mut blocks: Vec<[[f64; 3]; 3]> = diagonal
            .chunks(3)
            .map(|d| [[d[0], 0.0, 0.0], [0.0, d[1], 0.0], [0.0, 0.0, d[2]]])
            .collect();
        for (slot, k) in own_blocks {
            if slot == u32::MAX {
                continue;
            }
            let block = &mut blocks[slot as usize];
            for r in 0..3 {
                for c in 0..3 {
                    block[r][c] -= k[r][c];
                }
            }
        }
        if !held.is_empty() {
            for (k, block) in blocks.iter_mut().enumerate() {
                hold_rows_and_columns(block, &held[3 * k..3 * k + 3]);
            }
        }
        self.inverses.clear();
        self.inverses.extend(blocks.iter().map(inverse3));
    }

    /// Degrees of freedom (three per block).
    pub fn dofs(&self) -> usize {
        3 * self.inverses.len()
    }

    /// `B_k^{-1} g` for block `k`.
    pub fn apply_inverse(&self, k: usize, g: [f64; 3]) -> [f64; 3] {
        let inverse = &self.inverses[k];
        [0, 1, 2].map(|r| inverse[r][0] * g[0] + inverse[r][1] * g[1] + inverse[r][2] * g[2])
    }

    /// `increment = -B^{-1} residual`, body by body (in parallel), with the inverses formed at
    /// assembly.
    pub fn solve(&self, residual: &[f64], increment: &mut [f64]) {
        increment
            .par_chunks_mut(3)
            .zip(self.inverses.par_iter())
            .enumerate()
            .with_min_len(256)
            .for_each(|(k, (dq, inverse))| {
                let g = [residual[3 * k], residual[3 * k + 1], residual[3 * k + 2]];
                for (r, row) in inverse.iter().enumerate() {
                    dq[r] = -(row[0] * g[0] + row[1] * g[1] + row[2] * g[2]);
                }
            });
    }
}

impl std::fmt::Debug for NewtonSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NewtonSolver")
            .field("mode", &self.mode)
            .field("settings", &self.settings)
            .finish()
    }
}

/// Per-DOF data of the dynamic bodies.
pub(crate) struct DofData {
    /// Body id of each dynamic body.
    pub bodies: Vec<u32>,
    /// Index of each body among the dynamic ones (`u32::MAX` if none).
    pub slot: Vec<u32>,
    /// `(m, m, I)` per dynamic body, flattened: the inertia of Newton's law, scaled by the
    /// world's density scaling.
    pub mass: Vec<f64>,
    /// `(1, 1, radius)` per dynamic body: scales rotations to lengths in the tolerances.
    pub length_scale: Vec<f64>,
    /// Per DOF, whether a guide holds it (constrained: it keeps its position, zero velocity).
    pub held: Vec<bool>,
    /// Per DOF, the stiffness of an external spring on it (a guide's rotational spring),
    /// `-dF/dq`, added to the Newton matrix's diagonal.
    pub external_stiffness: Vec<f64>,
    /// The world's [`World::dof_revision`] these tables were built for.
    pub revision: u64,
}

impl DofData {
    pub fn of(world: &World) -> Self {
        let bodies = world.dof_bodies().to_vec();
        let mut slot = vec![u32::MAX; world.bodies().len()];
        let mut mass = Vec::with_capacity(3 * bodies.len());
        let mut length_scale = Vec::with_capacity(3 * bodies.len());
        let mut held = Vec::with_capacity(3 * bodies.len());
        let mut external_stiffness = Vec::with_capacity(3 * bodies.len());
        let scaling = world.density_scaling();
        for (k, &b) in bodies.iter().enumerate() {
            slot[b as usize] = k as u32;
            let body = &world.bodies()[b as usize];
            mass.extend([scaling * body.mass, scaling * body.mass, scaling * body.inertia]);
            length_scale.extend([1.0, 1.0, body.shape.bounding_radius()]);
            held.extend(body.guidance.held());
            external_stiffness.extend([0.0, 0.0, body.guidance.rotational_stiffness()]);
        }
        Self {
            bodies,
            slot,
            mass,
            length_scale,
            held,
            external_stiffness,
            revision: world.dof_revision(),
        }
    }

    /// The Newton matrix's diagonal without the contacts: `alpha^2 m + k_external` per DOF.
    pub fn newton_diagonal(&self, alpha: f64, out: &mut Vec<f64>) {
        let a2 = alpha * alpha;
        out.clear();
        out.extend(
            self.mass
                .iter()
                .zip(&self.external_stiffness)
                .map(|(m, k)| a2 * m + k),
        );
    }

    pub fn len(&self) -> usize {
        self.mass.len()
    }
}

/// Reads the DOF vector (positions or velocities) out of the states.
pub(crate) fn gather(states: &[BodyState], dofs: &DofData, positions: bool, out: &mut Vec<f64>) {
    out.clear();
    for &b in &dofs.bodies {
        let s = &states[b as usize];
        if positions {
            out.extend([s.position.x, s.position.y, s.angle]);
        } else {
            out.extend([s.velocity.x, s.velocity.y, s.angular_velocity]);
        }
    }
}

impl NewtonSolver {
    pub fn new(mode: JacobianMode, settings: NewtonSettings) -> Self {
        Self {
            mode,
            settings,
            evaluation: Evaluation::default(),
            trial: Vec::new(),
            q: Vec::new(),
            residual: Vec::new(),
            increment: Vec::new(),
            weights: Vec::new(),
            held: Vec::new(),
            diagonal: Vec::new(),
            blocks: BlockDiagonal::default(),
            sparse: SparseCache::default(),
            krylov: KrylovSolver::default(),
        }
    }

    /// Symbolic factorisations built and reused so far (full mode).
    pub fn symbolic_counts(&self) -> (usize, usize) {
        (self.sparse.symbolic_builds, self.sparse.symbolic_reuses)
    }

    /// Solves `G(q) = 0` from `predictor` for the step ending at `t_new`. On success
    /// `self.trial` and `self.evaluation` hold the accepted states and forces.
    pub fn solve(
        &mut self,
        world: &World,
        dofs: &DofData,
        h: f64,
        t_new: f64,
        form: &ImplicitForm<'_>,
        profile: &mut StepProfile,
    ) -> Result<NewtonOutcome, StepError> {
        let predictor = form.predictor;
        let n = dofs.len();
        self.trial.clear();
        self.trial.extend_from_slice(world.states());
        world.apply_prescribed(&mut self.trial, t_new);
        self.q.clear();
        self.q.extend_from_slice(predictor);
        self.residual.resize(n, 0.0);
        self.increment.resize(n, 0.0);
        let alpha = form.alpha;
        let derivatives = match self.mode {
            JacobianMode::None => Jacobians::ForcesOnly,
            JacobianMode::Block | JacobianMode::Full | JacobianMode::Krylov => Jacobians::Stiffness { alpha },
        };
        let reuse = self.settings.reuse_jacobian && self.mode != JacobianMode::None;
        // The Newton matrix is formed at the first iteration and whenever `refresh` is set.
        let mut refresh = true;
        let mut matrix_status = (0u64, 0u64);
        let mut last_increment = f64::INFINITY;
        let mut predicted_error = f64::INFINITY;
        let mut residual_norm = f64::INFINITY;
        let mut stalls = 0usize;
        let mut evaluations = 0usize;
        let mut solves = 0usize;
        // Residual and closed contacts of the iterate the last increment started from, and the
        // backtracking steps taken (line search across a kink, below).
        let mut base: Option<(f64, u64)> = None;
        let mut backtracks = 0usize;
        // The frozen active set: `holding` while the statuses in `self.held` (taken from the
        // first evaluation) are imposed on the law; `checking` for the evaluation of the plain
        // law at an iterate that converged with them.
        // Only with the coupled matrices: a block-Jacobi iteration contracts too slowly for a
        // held status to pay (docs/dynamics.md, "The frozen active set").
        let mut holding =
            self.settings.active_set && matches!(self.mode, JacobianMode::Full | JacobianMode::Krylov);
        let mut checking = false;
        let mut early_updates = self.settings.early_status_updates;
        // Whether this iteration's evaluation also computes the derivatives although no matrix
        // is due (`NewtonSettings::derivatives_after_a_change`).
        let mut derivatives_likely = false;
        let mut passes = 0usize;
        self.held.clear();
        // Bounded by the cap on linear solves: backtracks and status checks are bounded too.
        for iteration in 0.. {
            let clock = profile.start();
            // States of the iterate: v = alpha q + b_v.
            for (k, &b) in dofs.bodies.iter().enumerate() {
                let s = &mut self.trial[b as usize];
                let i = 3 * k;
                s.position.x = self.q[i];
                s.position.y = self.q[i + 1];
                s.angle = self.q[i + 2];
                // A held DOF keeps its position (the predictor's, its current one) at rest.
                let velocity = |c: usize| {
                    if dofs.held[i + c] {
                        0.0
                    } else {
                        alpha * self.q[i + c] + form.b_v[i + c]
                    }
                };
                s.velocity.x = velocity(0);
                s.velocity.y = velocity(1);
                s.angular_velocity = velocity(2);
            }
            profile.stop(Stage::Update, clock);
            // A check needs only the forces; the matrix is formed afterwards if it failed.
            let forming = !checking && (refresh || !reuse);
            let with_derivatives = forming || (!checking && derivatives_likely);
            let clock = profile.start();
            let jacobians = if with_derivatives {
                derivatives
            } else {
                Jacobians::ForcesOnly
            };
            // An early active-set update evaluates the plain law (module docs of the setting).
            let early = holding && !checking && !self.held.is_empty() && solves > 0 && early_updates > 0;
            let held = holding && !checking && !self.held.is_empty() && !early;
            self.evaluate(world, t_new, h, jacobians, held);
            evaluations += 1;
            profile.stop(Stage::Forces, clock);
            // Whether an early update changed the held statuses, and whether the reversal rule
            // held a contact against the law's choice (then its forces are evaluated again).
            let mut early_changed = false;
            let mut reversed = false;
            if early {
                early_updates -= 1;
                for (held, chosen) in self
                    .held
                    .iter_mut()
                    .zip(statuses_of(&self.evaluation.contact_forces))
                {
                    early_changed |= *held != chosen;
                    // With the reversal rule: taken exactly, an update makes a sliding contact
                    // whose velocity crossed zero flip its force from one iterate to the next
                    // (measured: twice the iterations and five times the retried steps at
                    // `h omega = 14`; docs/dynamics.md).
                    *held = next_held_status(*held, chosen);
                    reversed |= *held != chosen;
                }
                // Where the law chose the held statuses this evaluation is the held law's;
                // a contact held sticking against the law's choice needs the held forces.
                if reversed {
                    let clock = profile.start();
                    self.evaluate(world, t_new, h, jacobians, true);
                    profile.stop(Stage::Forces, clock);
                    evaluations += 1;
                }
            }
            let clock = profile.start();
            if iteration == 0 {
                self.compute_weights(world, dofs, t_new);
            }
            if holding && self.held.is_empty() {
                // The first evaluation chooses the statuses held from now on (identical forces).
                self.held.extend(statuses_of(&self.evaluation.contact_forces));
            }
            // G = M a - F, a = alpha v + b_a; judged per body against its load.
            residual_norm = 0.0;
            let mut finite = true;
            for (k, &b) in dofs.bodies.iter().enumerate() {
                let s = &self.trial[b as usize];
                let f = self.evaluation.body_forces[b as usize];
                let v = [s.velocity.x, s.velocity.y, s.angular_velocity];
                for c in 0..3 {
                    let i = 3 * k + c;
                    if dofs.held[i] {
                        // Constrained: no equation of motion (the guide's reaction, `-f`, is
                        // whatever balances it), so no residual and, with the identity rows of
                        // the matrix, no increment.
                        self.residual[i] = 0.0;
                        continue;
                    }
                    let a = alpha * v[c] + form.b_a[i];
                    let r = dofs.mass[i] * a - f[c];
                    self.residual[i] = r;
                    finite &= r.is_finite();
                    residual_norm = f64::max(residual_norm, r.abs() * self.weights[i]);
                }
            }
            profile.stop(Stage::Update, clock);
            // (`f64::max` drops NaN, hence the flag.)
            if !finite || !residual_norm.is_finite() {
                return Err(StepError::NonFinite {
                    time: t_new,
                    body: first_non_finite(&self.residual, dofs),
                });
            }
            let outcome = NewtonOutcome {
                iterations: solves,
                evaluations,
            };
            let mut checked_and_changed = early_changed;
            if early_changed {
                last_increment = f64::INFINITY;
                predicted_error = f64::INFINITY;
            }
            if checking {
                checking = false;
                // The plain law at an iterate that converged with the held statuses: where it
                // chooses the same statuses it gives the same forces, and the step is solved.
                if statuses_of(&self.evaluation.contact_forces).eq(self.held.iter().copied()) {
                    return Ok(outcome);
                }
                // Solve again holding the statuses the law chose here (the primal-dual active
                // set update); after a few passes the law chooses by itself.
                passes += 1;
                if passes < MAX_ACTIVE_SET_PASSES {
                    for (held, chosen) in self
                        .held
                        .iter_mut()
                        .zip(statuses_of(&self.evaluation.contact_forces))
                    {
                        *held = next_held_status(*held, chosen);
                    }
                } else {
                    holding = false;
                    self.held.clear();
                }
                last_increment = f64::INFINITY;
                predicted_error = f64::INFINITY;
                checked_and_changed = true;
            }
            let residual_converged = residual_norm <= self.settings.residual_tolerance;
            if residual_converged && predicted_error <= self.settings.increment_tolerance {
                // An early update that changed nothing was this iterate's check.
                if holding && !early {
                    checking = true;
                    continue;
                }
                return Ok(outcome);
            }
            if solves == self.settings.max_iterations {
                break;
            }
            let status = status_signature(statuses_of(&self.evaluation.contact_forces));
            // Line search across a kink: an increment that opened or closed a contact and made
            // the residual grow is halved (the iterate moves back half way) instead of being
            // followed by a new solve. Across the contact's kink (no force on one side, the
            // capped dashpot's `(1 + kappa) k_n` on the other) full Newton steps can cycle
            // between the two sides forever; backtracking walks toward the kink, where the root
            // is. (With the statuses held there is no kink to cross.)
            if let Some((base_residual, base_closed)) = base
                && !checked_and_changed
                && residual_norm > base_residual
                && status.0 != base_closed
                && backtracks < MAX_BACKTRACKS
            {
                backtracks += 1;
                for i in 0..n {
                    self.increment[i] *= 0.5;
                    self.q[i] -= self.increment[i];
                }
                // The contraction is measured afresh from the next increment.
                last_increment = f64::INFINITY;
                predicted_error = f64::INFINITY;
                continue;
            }
            base = Some((residual_norm, status.0));
            let closed_changed = status.0 != matrix_status.0;
            let friction_changed = status.1 != matrix_status.1;
            // A contact closed or opened since the matrix was formed (or a check changed a
            // status): a matrix without a closed contact's stiffness, or with a sliding
            // contact's where it now sticks, can make a stiff step diverge, so the derivatives
            // are evaluated at this iterate (same forces) and the matrix formed again.
            let form_now = forming || closed_changed || (checked_and_changed && friction_changed);
            // (The evaluation above had them if it was made with the derivatives: it was not
            // a check, so it held the same statuses.)
            if !with_derivatives && form_now && self.mode != JacobianMode::None {
                let clock = profile.start();
                let held = holding && !self.held.is_empty();
                self.evaluate(world, t_new, h, derivatives, held);
                profile.stop(Stage::Forces, clock);
                evaluations += 1;
            }
            derivatives_likely = reuse && self.settings.derivatives_after_a_change && !forming && form_now;
            if form_now {
                self.form_matrix(world, dofs, alpha, profile)?;
                matrix_status = status;
                refresh = false;
            } else if friction_changed {
                // Only friction modes changed: this iteration keeps the old matrix (as a
                // preconditioner would), the next one forms it again.
                refresh = true;
            }
            self.linear_solve(dofs, alpha, profile)?;
            solves += 1;
            let clock = profile.start();
            let mut increment = 0.0;
            let mut finite = true;
            for i in 0..n {
                let d = self.increment[i];
                self.q[i] += d;
                finite &= d.is_finite();
                increment = f64::max(increment, d.abs() * dofs.length_scale[i]);
            }
            if !finite {
                return Err(StepError::NonFinite {
                    time: t_new,
                    body: first_non_finite(&self.increment, dofs),
                });
            }
            // Contraction of this increment against the last; the first increment is its own
            // estimate.
            let theta = increment / last_increment;
            let negligible = increment <= self.settings.increment_tolerance;
            // Never looser than the last increment itself.
            predicted_error = if last_increment.is_infinite() || negligible {
                // Below the tolerance the ratio of two increments is round-off, not a rate.
                increment
            } else if theta < NOT_CONTRACTING {
                (theta / (1.0 - theta)).max(1.0) * increment
            } else {
                f64::INFINITY
            };
            if last_increment.is_finite() && !negligible && theta >= NOT_CONTRACTING {
                stalls += 1;
                // Once: a fresh matrix may restore the contraction. Twice: with the statuses
                // held, let the law choose them instead; otherwise give up now, so the step
                // is retried as halves instead of iterating to the cap.
                refresh = true;
                if stalls >= 2 && holding {
                    holding = false;
                    self.held.clear();
                    stalls = 0;
                } else if stalls >= 2 {
                    profile.stop(Stage::Update, clock);
                    return Err(StepError::NewtonFailed {
                        time: t_new,
                        iterations: solves,
                        residual: residual_norm,
                        increment,
                    });
                }
            }
            last_increment = increment;
            profile.stop(Stage::Update, clock);
            // One more evaluation is needed to know the residual at the new iterate, unless the
            // increment already says it cannot have moved.
            if increment == 0.0 && residual_converged && !holding {
                return Ok(NewtonOutcome {
                    iterations: solves,
                    evaluations,
                });
            }
        }
        Err(StepError::NewtonFailed {
            time: t_new,
            iterations: self.settings.max_iterations,
            residual: residual_norm,
            increment: last_increment,
        })
    }

    /// Evaluates the forces (and `jacobians`) at `self.trial`, with the held statuses when
    /// `held`.
    fn evaluate(&mut self, world: &World, t: f64, h: f64, jacobians: Jacobians, held: bool) {
        if held {
            world.evaluate_held(&self.trial, t, h, jacobians, &self.held, &mut self.evaluation);
        } else {
            world.evaluate(&self.trial, t, h, jacobians, &mut self.evaluation);
        }
    }

    /// Each DOF's residual weight (`NewtonSolver::weights`), from its body's load scale: its
    /// external force (weight, applied load, exciter), never below its weight in 1 m/s^2 (a free
    /// body in zero gravity). The contact forces a body carries are deliberately not part of it
    /// (module docs: judged against them, a settling bed kept its kinetic energy up). Formed once
    /// a step, so that an iteration multiplies instead of dividing twice per DOF.
    fn compute_weights(&mut self, world: &World, dofs: &DofData, t: f64) {
        self.weights.clear();
        for (k, &b) in dofs.bodies.iter().enumerate() {
            let external = world.external_force(b as usize, t).length();
            // The real mass: density scaling changes inertia, not the loads.
            let load = external.max(world.bodies()[b as usize].mass);
            self.weights
                .extend((0..3).map(|c| 1.0 / (dofs.length_scale[3 * k + c] * load)));
        }
    }

    /// Forms (and factors) the Newton matrix from the current evaluation's derivatives.
    fn form_matrix(
        &mut self,
        world: &World,
        dofs: &DofData,
        alpha: f64,
        profile: &mut StepProfile,
    ) -> Result<(), StepError> {
        let clock = profile.start();
        match self.mode {
            JacobianMode::None => {}
            JacobianMode::Block => {
                dofs.newton_diagonal(alpha, &mut self.diagonal);
                self.blocks
                    .assemble(&self.evaluation, &self.diagonal, &dofs.held, &dofs.bodies);
                profile.jacobian_updates += 1;
            }
            JacobianMode::Full => {
                self.sparse_factor(world, dofs, alpha)?;
                profile.jacobian_updates += 1;
            }
            JacobianMode::Krylov => {
                self.krylov.form(world, &mut self.evaluation, dofs, alpha);
                profile.jacobian_updates += 1;
            }
        }
        profile.stop(Stage::Jacobian, clock);
        Ok(())
    }

    /// `increment = -J^{-1} G` with the Newton matrix last formed.
    fn linear_solve(
        &mut self,
        dofs: &DofData,
        alpha: f64,
        profile: &mut StepProfile,
    ) -> Result<(), StepError> {
        let clock = profile.start();
        match self.mode {
            JacobianMode::None => {
                // Held DOFs have no residual, hence no increment.
                for i in 0..dofs.len() {
                    let diagonal = alpha * alpha * dofs.mass[i] + dofs.external_stiffness[i];
                    self.increment[i] = -self.residual[i] / diagonal;
                }
            }
            JacobianMode::Block => self.blocks.solve(&self.residual, &mut self.increment),
            JacobianMode::Full => {
                let lu = self
                    .sparse
                    .numeric
                    .as_ref()
                    .ok_or_else(|| StepError::LinearSolve("no factorisation".into()))?;
                let rhs = faer::Col::<f64>::from_fn(dofs.len(), |i| -self.residual[i]);
                let x = faer::prelude::Solve::solve(lu, &rhs);
                for i in 0..dofs.len() {
                    self.increment[i] = x[i];
                }
            }
            JacobianMode::Krylov => {
                let outer = OuterTolerances {
                    residual_weights: &self.weights,
                    length_scale: &dofs.length_scale,
                    residual: self.settings.residual_tolerance,
                    increment: self.settings.increment_tolerance,
                };
                let inner = self
                    .krylov
                    .solve(&self.residual, &mut self.increment, Some(outer));
                profile.inner_iterations += inner;
            }
        }
        profile.stop(Stage::LinearSolve, clock);
        Ok(())
    }

    /// Assembles `alpha^2 M - dF/dq - alpha dF/dv` as a sparse matrix and factors it (LU),
    /// reusing the symbolic factorisation while the contact pattern is unchanged.
    fn sparse_factor(&mut self, world: &World, dofs: &DofData, alpha: f64) -> Result<(), StepError> {
        let n = dofs.len();
        let a2 = alpha * alpha;
        let elements = world.elements().as_slice();
        let cache = &mut self.sparse;
        // Pattern: diagonal blocks of all dynamic bodies, then per element the blocks it touches.
        let coupling_now = elements.iter().map(|e| {
            (
                dofs.slot[e.key.vertex_body as usize],
                dofs.slot[e.key.edge_body as usize],
            )
        });
        let same = cache.pattern.is_some() && cache.coupling.iter().copied().eq(coupling_now.clone());
        if !same {
            cache.coupling.clear();
            cache.coupling.extend(coupling_now);
            cache.indices.clear();
            for k in 0..n / 3 {
                for r in 0..3 {
                    for c in 0..3 {
                        cache.indices.push(Pair::new(3 * k + r, 3 * k + c));
                    }
                }
            }
            for &(sv, se) in &cache.coupling {
                for (rs, cs) in [(sv, sv), (sv, se), (se, sv), (se, se)] {
                    if rs == u32::MAX || cs == u32::MAX {
                        continue;
                    }
                    for r in 0..3 {
                        for c in 0..3 {
                            cache
                                .indices
                                .push(Pair::new(3 * rs as usize + r, 3 * cs as usize + c));
                        }
                    }
                }
            }
            let (sym, argsort) = SymbolicSparseColMat::try_new_from_indices(n, n, &cache.indices)
                .map_err(|e| StepError::LinearSolve(format!("{e:?}")))?;
            let lu =
                SymbolicLu::try_new(sym.as_ref()).map_err(|e| StepError::LinearSolve(format!("{e:?}")))?;
            cache.pattern = Some((sym, argsort, lu));
            cache.symbolic_builds += 1;
        } else {
            cache.symbolic_reuses += 1;
        }
        cache.values.clear();
        // Rows and columns of held DOFs are the identity's (their increment is zero, and the
        // free DOFs solve the reduced system).
        for k in 0..n / 3 {
            for r in 0..3 {
                for c in 0..3 {
                    let i = 3 * k + r;
                    cache.values.push(match (r == c, dofs.held[i]) {
                        (true, true) => 1.0,
                        (true, false) => a2 * dofs.mass[i] + dofs.external_stiffness[i],
                        (false, _) => 0.0,
                    });
                }
            }
        }
        for (&(sv, se), stiffness) in cache.coupling.iter().zip(&self.evaluation.stiffness) {
            let k = stiffness.matrix();
            for ((rs, ro), (cs, co)) in [
                ((sv, 0), (sv, 0)),
                ((sv, 0), (se, 3)),
                ((se, 3), (sv, 0)),
                ((se, 3), (se, 3)),
            ] {
                if rs == u32::MAX || cs == u32::MAX {
                    continue;
                }
                for r in 0..3 {
                    for c in 0..3 {
                        let (row, column) = (3 * rs as usize + r, 3 * cs as usize + c);
                        cache.values.push(if dofs.held[row] || dofs.held[column] {
                            0.0
                        } else {
                            -k[ro + r][co + c]
                        });
                    }
                }
            }
        }
        let (sym, argsort, sym_lu) = cache.pattern.as_ref().expect("pattern built above");
        let matrix = SparseColMat::new_from_argsort(sym.clone(), argsort, &cache.values)
            .map_err(|e| StepError::LinearSolve(format!("{e:?}")))?;
        let lu = Lu::try_new_with_symbolic(sym_lu.clone(), matrix.as_ref())
            .map_err(|e| StepError::LinearSolve(format!("{e:?}")))?;
        cache.numeric = Some(lu);
        Ok(())
    }
}

/// Replaces the rows and columns of the DOFs a guide holds (`held`, the body's three flags) by
/// the identity's: their increment is zero and the free DOFs' solve is the reduced system's.
// Row and column indices mirror the block notation.
#[allow(clippy::needless_range_loop)]
fn hold_rows_and_columns(block: &mut [[f64; 3]; 3], held: &[bool]) {
    for d in (0..3).filter(|&d| held[d]) {
        for e in 0..3 {
            block[d][e] = 0.0;
            block[e][d] = 0.0;
        }
        block[d][d] = 1.0;
    }
}

/// Solves a 3x3 system (the blocks are not symmetric once friction couples the directions).
/// A Park block `alpha^2 M - K` is strictly diagonally dominant by rows at the steps ballast
/// uses (`alpha^2 m` is far above the contact stiffness), and then Gaussian elimination needs no
/// pivoting to be stable (Golub & Van Loan, section 3.4.10): a branch-free elimination. Other
/// matrices take partial pivoting.
pub fn solve3(m: &[[f64; 3]; 3], b: [f64; 3]) -> [f64; 3] {
    if !diagonally_dominant(m) {
        return solve3_pivoted(m, b);
    }
    let l10 = m[1][0] / m[0][0];
    let l20 = m[2][0] / m[0][0];
    let u11 = m[1][1] - l10 * m[0][1];
    let u12 = m[1][2] - l10 * m[0][2];
    let y1 = b[1] - l10 * b[0];
    let v21 = m[2][1] - l20 * m[0][1];
    let v22 = m[2][2] - l20 * m[0][2];
    let l21 = v21 / u11;
    let u22 = v22 - l21 * u12;
    let y2 = b[2] - l20 * b[0] - l21 * y1;
    let x2 = y2 / u22;
    let x1 = (y1 - u12 * x2) / u11;
    let x0 = (b[0] - m[0][1] * x1 - m[0][2] * x2) / m[0][0];
    [x0, x1, x2]
}

/// The inverse of a 3x3 block by its cofactors, `adj(B) / det(B)` (about thirty products
/// instead of three eliminations), unless the block is near singular: `|det B|` below
/// [`NEAR_SINGULAR`] of the product of its diagonal (Hadamard's bound for a positive definite
/// matrix), where three pivoted solves are used. Row dominance cannot choose here: the rows of
/// a Park block mix forces and torques, so a block of a well-posed body is rarely dominant.
pub fn inverse3(m: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let cofactor = |r0: usize, r1: usize, c0: usize, c1: usize| m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0];
    // adj(B)[i][j] is the cofactor of B[j][i].
    let adjugate = [
        [cofactor(1, 2, 1, 2), -cofactor(0, 2, 1, 2), cofactor(0, 1, 1, 2)],
        [-cofactor(1, 2, 0, 2), cofactor(0, 2, 0, 2), -cofactor(0, 1, 0, 2)],
        [cofactor(1, 2, 0, 1), -cofactor(0, 2, 0, 1), cofactor(0, 1, 0, 1)],
    ];
    let determinant = m[0][0] * adjugate[0][0] + m[0][1] * adjugate[1][0] + m[0][2] * adjugate[2][0];
    let diagonal = (m[0][0] * m[1][1] * m[2][2]).abs();
    if !(determinant.abs() >= NEAR_SINGULAR * diagonal && determinant.is_finite()) || diagonal == 0.0 {
        let columns = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]].map(|e| solve3_pivoted(m, e));
        return [0, 1, 2].map(|r| [columns[0][r], columns[1][r], columns[2][r]]);
    }
    adjugate.map(|row| row.map(|a| a / determinant))
}

/// `|det B|` against the product of `B`'s diagonal below which [`inverse3`] pivots.
const NEAR_SINGULAR: f64 = 1e-8;

/// Strict diagonal dominance by rows.
fn diagonally_dominant(m: &[[f64; 3]; 3]) -> bool {
    (0..3).all(|i| {
        let off: f64 = (0..3).filter(|&j| j != i).map(|j| m[i][j].abs()).sum();
        m[i][i].abs() > off
    })
}

/// Gaussian elimination with partial pivoting.
#[allow(clippy::needless_range_loop)]
fn solve3_pivoted(m: &[[f64; 3]; 3], b: [f64; 3]) -> [f64; 3] {
    let mut a = [
        [m[0][0], m[0][1], m[0][2], b[0]],
        [m[1][0], m[1][1], m[1][2], b[1]],
        [m[2][0], m[2][1], m[2][2], b[2]],
    ];
    for col in 0..3 {
        let pivot = (col..3)
            .max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))
            .unwrap_or(col);
        a.swap(col, pivot);
        let p = a[col][col];
        for row in col + 1..3 {
            let f = a[row][col] / p;
            for k in col..4 {
                a[row][k] -= f * a[col][k];
            }
        }
    }
    let mut x = [0.0; 3];
    for row in (0..3).rev() {
        let mut s = a[row][3];
        for k in row + 1..3 {
            s -= a[row][k] * x[k];
        }
        x[row] = s / a[row][row];
    }
    x
}

fn first_non_finite(values: &[f64], dofs: &DofData) -> Option<u32> {
    values
        .iter()
        .position(|v| !v.is_finite())
        .map(|i| dofs.bodies[i / 3])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solve3_pivots_when_the_block_is_not_diagonally_dominant() {
        // A zero in the first pivot position: elimination without pivoting would divide by 0.
        let m = [[0.0, 2.0, 1.0], [1.0, 1.0, 0.0], [3.0, 0.0, 1.0]];
        let x = [0.5, -1.0, 2.0];
        let b = [0, 1, 2].map(|r| m[r][0] * x[0] + m[r][1] * x[1] + m[r][2] * x[2]);
        let y = solve3(&m, b);
        for k in 0..3 {
            assert!((x[k] - y[k]).abs() < 1e-14, "{y:?}");
        }
    }

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn inverse3_inverts_dominant_and_other_blocks() {
        let dominant = [[4.0, 1.0, -2.0], [0.5, 3.0, 1.0], [2.0, -1.0, 5.0]];
        let other = [[0.0, 2.0, 1.0], [1.0, 1.0, 0.0], [3.0, 0.0, 1.0]];
        for m in [dominant, other] {
            let inverse = inverse3(&m);
            for r in 0..3 {
                for c in 0..3 {
                    let product: f64 = (0..3).map(|k| m[r][k] * inverse[k][c]).sum();
                    let identity = if r == c { 1.0 } else { 0.0 };
                    assert!((product - identity).abs() < 1e-14, "{m:?}: {inverse:?}");
                }
            }
        }
    }

    #[test]
    fn solve3_inverts_a_non_symmetric_block() {
        let m = [[4.0, 1.0, -2.0], [0.5, 3.0, 1.0], [2.0, -1.0, 5.0]];
        let x = [1.0, -2.0, 0.5];
        let b = [
            m[0][0] * x[0] + m[0][1] * x[1] + m[0][2] * x[2],
            m[1][0] * x[0] + m[1][1] * x[1] + m[1][2] * x[2],
            m[2][0] * x[0] + m[2][1] * x[1] + m[2][2] * x[2],
        ];
        let y = solve3(&m, b);
        for k in 0..3 {
            assert!((x[k] - y[k]).abs() < 1e-14);
        }
    }
}
