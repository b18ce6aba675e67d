//! `dail actors --connect ENDPOINT --run-id ID --actors N`: an actor host of a training whose
//! learner runs on another host. Fetches the run's config and a block of actor ids from the
//! learner host, starts this host's bridge and N actor processes, restarts the bridge (or an
//! actor) that dies, and ends when the training ends.

use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

use crate::bridge_role::{require_link, BRIDGE_READY_FILE};
use crate::cli::RemoteActorsArgs;
use crate::progress::eprint;
use crate::supervisor::{backoff, interrupt_flag, stop_all, ChildProc, EXIT_GRACE};

/// File holding this host's actor ids: `FIRST COUNT`.
#[cfg(feature = "link")]
pub const ACTOR_IDS_FILE: &str = "actor_ids";

/// How long a bridge may take to come up.
const BRIDGE_START_TIMEOUT: Duration = Duration::from_secs(30);

/// `dail actors`.
pub fn actors(a: RemoteActorsArgs) -> Result<()> {
    require_link()?;
    dail_common::transport::validate_run_id(&a.run_id)?;
    if a.actors == 0 {
        bail!("--actors must be at least 1");
    }
    let dir = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("remote-{}", a.run_id)));
    std::fs::create_dir_all(&dir).with_context(|| dir.display().to_string())?;
    let first = join(&a, &dir)?;
    let ids: Vec<usize> = (first..first + a.actors).collect();
    if !a.quiet {
        eprint(&format!(
            "dail actors: {} actor(s) (ids {}..={}) of run {} on this host, through {} -> {}",
            a.actors,
            ids[0],
            ids[ids.len() - 1],
            a.run_id,
            a.connect,
            dir.display()
        ));
    }
    supervise(&dir, &ids, a.quiet)
}

/// Writes this host's run directory: the learner host's config (connecting, in this host's
/// domain) and this host's actor ids, both fetched over the link's Zenoh session once; a
/// directory that has them (a restart of `dail actors`) keeps them. Returns the first id.
#[cfg(feature = "link")]
fn join(a: &RemoteActorsArgs, dir: &Path) -> Result<usize> {
    use dail_common::bridge::{open_session, rendezvous, BridgeRole};
    use dail_common::config::Config;
    use dail_learner::run_files::CONFIG_FILE;

    use crate::run_dir::RUN_ID_FILE;

    let ids_path = dir.join(ACTOR_IDS_FILE);
    let known = std::fs::read_to_string(dir.join(RUN_ID_FILE))
        .is_ok_and(|id| id.trim() == a.run_id)
        && dir.join(CONFIG_FILE).is_file();
    if known {
        if let Some((first, n)) = read_ids(&ids_path)? {
            if n >= a.actors {
                return Ok(first);
            }
        }
    }
    let patience = Duration::from_secs(a.wait_s);
    let session = open_session(&BridgeRole::Connect(a.connect.clone()))?;
    let text = rendezvous::fetch_config(&session, &a.run_id, patience)?;
    let mut cfg = Config::from_toml_str(&text, "the learner host's config", "cartpole")?;
    cfg.transport.connect = a.connect.clone();
    cfg.transport.listen.clear();
    cfg.transport.domain = a.domain.clone().unwrap_or_default();
    cfg.validate()?;
    std::fs::write(dir.join(CONFIG_FILE), cfg.to_toml())
        .with_context(|| dir.join(CONFIG_FILE).display().to_string())?;
    std::fs::write(dir.join(RUN_ID_FILE), format!("{}\n", a.run_id))
        .with_context(|| dir.join(RUN_ID_FILE).display().to_string())?;
    let first = rendezvous::fetch_ids(&session, &a.run_id, a.actors, patience)? as usize;
    std::fs::write(&ids_path, format!("{first} {}\n", a.actors))
        .with_context(|| ids_path.display().to_string())?;
    drop(session);
    Ok(first)
}

#[cfg(not(feature = "link"))]
fn join(_a: &RemoteActorsArgs, _dir: &Path) -> Result<usize> {
    bail!("{}", crate::bridge_role::NO_LINK)
}

/// `FIRST COUNT` from the ids file, if there is one.
#[cfg(feature = "link")]
fn read_ids(path: &Path) -> Result<Option<(usize, usize)>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| path.display().to_string()),
    };
    let mut it = text.split_whitespace().map(str::parse::<usize>);
    match (it.next(), it.next()) {
        (Some(Ok(first)), Some(Ok(n))) => Ok(Some((first, n))),
        _ => bail!(
            "{}: expected 'FIRST COUNT', found '{}'",
            path.display(),
            text.trim()
        ),
    }
}

/// Starts the bridge and waits until it is linked.
pub(crate) fn start_bridge(dir: &Path, quiet: bool) -> Result<ChildProc> {
    let dir_s = dir.display().to_string();
    let _ = std::fs::remove_file(dir.join(BRIDGE_READY_FILE));
    let mut bridge = ChildProc::spawn("bridge", &["bridge", "--run", &dir_s], quiet)?;
    let t0 = Instant::now();
    while !dir.join(BRIDGE_READY_FILE).exists() {
        if let Some(status) = bridge.try_wait()? {
            bridge.join();
            bridge.go_live();
            bail!(
                "bridge exited ({status}) during start-up: {}",
                bridge.error_line()
            );
        }
        if t0.elapsed() > BRIDGE_START_TIMEOUT {
            bridge.signal(libc::SIGTERM);
            bridge.wait_for_exit(EXIT_GRACE);
            bail!("bridge did not start within {BRIDGE_START_TIMEOUT:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    bridge.go_live();
    Ok(bridge)
}

/// Runs the bridge and the actors of this host until the actors end (the learner's shutdown
/// reached them), restarting what dies within `[supervision]`'s budget.
fn supervise(dir: &Path, ids: &[usize], quiet: bool) -> Result<()> {
    let (cfg, _) = crate::run_dir::load_run(dir)?;
    let sup = &cfg.supervision;
    let interrupted = interrupt_flag()?;
    let dir_s = dir.display().to_string();
    let mut bridge = start_bridge(dir, quiet)?;
    let spawn_actor = |id: usize| {
        let a = ChildProc::spawn(
            &format!("actor {id}"),
            &["actor", "--run", &dir_s, "--id", &id.to_string()],
            quiet,
        )?;
        a.go_live();
        Ok::<_, anyhow::Error>(a)
    };
    let mut actors = ids
        .iter()
        .map(|&id| spawn_actor(id))
        .collect::<Result<Vec<_>>>()?;
    let mut done = vec![false; ids.len()];
    let mut actor_restarts = vec![0u32; ids.len()];
    let mut bridge_restarts = 0u32;
    let outcome = loop {
        if interrupted.load(Ordering::SeqCst) {
            stop_all(&mut actors);
            bridge.signal(libc::SIGTERM);
            bridge.wait_for_exit(EXIT_GRACE);
            break Err(anyhow::anyhow!("interrupted"));
        }
        if done.iter().all(|d| *d) {
            // The shutdown crossed; the bridge drains what is in flight and exits.
            bridge.signal(libc::SIGTERM);
            let s = bridge.wait_for_exit(EXIT_GRACE);
            if !s.success() {
                tracing::warn!("bridge exited ({s}): {}", bridge.error_line());
            }
            break Ok(());
        }
        if let Some(status) = bridge.try_wait()? {
            bridge.join();
            if bridge_restarts >= sup.actor_restarts {
                stop_all(&mut actors);
                break Err(anyhow::anyhow!(
                    "bridge exited ({status}): {} (after {bridge_restarts} restarts)",
                    bridge.error_line()
                ));
            }
            bridge_restarts += 1;
            let wait = backoff(sup.backoff_ms, bridge_restarts);
            eprint(&format!(
                "dail actors: bridge died ({status}); restart {bridge_restarts}/{} in {wait:?}",
                sup.actor_restarts
            ));
            std::thread::sleep(wait);
            bridge = start_bridge(dir, quiet)?;
        }
        for (i, a) in actors.iter_mut().enumerate() {
            if done[i] {
                continue;
            }
            let Some(s) = a.try_wait()? else { continue };
            a.join();
            if s.success() {
                done[i] = true;
                continue;
            }
            if actor_restarts[i] >= sup.actor_restarts {
                let msg = format!("{} exited ({s}): {}", a.name(), a.error_line());
                stop_all(&mut actors);
                bridge.signal(libc::SIGTERM);
                bridge.wait_for_exit(EXIT_GRACE);
                return Err(anyhow::anyhow!(msg));
            }
            actor_restarts[i] += 1;
            let wait = backoff(sup.backoff_ms, actor_restarts[i]);
            eprint(&format!(
                "dail actors: {} died ({s}); respawn {}/{} in {wait:?}",
                a.name(),
                actor_restarts[i],
                sup.actor_restarts
            ));
            std::thread::sleep(wait);
            *a = spawn_actor(ids[i])?;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    if outcome.is_ok() && !quiet {
        eprint(&format!(
            "dail actors: the training ended; {} bridge restart(s), {} actor restart(s)",
            bridge_restarts,
            actor_restarts.iter().sum::<u32>()
        ));
    }
    outcome
}

#[cfg(all(test, feature = "link"))]
mod tests {
    use super::*;

    #[test]
    fn the_ids_file_holds_first_and_count() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(ACTOR_IDS_FILE);
        assert_eq!(read_ids(&p).unwrap(), None);
        std::fs::write(&p, "16 4\n").unwrap();
        assert_eq!(read_ids(&p).unwrap(), Some((16, 4)));
        std::fs::write(&p, "sixteen\n").unwrap();
        assert!(read_ids(&p).is_err());
    }
}
