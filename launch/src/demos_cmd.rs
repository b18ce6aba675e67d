//! `dail demos`: expert demonstrations — from a TRPO expert (trained here unless `--run` names
//! one) for the classic-control envs and the dm_control swing-ups, from the DAPG data for door
//! and hammer.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use dail_actor::error::ActorError;
use dail_actor::expert::{
    collect, collect_dapg, collect_random, collect_scripted, door_human, scripted_expert, Collected,
};
use dail_common::config::{default_demo_path, is_adroit, random_demo_path, Config, DOOR_ENV};
use dail_common::dapg::{
    shared_adroit_dir, DapgPolicy, DoorHumanDemos, DOOR_HUMAN_DEMOS, HAMMER_EXPERT_POLICY,
};

use crate::cli::{DemosArgs, TrainArgs};
use crate::run_dir::load_policy;

/// `dail demos --env E [--out FILE] [--run DIR | --dapg FILE]`.
pub fn demos(a: DemosArgs) -> Result<()> {
    // The acrobot planner rolls its candidates out on every core (its actions do not depend on
    // the thread count); everything else here steps one env at a time.
    dail_common::nn::size_rayon_pool(if a.scripted { 0 } else { 1 });
    let task = dail_common::config::task(&a.env)?;
    if task.expert_env != task.learner_env {
        bail!(
            "--env takes a single domain (cartpole, acrobot, pendulum, door, hammer, \
             dmc-pendulum, dmc-cartpole, dmc-acrobot), not '{}'",
            a.env
        );
    }
    if a.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    if a.random {
        return random_demos(&a, task.expert_env);
    }
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(default_demo_path(task.expert_env)));
    if is_adroit(task.expert_env) {
        return adroit_demos(&a, &out);
    }
    if a.dapg.is_some() {
        bail!("--dapg applies to door and hammer only");
    }
    if a.scripted {
        let expert = scripted_expert(task.expert_env)
            .ok_or_else(|| ActorError::NoScriptedExpert(task.expert_env.to_string()))?;
        let source = format!(
            "dail demos --env {} --scripted --episodes {} --seed {}: {expert}",
            a.env, a.episodes, a.seed
        );
        let c = collect_scripted(task.expert_env, a.episodes, a.max_attempts, a.seed, &source)?;
        return save(&c, &out);
    }
    let run = match &a.run {
        Some(r) => r.clone(),
        None => {
            let out = PathBuf::from("runs")
                .join("experts")
                .join(format!("{}-s{}", a.env, a.seed));
            eprintln!("dail demos: training a TRPO expert in {}", out.display());
            crate::supervisor::train(TrainArgs {
                task: Some(a.env.clone()),
                algo: Some("trpo".into()),
                actors: Some(2),
                seed: Some(a.seed),
                config: None,
                out: Some(out.clone()),
                total_steps: None,
                serial: false,
                quiet: false,
                dry_run: false,
                listen: None,
                local_actors: None,
                domain: None,
            })?;
            out
        }
    };
    let (cfg, policy, norm, _) = load_policy(&run)?;
    if cfg.env_id() != task.learner_env {
        bail!(
            "run {} trained {}, not {}",
            run.display(),
            cfg.env_id(),
            task.learner_env
        );
    }
    let source = format!(
        "dail demos --env {} --run {} --episodes {} --seed {}",
        a.env,
        run.display(),
        a.episodes,
        a.seed
    );
    let c = collect(
        &policy,
        &norm,
        task.learner_env,
        a.episodes,
        a.max_attempts,
        a.seed,
        &source,
    )?;
    save(&c, &out)
}

/// `dail demos --env E --random`: the wrong-expert control's episodes, in the task's expert
/// domain (for door and hammer the nominal physics, as their expert's).
fn random_demos(a: &DemosArgs, env_id: &str) -> Result<()> {
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(random_demo_path(env_id)));
    let cfg = Config::for_task(&a.env)?;
    let domain = dail_actor::expert_domain(&cfg);
    let source = format!(
        "dail demos --env {} --random --episodes {} --seed {}: uniform-random actions in \
         {env_id}, {domain}",
        a.env, a.episodes, a.seed
    );
    let c = collect_random(env_id, &domain, a.episodes, a.seed, &source)?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| dir.display().to_string())?;
    }
    save(&c, &out)
}

/// Saves collected demonstrations and says what they hold.
fn save(c: &Collected, out: &Path) -> Result<()> {
    c.demos.save(out)?;
    eprintln!(
        "dail demos: kept {} of {} episodes ({}), expert return {:.2} ± {:.2} -> {}",
        c.demos.episodes(),
        c.attempts,
        c.demos.meta.success_criterion,
        c.demos.meta.expert_return_mean,
        c.demos.meta.expert_return_std,
        out.display()
    );
    Ok(())
}

/// `dail demos --env door|hammer`: the DAPG data converted (see `dail demos --help`), in the
/// task's expert domain.
fn adroit_demos(a: &DemosArgs, out: &Path) -> Result<()> {
    if a.run.is_some() {
        bail!(
            "--run applies to the classic-control and dm_control envs; door and hammer use the \
             DAPG data (--dapg)"
        );
    }
    let cfg = Config::for_task(&a.env)?;
    let domain = dail_actor::expert_domain(&cfg);
    let env_id = cfg.expert_env_id();
    let file_name = if env_id == DOOR_ENV {
        DOOR_HUMAN_DEMOS
    } else {
        HAMMER_EXPERT_POLICY
    };
    let input = a
        .dapg
        .clone()
        .unwrap_or_else(|| shared_adroit_dir().join(file_name));
    let shown = input.file_name().map_or(input.display().to_string(), |n| {
        n.to_string_lossy().to_string()
    });
    let demos = if env_id == DOOR_ENV {
        let human = DoorHumanDemos::load(&input)?;
        let source = format!(
            "dail demos --env door: DAPG human demonstrations {shown} (aravindr93/hand_dapg), \
             the first {} re-simulated from init_qpos_reconstructed/init_qvel/init_door_body_pos \
             with the recorded actions clipped to [-1, 1], in {env_id}, {domain}",
            a.episodes
        );
        let r = door_human(&human, &domain, a.episodes, &source)?;
        let n = r.success.len();
        let worst0 = r.obs_deviation.iter().map(|d| d.0).fold(0.0f32, f32::max);
        let lens: Vec<i64> = r.demos.episode_lengths.clone();
        eprintln!(
            "dail demos: re-simulated {n} of {} human demonstrations ({}–{} steps); D4RL success \
             on {} of {n} whole, {} of {n} within 200 steps; first observations within {worst0:.1e} \
             of the recorded ones",
            human.episodes(),
            lens.iter().min().unwrap_or(&0),
            lens.iter().max().unwrap_or(&0),
            r.success.iter().filter(|&&s| s).count(),
            r.success_in_horizon.iter().filter(|&&s| s).count(),
        );
        r.demos
    } else {
        let policy = DapgPolicy::load(&input)?;
        let source = format!(
            "dail demos --env hammer --episodes {} --seed {}: DAPG expert policy {shown} \
             (aravindr93/hand_dapg), mean actions, in {env_id}, {domain}",
            a.episodes, a.seed
        );
        let c = collect_dapg(
            &policy,
            env_id,
            &domain,
            a.episodes,
            a.max_attempts,
            a.seed,
            &source,
        )?;
        eprintln!(
            "dail demos: kept {} of {} DAPG expert episodes ({})",
            c.demos.episodes(),
            c.attempts,
            c.demos.meta.success_criterion
        );
        c.demos
    };
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| dir.display().to_string())?;
    }
    demos.save(out)?;
    eprintln!(
        "dail demos: {} episodes, {} rows, return {:.2} ± {:.2} -> {}",
        demos.episodes(),
        demos.rows(),
        demos.meta.expert_return_mean,
        demos.meta.expert_return_std,
        out.display()
    );
    Ok(())
}
