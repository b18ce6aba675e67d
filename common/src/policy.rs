//! The stochastic policy π(a | s): an [`Mlp`] that outputs the parameters of a categorical
//! (discrete actions) or diagonal Gaussian (continuous actions, state-independent log-std)
//! distribution, plus everything TRPO needs from it: log-probabilities, the surrogate gradient,
//! KL divergences and exact Fisher-vector products.
//!
//! Flat parameter order: the network's parameters (see [`crate::nn`]) followed, for Gaussian
//! policies, by the `log_std` vector. Observations given to every method are already normalised.
//!
//! Fisher-vector product: F·v = (1/N) Σᵢ Jᵢᵀ Mᵢ Jᵢ v, where Jᵢ is the Jacobian of the
//! distribution parameters of sample i w.r.t. θ (computed with forward mode, [`Mlp::jvp`], and
//! reverse mode, [`Mlp::vjp`]) and Mᵢ is the analytic Fisher information of the distribution in
//! its own parameters: `diag(p) − p pᵀ` on the logits of a categorical, `diag(1/σ²)` on the mean
//! and `2·I` on the log-std of a Gaussian.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::config::Config;
use crate::env_spec::{ActionSpace, EnvSpec};
use crate::logits::{argmax, log_sum_exp};
use crate::nn::{Activation, Linearization, Mlp, NnError};

/// Kind of action distribution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ActionHead {
    /// `n` discrete actions; the action travels as its index in one f32.
    Categorical {
        /// Number of actions.
        n: usize,
    },
    /// Diagonal Gaussian over `dim` continuous actions (sampled actions are unclipped; the env
    /// clips).
    Gaussian {
        /// Action dimension.
        dim: usize,
    },
}

impl ActionHead {
    /// The head matching an env's action space.
    pub fn for_space(space: &ActionSpace) -> Self {
        match space {
            ActionSpace::Discrete(n) => ActionHead::Categorical { n: *n },
            ActionSpace::Box { low, .. } => ActionHead::Gaussian { dim: low.len() },
        }
    }

    /// Floats per action on the wire.
    pub fn act_dim(&self) -> usize {
        match self {
            ActionHead::Categorical { .. } => 1,
            ActionHead::Gaussian { dim } => *dim,
        }
    }
    /// Network outputs (logits or means).
    pub fn out_dim(&self) -> usize {
        match self {
            ActionHead::Categorical { n } => *n,
            ActionHead::Gaussian { dim } => *dim,
        }
    }
}

/// A policy network with its action head.
#[derive(Clone)]
pub struct Policy {
    /// Maps a normalised observation to logits or means.
    pub net: Mlp,
    /// Distribution kind.
    pub head: ActionHead,
    /// State-independent log standard deviations (Gaussian only; empty otherwise).
    pub log_std: Vec<f32>,
}

const LOG_2PI: f32 = 1.837_877_1;

impl Policy {
    /// A fresh policy: output layer initialised with gain 0.01 (near-uniform / near-zero mean).
    pub fn new(
        obs_dim: usize,
        head: ActionHead,
        hidden: &[usize],
        activation: Activation,
        log_std_init: f32,
        rng: &mut impl Rng,
    ) -> Self {
        let mut sizes = vec![obs_dim];
        sizes.extend_from_slice(hidden);
        sizes.push(head.out_dim());
        let net = Mlp::new(&sizes, activation, 0.01, rng);
        let log_std = match head {
            ActionHead::Gaussian { dim } => vec![log_std_init; dim],
            ActionHead::Categorical { .. } => vec![],
        };
        Self { net, head, log_std }
    }

    /// The policy architecture of a run for an env (`[policy]` keys; the learner and every
    /// actor build the same one).
    pub fn for_run(cfg: &Config, spec: &EnvSpec, rng: &mut impl Rng) -> Self {
        Self::new(
            spec.obs_dim,
            ActionHead::for_space(&spec.action_space),
            &cfg.policy.hidden,
            cfg.policy.activation,
            cfg.policy.log_std_init,
            rng,
        )
    }

    /// Observation dimension.
    pub fn obs_dim(&self) -> usize {
        self.net.in_dim()
    }

    /// Total parameters (network + log-std).
    pub fn num_params(&self) -> usize {
        self.net.num_params() + self.log_std.len()
    }

    /// Flat parameters.
    pub fn params(&self) -> Vec<f32> {
        let mut p = self.net.params();
        p.extend_from_slice(&self.log_std);
        p
    }

    /// Sets the flat parameters.
    pub fn set_params(&mut self, flat: &[f32]) -> Result<(), NnError> {
        let n = self.net.num_params();
        if flat.len() != self.num_params() {
            return Err(NnError::ParamLen {
                expected: self.num_params(),
                got: flat.len(),
            });
        }
        self.net.set_params(&flat[..n])?;
        self.log_std.copy_from_slice(&flat[n..]);
        Ok(())
    }

    /// Distribution parameters (logits or means), `batch × out_dim`.
    pub fn dist_params(&self, obs: &[f32], batch: usize) -> Vec<f32> {
        self.net.forward(obs, batch)
    }

    /// Chooses actions for `batch` observations: writes `batch × act_dim` actions and the
    /// log-probability of each. `deterministic` takes the mode (argmax / mean).
    pub fn act(
        &self,
        obs: &[f32],
        batch: usize,
        deterministic: bool,
        rng: &mut impl Rng,
        actions: &mut [f32],
        logp: &mut [f32],
    ) {
        let out = self.net.forward(obs, batch);
        match self.head {
            ActionHead::Categorical { n } => {
                for b in 0..batch {
                    let z = &out[b * n..(b + 1) * n];
                    let lse = log_sum_exp(z);
                    let a = if deterministic {
                        argmax(z)
                    } else {
                        let u: f32 = rng.gen();
                        let mut acc = 0.0;
                        let mut pick = n - 1;
                        for (i, &zi) in z.iter().enumerate() {
                            acc += (zi - lse).exp();
                            if u < acc {
                                pick = i;
                                break;
                            }
                        }
                        pick
                    };
                    actions[b] = a as f32;
                    logp[b] = z[a] - lse;
                }
            }
            ActionHead::Gaussian { dim } => {
                for b in 0..batch {
                    let mut lp = 0.0;
                    for j in 0..dim {
                        let mu = out[b * dim + j];
                        let ls = self.log_std[j];
                        let eps: f32 = if deterministic {
                            0.0
                        } else {
                            StandardNormal.sample(rng)
                        };
                        actions[b * dim + j] = mu + ls.exp() * eps;
                        lp += -0.5 * eps * eps - ls - 0.5 * LOG_2PI;
                    }
                    logp[b] = lp;
                }
            }
        }
    }

    /// log π(a | s) for each of `batch` (observation, action) pairs.
    pub fn log_prob(&self, obs: &[f32], actions: &[f32], batch: usize) -> Vec<f32> {
        let out = self.net.forward(obs, batch);
        self.log_prob_from(&out, actions, batch)
    }

    /// log π(a | s) from precomputed distribution parameters.
    pub fn log_prob_from(&self, out: &[f32], actions: &[f32], batch: usize) -> Vec<f32> {
        match self.head {
            ActionHead::Categorical { n } => (0..batch)
                .map(|b| {
                    let z = &out[b * n..(b + 1) * n];
                    z[actions[b] as usize] - log_sum_exp(z)
                })
                .collect(),
            ActionHead::Gaussian { dim } => {
                // σ per dimension, once (not once a row: the same value, so the same bits).
                let std: Vec<f32> = self.log_std.iter().map(|ls| ls.exp()).collect();
                (0..batch)
                    .map(|b| {
                        (0..dim)
                            .map(|j| {
                                let ls = self.log_std[j];
                                let d = (actions[b * dim + j] - out[b * dim + j]) / std[j];
                                -0.5 * d * d - ls - 0.5 * LOG_2PI
                            })
                            .sum()
                    })
                    .collect()
            }
        }
    }

    /// Mean entropy of the action distribution over `batch` observations.
    pub fn entropy(&self, obs: &[f32], batch: usize) -> f32 {
        match self.head {
            ActionHead::Categorical { n } => {
                let out = self.net.forward(obs, batch);
                let mut h = 0.0f64;
                for b in 0..batch {
                    let z = &out[b * n..(b + 1) * n];
                    let lse = log_sum_exp(z);
                    for &zi in z {
                        let lp = zi - lse;
                        h -= f64::from(lp.exp() * lp);
                    }
                }
                (h / batch as f64) as f32
            }
            ActionHead::Gaussian { .. } => self
                .log_std
                .iter()
                .map(|ls| ls + 0.5 * (1.0 + LOG_2PI))
                .sum(),
        }
    }

    /// Surrogate objective L(θ) = mean(exp(logπθ(a|s) − old_logp) · adv) and its gradient.
    pub fn surrogate(
        &self,
        obs: &[f32],
        actions: &[f32],
        adv: &[f32],
        old_logp: &[f32],
        batch: usize,
    ) -> (f64, Vec<f32>) {
        let out = self.net.forward(obs, batch);
        let logp = self.log_prob_from(&out, actions, batch);
        let inv_n = 1.0 / batch as f32;
        let mut loss = 0.0f64;
        let od = self.head.out_dim();
        let mut g_out = vec![0.0f32; batch * od];
        let mut g_logstd = vec![0.0f32; self.log_std.len()];
        let var = self.variances();
        for b in 0..batch {
            let ratio = (logp[b] - old_logp[b]).exp();
            loss += f64::from(ratio * adv[b]);
            let w = ratio * adv[b] * inv_n;
            match self.head {
                ActionHead::Categorical { n } => {
                    let z = &out[b * n..(b + 1) * n];
                    let lse = log_sum_exp(z);
                    let a = actions[b] as usize;
                    for i in 0..n {
                        let p = (z[i] - lse).exp();
                        let onehot = if i == a { 1.0 } else { 0.0 };
                        g_out[b * n + i] = w * (onehot - p);
                    }
                }
                ActionHead::Gaussian { dim } => {
                    for j in 0..dim {
                        let s2 = var[j];
                        let d = actions[b * dim + j] - out[b * dim + j];
                        g_out[b * dim + j] = w * d / s2;
                        g_logstd[j] += w * (d * d / s2 - 1.0);
                    }
                }
            }
        }
        let mut grad = self.net.param_grad(obs, batch, &g_out);
        grad.extend_from_slice(&g_logstd);
        (loss / batch as f64, grad)
    }

    /// σ² of each Gaussian action dimension (empty for a categorical head), taken once per
    /// call rather than once a row: the same values, so the same bits.
    fn variances(&self) -> Vec<f32> {
        self.log_std.iter().map(|ls| (2.0 * ls).exp()).collect()
    }

    /// Mean KL(old ‖ self) over the batch, where `old_out` are the old distribution parameters
    /// and `old_log_std` the old log-std (Gaussian).
    pub fn kl_from(&self, old_out: &[f32], old_log_std: &[f32], obs: &[f32], batch: usize) -> f64 {
        let out = self.net.forward(obs, batch);
        let mut kl = 0.0f64;
        match self.head {
            ActionHead::Categorical { n } => {
                for b in 0..batch {
                    let zo = &old_out[b * n..(b + 1) * n];
                    let zn = &out[b * n..(b + 1) * n];
                    let (lo, ln) = (log_sum_exp(zo), log_sum_exp(zn));
                    for i in 0..n {
                        let lpo = zo[i] - lo;
                        let lpn = zn[i] - ln;
                        kl += f64::from(lpo.exp()) * f64::from(lpo - lpn);
                    }
                }
            }
            ActionHead::Gaussian { dim } => {
                // Per dimension: log σ_old, log σ_new, σ²_old, 2 σ²_new.
                let per_dim: Vec<(f64, f64, f64, f64)> = (0..dim)
                    .map(|j| {
                        let (lso, lsn) = (f64::from(old_log_std[j]), f64::from(self.log_std[j]));
                        (lso, lsn, (2.0 * lso).exp(), 2.0 * (2.0 * lsn).exp())
                    })
                    .collect();
                for b in 0..batch {
                    for (j, &(lso, lsn, var_old, two_var_new)) in per_dim.iter().enumerate() {
                        let dm = f64::from(old_out[b * dim + j] - out[b * dim + j]);
                        kl += lsn - lso + (var_old + dm * dm) / two_var_new - 0.5;
                    }
                }
            }
        }
        kl / batch as f64
    }

    /// Exact Fisher-vector product F·v (without damping) over the batch: one
    /// [`Policy::fisher`] and one [`Fisher::product`].
    pub fn fisher_vector_product(&self, obs: &[f32], batch: usize, v: &[f32]) -> Vec<f32> {
        self.fisher(obs, batch).product(v)
    }

    /// The Fisher matrix of the batch, as products `F·v` that share one forward pass (TRPO's
    /// conjugate gradient takes ~16 of them at one batch and one policy).
    pub fn fisher<'a>(&'a self, obs: &[f32], batch: usize) -> Fisher<'a> {
        let lin = self.net.linearize(obs, batch);
        let out = lin.output();
        Fisher {
            policy: self,
            lin,
            out,
            var: self.variances(),
        }
    }
}

/// The Fisher information matrix `F = Jᵀ M J` of a [`Policy`] over a batch (from
/// [`Policy::fisher`]): `J` the network's Jacobian at the batch, `M` the Fisher of the action
/// distribution in its parameters, averaged over the rows; for a Gaussian head the log-std
/// block is `2 I`. Borrows the policy, so its weights cannot change while it lives.
pub struct Fisher<'a> {
    policy: &'a Policy,
    lin: Linearization<'a>,
    /// The network's output at the batch.
    out: Vec<f32>,
    /// σ² of each Gaussian action dimension ([`Policy::variances`]), for every product.
    var: Vec<f32>,
}

impl Fisher<'_> {
    /// `F · v` for a flat parameter-space `v` (network parameters, then the log-std).
    pub fn product(&self, v: &[f32]) -> Vec<f32> {
        let p = self.policy;
        let batch = self.lin.batch();
        let n_net = p.net.num_params();
        let jv = self.lin.jvp(&v[..n_net]);
        let out = &self.out;
        let od = p.head.out_dim();
        let inv_n = 1.0 / batch as f32;
        let mut u = vec![0.0f32; batch * od];
        let mut tail = vec![];
        match p.head {
            ActionHead::Categorical { n } => {
                for b in 0..batch {
                    let z = &out[b * n..(b + 1) * n];
                    let lse = log_sum_exp(z);
                    let dz = &jv[b * n..(b + 1) * n];
                    let mut pr = [0.0f32; 64];
                    let mut pdz = 0.0;
                    for i in 0..n {
                        pr[i] = (z[i] - lse).exp();
                        pdz += pr[i] * dz[i];
                    }
                    for i in 0..n {
                        u[b * n + i] = inv_n * pr[i] * (dz[i] - pdz);
                    }
                }
            }
            ActionHead::Gaussian { dim } => {
                for b in 0..batch {
                    for j in 0..dim {
                        u[b * dim + j] = inv_n * jv[b * dim + j] / self.var[j];
                    }
                }
                tail = v[n_net..].iter().map(|x| 2.0 * x).collect();
            }
        }
        let mut fv = self.lin.param_grad(&u);
        fv.extend_from_slice(&tail);
        fv
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn policies() -> Vec<Policy> {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let mut cat = Policy::new(
            3,
            ActionHead::Categorical { n: 3 },
            &[8, 8],
            Activation::Tanh,
            0.0,
            &mut rng,
        );
        let mut gau = Policy::new(
            3,
            ActionHead::Gaussian { dim: 2 },
            &[8],
            Activation::Tanh,
            -0.3,
            &mut rng,
        );
        // Move away from the near-zero output init so the tests see curvature.
        for p in [&mut cat, &mut gau] {
            let q: Vec<f32> = p
                .params()
                .iter()
                .enumerate()
                .map(|(i, x)| x + 0.3 * ((i as f32) * 0.7).sin())
                .collect();
            p.set_params(&q).unwrap();
        }
        vec![cat, gau]
    }

    fn batch(p: &Policy, n: usize) -> (Vec<f32>, Vec<f32>) {
        let mut rng = rand::rngs::StdRng::seed_from_u64(9);
        let obs: Vec<f32> = (0..n * 3).map(|i| ((i as f32) * 1.3).sin()).collect();
        let mut a = vec![0.0; n * p.head.act_dim()];
        let mut lp = vec![0.0; n];
        p.act(&obs, n, false, &mut rng, &mut a, &mut lp);
        (obs, a)
    }

    #[test]
    fn act_logp_matches_log_prob() {
        for p in policies() {
            let mut rng = rand::rngs::StdRng::seed_from_u64(1);
            let obs: Vec<f32> = (0..15).map(|i| (i as f32 * 0.4).cos()).collect();
            let mut a = vec![0.0; 5 * p.head.act_dim()];
            let mut lp = vec![0.0; 5];
            p.act(&obs, 5, false, &mut rng, &mut a, &mut lp);
            let again = p.log_prob(&obs, &a, 5);
            for (x, y) in lp.iter().zip(&again) {
                assert!((x - y).abs() < 1e-5, "{x} {y}");
            }
        }
    }

    #[test]
    fn surrogate_gradient_matches_finite_differences() {
        for p in policies() {
            let (obs, a) = batch(&p, 6);
            let adv: Vec<f32> = (0..6).map(|i| (i as f32) - 2.5).collect();
            let old = p.log_prob(&obs, &a, 6);
            let (_, g) = p.surrogate(&obs, &a, &adv, &old, 6);
            let theta = p.params();
            let h = 1e-3;
            for k in (0..theta.len()).step_by(7) {
                let mut q = p.clone();
                let mut t = theta.clone();
                t[k] += h;
                q.set_params(&t).unwrap();
                let lp = q.surrogate(&obs, &a, &adv, &old, 6).0;
                t[k] -= 2.0 * h;
                q.set_params(&t).unwrap();
                let lm = q.surrogate(&obs, &a, &adv, &old, 6).0;
                let fd = (lp - lm) / (2.0 * f64::from(h));
                assert!(
                    (fd - f64::from(g[k])).abs() < 2e-3,
                    "param {k}: fd {fd} vs {}",
                    g[k]
                );
            }
        }
    }

    /// F·v must equal the Hessian of KL(old ‖ θ) at θ = old along v, which we take by central
    /// differences of the KL's directional second derivative.
    #[test]
    fn fisher_vector_product_matches_kl_hessian() {
        for p in policies() {
            let (obs, _) = batch(&p, 5);
            let old_out = p.dist_params(&obs, 5);
            let theta = p.params();
            let v: Vec<f32> = (0..theta.len())
                .map(|i| ((i as f32) * 0.37).cos())
                .collect();
            let fv = p.fisher_vector_product(&obs, 5, &v);
            let vfv: f64 = v
                .iter()
                .zip(&fv)
                .map(|(a, b)| f64::from(*a) * f64::from(*b))
                .sum();
            // d²/dε² KL(old ‖ θ + εv) at 0 = vᵀ F v; KL(0) = 0 and dKL(0) = 0.
            let eps = 1e-2f32;
            let mut q = p.clone();
            let t: Vec<f32> = theta.iter().zip(&v).map(|(a, b)| a + eps * b).collect();
            q.set_params(&t).unwrap();
            let kp = q.kl_from(&old_out, &p.log_std, &obs, 5);
            let t: Vec<f32> = theta.iter().zip(&v).map(|(a, b)| a - eps * b).collect();
            q.set_params(&t).unwrap();
            let km = q.kl_from(&old_out, &p.log_std, &obs, 5);
            let second = (kp + km) / f64::from(eps * eps);
            let rel = (second - vfv).abs() / vfv.abs().max(1e-6);
            assert!(rel < 2e-2, "vFv {vfv} vs KL curvature {second}");
            // And F is symmetric: uᵀ F v = vᵀ F u.
            let u: Vec<f32> = (0..theta.len())
                .map(|i| ((i as f32) * 0.91).sin())
                .collect();
            let fu = p.fisher_vector_product(&obs, 5, &u);
            let ufv: f64 = u
                .iter()
                .zip(&fv)
                .map(|(a, b)| f64::from(*a) * f64::from(*b))
                .sum();
            let vfu: f64 = v
                .iter()
                .zip(&fu)
                .map(|(a, b)| f64::from(*a) * f64::from(*b))
                .sum();
            assert!((ufv - vfu).abs() < 1e-4 * (1.0 + ufv.abs()), "{ufv} {vfu}");
        }
    }

    /// One [`Fisher`] serves every product of a conjugate gradient: each equals the product
    /// of a fresh one (its own forward pass) to the bit, across several chunks of rows.
    #[test]
    fn a_kept_fisher_gives_each_product_as_a_fresh_one() {
        for p in policies() {
            let rows = 2 * crate::nn::CHUNK_ROWS + 9;
            let (obs, _) = batch(&p, rows);
            let f = p.fisher(&obs, rows);
            for k in 0..3 {
                let v: Vec<f32> = (0..p.params().len())
                    .map(|i| ((i * (k + 2)) as f32 * 0.37).cos())
                    .collect();
                assert_eq!(f.product(&v), p.fisher_vector_product(&obs, rows, &v));
            }
        }
    }

    #[test]
    fn deterministic_actions_are_modes() {
        let p = &policies()[0];
        let mut rng = rand::rngs::StdRng::seed_from_u64(0);
        let obs = [0.1, -0.2, 0.3];
        let out = p.dist_params(&obs, 1);
        let mut a = [0.0];
        let mut lp = [0.0];
        p.act(&obs, 1, true, &mut rng, &mut a, &mut lp);
        assert_eq!(a[0] as usize, argmax(&out));
    }
}
