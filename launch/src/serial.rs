//! `dail train --serial`: the learner and every actor in this one process and thread, over the
//! in-process transport, on a fixed schedule — each actor collects its whole quota, then the
//! learner polls. The same learner and actor code as a multi-process run; the schedule makes the
//! run deterministic (same seed, same parameters), and a serial run resumed from a checkpoint
//! gives bit-identical parameters to one that was never interrupted (the actors' state is saved
//! beside each learner checkpoint).

use std::path::Path;

use std::time::{Duration, Instant};

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use dail_actor::worker::ActorSnapshot;
use dail_actor::worker::{ActorWorker, Poll};
use dail_common::checkpoint;
use dail_common::config::Config;
use dail_common::transport::InProcess;
use dail_learner::learner::CHECKPOINT_DIR;
use dail_learner::learner::{Learner, LearnerPoll};
use dail_learner::run_files::Summary;

use crate::progress::Progress;

/// How long the schedule may go without progress before it is declared stalled.
const STALL_LIMIT: Duration = Duration::from_secs(30);

/// The actors' state beside learner checkpoint `update`.
fn actors_file(dir: &Path, update: u64) -> PathBuf {
    dir.join(CHECKPOINT_DIR)
        .join(format!("serial-actors-{update:08}.json"))
}

/// Writes the actors' snapshots beside the learner checkpoint of `update`, and removes those
/// whose learner checkpoint is gone.
fn save_actors(dir: &Path, update: u64, actors: &[ActorWorker<InProcess>]) -> Result<()> {
    let snaps: Vec<ActorSnapshot> = actors.iter().map(ActorWorker::snapshot).collect();
    let path = actors_file(dir, update);
    dail_common::atomic_write::write_atomic(&path, &serde_json::to_vec(&snaps)?)
        .with_context(|| path.display().to_string())?;
    let kept: Vec<PathBuf> = checkpoint::list(&dir.join(CHECKPOINT_DIR))?;
    for e in std::fs::read_dir(dir.join(CHECKPOINT_DIR))?.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if let Some(u) = name
            .strip_prefix("serial-actors-")
            .and_then(|r| r.strip_suffix(".json"))
        {
            let ckpt = dir
                .join(CHECKPOINT_DIR)
                .join(checkpoint::file_name(u.parse().unwrap_or(0)));
            if !kept.contains(&ckpt) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    Ok(())
}

/// Runs a whole training in this thread (`resume`: from the newest valid checkpoint and the
/// actor snapshots saved with it — bit-identical to a run that was never interrupted).
pub fn run(
    cfg: Config,
    dir: &Path,
    run_id: &str,
    resume: bool,
    progress: &mut Progress,
) -> Result<Summary> {
    // Actors and learner take turns on this thread; the learner's chunks may use more.
    dail_common::nn::size_rayon_pool(cfg.run.learner_threads);
    dail_common::heap::keep_freed_memory();
    let mut learner = Learner::<InProcess>::new(cfg.clone(), dir, run_id)?;
    let mut actors = (0..cfg.actors)
        .map(|i| ActorWorker::<InProcess>::new(&cfg, run_id, i))
        .collect::<Result<Vec<_>, _>>()?;
    if resume {
        let update = learner.resume_from_newest()?;
        let path = actors_file(dir, update);
        let text = std::fs::read_to_string(&path).with_context(|| {
            format!(
                "{}: no actor snapshot for checkpoint {update} (only serial runs save one; resume without --serial)",
                path.display()
            )
        })?;
        let snaps: Vec<ActorSnapshot> =
            serde_json::from_str(&text).with_context(|| path.display().to_string())?;
        if snaps.len() != actors.len() {
            bail!(
                "{}: {} actor snapshots for {} actors (a serial resume keeps the actor count)",
                path.display(),
                snaps.len(),
                actors.len()
            );
        }
        for (a, s) in actors.iter_mut().zip(&snaps) {
            a.restore(s)?;
        }
    }
    let every = cfg.run.checkpoint_every_updates;
    let mut idle_since: Option<Instant> = None;
    'train: loop {
        let mut busy = false;
        for a in &mut actors {
            loop {
                match a.poll()? {
                    Poll::Busy => busy = true,
                    Poll::Idle => break,
                    Poll::Shutdown => break 'train,
                }
            }
        }
        let before = learner.updates();
        match learner.poll()? {
            LearnerPoll::Finished => break,
            LearnerPoll::Progress => busy = true,
            LearnerPoll::Waiting => {}
        }
        let u = learner.updates();
        if u != before {
            progress.poll();
        }
        let due = u != before && every > 0 && u.is_multiple_of(every);
        if due {
            // A checkpoint waits for the value fit running beside collection.
            learner.finish_value_fit()?;
        }
        let ckpt = dir.join(CHECKPOINT_DIR).join(checkpoint::file_name(u));
        if due && ckpt.exists() {
            // The learner just wrote checkpoint `u`; the actors have not yet taken its weights.
            // (GAMA-PA's exploration updates write none: they are not checkpointed.)
            save_actors(dir, u, &actors)?;
        }
        // Nobody can make progress: a bug, not a state to spin in.
        if busy {
            idle_since = None;
        } else if idle_since.get_or_insert_with(Instant::now).elapsed() > STALL_LIMIT {
            bail!("serial schedule stalled: no actor or learner progress for {STALL_LIMIT:?}");
        }
    }
    Ok(learner.finish()?)
}
