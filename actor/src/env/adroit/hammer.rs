//! `AdroitHandHammer-v1`: pick up the hammer and drive the nail into the board (see the
//! [parent module](super) for what is shared with Door).
//!
//! 26 actuators (`A_ARRx` … `A_THJ0`), 33 joints (the 26 actuated ones, the nail slide `nail_dir`,
//! the hammer's `OBJTx OBJTy OBJTz OBJRx OBJRy OBJRz`). Observation (46): `qpos[0..27]`, the hammer
//! joint velocities `qvel[27..33]` clipped to [−1, 1], palm site `S_grasp` xyz, hammer body `Object`
//! position, its Euler angles (gymnasium-robotics' `quat2euler` of `xquat`), nail site `S_target`
//! xyz, and the touch sensor `S_nail` clipped to [−1, 1].
//!
//! Reward (mj_envs `hammer-v0`): −0.1‖palm − hammer‖ − ‖hammer head − nail‖ − 10‖nail − goal‖ −
//! 0.01‖qvel‖, plus 2 when hammer and head are both above z = 0.04, 25 when the nail is within
//! 0.02 m of the goal and 75 more within 0.01 m. Success: nail within 0.01 m of the goal.
//!
//! State: qpos (33) ++ qvel (33) ++ `body_pos` of `nail_board` (3). Reset draws only its z; x and
//! y are those of the XML.

use mujoco_rs::prelude::{MjData, MjModel, MjtObjBase};
use rand::rngs::StdRng;
use rand::Rng;

use super::{check_param, id_of, norm3, Adroit, AdroitDomain, Task};
use crate::env::{EnvError, EnvSpec};

/// Gymnasium ID.
pub const ID: &str = "AdroitHandHammer-v1";
/// Observation length.
pub const OBS_DIM: usize = 46;
/// Number of actuators.
pub const ACT_DIM: usize = 26;
/// Nail-to-goal distance (m) below which a step counts as a success.
pub const SUCCESS_DISTANCE: f64 = 0.01;

/// The `AdroitHandHammer-v1` spec.
pub fn spec() -> EnvSpec {
    crate::env::registered_spec(ID)
}

/// `AdroitHandHammer-v1` in a given [`AdroitDomain`].
pub type Hammer = Adroit<HammerTask>;

/// The Hammer specifics of [`Adroit`].
#[derive(Debug)]
pub struct HammerTask {
    object_body: usize,
    grasp_site: usize,
    tool_site: usize,
    target_site: usize,
    goal_site: usize,
    /// gymnasium-robotics indexes `sensordata` with the sensor *id* of `S_nail` (its address is
    /// the same, 0, in this model).
    nail_sensor: usize,
}

/// gymnasium-robotics' `quat2euler` (`mat2euler(quat2mat(q))`), operation for operation.
#[inline]
pub fn quat2euler(q: &[f64; 4]) -> [f64; 3] {
    const EPS: f64 = f64::EPSILON;
    let [w, x, y, z] = *q;
    // np.sum(quat * quat, axis=-1): four values, summed in order from -0.0.
    let nq = -0.0 + w * w + x * x + y * y + z * z;
    let m = if nq > EPS {
        let s = 2.0 / nq;
        let (xs, ys, zs) = (x * s, y * s, z * s);
        let (wx, wy, wz) = (w * xs, w * ys, w * zs);
        let (xx, xy, xz) = (x * xs, x * ys, x * zs);
        let (yy, yz, zz) = (y * ys, y * zs, z * zs);
        [
            [1.0 - (yy + zz), xy - wz, xz + wy],
            [xy + wz, 1.0 - (xx + zz), yz - wx],
            [xz - wy, yz + wx, 1.0 - (xx + yy)],
        ]
    } else {
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    };
    let cy = (m[2][2] * m[2][2] + m[1][2] * m[1][2]).sqrt();
    if cy > 4.0 * EPS {
        [
            -m[1][2].atan2(m[2][2]),
            -(-m[0][2]).atan2(cy),
            -m[0][1].atan2(m[0][0]),
        ]
    } else {
        [0.0, -(-m[0][2]).atan2(cy), -(-m[1][0]).atan2(m[1][1])]
    }
}

impl Task for HammerTask {
    const ID: &'static str = ID;
    const XML: &'static str = "adroit_hammer.xml";
    const MOVED_BODY: &'static str = "nail_board";

    fn spec() -> EnvSpec {
        spec()
    }

    fn new(model: &mut MjModel, domain: &AdroitDomain) -> Result<Self, EnvError> {
        if domain.door_panel_friction.is_some() {
            return Err(EnvError::BadDomain {
                env: ID,
                msg: "door_panel_friction applies to AdroitHandDoor-v1 only".into(),
            });
        }
        let site = |name| id_of(model, MjtObjBase::mjOBJ_SITE, name, ID);
        let task = HammerTask {
            object_body: id_of(model, MjtObjBase::mjOBJ_BODY, "Object", ID)?,
            grasp_site: site("S_grasp")?,
            tool_site: site("tool")?,
            target_site: site("S_target")?,
            goal_site: site("nail_goal")?,
            nail_sensor: id_of(model, MjtObjBase::mjOBJ_SENSOR, "S_nail", ID)?,
        };
        if let Some(mass) = domain.hammer_object_mass {
            model.body_mass_mut()[task.object_body] = check_param(ID, "hammer_object_mass", mass)?;
        }
        Ok(task)
    }

    fn needs_set_const(domain: &AdroitDomain) -> bool {
        domain.hammer_object_mass.is_some()
    }

    fn reset_body_pos(rng: &mut StdRng, nominal: [f64; 3]) -> [f64; 3] {
        [nominal[0], nominal[1], rng.gen_range(0.1..0.25)]
    }

    #[inline]
    fn write_obs(&self, data: &MjData<Box<MjModel>>, obs: &mut [f32]) {
        let qpos = data.qpos();
        let qvel = data.qvel();
        let sites = data.site_xpos();
        for (o, &q) in obs[..27].iter_mut().zip(&qpos[..27]) {
            *o = q as f32;
        }
        for (o, &v) in obs[27..33].iter_mut().zip(&qvel[27..33]) {
            *o = v.clamp(-1.0, 1.0) as f32;
        }
        let obj = &data.xpos()[self.object_body];
        let rot = quat2euler(&data.xquat()[self.object_body]);
        let palm = &sites[self.grasp_site];
        let target = &sites[self.target_site];
        for k in 0..3 {
            obs[33 + k] = palm[k] as f32;
            obs[36 + k] = obj[k] as f32;
            obs[39 + k] = rot[k] as f32;
            obs[42 + k] = target[k] as f32;
        }
        obs[45] = data.sensordata()[self.nail_sensor].clamp(-1.0, 1.0) as f32;
    }

    #[inline]
    fn reward_success(&self, data: &MjData<Box<MjModel>>) -> (f64, bool) {
        let sites = data.site_xpos();
        let hammer = &data.xpos()[self.object_body];
        let palm = &sites[self.grasp_site];
        let head = &sites[self.tool_site];
        let nail = &sites[self.target_site];
        let goal = &sites[self.goal_site];
        let goal_distance = norm3(nail, goal);
        let qvel_norm = data.qvel().iter().map(|v| v * v).sum::<f64>().sqrt();
        let mut reward = -0.1 * norm3(palm, hammer);
        reward -= norm3(head, nail);
        reward -= 10.0 * goal_distance;
        reward -= 1e-2 * qvel_norm;
        if hammer[2] > 0.04 && head[2] > 0.04 {
            reward += 2.0;
        }
        if goal_distance < 0.020 {
            reward += 25.0;
        }
        if goal_distance < 0.010 {
            reward += 75.0;
        }
        (reward, goal_distance < SUCCESS_DISTANCE)
    }

    #[cfg(test)]
    fn flipped_distance(&self, data: &MjData<Box<MjModel>>) -> f64 {
        norm3(
            &data.site_xpos()[self.grasp_site],
            &data.xpos()[self.object_body],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::super::reference::check_reference;
    use super::*;
    use crate::env::Env;
    use rand::SeedableRng;

    #[test]
    fn matches_gymnasium_robotics_reference() {
        let report = check_reference::<HammerTask>("hammer", |d| AdroitDomain {
            hammer_object_mass: (d == 1).then_some(1.0),
            ..Default::default()
        });
        eprintln!("{report}");
        assert!(report.trajectories >= 5, "{report}");
        assert!(report.success_steps > 100, "{report}");
    }

    #[test]
    fn reset_randomises_the_board_height_only() {
        let mut env = Hammer::new(&AdroitDomain::NOMINAL).unwrap();
        let mut rng = StdRng::seed_from_u64(0);
        let mut obs = [0.0f32; OBS_DIM];
        let mut first_xy = None;
        for _ in 0..50 {
            env.reset(&mut rng, &mut obs);
            let s = env.state();
            let pos = [s[66], s[67], s[68]];
            assert!((0.1..0.25).contains(&pos[2]), "{pos:?}");
            assert_eq!(*first_xy.get_or_insert([pos[0], pos[1]]), [pos[0], pos[1]]);
            assert!(s[..66].iter().all(|&v| v == 0.0));
        }
    }

    #[test]
    fn mass_shift_equals_set_const_of_the_edited_model() {
        let shifted = Hammer::new(&AdroitDomain {
            hammer_object_mass: Some(1.0),
            ..Default::default()
        })
        .unwrap();
        let nominal = Hammer::new(&AdroitDomain::NOMINAL).unwrap();
        let id = shifted.task.object_body;
        assert_eq!(shifted.model().body_mass()[id], 1.0);
        assert_eq!(nominal.model().body_mass()[id], 0.253442);
        // mj_setConst ran: the subtree mass of the hammer's root follows the new mass.
        let d_sub = shifted.model().body_subtreemass()[id] - nominal.model().body_subtreemass()[id];
        assert!((d_sub - (1.0 - 0.253442)).abs() < 1e-12, "{d_sub}");
        let err = Hammer::new(&AdroitDomain {
            door_panel_friction: Some(4.0),
            ..Default::default()
        })
        .unwrap_err();
        assert!(matches!(err, EnvError::BadDomain { env: ID, .. }), "{err}");
    }

    #[test]
    fn quat2euler_of_simple_rotations() {
        let e = quat2euler(&[1.0, 0.0, 0.0, 0.0]);
        assert_eq!(e.map(|v| v.abs()), [0.0; 3]);
        // 90 degrees about x.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let e = quat2euler(&[h, h, 0.0, 0.0]);
        assert!((e[0] - std::f64::consts::FRAC_PI_2).abs() < 1e-12, "{e:?}");
        assert!(e[1].abs() < 1e-12 && e[2].abs() < 1e-12, "{e:?}");
    }
}
