//! The Adroit tasks end to end: demonstrations from the DAPG data (read from `shared/` beside
//! the workspace, as the unit tests do), frame strips, and a short DAIL-GAN Door training
//! through the real learner and actor processes.

use std::path::{Path, PathBuf};
use std::time::Duration;

use dail_tests::{read_json, run_dail, run_dail_env, scratch, show, train_ok, write_config};

/// The DAPG data folder the tests use (`$DAIL_SHARED_DIR/data/adroit`, default `shared/` beside
/// the workspace), or a panic naming it.
fn shared_adroit() -> PathBuf {
    let dir = dail_common::dapg::shared_adroit_dir();
    assert!(
        dir.join(dail_common::dapg::DOOR_HUMAN_DEMOS).is_file(),
        "{} has no DAPG data: these tests need shared/data/adroit/ beside the workspace \
         (or DAIL_SHARED_DIR set to the shared/ folder)",
        dir.display()
    );
    dir
}

/// `dail demos --env E --out DIR/E.npz`, checked; returns the path.
fn make_demos(dir: &Path, env: &str) -> PathBuf {
    shared_adroit();
    let out = dir.join(format!("{env}.npz"));
    let r = run_dail(
        &["demos", "--env", env, "--out", out.to_str().unwrap()],
        Duration::from_secs(120),
    );
    assert!(r.status.success(), "{}", show(&r));
    out
}

#[test]
fn demos_for_door_and_hammer_from_the_dapg_data() {
    let dir = scratch("adroit-demos");
    let door = read_json(&make_demos(&dir, "door").with_extension("json"));
    assert_eq!(door["env_id"], "AdroitHandDoor-v1");
    assert_eq!(door["episodes"], 20);
    assert_eq!(
        (door["obs_dim"].as_u64(), door["act_dim"].as_u64()),
        (Some(39), Some(28))
    );
    assert!(
        door["source"]
            .as_str()
            .unwrap()
            .contains("aravindr93/hand_dapg"),
        "{door}"
    );
    let hammer = read_json(&make_demos(&dir, "hammer").with_extension("json"));
    assert_eq!(hammer["env_id"], "AdroitHandHammer-v1");
    assert_eq!(hammer["episodes"], 20);
    assert!(
        hammer["expert_return_mean"].as_f64().unwrap() > 15_000.0,
        "{hammer}"
    );
    // Without the DAPG data: one line naming where it was looked for.
    let out = run_dail_env(
        &[
            "demos",
            "--env",
            "door",
            "--out",
            dir.join("x.npz").to_str().unwrap(),
        ],
        &[("DAIL_SHARED_DIR", "/nonexistent/shared")],
        Duration::from_secs(60),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{}", show(&out));
    assert!(
        stderr.contains("/nonexistent/shared/data/adroit/door_human_demos.npz"),
        "{stderr}"
    );
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
}

/// Width, height, distinct colours and non-black fraction of a strip, and whether its first
/// and last frame differ.
fn strip_stats(path: &Path, frame: (usize, usize), gap: usize) -> (u32, u32, usize, f64, bool) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .expect("a PNG header");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("a PNG frame");
    assert_eq!(info.color_type, png::ColorType::Rgb);
    let (w, h) = (info.width as usize, info.height as usize);
    let px = |x: usize, y: usize| &buf[(y * w + x) * 3..(y * w + x) * 3 + 3];
    let mut colours = std::collections::HashSet::new();
    let mut lit = 0usize;
    for y in 0..h {
        for x in 0..w {
            colours.insert(px(x, y).to_vec());
            lit += usize::from(px(x, y) != [0, 0, 0]);
        }
    }
    let cols = (w + gap) / (frame.0 + gap);
    let last_x = (cols - 1) * (frame.0 + gap);
    let differ = (0..frame.1)
        .flat_map(|y| (0..frame.0).map(move |x| (x, y)))
        .filter(|&(x, y)| px(x, y) != px(last_x + x, y))
        .count();
    (
        info.width,
        info.height,
        colours.len(),
        lit as f64 / (w * h) as f64,
        differ > frame.0 * frame.1 / 100,
    )
}

/// `dail render` draws Door and Hammer strips of the DAPG experts: the PNG has the size of its
/// frames, many colours, is neither black nor blank, and the episode moves between the first
/// and last frame.
#[test]
fn render_strips_of_the_experts() {
    shared_adroit();
    let dir = scratch("adroit-render");
    for (task, frames, extra) in [
        ("door", 3, vec![]),
        ("hammer", 2, vec!["--domain", "learner"]),
    ] {
        let out = dir.join(format!("{task}.png"));
        let n = frames.to_string();
        let mut args = vec![
            "render",
            "--policy",
            "expert",
            "--task",
            task,
            "--frames",
            &n,
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend(extra);
        let r = run_dail(&args, Duration::from_secs(120));
        assert!(r.status.success(), "{}", show(&r));
        let (w, h, colours, lit, moved) = strip_stats(&out, (320, 240), 4);
        assert_eq!((w, h), (frames * 320 + (frames - 1) * 4, 240), "{task}");
        assert!(colours >= 1000, "{task}: only {colours} colours");
        assert!(
            (0.3..0.99).contains(&lit),
            "{task}: {:.1} % not black",
            100.0 * lit
        );
        assert!(moved, "{task}: the first and the last frame are the same");
    }
}

/// A few thousand steps of DAIL-GAN on Door (demos from the DAPG human data) through the real
/// learner and actor processes, in the learner domain with the shifted panel friction: the
/// discriminator trains, and the summary reports return and success rate; `dail eval` and
/// `dail render` take the run.
#[test]
fn dail_gan_door_short_run_through_real_processes() {
    let dir = scratch("adroit-dail-gan");
    let demos = make_demos(&dir, "door");
    let cfg = write_config(
        &dir,
        &format!(
            "task = \"door\"\nalgo = \"dail-gan\"\nactors = 2\n[run]\ntotal_env_steps = 4000\n\
             eval_every_steps = 2000\neval_episodes = 2\nfinal_eval_episodes = 4\n\
             [trpo]\nbatch_steps = 2000\n[demos]\nexpert = \"{}\"\n",
            demos.display()
        ),
    );
    // Where `dail report` looks for seed 0 of method dail-gan.
    let run = dir.join("report").join("runs").join("door-dail-gan-s0");
    train_ok(&cfg, &run, Duration::from_secs(600));
    let resolved = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(
        resolved.contains("[learner_domain]\ndoor_panel_friction = 4.0"),
        "{resolved}"
    );
    let s = read_json(&run.join("summary.json"));
    assert_eq!(
        (s["task"].as_str(), s["algo"].as_str()),
        (Some("door"), Some("dail-gan"))
    );
    assert_eq!(s["updates"], 2, "{s}");
    assert_eq!(s["eval_episodes"], 4);
    assert!(s["eval_mean"].as_f64().is_some_and(f64::is_finite), "{s}");
    let sr = s["eval_success_rate"]
        .as_f64()
        .expect("Door reports a success rate");
    assert!((0.0..=1.0).contains(&sr), "{s}");
    let metrics = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    let recs: Vec<serde_json::Value> = metrics
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(recs.len(), 2);
    for r in &recs {
        for key in [
            "losses/discriminator",
            "losses/feature",
            "gan/d_expert",
            "losses/policy_kl",
        ] {
            assert!(r[key].as_f64().is_some_and(f64::is_finite), "{key}: {r}");
        }
    }
    assert!(recs
        .iter()
        .any(|r| r["charts/eval_success_rate"].as_f64().is_some()));
    let e = run_dail(
        &[
            "eval",
            "--run",
            run.to_str().unwrap(),
            "--episodes",
            "2",
            "--json",
        ],
        Duration::from_secs(120),
    );
    assert!(e.status.success(), "{}", show(&e));
    let ej: serde_json::Value = serde_json::from_slice(&e.stdout).unwrap();
    assert!(ej["eval_success_rate"].as_f64().is_some(), "{ej}");
    let r = run_dail(
        &["render", "--run", run.to_str().unwrap(), "--frames", "2"],
        Duration::from_secs(120),
    );
    assert!(r.status.success(), "{}", show(&r));
    let (w, h, ..) = strip_stats(&run.join("frames.png"), (320, 240), 4);
    assert_eq!((w, h), (644, 240));
    // The report shows the paper's high-dim numbers and the success rate beside the return.
    let report = dir.join("report");
    let r = run_dail(
        &[
            "report",
            "--tasks",
            "door",
            "--methods",
            "dail-gan",
            "--seeds",
            "0",
            "--collect-only",
            "--out",
            report.to_str().unwrap(),
        ],
        Duration::from_secs(120),
    );
    assert!(r.status.success(), "{}", show(&r));
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    assert!(
        md.contains("| door | 2449.06 ± 1175.25 | -65.19 ± 0.77 | -33.51 ± 8.87 |"),
        "{md}"
    );
    assert!(md.contains("Success rate (%"), "{md}");
    let results = read_json(&report.join("results.json"));
    assert!(
        results["results"][0]["success_rate"].as_f64().is_some(),
        "{results}"
    );
}
