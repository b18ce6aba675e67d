//! Files of a run directory: `config.toml`, `metrics.jsonl`, `final_policy.json`,
//! `summary.json`.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use dail_common::normalizer::ObsNormalizer;
use dail_common::policy::Policy;
use serde::{Deserialize, Serialize};

use crate::error::LearnerError;

/// Name of the resolved config in a run directory.
pub const CONFIG_FILE: &str = "config.toml";
/// Name of the metrics log.
pub const METRICS_FILE: &str = "metrics.jsonl";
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

/// A saved policy: flat parameters and the observation normaliser it is used with.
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
    /// Policy updates done.
    pub updates: u64,
    /// Whether a training-time evaluation reached `run.target_return`.
    pub reached_target: bool,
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
}

/// Writes `value` as pretty JSON to `path` atomically (temporary file, then rename).
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), LearnerError> {
    let tmp = path.with_extension("json.tmp");
    let text = serde_json::to_string_pretty(value).map_err(|e| LearnerError::io(path, e))?;
    std::fs::write(&tmp, text + "\n").map_err(|e| LearnerError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| LearnerError::io(path, e))
}

/// Reads JSON from `path`.
pub fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, LearnerError> {
    let text = std::fs::read_to_string(path).map_err(|e| LearnerError::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| LearnerError::io(path, e))
}
