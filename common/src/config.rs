//! Run configuration: one TOML document, every key documented, every key with a default.
//!
//! A config is resolved once (task defaults, then the user's file, then command-line overrides)
//! and written to `config.toml` in the run directory; every process of a run reads that file, so
//! the learner and all actors always agree on every setting.
//!
//! Unknown keys are errors (`deny_unknown_fields`), so a typo never silently falls back to a
//! default.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::dail_gan_config::DailGanConfig;
use crate::dail_gan_tp_config::DailGanTpConfig;
use crate::error::CommonError;
use crate::gama_pa_config::GamaPaConfig;
use crate::gwil_config::GwilConfig;

/// The whole configuration of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Task (expert domain → learner domain): `pendulum-acrobot`, `pendulum-cartpole`,
    /// `acrobot-cartpole`, `acrobot-pendulum`, a single domain `cartpole`, `acrobot`,
    /// `pendulum`, an Adroit task `door`, `hammer` (the same environment in both domains, the
    /// learner's physics shifted by `[learner_domain]`), or a dm_control swing-up task
    /// (`dmc-pendulum`, `dmc-cartpole`, `dmc-acrobot`, `dmc-pendulum-cartpole`,
    /// `dmc-pendulum-acrobot`, `dmc-acrobot-cartpole`).
    pub task: String,
    /// Algorithm (see [`ALGOS`]): `trpo` (true reward, upper bound), `dail-gan`, `dail-gan-tp`
    /// (third-person DAIL-GAN: also the expert domain's random-policy episodes), `gwil`
    /// (Gromov–Wasserstein imitation: one expert-domain demonstration), `gail`
    /// (same-domain, learner-domain demos), `bc` (learner-domain demos), `const-reward` (TRPO on
    /// a reward of 1 per step: the survival-bias control), `random` (uniform random actions),
    /// `gama-pa` (the GAMA-PA baseline: alignment, then zero-shot adaptation; offline).
    pub algo: String,
    /// Master seed; actor `i`, env copy `k` draw from streams derived from it.
    pub seed: u64,
    /// Number of actor processes.
    pub actors: usize,
    /// Physical parameters of the expert domain, where the demonstrations come from (`dail
    /// demos`). Adroit tasks only; unset keys keep the model file's values.
    pub expert_domain: DomainConfig,
    /// Physical parameters of the learner domain: every env the actors step and every
    /// evaluation (training-time, final, `dail eval`, `dail render`) is built with them. Adroit
    /// tasks only; the `door` and `hammer` defaults set the shifts of the paper's § 5.2 (to
    /// train in the nominal domain instead, set the model file's value: friction 1, mass
    /// 0.253442).
    pub learner_domain: DomainConfig,
    /// Training length, evaluation and stopping.
    pub run: RunConfig,
    /// Rollout workers.
    pub actor: ActorConfig,
    /// Policy and value networks.
    pub policy: PolicyConfig,
    /// TRPO hyper-parameters.
    pub trpo: TrpoConfig,
    /// Demonstration files.
    pub demos: DemosConfig,
    /// Behavioural cloning.
    pub bc: BcConfig,
    /// The constant-reward control.
    pub const_reward: ConstRewardConfig,
    /// DAIL-GAN (see `docs/dail-gan.md`).
    pub dail_gan: DailGanConfig,
    /// Same-domain GAIL: DAIL-GAN's discriminator machinery with both domains equal, F trained
    /// with D (`cooperative`), no feature-alignment term and no domain flag.
    pub gail: DailGanConfig,
    /// Third-person DAIL-GAN (`--algo dail-gan-tp`): a behaviour classifier learns expert
    /// versus non-expert rows of the expert domain on features that a domain classifier cannot
    /// tell apart (see `docs/dail-gan.md`, *The third-person variant*).
    pub dail_gan_tp: DailGanTpConfig,
    /// GWIL (`--algo gwil`): per-step rewards from a Gromov–Wasserstein coupling of each
    /// learner episode with one expert trajectory (see `docs/gwil.md`).
    pub gwil: GwilConfig,
    /// The GAMA-PA baseline (see `docs/gama-pa.md`).
    pub gama_pa: GamaPaConfig,
    /// Shared-memory transport.
    pub transport: TransportConfig,
    /// What `dail train` does when a child process dies.
    pub supervision: SupervisionConfig,
}

/// Physical parameters of one domain of the MuJoCo Adroit tasks (the classic-control
/// environments have none). An unset key keeps the value of the model file (gymnasium-robotics'
/// nominal domain).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DomainConfig {
    /// AdroitHandDoor-v1 only: friction coefficients (slide, spin and roll, all set to this
    /// value) of the door panel geom, the box of body `door` (1 in `adroit_door.xml`). The Door
    /// learner domain uses 4.
    pub door_panel_friction: Option<f64>,
    /// AdroitHandHammer-v1 only: mass in kg of the hammer body `Object` (0.253442 in
    /// `adroit_hammer.xml`; inertia unchanged), followed by `mj_setConst`. The Hammer learner
    /// domain uses 1.
    pub hammer_object_mass: Option<f64>,
}

impl DomainConfig {
    /// Whether no parameter is shifted.
    pub fn is_nominal(&self) -> bool {
        *self == Self::default()
    }

    /// Checks the values against the environment `env_id` of this domain; `key` names the
    /// section in the error.
    fn validate(&self, key: &str, env_id: &str) -> Result<(), CommonError> {
        let bad = |msg: String| {
            Err(CommonError::Config {
                origin: "config".into(),
                msg,
            })
        };
        for (name, v, env) in [
            ("door_panel_friction", self.door_panel_friction, DOOR_ENV),
            ("hammer_object_mass", self.hammer_object_mass, HAMMER_ENV),
        ] {
            let Some(v) = v else { continue };
            if !(v.is_finite() && v > 0.0) {
                return bad(format!(
                    "`{key}.{name}` must be finite and positive, got {v}"
                ));
            }
            if env_id != env {
                return bad(format!(
                    "`{key}.{name}` applies to {env} only, this domain is {env_id}"
                ));
            }
        }
        Ok(())
    }
}

/// Gymnasium id of the Adroit door task.
pub const DOOR_ENV: &str = "AdroitHandDoor-v1";
/// Gymnasium id of the Adroit hammer task.
pub const HAMMER_ENV: &str = "AdroitHandHammer-v1";

/// Whether `env_id` is one of the MuJoCo Adroit tasks.
pub fn is_adroit(env_id: &str) -> bool {
    env_id == DOOR_ENV || env_id == HAMMER_ENV
}

/// Gymnasium id of dm_control's `pendulum` `swingup` task.
pub const DMC_PENDULUM_ENV: &str = "dm_control/pendulum-swingup-v0";
/// Gymnasium id of dm_control's `cartpole` `swingup` task.
pub const DMC_CARTPOLE_ENV: &str = "dm_control/cartpole-swingup-v0";
/// Gymnasium id of dm_control's `acrobot` `swingup` task.
pub const DMC_ACROBOT_ENV: &str = "dm_control/acrobot-swingup-v0";

/// Whether `env_id` is one of the dm_control swing-up tasks (1000 steps, no termination,
/// reward in [0, 1] per step).
pub fn is_dmc(env_id: &str) -> bool {
    env_id.starts_with("dm_control/")
}

/// Training length, evaluation and stopping rule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Upper bound on environment steps (all actors together) before training stops.
    pub total_env_steps: u64,
    /// Evaluate the deterministic policy after the first update past every multiple of this many
    /// trained env steps (0: never during training).
    pub eval_every_steps: u64,
    /// Episodes per evaluation during training.
    pub eval_episodes: usize,
    /// `trpo` only: stop as soon as a training-time evaluation reaches this mean return and a
    /// confirmation over `final_eval_episodes` fresh episodes does too; `"off"`: never stop
    /// early. Left out of a file, the task's default applies (`trpo`: 475 on CartPole, −100 on
    /// Acrobot, −200 on Pendulum; otherwise `"off"`), so `"off"` switches a default off. Every
    /// other algorithm refuses a value: an imitation method or a control must never stop on
    /// the learner domain's true return (a time-to-threshold benchmark of one uses
    /// `benchmark_target_return`).
    #[serde(with = "off_or_return")]
    pub target_return: Option<f64>,
    /// Benchmark only: stops a `dail-gan`, `dail-gan-tp`, `gail` or `const-reward` run on the learner domain's
    /// true return, by the rule of `target_return`; never use it for results (it selects the
    /// run by the reward the method must not see). `summary.json` records it, and `dail report`
    /// and `scripts/peer_bench.py` label every figure of such a run. Absent: no benchmark stop.
    /// Refused with `trpo` (whose stop rule is `target_return`) and with `bc`, `random` and
    /// `gama-pa` (they train no policy on rollouts: there is nothing to stop).
    pub benchmark_target_return: Option<f64>,
    /// Episodes of the final deterministic evaluation written to `summary.json`.
    pub final_eval_episodes: usize,
    /// Write a checkpoint every this many policy updates (0: only at the end).
    pub checkpoint_every_updates: u64,
    /// Checkpoints kept in `<run>/checkpoints` (0: all).
    pub keep_checkpoints: usize,
    /// Threads the learner's network computations use (0: one per core). TRPO is on-policy:
    /// the actors wait while the learner updates, so the update can have every core. Each
    /// batch is cut into chunks set by its size alone (64 rows; about 16 chunks of a batch over
    /// 1,024 rows) and summed in row order, so results do not depend on this number.
    pub learner_threads: usize,
}

/// `run.target_return` in TOML: a number, or the string `"off"` for none. `None` is written as
/// `"off"` (never left out), so a resolved config read back over a task default stays off.
mod off_or_return {
    use serde::de::{self, Deserializer, Visitor};
    use serde::Serializer;

    /// The spelling of "no early stop".
    const OFF: &str = "off";

    pub fn serialize<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(x) => s.serialize_f64(*x),
            None => s.serialize_str(OFF),
        }
    }

    struct OffOrReturn;

    impl Visitor<'_> for OffOrReturn {
        type Value = Option<f64>;

        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            write!(f, "a return (a number) or \"{OFF}\"")
        }

        fn visit_f64<E: de::Error>(self, x: f64) -> Result<Self::Value, E> {
            Ok(Some(x))
        }

        fn visit_i64<E: de::Error>(self, x: i64) -> Result<Self::Value, E> {
            Ok(Some(x as f64))
        }

        fn visit_u64<E: de::Error>(self, x: u64) -> Result<Self::Value, E> {
            Ok(Some(x as f64))
        }

        fn visit_str<E: de::Error>(self, x: &str) -> Result<Self::Value, E> {
            if x == OFF {
                Ok(None)
            } else {
                Err(E::invalid_value(de::Unexpected::Str(x), &self))
            }
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
        d.deserialize_any(OffOrReturn)
    }
}

/// Rollout workers (actor processes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActorConfig {
    /// Environment copies stepped by each actor; the policy forward pass is batched over them.
    pub envs_per_actor: usize,
    /// Upper bound on steps per env copy in one fragment (longer rollouts are sent as several fragments).
    pub fragment_steps: usize,
    /// After its quota, wait for the next weights (true, the on-policy default) or keep
    /// collecting with the held policy (false: fragments of superseded versions are then dropped
    /// by the learner and counted as stale — a throughput mode that also exercises that guard).
    pub wait_for_weights: bool,
    /// Benchmarks only: every env copy (training and evaluation) is a stand-in with the
    /// task's shapes and no physics (pseudo-random observations, reward 0, no termination,
    /// the task's time limit), so that a run measures what the learner can train on
    /// (`dail bench --only learner/ceiling`). Its returns mean nothing.
    pub synthetic_env: bool,
}

/// Policy and value networks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PolicyConfig {
    /// Hidden layer widths of the policy network.
    pub hidden: Vec<usize>,
    /// Hidden layer widths of the value network.
    pub value_hidden: Vec<usize>,
    /// Hidden activation: `tanh` or `relu`.
    pub activation: crate::nn::Activation,
    /// Initial log standard deviation of Gaussian policies (continuous actions).
    pub log_std_init: f32,
    /// Normalise observations with running mean/variance shared by learner and actors.
    pub normalize_obs: bool,
    /// Clip normalised observations to ±this value.
    pub obs_clip: f32,
}

/// TRPO hyper-parameters (Schulman et al. 2015, with GAE).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrpoConfig {
    /// Environment steps per policy update (all actors together; split evenly among live actors).
    pub batch_steps: usize,
    /// Discount factor γ.
    pub gamma: f64,
    /// GAE λ.
    pub gae_lambda: f64,
    /// Trust region: maximum mean KL(π_old ‖ π_new) per update.
    pub max_kl: f64,
    /// Conjugate-gradient iterations.
    pub cg_iters: usize,
    /// Damping added to the Fisher-vector product (F + δI).
    pub cg_damping: f64,
    /// Backtracking line-search steps.
    pub line_search_steps: usize,
    /// Step shrink factor of the line search.
    pub line_search_shrink: f64,
    /// Normalise advantages to zero mean, unit variance per batch.
    pub normalize_advantage: bool,
    /// Adam learning rate of the value network.
    pub vf_lr: f32,
    /// Epochs of value regression per update.
    pub vf_epochs: usize,
    /// Minibatch size of value regression.
    pub vf_minibatch: usize,
    /// Fraction of the batch used for Fisher-vector products (1.0: all; CleanRL/SB3 `sub_sampling_factor`).
    pub fvp_subsample: f64,
    /// Fit the value net beside the policy step as a job of its own, publish the new policy as
    /// soon as its step is done, and let the fit go on while the actors collect the next
    /// batch; the next update waits for the fit before its advantages, so TRPO stays exactly
    /// on-policy and the numbers are those of `false` to the bit. `false`: the actors wait
    /// for both (the schedule before issue 18).
    pub overlap_value_fit: bool,
}

/// Demonstration files (`.npz` + `<stem>.json`, see `dail_common::demos`). Relative paths are
/// resolved against the working directory of `dail train` and stored absolute.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DemosConfig {
    /// Expert-domain demonstrations (DAIL-GAN). Empty: `demos/<expert env>.npz`, for the Adroit
    /// tasks `third_party/demos/<door|hammer>.npz` (derived from the DAPG data, not committed:
    /// `dail demos --env door` / `--env hammer` makes them).
    pub expert: String,
    /// Learner-domain demonstrations (GAIL, BC). Empty: as `expert`, by the learner env (for
    /// the Adroit tasks the same nominal-domain file: no demonstrations exist in the shifted
    /// domain).
    pub learner: String,
    /// Use only the first this many episodes of a file (0: all).
    pub max_episodes: usize,
    /// The wrong-expert control (issue 17): where `expert` / `learner` are empty, take the
    /// episodes of a uniform-random policy in that domain instead of the expert's —
    /// `demos/<env>-random.npz`, made by `dail demos --env ENV --random`. A method imitates
    /// only where it beats itself fed these.
    pub wrong_expert: bool,
}

/// Behavioural cloning hyper-parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BcConfig {
    /// Algorithms that train on rollouts (`trpo`, `dail-gan`, `dail-gan-tp`, `gail`,
    /// `const-reward`): before the first rollout, initialise the policy and the observation
    /// normaliser by behavioural cloning on demonstrations (as DAPG does), then train as usual.
    /// `dail-gan`, `dail-gan-tp` and `gwil` clone the expert-domain demonstrations (so both domains must
    /// share one environment: the Adroit tasks), the others the learner-domain ones. The observation normaliser then stays the
    /// demonstrations' for the whole run.
    pub warm_start: bool,
    /// Passes over the demonstrations.
    pub epochs: usize,
    /// Adam learning rate.
    pub lr: f32,
    /// Minibatch size.
    pub minibatch: usize,
}

/// The constant-reward control (`--algo const-reward`): TRPO on a reward that carries no
/// information about the task. +1 pays for surviving, −1 pays for ending early.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConstRewardConfig {
    /// Reward of every step.
    pub value: f32,
}

impl Default for ConstRewardConfig {
    fn default() -> Self {
        Self { value: 1.0 }
    }
}

impl Default for BcConfig {
    fn default() -> Self {
        Self {
            warm_start: false,
            epochs: 50,
            lr: 1e-3,
            minibatch: 64,
        }
    }
}

/// The short name of an environment: the single-domain task that has it in both domains
/// (`cartpole`, `door`, …), else the id itself.
pub fn env_short_name(env_id: &str) -> &str {
    TASKS
        .iter()
        .find(|t| t.expert_env == env_id && t.learner_env == env_id)
        .map_or(env_id, |t| t.name)
}

/// Folder of the Adroit demonstration sets that `dail demos` derives from the DAPG data
/// (git-ignored: the DAPG data is not redistributed with this repository).
pub const ADROIT_DEMO_DIR: &str = "third_party/demos";

/// The default demo file of an environment: `demos/<short name>.npz` (committed), or
/// `third_party/demos/<short name>.npz` for the Adroit tasks (made by `dail demos`).
pub fn default_demo_path(env_id: &str) -> String {
    let short = env_short_name(env_id);
    if is_adroit(env_id) {
        format!("{ADROIT_DEMO_DIR}/{short}.npz")
    } else {
        format!("demos/{short}.npz")
    }
}

/// The wrong-expert control's demo file of an environment ([`DemosConfig::wrong_expert`]):
/// [`default_demo_path`] with `-random` before the extension.
pub fn random_demo_path(env_id: &str) -> String {
    let p = default_demo_path(env_id);
    format!("{}-random.npz", p.trim_end_matches(".npz"))
}

/// Restart policy of `dail train` (a learner that fails during start-up is never restarted:
/// it would fail again).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisionConfig {
    /// Restarts of a learner that died after start-up (from the newest valid checkpoint); 0:
    /// fail at once.
    pub learner_restarts: u32,
    /// Respawns per actor of an actor that died; 0: fail at once.
    pub actor_restarts: u32,
    /// First restart delay (ms); doubles with each restart, at most 8 s.
    pub backoff_ms: u64,
}

impl Default for SupervisionConfig {
    fn default() -> Self {
        Self {
            learner_restarts: 5,
            actor_restarts: 10,
            backoff_ms: 250,
        }
    }
}

/// Shared-memory transport (iceoryx2) settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TransportConfig {
    /// Most actors that may ever join this run (sizes the iceoryx2 services; fixed at creation).
    pub max_actors: usize,
    /// Actors publish a heartbeat this often (milliseconds).
    pub heartbeat_ms: u64,
    /// An actor silent for longer than this is treated as dead (milliseconds).
    pub heartbeat_timeout_ms: u64,
    /// The iceoryx2 domain of this host's processes (iceoryx2's `config.global.prefix`): runs
    /// in different domains share no shared memory. Empty: iceoryx2's default domain. Two
    /// domains on one machine stand in for two hosts in the tests of the bridge.
    pub domain: String,
    /// The learner host's bridge listens on this Zenoh endpoint (e.g. `tcp/0.0.0.0:7447`) for
    /// actor hosts (`dail train --listen`; needs the `link` feature). Empty: no bridge, one
    /// machine. Nothing else listens: Zenoh's scouting is off.
    pub listen: String,
    /// An actor host's bridge connects to the learner host's endpoint (`dail actors
    /// --connect`). Empty on the learner host.
    pub connect: String,
    /// Depth of the fragment queue on a host with a bridge. The bridge's one subscriber
    /// carries every actor of its host through one queue (one actor's queue is 16 deep on one
    /// machine); a lost fragment is counted (`lost_fragments` in summary.json).
    pub bridge_fragment_queue: usize,
    /// The bridge's fallback period (microseconds): it wakes on every event of the run's
    /// processes and on what the other host sends, and also this often, since some hops still
    /// arrive without a wake-up (BENCHMARKS.md: the round trip's median is about this period
    /// plus 0.6 ms).
    pub bridge_poll_us: u64,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            task: "cartpole".into(),
            algo: "trpo".into(),
            seed: 0,
            actors: 2,
            expert_domain: DomainConfig::default(),
            learner_domain: DomainConfig::default(),
            run: RunConfig::default(),
            actor: ActorConfig::default(),
            policy: PolicyConfig::default(),
            trpo: TrpoConfig::default(),
            demos: DemosConfig::default(),
            bc: BcConfig::default(),
            const_reward: ConstRewardConfig::default(),
            dail_gan: DailGanConfig::default(),
            gail: DailGanConfig::gail(),
            dail_gan_tp: DailGanTpConfig::default(),
            gwil: GwilConfig::default(),
            gama_pa: GamaPaConfig::default(),
            transport: TransportConfig::default(),
            supervision: SupervisionConfig::default(),
        }
    }
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            total_env_steps: 200_000,
            eval_every_steps: 5_000,
            eval_episodes: 20,
            target_return: None,
            benchmark_target_return: None,
            final_eval_episodes: 100,
            checkpoint_every_updates: 10,
            keep_checkpoints: 3,
            learner_threads: 0,
        }
    }
}

impl Default for ActorConfig {
    fn default() -> Self {
        Self {
            envs_per_actor: 4,
            fragment_steps: 256,
            wait_for_weights: true,
            synthetic_env: false,
        }
    }
}

impl Default for PolicyConfig {
    fn default() -> Self {
        Self {
            hidden: vec![64, 64],
            value_hidden: vec![64, 64],
            activation: crate::nn::Activation::Tanh,
            log_std_init: 0.0,
            normalize_obs: true,
            obs_clip: 10.0,
        }
    }
}

impl Default for TrpoConfig {
    fn default() -> Self {
        Self {
            batch_steps: 1024,
            gamma: 0.99,
            gae_lambda: 0.98,
            max_kl: 0.01,
            cg_iters: 15,
            cg_damping: 0.1,
            line_search_steps: 10,
            line_search_shrink: 0.8,
            normalize_advantage: true,
            vf_lr: 3e-3,
            vf_epochs: 30,
            vf_minibatch: 128,
            fvp_subsample: 1.0,
            overlap_value_fit: true,
        }
    }
}

impl Default for TransportConfig {
    fn default() -> Self {
        Self {
            max_actors: 16,
            heartbeat_ms: 200,
            heartbeat_timeout_ms: 5_000,
            domain: String::new(),
            listen: String::new(),
            connect: String::new(),
            bridge_fragment_queue: 64,
            bridge_poll_us: 1_000,
        }
    }
}

/// A task: demonstrations come from the expert domain, the policy acts in the learner domain.
/// Single-domain tasks (RL baselines, same-domain imitation) have both domains equal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Task {
    /// Name used by `--task`.
    pub name: &'static str,
    /// Gymnasium id of the expert domain (where demonstrations come from).
    pub expert_env: &'static str,
    /// Gymnasium id of the learner domain (where the policy is trained and evaluated).
    pub learner_env: &'static str,
}

/// Tasks this build knows (paper §5.1.1, plus single-domain tasks and `acrobot-pendulum`; §5.2's
/// Door → Door and Hammer → Hammer, whose learner domain differs by `[learner_domain]`; the
/// dm_control swing-ups alone and in the paper's three pairs, Pendulum → CartPole being GWIL's).
pub const TASKS: [Task; 15] = [
    Task {
        name: "cartpole",
        expert_env: "CartPole-v1",
        learner_env: "CartPole-v1",
    },
    Task {
        name: "acrobot",
        expert_env: "Acrobot-v1",
        learner_env: "Acrobot-v1",
    },
    Task {
        name: "pendulum",
        expert_env: "Pendulum-v1",
        learner_env: "Pendulum-v1",
    },
    Task {
        name: "pendulum-acrobot",
        expert_env: "Pendulum-v1",
        learner_env: "Acrobot-v1",
    },
    Task {
        name: "pendulum-cartpole",
        expert_env: "Pendulum-v1",
        learner_env: "CartPole-v1",
    },
    Task {
        name: "acrobot-cartpole",
        expert_env: "Acrobot-v1",
        learner_env: "CartPole-v1",
    },
    Task {
        name: "acrobot-pendulum",
        expert_env: "Acrobot-v1",
        learner_env: "Pendulum-v1",
    },
    Task {
        name: "door",
        expert_env: DOOR_ENV,
        learner_env: DOOR_ENV,
    },
    Task {
        name: "hammer",
        expert_env: HAMMER_ENV,
        learner_env: HAMMER_ENV,
    },
    Task {
        name: "dmc-pendulum",
        expert_env: DMC_PENDULUM_ENV,
        learner_env: DMC_PENDULUM_ENV,
    },
    Task {
        name: "dmc-cartpole",
        expert_env: DMC_CARTPOLE_ENV,
        learner_env: DMC_CARTPOLE_ENV,
    },
    Task {
        name: "dmc-acrobot",
        expert_env: DMC_ACROBOT_ENV,
        learner_env: DMC_ACROBOT_ENV,
    },
    Task {
        name: "dmc-pendulum-cartpole",
        expert_env: DMC_PENDULUM_ENV,
        learner_env: DMC_CARTPOLE_ENV,
    },
    Task {
        name: "dmc-pendulum-acrobot",
        expert_env: DMC_PENDULUM_ENV,
        learner_env: DMC_ACROBOT_ENV,
    },
    Task {
        name: "dmc-acrobot-cartpole",
        expert_env: DMC_ACROBOT_ENV,
        learner_env: DMC_CARTPOLE_ENV,
    },
];

/// TRPO's default budget on the Adroit tasks (env steps): 250 updates of 8000 steps, about
/// 10–15 minutes with 2 actors on this project's 2-core machine (BENCHMARKS.md).
pub const ADROIT_TRPO_STEPS: u64 = 2_000_000;
/// TRPO's default budget on the dm_control swing-ups (env steps): 250 updates of 8000 steps
/// (8 episodes), the budget issue 16 sets for TRPO's aims.
pub const DMC_TRPO_STEPS: u64 = 2_000_000;
/// The imitation algorithms' (and controls') default budget on the dm_control swing-ups: 125
/// updates of 8000 steps (1000 episodes of 1000 steps).
pub const DMC_IMITATION_STEPS: u64 = 1_000_000;
/// The imitation algorithms' (and controls') default budget on `dmc-acrobot-cartpole`: TRPO's
/// 2M steps. Fused GWIL from the planner acrobot expert was still learning at 1M on the
/// held-out seeds (mean 493 at 1M, 602 at 2M; `docs/gwil.md`); the controls get the same
/// budget so that they stand beside it.
pub const DMC_ACROBOT_CARTPOLE_STEPS: u64 = 2_000_000;
/// The imitation algorithms' (and controls') default budget on the Adroit tasks: 125 updates of
/// 8000 steps, 5–8 minutes with 2 actors on a 2-core machine: five times the classic-control
/// budget for 5–10 times the observation and action sizes, yet small enough for 5 seeds × the
/// report's 8 trained methods in about 4 hours per task.
pub const ADROIT_IMITATION_STEPS: u64 = 1_000_000;

/// `gama-pa`'s default `run.total_env_steps` on the classic-control tasks (twice this on the
/// Adroit tasks): the exploration rows of its learner-domain dynamics model, collected by the
/// actors with the untrained policy. GAMA-PA trains no policy on them.
pub const GAMA_PA_EXPLORATION_STEPS: u64 = 20_000;

/// Algorithms this build knows.
pub const ALGOS: [&str; 9] = [
    "trpo",
    "dail-gan",
    "dail-gan-tp",
    "gwil",
    "gail",
    "bc",
    "const-reward",
    "random",
    "gama-pa",
];

/// Looks a task up by name.
pub fn task(name: &str) -> Result<Task, CommonError> {
    TASKS
        .iter()
        .copied()
        .find(|t| t.name == name)
        .ok_or_else(|| unknown("task", name, &TASKS.map(|t| t.name)))
}

impl Config {
    /// The defaults tuned for `task` (before any user file is applied): TRPO settings and the
    /// solved threshold follow the learner-domain environment; the Adroit tasks also get their
    /// learner-domain shift and Table 2's high-dimensional DAIL-GAN sizes.
    pub fn for_task(name: &str) -> Result<Self, CommonError> {
        let t = task(name)?;
        let mut c = Config {
            task: name.to_string(),
            ..Config::default()
        };
        match t.learner_env {
            "CartPole-v1" => {
                c.trpo.batch_steps = 1024;
                c.run.target_return = Some(475.0);
            }
            "Acrobot-v1" => {
                c.trpo.batch_steps = 2048;
                c.run.target_return = Some(-100.0);
            }
            "Pendulum-v1" => {
                c.trpo.batch_steps = 2048;
                c.trpo.gamma = 0.9;
                c.trpo.gae_lambda = 0.95;
                c.run.target_return = Some(-200.0);
            }
            env if is_dmc(env) => c.dmc_defaults(),
            env => {
                debug_assert!(is_adroit(env), "{env}");
                c.adroit_defaults(env);
            }
        }
        // The link angles, the one quantity the swing-ups observe alike, each as (cos, sin) of
        // the angle from upright: the pendulum's `orientation` (obs 0, 1), the cart-pole's pole
        // (obs 1, 2), the acrobot's upper and lower link (obs 2, 0 and 3, 1; both links are
        // world-frame orientations, so a one-link pendulum is an acrobot with both links at its
        // angle). Pendulum → cart-pole also pairs the hinge velocities (the pendulum's obs 2,
        // the pole's obs 4; both about the same axis, in rad/s), each times 1/8 (the expert's
        // reach 8.8 rad/s) beside the cosines: without them the learner spun the pole round and
        // round on two of five held-out seeds (`docs/gwil.md`). Acrobot → cart-pole pairs the
        // upper link with the pole, and the shoulder's velocity (the upper link's, obs 4) with
        // the pole's, each times 1/4 (the planner expert reaches 7–11 rad/s; 1/8 and 1/2, and
        // both links, did worse on the held-out seeds, `docs/gwil.md`). Only fused GW (`[gwil]
        // fused_alpha` below 1) reads them.
        match name {
            "dmc-pendulum-cartpole" => {
                c.gwil.fused_expert_coords = vec![0, 1, 2];
                c.gwil.fused_learner_coords = vec![1, 2, 4];
                c.gwil.fused_expert_scale = vec![1.0, 1.0, 0.125];
                c.gwil.fused_learner_scale = vec![1.0, 1.0, 0.125];
            }
            "dmc-pendulum-acrobot" => {
                c.gwil.fused_expert_coords = vec![0, 1, 0, 1];
                c.gwil.fused_learner_coords = vec![2, 0, 3, 1];
            }
            "dmc-acrobot-cartpole" => {
                c.gwil.fused_expert_coords = vec![2, 0, 4];
                c.gwil.fused_learner_coords = vec![1, 2, 4];
                c.gwil.fused_expert_scale = vec![1.0, 1.0, 0.25];
                c.gwil.fused_learner_scale = vec![1.0, 1.0, 0.25];
            }
            _ => {}
        }
        Ok(c)
    }

    /// The dm_control swing-up defaults (1000-step episodes, no termination, reward in [0, 1]
    /// per step, one actuator in [−1, 1]).
    ///
    /// * TRPO: 8000 steps (8 episodes) per update, γ 0.99 (an effective horizon of 100 of the
    ///   1000 steps, as in SB3 zoo's and CleanRL's dm_control PPO settings), GAE λ 0.95, a trust
    ///   region of 0.01; policy and value 64-64 tanh with normalised observations; initial
    ///   log std −0.5 (std 0.61: at std 1 a third of the actions would be clipped).
    /// * No solved threshold: TRPO trains for [`DMC_TRPO_STEPS`] (2M steps).
    /// * Evaluations: 10 episodes every 100k steps (10k env steps each).
    fn dmc_defaults(&mut self) {
        self.policy.hidden = vec![64, 64];
        self.policy.value_hidden = vec![64, 64];
        self.policy.log_std_init = -0.5;
        self.trpo.batch_steps = 8000;
        self.trpo.gamma = 0.99;
        self.trpo.gae_lambda = 0.95;
        self.trpo.max_kl = 0.01;
        self.run.target_return = None;
        self.run.total_env_steps = DMC_TRPO_STEPS;
        self.run.eval_every_steps = 100_000;
        self.run.eval_episodes = 10;
        self.gwil = GwilConfig::dmc();
    }

    /// The Adroit defaults (Door, Hammer: 39 / 46 observations, 28 / 26 actions in [−1, 1],
    /// 200-step episodes that never terminate).
    ///
    /// * Domain shift (§ 5.2): the Door learner domain has panel friction 4, the Hammer
    ///   learner domain a hammer of 1 kg; the expert domain is nominal.
    /// * TRPO as DAPG's NPG baseline (mjrl): policy 32-32 tanh, γ 0.995, GAE λ 0.97, a trust
    ///   region of 0.025 (mjrl's normalised step 0.05 bounds ½·ΔθᵀFΔθ by 0.025), 8000 steps
    ///   (40 episodes) per update; initial log std −0.5 (std 0.61: at std 1 a third of the
    ///   28 actions would be clipped by the env on every step).
    /// * The value fit and the natural-gradient solve as mjrl's NPG job (DAPG's
    ///   `rl_scratch.txt`: `vf_epochs` 2, `vf_batch_size` 64, `vf_learn_rate` 1e-3;
    ///   `FIM_invert_args` 10 CG iterations). Until issue 18 the project's generic fit (30 epochs
    ///   of 128 rows at 3e-3: 1,890 dependent Adam steps an update) and 15 CG iterations ran
    ///   here, and the fit alone bounded how fast one learner could train (BENCHMARKS.md). The
    ///   damping stays 0.1 (mjrl's 1e-4 belongs to its plain NPG step; this TRPO searches its
    ///   line), and the value net stays 64-64 tanh on normalised observations (mjrl's is 128-128
    ///   relu on clipped observations with time features).
    /// * No solved threshold: the shaped return has no agreed "solved" value, and success is
    ///   what matters; TRPO trains for `run.total_env_steps` (2M steps).
    /// * Evaluations cost env time the actors wait for (a 200-step episode is ≈ 45 ms): 10
    ///   episodes every 50k steps during training.
    /// * `[dail_gan]` and `[gail]` get Table 2's high-dimensional sizes (F 128-128-64,
    ///   G 128-64, D 128-64), `[dail_gan_tp]` the same for F and its two classifiers.
    fn adroit_defaults(&mut self, env: &str) {
        if env == DOOR_ENV {
            self.learner_domain.door_panel_friction = Some(4.0);
        } else {
            self.learner_domain.hammer_object_mass = Some(1.0);
        }
        self.policy.hidden = vec![32, 32];
        self.policy.value_hidden = vec![64, 64];
        self.policy.log_std_init = -0.5;
        self.trpo.batch_steps = 8000;
        self.trpo.gamma = 0.995;
        self.trpo.gae_lambda = 0.97;
        self.trpo.max_kl = 0.025;
        self.trpo.vf_epochs = 2;
        self.trpo.vf_minibatch = 64;
        self.trpo.vf_lr = 1e-3;
        self.trpo.cg_iters = 10;
        self.run.target_return = None;
        self.run.total_env_steps = ADROIT_TRPO_STEPS;
        self.run.eval_every_steps = 50_000;
        self.run.eval_episodes = 10;
        let high = DailGanConfig::high_dim();
        self.dail_gan = high.clone();
        self.gail.feature_hidden = high.feature_hidden;
        self.gail.feature_dim = high.feature_dim;
        self.gail.generator_hidden = high.generator_hidden;
        self.gail.discriminator_hidden = high.discriminator_hidden;
        let tp = DailGanTpConfig::high_dim();
        self.dail_gan_tp.feature_hidden = tp.feature_hidden;
        self.dail_gan_tp.feature_dim = tp.feature_dim;
        self.dail_gan_tp.behaviour_hidden = tp.behaviour_hidden;
        self.dail_gan_tp.domain_hidden = tp.domain_hidden;
    }

    /// The defaults for `task` and `algo`: imitation algorithms and the controls train for a
    /// fixed budget (200k env steps; 1M on the Adroit tasks and the dm_control swing-ups, 2M
    /// on `dmc-acrobot-cartpole` ([`DMC_ACROBOT_CARTPOLE_STEPS`]);
    /// `gama-pa` explores [`GAMA_PA_EXPLORATION_STEPS`], twice that on MuJoCo tasks) and never
    /// stop early on the environment's return (that would select them by the reward they must
    /// not see); `trpo` stops at the solved threshold (none on Adroit and dm_control: 2M steps).
    pub fn for_task_algo(task: &str, algo: &str) -> Result<Self, CommonError> {
        let mut c = Self::for_task(task)?;
        c.algo = algo.to_string();
        if algo != "trpo" {
            c.run.target_return = None;
            let env = c.env_id();
            c.run.total_env_steps = match (algo, is_adroit(env), is_dmc(env)) {
                ("gama-pa", false, false) => GAMA_PA_EXPLORATION_STEPS,
                ("gama-pa", _, _) => 2 * GAMA_PA_EXPLORATION_STEPS,
                (_, true, _) => ADROIT_IMITATION_STEPS,
                (_, _, true) if task == "dmc-acrobot-cartpole" => DMC_ACROBOT_CARTPOLE_STEPS,
                (_, _, true) => DMC_IMITATION_STEPS,
                (_, false, false) => 200_000,
            };
        }
        Ok(c)
    }

    /// Parses a TOML document on top of the task defaults. The task is read first (from the
    /// document, else `default_task`) so that keys the user leaves out take that task's defaults.
    pub fn from_toml_str(
        text: &str,
        origin: &str,
        default_task: &str,
    ) -> Result<Self, CommonError> {
        let value: toml::Value = toml::from_str(text).map_err(|source| CommonError::Toml {
            origin: origin.to_string(),
            source,
        })?;
        let task = value
            .get("task")
            .and_then(|t| t.as_str())
            .unwrap_or(default_task)
            .to_string();
        let algo = value
            .get("algo")
            .and_then(|t| t.as_str())
            .unwrap_or("trpo")
            .to_string();
        let mut base =
            toml::Value::try_from(Config::for_task_algo(&task, &algo)?).map_err(|source| {
                CommonError::TomlWrite {
                    what: format!("the defaults of task {task}"),
                    source,
                }
            })?;
        merge(&mut base, value);
        let cfg: Config = base
            .try_into()
            .map_err(|source: toml::de::Error| CommonError::Toml {
                origin: origin.to_string(),
                source,
            })?;
        // A value error names the file (or "command line") it came from.
        cfg.validate().map_err(|e| match e {
            CommonError::Config { msg, .. } => CommonError::Config {
                origin: origin.to_string(),
                msg,
            },
            other => other,
        })?;
        Ok(cfg)
    }

    /// Reads and parses a config file.
    pub fn load(path: &Path, default_task: &str) -> Result<Self, CommonError> {
        let text = std::fs::read_to_string(path).map_err(|source| CommonError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text, &path.display().to_string(), default_task)
    }

    /// The resolved config as TOML (what goes into the run directory).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("config serialises")
    }

    /// The task (validated).
    pub fn task_spec(&self) -> Task {
        task(&self.task).expect("validated task")
    }

    /// Gymnasium id of the learner-domain environment.
    pub fn env_id(&self) -> &'static str {
        self.task_spec().learner_env
    }

    /// Gymnasium id of the expert-domain environment.
    pub fn expert_env_id(&self) -> &'static str {
        self.task_spec().expert_env
    }

    /// The mean return at which training stops early, if any: `run.target_return` (`trpo`) or
    /// the benchmark-only `run.benchmark_target_return` (imitation methods and controls).
    /// [`Config::validate`] lets at most one of them be set, each only where it belongs.
    pub fn stop_target(&self) -> Option<f64> {
        self.run.target_return.or(self.run.benchmark_target_return)
    }

    /// The stop-rule keys: which algorithm may use which, and finite values. The error: the
    /// key, and why (one line).
    fn validate_stop_rule(&self) -> Result<(), (&'static str, String)> {
        let algo = self.algo.as_str();
        for (key, v) in [
            ("run.target_return", self.run.target_return),
            (
                "run.benchmark_target_return",
                self.run.benchmark_target_return,
            ),
        ] {
            if v.is_some_and(|x| !x.is_finite()) {
                return Err((key, "must be finite".into()));
            }
        }
        if self.run.target_return.is_some() && algo != "trpo" {
            return Err((
                "run.target_return",
                format!(
                    "would stop `{algo}` on the learner domain's true return, which an imitation \
                     method or a control must never see: leave the key out or set it to \"off\" \
                     (`{algo}` trains for `run.total_env_steps`); a time-to-threshold benchmark \
                     uses `run.benchmark_target_return`"
                ),
            ));
        }
        if self.run.benchmark_target_return.is_some() {
            match algo {
                "dail-gan" | "dail-gan-tp" | "gwil" | "gail" | "const-reward" => {}
                "trpo" => {
                    return Err((
                        "run.benchmark_target_return",
                        "is for imitation methods and controls: `trpo` trains on the env \
                         reward, so its stop rule is `run.target_return`"
                            .into(),
                    ))
                }
                _ => {
                    return Err((
                        "run.benchmark_target_return",
                        format!("has nothing to stop: `{algo}` trains no policy on rollouts"),
                    ))
                }
            }
        }
        Ok(())
    }

    /// Checks every value range; the error names the key.
    pub fn validate(&self) -> Result<(), CommonError> {
        task(&self.task)?;
        if !ALGOS.contains(&self.algo.as_str()) {
            return Err(unknown("algo", &self.algo, &ALGOS));
        }
        let bad = |key: &str, why: &str| {
            Err(CommonError::Config {
                origin: "config".into(),
                msg: format!("`{key}` {why}"),
            })
        };
        if self.actors == 0 {
            return bad("actors", "must be at least 1");
        }
        if self.actors > self.transport.max_actors {
            return bad(
                "actors",
                &format!(
                    "is {} but transport.max_actors is {}",
                    self.actors, self.transport.max_actors
                ),
            );
        }
        if self.actor.envs_per_actor == 0 {
            return bad("actor.envs_per_actor", "must be at least 1");
        }
        if self.actor.fragment_steps == 0 {
            return bad("actor.fragment_steps", "must be at least 1");
        }
        if self.trpo.batch_steps == 0 {
            return bad("trpo.batch_steps", "must be at least 1");
        }
        if !(0.0..=1.0).contains(&self.trpo.gamma) {
            return bad("trpo.gamma", "must lie in [0, 1]");
        }
        if !(0.0..=1.0).contains(&self.trpo.gae_lambda) {
            return bad("trpo.gae_lambda", "must lie in [0, 1]");
        }
        if self.trpo.max_kl <= 0.0 || !self.trpo.max_kl.is_finite() {
            return bad("trpo.max_kl", "must be positive");
        }
        if self.trpo.cg_iters == 0 {
            return bad("trpo.cg_iters", "must be at least 1");
        }
        if !(self.trpo.line_search_shrink > 0.0 && self.trpo.line_search_shrink < 1.0) {
            return bad("trpo.line_search_shrink", "must lie in (0, 1)");
        }
        if !(self.trpo.fvp_subsample > 0.0 && self.trpo.fvp_subsample <= 1.0) {
            return bad("trpo.fvp_subsample", "must lie in (0, 1]");
        }
        if self.trpo.vf_minibatch == 0 {
            return bad("trpo.vf_minibatch", "must be at least 1");
        }
        if self.policy.hidden.is_empty() || self.policy.hidden.contains(&0) {
            return bad("policy.hidden", "must list at least one non-zero width");
        }
        if self.policy.value_hidden.is_empty() || self.policy.value_hidden.contains(&0) {
            return bad(
                "policy.value_hidden",
                "must list at least one non-zero width",
            );
        }
        if self.transport.max_actors == 0 || self.transport.max_actors > 256 {
            return bad("transport.max_actors", "must lie in 1..=256");
        }
        if self.transport.heartbeat_ms == 0
            || self.transport.heartbeat_timeout_ms <= self.transport.heartbeat_ms
        {
            return bad(
                "transport.heartbeat_timeout_ms",
                "must exceed transport.heartbeat_ms (> 0)",
            );
        }
        if !self.transport.listen.is_empty() && !self.transport.connect.is_empty() {
            return bad(
                "transport.listen",
                "a host either listens (the learner's) or connects (an actor host's), not both",
            );
        }
        if !(1..=4096).contains(&self.transport.bridge_fragment_queue) {
            return bad("transport.bridge_fragment_queue", "must lie in 1..=4096");
        }
        if !(100..=1_000_000).contains(&self.transport.bridge_poll_us) {
            return bad("transport.bridge_poll_us", "must lie in 100..=1000000");
        }
        let domain = &self.transport.domain;
        let domain_ok = domain.len() <= 32
            && domain
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if !domain_ok {
            return bad(
                "transport.domain",
                "must be at most 32 characters of [A-Za-z0-9_-]",
            );
        }
        if self.bc.epochs == 0 || self.bc.minibatch == 0 || self.bc.lr.is_nan() || self.bc.lr <= 0.0
        {
            return bad("bc", "epochs, minibatch and lr must be positive");
        }
        self.dail_gan.validate_as("dail_gan")?;
        self.gail.validate_as("gail")?;
        self.dail_gan_tp.validate()?;
        self.gwil.validate()?;
        self.gama_pa.validate()?;
        if self.run.final_eval_episodes == 0 {
            return bad("run.final_eval_episodes", "must be at least 1");
        }
        if let Err(e) = self.validate_stop_rule() {
            return bad(e.0, &e.1);
        }
        let t = self.task_spec();
        let expert_demos_bc = matches!(self.algo.as_str(), "dail-gan" | "dail-gan-tp" | "gwil");
        if expert_demos_bc && self.bc.warm_start && t.expert_env != t.learner_env {
            return bad(
                "bc.warm_start",
                "needs the same environment in both domains (the expert-domain demonstrations \
                 train the learner's policy)",
            );
        }
        for (key, d, env) in [
            ("expert_domain", &self.expert_domain, t.expert_env),
            ("learner_domain", &self.learner_domain, t.learner_env),
        ] {
            d.validate(key, env)?;
        }
        Ok(())
    }
}

fn unknown(key: &str, got: &str, expected: &[&str]) -> CommonError {
    CommonError::Config {
        origin: "config".into(),
        msg: format!(
            "unknown {key} '{got}' (expected one of: {})",
            expected.join(", ")
        ),
    }
}

/// Recursive table merge: keys of `over` replace those of `base`; tables merge key by key.
fn merge(base: &mut toml::Value, over: toml::Value) {
    match (base, over) {
        (toml::Value::Table(b), toml::Value::Table(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) if slot.is_table() && v.is_table() => merge(slot, v),
                    _ => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, o) => *b = o,
    }
}

/// TOML errors span several lines (with a source excerpt); this keeps the message on one line.
pub fn one_line(s: &str) -> String {
    s.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('|') && !l.chars().all(|c| c == '^'))
        .collect::<Vec<_>>()
        .join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_for_every_task() {
        for t in TASKS {
            Config::for_task(t.name).unwrap().validate().unwrap();
        }
    }

    #[test]
    fn acrobot_to_cart_pole_gives_imitation_and_its_controls_trpo_s_budget() {
        for algo in ["gwil", "const-reward", "dail-gan-tp", "trpo"] {
            let c = Config::for_task_algo("dmc-acrobot-cartpole", algo).unwrap();
            assert_eq!(c.run.total_env_steps, DMC_ACROBOT_CARTPOLE_STEPS, "{algo}");
            let c = Config::for_task_algo("dmc-pendulum-cartpole", algo).unwrap();
            let want = if algo == "trpo" {
                DMC_TRPO_STEPS
            } else {
                DMC_IMITATION_STEPS
            };
            assert_eq!(c.run.total_env_steps, want, "{algo}");
        }
        assert_eq!(DMC_ACROBOT_CARTPOLE_STEPS, DMC_TRPO_STEPS);
    }

    #[test]
    fn a_bc_warm_start_needs_one_environment_in_both_domains() {
        let mut c = Config::for_task_algo("pendulum-cartpole", "dail-gan").unwrap();
        c.bc.warm_start = true;
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("bc.warm_start"), "{e}");
        let mut c = Config::for_task_algo("hammer", "dail-gan").unwrap();
        c.bc.warm_start = true;
        c.validate().unwrap();
        let mut c = Config::for_task_algo("pendulum-cartpole", "gail").unwrap();
        c.bc.warm_start = true;
        c.validate().unwrap();
        let mut c = Config::for_task_algo("pendulum-cartpole", "dail-gan-tp").unwrap();
        c.bc.warm_start = true;
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("bc.warm_start"), "{e}");
        let mut c = Config::for_task_algo("door", "dail-gan-tp").unwrap();
        c.bc.warm_start = true;
        c.validate().unwrap();
    }

    #[test]
    fn third_person_keys_are_validated_and_sized_per_task() {
        let e = Config::from_toml_str(
            "algo = \"dail-gan-tp\"\n[dail_gan_tp]\nlearner_share = 2.0\n",
            "f.toml",
            "cartpole",
        )
        .unwrap_err();
        assert!(e.to_string().contains("dail_gan_tp.learner_share"), "{e}");
        let e =
            Config::from_toml_str("[dail_gan_tp]\nbeta = 1.0\n", "f.toml", "cartpole").unwrap_err();
        let s = one_line(&std::error::Error::source(&e).unwrap().to_string());
        assert!(s.contains("beta"), "{s}");
        // The Adroit tasks get the high-dimensional sizes, the others the low-dimensional ones.
        let door = Config::for_task_algo("door", "dail-gan-tp").unwrap();
        assert_eq!(door.dail_gan_tp, DailGanTpConfig::high_dim());
        let pc = Config::for_task_algo("pendulum-cartpole", "dail-gan-tp").unwrap();
        assert_eq!(pc.dail_gan_tp, DailGanTpConfig::default());
    }

    #[test]
    fn unknown_key_is_named() {
        let e = Config::from_toml_str("[trpo]\nmax_kll = 0.1\n", "x.toml", "cartpole").unwrap_err();
        // The file is the message, the parser's error (naming the key) its source.
        assert_eq!(e.to_string(), "x.toml");
        let s = one_line(&std::error::Error::source(&e).unwrap().to_string());
        assert!(s.contains("max_kll"), "{s}");
        assert!(!s.contains('\n'), "{s}");
    }

    #[test]
    fn wrong_type_is_named() {
        let e = Config::from_toml_str("seed = \"zero\"\n", "x.toml", "cartpole").unwrap_err();
        let source = std::error::Error::source(&e).unwrap().to_string();
        assert!(source.contains("seed"), "{source}");
    }

    #[test]
    fn user_values_override_task_defaults() {
        let c = Config::from_toml_str(
            "task = \"pendulum\"\n[trpo]\nmax_kl = 0.02\n",
            "x",
            "cartpole",
        )
        .unwrap();
        assert_eq!(c.task, "pendulum");
        assert_eq!(c.trpo.max_kl, 0.02);
        assert_eq!(c.trpo.gamma, 0.9, "pendulum default kept");
    }

    #[test]
    fn out_of_range_is_named() {
        let e = Config::from_toml_str("actors = 0\n", "x", "cartpole").unwrap_err();
        assert!(e.to_string().contains("actors"), "{e}");
        let e = Config::from_toml_str("task = \"walker\"\n", "x", "cartpole").unwrap_err();
        assert!(e.to_string().contains("walker"), "{e}");
    }

    #[test]
    fn adroit_tasks_shift_the_learner_domain_only() {
        let c = Config::for_task_algo("door", "dail-gan").unwrap();
        assert_eq!(c.env_id(), DOOR_ENV);
        assert_eq!(c.learner_domain.door_panel_friction, Some(4.0));
        assert!(c.expert_domain.is_nominal());
        let h = Config::for_task("hammer").unwrap();
        assert_eq!(h.learner_domain.hammer_object_mass, Some(1.0));
        assert_eq!(h.learner_domain.door_panel_friction, None);
        assert!(h.expert_domain.is_nominal());
        assert_eq!(
            default_demo_path(HAMMER_ENV),
            "third_party/demos/hammer.npz"
        );
        assert_eq!(default_demo_path("Pendulum-v1"), "demos/pendulum.npz");
        assert_eq!(
            random_demo_path(DMC_CARTPOLE_ENV),
            "demos/dmc-cartpole-random.npz"
        );
        assert_eq!(
            random_demo_path(DOOR_ENV),
            format!("{ADROIT_DEMO_DIR}/door-random.npz")
        );
    }

    #[test]
    fn a_domain_shift_must_fit_its_environment() {
        let e = Config::from_toml_str(
            "task = \"hammer\"\n[learner_domain]\ndoor_panel_friction = 2.0\n",
            "x",
            "cartpole",
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("learner_domain.door_panel_friction"),
            "{e}"
        );
        let e = Config::from_toml_str(
            "task = \"cartpole\"\n[expert_domain]\nhammer_object_mass = 2.0\n",
            "x",
            "cartpole",
        )
        .unwrap_err();
        assert!(e.to_string().contains("AdroitHandHammer-v1 only"), "{e}");
        let e = Config::from_toml_str(
            "task = \"door\"\n[learner_domain]\ndoor_panel_friction = -1.0\n",
            "x",
            "cartpole",
        )
        .unwrap_err();
        assert!(e.to_string().contains("positive"), "{e}");
        // Back to the nominal domain: the key left out of a file keeps the task default, so
        // a user says so by a value equal to the model file's.
        let c = Config::from_toml_str(
            "task = \"door\"\n[learner_domain]\ndoor_panel_friction = 1.0\n",
            "x",
            "cartpole",
        )
        .unwrap();
        assert_eq!(c.learner_domain.door_panel_friction, Some(1.0));
    }

    #[test]
    fn round_trips_through_toml() {
        let c = Config::for_task("acrobot").unwrap();
        let back = Config::from_toml_str(&c.to_toml(), "x", "cartpole").unwrap();
        assert_eq!(c, back);
    }
    /// The error of loading `text` as `f.toml` on top of the cartpole defaults: one line that
    /// names the file.
    fn load_error(text: &str) -> String {
        let e = crate::error::error_chain(
            &Config::from_toml_str(text, "f.toml", "cartpole").unwrap_err(),
        );
        assert!(!e.contains('\n'), "{e}");
        assert!(e.starts_with("f.toml: "), "{e}");
        e
    }

    #[test]
    fn only_trpo_accepts_a_target_return() {
        for algo in ALGOS {
            let text = format!("algo = \"{algo}\"\n[run]\ntarget_return = 475.0\n");
            if algo == "trpo" {
                let c = Config::from_toml_str(&text, "f.toml", "cartpole").unwrap();
                assert_eq!(c.stop_target(), Some(475.0));
                continue;
            }
            let e = load_error(&text);
            assert!(e.contains("`run.target_return`"), "{algo}: {e}");
            assert!(e.contains(&format!("`{algo}`")), "{algo}: {e}");
            assert!(e.contains("true return"), "says why: {e}");
            assert!(
                e.contains("benchmark_target_return"),
                "says what instead: {e}"
            );
        }
        // `dail train --algo gail --config configs/cartpole.toml`: the flag replaces the file's
        // `algo`, the file's threshold stays and is refused.
        let e = load_error("algo = \"gail\"\ntask = \"cartpole\"\n[run]\ntarget_return = 475\n");
        assert!(e.contains("`gail`"), "{e}");
    }

    #[test]
    fn a_task_default_threshold_applies_to_trpo_only() {
        for t in TASKS {
            for algo in ALGOS {
                let c = Config::from_toml_str(&format!("algo = \"{algo}\"\n"), "x", t.name)
                    .unwrap_or_else(|e| panic!("{} {algo}: {e}", t.name));
                // Adroit and dm_control have no solved threshold: TRPO trains its budget.
                let fixed = is_adroit(c.env_id()) || is_dmc(c.env_id());
                assert_eq!(
                    c.stop_target().is_some(),
                    algo == "trpo" && !fixed,
                    "{} {algo}: {:?}",
                    t.name,
                    c.stop_target()
                );
            }
        }
    }

    #[test]
    fn off_switches_the_task_default_off_and_survives_the_run_directory() {
        let on = Config::from_toml_str("", "x", "cartpole").unwrap();
        assert_eq!(on.stop_target(), Some(475.0), "CartPole's TRPO default");
        let off =
            Config::from_toml_str("[run]\ntarget_return = \"off\"\n", "x", "cartpole").unwrap();
        assert_eq!(off.stop_target(), None);
        // The resolved config (what the learner reads from the run directory) says "off"
        // instead of leaving the key out, which would bring the default back.
        let text = off.to_toml();
        assert!(text.contains("target_return = \"off\""), "{text}");
        let back = Config::from_toml_str(&text, "run/config.toml", "cartpole").unwrap();
        assert_eq!(back.stop_target(), None);
        assert_eq!(back, off);
        // Off is what every other algorithm has anyway, so it is accepted there too.
        let gail = Config::from_toml_str(
            "algo = \"gail\"\n[run]\ntarget_return = \"off\"\n",
            "x",
            "cartpole",
        )
        .unwrap();
        assert_eq!(gail.stop_target(), None);
        // A whole number is a return; any other word is refused, naming the key.
        let c = Config::from_toml_str("[run]\ntarget_return = 500\n", "x", "cartpole").unwrap();
        assert_eq!(c.stop_target(), Some(500.0));
        let e = load_error("[run]\ntarget_return = \"none\"\n");
        assert!(e.contains("target_return") && e.contains("\"off\""), "{e}");
        let e = load_error("[run]\ntarget_return = nan\n");
        assert!(e.contains("`run.target_return` must be finite"), "{e}");
    }

    #[test]
    fn the_benchmark_key_stops_online_imitation_and_controls_only() {
        for algo in ALGOS {
            let text = format!("algo = \"{algo}\"\n[run]\nbenchmark_target_return = 475.0\n");
            match algo {
                "dail-gan" | "dail-gan-tp" | "gwil" | "gail" | "const-reward" => {
                    let c = Config::from_toml_str(&text, "f.toml", "pendulum-cartpole").unwrap();
                    assert_eq!(c.stop_target(), Some(475.0), "{algo}");
                    assert_eq!(c.run.target_return, None, "{algo}");
                    let back = Config::from_toml_str(&c.to_toml(), "x", "cartpole").unwrap();
                    assert_eq!(back, c, "{algo}");
                }
                _ => {
                    let e = load_error(&text);
                    assert!(e.contains("`run.benchmark_target_return`"), "{algo}: {e}");
                    assert!(e.contains(&format!("`{algo}`")), "{algo}: {e}");
                }
            }
        }
        let e = load_error("algo = \"trpo\"\n[run]\nbenchmark_target_return = 475.0\n");
        assert!(
            e.contains("`run.target_return`"),
            "names TRPO's own key: {e}"
        );
    }
}
