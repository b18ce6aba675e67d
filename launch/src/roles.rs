//! The non-supervising subcommands: `eval`, `env replay`, and the hidden learner / actor roles.

use std::io::Write;
use std::path::Path;

use anyhow::{bail, Context, Result};
use dail_actor::env::env_spec;
use dail_actor::env::replay::{parse_actions, parse_state, replay as replay_env};
use dail_actor::eval::evaluate;
use dail_actor::policy_for;
use dail_actor::worker::ActorWorker;
use dail_common::config::Config;
use dail_common::transport::Ipc;
use dail_learner::learner::{final_eval_seed, Learner};
use dail_learner::run_files::{
    read_json, SavedPolicy, Summary, CONFIG_FILE, POLICY_FILE, SUMMARY_FILE,
};
use rand::SeedableRng;
use serde_json::json;

use crate::cli::{ActorRoleArgs, EvalArgs, ReplayArgs, RoleArgs};

/// File holding the run id in a run directory.
pub const RUN_ID_FILE: &str = "run_id";

/// Reads config and run id of a run directory.
pub fn load_run(dir: &Path) -> Result<(Config, String)> {
    if !dir.is_dir() {
        bail!("run directory {} does not exist", dir.display());
    }
    let cfg = Config::load(&dir.join(CONFIG_FILE), "cartpole")?;
    let id_path = dir.join(RUN_ID_FILE);
    let run_id = std::fs::read_to_string(&id_path)
        .with_context(|| format!("{}", id_path.display()))?
        .trim()
        .to_string();
    Ok((cfg, run_id))
}

fn pin() {
    dail_common::nn::pin_threads(1);
}

/// `dail learner --run DIR` (internal).
pub fn learner(a: RoleArgs) -> Result<()> {
    pin();
    let (cfg, run_id) = load_run(&a.run)?;
    let learner = Learner::<Ipc>::new(cfg, &a.run, &run_id)?;
    let ready = a.run.join(crate::supervisor::READY_FILE);
    std::fs::write(&ready, b"").with_context(|| ready.display().to_string())?;
    learner.run()?;
    Ok(())
}

/// `dail actor --run DIR --id I` (internal).
pub fn actor(a: ActorRoleArgs) -> Result<()> {
    pin();
    let (cfg, run_id) = load_run(&a.run)?;
    let worker = ActorWorker::<Ipc>::new(&cfg, &run_id, a.id)?;
    let stats = worker.run()?;
    tracing::debug!(actor = a.id, ?stats, "actor done");
    Ok(())
}

/// `dail eval --run DIR --episodes N [--json]`.
pub fn eval(a: EvalArgs) -> Result<()> {
    pin();
    if !a.run.is_dir() {
        bail!("run directory {} does not exist", a.run.display());
    }
    if a.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let cfg = Config::load(&a.run.join(CONFIG_FILE), "cartpole")?;
    let saved: SavedPolicy = read_json(&a.run.join(POLICY_FILE))?;
    let spec = env_spec(cfg.env_id())?;
    let mut rng = rand::rngs::StdRng::seed_from_u64(0);
    let mut policy = policy_for(&cfg, &spec, &mut rng);
    policy.set_params(&saved.params).with_context(|| {
        format!(
            "{}: policy does not match the config",
            a.run.join(POLICY_FILE).display()
        )
    })?;
    if saved.normalizer.dim() != spec.obs_dim {
        bail!(
            "{}: normaliser has the wrong dimension",
            a.run.join(POLICY_FILE).display()
        );
    }
    let r = evaluate(
        &policy,
        &saved.normalizer,
        cfg.env_id(),
        a.episodes,
        final_eval_seed(cfg.seed),
    )?;
    let summary: Option<Summary> = read_json(&a.run.join(SUMMARY_FILE)).ok();
    let out = json!({
        "task": cfg.task,
        "algo": cfg.algo,
        "seed": cfg.seed,
        "actors": cfg.actors,
        "env_steps": summary.as_ref().map(|s| s.env_steps),
        "wall_seconds": summary.as_ref().map(|s| s.wall_seconds),
        "eval_mean": r.mean,
        "eval_std": r.std,
        "eval_episodes": r.episodes,
        "policy_version": saved.policy_version,
    });
    if a.json {
        println!("{out}");
    } else {
        println!(
            "{} {} seed {}: {:.2} ± {:.2} over {} deterministic episodes",
            cfg.task, cfg.algo, cfg.seed, r.mean, r.std, r.episodes
        );
    }
    Ok(())
}

/// `dail env replay --env ID --init-state JSON --actions FILE`.
pub fn replay(a: ReplayArgs) -> Result<()> {
    let spec = env_spec(&a.env)?;
    let state = parse_state(&a.init_state, &spec).context("--init-state")?;
    let text = std::fs::read_to_string(&a.actions)
        .with_context(|| format!("actions file {}", a.actions.display()))?;
    let actions = parse_actions(&text, &spec).with_context(|| a.actions.display().to_string())?;
    let records = replay_env(&a.env, &state, &actions)?;
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    for r in records {
        serde_json::to_writer(&mut out, &r)?;
        out.write_all(b"\n")?;
    }
    Ok(())
}
