//! The hidden role `dail bridge --run DIR`: one per host of a run that spans hosts, started by
//! `dail train --listen` on the learner host and by `dail actors` on an actor host. Which side
//! it is comes from the run directory's config (`transport.listen` or `transport.connect`).

use std::path::Path;

use anyhow::{bail, Result};

use crate::cli::RoleArgs;

/// Marker the bridge writes once the run's services are open and its link runs.
pub const BRIDGE_READY_FILE: &str = "bridge.ready";
/// The bridge's process id (what the fault tests kill).
#[cfg(feature = "link")]
pub const BRIDGE_PID_FILE: &str = "bridge.pid";

/// The message of a build without the `link` feature.
pub const NO_LINK: &str = "this dail was built without the `link` feature (actor hosts beyond \
     one machine): build it with `cargo build --release -p dail-launch --features link`";

/// Fails unless this build has the `link` feature.
pub fn require_link() -> Result<()> {
    if cfg!(feature = "link") {
        Ok(())
    } else {
        bail!("{NO_LINK}")
    }
}

/// `dail bridge --run DIR` (internal).
pub fn bridge(a: RoleArgs) -> Result<()> {
    require_link()?;
    run(&a.run)
}

#[cfg(not(feature = "link"))]
fn run(_dir: &Path) -> Result<()> {
    bail!("{NO_LINK}")
}

#[cfg(feature = "link")]
fn run(dir: &Path) -> Result<()> {
    use std::sync::atomic::Ordering;
    use std::time::{Duration, Instant};

    use anyhow::Context;
    use dail_common::bridge::{open_session, rendezvous, Bridge, BridgeRole};
    use dail_common::transport::{termination_flag, TransportSpec};

    let (cfg, run_id) = crate::run_dir::load_run(dir)?;
    let t = &cfg.transport;
    let role = match (t.listen.is_empty(), t.connect.is_empty()) {
        (false, true) => BridgeRole::Listen(t.listen.clone()),
        (true, false) => BridgeRole::Connect(t.connect.clone()),
        _ => bail!(
            "{}: a bridge needs transport.listen (learner host) or transport.connect (actor \
             host)",
            dir.display()
        ),
    };
    let stop = termination_flag();
    let spec = TransportSpec::for_run(&cfg, &run_id)?;
    let session = open_session(&role)?;
    // The learner host tells actor hosts the run's config (as theirs: connecting, in their
    // own domain, which `dail actors` sets) and hands out actor ids above its own.
    let _answers = match &role {
        BridgeRole::Listen(_) => {
            let mut remote = cfg.clone();
            remote.transport.listen.clear();
            remote.transport.domain.clear();
            Some(rendezvous::answer(
                &session,
                &run_id,
                remote.to_toml(),
                cfg.transport.max_actors as u64,
            )?)
        }
        BridgeRole::Connect(_) => None,
    };
    let poll = Duration::from_micros(t.bridge_poll_us);
    let mut bridge = Bridge::open(&spec, &session, poll)?;
    let pid = dir.join(BRIDGE_PID_FILE);
    std::fs::write(&pid, format!("{}\n", std::process::id()))
        .with_context(|| pid.display().to_string())?;
    let ready = dir.join(BRIDGE_READY_FILE);
    std::fs::write(&ready, b"").with_context(|| ready.display().to_string())?;
    let endpoint = match &role {
        BridgeRole::Listen(e) => format!("listening on {e}"),
        BridgeRole::Connect(e) => format!("connected to {e}"),
    };
    tracing::info!("bridge {endpoint} for run {run_id}");
    let t0 = Instant::now();
    bridge.run_until(|| stop.load(Ordering::SeqCst))?;
    // What is in flight (the learner's shutdown, an actor's last heartbeat) still crosses.
    let drain = Instant::now();
    while drain.elapsed() < Duration::from_millis(500) {
        bridge.step()?;
    }
    let st = bridge.stats();
    let wall = t0.elapsed().as_secs_f64();
    tracing::info!(
        "bridge done: {:.1} s, {} cycles ({} woken by the other host, {} with a failed \
         bridge), busy {:.2} s ({:.2} % of one core)",
        wall,
        st.cycles,
        st.woken,
        st.failed_cycles,
        st.busy_seconds,
        100.0 * st.busy_seconds / wall.max(1e-9)
    );
    Ok(())
}
