//! The bridge between hosts (feature `link`): one process per host that extends the run's
//! iceoryx2 services to the other hosts through iceoryx2's own link layer (`iceoryx2-link`),
//! its tunnel backend (`iceoryx2-link-tunnel`) and the Zenoh carrier
//! (`iceoryx2-integrations-zenoh-link-carrier`). No socket code of ours: Zenoh carries the
//! bytes, the link opens the ports and moves the samples and events.
//!
//! What the link does not do by itself, and how the bridge handles it:
//! - **Settings and attributes.** The link mirrors a remote service with iceoryx2's default
//!   settings and no attributes. The bridge opens the run's services through
//!   [`open_services`] before the link starts, so on every host they exist with the run's
//!   settings and attributes, and the link exports them as local services instead.
//! - **History.** iceoryx2's history does not cross hosts: the learner on a host with a bridge
//!   republishes its last weights when an actor's first heartbeat arrives.
//! - **One queue per host.** The link's one subscriber carries every actor of its host through
//!   one queue, so a host with a bridge sizes the fragment queue by
//!   `transport.bridge_fragment_queue`; a fragment lost anyway is a gap in its sequence
//!   numbers, counted by the learner.
//! - **Wake-up.** The link's listener wakes only for what arrives from the other host, so the
//!   bridge also listens on the run's two event services (every sample a process of the run
//!   sends is followed by an event) and waits on all three file descriptors at once
//!   (`ppoll(2)`: iceoryx2's own timed wait sleeps in scheduler ticks, 4 ms and more, which
//!   made every hop slow); `transport.bridge_poll_us` is only the fallback period (and
//!   discovery runs every 100 ms).
//!
//! The learner host's bridge listens on the endpoint the user named and nowhere else (Zenoh's
//! scouting is off); an actor host's bridge connects to it and listens nowhere. Only the
//! run's services (`dail/<run id>/…`) cross. The learner host also answers two queries (Zenoh
//! queryables, [`rendezvous`]): the run's config, so an actor host needs only the endpoint and
//! the run id, and a block of actor ids, so ids are unique across hosts.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2_integrations_zenoh_link_carrier::ZenohCarrier;
use iceoryx2_link::Link;
use iceoryx2_link_tunnel::Tunnel;
use zenoh::Wait;

use crate::error::CommonError;
use crate::transport::{open_services, Ipc, Services, TransportSpec};

/// Which side of the link a bridge is on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BridgeRole {
    /// The learner host: listens on this Zenoh endpoint (e.g. `tcp/0.0.0.0:7447`).
    Listen(String),
    /// An actor host: connects to the learner host's endpoint.
    Connect(String),
}

/// How often the bridge runs a discovery cycle (services appearing or going on either side).
const DISCOVERY_EVERY: Duration = Duration::from_millis(100);

/// What a bridge did, for its log line at the end.
#[derive(Debug, Clone, Copy, Default)]
pub struct BridgeStats {
    /// Cycles (wait, then propagate).
    pub cycles: u64,
    /// Cycles woken by the link (something arrived from the other host).
    pub woken: u64,
    /// Propagation cycles in which some bridge failed (reported, then retried).
    pub failed_cycles: u64,
    /// Seconds spent inside discovery and propagation.
    pub busy_seconds: f64,
}

/// The Zenoh session config of a bridge: peer mode, scouting off, listening only where the
/// learner host's user said, connecting only to the named endpoint.
pub fn zenoh_config(role: &BridgeRole) -> Result<zenoh::Config, CommonError> {
    let mut c = zenoh::Config::default();
    let (listen, connect) = match role {
        BridgeRole::Listen(e) => (vec![e.clone()], vec![]),
        BridgeRole::Connect(e) => (vec![], vec![e.clone()]),
    };
    let json = |v: &Vec<String>| serde_json::to_string(v).expect("strings serialise");
    let set = [
        ("mode", "\"peer\"".to_string()),
        ("scouting/multicast/enabled", "false".into()),
        ("scouting/gossip/enabled", "false".into()),
        ("listen/endpoints", json(&listen)),
        ("connect/endpoints", json(&connect)),
        // Keep trying in the background: the learner host may come up later, or restart.
        ("connect/timeout_ms", "0".into()),
        ("connect/exit_on_failure", "false".into()),
        (
            "connect/retry",
            "{period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2}".into(),
        ),
    ];
    for (key, value) in set {
        c.insert_json5(key, &value)
            .map_err(|e| CommonError::transport(format!("zenoh config {key} = {value}"), e))?;
    }
    Ok(c)
}

/// Opens a Zenoh session for `role`.
pub fn open_session(role: &BridgeRole) -> Result<zenoh::Session, CommonError> {
    let config = zenoh_config(role)?;
    zenoh::open(config).wait().map_err(|e| {
        let endpoint = match role {
            BridgeRole::Listen(e) | BridgeRole::Connect(e) => e,
        };
        CommonError::transport(format!("zenoh session on {endpoint}"), e)
    })
}

/// The bridge of one host.
pub struct Bridge {
    link: Link<Ipc, Tunnel<ZenohCarrier>>,
    listener: Listener<iceoryx2::service::local_threadsafe::Service>,
    /// The bridge's own listeners on the run's event services (`to-learner`, `to-actors`).
    local: [Listener<Ipc>; 2],
    poll: Duration,
    last_discovery: Option<Instant>,
    stats: BridgeStats,
    // Dropped last: the run's services stay open (with their attributes) while the link runs.
    _services: Services<Ipc>,
}

impl Bridge {
    /// Opens the run's services (creating them with the run's settings if this host has none
    /// yet), then the link over `session`, restricted to the run's services.
    pub fn open(
        spec: &TransportSpec,
        session: &zenoh::Session,
        poll: Duration,
    ) -> Result<Self, CommonError> {
        let services = open_services::<Ipc>(spec, "bridge")?;
        let config = spec.iceoryx_config()?;
        let carrier = ZenohCarrier::open(session.clone())
            .map_err(|e| CommonError::transport("zenoh carrier", e))?;
        let node = NodeBuilder::new()
            .config(&config)
            .name(&NodeName::new("bridge-link").map_err(|e| CommonError::transport("node", e))?)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| CommonError::transport("link node", e))?;
        let prefix = spec.service_prefix();
        let mut link = Link::new(node, Tunnel::new(carrier, &config))
            .with_filter(move |name: &ServiceName| name.as_str().starts_with(&prefix));
        let listener = link
            .listener()
            .map_err(|e| CommonError::transport("link listener", e))?;
        let local = services.event_listeners()?;
        let mut bridge = Self {
            link,
            listener,
            local,
            poll,
            last_discovery: None,
            stats: BridgeStats::default(),
            _services: services,
        };
        bridge.discover()?;
        Ok(bridge)
    }

    fn discover(&mut self) -> Result<(), CommonError> {
        self.link
            .discover()
            .map_err(|e| CommonError::transport("link discovery", e))?;
        self.last_discovery = Some(Instant::now());
        Ok(())
    }

    /// Whether the link bridges any service yet.
    pub fn bridging(&self) -> bool {
        !self.link.bridges().empty()
    }

    /// One cycle: waits until the link signals or `transport.bridge_poll_us` passes, runs
    /// discovery when due (every 100 ms: it lists the local services), then moves what is
    /// pending both ways.
    pub fn step(&mut self) -> Result<(), CommonError> {
        let woken = self.wait();
        let t0 = Instant::now();
        self.stats.cycles += 1;
        self.stats.woken += u64::from(woken);
        if self
            .last_discovery
            .is_none_or(|t| t.elapsed() >= DISCOVERY_EVERY)
        {
            self.discover()?;
        }
        if self.link.propagate().is_err() {
            // The failing bridges were reported by the link; they are tried again next cycle.
            self.stats.failed_cycles += 1;
        }
        self.stats.busy_seconds += t0.elapsed().as_secs_f64();
        Ok(())
    }

    /// Waits until the other host sends (the link's listener), a process of this host signals
    /// (the event services), or the fallback period passes; clears what woke it. Returns
    /// whether the other host did.
    fn wait(&self) -> bool {
        let fds = [
            self.listener.file_descriptor(),
            self.local[0].file_descriptor(),
            self.local[1].file_descriptor(),
        ];
        // SAFETY: the descriptors belong to listeners that `self` keeps alive during the call.
        let mut pfds = fds.map(|fd| libc::pollfd {
            fd: unsafe { fd.native_handle() },
            events: libc::POLLIN,
            revents: 0,
        });
        let timeout = libc::timespec {
            tv_sec: self.poll.as_secs() as libc::time_t,
            tv_nsec: self.poll.subsec_nanos() as libc::c_long,
        };
        // SAFETY: a valid array of pollfd of the length given, a valid timespec, no sigmask.
        // A failed wait (EINTR from a signal) is a cycle like a timeout; the caller checks
        // termination.
        unsafe {
            libc::ppoll(
                pfds.as_mut_ptr(),
                pfds.len() as libc::nfds_t,
                &timeout,
                std::ptr::null(),
            )
        };
        let mut woken = false;
        let _ = self.listener.try_wait(|_| woken = true);
        for l in &self.local {
            let _ = l.try_wait(|_| {});
        }
        woken
    }

    /// Runs cycles until `stop` says so.
    pub fn run_until(&mut self, stop: impl Fn() -> bool) -> Result<BridgeStats, CommonError> {
        while !stop() {
            self.step()?;
        }
        Ok(self.stats)
    }

    /// What the bridge did so far.
    pub fn stats(&self) -> BridgeStats {
        self.stats
    }
}

/// The learner host's answers to actor hosts: the run's config and blocks of actor ids.
pub mod rendezvous {
    use super::*;

    /// The key of the run's config.
    pub fn config_key(run_id: &str) -> String {
        format!("dail/{run_id}/rendezvous/config")
    }

    /// The key of the actor-id allocator (`?n=N` asks for N ids).
    pub fn ids_key(run_id: &str) -> String {
        format!("dail/{run_id}/rendezvous/actor-ids")
    }

    /// The learner host's queryables; dropping them stops the answers.
    pub struct Answers {
        _config: zenoh::query::Queryable<()>,
        _ids: zenoh::query::Queryable<()>,
    }

    /// Answers config queries with `config_toml` and id queries with the first of `n` fresh
    /// ids, counting from `first_remote_id` (above every id the learner host gives its own
    /// actors).
    pub fn answer(
        session: &zenoh::Session,
        run_id: &str,
        config_toml: String,
        first_remote_id: u64,
    ) -> Result<Answers, CommonError> {
        let key = config_key(run_id);
        let reply_key = key.clone();
        let config = session
            .declare_queryable(key.clone())
            .callback(move |query| {
                if let Err(e) = query.reply(reply_key.clone(), config_toml.clone()).wait() {
                    tracing::warn!("bridge: answering a config query: {e}");
                }
            })
            .wait()
            .map_err(|e| CommonError::transport(format!("queryable {key}"), e))?;
        let key = ids_key(run_id);
        let reply_key = key.clone();
        let next = Arc::new(AtomicU64::new(first_remote_id));
        let ids = session
            .declare_queryable(key.clone())
            .callback(move |query| {
                let n = query
                    .parameters()
                    .get("n")
                    .and_then(|v| v.parse::<u64>().ok())
                    .unwrap_or(1)
                    .max(1);
                let first = next.fetch_add(n, Ordering::SeqCst);
                tracing::info!("bridge: actor ids {first}..{} to an actor host", first + n);
                if let Err(e) = query.reply(reply_key.clone(), first.to_string()).wait() {
                    tracing::warn!("bridge: answering an actor-id query: {e}");
                }
            })
            .wait()
            .map_err(|e| CommonError::transport(format!("queryable {key}"), e))?;
        Ok(Answers {
            _config: config,
            _ids: ids,
        })
    }

    /// Asks the learner host until it answers or `patience` passes (it may not be up yet).
    fn ask(
        session: &zenoh::Session,
        selector: &str,
        patience: Duration,
    ) -> Result<String, CommonError> {
        let t0 = Instant::now();
        loop {
            let replies = session
                .get(selector)
                .timeout(Duration::from_secs(2))
                .wait()
                .map_err(|e| CommonError::transport(format!("query {selector}"), e))?;
            while let Ok(reply) = replies.recv() {
                if let Ok(sample) = reply.result() {
                    if let Ok(text) = sample.payload().try_to_string() {
                        return Ok(text.into_owned());
                    }
                }
            }
            if t0.elapsed() > patience {
                return Err(CommonError::Transport {
                    what: format!("query {selector}"),
                    msg: format!(
                        "no answer from the learner host within {patience:?} (is `dail train \
                         --listen` running, with this run id, on the endpoint given?)"
                    ),
                });
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    /// The run's config as the learner host resolved it (TOML).
    pub fn fetch_config(
        session: &zenoh::Session,
        run_id: &str,
        patience: Duration,
    ) -> Result<String, CommonError> {
        ask(session, &config_key(run_id), patience)
    }

    /// The first of `n` actor ids no other host has.
    pub fn fetch_ids(
        session: &zenoh::Session,
        run_id: &str,
        n: usize,
        patience: Duration,
    ) -> Result<u64, CommonError> {
        let text = ask(session, &format!("{}?n={n}", ids_key(run_id)), patience)?;
        text.trim().parse().map_err(|_| CommonError::Transport {
            what: "actor ids".into(),
            msg: format!("the learner host answered '{text}'"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The learner host listens only where asked; an actor host listens nowhere; scouting is
    /// off on both.
    #[test]
    fn nothing_listens_where_the_user_did_not_say() {
        let listen = zenoh_config(&BridgeRole::Listen("tcp/127.0.0.1:17447".into())).unwrap();
        let connect = zenoh_config(&BridgeRole::Connect("tcp/127.0.0.1:17447".into())).unwrap();
        let get = |c: &zenoh::Config, k: &str| c.get_json(k).unwrap();
        assert_eq!(
            get(&listen, "listen/endpoints"),
            r#"["tcp/127.0.0.1:17447"]"#
        );
        assert_eq!(get(&listen, "connect/endpoints"), "[]");
        assert_eq!(get(&connect, "listen/endpoints"), "[]");
        assert_eq!(
            get(&connect, "connect/endpoints"),
            r#"["tcp/127.0.0.1:17447"]"#
        );
        for c in [&listen, &connect] {
            assert_eq!(get(c, "scouting/multicast/enabled"), "false");
            assert_eq!(get(c, "scouting/gossip/enabled"), "false");
        }
    }
}
