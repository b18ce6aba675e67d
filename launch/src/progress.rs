//! What `dail train` and `dail resume` show while a run trains: an indicatif progress bar when
//! stderr is a terminal, one plain line every [`LINE_INTERVAL`] otherwise (CI logs), nothing
//! with `--quiet`.
//!
//! The progress lives in the supervising `dail train` process and is read from the learner's
//! `metrics.jsonl` (one record per update, flushed as it is written), not from the learner's
//! log: the file is the same whether the learner is a child process, a child restarted from a
//! checkpoint (its records continue the file, from the checkpoint's update on) or, with
//! `--serial`, code in this very process. The supervisor polls it between its other duties.
//!
//! While a bar is drawn every other line this process writes to stderr — forwarded child logs,
//! the supervisor's own messages, `tracing` events — must go through [`eprint()`] (or the
//! [`Stderr`] writer the log subscriber uses), which prints it above the bar.

use std::fs::File;
use std::io::{IsTerminal, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use dail_learner::run_files::METRICS_FILE;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// How often a plain progress line is printed when stderr is not a terminal.
pub const LINE_INTERVAL: Duration = Duration::from_secs(10);

/// The bar being drawn, if any (so that [`eprint()`] can print above it).
static BAR: Mutex<Option<ProgressBar>> = Mutex::new(None);

/// Prints one line to stderr, above the progress bar when one is drawn.
pub fn eprint(line: &str) {
    let bar = BAR.lock().expect("not poisoned").clone();
    match bar {
        Some(b) => b.suspend(|| eprintln!("{line}")),
        None => eprintln!("{line}"),
    }
}

/// A `tracing_subscriber` writer that prints each event through [`eprint()`].
pub struct Stderr;

impl<'a> tracing_subscriber::fmt::MakeWriter<'a> for Stderr {
    type Writer = EventWriter;
    fn make_writer(&'a self) -> EventWriter {
        EventWriter(Vec::new())
    }
}

/// One formatted log event, printed when dropped.
pub struct EventWriter(Vec<u8>);

impl Write for EventWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Drop for EventWriter {
    fn drop(&mut self) {
        if !self.0.is_empty() {
            eprint(String::from_utf8_lossy(&self.0).trim_end_matches('\n'));
        }
    }
}

/// The latest state of training, from the newest metrics record.
#[derive(Debug, Clone, Default, PartialEq)]
struct Snapshot {
    update: u64,
    steps: u64,
    steps_per_s: f64,
    episodic_return: Option<f64>,
    /// The newest evaluation seen in any record so far.
    eval: Option<f64>,
}

enum Mode {
    Bar(ProgressBar),
    Lines,
    Quiet,
}

/// Follows a run's `metrics.jsonl` and shows how training goes.
pub struct Progress {
    mode: Mode,
    path: PathBuf,
    file: Option<File>,
    partial: String,
    total: u64,
    now: Option<Snapshot>,
    /// Update number and time of the last plain line.
    printed: Option<(u64, Instant)>,
    /// Steps and time of the first record seen (for the plain lines' rate and ETA).
    first: Option<(u64, Instant)>,
}

impl Progress {
    /// Follows `dir/metrics.jsonl` of a run that trains up to `total` env steps: a bar if stderr
    /// is a terminal, else plain lines; nothing if `quiet`.
    pub fn new(dir: &Path, total: u64, quiet: bool) -> Self {
        let mode = if quiet {
            Mode::Quiet
        } else if std::io::stderr().is_terminal() {
            let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
            bar.set_style(
                ProgressStyle::with_template(
                    "{spinner:.green} {elapsed_precise} [{wide_bar:.cyan/blue}] {human_pos}/{human_len} env steps, ETA {eta}\n  {wide_msg}",
                )
                .expect("valid template")
                .progress_chars("=> "),
            );
            bar.set_message("starting");
            bar.enable_steady_tick(Duration::from_millis(250));
            *BAR.lock().expect("not poisoned") = Some(bar.clone());
            Mode::Bar(bar)
        } else {
            Mode::Lines
        };
        Self {
            mode,
            path: dir.join(METRICS_FILE),
            file: None,
            partial: String::new(),
            total,
            now: None,
            printed: None,
            first: None,
        }
    }

    /// Reads the records written since the last call and updates the display.
    pub fn poll(&mut self) {
        if matches!(self.mode, Mode::Quiet) {
            return;
        }
        if self.file.is_none() {
            self.file = File::open(&self.path).ok();
        }
        let Some(f) = self.file.as_mut() else { return };
        let mut buf = String::new();
        if f.read_to_string(&mut buf).is_err() || buf.is_empty() {
            return;
        }
        self.partial.push_str(&buf);
        let Some(end) = self.partial.rfind('\n') else {
            return;
        };
        let complete: String = self.partial.drain(..=end).collect();
        let before = self.now.clone();
        for line in complete.lines() {
            if let Ok(r) = serde_json::from_str::<serde_json::Value>(line) {
                self.now = Some(snapshot(&r, self.now.as_ref()));
            }
        }
        let Some(now) = self.now.clone() else { return };
        if before.as_ref() == Some(&now) {
            return;
        }
        if self.first.is_none() {
            self.first = Some((now.steps, Instant::now()));
        }
        match &self.mode {
            Mode::Bar(bar) => {
                let restarted = before.as_ref().is_some_and(|b| now.steps < b.steps);
                bar.set_position(now.steps.min(self.total));
                if before.is_none() || restarted {
                    // A resumed run starts part-way; a restarted learner goes back to its
                    // checkpoint: neither is a rate.
                    bar.reset_eta();
                }
                bar.set_message(format!(
                    "update {} · {:.0} steps/s · return {} · eval {}",
                    now.update,
                    now.steps_per_s,
                    opt(now.episodic_return),
                    opt(now.eval)
                ));
            }
            Mode::Lines => {
                let due = self
                    .printed
                    .is_none_or(|(_, at)| at.elapsed() >= LINE_INTERVAL);
                if due {
                    self.print_line(&now, false);
                }
            }
            Mode::Quiet => {}
        }
    }

    /// A plain progress line; `done`: the last one, without an ETA.
    fn print_line(&mut self, now: &Snapshot, done: bool) {
        let pct = 100.0 * now.steps as f64 / self.total.max(1) as f64;
        let eta = self.first.and_then(|(s0, t0)| {
            let dt = t0.elapsed().as_secs_f64();
            let rate = now.steps.saturating_sub(s0) as f64 / dt;
            (dt > 0.0 && rate > 0.0).then(|| {
                Duration::from_secs_f64(self.total.saturating_sub(now.steps) as f64 / rate)
            })
        });
        eprint(&format!(
            "dail: update {} | {}/{} env steps ({pct:.0}%) | {:.0} steps/s | return {} | eval {} | {}",
            now.update,
            now.steps,
            self.total,
            now.steps_per_s,
            opt(now.episodic_return),
            opt(now.eval),
            if done {
                "done".to_string()
            } else {
                format!("ETA {}", eta.map_or("-".into(), human))
            }
        ));
        self.printed = Some((now.update, Instant::now()));
    }

    /// Reads what is left, removes the bar (the summary line follows), and (plain lines) prints
    /// the last update if it was not printed yet.
    pub fn finish(mut self) {
        self.poll();
        match &self.mode {
            Mode::Bar(bar) => {
                bar.finish_and_clear();
                *BAR.lock().expect("not poisoned") = None;
            }
            Mode::Lines => {
                if let Some(now) = self.now.clone() {
                    if self.printed.is_none_or(|(u, _)| u != now.update) {
                        self.print_line(&now, true);
                    }
                }
            }
            Mode::Quiet => {}
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        if let Mode::Bar(bar) = &self.mode {
            if !bar.is_finished() {
                bar.abandon();
            }
            *BAR.lock().expect("not poisoned") = None;
        }
    }
}

fn snapshot(r: &serde_json::Value, prev: Option<&Snapshot>) -> Snapshot {
    Snapshot {
        update: r["update"].as_u64().unwrap_or(0),
        steps: r["env_steps_trained"].as_u64().unwrap_or(0),
        steps_per_s: r["perf/env_steps_per_s"].as_f64().unwrap_or(0.0),
        episodic_return: r["charts/episodic_return"].as_f64(),
        eval: r["charts/eval_return"]
            .as_f64()
            .or(prev.and_then(|p| p.eval)),
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or("-".into(), |x| format!("{x:.1}"))
}

/// `1h02m`, `3m20s`, `45s`.
fn human(d: Duration) -> String {
    let s = d.as_secs();
    if s >= 3600 {
        format!("{}h{:02}m", s / 3600, (s % 3600) / 60)
    } else if s >= 60 {
        format!("{}m{:02}s", s / 60, s % 60)
    } else {
        format!("{s}s")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snapshot_keeps_the_last_evaluation() {
        let a = snapshot(
            &serde_json::json!({"update": 1, "env_steps_trained": 10, "charts/eval_return": 5.0}),
            None,
        );
        let b = snapshot(
            &serde_json::json!({"update": 2, "env_steps_trained": 20}),
            Some(&a),
        );
        assert_eq!(b.eval, Some(5.0));
        assert_eq!(b.steps, 20);
    }

    #[test]
    fn durations_read_as_a_person_writes_them() {
        assert_eq!(human(Duration::from_secs(45)), "45s");
        assert_eq!(human(Duration::from_secs(200)), "3m20s");
        assert_eq!(human(Duration::from_secs(3720)), "1h02m");
    }
}
