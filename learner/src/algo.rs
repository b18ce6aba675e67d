//! Where the policy's reward comes from, per algorithm — the only place that decides it.
//!
//! | `--algo`       | reward of learner row (s_t, a_t)                         | data it learns from |
//! |----------------|----------------------------------------------------------|---------------------|
//! | `trpo`         | the environment's reward (the paper's upper bound)        | env reward |
//! | `const-reward` | `[const_reward] value` per step (+1: survival-bias control) | nothing |
//! | `dail-gan`     | D(F(s, a)) as configured in `[dail_gan]`                  | expert-domain demos |
//! | `dail-gan-tp`  | D_R(F(s)) as configured in `[dail_gan_tp]` (see [`crate::dail_gan_tp`]) | expert-domain demos and random-policy episodes |
//! | `gwil`         | its share of a Gromov–Wasserstein coupling of its episode with an expert trajectory (`[gwil]`, see [`crate::gwil`]) | one expert-domain demonstration |
//! | `gail`         | same-domain discriminator on (s, a) (`[gail]`)            | learner-domain demos |
//! | `bc`           | — (offline: maximum likelihood on the demos, no updates)  | learner-domain demos |
//! | `random`       | — (uniform random actions, no training)                   | nothing |
//! | `gama-pa`      | — (the untrained policy explores for the dynamics model; then alignment and zero-shot adaptation, see [`crate::gama_pa`]) | both domains' demos |
//!
//! Architecture Invariant: imitation algorithms never read [`Batch::env_rewards`]; actors send
//! the env reward for logging and for `trpo` only (a test replaces it by garbage and checks
//! that updates are bit-identical).

use std::path::Path;

use dail_common::config::{env_short_name, random_demo_path, Config, DomainConfig};
use dail_common::dail_gan_config::TerminalReward;
use dail_common::demos::{DemoError, DemoExpectation, Demos};
use dail_common::env_spec::{ActionSpace, EnvSpec};
use rand::Rng;
use serde_json::{json, Map, Value};

use crate::dail_gan::{ActionKind, DailGan, DailGanState, DomainDims, Transitions};
use crate::dail_gan_tp::{DailGanTp, DailGanTpState};
use crate::error::LearnerError;
use crate::gama_pa::{GamaPa, GamaPaInputs};
use crate::gwil::{Gwil, GwilState};
use crate::rollout::Batch;

/// Demonstration rows with their within-episode step indices.
#[derive(Debug, Clone)]
pub struct DemoRows {
    /// The loaded demonstrations.
    pub demos: Demos,
    /// Step index of every row.
    pub t: Vec<u32>,
}

impl DemoRows {
    /// Loads and validates `path` against `spec`, keeping at most `max_episodes` (0: all).
    pub fn load(path: &str, spec: &EnvSpec, max_episodes: usize) -> Result<Self, LearnerError> {
        let discrete = match spec.action_space {
            ActionSpace::Discrete(n) => Some(n),
            ActionSpace::Box { .. } => None,
        };
        let expect = DemoExpectation {
            env_id: spec.id,
            obs_dim: spec.obs_dim,
            act_dim: spec.action_space.dim(),
            discrete_actions: discrete,
        };
        let mut demos = Demos::load(Path::new(path), &expect).map_err(|e| {
            let hint = match e {
                DemoError::NotFound { .. } => format!(
                    " (make them with `dail demos --env {} --out {path}`)",
                    env_short_name(spec.id)
                ),
                _ => String::new(),
            };
            LearnerError::Demos { hint, source: e }
        })?;
        if max_episodes > 0 && demos.episodes() > max_episodes {
            let (start, len) = demos.episode(max_episodes - 1);
            let rows = start + len;
            demos.observations.truncate(rows * spec.obs_dim);
            demos.actions.truncate(rows * spec.action_space.dim());
            demos.rewards.truncate(rows);
            demos.episode_starts.truncate(max_episodes);
            demos.episode_lengths.truncate(max_episodes);
            demos.meta.episodes = max_episodes;
        }
        let mut t = Vec::with_capacity(demos.rows());
        for i in 0..demos.episodes() {
            let (_, len) = demos.episode(i);
            t.extend(0..len as u32);
        }
        Ok(Self { demos, t })
    }

    /// The rows as [`Transitions`].
    pub fn transitions(&self) -> Transitions<'_> {
        Transitions {
            obs: &self.demos.observations,
            actions: &self.demos.actions,
            t: &self.t,
            len: self.demos.rows(),
        }
    }
}

/// The domain shape of an env, as DAIL-GAN sees it.
pub fn domain(spec: &EnvSpec) -> DomainDims {
    DomainDims {
        obs_dim: spec.obs_dim,
        action: match &spec.action_space {
            ActionSpace::Discrete(n) => ActionKind::Discrete(*n),
            ActionSpace::Box { low, high } => ActionKind::Continuous {
                dim: low.len(),
                low: low.clone(),
                high: high.clone(),
            },
        },
    }
}

/// The reward source of a run.
pub enum Algo {
    /// The environment's reward.
    Trpo,
    /// A constant per step (`[const_reward] value`).
    ConstReward(f32),
    /// DAIL-GAN from expert-domain demonstrations.
    DailGan {
        /// F, G, D.
        gan: Box<DailGan>,
        /// Expert-domain demonstrations.
        expert: DemoRows,
        /// TRPO's discount, for `terminal_reward = absorbing`.
        gamma: f64,
    },
    /// Third-person DAIL-GAN from expert-domain demonstrations and non-expert episodes.
    DailGanTp {
        /// F, D_R, D_D.
        tp: Box<DailGanTp>,
        /// Expert-domain demonstrations (`E+`).
        expert: DemoRows,
        /// Expert-domain non-expert episodes (`E−`).
        non_expert: Box<DemoRows>,
        /// TRPO's discount, for `terminal_reward = absorbing`.
        gamma: f64,
    },
    /// GWIL from one expert-domain demonstration.
    Gwil {
        /// The expert trajectory's geometry and the episodes in progress.
        gwil: Box<Gwil>,
        /// Expert-domain demonstrations (one episode of them is the expert trajectory).
        expert: DemoRows,
    },
    /// Same-domain GAIL from learner-domain demonstrations.
    Gail {
        /// The discriminator (DAIL-GAN's machinery with both domains equal, see `[gail]`).
        gan: Box<DailGan>,
        /// Learner-domain demonstrations.
        expert: DemoRows,
        /// TRPO's discount, for `terminal_reward = absorbing`.
        gamma: f64,
    },
    /// Behavioural cloning (offline).
    Bc,
    /// Uniform random actions (no training).
    Random,
    /// GAMA-PA: exploration rows for its dynamics model, then alignment and adaptation when
    /// the run finishes.
    GamaPa(Box<GamaPa>),
}

impl Algo {
    /// Builds the reward source of `cfg` for a learner domain `learner`, with `expert` the
    /// expert domain's spec.
    pub fn new(
        cfg: &Config,
        expert: &EnvSpec,
        learner: &EnvSpec,
        rng: &mut impl Rng,
    ) -> Result<Self, LearnerError> {
        Ok(match cfg.algo.as_str() {
            "trpo" => Algo::Trpo,
            "const-reward" => Algo::ConstReward(cfg.const_reward.value),
            "bc" => Algo::Bc,
            "random" => Algo::Random,
            "gama-pa" => {
                let e = DemoRows::load(&cfg.demos.expert, expert, cfg.demos.max_episodes)?;
                let l = DemoRows::load(&cfg.demos.learner, learner, cfg.demos.max_episodes)?;
                // `dail demos` records in the nominal physics; a shifted learner domain (the
                // Adroit tasks) has no demonstrations of its own.
                let in_domain = cfg.learner_domain == DomainConfig::default();
                Algo::GamaPa(Box::new(GamaPa::new(GamaPaInputs {
                    cfg: cfg.gama_pa.clone(),
                    bc: cfg.bc.clone(),
                    policy: cfg.policy.clone(),
                    expert: e,
                    expert_dims: domain(expert),
                    learner: l,
                    learner_dims: domain(learner),
                    learner_demos_in_domain: in_domain,
                })))
            }
            "dail-gan" => {
                let rows = DemoRows::load(&cfg.demos.expert, expert, cfg.demos.max_episodes)?;
                let gan = DailGan::new(cfg.dail_gan.clone(), domain(expert), domain(learner), rng);
                Algo::DailGan {
                    gan: Box::new(gan),
                    expert: rows,
                    gamma: cfg.trpo.gamma,
                }
            }
            "dail-gan-tp" => {
                let rows = DemoRows::load(&cfg.demos.expert, expert, cfg.demos.max_episodes)?;
                let tcfg = &cfg.dail_gan_tp;
                let path = if tcfg.non_expert.is_empty() {
                    random_demo_path(expert.id)
                } else {
                    tcfg.non_expert.clone()
                };
                let non_expert = DemoRows::load(&path, expert, tcfg.non_expert_max_episodes)
                    .map_err(|e| match e {
                        LearnerError::Demos {
                            source: source @ DemoError::NotFound { .. },
                            ..
                        } => LearnerError::Demos {
                            hint: format!(
                                " (make them with `dail demos --env {} --random --out {path}`)",
                                env_short_name(expert.id)
                            ),
                            source,
                        },
                        other => other,
                    })?;
                let tp = DailGanTp::new(tcfg.clone(), domain(expert), domain(learner), rng);
                Algo::DailGanTp {
                    tp: Box::new(tp),
                    expert: rows,
                    non_expert: Box::new(non_expert),
                    gamma: cfg.trpo.gamma,
                }
            }
            "gwil" => {
                let rows = DemoRows::load(&cfg.demos.expert, expert, cfg.demos.max_episodes)?;
                let gwil = Gwil::new(cfg.gwil.clone(), &rows, domain(expert), domain(learner))?;
                Algo::Gwil {
                    gwil: Box::new(gwil),
                    expert: rows,
                }
            }
            "gail" => {
                let rows = DemoRows::load(&cfg.demos.learner, learner, cfg.demos.max_episodes)?;
                let gan = DailGan::new(cfg.gail.clone(), domain(learner), domain(learner), rng);
                Algo::Gail {
                    gan: Box::new(gan),
                    expert: rows,
                    gamma: cfg.trpo.gamma,
                }
            }
            other => unreachable!("validated algo {other}"),
        })
    }

    /// The discriminator networks' state, for rollback (None without a discriminator).
    pub fn gan_state(&self) -> Option<DiscriminatorState> {
        match self {
            Algo::DailGan { gan, .. } | Algo::Gail { gan, .. } => {
                Some(DiscriminatorState::Gan(gan.state()))
            }
            Algo::DailGanTp { tp, .. } => Some(DiscriminatorState::Tp(tp.state())),
            Algo::Gwil { gwil, .. } => Some(DiscriminatorState::Gwil(gwil.state())),
            _ => None,
        }
    }

    /// Restores what [`Algo::gan_state`] returned.
    pub fn restore_gan_state(&mut self, st: Option<DiscriminatorState>) {
        let ok = "state of this very network";
        match (self, st) {
            (
                Algo::DailGan { gan, .. } | Algo::Gail { gan, .. },
                Some(DiscriminatorState::Gan(s)),
            ) => {
                gan.load_state(s).expect(ok);
            }
            (Algo::DailGanTp { tp, .. }, Some(DiscriminatorState::Tp(s))) => {
                tp.load_state(s).expect(ok);
            }
            (Algo::Gwil { gwil, .. }, Some(DiscriminatorState::Gwil(s))) => gwil.load_state(s),
            (_, None) => {}
            _ => unreachable!("a state of another algorithm"),
        }
    }

    /// True for algorithms that do not train on rollouts.
    pub fn is_offline(&self) -> bool {
        matches!(self, Algo::Bc | Algo::Random)
    }

    /// Per-row rewards for `batch` (training the discriminator first where there is one), and
    /// namespaced metrics.
    pub fn rewards(&mut self, batch: &Batch, rng: &mut impl Rng) -> (Vec<f32>, Map<String, Value>) {
        let mut m = Map::new();
        let n = batch.len();
        let rewards = match self {
            Algo::Trpo => batch.env_rewards.clone(),
            Algo::ConstReward(v) => vec![*v; n],
            Algo::DailGan { gan, expert, gamma } | Algo::Gail { gan, expert, gamma } => {
                let learner = Transitions {
                    obs: &batch.obs,
                    actions: &batch.actions,
                    t: &batch.episode_step,
                    len: n,
                };
                let s = gan.train(&expert.transitions(), &learner, rng);
                m.insert("losses/discriminator".into(), json!(s.loss_d));
                m.insert("losses/gan".into(), json!(s.loss_gan));
                m.insert("losses/feature".into(), json!(s.loss_f));
                m.insert("losses/feature_generator".into(), json!(s.loss_fg));
                m.insert("gan/d_expert".into(), json!(s.d_expert));
                m.insert("gan/d_learner".into(), json!(s.d_learner));
                m.insert("gan/d_generated".into(), json!(s.d_generated));
                m.insert("gan/pair_step_gap".into(), json!(s.pair_step_gap));
                let absorbing = gan.config().terminal_reward == TerminalReward::Absorbing;
                let (r, neutral) = (gan.reward(&learner), gan.reward_sign_neutral(&learner));
                finish_rewards(r, &neutral, absorbing, batch, *gamma, &mut m)
            }
            Algo::DailGanTp {
                tp,
                expert,
                non_expert,
                gamma,
            } => {
                let learner = Transitions {
                    obs: &batch.obs,
                    actions: &batch.actions,
                    t: &batch.episode_step,
                    len: n,
                };
                let s = tp.train(
                    &expert.transitions(),
                    &non_expert.transitions(),
                    &learner,
                    rng,
                );
                m.insert("losses/behaviour".into(), json!(s.loss_behaviour));
                m.insert("losses/domain".into(), json!(s.loss_domain));
                m.insert("losses/feature_objective".into(), json!(s.loss_feature));
                m.insert("tp/domain_accuracy".into(), json!(s.domain_accuracy));
                m.insert("tp/expert_accuracy".into(), json!(s.expert_accuracy));
                m.insert(
                    "tp/learner_expert_prob".into(),
                    json!(s.learner_expert_prob),
                );
                let absorbing = tp.config().terminal_reward == TerminalReward::Absorbing;
                let (r, neutral) = (tp.reward(&learner), tp.reward_sign_neutral(&learner));
                finish_rewards(r, &neutral, absorbing, batch, *gamma, &mut m)
            }
            Algo::Gwil { gwil, .. } => {
                let (r, gm) = gwil.rewards(batch);
                m.extend(gm);
                m.insert("charts/reward_mean".into(), json!(mean(&r)));
                r
            }
            Algo::Bc | Algo::Random | Algo::GamaPa(_) => vec![0.0; n],
        };
        (rewards, m)
    }
}

/// What [`Algo::gan_state`] saves for a rollback: the networks of the algorithm's
/// discriminator machinery.
#[derive(Debug, Clone)]
pub enum DiscriminatorState {
    /// DAIL-GAN's or GAIL's F, G, D.
    Gan(DailGanState),
    /// Third-person DAIL-GAN's F, D_R, D_D.
    Tp(DailGanTpState),
    /// GWIL's reward statistics (`standardize = "all"`).
    Gwil(GwilState),
}

/// The last step of a discriminator reward, shared by DAIL-GAN, GAIL and the third-person
/// variant: absorbing terminations where configured, and the reward means logged.
fn finish_rewards(
    mut r: Vec<f32>,
    neutral: &[f32],
    absorbing: bool,
    batch: &Batch,
    gamma: f64,
    m: &mut Map<String, Value>,
) -> Vec<f32> {
    if absorbing {
        absorb_terminals(&mut r, &batch.terminated, gamma);
    }
    m.insert("charts/reward_mean".into(), json!(mean(&r)));
    m.insert(
        "charts/reward_sign_neutral_mean".into(),
        json!(mean(neutral)),
    );
    r
}

/// `terminal_reward = absorbing`: a terminated row is followed by an absorbing state that
/// repeats its reward forever, so it earns `r + γ r + γ² r + … = r / (1 − γ)`. Adding a
/// constant `c` to every reward then adds `c / (1 − γ)` to the value of every state, whether
/// the episode goes on or ends, so the episode's length is neither paid nor punished.
pub fn absorb_terminals(rewards: &mut [f32], terminated: &[bool], gamma: f64) {
    let scale = (1.0 / (1.0 - gamma)) as f32;
    for (r, &term) in rewards.iter_mut().zip(terminated) {
        if term {
            *r *= scale;
        }
    }
}

fn mean(v: &[f32]) -> f64 {
    v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rollout::Segment;
    use crate::trpo::Trpo;
    use dail_common::env_spec::env_spec;
    use dail_common::nn::Mlp;
    use dail_common::normalizer::ObsNormalizer;
    use dail_common::policy::Policy;
    use rand::SeedableRng;

    fn repo_demo(name: &str) -> String {
        let p = format!("{}/../demos/{name}.npz", env!("CARGO_MANIFEST_DIR"));
        assert!(
            Path::new(&p).is_file(),
            "{p} missing: it is committed; regenerate with `dail demos --env {name} --out demos/{name}.npz`"
        );
        p
    }

    /// A CartPole batch of random rows; `garbage` fills the env rewards with nonsense.
    fn batch(garbage: bool) -> Batch {
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let n = 300;
        let mut b = Batch::new(4, 1);
        for i in 0..n {
            for _ in 0..4 {
                b.obs.push(rng.gen_range(-0.2..0.2));
                b.next_obs.push(rng.gen_range(-0.2..0.2));
            }
            b.actions.push(f32::from(rng.gen_bool(0.5)));
            b.actor_logp.push(-std::f32::consts::LN_2);
            b.env_rewards
                .push(if garbage { 1e6 * (i as f32).sin() } else { 1.0 });
            b.episode_step.push((i % 100) as u32);
            b.terminated.push(i % 100 == 99);
            b.truncated.push(false);
        }
        b.segments.push(Segment {
            start: 0,
            len: n,
            ..Segment::default()
        });
        b
    }

    fn run(algo_name: &str, garbage: bool) -> (Vec<f32>, Vec<f32>) {
        let mut cfg = Config::for_task_algo("pendulum-cartpole", algo_name).unwrap();
        cfg.demos.expert = repo_demo("pendulum");
        cfg.demos.learner = repo_demo("cartpole");
        cfg.dail_gan_tp.non_expert = repo_demo("pendulum-random");
        let (e, l) = (
            env_spec("Pendulum-v1").unwrap(),
            env_spec("CartPole-v1").unwrap(),
        );
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let mut algo = Algo::new(&cfg, &e, &l, &mut rng).unwrap();
        let policy = Policy::for_run(&cfg, &l, &mut rng);
        let value = Mlp::new(&[4, 64, 64, 1], cfg.policy.activation, 1.0, &mut rng);
        let mut trpo = Trpo::new(policy, value, cfg.trpo.clone());
        let b = batch(garbage);
        let (rewards, _) = algo.rewards(&b, &mut rng);
        trpo.update(&b, &rewards, &ObsNormalizer::identity(4), &mut rng);
        (rewards, trpo.policy.params())
    }

    /// Imitation algorithms never see the env reward: garbage in its place changes nothing.
    #[test]
    fn imitation_updates_ignore_env_rewards() {
        for algo in ["dail-gan", "dail-gan-tp", "gwil", "gail", "const-reward"] {
            let (r1, p1) = run(algo, false);
            let (r2, p2) = run(algo, true);
            assert_eq!(r1, r2, "{algo}: rewards depend on the env reward");
            assert_eq!(p1, p2, "{algo}: policy update depends on the env reward");
        }
        // And the check has teeth: TRPO on the true reward does see it.
        let (_, p1) = run("trpo", false);
        let (_, p2) = run("trpo", true);
        assert_ne!(p1, p2);
    }

    /// With an absorbing terminal state, a constant added to every reward changes the
    /// discounted return of a terminated episode exactly as it changes an endless one's.
    #[test]
    fn absorbing_terminals_make_returns_shift_invariant() {
        let gamma = 0.99;
        let ret = |r: &[f32]| -> f64 {
            r.iter()
                .rev()
                .fold(0.0, |acc, &x| f64::from(x) + gamma * acc)
        };
        let base = [0.5f32, -0.2, 0.3, 1.0];
        let term = [false, false, false, true];
        let c = 3.0f32;
        let mut a = base;
        absorb_terminals(&mut a, &term, gamma);
        let mut b = base.map(|x| x + c);
        absorb_terminals(&mut b, &term, gamma);
        // A never-ending episode gains c / (1 − γ); so must the terminated one.
        let gain = ret(&b) - ret(&a);
        assert!((gain - f64::from(c) / (1.0 - gamma)).abs() < 1e-3, "{gain}");
        // Without the absorbing state the gain depends on the length (here 4 steps).
        let short = ret(&base.map(|x| x + c)) - ret(&base);
        assert!(short < 4.0 * f64::from(c), "{short}");
        // Rows that did not terminate are untouched.
        assert_eq!(&a[..3], &base[..3]);
        assert!((a[3] - 100.0).abs() < 1e-3);
    }

    #[test]
    fn missing_demos_are_a_clear_error() {
        let mut cfg = Config::for_task_algo("pendulum-cartpole", "dail-gan").unwrap();
        cfg.demos.expert = "/nonexistent/pendulum.npz".into();
        let (e, l) = (
            env_spec("Pendulum-v1").unwrap(),
            env_spec("CartPole-v1").unwrap(),
        );
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let err = match Algo::new(&cfg, &e, &l, &mut rng) {
            Ok(_) => panic!("missing demos accepted"),
            Err(e) => e.to_string(),
        };
        assert!(err.contains("/nonexistent/pendulum.npz"), "{err}");
    }

    /// Missing non-expert episodes are named, with the command that makes them.
    #[test]
    fn missing_non_expert_episodes_say_how_to_make_them() {
        let mut cfg = Config::for_task_algo("pendulum-cartpole", "dail-gan-tp").unwrap();
        cfg.demos.expert = repo_demo("pendulum");
        cfg.dail_gan_tp.non_expert = "/nonexistent/pendulum-random.npz".into();
        let (e, l) = (
            env_spec("Pendulum-v1").unwrap(),
            env_spec("CartPole-v1").unwrap(),
        );
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let err = match Algo::new(&cfg, &e, &l, &mut rng) {
            Ok(_) => panic!("missing non-expert episodes accepted"),
            Err(e) => dail_common::error::error_chain(&e),
        };
        assert!(err.contains("/nonexistent/pendulum-random.npz"), "{err}");
        assert!(err.contains("dail demos --env pendulum --random"), "{err}");
        // Episodes of the learner's env are not the expert domain's.
        cfg.dail_gan_tp.non_expert = repo_demo("cartpole-random");
        assert!(Algo::new(&cfg, &e, &l, &mut rng).is_err());
    }

    /// A rollback restores the third-person networks exactly: the next update after it equals
    /// the one before it.
    #[test]
    fn a_third_person_rollback_restores_every_network() {
        let mut cfg = Config::for_task_algo("pendulum-cartpole", "dail-gan-tp").unwrap();
        cfg.demos.expert = repo_demo("pendulum");
        cfg.dail_gan_tp.non_expert = repo_demo("pendulum-random");
        let (e, l) = (
            env_spec("Pendulum-v1").unwrap(),
            env_spec("CartPole-v1").unwrap(),
        );
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let mut algo = Algo::new(&cfg, &e, &l, &mut rng).unwrap();
        let b = batch(false);
        let saved = algo.gan_state();
        assert!(matches!(saved, Some(DiscriminatorState::Tp(_))));
        let (r1, m1) = algo.rewards(&b, &mut rand::rngs::StdRng::seed_from_u64(7));
        for key in [
            "losses/behaviour",
            "losses/domain",
            "tp/domain_accuracy",
            "tp/expert_accuracy",
            "charts/reward_mean",
        ] {
            assert!(m1[key].as_f64().unwrap().is_finite(), "{key}: {m1:?}");
        }
        algo.restore_gan_state(saved);
        let (r2, m2) = algo.rewards(&b, &mut rand::rngs::StdRng::seed_from_u64(7));
        assert_eq!(r1, r2);
        assert_eq!(m1, m2);
    }

    #[test]
    fn demos_of_the_wrong_domain_are_refused() {
        let mut cfg = Config::for_task_algo("pendulum-cartpole", "dail-gan").unwrap();
        cfg.demos.expert = repo_demo("cartpole");
        let (e, l) = (
            env_spec("Pendulum-v1").unwrap(),
            env_spec("CartPole-v1").unwrap(),
        );
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        assert!(Algo::new(&cfg, &e, &l, &mut rng).is_err());
    }
}
