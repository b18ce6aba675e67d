//! Helpers for the integration tests: find the `dail` binary, give each test its own scratch
//! directory, run commands under a watchdog.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The `dail` binary under test: `$DAIL_BIN`, else the one built next to this test binary
/// (`target/<profile>/dail`). Panics with the command that builds it when it is missing.
pub fn dail_bin() -> PathBuf {
    if let Ok(p) = std::env::var("DAIL_BIN") {
        return PathBuf::from(p);
    }
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/integration-HASH → target/<profile>/dail
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile>");
    let bin = profile_dir.join("dail");
    assert!(
        bin.is_file(),
        "{} is missing: build it first with `cargo build --release -p dail-launch` \
         (scripts/test.sh does this), or point DAIL_BIN at a dail binary",
        bin.display()
    );
    bin
}

/// A fresh scratch directory for one test, under the target directory.
pub fn scratch(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let base = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile>")
        .join("it-scratch")
        .join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    std::fs::create_dir_all(&base).expect("create scratch dir");
    base
}

/// Runs `dail ARGS` and kills it if it outlives `watchdog` (the test then fails with the
/// captured output): a hang becomes a failure, not a stuck CI job.
pub fn run_dail(args: &[&str], watchdog: Duration) -> Output {
    run_dail_env(args, &[], watchdog)
}

/// [`run_dail`] with extra environment variables.
/// `dail train --config CFG --out RUN` under a watchdog; panics (showing its output) unless it
/// succeeds.
pub fn train_ok(cfg: &Path, run: &Path, watchdog: Duration) -> Output {
    let out = run_dail(
        &[
            "train",
            "--config",
            cfg.to_str().expect("utf-8 path"),
            "--out",
            run.to_str().expect("utf-8 path"),
        ],
        watchdog,
    );
    assert!(out.status.success(), "{}", show(&out));
    out
}

/// `dail eval --run RUN --episodes 100 --json`, which must succeed.
pub fn eval_ok(run: &Path, watchdog: Duration) -> Output {
    let out = run_dail(
        &[
            "eval",
            "--run",
            run.to_str().expect("utf-8 path"),
            "--episodes",
            "100",
            "--json",
        ],
        watchdog,
    );
    assert!(out.status.success(), "{}", show(&out));
    out
}

pub fn run_dail_env(args: &[&str], env: &[(&str, &str)], watchdog: Duration) -> Output {
    let mut child = Command::new(dail_bin())
        .args(args)
        .envs(env.iter().copied())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn dail");
    let t0 = Instant::now();
    loop {
        if child.try_wait().expect("try_wait").is_some() {
            return child.wait_with_output().expect("output");
        }
        if t0.elapsed() > watchdog {
            let _ = child.kill();
            let out = child.wait_with_output().expect("output");
            panic!(
                "watchdog: `dail {}` still running after {watchdog:?}\nstdout:\n{}\nstderr:\n{}",
                args.join(" "),
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// stdout and stderr of an output, for assertion messages.
pub fn show(out: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// Reads a JSON file.
pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Waits for a spawned `dail` under a watchdog (killed and the test failed when it outlives
/// `watchdog`); returns its exit status and everything it wrote to stderr.
pub fn wait_child(
    child: &mut std::process::Child,
    watchdog: Duration,
    what: &str,
) -> (std::process::ExitStatus, String) {
    use std::io::Read;
    let status = wait_status(child, watchdog, what, String::new);
    let mut stderr = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut stderr);
    }
    (status, stderr)
}

/// Waits for `child` to exit; kills it and fails the test (with `context()` in the message)
/// when it outlives `watchdog`.
fn wait_status(
    child: &mut std::process::Child,
    watchdog: Duration,
    what: &str,
    context: impl Fn() -> String,
) -> std::process::ExitStatus {
    let t0 = Instant::now();
    loop {
        if let Some(s) = child.try_wait().expect("try_wait") {
            return s;
        }
        if t0.elapsed() > watchdog {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "watchdog: {what} still running after {watchdog:?}\n{}",
                context()
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Writes a run config `toml` as `dir/c.toml` and returns its path.
pub fn write_config(dir: &Path, toml: &str) -> PathBuf {
    let path = dir.join("c.toml");
    std::fs::write(&path, toml).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    path
}

/// Starts `dail ARGS` in the background (stdout discarded, stderr captured for
/// [`wait_child`]).
pub fn spawn_dail(args: &[&str]) -> std::process::Child {
    Command::new(dail_bin())
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn dail")
}

/// Starts `dail ARGS` in the background with stderr written to `log` (a long, chatty run
/// cannot fill a pipe and stall); stdout is discarded.
pub fn spawn_dail_logged(args: &[&str], log: &Path) -> std::process::Child {
    let file = std::fs::File::create(log).unwrap_or_else(|e| panic!("{}: {e}", log.display()));
    Command::new(dail_bin())
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(file)
        .spawn()
        .expect("spawn dail")
}

/// Waits for a child started by [`spawn_dail_logged`] under a watchdog (killed and the test
/// failed, with its log, when it outlives `watchdog`); returns its exit status and its log.
pub fn wait_logged(
    child: &mut std::process::Child,
    log: &Path,
    watchdog: Duration,
    what: &str,
) -> (std::process::ExitStatus, String) {
    let read_log = || std::fs::read_to_string(log).unwrap_or_default();
    let status = wait_status(child, watchdog, what, read_log);
    (status, read_log())
}

/// Waits until `path` exists, under a watchdog.
pub fn wait_for_file(path: &Path, watchdog: Duration, what: &str) {
    let t0 = Instant::now();
    while !path.exists() {
        assert!(
            t0.elapsed() < watchdog,
            "watchdog: {what} ({}) not there after {watchdog:?}",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The `update` numbers of a run's `metrics.jsonl`, in file order (a restart from a checkpoint
/// shows as a number that does not rise).
pub fn update_numbers(run: &Path) -> Vec<u64> {
    let path = run.join("metrics.jsonl");
    std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).expect("a JSON line")["update"]
                .as_u64()
                .expect("an update number")
        })
        .collect()
}

/// Pids of live processes whose command line contains `needle`.
pub fn pids_with(needle: &str) -> Vec<i32> {
    let mut out = vec![];
    for e in std::fs::read_dir("/proc").expect("/proc").flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        if let Ok(cmd) = std::fs::read(e.path().join("cmdline")) {
            if String::from_utf8_lossy(&cmd)
                .replace('\0', " ")
                .contains(needle)
            {
                out.push(pid);
            }
        }
    }
    out
}
