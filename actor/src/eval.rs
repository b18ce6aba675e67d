//! Deterministic evaluation: run a policy's mode (argmax / mean) for a number of episodes, in a
//! given domain (the learner domain of a run), with the success rate where the env reports one.

use dail_common::normalizer::ObsNormalizer;
use dail_common::policy::Policy;
use serde::{Deserialize, Serialize};

use crate::env::{make_env_with, ActionSpace, AdroitDomain};
use crate::error::ActorError;
use crate::seeding::{purpose, stream};

/// An episode counts as a success when the env's per-step success flag
/// ([`crate::env::Env::info_success`]) is set on more than this many of its steps: the D4RL /
/// mj_envs rule for the Adroit tasks ("goal achieved for more than 25 of the 200 steps").
pub const SUCCESS_STEPS: usize = 25;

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
    /// Fraction of successful episodes (more than [`SUCCESS_STEPS`] steps with the success flag);
    /// `None` for envs without a success flag (the classic-control ones).
    #[serde(default)]
    pub success_rate: Option<f64>,
    /// Every episode's success flag (`None` as for `success_rate`).
    #[serde(default)]
    pub successes: Option<Vec<bool>>,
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
            success_rate: None,
            successes: None,
        }
    }

    /// Summarises episode outcomes in order; success flags are kept if every episode has one.
    fn from_outcomes(outcomes: Vec<Outcome>) -> Self {
        let returns = outcomes.iter().map(|o| o.0).collect();
        let lengths = outcomes.iter().map(|o| o.1).collect();
        let r = Self::from_episodes(returns, lengths);
        match outcomes.iter().map(|o| o.2).collect::<Option<Vec<bool>>>() {
            Some(s) if !s.is_empty() => r.with_successes(s),
            _ => r,
        }
    }

    /// Adds every episode's success flag (one per episode).
    pub fn with_successes(mut self, successes: Vec<bool>) -> Self {
        debug_assert_eq!(successes.len(), self.episodes);
        let n = successes.len().max(1) as f64;
        self.success_rate = Some(successes.iter().filter(|&&s| s).count() as f64 / n);
        self.successes = Some(successes);
        self
    }
}

/// Runs `episodes` episodes of `env_id` in `domain`, `choose(obs, action)` picking each action
/// (for policies that are not a [`Policy`], e.g. GAMA-PA's composition of maps).
/// Episode `e` resets from the evaluation stream `(seed, e)`, so two evaluations with the same
/// seed see the same starts.
pub fn evaluate_with(
    env_id: &str,
    domain: &AdroitDomain,
    episodes: usize,
    seed: u64,
    mut choose: impl FnMut(&[f32], &mut [f32]),
) -> Result<EvalResult, ActorError> {
    let outcomes = run_episodes(env_id, domain, 0..episodes, seed, &mut choose)?;
    Ok(EvalResult::from_outcomes(outcomes))
}

/// [`evaluate_with`] with the episodes split into one contiguous group per thread of rayon's
/// pool, each with its own env and its own chooser from `make_choose`. Episodes are
/// independent (each resets from its own stream, and MuJoCo envs reset all their data), so the
/// result is the same for any thread count.
pub fn evaluate_parallel<C>(
    env_id: &str,
    domain: &AdroitDomain,
    episodes: usize,
    seed: u64,
    make_choose: impl Fn() -> C + Sync,
) -> Result<EvalResult, ActorError>
where
    C: FnMut(&[f32], &mut [f32]),
{
    use rayon::prelude::*;
    let groups = rayon::current_num_threads().clamp(1, episodes.max(1));
    let per = episodes.div_ceil(groups);
    let parts = (0..groups)
        .into_par_iter()
        .map(|g| {
            let range = (g * per).min(episodes)..((g + 1) * per).min(episodes);
            run_episodes(env_id, domain, range, seed, &mut make_choose())
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(EvalResult::from_outcomes(
        parts.into_iter().flatten().collect(),
    ))
}

/// One episode's return, length and (for envs that report it) success.
type Outcome = (f64, usize, Option<bool>);

/// Episodes `range` of an evaluation (see [`evaluate_with`]) on one env.
fn run_episodes(
    env_id: &str,
    domain: &AdroitDomain,
    range: std::ops::Range<usize>,
    seed: u64,
    choose: &mut impl FnMut(&[f32], &mut [f32]),
) -> Result<Vec<Outcome>, ActorError> {
    let mut env = make_env_with(env_id, domain)?;
    let spec = env.spec().clone();
    let mut obs = vec![0.0f32; spec.obs_dim];
    let mut action = vec![0.0f32; spec.action_space.dim()];
    let mut out = Vec::with_capacity(range.len());
    for e in range {
        let mut rng = stream(seed, u64::MAX, purpose::EVAL, e as u64);
        env.reset(&mut rng, &mut obs);
        let (mut ret, mut len, mut ok_steps) = (0.0, 0, 0);
        let mut reports_success = false;
        loop {
            choose(&obs, &mut action);
            let step = env.step(&action, &mut obs)?;
            ret += step.reward;
            len += 1;
            if let Some(ok) = env.info_success() {
                reports_success = true;
                ok_steps += usize::from(ok);
            }
            if step.terminated || step.truncated {
                break;
            }
        }
        out.push((
            ret,
            len,
            reports_success.then_some(ok_steps > SUCCESS_STEPS),
        ));
    }
    Ok(out)
}

/// Runs `episodes` episodes of `env_id` in `domain` with deterministic actions (argmax / mean).
pub fn evaluate(
    policy: &Policy,
    norm: &ObsNormalizer,
    env_id: &str,
    domain: &AdroitDomain,
    episodes: usize,
    seed: u64,
) -> Result<EvalResult, ActorError> {
    evaluate_parallel(env_id, domain, episodes, seed, || {
        let mut nobs = vec![0.0f32; policy.obs_dim()];
        let mut logp = [0.0f32];
        // Deterministic actions draw nothing; `act` only needs a generator to hand.
        let mut dummy = stream(seed, u64::MAX, purpose::ACTION, 0);
        move |obs: &[f32], action: &mut [f32]| {
            norm.apply(obs, &mut nobs);
            policy.act(&nobs, 1, true, &mut dummy, action, &mut logp);
        }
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
    domain: &AdroitDomain,
    seed: u64,
) -> Result<Trace, ActorError> {
    let mut nobs = vec![0.0f32; policy.obs_dim()];
    let mut logp = [0.0f32];
    let mut dummy = stream(seed, u64::MAX, purpose::ACTION, 0);
    let (mut observations, mut actions) = (vec![], vec![]);
    let r = evaluate_with(env_id, domain, 1, seed, |obs, action| {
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

/// Runs `episodes` episodes of `env_id` in `domain` with uniformly random actions (the
/// random-policy control), from the same evaluation starts as [`evaluate`].
pub fn evaluate_random(
    env_id: &str,
    domain: &AdroitDomain,
    episodes: usize,
    seed: u64,
) -> Result<EvalResult, ActorError> {
    use rand::Rng;
    let space = crate::env::env_spec(env_id)?.action_space;
    let mut act_rng = stream(seed, u64::MAX, purpose::ACTION, 1);
    evaluate_with(env_id, domain, episodes, seed, |_, action| match &space {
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
        let nominal = AdroitDomain::NOMINAL;
        let t = trace(&policy, &norm, "Pendulum-v1", &nominal, 7).unwrap();
        let e = evaluate(&policy, &norm, "Pendulum-v1", &nominal, 1, 7).unwrap();
        assert_eq!(e.success_rate, None, "Pendulum has no success flag");
        assert_eq!(t.episode_return, e.mean);
        assert_eq!(t.observations.len(), e.lengths[0]);
        assert_eq!(t.actions.len(), e.lengths[0]);
        assert_eq!(t.observations[0].len(), 3);
        assert_eq!(t.actions[0].len(), 1);
    }

    /// The Adroit tasks report a success rate; a do-nothing policy never opens the door, and
    /// the evaluation runs in the domain it is given (the friction changes the returns).
    #[test]
    fn adroit_evaluations_report_success_in_their_domain() {
        let cfg = dail_common::config::Config::for_task("door").unwrap();
        let spec = crate::env::env_spec("AdroitHandDoor-v1").unwrap();
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let policy = crate::policy_for(&cfg, &spec, &mut rng);
        let norm = ObsNormalizer::identity(spec.obs_dim);
        let nominal = evaluate(&policy, &norm, spec.id, &AdroitDomain::NOMINAL, 2, 1).unwrap();
        assert_eq!(nominal.success_rate, Some(0.0));
        assert_eq!(nominal.successes, Some(vec![false, false]));
        assert_eq!(nominal.lengths, [200, 200]);
        let r = evaluate_random(spec.id, &crate::learner_domain(&cfg), 2, 1).unwrap();
        assert_eq!(r.success_rate, Some(0.0));
        let shifted = evaluate(&policy, &norm, spec.id, &crate::learner_domain(&cfg), 2, 1);
        assert!(shifted.unwrap().success_rate.is_some());
    }

    /// Episodes run in groups on rayon's threads; the result must not depend on how many, and
    /// must equal the one-env sequential run (for classic control and for MuJoCo, whose reset
    /// clears all solver state).
    #[test]
    fn parallel_evaluation_does_not_depend_on_the_thread_count() {
        for task in ["acrobot", "door"] {
            let cfg = dail_common::config::Config::for_task(task).unwrap();
            let env_id = dail_common::config::task(task).unwrap().learner_env;
            let spec = crate::env::env_spec(env_id).unwrap();
            let mut rng = rand::rngs::StdRng::seed_from_u64(4);
            let policy = crate::policy_for(&cfg, &spec, &mut rng);
            let norm = ObsNormalizer::identity(spec.obs_dim);
            let domain = crate::learner_domain(&cfg);
            let run = |threads: usize| {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                pool.install(|| evaluate(&policy, &norm, env_id, &domain, 5, 9).unwrap())
            };
            let one = run(1);
            assert_eq!(one.episodes, 5);
            assert_eq!(one, run(2), "{task}");
            assert_eq!(one, run(4), "{task}");
            let mut nobs = vec![0.0f32; spec.obs_dim];
            let mut dummy = stream(9, u64::MAX, purpose::ACTION, 0);
            let sequential = evaluate_with(env_id, &domain, 5, 9, |obs, action| {
                norm.apply(obs, &mut nobs);
                policy.act(&nobs, 1, true, &mut dummy, action, &mut [0.0]);
            })
            .unwrap();
            assert_eq!(one, sequential, "{task}");
        }
    }

    #[test]
    fn success_rate_counts_episodes() {
        let r = EvalResult::from_episodes(vec![1.0, 2.0, 3.0, 4.0], vec![200; 4])
            .with_successes(vec![true, false, true, true]);
        assert_eq!(r.success_rate, Some(0.75));
    }
}
