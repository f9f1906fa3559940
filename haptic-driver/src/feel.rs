//! The feel of contact, measured on the force the hand gets: how much of the contact time the
//! force rings, and how much of it sits at the device's peak. Streaming, one call per tick, no
//! allocation: the haptic loop and the lockstep loop run the same meter on the rendered force.
//!
//! * **Contact time**: ticks whose force command has ξ_h > 0.5 (the hand works the arm: grasp,
//!   carry, release), cut into windows of 1 s of contact time; a stretch that ends closes its
//!   window early.
//! * **Ringing**: each axis of the rendered force through a 3–15 Hz band-pass (second-order
//!   Butterworth high-pass at 3 Hz, then low-pass at 15 Hz). A *half-cycle* is a swing of the
//!   band-passed force between two turning points at least [`SWING_N`] apart (a turning point is
//!   confirmed once the force has come back that far from it, so noise below the threshold never
//!   counts). A window *rings* when an axis swings through [`RING_HALF_CYCLES`] or more
//!   half-cycles in it: a sustained oscillation of 3 Hz or more, ≥ 0.5 N peak to peak. A window
//!   shorter than 1 s (a stretch's end) needs the same count in proportion, and one under 0.5 s
//!   is contact time that cannot ring.
//! * **Strong**: contact ticks with |F| ≥ [`STRONG_N`].

use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, SQRT_2};

pub const BAND_HZ: (f64, f64) = (3.0, 15.0);
pub const SWING_N: f64 = 0.5;
pub const RING_HALF_CYCLES: f64 = 6.0;
pub const STRONG_N: f64 = 3.0;
/// ξ_h above this is contact time.
pub const CONTACT_XI_H: f64 = 0.5;
const WINDOW_S: f64 = 1.0;
const MIN_WINDOW_S: f64 = 0.5;

/// A second-order section, direct form II transposed.
#[derive(Debug, Clone, Copy, Default)]
struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    z: [f64; 2],
}

impl Biquad {
    /// Butterworth (Q = 1/√2) by the bilinear transform with prewarping (RBJ's cookbook).
    fn butterworth(corner_hz: f64, rate_hz: f64, high: bool) -> Self {
        let w = 2.0 * PI * corner_hz / rate_hz;
        let (s, c) = w.sin_cos();
        let alpha = s / SQRT_2;
        let a0 = 1.0 + alpha;
        let b = if high { [(1.0 + c) / 2.0, -(1.0 + c), (1.0 + c) / 2.0] } else { [(1.0 - c) / 2.0, 1.0 - c, (1.0 - c) / 2.0] };
        Self { b: b.map(|v| v / a0), a: [-2.0 * c / a0, (1.0 - alpha) / a0], z: [0.0; 2] }
    }

    fn step(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.z[0];
        self.z[0] = self.b[1] * x - self.a[0] * y + self.z[1];
        self.z[1] = self.b[2] * x - self.a[1] * y;
        y
    }
}

/// Counts swings of at least [`SWING_N`] between turning points.
#[derive(Debug, Clone, Copy, Default)]
struct Swings {
    /// +1 rising, −1 falling, 0 not yet known
    dir: i8,
    ext: f64,
    lo: f64,
    hi: f64,
}

impl Swings {
    /// True when `x` confirms a turning point (one more half-cycle).
    fn step(&mut self, x: f64) -> bool {
        match self.dir {
            0 => {
                self.hi = self.hi.max(x);
                self.lo = self.lo.min(x);
                if self.hi - x >= SWING_N {
                    (self.dir, self.ext) = (-1, x);
                } else if x - self.lo >= SWING_N {
                    (self.dir, self.ext) = (1, x);
                }
                false
            }
            1 if x > self.ext => {
                self.ext = x;
                false
            }
            1 if self.ext - x >= SWING_N => {
                (self.dir, self.ext) = (-1, x);
                true
            }
            -1 if x < self.ext => {
                self.ext = x;
                false
            }
            -1 if x - self.ext >= SWING_N => {
                (self.dir, self.ext) = (1, x);
                true
            }
            _ => false,
        }
    }
}

/// The figures of a run so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct FeelFigures {
    /// time with ξ_h > 0.5, s
    pub contact_s: f64,
    /// contact time in windows that rang, s
    pub ringing_s: f64,
    /// contact time at |F| ≥ 3 N, s
    pub strong_s: f64,
    /// windows judged, and of them those that rang
    pub windows: u64,
    pub ringing_windows: u64,
}

impl FeelFigures {
    /// ringing_s / contact_s (0 without contact)
    pub fn ringing_share(&self) -> f64 {
        if self.contact_s > 0.0 {
            self.ringing_s / self.contact_s
        } else {
            0.0
        }
    }

    /// strong_s / contact_s (0 without contact)
    pub fn strong_share(&self) -> f64 {
        if self.contact_s > 0.0 {
            self.strong_s / self.contact_s
        } else {
            0.0
        }
    }
}

/// A run's feel as the demo summary and the task report carry it: the meter's figures and the
/// passivity observer's.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FeelReport {
    pub contact_s: f64,
    /// share of the contact time that rang, and that was at |F| ≥ 3 N
    pub ringing_share: f64,
    pub strong_share: f64,
    /// the passivity observer's lowest energy, mJ (below 0: the port gave energy it never took)
    pub worst_energy_mj: f64,
    /// what the passivity controller took out, mJ, and its largest damping, N·s/m
    pub dissipated_mj: f64,
    pub peak_damping_n_s_per_m: f64,
    /// the lowest share of the contact force the controller let through (1: it never cut)
    pub lowest_contact_gain: f64,
}

impl FeelReport {
    pub fn of(f: &FeelFigures, p: &crate::passivity::PassivityState) -> Self {
        Self {
            contact_s: f.contact_s,
            ringing_share: f.ringing_share(),
            strong_share: f.strong_share(),
            worst_energy_mj: p.worst_energy_j * 1e3,
            dissipated_mj: p.dissipated_j * 1e3,
            peak_damping_n_s_per_m: p.peak_damping,
            lowest_contact_gain: p.lowest_contact_gain,
        }
    }
}

#[derive(Debug, Clone)]
pub struct FeelMeter {
    filters: [[Biquad; 2]; 3],
    swings: [Swings; 3],
    /// half-cycles per axis in the open window
    counts: [u32; 3],
    window_s: f64,
    in_contact: bool,
    figures: FeelFigures,
}

impl FeelMeter {
    /// For a loop at `rate_hz`.
    pub fn new(rate_hz: f64) -> Self {
        let f = [Biquad::butterworth(BAND_HZ.0, rate_hz, true), Biquad::butterworth(BAND_HZ.1, rate_hz, false)];
        Self { filters: [f; 3], swings: [Swings::default(); 3], counts: [0; 3], window_s: 0.0, in_contact: false, figures: FeelFigures::default() }
    }

    /// One tick of `dt_s` with the force `f` rendered (N) under a command with `xi_h`.
    pub fn tick(&mut self, dt_s: f64, f: [f64; 3], xi_h: f64) {
        // a broken sample or a stalled tick: no time, and the filters see no step from it
        if !(dt_s.is_finite() && dt_s > 0.0 && dt_s < 0.1 && f.iter().all(|c| c.is_finite())) {
            return;
        }
        let mut turned = [false; 3];
        for (i, fi) in f.iter().enumerate() {
            let [hp, lp] = &mut self.filters[i];
            turned[i] = self.swings[i].step(lp.step(hp.step(*fi)));
        }
        let contact = xi_h > CONTACT_XI_H;
        if !contact {
            if self.in_contact {
                self.close_window();
            }
            self.in_contact = false;
            return;
        }
        if !self.in_contact {
            // a window counts the half-cycles inside it only
            self.counts = [0; 3];
            self.in_contact = true;
        }
        for (c, t) in self.counts.iter_mut().zip(turned) {
            *c += t as u32;
        }
        self.window_s += dt_s;
        self.figures.contact_s += dt_s;
        if (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt() >= STRONG_N {
            self.figures.strong_s += dt_s;
        }
        if self.window_s >= WINDOW_S {
            self.close_window();
        }
    }

    fn close_window(&mut self) {
        let len = self.window_s;
        if len >= MIN_WINDOW_S {
            self.figures.windows += 1;
            let most = *self.counts.iter().max().unwrap_or(&0) as f64;
            if most >= RING_HALF_CYCLES * (len / WINDOW_S).min(1.0) - 1e-9 {
                self.figures.ringing_windows += 1;
                self.figures.ringing_s += len;
            }
        }
        self.window_s = 0.0;
        self.counts = [0; 3];
    }

    /// The figures of the windows closed so far (cheap: for every tick's telemetry).
    pub fn closed(&self) -> FeelFigures {
        self.figures
    }

    /// The figures so far; the open window is judged in them as if it closed now.
    pub fn figures(&self) -> FeelFigures {
        let mut m = self.clone();
        m.close_window();
        m.figures
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 1e-3;

    fn run(m: &mut FeelMeter, seconds: f64, xi_h: f64, f: impl Fn(f64) -> [f64; 3]) {
        let n = (seconds / DT).round() as usize;
        for k in 0..n {
            m.tick(DT, f(k as f64 * DT), xi_h);
        }
    }

    #[test]
    fn a_sustained_oscillation_in_the_band_rings_and_a_steady_or_slow_force_does_not() {
        // 5 Hz, ±0.5 N (1 N peak to peak) on z over a 2 N press: rings, every window
        let mut m = FeelMeter::new(1000.0);
        run(&mut m, 10.0, 1.0, |t| [0.0, 0.0, 2.0 + 0.5 * (2.0 * PI * 5.0 * t).sin()]);
        let f = m.figures();
        assert!((f.contact_s - 10.0).abs() < 1e-6 && f.windows == 10, "{f:?}");
        assert!(f.ringing_share() > 0.85, "{f:?}");
        assert_eq!(f.strong_s, 0.0);
        // the same amplitude at 1 Hz (a slow stroke) and a steady 3.2 N press: no ringing
        for (hz, mean) in [(1.0, 2.0), (0.0, 3.2)] {
            let mut m = FeelMeter::new(1000.0);
            run(&mut m, 10.0, 1.0, |t| [0.0, 0.0, mean + 0.5 * (2.0 * PI * hz * t).sin()]);
            let f = m.figures();
            assert_eq!(f.ringing_s, 0.0, "{hz} Hz: {f:?}");
            if hz == 0.0 {
                assert!(f.strong_share() > 0.99, "{f:?}");
            }
        }
        // 5 Hz but only ±0.15 N (a tremor's answer): below the swing threshold
        let mut m = FeelMeter::new(1000.0);
        run(&mut m, 10.0, 1.0, |t| [0.15 * (2.0 * PI * 5.0 * t).sin(), 0.0, 1.0]);
        assert_eq!(m.figures().ringing_s, 0.0);
    }

    #[test]
    fn only_contact_time_counts() {
        let mut m = FeelMeter::new(1000.0);
        // ringing while driving (ξ_h = 0): not contact
        run(&mut m, 5.0, 0.0, |t| [0.0, 0.0, 0.5 * (2.0 * PI * 6.0 * t).sin()]);
        assert_eq!(m.figures(), FeelFigures::default());
        // 2.5 s of contact: two whole windows and a half one, judged in proportion
        run(&mut m, 2.5, 1.0, |t| [0.0, 0.0, 0.5 * (2.0 * PI * 6.0 * t).sin()]);
        run(&mut m, 1.0, 0.0, |_| [0.0; 3]);
        let f = m.figures();
        assert_eq!(f.windows, 3, "{f:?}");
        assert!((f.contact_s - 2.5).abs() < 1e-6 && (f.ringing_s - 2.5).abs() < 1e-6, "{f:?}");
    }

    #[test]
    fn bad_ticks_are_skipped() {
        let mut m = FeelMeter::new(1000.0);
        m.tick(DT, [f64::NAN, 0.0, 0.0], 1.0);
        m.tick(5.0, [0.0; 3], 1.0);
        m.tick(f64::NAN, [0.0; 3], 1.0);
        assert_eq!(m.figures().contact_s, 0.0);
        run(&mut m, 1.0, 1.0, |_| [0.0, 0.0, 1.0]);
        assert!(m.figures().contact_s > 0.99 && m.figures().ringing_s == 0.0);
    }
}
