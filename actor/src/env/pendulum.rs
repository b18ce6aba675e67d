//! `Pendulum-v1`: Gymnasium's `PendulumEnv` (`g = 10`) under a 200-step `TimeLimit`.
//!
//! State `(theta, theta_dot)` in float64; observation `[cos θ, sin θ, θ̇]` in float32. The
//! action is one float32 torque, clipped to `[-2, 2]`. Reward
//! `-(angle_normalize(θ)² + 0.1 θ̇² + 0.001 u²)` from the state *before* the step. Never
//! terminates; truncated after 200 steps.
//!
//! Gymnasium passes the torque as a float32 array, and under numpy 2's promotion rules
//! (NEP 50) every operation between it and a Python float stays float32: `u ** 2`,
//! `0.001 * u**2` and `3.0 * u` are float32 and only widen to float64 when they meet a
//! float64 term. This implementation does the same operations in the same precision.

use std::f64::consts::PI;

use rand::rngs::StdRng;
use rand::Rng;

use super::{
    assert_obs_len, check_obs, check_state, np_square_pow, np_square_powf, Env, EnvError, EnvSpec,
    StepResult,
};

/// Gymnasium ID.
pub const ID: &str = "Pendulum-v1";
/// `TimeLimit` of `Pendulum-v1`.
pub const MAX_EPISODE_STEPS: usize = 200;

/// `|theta_dot|` is clipped to this after every step.
pub const MAX_SPEED: f64 = 8.0;
/// The torque is clipped to `[-MAX_TORQUE, MAX_TORQUE]`.
pub const MAX_TORQUE: f32 = 2.0;
const DT: f64 = 0.05;
const G: f64 = 10.0;
const M: f64 = 1.0;
const L: f64 = 1.0;
/// `reset` draws `theta` from `[-pi, pi)` and `theta_dot` from `[-RESET_SPEED, RESET_SPEED)`.
pub const RESET_SPEED: f64 = 1.0;

/// The `Pendulum-v1` spec.
pub fn spec() -> EnvSpec {
    super::registered_spec(ID)
}

/// Python's (and numpy's) float `a % b`: `fmod`, shifted to take the sign of `b`.
#[inline(always)]
fn py_mod(a: f64, b: f64) -> f64 {
    let m = a % b;
    if m != 0.0 {
        if (b < 0.0) != (m < 0.0) {
            m + b
        } else {
            m
        }
    } else {
        0.0f64.copysign(b)
    }
}

/// Gymnasium's `angle_normalize`: `((x + pi) % (2 * pi)) - pi`.
#[inline(always)]
fn angle_normalize(x: f64) -> f64 {
    py_mod(x + PI, 2.0 * PI) - PI
}

/// One `Pendulum-v1` instance.
#[derive(Debug, Clone)]
pub struct Pendulum {
    spec: EnvSpec,
    state: [f64; 2],
    elapsed: usize,
    needs_reset: bool,
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new()
    }
}

impl Pendulum {
    /// A new instance; call `reset` or `set_state` before stepping.
    pub fn new() -> Self {
        Self {
            spec: spec(),
            state: [0.0; 2],
            elapsed: 0,
            needs_reset: true,
        }
    }

    #[inline]
    fn write_obs(&self, obs: &mut [f32]) {
        let [th, thdot] = self.state;
        obs[0] = th.cos() as f32;
        obs[1] = th.sin() as f32;
        obs[2] = thdot as f32;
    }

    #[inline]
    fn restart(&mut self, state: [f64; 2], obs: &mut [f32]) {
        self.state = state;
        self.elapsed = 0;
        self.needs_reset = false;
        self.write_obs(obs);
    }
}

impl Env for Pendulum {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut StdRng, obs: &mut [f32]) {
        assert_obs_len(&self.spec, obs);
        let th = rng.gen_range(-PI..PI);
        let thdot = rng.gen_range(-RESET_SPEED..RESET_SPEED);
        self.restart([th, thdot], obs);
    }

    fn set_state(&mut self, state: &[f64], obs: &mut [f32]) -> Result<(), EnvError> {
        check_state(&self.spec, state, obs)?;
        self.restart([state[0], state[1]], obs);
        Ok(())
    }

    fn snapshot(&self) -> Vec<f64> {
        let mut s = self.state.to_vec();
        s.extend_from_slice(&[self.elapsed as f64, f64::from(u8::from(self.needs_reset))]);
        s
    }

    fn restore(&mut self, snap: &[f64]) -> Result<(), EnvError> {
        super::check_snapshot(&self.spec, snap, 2)?;
        self.state = [snap[0], snap[1]];
        self.elapsed = snap[2] as usize;
        self.needs_reset = snap[3] != 0.0;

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
        let u = match *action {
            [u] if !u.is_nan() => u,
            [_] => {
                return Err(EnvError::InvalidAction {
                    env: ID,
                    reason: "torque is NaN".to_string(),
                })
            }
            _ => {
                return Err(EnvError::InvalidAction {
                    env: ID,
                    reason: format!("expected 1 torque value, got {}", action.len()),
                })
            }
        };
        check_obs(&self.spec, obs)?;

        let [th, thdot] = self.state;
        // np.clip(u, -2.0, 2.0)[0]: float32.
        let u = u.clamp(-MAX_TORQUE, MAX_TORQUE);
        // costs = angle_normalize(th) ** 2 + 0.1 * thdot**2 + 0.001 * (u**2)
        // The last term is float32 (u**2 is powf, 0.001 becomes float32 under NEP 50).
        let costs = np_square_pow(angle_normalize(th))
            + 0.1 * np_square_pow(thdot)
            + f64::from(0.001f32 * np_square_powf(u));
        // newthdot = thdot + (3 * g / (2 * l) * np.sin(th) + 3.0 / (m * l**2) * u) * dt
        // `3.0 / (m * l**2) * u` is float32.
        let torque_term = (3.0 / (M * L * L)) as f32 * u;
        let newthdot = thdot + (3.0 * G / (2.0 * L) * th.sin() + f64::from(torque_term)) * DT;
        let newthdot = newthdot.clamp(-MAX_SPEED, MAX_SPEED);
        let newth = th + newthdot * DT;
        self.state = [newth, newthdot];
        self.elapsed += 1;
        self.write_obs(obs);
        Ok(StepResult {
            reward: -costs,
            terminated: false,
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
        let report = check_reference(include_str!("../../tests/data/gym/pendulum.json"));
        assert_eq!(report.env_id, ID);
        assert!(report.trajectories >= 4, "{report:?}");
        assert!(report.truncated, "{report:?}");
        // The speed limit is reached exactly in the reference.
        assert_eq!(report.max_abs_obs[2], MAX_SPEED, "{report:?}");
    }

    #[test]
    fn angle_normalize_is_python_modulo() {
        assert_eq!(angle_normalize(0.0), 0.0);
        assert_eq!(angle_normalize(PI), -PI);
        assert!((angle_normalize(-10.0) - (-10.0 + 4.0 * PI)).abs() < 1e-12);
        assert!((angle_normalize(7.0) - (7.0 - 2.0 * PI)).abs() < 1e-12);
        assert_eq!(py_mod(-1.0, 3.0), 2.0);
        assert_eq!(py_mod(1.0, -3.0), -2.0);
        assert!(py_mod(-3.0, 3.0) == 0.0 && py_mod(-3.0, 3.0).is_sign_positive());
    }

    #[test]
    fn torque_is_clipped() {
        let mut a = Pendulum::new();
        let mut b = Pendulum::new();
        let (mut oa, mut ob) = ([0.0f32; 3], [0.0f32; 3]);
        for (big, clipped) in [(5.0, 2.0), (-1e30, -2.0), (f32::INFINITY, 2.0)] {
            a.set_state(&[0.4, -0.3], &mut oa).unwrap();
            b.set_state(&[0.4, -0.3], &mut ob).unwrap();
            let ra = a.step(&[big], &mut oa).unwrap();
            let rb = b.step(&[clipped], &mut ob).unwrap();
            assert_eq!(ra, rb);
            assert_eq!(oa, ob);
        }
    }

    #[test]
    fn invalid_actions_are_rejected() {
        let mut env = Pendulum::new();
        let mut obs = [0.0f32; 3];
        env.set_state(&[0.0, 0.0], &mut obs).unwrap();
        assert!(matches!(
            env.step(&[f32::NAN], &mut obs),
            Err(EnvError::InvalidAction { env: ID, .. })
        ));
        assert!(env.step(&[], &mut obs).is_err());
        assert!(env.step(&[0.0, 0.0], &mut obs).is_err());
    }

    #[test]
    fn reset_draws_within_bounds() {
        let mut env = Pendulum::new();
        let mut rng = StdRng::seed_from_u64(3);
        let mut obs = [0.0f32; 3];
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        for _ in 0..2000 {
            env.reset(&mut rng, &mut obs);
            let s = env.state();
            assert!((-PI..PI).contains(&s[0]), "{s:?}");
            assert!((-RESET_SPEED..RESET_SPEED).contains(&s[1]), "{s:?}");
            assert_eq!(obs, [s[0].cos() as f32, s[0].sin() as f32, s[1] as f32]);
            lo = lo.min(s[0]);
            hi = hi.max(s[0]);
        }
        assert!(lo < -3.0 && hi > 3.0, "{lo} {hi}");
    }

    #[test]
    fn truncates_at_200_never_terminates() {
        let mut env = Pendulum::new();
        let mut obs = [0.0f32; 3];
        env.set_state(&[PI, 0.0], &mut obs).unwrap();
        for step in 1..=MAX_EPISODE_STEPS + 1 {
            let r = env.step(&[0.0], &mut obs).unwrap();
            assert!(!r.terminated);
            assert_eq!(r.truncated, step >= MAX_EPISODE_STEPS);
        }
    }
}
