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
