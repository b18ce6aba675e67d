//! Expert demonstrations (paper §5.1.1): roll out a trained expert in its own domain with
//! deterministic actions and keep only successful episodes until enough are collected.
//!
//! Success per environment:
//! - **CartPole-v1**: the pole stays up until the 500-step time limit (truncated, never
//!   terminated);
//! - **Acrobot-v1**: the tip reaches the goal height before the 500-step limit (terminated);
//! - **Pendulum-v1** (never terminates): the pendulum is held upright over the final part of
//!   the episode — cos θ ≥ 0.95 (|θ| ≤ 18°) on each of the last 50 of the 200 steps.
//!
//! The stored action is the one the environment applied (Pendulum's torque clipped to
//! [−2, 2]); observations are raw (unnormalised) and `obs[t]` is the observation before
//! `action[t]`.

use dail_common::demos::{DemoMeta, Demos, FORMAT_VERSION};
use dail_common::normalizer::ObsNormalizer;
use dail_common::policy::Policy;

use crate::env::{make_env, ActionSpace};
use crate::error::ActorError;
use crate::seeding::{purpose, stream};

/// Steps at the end of a Pendulum episode that must be upright.
pub const PENDULUM_UPRIGHT_STEPS: usize = 50;
/// Minimum cos θ counted as upright.
pub const PENDULUM_UPRIGHT_COS: f32 = 0.95;

/// The success rule of an environment, in words (stored in the demo metadata).
pub fn success_criterion(env_id: &str) -> &'static str {
    match env_id {
        "CartPole-v1" => "reaches the 500-step time limit without terminating",
        "Acrobot-v1" => "reaches the goal height (terminated) before the 500-step time limit",
        "Pendulum-v1" => "cos(theta) >= 0.95 on each of the last 50 of 200 steps (held upright)",
        _ => "episode return recorded; no success rule",
    }
}

/// Whether an episode (`obs` after each step, the flags of the last step) is a success.
fn is_success(
    env_id: &str,
    next_obs: &[f32],
    obs_dim: usize,
    terminated: bool,
    steps: usize,
) -> bool {
    match env_id {
        "CartPole-v1" => !terminated && steps >= 500,
        "Acrobot-v1" => terminated,
        "Pendulum-v1" => {
            steps >= PENDULUM_UPRIGHT_STEPS
                && (steps - PENDULUM_UPRIGHT_STEPS..steps)
                    .all(|t| next_obs[t * obs_dim] >= PENDULUM_UPRIGHT_COS)
        }
        _ => true,
    }
}

/// Outcome of [`collect`]: the demonstrations and how many episodes were tried.
#[derive(Debug, Clone)]
pub struct Collected {
    /// The successful episodes.
    pub demos: Demos,
    /// Episodes rolled out in total (successes + failures).
    pub attempts: usize,
}

/// Rolls out `policy` deterministically in `env_id` until `episodes` successes (at most
/// `max_attempts` episodes). Fails if too few succeed.
pub fn collect(
    policy: &Policy,
    norm: &ObsNormalizer,
    env_id: &str,
    episodes: usize,
    max_attempts: usize,
    seed: u64,
    source: &str,
) -> Result<Collected, ActorError> {
    let mut env = make_env(env_id)?;
    let spec = env.spec().clone();
    let (od, ad) = (spec.obs_dim, spec.action_space.dim());
    let discrete = match spec.action_space {
        ActionSpace::Discrete(n) => Some(n),
        ActionSpace::Box { .. } => None,
    };
    let mut demos = Demos::new(DemoMeta {
        env_id: env_id.to_string(),
        obs_dim: od,
        act_dim: ad,
        discrete_actions: discrete,
        episodes: 0,
        seed,
        expert_return_mean: 0.0,
        expert_return_std: 0.0,
        success_criterion: success_criterion(env_id).to_string(),
        source: source.to_string(),
        format_version: FORMAT_VERSION,
    });
    let mut dummy = stream(seed, u64::MAX, purpose::ACTION, 0);
    let (mut obs, mut next, mut acts, mut rews) = (vec![], vec![], vec![], vec![]);
    let mut cur = vec![0.0f32; od];
    let mut nobs = vec![0.0f32; od];
    let mut a = vec![0.0f32; ad];
    let mut lp = [0.0f32];
    let mut attempts = 0;
    while demos.episodes() < episodes && attempts < max_attempts {
        let mut rng = stream(seed, u64::MAX - 7, purpose::EVAL, attempts as u64);
        attempts += 1;
        env.reset(&mut rng, &mut cur);
        obs.clear();
        next.clear();
        acts.clear();
        rews.clear();
        let (terminated, steps) = loop {
            norm.apply(&cur, &mut nobs);
            policy.act(&nobs, 1, true, &mut dummy, &mut a, &mut lp);
            if let ActionSpace::Box { low, high } = &spec.action_space {
                for (j, x) in a.iter_mut().enumerate() {
                    *x = x.clamp(low[j], high[j]);
                }
            }
            obs.extend_from_slice(&cur);
            acts.extend_from_slice(&a);
            let s = env.step(&a, &mut cur)?;
            next.extend_from_slice(&cur);
            rews.push(s.reward as f32);
            if s.terminated || s.truncated {
                break (s.terminated, rews.len());
            }
        };
        if is_success(env_id, &next, od, terminated, steps) {
            demos.push_episode(&obs, &acts, &rews);
        }
    }
    if demos.episodes() < episodes {
        return Err(ActorError::Demos(format!(
            "only {} of {attempts} expert episodes in {env_id} met the success rule ({}); {episodes} needed — train the expert longer",
            demos.episodes(),
            success_criterion(env_id)
        )));
    }
    let n = demos.episodes();
    let returns: Vec<f64> = (0..n).map(|i| demos.episode_return(i)).collect();
    let mean = returns.iter().sum::<f64>() / n as f64;
    demos.meta.expert_return_mean = mean;
    demos.meta.expert_return_std =
        (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
    Ok(Collected { demos, attempts })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn success_rules() {
        assert!(is_success("CartPole-v1", &[], 4, false, 500));
        assert!(!is_success("CartPole-v1", &[], 4, true, 120));
        assert!(is_success("Acrobot-v1", &[], 6, true, 80));
        assert!(!is_success("Acrobot-v1", &[], 6, false, 500));
        let mut up = vec![0.0f32; 200 * 3];
        for t in 150..200 {
            up[t * 3] = 0.99;
        }
        assert!(is_success("Pendulum-v1", &up, 3, false, 200));
        up[199 * 3] = 0.5;
        assert!(!is_success("Pendulum-v1", &up, 3, false, 200));
    }
}
