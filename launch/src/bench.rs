//! `dail bench`: throughput benchmarks (not timed tests). Prints one JSON object per line.
//!
//! - `env/<id>`: raw environment steps per second on one core (uniform random actions), for every
//!   id of `ENV_IDS` (the Adroit and dm_control tasks included), per second of wall time
//!   (`steps_per_s`) and of the thread's CPU time (`steps_per_cpu_s`, the per-core figure on a
//!   busy machine);
//! - `rollout/<id>`: an actor's collection loop without transport — K env copies plus the
//!   batched policy forward — steps per second on one core, for the envs that have a task;
//! - `nn/policy_act/…`, `gan/train/…`, `trpo/update/…`, `gw/…`: what the learner's parts cost
//!   ([`crate::bench_learner`]);
//! - `learner/ceiling/<task>`: env steps per second one learner trains on when its actors cost
//!   nothing, with and without the value fit overlapped ([`crate::bench_ceiling`]);
//! - `scaling/door`: the scaling model (steps/s for 1–64 actors from measured parts), checked
//!   against real 1- and 2-actor Door runs ([`crate::scaling`]; `--plot FILE` draws it);
//! - `transport/ingest`: transitions per second the learner receives over iceoryx2 from
//!   publisher processes that write rows straight into loaned samples;
//! - `transport/round_trip`: the learner publishes a weights sample (a CartPole policy's
//!   size), an actor process answers with one fragment carrying that version; the time from
//!   publishing to receiving the answer, through the same services and events a run uses;
//! - `link/round_trip`, `link/ingest`: the same two through the bridge between hosts, beside
//!   shared memory ([`crate::bench_link`]; feature `link`).

use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use dail_actor::env::{make_env, ENV_IDS};
use dail_common::config::Config;
use dail_common::normalizer::ObsNormalizer;
use dail_common::policy::Policy;
use dail_common::transport::{ActorPorts, Ipc, LearnerPorts, TransportSpec};
use dail_common::wire::{FragmentHeader, RowLayout, WeightsHeader, LAYOUT_VERSION};
use rand::{Rng, SeedableRng};
use serde_json::json;

use crate::cli::{BenchArgs, BenchPublisherArgs};

const OBS: usize = 4;
const ACT: usize = 1;

/// `dail bench`.
pub fn bench(a: BenchArgs) -> Result<()> {
    dail_common::nn::size_rayon_pool(a.threads);
    // As the learner's process does (`dail learner`), so the learner benches time its heap.
    dail_common::heap::keep_freed_memory();
    let secs = a.seconds;
    let wanted = |name: &str| a.only.as_deref().is_none_or(|o| name.contains(o));
    for id in ENV_IDS
        .into_iter()
        .filter(|id| wanted(&format!("env/{id}")))
    {
        let (sps, cpu_sps) = env_steps_per_s(id, secs)?;
        println!(
            "{}",
            json!({"bench": format!("env/{id}"), "steps_per_s": sps, "steps_per_cpu_s": cpu_sps})
        );
    }
    // The rollout benchmark needs a task (its policy configuration); envs without one are skipped.
    for id in ENV_IDS.into_iter().filter(|id| {
        dail_common::config::TASKS
            .iter()
            .any(|t| t.learner_env == *id)
            && wanted(&format!("rollout/{id}"))
    }) {
        let sps = rollout_steps_per_s(id, a.envs, secs)?;
        println!(
            "{}",
            json!({"bench": format!("rollout/{id}"), "envs": a.envs, "steps_per_s": sps})
        );
    }
    crate::bench_learner::run(secs, &wanted)?;
    crate::bench_ceiling::run(&wanted)?;
    crate::scaling::run(secs, &wanted, a.plot.as_deref())?;
    for p in [1usize, 2]
        .into_iter()
        .filter(|_| wanted("transport/ingest"))
    {
        let (rows, frags, lost) = ingest(p, a.envs, a.fragment_steps, secs)?;
        println!(
            "{}",
            json!({"bench": "transport/ingest", "publishers": p, "rows_per_fragment": a.envs * a.fragment_steps,
                   "transitions_per_s": rows, "fragments_per_s": frags, "lost_fragments": lost})
        );
    }
    crate::bench_link::run(secs, a.envs, a.fragment_steps, &wanted)?;
    if wanted("transport/round_trip") {
        let (rounds, median_us, p99_us) = round_trip(a.envs, a.fragment_steps, secs)?;
        println!(
            "{}",
            json!({"bench": "transport/round_trip", "weights_len": ROUND_TRIP_WEIGHTS,
                   "rows_per_fragment": a.envs * a.fragment_steps, "round_trips_per_s": rounds,
                   "median_us": median_us, "p99_us": p99_us})
        );
    }
    Ok(())
}

/// Weights payload of the round trip: a CartPole policy (4-64-64-2: 4,610 parameters) and
/// its observation normaliser (2 × 4).
pub(crate) const ROUND_TRIP_WEIGHTS: usize = 4_610 + 2 * OBS;

/// Weights → fragment round trips against an echoing actor process for `secs`; returns
/// (round trips/s, median µs, 99th percentile µs).
fn round_trip(k: usize, n: usize, secs: f64) -> Result<(f64, f64, f64)> {
    let run_id = format!("bench-rt-{}", std::process::id());
    round_trip_on(&bench_spec(&run_id, 2), None, k, n, secs)
}

/// The publisher's view of the services: the bench's own (`--run-id`), or a run directory's
/// (`--run`: another iceoryx2 domain, behind a bridge).
fn publisher_target(spec: &TransportSpec, run: Option<&std::path::Path>) -> Vec<String> {
    match run {
        Some(dir) => vec!["--run".into(), dir.display().to_string()],
        None => vec!["--run-id".into(), spec.run_id.clone()],
    }
}

/// [`round_trip`] on the services of `spec`, the echo actor on `publisher_run`'s (see
/// [`publisher_target`]).
pub(crate) fn round_trip_on(
    spec: &TransportSpec,
    publisher_run: Option<&std::path::Path>,
    k: usize,
    n: usize,
    secs: f64,
) -> Result<(f64, f64, f64)> {
    let ports = LearnerPorts::<Ipc>::new(spec, ROUND_TRIP_WEIGHTS)?;
    let exe = std::env::current_exe()?;
    let mut child = std::process::Command::new(&exe)
        .arg("bench-publisher")
        .args(publisher_target(spec, publisher_run))
        .args([
            "--id",
            "0",
            "--envs",
            &k.to_string(),
            "--fragment-steps",
            &n.to_string(),
            "--seconds",
            &(secs + 12.0).to_string(),
            "--echo",
        ])
        .spawn()
        .context("spawning bench echo actor")?;
    let publish = |version: u64| {
        let header = WeightsHeader {
            layout_version: LAYOUT_VERSION,
            policy_version: version,
            n_params: ROUND_TRIP_WEIGHTS as u32,
            ..WeightsHeader::default()
        };
        ports.publish_weights(header, ROUND_TRIP_WEIGHTS, |w| w.fill(version as f32))
    };
    // Waits for the fragment answering `version`, republishing it every 100 ms until one comes
    // (the first weights may go out before the actor has attached).
    let answer = |version: u64, deadline: Duration| -> Result<()> {
        let t0 = Instant::now();
        let mut last_publish = Instant::now();
        publish(version)?;
        loop {
            let mut got = false;
            ports.drain_fragments(|h, _| got |= h.seq == version)?;
            if got {
                return Ok(());
            }
            if t0.elapsed() > deadline {
                anyhow::bail!("no answer to weights version {version} within {deadline:?}");
            }
            if last_publish.elapsed() > Duration::from_millis(100) {
                publish(version)?;
                last_publish = Instant::now();
            }
            ports.wait(Duration::from_millis(100))?;
        }
    };
    let result = (|| {
        answer(0, Duration::from_secs(10))?;
        let mut times = Vec::new();
        let t0 = Instant::now();
        let mut version = 0;
        while t0.elapsed().as_secs_f64() < secs {
            version += 1;
            let t = Instant::now();
            answer(version, Duration::from_secs(5))?;
            times.push(t.elapsed().as_secs_f64() * 1e6);
        }
        let rate = times.len() as f64 / t0.elapsed().as_secs_f64();
        times.sort_by(f64::total_cmp);
        let q = |p: f64| times[((times.len() - 1) as f64 * p).round() as usize];
        Ok((rate, q(0.5), q(0.99)))
    })();
    let _ = child.kill();
    let _ = child.wait();
    result
}

/// CPU time this thread has used, in seconds (`CLOCK_THREAD_CPUTIME_ID`).
fn thread_cpu_seconds() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime only writes the timespec it is given.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// Steps per second of wall time and per second of this thread's CPU time (the second is the
/// per-core figure when other processes share the cores).
fn env_steps_per_s(id: &str, secs: f64) -> Result<(f64, f64)> {
    let mut env = make_env(id)?;
    let spec = env.spec().clone();
    let mut rng = rand::rngs::StdRng::seed_from_u64(0);
    let mut obs = vec![0.0f32; spec.obs_dim];
    let mut act = vec![0.0f32; spec.action_space.dim()];
    env.reset(&mut rng, &mut obs);
    let (mut steps, t0, cpu0) = (0u64, Instant::now(), thread_cpu_seconds());
    while t0.elapsed().as_secs_f64() < secs {
        for _ in 0..1_000 {
            match &spec.action_space {
                dail_actor::env::ActionSpace::Discrete(n) => act[0] = rng.gen_range(0..*n) as f32,
                dail_actor::env::ActionSpace::Box { low, high } => {
                    for (j, x) in act.iter_mut().enumerate() {
                        *x = rng.gen_range(low[j]..=high[j]);
                    }
                }
            }
            let s = env.step(&act, &mut obs)?;
            if s.terminated || s.truncated {
                env.reset(&mut rng, &mut obs);
            }
        }
        steps += 1_000;
    }
    let (wall, cpu) = (t0.elapsed().as_secs_f64(), thread_cpu_seconds() - cpu0);
    Ok((steps as f64 / wall, steps as f64 / cpu))
}

pub(crate) fn rollout_steps_per_s(id: &str, k: usize, secs: f64) -> Result<f64> {
    let task = dail_common::config::TASKS
        .iter()
        .find(|t| t.learner_env == id)
        .map(|t| t.name)
        .context("task of env")?;
    let cfg = Config::for_task(task)?;
    let mut envs: Vec<_> = (0..k).map(|_| make_env(id)).collect::<Result<_, _>>()?;
    let spec = envs[0].spec().clone();
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let policy = Policy::for_run(&cfg, &spec, &mut rng);
    let norm = ObsNormalizer::identity(spec.obs_dim);
    let od = spec.obs_dim;
    let ad = spec.action_space.dim();
    let mut obs = vec![0.0f32; k * od];
    let mut nobs = vec![0.0f32; k * od];
    let mut act = vec![0.0f32; k * ad];
    let mut logp = vec![0.0f32; k];
    for (e, env) in envs.iter_mut().enumerate() {
        env.reset(&mut rng, &mut obs[e * od..(e + 1) * od]);
    }
    let (mut steps, t0) = (0u64, Instant::now());
    while t0.elapsed().as_secs_f64() < secs {
        for _ in 0..256 {
            for e in 0..k {
                norm.apply(&obs[e * od..(e + 1) * od], &mut nobs[e * od..(e + 1) * od]);
            }
            policy.act(&nobs, k, false, &mut rng, &mut act, &mut logp);
            for (e, env) in envs.iter_mut().enumerate() {
                let o = &mut obs[e * od..(e + 1) * od];
                let s = env.step(&act[e * ad..(e + 1) * ad], o)?;
                if s.terminated || s.truncated {
                    env.reset(&mut rng, o);
                }
            }
        }
        steps += 256 * k as u64;
    }
    Ok(steps as f64 / t0.elapsed().as_secs_f64())
}

pub(crate) fn bench_spec(run_id: &str, max_actors: usize) -> TransportSpec {
    TransportSpec {
        run_id: run_id.to_string(),
        task: "bench".into(),
        obs_dim: OBS,
        act_dim: ACT,
        max_actors,
        domain: String::new(),
        fragment_queue: dail_common::transport::FRAGMENT_QUEUE,
    }
}

/// Receives from `publishers` child processes for `secs`; returns (rows/s, fragments/s, lost).
fn ingest(publishers: usize, k: usize, n: usize, secs: f64) -> Result<(f64, f64, u64)> {
    let run_id = format!("bench-{}-{publishers}", std::process::id());
    ingest_on(
        &bench_spec(&run_id, publishers.max(2)),
        None,
        publishers,
        k,
        n,
        secs,
    )
}

/// [`ingest`] on the services of `spec`, the publishers on `publisher_run`'s (see
/// [`publisher_target`]).
pub(crate) fn ingest_on(
    spec: &TransportSpec,
    publisher_run: Option<&std::path::Path>,
    publishers: usize,
    k: usize,
    n: usize,
    secs: f64,
) -> Result<(f64, f64, u64)> {
    let ports = LearnerPorts::<Ipc>::new(spec, 1)?;
    let exe = std::env::current_exe()?;
    let mut children = Vec::new();
    for i in 0..publishers {
        children.push(
            std::process::Command::new(&exe)
                .arg("bench-publisher")
                .args(publisher_target(spec, publisher_run))
                .args([
                    "--id",
                    &i.to_string(),
                    "--envs",
                    &k.to_string(),
                    "--fragment-steps",
                    &n.to_string(),
                    "--seconds",
                    &(secs + 2.0).to_string(),
                ])
                .spawn()
                .context("spawning bench publisher")?,
        );
    }
    // Warm-up: wait for the first fragment of every publisher.
    let l = RowLayout::new(OBS, ACT);
    let mut next_seq = vec![None::<u64>; publishers];
    let mut lost = 0u64;
    let mut checksum = 0.0f64;
    let mut count = |h: &FragmentHeader, rows: &[f32], rows_seen: &mut u64, frags: &mut u64| {
        let id = h.actor_id as usize;
        if let Some(e) = next_seq[id] {
            lost += h.seq.saturating_sub(e);
        }
        next_seq[id] = Some(h.seq + 1);
        // Read every row in place, as the learner does.
        for r in rows.chunks_exact(l.stride()) {
            checksum += f64::from(r[l.reward()]);
        }
        *rows_seen += u64::from(h.n_envs * h.n_steps);
        *frags += 1;
    };
    let t_start = Instant::now();
    let (mut warm_rows, mut warm_frags) = (0u64, 0u64);
    while warm_frags < publishers as u64 && t_start.elapsed() < Duration::from_secs(10) {
        ports.wait(Duration::from_millis(100))?;
        ports.drain_fragments(|h, r| count(h, r, &mut warm_rows, &mut warm_frags))?;
    }
    let (mut rows, mut frags) = (0u64, 0u64);
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < secs {
        ports.wait(Duration::from_millis(100))?;
        ports.drain_fragments(|h, r| count(h, r, &mut rows, &mut frags))?;
    }
    let dt = t0.elapsed().as_secs_f64();
    for mut c in children {
        let _ = c.kill();
        let _ = c.wait();
    }
    std::hint::black_box(checksum);
    Ok((rows as f64 / dt, frags as f64 / dt, lost))
}

/// `dail bench-publisher` (internal): publishes fragments as fast as it can, or in echo mode
/// answers each new weights version with one fragment.
pub fn publisher(a: BenchPublisherArgs) -> Result<()> {
    let spec = match (&a.run, &a.run_id) {
        (Some(dir), _) => {
            let (cfg, run_id) = crate::run_dir::load_run(dir)?;
            TransportSpec::for_run(&cfg, &run_id)?
        }
        (None, Some(id)) => bench_spec(id, 2),
        (None, None) => anyhow::bail!("bench-publisher needs --run or --run-id"),
    };
    let l = RowLayout::new(OBS, ACT);
    let len = a.envs * a.fragment_steps * l.stride();
    let ports = ActorPorts::<Ipc>::new(&spec, a.id, len)?;
    let header = |h: &mut FragmentHeader, seq: u64| {
        h.actor_id = a.id as u32;
        h.seq = seq;
        h.n_envs = a.envs as u32;
        h.n_steps = a.fragment_steps as u32;
        h.obs_dim = OBS as u32;
        h.act_dim = ACT as u32;
    };
    let t0 = Instant::now();
    if a.echo {
        let mut last = None;
        while t0.elapsed().as_secs_f64() < a.seconds {
            let mut version = None;
            ports.latest_weights(|h, _| version = Some(h.policy_version))?;
            match version {
                Some(v) if last != Some(v) => {
                    last = Some(v);
                    ports.send_fragment(len, |h, _| header(h, v))?;
                }
                _ => {
                    ports.wait(Duration::from_millis(100))?;
                }
            }
        }
        return Ok(());
    }
    let mut seq = 0u64;
    while t0.elapsed().as_secs_f64() < a.seconds {
        ports.send_fragment(len, |h, rows| {
            header(h, seq);
            for (i, r) in rows.chunks_exact_mut(l.stride()).enumerate() {
                r[l.reward()] = i as f32;
                r[l.obs()] = seq as f32;
            }
        })?;
        seq += 1;
    }
    Ok(())
}
