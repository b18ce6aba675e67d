//! Run-time-width multilayer perceptrons on top of dfdx, with exact reverse- and
//! forward-mode derivatives, Adam, and a few flat-vector helpers.
//!
//! This is the only module of the project that names dfdx types; everything it
//! exposes speaks `&[f32]` / `Vec<f32>` (row-major, batch-major), so the rest of
//! the code base never depends on dfdx directly.
//!
//! # Why run-time widths
//! dfdx 0.13's `nn` layers (`Linear<I, O>` and friends) are sized at compile time,
//! but our layer widths come from configuration files. Its tensors, however, accept
//! `usize` dimensions, so an [`Mlp`] keeps each weight as `(usize, usize)` tensors on
//! [`dfdx::tensor::Cpu`], and every matrix product goes through dfdx's matmul (its
//! `gemm` kernels).
//!
//! # Derivatives
//! dfdx has no forward mode and no second-order gradients, and its tape costs more
//! than the products themselves at our sizes (a fresh buffer and a closure per
//! element-wise op), so both modes are written out here, with dfdx doing the products:
//! * [`Mlp::vjp`] (reverse mode): the forward pass keeps each layer's output `h_k`;
//!   going back, `dW_k = gᵀ h_k`, `db_k = Σ_rows g`, `g ← (g W_k) ⊙ act'(h_k)`.
//!   [`Mlp::param_grad`] skips the last product (`dL/dx`), and
//!   [`Mlp::param_grad_with`] takes the output gradient as a function of the output,
//!   so a regression step needs one forward pass, not two.
//! * [`Mlp::jvp`] (forward mode): for each layer `z = h Wᵀ + b`,
//!   `dz = h dWᵀ + dh Wᵀ + db`, `h' = act(z)`, `dh' = act'(z) ⊙ dz`.
//!
//! * [`Mlp::linearize`] keeps one forward pass so that many products at the same inputs
//!   and weights ([`Linearization::jvp`], [`Linearization::param_grad`]) skip it, with the
//!   same arithmetic as the one-shot calls (TRPO's Fisher-vector products).
//!
//! Both take the activation's derivative from its output (tanh: `1 − h²`; relu:
//! `[h > 0]`, 0 at the kink), so they are exact adjoints of each other to f32
//! precision, and together give exact Fisher-vector products `Jᵀ M J t` for TRPO
//! without finite differences.
//!
//! # Flat parameter order
//! [`Mlp::params`], [`Mlp::set_params`], `grad_params` of [`Mlp::vjp`] and the
//! tangent of [`Mlp::jvp`] all share one layout, layer by layer:
//! `W0, b0, W1, b1, …`, where each `Wi` is row-major `[out, in]` (the
//! `torch.nn.Linear` convention, so `W[o][i]` is at `o * in + i`) and `bi` has
//! `out` entries.
//!
//! # Chunks and threads
//! Every call cuts its batch into chunks ([`chunk_rows`]: 64 rows, or about a sixteenth of
//! a batch of more than 1,024 rows, at most 512) and runs them on rayon's pool — in
//! parallel when the pool has more than one thread — then joins the results in row order
//! (outputs concatenated, parameter gradients summed chunk by chunk). The chunks depend on
//! the batch's size alone, so the result is bit-identical whatever the thread count (a unit
//! test checks it). Every buffer is chunk-sized, at most 128 KiB for a 64-wide layer, so
//! `malloc` serves it from its free lists (no `mmap` and page faults on first touch, as
//! whole-batch buffers of 2,048 rows had). Larger chunks of large batches cost fewer calls
//! and give each weight-gradient product (`gᵀ·h`, summed over the chunk's rows) a longer
//! inner dimension: a Door TRPO update (8,000 rows) took ≈ 20 % less time in 512-row chunks
//! than in 64-row ones (BENCHMARKS.md).
//!
//! dfdx's matmul asks rayon for `rayon::current_num_threads()` and hands that to
//! `gemm`, which would also split large products over the *global* pool; the first
//! matmul initialises that pool with one thread per core if nobody did before. Call
//! [`size_rayon_pool`] once at process start to choose the size instead: actors use 1 (so
//! many actors do not oversubscribe the machine), the learner `[run] learner_threads`
//! (default: one per core; the actors wait for its update, so the cores are free).
//! Inside a custom rayon pool, that pool's size is used.
//!
//! Each [`Mlp`] owns its own dfdx device; cloning an `Mlp` gives the clone a fresh
//! device and a private copy of the weights. An `Mlp` is `Send + Sync`.
//!
//! # Performance notes (dfdx 0.13 on the CPU)
//! * Each weight is stored twice, as `Wᵀ` (`[in, out]`) for the forward products
//!   and as `W` (`[out, in]`) for the backward ones, so both are plain row-major
//!   products; a strided view is ~2.5× slower at batch 1, where gemm takes its gemv
//!   path.
//! * The bias add and the activation are one host loop over the product's output.
//!   Hidden `tanh` is a rational approximation (Eigen's `float` fit, within 4e-7 of
//!   `tanh`) that vectorises; libm's `tanhf` costs ~16 ns an element here. On x86-64
//!   the loop runs in a copy compiled for AVX2 and FMA when the CPU has them.
//! * Against the earlier tape-based version on this machine: a 2,048-row TRPO update
//!   (conjugate gradient with Fisher-vector products plus the value fit) went from
//!   0.28 s to 0.09 s on one thread; see BENCHMARKS.md for the figures.
use dfdx::shapes::{Axes2, HasShape};
use dfdx::tensor::{Cpu, NoneTape, Tensor, TensorFromVec, ZerosTensor};
use dfdx::tensor_ops::{PermuteTo, TryMatMul};
use rand::Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;

/// A matrix on dfdx's CPU device.
type Mat<T = NoneTape> = Tensor<(usize, usize), f32, Cpu, T>;

/// Hidden-layer nonlinearity of an [`Mlp`] (the output layer is always linear).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// Hyperbolic tangent.
    Tanh,
    /// Rectified linear unit, `max(x, 0)` (derivative taken as 0 at 0).
    Relu,
}

/// Errors of the network API (all about inconsistent lengths).
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum NnError {
    /// A flat parameter-space vector has the wrong length.
    #[error("parameter vector has {got} entries, the network has {expected}")]
    ParamLen {
        /// Number of parameters of the network.
        expected: usize,
        /// Length that was passed.
        got: usize,
    },
    /// An input buffer does not hold `batch × in_dim` values.
    #[error("input has {got} values, expected batch × in_dim = {expected}")]
    InputLen {
        /// `batch * in_dim`.
        expected: usize,
        /// Length that was passed.
        got: usize,
    },
    /// An output-space buffer (e.g. `grad_out`) does not hold `batch × out_dim` values.
    #[error("output-space buffer has {got} values, expected batch × out_dim = {expected}")]
    OutputLen {
        /// `batch * out_dim`.
        expected: usize,
        /// Length that was passed.
        got: usize,
    },
    /// Layer sizes are unusable (fewer than two entries, or a zero width).
    #[error(
        "layer sizes {0:?} invalid: need [in, hidden.., out] with at least two nonzero entries"
    )]
    Sizes(Vec<usize>),
}

/// Unwraps a length check with a readable panic message.
#[track_caller]
fn expect_ok(r: Result<(), NnError>, what: &str) {
    if let Err(e) = r {
        panic!("Mlp::{what}: {e}");
    }
}

/// One affine layer. The weight is kept twice on dfdx's device: `wt = Wᵀ` as a contiguous
/// `[in, out]` matrix for the forward products `h · Wᵀ`, and `w = W` as `[out, in]` (torch's
/// layout, which is also the flat layout) for the backward products `g · W`; both are plain
/// row-major products (gemm takes a slower path on strided operands at small batch). The
/// bias stays on the host: it is added in the same pass as the activation.
struct Layer {
    wt: Mat,
    w: Mat,
    b: Vec<f32>,
}

/// Fully connected network, `sizes = [in, h1, ..., out]`, hidden activation
/// everywhere but the output (linear).
///
/// Weights live in dfdx tensors; all methods take and return flat `f32` slices.
/// See the [module docs](self) for the flat parameter order.
pub struct Mlp {
    /// Holds the weights and runs the products. Its allocation cache is off: every
    /// buffer is at most one chunk ([`chunk_rows`]) wide, which `malloc` serves
    /// without locks or page faults.
    dev: Cpu,
    sizes: Vec<usize>,
    hidden: Activation,
    layers: Vec<Layer>,
}

impl Clone for Mlp {
    /// Deep copy onto a fresh dfdx device (a private copy of the weights).
    fn clone(&self) -> Self {
        Self::from_params(&self.sizes, self.hidden, &self.params()).expect("valid network")
    }
}

impl std::fmt::Debug for Mlp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mlp")
            .field("sizes", &self.sizes)
            .field("hidden", &self.hidden)
            .field("num_params", &self.num_params())
            .finish()
    }
}

/// Result of [`Mlp::vjp`].
#[derive(Debug, Clone, PartialEq)]
pub struct Vjp {
    /// Network output, `batch × out_dim` row-major.
    pub out: Vec<f32>,
    /// `dL/dθ`, flat, in the order of [`Mlp::params`].
    pub grad_params: Vec<f32>,
    /// `dL/dx`, `batch × in_dim` row-major.
    pub grad_input: Vec<f32>,
}

fn check_sizes(sizes: &[usize]) -> Result<(), NnError> {
    if sizes.len() < 2 || sizes.contains(&0) {
        return Err(NnError::Sizes(sizes.to_vec()));
    }
    Ok(())
}

fn count_params(sizes: &[usize]) -> usize {
    sizes.windows(2).map(|p| p[1] * p[0] + p[1]).sum()
}

/// `dst[c * rows + r] = src[r * cols + c]` for a `rows × cols` row-major `src`.
fn transpose_into(src: &[f32], rows: usize, cols: usize, dst: &mut [f32]) {
    debug_assert!(src.len() == rows * cols && dst.len() == rows * cols);
    for (r, row) in src.chunks_exact(cols).enumerate() {
        for (c, &v) in row.iter().enumerate() {
            dst[c * rows + r] = v;
        }
    }
}

impl Mlp {
    /// Orthogonal init (like SB3/CleanRL: gain sqrt(2) on hidden layers, `out_gain`
    /// on the last), zero biases.
    ///
    /// Each weight `[out, in]` gets orthonormal rows (if `out <= in`) or columns
    /// (otherwise), scaled by the gain, as `torch.nn.init.orthogonal_` does.
    ///
    /// # Panics
    /// If `sizes` has fewer than two entries or a zero width.
    pub fn new(sizes: &[usize], hidden: Activation, out_gain: f32, rng: &mut impl Rng) -> Self {
        expect_ok(check_sizes(sizes), "new");
        let n = sizes.len() - 1;
        let mut flat = Vec::with_capacity(count_params(sizes));
        for (i, pair) in sizes.windows(2).enumerate() {
            let (fan_in, fan_out) = (pair[0], pair[1]);
            let gain = if i + 1 == n {
                out_gain
            } else {
                std::f32::consts::SQRT_2
            };
            flat.extend(orthogonal(fan_out, fan_in, gain, rng));
            flat.extend(std::iter::repeat_n(0.0, fan_out));
        }
        Self::from_params(sizes, hidden, &flat).expect("sizes checked above")
    }

    /// Builds a network with the given flat parameters (order of [`Mlp::params`]).
    pub fn from_params(sizes: &[usize], hidden: Activation, flat: &[f32]) -> Result<Self, NnError> {
        check_sizes(sizes)?;
        let dev = Cpu::default();
        let layers = sizes
            .windows(2)
            .map(|p| {
                let (i, o) = (p[0], p[1]);
                Layer {
                    wt: dev.zeros_like(&(i, o)),
                    w: dev.zeros_like(&(o, i)),
                    b: vec![0.0; o],
                }
            })
            .collect();
        let mut net = Self {
            dev,
            sizes: sizes.to_vec(),
            hidden,
            layers,
        };
        net.set_params(flat)?;
        Ok(net)
    }

    /// Layer widths `[in, h1, ..., out]`.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    /// Input width.
    pub fn in_dim(&self) -> usize {
        self.sizes[0]
    }

    /// Output width.
    pub fn out_dim(&self) -> usize {
        self.sizes[self.sizes.len() - 1]
    }

    /// Hidden-layer activation.
    pub fn activation(&self) -> Activation {
        self.hidden
    }

    /// Total number of weights and biases.
    pub fn num_params(&self) -> usize {
        count_params(&self.sizes)
    }

    /// Flat parameters, layer by layer: W0 (row-major [out, in], torch nn.Linear
    /// convention), b0, W1, b1, ...
    pub fn params(&self) -> Vec<f32> {
        let mut flat = vec![0.0; self.num_params()];
        let mut off = 0;
        for l in &self.layers {
            let (o, i) = *l.w.shape();
            l.w.copy_into(&mut flat[off..off + o * i]);
            off += o * i;
            flat[off..off + o].copy_from_slice(&l.b);
            off += o;
        }
        flat
    }

    /// Overwrites all parameters from a flat vector in the order of [`Mlp::params`].
    /// On error nothing is modified.
    pub fn set_params(&mut self, flat: &[f32]) -> Result<(), NnError> {
        self.check_params(flat)?;
        let mut off = 0;
        let mut buf = Vec::new();
        for l in &mut self.layers {
            let (o, i) = *l.w.shape();
            let w = &flat[off..off + o * i];
            l.w.copy_from(w);
            buf.resize(i * o, 0.0);
            transpose_into(w, o, i, &mut buf);
            l.wt.copy_from(&buf);
            off += o * i;
            l.b.copy_from_slice(&flat[off..off + o]);
            off += o;
        }
        Ok(())
    }

    /// Checks that `flat` is a parameter-space vector of this network.
    pub fn check_params(&self, flat: &[f32]) -> Result<(), NnError> {
        let expected = self.num_params();
        if flat.len() != expected {
            return Err(NnError::ParamLen {
                expected,
                got: flat.len(),
            });
        }
        Ok(())
    }

    /// Checks that `x` holds `batch × in_dim` values.
    pub fn check_input(&self, x: &[f32], batch: usize) -> Result<(), NnError> {
        let expected = batch * self.in_dim();
        if x.len() != expected {
            return Err(NnError::InputLen {
                expected,
                got: x.len(),
            });
        }
        Ok(())
    }

    /// Checks that `y` holds `batch × out_dim` values.
    pub fn check_output(&self, y: &[f32], batch: usize) -> Result<(), NnError> {
        let expected = batch * self.out_dim();
        if y.len() != expected {
            return Err(NnError::OutputLen {
                expected,
                got: y.len(),
            });
        }
        Ok(())
    }

    /// `x` is `batch × in_dim` row-major; returns `batch × out_dim`.
    ///
    /// # Panics
    /// If `x.len() != batch * in_dim` (see [`Mlp::check_input`]).
    pub fn forward(&self, x: &[f32], batch: usize) -> Vec<f32> {
        expect_ok(self.check_input(x, batch), "forward");
        let (ind, outd) = (self.in_dim(), self.out_dim());
        let parts = over_chunks(batch, |r0, m| {
            let mut hs = self.activations(&x[r0 * ind..(r0 + m) * ind], m);
            hs.pop().expect("an Mlp has at least one layer")
        });
        let mut out = Vec::with_capacity(batch * outd);
        parts.into_iter().for_each(|p| out.extend_from_slice(&p));
        out
    }

    /// Reverse mode: given dL/d(out) (`batch × out_dim`), returns the output, dL/dθ
    /// (flat, same order as params) and dL/dx.
    ///
    /// # Panics
    /// If `x` or `grad_out` do not match `batch` (see [`Mlp::check_input`],
    /// [`Mlp::check_output`]).
    pub fn vjp(&self, x: &[f32], batch: usize, grad_out: &[f32]) -> Vjp {
        expect_ok(self.check_input(x, batch), "vjp");
        expect_ok(self.check_output(grad_out, batch), "vjp");
        let (ind, outd) = (self.in_dim(), self.out_dim());
        let parts = over_chunks(batch, |r0, m| {
            let g = &grad_out[r0 * outd..(r0 + m) * outd];
            self.vjp_chunk(&x[r0 * ind..(r0 + m) * ind], m, |_| g.to_vec(), true)
        });
        let mut v = Vjp {
            out: Vec::with_capacity(batch * outd),
            grad_params: vec![0.0; self.num_params()],
            grad_input: Vec::with_capacity(batch * ind),
        };
        // Chunk by chunk in row order, so the sum does not depend on the thread count.
        for p in parts {
            v.out.extend_from_slice(&p.out);
            v.grad_input.extend_from_slice(&p.grad_input);
            v.grad_params
                .iter_mut()
                .zip(&p.grad_params)
                .for_each(|(a, g)| *a += g);
        }
        v
    }

    /// `dL/dθ` alone: [`Mlp::vjp`]'s `grad_params`, without the product that gives `dL/dx`
    /// (a third of the first layer's backward pass) and without copying the output out.
    ///
    /// # Panics
    /// As [`Mlp::vjp`].
    pub fn param_grad(&self, x: &[f32], batch: usize, grad_out: &[f32]) -> Vec<f32> {
        expect_ok(self.check_output(grad_out, batch), "param_grad");
        let outd = self.out_dim();
        self.param_grad_with(x, batch, |r0, out| {
            grad_out[r0 * outd..r0 * outd + out.len()].to_vec()
        })
    }

    /// `dL/dθ` of a loss whose gradient at a row depends on that row's output only, from
    /// one forward pass (where [`Mlp::forward`] then [`Mlp::param_grad`] take two):
    /// `grad_of(first_row, out)` gets the output rows of one chunk and returns `dL/d(out)`
    /// for them (`rows × out_dim`).
    ///
    /// # Panics
    /// If `x` does not match `batch`, or `grad_of` returns the wrong length.
    pub fn param_grad_with<G>(&self, x: &[f32], batch: usize, grad_of: G) -> Vec<f32>
    where
        G: Fn(usize, &[f32]) -> Vec<f32> + Sync,
    {
        expect_ok(self.check_input(x, batch), "param_grad_with");
        let (ind, outd) = (self.in_dim(), self.out_dim());
        let parts = over_chunks(batch, |r0, m| {
            let grad = |out: &[f32]| {
                let g = grad_of(r0, out);
                assert_eq!(g.len(), m * outd, "Mlp::param_grad_with: gradient length");
                g
            };
            self.vjp_chunk(&x[r0 * ind..(r0 + m) * ind], m, grad, false)
                .grad_params
        });
        sum_in_order(self.num_params(), parts)
    }

    /// Forward mode: returns (out, J·t) where J = d out / d θ and `tangent` is a
    /// flat parameter-space vector (num_params). Both are `batch × out_dim`.
    ///
    /// One [`Mlp::linearize`] then [`Linearization::jvp`]; to take several products at the
    /// same inputs and weights, keep the [`Linearization`] instead.
    ///
    /// # Panics
    /// If `x` does not match `batch` or `tangent.len() != num_params`.
    pub fn jvp(&self, x: &[f32], batch: usize, tangent: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let lin = self.linearize(x, batch);
        let jt = lin.jvp(tangent);
        (lin.output(), jt)
    }

    /// One forward pass over `x` (`batch × in_dim`) whose activations are kept, so that
    /// products with the Jacobian at these inputs and weights ([`Linearization::jvp`],
    /// [`Linearization::param_grad`]) skip it. The linearisation borrows the network, so the
    /// weights cannot change while it lives.
    ///
    /// # Panics
    /// If `x` does not match `batch` (see [`Mlp::check_input`]).
    pub fn linearize(&self, x: &[f32], batch: usize) -> Linearization<'_> {
        expect_ok(self.check_input(x, batch), "linearize");
        let ind = self.in_dim();
        let chunks = over_chunks(batch, |r0, m| {
            (r0, m, self.activations(&x[r0 * ind..(r0 + m) * ind], m))
        });
        Linearization {
            net: self,
            batch,
            chunks,
        }
    }

    /// `a` (`m × k`, row-major) times the `k × n` matrix `t`.
    fn matmul(&self, a: &[f32], m: usize, t: &Mat) -> Vec<f32> {
        let k = t.shape().0;
        let a = self.dev.tensor_from_vec(a.to_vec(), (m, k));
        to_vec(&a.matmul(t.clone()))
    }

    /// The forward pass of one chunk: `[x, h1, …, out]`, each `m × width`.
    fn activations(&self, x: &[f32], m: usize) -> Vec<Vec<f32>> {
        let last = self.layers.len() - 1;
        let mut hs = Vec::with_capacity(self.layers.len() + 1);
        hs.push(x.to_vec());
        for (k, l) in self.layers.iter().enumerate() {
            let mut z = self.matmul(&hs[k], m, &l.wt);
            let act = (k < last).then_some(self.hidden);
            bias_act(&mut z, &l.b, act);
            hs.push(z);
        }
        hs
    }

    /// Reverse mode on one chunk (see [`Mlp::vjp`]), `grad_out` giving dL/d(out) from the
    /// output; `dL/dx` only if `full` (otherwise left empty).
    fn vjp_chunk(
        &self,
        x: &[f32],
        m: usize,
        grad_out: impl FnOnce(&[f32]) -> Vec<f32>,
        full: bool,
    ) -> Vjp {
        let mut hs = self.activations(x, m);
        let out = hs.pop().expect("an Mlp has at least one layer");
        let g = grad_out(&out);
        // The input is not needed again: its buffer goes to the first layer's product.
        let x = std::mem::take(&mut hs[0]);
        let (grad_params, grad_input) = self.backward_chunk(&hs, Some(x), m, g, full);
        Vjp {
            out,
            grad_params,
            grad_input,
        }
    }

    /// The backward pass of one chunk from its activations `hs = [x, h1, …]` (the output may
    /// follow; it is not read) and `g` = dL/d(out): `(dL/dθ, dL/dx)`, `dL/dx` only if `full`.
    /// `x`, if given, is the chunk's input, moved into the first layer's product instead of a
    /// copy of `hs[0]`.
    fn backward_chunk(
        &self,
        hs: &[Vec<f32>],
        mut x: Option<Vec<f32>>,
        m: usize,
        mut g: Vec<f32>,
        full: bool,
    ) -> (Vec<f32>, Vec<f32>) {
        let mut grad_params = vec![0.0; self.num_params()];
        let mut end = grad_params.len();
        // `g` is dL/dz of layer k (`m × out_k`).
        let mut grad_input = Vec::new();
        for (k, l) in self.layers.iter().enumerate().rev() {
            let (o, i) = *l.w.shape();
            // db = column sums of g; dW = gᵀ · h_k, `[out, in]` = the flat layout.
            let db = &mut grad_params[end - o..end];
            for row in g.chunks_exact(o) {
                db.iter_mut().zip(row).for_each(|(d, v)| *d += v);
            }
            end -= o;
            let gt = self.dev.tensor_from_vec(std::mem::take(&mut g), (m, o));
            // h_k is needed again below for the activation's derivative, except the input's.
            let hk = if k == 0 {
                x.take().unwrap_or_else(|| hs[0].clone())
            } else {
                hs[k].clone()
            };
            let h = self.dev.tensor_from_vec(hk, (m, i));
            let gtt = gt.clone().permute::<(usize, usize), Axes2<1, 0>>();
            gtt.matmul(h).copy_into(&mut grad_params[end - o * i..end]);
            end -= o * i;
            if k == 0 {
                if full {
                    grad_input = to_vec(&gt.matmul(l.w.clone()));
                }
                break;
            }
            // dL/dh_k = g · W, then through the activation that made h_k.
            let mut dh = to_vec(&gt.matmul(l.w.clone()));
            act_grad(&mut dh, &hs[k], self.hidden);
            g = dh;
        }
        (grad_params, grad_input)
    }

    /// Forward mode on one chunk from its activations `hs = [x, h1, …, out]`; `dw` holds each
    /// layer's `(dWᵀ, db)` (see [`Mlp::jvp`]). Returns J·t for the chunk.
    fn tangent_chunk(&self, hs: &[Vec<f32>], m: usize, dw: &[(Mat, &[f32])]) -> Vec<f32> {
        let last = self.layers.len() - 1;
        // Tangent of the current activations; `None` is the zero tangent of x.
        let mut dh: Option<Vec<f32>> = None;
        for (k, (l, (dwt, db))) in self.layers.iter().zip(dw).enumerate() {
            let i = l.wt.shape().0;
            // z = h Wᵀ + b (kept in hs);  dz = h dWᵀ + dh Wᵀ + db
            let ht = self.dev.tensor_from_vec(hs[k].clone(), (m, i));
            let mut dz = to_vec(&ht.matmul(dwt.clone()));
            if let Some(dh) = &dh {
                let a = self.matmul(dh, m, &l.wt);
                dz.iter_mut().zip(&a).for_each(|(d, a)| *d += a);
            }
            bias_act(&mut dz, db, None);
            if k < last {
                act_grad(&mut dz, &hs[k + 1], self.hidden);
            }
            dh = Some(dz);
        }
        dh.expect("an Mlp has at least one layer")
    }

    /// The tangent's weights as `dWᵀ` (`[in, out]`, contiguous) and its biases, layer by layer.
    fn tangent_layers<'t>(&self, tangent: &'t [f32]) -> Vec<(Mat, &'t [f32])> {
        let mut dw = Vec::with_capacity(self.layers.len());
        let mut off = 0;
        for l in &self.layers {
            let (i, o) = *l.wt.shape();
            let mut t = vec![0.0; i * o];
            transpose_into(&tangent[off..off + o * i], o, i, &mut t);
            off += o * i;
            let dwt = self.dev.tensor_from_vec(t, (i, o));
            dw.push((dwt, &tangent[off..off + o]));
            off += o;
        }
        dw
    }
}

/// One forward pass of an [`Mlp`] at fixed inputs, kept for products with its Jacobian
/// `J = d out / d θ` there (from [`Mlp::linearize`]). TRPO's conjugate gradient takes ~16
/// Fisher-vector products `Jᵀ M J v` at one batch and one set of weights; with the forward
/// pass kept, each product is the tangent and backward passes only, a third fewer
/// multiply-adds. Every product is the same arithmetic as [`Mlp::jvp`] and
/// [`Mlp::param_grad`] on the same rows, to the bit.
pub struct Linearization<'a> {
    net: &'a Mlp,
    batch: usize,
    /// Per chunk ([`chunk_rows`]), in row order: its first row, its rows and
    /// `[x, h1, …, out]`.
    chunks: Vec<(usize, usize, Vec<Vec<f32>>)>,
}

impl Linearization<'_> {
    /// Rows linearised at.
    pub fn batch(&self) -> usize {
        self.batch
    }

    /// The network's output at the inputs, `batch × out_dim`.
    pub fn output(&self) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.batch * self.net.out_dim());
        for (_, _, hs) in &self.chunks {
            out.extend_from_slice(hs.last().expect("an Mlp has at least one layer"));
        }
        out
    }

    /// `J · tangent` (`batch × out_dim`) for a flat parameter-space `tangent`.
    ///
    /// # Panics
    /// If `tangent.len() != num_params`.
    pub fn jvp(&self, tangent: &[f32]) -> Vec<f32> {
        expect_ok(self.net.check_params(tangent), "Linearization::jvp");
        let dw = self.net.tangent_layers(tangent);
        let parts = self.over_kept(|_, m, hs| self.net.tangent_chunk(hs, m, &dw));
        let mut jt = Vec::with_capacity(self.batch * self.net.out_dim());
        parts.into_iter().for_each(|p| jt.extend_from_slice(&p));
        jt
    }

    /// `Jᵀ · grad_out` = dL/dθ for dL/d(out) = `grad_out` (`batch × out_dim`): what
    /// [`Mlp::param_grad`] gives on the same rows.
    ///
    /// # Panics
    /// If `grad_out` does not match the batch.
    pub fn param_grad(&self, grad_out: &[f32]) -> Vec<f32> {
        expect_ok(
            self.net.check_output(grad_out, self.batch),
            "Linearization::param_grad",
        );
        let outd = self.net.out_dim();
        let parts = self.over_kept(|r0, m, hs| {
            let g = grad_out[r0 * outd..(r0 + m) * outd].to_vec();
            self.net.backward_chunk(hs, None, m, g, false).0
        });
        sum_in_order(self.net.num_params(), parts)
    }

    /// `f(first_row, rows, activations)` for each kept chunk, in row order, on rayon's pool
    /// as [`over_chunks`] runs them.
    fn over_kept<R: Send>(&self, f: impl Fn(usize, usize, &[Vec<f32>]) -> R + Sync) -> Vec<R> {
        in_row_order(&self.chunks, |(r0, m, hs)| f(*r0, *m, hs))
    }
}

/// The fewest rows a chunk has (unless the batch has fewer): every call splits its batch into
/// chunks of [`chunk_rows`] rows, runs them on rayon's pool (in parallel when it has more
/// than one thread) and joins the results in row order, so every result is the same whatever
/// the thread count.
pub const CHUNK_ROWS: usize = 64;

/// The most rows a chunk has: 512 rows of a 64-wide layer are 128 KiB.
pub const MAX_CHUNK_ROWS: usize = 512;

/// Rows per chunk of a `batch`-row call: about a sixteenth of the batch, rounded up to a
/// multiple of [`CHUNK_ROWS`], and from [`CHUNK_ROWS`] to [`MAX_CHUNK_ROWS`]. Up to 1,024 rows
/// that is 64 (CartPole's TRPO batch, every minibatch); 2,048 rows (Acrobot, Pendulum) go in
/// 16 chunks of 128, 8,000 (Adroit, dm_control) in 16 of 512 (the last 320). A function of
/// the batch alone, never of the threads, so results do not depend on the pool's size; 16
/// chunks keep 16 threads busy.
pub fn chunk_rows(batch: usize) -> usize {
    batch
        .div_ceil(16)
        .next_multiple_of(CHUNK_ROWS)
        .clamp(CHUNK_ROWS, MAX_CHUNK_ROWS)
}

/// The sum of equally long vectors, added in order (so it does not depend on the threads).
fn sum_in_order(len: usize, parts: Vec<Vec<f32>>) -> Vec<f32> {
    let mut sum = vec![0.0; len];
    for p in parts {
        sum.iter_mut().zip(&p).for_each(|(a, g)| *a += g);
    }
    sum
}

/// `f(first_row, rows)` for each chunk of `batch`, in row order.
fn over_chunks<R: Send>(batch: usize, f: impl Fn(usize, usize) -> R + Sync) -> Vec<R> {
    // One chunk (an actor's few env copies): no list to build.
    if (1..=CHUNK_ROWS).contains(&batch) {
        return vec![f(0, batch)];
    }
    let rows = chunk_rows(batch);
    let chunks: Vec<(usize, usize)> = (0..batch)
        .step_by(rows)
        .map(|r0| (r0, rows.min(batch - r0)))
        .collect();
    in_row_order(&chunks, |&(r0, m)| f(r0, m))
}

/// `f` of every item, in order: on rayon's pool when there are several items and it has more
/// than one thread, else on this thread.
fn in_row_order<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    if items.len() > 1 && rayon::current_num_threads() > 1 {
        items.par_iter().map(&f).collect()
    } else {
        items.iter().map(&f).collect()
    }
}

/// `z += b` on every row, then the activation if any (in place).
///
/// The tanh loop is most of the element-wise work; on x86-64 CPUs with AVX2 and FMA it runs
/// in a copy compiled for them (8 lanes instead of SSE2's 4), chosen at run time.
fn bias_act(z: &mut [f32], b: &[f32], act: Option<Activation>) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU has the features this copy is compiled for (checked just above).
        unsafe { bias_act_avx2(z, b, act) };
        return;
    }
    bias_act_generic(z, b, act);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn bias_act_avx2(z: &mut [f32], b: &[f32], act: Option<Activation>) {
    bias_act_generic(z, b, act);
}

#[inline(always)]
fn bias_act_generic(z: &mut [f32], b: &[f32], act: Option<Activation>) {
    match act {
        None => z
            .chunks_exact_mut(b.len())
            .for_each(|row| row.iter_mut().zip(b).for_each(|(v, b)| *v += b)),
        Some(Activation::Tanh) => z
            .chunks_exact_mut(b.len())
            .for_each(|row| row.iter_mut().zip(b).for_each(|(v, b)| *v = tanh(*v + b))),
        Some(Activation::Relu) => z.chunks_exact_mut(b.len()).for_each(|row| {
            row.iter_mut()
                .zip(b)
                .for_each(|(v, b)| *v = (*v + b).max(0.0))
        }),
    }
}

/// `g ⊙= act'(z)` with the derivative written in terms of the activation's output `h`:
/// tanh' = 1 − h², relu' = [h > 0] (0 at the kink). `vjp` and `jvp` both use this, so they
/// stay exact adjoints.
fn act_grad(g: &mut [f32], h: &[f32], act: Activation) {
    match act {
        Activation::Tanh => g.iter_mut().zip(h).for_each(|(g, h)| *g *= 1.0 - h * h),
        Activation::Relu => g
            .iter_mut()
            .zip(h)
            .for_each(|(g, &h)| *g *= if h > 0.0 { 1.0 } else { 0.0 }),
    }
}

/// `tanh(x)` as a rational function (the [-7.9, 7.9] minimax fit Eigen uses for `float`),
/// within 4e-7 of `tanh`, branch-free so the loops above vectorise; libm's `tanhf`
/// costs about 16 ns an element here.
#[inline(always)]
fn tanh(x: f32) -> f32 {
    const CLAMP: f32 = 7.905_311;
    const A1: f32 = 4.893_524_6e-3;
    const A3: f32 = 6.372_619_3e-4;
    const A5: f32 = 1.485_722_4e-5;
    const A7: f32 = 5.122_297e-8;
    const A9: f32 = -8.604_672e-11;
    const A11: f32 = 2.000_188e-13;
    const A13: f32 = -2.760_768_5e-16;
    const B0: f32 = 4.893_525e-3;
    const B2: f32 = 2.268_434_7e-3;
    const B4: f32 = 1.185_347_1e-4;
    const B6: f32 = 1.198_258_4e-6;
    let x = x.clamp(-CLAMP, CLAMP);
    let x2 = x * x;
    let p = x * (A1 + x2 * (A3 + x2 * (A5 + x2 * (A7 + x2 * (A9 + x2 * (A11 + x2 * A13))))));
    let q = B0 + x2 * (B2 + x2 * (B4 + x2 * B6));
    (p / q).clamp(-1.0, 1.0)
}

/// Copies a contiguous matrix out (memcpy, unlike dfdx's element-wise `as_vec`).
fn to_vec<T>(t: &Mat<T>) -> Vec<f32> {
    let mut v = vec![0.0; t.shape().0 * t.shape().1];
    t.copy_into(&mut v);
    v
}

/// A `rows × cols` row-major matrix with orthonormal rows (rows <= cols) or
/// columns (rows > cols), times `gain`: the QR factor of a Gaussian matrix with
/// the signs fixed so that `R` has a positive diagonal (as torch does).
fn orthogonal(rows: usize, cols: usize, gain: f32, rng: &mut impl Rng) -> Vec<f32> {
    // Orthonormalise the `k` shorter vectors of length `n` (k <= n).
    let (k, n) = if rows <= cols {
        (rows, cols)
    } else {
        (cols, rows)
    };
    let mut q: Vec<Vec<f64>> = (0..k)
        .map(|_| {
            (0..n)
                .map(|_| rng.sample::<f64, _>(StandardNormal))
                .collect()
        })
        .collect();
    // Modified Gram–Schmidt, run twice ("twice is enough") for orthogonality to
    // working precision. Gram–Schmidt yields R with a positive diagonal, which is
    // exactly torch's sign correction `q *= sign(diag(r))`.
    for j in 0..k {
        for _ in 0..2 {
            for p in 0..j {
                let (done, rest) = q.split_at_mut(j);
                let r: f64 = done[p].iter().zip(&rest[0]).map(|(a, b)| a * b).sum();
                for (x, y) in rest[0].iter_mut().zip(&done[p]) {
                    *x -= r * y;
                }
            }
        }
        let norm = q[j].iter().map(|x| x * x).sum::<f64>().sqrt();
        for x in &mut q[j] {
            *x /= norm;
        }
    }
    let g = f64::from(gain);
    let mut out = vec![0.0f32; rows * cols];
    for (a, v) in q.iter().enumerate() {
        for (b, x) in v.iter().enumerate() {
            // rows <= cols: vector `a` is row `a`; otherwise it is column `a`.
            let idx = if rows <= cols {
                a * cols + b
            } else {
                b * cols + a
            };
            out[idx] = (g * x) as f32;
        }
    }
    out
}

/// Adam on a flat parameter vector (serde so checkpoints can hold its moments and
/// step count).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct Adam {
    /// Learning rate.
    pub lr: f32,
    /// Decay of the first moment.
    pub beta1: f32,
    /// Decay of the second moment.
    pub beta2: f32,
    /// Denominator fuzz, added after the bias-corrected square root (torch).
    pub eps: f32,
    /// First-moment estimate, one per parameter.
    pub m: Vec<f32>,
    /// Second-moment estimate, one per parameter.
    pub v: Vec<f32>,
    /// Number of steps taken.
    pub t: u64,
}

impl Adam {
    /// Zero moments; beta1 0.9, beta2 0.999, eps 1e-8 (torch defaults).
    pub fn new(num_params: usize, lr: f32) -> Self {
        Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            m: vec![0.0; num_params],
            v: vec![0.0; num_params],
            t: 0,
        }
    }

    /// params -= lr * m_hat / (sqrt(v_hat) + eps), torch semantics (bias correction).
    ///
    /// # Panics
    /// If `params`, `grads` and the moment vectors differ in length.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32]) {
        assert!(
            params.len() == self.m.len() && grads.len() == self.m.len(),
            "Adam::step: params ({}) and grads ({}) must both have {} entries",
            params.len(),
            grads.len(),
            self.m.len()
        );
        self.t += 1;
        let t = i32::try_from(self.t).unwrap_or(i32::MAX);
        let (b1, b2) = (self.beta1, self.beta2);
        let bc1 = 1.0 - f64::from(b1).powi(t);
        let bc2_sqrt = (1.0 - f64::from(b2).powi(t)).sqrt();
        let step_size = (f64::from(self.lr) / bc1) as f32;
        let inv_bc2_sqrt = (1.0 / bc2_sqrt) as f32;
        let eps = self.eps;
        for (((p, &g), m), v) in params
            .iter_mut()
            .zip(grads)
            .zip(&mut self.m)
            .zip(&mut self.v)
        {
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            *p -= step_size * *m / (v.sqrt() * inv_bc2_sqrt + eps);
        }
    }
}

/// Sizes rayon's global pool (used by dfdx/gemm matmul and the chunks) to `n` threads; call
/// once per process at start. `n = 0` means one per core. It binds no thread to a core. Only
/// the first call, made before any matmul, has an effect: once the pool exists, later calls
/// (and rayon's "already initialised" error) are ignored.
pub fn size_rayon_pool(n: usize) {
    // Fails only if the global pool exists already, which is fine to ignore.
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build_global();
}

/// Dot product with f64 accumulation.
///
/// # Panics
/// If the lengths differ.
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len(), "dot: length mismatch");
    a.iter()
        .zip(b)
        .map(|(&x, &y)| f64::from(x) * f64::from(y))
        .sum::<f64>() as f32
}

/// Euclidean norm with f64 accumulation.
pub fn l2_norm(a: &[f32]) -> f32 {
    a.iter()
        .map(|&x| f64::from(x) * f64::from(x))
        .sum::<f64>()
        .sqrt() as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::SeedableRng;

    fn randn(n: usize, scale: f32, rng: &mut StdRng) -> Vec<f32> {
        (0..n)
            .map(|_| scale * rng.sample::<f32, _>(StandardNormal))
            .collect()
    }

    /// Naive f64 reference forward pass from flat parameters.
    fn ref_forward(
        sizes: &[usize],
        act: Activation,
        p: &[f64],
        x: &[f64],
        batch: usize,
    ) -> Vec<f64> {
        let n = sizes.len() - 1;
        let mut h = x.to_vec();
        let mut off = 0;
        for k in 0..n {
            let (i, o) = (sizes[k], sizes[k + 1]);
            let (w, b) = (&p[off..off + o * i], &p[off + o * i..off + o * i + o]);
            off += o * i + o;
            let mut z = vec![0.0; batch * o];
            for r in 0..batch {
                for c in 0..o {
                    let mut s = b[c];
                    for j in 0..i {
                        s += w[c * i + j] * h[r * i + j];
                    }
                    z[r * o + c] = if k + 1 == n {
                        s
                    } else {
                        match act {
                            Activation::Tanh => s.tanh(),
                            Activation::Relu => s.max(0.0),
                        }
                    };
                }
            }
            h = z;
        }
        h
    }

    fn to64(v: &[f32]) -> Vec<f64> {
        v.iter().map(|&x| f64::from(x)).collect()
    }

    /// Max |a - b| / (1 + max |b|): an error relative to the scale of `b`.
    fn scaled_err(a: &[f32], b: &[f64]) -> f64 {
        assert_eq!(a.len(), b.len());
        let scale = 1.0 + b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        a.iter()
            .zip(b)
            .fold(0.0f64, |m, (&x, &y)| m.max((f64::from(x) - y).abs()))
            / scale
    }

    struct Case {
        sizes: Vec<usize>,
        act: Activation,
        batch: usize,
    }

    fn cases() -> Vec<Case> {
        let c = |sizes: &[usize], act, batch| Case {
            sizes: sizes.to_vec(),
            act,
            batch,
        };
        vec![
            c(&[3, 5, 2], Activation::Tanh, 1),
            c(&[4, 8, 6, 3], Activation::Relu, 3),
            c(&[2, 7, 5, 4, 1], Activation::Tanh, 4),
            c(&[6, 3, 4], Activation::Relu, 2),
            c(&[5, 4], Activation::Tanh, 3),
            c(&[4, 64, 64, 2], Activation::Tanh, 5),
        ]
    }

    /// A network with random (not just orthogonal/zero) parameters.
    fn random_net(case: &Case, rng: &mut StdRng) -> Mlp {
        let mut net = Mlp::new(&case.sizes, case.act, 1.0, rng);
        let p = randn(net.num_params(), 0.5, rng);
        net.set_params(&p).unwrap();
        net
    }

    const H: f64 = 1e-6;

    #[test]
    fn forward_matches_reference() {
        let mut rng = StdRng::seed_from_u64(1);
        for case in cases() {
            let net = random_net(&case, &mut rng);
            let x = randn(case.batch * net.in_dim(), 1.0, &mut rng);
            let y = net.forward(&x, case.batch);
            let r = ref_forward(
                &case.sizes,
                case.act,
                &to64(&net.params()),
                &to64(&x),
                case.batch,
            );
            let err = scaled_err(&y, &r);
            assert!(err < 1e-5, "{:?}: forward error {err:e}", case.sizes);
        }
    }

    #[test]
    fn vjp_matches_finite_differences() {
        let mut rng = StdRng::seed_from_u64(2);
        for case in cases() {
            let net = random_net(&case, &mut rng);
            let b = case.batch;
            let x = randn(b * net.in_dim(), 1.0, &mut rng);
            let u = randn(b * net.out_dim(), 1.0, &mut rng);
            let vjp = net.vjp(&x, b, &u);
            assert_eq!(vjp.out, net.forward(&x, b));

            let (p, x64, u64_) = (to64(&net.params()), to64(&x), to64(&u));
            let loss = |p: &[f64], x: &[f64]| -> f64 {
                let y = ref_forward(&case.sizes, case.act, p, x, b);
                y.iter().zip(&u64_).map(|(a, c)| a * c).sum()
            };
            let fd_p: Vec<f64> = (0..p.len())
                .map(|j| {
                    let (mut hi, mut lo) = (p.clone(), p.clone());
                    hi[j] += H;
                    lo[j] -= H;
                    (loss(&hi, &x64) - loss(&lo, &x64)) / (2.0 * H)
                })
                .collect();
            let fd_x: Vec<f64> = (0..x64.len())
                .map(|j| {
                    let (mut hi, mut lo) = (x64.clone(), x64.clone());
                    hi[j] += H;
                    lo[j] -= H;
                    (loss(&p, &hi) - loss(&p, &lo)) / (2.0 * H)
                })
                .collect();
            let ep = scaled_err(&vjp.grad_params, &fd_p);
            let ex = scaled_err(&vjp.grad_input, &fd_x);
            eprintln!(
                "vjp {:?} {:?} batch {b}: params {ep:.2e}, input {ex:.2e}",
                case.sizes, case.act
            );
            assert!(
                ep < 2e-5 && ex < 2e-5,
                "{:?}: vjp errors {ep:e} {ex:e}",
                case.sizes
            );
        }
    }

    #[test]
    fn jvp_matches_finite_differences_and_vjp() {
        let mut rng = StdRng::seed_from_u64(3);
        for case in cases() {
            let net = random_net(&case, &mut rng);
            let b = case.batch;
            let x = randn(b * net.in_dim(), 1.0, &mut rng);
            let t = randn(net.num_params(), 1.0, &mut rng);
            let (out, jt) = net.jvp(&x, b, &t);
            assert_eq!(out, net.forward(&x, b));

            let (p, x64, t64) = (to64(&net.params()), to64(&x), to64(&t));
            let shifted = |s: f64| -> Vec<f64> {
                let q: Vec<f64> = p.iter().zip(&t64).map(|(a, d)| a + s * d).collect();
                ref_forward(&case.sizes, case.act, &q, &x64, b)
            };
            let (hi, lo) = (shifted(H), shifted(-H));
            let fd: Vec<f64> = hi
                .iter()
                .zip(&lo)
                .map(|(a, c)| (a - c) / (2.0 * H))
                .collect();
            let e = scaled_err(&jt, &fd);

            // <u, J t> == <J^T u, t>
            let u = randn(b * net.out_dim(), 1.0, &mut rng);
            let vjp = net.vjp(&x, b, &u);
            let (lhs, rhs) = (dot(&u, &jt), dot(&vjp.grad_params, &t));
            // Relative to the size of the terms (the sums cancel a lot).
            let abs_dot =
                |a: &[f32], c: &[f32]| -> f32 { a.iter().zip(c).map(|(x, y)| (x * y).abs()).sum() };
            let scale = abs_dot(&u, &jt) + abs_dot(&vjp.grad_params, &t);
            let ea = (lhs - rhs).abs() / scale;
            eprintln!(
                "jvp {:?} {:?} batch {b}: fd {e:.2e}, adjoint {ea:.2e}",
                case.sizes, case.act
            );
            assert!(e < 2e-5, "{:?}: jvp error {e:e}", case.sizes);
            assert!(
                ea < 1e-6,
                "{:?}: <u,Jt>={lhs} vs <J^T u,t>={rhs}",
                case.sizes
            );
        }
    }

    /// Large batches are cut into chunks and joined; they must agree with the same rows pushed
    /// through in small calls of another size (50 rows).
    #[test]
    fn large_batches_match_small_chunks() {
        let mut rng = StdRng::seed_from_u64(9);
        for act in [Activation::Tanh, Activation::Relu] {
            let case = Case {
                sizes: vec![4, 64, 64, 2],
                act,
                batch: 0,
            };
            let net = random_net(&case, &mut rng);
            let t = randn(net.num_params(), 1.0, &mut rng);
            for b in [600, 601, 600, 3000] {
                assert!(b > 2 * chunk_rows(b));
                let x = randn(b * 4, 1.0, &mut rng);
                let u = randn(b * 2, 1.0, &mut rng);
                let big = net.vjp(&x, b, &u);
                let (big_out, big_jt) = net.jvp(&x, b, &t);
                assert_eq!(net.forward(&x, b), big.out);
                let (mut out, mut jt, mut gx) = (vec![], vec![], vec![]);
                let mut gp = vec![0.0f64; net.num_params()];
                for r0 in (0..b).step_by(50) {
                    let n = 50.min(b - r0);
                    let (xs, us) = (&x[r0 * 4..(r0 + n) * 4], &u[r0 * 2..(r0 + n) * 2]);
                    let v = net.vjp(xs, n, us);
                    out.extend(v.out);
                    gx.extend(v.grad_input);
                    gp.iter_mut()
                        .zip(&v.grad_params)
                        .for_each(|(a, &g)| *a += f64::from(g));
                    jt.extend(net.jvp(xs, n, &t).1);
                }
                assert!(scaled_err(&big.out, &to64(&out)) < 1e-6);
                assert!(scaled_err(&big_out, &to64(&out)) < 1e-6);
                assert!(scaled_err(&big.grad_input, &to64(&gx)) < 1e-6);
                assert!(scaled_err(&big.grad_params, &gp) < 1e-5);
                assert!(scaled_err(&big_jt, &to64(&jt)) < 1e-6);
            }
            let x = randn(700 * 4, 1.0, &mut rng);
            assert_eq!(net.clone().forward(&x, 700), net.forward(&x, 700));
        }
    }

    /// At z == 0 both modes use relu'(0) = 0, so they stay adjoint.
    #[test]
    fn relu_kink_is_consistent() {
        let mut rng = StdRng::seed_from_u64(10);
        let net = Mlp::new(&[3, 8, 2], Activation::Relu, 1.0, &mut rng);
        let x = [0.0; 6]; // zero input, zero biases: every hidden z is exactly 0
        let t = randn(net.num_params(), 1.0, &mut rng);
        let u = randn(4, 1.0, &mut rng);
        let (_, jt) = net.jvp(&x, 2, &t);
        let g = net.vjp(&x, 2, &u).grad_params;
        assert!((dot(&u, &jt) - dot(&g, &t)).abs() < 1e-5);
        // Only the output bias moves the output here.
        let nb = net.num_params() - 2;
        assert!(g[..nb - 16].iter().all(|&v| v == 0.0));
    }

    #[test]
    fn params_round_trip_and_length_errors() {
        let mut rng = StdRng::seed_from_u64(4);
        let mut net = Mlp::new(&[3, 4, 2], Activation::Relu, 0.01, &mut rng);
        assert_eq!(net.num_params(), 3 * 4 + 4 + 4 * 2 + 2);
        assert_eq!((net.in_dim(), net.out_dim()), (3, 2));
        assert_eq!(net.sizes(), &[3, 4, 2]);
        assert_eq!(net.activation(), Activation::Relu);
        let p: Vec<f32> = (0..net.num_params()).map(|i| i as f32 * 0.1).collect();
        net.set_params(&p).unwrap();
        assert_eq!(net.params(), p);

        // Layout: W0[o][i] at o * in + i, then b0.
        let x = [1.0, 0.0, 0.0];
        let y = net.forward(&x, 1);
        let h: Vec<f32> = (0..4).map(|o| (p[o * 3] + p[12 + o]).max(0.0)).collect();
        for (o, &yo) in y.iter().enumerate() {
            let want = p[24 + o] + (0..4).map(|j| p[16 + o * 4 + j] * h[j]).sum::<f32>();
            assert!((yo - want).abs() < 1e-4, "{yo} vs {want}");
        }

        assert_eq!(
            net.set_params(&p[1..]),
            Err(NnError::ParamLen {
                expected: 26,
                got: 25
            })
        );
        assert_eq!(net.params(), p, "failed set_params must not modify");
        assert_eq!(
            net.check_input(&[0.0; 5], 2),
            Err(NnError::InputLen {
                expected: 6,
                got: 5
            })
        );
        assert_eq!(
            net.check_output(&[0.0; 5], 2),
            Err(NnError::OutputLen {
                expected: 4,
                got: 5
            })
        );
        assert!(matches!(
            Mlp::from_params(&[3, 4, 2], Activation::Tanh, &p[..3]),
            Err(NnError::ParamLen {
                expected: 26,
                got: 3
            })
        ));
        assert!(matches!(
            Mlp::from_params(&[3], Activation::Tanh, &[]),
            Err(NnError::Sizes(_))
        ));
        assert!(matches!(
            Mlp::from_params(&[3, 0, 2], Activation::Tanh, &[]),
            Err(NnError::Sizes(_))
        ));
        let again = Mlp::from_params(&[3, 4, 2], Activation::Relu, &p).unwrap();
        assert_eq!(again.forward(&x, 1), y);
        assert!(!NnError::ParamLen {
            expected: 1,
            got: 2
        }
        .to_string()
        .contains('\n'));
    }

    #[test]
    #[should_panic(expected = "Mlp::forward: input has 5 values")]
    fn forward_panics_on_bad_input() {
        let mut rng = StdRng::seed_from_u64(5);
        let net = Mlp::new(&[3, 4, 2], Activation::Tanh, 1.0, &mut rng);
        net.forward(&[0.0; 5], 2);
    }

    #[test]
    fn clone_is_independent() {
        let mut rng = StdRng::seed_from_u64(6);
        let net = Mlp::new(&[3, 4, 2], Activation::Tanh, 1.0, &mut rng);
        let mut other = net.clone();
        assert_eq!(other.params(), net.params());
        let p = randn(net.num_params(), 1.0, &mut rng);
        other.set_params(&p).unwrap();
        assert_eq!(other.params(), p);
        assert_ne!(net.params(), p);
        fn send_sync<T: Send + Sync>() {}
        send_sync::<Mlp>();
    }

    #[test]
    fn batch_rows_are_independent() {
        let mut rng = StdRng::seed_from_u64(7);
        let net = random_net(
            &Case {
                sizes: vec![4, 16, 2],
                act: Activation::Tanh,
                batch: 0,
            },
            &mut rng,
        );
        let x = randn(3 * 4, 1.0, &mut rng);
        let all = net.forward(&x, 3);
        for r in 0..3 {
            let one = net.forward(&x[r * 4..r * 4 + 4], 1);
            assert!(one
                .iter()
                .zip(&all[r * 2..r * 2 + 2])
                .all(|(a, b)| (a - b).abs() < 1e-6));
        }
        assert!(net.forward(&[], 0).is_empty());
    }

    #[test]
    fn orthogonal_init() {
        let mut rng = StdRng::seed_from_u64(8);
        let net = Mlp::new(&[8, 16, 16, 3], Activation::Tanh, 0.5, &mut rng);
        let p = net.params();
        let gram = |w: &[f32], rows: usize, cols: usize, by_cols: bool| -> Vec<f64> {
            // by_cols: WᵀW (cols × cols); else WWᵀ (rows × rows).
            let (k, n) = if by_cols { (cols, rows) } else { (rows, cols) };
            let at = |v: usize, e: usize| -> f64 {
                f64::from(if by_cols {
                    w[e * cols + v]
                } else {
                    w[v * cols + e]
                })
            };
            let mut g = vec![0.0; k * k];
            for a in 0..k {
                for c in 0..k {
                    g[a * k + c] = (0..n).map(|e| at(a, e) * at(c, e)).sum();
                }
            }
            g
        };
        let near_identity = |g: &[f64], k: usize, s: f64| {
            for a in 0..k {
                for c in 0..k {
                    let want = if a == c { s } else { 0.0 };
                    assert!(
                        (g[a * k + c] - want).abs() < 1e-5,
                        "gram[{a},{c}] = {}",
                        g[a * k + c]
                    );
                }
            }
        };
        // Layer 0: [16, 8] (tall) -> orthonormal columns, gain sqrt 2.
        near_identity(&gram(&p[..128], 16, 8, true), 8, 2.0);
        assert!(p[128..144].iter().all(|&b| b == 0.0));
        // Layer 1: [16, 16] square -> WᵀW = WWᵀ = 2 I.
        let w1 = &p[144..144 + 256];
        near_identity(&gram(w1, 16, 16, true), 16, 2.0);
        near_identity(&gram(w1, 16, 16, false), 16, 2.0);
        // Layer 2: [3, 16] (wide) -> orthonormal rows, gain 0.5.
        let w2 = &p[144 + 256 + 16..144 + 256 + 16 + 48];
        near_identity(&gram(w2, 3, 16, false), 3, 0.25);
        // Deterministic given the rng.
        let again = Mlp::new(
            &[8, 16, 16, 3],
            Activation::Tanh,
            0.5,
            &mut StdRng::seed_from_u64(8),
        );
        assert_eq!(again.params(), p);
    }

    #[test]
    fn adam_two_steps_torch_semantics() {
        let mut adam = Adam::new(2, 0.1);
        let mut p = [1.0f32, -2.0];
        adam.step(&mut p, &[0.5, -1.0]);
        // Step 1: m_hat = g, v_hat = g^2, so the update is lr * sign(g).
        assert!(
            (p[0] - 0.9).abs() < 1e-6 && (p[1] + 1.9).abs() < 1e-6,
            "{p:?}"
        );
        adam.step(&mut p, &[0.1, 0.3]);
        // By hand: m = [0.055, -0.06], v = [2.5975e-4, 1.089e-3], bias corrections
        // 0.19 and 1.999e-3, so p = [0.9 - 0.0803041, -1.9 + 0.0427849].
        assert!((p[0] - 0.819_695_9).abs() < 1e-5, "{p:?}");
        assert!((p[1] + 1.857_215).abs() < 1e-5, "{p:?}");
        assert_eq!(adam.t, 2);
        assert!((adam.m[0] - 0.055).abs() < 1e-6 && (adam.v[1] / 1.089e-3 - 1.0).abs() < 1e-4);
        let json = serde_json::to_string(&adam).unwrap();
        assert_eq!(serde_json::from_str::<Adam>(&json).unwrap(), adam);
    }

    #[test]
    fn adam_minimises_quadratic() {
        let a = [1.0f32, 10.0, 0.1, 3.0];
        let c = [3.0f32, -1.0, 0.5, 2.0];
        let mut p = [0.0f32; 4];
        let mut adam = Adam::new(4, 0.05);
        for _ in 0..3000 {
            let g: Vec<f32> = (0..4).map(|i| 2.0 * a[i] * (p[i] - c[i])).collect();
            adam.step(&mut p, &g);
        }
        for i in 0..4 {
            assert!((p[i] - c[i]).abs() < 1e-2, "{p:?}");
        }
    }

    /// `param_grad` and `param_grad_with` give `vjp`'s parameter gradient, bit for bit.
    #[test]
    fn param_grad_matches_vjp() {
        let mut rng = StdRng::seed_from_u64(12);
        for case in cases() {
            let net = random_net(&case, &mut rng);
            let b = case.batch + 2 * CHUNK_ROWS;
            let x = randn(b * net.in_dim(), 1.0, &mut rng);
            let target = randn(b * net.out_dim(), 1.0, &mut rng);
            // grad_out of 0.5 ‖out − target‖² is out − target.
            let out = net.forward(&x, b);
            let g: Vec<f32> = out.iter().zip(&target).map(|(o, t)| o - t).collect();
            let full = net.vjp(&x, b, &g).grad_params;
            assert_eq!(net.param_grad(&x, b, &g), full);
            let od = net.out_dim();
            let with = net.param_grad_with(&x, b, |r0, out| {
                out.iter()
                    .zip(&target[r0 * od..])
                    .map(|(o, t)| o - t)
                    .collect()
            });
            assert_eq!(with, full, "{:?}", case.sizes);
        }
    }

    /// The rational `tanh` against f64's: within 4e-7 (a few ULP of 1) everywhere, odd,
    /// exact limits.
    #[test]
    fn fast_tanh_is_accurate() {
        let mut worst = 0.0f64;
        for k in -200_000..=200_000 {
            let x = k as f32 * 1e-4;
            let y = tanh(x);
            worst = worst.max((f64::from(y) - f64::from(x).tanh()).abs());
            assert_eq!(tanh(-x), -y);
        }
        assert!(worst < 4e-7, "max |error| {worst:e}");
        assert_eq!((tanh(50.0), tanh(-1e30), tanh(0.0)), (1.0, -1.0, 0.0));
        assert!(tanh(f32::NAN).is_nan());
    }

    /// Batches up to 1,024 rows keep 64-row chunks; larger ones are cut into about 16.
    #[test]
    fn large_batches_are_cut_into_about_sixteen_chunks() {
        for (batch, rows) in [
            (1, 64),
            (64, 64),
            (1024, 64),
            (1025, 128),
            (2048, 128),
            (3000, 192),
            (8000, 512),
            (100_000, MAX_CHUNK_ROWS),
        ] {
            assert_eq!(chunk_rows(batch), rows, "{batch} rows");
        }
        let chunks = over_chunks(8000, |r0, m| (r0, m));
        assert_eq!(chunks.len(), 16);
        assert_eq!(chunks[15], (15 * 512, 320));
        assert!(chunks.windows(2).all(|w| w[0].0 + w[0].1 == w[1].0));
        assert_eq!(
            over_chunks(1000, |_, m| m),
            vec![64; 15].into_iter().chain([40]).collect::<Vec<_>>()
        );
    }

    /// Chunks run on however many threads rayon has; the results must be bit-identical, with
    /// 64-row chunks and with the larger ones of a large batch.
    #[test]
    fn results_do_not_depend_on_the_thread_count() {
        let mut rng = StdRng::seed_from_u64(11);
        let case = Case {
            sizes: vec![5, 64, 32, 3],
            act: Activation::Tanh,
            batch: 0,
        };
        let net = random_net(&case, &mut rng);
        for b in [5 * CHUNK_ROWS + 7, 3001] {
            let x = randn(b * 5, 1.0, &mut rng);
            let u = randn(b * 3, 1.0, &mut rng);
            let t = randn(net.num_params(), 1.0, &mut rng);
            let run = |threads: usize| {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                pool.install(|| (net.forward(&x, b), net.vjp(&x, b, &u), net.jvp(&x, b, &t)))
            };
            assert_eq!(run(1), run(3));
        }
    }

    /// Forward mode as it was written before [`Linearization`]: the forward product and the
    /// tangent products interleaved layer by layer, in one pass per chunk.
    fn interleaved_jvp(net: &Mlp, x: &[f32], batch: usize, tangent: &[f32]) -> Vec<f32> {
        let dw = net.tangent_layers(tangent);
        let ind = net.in_dim();
        let last = net.layers.len() - 1;
        let parts = over_chunks(batch, |r0, m| {
            let mut h = x[r0 * ind..(r0 + m) * ind].to_vec();
            let mut dh: Option<Vec<f32>> = None;
            for (k, (l, (dwt, db))) in net.layers.iter().zip(&dw).enumerate() {
                let i = l.wt.shape().0;
                let ht = net.dev.tensor_from_vec(h, (m, i));
                let mut z = to_vec(&ht.clone().matmul(l.wt.clone()));
                let mut dz = to_vec(&ht.matmul(dwt.clone()));
                if let Some(dh) = &dh {
                    let a = net.matmul(dh, m, &l.wt);
                    dz.iter_mut().zip(&a).for_each(|(d, a)| *d += a);
                }
                bias_act(&mut dz, db, None);
                let act = (k < last).then_some(net.hidden);
                bias_act(&mut z, &l.b, act);
                if let Some(act) = act {
                    act_grad(&mut dz, &z, act);
                }
                h = z;
                dh = Some(dz);
            }
            dh.unwrap()
        });
        parts.concat()
    }

    /// A kept forward pass changes how much is computed, not what: several products from
    /// one [`Linearization`] equal the interleaved forward mode and [`Mlp::param_grad`] (which
    /// runs its own forward pass) to the bit, on 1 and 2 threads, for one row, a partial
    /// chunk and many chunks.
    #[test]
    fn a_kept_forward_pass_gives_the_same_products_to_the_bit() {
        let mut rng = StdRng::seed_from_u64(12);
        for act in [Activation::Tanh, Activation::Relu] {
            let case = Case {
                sizes: vec![39, 64, 64, 28],
                act,
                batch: 0,
            };
            let net = random_net(&case, &mut rng);
            for b in [1, 37, 3 * CHUNK_ROWS + 5, 1500] {
                let x = randn(b * 39, 1.0, &mut rng);
                let ts: Vec<Vec<f32>> = (0..3)
                    .map(|_| randn(net.num_params(), 1.0, &mut rng))
                    .collect();
                let us: Vec<Vec<f32>> = (0..3).map(|_| randn(b * 28, 1.0, &mut rng)).collect();
                for threads in [1, 2] {
                    let pool = rayon::ThreadPoolBuilder::new()
                        .num_threads(threads)
                        .build()
                        .unwrap();
                    pool.install(|| {
                        let lin = net.linearize(&x, b);
                        assert_eq!(lin.batch(), b);
                        assert_eq!(lin.output(), net.forward(&x, b));
                        for (t, u) in ts.iter().zip(&us) {
                            assert_eq!(lin.jvp(t), interleaved_jvp(&net, &x, b, t));
                            assert_eq!(lin.param_grad(u), net.param_grad(&x, b, u));
                        }
                        assert_eq!(net.jvp(&x, b, &ts[0]).1, lin.jvp(&ts[0]));
                    });
                }
            }
        }
    }

    #[test]
    fn helpers() {
        assert_eq!(dot(&[1.0, 2.0, 3.0], &[4.0, -5.0, 6.0]), 12.0);
        assert_eq!(l2_norm(&[3.0, 4.0]), 5.0);
        assert_eq!(l2_norm(&[]), 0.0);
        // f64 accumulation: 1e8 + 1 + ... is not lost.
        let v = vec![1.0f32; 1 << 25];
        assert_eq!(dot(&v, &v), (1u32 << 25) as f32);
        assert_eq!(
            serde_json::to_string(&Activation::Relu).unwrap(),
            "\"relu\""
        );
        assert_eq!(
            serde_json::from_str::<Activation>("\"tanh\"").unwrap(),
            Activation::Tanh
        );
        size_rayon_pool(1);
        size_rayon_pool(2); // already initialised: ignored
    }
}
