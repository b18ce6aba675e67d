//! `dail train --serial`: the learner and every actor in this one process and thread, over the
//! in-process transport, on a fixed schedule — each actor collects its whole quota, then the
//! learner polls. The same learner and actor code as a multi-process run; the schedule makes the
//! run deterministic (same seed, same parameters).

use std::path::Path;

use std::time::{Duration, Instant};

use anyhow::{bail, Result};
use dail_actor::worker::{ActorWorker, Poll};
use dail_common::config::Config;
use dail_common::transport::InProcess;
use dail_learner::learner::{Learner, LearnerPoll};
use dail_learner::run_files::Summary;

/// How long the schedule may go without progress before it is declared stalled.
const STALL_LIMIT: Duration = Duration::from_secs(30);

/// Runs a whole training in this thread.
pub fn run(cfg: Config, dir: &Path, run_id: &str) -> Result<Summary> {
    dail_common::nn::pin_threads(1);
    let mut learner = Learner::<InProcess>::new(cfg.clone(), dir, run_id)?;
    let mut actors = (0..cfg.actors)
        .map(|i| ActorWorker::<InProcess>::new(&cfg, run_id, i))
        .collect::<Result<Vec<_>, _>>()?;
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
        match learner.poll()? {
            LearnerPoll::Finished => break,
            LearnerPoll::Progress => busy = true,
            LearnerPoll::Waiting => {}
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
