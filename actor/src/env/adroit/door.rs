//! `AdroitHandDoor-v1`: undo the latch and swing the door open (see the [parent module](super)
//! for what is shared with Hammer).
//!
//! 28 actuators (`A_ARTz`, `A_ARRx` … `A_THJ0`), 30 joints (the 28 actuated ones, `door_hinge`,
//! `latch`). Observation (39): `qpos[1..28]` (arm rotations, wrist, fingers), the latch angle
//! `qpos[29]`, the hinge angle `qpos[28]`, palm site `S_grasp` xyz, handle site `S_handle` xyz, palm −
//! handle, and +1 if the hinge is beyond 1.0 rad else −1.
//!
//! Reward (mj_envs `door-v0`): −0.1‖palm − handle‖ − 0.1(hinge − 1.57)² − 1e-5 Σ qvel², plus 2 when
//! the hinge is beyond 0.2 rad, 8 more beyond 1.0 and 10 more beyond 1.35. Success: hinge ≥ 1.35.
//!
//! State: qpos (30) ++ qvel (30) ++ `body_pos` of the door `frame` (3).

use mujoco_rs::prelude::{MjData, MjModel, MjtObjBase};
use rand::rngs::StdRng;
use rand::Rng;

use super::{check_param, id_of, norm3, np_sum, Adroit, AdroitDomain, Task};
use crate::env::{EnvError, EnvSpec};

/// Gymnasium ID.
pub const ID: &str = "AdroitHandDoor-v1";
/// Observation length.
pub const OBS_DIM: usize = 39;
/// Number of actuators.
pub const ACT_DIM: usize = 28;
/// Hinge angle (rad) from which a step counts as a success.
pub const SUCCESS_HINGE: f64 = 1.35;
/// Index of the door panel geom in `adroit_door.xml` (the only geom with friction [1, 1, 1]).
pub const PANEL_GEOM: usize = 54;

/// The `AdroitHandDoor-v1` spec.
pub fn spec() -> EnvSpec {
    crate::env::registered_spec(ID)
}

/// `AdroitHandDoor-v1` in a given [`AdroitDomain`].
pub type Door = Adroit<DoorTask>;

/// The Door specifics of [`Adroit`].
#[derive(Debug)]
pub struct DoorTask {
    hinge_qpos: usize,
    latch_qpos: usize,
    grasp_site: usize,
    handle_site: usize,
}

impl Task for DoorTask {
    const ID: &'static str = ID;
    const XML: &'static str = "adroit_door.xml";
    const MOVED_BODY: &'static str = "frame";

    fn spec() -> EnvSpec {
        spec()
    }

    fn new(model: &mut MjModel, domain: &AdroitDomain) -> Result<Self, EnvError> {
        if domain.hammer_object_mass.is_some() {
            return Err(EnvError::BadDomain {
                env: ID,
                msg: "hammer_object_mass applies to AdroitHandHammer-v1 only".into(),
            });
        }
        let joint = |name| id_of(model, MjtObjBase::mjOBJ_JOINT, name, ID);
        let (hinge, latch) = (joint("door_hinge")?, joint("latch")?);
        let site = |name| id_of(model, MjtObjBase::mjOBJ_SITE, name, ID);
        let task = DoorTask {
            hinge_qpos: model.jnt_qposadr()[hinge] as usize,
            latch_qpos: model.jnt_qposadr()[latch] as usize,
            grasp_site: site("S_grasp")?,
            handle_site: site("S_handle")?,
        };
        if let Some(f) = domain.door_panel_friction {
            let f = check_param(ID, "door_panel_friction", f)?;
            let friction = model.geom_friction_mut();
            if friction.get(PANEL_GEOM) != Some(&[1.0, 1.0, 1.0]) {
                return Err(EnvError::ModelLoad {
                    env: ID,
                    msg: format!("geom {PANEL_GEOM} is not the door panel (friction [1, 1, 1])"),
                });
            }
            friction[PANEL_GEOM] = [f; 3];
        }
        Ok(task)
    }

    fn needs_set_const(_: &AdroitDomain) -> bool {
        false
    }

    fn reset_body_pos(rng: &mut StdRng, _nominal: [f64; 3]) -> [f64; 3] {
        let x = rng.gen_range(-0.3..-0.2);
        let y = rng.gen_range(0.25..0.35);
        let z = rng.gen_range(0.252..0.35);
        [x, y, z]
    }

    #[inline]
    fn write_obs(&self, data: &MjData<Box<MjModel>>, obs: &mut [f32]) {
        let qpos = data.qpos();
        let sites = data.site_xpos();
        let palm = &sites[self.grasp_site];
        let handle = &sites[self.handle_site];
        for (o, &q) in obs[..27].iter_mut().zip(&qpos[1..28]) {
            *o = q as f32;
        }
        obs[27] = qpos[self.latch_qpos] as f32;
        let hinge = qpos[self.hinge_qpos];
        obs[28] = hinge as f32;
        for k in 0..3 {
            obs[29 + k] = palm[k] as f32;
            obs[32 + k] = handle[k] as f32;
            obs[35 + k] = (palm[k] - handle[k]) as f32;
        }
        obs[38] = if hinge > 1.0 { 1.0 } else { -1.0 };
    }

    #[inline]
    fn reward_success(&self, data: &MjData<Box<MjModel>>) -> (f64, bool) {
        let sites = data.site_xpos();
        let palm = &sites[self.grasp_site];
        let handle = &sites[self.handle_site];
        let door_pos = data.qpos()[self.hinge_qpos];
        let qvel = data.qvel();
        let mut reward = -0.1 * norm3(palm, handle);
        reward += -0.1 * (door_pos - 1.57) * (door_pos - 1.57);
        reward += -1e-5 * np_sum(qvel.iter().map(|v| v * v));
        if door_pos > 0.2 {
            reward += 2.0;
        }
        if door_pos > 1.0 {
            reward += 8.0;
        }
        if door_pos > 1.35 {
            reward += 10.0;
        }
        (reward, door_pos >= SUCCESS_HINGE)
    }

    #[cfg(test)]
    fn flipped_distance(&self, data: &MjData<Box<MjModel>>) -> f64 {
        let sites = data.site_xpos();
        norm3(&sites[self.grasp_site], &sites[self.handle_site])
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
        let report = check_reference::<DoorTask>("door", |d| AdroitDomain {
            door_panel_friction: (d == 1).then_some(4.0),
            ..Default::default()
        });
        eprintln!("{report}");
        assert!(report.trajectories >= 5, "{report}");
        assert!(report.success_steps > 100, "{report}");
    }

    #[test]
    fn reset_randomises_the_door_frame() {
        let mut env = Door::new(&AdroitDomain::NOMINAL).unwrap();
        let mut rng = StdRng::seed_from_u64(0);
        let mut obs = [0.0f32; OBS_DIM];
        for _ in 0..50 {
            env.reset(&mut rng, &mut obs);
            let s = env.state();
            let pos = &s[60..63];
            assert!((-0.3..-0.2).contains(&pos[0]), "{pos:?}");
            assert!((0.25..0.35).contains(&pos[1]), "{pos:?}");
            assert!((0.252..0.35).contains(&pos[2]), "{pos:?}");
            assert!(s[..60].iter().all(|&v| v == 0.0));
            assert_eq!(obs[38], -1.0);
            assert_eq!(env.info_success(), None);
        }
    }

    #[test]
    fn panel_friction_shift() {
        let shifted = Door::new(&AdroitDomain {
            door_panel_friction: Some(4.0),
            ..Default::default()
        })
        .unwrap();
        let nominal = Door::new(&AdroitDomain::NOMINAL).unwrap();
        let (fs, fnom) = (
            shifted.model().geom_friction(),
            nominal.model().geom_friction(),
        );
        for g in 0..fs.len() {
            if g == PANEL_GEOM {
                assert_eq!(fs[g], [4.0; 3]);
                assert_eq!(fnom[g], [1.0; 3]);
            } else {
                assert_eq!(fs[g], fnom[g], "geom {g}");
            }
        }
        for bad in [
            AdroitDomain {
                door_panel_friction: Some(-1.0),
                ..Default::default()
            },
            AdroitDomain {
                door_panel_friction: Some(f64::NAN),
                ..Default::default()
            },
            AdroitDomain {
                hammer_object_mass: Some(1.0),
                ..Default::default()
            },
        ] {
            let err = Door::new(&bad).unwrap_err();
            assert!(matches!(err, EnvError::BadDomain { env: ID, .. }), "{err}");
        }
    }

    #[test]
    fn actuator_overrides_are_applied() {
        let env = Door::new(&AdroitDomain::NOMINAL).unwrap();
        let m = env.model();
        let gain = m.actuator_gainprm();
        let bias = m.actuator_biasprm();
        // A_WRJ1, A_WRJ0 are actuators 4 and 5; A_FFJ3..A_THJ0 are 6..=27.
        for a in 4..=5 {
            assert_eq!(gain[a][..3], [10.0, 0.0, 0.0]);
            assert_eq!(bias[a][..3], [0.0, -10.0, 0.0]);
        }
        for a in 6..28 {
            assert_eq!(gain[a][..3], [1.0, 0.0, 0.0]);
            assert_eq!(bias[a][..3], [0.0, -1.0, 0.0]);
        }
    }
}
