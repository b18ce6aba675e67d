//! A planning expert for dm_control's acrobot swing-up: predictive sampling (MuJoCo MPC's
//! planner of that name) on the expert domain's own simulator, with an LQR catch.
//!
//! TRPO on the env reward reaches a return of about 93 of 1000 on this task in its budget: its
//! tip touches the target on some steps but it never holds the arm up (issue 17's note), so an
//! acrobot → cart-pole imitation that follows its link angles cannot learn to stand the pole.
//! A user who has an acrobot simulator has a planner for it: this is that planner, and `dail
//! demos --env dmc-acrobot --scripted` records it under the same success rule as a trained
//! expert. It reads nothing but the observation: the state `(θ₁, θ₂, θ̇₁, θ̇₂)` is recovered
//! from it (up to `f32` rounding, [`state_of`]) and every candidate is rolled out in a copy of
//! the same env from that state.
//!
//! The model (`suite/acrobot.xml`): two 1 kg, 1 m capsules, the shoulder passive, the elbow
//! driven by a motor of gear 2 limited to ±2 N m, RK4 at 0.01 s. `θ = 0` is upright.
//!
//! Each control step:
//! 1. The previous best plan ([`HORIZON`] actions), shifted by one step, is the nominal; the
//!    **LQR candidate** plays the balancing feedback `−K x` from the start.
//! 2. [`SAMPLES`] − 2 candidates add Gaussian noise (std [`NOISE`]) to the nominal, drawn at
//!    knots every [`KNOT_EVERY`] steps and interpolated linearly between them; each action is
//!    clipped to [−1, 1].
//! 3. Each candidate is rolled out for [`HORIZON`] steps. Once its state is where the feedback
//!    does not saturate (`|K x| ≤ 1`), it switches to the feedback for the rest of the
//!    horizon: a plan only has to bring the arm into the catch's reach. Its cost is the sum
//!    over the steps of the tip's distance from the target (m), [`ENERGY_WEIGHT`] × the
//!    mechanical energy's distance from resting upright's ([`energy_gap`], in metres of
//!    height: without it the plans settle into swinging folded, 1.7 m from the target) and
//!    [`VELOCITY_WEIGHT`] × (θ̇₁² + θ̇₂²) × the env's reward (a velocity penalty only near the
//!    target: stop there, not elsewhere).
//! 4. The cheapest candidate's actions (as played, feedback included) become the plan; its
//!    first action is played.
//!
//! `K` is the infinite-horizon discrete LQR gain ([`LQR_Q`], [`LQR_R`]) of the env's own
//! one-step dynamics, linearised about resting upright by central differences. Its reach is
//! small (the motor is a fifth of what gravity can exert on the lower link, and the gain of
//! about 200 per radian saturates it at 0.005 rad), which is why the planner aims for it.
//!
//! The noise is drawn serially from the planner's own stream, and the rollouts are split into
//! [`CHUNKS`] fixed chunks, one env copy each: the actions are the same for any thread count.
//! The plan carries over from one episode to the next as the first nominal (one candidate of
//! [`SAMPLES`]).
//!
//! Cost: [`SAMPLES`] × [`HORIZON`] env steps per control step, about 22 s per 1000-step
//! episode on 2 cores (release build).

use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use crate::env::dmc::acrobot::ID;
use crate::env::{make_env, Env, EnvError};

/// Planning horizon (env steps of 0.01 s).
pub const HORIZON: usize = 150;
/// Candidates per control step (the nominal and the LQR candidate included).
pub const SAMPLES: usize = 48;
/// Spacing of the noise knots (env steps).
pub const KNOT_EVERY: usize = 10;
/// Standard deviation of the noise added to the nominal (action units; the range is [−1, 1]).
pub const NOISE: f64 = 0.5;
/// Weight of the energy gap (per metre of height).
pub const ENERGY_WEIGHT: f64 = 5.0;
/// Weight of the squared joint velocities, scaled by the env's reward (m s² / rad²).
pub const VELOCITY_WEIGHT: f64 = 0.05;
/// State weights of the LQR (θ₁, θ₂, θ̇₁, θ̇₂).
pub const LQR_Q: [f64; 4] = [10.0, 10.0, 1.0, 1.0];
/// Action weight of the LQR.
pub const LQR_R: f64 = 1.0;
/// Env copies the rollouts are split over (a fixed count: the results do not depend on it).
pub const CHUNKS: usize = 4;

/// The planner: its env copies, the LQR gain, the current plan and its noise stream.
pub struct AcrobotPlanner {
    envs: Vec<Box<dyn Env>>,
    gain: [f64; 4],
    plan: Vec<f32>,
    rng: StdRng,
}

impl std::fmt::Debug for AcrobotPlanner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AcrobotPlanner")
            .field("plan", &self.plan.len())
            .finish()
    }
}

/// The state `[θ₁, θ₂, θ̇₁, θ̇₂]` of an acrobot observation `[sin θ₁, sin(θ₁+θ₂), cos θ₁,
/// cos(θ₁+θ₂), θ̇₁, θ̇₂]` (the bodies' world-frame `xz`, `zz`, then qvel).
pub fn state_of(obs: &[f32]) -> [f64; 4] {
    let f = |i: usize| f64::from(obs[i]);
    let q1 = f(0).atan2(f(2));
    let q12 = f(1).atan2(f(3));
    let q2 =
        (q12 - q1 + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    [q1, q2, f(4), f(5)]
}

/// The tip's distance from the target (the target 2 m above the shoulder) in an observation.
pub fn tip_distance(obs: &[f32]) -> f64 {
    let x = f64::from(obs[0]) + f64::from(obs[1]);
    let z = f64::from(obs[2]) + f64::from(obs[3]);
    (x * x + (z - 2.0) * (z - 2.0)).sqrt()
}

/// Mechanical energy minus that of resting upright, over g (kg m; the links weigh 1 kg each):
/// both links 1 m long with their centres of mass at their middles and moments of inertia
/// 1/12 kg m² about them (thin rods: the capsules' own differ by about 1 %).
pub fn energy_gap(obs: &[f32]) -> f64 {
    let [q1, q2, w1, w2] = state_of(obs);
    let w12 = w1 + w2;
    let v1 = 0.25 * w1 * w1;
    let v2 = w1 * w1 + 0.25 * w12 * w12 + w1 * w12 * q2.cos();
    let ke = 0.5 * (v1 + v2) + 0.5 / 12.0 * (w1 * w1 + w12 * w12);
    ke / 9.81 + 1.5 * q1.cos() + 0.5 * (q1 + q2).cos() - 2.0
}

impl AcrobotPlanner {
    /// A planner with an all-zero plan, drawing its noise from `rng`.
    pub fn new(rng: StdRng) -> Result<Self, EnvError> {
        let mut envs: Vec<Box<dyn Env>> = (0..CHUNKS)
            .map(|_| make_env(ID))
            .collect::<Result<_, _>>()?;
        let gain = lqr_gain(envs[0].as_mut())?;
        Ok(Self {
            envs,
            gain,
            plan: vec![0.0; HORIZON],
            rng,
        })
    }

    /// Plans from `obs` (a `dm_control/acrobot-swingup-v0` observation) and returns the
    /// action to play.
    pub fn act(&mut self, obs: &[f32]) -> Result<f32, EnvError> {
        let state = state_of(obs);
        // The nominal: last step's plan, one step on.
        self.plan.rotate_left(1);
        self.plan[HORIZON - 1] = self.plan[HORIZON - 2];
        let knots = HORIZON.div_ceil(KNOT_EVERY) + 1;
        // An empty plan is the LQR candidate.
        let mut candidates = vec![vec![], self.plan.clone()];
        for _ in 2..SAMPLES {
            let noise: Vec<f64> = (0..knots)
                .map(|_| {
                    let z: f64 = StandardNormal.sample(&mut self.rng);
                    NOISE * z
                })
                .collect();
            let c = (0..HORIZON)
                .map(|t| {
                    let (k, frac) = (t / KNOT_EVERY, (t % KNOT_EVERY) as f64 / KNOT_EVERY as f64);
                    let n = noise[k] * (1.0 - frac) + noise[k + 1] * frac;
                    (f64::from(self.plan[t]) + n).clamp(-1.0, 1.0) as f32
                })
                .collect();
            candidates.push(c);
        }
        let gain = self.gain;
        let per = SAMPLES.div_ceil(CHUNKS);
        let costs: Vec<Result<Vec<Scored>, EnvError>> = self
            .envs
            .par_iter_mut()
            .zip(candidates.par_chunks(per))
            .map(|(env, chunk)| {
                chunk
                    .iter()
                    .map(|plan| rollout(env.as_mut(), &state, plan, &gain))
                    .collect()
            })
            .collect();
        let mut best = (f64::INFINITY, vec![]);
        for chunk in costs {
            for c in chunk? {
                if c.0 < best.0 {
                    best = c;
                }
            }
        }
        self.plan = best.1;
        Ok(self.plan[0])
    }
}

/// A candidate's cost and the actions it played.
type Scored = (f64, Vec<f32>);

/// Rolls `plan` out from `state` (the LQR candidate if `plan` is empty; see the module docs)
/// and returns its cost and the actions it played.
fn rollout(
    env: &mut dyn Env,
    state: &[f64; 4],
    plan: &[f32],
    gain: &[f64; 4],
) -> Result<Scored, EnvError> {
    let mut obs = [0.0f32; 6];
    env.set_state(state, &mut obs)?;
    let mut cost = 0.0;
    let mut played = Vec::with_capacity(HORIZON);
    let mut feedback = plan.is_empty();
    for t in 0..HORIZON {
        let x = state_of(&obs);
        feedback = feedback || lqr_u(gain, &x).abs() <= 1.0;
        let a = match plan.get(t) {
            Some(&planned) if !feedback => planned,
            _ => lqr_u(gain, &x).clamp(-1.0, 1.0) as f32,
        };
        played.push(a);
        let s = env.step(&[a], &mut obs)?;
        let (w1, w2) = (f64::from(obs[4]), f64::from(obs[5]));
        cost += tip_distance(&obs)
            + ENERGY_WEIGHT * energy_gap(&obs).abs()
            + VELOCITY_WEIGHT * (w1 * w1 + w2 * w2) * s.reward;
    }
    Ok((cost, played))
}

/// The balancing feedback `−K x` (unclipped) for a state whose angles are in (−π, π].
fn lqr_u(gain: &[f64; 4], x: &[f64; 4]) -> f64 {
    -gain.iter().zip(x).map(|(k, x)| k * x).sum::<f64>()
}

/// The infinite-horizon discrete LQR gain about resting upright, for the env's own one-step
/// dynamics linearised by central differences (`Q = diag(LQR_Q)`, `R = LQR_R`; Riccati
/// iteration to convergence).
pub fn lqr_gain_of_env() -> Result<[f64; 4], EnvError> {
    lqr_gain(make_env(ID)?.as_mut())
}

/// [`lqr_gain_of_env`] on a given env copy.
fn lqr_gain(env: &mut dyn Env) -> Result<[f64; 4], EnvError> {
    const EPS: f64 = 1e-6;
    let mut obs = [0.0f32; 6];
    let mut next = |x: [f64; 4], u: f64, env: &mut dyn Env| -> Result<[f64; 4], EnvError> {
        env.set_state(&x, &mut obs)?;
        env.step(&[u as f32], &mut obs)?;
        let s = env.state();
        Ok([s[0], s[1], s[2], s[3]])
    };
    let mut a = [[0.0; 4]; 4];
    for j in 0..4 {
        let (mut xp, mut xm) = ([0.0; 4], [0.0; 4]);
        xp[j] = EPS;
        xm[j] = -EPS;
        let (p, m) = (next(xp, 0.0, env)?, next(xm, 0.0, env)?);
        for i in 0..4 {
            a[i][j] = (p[i] - m[i]) / (2.0 * EPS);
        }
    }
    // Actions are f32: a larger step keeps the rounding out of the difference.
    let du = 1e-3;
    let (p, m) = (next([0.0; 4], du, env)?, next([0.0; 4], -du, env)?);
    let b: [f64; 4] = std::array::from_fn(|i| (p[i] - m[i]) / (2.0 * du));
    let (q, r) = (LQR_Q, LQR_R);
    let mut pm = [[0.0; 4]; 4];
    for i in 0..4 {
        pm[i][i] = q[i];
    }
    let mut k = [0.0; 4];
    for _ in 0..100_000 {
        // K = (R + BᵀPB)⁻¹ BᵀPA
        let pb: [f64; 4] = std::array::from_fn(|i| (0..4).map(|j| pm[i][j] * b[j]).sum());
        let s = r + (0..4).map(|i| b[i] * pb[i]).sum::<f64>();
        let bpa: [f64; 4] = std::array::from_fn(|j| (0..4).map(|i| pb[i] * a[i][j]).sum());
        let k_new: [f64; 4] = std::array::from_fn(|j| bpa[j] / s);
        // P = Q + Kᵀ R K + (A − B K)ᵀ P (A − B K) (Joseph's form, symmetrised: the plain
        // update loses P's symmetry to rounding for this open-loop-unstable A).
        let acl: [[f64; 4]; 4] =
            std::array::from_fn(|i| std::array::from_fn(|j| a[i][j] - b[i] * k_new[j]));
        let pacl: [[f64; 4]; 4] = std::array::from_fn(|i| {
            std::array::from_fn(|j| (0..4).map(|l| pm[i][l] * acl[l][j]).sum())
        });
        let mut p_new: [[f64; 4]; 4] = std::array::from_fn(|i| {
            std::array::from_fn(|j| {
                (0..4).map(|l| acl[l][i] * pacl[l][j]).sum::<f64>() + r * k_new[i] * k_new[j]
            })
        });
        for (i, row) in p_new.iter_mut().enumerate() {
            row[i] += q[i];
        }
        let p_new: [[f64; 4]; 4] =
            std::array::from_fn(|i| std::array::from_fn(|j| 0.5 * (p_new[i][j] + p_new[j][i])));
        let diff = (0..4)
            .map(|j| (k_new[j] - k[j]).abs() / k_new[j].abs().max(1.0))
            .fold(0.0, f64::max);
        pm = p_new;
        k = k_new;
        if diff < 1e-10 {
            break;
        }
    }
    Ok(k)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::seeding::stream;

    #[test]
    fn the_state_is_recovered_from_the_observation() {
        let mut env = make_env(ID).unwrap();
        let mut obs = [0.0f32; 6];
        for s in [
            [2.5, -1.0, 0.3, -4.0],
            [-3.0, 3.0, 0.0, 1.0],
            [0.0, 0.0, 0.0, 0.0],
        ] {
            env.set_state(&s, &mut obs).unwrap();
            let back = state_of(&obs);
            for (a, b) in s.iter().zip(back) {
                assert!((a - b).abs() < 1e-6, "{s:?} {back:?}");
            }
        }
        // Upright at rest: the tip in the target, the energy that of the goal.
        env.set_state(&[0.0; 4], &mut obs).unwrap();
        assert!(tip_distance(&obs) < 1e-6);
        assert!(energy_gap(&obs).abs() < 1e-6);
        // Hanging at rest: 4 m from the target; the centres of mass 1 m and 3 m below their
        // upright heights, 1 kg each: 4 m of height short.
        env.set_state(&[std::f64::consts::PI, 0.0, 0.0, 0.0], &mut obs)
            .unwrap();
        assert!((tip_distance(&obs) - 4.0).abs() < 1e-5);
        assert!((energy_gap(&obs) + 4.0).abs() < 1e-5);
    }

    /// The gain stabilises the env where it does not saturate: from 0.005 rad off upright
    /// the feedback alone brings the arm to rest upright, and it does not from 0.1 rad.
    #[test]
    fn the_lqr_catch_holds_within_its_reach() {
        let gain = lqr_gain_of_env().unwrap();
        let mut env = make_env(ID).unwrap();
        let mut obs = [0.0f32; 6];
        let mut run = |d: f64| {
            env.set_state(&[d, -d, 0.0, 0.0], &mut obs).unwrap();
            for _ in 0..999 {
                let a = lqr_u(&gain, &state_of(&obs)).clamp(-1.0, 1.0) as f32;
                env.step(&[a], &mut obs).unwrap();
            }
            tip_distance(&obs)
        };
        assert!(run(0.005) < 1e-3);
        assert!(run(0.1) > 0.5);
    }

    /// From two random starts the planner swings the arm up and holds the tip in the
    /// target (reward above 0.9) on most of the last 300 steps; the same seed plays the same
    /// actions.
    #[test]
    fn the_planner_swings_up_and_holds() {
        let mut env = make_env(ID).unwrap();
        let mut obs = [0.0f32; 6];
        for start in 0..2u64 {
            env.reset(&mut stream(start, 0, 0, 0), &mut obs);
            let mut planner = AcrobotPlanner::new(stream(start, 1, 0, 0)).unwrap();
            let mut rewards = vec![];
            let mut actions = vec![];
            for _ in 0..1000 {
                let a = planner.act(&obs).unwrap();
                assert!((-1.0..=1.0).contains(&a));
                actions.push(a);
                rewards.push(env.step(&[a], &mut obs).unwrap().reward);
            }
            let held = rewards[700..].iter().filter(|&&r| r > 0.9).count();
            let ret: f64 = rewards.iter().sum();
            assert!(held > 250, "start {start}: return {ret}, held {held}");
            if start == 0 {
                env.reset(&mut stream(start, 0, 0, 0), &mut obs);
                let mut again = AcrobotPlanner::new(stream(start, 1, 0, 0)).unwrap();
                for &a in &actions[..50] {
                    assert_eq!(again.act(&obs).unwrap(), a);
                    env.step(&[a], &mut obs).unwrap();
                }
            }
        }
    }
}
