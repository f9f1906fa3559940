//! The mock stylus when no hand holds it: the Omni's arm under its own unbalanced weight and the
//! rendered force, stopped by its joint limits; put back in the inkwell when docked; taken up
//! again smoothly when the hand returns.
//!
//! A model (choice, no data sheet gives the Omni's dynamics): [`FreeArm::OMNI`], the tip a point
//! mass with the arm's unbalanced weight, plus a rotor inertia and viscous friction on each
//! joint, in joint space. A joint that reaches its limit stops there (an inelastic stop). The
//! gimbal (θ4..θ6) keeps its last angles. The presence detector predicts with the same model
//! (its parameters from the configuration): measure the real arm and set them there.

use crate::engage::FreeArm;
use crate::kinematics::{self, OmniParams};
use crate::script::Hand;
use nalgebra::Vector3;

/// How long a hand takes to pick the stylus up (from where it lies to where the hand holds it), s.
pub const GRAB_S: f64 = 0.25;

/// Where the mock's inkwell holds the stylus (θ1, θ2, θ3): low and near the base (a stand-in;
/// the real inkwell's pose differs per device).
pub const INKWELL_JOINTS: [f64; 3] = [0.0, 0.0, 0.0];

/// The stylus between the hand and the device: what the hand says, or its own motion.
#[derive(Debug, Clone)]
pub struct FreeStylus {
    omni: OmniParams,
    hand: Hand,
    /// the joints last put out and their rates (rad, rad/s)
    q: [f64; 6],
    qd: Vector3<f64>,
    /// picking up: from these joints, since this time (s)
    grab: Option<([f64; 6], f64)>,
    started: bool,
}

impl FreeStylus {
    pub fn new(omni: OmniParams) -> Self {
        Self { omni, hand: Hand::Held, q: [0.0; 6], qd: Vector3::zeros(), grab: None, started: false }
    }

    /// One tick at `t_s` (`dt` since the last): the hand's joints and state, and the force the
    /// device rendered over the last tick (N). Returns the joints the device reads, and whether
    /// the stylus is in the inkwell.
    pub fn step(&mut self, t_s: f64, dt: f64, held: [f64; 6], hand: Hand, force: [f64; 3]) -> ([f64; 6], bool) {
        if !self.started {
            self.started = true;
            self.q = held;
            self.hand = hand;
        }
        if hand != self.hand {
            if hand != Hand::Released {
                // the hand takes the stylus up from where it lies (or carries it to the inkwell)
                self.grab = Some((self.q, t_s));
            }
            self.hand = hand;
        }
        let mut inkwell = self.q;
        inkwell[..3].copy_from_slice(&INKWELL_JOINTS);
        let out = match hand {
            Hand::Held | Hand::Docked => {
                let held = if hand == Hand::Docked { inkwell } else { held };
                let j = match self.grab {
                    Some((from, at)) if t_s - at < GRAB_S => {
                        let s = (t_s - at) / GRAB_S;
                        let e = 0.5 - 0.5 * (std::f64::consts::PI * s).cos();
                        std::array::from_fn(|i| from[i] + e * (held[i] - from[i]))
                    }
                    _ => {
                        self.grab = None;
                        held
                    }
                };
                if dt > 0.0 {
                    self.qd = Vector3::new((j[0] - self.q[0]) / dt, (j[1] - self.q[1]) / dt, (j[2] - self.q[2]) / dt);
                }
                j
            }
            Hand::Released => self.fall(dt, force),
        };
        self.q = out;
        (out, hand == Hand::Docked && self.grab.is_none())
    }

    fn fall(&mut self, dt: f64, force: [f64; 3]) -> [f64; 6] {
        let dt = dt.clamp(0.0, 0.002);
        let f = Vector3::from(force).map(|v| if v.is_finite() { v } else { 0.0 });
        let jac = kinematics::jacobian(&self.omni, &self.q);
        let (m, tau) = FreeArm::OMNI.dynamics(&jac, &self.qd, &f);
        let limits = [self.omni.waist_limits, self.omni.shoulder_limits, self.omni.elbow_limits];
        // a joint on its limit that is driven into it is locked: the others move with the
        // reduced inertia (the full one would let the lock feed them energy)
        let mut locked = [false; 3];
        let mut qdd = Vector3::zeros();
        for _ in 0..3 {
            let (mut mr, mut tr) = (m, tau);
            for i in (0..3).filter(|&i| locked[i]) {
                mr.row_mut(i).fill(0.0);
                mr.column_mut(i).fill(0.0);
                mr[(i, i)] = 1.0;
                tr[i] = 0.0;
            }
            qdd = mr.try_inverse().map(|mi| mi * tr).unwrap_or_else(Vector3::zeros);
            let mut more = false;
            for i in 0..3 {
                let [lo, hi] = limits[i];
                if !locked[i] && ((self.q[i] <= lo && qdd[i] < 0.0) || (self.q[i] >= hi && qdd[i] > 0.0)) {
                    locked[i] = true;
                    more = true;
                }
            }
            if !more {
                break;
            }
        }
        self.qd += qdd * dt;
        let mut q = self.q;
        for i in 0..3 {
            q[i] += self.qd[i] * dt;
            let [lo, hi] = limits[i];
            if q[i] <= lo || q[i] >= hi {
                q[i] = q[i].clamp(lo, hi);
                self.qd[i] = 0.0;
            }
        }
        q
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn neutral_joints(o: &OmniParams) -> [f64; 6] {
        let q = kinematics::inverse_position(o, &Vector3::from(o.neutral)).unwrap();
        [q[0], q[1], q[2], 0.0, 0.0, 0.0]
    }

    #[test]
    fn a_released_stylus_falls_at_about_its_weight_over_its_mass_and_stops_at_a_limit() {
        let o = OmniParams::default();
        let mut s = FreeStylus::new(o.clone());
        let held = neutral_joints(&o);
        s.step(0.0, 0.001, held, Hand::Held, [0.0; 3]);
        let mut z = Vec::new();
        for k in 1..=2000 {
            let (j, docked) = s.step(k as f64 * 1e-3, 1e-3, held, Hand::Released, [0.0; 3]);
            assert!(!docked);
            assert!(o.within_limits(&j), "{j:?}");
            z.push(kinematics::p_m(&o, &j)[2]);
        }
        // the first 20 ms: ½·a·t² with a near W/m = 4.5 m/s² (a little less: the rotors take
        // some of it; a little more: Euler's steps fall ahead by (n+1)/n = 5 %)
        let a = -2.0 * z[19] / 0.02f64.powi(2);
        assert!((3.5..=4.8).contains(&a), "fell at {a} m/s²");
        // it comes to rest, lower than it started
        let last = z[z.len() - 1];
        assert!(last < -0.02, "{last}");
        assert!((z[z.len() - 2] - last).abs() < 1e-6, "still moving");
    }

    #[test]
    fn the_hand_picks_it_up_smoothly_and_the_inkwell_holds_it() {
        let o = OmniParams::default();
        let mut s = FreeStylus::new(o.clone());
        let held = neutral_joints(&o);
        s.step(0.0, 0.001, held, Hand::Held, [0.0; 3]);
        for k in 1..=500 {
            s.step(k as f64 * 1e-3, 1e-3, held, Hand::Released, [0.0; 3]);
        }
        let mut prev = kinematics::p_m(&o, &s.q);
        let mut steps = Vec::new();
        for k in 501..=1000 {
            let (j, _) = s.step(k as f64 * 1e-3, 1e-3, held, Hand::Held, [0.0; 3]);
            let p = kinematics::p_m(&o, &j);
            steps.push((0..3).map(|i| (p[i] - prev[i]).powi(2)).sum::<f64>().sqrt());
            prev = p;
        }
        assert!(steps.iter().all(|d| *d < 0.002), "no jump: {:?}", steps.iter().cloned().fold(0.0, f64::max));
        assert!(prev.iter().all(|v| v.abs() < 1e-9), "back where the hand holds it: {prev:?}");
        let (_, docked) = s.step(1.001, 1e-3, held, Hand::Docked, [0.0; 3]);
        assert!(!docked, "on its way");
        let (j, docked) = s.step(1.001 + GRAB_S, 1e-3, held, Hand::Docked, [0.0; 3]);
        assert!(docked);
        assert_eq!(&j[..3], &INKWELL_JOINTS);
    }
}
