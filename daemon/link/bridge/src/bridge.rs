//! One station's bridge: the newest sample of each channel this station sends goes onto Zenoh at
//! its rate; what arrives from the other station is judged ([`teleop_link::accept`]), restamped
//! with its arrival and published on the local iceoryx2 service of the same name. Clock probes
//! go both ways all the time.
//!
//! One thread owns the iceoryx2 ports; Zenoh's callbacks only hand frames over a bounded queue
//! (full: dropped and counted) and answer the other station's probes at once, so that the answer
//! measures the link and not this loop.

use crate::session;
use anyhow::{anyhow, Context, Result};
use crossbeam_channel::{bounded, Receiver, RecvTimeoutError, Sender};
use serde::Serialize;
use shm_types::ipc::{send, Ipc, Pub, Sample, Sub};
use shm_types::{now_ns, IpcConfig, LaserScan, LinkStatus, RobotCommand, RobotFeedback, SimRoom, SimTruth, SimWorld};
use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use teleop_link::accept::{Inlet, InletCounts, Refused, StampMut};
use teleop_link::channels::{Channel, Side};
use teleop_link::clock::ClockSync;
use teleop_link::config::LinkConfig;
use teleop_link::pace::{PaceParams, Pacer};
use teleop_link::wire::{self, Header, Ping, Plain, Pong};
use zenoh::pubsub::Publisher;
use zenoh::qos::{CongestionControl, Priority, Reliability};
use zenoh::Wait;

/// Probes sent quickly at the start, before the probe rate takes over (Sapientia's framework
/// takes 40 before its run).
const STARTUP_PROBES: u64 = 40;
const STARTUP_PROBE_PERIOD_NS: u64 = 20_000_000;
/// frames waiting for the loop; more than this and Zenoh's thread drops the newest
const QUEUE: usize = 512;
/// the link's status for the view, this often
const STATUS_PERIOD_NS: u64 = 500_000_000;
/// probes the status's loss counts over
const RECENT_PROBES: usize = 50;

/// The last probes sent (t1) and whether each was answered, for the loss the view shows; those
/// sent before the first answer (the other station not yet there) do not count.
struct RecentProbes(VecDeque<(u64, bool)>, Option<u64>);

impl RecentProbes {
    fn sent(&mut self, t1: u64) {
        if self.0.len() == RECENT_PROBES {
            self.0.pop_front();
        }
        self.0.push_back((t1, false));
    }
    fn answered(&mut self, t1: u64) {
        if let Some(p) = self.0.iter_mut().find(|p| p.0 == t1) {
            p.1 = true;
        }
        self.1.get_or_insert(t1);
    }
    /// Of the probes sent before `before` (the newer may still be on their way), the share not
    /// answered.
    fn loss(&self, before: u64) -> f64 {
        let Some(first) = self.1 else { return 0.0 };
        let old = self.0.iter().filter(|p| p.0 < before && p.0 >= first);
        let (n, lost) = old.fold((0u32, 0u32), |(n, l), p| (n + 1, l + !p.1 as u32));
        if n == 0 {
            0.0
        } else {
            lost as f64 / n as f64
        }
    }
}

pub struct Opts {
    pub side: Side,
    pub cfg: LinkConfig,
    pub ipc: IpcConfig,
    pub seconds: Option<f64>,
    /// pretend this host's clock is CLOCK_MONOTONIC + this, ns (tests of the clock estimate on one
    /// machine)
    pub clock_offset_ns: i64,
}

/// This host's clock as the other station sees it.
#[derive(Clone, Copy)]
struct HostClock(i64);

impl HostClock {
    fn now(self) -> u64 {
        self.to_host(now_ns())
    }
    fn to_host(self, mono: u64) -> u64 {
        (mono as i128 + self.0 as i128).max(0) as u64
    }
    fn to_mono(self, host: u64) -> u64 {
        (host as i128 - self.0 as i128).max(0) as u64
    }
}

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

/// A sample type the bridge carries: plain bytes on the wire, a header, a stamp to rewrite, an
/// iceoryx2 payload.
trait Carried: Plain + Sample + StampMut + std::fmt::Debug + iceoryx2::prelude::ZeroCopySend {}
impl<T: Plain + Sample + StampMut + std::fmt::Debug + iceoryx2::prelude::ZeroCopySend> Carried for T {}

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
    fn tick(&mut self, now_mono: u64, host: HostClock, pacer: &Pacer);
    fn channel(&self) -> Channel;
    fn counts(&self) -> OutCounts;
}

impl<T: Carried> Outlet for Out<T> {
    fn tick(&mut self, now: u64, host: HostClock, pacer: &Pacer) {
        while let Ok(Some(s)) = self.sub.receive() {
            if self.pending.replace(*s).is_some() {
                self.counts.thinned += 1;
            }
        }
        if now < self.next_due {
            return;
        }
        let Some(mut s) = self.pending.take() else { return };
        self.next_due = now.max(self.next_due) + pacer.period(self.period_ns, self.floor_ns);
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
    }
    fn channel(&self) -> Channel {
        self.channel
    }
    fn counts(&self) -> OutCounts {
        self.counts
    }
}

struct In<T: Carried> {
    publisher: Pub<T>,
    inlet: Inlet,
    ages: hdrhistogram::Histogram<u64>,
    last_refusal: Option<Refused>,
}

trait InletPort {
    fn take(&mut self, frame: &[u8], h: &Header, host: HostClock, clock: &ClockSync);
    fn counts(&self) -> InletCounts;
    fn ages(&self) -> &hdrhistogram::Histogram<u64>;
    fn last_refusal(&self) -> Option<Refused>;
}

impl<T: Carried> InletPort for In<T> {
    fn take(&mut self, frame: &[u8], h: &Header, host: HostClock, clock: &ClockSync) {
        let now = now_ns();
        match self.inlet.admit::<T>(frame, h, host.to_host(now), clock) {
            Ok((mut s, age)) => {
                s.set_stamp(now);
                let _ = self.ages.record(age / 1000);
                if send(&self.publisher, s).is_err() {
                    tracing::warn!("iceoryx2 refused a sample from the link");
                }
            }
            Err(r) => self.last_refusal = Some(r),
        }
    }
    fn counts(&self) -> InletCounts {
        self.inlet.counts
    }
    fn ages(&self) -> &hdrhistogram::Histogram<u64> {
        &self.ages
    }
    fn last_refusal(&self) -> Option<Refused> {
        self.last_refusal
    }
}

enum Arrived {
    Frame(Vec<u8>),
    Pong { t4: u64, frame: Vec<u8> },
}

/// Counted on Zenoh's threads.
#[derive(Default)]
struct CallbackCounts {
    queue_full: AtomicU64,
    bad_probes: AtomicU64,
    probes_answered: AtomicU64,
}

fn histo() -> hdrhistogram::Histogram<u64> {
    hdrhistogram::Histogram::new_with_bounds(1, 60_000_000, 3).expect("static bounds")
}

#[derive(Debug, Clone, Serialize)]
pub struct ChannelStats {
    pub channel: &'static str,
    #[serde(flatten)]
    pub counts: InletCounts,
    /// age on arrival (this station's clock minus the sender's stamp in it), ms
    pub age_ms_p50: f64,
    pub age_ms_p99: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct OutStats {
    pub channel: &'static str,
    #[serde(flatten)]
    pub counts: OutCounts,
}

/// What the bridge reports when it stops.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Stats {
    pub side: &'static str,
    pub seconds: f64,
    /// the other station's clock minus ours, ms (as estimated at the end)
    pub clock_offset_ms: Option<f64>,
    /// round trips of the clock probes, ms
    pub rtt_ms_p50: Option<f64>,
    pub rtt_ms_p99: Option<f64>,
    pub probes_sent: u64,
    pub probes_answered: u64,
    /// share of probes never answered (lost either way), from the first answer on (the last
    /// ones, still on their way at the stop, count as lost)
    pub probe_loss: f64,
    pub probes_refused: u64,
    /// the other station's probes this one answered, and those it could not read
    pub answered_for_peer: u64,
    pub bad_probes: u64,
    /// frames from the link of no known channel or layout
    pub malformed: u64,
    pub queue_full: u64,
    /// times the link went down (no probe answered for `link.down_after_ms`)
    pub down_events: u64,
    /// the pacing's share of the configured rates (`teleop_link::pace`), over the run
    pub pace_scale_p50: Option<f64>,
    pub pace_scale_min: Option<f64>,
    /// the queue this bridge built on the link, as its probes found it, ms
    pub queue_ms_p50: Option<f64>,
    pub queue_ms_p99: Option<f64>,
    pub pace_decreases: u64,
    pub inbound: Vec<ChannelStats>,
    pub outbound: Vec<OutStats>,
}

/// `express`: sent at once in a datagram of its own (commands and probes); otherwise Zenoh may
/// batch it with what else this tick puts (the robot's feedback, truth and scan share one).
fn publisher(session: &zenoh::Session, key: String, best_effort: bool, express: bool) -> Result<Publisher<'static>> {
    session
        .declare_publisher(key.clone())
        .congestion_control(CongestionControl::Drop)
        .priority(Priority::RealTime)
        .express(express)
        .reliability(if best_effort { Reliability::BestEffort } else { Reliability::Reliable })
        .wait()
        .map_err(|e| anyhow!("zenoh publisher `{key}`: {e}"))
}

fn out<T: Carried>(ipc: &Ipc, session: &zenoh::Session, cfg: &LinkConfig, c: Channel, period_ns: u64) -> Result<Box<dyn Outlet>> {
    let floor_ns = match c {
        Channel::RobotCommand | Channel::RobotFeedback => (1e9 / cfg.min_hz) as u64,
        Channel::SimTruth => (1e9 / cfg.min_truth_hz) as u64,
        _ => u64::MAX,
    };
    Ok(Box::new(Out::<T> {
        channel: c,
        sub: ipc.subscriber::<T>(&c.service(&ipc.names))?,
        publisher: publisher(session, c.key(&cfg.key_prefix, Side::Robot), c.best_effort(), c == Channel::RobotCommand)?,
        period_ns,
        floor_ns,
        next_due: 0,
        pending: None,
        frame: 0,
        buf: Vec::with_capacity(wire::HEADER + size_of::<T>()),
        counts: OutCounts::default(),
    }))
}

fn inp<T: Carried>(ipc: &Ipc, cfg: &LinkConfig, c: Channel) -> Result<Box<dyn InletPort>> {
    Ok(Box::new(In::<T> {
        publisher: ipc.publisher::<T>(&c.service(&ipc.names))?,
        inlet: Inlet::new((cfg.max_age_ms * 1e6) as u64),
        ages: histo(),
        last_refusal: None,
    }))
}

fn pct(h: &hdrhistogram::Histogram<u64>, q: f64) -> Option<f64> {
    (!h.is_empty()).then(|| h.value_at_quantile(q) as f64 * 1e-3)
}

/// Opens the session on a thread of its own: the operator's keeps dialling until the robot's
/// station answers, and SIGTERM must still stop the bridge meanwhile (None then).
fn open(zcfg: zenoh::Config, sd: &mut shm_types::notify::Notifier) -> Result<Option<zenoh::Session>> {
    let (tx, rx) = bounded(1);
    std::thread::spawn(move || {
        let _ = tx.send(zenoh::open(zcfg).wait());
    });
    loop {
        // still alive while it dials: systemd's watchdog must not restart a bridge whose other
        // station is not up yet
        sd.watchdog();
        match rx.recv_timeout(std::time::Duration::from_millis(50)) {
            Ok(r) => return r.map(Some).map_err(|e| anyhow!("zenoh session: {e}")),
            Err(RecvTimeoutError::Timeout) if shm_types::process::stop_requested() => return Ok(None),
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => return Err(anyhow!("zenoh session: the opening thread died")),
        }
    }
}

impl Stats {
    fn stopped_before_connecting(side: Side) -> Self {
        Stats { side: side.name(), ..Default::default() }
    }
}

pub fn run(o: Opts) -> Result<Stats> {
    let (side, cfg) = (o.side, &o.cfg);
    let host = HostClock(o.clock_offset_ns);
    let zcfg = session::config(cfg, side)?;
    // ready once its configuration and certificates passed (the caller checked them): the
    // other station may come up much later
    let mut sd = shm_types::notify::Notifier::from_env();
    sd.ready();
    sd.status("dialling the other station");
    let Some(session) = open(zcfg, &mut sd)? else {
        sd.stopping();
        return Ok(Stats::stopped_before_connecting(side));
    };
    let ipc = Ipc::open_cfg(&o.ipc, &format!("teleop-link-{}", side.name())).context("iceoryx2")?;

    let hz = |c: Channel| match c {
        Channel::RobotCommand => cfg.command_hz,
        Channel::RobotFeedback => cfg.feedback_hz,
        Channel::SimTruth => cfg.truth_hz,
        Channel::Laser => cfg.laser_hz,
        // the world as it comes (slower than the feedback)
        _ => cfg.feedback_hz,
    };
    let period = |c: Channel| (1e9 / hz(c)) as u64;
    let mut outlets: Vec<Box<dyn Outlet>> = Vec::new();
    for c in Channel::sent_by(side) {
        outlets.push(match c {
            Channel::RobotCommand => out::<RobotCommand>(&ipc, &session, cfg, c, period(c))?,
            Channel::RobotFeedback => out::<RobotFeedback>(&ipc, &session, cfg, c, period(c))?,
            Channel::Laser => out::<LaserScan>(&ipc, &session, cfg, c, period(c))?,
            Channel::SimTruth => out::<SimTruth>(&ipc, &session, cfg, c, period(c))?,
            Channel::SimWorld => out::<SimWorld>(&ipc, &session, cfg, c, period(c))?,
            Channel::SimRoom => out::<SimRoom>(&ipc, &session, cfg, c, period(c))?,
            Channel::Ping | Channel::Pong => unreachable!("not a sample channel"),
        });
    }
    let mut inlets: HashMap<u16, Box<dyn InletPort>> = HashMap::new();
    for c in Channel::sent_by(side.other()) {
        let port = match c {
            Channel::RobotCommand => inp::<RobotCommand>(&ipc, cfg, c)?,
            Channel::RobotFeedback => inp::<RobotFeedback>(&ipc, cfg, c)?,
            Channel::Laser => inp::<LaserScan>(&ipc, cfg, c)?,
            Channel::SimTruth => inp::<SimTruth>(&ipc, cfg, c)?,
            Channel::SimWorld => inp::<SimWorld>(&ipc, cfg, c)?,
            Channel::SimRoom => inp::<SimRoom>(&ipc, cfg, c)?,
            Channel::Ping | Channel::Pong => unreachable!("not a sample channel"),
        };
        inlets.insert(c as u16, port);
    }

    let (tx, rx): (Sender<Arrived>, Receiver<Arrived>) = bounded(QUEUE);
    let counts = Arc::new(CallbackCounts::default());
    let mut keep = Vec::new();
    for c in Channel::sent_by(side.other()) {
        let (tx, counts) = (tx.clone(), counts.clone());
        let key = c.key(&cfg.key_prefix, Side::Robot);
        keep.push(
            session
                .declare_subscriber(key.clone())
                .callback(move |s| {
                    if tx.try_send(Arrived::Frame(s.payload().to_bytes().into_owned())).is_err() {
                        counts.queue_full.fetch_add(1, Ordering::Relaxed);
                    }
                })
                .wait()
                .map_err(|e| anyhow!("zenoh subscriber `{key}`: {e}"))?,
        );
    }
    // the other station's probes, answered from Zenoh's thread at once
    let pong_out = Arc::new(publisher(&session, Channel::Pong.key(&cfg.key_prefix, side.other()), true, true)?);
    {
        let counts = counts.clone();
        let key = Channel::Ping.key(&cfg.key_prefix, side.other());
        keep.push(
            session
                .declare_subscriber(key.clone())
                .callback(move |s| {
                    let t2 = host.now();
                    let bytes = s.payload().to_bytes();
                    let ping = wire::header(&bytes).ok().filter(|h| h.channel == Channel::Ping).and_then(|h| wire::decode::<Ping>(&bytes, &h).ok());
                    let Some(ping) = ping else {
                        counts.bad_probes.fetch_add(1, Ordering::Relaxed);
                        return;
                    };
                    let mut buf = Vec::with_capacity(wire::HEADER + size_of::<Pong>());
                    let t3 = host.now();
                    wire::encode(&mut buf, Channel::Pong, t3, 0, &Pong { t1: ping.t1, t2, t3 });
                    if pong_out.put(buf).wait().is_ok() {
                        counts.probes_answered.fetch_add(1, Ordering::Relaxed);
                    }
                })
                .wait()
                .map_err(|e| anyhow!("zenoh subscriber `{key}`: {e}"))?,
        );
    }
    {
        let (tx, counts) = (tx.clone(), counts.clone());
        let key = Channel::Pong.key(&cfg.key_prefix, side);
        keep.push(
            session
                .declare_subscriber(key.clone())
                .callback(move |s| {
                    let t4 = host.now();
                    if tx.try_send(Arrived::Pong { t4, frame: s.payload().to_bytes().into_owned() }).is_err() {
                        counts.queue_full.fetch_add(1, Ordering::Relaxed);
                    }
                })
                .wait()
                .map_err(|e| anyhow!("zenoh subscriber `{key}`: {e}"))?,
        );
    }
    drop(tx);
    let ping_out = publisher(&session, Channel::Ping.key(&cfg.key_prefix, side), true, true)?;

    tracing::info!(side = side.name(), "bridge up: {} out, {} in", outlets.len(), inlets.len());
    let start = now_ns();
    let end = o.seconds.map(|s| start + (s * 1e9) as u64);
    let tick_ns = outlets.iter().map(|o| period(o.channel())).min().unwrap_or(5_000_000);
    let probe_ns = (1e9 / cfg.probe_hz) as u64;
    let down_ns = (cfg.down_after_ms * 1e6) as u64;
    let mut clock = ClockSync::default();
    // without pacing the scale is held at 1: every channel at its configured rate
    let mut pacer = Pacer::new(if cfg.pace { PaceParams::default() } else { PaceParams { min_scale: 1.0, ..PaceParams::default() } });
    let (mut scales, mut queues) = (histo(), histo());
    let mut rtts = histo();
    let (mut probes_sent, mut probes_answered, mut malformed, mut down_events) = (0u64, 0u64, 0u64, 0u64);
    let mut probes_before_link = 0u64;
    let (mut next_tick, mut next_probe) = (start, start);
    let mut last_answer: Option<u64> = None;
    let mut down = true;
    let mut ping_buf = Vec::with_capacity(wire::HEADER + 8);
    let status_out = ipc.publisher::<LinkStatus>(&ipc.names.link_status())?;
    let (mut recent, mut next_status, mut status_seq, mut last_rtt) = (RecentProbes(VecDeque::with_capacity(RECENT_PROBES), None), start, 0u64, 0u64);
    let mut next_log = start + 5_000_000_000;
    while !shm_types::process::stop_requested() && end.is_none_or(|e| now_ns() < e) {
        sd.watchdog();
        let now = now_ns();
        if now >= next_tick {
            for o in outlets.iter_mut() {
                o.tick(now, host, &pacer);
            }
            next_tick = (next_tick + tick_ns).max(now);
        }
        if now >= next_probe {
            let t1 = host.now();
            clock.sent(t1);
            wire::encode(&mut ping_buf, Channel::Ping, t1, probes_sent + 1, &Ping { t1 });
            if ping_out.put(ping_buf.clone()).wait().is_ok() {
                probes_sent += 1;
                recent.sent(t1);
            }
            let period = if probes_sent < STARTUP_PROBES && clock.exchanges < STARTUP_PROBES { STARTUP_PROBE_PERIOD_NS } else { probe_ns };
            next_probe = now + period;
        }
        let quiet = last_answer.is_none_or(|t| now.saturating_sub(t) > down_ns);
        if quiet != down {
            down = quiet;
            sd.status(if down { "link down" } else { "linked" });
            if down {
                down_events += 1;
                tracing::warn!(side = side.name(), "link down: no probe answered for {} ms", cfg.down_after_ms);
            } else {
                tracing::info!(side = side.name(), "link up: offset {:.3} ms", clock.offset_ns().unwrap_or(0) as f64 * 1e-6);
            }
        }
        if now >= next_status {
            next_status = now + STATUS_PERIOD_NS;
            status_seq += 1;
            let ms = |ns: u64| ns as f64 * 1e-6;
            // a probe counts as lost once twice the newest round trip (and 100 ms) have passed
            let patience = 2 * last_rtt.max(clock.best_rtt_ns().unwrap_or(0)) + 100_000_000;
            let refused = inlets.values().map(|p| p.counts().refused()).sum::<u64>() + malformed;
            let status = LinkStatus {
                seq: status_seq,
                stamp_ns: now,
                up: !down as u32,
                side: (side == Side::Robot) as u32,
                rtt_ms: ms(last_rtt),
                rtt_min_ms: ms(clock.best_rtt_ns().unwrap_or(0)),
                loss: recent.loss(host.now().saturating_sub(patience)),
                offset_ms: clock.offset_ns().unwrap_or(0) as f64 * 1e-6,
                pace_scale: pacer.scale(),
                queue_ms: ms(pacer.queue_ns),
                refused,
            };
            if send(&status_out, status).is_err() {
                tracing::warn!("iceoryx2 refused the link's status");
            }
        }
        if now >= next_log {
            next_log = now + 5_000_000_000;
            tracing::info!(
                side = side.name(),
                rtt_ms = pct(&rtts, 0.5),
                scale = pacer.scale(),
                queue_ms = pacer.queue_ns as f64 * 1e-6,
                decreases = pacer.decreases,
                "link"
            );
        }
        let wake = next_tick.min(next_probe).min(next_status);
        let timeout = std::time::Duration::from_nanos(wake.saturating_sub(now_ns()));
        let first = match rx.recv_timeout(timeout) {
            Ok(a) => a,
            Err(RecvTimeoutError::Timeout) => continue,
            Err(RecvTimeoutError::Disconnected) => return Err(anyhow!("zenoh's callbacks are gone")),
        };
        for a in std::iter::once(first).chain(rx.try_iter()) {
            match a {
                Arrived::Pong { t4, frame } => {
                    let pong = wire::header(&frame).ok().filter(|h| h.channel == Channel::Pong).and_then(|h| wire::decode::<Pong>(&frame, &h).ok());
                    if let Some(p) = pong {
                        if let Ok(rtt) = clock.answered(p.t1, p.t2, p.t3, t4) {
                            // loss counts from the first answer: before it the other side was
                            // not yet listening
                            if probes_answered == 0 {
                                probes_before_link = probes_sent.saturating_sub(1);
                            }
                            probes_answered += 1;
                            recent.answered(p.t1);
                            last_rtt = rtt;
                            last_answer = Some(host.to_mono(t4));
                            let _ = rtts.record((rtt / 1000).max(1));
                            pacer.answered(t4, p.t1, p.t2, clock.best_rtt_ns().unwrap_or(rtt));
                            let _ = scales.record((pacer.scale() * 1e6) as u64);
                            let _ = queues.record((pacer.queue_ns / 1000).max(1));
                        }
                    } else {
                        malformed += 1;
                    }
                }
                Arrived::Frame(frame) => match wire::header(&frame) {
                    Ok(h) => match inlets.get_mut(&(h.channel as u16)) {
                        Some(port) => port.take(&frame, &h, host, &clock),
                        None => malformed += 1,
                    },
                    Err(_) => malformed += 1,
                },
            }
        }
    }
    sd.stopping();
    let seconds = (now_ns() - start) as f64 * 1e-9;
    let mut inbound = Vec::new();
    for c in Channel::sent_by(side.other()) {
        let p = &inlets[&(c as u16)];
        if let Some(r) = p.last_refusal() {
            tracing::info!(side = side.name(), channel = c.name(), "last refusal: {r}");
        }
        inbound.push(ChannelStats {
            channel: c.name(),
            counts: p.counts(),
            age_ms_p50: pct(p.ages(), 0.5).unwrap_or(0.0),
            age_ms_p99: pct(p.ages(), 0.99).unwrap_or(0.0),
        });
    }
    let outbound = outlets.iter().map(|o| OutStats { channel: o.channel().name(), counts: o.counts() }).collect();
    drop(keep);
    let _ = session.close().wait();
    Ok(Stats {
        side: side.name(),
        seconds,
        clock_offset_ms: clock.offset_ns().map(|o| o as f64 * 1e-6),
        rtt_ms_p50: pct(&rtts, 0.5),
        rtt_ms_p99: pct(&rtts, 0.99),
        probes_sent,
        probes_answered,
        probe_loss: match probes_sent.saturating_sub(probes_before_link) {
            0 => 0.0,
            n => (1.0 - probes_answered as f64 / n as f64).max(0.0),
        },
        probes_refused: clock.refused,
        answered_for_peer: counts.probes_answered.load(Ordering::Relaxed),
        bad_probes: counts.bad_probes.load(Ordering::Relaxed),
        malformed,
        queue_full: counts.queue_full.load(Ordering::Relaxed),
        down_events,
        pace_scale_p50: pct(&scales, 0.5).map(|v| v * 1e-3),
        pace_scale_min: (!scales.is_empty()).then(|| scales.min() as f64 * 1e-6),
        queue_ms_p50: pct(&queues, 0.5),
        queue_ms_p99: pct(&queues, 0.99),
        pace_decreases: pacer.decreases,
        inbound,
        outbound,
    })
}
