//! Deterministic evaluation: run a policy's mode (argmax / mean) for a number of episodes.

use dail_common::normalizer::ObsNormalizer;
use dail_common::policy::Policy;
use serde::{Deserialize, Serialize};

use crate::env::{make_env, ActionSpace};
use crate::error::ActorError;
use crate::seeding::{purpose, stream};

/// Returns and lengths of evaluation episodes, with summary statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalResult {
    /// Mean episodic return.
    pub mean: f64,
    /// Population standard deviation of the episodic return.
    pub std: f64,
    /// Number of episodes.
    pub episodes: usize,
    /// Every episode's return.
    pub returns: Vec<f64>,
    /// Every episode's length.
    pub lengths: Vec<usize>,
}

impl EvalResult {
    /// Summarises a list of (return, length) pairs.
    pub fn from_episodes(returns: Vec<f64>, lengths: Vec<usize>) -> Self {
        let n = returns.len().max(1) as f64;
        let mean = returns.iter().sum::<f64>() / n;
        let std = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
        Self {
            mean,
            std,
            episodes: returns.len(),
            returns,
            lengths,
        }
    }
}

/// Runs `episodes` episodes of `env_id`, `choose(obs, action)` picking each action. Episode `e`
/// resets from the evaluation stream `(seed, e)`, so two evaluations with the same seed see the
/// same starts.
fn run_episodes(
    env_id: &str,
    episodes: usize,
    seed: u64,
    mut choose: impl FnMut(&[f32], &mut [f32]),
) -> Result<EvalResult, ActorError> {
    let mut env = make_env(env_id)?;
    let spec = env.spec().clone();
    let mut obs = vec![0.0f32; spec.obs_dim];
    let mut action = vec![0.0f32; spec.action_space.dim()];
    let (mut returns, mut lengths) = (Vec::with_capacity(episodes), Vec::with_capacity(episodes));
    for e in 0..episodes {
        let mut rng = stream(seed, u64::MAX, purpose::EVAL, e as u64);
        env.reset(&mut rng, &mut obs);
        let (mut ret, mut len) = (0.0, 0);
        loop {
            choose(&obs, &mut action);
            let step = env.step(&action, &mut obs)?;
            ret += step.reward;
            len += 1;
            if step.terminated || step.truncated {
                break;
            }
        }
        returns.push(ret);
        lengths.push(len);
    }
    Ok(EvalResult::from_episodes(returns, lengths))
}

/// Runs `episodes` episodes of `env_id` with deterministic actions (argmax / mean).
pub fn evaluate(
    policy: &Policy,
    norm: &ObsNormalizer,
    env_id: &str,
    episodes: usize,
    seed: u64,
) -> Result<EvalResult, ActorError> {
    let mut nobs = vec![0.0f32; policy.obs_dim()];
    let mut logp = [0.0f32];
    let mut dummy = stream(seed, u64::MAX, purpose::ACTION, 0);
    run_episodes(env_id, episodes, seed, |obs, action| {
        norm.apply(obs, &mut nobs);
        policy.act(&nobs, 1, true, &mut dummy, action, &mut logp);
    })
}

/// One episode step by step: the observation each action was taken on, and the action.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// Observation at each step (before the action).
    pub observations: Vec<Vec<f32>>,
    /// Action taken at each step (a discrete action is its index).
    pub actions: Vec<Vec<f32>>,
    /// The episode's return.
    pub episode_return: f64,
}

/// The first episode [`evaluate`] with the same `seed` runs, recorded step by step
/// (`dail plot --trace`).
pub fn trace(
    policy: &Policy,
    norm: &ObsNormalizer,
    env_id: &str,
    seed: u64,
) -> Result<Trace, ActorError> {
    let mut nobs = vec![0.0f32; policy.obs_dim()];
    let mut logp = [0.0f32];
    let mut dummy = stream(seed, u64::MAX, purpose::ACTION, 0);
    let (mut observations, mut actions) = (vec![], vec![]);
    let r = run_episodes(env_id, 1, seed, |obs, action| {
        norm.apply(obs, &mut nobs);
        policy.act(&nobs, 1, true, &mut dummy, action, &mut logp);
        observations.push(obs.to_vec());
        actions.push(action.to_vec());
    })?;
    Ok(Trace {
        observations,
        actions,
        episode_return: r.mean,
    })
}

/// Runs `episodes` episodes of `env_id` with uniformly random actions (the random-policy
/// control), from the same evaluation starts as [`evaluate`].
pub fn evaluate_random(env_id: &str, episodes: usize, seed: u64) -> Result<EvalResult, ActorError> {
    use rand::Rng;
    let space = make_env(env_id)?.spec().action_space.clone();
    let mut act_rng = stream(seed, u64::MAX, purpose::ACTION, 1);
    run_episodes(env_id, episodes, seed, |_, action| match &space {
        ActionSpace::Discrete(n) => action[0] = act_rng.gen_range(0..*n) as f32,
        ActionSpace::Box { low, high } => {
            for (j, a) in action.iter_mut().enumerate() {
                *a = act_rng.gen_range(low[j]..=high[j]);
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn trace_is_the_first_evaluation_episode() {
        let cfg = dail_common::config::Config::for_task("pendulum").unwrap();
        let spec = crate::env::env_spec("Pendulum-v1").unwrap();
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let policy = crate::policy_for(&cfg, &spec, &mut rng);
        let norm = ObsNormalizer::identity(spec.obs_dim);
        let t = trace(&policy, &norm, "Pendulum-v1", 7).unwrap();
        let e = evaluate(&policy, &norm, "Pendulum-v1", 1, 7).unwrap();
        assert_eq!(t.episode_return, e.mean);
        assert_eq!(t.observations.len(), e.lengths[0]);
        assert_eq!(t.actions.len(), e.lengths[0]);
        assert_eq!(t.observations[0].len(), 3);
        assert_eq!(t.actions[0].len(), 1);
    }
}
