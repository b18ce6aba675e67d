//! The DAPG expert policies of the Adroit tasks (Rajeswaran et al. 2018; mjrl Gaussian MLPs,
//! converted to plain `.npz` in `shared/data/adroit/`, whose README documents the layout):
//! loading and the forward pass.
//!
//! Each file holds `w0 [32, obs]`, `b0 [32]`, `w1 [32, 32]`, `b1 [32]`, `w2 [act, 32]`, `b2 [act]`
//! (torch `nn.Linear` layout, `[out, in]`), the input and output normalisation `in_shift`,
//! `in_scale [obs]`, `out_shift`, `out_scale [act]`, `log_std [act]`, `layer_sizes`, and test
//! vectors `test_obs [8, obs]` / `test_mean_action [8, act]` made with the original mjrl code.
//! The forward pass is mjrl's `FCNetwork.forward`, in f32:
//!
//! ```text
//! h    = (obs - in_shift) / (in_scale + 1e-8)
//! h    = tanh(w0 h + b0);  h = tanh(w1 h + b1)
//! mean = (w2 h + b2) * out_scale + out_shift
//! ```
//!
//! Evaluation uses the mean action; exploration adds `exp(log_std) * N(0, I)`. The environment
//! clips the action to [−1, 1].
//!
//! [`DoorHumanDemos`] reads the 25 human demonstrations of the Door task
//! (`door_human_demos.npz`): the recorded observations, actions and rewards (concatenated,
//! with episode offsets) and each demonstration's initial state (`init_qpos_reconstructed`,
//! `init_qvel`, `init_door_body_pos`, float64).

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use ndarray::{Array1, Array2, Dimension};
use ndarray_npy::{NpzReader, ReadableElement};

/// Environment variable naming the `shared/` folder (the DAPG files are in its `data/adroit/`);
/// default: `shared/` beside the workspace.
pub const SHARED_DIR_ENV_VAR: &str = "DAIL_SHARED_DIR";

/// Widest hidden layer accepted (the DAPG policies have 32 units).
pub const MAX_HIDDEN: usize = 256;

/// Errors reading a DAPG policy file. Every message is one line naming the file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DapgError {
    /// The file is not there.
    #[error("{path}: DAPG policy file not found (expected in shared/data/adroit/ beside the workspace, or under $DAIL_SHARED_DIR/data/adroit/)")]
    NotFound {
        /// The file.
        path: String,
    },
    /// The file could not be read as an npz archive, or an array is missing or of another type.
    #[error("{path}: {msg}")]
    Corrupt {
        /// The file.
        path: String,
        /// What was wrong.
        msg: String,
    },
    /// The arrays do not fit together.
    #[error("{path}: bad shapes: {msg}")]
    Shape {
        /// The file.
        path: String,
        /// What was wrong.
        msg: String,
    },
}

/// The folder with the DAPG files: `$DAIL_SHARED_DIR/data/adroit`, with `DAIL_SHARED_DIR`
/// defaulting to `shared/` beside this workspace.
pub fn shared_adroit_dir() -> PathBuf {
    let shared = std::env::var_os(SHARED_DIR_ENV_VAR)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared")));
    shared.join("data").join("adroit")
}

/// A DAPG expert policy (two tanh hidden layers, linear output, input/output normalisation).
#[derive(Debug, Clone, PartialEq)]
pub struct DapgPolicy {
    obs_dim: usize,
    act_dim: usize,
    hidden: [usize; 2],
    w0: Vec<f32>,
    b0: Vec<f32>,
    w1: Vec<f32>,
    b1: Vec<f32>,
    w2: Vec<f32>,
    b2: Vec<f32>,
    in_shift: Vec<f32>,
    in_scale: Vec<f32>,
    out_shift: Vec<f32>,
    out_scale: Vec<f32>,
    log_std: Vec<f32>,
    test_obs: Vec<f32>,
    test_mean_action: Vec<f32>,
}

fn read<A: ReadableElement, D: Dimension>(
    npz: &mut NpzReader<BufReader<File>>,
    path: &Path,
    key: &str,
) -> Result<ndarray::Array<A, D>, DapgError> {
    npz.by_name(key).map_err(|e| DapgError::Corrupt {
        path: path.display().to_string(),
        msg: format!("array `{key}`: {e}").replace(['\n', '\r'], " "),
    })
}

/// Opens `path` as an npz archive: [`DapgError::NotFound`] if it is not a file,
/// [`DapgError::Corrupt`] if it cannot be read as one.
fn open_npz(path: &Path) -> Result<NpzReader<BufReader<File>>, DapgError> {
    let p = || path.display().to_string();
    if !path.is_file() {
        return Err(DapgError::NotFound { path: p() });
    }
    let file = File::open(path).map_err(|e| DapgError::Corrupt {
        path: p(),
        msg: e.to_string(),
    })?;
    NpzReader::new(BufReader::new(file)).map_err(|e| DapgError::Corrupt {
        path: p(),
        msg: format!("not an npz archive ({e})"),
    })
}

fn flat<A: Clone, D: Dimension>(a: ndarray::Array<A, D>) -> Vec<A> {
    a.iter().cloned().collect()
}

impl DapgPolicy {
    /// Reads a policy file (`door_expert_policy.npz`, `hammer_expert_policy.npz`) and checks that
    /// its arrays fit together.
    pub fn load(path: &Path) -> Result<Self, DapgError> {
        let p = || path.display().to_string();
        let mut npz = open_npz(path)?;
        let w0: Array2<f32> = read(&mut npz, path, "w0")?;
        let w1: Array2<f32> = read(&mut npz, path, "w1")?;
        let w2: Array2<f32> = read(&mut npz, path, "w2")?;
        let test_obs: Array2<f32> = read(&mut npz, path, "test_obs")?;
        let test_mean_action: Array2<f32> = read(&mut npz, path, "test_mean_action")?;
        let mut vec1 = |key: &str| -> Result<Vec<f32>, DapgError> {
            let a: Array1<f32> = read(&mut npz, path, key)?;
            Ok(a.to_vec())
        };
        let (b0, b1, b2) = (vec1("b0")?, vec1("b1")?, vec1("b2")?);
        let (in_shift, in_scale) = (vec1("in_shift")?, vec1("in_scale")?);
        let (out_shift, out_scale) = (vec1("out_shift")?, vec1("out_scale")?);
        let log_std = vec1("log_std")?;
        let (h0, obs_dim) = w0.dim();
        let (h1, h0b) = w1.dim();
        let (act_dim, h1b) = w2.dim();
        let shape = |msg: String| DapgError::Shape { path: p(), msg };
        if h0b != h0 || h1b != h1 {
            return Err(shape(format!(
                "w0 {:?}, w1 {:?}, w2 {:?} do not chain",
                w0.dim(),
                w1.dim(),
                w2.dim()
            )));
        }
        if h0 > MAX_HIDDEN || h1 > MAX_HIDDEN {
            return Err(shape(format!(
                "hidden layers of {h0} and {h1} units (at most {MAX_HIDDEN})"
            )));
        }
        for (name, v, n) in [
            ("b0", &b0, h0),
            ("b1", &b1, h1),
            ("b2", &b2, act_dim),
            ("in_shift", &in_shift, obs_dim),
            ("in_scale", &in_scale, obs_dim),
            ("out_shift", &out_shift, act_dim),
            ("out_scale", &out_scale, act_dim),
            ("log_std", &log_std, act_dim),
        ] {
            if v.len() != n {
                return Err(shape(format!(
                    "{name} has {} values, expected {n}",
                    v.len()
                )));
            }
        }
        if test_obs.ncols() != obs_dim
            || test_mean_action.ncols() != act_dim
            || test_obs.nrows() != test_mean_action.nrows()
        {
            return Err(shape(format!(
                "test_obs {:?} / test_mean_action {:?} do not match obs {obs_dim}, act {act_dim}",
                test_obs.dim(),
                test_mean_action.dim()
            )));
        }
        Ok(Self {
            obs_dim,
            act_dim,
            hidden: [h0, h1],
            w0: flat(w0),
            b0,
            w1: flat(w1),
            b1,
            w2: flat(w2),
            b2,
            in_shift,
            in_scale,
            out_shift,
            out_scale,
            log_std,
            test_obs: flat(test_obs),
            test_mean_action: flat(test_mean_action),
        })
    }

    /// Observation length.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action length.
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Log standard deviation of the exploration noise (state independent).
    pub fn log_std(&self) -> &[f32] {
        &self.log_std
    }

    /// The file's test vectors: observations (rows of `obs_dim`) and the mean actions the
    /// original code computed for them (rows of `act_dim`).
    pub fn test_vectors(&self) -> (&[f32], &[f32]) {
        (&self.test_obs, &self.test_mean_action)
    }

    /// The mean action for `obs` (see the module docs), written into `action`. Does not allocate.
    ///
    /// # Panics
    /// If `obs.len() != obs_dim()` or `action.len() != act_dim()`.
    pub fn mean_action(&self, obs: &[f32], action: &mut [f32]) {
        assert_eq!(obs.len(), self.obs_dim, "DAPG policy: observation length");
        assert_eq!(action.len(), self.act_dim, "DAPG policy: action length");
        let mut x = [0.0f32; MAX_HIDDEN];
        let mut h0 = [0.0f32; MAX_HIDDEN];
        let mut h1 = [0.0f32; MAX_HIDDEN];
        let [n0, n1] = self.hidden;
        // The input may be wider than MAX_HIDDEN; normalise it on the fly then.
        let norm = |i: usize| (obs[i] - self.in_shift[i]) / (self.in_scale[i] + 1e-8);
        let wide = self.obs_dim > MAX_HIDDEN;
        if !wide {
            for (i, xi) in x[..self.obs_dim].iter_mut().enumerate() {
                *xi = norm(i);
            }
        }
        for (j, h) in h0[..n0].iter_mut().enumerate() {
            let row = &self.w0[j * self.obs_dim..(j + 1) * self.obs_dim];
            let s: f32 = if wide {
                row.iter().enumerate().map(|(i, w)| w * norm(i)).sum()
            } else {
                row.iter().zip(&x[..self.obs_dim]).map(|(w, v)| w * v).sum()
            };
            *h = (s + self.b0[j]).tanh();
        }
        for (j, h) in h1[..n1].iter_mut().enumerate() {
            let row = &self.w1[j * n0..(j + 1) * n0];
            let s: f32 = row.iter().zip(&h0[..n0]).map(|(w, v)| w * v).sum();
            *h = (s + self.b1[j]).tanh();
        }
        for (j, a) in action.iter_mut().enumerate() {
            let row = &self.w2[j * n1..(j + 1) * n1];
            let s: f32 = row.iter().zip(&h1[..n1]).map(|(w, v)| w * v).sum();
            *a = (s + self.b2[j]) * self.out_scale[j] + self.out_shift[j];
        }
    }
}

/// File name of the Door human demonstrations in [`shared_adroit_dir`].
pub const DOOR_HUMAN_DEMOS: &str = "door_human_demos.npz";
/// File name of the Door expert policy in [`shared_adroit_dir`].
pub const DOOR_EXPERT_POLICY: &str = "door_expert_policy.npz";
/// File name of the Hammer expert policy in [`shared_adroit_dir`].
pub const HAMMER_EXPERT_POLICY: &str = "hammer_expert_policy.npz";

/// The DAPG human demonstrations of AdroitHandDoor (`door_human_demos.npz`; layout in
/// `shared/data/adroit/README.md`).
#[derive(Debug, Clone, PartialEq)]
pub struct DoorHumanDemos {
    /// Observation length (39).
    pub obs_dim: usize,
    /// Action length (28).
    pub act_dim: usize,
    /// Recorded observations, row-major; `obs[t]` is the observation before `actions[t]`.
    pub observations: Vec<f32>,
    /// Recorded actions, row-major, as recorded (some lie outside [−1, 1]; the env clips them).
    pub actions: Vec<f32>,
    /// Recorded v0 rewards.
    pub rewards: Vec<f32>,
    /// First row of each demonstration.
    pub episode_starts: Vec<usize>,
    /// Steps of each demonstration.
    pub episode_lengths: Vec<usize>,
    /// Initial qpos of each demonstration, consistent with its first observation (30 values).
    pub init_qpos: Vec<[f64; 30]>,
    /// Initial qvel of each demonstration (30 values).
    pub init_qvel: Vec<[f64; 30]>,
    /// `body_pos` of body `frame` (the door's randomised position) of each demonstration.
    pub init_door_body_pos: Vec<[f64; 3]>,
}

impl DoorHumanDemos {
    /// Reads the file and checks that its arrays fit together.
    pub fn load(path: &Path) -> Result<Self, DapgError> {
        let p = || path.display().to_string();
        let mut npz = open_npz(path)?;
        let obs: Array2<f32> = read(&mut npz, path, "observations")?;
        let act: Array2<f32> = read(&mut npz, path, "actions")?;
        let rew: Array1<f32> = read(&mut npz, path, "rewards")?;
        let starts: Array1<i64> = read(&mut npz, path, "episode_starts")?;
        let lengths: Array1<i64> = read(&mut npz, path, "episode_lengths")?;
        let qpos: Array2<f64> = read(&mut npz, path, "init_qpos_reconstructed")?;
        let qvel: Array2<f64> = read(&mut npz, path, "init_qvel")?;
        let body: Array2<f64> = read(&mut npz, path, "init_door_body_pos")?;
        let shape = |msg: String| DapgError::Shape { path: p(), msg };
        let (rows, obs_dim) = obs.dim();
        let n = starts.len();
        if act.nrows() != rows || rew.len() != rows {
            return Err(shape(format!(
                "observations {:?}, actions {:?}, rewards {:?} differ in rows",
                obs.dim(),
                act.dim(),
                rew.len()
            )));
        }
        if lengths.len() != n
            || qpos.dim() != (n, 30)
            || qvel.dim() != (n, 30)
            || body.dim() != (n, 3)
        {
            return Err(shape(format!(
                "{n} episode starts, {} lengths, init_qpos_reconstructed {:?}, init_qvel {:?}, \
                 init_door_body_pos {:?} (expected {n}, ({n}, 30), ({n}, 30), ({n}, 3))",
                lengths.len(),
                qpos.dim(),
                qvel.dim(),
                body.dim()
            )));
        }
        let mut next = 0usize;
        let (mut episode_starts, mut episode_lengths) = (vec![], vec![]);
        for (i, (&s, &l)) in starts.iter().zip(lengths.iter()).enumerate() {
            if s < 0 || l <= 0 || s as usize != next || s as usize + l as usize > rows {
                return Err(shape(format!(
                    "episode {i} (start {s}, length {l}) is not contiguous within {rows} rows"
                )));
            }
            episode_starts.push(s as usize);
            episode_lengths.push(l as usize);
            next = (s + l) as usize;
        }
        if next != rows {
            return Err(shape(format!("the episodes cover {next} of {rows} rows")));
        }
        Ok(Self {
            obs_dim,
            act_dim: act.ncols(),
            observations: flat(obs),
            actions: flat(act),
            rewards: rew.to_vec(),
            episode_starts,
            episode_lengths,
            init_qpos: qpos
                .rows()
                .into_iter()
                .map(|r| std::array::from_fn(|j| r[j]))
                .collect(),
            init_qvel: qvel
                .rows()
                .into_iter()
                .map(|r| std::array::from_fn(|j| r[j]))
                .collect(),
            init_door_body_pos: body
                .rows()
                .into_iter()
                .map(|r| std::array::from_fn(|j| r[j]))
                .collect(),
        })
    }

    /// Number of demonstrations.
    pub fn episodes(&self) -> usize {
        self.episode_starts.len()
    }

    /// The state `Env::set_state` of the Door env takes for demonstration `i`: qpos (30) ++
    /// qvel (30) ++ the `frame` body position (3).
    pub fn init_state(&self, i: usize) -> Vec<f64> {
        let mut s = Vec::with_capacity(63);
        s.extend_from_slice(&self.init_qpos[i]);
        s.extend_from_slice(&self.init_qvel[i]);
        s.extend_from_slice(&self.init_door_body_pos[i]);
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shared file `name`, or a panic saying where it was looked for.
    fn shared_file(name: &str) -> PathBuf {
        let dir = shared_adroit_dir();
        let path = dir.join(name);
        assert!(
            path.is_file(),
            "{} not found: the DAPG files are expected in shared/data/adroit/ beside the workspace \
             (or set {SHARED_DIR_ENV_VAR} to the shared/ folder)",
            path.display()
        );
        path
    }

    #[test]
    fn forward_matches_the_files_test_vectors() {
        for (name, obs_dim, act_dim) in [
            ("door_expert_policy.npz", 39, 28),
            ("hammer_expert_policy.npz", 46, 26),
        ] {
            let p = DapgPolicy::load(&shared_file(name)).unwrap();
            assert_eq!((p.obs_dim(), p.act_dim()), (obs_dim, act_dim), "{name}");
            assert_eq!(p.log_std().len(), act_dim);
            let (obs, want) = p.test_vectors();
            assert!(obs.len() / obs_dim >= 8, "{name}");
            let mut a = vec![0.0f32; act_dim];
            let mut worst = 0.0f32;
            for (o, w) in obs.chunks(obs_dim).zip(want.chunks(act_dim)) {
                p.mean_action(o, &mut a);
                for (x, y) in a.iter().zip(w) {
                    worst = worst.max((x - y).abs());
                }
            }
            eprintln!("{name}: max |mean action - test_mean_action| = {worst:e}");
            assert!(worst <= 1e-5, "{name}: {worst}");
        }
    }

    #[test]
    fn door_human_demos_load() {
        let d = DoorHumanDemos::load(&shared_file(DOOR_HUMAN_DEMOS)).unwrap();
        assert_eq!((d.obs_dim, d.act_dim, d.episodes()), (39, 28, 25));
        assert_eq!(d.episode_lengths[..3], [300, 300, 300]);
        assert_eq!(d.episode_lengths.iter().sum::<usize>(), 6729);
        assert_eq!(d.observations.len(), 6729 * 39);
        assert_eq!(d.init_state(0).len(), 63);
        // The reconstructed qpos agrees with the first observation (qpos[1:28] = obs[0:27]).
        for i in 0..d.episodes() {
            let o = &d.observations[d.episode_starts[i] * 39..];
            for (j, &x) in o[..27].iter().enumerate() {
                assert!(
                    (d.init_qpos[i][j + 1] - f64::from(x)).abs() < 1e-6,
                    "{i} {j}"
                );
            }
        }
        let err = DoorHumanDemos::load(Path::new("/nonexistent/door_human_demos.npz")).unwrap_err();
        assert!(err.to_string().contains("shared/data/adroit"), "{err}");
    }

    #[test]
    fn missing_file_is_a_clear_error() {
        let err = DapgPolicy::load(Path::new("/nonexistent/door_expert_policy.npz")).unwrap_err();
        assert!(matches!(err, DapgError::NotFound { .. }));
        assert!(err.to_string().contains("shared/data/adroit"), "{err}");
    }

    #[test]
    fn a_file_that_is_not_npz_is_corrupt() {
        let dir = std::env::temp_dir().join(format!("dail-dapg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("bad.npz");
        std::fs::write(&path, b"not a zip").unwrap();
        let err = DapgPolicy::load(&path).unwrap_err();
        assert!(matches!(err, DapgError::Corrupt { .. }), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
