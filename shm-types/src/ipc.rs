//! How a stack opens its iceoryx2 services. The service settings are part of the contract
//! between processes (iceoryx2 refuses to open a service whose settings or payload type
//! differ), so they live here, once.

use crate::{check_stamp, Invalid, ServiceNames, LATEST_VALUE_BUFFER, MAX_NODES, MAX_PUBLISHERS, MAX_SUBSCRIBERS};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::fmt::Debug;

pub type Svc = ipc::Service;
pub type Pub<T> = Publisher<Svc, T, ()>;
pub type Sub<T> = Subscriber<Svc, T, ()>;

/// One process's iceoryx2 node for one stack, of service type `S`.
pub struct IpcOf<S: Service> {
    pub node: Node<S>,
    pub names: ServiceNames,
}

/// The node every process uses: its ports stay on the thread that made them.
pub type Ipc = IpcOf<Svc>;
/// A node whose ports may be shared between threads (iceoryx2's `ipc_threadsafe`: the same
/// shared memory and events as `ipc`, its internals behind a mutex), so they talk to every other
/// process's ports. For a publisher fed from a library's callback threads (the link's bridge).
pub type IpcShared = IpcOf<ipc_threadsafe::Service>;

fn err(what: &str, e: impl Debug) -> anyhow::Error {
    anyhow::anyhow!("iceoryx2: {what}: {e:?}")
}

/// The iceoryx2 configuration of a stack: its file prefix and, if set, its root path.
pub fn iceoryx_config(cfg: &crate::IpcConfig) -> anyhow::Result<Config> {
    let mut config = Config::default();
    config.global.prefix = FileName::new(ServiceNames::new(&cfg.prefix).file_prefix().as_bytes()).map_err(|e| err("file prefix", e))?;
    if !cfg.root_path.is_empty() {
        config.global.set_root_path(&Path::new(cfg.root_path.as_bytes()).map_err(|e| err("ipc.root_path", e))?);
    }
    Ok(config)
}

impl<S: Service> IpcOf<S> {
    /// Opens a node whose files carry this stack's prefix. Signal handling stays ours
    /// (`process::signals`), so iceoryx2 installs no handlers of its own.
    pub fn open(prefix: &str, node_name: &str) -> anyhow::Result<Self> {
        Self::open_cfg(&crate::IpcConfig { prefix: prefix.into(), ..Default::default() }, node_name)
    }

    /// As [`Ipc::open`], with the root path of `[ipc]` too.
    pub fn open_cfg(cfg: &crate::IpcConfig, node_name: &str) -> anyhow::Result<Self> {
        let names = ServiceNames::new(&cfg.prefix);
        let config = iceoryx_config(cfg)?;
        let node = NodeBuilder::new()
            .name(&NodeName::new(node_name).map_err(|e| err("node name", e))?)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<S>()
            .map_err(|e| err("create node", e))?;
        Ok(Self { node, names })
    }

    fn pubsub<T: Debug + ZeroCopySend + 'static>(
        &self,
        name: &str,
    ) -> anyhow::Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, T, ()>> {
        let sn = ServiceName::new(name).map_err(|e| err("service name", e))?;
        self.node
            .service_builder(&sn)
            .publish_subscribe::<T>()
            // Never turn safe overflow off: with it off a dead subscriber blocks send().
            .enable_safe_overflow(true)
            .subscriber_max_buffer_size(LATEST_VALUE_BUFFER)
            .history_size(0)
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .open_or_create()
            .map_err(|e| err(&format!("open service `{name}` (a peer built with another sample layout?)"), e))
    }

    pub fn publisher<T: Debug + ZeroCopySend + 'static>(&self, name: &str) -> anyhow::Result<Publisher<S, T, ()>> {
        self.pubsub::<T>(name)?.publisher_builder().create().map_err(|e| err(&format!("publisher `{name}`"), e))
    }

    pub fn subscriber<T: Debug + ZeroCopySend + 'static>(&self, name: &str) -> anyhow::Result<Subscriber<S, T, ()>> {
        self.pubsub::<T>(name)?.subscriber_builder().create().map_err(|e| err(&format!("subscriber `{name}`"), e))
    }

    fn event(&self, name: &str) -> anyhow::Result<iceoryx2::service::port_factory::event::PortFactory<S>> {
        let sn = ServiceName::new(name).map_err(|e| err("service name", e))?;
        self.node
            .service_builder(&sn)
            .event()
            .max_notifiers(MAX_PUBLISHERS)
            .max_listeners(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .open_or_create()
            .map_err(|e| err(&format!("open event `{name}`"), e))
    }

    pub fn notifier(&self, name: &str) -> anyhow::Result<Notifier<S>> {
        self.event(name)?.notifier_builder().create().map_err(|e| err(&format!("notifier `{name}`"), e))
    }

    pub fn listener(&self, name: &str) -> anyhow::Result<Listener<S>> {
        self.event(name)?.listener_builder().create().map_err(|e| err(&format!("listener `{name}`"), e))
    }
}

/// Sleeps until `listener` has a notification or `timeout_ns` pass, and says whether it has one
/// (the caller drains it with `try_wait`). ppoll on its socket: an hrtimer, where the socket's
/// own receive timeout counts in jiffies and would overshoot a sub-millisecond budget.
pub fn wait_readable(listener: &Listener<Svc>, timeout_ns: u64) -> bool {
    // SAFETY: the descriptor stays open as long as the listener, which outlives this call.
    let fd = unsafe { listener.file_descriptor().native_handle() };
    let mut pfd = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
    let ts = libc::timespec { tv_sec: (timeout_ns / 1_000_000_000) as libc::time_t, tv_nsec: (timeout_ns % 1_000_000_000) as libc::c_long };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
    unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) > 0 }
}

/// Publishes one sample by value (a 0.4 µs copy into shared memory, no allocation). Fails only
/// when the shared memory is exhausted or corrupt.
pub fn send<S: Service, T: Debug + ZeroCopySend + Copy + 'static>(p: &Publisher<S, T, ()>, v: T) -> Result<(), String> {
    match p.loan_uninit() {
        Ok(s) => s.write_payload(v).send().map(|_| ()).map_err(|e| format!("{e:?}")),
        Err(e) => Err(format!("{e:?}")),
    }
}

/// What every sample header offers a receiver.
pub trait Sample: Copy {
    fn seq(&self) -> u64;
    fn stamp_ns(&self) -> u64;
    fn validate(&self) -> Result<(), Invalid>;

    /// Where the sample's age counts from when it arrives at `now_ns`: its stamp (all processes
    /// share CLOCK_MONOTONIC) or its arrival, whichever is earlier. A receiver that stalled does
    /// not give an old sample a whole new timeout, and a stamp ahead of arrival buys nothing.
    fn age_origin(&self, now_ns: u64) -> u64 {
        self.stamp_ns().min(now_ns)
    }
}

macro_rules! impl_sample {
    ($($t:ty),*) => {$(
        impl Sample for $t {
            fn seq(&self) -> u64 { self.seq }
            fn stamp_ns(&self) -> u64 { self.stamp_ns }
            fn validate(&self) -> Result<(), Invalid> { <$t>::validate(self) }
        }
    )*};
}
impl_sample!(
    crate::StylusState,
    crate::ForceCommand,
    crate::RobotCommand,
    crate::RobotFeedback,
    crate::SimTruth,
    crate::LaserScan,
    crate::SimWorld,
    crate::SimRoom,
    crate::LinkStatus
);

impl Sample for crate::HapticStats {
    fn seq(&self) -> u64 {
        self.seq
    }
    fn stamp_ns(&self) -> u64 {
        self.stamp_ns
    }
    fn validate(&self) -> Result<(), Invalid> {
        Ok(())
    }
}

/// Counters of one receiving port, reported in summaries.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct InboxCounts {
    /// samples taken off the port
    pub received: u64,
    /// invalid (non-finite, out of range, bad stamp) or replayed (sequence not increasing)
    pub rejected: u64,
    /// a publisher restarted (sequence went back but time went on): accepted, counted
    pub restarts: u64,
}

/// The acceptance rule every receiver applies, apart from the port so it can be tested and
/// fuzzed without shared memory: valid, stamped in the past, and newer than what came before.
#[derive(Debug, Clone, Copy, Default)]
pub struct Gate {
    last_seq: u64,
    last_stamp: u64,
    pub counts: InboxCounts,
}

impl Gate {
    pub fn admit<T: Sample>(&mut self, s: &T, now_ns: u64) -> Result<(), Invalid> {
        self.counts.received += 1;
        let verdict = s.validate().and_then(|_| check_stamp(s.stamp_ns(), now_ns)).and_then(|_| {
            if s.seq() > self.last_seq && s.stamp_ns() >= self.last_stamp {
                Ok(())
            } else if s.stamp_ns() > self.last_stamp {
                // A restarted publisher counts from 1 again; its clock did not go back.
                self.counts.restarts += 1;
                Ok(())
            } else {
                Err(Invalid::Replayed)
            }
        });
        match verdict {
            Ok(()) => {
                self.last_seq = s.seq();
                self.last_stamp = s.stamp_ns();
                Ok(())
            }
            Err(e) => {
                self.counts.rejected += 1;
                Err(e)
            }
        }
    }
}

/// A latest-value receiver: drains the port without blocking and keeps the newest sample
/// that passed the [`Gate`].
pub struct Inbox<T: Debug + ZeroCopySend + Sample + 'static> {
    sub: Sub<T>,
    pub gate: Gate,
    /// the most recent rejection, for a log line outside the hot path
    pub last_error: Option<Invalid>,
}

impl<T: Debug + ZeroCopySend + Sample + 'static> Inbox<T> {
    pub fn new(sub: Sub<T>) -> Self {
        Self { sub, gate: Gate::default(), last_error: None }
    }

    /// The newest admitted sample that arrived since the last call, if any.
    pub fn poll(&mut self, now_ns: u64) -> Option<T> {
        let mut newest = None;
        loop {
            match self.sub.receive() {
                Ok(Some(sample)) => {
                    let v: T = *sample;
                    match self.gate.admit(&v, now_ns) {
                        Ok(()) => newest = Some(v),
                        Err(e) => self.last_error = Some(e),
                    }
                }
                Ok(None) => return newest,
                Err(_) => {
                    self.gate.counts.rejected += 1;
                    return newest;
                }
            }
        }
    }

    pub fn counts(&self) -> InboxCounts {
        self.gate.counts
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{DeviceStatus, StylusState};

    fn s(seq: u64, stamp: u64) -> StylusState {
        StylusState { seq, stamp_ns: stamp, status: DeviceStatus::Ok as u32, ..Default::default() }
    }

    #[test]
    fn gate_accepts_increasing_rejects_replay_and_garbage() {
        let mut g = Gate::default();
        assert!(g.admit(&s(1, 100), 1000).is_ok());
        assert!(g.admit(&s(2, 200), 1000).is_ok());
        assert_eq!(g.admit(&s(2, 200), 1000), Err(Invalid::Replayed));
        assert_eq!(g.admit(&s(1, 150), 1000), Err(Invalid::Replayed));
        let mut bad = s(3, 300);
        bad.joints[0] = f64::NAN;
        assert_eq!(g.admit(&bad, 1000), Err(Invalid::NonFinite("joints")));
        // restart: sequence starts over, time moved on
        assert!(g.admit(&s(1, 400), 1000).is_ok());
        assert_eq!(g.counts, InboxCounts { received: 6, rejected: 3, restarts: 1 });
    }
}
