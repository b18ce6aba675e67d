//! `dail env replay` prints one JSON object per step, as specified, in the nominal physics or
//! (`--domain learner`, the Adroit envs) in a task's learner domain.

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use dail_tests::{dail_bin, run_dail, scratch, show, wait_child};
use ndarray::{Array1, Array2};
use ndarray_npy::NpzReader;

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

/// The learner-domain trajectory of an Adroit reference (`actor/tests/data/adroit/<stem>.npz`,
/// recorded with gymnasium-robotics by `scripts/adroit_reference.py`: Door with panel friction
/// 4, Hammer with mass 1 kg, the DAPG expert's mean actions): start state, actions, the
/// observations gymnasium-robotics returned and the v0 rewards.
struct Reference {
    init_state: Vec<f64>,
    actions: Vec<Vec<f32>>,
    obs: Vec<Vec<f32>>,
    reward_v0: Vec<f64>,
}

fn learner_domain_reference(stem: &str) -> Reference {
    let path: PathBuf = [
        env!("CARGO_MANIFEST_DIR"),
        "..",
        "actor",
        "tests",
        "data",
        "adroit",
    ]
    .iter()
    .collect::<PathBuf>()
    .join(format!("{stem}.npz"));
    let file = File::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut npz = NpzReader::new(BufReader::new(file)).expect("npz");
    let starts: Array1<i64> = npz.by_name("starts").expect("starts");
    let lengths: Array1<i64> = npz.by_name("lengths").expect("lengths");
    let domain: Array1<i64> = npz.by_name("domain").expect("domain");
    let init_state: Array2<f64> = npz.by_name("init_state").expect("init_state");
    let actions: Array2<f32> = npz.by_name("actions").expect("actions");
    let obs: Array2<f32> = npz.by_name("obs").expect("obs");
    let reward_v0: Array1<f64> = npz.by_name("reward_v0").expect("reward_v0");
    let t = domain
        .iter()
        .position(|&d| d == 1)
        .unwrap_or_else(|| panic!("{}: no learner-domain trajectory", path.display()));
    let (s0, n) = (starts[t] as usize, lengths[t] as usize);
    let rows = |a: &Array2<f32>| (s0..s0 + n).map(|r| a.row(r).to_vec()).collect();
    Reference {
        init_state: init_state.row(t).to_vec(),
        actions: rows(&actions),
        obs: rows(&obs),
        reward_v0: reward_v0.slice(ndarray::s![s0..s0 + n]).to_vec(),
    }
}

/// `dail env replay --env ENV --domain DOMAIN` of a reference's start and actions, as written
/// by serde_json (shortest round-trip decimals; each f32 action widened to f64, exactly);
/// returns (observations, rewards, last truncated flag).
fn replay_reference(
    dir: &Path,
    env: &str,
    domain: &str,
    r: &Reference,
) -> (Vec<Vec<f32>>, Vec<f64>, bool) {
    let acts = dir.join(format!("{env}-{domain}.txt"));
    let lines: Vec<String> = r
        .actions
        .iter()
        .map(|a| {
            let wide: Vec<f64> = a.iter().map(|&v| f64::from(v)).collect();
            serde_json::to_string(&wide).unwrap()
        })
        .collect();
    std::fs::write(&acts, lines.join("\n")).unwrap();
    let state = serde_json::to_string(&r.init_state).unwrap();
    // 200 records overflow a pipe that nobody reads while waiting: stdout goes to a file.
    let records = dir.join(format!("{env}-{domain}.jsonl"));
    let mut child = Command::new(dail_bin())
        .args(["env", "replay", "--env", env, "--domain", domain])
        .args(["--init-state", &state, "--actions", acts.to_str().unwrap()])
        .stdin(Stdio::null())
        .stdout(File::create(&records).unwrap())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn dail");
    let (status, stderr) = wait_child(&mut child, Duration::from_secs(120), "dail env replay");
    assert!(
        status.success(),
        "{env} --domain {domain}: {status:?}\n{stderr}"
    );
    let mut obs = Vec::new();
    let mut rewards = Vec::new();
    let mut truncated = false;
    for line in std::fs::read_to_string(&records).unwrap().lines() {
        let rec: serde_json::Value = serde_json::from_str(line).expect("one JSON record a line");
        let o: Vec<f64> = serde_json::from_value(rec["obs"].clone()).expect("obs");
        // The f32 observation widened to f64: narrowing it back is exact.
        obs.push(o.iter().map(|&v| v as f32).collect());
        rewards.push(rec["reward"].as_f64().expect("reward"));
        truncated = rec["truncated"].as_bool().expect("truncated");
    }
    (obs, rewards, truncated)
}

/// `--domain learner` replays Door and Hammer in their tasks' learner-domain physics: step for
/// step the observations gymnasium-robotics recorded in that domain (bit for bit) and its v0
/// rewards, where the nominal physics goes elsewhere from the same start and actions.
#[test]
fn adroit_replay_in_the_learner_domain_matches_gymnasium_robotics() {
    let dir = scratch("replay-adroit-learner");
    for (env, stem) in [
        ("AdroitHandDoor-v1", "door"),
        ("AdroitHandHammer-v1", "hammer"),
    ] {
        let r = learner_domain_reference(stem);
        let n = r.actions.len();
        let (obs, rewards, truncated) = replay_reference(&dir, env, "learner", &r);
        assert_eq!(obs.len(), n, "{env}: one record per action");
        assert!(truncated, "{env}: the 200-step limit ends the episode");
        for k in 0..n {
            assert_eq!(
                obs[k],
                r.obs[k],
                "{env} learner domain, step {}: observation",
                k + 1
            );
            assert!(
                (rewards[k] - r.reward_v0[k]).abs() <= 1e-9,
                "{env} learner domain, step {}: reward {} vs {}",
                k + 1,
                rewards[k],
                r.reward_v0[k]
            );
        }
        let (nominal, _, _) = replay_reference(&dir, env, "nominal", &r);
        assert_eq!(nominal.len(), n, "{env}");
        let differing = (0..n).filter(|&k| nominal[k] != r.obs[k]).count();
        assert!(
            differing > n / 2,
            "{env}: the nominal physics should leave the learner-domain trajectory, but only \
             {differing} of {n} observations differ"
        );
        eprintln!("{env}: learner domain = reference on {n} steps; nominal differs on {differing}");
    }
}

/// The classic-control envs have no learner-domain physics (their cross-domain tasks change
/// the env, not its physics): `--domain learner` is refused with one line rather than quietly
/// replaying the nominal physics.
#[test]
fn classic_envs_refuse_the_learner_domain() {
    let dir = scratch("replay-classic-learner");
    let acts = dir.join("a.txt");
    std::fs::write(&acts, "").unwrap();
    for (env, state) in [
        ("CartPole-v1", "[0,0,0,0]"),
        ("Acrobot-v1", "[0,0,0,0]"),
        ("Pendulum-v1", "[0,0]"),
    ] {
        let args = [
            "env",
            "replay",
            "--env",
            env,
            "--init-state",
            state,
            "--actions",
            acts.to_str().unwrap(),
        ];
        let ok = run_dail(&args, Duration::from_secs(30));
        assert!(ok.status.success(), "{}", show(&ok));
        let mut learner = args.to_vec();
        learner.extend(["--domain", "learner"]);
        let out = run_dail(&learner, Duration::from_secs(30));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{}", show(&out));
        assert_eq!(stderr.lines().count(), 1, "{}", show(&out));
        assert!(
            stderr.contains(env) && stderr.contains("--domain nominal"),
            "{}",
            show(&out)
        );
    }
}

/// `dail env replay` on every trajectory of the dm_control references
/// (`actor/tests/data/dmc/`, recorded with dm_control 1.0.50 by `scripts/dmc_reference.py`):
/// the initial state as qpos ++ qvel, the actions as a file of float32 values; every step's
/// observation must equal dm_control's (rounded to float32), its reward within 1e-9, the flags
/// exactly, and the output must end at the truncating step.
#[test]
fn dm_control_replays_match_the_references() {
    use ndarray::{Array1, Array2};
    use ndarray_npy::NpzReader;

    let data = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../actor/tests/data/dmc");
    let dir = scratch("replay-dmc");
    for domain in ["pendulum", "cartpole", "acrobot"] {
        let id = format!("dm_control/{domain}-swingup-v0");
        let path = data.join(format!("{domain}.npz"));
        let file = std::fs::File::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut npz = NpzReader::new(file).unwrap();
        let starts: Array1<i64> = npz.by_name("starts").unwrap();
        let lengths: Array1<i64> = npz.by_name("lengths").unwrap();
        let init_state: Array2<f64> = npz.by_name("init_state").unwrap();
        let actions: Array2<f32> = npz.by_name("actions").unwrap();
        let obs: Array2<f32> = npz.by_name("obs").unwrap();
        let reward: Array1<f64> = npz.by_name("reward").unwrap();
        let terminated: Array1<u8> = npz.by_name("terminated").unwrap();
        let truncated: Array1<u8> = npz.by_name("truncated").unwrap();
        let (mut steps, mut max_reward_dev) = (0, 0.0f64);
        for t in 0..starts.len() {
            let (s0, n) = (starts[t] as usize, lengths[t] as usize);
            // Each f32 written as the f64 it equals: parsed back, it is that f32 exactly.
            let mut text: String = (s0..s0 + n)
                .map(|r| format!("[{}]\n", f64::from(actions[[r, 0]])))
                .collect();
            // After the truncating step, further actions are ignored.
            text.push_str("[0.5]\n[0.5]\n");
            let acts = dir.join(format!("{domain}-{t}.txt"));
            std::fs::write(&acts, text).unwrap();
            let state: Vec<String> = init_state.row(t).iter().map(|v| v.to_string()).collect();
            let stdout = replay_to_file(
                &[
                    "env",
                    "replay",
                    "--env",
                    &id,
                    "--init-state",
                    &format!("[{}]", state.join(", ")),
                    "--actions",
                    acts.to_str().unwrap(),
                ],
                &dir.join(format!("{domain}-{t}.jsonl")),
            );
            let records: Vec<serde_json::Value> = stdout
                .lines()
                .map(|l| serde_json::from_str(l).expect("one JSON object per line"))
                .collect();
            let ended = truncated[s0 + n - 1] != 0;
            let want_len = if ended { n } else { n + 2 };
            assert_eq!(records.len(), want_len, "{id} trajectory {t}");
            for (k, rec) in records.iter().take(n).enumerate() {
                let row = s0 + k;
                let got: Vec<f32> = rec["obs"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap() as f32)
                    .collect();
                assert_eq!(got, obs.row(row).to_vec(), "{id} trajectory {t} step {k}");
                let dev = (rec["reward"].as_f64().unwrap() - reward[row]).abs();
                assert!(
                    dev <= 1e-9,
                    "{id} trajectory {t} step {k}: {rec} vs {}",
                    reward[row]
                );
                max_reward_dev = max_reward_dev.max(dev);
                assert_eq!(rec["terminated"], terminated[row] != 0);
                assert_eq!(rec["truncated"], truncated[row] != 0);
            }
            steps += n;
        }
        assert!(steps >= 2700, "{id}: {steps} steps");
        eprintln!("{id}: {steps} steps replayed, max |reward dev| {max_reward_dev:e}");
    }
}

/// Runs `dail ARGS` with stdout going to `out` (a 1000-step replay prints more than a pipe holds
/// while `run_dail` waits) under a 60 s watchdog; returns what it printed, panicking with its
/// stderr unless it succeeds.
fn replay_to_file(args: &[&str], out: &std::path::Path) -> String {
    use std::process::{Command, Stdio};
    let mut child = Command::new(dail_bin())
        .args(args)
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(out).unwrap())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn dail");
    let t0 = std::time::Instant::now();
    while child.try_wait().expect("try_wait").is_none() {
        if t0.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!(
                "watchdog: `dail {}` still running after 60 s",
                args.join(" ")
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let done = child.wait_with_output().expect("output");
    assert!(
        done.status.success(),
        "`dail {}` failed: {}",
        args.join(" "),
        String::from_utf8_lossy(&done.stderr)
    );
    std::fs::read_to_string(out).unwrap()
}
