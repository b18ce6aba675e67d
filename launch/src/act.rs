//! `dail act`: a saved policy's deterministic actions for given observations, one JSON line
//! each, from a checkpoint file alone (`--checkpoint`) or from a run's final policy (`--run`).
//!
//! Each observation is normalised with the policy's own normaliser, then the policy network
//! runs on it (exactly the code of training and `dail eval`). The line is
//! `{"logits": [...], "action": K}` for discrete actions (K the argmax of the logits, the first
//! one on a tie) and `{"mean": [...], "action": [...]}` for continuous ones (the mean as the
//! network outputs it, and the action as the environment executes it: the mean clipped to the
//! action bounds). `scripts/checkpoint_reference.py` prints the same lines from a checkpoint
//! with numpy alone; see [`dail_common::torch_names`] for the names and metadata.

use std::io::Write;

use anyhow::{bail, Context, Result};
use dail_actor::env::{env_spec, ActionSpace};
use dail_common::checkpoint::Checkpoint;
use dail_common::torch_names::{HeadMeta, LoadedPolicy, PolicyMeta};
use serde::Serialize;

use crate::cli::ActArgs;

/// One output line.
#[derive(Debug, Serialize)]
#[serde(untagged)]
enum Line {
    /// A categorical policy.
    Discrete {
        /// The network's outputs.
        logits: Vec<f32>,
        /// Their argmax.
        action: usize,
    },
    /// A Gaussian policy.
    Continuous {
        /// The network's outputs, unclipped.
        mean: Vec<f32>,
        /// The mean clipped to the action bounds.
        action: Vec<f32>,
    },
}

/// The policy of `--checkpoint FILE` or of `--run DIR`'s `final_policy.json`.
fn load(a: &ActArgs) -> Result<LoadedPolicy> {
    if let Some(path) = &a.checkpoint {
        let c = Checkpoint::read(path, None)?;
        return LoadedPolicy::from_checkpoint(&c)
            .with_context(|| format!("checkpoint {}", path.display()));
    }
    let dir = a.run.as_ref().expect("clap requires --checkpoint or --run");
    let (cfg, policy, norm, _) = crate::run_dir::load_policy(dir)?;
    let space = env_spec(cfg.env_id())?.action_space;
    let bounds = match &space {
        ActionSpace::Box { low, high } => Some((&low[..], &high[..])),
        ActionSpace::Discrete(_) => None,
    };
    let meta = PolicyMeta::new(
        &policy,
        &norm,
        cfg.policy.normalize_obs,
        cfg.policy.obs_clip,
        bounds,
    );
    Ok(LoadedPolicy { policy, meta, norm })
}

/// Observations from JSON text: one observation (an array of numbers), an array of them, or
/// (from a file) one observation per line.
fn parse_obs(text: &str, dim: usize, origin: &str) -> Result<Vec<Vec<f32>>> {
    let row = |v: &serde_json::Value, what: &str| -> Result<Vec<f32>> {
        let xs = v
            .as_array()
            .with_context(|| format!("{origin}: {what} is not an array of numbers"))?;
        if xs.len() != dim {
            bail!(
                "{origin}: {what} has {} values, the policy takes {dim}",
                xs.len()
            );
        }
        xs.iter()
            .map(|x| {
                x.as_f64()
                    .map(|x| x as f32)
                    .with_context(|| format!("{origin}: {what}: {x} is not a number"))
            })
            .collect()
    };
    match serde_json::from_str::<serde_json::Value>(text) {
        Ok(serde_json::Value::Array(items)) if items.iter().all(|v| v.is_array()) => items
            .iter()
            .enumerate()
            .map(|(i, v)| row(v, &format!("observation {i}")))
            .collect(),
        Ok(v) => Ok(vec![row(&v, "the observation")?]),
        Err(whole) => {
            let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
            if lines.len() < 2 {
                bail!("{origin}: not JSON: {whole}");
            }
            lines
                .iter()
                .enumerate()
                .map(|(i, l)| {
                    let v: serde_json::Value = serde_json::from_str(l)
                        .with_context(|| format!("{origin}: line {}", i + 1))?;
                    row(&v, &format!("line {}", i + 1))
                })
                .collect()
        }
    }
}

/// `dail act (--checkpoint FILE | --run DIR) (--obs JSON | --obs-file FILE)`.
pub fn act(a: ActArgs) -> Result<()> {
    dail_common::nn::size_rayon_pool(1);
    let loaded = load(&a)?;
    let dim = loaded.policy.obs_dim();
    let obs = match (&a.obs, &a.obs_file) {
        (Some(text), _) => parse_obs(text, dim, "--obs")?,
        (None, Some(path)) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("--obs-file {}", path.display()))?;
            parse_obs(&text, dim, &path.display().to_string())?
        }
        (None, None) => unreachable!("clap requires --obs or --obs-file"),
    };
    let rows = obs.len();
    let flat: Vec<f32> = obs.concat();
    let (out, actions) = loaded.act(&flat, rows);
    let out_dim = loaded.policy.head.out_dim();
    let act_dim = loaded.policy.head.act_dim();
    let mut stdout = std::io::stdout().lock();
    for r in 0..rows {
        let o = out[r * out_dim..(r + 1) * out_dim].to_vec();
        let act = &actions[r * act_dim..(r + 1) * act_dim];
        let line = match loaded.meta.head {
            HeadMeta::Categorical { .. } => Line::Discrete {
                logits: o,
                action: act[0] as usize,
            },
            HeadMeta::Gaussian { .. } => Line::Continuous {
                mean: o,
                action: act.to_vec(),
            },
        };
        writeln!(stdout, "{}", serde_json::to_string(&line)?)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn observations_parse_from_one_array_many_or_lines() {
        assert_eq!(parse_obs("[1, 2.5]", 2, "x").unwrap(), [[1.0, 2.5]]);
        assert_eq!(
            parse_obs("[[1, 2], [3, 4]]", 2, "x").unwrap(),
            [[1.0, 2.0], [3.0, 4.0]]
        );
        assert_eq!(
            parse_obs("[1, 2]\n\n[3, -4e-1]\n", 2, "x").unwrap(),
            [[1.0, 2.0], [3.0, -0.4]]
        );
        let e = parse_obs("[[1, 2], [3]]", 2, "--obs")
            .unwrap_err()
            .to_string();
        assert_eq!(e, "--obs: observation 1 has 1 values, the policy takes 2");
        let e = parse_obs("[1, \"a\"]", 2, "--obs").unwrap_err().to_string();
        assert!(e.contains("\"a\" is not a number"), "{e}");
        assert!(parse_obs("[1, 2", 2, "--obs").is_err());
        assert!(parse_obs("{}", 2, "--obs").is_err());
    }
}
