//! Replaying fixed action sequences: action-file parsing and [`replay`].
//!
//! An action file has one JSON action per line: an integer index for discrete environments
//! (`0`, `1`, ...), an array of numbers for continuous ones (`[0.5]` for Pendulum). Blank
//! lines are skipped. Numbers are parsed correctly rounded to `f64` (serde_json with its
//! `float_roundtrip` feature, which the workspace enables) and then rounded to `f32`, exactly as
//! `np.array(json.loads(line), dtype=np.float32)` does. [`parse_state`] reads an initial state
//! (a JSON array) the same exact way.

use serde::{Deserialize, Serialize};

use super::{make_env_with, ActionSpace, AdroitDomain, EnvError, EnvSpec};

/// One step of a replayed trajectory: what Gymnasium's `step` returned (the float32
/// observation widened to `f64`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct StepRecord {
    /// Observation after the step.
    pub obs: Vec<f64>,
    /// Reward of the step.
    pub reward: f64,
    /// Whether the step terminated the episode.
    pub terminated: bool,
    /// Whether the step hit the time limit.
    pub truncated: bool,
}

/// Longest piece of an offending line quoted in an error message.
const QUOTE_MAX: usize = 60;

fn quote(line: &str) -> String {
    if line.chars().count() <= QUOTE_MAX {
        line.to_string()
    } else {
        let cut: String = line.chars().take(QUOTE_MAX).collect();
        format!("{cut}...")
    }
}

/// The numbers of a JSON array that serde_json parsed from `text` (quoted in the error), as
/// `f64`. serde_json's `float_roundtrip` parser is correctly rounded, so each is the `f64`
/// nearest its literal (a 1-ulp error in an Acrobot state would grow chaotically; a unit test
/// checks the parser).
fn numbers(text: &str, items: &[serde_json::Value]) -> Result<Vec<f64>, String> {
    items
        .iter()
        .enumerate()
        .map(|(j, v)| {
            v.as_f64()
                .ok_or_else(|| format!("value {j} is not a number: {}", quote(text)))
        })
        .collect()
}

/// Parses a state given as a JSON array of numbers (e.g. a `--init-state` argument) for the
/// environment `spec`, every number correctly rounded. Errors on bad JSON or non-numbers; the
/// state's length and finiteness are checked where every state is, by [`Env::set_state`]
/// (which [`replay`] calls).
///
/// [`Env::set_state`]: super::Env::set_state
pub fn parse_state(text: &str, spec: &EnvSpec) -> Result<Vec<f64>, EnvError> {
    let bad = |msg: String| EnvError::BadState { env: spec.id, msg };
    let value: serde_json::Value =
        serde_json::from_str(text.trim()).map_err(|e| bad(format!("not valid JSON: {e}")))?;
    let serde_json::Value::Array(items) = &value else {
        return Err(bad(format!(
            "expected a JSON array of {} numbers, got {}",
            spec.state_dim,
            quote(text.trim())
        )));
    };
    numbers(text.trim(), items).map_err(bad)
}

/// Parses a file of one JSON action per line (an integer for discrete envs, an array of numbers for Pendulum);
/// blank lines skipped; errors name the line number and what was wrong (wrong kind for the env, non-finite, ...).
///
/// Discrete indices must lie in `0..n`; continuous values must be finite as `f32` (values
/// outside the action bounds are kept: the environment clips them, as Gymnasium does).
pub fn parse_actions(text: &str, spec: &EnvSpec) -> Result<Vec<Vec<f32>>, EnvError> {
    let mut actions = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.is_empty() {
            continue;
        }
        let line_no = i + 1;
        let bad = |msg: String| EnvError::BadActionLine { line_no, msg };
        let value: serde_json::Value = serde_json::from_str(line).map_err(|e| {
            let msg = e.to_string();
            let msg = msg.split(" at line ").next().unwrap_or(&msg);
            bad(format!(
                "not valid JSON at column {}: {msg}: {}",
                e.column(),
                quote(line)
            ))
        })?;
        match &spec.action_space {
            ActionSpace::Discrete(n) => match value.as_u64() {
                Some(k) if k < *n as u64 => actions.push(vec![k as f32]),
                _ => {
                    return Err(bad(format!(
                        "expected an integer action in 0..{n} for {}, got {}",
                        spec.id,
                        quote(line)
                    )))
                }
            },
            ActionSpace::Box { low, .. } => {
                let dim = low.len();
                let expected = || {
                    format!(
                        "expected an array of {dim} number{} for {}",
                        if dim == 1 { "" } else { "s" },
                        spec.id
                    )
                };
                let items = match &value {
                    serde_json::Value::Array(items) => items,
                    _ => return Err(bad(format!("{}, got {}", expected(), quote(line)))),
                };
                if items.len() != dim {
                    return Err(bad(format!(
                        "{}, got {} value{}",
                        expected(),
                        items.len(),
                        if items.len() == 1 { "" } else { "s" }
                    )));
                }
                let values =
                    numbers(line, items).map_err(|m| bad(format!("{}, {m}", expected())))?;
                let mut action = Vec::with_capacity(dim);
                for (j, v) in values.into_iter().enumerate() {
                    let a = v as f32;
                    if !a.is_finite() {
                        return Err(bad(format!("value {j} ({v:e}) is not a finite f32")));
                    }
                    action.push(a);
                }
                actions.push(action);
            }
        }
    }
    Ok(actions)
}

/// Builds env `id` in `domain` ([`make_env_with`]: a shift applies to the Adroit envs only),
/// sets `init_state`, applies the actions in order, one record per step; stops after the step
/// that terminates or truncates (later actions are ignored).
pub fn replay(
    id: &str,
    domain: &AdroitDomain,
    init_state: &[f64],
    actions: &[Vec<f32>],
) -> Result<Vec<StepRecord>, EnvError> {
    let mut env = make_env_with(id, domain)?;
    let mut obs = vec![0.0f32; env.spec().obs_dim];
    env.set_state(init_state, &mut obs)?;
    let mut records = Vec::with_capacity(actions.len().min(env.spec().max_episode_steps));
    for action in actions {
        let r = env.step(action, &mut obs)?;
        records.push(StepRecord {
            obs: obs.iter().map(|&v| f64::from(v)).collect(),
            reward: r.reward,
            terminated: r.terminated,
            truncated: r.truncated,
        });
        if r.terminated || r.truncated {
            break;
        }
    }
    Ok(records)
}

/// Checking the environments against the Gymnasium references in `tests/data/gym/`
/// (written by `scripts/gym_reference.py`).
#[cfg(test)]
pub(crate) mod reference {
    use super::super::{env_spec, make_env, AdroitDomain};
    use super::{parse_actions, replay};
    use serde::Deserialize;

    /// Absolute tolerance on observations and rewards.
    pub(crate) const TOL: f64 = 1e-6;

    #[derive(Deserialize)]
    struct RefFile {
        env_id: String,
        gymnasium_version: String,
        numpy_version: String,
        trajectories: Vec<RefTrajectory>,
    }

    #[derive(Deserialize)]
    struct RefTrajectory {
        name: String,
        init_state: Vec<f64>,
        init_obs: Vec<f64>,
        actions: Vec<serde_json::Value>,
        obs: Vec<Vec<f64>>,
        reward: Vec<f64>,
        terminated: Vec<bool>,
        truncated: Vec<bool>,
    }

    /// What a reference file covered and how far the implementation was from it.
    #[derive(Debug)]
    pub(crate) struct Report {
        pub env_id: String,
        pub trajectories: usize,
        pub steps: usize,
        pub max_obs_dev: f64,
        pub max_reward_dev: f64,
        /// Steps whose observation and reward are bitwise equal to Gymnasium's.
        pub bit_exact_steps: usize,
        /// Some trajectory ends terminated.
        pub reached_goal: bool,
        /// Some trajectory ends truncated.
        pub truncated: bool,
        /// Some step is both terminated and truncated.
        pub terminated_and_truncated: bool,
        /// Per component, the largest `|obs|` in the reference.
        pub max_abs_obs: Vec<f64>,
    }

    fn dev(a: f64, b: f64) -> f64 {
        let d = (a - b).abs();
        if d.is_nan() {
            f64::INFINITY
        } else {
            d
        }
    }

    /// Replays every trajectory of a reference file and panics on any mismatch (observation
    /// or reward off by more than [`TOL`], a flag different, a different length).
    pub(crate) fn check_reference(json: &str) -> Report {
        let file: RefFile = serde_json::from_str(json).expect("reference JSON");
        let spec = env_spec(&file.env_id).unwrap();
        assert!(
            file.gymnasium_version.starts_with("1."),
            "reference made with gymnasium {}",
            file.gymnasium_version
        );
        let mut report = Report {
            env_id: file.env_id.clone(),
            trajectories: file.trajectories.len(),
            steps: 0,
            max_obs_dev: 0.0,
            max_reward_dev: 0.0,
            bit_exact_steps: 0,
            reached_goal: false,
            truncated: false,
            terminated_and_truncated: false,
            max_abs_obs: vec![0.0; spec.obs_dim],
        };
        for t in &file.trajectories {
            let (init_state, reward) = (&t.init_state, &t.reward);
            let n = t.obs.len();
            assert!(n > 0, "{}: empty trajectory", t.name);
            assert_eq!(t.actions.len(), n, "{}", t.name);
            assert_eq!(
                (reward.len(), t.terminated.len(), t.truncated.len()),
                (n, n, n)
            );

            // set_state writes the observation of the given state.
            let mut env = make_env(&file.env_id).unwrap();
            let mut obs = vec![0.0f32; spec.obs_dim];
            env.set_state(init_state, &mut obs).unwrap();
            assert_eq!(obs.len(), t.init_obs.len());
            for (&o, &r) in obs.iter().zip(&t.init_obs) {
                // Reference observations are float32 values: round the parsed f64 back.
                let d = dev(f64::from(o), f64::from(r as f32));
                assert!(d <= TOL, "{}: init obs {obs:?} vs {:?}", t.name, t.init_obs);
                report.max_obs_dev = report.max_obs_dev.max(d);
            }

            // Actions go through the action-file parser.
            let text: Vec<String> = t.actions.iter().map(|a| a.to_string()).collect();
            let mut actions = parse_actions(&text.join("\n"), &spec).unwrap();
            // After a terminating/truncating step, further actions must be ignored.
            let ended = t.terminated[n - 1] || t.truncated[n - 1];
            if ended {
                let last = actions[n - 1].clone();
                actions.extend(std::iter::repeat_n(last, 5));
            }
            let records =
                replay(&file.env_id, &AdroitDomain::NOMINAL, init_state, &actions).unwrap();
            assert_eq!(records.len(), n, "{}: replay length", t.name);

            for (k, rec) in records.iter().enumerate() {
                let ctx = || format!("{} step {}: rust {rec:?}", t.name, k + 1);
                assert_eq!(rec.obs.len(), t.obs[k].len(), "{}", ctx());
                let mut exact = true;
                for (i, (&o, &r)) in rec.obs.iter().zip(&t.obs[k]).enumerate() {
                    let r32 = f64::from(r as f32);
                    let d = dev(o, r32);
                    exact &= o.to_bits() == r32.to_bits();
                    assert!(d <= TOL, "{}: obs[{i}] vs gymnasium {:?}", ctx(), t.obs[k]);
                    report.max_obs_dev = report.max_obs_dev.max(d);
                    report.max_abs_obs[i] = report.max_abs_obs[i].max(r32.abs());
                }
                let d = dev(rec.reward, reward[k]);
                assert!(d <= TOL, "{}: reward vs gymnasium {}", ctx(), reward[k]);
                exact &= rec.reward.to_bits() == reward[k].to_bits();
                report.bit_exact_steps += usize::from(exact);
                report.max_reward_dev = report.max_reward_dev.max(d);
                assert_eq!(rec.terminated, t.terminated[k], "{}: terminated", ctx());
                assert_eq!(rec.truncated, t.truncated[k], "{}: truncated", ctx());
                report.terminated_and_truncated |= rec.terminated && rec.truncated;
            }
            report.reached_goal |= t.terminated[n - 1];
            report.truncated |= t.truncated[n - 1];
            report.steps += n;
        }
        eprintln!(
            "{} (gymnasium {}, numpy {}): {} trajectories, {} steps ({} bit-exact), \
             max |obs dev| {:e}, max |reward dev| {:e}",
            file.env_id,
            file.gymnasium_version,
            file.numpy_version,
            report.trajectories,
            report.steps,
            report.bit_exact_steps,
            report.max_obs_dev,
            report.max_reward_dev
        );
        report
    }
}

#[cfg(test)]
mod tests {
    use super::super::env_spec;
    use super::*;

    fn cartpole() -> EnvSpec {
        env_spec("CartPole-v1").unwrap()
    }

    fn pendulum() -> EnvSpec {
        env_spec("Pendulum-v1").unwrap()
    }

    fn line_of(err: EnvError) -> (usize, String) {
        match err {
            EnvError::BadActionLine { line_no, msg } => (line_no, msg),
            other => panic!("unexpected error {other}"),
        }
    }

    #[test]
    fn parses_discrete_actions_and_skips_blank_lines() {
        let acts = parse_actions("0\n1\n\n  1  \n\t\n0\n", &cartpole()).unwrap();
        assert_eq!(acts, vec![vec![0.0], vec![1.0], vec![1.0], vec![0.0]]);
        let acro = env_spec("Acrobot-v1").unwrap();
        assert_eq!(
            parse_actions("2\r\n0\r\n", &acro).unwrap(),
            vec![vec![2.0], vec![0.0]]
        );
        assert!(parse_actions("", &cartpole()).unwrap().is_empty());
    }

    #[test]
    fn discrete_errors_name_the_line() {
        for (text, line, needle) in [
            (
                "0\n2\n",
                2,
                "expected an integer action in 0..2 for CartPole-v1, got 2",
            ),
            ("0\n\n-1\n", 3, "got -1"),
            ("1.0\n", 1, "got 1.0"),
            ("[1]\n", 1, "got [1]"),
            ("\"1\"\n", 1, "got \"1\""),
            ("0\n1\nabc\n", 3, "not valid JSON"),
        ] {
            let (line_no, msg) = line_of(parse_actions(text, &cartpole()).unwrap_err());
            assert_eq!(line_no, line, "{text:?}: {msg}");
            assert!(msg.contains(needle), "{text:?}: {msg}");
        }
        let err = parse_actions("0\n7\n", &cartpole()).unwrap_err();
        assert_eq!(
            err.to_string(),
            "action line 2: expected an integer action in 0..2 for CartPole-v1, got 7"
        );
    }

    #[test]
    fn parses_box_actions_exactly() {
        let acts = parse_actions("[0.5]\n[ -3 ]\n[1e-3]\n[2.0000002]\n", &pendulum()).unwrap();
        assert_eq!(
            acts,
            vec![vec![0.5], vec![-3.0], vec![1e-3], vec![2.000_000_2]]
        );
        // A 17-digit literal: Rust's parser is correctly rounded (then f32 as numpy casts).
        let lit = "0.30000001192092896";
        let acts = parse_actions(&format!("[{lit}]"), &pendulum()).unwrap();
        assert_eq!(acts[0][0], lit.parse::<f64>().unwrap() as f32);
    }

    #[test]
    fn box_errors_name_the_line() {
        for (text, line, needle) in [
            (
                "[0.5]\n0.5\n",
                2,
                "expected an array of 1 number for Pendulum-v1, got 0.5",
            ),
            ("[0.5, 1.0]\n", 1, "got 2 values"),
            ("[]\n", 1, "got 0 values"),
            ("[\"a\"]\n", 1, "value 0 is not a number"),
            ("[1e39]\n", 1, "not a finite f32"),
            ("[1e400]\n", 1, "not valid JSON"),
            ("[0.1]\n[nan]\n", 2, "not valid JSON"),
            ("[[0.1]]\n", 1, "value 0 is not a number"),
        ] {
            let (line_no, msg) = line_of(parse_actions(text, &pendulum()).unwrap_err());
            assert_eq!(line_no, line, "{text:?}: {msg}");
            assert!(msg.contains(needle), "{text:?}: {msg}");
        }
    }

    #[test]
    fn parse_state_is_exact_and_leaves_the_length_to_the_env() {
        let acro = env_spec("Acrobot-v1").unwrap();
        let lits = ["0.12345678901234568", "-2.9802322387695312e-8", "3", "1e-3"];
        let text = format!(" [{}] ", lits.join(", "));
        let state = parse_state(&text, &acro).unwrap();
        let want: Vec<f64> = lits.iter().map(|l| l.parse().unwrap()).collect();
        assert_eq!(state, want);
        // The one length check is the env's, in `set_state`.
        let short = parse_state("[1, 2]", &acro).unwrap();
        assert!(matches!(
            replay("Acrobot-v1", &AdroitDomain::NOMINAL, &short, &[]),
            Err(EnvError::WrongStateLen { got: 2, .. })
        ));
        for bad in [
            "",
            "[1, 2, 3",
            "{\"a\": 1}",
            "[1, 2, \"x\", 4]",
            "[1, [2], 3, 4]",
        ] {
            assert!(
                matches!(parse_state(bad, &acro), Err(EnvError::BadState { .. })),
                "{bad:?}"
            );
        }
        assert!(matches!(
            parse_state("[1, 2, 1e400, 4]", &acro),
            Err(EnvError::BadState { .. })
        ));
    }

    #[test]
    fn replay_stops_at_termination() {
        // The pole starts beyond the angle threshold: the first step terminates.
        let actions = vec![vec![1.0]; 10];
        let recs = replay(
            "CartPole-v1",
            &AdroitDomain::NOMINAL,
            &[0.0, 0.0, 0.3, 0.0],
            &actions,
        )
        .unwrap();
        assert_eq!(recs.len(), 1);
        assert!(recs[0].terminated && !recs[0].truncated);
        assert_eq!(recs[0].reward, 1.0);
    }

    #[test]
    fn replay_stops_at_truncation() {
        let actions = vec![vec![0.0]; 250];
        let recs = replay("Pendulum-v1", &AdroitDomain::NOMINAL, &[0.0, 0.0], &actions).unwrap();
        assert_eq!(recs.len(), 200);
        assert!(recs[199].truncated && !recs[199].terminated);
        assert!(recs[..199].iter().all(|r| !r.truncated));
        // Resting upright with no torque: zero cost, state unchanged.
        assert_eq!(recs[199].obs, vec![1.0, 0.0, 0.0]);
        assert_eq!(recs[199].reward, 0.0);
    }

    #[test]
    fn replay_runs_out_of_actions() {
        let recs = replay(
            "Acrobot-v1",
            &AdroitDomain::NOMINAL,
            &[0.0; 4],
            &[vec![2.0], vec![0.0]],
        )
        .unwrap();
        assert_eq!(recs.len(), 2);
        assert!(recs
            .iter()
            .all(|r| !r.terminated && !r.truncated && r.reward == -1.0));
    }

    #[test]
    fn replay_reports_errors() {
        assert!(matches!(
            replay("Nope-v0", &AdroitDomain::NOMINAL, &[], &[]),
            Err(EnvError::UnknownEnv(_))
        ));
        assert!(matches!(
            replay("CartPole-v1", &AdroitDomain::NOMINAL, &[0.0; 3], &[]),
            Err(EnvError::WrongStateLen { got: 3, .. })
        ));
        assert!(matches!(
            replay(
                "CartPole-v1",
                &AdroitDomain::NOMINAL,
                &[0.0; 4],
                &[vec![0.0], vec![5.0]]
            ),
            Err(EnvError::InvalidAction { .. })
        ));
    }

    /// What lets this module read numbers with serde_json alone: with the workspace's
    /// `float_roundtrip` feature its parser gives the nearest `f64` (Rust's `str::parse`, which
    /// is correctly rounded), here on 17-digit and 40-digit literals of random doubles and on
    /// literals halfway between two doubles. Without the feature, serde_json's faster parser is
    /// 1 ulp off on some of them, and this test fails.
    #[test]
    fn serde_json_parses_numbers_correctly_rounded() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(17);
        let mut literals = Vec::new();
        for _ in 0..20_000 {
            // Any finite double (every magnitude, subnormals included), and the state-like.
            let x = f64::from_bits(rng.gen::<u64>());
            let y = rng.gen::<f64>() * 10f64.powi(rng.gen_range(-8..8));
            for v in [x, -y].into_iter().filter(|v| v.is_finite()) {
                literals.push(format!("{v:.16e}"));
                literals.push(format!("{v:.39e}"));
                literals.push(format!("{v}"));
            }
            // The integer exactly halfway between the doubles m·2^e and (m + 1)·2^e (53-bit m;
            // the tie goes to the even one).
            let m = u128::from((rng.gen::<u64>() >> 11) | (1 << 52));
            literals.push(format!("{}", (2 * m + 1) << rng.gen_range(0..74)));
            // A long literal: 17 to 20 digits, then a 5, scaled.
            let (d, e) = (rng.gen::<u64>(), rng.gen_range(-30..30));
            literals.push(format!("{d}5e{e}"));
        }
        let mut wrong = Vec::new();
        for lit in &literals {
            let want: f64 = lit.parse().unwrap();
            let got: f64 = serde_json::from_str(lit).unwrap();
            if got.to_bits() != want.to_bits() {
                wrong.push(format!("{lit}: serde_json {got:e}, nearest {want:e}"));
            }
        }
        assert!(
            wrong.is_empty(),
            "{} of {} literals misread (is serde_json's float_roundtrip feature on?): {:?}",
            wrong.len(),
            literals.len(),
            &wrong[..wrong.len().min(5)]
        );
        // And through `parse_state` / `parse_actions`, which read a JSON array.
        let text = format!("[{}]", literals[..4].join(","));
        let spec = env_spec("Acrobot-v1").unwrap();
        let want: Vec<f64> = literals[..4].iter().map(|l| l.parse().unwrap()).collect();
        assert_eq!(parse_state(&text, &spec).unwrap(), want);
    }

    #[test]
    fn step_record_round_trips_through_json() {
        let rec = StepRecord {
            obs: vec![0.1, -2.5],
            reward: -1.0,
            terminated: true,
            truncated: false,
        };
        let text = serde_json::to_string(&rec).unwrap();
        assert_eq!(serde_json::from_str::<StepRecord>(&text).unwrap(), rec);
    }
}
