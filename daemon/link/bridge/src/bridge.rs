//! One station's bridge: the newest sample of each channel this station sends goes onto Zenoh at
//! its rate; what arrives from the other station is judged ([`teleop_link::accept`]), restamped
//! with its arrival and published on the local iceoryx2 service of the same name. Clock probes
//! go both ways all the time.
//!
//! What arrives is judged and published from Zenoh's callback, at once: the inbound ports are
//! iceoryx2's thread-safe kind, so no hand-over to another thread stands between a frame and its
//! reader. The other station's probes are answered there too, so that the answer measures the
//! link and not this loop. This loop keeps the clock (the answers to its own probes come over a
//! bounded queue: full, dropped and counted) and the link's status; the sending half has a
//! thread of its own ([`crate::outbound`]).

use crate::outbound::{self, publisher, Carried, OutStats};
use crate::session;
use anyhow::{anyhow, Context, Result};
use crossbeam_channel::{bounded, Receiver, RecvTimeoutError, Sender};
use iceoryx2::port::notifier::Notifier;
use serde::Serialize;
use shm_types::ipc::{send, Ipc, IpcShared};
use shm_types::{now_ns, IpcConfig, LaserScan, LinkStatus, RobotCommand, RobotFeedback, SimRoom, SimTruth, SimWorld};
use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use teleop_link::accept::{Inlet, InletCounts, Refused};
use teleop_link::channels::{Channel, Side};
use teleop_link::clock::{ClockSync, ProbeLoss};
use teleop_link::config::LinkConfig;
use teleop_link::pace::{PaceParams, Pacer};
use teleop_link::wire::{self, Header, Ping, Pong};
use zenoh::Wait;

/// Probes sent quickly at the start, before the probe rate takes over (Sapientia's framework
/// takes 40 before its run).
const STARTUP_PROBES: u64 = 40;
const STARTUP_PROBE_PERIOD_NS: u64 = 20_000_000;
/// answers to our probes waiting for the loop; more than this and Zenoh's thread drops the newest
const QUEUE: usize = 512;
/// the link's status for the view, this often
const STATUS_PERIOD_NS: u64 = 500_000_000;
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
pub struct HostClock(i64);

impl HostClock {
    pub fn now(self) -> u64 {
        self.to_host(now_ns())
    }
    pub fn to_host(self, mono: u64) -> u64 {
        (mono as i128 + self.0 as i128).max(0) as u64
    }
    fn to_mono(self, host: u64) -> u64 {
        (host as i128 - self.0 as i128).max(0) as u64
    }
}

type Shared = iceoryx2::service::ipc_threadsafe::Service;

struct In<T: Carried> {
    publisher: iceoryx2::port::publisher::Publisher<Shared, T, ()>,
    /// told after each sample published, for a reader that waits (the channel's event, if any)
    out: Option<Notifier<Shared>>,
    inlet: Inlet,
    ages: hdrhistogram::Histogram<u64>,
    last_refusal: Option<Refused>,
}

trait InletPort: Send {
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
                } else if let Some(n) = &self.out {
                    let _ = n.notify();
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

/// The answer to one of this bridge's probes: when it came, the frame.
struct Pong4 {
    t4: u64,
    frame: Vec<u8>,
}

/// Counted on Zenoh's threads.
#[derive(Default)]
struct CallbackCounts {
    queue_full: AtomicU64,
    /// frames on a channel's key that are not that channel's
    malformed: AtomicU64,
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
    /// the sending thread's wake-ups: by the main channel's event (a sample out), by a slot
    /// or the poll
    pub woken_by_event: u64,
    pub woken_by_timer: u64,
}

fn inp<T: Carried + Send>(ipc: &IpcShared, cfg: &LinkConfig, c: Channel) -> Result<Box<dyn InletPort>> {
    Ok(Box::new(In::<T> {
        publisher: ipc.publisher::<T>(&c.service(&ipc.names))?,
        out: c.event(&ipc.names).map(|e| ipc.notifier(&e)).transpose()?,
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
    let ipc_in = IpcShared::open_cfg(&o.ipc, &format!("teleop-link-{}-in", side.name())).context("iceoryx2")?;
    let ipc_in = &ipc_in;

    let mut inlets: HashMap<u16, Arc<Mutex<Box<dyn InletPort>>>> = HashMap::new();
    for c in Channel::sent_by(side.other()) {
        let port = match c {
            Channel::RobotCommand => inp::<RobotCommand>(ipc_in, cfg, c)?,
            Channel::RobotFeedback => inp::<RobotFeedback>(ipc_in, cfg, c)?,
            Channel::Laser => inp::<LaserScan>(ipc_in, cfg, c)?,
            Channel::SimTruth => inp::<SimTruth>(ipc_in, cfg, c)?,
            Channel::SimWorld => inp::<SimWorld>(ipc_in, cfg, c)?,
            Channel::SimRoom => inp::<SimRoom>(ipc_in, cfg, c)?,
            Channel::Ping | Channel::Pong => unreachable!("not a sample channel"),
        };
        inlets.insert(c as u16, Arc::new(Mutex::new(port)));
    }

    let clock = Arc::new(Mutex::new(ClockSync::default()));
    let (tx, rx): (Sender<Pong4>, Receiver<Pong4>) = bounded(QUEUE);
    let counts = Arc::new(CallbackCounts::default());
    let mut keep = Vec::new();
    for c in Channel::sent_by(side.other()) {
        let (port, clock, counts) = (inlets[&(c as u16)].clone(), clock.clone(), counts.clone());
        let key = c.key(&cfg.key_prefix, Side::Robot);
        keep.push(
            session
                .declare_subscriber(key.clone())
                .callback(move |s| {
                    let frame = s.payload().to_bytes();
                    match wire::header(&frame) {
                        Ok(h) if h.channel == c => {
                            let clock = clock.lock().expect("clock lock");
                            port.lock().expect("inlet lock").take(&frame, &h, host, &clock);
                        }
                        _ => {
                            counts.malformed.fetch_add(1, Ordering::Relaxed);
                        }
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
                    if tx.try_send(Pong4 { t4, frame: s.payload().to_bytes().into_owned() }).is_err() {
                        counts.queue_full.fetch_add(1, Ordering::Relaxed);
                    }
                })
                .wait()
                .map_err(|e| anyhow!("zenoh subscriber `{key}`: {e}"))?,
        );
    }
    drop(tx);
    let ping_out = publisher(&session, Channel::Ping.key(&cfg.key_prefix, side), true, true)?;
    // without pacing the scale is held at 1: every channel at its configured rate
    let mut pacer = Pacer::new(if cfg.pace { PaceParams::default() } else { PaceParams { min_scale: 1.0, ..PaceParams::default() } });
    let sender = outbound::Sender::start(side, cfg, &o.ipc, &session, host, pacer.scale())?;

    tracing::info!(side = side.name(), "bridge up: {} out, {} in", Channel::sent_by(side).count(), inlets.len());
    let start = now_ns();
    let end = o.seconds.map(|s| start + (s * 1e9) as u64);
    let probe_ns = (1e9 / cfg.probe_hz) as u64;
    let down_ns = (cfg.down_after_ms * 1e6) as u64;
    let lock = || clock.lock().expect("clock lock");
    let (mut scales, mut queues) = (histo(), histo());
    let mut rtts = histo();
    let (mut probes_sent, mut probes_answered, mut malformed, mut down_events) = (0u64, 0u64, 0u64, 0u64);
    let mut probes_before_link = 0u64;
    let mut next_probe = start;
    let mut last_answer: Option<u64> = None;
    let mut down = true;
    let mut ping_buf = Vec::with_capacity(wire::HEADER + 8);
    let status_out = ipc.publisher::<LinkStatus>(&ipc.names.link_status())?;
    let (mut recent, mut next_status, mut status_seq, mut last_rtt) = (ProbeLoss::default(), start, 0u64, 0u64);
    let mut next_log = start + 5_000_000_000;
    while !shm_types::process::stop_requested() && end.is_none_or(|e| now_ns() < e) {
        sd.watchdog();
        let now = now_ns();
        if now >= next_probe {
            let t1 = host.now();
            let exchanges = {
                let mut c = lock();
                c.sent(t1);
                c.exchanges
            };
            wire::encode(&mut ping_buf, Channel::Ping, t1, probes_sent + 1, &Ping { t1 });
            if ping_out.put(ping_buf.clone()).wait().is_ok() {
                probes_sent += 1;
                recent.sent(t1);
            }
            let period = if probes_sent < STARTUP_PROBES && exchanges < STARTUP_PROBES { STARTUP_PROBE_PERIOD_NS } else { probe_ns };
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
                tracing::info!(side = side.name(), "link up: offset {:.3} ms", lock().offset_ns().unwrap_or(0) as f64 * 1e-6);
            }
        }
        if now >= next_status {
            next_status = now + STATUS_PERIOD_NS;
            status_seq += 1;
            let ms = |ns: u64| ns as f64 * 1e-6;
            // a probe counts as lost once twice the newest round trip (and 100 ms) have passed
            let (best_rtt, offset) = {
                let c = lock();
                (c.best_rtt_ns().unwrap_or(0), c.offset_ns().unwrap_or(0))
            };
            let patience = 2 * last_rtt.max(best_rtt) + 100_000_000;
            let refused =
                inlets.values().map(|p| p.lock().expect("inlet lock").counts().refused()).sum::<u64>() + malformed + counts.malformed.load(Ordering::Relaxed);
            let status = LinkStatus {
                seq: status_seq,
                stamp_ns: now,
                up: !down as u32,
                side: (side == Side::Robot) as u32,
                rtt_ms: ms(last_rtt),
                rtt_min_ms: ms(best_rtt),
                loss: recent.loss(host.now().saturating_sub(patience)),
                offset_ms: offset as f64 * 1e-6,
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
            // (debug: every test that runs a bridge would print it; the status has it for the view)
            tracing::debug!(
                side = side.name(),
                rtt_ms = pct(&rtts, 0.5),
                scale = pacer.scale(),
                queue_ms = pacer.queue_ns as f64 * 1e-6,
                decreases = pacer.decreases,
                "link"
            );
        }
        let wake = next_probe.min(next_status);
        let timeout = std::time::Duration::from_nanos(wake.saturating_sub(now_ns()));
        let first = match rx.recv_timeout(timeout) {
            Ok(a) => a,
            Err(RecvTimeoutError::Timeout) => continue,
            Err(RecvTimeoutError::Disconnected) => return Err(anyhow!("zenoh's callbacks are gone")),
        };
        for Pong4 { t4, frame } in std::iter::once(first).chain(rx.try_iter()) {
            let pong = wire::header(&frame).ok().filter(|h| h.channel == Channel::Pong).and_then(|h| wire::decode::<Pong>(&frame, &h).ok());
            if let Some(p) = pong {
                let answered = {
                    let mut c = lock();
                    c.answered(p.t1, p.t2, p.t3, t4).map(|rtt| (rtt, c.best_rtt_ns().unwrap_or(rtt)))
                };
                if let Ok((rtt, best_rtt)) = answered {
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
                    pacer.answered(t4, p.t1, p.t2, best_rtt);
                    sender.shared().set_scale(pacer.scale());
                    let _ = scales.record((pacer.scale() * 1e6) as u64);
                    let _ = queues.record((pacer.queue_ns / 1000).max(1));
                }
            } else {
                malformed += 1;
            }
        }
    }
    sd.stopping();
    let sent = sender.stop()?;
    let seconds = (now_ns() - start) as f64 * 1e-9;
    let mut inbound = Vec::new();
    for c in Channel::sent_by(side.other()) {
        let p = inlets[&(c as u16)].lock().expect("inlet lock");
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
    drop(keep);
    let _ = session.close().wait();
    let clock = lock();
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
        malformed: malformed + counts.malformed.load(Ordering::Relaxed),
        queue_full: counts.queue_full.load(Ordering::Relaxed),
        down_events,
        pace_scale_p50: pct(&scales, 0.5).map(|v| v * 1e-3),
        pace_scale_min: (!scales.is_empty()).then(|| scales.min() as f64 * 1e-6),
        queue_ms_p50: pct(&queues, 0.5),
        queue_ms_p99: pct(&queues, 0.99),
        pace_decreases: pacer.decreases,
        inbound,
        outbound: sent.outbound,
        woken_by_event: sent.woken_by_event,
        woken_by_timer: sent.woken_by_timer,
    })
}
