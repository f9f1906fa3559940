//! Presence and engagement: whether a hand holds the stylus, and whether the robot may follow
//! it ([`Engagement`]). The same on every device backend; one call per tick, pure, no
//! allocation. teleopd holds the robot in every state but `Engaged`.
//!
//! * *Docked*: the stylus rests in its inkwell (`HD_CURRENT_INKWELL_SWITCH`, debounced; a
//!   device without the switch never docks).
//! * *Released*: no hand. Either a configured deadman button is not held, or the presence
//!   detector saw the stylus move as a free one does.
//! * *AwaitNeutral*: a hand holds the stylus, but it has not been at neutral (|P_m,xy| within
//!   `neutral_radius_m`) since it was taken up, docked, released or clutched. The robot starts
//!   only from neutral, so neither the base nor the arm jumps.
//! * *Engaged*: the robot follows.
//! * *Clutched*: a configured clutch button is held: the stylus moves, the robot holds
//!   (indexing). Letting go of it leads through neutral like any other re-engagement, and teleopd
//!   re-anchors the arm mapping then, so the arm takes up from where it stopped.
//!
//! The presence detector (choice). A stylus nobody holds is the device alone: its tip obeys
//! m·a = F + W, the rendered force F plus the arm's unbalanced weight W (straight down), for a
//! tip mass m ([`PresenceParams::free_tip_mass_kg`], [`PresenceParams::free_tip_weight_n`]). A
//! held stylus is the device plus a hand: the hand carries the weight and its mass and grip soak
//! up the force, so the tip accelerates far less than (F + W)/m, and hardly ever along it. The
//! detector measures the tip's acceleration (a second difference of P_m over
//! `accel_span_ms`, about the window's middle) and calls the hand gone when, for `confirm_ms`
//! running, it is within `release_tolerance` of the free prediction (averaged over the same
//! window). Its delay is about 2 spans plus the confirmation: 12 ms at the defaults. It has no
//! verdict where the test has no power: a predicted acceleration below `min_free_accel` (a
//! balanced arm under no force), or a tip at a joint limit (it cannot fall, whoever holds it).
//! It is latched: a released stylus counts as taken up again only once it has come to rest and
//! then been moved `regrab_mm` from where it lay, which nothing but a hand does.
//!
//! What it cannot see: a stylus let go where it cannot move (resting on its limits or on the
//! desk) under a force too small to move it stays "held" until a hand moves it; then it must
//! pass through neutral before anything moves. For a certain stop, configure a deadman button or
//! use the inkwell. The Omni's free tip mass and unbalanced weight are estimates (no data sheet
//! gives them; see SPEC): measure them on the device by letting it drop, and set them here.

use crate::kinematics::{self, OmniParams};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use shm_types::{buttons, ConfigError, Engagement};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::Arc;

/// The engagement as the device's user sees it (the view's and the demo's status): shared,
/// lock-free, so the simulated operator in the same process can look at it from the loop.
#[derive(Debug, Clone, Default)]
pub struct Indicator(Arc<AtomicU32>);

impl Indicator {
    pub fn set(&self, e: Engagement) {
        self.0.store(e as u32, Ordering::Relaxed);
    }

    pub fn get(&self) -> Engagement {
        Engagement::from_u32(self.0.load(Ordering::Relaxed)).unwrap_or(Engagement::Released)
    }
}

/// Which input a role takes: a stylus button (which then no longer acts as a mode or gripper
/// button), or the foot pedal (`pedal_device`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ButtonRole {
    None,
    First,
    Second,
    Pedal,
}

impl ButtonRole {
    pub fn bit(self) -> u32 {
        match self {
            ButtonRole::None | ButtonRole::Pedal => 0,
            ButtonRole::First => buttons::FIRST,
            ButtonRole::Second => buttons::SECOND,
        }
    }
}

/// The foot pedal as its reader last saw it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pedal {
    /// none configured
    None,
    Up,
    Down,
    /// configured, but missing or gone: the robot stops
    Lost,
}

/// The pedal's state between its reader thread and the loop: lock-free.
#[derive(Debug, Clone, Default)]
pub struct PedalLink(Arc<AtomicU32>);

impl PedalLink {
    pub fn set(&self, p: Pedal) {
        self.0.store(p.code(), Ordering::Relaxed);
    }

    /// (A link nobody has set yet reads `Lost`: a pedal counts only once its reader has it.)
    pub fn get(&self) -> Pedal {
        match self.0.load(Ordering::Relaxed) {
            1 => Pedal::Up,
            2 => Pedal::Down,
            _ => Pedal::Lost,
        }
    }
}

impl Pedal {
    const fn code(self) -> u32 {
        match self {
            Pedal::None => 4,
            Pedal::Up => 1,
            Pedal::Down => 2,
            Pedal::Lost => 0,
        }
    }
}

/// Linux's `struct input_event` on a 64-bit machine: 24 bytes (a timeval, type, code, value).
pub const INPUT_EVENT_BYTES: usize = 24;
/// `EV_KEY`: a key or button changed (value 1 down, 0 up, 2 held and repeating).
pub const EV_KEY: u16 = 1;

/// A key event in `buf` (type, code, value), if it is one; `key` 0 takes any key.
pub fn pedal_event(buf: &[u8; INPUT_EVENT_BYTES], key: u16) -> Option<bool> {
    let ty = u16::from_ne_bytes([buf[16], buf[17]]);
    let code = u16::from_ne_bytes([buf[18], buf[19]]);
    let value = i32::from_ne_bytes([buf[20], buf[21], buf[22], buf[23]]);
    (ty == EV_KEY && (key == 0 || code == key)).then_some(value != 0)
}

/// `[haptic.engage.presence]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PresenceParams {
    /// run the detector (off: a hand is assumed whenever the stylus is out of its inkwell)
    pub enabled: bool,
    /// m: the free stylus's apparent mass at the tip, kg
    pub free_tip_mass_kg: f64,
    /// |W|: the free arm's unbalanced weight at the tip (pulls it down), N
    pub free_tip_weight_n: f64,
    /// the free arm's friction seen at the tip, N·s/m
    pub free_tip_damping_n_s_per_m: f64,
    /// the span of the second difference that measures the acceleration, ms
    pub accel_span_ms: f64,
    /// the measured acceleration must be within this fraction of |(F + W)/m| of it
    pub release_tolerance: f64,
    /// and within this much of it, m/s²: a held stylus's weight is carried by the hand, so a
    /// free one differs from it by W/m straight down whatever the force does
    pub release_tolerance_abs: f64,
    /// below this |(F + W)/m|, m/s², the test has no power: no verdict
    pub min_free_accel: f64,
    /// the free motion must hold this long, ms
    pub confirm_ms: f64,
    /// a released stylus, at rest, counts as taken up once moved this far, mm
    pub regrab_mm: f64,
}

impl Default for PresenceParams {
    fn default() -> Self {
        // (choice) m = 0.1 kg is the passivity bound's tip-mass estimate; W = 0.45 N (46 g at
        // the tip) is an estimate of what the Omni's counterweight leaves unbalanced. A 3 ms
        // span keeps the estimate's delay short; 50 % tolerance and 6 ms of confirmation keep a
        // held stylus's strokes from passing (measured on the operator population, SPEC).
        Self {
            enabled: true,
            free_tip_mass_kg: OMNI_FREE_TIP_MASS_KG,
            free_tip_weight_n: OMNI_FREE_TIP_WEIGHT_N,
            free_tip_damping_n_s_per_m: OMNI_FREE_TIP_DAMPING,
            accel_span_ms: 3.0,
            release_tolerance: 0.5,
            release_tolerance_abs: 1.5,
            min_free_accel: 1.5,
            confirm_ms: 6.0,
            regrab_mm: 3.0,
        }
    }
}

/// The arm alone, as the detector models it and the mock device moves it (choice: a point mass
/// at the tip on the Omni's kinematics, plus each joint's rotor inertia and viscous friction):
/// M(q)·q̈ = Jᵀ·(F + W) − b_j·q̇, with M = m·JᵀJ + I_r.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FreeArm {
    /// m, kg
    pub tip_mass_kg: f64,
    /// |W|, N (down)
    pub tip_weight_n: f64,
    /// b_j, N·m·s/rad
    pub joint_friction: f64,
    /// I_r, kg·m²
    pub rotor_inertia: f64,
}

/// The lever that turns a tip damping into a joint friction (b_j = b·l²): about the Omni's
/// link length from the workspace centre, m.
const FRICTION_LEVER_M: f64 = 0.14;
/// Each joint's reflected rotor inertia, kg·m² (an estimate: small beside m·l² ≈ 1.8e-3).
pub const OMNI_ROTOR_INERTIA: f64 = 5e-5;

impl FreeArm {
    /// The Omni's, from our estimates.
    pub const OMNI: FreeArm = FreeArm {
        tip_mass_kg: OMNI_FREE_TIP_MASS_KG,
        tip_weight_n: OMNI_FREE_TIP_WEIGHT_N,
        joint_friction: OMNI_FREE_TIP_DAMPING * FRICTION_LEVER_M * FRICTION_LEVER_M,
        rotor_inertia: OMNI_ROTOR_INERTIA,
    };

    fn of(p: &PresenceParams) -> Self {
        FreeArm {
            tip_mass_kg: p.free_tip_mass_kg,
            tip_weight_n: p.free_tip_weight_n,
            joint_friction: p.free_tip_damping_n_s_per_m * FRICTION_LEVER_M * FRICTION_LEVER_M,
            rotor_inertia: OMNI_ROTOR_INERTIA,
        }
    }

    /// M(q) and the torque Jᵀ·(F + W) − b_j·q̇, for the Jacobian `jac` at q.
    pub fn dynamics(&self, jac: &Matrix3<f64>, qd: &Vector3<f64>, f: &Vector3<f64>) -> (Matrix3<f64>, Vector3<f64>) {
        let m = jac.transpose() * jac * self.tip_mass_kg + Matrix3::identity() * self.rotor_inertia;
        let w = Vector3::new(0.0, 0.0, -self.tip_weight_n);
        (m, jac.transpose() * (f + w) - qd * self.joint_friction)
    }
}

/// The Omni's free stylus, apparent mass at the tip, kg (an estimate; the mock device falls
/// with it).
pub const OMNI_FREE_TIP_MASS_KG: f64 = 0.1;
/// The Omni's unbalanced weight at the tip, N (an estimate; the mock device falls with it).
pub const OMNI_FREE_TIP_WEIGHT_N: f64 = 0.45;
/// The Omni's joint friction seen at the tip, N·s/m (an estimate; the mock's joints have it
/// about the workspace centre).
pub const OMNI_FREE_TIP_DAMPING: f64 = 0.5;

/// `[haptic.engage]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EngageParams {
    /// |P_m,xy| at or below this counts as neutral, m
    pub neutral_radius_m: f64,
    /// a button that must be held for the robot to move (none: no deadman)
    pub deadman: ButtonRole,
    /// a button that, held, lets the stylus move without the robot (none: no clutch)
    pub clutch: ButtonRole,
    /// the inkwell switch (and the pedal) must hold a new value this long to count, ms
    pub switch_debounce_ms: f64,
    /// the foot pedal: a Linux input device (`/dev/input/by-id/...-event-kbd`), for a role of
    /// "pedal" (empty: none)
    pub pedal_device: String,
    /// the pedal's key code (`KEY_*` of linux/input-event-codes.h; 0: any key)
    pub pedal_key: u16,
    pub presence: PresenceParams,
}

impl Default for EngageParams {
    fn default() -> Self {
        // (choice) 4 mm: within it the base's command is at most k_b·4 mm (6 mm/s at the
        // default k_v = 1.5 /s), a creep, not a start.
        Self {
            neutral_radius_m: shm_types::devices::omni::NEUTRAL_RADIUS_M,
            deadman: ButtonRole::None,
            clutch: ButtonRole::None,
            switch_debounce_ms: 20.0,
            pedal_device: String::new(),
            pedal_key: 0,
            presence: PresenceParams::default(),
        }
    }
}

impl EngageParams {
    pub fn validate(&self, key_prefix: &str) -> Result<(), ConfigError> {
        let p = &self.presence;
        for (name, v, lo, hi, unit) in [
            ("neutral_radius_m", self.neutral_radius_m, 0.0005, 0.03, "m"),
            ("switch_debounce_ms", self.switch_debounce_ms, 0.0, 500.0, "ms"),
            ("presence.free_tip_mass_kg", p.free_tip_mass_kg, 0.005, 5.0, "kg"),
            ("presence.free_tip_weight_n", p.free_tip_weight_n, 0.0, 5.0, "N"),
            ("presence.free_tip_damping_n_s_per_m", p.free_tip_damping_n_s_per_m, 0.0, 10.0, "N·s/m"),
            ("presence.accel_span_ms", p.accel_span_ms, 1.0, MAX_SPAN as f64 / 2.0, "ms"),
            ("presence.release_tolerance", p.release_tolerance, 0.05, 0.95, ""),
            ("presence.release_tolerance_abs", p.release_tolerance_abs, 0.1, 50.0, "m/s²"),
            ("presence.min_free_accel", p.min_free_accel, 0.1, 100.0, "m/s²"),
            ("presence.confirm_ms", p.confirm_ms, 1.0, 200.0, "ms"),
            ("presence.regrab_mm", p.regrab_mm, 0.5, 50.0, "mm"),
        ] {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err(ConfigError::new(format!("{key_prefix}.{name}"), format!("must be within {lo}..{hi} {unit} (got {v})")));
            }
        }
        if self.deadman != ButtonRole::None && self.deadman == self.clutch {
            return Err(ConfigError::new(format!("{key_prefix}.clutch"), "cannot be the same button as the deadman"));
        }
        if self.uses_pedal() && self.pedal_device.trim().is_empty() {
            return Err(ConfigError::new(format!("{key_prefix}.pedal_device"), "a role is \"pedal\": name the pedal's input device (/dev/input/...)"));
        }
        Ok(())
    }

    /// A role takes the foot pedal.
    pub fn uses_pedal(&self) -> bool {
        self.deadman == ButtonRole::Pedal || self.clutch == ButtonRole::Pedal
    }

    /// The buttons the engagement takes from the mapping.
    pub fn taken_buttons(&self) -> u32 {
        self.deadman.bit() | self.clutch.bit()
    }
}

/// Ticks the acceleration span may reach (the history is preallocated for it).
const MAX_SPAN: usize = 32;
const HISTORY: usize = 2 * MAX_SPAN + 1;
/// Slower than this the stylus is at rest, m/s.
const REST_SPEED: f64 = 0.01;
/// A released stylus must lie still this long before a move counts as a hand's, ms.
const REST_MS: f64 = 100.0;
/// How far a released stylus may rise without a hand (the motion still under way when the hand
/// let go: 0.1 m/s upward coasts 0.5 mm), m.
const REGRAB_SLACK_M: f64 = 1e-3;
/// How long a suspected release is checked with the force off, ms (choice): longer than a
/// hand's stroke keeps a near-constant acceleration (a minimum-jerk stroke of 10 cm, the most
/// the Omni's workspace allows, stays within 1.5 m/s² of a 4.5 m/s² peak for under 100 ms),
/// which matters where there is no force to take off (the cases without force feedback).
const CHECK_MS: f64 = 120.0;
/// Consecutive ticks unlike a free stylus that refute a suspected release.
const CHECK_MISSES: u32 = 4;

/// What the presence detector thinks of the hand.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HandSeen {
    Present,
    /// the stylus moved as a free one does: the force is off and the robot holds while the
    /// detector checks (`ticks` so far, `misses` in a row unlike a free stylus)
    Checking {
        ticks: u32,
        misses: u32,
    },
    Absent,
}

/// What the engagement has counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct EngageCounters {
    /// times the stylus moved as if let go (the force went off to check)
    pub suspected: u64,
    /// suspicions the check refuted (the hand was there: false alarms caught)
    pub refuted: u64,
    /// times the presence detector found the hand gone
    pub presence_lost: u64,
    /// times a released stylus was taken up again
    pub regrabs: u64,
    /// times the robot was engaged (from neutral)
    pub engagements: u64,
    /// inkwell switch changes that did not last the debounce time
    pub switch_flaps: u64,
    /// pedal changes that did not last the debounce time
    pub pedal_flaps: u64,
    /// times the configured pedal went missing
    pub pedal_lost: u64,
    /// ticks whose position was not finite (the detector skips them)
    pub nonfinite: u64,
}

/// The presence detector ([module docs](self)).
#[derive(Debug, Clone)]
pub struct Presence {
    p: PresenceParams,
    span: usize,
    confirm: u32,
    /// the last positions (m) and the forces rendered over the tick after each (N), a ring
    pos: [[f64; 3]; HISTORY],
    joints: [[f64; 3]; HISTORY],
    force: [[f64; 3]; HISTORY],
    /// when each position was read, s (the sum of the ticks' `dt_s`)
    time: [f64; HISTORY],
    clock_s: f64,
    omni: OmniParams,
    arm: FreeArm,
    head: usize,
    len: usize,
    /// consecutive ticks that moved as a free stylus does
    free_ticks: u32,
    /// released: the lowest height z seen since, m
    lowest_z: Option<f64>,
    check_ticks: u32,
    hand: HandSeen,
    /// released: where the stylus lies (once it has lain still long enough), and for how long
    /// it has been still, ticks
    rest: Option<[f64; 3]>,
    still_ticks: u32,
    tick_ms: f64,
}

impl Presence {
    pub fn new(p: &PresenceParams, tick_ms: f64, omni: &OmniParams) -> Self {
        let span = ((p.accel_span_ms / tick_ms).round() as usize).clamp(1, MAX_SPAN);
        let confirm = ((p.confirm_ms / tick_ms).round() as u32).max(1);
        Self {
            p: p.clone(),
            span,
            confirm,
            pos: [[0.0; 3]; HISTORY],
            joints: [[0.0; 3]; HISTORY],
            force: [[0.0; 3]; HISTORY],
            time: [0.0; HISTORY],
            clock_s: 0.0,
            omni: omni.clone(),
            arm: FreeArm::of(p),
            head: 0,
            len: 0,
            free_ticks: 0,
            lowest_z: None,
            hand: HandSeen::Present,
            check_ticks: ((CHECK_MS / tick_ms).round() as u32).max(1),
            rest: None,
            still_ticks: 0,
            tick_ms,
        }
    }

    /// What the detector thinks of the hand, as of the last tick.
    pub fn hand(&self) -> HandSeen {
        self.hand
    }

    fn back(&self, k: usize) -> usize {
        (self.head + HISTORY - 1 - k) % HISTORY
    }

    /// Forgets the history (after a bad sample or a stall): no verdict until it refills.
    pub fn forget(&mut self) {
        self.len = 0;
        self.free_ticks = 0;
    }

    /// One tick, `dt_s` after the last: the tip P_m (m), the force rendered over the last tick
    /// (N), whether the tip is at a joint limit. Returns true on the tick the hand is found gone
    /// or back.
    pub fn tick(&mut self, p_m: [f64; 3], joints: [f64; 3], last_force: [f64; 3], at_limit: bool, dt_s: f64, counters: &mut EngageCounters) -> bool {
        if !p_m.iter().chain(&joints).chain(&last_force).all(|v| v.is_finite()) {
            counters.nonfinite += 1;
            self.forget();
            return false;
        }
        if !(dt_s.is_finite() && dt_s > 0.0) {
            // no time between two readings: nothing to difference over
            self.forget();
            return false;
        }
        // the force rendered over the tick that ended here belongs to the previous position
        if self.len > 0 {
            let prev = self.back(0);
            self.force[prev] = last_force;
        }
        self.clock_s += dt_s;
        self.pos[self.head] = p_m;
        self.joints[self.head] = joints;
        self.time[self.head] = self.clock_s;
        self.head = (self.head + 1) % HISTORY;
        self.len = (self.len + 1).min(HISTORY);
        if !self.p.enabled {
            return false;
        }
        let h = self.span;
        if self.len < 2 * h + 1 {
            return false;
        }
        // differences over the times the positions were read (the ticks need not be even)
        let (t0, t1, t2) = (self.time[self.back(2 * h)], self.time[self.back(h)], self.time[self.back(0)]);
        let (x1, x2) = (self.pos[self.back(h)], self.pos[self.back(0)]);
        let speed = norm(std::array::from_fn(|i| (x2[i] - x1[i]) / (t2 - t1)));
        // the arm alone over the window, in joint space (no J̇·q̇ to model): the mean force (its
        // ticks 1..2h, each force acting after its position), the weight, the joints' friction
        let (q0, q1, q2) = (self.joints[self.back(2 * h)], self.joints[self.back(h)], self.joints[self.back(0)]);
        let qdd = Vector3::from_fn(|i, _| 2.0 * ((q2[i] - q1[i]) / (t2 - t1) - (q1[i] - q0[i]) / (t1 - t0)) / (t2 - t0));
        let qd = Vector3::from_fn(|i, _| (q2[i] - q0[i]) / (t2 - t0));
        let mut f = Vector3::zeros();
        for k in 1..=2 * h {
            f += Vector3::from(self.force[self.back(k)]) / (2 * h) as f64;
        }
        let jac = kinematics::jacobian(&self.omni, &[q1[0], q1[1], q1[2], 0.0, 0.0, 0.0]);
        let (mass, tau) = self.arm.dynamics(&jac, &qd, &f);
        let Some(free_qdd) = mass.try_inverse().map(|mi| mi * tau) else { return false };
        // compared at the tip, in m/s²
        let free_n = (jac * free_qdd).norm();
        let off = (jac * (qdd - free_qdd)).norm();
        let tol = self.p.release_tolerance_abs.min(self.p.release_tolerance * free_n);
        let powered = !at_limit && free_n >= self.p.min_free_accel;
        match self.hand {
            HandSeen::Present => {
                self.free_ticks = if powered && off <= tol { self.free_ticks + 1 } else { 0 };
                if self.free_ticks >= self.confirm {
                    self.hand = HandSeen::Checking { ticks: 0, misses: 0 };
                    counters.suspected += 1;
                    return true;
                }
                return false;
            }
            HandSeen::Checking { ticks, misses } => {
                // the force is off now: a free stylus falls on, a held one does not; the first
                // 2h + 2 ticks still see the force going
                let settled = ticks > 2 * h as u32 + 2;
                let misses = if settled && powered && off > tol { misses + 1 } else { 0 };
                if misses >= CHECK_MISSES {
                    self.hand = HandSeen::Present;
                    self.free_ticks = 0;
                    counters.refuted += 1;
                    return true;
                }
                if ticks + 1 >= self.check_ticks {
                    self.hand = HandSeen::Absent;
                    (self.rest, self.still_ticks, self.lowest_z) = (None, 0, None);
                    counters.presence_lost += 1;
                    return true;
                }
                self.hand = HandSeen::Checking { ticks: ticks + 1, misses };
                return false;
            }
            HandSeen::Absent => {}
        }
        // released, the force off: the stylus can only sink (its weight, friction, its limits),
        // so rising regrab_mm above the lowest it has been is a hand's work; or a hand moves it
        // from where it came to rest. Heights, not the energy ½·m·v² + W·z: a velocity from
        // positions over the nominal tick misreads a late tick as a burst of kinetic energy.
        let lowest = self.lowest_z.get_or_insert(p_m[2]);
        *lowest = lowest.min(p_m[2]);
        let lifted = p_m[2] - *lowest > self.p.regrab_mm * 1e-3 + REGRAB_SLACK_M;
        if speed < REST_SPEED {
            // at rest (a slow creep moves the rest point with it)
            self.still_ticks = self.still_ticks.saturating_add(1);
            if self.still_ticks as f64 * self.tick_ms >= REST_MS {
                self.rest = Some(p_m);
            }
        } else {
            self.still_ticks = 0;
        }
        let moved = self.rest.is_some_and(|r| norm(std::array::from_fn(|i| p_m[i] - r[i])) * 1e3 >= self.p.regrab_mm);
        if moved || lifted {
            self.hand = HandSeen::Present;
            self.free_ticks = 0;
            counters.regrabs += 1;
            return true;
        }
        false
    }
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// A two-state input (the inkwell switch) that takes a new value only after it held for the
/// debounce time; a change that reverts sooner is a flap, counted.
#[derive(Debug, Clone, Copy)]
struct Switch {
    state: bool,
    pending_ticks: u32,
    need: u32,
}

impl Switch {
    fn update(&mut self, raw: bool, flaps: &mut u64) -> bool {
        if raw == self.state {
            if self.pending_ticks > 0 {
                *flaps += 1;
            }
            self.pending_ticks = 0;
        } else {
            self.pending_ticks += 1;
            if self.pending_ticks >= self.need {
                self.state = raw;
                self.pending_ticks = 0;
            }
        }
        self.state
    }
}

/// What one tick of the engagement reads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EngageInput {
    /// the inkwell switch (true: the stylus rests in it), None on a device without one
    pub docked: Option<bool>,
    /// the debounced buttons
    pub buttons: u32,
    /// P_m, m
    pub p_m: [f64; 3],
    /// θ1..θ3 (paper convention), rad
    pub joints: [f64; 3],
    /// the force rendered over the last tick, N
    pub last_force: [f64; 3],
    /// the tip is at a joint limit
    pub at_limit: bool,
    /// the foot pedal
    pub pedal: Pedal,
    /// the time since the last tick's reading, s: a servo tick comes late now and then, and a
    /// velocity or acceleration over the nominal period misreads the late step as motion
    pub dt_s: f64,
}

/// The engagement state machine ([module docs](self)).
#[derive(Debug, Clone)]
pub struct Engage {
    params: EngageParams,
    presence: Presence,
    inkwell: Switch,
    pedal: Switch,
    pedal_was_lost: bool,
    state: Engagement,
    /// the state a suspected release interrupted
    before_check: Engagement,
    pub counters: EngageCounters,
}

impl Engage {
    /// `params` validated; `tick_ms` the device's period; `omni` the device's kinematics.
    pub fn new(params: &EngageParams, tick_ms: f64, omni: &OmniParams) -> Self {
        let need = ((params.switch_debounce_ms / tick_ms).round() as u32).max(1);
        Self {
            params: params.clone(),
            presence: Presence::new(&params.presence, tick_ms, omni),
            inkwell: Switch { state: false, pending_ticks: 0, need },
            pedal: Switch { state: false, pending_ticks: 0, need },
            pedal_was_lost: false,
            // the robot waits for neutral from the start, wherever the stylus rests
            state: Engagement::AwaitNeutral,
            before_check: Engagement::AwaitNeutral,
            counters: EngageCounters::default(),
        }
    }

    pub fn state(&self) -> Engagement {
        self.state
    }

    /// Whether the presence detector thinks a hand holds the stylus.
    pub fn hand_present(&self) -> bool {
        self.presence.hand() == HandSeen::Present
    }

    /// The buttons the mapping may see: the deadman's and the clutch's are taken.
    pub fn mapping_buttons(&self, debounced: u32) -> u32 {
        debounced & !self.params.taken_buttons()
    }

    /// After a stall or a bad reading: the detector starts its history again.
    pub fn forget(&mut self) {
        self.presence.forget();
    }

    /// One tick; returns the new state.
    pub fn tick(&mut self, i: &EngageInput) -> Engagement {
        let docked = i.docked.is_some_and(|raw| self.inkwell.update(raw, &mut self.counters.switch_flaps));
        self.presence.tick(i.p_m, i.joints, i.last_force, i.at_limit || docked, i.dt_s, &mut self.counters);
        let p = &self.params;
        // the pedal, debounced; a lost one is let go at once (and counted once per loss)
        let lost = i.pedal == Pedal::Lost;
        if lost && !self.pedal_was_lost {
            self.counters.pedal_lost += 1;
        }
        self.pedal_was_lost = lost;
        let pedal_down = !lost && self.pedal.update(i.pedal == Pedal::Down, &mut self.counters.pedal_flaps);
        let held = |role: ButtonRole| match role {
            ButtonRole::Pedal => pedal_down,
            r => i.buttons & r.bit() != 0,
        };
        let deadman_held = p.deadman == ButtonRole::None || held(p.deadman);
        let clutch_held = p.clutch != ButtonRole::None && held(p.clutch);
        let at_neutral = i.p_m[0].hypot(i.p_m[1]) <= p.neutral_radius_m;
        use Engagement::*;
        let next = if docked {
            Docked
        } else if !deadman_held || (lost && p.uses_pedal()) || self.presence.hand() == HandSeen::Absent {
            Released
        } else if matches!(self.presence.hand(), HandSeen::Checking { .. }) {
            if self.state != Checking {
                self.before_check = self.state;
            }
            Checking
        } else if clutch_held {
            Clutched
        } else {
            match self.state {
                // a refuted suspicion gives the robot back as it was
                Engaged => Engaged,
                Checking if self.before_check == Engaged => Engaged,
                _ if at_neutral => Engaged,
                _ => AwaitNeutral,
            }
        };
        if next == Engaged && !matches!(self.state, Engaged | Checking) {
            self.counters.engagements += 1;
        }
        self.state = next;
        next
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TICK_MS: f64 = 1.0;

    fn omni() -> OmniParams {
        OmniParams::default()
    }

    fn joints_at(p_m: [f64; 3]) -> [f64; 3] {
        let o = omni();
        // out of reach: no joints (the detector counts the sample as bad)
        kinematics::inverse_position(&o, &(Vector3::from(o.neutral) + Vector3::from(p_m))).unwrap_or([f64::NAN; 3])
    }

    /// At `p_m`, held, no force; a joint within 0.01 rad of its limit counts as at it (as the
    /// pipeline counts it).
    fn input(p_m: [f64; 3]) -> EngageInput {
        let j = joints_at(p_m);
        let o = omni();
        let near = |v: f64, [lo, hi]: [f64; 2]| v <= lo + 0.01 || v >= hi - 0.01;
        let at_limit = near(j[0], o.waist_limits) || near(j[1], o.shoulder_limits) || near(j[2], o.elbow_limits);
        EngageInput { docked: None, buttons: 0, p_m, joints: j, last_force: [0.0; 3], at_limit, pedal: Pedal::None, dt_s: TICK_MS * 1e-3 }
    }

    fn engage() -> Engage {
        Engage::new(&EngageParams::default(), TICK_MS, &omni())
    }

    /// The mock arm let go at `p0` under the force `f`: P_m each tick (the device's own model of
    /// the free arm, `device::free`).
    fn fall(p0: [f64; 3], f: [f64; 3], ticks: usize) -> Vec<[f64; 3]> {
        use crate::device::free::FreeStylus;
        use crate::script::Hand;
        let q = joints_at(p0);
        let held = [q[0], q[1], q[2], 0.0, 0.0, 0.0];
        let mut s = FreeStylus::new(omni());
        s.step(0.0, 1e-3, held, Hand::Held, f);
        (1..=ticks).map(|k| kinematics::p_m(&omni(), &s.step(k as f64 * 1e-3, 1e-3, held, Hand::Released, f).0)).collect()
    }

    #[test]
    fn the_robot_waits_for_neutral_from_the_start_and_from_a_regrab() {
        let mut e = engage();
        // held 30 mm forward: the stack comes up and nothing moves
        for _ in 0..500 {
            assert_eq!(e.tick(&input([0.03, 0.0, 0.0])), Engagement::AwaitNeutral);
        }
        // through neutral (z does not matter): engaged, and it stays so away from neutral
        assert_eq!(e.tick(&input([0.002, 0.002, 0.02])), Engagement::Engaged);
        assert_eq!(e.tick(&input([0.03, 0.0, 0.02])), Engagement::Engaged);
        assert_eq!(e.counters.engagements, 1);
        assert_eq!(e.counters.presence_lost, 0, "a held stylus that moves slowly is held");
    }

    #[test]
    fn a_falling_stylus_is_found_released_within_its_delay_and_a_held_one_is_not() {
        let mut e = engage();
        let start = [0.0, 0.0, 0.0];
        for _ in 0..50 {
            e.tick(&input(start));
        }
        assert_eq!(e.state(), Engagement::Engaged);
        let path = fall(start, [0.0; 3], 200);
        let states: Vec<Engagement> = path.iter().map(|p| e.tick(&input(*p))).collect();
        // suspected (the robot holds, the force goes off) after at most two spans (3 ms each)
        // plus 6 ms of confirmation (the windows that straddle the onset already look free
        // enough), released once the check has seen it fall on
        let suspected = states.iter().position(|s| *s == Engagement::Checking).expect("the fall is suspected");
        assert!((5..=13).contains(&suspected), "suspected after {suspected} ticks");
        let found = states.iter().position(|s| *s == Engagement::Released).expect("the fall is found");
        assert!(found <= suspected + 121, "released {found} ticks in");
        assert!(states[suspected..].iter().all(|s| *s != Engagement::Engaged));
        assert_eq!((e.counters.suspected, e.counters.presence_lost, e.counters.refuted), (1, 1, 0));
        // a rendered force adds to the free motion, and is predicted
        let mut e = engage();
        for _ in 0..50 {
            e.tick(&input(start));
        }
        let f = [0.8, 0.0, 0.0];
        let path = fall(start, f, 200);
        let found = path.iter().position(|p| e.tick(&EngageInput { last_force: f, ..input(*p) }) == Engagement::Checking);
        assert!(found.is_some_and(|k| k <= 14), "{found:?}");
        // the same force on a held stylus (a hand of 0.5 kg carries the weight): no release
        let mut e = engage();
        let (mut p, mut v) = (start, 0.0);
        for _ in 0..250 {
            v += f[0] / 0.6 * 1e-3;
            p[0] += v * 1e-3;
            assert_eq!(e.tick(&EngageInput { last_force: f, ..input(p) }), Engagement::Engaged);
        }
    }

    /// Servo ticks as a wall clock with absolute deadlines gives them on a loaded machine: every
    /// few ticks one comes late by up to 0.9 ms, and the next catches up. Periods in s.
    fn jittered_periods(n: usize, seed: u64) -> Vec<f64> {
        let mut x = seed;
        let mut late = 0.0;
        (0..n)
            .map(|_| {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let r = (x >> 33) as f64 / (1u64 << 31) as f64;
                let dt = 1.0 - late;
                late = if r < 0.2 { 0.2 + 0.7 * (r / 0.2) } else { 0.0 };
                (dt + late) * 1e-3
            })
            .collect()
    }

    #[test]
    fn uneven_ticks_neither_refute_a_fall_nor_release_a_held_stylus() {
        use crate::device::free::FreeStylus;
        use crate::script::Hand;
        for seed in 1..=20 {
            let dts = jittered_periods(260, seed);
            let mut e = engage();
            for _ in 0..50 {
                e.tick(&input([0.0; 3]));
            }
            // let go at neutral: the mock's free arm, stepped over the same uneven ticks
            let q = joints_at([0.0; 3]);
            let held = [q[0], q[1], q[2], 0.0, 0.0, 0.0];
            let mut s = FreeStylus::new(omni());
            s.step(0.0, 1e-3, held, Hand::Held, [0.0; 3]);
            let mut t = 0.0;
            let mut states = Vec::new();
            for dt in &dts {
                t += dt;
                let p = kinematics::p_m(&omni(), &s.step(t, *dt, held, Hand::Released, [0.0; 3]).0);
                states.push(e.tick(&EngageInput { dt_s: *dt, ..input(p) }));
            }
            let suspected = states.iter().position(|s| *s == Engagement::Checking).expect("the fall is suspected");
            assert!(states[suspected..].iter().all(|s| *s != Engagement::Engaged), "seed {seed}: the fall was given back to the robot");
            assert_eq!(e.state(), Engagement::Released, "seed {seed}");
            assert_eq!(e.counters.refuted, 0, "seed {seed}");
            // a hand of 0.5 kg pushed by 0.8 N, over the same ticks: held all along
            let mut e = engage();
            for _ in 0..50 {
                e.tick(&input([0.0; 3]));
            }
            let (f, mut p, mut v) = ([0.8, 0.0, 0.0], [0.0; 3], 0.0);
            for dt in &dts {
                p[0] += v * dt + 0.5 * f[0] / 0.6 * dt * dt;
                v += f[0] / 0.6 * dt;
                assert_eq!(e.tick(&EngageInput { last_force: f, dt_s: *dt, ..input(p) }), Engagement::Engaged, "seed {seed}");
            }
            assert_eq!(e.counters.suspected, 0, "seed {seed}");
        }
    }

    #[test]
    fn a_hand_that_only_looked_gone_is_found_by_the_check_and_the_robot_is_given_back() {
        let mut e = engage();
        for _ in 0..50 {
            e.tick(&input([0.0; 3]));
        }
        // 15 ms that move exactly as a free stylus would (a stroke down at W/m) ...
        let path = fall([0.0; 3], [0.0; 3], 15);
        let mut states: Vec<Engagement> = path.iter().map(|p| e.tick(&input(*p))).collect();
        assert!(states.contains(&Engagement::Checking));
        // ... then the hand stops it: with the force off a free stylus would fall on; this one
        // stays, so the check refutes the release and the robot follows again, no neutral needed
        let stop = path[path.len() - 1];
        states.extend((0..40).map(|_| e.tick(&input(stop))));
        assert_eq!(*states.last().unwrap(), Engagement::Engaged);
        assert!(!states.contains(&Engagement::Released));
        assert_eq!((e.counters.suspected, e.counters.refuted, e.counters.presence_lost), (1, 1, 0));
    }

    #[test]
    fn a_released_stylus_stays_released_until_a_hand_moves_it_and_then_waits_for_neutral() {
        let mut e = engage();
        // engaged at neutral, then held 20 mm forward, and let go there
        e.tick(&input([0.0; 3]));
        for k in 0..200 {
            e.tick(&input([0.02 * k as f64 / 199.0, 0.0, 0.0]));
        }
        assert_eq!(e.state(), Engagement::Engaged);
        let mut last = [0.0; 3];
        for p in fall([0.02, 0.0, 0.0], [0.0; 3], 200) {
            e.tick(&input(p));
            last = p;
        }
        assert_eq!(e.state(), Engagement::Released);
        // it lies on its limit: still, for a long time
        for _ in 0..2000 {
            assert_eq!(e.tick(&EngageInput { at_limit: true, ..input(last) }), Engagement::Released);
        }
        // a hand lifts it 5 mm: held again, but 8 mm below and 20 mm out of neutral
        let mut p = last;
        let mut state = Engagement::Released;
        for k in 0..50 {
            p = [last[0], last[1] + 0.005 * k as f64 / 50.0, last[2] + 0.005 * k as f64 / 50.0];
            state = e.tick(&input(p));
        }
        assert_eq!(state, Engagement::AwaitNeutral);
        assert_eq!(e.counters.regrabs, 1);
        for k in 0..50 {
            let s = 1.0 - k as f64 / 49.0;
            state = e.tick(&input([p[0] * s, p[1] * s, p[2]]));
        }
        assert_eq!(state, Engagement::Engaged);
    }

    #[test]
    fn the_inkwell_docks_after_its_debounce_and_a_bouncing_switch_only_counts_flaps() {
        let mut e = engage();
        let at = |docked| EngageInput { docked: Some(docked), ..input([0.0; 3]) };
        e.tick(&at(false));
        assert_eq!(e.state(), Engagement::Engaged);
        // bounce: 5 ms on, 5 ms off, for 200 ms: never docked, the robot never stopped either
        for k in 0..200 {
            assert_eq!(e.tick(&at((k / 5) % 2 == 0)), Engagement::Engaged);
        }
        assert!(e.counters.switch_flaps >= 19, "{:?}", e.counters);
        for _ in 0..25 {
            e.tick(&at(true));
        }
        assert_eq!(e.state(), Engagement::Docked);
        // out of the inkwell (at its pose, far from neutral): not before neutral
        for _ in 0..25 {
            e.tick(&EngageInput { docked: Some(false), ..input([0.03, 0.0, -0.03]) });
        }
        assert_eq!(e.state(), Engagement::AwaitNeutral);
    }

    #[test]
    fn a_deadman_must_be_held_and_a_clutch_holds_the_robot_and_leads_back_through_neutral() {
        let p = EngageParams { deadman: ButtonRole::First, clutch: ButtonRole::Second, ..Default::default() };
        let mut e = Engage::new(&p, TICK_MS, &omni());
        let with = |b, p_m| EngageInput { buttons: b, ..input(p_m) };
        assert_eq!(e.tick(&with(0, [0.0; 3])), Engagement::Released);
        assert_eq!(e.tick(&with(buttons::FIRST, [0.0; 3])), Engagement::Engaged);
        assert_eq!(e.mapping_buttons(buttons::ALL), 0, "both buttons are taken");
        let both = buttons::FIRST | buttons::SECOND;
        assert_eq!(e.tick(&with(both, [0.03, 0.0, 0.0])), Engagement::Clutched);
        assert_eq!(e.tick(&with(buttons::FIRST, [0.03, 0.0, 0.0])), Engagement::AwaitNeutral);
        assert_eq!(e.tick(&with(buttons::FIRST, [0.0, 0.001, 0.0])), Engagement::Engaged);
        assert_eq!(e.tick(&with(0, [0.0; 3])), Engagement::Released);
    }

    #[test]
    fn a_pedal_deadman_must_be_held_a_bouncing_one_never_starts_and_a_lost_one_stops() {
        let p = EngageParams { deadman: ButtonRole::Pedal, pedal_device: "/dev/input/pedal".into(), ..Default::default() };
        let mut e = Engage::new(&p, TICK_MS, &omni());
        let with = |pedal| EngageInput { pedal, ..input([0.0; 3]) };
        // bouncing: 5 ms down, 5 up, for a second: never engaged
        for k in 0..1000 {
            assert_ne!(e.tick(&with(if (k / 5) % 2 == 0 { Pedal::Down } else { Pedal::Up })), Engagement::Engaged, "tick {k}");
        }
        assert!(e.counters.pedal_flaps >= 90, "{:?}", e.counters);
        // held: engaged after the debounce
        for _ in 0..25 {
            e.tick(&with(Pedal::Down));
        }
        assert_eq!(e.state(), Engagement::Engaged);
        // the device goes away: released at once, counted once
        for _ in 0..10 {
            assert_eq!(e.tick(&with(Pedal::Lost)), Engagement::Released);
        }
        assert_eq!(e.counters.pedal_lost, 1);
        // back and held: through neutral again
        for _ in 0..25 {
            e.tick(&with(Pedal::Down));
        }
        assert_eq!(e.state(), Engagement::Engaged);
        // a pedal role without a device is a config error that names the key
        let bad = EngageParams { clutch: ButtonRole::Pedal, ..Default::default() };
        assert_eq!(bad.validate("haptic.engage").unwrap_err().key, "haptic.engage.pedal_device");
    }

    #[test]
    fn pedal_events_decode_as_linux_writes_them() {
        let ev = |ty: u16, code: u16, value: i32| {
            let mut b = [0u8; INPUT_EVENT_BYTES];
            b[16..18].copy_from_slice(&ty.to_ne_bytes());
            b[18..20].copy_from_slice(&code.to_ne_bytes());
            b[20..24].copy_from_slice(&value.to_ne_bytes());
            b
        };
        // KEY_B (48) down, held (autorepeat), up; a sync event; another key when one is named
        assert_eq!(pedal_event(&ev(EV_KEY, 48, 1), 0), Some(true));
        assert_eq!(pedal_event(&ev(EV_KEY, 48, 2), 48), Some(true));
        assert_eq!(pedal_event(&ev(EV_KEY, 48, 0), 48), Some(false));
        assert_eq!(pedal_event(&ev(0, 0, 0), 0), None);
        assert_eq!(pedal_event(&ev(EV_KEY, 30, 1), 48), None);
    }

    #[test]
    fn bad_samples_are_counted_and_give_no_verdict() {
        let mut e = engage();
        for k in 0..100 {
            let p = if k % 3 == 0 { [f64::NAN, 0.0, 0.0] } else { [0.0, 0.0, -0.1 * k as f64] };
            e.tick(&input(p));
        }
        assert!(e.counters.nonfinite >= 33);
        assert!(e.hand_present());
    }

    #[test]
    fn validation_names_the_key() {
        let mut p = EngageParams { neutral_radius_m: f64::NAN, ..Default::default() };
        assert_eq!(p.validate("haptic.engage").unwrap_err().key, "haptic.engage.neutral_radius_m");
        p = EngageParams { clutch: ButtonRole::First, deadman: ButtonRole::First, ..Default::default() };
        assert_eq!(p.validate("haptic.engage").unwrap_err().key, "haptic.engage.clutch");
        p = EngageParams::default();
        p.presence.accel_span_ms = 40.0;
        assert_eq!(p.validate("haptic.engage").unwrap_err().key, "haptic.engage.presence.accel_span_ms");
        assert!(EngageParams::default().validate("haptic.engage").is_ok());
    }
}
