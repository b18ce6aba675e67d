//! `dm_control/acrobot-swingup-v0`: swing a two-link arm, actuated at the elbow only, until its
//! tip reaches a target above the shoulder (dm_control `suite/acrobot.py`, task `swingup`:
//! `Balance(sparse=False)`; see the [parent module](super) for what is shared).
//!
//! Two hinges (`shoulder`, `elbow`, damping 0.05), one motor (`elbow`, gear 2, `ctrlrange`
//! [−1, 1]), constraints disabled; RK4, timestep 0.01 s, time limit 10 s (1000 steps).
//!
//! Observation (6): `orientations` — the `xz` entries of the `upper_arm` and `lower_arm` bodies'
//! `xmat`, then their `zz` entries — then `velocity` (qvel: shoulder, elbow).
//!
//! Reward: `tolerance(‖target − tip‖, bounds=(0, r), margin=1)` (Gaussian), with the sites
//! `target` and `tip` and `r` the target site's radius (0.2); the distance as numpy's
//! `np.linalg.norm` computes it on the references' machine (`np_distance`).
//!
//! Reset: both angles uniform in [−π, π) (shoulder first), velocities 0. State: qpos (2) ++
//! qvel (2).

use mujoco_rs::prelude::{MjData, MjModel, MjtObjBase};
use rand::rngs::StdRng;
use rand::Rng;

use super::tolerance::{Sigmoid, Tolerance};
use super::{id_of, Dmc, Task};
use crate::env::{EnvError, EnvSpec};

/// Gymnasium ID.
pub const ID: &str = "dm_control/acrobot-swingup-v0";
/// Observation length.
pub const OBS_DIM: usize = 6;

/// The `dm_control/acrobot-swingup-v0` spec.
pub fn spec() -> EnvSpec {
    crate::env::registered_spec(ID)
}

/// `dm_control/acrobot-swingup-v0`.
pub type SwingUp = Dmc<SwingUpTask>;

/// The Acrobot specifics of [`Dmc`].
#[derive(Debug)]
pub struct SwingUpTask {
    upper_arm: usize,
    lower_arm: usize,
    target: usize,
    tip: usize,
    to_target: Tolerance,
}

impl Task for SwingUpTask {
    const ID: &'static str = ID;
    const XML: &'static str = "acrobot.xml";
    const TIME_LIMIT: f64 = 10.0;

    fn spec() -> EnvSpec {
        spec()
    }

    fn new(model: &MjModel) -> Result<Self, EnvError> {
        let joint = |name| id_of(model, MjtObjBase::mjOBJ_JOINT, name, ID);
        if (joint("shoulder")?, joint("elbow")?) != (0, 1) {
            return Err(EnvError::ModelLoad {
                env: ID,
                msg: "expected joints shoulder, elbow in this order".into(),
            });
        }
        let body = |name| id_of(model, MjtObjBase::mjOBJ_BODY, name, ID);
        let site = |name| id_of(model, MjtObjBase::mjOBJ_SITE, name, ID);
        let target = site("target")?;
        let radius = model.site_size()[target][0];
        Ok(Self {
            upper_arm: body("upper_arm")?,
            lower_arm: body("lower_arm")?,
            target,
            tip: site("tip")?,
            to_target: Tolerance::new(
                (0.0, radius),
                1.0,
                Sigmoid::Gaussian,
                Tolerance::DEFAULT_VALUE_AT_MARGIN,
            ),
        })
    }

    fn initialize_episode(&self, rng: &mut StdRng, data: &mut MjData<Box<MjModel>>) {
        use std::f64::consts::PI;
        let angles = [rng.gen_range(-PI..PI), rng.gen_range(-PI..PI)];
        data.qpos_mut().copy_from_slice(&angles);
    }

    #[inline]
    fn write_obs(&self, data: &MjData<Box<MjModel>>, obs: &mut [f32]) {
        let xmat = data.xmat();
        let (upper, lower) = (&xmat[self.upper_arm], &xmat[self.lower_arm]);
        let qvel = data.qvel();
        obs[0] = upper[2] as f32;
        obs[1] = lower[2] as f32;
        obs[2] = upper[8] as f32;
        obs[3] = lower[8] as f32;
        obs[4] = qvel[0] as f32;
        obs[5] = qvel[1] as f32;
    }

    #[inline]
    fn reward(&self, data: &MjData<Box<MjModel>>) -> f64 {
        let sites = data.site_xpos();
        self.to_target
            .scalar(np_distance(&sites[self.target], &sites[self.tip]))
    }
}

/// `np.linalg.norm(a - b)` of two 3-vectors as the references' numpy computed it:
/// `sqrt(d · d)`, the dot product (OpenBLAS' `ddot`) summing the squares left to right without
/// fused multiply-adds. (Where OpenBLAS picks a kernel that fuses them, numpy's last bit can
/// differ; the reward then moves by about 1e-16.)
#[inline]
fn np_distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

#[cfg(test)]
mod tests {
    use super::super::reference::check_reference;
    use super::*;
    use crate::env::Env;
    use rand::SeedableRng;

    #[test]
    fn matches_dm_control_reference() {
        let report = check_reference::<SwingUpTask>("acrobot");
        eprintln!("{report}");
        assert!(report.trajectories >= 4, "{report}");
        // Some steps have the tip inside the target (reward 1).
        assert!(report.max_reward == 1.0, "{report}");
    }

    #[test]
    fn reset_draws_both_angles_uniformly_at_rest() {
        let mut env = SwingUp::new().unwrap();
        let mut rng = StdRng::seed_from_u64(0);
        let mut obs = [0.0f32; OBS_DIM];
        let mut extremes = [(0.0f64, 0.0f64); 2];
        for _ in 0..500 {
            env.reset(&mut rng, &mut obs);
            let s = env.state();
            for (j, e) in extremes.iter_mut().enumerate() {
                assert!((-std::f64::consts::PI..std::f64::consts::PI).contains(&s[j]));
                *e = (e.0.min(s[j]), e.1.max(s[j]));
            }
            assert_eq!(&s[2..], &[0.0, 0.0]);
            assert_eq!(obs[2], s[0].cos() as f32);
        }
        for (lo, hi) in extremes {
            assert!(lo < -3.0 && hi > 3.0, "{lo} {hi}");
        }
    }

    #[test]
    fn upright_tip_is_in_the_target() {
        let mut env = SwingUp::new().unwrap();
        let mut obs = [0.0f32; OBS_DIM];
        env.set_state(&[0.0; 4], &mut obs).unwrap();
        assert_eq!(env.reward(), 1.0);
        assert_eq!(obs, [0.0, 0.0, 1.0, 1.0, 0.0, 0.0]);
        // Hanging down: 4 m from the target, 3 beyond the margin.
        env.set_state(&[std::f64::consts::PI, 0.0, 0.0, 0.0], &mut obs)
            .unwrap();
        assert!(env.reward() < 1e-10, "{}", env.reward());
    }
}
