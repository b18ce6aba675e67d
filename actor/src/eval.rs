//! Deterministic evaluation: run a policy's mode (argmax / mean) for a number of episodes, in a
//! given domain (the learner domain of a run), with the success rate where the env reports one.
//!
//! Episode `e` of an evaluation with seed `s` resets from the stream `(s, e)` and (for random
//! actions) draws them from its own stream `(s, e)`, so every episode is a function of
//! `(seed, episode index)` alone: the same wherever and by whom it runs. The actor worker runs
//! the learner's evaluations one episode at a time ([`run_episode`]); `dail eval` runs them in
//! its own process ([`evaluate`], [`evaluate_random`], [`evaluate_adapted`]).

use dail_common::adapted_policy::AdaptedPolicy;
use dail_common::normalizer::ObsNormalizer;
use dail_common::policy::Policy;
use rand::rngs::StdRng;

pub use dail_common::eval_result::{EpisodeOutcome, EvalResult};

use crate::env::{make_env_with, ActionSpace, AdroitDomain, Env};
use crate::error::ActorError;
use crate::seeding::{purpose, stream};

/// An episode counts as a success when the env's per-step success flag
/// ([`crate::env::Env::info_success`]) is set on more than this many of its steps: the D4RL /
/// mj_envs rule for the Adroit tasks ("goal achieved for more than 25 of the 200 steps").
pub const SUCCESS_STEPS: usize = 25;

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
    let outcomes = run_episodes(env_id, domain, 0..episodes, seed, &mut |_, o, a| {
        choose(o, a)
    })?;
    Ok(EvalResult::from_outcomes(&outcomes))
}

/// [`evaluate_with`] with the episodes split into one contiguous group per thread of rayon's
/// pool, each with its own env and its own chooser from `make_choose`; the chooser is told the
/// episode index first. Episodes are independent (each resets from its own stream, and MuJoCo
/// envs reset all their data), so the result is the same for any thread count.
pub fn evaluate_parallel<C>(
    env_id: &str,
    domain: &AdroitDomain,
    episodes: usize,
    seed: u64,
    make_choose: impl Fn() -> C + Sync,
) -> Result<EvalResult, ActorError>
where
    C: FnMut(usize, &[f32], &mut [f32]),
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
    let outcomes: Vec<EpisodeOutcome> = parts.into_iter().flatten().collect();
    Ok(EvalResult::from_outcomes(&outcomes))
}

/// Episodes `range` of an evaluation (see [`evaluate_with`]) on one env.
fn run_episodes(
    env_id: &str,
    domain: &AdroitDomain,
    range: std::ops::Range<usize>,
    seed: u64,
    choose: &mut impl FnMut(usize, &[f32], &mut [f32]),
) -> Result<Vec<EpisodeOutcome>, ActorError> {
    let mut env = make_env_with(env_id, domain)?;
    range
        .map(|e| run_episode(env.as_mut(), seed, e, |o, a| choose(e, o, a)))
        .collect()
}

/// Episode `episode` of an evaluation with seed base `seed`, on `env` (reset here from the
/// stream `(seed, episode)`), `choose(obs, action)` picking each action.
pub fn run_episode(
    env: &mut dyn Env,
    seed: u64,
    episode: usize,
    mut choose: impl FnMut(&[f32], &mut [f32]),
) -> Result<EpisodeOutcome, ActorError> {
    let spec = env.spec();
    let mut obs = vec![0.0f32; spec.obs_dim];
    let mut action = vec![0.0f32; spec.action_space.dim()];
    let mut rng = stream(seed, u64::MAX, purpose::EVAL, episode as u64);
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
    Ok(EpisodeOutcome {
        episode_return: ret,
        length: len,
        success: reports_success.then_some(ok_steps > SUCCESS_STEPS),
    })
}

/// The deterministic chooser of a policy: normalise, then the mode (argmax / mean).
pub fn policy_mode<'a>(
    policy: &'a Policy,
    norm: &'a ObsNormalizer,
) -> impl FnMut(&[f32], &mut [f32]) + 'a {
    let mut nobs = vec![0.0f32; policy.obs_dim()];
    let mut logp = [0.0f32];
    // Deterministic actions draw nothing; `act` only needs a generator to hand.
    let mut dummy = stream(0, u64::MAX, purpose::ACTION, 0);
    move |obs: &[f32], action: &mut [f32]| {
        norm.apply(obs, &mut nobs);
        policy.act(&nobs, 1, true, &mut dummy, action, &mut logp);
    }
}

/// The random control's stream for episode `episode` of an evaluation with seed `seed`.
pub fn random_action_stream(seed: u64, episode: usize) -> StdRng {
    stream(seed, u64::MAX, purpose::EVAL_ACTION, episode as u64)
}

/// A uniformly random action of `space` into `action`.
pub fn random_action(space: &ActionSpace, rng: &mut StdRng, action: &mut [f32]) {
    use rand::Rng;
    match space {
        ActionSpace::Discrete(n) => action[0] = rng.gen_range(0..*n) as f32,
        ActionSpace::Box { low, high } => {
            for (j, a) in action.iter_mut().enumerate() {
                *a = rng.gen_range(low[j]..=high[j]);
            }
        }
    }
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
        let mut mode = policy_mode(policy, norm);
        move |_, obs: &[f32], action: &mut [f32]| mode(obs, action)
    })
}

/// Runs `episodes` episodes of `env_id` in `domain` with GAMA-PA's adapted policy (as
/// [`evaluate`] for a policy).
pub fn evaluate_adapted(
    policy: &AdaptedPolicy,
    env_id: &str,
    domain: &AdroitDomain,
    episodes: usize,
    seed: u64,
) -> Result<EvalResult, ActorError> {
    evaluate_parallel(env_id, domain, episodes, seed, || {
        |_, obs: &[f32], action: &mut [f32]| policy.act(obs, action)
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
    let mut mode = policy_mode(policy, norm);
    let (mut observations, mut actions) = (vec![], vec![]);
    let r = evaluate_with(env_id, domain, 1, seed, |obs, action| {
        mode(obs, action);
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
/// random-policy control), from the same evaluation starts as [`evaluate`]; episode `e` draws
/// its actions from [`random_action_stream`]`(seed, e)`.
pub fn evaluate_random(
    env_id: &str,
    domain: &AdroitDomain,
    episodes: usize,
    seed: u64,
) -> Result<EvalResult, ActorError> {
    let space = crate::env::env_spec(env_id)?.action_space;
    evaluate_parallel(env_id, domain, episodes, seed, || {
        let mut rng: Option<(usize, StdRng)> = None;
        let space = &space;
        move |e, _: &[f32], action: &mut [f32]| {
            if rng.as_ref().is_none_or(|(i, _)| *i != e) {
                rng = Some((e, random_action_stream(seed, e)));
            }
            let (_, r) = rng.as_mut().expect("set above");
            random_action(space, r, action);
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
        let policy = Policy::for_run(&cfg, &spec, &mut rng);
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
        let policy = Policy::for_run(&cfg, &spec, &mut rng);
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
            let policy = Policy::for_run(&cfg, &spec, &mut rng);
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
            let sequential =
                evaluate_with(env_id, &domain, 5, 9, policy_mode(&policy, &norm)).unwrap();
            assert_eq!(one, sequential, "{task}");
        }
    }
}
