//! MuJoCo Adroit hand tasks: `AdroitHandDoor-v1` ([`door`]) and `AdroitHandHammer-v1`
//! ([`hammer`]), reimplemented after gymnasium-robotics 1.4.2 on the same MuJoCo 3.17.0 C library
//! (through `mujoco-rs`) and the same MJCF files.
//!
//! What matches gymnasium-robotics exactly (the unit tests replay trajectories recorded with it,
//! `scripts/adroit_reference.py`, data in `actor/tests/data/adroit/`):
//! * the model: `adroit_door.xml` / `adroit_hammer.xml` from the gymnasium-robotics wheel, timestep
//!   0.002 s, with the actuator overrides its constructors apply after loading (gain 10 / bias −10
//!   for `A_WRJ1..A_WRJ0`, gain 1 / bias −1 for `A_FFJ3..A_THJ0`, on the first three parameters);
//! * a step: the action is clipped to `[-1, 1]` (in f32, as numpy does on the float32 array), then
//!   `ctrl = act_mid + f64(a) * act_rng` with the mid-point and half-width of `actuator_ctrlrange`,
//!   then 5 × `mj_step` (frame skip 5, one env step = 0.01 s) and one `mj_rnePostConstraint`;
//! * the observation (Door 39, Hammer 46 values, computed in f64 and rounded to f32 like the rest
//!   of this crate), the 200-step time limit (`truncated`; never `terminated`), the per-step
//!   success flag ([`Env::info_success`]: Door hinge ≥ 1.35 rad, Hammer nail-to-goal < 0.01 m);
//! * reset: `mj_resetData`, then the randomised body position (Door: `frame` body x ∈ [−0.3, −0.2),
//!   y ∈ [0.25, 0.35), z ∈ [0.252, 0.35); Hammer: `nail_board` z ∈ [0.1, 0.25)), drawn from the
//!   caller's `StdRng` (not numpy's stream), then `mj_forward`.
//!
//! **Reward.** The dense reward is the original D4RL / mj_envs `door-v0` / `hammer-v0` reward, with
//! the palm-to-handle (Door) or palm-to-hammer (Hammer) distance term −0.1·‖·‖. gymnasium-robotics
//! since 1.2.1 has `+0.1·‖·‖` there (a sign flip it warns about; the DAPG experts and demos were
//! made with v0), so our reward equals gymnasium-robotics' minus 0.2·‖palm − handle/hammer‖. The
//! parity tests check both that and the v0 reward recomputed in Python.
//!
//! **State.** [`Env::set_state`] takes qpos ++ qvel ++ the position of the body that reset moves
//! (Door: `body_pos` of `frame`, 30 + 30 + 3 values; Hammer: `body_pos` of `nail_board`, 33 + 33 +
//! 3). It does what gymnasium-robotics' `reset(options={"initial_state_dict": …})` does:
//! `mj_resetData`, the body position, qpos, qvel, `mj_forward` (so time, controls and the solver
//! warm start restart from zero; that differs from calling `set_env_state` in the middle of an
//! episode, which keeps them). [`Env::snapshot`] is MuJoCo's full integration state
//! (`mjSTATE_INTEGRATION`: time, qpos, qvel, controls, warm start, …) plus the body position, the
//! step counter and the reset flag, so [`Env::restore`] continues bit for bit — into an env made
//! with the same [`AdroitDomain`].
//!
//! **Domains.** [`AdroitDomain`] holds the domain shifts (the learner domains of DAIL-GAN), given to
//! [`super::make_env_with`]: Door `geom_friction` of the door panel geom, Hammer `body_mass` of the
//! hammer body `Object` followed by `mj_setConst` (so the model equals one compiled from the
//! edited XML). The default is the nominal domain, which [`super::make_env`] builds.
//!
//! **Messages.** MuJoCo's warnings (an unstable simulation that it resets, say) go to the `log`
//! crate, target `mujoco` (the `dail` binary's tracing subscriber shows them), instead of
//! MuJoCo's own console and `MUJOCO_LOG.TXT` output.
//!
//! **Files.** The MJCF files and their meshes and textures are read from
//! [`assets_dir`]: `$DAIL_ADROIT_ASSETS`, or `third_party/mujoco/adroit_hand` of this workspace,
//! where `scripts/setup_mujoco.sh` puts them. Each file is compiled once per process; later envs
//! copy the compiled model (`mj_copyModel`).
//!
//! `step` and `reset` do not allocate.

pub mod door;
pub mod hammer;
pub mod render;

use std::path::PathBuf;

use mujoco_rs::mujoco_c::{mj_forward, mj_resetData, mj_rnePostConstraint, mj_step};
use mujoco_rs::prelude::{MjData, MjModel, MjtObjBase, MjtState};
use rand::rngs::StdRng;

use super::{assert_obs_len, check_obs, check_state, Env, EnvError, EnvSpec, StepResult};

/// Environment variable naming the folder with the Adroit MJCF files (overrides the default,
/// `third_party/mujoco/adroit_hand` of this workspace).
pub const ASSETS_ENV_VAR: &str = "DAIL_ADROIT_ASSETS";

/// Episode length of both tasks (gymnasium-robotics' `max_episode_steps`).
pub const MAX_EPISODE_STEPS: usize = 200;
/// MuJoCo steps per env step.
pub const FRAME_SKIP: usize = 5;

/// Domain shifts of the Adroit tasks: the physical parameters that a DAIL-GAN learner domain
/// changes. `Default` (all `None`) is the nominal domain of gymnasium-robotics.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AdroitDomain {
    /// Door only: the friction coefficients (slide, spin, roll all set to this value) of the door
    /// panel geom, the only geom with friction [1, 1, 1] in `adroit_door.xml` (geom 54, the box of
    /// body `door`). The Door learner domain uses 4.0.
    pub door_panel_friction: Option<f64>,
    /// Hammer only: the mass (kg) of the hammer body `Object` (0.253442 in `adroit_hammer.xml`;
    /// inertia unchanged), followed by `mj_setConst`. The Hammer learner domain uses 1.0.
    pub hammer_object_mass: Option<f64>,
}

impl AdroitDomain {
    /// The nominal domain (no shift).
    pub const NOMINAL: AdroitDomain = AdroitDomain {
        door_panel_friction: None,
        hammer_object_mass: None,
    };

    /// Whether no parameter is shifted.
    pub fn is_nominal(&self) -> bool {
        *self == Self::NOMINAL
    }
}

/// In words: `nominal domain`, `door panel friction 4`, `hammer mass 1 kg`.
impl std::fmt::Display for AdroitDomain {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut parts = vec![];
        if let Some(v) = self.door_panel_friction {
            parts.push(format!("door panel friction {v}"));
        }
        if let Some(v) = self.hammer_object_mass {
            parts.push(format!("hammer mass {v} kg"));
        }
        if parts.is_empty() {
            write!(f, "nominal domain")
        } else {
            write!(f, "{}", parts.join(", "))
        }
    }
}

/// A run config's domain section (`[expert_domain]`, `[learner_domain]`), which mirrors this
/// type field for field (`dail-common` cannot name it).
impl From<&dail_common::config::DomainConfig> for AdroitDomain {
    fn from(d: &dail_common::config::DomainConfig) -> Self {
        let dail_common::config::DomainConfig {
            door_panel_friction,
            hammer_object_mass,
        } = *d;
        Self {
            door_panel_friction,
            hammer_object_mass,
        }
    }
}

/// The folder the Adroit MJCF files are read from: `$DAIL_ADROIT_ASSETS` when set, else
/// `third_party/mujoco/adroit_hand` of this workspace (filled by `scripts/setup_mujoco.sh`).
pub fn assets_dir() -> PathBuf {
    super::mujoco::assets_dir(ASSETS_ENV_VAR, "mujoco/adroit_hand")
}

mod sealed {
    /// Keeps [`super::Task`] implemented by this crate only.
    pub trait Sealed {}
    impl Sealed for super::door::DoorTask {}
    impl Sealed for super::hammer::HammerTask {}
}

/// What differs between Door and Hammer: the model file, the randomised body, the observation
/// and the reward. Implemented by [`door::DoorTask`] and [`hammer::HammerTask`] only.
pub trait Task: sealed::Sealed + Send + Sized + 'static {
    /// Gymnasium ID.
    const ID: &'static str;
    /// MJCF file in [`assets_dir`].
    const XML: &'static str;
    /// The body whose `body_pos` reset randomises and the state carries.
    const MOVED_BODY: &'static str;

    /// The static spec.
    fn spec() -> EnvSpec;
    /// Looks up the ids this task reads and applies the task's part of `domain` to `model`
    /// (before `mj_setConst`, which the caller runs when `needs_set_const` says so).
    fn new(model: &mut MjModel, domain: &AdroitDomain) -> Result<Self, EnvError>;
    /// Whether the domain edits of `new` changed a quantity that `mj_setConst` derives from.
    fn needs_set_const(domain: &AdroitDomain) -> bool;
    /// Draws the reset position of [`Task::MOVED_BODY`]; `nominal` is its position in the XML.
    fn reset_body_pos(rng: &mut StdRng, nominal: [f64; 3]) -> [f64; 3];
    /// Writes the observation of the current simulation state (f64 values rounded to f32).
    fn write_obs(&self, data: &MjData<Box<MjModel>>, obs: &mut [f32]);
    /// The v0 dense reward and the success flag of the current simulation state.
    fn reward_success(&self, data: &MjData<Box<MjModel>>) -> (f64, bool);
    /// The distance whose reward term gymnasium-robotics' v1 has with the opposite sign
    /// (palm to handle, palm to hammer).
    #[cfg(test)]
    fn flipped_distance(&self, data: &MjData<Box<MjModel>>) -> f64;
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

/// The actuator overrides of the gymnasium-robotics constructors (the same for Door and Hammer):
/// `gainprm[:3] = [10, 0, 0]`, `biasprm[:3] = [0, -10, 0]` for the wrist actuators
/// `A_WRJ1..=A_WRJ0`, and `[1, 0, 0]` / `[0, -1, 0]` for the finger actuators `A_FFJ3..=A_THJ0`.
fn apply_actuator_overrides(model: &mut MjModel, env: &'static str) -> Result<(), EnvError> {
    let act = |name: &str| id_of(model, MjtObjBase::mjOBJ_ACTUATOR, name, env);
    let ranges = [
        (act("A_WRJ1")?, act("A_WRJ0")?, 10.0),
        (act("A_FFJ3")?, act("A_THJ0")?, 1.0),
    ];
    for (first, last, k) in ranges {
        // SAFETY: only values of existing actuators change, no size or address; these actuators
        // are position servos (gain/bias type fixed/affine), which read gainprm/biasprm as numbers.
        let gain = unsafe { model.actuator_gainprm_mut() };
        for g in &mut gain[first..=last] {
            g[..3].copy_from_slice(&[k, 0.0, 0.0]);
        }
        let bias = model.actuator_biasprm_mut();
        for b in &mut bias[first..=last] {
            b[..3].copy_from_slice(&[0.0, -k, 0.0]);
        }
    }
    Ok(())
}

/// Validates a domain parameter: finite and positive.
fn check_param(env: &'static str, name: &str, v: f64) -> Result<f64, EnvError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(EnvError::BadDomain {
            env,
            msg: format!("{name} must be finite and positive, got {v}"),
        })
    }
}

/// Euclidean norm of a 3-vector as numpy computes `np.linalg.norm` (`sqrt(x.dot(x))`, where
/// OpenBLAS' `ddot` sums the products left to right for so short a vector).
#[inline(always)]
fn norm3(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    d[2].mul_add(d[2], d[1].mul_add(d[1], d[0] * d[0])).sqrt()
}

/// numpy's `np.sum(x)` of a contiguous float64 array: pairwise summation, which for fewer than
/// 128 values is eight interleaved partial sums combined as a tree, then the tail in order.
#[inline]
fn np_sum(x: impl ExactSizeIterator<Item = f64> + Clone) -> f64 {
    let n = x.len();
    if n < 8 {
        return x.fold(-0.0, |s, v| s + v);
    }
    debug_assert!(
        n <= 128,
        "np_sum only models numpy's pairwise sum below 128 values"
    );
    let mut r = [0.0f64; 8];
    let main = n - n % 8;
    for (i, v) in x.clone().take(main).enumerate() {
        if i < 8 {
            r[i] = v;
        } else {
            r[i % 8] += v;
        }
    }
    let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
    for v in x.skip(main) {
        res += v;
    }
    res
}

/// One Adroit task instance (see the module docs). Door and Hammer are [`door::Door`] and
/// [`hammer::Hammer`].
pub struct Adroit<T: Task> {
    spec: EnvSpec,
    task: T,
    domain: AdroitDomain,
    data: MjData<Box<MjModel>>,
    act_mid: Vec<f64>,
    act_rng: Vec<f64>,
    moved_body: usize,
    nominal_body_pos: [f64; 3],
    /// `mjSTATE_INTEGRATION` size.
    integration_size: usize,
    elapsed: usize,
    needs_reset: bool,
    success: Option<bool>,
}

impl<T: Task> std::fmt::Debug for Adroit<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Adroit")
            .field("id", &T::ID)
            .field("domain", &self.domain)
            .field("elapsed", &self.elapsed)
            .field("needs_reset", &self.needs_reset)
            .finish_non_exhaustive()
    }
}

/// `mjSTATE_INTEGRATION`: everything that `mj_step` reads and a restore must bring back.
const INTEGRATION: u32 = MjtState::mjSTATE_INTEGRATION as u32;

impl<T: Task> Adroit<T> {
    /// Builds the task in `domain`, loading its model from [`assets_dir`] (compiled once per
    /// process). Errors when the files are missing, the model does not load, or `domain` sets a
    /// parameter of the other task or an invalid value.
    pub fn new(domain: &AdroitDomain) -> Result<Self, EnvError> {
        // Compiled once per process (the meshes take a while), copied after.
        let mut model = Box::new(super::mujoco::model(
            &assets_dir(),
            T::XML,
            T::ID,
            ASSETS_ENV_VAR,
        )?);
        apply_actuator_overrides(&mut model, T::ID)?;
        let task = T::new(&mut model, domain)?;
        let moved_body = id_of(&model, MjtObjBase::mjOBJ_BODY, T::MOVED_BODY, T::ID)?;
        let nominal_body_pos = model.body_pos()[moved_body];
        let (act_mid, act_rng) = model
            .actuator_ctrlrange()
            .iter()
            // np.mean(ctrlrange, axis=1) and 0.5 * (hi - lo).
            .map(|&[lo, hi]| ((lo + hi) / 2.0, 0.5 * (hi - lo)))
            .unzip();
        let integration_size = model.state_size(INTEGRATION);
        let mut data = MjData::try_new(model).map_err(|e| EnvError::ModelLoad {
            env: T::ID,
            msg: format!("mj_makeData: {e}"),
        })?;
        if T::needs_set_const(domain) {
            data.set_const();
        }
        let spec = T::spec();
        debug_assert_eq!(spec.action_space.dim(), data.model().ffi().nu as usize);
        debug_assert_eq!(
            spec.state_dim,
            (data.model().ffi().nq + data.model().ffi().nv) as usize + 3
        );
        Ok(Self {
            spec,
            task,
            domain: *domain,
            data,
            act_mid,
            act_rng,
            moved_body,
            nominal_body_pos,
            integration_size,
            elapsed: 0,
            needs_reset: true,
            success: None,
        })
    }

    /// The domain this instance simulates.
    pub fn domain(&self) -> &AdroitDomain {
        &self.domain
    }

    /// The MuJoCo model (with the actuator overrides and domain shifts applied).
    pub fn model(&self) -> &MjModel {
        self.data.model()
    }

    /// The MuJoCo data of the current state.
    pub fn data(&self) -> &MjData<Box<MjModel>> {
        &self.data
    }

    /// Sets `body_pos` of the moved body.
    fn set_body_pos(&mut self, pos: [f64; 3]) {
        // SAFETY: only the values of one body's position change; no size, address or index.
        unsafe { self.data.model_mut() }.body_pos_mut()[self.moved_body] = pos;
    }

    /// `mj_resetData`, the body position, then (qpos, qvel) when given, then `mj_forward`.
    fn restart(&mut self, body_pos: [f64; 3], qpos_qvel: Option<&[f64]>, obs: &mut [f32]) {
        // SAFETY: model and data belong together (the data was made for this model, whose sizes
        // never change).
        unsafe { mj_resetData(self.data.model().ffi(), self.data.ffi_mut()) };
        self.set_body_pos(body_pos);
        if let Some(s) = qpos_qvel {
            let nq = self.data.qpos().len();
            let nv = self.data.qvel().len();
            self.data.qpos_mut().copy_from_slice(&s[..nq]);
            self.data.qvel_mut().copy_from_slice(&s[nq..nq + nv]);
        }
        // SAFETY: as above.
        unsafe { mj_forward(self.data.model().ffi(), self.data.ffi_mut()) };
        self.elapsed = 0;
        self.needs_reset = false;
        self.success = None;
        self.task.write_obs(&self.data, obs);
    }

    /// The v0 dense reward and the success flag of the current state (what the last step
    /// returned, when called right after it).
    pub fn reward_success(&self) -> (f64, bool) {
        self.task.reward_success(&self.data)
    }
}

impl<T: Task> Env for Adroit<T> {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut StdRng, obs: &mut [f32]) {
        assert_obs_len(&self.spec, obs);
        let pos = T::reset_body_pos(rng, self.nominal_body_pos);
        self.restart(pos, None, obs);
    }

    fn set_state(&mut self, state: &[f64], obs: &mut [f32]) -> Result<(), EnvError> {
        check_state(&self.spec, state, obs)?;
        let n = state.len() - 3;
        let pos = [state[n], state[n + 1], state[n + 2]];
        self.restart(pos, Some(&state[..n]), obs);
        Ok(())
    }

    fn state(&self) -> Vec<f64> {
        let mut s = Vec::with_capacity(self.spec.state_dim);
        s.extend_from_slice(self.data.qpos());
        s.extend_from_slice(self.data.qvel());
        s.extend_from_slice(&self.data.model().body_pos()[self.moved_body]);
        s
    }

    fn snapshot(&self) -> Vec<f64> {
        let mut s = vec![0.0; self.integration_size];
        self.data.read_state_into(INTEGRATION, &mut s);
        s.extend_from_slice(&self.data.model().body_pos()[self.moved_body]);
        s.push(self.elapsed as f64);
        s.push(f64::from(u8::from(self.needs_reset)));
        s
    }

    fn restore(&mut self, snap: &[f64]) -> Result<(), EnvError> {
        let n = self.integration_size;
        if snap.len() != n + 5 || !snap.iter().all(|x| x.is_finite()) {
            return Err(EnvError::BadState {
                env: T::ID,
                msg: format!(
                    "snapshot of {} values (expected {} finite values)",
                    snap.len(),
                    n + 5
                ),
            });
        }
        self.set_body_pos([snap[n], snap[n + 1], snap[n + 2]]);
        self.data
            .set_state(&snap[..n], INTEGRATION)
            .map_err(|e| EnvError::BadState {
                env: T::ID,
                msg: format!("mj_setState: {e}"),
            })?;
        // Recompute the derived quantities (positions, sensors) of the restored state, so that
        // `reward_success` and the data accessors describe it; mj_forward changes no state.
        // SAFETY: model and data belong together.
        unsafe { mj_forward(self.data.model().ffi(), self.data.ffi_mut()) };
        self.elapsed = snap[n + 3] as usize;
        self.needs_reset = snap[n + 4] != 0.0;
        self.success = None;
        Ok(())
    }

    #[inline]
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepResult, EnvError> {
        if self.needs_reset {
            return Err(EnvError::ResetNeeded { env: T::ID });
        }
        let nu = self.act_mid.len();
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
        let ctrl = self.data.ctrl_mut();
        for (j, c) in ctrl.iter_mut().enumerate() {
            // np.clip(a, -1.0, 1.0) on the float32 array stays float32; the product with the
            // float64 act_rng widens it.
            let a = f64::from(action[j].clamp(-1.0, 1.0));
            *c = self.act_mid[j] + a * self.act_rng[j];
        }
        // SAFETY: model and data belong together; mj_step and mj_rnePostConstraint only write
        // into the data.
        unsafe {
            let m = self.data.model().ffi() as *const _;
            let d = self.data.ffi_mut();
            for _ in 0..FRAME_SKIP {
                mj_step(m, d);
            }
            mj_rnePostConstraint(m, d);
        }
        self.elapsed += 1;
        self.task.write_obs(&self.data, obs);
        let (reward, success) = self.task.reward_success(&self.data);
        self.success = Some(success);
        Ok(StepResult {
            reward,
            terminated: false,
            truncated: self.elapsed >= MAX_EPISODE_STEPS,
        })
    }

    fn info_success(&self) -> Option<bool> {
        self.success
    }
}

/// Parity with gymnasium-robotics: replays the references of `tests/data/adroit/`.
#[cfg(test)]
pub(crate) mod reference;

/// The DAPG experts in these environments.
#[cfg(test)]
mod experts;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn np_sum_matches_numpy_pairwise_order() {
        // Values whose sum depends on the order of additions.
        let x: Vec<f64> = (0..30)
            .map(|i| 1e16f64.powi(i % 3) * 0.1 + i as f64)
            .collect();
        let mut r = [0.0; 8];
        r.copy_from_slice(&x[..8]);
        for i in 8..24 {
            r[i % 8] += x[i];
        }
        let mut want = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for v in &x[24..] {
            want += v;
        }
        assert_eq!(np_sum(x.iter().copied()).to_bits(), want.to_bits());
        assert_eq!(np_sum([1.0, 2.0, 3.0].into_iter()), 6.0);
    }

    #[test]
    fn mujoco_warnings_go_to_the_log_crate_not_to_a_file() {
        use crate::env::Env;
        let mut env = door::Door::new(&AdroitDomain::NOMINAL).unwrap();
        let mut state = vec![0.0; env.spec().state_dim];
        state[30] = 1e12; // qvel beyond MuJoCo's limit: it warns and resets the data.
        state[60..].copy_from_slice(&[-0.25, 0.3, 0.3]);
        let mut obs = [0.0f32; door::OBS_DIM];
        env.set_state(&state, &mut obs).unwrap();
        let r = env.step(&[0.0; door::ACT_DIM], &mut obs).unwrap();
        assert!(r.reward.is_finite() && obs.iter().all(|v| v.is_finite()));
        assert!(env.state()[..60].iter().all(|v| v.abs() < 1e3));
        assert!(!std::path::Path::new("MUJOCO_LOG.TXT").exists());
    }

    #[test]
    fn nominal_domain_is_default() {
        assert!(AdroitDomain::default().is_nominal());
        assert_eq!(AdroitDomain::NOMINAL.to_string(), "nominal domain");
        let door = AdroitDomain::from(&dail_common::config::DomainConfig {
            door_panel_friction: Some(4.0),
            hammer_object_mass: None,
        });
        assert_eq!(door.to_string(), "door panel friction 4");
        assert!(!AdroitDomain {
            door_panel_friction: Some(4.0),
            ..Default::default()
        }
        .is_nominal());
    }
}
