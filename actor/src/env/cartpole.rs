//! `CartPole-v1`: Gymnasium's `CartPoleEnv` (Euler integrator, default reward) under a
//! 500-step `TimeLimit`.
//!
//! State `(x, x_dot, theta, theta_dot)` in float64; the observation is the state cast to
//! float32. Reward 1.0 on every step including the terminating one (and 0.0 on steps taken
//! after termination, as Gymnasium does). Terminates when `|x| > 2.4` or
//! `|theta| > 12°`.

use rand::rngs::StdRng;
use rand::Rng;

use super::{
    assert_obs_len, check_obs, check_state, discrete_action, Env, EnvError, EnvSpec, StepResult,
};

/// Gymnasium ID.
pub const ID: &str = "CartPole-v1";
/// `TimeLimit` of `CartPole-v1`.
pub const MAX_EPISODE_STEPS: usize = 500;

const GRAVITY: f64 = 9.8;
const MASSCART: f64 = 1.0;
const MASSPOLE: f64 = 0.1;
const TOTAL_MASS: f64 = MASSPOLE + MASSCART;
/// Half the pole's length.
const LENGTH: f64 = 0.5;
const POLEMASS_LENGTH: f64 = MASSPOLE * LENGTH;
const FORCE_MAG: f64 = 10.0;
const TAU: f64 = 0.02;
/// `12 * 2 * math.pi / 360`, evaluated in the same order.
pub const THETA_THRESHOLD_RADIANS: f64 = 12.0 * 2.0 * std::f64::consts::PI / 360.0;
/// The cart position beyond which the episode terminates.
pub const X_THRESHOLD: f64 = 2.4;
/// `reset` draws every state component uniformly from `[-RESET_BOUND, RESET_BOUND)`.
pub const RESET_BOUND: f64 = 0.05;

/// The `CartPole-v1` spec.
pub fn spec() -> EnvSpec {
    super::registered_spec(ID)
}

/// One `CartPole-v1` instance.
#[derive(Debug, Clone)]
pub struct CartPole {
    spec: EnvSpec,
    state: [f64; 4],
    elapsed: usize,
    /// Gymnasium's `steps_beyond_terminated` (`None` until the first terminating step).
    steps_beyond_terminated: Option<usize>,
    needs_reset: bool,
}

impl Default for CartPole {
    fn default() -> Self {
        Self::new()
    }
}

impl CartPole {
    /// A new instance; call `reset` or `set_state` before stepping.
    pub fn new() -> Self {
        Self {
            spec: spec(),
            state: [0.0; 4],
            elapsed: 0,
            steps_beyond_terminated: None,
            needs_reset: true,
        }
    }

    #[inline]
    fn write_obs(&self, obs: &mut [f32]) {
        for (o, &s) in obs.iter_mut().zip(&self.state) {
            *o = s as f32;
        }
    }

    #[inline]
    fn restart(&mut self, state: [f64; 4], obs: &mut [f32]) {
        self.state = state;
        self.elapsed = 0;
        self.steps_beyond_terminated = None;
        self.needs_reset = false;
        self.write_obs(obs);
    }
}

impl Env for CartPole {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut StdRng, obs: &mut [f32]) {
        assert_obs_len(&self.spec, obs);
        let mut s = [0.0; 4];
        for v in &mut s {
            *v = rng.gen_range(-RESET_BOUND..RESET_BOUND);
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
        let beyond = self.steps_beyond_terminated.map_or(-1.0, |n| n as f64);
        s.extend_from_slice(&[
            self.elapsed as f64,
            f64::from(u8::from(self.needs_reset)),
            beyond,
        ]);
        s
    }

    fn restore(&mut self, snap: &[f64]) -> Result<(), EnvError> {
        super::check_snapshot(&self.spec, snap, 3)?;
        self.state = [snap[0], snap[1], snap[2], snap[3]];
        self.elapsed = snap[4] as usize;
        self.needs_reset = snap[5] != 0.0;
        self.steps_beyond_terminated = (snap[6] >= 0.0).then_some(snap[6] as usize);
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
        let a = discrete_action(ID, action, 2)?;
        check_obs(&self.spec, obs)?;

        let [mut x, mut x_dot, mut theta, mut theta_dot] = self.state;
        let force = if a == 1 { FORCE_MAG } else { -FORCE_MAG };
        let costheta = theta.cos();
        let sintheta = theta.sin();
        // Same operations, order and precision as gymnasium/envs/classic_control/cartpole.py
        // (np.square is a plain multiplication).
        let temp = (force + POLEMASS_LENGTH * (theta_dot * theta_dot) * sintheta) / TOTAL_MASS;
        let thetaacc = (GRAVITY * sintheta - costheta * temp)
            / (LENGTH * (4.0 / 3.0 - MASSPOLE * (costheta * costheta) / TOTAL_MASS));
        let xacc = temp - POLEMASS_LENGTH * thetaacc * costheta / TOTAL_MASS;
        x += TAU * x_dot;
        x_dot += TAU * xacc;
        theta += TAU * theta_dot;
        theta_dot += TAU * thetaacc;
        self.state = [x, x_dot, theta, theta_dot];

        // Written as Gymnasium does: a NaN state does not terminate (`contains` would).
        #[allow(clippy::manual_range_contains)]
        let terminated = x < -X_THRESHOLD
            || x > X_THRESHOLD
            || theta < -THETA_THRESHOLD_RADIANS
            || theta > THETA_THRESHOLD_RADIANS;
        let reward = if !terminated {
            1.0
        } else if let Some(n) = self.steps_beyond_terminated.as_mut() {
            // Stepping after termination: undefined behaviour in Gymnasium, reward 0.
            *n += 1;
            0.0
        } else {
            self.steps_beyond_terminated = Some(0);
            1.0
        };
        self.elapsed += 1;
        self.write_obs(obs);
        Ok(StepResult {
            reward,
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
        let report = check_reference(include_str!("../../tests/data/gym/cartpole.json"));
        assert_eq!(report.env_id, ID);
        assert!(report.trajectories >= 8, "{report:?}");
        assert!(report.terminated_and_truncated, "{report:?}");
    }

    #[test]
    fn reset_draws_within_bounds() {
        let mut env = CartPole::new();
        let mut rng = StdRng::seed_from_u64(7);
        let mut obs = [0.0f32; 4];
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        for _ in 0..2000 {
            env.reset(&mut rng, &mut obs);
            for (&s, &o) in env.state().iter().zip(&obs) {
                assert!((-RESET_BOUND..RESET_BOUND).contains(&s), "{s}");
                assert_eq!(o, s as f32);
                lo = lo.min(s);
                hi = hi.max(s);
            }
        }
        assert!(lo < -0.049 && hi > 0.049, "{lo} {hi}");
    }

    #[test]
    fn invalid_actions_are_rejected() {
        let mut env = CartPole::new();
        let mut obs = [0.0f32; 4];
        env.set_state(&[0.0; 4], &mut obs).unwrap();
        for bad in [[2.0], [-1.0], [0.5], [f32::NAN]] {
            let err = env.step(&bad, &mut obs).unwrap_err();
            assert!(
                matches!(err, EnvError::InvalidAction { env: ID, .. }),
                "{err}"
            );
        }
        assert!(env.step(&[0.0, 1.0], &mut obs).is_err());
        // The failed steps changed nothing.
        assert_eq!(env.state(), vec![0.0; 4]);
        assert!(env.step(&[1.0], &mut obs).is_ok());
    }

    #[test]
    fn reward_after_termination_is_zero_and_reset_clears_it() {
        let mut env = CartPole::new();
        let mut obs = [0.0f32; 4];
        env.set_state(&[0.0, 0.0, 0.2, 1.0], &mut obs).unwrap();
        let r = env.step(&[1.0], &mut obs).unwrap();
        assert!(r.terminated);
        assert_eq!(r.reward, 1.0);
        let r = env.step(&[1.0], &mut obs).unwrap();
        assert!(r.terminated);
        assert_eq!(r.reward, 0.0);
        env.set_state(&[0.0, 0.0, 0.2, 1.0], &mut obs).unwrap();
        assert_eq!(env.step(&[1.0], &mut obs).unwrap().reward, 1.0);
    }

    #[test]
    fn truncates_at_500_and_stays_truncated() {
        let mut env = CartPole::new();
        let mut obs = [0.0f32; 4];
        // Far outside the thresholds: every step terminates, truncation still counts steps.
        env.set_state(&[0.0, 0.0, 1.0, 0.0], &mut obs).unwrap();
        for step in 1..=501 {
            let r = env.step(&[0.0], &mut obs).unwrap();
            assert!(r.terminated);
            assert_eq!(r.truncated, step >= 500, "step {step}");
        }
    }
}
