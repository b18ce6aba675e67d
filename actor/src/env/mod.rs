//! Gymnasium 1.x classic-control environments, reimplemented bit-for-bit, and the MuJoCo Adroit
//! tasks of gymnasium-robotics ([`adroit`]).
//!
//! [`make_env`] builds `CartPole-v1`, `Acrobot-v1`, `Pendulum-v1`, `AdroitHandDoor-v1` or
//! `AdroitHandHammer-v1` as a boxed [`Env`]; [`make_env_with`] builds an Adroit task in a shifted
//! domain ([`AdroitDomain`]). Each classic-control one
//! reproduces Gymnasium's `gymnasium.make(ID)` (the raw environment plus the `TimeLimit`
//! wrapper): the same constants, the same floating-point operations in the same order and
//! precision (float64 physics, float32 observations, Pendulum's float32 torque terms), the
//! same reward, termination and truncation. The unit tests replay trajectories recorded with
//! real Gymnasium (`scripts/gym_reference.py`, data in `actor/tests/data/gym/`) and match
//! them to 1e-6 (in practice exactly).
//!
//! Semantics shared by all environments:
//! * `terminated` comes from the environment itself, `truncated` from the time limit:
//!   `truncated = elapsed_steps >= max_episode_steps`, independent of `terminated`, so both
//!   can be true on the same step. Stepping on after either flag is allowed, as in Gymnasium
//!   (`truncated` then stays true).
//! * [`Env::reset`] and [`Env::set_state`] restart the step counter; stepping a fresh
//!   environment before either is an error ([`EnvError::ResetNeeded`]), like Gymnasium's
//!   `OrderEnforcing`.
//! * `reset` draws from Gymnasium's initial-state distribution, but with the caller's
//!   `StdRng`, not numpy's stream.
//! * `step` and `reset` do not allocate.
//!
//! [`replay`] parses action files and replays a fixed action sequence from a given state.
//!
//! The Adroit tasks run MuJoCo 3.17.0; they match gymnasium-robotics 1.4.2 except for the sign of
//! one reward term (see [`adroit`]), and report a per-step success flag
//! ([`Env::info_success`]).
//!
//! The dm_control suite's swing-up tasks `dm_control/pendulum-swingup-v0`,
//! `dm_control/cartpole-swingup-v0` and `dm_control/acrobot-swingup-v0` (the ids Gymnasium
//! registers through Shimmy) run on the same MuJoCo and match dm_control 1.0.50 (see [`dmc`]);
//! [`make_env`] builds them too. What the MuJoCo envs share is in `env/mujoco.rs`.
//!
//! [`synthetic::Synthetic`] has any of these environments' shapes and no physics: benchmarks
//! use it to measure everything but the environment (`[actor] synthetic_env`).

pub mod acrobot;
pub mod adroit;
pub mod cartpole;
pub mod dmc;
mod mujoco;
pub mod pendulum;
pub mod replay;
pub mod synthetic;

use rand::rngs::StdRng;

pub use adroit::AdroitDomain;

pub use dail_common::env_spec::{ActionSpace, EnvSpec, ENV_IDS};

/// What one [`Env::step`] returns besides the observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepResult {
    /// Reward of the step (Gymnasium's float64 reward).
    pub reward: f64,
    /// The environment reached a terminal state.
    pub terminated: bool,
    /// The time limit was reached (`elapsed_steps >= max_episode_steps`).
    pub truncated: bool,
}

/// Errors of the environment layer. Every message is one line naming the problem.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvError {
    /// `make_env` / `env_spec` got an ID that is not in [`ENV_IDS`].
    #[error(transparent)]
    UnknownEnv(#[from] dail_common::env_spec::UnknownEnv),
    /// A MuJoCo env's model files are not where they are looked for (see
    /// [`adroit::assets_dir`], [`dmc::assets_dir`]).
    #[error("{env}: model file {path} not found: run scripts/setup_mujoco.sh (or set {var} to the folder that holds it)")]
    MissingAssets {
        /// Environment ID.
        env: &'static str,
        /// The file looked for.
        path: String,
        /// The environment variable that names the folder.
        var: &'static str,
    },
    /// MuJoCo could not load or set up the model.
    #[error("{env}: MuJoCo model: {msg}")]
    ModelLoad {
        /// Environment ID.
        env: &'static str,
        /// What went wrong.
        msg: String,
    },
    /// Offscreen rendering failed (no EGL, say) or was asked for something it cannot draw.
    #[error("{env}: rendering: {msg}")]
    Render {
        /// Environment ID (or `strip`).
        env: &'static str,
        /// What went wrong.
        msg: String,
    },
    /// A domain shift that does not apply to the environment, or an invalid value.
    #[error("{env}: bad domain: {msg}")]
    BadDomain {
        /// Environment ID.
        env: &'static str,
        /// What was wrong.
        msg: String,
    },
    /// `set_state` got a state of the wrong length.
    #[error("{env}: state must have {expected} values, got {got}")]
    WrongStateLen {
        /// Environment ID.
        env: &'static str,
        /// Required length ([`EnvSpec::state_dim`]).
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// `set_state` got a NaN or infinite value.
    #[error("{env}: state value {index} is not finite ({value})")]
    NonFiniteState {
        /// Environment ID.
        env: &'static str,
        /// Index of the offending value.
        index: usize,
        /// The value.
        value: f64,
    },
    /// The observation buffer passed to `set_state` / `step` has the wrong length.
    #[error("{env}: observation buffer must have {expected} values, got {got}")]
    WrongObsLen {
        /// Environment ID.
        env: &'static str,
        /// Required length ([`EnvSpec::obs_dim`]).
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// `step` got an action outside the action space (or of the wrong length, or NaN).
    #[error("{env}: invalid action: {reason}")]
    InvalidAction {
        /// Environment ID.
        env: &'static str,
        /// What was wrong.
        reason: String,
    },
    /// `step` was called on an environment that was never reset (Gymnasium's `ResetNeeded`).
    #[error("{env}: step called before reset or set_state")]
    ResetNeeded {
        /// Environment ID.
        env: &'static str,
    },
    /// A state given as text (see [`replay::parse_state`]) could not be read.
    #[error("{env}: bad state: {msg}")]
    BadState {
        /// Environment ID.
        env: &'static str,
        /// What was wrong.
        msg: String,
    },
    /// A line of an action file could not be used.
    #[error("action line {line_no}: {msg}")]
    BadActionLine {
        /// 1-based line number.
        line_no: usize,
        /// What was wrong with it.
        msg: String,
    },
}

/// One environment instance. `Send` so actors can own several copies.
pub trait Env: Send {
    /// The environment's static description.
    fn spec(&self) -> &EnvSpec;

    /// Gymnasium `reset`: draws the initial state from `rng` with Gymnasium's distribution
    /// (not its numpy stream), resets the step counter, writes the observation into `obs`.
    ///
    /// # Panics
    /// If `obs.len() != spec().obs_dim`.
    fn reset(&mut self, rng: &mut StdRng, obs: &mut [f32]);

    /// Sets the physical state (Gymnasium's `env.unwrapped.state`: CartPole
    /// `(x, x_dot, theta, theta_dot)`, Acrobot `(theta1, theta2, dtheta1, dtheta2)`, Pendulum
    /// `(theta, theta_dot)`), resets the step counter as `reset` does and writes the
    /// observation. Errors on a wrong length, a non-finite value or a wrong `obs` length.
    fn set_state(&mut self, state: &[f64], obs: &mut [f32]) -> Result<(), EnvError>;

    /// The current physical state (see [`Env::set_state`] for the layout).
    fn state(&self) -> Vec<f64>;

    /// Everything the environment remembers — physical state, step counter and flags — so
    /// that [`Env::restore`] continues bit-identically (serial-mode checkpoints).
    fn snapshot(&self) -> Vec<f64>;

    /// Restores a [`Env::snapshot`] of the same environment.
    fn restore(&mut self, snapshot: &[f64]) -> Result<(), EnvError>;

    /// One step. Discrete envs read the action index from `action[0]` (an `f32` holding an
    /// integer; anything else, or an index out of range, is [`EnvError::InvalidAction`]).
    /// Pendulum clips the torque to `[-2, 2]` as Gymnasium does (a NaN torque is rejected).
    /// Writes the next observation into `obs`.
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepResult, EnvError>;

    /// Gymnasium's per-step `info["success"]` of the last step, for environments that have one
    /// (the Adroit tasks: Door hinge ≥ 1.35 rad, Hammer nail within 0.01 m of the goal); `None`
    /// for the others, and before the first step after a reset or restore.
    fn info_success(&self) -> Option<bool> {
        None
    }
}

/// Checks a snapshot's length (`state_dim + extra` values).
pub(crate) fn check_snapshot(spec: &EnvSpec, snap: &[f64], extra: usize) -> Result<(), EnvError> {
    if snap.len() != spec.state_dim + extra || !snap.iter().all(|x| x.is_finite()) {
        return Err(EnvError::BadState {
            env: spec.id,
            msg: format!(
                "snapshot of {} values (expected {} finite values)",
                snap.len(),
                spec.state_dim + extra
            ),
        });
    }
    Ok(())
}

/// Builds the environment registered under `id` (one of [`ENV_IDS`]) in its nominal domain. It
/// must be reset (or given a state) before the first step. The Adroit tasks load their MuJoCo
/// model ([`EnvError::MissingAssets`] when `scripts/setup_mujoco.sh` has not run).
pub fn make_env(id: &str) -> Result<Box<dyn Env>, EnvError> {
    make_env_with(id, &AdroitDomain::NOMINAL)
}

/// [`make_env`] in a shifted domain: `domain` sets physical parameters of the Adroit tasks (the
/// DAIL-GAN learner domains: Door panel friction, Hammer mass). A shift that does not apply to
/// `id` (any shift for the classic-control and dm_control envs, the Door field for Hammer and
/// the other way round) is [`EnvError::BadDomain`].
pub fn make_env_with(id: &str, domain: &AdroitDomain) -> Result<Box<dyn Env>, EnvError> {
    let classic = |env: Box<dyn Env>| {
        if domain.is_nominal() {
            Ok(env)
        } else {
            Err(EnvError::BadDomain {
                env: env.spec().id,
                msg: "domain shifts apply to the Adroit environments only".into(),
            })
        }
    };
    match id {
        cartpole::ID => classic(Box::<cartpole::CartPole>::default()),
        acrobot::ID => classic(Box::<acrobot::Acrobot>::default()),
        pendulum::ID => classic(Box::<pendulum::Pendulum>::default()),
        adroit::door::ID => Ok(Box::new(adroit::door::Door::new(domain)?)),
        adroit::hammer::ID => Ok(Box::new(adroit::hammer::Hammer::new(domain)?)),
        dmc::pendulum::ID => classic(Box::new(dmc::pendulum::SwingUp::new()?)),
        dmc::cartpole::ID => classic(Box::new(dmc::cartpole::SwingUp::new()?)),
        dmc::acrobot::ID => classic(Box::new(dmc::acrobot::SwingUp::new()?)),
        _ => Err(dail_common::env_spec::UnknownEnv(id.to_string()).into()),
    }
}

/// The spec of the environment registered under `id` (one of [`ENV_IDS`]): the registry's
/// entry (`dail_common::env_spec`), which every env's own `spec()` returns.
pub fn env_spec(id: &str) -> Result<EnvSpec, EnvError> {
    Ok(dail_common::env_spec::env_spec(id)?)
}

/// The registry's spec of an env this crate implements (a missing entry is a bug, caught by
/// every test that builds the env).
pub(crate) fn registered_spec(id: &str) -> EnvSpec {
    dail_common::env_spec::env_spec(id).expect("every env of dail-actor is registered")
}

/// Checks a state passed to `set_state`: its length and finiteness, and the `obs` length.
fn check_state(spec: &EnvSpec, state: &[f64], obs: &[f32]) -> Result<(), EnvError> {
    if state.len() != spec.state_dim {
        return Err(EnvError::WrongStateLen {
            env: spec.id,
            expected: spec.state_dim,
            got: state.len(),
        });
    }
    if let Some((index, &value)) = state.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(EnvError::NonFiniteState {
            env: spec.id,
            index,
            value,
        });
    }
    check_obs(spec, obs)
}

/// Checks the length of an observation buffer.
#[inline]
fn check_obs(spec: &EnvSpec, obs: &[f32]) -> Result<(), EnvError> {
    if obs.len() != spec.obs_dim {
        return Err(EnvError::WrongObsLen {
            env: spec.id,
            expected: spec.obs_dim,
            got: obs.len(),
        });
    }
    Ok(())
}

/// Panics unless `obs` has `spec.obs_dim` values (for `reset`, which cannot return errors).
#[inline]
fn assert_obs_len(spec: &EnvSpec, obs: &[f32]) {
    assert!(
        obs.len() == spec.obs_dim,
        "{}: observation buffer must have {} values, got {}",
        spec.id,
        spec.obs_dim,
        obs.len()
    );
}

/// Decodes a discrete action: exactly one `f32` holding an integer in `0..n`.
#[inline]
fn discrete_action(env: &'static str, action: &[f32], n: usize) -> Result<usize, EnvError> {
    match *action {
        // `a >= 0.0` is false for NaN; `a < n` rejects +inf.
        [a] if a >= 0.0 && a < n as f32 && a.fract() == 0.0 => Ok(a as usize),
        [a] => Err(EnvError::InvalidAction {
            env,
            reason: format!("expected an integer in 0..{n}, got {a}"),
        }),
        _ => Err(EnvError::InvalidAction {
            env,
            reason: format!("expected 1 value (the action index), got {}", action.len()),
        }),
    }
}

/// libm `pow(x, 2.0)`. The exponent goes through `black_box` so that LLVM cannot rewrite
/// the call into `x * x`.
#[inline(never)]
fn libm_pow2(x: f64) -> f64 {
    x.powf(std::hint::black_box(2.0))
}

/// numpy's `x ** 2` on a float64 scalar: numpy calls libm `pow`, which is *not* always the
/// correctly rounded `x * x` (glibc's pow differs in about 0.08% of inputs), and a 1-ulp
/// difference matters for chaotic Acrobot trajectories.
///
/// Fast path: `p = x * x` is the correctly rounded square; its exact rounding error `e`
/// (Dekker's product) says how far `x²` is from `p`. A pow with error below 0.6 ulp (glibc
/// and musl guarantee 0.54 ulp in the worst case, about 0.51 ulp for `y = 2`) can only
/// return a neighbour of `p` when `x²` lies within 0.1 ulp of a rounding midpoint, that is
/// when `|e| > 0.4 ulp(p)`: only then (about 20% of inputs), or outside the range where the
/// split is exact, is libm's pow called.
#[inline(always)]
fn np_square_pow(x: f64) -> f64 {
    let p = x * x;
    let ap = p.abs();
    if !(1e-280..1e280).contains(&ap) {
        return libm_pow2(x);
    }
    // Veltkamp split x = hi + lo (26 + 27 bits), then e = x*x - p exactly.
    let c = 134_217_729.0 * x; // 2^27 + 1
    let hi = c - (c - x);
    let lo = x - hi;
    let e = ((hi * hi - p) + 2.0 * hi * lo) + lo * lo;
    // ulp(p) for a normal p: 2^(exponent - 52).
    let ulp = f64::from_bits(p.to_bits() & 0x7ff0_0000_0000_0000) * f64::EPSILON;
    if e.abs() < 0.4 * ulp {
        p
    } else {
        libm_pow2(x)
    }
}

/// numpy's `x ** 2` on a float32 scalar: libm `powf` (glibc's is off by up to 0.82 ulp, so
/// there is no cheap exact shortcut; Pendulum calls it once a step).
#[inline(always)]
fn np_square_powf(x: f32) -> f32 {
    x.powf(std::hint::black_box(2.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn registry_knows_every_id() {
        for id in ENV_IDS {
            let env = make_env(id).unwrap();
            assert_eq!(env.spec().id, id);
            assert_eq!(env_spec(id).unwrap(), *env.spec());
            assert_eq!(env.state().len(), env.spec().state_dim);
        }
        let spec = env_spec("CartPole-v1").unwrap();
        assert_eq!(spec.obs_dim, 4);
        assert_eq!(spec.action_space, ActionSpace::Discrete(2));
        assert_eq!(spec.max_episode_steps, 500);
        let spec = env_spec("Acrobot-v1").unwrap();
        assert_eq!(
            (spec.obs_dim, spec.state_dim, spec.max_episode_steps),
            (6, 4, 500)
        );
        assert_eq!(spec.action_space, ActionSpace::Discrete(3));
        let spec = env_spec("Pendulum-v1").unwrap();
        assert_eq!(
            (spec.obs_dim, spec.state_dim, spec.max_episode_steps),
            (3, 2, 200)
        );
        assert_eq!(
            spec.action_space,
            ActionSpace::Box {
                low: vec![-2.0],
                high: vec![2.0]
            }
        );
    }

    #[test]
    fn unknown_id_is_rejected() {
        let err = make_env("MountainCar-v0").err().unwrap();
        assert_eq!(
            err.to_string(),
            "unknown environment 'MountainCar-v0' (expected one of CartPole-v1, Acrobot-v1, \
             Pendulum-v1, AdroitHandDoor-v1, AdroitHandHammer-v1, dm_control/pendulum-swingup-v0, \
             dm_control/cartpole-swingup-v0, dm_control/acrobot-swingup-v0)"
        );
        assert!(matches!(
            env_spec("cartpole-v1"),
            Err(EnvError::UnknownEnv(_))
        ));
    }

    #[test]
    fn action_space_dims() {
        assert_eq!(ActionSpace::Discrete(3).dim(), 1);
        assert!(ActionSpace::Discrete(3).is_discrete());
        let b = ActionSpace::Box {
            low: vec![-1.0; 2],
            high: vec![1.0; 2],
        };
        assert_eq!(b.dim(), 2);
        assert!(!b.is_discrete());
    }

    #[test]
    fn discrete_action_decoding() {
        assert_eq!(discrete_action("X", &[0.0], 2).unwrap(), 0);
        assert_eq!(discrete_action("X", &[1.0], 2).unwrap(), 1);
        for bad in [2.0, -1.0, 0.5, f32::NAN, f32::INFINITY, -0.5] {
            let err = discrete_action("X", &[bad], 2).unwrap_err();
            assert!(matches!(err, EnvError::InvalidAction { .. }), "{bad}");
        }
        assert!(discrete_action("X", &[], 2).is_err());
        assert!(discrete_action("X", &[0.0, 1.0], 2).is_err());
    }

    #[test]
    fn step_before_reset_is_an_error() {
        for id in ENV_IDS {
            let mut env = make_env(id).unwrap();
            let mut obs = vec![0.0; env.spec().obs_dim];
            let act = vec![0.0; env.spec().action_space.dim()];
            let err = env.step(&act, &mut obs).unwrap_err();
            assert_eq!(err, EnvError::ResetNeeded { env: env.spec().id });
        }
    }

    #[test]
    fn set_state_validation() {
        for id in ENV_IDS {
            let mut env = make_env(id).unwrap();
            let spec = env.spec().clone();
            let mut obs = vec![0.0; spec.obs_dim];
            let err = env.set_state(&[0.0; 5], &mut obs).unwrap_err();
            assert_eq!(
                err,
                EnvError::WrongStateLen {
                    env: spec.id,
                    expected: spec.state_dim,
                    got: 5
                }
            );
            assert!(env.set_state(&[0.0], &mut obs).is_err());
            let mut bad = vec![0.1; spec.state_dim];
            bad[1] = f64::NAN;
            assert!(matches!(
                env.set_state(&bad, &mut obs),
                Err(EnvError::NonFiniteState { index: 1, .. })
            ));
            let mut short_obs = vec![0.0; spec.obs_dim - 1];
            assert!(matches!(
                env.set_state(&vec![0.1; spec.state_dim], &mut short_obs),
                Err(EnvError::WrongObsLen { .. })
            ));
            let good = vec![0.1; spec.state_dim];
            env.set_state(&good, &mut obs).unwrap();
            assert_eq!(env.state(), good);
            let act = vec![0.0; spec.action_space.dim()];
            assert!(matches!(
                env.step(&act, &mut short_obs),
                Err(EnvError::WrongObsLen { .. })
            ));
        }
    }

    #[test]
    fn square_fast_path_equals_libm_pow() {
        // Deterministic sweep over magnitudes; the fast path must agree with libm's pow.
        let mut x = 0.377_f64;
        let mut slow = 0;
        for i in 0..200_000 {
            x = (x * 3.987_654_321 + 0.123_456_7) % 1.0;
            let v = (x - 0.5) * 10f64.powi(i % 12 - 4);
            assert_eq!(np_square_pow(v).to_bits(), libm_pow2(v).to_bits(), "{v:e}");
            slow += usize::from(np_square_pow(v) != v * v);
        }
        for v in [0.0, -0.0, 1e-300, 1e200, f64::MAX, f64::MIN_POSITIVE, 3.0] {
            assert_eq!(np_square_pow(v).to_bits(), libm_pow2(v).to_bits(), "{v:e}");
        }
        assert!(
            slow > 0,
            "no input where pow(x, 2) != x * x: the reference cases are moot"
        );
    }

    #[test]
    fn envs_are_send() {
        fn assert_send<T: Send>(_: &T) {}
        let env = make_env("Acrobot-v1").unwrap();
        assert_send(&env);
    }

    #[test]
    fn snapshot_restore_continues_bit_identically() {
        use rand::{Rng, SeedableRng};
        for id in ENV_IDS {
            let mut a = make_env(id).unwrap();
            let spec = a.spec().clone();
            let mut rng = StdRng::seed_from_u64(4);
            let mut obs = vec![0.0f32; spec.obs_dim];
            a.reset(&mut rng, &mut obs);
            let act = |rng: &mut StdRng| -> Vec<f32> {
                match &spec.action_space {
                    ActionSpace::Discrete(n) => vec![rng.gen_range(0..*n) as f32],
                    ActionSpace::Box { low, high } => low
                        .iter()
                        .zip(high)
                        .map(|(&l, &h)| rng.gen_range(l..h))
                        .collect(),
                }
            };
            for _ in 0..37 {
                let x = act(&mut rng);
                a.step(&x, &mut obs).unwrap();
            }
            let snap = a.snapshot();
            let mut b = make_env(id).unwrap();
            b.restore(&snap).unwrap();
            let (mut oa, mut ob) = (obs.clone(), obs.clone());
            for _ in 0..600 {
                let x = act(&mut rng);
                let ra = a.step(&x, &mut oa).unwrap();
                let rb = b.step(&x, &mut ob).unwrap();
                assert_eq!((ra, &oa), (rb, &ob), "{id}");
            }
            assert!(b.restore(&snap[1..]).is_err());
        }
    }
}
