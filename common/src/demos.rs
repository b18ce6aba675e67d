//! Expert demonstrations: the on-disk format, its writer, its loader and its validator.
//!
//! A demonstration set is the state–action pairs collected by running an expert policy for a
//! number of whole episodes, stored as **two files side by side**:
//!
//! - `<stem>.npz` — a plain (uncompressed, as `numpy.savez` writes) zip of `.npy` arrays:
//!
//!   | key               | dtype | shape             | meaning                                   |
//!   |-------------------|-------|-------------------|-------------------------------------------|
//!   | `observations`    | `<f4` | `(rows, obs_dim)` | observation of each step                  |
//!   | `actions`         | `<f4` | `(rows, act_dim)` | action taken; discrete: its index (`act_dim` = 1) |
//!   | `rewards`         | `<f4` | `(rows,)`         | reward received for that step             |
//!   | `episode_starts`  | `<i8` | `(E,)`            | first row of each episode                 |
//!   | `episode_lengths` | `<i8` | `(E,)`            | number of rows of each episode            |
//!
//!   Episodes are stored one after the other, so row `episode_starts[i] + t` is step `t` of
//!   episode `i`. Any further arrays in the archive are ignored by the loader.
//!
//! - `<stem>.json` — the [`DemoMeta`] as a JSON object: `env_id`, `obs_dim`, `act_dim`,
//!   `discrete_actions` (number of discrete actions, or `null` for continuous ones), `episodes`,
//!   `seed`, `expert_return_mean`, `expert_return_std`, `success_criterion`, `source` (the
//!   command or run that produced the demonstrations) and `format_version`
//!   ([`FORMAT_VERSION`]). Unknown keys are refused. [`meta_path`] gives the file's path: the
//!   `.npz` path with its extension replaced by `.json` (`demos/hopper.npz` →
//!   `demos/hopper.json`).
//!
//! # Validation
//!
//! [`Demos::validate`] (run by both [`Demos::save`] and [`Demos::load`]) requires:
//! - `format_version` equal to [`FORMAT_VERSION`], a non-empty `env_id`, `obs_dim` and `act_dim`
//!   of at least 1, `act_dim` = 1 and at least one action when `discrete_actions` is set, and a
//!   finite expert return mean with a finite, non-negative standard deviation;
//! - at least one episode and one row (an empty set is refused);
//! - `observations`, `actions` and `rewards` holding exactly `rows × obs_dim`, `rows × act_dim`
//!   and `rows` values, and `episodes` starts and lengths;
//! - episodes contiguous and in range: the first starts at row 0, each has at least one row,
//!   each starts where the previous one ended, and the last ends at `rows`;
//! - every observation, action and reward finite (no NaN, no ±Inf);
//! - discrete actions whole numbers in `0..discrete_actions`.
//!
//! [`Demos::load`] further checks the dtypes and shapes of the arrays against the metadata, and
//! the metadata against the task ([`DemoExpectation`]: env id, dimensions, action kind). Every
//! failure is a [`DemoError`] whose message is one line that names the file and the problem.
//!
//! # Reading the files with numpy
//!
//! ```python
//! import json, numpy as np
//! d = np.load("demos/hopper.npz")
//! meta = json.load(open("demos/hopper.json"))
//! obs, act, rew = d["observations"], d["actions"], d["rewards"]
//! for s, n in zip(d["episode_starts"], d["episode_lengths"]):
//!     episode_obs = obs[s:s + n]
//! ```
//!
//! Files written by numpy load too, as long as they use `np.savez` (not `np.savez_compressed`),
//! the dtypes above (`float32` / `int64`) and a metadata file beside them.

use std::fs::File;
use std::io::{BufReader, Cursor};
use std::path::{Path, PathBuf};

use ndarray::{Array1, Array2, ArrayView1, ArrayView2, Dimension, OwnedRepr};
use ndarray_npy::{NpzReader, NpzWriter, ReadNpyError, ReadNpzError, ReadableElement};
use serde::{Deserialize, Serialize};

use crate::atomic_write::write_atomic;

/// Version of the demonstration format (arrays and metadata keys). Bump on any change.
pub const FORMAT_VERSION: u32 = 1;

/// numpy dtype of `observations`, `actions` and `rewards` (as written in error messages).
const F4: &str = "'<f4' (float32)";
/// numpy dtype of `episode_starts` and `episode_lengths` (as written in error messages).
const I8: &str = "'<i8' (int64)";

/// Key of the observations array in the `.npz`.
pub const KEY_OBSERVATIONS: &str = "observations";
/// Key of the actions array in the `.npz`.
pub const KEY_ACTIONS: &str = "actions";
/// Key of the rewards array in the `.npz`.
pub const KEY_REWARDS: &str = "rewards";
/// Key of the episode starts array in the `.npz`.
pub const KEY_EPISODE_STARTS: &str = "episode_starts";
/// Key of the episode lengths array in the `.npz`.
pub const KEY_EPISODE_LENGTHS: &str = "episode_lengths";

/// Errors raised while writing, reading or validating demonstrations. Each message is one line
/// that starts with the file at fault.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// The demonstration file or its metadata file does not exist.
    #[error("{}: {msg}", path.display())]
    NotFound {
        /// The missing file.
        path: PathBuf,
        /// Which file was not found, and where it was expected.
        msg: String,
    },
    /// A file could not be read or written for another reason than its absence.
    #[error("{}: cannot {what}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done.
        what: &'static str,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// An array could not be encoded into the `.npz`.
    #[error("{}: cannot write array `{key}`", path.display())]
    WriteArray {
        /// The `.npz` file.
        path: PathBuf,
        /// The array's key.
        key: &'static str,
        /// The encoder's error.
        #[source]
        source: ndarray_npy::WriteNpzError,
    },
    /// The `.npz` is not a readable archive of `.npy` arrays (truncated or corrupt).
    #[error("{}: corrupt or truncated npz: {msg}", path.display())]
    Corrupt {
        /// The `.npz` file.
        path: PathBuf,
        /// What could not be read.
        msg: String,
    },
    /// The metadata file is not valid JSON of a [`DemoMeta`] of this [`FORMAT_VERSION`].
    #[error("{}: bad metadata: {msg}", path.display())]
    Metadata {
        /// The metadata file.
        path: PathBuf,
        /// What is wrong, naming the key.
        msg: String,
    },
    /// The demonstrations break a rule of the format (dtypes, shapes, sizes, episode offsets,
    /// values, a compressed archive).
    #[error("{}: invalid demonstrations: {msg}", path.display())]
    Invalid {
        /// The file the demonstrations came from or were to be written to.
        path: PathBuf,
        /// The rule broken and where.
        msg: String,
    },
    /// Well-formed demonstrations of another task (env id, dimensions or action kind).
    #[error("{}: demonstrations do not fit the task: {msg}", path.display())]
    Mismatch {
        /// The file.
        path: PathBuf,
        /// What differs: the file's value and the task's.
        msg: String,
    },
}

/// Joins the lines of an underlying error message so every [`DemoError`] stays on one line.
fn one_line(msg: impl std::fmt::Display) -> String {
    msg.to_string()
        .split(['\n', '\r'])
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .collect::<Vec<_>>()
        .join("; ")
}

fn invalid(path: &Path, msg: impl std::fmt::Display) -> DemoError {
    DemoError::Invalid {
        path: path.to_path_buf(),
        msg: one_line(msg),
    }
}

fn io_error(path: &Path, what: &'static str, source: std::io::Error) -> DemoError {
    DemoError::Io {
        path: path.to_path_buf(),
        what,
        source,
    }
}

/// Path of the metadata file of the demonstration file `path`: the same path with the extension
/// `.json` (`demos/hopper.npz` → `demos/hopper.json`).
pub fn meta_path(path: &Path) -> PathBuf {
    path.with_extension("json")
}

/// Refuses a demonstration path that would be its own metadata file.
fn check_npz_path(path: &Path) -> Result<(), DemoError> {
    let ext = path.extension().and_then(|e| e.to_str());
    if ext.is_some_and(|e| e.eq_ignore_ascii_case("json")) || path.file_stem().is_none() {
        return Err(invalid(
            path,
            "the demonstration path must name the .npz file (its metadata goes to <stem>.json)",
        ));
    }
    Ok(())
}

/// What a demonstration set says about itself; stored as `<stem>.json` beside the `.npz`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemoMeta {
    /// Environment id the expert ran in (e.g. `Hopper-v4`).
    pub env_id: String,
    /// Observation dimension.
    pub obs_dim: usize,
    /// Action dimension (1 for discrete actions: the index as an f32).
    pub act_dim: usize,
    /// Number of discrete actions, or `None` for continuous actions.
    pub discrete_actions: Option<usize>,
    /// Number of episodes in the set.
    pub episodes: usize,
    /// Seed the expert's episodes were collected with.
    pub seed: u64,
    /// Mean undiscounted return of the expert over these episodes.
    pub expert_return_mean: f64,
    /// Standard deviation of the expert's return over these episodes.
    pub expert_return_std: f64,
    /// How an episode counts as a success (e.g. `return >= 3000`), in words.
    pub success_criterion: String,
    /// The command or run that produced the demonstrations.
    pub source: String,
    /// [`FORMAT_VERSION`] of the writer.
    pub format_version: u32,
}

/// A demonstration set in memory: episodes stored one after the other, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Demos {
    /// What the set says about itself.
    pub meta: DemoMeta,
    /// `rows × obs_dim` observations, row-major.
    pub observations: Vec<f32>,
    /// `rows × act_dim` actions, row-major; discrete actions as their index in an f32.
    pub actions: Vec<f32>,
    /// `rows` rewards.
    pub rewards: Vec<f32>,
    /// First row of each episode.
    pub episode_starts: Vec<i64>,
    /// Number of rows of each episode.
    pub episode_lengths: Vec<i64>,
}

/// What the loader checks a file against: the task the demonstrations are for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DemoExpectation<'a> {
    /// Environment id of the task.
    pub env_id: &'a str,
    /// Observation dimension of the task.
    pub obs_dim: usize,
    /// Action dimension of the task (1 for discrete actions).
    pub act_dim: usize,
    /// Number of discrete actions of the task, or `None` for continuous actions.
    pub discrete_actions: Option<usize>,
}

impl Demos {
    /// An empty set (no episodes) described by `meta`, to be filled with
    /// [`Demos::push_episode`]; `meta.episodes` is reset to 0 and counts the pushed episodes.
    pub fn new(mut meta: DemoMeta) -> Self {
        meta.episodes = 0;
        Self {
            meta,
            observations: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            episode_starts: Vec::new(),
            episode_lengths: Vec::new(),
        }
    }

    /// Appends one episode of `rewards.len()` steps: `observations` holds `steps × obs_dim`
    /// values and `actions` `steps × act_dim`, both row-major.
    ///
    /// # Panics
    /// If the slice lengths do not agree with each other and with the metadata's dimensions.
    pub fn push_episode(&mut self, observations: &[f32], actions: &[f32], rewards: &[f32]) {
        let steps = rewards.len();
        assert_eq!(
            observations.len(),
            steps * self.meta.obs_dim,
            "push_episode: {} observation values for {steps} steps of obs_dim {}",
            observations.len(),
            self.meta.obs_dim
        );
        assert_eq!(
            actions.len(),
            steps * self.meta.act_dim,
            "push_episode: {} action values for {steps} steps of act_dim {}",
            actions.len(),
            self.meta.act_dim
        );
        self.episode_starts.push(self.rewards.len() as i64);
        self.episode_lengths.push(steps as i64);
        self.observations.extend_from_slice(observations);
        self.actions.extend_from_slice(actions);
        self.rewards.extend_from_slice(rewards);
        self.meta.episodes = self.episode_starts.len();
    }

    /// Number of state–action rows (`observations.len() / obs_dim`).
    pub fn rows(&self) -> usize {
        self.observations
            .len()
            .checked_div(self.meta.obs_dim)
            .unwrap_or(0)
    }

    /// Number of episodes.
    pub fn episodes(&self) -> usize {
        self.episode_starts.len()
    }

    /// `(start, len)` of episode `i`: its rows are `start..start + len`.
    ///
    /// # Panics
    /// If `i >= self.episodes()` or the offsets are negative (never after [`Demos::validate`]).
    pub fn episode(&self, i: usize) -> (usize, usize) {
        let start = usize::try_from(self.episode_starts[i]).expect("negative episode start");
        let len = usize::try_from(self.episode_lengths[i]).expect("negative episode length");
        (start, len)
    }

    /// Undiscounted return (sum of rewards) of episode `i`.
    ///
    /// # Panics
    /// As [`Demos::episode`], or if the episode runs past the rewards.
    pub fn episode_return(&self, i: usize) -> f64 {
        let (start, len) = self.episode(i);
        self.rewards[start..start + len]
            .iter()
            .map(|&r| f64::from(r))
            .sum()
    }

    /// Checks internal consistency (array sizes, offsets contiguous and in range, non-empty, all
    /// finite, discrete actions are integers in range); see the module docs for every rule.
    /// `path` only names the file in the error.
    pub fn validate(&self, path: &Path) -> Result<(), DemoError> {
        let m = &self.meta;
        if m.format_version != FORMAT_VERSION {
            return Err(invalid(
                path,
                format!(
                    "format_version is {}, this build reads and writes {FORMAT_VERSION}",
                    m.format_version
                ),
            ));
        }
        if m.env_id.trim().is_empty() {
            return Err(invalid(path, "env_id is empty"));
        }
        if m.obs_dim == 0 || m.act_dim == 0 {
            return Err(invalid(
                path,
                format!(
                    "obs_dim ({}) and act_dim ({}) must be at least 1",
                    m.obs_dim, m.act_dim
                ),
            ));
        }
        if let Some(n) = m.discrete_actions {
            if n == 0 {
                return Err(invalid(path, "discrete_actions is 0"));
            }
            if m.act_dim != 1 {
                return Err(invalid(
                    path,
                    format!(
                        "discrete actions need act_dim 1 (the index), metadata says {}",
                        m.act_dim
                    ),
                ));
            }
        }
        if !m.expert_return_mean.is_finite()
            || !m.expert_return_std.is_finite()
            || m.expert_return_std < 0.0
        {
            return Err(invalid(
                path,
                format!(
                    "expert return mean {} / std {} must be finite with a non-negative std",
                    m.expert_return_mean, m.expert_return_std
                ),
            ));
        }
        if self.episode_starts.len() != self.episode_lengths.len() {
            return Err(invalid(
                path,
                format!(
                    "{} episode starts but {} episode lengths",
                    self.episode_starts.len(),
                    self.episode_lengths.len()
                ),
            ));
        }
        if self.episodes() != m.episodes {
            return Err(invalid(
                path,
                format!(
                    "metadata says {} episodes, the arrays hold {}",
                    m.episodes,
                    self.episodes()
                ),
            ));
        }
        if self.episodes() == 0 {
            return Err(invalid(path, "empty: no episodes"));
        }
        if !self.observations.len().is_multiple_of(m.obs_dim) {
            return Err(invalid(
                path,
                format!(
                    "{} observation values are not whole rows of obs_dim {}",
                    self.observations.len(),
                    m.obs_dim
                ),
            ));
        }
        let rows = self.rows();
        if rows == 0 {
            return Err(invalid(path, "empty: no rows"));
        }
        if self.actions.len() != rows * m.act_dim {
            return Err(invalid(
                path,
                format!(
                    "{} action values for {rows} rows of act_dim {} (expected {})",
                    self.actions.len(),
                    m.act_dim,
                    rows * m.act_dim
                ),
            ));
        }
        if self.rewards.len() != rows {
            return Err(invalid(
                path,
                format!("{} rewards for {rows} rows", self.rewards.len()),
            ));
        }
        self.validate_offsets(path, rows)?;
        first_non_finite(path, "observations", &self.observations, m.obs_dim)?;
        first_non_finite(path, "actions", &self.actions, m.act_dim)?;
        first_non_finite(path, "rewards", &self.rewards, 1)?;
        if let Some(n) = m.discrete_actions {
            if let Some((row, &a)) = self
                .actions
                .iter()
                .enumerate()
                .find(|&(_, &a)| a.fract() != 0.0 || a < 0.0 || a >= n as f32)
            {
                return Err(invalid(
                    path,
                    format!(
                        "discrete action {a} at row {row} is not an integer in 0..{n} \
                         (discrete_actions = {n})"
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Episodes contiguous from row 0 to `rows`, each at least one row long.
    fn validate_offsets(&self, path: &Path, rows: usize) -> Result<(), DemoError> {
        let mut next: i64 = 0;
        for (i, (&start, &len)) in self
            .episode_starts
            .iter()
            .zip(&self.episode_lengths)
            .enumerate()
        {
            if start != next {
                return Err(invalid(
                    path,
                    format!(
                        "inconsistent episode offsets: episode {i} starts at row {start}, \
                         expected {next} (episodes must be contiguous from row 0)"
                    ),
                ));
            }
            if len < 1 {
                return Err(invalid(
                    path,
                    format!("inconsistent episode offsets: episode {i} has length {len}"),
                ));
            }
            next = match start.checked_add(len) {
                Some(end) if end <= rows as i64 => end,
                _ => {
                    return Err(invalid(
                        path,
                        format!(
                            "inconsistent episode offsets: episode {i} (start {start}, \
                             length {len}) runs past the {rows} rows"
                        ),
                    ))
                }
            };
        }
        if next != rows as i64 {
            return Err(invalid(
                path,
                format!(
                    "inconsistent episode offsets: episodes cover {next} rows but the arrays \
                     hold {rows}"
                ),
            ));
        }
        Ok(())
    }

    /// Checks the metadata against the task.
    fn check_expectation(
        meta: &DemoMeta,
        path: &Path,
        expect: &DemoExpectation,
    ) -> Result<(), DemoError> {
        let mismatch = |msg: String| DemoError::Mismatch {
            path: path.to_path_buf(),
            msg,
        };
        if meta.env_id != expect.env_id {
            return Err(mismatch(format!(
                "env id is {:?}, the task is {:?}",
                meta.env_id, expect.env_id
            )));
        }
        if meta.obs_dim != expect.obs_dim {
            return Err(mismatch(format!(
                "obs_dim is {}, the task has {}",
                meta.obs_dim, expect.obs_dim
            )));
        }
        if meta.act_dim != expect.act_dim {
            return Err(mismatch(format!(
                "act_dim is {}, the task has {}",
                meta.act_dim, expect.act_dim
            )));
        }
        if meta.discrete_actions != expect.discrete_actions {
            let kind = |d: Option<usize>| match d {
                Some(n) => format!("{n} discrete actions"),
                None => "continuous actions".to_string(),
            };
            return Err(mismatch(format!(
                "the file has {}, the task has {}",
                kind(meta.discrete_actions),
                kind(expect.discrete_actions)
            )));
        }
        Ok(())
    }

    /// Validates, then writes `path` (the `.npz` with the keys, dtypes and shapes of the module
    /// docs, uncompressed) and its metadata [`meta_path`]`(path)` (`<stem>.json`, pretty JSON).
    /// Each file is written to a temporary name beside it and renamed into place, so a failed
    /// write never leaves a truncated file under the final name. Missing parent directories are
    /// created.
    pub fn save(&self, path: &Path) -> Result<(), DemoError> {
        check_npz_path(path)?;
        self.validate(path)?;
        self.write_unchecked(path)
    }

    /// Writes both files without validating (the tests use it to make bad files).
    fn write_unchecked(&self, path: &Path) -> Result<(), DemoError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|e| io_error(dir, "create the demonstration directory", e))?;
        }
        let rows = self.rows();
        let shape_err = |e: ndarray::ShapeError| invalid(path, format!("array shape: {e}"));
        let obs = ArrayView2::from_shape((rows, self.meta.obs_dim), &self.observations)
            .map_err(shape_err)?;
        let act =
            ArrayView2::from_shape((rows, self.meta.act_dim), &self.actions).map_err(shape_err)?;
        let rew = ArrayView1::from(&self.rewards[..]);
        let starts = ArrayView1::from(&self.episode_starts[..]);
        let lengths = ArrayView1::from(&self.episode_lengths[..]);

        let werr = |key: &'static str, source| DemoError::WriteArray {
            path: path.to_path_buf(),
            key,
            source,
        };
        let mut npz = NpzWriter::new(Cursor::new(Vec::new()));
        npz.add_array(KEY_OBSERVATIONS, &obs)
            .map_err(|e| werr(KEY_OBSERVATIONS, e))?;
        npz.add_array(KEY_ACTIONS, &act)
            .map_err(|e| werr(KEY_ACTIONS, e))?;
        npz.add_array(KEY_REWARDS, &rew)
            .map_err(|e| werr(KEY_REWARDS, e))?;
        npz.add_array(KEY_EPISODE_STARTS, &starts)
            .map_err(|e| werr(KEY_EPISODE_STARTS, e))?;
        npz.add_array(KEY_EPISODE_LENGTHS, &lengths)
            .map_err(|e| werr(KEY_EPISODE_LENGTHS, e))?;
        let bytes = npz.finish().map_err(|e| werr("(finish)", e))?.into_inner();
        write_atomic(path, &bytes)
            .map_err(|e| io_error(path, "write the demonstration file", e))?;

        let mpath = meta_path(path);
        let json = serde_json::to_string_pretty(&self.meta).map_err(|e| DemoError::Metadata {
            path: mpath.clone(),
            msg: one_line(e),
        })?;
        write_atomic(&mpath, format!("{json}\n").as_bytes())
            .map_err(|e| io_error(&mpath, "write the metadata file", e))
    }

    /// Reads `path` and its metadata [`meta_path`]`(path)`, checks the metadata against `expect`
    /// (env id, dimensions, action kind), reads the arrays checking their dtypes and shapes, and
    /// runs [`Demos::validate`]. Each failure is a one-line [`DemoError`] naming the file.
    pub fn load(path: &Path, expect: &DemoExpectation) -> Result<Self, DemoError> {
        check_npz_path(path)?;
        match std::fs::metadata(path) {
            Ok(md) if md.is_file() => {}
            Ok(_) => return Err(invalid(path, "not a regular file")),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(DemoError::NotFound {
                    path: path.to_path_buf(),
                    msg: "demonstration file not found".to_string(),
                })
            }
            Err(e) => return Err(io_error(path, "read the demonstration file", e)),
        }
        let meta = read_meta(path)?;
        Self::check_expectation(&meta, path, expect)?;

        let file = File::open(path).map_err(|e| io_error(path, "open", e))?;
        let corrupt = |msg: String| DemoError::Corrupt {
            path: path.to_path_buf(),
            msg: one_line(msg),
        };
        let mut npz = NpzReader::new(BufReader::new(file))
            .map_err(|e| corrupt(format!("not a complete zip archive ({e})")))?;
        let names = npz.names().map_err(|e| npz_error(path, None, "", e))?;
        for key in [
            KEY_OBSERVATIONS,
            KEY_ACTIONS,
            KEY_REWARDS,
            KEY_EPISODE_STARTS,
            KEY_EPISODE_LENGTHS,
        ] {
            if !names.iter().any(|n| n == key) {
                return Err(invalid(
                    path,
                    format!(
                        "missing array `{key}` (the file holds: {})",
                        names.join(", ")
                    ),
                ));
            }
        }
        let obs: Array2<f32> = read_array(&mut npz, path, KEY_OBSERVATIONS, F4)?;
        let act: Array2<f32> = read_array(&mut npz, path, KEY_ACTIONS, F4)?;
        let rew: Array1<f32> = read_array(&mut npz, path, KEY_REWARDS, F4)?;
        let starts: Array1<i64> = read_array(&mut npz, path, KEY_EPISODE_STARTS, I8)?;
        let lengths: Array1<i64> = read_array(&mut npz, path, KEY_EPISODE_LENGTHS, I8)?;

        if obs.ncols() != meta.obs_dim {
            return Err(invalid(
                path,
                format!(
                    "`observations` has shape {:?}, its rows should have obs_dim {} values",
                    obs.shape(),
                    meta.obs_dim
                ),
            ));
        }
        if act.ncols() != meta.act_dim {
            return Err(invalid(
                path,
                format!(
                    "`actions` has shape {:?}, its rows should have act_dim {} values",
                    act.shape(),
                    meta.act_dim
                ),
            ));
        }
        if act.nrows() != obs.nrows() || rew.len() != obs.nrows() {
            return Err(invalid(
                path,
                format!(
                    "row counts differ: observations {}, actions {}, rewards {}",
                    obs.nrows(),
                    act.nrows(),
                    rew.len()
                ),
            ));
        }
        let demos = Self {
            meta,
            observations: into_vec(obs),
            actions: into_vec(act),
            rewards: into_vec(rew),
            episode_starts: into_vec(starts),
            episode_lengths: into_vec(lengths),
        };
        demos.validate(path)?;
        Ok(demos)
    }
}

/// Reads and parses the metadata file of `path`, checking its format version first.
fn read_meta(path: &Path) -> Result<DemoMeta, DemoError> {
    let mpath = meta_path(path);
    let text = match std::fs::read_to_string(&mpath) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(DemoError::NotFound {
                path: mpath,
                msg: format!(
                    "metadata file not found (it belongs beside {} as <stem>.json)",
                    path.display()
                ),
            })
        }
        Err(e) => return Err(io_error(&mpath, "read the metadata file", e)),
    };
    let bad = |msg: String| DemoError::Metadata {
        path: mpath.clone(),
        msg: one_line(msg),
    };
    let value: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| bad(format!("not valid JSON: {e}")))?;
    match value
        .get("format_version")
        .and_then(serde_json::Value::as_u64)
    {
        Some(v) if v == u64::from(FORMAT_VERSION) => {}
        Some(v) => {
            return Err(bad(format!(
                "format_version is {v}, this build reads {FORMAT_VERSION}"
            )))
        }
        None => return Err(bad("no integer `format_version`".to_string())),
    }
    serde_json::from_value(value).map_err(|e| bad(e.to_string()))
}

/// Maps an error of the npz reader on array `key` (or on the archive, `key` = `None`) to a
/// [`DemoError`]: a wrong dtype or rank, a compressed archive, or else a corrupt one.
fn npz_error(path: &Path, key: Option<&str>, dtype: &str, err: ReadNpzError) -> DemoError {
    let what = key.map_or_else(|| "the archive".to_string(), |k| format!("array `{k}`"));
    match err {
        ReadNpzError::Npy(ReadNpyError::WrongDescriptor(desc)) => {
            invalid(path, format!("{what} has dtype {desc}, expected {dtype}"))
        }
        ReadNpzError::Npy(ReadNpyError::WrongNdim(expected, actual)) => invalid(
            path,
            format!(
                "{what} has {actual} dimensions, expected {}",
                expected.map_or_else(|| "another number".to_string(), |n| n.to_string())
            ),
        ),
        err if err.to_string().contains("Compression method not supported") => invalid(
            path,
            format!(
                "{what} is compressed, which this reader does not support: write the file \
                 with numpy.savez, not numpy.savez_compressed ({err})"
            ),
        ),
        err => DemoError::Corrupt {
            path: path.to_path_buf(),
            msg: one_line(format!("cannot read {what}: {err}")),
        },
    }
}

/// Reads array `key` of `npz` as element type `A` (numpy dtype `dtype`) and dimension `D`.
fn read_array<A, D>(
    npz: &mut NpzReader<BufReader<File>>,
    path: &Path,
    key: &str,
    dtype: &str,
) -> Result<ndarray::ArrayBase<OwnedRepr<A>, D>, DemoError>
where
    A: ReadableElement,
    D: Dimension,
{
    npz.by_name(key)
        .map_err(|e| npz_error(path, Some(key), dtype, e))
}

/// The elements of `a` in logical (row-major) order, without a copy when already so laid out.
fn into_vec<A: Clone, D: Dimension>(a: ndarray::ArrayBase<OwnedRepr<A>, D>) -> Vec<A> {
    if !a.is_standard_layout() {
        return a.iter().cloned().collect();
    }
    let len = a.len();
    let (mut v, offset) = a.into_raw_vec_and_offset();
    v.drain(..offset.unwrap_or(0));
    v.truncate(len);
    v
}

/// The first NaN or infinite value of `data` (rows of `dim`), as an error naming row and column.
fn first_non_finite(path: &Path, name: &str, data: &[f32], dim: usize) -> Result<(), DemoError> {
    match data.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => {
            let where_ = if dim == 1 {
                format!("row {i}")
            } else {
                format!("row {}, column {}", i / dim, i % dim)
            };
            Err(invalid(
                path,
                format!("{name} hold a non-finite value ({}) at {where_}", data[i]),
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A change that breaks a valid demonstration set.
    type Spoil = fn(&mut Demos);

    /// A unique temporary directory (its path, and `tempfile`'s guard that removes it on
    /// drop).
    struct TempDir(PathBuf, #[allow(dead_code)] tempfile::TempDir);

    impl TempDir {
        fn new(name: &str) -> Self {
            let t = tempfile::Builder::new()
                .prefix(&format!("dail-demos-{name}-"))
                .tempdir()
                .unwrap();
            Self(t.path().to_path_buf(), t)
        }

        fn file(&self, name: &str) -> PathBuf {
            self.0.join(name)
        }
    }

    fn meta(env_id: &str, obs_dim: usize, act_dim: usize, discrete: Option<usize>) -> DemoMeta {
        DemoMeta {
            env_id: env_id.to_string(),
            obs_dim,
            act_dim,
            discrete_actions: discrete,
            episodes: 0,
            seed: 7,
            expert_return_mean: 0.0,
            expert_return_std: 0.0,
            success_criterion: "return >= 100".to_string(),
            source: "dail collect --expert experts/x.json --episodes 3".to_string(),
            format_version: FORMAT_VERSION,
        }
    }

    /// Three continuous episodes of 4, 2 and 3 steps, obs_dim 3, act_dim 2.
    fn continuous() -> Demos {
        let mut d = Demos::new(meta("Pendulum-v1", 3, 2, None));
        for (e, steps) in [4usize, 2, 3].into_iter().enumerate() {
            let obs: Vec<f32> = (0..steps * 3).map(|k| (e * 100 + k) as f32 * 0.5).collect();
            let act: Vec<f32> = (0..steps * 2).map(|k| -(k as f32) / 7.0).collect();
            let rew: Vec<f32> = (0..steps).map(|k| k as f32 - 1.5).collect();
            d.push_episode(&obs, &act, &rew);
        }
        let returns: Vec<f64> = (0..d.episodes()).map(|i| d.episode_return(i)).collect();
        d.meta.expert_return_mean = returns.iter().sum::<f64>() / returns.len() as f64;
        d
    }

    /// Two discrete episodes (2 actions) of 3 and 2 steps, obs_dim 4.
    fn discrete() -> Demos {
        let mut d = Demos::new(meta("CartPole-v1", 4, 1, Some(2)));
        d.push_episode(&[0.1; 12], &[0.0, 1.0, 1.0], &[1.0; 3]);
        d.push_episode(&[-0.2; 8], &[1.0, 0.0], &[1.0; 2]);
        d
    }

    fn expect_of(d: &Demos) -> DemoExpectation<'_> {
        DemoExpectation {
            env_id: &d.meta.env_id,
            obs_dim: d.meta.obs_dim,
            act_dim: d.meta.act_dim,
            discrete_actions: d.meta.discrete_actions,
        }
    }

    /// Loads `path` expecting `expect`, returning the error's message (panics on success).
    fn load_err(path: &Path, expect: &DemoExpectation) -> String {
        let err = Demos::load(path, expect).expect_err("load should fail");
        let msg = err.to_string();
        assert!(!msg.contains('\n'), "message is not one line: {msg:?}");
        msg
    }

    fn assert_has(msg: &str, parts: &[&str]) {
        for p in parts {
            assert!(msg.contains(p), "message {msg:?} lacks {p:?}");
        }
    }

    #[test]
    fn round_trip_continuous_and_discrete() {
        let dir = TempDir::new("roundtrip");
        for (name, d) in [("cont.npz", continuous()), ("disc.npz", discrete())] {
            let path = dir.file(name);
            d.save(&path).unwrap();
            assert!(meta_path(&path).is_file());
            let back = Demos::load(&path, &expect_of(&d)).unwrap();
            assert_eq!(back, d);
        }
        let d = continuous();
        assert_eq!(d.rows(), 9);
        assert_eq!(d.episodes(), 3);
        assert_eq!(d.episode(0), (0, 4));
        assert_eq!(d.episode(1), (4, 2));
        assert_eq!(d.episode(2), (6, 3));
        assert_eq!(d.meta.episodes, 3);
    }

    #[test]
    fn save_creates_directories_and_names_metadata_after_the_stem() {
        let dir = TempDir::new("dirs");
        let path = dir.file("a/b/hopper.npz");
        continuous().save(&path).unwrap();
        assert!(dir.file("a/b/hopper.json").is_file());
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.file("a/b/hopper.json")).unwrap())
                .unwrap();
        assert_eq!(json["env_id"], "Pendulum-v1");
        assert_eq!(json["episodes"], 3);
        assert_eq!(json["format_version"], FORMAT_VERSION);
        assert!(json["discrete_actions"].is_null());
        // No temporary file is left behind.
        let left: Vec<_> = std::fs::read_dir(dir.file("a/b")).unwrap().collect();
        assert_eq!(left.len(), 2);
    }

    #[test]
    fn rejects_wrong_observation_dimension() {
        let dir = TempDir::new("obsdim");
        let path = dir.file("d.npz");
        let d = continuous();
        d.save(&path).unwrap();
        let expect = DemoExpectation {
            obs_dim: 4,
            ..expect_of(&d)
        };
        let msg = load_err(&path, &expect);
        assert_has(&msg, &["d.npz", "obs_dim is 3", "task has 4"]);
    }

    #[test]
    fn rejects_wrong_action_dimension() {
        let dir = TempDir::new("actdim");
        let path = dir.file("d.npz");
        let d = continuous();
        d.save(&path).unwrap();
        let expect = DemoExpectation {
            act_dim: 1,
            ..expect_of(&d)
        };
        let msg = load_err(&path, &expect);
        assert_has(&msg, &["d.npz", "act_dim is 2", "task has 1"]);
    }

    #[test]
    fn rejects_arrays_whose_shape_disagrees_with_the_metadata() {
        let dir = TempDir::new("shape");
        let path = dir.file("d.npz");
        let d = continuous();
        d.save(&path).unwrap();
        // Metadata claims obs_dim 4 while the array has 3 columns.
        let mut m = d.meta.clone();
        m.obs_dim = 4;
        std::fs::write(meta_path(&path), serde_json::to_string(&m).unwrap()).unwrap();
        let expect = DemoExpectation {
            obs_dim: 4,
            ..expect_of(&d)
        };
        let msg = load_err(&path, &expect);
        assert_has(
            &msg,
            &["d.npz", "`observations` has shape [9, 3]", "obs_dim 4"],
        );
    }

    #[test]
    fn rejects_another_env_id_and_action_kind() {
        let dir = TempDir::new("envid");
        let path = dir.file("d.npz");
        let d = continuous();
        d.save(&path).unwrap();
        let expect = DemoExpectation {
            env_id: "Hopper-v4",
            ..expect_of(&d)
        };
        let msg = load_err(&path, &expect);
        assert_has(&msg, &["d.npz", "\"Pendulum-v1\"", "\"Hopper-v4\""]);
        let expect = DemoExpectation {
            discrete_actions: Some(3),
            ..expect_of(&d)
        };
        let msg = load_err(&path, &expect);
        assert_has(&msg, &["d.npz", "continuous actions", "3 discrete actions"]);
    }

    #[test]
    fn rejects_nan_and_inf() {
        let dir = TempDir::new("nonfinite");
        let cases: [(&str, Spoil, &[&str]); 3] = [
            (
                "nan.npz",
                |d| d.observations[7] = f32::NAN,
                &["nan.npz", "observations", "NaN", "row 2, column 1"],
            ),
            (
                "inf.npz",
                |d| d.actions[3] = f32::INFINITY,
                &["inf.npz", "actions", "inf", "row 1, column 1"],
            ),
            (
                "neginf.npz",
                |d| d.rewards[5] = f32::NEG_INFINITY,
                &["neginf.npz", "rewards", "-inf", "row 5"],
            ),
        ];
        for (name, spoil, parts) in cases {
            let path = dir.file(name);
            let mut d = continuous();
            spoil(&mut d);
            let save_msg = d.save(&path).unwrap_err().to_string();
            assert_has(&save_msg, parts);
            assert!(!path.exists(), "save wrote an invalid file");
            d.write_unchecked(&path).unwrap();
            let msg = load_err(&path, &expect_of(&d));
            assert_has(&msg, parts);
            assert_has(&msg, &["non-finite"]);
        }
    }

    #[test]
    fn rejects_an_empty_demo_set() {
        let dir = TempDir::new("empty");
        let path = dir.file("empty.npz");
        let d = Demos::new(meta("Pendulum-v1", 3, 2, None));
        assert_has(&d.save(&path).unwrap_err().to_string(), &["empty"]);
        d.write_unchecked(&path).unwrap();
        let msg = load_err(&path, &expect_of(&d));
        assert_has(&msg, &["empty.npz", "empty: no episodes"]);
    }

    #[test]
    fn rejects_a_truncated_npz() {
        let dir = TempDir::new("truncated");
        let path = dir.file("cut.npz");
        let d = continuous();
        d.save(&path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let msg = load_err(&path, &expect_of(&d));
        assert_has(&msg, &["cut.npz", "corrupt or truncated npz"]);
    }

    #[test]
    fn rejects_a_file_that_is_not_a_zip_and_bad_metadata_json() {
        let dir = TempDir::new("garbage");
        let path = dir.file("g.npz");
        let d = continuous();
        d.save(&path).unwrap();
        std::fs::write(&path, b"this is not a zip archive").unwrap();
        let msg = load_err(&path, &expect_of(&d));
        assert_has(&msg, &["g.npz", "corrupt or truncated npz"]);

        d.save(&path).unwrap();
        std::fs::write(meta_path(&path), "{ \"env_id\": ").unwrap();
        let msg = load_err(&path, &expect_of(&d));
        assert_has(&msg, &["g.json", "bad metadata", "not valid JSON"]);

        let mut v = serde_json::to_value(&d.meta).unwrap();
        v["format_version"] = serde_json::json!(99);
        std::fs::write(meta_path(&path), v.to_string()).unwrap();
        let msg = load_err(&path, &expect_of(&d));
        assert_has(&msg, &["g.json", "format_version is 99"]);

        let mut v = serde_json::to_value(&d.meta).unwrap();
        v["colour"] = serde_json::json!("blue");
        std::fs::write(meta_path(&path), v.to_string()).unwrap();
        let msg = load_err(&path, &expect_of(&d));
        assert_has(&msg, &["g.json", "unknown field `colour`"]);
    }

    #[test]
    fn rejects_a_missing_metadata_file() {
        let dir = TempDir::new("nometa");
        let path = dir.file("d.npz");
        let d = continuous();
        d.save(&path).unwrap();
        std::fs::remove_file(meta_path(&path)).unwrap();
        let msg = load_err(&path, &expect_of(&d));
        assert_has(&msg, &["d.json", "metadata file not found", "d.npz"]);
    }

    #[test]
    fn rejects_a_missing_file() {
        let dir = TempDir::new("nofile");
        let path = dir.file("absent.npz");
        let d = continuous();
        let msg = load_err(&path, &expect_of(&d));
        assert_has(&msg, &["absent.npz", "demonstration file not found"]);
    }

    #[test]
    fn rejects_inconsistent_episode_offsets() {
        let dir = TempDir::new("offsets");
        let cases: [(&str, Spoil, &str); 5] = [
            (
                "gap.npz",
                |d| d.episode_starts[1] = 5,
                "episode 1 starts at row 5, expected 4",
            ),
            (
                "first.npz",
                |d| d.episode_starts[0] = 1,
                "episode 0 starts at row 1, expected 0",
            ),
            (
                "past.npz",
                |d| d.episode_lengths[2] = 4,
                "episode 2 (start 6, length 4) runs past the 9 rows",
            ),
            (
                "short.npz",
                |d| d.episode_lengths[2] = 2,
                "episodes cover 8 rows but the arrays hold 9",
            ),
            (
                "zero.npz",
                |d| {
                    d.episode_lengths[1] = 0;
                    d.episode_starts[2] = 4;
                },
                "episode 1 has length 0",
            ),
        ];
        for (name, spoil, part) in cases {
            let path = dir.file(name);
            let mut d = continuous();
            spoil(&mut d);
            assert_has(&d.save(&path).unwrap_err().to_string(), &[part]);
            d.write_unchecked(&path).unwrap();
            let msg = load_err(&path, &expect_of(&d));
            assert_has(&msg, &[name, "inconsistent episode offsets", part]);
        }
        // Offsets arrays of different lengths, and a count that disagrees with the metadata.
        let path = dir.file("count.npz");
        let mut d = continuous();
        d.episode_lengths.pop();
        d.write_unchecked(&path).unwrap();
        let msg = load_err(&path, &expect_of(&d));
        assert_has(
            &msg,
            &["count.npz", "3 episode starts but 2 episode lengths"],
        );
        let mut d = continuous();
        d.meta.episodes = 4;
        d.write_unchecked(&path).unwrap();
        let msg = load_err(&path, &expect_of(&d));
        assert_has(
            &msg,
            &["count.npz", "metadata says 4 episodes, the arrays hold 3"],
        );
    }

    #[test]
    fn rejects_a_discrete_action_out_of_range() {
        let dir = TempDir::new("discrete");
        let cases: [(&str, f32, &str); 3] = [
            ("big.npz", 2.0, "discrete action 2 at row 1"),
            ("neg.npz", -1.0, "discrete action -1 at row 1"),
            ("frac.npz", 0.5, "discrete action 0.5 at row 1"),
        ];
        for (name, a, part) in cases {
            let path = dir.file(name);
            let mut d = discrete();
            d.actions[1] = a;
            assert_has(&d.save(&path).unwrap_err().to_string(), &[part]);
            d.write_unchecked(&path).unwrap();
            let msg = load_err(&path, &expect_of(&d));
            assert_has(&msg, &[name, part, "0..2"]);
        }
    }

    #[test]
    fn validate_checks_metadata_and_sizes() {
        let p = Path::new("mem.npz");
        let mut d = continuous();
        d.rewards.pop();
        assert_has(
            &d.validate(p).unwrap_err().to_string(),
            &["mem.npz", "8 rewards for 9 rows"],
        );
        let mut d = continuous();
        d.actions.push(0.0);
        assert_has(
            &d.validate(p).unwrap_err().to_string(),
            &["19 action values for 9 rows"],
        );
        let mut d = continuous();
        d.observations.push(0.0);
        assert_has(
            &d.validate(p).unwrap_err().to_string(),
            &["28 observation values are not whole rows"],
        );
        let mut d = discrete();
        d.meta.act_dim = 2;
        d.actions = vec![0.0; 10];
        assert_has(
            &d.validate(p).unwrap_err().to_string(),
            &["discrete actions need act_dim 1"],
        );
        let mut d = continuous();
        d.meta.expert_return_mean = f64::NAN;
        assert_has(&d.validate(p).unwrap_err().to_string(), &["expert return"]);
        let mut d = continuous();
        d.meta.env_id.clear();
        assert_has(
            &d.validate(p).unwrap_err().to_string(),
            &["env_id is empty"],
        );
        let d = continuous();
        assert_has(
            &d.save(Path::new("x.json")).unwrap_err().to_string(),
            &["x.json", "must name the .npz file"],
        );
    }

    #[test]
    fn rejects_an_npz_missing_an_array_or_with_a_wrong_dtype() {
        let dir = TempDir::new("arrays");
        let d = continuous();
        let write_meta = |path: &Path| {
            std::fs::write(meta_path(path), serde_json::to_string(&d.meta).unwrap()).unwrap()
        };
        // Only `observations`.
        let path = dir.file("norew.npz");
        let mut npz = NpzWriter::new(File::create(&path).unwrap());
        let obs = Array2::<f32>::zeros((9, 3));
        npz.add_array(KEY_OBSERVATIONS, &obs).unwrap();
        npz.finish().unwrap();
        write_meta(&path);
        let msg = load_err(&path, &expect_of(&d));
        assert_has(&msg, &["norew.npz", "missing array `actions`"]);
        // Observations stored as float64, or rewards as a column.
        let write_npz = |path: &Path, f8_obs: bool, column_rewards: bool| {
            let mut npz = NpzWriter::new(File::create(path).unwrap());
            if f8_obs {
                npz.add_array(KEY_OBSERVATIONS, &Array2::<f64>::zeros((9, 3)))
                    .unwrap();
            } else {
                npz.add_array(KEY_OBSERVATIONS, &Array2::<f32>::zeros((9, 3)))
                    .unwrap();
            }
            npz.add_array(KEY_ACTIONS, &Array2::<f32>::zeros((9, 2)))
                .unwrap();
            if column_rewards {
                npz.add_array(KEY_REWARDS, &Array2::<f32>::zeros((9, 1)))
                    .unwrap();
            } else {
                npz.add_array(KEY_REWARDS, &Array1::<f32>::zeros(9))
                    .unwrap();
            }
            npz.add_array(KEY_EPISODE_STARTS, &ndarray::arr1(&[0i64, 4, 6]))
                .unwrap();
            npz.add_array(KEY_EPISODE_LENGTHS, &ndarray::arr1(&[4i64, 2, 3]))
                .unwrap();
            npz.finish().unwrap();
            write_meta(path);
        };
        let path = dir.file("f8.npz");
        write_npz(&path, true, false);
        let msg = load_err(&path, &expect_of(&d));
        assert_has(
            &msg,
            &[
                "f8.npz",
                "array `observations` has dtype '<f8', expected '<f4'",
            ],
        );
        let path = dir.file("col.npz");
        write_npz(&path, false, true);
        let msg = load_err(&path, &expect_of(&d));
        assert_has(
            &msg,
            &["col.npz", "array `rewards` has 2 dimensions, expected 1"],
        );
        // And the same arrays, well formed, load.
        let path = dir.file("ok.npz");
        write_npz(&path, false, false);
        let back = Demos::load(&path, &expect_of(&d)).unwrap();
        assert_eq!(back.rows(), 9);
        assert_eq!(back.episode(2), (6, 3));
    }
}
