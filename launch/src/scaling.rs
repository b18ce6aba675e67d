//! `dail bench`'s `scaling/door` (issue 18): how many actors one learner can serve, predicted
//! from measured parts and checked against real runs.
//!
//! **The model.** One update of `B` rows: the learner computes the advantages (`t_adv`, with
//! the rewards), then the policy step (`t_p`) and the value fit (`t_f`) start side by side.
//! * Overlapped (`[trpo] overlap_value_fit = true`): the new policy is published after `t_p`;
//!   the `N` actors collect the next batch in `t_c(N)` while the fit goes on; the next update
//!   starts when both are done: `cycle = t_adv + max(t_p + t_c(N), t_f)`.
//! * Serial (`false`): the actors wait for both: `cycle = t_adv + max(t_p, t_f) + t_c(N)`.
//!
//! `t_c(N) = B / (N·r)`, `r` one actor's rate on one core (its env copies and batched policy,
//! the `rollout/` bench), while every actor has a core of its own. On `C` cores with
//! `N + 1 > C`, the actors and the overlapped fit share them:
//! `t_c = max(B / (N·r), (B / r + max(0, t_f − t_p)) / C)` (serial: `B / (min(N, C)·r)`).
//! Transport is left out: it is 0.1 % of an actor's time (BENCHMARKS.md).
//! Steps per second are `B / cycle`.
//!
//! **The parts** are measured here: `r` by the rollout loop of the task's learner env, and
//! `t_adv + t_p` (`perf/update_s`) and `t_f` (`perf/value_fit_s`) by ceiling runs
//! ([`crate::bench_ceiling`]) whose actors cost nothing: two of each schedule, alternated,
//! each part the mean of its two runs (one run of each let the serial schedule's update
//! come out shorter than the overlapped one's policy step on a drifting host, which no
//! schedule can do). **The check**: real Door runs
//! (`--algo const-reward`, the task defaults, 96,000 steps) with 1 and 2 actors, alternated
//! twice, in both schedules; their steady rate (between the third and the last update) beside
//! the prediction for this machine's cores. `--plot FILE` draws the curve for 1–64 actors.
//!
//! **The CPU bound.** A two-actor run on two cores keeps both busy, so it cannot beat
//! `cores × env steps / CPU seconds` of its processes (all its work: stepping, the policy,
//! transport, the learner's updates). That rate over the one-actor run's is the most two
//! actors could give over one here (`two_over_one_cpu_bound`), whatever the schedule.

use std::path::Path;

use anyhow::{Context, Result};
use plotters::prelude::*;
use serde_json::{json, Value};

/// The task modelled.
const TASK: &str = "door";
/// Env steps of each checking run.
const CHECK_STEPS: u64 = 96_000;

/// The measured parts of one update (seconds) and one actor's rate.
#[derive(Debug, Clone, Copy)]
pub struct Parts {
    /// Rows per update.
    pub rows: f64,
    /// One actor's env steps per second on one core.
    pub actor_rate: f64,
    /// Rewards and advantages plus the policy step (the overlapped run's `perf/update_s`).
    pub adv_and_policy: f64,
    /// The value fit (`perf/value_fit_s`).
    pub fit: f64,
    /// Rewards, advantages and both jobs side by side (the serial run's `perf/update_s`).
    pub serial_update: f64,
}

impl Parts {
    /// Predicted env steps per second with `n` actors on `cores` cores (`None`: a core per
    /// actor and two for the learner).
    pub fn steps_per_s(&self, n: usize, overlap: bool, cores: Option<usize>) -> f64 {
        let n = n as f64;
        let alone = self.rows / (n * self.actor_rate);
        // The policy step's share of `adv_and_policy` is what the fit runs beside.
        let behind = (self.serial_update - self.adv_and_policy).max(0.0);
        let cycle = if overlap {
            let t_c = match cores {
                Some(c) if n + 1.0 > c as f64 => {
                    alone.max((self.rows / self.actor_rate + behind) / c as f64)
                }
                _ => alone,
            };
            self.adv_and_policy.max(0.0) + t_c.max(behind)
        } else {
            let t_c = match cores {
                Some(c) => self.rows / (n.min(c as f64) * self.actor_rate),
                None => alone,
            };
            self.serial_update + t_c
        };
        self.rows / cycle
    }
}

/// Runs the scaling benchmark if `wanted` accepts its name; draws the curve into `plot`.
pub fn run(secs: f64, wanted: &dyn Fn(&str) -> bool, plot: Option<&Path>) -> Result<()> {
    let name = format!("scaling/{TASK}");
    if !wanted(&name) {
        return Ok(());
    }
    let cfg = dail_common::config::Config::for_task(TASK)?;
    let rows = cfg.trpo.batch_steps;
    let actor_rate =
        crate::bench::rollout_steps_per_s(cfg.env_id(), cfg.actor.envs_per_actor, secs)?;
    let scratch = tempfile::tempdir().context("a scratch directory for the runs")?;
    let ceiling = |overlap: bool, rep: usize| {
        crate::bench_ceiling::one_run(
            TASK,
            rows,
            overlap,
            "",
            &scratch.path().join(format!("c{overlap}-{rep}")),
        )
    };
    // Two runs of each schedule, alternated, so a host whose speed drifts weighs on both
    // alike; each part is the mean of its two runs' medians.
    let (mut serial, mut overlapped) = (vec![], vec![]);
    for rep in 0..2 {
        serial.push(ceiling(false, rep)?);
        overlapped.push(ceiling(true, rep)?);
    }
    let mean = |runs: &[Value], k: &str| -> Result<f64> {
        let mut sum = 0.0;
        for v in runs {
            sum += v[k].as_f64().context(format!("{k} missing"))?;
        }
        Ok(sum / runs.len() as f64)
    };
    let parts = Parts {
        rows: rows as f64,
        actor_rate,
        adv_and_policy: mean(&overlapped, "update_s")?,
        fit: mean(&overlapped, "value_fit_s")?,
        serial_update: mean(&serial, "update_s")?,
    };
    let cores = std::thread::available_parallelism().map_or(1, usize::from);
    let mut measured: Vec<DoorRun> = vec![];
    for rep in 0..2 {
        for overlap in [false, true] {
            for n in [1usize, 2] {
                let dir = scratch.path().join(format!("door-{n}-{overlap}-{rep}"));
                measured.push(door_run(n, overlap, &dir)?);
            }
        }
    }
    let runs = |n: usize, overlap: bool| {
        measured
            .iter()
            .filter(move |m| m.actors == n && m.overlap == overlap)
    };
    let pick = |n: usize, overlap: bool, whole: bool| -> Vec<f64> {
        runs(n, overlap)
            .map(|m| if whole { m.whole } else { m.steady })
            .collect()
    };
    for overlap in [false, true] {
        let curve: Vec<Value> = [1usize, 2, 4, 8, 16, 32, 64]
            .iter()
            .map(|&n| json!({"actors": n, "steps_per_s": parts.steps_per_s(n, overlap, None)}))
            .collect();
        let ratio = |whole: bool| -> Vec<f64> {
            pick(2, overlap, whole)
                .iter()
                .zip(pick(1, overlap, whole))
                .map(|(b, a)| b / a)
                .collect()
        };
        // The most two actors could give over one on these cores: the rate all cores give
        // doing nothing but the two-actor run's work (cores × env steps / its CPU seconds)
        // over the one-actor run's whole-run rate.
        let bound: Vec<f64> = runs(2, overlap)
            .zip(pick(1, overlap, true))
            .map(|(two, one)| cores as f64 * two.env_steps / two.cpu_s / one)
            .collect();
        println!(
            "{}",
            json!({
                "bench": name, "overlap_value_fit": overlap, "cores": cores,
                "parts": {"rows": parts.rows, "actor_steps_per_s": parts.actor_rate,
                          "adv_and_policy_s": parts.adv_and_policy, "value_fit_s": parts.fit,
                          "serial_update_s": parts.serial_update},
                "predicted_here": {"1": parts.steps_per_s(1, overlap, Some(cores)),
                                   "2": parts.steps_per_s(2, overlap, Some(cores))},
                "measured_steady": {"1": pick(1, overlap, false), "2": pick(2, overlap, false)},
                "measured_whole_run": {"1": pick(1, overlap, true), "2": pick(2, overlap, true)},
                "two_over_one_steady": ratio(false), "two_over_one_whole_run": ratio(true),
                "two_over_one_cpu_bound": bound,
                "predicted_core_per_actor": curve,
            })
        );
    }
    if let Some(out) = plot {
        draw(&parts, &measured, out)?;
    }
    Ok(())
}

/// What one checking run measured.
struct DoorRun {
    /// Actor processes.
    actors: usize,
    /// `[trpo] overlap_value_fit`.
    overlap: bool,
    /// Env steps per second between the third and the last update.
    steady: f64,
    /// Env steps over the learner's wall seconds, as `summary.json` gives them.
    whole: f64,
    /// Env steps of the run.
    env_steps: f64,
    /// CPU seconds (user + system) of all the run's processes.
    cpu_s: f64,
}

/// One real Door run with `actors` actor processes.
fn door_run(actors: usize, overlap: bool, dir: &Path) -> Result<DoorRun> {
    std::fs::create_dir_all(dir)?;
    let cfg = dir.join("door.toml");
    std::fs::write(
        &cfg,
        format!(
            "task = \"{TASK}\"\nalgo = \"const-reward\"\nactors = {actors}\nseed = 0\n\
             [run]\ntotal_env_steps = {CHECK_STEPS}\neval_every_steps = 0\nfinal_eval_episodes = 10\n\
             checkpoint_every_updates = 0\n[trpo]\noverlap_value_fit = {overlap}\n"
        ),
    )?;
    let (run, cpu_s) = crate::bench_ceiling::train(&cfg, dir)?;
    let steady = crate::bench_ceiling::steady_rate(&run)?;
    let s: Value = serde_json::from_str(&std::fs::read_to_string(run.join("summary.json"))?)?;
    let env_steps = s["env_steps"].as_f64().unwrap_or(f64::NAN);
    let whole = env_steps / s["wall_seconds"].as_f64().unwrap_or(f64::NAN);
    Ok(DoorRun {
        actors,
        overlap,
        steady,
        whole,
        env_steps,
        cpu_s,
    })
}

/// The predicted curves for 1–64 actors (a core each) in both schedules, and the measured
/// steady rates.
fn draw(parts: &Parts, measured: &[DoorRun], out: &Path) -> Result<()> {
    let ns: Vec<usize> = (1..=64).collect();
    let curve = |overlap| -> Vec<(f64, f64)> {
        ns.iter()
            .map(|&n| {
                (
                    (n as f64).log2(),
                    parts.steps_per_s(n, overlap, None) / 1000.0,
                )
            })
            .collect()
    };
    let (serial, over) = (curve(false), curve(true));
    let top = over
        .iter()
        .chain(&serial)
        .map(|p| p.1)
        .chain(measured.iter().map(|m| m.steady / 1000.0))
        .fold(0.0f64, f64::max)
        * 1.1;
    crate::plot::render(out, (960, 560), |buf| {
        crate::plot::register_font();
        let root = BitMapBackend::with_buffer(buf, (960, 560)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "Door: predicted env steps/s against actors (a core each), measured points on this machine",
                ("sans-serif", 17),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..6.0, 0.0..top)?;
        chart
            .configure_mesh()
            .x_desc("actors")
            .y_desc("thousand env steps / s")
            .x_label_formatter(&|x| format!("{:.0}", 2f64.powf(*x)))
            .x_labels(7)
            .label_style(("sans-serif", 14))
            .draw()?;
        for (pts, color, label) in [
            (
                over,
                crate::plot::PALETTE[0],
                "overlapped value fit (model)",
            ),
            (
                serial,
                crate::plot::PALETTE[1],
                "value fit before publishing (model)",
            ),
        ] {
            chart
                .draw_series(LineSeries::new(pts, color.stroke_width(2)))?
                .label(label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
        }
        for (overlap, color) in [
            (true, crate::plot::PALETTE[0]),
            (false, crate::plot::PALETTE[1]),
        ] {
            let pts = measured
                .iter()
                .filter(|m| m.overlap == overlap)
                .map(|m| ((m.actors as f64).log2(), m.steady / 1000.0));
            chart.draw_series(pts.map(|p| Circle::new(p, 5, color.filled())))?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()?;
        root.present()?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_model_hides_the_fit_behind_collection_only_when_collection_is_longer() {
        let p = Parts {
            rows: 8000.0,
            actor_rate: 4000.0,
            adv_and_policy: 0.1,
            fit: 0.3,
            serial_update: 0.3,
        };
        // One actor: 2 s of collection hide the fit; serial pays it on top.
        assert!((p.steps_per_s(1, true, None) - 8000.0 / 2.1).abs() < 1e-9);
        assert!((p.steps_per_s(1, false, None) - 8000.0 / 2.3).abs() < 1e-9);
        // Many actors: collection is shorter than the fit, which bounds the cycle.
        let many = p.steps_per_s(64, true, None);
        assert!((many - 8000.0 / (0.1 + 0.2)).abs() < 1e-6, "{many}");
        assert!(p.steps_per_s(64, false, None) < many);
        // Two actors on two cores share them with the fit.
        let shared = p.steps_per_s(2, true, Some(2));
        assert!(
            (shared - 8000.0 / (0.1 + (2.0 + 0.2) / 2.0)).abs() < 1e-9,
            "{shared}"
        );
    }
}
