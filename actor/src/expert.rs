//! Expert demonstrations (paper §5.1.1): roll out a trained expert in its own domain with
//! deterministic actions and keep only successful episodes until enough are collected
//! ([`collect`] for a policy trained here, [`collect_dapg`] for a DAPG expert policy), or
//! re-simulate recorded human demonstrations ([`door_human`]).
//!
//! Success per environment:
//! - **CartPole-v1**: the pole stays up until the 500-step time limit (truncated, never
//!   terminated);
//! - **Acrobot-v1**: the tip reaches the goal height before the 500-step limit (terminated);
//! - **Pendulum-v1** (never terminates): the pendulum is held upright over the final part of
//!   the episode — cos θ ≥ 0.95 (|θ| ≤ 18°) on each of the last 50 of the 200 steps;
//! - **AdroitHandDoor-v1 / AdroitHandHammer-v1** (never terminate): the D4RL rule, the env's
//!   success flag (door hinge ≥ 1.35 rad; nail within 0.01 m of the goal) on more than 25 of
//!   the 200 steps ([`crate::eval::SUCCESS_STEPS`]);
//! - **dm_control pendulum and cart-pole swing-up** (1000 steps, never terminate, reward in
//!   [0, 1] per step): the goal is held at the end — a mean reward of at least
//!   [`DMC_SUCCESS_MEAN_REWARD`] over the last [`DMC_SUCCESS_STEPS`] steps (the pendulum upright
//!   within 30°; the pole upright, the cart centred);
//! - **dm_control acrobot swing-up**: the tip reaches the target, as Acrobot-v1's rule asks of
//!   its goal height — a reward of 1 (the tip within the target's 0.2 m radius) on at least one
//!   step. Holding it there is more than TRPO learns in the default budget (issue 16's table).
//!
//! The stored action is the one the environment applied (Pendulum's torque clipped to
//! [−2, 2], Adroit actions to [−1, 1]); observations are raw (unnormalised) and `obs[t]` is the
//! observation before `action[t]`.

use dail_common::dapg::{DapgPolicy, DoorHumanDemos};
use dail_common::demos::{DemoMeta, Demos, FORMAT_VERSION};
use dail_common::normalizer::ObsNormalizer;
use dail_common::policy::Policy;

use crate::env::{make_env_with, ActionSpace, AdroitDomain, EnvSpec};
use crate::error::ActorError;
use crate::eval::SUCCESS_STEPS;
use crate::seeding::{purpose, stream};

/// Why expert demonstrations could not be collected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExpertError {
    /// Too few rollouts met the env's success rule.
    #[error(
        "only {succeeded} of {attempts} expert episodes in {env} met the success rule ({rule}); \
         {needed} needed{hint}"
    )]
    TooFewSuccesses {
        /// The environment.
        env: String,
        /// Episodes kept.
        succeeded: usize,
        /// Episodes rolled out.
        attempts: usize,
        /// Episodes asked for.
        needed: usize,
        /// The success rule.
        rule: String,
        /// What to do about it (may be empty).
        hint: &'static str,
    },
    /// A policy or recorded demonstrations have other dimensions than the env.
    #[error("{what} has {} observations and {} actions, {env} {} and {}", got.0, got.1, want.0, want.1)]
    Shape {
        /// What does not fit.
        what: &'static str,
        /// Its observation and action dimensions.
        got: (usize, usize),
        /// The environment.
        env: String,
        /// The env's observation and action dimensions.
        want: (usize, usize),
    },
    /// More demonstrations asked for than the file holds.
    #[error("{asked} demonstrations asked for, the file holds {held}")]
    TooFewDemos {
        /// Demonstrations asked for.
        asked: usize,
        /// Demonstrations in the file.
        held: usize,
    },
}

/// Steps at the end of a Pendulum episode that must be upright.
pub const PENDULUM_UPRIGHT_STEPS: usize = 50;
/// Minimum cos θ counted as upright.
pub const PENDULUM_UPRIGHT_COS: f32 = 0.95;

/// Steps at the end of a dm_control swing-up episode over which the mean reward is taken.
pub const DMC_SUCCESS_STEPS: usize = 100;
/// Mean reward over the last [`DMC_SUCCESS_STEPS`] steps that counts as holding the goal.
pub const DMC_SUCCESS_MEAN_REWARD: f32 = 0.7;

/// The success rule of an environment, in words (stored in the demo metadata).
pub fn success_criterion(env_id: &str) -> &'static str {
    match env_id {
        "CartPole-v1" => "reaches the 500-step time limit without terminating",
        "Acrobot-v1" => "reaches the goal height (terminated) before the 500-step time limit",
        "Pendulum-v1" => "cos(theta) >= 0.95 on each of the last 50 of 200 steps (held upright)",
        "AdroitHandDoor-v1" => {
            "D4RL: the success flag (door hinge >= 1.35 rad) on more than 25 of the 200 steps"
        }
        "AdroitHandHammer-v1" => {
            "D4RL: the success flag (nail within 0.01 m of the goal) on more than 25 of the 200 steps"
        }
        "dm_control/acrobot-swingup-v0" => {
            "the tip reaches the target (reward 1, within its 0.2 m radius) on at least one step"
        }
        id if id.starts_with("dm_control/") => {
            "mean reward >= 0.7 over the last 100 of 1000 steps (the goal held at the end)"
        }
        _ => "episode return recorded; no success rule",
    }
}

/// Whether an episode (`obs` after each step, every step's reward, the flags of the last step,
/// the number of steps with the env's success flag where it has one) is a success.
fn is_success(
    env_id: &str,
    next_obs: &[f32],
    obs_dim: usize,
    rewards: &[f32],
    terminated: bool,
    success_steps: Option<usize>,
) -> bool {
    let steps = rewards.len();
    match env_id {
        "CartPole-v1" => !terminated && steps >= 500,
        "Acrobot-v1" => terminated,
        "Pendulum-v1" => {
            steps >= PENDULUM_UPRIGHT_STEPS
                && (steps - PENDULUM_UPRIGHT_STEPS..steps)
                    .all(|t| next_obs[t * obs_dim] >= PENDULUM_UPRIGHT_COS)
        }
        "dm_control/acrobot-swingup-v0" => rewards.iter().any(|&r| r >= 1.0),
        id if id.starts_with("dm_control/") => {
            steps >= DMC_SUCCESS_STEPS
                && rewards[steps - DMC_SUCCESS_STEPS..]
                    .iter()
                    .map(|&x| f64::from(x))
                    .sum::<f64>()
                    / DMC_SUCCESS_STEPS as f64
                    >= f64::from(DMC_SUCCESS_MEAN_REWARD)
        }
        _ => success_steps.is_none_or(|n| n > SUCCESS_STEPS),
    }
}

/// The metadata of a new demonstration set of `spec` (returns filled in by [`finish`]).
fn new_demos(spec: &EnvSpec, seed: u64, criterion: &str, source: &str) -> Demos {
    Demos::new(DemoMeta {
        env_id: spec.id.to_string(),
        obs_dim: spec.obs_dim,
        act_dim: spec.action_space.dim(),
        discrete_actions: match spec.action_space {
            ActionSpace::Discrete(n) => Some(n),
            ActionSpace::Box { .. } => None,
        },
        episodes: 0,
        seed,
        expert_return_mean: 0.0,
        expert_return_std: 0.0,
        success_criterion: criterion.to_string(),
        source: source.to_string(),
        format_version: FORMAT_VERSION,
    })
}

/// Fills in the return statistics of the metadata.
fn finish(demos: &mut Demos) {
    let n = demos.episodes();
    let returns: Vec<f64> = (0..n).map(|i| demos.episode_return(i)).collect();
    let mean = returns.iter().sum::<f64>() / n.max(1) as f64;
    demos.meta.expert_return_mean = mean;
    demos.meta.expert_return_std =
        (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n.max(1) as f64).sqrt();
}

/// Outcome of [`collect`]: the demonstrations and how many episodes were tried.
#[derive(Debug, Clone)]
pub struct Collected {
    /// The successful episodes.
    pub demos: Demos,
    /// Episodes rolled out in total (successes + failures).
    pub attempts: usize,
}

/// Rolls out `policy` deterministically in `env_id` (nominal domain) until `episodes`
/// successes (at most `max_attempts` episodes). Fails if too few succeed.
pub fn collect(
    policy: &Policy,
    norm: &ObsNormalizer,
    env_id: &str,
    episodes: usize,
    max_attempts: usize,
    seed: u64,
    source: &str,
) -> Result<Collected, ActorError> {
    let mut dummy = stream(seed, u64::MAX, purpose::ACTION, 0);
    let mut nobs = vec![0.0f32; policy.obs_dim()];
    let mut lp = [0.0f32];
    let choose = |obs: &[f32], a: &mut [f32]| {
        norm.apply(obs, &mut nobs);
        policy.act(&nobs, 1, true, &mut dummy, a, &mut lp);
    };
    let c = collect_with(
        env_id,
        &AdroitDomain::NOMINAL,
        episodes,
        max_attempts,
        seed,
        source,
        Keep::Successes,
        choose,
    );
    c.map_err(|e| match e {
        ActorError::Demos(ExpertError::TooFewSuccesses {
            env,
            succeeded,
            attempts,
            needed,
            rule,
            ..
        }) => ActorError::Demos(ExpertError::TooFewSuccesses {
            env,
            succeeded,
            attempts,
            needed,
            rule,
            hint: " — train the expert longer",
        }),
        other => other,
    })
}

/// The hand-made expert [`collect_scripted`] rolls out in `env_id`, in words (a demo file's
/// source names it); `None` where there is none.
pub fn scripted_expert(env_id: &str) -> Option<&'static str> {
    match env_id {
        crate::env::dmc::pendulum::ID => Some(
            "the hand-made swing-up controller (energy pumping, then a PD catch; dail-actor's \
             swingup_controller)",
        ),
        crate::env::dmc::acrobot::ID => Some(
            "predictive sampling on the env's own simulator with an LQR catch; dail-actor's \
             acrobot_planner",
        ),
        _ => None,
    }
}

/// Rolls out a hand-made expert until `episodes` successes (at most `max_attempts`): the
/// swing-up controller ([`crate::swingup_controller`]) in dm_control's pendulum swing-up, the
/// planner ([`crate::acrobot_planner`], its noise from a stream of `seed`) in the acrobot's.
pub fn collect_scripted(
    env_id: &str,
    episodes: usize,
    max_attempts: usize,
    seed: u64,
    source: &str,
) -> Result<Collected, ActorError> {
    let run = |choose: &mut dyn FnMut(&[f32], &mut [f32])| {
        collect_with(
            env_id,
            &AdroitDomain::NOMINAL,
            episodes,
            max_attempts,
            seed,
            source,
            Keep::Successes,
            choose,
        )
    };
    match env_id {
        crate::env::dmc::pendulum::ID => run(&mut |obs, a| {
            a[0] = crate::swingup_controller::pendulum_swingup_action(obs);
        }),
        crate::env::dmc::acrobot::ID => {
            let rng = stream(seed, u64::MAX - 9, purpose::ACTION, 0);
            let mut planner = crate::acrobot_planner::AcrobotPlanner::new(rng)?;
            let mut failed = None;
            let c = run(&mut |obs, a| match planner.act(obs) {
                Ok(u) => a[0] = u,
                Err(e) => {
                    a[0] = 0.0;
                    failed.get_or_insert(e);
                }
            });
            match failed {
                Some(e) => Err(e.into()),
                None => c,
            }
        }
        _ => Err(ActorError::NoScriptedExpert(env_id.to_string())),
    }
}

/// Rolls out a DAPG expert policy with its mean actions in `env_id` and `domain` until
/// `episodes` successes (at most `max_attempts` episodes). Fails if too few succeed.
pub fn collect_dapg(
    policy: &DapgPolicy,
    env_id: &str,
    domain: &AdroitDomain,
    episodes: usize,
    max_attempts: usize,
    seed: u64,
    source: &str,
) -> Result<Collected, ActorError> {
    let spec = crate::env::env_spec(env_id)?;
    if policy.obs_dim() != spec.obs_dim || policy.act_dim() != spec.action_space.dim() {
        return Err(ActorError::Demos(ExpertError::Shape {
            what: "the DAPG policy",
            got: (policy.obs_dim(), policy.act_dim()),
            env: spec.id.to_string(),
            want: (spec.obs_dim, spec.action_space.dim()),
        }));
    }
    collect_with(
        env_id,
        domain,
        episodes,
        max_attempts,
        seed,
        source,
        Keep::Successes,
        |obs, a| policy.mean_action(obs, a),
    )
}

/// Which rolled-out episodes a demonstration set keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Keep {
    /// Those that meet the env's success rule (an expert's).
    Successes,
    /// Every one (the wrong-expert control's random episodes).
    All,
}

/// What the metadata says of the random episodes' selection.
pub const RANDOM_CRITERION: &str =
    "none: every episode of a uniform-random policy is kept (the wrong-expert control)";

/// Rolls out a uniform-random policy (actions from one stream of `seed`, episodes one after
/// another) in `env_id` and `domain`: `episodes` episodes, all kept, for the wrong-expert
/// control (`[demos] wrong_expert`): a method imitates only where it beats itself fed these.
pub fn collect_random(
    env_id: &str,
    domain: &AdroitDomain,
    episodes: usize,
    seed: u64,
    source: &str,
) -> Result<Collected, ActorError> {
    let space = crate::env::env_spec(env_id)?.action_space;
    let mut rng = stream(seed, u64::MAX - 8, purpose::EVAL_ACTION, 0);
    collect_with(
        env_id,
        domain,
        episodes,
        episodes,
        seed,
        source,
        Keep::All,
        |_, a| crate::eval::random_action(&space, &mut rng, a),
    )
}

/// The rollout loop of [`collect`] and [`collect_dapg`]: `choose(obs, action)` picks each
/// action, which is then clipped to a box action space.
#[allow(clippy::too_many_arguments)]
fn collect_with(
    env_id: &str,
    domain: &AdroitDomain,
    episodes: usize,
    max_attempts: usize,
    seed: u64,
    source: &str,
    keep: Keep,
    mut choose: impl FnMut(&[f32], &mut [f32]),
) -> Result<Collected, ActorError> {
    let mut env = make_env_with(env_id, domain)?;
    let spec = env.spec().clone();
    let (od, ad) = (spec.obs_dim, spec.action_space.dim());
    let criterion = match keep {
        Keep::Successes => success_criterion(env_id),
        Keep::All => RANDOM_CRITERION,
    };
    let mut demos = new_demos(&spec, seed, criterion, source);
    let (mut obs, mut next, mut acts, mut rews) = (vec![], vec![], vec![], vec![]);
    let mut cur = vec![0.0f32; od];
    let mut a = vec![0.0f32; ad];
    let mut attempts = 0;
    while demos.episodes() < episodes && attempts < max_attempts {
        let mut rng = stream(seed, u64::MAX - 7, purpose::EVAL, attempts as u64);
        attempts += 1;
        env.reset(&mut rng, &mut cur);
        obs.clear();
        next.clear();
        acts.clear();
        rews.clear();
        let mut success_steps: Option<usize> = None;
        let terminated = loop {
            choose(&cur, &mut a);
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
            if let Some(ok) = env.info_success() {
                *success_steps.get_or_insert(0) += usize::from(ok);
            }
            if s.terminated || s.truncated {
                break s.terminated;
            }
        };
        if keep == Keep::All || is_success(env_id, &next, od, &rews, terminated, success_steps) {
            demos.push_episode(&obs, &acts, &rews);
        }
    }
    if demos.episodes() < episodes {
        return Err(ActorError::Demos(ExpertError::TooFewSuccesses {
            env: env_id.to_string(),
            succeeded: demos.episodes(),
            attempts,
            needed: episodes,
            rule: success_criterion(env_id).to_string(),
            hint: "",
        }));
    }
    finish(&mut demos);
    Ok(Collected { demos, attempts })
}

/// Outcome of [`door_human`]: the demonstrations and what the re-simulation found.
#[derive(Debug, Clone)]
pub struct HumanReplay {
    /// The re-simulated demonstrations, every one kept (whatever its outcome).
    pub demos: Demos,
    /// Per demonstration: whether the D4RL success rule holds over its whole length.
    pub success: Vec<bool>,
    /// Per demonstration: whether it holds within the env's 200-step horizon.
    pub success_in_horizon: Vec<bool>,
    /// Per demonstration: the largest |observation − recorded observation| at the first step
    /// (the reconstructed start) and over the whole demonstration.
    pub obs_deviation: Vec<(f32, f32)>,
}

/// The first `episodes` DAPG human demonstrations of Door, re-simulated in `domain`: each
/// starts from its recorded initial state (`init_qpos_reconstructed`, `init_qvel`,
/// `init_door_body_pos`) and replays its recorded actions (clipped to [−1, 1], as the env
/// applies them) for its whole length (223–300 steps, past the env's 200-step time limit), so
/// every stored observation, action and reward is exactly what AdroitHandDoor-v1 produces here
/// for that action sequence. No episode is dropped: the humans succeed rarely by the D4RL rule.
pub fn door_human(
    human: &DoorHumanDemos,
    domain: &AdroitDomain,
    episodes: usize,
    source: &str,
) -> Result<HumanReplay, ActorError> {
    let id = crate::env::adroit::door::ID;
    let mut env = make_env_with(id, domain)?;
    let spec = env.spec().clone();
    let (od, ad) = (spec.obs_dim, spec.action_space.dim());
    if human.obs_dim != od || human.act_dim != ad {
        return Err(ActorError::Demos(ExpertError::Shape {
            what: "the human demonstrations",
            got: (human.obs_dim, human.act_dim),
            env: id.to_string(),
            want: (od, ad),
        }));
    }
    if episodes > human.episodes() {
        return Err(ActorError::Demos(ExpertError::TooFewDemos {
            asked: episodes,
            held: human.episodes(),
        }));
    }
    let criterion = format!(
        "none: the first {episodes} of {} human demonstrations, re-simulated whole; {}",
        human.episodes(),
        success_criterion(id)
    );
    let mut demos = new_demos(&spec, 0, &criterion, source);
    let (mut success, mut success_in_horizon, mut obs_deviation) = (vec![], vec![], vec![]);
    let mut cur = vec![0.0f32; od];
    let mut a = vec![0.0f32; ad];
    for i in 0..episodes {
        let (start, len) = (human.episode_starts[i], human.episode_lengths[i]);
        env.set_state(&human.init_state(i), &mut cur)?;
        let (mut obs, mut acts, mut rews) = (vec![], vec![], vec![]);
        let (mut ok_steps, mut ok_in_horizon) = (0usize, 0usize);
        let (mut dev0, mut dev) = (0.0f32, 0.0f32);
        for t in 0..len {
            let row = start + t;
            let recorded = &human.observations[row * od..(row + 1) * od];
            let d = cur
                .iter()
                .zip(recorded)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0f32, f32::max);
            if t == 0 {
                dev0 = d;
            }
            dev = dev.max(d);
            for (x, y) in a.iter_mut().zip(&human.actions[row * ad..(row + 1) * ad]) {
                *x = y.clamp(-1.0, 1.0);
            }
            obs.extend_from_slice(&cur);
            acts.extend_from_slice(&a);
            let s = env.step(&a, &mut cur)?;
            rews.push(s.reward as f32);
            let ok = usize::from(env.info_success() == Some(true));
            ok_steps += ok;
            if t < spec.max_episode_steps {
                ok_in_horizon += ok;
            }
        }
        demos.push_episode(&obs, &acts, &rews);
        success.push(ok_steps > SUCCESS_STEPS);
        success_in_horizon.push(ok_in_horizon > SUCCESS_STEPS);
        obs_deviation.push((dev0, dev));
    }
    finish(&mut demos);
    Ok(HumanReplay {
        demos,
        success,
        success_in_horizon,
        obs_deviation,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use dail_common::dapg::{
        shared_adroit_dir, DOOR_HUMAN_DEMOS, HAMMER_EXPERT_POLICY, SHARED_DIR_ENV_VAR,
    };

    /// A file of `shared/data/adroit/`, or a panic saying where it was looked for.
    fn shared(name: &str) -> std::path::PathBuf {
        let path = shared_adroit_dir().join(name);
        assert!(
            path.is_file(),
            "{} not found: the DAPG files are expected in shared/data/adroit/ beside the \
             workspace (or set {SHARED_DIR_ENV_VAR} to the shared/ folder)",
            path.display()
        );
        path
    }

    /// The re-simulated human demonstrations start exactly where the recorded ones do, keep
    /// their full length, and store the clipped actions.
    #[test]
    fn door_human_demos_are_resimulated_whole() {
        let human = DoorHumanDemos::load(&shared(DOOR_HUMAN_DEMOS)).unwrap();
        let r = door_human(&human, &AdroitDomain::NOMINAL, 20, "test").unwrap();
        let d = &r.demos;
        assert_eq!(d.episodes(), 20);
        let lengths: Vec<usize> = d.episode_lengths.iter().map(|&l| l as usize).collect();
        assert_eq!(lengths, human.episode_lengths[..20]);
        assert_eq!(d.rows(), human.episode_lengths[..20].iter().sum::<usize>());
        assert!(d.actions.iter().all(|a| (-1.0..=1.0).contains(a)));
        d.validate(std::path::Path::new("door")).unwrap();
        for (i, &(first, _)) in r.obs_deviation.iter().enumerate() {
            assert!(
                first < 1e-6,
                "demo {i} starts {first} away from its recording"
            );
        }
        // The README's open-loop replay: the humans rarely meet the success rule.
        let wins = r.success.iter().filter(|&&s| s).count();
        assert!((1..=8).contains(&wins), "{wins}");
        assert!(
            d.meta.expert_return_mean > 300.0,
            "{}",
            d.meta.expert_return_mean
        );
    }

    /// The DAPG hammer expert gives 20 successful episodes at once in the nominal domain.
    #[test]
    fn hammer_expert_demos_succeed() {
        let p = DapgPolicy::load(&shared(HAMMER_EXPERT_POLICY)).unwrap();
        let id = crate::env::adroit::hammer::ID;
        let c = collect_dapg(&p, id, &AdroitDomain::NOMINAL, 20, 40, 0, "test").unwrap();
        assert_eq!(c.demos.episodes(), 20);
        assert!(c.attempts <= 22, "{}", c.attempts);
        assert!(c.demos.episode_lengths.iter().all(|&l| l == 200));
        assert!(c.demos.meta.expert_return_mean > 15_000.0);
        assert!(c.demos.actions.iter().all(|a| (-1.0..=1.0).contains(a)));
        // The wrong policy for the env is refused.
        let door = crate::env::adroit::door::ID;
        assert!(collect_dapg(&p, door, &AdroitDomain::NOMINAL, 1, 1, 0, "x").is_err());
    }

    #[test]
    fn success_rules() {
        let r = |n: usize| vec![0.0f32; n];
        assert!(is_success("CartPole-v1", &[], 4, &r(500), false, None));
        assert!(!is_success("CartPole-v1", &[], 4, &r(120), true, None));
        assert!(is_success("Acrobot-v1", &[], 6, &r(80), true, None));
        assert!(!is_success("Acrobot-v1", &[], 6, &r(500), false, None));
        let door = "AdroitHandDoor-v1";
        assert!(is_success(door, &[], 39, &r(200), false, Some(26)));
        assert!(!is_success(door, &[], 39, &r(200), false, Some(25)));
        let mut up = vec![0.0f32; 200 * 3];
        for t in 150..200 {
            up[t * 3] = 0.99;
        }
        assert!(is_success("Pendulum-v1", &up, 3, &r(200), false, None));
        up[199 * 3] = 0.5;
        assert!(!is_success("Pendulum-v1", &up, 3, &r(200), false, None));
        // dm_control: the mean of the last 100 rewards, whatever came before.
        let dmc = "dm_control/cartpole-swingup-v0";
        let mut rew = vec![0.0f32; 1000];
        rew[900..].fill(0.7);
        assert!(is_success(dmc, &[], 5, &rew, false, None));
        rew[899] = 1.0;
        rew[999] = 0.6;
        assert!(!is_success(dmc, &[], 5, &rew, false, None));
        assert!(!is_success(dmc, &[], 5, &r(1000), false, None));
        let acrobot = "dm_control/acrobot-swingup-v0";
        let mut rew = vec![0.5f32; 1000];
        assert!(!is_success(acrobot, &[], 6, &rew, false, None));
        rew[10] = 1.0;
        assert!(is_success(acrobot, &[], 6, &rew, false, None));
    }
}
