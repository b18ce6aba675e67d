//! The hidden roles `dail learner` and `dail actor`: the processes `dail train` starts (itself,
//! re-executed), each reading everything it needs from the run directory.

use anyhow::{Context, Result};
use dail_actor::worker::ActorWorker;
use dail_common::transport::Ipc;
use dail_learner::learner::Learner;

use crate::cli::{ActorRoleArgs, RoleArgs};
use crate::run_dir::load_run;

/// `dail learner --run DIR` (internal).
pub fn learner(a: RoleArgs) -> Result<()> {
    let (cfg, run_id) = load_run(&a.run)?;
    // Before any network computation: the first one would size rayon's pool by itself.
    dail_common::nn::size_rayon_pool(cfg.run.learner_threads);
    // Each update frees and takes again the same batch-sized buffers: keep them.
    dail_common::heap::keep_freed_memory();
    let mut learner = Learner::<Ipc>::new(cfg, &a.run, &run_id)?;
    if a.resume {
        learner.resume_from_newest()?;
    }
    let ready = a.run.join(crate::supervisor::READY_FILE);
    std::fs::write(&ready, b"").with_context(|| ready.display().to_string())?;
    learner.run()?;
    Ok(())
}

/// `dail actor --run DIR --id I` (internal).
pub fn actor(a: ActorRoleArgs) -> Result<()> {
    dail_common::nn::size_rayon_pool(1);
    let (cfg, run_id) = load_run(&a.run)?;
    let worker = ActorWorker::<Ipc>::new(&cfg, &run_id, a.id)?;
    let stats = worker.run()?;
    tracing::debug!(actor = a.id, ?stats, "actor done");
    let pct = |d: std::time::Duration| 100.0 * d.as_secs_f64() / stats.wall.as_secs_f64().max(1e-9);
    tracing::info!(
        "actor {} done: peak resident memory {:.1} MiB; {:.1} s wall: transport {:.3} ms ({:.2} %), \
         env + policy {:.2} s ({:.1} %), {} evaluation episodes {:.2} s ({:.1} %), the rest \
         waiting for the learner",
        a.id,
        dail_learner::run_files::peak_rss_mib(),
        stats.wall.as_secs_f64(),
        1e3 * stats.transport.as_secs_f64(),
        pct(stats.transport),
        stats.collect.as_secs_f64(),
        pct(stats.collect),
        stats.eval_episodes,
        stats.eval.as_secs_f64(),
        pct(stats.eval)
    );
    Ok(())
}
