//! Shared-memory transport between actors and the learner, built on iceoryx2.
//!
//! Every process of a run builds its services through [`open_services`], so whoever creates a
//! service first creates it with the same settings as everybody else (iceoryx2 fixes a service's
//! settings at creation). The transport is generic over the iceoryx2 service type:
//! [`Ipc`] (shared memory between processes) for real runs and [`InProcess`] for `--serial`
//! runs and tests — the same code path either way.
//!
//! Services of one run (all names start with `dail/<run id>/`):
//!
//! | service      | pattern | payload | from → to |
//! |--------------|---------|---------|-----------|
//! | `fragments`  | pub/sub | `[f32]` + [`FragmentHeader`] | actors → learner |
//! | `weights`    | pub/sub | `[f32]` + [`WeightsHeader`] (history 1) | learner → actors |
//! | `heartbeats` | pub/sub | [`Heartbeat`] | actors → learner |
//! | `eval-requests` | pub/sub | `[EvalShare]` + [`EvalRequest`] | learner → actors |
//! | `eval-results` | pub/sub | [`EvalEpisode`] | actors → learner |
//! | `to-learner` | event   | [`to_learner`] ids | actors → learner |
//! | `to-actors`  | event   | [`to_actors`] ids | learner → actors |
//!
//! Design rules that come from measurements on the target machine:
//! - nobody busy-polls: waiting happens on iceoryx2 event listeners with a timeout;
//! - pub/sub services use safe overflow, so a dead subscriber never blocks a publisher
//!   (a lost fragment shows up as a gap in [`FragmentHeader::seq`]);
//! - the weights service keeps a history of one sample, so an actor that attaches late still
//!   receives the current weights (the learner refreshes connections while it waits);
//! - service limits (publishers, subscribers, nodes) are sized from `transport.max_actors`.

use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::attribute::{AttributeKey, AttributeValue};
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;

use crate::error::CommonError;
use crate::wire::{
    to_actors, to_learner, EvalEpisode, EvalRequest, EvalShare, FragmentHeader, Heartbeat,
    WeightsHeader, LAYOUT_VERSION, MAX_EVENT_ID,
};

/// Inter-process transport (shared memory).
pub type Ipc = ipc::Service;
/// In-process transport (same API, heap memory, one thread).
pub type InProcess = local::Service;

/// Everything that decides how the services of a run are built.
#[derive(Debug, Clone, PartialEq)]
pub struct TransportSpec {
    /// Run id; scopes every service name.
    pub run_id: String,
    /// Task name; processes of another task are refused.
    pub task: String,
    /// Observation dimension of the learner domain.
    pub obs_dim: usize,
    /// Action dimension of the learner domain.
    pub act_dim: usize,
    /// Most actors that may join (sizes the services).
    pub max_actors: usize,
    /// The iceoryx2 domain (`config.global.prefix`) of this host's processes; empty: the
    /// default domain.
    pub domain: String,
    /// Depth of the learner's (or a bridge's) fragment queue.
    pub fragment_queue: usize,
}

impl TransportSpec {
    /// The transport settings of a run (identical in every process of it): the learner
    /// domain's shapes, from the env registry.
    pub fn for_run(cfg: &crate::config::Config, run_id: &str) -> Result<Self, CommonError> {
        let spec = crate::env_spec::env_spec(cfg.env_id())?;
        Ok(TransportSpec {
            run_id: run_id.to_string(),
            task: cfg.task.clone(),
            obs_dim: spec.obs_dim,
            act_dim: spec.action_space.dim(),
            max_actors: cfg.transport.max_actors,
            domain: cfg.transport.domain.clone(),
            fragment_queue: if cfg.transport.listen.is_empty() && cfg.transport.connect.is_empty() {
                FRAGMENT_QUEUE
            } else {
                cfg.transport.bridge_fragment_queue
            },
        })
    }

    /// The iceoryx2 configuration of this spec's domain: the global one, with the domain as
    /// its prefix when one is set.
    pub fn iceoryx_config(&self) -> Result<iceoryx2::config::Config, CommonError> {
        let mut config = iceoryx2::config::Config::global_config().clone();
        if !self.domain.is_empty() {
            config.global.prefix = FileName::new(self.domain.as_bytes())
                .map_err(|e| CommonError::transport(format!("domain '{}'", self.domain), e))?;
        }
        Ok(config)
    }

    /// The prefix every service name of this run starts with (`dail/<run id>/`).
    pub fn service_prefix(&self) -> String {
        format!("dail/{}/", self.run_id)
    }

    fn name(&self, leaf: &str) -> Result<ServiceName, CommonError> {
        let s = format!("{}{leaf}", self.service_prefix());
        ServiceName::new(&s).map_err(|e| CommonError::transport(format!("service name '{s}'"), e))
    }

    fn attributes(&self) -> Result<AttributeVerifier, CommonError> {
        let pairs = [
            ("dail.layout", LAYOUT_VERSION.to_string()),
            ("dail.task", self.task.clone()),
            ("dail.obs_dim", self.obs_dim.to_string()),
            ("dail.act_dim", self.act_dim.to_string()),
        ];
        let mut v = AttributeVerifier::new();
        for (k, val) in pairs {
            let key =
                AttributeKey::try_from(k).map_err(|e| CommonError::transport("attribute", e))?;
            let value = AttributeValue::try_from(val.as_str())
                .map_err(|e| CommonError::transport("attribute", e))?;
            v = v
                .require(&key, &value)
                .map_err(|e| CommonError::transport("attribute", e))?;
        }
        Ok(v)
    }
}

/// Checks a run id: it becomes part of shared-memory names.
pub fn validate_run_id(run_id: &str) -> Result<(), CommonError> {
    let ok = !run_id.is_empty()
        && run_id.len() <= 64
        && run_id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if ok {
        Ok(())
    } else {
        Err(CommonError::Config {
            origin: "run id".into(),
            msg: format!("'{run_id}' must be 1–64 characters of [A-Za-z0-9_-]"),
        })
    }
}

/// The process-wide "SIGINT or SIGTERM received" flag, registered on first use. It stays set,
/// so every loop that checks it sees the request.
pub fn termination_flag() -> &'static std::sync::Arc<std::sync::atomic::AtomicBool> {
    static FLAG: std::sync::OnceLock<std::sync::Arc<std::sync::atomic::AtomicBool>> =
        std::sync::OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            // Registration only fails for forbidden signals; these two are allowed.
            let _ = signal_hook::flag::register(sig, std::sync::Arc::clone(&flag));
        }
        flag
    })
}

type PubSub<S, P, H> = iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, P, H>;
type EventSvc<S> = iceoryx2::service::port_factory::event::PortFactory<S>;

/// The services of one run, opened (or created) with identical settings by every process.
pub struct Services<S: Service> {
    node: Node<S>,
    spec: TransportSpec,
    fragments: PubSub<S, [f32], FragmentHeader>,
    weights: PubSub<S, [f32], WeightsHeader>,
    heartbeats: PubSub<S, Heartbeat, ()>,
    eval_requests: PubSub<S, [EvalShare], EvalRequest>,
    eval_results: PubSub<S, EvalEpisode, ()>,
    to_learner: EventSvc<S>,
    to_actors: EventSvc<S>,
}

/// Subscriber-side queue depth of the fragment service, per actor, on one machine (a host with
/// a bridge has `transport.bridge_fragment_queue`).
pub const FRAGMENT_QUEUE: usize = 16;

/// Subscriber-side queue depth of the evaluation results: one sample per episode, drained by
/// the learner while it waits, so a whole evaluation of this many episodes fits even if the
/// learner is busy meanwhile (the learner's final evaluation is 100 episodes by default).
pub const EVAL_RESULT_QUEUE: usize = 1024;

fn pubsub_error(what: &str, e: PublishSubscribeOpenOrCreateError) -> CommonError {
    let hint = match e {
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
            iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError::IncompatibleAttributes,
        ) => " (another task, observation layout or program version uses this run id)",
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
            iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError::IncompatibleTypes,
        ) => " (the message types differ: a process of another program version)",
        _ => "",
    };
    CommonError::Transport {
        what: what.to_string(),
        msg: format!("{e:?}{hint}"),
    }
}

/// Builds (or opens) every service of the run. `node_name` labels this process in iceoryx2's
/// node list (e.g. `learner`, `actor-3`).
pub fn open_services<S: Service>(
    spec: &TransportSpec,
    node_name: &str,
) -> Result<Services<S>, CommonError> {
    validate_run_id(&spec.run_id)?;
    termination_flag();
    let name = NodeName::new(node_name).map_err(|e| CommonError::transport("node name", e))?;
    let node = NodeBuilder::new()
        .config(&spec.iceoryx_config()?)
        .name(&name)
        // iceoryx2's own flag is reset by every read (one reader consumes it for all), so
        // termination is tracked by `termination_flag` instead.
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .map_err(|e| CommonError::transport("node", e))?;
    let attrs = spec.attributes()?;
    let max_nodes = spec.max_actors + 8;
    let max_ports = spec.max_actors + 4;

    let svc = spec.name("fragments")?;
    let fragments = node
        .service_builder(&svc)
        .publish_subscribe::<[f32]>()
        .user_header::<FragmentHeader>()
        .max_publishers(max_ports)
        .max_subscribers(2)
        .max_nodes(max_nodes)
        .subscriber_max_buffer_size(spec.fragment_queue.max(FRAGMENT_QUEUE))
        .subscriber_max_borrowed_samples(2)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create_with_attributes(&attrs)
        .map_err(|e| pubsub_error(&format!("service {svc}"), e))?;

    let svc = spec.name("weights")?;
    let weights = node
        .service_builder(&svc)
        .publish_subscribe::<[f32]>()
        .user_header::<WeightsHeader>()
        .max_publishers(2)
        .max_subscribers(max_ports)
        .max_nodes(max_nodes)
        .subscriber_max_buffer_size(2)
        // `latest_weights` holds the newest sample while it receives the next one.
        .subscriber_max_borrowed_samples(2)
        .history_size(1)
        .enable_safe_overflow(true)
        .open_or_create_with_attributes(&attrs)
        .map_err(|e| pubsub_error(&format!("service {svc}"), e))?;

    let svc = spec.name("heartbeats")?;
    let heartbeats = node
        .service_builder(&svc)
        .publish_subscribe::<Heartbeat>()
        .max_publishers(max_ports)
        .max_subscribers(2)
        .max_nodes(max_nodes)
        .subscriber_max_buffer_size(8)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create_with_attributes(&attrs)
        .map_err(|e| pubsub_error(&format!("service {svc}"), e))?;

    let svc = spec.name("eval-requests")?;
    let eval_requests = node
        .service_builder(&svc)
        .publish_subscribe::<[EvalShare]>()
        .user_header::<EvalRequest>()
        .max_publishers(2)
        .max_subscribers(max_ports)
        .max_nodes(max_nodes)
        // A request and a reassignment may both be waiting for a busy actor.
        .subscriber_max_buffer_size(8)
        .subscriber_max_borrowed_samples(1)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create_with_attributes(&attrs)
        .map_err(|e| pubsub_error(&format!("service {svc}"), e))?;

    let svc = spec.name("eval-results")?;
    let eval_results = node
        .service_builder(&svc)
        .publish_subscribe::<EvalEpisode>()
        .max_publishers(max_ports)
        .max_subscribers(2)
        .max_nodes(max_nodes)
        .subscriber_max_buffer_size(EVAL_RESULT_QUEUE)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create_with_attributes(&attrs)
        .map_err(|e| pubsub_error(&format!("service {svc}"), e))?;

    let event = |leaf: &str| -> Result<EventSvc<S>, CommonError> {
        let svc = spec.name(leaf)?;
        node.service_builder(&svc)
            .event()
            .max_notifiers(max_ports)
            .max_listeners(max_ports)
            .max_nodes(max_nodes)
            .event_id_max_value(MAX_EVENT_ID)
            .open_or_create_with_attributes(&attrs)
            .map_err(|e| CommonError::transport(format!("service {svc}"), e))
    };
    let to_learner = event("to-learner")?;
    let to_actors = event("to-actors")?;
    Ok(Services {
        node,
        spec: spec.clone(),
        fragments,
        weights,
        heartbeats,
        eval_requests,
        eval_results,
        to_learner,
        to_actors,
    })
}

impl<S: Service> Services<S> {
    /// The spec these services were built from.
    pub fn spec(&self) -> &TransportSpec {
        &self.spec
    }

    /// True once SIGINT/SIGTERM reached this process (and from then on).
    pub fn termination_requested(&self) -> bool {
        termination_flag().load(std::sync::atomic::Ordering::SeqCst)
    }

    /// A listener on each of the run's two event services (`to-learner`, `to-actors`): the
    /// bridge wakes on what the processes of its host signal.
    pub fn event_listeners(&self) -> Result<[Listener<S>; 2], CommonError> {
        let listen = |svc: &EventSvc<S>| {
            svc.listener_builder()
                .create()
                .map_err(|e| CommonError::transport("bridge listener", e))
        };
        Ok([listen(&self.to_learner)?, listen(&self.to_actors)?])
    }

    /// Removes shared-memory resources left behind by dead processes (of any run).
    pub fn cleanup_dead_nodes(&self) -> (usize, usize) {
        let s = self.node.try_cleanup_dead_nodes();
        (s.cleanups as usize, s.failed_cleanups as usize)
    }
}

/// The learner's ports.
pub struct LearnerPorts<S: Service> {
    services: Services<S>,
    fragments: Subscriber<S, [f32], FragmentHeader>,
    heartbeats: Subscriber<S, Heartbeat, ()>,
    eval_results: Subscriber<S, EvalEpisode, ()>,
    weights: Publisher<S, [f32], WeightsHeader>,
    eval_requests: Publisher<S, [EvalShare], EvalRequest>,
    listener: Listener<S>,
    notifier: Notifier<S>,
}

impl<S: Service> LearnerPorts<S> {
    /// Opens the services and the learner's ports; `weights_len` is the length of the weights
    /// payload (parameters + normaliser statistics).
    pub fn new(spec: &TransportSpec, weights_len: usize) -> Result<Self, CommonError> {
        let services = open_services::<S>(spec, "learner")?;
        let fragments = services
            .fragments
            .subscriber_builder()
            .create()
            .map_err(|e| CommonError::transport("fragment subscriber", e))?;
        let heartbeats = services
            .heartbeats
            .subscriber_builder()
            .create()
            .map_err(|e| CommonError::transport("heartbeat subscriber", e))?;
        let eval_results = services
            .eval_results
            .subscriber_builder()
            .create()
            .map_err(|e| CommonError::transport("eval result subscriber", e))?;
        let weights = services
            .weights
            .publisher_builder()
            .initial_max_slice_len(weights_len)
            // GAMA-PA's adapted policy, published for its final evaluation, is larger.
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .max_loaned_samples(1)
            .create()
            .map_err(|e| CommonError::transport("weights publisher", e))?;
        let eval_requests = services
            .eval_requests
            .publisher_builder()
            .initial_max_slice_len(spec.max_actors.max(1))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .max_loaned_samples(1)
            .create()
            .map_err(|e| CommonError::transport("eval request publisher", e))?;
        let listener = services
            .to_learner
            .listener_builder()
            .create()
            .map_err(|e| CommonError::transport("learner listener", e))?;
        let notifier = services
            .to_actors
            .notifier_builder()
            .create()
            .map_err(|e| CommonError::transport("learner notifier", e))?;
        Ok(Self {
            services,
            fragments,
            heartbeats,
            eval_results,
            weights,
            eval_requests,
            listener,
            notifier,
        })
    }

    /// The run's services.
    pub fn services(&self) -> &Services<S> {
        &self.services
    }

    /// Publishes an evaluation request (`shares` says which actor runs which episodes) and
    /// wakes the actors. Returns the number of actors it reached.
    pub fn request_eval(
        &self,
        header: EvalRequest,
        shares: &[EvalShare],
    ) -> Result<usize, CommonError> {
        let _ = self.eval_requests.update_connections();
        let mut sample = self
            .eval_requests
            .loan_slice_uninit(shares.len())
            .map_err(|e| CommonError::transport("loan eval request", e))?;
        *sample.user_header_mut() = header;
        let sample = sample.write_from_slice(shares);
        let receivers = sample
            .send()
            .map_err(|e| CommonError::transport("send eval request", e))?;
        self.notifier
            .notify_with_custom_event_id(EventId::new(to_actors::EVAL_REQUEST))
            .map_err(|e| CommonError::transport("notify actors", e))?;
        Ok(receivers)
    }

    /// Hands every queued evaluation episode to `f`.
    pub fn drain_eval_results(
        &self,
        mut f: impl FnMut(&EvalEpisode),
    ) -> Result<usize, CommonError> {
        let mut n = 0;
        while let Some(sample) = self
            .eval_results
            .receive()
            .map_err(|e| CommonError::transport("receive eval result", e))?
        {
            f(sample.payload());
            n += 1;
        }
        Ok(n)
    }

    /// Connects the weights publisher to subscribers that attached since the last call, which
    /// delivers them the history sample (the current weights).
    pub fn refresh_connections(&self) {
        let _ = self.weights.update_connections();
    }

    /// Delivers the history sample (the current weights) to subscribers that attached since
    /// the last call and wakes the actors to take it. Without the wake-up an actor that joined
    /// after the weights went out would hold them unread until its own heartbeat timer ends
    /// its wait (`transport.heartbeat_ms`, 200 ms by default, at every start).
    pub fn offer_history(&self) -> Result<(), CommonError> {
        self.refresh_connections();
        self.notifier
            .notify_with_custom_event_id(EventId::new(to_actors::WEIGHTS))
            .map_err(|e| CommonError::transport("notify actors", e))?;
        Ok(())
    }

    /// Blocks until an actor signals (fragment or heartbeat) or `timeout` passes. Also refreshes
    /// the weights publisher's connections so late subscribers receive the history sample.
    pub fn wait(&self, timeout: Duration) -> Result<(), CommonError> {
        self.refresh_connections();
        match self.listener.timed_wait(|_| {}, timeout) {
            Ok(_) => Ok(()),
            // EINTR: a signal arrived; the caller checks termination.
            Err(_) if self.services.termination_requested() => Ok(()),
            Err(e) => Err(CommonError::transport("learner wait", e)),
        }
    }

    /// Hands every queued fragment to `f` (header, rows) straight from shared memory, then
    /// releases it. Returns how many were handed over.
    pub fn drain_fragments(
        &self,
        mut f: impl FnMut(&FragmentHeader, &[f32]),
    ) -> Result<usize, CommonError> {
        let mut n = 0;
        while let Some(sample) = self
            .fragments
            .receive()
            .map_err(|e| CommonError::transport("receive fragment", e))?
        {
            f(sample.user_header(), sample.payload());
            n += 1;
        }
        Ok(n)
    }

    /// Hands every queued heartbeat to `f`.
    pub fn drain_heartbeats(&self, mut f: impl FnMut(&Heartbeat)) -> Result<usize, CommonError> {
        let mut n = 0;
        while let Some(sample) = self
            .heartbeats
            .receive()
            .map_err(|e| CommonError::transport("receive heartbeat", e))?
        {
            f(sample.payload());
            n += 1;
        }
        Ok(n)
    }

    /// Publishes weights: `fill` writes the payload (`len` floats) in place in shared memory.
    /// Returns the number of actors it reached (0 before any actor attached; the history sample
    /// still reaches them later).
    pub fn publish_weights(
        &self,
        header: WeightsHeader,
        len: usize,
        fill: impl FnOnce(&mut [f32]),
    ) -> Result<usize, CommonError> {
        let mut sample = self
            .weights
            .loan_slice(len)
            .map_err(|e| CommonError::transport("loan weights", e))?;
        *sample.user_header_mut() = header;
        fill(sample.payload_mut());
        let receivers = sample
            .send()
            .map_err(|e| CommonError::transport("send weights", e))?;
        self.notifier
            .notify_with_custom_event_id(EventId::new(to_actors::WEIGHTS))
            .map_err(|e| CommonError::transport("notify actors", e))?;
        Ok(receivers)
    }
}

/// An actor's ports.
pub struct ActorPorts<S: Service> {
    services: Services<S>,
    fragments: Publisher<S, [f32], FragmentHeader>,
    heartbeats: Publisher<S, Heartbeat, ()>,
    eval_results: Publisher<S, EvalEpisode, ()>,
    weights: Subscriber<S, [f32], WeightsHeader>,
    eval_requests: Subscriber<S, [EvalShare], EvalRequest>,
    listener: Listener<S>,
    notifier: Notifier<S>,
}

impl<S: Service> ActorPorts<S> {
    /// Opens the services and the actor's ports; `max_fragment_len` bounds a fragment payload.
    pub fn new(
        spec: &TransportSpec,
        actor_id: usize,
        max_fragment_len: usize,
    ) -> Result<Self, CommonError> {
        let services = open_services::<S>(spec, &format!("actor-{actor_id}"))?;
        let fragments = services
            .fragments
            .publisher_builder()
            .initial_max_slice_len(max_fragment_len)
            .max_loaned_samples(1)
            .create()
            .map_err(|e| CommonError::transport("fragment publisher", e))?;
        let heartbeats = services
            .heartbeats
            .publisher_builder()
            .create()
            .map_err(|e| CommonError::transport("heartbeat publisher", e))?;
        let eval_results = services
            .eval_results
            .publisher_builder()
            .create()
            .map_err(|e| CommonError::transport("eval result publisher", e))?;
        let weights = services
            .weights
            .subscriber_builder()
            .create()
            .map_err(|e| CommonError::transport("weights subscriber", e))?;
        let eval_requests = services
            .eval_requests
            .subscriber_builder()
            .create()
            .map_err(|e| CommonError::transport("eval request subscriber", e))?;
        let listener = services
            .to_actors
            .listener_builder()
            .create()
            .map_err(|e| CommonError::transport("actor listener", e))?;
        let notifier = services
            .to_learner
            .notifier_builder()
            .create()
            .map_err(|e| CommonError::transport("actor notifier", e))?;
        Ok(Self {
            services,
            fragments,
            heartbeats,
            eval_results,
            weights,
            eval_requests,
            listener,
            notifier,
        })
    }

    /// The run's services.
    pub fn services(&self) -> &Services<S> {
        &self.services
    }

    /// Hands every queued evaluation request (header and shares) to `f`, oldest first.
    pub fn drain_eval_requests(
        &self,
        mut f: impl FnMut(&EvalRequest, &[EvalShare]),
    ) -> Result<usize, CommonError> {
        let mut n = 0;
        while let Some(sample) = self
            .eval_requests
            .receive()
            .map_err(|e| CommonError::transport("receive eval request", e))?
        {
            f(sample.user_header(), sample.payload());
            n += 1;
        }
        Ok(n)
    }

    /// Publishes one evaluation episode's result and wakes the learner.
    pub fn send_eval_result(&self, episode: EvalEpisode) -> Result<(), CommonError> {
        self.eval_results
            .send_copy(episode)
            .map_err(|e| CommonError::transport("send eval result", e))?;
        self.notifier
            .notify_with_custom_event_id(EventId::new(to_learner::EVAL_RESULT))
            .map_err(|e| CommonError::transport("notify learner", e))?;
        Ok(())
    }

    /// Blocks until the learner signals or `timeout` passes (zero: takes what is pending
    /// without blocking). Returns how many of the learner's wake-ups it took (0: the timeout
    /// passed, or a signal arrived).
    pub fn wait(&self, timeout: Duration) -> Result<usize, CommonError> {
        let mut wakeups = 0;
        let count = |_| wakeups += 1;
        let waited = if timeout.is_zero() {
            self.listener.try_wait(count)
        } else {
            self.listener.timed_wait(count, timeout)
        };
        match waited {
            Ok(_) => Ok(wakeups),
            Err(_) if self.services.termination_requested() => Ok(wakeups),
            Err(e) => Err(CommonError::transport("actor wait", e)),
        }
    }

    /// Drains the weights queue and hands only the newest sample to `f`. Returns `false` when
    /// nothing new arrived.
    pub fn latest_weights(
        &self,
        f: impl FnOnce(&WeightsHeader, &[f32]),
    ) -> Result<bool, CommonError> {
        let mut newest = None;
        while let Some(s) = self
            .weights
            .receive()
            .map_err(|e| CommonError::transport("receive weights", e))?
        {
            newest = Some(s);
        }
        match newest {
            Some(s) => {
                f(s.user_header(), s.payload());
                Ok(true)
            }
            None => Ok(false),
        }
    }

    /// Loans a fragment of `len` floats in shared memory, lets `fill` write header and rows in
    /// place, sends it and wakes the learner. Returns the number of receivers and `fill`'s result.
    pub fn send_fragment<R>(
        &self,
        len: usize,
        fill: impl FnOnce(&mut FragmentHeader, &mut [f32]) -> R,
    ) -> Result<(usize, R), CommonError> {
        let mut sample = self
            .fragments
            .loan_slice(len)
            .map_err(|e| CommonError::transport("loan fragment", e))?;
        let mut header = FragmentHeader {
            layout_version: LAYOUT_VERSION,
            ..FragmentHeader::default()
        };
        let r = fill(&mut header, sample.payload_mut());
        *sample.user_header_mut() = header;
        let receivers = sample
            .send()
            .map_err(|e| CommonError::transport("send fragment", e))?;
        self.notifier
            .notify_with_custom_event_id(EventId::new(to_learner::FRAGMENT))
            .map_err(|e| CommonError::transport("notify learner", e))?;
        Ok((receivers, r))
    }

    /// Publishes a heartbeat and wakes the learner.
    pub fn heartbeat(&self, hb: Heartbeat) -> Result<(), CommonError> {
        self.heartbeats
            .send_copy(hb)
            .map_err(|e| CommonError::transport("send heartbeat", e))?;
        self.notifier
            .notify_with_custom_event_id(EventId::new(to_learner::HEARTBEAT))
            .map_err(|e| CommonError::transport("notify learner", e))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::run_tag;

    fn spec(run: &str) -> TransportSpec {
        TransportSpec {
            run_id: run.to_string(),
            task: "cartpole".into(),
            obs_dim: 4,
            act_dim: 1,
            max_actors: 4,
            domain: String::new(),
            fragment_queue: FRAGMENT_QUEUE,
        }
    }

    fn round_trip<S: Service>(run: &str) {
        let spec = spec(run);
        let learner = LearnerPorts::<S>::new(&spec, 8).unwrap();
        // Weights published before the actor attaches reach it through the history sample.
        let header = WeightsHeader {
            layout_version: LAYOUT_VERSION,
            run_tag: run_tag(run),
            policy_version: 7,
            n_params: 8,
            ..Default::default()
        };
        assert_eq!(
            learner
                .publish_weights(header, 8, |p| p.copy_from_slice(&[1.0; 8]))
                .unwrap(),
            0
        );
        let actor = ActorPorts::<S>::new(&spec, 0, 64).unwrap();
        learner.wait(Duration::from_millis(1)).unwrap();
        let mut got = None;
        for _ in 0..100 {
            if actor
                .latest_weights(|h, p| got = Some((h.policy_version, p.to_vec())))
                .unwrap()
            {
                break;
            }
            learner.wait(Duration::from_millis(5)).unwrap();
        }
        let (v, p) = got.expect("history sample delivered to a late subscriber");
        assert_eq!(v, 7);
        assert_eq!(p, vec![1.0; 8]);

        let (receivers, ()) = actor
            .send_fragment(6, |h, rows| {
                h.policy_version = 7;
                h.seq = 3;
                rows.copy_from_slice(&[0.5, 1.5, 2.5, 3.5, 4.5, 5.5]);
            })
            .unwrap();
        assert_eq!(receivers, 1);
        learner.wait(Duration::from_millis(100)).unwrap();
        let mut frags = vec![];
        learner
            .drain_fragments(|h, rows| frags.push((*h, rows.to_vec())))
            .unwrap();
        assert_eq!(frags.len(), 1);
        assert_eq!(frags[0].0.seq, 3);
        assert_eq!(frags[0].0.layout_version, LAYOUT_VERSION);
        assert_eq!(frags[0].1[5], 5.5);

        actor
            .heartbeat(Heartbeat {
                actor_id: 0,
                pid: 42,
                ..Default::default()
            })
            .unwrap();
        let mut pids = vec![];
        learner.drain_heartbeats(|h| pids.push(h.pid)).unwrap();
        assert_eq!(pids, vec![42]);
    }

    #[test]
    fn in_process_round_trip() {
        round_trip::<InProcess>(&format!("t-local-{}", std::process::id()));
    }

    #[test]
    fn ipc_round_trip() {
        round_trip::<Ipc>(&format!("t-ipc-{}", std::process::id()));
    }

    #[test]
    fn another_task_is_refused() {
        let run = format!("t-refuse-{}", std::process::id());
        let _learner = LearnerPorts::<Ipc>::new(&spec(&run), 8).unwrap();
        let mut other = spec(&run);
        other.task = "acrobot".into();
        let err = match ActorPorts::<Ipc>::new(&other, 0, 64) {
            Ok(_) => panic!("an actor of another task joined"),
            Err(e) => e.to_string(),
        };
        assert!(err.contains("another task"), "{err}");
    }

    #[test]
    fn bad_run_ids_are_refused() {
        assert!(validate_run_id("ok-run_1").is_ok());
        for bad in ["", "a/b", "with space", &"x".repeat(65)] {
            assert!(validate_run_id(bad).is_err(), "{bad}");
        }
    }
}
