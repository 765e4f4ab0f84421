//! The coupled Newton solve without a factorisation: inexact Newton with BiCGSTAB (van der Vorst
//! 1992; friction makes the Newton matrix unsymmetric) on the full Jacobian, matrix-free from the
//! per-contact stiffness the force law already gives (`ballast_contact::ContactStiffness`: a
//! product is two dot products per contact), right-preconditioned by the paper's block
//! diagonal (Macklin et al., "Non-smooth Newton methods for deformable multi-body dynamics",
//! 2019, precondition the same way).
//!
//! The matrix is `J = alpha^2 M - sum_c P_c^T (dF/dq + alpha dF/dv)_c P_c`, with `P_c` picking the
//! six coordinates of contact `c`'s two bodies (fixed and driven bodies have none). Products are
//! summed contact by contact in element order, sequentially, so the solve does not depend on
//! the thread count.
//!
//! Why the iteration is written here and not taken from faer: faer 0.24.4's
//! `matrix_free::bicgstab` with `InitialGuessStatus::Zero` (the natural start of a Newton
//! correction) returns NaN on a 3x3 diagonal system with identity preconditioners (regression
//! test `known_faer_bicgstab_fails_on_a_diagonal_system` below; with `MaybeNonZero` it
//! converges), and Newton matrices of a few free bodies are such systems. The iteration is the standard
//! preconditioned BiCGSTAB (Saad, *Iterative Methods for Sparse Linear Systems*, Algorithm 7.7
//! with right preconditioning), thirty lines, with its breakdowns handled.

use crate::newton::{BlockDiagonal, DofData};
use crate::world::{Evaluation, World};
use ballast_contact::ContactStiffness;

/// Relative residual at which the inner solve stops: an inexact Newton forcing term (Eisenstat &
/// Walker 1996); the outer iteration corrects what is left. With the absolute bound of
/// [`OuterTolerances`] beside it, 1e-2 cost the least on the 200-stone copies of both stiff
/// examples (docs/performance.md, "The inner solve stopped by the outer test, and three sleeper
/// seeds"): 1e-3 spent 22-48 % more inner iterations for -6 to +9 % Newton iterations, 3e-2
/// more Newton iterations than the inner ones it saved. (On these chaotic beds the Newton
/// iterations of one scene move by tens of percent with any change of the iterates' last
/// digits; the inner iterations fell on every scene measured.)
const FORCING: f64 = 1e-2;

/// Inner iterations after which the inner solve gives its best so far.
const MAX_INNER: usize = 200;

/// Fraction of the outer iteration's tolerances below which an inner solve is precise enough
/// whatever its relative residual ([`OuterTolerances`]). At 0.1 the Newton iterations grew by
/// 15 % on the settling copy (the next iterate's residual too often just above the
/// tolerance); at 0.01 they did not. (With stiff contacts the residual bound is the one that
/// binds: at 0.01 and at 1 for the increment the runs were identical.)
const TOLERANCE_FRACTION: f64 = 0.01;

/// The outer (Newton) iteration's stopping test, which bounds how precise an inner solve needs
/// to be: once the linear residual left, weighted as the Newton residual is, is below a fraction
/// of the residual tolerance and its preconditioned image (an estimate of the increment's error,
/// m) below the same fraction of the increment tolerance, more inner iterations cannot change
/// whether the next Newton iterate passes (Eisenstat & Walker's forcing term is a relative
/// bound; near the root this absolute one is the looser and ends the last solves early).
#[derive(Debug, Clone, Copy)]
pub(crate) struct OuterTolerances<'a> {
    /// Per DOF, the weight of the Newton residual (`NewtonSolver::weights`).
    pub residual_weights: &'a [f64],
    /// Per DOF, the length scale of the increment (`DofData::length_scale`).
    pub length_scale: &'a [f64],
    /// The Newton residual tolerance (weighted max norm).
    pub residual: f64,
    /// The Newton increment tolerance (m, max norm).
    pub increment: f64,
}

impl OuterTolerances<'_> {
    /// Whether the weighted linear residual `r` is below the fraction of the residual tolerance.
    fn residual_within(&self, r: &[f64]) -> bool {
        let limit = TOLERANCE_FRACTION * self.residual;
        r.iter()
            .zip(self.residual_weights)
            .all(|(r, w)| r.abs() * w <= limit)
    }

    /// Whether the preconditioned residual `z` (a length per DOF, scaled) is below the fraction
    /// of the increment tolerance.
    fn increment_within(&self, z: &[f64]) -> bool {
        let limit = TOLERANCE_FRACTION * self.increment;
        z.iter().zip(self.length_scale).all(|(z, l)| z.abs() * l <= limit)
    }
}

/// The matrix-free Newton matrix, its block-diagonal preconditioner and the vectors of the
/// iteration (kept from step to step).
#[derive(Debug, Default)]
pub(crate) struct KrylovSolver {
    /// Per contact, in element order, its part of the Newton matrix: `dF/dq + alpha dF/dv` over
    /// `(x_V, y_V, theta_V, x_E, y_E, theta_E)`. Taken from the evaluation the matrix is formed
    /// from by swapping buffers, not copied.
    stiffness: Vec<ContactStiffness>,
    /// Per contact, where each of its six coordinates sits in the solver's vectors: its DOF
    /// index, or the sink (index `n`, past the DOFs) for a coordinate held by a guide or of a
    /// body without DOFs. The sink reads 0 and what is written to it is dropped, so a held
    /// coordinate neither moves the others nor is moved, without a branch per coordinate.
    index: Vec<[u32; 6]>,
    /// The elements' and the DOFs' revisions `index` was built for: it changes once a step at
    /// most, not at every matrix ((0, _): rebuild).
    index_revision: (u64, u64),
    /// `alpha^2 (m, m, I)` per DOF.
    diagonal: Vec<f64>,
    preconditioner: BlockDiagonal,
    /// r, r~, p, v, y, s, z, t: `n + 1` entries each, the last the sink of
    /// [`KrylovSolver::index`] (0 between products).
    work: [Vec<f64>; 8],
    /// Inner iterations of the last solve.
    pub inner_iterations: usize,
}

/// `K` sums of `term(i)` over `i` in `0..n`, each in four interleaved partial sums: a fixed order
/// (the same bits whatever the thread count), without one long chain of dependent additions
/// (a dot product of a 1000-stone bed's 3000 DOFs summed in one chain waits on 3000 additions
/// one after the other). `term` may also write the vectors it reads, so that an update and the
/// norm of its result are one pass.
#[inline(always)]
fn sums<const K: usize>(n: usize, mut term: impl FnMut(usize) -> [f64; K]) -> [f64; K] {
    let mut lanes = [[0.0; K]; 4];
    let whole = n - n % 4;
    let mut i = 0;
    while i < whole {
        for (l, lane) in lanes.iter_mut().enumerate() {
            let t = term(i + l);
            for (a, t) in lane.iter_mut().zip(t) {
                *a += t;
            }
        }
        i += 4;
    }
    let mut rest = [0.0; K];
    for j in whole..n {
        for (a, t) in rest.iter_mut().zip(term(j)) {
            *a += t;
        }
    }
    std::array::from_fn(|k| (lanes[0][k] + lanes[1][k]) + (lanes[2][k] + lanes[3][k]) + rest[k])
}

impl KrylovSolver {
    /// `out = J x`, with `x` and `out` of `n + 1` entries: `x[n]` is the sink and must be 0;
    /// `out[n]` is left 0.
    fn apply(&self, x: &[f64], out: &mut [f64]) {
        let n = self.diagonal.len();
        debug_assert!(x.len() == n + 1 && out.len() == n + 1 && x[n] == 0.0);
        for ((o, d), x) in out.iter_mut().zip(&self.diagonal).zip(x) {
            *o = d * x;
        }
        for (k, index) in self.stiffness.iter().zip(&self.index) {
            let mut local = [0.0; 6];
            for (l, &i) in local.iter_mut().zip(index) {
                *l = x[i as usize];
            }
            let y = k.apply(&local);
            for (y, &i) in y.iter().zip(index) {
                out[i as usize] -= y;
            }
        }
        out[n] = 0.0;
    }

    /// `out = B^{-1} x`.
    fn precondition(&self, x: &[f64], out: &mut [f64]) {
        let n = self.diagonal.len();
        for (k, (o, x)) in out[..n]
            .chunks_exact_mut(3)
            .zip(x[..n].chunks_exact(3))
            .enumerate()
        {
            o.copy_from_slice(&self.preconditioner.apply_inverse(k, [x[0], x[1], x[2]]));
        }
    }

    /// Forms the matrix from an evaluation with every contact's stiffness
    /// (`Jacobians::Stiffness`) at `alpha`, and its block-diagonal preconditioner. Held DOFs get
    /// identity rows and columns (no increment; the free DOFs solve the reduced system), in the
    /// contact blocks, the diagonal and the preconditioner. The evaluation's stiffness is moved
    /// into the matrix (its buffer is left with the matrix's last one, to be overwritten by the
    /// next evaluation with derivatives).
    pub fn form(&mut self, world: &World, evaluation: &mut Evaluation, dofs: &DofData, alpha: f64) {
        let held = &dofs.held;
        dofs.newton_diagonal(alpha, &mut self.diagonal);
        for (d, &h) in self.diagonal.iter_mut().zip(held) {
            if h {
                *d = 1.0;
            }
        }
        self.preconditioner
            .assemble(evaluation, &self.diagonal, held, &dofs.bodies);
        std::mem::swap(&mut self.stiffness, &mut evaluation.stiffness);
        let revision = (world.elements().revision(), dofs.revision);
        if revision.0 == 0 || revision != self.index_revision || self.index.len() != self.stiffness.len() {
            self.index.clear();
            self.index.extend(world.elements().as_slice().iter().map(|e| {
                coordinate_indices(
                    [
                        dofs.slot[e.key.vertex_body as usize],
                        dofs.slot[e.key.edge_body as usize],
                    ],
                    held,
                )
            }));
            self.index_revision = revision;
        }
    }

    /// `increment = -J^{-1} residual`, to the forcing tolerance or, when `outer` is given, until
    /// the outer test cannot tell the difference ([`OuterTolerances`]), whichever comes first
    /// (preconditioned BiCGSTAB, module docs); returns the inner iterations. On a breakdown the
    /// best iterate so far is returned (the preconditioned residual if none, which is also the
    /// answer when the residual already meets `outer`): the outer iteration's contraction test
    /// judges it.
    pub fn solve(
        &mut self,
        residual: &[f64],
        increment: &mut [f64],
        outer: Option<OuterTolerances<'_>>,
    ) -> usize {
        let n = residual.len();
        debug_assert_eq!(n, self.diagonal.len());
        let mut work = std::mem::take(&mut self.work);
        for w in &mut work {
            w.clear();
            w.resize(n + 1, 0.0);
        }
        let [r, r_hat, p, v, y, s, z, t] = &mut work;
        let x = increment;
        x.fill(0.0);
        for (r, g) in r.iter_mut().zip(residual) {
            *r = -g;
        }
        r_hat.copy_from_slice(r);
        let [r_norm2] = sums(n, |i| [r[i] * r[i]]);
        // Whether the linear residual `r` (with `z` as scratch for its preconditioned image)
        // meets the outer tolerances.
        let precise_enough = |solver: &Self, r: &[f64], z: &mut [f64]| {
            outer.is_some_and(|outer| {
                outer.residual_within(&r[..n]) && {
                    solver.precondition(r, z);
                    outer.increment_within(&z[..n])
                }
            })
        };
        let threshold = if precise_enough(self, r, z) {
            0.0
        } else {
            FORCING * r_norm2.sqrt()
        };
        let (mut rho, mut alpha, mut omega) = (1.0, 1.0, 1.0);
        // `(r~, r)`, carried from the pass that updates `r`.
        let mut rho_new = r_norm2;
        let mut iterations = 0;
        while iterations < MAX_INNER && threshold > 0.0 {
            iterations += 1;
            if rho_new == 0.0 || omega == 0.0 {
                break;
            }
            let beta = rho_new / rho * (alpha / omega);
            for ((p, r), v) in p[..n].iter_mut().zip(&r[..n]).zip(&v[..n]) {
                *p = r + beta * (*p - omega * v);
            }
            self.precondition(p, y);
            self.apply(y, v);
            let [denominator] = sums(n, |i| [r_hat[i] * v[i]]);
            if denominator == 0.0 {
                break;
            }
            alpha = rho_new / denominator;
            // s = r - alpha v and x += alpha y, with |s|^2, in one pass.
            let [s_norm2] = sums(n, |i| {
                s[i] = r[i] - alpha * v[i];
                x[i] += alpha * y[i];
                [s[i] * s[i]]
            });
            if s_norm2.sqrt() <= threshold {
                break;
            }
            // `z = B^{-1} s` is needed below anyway: the outer test reads it as it is.
            self.precondition(s, z);
            if outer.is_some_and(|outer| outer.residual_within(&s[..n]) && outer.increment_within(&z[..n])) {
                break;
            }
            self.apply(z, t);
            let [tt, ts] = sums(n, |i| [t[i] * t[i], t[i] * s[i]]);
            if tt == 0.0 {
                break;
            }
            omega = ts / tt;
            // x += omega z and r = s - omega t, with |r|^2 and the next (r~, r), in one pass.
            let [r_norm2, next_rho] = sums(n, |i| {
                x[i] += omega * z[i];
                r[i] = s[i] - omega * t[i];
                [r[i] * r[i], r_hat[i] * r[i]]
            });
            rho = rho_new;
            rho_new = next_rho;
            if r_norm2.sqrt() <= threshold || precise_enough(self, r, z) {
                break;
            }
        }
        if x.iter().any(|v| !v.is_finite()) || x.iter().all(|v| *v == 0.0) {
            let minus_residual: Vec<f64> = residual.iter().map(|g| -g).collect();
            self.precondition(&minus_residual, x);
        }
        self.work = work;
        self.inner_iterations = iterations;
        iterations
    }
}

/// [`KrylovSolver::index`] for a contact between the bodies of DOF slots `slots`
/// (`u32::MAX`: no DOFs), with `held` the held flags of all `n` DOFs.
fn coordinate_indices(slots: [u32; 2], held: &[bool]) -> [u32; 6] {
    let sink = held.len() as u32;
    std::array::from_fn(|i| {
        let slot = slots[i / 3];
        let dof = 3 * slot as usize + i % 3;
        if slot == u32::MAX || held[dof] {
            sink
        } else {
            dof as u32
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A solver for `dofs` masses and contacts (stiffness, coordinate indices) given directly
    /// (no world).
    fn solver(mass: &[f64], alpha: f64, contacts: Vec<(ContactStiffness, [u32; 6])>) -> KrylovSolver {
        let mut s = KrylovSolver {
            diagonal: mass.iter().map(|m| alpha * alpha * m).collect(),
            ..Default::default()
        };
        s.preconditioner.assemble_from(
            &s.diagonal.clone(),
            &[],
            contacts.iter().flat_map(|(k, index)| {
                let own = k.own_blocks();
                [(index[0] / 3, own.vertex), (index[3] / 3, own.edge)]
            }),
        );
        (s.stiffness, s.index) = contacts.into_iter().unzip();
        s
    }

    #[test]
    fn sums_visit_every_index_once_whatever_the_remainder() {
        for n in [0, 1, 3, 4, 7, 12] {
            let mut visited = vec![0; n];
            let [count, squares] = sums(n, |i| {
                visited[i] += 1;
                [1.0, (i * i) as f64]
            });
            assert!(visited.iter().all(|&v| v == 1), "{n}: {visited:?}");
            assert_eq!(count, n as f64);
            assert_eq!(squares, (0..n).map(|i| (i * i) as f64).sum::<f64>());
        }
    }

    #[test]
    fn without_contacts_the_solve_is_the_mass_solve() {
        let mass = [2.0, 2.0, 0.5];
        let mut s = solver(&mass, 10.0, Vec::new());
        let residual = [1.0, -2.0, 0.25];
        let mut increment = [0.0; 3];
        s.solve(&residual, &mut increment, None);
        for i in 0..3 {
            assert!(
                (increment[i] + residual[i] / (100.0 * mass[i])).abs() < 1e-12,
                "{increment:?}"
            );
        }
    }

    /// Two bodies joined by one sliding contact: its coupling of the tangent to the normal
    /// makes the matrix unsymmetric.
    fn coupled_unsymmetric_solver() -> KrylovSolver {
        let k = ContactStiffness {
            normal: [0.6, -0.8, 0.02, -0.6, 0.8, -0.03],
            tangent: [0.8, 0.6, -0.01, -0.8, -0.6, 0.025],
            normal_stiffness: 60.0,
            tangential_stiffness: 0.0,
            slip_coupling: -25.0,
            force: [3.0, -4.0],
            vertex_arm_force: 0.05,
            edge_arm_force: -0.04,
        };
        let contacts = vec![(k, coordinate_indices([0, 1], &[false; 6]))];
        solver(&[1.0, 1.0, 0.2, 2.0, 2.0, 0.3], 10.0, contacts)
    }

    /// `|J x + g| / |g|`.
    fn relative_linear_residual(s: &KrylovSolver, x: &[f64; 6], residual: &[f64; 6]) -> f64 {
        // The product's vectors carry the sink past the six DOFs.
        let (mut x_sunk, mut jx) = ([0.0; 7], [0.0; 7]);
        x_sunk[..6].copy_from_slice(x);
        s.apply(&x_sunk, &mut jx);
        let error: f64 = jx
            .iter()
            .zip(residual)
            .map(|(a, g)| (a + g).powi(2))
            .sum::<f64>()
            .sqrt();
        error / residual.iter().map(|g| g * g).sum::<f64>().sqrt()
    }

    const COUPLED_RESIDUAL: [f64; 6] = [1.0, -2.0, 0.5, 0.25, 3.0, -1.0];

    #[test]
    fn a_coupled_unsymmetric_system_is_solved_to_the_forcing_tolerance() {
        let mut s = coupled_unsymmetric_solver();
        let mut x = [0.0; 6];
        s.solve(&COUPLED_RESIDUAL, &mut x, None);
        let relative = relative_linear_residual(&s, &x, &COUPLED_RESIDUAL);
        assert!(relative <= FORCING, "{relative}");
    }

    #[test]
    fn the_outer_tolerances_end_the_solve_only_once_it_cannot_matter() {
        let mut s = coupled_unsymmetric_solver();
        let length_scale = [1.0; 6];
        let outer = |weight: &'static [f64; 6]| OuterTolerances {
            residual_weights: weight,
            length_scale: &length_scale,
            residual: 1.0,
            // The block-diagonal increment is about 0.03 here.
            increment: 10.0,
        };
        // A residual far below what the outer test resolves: no inner iteration, and the
        // answer is the block-diagonal one.
        let mut x = [0.0; 6];
        let inner = s.solve(&COUPLED_RESIDUAL, &mut x, Some(outer(&[1e-6; 6])));
        assert_eq!(inner, 0);
        let (mut minus, mut block) = ([0.0; 7], [0.0; 7]);
        for (m, g) in minus.iter_mut().zip(COUPLED_RESIDUAL) {
            *m = -g;
        }
        s.precondition(&minus, &mut block);
        assert_eq!(x[..], block[..6]);
        // One the outer test does resolve: solved as without it, to the forcing tolerance.
        let mut y = [0.0; 6];
        let inner = s.solve(&COUPLED_RESIDUAL, &mut y, Some(outer(&[1.0; 6])));
        assert!(inner > 0);
        let relative = relative_linear_residual(&s, &y, &COUPLED_RESIDUAL);
        assert!(relative <= FORCING, "{relative}");
    }

    /// Known: faer 0.24.4's BiCGSTAB fails on a diagonal system (module docs). If this starts to
    /// fail, faer has been fixed and `KrylovSolver::solve` can call it.
    #[test]
    fn known_faer_bicgstab_fails_on_a_diagonal_system() {
        use faer::dyn_stack::{MemBuffer, MemStack};
        use faer::matrix_free::IdentityPrecond;
        use faer::matrix_free::bicgstab::{BicgParams, bicgstab, bicgstab_scratch};
        let a = faer::Mat::<f64>::from_fn(3, 3, |i, j| if i == j { [200.0, 200.0, 50.0][i] } else { 0.0 });
        let b = faer::Mat::<f64>::from_fn(3, 1, |i, _| i as f64 + 1.0);
        let mut x = faer::Mat::<f64>::zeros(3, 1);
        let id = IdentityPrecond { dim: 3 };
        let required = bicgstab_scratch(id, id, a.as_ref(), 1, faer::Par::Seq);
        let mut buffer = MemBuffer::new(required);
        let params = BicgParams {
            initial_guess: faer::matrix_free::InitialGuessStatus::Zero,
            rel_tolerance: 1e-3,
            max_iters: 20,
            ..Default::default()
        };
        let result = bicgstab(
            x.as_mut(),
            id,
            id,
            a.as_ref(),
            b.as_ref(),
            params,
            |_| {},
            faer::Par::Seq,
            MemStack::new(&mut buffer),
        );
        assert!(result.is_err() && x.get(0, 0).is_nan(), "{result:?}");
    }
}
