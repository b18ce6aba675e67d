//! `dail report`: runs (or collects) every (task, method, seed) and writes a markdown table like
//! the paper's Table 3, with the paper's numbers beside ours, plus `results.json` and one
//! learning-curve plot per task (`curves-<task>.png`: every method's mean and min–max band over
//! seeds). `dail report --collect-only` regenerates all of them from the finished runs.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use dail_learner::run_files::{read_json, Summary, SUMMARY_FILE};
use serde_json::json;

use crate::cli::{ReportArgs, TrainArgs};
use crate::plot::{Group, RunData};

/// One column of the report: an algorithm plus config overrides.
#[derive(Debug, Clone)]
pub struct Method {
    /// Column label.
    pub label: &'static str,
    /// `--algo`.
    pub algo: &'static str,
    /// Extra TOML applied on top of the task defaults.
    pub toml: &'static str,
    /// Only for tasks with the same environment in both domains (a BC warm start from the
    /// expert-domain demonstrations needs it); the other tasks show `—`.
    pub same_env_only: bool,
}

/// The 200k-step budget and BC warm start of the `-bc` methods (Adroit: DAPG-style).
const WARM: &str = "[bc]\nwarm_start = true\n[run]\ntotal_env_steps = 200000\n";
/// `dail-gan-coop` with a BC warm start and no domain flag (with a cooperative F the flag would
/// let D separate the rows by domain alone; see docs/dail-gan.md, Door and Hammer).
const COOP_WARM: &str = "[bc]\nwarm_start = true\n[run]\ntotal_env_steps = 200000\n\
    [dail_gan]\nreward = \"sign_neutral\"\nfeature_objective = \"cooperative\"\nd_steps = 10\n\
    domain_flag = false\n";

/// The methods of the report, in column order.
pub const METHODS: [Method; 15] = [
    Method {
        label: "trpo",
        algo: "trpo",
        toml: "",
        same_env_only: false,
    },
    Method {
        label: "dail-gan",
        algo: "dail-gan",
        toml: "",
        same_env_only: false,
    },
    Method {
        label: "dail-gan-neutral",
        algo: "dail-gan",
        toml: "[dail_gan]\nreward = \"sign_neutral\"\n",
        same_env_only: false,
    },
    Method {
        label: "dail-gan-coop",
        algo: "dail-gan",
        toml: "[dail_gan]\nreward = \"sign_neutral\"\nfeature_objective = \"cooperative\"\nd_steps = 10\n",
        same_env_only: false,
    },
    Method {
        label: "dail-gan-coop-abs",
        algo: "dail-gan",
        toml: "[dail_gan]\nreward = \"sign_neutral\"\nfeature_objective = \"cooperative\"\nd_steps = 10\nterminal_reward = \"absorbing\"\n",
        same_env_only: false,
    },
    Method {
        label: "gama-pa",
        algo: "gama-pa",
        toml: "",
        same_env_only: false,
    },
    Method {
        label: "gail",
        algo: "gail",
        toml: "",
        same_env_only: false,
    },
    Method {
        label: "bc",
        algo: "bc",
        toml: "",
        same_env_only: false,
    },
    Method {
        label: "const+1",
        algo: "const-reward",
        toml: "[const_reward]\nvalue = 1.0\n",
        same_env_only: false,
    },
    Method {
        label: "const-1",
        algo: "const-reward",
        toml: "[const_reward]\nvalue = -1.0\n",
        same_env_only: false,
    },
    Method {
        label: "random",
        algo: "random",
        toml: "",
        same_env_only: false,
    },
    Method {
        label: "dail-gan-bc",
        algo: "dail-gan",
        toml: WARM,
        same_env_only: true,
    },
    Method {
        label: "dail-gan-coop-bc",
        algo: "dail-gan",
        toml: COOP_WARM,
        same_env_only: true,
    },
    Method {
        label: "trpo-bc",
        algo: "trpo",
        toml: WARM,
        same_env_only: true,
    },
    Method {
        label: "const-bc",
        algo: "const-reward",
        toml: WARM,
        same_env_only: true,
    },
];

/// The paper's Tables 3 and 4 (TRPO, GAMA-PA, DAIL-GAN: mean ± std over 100 episodes).
pub fn paper(task: &str) -> Option<[(f64, f64); 3]> {
    match task {
        "pendulum-acrobot" => Some([(-63.18, 7.05), (-386.31, 49.20), (-83.31, 32.61)]),
        "pendulum-cartpole" => Some([(497.13, 28.56), (144.03, 89.09), (289.74, 171.21)]),
        "acrobot-cartpole" => Some([(497.13, 28.56), (93.05, 88.97), (153.86, 81.79)]),
        "door" => Some([(2449.06, 1175.25), (-65.19, 0.77), (-33.51, 8.87)]),
        "hammer" => Some([(17030.25, 4357.23), (-252.52, 4.91), (-78.84, 19.28)]),
        _ => None,
    }
}

/// `mean ± std`, `mean` when the std is unknown, `—` when both are.
fn cell(mean: f64, std: f64) -> String {
    match (mean.is_nan(), std.is_nan()) {
        (true, _) => "—".into(),
        (false, true) => format!("{mean:.2}"),
        _ => format!("{mean:.2} ± {std:.2}"),
    }
}

/// Mean success rate over seeds (in %), where the env reports one.
fn success(s: &[Summary]) -> Option<f64> {
    let rates: Vec<f64> = s.iter().filter_map(|x| x.eval_success_rate).collect();
    (!rates.is_empty() && rates.len() == s.len())
        .then(|| 100.0 * rates.iter().sum::<f64>() / rates.len() as f64)
}

/// Default tasks of the report.
pub const REPORT_TASKS: [&str; 4] = [
    "pendulum-acrobot",
    "pendulum-cartpole",
    "acrobot-cartpole",
    "acrobot-pendulum",
];

/// Pooled mean and std over seeds with equal episode counts.
fn pooled(s: &[Summary]) -> (f64, f64) {
    let n = s.len().max(1) as f64;
    let mean = s.iter().map(|x| x.eval_mean).sum::<f64>() / n;
    let second = s
        .iter()
        .map(|x| x.eval_std * x.eval_std + x.eval_mean * x.eval_mean)
        .sum::<f64>()
        / n;
    (mean, (second - mean * mean).max(0.0).sqrt())
}

fn run_dir(out: &Path, task: &str, m: &Method, seed: u64) -> PathBuf {
    out.join("runs").join(format!("{task}-{}-s{seed}", m.label))
}

/// `dail report`.
pub fn report(a: ReportArgs) -> Result<()> {
    let tasks: Vec<String> = if a.tasks.is_empty() {
        REPORT_TASKS.iter().map(|s| s.to_string()).collect()
    } else {
        a.tasks.clone()
    };
    let methods: Vec<Method> = if a.methods.is_empty() {
        METHODS.to_vec()
    } else {
        a.methods
            .iter()
            .map(|l| {
                METHODS
                    .iter()
                    .find(|m| m.label == l)
                    .cloned()
                    .with_context(|| {
                        format!(
                            "unknown method '{l}' (expected one of: {})",
                            METHODS.map(|m| m.label).join(", ")
                        )
                    })
            })
            .collect::<Result<_>>()?
    };
    for t in &tasks {
        dail_common::config::task(t)?;
    }
    std::fs::create_dir_all(&a.out).with_context(|| a.out.display().to_string())?;
    let mut results: BTreeMap<(String, &'static str), Vec<Summary>> = BTreeMap::new();
    let mut curves: BTreeMap<String, Vec<Group>> = BTreeMap::new();
    for task in &tasks {
        for m in &methods {
            let t = dail_common::config::task(task)?;
            if m.same_env_only && t.expert_env != t.learner_env {
                continue;
            }
            for seed in &a.seeds {
                let dir = run_dir(&a.out, task, m, *seed);
                if !dir.join(SUMMARY_FILE).is_file() {
                    if a.collect_only {
                        continue;
                    }
                    let _ = std::fs::remove_dir_all(&dir);
                    let cfg_path = a.out.join("configs").join(format!("{}.toml", m.label));
                    std::fs::create_dir_all(cfg_path.parent().expect("has parent"))?;
                    std::fs::write(&cfg_path, m.toml)?;
                    eprintln!("dail report: {task} {} seed {seed}", m.label);
                    crate::supervisor::train(TrainArgs {
                        task: Some(task.clone()),
                        algo: Some(m.algo.into()),
                        actors: Some(a.actors),
                        seed: Some(*seed),
                        config: Some(cfg_path),
                        out: Some(dir.clone()),
                        total_steps: None,
                        serial: false,
                        quiet: false,
                        dry_run: false,
                    })
                    .with_context(|| format!("{task} {} seed {seed}", m.label))?;
                }
                let s: Summary = read_json(&dir.join(SUMMARY_FILE))?;
                results.entry((task.clone(), m.label)).or_default().push(s);
                let run = RunData::load(&dir)?;
                let no_curve = ["charts/eval_return", "charts/episodic_return"]
                    .iter()
                    .all(|k| run.series(k).is_empty());
                if no_curve {
                    continue; // bc, random (offline), gama-pa (exploration only): no curve
                }
                let groups = curves.entry(task.clone()).or_default();
                match groups.iter_mut().find(|g| g.label == m.label) {
                    Some(g) => g.runs.push(run),
                    None => groups.push(Group {
                        label: m.label.to_string(),
                        runs: vec![run],
                    }),
                }
            }
        }
    }
    let mut plots = vec![];
    for (task, groups) in &curves {
        let name = format!("curves-{task}.png");
        crate::plot::curves(groups, task, &a.out.join(&name))?;
        plots.push((task.clone(), name));
    }
    let mut md = markdown(&tasks, &methods, &results, &a);
    if !plots.is_empty() {
        let _ = writeln!(
            md,
            "\nLearning curves: mean (line) and min–max (band) over seeds of the 20-episode \
             evaluations during training (left) and of the training episodes' return (right).\n"
        );
        for (task, name) in &plots {
            let _ = writeln!(md, "![{task}]({name})\n");
        }
    }
    std::fs::write(a.out.join("report.md"), &md)?;
    let mut rows = vec![];
    for ((task, label), runs) in &results {
        let (mean, std) = pooled(runs);
        rows.push(json!({
            "task": task, "method": label, "mean": mean, "std": std,
            "seeds": runs.iter().map(|r| r.seed).collect::<Vec<_>>(),
            "per_seed_mean": runs.iter().map(|r| r.eval_mean).collect::<Vec<_>>(),
            "success_rate": success(runs).map(|p| p / 100.0),
            "per_seed_success_rate": runs.iter().map(|r| r.eval_success_rate).collect::<Vec<_>>(),
            "episodes_per_seed": runs.first().map(|r| r.eval_episodes),
            "wall_seconds": runs.iter().map(|r| r.wall_seconds).collect::<Vec<_>>(),
            "env_steps": runs.iter().map(|r| r.env_steps_trained).collect::<Vec<_>>(),
            "paper": paper(task).map(|p| {
                let v = |(m, s): (f64, f64)| json!({"mean": (!m.is_nan()).then_some(m), "std": (!s.is_nan()).then_some(s)});
                json!({"trpo": v(p[0]), "gama_pa": v(p[1]), "dail_gan": v(p[2])})
            }),
        }));
    }
    std::fs::write(
        a.out.join("results.json"),
        serde_json::to_string_pretty(&json!({"results": rows}))? + "\n",
    )?;
    print!("{md}");
    Ok(())
}

fn markdown(
    tasks: &[String],
    methods: &[Method],
    results: &BTreeMap<(String, &'static str), Vec<Summary>>,
    a: &ReportArgs,
) -> String {
    let seeds: Vec<String> = a.seeds.iter().map(|s| s.to_string()).collect();
    let mut md = String::new();
    let _ = writeln!(
        md,
        "Mean ± std of the return over {} seeds × 100 deterministic episodes (learner domain).\n\
         Command: `dail report --seeds {} --actors {} --out {}{}`. Paper: Nguyen Duc et al. 2021, Table 3 \
         (Door, Hammer: Table 4).\n",
        a.seeds.len(),
        seeds.join(" "),
        a.actors,
        a.out.display(),
        if a.tasks.is_empty() { String::new() } else { format!(" --tasks {}", a.tasks.join(" ")) }
            + &if a.methods.is_empty() { String::new() } else { format!(" --methods {}", a.methods.join(" ")) },
    );
    let mut head = "| task | paper TRPO | paper GAMA-PA | paper DAIL-GAN |".to_string();
    let mut rule = "|---|---|---|---|".to_string();
    for m in methods {
        let _ = write!(head, " {} |", m.label);
        rule.push_str("---|");
    }
    let _ = writeln!(md, "{head}\n{rule}");
    for t in tasks {
        let mut row = format!("| {t} |");
        match paper(t) {
            Some(p) => {
                for (m, s) in p {
                    let _ = write!(row, " {} |", cell(m, s));
                }
            }
            None => row.push_str(" — | — | — |"),
        }
        for m in methods {
            match results.get(&(t.clone(), m.label)) {
                Some(runs) if !runs.is_empty() => {
                    let (mean, std) = pooled(runs);
                    let _ = write!(row, " {mean:.2} ± {std:.2} |");
                }
                _ => row.push_str(" — |"),
            }
        }
        let _ = writeln!(md, "{row}");
    }
    let with_success: Vec<&String> = tasks
        .iter()
        .filter(|t| {
            methods.iter().any(|m| {
                results
                    .get(&((*t).clone(), m.label))
                    .is_some_and(|r| success(r).is_some())
            })
        })
        .collect();
    if !with_success.is_empty() {
        let _ = writeln!(
            md,
            "\nSuccess rate (%, mean over seeds; an episode succeeds when the env's success flag \
             is set on more than 25 of its 200 steps, the D4RL rule):\n"
        );
        let head = head.replace(
            "paper TRPO | paper GAMA-PA | paper DAIL-GAN |",
            " — | — | — |",
        );
        let _ = writeln!(md, "{head}\n{rule}");
        for t in with_success {
            let mut row = format!("| {t} | — | — | — |");
            for m in methods {
                match results.get(&(t.clone(), m.label)).and_then(|r| success(r)) {
                    Some(p) => {
                        let _ = write!(row, " {p:.0} |");
                    }
                    None => row.push_str(" — |"),
                }
            }
            let _ = writeln!(md, "{row}");
        }
    }
    let _ = writeln!(
        md,
        "\nWall seconds per run (mean over seeds; training, learner start to stop):\n"
    );
    let wall_head = head.replace(
        "paper TRPO | paper GAMA-PA | paper DAIL-GAN |",
        " — | — | — |",
    );
    let _ = writeln!(md, "{wall_head}\n{rule}");
    for t in tasks {
        let mut row = format!("| {t} | | | |").replace("| | | |", "| — | — | — |");
        for m in methods {
            match results.get(&(t.clone(), m.label)) {
                Some(runs) if !runs.is_empty() => {
                    let w = runs.iter().map(|r| r.wall_seconds).sum::<f64>() / runs.len() as f64;
                    let _ = write!(row, " {w:.1} |");
                }
                _ => row.push_str(" — |"),
            }
        }
        let _ = writeln!(md, "{row}");
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_show_what_the_paper_gives() {
        assert_eq!(cell(1.0, 0.5), "1.00 ± 0.50");
        assert_eq!(cell(2449.0, f64::NAN), "2449.00");
        assert_eq!(cell(f64::NAN, f64::NAN), "—");
        assert_eq!(paper("door").unwrap()[1], (-65.19, 0.77));
        assert_eq!(paper("hammer").unwrap()[2], (-78.84, 19.28));
    }
}
