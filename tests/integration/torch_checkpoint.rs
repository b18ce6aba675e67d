//! Checkpoints a PyTorch user can load: `scripts/checkpoint_reference.py` rebuilds the policy
//! from a checkpoint file with numpy and safetensors alone (the names and metadata the README's
//! torch snippet uses) and must print the same deterministic outputs and actions as `dail act`
//! for 10 observations, on a discrete (CartPole) and a continuous (Pendulum) task.
//!
//! The Python packages come from `scripts/setup_python.sh` (scripts/test.sh runs it); without
//! them the test fails and says so.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use dail_tests::{run_dail, scratch, show, write_config};

/// The repository root.
fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The venv's python, checked to import numpy and safetensors.
fn python() -> PathBuf {
    let py = repo().join(".venv/bin/python");
    let how = "run scripts/setup_python.sh (it installs the pinned numpy and safetensors of \
               scripts/requirements.txt from PyPI into .venv/; scripts/test.sh runs it)";
    assert!(
        py.is_file(),
        "{} is missing: the checkpoint reference needs Python with numpy and safetensors: {how}",
        py.display()
    );
    let out = Command::new(&py)
        .args(["-c", "import numpy, safetensors.numpy"])
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "{} cannot import numpy and safetensors ({}): {how}",
        py.display(),
        String::from_utf8_lossy(&out.stderr).trim()
    );
    py
}

/// A short serial run of `task` (4 updates of 1024 steps, a checkpoint every 2) with the
/// `[policy]` keys `policy`; returns the run directory.
fn trained(task: &str, policy: &str) -> PathBuf {
    let tag = if policy.is_empty() {
        "default"
    } else {
        "custom"
    };
    let dir = scratch(&format!("torch-{task}-{tag}"));
    let run = dir.join("run");
    let cfg = write_config(
        &dir,
        &format!(
            "task = \"{task}\"\nactors = 1\n[run]\ntotal_env_steps = 4096\n\
             target_return = 1000.0\neval_every_steps = 0\ncheckpoint_every_updates = 2\n\
             final_eval_episodes = 2\n[trpo]\nbatch_steps = 1024\n[policy]\n{policy}"
        ),
    );
    let out = run_dail(
        &[
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--serial",
            "--quiet",
            "--out",
            run.to_str().unwrap(),
        ],
        Duration::from_secs(300),
    );
    assert!(out.status.success(), "{}", show(&out));
    run
}

/// The JSON lines a command printed.
fn lines(stdout: &[u8]) -> Vec<serde_json::Value> {
    String::from_utf8_lossy(stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l}: {e}")))
        .collect()
}

fn dail_act(source: &str, path: &Path, obs: &str) -> Vec<serde_json::Value> {
    let out = run_dail(
        &["act", source, path.to_str().unwrap(), "--obs", obs],
        Duration::from_secs(60),
    );
    assert!(out.status.success(), "{}", show(&out));
    lines(&out.stdout)
}

fn numbers(v: &serde_json::Value) -> Vec<f64> {
    match v {
        serde_json::Value::Array(a) => a.iter().map(|x| x.as_f64().unwrap()).collect(),
        x => vec![x.as_f64().unwrap()],
    }
}

/// `dail act` and the numpy reference agree on a checkpoint of `task` for `obs` (10
/// observations); returns the outputs.
fn agree(task: &str, policy: &str, key: &str, obs: &str) -> Vec<Vec<f64>> {
    let py = python();
    let run = trained(task, policy);
    let ckpt = run.join("checkpoints/ckpt-00000004.safetensors");
    let ours = dail_act("--checkpoint", &ckpt, obs);
    assert_eq!(ours.len(), 10, "{ours:?}");
    // final_policy.json holds the same policy as the final checkpoint.
    assert_eq!(dail_act("--run", &run, obs), ours, "final_policy.json");

    let out = Command::new(&py)
        .arg(repo().join("scripts/checkpoint_reference.py"))
        .arg(&ckpt)
        .args(["--obs", obs])
        .output()
        .expect("run scripts/checkpoint_reference.py");
    assert!(
        out.status.success(),
        "checkpoint_reference.py: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let theirs = lines(&out.stdout);
    assert_eq!(theirs.len(), ours.len());
    let mut outputs = Vec::new();
    for (i, (a, b)) in ours.iter().zip(&theirs).enumerate() {
        // 1e-6, relative above 1: both compute in f32, in another order of sums.
        let close = |x: &[f64], y: &[f64]| {
            x.len() == y.len()
                && x.iter()
                    .zip(y)
                    .all(|(x, y)| (x - y).abs() <= 1e-6 * y.abs().max(1.0))
        };
        let (xa, xb) = (numbers(&a[key]), numbers(&b[key]));
        assert!(
            close(&xa, &xb),
            "{task} observation {i}: dail {a}, numpy {b}"
        );
        if key == "logits" {
            assert_eq!(a["action"], b["action"], "{task} observation {i}");
        } else {
            let (ya, yb) = (numbers(&a["action"]), numbers(&b["action"]));
            assert!(
                close(&ya, &yb),
                "{task} observation {i}: dail {a}, numpy {b}"
            );
        }
        outputs.push(xa);
    }
    // The observations matter: the policy is no constant (a broken normaliser or layer
    // would still have to match in every row).
    let spread = outputs
        .iter()
        .map(|o| o[0])
        .fold((f64::MAX, f64::MIN), |(lo, hi), x| (lo.min(x), hi.max(x)));
    assert!(spread.1 - spread.0 > 1e-3, "{task}: outputs {outputs:?}");
    outputs
}

#[test]
fn numpy_rebuilds_a_discrete_policy_from_its_checkpoint() {
    // CartPole: [x, x_dot, theta, theta_dot]; the last one far outside the normaliser's clip.
    let obs = "[[0, 0, 0, 0], [0.01, 0.2, -0.03, -0.3], [-0.5, -1.2, 0.1, 1.5], \
               [1.5, 0.8, -0.2, -2], [2.3, 2, 0.2, 3], [-2.3, -2, -0.2, -3], \
               [0.1, -0.1, 0.05, 0.4], [-0.05, 0.3, 0.01, -0.6], [0.7, 0.0, -0.1, 0.9], \
               [100, -50, 3, 400]]";
    let out = agree("cartpole", "", "logits", obs);
    assert!(out.iter().all(|o| o.len() == 2));
}

#[test]
fn numpy_rebuilds_a_continuous_policy_from_its_checkpoint() {
    // Pendulum: [cos θ, sin θ, θ_dot]; the last one far outside the normaliser's clip.
    let out = agree("pendulum", "", "mean", PENDULUM_OBS);
    assert!(out.iter().all(|o| o.len() == 1));
}

const PENDULUM_OBS: &str = "[[1, 0, 0], [0, 1, 0.5], [-1, 0, 8], [0.3, -0.95, -8], \
    [0.6, 0.8, 2], [-0.8, 0.6, -3], [0.995, 0.0998, -0.5], [-0.1, -0.995, 4], [0.7, -0.7, 0], \
    [0.5, 0.5, 1000]]";

/// Without the normaliser the policy takes raw observations (and `final_policy.json` stores the
/// identity's infinite clip as `null`).
#[test]
fn numpy_rebuilds_a_policy_without_normaliser() {
    agree("pendulum", "normalize_obs = false\n", "mean", PENDULUM_OBS);
}
