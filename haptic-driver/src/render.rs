//! The force-rendering state machine of the 1 kHz loop: bounded, slew-rate limited, ramped to
//! zero when the mapping process goes silent, and damped while it guides. Pure: time comes in
//! as an argument, nothing allocates.
//!
//! The damping (choice): a viscous term −B·v on the stylus's own velocity (backward difference
//! of the tip position, low-passed at `velocity_cutoff_hz`), engaged with the guidance: in
//! proportion to the commanded force up to `damping_full_at_n`, none in free space, so free
//! motion stays free. It is the damper of a virtual coupling between the hand and the force
//! field: the field pulls the hand toward where the robot should go, the damper takes the
//! energy out of the loop through the robot's lag (the arm follows its reference at its joint
//! speed limits, so the force lags the stylus), which would otherwise let the grip ring.
//! B = 4 N·s/m by measurement (`teleopd plot approach`, daemon/lab/tests/feel.rs): the 2–30 Hz
//! part of the grip's give under force through one approach is 1.08 / 0.80 / 0.48 mm RMS for S2
//! and 1.78 / 1.35 / 1.13 mm for C3 at B = 2 / 4 / 8; the Omni renders 4 N·s/m well inside its
//! force range at hand speeds (0.4 N at 0.1 m/s).

use crate::passivity::{Passivity, PassivityParams, PassivityState, MAX_HAND_SPEED, STALL_MS};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use shm_types::ConfigError;

/// `[haptic.render]`
///
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderParams {
    /// Bound on |F|, N. The device's reported nominal maximum clamps further at run time.
    pub max_force_n: f64,
    /// Largest change of the output vector per ms, N/ms.
    pub slew_n_per_ms: f64,
    /// Age (now − command stamp) beyond which the last command is stale, ms.
    pub stale_after_ms: f64,
    /// Rate at which a stale output falls to zero, N/ms.
    pub ramp_down_n_per_ms: f64,
    /// B of the guidance damper, N·s/m (0: off).
    pub damping_n_s_per_m: f64,
    /// The damper is fully engaged from this commanded force on, N (and in proportion below).
    pub damping_full_at_n: f64,
    /// Low-pass corner of the stylus velocity the damper acts on, Hz.
    pub velocity_cutoff_hz: f64,
}

impl Default for RenderParams {
    fn default() -> Self {
        // (choice) 5 ms + at most 3.5 ms of ramp: the hand feels zero force within 10 ms of the
        // mapping process dying, whatever force it last sent (issue 4 suggested a 10 ms age;
        // the 10 ms fail-safe bound of the fault requirements needs less).
        Self {
            max_force_n: shm_types::devices::RENDER_MAX_FORCE_N,
            slew_n_per_ms: 0.5,
            stale_after_ms: 5.0,
            ramp_down_n_per_ms: 1.0,
            damping_n_s_per_m: 4.0,
            damping_full_at_n: 0.5,
            velocity_cutoff_hz: 25.0,
        }
    }
}

impl RenderParams {
    pub fn validate(&self, key_prefix: &str) -> Result<(), ConfigError> {
        for (name, v, unit) in [
            ("max_force_n", self.max_force_n, "N"),
            ("slew_n_per_ms", self.slew_n_per_ms, "N/ms"),
            ("stale_after_ms", self.stale_after_ms, "ms"),
            ("ramp_down_n_per_ms", self.ramp_down_n_per_ms, "N/ms"),
            ("damping_full_at_n", self.damping_full_at_n, "N"),
            ("velocity_cutoff_hz", self.velocity_cutoff_hz, "Hz"),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError::new(format!("{key_prefix}.{name}"), format!("must be a positive number of {unit} (got {v})")));
            }
        }
        // passivity: the Omni cannot render a stiffer damper at 1 kHz without buzzing
        if !(self.damping_n_s_per_m.is_finite() && (0.0..=10.0).contains(&self.damping_n_s_per_m)) {
            return Err(ConfigError::new(format!("{key_prefix}.damping_n_s_per_m"), format!("must be within 0..10 N·s/m (got {})", self.damping_n_s_per_m)));
        }
        Ok(())
    }
}

/// The newest force command taken this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceInput {
    /// when the sender made it (CLOCK_MONOTONIC ns, the same clock as `now_ns`)
    pub stamp_ns: u64,
    /// device frame (x away from the operator, y left, z up), N
    pub f: [f64; 3],
    /// the share of `f` that is measured contact (f_tou through the mapping), N: the part the
    /// passivity controller watches ([`crate::passivity`])
    pub f_contact: [f64; 3],
}

/// What the renderer has seen so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RenderCounters {
    /// finite commands taken
    pub accepted: u64,
    /// commands with a NaN or infinite component (output zeroed at once)
    pub rejected_nonfinite: u64,
    /// ticks on which the last command was stale or there was none
    pub stale_ticks: u64,
    /// accepted commands whose magnitude had to be reduced to the bound
    pub clamped: u64,
}

/// Nominal tick, used for the first update, which has no previous tick to measure from.
pub const NOMINAL_TICK_MS: f64 = 1.0;

/// (choice) The slew and ramp budgets grow with the real time since the previous tick, but by
/// at most this much: after a scheduling hiccup the force still moves by no more than two
/// nominal ticks' worth, so a late tick can never produce a jolt.
pub const MAX_STEP_DT_MS: f64 = STALL_MS;

/// Turns the commands of the mapping process into the force the device renders, one call per tick.
#[derive(Debug, Clone)]
pub struct ForceRenderer {
    params: RenderParams,
    limit_n: f64,
    target: Vector3<f64>,
    /// the slew-limited command (the damper acts on top of it), and its contact share
    out: Vector3<f64>,
    target_c: Vector3<f64>,
    out_c: Vector3<f64>,
    /// what was rendered last: `out` plus the damper, bounded
    rendered: Vector3<f64>,
    /// the stylus tip's last position (time, m) and its low-passed velocity, m/s
    last_p: Option<(u64, Vector3<f64>)>,
    velocity: Vector3<f64>,
    last_stamp_ns: Option<u64>,
    last_tick_ns: Option<u64>,
    counters: RenderCounters,
    passivity: Passivity,
}

/// min(max_force_n, device max); a non-finite device maximum is ignored, a non-positive one
/// (a broken device report) renders nothing.
fn effective_limit(max_force_n: f64, device_max_n: f64) -> f64 {
    if device_max_n.is_finite() {
        max_force_n.min(device_max_n).max(0.0)
    } else {
        max_force_n
    }
}

/// `v` shortened to length `limit` if longer, direction kept.
fn clamp_norm(v: Vector3<f64>, limit: f64) -> (Vector3<f64>, bool) {
    let n = v.norm();
    if n > limit {
        (if n > 0.0 { v * (limit / n) } else { Vector3::zeros() }, true)
    } else {
        (v, false)
    }
}

impl ForceRenderer {
    /// `params` must have passed [`RenderParams::validate`]; `device_max_n` is the device's
    /// `HD_NOMINAL_MAX_FORCE` (or `f64::INFINITY` when unknown).
    pub fn new(params: RenderParams, passivity: PassivityParams, device_max_n: f64) -> Self {
        let limit_n = effective_limit(params.max_force_n, device_max_n);
        Self {
            params,
            limit_n,
            target: Vector3::zeros(),
            out: Vector3::zeros(),
            target_c: Vector3::zeros(),
            out_c: Vector3::zeros(),
            rendered: Vector3::zeros(),
            last_p: None,
            velocity: Vector3::zeros(),
            last_stamp_ns: None,
            last_tick_ns: None,
            counters: RenderCounters::default(),
            passivity: Passivity::new(passivity),
        }
    }

    /// Change the device maximum at run time (e.g. once the device reports it). The held
    /// command and the output shrink to the new bound at once.
    pub fn set_device_max_n(&mut self, device_max_n: f64) {
        self.limit_n = effective_limit(self.params.max_force_n, device_max_n);
        self.target = clamp_norm(self.target, self.limit_n).0;
        self.out = clamp_norm(self.out, self.limit_n).0;
        self.target_c = clamp_norm(self.target_c, self.limit_n).0;
        self.out_c = clamp_norm(self.out_c, self.limit_n).0;
        self.rendered = clamp_norm(self.rendered, self.limit_n).0;
    }

    /// Where the stylus tip is this tick (any fixed origin, m): the damper's velocity estimate.
    pub fn observe(&mut self, now_ns: u64, p: [f64; 3]) {
        self.passivity.observe(now_ns, p);
        let p = Vector3::from(p);
        if !p.iter().all(|v| v.is_finite()) {
            (self.last_p, self.velocity) = (None, Vector3::zeros());
            return;
        }
        if let Some((t, last)) = self.last_p {
            let dt = now_ns.saturating_sub(t) as f64 * 1e-9;
            if dt > 0.0 {
                let v = (p - last) / dt;
                if v.norm() > MAX_HAND_SPEED {
                    // a jump (a script looping, a device re-homing), not the hand's motion
                    self.velocity = Vector3::zeros();
                } else {
                    let tau = 1.0 / (2.0 * std::f64::consts::PI * self.params.velocity_cutoff_hz);
                    self.velocity += (v - self.velocity) * (dt / (tau + dt));
                }
            }
        }
        self.last_p = Some((now_ns, p));
    }

    /// Drops the held command (the output then slews to zero), until the next command.
    pub fn mute(&mut self) {
        self.target = Vector3::zeros();
        self.target_c = Vector3::zeros();
    }

    /// The stylus velocity the damper acts on, m/s.
    pub fn velocity(&self) -> [f64; 3] {
        self.velocity.into()
    }

    /// One tick: take the newest command (if any) and return the force to render, N, device frame.
    pub fn update(&mut self, now_ns: u64, cmd: Option<ForceInput>) -> [f64; 3] {
        let dt_ms = match self.last_tick_ns {
            Some(prev) => (now_ns.saturating_sub(prev) as f64 * 1e-6).min(MAX_STEP_DT_MS),
            None => NOMINAL_TICK_MS,
        };
        self.last_tick_ns = Some(now_ns);

        if let Some(c) = cmd {
            if !c.f.iter().chain(c.f_contact.iter()).all(|v| v.is_finite()) {
                // a broken command may mean a broken sender: drop everything it said
                self.counters.rejected_nonfinite += 1;
                self.target = Vector3::zeros();
                self.out = Vector3::zeros();
                self.target_c = Vector3::zeros();
                self.out_c = Vector3::zeros();
                self.rendered = Vector3::zeros();
                self.last_stamp_ns = None;
                self.passivity.rendered(Vector3::zeros(), 0.0);
                return [0.0; 3];
            }
            self.counters.accepted += 1;
            let f = Vector3::from(c.f);
            let (bounded, clamped) = clamp_norm(f, self.limit_n);
            if clamped {
                self.counters.clamped += 1;
            }
            // the contact share shrinks with the command it is part of
            let shrink = if clamped && f.norm() > 0.0 { bounded.norm() / f.norm() } else { 1.0 };
            self.target = bounded;
            self.target_c = clamp_norm(Vector3::from(c.f_contact) * shrink, self.limit_n).0;
            self.last_stamp_ns = Some(c.stamp_ns);
        }

        let (goal, goal_c, rate) = if self.is_stale(now_ns) {
            self.counters.stale_ticks += 1;
            (Vector3::zeros(), Vector3::zeros(), self.params.ramp_down_n_per_ms)
        } else {
            (self.target, self.target_c, self.params.slew_n_per_ms)
        };
        let max_step = rate * dt_ms;
        let slew = |from: Vector3<f64>, to: Vector3<f64>| {
            let step = to - from;
            let n = step.norm();
            if n > max_step {
                from + step * (max_step / n)
            } else {
                to
            }
        };
        self.out = slew(self.out, goal);
        self.out_c = slew(self.out_c, goal_c);
        let engaged = (self.out.norm() / self.params.damping_full_at_n).min(1.0);
        let damper = self.velocity * (-self.params.damping_n_s_per_m * engaged);
        // the port: everything but the conservative virtual forces, which pass unchanged
        let virtual_f = self.out - self.out_c;
        let dt_s = dt_ms * 1e-3;
        let correction = self.passivity.control(self.out_c + damper, self.out_c, self.velocity, dt_s);
        let commanded = self.out + damper;
        // the damper and the controller ride on the command, and the sum obeys the same rate
        // limit: the hand never feels a step, whatever the velocity estimate does
        let total = clamp_norm(commanded + correction, self.limit_n).0;
        self.rendered = slew(self.rendered, total);
        // what the controller really took out: the rendered force beyond command and damper,
        // against the motion
        let dissipated = -(self.rendered - commanded).dot(&self.velocity) * dt_s;
        let acted = correction != Vector3::zeros();
        self.passivity.rendered(self.rendered - virtual_f, if acted { dissipated } else { 0.0 });
        self.output()
    }

    /// No command yet, or the last one older than `stale_after_ms` at `now_ns`. A stamp from the
    /// future counts as age 0.
    pub fn is_stale(&self, now_ns: u64) -> bool {
        match self.last_stamp_ns {
            None => true,
            Some(s) => now_ns.saturating_sub(s) as f64 * 1e-6 > self.params.stale_after_ms,
        }
    }

    /// The force rendered by the last update, N.
    pub fn output(&self) -> [f64; 3] {
        self.rendered.into()
    }

    /// min(max_force_n, device maximum), N.
    pub fn limit_n(&self) -> f64 {
        self.limit_n
    }

    pub fn counters(&self) -> RenderCounters {
        self.counters
    }

    pub fn params(&self) -> &RenderParams {
        &self.params
    }

    /// The passivity observer's and controller's state.
    pub fn passivity(&self) -> PassivityState {
        self.passivity.state()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::passivity::{PassivityParams, PassivityState};
    use proptest::prelude::*;

    const MS: u64 = 1_000_000;

    fn norm(v: [f64; 3]) -> f64 {
        Vector3::from(v).norm()
    }

    /// A command that is all contact share (the renderer's generic path: bound, slew, ramp).
    fn cmd(stamp_ns: u64, f: [f64; 3]) -> Option<ForceInput> {
        Some(ForceInput { stamp_ns, f, f_contact: f })
    }

    /// A stylus moving at `v` m/s along x, observed every ms up to `now`.
    fn moving(r: &mut ForceRenderer, v: f64, ticks: u64) {
        for k in 0..=ticks {
            r.observe(k * MS, [v * k as f64 * 1e-3, 0.0, 0.0]);
        }
    }

    /// A mass on a hand spring pressing into a stiff wall whose force is computed from where the
    /// mass was 20 ms ago (the lag of a remote arm), rendered at 1 kHz (zero-order hold) with no
    /// damper of the renderer's own. Returns the peak-to-peak motion over the last second (m) and
    /// the passivity observer's state.
    fn delayed_wall(controller: crate::passivity::Controller) -> (f64, PassivityState) {
        let params = RenderParams { damping_n_s_per_m: 0.0, ..RenderParams::default() };
        let pc = PassivityParams { controller, ..PassivityParams::default() };
        let mut r = ForceRenderer::new(params, pc, f64::INFINITY);
        let (m, k_hand, c_hand, set, k_wall, lag) = (0.1, 300.0, 0.5, -0.005, 1000.0, 20usize);
        let (mut x, mut v) = (0.002, 0.0);
        let mut past = std::collections::VecDeque::from(vec![x; lag]);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for k in 0..6000u64 {
            r.observe(k * MS, [x, 0.0, 0.0]);
            let seen = past.pop_front().unwrap();
            past.push_back(x);
            let wall = k_wall * (-seen).max(0.0);
            let f = r.update(k * MS, cmd(k * MS, [wall, 0.0, 0.0]))[0];
            for _ in 0..10 {
                let a = (f + k_hand * (set - x) - c_hand * v) / m;
                v += a * 1e-4;
                x += v * 1e-4;
            }
            if k >= 5000 {
                (lo, hi) = (lo.min(x), hi.max(x));
            }
        }
        (hi - lo, r.passivity())
    }

    #[test]
    fn a_delayed_wall_rings_without_the_controller_and_holds_still_with_it() {
        let (off, off_e) = delayed_wall(crate::passivity::Controller::Off);
        let (on, on_e) = delayed_wall(crate::passivity::Controller::Tdpa);
        eprintln!(
            "delayed wall: last second {:.2} mm p-p off, {:.2} mm on; worst energy {:.2} mJ off, {:.3} mJ on",
            off * 1e3,
            on * 1e3,
            off_e.worst_energy_j * 1e3,
            on_e.worst_energy_j * 1e3
        );
        // without it the wall pumps energy into the hand and the motion does not die out
        assert!(off > 2e-3 && off_e.worst_energy_j < -10e-3, "{off} m, {off_e:?}");
        // with it the port gives back little more than it took (the controller's bound and the
        // slew limit let a few mJ through at the first touch), and the motion stays small
        assert!(on < 1e-3 && on * 100.0 < off, "{on} m, {on_e:?}");
        assert!(on_e.worst_energy_j > -10e-3 && on_e.worst_energy_j * 100.0 > off_e.worst_energy_j && on_e.dissipated_j > 0.0, "{on_e:?}");
    }

    /// The documented bound on the total damping (guidance damper plus the controller's) leaves
    /// a free stylus of the Omni's estimated apparent mass (0.1 kg at the tip, no hand) stable:
    /// its velocity decays without overshooting into a growing oscillation.
    #[test]
    fn the_bound_on_the_damping_leaves_a_free_stylus_stable() {
        let p = RenderParams { damping_n_s_per_m: crate::passivity::MAX_DAMPING_BOUND, ..RenderParams::default() };
        let mut r = ForceRenderer::new(p, PassivityParams { max_damping_n_s_per_m: 0.0, ..PassivityParams::default() }, f64::INFINITY);
        let (m, mut x, mut v) = (0.1, 0.0, 0.0);
        let mut peak_late: f64 = 0.0;
        for k in 0..2000u64 {
            r.observe(k * MS, [x, 0.0, 0.0]);
            // a steady command across the motion keeps the damper fully engaged; a flick of the
            // stylus gives it 0.2 m/s along x in the first 10 ms
            let f = r.update(k * MS, cmd(k * MS, [0.0, 0.0, 1.0]))[0] + if k < 10 { 2.0 } else { 0.0 };
            for _ in 0..10 {
                v += f / m * 1e-4;
                x += v * 1e-4;
            }
            if k > 300 {
                peak_late = peak_late.max(v.abs());
            }
        }
        assert!(peak_late < 0.01 * 0.2, "the free stylus still moves at {peak_late} m/s after 300 ms");
        assert!(PassivityParams::default().validate("haptic.passivity", RenderParams::default().damping_n_s_per_m).is_ok());
    }

    #[test]
    fn a_jump_of_the_tip_gives_no_step_of_force() {
        // a guided stylus whose position jumps 5 cm in one tick (a looping script): the damper
        // takes no velocity from it, and the rendered force moves within the slew limit
        let p = RenderParams::default();
        let mut r = ForceRenderer::new(p.clone(), PassivityParams::default(), f64::INFINITY);
        let mut prev = [0.0; 3];
        for k in 0..=400u64 {
            let x = if k < 200 { 0.0 } else { 0.05 };
            r.observe(k * MS, [x, 0.0, 0.0]);
            let f = r.update(k * MS, cmd(k * MS, [0.0, 1.0, 0.0]));
            let d = ((f[0] - prev[0]).powi(2) + (f[1] - prev[1]).powi(2) + (f[2] - prev[2]).powi(2)).sqrt();
            assert!(d <= p.slew_n_per_ms * 1.0 + 1e-9, "tick {k}: the force stepped {d} N");
            prev = f;
        }
        assert_eq!(r.velocity(), [0.0; 3]);
    }

    #[test]
    fn the_damper_acts_only_while_guiding_and_against_the_motion() {
        let p = RenderParams::default();
        let mut r = ForceRenderer::new(p.clone(), PassivityParams::default(), f64::INFINITY);
        // free space: no command, the stylus moves at 0.2 m/s: nothing rendered
        moving(&mut r, 0.2, 200);
        assert_eq!(r.update(200 * MS, None), [0.0; 3]);
        assert!((r.velocity()[0] - 0.2).abs() < 1e-6, "{:?}", r.velocity());
        // a steady 1 N guidance along y (≥ damping_full_at_n): F = (−B·v, 1, 0)
        let mut r = ForceRenderer::new(p.clone(), PassivityParams::default(), f64::INFINITY);
        for k in 0..=200 {
            r.observe(k * MS, [0.2 * k as f64 * 1e-3, 0.0, 0.0]);
            r.update(k * MS, cmd(k * MS, [0.0, 1.0, 0.0]));
        }
        let f = r.output();
        assert!((f[0] + p.damping_n_s_per_m * 0.2).abs() < 1e-6 && (f[1] - 1.0).abs() < 1e-9, "{f:?}");
        // half the engagement force: half the damping
        let mut r = ForceRenderer::new(p.clone(), PassivityParams::default(), f64::INFINITY);
        for k in 0..=200 {
            r.observe(k * MS, [0.2 * k as f64 * 1e-3, 0.0, 0.0]);
            r.update(k * MS, cmd(k * MS, [0.0, 0.25, 0.0]));
        }
        assert!((r.output()[0] + 0.5 * p.damping_n_s_per_m * 0.2).abs() < 1e-6, "{:?}", r.output());
        // off
        let mut r = ForceRenderer::new(RenderParams { damping_n_s_per_m: 0.0, ..p }, PassivityParams::default(), f64::INFINITY);
        for k in 0..=200 {
            r.observe(k * MS, [0.2 * k as f64 * 1e-3, 0.0, 0.0]);
            r.update(k * MS, cmd(k * MS, [0.0, 1.0, 0.0]));
        }
        assert_eq!(r.output()[0], 0.0);
    }

    #[test]
    fn the_velocity_is_low_passed_and_a_bad_position_resets_it() {
        let mut r = ForceRenderer::new(RenderParams::default(), PassivityParams::default(), f64::INFINITY);
        r.observe(0, [0.0; 3]);
        // a 1 mm jump in one tick (1 m/s raw) is seen as much less: 25 Hz, τ ≈ 6.4 ms
        r.observe(MS, [0.001, 0.0, 0.0]);
        let v = r.velocity()[0];
        assert!(v > 0.1 && v < 0.2, "{v}");
        r.observe(2 * MS, [f64::NAN, 0.0, 0.0]);
        assert_eq!(r.velocity(), [0.0; 3]);
        assert!(RenderParams { damping_n_s_per_m: 11.0, ..Default::default() }.validate("haptic.render").is_err());
    }

    #[test]
    fn magnitude_is_clamped_direction_kept_and_counted() {
        let mut r = ForceRenderer::new(RenderParams::default(), PassivityParams::default(), f64::INFINITY);
        assert_eq!(r.limit_n(), 3.5);
        let mut out = [0.0; 3];
        for k in 0..20 {
            out = r.update(k * MS, cmd(k * MS, [6.0, 0.0, 8.0]));
        }
        // |(6, 0, 8)| = 10 → 3.5 along (0.6, 0, 0.8)
        assert!((out[0] - 2.1).abs() < 1e-12 && out[1] == 0.0 && (out[2] - 2.8).abs() < 1e-12, "{out:?}");
        assert_eq!(r.counters().clamped, 20);
        assert_eq!(r.counters().accepted, 20);
        // a command inside the bound is not counted
        r.update(20 * MS, cmd(20 * MS, [1.0, 0.0, 0.0]));
        assert_eq!(r.counters().clamped, 20);
    }

    #[test]
    fn device_maximum_clamps_further() {
        let mut r = ForceRenderer::new(RenderParams::default(), PassivityParams::default(), 3.3);
        assert_eq!(r.limit_n(), 3.3);
        let mut out = [0.0; 3];
        for k in 0..20 {
            out = r.update(k * MS, cmd(k * MS, [0.0, -5.0, 0.0]));
        }
        assert!((out[1] + 3.3).abs() < 1e-12);
        // lowered at run time: output shrinks at once
        r.set_device_max_n(1.0);
        assert!((norm(r.output()) - 1.0).abs() < 1e-12);
        assert!((norm(r.update(20 * MS, None)) - 1.0).abs() < 1e-12);
        // unknown (NaN) device max falls back to max_force_n; a non-positive one renders nothing
        assert_eq!(ForceRenderer::new(RenderParams::default(), PassivityParams::default(), f64::NAN).limit_n(), 3.5);
        assert_eq!(ForceRenderer::new(RenderParams::default(), PassivityParams::default(), -1.0).limit_n(), 0.0);
    }

    #[test]
    fn defaults_bring_the_largest_force_to_zero_within_10_ms_of_the_last_command() {
        let mut r = ForceRenderer::new(RenderParams::default(), PassivityParams::default(), f64::INFINITY);
        // build up to the bound, commands every ms
        for k in 0..20 {
            r.update(k * MS, cmd(k * MS, [3.5, 0.0, 0.0]));
        }
        assert!((norm(r.output()) - 3.5).abs() < 1e-12);
        // the sender dies after the command at 19 ms
        let mut zero_at = None;
        for k in 20..40 {
            if norm(r.update(k * MS, None)) == 0.0 {
                zero_at.get_or_insert(k);
            }
        }
        let zero_at = zero_at.expect("force reached zero");
        assert!(zero_at - 19 <= 10, "zero {} ms after the last command", zero_at - 19);
    }

    #[test]
    fn output_is_slew_limited() {
        let p = RenderParams { stale_after_ms: 10.0, ..RenderParams::default() };
        let mut r = ForceRenderer::new(p, PassivityParams::default(), f64::INFINITY);
        // 0 → 3 N along x at 0.5 N/ms: 0.5, 1.0, ..., 3.0 after six 1 ms ticks
        let expect = [0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.0];
        for (k, e) in expect.iter().enumerate() {
            let k = k as u64;
            let out = r.update(k * MS, if k == 0 { cmd(0, [3.0, 0.0, 0.0]) } else { None });
            assert!((out[0] - e).abs() < 1e-12, "tick {k}: {out:?}");
        }
        // a turn to (0, 3, 0) steps along the straight line, 0.5 N per ms of vector length
        let out = r.update(7 * MS, cmd(7 * MS, [0.0, 3.0, 0.0]));
        let d = 0.5 / 2f64.sqrt();
        assert!((out[0] - (3.0 - d)).abs() < 1e-12 && (out[1] - d).abs() < 1e-12, "{out:?}");
        // half a ms between ticks: half the step
        let out = r.update(7 * MS + MS / 2, None);
        assert!((out[0] - (3.0 - 1.5 * d)).abs() < 1e-12 && (out[1] - 1.5 * d).abs() < 1e-12, "{out:?}");
    }

    #[test]
    fn a_late_tick_steps_at_most_two_nominal_ticks() {
        let mut r = ForceRenderer::new(RenderParams::default(), PassivityParams::default(), f64::INFINITY);
        r.update(0, cmd(0, [0.0, 0.0, 0.0]));
        // 50 ms later with a fresh command
        let out = r.update(50 * MS, cmd(50 * MS, [0.0, 0.0, 3.0]));
        assert!((out[2] - 0.5 * MAX_STEP_DT_MS).abs() < 1e-12, "{out:?}");
    }

    #[test]
    fn stale_command_ramps_to_zero_at_the_ramp_rate() {
        let p = RenderParams { ramp_down_n_per_ms: 0.25, stale_after_ms: 10.0, ..RenderParams::default() };
        let mut r = ForceRenderer::new(p, PassivityParams::default(), f64::INFINITY);
        r.update(0, cmd(0, [2.0, 0.0, 0.0]));
        for k in 1..=10 {
            r.update(k * MS, None);
        }
        // at 10 ms the command is exactly stale_after old: still fresh
        assert_eq!(r.output(), [2.0, 0.0, 0.0]);
        assert_eq!(r.counters().stale_ticks, 0);
        let mut prev = 2.0;
        for k in 11..=30 {
            let out = r.update(k * MS, None);
            let e = (prev - 0.25f64).max(0.0);
            assert!((out[0] - e).abs() < 1e-12, "tick {k}: {out:?}");
            prev = out[0];
        }
        assert_eq!(r.output(), [0.0; 3]);
        assert_eq!(r.counters().stale_ticks, 20);
        // a fresh command brings it back, slewing from zero
        let out = r.update(31 * MS, cmd(31 * MS, [2.0, 0.0, 0.0]));
        assert!((out[0] - 0.5).abs() < 1e-12);
        assert!(!r.is_stale(31 * MS));
    }

    #[test]
    fn an_old_stamp_is_stale_on_arrival_and_no_command_means_zero() {
        let mut r = ForceRenderer::new(RenderParams::default(), PassivityParams::default(), f64::INFINITY);
        for k in 0..5 {
            assert_eq!(r.update(k * MS, None), [0.0; 3]);
        }
        assert_eq!(r.counters().stale_ticks, 5);
        // stamped 20 ms before now: accepted, but stale, so nothing is rendered
        assert_eq!(r.update(30 * MS, cmd(10 * MS, [1.0, 1.0, 1.0])), [0.0; 3]);
        assert_eq!(r.counters().accepted, 1);
        assert_eq!(r.counters().stale_ticks, 6);
        // a stamp slightly in the future counts as fresh
        let out = r.update(31 * MS, cmd(32 * MS, [1.0, 0.0, 0.0]));
        assert!((out[0] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn non_finite_command_zeroes_the_output_at_once() {
        let mut r = ForceRenderer::new(RenderParams::default(), PassivityParams::default(), f64::INFINITY);
        for k in 0..10 {
            r.update(k * MS, cmd(k * MS, [3.0, 0.0, 0.0]));
        }
        assert_eq!(r.output(), [3.0, 0.0, 0.0]);
        for (k, bad) in [[f64::NAN, 0.0, 0.0], [0.0, f64::INFINITY, 0.0], [0.0, 0.0, f64::NEG_INFINITY]].into_iter().enumerate() {
            assert_eq!(r.update((10 + k as u64) * MS, cmd((10 + k as u64) * MS, bad)), [0.0; 3]);
            assert_eq!(r.output(), [0.0; 3]);
        }
        assert_eq!(r.counters().rejected_nonfinite, 3);
        assert_eq!(r.counters().accepted, 10);
        // the previous command is forgotten: nothing comes back without a new one
        assert_eq!(r.update(13 * MS, None), [0.0; 3]);
        assert!(r.is_stale(13 * MS));
        let out = r.update(14 * MS, cmd(14 * MS, [3.0, 0.0, 0.0]));
        assert!((out[0] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn validate_rules() {
        let ok = RenderParams::default();
        assert_eq!(ok.validate("haptic.render"), Ok(()));
        let cases = [
            (RenderParams { max_force_n: 0.0, ..ok.clone() }, "haptic.render.max_force_n"),
            (RenderParams { slew_n_per_ms: -1.0, ..ok.clone() }, "haptic.render.slew_n_per_ms"),
            (RenderParams { stale_after_ms: f64::NAN, ..ok.clone() }, "haptic.render.stale_after_ms"),
            (RenderParams { ramp_down_n_per_ms: f64::INFINITY, ..ok.clone() }, "haptic.render.ramp_down_n_per_ms"),
        ];
        for (p, key) in cases {
            let e = p.validate("haptic.render").unwrap_err();
            assert_eq!(e.key, key);
            assert!(e.reason.contains("must be a positive number"), "{e}");
        }
    }

    #[test]
    fn toml_section_reads_and_rejects_unknown_keys() {
        let p: RenderParams = toml::from_str("slew_n_per_ms = 0.2").unwrap();
        assert_eq!(p, RenderParams { slew_n_per_ms: 0.2, ..RenderParams::default() });
        assert!(toml::from_str::<RenderParams>("max_force = 1.0").is_err());
    }

    #[derive(Debug, Clone)]
    enum Ev {
        Tick(u64),
        Cmd(u64, [f64; 3], u64),
        Bad(u64),
    }

    fn events() -> impl Strategy<Value = Vec<Ev>> {
        let f = (-10.0f64..10.0, -10.0f64..10.0, -10.0f64..10.0).prop_map(|(a, b, c)| [a, b, c]);
        prop::collection::vec(
            prop_oneof![
                6 => (0u64..3_000_000).prop_map(Ev::Tick),
                6 => (0u64..3_000_000, f, 0u64..30_000_000).prop_map(|(d, f, age)| Ev::Cmd(d, f, age)),
                1 => (0u64..3_000_000).prop_map(Ev::Bad),
            ],
            1..200,
        )
    }

    proptest! {
        #[test]
        fn output_is_bounded_and_rate_limited(evs in events(), dev_max in 0.5f64..5.0) {
            let p = RenderParams::default();
            let mut r = ForceRenderer::new(p.clone(), PassivityParams::default(), dev_max);
            let limit = p.max_force_n.min(dev_max);
            let mut now = 0u64;
            let mut prev = [0.0; 3];
            let mut first = true;
            for ev in evs {
                let (dt, c) = match ev {
                    Ev::Tick(d) => (d, None),
                    Ev::Cmd(d, f, age) => (d, Some(ForceInput { stamp_ns: (now + d).saturating_sub(age), f, f_contact: if d % 2 == 0 { f } else { [0.0; 3] } })),
                    Ev::Bad(d) => (d, Some(ForceInput { stamp_ns: now + d, f: [f64::NAN, 0.0, 0.0], f_contact: [0.0; 3] })),
                };
                now += dt;
                let out = r.update(now, c);
                prop_assert!(norm(out) <= limit + 1e-12, "{:?} over {}", out, limit);
                let dt_ms = if first { NOMINAL_TICK_MS } else { (dt as f64 * 1e-6).min(MAX_STEP_DT_MS) };
                first = false;
                let step = norm([out[0] - prev[0], out[1] - prev[1], out[2] - prev[2]]);
                let zeroed = matches!(ev, Ev::Bad(_));
                prop_assert!(zeroed || step <= p.slew_n_per_ms.max(p.ramp_down_n_per_ms) * dt_ms + 1e-12,
                    "step {} in {} ms", step, dt_ms);
                if zeroed { prop_assert_eq!(out, [0.0; 3]); }
                prev = out;
            }
        }
    }
}
