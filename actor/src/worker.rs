//! The rollout worker: steps `envs_per_actor` env copies with the current policy, writes each
//! fragment straight into a loaned shared-memory sample, and follows the learner's weights.
//!
//! Protocol (on-policy): every weights version carries a quota of steps per env copy. The actor
//! collects exactly that quota under that version — in fragments of at most
//! `actor.fragment_steps` steps, the last one flagged `last_of_version` — then waits for the
//! next version. Episodes run on across versions (as in SB3/CleanRL rollouts); every fragment
//! carries the version that chose all of its actions.
//!
//! Evaluation: the learner asks for evaluation episodes of a policy version (an `EvalRequest`
//! naming this actor's share). They take priority over collecting: each poll runs one whole
//! episode on a separate env (so the rollout envs and streams are untouched) and sends its
//! outcome back; episode `e` is a function of the request's seed and `e` alone.
//!
//! The worker is a state machine driven by [`ActorWorker::poll`], so the same code runs in its
//! own process ([`ActorWorker::run`]) or interleaved with the learner in one thread (serial mode).

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use dail_common::adapted_policy::{AdaptedModel, AdaptedPolicy};
use dail_common::config::Config;
use dail_common::normalizer::ObsNormalizer;
use dail_common::policy::Policy;
use dail_common::transport::{ActorPorts, TransportSpec};
use dail_common::wire::{
    run_tag, ActorState, EvalDomain, EvalEpisode, Heartbeat, PolicyForm, RowLayout, LAYOUT_VERSION,
    NO_SUCCESS_FLAG,
};
use iceoryx2::prelude::Service;
use rand::rngs::StdRng;

use crate::env::synthetic::Synthetic;
use crate::env::{make_env_with, AdroitDomain, Env, EnvSpec};
use crate::error::ActorError;
use crate::eval::{policy_mode, random_action, random_action_stream, run_episode};
use crate::seeding::{purpose, stream};
use crate::{expert_domain, learner_domain};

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
    /// Evaluation episodes run for the learner.
    pub eval_episodes: u64,
    /// Time spent in them.
    pub eval: Duration,
}

/// One evaluation episode this actor was asked to run.
#[derive(Debug, Clone, Copy, PartialEq)]
struct EvalJob {
    eval_id: u64,
    epoch: u32,
    version: u64,
    seed: u64,
    form: PolicyForm,
    domain: EvalDomain,
    episode: u32,
}

/// Where evaluation episodes run: an env id and its physics.
struct EvalDomains {
    learner: (String, AdroitDomain),
    expert: (String, AdroitDomain),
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
    eval_jobs: VecDeque<EvalJob>,
    eval_envs: Vec<(EvalDomain, Box<dyn Env>)>,
    eval_domains: EvalDomains,
    /// GAMA-PA's adapted policy, with the (version, epoch) of the weights that carried it.
    adapted: Option<(u64, u32, AdaptedPolicy)>,
    /// `[actor] synthetic_env`: every env copy is a shape-only stand-in (benchmarks).
    synthetic_env: bool,
}

/// The env `id` in `domain`, or its shape-only stand-in ([`Synthetic`]) for benchmarks.
fn build_env(synthetic: bool, id: &str, domain: &AdroitDomain) -> Result<Box<dyn Env>, ActorError> {
    Ok(if synthetic {
        Box::new(Synthetic::new(crate::env::env_spec(id)?))
    } else {
        make_env_with(id, domain)?
    })
}

impl<S: Service> ActorWorker<S> {
    /// Builds the env copies (reset from this actor's streams) and opens the ports.
    pub fn new(cfg: &Config, run_id: &str, actor_id: usize) -> Result<Self, ActorError> {
        let tspec = TransportSpec::for_run(cfg, run_id)?;
        let k = cfg.actor.envs_per_actor;
        let mut envs = Vec::with_capacity(k);
        let mut env_rngs = Vec::with_capacity(k);
        let domain = learner_domain(cfg);
        for i in 0..k {
            envs.push(build_env(cfg.actor.synthetic_env, cfg.env_id(), &domain)?);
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
        let policy = Policy::for_run(cfg, &spec, &mut init_rng);
        Ok(Self {
            id: actor_id,
            ports,
            layout,
            envs,
            env_rngs,
            act_rng: stream(cfg.seed, actor_id as u64, purpose::ACTION, 0),
            policy,
            norm: ObsNormalizer::identity(spec.obs_dim),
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
            eval_jobs: VecDeque::new(),
            // Built now, so no evaluation waits for a model to load.
            eval_envs: vec![(
                EvalDomain::Learner,
                build_env(cfg.actor.synthetic_env, cfg.env_id(), &domain)?,
            )],
            eval_domains: EvalDomains {
                learner: (cfg.env_id().to_string(), domain),
                expert: (cfg.expert_env_id().to_string(), expert_domain(cfg)),
            },
            adapted: None,
            synthetic_env: cfg.actor.synthetic_env,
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

    /// Does one bounded piece of work: take new weights and evaluation requests if any, run one
    /// evaluation episode if one is ready (they come first), else send one fragment if the
    /// quota is not done; heartbeat when due.
    pub fn poll(&mut self) -> Result<Poll, ActorError> {
        if self.take_weights()? {
            self.heartbeat(ActorState::Leaving)?;
            return Ok(Poll::Shutdown);
        }
        self.take_eval_requests()?;
        if let Some(job) = self.next_eval_job() {
            self.state = ActorState::Evaluating;
            self.run_eval_job(job)?;
            self.heartbeat_if_due()?;
            return Ok(Poll::Busy);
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
            if self.state == ActorState::Evaluating {
                self.state = ActorState::Waiting;
            }
            Poll::Idle
        };
        self.heartbeat_if_due()?;
        Ok(result)
    }

    fn heartbeat_if_due(&mut self) -> Result<(), ActorError> {
        let due = self
            .last_heartbeat
            .is_none_or(|t| t.elapsed() >= self.heartbeat_every);
        if due {
            self.heartbeat(self.state)?;
        }
        Ok(())
    }

    /// Queues the episodes of every new evaluation request that names this actor.
    fn take_eval_requests(&mut self) -> Result<(), ActorError> {
        let (id, tag) = (self.id as u32, self.run_tag);
        let jobs = &mut self.eval_jobs;
        let t0 = Instant::now();
        self.ports.drain_eval_requests(|h, shares| {
            let (Some(form), Some(domain)) = (
                PolicyForm::from_u32(h.policy_form),
                EvalDomain::from_u32(h.domain),
            ) else {
                return;
            };
            if h.layout_version != LAYOUT_VERSION || h.run_tag != tag {
                return;
            }
            for share in shares.iter().filter(|s| s.actor_id == id) {
                for episode in share.first..share.first + share.count {
                    let job = EvalJob {
                        eval_id: h.eval_id,
                        epoch: h.learner_epoch,
                        version: h.policy_version,
                        seed: h.seed,
                        form,
                        domain,
                        episode,
                    };
                    if !jobs.contains(&job) {
                        jobs.push_back(job);
                    }
                }
            }
        })?;
        self.stats.transport += t0.elapsed();
        Ok(())
    }

    /// The oldest queued evaluation episode if this actor holds what it needs (the learner's
    /// epoch, and the weights version of its policy form); stale ones are dropped.
    fn next_eval_job(&mut self) -> Option<EvalJob> {
        let (epoch, version) = (self.epoch, self.version);
        let adapted = self.adapted.as_ref().map(|(v, e, _)| (*v, *e));
        // Episodes of an older version than ours are stale (the learner moved on).
        self.eval_jobs.retain(|j| {
            j.epoch != epoch
                || j.form == PolicyForm::Random
                || match j.form {
                    PolicyForm::Adapted => adapted.is_none_or(|(v, _)| j.version >= v),
                    _ => version.is_none_or(|v| j.version >= v),
                }
        });
        let job = *self.eval_jobs.front()?;
        let ready = job.epoch == epoch
            && match job.form {
                PolicyForm::Random => true,
                PolicyForm::Policy => version == Some(job.version),
                PolicyForm::Adapted => adapted == Some((job.version, job.epoch)),
            };
        if ready {
            self.eval_jobs.pop_front()
        } else {
            None
        }
    }

    /// Runs one evaluation episode and sends its outcome.
    fn run_eval_job(&mut self, job: EvalJob) -> Result<(), ActorError> {
        let t0 = Instant::now();
        let slot = match self.eval_envs.iter().position(|(d, _)| *d == job.domain) {
            Some(i) => i,
            None => {
                let (id, domain) = match job.domain {
                    EvalDomain::Learner => &self.eval_domains.learner,
                    EvalDomain::Expert => &self.eval_domains.expert,
                };
                let env = build_env(self.synthetic_env, id, domain)?;
                self.eval_envs.push((job.domain, env));
                self.eval_envs.len() - 1
            }
        };
        let env = self.eval_envs[slot].1.as_mut();
        let e = job.episode as usize;
        let outcome = match job.form {
            PolicyForm::Policy => {
                run_episode(env, job.seed, e, policy_mode(&self.policy, &self.norm))?
            }
            PolicyForm::Random => {
                let space = env.spec().action_space.clone();
                let mut rng: StdRng = random_action_stream(job.seed, e);
                run_episode(env, job.seed, e, |_, a| random_action(&space, &mut rng, a))?
            }
            PolicyForm::Adapted => {
                let (_, _, p) = self
                    .adapted
                    .as_ref()
                    .expect("ready implies the adapted policy");
                run_episode(env, job.seed, e, |o, a| p.act(o, a))?
            }
        };
        self.stats.eval += t0.elapsed();
        self.stats.eval_episodes += 1;
        let t1 = Instant::now();
        self.ports.send_eval_result(EvalEpisode {
            layout_version: LAYOUT_VERSION,
            actor_id: self.id as u32,
            run_tag: self.run_tag,
            learner_epoch: job.epoch,
            episode: job.episode,
            eval_id: job.eval_id,
            episode_return: outcome.episode_return,
            length: outcome.length as u32,
            success: outcome.success.map_or(NO_SUCCESS_FLAG, u32::from),
        })?;
        self.stats.transport += t1.elapsed();
        Ok(())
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
                Poll::Idle => {
                    self.ports.wait(self.heartbeat_every)?;
                }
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
        let obs_dim = self.spec.obs_dim;
        let mut quota = None;
        let mut adapted = None;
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
            if h.policy_form == PolicyForm::Adapted as u32 {
                match AdaptedModel::from_flat(payload).map(|m| m.policy()) {
                    Ok(Ok(p)) => {
                        adapted = Some((h.policy_version, h.learner_epoch, p));
                        quota = Some((h.policy_version, h.learner_epoch, 0));
                        outcome = Ok(Some(false));
                    }
                    Ok(Err(e)) => outcome = bad(e.to_string()),
                    Err(e) => outcome = bad(e.to_string()),
                }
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
            *norm = ObsNormalizer::read_from(&payload[n..], obs_dim, h.obs_clip);
            quota = Some((h.policy_version, h.learner_epoch, h.steps_per_env as usize));
            outcome = Ok(Some(false));
            copying = t_copy.elapsed();
        })?;
        self.stats.transport += t0.elapsed().saturating_sub(copying);
        if adapted.is_some() {
            self.adapted = adapted;
        }
        if let Some((v, e, q)) = quota {
            if e != self.epoch {
                // A new learner incarnation: the dead one's evaluations are void.
                self.eval_jobs.retain(|j| j.epoch == e);
            }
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
            learner_epoch: self.epoch,
            reserved: 0,
        })?;
        self.stats.transport += t0.elapsed();
        self.last_heartbeat = Some(Instant::now());
        Ok(())
    }
}
