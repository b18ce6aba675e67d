//! Replays the gymnasium-robotics references of `tests/data/adroit/` (written by
//! `scripts/adroit_reference.py`; layout in its docstring) and reports how far this
//! implementation is from them.
//!
//! Per step: the f32 observation must equal gymnasium-robotics' (rounded to f32), the success and
//! truncation flags must be equal, the reward must equal the v0 reward recomputed in Python, and
//! gymnasium-robotics' own (v1) reward must differ from ours by exactly the flipped distance term
//! (+0.2‖palm − handle/hammer‖), both within [`REWARD_TOL`]; every 10th step the f64 state
//! (qpos, qvel, body position) must match within [`STATE_TOL`].

use std::fmt;
use std::fs::File;
use std::io::BufReader;
use std::path::PathBuf;

use ndarray::{Array1, Array2};
use ndarray_npy::NpzReader;

use super::{Adroit, AdroitDomain, Task};
use crate::env::Env;

/// Largest accepted difference of a reward (v0, and v1 minus the sign term).
pub(crate) const REWARD_TOL: f64 = 1e-9;
/// Largest accepted difference of a state value.
pub(crate) const STATE_TOL: f64 = 1e-9;

/// What a reference file covered and how far the implementation was from it.
#[derive(Debug, Default)]
pub(crate) struct Report {
    pub env_id: &'static str,
    pub trajectories: usize,
    pub steps: usize,
    pub success_steps: usize,
    /// Observations that differ in any bit from the reference.
    pub obs_mismatches: usize,
    pub max_obs_diff: f64,
    pub max_state_diff: f64,
    pub max_reward_v0_diff: f64,
    pub max_reward_v1_diff: f64,
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: {} trajectories, {} steps ({} successful); observations differing: {} (max |diff| {:e}); \
             max |state diff| {:e}; max |reward v0 diff| {:e}; max |reward v1 - (v0 + 0.2 dist)| {:e}",
            self.env_id,
            self.trajectories,
            self.steps,
            self.success_steps,
            self.obs_mismatches,
            self.max_obs_diff,
            self.max_state_diff,
            self.max_reward_v0_diff,
            self.max_reward_v1_diff
        )
    }
}

fn read<T: ndarray_npy::ReadableElement, D: ndarray::Dimension>(
    npz: &mut NpzReader<BufReader<File>>,
    key: &str,
) -> ndarray::Array<T, D> {
    npz.by_name(key)
        .unwrap_or_else(|e| panic!("reference array '{key}': {e}"))
}

/// Replays every trajectory of `tests/data/adroit/<stem>.npz` and panics on any mismatch beyond
/// the tolerances (see the module docs).
/// `domain_of` maps the file's domain code (0 nominal, 1 learner domain) to the domain.
pub(crate) fn check_reference<T: Task>(stem: &str, domain_of: fn(i64) -> AdroitDomain) -> Report {
    let id = T::ID;
    let path: PathBuf = [env!("CARGO_MANIFEST_DIR"), "tests", "data", "adroit"]
        .iter()
        .collect::<PathBuf>()
        .join(format!("{stem}.npz"));
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(path.with_extension("json")).expect("reference metadata"),
    )
    .unwrap();
    assert_eq!(meta["env_id"], id);
    let file = File::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut npz = NpzReader::new(BufReader::new(file)).unwrap();
    let starts: Array1<i64> = read(&mut npz, "starts");
    let lengths: Array1<i64> = read(&mut npz, "lengths");
    let domain: Array1<i64> = read(&mut npz, "domain");
    let init_state: Array2<f64> = read(&mut npz, "init_state");
    let init_obs: Array2<f32> = read(&mut npz, "init_obs");
    let actions: Array2<f32> = read(&mut npz, "actions");
    let obs_ref: Array2<f32> = read(&mut npz, "obs");
    let reward_v1: Array1<f64> = read(&mut npz, "reward_v1");
    let reward_v0: Array1<f64> = read(&mut npz, "reward_v0");
    let success: Array1<u8> = read(&mut npz, "success");
    let truncated: Array1<u8> = read(&mut npz, "truncated");
    let state_rows: Array1<i64> = read(&mut npz, "state_rows");
    let states: Array2<f64> = read(&mut npz, "states");

    let mut report = Report {
        env_id: id,
        ..Default::default()
    };
    let mut state_k = 0;
    for t in 0..starts.len() {
        let name = meta["trajectories"][t]["name"]
            .as_str()
            .unwrap_or("?")
            .to_string();
        let mut env = Adroit::<T>::new(&domain_of(domain[t])).unwrap();
        let spec = env.spec().clone();
        let mut obs = vec![0.0f32; spec.obs_dim];
        env.set_state(init_state.row(t).as_slice().unwrap(), &mut obs)
            .unwrap();
        assert_eq!(
            obs.as_slice(),
            init_obs.row(t).as_slice().unwrap(),
            "{name}: initial observation"
        );
        let (s0, n) = (starts[t] as usize, lengths[t] as usize);
        for k in 0..n {
            let row = s0 + k;
            let r = env
                .step(actions.row(row).as_slice().unwrap(), &mut obs)
                .unwrap();
            let want = obs_ref.row(row);
            if obs.as_slice() != want.as_slice().unwrap() {
                report.obs_mismatches += 1;
            }
            for (a, b) in obs.iter().zip(want.iter()) {
                report.max_obs_diff = report.max_obs_diff.max(f64::from((a - b).abs()));
            }
            let dv0 = (r.reward - reward_v0[row]).abs();
            let dv1 =
                (r.reward + 0.2 * env.task.flipped_distance(&env.data) - reward_v1[row]).abs();
            report.max_reward_v0_diff = report.max_reward_v0_diff.max(dv0);
            report.max_reward_v1_diff = report.max_reward_v1_diff.max(dv1);
            assert!(
                dv0 <= REWARD_TOL && dv1 <= REWARD_TOL,
                "{name} step {k}: reward {} vs v0 {} / v1 {}",
                r.reward,
                reward_v0[row],
                reward_v1[row]
            );
            assert_eq!(
                env.info_success(),
                Some(success[row] != 0),
                "{name} step {k}: success"
            );
            assert!(!r.terminated);
            assert_eq!(
                r.truncated,
                truncated[row] != 0,
                "{name} step {k}: truncated"
            );
            report.success_steps += usize::from(success[row] != 0);
            if state_k < state_rows.len() && state_rows[state_k] as usize == row {
                let s = env.state();
                for (a, b) in s.iter().zip(states.row(state_k).iter()) {
                    report.max_state_diff = report.max_state_diff.max((a - b).abs());
                }
                state_k += 1;
            }
        }
        report.trajectories += 1;
        report.steps += n;
    }
    assert_eq!(
        state_k,
        state_rows.len(),
        "every recorded state was compared"
    );
    assert_eq!(report.obs_mismatches, 0, "{report}");
    assert!(report.max_state_diff <= STATE_TOL, "{report}");
    report
}
