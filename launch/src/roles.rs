//! The non-supervising subcommands: `eval`, `env replay`, and the hidden learner / actor roles.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use dail_actor::env::env_spec;
use dail_actor::env::replay::{parse_actions, parse_state, replay as replay_env};
use dail_actor::eval::{evaluate, evaluate_adapted};
use dail_actor::expert::{collect, collect_dapg, door_human};
use dail_actor::worker::ActorWorker;
use dail_common::config::{default_demo_path, is_adroit, Config, DOOR_ENV};
use dail_common::dapg::{
    shared_adroit_dir, DapgPolicy, DoorHumanDemos, DOOR_HUMAN_DEMOS, HAMMER_EXPERT_POLICY,
};
use dail_common::normalizer::ObsNormalizer;
use dail_common::policy::Policy;
use dail_common::seeding::final_eval_seed;
use dail_common::transport::Ipc;
use dail_learner::gama_pa::{self, GamaPaModel};
use dail_learner::learner::Learner;
use dail_learner::run_files::{
    read_json, SavedPolicy, Summary, CONFIG_FILE, POLICY_FILE, SUMMARY_FILE,
};
use rand::SeedableRng;
use serde_json::json;

use crate::cli::{ActorRoleArgs, DemosArgs, EvalArgs, ReplayArgs, RoleArgs, TrainArgs};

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
    let (cfg, run_id) = load_run(&a.run)?;
    // Before any network computation: the first one would size rayon's pool by itself.
    dail_common::nn::pin_threads(cfg.run.learner_threads);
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
    pin();
    let (cfg, run_id) = load_run(&a.run)?;
    let worker = ActorWorker::<Ipc>::new(&cfg, &run_id, a.id)?;
    let stats = worker.run()?;
    tracing::debug!(actor = a.id, ?stats, "actor done");
    let pct = |d: std::time::Duration| 100.0 * d.as_secs_f64() / stats.wall.as_secs_f64().max(1e-9);
    tracing::info!(
        "actor {} done: peak resident memory {:.1} MiB; {:.1} s wall: transport {:.3} ms ({:.2} %), \
         env + policy {:.2} s ({:.1} %), the rest waiting for weights",
        a.id,
        dail_learner::run_files::peak_rss_mib(),
        stats.wall.as_secs_f64(),
        1e3 * stats.transport.as_secs_f64(),
        pct(stats.transport),
        stats.collect.as_secs_f64(),
        pct(stats.collect)
    );
    Ok(())
}

/// The trained policy of a run directory, with its config and normaliser.
pub fn load_policy(dir: &Path) -> Result<(Config, Policy, ObsNormalizer, u64)> {
    if !dir.is_dir() {
        bail!("run directory {} does not exist", dir.display());
    }
    let cfg = Config::load(&dir.join(CONFIG_FILE), "cartpole")?;
    if cfg.algo == "gama-pa" {
        bail!(
            "{}: a gama-pa run's policy is the composition in {} (`dail eval` runs it); \
             plots of traces and renders take runs with a single policy network",
            dir.display(),
            gama_pa::MODEL_FILE
        );
    }
    let path = dir.join(POLICY_FILE);
    let saved: SavedPolicy = read_json(&path)?;
    let spec = env_spec(cfg.env_id())?;
    let mut rng = rand::rngs::StdRng::seed_from_u64(0);
    let mut policy = Policy::for_run(&cfg, &spec, &mut rng);
    policy
        .set_params(&saved.params)
        .with_context(|| format!("{}: policy does not match the config", path.display()))?;
    if saved.normalizer.dim() != spec.obs_dim {
        bail!("{}: normaliser has the wrong dimension", path.display());
    }
    Ok((cfg, policy, saved.normalizer, saved.policy_version))
}

/// The `algo` of the run in `dir`.
fn run_algo(dir: &Path) -> Result<String> {
    if !dir.is_dir() {
        bail!("run directory {} does not exist", dir.display());
    }
    Ok(Config::load(&dir.join(CONFIG_FILE), "cartpole")?.algo)
}

/// Name of `dail eval`'s JSON result in the run directory.
pub const EVAL_JSON: &str = "eval.json";
/// Name of `dail eval`'s markdown result in the run directory.
pub const EVAL_MD: &str = "eval.md";

/// `dail eval --run DIR --episodes N [--json]`: prints the result and writes it to
/// `DIR/eval.json` (with every episode's return and length) and `DIR/eval.md`.
pub fn eval(a: EvalArgs) -> Result<()> {
    // Episodes are independent and run in parallel groups, one per core (same result).
    dail_common::nn::pin_threads(0);
    if a.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let (cfg, r, version) = if run_algo(&a.run)? == "gama-pa" {
        let cfg = Config::load(&a.run.join(CONFIG_FILE), "cartpole")?;
        let model: GamaPaModel = read_json(&a.run.join(gama_pa::MODEL_FILE))?;
        let policy = model
            .policy()
            .with_context(|| format!("{}", a.run.join(gama_pa::MODEL_FILE).display()))?;
        let r = evaluate_adapted(
            &policy,
            cfg.env_id(),
            &dail_actor::learner_domain(&cfg),
            a.episodes,
            final_eval_seed(cfg.seed),
        )?;
        (cfg, r, 0)
    } else {
        let (cfg, policy, norm, version) = load_policy(&a.run)?;
        let r = evaluate(
            &policy,
            &norm,
            cfg.env_id(),
            &dail_actor::learner_domain(&cfg),
            a.episodes,
            final_eval_seed(cfg.seed),
        )?;
        (cfg, r, version)
    };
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
        "eval_success_rate": r.success_rate,
        "policy_version": version,
    });
    let mut full = out.clone();
    full["returns"] = json!(r.returns);
    full["lengths"] = json!(r.lengths);
    if let Some(s) = &r.successes {
        full["successes"] = json!(s);
    }
    full["command"] = json!(format!(
        "dail eval --run {} --episodes {}",
        a.run.display(),
        a.episodes
    ));
    let path = a.run.join(EVAL_JSON);
    std::fs::write(&path, serde_json::to_string_pretty(&full)? + "\n")
        .with_context(|| path.display().to_string())?;
    let path = a.run.join(EVAL_MD);
    std::fs::write(&path, eval_markdown(&full)).with_context(|| path.display().to_string())?;
    if a.json {
        println!("{out}");
    } else {
        println!(
            "{} {} seed {}: {:.2} ± {:.2}{} over {} deterministic episodes",
            cfg.task,
            cfg.algo,
            cfg.seed,
            r.mean,
            r.std,
            r.success_rate
                .map_or(String::new(), |s| format!(", success {:.0} %", 100.0 * s)),
            r.episodes
        );
    }
    Ok(())
}

/// The markdown of an evaluation (the JSON `dail eval` writes).
fn eval_markdown(e: &serde_json::Value) -> String {
    let num = |k: &str| e[k].as_f64().map_or("—".to_string(), |x| format!("{x:.2}"));
    let int = |k: &str| e[k].as_u64().map_or("—".to_string(), |x| x.to_string());
    let lengths: Vec<f64> = e["lengths"]
        .as_array()
        .map(|a| a.iter().filter_map(|x| x.as_f64()).collect())
        .unwrap_or_default();
    let mean_len = lengths.iter().sum::<f64>() / lengths.len().max(1) as f64;
    let success = e["eval_success_rate"]
        .as_f64()
        .map_or("—".to_string(), |s| format!("{:.0} %", 100.0 * s));
    format!(
        "# Evaluation: {task} · {algo} · seed {seed}\n\n\
         Deterministic actions (argmax / mean) in the learner domain, from the same starts as the\n\
         run's final evaluation. Command: `{cmd}`. Success: the env's success flag on more than\n\
         25 steps of an episode (D4RL; — for envs without one).\n\n\
         | task | algo | seed | episodes | mean return | std | success | mean length | policy version | env steps |\n\
         |---|---|---|---|---|---|---|---|---|---|\n\
         | {task} | {algo} | {seed} | {episodes} | {mean} | {std} | {success} | {mean_len:.1} | {version} | {steps} |\n",
        task = e["task"].as_str().unwrap_or("?"),
        algo = e["algo"].as_str().unwrap_or("?"),
        seed = int("seed"),
        cmd = e["command"].as_str().unwrap_or(""),
        episodes = int("eval_episodes"),
        mean = num("eval_mean"),
        std = num("eval_std"),
        version = int("policy_version"),
        steps = int("env_steps"),
    )
}

/// `dail demos --env E [--out FILE] [--run DIR | --dapg FILE]`.
pub fn demos(a: DemosArgs) -> Result<()> {
    pin();
    let task = dail_common::config::task(&a.env)?;
    if task.expert_env != task.learner_env {
        bail!(
            "--env takes a single domain (cartpole, acrobot, pendulum, door, hammer), not '{}'",
            a.env
        );
    }
    if a.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(default_demo_path(task.expert_env)));
    if is_adroit(task.expert_env) {
        return adroit_demos(&a, &out);
    }
    if a.dapg.is_some() {
        bail!("--dapg applies to door and hammer only");
    }
    let run = match &a.run {
        Some(r) => r.clone(),
        None => {
            let out = PathBuf::from("runs")
                .join("experts")
                .join(format!("{}-s{}", a.env, a.seed));
            eprintln!("dail demos: training a TRPO expert in {}", out.display());
            crate::supervisor::train(TrainArgs {
                task: Some(a.env.clone()),
                algo: Some("trpo".into()),
                actors: Some(2),
                seed: Some(a.seed),
                config: None,
                out: Some(out.clone()),
                total_steps: None,
                serial: false,
                quiet: false,
                dry_run: false,
            })?;
            out
        }
    };
    let (cfg, policy, norm, _) = load_policy(&run)?;
    if cfg.env_id() != task.learner_env {
        bail!(
            "run {} trained {}, not {}",
            run.display(),
            cfg.env_id(),
            task.learner_env
        );
    }
    let source = format!(
        "dail demos --env {} --run {} --episodes {} --seed {}",
        a.env,
        run.display(),
        a.episodes,
        a.seed
    );
    let c = collect(
        &policy,
        &norm,
        task.learner_env,
        a.episodes,
        a.max_attempts,
        a.seed,
        &source,
    )?;
    c.demos.save(&out)?;
    eprintln!(
        "dail demos: kept {} of {} episodes ({}), expert return {:.2} ± {:.2} -> {}",
        c.demos.episodes(),
        c.attempts,
        c.demos.meta.success_criterion,
        c.demos.meta.expert_return_mean,
        c.demos.meta.expert_return_std,
        out.display()
    );
    Ok(())
}

/// `dail demos --env door|hammer`: the DAPG data converted (see `dail demos --help`), in the
/// task's expert domain.
fn adroit_demos(a: &DemosArgs, out: &Path) -> Result<()> {
    if a.run.is_some() {
        bail!(
            "--run applies to the classic-control envs; door and hammer use the DAPG data (--dapg)"
        );
    }
    let cfg = Config::for_task(&a.env)?;
    let domain = dail_actor::expert_domain(&cfg);
    let env_id = cfg.expert_env_id();
    let file_name = if env_id == DOOR_ENV {
        DOOR_HUMAN_DEMOS
    } else {
        HAMMER_EXPERT_POLICY
    };
    let input = a
        .dapg
        .clone()
        .unwrap_or_else(|| shared_adroit_dir().join(file_name));
    let shown = input.file_name().map_or(input.display().to_string(), |n| {
        n.to_string_lossy().to_string()
    });
    let demos = if env_id == DOOR_ENV {
        let human = DoorHumanDemos::load(&input)?;
        let source = format!(
            "dail demos --env door: DAPG human demonstrations {shown} (aravindr93/hand_dapg), \
             the first {} re-simulated from init_qpos_reconstructed/init_qvel/init_door_body_pos \
             with the recorded actions clipped to [-1, 1], in {env_id}, {domain}",
            a.episodes
        );
        let r = door_human(&human, &domain, a.episodes, &source)?;
        let n = r.success.len();
        let worst0 = r.obs_deviation.iter().map(|d| d.0).fold(0.0f32, f32::max);
        let lens: Vec<i64> = r.demos.episode_lengths.clone();
        eprintln!(
            "dail demos: re-simulated {n} of {} human demonstrations ({}–{} steps); D4RL success \
             on {} of {n} whole, {} of {n} within 200 steps; first observations within {worst0:.1e} \
             of the recorded ones",
            human.episodes(),
            lens.iter().min().unwrap_or(&0),
            lens.iter().max().unwrap_or(&0),
            r.success.iter().filter(|&&s| s).count(),
            r.success_in_horizon.iter().filter(|&&s| s).count(),
        );
        r.demos
    } else {
        let policy = DapgPolicy::load(&input)?;
        let source = format!(
            "dail demos --env hammer --episodes {} --seed {}: DAPG expert policy {shown} \
             (aravindr93/hand_dapg), mean actions, in {env_id}, {domain}",
            a.episodes, a.seed
        );
        let c = collect_dapg(
            &policy,
            env_id,
            &domain,
            a.episodes,
            a.max_attempts,
            a.seed,
            &source,
        )?;
        eprintln!(
            "dail demos: kept {} of {} DAPG expert episodes ({})",
            c.demos.episodes(),
            c.attempts,
            c.demos.meta.success_criterion
        );
        c.demos
    };
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| dir.display().to_string())?;
    }
    demos.save(out)?;
    eprintln!(
        "dail demos: {} episodes, {} rows, return {:.2} ± {:.2} -> {}",
        demos.episodes(),
        demos.rows(),
        demos.meta.expert_return_mean,
        demos.meta.expert_return_std,
        out.display()
    );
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
