//! Wire messages: every type that crosses process boundaries, and nothing else.
//!
//! All messages are `#[repr(C)]` + [`ZeroCopySend`], so iceoryx2 places them directly in shared
//! memory. Bulk data (rollout rows, flat weights) travels as a `[f32]` slice payload behind a
//! typed user header; [`RowLayout`] says where each field of a row lives in that slice.
//!
//! Architecture Invariant: only this module defines wire messages; a change of any of them bumps
//! [`LAYOUT_VERSION`], which every service carries as an attribute, so a process built with
//! another layout is refused when it opens the services.

use iceoryx2::prelude::ZeroCopySend;

/// Version of every message layout below. Bump on any change.
pub const LAYOUT_VERSION: u32 = 5;

/// Header of a rollout fragment; the payload is `n_envs * n_steps` rows of [`RowLayout::stride`]
/// floats, env-major (row `k * n_steps + t` is step `t` of env copy `k`).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("dail::FragmentHeader")]
#[repr(C)]
pub struct FragmentHeader {
    /// [`LAYOUT_VERSION`] of the sender.
    pub layout_version: u32,
    /// Index of the sending actor.
    pub actor_id: u32,
    /// [`run_tag`] of the run the sender belongs to.
    pub run_tag: u64,
    /// Policy version that produced every action in this fragment.
    pub policy_version: u64,
    /// Per-actor fragment counter (gaps reveal lost fragments).
    pub seq: u64,
    /// Env copies in this fragment.
    pub n_envs: u32,
    /// Steps per env copy.
    pub n_steps: u32,
    /// Observation dimension.
    pub obs_dim: u32,
    /// Action dimension (1 for discrete actions: the index as an f32).
    pub act_dim: u32,
    /// 1 when this is the actor's last fragment for `policy_version` (its quota is complete).
    pub last_of_version: u32,
    /// [`WeightsHeader::learner_epoch`] of the weights that produced this fragment.
    pub learner_epoch: u32,
    /// Environment steps this actor has taken in total, this fragment included.
    pub actor_env_steps: u64,
}

/// Header of a weights broadcast. For [`PolicyForm::Policy`] the payload is the flat policy
/// parameters followed by the observation normaliser's mean and variance (`obs_dim` floats
/// each); for [`PolicyForm::Adapted`] it is a flat [`crate::adapted_policy::AdaptedPolicy`]
/// (`n_params` floats, normaliser included).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("dail::WeightsHeader")]
#[repr(C)]
pub struct WeightsHeader {
    /// [`LAYOUT_VERSION`] of the sender.
    pub layout_version: u32,
    /// 1 when actors should stop (training finished).
    pub shutdown: u32,
    /// [`run_tag`] of the run.
    pub run_tag: u64,
    /// Version of these weights; fragments must carry it to enter an update.
    pub policy_version: u64,
    /// Number of policy parameters at the start of the payload.
    pub n_params: u32,
    /// Observation dimension of the normaliser statistics that follow.
    pub obs_dim: u32,
    /// Steps each env copy of each actor collects under this version (the actor's quota).
    pub steps_per_env: u32,
    /// Number of actors the quota was computed for.
    pub live_actors: u32,
    /// Random id of the learner process that published these weights. A restarted learner
    /// has a new one, so its version numbers never get confused with the dead one's.
    pub learner_epoch: u32,
    /// [`PolicyForm`] of the payload, as u32.
    pub policy_form: u32,
    /// Clip bound of the observation normaliser (`[policy] obs_clip`, ∞ when off), so both
    /// sides normalise with the very same snapshot.
    pub obs_clip: f32,
    /// Reserved, zero.
    pub reserved: u32,
}

/// Which policy a weights message carries, or an evaluation runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum PolicyForm {
    /// The run's policy network with its normaliser (training and evaluation; its mode is
    /// taken in evaluation: argmax / mean).
    Policy = 0,
    /// Uniformly random actions (the random control; no weights needed).
    Random = 1,
    /// GAMA-PA's adapted policy `ψ ∘ π_y ∘ φ` (evaluation only).
    Adapted = 2,
}

impl PolicyForm {
    /// Decodes the wire field.
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            0 => Some(Self::Policy),
            1 => Some(Self::Random),
            2 => Some(Self::Adapted),
            _ => None,
        }
    }
}

/// Where an evaluation's episodes run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum EvalDomain {
    /// The run's learner domain (its env and `[learner_domain]` physics): every evaluation of
    /// a trained policy.
    Learner = 0,
    /// The run's expert domain (its env and `[expert_domain]` physics); only
    /// [`PolicyForm::Random`] runs there (the learner's policy acts in the learner domain).
    Expert = 1,
}

impl EvalDomain {
    /// Decodes the wire field.
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            0 => Some(Self::Learner),
            1 => Some(Self::Expert),
            _ => None,
        }
    }
}

/// Header of an evaluation request (learner → actors). The payload is a list of
/// [`EvalShare`]s: which actor runs which episodes. Episode `e` of evaluation `eval_id` resets
/// from the stream `(seed, e)` whoever runs it, so the result depends on neither the number of
/// actors nor which ones ran it. A later request with the same `eval_id` reassigns the
/// episodes of an actor that died.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("dail::EvalRequest")]
#[repr(C)]
pub struct EvalRequest {
    /// [`LAYOUT_VERSION`] of the sender.
    pub layout_version: u32,
    /// [`PolicyForm`] to run, as u32.
    pub policy_form: u32,
    /// [`run_tag`] of the run.
    pub run_tag: u64,
    /// [`WeightsHeader::learner_epoch`] of the requesting learner.
    pub learner_epoch: u32,
    /// [`EvalDomain`], as u32.
    pub domain: u32,
    /// Id of the evaluation, unique within a learner epoch.
    pub eval_id: u64,
    /// Weights version to evaluate (the actor runs the shares once it holds it; ignored for
    /// [`PolicyForm::Random`]).
    pub policy_version: u64,
    /// Seed base of the episodes' random streams.
    pub seed: u64,
    /// Episodes of the whole evaluation.
    pub episodes: u32,
    /// Reserved, zero.
    pub reserved: u32,
}

/// One actor's share of an evaluation: episodes `first..first + count`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("dail::EvalShare")]
#[repr(C)]
pub struct EvalShare {
    /// The actor that runs them.
    pub actor_id: u32,
    /// First episode index.
    pub first: u32,
    /// Number of episodes.
    pub count: u32,
    /// Reserved, zero.
    pub reserved: u32,
}

/// One finished evaluation episode (actor → learner).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("dail::EvalEpisode")]
#[repr(C)]
pub struct EvalEpisode {
    /// [`LAYOUT_VERSION`] of the sender.
    pub layout_version: u32,
    /// The actor that ran it.
    pub actor_id: u32,
    /// [`run_tag`] of the run.
    pub run_tag: u64,
    /// [`EvalRequest::learner_epoch`] of the request.
    pub learner_epoch: u32,
    /// Episode index within the evaluation.
    pub episode: u32,
    /// [`EvalRequest::eval_id`] of the request.
    pub eval_id: u64,
    /// The episode's return (sum of the env's float64 rewards).
    pub episode_return: f64,
    /// The episode's length in steps.
    pub length: u32,
    /// 1 if the episode succeeded, 0 if not, [`NO_SUCCESS_FLAG`] for envs without one.
    pub success: u32,
}

/// [`EvalEpisode::success`] of an env that reports no success flag.
pub const NO_SUCCESS_FLAG: u32 = 2;

/// Actor liveness and progress, sent every `transport.heartbeat_ms`.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("dail::Heartbeat")]
#[repr(C)]
pub struct Heartbeat {
    /// [`LAYOUT_VERSION`] of the sender.
    pub layout_version: u32,
    /// Index of the actor.
    pub actor_id: u32,
    /// [`run_tag`] of the run.
    pub run_tag: u64,
    /// OS process id of the actor.
    pub pid: u32,
    /// [`ActorState`] as u32.
    pub state: u32,
    /// Policy version the actor currently holds.
    pub policy_version: u64,
    /// Environment steps taken so far.
    pub env_steps: u64,
    /// Fragments sent so far (its next fragment's `seq`): with `state` Waiting at the current
    /// version, the learner knows how many of them should have arrived.
    pub fragments_sent: u64,
    /// [`WeightsHeader::learner_epoch`] of the weights the actor holds.
    pub learner_epoch: u32,
    /// Zero.
    pub reserved: u32,
}

/// What an actor is doing, as reported in its heartbeat.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum ActorState {
    /// Waiting for the first weights.
    Starting = 0,
    /// Collecting its quota.
    Collecting = 1,
    /// Quota done; waiting for the next weights.
    Waiting = 2,
    /// Shutting down.
    Leaving = 3,
    /// Running evaluation episodes for the learner.
    Evaluating = 4,
}

impl ActorState {
    /// Decodes the heartbeat field.
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            0 => Some(Self::Starting),
            1 => Some(Self::Collecting),
            2 => Some(Self::Waiting),
            3 => Some(Self::Leaving),
            4 => Some(Self::Evaluating),
            _ => None,
        }
    }
}

/// Event ids on the actors → learner event service.
pub mod to_learner {
    /// A fragment was published.
    pub const FRAGMENT: usize = 1;
    /// A heartbeat was published.
    pub const HEARTBEAT: usize = 2;
    /// An evaluation episode's result was published.
    pub const EVAL_RESULT: usize = 3;
}

/// Event ids on the learner → actors event service.
pub mod to_actors {
    /// New weights were published.
    pub const WEIGHTS: usize = 1;
    /// An evaluation request was published.
    pub const EVAL_REQUEST: usize = 2;
}

/// Largest event id used (sizes the event services).
pub const MAX_EVENT_ID: usize = 4;

/// Where the fields of one rollout row live in the `[f32]` payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RowLayout {
    /// Observation dimension.
    pub obs_dim: usize,
    /// Action dimension.
    pub act_dim: usize,
}

impl RowLayout {
    /// Layout for the given dimensions.
    pub const fn new(obs_dim: usize, act_dim: usize) -> Self {
        Self { obs_dim, act_dim }
    }
    /// Offset of the observation `s_t`.
    pub const fn obs(&self) -> usize {
        0
    }
    /// Offset of the action `a_t`.
    pub const fn action(&self) -> usize {
        self.obs_dim
    }
    /// Offset of the next observation `s_{t+1}` (the final observation when the episode ended).
    pub const fn next_obs(&self) -> usize {
        self.obs_dim + self.act_dim
    }
    const fn scalars(&self) -> usize {
        2 * self.obs_dim + self.act_dim
    }
    /// Offset of `log π(a_t | s_t)` under the sending policy version.
    pub const fn logp(&self) -> usize {
        self.scalars()
    }
    /// Offset of the environment reward (for logging and RL baselines only).
    pub const fn reward(&self) -> usize {
        self.scalars() + 1
    }
    /// Offset of the `terminated` flag (0 or 1).
    pub const fn terminated(&self) -> usize {
        self.scalars() + 2
    }
    /// Offset of the `truncated` flag (0 or 1).
    pub const fn truncated(&self) -> usize {
        self.scalars() + 3
    }
    /// Offset of the finished episode's return (NaN unless this step ended an episode).
    pub const fn episode_return(&self) -> usize {
        self.scalars() + 4
    }
    /// Offset of the finished episode's length (0 unless this step ended an episode).
    pub const fn episode_len(&self) -> usize {
        self.scalars() + 5
    }
    /// Offset of the step index `t` of `s_t` within its episode (0 at a reset).
    pub const fn episode_step(&self) -> usize {
        self.scalars() + 6
    }
    /// Floats per row.
    pub const fn stride(&self) -> usize {
        self.scalars() + 7
    }
}

/// A stable 64-bit tag of a run id (FNV-1a), carried in every message so that a message of
/// another run is recognised even if it reached this run's services.
pub fn run_tag(run_id: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in run_id.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_fields_do_not_overlap() {
        let l = RowLayout::new(4, 1);
        let starts = [
            (l.obs(), 4),
            (l.action(), 1),
            (l.next_obs(), 4),
            (l.logp(), 1),
            (l.reward(), 1),
            (l.terminated(), 1),
            (l.truncated(), 1),
            (l.episode_return(), 1),
            (l.episode_len(), 1),
            (l.episode_step(), 1),
        ];
        let mut covered = vec![0; l.stride()];
        for (s, n) in starts {
            for c in &mut covered[s..s + n] {
                *c += 1;
            }
        }
        assert!(covered.iter().all(|&c| c == 1), "{covered:?}");
    }

    #[test]
    fn run_tags_differ() {
        assert_ne!(run_tag("a"), run_tag("b"));
        assert_eq!(run_tag("run-1"), run_tag("run-1"));
    }
}
