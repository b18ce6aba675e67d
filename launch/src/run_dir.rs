//! Reading a run directory: its config and run id (`load_run`) and its trained policy
//! (`load_policy`), for the subcommands that work on a finished or running run.

use std::path::Path;

use anyhow::{bail, Context, Result};
use dail_actor::env::env_spec;
use dail_common::config::Config;
use dail_common::normalizer::ObsNormalizer;
use dail_common::policy::Policy;
use dail_learner::gama_pa;
use dail_learner::run_files::{read_json, SavedPolicy, CONFIG_FILE, POLICY_FILE};
use rand::SeedableRng;

/// File holding the run id in a run directory.
pub const RUN_ID_FILE: &str = "run_id";

/// Reads config and run id of a run directory.
pub fn load_run(dir: &Path) -> Result<(Config, String)> {
    if !dir.is_dir() {
        bail!("run directory {} does not exist", dir.display());
    }
    let cfg = Config::load(&dir.join(CONFIG_FILE), "cartpole")?;
    let id_path = dir.join(RUN_ID_FILE);
    let run_id = std::fs::read_to_string(&id_path)
        .with_context(|| format!("{}", id_path.display()))?
        .trim()
        .to_string();
    Ok((cfg, run_id))
}

/// The trained policy of a run directory, with its config and normaliser.
pub fn load_policy(dir: &Path) -> Result<(Config, Policy, ObsNormalizer, u64)> {
    if !dir.is_dir() {
        bail!("run directory {} does not exist", dir.display());
    }
    let cfg = Config::load(&dir.join(CONFIG_FILE), "cartpole")?;
    if cfg.algo == "gama-pa" {
        bail!(
            "{}: a gama-pa run's policy is the composition in {} (`dail eval` runs it); \
             plots of traces and renders take runs with a single policy network",
            dir.display(),
            gama_pa::MODEL_FILE
        );
    }
    let path = dir.join(POLICY_FILE);
    let saved: SavedPolicy = read_json(&path)?;
    let spec = env_spec(cfg.env_id())?;
    let mut rng = rand::rngs::StdRng::seed_from_u64(0);
    let mut policy = Policy::for_run(&cfg, &spec, &mut rng);
    policy
        .set_params(&saved.params)
        .with_context(|| format!("{}: policy does not match the config", path.display()))?;
    if saved.normalizer.dim() != spec.obs_dim {
        bail!("{}: normaliser has the wrong dimension", path.display());
    }
    Ok((cfg, policy, saved.normalizer, saved.policy_version))
}

/// The `algo` of the run in `dir`.
pub fn run_algo(dir: &Path) -> Result<String> {
    if !dir.is_dir() {
        bail!("run directory {} does not exist", dir.display());
    }
    Ok(Config::load(&dir.join(CONFIG_FILE), "cartpole")?.algo)
}
