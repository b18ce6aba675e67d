//! The DAPG experts (`shared/data/adroit/*_expert_policy.npz`, [`dail_common::dapg`]) run through
//! these environments with their mean actions: 100 episodes from reset seeds 0..99, success by
//! the mj_envs rule (the per-step success flag on more than 25 of the 200 steps).
//!
//! Reference figures (gymnasium-robotics 1.4.2, shared/data/adroit/README.md, numpy's reset
//! stream): hammer nominal 100 % (v0 return 16340 ± 215), hammer with mass 1.0 97 % (14964 ±
//! 2961), door nominal 100 % (3011 ± 20), door with panel friction 4 100 % (2973 ± 34). Here,
//! with `StdRng` resets: hammer nominal 100 % (16391 ± 220), hammer mass 1.0 89 % (13900 ±
//! 5004; 97 % and 91 % on seeds 100..199 and 200..299, so the shifted hammer's rate varies with
//! the board heights drawn), door nominal 100 % (3013 ± 20), door friction 4 100 % (2973 ± 37).

use dail_common::dapg::{shared_adroit_dir, DapgPolicy, SHARED_DIR_ENV_VAR};
use rand::rngs::StdRng;
use rand::SeedableRng;

use super::{door, hammer, AdroitDomain};
use crate::env::make_env_with;

/// Steps with the success flag needed for an episode to count as a success (mj_envs).
const SUCCESS_STEPS: usize = 25;

/// Outcome of [`evaluate`].
#[derive(Debug)]
struct Stats {
    success_rate: f64,
    mean_return: f64,
    std_return: f64,
}

fn policy(name: &str) -> DapgPolicy {
    let path = shared_adroit_dir().join(name);
    DapgPolicy::load(&path).unwrap_or_else(|e| {
        panic!(
            "{e}\n(the expert tests need shared/data/adroit/ beside the workspace, or \
             {SHARED_DIR_ENV_VAR} set to the shared/ folder)"
        )
    })
}

fn evaluate(id: &str, domain: &AdroitDomain, policy: &DapgPolicy, episodes: u64) -> Stats {
    let mut env = make_env_with(id, domain).unwrap();
    let spec = env.spec().clone();
    let mut obs = vec![0.0f32; spec.obs_dim];
    let mut act = vec![0.0f32; spec.action_space.dim()];
    let (mut successes, mut returns) = (0usize, Vec::new());
    for seed in 0..episodes {
        env.reset(&mut StdRng::seed_from_u64(seed), &mut obs);
        let (mut ret, mut ok_steps) = (0.0, 0);
        loop {
            policy.mean_action(&obs, &mut act);
            let r = env.step(&act, &mut obs).unwrap();
            ret += r.reward;
            ok_steps += usize::from(env.info_success() == Some(true));
            if r.truncated {
                break;
            }
        }
        successes += usize::from(ok_steps > SUCCESS_STEPS);
        returns.push(ret);
    }
    let n = returns.len() as f64;
    let mean = returns.iter().sum::<f64>() / n;
    let var = returns.iter().map(|r| (r - mean) * (r - mean)).sum::<f64>() / n;
    let stats = Stats {
        success_rate: successes as f64 / n,
        mean_return: mean,
        std_return: var.sqrt(),
    };
    eprintln!(
        "{id} {domain:?}: success {:.0} % over {episodes} episodes, return {:.0} ± {:.0}",
        100.0 * stats.success_rate,
        stats.mean_return,
        stats.std_return
    );
    stats
}

#[test]
fn hammer_expert_succeeds_in_the_nominal_domain() {
    let p = policy("hammer_expert_policy.npz");
    let s = evaluate(hammer::ID, &AdroitDomain::NOMINAL, &p, 100);
    assert!(s.success_rate >= 0.95, "{s:?}");
    assert!(s.mean_return > 15_000.0, "{s:?}");
}

#[test]
fn door_expert_succeeds_in_the_nominal_domain() {
    let p = policy("door_expert_policy.npz");
    let s = evaluate(door::ID, &AdroitDomain::NOMINAL, &p, 100);
    assert!(s.success_rate >= 0.95, "{s:?}");
    assert!(s.mean_return > 2_900.0, "{s:?}");
}

#[test]
fn experts_in_the_learner_domains() {
    let p = policy("door_expert_policy.npz");
    let door_shift = AdroitDomain {
        door_panel_friction: Some(4.0),
        ..Default::default()
    };
    let s = evaluate(door::ID, &door_shift, &p, 100);
    assert!(s.success_rate >= 0.9, "{s:?}");
    let p = policy("hammer_expert_policy.npz");
    let hammer_shift = AdroitDomain {
        hammer_object_mass: Some(1.0),
        ..Default::default()
    };
    let s = evaluate(hammer::ID, &hammer_shift, &p, 100);
    assert!(s.success_rate >= 0.85, "{s:?}");
}
