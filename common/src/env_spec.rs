//! The environment registry: what every process of a run must agree on about an environment —
//! its id, observation length, action space, time limit and state length — without stepping it.
//!
//! The learner sizes its networks, rows and wire messages from these facts; the actors, which
//! own the environment code (`dail-actor`'s `env`), build their environments to match them
//! (each env module's `spec()` is looked up here, so the numbers live in one place).

/// Action space of an environment.
#[derive(Debug, Clone, PartialEq)]
pub enum ActionSpace {
    /// `n` discrete actions `0..n`; the index is carried as one `f32` holding an integer.
    Discrete(usize),
    /// A box of continuous actions with per-dimension bounds.
    Box {
        /// Lower bound of each action dimension.
        low: Vec<f32>,
        /// Upper bound of each action dimension.
        high: Vec<f32>,
    },
}

impl ActionSpace {
    /// Number of `f32`s in one action: 1 for `Discrete` (the index), `low.len()` for `Box`.
    pub fn dim(&self) -> usize {
        match self {
            ActionSpace::Discrete(_) => 1,
            ActionSpace::Box { low, .. } => low.len(),
        }
    }

    /// Whether this is a `Discrete` space.
    pub fn is_discrete(&self) -> bool {
        matches!(self, ActionSpace::Discrete(_))
    }

    fn unit_box(n: usize) -> Self {
        ActionSpace::Box {
            low: vec![-1.0; n],
            high: vec![1.0; n],
        }
    }
}

/// Static description of an environment (Gymnasium's `EnvSpec` plus the shapes).
#[derive(Debug, Clone, PartialEq)]
pub struct EnvSpec {
    /// Gymnasium ID, e.g. `"CartPole-v1"`.
    pub id: &'static str,
    /// Length of an observation.
    pub obs_dim: usize,
    /// The action space.
    pub action_space: ActionSpace,
    /// `TimeLimit`'s `max_episode_steps`: the step on which `truncated` becomes true.
    pub max_episode_steps: usize,
    /// Length of the physical state an environment's `set_state` takes (see `dail-actor`).
    pub state_dim: usize,
}

/// Every registered environment id, in the order help texts list them.
pub const ENV_IDS: [&str; 8] = [
    "CartPole-v1",
    "Acrobot-v1",
    "Pendulum-v1",
    "AdroitHandDoor-v1",
    "AdroitHandHammer-v1",
    "dm_control/pendulum-swingup-v0",
    "dm_control/cartpole-swingup-v0",
    "dm_control/acrobot-swingup-v0",
];

/// An id that is not in [`ENV_IDS`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown environment '{0}' (expected one of {ids})", ids = ENV_IDS.join(", "))]
pub struct UnknownEnv(pub String);

/// The spec of the environment registered under `id` (one of [`ENV_IDS`]).
pub fn env_spec(id: &str) -> Result<EnvSpec, UnknownEnv> {
    let spec = |id, obs_dim, action_space, max_episode_steps, state_dim| EnvSpec {
        id,
        obs_dim,
        action_space,
        max_episode_steps,
        state_dim,
    };
    Ok(match id {
        "CartPole-v1" => spec("CartPole-v1", 4, ActionSpace::Discrete(2), 500, 4),
        "Acrobot-v1" => spec("Acrobot-v1", 6, ActionSpace::Discrete(3), 500, 4),
        "Pendulum-v1" => spec(
            "Pendulum-v1",
            3,
            ActionSpace::Box {
                low: vec![-2.0],
                high: vec![2.0],
            },
            200,
            2,
        ),
        // Adroit: qpos, qvel and the task's extra state (door / nail position).
        "AdroitHandDoor-v1" => spec(
            "AdroitHandDoor-v1",
            39,
            ActionSpace::unit_box(28),
            200,
            30 + 30 + 3,
        ),
        "AdroitHandHammer-v1" => spec(
            "AdroitHandHammer-v1",
            46,
            ActionSpace::unit_box(26),
            200,
            33 + 33 + 3,
        ),
        // dm_control swing-ups: 1000 steps, no termination, one actuator in [−1, 1]; state is
        // qpos then qvel.
        "dm_control/pendulum-swingup-v0" => spec(
            "dm_control/pendulum-swingup-v0",
            3,
            ActionSpace::unit_box(1),
            1000,
            2,
        ),
        "dm_control/cartpole-swingup-v0" => spec(
            "dm_control/cartpole-swingup-v0",
            5,
            ActionSpace::unit_box(1),
            1000,
            4,
        ),
        "dm_control/acrobot-swingup-v0" => spec(
            "dm_control/acrobot-swingup-v0",
            6,
            ActionSpace::unit_box(1),
            1000,
            4,
        ),
        _ => return Err(UnknownEnv(id.to_string())),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_listed_id_is_registered_under_its_own_name() {
        for id in ENV_IDS {
            assert_eq!(env_spec(id).unwrap().id, id);
        }
        let e = env_spec("MountainCar-v0").unwrap_err().to_string();
        assert!(
            e.contains("MountainCar-v0") && e.contains("AdroitHandHammer-v1"),
            "{e}"
        );
    }
}
