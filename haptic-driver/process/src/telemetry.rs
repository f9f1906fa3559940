//! The non-real-time side of the loop ([`shm_types::offthread`]): the tick hands one small
//! record per tick over a lane (dropped and counted when full); this companion keeps the
//! histograms, writes the `--record` CSV, feeds systemd's watchdog and publishes the stats once
//! a second.

use crossbeam_channel::Receiver;
use hdrhistogram::Histogram;
use shm_types::ipc::{send, Ipc, Pub};
use shm_types::offthread::{self, Companion, Lane};
use shm_types::HapticStats;
use std::io::{BufWriter, Write};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Instant;

#[derive(Debug, Clone, Copy)]
pub struct TickRecord {
    /// CLOCK_MONOTONIC at the start of the tick, ns
    pub t_ns: u64,
    pub stylus_seq: u64,
    /// force rendered this tick, stylus frame, N
    pub force: [f64; 3],
    pub period_ns: u64,
    pub compute_ns: u64,
    pub overrun: bool,
    pub force_received: bool,
    pub force_rejected: u64,
    pub force_stale: bool,
    /// the rendered force answers this tick's own sample
    pub same_tick: bool,
    /// the tick waited for its answer, `wait_ns` long
    pub waited: bool,
    pub wait_ns: u64,
    /// this sample's seq minus the seq the rendered force answers (u64::MAX when stale)
    pub lag_ticks: u64,
    /// the passivity observer and controller after this tick
    pub passivity: haptic_driver::passivity::PassivityState,
    /// the feel of contact, windows closed so far
    pub feel: haptic_driver::feel::FeelFigures,
}

/// The real-time side's handle: never blocks, never allocates.
pub struct TelemetryTx(Lane<TickRecord>);

impl TelemetryTx {
    #[inline]
    pub fn push(&self, r: TickRecord) {
        self.0.push(r);
    }
}

/// Final numbers for the stats file and the demo summary.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct LoopSummary {
    pub ticks: u64,
    pub overruns: u64,
    pub period_us: Percentiles,
    pub compute_us: Percentiles,
    pub forces_received: u64,
    pub forces_rejected: u64,
    pub stale_ticks: u64,
    pub telemetry_dropped: u64,
    pub realtime: bool,
    pub same_tick: SameTick,
}

/// Same-tick closure over the ticks whose force was live (not stale).
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct SameTick {
    /// `same_tick_ticks / live_ticks`
    pub fraction: f64,
    pub live_ticks: u64,
    pub same_tick_ticks: u64,
    /// ticks that waited for their answer
    pub waits: u64,
    /// ticks that waited and still rendered an older force
    pub misses: u64,
    /// the wait of every live tick (0 when the answer was in at once or no wait was due)
    pub wait_us: Percentiles,
    /// sample seq minus the seq the rendered force answers, live ticks
    pub lag_ticks: Percentiles,
    pub budget_us: f64,
    pub mode: haptic_driver::answer::WaitMode,
}

#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Percentiles {
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
}

fn pct(h: &Histogram<u64>) -> Percentiles {
    let us = |v: u64| v as f64 / 1e3;
    Percentiles { p50: us(h.value_at_quantile(0.5)), p99: us(h.value_at_quantile(0.99)), p999: us(h.value_at_quantile(0.999)), max: us(h.max()) }
}

/// `record`: write one CSV row per tick (`t_ns,stylus_seq,fx,fy,fz,period_ns,compute_ns`) there.
pub fn spawn(
    ipc_cfg: shm_types::IpcConfig,
    realtime: bool,
    capacity: usize,
    record: Option<std::path::PathBuf>,
    reach: [f64; 4],
    answer: (f64, haptic_driver::answer::WaitMode),
) -> (TelemetryTx, JoinHandle<LoopSummary>) {
    let (lane, rx) = offthread::lane(capacity);
    let dropped = lane.drop_counter();
    let h = offthread::spawn("haptic-telemetry", offthread::PERIOD, move || Telemetry::new(rx, dropped, &ipc_cfg, realtime, record, reach, answer))
        .expect("spawn telemetry thread");
    (TelemetryTx(lane), h)
}

struct Telemetry {
    rx: Receiver<TickRecord>,
    dropped: Arc<AtomicU64>,
    rec: Option<BufWriter<std::fs::File>>,
    period: Histogram<u64>,
    compute: Histogram<u64>,
    wait: Histogram<u64>,
    lag: Histogram<u64>,
    sum: LoopSummary,
    // Its own node: iceoryx2 ports stay on the thread that made them.
    _ipc: Option<Ipc>,
    stats_pub: Option<Pub<HapticStats>>,
    seq: u64,
    last_pub: Instant,
    // systemd's watchdog, fed only while ticks keep arriving from the loop: a stuck loop
    // stops the pings even though this thread lives on.
    watchdog: shm_types::notify::Notifier,
    ticks_at_ping: u64,
    /// the stylus's reach from the neutral point, published for teleopd's range check
    reach: [f64; 4],
    /// the newest tick's passivity state and feel, and the largest damping and lowest contact
    /// gain since the last stats sample
    passivity: haptic_driver::passivity::PassivityState,
    feel: haptic_driver::feel::FeelFigures,
    peak_damping: f64,
    lowest_gain: f64,
    last_stats: Instant,
}

impl Telemetry {
    fn new(
        rx: Receiver<TickRecord>,
        dropped: Arc<AtomicU64>,
        ipc_cfg: &shm_types::IpcConfig,
        realtime: bool,
        record: Option<std::path::PathBuf>,
        reach: [f64; 4],
        answer: (f64, haptic_driver::answer::WaitMode),
    ) -> Self {
        let rec = record.and_then(|p| match std::fs::File::create(&p) {
            Ok(f) => {
                let mut w = BufWriter::new(f);
                let _ = writeln!(w, "t_ns,stylus_seq,fx,fy,fz,period_ns,compute_ns,same_tick,wait_ns");
                Some(w)
            }
            Err(e) => {
                tracing::error!("cannot write the tick record {}: {e}", p.display());
                None
            }
        });
        // 1 ns .. 10 s at 3 significant digits: recording never allocates.
        let new_h = || Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3).expect("histogram bounds");
        let ipc = Ipc::open_cfg(ipc_cfg, "haptic-telemetry").ok();
        let stats_pub = ipc.as_ref().and_then(|i| i.publisher::<HapticStats>(&i.names.haptic_stats()).ok());
        Self {
            rx,
            dropped,
            rec,
            period: new_h(),
            compute: new_h(),
            wait: new_h(),
            lag: Histogram::<u64>::new_with_bounds(1, 1_000_000, 3).expect("histogram bounds"),
            sum: LoopSummary { realtime, same_tick: SameTick { budget_us: answer.0, mode: answer.1, ..Default::default() }, ..Default::default() },
            _ipc: ipc,
            stats_pub,
            seq: 0,
            last_pub: Instant::now(),
            watchdog: shm_types::notify::Notifier::from_env(),
            ticks_at_ping: 0,
            reach,
            passivity: Default::default(),
            feel: Default::default(),
            peak_damping: 0.0,
            lowest_gain: 1.0,
            last_stats: Instant::now(),
        }
    }

    fn take(&mut self, r: TickRecord) {
        if let Some(w) = self.rec.as_mut() {
            let f = r.force;
            let _ = writeln!(
                w,
                "{},{},{:.6},{:.6},{:.6},{},{},{},{}",
                r.t_ns, r.stylus_seq, f[0], f[1], f[2], r.period_ns, r.compute_ns, r.same_tick as u8, r.wait_ns
            );
        }
        self.peak_damping = self.peak_damping.max(r.passivity.damping);
        self.lowest_gain = self.lowest_gain.min(r.passivity.contact_gain);
        (self.passivity, self.feel) = (r.passivity, r.feel);
        let sum = &mut self.sum;
        sum.ticks += 1;
        if sum.ticks > 1 {
            let _ = self.period.record(r.period_ns.max(1));
        }
        let _ = self.compute.record(r.compute_ns.max(1));
        sum.overruns += r.overrun as u64;
        sum.forces_received += r.force_received as u64;
        sum.forces_rejected += r.force_rejected;
        sum.stale_ticks += r.force_stale as u64;
        if !r.force_stale {
            let st = &mut sum.same_tick;
            st.live_ticks += 1;
            st.same_tick_ticks += r.same_tick as u64;
            st.waits += r.waited as u64;
            st.misses += (r.waited && !r.same_tick) as u64;
            // histograms start at 1: a zero wait records as 1 ns, a lag as lag + 1
            let _ = self.wait.record(r.wait_ns.max(1));
            let _ = self.lag.record(r.lag_ticks.saturating_add(1).min(1_000_000));
        }
    }

    fn same_tick_now(&mut self) {
        let st = &mut self.sum.same_tick;
        st.fraction = if st.live_ticks > 0 { st.same_tick_ticks as f64 / st.live_ticks as f64 } else { 0.0 };
        st.wait_us = pct(&self.wait);
        let h = &self.lag;
        let q = |v: u64| v.saturating_sub(1) as f64;
        st.lag_ticks =
            Percentiles { p50: q(h.value_at_quantile(0.5)), p99: q(h.value_at_quantile(0.99)), p999: q(h.value_at_quantile(0.999)), max: q(h.max()) };
    }

    /// The stats sample (10 Hz, for the live view's passivity meter); the log line once a second.
    fn report(&mut self, log: bool) {
        self.seq += 1;
        self.same_tick_now();
        let (sum, p, c) = (&self.sum, pct(&self.period), pct(&self.compute));
        if log {
            tracing::info!(
                ticks = sum.ticks,
                overruns = sum.overruns,
                "haptic loop: period p50 {:.1} us p99 {:.1} us max {:.1} us; compute p50 {:.2} us p99 {:.2} us",
                p.p50,
                p.p99,
                p.max,
                c.p50,
                c.p99
            );
        }
        let (ps, feel) = (&self.passivity, &self.feel);
        let pc_damping = std::mem::take(&mut self.peak_damping);
        let contact_gain = std::mem::replace(&mut self.lowest_gain, 1.0);
        if let Some(sp) = &self.stats_pub {
            let _ = send(
                sp,
                HapticStats {
                    seq: self.seq,
                    stamp_ns: shm_types::now_ns(),
                    realtime: sum.realtime as u32,
                    ticks: sum.ticks,
                    overruns: sum.overruns,
                    period_p50_us: p.p50,
                    period_p99_us: p.p99,
                    period_max_us: p.max,
                    compute_p50_us: c.p50,
                    compute_p99_us: c.p99,
                    forces_received: sum.forces_received,
                    forces_rejected: sum.forces_rejected,
                    forces_stale: sum.stale_ticks,
                    telemetry_dropped: sum.telemetry_dropped,
                    reach: self.reach,
                    same_tick_fraction: sum.same_tick.fraction,
                    answer_wait_p50_us: sum.same_tick.wait_us.p50,
                    answer_wait_p99_us: sum.same_tick.wait_us.p99,
                    port_energy_mj: ps.energy_j * 1e3,
                    worst_energy_mj: ps.worst_energy_j * 1e3,
                    dissipated_mj: ps.dissipated_j * 1e3,
                    pc_damping_n_s_per_m: pc_damping,
                    contact_gain,
                    contact_s: feel.contact_s,
                    ringing_share: feel.ringing_share(),
                    strong_share: feel.strong_share(),
                    ..Default::default()
                },
            );
        }
    }
}

impl Companion for Telemetry {
    type Summary = LoopSummary;

    fn pump(&mut self) -> bool {
        let rx = self.rx.clone();
        let disconnected = offthread::drain(&rx, |r| self.take(r));
        if self.sum.ticks > self.ticks_at_ping && self.watchdog.watchdog() {
            self.ticks_at_ping = self.sum.ticks;
        }
        if self.last_stats.elapsed().as_millis() >= 100 {
            self.last_stats = Instant::now();
            let log = self.last_pub.elapsed().as_secs() >= 1;
            if log {
                self.last_pub = Instant::now();
            }
            self.sum.telemetry_dropped = self.dropped.load(Ordering::Relaxed);
            self.report(log);
        }
        disconnected
    }

    fn finish(mut self) -> LoopSummary {
        if let Some(mut w) = self.rec.take() {
            let _ = w.flush();
        }
        self.sum.telemetry_dropped = self.dropped.load(Ordering::Relaxed);
        self.sum.period_us = pct(&self.period);
        self.sum.compute_us = pct(&self.compute);
        self.same_tick_now();
        self.sum
    }
}
