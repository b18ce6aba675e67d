//! `dail report`: runs (or collects) every (task, method, seed) and writes a markdown table like
//! the paper's Table 3, with the paper's numbers beside ours, plus `results.json` and one
//! learning-curve plot per task (`curves-<task>.png`: every method's mean and min–max band over
//! seeds). `dail report --collect-only` regenerates all of them from the finished runs.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use dail_learner::learner::CHECKPOINT_DIR;
use dail_learner::run_files::{read_json, Summary, CONFIG_FILE, SUMMARY_FILE};
use serde_json::json;

use crate::cli::{ReportArgs, ResumeArgs, TrainArgs};
use crate::margin;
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

/// The wrong-expert control of a method: its expert-domain demonstrations replaced by a
/// uniform-random policy's episodes (`demos/<env>-random.npz`).
const WRONG: &str = "[demos]\nwrong_expert = true\n";

/// GWIL with fused GW on the task's shared coordinates (`dmc-pendulum-cartpole`: the pole
/// angle), half GW, half feature cost: a user-given partial correspondence, not pure
/// cross-domain imitation.
const FUSED: &str = "[gwil]\nfused_alpha = 0.5\n";
/// Its wrong-expert control.
const FUSED_WRONG: &str = "[gwil]\nfused_alpha = 0.5\n[demos]\nwrong_expert = true\n";

/// The methods of the report, in column order.
pub const METHODS: [Method; 22] = [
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
        label: "dail-gan-tp",
        algo: "dail-gan-tp",
        toml: "",
        same_env_only: false,
    },
    Method {
        label: "gwil",
        algo: "gwil",
        toml: "",
        same_env_only: false,
    },
    Method {
        label: "gwil-fused",
        algo: "gwil",
        toml: FUSED,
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
        label: "dail-gan-wrong-expert",
        algo: "dail-gan",
        toml: WRONG,
        same_env_only: false,
    },
    Method {
        label: "dail-gan-tp-wrong-expert",
        algo: "dail-gan-tp",
        toml: WRONG,
        same_env_only: false,
    },
    Method {
        label: "gwil-wrong-expert",
        algo: "gwil",
        toml: WRONG,
        same_env_only: false,
    },
    Method {
        label: "gwil-fused-wrong-expert",
        algo: "gwil",
        toml: FUSED_WRONG,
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

/// The mark of a figure from runs that trained under the benchmark-only stop on the true
/// return (`run.benchmark_target_return`), and the note under each table that has one.
const BENCHMARK_MARK: &str = " ‡";
const BENCHMARK_NOTE: &str = "‡ Benchmark only: these runs could stop on the learner domain's \
    true return (`run.benchmark_target_return`, recorded in their `summary.json`); the figure \
    measures time to a threshold and is no result.";

/// One (task, method) cell of the report: what its tables show and its `results.json` row.
#[derive(Debug, Clone, PartialEq)]
struct Row {
    /// Pooled mean and std of the return over seeds.
    mean: f64,
    std: f64,
    /// Mean success rate over seeds, %, where the env reports one.
    success: Option<f64>,
    /// Mean wall seconds per run.
    wall: f64,
    /// Whether any of its runs used `run.benchmark_target_return`.
    benchmark: bool,
    /// The `results.json` row.
    json: serde_json::Value,
}

impl Row {
    /// The row of finished runs.
    fn from_runs(task: &str, label: &str, runs: &[Summary]) -> Self {
        let (mean, std) = pooled(runs);
        let wall = runs.iter().map(|r| r.wall_seconds).sum::<f64>() / runs.len().max(1) as f64;
        let json = json!({
            "task": task, "method": label, "mean": mean, "std": std,
            "seeds": runs.iter().map(|r| r.seed).collect::<Vec<_>>(),
            "per_seed_mean": runs.iter().map(|r| r.eval_mean).collect::<Vec<_>>(),
            "success_rate": success(runs).map(|p| p / 100.0),
            "per_seed_success_rate": runs.iter().map(|r| r.eval_success_rate).collect::<Vec<_>>(),
            "episodes_per_seed": runs.first().map(|r| r.eval_episodes),
            "wall_seconds": runs.iter().map(|r| r.wall_seconds).collect::<Vec<_>>(),
            "env_steps": runs.iter().map(|r| r.env_steps_trained).collect::<Vec<_>>(),
            "benchmark_target_return": runs.iter().map(|r| r.benchmark_target_return).collect::<Vec<_>>(),
            "paper": paper(task).map(|p| {
                let v = |(m, s): (f64, f64)| json!({"mean": (!m.is_nan()).then_some(m), "std": (!s.is_nan()).then_some(s)});
                json!({"trpo": v(p[0]), "gama_pa": v(p[1]), "dail_gan": v(p[2])})
            }),
        });
        Self {
            mean,
            std,
            success: success(runs),
            wall,
            benchmark: runs.iter().any(|r| r.benchmark_target_return.is_some()),
            json,
        }
    }

    /// A row kept from an earlier `results.json` (`--keep-others`); `None` if it lacks a field
    /// the tables show.
    fn from_json(v: &serde_json::Value) -> Option<Self> {
        let walls: Vec<f64> = v["wall_seconds"]
            .as_array()?
            .iter()
            .filter_map(serde_json::Value::as_f64)
            .collect();
        Some(Self {
            mean: v["mean"].as_f64()?,
            std: v["std"].as_f64()?,
            success: v["success_rate"].as_f64().map(|r| 100.0 * r),
            wall: walls.iter().sum::<f64>() / walls.len().max(1) as f64,
            // Rows written before the key existed come from runs that could not have it.
            benchmark: v["benchmark_target_return"]
                .as_array()
                .is_some_and(|b| b.iter().any(|x| !x.is_null())),
            json: v.clone(),
        })
    }

    /// The mark after each of this row's figures.
    fn mark(&self) -> &'static str {
        if self.benchmark {
            BENCHMARK_MARK
        } else {
            ""
        }
    }
}

/// The (task, method) rows of a report.
type Rows = BTreeMap<(String, String), Row>;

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

/// Whether `dir` holds a run that started and was cut off: its config and a checkpoint, no
/// summary.
fn interrupted(dir: &Path) -> bool {
    !dir.join(SUMMARY_FILE).is_file()
        && dir.join(CONFIG_FILE).is_file()
        && dail_common::checkpoint::list(&dir.join(CHECKPOINT_DIR)).is_ok_and(|l| !l.is_empty())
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
                if !dir.join(SUMMARY_FILE).is_file() && !a.collect_only && interrupted(&dir) {
                    // A run cut off (a crash, a stop) goes on from its newest checkpoint.
                    eprintln!(
                        "dail report: {task} {} seed {seed}: resuming the interrupted run",
                        m.label
                    );
                    crate::supervisor::resume(ResumeArgs {
                        run: dir.clone(),
                        actors: Some(a.actors),
                        total_steps: None,
                        serial: false,
                        quiet: false,
                    })
                    .with_context(|| format!("{task} {} seed {seed}: resuming", m.label))?;
                }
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
                        listen: None,
                        local_actors: None,
                        domain: None,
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
    let mut rows: Rows = results
        .iter()
        .map(|((task, label), runs)| {
            let row = Row::from_runs(task, label, runs);
            ((task.clone(), label.to_string()), row)
        })
        .collect();
    let mut commands = vec![];
    let (mut tasks, mut methods) = (tasks, methods);
    if a.keep_others {
        let (earlier, kept) = earlier_rows(&a.out)?;
        commands = earlier;
        for (key, row) in kept {
            rows.entry(key).or_insert(row);
        }
        for (t, _) in rows.keys() {
            if !tasks.contains(t) {
                tasks.push(t.clone());
            }
        }
        methods = METHODS
            .iter()
            .filter(|m| {
                methods.iter().any(|x| x.label == m.label) || rows.keys().any(|k| k.1 == m.label)
            })
            .cloned()
            .collect();
    }
    // A column without a single run (a method of the default list this report never ran)
    // would be all dashes.
    methods.retain(|m| rows.keys().any(|k| k.1 == m.label));
    let this = command(&a);
    if commands.last() != Some(&this) {
        commands.push(this);
    }
    let mut plots = vec![];
    if a.keep_others {
        // The plots already there stay as they are (their runs may be gone).
        let mut named: Vec<&String> = tasks.iter().collect();
        named.sort();
        for task in named {
            let name = format!("curves-{task}.png");
            if a.out.join(&name).is_file() {
                plots.push((task.clone(), name));
            }
        }
    } else {
        for (task, groups) in &curves {
            let name = format!("curves-{task}.png");
            crate::plot::curves(groups, task, &a.out.join(&name))?;
            plots.push((task.clone(), name));
        }
    }
    let mut md = markdown(&tasks, &methods, &rows, &commands);
    if !plots.is_empty() {
        let _ = writeln!(
            md,
            "\nLearning curves: mean (line) and min–max (band) over seeds of the 20-episode \
             evaluations during training (left) and of the training episodes' return (right).{}\n",
            if a.keep_others {
                " They were drawn by an earlier command: `--keep-others` does not redraw them, \
                 so they do not show the runs of the last command."
            } else {
                ""
            }
        );
        for (task, name) in &plots {
            let _ = writeln!(md, "![{task}]({name})\n");
        }
    }
    std::fs::write(a.out.join("report.md"), &md)?;
    let json_rows: Vec<&serde_json::Value> = rows.values().map(|r| &r.json).collect();
    std::fs::write(
        a.out.join("results.json"),
        serde_json::to_string_pretty(&json!({"commands": commands, "results": json_rows}))? + "\n",
    )?;
    print!("{md}");
    Ok(())
}

/// The command line of this `dail report` (as report.md quotes it).
fn command(a: &ReportArgs) -> String {
    let seeds: Vec<String> = a.seeds.iter().map(|s| s.to_string()).collect();
    let mut c = format!(
        "dail report --seeds {} --actors {} --out {}",
        seeds.join(" "),
        a.actors,
        a.out.display()
    );
    if !a.tasks.is_empty() {
        let _ = write!(c, " --tasks {}", a.tasks.join(" "));
    }
    if !a.methods.is_empty() {
        let _ = write!(c, " --methods {}", a.methods.join(" "));
    }
    if a.collect_only {
        c.push_str(" --collect-only");
    }
    if a.keep_others {
        c.push_str(" --keep-others");
    }
    c
}

/// The rows and commands of the `results.json` already in `out` (`--keep-others`). A file
/// written before commands were recorded there has its command in `report.md`'s first line.
fn earlier_rows(out: &Path) -> Result<(Vec<String>, Rows)> {
    let path = out.join("results.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("--keep-others: {}", path.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| path.display().to_string())?;
    let mut commands: Vec<String> = v["commands"]
        .as_array()
        .map(|c| {
            c.iter()
                .filter_map(|x| x.as_str().map(String::from))
                .collect()
        })
        .unwrap_or_default();
    if commands.is_empty() {
        let md = std::fs::read_to_string(out.join("report.md")).unwrap_or_default();
        if let Some(c) = md
            .split("Command: `")
            .nth(1)
            .and_then(|r| r.split('`').next())
        {
            commands.push(c.to_string());
        }
    }
    let mut rows = Rows::new();
    for r in v["results"].as_array().into_iter().flatten() {
        let (Some(task), Some(method)) = (r["task"].as_str(), r["method"].as_str()) else {
            continue;
        };
        let row = Row::from_json(r)
            .with_context(|| format!("{}: the row {task} {method}", path.display()))?;
        rows.insert((task.to_string(), method.to_string()), row);
    }
    Ok((commands, rows))
}

/// `report.md`: the return table (the paper's figures first), the success-rate table where an
/// env reports success, and the wall-time table; `commands` are the `dail report` invocations
/// the rows come from, the last one this.
fn markdown(tasks: &[String], methods: &[Method], rows: &Rows, commands: &[String]) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "Mean ± std of the return over seeds × 100 deterministic episodes each (learner domain).\n\
         Command: `{}`.{} Paper: Nguyen Duc et al. 2021, Table 3 (Door, Hammer: Table 4).\n",
        commands.first().map_or("", String::as_str),
        commands
            .iter()
            .skip(1)
            .map(|c| format!(" Then `{c}`, which reran its methods and kept the other rows."))
            .collect::<String>(),
    );
    let get = |t: &String, m: &Method| rows.get(&(t.clone(), m.label.to_string()));
    let mut head = "| task | paper TRPO | paper GAMA-PA | paper DAIL-GAN |".to_string();
    let mut rule = "|---|---|---|---|".to_string();
    for m in methods {
        let _ = write!(head, " {} |", m.label);
        rule.push_str("---|");
    }
    let mut benchmark = false;
    let _ = writeln!(md, "{head}\n{rule}");
    for t in tasks {
        let mut line = format!("| {t} |");
        match paper(t) {
            Some(p) => {
                for (m, s) in p {
                    let _ = write!(line, " {} |", cell(m, s));
                }
            }
            None => line.push_str(" — | — | — |"),
        }
        for m in methods {
            match get(t, m) {
                Some(r) => {
                    benchmark |= r.benchmark;
                    let _ = write!(line, " {:.2} ± {:.2}{} |", r.mean, r.std, r.mark());
                }
                None => line.push_str(" — |"),
            }
        }
        let _ = writeln!(md, "{line}");
    }
    if benchmark {
        let _ = writeln!(md, "\n{BENCHMARK_NOTE}");
    }
    let blank_head = head.replace(
        "paper TRPO | paper GAMA-PA | paper DAIL-GAN |",
        " — | — | — |",
    );
    let with_success: Vec<&String> = tasks
        .iter()
        .filter(|t| {
            methods
                .iter()
                .any(|m| get(t, m).is_some_and(|r| r.success.is_some()))
        })
        .collect();
    if !with_success.is_empty() {
        let _ = writeln!(
            md,
            "\nSuccess rate (%, mean over seeds; an episode succeeds when the env's success flag \
             is set on more than 25 of its 200 steps, the D4RL rule):\n"
        );
        let _ = writeln!(md, "{blank_head}\n{rule}");
        for t in with_success {
            let mut line = format!("| {t} | — | — | — |");
            for m in methods {
                match get(t, m).and_then(|r| Some((r.success?, r.mark()))) {
                    Some((p, mark)) => {
                        let _ = write!(line, " {p:.0}{mark} |");
                    }
                    None => line.push_str(" — |"),
                }
            }
            let _ = writeln!(md, "{line}");
        }
    }
    margins(&mut md, tasks, methods, rows);
    let _ = writeln!(
        md,
        "\nWall seconds per run (mean over seeds; training, learner start to stop):\n"
    );
    let _ = writeln!(md, "{blank_head}\n{rule}");
    for t in tasks {
        let mut line = format!("| {t} | — | — | — |");
        for m in methods {
            match get(t, m) {
                Some(r) => {
                    let _ = write!(line, " {:.1}{} |", r.wall, r.mark());
                }
                None => line.push_str(" — |"),
            }
        }
        let _ = writeln!(md, "{line}");
    }
    if benchmark {
        let _ = writeln!(md, "\n{BENCHMARK_NOTE}");
    }
    md
}

/// The row of `(task, label)`, else — for a control or TRPO, whose runs never read the
/// expert — the row of the learner environment's single-domain task (`dmc-cartpole` for
/// `dmc-pendulum-cartpole`): those runs train the same thing.
fn row_or_learner_domain<'a>(rows: &'a Rows, task: &str, label: &str) -> Option<&'a Row> {
    rows.get(&(task.to_string(), label.to_string()))
        .or_else(|| {
            let t = dail_common::config::task(task).ok()?;
            let single = dail_common::config::env_short_name(t.learner_env);
            (single != task && !margin::is_imitation(label))
                .then(|| rows.get(&(single.to_string(), label.to_string())))
                .flatten()
        })
}

/// The committed reports' `results.json`, compiled in: what [`reference_line`] compares a run with.
const COMMITTED: [(&str, &str); 3] = [
    (
        "reports/low-dim",
        include_str!("../../reports/low-dim/results.json"),
    ),
    (
        "reports/dmc",
        include_str!("../../reports/dmc/results.json"),
    ),
    (
        "reports/adroit",
        include_str!("../../reports/adroit/results.json"),
    ),
];

/// One line that puts a run's final evaluation beside the committed report's controls for
/// its task (the best of const ±1 and random, and same-domain TRPO, as the margin table takes
/// them) and gives the run's imitation margin; `None` for a task no committed report has.
pub fn reference_line(task: &str, eval_mean: f64) -> Option<String> {
    COMMITTED.iter().find_map(|(dir, text)| {
        let v: serde_json::Value = serde_json::from_str(text).ok()?;
        let rows: Rows = v["results"]
            .as_array()?
            .iter()
            .filter_map(|r| {
                let key = (
                    r["task"].as_str()?.to_string(),
                    r["method"].as_str()?.to_string(),
                );
                Some((key, Row::from_json(r)?))
            })
            .collect();
        let row = |label: &str| row_or_learner_domain(&rows, task, label);
        let controls: Vec<(&str, Option<f64>)> = margin::CONTROLS
            .iter()
            .map(|&c| (c, row(c).map(|r| r.mean)))
            .collect();
        let b = margin::Baselines::new(&controls, row("trpo").map(|r| r.mean))?;
        let (best, trpo) = (row(b.best_control.0)?, row("trpo")?);
        let margin = b.margin(eval_mean).map_or_else(
            || "no margin (TRPO does not beat the best control there)".to_string(),
            |m| format!("imitation margin of this run {m:.2}"),
        );
        Some(format!(
            "beside {dir} (5 seeds × 100 episodes): best control {} {:.2} ± {:.2}, same-domain \
             TRPO {:.2} ± {:.2}; {margin}",
            b.best_control.0, best.mean, best.std, trpo.mean, trpo.std
        ))
    })
}

/// The imitation-margin table: per task, each imitation method's
/// `(method − best control) / (same-domain TRPO − best control)` ([`margin`]), with the best
/// control and TRPO named.
fn margins(md: &mut String, tasks: &[String], methods: &[Method], rows: &Rows) {
    let imitation: Vec<&Method> = methods
        .iter()
        .filter(|m| margin::is_imitation(m.label))
        .collect();
    let mut lines = vec![];
    for t in tasks {
        let mean = |label: &str| row_or_learner_domain(rows, t, label).map(|r| r.mean);
        let controls: Vec<(&str, Option<f64>)> =
            margin::CONTROLS.iter().map(|&c| (c, mean(c))).collect();
        let Some(b) = margin::Baselines::new(&controls, mean("trpo")) else {
            continue;
        };
        let mut line = format!(
            "| {t} | {} {:.2} | {:.2} |",
            b.best_control.0, b.best_control.1, b.trpo
        );
        for m in &imitation {
            let Some(r) = rows.get(&(t.clone(), m.label.to_string())) else {
                line.push_str(" — |");
                continue;
            };
            // The method's own wrong-expert control joins the constant and random ones.
            let wrong = margin::wrong_expert_of(m.label);
            let mut own = controls.clone();
            own.push((&wrong, mean(&wrong)));
            let own = margin::Baselines::new(&own, mean("trpo")).expect("has b's controls");
            match own.margin(r.mean) {
                Some(x) => {
                    let by = if own.best_control.0 == wrong {
                        " (w)"
                    } else {
                        ""
                    };
                    let _ = write!(line, " {x:.2}{}{by} |", r.mark());
                }
                None => line.push_str(" no margin |"),
            }
        }
        lines.push(line);
    }
    if lines.is_empty() || imitation.is_empty() {
        return;
    }
    let _ = writeln!(
        md,
        "\nImitation margin: (method − best control) / (same-domain TRPO − best control), the \
         controls being {}; 0 is the best control's score, 1 TRPO's on the true reward. \
         \"no margin\": TRPO does not beat the best control there. A row without control or \
         TRPO runs of its own takes those of its learner environment's single-domain task. A \
         method's own wrong-expert control (the method fed a uniform-random policy's episodes, \
         column `<method>-wrong-expert`) is one of its controls where it has runs; \"(w)\": it \
         was the best one.\n",
        margin::CONTROLS.join(", ")
    );
    let mut head = "| task | best control | trpo |".to_string();
    let mut rule = "|---|---|---|".to_string();
    for m in &imitation {
        let _ = write!(head, " {} |", m.label);
        rule.push_str("---|");
    }
    let _ = writeln!(md, "{head}\n{rule}");
    for l in lines {
        let _ = writeln!(md, "{l}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run is put beside the committed report's controls of its task, the learner
    /// domain's single-domain rows standing in where the pair has none of its own.
    #[test]
    fn a_run_is_put_beside_its_tasks_controls() {
        let line = reference_line("dmc-pendulum-acrobot", 38.03).expect("reports/dmc has the task");
        assert!(line.contains("reports/dmc"), "{line}");
        assert!(line.contains("best control const+1 9.03"), "{line}");
        assert!(line.contains("TRPO 34.78"), "{line}");
        assert!(line.contains("imitation margin of this run 1.13"), "{line}");
        let line =
            reference_line("pendulum-cartpole", 500.0).expect("reports/low-dim has the task");
        assert!(line.contains("no margin"), "{line}");
        assert_eq!(reference_line("no-such-task", 0.0), None);
    }

    #[test]
    fn cells_show_what_the_paper_gives() {
        assert_eq!(cell(1.0, 0.5), "1.00 ± 0.50");
        assert_eq!(cell(2449.0, f64::NAN), "2449.00");
        assert_eq!(cell(f64::NAN, f64::NAN), "—");
    }

    /// A finished run's summary with the given evaluation (100 episodes).
    fn summary(seed: u64, mean: f64, std: f64, benchmark: Option<f64>) -> Summary {
        Summary {
            task: "cartpole".into(),
            algo: "gail".into(),
            seed,
            actors: 2,
            env_steps: 2048,
            env_steps_trained: 2048,
            wall_seconds: 1.0 + seed as f64,
            eval_mean: mean,
            eval_std: std,
            eval_episodes: 100,
            eval_success_rate: None,
            updates: 2,
            reached_target: false,
            benchmark_target_return: benchmark,
            env_steps_to_target: None,
            wall_seconds_to_target: None,
            stale_fragments: 0,
            rejected_fragments: 0,
            lost_fragments: 0,
            actor_joins: None,
            actors_dropped: None,
            weights_republished: None,
            incomplete_quotas: None,
            eval_requests_resent: None,
            lost_versions: None,
            learner_peak_rss_mib: None,
            final_eval_seconds: None,
        }
    }

    #[test]
    fn the_pooled_std_is_that_of_every_episode_together() {
        // Seed 0's episodes {1, 3} (mean 2, std 1), seed 1's {5, 7} (mean 6, std 1): all four
        // episodes have mean 4 and std √5.
        let (m, s) = pooled(&[summary(0, 2.0, 1.0, None), summary(1, 6.0, 1.0, None)]);
        assert!((m - 4.0).abs() < 1e-12, "{m}");
        assert!((s - 5f64.sqrt()).abs() < 1e-12, "{s}");
    }

    fn method(label: &str) -> Method {
        METHODS.iter().find(|m| m.label == label).unwrap().clone()
    }

    #[test]
    fn figures_of_benchmark_stopped_runs_are_labelled() {
        let mut rows = Rows::new();
        let plain = [summary(0, 500.0, 0.0, None), summary(1, 500.0, 0.0, None)];
        let bench = [
            summary(0, 480.0, 2.0, Some(475.0)),
            summary(1, 490.0, 2.0, None),
        ];
        let t = "cartpole".to_string();
        rows.insert(
            (t.clone(), "trpo".into()),
            Row::from_runs(&t, "trpo", &plain),
        );
        rows.insert(
            (t.clone(), "gail".into()),
            Row::from_runs(&t, "gail", &bench),
        );
        let methods = [method("trpo"), method("gail"), method("bc")];
        let md = markdown(
            std::slice::from_ref(&t),
            &methods,
            &rows,
            &["dail report X".into()],
        );
        assert!(
            md.contains("| cartpole | — | — | — | 500.00 ± 0.00 | 485.00 ± 5.39 ‡ | — |"),
            "the benchmark row is marked, the plain one is not, bc has no runs:\n{md}"
        );
        assert!(
            md.contains("| cartpole | — | — | — | 1.5 | 1.5 ‡ | — |"),
            "{md}"
        );
        assert_eq!(md.matches(BENCHMARK_NOTE).count(), 2, "{md}");
        assert!(md.contains("Command: `dail report X`."), "{md}");
        // Without a benchmark run there is neither mark nor note.
        rows.remove(&(t.clone(), "gail".into()));
        let md = markdown(&[t], &methods, &rows, &["dail report X".into()]);
        assert!(!md.contains('‡'), "{md}");
        let json = &rows.values().next().unwrap().json;
        assert_eq!(json["benchmark_target_return"], json!([null, null]));
    }

    /// The margin table: controls and TRPO of a cross-domain row come from its own runs, else
    /// from the learner env's single-domain row; a row where TRPO loses to a control has none.
    #[test]
    fn margins_are_measured_from_the_best_control() {
        let mut rows = Rows::new();
        let mut put = |t: &str, label: &str, mean: f64| {
            rows.insert(
                (t.to_string(), label.to_string()),
                Row::from_runs(t, label, &[summary(0, mean, 1.0, None)]),
            );
        };
        put("dmc-cartpole", "trpo", 830.0);
        put("dmc-cartpole", "const+1", 20.0);
        put("dmc-cartpole", "const-1", 25.0);
        put("dmc-cartpole", "random", 30.0);
        put("dmc-pendulum-cartpole", "dail-gan", 430.0);
        put("cartpole", "trpo", 498.0);
        put("cartpole", "const+1", 500.0);
        put("cartpole", "dail-gan", 499.0);
        let tasks: Vec<String> = ["dmc-pendulum-cartpole", "cartpole", "door"]
            .map(String::from)
            .to_vec();
        let methods = [
            method("trpo"),
            method("dail-gan"),
            method("gail"),
            method("const+1"),
        ];
        let md = markdown(&tasks, &methods, &rows, &["dail report X".into()]);
        assert!(
            md.contains("| task | best control | trpo | dail-gan | gail |"),
            "imitation methods only:\n{md}"
        );
        assert!(
            md.contains("| dmc-pendulum-cartpole | random 30.00 | 830.00 | 0.50 | — |"),
            "{md}"
        );
        assert!(
            md.contains("| cartpole | const+1 500.00 | 498.00 | no margin | — |"),
            "{md}"
        );
        assert!(!md.contains("| door | random"), "no runs, no row:\n{md}");
    }

    #[test]
    fn kept_rows_show_what_their_runs_showed() {
        let t = "cartpole".to_string();
        let runs = [
            summary(0, 480.0, 2.0, Some(475.0)),
            summary(1, 20.0, 9.0, None),
        ];
        let row = Row::from_runs(&t, "gail", &runs);
        let text = serde_json::to_string(&row.json).unwrap();
        let back = Row::from_json(&serde_json::from_str(&text).unwrap()).unwrap();
        assert_eq!(back, row);
        // A row of a results.json from before the key: no mark.
        let mut old = row.json.clone();
        old.as_object_mut()
            .unwrap()
            .remove("benchmark_target_return");
        assert!(!Row::from_json(&old).unwrap().benchmark);
    }

    #[test]
    fn keep_others_reads_the_earlier_rows_and_command() {
        let dir = std::env::temp_dir().join(format!("dail-report-keep-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let t = "cartpole".to_string();
        let row = Row::from_runs(&t, "bc", &[summary(0, 400.0, 3.0, None)]);
        // A results.json from before commands were recorded; report.md names its command.
        std::fs::write(
            dir.join("results.json"),
            json!({"results": [row.json.clone()]}).to_string(),
        )
        .unwrap();
        std::fs::write(
            dir.join("report.md"),
            "Mean ± std.\nCommand: `dail report --seeds 0 --actors 2 --out r`. Paper: x.\n",
        )
        .unwrap();
        let (commands, rows) = earlier_rows(&dir).unwrap();
        assert_eq!(commands, ["dail report --seeds 0 --actors 2 --out r"]);
        assert_eq!(rows.get(&(t, "bc".into())), Some(&row));
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(
            earlier_rows(&dir).is_err(),
            "no results.json to keep rows from"
        );
    }
}
