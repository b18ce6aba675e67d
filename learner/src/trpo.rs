//! TRPO (Schulman et al. 2015) with GAE(λ) — the whole update, top to bottom.
//!
//! 1. Normalise observations with the snapshot the actors used for this policy version.
//! 2. Values V(s_t), V(s_{t+1}); GAE over each env segment. `terminated` cuts the bootstrap,
//!    `truncated` bootstraps from V(final observation), and a segment's last row bootstraps
//!    from V(s_{t+1}) too (the episode goes on in the next fragment).
//! 3. Advantage normalisation (optional).
//! 4. Policy gradient g of the surrogate L(θ) = E[π_θ(a|s)/π_old(a|s) · A].
//! 5. Conjugate gradient on (F + δI)x = g with exact Fisher-vector products
//!    ([`Policy::fisher`]: one forward pass for all of them), on all rows or a subsample.
//! 6. Full step β·x with β = sqrt(2·max_kl / xᵀFx); backtracking line search that accepts the
//!    first step with KL(old‖new) ≤ max_kl and L(new) > L(old); otherwise θ stays.
//! 7. Value regression with Adam on the GAE returns.
//!
//! Steps 4–6 and step 7 need only the advantages and returns of steps 2–3, and each draws from
//! its own random stream forked from the update's, so they can run in either of two schedules
//! with the same arithmetic:
//! * [`Trpo::update`]: side by side on rayon's pool (`rayon::join`), both done when it returns;
//! * [`Trpo::begin_update`]: steps 1–3, then the policy step ([`PolicyStep`]) and the value fit
//!   ([`ValueFit`]) as two jobs for the caller. The learner runs the fit as a job of its own
//!   on rayon's pool ([`RunningFit`]) beside the policy step, publishes the new policy as soon as its
//!   step is done, and lets the fit go on while the actors collect the next batch
//!   (`[trpo] overlap_value_fit`). The next update's advantages need the fitted V, so the
//!   learner waits for the fit before them and TRPO stays exactly on-policy; unit and
//!   serial-run tests check both schedules give the same networks to the bit.

use dail_common::config::{Config, TrpoConfig};
use dail_common::nn::{dot, Adam, Mlp};
use dail_common::normalizer::ObsNormalizer;
use dail_common::policy::{Fisher, Policy};
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::time::Instant;

use crate::rollout::Batch;

/// Diagnostics of one update (namespaced names go to metrics).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrpoStats {
    /// Surrogate before the step (0 when advantages are normalised).
    pub surrogate_old: f64,
    /// Surrogate after the accepted step.
    pub surrogate_new: f64,
    /// KL(old ‖ new) of the accepted step (0 when rejected).
    pub kl: f64,
    /// Line-search step fraction accepted (0 when every step was rejected).
    pub step_fraction: f64,
    /// Line-search trials used.
    pub line_search_trials: usize,
    /// Mean squared error of the value net on the returns, before fitting.
    pub value_loss: f64,
    /// Explained variance of the returns by the value net, before fitting.
    pub explained_variance: f64,
    /// Mean policy entropy.
    pub entropy: f64,
    /// Largest |actor log π − learner log π| over the batch (on-policy check; ~1e-6).
    pub logp_mismatch: f64,
    /// Residual ‖(F+δI)x − g‖ / ‖g‖ of conjugate gradient.
    pub cg_residual: f64,
}

/// Generalised advantage estimates and returns over the batch's segments.
///
/// `rewards[t]`, `values[t] = V(s_t)`, `next_values[t] = V(s_{t+1})`.
pub fn gae(
    batch: &Batch,
    rewards: &[f32],
    values: &[f32],
    next_values: &[f32],
    gamma: f64,
    lambda: f64,
) -> (Vec<f32>, Vec<f32>) {
    let n = batch.len();
    let mut adv = vec![0.0f32; n];
    for seg in &batch.segments {
        let mut last = 0.0f64;
        for t in (seg.start..seg.start + seg.len).rev() {
            let term = batch.terminated[t];
            let done = term || batch.truncated[t];
            let boot = if term { 0.0 } else { f64::from(next_values[t]) };
            let delta = f64::from(rewards[t]) + gamma * boot - f64::from(values[t]);
            // An episode end cuts the recursion; the segment end is handled by `last = 0` at start.
            let carry = if done || t == seg.start + seg.len - 1 {
                0.0
            } else {
                last
            };
            last = delta + gamma * lambda * carry;
            adv[t] = last as f32;
        }
    }
    let ret = adv.iter().zip(values).map(|(a, v)| a + v).collect();
    (adv, ret)
}

/// Solves A x = b for symmetric positive definite A given as a product `av`.
pub fn conjugate_gradient(
    mut av: impl FnMut(&[f32]) -> Vec<f32>,
    b: &[f32],
    iters: usize,
) -> (Vec<f32>, f64) {
    let mut x = vec![0.0f32; b.len()];
    let mut r = b.to_vec();
    let mut p = b.to_vec();
    let mut rr = f64::from(dot(&r, &r));
    let bb = rr.max(1e-30);
    for _ in 0..iters {
        if rr < 1e-20 {
            break;
        }
        let ap = av(&p);
        let alpha = rr / f64::from(dot(&p, &ap)).max(1e-30);
        for i in 0..x.len() {
            x[i] += (alpha as f32) * p[i];
            r[i] -= (alpha as f32) * ap[i];
        }
        let rr_new = f64::from(dot(&r, &r));
        let beta = rr_new / rr;
        for i in 0..p.len() {
            p[i] = r[i] + (beta as f32) * p[i];
        }
        rr = rr_new;
    }
    (x, (rr / bb).sqrt())
}

/// Policy, value network and value optimiser: the state TRPO updates.
#[derive(Clone)]
pub struct Trpo {
    /// The policy π_θ.
    pub policy: Policy,
    /// The value network V_φ (obs → 1).
    pub value: Mlp,
    /// Adam state of the value network.
    pub value_opt: Adam,
    /// Hyper-parameters.
    pub cfg: TrpoConfig,
}

/// The value network of `cfg` for `obs_dim` observations: `obs_dim`–`policy.value_hidden`–1,
/// the policy's activation.
pub fn value_net(cfg: &Config, obs_dim: usize, rng: &mut impl Rng) -> Mlp {
    let sizes: Vec<usize> = std::iter::once(obs_dim)
        .chain(cfg.policy.value_hidden.iter().copied())
        .chain(std::iter::once(1))
        .collect();
    Mlp::new(&sizes, cfg.policy.activation, 1.0, rng)
}

impl Trpo {
    /// Wraps a policy and value net.
    pub fn new(policy: Policy, value: Mlp, cfg: TrpoConfig) -> Self {
        let value_opt = Adam::new(value.num_params(), cfg.vf_lr);
        Self {
            policy,
            value,
            value_opt,
            cfg,
        }
    }

    /// One TRPO update on `batch` with per-row `rewards`; `norm` is the snapshot the actors used.
    /// The policy step and the value fit run side by side; both are done when it returns.
    pub fn update(
        &mut self,
        batch: &Batch,
        rewards: &[f32],
        norm: &ObsNormalizer,
        rng: &mut impl Rng,
    ) -> TrpoStats {
        let (step, fit) = self.begin_update(batch, rewards, norm, rng);
        // Steps 4–6 move the policy, step 7 the value net; given the advantages and returns
        // neither needs the other, so they run side by side (the actors are waiting for the
        // new weights anyway, and the cores are otherwise idle). Each draws from its own stream.
        let Self {
            policy,
            value,
            value_opt,
            ..
        } = self;
        let (stats, ()) = rayon::join(|| step.run(policy, batch), || fit.run(value, value_opt));
        stats
    }

    /// Steps 1–3 of [`Trpo::update`], and the rest as two independent jobs: the policy step
    /// (4–6) and the value fit (7), each with its stream forked as [`Trpo::update`] forks it.
    /// Running both, in any order or side by side, on `self.policy` and on `self.value` /
    /// `self.value_opt` (or copies of them), gives exactly what [`Trpo::update`] gives.
    pub fn begin_update(
        &self,
        batch: &Batch,
        rewards: &[f32],
        norm: &ObsNormalizer,
        rng: &mut impl Rng,
    ) -> (PolicyStep, ValueFit) {
        let (stats, adv, fit, policy_rng) = self.advantages(batch, rewards, norm, rng);
        let step = PolicyStep {
            stats,
            adv,
            obs: Arc::clone(&fit.obs),
            rng: policy_rng,
            cfg: fit.cfg.clone(),
        };
        (step, fit)
    }

    /// Steps 1–3 and the two forked random streams: statistics so far, advantages, the value
    /// fit's inputs (with its stream), the policy step's stream.
    fn advantages(
        &self,
        batch: &Batch,
        rewards: &[f32],
        norm: &ObsNormalizer,
        rng: &mut impl Rng,
    ) -> (TrpoStats, Vec<f32>, ValueFit, StdRng) {
        let cfg = self.cfg.clone();
        let n = batch.len();
        let od = batch.obs_dim;
        let mut stats = TrpoStats::default();

        // 1. Normalised observations.
        let obs = norm.apply_strided(&batch.obs, od, 0, n);
        let next_obs = norm.apply_strided(&batch.next_obs, od, 0, n);

        // 2. Values and GAE.
        let values = self.value.forward(&obs, n);
        let next_values = self.value.forward(&next_obs, n);
        let (mut adv, returns) = gae(
            batch,
            rewards,
            &values,
            &next_values,
            cfg.gamma,
            cfg.gae_lambda,
        );
        stats.value_loss = mse(&values, &returns);
        stats.explained_variance = explained_variance(&values, &returns);

        // 3. Advantage normalisation.
        if cfg.normalize_advantage && n > 1 {
            let m = adv.iter().map(|&a| f64::from(a)).sum::<f64>() / n as f64;
            let s =
                (adv.iter().map(|&a| (f64::from(a) - m).powi(2)).sum::<f64>() / n as f64).sqrt();
            adv.iter_mut()
                .for_each(|a| *a = ((f64::from(*a) - m) / (s + 1e-8)) as f32);
        }

        let mut fork = || StdRng::from_rng(&mut *rng).expect("StdRng seeds from any Rng");
        let (policy_rng, vf_rng) = (fork(), fork());
        let fit = ValueFit {
            obs: Arc::new(obs),
            obs_dim: od,
            returns,
            rng: vf_rng,
            cfg,
        };
        (stats, adv, fit, policy_rng)
    }
}

/// Steps 4–6 of one update ([`Trpo::begin_update`]): the advantages, the normalised
/// observations and the step's own random stream.
pub struct PolicyStep {
    stats: TrpoStats,
    adv: Vec<f32>,
    obs: Arc<Vec<f32>>,
    rng: StdRng,
    cfg: TrpoConfig,
}

impl PolicyStep {
    /// Moves `policy` by one trust-region step on `batch` (the batch [`Trpo::begin_update`]
    /// was given); the update's statistics.
    pub fn run(mut self, policy: &mut Policy, batch: &Batch) -> TrpoStats {
        policy_step(
            policy,
            &self.cfg,
            batch,
            &self.obs,
            &self.adv,
            &mut self.stats,
            &mut self.rng,
        );
        self.stats
    }
}

/// Step 7 of one update, detached from it: the batch's normalised observations, the GAE
/// returns and the fit's own random stream, owned, so it can run on another thread while the
/// policy steps and the actors collect with the new policy ([`Trpo::begin_update`]).
pub struct ValueFit {
    obs: Arc<Vec<f32>>,
    obs_dim: usize,
    returns: Vec<f32>,
    rng: StdRng,
    cfg: TrpoConfig,
}

impl ValueFit {
    /// Fits `value` (with its optimiser `value_opt`) to the returns: `vf_epochs` passes of
    /// shuffled `vf_minibatch`-row Adam steps.
    pub fn run(mut self, value: &mut Mlp, value_opt: &mut Adam) {
        fit_value(
            value,
            value_opt,
            &self.cfg,
            &self.obs,
            self.obs_dim,
            &self.returns,
            &mut self.rng,
        );
    }

    /// Starts the fit as a job on rayon's pool (its chunks split over the pool as in
    /// [`Trpo::update`]), on copies of `value` and `value_opt`. Run the policy step inside the
    /// pool too (`rayon::scope`), as [`Trpo::update`]'s `rayon::join` does: from a thread
    /// outside it, every chunked call would pay a cross-thread hand-off.
    pub fn spawn(self, value: &Mlp, value_opt: &Adam) -> RunningFit {
        let (mut value, mut opt) = (value.clone(), value_opt.clone());
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        rayon::spawn(move || {
            let t = Instant::now();
            self.run(&mut value, &mut opt);
            // The receiver is gone only if the learner dropped the fit; nothing to hand back.
            let _ = tx.send((value, opt, t.elapsed().as_secs_f64()));
        });
        RunningFit { rx }
    }
}

/// A [`ValueFit`] running on rayon's pool ([`ValueFit::spawn`]).
pub struct RunningFit {
    rx: std::sync::mpsc::Receiver<(Mlp, Adam, f64)>,
}

impl RunningFit {
    /// Waits for the fit: the fitted value net, its optimiser and the fit's wall seconds;
    /// `None` if the job died (a panic).
    ///
    /// Call it from outside rayon's pool (the learner's own thread): inside it, with every
    /// worker waiting here, the fit would never run.
    pub fn join(self) -> Option<(Mlp, Adam, f64)> {
        self.rx.recv().ok()
    }
}

/// Steps 4–6: surrogate gradient, conjugate gradient, trust-region step and line search.
fn policy_step(
    policy: &mut Policy,
    cfg: &TrpoConfig,
    batch: &Batch,
    obs: &[f32],
    adv: &[f32],
    stats: &mut TrpoStats,
    rng: &mut impl Rng,
) {
    let n = batch.len();
    let od = batch.obs_dim;
    // 4. Surrogate gradient at θ_old; the learner recomputes log π_old itself (the actor's
    //    values only check that the batch really is on-policy).
    let old_out = policy.dist_params(obs, n);
    let old_log_std = policy.log_std.clone();
    let old_logp = policy.log_prob_from(&old_out, &batch.actions, n);
    stats.logp_mismatch = old_logp
        .iter()
        .zip(&batch.actor_logp)
        .map(|(a, b)| f64::from((a - b).abs()))
        .fold(0.0, f64::max);
    stats.entropy = f64::from(policy.entropy(obs, n));
    let (l_old, g) = policy.surrogate(obs, &batch.actions, adv, &old_logp, n);
    stats.surrogate_old = l_old;

    // 5. Conjugate gradient with exact Fisher-vector products on a subsample.
    let m = ((n as f64 * cfg.fvp_subsample).ceil() as usize).clamp(1, n);
    let fvp_obs = if m < n {
        let mut idx: Vec<usize> = (0..n).collect();
        idx.shuffle(rng);
        let mut o = Vec::with_capacity(m * od);
        for &i in &idx[..m] {
            o.extend_from_slice(&obs[i * od..(i + 1) * od]);
        }
        o
    } else {
        obs.to_vec()
    };
    //    Every product is at θ_old and these rows, so they share one forward pass.
    let damping = cfg.cg_damping as f32;
    let fisher = policy.fisher(&fvp_obs, m);
    let (x, resid) = conjugate_gradient(|v| damped_fvp(&fisher, v, damping), &g, cfg.cg_iters);
    stats.cg_residual = resid;

    // 6. Scale to the trust region and line-search.
    let fx = damped_fvp(&fisher, &x, damping);
    drop(fisher);
    let shs = 0.5 * f64::from(dot(&x, &fx));
    let theta_old = policy.params();
    if shs.is_finite() && shs > 0.0 {
        let beta = (cfg.max_kl / shs).sqrt();
        let mut frac = 1.0f64;
        let mut candidate = policy.clone();
        for trial in 1..=cfg.line_search_steps {
            stats.line_search_trials = trial;
            let theta: Vec<f32> = theta_old
                .iter()
                .zip(&x)
                .map(|(t, d)| t + (frac * beta) as f32 * d)
                .collect();
            candidate.set_params(&theta).expect("same shape");
            let kl = candidate.kl_from(&old_out, &old_log_std, obs, n);
            let l_new = surrogate_value(&candidate, obs, &batch.actions, adv, &old_logp, n);
            if kl.is_finite() && kl <= cfg.max_kl && l_new > l_old {
                *policy = candidate;
                stats.kl = kl;
                stats.surrogate_new = l_new;
                stats.step_fraction = frac;
                break;
            }
            frac *= cfg.line_search_shrink;
        }
    }
    if stats.step_fraction == 0.0 {
        stats.surrogate_new = l_old;
    }
}

/// Step 7: value regression with Adam on the GAE returns, `vf_epochs` passes of shuffled
/// minibatches.
fn fit_value(
    value: &mut Mlp,
    value_opt: &mut Adam,
    cfg: &TrpoConfig,
    obs: &[f32],
    od: usize,
    returns: &[f32],
    rng: &mut impl Rng,
) {
    let n = returns.len();
    let mut idx: Vec<usize> = (0..n).collect();
    let mb = cfg.vf_minibatch.min(n);
    let mut xb = Vec::with_capacity(mb * od);
    let mut params = value.params();
    for _ in 0..cfg.vf_epochs {
        idx.shuffle(rng);
        for chunk in idx.chunks(mb) {
            xb.clear();
            for &i in chunk {
                xb.extend_from_slice(&obs[i * od..(i + 1) * od]);
            }
            let b = chunk.len();
            // d/dV of mean (V − R)² at each row, from the one forward pass.
            let grads = value.param_grad_with(&xb, b, |r0, pred| {
                pred.iter()
                    .zip(&chunk[r0..])
                    .map(|(&p, &i)| 2.0 * (p - returns[i]) / b as f32)
                    .collect()
            });
            value_opt.step(&mut params, &grads);
            value.set_params(&params).expect("same shape");
        }
    }
}

/// (F + δI)·v.
fn damped_fvp(fisher: &Fisher, v: &[f32], damping: f32) -> Vec<f32> {
    let mut f = fisher.product(v);
    f.iter_mut().zip(v).for_each(|(f, v)| *f += damping * v);
    f
}

/// The surrogate L(θ) alone (no gradient), for the line search.
fn surrogate_value(
    p: &Policy,
    obs: &[f32],
    actions: &[f32],
    adv: &[f32],
    old_logp: &[f32],
    n: usize,
) -> f64 {
    let logp = p.log_prob(obs, actions, n);
    let s: f64 = logp
        .iter()
        .zip(old_logp)
        .zip(adv)
        .map(|((l, o), a)| f64::from((l - o).exp() * a))
        .sum();
    s / n as f64
}

fn mse(pred: &[f32], target: &[f32]) -> f64 {
    pred.iter()
        .zip(target)
        .map(|(p, t)| f64::from(p - t).powi(2))
        .sum::<f64>()
        / pred.len().max(1) as f64
}

fn explained_variance(pred: &[f32], target: &[f32]) -> f64 {
    let n = target.len().max(1) as f64;
    let mt = target.iter().map(|&t| f64::from(t)).sum::<f64>() / n;
    let vt = target
        .iter()
        .map(|&t| (f64::from(t) - mt).powi(2))
        .sum::<f64>()
        / n;
    let resid: Vec<f64> = pred
        .iter()
        .zip(target)
        .map(|(p, t)| f64::from(t - p))
        .collect();
    let mr = resid.iter().sum::<f64>() / n;
    let vr = resid.iter().map(|r| (r - mr).powi(2)).sum::<f64>() / n;
    if vt == 0.0 {
        f64::NAN
    } else {
        1.0 - vr / vt
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rollout::Segment;

    fn batch(term: &[bool], trunc: &[bool], segs: &[(usize, usize)]) -> Batch {
        Batch {
            obs_dim: 1,
            act_dim: 1,
            terminated: term.to_vec(),
            truncated: trunc.to_vec(),
            segments: segs
                .iter()
                .map(|&(start, len)| Segment {
                    start,
                    len,
                    ..Segment::default()
                })
                .collect(),
            ..Batch::default()
        }
    }

    #[test]
    fn gae_bootstraps_on_truncation_only() {
        // Row 1 terminates, row 3 is truncated, row 4 ends the segment mid-episode.
        let b = batch(
            &[false, true, false, false, false],
            &[false, false, false, true, false],
            &[(0, 5)],
        );
        let r = [1.0f32; 5];
        let v = [0.0f32; 5];
        let nv = [10.0f32; 5];
        let (adv, ret) = gae(&b, &r, &v, &nv, 0.5, 1.0);
        // Terminal: no bootstrap.
        assert_eq!(adv[1], 1.0);
        // Truncated: bootstraps from V(final obs) = 10.
        assert_eq!(adv[3], 1.0 + 0.5 * 10.0);
        // Segment end: bootstraps too.
        assert_eq!(adv[4], 6.0);
        // Row 0 chains into row 1 (same episode): δ0 = 1 + 0.5·10, + 0.5·adv1.
        assert_eq!(adv[0], 6.0 + 0.5 * 1.0);
        // Row 2 chains into row 3.
        assert_eq!(adv[2], 6.0 + 0.5 * 6.0);
        assert_eq!(ret, adv);
    }

    #[test]
    fn gae_never_crosses_segments() {
        let b = batch(&[false; 4], &[false; 4], &[(0, 2), (2, 2)]);
        let (adv, _) = gae(&b, &[1.0; 4], &[0.0; 4], &[0.0; 4], 1.0, 1.0);
        assert_eq!(adv, vec![2.0, 1.0, 2.0, 1.0]);
    }

    /// The overlapped schedule (the value fit on a thread of its own beside the policy step,
    /// joined whenever) changes when the fit runs, not what it computes.
    #[test]
    fn a_value_fit_on_its_own_thread_is_update_to_the_bit() {
        let cfg = Config::for_task("pendulum").unwrap();
        let spec = dail_common::env_spec::env_spec("Pendulum-v1").unwrap();
        let mut init = StdRng::seed_from_u64(3);
        let policy = Policy::for_run(&cfg, &spec, &mut init);
        let value = value_net(&cfg, 3, &mut init);
        let mut a = Trpo::new(policy, value, cfg.trpo.clone());
        let mut b = a.clone();
        let n = 700;
        let mut bt = batch(&vec![false; n], &vec![false; n], &[(0, 400), (400, 300)]);
        bt.obs_dim = 3;
        for i in 0..n {
            let x = 0.013 * i as f32;
            bt.obs.extend_from_slice(&[x.cos(), x.sin(), 0.3 * x]);
            bt.next_obs
                .extend_from_slice(&[(x + 0.01).cos(), (x + 0.01).sin(), 0.3 * x]);
            bt.actions.push((3.0 * x).sin());
        }
        bt.actor_logp = a.policy.log_prob(&bt.obs, &bt.actions, n);
        let rewards: Vec<f32> = (0..n).map(|i| ((i % 17) as f32 - 8.0) * 0.1).collect();
        let norm = ObsNormalizer::identity(3);
        for round in 0..3u64 {
            let sa = a.update(&bt, &rewards, &norm, &mut StdRng::seed_from_u64(round));
            let (step, fit) =
                b.begin_update(&bt, &rewards, &norm, &mut StdRng::seed_from_u64(round));
            let thread = fit.spawn(&b.value, &b.value_opt);
            let sb = rayon::scope(|_| step.run(&mut b.policy, &bt));
            let (v, o, secs) = thread.join().unwrap();
            assert!(secs > 0.0);
            b.value = v;
            b.value_opt = o;
            assert_eq!(sa, sb, "round {round}");
            assert!(sa.kl > 0.0, "the policy moved in round {round}");
            assert_eq!(a.policy.params(), b.policy.params(), "round {round}");
            assert_eq!(a.value.params(), b.value.params(), "round {round}");
            assert_eq!(a.value_opt.m, b.value_opt.m);
            assert_eq!(a.value_opt.v, b.value_opt.v);
            assert_eq!(a.value_opt.t, b.value_opt.t);
        }
    }

    #[test]
    fn conjugate_gradient_solves_spd_system() {
        let a = [[4.0f32, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]];
        let b = [1.0f32, 2.0, 3.0];
        let (x, res) = conjugate_gradient(
            |v| {
                (0..3)
                    .map(|i| (0..3).map(|j| a[i][j] * v[j]).sum())
                    .collect()
            },
            &b,
            10,
        );
        assert!(res < 1e-5, "{res}");
        for i in 0..3 {
            let ax: f32 = (0..3).map(|j| a[i][j] * x[j]).sum();
            assert!((ax - b[i]).abs() < 1e-4);
        }
    }
}
