//! Replays the dm_control references of `tests/data/dmc/` (written by `scripts/dmc_reference.py`;
//! layout in its docstring) and reports how far this implementation is from them.
//!
//! Per trajectory: the metadata must name dm-control 1.0.50, the observation keys this crate
//! flattens in (the same for dm_control and Gymnasium's `Dict` space), the suite's timestep,
//! substeps and step limit. Per step: the f32 observation must equal dm_control's (rounded to
//! f32) within [`OBS_TOL`], the reward within [`REWARD_TOL`], the flags exactly; every 10th step
//! and the last one the f64 state (qpos, qvel) must match within [`STATE_TOL`]. The actions go
//! through [`crate::env::replay`] (the code behind `dail env replay`), after a check that the
//! env stepped directly gives the same.

use std::fmt;
use std::fs::File;
use std::io::BufReader;
use std::path::PathBuf;

use ndarray::{Array1, Array2};
use ndarray_npy::NpzReader;

use super::{Dmc, Task};
use crate::env::replay::replay;
use crate::env::Env;

/// Largest accepted difference of an observation value (the aim: none beyond f32 rounding).
pub(crate) const OBS_TOL: f64 = 0.0;
/// Largest accepted difference of a reward.
pub(crate) const REWARD_TOL: f64 = 1e-9;
/// Largest accepted difference of a state value.
pub(crate) const STATE_TOL: f64 = 1e-9;

/// What a reference file covered and how far the implementation was from it.
#[derive(Debug, Default)]
pub(crate) struct Report {
    pub env_id: &'static str,
    pub trajectories: usize,
    pub steps: usize,
    /// Steps whose observation differs in any bit from the reference.
    pub obs_mismatches: usize,
    /// Steps whose reward differs in any bit from the reference.
    pub reward_mismatches: usize,
    pub max_obs_diff: f64,
    pub max_reward_diff: f64,
    pub max_state_diff: f64,
    /// Sum of the reference rewards over all trajectories.
    pub reward_sum: f64,
    /// Largest reference reward.
    pub max_reward: f64,
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: {} trajectories, {} steps; observations differing: {} (max |diff| {:e}); \
             rewards differing: {} (max |diff| {:e}); max |state diff| {:e}; reference return \
             {:.3} in all, max reward {}",
            self.env_id,
            self.trajectories,
            self.steps,
            self.obs_mismatches,
            self.max_obs_diff,
            self.reward_mismatches,
            self.max_reward_diff,
            self.max_state_diff,
            self.reward_sum,
            self.max_reward
        )
    }
}

/// The folder of the references.
pub(crate) fn data_dir() -> PathBuf {
    [env!("CARGO_MANIFEST_DIR"), "tests", "data", "dmc"]
        .iter()
        .collect()
}

fn read<T: ndarray_npy::ReadableElement, D: ndarray::Dimension>(
    npz: &mut NpzReader<BufReader<File>>,
    key: &str,
) -> ndarray::Array<T, D> {
    npz.by_name(key)
        .unwrap_or_else(|e| panic!("reference array '{key}': {e}"))
}

/// Replays every trajectory of `tests/data/dmc/<stem>.npz` and panics on any mismatch beyond
/// the tolerances (see the module docs).
pub(crate) fn check_reference<T: Task>(stem: &str) -> Report {
    let id = T::ID;
    let path = data_dir().join(format!("{stem}.npz"));
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(path.with_extension("json")).expect("reference metadata"),
    )
    .unwrap();
    assert_eq!(meta["env_id"], id);
    assert_eq!(meta["versions"]["dm-control"], "1.0.50");
    assert_eq!(meta["versions"]["mujoco"], "3.17.0");
    // The flattening order: dm_control's dict and Gymnasium's Dict space agree.
    assert_eq!(meta["obs_keys_dm_control"], meta["obs_keys_gymnasium"]);
    assert_eq!(meta["n_sub_steps"], super::N_SUB_STEPS);
    let mut env = Dmc::<T>::new().unwrap();
    assert_eq!(meta["timestep"], env.model().opt().timestep);
    assert_eq!(meta["step_limit"], env.step_limit);
    assert_eq!(meta["integrator"], env.model().opt().integrator);
    let spec = env.spec().clone();
    let shapes = meta["obs_shapes"].as_object().unwrap();
    let obs_len: u64 = shapes
        .values()
        .map(|s| {
            s.as_array()
                .unwrap()
                .iter()
                .map(|d| d.as_u64().unwrap())
                .product::<u64>()
        })
        .sum();
    assert_eq!(obs_len as usize, spec.obs_dim);

    let file = File::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut npz = NpzReader::new(BufReader::new(file)).unwrap();
    let starts: Array1<i64> = read(&mut npz, "starts");
    let lengths: Array1<i64> = read(&mut npz, "lengths");
    let init_state: Array2<f64> = read(&mut npz, "init_state");
    let init_obs: Array2<f32> = read(&mut npz, "init_obs");
    let actions: Array2<f32> = read(&mut npz, "actions");
    let obs_ref: Array2<f32> = read(&mut npz, "obs");
    let reward: Array1<f64> = read(&mut npz, "reward");
    let terminated: Array1<u8> = read(&mut npz, "terminated");
    let truncated: Array1<u8> = read(&mut npz, "truncated");
    let state_rows: Array1<i64> = read(&mut npz, "state_rows");
    let states: Array2<f64> = read(&mut npz, "states");

    let mut report = Report {
        env_id: id,
        trajectories: starts.len(),
        ..Default::default()
    };
    let mut state_k = 0;
    let mut obs = vec![0.0f32; spec.obs_dim];
    for t in 0..starts.len() {
        let name = meta["trajectories"][t]["name"].as_str().unwrap_or("?");
        let init = init_state.row(t).to_vec();
        env.set_state(&init, &mut obs).unwrap();
        assert_eq!(
            obs.as_slice(),
            init_obs.row(t).as_slice().unwrap(),
            "{name}: initial observation"
        );
        let (s0, n) = (starts[t] as usize, lengths[t] as usize);
        let acts: Vec<Vec<f32>> = (s0..s0 + n).map(|r| actions.row(r).to_vec()).collect();
        // The env stepped directly, with the states checked on the way.
        for (k, a) in acts.iter().enumerate() {
            let row = s0 + k;
            let r = env.step(a, &mut obs).unwrap();
            assert_eq!(r.reward, env.reward());
            assert_eq!(r.terminated, terminated[row] != 0, "{name} step {k}");
            assert_eq!(r.truncated, truncated[row] != 0, "{name} step {k}");
            if state_k < state_rows.len() && state_rows[state_k] as usize == row {
                for (a, b) in env.state().iter().zip(states.row(state_k)) {
                    let d = (a - b).abs();
                    assert!(
                        d <= STATE_TOL,
                        "{name} step {k}: state {:?} vs {states:?}",
                        env.state()
                    );
                    report.max_state_diff = report.max_state_diff.max(d);
                }
                state_k += 1;
            }
        }
        // The same through `replay`: one record per step, ending at the truncating step.
        let mut longer = acts.clone();
        longer.extend(std::iter::repeat_n(vec![0.0], 3));
        let records = replay(
            id,
            &crate::env::AdroitDomain::NOMINAL,
            &init,
            if truncated[s0 + n - 1] != 0 {
                &longer
            } else {
                &acts
            },
        )
        .unwrap();
        assert_eq!(records.len(), n, "{name}: replay length");
        for (k, rec) in records.iter().enumerate() {
            let row = s0 + k;
            let want = obs_ref.row(row);
            let mut differs = false;
            for (i, (&o, &w)) in rec.obs.iter().zip(want.iter()).enumerate() {
                let d = (o - f64::from(w)).abs();
                differs |= o != f64::from(w);
                assert!(
                    d <= OBS_TOL,
                    "{name} step {k}: obs[{i}] {o} vs dm_control {w} ({:?} vs {want:?})",
                    rec.obs
                );
                report.max_obs_diff = report.max_obs_diff.max(d);
            }
            report.obs_mismatches += usize::from(differs);
            let d = (rec.reward - reward[row]).abs();
            assert!(
                d <= REWARD_TOL,
                "{name} step {k}: reward {} vs dm_control {}",
                rec.reward,
                reward[row]
            );
            report.max_reward_diff = report.max_reward_diff.max(d);
            report.reward_mismatches += usize::from(rec.reward.to_bits() != reward[row].to_bits());
            assert_eq!(rec.terminated, terminated[row] != 0, "{name} step {k}");
            assert_eq!(rec.truncated, truncated[row] != 0, "{name} step {k}");
            report.reward_sum += reward[row];
            report.max_reward = report.max_reward.max(reward[row]);
        }
        report.steps += n;
    }
    assert_eq!(
        state_k,
        state_rows.len(),
        "every recorded state was compared"
    );
    report
}
