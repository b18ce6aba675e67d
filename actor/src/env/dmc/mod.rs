//! The dm_control suite's swing-up tasks, as Gymnasium registers them (through Shimmy):
//! `dm_control/pendulum-swingup-v0` ([`pendulum`]), `dm_control/cartpole-swingup-v0`
//! ([`cartpole`]) and `dm_control/acrobot-swingup-v0` ([`acrobot`]), reimplemented after
//! dm_control 1.0.50 on the same MuJoCo 3.17.0 C library (through `mujoco-rs`) and the same MJCF
//! files.
//!
//! What matches dm_control (the unit tests replay trajectories recorded with it,
//! `scripts/dmc_reference.py`, data in `actor/tests/data/dmc/`):
//! * the model: `pendulum.xml`, `cartpole.xml`, `acrobot.xml` and the `common/*.xml` they include,
//!   from the dm-control wheel, unchanged (timestep 0.02 s for Pendulum, 0.01 s with RK4 for the
//!   others);
//! * a step, as `control.Environment.step` with the suite's defaults (one physics step per
//!   control step, `legacy_step`): the action goes into `ctrl`, then for the Euler integrator
//!   (Pendulum) `mj_step2` (finishing the step whose `mj_step1` part is already done) and for RK4
//!   `mj_step`, then `mj_step1`, so that positions and velocities are in sync for the
//!   observation. dm_control writes the action into `ctrl` as it is and MuJoCo clamps it to the
//!   actuator's `ctrlrange` [−1, 1] where it computes the force; we clip it to [−1, 1] first
//!   (in f32), which gives the same forces and the same rewards (Cartpole's control term is 0 at
//!   and beyond |1| either way) and keeps MuJoCo from zeroing a control beyond 1e10, which
//!   dm_control would raise a `PhysicsError` for;
//! * the observation: the task's observation dict flattened in its order, as Gymnasium's
//!   `FlattenObservation` does on Shimmy's `Dict` space (whose keys are sorted; for these tasks
//!   that is also the suite's order), computed in f64 and rounded to f32 like the rest of this
//!   crate;
//! * the reward, in f64: [`tolerance`] (`dm_control.utils.rewards.tolerance` with its sigmoids),
//!   in each task's order of operations;
//! * the time limit: `truncated` when the step count reaches `time_limit / (timestep × substeps)`
//!   (20 s / 0.02 s and 10 s / 0.01 s: 1000 steps); never `terminated`;
//! * reset: `mj_resetData`, the task's `initialize_episode` draw (from the caller's `StdRng`,
//!   not numpy's `RandomState`), then `mj_forward` with actuation disabled (dm_control's
//!   `after_reset`).
//!
//! **State.** [`Env::set_state`] takes qpos ++ qvel and does what a suite task's
//! `initialize_episode` does inside `physics.reset_context()`: `mj_resetData`, qpos, qvel,
//! `mj_forward` with actuation disabled (time, controls and the solver's warm start restart from
//! zero). [`Env::snapshot`] is MuJoCo's full integration state (`mjSTATE_INTEGRATION`) plus the
//! step counter and the reset flag, so [`Env::restore`] continues bit for bit.
//!
//! **Files.** The MJCF files are read from [`assets_dir`]: `$DAIL_DMC_ASSETS`, or
//! `third_party/dm_control/suite` of this workspace, where `scripts/setup_mujoco.sh` (through
//! `scripts/setup_dm_control.sh`) puts them. Each file is compiled once per process
//! (`env/mujoco.rs`).
//!
//! `step` and `reset` do not allocate.

pub mod acrobot;
pub mod cartpole;
pub mod pendulum;
pub mod tolerance;

use std::path::PathBuf;

use mujoco_rs::mujoco_c::{mj_forward, mj_resetData, mj_step, mj_step1, mj_step2};
use mujoco_rs::prelude::{MjData, MjModel, MjtDisableBit, MjtIntegrator, MjtObjBase, MjtState};
use rand::rngs::StdRng;

use super::{assert_obs_len, check_obs, check_state, Env, EnvError, EnvSpec, StepResult};

/// Environment variable naming the folder with the suite's MJCF files (overrides the default,
/// `third_party/dm_control/suite` of this workspace).
pub const ASSETS_ENV_VAR: &str = "DAIL_DMC_ASSETS";

/// Episode length of the three tasks: the suite's time limit over its control timestep.
pub const MAX_EPISODE_STEPS: usize = 1000;
/// Physics steps per control step (`control.Environment`'s default `n_sub_steps`, which the
/// suite keeps for these tasks; [`Env::step`] does one).
pub const N_SUB_STEPS: usize = 1;

/// The folder the suite's MJCF files are read from: `$DAIL_DMC_ASSETS` when set, else
/// `third_party/dm_control/suite` of this workspace (filled by `scripts/setup_mujoco.sh`).
pub fn assets_dir() -> PathBuf {
    super::mujoco::assets_dir(ASSETS_ENV_VAR, "dm_control/suite")
}

mod sealed {
    /// Keeps [`super::Task`] implemented by this crate only.
    pub trait Sealed {}
    impl Sealed for super::pendulum::SwingUpTask {}
    impl Sealed for super::cartpole::SwingUpTask {}
    impl Sealed for super::acrobot::SwingUpTask {}
}

/// What differs between the tasks: the model file, the time limit, the reset draw, the
/// observation and the reward. Implemented by the three task types of this module only.
pub trait Task: sealed::Sealed + Send + Sized + 'static {
    /// Gymnasium ID.
    const ID: &'static str;
    /// MJCF file in [`assets_dir`].
    const XML: &'static str;
    /// The suite's `_DEFAULT_TIME_LIMIT` in seconds.
    const TIME_LIMIT: f64;

    /// The static spec.
    fn spec() -> EnvSpec;
    /// Looks up the ids this task reads.
    fn new(model: &MjModel) -> Result<Self, EnvError>;
    /// The task's `initialize_episode` draw, written into the qpos and qvel of freshly reset
    /// data (`mj_resetData`: the model's `qpos0`, zero velocities).
    fn initialize_episode(&self, rng: &mut StdRng, data: &mut MjData<Box<MjModel>>);
    /// Writes the flattened observation of the current simulation state (f64 rounded to f32).
    fn write_obs(&self, data: &MjData<Box<MjModel>>, obs: &mut [f32]);
    /// The reward of the current simulation state (and controls).
    fn reward(&self, data: &MjData<Box<MjModel>>) -> f64;
}

/// Id of the object `name` of kind `kind` in `model`, or an error naming it.
fn id_of(
    model: &MjModel,
    kind: MjtObjBase,
    name: &str,
    env: &'static str,
) -> Result<usize, EnvError> {
    model
        .name_to_id(kind, name)
        .ok_or_else(|| EnvError::ModelLoad {
            env,
            msg: format!("the model has no {kind:?} named '{name}'"),
        })
}

/// `mjSTATE_INTEGRATION`: everything that `mj_step` reads and a restore must bring back.
const INTEGRATION: u32 = MjtState::mjSTATE_INTEGRATION as u32;

/// One dm_control suite task instance (see the module docs). The three tasks are
/// [`pendulum::SwingUp`], [`cartpole::SwingUp`] and [`acrobot::SwingUp`].
pub struct Dmc<T: Task> {
    spec: EnvSpec,
    task: T,
    data: MjData<Box<MjModel>>,
    /// The model integrates with RK4 (else Euler, whose step dm_control splits).
    rk4: bool,
    /// dm_control's `_step_limit`: `time_limit / (timestep * n_sub_steps)`, a float.
    step_limit: f64,
    /// `mjSTATE_INTEGRATION` size.
    integration_size: usize,
    elapsed: usize,
    needs_reset: bool,
}

impl<T: Task> std::fmt::Debug for Dmc<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Dmc")
            .field("id", &T::ID)
            .field("elapsed", &self.elapsed)
            .field("needs_reset", &self.needs_reset)
            .finish_non_exhaustive()
    }
}

impl<T: Task> Dmc<T> {
    /// Builds the task, loading its model from [`assets_dir`] (compiled once per process).
    /// Errors when the files are missing or the model does not load or lacks a named object.
    pub fn new() -> Result<Self, EnvError> {
        let model = Box::new(super::mujoco::model(
            &assets_dir(),
            T::XML,
            T::ID,
            ASSETS_ENV_VAR,
        )?);
        let task = T::new(&model)?;
        let opt = model.opt();
        let rk4 = opt.integrator == MjtIntegrator::mjINT_RK4 as i32;
        let step_limit = T::TIME_LIMIT / (opt.timestep * N_SUB_STEPS as f64);
        let integration_size = model.state_size(INTEGRATION);
        let spec = T::spec();
        let ffi = model.ffi();
        if spec.action_space.dim() != ffi.nu as usize
            || spec.state_dim != (ffi.nq + ffi.nv) as usize
            || step_limit.ceil() != spec.max_episode_steps as f64
        {
            return Err(EnvError::ModelLoad {
                env: T::ID,
                msg: format!(
                    "the model does not fit the task: nu {}, nq + nv {}, step limit {step_limit}",
                    ffi.nu,
                    ffi.nq + ffi.nv
                ),
            });
        }
        let data = MjData::try_new(model).map_err(|e| EnvError::ModelLoad {
            env: T::ID,
            msg: format!("mj_makeData: {e}"),
        })?;
        Ok(Self {
            spec,
            task,
            data,
            rk4,
            step_limit,
            integration_size,
            elapsed: 0,
            needs_reset: true,
        })
    }

    /// The MuJoCo model.
    pub fn model(&self) -> &MjModel {
        self.data.model()
    }

    /// The MuJoCo data of the current state.
    pub fn data(&self) -> &MjData<Box<MjModel>> {
        &self.data
    }

    /// dm_control's `physics.forward()` inside `model.disable('actuation')`: `mj_forward` with
    /// the actuation flag set for the call (what `reset_context` runs after the state is set).
    fn forward_without_actuation(&mut self) {
        let bit = MjtDisableBit::mjDSBL_ACTUATION as i32;
        // SAFETY: only the value of one option flag changes, and it is restored below.
        let opt = unsafe { self.data.model_mut() }.opt_mut();
        let before = opt.disableflags;
        opt.disableflags = before | bit;
        // SAFETY: model and data belong together (the data was made for this model, whose sizes
        // never change).
        unsafe { mj_forward(self.data.model().ffi(), self.data.ffi_mut()) };
        // SAFETY: as above.
        unsafe { self.data.model_mut() }.opt_mut().disableflags = before;
    }

    /// `mj_resetData`, then the state (the task's draw or the given qpos ++ qvel), then
    /// `mj_forward` without actuation; writes the observation.
    fn restart(&mut self, rng: Option<&mut StdRng>, qpos_qvel: Option<&[f64]>, obs: &mut [f32]) {
        // SAFETY: model and data belong together.
        unsafe { mj_resetData(self.data.model().ffi(), self.data.ffi_mut()) };
        if let Some(rng) = rng {
            self.task.initialize_episode(rng, &mut self.data);
        }
        if let Some(s) = qpos_qvel {
            let nq = self.data.qpos().len();
            self.data.qpos_mut().copy_from_slice(&s[..nq]);
            self.data.qvel_mut().copy_from_slice(&s[nq..]);
        }
        self.forward_without_actuation();
        self.elapsed = 0;
        self.needs_reset = false;
        self.task.write_obs(&self.data, obs);
    }

    /// The reward of the current state (what the last step returned, when called right after it).
    pub fn reward(&self) -> f64 {
        self.task.reward(&self.data)
    }
}

impl<T: Task> Env for Dmc<T> {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut StdRng, obs: &mut [f32]) {
        assert_obs_len(&self.spec, obs);
        self.restart(Some(rng), None, obs);
    }

    fn set_state(&mut self, state: &[f64], obs: &mut [f32]) -> Result<(), EnvError> {
        check_state(&self.spec, state, obs)?;
        self.restart(None, Some(state), obs);
        Ok(())
    }

    fn state(&self) -> Vec<f64> {
        let mut s = Vec::with_capacity(self.spec.state_dim);
        s.extend_from_slice(self.data.qpos());
        s.extend_from_slice(self.data.qvel());
        s
    }

    fn snapshot(&self) -> Vec<f64> {
        let mut s = vec![0.0; self.integration_size];
        self.data.read_state_into(INTEGRATION, &mut s);
        s.push(self.elapsed as f64);
        s.push(f64::from(u8::from(self.needs_reset)));
        s
    }

    fn restore(&mut self, snap: &[f64]) -> Result<(), EnvError> {
        let n = self.integration_size;
        if snap.len() != n + 2 || !snap.iter().all(|x| x.is_finite()) {
            return Err(EnvError::BadState {
                env: T::ID,
                msg: format!(
                    "snapshot of {} values (expected {} finite values)",
                    snap.len(),
                    n + 2
                ),
            });
        }
        self.data
            .set_state(&snap[..n], INTEGRATION)
            .map_err(|e| EnvError::BadState {
                env: T::ID,
                msg: format!("mj_setState: {e}"),
            })?;
        // Recompute what `mj_step1` derives from the restored positions and velocities (the
        // Euler step's `mj_step2` reads it); mj_forward changes no state.
        // SAFETY: model and data belong together.
        unsafe { mj_forward(self.data.model().ffi(), self.data.ffi_mut()) };
        self.elapsed = snap[n] as usize;
        self.needs_reset = snap[n + 1] != 0.0;
        Ok(())
    }

    #[inline]
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepResult, EnvError> {
        if self.needs_reset {
            return Err(EnvError::ResetNeeded { env: T::ID });
        }
        let nu = self.spec.action_space.dim();
        if action.len() != nu {
            return Err(EnvError::InvalidAction {
                env: T::ID,
                reason: format!("expected {nu} values, got {}", action.len()),
            });
        }
        if let Some(j) = action.iter().position(|a| a.is_nan()) {
            return Err(EnvError::InvalidAction {
                env: T::ID,
                reason: format!("value {j} is NaN"),
            });
        }
        check_obs(&self.spec, obs)?;
        for (c, &a) in self.data.ctrl_mut().iter_mut().zip(action) {
            *c = f64::from(a.clamp(-1.0, 1.0));
        }
        // SAFETY: model and data belong together; the step functions only write into the data.
        unsafe {
            let m = self.data.model().ffi() as *const _;
            let d = self.data.ffi_mut();
            // `_step_with_up_to_date_position_velocity(nstep=1)`.
            if self.rk4 {
                mj_step(m, d);
            } else {
                // The previous mj_step1 (or the reset's mj_forward) did the first half.
                mj_step2(m, d);
            }
            mj_step1(m, d);
        }
        self.elapsed += 1;
        self.task.write_obs(&self.data, obs);
        Ok(StepResult {
            reward: self.task.reward(&self.data),
            terminated: false,
            truncated: self.elapsed as f64 >= self.step_limit,
        })
    }
}

/// Parity with dm_control: replays the references of `tests/data/dmc/`.
#[cfg(test)]
pub(crate) mod reference;

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn envs() -> Vec<Box<dyn Env>> {
        vec![
            Box::new(pendulum::SwingUp::new().unwrap()),
            Box::new(cartpole::SwingUp::new().unwrap()),
            Box::new(acrobot::SwingUp::new().unwrap()),
        ]
    }

    #[test]
    fn time_limit_is_the_suites_in_steps() {
        let p = pendulum::SwingUp::new().unwrap();
        assert_eq!(p.model().opt().timestep, 0.02);
        assert!(!p.rk4);
        let c = cartpole::SwingUp::new().unwrap();
        assert_eq!(c.model().opt().timestep, 0.01);
        assert!(c.rk4);
        let a = acrobot::SwingUp::new().unwrap();
        assert!(a.rk4);
        for limit in [p.step_limit, c.step_limit, a.step_limit] {
            assert_eq!(limit, MAX_EPISODE_STEPS as f64);
        }
    }

    #[test]
    fn episodes_truncate_after_1000_steps_and_never_terminate() {
        let mut rng = StdRng::seed_from_u64(3);
        for mut env in envs() {
            let mut obs = vec![0.0f32; env.spec().obs_dim];
            env.reset(&mut rng, &mut obs);
            for k in 1..=MAX_EPISODE_STEPS + 2 {
                let r = env.step(&[0.3], &mut obs).unwrap();
                assert!(!r.terminated);
                assert_eq!(
                    r.truncated,
                    k >= MAX_EPISODE_STEPS,
                    "{} step {k}",
                    env.spec().id
                );
                assert!((0.0..=1.0).contains(&r.reward), "{}", r.reward);
            }
        }
    }

    #[test]
    fn actions_are_checked_and_clipped() {
        let mut rng = StdRng::seed_from_u64(4);
        for mut env in envs() {
            let id = env.spec().id;
            let mut obs = vec![0.0f32; env.spec().obs_dim];
            for bad in [&[][..], &[0.0, 0.0][..], &[f32::NAN][..]] {
                env.reset(&mut rng, &mut obs);
                let err = env.step(bad, &mut obs).unwrap_err();
                assert!(matches!(err, EnvError::InvalidAction { .. }), "{id}: {err}");
            }
            // Beyond the range (even beyond MuJoCo's 1e10 limit): the same as the bound.
            let mut clipped = vec![0.0f32; obs.len()];
            for (a, at_bound) in [(7.5f32, 1.0f32), (-1e30, -1.0), (f32::INFINITY, 1.0)] {
                env.set_state(&vec![0.1; env.spec().state_dim], &mut obs)
                    .unwrap();
                let r = env.step(&[a], &mut obs).unwrap();
                env.set_state(&vec![0.1; env.spec().state_dim], &mut clipped)
                    .unwrap();
                let r_bound = env.step(&[at_bound], &mut clipped).unwrap();
                assert_eq!(obs, clipped, "{id}: action {a}");
                assert_eq!(r, r_bound, "{id}: action {a}");
            }
        }
    }

    #[test]
    fn snapshot_restore_continues_bit_for_bit() {
        let mut rng = StdRng::seed_from_u64(5);
        for mut env in envs() {
            let id = env.spec().id;
            let mut obs = vec![0.0f32; env.spec().obs_dim];
            env.reset(&mut rng, &mut obs);
            for k in 0..37 {
                env.step(&[((k as f32) * 0.37).sin()], &mut obs).unwrap();
            }
            let snap = env.snapshot();
            let mut a = Vec::new();
            for k in 0..50 {
                let r = env.step(&[((k as f32) * 0.11).cos()], &mut obs).unwrap();
                a.push((obs.clone(), r));
            }
            // Into a fresh env of the same kind, and into this one after other steps.
            let mut fresh = crate::env::make_env(id).unwrap();
            fresh.restore(&snap).unwrap();
            env.restore(&snap).unwrap();
            for (k, want) in a.iter().enumerate() {
                let u = ((k as f32) * 0.11).cos();
                let r = env.step(&[u], &mut obs).unwrap();
                assert_eq!((&obs, &r), (&want.0, &want.1), "{id} step {k}");
                let r = fresh.step(&[u], &mut obs).unwrap();
                assert_eq!((&obs, &r), (&want.0, &want.1), "{id} fresh, step {k}");
            }
            assert!(env.restore(&snap[1..]).is_err());
        }
    }

    #[test]
    fn reset_and_set_state_agree() {
        // A reset is a set_state of the drawn state: same observation, same continuation.
        let mut rng = StdRng::seed_from_u64(6);
        for mut env in envs() {
            let id = env.spec().id;
            let mut obs = vec![0.0f32; env.spec().obs_dim];
            let mut obs2 = obs.clone();
            env.reset(&mut rng, &mut obs);
            let state = env.state();
            let mut other = crate::env::make_env(id).unwrap();
            other.set_state(&state, &mut obs2).unwrap();
            assert_eq!(obs, obs2, "{id}");
            for k in 0..20 {
                let u = [((k as f32) * 0.3).sin()];
                assert_eq!(
                    env.step(&u, &mut obs).unwrap(),
                    other.step(&u, &mut obs2).unwrap()
                );
                assert_eq!(obs, obs2, "{id} step {k}");
            }
        }
    }

    #[test]
    fn missing_model_files_name_the_setup_script() {
        let err = super::super::mujoco::model(
            &PathBuf::from("/nonexistent"),
            "acrobot.xml",
            acrobot::ID,
            ASSETS_ENV_VAR,
        )
        .unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("run scripts/setup_mujoco.sh"), "{msg}");
        assert!(msg.contains(ASSETS_ENV_VAR), "{msg}");
    }
}
