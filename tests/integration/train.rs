//! Training through the real processes: one learner and two actors over iceoryx2.

use std::time::Duration;

use dail_tests::{eval_ok, read_json, run_dail, scratch, show, train_ok, write_config};

/// TRPO on CartPole-v1 with two actor processes reaches the 475 threshold, `dail eval`
/// re-evaluates the saved policy, and every run file is there.
#[test]
fn trpo_cartpole_two_actors_reaches_threshold() {
    let dir = scratch("train-cartpole");
    let run = dir.join("run");
    let out = run_dail(
        &[
            "train",
            "--task",
            "cartpole",
            "--algo",
            "trpo",
            "--actors",
            "2",
            "--seed",
            "0",
            "--out",
            run.to_str().unwrap(),
        ],
        Duration::from_secs(900),
    );
    assert!(out.status.success(), "{}", show(&out));
    for f in [
        "config.toml",
        "metrics.jsonl",
        "final_policy.json",
        "summary.json",
    ] {
        assert!(run.join(f).is_file(), "{f} missing: {}", show(&out));
    }
    let s = read_json(&run.join("summary.json"));
    // The learner's peak resident memory is measured (a real process holds at least 1 MiB).
    let rss = s["learner_peak_rss_mib"].as_f64().unwrap_or(0.0);
    assert!(rss > 1.0 && rss < 4096.0, "learner_peak_rss_mib {rss}");
    // Each actor reports how its wall time splits: transport calls, env + policy, waiting.
    let text = show(&out);
    let lines: Vec<&str> = text
        .lines()
        .filter(|l| l.contains("done: peak resident"))
        .collect();
    assert_eq!(lines.len(), 2, "one exit line per actor: {text}");
    for l in lines {
        let secs = |after: &str| -> f64 {
            let rest =
                &l[l.find(after).unwrap_or_else(|| panic!("{after} in {l}")) + after.len()..];
            rest.trim_start()
                .split(' ')
                .next()
                .unwrap()
                .parse()
                .unwrap()
        };
        let (wall_s, transport_ms) = (secs("MiB;"), secs("transport"));
        assert!(transport_ms > 0.0 && transport_ms / 1e3 < wall_s, "{l}");
    }
    for key in [
        "task",
        "algo",
        "seed",
        "actors",
        "env_steps",
        "wall_seconds",
        "eval_mean",
        "eval_std",
        "eval_episodes",
    ] {
        assert!(!s[key].is_null(), "summary lacks {key}: {s}");
    }
    assert_eq!(s["actors"], 2);
    assert_eq!(s["eval_episodes"], 100);
    let mean = s["eval_mean"].as_f64().unwrap();
    assert!(mean >= 475.0, "eval mean {mean} < 475: {s}");
    assert_eq!(
        s["stale_fragments"], 0,
        "the synchronous protocol drops nothing: {s}"
    );

    let ev = eval_ok(&run, Duration::from_secs(120));
    let e: serde_json::Value = serde_json::from_slice(&ev.stdout).expect("JSON from dail eval");
    assert_eq!(e["eval_episodes"], 100);
    // Same policy, same evaluation seed: the same number.
    assert_eq!(e["eval_mean"].as_f64().unwrap(), mean);

    let metrics = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    let recs: Vec<serde_json::Value> = metrics
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(!recs.is_empty());
    for r in &recs {
        assert!(
            r["debug/logp_mismatch"].as_f64().unwrap() < 1e-3,
            "actor and learner disagree on log π: {r}"
        );
    }
}

/// Actors that keep collecting past their quota send fragments of superseded policy versions;
/// the learner drops and counts them, and training still works.
#[test]
fn stale_policy_fragments_are_dropped() {
    let dir = scratch("train-stale");
    let cfg = write_config(&dir, "task = \"cartpole\"\nactors = 2\n[actor]\nwait_for_weights = false\nfragment_steps = 32\n[run]\ntotal_env_steps = 8192\ntarget_return = 1000.0\n");
    let run = dir.join("run");
    train_ok(&cfg, &run, Duration::from_secs(600));
    let s = read_json(&run.join("summary.json"));
    assert!(
        s["stale_fragments"].as_u64().unwrap() > 0,
        "no stale fragment seen: {s}"
    );
    assert!(
        s["env_steps"].as_u64().unwrap() > s["env_steps_trained"].as_u64().unwrap(),
        "{s}"
    );
    assert!(s["updates"].as_u64().unwrap() >= 4, "{s}");
    let metrics = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    for l in metrics.lines() {
        let r: serde_json::Value = serde_json::from_str(l).unwrap();
        // Every row that entered an update was produced by the version being updated.
        assert!(r["debug/logp_mismatch"].as_f64().unwrap() < 1e-3, "{r}");
    }
}

/// A short DAIL-GAN run (Pendulum demos → CartPole) through the real learner and actor
/// processes: the discriminator trains, its metrics are logged, and the run finishes.
#[test]
fn dail_gan_short_run_through_real_processes() {
    let dir = scratch("train-dail-gan");
    let demos = format!("{}/../demos/pendulum.npz", env!("CARGO_MANIFEST_DIR"));
    assert!(
        std::path::Path::new(&demos).is_file(),
        "{demos} missing: it is committed; regenerate with `dail demos --env pendulum --out demos/pendulum.npz`"
    );
    let cfg = write_config(&dir, &format!(
            "task = \"pendulum-cartpole\"\nalgo = \"dail-gan\"\nactors = 2\n[run]\ntotal_env_steps = 6144\n[demos]\nexpert = \"{demos}\"\n"
        ));
    let run = dir.join("run");
    train_ok(&cfg, &run, Duration::from_secs(600));
    let s = read_json(&run.join("summary.json"));
    assert_eq!(s["algo"], "dail-gan");
    assert_eq!(s["task"], "pendulum-cartpole");
    assert!(s["updates"].as_u64().unwrap() >= 6, "{s}");
    assert!(
        s["reached_target"] == false,
        "imitation never stops on the env return: {s}"
    );
    let metrics = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    let recs: Vec<serde_json::Value> = metrics
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    for r in &recs {
        for key in [
            "losses/discriminator",
            "losses/feature",
            "gan/d_expert",
            "charts/reward_mean",
        ] {
            assert!(
                r[key].as_f64().is_some_and(f64::is_finite),
                "{key} missing or not finite: {r}"
            );
        }
    }
}

/// The controls and baselines run through the same pipeline, write the same summary, and show
/// what each is for on CartPole (the learner domain of `acrobot-cartpole`).
#[test]
fn baselines_and_controls_run() {
    let root = format!("{}/..", env!("CARGO_MANIFEST_DIR"));
    for (label, algo, extra) in [
        ("bc", "bc", ""),
        ("random", "random", ""),
        (
            "gail",
            "gail",
            "[run]\ntotal_env_steps = 2048\nbenchmark_target_return = 1000.0\n",
        ),
        // +1 per step is CartPole's own reward: TRPO on it reaches the 500-step limit (on all
        // 100 final episodes after 8k-40k steps here).
        (
            "const+1",
            "const-reward",
            "[run]\ntotal_env_steps = 40960\neval_every_steps = 0\n[const_reward]\nvalue = 1.0\n",
        ),
        // −1 per step pays for ending early: 8k steps bring the episodes down to about 9 steps.
        (
            "const-1",
            "const-reward",
            "[run]\ntotal_env_steps = 8192\neval_every_steps = 0\n[const_reward]\nvalue = -1.0\n",
        ),
    ] {
        let dir = scratch(&format!("baseline-{label}"));
        let cfg = write_config(&dir, &format!("task = \"acrobot-cartpole\"\nalgo = \"{algo}\"\nactors = 1\n{extra}[demos]\nexpert = \"{root}/demos/acrobot.npz\"\nlearner = \"{root}/demos/cartpole.npz\"\n"));
        let run = dir.join("run");
        let out = run_dail(
            &[
                "train",
                "--config",
                cfg.to_str().unwrap(),
                "--out",
                run.to_str().unwrap(),
            ],
            Duration::from_secs(600),
        );
        assert!(out.status.success(), "{label}: {}", show(&out));
        let s = read_json(&run.join("summary.json"));
        assert_eq!(s["algo"], algo);
        assert_eq!(s["eval_episodes"], 100);
        assert_eq!(s["reached_target"], false, "{label}: {s}");
        let mean = s["eval_mean"].as_f64().unwrap();
        match label {
            "bc" => {
                assert_eq!(s["env_steps_trained"], 0, "BC trains offline");
                // Cloned from 20 expert episodes of 500 steps: far above random's 22.
                assert!(mean > 250.0, "BC scored {mean}");
            }
            // A uniform-random CartPole policy lasts 22.3 steps on average, with a per-episode
            // std of about 11.5 (the low-dim report's 5 × 100 random episodes: 22.27 ± 11.50),
            // so the mean of 100 episodes has a standard error of about 1.15; ±5 is over 4
            // standard errors.
            "random" => assert!((mean - 22.3).abs() <= 5.0, "random policy scored {mean}"),
            "gail" => {
                assert!(s["updates"].as_u64().unwrap() >= 2, "{s}");
                assert_eq!(s["benchmark_target_return"], 1000.0, "recorded: {s}");
            }
            "const+1" => assert_eq!(mean, 500.0, "const +1 reaches the time limit: {s}"),
            "const-1" => assert!(mean < 15.0, "const −1 ends CartPole within 15 steps: {s}"),
            _ => unreachable!(),
        }
        if label != "gail" {
            assert!(s["benchmark_target_return"].is_null(), "{label}: {s}");
        }
    }
}

/// The benchmark-only stop: a control stops on the true return once it reaches the threshold,
/// and `summary.json` says when and under which key.
#[test]
fn a_benchmark_stop_ends_a_control_early_and_is_recorded() {
    let dir = scratch("benchmark-stop");
    let cfg = write_config(
        &dir,
        "task = \"cartpole\"\nalgo = \"const-reward\"\nactors = 1\n[run]\ntotal_env_steps = 81920\n\
         eval_every_steps = 2048\neval_episodes = 10\nbenchmark_target_return = 200.0\n",
    );
    let run = dir.join("run");
    train_ok(&cfg, &run, Duration::from_secs(600));
    let s = read_json(&run.join("summary.json"));
    assert_eq!(s["benchmark_target_return"], 200.0, "{s}");
    assert_eq!(s["reached_target"], true, "{s}");
    let at = s["env_steps_to_target"].as_u64().unwrap();
    assert!(at < 81920, "{s}");
    assert_eq!(
        s["env_steps_trained"].as_u64().unwrap(),
        at,
        "stopped there: {s}"
    );
}

/// GAMA-PA through the real processes: the actors explore for its dynamics model (no policy
/// update), the learner aligns and adapts, writes the composed model, and `dail eval` runs it
/// from the same starts as the final evaluation.
#[test]
fn gama_pa_aligns_and_adapts_through_real_processes() {
    let root = format!("{}/..", env!("CARGO_MANIFEST_DIR"));
    let dir = scratch("train-gama-pa");
    let cfg = write_config(&dir, &format!(
        "task = \"pendulum-cartpole\"\nalgo = \"gama-pa\"\nactors = 2\n[run]\ntotal_env_steps = 4096\n\
         [gama_pa]\niterations = 200\ndynamics_steps = 300\n\
         [demos]\nexpert = \"{root}/demos/pendulum.npz\"\nlearner = \"{root}/demos/cartpole.npz\"\n"
    ));
    let run = dir.join("run");
    train_ok(&cfg, &run, Duration::from_secs(600));
    let s = read_json(&run.join("summary.json"));
    assert_eq!(s["algo"], "gama-pa");
    assert_eq!(s["eval_episodes"], 100);
    assert!(s["env_steps_trained"].as_u64().unwrap() >= 4096, "{s}");
    let m = read_json(&run.join("gama_pa.json"));
    let st = &m["stats"];
    assert_eq!(
        st["expert_rows"], 4000,
        "20 Pendulum demos of 200 steps: {st}"
    );
    assert!(
        st["dynamics_rows"].as_u64().unwrap() >= 4096,
        "exploration rows and the CartPole demos feed the dynamics model: {st}"
    );
    let (first, last) = (
        st["dynamics_loss_first"].as_f64().unwrap(),
        st["dynamics_loss_last"].as_f64().unwrap(),
    );
    assert!(last < first, "the dynamics model learns: {first} -> {last}");
    let recs: Vec<serde_json::Value> = std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(
        recs.iter()
            .all(|r| r["gama_pa/exploration_rows"].as_u64().is_some()),
        "every record counts the exploration rows"
    );
    eval_ok(&run, Duration::from_secs(300));
    let e = read_json(&run.join("eval.json"));
    assert_eq!(
        e["eval_mean"], s["eval_mean"],
        "dail eval reproduces the final evaluation"
    );
    let out = run_dail(
        &["plot", "--run", run.to_str().unwrap(), "--trace"],
        Duration::from_secs(60),
    );
    assert!(!out.status.success());
    assert!(show(&out).contains("gama_pa.json"), "{}", show(&out));
}

/// `[bc] warm_start`: the policy starts from BC on the demonstrations, and the normaliser stays
/// theirs, so two short GAIL updates on CartPole still leave a policy near BC's (≈ 490), far
/// above what 2,048 steps of GAIL from scratch reach (≈ 20–60).
#[test]
fn a_bc_warm_start_starts_from_the_cloned_policy() {
    let root = format!("{}/..", env!("CARGO_MANIFEST_DIR"));
    let dir = scratch("train-warm-start");
    let cfg = write_config(
        &dir,
        &format!(
            "task = \"cartpole\"\nalgo = \"gail\"\nactors = 1\n[bc]\nwarm_start = true\n\
         [run]\ntotal_env_steps = 2048\n[demos]\nlearner = \"{root}/demos/cartpole.npz\"\n"
        ),
    );
    let run = dir.join("run");
    let out = train_ok(&cfg, &run, Duration::from_secs(600));
    assert!(
        show(&out).contains("behavioural cloning on 10000 demo rows"),
        "{}",
        show(&out)
    );
    let s = read_json(&run.join("summary.json"));
    let mean = s["eval_mean"].as_f64().unwrap();
    assert!(mean > 300.0, "warm-started GAIL scored {mean}");
    // The normaliser is still the demonstrations' mean, not moved by the rollouts.
    let demos = dail_common::demos::Demos::load(
        std::path::Path::new(&format!("{root}/demos/cartpole.npz")),
        &dail_common::demos::DemoExpectation {
            env_id: "CartPole-v1",
            obs_dim: 4,
            act_dim: 1,
            discrete_actions: Some(2),
        },
    )
    .unwrap();
    let saved = read_json(&run.join("final_policy.json"));
    for j in 0..4 {
        let demo_mean = demos
            .observations
            .iter()
            .skip(j)
            .step_by(4)
            .map(|&x| f64::from(x))
            .sum::<f64>()
            / demos.rows() as f64;
        let kept = saved["normalizer"]["mean"][j].as_f64().unwrap();
        assert!(
            (kept - demo_mean).abs() < 1e-4,
            "obs {j}: normaliser mean {kept}, demos {demo_mean}"
        );
    }
}

/// `--serial` runs learner and actors in one process on a fixed schedule: two runs with the
/// same seed end with bit-identical parameters.
#[test]
fn serial_mode_is_deterministic() {
    let dir = scratch("serial");
    let mut policies = vec![];
    for i in 0..2 {
        let run = dir.join(format!("run{i}"));
        let out = run_dail(
            &[
                "train",
                "--task",
                "cartpole",
                "--actors",
                "2",
                "--serial",
                "--total-steps",
                "4096",
                "--out",
                run.to_str().unwrap(),
            ],
            Duration::from_secs(300),
        );
        assert!(out.status.success(), "{}", show(&out));
        policies.push(std::fs::read(run.join("final_policy.json")).unwrap());
    }
    assert_eq!(
        policies[0], policies[1],
        "same seed, same schedule, different parameters"
    );
}

/// `[trpo] overlap_value_fit` changes when the value net is fitted (on its own thread while
/// the actors collect the next batch), not what is computed: serial runs with and without it
/// end with the same parameters, log the same value losses update by update, and write the
/// same networks into their checkpoints; only the overlapped one times its fits.
#[test]
fn overlapped_value_fit_changes_the_schedule_not_the_numbers() {
    let dir = scratch("overlap");
    let mut runs = vec![];
    for overlap in [false, true] {
        let sub = dir.join(format!("o{overlap}"));
        std::fs::create_dir_all(&sub).unwrap();
        let cfg = write_config(
            &sub,
            &format!(
                "task = \"pendulum\"\nactors = 2\n[run]\ntotal_env_steps = 6144\n\
                 target_return = \"off\"\ncheckpoint_every_updates = 2\nkeep_checkpoints = 0\n\
                 final_eval_episodes = 5\n[trpo]\nbatch_steps = 1024\noverlap_value_fit = {overlap}\n"
            ),
        );
        let run = sub.join("run");
        train_serial(&cfg, &run);
        runs.push(run);
    }
    let records = |run: &std::path::Path| -> Vec<serde_json::Value> {
        std::fs::read_to_string(run.join("metrics.jsonl"))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    };
    let (serial, overlapped) = (records(&runs[0]), records(&runs[1]));
    assert_eq!(serial.len(), 6, "one record per update");
    assert_eq!(serial.len(), overlapped.len());
    for (a, b) in serial.iter().zip(&overlapped) {
        for key in [
            "losses/value",
            "losses/explained_variance",
            "losses/policy_kl",
        ] {
            assert_eq!(a[key], b[key], "{key} at update {}", a["update"]);
        }
        assert!(a.get("perf/value_fit_s").is_none(), "{a}");
    }
    // The first update has no earlier fit to time; every later one times the one before it.
    for b in &overlapped[1..] {
        assert!(
            b["perf/value_fit_s"].as_f64().is_some_and(|s| s > 0.0),
            "{b}"
        );
        assert_eq!(b["debug/discarded_value_fits"], 0, "{b}");
    }
    assert_eq!(
        read_json(&runs[0].join("final_policy.json")),
        read_json(&runs[1].join("final_policy.json"))
    );
    for update in [2u64, 4, 6] {
        let file = format!("checkpoints/ckpt-{update:08}.safetensors");
        let [a, b] = [&runs[0], &runs[1]].map(|r| {
            dail_common::checkpoint::Checkpoint::read(&r.join(&file), None)
                .unwrap_or_else(|e| panic!("{file}: {e}"))
        });
        assert_eq!(a.tensors, b.tensors, "{file}: networks differ");
        assert_eq!(a.meta["value_adam_t"], b.meta["value_adam_t"]);
    }
}

/// A run stopped after 4 updates resumes from its checkpoint with another actor count and
/// trains on: counters continue, the policy version goes on from the checkpoint's, and
/// metrics are appended, not restarted.
#[test]
fn resume_with_a_different_actor_count() {
    let dir = scratch("resume");
    let run = dir.join("run");
    let cfg = write_config(&dir, "task = \"cartpole\"\nactors = 2\n[run]\ntotal_env_steps = 4096\ntarget_return = 1000.0\ncheckpoint_every_updates = 2\n");
    train_ok(&cfg, &run, Duration::from_secs(300));
    let first = read_json(&run.join("summary.json"));
    assert_eq!(first["updates"], 4);
    let ckpts: Vec<_> = std::fs::read_dir(run.join("checkpoints"))
        .unwrap()
        .collect();
    assert!(!ckpts.is_empty(), "no checkpoint written");

    let out = run_dail(
        &[
            "resume",
            "--run",
            run.to_str().unwrap(),
            "--actors",
            "4",
            "--total-steps",
            "8192",
        ],
        Duration::from_secs(300),
    );
    assert!(out.status.success(), "{}", show(&out));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("resumed from"), "{stderr}");
    let second = read_json(&run.join("summary.json"));
    assert_eq!(second["actors"], 4);
    assert_eq!(
        second["updates"], 8,
        "4 more updates after the 4 restored: {second}"
    );
    assert_eq!(second["env_steps_trained"], 8192);
    assert_eq!(second["stale_fragments"], 0);
    let metrics = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    let updates: Vec<u64> = metrics
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["update"]
                .as_u64()
                .unwrap()
        })
        .collect();
    assert_eq!(
        updates,
        (1..=8).collect::<Vec<_>>(),
        "metrics continue where they stopped"
    );
}

/// Resuming a run with no checkpoint, or a missing run, is a one-line error.
#[test]
fn resume_without_checkpoint_is_refused() {
    let out = run_dail(
        &["resume", "--run", "/nonexistent/run"],
        Duration::from_secs(60),
    );
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("/nonexistent/run") && stderr.lines().count() == 1,
        "{stderr}"
    );
}

/// A serial run interrupted after its checkpoint at update 4 and resumed gives bit-identical
/// parameters to the same run left alone until update 8.
#[test]
fn serial_resume_is_bit_exact() {
    assert_serial_resume_is_bit_exact(
        "serial-resume",
        "task = \"pendulum\"\nactors = 2\n[run]\ntotal_env_steps = 8192\ntarget_return = 1000.0\ncheckpoint_every_updates = 4\nkeep_checkpoints = 0\n[trpo]\nbatch_steps = 1024\n",
        4,
        8,
    );
}

/// The same for third-person DAIL-GAN (Pendulum → CartPole): its feature map, both classifiers,
/// their optimisers and observation statistics resume exactly, so the resumed run's policy is
/// the uninterrupted run's, bit for bit; every update logs its classifiers' metrics.
#[test]
fn serial_resume_of_dail_gan_tp_is_bit_exact() {
    let demos = format!("{}/../demos", env!("CARGO_MANIFEST_DIR"));
    let full = assert_serial_resume_is_bit_exact(
        "serial-resume-tp",
        &format!(
            "task = \"pendulum-cartpole\"\nalgo = \"dail-gan-tp\"\nactors = 2\n\
             [run]\ntotal_env_steps = 4096\ncheckpoint_every_updates = 2\nkeep_checkpoints = 0\n\
             final_eval_episodes = 10\n[trpo]\nbatch_steps = 1024\n\
             [demos]\nexpert = \"{demos}/pendulum.npz\"\n\
             [dail_gan_tp]\nnon_expert = \"{demos}/pendulum-random.npz\"\n"
        ),
        2,
        4,
    );
    let s = read_json(&full.join("summary.json"));
    assert_eq!(s["algo"], "dail-gan-tp");
    let metrics = std::fs::read_to_string(full.join("metrics.jsonl")).unwrap();
    let recs: Vec<serde_json::Value> = metrics
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(recs.len(), 4, "one record per update");
    for r in &recs {
        for key in [
            "losses/behaviour",
            "losses/domain",
            "tp/domain_accuracy",
            "tp/expert_accuracy",
            "charts/reward_mean",
        ] {
            assert!(
                r[key].as_f64().is_some_and(f64::is_finite),
                "{key} missing or not finite: {r}"
            );
        }
    }
}

/// Trains `cfg_text` in `--serial` mode to its end, copies the run as it stood right after its
/// checkpoint at update `cut`, resumes that copy, and checks that both end with the same policy
/// (at update `updates`) and the same final evaluation. Returns the uninterrupted run's folder.
fn assert_serial_resume_is_bit_exact(
    name: &str,
    cfg_text: &str,
    cut: u64,
    updates: u64,
) -> std::path::PathBuf {
    let dir = scratch(name);
    let cfg = write_config(&dir, cfg_text);
    let full = dir.join("full");
    train_serial(&cfg, &full);
    // The interrupted twin: the same run as it stood right after checkpoint `cut`.
    let cut_dir = dir.join("cut");
    std::fs::create_dir_all(cut_dir.join("checkpoints")).unwrap();
    for f in ["config.toml", "run_id"] {
        std::fs::copy(full.join(f), cut_dir.join(f)).unwrap();
    }
    for f in [
        format!("ckpt-{cut:08}.safetensors"),
        format!("serial-actors-{cut:08}.json"),
    ] {
        std::fs::copy(
            full.join("checkpoints").join(&f),
            cut_dir.join("checkpoints").join(&f),
        )
        .unwrap();
    }
    let out = run_dail(
        &["resume", "--run", cut_dir.to_str().unwrap(), "--serial"],
        Duration::from_secs(300),
    );
    assert!(out.status.success(), "{}", show(&out));
    let a = read_json(&full.join("final_policy.json"));
    let b = read_json(&cut_dir.join("final_policy.json"));
    assert_eq!(a["policy_version"], updates);
    assert_eq!(
        a, b,
        "resumed parameters differ from the uninterrupted run's"
    );
    let (sa, sb) = (
        read_json(&full.join("summary.json")),
        read_json(&cut_dir.join("summary.json")),
    );
    assert_eq!(sa["eval_mean"], sb["eval_mean"]);
    full
}

/// `dail train --config CFG --serial --out RUN`, which must succeed.
fn train_serial(cfg: &std::path::Path, run: &std::path::Path) {
    let out = run_dail(
        &[
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--serial",
            "--out",
            run.to_str().unwrap(),
        ],
        Duration::from_secs(300),
    );
    assert!(out.status.success(), "{}", show(&out));
}
