//! Actor hosts beyond one machine (`dail train --listen`, `dail actors --connect`): two
//! iceoryx2 domains on this machine stand in for two hosts (they share no shared memory), the
//! bridges between them talk Zenoh over 127.0.0.1. Needs a `dail` built with the `link`
//! feature (scripts/test.sh builds it so).

use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::{Duration, Instant};

use dail_tests::{
    read_json, run_dail, scratch, show, spawn_dail_logged, wait_for_file, wait_logged, write_config,
};

/// A free TCP port on 127.0.0.1 (bound, then released for the learner host's bridge).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port on 127.0.0.1")
}

/// Pid in a `*.pid` file written by the bridge.
fn read_pid(path: &Path) -> i32 {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .trim()
        .parse()
        .expect("a pid")
}

/// Updates written to `metrics.jsonl` so far.
fn updates(run: &Path) -> usize {
    std::fs::read_to_string(run.join("metrics.jsonl")).map_or(0, |t| t.lines().count())
}

/// A learner host (its domain, listening) and an actor host (another domain, connecting).
struct TwoHosts {
    run: PathBuf,
    remote: PathBuf,
    learner: Child,
    learner_log: PathBuf,
    actors: Child,
    actors_log: PathBuf,
}

impl TwoHosts {
    /// `dail train` with `local` actors here and `dail actors` with `remote` actors on the
    /// second host; `cfg` is the run's config (`actors` = local + remote).
    fn start(name: &str, cfg: &str, local: usize, remote: usize) -> Self {
        let dir = scratch(name);
        let run = dir.join("run");
        let remote_dir = dir.join("remote");
        let cfg = write_config(&dir, cfg);
        let endpoint = format!("tcp/127.0.0.1:{}", free_port());
        let pid = std::process::id();
        let (domain_a, domain_b) = (format!("{name}-a{pid}"), format!("{name}-b{pid}"));
        let learner_log = dir.join("learner-host.log");
        let learner = spawn_dail_logged(
            &[
                "train",
                "--config",
                cfg.to_str().unwrap(),
                "--out",
                run.to_str().unwrap(),
                "--listen",
                &endpoint,
                "--local-actors",
                &local.to_string(),
                "--domain",
                &domain_a,
            ],
            &learner_log,
        );
        wait_for_file(
            &run.join("bridge.ready"),
            Duration::from_secs(60),
            "the learner host's bridge",
        );
        let run_id = std::fs::read_to_string(run.join("run_id")).unwrap();
        let actors_log = dir.join("actor-host.log");
        let actors = spawn_dail_logged(
            &[
                "actors",
                "--connect",
                &endpoint,
                "--run-id",
                run_id.trim(),
                "--actors",
                &remote.to_string(),
                "--domain",
                &domain_b,
                "--out",
                remote_dir.to_str().unwrap(),
            ],
            &actors_log,
        );
        TwoHosts {
            run,
            remote: remote_dir,
            learner,
            learner_log,
            actors,
            actors_log,
        }
    }

    /// Waits for both hosts to end; both must succeed. Returns the learner's summary.
    fn finish(mut self, watchdog: Duration) -> (serde_json::Value, String, String) {
        let (status, learner_log) = wait_logged(
            &mut self.learner,
            &self.learner_log,
            watchdog,
            "the learner host",
        );
        assert!(
            status.success(),
            "learner host failed ({status}):\n{learner_log}\nactor host:\n{}",
            std::fs::read_to_string(&self.actors_log).unwrap_or_default()
        );
        let (status, actors_log) = wait_logged(
            &mut self.actors,
            &self.actors_log,
            Duration::from_secs(60),
            "the actor host after the training ended",
        );
        assert!(
            status.success(),
            "actor host failed ({status}):\n{actors_log}\nlearner host:\n{learner_log}"
        );
        (
            read_json(&self.run.join("summary.json")),
            learner_log,
            actors_log,
        )
    }
}

/// CartPole TRPO, every actor on the second host: solved, with ids above the learner host's.
#[test]
fn cartpole_trains_with_every_actor_on_another_host() {
    const STEPS: u64 = 163_840;
    let hosts = TwoHosts::start(
        "link-remote",
        &format!(
            "task = \"cartpole\"\nactors = 2\nseed = 0\n[run]\ntotal_env_steps = {STEPS}\n\
             learner_threads = 1\ntarget_return = 1000.0\n"
        ),
        0,
        2,
    );
    let remote = hosts.remote.clone();
    let (s, learner_log, actors_log) = hosts.finish(Duration::from_secs(600));
    assert_eq!(s["env_steps_trained"], STEPS, "{s}");
    let mean = s["eval_mean"].as_f64().unwrap();
    assert!(
        mean >= 475.0,
        "CartPole TRPO with remote actors ended at {mean}: {s}\n{learner_log}"
    );
    // The history sample does not cross: the weights reached the remote actors republished.
    assert!(s["weights_republished"].as_u64().unwrap() >= 1, "{s}");
    assert!(s["actor_joins"].as_u64().unwrap() >= 2, "{s}");
    // Ids from the learner host, above every id it gives its own actors (max_actors 16).
    let ids = std::fs::read_to_string(remote.join("actor_ids")).unwrap();
    assert_eq!(ids.trim(), "16 2", "{ids}");
    assert!(actors_log.contains("the training ended"), "{actors_log}");
    eprintln!(
        "remote-only CartPole: eval {mean:.1}, lost {} stale {} fragments",
        s["lost_fragments"], s["stale_fragments"]
    );
}

/// Killing an actor host's bridge: its actors are dropped after the heartbeat timeout (1.5 s,
/// the bridge comes back after 3 s), training goes on with the local actor, the bridge is
/// restarted and they rejoin.
#[test]
fn a_killed_bridge_drops_its_actors_and_they_rejoin() {
    const STEPS: u64 = 409_600;
    let hosts = TwoHosts::start(
        "link-bkill",
        &format!(
            "task = \"cartpole\"\nactors = 2\nseed = 1\n[run]\ntotal_env_steps = {STEPS}\n\
             learner_threads = 1\ntarget_return = 1000.0\neval_every_steps = 0\n\
             [transport]\nheartbeat_timeout_ms = 1500\n\
             [supervision]\nbackoff_ms = 3000\n"
        ),
        1,
        1,
    );
    let t0 = Instant::now();
    while updates(&hosts.run) < 5 {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "no 5 updates within 2 minutes"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let pid = read_pid(&hosts.remote.join("bridge.pid"));
    // SAFETY: kill(2) on the pid of this test's own bridge process.
    unsafe { libc::kill(pid, libc::SIGKILL) };
    let killed_at = updates(&hosts.run);
    let run = hosts.run.clone();
    let (s, learner_log, actors_log) = hosts.finish(Duration::from_secs(600));
    assert!(actors_log.contains("bridge died"), "{actors_log}");
    assert!(
        learner_log.contains("treated as dead"),
        "the remote actor was not dropped:\n{learner_log}"
    );
    assert!(s["actors_dropped"].as_u64().unwrap() >= 1, "{s}");
    // Two joins at the start, one more when the restarted bridge brought the actor back.
    assert!(s["actor_joins"].as_u64().unwrap() >= 3, "{s}");
    assert!(updates(&run) > killed_at, "training stopped at the kill");
    // An actor that leaves mid-version leaves its share to the next batch's quota.
    assert!(s["env_steps_trained"].as_u64().unwrap() >= STEPS, "{s}");
    eprintln!(
        "bridge kill: joins {}, dropped {}, stale {} lost {} fragments, eval {}",
        s["actor_joins"],
        s["actors_dropped"],
        s["stale_fragments"],
        s["lost_fragments"],
        s["eval_mean"]
    );
}

/// Killing the learner: it restarts from its checkpoint and the actors on the other host
/// follow the new incarnation (epoch); the run ends solved.
#[test]
fn remote_actors_follow_a_restarted_learner() {
    const STEPS: u64 = 163_840;
    let hosts = TwoHosts::start(
        "link-lkill",
        &format!(
            "task = \"cartpole\"\nactors = 2\nseed = 2\n[run]\ntotal_env_steps = {STEPS}\n\
             learner_threads = 1\ntarget_return = 1000.0\ncheckpoint_every_updates = 2\n\
             [supervision]\nbackoff_ms = 50\n"
        ),
        0,
        2,
    );
    let run_s = hosts.run.display().to_string();
    let mut kills = 0;
    for at in [10, 40] {
        let t0 = Instant::now();
        while updates(&hosts.run) < at {
            assert!(
                t0.elapsed() < Duration::from_secs(180),
                "no {at} updates within 3 minutes"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        if let Some(&pid) = dail_tests::pids_with(&format!("learner --run {run_s}")).first() {
            // SAFETY: kill(2) on the learner of this test's own run.
            unsafe { libc::kill(pid, libc::SIGKILL) };
            kills += 1;
        }
        std::thread::sleep(Duration::from_millis(500));
    }
    let run = hosts.run.clone();
    let (s, learner_log, _) = hosts.finish(Duration::from_secs(600));
    assert_eq!(kills, 2);
    assert_eq!(
        learner_log.matches("learner died").count(),
        2,
        "{learner_log}"
    );
    // Update numbers restart from the checkpoints in metrics.jsonl.
    let nums: Vec<u64> = dail_tests::update_numbers(&run);
    assert!(
        nums.windows(2).filter(|w| w[1] <= w[0]).count() >= 1,
        "no restart from a checkpoint shows in {nums:?}"
    );
    // A quota closed short (a fragment lost across the restart) leaves its share to the
    // last batch, which may then end past the budget.
    assert!(s["env_steps_trained"].as_u64().unwrap() >= STEPS, "{s}");
    let mean = s["eval_mean"].as_f64().unwrap();
    assert!(mean >= 475.0, "ended at {mean} after the kills: {s}");
}

/// Without the link feature the commands say how to get it (a build with it: they work).
#[test]
fn the_bridge_commands_exist_in_this_build() {
    let out = run_dail(&["actors", "--help"], Duration::from_secs(30));
    assert!(out.status.success(), "{}", show(&out));
    let dir = scratch("link-nolink");
    let out = run_dail(
        &[
            "actors",
            "--connect",
            &format!("tcp/127.0.0.1:{}", free_port()),
            "--run-id",
            "nobody-here",
            "--actors",
            "1",
            "--wait-s",
            "1",
            "--out",
            dir.join("r").to_str().unwrap(),
        ],
        Duration::from_secs(60),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        !err.contains("built without the `link` feature"),
        "scripts/test.sh builds dail with --features link; this one lacks it: {err}"
    );
    assert!(err.contains("no answer from the learner host"), "{err}");
}

/// `dail bench --only link/`: both figures, through the bridges and in shared memory, from one
/// call, and real Door trainings with one actor behind the bridges against two local ones
/// (their ratio is a benchmark figure, BENCHMARKS.md, not asserted here).
#[test]
fn the_link_benchmarks_measure_both_transports() {
    let out = run_dail(
        &["bench", "--only", "link/", "--seconds", "1"],
        Duration::from_secs(600),
    );
    assert!(out.status.success(), "{}", show(&out));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let rt = lines
        .iter()
        .find(|l| l["bench"] == "link/round_trip")
        .unwrap_or_else(|| panic!("no link/round_trip line: {stdout}"));
    for side in ["link", "shared_memory"] {
        assert!(rt[side]["median_us"].as_f64().unwrap() > 0.0, "{rt}");
    }
    let ingest = lines
        .iter()
        .find(|l| l["bench"] == "link/ingest")
        .unwrap_or_else(|| panic!("no link/ingest line: {stdout}"));
    assert!(
        ingest["link"]["transitions_per_s"].as_f64().unwrap() > 0.0,
        "{ingest}"
    );
    let door = lines
        .iter()
        .find(|l| l["bench"] == "link/door")
        .unwrap_or_else(|| panic!("no link/door line: {stdout}"));
    let ratios = door["remote_over_local"].as_array().unwrap();
    assert_eq!(ratios.len(), 2, "{door}");
    assert!(ratios.iter().all(|r| r.as_f64().unwrap() > 0.0), "{door}");
}
