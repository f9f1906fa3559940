//! One trait for every haptic device backend, in the device's own control model: the device
//! owns the servo clock and calls the loop's `tick` once per servo period with that tick's
//! reading, then renders the force `tick` returns (libfranka's `Robot::control(callback)`).
//! The same loop code runs on every backend:
//!
//! * [`MockDevice`]: a scripted stylus, or the simulated operator, on a [`Clock`] of its own —
//!   the wall clock ([`RealClock`], absolute deadlines) or simulated time ([`SimClock`], the
//!   lockstep loop);
//! * [`openhaptics::HdDevice`]: a Phantom Omni / Geomagic Touch, whose servo thread is the clock.

pub mod free;
pub mod openhaptics;

use crate::kinematics::OmniParams;
use crate::script::StylusSource;
use free::FreeStylus;

/// One reading of the device, already in the paper's joint convention.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Reading {
    pub joints: [f64; 6],
    /// raw button bits (bit 0 first button, bit 1 second), not yet debounced
    pub buttons: u32,
    /// the inkwell switch, raw (true: the stylus rests in it); None on a device without one
    pub docked: Option<bool>,
}

/// What `probe` reports and what the loop needs to know about the device.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DeviceInfo {
    pub model: String,
    pub serial: String,
    pub driver_version: String,
    /// HD_NOMINAL_MAX_FORCE, N
    pub nominal_max_force_n: f64,
    /// HD_NOMINAL_MAX_CONTINUOUS_FORCE, N
    pub nominal_max_continuous_force_n: f64,
    /// HD_UPDATE_RATE, Hz
    pub update_rate_hz: f64,
    /// usable workspace box (min xyz, max xyz) in the device's own frame, mm
    pub workspace_mm: [f64; 6],
    pub calibrated: bool,
}

/// A device error by its OpenHaptics name where there is one.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceError {
    pub code: u32,
    pub name: &'static str,
    pub detail: String,
}

impl std::fmt::Display for DeviceError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} (0x{:04x}): {}", self.name, self.code, self.detail)
    }
}

impl std::error::Error for DeviceError {}

/// One servo tick, as the device's clock gives it to the loop.
#[derive(Debug)]
pub struct ServoTick {
    /// when the tick started (CLOCK_MONOTONIC, `shm_types::now_ns`, or simulated), ns
    pub now_ns: u64,
    /// when it was due, ns
    pub deadline_ns: u64,
    /// the reading, or the error that ends the loop (given to `tick` once, so the loop can say
    /// why it stops; the force it returns is not rendered)
    pub reading: Result<Reading, DeviceError>,
}

/// What the loop's `tick` asks of the device: the force to render and whether to stop.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ServoAction {
    /// in our stylus frame (x away from the operator, y left, z up), N
    pub force: [f64; 3],
    pub stop: bool,
}

/// What a backend can say of its run besides an error.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DeviceReport {
    /// deadlines given up because a tick ran late (own clocks only: ticks + skipped = periods)
    pub skipped_periods: u64,
    /// what the stylus source reports (the simulated operator's figures), if anything
    pub source: Option<serde_json::Value>,
}

pub trait HapticDevice {
    fn info(&self) -> DeviceInfo;
    /// Runs the servo loop: `tick` once per servo period, from the device's own clock, and the
    /// force it returns rendered (bounded again by the device), until `tick` asks to stop, the
    /// process is asked to stop (`shm_types::process::stop_requested`) or the device fails.
    /// The force is zero when it returns. `tick` must not allocate, block or log. Returns the
    /// error that stopped the loop.
    fn control(&mut self, tick: &mut dyn FnMut(&ServoTick) -> ServoAction) -> Result<(), DeviceError>;
    fn report(&self) -> DeviceReport {
        DeviceReport::default()
    }
}

/// Where a device without a servo thread of its own takes its time from.
pub trait Clock {
    /// Now, ns.
    fn now_ns(&mut self) -> u64;
    /// Waits until `t_ns`; returns the time woken (≥ `t_ns`), or None when the loop must stop
    /// instead.
    fn wait_until(&mut self, t_ns: u64) -> Option<u64>;
}

/// The wall clock: CLOCK_MONOTONIC absolute deadlines. A signal that wakes the sleep early does
/// not cost the tick (the rest of the period is slept), unless it asked the process to stop.
#[derive(Debug, Clone, Copy, Default)]
pub struct RealClock;

impl Clock for RealClock {
    fn now_ns(&mut self) -> u64 {
        shm_types::now_ns()
    }

    fn wait_until(&mut self, t_ns: u64) -> Option<u64> {
        loop {
            if shm_types::process::stop_requested() {
                return None;
            }
            shm_types::sleep_until(t_ns);
            let now = shm_types::now_ns();
            if now >= t_ns {
                return Some(now);
            }
        }
    }
}

/// Simulated time: waiting is free and every tick starts exactly when due.
#[derive(Debug, Clone, Copy)]
pub struct SimClock {
    pub now_ns: u64,
}

impl Clock for SimClock {
    fn now_ns(&mut self) -> u64 {
        self.now_ns
    }

    fn wait_until(&mut self, t_ns: u64) -> Option<u64> {
        self.now_ns = self.now_ns.max(t_ns);
        Some(self.now_ns)
    }
}

/// The mock backend: joints from a scripted or programmatic source ([`StylusSource`], which
/// also feels the rendered force), ticking on its clock at a fixed period. When the source's
/// hand lets go the stylus falls ([`free`]); it has an inkwell. The last force written is kept,
/// so tests can read it.
pub struct MockDevice<S: StylusSource, C: Clock = RealClock> {
    pub source: S,
    pub clock: C,
    pub period_ns: u64,
    pub last_force: [f64; 3],
    pub forces_written: u64,
    pub nominal_max_force_n: f64,
    skipped_periods: u64,
    stylus: FreeStylus,
}

impl<S: StylusSource> MockDevice<S, RealClock> {
    /// On the wall clock.
    pub fn new(source: S, nominal_max_force_n: f64, period_ns: u64) -> Self {
        Self::with_clock(source, nominal_max_force_n, period_ns, RealClock)
    }
}

impl<S: StylusSource, C: Clock> MockDevice<S, C> {
    pub fn with_clock(source: S, nominal_max_force_n: f64, period_ns: u64, clock: C) -> Self {
        Self {
            source,
            clock,
            period_ns,
            last_force: [0.0; 3],
            forces_written: 0,
            nominal_max_force_n,
            skipped_periods: 0,
            stylus: FreeStylus::new(OmniParams::default()),
        }
    }

    /// The Omni whose arm falls when let go (the default Omni otherwise).
    pub fn with_omni(mut self, omni: OmniParams) -> Self {
        self.stylus = FreeStylus::new(omni);
        self
    }

    fn write_force(&mut self, f: [f64; 3]) {
        self.last_force = f;
        self.forces_written += 1;
        self.source.feel(f);
    }
}

impl<S: StylusSource, C: Clock> HapticDevice for MockDevice<S, C> {
    fn info(&self) -> DeviceInfo {
        DeviceInfo {
            model: "mock (scripted stylus)".into(),
            serial: "MOCK-0001".into(),
            driver_version: env!("CARGO_PKG_VERSION").into(),
            nominal_max_force_n: self.nominal_max_force_n,
            nominal_max_continuous_force_n: 0.88,
            update_rate_hz: 1e9 / self.period_ns as f64,
            workspace_mm: [-80.0, -60.0, -35.0, 80.0, 60.0, 35.0],
            calibrated: true,
        }
    }

    /// One tick per period on absolute deadlines; the source's time counts from the first
    /// tick. A tick that ran later than a whole period skips the deadlines already missed
    /// instead of bursting to catch up (counted in [`DeviceReport::skipped_periods`]).
    fn control(&mut self, tick: &mut dyn FnMut(&ServoTick) -> ServoAction) -> Result<(), DeviceError> {
        let period = self.period_ns;
        let first = self.clock.now_ns() + period;
        let mut next = first;
        let mut last_s = 0.0;
        while let Some(t0) = self.clock.wait_until(next) {
            let t_s = t0.saturating_sub(first) as f64 * 1e-9;
            let (held, buttons) = self.source.sample(t_s);
            if self.source.finished() {
                break;
            }
            let (joints, docked) = self.stylus.step(t_s, t_s - last_s, held, self.source.hand(), self.last_force);
            last_s = t_s;
            let action = tick(&ServoTick { now_ns: t0, deadline_ns: next, reading: Ok(Reading { joints, buttons, docked: Some(docked) }) });
            if action.stop {
                break;
            }
            self.write_force(action.force);
            let t1 = self.clock.now_ns();
            next += period;
            if t1 > next {
                let caught_up = t1 - (t1 - next) % period + period;
                self.skipped_periods += (caught_up - next) / period;
                next = caught_up;
            }
        }
        self.write_force([0.0; 3]);
        Ok(())
    }

    fn report(&self) -> DeviceReport {
        DeviceReport { skipped_periods: self.skipped_periods, source: self.source.report() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stylus at rest that counts the ticks it was sampled at and the forces it felt.
    struct Still {
        samples: Vec<f64>,
        felt: Vec<[f64; 3]>,
    }

    impl StylusSource for Still {
        fn sample(&mut self, t_s: f64) -> ([f64; 6], u32) {
            self.samples.push(t_s);
            ([0.0; 6], 0)
        }
        fn feel(&mut self, f: [f64; 3]) {
            self.felt.push(f);
        }
    }

    #[test]
    fn the_mock_ticks_on_its_clock_renders_what_tick_returns_and_ends_at_zero_force() {
        let src = Still { samples: Vec::new(), felt: Vec::new() };
        let mut d = MockDevice::with_clock(src, 3.3, 1_000_000, SimClock { now_ns: 5_000_000 });
        let mut seen = Vec::new();
        let r = d.control(&mut |t| {
            seen.push((t.now_ns, t.deadline_ns));
            ServoAction { force: [seen.len() as f64 * 0.1, 0.0, 0.0], stop: seen.len() == 4 }
        });
        assert!(r.is_ok());
        // the first tick one period after the start, every tick on time
        assert_eq!(seen, [(6_000_000, 6_000_000), (7_000_000, 7_000_000), (8_000_000, 8_000_000), (9_000_000, 9_000_000)]);
        assert_eq!(d.source.samples, [0.0, 0.001, 0.002, 0.003]);
        // three forces rendered, the stopping tick's is not, then zero
        assert_eq!(d.source.felt.len(), 4);
        assert!((d.source.felt[2][0] - 0.3).abs() < 1e-12);
        assert_eq!(d.last_force, [0.0; 3]);
        assert_eq!(d.report().skipped_periods, 0);
    }

    /// A hand that puts the stylus down after `n` samples.
    struct LetsGo(u32);

    impl StylusSource for LetsGo {
        fn sample(&mut self, _t_s: f64) -> ([f64; 6], u32) {
            self.0 = self.0.saturating_sub(1);
            ([0.0; 6], 0)
        }
        fn finished(&self) -> bool {
            self.0 == 0
        }
    }

    #[test]
    fn a_source_that_finished_ends_the_loop_before_its_tick_and_at_zero_force() {
        let mut d = MockDevice::with_clock(LetsGo(3), 3.3, 1_000_000, SimClock { now_ns: 0 });
        let mut ticks = 0;
        d.control(&mut |_| {
            ticks += 1;
            ServoAction { force: [1.0, 0.0, 0.0], stop: ticks > 100 }
        })
        .unwrap();
        // the third sample was the last: no tick ran on it
        assert_eq!(ticks, 2);
        assert_eq!(d.last_force, [0.0; 3]);
    }

    /// A clock on which every tick takes 2.5 periods.
    struct Slow(u64);

    impl Clock for Slow {
        fn now_ns(&mut self) -> u64 {
            self.0 += 2_500_000;
            self.0
        }
        fn wait_until(&mut self, t: u64) -> Option<u64> {
            self.0 = self.0.max(t);
            Some(self.0)
        }
    }

    #[test]
    fn a_late_tick_skips_the_missed_deadlines_and_counts_them() {
        let src = Still { samples: Vec::new(), felt: Vec::new() };
        let mut d = MockDevice::with_clock(src, 3.3, 1_000_000, Slow(0));
        let mut n = 0;
        d.control(&mut |_| {
            n += 1;
            ServoAction { force: [0.0; 3], stop: n == 10 }
        })
        .unwrap();
        let r = d.report();
        assert!(r.skipped_periods >= 9, "{r:?}");
        // no two ticks due at once: the samples are at least a period apart
        assert!(d.source.samples.windows(2).all(|w| w[1] - w[0] >= 0.001 - 1e-12), "{:?}", d.source.samples);
    }
}
