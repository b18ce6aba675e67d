//! `dm_control/cartpole-swingup-v0`: swing a pole hinged on a cart up by pushing the cart, and
//! balance it (dm_control `suite/cartpole.py`, task `swingup`: `Balance(swing_up=True,
//! sparse=False)`; see the [parent module](super) for what is shared).
//!
//! A slider (`slider`, range ±1.8 m, a joint limit) and a hinge (`hinge_1`); one motor (`slide`,
//! gear 10, `ctrlrange` [−1, 1]); RK4, timestep 0.01 s, time limit 10 s (1000 steps).
//!
//! Observation (5): `position` — the cart position, then the `zz` and `xz` entries of the
//! `pole_1` body's `xmat` — then `velocity` (qvel: cart, pole).
//!
//! Reward (the smooth one): `upright · small_control · small_velocity · centered`, in that order,
//! with `upright = (zz + 1) / 2`, `centered = (1 + tolerance(cart, margin=2)) / 2`,
//! `small_control = (4 + tolerance(ctrl, margin=1, value_at_margin=0, quadratic)) / 5` and
//! `small_velocity = (1 + tolerance(pole angular velocity, margin=5)) / 2` (Gaussian sigmoids
//! where not named; the cart term goes through numpy's scalar path, the others its array path).
//!
//! Reset: cart `0.01·N(0, 1)`, pole `π + 0.01·N(0, 1)` (hanging down), both velocities
//! `0.01·N(0, 1)`, drawn in that order. State: qpos (2) ++ qvel (2).

use mujoco_rs::prelude::{MjData, MjModel, MjtObjBase};
use rand::rngs::StdRng;
use rand::Rng;
use rand_distr::StandardNormal;

use super::tolerance::{Sigmoid, Tolerance};
use super::{id_of, Dmc, Task};
use crate::env::{EnvError, EnvSpec};

/// Gymnasium ID.
pub const ID: &str = "dm_control/cartpole-swingup-v0";
/// Observation length.
pub const OBS_DIM: usize = 5;

/// The `dm_control/cartpole-swingup-v0` spec.
pub fn spec() -> EnvSpec {
    crate::env::registered_spec(ID)
}

/// `dm_control/cartpole-swingup-v0`.
pub type SwingUp = Dmc<SwingUpTask>;

/// The Cartpole specifics of [`Dmc`].
#[derive(Debug)]
pub struct SwingUpTask {
    pole: usize,
    centered: Tolerance,
    small_control: Tolerance,
    small_velocity: Tolerance,
}

impl Task for SwingUpTask {
    const ID: &'static str = ID;
    const XML: &'static str = "cartpole.xml";
    const TIME_LIMIT: f64 = 10.0;

    fn spec() -> EnvSpec {
        spec()
    }

    fn new(model: &MjModel) -> Result<Self, EnvError> {
        let joint = |name| id_of(model, MjtObjBase::mjOBJ_JOINT, name, ID);
        // The observation and reward read qpos/qvel 0 (cart) and 1 (pole) and body 2.
        if (joint("slider")?, joint("hinge_1")?) != (0, 1) {
            return Err(EnvError::ModelLoad {
                env: ID,
                msg: "expected joints slider, hinge_1 in this order".into(),
            });
        }
        let default = Tolerance::DEFAULT_VALUE_AT_MARGIN;
        Ok(Self {
            pole: id_of(model, MjtObjBase::mjOBJ_BODY, "pole_1", ID)?,
            centered: Tolerance::new((0.0, 0.0), 2.0, Sigmoid::Gaussian, default),
            small_control: Tolerance::new((0.0, 0.0), 1.0, Sigmoid::Quadratic, 0.0),
            small_velocity: Tolerance::new((0.0, 0.0), 5.0, Sigmoid::Gaussian, default),
        })
    }

    fn initialize_episode(&self, rng: &mut StdRng, data: &mut MjData<Box<MjModel>>) {
        let mut randn = || rng.sample::<f64, _>(StandardNormal);
        let qpos = [0.01 * randn(), std::f64::consts::PI + 0.01 * randn()];
        let qvel = [0.01 * randn(), 0.01 * randn()];
        data.qpos_mut().copy_from_slice(&qpos);
        data.qvel_mut().copy_from_slice(&qvel);
    }

    #[inline]
    fn write_obs(&self, data: &MjData<Box<MjModel>>, obs: &mut [f32]) {
        let xmat = &data.xmat()[self.pole];
        let qvel = data.qvel();
        obs[0] = data.qpos()[0] as f32;
        obs[1] = xmat[8] as f32;
        obs[2] = xmat[2] as f32;
        obs[3] = qvel[0] as f32;
        obs[4] = qvel[1] as f32;
    }

    #[inline]
    fn reward(&self, data: &MjData<Box<MjModel>>) -> f64 {
        // `(pole_angle_cosine() + 1) / 2` of a one-pole array, then its mean (itself).
        let upright = (data.xmat()[self.pole][8] + 1.0) / 2.0;
        let centered = (1.0 + self.centered.scalar(data.qpos()[0])) / 2.0;
        let small_control = (4.0 + self.small_control.element(data.ctrl()[0])) / 5.0;
        let small_velocity = (1.0 + self.small_velocity.element(data.qvel()[1])) / 2.0;
        upright * small_control * small_velocity * centered
    }
}

#[cfg(test)]
mod tests {
    use super::super::reference::check_reference;
    use super::*;
    use crate::env::Env;
    use rand::SeedableRng;

    #[test]
    fn matches_dm_control_reference() {
        let report = check_reference::<SwingUpTask>("cartpole");
        eprintln!("{report}");
        assert!(report.trajectories >= 5, "{report}");
        assert!(report.reward_sum > 700.0, "{report}");
    }

    #[test]
    fn reset_hangs_the_pole_down_with_small_noise() {
        let mut env = SwingUp::new().unwrap();
        let mut rng = StdRng::seed_from_u64(0);
        let mut obs = [0.0f32; OBS_DIM];
        let mut sum = [0.0f64; 4];
        let n = 2000;
        for _ in 0..n {
            env.reset(&mut rng, &mut obs);
            let s = env.state();
            let dev = [s[0], s[1] - std::f64::consts::PI, s[2], s[3]];
            for (acc, d) in sum.iter_mut().zip(dev) {
                assert!(d.abs() < 0.06, "{s:?}");
                *acc += d * d;
            }
            assert!(obs[1] < -0.998, "{obs:?}");
        }
        for acc in sum {
            let sd = (acc / n as f64).sqrt();
            assert!((0.009..0.011).contains(&sd), "standard deviation {sd}");
        }
    }

    #[test]
    fn reward_terms() {
        let mut env = SwingUp::new().unwrap();
        let mut obs = [0.0f32; OBS_DIM];
        // Upright, centred, at rest, no control: every factor is 1.
        env.set_state(&[0.0, 0.0, 0.0, 0.0], &mut obs).unwrap();
        assert_eq!(env.reward(), 1.0);
        // Hanging down: upright is 0.
        env.set_state(&[0.0, std::f64::consts::PI, 0.0, 0.0], &mut obs)
            .unwrap();
        assert!(env.reward() < 1e-15);
        // A full push costs a fifth.
        env.set_state(&[0.0, 0.0, 0.0, 0.0], &mut obs).unwrap();
        let r = env.step(&[1.0], &mut obs).unwrap().reward;
        assert!((0.79..0.8).contains(&r), "{r}");
    }
}
