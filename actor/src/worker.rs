//! The rollout worker: steps `envs_per_actor` env copies with the current policy, writes each
//! fragment straight into a loaned shared-memory sample, and follows the learner's weights.
//!
//! Protocol (on-policy): every weights version carries a quota of steps per env copy. The actor
//! collects exactly that quota under that version — in fragments of at most
//! `actor.fragment_steps` steps, the last one flagged `last_of_version` — then waits for the
//! next version. Episodes run on across versions (as in SB3/CleanRL rollouts); every fragment
//! carries the version that chose all of its actions.
//!
//! The worker is a state machine driven by [`ActorWorker::poll`], so the same code runs in its
//! own process ([`ActorWorker::run`]) or interleaved with the learner in one thread (serial mode).

use std::time::{Duration, Instant};

use dail_common::config::Config;
use dail_common::normalizer::ObsNormalizer;
use dail_common::policy::Policy;
use dail_common::transport::{ActorPorts, TransportSpec};
use dail_common::wire::{run_tag, ActorState, Heartbeat, RowLayout, LAYOUT_VERSION};
use iceoryx2::prelude::Service;
use rand::rngs::StdRng;

use crate::env::{make_env_with, Env, EnvSpec};
use crate::error::ActorError;
use crate::seeding::{purpose, stream};
use crate::{learner_domain, policy_for, transport_spec};

/// What one call of [`ActorWorker::poll`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Poll {
    /// Sent a fragment; call again at once.
    Busy,
    /// Nothing to do until the learner publishes new weights.
    Idle,
    /// The learner asked actors to stop.
    Shutdown,
}

/// Counters of one actor.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ActorStats {
    /// Environment steps taken.
    pub env_steps: u64,
    /// Fragments sent.
    pub fragments_sent: u64,
    /// Fragments that reached no learner (sent while none was attached).
    pub fragments_unreceived: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Time inside the transport's calls: loaning and sending fragments, receiving weights,
    /// heartbeats. Not counted: the env steps and policy forwards written straight into a
    /// loaned sample (`collect`), the copy of received weights into the policy, and waiting
    /// for an event.
    pub transport: Duration,
    /// Time stepping envs and the policy inside the fragment's loaned sample.
    pub collect: Duration,
    /// Wall time of [`ActorWorker::run`].
    pub wall: Duration,
}

/// What [`ActorWorker::snapshot`] captures.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ActorSnapshot {
    /// [`crate::env::Env::snapshot`] of every env copy.
    pub envs: Vec<Vec<f64>>,
    /// Current raw observation of every env copy.
    pub cur_obs: Vec<f32>,
    /// Return so far of every env copy's episode.
    pub ep_return: Vec<f64>,
    /// Length so far of every env copy's episode.
    pub ep_len: Vec<u32>,
    /// Next fragment sequence number.
    pub seq: u64,
    /// Env steps taken.
    pub env_steps: u64,
    /// Fragments sent.
    pub fragments_sent: u64,
    /// Episodes finished.
    pub episodes: u64,
}

/// One actor: env copies, the policy copy, and its ports.
pub struct ActorWorker<S: Service> {
    id: usize,
    ports: ActorPorts<S>,
    spec: EnvSpec,
    layout: RowLayout,
    envs: Vec<Box<dyn Env>>,
    env_rngs: Vec<StdRng>,
    act_rng: StdRng,
    policy: Policy,
    norm: ObsNormalizer,
    obs_clip: f32,
    version: Option<u64>,
    epoch: u32,
    quota_left: usize,
    fragment_steps: usize,
    wait_for_weights: bool,
    cur_obs: Vec<f32>,
    ep_return: Vec<f64>,
    ep_len: Vec<u32>,
    scratch_obs: Vec<f32>,
    scratch_act: Vec<f32>,
    scratch_logp: Vec<f32>,
    seq: u64,
    seed: u64,
    run_tag: u64,
    heartbeat_every: Duration,
    last_heartbeat: Option<Instant>,
    state: ActorState,
    stats: ActorStats,
}

impl<S: Service> ActorWorker<S> {
    /// Builds the env copies (reset from this actor's streams) and opens the ports.
    pub fn new(cfg: &Config, run_id: &str, actor_id: usize) -> Result<Self, ActorError> {
        let tspec: TransportSpec = transport_spec(cfg, run_id)?;
        let k = cfg.actor.envs_per_actor;
        let mut envs = Vec::with_capacity(k);
        let mut env_rngs = Vec::with_capacity(k);
        let domain = learner_domain(cfg);
        for i in 0..k {
            envs.push(make_env_with(cfg.env_id(), &domain)?);
            env_rngs.push(stream(cfg.seed, actor_id as u64, purpose::ENV, i as u64));
        }
        let spec = envs[0].spec().clone();
        let layout = RowLayout::new(spec.obs_dim, spec.action_space.dim());
        let max_len = k * cfg.actor.fragment_steps * layout.stride();
        let ports = ActorPorts::<S>::new(&tspec, actor_id, max_len)?;
        let mut cur_obs = vec![0.0; k * spec.obs_dim];
        for (i, env) in envs.iter_mut().enumerate() {
            env.reset(
                &mut env_rngs[i],
                &mut cur_obs[i * spec.obs_dim..(i + 1) * spec.obs_dim],
            );
        }
        let mut init_rng = stream(cfg.seed, actor_id as u64, purpose::ACTION, u64::MAX);
        let policy = policy_for(cfg, &spec, &mut init_rng);
        Ok(Self {
            id: actor_id,
            ports,
            layout,
            envs,
            env_rngs,
            act_rng: stream(cfg.seed, actor_id as u64, purpose::ACTION, 0),
            policy,
            norm: ObsNormalizer::identity(spec.obs_dim),
            obs_clip: cfg.policy.obs_clip,
            version: None,
            epoch: 0,
            quota_left: 0,
            fragment_steps: cfg.actor.fragment_steps,
            wait_for_weights: cfg.actor.wait_for_weights,
            cur_obs,
            ep_return: vec![0.0; k],
            ep_len: vec![0; k],
            scratch_obs: vec![0.0; k * spec.obs_dim],
            scratch_act: vec![0.0; k * layout.act_dim],
            scratch_logp: vec![0.0; k],
            seq: 0,
            seed: cfg.seed,
            run_tag: run_tag(run_id),
            heartbeat_every: Duration::from_millis(cfg.transport.heartbeat_ms),
            last_heartbeat: None,
            state: ActorState::Starting,
            stats: ActorStats::default(),
            spec,
        })
    }

    /// Counters so far.
    pub fn stats(&self) -> ActorStats {
        self.stats
    }

    /// The policy version currently held (None before the first weights).
    pub fn version(&self) -> Option<u64> {
        self.version
    }

    /// Everything the actor remembers between fragments (serial-mode checkpoints): env
    /// snapshots, the observation in hand, episode counters, sequence and statistics. Random
    /// streams are functions of the version, so they need no state.
    pub fn snapshot(&self) -> ActorSnapshot {
        ActorSnapshot {
            envs: self.envs.iter().map(|e| e.snapshot()).collect(),
            cur_obs: self.cur_obs.clone(),
            ep_return: self.ep_return.clone(),
            ep_len: self.ep_len.clone(),
            seq: self.seq,
            env_steps: self.stats.env_steps,
            fragments_sent: self.stats.fragments_sent,
            episodes: self.stats.episodes,
        }
    }

    /// Restores a [`ActorWorker::snapshot`] of an actor with the same config.
    pub fn restore(&mut self, s: &ActorSnapshot) -> Result<(), ActorError> {
        if s.envs.len() != self.envs.len() || s.cur_obs.len() != self.cur_obs.len() {
            return Err(ActorError::BadWeights {
                actor: self.id,
                msg: "snapshot of another actor layout".into(),
            });
        }
        for (e, snap) in self.envs.iter_mut().zip(&s.envs) {
            e.restore(snap)?;
        }
        self.cur_obs.clone_from(&s.cur_obs);
        self.ep_return.clone_from(&s.ep_return);
        self.ep_len.clone_from(&s.ep_len);
        self.seq = s.seq;
        self.stats.env_steps = s.env_steps;
        self.stats.fragments_sent = s.fragments_sent;
        self.stats.episodes = s.episodes;
        Ok(())
    }

    /// Does one bounded piece of work: take new weights if any, send one fragment if the quota
    /// is not done, heartbeat when due.
    pub fn poll(&mut self) -> Result<Poll, ActorError> {
        if self.take_weights()? {
            self.heartbeat(ActorState::Leaving)?;
            return Ok(Poll::Shutdown);
        }
        if self.quota_left == 0 && !self.wait_for_weights && self.version.is_some() {
            // Throughput mode: keep going under the held version.
            self.quota_left = self.fragment_steps;
        }
        let result = if self.quota_left > 0 {
            self.collect_fragment()?;
            self.state = if self.quota_left > 0 {
                ActorState::Collecting
            } else {
                ActorState::Waiting
            };
            Poll::Busy
        } else {
            Poll::Idle
        };
        let due = self
            .last_heartbeat
            .is_none_or(|t| t.elapsed() >= self.heartbeat_every);
        if due {
            self.heartbeat(self.state)?;
        }
        Ok(result)
    }

    /// Runs until the learner shuts the run down or this process is asked to terminate.
    pub fn run(mut self) -> Result<ActorStats, ActorError> {
        let t0 = Instant::now();
        loop {
            if self.ports.services().termination_requested() {
                let _ = self.heartbeat(ActorState::Leaving);
                break;
            }
            match self.poll()? {
                Poll::Busy => {}
                Poll::Idle => self.ports.wait(self.heartbeat_every)?,
                Poll::Shutdown => break,
            }
        }
        self.stats.wall = t0.elapsed();
        Ok(self.stats)
    }

    /// Applies the newest weights, if newer than ours. Returns true on a shutdown request.
    fn take_weights(&mut self) -> Result<bool, ActorError> {
        let mut outcome: Result<Option<bool>, ActorError> = Ok(None);
        let id = self.id;
        let (tag, current, epoch) = (self.run_tag, self.version, self.epoch);
        let policy = &mut self.policy;
        let norm = &mut self.norm;
        let clip = self.obs_clip;
        let obs_dim = self.spec.obs_dim;
        let mut quota = None;
        let t0 = Instant::now();
        let mut copying = Duration::ZERO;
        self.ports.latest_weights(|h, payload| {
            let t_copy = Instant::now();
            let bad = |msg: String| Err(ActorError::BadWeights { actor: id, msg });
            if h.layout_version != LAYOUT_VERSION || h.run_tag != tag {
                outcome = bad("weights of another run or layout".into());
                return;
            }
            if h.shutdown != 0 {
                outcome = Ok(Some(true));
                return;
            }
            // A new learner incarnation (restart) is always followed, even to a lower version.
            if h.learner_epoch == epoch && current.is_some_and(|v| h.policy_version <= v) {
                return;
            }
            let n = h.n_params as usize;
            if n != policy.num_params()
                || h.obs_dim as usize != obs_dim
                || payload.len() != n + 2 * obs_dim
            {
                outcome = bad(format!(
                    "weights of {} params / obs {} (expected {} / {})",
                    n,
                    h.obs_dim,
                    policy.num_params(),
                    obs_dim
                ));
                return;
            }
            if let Err(e) = policy.set_params(&payload[..n]) {
                outcome = bad(e.to_string());
                return;
            }
            *norm = ObsNormalizer::read_from(&payload[n..], obs_dim, clip);
            quota = Some((h.policy_version, h.learner_epoch, h.steps_per_env as usize));
            outcome = Ok(Some(false));
            copying = t_copy.elapsed();
        })?;
        self.stats.transport += t0.elapsed().saturating_sub(copying);
        if let Some((v, e, q)) = quota {
            // Random streams restart per version (functions of seed, actor, env copy and
            // version), so a resumed run draws exactly what an uninterrupted one would.
            self.act_rng = stream(self.seed, self.id as u64, purpose::ACTION, v + 1);
            for (i, r) in self.env_rngs.iter_mut().enumerate() {
                *r = stream(
                    self.seed,
                    self.id as u64,
                    purpose::ENV,
                    (i as u64) | ((v + 1) << 20),
                );
            }
            self.version = Some(v);
            self.epoch = e;
            self.quota_left = q;
            self.state = ActorState::Collecting;
        }
        Ok(outcome? == Some(true))
    }

    /// Steps every env copy `n` times into one loaned fragment and sends it.
    fn collect_fragment(&mut self) -> Result<(), ActorError> {
        let n = self.quota_left.min(self.fragment_steps);
        let k = self.envs.len();
        let l = self.layout;
        let stride = l.stride();
        let od = self.spec.obs_dim;
        let ad = l.act_dim;
        let version = self.version.expect("quota implies weights");
        let last = n == self.quota_left;
        let (id, tag, seq, epoch) = (self.id as u32, self.run_tag, self.seq, self.epoch);
        let Self {
            ports,
            envs,
            env_rngs,
            act_rng,
            policy,
            norm,
            cur_obs,
            ep_return,
            ep_len,
            scratch_obs,
            scratch_act,
            scratch_logp,
            stats,
            ..
        } = self;
        let mut episodes = 0u64;
        let t0 = Instant::now();
        let mut stepping = Duration::ZERO;
        let (receivers, step_result) = ports.send_fragment(k * n * stride, |h, rows| {
            let t_step = Instant::now();
            for t in 0..n {
                for e in 0..k {
                    norm.apply(
                        &cur_obs[e * od..(e + 1) * od],
                        &mut scratch_obs[e * od..(e + 1) * od],
                    );
                }
                policy.act(scratch_obs, k, false, act_rng, scratch_act, scratch_logp);
                for e in 0..k {
                    let row = &mut rows[(e * n + t) * stride..(e * n + t + 1) * stride];
                    row[..od].copy_from_slice(&cur_obs[e * od..(e + 1) * od]);
                    let act = &scratch_act[e * ad..(e + 1) * ad];
                    row[l.action()..l.action() + ad].copy_from_slice(act);
                    let next = &mut row[l.next_obs()..l.next_obs() + od];
                    let step = envs[e].step(act, next)?;
                    ep_return[e] += step.reward;
                    row[l.episode_step()] = ep_len[e] as f32;
                    ep_len[e] += 1;
                    row[l.logp()] = scratch_logp[e];
                    row[l.reward()] = step.reward as f32;
                    row[l.terminated()] = f32::from(u8::from(step.terminated));
                    row[l.truncated()] = f32::from(u8::from(step.truncated));
                    let obs_slot = &mut cur_obs[e * od..(e + 1) * od];
                    if step.terminated || step.truncated {
                        row[l.episode_return()] = ep_return[e] as f32;
                        row[l.episode_len()] = ep_len[e] as f32;
                        ep_return[e] = 0.0;
                        ep_len[e] = 0;
                        episodes += 1;
                        envs[e].reset(&mut env_rngs[e], obs_slot);
                    } else {
                        row[l.episode_return()] = f32::NAN;
                        row[l.episode_len()] = 0.0;
                        obs_slot.copy_from_slice(&row[l.next_obs()..l.next_obs() + od]);
                    }
                }
            }
            stats.env_steps += (k * n) as u64;
            h.actor_id = id;
            h.run_tag = tag;
            h.policy_version = version;
            h.seq = seq;
            h.n_envs = k as u32;
            h.n_steps = n as u32;
            h.obs_dim = od as u32;
            h.act_dim = ad as u32;
            h.last_of_version = u32::from(last);
            h.learner_epoch = epoch;
            h.actor_env_steps = stats.env_steps;
            stepping = t_step.elapsed();
            Ok::<(), ActorError>(())
        })?;
        stats.transport += t0.elapsed().saturating_sub(stepping);
        stats.collect += stepping;
        step_result?;
        self.seq += 1;
        self.quota_left -= n;
        self.stats.fragments_sent += 1;
        self.stats.episodes += episodes;
        if receivers == 0 {
            self.stats.fragments_unreceived += 1;
            tracing::warn!(actor = self.id, "fragment reached no learner");
        }
        Ok(())
    }

    fn heartbeat(&mut self, state: ActorState) -> Result<(), ActorError> {
        let t0 = Instant::now();
        self.ports.heartbeat(Heartbeat {
            layout_version: LAYOUT_VERSION,
            actor_id: self.id as u32,
            run_tag: self.run_tag,
            pid: std::process::id(),
            state: state as u32,
            policy_version: self.version.unwrap_or(u64::MAX),
            env_steps: self.stats.env_steps,
            fragments_sent: self.stats.fragments_sent,
        })?;
        self.stats.transport += t0.elapsed();
        self.last_heartbeat = Some(Instant::now());
        Ok(())
    }
}
