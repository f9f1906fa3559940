//! The half of a bridge that sends: the newest local sample of each channel goes onto Zenoh as
//! soon as it is out and its slot is open (`link.*_hz` scaled by the pacing), on a thread of its
//! own with its own iceoryx2 node.
//!
//! The thread sleeps until the next slot of a channel holding a sample opens. Once the slot of
//! the station's main channel (the commands on the operator's side, the feedback on the robot's)
//! is open and nothing new is there, it waits on that channel's event instead
//! (`robot_command/event`, `robot_feedback/event`), so a sample leaves when its publisher says it
//! is out, not at the next tick. A publisher that does not notify is polled once per slot.

use crate::bridge::HostClock;
use anyhow::{anyhow, Result};
use crossbeam_channel::bounded;
use iceoryx2::port::listener::Listener;
use serde::Serialize;
use shm_types::ipc::{Ipc, Sub, Svc};
use shm_types::{now_ns, IpcConfig, LaserScan, RobotCommand, RobotFeedback, SimRoom, SimTruth, SimWorld};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use teleop_link::channels::{Channel, Side};
use teleop_link::config::LinkConfig;
use teleop_link::wire;
use zenoh::pubsub::Publisher;
use zenoh::Wait;

/// The main channel is polled at its slot rate for this long after a sample came that nobody
/// notified (a publisher that does not notify), and otherwise only this often (a notifying
/// publisher, or none at all).
const UNNOTIFIED_NS: u64 = 1_000_000_000;
const SILENT_POLL_NS: u64 = 50_000_000;

#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct OutCounts {
    /// samples put onto the link
    pub sent: u64,
    /// newer local samples came before the channel's next slot: only the newest goes
    pub thinned: u64,
    pub put_errors: u64,
    /// frame bytes put
    pub bytes: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct OutStats {
    pub channel: &'static str,
    #[serde(flatten)]
    pub counts: OutCounts,
}

/// What the sending thread reports when it stops.
#[derive(Debug, Clone, Default, Serialize)]
pub struct OutReport {
    pub outbound: Vec<OutStats>,
    /// wake-ups by the main channel's event, and by a slot or the poll
    pub woken_by_event: u64,
    pub woken_by_timer: u64,
}

/// What the loop and the sending thread share.
#[derive(Default)]
pub struct Shared {
    /// the pacing's scale (f64 bits), written by the loop on each probe's answer
    scale: AtomicU64,
    stop: AtomicBool,
}

impl Shared {
    pub fn set_scale(&self, s: f64) {
        self.scale.store(s.to_bits(), Ordering::Relaxed);
    }
    fn scale(&self) -> f64 {
        f64::from_bits(self.scale.load(Ordering::Relaxed))
    }
}

/// A sample type the bridge carries: plain bytes on the wire, a header, a stamp to rewrite, an
/// iceoryx2 payload.
pub trait Carried: wire::Plain + shm_types::ipc::Sample + teleop_link::accept::StampMut + std::fmt::Debug + iceoryx2::prelude::ZeroCopySend {}
impl<T: wire::Plain + shm_types::ipc::Sample + teleop_link::accept::StampMut + std::fmt::Debug + iceoryx2::prelude::ZeroCopySend> Carried for T {}

struct Out<T: Carried> {
    channel: Channel,
    sub: Sub<T>,
    publisher: Publisher<'static>,
    period_ns: u64,
    /// the pacing never makes the period longer than this
    floor_ns: u64,
    next_due: u64,
    pending: Option<T>,
    frame: u64,
    buf: Vec<u8>,
    counts: OutCounts,
}

trait Outlet {
    /// Takes what was published since, keeping the newest; true if there was any.
    fn take_new(&mut self) -> bool;
    /// Sends the newest if its slot is open, or opens within `early_ns` (the next slot stays
    /// where it was due, so the rate holds); true if it sent.
    fn send_due(&mut self, now: u64, host: HostClock, scale: f64, early_ns: u64) -> bool;
    /// When a sample held waits for its slot.
    fn waiting_until(&self) -> Option<u64>;
    fn next_due(&self) -> u64;
    /// the time between two slots at the pacing's `scale`
    fn slot_ns(&self, scale: f64) -> u64;
    fn stats(&self) -> OutStats;
}

impl<T: Carried> Outlet for Out<T> {
    fn take_new(&mut self) -> bool {
        let mut any = false;
        while let Ok(Some(s)) = self.sub.receive() {
            any = true;
            if self.pending.replace(*s).is_some() {
                self.counts.thinned += 1;
            }
        }
        any
    }
    fn send_due(&mut self, now: u64, host: HostClock, scale: f64, early_ns: u64) -> bool {
        if now + early_ns < self.next_due {
            return false;
        }
        let Some(mut s) = self.pending.take() else { return false };
        // on the slots' grid while within a slot of it, so a sample sent a little early or late
        // keeps the rate; after a pause, a slot from now
        let slot = self.slot_ns(scale);
        self.next_due = if now < self.next_due + slot { self.next_due + slot } else { now + slot };
        s.set_stamp(host.to_host(s.stamp_ns()));
        self.frame += 1;
        wire::encode(&mut self.buf, self.channel, host.to_host(now), self.frame, &s);
        match self.publisher.put(self.buf.clone()).wait() {
            Ok(()) => {
                self.counts.sent += 1;
                self.counts.bytes += self.buf.len() as u64;
            }
            Err(_) => self.counts.put_errors += 1,
        }
        true
    }
    fn waiting_until(&self) -> Option<u64> {
        self.pending.is_some().then_some(self.next_due)
    }
    fn next_due(&self) -> u64 {
        self.next_due
    }
    fn slot_ns(&self, scale: f64) -> u64 {
        teleop_link::pace::period(scale, self.period_ns, self.floor_ns)
    }
    fn stats(&self) -> OutStats {
        OutStats { channel: self.channel.name(), counts: self.counts }
    }
}

/// `express`: sent at once in a datagram of its own (commands and probes); otherwise Zenoh may
/// batch it with what else this tick puts (the robot's feedback, truth and scan share one).
pub fn publisher(session: &zenoh::Session, key: String, best_effort: bool, express: bool) -> Result<Publisher<'static>> {
    use zenoh::qos::{CongestionControl, Priority, Reliability};
    session
        .declare_publisher(key.clone())
        .congestion_control(CongestionControl::Drop)
        .priority(Priority::RealTime)
        .express(express)
        .reliability(if best_effort { Reliability::BestEffort } else { Reliability::Reliable })
        .wait()
        .map_err(|e| anyhow!("zenoh publisher `{key}`: {e}"))
}

/// The rate a channel is configured to go at.
pub fn hz(cfg: &LinkConfig, c: Channel) -> f64 {
    match c {
        Channel::RobotCommand => cfg.command_hz,
        Channel::RobotFeedback => cfg.feedback_hz,
        Channel::SimTruth => cfg.truth_hz,
        Channel::Laser => cfg.laser_hz,
        // the world as it comes (slower than the feedback)
        _ => cfg.feedback_hz,
    }
}

fn out<T: Carried>(ipc: &Ipc, session: &zenoh::Session, cfg: &LinkConfig, c: Channel) -> Result<Box<dyn Outlet>> {
    let floor_ns = match c {
        Channel::RobotCommand | Channel::RobotFeedback => (1e9 / cfg.min_hz) as u64,
        Channel::SimTruth => (1e9 / cfg.min_truth_hz) as u64,
        _ => u64::MAX,
    };
    Ok(Box::new(Out::<T> {
        channel: c,
        sub: ipc.subscriber::<T>(&c.service(&ipc.names))?,
        publisher: publisher(session, c.key(&cfg.key_prefix, Side::Robot), c.best_effort(), c == Channel::RobotCommand)?,
        period_ns: (1e9 / hz(cfg, c)) as u64,
        floor_ns,
        next_due: 0,
        pending: None,
        frame: 0,
        buf: Vec::with_capacity(wire::HEADER + size_of::<T>()),
        counts: OutCounts::default(),
    }))
}

pub struct Sender {
    handle: JoinHandle<Result<OutReport>>,
    shared: Arc<Shared>,
}

impl Sender {
    /// Starts the thread once its ports are open (their errors come back here).
    pub fn start(side: Side, cfg: &LinkConfig, ipc_cfg: &IpcConfig, session: &zenoh::Session, host: HostClock, scale: f64) -> Result<Sender> {
        let shared = Arc::new(Shared::default());
        shared.set_scale(scale);
        let (ready_tx, ready_rx) = bounded::<Result<()>>(1);
        let (cfg, ipc_cfg, session, sh) = (cfg.clone(), ipc_cfg.clone(), session.clone(), shared.clone());
        let handle = std::thread::Builder::new().name("link-out".into()).spawn(move || {
            let opened = open(side, &cfg, &ipc_cfg, &session);
            let (ipc, outlets, listener) = match opened {
                Ok(o) => {
                    let _ = ready_tx.send(Ok(()));
                    o
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(anyhow!("{e:#}")));
                    return Err(e);
                }
            };
            let r = send_loop(side, outlets, listener.as_ref(), host, &sh, &cfg);
            drop(ipc);
            Ok(r)
        })?;
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(Sender { handle, shared }),
            Ok(Err(e)) => Err(e),
            Err(_) => Err(anyhow!("the sending thread died while opening its ports")),
        }
    }

    pub fn shared(&self) -> &Shared {
        &self.shared
    }

    pub fn stop(self) -> Result<OutReport> {
        self.shared.stop.store(true, Ordering::Relaxed);
        self.handle.join().map_err(|_| anyhow!("the sending thread panicked"))?
    }
}

type Opened = (Ipc, Vec<Box<dyn Outlet>>, Option<Listener<Svc>>);

fn open(side: Side, cfg: &LinkConfig, ipc_cfg: &IpcConfig, session: &zenoh::Session) -> Result<Opened> {
    let ipc = Ipc::open_cfg(ipc_cfg, &format!("teleop-link-{}-out", side.name()))?;
    let mut outlets: Vec<Box<dyn Outlet>> = Vec::new();
    for c in Channel::sent_by(side) {
        outlets.push(match c {
            Channel::RobotCommand => out::<RobotCommand>(&ipc, session, cfg, c)?,
            Channel::RobotFeedback => out::<RobotFeedback>(&ipc, session, cfg, c)?,
            Channel::Laser => out::<LaserScan>(&ipc, session, cfg, c)?,
            Channel::SimTruth => out::<SimTruth>(&ipc, session, cfg, c)?,
            Channel::SimWorld => out::<SimWorld>(&ipc, session, cfg, c)?,
            Channel::SimRoom => out::<SimRoom>(&ipc, session, cfg, c)?,
            Channel::Ping | Channel::Pong => unreachable!("not a sample channel"),
        });
    }
    // the main channel is the first one sent (commands; the feedback)
    let listener = match Channel::sent_by(side).next().and_then(|c| c.event(&ipc.names)) {
        Some(e) => Some(ipc.listener(&e)?),
        None => None,
    };
    Ok((ipc, outlets, listener))
}

fn send_loop(side: Side, mut outlets: Vec<Box<dyn Outlet>>, listener: Option<&Listener<Svc>>, host: HostClock, sh: &Shared, cfg: &LinkConfig) -> OutReport {
    let tick_ns = Channel::sent_by(side).map(|c| (1e9 / hz(cfg, c)) as u64).min().unwrap_or(5_000_000);
    let (mut by_event, mut by_timer) = (0u64, 0u64);
    // a sample of the main channel that came without a notification, when
    let mut unnotified: Option<u64> = None;
    let mut notified = false;
    // between the last two samples of the main channel taken, ns
    let (mut last_take, mut main_interval) = (None::<u64>, 0u64);
    while !sh.stop.load(Ordering::Relaxed) && !shm_types::process::stop_requested() {
        let now = now_ns();
        let scale = sh.scale();
        let main_period = outlets.first().map_or(tick_ns, |o| o.slot_ns(scale));
        let mut main_sent = false;
        for (i, o) in outlets.iter_mut().enumerate() {
            if o.take_new() && i == 0 {
                main_interval = last_take.map_or(0, |t| now.saturating_sub(t));
                last_take = Some(now);
                if !notified {
                    unnotified = Some(now);
                }
            }
            // the others go with the main channel when their slot opens before its next one
            // would: one wake-up for the feedback, the truth and the scan of a tick
            let early = if i > 0 && main_sent { main_period } else { 0 };
            main_sent |= o.send_due(now, host, scale, early) && i == 0;
        }
        notified = false;
        let poll = if listener.is_none() || unnotified.is_some_and(|t| now.saturating_sub(t) < UNNOTIFIED_NS) { tick_ns } else { SILENT_POLL_NS };
        let main = outlets.first();
        let main_open = main.is_some_and(|o| o.waiting_until().is_none() && now >= o.next_due());
        // A publisher clearly slower than the main channel's slots (robot-proxy at 100 Hz against
        // 200 Hz) sends its next sample after the slot reopens: wait on its event right away.
        // A faster one (teleopd at 1 kHz) would wake us for every sample: sleep until the slot.
        let slower = 2 * main_interval > 3 * main_period && main.is_some_and(|o| o.waiting_until().is_none());
        // While the main channel's next sample is awaited, the others wait up to one of its
        // periods past their slot for it, and go with it.
        let grace = if main_open || slower { main_period.min(main_interval) } else { 0 };
        let mut wake = outlets.iter().skip(1).filter_map(|o| o.waiting_until()).map(|t| t + grace).fold(now + poll, u64::min);
        if let Some(t) = main.and_then(|o| o.waiting_until()) {
            wake = wake.min(t);
        }
        match listener {
            Some(l) if main_open || slower => {
                if shm_types::ipc::wait_readable(l, wake.saturating_sub(now_ns())) {
                    by_event += 1;
                } else {
                    by_timer += 1;
                }
            }
            _ => {
                if let Some(o) = main {
                    // the main channel's slot opens then: whatever is newest goes
                    wake = wake.min(o.next_due().max(now));
                }
                shm_types::sleep_until(wake);
                by_timer += 1;
            }
        }
        if let Some(l) = listener {
            // the notifications of the samples taken next
            let _ = l.try_wait(|_| notified = true);
        }
    }
    OutReport { outbound: outlets.iter().map(|o| o.stats()).collect(), woken_by_event: by_event, woken_by_timer: by_timer }
}
