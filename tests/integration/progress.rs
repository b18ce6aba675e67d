//! What `dail train` prints while it trains: plain progress lines off a terminal, a progress bar
//! on one, nothing with `--quiet`; and no iceoryx2 chatter either way.

use std::time::Duration;

use dail_tests::{dail_bin, run_dail, scratch, show, train_ok, write_config};

const SHORT: &str = "task = \"cartpole\"\nactors = 2\n[run]\ntotal_env_steps = 4096\neval_every_steps = 2048\neval_episodes = 5\ntarget_return = 1000.0\n";

/// Off a terminal (a pipe, as in CI): plain `dail: update …` lines, the last one marked done;
/// the learner's own per-update log stays at debug; no iceoryx2 config warning.
#[test]
fn plain_progress_lines_off_a_terminal() {
    let dir = scratch("progress-lines");
    let cfg = write_config(&dir, SHORT);
    let run = dir.join("run");
    let out = train_ok(&cfg, &run, Duration::from_secs(300));
    let stderr = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("dail: update "))
        .collect();
    assert!(!lines.is_empty(), "{}", show(&out));
    let last = lines.last().unwrap();
    assert!(
        last.contains("4096/4096 env steps (100%)") && last.ends_with("done"),
        "{}",
        show(&out)
    );
    assert!(lines[0].contains("steps/s") && lines[0].contains("eval"));
    assert!(
        !stderr.contains("\x1b["),
        "no terminal escapes in a log: {stderr}"
    );
    assert!(
        !stderr.contains("No config file was loaded") && !stderr.contains("iceoryx2"),
        "{stderr}"
    );
    assert!(
        !stderr.contains("kl 0.0"),
        "per-update learner log: {stderr}"
    );
}

/// `--quiet`: no banner, no progress, no summary line; the summary JSON still on stdout.
#[test]
fn quiet_prints_no_progress() {
    let dir = scratch("progress-quiet");
    let cfg = write_config(&dir, SHORT);
    for serial in [false, true] {
        let run = dir.join(format!("run-{serial}"));
        let mut args = vec![
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--quiet",
            "--out",
            run.to_str().unwrap(),
        ];
        if serial {
            args.push("--serial");
        }
        let out = run_dail(&args, Duration::from_secs(300));
        assert!(out.status.success(), "{}", show(&out));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.trim().is_empty(), "serial {serial}: {}", show(&out));
        let s: serde_json::Value = serde_json::from_slice(&out.stdout).expect("summary JSON");
        assert_eq!(s["env_steps_trained"], 4096);
    }
}

/// On a terminal (a pseudo-terminal from util-linux `script`): the indicatif bar with env
/// steps, ETA, update, steps/s and the last evaluation.
#[test]
fn progress_bar_on_a_terminal() {
    assert!(
        std::process::Command::new("script")
            .arg("--version")
            .output()
            .is_ok(),
        "util-linux `script` is missing: install it with `apt-get install bsdutils`"
    );
    let dir = scratch("progress-bar");
    let cfg = write_config(&dir, SHORT);
    let run = dir.join("run");
    let cmd = format!(
        "stty cols 120; {} train --config {} --out {}",
        dail_bin().display(),
        cfg.display(),
        run.display()
    );
    let child = std::process::Command::new("script")
        .args(["-qfec", &cmd, "/dev/null"])
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn script");
    let mut child = child;
    let (status, _) =
        dail_tests::wait_child(&mut child, Duration::from_secs(300), "dail under script");
    let mut text = String::new();
    use std::io::Read;
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut text)
        .unwrap();
    assert!(status.success(), "{text}");
    assert!(text.contains("env steps, ETA"), "no bar: {text}");
    assert!(
        text.contains("steps/s") && text.contains("update 4"),
        "{text}"
    );
    assert!(
        !text.contains("dail: update "),
        "plain lines on a terminal: {text}"
    );
    assert!(run.join("summary.json").is_file());
}
