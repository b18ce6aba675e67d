//! `Acrobot-v1`: Gymnasium's `AcrobotEnv` ("book" dynamics, Gymnasium's one-step `rk4`,
//! no torque noise) under a 500-step `TimeLimit`.
//!
//! State `(theta1, theta2, dtheta1, dtheta2)` in float64; observation
//! `[cos θ1, sin θ1, cos θ2, sin θ2, θ̇1, θ̇2]` in float32. Actions `{0, 1, 2}` apply torque
//! `{-1, 0, +1}` to the second joint. After each step the angles are wrapped into `[-π, π]`
//! and the velocities bounded to `±4π` / `±9π`. Reward -1 per step, 0 on the step that
//! reaches the goal (`-cos θ1 - cos(θ2 + θ1) > 1`), which terminates.

use std::f64::consts::PI;

use rand::rngs::StdRng;
use rand::Rng;

use super::{
    assert_obs_len, check_obs, check_state, discrete_action, np_square_pow, Env, EnvError, EnvSpec,
    StepResult,
};

/// Gymnasium ID.
pub const ID: &str = "Acrobot-v1";
/// `TimeLimit` of `Acrobot-v1`.
pub const MAX_EPISODE_STEPS: usize = 500;

/// Integration time step [s].
const DT: f64 = 0.2;
const LINK_LENGTH_1: f64 = 1.0;
const LINK_MASS_1: f64 = 1.0;
const LINK_MASS_2: f64 = 1.0;
const LINK_COM_POS_1: f64 = 0.5;
const LINK_COM_POS_2: f64 = 0.5;
const LINK_MOI: f64 = 1.0;
const G: f64 = 9.8;
/// Bound on `dtheta1`: `4 * pi`.
pub const MAX_VEL_1: f64 = 4.0 * PI;
/// Bound on `dtheta2`: `9 * pi`.
pub const MAX_VEL_2: f64 = 9.0 * PI;
/// Torque of each action.
const AVAIL_TORQUE: [f64; 3] = [-1.0, 0.0, 1.0];
/// `reset` draws every state component uniformly from `[-RESET_BOUND, RESET_BOUND)` and
/// rounds it to float32 (Gymnasium's `.astype(np.float32)`).
pub const RESET_BOUND: f64 = 0.1;

/// The `Acrobot-v1` spec.
pub fn spec() -> EnvSpec {
    super::registered_spec(ID)
}

/// One `Acrobot-v1` instance.
#[derive(Debug, Clone)]
pub struct Acrobot {
    spec: EnvSpec,
    state: [f64; 4],
    elapsed: usize,
    needs_reset: bool,
}

impl Default for Acrobot {
    fn default() -> Self {
        Self::new()
    }
}

/// `AcrobotEnv._dsdt` with `book_or_nips == "book"`: the time derivative of
/// `(theta1, theta2, dtheta1, dtheta2, torque)`. Operation order and the numpy `** 2`
/// (libm `pow`) are kept exactly; Python's constant powers (`lc1**2`, ...) are exact.
#[inline(always)]
fn dsdt(s: &[f64; 5]) -> [f64; 5] {
    let m1 = LINK_MASS_1;
    let m2 = LINK_MASS_2;
    let l1 = LINK_LENGTH_1;
    let lc1 = LINK_COM_POS_1;
    let lc2 = LINK_COM_POS_2;
    let i1 = LINK_MOI;
    let i2 = LINK_MOI;
    let g = G;
    let a = s[4];
    let theta1 = s[0];
    let theta2 = s[1];
    let dtheta1 = s[2];
    let dtheta2 = s[3];
    let (lc1_sq, l1_sq, lc2_sq) = (lc1 * lc1, l1 * l1, lc2 * lc2);
    let cos_theta2 = theta2.cos();
    let sin_theta2 = theta2.sin();
    let d1 = m1 * lc1_sq + m2 * (l1_sq + lc2_sq + 2.0 * l1 * lc2 * cos_theta2) + i1 + i2;
    let d2 = m2 * (lc2_sq + l1 * lc2 * cos_theta2) + i2;
    let phi2 = m2 * lc2 * g * (theta1 + theta2 - PI / 2.0).cos();
    let phi1 = -m2 * l1 * lc2 * np_square_pow(dtheta2) * sin_theta2
        - 2.0 * m2 * l1 * lc2 * dtheta2 * dtheta1 * sin_theta2
        + (m1 * lc1 + m2 * l1) * g * (theta1 - PI / 2.0).cos()
        + phi2;
    let ddtheta2 =
        (a + d2 / d1 * phi1 - m2 * l1 * lc2 * np_square_pow(dtheta1) * sin_theta2 - phi2)
            / (m2 * lc2_sq + i2 - np_square_pow(d2) / d1);
    let ddtheta1 = -(d2 * ddtheta2 + phi1) / d1;
    [dtheta1, dtheta2, ddtheta1, ddtheta2, 0.0]
}

/// Gymnasium's `rk4(derivs, y0, [0, dt])`: one classic Runge-Kutta step, returning the first
/// four components.
#[inline(always)]
fn rk4(y0: &[f64; 5]) -> [f64; 4] {
    let dt = DT - 0.0;
    let dt2 = dt / 2.0;
    let axpy = |h: f64, k: &[f64; 5]| -> [f64; 5] { std::array::from_fn(|i| y0[i] + h * k[i]) };
    let k1 = dsdt(y0);
    let k2 = dsdt(&axpy(dt2, &k1));
    let k3 = dsdt(&axpy(dt2, &k2));
    let k4 = dsdt(&axpy(dt, &k3));
    let c = dt / 6.0;
    std::array::from_fn(|i| y0[i] + c * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
}

/// Gymnasium's `wrap(x, m, M)`: shifts `x` by multiples of `M - m` into `[m, M]`.
#[inline(always)]
fn wrap(mut x: f64, m: f64, big_m: f64) -> f64 {
    let diff = big_m - m;
    while x > big_m {
        x -= diff;
    }
    while x < m {
        x += diff;
    }
    x
}

/// Gymnasium's `bound(x, m, M)`: `min(max(x, m), M)` with Python's builtins.
#[inline(always)]
fn bound(x: f64, m: f64, big_m: f64) -> f64 {
    let lo = if m > x { m } else { x };
    if big_m < lo {
        big_m
    } else {
        lo
    }
}

impl Acrobot {
    /// A new instance; call `reset` or `set_state` before stepping.
    pub fn new() -> Self {
        Self {
            spec: spec(),
            state: [0.0; 4],
            elapsed: 0,
            needs_reset: true,
        }
    }

    /// Writes `_get_ob()` of the current state; returns `cos(theta1)` for the terminal test.
    #[inline]
    fn write_obs(&self, obs: &mut [f32]) -> f64 {
        let [t1, t2, d1, d2] = self.state;
        let (sin1, cos1) = t1.sin_cos();
        let (sin2, cos2) = t2.sin_cos();
        let ob = [cos1, sin1, cos2, sin2, d1, d2];
        for (o, v) in obs.iter_mut().zip(ob) {
            *o = v as f32;
        }
        cos1
    }

    #[inline]
    fn restart(&mut self, state: [f64; 4], obs: &mut [f32]) {
        self.state = state;
        self.elapsed = 0;
        self.needs_reset = false;
        self.write_obs(obs);
    }
}

impl Env for Acrobot {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut StdRng, obs: &mut [f32]) {
        assert_obs_len(&self.spec, obs);
        let mut s = [0.0; 4];
        for v in &mut s {
            *v = f64::from(rng.gen_range(-RESET_BOUND..RESET_BOUND) as f32);
        }
        self.restart(s, obs);
    }

    fn set_state(&mut self, state: &[f64], obs: &mut [f32]) -> Result<(), EnvError> {
        check_state(&self.spec, state, obs)?;
        self.restart([state[0], state[1], state[2], state[3]], obs);
        Ok(())
    }

    fn snapshot(&self) -> Vec<f64> {
        let mut s = self.state.to_vec();
        s.extend_from_slice(&[self.elapsed as f64, f64::from(u8::from(self.needs_reset))]);
        s
    }

    fn restore(&mut self, snap: &[f64]) -> Result<(), EnvError> {
        super::check_snapshot(&self.spec, snap, 2)?;
        self.state = [snap[0], snap[1], snap[2], snap[3]];
        self.elapsed = snap[4] as usize;
        self.needs_reset = snap[5] != 0.0;

        Ok(())
    }

    fn state(&self) -> Vec<f64> {
        self.state.to_vec()
    }

    #[inline]
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepResult, EnvError> {
        if self.needs_reset {
            return Err(EnvError::ResetNeeded { env: ID });
        }
        let a = discrete_action(ID, action, 3)?;
        check_obs(&self.spec, obs)?;

        let [t1, t2, d1, d2] = self.state;
        let ns = rk4(&[t1, t2, d1, d2, AVAIL_TORQUE[a]]);
        let s = [
            wrap(ns[0], -PI, PI),
            wrap(ns[1], -PI, PI),
            bound(ns[2], -MAX_VEL_1, MAX_VEL_1),
            bound(ns[3], -MAX_VEL_2, MAX_VEL_2),
        ];
        self.state = s;
        let cos_theta1 = self.write_obs(obs);
        // _terminal(): -cos(s[0]) - cos(s[1] + s[0]) > 1.0
        let terminated = -cos_theta1 - (s[1] + s[0]).cos() > 1.0;
        self.elapsed += 1;
        Ok(StepResult {
            reward: if terminated { 0.0 } else { -1.0 },
            terminated,
            truncated: self.elapsed >= MAX_EPISODE_STEPS,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::super::replay::reference::check_reference;
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn matches_gymnasium_reference() {
        let report = check_reference(include_str!("../../tests/data/gym/acrobot.json"));
        assert_eq!(report.env_id, ID);
        assert!(report.trajectories >= 5, "{report:?}");
        assert!(report.reached_goal && report.truncated, "{report:?}");
        // Reference steps hit both velocity bounds exactly (bound() is exercised).
        assert_eq!(
            report.max_abs_obs[4],
            f64::from(MAX_VEL_1 as f32),
            "{report:?}"
        );
        assert_eq!(
            report.max_abs_obs[5],
            f64::from(MAX_VEL_2 as f32),
            "{report:?}"
        );
    }

    #[test]
    fn wrap_and_bound_match_gymnasium() {
        let w = wrap(3.0 * PI, -PI, PI);
        assert!((-PI..=PI).contains(&w) && (w - PI).abs() < 1e-12, "{w}");
        assert_eq!(wrap(PI, -PI, PI), PI);
        assert_eq!(wrap(-PI, -PI, PI), -PI);
        assert_eq!(wrap(-4.0, -PI, PI), -4.0 + 2.0 * PI);
        assert_eq!(bound(50.0, -MAX_VEL_2, MAX_VEL_2), MAX_VEL_2);
        assert_eq!(bound(-50.0, -MAX_VEL_2, MAX_VEL_2), -MAX_VEL_2);
        assert_eq!(bound(1.5, -2.0, 2.0), 1.5);
    }

    #[test]
    fn reset_draws_within_bounds() {
        let mut env = Acrobot::new();
        let mut rng = StdRng::seed_from_u64(11);
        let mut obs = [0.0f32; 6];
        // Gymnasium rounds the uniform draw to float32, which can land on 0.1f32 itself.
        let limit = f64::from(RESET_BOUND as f32);
        for _ in 0..2000 {
            env.reset(&mut rng, &mut obs);
            let s = env.state();
            for &v in &s {
                assert!((-limit..=limit).contains(&v), "{v}");
                assert_eq!(v, f64::from(v as f32), "state is float32-valued");
            }
            assert_eq!(obs[0], s[0].cos() as f32);
            assert_eq!(obs[5], s[3] as f32);
        }
    }

    #[test]
    fn invalid_actions_are_rejected() {
        let mut env = Acrobot::new();
        let mut obs = [0.0f32; 6];
        env.set_state(&[0.0; 4], &mut obs).unwrap();
        for bad in [[3.0], [-1.0], [1.5], [f32::NAN], [f32::INFINITY]] {
            let err = env.step(&bad, &mut obs).unwrap_err();
            assert!(
                matches!(err, EnvError::InvalidAction { env: ID, .. }),
                "{err}"
            );
        }
        for ok in 0..3 {
            assert!(env.step(&[ok as f32], &mut obs).is_ok());
        }
    }

    #[test]
    fn reward_and_truncation() {
        let mut env = Acrobot::new();
        let mut obs = [0.0f32; 6];
        env.set_state(&[0.0; 4], &mut obs).unwrap();
        for step in 1..=MAX_EPISODE_STEPS {
            let r = env.step(&[1.0], &mut obs).unwrap();
            // Hanging at rest with no torque: stays down.
            assert_eq!((r.reward, r.terminated), (-1.0, false));
            assert_eq!(r.truncated, step == MAX_EPISODE_STEPS);
        }
        assert!(env.step(&[1.0], &mut obs).unwrap().truncated);
    }
}
