//! `dail bench --only link/`: the bridge between hosts beside shared memory, measured in one
//! call on two iceoryx2 domains of this machine with a bridge process each, Zenoh between them
//! on 127.0.0.1 (what a second host adds, less the network itself):
//!
//! - `link/round_trip`: the learner publishes a weights sample (a CartPole policy's size), an
//!   actor process in the other domain answers with one fragment (`--envs` × `--fragment-steps`
//!   rows) carrying that version; the time from publishing to receiving the answer, through
//!   both bridges, beside the same round trip in one domain;
//! - `link/ingest`: one publisher process in the other domain sends such fragments as fast as
//!   it can; the transitions per second that reach the learner and the fragments lost, beside
//!   one publisher in the learner's domain;
//! - `link/door`: real Door `const-reward` trainings, 2 actors on the learner's host against 1
//!   there and 1 on the other "host" (domain), alternated twice in one call: the steady env
//!   steps per second of each and their ratios.

use anyhow::Result;

/// Runs the `link/…` benchmarks `wanted` selects.
pub fn run(secs: f64, k: usize, n: usize, wanted: &dyn Fn(&str) -> bool) -> Result<()> {
    if !wanted("link/round_trip") && !wanted("link/ingest") && !wanted("link/door") {
        return Ok(());
    }
    if !cfg!(feature = "link") {
        let why = crate::bridge_role::NO_LINK;
        println!("{}", serde_json::json!({"bench": "link/", "skipped": why}));
        return Ok(());
    }
    linked::run(secs, k, n, wanted)
}

#[cfg(not(feature = "link"))]
mod linked {
    pub fn run(_: f64, _: usize, _: usize, _: &dyn Fn(&str) -> bool) -> anyhow::Result<()> {
        anyhow::bail!("{}", crate::bridge_role::NO_LINK)
    }
}

#[cfg(feature = "link")]
mod linked {
    use std::path::{Path, PathBuf};
    use std::time::{Duration, Instant};

    use anyhow::{bail, Context, Result};
    use dail_common::config::Config;
    use dail_common::transport::TransportSpec;
    use serde_json::json;

    use crate::bench::{bench_spec, ingest_on, round_trip_on, ROUND_TRIP_WEIGHTS};
    use crate::bridge_role::BRIDGE_READY_FILE;

    /// Two "hosts": run directories in two domains, a bridge process each.
    struct Hosts {
        _tmp: tempfile::TempDir,
        learner_dir: PathBuf,
        actor_dir: PathBuf,
        bridges: Vec<std::process::Child>,
    }

    impl Drop for Hosts {
        fn drop(&mut self) {
            for b in &mut self.bridges {
                // SAFETY: kill(2) on our own child.
                unsafe { libc::kill(b.id() as i32, libc::SIGTERM) };
                let _ = b.wait();
            }
        }
    }

    fn write_run(dir: &Path, cfg: &Config, run_id: &str) -> Result<()> {
        std::fs::create_dir_all(dir)?;
        std::fs::write(
            dir.join(dail_learner::run_files::CONFIG_FILE),
            cfg.to_toml(),
        )?;
        std::fs::write(dir.join(crate::run_dir::RUN_ID_FILE), format!("{run_id}\n"))?;
        Ok(())
    }

    fn start_hosts() -> Result<Hosts> {
        let tmp = tempfile::tempdir()?;
        let pid = std::process::id();
        let run_id = format!("bench-link-{pid}");
        let port = std::net::TcpListener::bind("127.0.0.1:0")?
            .local_addr()?
            .port();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let mut cfg = Config::for_task_algo("cartpole", "trpo")?;
        cfg.transport.domain = format!("benchA{pid}");
        cfg.transport.listen = endpoint.clone();
        let learner_dir = tmp.path().join("learner-host");
        write_run(&learner_dir, &cfg, &run_id)?;
        cfg.transport.domain = format!("benchB{pid}");
        cfg.transport.listen.clear();
        cfg.transport.connect = endpoint;
        let actor_dir = tmp.path().join("actor-host");
        write_run(&actor_dir, &cfg, &run_id)?;
        let exe = std::env::current_exe()?;
        let mut hosts = Hosts {
            _tmp: tmp,
            learner_dir,
            actor_dir,
            bridges: vec![],
        };
        for dir in [hosts.learner_dir.clone(), hosts.actor_dir.clone()] {
            let child = std::process::Command::new(&exe)
                .args(["bridge", "--run", &dir.display().to_string()])
                .env("RUST_LOG", "warn,zenoh::net::routing::hat=error")
                .spawn()
                .context("spawning a bridge")?;
            hosts.bridges.push(child);
            let t0 = Instant::now();
            while !dir.join(BRIDGE_READY_FILE).exists() {
                if t0.elapsed() > Duration::from_secs(30) {
                    bail!("the bridge of {} did not start", dir.display());
                }
                std::thread::sleep(Duration::from_millis(10));
            }
        }
        Ok(hosts)
    }

    pub fn run(secs: f64, k: usize, n: usize, wanted: &dyn Fn(&str) -> bool) -> Result<()> {
        if wanted("link/round_trip") || wanted("link/ingest") {
            transports(secs, k, n, wanted)?;
        }
        if wanted("link/door") {
            door()?;
        }
        Ok(())
    }

    /// Env steps per Door run.
    const DOOR_STEPS: u64 = 96_000;

    /// One Door `const-reward` training with `local` actors here and `remote` in another
    /// domain behind two bridges; its steady rate (third to last update).
    fn door_run(local: usize, remote: usize, dir: &Path) -> Result<f64> {
        std::fs::create_dir_all(dir)?;
        let cfg = dir.join("door.toml");
        std::fs::write(
            &cfg,
            format!(
                "task = \"door\"\nalgo = \"const-reward\"\nactors = {}\nseed = 0\n\
                 [run]\ntotal_env_steps = {DOOR_STEPS}\neval_every_steps = 0\n\
                 final_eval_episodes = 10\ncheckpoint_every_updates = 0\n",
                local + remote
            ),
        )?;
        if remote == 0 {
            let (run, _) = crate::bench_ceiling::train(&cfg, dir)?;
            return crate::bench_ceiling::steady_rate(&run);
        }
        let run = dir.join("run");
        let pid = std::process::id();
        let port = std::net::TcpListener::bind("127.0.0.1:0")?
            .local_addr()?
            .port();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let exe = std::env::current_exe()?;
        let mut learner = std::process::Command::new(&exe)
            .args(["train", "--quiet", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(&run)
            .args(["--listen", &endpoint, "--local-actors", &local.to_string()])
            .args(["--domain", &format!("doorA{pid}")])
            .stdout(std::process::Stdio::null())
            .spawn()
            .context("running dail train --listen")?;
        let t0 = Instant::now();
        while !run.join(BRIDGE_READY_FILE).exists() {
            if t0.elapsed() > Duration::from_secs(60) || learner.try_wait()?.is_some() {
                let _ = learner.kill();
                bail!("the learner host of the link/door run did not come up");
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let run_id = std::fs::read_to_string(run.join(crate::run_dir::RUN_ID_FILE))?;
        let actors = std::process::Command::new(&exe)
            .args([
                "actors",
                "--quiet",
                "--connect",
                &endpoint,
                "--run-id",
                run_id.trim(),
            ])
            .args([
                "--actors",
                &remote.to_string(),
                "--domain",
                &format!("doorB{pid}"),
            ])
            .arg("--out")
            .arg(dir.join("remote"))
            .status()
            .context("running dail actors")?;
        let trained = learner.wait()?;
        if !trained.success() || !actors.success() {
            bail!("the link/door run failed (learner host {trained}, actor host {actors})");
        }
        crate::bench_ceiling::steady_rate(&run)
    }

    /// `link/door`.
    fn door() -> Result<()> {
        let scratch = tempfile::tempdir()?;
        let (mut local, mut linked) = (vec![], vec![]);
        for rep in 0..2 {
            local.push(door_run(
                2,
                0,
                &scratch.path().join(format!("local-{rep}")),
            )?);
            linked.push(door_run(
                1,
                1,
                &scratch.path().join(format!("linked-{rep}")),
            )?);
        }
        let ratios: Vec<f64> = linked.iter().zip(&local).map(|(l, s)| l / s).collect();
        println!(
            "{}",
            json!({"bench": "link/door", "algo": "const-reward", "env_steps": DOOR_STEPS,
                   "two_local_steps_per_s": local, "one_local_one_remote_steps_per_s": linked,
                   "remote_over_local": ratios})
        );
        Ok(())
    }

    fn transports(secs: f64, k: usize, n: usize, wanted: &dyn Fn(&str) -> bool) -> Result<()> {
        let hosts = start_hosts()?;
        let (cfg, run_id) = crate::run_dir::load_run(&hosts.learner_dir)?;
        let linked = TransportSpec::for_run(&cfg, &run_id)?;
        // The same shapes (CartPole's) in one domain, as `transport/…` measures them.
        let local = bench_spec(&format!("{run_id}-shm"), 2);
        let rows = k * n;
        if wanted("link/round_trip") {
            let (shm_rate, shm_median, shm_p99) = round_trip_on(&local, None, k, n, secs)?;
            let (rate, median, p99) = round_trip_on(&linked, Some(&hosts.actor_dir), k, n, secs)?;
            println!(
                "{}",
                json!({"bench": "link/round_trip", "weights_len": ROUND_TRIP_WEIGHTS,
                       "rows_per_fragment": rows,
                       "link": {"round_trips_per_s": rate, "median_us": median, "p99_us": p99},
                       "shared_memory": {"round_trips_per_s": shm_rate, "median_us": shm_median,
                                         "p99_us": shm_p99},
                       "bridge_poll_us": cfg.transport.bridge_poll_us})
            );
        }
        if wanted("link/ingest") {
            let (shm_rows, shm_frags, shm_lost) = ingest_on(&local, None, 1, k, n, secs)?;
            let (rows_s, frags, lost) = ingest_on(&linked, Some(&hosts.actor_dir), 1, k, n, secs)?;
            println!(
                "{}",
                json!({"bench": "link/ingest", "publishers": 1, "rows_per_fragment": rows,
                       "link": {"transitions_per_s": rows_s, "fragments_per_s": frags,
                                "lost_fragments": lost},
                       "shared_memory": {"transitions_per_s": shm_rows,
                                         "fragments_per_s": shm_frags,
                                         "lost_fragments": shm_lost},
                       "fragment_queue": linked.fragment_queue})
            );
        }
        Ok(())
    }
}
