//! Damaged and foreign checkpoints: `dail resume` recovers from the newest valid one or stops
//! with a one-line error naming the file — never a panic, never silent training.

use std::path::{Path, PathBuf};
use std::time::Duration;

use dail_tests::{run_dail, scratch, show, train_ok, write_config};

/// A finished CartPole run with checkpoints at updates 2 and 4.
fn trained_run(name: &str, task: &str) -> PathBuf {
    let dir = scratch(name);
    let run = dir.join("run");
    let cfg = write_config(&dir, &format!("task = \"{task}\"\nactors = 1\n[run]\ntotal_env_steps = 4096\ntarget_return = 1000.0\neval_every_steps = 0\ncheckpoint_every_updates = 2\n[trpo]\nbatch_steps = 1024\n"));
    train_ok(&cfg, &run, Duration::from_secs(300));
    run
}

fn ckpt(run: &Path, update: u64) -> PathBuf {
    run.join("checkpoints")
        .join(format!("ckpt-{update:08}.safetensors"))
}

fn resume(run: &Path) -> std::process::Output {
    run_dail(
        &[
            "resume",
            "--run",
            run.to_str().unwrap(),
            "--total-steps",
            "6144",
        ],
        Duration::from_secs(300),
    )
}

fn assert_one_line_error(out: &std::process::Output, needles: &[&str]) {
    assert!(!out.status.success(), "expected failure: {}", show(out));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{}", show(out));
    let last = stderr
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("");
    assert!(last.starts_with("error: "), "{}", show(out));
    for n in needles {
        assert!(last.contains(n), "error should name '{n}': {last}");
    }
}

#[test]
fn truncated_newest_checkpoint_is_skipped_and_the_previous_one_used() {
    let run = trained_run("ckpt-truncated", "cartpole");
    let p = ckpt(&run, 4);
    let bytes = std::fs::read(&p).unwrap();
    std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
    let out = resume(&run);
    assert!(out.status.success(), "{}", show(&out));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("skipped a damaged checkpoint") && stderr.contains("ckpt-00000004"),
        "{stderr}"
    );
    assert!(
        stderr.contains("resumed from") && stderr.contains("ckpt-00000002"),
        "{stderr}"
    );
}

#[test]
fn bit_flips_in_every_checkpoint_stop_the_resume() {
    let run = trained_run("ckpt-bitflip", "cartpole");
    for u in [2, 4] {
        let p = ckpt(&run, u);
        let mut bytes = std::fs::read(&p).unwrap();
        let i = bytes.len() - 100;
        bytes[i] ^= 0x10;
        std::fs::write(&p, bytes).unwrap();
    }
    assert_one_line_error(&resume(&run), &["checkpoint", "ckpt-0000000"]);
}

#[test]
fn checkpoint_of_another_task_is_refused() {
    let run = trained_run("ckpt-task-a", "cartpole");
    let other = trained_run("ckpt-task-b", "acrobot");
    std::fs::copy(ckpt(&other, 4), ckpt(&run, 6)).unwrap();
    assert_one_line_error(&resume(&run), &["ckpt-00000006", "acrobot"]);
}

#[test]
fn checkpoint_of_a_newer_format_is_refused() {
    let run = trained_run("ckpt-newer", "cartpole");
    let p = ckpt(&run, 4);
    let mut bytes = std::fs::read(&p).unwrap();
    let key = b"\"format_version\":\"";
    let at = bytes
        .windows(key.len())
        .position(|w| w == key)
        .expect("format_version in header");
    assert!(bytes[at + key.len()].is_ascii_digit() && bytes[at + key.len() + 1] == b'"');
    bytes[at + key.len()] = b'9';
    std::fs::write(&p, bytes).unwrap();
    assert_one_line_error(&resume(&run), &["ckpt-00000004", "9"]);
}
