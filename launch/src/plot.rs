//! `dail plot`: learning curves of runs (several seeds: mean and min–max band) and the
//! behaviour trace of one run beside its expert demonstration (the paper's Figures 4–6), as PNG;
//! `dail render`: frame strips of Adroit episodes (Figures 7–8; the frames are rendered by
//! `dail_actor::env::adroit::render`).
//!
//! Text is drawn with DejaVu Sans compiled into the binary (plotters' `ab_glyph` backend), so
//! plotting needs no system fonts.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Once;

use anyhow::{anyhow, bail, Context, Result};
use dail_actor::env::env_spec;
use dail_common::atomic_write::write_atomic;
use dail_common::config::Config;
use dail_common::demos::{DemoExpectation, Demos};
use dail_common::seeding::final_eval_seed;
use dail_learner::run_files::{read_json, Summary, CONFIG_FILE, METRICS_FILE, SUMMARY_FILE};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::cli::{PlotArgs, RenderArgs};

/// Size of a learning-curve PNG.
pub const CURVES_SIZE: (u32, u32) = (1280, 480);
/// Size of a behaviour-trace PNG.
pub const TRACE_SIZE: (u32, u32) = (1280, 800);

/// Matplotlib's `tab10`, so that the plots look like the ones readers know.
pub(crate) const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

pub(crate) type DrawResult = std::result::Result<(), Box<dyn std::error::Error>>;

pub(crate) fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

/// One run directory: its config, summary (if finished) and metrics records.
#[derive(Debug, Clone)]
pub struct RunData {
    /// The run directory.
    pub dir: PathBuf,
    /// Its resolved config.
    pub cfg: Config,
    /// `summary.json`, if the run finished.
    pub summary: Option<Summary>,
    /// `metrics.jsonl`, the surviving lineage (see [`lineage`]).
    pub records: Vec<serde_json::Value>,
}

impl RunData {
    /// Reads a run directory.
    pub fn load(dir: &Path) -> Result<Self> {
        if !dir.is_dir() {
            bail!("run directory {} does not exist", dir.display());
        }
        let cfg = Config::load(&dir.join(CONFIG_FILE), "cartpole")?;
        let summary = read_json(&dir.join(SUMMARY_FILE)).ok();
        let path = dir.join(METRICS_FILE);
        let text = std::fs::read_to_string(&path).with_context(|| path.display().to_string())?;
        let records = lineage(
            text.lines()
                .filter_map(|l| serde_json::from_str(l).ok())
                .collect(),
        );
        Ok(Self {
            dir: dir.to_path_buf(),
            cfg,
            summary,
            records,
        })
    }

    /// `(trained env steps, value)` of every record that has `key`.
    pub fn series(&self, key: &str) -> Vec<(f64, f64)> {
        self.records
            .iter()
            .filter_map(|r| Some((r["env_steps_trained"].as_f64()?, r[key].as_f64()?)))
            .filter(|(_, y)| y.is_finite())
            .collect()
    }

    /// Whether the run stopped because it reached its target (its curve then holds its last
    /// value to the end of the group's x range).
    fn solved(&self) -> bool {
        self.summary.as_ref().is_some_and(|s| s.reached_target)
    }
}

/// The records a run's result stands on: a learner restarted from a checkpoint appends records
/// from the checkpoint's update on, so a record replaces every earlier one of the same or a
/// later update.
pub fn lineage(records: Vec<serde_json::Value>) -> Vec<serde_json::Value> {
    let mut kept: Vec<serde_json::Value> = Vec::with_capacity(records.len());
    for r in records {
        let u = r["update"].as_u64().unwrap_or(0);
        while kept
            .last()
            .is_some_and(|k| k["update"].as_u64().unwrap_or(0) >= u)
        {
            kept.pop();
        }
        kept.push(r);
    }
    kept
}

/// Runs drawn as one curve (seeds of one method).
#[derive(Debug, Clone)]
pub struct Group {
    /// Legend label.
    pub label: String,
    /// Its runs.
    pub runs: Vec<RunData>,
}

/// A group's curve: at each x, the mean, min and max over the runs that cover it.
#[derive(Debug, Clone, PartialEq)]
struct Band {
    x: Vec<f64>,
    mean: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
}

/// Linear interpolation of a sorted series at `x` (`None` outside its range, unless `hold`:
/// then past its end it keeps its last value).
fn interp(s: &[(f64, f64)], x: f64, hold: bool) -> Option<f64> {
    let (first, last) = (s.first()?, s.last()?);
    if x < first.0 {
        return None;
    }
    if x >= last.0 {
        return (x == last.0 || hold).then_some(last.1);
    }
    let i = s.partition_point(|p| p.0 <= x);
    let (a, b) = (s[i - 1], s[i]);
    Some(a.1 + (b.1 - a.1) * (x - a.0) / (b.0 - a.0))
}

/// The band of `group`'s `key`; with `x_end`, a run that stopped at its target holds its last
/// value up to there (the end of the plot).
fn band(group: &Group, key: &str, x_end: Option<f64>) -> Option<Band> {
    let series: Vec<(Vec<(f64, f64)>, bool)> = group
        .runs
        .iter()
        .map(|r| {
            let mut s = r.series(key);
            let solved = r.solved() && x_end.is_some();
            if let (Some(&(x, y)), Some(end)) = (s.last(), x_end) {
                if solved && x < end {
                    s.push((end, y));
                }
            }
            (s, solved)
        })
        .filter(|(s, _)| !s.is_empty())
        .collect();
    if series.is_empty() {
        return None;
    }
    let mut xs: Vec<f64> = series
        .iter()
        .flat_map(|(s, _)| s.iter().map(|p| p.0))
        .collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    let mut b = Band {
        x: vec![],
        mean: vec![],
        lo: vec![],
        hi: vec![],
    };
    for x in xs {
        let ys: Vec<f64> = series
            .iter()
            .filter_map(|(s, hold)| interp(s, x, *hold))
            .collect();
        if ys.is_empty() {
            continue;
        }
        b.x.push(x);
        b.mean.push(ys.iter().sum::<f64>() / ys.len() as f64);
        b.lo.push(ys.iter().copied().fold(f64::INFINITY, f64::min));
        b.hi.push(ys.iter().copied().fold(f64::NEG_INFINITY, f64::max));
    }
    Some(b)
}

/// The part of a config that makes two runs "the same method": everything but the seed and
/// how the run was executed (actors, transport, supervision); demo files by file name.
fn method_key(cfg: &Config) -> BTreeMap<String, String> {
    let mut c = cfg.clone();
    c.seed = 0;
    c.actors = 0;
    c.transport = Default::default();
    c.supervision = Default::default();
    for p in [
        &mut c.demos.expert,
        &mut c.demos.learner,
        &mut c.dail_gan_tp.non_expert,
    ] {
        *p = Path::new(p.as_str())
            .file_name()
            .map_or(String::new(), |f| f.to_string_lossy().to_string());
    }
    let mut flat = BTreeMap::new();
    if let Ok(v) = toml::Value::try_from(&c) {
        flatten("", &v, &mut flat);
    }
    flat
}

fn flatten(prefix: &str, v: &toml::Value, out: &mut BTreeMap<String, String>) {
    match v {
        toml::Value::Table(t) => {
            for (k, x) in t {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, x, out);
            }
        }
        other => {
            out.insert(prefix.to_string(), other.to_string());
        }
    }
}

/// Groups runs by [`method_key`]; labels are `task algo`, plus the keys in which groups of the
/// same task and algorithm differ (the task is left out when all groups share it).
pub fn group_runs(runs: Vec<RunData>) -> Vec<Group> {
    let mut groups: Vec<(BTreeMap<String, String>, Vec<RunData>)> = vec![];
    for r in runs {
        let key = method_key(&r.cfg);
        match groups.iter_mut().find(|(k, _)| *k == key) {
            Some((_, rs)) => rs.push(r),
            None => groups.push((key, vec![r])),
        }
    }
    let one_task = groups
        .iter()
        .all(|(_, rs)| rs[0].cfg.task == groups[0].1[0].cfg.task);
    let labels: Vec<String> = groups
        .iter()
        .map(|(key, rs)| {
            let c = &rs[0].cfg;
            let mut label = if one_task {
                c.algo.clone()
            } else {
                format!("{} {}", c.task, c.algo)
            };
            let siblings: Vec<&BTreeMap<String, String>> = groups
                .iter()
                .filter(|(k, g)| k != key && g[0].cfg.task == c.task && g[0].cfg.algo == c.algo)
                .map(|(k, _)| k)
                .collect();
            let diff: Vec<String> = key
                .iter()
                .filter(|(k, v)| siblings.iter().any(|s| s.get(*k) != Some(v)))
                .map(|(k, v)| format!("{k}={}", v.trim_matches('"')))
                .collect();
            if !diff.is_empty() {
                label = format!("{label} ({})", diff.join(", "));
            }
            label
        })
        .collect();
    groups
        .into_iter()
        .zip(labels)
        .map(|((_, runs), label)| Group { label, runs })
        .collect()
}

/// `dail plot`.
pub fn plot(a: PlotArgs) -> Result<()> {
    if a.trace {
        if a.run.len() != 1 {
            bail!("--trace plots one run (got {})", a.run.len());
        }
        let run = &a.run[0];
        let out = a.out.clone().unwrap_or_else(|| run.join("trace.png"));
        trace(run, a.demos.as_deref(), &out)?;
        eprintln!("dail plot: wrote {}", out.display());
        return Ok(());
    }
    let out = match (&a.out, a.run.as_slice()) {
        (Some(o), _) => o.clone(),
        (None, [one]) => one.join("learning_curve.png"),
        (None, _) => bail!("--out is needed with several runs"),
    };
    let runs = a
        .run
        .iter()
        .map(|d| RunData::load(d))
        .collect::<Result<Vec<_>>>()?;
    let groups = group_runs(runs);
    let tasks: Vec<&str> = groups.iter().map(|g| g.runs[0].cfg.task.as_str()).collect();
    let title = if tasks.iter().all(|t| *t == tasks[0]) {
        tasks[0].to_string()
    } else {
        "learning curves".to_string()
    };
    curves(&groups, &title, &out)?;
    eprintln!("dail plot: wrote {}", out.display());
    Ok(())
}

/// Draws the learning curves of `groups` into `out` ([`CURVES_SIZE`]): evaluation return on the
/// left, training episodes' return on the right, against trained env steps.
pub fn curves(groups: &[Group], title: &str, out: &Path) -> Result<()> {
    // (metric, caption, whether a run that reached its target holds its last value: true for
    // the evaluation, which is what the target is judged on)
    let panels = [
        (
            "charts/eval_return",
            "evaluation return (deterministic)",
            true,
        ),
        ("charts/episodic_return", "training episodes' return", false),
    ];
    let bands: Vec<Vec<Option<Band>>> = panels
        .iter()
        .map(|(key, _, hold)| {
            let x_end = groups
                .iter()
                .flat_map(|g| &g.runs)
                .flat_map(|r| r.series(key))
                .map(|p| p.0)
                .fold(f64::NEG_INFINITY, f64::max);
            let x_end = hold.then_some(x_end);
            groups.iter().map(|g| band(g, key, x_end)).collect()
        })
        .collect();
    if bands.iter().flatten().all(Option::is_none) {
        let dirs: Vec<String> = groups
            .iter()
            .flat_map(|g| g.runs.iter().map(|r| r.dir.display().to_string()))
            .collect();
        bail!(
            "no learning curve in {} (no update recorded yet; bc and random train offline)",
            dirs.join(", ")
        );
    }
    register_font();
    let labels: Vec<String> = groups
        .iter()
        .map(|g| match g.runs.len() {
            1 => g.label.clone(),
            n => format!("{} ({n} runs)", g.label),
        })
        .collect();
    let draw = |buf: &mut [u8]| -> DrawResult {
        let root = BitMapBackend::with_buffer(buf, CURVES_SIZE).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(title, ("sans-serif", 24))?;
        let rows = legend_rows(&root, &labels);
        let (plots, legend_area) = root.split_vertically(CURVES_SIZE.1 - 40 - 22 * rows as u32);
        let halves = plots.split_evenly((1, 2));
        for ((area, (_, name, _)), bs) in halves.iter().zip(panels).zip(&bands) {
            panel(area, name, bs)?;
        }
        legend(&legend_area, &labels)?;
        root.present()?;
        Ok(())
    };
    render(out, CURVES_SIZE, draw)
}

/// Draws into an RGB buffer and writes it as a PNG (best compression: the bands' blended
/// colours make the default encoding several times larger), atomically.
pub(crate) fn render(
    out: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&mut [u8]) -> DrawResult,
) -> Result<()> {
    let mut buf = vec![255u8; size.0 as usize * size.1 as usize * 3];
    draw(&mut buf).map_err(|e| anyhow!("{}: {e}", out.display()))?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| dir.display().to_string())?;
    }
    let mut bytes = Vec::new();
    let mut enc = png::Encoder::new(&mut bytes, size.0, size.1);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(png::Compression::Best);
    enc.set_filter(png::FilterType::Paeth);
    let encode = || -> std::result::Result<(), png::EncodingError> {
        let mut w = enc.write_header()?;
        w.write_image_data(&buf)?;
        w.finish()
    };
    encode().with_context(|| format!("{}: PNG encoding", out.display()))?;
    write_atomic(out, &bytes).with_context(|| out.display().to_string())
}

/// Font size of the legend.
const LEGEND_FONT: u32 = 14;

/// Where each legend entry (a coloured line and its label) goes: `(row, x)`, packed left to
/// right in rows under the panels.
fn legend_layout(area: &DrawingArea<BitMapBackend, Shift>, labels: &[String]) -> Vec<(usize, i32)> {
    let width = area.dim_in_pixel().0 as i32 - 40;
    let (mut row, mut x) = (0usize, 0i32);
    labels
        .iter()
        .map(|l| {
            let w = area
                .estimate_text_size(l, &("sans-serif", LEGEND_FONT).into_text_style(area))
                .map_or(8 * l.len() as i32, |(w, _)| w as i32)
                + 50;
            if x > 0 && x + w > width {
                row += 1;
                x = 0;
            }
            let at = (row, x);
            x += w;
            at
        })
        .collect()
}

fn legend_rows(area: &DrawingArea<BitMapBackend, Shift>, labels: &[String]) -> usize {
    legend_layout(area, labels)
        .last()
        .map_or(1, |(row, _)| row + 1)
}

fn legend(area: &DrawingArea<BitMapBackend, Shift>, labels: &[String]) -> DrawResult {
    for (i, (label, (row, x))) in labels.iter().zip(legend_layout(area, labels)).enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        let (x, y) = (x + 40, 12 + 22 * row as i32);
        area.draw(&PathElement::new(
            vec![(x, y + 8), (x + 24, y + 8)],
            color.stroke_width(3),
        ))?;
        area.draw(&Text::new(
            label.clone(),
            (x + 30, y),
            ("sans-serif", LEGEND_FONT),
        ))?;
    }
    Ok(())
}

fn panel(
    area: &DrawingArea<BitMapBackend, Shift>,
    name: &str,
    bands: &[Option<Band>],
) -> DrawResult {
    let present: Vec<&Band> = bands.iter().flatten().collect();
    if present.is_empty() {
        area.draw(&Text::new(
            format!("{name}: not recorded"),
            (40, 60),
            ("sans-serif", 18),
        ))?;
        return Ok(());
    }
    let (x0, x1) = bounds(present.iter().flat_map(|b| b.x.iter().copied()));
    let (y0, y1) = bounds(
        present
            .iter()
            .flat_map(|b| b.lo.iter().chain(&b.hi).copied()),
    );
    let mut chart = ChartBuilder::on(area)
        .caption(name, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc("trained env steps")
        .y_desc("return")
        .x_label_formatter(&|x| steps_label(*x, x1 - x0))
        .y_label_formatter(&|y| {
            if y1 - y0 > 10.0 {
                format!("{y:.0}")
            } else {
                format!("{y:.2}")
            }
        })
        .label_style(("sans-serif", 14))
        .draw()?;
    // Bands first, so that every mean line stays visible on top of them.
    let alpha = if present.len() > 3 { 0.12 } else { 0.2 };
    for (i, b) in bands.iter().enumerate() {
        let Some(b) = b else { continue };
        if b.lo != b.hi {
            let color = PALETTE[i % PALETTE.len()];
            let mut pts: Vec<(f64, f64)> = b.x.iter().copied().zip(b.hi.iter().copied()).collect();
            pts.extend(b.x.iter().copied().zip(b.lo.iter().copied()).rev());
            chart.draw_series(std::iter::once(Polygon::new(
                pts,
                color.mix(alpha).filled(),
            )))?;
        }
    }
    for (i, b) in bands.iter().enumerate() {
        let Some(b) = b else { continue };
        let color = PALETTE[i % PALETTE.len()];
        let line: Vec<(f64, f64)> = b.x.iter().copied().zip(b.mean.iter().copied()).collect();
        chart.draw_series(LineSeries::new(line.clone(), color.stroke_width(2)))?;
        if line.len() == 1 {
            chart.draw_series(line.iter().map(|p| Circle::new(*p, 4, color.filled())))?;
        }
    }
    Ok(())
}

/// `12k`, `2.5k`, `1.5M`: as many decimals as an axis spanning `range` needs.
fn steps_label(x: f64, range: f64) -> String {
    if x.abs() >= 1e6 {
        format!("{:.1}M", x / 1e6)
    } else if x.abs() >= 1e3 {
        if range < 2e4 {
            format!("{:.1}k", x / 1e3)
        } else {
            format!("{:.0}k", x / 1e3)
        }
    } else {
        format!("{x:.0}")
    }
}

/// The range of `v`, padded by 5 % (a flat series gets ±1).
fn bounds(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    });
    if !lo.is_finite() || !hi.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-9 {
        return (lo - 1.0, hi + 1.0);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// Names of the observation entries of the low-dimensional environments (Gymnasium's order);
/// other environments get `s0, s1, …`.
fn obs_names(env_id: &str, dim: usize) -> Vec<String> {
    let known: &[&str] = match env_id {
        "CartPole-v1" => &["x", "ẋ", "θ", "θ̇"],
        "Acrobot-v1" => &["cos θ1", "sin θ1", "cos θ2", "sin θ2", "θ̇1", "θ̇2"],
        "Pendulum-v1" => &["cos θ", "sin θ", "θ̇"],
        _ => &[],
    };
    (0..dim)
        .map(|i| known.get(i).map_or(format!("s{i}"), |s| s.to_string()))
        .collect()
}

/// One side of a trace: states and actions over time.
struct Side {
    title: String,
    env_id: String,
    obs: Vec<Vec<f32>>,
    act: Vec<Vec<f32>>,
    discrete: bool,
}

/// Draws the first expert demonstration and one deterministic episode of the run's final
/// policy into `out` ([`TRACE_SIZE`]).
pub fn trace(run: &Path, demos: Option<&Path>, out: &Path) -> Result<()> {
    let (cfg, policy, norm, _) = crate::run_dir::load_policy(run)?;
    if cfg.algo == "random" {
        bail!("--trace needs a trained policy; algo random acts uniformly at random");
    }
    let t = dail_actor::eval::trace(
        &policy,
        &norm,
        cfg.env_id(),
        &dail_actor::learner_domain(&cfg),
        final_eval_seed(cfg.seed),
    )?;
    let demo_path = demos.map_or_else(|| PathBuf::from(&cfg.demos.expert), Path::to_path_buf);
    let spec = env_spec(cfg.expert_env_id())?;
    let expect = DemoExpectation {
        env_id: spec.id,
        obs_dim: spec.obs_dim,
        act_dim: spec.action_space.dim(),
        discrete_actions: match spec.action_space {
            dail_actor::env::ActionSpace::Discrete(n) => Some(n),
            _ => None,
        },
    };
    let d = Demos::load(&demo_path, &expect).with_context(|| {
        format!(
            "the expert demonstrations of {} (pass --demos FILE if they moved)",
            run.display()
        )
    })?;
    let (start, len) = d.episode(0);
    let (od, ad) = (d.meta.obs_dim, d.meta.act_dim);
    let expert = Side {
        title: format!(
            "expert demonstration ({}, return {:.1})",
            spec.id,
            d.episode_return(0)
        ),
        env_id: spec.id.to_string(),
        obs: (start..start + len)
            .map(|r| d.observations[r * od..(r + 1) * od].to_vec())
            .collect(),
        act: (start..start + len)
            .map(|r| d.actions[r * ad..(r + 1) * ad].to_vec())
            .collect(),
        discrete: expect.discrete_actions.is_some(),
    };
    let learner = Side {
        title: format!(
            "learned policy ({}, return {:.1})",
            cfg.env_id(),
            t.episode_return
        ),
        env_id: cfg.env_id().to_string(),
        obs: t.observations,
        act: t.actions,
        discrete: env_spec(cfg.env_id())?.action_space.is_discrete(),
    };
    let title = format!(
        "{} · {} · seed {} — states and actions over one episode",
        cfg.task, cfg.algo, cfg.seed
    );
    register_font();
    let draw = |buf: &mut [u8]| -> DrawResult {
        let root = BitMapBackend::with_buffer(buf, TRACE_SIZE).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(&title, ("sans-serif", 24))?;
        let cells = root.split_evenly((2, 2));
        for (col, side) in [&expert, &learner].into_iter().enumerate() {
            let names = obs_names(&side.env_id, side.obs.first().map_or(0, Vec::len));
            lines(
                &cells[col],
                &format!("{}: states", side.title),
                &side.obs,
                &names,
            )?;
            if side.discrete {
                discrete_actions(
                    &cells[2 + col],
                    &format!("{}: actions", side.title),
                    &side.act,
                )?;
            } else {
                let names: Vec<String> = (0..side.act.first().map_or(0, Vec::len))
                    .map(|i| format!("a{i}"))
                    .collect();
                lines(
                    &cells[2 + col],
                    &format!("{}: actions", side.title),
                    &side.act,
                    &names,
                )?;
            }
        }
        root.present()?;
        Ok(())
    };
    render(out, TRACE_SIZE, draw)
}

/// Steps of the moving average of discrete actions.
const ACTION_WINDOW: usize = 20;

/// Discrete actions: one dot per step at the action's index, and its moving average over
/// [`ACTION_WINDOW`] steps (a 0/1 square wave of hundreds of steps reads as a solid block).
fn discrete_actions(
    area: &DrawingArea<BitMapBackend, Shift>,
    caption: &str,
    rows: &[Vec<f32>],
) -> DrawResult {
    let t1 = rows.len().max(2) as f64 - 1.0;
    let a: Vec<f64> = rows.iter().map(|r| r[0] as f64).collect();
    let top = a.iter().copied().fold(1.0, f64::max);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..t1, -0.1..top + 0.1)?;
    chart
        .configure_mesh()
        .x_desc("time step")
        .x_label_formatter(&|t| format!("{t:.0}"))
        .y_desc("action index")
        .label_style(("sans-serif", 13))
        .draw()?;
    let dots = PALETTE[0];
    chart
        .draw_series(
            a.iter()
                .enumerate()
                .map(|(t, y)| Circle::new((t as f64, *y), 2, dots.filled())),
        )?
        .label("action")
        .legend(move |(x, y)| Circle::new((x + 10, y), 3, dots.filled()));
    let avg = PALETTE[1];
    let mean: Vec<(f64, f64)> = (0..a.len())
        .map(|t| {
            let w = &a[t.saturating_sub(ACTION_WINDOW - 1)..=t];
            (t as f64, w.iter().sum::<f64>() / w.len() as f64)
        })
        .collect();
    chart
        .draw_series(LineSeries::new(mean, avg.stroke_width(2)))?
        .label(format!("{ACTION_WINDOW}-step mean"))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], avg.stroke_width(2)));
    upper_right_legend(&mut chart)
}

/// The legend of a trace panel, in its upper right corner.
fn upper_right_legend<'a, X, Y>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>,
) -> DrawResult
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font(("sans-serif", 13))
        .draw()?;
    Ok(())
}

/// One line per column of `rows` against the time step.
fn lines(
    area: &DrawingArea<BitMapBackend, Shift>,
    caption: &str,
    rows: &[Vec<f32>],
    names: &[String],
) -> DrawResult {
    let t1 = rows.len().max(2) as f64 - 1.0;
    let (y0, y1) = bounds(rows.iter().flatten().map(|v| *v as f64));
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..t1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc("time step")
        .x_label_formatter(&|t| format!("{t:.0}"))
        .label_style(("sans-serif", 13))
        .draw()?;
    let width = if rows.len() > 200 { 1 } else { 2 };
    for (j, name) in names.iter().enumerate() {
        let color = PALETTE[j % PALETTE.len()];
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .enumerate()
            .map(|(t, r)| (t as f64, r[j] as f64))
            .collect();
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(width)))?
            .label(name.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    upper_right_legend(&mut chart)
}

/// A deterministic policy: writes the action for an observation.
type Chooser = Box<dyn FnMut(&[f32], &mut [f32])>;

/// What `dail render` draws: the policy, where, from which starts, and the output.
struct RenderSubject {
    cfg: Config,
    domain: dail_actor::env::AdroitDomain,
    seed: u64,
    label: String,
    out: PathBuf,
    choose: Chooser,
}

/// The subject of `dail render`: a run's final policy, or the task's DAPG expert.
fn render_subject(a: &RenderArgs) -> Result<RenderSubject> {
    use dail_actor::seeding::{purpose, stream};
    use dail_actor::{expert_domain, learner_domain};
    use dail_common::config::{DOOR_ENV, HAMMER_ENV};
    use dail_common::dapg::{
        shared_adroit_dir, DapgPolicy, DOOR_EXPERT_POLICY, HAMMER_EXPERT_POLICY,
    };

    let domain_of = |cfg: &Config, default: &str| match a.domain.as_deref().unwrap_or(default) {
        "expert" => expert_domain(cfg),
        _ => learner_domain(cfg),
    };
    if let Some(run) = &a.run {
        let (cfg, policy, norm, _) = crate::run_dir::load_policy(run)?;
        if cfg.algo == "random" {
            bail!("dail render needs a trained policy; algo random acts uniformly at random");
        }
        let seed = final_eval_seed(cfg.seed);
        let mut nobs = vec![0.0f32; policy.obs_dim()];
        let mut logp = [0.0f32];
        let mut dummy = stream(seed, u64::MAX, purpose::ACTION, 0);
        return Ok(RenderSubject {
            domain: domain_of(&cfg, "learner"),
            seed,
            label: format!("{} · {} · seed {}", cfg.task, cfg.algo, cfg.seed),
            out: a.out.clone().unwrap_or_else(|| run.join("frames.png")),
            choose: Box::new(move |obs: &[f32], act: &mut [f32]| {
                norm.apply(obs, &mut nobs);
                policy.act(&nobs, 1, true, &mut dummy, act, &mut logp);
            }),
            cfg,
        });
    }
    let task = a.task.as_deref().unwrap_or_default();
    let cfg = Config::for_task(task)?;
    let file = match cfg.env_id() {
        DOOR_ENV => DOOR_EXPERT_POLICY,
        HAMMER_ENV => HAMMER_EXPERT_POLICY,
        other => bail!("--policy expert: {other} has no DAPG expert (door, hammer)"),
    };
    let policy = DapgPolicy::load(&shared_adroit_dir().join(file))?;
    Ok(RenderSubject {
        domain: domain_of(&cfg, "expert"),
        seed: final_eval_seed(a.seed),
        label: format!("{task} · DAPG expert"),
        out: a
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("runs").join(format!("frames-{task}-expert.png"))),
        choose: Box::new(move |obs: &[f32], act: &mut [f32]| policy.mean_action(obs, act)),
        cfg,
    })
}

/// `dail render`: frames of deterministic episodes of a run's policy or of the task's DAPG
/// expert, as a PNG strip (see `dail render --help`).
pub fn frames(a: RenderArgs) -> Result<()> {
    use dail_actor::env::adroit::render::{render_strip, FRAME_HEIGHT, FRAME_WIDTH};
    use dail_actor::seeding::{purpose, stream};

    dail_common::nn::size_rayon_pool(1);
    let RenderSubject {
        cfg,
        domain,
        seed,
        label,
        out,
        mut choose,
    } = render_subject(&a)?;
    let env_id = cfg.env_id();
    if !dail_common::config::is_adroit(env_id) {
        bail!("dail render draws the Adroit tasks (door, hammer), not {env_id}");
    }
    let strip = render_strip(
        env_id,
        &domain,
        a.episodes,
        a.frames,
        |e| stream(seed, u64::MAX, purpose::EVAL, e as u64),
        &mut choose,
    )?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| dir.display().to_string())?;
    }
    strip.write_png(&out)?;
    let n = a.episodes * a.frames;
    let outcome: Vec<String> = strip
        .returns
        .iter()
        .zip(&strip.successes)
        .map(|(r, s)| format!("{r:.1}{}", if *s { " (success)" } else { "" }))
        .collect();
    eprintln!(
        "dail render: {label} in {domain}: {n} frames of {FRAME_WIDTH}x{FRAME_HEIGHT} at steps {:?} \
         ({:.0} ms a frame); returns {} -> {} ({}x{})",
        strip.steps,
        1e3 * strip.render_seconds / n as f64,
        outcome.join(", "),
        out.display(),
        strip.width,
        strip.height
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn a_restarted_learner_replaces_the_updates_it_redoes() {
        let recs = [1, 2, 3, 2, 3, 4].map(|u| json!({"update": u, "tag": u * 10}));
        let mut recs = recs.to_vec();
        recs[3]["tag"] = json!("redo");
        let kept = lineage(recs);
        let us: Vec<u64> = kept.iter().map(|r| r["update"].as_u64().unwrap()).collect();
        assert_eq!(us, [1, 2, 3, 4]);
        assert_eq!(kept[1]["tag"], "redo");
    }

    #[test]
    fn interpolation_holds_only_when_asked() {
        let s = [(0.0, 0.0), (10.0, 10.0)];
        assert_eq!(interp(&s, 5.0, false), Some(5.0));
        assert_eq!(interp(&s, 10.0, false), Some(10.0));
        assert_eq!(interp(&s, 20.0, false), None);
        assert_eq!(interp(&s, 20.0, true), Some(10.0));
        assert_eq!(interp(&s, -1.0, true), None);
    }

    fn run(seed: u64, algo: &str, evals: &[(f64, f64)]) -> RunData {
        let mut cfg = Config::for_task_algo("pendulum-cartpole", algo).unwrap();
        cfg.seed = seed;
        RunData {
            dir: PathBuf::from(format!("r{seed}")),
            cfg,
            summary: None,
            records: evals
                .iter()
                .enumerate()
                .map(|(i, (x, y))| {
                    json!({"update": i + 1, "env_steps_trained": x, "charts/eval_return": y})
                })
                .collect(),
        }
    }

    #[test]
    fn seeds_group_and_band_spans_them() {
        let mut variant = run(0, "dail-gan", &[(1.0, 0.0)]);
        variant.cfg.dail_gan.lambda = 2.0;
        let groups = group_runs(vec![
            run(0, "dail-gan", &[(1.0, 0.0), (3.0, 2.0)]),
            run(1, "dail-gan", &[(1.0, 2.0), (3.0, 6.0)]),
            run(0, "gail", &[(1.0, 1.0)]),
            variant,
        ]);
        assert_eq!(groups.len(), 3);
        assert_eq!(groups[0].label, "dail-gan (dail_gan.lambda=1.0)");
        assert_eq!(groups[1].label, "gail");
        assert_eq!(groups[2].label, "dail-gan (dail_gan.lambda=2.0)");
        let b = band(&groups[0], "charts/eval_return", Some(3.0)).unwrap();
        assert_eq!(b.x, [1.0, 3.0]);
        assert_eq!(b.mean, [1.0, 4.0]);
        assert_eq!(b.lo, [0.0, 2.0]);
        assert_eq!(b.hi, [2.0, 6.0]);
    }
}
