//! The learner: receives fragments, keeps only those of the current policy version, updates
//! the policy when every live actor has delivered its quota, and broadcasts the new weights.
//!
//! Evaluation is the actors' work: the learner asks for the episodes of a policy version
//! (`EvalRequest`, split over the live actors; a dead actor's share is reassigned), collects
//! one outcome per episode and summarises them in episode order, so the numbers do not depend
//! on how many actors ran them. A periodic evaluation runs while the actors collect the next
//! batch; the next update waits for it (its result may stop the run). The final evaluation
//! runs before the actors are told to stop.
//!
//! Like the actor it is a state machine ([`Learner::poll`]) so that the same code runs as its
//! own process ([`Learner::run`]) or interleaved with actors in one thread.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Checkpoints live in `<run dir>/checkpoints`.
pub const CHECKPOINT_DIR: &str = "checkpoints";
use std::time::{Duration, Instant};

use dail_common::config::Config;
use dail_common::env_spec::{env_spec, EnvSpec};
use dail_common::eval_result::{EpisodeOutcome, EvalResult};
use dail_common::normalizer::{ObsNormalizer, RunningMeanStd};
use dail_common::policy::Policy;
use dail_common::seeding::{final_eval_seed, mix, stream};
use dail_common::transport::{LearnerPorts, TransportSpec};
use dail_common::wire::{
    run_tag, ActorState, EvalDomain, EvalEpisode, EvalRequest, EvalShare, FragmentHeader,
    PolicyForm, WeightsHeader, LAYOUT_VERSION, NO_SUCCESS_FLAG,
};
use iceoryx2::prelude::Service;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::algo::{Algo, DemoRows};
use crate::bc;
use crate::error::{LearnerError, RestoreError};
use crate::rollout::Batch;
use crate::run_files::{
    write_json, write_metrics_csv, MetricsLog, SavedPolicy, Summary, POLICY_FILE, SUMMARY_FILE,
};
use crate::trpo::{RunningFit, Trpo, TrpoStats};
use dail_common::checkpoint::{newest_valid, Checkpoint};

/// How long the learner waits for the configured actors to join.
pub const JOIN_TIMEOUT: Duration = Duration::from_secs(60);

/// What the learner knows about one actor.
#[derive(Debug, Clone)]
struct ActorInfo {
    last_seen: Instant,
    done_version: Option<u64>,
    next_seq: Option<u64>,
    env_steps: u64,
    /// Since when its heartbeats say it finished the current version's quota while some of
    /// the fragments it counts have not arrived (in flight, or lost with a bridge), for which
    /// (version, fragments sent).
    missing_since: Option<((u64, u64), Instant)>,
    /// Since when (or since the last republication) its heartbeats say it waits with other
    /// weights (version, epoch) than the current ones.
    behind_since: Option<((u64, u32), Instant)>,
    /// Since when (or since the last request) its heartbeats say it idles under the current
    /// epoch while evaluation episodes handed to it have not come back, for which
    /// (evaluation id, episodes left): the request may have been lost on its way to another
    /// host.
    idle_with_eval_since: Option<((u64, usize), Instant)>,
}

impl ActorInfo {
    fn new(now: Instant) -> Self {
        Self {
            last_seen: now,
            done_version: None,
            next_seq: None,
            env_steps: 0,
            missing_since: None,
            behind_since: None,
            idle_with_eval_since: None,
        }
    }
}

/// How long the condition `key` names has held: since the first call with this key (`None`,
/// the condition not holding, or another key starts it again).
fn held_for<K: PartialEq + Copy>(
    slot: &mut Option<(K, Instant)>,
    key: Option<K>,
    now: Instant,
) -> Duration {
    match (key, *slot) {
        (Some(k), Some((held, since))) if held == k => now.duration_since(since),
        (key, _) => {
            *slot = key.map(|k| (k, now));
            Duration::ZERO
        }
    }
}

/// The shares of an evaluation request for `episodes` of one actor: one per run of
/// consecutive episode numbers.
fn eval_shares(actor: u32, episodes: &[u32]) -> Vec<EvalShare> {
    let mut shares = vec![];
    let mut start = 0;
    for i in 1..=episodes.len() {
        if i == episodes.len() || episodes[i] != episodes[i - 1] + 1 {
            shares.push(EvalShare {
                actor_id: actor,
                first: episodes[start],
                count: (i - start) as u32,
                reserved: 0,
            });
            start = i;
        }
    }
    shares
}

/// The header of a request for episodes of `ev`.
fn eval_request(ev: &PendingEval, run_tag: u64, epoch: u32) -> EvalRequest {
    EvalRequest {
        layout_version: LAYOUT_VERSION,
        policy_form: ev.form as u32,
        run_tag,
        learner_epoch: epoch,
        domain: EvalDomain::Learner as u32,
        eval_id: ev.id,
        policy_version: ev.version,
        seed: ev.seed,
        episodes: ev.outcomes.len() as u32,
        reserved: 0,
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
    /// Actors that joined (first heartbeat), rejoins included.
    actor_joins: u64,
    /// Actors dropped after the heartbeat timeout.
    actors_dropped: u64,
    /// Weights samples published again for actors joining from another host.
    weights_republished: u64,
    /// Quotas closed without their last fragments (lost on the way).
    incomplete_quotas: u64,
    /// Evaluation shares asked for again of an actor that idled without them.
    eval_requests_resent: u64,
    /// Policy versions none of whose fragments arrived (every quota closed without them).
    lost_versions: u64,
}

/// Why the learner asked for an evaluation, and what waits for its result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
enum EvalPurpose {
    /// The periodic evaluation after an update; `record` is that update's metrics record,
    /// written once the evaluation's fields are in.
    Periodic {
        /// The update's `metrics.jsonl` record, without its `charts/eval_*` fields.
        record: serde_json::Value,
    },
    /// The confirmation of a periodic evaluation that met the stop threshold (`run.target_return`, or
    /// `run.benchmark_target_return` in a benchmark): fresh
    /// episodes, so a lucky handful never ends a run.
    Confirm {
        /// As for `Periodic`.
        record: serde_json::Value,
        /// The periodic evaluation being confirmed (its numbers go into the record).
        first: EvalResult,
    },
    /// The final evaluation of the run.
    Final,
}

/// An evaluation the learner asked the actors for, and what came back so far.
struct PendingEval {
    id: u64,
    purpose: EvalPurpose,
    form: PolicyForm,
    version: u64,
    seed: u64,
    outcomes: Vec<Option<EpisodeOutcome>>,
    /// Episodes handed to each actor and not yet reported.
    assigned: BTreeMap<u32, Vec<u32>>,
    /// Episodes no live actor has been asked for (none alive yet, or their actor died).
    unassigned: Vec<u32>,
    started: Instant,
}

impl PendingEval {
    fn done(&self) -> bool {
        self.outcomes.iter().all(Option::is_some)
    }
}

/// What a checkpoint remembers of an evaluation in flight: it is asked for again on resume.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct SavedEval {
    purpose: EvalPurpose,
    episodes: usize,
    seed: u64,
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
    /// The evaluation in flight, if any.
    eval: Option<PendingEval>,
    /// An evaluation to ask for once the current weights are published.
    eval_to_start: Option<SavedEval>,
    next_eval_id: u64,
    /// Training is over; the final evaluation is running or done.
    stopping: bool,
    /// The final evaluation's result and its wall time.
    final_eval: Option<(EvalResult, f64)>,
    /// The highest version whose weights were published in this incarnation.
    published: Option<u64>,
    /// The last weights sample (header and payload), kept on a learner host with a bridge:
    /// iceoryx2's history does not cross hosts, so an actor joining from another host gets it
    /// republished when its first heartbeat arrives.
    last_weights: Option<(WeightsHeader, Vec<f32>)>,
    /// The last update's value fit, running while the actors collect (`[trpo]
    /// overlap_value_fit`); finished before anything reads the value net.
    value_fit: Option<PendingFit>,
    /// Seconds of the last finished value fit and seconds the learner waited for it
    /// (logged with the next update).
    value_fit_times: Option<(f64, f64)>,
    /// Value fits thrown away because they came out non-finite (this incarnation).
    discarded_value_fits: u64,
}

impl<S: Service> Learner<S> {
    /// Builds networks from the config's seed, opens the services and publishes version 0.
    pub fn new(cfg: Config, run_dir: &Path, run_id: &str) -> Result<Self, LearnerError> {
        let spec = env_spec(cfg.env_id()).map_err(dail_common::CommonError::from)?;
        let expert_spec = env_spec(cfg.expert_env_id()).map_err(dail_common::CommonError::from)?;
        let tspec = TransportSpec::for_run(&cfg, run_id)?;
        let mut init = stream(cfg.seed, u64::MAX - 1, 0, 0);
        let policy = Policy::for_run(&cfg, &spec, &mut init);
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
            Algo::DailGan { expert, .. }
            | Algo::Gail { expert, .. }
            | Algo::DailGanTp { expert, .. }
            | Algo::Gwil { expert, .. }
                if cfg.bc.warm_start =>
            {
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
            eval: None,
            eval_to_start: None,
            next_eval_id: 1,
            stopping: false,
            final_eval: None,
            published: None,
            last_weights: None,
            value_fit: None,
            value_fit_times: None,
            discarded_value_fits: 0,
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
        // Nothing to collect once training is over, or for an offline algorithm.
        if self.stopping || self.algo.is_offline() {
            return 0;
        }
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
            policy_form: PolicyForm::Policy as u32,
            obs_clip: self.norm.clip,
            reserved: 0,
        };
        let params = self.trpo.policy.params();
        let norm = &self.norm;
        let keep = self.keeps_last_weights();
        let mut kept = None;
        self.ports.publish_weights(header, n + 2 * od, |p| {
            p[..n].copy_from_slice(&params);
            norm.write_to(&mut p[n..]);
            if keep {
                kept = Some(p.to_vec());
            }
        })?;
        self.last_weights = kept.map(|p| (header, p));
        self.published = Some(self.version);
        Ok(())
    }

    /// Whether this learner serves actors on other hosts (`transport.listen`).
    fn keeps_last_weights(&self) -> bool {
        !self.cfg.transport.listen.is_empty()
    }

    /// Publishes the last weights sample again (for actors that joined from another host,
    /// where the history sample does not reach). The actors that have it ignore it: its
    /// version is not newer.
    fn republish_last_weights(&mut self) -> Result<(), LearnerError> {
        if let Some((header, payload)) = &self.last_weights {
            self.ports
                .publish_weights(*header, payload.len(), |p| p.copy_from_slice(payload))?;
            self.counters.weights_republished += 1;
        }
        Ok(())
    }

    /// Publishes GAMA-PA's adapted policy under the next version number (evaluation only: no
    /// quota).
    fn publish_adapted(&mut self, flat: &[f32]) -> Result<(), LearnerError> {
        self.version += 1;
        let header = WeightsHeader {
            layout_version: LAYOUT_VERSION,
            shutdown: 0,
            run_tag: self.run_tag,
            policy_version: self.version,
            n_params: flat.len() as u32,
            obs_dim: self.spec.obs_dim as u32,
            steps_per_env: 0,
            live_actors: self.live_actors() as u32,
            learner_epoch: self.epoch,
            policy_form: PolicyForm::Adapted as u32,
            obs_clip: self.norm.clip,
            reserved: 0,
        };
        self.ports
            .publish_weights(header, flat.len(), |p| p.copy_from_slice(flat))?;
        if self.keeps_last_weights() {
            self.last_weights = Some((header, flat.to_vec()));
        }
        self.published = Some(self.version);
        Ok(())
    }

    /// Asks the actors for `episodes` evaluation episodes of the current weights (or of
    /// `form`'s policy) with seed base `seed`.
    fn start_eval(
        &mut self,
        purpose: EvalPurpose,
        form: PolicyForm,
        episodes: usize,
        seed: u64,
    ) -> Result<(), LearnerError> {
        let id = self.next_eval_id;
        self.next_eval_id += 1;
        self.eval = Some(PendingEval {
            id,
            purpose,
            form,
            version: self.version,
            seed,
            outcomes: vec![None; episodes],
            assigned: BTreeMap::new(),
            unassigned: (0..episodes as u32).collect(),
            started: Instant::now(),
        });
        self.assign_eval_episodes()
    }

    /// Splits the evaluation's unassigned episodes over the live actors (contiguous runs, in
    /// actor-id order) and sends them the request.
    fn assign_eval_episodes(&mut self) -> Result<(), LearnerError> {
        let Some(ev) = self.eval.as_mut() else {
            return Ok(());
        };
        if ev.unassigned.is_empty() || self.actors.is_empty() {
            return Ok(());
        }
        let ids: Vec<u32> = self.actors.keys().copied().collect();
        let todo = std::mem::take(&mut ev.unassigned);
        let per = todo.len().div_ceil(ids.len());
        let mut shares = vec![];
        for (chunk, &actor) in todo.chunks(per).zip(&ids) {
            ev.assigned
                .entry(actor)
                .or_default()
                .extend_from_slice(chunk);
            shares.extend(eval_shares(actor, chunk));
        }
        let header = eval_request(ev, self.run_tag, self.epoch);
        self.ports.request_eval(header, &shares)?;
        Ok(())
    }

    /// A fresh quota for every actor under the next version number, the parameters unchanged
    /// and the batch discarded (after a rolled-back update, or a version none of whose
    /// fragments came). The caller publishes.
    fn next_version_unchanged(&mut self) {
        self.version += 1;
        self.batch.clear();
        for a in self.actors.values_mut() {
            a.done_version = None;
        }
    }

    /// Asks `actor` again for the episodes of the pending evaluation it has not reported.
    fn request_eval_again(&mut self, actor: u32) -> Result<(), LearnerError> {
        let Some(ev) = self.eval.as_ref() else {
            return Ok(());
        };
        let Some(left) = ev.assigned.get(&actor).filter(|l| !l.is_empty()) else {
            return Ok(());
        };
        tracing::warn!(
            actor,
            episodes = left.len(),
            "an idle actor has not reported its evaluation episodes: asked again"
        );
        let shares = eval_shares(actor, left);
        let header = eval_request(ev, self.run_tag, self.epoch);
        self.ports.request_eval(header, &shares)?;
        self.counters.eval_requests_resent += 1;
        Ok(())
    }

    /// An actor is gone: its unreported evaluation episodes go back to be reassigned.
    fn release_eval_episodes(&mut self, actor: u32) {
        if let Some(ev) = self.eval.as_mut() {
            if let Some(left) = ev.assigned.remove(&actor) {
                if !left.is_empty() {
                    tracing::info!(
                        actor,
                        episodes = left.len(),
                        "reassigning the evaluation episodes of a departed actor"
                    );
                }
                ev.unassigned.extend(left);
                ev.unassigned.sort_unstable();
            }
        }
    }

    /// Takes one reported episode into the pending evaluation.
    fn take_eval_episode(&mut self, r: &EvalEpisode) {
        let Some(ev) = self.eval.as_mut() else {
            return;
        };
        let ok = r.layout_version == LAYOUT_VERSION
            && r.run_tag == self.run_tag
            && r.learner_epoch == self.epoch
            && r.eval_id == ev.id;
        let Some(slot) = ev.outcomes.get_mut(r.episode as usize).filter(|_| ok) else {
            return;
        };
        if slot.is_none() {
            *slot = Some(EpisodeOutcome {
                episode_return: r.episode_return,
                length: r.length as usize,
                success: (r.success != NO_SUCCESS_FLAG).then_some(r.success == 1),
            });
        }
        for left in ev.assigned.values_mut() {
            left.retain(|&e| e != r.episode);
        }
        ev.unassigned.retain(|&e| e != r.episode);
    }

    /// Acts on a finished evaluation: completes the update's record (and the stop rule), or
    /// keeps the final result.
    fn eval_done(&mut self, ev: PendingEval) -> Result<(), LearnerError> {
        let outcomes: Vec<EpisodeOutcome> = ev.outcomes.into_iter().flatten().collect();
        let r = EvalResult::from_outcomes(&outcomes);
        let secs = ev.started.elapsed().as_secs_f64();
        tracing::debug!(
            episodes = r.episodes,
            mean = r.mean,
            "evaluation {} done in {secs:.2} s",
            ev.id
        );
        let target = self.cfg.stop_target();
        let (record, first) = match ev.purpose {
            EvalPurpose::Final => {
                self.final_eval = Some((r, secs));
                return Ok(());
            }
            EvalPurpose::Periodic { record } => {
                let met = target.is_some_and(|t| r.mean >= t);
                if met && self.cfg.run.final_eval_episodes > r.episodes {
                    // Confirmed on fresh episodes before training stops.
                    let episodes = self.cfg.run.final_eval_episodes;
                    let seed = mix(!self.counters.updates);
                    let purpose = EvalPurpose::Confirm { record, first: r };
                    return self.start_eval(purpose, PolicyForm::Policy, episodes, seed);
                }
                if met {
                    self.mark_reached();
                }
                (record, r)
            }
            EvalPurpose::Confirm { record, first } => {
                if target.is_some_and(|t| r.mean >= t) {
                    self.mark_reached();
                }
                (record, first)
            }
        };
        self.last_eval = Some(first.mean);
        let mut rec = record;
        rec["charts/eval_return"] = json!(first.mean);
        rec["charts/eval_return_std"] = json!(first.std);
        if let Some(sr) = first.success_rate {
            rec["charts/eval_success_rate"] = json!(sr);
        }
        rec["perf/eval_s"] = json!(secs);
        self.metrics.write(&rec)?;
        if self.should_stop() {
            self.begin_final()?;
        }
        Ok(())
    }

    fn mark_reached(&mut self) {
        if self.reached.is_none() {
            self.reached = Some((
                self.counters.env_steps_trained,
                self.start.elapsed().as_secs_f64() + self.wall_offset,
            ));
        }
    }

    /// Training is over: asks for the final evaluation of what the run learned (GAMA-PA's
    /// alignment runs first: its adapted policy is what gets evaluated).
    fn begin_final(&mut self) -> Result<(), LearnerError> {
        self.stopping = true;
        let episodes = self.cfg.run.final_eval_episodes;
        let seed = final_eval_seed(self.cfg.seed);
        let form = match &mut self.algo {
            Algo::Random => PolicyForm::Random,
            Algo::GamaPa(g) => {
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
                let flat = model.adapted.to_flat();
                // The actors waited while the alignment ran: their silence was not death.
                let now = Instant::now();
                self.actors.values_mut().for_each(|a| a.last_seen = now);
                self.publish_adapted(&flat)?;
                PolicyForm::Adapted
            }
            _ => {
                if self.published != Some(self.version) {
                    self.publish(false)?;
                }
                PolicyForm::Policy
            }
        };
        self.start_eval(EvalPurpose::Final, form, episodes, seed)
    }

    /// Receives what arrived, and updates when the batch is complete.
    pub fn poll(&mut self) -> Result<LearnerPoll, LearnerError> {
        let now = Instant::now();
        self.ports.refresh_connections();
        // Heartbeats: liveness.
        let tag = self.run_tag;
        let mut leaving = vec![];
        let mut joined_now = 0u64;
        let (version, epoch) = (self.version, self.epoch);
        // Half the heartbeat timeout: far above what a sample takes through two bridges on a
        // busy machine (BENCHMARKS.md), far below the time a run would otherwise stall.
        let grace = Duration::from_millis(self.cfg.transport.heartbeat_timeout_ms / 2);
        let mut gave_up = vec![];
        let mut behind_now = false;
        let mut ask_again = vec![];
        let actors = &mut self.actors;
        let eval = &self.eval;
        self.ports.drain_heartbeats(|hb| {
            if hb.run_tag != tag || hb.layout_version != LAYOUT_VERSION {
                return;
            }
            if ActorState::from_u32(hb.state) == Some(ActorState::Leaving) {
                leaving.push(hb.actor_id);
                return;
            }
            let a = actors.entry(hb.actor_id).or_insert_with(|| {
                joined_now += 1;
                ActorInfo::new(now)
            });
            a.last_seen = now;
            a.env_steps = a.env_steps.max(hb.env_steps);
            // Done with this version by its own account, yet fragments it sent are missing:
            // in flight for a moment, or lost for good when a bridge died with them. After
            // half the heartbeat timeout they count as lost and the update goes on without them
            // (its batch smaller, still on-policy), instead of waiting forever.
            let waiting = ActorState::from_u32(hb.state) == Some(ActorState::Waiting)
                && hb.policy_version == version
                && hb.learner_epoch == epoch
                && a.done_version != Some(version);
            let received = a.next_seq.unwrap_or(0);
            // The same shortfall (this version, this count) for the whole grace period.
            let short =
                (waiting && hb.fragments_sent > received).then_some((version, hb.fragments_sent));
            if held_for(&mut a.missing_since, short, now) >= grace {
                gave_up.push((hb.actor_id, received, hb.fragments_sent));
                a.next_seq = Some(hb.fragments_sent);
                a.done_version = Some(version);
                a.missing_since = None;
            }
            // Waiting with other weights than the current ones: the current weights were lost
            // on the way (a bridge died with them). After half the heartbeat timeout they go
            // out again (to everybody; the others ignore a version they have).
            let behind = matches!(
                ActorState::from_u32(hb.state),
                Some(ActorState::Waiting | ActorState::Starting)
            ) && (hb.policy_version != version || hb.learner_epoch != epoch);
            // Behind the same current version for the whole grace period.
            let key = behind.then_some((version, epoch));
            if held_for(&mut a.behind_since, key, now) >= grace {
                behind_now = true;
                a.behind_since = Some(((version, epoch), now));
            }
            // Idle under this epoch while episodes of the pending evaluation handed to it have
            // not come back: the request never reached it (published before the bridge of
            // another host had connected to this learner, e.g. right after a restart). After
            // half the heartbeat timeout it is asked again for what it still owes; an episode
            // that comes back twice counts once.
            let idle = ActorState::from_u32(hb.state) == Some(ActorState::Waiting)
                && hb.learner_epoch == epoch;
            let owed = eval.as_ref().and_then(|ev| {
                let left = ev.assigned.get(&hb.actor_id).map_or(0, Vec::len);
                (idle && left > 0).then_some((ev.id, left))
            });
            if held_for(&mut a.idle_with_eval_since, owed, now) >= grace {
                ask_again.push(hb.actor_id);
                a.idle_with_eval_since = owed.map(|key| (key, now));
            }
        })?;
        for id in ask_again {
            self.request_eval_again(id)?;
        }
        for (id, received, sent) in gave_up {
            let n = sent - received;
            tracing::warn!(
                actor = id,
                "{n} fragment(s) of version {version} never arrived (it sent {sent}, {received} \
                 came): counted as lost"
            );
            self.counters.lost_fragments += n;
            self.counters.incomplete_quotas += 1;
        }
        if behind_now && self.keeps_last_weights() && self.published == Some(self.version) {
            tracing::warn!(
                "an actor still waits for weights version {}: published again",
                self.version
            );
            self.republish_last_weights()?;
        }
        self.counters.actor_joins += joined_now;
        if joined_now > 0 {
            // Across hosts the history sample does not reach: the weights go out again. On
            // this host it does, once the publisher connects the newcomer; wake it to take it.
            if self.last_weights.is_some() {
                self.republish_last_weights()?;
            } else {
                self.ports.offer_history()?;
            }
        }
        for id in leaving {
            if self.actors.remove(&id).is_some() {
                tracing::info!(actor = id, "actor left");
                self.release_eval_episodes(id);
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
            self.counters.actors_dropped += 1;
            self.release_eval_episodes(id);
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
            let a = actors.entry(h.actor_id).or_insert_with(|| {
                // (Re)joined with a fragment first: counted as by a heartbeat.
                counters.actor_joins += 1;
                ActorInfo::new(now)
            });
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
        // Evaluation results; a finished evaluation may complete an update or end the run.
        let mut results = vec![];
        self.ports.drain_eval_results(|r| results.push(*r))?;
        progressed |= !results.is_empty();
        for r in &results {
            self.take_eval_episode(r);
        }
        self.assign_eval_episodes()?;
        if self.eval.as_ref().is_some_and(PendingEval::done) {
            let ev = self.eval.take().expect("checked above");
            self.eval_done(ev)?;
            progressed = true;
        }
        if self.algo.is_offline() && !self.stopping {
            self.begin_final()?;
        }
        if self.final_eval.is_some() {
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

        let all_done = !self.actors.is_empty()
            && self
                .actors
                .values()
                .all(|a| a.done_version == Some(self.version));
        if !self.stopping && self.eval.is_none() && all_done && self.batch.is_empty() {
            // Every quota of this version was closed and none of its fragments came (lost on
            // the way, e.g. sent before a bridge had connected to a restarted learner): nothing
            // to train on, and every actor waits for new weights. They get a fresh quota under
            // the next version number with the unchanged parameters, as after a rolled-back
            // update.
            tracing::warn!(
                "no fragment of version {} arrived: the same weights go out as version {}",
                self.version,
                self.version + 1
            );
            self.counters.lost_versions += 1;
            self.next_version_unchanged();
            self.publish(false)?;
            return Ok(LearnerPoll::Progress);
        }
        let complete = !self.stopping && self.eval.is_none() && !self.batch.is_empty() && all_done;
        if !complete {
            return Ok(if progressed {
                LearnerPoll::Progress
            } else {
                LearnerPoll::Waiting
            });
        }
        self.update()?;
        if let Some(SavedEval {
            purpose,
            episodes,
            seed,
        }) = self.eval_to_start.take()
        {
            // The next batch is collected while the actors evaluate these weights.
            self.publish(false)?;
            self.start_eval(purpose, PolicyForm::Policy, episodes, seed)?;
        } else if self.should_stop() {
            self.begin_final()?;
        } else {
            self.publish(false)?;
        }
        Ok(LearnerPoll::Progress)
    }

    fn should_stop(&self) -> bool {
        self.reached.is_some() || self.counters.env_steps_trained >= self.cfg.run.total_env_steps
    }

    fn update(&mut self) -> Result<(), LearnerError> {
        let n = self.batch.len();
        if matches!(self.algo, Algo::GamaPa(_)) {
            return self.explore_for_gama_pa(n);
        }
        // The advantages need the last update's value fit.
        self.finish_value_fit()?;
        let t0 = Instant::now();
        // The update's random stream is a function of (seed, update index), so a resumed run
        // draws what the uninterrupted one would have.
        self.rng = stream(self.cfg.seed, u64::MAX - 1, 1, self.counters.updates + 1);
        let (stats, algo_metrics, fit) = match guarded_update(
            &mut self.trpo,
            &mut self.algo,
            &self.batch,
            &self.norm,
            &mut self.rng,
            self.cfg.trpo.overlap_value_fit,
        )? {
            Guarded::Applied(stats, m, fit) => (stats, m, fit),
            Guarded::RolledBack(why) => {
                // The batch is discarded; actors get a fresh quota under a new version number
                // with the unchanged parameters.
                self.counters.skipped_updates += 1;
                tracing::warn!(
                    update = self.counters.updates + 1,
                    "update skipped and rolled back: {why}"
                );
                self.next_version_unchanged();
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
        let eval_due = self.cfg.run.eval_every_steps > 0
            && self.counters.env_steps_trained >= self.next_eval_at;
        if eval_due {
            while self.next_eval_at <= self.counters.env_steps_trained {
                self.next_eval_at += self.cfg.run.eval_every_steps;
            }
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
            "transport/incomplete_quotas": self.counters.incomplete_quotas,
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
        if let Some((fit_s, wait_s)) = self.value_fit_times.take() {
            // The previous update's fit, which ran while this batch was collected.
            rec["perf/value_fit_s"] = json!(fit_s);
            rec["perf/value_fit_wait_s"] = json!(wait_s);
            rec["debug/discarded_value_fits"] = json!(self.discarded_value_fits);
        }
        // The user-facing progress (bar or periodic lines) is drawn by `dail train` from
        // metrics.jsonl; this per-update line is for `RUST_LOG=debug`.
        tracing::debug!(
            "update {:>4} | steps {:>8} | return {:>8} | kl {:.4} | {:>7.0} steps/s",
            self.counters.updates,
            self.counters.env_steps_trained,
            ep_mean.map_or("-".into(), |m| format!("{m:.1}")),
            stats.kl,
            sps
        );
        if eval_due {
            // The record is written when the actors' evaluation of the new weights is in.
            self.eval_to_start = Some(SavedEval {
                purpose: EvalPurpose::Periodic { record: rec },
                episodes: self.cfg.run.eval_episodes,
                seed: mix(self.counters.updates),
            });
        } else {
            self.metrics.write(&rec)?;
        }
        self.batch.clear();
        for a in self.actors.values_mut() {
            a.done_version = None;
        }
        let every = self.cfg.run.checkpoint_every_updates;
        let checkpoint_due = every > 0 && self.counters.updates.is_multiple_of(every);
        if let Some(thread) = fit {
            // The actors get the new policy now; V is fitted while they collect. The
            // checkpoint of this update is taken now and completed with the fitted V.
            let checkpoint = checkpoint_due.then(|| self.checkpoint());
            self.value_fit = Some(PendingFit { thread, checkpoint });
        } else if checkpoint_due {
            self.write_checkpoint()?;
        }
        Ok(())
    }

    /// Waits for the value fit in flight, if any, and takes its networks (keeping the ones
    /// before it, with a warning, if it came out non-finite); writes the checkpoint that waited
    /// for it. The learner calls it itself before anything reads the value net; a driver that
    /// needs the checkpoint of the update just done on disk now (serial mode) calls it too.
    pub fn finish_value_fit(&mut self) -> Result<(), LearnerError> {
        let Some(PendingFit { thread, checkpoint }) = self.value_fit.take() else {
            return Ok(());
        };
        let t = Instant::now();
        let (value, opt, fit_s) = thread.join().ok_or(LearnerError::ValueFitPanicked)?;
        self.value_fit_times = Some((fit_s, t.elapsed().as_secs_f64()));
        if value.params().iter().all(|x| x.is_finite()) {
            self.trpo.value = value;
            self.trpo.value_opt = opt;
        } else {
            self.discarded_value_fits += 1;
            tracing::warn!(
                update = self.counters.updates,
                "the value fit came out non-finite; the value net stays as before it"
            );
        }
        if let Some(mut ck) = checkpoint {
            self.fill_value_nets(&mut ck);
            self.write_checkpoint_file(&ck)?;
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
    ///
    /// While a value fit runs (`[trpo] overlap_value_fit`) the value net in it is the one
    /// before the fit; [`Learner::write_checkpoint`] waits for the fit first.
    pub fn checkpoint(&self) -> Checkpoint {
        use dail_common::torch_names::{NamedNets, PolicyMeta};
        // Networks named per layer as torch.nn.Sequential names them (torch_names docs); the
        // Adam moments stay flat, under `adam.`.
        let mut named = NamedNets::default();
        named.policy(&self.trpo.policy);
        self.value_nets(&mut named);
        let mut algo_meta = serde_json::Value::Null;
        if let Algo::DailGan { gan, .. } | Algo::Gail { gan, .. } = &self.algo {
            let st = gan.state();
            let nets = gan.networks();
            for ((name, net), (p, adam)) in nets.into_iter().zip([
                (&st.feature, &st.adam_feature),
                (&st.generator, &st.adam_generator),
                (&st.discriminator, &st.adam_discriminator),
            ]) {
                named.mlp(&format!("gan.{name}"), net, p);
                named.flat(&format!("adam.gan.{name}.m"), adam.m.clone());
                named.flat(&format!("adam.gan.{name}.v"), adam.v.clone());
            }
            algo_meta = json!({
                "adam_t": [st.adam_feature.t, st.adam_generator.t, st.adam_discriminator.t],
                "obs_stats": st.obs_stats,
            });
        }
        if let Algo::DailGanTp { tp, .. } = &self.algo {
            let st = tp.state();
            for ((name, net), (p, adam)) in tp.networks().into_iter().zip([
                (&st.feature, &st.adam_feature),
                (&st.behaviour, &st.adam_behaviour),
                (&st.domain, &st.adam_domain),
            ]) {
                named.mlp(&format!("tp.{name}"), net, p);
                named.flat(&format!("adam.tp.{name}.m"), adam.m.clone());
                named.flat(&format!("adam.tp.{name}.v"), adam.v.clone());
            }
            algo_meta = json!({
                "adam_t": [st.adam_feature.t, st.adam_behaviour.t, st.adam_domain.t],
                "obs_stats": st.obs_stats,
            });
        }
        if let Algo::Gwil { gwil, .. } = &self.algo {
            algo_meta = json!({ "gwil": gwil.state() });
        }
        let bounds = match &self.spec.action_space {
            dail_common::env_spec::ActionSpace::Box { low, high } => Some((&low[..], &high[..])),
            dail_common::env_spec::ActionSpace::Discrete(_) => None,
        };
        let policy_meta = PolicyMeta::new(
            &self.trpo.policy,
            &self.norm,
            self.cfg.policy.normalize_obs,
            self.cfg.policy.obs_clip,
            bounds,
        );
        let c = self.counters;
        Checkpoint {
            task: self.cfg.task.clone(),
            algo: self.cfg.algo.clone(),
            update: c.updates,
            policy_version: self.version,
            env_steps: c.env_steps,
            tensors: named.tensors,
            meta: json!({
                "nets": named.nets,
                "policy": policy_meta,
                "config": self.cfg.to_toml(),
                "counters": {
                    "env_steps": c.env_steps, "env_steps_trained": c.env_steps_trained,
                    "updates": c.updates, "stale_fragments": c.stale_fragments,
                    "rejected_fragments": c.rejected_fragments, "lost_fragments": c.lost_fragments,
                    "surplus_fragments": c.surplus_fragments, "skipped_updates": c.skipped_updates,
                    "actor_joins": c.actor_joins, "actors_dropped": c.actors_dropped,
                    "weights_republished": c.weights_republished,
                    "incomplete_quotas": c.incomplete_quotas,
                    "eval_requests_resent": c.eval_requests_resent,
                    "lost_versions": c.lost_versions,
                },
                "value_adam_t": self.trpo.value_opt.t,
                "normalizer": self.rms,
                "next_eval_at": self.next_eval_at,
                "reached": self.reached,
                "wall_seconds": self.start.elapsed().as_secs_f64() + self.wall_offset,
                "pending_eval": self.saved_eval(),
                "algo_state": algo_meta,
            }),
        }
    }

    /// The value net and its Adam moments, as [`Learner::checkpoint`] names them.
    fn value_nets(&self, named: &mut dail_common::torch_names::NamedNets) {
        use dail_common::torch_names::VALUE;
        named.mlp(VALUE, &self.trpo.value, &self.trpo.value.params());
        named.flat("adam.value.m", self.trpo.value_opt.m.clone());
        named.flat("adam.value.v", self.trpo.value_opt.v.clone());
    }

    /// Puts the current value net and its optimiser into a checkpoint taken before the fit.
    fn fill_value_nets(&self, ck: &mut Checkpoint) {
        let mut named = dail_common::torch_names::NamedNets::default();
        self.value_nets(&mut named);
        for t in named.tensors {
            let slot = ck
                .tensors
                .iter_mut()
                .find(|c| c.name == t.name)
                .expect("a learner checkpoint holds the value net");
            *slot = t;
        }
        ck.meta["value_adam_t"] = json!(self.trpo.value_opt.t);
    }

    /// The evaluation a checkpoint taken now must ask for again on resume: the one about to
    /// start, or the periodic one in flight.
    fn saved_eval(&self) -> Option<SavedEval> {
        if let Some(e) = &self.eval_to_start {
            return Some(e.clone());
        }
        let ev = self.eval.as_ref()?;
        (!matches!(ev.purpose, EvalPurpose::Final)).then(|| SavedEval {
            purpose: ev.purpose.clone(),
            episodes: ev.outcomes.len(),
            seed: ev.seed,
        })
    }

    /// Writes a checkpoint now (atomically; keeps the newest `run.keep_checkpoints`), after
    /// the value fit in flight, if any.
    pub fn write_checkpoint(&mut self) -> Result<PathBuf, LearnerError> {
        self.finish_value_fit()?;
        let ck = self.checkpoint();
        self.write_checkpoint_file(&ck)
    }

    fn write_checkpoint_file(&self, ck: &Checkpoint) -> Result<PathBuf, LearnerError> {
        let dir = self.run_dir.join(CHECKPOINT_DIR);
        let path = ck.write(&dir, self.cfg.run.keep_checkpoints)?;
        tracing::debug!(path = %path.display(), "checkpoint written");
        write_metrics_csv(&self.run_dir)?;
        Ok(path)
    }

    /// Continues from the newest valid checkpoint of the run directory (skipping damaged newer
    /// files, each reported). Returns the update it resumed at.
    pub fn resume_from_newest(&mut self) -> Result<u64, LearnerError> {
        let dir = self.run_dir.join(CHECKPOINT_DIR);
        let found = newest_valid(&dir, Some((self.cfg.task.as_str(), self.cfg.algo.as_str())))?;
        let Some((ckpt, path, skipped)) = found else {
            return Err(LearnerError::NoCheckpoint {
                dir: dir.display().to_string(),
            });
        };
        for e in skipped {
            tracing::warn!(
                "skipped a damaged checkpoint: {}",
                dail_common::error::error_chain(&e)
            );
        }
        self.restore(&ckpt)
            .map_err(|source| LearnerError::Restore {
                path: path.display().to_string(),
                source,
            })?;
        tracing::info!(
            update = ckpt.update,
            policy_version = ckpt.policy_version,
            "resumed from {}",
            path.display()
        );
        // Actors of this incarnation start at the restored version, and evaluate it first if
        // the checkpoint was taken with its evaluation pending.
        self.publish(false)?;
        if let Some(SavedEval {
            purpose,
            episodes,
            seed,
        }) = self.eval_to_start.take()
        {
            self.start_eval(purpose, PolicyForm::Policy, episodes, seed)?;
        }
        Ok(ckpt.update)
    }

    fn restore(&mut self, c: &Checkpoint) -> Result<(), RestoreError> {
        use dail_common::torch_names::{check_layout, mlp_params, policy_params, VALUE};
        let layout = |what: &str| {
            let what = what.to_string();
            move |source| RestoreError::Layout { what, source }
        };
        let net = |what: &str| {
            let what = what.to_string();
            move |source| RestoreError::Net { what, source }
        };
        let json = |what: &str| {
            let what = what.to_string();
            move |source| RestoreError::Json { what, source }
        };
        check_layout(c).map_err(layout("layout"))?;
        let t = |name: &str| -> Result<&[f32], RestoreError> {
            c.tensor(name)
                .map(|t| t.data.as_slice())
                .ok_or_else(|| RestoreError::MissingTensor(name.to_string()))
        };
        let m = &c.meta;
        let get_u64 = |v: &serde_json::Value, k: &str| -> Result<u64, RestoreError> {
            v[k].as_u64()
                .ok_or_else(|| RestoreError::MissingMeta(k.to_string()))
        };
        let mut policy = self.trpo.policy.clone();
        let p = policy_params(c, &policy).map_err(layout("policy"))?;
        policy.set_params(&p).map_err(net("policy"))?;
        let mut value = self.trpo.value.clone();
        let p = mlp_params(c, VALUE, value.sizes()).map_err(layout("value"))?;
        value.set_params(&p).map_err(net("value"))?;
        let (vm, vv) = (t("adam.value.m")?, t("adam.value.v")?);
        if vm.len() != value.num_params() || vv.len() != value.num_params() {
            return Err(RestoreError::Shape("value Adam state"));
        }
        let rms: RunningMeanStd =
            serde_json::from_value(m["normalizer"].clone()).map_err(json("normalizer"))?;
        if rms.mean.len() != self.spec.obs_dim {
            return Err(RestoreError::Shape("normalizer"));
        }
        if let Algo::Gwil { gwil, .. } = &mut self.algo {
            let st = serde_json::from_value(m["algo_state"]["gwil"].clone())
                .map_err(json("algo_state.gwil"))?;
            gwil.load_state(st);
        }
        if let Algo::DailGan { gan, .. } | Algo::Gail { gan, .. } = &mut self.algo {
            let a = &m["algo_state"];
            let ts: Vec<u64> =
                serde_json::from_value(a["adam_t"].clone()).map_err(json("algo_state.adam_t"))?;
            let mut st = gan.state();
            let obs_stats = serde_json::from_value(a["obs_stats"].clone())
                .map_err(json("algo_state.obs_stats"))?;
            st.obs_stats = obs_stats;
            let sizes = gan.networks().map(|(_, net)| net.sizes().to_vec());
            for (i, ((name, p, adam), sizes)) in [
                ("feature", &mut st.feature, &mut st.adam_feature),
                ("generator", &mut st.generator, &mut st.adam_generator),
                (
                    "discriminator",
                    &mut st.discriminator,
                    &mut st.adam_discriminator,
                ),
            ]
            .into_iter()
            .zip(sizes)
            .enumerate()
            {
                *p = mlp_params(c, &format!("gan.{name}"), &sizes)
                    .map_err(layout(&format!("gan.{name}")))?;
                adam.m = t(&format!("adam.gan.{name}.m"))?.to_vec();
                adam.v = t(&format!("adam.gan.{name}.v"))?.to_vec();
                adam.t = *ts.get(i).ok_or(RestoreError::Shape("algo_state.adam_t"))?;
            }
            gan.load_state(st).map_err(RestoreError::Gan)?;
        }
        if let Algo::DailGanTp { tp, .. } = &mut self.algo {
            let a = &m["algo_state"];
            let ts: Vec<u64> =
                serde_json::from_value(a["adam_t"].clone()).map_err(json("algo_state.adam_t"))?;
            let mut st = tp.state();
            st.obs_stats = serde_json::from_value(a["obs_stats"].clone())
                .map_err(json("algo_state.obs_stats"))?;
            let sizes = tp.networks().map(|(_, net)| net.sizes().to_vec());
            for (i, ((name, p, adam), sizes)) in [
                ("feature", &mut st.feature, &mut st.adam_feature),
                ("behaviour", &mut st.behaviour, &mut st.adam_behaviour),
                ("domain", &mut st.domain, &mut st.adam_domain),
            ]
            .into_iter()
            .zip(sizes)
            .enumerate()
            {
                *p = mlp_params(c, &format!("tp.{name}"), &sizes)
                    .map_err(layout(&format!("tp.{name}")))?;
                adam.m = t(&format!("adam.tp.{name}.m"))?.to_vec();
                adam.v = t(&format!("adam.tp.{name}.v"))?.to_vec();
                adam.t = *ts.get(i).ok_or(RestoreError::Shape("algo_state.adam_t"))?;
            }
            tp.load_state(st).map_err(RestoreError::Tp)?;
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
            actor_joins: cm["actor_joins"].as_u64().unwrap_or(0),
            actors_dropped: cm["actors_dropped"].as_u64().unwrap_or(0),
            weights_republished: cm["weights_republished"].as_u64().unwrap_or(0),
            incomplete_quotas: cm["incomplete_quotas"].as_u64().unwrap_or(0),
            eval_requests_resent: cm["eval_requests_resent"].as_u64().unwrap_or(0),
            lost_versions: cm["lost_versions"].as_u64().unwrap_or(0),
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
        self.reached = serde_json::from_value(m["reached"].clone()).map_err(json("reached"))?;
        self.wall_offset = m["wall_seconds"].as_f64().unwrap_or(0.0);
        self.eval_to_start =
            serde_json::from_value(m["pending_eval"].clone()).map_err(json("pending_eval"))?;
        self.batch.clear();
        self.steps_at_last_update = self.counters.env_steps;
        Ok(())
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

    /// Tells actors to stop and writes the final policy, the summary (with the final
    /// evaluation the actors ran) and, for GAMA-PA, its model. Call after
    /// [`LearnerPoll::Finished`]; a run stopped early (SIGINT) has no final evaluation and
    /// finishes with an error saying so.
    pub fn finish(mut self) -> Result<Summary, LearnerError> {
        self.publish(true)?;
        if !self.algo.is_offline() {
            // The final checkpoint holds the same update as one waiting for the fit: one file.
            if let Some(f) = &mut self.value_fit {
                f.checkpoint = None;
            }
            self.write_checkpoint()?;
        }
        if let Algo::GamaPa(g) = &self.algo {
            if let Some(model) = g.model() {
                write_json(&self.run_dir.join(crate::gama_pa::MODEL_FILE), model)?;
            }
        }
        // Training time: GAMA-PA's alignment included, the final evaluation not.
        let wall_seconds = self.start.elapsed().as_secs_f64() + self.wall_offset
            - self.final_eval.as_ref().map_or(0.0, |(_, s)| *s);
        write_metrics_csv(&self.run_dir)?;
        let saved = SavedPolicy::capture(&self.trpo.policy, &self.norm, self.version);
        write_json(&self.run_dir.join(POLICY_FILE), &saved)?;
        let Some((eval, eval_seconds)) = self.final_eval.take() else {
            return Err(LearnerError::NoFinalEvaluation);
        };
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
            benchmark_target_return: self.cfg.run.benchmark_target_return,
            env_steps_to_target: self.reached.map(|r| r.0),
            wall_seconds_to_target: self.reached.map(|r| r.1),
            stale_fragments: self.counters.stale_fragments,
            rejected_fragments: self.counters.rejected_fragments,
            lost_fragments: self.counters.lost_fragments,
            actor_joins: Some(self.counters.actor_joins),
            actors_dropped: Some(self.counters.actors_dropped),
            weights_republished: Some(self.counters.weights_republished),
            incomplete_quotas: Some(self.counters.incomplete_quotas),
            eval_requests_resent: Some(self.counters.eval_requests_resent),
            lost_versions: Some(self.counters.lost_versions),
            learner_peak_rss_mib: Some(crate::run_files::peak_rss_mib()),
            final_eval_seconds: Some(eval_seconds),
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
    /// The update was applied; its TRPO statistics, the algorithm's metrics, and the value fit
    /// still running where the update was asked to leave it running (`overlap`).
    Applied(
        TrpoStats,
        serde_json::Map<String, serde_json::Value>,
        Option<RunningFit>,
    ),
    /// Something non-finite appeared; every network is as before the update. Why, in words.
    RolledBack(String),
}

/// Rewards (training a discriminator where there is one) and one TRPO update, undone entirely
/// if a reward, a loss or a parameter comes out non-finite. With `overlap` the value fit runs
/// as a job of its own on rayon's pool beside the policy step and is handed back still running
/// ([`Trpo::begin_update`]); the caller checks the fitted net when it joins it (the
/// [`Learner`] keeps the net it had where the fit comes out non-finite).
pub fn guarded_update(
    trpo: &mut Trpo,
    algo: &mut Algo,
    batch: &Batch,
    norm: &ObsNormalizer,
    rng: &mut StdRng,
    overlap: bool,
) -> Result<Guarded, LearnerError> {
    let trpo_backup = trpo.clone();
    let gan_backup = algo.gan_state();
    let restore = |trpo: &mut Trpo, algo: &mut Algo, why: String| {
        *trpo = trpo_backup.clone();
        algo.restore_gan_state(gan_backup.clone());
        Guarded::RolledBack(why)
    };
    let (rewards, metrics) = algo.rewards(batch, rng);
    if let Some(i) = rewards.iter().position(|r| !r.is_finite()) {
        return Ok(restore(
            trpo,
            algo,
            format!("reward of row {i} is {}", rewards[i]),
        ));
    }
    let (stats, fit) = if overlap {
        let (step, fit) = trpo.begin_update(batch, &rewards, norm, rng);
        let fit = fit.spawn(&trpo.value, &trpo.value_opt);
        let policy = &mut trpo.policy;
        (rayon::scope(|_| step.run(policy, batch)), Some(fit))
    } else {
        (trpo.update(batch, &rewards, norm, rng), None)
    };
    let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
    let why = if !stats.kl.is_finite()
        || !stats.value_loss.is_finite()
        || !stats.surrogate_new.is_finite()
    {
        Some(format!(
            "non-finite loss (kl {}, value {})",
            stats.kl, stats.value_loss
        ))
    } else if !finite(&trpo.policy.params()) || !finite(&trpo.value.params()) {
        Some("non-finite network parameters".into())
    } else {
        None
    };
    match why {
        Some(why) => {
            // A fit of a rolled-back update is thrown away.
            if let Some(f) = fit {
                f.join().ok_or(LearnerError::ValueFitPanicked)?;
            }
            Ok(restore(trpo, algo, why))
        }
        None => Ok(Guarded::Applied(stats, metrics, fit)),
    }
}

/// The value fit in flight ([`Trpo::begin_update`]), and the checkpoint waiting for it.
struct PendingFit {
    thread: RunningFit,
    /// The checkpoint due after the update that started the fit, complete except for the
    /// value net and its optimiser, which the fit's result fills in before it is written.
    checkpoint: Option<Checkpoint>,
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
        let policy = Policy::for_run(&cfg, &spec, &mut rng);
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
            ..Segment::default()
        });
        (trpo, b)
    }

    /// Fake actors on the in-process transport: they heartbeat and answer evaluation requests
    /// by hand, so the learner's side of the protocol is checked without any env.
    struct FakeActor {
        id: u32,
        ports: dail_common::transport::ActorPorts<dail_common::transport::InProcess>,
    }

    impl FakeActor {
        fn new(spec: &TransportSpec, id: u32) -> Self {
            let ports = dail_common::transport::ActorPorts::new(spec, id as usize, 64).unwrap();
            Self { id, ports }
        }

        fn heartbeat(&self, tag: u64, state: ActorState) {
            self.ports
                .heartbeat(dail_common::wire::Heartbeat {
                    layout_version: LAYOUT_VERSION,
                    actor_id: self.id,
                    run_tag: tag,
                    state: state as u32,
                    ..Default::default()
                })
                .unwrap();
        }

        /// The episodes of every request addressed to this actor, with the request's header.
        fn requests(&self) -> Vec<(EvalRequest, Vec<u32>)> {
            let mut out = vec![];
            let id = self.id;
            self.ports
                .drain_eval_requests(|h, shares| {
                    let eps = shares
                        .iter()
                        .filter(|s| s.actor_id == id)
                        .flat_map(|s| s.first..s.first + s.count)
                        .collect();
                    out.push((*h, eps));
                })
                .unwrap();
            out
        }

        /// Reports episode `e` with return `e` (and length `e + 1`).
        fn answer(&self, h: &EvalRequest, e: u32) {
            self.ports
                .send_eval_result(EvalEpisode {
                    layout_version: LAYOUT_VERSION,
                    actor_id: self.id,
                    run_tag: h.run_tag,
                    learner_epoch: h.learner_epoch,
                    episode: e,
                    eval_id: h.eval_id,
                    episode_return: f64::from(e),
                    length: e + 1,
                    success: NO_SUCCESS_FLAG,
                })
                .unwrap();
        }
    }

    /// The final evaluation of the random control is split over the two live actors; one
    /// leaves half-way, its unreported episodes go to the other, and the result is that of
    /// all 20 episodes in episode order, whoever ran them.
    #[test]
    fn evaluation_episodes_of_a_departed_actor_are_reassigned() {
        let run = format!("t-eval-reassign-{}", std::process::id());
        let dir = std::env::temp_dir().join(&run);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let mut cfg = Config::for_task_algo("cartpole", "random").unwrap();
        cfg.actors = 2;
        cfg.run.final_eval_episodes = 20;
        let spec = TransportSpec::for_run(&cfg, &run).unwrap();
        let tag = run_tag(&run);
        let mut learner =
            Learner::<dail_common::transport::InProcess>::new(cfg, &dir, &run).unwrap();
        let actors = [FakeActor::new(&spec, 0), FakeActor::new(&spec, 1)];
        for a in &actors {
            a.heartbeat(tag, ActorState::Waiting);
        }
        assert_ne!(learner.poll().unwrap(), LearnerPoll::Finished);
        let (h0, eps0) = actors[0].requests().pop().expect("actor 0 asked");
        let (h1, eps1) = actors[1].requests().pop().expect("actor 1 asked");
        assert_eq!(h0.policy_form, PolicyForm::Random as u32);
        assert_eq!((h0.eval_id, h0.episodes), (h1.eval_id, 20));
        assert_eq!(eps0, (0..10).collect::<Vec<_>>());
        assert_eq!(eps1, (10..20).collect::<Vec<_>>());
        // Actor 1 answers three episodes, one of them twice, and leaves.
        for e in [10, 11, 11, 12] {
            actors[1].answer(&h1, e);
        }
        actors[1].heartbeat(tag, ActorState::Leaving);
        for &e in &eps0 {
            actors[0].answer(&h0, e);
        }
        assert_ne!(learner.poll().unwrap(), LearnerPoll::Finished);
        let (h, again) = actors[0].requests().pop().expect("reassigned to actor 0");
        assert_eq!(h.eval_id, h0.eval_id);
        assert_eq!(again, (13..20).collect::<Vec<_>>());
        assert!(actors[1].requests().iter().all(|(_, e)| e.is_empty()));
        for &e in &again {
            actors[0].answer(&h, e);
        }
        // A stale answer (another evaluation id) changes nothing.
        actors[0].answer(
            &EvalRequest {
                eval_id: h.eval_id + 7,
                ..h
            },
            0,
        );
        actors[0].heartbeat(tag, ActorState::Waiting);
        assert_eq!(learner.poll().unwrap(), LearnerPoll::Finished);
        let summary = learner.finish().unwrap();
        assert_eq!(summary.eval_episodes, 20);
        assert_eq!(summary.eval_mean, 9.5);
        let expect =
            EvalResult::from_episodes((0..20).map(f64::from).collect(), (1..=20).collect());
        assert_eq!(summary.eval_std, expect.std);
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A heartbeat as an actor sends it when its quota of (`version`, `epoch`) is done after
    /// `sent` fragments.
    fn waiting(id: u32, tag: u64, version: u64, epoch: u32, sent: u64) -> Heartbeat {
        Heartbeat {
            layout_version: LAYOUT_VERSION,
            actor_id: id,
            run_tag: tag,
            state: ActorState::Waiting as u32,
            policy_version: version,
            learner_epoch: epoch,
            fragments_sent: sent,
            ..Default::default()
        }
    }

    use dail_common::transport::InProcess;
    use dail_common::wire::Heartbeat;

    fn learner_for(run: &str, listen: &str) -> (Learner<InProcess>, TransportSpec, PathBuf) {
        let dir = std::env::temp_dir().join(run);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let mut cfg = Config::for_task_algo("cartpole", "trpo").unwrap();
        cfg.actors = 1;
        // Grace: half of it, 200 ms.
        cfg.transport.heartbeat_timeout_ms = 400;
        cfg.transport.listen = listen.into();
        let spec = TransportSpec::for_run(&cfg, run).unwrap();
        (
            Learner::<InProcess>::new(cfg, &dir, run).unwrap(),
            spec,
            dir,
        )
    }

    /// An actor done with the current version whose last fragment never comes (a bridge died
    /// with it) has its quota closed after half the heartbeat timeout, the fragment counted
    /// as lost; within that time it is still in flight and nothing is closed.
    #[test]
    fn a_quota_whose_last_fragment_never_comes_is_closed_after_the_grace() {
        let run = format!("t-lost-tail-{}", std::process::id());
        let (mut learner, spec, dir) = learner_for(&run, "");
        let actor = dail_common::transport::ActorPorts::<InProcess>::new(&spec, 0, 64).unwrap();
        let tag = run_tag(&run);
        let (version, epoch) = (learner.version, learner.epoch);
        actor.heartbeat(waiting(0, tag, version, epoch, 1)).unwrap();
        learner.poll().unwrap();
        actor.heartbeat(waiting(0, tag, version, epoch, 1)).unwrap();
        learner.poll().unwrap();
        assert_eq!(
            learner.counters.incomplete_quotas, 0,
            "closed while in flight"
        );
        assert_ne!(learner.actors[&0].done_version, Some(version));
        std::thread::sleep(Duration::from_millis(250));
        actor.heartbeat(waiting(0, tag, version, epoch, 1)).unwrap();
        learner.poll().unwrap();
        assert_eq!(learner.counters.incomplete_quotas, 1);
        assert_eq!(learner.counters.lost_fragments, 1);
        // That was the version's only fragment: nothing to train on, so the same weights go
        // out as the next version, a fresh quota for every actor.
        assert_eq!(learner.counters.lost_versions, 1);
        assert_eq!(learner.version, version + 1);
        assert_eq!(learner.actors[&0].done_version, None);
        let mut got = None;
        actor
            .latest_weights(|h, _| got = Some((h.policy_version, h.steps_per_env)))
            .unwrap();
        let (got_version, quota) = got.expect("weights published");
        assert_eq!(got_version, version + 1);
        assert!(quota > 0);
        // The same heartbeat of another incarnation's weights closes nothing.
        let (mut other, _, dir2) = learner_for(&format!("{run}-b"), "");
        let actor2 = dail_common::transport::ActorPorts::<InProcess>::new(
            &TransportSpec::for_run(&other.cfg, &format!("{run}-b")).unwrap(),
            0,
            64,
        )
        .unwrap();
        let tag2 = run_tag(&format!("{run}-b"));
        for _ in 0..2 {
            let hb = waiting(0, tag2, other.version, other.epoch ^ 2, 1);
            actor2.heartbeat(hb).unwrap();
            other.poll().unwrap();
            std::thread::sleep(Duration::from_millis(250));
        }
        assert_eq!(other.counters.incomplete_quotas, 0);
        let _ = std::fs::remove_dir_all(&dir);
        let _ = std::fs::remove_dir_all(&dir2);
    }

    /// An actor that idles under the current epoch while evaluation episodes handed to it
    /// have not come back (the request lost on the way to its host) is asked again for just
    /// those, after half the heartbeat timeout and not before; an episode it reported is not
    /// asked for again, and a result that comes twice counts once.
    #[test]
    fn a_lost_evaluation_request_is_sent_again_to_an_idle_actor() {
        let run = format!("t-eval-again-{}", std::process::id());
        let (mut learner, spec, dir) = learner_for(&run, "tcp/127.0.0.1:7447");
        let actor = dail_common::transport::ActorPorts::<InProcess>::new(&spec, 0, 64).unwrap();
        let tag = run_tag(&run);
        let (version, epoch) = (learner.version, learner.epoch);
        let hb = || actor.heartbeat(waiting(0, tag, version, epoch, 0)).unwrap();
        hb();
        learner.poll().unwrap();
        let purpose = EvalPurpose::Periodic {
            record: serde_json::json!({}),
        };
        learner
            .start_eval(purpose, PolicyForm::Policy, 4, 9)
            .unwrap();
        let asked = |actor: &dail_common::transport::ActorPorts<InProcess>| {
            let mut episodes = vec![];
            actor
                .drain_eval_requests(|_, shares| {
                    for s in shares.iter().filter(|s| s.actor_id == 0) {
                        episodes.extend(s.first..s.first + s.count);
                    }
                })
                .unwrap();
            episodes
        };
        assert_eq!(asked(&actor), vec![0, 1, 2, 3], "the first request");
        // Episode 1 comes back; the request for the others is "lost" (never run).
        let eval_id = learner.eval.as_ref().unwrap().id;
        let result = |episode: u32| EvalEpisode {
            layout_version: LAYOUT_VERSION,
            actor_id: 0,
            run_tag: tag,
            learner_epoch: epoch,
            episode,
            eval_id,
            episode_return: 10.0,
            length: 10,
            success: NO_SUCCESS_FLAG,
        };
        actor.send_eval_result(result(1)).unwrap();
        hb();
        learner.poll().unwrap();
        hb();
        learner.poll().unwrap();
        assert_eq!(
            learner.counters.eval_requests_resent, 0,
            "asked again too soon"
        );
        assert!(asked(&actor).is_empty());
        std::thread::sleep(Duration::from_millis(250));
        hb();
        learner.poll().unwrap();
        assert_eq!(learner.counters.eval_requests_resent, 1);
        assert_eq!(asked(&actor), vec![0, 2, 3], "only what it still owes");
        // Both copies of episode 1 and the rest come back: the evaluation completes once.
        for e in [1, 0, 2, 3, 3] {
            actor.send_eval_result(result(e)).unwrap();
        }
        hb();
        learner.poll().unwrap();
        assert!(learner.eval.is_none(), "the evaluation completed");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// On a learner host with a bridge the weights go out again to an actor that joins (the
    /// history sample does not cross hosts) and to one still waiting with older weights
    /// after half the heartbeat timeout; without a bridge neither happens.
    #[test]
    fn weights_are_republished_for_actors_that_lack_them_across_hosts() {
        for (listen, expect) in [("tcp/127.0.0.1:7447", 2), ("", 0)] {
            let run = format!("t-republish-{}-{}", expect, std::process::id());
            let (mut learner, spec, dir) = learner_for(&run, listen);
            let actor = dail_common::transport::ActorPorts::<InProcess>::new(&spec, 0, 64).unwrap();
            let tag = run_tag(&run);
            let epoch = learner.epoch;
            // Holds no weights yet (version u64::MAX, as an actor reports it).
            actor
                .heartbeat(waiting(0, tag, u64::MAX, epoch, 0))
                .unwrap();
            learner.poll().unwrap();
            std::thread::sleep(Duration::from_millis(250));
            actor
                .heartbeat(waiting(0, tag, u64::MAX, epoch, 0))
                .unwrap();
            learner.poll().unwrap();
            assert_eq!(
                learner.counters.weights_republished, expect,
                "listen '{listen}'"
            );
            assert_eq!(learner.counters.actor_joins, 1);
            let _ = std::fs::remove_dir_all(&dir);
        }
    }

    /// An actor that attaches after the weights went out (every actor at start) is woken
    /// with them when its first heartbeat arrives; it does not sit out its heartbeat timer
    /// holding nothing to collect with.
    #[test]
    fn an_actor_that_joins_after_the_weights_went_out_is_woken_with_them() {
        let run = format!("t-join-wake-{}", std::process::id());
        let (mut learner, spec, dir) = learner_for(&run, "");
        let actor = dail_common::transport::ActorPorts::<InProcess>::new(&spec, 0, 64).unwrap();
        let tag = run_tag(&run);
        // Nothing has woken it: version 0 went out before it attached.
        assert_eq!(actor.wait(Duration::ZERO).unwrap(), 0);
        actor
            .heartbeat(waiting(0, tag, u64::MAX, learner.epoch, 0))
            .unwrap();
        learner.poll().unwrap();
        assert_eq!(learner.counters.actor_joins, 1);
        assert!(
            actor.wait(Duration::ZERO).unwrap() > 0,
            "the joining actor was not woken"
        );
        let mut version = None;
        assert!(actor
            .latest_weights(|h, _| version = Some(h.policy_version))
            .unwrap());
        assert_eq!(version, Some(0));
        // Nobody joined since: no further wake-up.
        learner.poll().unwrap();
        assert_eq!(actor.wait(Duration::ZERO).unwrap(), 0);
        let _ = std::fs::remove_dir_all(&dir);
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
            false,
        )
        .unwrap();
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

    /// A huge observation that overflows the value fit to Inf is caught after the update, in
    /// either schedule (the overlapped one waits for its fit and throws it away).
    #[test]
    fn non_finite_parameters_roll_the_update_back() {
        for overlap in [false, true] {
            let (mut trpo, mut b) = setup();
            b.env_rewards.iter_mut().for_each(|r| *r = f32::MAX);
            let before = (trpo.policy.params(), trpo.value.params());
            let mut rng = StdRng::seed_from_u64(1);
            let out = guarded_update(
                &mut trpo,
                &mut Algo::Trpo,
                &b,
                &ObsNormalizer::identity(4),
                &mut rng,
                overlap,
            )
            .unwrap();
            assert!(
                matches!(out, Guarded::RolledBack(_)),
                "overflowing update applied (overlap {overlap})"
            );
            assert_eq!(before, (trpo.policy.params(), trpo.value.params()));
        }
        let mut rng = StdRng::seed_from_u64(1);
        // A sane batch still updates.
        let (mut trpo, b) = setup();
        let out = guarded_update(
            &mut trpo,
            &mut Algo::Trpo,
            &b,
            &ObsNormalizer::identity(4),
            &mut rng,
            false,
        )
        .unwrap();
        assert!(matches!(out, Guarded::Applied(..)));
    }
}
