//! What a run leaves for a person: `metrics.csv`, learning-curve and behaviour PNGs, `dail eval`'s
//! `eval.md` / `eval.json`, and `dail report`'s tables and plots regenerated from finished runs.

use std::path::Path;
use std::time::Duration;

use dail_tests::{read_json, run_dail, scratch, show, train_ok, write_config};

/// Width, height, number of distinct colours and the fraction of pixels that are not the
/// background (the top-left pixel) of a PNG.
pub(crate) fn png_stats(path: &Path) -> (u32, u32, usize, f64) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder.read_info().expect("a PNG header");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("a PNG frame");
    let channels = info.color_type.samples();
    let pixels: Vec<&[u8]> = buf[..info.buffer_size()].chunks(channels).collect();
    let background = pixels[0];
    let other = pixels.iter().filter(|p| **p != background).count();
    let distinct: std::collections::HashSet<&[u8]> = pixels.iter().copied().collect();
    (
        info.width,
        info.height,
        distinct.len(),
        other as f64 / pixels.len() as f64,
    )
}

/// A PNG of the given size that shows something: many colours, neither blank nor a solid block.
pub(crate) fn assert_sensible_png(path: &Path, size: (u32, u32)) {
    assert!(path.is_file(), "{} missing", path.display());
    let (w, h, colours, ink) = png_stats(path);
    assert_eq!((w, h), size, "{}", path.display());
    assert!(colours >= 8, "{}: only {colours} colours", path.display());
    assert!(
        (0.02..0.9).contains(&ink),
        "{}: {:.1} % non-background pixels",
        path.display(),
        100.0 * ink
    );
}

/// A short serial CartPole TRPO run with evaluations every 1024 steps.
fn short_run(dir: &Path, name: &str, seed: u64) -> std::path::PathBuf {
    let root = format!("{}/..", env!("CARGO_MANIFEST_DIR"));
    let cfg = write_config(
        dir,
        &format!("task = \"cartpole\"\nactors = 2\n[run]\ntotal_env_steps = 4096\neval_every_steps = 1024\neval_episodes = 5\ntarget_return = 1000.0\n[demos]\nexpert = \"{root}/demos/cartpole.npz\"\n"),
    );
    let run = dir.join(name);
    let out = run_dail(
        &[
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--seed",
            &seed.to_string(),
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

/// `metrics.csv` holds one row per `metrics.jsonl` record under a header with the index columns
/// first and every namespaced metric.
#[test]
fn metrics_csv_mirrors_metrics_jsonl() {
    let dir = scratch("outputs-csv");
    let run = short_run(&dir, "run", 0);
    let csv = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    let jsonl = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        header[..5],
        [
            "update",
            "policy_version",
            "env_steps",
            "env_steps_trained",
            "wall_s"
        ]
    );
    for k in [
        "charts/episodic_return",
        "charts/eval_return",
        "losses/policy_kl",
        "losses/value",
        "perf/env_steps_per_s",
        "transport/stale_fragments",
    ] {
        assert!(header.contains(&k), "{k} missing from {header:?}");
    }
    for h in &header[5..] {
        assert!(h.contains('/'), "metric `{h}` is not namespaced");
    }
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), jsonl.lines().count());
    assert_eq!(rows.len(), 4);
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), header.len(), "row {i}: {r:?}");
        assert_eq!(r[0], (i + 1).to_string());
    }
}

/// `dail plot` draws the learning curves of two seeds (mean and band) and the behaviour trace
/// of one run as PNGs of the documented sizes that are not blank.
#[test]
fn plots_are_sensible_pngs() {
    let dir = scratch("outputs-plots");
    let a = short_run(&dir, "s0", 0);
    let b = short_run(&dir, "s1", 1);
    let curves = dir.join("curves.png");
    let out = run_dail(
        &[
            "plot",
            "--run",
            a.to_str().unwrap(),
            b.to_str().unwrap(),
            "--out",
            curves.to_str().unwrap(),
        ],
        Duration::from_secs(60),
    );
    assert!(out.status.success(), "{}", show(&out));
    assert_sensible_png(&curves, (1280, 480));

    let out = run_dail(
        &["plot", "--run", a.to_str().unwrap()],
        Duration::from_secs(60),
    );
    assert!(out.status.success(), "{}", show(&out));
    assert_sensible_png(&a.join("learning_curve.png"), (1280, 480));

    let out = run_dail(
        &["plot", "--run", a.to_str().unwrap(), "--trace"],
        Duration::from_secs(60),
    );
    assert!(out.status.success(), "{}", show(&out));
    assert_sensible_png(&a.join("trace.png"), (1280, 800));

    let out = run_dail(
        &["plot", "--run", a.to_str().unwrap(), b.to_str().unwrap()],
        Duration::from_secs(60),
    );
    assert!(
        !out.status.success(),
        "several runs need --out: {}",
        show(&out)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("--out"));
}

/// A cross-domain DAIL-GAN run: its metrics carry the discriminator and feature losses, and its
/// trace puts the Pendulum demonstration beside the CartPole policy.
#[test]
fn dail_gan_trace_across_domains() {
    let dir = scratch("outputs-dail-gan");
    let root = format!("{}/..", env!("CARGO_MANIFEST_DIR"));
    let cfg = write_config(
        &dir,
        &format!("task = \"pendulum-cartpole\"\nalgo = \"dail-gan\"\nactors = 2\n[run]\ntotal_env_steps = 2048\neval_every_steps = 1024\neval_episodes = 5\n[demos]\nexpert = \"{root}/demos/pendulum.npz\"\n"),
    );
    let run = dir.join("run");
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
    let csv = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    for k in [
        "losses/discriminator",
        "losses/feature",
        "charts/reward_mean",
    ] {
        assert!(header.split(',').any(|h| h == k), "{k} missing: {header}");
    }
    let out = run_dail(
        &["plot", "--run", run.to_str().unwrap(), "--trace"],
        Duration::from_secs(60),
    );
    assert!(out.status.success(), "{}", show(&out));
    assert_sensible_png(&run.join("trace.png"), (1280, 800));
}

/// `dail eval` writes `eval.json` (every episode) and `eval.md` into the run directory.
#[test]
fn eval_writes_markdown_and_json() {
    let dir = scratch("outputs-eval");
    let run = short_run(&dir, "run", 0);
    let out = run_dail(
        &["eval", "--run", run.to_str().unwrap(), "--episodes", "7"],
        Duration::from_secs(60),
    );
    assert!(out.status.success(), "{}", show(&out));
    let e = read_json(&run.join("eval.json"));
    assert_eq!(e["eval_episodes"], 7);
    assert_eq!(e["returns"].as_array().unwrap().len(), 7);
    assert_eq!(e["lengths"].as_array().unwrap().len(), 7);
    let md = std::fs::read_to_string(run.join("eval.md")).unwrap();
    let mean = format!("{:.2}", e["eval_mean"].as_f64().unwrap());
    assert!(
        md.contains("| cartpole | trpo | 0 | 7 | ") && md.contains(&mean),
        "{md}"
    );
}

/// A report run that was cut off (its summary missing, its checkpoints there) resumes from
/// its newest checkpoint instead of starting again: the run ends with the updates it was
/// configured for, its metrics go on from the checkpoint, and the report counts it.
#[test]
fn report_resumes_an_interrupted_run() {
    let dir = scratch("outputs-report-resume");
    let runs = dir.join("report").join("runs");
    std::fs::create_dir_all(&runs).unwrap();
    let cfg = write_config(
        &dir,
        "task = \"cartpole\"\nactors = 2\n[run]\ntotal_env_steps = 4096\n\
         target_return = 1000.0\ncheckpoint_every_updates = 2\nfinal_eval_episodes = 5\n",
    );
    let run = runs.join("cartpole-trpo-s0");
    train_ok(&cfg, &run, Duration::from_secs(300));
    // Cut off after update 2: no summary, no later checkpoint, the records of updates 1-2.
    std::fs::remove_file(run.join("summary.json")).unwrap();
    std::fs::remove_file(run.join("checkpoints").join("ckpt-00000004.safetensors")).unwrap();
    let metrics = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    let kept: Vec<&str> = metrics.lines().take(2).collect();
    std::fs::write(run.join("metrics.jsonl"), kept.join("\n") + "\n").unwrap();
    let report = dir.join("report");
    let out = run_dail(
        &[
            "report",
            "--tasks",
            "cartpole",
            "--methods",
            "trpo",
            "--seeds",
            "0",
            "--out",
            report.to_str().unwrap(),
        ],
        Duration::from_secs(300),
    );
    assert!(out.status.success(), "{}", show(&out));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("resuming the interrupted run"), "{stderr}");
    let s = read_json(&run.join("summary.json"));
    assert_eq!(s["updates"], 4, "{s}");
    assert_eq!(s["env_steps_trained"], 4096, "{s}");
    let updates: Vec<u64> = dail_tests::update_numbers(&run);
    assert_eq!(updates, vec![1, 2, 3, 4], "trained again from the start");
    let r = read_json(&report.join("results.json"));
    assert_eq!(r["results"][0]["per_seed_mean"][0], s["eval_mean"]);
}

/// `dail report --collect-only` regenerates `report.md`, `results.json` and the learning-curve
/// plots from finished runs without training anything.
#[test]
fn report_regenerates_tables_and_plots_from_runs() {
    let dir = scratch("outputs-report");
    let runs = dir.join("report").join("runs");
    std::fs::create_dir_all(&runs).unwrap();
    for seed in [0, 1] {
        short_run(&runs, &format!("cartpole-trpo-s{seed}"), seed);
    }
    let report = dir.join("report");
    let out = run_dail(
        &[
            "report",
            "--tasks",
            "cartpole",
            "--methods",
            "trpo",
            "--seeds",
            "0",
            "1",
            "--collect-only",
            "--out",
            report.to_str().unwrap(),
        ],
        Duration::from_secs(120),
    );
    assert!(out.status.success(), "{}", show(&out));
    // The cell is the two runs' pooled mean ± std (equal episode counts).
    let (m, v): (Vec<f64>, Vec<f64>) = [0, 1]
        .iter()
        .map(|seed| {
            let s = read_json(
                &runs
                    .join(format!("cartpole-trpo-s{seed}"))
                    .join("summary.json"),
            );
            let (m, sd) = (
                s["eval_mean"].as_f64().unwrap(),
                s["eval_std"].as_f64().unwrap(),
            );
            (m, sd * sd + m * m)
        })
        .unzip();
    let mean = (m[0] + m[1]) / 2.0;
    let std = ((v[0] + v[1]) / 2.0 - mean * mean).max(0.0).sqrt();
    let trpo_cell = format!("| cartpole | — | — | — | {mean:.2} ± {std:.2} |");
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    assert!(md.contains(&format!("{trpo_cell}\n")), "{trpo_cell}:\n{md}");
    assert!(md.contains("![cartpole](curves-cartpole.png)"), "{md}");
    let r = read_json(&report.join("results.json"));
    assert_eq!(r["results"][0]["seeds"], serde_json::json!([0, 1]));
    assert_eq!(r["results"][0]["per_seed_mean"], serde_json::json!(m));
    let png = report.join("curves-cartpole.png");
    assert_sensible_png(&png, (1280, 480));
    let drawn = std::fs::metadata(&png).unwrap().modified().unwrap();

    // Rerun one method, keep the rest: a random-policy column (run now) beside the kept TRPO
    // one.
    let out = run_dail(
        &[
            "report",
            "--tasks",
            "cartpole",
            "--methods",
            "random",
            "--seeds",
            "0",
            "--actors",
            "1",
            "--keep-others",
            "--out",
            report.to_str().unwrap(),
        ],
        Duration::from_secs(120),
    );
    assert!(out.status.success(), "{}", show(&out));
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    let random = read_json(&runs.join("cartpole-random-s0").join("summary.json"));
    let random_cell = format!(
        " {:.2} ± {:.2} |\n",
        random["eval_mean"].as_f64().unwrap(),
        random["eval_std"].as_f64().unwrap()
    );
    assert!(md.contains(&format!("{trpo_cell}{random_cell}")), "{md}");
    assert!(
        md.contains("| task | paper TRPO | paper GAMA-PA | paper DAIL-GAN | trpo | random |"),
        "{md}"
    );
    assert!(
        md.contains("--methods trpo --collect-only`.")
            && md.contains("Then `dail report --seeds 0 --actors 1")
            && md.contains("--methods random --keep-others`"),
        "both commands: {md}"
    );
    let r = read_json(&report.join("results.json"));
    assert_eq!(r["results"].as_array().unwrap().len(), 2, "{r}");
    assert_eq!(r["commands"].as_array().unwrap().len(), 2, "{r}");
    assert_eq!(
        std::fs::metadata(&png).unwrap().modified().unwrap(),
        drawn,
        "--keep-others leaves the curves as they were"
    );
    assert!(
        md.contains("![cartpole](curves-cartpole.png)")
            && md.contains("do not show the runs of the last command"),
        "the kept plot, marked as earlier: {md}"
    );
}
