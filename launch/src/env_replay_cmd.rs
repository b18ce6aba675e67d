//! `dail env replay`: one env stepped from a given state through given actions, one JSON record
//! per step on stdout (the parity tests compare them with Gymnasium's).

use std::io::Write;

use anyhow::{Context, Result};
use dail_actor::env::env_spec;
use dail_actor::env::replay::{parse_actions, parse_state, replay as replay_env};

use crate::cli::ReplayArgs;

/// `dail env replay --env ID --init-state JSON --actions FILE`.
pub fn replay(a: ReplayArgs) -> Result<()> {
    let spec = env_spec(&a.env)?;
    let state = parse_state(&a.init_state, &spec).context("--init-state")?;
    let text = std::fs::read_to_string(&a.actions)
        .with_context(|| format!("actions file {}", a.actions.display()))?;
    let actions = parse_actions(&text, &spec).with_context(|| a.actions.display().to_string())?;
    let records = replay_env(&a.env, &state, &actions)?;
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    for r in records {
        serde_json::to_writer(&mut out, &r)?;
        out.write_all(b"\n")?;
    }
    Ok(())
}
