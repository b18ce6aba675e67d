//! The learner: receives fragments, keeps only those of the current policy version, updates
//! the policy when every live actor has delivered its quota, and broadcasts the new weights.
//!
//! Like the actor it is a state machine ([`Learner::poll`]) so that the same code runs as its
//! own process ([`Learner::run`]) or interleaved with actors in one thread.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Checkpoints live in `<run dir>/checkpoints`.
pub const CHECKPOINT_DIR: &str = "checkpoints";
use std::time::{Duration, Instant};

use dail_actor::env::{env_spec, EnvSpec};
use dail_actor::eval::{evaluate, evaluate_parallel, evaluate_random, EvalResult};
use dail_actor::seeding::{mix, stream};
use dail_actor::{learner_domain, policy_for, transport_spec};
use dail_common::config::Config;
use dail_common::normalizer::{ObsNormalizer, RunningMeanStd};
use dail_common::transport::LearnerPorts;
use dail_common::wire::{run_tag, ActorState, FragmentHeader, WeightsHeader, LAYOUT_VERSION};
use iceoryx2::prelude::Service;
use rand::rngs::StdRng;
use serde_json::json;

use crate::algo::{Algo, DemoRows};
use crate::bc;
use crate::error::LearnerError;
use crate::rollout::Batch;
use crate::run_files::{
    write_json, write_metrics_csv, MetricsLog, SavedPolicy, Summary, POLICY_FILE, SUMMARY_FILE,
};
use crate::trpo::{Trpo, TrpoStats};
use dail_common::checkpoint::{newest_valid, Checkpoint, Tensor};

/// How long the learner waits for the configured actors to join.
pub const JOIN_TIMEOUT: Duration = Duration::from_secs(60);

/// What the learner knows about one actor.
#[derive(Debug, Clone)]
struct ActorInfo {
    last_seen: Instant,
    done_version: Option<u64>,
    next_seq: Option<u64>,
    env_steps: u64,
}

impl ActorInfo {
    fn new(now: Instant) -> Self {
        Self {
            last_seen: now,
            done_version: None,
            next_seq: None,
            env_steps: 0,
        }
    }
}

/// Result of one [`Learner::poll`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LearnerPoll {
    /// Nothing to do right now: wait for actors.
    Waiting,
    /// Did some work; poll again.
    Progress,
    /// Training is over; call [`Learner::finish`].
    Finished,
}

/// Counters reported in metrics and the summary.
#[derive(Debug, Clone, Copy, Default)]
struct Counters {
    env_steps: u64,
    env_steps_trained: u64,
    updates: u64,
    stale_fragments: u64,
    rejected_fragments: u64,
    lost_fragments: u64,
    surplus_fragments: u64,
    skipped_updates: u64,
}

/// The learner of one run.
pub struct Learner<S: Service> {
    cfg: Config,
    run_dir: PathBuf,
    ports: LearnerPorts<S>,
    spec: EnvSpec,
    run_tag: u64,
    trpo: Trpo,
    algo: Algo,
    rms: RunningMeanStd,
    norm: ObsNormalizer,
    version: u64,
    batch: Batch,
    actors: BTreeMap<u32, ActorInfo>,
    joined: bool,
    no_actor_since: Option<Instant>,
    counters: Counters,
    rng: StdRng,
    metrics: MetricsLog,
    start: Instant,
    next_eval_at: u64,
    last_eval: Option<f64>,
    reached: Option<(u64, f64)>,
    last_update_at: Instant,
    steps_at_last_update: u64,
    wall_offset: f64,
    epoch: u32,
}

impl<S: Service> Learner<S> {
    /// Builds networks from the config's seed, opens the services and publishes version 0.
    pub fn new(cfg: Config, run_dir: &Path, run_id: &str) -> Result<Self, LearnerError> {
        let spec = env_spec(cfg.env_id()).map_err(dail_actor::ActorError::from)?;
        let expert_spec = env_spec(cfg.expert_env_id()).map_err(dail_actor::ActorError::from)?;
        let tspec = transport_spec(&cfg, run_id)?;
        let mut init = stream(cfg.seed, u64::MAX - 1, 0, 0);
        let policy = policy_for(&cfg, &spec, &mut init);
        let value = crate::trpo::value_net(&cfg, spec.obs_dim, &mut init);
        let weights_len = policy.num_params() + 2 * spec.obs_dim;
        let ports = LearnerPorts::<S>::new(&tspec, weights_len)?;
        let (cleaned, _) = ports.services().cleanup_dead_nodes();
        if cleaned > 0 {
            tracing::info!(
                cleaned,
                "removed stale shared-memory resources of dead processes"
            );
        }
        let mut algo_rng = stream(cfg.seed, u64::MAX - 1, 2, 0);
        let algo = Algo::new(&cfg, &expert_spec, &spec, &mut algo_rng)?;
        let mut rms = RunningMeanStd::new(spec.obs_dim);
        let mut norm = rms.snapshot(cfg.policy.obs_clip, cfg.policy.normalize_obs);
        let mut trpo = Trpo::new(policy, value, cfg.trpo.clone());
        // BC trains the policy here and stops; a BC warm start trains it here and goes on.
        let bc_rows = match &algo {
            Algo::Bc => Some(DemoRows::load(
                &cfg.demos.learner,
                &spec,
                cfg.demos.max_episodes,
            )?),
            Algo::DailGan { expert, .. } | Algo::Gail { expert, .. } if cfg.bc.warm_start => {
                Some(expert.clone())
            }
            Algo::Trpo | Algo::ConstReward(_) if cfg.bc.warm_start => Some(DemoRows::load(
                &cfg.demos.learner,
                &spec,
                cfg.demos.max_episodes,
            )?),
            _ => None,
        };
        if let Some(rows) = bc_rows {
            let d = &rows.demos;
            let r = bc::train(
                &mut trpo.policy,
                &d.observations,
                &d.actions,
                d.rows(),
                &cfg.bc,
                &cfg.policy,
                &mut algo_rng,
            );
            tracing::info!(
                "behavioural cloning on {} demo rows: mean log-likelihood {:.3} -> {:.3}",
                d.rows(),
                r.log_likelihood.first().copied().unwrap_or(f64::NAN),
                r.log_likelihood.last().copied().unwrap_or(f64::NAN)
            );
            norm = r.norm;
            rms = r.rms;
        }
        let metrics = MetricsLog::open(run_dir)?;
        let mut l = Self {
            batch: Batch::new(spec.obs_dim, spec.action_space.dim()),
            rng: stream(cfg.seed, u64::MAX - 1, 1, 0),
            next_eval_at: cfg.run.eval_every_steps,
            run_dir: run_dir.to_path_buf(),
            run_tag: run_tag(run_id),
            ports,
            spec,
            trpo,
            algo,
            rms,
            norm,
            version: 0,
            actors: BTreeMap::new(),
            joined: false,
            no_actor_since: None,
            counters: Counters::default(),
            metrics,
            start: Instant::now(),
            last_eval: None,
            reached: None,
            last_update_at: Instant::now(),
            steps_at_last_update: 0,
            wall_offset: 0.0,
            epoch: rand::random::<u32>() | 1,
            cfg,
        };
        l.publish(false)?;
        Ok(l)
    }

    /// Current policy version.
    pub fn version(&self) -> u64 {
        self.version
    }

    /// Policy updates done so far.
    pub fn updates(&self) -> u64 {
        self.counters.updates
    }

    /// The run directory.
    pub fn run_dir(&self) -> &Path {
        &self.run_dir
    }

    /// The run's configuration.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    fn live_actors(&self) -> usize {
        self.actors.len()
    }

    fn steps_per_env(&self) -> u32 {
        // Before all configured actors joined, plan for all of them; after, for those alive
        // (actors may join or leave while a run trains: `dail scale`).
        let live = if self.joined {
            self.live_actors().max(1)
        } else {
            self.cfg.actors.max(1)
        };
        let per = self
            .cfg
            .trpo
            .batch_steps
            .div_ceil(live * self.cfg.actor.envs_per_actor);
        per.max(1) as u32
    }

    fn publish(&mut self, shutdown: bool) -> Result<(), LearnerError> {
        let n = self.trpo.policy.num_params();
        let od = self.spec.obs_dim;
        let header = WeightsHeader {
            layout_version: LAYOUT_VERSION,
            shutdown: u32::from(shutdown),
            run_tag: self.run_tag,
            policy_version: self.version,
            n_params: n as u32,
            obs_dim: od as u32,
            steps_per_env: self.steps_per_env(),
            live_actors: self.live_actors() as u32,
            learner_epoch: self.epoch,
            reserved: 0,
        };
        let params = self.trpo.policy.params();
        let norm = &self.norm;
        self.ports.publish_weights(header, n + 2 * od, |p| {
            p[..n].copy_from_slice(&params);
            norm.write_to(&mut p[n..]);
        })?;
        Ok(())
    }

    /// Receives what arrived, and updates when the batch is complete.
    pub fn poll(&mut self) -> Result<LearnerPoll, LearnerError> {
        let now = Instant::now();
        self.ports.refresh_connections();
        // Heartbeats: liveness.
        let tag = self.run_tag;
        let mut leaving = vec![];
        let actors = &mut self.actors;
        self.ports.drain_heartbeats(|hb| {
            if hb.run_tag != tag || hb.layout_version != LAYOUT_VERSION {
                return;
            }
            if ActorState::from_u32(hb.state) == Some(ActorState::Leaving) {
                leaving.push(hb.actor_id);
                return;
            }
            let a = actors
                .entry(hb.actor_id)
                .or_insert_with(|| ActorInfo::new(now));
            a.last_seen = now;
            a.env_steps = a.env_steps.max(hb.env_steps);
        })?;
        for id in leaving {
            if self.actors.remove(&id).is_some() {
                tracing::info!(actor = id, "actor left");
            }
        }
        let timeout = Duration::from_millis(self.cfg.transport.heartbeat_timeout_ms);
        let dead: Vec<u32> = self
            .actors
            .iter()
            .filter(|(_, a)| now.duration_since(a.last_seen) > timeout)
            .map(|(id, _)| *id)
            .collect();
        for id in dead {
            tracing::warn!(actor = id, "actor silent for {timeout:?}: treated as dead");
            self.actors.remove(&id);
            self.ports.services().cleanup_dead_nodes();
        }

        // Fragments: keep the current version only.
        let mut progressed = false;
        let batch_cap = self.cfg.trpo.batch_steps;
        let epoch = self.epoch;
        let (version, batch, actors, counters) = (
            self.version,
            &mut self.batch,
            &mut self.actors,
            &mut self.counters,
        );
        self.ports.drain_fragments(|h: &FragmentHeader, rows| {
            progressed = true;
            if h.run_tag != tag || h.layout_version != LAYOUT_VERSION {
                counters.rejected_fragments += 1;
                return;
            }
            let steps = u64::from(h.n_envs) * u64::from(h.n_steps);
            counters.env_steps += steps;
            let a = actors
                .entry(h.actor_id)
                .or_insert_with(|| ActorInfo::new(now));
            a.last_seen = now;
            if let Some(expect) = a.next_seq {
                if h.seq > expect {
                    counters.lost_fragments += h.seq - expect;
                }
            }
            a.next_seq = Some(h.seq + 1);
            // Another version, or this version number of a dead learner incarnation: stale.
            if h.policy_version != version || h.learner_epoch != epoch {
                counters.stale_fragments += 1;
                return;
            }
            if batch.len() >= batch_cap {
                // Throughput mode sends more than the quota; the batch size stays fixed.
                counters.surplus_fragments += 1;
                if h.last_of_version != 0 {
                    a.done_version = Some(version);
                }
                return;
            }
            if !batch.push_fragment(h, rows) {
                counters.rejected_fragments += 1;
                tracing::warn!(
                    actor = h.actor_id,
                    "fragment rejected: malformed or non-finite"
                );
                return;
            }
            if h.last_of_version != 0 {
                a.done_version = Some(version);
            }
        })?;

        // Startup barrier: all configured actors must join.
        if !self.joined {
            if self.live_actors() >= self.cfg.actors {
                self.joined = true;
                tracing::info!(actors = self.live_actors(), "all actors joined");
            } else if self.start.elapsed() > JOIN_TIMEOUT {
                return Err(LearnerError::ActorsMissing {
                    joined: self.live_actors(),
                    expected: self.cfg.actors,
                    secs: JOIN_TIMEOUT.as_secs(),
                });
            } else {
                return Ok(if progressed {
                    LearnerPoll::Progress
                } else {
                    LearnerPoll::Waiting
                });
            }
        }
        if self.algo.is_offline() {
            return Ok(LearnerPoll::Finished);
        }
        if self.actors.is_empty() {
            let since = *self.no_actor_since.get_or_insert(now);
            if now.duration_since(since) > 2 * timeout {
                return Err(LearnerError::NoActors {
                    secs: now.duration_since(since).as_secs(),
                });
            }
        } else {
            self.no_actor_since = None;
        }

        let complete = !self.batch.is_empty()
            && !self.actors.is_empty()
            && self
                .actors
                .values()
                .all(|a| a.done_version == Some(self.version));
        if !complete {
            return Ok(if progressed {
                LearnerPoll::Progress
            } else {
                LearnerPoll::Waiting
            });
        }
        self.update()?;
        if self.should_stop() {
            return Ok(LearnerPoll::Finished);
        }
        self.publish(false)?;
        Ok(LearnerPoll::Progress)
    }

    fn should_stop(&self) -> bool {
        self.reached.is_some() || self.counters.env_steps_trained >= self.cfg.run.total_env_steps
    }

    fn update(&mut self) -> Result<(), LearnerError> {
        let t0 = Instant::now();
        let n = self.batch.len();
        if matches!(self.algo, Algo::GamaPa(_)) {
            return self.explore_for_gama_pa(n);
        }
        // The update's random stream is a function of (seed, update index), so a resumed run
        // draws what the uninterrupted one would have.
        self.rng = stream(self.cfg.seed, u64::MAX - 1, 1, self.counters.updates + 1);
        let (stats, algo_metrics) = match guarded_update(
            &mut self.trpo,
            &mut self.algo,
            &self.batch,
            &self.norm,
            &mut self.rng,
        ) {
            Guarded::Applied(stats, m) => (stats, m),
            Guarded::RolledBack(why) => {
                // The batch is discarded; actors get a fresh quota under a new version number
                // with the unchanged parameters.
                self.counters.skipped_updates += 1;
                tracing::warn!(
                    update = self.counters.updates + 1,
                    "update skipped and rolled back: {why}"
                );
                self.version += 1;
                self.batch.clear();
                for a in self.actors.values_mut() {
                    a.done_version = None;
                }
                return Ok(());
            }
        };
        let update_s = t0.elapsed().as_secs_f64();
        // The normaliser moves after the update, so version v's policy and stats stay paired.
        // A BC warm start keeps the demonstrations' statistics: moving them would change the
        // cloned policy's inputs under it.
        if !self.cfg.bc.warm_start {
            self.rms
                .update_strided(&self.batch.obs, self.spec.obs_dim, n);
            self.norm = self
                .rms
                .snapshot(self.cfg.policy.obs_clip, self.cfg.policy.normalize_obs);
        }
        self.version += 1;
        self.counters.updates += 1;
        self.counters.env_steps_trained += n as u64;

        let ep_mean = if self.batch.episodes.is_empty() {
            None
        } else {
            Some(
                self.batch.episodes.iter().map(|e| e.0).sum::<f64>()
                    / self.batch.episodes.len() as f64,
            )
        };
        let mut eval = None;
        if self.cfg.run.eval_every_steps > 0 && self.counters.env_steps_trained >= self.next_eval_at
        {
            while self.next_eval_at <= self.counters.env_steps_trained {
                self.next_eval_at += self.cfg.run.eval_every_steps;
            }
            let r = self.evaluate(self.cfg.run.eval_episodes, mix(self.counters.updates))?;
            if let Some(target) = self.cfg.run.target_return {
                // A short evaluation that passes is confirmed on `final_eval_episodes` fresh
                // episodes before training stops, so a lucky handful never ends a run.
                let confirmed = r.mean >= target
                    && (self.cfg.run.final_eval_episodes <= r.episodes
                        || self
                            .evaluate(
                                self.cfg.run.final_eval_episodes,
                                mix(!self.counters.updates),
                            )?
                            .mean
                            >= target);
                if confirmed && self.reached.is_none() {
                    self.reached = Some((
                        self.counters.env_steps_trained,
                        self.start.elapsed().as_secs_f64() + self.wall_offset,
                    ));
                }
            }
            self.last_eval = Some(r.mean);
            eval = Some(r);
        }
        let wall = self.start.elapsed().as_secs_f64() + self.wall_offset;
        let dt = self.last_update_at.elapsed().as_secs_f64().max(1e-9);
        let sps = (self.counters.env_steps - self.steps_at_last_update) as f64 / dt;
        self.last_update_at = Instant::now();
        self.steps_at_last_update = self.counters.env_steps;
        let mut rec = self.record_head(wall);
        let body = json!({
            "losses/policy_kl": stats.kl,
            "losses/surrogate_old": stats.surrogate_old,
            "losses/surrogate_new": stats.surrogate_new,
            "losses/value": stats.value_loss,
            "losses/explained_variance": stats.explained_variance,
            "losses/entropy": stats.entropy,
            "trpo/step_fraction": stats.step_fraction,
            "trpo/line_search_trials": stats.line_search_trials,
            "trpo/cg_residual": stats.cg_residual,
            "debug/logp_mismatch": stats.logp_mismatch,
            "perf/env_steps_per_s": sps,
            "perf/update_s": update_s,
            "transport/stale_fragments": self.counters.stale_fragments,
            "transport/rejected_fragments": self.counters.rejected_fragments,
            "transport/lost_fragments": self.counters.lost_fragments,
            "transport/surplus_fragments": self.counters.surplus_fragments,
            "debug/skipped_updates": self.counters.skipped_updates,
            "transport/live_actors": self.live_actors(),
        });
        for (k, v) in body.as_object().expect("an object") {
            rec[k] = v.clone();
        }
        if let Some(m) = ep_mean {
            rec["charts/episodic_return"] = json!(m);
        }
        for (k, v) in algo_metrics {
            rec[k] = v;
        }
        if let Some(r) = &eval {
            rec["charts/eval_return"] = json!(r.mean);
            rec["charts/eval_return_std"] = json!(r.std);
            if let Some(sr) = r.success_rate {
                rec["charts/eval_success_rate"] = json!(sr);
            }
        }
        self.metrics.write(&rec)?;
        // The user-facing progress (bar or periodic lines) is drawn by `dail train` from
        // metrics.jsonl; this per-update line is for `RUST_LOG=debug`.
        tracing::debug!(
            "update {:>4} | steps {:>8} | return {:>8} | eval {:>8} | kl {:.4} | {:>7.0} steps/s",
            self.counters.updates,
            self.counters.env_steps_trained,
            ep_mean.map_or("-".into(), |m| format!("{m:.1}")),
            eval.as_ref()
                .map_or("-".into(), |r| format!("{:.1}", r.mean)),
            stats.kl,
            sps
        );
        self.batch.clear();
        for a in self.actors.values_mut() {
            a.done_version = None;
        }
        let every = self.cfg.run.checkpoint_every_updates;
        if every > 0 && self.counters.updates.is_multiple_of(every) {
            self.write_checkpoint()?;
        }
        Ok(())
    }

    /// The index columns every `metrics.jsonl` record starts with, and the batch's episodes.
    fn record_head(&self, wall: f64) -> serde_json::Value {
        json!({
            "update": self.counters.updates,
            "policy_version": self.version,
            "env_steps": self.counters.env_steps,
            "env_steps_trained": self.counters.env_steps_trained,
            "wall_s": wall,
            "charts/episodes": self.batch.episodes.len(),
        })
    }

    /// GAMA-PA's "update": keep the batch as exploration rows for its dynamics model; the
    /// policy the actors run stays the untrained one (a new version only renews their quota).
    fn explore_for_gama_pa(&mut self, n: usize) -> Result<(), LearnerError> {
        let Algo::GamaPa(g) = &mut self.algo else {
            unreachable!("called for gama-pa only")
        };
        g.absorb(&self.batch);
        let explored = g.explored_rows();
        self.version += 1;
        self.counters.updates += 1;
        self.counters.env_steps_trained += n as u64;
        let wall = self.start.elapsed().as_secs_f64() + self.wall_offset;
        let mut rec = self.record_head(wall);
        rec["gama_pa/exploration_rows"] = json!(explored);
        rec["transport/live_actors"] = json!(self.live_actors());
        self.metrics.write(&rec)?;
        self.batch.clear();
        for a in self.actors.values_mut() {
            a.done_version = None;
        }
        Ok(())
    }

    /// Everything needed to continue this run: networks, optimiser states, normaliser,
    /// counters and algorithm state (random streams are functions of the counters).
    pub fn checkpoint(&self) -> Checkpoint {
        let mut tensors = vec![
            flat("policy", self.trpo.policy.params()),
            flat("value", self.trpo.value.params()),
            flat("value_adam_m", self.trpo.value_opt.m.clone()),
            flat("value_adam_v", self.trpo.value_opt.v.clone()),
        ];
        let mut algo_meta = serde_json::Value::Null;
        if let Algo::DailGan { gan, .. } | Algo::Gail { gan, .. } = &self.algo {
            let st = gan.state();
            for (name, p, adam) in [
                ("feature", &st.feature, &st.adam_feature),
                ("generator", &st.generator, &st.adam_generator),
                ("discriminator", &st.discriminator, &st.adam_discriminator),
            ] {
                tensors.push(flat(&format!("gan/{name}"), p.clone()));
                tensors.push(flat(&format!("gan/{name}_adam_m"), adam.m.clone()));
                tensors.push(flat(&format!("gan/{name}_adam_v"), adam.v.clone()));
            }
            algo_meta = json!({
                "adam_t": [st.adam_feature.t, st.adam_generator.t, st.adam_discriminator.t],
                "obs_stats": st.obs_stats,
            });
        }
        let c = self.counters;
        Checkpoint {
            task: self.cfg.task.clone(),
            algo: self.cfg.algo.clone(),
            update: c.updates,
            policy_version: self.version,
            env_steps: c.env_steps,
            tensors,
            meta: json!({
                "config": self.cfg.to_toml(),
                "counters": {
                    "env_steps": c.env_steps, "env_steps_trained": c.env_steps_trained,
                    "updates": c.updates, "stale_fragments": c.stale_fragments,
                    "rejected_fragments": c.rejected_fragments, "lost_fragments": c.lost_fragments,
                    "surplus_fragments": c.surplus_fragments, "skipped_updates": c.skipped_updates,
                },
                "value_adam_t": self.trpo.value_opt.t,
                "normalizer": self.rms,
                "next_eval_at": self.next_eval_at,
                "reached": self.reached,
                "wall_seconds": self.start.elapsed().as_secs_f64() + self.wall_offset,
                "algo_state": algo_meta,
            }),
        }
    }

    /// Writes a checkpoint now (atomically; keeps the newest `run.keep_checkpoints`).
    pub fn write_checkpoint(&self) -> Result<PathBuf, LearnerError> {
        let dir = self.run_dir.join(CHECKPOINT_DIR);
        let path = self
            .checkpoint()
            .write(&dir, self.cfg.run.keep_checkpoints)
            .map_err(|e| LearnerError::Checkpoint(dail_common::error::error_chain(&e)))?;
        tracing::debug!(path = %path.display(), "checkpoint written");
        write_metrics_csv(&self.run_dir)?;
        Ok(path)
    }

    /// Continues from the newest valid checkpoint of the run directory (skipping damaged newer
    /// files, each reported). Returns the update it resumed at.
    pub fn resume_from_newest(&mut self) -> Result<u64, LearnerError> {
        let dir = self.run_dir.join(CHECKPOINT_DIR);
        let found = newest_valid(&dir, Some((self.cfg.task.as_str(), self.cfg.algo.as_str())))
            .map_err(|e| LearnerError::Checkpoint(dail_common::error::error_chain(&e)))?;
        let Some((ckpt, path, skipped)) = found else {
            return Err(LearnerError::Checkpoint(format!(
                "no checkpoint in {} to resume from",
                dir.display()
            )));
        };
        for e in skipped {
            tracing::warn!(
                "skipped a damaged checkpoint: {}",
                dail_common::error::error_chain(&e)
            );
        }
        self.restore(&ckpt)
            .map_err(|e| LearnerError::Checkpoint(format!("checkpoint {}: {e}", path.display())))?;
        tracing::info!(
            update = ckpt.update,
            policy_version = ckpt.policy_version,
            "resumed from {}",
            path.display()
        );
        // Actors of this incarnation start at the restored version.
        self.publish(false)?;
        Ok(ckpt.update)
    }

    fn restore(&mut self, c: &Checkpoint) -> Result<(), String> {
        let t = |name: &str| -> Result<&[f32], String> {
            c.tensor(name)
                .map(|t| t.data.as_slice())
                .ok_or_else(|| format!("tensor `{name}` missing"))
        };
        let m = &c.meta;
        let get_u64 = |v: &serde_json::Value, k: &str| -> Result<u64, String> {
            v[k].as_u64().ok_or_else(|| format!("meta `{k}` missing"))
        };
        let mut policy = self.trpo.policy.clone();
        policy
            .set_params(t("policy")?)
            .map_err(|e| format!("policy: {e}"))?;
        let mut value = self.trpo.value.clone();
        value
            .set_params(t("value")?)
            .map_err(|e| format!("value: {e}"))?;
        let (vm, vv) = (t("value_adam_m")?, t("value_adam_v")?);
        if vm.len() != value.num_params() || vv.len() != value.num_params() {
            return Err("value Adam state has the wrong length".into());
        }
        let rms: RunningMeanStd = serde_json::from_value(m["normalizer"].clone())
            .map_err(|e| format!("normalizer: {e}"))?;
        if rms.mean.len() != self.spec.obs_dim {
            return Err("normalizer has the wrong dimension".into());
        }
        if let Algo::DailGan { gan, .. } | Algo::Gail { gan, .. } = &mut self.algo {
            let a = &m["algo_state"];
            let ts: Vec<u64> = serde_json::from_value(a["adam_t"].clone())
                .map_err(|e| format!("algo_state.adam_t: {e}"))?;
            let mut st = gan.state();
            let obs_stats = serde_json::from_value(a["obs_stats"].clone())
                .map_err(|e| format!("algo_state.obs_stats: {e}"))?;
            st.obs_stats = obs_stats;
            for (i, (name, p, adam)) in [
                ("feature", &mut st.feature, &mut st.adam_feature),
                ("generator", &mut st.generator, &mut st.adam_generator),
                (
                    "discriminator",
                    &mut st.discriminator,
                    &mut st.adam_discriminator,
                ),
            ]
            .into_iter()
            .enumerate()
            {
                *p = t(&format!("gan/{name}"))?.to_vec();
                adam.m = t(&format!("gan/{name}_adam_m"))?.to_vec();
                adam.v = t(&format!("gan/{name}_adam_v"))?.to_vec();
                adam.t = *ts.get(i).ok_or("algo_state.adam_t too short")?;
            }
            gan.load_state(st)
                .map_err(|e| dail_common::error::error_chain(&e))?;
        }
        let cm = &m["counters"];
        self.counters = Counters {
            env_steps: get_u64(cm, "env_steps")?,
            env_steps_trained: get_u64(cm, "env_steps_trained")?,
            updates: get_u64(cm, "updates")?,
            stale_fragments: get_u64(cm, "stale_fragments")?,
            rejected_fragments: get_u64(cm, "rejected_fragments")?,
            lost_fragments: get_u64(cm, "lost_fragments")?,
            surplus_fragments: get_u64(cm, "surplus_fragments")?,
            skipped_updates: cm["skipped_updates"].as_u64().unwrap_or(0),
        };
        self.trpo.policy = policy;
        self.trpo.value = value;
        self.trpo.value_opt.m = vm.to_vec();
        self.trpo.value_opt.v = vv.to_vec();
        self.trpo.value_opt.t = get_u64(m, "value_adam_t")?;
        self.rms = rms;
        self.norm = self
            .rms
            .snapshot(self.cfg.policy.obs_clip, self.cfg.policy.normalize_obs);
        self.version = c.policy_version;
        self.next_eval_at = get_u64(m, "next_eval_at")?;
        self.reached =
            serde_json::from_value(m["reached"].clone()).map_err(|e| format!("reached: {e}"))?;
        self.wall_offset = m["wall_seconds"].as_f64().unwrap_or(0.0);
        self.batch.clear();
        self.steps_at_last_update = self.counters.env_steps;
        Ok(())
    }

    /// Deterministic evaluation of the current policy with the current normaliser (uniform
    /// random actions for `--algo random`).
    pub fn evaluate(&self, episodes: usize, seed: u64) -> Result<EvalResult, LearnerError> {
        let domain = learner_domain(&self.cfg);
        if let Algo::Random = self.algo {
            return Ok(evaluate_random(self.cfg.env_id(), &domain, episodes, seed)?);
        }
        if let Algo::GamaPa(g) = &self.algo {
            let model = g.model().ok_or_else(|| {
                LearnerError::Algorithm("gama-pa is evaluated after its alignment only".into())
            })?;
            return evaluate_gama_pa(model, self.cfg.env_id(), &domain, episodes, seed);
        }
        Ok(evaluate(
            &self.trpo.policy,
            &self.norm,
            self.cfg.env_id(),
            &domain,
            episodes,
            seed,
        )?)
    }

    /// Runs until training ends (or SIGINT/SIGTERM), then finishes the run.
    pub fn run(mut self) -> Result<Summary, LearnerError> {
        loop {
            if self.ports.services().termination_requested() {
                tracing::warn!("termination requested: finishing early");
                break;
            }
            match self.poll()? {
                LearnerPoll::Finished => break,
                LearnerPoll::Progress => {}
                LearnerPoll::Waiting => self.ports.wait(Duration::from_millis(50))?,
            }
        }
        self.finish()
    }

    /// Tells actors to stop, runs the final evaluation, writes the final policy and summary.
    pub fn finish(mut self) -> Result<Summary, LearnerError> {
        self.publish(true)?;
        if !self.algo.is_offline() {
            self.write_checkpoint()?;
        }
        if let Algo::GamaPa(g) = &mut self.algo {
            let mut rng = stream(self.cfg.seed, u64::MAX - 1, 3, 0);
            let model = g.fit(&mut rng)?;
            let st = &model.stats;
            tracing::info!(
                "gama-pa: dynamics loss {:.4} -> {:.4} on {} rows; D(real) {:.3}, D(fake) {:.3}; \
                 reconstruction {:.4} -> {:.4}; {:.1} s",
                st.dynamics_loss_first,
                st.dynamics_loss_last,
                st.dynamics_rows,
                st.d_real,
                st.d_fake,
                st.reconstruction_loss_first,
                st.reconstruction_loss,
                st.fit_seconds
            );
            write_json(&self.run_dir.join(crate::gama_pa::MODEL_FILE), model)?;
        }
        // Training time: GAMA-PA's alignment included, the final evaluation not.
        let wall_seconds = self.start.elapsed().as_secs_f64() + self.wall_offset;
        write_metrics_csv(&self.run_dir)?;
        let saved = SavedPolicy::capture(&self.trpo.policy, &self.norm, self.version);
        write_json(&self.run_dir.join(POLICY_FILE), &saved)?;
        let eval = self.evaluate(
            self.cfg.run.final_eval_episodes,
            final_eval_seed(self.cfg.seed),
        )?;
        let summary = Summary {
            task: self.cfg.task.clone(),
            algo: self.cfg.algo.clone(),
            seed: self.cfg.seed,
            actors: self.cfg.actors,
            env_steps: self.counters.env_steps,
            env_steps_trained: self.counters.env_steps_trained,
            wall_seconds,
            eval_mean: eval.mean,
            eval_std: eval.std,
            eval_episodes: eval.episodes,
            eval_success_rate: eval.success_rate,
            updates: self.counters.updates,
            reached_target: self.reached.is_some(),
            env_steps_to_target: self.reached.map(|r| r.0),
            wall_seconds_to_target: self.reached.map(|r| r.1),
            stale_fragments: self.counters.stale_fragments,
            rejected_fragments: self.counters.rejected_fragments,
            lost_fragments: self.counters.lost_fragments,
            learner_peak_rss_mib: Some(crate::run_files::peak_rss_mib()),
        };
        write_json(&self.run_dir.join(SUMMARY_FILE), &summary)?;
        tracing::info!(
            "final eval over {} episodes: {:.2} ± {:.2}{}",
            eval.episodes,
            eval.mean,
            eval.std,
            eval.success_rate
                .map_or(String::new(), |s| format!(", success {:.0} %", 100.0 * s))
        );
        Ok(summary)
    }
}

/// Outcome of [`guarded_update`].
pub enum Guarded {
    /// The update was applied; its TRPO statistics and the algorithm's metrics.
    Applied(TrpoStats, serde_json::Map<String, serde_json::Value>),
    /// Something non-finite appeared; every network is as before the update. Why, in words.
    RolledBack(String),
}

/// Rewards (training a discriminator where there is one) and one TRPO update, undone entirely
/// if a reward, a loss or a parameter comes out non-finite.
pub fn guarded_update(
    trpo: &mut Trpo,
    algo: &mut Algo,
    batch: &Batch,
    norm: &ObsNormalizer,
    rng: &mut StdRng,
) -> Guarded {
    let trpo_backup = trpo.clone();
    let gan_backup = algo.gan_state();
    let restore = |trpo: &mut Trpo, algo: &mut Algo, why: String| {
        *trpo = trpo_backup.clone();
        algo.restore_gan_state(gan_backup.clone());
        Guarded::RolledBack(why)
    };
    let (rewards, metrics) = algo.rewards(batch, rng);
    if let Some(i) = rewards.iter().position(|r| !r.is_finite()) {
        return restore(trpo, algo, format!("reward of row {i} is {}", rewards[i]));
    }
    let stats = trpo.update(batch, &rewards, norm, rng);
    let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
    if !stats.kl.is_finite() || !stats.value_loss.is_finite() || !stats.surrogate_new.is_finite() {
        return restore(
            trpo,
            algo,
            format!(
                "non-finite loss (kl {}, value {})",
                stats.kl, stats.value_loss
            ),
        );
    }
    if !finite(&trpo.policy.params()) || !finite(&trpo.value.params()) {
        return restore(trpo, algo, "non-finite network parameters".into());
    }
    Guarded::Applied(stats, metrics)
}

fn flat(name: &str, data: Vec<f32>) -> Tensor {
    Tensor::new(name, vec![data.len()], data)
}

/// Deterministic evaluation of GAMA-PA's adapted policy (as [`evaluate`] for a policy).
pub fn evaluate_gama_pa(
    model: &crate::gama_pa::GamaPaModel,
    env_id: &str,
    domain: &dail_actor::env::AdroitDomain,
    episodes: usize,
    seed: u64,
) -> Result<EvalResult, LearnerError> {
    let policy = model
        .policy()
        .map_err(|e| LearnerError::Algorithm(format!("gama-pa model: {e}")))?;
    Ok(evaluate_parallel(env_id, domain, episodes, seed, || {
        |obs: &[f32], action: &mut [f32]| policy.act(obs, action)
    })?)
}

/// Seed of the final (and `dail eval`) evaluation: distinct from every training-time stream.
pub fn final_eval_seed(seed: u64) -> u64 {
    mix(seed ^ 0x5EED_E7A1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rollout::Segment;
    use rand::SeedableRng;

    fn setup() -> (Trpo, Batch) {
        setup_rows(64)
    }

    fn setup_rows(rows: usize) -> (Trpo, Batch) {
        let cfg = Config::for_task("cartpole").unwrap();
        let spec = env_spec("CartPole-v1").unwrap();
        let mut rng = StdRng::seed_from_u64(0);
        let policy = policy_for(&cfg, &spec, &mut rng);
        let value = crate::trpo::value_net(&cfg, 4, &mut rng);
        let trpo = Trpo::new(policy, value, cfg.trpo.clone());
        let mut b = Batch::new(4, 1);
        for i in 0..rows {
            let x = 0.01 * i as f32;
            b.obs
                .extend_from_slice(&[x, x.sin(), 0.02, (3.0 * x).cos()]);
            b.next_obs
                .extend_from_slice(&[x, x.sin(), 0.02, (3.0 * x).cos()]);
            b.actions.push(((i * 7 / 3) % 2) as f32);
            b.actor_logp.push(-std::f32::consts::LN_2);
            b.env_rewards.push(1.0);
            b.episode_step.push(i as u32);
            b.terminated.push(false);
            b.truncated.push(false);
        }
        b.segments.push(Segment {
            start: 0,
            len: rows,
        });
        (trpo, b)
    }

    /// The policy step and the value fit run side by side, and every network call splits its
    /// batch over the pool's threads: one TRPO update must come out bit-identical on 1 and 3.
    #[test]
    fn a_trpo_update_does_not_depend_on_the_thread_count() {
        let (trpo, b) = setup_rows(300);
        let rewards: Vec<f32> = (0..300).map(|i| ((i * 13) % 7) as f32 - 3.0).collect();
        let norm = ObsNormalizer::identity(4);
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let mut t = trpo.clone();
            let mut rng = StdRng::seed_from_u64(5);
            let stats = pool.install(|| t.update(&b, &rewards, &norm, &mut rng));
            (
                stats,
                t.policy.params(),
                t.value.params(),
                rand::Rng::gen::<u64>(&mut rng),
            )
        };
        let one = run(1);
        assert!(one.0.kl > 0.0, "the step was taken: {:?}", one.0);
        assert_eq!(one, run(3));
    }

    /// A NaN reward (as a diverged discriminator would give) rolls the whole update back.
    #[test]
    fn non_finite_reward_rolls_the_update_back() {
        let (mut trpo, mut b) = setup();
        b.env_rewards[7] = f32::NAN;
        let before = (
            trpo.policy.params(),
            trpo.value.params(),
            trpo.value_opt.clone(),
        );
        let mut rng = StdRng::seed_from_u64(1);
        let out = guarded_update(
            &mut trpo,
            &mut Algo::Trpo,
            &b,
            &ObsNormalizer::identity(4),
            &mut rng,
        );
        match out {
            Guarded::RolledBack(why) => assert!(why.contains("row 7"), "{why}"),
            Guarded::Applied(..) => panic!("a NaN reward was trained on"),
        }
        assert_eq!(
            before,
            (
                trpo.policy.params(),
                trpo.value.params(),
                trpo.value_opt.clone()
            )
        );
    }

    /// A huge observation that overflows the value fit to Inf is caught after the update.
    #[test]
    fn non_finite_parameters_roll_the_update_back() {
        let (mut trpo, mut b) = setup();
        b.env_rewards.iter_mut().for_each(|r| *r = f32::MAX);
        let before = trpo.policy.params();
        let mut rng = StdRng::seed_from_u64(1);
        let out = guarded_update(
            &mut trpo,
            &mut Algo::Trpo,
            &b,
            &ObsNormalizer::identity(4),
            &mut rng,
        );
        assert!(
            matches!(out, Guarded::RolledBack(_)),
            "overflowing update applied"
        );
        assert_eq!(before, trpo.policy.params());
        // A sane batch still updates.
        let (mut trpo, b) = setup();
        let out = guarded_update(
            &mut trpo,
            &mut Algo::Trpo,
            &b,
            &ObsNormalizer::identity(4),
            &mut rng,
        );
        assert!(matches!(out, Guarded::Applied(..)));
    }
}
