//! The mapping loop's non-real-time companion ([`shm_types::offthread`]). The loop hands one
//! [`Row`] per tick and the rare [`Event`] over two lanes (events have their own, so a full row
//! lane never costs a status change), and with an MCAP recording the tick's samples ([`Tick`])
//! over a third. This thread writes the `--record` file (CSV, or MCAP for `*.mcap`: then it also
//! subscribes to `sim/truth`, `sim/world`, `laser` and `haptic_stats` itself, on a node of its own), keeps
//! the flight recorder's ring, dumps it when an input goes stale, the mapper faults or SIGUSR1
//! asks, and does the logging the loop must not do itself.
//!
//! It wakes on its own 100 Hz schedule ([`POLL`]), never per row. (There is no "wake early when
//! N rows are queued": that would need the very notification this avoids, and the row lane
//! holds 16 s, 1600 polls.) Each row carries its number and each event the number of rows
//! handed over before it, so the rows and events of a batch are taken in the loop's order: a
//! dump ends at its event's tick, whatever else was queued behind it.

use crate::mcap_out::{is_mcap, McapOut};
use crossbeam_channel::{Receiver, TryRecvError};
use shm_types::ipc::{Inbox, Ipc};
use shm_types::offthread::{self, Companion, Lane};
use shm_types::{
    ForceCommand, HapticStats, Invalid, IpcConfig, LaserScan, LinkStatus, MapperStatus, RobotCommand, RobotFeedback, SimTruth, SimWorld, StylusState,
};
use std::collections::HashMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use teleop_core::record::{comment_line, FlightRecorder, Row, HEADER};
use teleop_core::xi::SwitchingConfig;

/// Rows the queue holds: 16 s at 1 kHz, so a flight dump or a slow disk never makes the loop
/// drop (≈ 4.6 MB, allocated once).
pub const ROW_QUEUE: usize = 16_384;
const EVENT_QUEUE: usize = 1024;
/// Rows per second of flight recording (the loop runs at the stylus rate, 1 kHz).
pub const ROWS_PER_SECOND: f64 = 1000.0;
/// Longest flight recording accepted, s (≈ 86 MB of ring at 300 s).
pub const MAX_FLIGHT_SECONDS: f64 = 300.0;
/// How often the recorder thread wakes and drains the lanes.
pub const POLL: Duration = offthread::PERIOD;

/// What the loop reports besides rows.
#[derive(Debug, Clone, Copy)]
pub enum Event {
    /// the mapper status changed at `t` (s since start); `announced`: the stylus driver said it
    /// stops, so a stale stylus is expected and not worth a flight dump
    Status { t: f64, from: MapperStatus, to: MapperStatus, announced: bool },
    /// samples of `input` were rejected (at most one event per second per input)
    Rejected { t: f64, input: &'static str, reason: Invalid, total: u64 },
    /// the robot feedback's GUARDED bit changed (a guard node relays the base twist, or no
    /// longer does); `first`: the first feedback from a real robot
    Guard { t: f64, guarded: bool, first: bool },
}

/// The samples of one tick, for an MCAP recording.
#[derive(Debug, Clone, Copy)]
pub struct Tick {
    /// the stylus sample this tick took, if a new one came
    pub stylus: Option<StylusState>,
    /// the robot feedback this tick took, if a new one came
    pub feedback: Option<RobotFeedback>,
    /// the force sent, if one was
    pub force: Option<ForceCommand>,
    pub command: RobotCommand,
}

pub struct Settings {
    pub record: Option<PathBuf>,
    pub flight_dir: PathBuf,
    /// ring capacity in rows; 0 turns the flight recorder off
    pub flight_rows: usize,
    /// the stack's `[ipc]` (its prefix names the flight dumps)
    pub ipc: IpcConfig,
    pub case: String,
    /// the stack to listen to for the stylus's reach (haptic_stats), and the half-ranges to
    /// check against it; None: no check
    pub range_check: Option<(shm_types::IpcConfig, SwitchingConfig)>,
}

/// Warns once when the configured half-ranges lie far beyond what the stylus reaches, as the
/// haptic driver reports it (`haptic_stats`, once a second from its start). Its own node: made
/// on the recorder's thread.
struct RangeCheck {
    stats: Inbox<HapticStats>,
    switching: SwitchingConfig,
    _ipc: Ipc,
}

impl RangeCheck {
    fn open(ipc: &shm_types::IpcConfig, switching: SwitchingConfig) -> Option<RangeCheck> {
        let node = Ipc::open_cfg(ipc, "teleopd-range").ok()?;
        let stats = Inbox::new(node.subscriber(&node.names.haptic_stats()).ok()?);
        Some(RangeCheck { stats, switching, _ipc: node })
    }

    /// True once it has checked (then it is dropped).
    fn poll(&mut self) -> bool {
        let Some(s) = self.stats.poll(shm_types::now_ns()) else { return false };
        if s.reach == [0.0; 4] {
            return false;
        }
        for w in self.switching.beyond_reach(s.reach) {
            tracing::warn!("{w}");
        }
        true
    }
}

/// The loop's handle: never blocks, never allocates, never wakes the recorder thread.
pub struct RecorderTx {
    /// (the row's number, the row)
    rows: Lane<(u64, Row)>,
    /// (rows handed over before the event, the event)
    events: Lane<(u64, Event)>,
    /// rows handed over so far, dropped ones included: the next row's number
    rows_sent: u64,
    /// the samples of each tick, with an MCAP recording
    ticks: Option<Lane<Tick>>,
}

impl RecorderTx {
    #[inline]
    pub fn row(&mut self, r: Row) {
        let n = self.rows_sent;
        self.rows_sent += 1;
        self.rows.push((n, r));
    }

    /// An event after every row handed over so far (the tick's own row included).
    #[inline]
    pub fn event(&mut self, e: Event) {
        self.events.push((self.rows_sent, e));
    }

    /// The tick's samples, for an MCAP recording (nothing without one).
    #[inline]
    pub fn tick(&mut self, t: Tick) {
        if let Some(l) = &self.ticks {
            l.push(t);
        }
    }

    /// Rows dropped, and with an MCAP recording the ticks dropped (the larger).
    pub fn rows_dropped(&self) -> u64 {
        self.rows.dropped().max(self.ticks.as_ref().map_or(0, |l| l.dropped()))
    }

    pub fn events_dropped(&self) -> u64 {
        self.events.dropped()
    }
}

#[derive(Debug, Default, serde::Serialize)]
pub struct Summary {
    /// rows (CSV) or messages (MCAP) written to the `--record` file
    pub recorded: u64,
    pub record_error: Option<String>,
    pub flight_dumps: Vec<PathBuf>,
    pub status_changes: u64,
}

struct Recorder {
    s: Settings,
    q: Queues,
    reported_drops: u64,
    last_drop_warning: Instant,
    csv: Option<BufWriter<File>>,
    mcap: Option<McapOut>,
    ring: Option<FlightRecorder>,
    line: String,
    summary: Summary,
    last_dump: HashMap<&'static str, Instant>,
    last_flush: Instant,
    sd: shm_types::notify::Notifier,
    /// a row taken off the queue that belongs after `next_event`
    pending_row: Option<(u64, Row)>,
    /// the oldest event not yet handled, with the number of rows before it
    next_event: Option<(u64, Event)>,
}

/// The channels that do not pass teleopd's loop: latest value, polled at the recorder's rate.
struct Taps {
    truth: Inbox<SimTruth>,
    laser: Inbox<LaserScan>,
    stats: Inbox<HapticStats>,
    world: Inbox<SimWorld>,
    /// this station's bridge's view of the link (the stations apart)
    link: Inbox<LinkStatus>,
    _ipc: Ipc,
}

impl Taps {
    fn open(cfg: &IpcConfig) -> anyhow::Result<Self> {
        let ipc = Ipc::open_cfg(cfg, "teleopd-recorder")?;
        let n = ipc.names.clone();
        Ok(Self {
            truth: Inbox::new(ipc.subscriber(&n.sim_truth())?),
            laser: Inbox::new(ipc.subscriber(&n.laser())?),
            stats: Inbox::new(ipc.subscriber(&n.haptic_stats())?),
            world: Inbox::new(ipc.subscriber(&n.sim_world())?),
            link: Inbox::new(ipc.subscriber(&n.link_status())?),
            _ipc: ipc,
        })
    }
}

/// Opens the `--record` file (an error here is a start-up error) and starts the thread.
pub fn spawn(s: Settings) -> anyhow::Result<(RecorderTx, JoinHandle<Summary>)> {
    let (mut tx, mut q) = channels(ROW_QUEUE);
    if s.record.as_deref().is_some_and(is_mcap) {
        let (lane, rx) = offthread::lane(ROW_QUEUE);
        tx.ticks = Some(lane);
        q.ticks = Some(rx);
    }
    let mut rec = Recorder::new(s, q)?;
    let check = rec.s.range_check.take();
    // the taps and the range check are opened there: iceoryx2 ports stay on the thread that made them
    let h = offthread::spawn("teleopd-recorder", POLL, move || OnThread { range: check.and_then(|(ipc, sw)| RangeCheck::open(&ipc, sw)), rec, taps: None })?;
    Ok((tx, h))
}

/// The recorder's ends of the two lanes, and the row lane's drop counter.
struct Queues {
    rows: Receiver<(u64, Row)>,
    events: Receiver<(u64, Event)>,
    rows_dropped: Arc<AtomicU64>,
    ticks: Option<Receiver<Tick>>,
}

fn channels(row_queue: usize) -> (RecorderTx, Queues) {
    let (rows, rows_rx) = offthread::lane(row_queue);
    let (events, ev_rx) = offthread::lane(EVENT_QUEUE);
    let q = Queues { rows: rows_rx, events: ev_rx, rows_dropped: rows.drop_counter(), ticks: None };
    (RecorderTx { rows, events, rows_sent: 0, ticks: None }, q)
}

/// The recorder on its thread, with what only that thread may hold.
struct OnThread {
    rec: Recorder,
    /// the channels an MCAP recording takes from shared memory itself (opened on first use)
    taps: Option<Option<Taps>>,
    range: Option<RangeCheck>,
}

impl Companion for OnThread {
    type Summary = Summary;

    fn pump(&mut self) -> bool {
        if self.range.as_mut().is_some_and(|r| r.poll()) {
            self.range = None;
        }
        let closed = self.rec.pump();
        if self.rec.mcap.is_some() {
            let ipc = &self.rec.s.ipc;
            let taps = self.taps.get_or_insert_with(|| match Taps::open(ipc) {
                Ok(t) => Some(t),
                Err(e) => {
                    tracing::warn!("--record: cannot subscribe to sim/truth, sim/world, laser, haptic_stats and link/status ({e:#}); recording without them");
                    None
                }
            });
            if let Some(t) = taps {
                self.rec.take_taps(t);
            }
        }
        closed
    }

    fn finish(self) -> Summary {
        self.rec.finish()
    }
}

impl Recorder {
    fn pump(&mut self) -> bool {
        let mut closed = self.take_queued();
        if self.mcap.is_some() {
            closed &= self.take_ticks();
        }
        if shm_types::process::take_dump_request() {
            // everything the loop handed over until now
            self.dump("sigusr1");
        }
        let n = self.q.rows_dropped.load(Ordering::Relaxed);
        if n > self.reported_drops && self.last_drop_warning.elapsed() >= Duration::from_secs(1) {
            tracing::warn!("recording queue full: {n} rows dropped so far (the loop never waits for the recorder)");
            self.reported_drops = n;
            self.last_drop_warning = Instant::now();
        }
        if self.last_flush.elapsed() >= Duration::from_secs(1) {
            self.flush();
        }
        // once the loop is gone and everything it queued is taken
        closed
    }

    fn finish(mut self) -> Summary {
        self.flush();
        if let Some(m) = self.mcap.take() {
            match m.finish() {
                Ok(n) => self.summary.recorded = n,
                Err(e) => self.record_failed(std::io::Error::other(e.to_string())),
            }
        }
        self.summary
    }

    fn new(s: Settings, q: Queues) -> anyhow::Result<Self> {
        let mcap = match &s.record {
            Some(p) if is_mcap(p) => Some(McapOut::create(p, &[("case", &s.case), ("prefix", &s.ipc.prefix)])?),
            _ => None,
        };
        let csv = match &s.record {
            Some(p) if is_mcap(p) => None,
            Some(p) => {
                let f = File::create(p).map_err(|e| anyhow::anyhow!("--record {}: {e}", p.display()))?;
                let mut w = BufWriter::with_capacity(1 << 20, f);
                writeln!(w, "{}\n{HEADER}", comment_line("case", &s.case))?;
                Some(w)
            }
            None => None,
        };
        let ring = (s.flight_rows > 0).then(|| FlightRecorder::new(s.flight_rows));
        Ok(Recorder {
            s,
            q,
            reported_drops: 0,
            last_drop_warning: Instant::now() - Duration::from_secs(2),
            csv,
            mcap,
            ring,
            line: String::with_capacity(512),
            summary: Summary::default(),
            last_dump: HashMap::new(),
            last_flush: Instant::now(),
            sd: shm_types::notify::Notifier::from_env(),
            pending_row: None,
            next_event: None,
        })
    }

    /// Takes everything queued, in the loop's order: the rows handed over before each event,
    /// then the event. True once the loop has hung up and nothing is left.
    fn take_queued(&mut self) -> bool {
        let (rows, events) = (self.q.rows.clone(), self.q.events.clone());
        let mut closed = false;
        loop {
            let row = match self.pending_row.take() {
                Some(r) => Some(r),
                None => match rows.try_recv() {
                    Ok(r) => Some(r),
                    Err(TryRecvError::Empty) => None,
                    Err(TryRecvError::Disconnected) => {
                        closed = true;
                        None
                    }
                },
            };
            // Looked for after the row: an event sent before that row is visible by now.
            if self.next_event.is_none() {
                self.next_event = events.try_recv().ok();
            }
            match (row, self.next_event) {
                // the row came after the event: the event first (its dump ends before this row)
                (Some(r), Some((after, e))) if r.0 >= after => {
                    self.pending_row = Some(r);
                    self.next_event = None;
                    self.event(e);
                }
                (Some((_, r)), _) => self.take(r),
                // the rows before it are all in (or were dropped)
                (None, Some((_, e))) => {
                    self.next_event = None;
                    self.event(e);
                }
                (None, None) => return closed,
            }
        }
    }

    /// Writes the samples of every tick queued; true once the loop hung up and all are taken.
    fn take_ticks(&mut self) -> bool {
        let Some(rx) = self.q.ticks.clone() else { return true };
        let mut err = None;
        let closed = offthread::drain(&rx, |t| {
            let Some(m) = self.mcap.as_mut() else { return };
            let r = (|| {
                if let Some(s) = &t.stylus {
                    m.write(s)?;
                }
                if let Some(f) = &t.feedback {
                    m.write(f)?;
                }
                if let Some(f) = &t.force {
                    m.write(f)?;
                }
                m.write(&t.command)
            })();
            if let Err(e) = r {
                err.get_or_insert(e);
            }
        });
        if let Some(e) = err {
            self.record_failed(std::io::Error::other(e.to_string()));
        }
        closed
    }

    /// Writes what came on the channels the recorder subscribes to itself.
    fn take_taps(&mut self, t: &mut Taps) {
        let Some(m) = self.mcap.as_mut() else { return };
        let now = shm_types::now_ns();
        let mut r = Ok(());
        if let Some(v) = t.truth.poll(now) {
            r = r.and(m.write(&v));
        }
        if let Some(v) = t.laser.poll(now) {
            r = r.and(m.write(&v));
        }
        if let Some(v) = t.stats.poll(now) {
            r = r.and(m.write(&v));
        }
        if let Some(v) = t.world.poll(now) {
            r = r.and(m.write(&v));
        }
        if let Some(v) = t.link.poll(now) {
            r = r.and(m.write(&v));
        }
        if let Err(e) = r {
            self.record_failed(std::io::Error::other(e.to_string()));
        }
    }

    fn take(&mut self, r: Row) {
        if let Some(ring) = &mut self.ring {
            ring.push(r);
        }
        if let Some(w) = &mut self.csv {
            self.line.clear();
            r.to_csv(&mut self.line);
            self.line.push('\n');
            if let Err(e) = w.write_all(self.line.as_bytes()) {
                self.record_failed(e);
            } else {
                self.summary.recorded += 1;
            }
        }
    }

    /// Handled once every row before it is in the ring (see [`Recorder::pump`]).
    fn event(&mut self, e: Event) {
        match e {
            Event::Status { t, from, to, announced } => {
                self.summary.status_changes += 1;
                let bad = matches!(to, MapperStatus::StylusStale | MapperStatus::RobotStale | MapperStatus::Fault);
                if bad && !announced {
                    tracing::warn!("status {} -> {} at t = {t:.3} s", from.name(), to.name());
                } else {
                    tracing::info!("status {} -> {} at t = {t:.3} s", from.name(), to.name());
                }
                self.sd.status(to.name());
                // Leaving `starting` is no incident: an input that never came cannot go stale.
                if bad && !announced && from != MapperStatus::Starting {
                    self.dump(to.name());
                }
            }
            Event::Rejected { t, input, reason, total } => {
                tracing::warn!("rejected {input} sample at t = {t:.3} s: {reason} ({total} rejected so far)");
            }
            Event::Guard { t, guarded: true, .. } => tracing::info!("robot: a guard relays the base twist (t = {t:.3} s)"),
            Event::Guard { t, guarded: false, first: true } => tracing::info!("robot: no guard relays the base twist (t = {t:.3} s)"),
            Event::Guard { t, guarded: false, first: false } => {
                tracing::warn!("robot: the guard no longer relays the base twist (t = {t:.3} s): the base is unguarded if robot-proxy dies")
            }
        }
    }

    fn dump(&mut self, reason: &'static str) {
        let Some(ring) = &self.ring else {
            if reason == "sigusr1" {
                tracing::warn!("SIGUSR1: the flight recorder is off (--flight-seconds 0)");
            }
            return;
        };
        // Not more than once per second per reason: a flapping input would fill the disk.
        if self.last_dump.get(reason).is_some_and(|t| t.elapsed() < Duration::from_secs(1)) {
            return;
        }
        self.last_dump.insert(reason, Instant::now());
        let unix = SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
        let prefix = &self.s.ipc.prefix;
        let path = self.s.flight_dir.join(format!("teleopd-flight-{prefix}-{unix}-{reason}.csv"));
        let comments = [comment_line("case", &self.s.case), comment_line("reason", reason), comment_line("prefix", prefix)];
        match write_ring(&path, &comments, ring) {
            Ok(n) => {
                tracing::warn!("flight recorder: {reason}: wrote the last {n} rows to {}", path.display());
                self.summary.flight_dumps.push(path);
            }
            Err(e) => tracing::error!("flight recorder: {reason}: cannot write {}: {e}", path.display()),
        }
    }

    fn flush(&mut self) {
        self.last_flush = Instant::now();
        if let Some(w) = &mut self.csv {
            if let Err(e) = w.flush() {
                self.record_failed(e);
            }
        }
        if let Some(m) = &mut self.mcap {
            if let Err(e) = m.flush() {
                self.record_failed(std::io::Error::other(e.to_string()));
            }
        }
    }

    fn record_failed(&mut self, e: std::io::Error) {
        let path = self.s.record.as_deref().map(Path::display).map(|d| d.to_string()).unwrap_or_default();
        tracing::error!("--record {path}: {e}; recording stopped (the loop goes on)");
        self.summary.record_error = Some(e.to_string());
        self.csv = None;
        self.mcap = None;
    }
}

fn write_ring(path: &Path, comments: &[String], ring: &FlightRecorder) -> std::io::Result<usize> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let mut w = BufWriter::with_capacity(1 << 20, File::create(path)?);
    for c in comments {
        writeln!(w, "{c}")?;
    }
    writeln!(w, "{HEADER}")?;
    let mut line = String::with_capacity(512);
    for r in ring.rows() {
        line.clear();
        r.to_csv(&mut line);
        line.push('\n');
        w.write_all(line.as_bytes())?;
    }
    w.flush()?;
    Ok(ring.len())
}

#[cfg(test)]
mod tests {
    use super::*;
    use teleop_core::record::parse_csv;

    fn settings(dir: &Path, record: bool, flight_rows: usize) -> Settings {
        Settings {
            record: record.then(|| dir.join("run.csv")),
            flight_dir: dir.join("flight"),
            flight_rows,
            ipc: IpcConfig { prefix: "rectest".into(), ..Default::default() },
            case: "S2".into(),
            range_check: None,
        }
    }

    fn tmp(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("teleopd-recorder-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn row(k: u64, status: MapperStatus) -> Row {
        Row { t: k as f64 * 1e-3, stylus_seq: k, status: status as u32, ..Row::default() }
    }

    fn stale(t: f64) -> Event {
        Event::Status { t, from: MapperStatus::Running, to: MapperStatus::StylusStale, announced: false }
    }

    fn dumps(dir: &Path) -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(dir.join("flight")).map(|rd| rd.map(|e| e.unwrap().path()).collect()).unwrap_or_default();
        v.sort();
        v
    }

    #[test]
    fn a_dump_ends_at_its_event_tick_although_later_rows_are_queued_with_it() {
        let dir = tmp("order");
        let (mut tx, h) = spawn(settings(&dir, true, 1000)).unwrap();
        // all within one poll period: the thread finds rows after the event in the same batch
        for k in 0..300 {
            let st = if k < 200 { MapperStatus::Running } else { MapperStatus::StylusStale };
            tx.row(row(k, st));
            if k == 200 {
                tx.event(stale(0.2));
            }
        }
        drop(tx);
        let s = h.join().unwrap();
        assert_eq!(s.recorded, 300);
        assert_eq!(s.status_changes, 1);
        assert_eq!(s.flight_dumps.len(), 1);
        let ring = parse_csv(&std::fs::read_to_string(&s.flight_dumps[0]).unwrap()).unwrap();
        let seqs: Vec<u64> = ring.iter().map(|r| r.stylus_seq).collect();
        assert_eq!(seqs, (0..=200).collect::<Vec<_>>(), "rows up to and including the event tick, in order");
        let all = parse_csv(&std::fs::read_to_string(dir.join("run.csv")).unwrap()).unwrap();
        assert_eq!(all.iter().map(|r| r.stylus_seq).collect::<Vec<_>>(), (0..300).collect::<Vec<_>>());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn rows_handed_over_across_polls_are_all_recorded_and_a_dump_keeps_the_ring_order() {
        let dir = tmp("polls");
        let (mut tx, h) = spawn(settings(&dir, true, 50)).unwrap();
        for k in 0..120u64 {
            tx.row(row(k, if k < 100 { MapperStatus::Running } else { MapperStatus::RobotStale }));
            if k == 100 {
                tx.event(Event::Status { t: 0.1, from: MapperStatus::Running, to: MapperStatus::RobotStale, announced: false });
            }
            if k % 7 == 0 {
                std::thread::sleep(Duration::from_millis(3));
            }
        }
        drop(tx);
        let s = h.join().unwrap();
        assert_eq!(s.recorded, 120);
        let ring = parse_csv(&std::fs::read_to_string(&s.flight_dumps[0]).unwrap()).unwrap();
        // a 50-row ring: the last 50 rows up to the event
        assert_eq!(ring.iter().map(|r| r.stylus_seq).collect::<Vec<_>>(), (51..=100).collect::<Vec<_>>());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn an_announced_stop_or_leaving_starting_dumps_nothing() {
        let dir = tmp("quiet");
        let (mut tx, h) = spawn(settings(&dir, false, 100)).unwrap();
        tx.row(row(0, MapperStatus::Starting));
        tx.event(Event::Status { t: 0.0, from: MapperStatus::Starting, to: MapperStatus::RobotStale, announced: false });
        tx.row(row(1, MapperStatus::StylusStale));
        tx.event(Event::Status { t: 0.001, from: MapperStatus::RobotStale, to: MapperStatus::StylusStale, announced: true });
        drop(tx);
        let s = h.join().unwrap();
        assert_eq!((s.recorded, s.status_changes), (0, 2));
        assert!(s.flight_dumps.is_empty() && dumps(&dir).is_empty());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn dropped_rows_leave_gaps_and_an_event_after_them_still_ends_the_dump_at_its_tick() {
        // the writer stalled (no pump) while the loop went on: a 4-row queue fills and drops
        let dir = tmp("full");
        let (mut tx, q) = channels(4);
        let mut rec = Recorder::new(settings(&dir, true, 100), q).unwrap();
        for k in 0..6 {
            tx.row(row(k, MapperStatus::Running));
        }
        tx.event(stale(0.006));
        assert_eq!(tx.rows_dropped(), 2);
        assert!(!rec.take_queued());
        // the event came after rows 0..=5, of which 4 and 5 were dropped
        assert_eq!(rec.ring.as_ref().unwrap().rows().map(|r| r.stylus_seq).collect::<Vec<_>>(), [0, 1, 2, 3]);
        assert_eq!(rec.summary.flight_dumps.len(), 1);
        // later rows, a second event within the same batch, more rows behind it
        for k in 6..9 {
            tx.row(row(k, MapperStatus::StylusStale));
        }
        tx.event(Event::Status { t: 0.009, from: MapperStatus::StylusStale, to: MapperStatus::Fault, announced: false });
        tx.row(row(9, MapperStatus::Fault));
        assert!(!rec.take_queued());
        rec.flush();
        assert_eq!(rec.summary.flight_dumps.len(), 2);
        let ring = parse_csv(&std::fs::read_to_string(&rec.summary.flight_dumps[1]).unwrap()).unwrap();
        assert_eq!(ring.iter().map(|r| r.stylus_seq).collect::<Vec<_>>(), [0, 1, 2, 3, 6, 7, 8]);
        assert_eq!(rec.ring.as_ref().unwrap().len(), 8);
        drop(tx);
        assert!(rec.take_queued(), "hung up and drained");
        assert_eq!(rec.summary.recorded + 2, 10, "recorded + dropped = handed over");
        let all = parse_csv(&std::fs::read_to_string(dir.join("run.csv")).unwrap()).unwrap();
        assert_eq!(all.iter().map(|r| r.stylus_seq).collect::<Vec<_>>(), [0, 1, 2, 3, 6, 7, 8, 9]);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
