//! The learner's checkpoint files: every network, optimiser state, counters and the run's
//! metadata in one self-verifying [safetensors] file.
//!
//! The learner writes a checkpoint every N updates and at clean shutdown; on resume it continues
//! from the newest checkpoint that verifies ([`newest_valid`]). This module knows nothing of the
//! networks: the caller flattens its parameters and optimiser moments into named f32
//! [`Tensor`]s and everything else (resolved config, RNG states, normaliser, algorithm state,
//! Adam step counts, …) into one JSON value, [`Checkpoint::meta`].
//!
//! # Files
//!
//! One checkpoint is one file `ckpt-<update:08>.safetensors` (e.g. `ckpt-00001200.safetensors`)
//! in `<run dir>/checkpoints/`. [`Checkpoint::write`] writes it atomically
//! ([`crate::atomic_write`]): the bytes go to `ckpt-<update:08>.safetensors.<random>.tmp` in the
//! same directory, the file is fsynced, renamed over the final name, and the directory is
//! fsynced. A crash therefore leaves either the old set
//! of checkpoints or the new one, plus at most a `*.tmp` file that [`list`] ignores and the next
//! write deletes. After the rename all but the newest `keep` checkpoints are deleted.
//!
//! # Layout
//!
//! The file is a plain safetensors file: an 8-byte little-endian header length `n`, `n` bytes of
//! JSON header, then the raw tensor bytes. Every tensor is `F32`, little-endian, row-major, with
//! the shape given by the caller. The header's `__metadata__` map (string → string) holds:
//!
//! | key              | value                                                              |
//! |------------------|--------------------------------------------------------------------|
//! | `format`         | `dail-gan-checkpoint`                                              |
//! | `format_version` | decimal, [`CHECKPOINT_FORMAT_VERSION`] at write time                |
//! | `task`           | the task (environment) name                                        |
//! | `algo`           | the algorithm name                                                 |
//! | `update`         | decimal u64, learner updates done                                  |
//! | `policy_version` | decimal u64                                                        |
//! | `env_steps`      | decimal u64                                                        |
//! | `meta`           | compact JSON of [`Checkpoint::meta`]                               |
//! | `tensor_order`   | JSON array of the tensor names in the caller's order               |
//! | `checksum`       | `crc32:` followed by 8 lowercase hex digits                        |
//!
//! # Checksum
//!
//! One CRC-32 (IEEE 802.3 polynomial, the one of zlib's `crc32` and `crc32fast`) covers every
//! metadata entry except `checksum` itself and every tensor (name, dtype, shape and bytes). It
//! does not depend on the order of keys in the JSON header, which safetensors does not fix. The
//! hashed byte sequence is, with `u64le(x)` the 8-byte little-endian encoding of `x` and strings
//! taken as their UTF-8 bytes:
//!
//! 1. for each `__metadata__` entry except `checksum`, in ascending byte order of the key:
//!    `u64le(len(key)) key u64le(len(value)) value`;
//! 2. then for each tensor, in ascending byte order of the name:
//!    `u64le(len(name)) name u64le(3) "F32" u64le(ndim) u64le(dim_0) … u64le(dim_ndim-1)
//!    u64le(len(bytes)) bytes`, where `bytes` are the tensor's bytes exactly as in the file.
//!
//! The header-length prefix and the data offsets are not hashed: safetensors itself checks that
//! they are consistent with each other and with the file's length, and any change that leaves
//! them consistent changes a hashed name, shape or byte.
//!
//! # Reading
//!
//! [`Checkpoint::read`] checks, in this order, and fails with a one-line error naming the file:
//! the file exists ([`CheckpointError::Missing`]); its length covers the header and the data
//! ([`CheckpointError::Truncated`]); it parses as safetensors and carries `format` =
//! `dail-gan-checkpoint` ([`CheckpointError::Corrupt`]); its `format_version` is not newer than
//! this build's ([`CheckpointError::NewerFormat`]: checked before the checksum, whose definition
//! a newer format may change); the checksum matches ([`CheckpointError::Corrupt`], "bit-flipped
//! or damaged"); and, if asked, task and algorithm match ([`CheckpointError::WrongRun`]).
//!
//! # Loading from Python
//!
//! ```python
//! import json, safetensors.torch            # or safetensors.numpy
//! from safetensors import safe_open
//! tensors = safetensors.torch.load_file("ckpt-00001200.safetensors")   # {name: tensor}
//! with safe_open("ckpt-00001200.safetensors", framework="pt") as f:
//!     md = f.metadata()                                                # {key: str}
//! meta = json.loads(md["meta"]); update = int(md["update"])
//! ```
//!
//! The learner's networks are named as `torch.nn.Sequential` names them (`policy.0.weight`,
//! …) and `meta` says how to rebuild them: see [`crate::torch_names`].
//!
//! [safetensors]: https://huggingface.co/docs/safetensors

use std::borrow::Cow;
use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::io::ErrorKind;
use std::path::{Path, PathBuf};

use safetensors::tensor::TensorInfo;
use safetensors::{Dtype, SafeTensors, View};

use crate::atomic_write::write_atomic;

/// The format version this build writes and the newest it reads.
///
/// 1: each network one flat tensor; 2: the networks' tensors named per layer as PyTorch names
/// them ([`crate::torch_names`]). The container and the checksum are the same in both, so this
/// module reads either; the learner refuses version 1's flat tensors with a message saying so.
/// A build of version 1 refuses files of version 2 as newer.
pub const CHECKPOINT_FORMAT_VERSION: u32 = 2;

/// The value of the `format` metadata key of every checkpoint.
pub const CHECKPOINT_FORMAT: &str = "dail-gan-checkpoint";

/// The metadata key under which the checksum is stored.
const CHECKSUM_KEY: &str = "checksum";

/// Prefix of the checksum value, naming the algorithm.
const CHECKSUM_PREFIX: &str = "crc32:";

/// safetensors' own limit on the JSON header (bytes).
const MAX_HEADER_LEN: u64 = 100_000_000;

/// Errors of writing, reading and finding checkpoints. Every message is one line naming the file
/// (or directory) at fault.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// The file or directory could not be read, written, renamed, synced or deleted.
    #[error("checkpoint {}: cannot {what}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What was being done (`read`, `write`, `delete`, …).
        what: &'static str,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The file is shorter than its header says: the write was cut off or the file was cut.
    #[error("checkpoint {}: truncated ({msg})", path.display())]
    Truncated {
        /// The file.
        path: PathBuf,
        /// How long it is and how long it should be.
        msg: String,
    },
    /// The file is not a valid checkpoint: checksum mismatch, unparsable header or metadata.
    #[error("checkpoint {}: corrupt (bit-flipped or damaged): {msg}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What did not verify.
        msg: String,
    },
    /// The file was written by a newer build, in a format version this build cannot read.
    #[error(
        "checkpoint {}: format version {found} is newer than the newest this build reads \
         ({supported}); use a newer build",
        path.display()
    )]
    NewerFormat {
        /// The file.
        path: PathBuf,
        /// The file's format version.
        found: u32,
        /// [`CHECKPOINT_FORMAT_VERSION`].
        supported: u32,
    },
    /// The file is a valid checkpoint of another task or algorithm.
    #[error("checkpoint {}: belongs to another run: {msg}", path.display())]
    WrongRun {
        /// The file.
        path: PathBuf,
        /// Which of task / algorithm differs, with both values.
        msg: String,
    },
    /// The file does not exist.
    #[error("checkpoint {}: no such file", path.display())]
    Missing {
        /// The file.
        path: PathBuf,
    },
    /// [`Checkpoint::write`] was given something it cannot store (shape and data length differ,
    /// duplicate or reserved tensor name).
    #[error("checkpoint {}: cannot write: {msg}", path.display())]
    Invalid {
        /// The file that was to be written.
        path: PathBuf,
        /// What is wrong, naming the tensor.
        msg: String,
    },
    /// [`newest_valid`] found checkpoint files but none of them verifies.
    #[error("checkpoint directory {}: none of {count} checkpoints verifies; the newest",
        path.display())]
    NoneValid {
        /// The directory.
        path: PathBuf,
        /// How many checkpoint files it holds.
        count: usize,
        /// The error of the newest one.
        #[source]
        newest: Box<CheckpointError>,
    },
}

/// Collapses a message to one line.
fn one_line(msg: impl std::fmt::Display) -> String {
    msg.to_string().replace(['\n', '\r'], " ")
}

fn io_err(path: &Path, what: &'static str, source: std::io::Error) -> CheckpointError {
    CheckpointError::Io {
        path: path.to_path_buf(),
        what,
        source,
    }
}

fn corrupt(path: &Path, msg: impl std::fmt::Display) -> CheckpointError {
    CheckpointError::Corrupt {
        path: path.to_path_buf(),
        msg: one_line(msg),
    }
}

/// A named flat f32 tensor with its shape (row-major; `data.len()` is the product of `shape`,
/// 1 for an empty shape).
#[derive(Debug, Clone, PartialEq)]
pub struct Tensor {
    /// Unique name within the checkpoint, e.g. `policy.0.weight` or `adam.value.m`.
    pub name: String,
    /// The shape; `[]` is a scalar.
    pub shape: Vec<usize>,
    /// The elements, row-major.
    pub data: Vec<f32>,
}

impl Tensor {
    /// A tensor from its parts.
    pub fn new(name: impl Into<String>, shape: Vec<usize>, data: Vec<f32>) -> Self {
        Self {
            name: name.into(),
            shape,
            data,
        }
    }
}

/// Everything the learner needs to resume: the contents of one checkpoint file.
#[derive(Debug, Clone, PartialEq)]
pub struct Checkpoint {
    /// The task (environment) the run trains on.
    pub task: String,
    /// The algorithm of the run.
    pub algo: String,
    /// Learner updates done; also names the file.
    pub update: u64,
    /// Version of the policy the learner last published.
    pub policy_version: u64,
    /// Environment steps consumed.
    pub env_steps: u64,
    /// Networks and optimiser moments, in the caller's order (kept on reading).
    pub tensors: Vec<Tensor>,
    /// Everything else: resolved config, RNG states, normaliser, algorithm state, step counts.
    pub meta: serde_json::Value,
}

/// The file name of the checkpoint of `update`: `ckpt-<update:08>.safetensors`.
pub fn file_name(update: u64) -> String {
    format!("ckpt-{update:08}.safetensors")
}

/// The update number of a checkpoint file name, `None` for any other name (including `*.tmp`).
fn parse_file_name(name: &str) -> Option<u64> {
    let digits = name.strip_prefix("ckpt-")?.strip_suffix(".safetensors")?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    digits.parse().ok()
}

/// Whether `name` is a temporary file left by [`Checkpoint::write`].
fn is_tmp_name(name: &str) -> bool {
    name.starts_with("ckpt-") && name.ends_with(".tmp")
}

/// A tensor's bytes, ready for safetensors.
struct F32View<'a> {
    shape: &'a [usize],
    bytes: Vec<u8>,
}

impl View for F32View<'_> {
    fn dtype(&self) -> Dtype {
        Dtype::F32
    }
    fn shape(&self) -> &[usize] {
        self.shape
    }
    fn data(&self) -> Cow<'_, [u8]> {
        Cow::Borrowed(&self.bytes)
    }
    fn data_len(&self) -> usize {
        self.bytes.len()
    }
}

/// The checksum of the module docs over sorted metadata (without `checksum`) and tensors given
/// as `(name, shape, bytes)`.
fn checksum<'a>(
    metadata: &BTreeMap<String, String>,
    tensors: impl IntoIterator<Item = (&'a str, &'a [usize], &'a [u8])>,
) -> String {
    fn put(h: &mut crc32fast::Hasher, bytes: &[u8]) {
        h.update(&(bytes.len() as u64).to_le_bytes());
        h.update(bytes);
    }
    let mut h = crc32fast::Hasher::new();
    for (k, v) in metadata.iter().filter(|(k, _)| k.as_str() != CHECKSUM_KEY) {
        put(&mut h, k.as_bytes());
        put(&mut h, v.as_bytes());
    }
    let mut tensors: Vec<_> = tensors.into_iter().collect();
    tensors.sort_by(|a, b| a.0.cmp(b.0));
    for (name, shape, bytes) in tensors {
        put(&mut h, name.as_bytes());
        put(&mut h, b"F32");
        h.update(&(shape.len() as u64).to_le_bytes());
        for &d in shape {
            h.update(&(d as u64).to_le_bytes());
        }
        put(&mut h, bytes);
    }
    format!("{CHECKSUM_PREFIX}{:08x}", h.finalize())
}

impl Checkpoint {
    /// The tensor called `name`, if any.
    pub fn tensor(&self, name: &str) -> Option<&Tensor> {
        self.tensors.iter().find(|t| t.name == name)
    }

    /// The complete file contents, with `format_version` set to `version` (tests write other
    /// versions). `path` only names the file in errors.
    fn encode(&self, path: &Path, version: u32) -> Result<Vec<u8>, CheckpointError> {
        let invalid = |msg: String| CheckpointError::Invalid {
            path: path.to_path_buf(),
            msg,
        };
        let mut names = BTreeSet::new();
        let mut views = Vec::with_capacity(self.tensors.len());
        for t in &self.tensors {
            if t.name == "__metadata__" || t.name.is_empty() {
                return Err(invalid(format!("tensor name {:?} is reserved", t.name)));
            }
            if !names.insert(t.name.as_str()) {
                return Err(invalid(format!("two tensors are named {:?}", t.name)));
            }
            let n = t.shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
            if n != Some(t.data.len()) {
                return Err(invalid(format!(
                    "tensor {:?} has shape {:?} but {} elements",
                    t.name,
                    t.shape,
                    t.data.len()
                )));
            }
            let bytes = t.data.iter().flat_map(|x| x.to_le_bytes()).collect();
            views.push((
                t.name.as_str(),
                F32View {
                    shape: &t.shape,
                    bytes,
                },
            ));
        }
        let order: Vec<&str> = self.tensors.iter().map(|t| t.name.as_str()).collect();
        let mut md = BTreeMap::new();
        md.insert("format".to_string(), CHECKPOINT_FORMAT.to_string());
        md.insert("format_version".to_string(), version.to_string());
        md.insert("task".to_string(), self.task.clone());
        md.insert("algo".to_string(), self.algo.clone());
        md.insert("update".to_string(), self.update.to_string());
        md.insert(
            "policy_version".to_string(),
            self.policy_version.to_string(),
        );
        md.insert("env_steps".to_string(), self.env_steps.to_string());
        md.insert("meta".to_string(), self.meta.to_string());
        md.insert(
            "tensor_order".to_string(),
            serde_json::Value::from(order).to_string(),
        );
        let sum = checksum(
            &md,
            views
                .iter()
                .map(|(name, v)| (*name, v.shape, v.bytes.as_slice())),
        );
        md.insert(CHECKSUM_KEY.to_string(), sum);
        safetensors::serialize(views, Some(md.into_iter().collect()))
            .map_err(|e| invalid(one_line(e)))
    }

    /// Atomic write into `dir` (tmp file in the same dir, write, fsync file, rename, fsync dir);
    /// returns the path. Then deletes all but the newest `keep` checkpoints.
    ///
    /// `dir` is created if missing. An existing checkpoint of the same update is replaced. The
    /// file just written is never deleted, even if files of higher updates exist (as after a
    /// resume from an older checkpoint): `keep` counts it plus the newest `keep - 1` others.
    /// `keep == 0` keeps everything. Stale `ckpt-*.tmp` files are deleted. If deleting fails, the
    /// error is returned, but the new checkpoint is already durable.
    pub fn write(&self, dir: &Path, keep: usize) -> Result<PathBuf, CheckpointError> {
        let path = dir.join(file_name(self.update));
        let bytes = self.encode(&path, CHECKPOINT_FORMAT_VERSION)?;
        fs::create_dir_all(dir).map_err(|e| io_err(dir, "create the directory", e))?;
        write_atomic(&path, &bytes).map_err(|e| io_err(&path, "write", e))?;

        let mut removed = false;
        let entries = fs::read_dir(dir).map_err(|e| io_err(dir, "list", e))?;
        for entry in entries {
            let entry = entry.map_err(|e| io_err(dir, "list", e))?;
            let name = entry.file_name();
            if name.to_str().is_some_and(is_tmp_name) {
                remove(&entry.path())?;
                removed = true;
            }
        }
        if keep > 0 {
            let others = list(dir)?.into_iter().filter(|p| *p != path);
            for old in others.skip(keep - 1) {
                remove(&old)?;
                removed = true;
            }
        }
        if removed {
            sync_dir(dir)?;
        }
        Ok(path)
    }

    /// Reads and verifies one file (checksum, format version), and checks task/algo if `expect`
    /// is Some((task, algo)).
    pub fn read(path: &Path, expect: Option<(&str, &str)>) -> Result<Self, CheckpointError> {
        let bytes = fs::read(path).map_err(|e| match e.kind() {
            ErrorKind::NotFound => CheckpointError::Missing {
                path: path.to_path_buf(),
            },
            _ => io_err(path, "read", e),
        })?;
        Self::decode(&bytes, path, expect)
    }

    /// Verifies and parses the contents of a checkpoint file. `path` names it in errors.
    fn decode(
        bytes: &[u8],
        path: &Path,
        expect: Option<(&str, &str)>,
    ) -> Result<Self, CheckpointError> {
        let truncated = |msg: String| CheckpointError::Truncated {
            path: path.to_path_buf(),
            msg,
        };
        let len = bytes.len() as u64;
        let Some(prefix) = bytes.first_chunk::<8>() else {
            return Err(truncated(format!(
                "{len} bytes, shorter than the 8-byte header length"
            )));
        };
        let n = u64::from_le_bytes(*prefix);
        if n > MAX_HEADER_LEN {
            return Err(corrupt(
                path,
                format!("header length field {n} is implausible"),
            ));
        }
        if 8 + n > len {
            return Err(truncated(format!(
                "{len} bytes, but the header alone needs {}",
                8 + n
            )));
        }
        // Compare the length the header declares with the file's before safetensors does, to
        // tell a cut file from a damaged one (and to keep huge declared offsets away from its
        // unchecked arithmetic).
        if let Some(declared) = declared_data_len(&bytes[8..8 + n as usize]) {
            match declared.checked_add(8 + n) {
                Some(want) if want > len => {
                    return Err(truncated(format!(
                        "{len} bytes, but the header declares {want}"
                    )))
                }
                Some(want) if want < len => {
                    return Err(corrupt(
                        path,
                        format!("{len} bytes, but the header declares only {want}"),
                    ))
                }
                Some(_) => {}
                None => return Err(corrupt(path, "the header declares an impossible length")),
            }
        }
        let (n, header) = SafeTensors::read_metadata(bytes)
            .map_err(|e| corrupt(path, format!("not a valid safetensors file: {e}")))?;
        let data = &bytes[8 + n..];

        let md: BTreeMap<String, String> = header
            .metadata()
            .iter()
            .flat_map(|m| m.iter())
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        let get = |key: &str| {
            md.get(key)
                .map(String::as_str)
                .ok_or_else(|| corrupt(path, format!("metadata has no {key:?}")))
        };
        if md.get("format").map(String::as_str) != Some(CHECKPOINT_FORMAT) {
            return Err(corrupt(
                path,
                format!(
                    "not a DAIL-GAN checkpoint (metadata \"format\" is not {CHECKPOINT_FORMAT:?})"
                ),
            ));
        }
        let version = get("format_version")?;
        let version: u32 = version
            .parse()
            .map_err(|_| corrupt(path, format!("format_version {version:?} is not a number")))?;
        if version > CHECKPOINT_FORMAT_VERSION {
            return Err(CheckpointError::NewerFormat {
                path: path.to_path_buf(),
                found: version,
                supported: CHECKPOINT_FORMAT_VERSION,
            });
        }
        if version == 0 {
            return Err(corrupt(path, "format_version 0 does not exist"));
        }

        let names = header.offset_keys();
        let mut views: Vec<(&str, &TensorInfo, &[u8])> = Vec::with_capacity(names.len());
        for name in &names {
            let info = header
                .info(name)
                .ok_or_else(|| corrupt(path, format!("tensor {name:?} has no entry")))?;
            let (s, e) = info.data_offsets;
            let slice = data
                .get(s..e)
                .ok_or_else(|| corrupt(path, format!("tensor {name:?} lies outside the file")))?;
            if info.dtype != Dtype::F32 {
                return Err(corrupt(
                    path,
                    format!(
                        "tensor {name:?} has dtype {} (only F32 is written)",
                        info.dtype
                    ),
                ));
            }
            views.push((name.as_str(), info, slice));
        }
        let computed = checksum(
            &md,
            views
                .iter()
                .map(|(name, info, slice)| (*name, info.shape.as_slice(), *slice)),
        );
        let stored = get(CHECKSUM_KEY)?;
        if stored != computed {
            return Err(corrupt(
                path,
                format!("checksum mismatch (stored {stored}, computed {computed})"),
            ));
        }

        let u64_of = |key: &str| -> Result<u64, CheckpointError> {
            let v = get(key)?;
            v.parse()
                .map_err(|_| corrupt(path, format!("{key} {v:?} is not a u64")))
        };
        let ck_task = get("task")?.to_string();
        let ck_algo = get("algo")?.to_string();
        if let Some((task, algo)) = expect {
            if ck_task != task {
                return Err(CheckpointError::WrongRun {
                    path: path.to_path_buf(),
                    msg: format!("task is {ck_task:?}, this run's is {task:?}"),
                });
            }
            if ck_algo != algo {
                return Err(CheckpointError::WrongRun {
                    path: path.to_path_buf(),
                    msg: format!("algorithm is {ck_algo:?}, this run's is {algo:?}"),
                });
            }
        }
        let meta: serde_json::Value = serde_json::from_str(get("meta")?)
            .map_err(|e| corrupt(path, format!("metadata \"meta\" is not JSON: {e}")))?;
        let order: Vec<String> = serde_json::from_str(get("tensor_order")?)
            .map_err(|e| corrupt(path, format!("metadata \"tensor_order\": {e}")))?;
        let unique: BTreeSet<&str> = order.iter().map(String::as_str).collect();
        if unique.len() != order.len() || order.len() != views.len() {
            return Err(corrupt(
                path,
                "tensor_order does not list the file's tensors",
            ));
        }
        let mut tensors = Vec::with_capacity(order.len());
        for name in order {
            let (_, info, slice) = views
                .iter()
                .find(|(n, _, _)| *n == name)
                .ok_or_else(|| corrupt(path, format!("tensor_order names {name:?}, absent")))?;
            let data = slice
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            tensors.push(Tensor {
                name,
                shape: info.shape.clone(),
                data,
            });
        }
        Ok(Self {
            task: ck_task,
            algo: ck_algo,
            update: u64_of("update")?,
            policy_version: u64_of("policy_version")?,
            env_steps: u64_of("env_steps")?,
            tensors,
            meta,
        })
    }
}

/// The data length a JSON header declares: the largest end offset of its tensors; `None` if
/// the header is no JSON object (safetensors then says what is wrong).
fn declared_data_len(header: &[u8]) -> Option<u64> {
    let Ok(serde_json::Value::Object(map)) = serde_json::from_slice(header) else {
        return None;
    };
    let ends = map
        .iter()
        .filter(|(k, _)| k.as_str() != "__metadata__")
        .filter_map(|(_, v)| v.get("data_offsets")?.get(1)?.as_u64());
    Some(ends.max().unwrap_or(0))
}

/// Makes a rename or deletion in `dir` durable.
fn sync_dir(dir: &Path) -> Result<(), CheckpointError> {
    crate::atomic_write::sync_dir(dir).map_err(|e| io_err(dir, "fsync the directory", e))
}

/// Deletes a file; one already gone is fine.
fn remove(path: &Path) -> Result<(), CheckpointError> {
    match fs::remove_file(path) {
        Err(e) if e.kind() != ErrorKind::NotFound => Err(io_err(path, "delete", e)),
        _ => Ok(()),
    }
}

/// All checkpoint files in `dir`, newest (highest update) first.
///
/// Only names of the form `ckpt-<digits>.safetensors` count; temporary files and anything else
/// are ignored. A directory that does not exist holds no checkpoints.
pub fn list(dir: &Path) -> Result<Vec<PathBuf>, CheckpointError> {
    let entries = match fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(io_err(dir, "list", e)),
    };
    let mut found = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| io_err(dir, "list", e))?;
        let Some(update) = entry.file_name().to_str().and_then(parse_file_name) else {
            continue;
        };
        if entry
            .file_type()
            .is_ok_and(|t| t.is_file() || t.is_symlink())
        {
            found.push((update, entry.path()));
        }
    }
    found.sort_by(|a, b| b.cmp(a));
    Ok(found.into_iter().map(|(_, p)| p).collect())
}

/// The newest checkpoint in `dir` that verifies; returns it and the errors of newer files that
/// did not verify (so the caller can log "skipped ckpt-…: corrupt").
///
/// Only damage is skipped: [`CheckpointError::Truncated`], [`CheckpointError::Corrupt`] and
/// [`CheckpointError::Missing`] (deleted meanwhile). A newer checkpoint of another task or
/// algorithm, of a newer format, or one that cannot be read for another reason (permissions)
/// stops the search with its error, since resuming from an older file would silently drop
/// progress. `Ok(None)` means `dir` holds no checkpoint file (fresh run); files that all fail to
/// verify give [`CheckpointError::NoneValid`], so damage never silently restarts a run.
pub fn newest_valid(
    dir: &Path,
    expect: Option<(&str, &str)>,
) -> Result<Option<(Checkpoint, PathBuf, Vec<CheckpointError>)>, CheckpointError> {
    let files = list(dir)?;
    let count = files.len();
    let mut skipped = Vec::new();
    for path in files {
        match Checkpoint::read(&path, expect) {
            Ok(ck) => return Ok(Some((ck, path, skipped))),
            Err(
                e @ (CheckpointError::Truncated { .. }
                | CheckpointError::Corrupt { .. }
                | CheckpointError::Missing { .. }),
            ) => skipped.push(e),
            Err(e) => return Err(e),
        }
    }
    match skipped.into_iter().next() {
        None => Ok(None),
        Some(newest) => Err(CheckpointError::NoneValid {
            path: dir.to_path_buf(),
            count,
            newest: Box::new(newest),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    /// A fresh directory under the system temp dir (its path, and `tempfile`'s guard that
    /// removes it on drop).
    struct TestDir(PathBuf, #[allow(dead_code)] tempfile::TempDir);

    impl TestDir {
        fn new(tag: &str) -> Self {
            let t = tempfile::Builder::new()
                .prefix(&format!("dail-ckpt-{tag}-"))
                .tempdir()
                .unwrap();
            Self(t.path().to_path_buf(), t)
        }
    }

    fn sample(update: u64) -> Checkpoint {
        let w: Vec<f32> = (0..12).map(|i| i as f32 * 0.37 - 1.5).collect();
        Checkpoint {
            task: "CartPole-v1".into(),
            algo: "dail-gan".into(),
            update,
            policy_version: u64::MAX - 1,
            env_steps: 9_007_199_254_740_993, // 2^53 + 1: not representable as f64
            tensors: vec![
                Tensor::new("policy.0.weight", vec![3, 4], w),
                Tensor::new("policy.0.bias", vec![4], vec![0.0, -0.0, 1e-42, f32::MAX]),
                Tensor::new(
                    "adam.policy.0.bias.m",
                    vec![4],
                    vec![
                        f32::NAN,
                        f32::INFINITY,
                        f32::NEG_INFINITY,
                        f32::from_bits(0x7fc0_1234),
                    ],
                ),
                Tensor::new("value.log_std", vec![], vec![-0.5]),
                Tensor::new("d.empty", vec![0, 5], vec![]),
                Tensor::new(
                    "g.0.weight",
                    vec![2, 1, 3],
                    vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
                ),
            ],
            meta: json!({
                "config": {"lr": 3e-4, "layers": [64, 64], "name": "line\n\"quoted\" ünï"},
                "rng": {"learner": [u64::MAX, 12_345_678_901_234_567_890_u64]},
                "normalizer": {"mean": [0.1, -2.5e-8], "count": 1_000_000},
                "algo_state": {"lambda": 0.25, "phase": null, "marker": "markervalue"},
                "adam_steps": {"policy": 42, "value": 42},
            }),
        }
    }

    /// Equality with tensors compared bit for bit (NaN payloads included).
    fn assert_bit_exact(a: &Checkpoint, b: &Checkpoint) {
        assert_eq!(
            (
                &a.task,
                &a.algo,
                a.update,
                a.policy_version,
                a.env_steps,
                &a.meta
            ),
            (
                &b.task,
                &b.algo,
                b.update,
                b.policy_version,
                b.env_steps,
                &b.meta
            )
        );
        assert_eq!(a.tensors.len(), b.tensors.len());
        for (x, y) in a.tensors.iter().zip(&b.tensors) {
            assert_eq!((&x.name, &x.shape), (&y.name, &y.shape));
            let bits = |t: &Tensor| t.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(x), bits(y), "tensor {}", x.name);
        }
    }

    /// The error is one line and names the file.
    fn assert_names(e: &CheckpointError, path: &Path) {
        let msg = e.to_string();
        assert!(!msg.contains('\n'), "not one line: {msg}");
        assert!(msg.contains(&path.display().to_string()), "no path: {msg}");
    }

    fn updates(paths: &[PathBuf]) -> Vec<u64> {
        paths
            .iter()
            .map(|p| parse_file_name(p.file_name().unwrap().to_str().unwrap()).unwrap())
            .collect()
    }

    #[test]
    fn round_trip_is_bit_exact() {
        let dir = TestDir::new("roundtrip");
        let ck = sample(1234);
        let path = ck.write(&dir.0, 3).unwrap();
        assert_eq!(path, dir.0.join("ckpt-00001234.safetensors"));
        let back = Checkpoint::read(&path, Some(("CartPole-v1", "dail-gan"))).unwrap();
        assert_bit_exact(&ck, &back);
        let names: Vec<_> = back.tensors.iter().map(|t| t.name.as_str()).collect();
        assert_eq!(names[0], "policy.0.weight", "caller's order is kept");
        assert_eq!(back.tensor("value.log_std").unwrap().data, vec![-0.5]);
        assert!(back.tensor("nope").is_none());
        // No tensors at all is fine too.
        let bare = Checkpoint {
            tensors: vec![],
            meta: json!(null),
            ..sample(7)
        };
        let p = bare.write(&dir.0, 0).unwrap();
        assert_eq!(Checkpoint::read(&p, None).unwrap(), bare);
    }

    #[test]
    fn meta_floats_round_trip_bit_exactly() {
        // serde_json's default float parser is off by one ulp for ~8% of f64 values; resuming
        // bit-exactly needs its `float_roundtrip` feature (enabled in the workspace).
        let xs: [f64; 4] = [
            1.8017933438838418,
            3.8069366128071636,
            1.0715660391465826e-75,
            0.1,
        ];
        let ck = Checkpoint {
            meta: json!({ "normalizer": { "mean": xs } }),
            ..sample(3)
        };
        let path = Path::new("ckpt-00000003.safetensors");
        let bytes = ck.encode(path, CHECKPOINT_FORMAT_VERSION).unwrap();
        let back = Checkpoint::decode(&bytes, path, None).unwrap();
        let got: Vec<u64> = back.meta["normalizer"]["mean"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap().to_bits())
            .collect();
        let want: Vec<u64> = xs.iter().map(|x| x.to_bits()).collect();
        assert_eq!(got, want, "enable serde_json's float_roundtrip feature");
    }

    #[test]
    fn checksum_is_the_documented_byte_sequence() {
        let ck = Checkpoint {
            tensors: vec![
                Tensor::new("b", vec![2], vec![1.0, 2.0]),
                Tensor::new("a", vec![], vec![3.0]),
            ],
            meta: json!({"k": 1}),
            ..sample(5)
        };
        let bytes = ck
            .encode(Path::new("x"), CHECKPOINT_FORMAT_VERSION)
            .unwrap();
        let (_, header) = SafeTensors::read_metadata(&bytes).unwrap();
        let md: BTreeMap<String, String> = header
            .metadata()
            .iter()
            .flat_map(|m| m.iter())
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        let mut seq = Vec::new();
        let put = |seq: &mut Vec<u8>, b: &[u8]| {
            seq.extend((b.len() as u64).to_le_bytes());
            seq.extend(b);
        };
        for (k, v) in md.iter().filter(|(k, _)| *k != "checksum") {
            put(&mut seq, k.as_bytes());
            put(&mut seq, v.as_bytes());
        }
        put(&mut seq, b"a");
        put(&mut seq, b"F32");
        seq.extend(0u64.to_le_bytes());
        put(&mut seq, &3.0f32.to_le_bytes());
        put(&mut seq, b"b");
        put(&mut seq, b"F32");
        seq.extend(1u64.to_le_bytes());
        seq.extend(2u64.to_le_bytes());
        put(
            &mut seq,
            &[1.0f32.to_le_bytes(), 2.0f32.to_le_bytes()].concat(),
        );
        let want = format!("crc32:{:08x}", crc32fast::hash(&seq));
        assert_eq!(md["checksum"], want);
        let keys: Vec<_> = md.keys().map(String::as_str).collect();
        assert_eq!(
            keys,
            [
                "algo",
                "checksum",
                "env_steps",
                "format",
                "format_version",
                "meta",
                "policy_version",
                "task",
                "tensor_order",
                "update"
            ]
        );
    }

    #[test]
    fn leftover_tmp_is_ignored_and_cleaned_up() {
        let dir = TestDir::new("tmp");
        sample(100).write(&dir.0, 3).unwrap();
        // A crash mid-write of update 200 left its temporary file: a prefix of a real one.
        let full = sample(200).encode(&dir.0, 1).unwrap();
        let tmp = dir.0.join("ckpt-00000200.safetensors.4242.tmp");
        fs::write(&tmp, &full[..full.len() / 2]).unwrap();
        let other = dir.0.join("notes.txt");
        fs::write(&other, "keep me").unwrap();
        fs::create_dir(dir.0.join("ckpt-00000300.safetensors")).unwrap(); // not a file

        assert_eq!(updates(&list(&dir.0).unwrap()), [100]);
        let (ck, path, skipped) = newest_valid(&dir.0, None).unwrap().unwrap();
        assert_eq!((ck.update, skipped.len()), (100, 0));
        assert_eq!(path, dir.0.join("ckpt-00000100.safetensors"));

        sample(110).write(&dir.0, 3).unwrap();
        assert!(!tmp.exists(), "stale tmp file deleted by the next write");
        assert!(other.exists());
        assert_eq!(updates(&list(&dir.0).unwrap()), [110, 100]);
        let leftovers: Vec<_> = fs::read_dir(&dir.0)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .filter(|n| n.ends_with(".tmp"))
            .collect();
        assert!(leftovers.is_empty(), "{leftovers:?}");
    }

    #[test]
    fn keep_k_deletes_the_oldest() {
        let dir = TestDir::new("keep");
        for u in [1, 2, 3, 4, 5] {
            sample(u).write(&dir.0, 3).unwrap();
        }
        assert_eq!(updates(&list(&dir.0).unwrap()), [5, 4, 3]);
        // Resumed from an older checkpoint: the file just written survives.
        sample(2).write(&dir.0, 2).unwrap();
        assert_eq!(updates(&list(&dir.0).unwrap()), [5, 2]);
        sample(9).write(&dir.0, 1).unwrap();
        assert_eq!(updates(&list(&dir.0).unwrap()), [9]);
        // keep = 0 keeps everything; rewriting an update replaces it.
        sample(10).write(&dir.0, 0).unwrap();
        sample(10).write(&dir.0, 0).unwrap();
        assert_eq!(updates(&list(&dir.0).unwrap()), [10, 9]);
        // Large update numbers sort numerically, not by name.
        sample(123_456_789).write(&dir.0, 0).unwrap();
        assert_eq!(updates(&list(&dir.0).unwrap()), [123_456_789, 10, 9]);
    }

    #[test]
    fn truncated_file_is_an_error_naming_it() {
        let path = Path::new("/run/x/checkpoints/ckpt-00000007.safetensors");
        let bytes = sample(7).encode(path, 1).unwrap();
        for cut in 0..bytes.len() {
            let e = Checkpoint::decode(&bytes[..cut], path, None).unwrap_err();
            assert!(
                matches!(e, CheckpointError::Truncated { .. }),
                "cut {cut}: {e}"
            );
            assert_names(&e, path);
        }
        // Through real files: cut inside the length prefix, the header and the data.
        let dir = TestDir::new("trunc");
        let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        for cut in [0, 5, 8 + n / 2, 8 + n + 3, bytes.len() - 1] {
            let p = dir.0.join(file_name(7));
            fs::write(&p, &bytes[..cut]).unwrap();
            let e = Checkpoint::read(&p, None).unwrap_err();
            assert!(
                matches!(e, CheckpointError::Truncated { .. }),
                "cut {cut}: {e}"
            );
            assert_names(&e, &p);
        }
        // Extra bytes at the end are damage too.
        let p = dir.0.join(file_name(8));
        fs::write(&p, [&bytes[..], b"xx"].concat()).unwrap();
        let e = Checkpoint::read(&p, None).unwrap_err();
        assert!(matches!(e, CheckpointError::Corrupt { .. }), "{e}");
    }

    #[test]
    fn every_single_bit_flip_is_detected() {
        let path = Path::new("ckpt-00000007.safetensors");
        let bytes = sample(7).encode(path, 1).unwrap();
        let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        let mut flipped = bytes.clone();
        for i in 0..bytes.len() {
            for bit in 0..8 {
                flipped[i] ^= 1 << bit;
                let r = Checkpoint::decode(&flipped, path, Some(("CartPole-v1", "dail-gan")));
                flipped[i] ^= 1 << bit;
                let e = r.expect_err(&format!("flip of byte {i} bit {bit} went unnoticed"));
                assert_names(&e, path);
                if i >= 8 + n {
                    let msg = e.to_string();
                    assert!(
                        matches!(e, CheckpointError::Corrupt { .. })
                            && msg.contains("checksum mismatch"),
                        "data byte {i}: {msg}"
                    );
                }
            }
        }
        // In metadata values (the meta blob, the task name): bits that keep the JSON valid.
        for needle in ["markervalue", "CartPole"] {
            let at = bytes
                .windows(needle.len())
                .position(|w| w == needle.as_bytes())
                .unwrap();
            for i in at..at + needle.len() {
                for bit in 0..6 {
                    flipped[i] ^= 1 << bit;
                    let e = Checkpoint::decode(&flipped, path, None).unwrap_err();
                    flipped[i] ^= 1 << bit;
                    assert!(e.to_string().contains("checksum mismatch"), "{needle}: {e}");
                }
            }
        }
        // Through a real file.
        let dir = TestDir::new("flip");
        let p = sample(7).write(&dir.0, 0).unwrap();
        let mut raw = fs::read(&p).unwrap();
        let last = raw.len() - 1;
        raw[last] ^= 0x10;
        fs::write(&p, &raw).unwrap();
        let e = Checkpoint::read(&p, None).unwrap_err();
        assert!(matches!(e, CheckpointError::Corrupt { .. }), "{e}");
        assert_names(&e, &p);
        assert!(e.to_string().contains("bit-flipped or damaged"), "{e}");
    }

    #[test]
    fn crafted_headers_give_errors_not_panics() {
        let path = Path::new("ckpt-00000001.safetensors");
        let file = |header: String| {
            let mut h = header.into_bytes();
            h.resize(h.len().next_multiple_of(8), b' ');
            [&(h.len() as u64).to_le_bytes()[..], &h, &[0u8; 16]].concat()
        };
        // Eight contiguous U8 tensors of 2^61 - 1 bytes each end just below 2^64.
        let size = (1u64 << 61) - 1;
        let huge: Vec<String> = (0..8u64)
            .map(|i| {
                format!(
                    "\"t{i}\":{{\"dtype\":\"U8\",\"shape\":[{size}],\"data_offsets\":[{},{}]}}",
                    i * size,
                    (i + 1) * size
                )
            })
            .collect();
        let cases = [
            format!("{{{}}}", huge.join(",")),
            format!(
                "{{\"a\":{{\"dtype\":\"F32\",\"shape\":[{}],\"data_offsets\":[0,{}]}}}}",
                u64::MAX,
                u64::MAX
            ),
            "{\"a\":{\"dtype\":\"F32\",\"shape\":[4],\"data_offsets\":[0,16]}}".to_string(),
            "{\"a\":{\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[0,16]}}".to_string(),
            "[1,2,3]".to_string(),
            "{\"__metadata__\":{\"format\":\"dail-gan-checkpoint\"}}".to_string(),
            format!("{}{}", "[".repeat(10_000), "]".repeat(10_000)),
        ];
        for header in cases {
            let e = Checkpoint::decode(&file(header), path, None).unwrap_err();
            assert_names(&e, path);
        }
    }

    #[test]
    fn newer_format_and_other_run_are_refused() {
        let dir = TestDir::new("version");
        let p = dir.0.join(file_name(7));
        fs::write(
            &p,
            sample(7).encode(&p, CHECKPOINT_FORMAT_VERSION + 1).unwrap(),
        )
        .unwrap();
        let e = Checkpoint::read(&p, None).unwrap_err();
        assert!(
            matches!(
                e,
                CheckpointError::NewerFormat {
                    found,
                    supported: CHECKPOINT_FORMAT_VERSION,
                    ..
                } if found == CHECKPOINT_FORMAT_VERSION + 1
            ),
            "{e}"
        );
        assert_names(&e, &p);
        let e = newest_valid(&dir.0, None).unwrap_err();
        assert!(matches!(e, CheckpointError::NewerFormat { .. }), "{e}");
        fs::remove_file(&p).unwrap();

        let p = sample(8).write(&dir.0, 0).unwrap();
        assert!(Checkpoint::read(&p, None).is_ok());
        assert!(Checkpoint::read(&p, Some(("CartPole-v1", "dail-gan"))).is_ok());
        for (expect, word) in [
            (("Hopper-v4", "dail-gan"), "task"),
            (("CartPole-v1", "ppo"), "algorithm"),
        ] {
            let e = Checkpoint::read(&p, Some(expect)).unwrap_err();
            assert!(matches!(e, CheckpointError::WrongRun { .. }), "{e}");
            assert!(e.to_string().contains(word), "{e}");
            assert_names(&e, &p);
            let e = newest_valid(&dir.0, Some(expect)).unwrap_err();
            assert!(matches!(e, CheckpointError::WrongRun { .. }), "{e}");
        }

        // A safetensors file that is no checkpoint, and a file that is no safetensors.
        let foreign = dir.0.join("ckpt-00000001.safetensors");
        let t = F32View {
            shape: &[1],
            bytes: 1.0f32.to_le_bytes().to_vec(),
        };
        fs::write(&foreign, safetensors::serialize([("w", t)], None).unwrap()).unwrap();
        let e = Checkpoint::read(&foreign, None).unwrap_err();
        assert!(e.to_string().contains("not a DAIL-GAN checkpoint"), "{e}");
        fs::write(&foreign, b"hello, this is not a checkpoint at all").unwrap();
        let e = Checkpoint::read(&foreign, None).unwrap_err();
        assert!(!matches!(e, CheckpointError::Io { .. }), "{e}");
        assert_names(&e, &foreign);
    }

    #[test]
    fn newest_valid_skips_damaged_newer_files() {
        let dir = TestDir::new("newest");
        assert!(newest_valid(&dir.0, None).unwrap().is_none());
        assert!(newest_valid(&dir.0.join("absent"), None).unwrap().is_none());
        for u in [10, 20, 30] {
            sample(u).write(&dir.0, 0).unwrap();
        }
        let p30 = dir.0.join(file_name(30));
        let mut raw = fs::read(&p30).unwrap();
        let mid = raw.len() - 10;
        raw[mid] ^= 0x01;
        fs::write(&p30, &raw).unwrap();
        let p20 = dir.0.join(file_name(20));
        let raw = fs::read(&p20).unwrap();
        fs::write(&p20, &raw[..raw.len() - 100]).unwrap();

        let (ck, path, skipped) = newest_valid(&dir.0, Some(("CartPole-v1", "dail-gan")))
            .unwrap()
            .unwrap();
        assert_eq!((ck.update, path), (10, dir.0.join(file_name(10))));
        assert_eq!(skipped.len(), 2);
        assert!(matches!(skipped[0], CheckpointError::Corrupt { .. }));
        assert_names(&skipped[0], &p30);
        assert!(matches!(skipped[1], CheckpointError::Truncated { .. }));
        assert_names(&skipped[1], &p20);

        fs::write(dir.0.join(file_name(10)), b"").unwrap();
        let e = newest_valid(&dir.0, None).unwrap_err();
        assert!(
            matches!(e, CheckpointError::NoneValid { count: 3, .. }),
            "{e}"
        );
        assert!(!e.to_string().contains('\n'));
    }

    #[test]
    fn bad_input_to_write_and_missing_file() {
        let dir = TestDir::new("invalid");
        let mut ck = sample(1);
        ck.tensors
            .push(Tensor::new("bad", vec![2, 2], vec![1.0; 3]));
        let e = ck.write(&dir.0, 0).unwrap_err();
        assert!(matches!(e, CheckpointError::Invalid { .. }), "{e}");
        assert!(e.to_string().contains("\"bad\""), "{e}");
        let mut ck = sample(1);
        ck.tensors.push(ck.tensors[0].clone());
        assert!(matches!(
            ck.write(&dir.0, 0),
            Err(CheckpointError::Invalid { .. })
        ));
        let mut ck = sample(1);
        ck.tensors
            .push(Tensor::new("__metadata__", vec![], vec![0.0]));
        assert!(matches!(
            ck.write(&dir.0, 0),
            Err(CheckpointError::Invalid { .. })
        ));
        assert!(list(&dir.0).unwrap().is_empty());

        let p = dir.0.join(file_name(3));
        let e = Checkpoint::read(&p, None).unwrap_err();
        assert!(matches!(e, CheckpointError::Missing { .. }), "{e}");
        assert_names(&e, &p);
    }
}
