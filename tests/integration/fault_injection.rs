//! Fault injection: SIGKILL the learner and actors of real runs at pseudo-random moments.
//! Every run must finish, every checkpoint must stay readable, no kill may lose more than one
//! checkpoint interval of progress, and CartPole TRPO must still end solved.

use std::time::{Duration, Instant};

use dail_common::checkpoint::Checkpoint;
use dail_tests::{read_json, scratch, spawn_dail, wait_child, write_config};

/// Env steps of each run (160 updates of 1,024).
const STEPS: u64 = 163_840;

struct Outcome {
    learner_kills: usize,
    actor_kills: usize,
    checkpoints_verified: usize,
    max_lost_updates: u64,
}

fn run_with_kills(name: &str, seed: u64, learner_kills: usize, actor_kills: usize) -> Outcome {
    let dir = scratch(name);
    let run = dir.join("run");
    // Long enough for all the kills (one every 0.25–0.9 s) with room to spare: a 1,024-step
    // CartPole update takes a few tens of milliseconds, so the run's length is mostly restarts.
    let cfg = write_config(&dir, &format!(
            "task = \"cartpole\"\nactors = 2\nseed = {seed}\n[run]\ntotal_env_steps = {STEPS}\nlearner_threads = 1\ntarget_return = 1000.0\neval_every_steps = 0\ncheckpoint_every_updates = 2\nkeep_checkpoints = 3\n[supervision]\nlearner_restarts = 50\nactor_restarts = 50\nbackoff_ms = 50\n"
        ));
    let mut child = spawn_dail(&[
        "train",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
    ]);
    let run_s = run.display().to_string();
    let (mut lk, mut ak) = (0, 0);
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let t0 = Instant::now();
    while lk < learner_kills || ak < actor_kills {
        assert!(
            t0.elapsed() < Duration::from_secs(600),
            "watchdog: kills did not finish in time"
        );
        if child.try_wait().unwrap().is_some() {
            break;
        }
        // xorshift: a pseudo-random pause of 250–900 ms between kills.
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        std::thread::sleep(Duration::from_millis(250 + x % 650));
        let target = if lk < learner_kills && (ak >= actor_kills || !x.is_multiple_of(3)) {
            format!("learner --run {run_s}")
        } else {
            format!("actor --run {run_s} --id {}", x % 2)
        };
        if let Some(&pid) = dail_tests::pids_with(&target).first() {
            // SAFETY: kill(2) on a pid of this test's own run.
            unsafe { libc::kill(pid, libc::SIGKILL) };
            if target.starts_with("learner") {
                lk += 1;
            } else {
                ak += 1;
            }
        }
    }
    let (status, stderr) = wait_child(
        &mut child,
        Duration::from_secs(600),
        "the run after the kills",
    );
    assert!(
        status.success(),
        "run failed after {lk} learner / {ak} actor kills:\n{stderr}"
    );
    assert!(
        lk >= learner_kills,
        "the run ended before all learner kills ({lk}):\n{stderr}"
    );

    // Every checkpoint left is readable.
    let mut verified = 0;
    for e in std::fs::read_dir(run.join("checkpoints"))
        .unwrap()
        .flatten()
    {
        let p = e.path();
        if p.extension().is_some_and(|x| x == "safetensors") {
            Checkpoint::read(&p, Some(("cartpole", "trpo")))
                .unwrap_or_else(|e| panic!("unreadable checkpoint {}: {e}", p.display()));
            verified += 1;
        }
    }
    assert!(verified > 0);
    // Progress lost per kill: the update numbers in metrics.jsonl restart from the checkpoint.
    let updates: Vec<u64> = dail_tests::update_numbers(&run);
    let mut max_lost = 0;
    for w in updates.windows(2) {
        if w[1] <= w[0] {
            max_lost = max_lost.max(w[0] + 1 - w[1]);
        }
    }
    assert!(
        max_lost <= 2,
        "a kill lost {max_lost} updates (> one checkpoint interval of 2): {updates:?}"
    );
    let s = read_json(&run.join("summary.json"));
    let mean = s["eval_mean"].as_f64().unwrap();
    assert!(
        mean >= 475.0,
        "CartPole TRPO ended at {mean} after the kills: {s}"
    );
    assert_eq!(s["env_steps_trained"], STEPS, "{s}");
    eprintln!(
        "{name}: {lk} learner kills, {ak} actor kills, {verified} checkpoints verified, max lost {max_lost} updates, eval {mean:.1}"
    );
    Outcome {
        learner_kills: lk,
        actor_kills: ak,
        checkpoints_verified: verified,
        max_lost_updates: max_lost,
    }
}

/// At least ten learner SIGKILLs across two runs, plus actor kills.
#[test]
fn sigkills_of_learner_and_actors_are_survived() {
    let a = run_with_kills("kills-a", 0, 5, 3);
    let b = run_with_kills("kills-b", 1, 5, 3);
    assert!(a.learner_kills + b.learner_kills >= 10);
    assert!(a.actor_kills + b.actor_kills >= 4);
    assert!(a.checkpoints_verified + b.checkpoints_verified >= 2);
    assert!(a.max_lost_updates.max(b.max_lost_updates) <= 2);
}
