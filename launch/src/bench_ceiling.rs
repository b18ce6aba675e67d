//! `dail bench`'s `learner/ceiling/<task>` (issue 18): the env steps per second one learner
//! can train on when its actors cost nothing, which is how many actors it can serve.
//!
//! Each measurement is a real run, `dail train --task <task> --algo const-reward --actors 2`,
//! whose actors step [`dail_actor::env::synthetic::Synthetic`] stand-ins (`[actor]
//! synthetic_env`: the task's shapes, no physics), so fragments arrive as fast as the learner
//! takes them, through the same processes, services, quotas and updates as training. The rate
//! is `env_steps_trained` over `wall_s` between the third and the last update's record
//! (start-up, the first batches and the final evaluation left out), with the value fit beside
//! the policy step (`overlap_value_fit = false`, the schedule before issue 18) and overlapped
//! with collection (`true`), alternated `REPS` times in one call so both see the same load.
//! Each line also gives the medians of the update's parts as the learner logs them, and the
//! CPU seconds of all the run's processes.
//!
//! A task whose value fit or CG iterations differ from the generic [`TrpoConfig::default`]
//! (Door since `1c410ae`: mjrl's 2 × 64-row fit and 10 iterations) gets a third schedule in
//! the same alternation: serial with the generic keys, the learner as it stood before issue
//! 18, and the ratio line adds the task's overlapped rate over that one (`over_generic_serial`).

use std::path::Path;

use anyhow::{bail, Context, Result};
use dail_common::config::TrpoConfig;
use serde_json::{json, Value};

/// Task shapes measured: Door (8,000 rows of 39 observations, 28 actions), a dm_control
/// swing-up (8,000 rows of 5 and 1), and the classic-control batch sizes (Pendulum 2,048,
/// CartPole 1,024 rows).
const TASKS: [&str; 4] = ["door", "dmc-cartpole", "pendulum", "cartpole"];
/// Updates per run; the rate is measured over all but the first two.
const UPDATES: u64 = 14;
/// Alternations of the two schedules.
const REPS: usize = 2;
/// Actor processes feeding the learner.
const ACTORS: usize = 2;

/// Runs the ceiling benchmark for every task whose line name `wanted` accepts.
pub fn run(wanted: &dyn Fn(&str) -> bool) -> Result<()> {
    for task in TASKS {
        let name = format!("learner/ceiling/{task}");
        if !wanted(&name) {
            continue;
        }
        let trpo = dail_common::config::Config::for_task(task)?.trpo;
        let rows = trpo.batch_steps;
        // The task's fit in both schedules, then the generic fit serially where the task's
        // is another.
        let mut modes = vec![Mode::task(false), Mode::task(true)];
        if let Some(keys) = generic_fit(&trpo) {
            modes.push(Mode {
                overlap: false,
                generic_keys: Some(keys),
                runs: vec![],
            });
        }
        let scratch = tempfile::tempdir().context("a scratch directory for the runs")?;
        for rep in 0..REPS {
            for (m, mode) in modes.iter_mut().enumerate() {
                let dir = scratch.path().join(format!("{m}-{rep}"));
                let keys = mode.generic_keys.as_deref().unwrap_or("");
                mode.runs
                    .push(one_run(task, rows, mode.overlap, keys, &dir)?);
            }
        }
        for mode in &modes {
            println!(
                "{}",
                json!({"bench": name, "rows_per_update": rows, "actors": ACTORS,
                       "overlap_value_fit": mode.overlap,
                       "fit": if mode.generic_keys.is_some() { "generic" } else { "task" },
                       "steps_per_s": mode.rates(), "runs": mode.runs})
            );
        }
        let over = |a: &Mode, b: &Mode| -> Vec<f64> {
            a.rates()
                .iter()
                .zip(b.rates())
                .map(|(a, b)| a / b)
                .collect()
        };
        let (serial, overlapped) = (&modes[0], &modes[1]);
        let mut ratios = json!({"bench": format!("{name}/ratio"),
                                "overlapped_over_serial": over(overlapped, serial)});
        if let Some(generic) = modes.iter().find(|m| m.generic_keys.is_some()) {
            ratios["over_generic_serial"] = json!(over(overlapped, generic));
        }
        println!("{ratios}");
    }
    Ok(())
}

/// One schedule of the alternation and the runs it measured.
struct Mode {
    /// `[trpo] overlap_value_fit`.
    overlap: bool,
    /// The generic fit's `[trpo]` lines ([`generic_fit`]); `None`: the task's own fit.
    generic_keys: Option<String>,
    /// Each repetition's line of [`one_run`].
    runs: Vec<Value>,
}

impl Mode {
    /// The task's own fit in schedule `overlap`.
    fn task(overlap: bool) -> Self {
        Self {
            overlap,
            generic_keys: None,
            runs: vec![],
        }
    }

    /// Each run's env steps trained per second.
    fn rates(&self) -> Vec<f64> {
        self.runs
            .iter()
            .map(|r| r["steps_per_s"].as_f64().unwrap_or(f64::NAN))
            .collect()
    }
}

/// The `[trpo]` lines that give `task`'s config the generic value fit and CG iterations of
/// [`TrpoConfig::default`], or `None` where it has them already.
fn generic_fit(task: &TrpoConfig) -> Option<String> {
    let g = TrpoConfig::default();
    let same = (task.vf_epochs, task.vf_minibatch, task.vf_lr, task.cg_iters)
        == (g.vf_epochs, g.vf_minibatch, g.vf_lr, g.cg_iters);
    (!same).then(|| {
        format!(
            "vf_epochs = {}\nvf_minibatch = {}\nvf_lr = {:e}\ncg_iters = {}\n",
            g.vf_epochs, g.vf_minibatch, g.vf_lr, g.cg_iters
        )
    })
}

/// One synthetic-actor run; its rate and the medians of its update parts.
/// `trpo_keys`: more `[trpo]` lines for the run's config (empty: the task's defaults).
pub(crate) fn one_run(
    task: &str,
    rows: usize,
    overlap: bool,
    trpo_keys: &str,
    dir: &Path,
) -> Result<Value> {
    std::fs::create_dir_all(dir)?;
    let cfg = dir.join("bench.toml");
    std::fs::write(
        &cfg,
        format!(
            "task = \"{task}\"\nalgo = \"const-reward\"\nactors = {ACTORS}\nseed = 0\n\
             [actor]\nsynthetic_env = true\n\
             [run]\ntotal_env_steps = {}\neval_every_steps = 0\nfinal_eval_episodes = 1\n\
             checkpoint_every_updates = 0\n\
             [trpo]\noverlap_value_fit = {overlap}\n{trpo_keys}",
            rows as u64 * UPDATES
        ),
    )?;
    let (out_dir, cpu_s) = train(&cfg, dir)?;
    let recs = records(&out_dir)?;
    let median = |k: &str| {
        let mut v: Vec<f64> = recs[2..].iter().filter_map(|r| r[k].as_f64()).collect();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied()
    };
    Ok(json!({
        "steps_per_s": steady_rate(&out_dir)?,
        "update_s": median("perf/update_s"),
        "value_fit_s": median("perf/value_fit_s"),
        "value_fit_wait_s": median("perf/value_fit_wait_s"),
        "cpu_s": cpu_s,
    }))
}

/// Runs `dail train --quiet --config cfg` into `dir/run` as a child process; that run dir and
/// the CPU seconds of all its processes.
pub(crate) fn train(cfg: &Path, dir: &Path) -> Result<(std::path::PathBuf, f64)> {
    let run = dir.join("run");
    let cpu_before = children_cpu_s();
    let out = std::process::Command::new(std::env::current_exe()?)
        .args(["train", "--quiet", "--config"])
        .arg(cfg)
        .arg("--out")
        .arg(&run)
        .output()
        .context("running dail train for a benchmark")?;
    if !out.status.success() {
        bail!(
            "the benchmark run of {} failed: {}",
            cfg.display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Ok((run, children_cpu_s() - cpu_before))
}

/// CPU seconds (user + system) of every child process this process has waited for, and of
/// the children they waited for: a `dail train` run's supervisor waits for its learner and
/// actors, so the difference across a run is the CPU time of the whole run.
fn children_cpu_s() -> f64 {
    // SAFETY: getrusage writes one `rusage` into the zeroed struct it is given.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut u) } != 0 {
        return f64::NAN;
    }
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    secs(u.ru_utime) + secs(u.ru_stime)
}

/// A run's update records (`metrics.jsonl`); at least four, or an error.
fn records(run: &Path) -> Result<Vec<Value>> {
    let text = std::fs::read_to_string(run.join("metrics.jsonl"))?;
    let recs: Vec<Value> = text
        .lines()
        .map(serde_json::from_str)
        .collect::<Result<_, _>>()?;
    if recs.len() < 4 {
        bail!(
            "{}: {} update records, too few to time",
            run.display(),
            recs.len()
        );
    }
    Ok(recs)
}

/// Env steps trained per second between a run's third and last update records: start-up,
/// the first batches and the final evaluation left out.
pub(crate) fn steady_rate(run: &Path) -> Result<f64> {
    let recs = records(run)?;
    let (a, b) = (&recs[2], &recs[recs.len() - 1]);
    let f = |r: &Value, k: &str| r[k].as_f64().unwrap_or(f64::NAN);
    Ok((f(b, "env_steps_trained") - f(a, "env_steps_trained")) / (f(b, "wall_s") - f(a, "wall_s")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use dail_common::config::Config;

    /// Door's fit is not the generic one, so its ceiling also runs the generic keys, which
    /// parse back into exactly the generic fit; CartPole's is the generic fit and runs none.
    #[test]
    fn only_a_task_with_its_own_fit_measures_the_generic_one_too() {
        let door = Config::for_task("door").unwrap().trpo;
        let keys = generic_fit(&door).expect("Door has mjrl's fit");
        let back: TrpoConfig = toml::from_str(&keys).unwrap();
        let g = TrpoConfig::default();
        assert_eq!(
            (back.vf_epochs, back.vf_minibatch, back.vf_lr, back.cg_iters),
            (g.vf_epochs, g.vf_minibatch, g.vf_lr, g.cg_iters)
        );
        assert_ne!(door.vf_epochs, g.vf_epochs);
        assert_eq!(
            generic_fit(&Config::for_task("cartpole").unwrap().trpo),
            None
        );
    }
}
