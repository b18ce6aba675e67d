//! `dail bench`'s learner-side benchmarks (issue 6): what one update costs, on synthetic data
//! of each task's shapes. Prints one JSON object per line, like [`crate::bench`].
//!
//! - `nn/policy_act/<task>`: the policy's batched forward plus action choice, at batch 1 and
//!   batch 256 — calls and rows per second;
//! - `gan/train/<task>`: one DAIL-GAN `train` call with one F/G and one D step on `minibatch`
//!   rows per domain (64 and 256) — milliseconds per call;
//! - `trpo/update/<task>`: one TRPO update (GAE, conjugate gradient with exact Fisher-vector
//!   products, line search, value fit) on a batch of the task's `trpo.batch_steps` rows —
//!   seconds per update;
//! - `gw/exact-1000`, `gw/entropic-1000`: one Gromov–Wasserstein coupling (issue 17, GWIL)
//!   between two random 2-D walks of 1000 steps, uniform weights, with POT's defaults (the
//!   entropic one at epsilon 1e-2 and 1e-1) — seconds for one coupling (wall, and the CPU
//!   time of all the process's threads), timed once whatever `--seconds` says. `scripts/gw_reference.py --bench 1000` times POT on the same walks.

use std::time::Instant;

use anyhow::Result;
use dail_actor::env::{env_spec, ActionSpace, EnvSpec};
use dail_common::config::Config;
use dail_common::normalizer::ObsNormalizer;
use dail_common::policy::Policy;
use dail_learner::algo::domain;
use dail_learner::dail_gan::{DailGan, Transitions};
use dail_learner::dense::Matrix;
use dail_learner::gromov;
use dail_learner::rollout::{Batch, Segment};
use dail_learner::trpo::{value_net, Trpo};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde_json::json;

/// Tasks benchmarked: one per learner env shape (low-dim discrete, low-dim continuous,
/// high-dim continuous).
const TASKS: [&str; 4] = [
    "pendulum-cartpole",
    "pendulum-acrobot",
    "acrobot-pendulum",
    "door",
];

/// Runs every learner benchmark whose name contains `only` (all without it), each for about
/// `secs` seconds.
pub fn run(secs: f64, wanted: &dyn Fn(&str) -> bool) -> Result<()> {
    for task in TASKS {
        let t = dail_common::config::task(task)?;
        let (expert, learner) = (env_spec(t.expert_env)?, env_spec(t.learner_env)?);
        let cfg = Config::for_task_algo(task, "dail-gan")?;
        let name = format!("nn/policy_act/{task}");
        if wanted(&name) {
            for batch in [1usize, 256] {
                let (calls, rows) = policy_act(&cfg, &learner, batch, secs);
                println!(
                    "{}",
                    json!({"bench": name, "batch": batch, "calls_per_s": calls, "rows_per_s": rows})
                );
            }
        }
        let name = format!("gan/train/{task}");
        if wanted(&name) {
            for minibatch in [64usize, 256] {
                let ms = gan_train(&cfg, &expert, &learner, minibatch, secs);
                println!(
                    "{}",
                    json!({"bench": name, "minibatch": minibatch, "ms_per_call": ms,
                           "fg_steps": 1, "d_steps": 1})
                );
            }
        }
        let name = format!("trpo/update/{task}");
        if wanted(&name) {
            let (s, rows) = trpo_update(&cfg, &learner, secs);
            println!(
                "{}",
                json!({"bench": name, "batch_rows": rows, "seconds_per_update": s})
            );
        }
    }
    gw(wanted)?;
    Ok(())
}

/// Steps of the walks the `gw/` benchmarks couple.
const GW_STEPS: usize = 1000;

/// The `gw/` benchmarks: one coupling each, timed once.
fn gw(wanted: &dyn Fn(&str) -> bool) -> Result<()> {
    let (exact, entropic) = (
        format!("gw/exact-{GW_STEPS}"),
        format!("gw/entropic-{GW_STEPS}"),
    );
    if !wanted(&exact) && !wanted(&entropic) {
        return Ok(());
    }
    let c1 = walk_distances(1, GW_STEPS);
    let c2 = walk_distances(2, GW_STEPS);
    let w = vec![1.0 / GW_STEPS as f64; GW_STEPS];
    let threads = rayon::current_num_threads();
    if wanted(&exact) {
        let (t0, cpu0) = (Instant::now(), process_cpu_seconds());
        let s = gromov::gromov_wasserstein(
            &c1,
            &c2,
            &w,
            &w,
            gromov::POT_EXACT_MAX_ITER,
            gromov::POT_EXACT_TOL,
            gromov::POT_EXACT_TOL,
        )?;
        println!(
            "{}",
            json!({"bench": exact, "threads": threads, "seconds": t0.elapsed().as_secs_f64(),
                   "cpu_seconds": process_cpu_seconds() - cpu0, "iterations": s.iterations,
                   "loss": s.loss})
        );
    }
    if wanted(&entropic) {
        for epsilon in [1e-2, 1e-1] {
            let (t0, cpu0) = (Instant::now(), process_cpu_seconds());
            let s = gromov::entropic_gromov_wasserstein(
                &c1,
                &c2,
                &w,
                &w,
                epsilon,
                gromov::POT_ENTROPIC_MAX_ITER,
                gromov::POT_ENTROPIC_TOL,
            )?;
            println!(
                "{}",
                json!({"bench": entropic, "epsilon": epsilon, "threads": threads,
                       "seconds": t0.elapsed().as_secs_f64(),
                       "cpu_seconds": process_cpu_seconds() - cpu0, "iterations": s.iterations,
                       "loss": s.loss})
            );
        }
    }
    Ok(())
}

/// CPU time of all this process's threads, in seconds (`CLOCK_PROCESS_CPUTIME_ID`).
fn process_cpu_seconds() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime only writes the timespec it is given.
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// The distance matrix, scaled to a maximum of 1, of a 2-D walk of `n` steps from 0 whose
/// coordinates step uniformly in `[-1, 1)`, drawn by splitmix64 from `seed` (the walk
/// `scripts/gw_reference.py`'s `walk` draws, so POT is timed on the same matrices).
fn walk_distances(seed: u64, n: usize) -> Matrix {
    let mut state = seed;
    let mut uniform = || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 * 2f64.powi(-53) * 2.0 - 1.0
    };
    let steps: Vec<[f64; 2]> = (0..n).map(|_| [uniform(), uniform()]).collect();
    let mut x = vec![[0.0f64; 2]; n];
    for t in 1..n {
        x[t] = [x[t - 1][0] + steps[t][0], x[t - 1][1] + steps[t][1]];
    }
    let d = Matrix::from_fn(n, n, |i, j| {
        let (dx, dy) = (x[i][0] - x[j][0], x[i][1] - x[j][1]);
        (dx * dx + dy * dy).sqrt()
    });
    let max = d.as_slice().iter().fold(0.0f64, |m, &v| m.max(v));
    d.map(|v| v / max)
}

/// Uniform random observations in `[-1, 1]` and valid actions, `n` rows.
fn synthetic_rows(spec: &EnvSpec, n: usize, rng: &mut StdRng) -> (Vec<f32>, Vec<f32>, Vec<u32>) {
    let obs = (0..n * spec.obs_dim)
        .map(|_| rng.gen_range(-1.0..1.0))
        .collect();
    let actions = match &spec.action_space {
        ActionSpace::Discrete(k) => (0..n).map(|_| rng.gen_range(0..*k) as f32).collect(),
        ActionSpace::Box { low, high } => (0..n * low.len())
            .map(|i| rng.gen_range(low[i % low.len()]..=high[i % low.len()]))
            .collect(),
    };
    let t = (0..n)
        .map(|i| (i % spec.max_episode_steps) as u32)
        .collect();
    (obs, actions, t)
}

/// Repeats `f` for about `secs` seconds (at least 3 times); returns seconds per call.
fn time_per_call(secs: f64, mut f: impl FnMut()) -> f64 {
    f(); // warm-up
    let (t0, mut calls) = (Instant::now(), 0u64);
    while calls < 3 || t0.elapsed().as_secs_f64() < secs {
        f();
        calls += 1;
    }
    t0.elapsed().as_secs_f64() / calls as f64
}

fn policy_act(cfg: &Config, spec: &EnvSpec, batch: usize, secs: f64) -> (f64, f64) {
    let mut rng = StdRng::seed_from_u64(2);
    let policy = Policy::for_run(cfg, spec, &mut rng);
    let (obs, _, _) = synthetic_rows(spec, batch, &mut rng);
    let mut act = vec![0.0f32; batch * spec.action_space.dim()];
    let mut logp = vec![0.0f32; batch];
    let s = time_per_call(secs, || {
        policy.act(&obs, batch, false, &mut rng, &mut act, &mut logp);
    });
    (1.0 / s, batch as f64 / s)
}

fn gan_train(
    cfg: &Config,
    expert: &EnvSpec,
    learner: &EnvSpec,
    minibatch: usize,
    secs: f64,
) -> f64 {
    let mut rng = StdRng::seed_from_u64(3);
    let mut gcfg = cfg.dail_gan.clone();
    gcfg.minibatch = minibatch;
    gcfg.fg_steps = 1;
    gcfg.d_steps = 1;
    let mut gan = DailGan::new(gcfg, domain(expert), domain(learner), &mut rng);
    let n = 4 * minibatch;
    let (eo, ea, et) = synthetic_rows(expert, n, &mut rng);
    let (lo, la, lt) = synthetic_rows(learner, n, &mut rng);
    let e = Transitions {
        obs: &eo,
        actions: &ea,
        t: &et,
        len: n,
    };
    let l = Transitions {
        obs: &lo,
        actions: &la,
        t: &lt,
        len: n,
    };
    1e3 * time_per_call(secs, || {
        gan.train(&e, &l, &mut rng);
    })
}

fn trpo_update(cfg: &Config, spec: &EnvSpec, secs: f64) -> (f64, usize) {
    let mut rng = StdRng::seed_from_u64(4);
    let n = cfg.trpo.batch_steps;
    let policy = Policy::for_run(cfg, spec, &mut rng);
    let od = spec.obs_dim;
    let ad = spec.action_space.dim();
    let value = value_net(cfg, od, &mut rng);
    let mut trpo = Trpo::new(policy, value, cfg.trpo.clone());
    let (obs, _, t) = synthetic_rows(spec, n + 1, &mut rng);
    let mut b = Batch::new(od, ad);
    b.obs.extend_from_slice(&obs[..n * od]);
    b.next_obs.extend_from_slice(&obs[od..]);
    b.actions.resize(n * ad, 0.0);
    b.actor_logp.resize(n, 0.0);
    trpo.policy.act(
        &b.obs,
        n,
        false,
        &mut rng,
        &mut b.actions,
        &mut b.actor_logp,
    );
    b.env_rewards = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
    b.episode_step.extend_from_slice(&t[..n]);
    let horizon = spec.max_episode_steps;
    b.terminated = (0..n).map(|_| false).collect();
    b.truncated = (0..n).map(|i| i % horizon == horizon - 1).collect();
    b.segments.push(Segment {
        start: 0,
        len: n,
        ..Segment::default()
    });
    let rewards = b.env_rewards.clone();
    let norm = ObsNormalizer::identity(od);
    // Each update changes the policy, so the batch's logp goes stale: that only changes the
    // ratio TRPO starts from, not the work of an update.
    let s = time_per_call(secs, || {
        trpo.update(&b, &rewards, &norm, &mut rng);
    });
    (s, n)
}
