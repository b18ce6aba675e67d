//! Isolation: two runs on one machine never exchange data, and what they share with the
//! system (shared memory, run files) is readable by their owner only.

use std::os::unix::fs::PermissionsExt;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use dail_tests::{dail_bin, read_json, scratch, write_config};

#[test]
fn concurrent_runs_do_not_cross_and_resources_are_owner_only() {
    let dir = scratch("isolation");
    let cfg = write_config(&dir, "task = \"cartpole\"\nactors = 2\n[run]\ntotal_env_steps = 16384\ntarget_return = 1000.0\neval_every_steps = 0\n");
    let runs: Vec<_> = (0..2).map(|i| dir.join(format!("run{i}"))).collect();
    let mut children: Vec<_> = runs
        .iter()
        .enumerate()
        .map(|(i, r)| {
            Command::new(dail_bin())
                .args([
                    "train",
                    "--config",
                    cfg.to_str().unwrap(),
                    "--seed",
                    &i.to_string(),
                    "--out",
                    r.to_str().unwrap(),
                ])
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    // While both train: every iceoryx2 payload segment (`*.data`: fragments, weights,
    // heartbeats) is private to its owner. (iceoryx2's process-registry segment,
    // `*.global_mgmt`, is shared by design and holds no payload.)
    let t0 = Instant::now();
    let mut checked = 0;
    while t0.elapsed() < Duration::from_secs(2) {
        for e in std::fs::read_dir("/dev/shm").unwrap().flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            if !name.starts_with("iox2_") || !name.ends_with(".data") {
                continue;
            }
            if let Ok(m) = e.metadata() {
                let mode = m.permissions().mode() & 0o777;
                assert_eq!(
                    mode & 0o077,
                    0,
                    "/dev/shm/{name} is accessible to others: {mode:o}"
                );
                checked += 1;
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(
        checked > 0,
        "no iceoryx2 shared memory seen while two runs trained"
    );
    for c in &mut children {
        let t = Instant::now();
        loop {
            if let Some(s) = c.try_wait().unwrap() {
                assert!(s.success());
                break;
            }
            assert!(
                t.elapsed() < Duration::from_secs(300),
                "watchdog: run did not finish"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }
    let mut policies = vec![];
    for r in &runs {
        let mode = std::fs::metadata(r).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o700, "{} is not owner-only: {mode:o}", r.display());
        let s = read_json(&r.join("summary.json"));
        // Nothing of the other run arrived: no fragment of another run, version or layout.
        assert_eq!(s["rejected_fragments"], 0, "{s}");
        assert_eq!(s["stale_fragments"], 0, "{s}");
        assert_eq!(s["env_steps"], s["env_steps_trained"], "{s}");
        policies.push(std::fs::read(r.join("final_policy.json")).unwrap());
    }
    assert_ne!(
        policies[0], policies[1],
        "different seeds trained the same policy"
    );
}
