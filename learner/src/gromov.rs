//! Gromov–Wasserstein couplings with the square loss, for GWIL (Fickinger et al., ICLR 2022):
//! a coupling `T` of the weights `p` and `q` that minimises
//! `Σ_{i,k,j,l} (C1_ik − C2_jl)² T_ij T_kl` between two intra-domain distance matrices,
//! computed as POT 0.9.7 computes it (`ot.gromov`, `loss_fun='square_loss'`), in `f64`.
//!
//! - [`entropic_gromov_wasserstein`]: `ot.gromov.entropic_gromov_wasserstein(..., solver='PGD')`,
//!   projected gradient steps each solved by Sinkhorn (`ot.sinkhorn(..., method='sinkhorn')`
//!   with its defaults: 1000 iterations, stop when the column marginal's error falls below
//!   1e-9, checked every 10th iteration);
//! - [`gromov_wasserstein`]: `ot.gromov.gromov_wasserstein`, conditional gradient (`ot.optim.cg`)
//!   whose linearised problems are solved exactly ([`crate::emd`]) with POT's exact line search
//!   (`solve_gromov_linesearch`) and its stopping rule on the loss change;
//! - [`fused_gromov_wasserstein`]: `ot.gromov.fused_gromov_wasserstein`, the same solver with a
//!   linear feature cost between the two sides (Vayer et al., ICML 2019);
//! - [`gw_loss`]: the loss of a given coupling.
//!
//! Both follow POT's order of operations (`init_matrix`, `tensor_product`, `gwggrad`, the
//! symmetry test, the iteration counters and the every-10th-iteration checks; one exception,
//! the exact solver's gradient updated along each step), so that they agree with POT to
//! round-off; the recorded problems in `tests/data/gw/` (written by
//! `scripts/gw_reference.py`) check that to 1e-6. The products `hC1 · T · hC2ᵀ` that cost
//! O(n²m + nm²) run on rayon's pool ([`crate::dense`]).

use rayon::prelude::*;

use crate::dense::{dot, matmul, Matrix};
use crate::emd::{emd, EmdStatus, POT_EMD_MAX_ITER};
use crate::error::TransportError;

/// POT's `max_iter` of `ot.gromov.gromov_wasserstein` (`1e4`).
pub const POT_EXACT_MAX_ITER: usize = 10_000;
/// POT's `tol_rel` and `tol_abs` of `ot.gromov.gromov_wasserstein`.
pub const POT_EXACT_TOL: f64 = 1e-9;
/// POT's `max_iter` of `ot.gromov.entropic_gromov_wasserstein`.
pub const POT_ENTROPIC_MAX_ITER: usize = 1000;
/// POT's `tol` of `ot.gromov.entropic_gromov_wasserstein`.
pub const POT_ENTROPIC_TOL: f64 = 1e-9;
/// `ot.sinkhorn`'s `numItermax`.
const SINKHORN_MAX_ITER: usize = 1000;
/// `ot.sinkhorn`'s `stopThr`.
const SINKHORN_STOP: f64 = 1e-9;
/// Rows of `K` per task of a Sinkhorn iteration (fixed, so that sums do not depend on the
/// pool's size).
const SINKHORN_ROWS_PER_BLOCK: usize = 64;
/// How far from 1 the weights `p` and `q` may sum.
const MASS_TOL: f64 = 1e-9;
/// `numpy.allclose(C, C.T, atol=1e-10)` (its default `rtol` is 1e-5): POT's symmetry test.
const SYMMETRY_ATOL: f64 = 1e-10;
const SYMMETRY_RTOL: f64 = 1e-5;
/// POT warns when an entropic coupling's mass is further than this from 1.
const ENTROPIC_MASS_WARN: f64 = 1e-5;

/// A Gromov–Wasserstein coupling.
#[derive(Debug, Clone)]
pub struct GwSolution {
    /// The coupling `T`, `n × m`: rows sum to `p`, columns to `q`.
    pub plan: Matrix,
    /// Its GW loss `Σ (C1_ik − C2_jl)² T_ij T_kl`: for the exact solver POT's running value
    /// (`log['gw_dist']`, updated by each line search), for the entropic one `gwloss(T)`.
    pub loss: f64,
    /// Outer iterations: conditional-gradient steps, or entropic projections.
    pub iterations: usize,
}

/// The entropic Gromov–Wasserstein coupling of `(c1, p)` and `(c2, q)` with regularisation
/// `epsilon`: at most `max_iter` projected gradient steps, stopping once the Frobenius change
/// of `T` (checked at steps 0, 10, 20, …) is at most `tol`. POT's defaults are
/// [`POT_ENTROPIC_MAX_ITER`] and [`POT_ENTROPIC_TOL`].
///
/// # Errors
/// [`TransportError`] when `c1` (`n × n`) or `c2` (`m × m`) is not square or has a NaN or
/// infinite entry, when `p` (`n`) or `q` (`m`) has the wrong length, a negative entry or a
/// sum further than 1e-9 from 1, or when `epsilon` is not positive.
pub fn entropic_gromov_wasserstein(
    c1: &Matrix,
    c2: &Matrix,
    p: &[f64],
    q: &[f64],
    epsilon: f64,
    max_iter: usize,
    tol: f64,
) -> Result<GwSolution, TransportError> {
    check(c1, c2, p, q)?;
    if !(epsilon > 0.0 && epsilon.is_finite()) {
        return Err(TransportError::BadEpsilon(epsilon));
    }
    let obj = Objective::new(c1, c2, p, q);
    let mut t = Matrix::outer(p, q);
    let (mut cpt, mut err) = (0, 1.0);
    while err > tol && cpt < max_iter {
        let tens = obj.grad(&t);
        let next = sinkhorn(p, q, &tens, epsilon);
        if cpt % 10 == 0 {
            err = next.zip_sum(&t, |a, b| (a - b) * (a - b)).sqrt();
        }
        t = next;
        cpt += 1;
    }
    let mass: f64 = t.row_sums().iter().sum();
    if (mass - 1.0).abs() > ENTROPIC_MASS_WARN {
        tracing::warn!(
            "entropic Gromov-Wasserstein: the coupling's mass is {mass}, not 1 (raise epsilon)"
        );
    }
    Ok(GwSolution {
        loss: obj.terms.loss(&t),
        plan: t,
        iterations: cpt,
    })
}

/// The exact (conditional-gradient) Gromov–Wasserstein coupling of `(c1, p)` and `(c2, q)`,
/// from `p qᵀ`: at most `max_iter` steps, stopping once the loss changes by less than
/// `tol_rel` relative to it or less than `tol_abs`. POT's defaults are [`POT_EXACT_MAX_ITER`]
/// and [`POT_EXACT_TOL`] for both tolerances. Each step's EMD is capped at POT's 100,000
/// pivots; a step that reaches the cap goes on with its plan, as in POT (with a warning).
/// For symmetric `c1` and `c2` the gradient is updated along each step instead of recomputed
/// (one product `hC1 ΔG hC2ᵀ` a step instead of two), which changes only round-off.
///
/// # Errors
/// [`TransportError`] for the shapes and weights, as [`entropic_gromov_wasserstein`]; also if
/// an EMD step ends infeasible or unbounded (round-off only).
pub fn gromov_wasserstein(
    c1: &Matrix,
    c2: &Matrix,
    p: &[f64],
    q: &[f64],
    max_iter: usize,
    tol_rel: f64,
    tol_abs: f64,
) -> Result<GwSolution, TransportError> {
    check(c1, c2, p, q)?;
    conditional_gradient(c1, c2, p, q, None, 1.0, max_iter, tol_rel, tol_abs)
}

/// The fused Gromov–Wasserstein coupling (Vayer et al., ICML 2019) of `(c1, p)` and `(c2, q)`
/// with the feature cost `m` (`n × m`) and trade-off `alpha` ∈ [0, 1]: the plan that minimises
/// `(1 − α)·⟨M, T⟩ + α·GW(T)`, as `ot.gromov.fused_gromov_wasserstein` (square loss, exact line
/// search) computes it; the loss is POT's `log['fgw_dist']`. Defaults and the gradient update
/// as [`gromov_wasserstein`].
///
/// # Errors
/// As [`gromov_wasserstein`]; also when `m` is not `n × m` or has a non-finite entry, or
/// `alpha` lies outside [0, 1].
#[allow(clippy::too_many_arguments)]
pub fn fused_gromov_wasserstein(
    m: &Matrix,
    c1: &Matrix,
    c2: &Matrix,
    p: &[f64],
    q: &[f64],
    alpha: f64,
    max_iter: usize,
    tol_rel: f64,
    tol_abs: f64,
) -> Result<GwSolution, TransportError> {
    check(c1, c2, p, q)?;
    if m.rows() != p.len() || m.cols() != q.len() {
        return Err(TransportError::PlanShape {
            rows: m.rows(),
            cols: m.cols(),
            expected_rows: p.len(),
            expected_cols: q.len(),
        });
    }
    if m.as_slice().iter().any(|x| !x.is_finite()) {
        return Err(TransportError::NonFinite("M"));
    }
    if !(0.0..=1.0).contains(&alpha) {
        return Err(TransportError::BadAlpha(alpha));
    }
    // POT passes `(1 − α) M` as the linear cost and `α` as the weight of the GW term.
    let lin = m.map(|x| (1.0 - alpha) * x);
    conditional_gradient(c1, c2, p, q, Some(&lin), alpha, max_iter, tol_rel, tol_abs)
}

/// `ot.optim.cg` on `⟨M, G⟩ + reg · GW(G)` with `solve_gromov_linesearch` (POT's
/// `gromov_wasserstein` is `M = 0`, `reg = 1`; `fused_gromov_wasserstein` is `(1 − α) M`, `α`).
#[allow(clippy::too_many_arguments)]
fn conditional_gradient(
    c1: &Matrix,
    c2: &Matrix,
    p: &[f64],
    q: &[f64],
    lin: Option<&Matrix>,
    reg: f64,
    max_iter: usize,
    tol_rel: f64,
    tol_abs: f64,
) -> Result<GwSolution, TransportError> {
    let obj = Objective::new(c1, c2, p, q);
    let terms = &obj.terms;
    let mut g = Matrix::outer(p, q);
    let lin_dot = |x: &Matrix| lin.map_or(0.0, |m| m.zip_sum(x, |a, b| a * b));
    let mut cost_g = lin_dot(&g) + reg * terms.loss(&g);
    let mut df = obj.grad(&g);
    let mut it = 0;
    loop {
        it += 1;
        let old_cost = cost_g;
        // The linearised problem, `Mi = M + reg · df(G)`.
        let mi = match lin {
            Some(m) => m.zip_map(&df, |a, d| a + reg * d),
            None => df.map(|d| 0.0 + reg * d),
        };
        let gc = emd(p, q, &mi, POT_EMD_MAX_ITER)?;
        if gc.status == EmdStatus::MaxIterReached {
            tracing::warn!("Gromov-Wasserstein step {it}: EMD reached {POT_EMD_MAX_ITER} pivots before optimality");
        }
        let delta = gc.plan.zip_map(&g, |a, b| a - b);
        // solve_gromov_linesearch(G, deltaG, cost_G, hC1, hC2, M, reg).
        let dot = matmul(&matmul(&terms.h1, &delta, false), &terms.h2, true);
        let a = -reg * dot.zip_sum(&delta, |x, y| x * y);
        let b = if obj.symmetric {
            lin_dot(&delta) - 2.0 * reg * dot.zip_sum(&g, |x, y| x * y)
        } else {
            let dot_g = matmul(&matmul(&terms.h1, &g, false), &terms.h2, true);
            lin_dot(&delta)
                - reg * (dot.zip_sum(&g, |x, y| x * y) + dot_g.zip_sum(&delta, |x, y| x * y))
        };
        let alpha = solve_1d_linesearch_quad(a, b);
        cost_g = cost_g + a * (alpha * alpha) + b * alpha;
        g = g.zip_map(&delta, |x, d| x + alpha * d);
        // df(G + α ΔG) = df(G) − 2α hC1 ΔG hC2ᵀ: POT recomputes it from G; updating it saves
        // two of the four big products a step (same value up to round-off). The asymmetric
        // gradient also has the transposes' terms, so it is recomputed, as in POT.
        df = if obj.symmetric {
            df.zip_map(&dot, |m, d| m - 2.0 * alpha * d)
        } else {
            obj.grad(&g)
        };
        let abs_delta = (cost_g - old_cost).abs();
        let rel_delta = if cost_g != 0.0 {
            abs_delta / cost_g.abs()
        } else {
            f64::NAN
        };
        if it >= max_iter || rel_delta < tol_rel || abs_delta < tol_abs {
            break;
        }
    }
    Ok(GwSolution {
        plan: g,
        loss: cost_g,
        iterations: it,
    })
}

/// The GW loss `Σ (C1_ik − C2_jl)² T_ij T_kl` of the coupling `t` (POT's `gwloss` after
/// `init_matrix`).
///
/// # Errors
/// [`TransportError`] for the shapes and weights, as [`entropic_gromov_wasserstein`], or if
/// `t` is not `n × m`.
pub fn gw_loss(
    c1: &Matrix,
    c2: &Matrix,
    p: &[f64],
    q: &[f64],
    t: &Matrix,
) -> Result<f64, TransportError> {
    check_plan(c1, c2, p, q, t)?;
    Ok(Terms::new(c1, c2, p, q).loss(t))
}

/// [`check`], and that `t` is `n × m`.
fn check_plan(
    c1: &Matrix,
    c2: &Matrix,
    p: &[f64],
    q: &[f64],
    t: &Matrix,
) -> Result<(), TransportError> {
    check(c1, c2, p, q)?;
    if t.rows() != p.len() || t.cols() != q.len() {
        return Err(TransportError::PlanShape {
            rows: t.rows(),
            cols: t.cols(),
            expected_rows: p.len(),
            expected_cols: q.len(),
        });
    }
    Ok(())
}

/// The GW loss of the coupling `t` split by the columns of `t`: entry `j` is
/// `Σ_i (tens ⊙ T)_ij` with `tens = constC − hC1 · T · hC2ᵀ` (POT's `tensor_product` after
/// `init_matrix`), so the entries sum to [`gw_loss`]. GWIL's reward of step `j` of the second
/// trajectory is minus entry `j` (the reference's `-(tens * T).sum(axis=0)`).
///
/// # Errors
/// As [`gw_loss`].
pub fn gw_column_losses(
    c1: &Matrix,
    c2: &Matrix,
    p: &[f64],
    q: &[f64],
    t: &Matrix,
) -> Result<Vec<f64>, TransportError> {
    check_plan(c1, c2, p, q, t)?;
    let tens = Terms::new(c1, c2, p, q).tensor(t);
    let mut out = vec![0.0; t.cols()];
    for i in 0..t.rows() {
        for (o, (a, b)) in out.iter_mut().zip(tens.row(i).iter().zip(t.row(i))) {
            *o += a * b;
        }
    }
    Ok(out)
}

/// POT's `init_matrix` for the square loss: `constC = (C1² p) 1ᵀ + 1 (q C2²ᵀ)`, `hC1 = C1`,
/// `hC2 = 2 C2`, so that `constC − hC1 T hC2ᵀ` is the loss's tensor product with `T`.
struct Terms {
    const_c: Matrix,
    h1: Matrix,
    h2: Matrix,
}

impl Terms {
    fn new(c1: &Matrix, c2: &Matrix, p: &[f64], q: &[f64]) -> Self {
        let (f1, f2) = (c1.map(|x| x * x), c2.map(|x| x * x));
        let (mut v1, mut v2) = (vec![0.0; p.len()], vec![0.0; q.len()]);
        f1.matvec_into(p, &mut v1);
        f2.matvec_into(q, &mut v2);
        Self {
            const_c: Matrix::from_fn(p.len(), q.len(), |i, j| v1[i] * 1.0 + 1.0 * v2[j]),
            h1: c1.clone(),
            h2: c2.map(|x| 2.0 * x),
        }
    }

    /// `tensor_product`: `constC − hC1 · T · hC2ᵀ`.
    fn tensor(&self, t: &Matrix) -> Matrix {
        let a = matmul(&matmul(&self.h1, t, false), &self.h2, true);
        self.const_c.zip_map(&a, |c, a| c + -a)
    }

    /// `gwloss`: `Σ tens ⊙ T`.
    fn loss(&self, t: &Matrix) -> f64 {
        self.tensor(t).zip_sum(t, |x, y| x * y)
    }
}

/// The loss's terms, and for asymmetric `C1` or `C2` those of their transposes (POT then
/// averages the two gradients).
struct Objective {
    terms: Terms,
    transposed: Option<Terms>,
    symmetric: bool,
}

impl Objective {
    fn new(c1: &Matrix, c2: &Matrix, p: &[f64], q: &[f64]) -> Self {
        let symmetric = allclose_transpose(c1) && allclose_transpose(c2);
        Self {
            terms: Terms::new(c1, c2, p, q),
            transposed: (!symmetric).then(|| Terms::new(&c1.transpose(), &c2.transpose(), p, q)),
            symmetric,
        }
    }

    /// `gwggrad` (`2 · tens`), or `0.5 · (gwggrad + gwggrad of the transposes)`.
    fn grad(&self, t: &Matrix) -> Matrix {
        let g = self.terms.tensor(t).map(|x| 2.0 * x);
        match &self.transposed {
            None => g,
            Some(tt) => {
                let gt = tt.tensor(t).map(|x| 2.0 * x);
                g.zip_map(&gt, |a, b| 0.5 * (a + b))
            }
        }
    }
}

/// `numpy.allclose(C, C.T, atol=1e-10)`: `|C_ij − C_ji| ≤ atol + rtol · |C_ji|` everywhere.
fn allclose_transpose(c: &Matrix) -> bool {
    let n = c.rows();
    (0..n).all(|i| {
        (0..n).all(|j| {
            let (x, y) = (c.get(i, j), c.get(j, i));
            (x - y).abs() <= SYMMETRY_ATOL + SYMMETRY_RTOL * y.abs()
        })
    })
}

/// `ot.optim.solve_1d_linesearch_quad`: the minimiser over `[0, 1]` of `a x² + b x`.
fn solve_1d_linesearch_quad(a: f64, b: f64) -> f64 {
    if a > 0.0 {
        // Python's min(1.0, max(0.0, x)), NaN included.
        let x = -b / (2.0 * a);
        let x = if x > 0.0 { x } else { 0.0 };
        if x < 1.0 {
            x
        } else {
            1.0
        }
    } else if a + b < 0.0 {
        1.0
    } else {
        0.0
    }
}

/// `ot.bregman.sinkhorn_knopp(a, b, M, reg)` with its defaults: the entropic plan
/// `diag(u) K diag(v)`, `K = exp(−M / reg)`.
///
/// POT's iteration, `v = b / Kᵀu`, `u = 1 / (Kp v)` with `Kp = diag(1/a) K`, reads two
/// matrices per iteration; here one pass over the rows of `K` computes both `u_i = 1 / ((1/a_i)
/// K_i·v)` and, from the same row, its share `u_i K_i` of the next `Kᵀu` (also the column
/// marginal POT's every-10th-iteration check computes). The values are POT's up to round-off.
fn sinkhorn(a: &[f64], b: &[f64], m: &Matrix, reg: f64) -> Matrix {
    let (n, nb) = (a.len(), b.len());
    let mut u = vec![1.0 / n as f64; n];
    let mut v = vec![1.0 / nb as f64; nb];
    let k = m.map(|x| (x / -reg).exp());
    let a_inv: Vec<f64> = a.iter().map(|x| 1.0 / x).collect();
    let mut ktu = vec![0.0; nb];
    k.vecmat_into(&u, &mut ktu);
    let blocks = n.div_ceil(SINKHORN_ROWS_PER_BLOCK);
    let mut partial = vec![0.0; blocks * nb];
    let mut ktu_next = vec![0.0; nb];
    let mut converged = false;
    for ii in 0..SINKHORN_MAX_ITER {
        let (u_prev, v_prev) = (u.clone(), v.clone());
        v.iter_mut()
            .zip(b.iter().zip(&ktu))
            .for_each(|(v, (b, k))| *v = b / k);
        // The fused pass: u from K v, then Kᵀu by blocks of rows, added in block order (the
        // same sums on any pool size).
        u.par_chunks_mut(SINKHORN_ROWS_PER_BLOCK)
            .zip(partial.par_chunks_mut(nb))
            .enumerate()
            .for_each(|(blk, (ub, part))| {
                part.fill(0.0);
                for (r, ui) in ub.iter_mut().enumerate() {
                    let i = blk * SINKHORN_ROWS_PER_BLOCK + r;
                    let row = k.row(i);
                    *ui = 1.0 / (a_inv[i] * dot(row, &v));
                    let w = *ui;
                    part.iter_mut().zip(row).for_each(|(p, &x)| *p += w * x);
                }
            });
        ktu_next.fill(0.0);
        for part in partial.chunks_exact(nb) {
            ktu_next.iter_mut().zip(part).for_each(|(s, p)| *s += p);
        }
        if ktu.contains(&0.0) || u.iter().chain(&v).any(|x| !x.is_finite()) {
            // Machine precision reached: POT goes back to the previous scaling and stops.
            tracing::warn!("sinkhorn: numerical errors at iteration {ii}");
            u = u_prev;
            v = v_prev;
            converged = true;
            break;
        }
        std::mem::swap(&mut ktu, &mut ktu_next);
        if ii % 10 == 0 {
            // The column marginal of diag(u) K diag(v): (Kᵀu) ⊙ v.
            let err: f64 = ktu
                .iter()
                .zip(&v)
                .zip(b)
                .map(|((k, v), b)| (k * v - b) * (k * v - b))
                .sum::<f64>()
                .sqrt();
            if err < SINKHORN_STOP {
                converged = true;
                break;
            }
        }
    }
    if !converged {
        tracing::debug!("sinkhorn did not converge in {SINKHORN_MAX_ITER} iterations");
    }
    Matrix::from_fn(n, nb, |i, j| u[i] * k.get(i, j) * v[j])
}

/// Shapes, finiteness and weights of a GW problem.
fn check(c1: &Matrix, c2: &Matrix, p: &[f64], q: &[f64]) -> Result<(), TransportError> {
    for (which, c) in [("C1", c1), ("C2", c2)] {
        if c.rows() == 0 {
            return Err(TransportError::Empty(which));
        }
        if c.rows() != c.cols() {
            return Err(TransportError::NotSquare {
                which,
                rows: c.rows(),
                cols: c.cols(),
            });
        }
        if c.as_slice().iter().any(|x| !x.is_finite()) {
            return Err(TransportError::NonFinite(which));
        }
    }
    for (which, w, n) in [("p", p, c1.rows()), ("q", q, c2.rows())] {
        if w.len() != n {
            return Err(TransportError::WeightLength {
                which,
                expected: n,
                got: w.len(),
            });
        }
        if w.iter().any(|x| !x.is_finite()) {
            return Err(TransportError::NonFinite(which));
        }
        if let Some((index, &value)) = w.iter().enumerate().find(|(_, &x)| x < 0.0) {
            return Err(TransportError::NegativeWeight {
                which,
                index,
                value,
            });
        }
        let sum: f64 = w.iter().sum();
        if (sum - 1.0).abs() > MASS_TOL {
            return Err(TransportError::NotNormalised {
                which,
                sum,
                tol: MASS_TOL,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::seq::SliceRandom;
    use rand::{Rng, SeedableRng};
    use serde::Deserialize;

    #[derive(Deserialize)]
    struct Exact {
        plan: Vec<f64>,
        loss: f64,
        iterations: usize,
        /// GWIL's rewards of the second trajectory's points under POT's plan.
        gwil_rewards: Vec<f64>,
    }

    #[derive(Deserialize)]
    struct Entropic {
        epsilon: f64,
        max_iter: usize,
        tol: f64,
        plan: Vec<f64>,
        loss: f64,
        /// POT's warnings ("Sinkhorn did not converge" where a projection ran out of steps).
        warnings: Vec<String>,
    }

    #[derive(Deserialize)]
    struct Fused {
        alpha: f64,
        plan: Vec<f64>,
        loss: f64,
        iterations: usize,
    }

    /// One problem recorded by `scripts/gw_reference.py`, with POT's couplings.
    #[derive(Deserialize)]
    struct Recorded {
        name: String,
        n: usize,
        m: usize,
        c1: Vec<f64>,
        c2: Vec<f64>,
        p: Vec<f64>,
        q: Vec<f64>,
        exact: Exact,
        entropic: Vec<Entropic>,
        /// The feature cost of the fused problems, `n × m`.
        features: Vec<f64>,
        fused: Vec<Fused>,
    }

    #[derive(Deserialize)]
    struct File {
        problems: Vec<Recorded>,
    }

    fn recorded() -> Vec<(Recorded, Matrix, Matrix)> {
        let f: File = serde_json::from_str(include_str!("../tests/data/gw/gw.json"))
            .expect("tests/data/gw/gw.json parses");
        f.problems
            .into_iter()
            .map(|r| {
                let c1 = Matrix::from_vec(r.n, r.n, r.c1.clone()).unwrap();
                let c2 = Matrix::from_vec(r.m, r.m, r.c2.clone()).unwrap();
                (r, c1, c2)
            })
            .collect()
    }

    fn max_deviation(a: &Matrix, b: &[f64]) -> f64 {
        assert_eq!(a.as_slice().len(), b.len());
        a.as_slice()
            .iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    }

    fn column(v: Vec<f64>) -> Matrix {
        Matrix::from_vec(v.len(), 1, v).unwrap()
    }

    fn assert_marginals(t: &Matrix, p: &[f64], q: &[f64], tol: f64, what: &str) {
        for (s, w) in t.row_sums().iter().zip(p) {
            assert!((s - w).abs() < tol, "{what}: row sum {s} vs {w}");
        }
        for (s, w) in t.col_sums().iter().zip(q) {
            assert!((s - w).abs() < tol, "{what}: column sum {s} vs {w}");
        }
        assert!(
            t.as_slice().iter().all(|&x| x >= 0.0),
            "{what}: negative entry"
        );
    }

    #[test]
    fn fused_solver_agrees_with_pot_on_the_recorded_problems() {
        let mut worst = 0.0f64;
        for (r, c1, c2) in &recorded() {
            let m = Matrix::from_vec(r.n, r.m, r.features.clone()).unwrap();
            assert_eq!(r.fused.len(), 3);
            for f in &r.fused {
                let s = fused_gromov_wasserstein(
                    &m,
                    c1,
                    c2,
                    &r.p,
                    &r.q,
                    f.alpha,
                    POT_EXACT_MAX_ITER,
                    POT_EXACT_TOL,
                    POT_EXACT_TOL,
                )
                .unwrap();
                let dev = max_deviation(&s.plan, &f.plan);
                let dl = (s.loss - f.loss).abs();
                assert!(
                    dev < 1e-6 && dl < 1e-6,
                    "{} alpha {}: plan off by {dev}, loss by {dl}",
                    r.name,
                    f.alpha
                );
                assert_eq!(s.iterations, f.iterations, "{} alpha {}", r.name, f.alpha);
                assert_marginals(&s.plan, &r.p, &r.q, 1e-12, &r.name);
                worst = worst.max(dev).max(dl);
            }
        }
        eprintln!("fused GW: worst deviation from POT {worst:e}");
        // α = 1 is plain GW; α outside [0, 1] and a misshapen feature cost are refused.
        let (r, c1, c2) = &recorded()[0];
        let m = Matrix::zeros(r.n, r.m);
        let s = fused_gromov_wasserstein(&m, c1, c2, &r.p, &r.q, 1.0, 10_000, 1e-9, 1e-9).unwrap();
        let plain = gromov_wasserstein(c1, c2, &r.p, &r.q, 10_000, 1e-9, 1e-9).unwrap();
        assert!(max_deviation(&s.plan, plain.plan.as_slice()) < 1e-15);
        assert!(fused_gromov_wasserstein(&m, c1, c2, &r.p, &r.q, 1.5, 10, 1e-9, 1e-9).is_err());
        let bad = Matrix::zeros(r.n + 1, r.m);
        assert!(fused_gromov_wasserstein(&bad, c1, c2, &r.p, &r.q, 0.5, 10, 1e-9, 1e-9).is_err());
    }

    /// GWIL's per-step rewards, from POT's own plans: as the reference code computes them.
    #[test]
    fn column_losses_are_gwils_rewards_as_the_reference_computes_them() {
        for (r, c1, c2) in &recorded() {
            let t = Matrix::from_vec(r.n, r.m, r.exact.plan.clone()).unwrap();
            let cols = gw_column_losses(c1, c2, &r.p, &r.q, &t).unwrap();
            assert_eq!(cols.len(), r.m);
            for (j, (c, want)) in cols.iter().zip(&r.exact.gwil_rewards).enumerate() {
                assert!(
                    (-c - want).abs() < 1e-12,
                    "{} step {j}: {} vs {want}",
                    r.name,
                    -c
                );
            }
            let total: f64 = cols.iter().sum();
            let loss = gw_loss(c1, c2, &r.p, &r.q, &t).unwrap();
            assert!(
                (total - loss).abs() < 1e-12,
                "{}: {total} vs {loss}",
                r.name
            );
        }
    }

    #[test]
    fn exact_solver_agrees_with_pot_on_the_recorded_problems() {
        let problems = recorded();
        assert!(problems.len() >= 7);
        let mut worst = 0.0f64;
        for (r, c1, c2) in &problems {
            let s = gromov_wasserstein(
                c1,
                c2,
                &r.p,
                &r.q,
                POT_EXACT_MAX_ITER,
                POT_EXACT_TOL,
                POT_EXACT_TOL,
            )
            .unwrap();
            let dev = max_deviation(&s.plan, &r.exact.plan);
            let dl = (s.loss - r.exact.loss).abs();
            assert!(
                dev < 1e-6 && dl < 1e-6,
                "{}: plan off by {dev}, loss by {dl}",
                r.name
            );
            assert_eq!(s.iterations, r.exact.iterations, "{}", r.name);
            assert_marginals(&s.plan, &r.p, &r.q, 1e-12, &r.name);
            // The running loss is the loss of the coupling.
            let direct = gw_loss(c1, c2, &r.p, &r.q, &s.plan).unwrap();
            assert!(
                (direct - s.loss).abs() < 1e-12,
                "{}: {direct} vs {}",
                r.name,
                s.loss
            );
            worst = worst.max(dev).max(dl);
        }
        println!("exact: max deviation from POT {worst:e}");
    }

    #[test]
    fn entropic_solver_agrees_with_pot_on_the_recorded_problems() {
        let problems = recorded();
        let mut worst = 0.0f64;
        let mut count = 0;
        for (r, c1, c2) in &problems {
            for e in &r.entropic {
                let s =
                    entropic_gromov_wasserstein(c1, c2, &r.p, &r.q, e.epsilon, e.max_iter, e.tol)
                        .unwrap();
                let dev = max_deviation(&s.plan, &e.plan);
                let dl = (s.loss - e.loss).abs();
                let what = format!("{} epsilon {}", r.name, e.epsilon);
                assert!(
                    dev < 1e-6 && dl < 1e-6,
                    "{what}: plan off by {dev}, loss by {dl}"
                );
                // Sinkhorn's last step fits the rows; the columns to its stopping rule (1e-9 in
                // norm) where every projection converged, less where one ran out of steps (as
                // in POT's plan: it is the same plan).
                let rows = max_deviation(&column(s.plan.row_sums()), &r.p);
                let cols = max_deviation(&column(s.plan.col_sums()), &r.q);
                let col_tol = if e.warnings.is_empty() { 1e-9 } else { 1e-3 };
                println!(
                    "{what}: plan {dev:.1e}, loss {dl:.1e}, row sums {rows:.1e}, column sums \
                     {cols:.1e}, {} iterations",
                    s.iterations
                );
                assert!(
                    rows < 1e-12 && cols < col_tol,
                    "{what}: marginals off by {rows}, {cols}"
                );
                assert!(s.plan.as_slice().iter().all(|&x| x >= 0.0), "{what}");
                worst = worst.max(dev).max(dl);
                count += 1;
            }
        }
        assert_eq!(count, 3 * problems.len());
        println!("entropic: max deviation from POT {worst:e}");
    }

    /// A point cloud's distance matrix, scaled to a maximum of 1.
    fn distances(x: &[[f64; 2]]) -> Matrix {
        let d = Matrix::from_fn(x.len(), x.len(), |i, j| {
            ((x[i][0] - x[j][0]).powi(2) + (x[i][1] - x[j][1]).powi(2)).sqrt()
        });
        let max = d.as_slice().iter().fold(0.0, |m: f64, &v| m.max(v));
        d.map(|v| v / max)
    }

    #[test]
    fn an_isometric_copy_has_zero_exact_loss() {
        // Random clouds against a rotated, reflected, translated and permuted copy: the exact
        // solver finds the permutation, whatever the weights (permuted with the points).
        let mut rng = rand::rngs::StdRng::seed_from_u64(17);
        for trial in 0..24 {
            let n = rng.gen_range(3..=20);
            let x: Vec<[f64; 2]> = (0..n)
                .map(|_| [rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)])
                .collect();
            let (th, flip) = (rng.gen_range(0.0..std::f64::consts::TAU), rng.gen_bool(0.5));
            let (s, c) = th.sin_cos();
            let mut perm: Vec<usize> = (0..n).collect();
            perm.shuffle(&mut rng);
            // y[k] is the image of x[perm[k]].
            let y: Vec<[f64; 2]> = perm
                .iter()
                .map(|&i| {
                    let [a, b] = x[i];
                    let b = if flip { -b } else { b };
                    [c * a - s * b + 3.0, s * a + c * b - 1.0]
                })
                .collect();
            let p: Vec<f64> = if trial % 2 == 0 {
                vec![1.0 / n as f64; n]
            } else {
                let w: Vec<f64> = (0..n).map(|_| rng.gen_range(0.5..1.5)).collect();
                let t: f64 = w.iter().sum();
                w.iter().map(|v| v / t).collect()
            };
            let q: Vec<f64> = perm.iter().map(|&i| p[i]).collect();
            let (c1, c2) = (distances(&x), distances(&y));
            let sol = gromov_wasserstein(
                &c1,
                &c2,
                &p,
                &q,
                POT_EXACT_MAX_ITER,
                POT_EXACT_TOL,
                POT_EXACT_TOL,
            )
            .unwrap();
            assert!(
                sol.loss.abs() < 1e-10,
                "trial {trial} (n = {n}): loss {}",
                sol.loss
            );
            for (k, &i) in perm.iter().enumerate() {
                assert!(
                    (sol.plan.get(i, k) - p[i]).abs() < 1e-9,
                    "trial {trial}: point {i} not sent to {k}"
                );
            }
            assert_marginals(&sol.plan, &p, &q, 1e-12, "isometry");
        }
    }

    #[test]
    fn a_different_shape_has_positive_loss() {
        // The control for the test above: a cloud against an unrelated one.
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let mut cloud = |n: usize| -> Vec<[f64; 2]> {
            (0..n)
                .map(|_| [rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)])
                .collect()
        };
        let (c1, c2) = (distances(&cloud(9)), distances(&cloud(9)));
        let w = vec![1.0 / 9.0; 9];
        let sol = gromov_wasserstein(
            &c1,
            &c2,
            &w,
            &w,
            POT_EXACT_MAX_ITER,
            POT_EXACT_TOL,
            POT_EXACT_TOL,
        )
        .unwrap();
        assert!(sol.loss > 1e-3, "loss {}", sol.loss);
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        let c1 = Matrix::zeros(3, 3);
        let c2 = Matrix::zeros(2, 2);
        let (p, q) = (vec![0.2, 0.3, 0.5], vec![0.5, 0.5]);
        let exact = |c1: &Matrix, c2: &Matrix, p: &[f64], q: &[f64]| {
            gromov_wasserstein(c1, c2, p, q, 10, 1e-9, 1e-9).map(|_| ())
        };
        let entropic = |c1: &Matrix, c2: &Matrix, p: &[f64], q: &[f64], eps: f64| {
            entropic_gromov_wasserstein(c1, c2, p, q, eps, 10, 1e-9).map(|_| ())
        };
        assert!(matches!(
            exact(&Matrix::zeros(3, 2), &c2, &p, &q),
            Err(TransportError::NotSquare {
                which: "C1",
                rows: 3,
                cols: 2
            })
        ));
        assert!(matches!(
            entropic(&c1, &Matrix::zeros(2, 3), &p, &q, 0.1),
            Err(TransportError::NotSquare { which: "C2", .. })
        ));
        assert!(matches!(
            exact(&Matrix::zeros(0, 0), &c2, &[], &q),
            Err(TransportError::Empty("C1"))
        ));
        assert!(matches!(
            exact(&c1, &c2, &p[..2], &q),
            Err(TransportError::WeightLength {
                which: "p",
                expected: 3,
                got: 2
            })
        ));
        assert!(matches!(
            entropic(&c1, &c2, &p, &[0.5, 0.5, 0.0], 0.1),
            Err(TransportError::WeightLength {
                which: "q",
                expected: 2,
                got: 3
            })
        ));
        assert!(matches!(
            exact(&c1, &c2, &[0.7, -0.2, 0.5], &q),
            Err(TransportError::NegativeWeight {
                which: "p",
                index: 1,
                ..
            })
        ));
        assert!(matches!(
            entropic(&c1, &c2, &p, &[0.5, 0.5 + 1e-8], 0.1),
            Err(TransportError::NotNormalised { which: "q", .. })
        ));
        // Within 1e-9 of 1 is accepted.
        assert!(exact(&c1, &c2, &p, &[0.5, 0.5 + 1e-10]).is_ok());
        assert!(matches!(
            exact(&c1, &c2, &[f64::NAN, 0.5, 0.5], &q),
            Err(TransportError::NonFinite("p"))
        ));
        let mut bad = Matrix::zeros(2, 2);
        bad.as_mut_slice()[1] = f64::NAN;
        assert!(matches!(
            exact(&c1, &bad, &p, &q),
            Err(TransportError::NonFinite("C2"))
        ));
        for eps in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                entropic(&c1, &c2, &p, &q, eps),
                Err(TransportError::BadEpsilon(_))
            ));
        }
        let t = Matrix::zeros(2, 3);
        assert!(matches!(
            gw_loss(&c1, &c2, &p, &q, &t),
            Err(TransportError::PlanShape {
                rows: 2,
                cols: 3,
                expected_rows: 3,
                expected_cols: 2
            })
        ));
    }

    #[test]
    fn the_line_search_is_pots() {
        assert_eq!(solve_1d_linesearch_quad(1.0, -1.0), 0.5);
        assert_eq!(solve_1d_linesearch_quad(1.0, -4.0), 1.0);
        assert_eq!(solve_1d_linesearch_quad(1.0, 1.0), 0.0);
        assert_eq!(solve_1d_linesearch_quad(-1.0, 0.5), 1.0);
        assert_eq!(solve_1d_linesearch_quad(-1.0, 2.0), 0.0);
        assert_eq!(solve_1d_linesearch_quad(1.0, f64::NAN), 0.0);
    }
}
