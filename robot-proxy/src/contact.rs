//! The robot side of model-mediated contact (Mitra & Niemeyer 2008, "Model-mediated
//! telemanipulation", IJRR 27:2): from the measured fingertip and contact force, an estimate of
//! the surface the fingertip is pressing on, sent with the feedback, so that the operator side can
//! render the contact from its own reference at 1 kHz instead of feeding the measured force
//! back through the arm's lag (which is what made contact ring).
//!
//! The model is a horizontal patch (the tops of tables and trays, which is what this task
//! touches), in the coordinates of Q_s: where the fingertip touched (θ1, r), the height at which
//! the contact force is zero, h_s = h_tip + f_z / k, and the stiffness k. (choice) k is not
//! identified on line: a steady press does not excite it, and a least-squares fit on a still arm
//! winds up; it is configured (`robot.contact_model.stiffness_n_per_m`: the simulator's own
//! contact spring, or a measured one for a real youBot). h_s is low-passed over the contact
//! samples, so that one noisy wrench reading does not move the surface.
//!
//! The model is dropped when it stops describing the scene: the base moves (the patch was in the
//! arm's frame), the gripper opens or closes (the fingertip's surface changes with what it
//! holds), or no contact has been felt for `hold_s`. It never claims more than it saw: horizontal
//! contact forces and surfaces that are not flat are not in it (they reach the hand as
//! measured, through the haptic driver's passivity controller).

use serde::{Deserialize, Serialize};
use shm_types::ConfigError;

/// `[robot.contact_model]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContactModelParams {
    /// estimate and report a contact model at all
    pub enabled: bool,
    /// the contact's stiffness at the fingertip, N/m (the simulator's `robot.sim.contact_stiffness`)
    pub stiffness_n_per_m: f64,
    /// a contact force (upward) above this is contact, N
    pub min_force_n: f64,
    /// keep the model this long after the last contact, s
    pub hold_s: f64,
    /// the base moving faster than this drops the model, m/s (rad/s for the yaw rate)
    pub max_base_speed: f64,
    /// the time constant of the surface height's low-pass, s (and of the payload's weight)
    pub smoothing_s: f64,
    /// take a held load's weight out of f_tou ([`PayloadTare`]), so that what is fed back is the
    /// touching force the paper names (Eq. 13) and the surface estimate sees a held object touch
    /// down (the default, chosen by measurement: docs/TASK.md, "The held load"); off: the
    /// sensor's reading as it comes
    pub tare_payload: bool,
}

impl Default for ContactModelParams {
    fn default() -> Self {
        Self { enabled: true, stiffness_n_per_m: 300.0, min_force_n: 0.3, hold_s: 3.0, max_base_speed: 0.02, smoothing_s: 0.05, tare_payload: true }
    }
}

impl ContactModelParams {
    pub fn validate(&self, p: &str) -> Result<(), ConfigError> {
        for (k, v, lo, hi) in [
            ("stiffness_n_per_m", self.stiffness_n_per_m, 10.0, 1.0e5),
            ("min_force_n", self.min_force_n, 0.01, 10.0),
            ("hold_s", self.hold_s, 0.0, 60.0),
            ("max_base_speed", self.max_base_speed, 0.0, 1.0),
            ("smoothing_s", self.smoothing_s, 0.0, 5.0),
        ] {
            shm_types::within(format!("{p}.{k}"), v, lo, hi, "")?;
        }
        Ok(())
    }
}

/// A surface patch: (θ1 rad, r m, h m at zero force, stiffness N/m).
pub type Surface = [f64; 4];

#[derive(Debug, Clone)]
pub struct SurfaceEstimator {
    p: ContactModelParams,
    surface: Option<Surface>,
    last_contact_ns: u64,
    last_ns: Option<u64>,
    gripper_at: f64,
}

/// The gripper moved more than this: what the fingertip touches with changed, m.
const GRIPPER_CHANGE_M: f64 = 0.002;

impl SurfaceEstimator {
    pub fn new(p: ContactModelParams) -> Self {
        Self { p, surface: None, last_contact_ns: 0, last_ns: None, gripper_at: 0.0 }
    }

    /// One measurement: the fingertip at `tip` (θ1, r, h; Q_s's coordinates), the contact force
    /// `f_tou` (base frame, N), the base's velocity (forward, left m/s, yaw rad/s), the gripper.
    pub fn update(&mut self, now_ns: u64, tip: [f64; 3], f_tou: [f64; 3], base_velocity: [f64; 3], gripper: f64) {
        let dt = self.last_ns.map(|t| now_ns.saturating_sub(t) as f64 * 1e-9).unwrap_or(0.0);
        self.last_ns = Some(now_ns);
        let finite = tip.iter().chain(&f_tou).chain(&base_velocity).all(|v| v.is_finite()) && gripper.is_finite();
        let moving = base_velocity[0].hypot(base_velocity[1]) > self.p.max_base_speed || base_velocity[2].abs() > self.p.max_base_speed;
        let stale = now_ns.saturating_sub(self.last_contact_ns) as f64 * 1e-9 > self.p.hold_s;
        if !self.p.enabled || !finite || moving || (gripper - self.gripper_at).abs() > GRIPPER_CHANGE_M || stale {
            self.surface = None;
        }
        if !(self.p.enabled && finite) || moving || f_tou[2] < self.p.min_force_n {
            return;
        }
        let k = self.p.stiffness_n_per_m;
        let h = tip[2] + f_tou[2] / k;
        self.surface = Some(match self.surface {
            Some(s) => {
                let a = smoothing_gain(self.p.smoothing_s, dt);
                [tip[0], tip[1], s[2] + a * (h - s[2]), k]
            }
            None => [tip[0], tip[1], h, k],
        });
        self.last_contact_ns = now_ns;
        self.gripper_at = gripper;
    }

    pub fn enabled(&self) -> bool {
        self.p.enabled
    }

    pub fn surface(&self) -> Option<Surface> {
        self.surface
    }
}

/// The step of a first-order low-pass of time constant `tau_s` over `dt_s` (1: no smoothing).
fn smoothing_gain(tau_s: f64, dt_s: f64) -> f64 {
    if tau_s > 0.0 {
        (dt_s / (tau_s + dt_s)).clamp(0.0, 1.0)
    } else {
        1.0
    }
}

/// A held load's weight, taken out of the vertical contact force the way a wrist sensor is
/// biased after a grasp. (choice) Contact here only pushes the fingertip up (the tops of tables
/// and trays), so with the gripper still the lowest low-passed f_z seen is the load hanging
/// from it (0 with nothing held); the gripper moving (a grasp, a release) starts afresh. What it
/// cannot tell apart: a load pressed down onto a surface from the moment it was gripped reads as
/// lighter, until it is lifted.
#[derive(Debug, Clone)]
pub struct PayloadTare {
    enabled: bool,
    smoothing_s: f64,
    /// the load's f_z, N (≤ 0)
    weight_n: f64,
    lp: Option<f64>,
    gripper_at: f64,
    last_ns: Option<u64>,
}

impl PayloadTare {
    pub fn new(p: &ContactModelParams) -> Self {
        Self { enabled: p.tare_payload, smoothing_s: p.smoothing_s, weight_n: 0.0, lp: None, gripper_at: f64::NAN, last_ns: None }
    }

    /// One measurement: the contact force `f_tou` (base frame, N) and the gripper's opening, m.
    pub fn update(&mut self, now_ns: u64, f_tou: [f64; 3], gripper: f64) {
        if !self.enabled {
            return;
        }
        let dt = self.last_ns.map(|t| now_ns.saturating_sub(t) as f64 * 1e-9).unwrap_or(0.0);
        self.last_ns = Some(now_ns);
        if !(f_tou[2].is_finite() && gripper.is_finite()) {
            return;
        }
        // the first reading (gripper_at NaN) starts afresh too
        if self.gripper_at.is_nan() || (gripper - self.gripper_at).abs() > GRIPPER_CHANGE_M {
            (self.weight_n, self.lp, self.gripper_at) = (0.0, None, gripper);
        }
        let lp = match self.lp {
            Some(l) => l + smoothing_gain(self.smoothing_s, dt) * (f_tou[2] - l),
            None => f_tou[2],
        };
        self.lp = Some(lp);
        self.weight_n = self.weight_n.min(lp);
    }

    /// The held load's f_z, N (≤ 0; 0 when off or nothing is held).
    pub fn weight_n(&self) -> f64 {
        self.weight_n
    }

    /// `f_tou` without the load.
    pub fn touching(&self, f_tou: [f64; 3]) -> [f64; 3] {
        [f_tou[0], f_tou[1], f_tou[2] - self.weight_n]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_held_load_is_tared_out_and_its_touch_down_remains() {
        let p = ContactModelParams::default();
        assert!(p.tare_payload, "the default");
        let mut t = PayloadTare::new(&p);
        let (open, shut) = (0.01, 0.004);
        // open and free, then closing on a 0.2 kg cube: nothing to tare while the jaw moves
        t.update(0, [0.0; 3], open);
        for k in 0..10 {
            t.update((10 + k * 10) * MS, [0.0; 3], open - k as f64 * 6e-4);
        }
        assert_eq!(t.weight_n(), 0.0);
        // gripped and lifted: the cube hangs from the sensor
        let w = -0.2 * 9.81;
        for k in 0..100 {
            t.update((200 + k * 10) * MS, [0.0, 0.0, w], shut);
        }
        assert!((t.weight_n() - w).abs() < 1e-6, "{}", t.weight_n());
        assert!(t.touching([0.0, 0.0, w])[2].abs() < 1e-6, "carried: no touching force");
        // set down on the tray, pressing 1.2 N: that is what remains
        for k in 0..50 {
            t.update((1200 + k * 10) * MS, [0.0, 0.0, w + 1.2], shut);
        }
        assert!((t.touching([0.0, 0.0, w + 1.2])[2] - 1.2).abs() < 1e-6);
        // released: the jaw opens, the tare starts afresh, a bare fingertip's press is whole
        t.update(1800 * MS, [0.0, 0.0, 0.8], open);
        assert_eq!(t.weight_n(), 0.0);
        assert_eq!(t.touching([0.0, 0.0, 0.8]), [0.0, 0.0, 0.8]);
        // off: the reading as it comes; a non-finite reading leaves the tare
        let mut off = PayloadTare::new(&ContactModelParams { tare_payload: false, ..p.clone() });
        off.update(0, [0.0, 0.0, w], shut);
        assert_eq!(off.touching([0.0, 0.0, w]), [0.0, 0.0, w]);
        let mut t = PayloadTare::new(&p);
        t.update(0, [0.0, 0.0, w], shut);
        t.update(10 * MS, [0.0, 0.0, f64::NAN], shut);
        assert!((t.weight_n() - w).abs() < 1e-9);
    }

    #[test]
    fn a_press_gives_the_surface_at_zero_force_and_it_lasts_while_the_scene_holds() {
        let mut e = SurfaceEstimator::new(ContactModelParams::default());
        assert_eq!(e.surface(), None);
        // free: no model
        e.update(0, [0.1, 0.4, 0.0], [0.0; 3], [0.0; 3], 0.01);
        assert_eq!(e.surface(), None);
        // 3 N at 300 N/m with the tip at h = −0.02: the surface is at −0.01
        for k in 1..50 {
            e.update(k * 10 * MS, [0.1, 0.4, -0.02], [0.0, 0.0, 3.0], [0.0; 3], 0.01);
        }
        let s = e.surface().unwrap();
        assert!((s[2] + 0.01).abs() < 1e-9 && s[3] == 300.0 && s[0] == 0.1 && s[1] == 0.4, "{s:?}");
        // lifted off: kept for hold_s
        e.update(1000 * MS, [0.1, 0.4, 0.05], [0.0; 3], [0.0; 3], 0.01);
        assert!(e.surface().is_some());
        e.update(3600 * MS, [0.1, 0.4, 0.05], [0.0; 3], [0.0; 3], 0.01);
        assert_eq!(e.surface(), None, "no contact for longer than hold_s");
        // the base drives, the gripper moves, a non-finite reading: dropped
        for (v, g, f) in [([0.1, 0.0, 0.0], 0.01, 0.0), ([0.0; 3], 0.0, 0.0), ([0.0; 3], 0.01, f64::NAN)] {
            let mut e = SurfaceEstimator::new(ContactModelParams::default());
            e.update(0, [0.1, 0.4, -0.02], [0.0, 0.0, 3.0], [0.0; 3], 0.01);
            assert!(e.surface().is_some());
            e.update(10 * MS, [0.1, 0.4, f], [0.0; 3], v, g);
            assert_eq!(e.surface(), None, "{v:?} {g} {f}");
        }
    }

    #[test]
    fn a_noisy_reading_moves_the_surface_by_a_fraction() {
        let mut e = SurfaceEstimator::new(ContactModelParams::default());
        e.update(0, [0.0, 0.4, -0.02], [0.0, 0.0, 3.0], [0.0; 3], 0.0);
        // one reading 1.5 N high (5 mm of surface), 10 ms later: moves it by dt/(τ+dt) = 1/6
        e.update(10 * MS, [0.0, 0.4, -0.02], [0.0, 0.0, 4.5], [0.0; 3], 0.0);
        assert!((e.surface().unwrap()[2] - (-0.01 + 0.005 / 6.0)).abs() < 1e-9);
        assert!(ContactModelParams { stiffness_n_per_m: 0.0, ..Default::default() }.validate("robot.contact_model").is_err());
    }
}
