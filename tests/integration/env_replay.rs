//! `dail env replay` prints one JSON object per step, as specified.

use std::time::Duration;

use dail_tests::{run_dail, scratch, show};

#[test]
fn cartpole_replay_prints_json_steps_until_termination() {
    let dir = scratch("replay-cartpole");
    let acts = dir.join("a.txt");
    // Pushing right forever tips the pole over well before 200 steps.
    std::fs::write(&acts, "1\n".repeat(200)).unwrap();
    let out = run_dail(
        &[
            "env",
            "replay",
            "--env",
            "CartPole-v1",
            "--init-state",
            "[0.0, 0.0, 0.01, 0.0]",
            "--actions",
            acts.to_str().unwrap(),
        ],
        Duration::from_secs(60),
    );
    assert!(out.status.success(), "{}", show(&out));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let steps: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).expect("one JSON object per line"))
        .collect();
    assert!(
        steps.len() > 5 && steps.len() < 200,
        "{} steps",
        steps.len()
    );
    for s in &steps {
        assert_eq!(s["obs"].as_array().unwrap().len(), 4);
        assert_eq!(s["reward"].as_f64(), Some(1.0));
        assert!(s["truncated"].is_boolean());
    }
    let last = steps.last().unwrap();
    assert_eq!(last["terminated"], serde_json::Value::Bool(true));
    assert!(steps[..steps.len() - 1]
        .iter()
        .all(|s| s["terminated"] == false));
}

#[test]
fn pendulum_replay_runs_to_truncation() {
    let dir = scratch("replay-pendulum");
    let acts = dir.join("a.txt");
    std::fs::write(&acts, "[0.5]\n".repeat(250)).unwrap();
    let out = run_dail(
        &[
            "env",
            "replay",
            "--env",
            "Pendulum-v1",
            "--init-state",
            "[3.0, -0.5]",
            "--actions",
            acts.to_str().unwrap(),
        ],
        Duration::from_secs(60),
    );
    assert!(out.status.success(), "{}", show(&out));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 200, "Pendulum truncates at 200 steps");
    let last: serde_json::Value = serde_json::from_str(lines[199]).unwrap();
    assert_eq!(last["truncated"], serde_json::Value::Bool(true));
    assert_eq!(last["terminated"], serde_json::Value::Bool(false));
}
