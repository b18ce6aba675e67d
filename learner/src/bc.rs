//! Behavioural cloning (Pomerleau 1989): maximise the log-likelihood of demonstrated actions
//! under the policy, by Adam on minibatches. Observations are normalised with the demos' own
//! statistics, which become the policy's normaliser.

use dail_common::config::{BcConfig, PolicyConfig};
use dail_common::nn::Adam;
use dail_common::normalizer::{ObsNormalizer, RunningMeanStd};
use dail_common::policy::Policy;
use rand::seq::SliceRandom;
use rand::Rng;

/// Result of [`train`].
#[derive(Debug, Clone, PartialEq)]
pub struct BcResult {
    /// Normaliser the trained policy expects.
    pub norm: ObsNormalizer,
    /// The demonstrations' running statistics behind `norm` (a run that goes on training keeps
    /// updating them, so the normaliser does not jump away from what the policy learned on).
    pub rms: RunningMeanStd,
    /// Mean log-likelihood of the demo actions after each epoch.
    pub log_likelihood: Vec<f64>,
}

/// Trains `policy` in place on `(rows_obs, actions)` rows (`rows × obs_dim`, `rows × act_dim`);
/// `obs` says whether and how observations are normalised.
pub fn train(
    policy: &mut Policy,
    rows_obs: &[f32],
    actions: &[f32],
    rows: usize,
    cfg: &BcConfig,
    obs: &PolicyConfig,
    rng: &mut impl Rng,
) -> BcResult {
    let od = policy.obs_dim();
    let ad = policy.head.act_dim();
    let mut rms = RunningMeanStd::new(od);
    rms.update_strided(rows_obs, od, rows);
    let norm = rms.snapshot(obs.obs_clip, obs.normalize_obs);
    let x = norm.apply_strided(rows_obs, od, 0, rows);
    let mut params = policy.params();
    let mut opt = Adam::new(params.len(), cfg.lr);
    let mut idx: Vec<usize> = (0..rows).collect();
    let mb = cfg.minibatch.min(rows).max(1);
    let (mut xb, mut ab) = (Vec::with_capacity(mb * od), Vec::with_capacity(mb * ad));
    let mut curve = Vec::with_capacity(cfg.epochs);
    for _ in 0..cfg.epochs {
        idx.shuffle(rng);
        for chunk in idx.chunks(mb) {
            xb.clear();
            ab.clear();
            for &i in chunk {
                xb.extend_from_slice(&x[i * od..(i + 1) * od]);
                ab.extend_from_slice(&actions[i * ad..(i + 1) * ad]);
            }
            let b = chunk.len();
            // ∇ mean log π(a|s) is the surrogate gradient at ratio 1 with unit advantages.
            let logp = policy.log_prob(&xb, &ab, b);
            let ones = vec![1.0f32; b];
            let (_, g) = policy.surrogate(&xb, &ab, &ones, &logp, b);
            let neg: Vec<f32> = g.iter().map(|v| -v).collect();
            opt.step(&mut params, &neg);
            policy.set_params(&params).expect("same shape");
        }
        let ll = policy.log_prob(&x, actions, rows);
        curve.push(ll.iter().map(|&v| f64::from(v)).sum::<f64>() / rows as f64);
    }
    BcResult {
        norm,
        rms,
        log_likelihood: curve,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dail_common::nn::Activation;
    use dail_common::policy::ActionHead;
    use rand::SeedableRng;

    #[test]
    fn bc_fits_a_deterministic_discrete_rule() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(0);
        let rows = 256;
        let obs: Vec<f32> = (0..rows * 2).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let actions: Vec<f32> = (0..rows)
            .map(|i| f32::from(u8::from(obs[2 * i] > 0.0)))
            .collect();
        let mut p = Policy::new(
            2,
            ActionHead::Categorical { n: 2 },
            &[16],
            Activation::Tanh,
            0.0,
            &mut rng,
        );
        let cfg = BcConfig {
            epochs: 60,
            lr: 3e-3,
            minibatch: 64,
            ..BcConfig::default()
        };
        let r = train(
            &mut p,
            &obs,
            &actions,
            rows,
            &cfg,
            &PolicyConfig::default(),
            &mut rng,
        );
        assert!(r.log_likelihood.last().unwrap() > &r.log_likelihood[0]);
        let x = r.norm.apply_strided(&obs, 2, 0, rows);
        let mut a = vec![0.0; rows];
        let mut lp = vec![0.0; rows];
        p.act(&x, rows, true, &mut rng, &mut a, &mut lp);
        let acc = a.iter().zip(&actions).filter(|(x, y)| x == y).count() as f64 / rows as f64;
        assert!(acc > 0.95, "accuracy {acc}");
    }
}
