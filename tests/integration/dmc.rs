//! The dm_control swing-up tasks through the real binaries: the scripted pendulum and acrobot
//! experts' demonstrations, every algorithm and control on GWIL's pair `dmc-pendulum-cartpole`, and
//! `dail report` collecting them.

use std::path::{Path, PathBuf};
use std::time::Duration;

use dail_tests::{read_json, run_dail, scratch, show, train_ok, write_config};

/// The committed demonstrations of a dm_control env (`dail demos --env …`).
fn committed_demos(short: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../demos")
        .join(format!("{short}.npz"));
    assert!(
        p.is_file(),
        "{} is missing: it is committed (made by `dail demos --env {short}`)",
        p.display()
    );
    p
}

/// `dail demos --env dmc-pendulum --scripted`: the hand-made controller's episodes meet the
/// success rule (the goal held over the last 100 steps), and the metadata says where they came
/// from.
fn scripted_pendulum_demos(dir: &Path) -> PathBuf {
    let out = dir.join("dmc-pendulum.npz");
    let o = run_dail(
        &[
            "demos",
            "--env",
            "dmc-pendulum",
            "--scripted",
            "--episodes",
            "3",
            "--out",
            out.to_str().unwrap(),
        ],
        Duration::from_secs(120),
    );
    assert!(o.status.success(), "{}", show(&o));
    let meta = read_json(&out.with_extension("json"));
    assert_eq!(meta["env_id"], "dm_control/pendulum-swingup-v0");
    assert_eq!(meta["episodes"], 3);
    assert!(
        meta["source"].as_str().unwrap().contains("--scripted"),
        "{meta}"
    );
    // Held upright over the last 100 of 1000 steps: at least 70 of the return.
    assert!(
        meta["expert_return_mean"].as_f64().unwrap() > 70.0,
        "{meta}"
    );
    out
}

/// Every algorithm and control trains on `dmc-pendulum-cartpole` through learner and actor
/// processes (two updates of 4000 steps each), is evaluated in the learner domain for the
/// 1000-step episodes of the swing-up, and `dail report` collects all of them into one row.
#[test]
fn every_method_runs_on_a_swing_up_pair_and_the_report_collects_it() {
    let dir = scratch("dmc-methods");
    let expert = scripted_pendulum_demos(&dir);
    let learner = committed_demos("dmc-cartpole");
    let tp = format!(
        "[dail_gan_tp]\nnon_expert = \"{}\"\n",
        committed_demos("dmc-pendulum-random").display()
    );
    let report = dir.join("report");
    let random_pendulum = committed_demos("dmc-pendulum-random");
    let methods = [
        ("trpo", "trpo", "", &expert),
        ("dail-gan", "dail-gan", "", &expert),
        ("dail-gan-tp", "dail-gan-tp", tp.as_str(), &expert),
        ("gwil", "gwil", "", &expert),
        // Fused GW on the task's shared coordinates (the pole angle, a task default).
        ("gwil-fused", "gwil", "[gwil]\nfused_alpha = 0.5\n", &expert),
        // The wrong-expert control: GWIL fed a random pendulum's episodes.
        ("gwil-wrong-expert", "gwil", "", &random_pendulum),
        ("gail", "gail", "", &expert),
        ("bc", "bc", "", &expert),
        (
            "const+1",
            "const-reward",
            "[const_reward]\nvalue = 1.0\n",
            &expert,
        ),
        (
            "const-1",
            "const-reward",
            "[const_reward]\nvalue = -1.0\n",
            &expert,
        ),
        ("random", "random", "", &expert),
        ("gama-pa", "gama-pa", "", &expert),
    ];
    for (label, algo, extra, expert) in methods {
        let cfg = write_config(
            &dir,
            &format!(
                "task = \"dmc-pendulum-cartpole\"\nalgo = \"{algo}\"\nactors = 2\n\
                 [run]\ntotal_env_steps = 8000\neval_every_steps = 4000\neval_episodes = 1\n\
                 final_eval_episodes = 2\n[trpo]\nbatch_steps = 4000\n\
                 [demos]\nexpert = \"{}\"\nlearner = \"{}\"\n{extra}",
                expert.display(),
                learner.display()
            ),
        );
        let run = report
            .join("runs")
            .join(format!("dmc-pendulum-cartpole-{label}-s0"));
        train_ok(&cfg, &run, Duration::from_secs(300));
        let s = read_json(&run.join("summary.json"));
        assert_eq!(s["task"], "dmc-pendulum-cartpole", "{label}: {s}");
        assert_eq!(s["eval_episodes"], 2, "{label}: {s}");
        let mean = s["eval_mean"].as_f64().unwrap();
        // A swing-up episode earns at most 1 per step for 1000 steps.
        assert!((0.0..=1000.0).contains(&mean), "{label}: {s}");
        if !matches!(algo, "bc" | "random" | "gama-pa") {
            assert_eq!(s["updates"], 2, "{label}: {s}");
        }
    }
    let o = run_dail(
        &[
            "report",
            "--tasks",
            "dmc-pendulum-cartpole",
            "--methods",
            "trpo",
            "dail-gan",
            "dail-gan-tp",
            "gwil",
            "gwil-fused",
            "gwil-wrong-expert",
            "gail",
            "bc",
            "const+1",
            "const-1",
            "random",
            "gama-pa",
            "--seeds",
            "0",
            "--out",
            report.to_str().unwrap(),
            "--collect-only",
        ],
        Duration::from_secs(120),
    );
    assert!(o.status.success(), "{}", show(&o));
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    let row = md
        .lines()
        .find(|l| l.starts_with("| dmc-pendulum-cartpole |"))
        .unwrap_or_else(|| panic!("no dmc-pendulum-cartpole row:\n{md}"));
    let cells: Vec<&str> = row.split('|').map(str::trim).collect();
    // task, three paper columns (none for this task), then every method: each a figure.
    let figures = cells.iter().filter(|c| c.contains(" ± ")).count();
    assert_eq!(figures, methods.len(), "{row}");
    // The margin table measures GWIL against its own wrong-expert control too, and gives the
    // control no margin of its own.
    let head = md
        .lines()
        .find(|l| l.starts_with("| task | best control | trpo |"))
        .unwrap_or_else(|| panic!("no margin table:\n{md}"));
    assert!(head.contains("| gwil |"), "{head}");
    assert!(!head.contains("gwil-wrong-expert"), "{head}");
}

/// `dail demos --random`: the wrong-expert control's episodes are every episode of a
/// uniform-random policy (none filtered), and they score like one: a random pendulum almost
/// never reaches upright.
#[test]
fn random_demos_keep_every_episode_of_a_random_policy() {
    let dir = scratch("dmc-random-demos");
    let out = dir.join("dmc-pendulum-random.npz");
    let o = run_dail(
        &[
            "demos",
            "--env",
            "dmc-pendulum",
            "--random",
            "--episodes",
            "5",
            "--out",
            out.to_str().unwrap(),
        ],
        Duration::from_secs(120),
    );
    assert!(o.status.success(), "{}", show(&o));
    let meta = read_json(&out.with_extension("json"));
    assert_eq!(meta["episodes"], 5, "{meta}");
    assert!(
        meta["success_criterion"]
            .as_str()
            .unwrap()
            .contains("every episode of a uniform-random policy"),
        "{meta}"
    );
    let random = meta["expert_return_mean"].as_f64().unwrap();
    let expert = read_json(&committed_demos("dmc-pendulum").with_extension("json"));
    assert!(
        random < 0.2 * expert["expert_return_mean"].as_f64().unwrap(),
        "random {random} vs {expert}"
    );
}

/// `dail demos --env dmc-acrobot --scripted`: the planner's episode meets the success rule and
/// holds the arm up — a return far above the TRPO expert's 93 (`demos/dmc-acrobot-trpo.json`)
/// —, the metadata names the planner, and it is the committed file's first episode action for
/// action (the planner is deterministic for any thread count, and episode 0 is seed 0's first
/// attempt whatever the episode count).
#[test]
fn the_acrobot_planner_records_an_episode_that_holds_the_arm_up() {
    let dir = scratch("dmc-acrobot-planner");
    let out = dir.join("dmc-acrobot.npz");
    let o = run_dail(
        &[
            "demos",
            "--env",
            "dmc-acrobot",
            "--scripted",
            "--episodes",
            "1",
            "--out",
            out.to_str().unwrap(),
        ],
        Duration::from_secs(600),
    );
    assert!(o.status.success(), "{}", show(&o));
    let meta = read_json(&out.with_extension("json"));
    assert_eq!(meta["env_id"], "dm_control/acrobot-swingup-v0", "{meta}");
    assert!(
        meta["source"].as_str().unwrap().contains("acrobot_planner"),
        "{meta}"
    );
    let planner = meta["expert_return_mean"].as_f64().unwrap();
    let trpo = read_json(&committed_demos("dmc-acrobot-trpo").with_extension("json"));
    assert!(
        planner > 3.0 * trpo["expert_return_mean"].as_f64().unwrap(),
        "planner {planner} vs {trpo}"
    );
    let expect = dail_common::demos::DemoExpectation {
        env_id: "dm_control/acrobot-swingup-v0",
        obs_dim: 6,
        act_dim: 1,
        discrete_actions: None,
    };
    let new = dail_common::demos::Demos::load(&out, &expect).unwrap();
    let committed =
        dail_common::demos::Demos::load(&committed_demos("dmc-acrobot"), &expect).unwrap();
    let (start, len) = committed.episode(0);
    assert_eq!(new.episode(0), (0, len));
    assert_eq!(new.actions, committed.actions[start..start + len]);
    assert_eq!(new.episode_return(0), committed.episode_return(0));
}
