//! Files of a run directory: `config.toml`, `metrics.jsonl` (and its table `metrics.csv`),
//! `final_policy.json`, `summary.json`.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use dail_common::atomic_write::write_atomic;
use dail_common::normalizer::ObsNormalizer;
use dail_common::policy::Policy;
use serde::{Deserialize, Serialize};

use crate::error::LearnerError;

/// Name of the resolved config in a run directory.
pub const CONFIG_FILE: &str = "config.toml";
/// Name of the metrics log.
pub const METRICS_FILE: &str = "metrics.jsonl";
/// Name of the metrics table (written from `metrics.jsonl`).
pub const METRICS_CSV: &str = "metrics.csv";
/// Columns that index a metrics record (not namespaced); the CSV puts them first.
pub const INDEX_COLUMNS: [&str; 5] = [
    "update",
    "policy_version",
    "env_steps",
    "env_steps_trained",
    "wall_s",
];
/// Name of the final policy.
pub const POLICY_FILE: &str = "final_policy.json";
/// Name of the summary.
pub const SUMMARY_FILE: &str = "summary.json";

/// Appends one JSON object per line; flushed after each record so a crash loses nothing written.
pub struct MetricsLog {
    path: PathBuf,
    out: BufWriter<File>,
}

impl MetricsLog {
    /// Opens (appending) `dir/metrics.jsonl`.
    pub fn open(dir: &Path) -> Result<Self, LearnerError> {
        let path = dir.join(METRICS_FILE);
        let f = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| LearnerError::io(&path, e))?;
        Ok(Self {
            path,
            out: BufWriter::new(f),
        })
    }

    /// Writes one record.
    pub fn write(&mut self, record: &serde_json::Value) -> Result<(), LearnerError> {
        serde_json::to_writer(&mut self.out, record)
            .map_err(|e| LearnerError::io(&self.path, e))?;
        self.out
            .write_all(b"\n")
            .and_then(|_| self.out.flush())
            .map_err(|e| LearnerError::io(&self.path, e))
    }
}

/// Writes `dir/metrics.csv` from `dir/metrics.jsonl`: one row per record, in order; the header
/// is [`INDEX_COLUMNS`] then every other key any record has, sorted (a key a record lacks is an
/// empty cell). Written whole and atomically, so the header always covers every row even when
/// keys appear late (the first evaluation, say). A torn last line (a learner killed mid-write)
/// is skipped. Returns the number of rows.
pub fn write_metrics_csv(dir: &Path) -> Result<usize, LearnerError> {
    let src = dir.join(METRICS_FILE);
    let text = match std::fs::read_to_string(&src) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
        Err(e) => return Err(LearnerError::io(&src, e)),
    };
    let records: Vec<serde_json::Map<String, serde_json::Value>> = text
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let mut rest = std::collections::BTreeSet::new();
    for r in &records {
        rest.extend(r.keys().filter(|k| !INDEX_COLUMNS.contains(&k.as_str())));
    }
    let columns: Vec<&str> = INDEX_COLUMNS
        .iter()
        .copied()
        .chain(rest.iter().map(|k| k.as_str()))
        .collect();
    let path = dir.join(METRICS_CSV);
    let io = |e: csv::Error| LearnerError::io(&path, e);
    let mut out = csv::Writer::from_writer(Vec::new());
    out.write_record(&columns).map_err(io)?;
    for r in &records {
        out.write_record(columns.iter().map(|c| match r.get(*c) {
            None | Some(serde_json::Value::Null) => String::new(),
            Some(serde_json::Value::String(s)) => s.clone(),
            Some(v) => v.to_string(),
        }))
        .map_err(io)?;
    }
    let bytes = out
        .into_inner()
        .map_err(|e| LearnerError::io(&path, e.into_error()))?;
    write_atomic(&path, &bytes).map_err(|e| LearnerError::io(&path, e))?;
    Ok(records.len())
}

/// A saved policy: flat parameters and the observation normaliser it is used with.
///
/// `params` is the concatenation, in this order, of the tensors a checkpoint holds the policy
/// in ([`dail_common::torch_names`]): `policy.0.weight` (row-major `[out, in]`),
/// `policy.0.bias`, `policy.2.weight`, …, then `policy.log_std` (Gaussian policies); the layer
/// sizes and activation are the run's `[policy]` config. The checkpoints carry them, and the
/// action head, in their own metadata.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SavedPolicy {
    /// Policy version.
    pub policy_version: u64,
    /// Flat parameters (network, then log-std).
    pub params: Vec<f32>,
    /// Normaliser the policy expects.
    pub normalizer: ObsNormalizer,
}

impl SavedPolicy {
    /// Captures a policy.
    pub fn capture(policy: &Policy, norm: &ObsNormalizer, version: u64) -> Self {
        Self {
            policy_version: version,
            params: policy.params(),
            normalizer: norm.clone(),
        }
    }
}

/// What `summary.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Task name.
    pub task: String,
    /// Algorithm name.
    pub algo: String,
    /// Master seed.
    pub seed: u64,
    /// Actor processes.
    pub actors: usize,
    /// Environment steps of accepted and dropped fragments (all actors).
    pub env_steps: u64,
    /// Environment steps in accepted (on-policy) batches.
    pub env_steps_trained: u64,
    /// Seconds from learner start to the end of training.
    pub wall_seconds: f64,
    /// Final deterministic evaluation: mean return.
    pub eval_mean: f64,
    /// Final deterministic evaluation: return standard deviation.
    pub eval_std: f64,
    /// Final deterministic evaluation: episodes.
    pub eval_episodes: usize,
    /// Final deterministic evaluation: fraction of successful episodes (the env's success flag
    /// on more than 25 steps, the D4RL rule); `null` for envs without a success flag.
    #[serde(default)]
    pub eval_success_rate: Option<f64>,
    /// Policy updates done.
    pub updates: u64,
    /// Whether a training-time evaluation reached the stop threshold (`run.target_return`, or
    /// the benchmark-only `run.benchmark_target_return`).
    pub reached_target: bool,
    /// `run.benchmark_target_return` of the run. Set: the run trained under a benchmark-only
    /// stop on the learner domain's true return (reached or not), so its figures are no
    /// results (`dail report` and `scripts/peer_bench.py` label them). `null` otherwise, and in
    /// summaries written before it was recorded.
    #[serde(default)]
    pub benchmark_target_return: Option<f64>,
    /// Env steps when the target was first reached.
    pub env_steps_to_target: Option<u64>,
    /// Seconds when the target was first reached.
    pub wall_seconds_to_target: Option<f64>,
    /// Fragments dropped because their policy version was not the current one.
    pub stale_fragments: u64,
    /// Fragments dropped because they were malformed or held non-finite values.
    pub rejected_fragments: u64,
    /// Fragments missing from per-actor sequence numbers.
    pub lost_fragments: u64,
    /// Actors that joined (their first heartbeat reached this learner incarnation), rejoins
    /// and restarts included; `null` in summaries written before it was recorded.
    #[serde(default)]
    pub actor_joins: Option<u64>,
    /// Actors dropped after `transport.heartbeat_timeout_ms` of silence; `null` in summaries
    /// written before it was recorded.
    #[serde(default)]
    pub actors_dropped: Option<u64>,
    /// Weights published again for actors that joined from another host (`transport.listen`);
    /// `null` in summaries written before it was recorded.
    #[serde(default)]
    pub weights_republished: Option<u64>,
    /// Actor quotas closed without their last fragments, which never arrived (lost with a
    /// bridge between hosts; counted in `lost_fragments` too); `null` in summaries written
    /// before it was recorded.
    #[serde(default)]
    pub incomplete_quotas: Option<u64>,
    /// Evaluation shares asked for again of an actor that idled without reporting them (the
    /// request lost on its way to another host); `null` in summaries written before it was
    /// recorded.
    #[serde(default)]
    pub eval_requests_resent: Option<u64>,
    /// Policy versions none of whose fragments arrived (every actor's quota closed without
    /// them); the same parameters then went out again under the next version number. `null`
    /// in summaries written before it was recorded.
    #[serde(default)]
    pub lost_versions: Option<u64>,
    /// Peak resident memory of the learner process, MiB (`getrusage` `ru_maxrss`); `null` in
    /// summaries written before it was recorded.
    #[serde(default)]
    pub learner_peak_rss_mib: Option<f64>,
    /// Wall seconds of the final evaluation (run by the actors); `null` in summaries written
    /// before it was recorded.
    #[serde(default)]
    pub final_eval_seconds: Option<f64>,
}

/// Peak resident memory of this process so far, MiB (Linux `ru_maxrss` is in KiB).
pub fn peak_rss_mib() -> f64 {
    // SAFETY: an all-zero rusage is a valid value; getrusage only writes the struct it is given.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: RUSAGE_SELF with a valid pointer.
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    ru.ru_maxrss as f64 / 1024.0
}

/// Writes `value` as pretty JSON to `path` atomically ([`write_atomic`]).
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), LearnerError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| LearnerError::io(path, e))?;
    write_atomic(path, (text + "\n").as_bytes()).map_err(|e| LearnerError::io(path, e))
}

/// Reads JSON from `path`.
pub fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, LearnerError> {
    let text = std::fs::read_to_string(path).map_err(|e| LearnerError::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| LearnerError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_header_is_the_union_of_keys_with_index_columns_first() {
        let dir = std::env::temp_dir().join(format!("dail-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut log = MetricsLog::open(&dir).unwrap();
        log.write(&serde_json::json!({"update": 1, "env_steps": 10, "losses/value": 0.5}))
            .unwrap();
        log.write(
            &serde_json::json!({"update": 2, "env_steps": 20, "losses/value": 0.25,
            "charts/eval_return": 9.5, "note": "a,b"}),
        )
        .unwrap();
        std::fs::OpenOptions::new()
            .append(true)
            .open(dir.join(METRICS_FILE))
            .and_then(|mut f| f.write_all(b"{\"update\": 3, \"env_st"))
            .unwrap();
        assert_eq!(write_metrics_csv(&dir).unwrap(), 2);
        let csv = std::fs::read_to_string(dir.join(METRICS_CSV)).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(
            lines,
            [
                "update,policy_version,env_steps,env_steps_trained,wall_s,charts/eval_return,losses/value,note",
                "1,,10,,,,0.5,",
                "2,,20,,,9.5,0.25,\"a,b\"",
            ]
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
