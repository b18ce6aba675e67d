//! `dail env replay`: one env stepped from a given state through given actions, in its nominal
//! physics or in a task's learner domain, one JSON record per step on stdout (the parity tests
//! compare them with Gymnasium's and gymnasium-robotics').

use std::io::Write;

use anyhow::{bail, Context, Result};
use dail_actor::env::replay::{parse_actions, parse_state, replay as replay_env};
use dail_actor::env::{env_spec, AdroitDomain, EnvError};
use dail_common::config::{Config, TASKS};

use crate::cli::{ReplayArgs, ReplayDomain};

/// `dail env replay --env ID [--domain nominal|learner] --init-state JSON --actions FILE`.
pub fn replay(a: ReplayArgs) -> Result<()> {
    let spec = env_spec(&a.env)?;
    let domain = match a.domain {
        ReplayDomain::Nominal => AdroitDomain::NOMINAL,
        ReplayDomain::Learner => learner_domain_of(&a.env)?,
    };
    let state = parse_state(&a.init_state, &spec).context("--init-state")?;
    let text = std::fs::read_to_string(&a.actions)
        .with_context(|| format!("actions file {}", a.actions.display()))?;
    let actions = parse_actions(&text, &spec).with_context(|| a.actions.display().to_string())?;
    let records = replay_env(&a.env, &domain, &state, &actions).map_err(|e| {
        let state_error = matches!(
            e,
            EnvError::WrongStateLen { .. } | EnvError::NonFiniteState { .. }
        );
        let e = anyhow::Error::from(e);
        if state_error {
            e.context("--init-state")
        } else {
            e
        }
    })?;
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    for r in records {
        serde_json::to_writer(&mut out, &r)?;
        out.write_all(b"\n")?;
    }
    Ok(())
}

/// The learner-domain physics of env `id`: the `[learner_domain]` default of the tasks whose
/// learner trains in `id` (`config::TASKS`). Refused when none of them shifts it (the
/// classic-control envs: their cross-domain tasks change the env itself, not its physics) or
/// when they disagree.
fn learner_domain_of(id: &str) -> Result<AdroitDomain> {
    let mut found: Vec<(&str, AdroitDomain)> = Vec::new();
    for t in TASKS.iter().filter(|t| t.learner_env == id) {
        let cfg = Config::for_task(t.name)?;
        let domain = dail_actor::learner_domain(&cfg);
        if !domain.is_nominal() {
            found.push((t.name, domain));
        }
    }
    let Some((task, domain)) = found.first().cloned() else {
        bail!(
            "--domain learner: no task's learner domain shifts {id}'s physics (the shifts apply \
             to the Adroit envs); replay it with --domain nominal"
        );
    };
    if let Some((other, d)) = found.iter().find(|(_, d)| *d != domain) {
        bail!("--domain learner: tasks {task} ({domain}) and {other} ({d}) both learn in {id}");
    }
    tracing::info!("replaying {id} in the learner domain of task {task}: {domain}");
    Ok(domain)
}
