//! `dail eval`: deterministic evaluation of a run's policy in the learner domain, printed and
//! written into the run (`eval.json`, `eval.md`).

use anyhow::{bail, Context, Result};
use dail_actor::eval::{evaluate, evaluate_adapted};
use dail_common::config::Config;
use dail_common::seeding::final_eval_seed;
use dail_learner::gama_pa::{self, GamaPaModel};
use dail_learner::run_files::{read_json, Summary, CONFIG_FILE, SUMMARY_FILE};
use serde_json::json;

use crate::cli::EvalArgs;
use crate::run_dir::{load_policy, run_algo};

/// Name of `dail eval`'s JSON result in the run directory.
pub const EVAL_JSON: &str = "eval.json";
/// Name of `dail eval`'s markdown result in the run directory.
pub const EVAL_MD: &str = "eval.md";

/// `dail eval --run DIR --episodes N [--json]`: prints the result and writes it to
/// `DIR/eval.json` (with every episode's return and length) and `DIR/eval.md`.
pub fn eval(a: EvalArgs) -> Result<()> {
    // Episodes are independent and run in parallel groups, one per core (same result).
    dail_common::nn::size_rayon_pool(0);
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
