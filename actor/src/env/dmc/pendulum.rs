//! `dm_control/pendulum-swingup-v0`: swing a torque-limited pendulum up and keep it there
//! (dm_control `suite/pendulum.py`, task `swingup`; see the [parent module](super) for what is
//! shared).
//!
//! One hinge (`hinge`, damping 0.1), one motor (`torque`, gear 1, `ctrlrange` [−1, 1]); Euler
//! integrator, timestep 0.02 s, time limit 20 s (1000 steps).
//!
//! Observation (3): `orientation` — the `zz` and `xz` entries of the `pole` body's `xmat` (cos
//! and sin of the angle from upright) — then `velocity` (the hinge's qvel).
//!
//! Reward: `tolerance(xmat[pole].zz, bounds=(cos 8°, 1))`: 1 while the pole is within 8° of
//! upright, else 0.
//!
//! Reset: the hinge angle uniform in [−π, π), velocity 0. State: qpos (1) ++ qvel (1).

use mujoco_rs::prelude::{MjData, MjModel, MjtObjBase};
use rand::rngs::StdRng;
use rand::Rng;

use super::tolerance::Tolerance;
use super::{id_of, Dmc, Task};
use crate::env::{EnvError, EnvSpec};

/// Gymnasium ID.
pub const ID: &str = "dm_control/pendulum-swingup-v0";
/// Observation length.
pub const OBS_DIM: usize = 3;

/// The task's `_COSINE_BOUND`, `np.cos(np.deg2rad(8))` (numpy's `deg2rad` is `x * (π / 180)`).
pub fn cosine_bound() -> f64 {
    (8.0 * (std::f64::consts::PI / 180.0)).cos()
}

/// The `dm_control/pendulum-swingup-v0` spec.
pub fn spec() -> EnvSpec {
    crate::env::registered_spec(ID)
}

/// `dm_control/pendulum-swingup-v0`.
pub type SwingUp = Dmc<SwingUpTask>;

/// The Pendulum specifics of [`Dmc`].
#[derive(Debug)]
pub struct SwingUpTask {
    pole: usize,
    upright: Tolerance,
}

impl Task for SwingUpTask {
    const ID: &'static str = ID;
    const XML: &'static str = "pendulum.xml";
    const TIME_LIMIT: f64 = 20.0;

    fn spec() -> EnvSpec {
        spec()
    }

    fn new(model: &MjModel) -> Result<Self, EnvError> {
        id_of(model, MjtObjBase::mjOBJ_JOINT, "hinge", ID)?;
        Ok(Self {
            pole: id_of(model, MjtObjBase::mjOBJ_BODY, "pole", ID)?,
            upright: Tolerance::bounds(cosine_bound(), 1.0),
        })
    }

    fn initialize_episode(&self, rng: &mut StdRng, data: &mut MjData<Box<MjModel>>) {
        use std::f64::consts::PI;
        data.qpos_mut()[0] = rng.gen_range(-PI..PI);
    }

    #[inline]
    fn write_obs(&self, data: &MjData<Box<MjModel>>, obs: &mut [f32]) {
        let xmat = &data.xmat()[self.pole];
        obs[0] = xmat[8] as f32;
        obs[1] = xmat[2] as f32;
        obs[2] = data.qvel()[0] as f32;
    }

    #[inline]
    fn reward(&self, data: &MjData<Box<MjModel>>) -> f64 {
        self.upright.scalar(data.xmat()[self.pole][8])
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
        let report = check_reference::<SwingUpTask>("pendulum");
        eprintln!("{report}");
        assert!(report.trajectories >= 5, "{report}");
        // The swing-up trajectory balances: reward 1 on most of its steps.
        assert!(report.reward_sum > 900.0, "{report}");
    }

    #[test]
    fn reset_draws_the_angle_uniformly_at_rest() {
        let mut env = SwingUp::new().unwrap();
        let mut rng = StdRng::seed_from_u64(0);
        let mut obs = [0.0f32; OBS_DIM];
        let (mut lo, mut hi) = (0.0f64, 0.0f64);
        for _ in 0..500 {
            env.reset(&mut rng, &mut obs);
            let s = env.state();
            assert!((-std::f64::consts::PI..std::f64::consts::PI).contains(&s[0]));
            assert_eq!(s[1], 0.0);
            assert_eq!(obs[0], s[0].cos() as f32);
            assert!((obs[1] - s[0].sin() as f32).abs() < 1e-6);
            (lo, hi) = (lo.min(s[0]), hi.max(s[0]));
        }
        assert!(lo < -3.0 && hi > 3.0, "{lo} {hi}");
    }

    #[test]
    fn upright_is_rewarded_within_8_degrees() {
        let mut env = SwingUp::new().unwrap();
        let mut obs = [0.0f32; OBS_DIM];
        for (angle, want) in [
            (0.0, 1.0),
            (0.1, 1.0),
            (-0.13, 1.0),
            (0.15, 0.0),
            (3.0, 0.0),
        ] {
            env.set_state(&[angle, 0.0], &mut obs).unwrap();
            assert_eq!(env.reward(), want, "angle {angle}");
        }
    }
}
