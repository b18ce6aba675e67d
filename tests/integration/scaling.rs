//! Live scaling: actors join and leave a running training (2 → 4 → 1) and the learner adapts
//! without restarting.

use std::time::{Duration, Instant};

use dail_tests::{read_json, run_dail, scratch, show, spawn_dail, wait_child, write_config};

fn live_actors(metrics: &str) -> Vec<u64> {
    metrics
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .map(|r| r["transport/live_actors"].as_u64().unwrap())
        .collect()
}

fn wait_until(what: &str, mut cond: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !cond() {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "watchdog: waited too long for {what}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn scale_two_to_four_to_one_while_training() {
    let dir = scratch("scaling");
    let run = dir.join("run");
    let cfg = write_config(&dir, "task = \"pendulum\"\nactors = 2\n[run]\ntotal_env_steps = 40960\ntarget_return = 1000.0\neval_every_steps = 0\n[trpo]\nbatch_steps = 512\n");
    let mut child = spawn_dail(&[
        "train",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
    ]);
    let metrics = run.join("metrics.jsonl");
    let read = || std::fs::read_to_string(&metrics).unwrap_or_default();
    wait_until("3 updates with 2 actors", || {
        live_actors(&read()).len() >= 3
    });
    let r = run.to_str().unwrap();
    let out = run_dail(
        &["scale", "--run", r, "--actors", "4"],
        Duration::from_secs(30),
    );
    assert!(out.status.success(), "{}", show(&out));
    wait_until("an update with 4 live actors", || {
        live_actors(&read()).contains(&4)
    });
    let out = run_dail(
        &["scale", "--run", r, "--actors", "1"],
        Duration::from_secs(30),
    );
    assert!(out.status.success(), "{}", show(&out));
    wait_until("an update with 1 live actor", || {
        live_actors(&read())
            .iter()
            .skip_while(|&&n| n != 4)
            .any(|&n| n == 1)
    });
    let (status, stderr) = wait_child(&mut child, Duration::from_secs(300), "the scaled run");
    assert!(status.success(), "{stderr}");
    assert!(
        stderr.contains("scaling from 2 to 4") && stderr.contains("scaling from 4 to 1"),
        "{stderr}"
    );
    let seq = live_actors(&read());
    let first4 = seq.iter().position(|&n| n == 4).unwrap();
    assert!(seq[..first4].contains(&2), "{seq:?}");
    assert!(seq[first4..].contains(&1), "{seq:?}");
    let s = read_json(&run.join("summary.json"));
    assert!(s["env_steps_trained"].as_u64().unwrap() >= 40960, "{s}");
    // A fragment in flight when its version completes without it (an actor that joined after
    // the quota was split, or one that is leaving) reaches the learner after the update: it is
    // dropped and counted, never trained on. With 512-step updates a few milliseconds apart this
    // can happen once per actor that joined or left (2 + 3 here), and at no other time.
    let stale = s["stale_fragments"].as_u64().unwrap();
    eprintln!("scaling: {stale} stale fragments");
    assert!(stale <= 5, "{stale} stale fragments: {s}");
}

/// `dail scale` on a run that is not training is a one-line error.
#[test]
fn scale_needs_a_running_training() {
    let out = run_dail(
        &["scale", "--run", "/nonexistent/run", "--actors", "2"],
        Duration::from_secs(30),
    );
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("/nonexistent/run") && stderr.lines().count() == 1,
        "{stderr}"
    );
}
