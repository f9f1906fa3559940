//! Time-domain passivity at the haptic port (Ryu & Hannaford's TDPA: Hannaford & Ryu 2002,
//! IEEE T-RA 18:1; Ryu, Kwon & Hannaford 2004, IEEE T-RO 20:2): an observer of the energy that
//! the contact channel exchanges with the hand, and a controller, a variable damper on the
//! device side, that dissipates whatever the channel has given the hand beyond what it took.
//!
//! The port. The rendered force is the mapping's conservative virtual forces (f_b, f_att: the
//! paper's potential fields, which pass unchanged) plus the *port force*: the contact share of
//! F_e (f_tou through the mapping, `ForceCommand::f_contact`), the guidance damper and the
//! controller's own damping. Only the port force is observed.
//!
//! The observer, E(n): the energy the hand has put into the port, net. Over each tick the
//! device held the previous port force f(n−1) while the tip moved Δx(n), so the work the hand did
//! on the port is exactly −f(n−1)·Δx(n) (zero-order hold, no velocity estimate in it):
//! E(n) = E(n−1) − f(n−1)·Δx(n). The port is passive while E ≥ 0.
//!
//! The controller. Before rendering f(n), it predicts the tick ahead with the stylus velocity
//! v: E* = E(n) − f(n)·v·T. If E* < 0 it adds −α·v with α = −E*/(|v|²·T), the damping that
//! takes exactly the deficit out, bounded by `max_damping_n_s_per_m`. The next tick's observer
//! sees what was really rendered (after the renderer's bound and slew), so a damping cut by a
//! bound is never counted as dissipated.
//!
//! What the damping bound leaves of the deficit comes off the contact force, through a gain β
//! (choice, by measurement): the contact force is rendered as β·f_contact, β drops at once by
//! the share of the contact's push along the motion that would give the deficit, and comes back
//! at `contact_recovery_per_s` only (the prediction counts the gain it comes back to). At a
//! near standstill the deficit is almost always beyond any damping (α·|v|² is nothing at mm/s),
//! and a cut that returned on the next tick, as the plain controller's did, switched the force
//! on and off with the sign of a noisy velocity: 2–3 N at 40 Hz, the ringing that remained. A
//! gain that falls at once and returns slowly holds the force down steadily instead, along its
//! own direction (the plain cut along the motion also turned it sideways).
//!
//! (choice) E is capped at `energy_cap_mj`: energy the hand stored in the port long ago (a firm
//! press, the guidance damper's work through a long approach) is not kept as credit for a burst
//! later. Clamping the credit only shrinks what the port may return, so passivity still holds.
//!
//! Bad input: a non-finite position or force, a tick after a stall (longer than
//! [`STALL_MS`]: the force held over it is unknown) and a jump of the tip
//! (faster than a hand moves) add no work and are counted; the damping is bounded, so neither
//! the energy nor the damping can explode or go NaN. Pure, no allocation.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use shm_types::ConfigError;

/// Which passivity controller runs at the port (the observer always runs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Controller {
    /// the time-domain passivity controller (variable damping)
    Tdpa,
    /// none: the contact force is rendered as it comes (what the stack did before; for
    /// measuring the difference)
    Off,
}

/// `[haptic.passivity]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PassivityParams {
    pub controller: Controller,
    /// Bound on the controller's damping α, N·s/m. See [`MAX_DAMPING_BOUND`].
    pub max_damping_n_s_per_m: f64,
    /// Cap on the energy the port may hold as credit, mJ.
    pub energy_cap_mj: f64,
    /// How fast the contact gain β comes back after a cut, per s (0: no gain; the plain cut
    /// along the motion, as before, for measuring the difference).
    pub contact_recovery_per_s: f64,
}

/// (choice) The largest total damping (the guidance damper B plus α) the stack will render, N·s/m.
/// A damper that acts on a velocity estimate one low-pass (25 Hz, τ ≈ 6.4 ms) and one tick old
/// is itself an active element for a light, free stylus: m·ẍ = −B·v(t − τ_d) rings once
/// B·τ_d ≳ m/2. The Omni's stylus alone (no hand) has an apparent mass near 0.1 kg at the tip
/// (links and motor inertia through the cable drive; an estimate, no data sheet gives it), so
/// with τ_d ≈ 7.4 ms a damper stays well inside that up to about 10 N·s/m; the test
/// `the_bound_on_the_damping_leaves_a_free_stylus_stable` holds it on that model. It is the bound
/// `haptic.render.damping_n_s_per_m` always had.
pub const MAX_DAMPING_BOUND: f64 = 10.0;

impl Default for PassivityParams {
    fn default() -> Self {
        // (choice) α ≤ 6 N·s/m: with the guidance damper's 4 the total stays at the bound; 1 mJ
        // of credit is what a 3 N press stores in the contact's stylus stiffness (~1 kN/m:
        // ½·F²/k = 4.5 mJ at the bound, a quarter of that typical).
        // β back at 0.5 per s, two seconds from none to all: measured against 0.25, 1, 2 and 5
        // per s and the plain cut (docs/TASK.md, "The contact gain").
        Self { controller: Controller::Tdpa, max_damping_n_s_per_m: 6.0, energy_cap_mj: 1.0, contact_recovery_per_s: 0.5 }
    }
}

impl PassivityParams {
    /// `guidance_damping`: the renderer's B, which adds to α on the stylus.
    pub fn validate(&self, key_prefix: &str, guidance_damping: f64) -> Result<(), ConfigError> {
        let room = MAX_DAMPING_BOUND - guidance_damping;
        if !(self.max_damping_n_s_per_m.is_finite() && self.max_damping_n_s_per_m >= 0.0 && self.max_damping_n_s_per_m <= room + 1e-12) {
            return Err(ConfigError::new(
                format!("{key_prefix}.max_damping_n_s_per_m"),
                format!(
                    "must be within 0..{room} N·s/m: with the guidance damper's {guidance_damping} N·s/m the total must stay within {MAX_DAMPING_BOUND} N·s/m, which the device renders without ringing (got {})",
                    self.max_damping_n_s_per_m
                ),
            ));
        }
        if !(self.energy_cap_mj.is_finite() && self.energy_cap_mj >= 0.0 && self.energy_cap_mj <= 100.0) {
            return Err(ConfigError::new(format!("{key_prefix}.energy_cap_mj"), format!("must be within 0..100 mJ (got {})", self.energy_cap_mj)));
        }
        if !(self.contact_recovery_per_s.is_finite() && self.contact_recovery_per_s >= 0.0 && self.contact_recovery_per_s <= 1000.0) {
            return Err(ConfigError::new(
                format!("{key_prefix}.contact_recovery_per_s"),
                format!("must be within 0..1000 per s (0: the plain cut along the motion; got {})", self.contact_recovery_per_s),
            ));
        }
        Ok(())
    }
}

/// What the observer has seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PassivityCounters {
    /// ticks whose position or force was not finite (no work counted)
    pub nonfinite: u64,
    /// ticks after a stall longer than the renderer's step bound (no work counted)
    pub stalls: u64,
    /// ticks on which the tip jumped rather than moved (no work counted)
    pub jumps: u64,
    /// ticks on which the controller wanted more damping than its bound
    pub saturated: u64,
    /// ticks on which the controller damped
    pub active: u64,
}

/// The observer's and the controller's state, for stats and recordings.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PassivityState {
    /// E: the energy the hand has put into the port, net, J (≥ 0: passive so far)
    pub energy_j: f64,
    /// the lowest E seen, J (below 0: the port gave the hand energy it never took)
    pub worst_energy_j: f64,
    /// the energy the controller took out, J
    pub dissipated_j: f64,
    /// the controller's damping on the last tick, N·s/m
    pub damping: f64,
    /// the largest damping so far, N·s/m
    pub peak_damping: f64,
    /// β: the share of the contact force the controller lets through (1: all of it)
    pub contact_gain: f64,
    /// the lowest β so far
    pub lowest_contact_gain: f64,
}

/// Faster than this the stylus tip did not move but jumped, m/s (a hand peaks near 1.5 m/s); the
/// renderer's damper judges a jump by it too.
pub const MAX_HAND_SPEED: f64 = 2.0;
/// A tick later than this after the previous one follows a stall, ms: the force held over the
/// gap is unknown. The renderer's slew budgets grow by at most this much.
pub const STALL_MS: f64 = 2.0;
/// Below this speed, m/s, the controller has nothing to damp with (α would be unbounded).
const MIN_SPEED: f64 = 1e-4;

#[derive(Debug, Clone)]
pub struct Passivity {
    params: PassivityParams,
    cap_j: f64,
    /// the port force rendered last tick, N
    held: Vector3<f64>,
    last: Option<(u64, Vector3<f64>)>,
    state: PassivityState,
    counters: PassivityCounters,
}

impl Passivity {
    pub fn new(params: PassivityParams) -> Self {
        let cap_j = params.energy_cap_mj * 1e-3;
        Self {
            params,
            cap_j,
            held: Vector3::zeros(),
            last: None,
            state: PassivityState { contact_gain: 1.0, lowest_contact_gain: 1.0, ..Default::default() },
            counters: PassivityCounters::default(),
        }
    }

    /// The observer, once per tick: the tip is at `p` (m) at `now_ns`.
    pub fn observe(&mut self, now_ns: u64, p: [f64; 3]) {
        let p = Vector3::from(p);
        if !p.iter().all(|c| c.is_finite()) {
            self.counters.nonfinite += 1;
            self.last = None;
            return;
        }
        if let Some((t, last)) = self.last {
            let dt = now_ns.saturating_sub(t) as f64 * 1e-9;
            let dx = p - last;
            if dt * 1e3 > STALL_MS {
                self.counters.stalls += 1;
            } else if dt <= 0.0 {
                // the same instant again: nothing moved in it
            } else if dx.norm() > MAX_HAND_SPEED * dt {
                self.counters.jumps += 1;
            } else {
                let e = (self.state.energy_j - self.held.dot(&dx)).min(self.cap_j);
                self.state.energy_j = e;
                self.state.worst_energy_j = self.state.worst_energy_j.min(e);
            }
        }
        self.last = Some((now_ns, p));
    }

    /// The controller: the force (N) to add to the port force `f_port` the renderer is about to
    /// render for `dt_s` while the stylus moves at `v` (m/s); `f_contact` is the contact share
    /// of `f_port`. First a damping −α·v, α ≤ `max_damping_n_s_per_m`; what that bound leaves
    /// of the deficit comes off the contact force through the gain β (module docs), or with
    /// `contact_recovery_per_s` = 0 off its push along the motion for this tick alone. Neither
    /// takes more than the push, so the cut cannot reverse the contact force into an active one.
    pub fn control(&mut self, f_port: Vector3<f64>, f_contact: Vector3<f64>, v: Vector3<f64>, dt_s: f64) -> Vector3<f64> {
        let mut out = Vector3::zeros();
        if self.params.controller == Controller::Tdpa {
            let v2 = v.norm_squared();
            if !(f_port.iter().chain(f_contact.iter()).chain(v.iter()).all(|c| c.is_finite()) && dt_s.is_finite() && dt_s > 0.0) {
                self.counters.nonfinite += 1;
            } else {
                let recover = self.params.contact_recovery_per_s;
                // the gain may come back this far this tick, and the prediction counts it
                let beta = if recover > 0.0 { (self.state.contact_gain + recover * dt_s).min(1.0) } else { 1.0 };
                let raw = f_contact;
                let f_port = f_port - raw * (1.0 - beta);
                let f_contact = raw * beta;
                let predicted = self.state.energy_j - f_port.dot(&v) * dt_s;
                let mut next_beta = beta;
                if predicted < 0.0 && v2 >= MIN_SPEED * MIN_SPEED {
                    self.counters.active += 1;
                    let want = -predicted / (v2 * dt_s);
                    let alpha = want.min(self.params.max_damping_n_s_per_m);
                    out = -v * alpha;
                    if want > alpha {
                        self.counters.saturated += 1;
                        let push = f_contact.dot(&v);
                        if recover > 0.0 {
                            // the rest of the deficit off the contact force itself, along its
                            // own direction, by the share of its push that gives it
                            if push > 0.0 {
                                next_beta = beta * (1.0 - ((want - alpha) * v2 / push).min(1.0));
                            }
                        } else {
                            // the rest of the deficit, as a force along the motion, out of the push
                            let speed = v2.sqrt();
                            let u = v / speed;
                            let rest = (want - alpha) * speed;
                            out -= u * rest.min(f_contact.dot(&u).max(0.0));
                        }
                    }
                }
                if recover > 0.0 {
                    out -= raw * (1.0 - next_beta);
                }
                self.state.contact_gain = next_beta;
                self.state.lowest_contact_gain = self.state.lowest_contact_gain.min(next_beta);
            }
        }
        // the damping part (the cut of the contact push is counted apart, as `saturated`)
        let v2 = v.norm_squared();
        let alpha = if v2.is_finite() && v2 >= MIN_SPEED * MIN_SPEED { (-out.dot(&v) / v2).clamp(0.0, self.params.max_damping_n_s_per_m) } else { 0.0 };
        self.state.damping = alpha;
        self.state.peak_damping = self.state.peak_damping.max(alpha);
        out
    }

    /// What was really rendered as the port force this tick (N), and the controller's share of
    /// it: the observer charges the next tick's motion against the first, and counts the second
    /// as dissipated.
    pub fn rendered(&mut self, f_port: Vector3<f64>, dissipated_j: f64) {
        if f_port.iter().all(|c| c.is_finite()) {
            self.held = f_port;
        } else {
            self.counters.nonfinite += 1;
            self.held = Vector3::zeros();
        }
        if dissipated_j.is_finite() && dissipated_j > 0.0 {
            self.state.dissipated_j += dissipated_j;
        }
    }

    pub fn state(&self) -> PassivityState {
        self.state
    }

    pub fn counters(&self) -> PassivityCounters {
        self.counters
    }

    pub fn params(&self) -> &PassivityParams {
        &self.params
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn the_observer_charges_the_held_force_against_the_motion() {
        let mut p = Passivity::new(PassivityParams { energy_cap_mj: 100.0, ..Default::default() });
        p.observe(0, [0.0; 3]);
        // 2 N held along +x while the tip moves 1 mm along +x: the port did 2 mJ on the hand
        p.rendered(Vector3::new(2.0, 0.0, 0.0), 0.0);
        p.observe(MS, [0.001, 0.0, 0.0]);
        assert!((p.state().energy_j + 2e-3).abs() < 1e-12, "{:?}", p.state());
        // pushed back 1 mm against it: the hand gave the 2 mJ back
        p.observe(2 * MS, [0.0, 0.0, 0.0]);
        assert!(p.state().energy_j.abs() < 1e-12);
        assert!((p.state().worst_energy_j + 2e-3).abs() < 1e-12);
        // the credit is capped
        for k in 3..200 {
            p.observe(k * MS, [-0.001 * (k - 2) as f64, 0.0, 0.0]);
        }
        assert!((p.state().energy_j - 0.1).abs() < 1e-12, "{:?}", p.state());
    }

    #[test]
    fn the_controller_takes_out_exactly_the_predicted_deficit_within_its_bound() {
        // (the plain cut: along the motion, for this tick alone)
        let mut p = Passivity::new(PassivityParams { contact_recovery_per_s: 0.0, ..Default::default() });
        let (x, v) = (Vector3::new(1.0, 0.0, 0.0), Vector3::new(0.1, 0.0, 0.0));
        // no credit; a 0.5 N port force along a 0.1 m/s motion would give 50 µJ in 1 ms: α = 5
        let c = p.control(x * 0.5, x * 0.5, v, 1e-3);
        assert!((c.x + 0.5).abs() < 1e-9 && (p.state().damping - 5.0).abs() < 1e-9, "{c:?}");
        // 1 N wants α = 10: the bound (6) as damping, the rest (0.4 N) off the contact push
        let c = p.control(x, x, v, 1e-3);
        assert!((c.x + 1.0).abs() < 1e-9, "{c:?}");
        assert_eq!(p.counters().saturated, 1);
        // ... but never more than the contact's own push: with 0.7 N of it in a 3 N port force,
        // 0.6 N of damping and 0.7 N cut
        let c = p.control(x * 3.0, x * 0.7, v, 1e-3);
        assert!((c.x + 1.3).abs() < 1e-9, "{c:?}");
        // a force against the motion takes energy in: nothing to do
        assert_eq!(p.control(-x, -x, v, 1e-3), Vector3::zeros());
        // with credit: nothing until it is spent
        p.state.energy_j = 1e-3;
        assert_eq!(p.control(x, x, v, 1e-3), Vector3::zeros());
        // off: never damps, and the observer still runs
        let mut off = Passivity::new(PassivityParams { controller: Controller::Off, ..Default::default() });
        assert_eq!(off.control(x * 3.0, x * 3.0, v, 1e-3), Vector3::zeros());
    }

    #[test]
    fn the_contact_gain_falls_at_once_along_the_contact_and_comes_back_slowly() {
        let mut p = Passivity::new(PassivityParams::default());
        // a 3 N contact pushing up while the hand yields up and sideways at 14 mm/s, no credit
        let (f, v, dt) = (Vector3::new(0.0, 0.0, 3.0), Vector3::new(0.01, 0.0, 0.01), 1e-3);
        let c = p.control(f, f, v, dt);
        // α = 6 takes 1.2 µJ of the 30 µJ the tick would give; the gain takes the rest: β = 0.04
        let beta = 1.0 - (150.0 - 6.0) * 2e-4 / 0.03;
        let cut = c + v * 6.0;
        assert!(cut.x.abs() < 1e-12 && cut.y.abs() < 1e-12, "the cut is along the contact force, not the motion: {cut:?}");
        assert!((cut.z + 3.0 * (1.0 - beta)).abs() < 1e-9, "{c:?}");
        assert!((p.state().contact_gain - beta).abs() < 1e-12);
        assert!(-(f + c).dot(&v) * dt >= -1e-15, "the tick ahead gives the hand nothing");
        // the plain cut, for the difference: along the motion, so it pushes the hand sideways
        let mut plain = Passivity::new(PassivityParams { contact_recovery_per_s: 0.0, ..Default::default() });
        let c0 = plain.control(f, f, v, dt) + v * 6.0;
        assert!(c0.x < -1.0, "{c0:?}");
        // still: no deficit, and the gain comes back at 0.5 per s, not at once
        for _ in 0..100 {
            let c = p.control(f, f, Vector3::zeros(), dt);
            assert!(c.z < -2.0, "{c:?}");
        }
        assert!((p.state().contact_gain - (beta + 0.05)).abs() < 1e-9, "{:?}", p.state());
        for _ in 0..2000 {
            p.control(f, f, Vector3::zeros(), dt);
        }
        assert_eq!(p.state().contact_gain, 1.0);
        assert!((p.state().lowest_contact_gain - beta).abs() < 1e-12, "the stats keep the dip: {:?}", p.state());
        assert_eq!(p.control(f, f, Vector3::zeros(), dt), Vector3::zeros());
        // the plain controller lets the contact back on the next tick
        assert_eq!(plain.control(f, f, Vector3::zeros(), dt), Vector3::zeros());
        assert_eq!(plain.state().contact_gain, 1.0);
    }

    #[test]
    fn bad_input_adds_no_work_and_no_damping() {
        let mut p = Passivity::new(PassivityParams::default());
        p.observe(0, [0.0; 3]);
        p.rendered(Vector3::new(3.0, 0.0, 0.0), 0.0);
        p.observe(MS, [f64::NAN, 0.0, 0.0]);
        p.observe(2 * MS, [0.0; 3]);
        // a 500 ms stall and a 5 cm jump in one tick: no work
        p.observe(502 * MS, [0.0005, 0.0, 0.0]);
        p.observe(503 * MS, [0.0505, 0.0, 0.0]);
        assert_eq!(p.state().energy_j, 0.0);
        let c = p.counters();
        assert_eq!((c.nonfinite, c.stalls, c.jumps), (1, 1, 1));
        for (f, v, dt) in [
            (Vector3::new(f64::NAN, 0.0, 0.0), Vector3::new(0.1, 0.0, 0.0), 1e-3),
            (Vector3::new(1.0, 0.0, 0.0), Vector3::new(f64::INFINITY, 0.0, 0.0), 1e-3),
            (Vector3::new(1.0, 0.0, 0.0), Vector3::new(0.1, 0.0, 0.0), 0.0),
        ] {
            assert_eq!(p.control(f, f, v, dt), Vector3::zeros());
            assert!(p.state().damping.is_finite());
        }
        // a deficit at a standstill: nothing to damp with, and no infinite α
        assert_eq!(p.control(Vector3::new(1.0, 0.0, 0.0), Vector3::new(1.0, 0.0, 0.0), Vector3::new(1e-9, 0.0, 0.0), 1e-3), Vector3::zeros());
        p.rendered(Vector3::new(f64::NAN, 0.0, 0.0), f64::NAN);
        assert!(p.state().dissipated_j == 0.0 && p.state().energy_j.is_finite());
    }

    #[test]
    fn validate_names_the_key_and_keeps_the_total_damping_within_the_bound() {
        let ok = PassivityParams::default();
        assert_eq!(ok.validate("haptic.passivity", 4.0), Ok(()));
        let e = PassivityParams { max_damping_n_s_per_m: 7.0, ..ok.clone() }.validate("haptic.passivity", 4.0).unwrap_err();
        assert_eq!(e.key, "haptic.passivity.max_damping_n_s_per_m");
        assert!(PassivityParams { max_damping_n_s_per_m: 10.0, ..ok.clone() }.validate("haptic.passivity", 0.0).is_ok());
        let e = PassivityParams { energy_cap_mj: f64::NAN, ..ok.clone() }.validate("haptic.passivity", 4.0).unwrap_err();
        assert_eq!(e.key, "haptic.passivity.energy_cap_mj");
        let e = PassivityParams { contact_recovery_per_s: -1.0, ..ok.clone() }.validate("haptic.passivity", 4.0).unwrap_err();
        assert_eq!(e.key, "haptic.passivity.contact_recovery_per_s");
        let p: PassivityParams = toml::from_str("controller = \"off\"").unwrap();
        assert_eq!(p.controller, Controller::Off);
        assert!(toml::from_str::<PassivityParams>("controller = \"mmt\"").is_err());
        assert!(toml::from_str::<PassivityParams>("max_damping = 1.0").is_err());
    }
}
