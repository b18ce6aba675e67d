//! A stand-in with another environment's shapes and no physics, for benchmarks that measure
//! everything but the environment: the learner's ceiling (`dail bench --only learner/ceiling`,
//! `[actor] synthetic_env`).
//!
//! It has the spec of the environment it stands in for (observation length, action space,
//! time limit), so rows, fragments and updates are the real ones. Observations are
//! pseudo-random (a xorshift stream seeded at reset, values in [−1, 1)), the reward is 0, an
//! episode never terminates and is truncated at the time limit. A step costs a few ns per
//! observation entry.

use rand::rngs::StdRng;
use rand::Rng;

use super::{assert_obs_len, Env, EnvError, EnvSpec, StepResult};

/// The synthetic stand-in for one environment.
#[derive(Debug, Clone)]
pub struct Synthetic {
    spec: EnvSpec,
    state: u64,
    elapsed: usize,
    needs_reset: bool,
}

impl Synthetic {
    /// A stand-in with `spec`'s shapes; call `reset` before stepping.
    pub fn new(spec: EnvSpec) -> Self {
        Self {
            spec,
            state: 1,
            elapsed: 0,
            needs_reset: true,
        }
    }

    fn fill(&mut self, obs: &mut [f32]) {
        for o in obs {
            // xorshift64 (Marsaglia 2003).
            self.state ^= self.state << 13;
            self.state ^= self.state >> 7;
            self.state ^= self.state << 17;
            *o = (self.state >> 40) as f32 / (1u64 << 23) as f32 - 1.0;
        }
    }
}

impl Env for Synthetic {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut StdRng, obs: &mut [f32]) {
        assert_obs_len(&self.spec, obs);
        self.state = rng.gen::<u64>() | 1;
        self.elapsed = 0;
        self.needs_reset = false;
        self.fill(obs);
    }

    fn set_state(&mut self, _state: &[f64], _obs: &mut [f32]) -> Result<(), EnvError> {
        Err(EnvError::BadState {
            env: self.spec.id,
            msg: "the synthetic stand-in has no physical state".into(),
        })
    }

    fn state(&self) -> Vec<f64> {
        Vec::new()
    }

    fn snapshot(&self) -> Vec<f64> {
        // Both fit a f64 exactly: the stream state as two 32-bit halves.
        vec![
            (self.state >> 32) as f64,
            (self.state & 0xffff_ffff) as f64,
            self.elapsed as f64,
            f64::from(u8::from(self.needs_reset)),
        ]
    }

    fn restore(&mut self, snapshot: &[f64]) -> Result<(), EnvError> {
        let &[hi, lo, elapsed, needs_reset] = snapshot else {
            return Err(EnvError::BadState {
                env: self.spec.id,
                msg: format!("snapshot of {} values (expected 4)", snapshot.len()),
            });
        };
        self.state = ((hi as u64) << 32) | lo as u64;
        self.elapsed = elapsed as usize;
        self.needs_reset = needs_reset != 0.0;
        Ok(())
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepResult, EnvError> {
        assert_obs_len(&self.spec, obs);
        if self.needs_reset {
            return Err(EnvError::ResetNeeded { env: self.spec.id });
        }
        if action.len() != self.spec.action_space.dim() {
            return Err(EnvError::InvalidAction {
                env: self.spec.id,
                reason: format!(
                    "{} values (expected {})",
                    action.len(),
                    self.spec.action_space.dim()
                ),
            });
        }
        self.elapsed += 1;
        self.fill(obs);
        Ok(StepResult {
            reward: 0.0,
            terminated: false,
            truncated: self.elapsed >= self.spec.max_episode_steps,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn has_the_shapes_of_the_env_it_stands_in_for_and_its_time_limit() {
        let spec = crate::env::env_spec("AdroitHandDoor-v1").unwrap();
        let mut env = Synthetic::new(spec.clone());
        let mut obs = vec![0.0; spec.obs_dim];
        let act = vec![0.0; spec.action_space.dim()];
        assert!(matches!(
            env.step(&act, &mut obs),
            Err(EnvError::ResetNeeded { .. })
        ));
        env.reset(&mut StdRng::seed_from_u64(0), &mut obs);
        let first = obs.clone();
        assert!(obs.iter().all(|o| (-1.0..1.0).contains(o)), "{obs:?}");
        let snap = env.snapshot();
        let mut steps = 0;
        loop {
            let r = env.step(&act, &mut obs).unwrap();
            steps += 1;
            assert!(!r.terminated && r.reward == 0.0);
            if r.truncated {
                break;
            }
        }
        assert_eq!(steps, spec.max_episode_steps);
        assert_ne!(obs, first);
        // A restored snapshot replays the same stream.
        let mut twin = Synthetic::new(spec.clone());
        twin.restore(&snap).unwrap();
        env.restore(&snap).unwrap();
        let (mut a, mut b) = (obs.clone(), obs.clone());
        env.step(&act, &mut a).unwrap();
        twin.step(&act, &mut b).unwrap();
        assert_eq!(a, b);
        assert!(
            env.step(&[0.0], &mut a).is_err(),
            "wrong action length accepted"
        );
    }
}
