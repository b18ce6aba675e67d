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
//!   one publisher in the learner's domain.

use anyhow::Result;

/// Runs the `link/…` benchmarks `wanted` selects.
pub fn run(secs: f64, k: usize, n: usize, wanted: &dyn Fn(&str) -> bool) -> Result<()> {
    if !wanted("link/round_trip") && !wanted("link/ingest") {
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
