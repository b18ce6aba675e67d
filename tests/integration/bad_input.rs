//! Bad input gives a one-line error naming the problem and a non-zero exit, never a panic.

use std::time::Duration;

use dail_tests::{run_dail, scratch, show, write_config};

fn expect_error(args: &[&str], needle: &str) {
    let out = run_dail(args, Duration::from_secs(60));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "expected failure: {}", show(&out));
    assert!(
        !stderr.contains("panicked") && !stderr.contains("RUST_BACKTRACE"),
        "panic: {}",
        show(&out)
    );
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one line expected: {}", show(&out));
    assert!(
        lines[0].contains(needle),
        "error should name '{needle}': {}",
        show(&out)
    );
}

#[test]
fn unknown_task() {
    expect_error(&["train", "--task", "walker", "--algo", "trpo"], "walker");
}

#[test]
fn unknown_algo() {
    expect_error(&["train", "--task", "cartpole", "--algo", "ppo9"], "ppo9");
}

#[test]
fn zero_actors() {
    expect_error(&["train", "--task", "cartpole", "--actors", "0"], "actors");
}

#[test]
fn non_numeric_actors() {
    expect_error(
        &["train", "--task", "cartpole", "--actors", "two"],
        "--actors",
    );
}

#[test]
fn missing_config_file() {
    expect_error(
        &["train", "--config", "/nonexistent/dail.toml"],
        "/nonexistent/dail.toml",
    );
}

#[test]
fn unknown_config_key() {
    let dir = scratch("unknown-key");
    let cfg = write_config(&dir, "task = \"cartpole\"\n[trpo]\nmax_kll = 0.01\n");
    expect_error(&["train", "--config", cfg.to_str().unwrap()], "max_kll");
}

#[test]
fn wrong_value_type_in_config() {
    let dir = scratch("wrong-type");
    let cfg = write_config(
        &dir,
        "task = \"cartpole\"\n[trpo]\nbatch_steps = \"many\"\n",
    );
    expect_error(&["train", "--config", cfg.to_str().unwrap()], "batch_steps");
}

#[test]
fn missing_run_directory() {
    expect_error(
        &["eval", "--run", "/nonexistent/run", "--episodes", "3"],
        "/nonexistent/run",
    );
}

#[test]
fn wrong_length_init_state() {
    let dir = scratch("init-state");
    let acts = dir.join("a.txt");
    std::fs::write(&acts, "0\n1\n").unwrap();
    expect_error(
        &[
            "env",
            "replay",
            "--env",
            "CartPole-v1",
            "--init-state",
            "[0.0, 0.1]",
            "--actions",
            acts.to_str().unwrap(),
        ],
        "4",
    );
}

#[test]
fn unknown_env_id() {
    let dir = scratch("env-id");
    let acts = dir.join("a.txt");
    std::fs::write(&acts, "0\n").unwrap();
    expect_error(
        &[
            "env",
            "replay",
            "--env",
            "MountainCar-v0",
            "--init-state",
            "[0,0]",
            "--actions",
            acts.to_str().unwrap(),
        ],
        "MountainCar-v0",
    );
}

#[test]
fn missing_demos() {
    let dir = scratch("missing-demos");
    let cfg = write_config(&dir, "task = \"pendulum-cartpole\"\nalgo = \"dail-gan\"\n[demos]\nexpert = \"/nonexistent/pendulum.npz\"\n");
    let run = dir.join("run");
    expect_error(
        &[
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            run.to_str().unwrap(),
        ],
        "/nonexistent/pendulum.npz",
    );
}

#[test]
fn demos_of_the_wrong_dimensions() {
    // CartPole demos given as the expert (Pendulum) demonstrations.
    let dir = scratch("wrong-demos");
    let demos = format!("{}/../demos/cartpole.npz", env!("CARGO_MANIFEST_DIR"));
    let cfg = write_config(
        &dir,
        &format!(
            "task = \"pendulum-cartpole\"\nalgo = \"dail-gan\"\n[demos]\nexpert = \"{demos}\"\n"
        ),
    );
    let run = dir.join("run");
    expect_error(
        &[
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            run.to_str().unwrap(),
        ],
        "cartpole.npz",
    );
}

/// A damaged demo file (one value overwritten: the archive's checksum no longer matches).
/// NaN and Inf values inside a well-formed file are refused by `common::demos` (unit tests).
#[test]
fn damaged_demos_file() {
    let dir = scratch("nan-demos");
    let src = format!("{}/../demos/pendulum", env!("CARGO_MANIFEST_DIR"));
    let npz = dir.join("p.npz");
    let mut bytes = std::fs::read(format!("{src}.npz")).unwrap();
    // Overwrite the first observation value (after the npy header of `observations`) with NaN.
    let magic = b"\x93NUMPY";
    let at = bytes.windows(6).position(|w| w == magic).unwrap();
    let header_len = u16::from_le_bytes([bytes[at + 8], bytes[at + 9]]) as usize;
    let data = at + 10 + header_len;
    bytes[data..data + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    std::fs::write(&npz, bytes).unwrap();
    std::fs::copy(format!("{src}.json"), dir.join("p.json")).unwrap();
    let cfg = write_config(
        &dir,
        &format!(
            "task = \"pendulum-cartpole\"\nalgo = \"dail-gan\"\n[demos]\nexpert = \"{}\"\n",
            npz.display()
        ),
    );
    let run = dir.join("run");
    expect_error(
        &[
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            run.to_str().unwrap(),
        ],
        "p.npz",
    );
}

#[test]
fn out_of_range_config_value() {
    let dir = scratch("out-of-range");
    let cfg = write_config(&dir, "task = \"cartpole\"\n[trpo]\ngamma = 1.5\n");
    expect_error(&["train", "--config", cfg.to_str().unwrap()], "trpo.gamma");
}

/// A config file made for TRPO (`configs/cartpole.toml` sets CartPole's `target_return`) under
/// `--algo gail`: refused in one line that names the key and the algorithm, before any process
/// starts.
#[test]
fn a_target_return_for_an_imitation_method() {
    let cfg = format!("{}/../configs/cartpole.toml", env!("CARGO_MANIFEST_DIR"));
    let dir = scratch("gail-target-return");
    let run = dir.join("run");
    expect_error(
        &[
            "train",
            "--task",
            "cartpole",
            "--algo",
            "gail",
            "--config",
            &cfg,
            "--out",
            run.to_str().unwrap(),
        ],
        "`run.target_return` would stop `gail` on the learner domain's true return",
    );
    assert!(!run.exists(), "no run directory for a refused config");
}
