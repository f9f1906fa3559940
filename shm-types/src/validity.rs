//! Validity checks every receiver runs before it uses a sample: all finite, within physical
//! ranges, a known status. Freshness is the receiver's business (it knows its deadlines).

use crate::*;
use std::fmt;

/// Why a sample was rejected: the field and what is wrong with it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Invalid {
    NonFinite(&'static str),
    OutOfRange(&'static str),
    UnknownStatus(u32),
    /// timestamp zero or ahead of the receiver's clock
    BadStamp,
    /// sequence number not newer than the last one accepted (duplicate or replay)
    Replayed,
}

impl fmt::Display for Invalid {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Invalid::NonFinite(x) => write!(f, "{x} is not finite"),
            Invalid::OutOfRange(x) => write!(f, "{x} is out of its physical range"),
            Invalid::UnknownStatus(s) => write!(f, "unknown status word {s}"),
            Invalid::BadStamp => write!(f, "timestamp zero or in the future"),
            Invalid::Replayed => write!(f, "sequence number not newer than the last sample"),
        }
    }
}

fn check(name: &'static str, v: &[f64], lim: f64) -> Result<(), Invalid> {
    for x in v {
        if !x.is_finite() {
            return Err(Invalid::NonFinite(name));
        }
        if x.abs() > lim {
            return Err(Invalid::OutOfRange(name));
        }
    }
    Ok(())
}

fn check_range(name: &'static str, v: f64, lo: f64, hi: f64) -> Result<(), Invalid> {
    if !v.is_finite() {
        return Err(Invalid::NonFinite(name));
    }
    if v < lo || v > hi {
        return Err(Invalid::OutOfRange(name));
    }
    Ok(())
}

fn check_norm(name: &'static str, v: &[f64], lim: f64) -> Result<(), Invalid> {
    check(name, v, lim)?;
    if v.iter().map(|x| x * x).sum::<f64>().sqrt() > lim {
        return Err(Invalid::OutOfRange(name));
    }
    Ok(())
}

const TWO_PI: f64 = 2.0 * std::f64::consts::PI;
/// Allowance for clocks read on different cores a few µs apart.
const STAMP_SLACK_NS: u64 = 50_000_000;

/// Rejects a zero timestamp or one ahead of `now_ns` (beyond a small slack).
pub fn check_stamp(stamp_ns: u64, now_ns: u64) -> Result<(), Invalid> {
    if stamp_ns == 0 || stamp_ns > now_ns.saturating_add(STAMP_SLACK_NS) {
        return Err(Invalid::BadStamp);
    }
    Ok(())
}

impl Xi {
    pub fn validate(&self) -> Result<(), Invalid> {
        for (n, v) in [("xi.xi_v", self.xi_v), ("xi.xi_omega", self.xi_omega), ("xi.xi_theta", self.xi_theta), ("xi.xi_r", self.xi_r), ("xi.xi_h", self.xi_h)] {
            check_range(n, v, 0.0, 1.0)?;
        }
        Ok(())
    }
}

impl StylusState {
    /// Largest stylus excursion from the neutral point an Omni can physically reach, m.
    pub const MAX_P_M: f64 = 0.5;
    pub fn validate(&self) -> Result<(), Invalid> {
        if self.status > DeviceStatus::Stopping as u32 {
            return Err(Invalid::UnknownStatus(self.status));
        }
        if self.buttons & !buttons::ALL != 0 {
            return Err(Invalid::OutOfRange("buttons"));
        }
        if Engagement::from_u32(self.engagement).is_none() {
            return Err(Invalid::OutOfRange("engagement"));
        }
        check("joints", &self.joints, TWO_PI)?;
        check("p_m", &self.p_m, Self::MAX_P_M)?;
        check_range("q_m.theta1", self.q_m[0], -TWO_PI, TWO_PI)?;
        check_range("q_m.r", self.q_m[1], -0.5, 0.5)?;
        check_range("q_m.h", self.q_m[2], -0.5, 0.5)
    }
}

impl ForceCommand {
    /// No haptic device of this class renders more; anything above is a broken sender.
    pub const MAX_FORCE_N: f64 = 10.0;
    pub fn validate(&self) -> Result<(), Invalid> {
        if MapperStatus::from_u32(self.status).is_none() {
            return Err(Invalid::UnknownStatus(self.status));
        }
        check_norm("f_e", &self.f_e, Self::MAX_FORCE_N)?;
        check_norm("f_contact", &self.f_contact, Self::MAX_FORCE_N)?;
        self.xi.validate()
    }
}

impl RobotCommand {
    /// Far above any youBot limit: the proxy applies the real limits, this catches garbage.
    pub const MAX_V: f64 = 2.0;
    pub const MAX_OMEGA: f64 = 4.0;
    pub const MAX_GRIPPER: f64 = 0.03;
    pub fn validate(&self) -> Result<(), Invalid> {
        if MapperStatus::from_u32(self.status).is_none() {
            return Err(Invalid::UnknownStatus(self.status));
        }
        if self.mode > Mode::ReachAware as u32 {
            return Err(Invalid::UnknownStatus(self.mode));
        }
        check_range("eta.v", self.eta[0], -Self::MAX_V, Self::MAX_V)?;
        check_range("eta.omega", self.eta[1], -Self::MAX_OMEGA, Self::MAX_OMEGA)?;
        check_range("q_s.theta1", self.q_s[0], -TWO_PI, TWO_PI)?;
        check_range("q_s.r", self.q_s[1], -1.0, 1.0)?;
        check_range("q_s.h", self.q_s[2], -1.0, 1.0)?;
        check_range("gripper", self.gripper, 0.0, Self::MAX_GRIPPER)?;
        self.xi.validate()
    }
}

impl RobotFeedback {
    pub const MAX_DISTANCE: f64 = 100.0;
    pub const MAX_CONTACT_N: f64 = 200.0;
    pub fn validate(&self) -> Result<(), Invalid> {
        if self.status & !driver_status::ALL != 0 {
            return Err(Invalid::UnknownStatus(self.status));
        }
        check_range("d", self.d, 0.0, Self::MAX_DISTANCE)?;
        check("d_bo", &self.d_bo, Self::MAX_DISTANCE)?;
        check("d_st", &self.d_st, Self::MAX_DISTANCE)?;
        check_norm("f_tou", &self.f_tou, Self::MAX_CONTACT_N)?;
        check("arm_joints", &self.arm_joints, TWO_PI)?;
        check_range("gripper", self.gripper, 0.0, RobotCommand::MAX_GRIPPER)?;
        check("base_velocity", &self.base_velocity, 5.0)?;
        check("odom.xy", &self.odom[..2], 1.0e4)?;
        check("odom.yaw", &self.odom[2..], 1.0e3)?;
        check_range("reach_margin", self.reach_margin, -Self::MAX_DISTANCE, Self::MAX_DISTANCE)?;
        check("contact_surface", &self.contact_surface[..3], Self::MAX_DISTANCE)?;
        check_range("contact_surface.stiffness", self.contact_surface[3], 0.0, 1.0e6)
    }
}

impl SimTruth {
    /// Worlds are rooms, not continents: anything beyond this is garbage.
    pub const MAX_COORD: f64 = 1.0e4;
    pub const MAX_ROUTE: usize = 4;
    pub fn validate(&self) -> Result<(), Invalid> {
        if self.flags & !truth_flags::ALL != 0 {
            return Err(Invalid::UnknownStatus(self.flags));
        }
        if self.command_mode > Mode::ReachAware as u32 {
            return Err(Invalid::UnknownStatus(self.command_mode));
        }
        if self.stage > self.steps {
            return Err(Invalid::OutOfRange("stage"));
        }
        if self.route_len as usize > Self::MAX_ROUTE {
            return Err(Invalid::OutOfRange("route_len"));
        }
        check("route", self.route.as_flattened(), Self::MAX_COORD)?;
        check_range("t_sim", self.t_sim, 0.0, 1.0e9)?;
        check("pose.xy", &self.pose[..2], Self::MAX_COORD)?;
        check("pose.yaw", &self.pose[2..], 1.0e3)?;
        check("ee", &self.ee, Self::MAX_COORD)?;
        check("target", &self.target, Self::MAX_COORD)?;
        check("goal_xy", &self.goal_xy, Self::MAX_COORD)?;
        check_range("clearance", self.clearance, 0.0, Self::MAX_COORD)?;
        check_range("gripper", self.gripper, 0.0, RobotCommand::MAX_GRIPPER)?;
        self.xi.validate()
    }
}

impl LaserScan {
    /// No scanner of a mobile robot ranges further, m.
    pub const MAX_RANGE: f64 = 100.0;
    pub fn validate(&self) -> Result<(), Invalid> {
        if self.status != 0 {
            return Err(Invalid::UnknownStatus(self.status));
        }
        if self.beams as usize > Self::MAX_BEAMS {
            return Err(Invalid::OutOfRange("beams"));
        }
        check("mount.xy", &self.mount[..2], 10.0)?;
        check("mount.yaw", &self.mount[2..], TWO_PI)?;
        check("angle_min", &[self.angle_min], TWO_PI)?;
        check("angle_increment", &[self.angle_increment], TWO_PI)?;
        check_range("range_min", self.range_min, 0.0, Self::MAX_RANGE)?;
        check_range("range_max", self.range_max, 0.0, Self::MAX_RANGE)?;
        for r in self.ranges() {
            check_range("ranges", *r, 0.0, Self::MAX_RANGE)?;
        }
        Ok(())
    }
}

impl SimWorld {
    pub fn validate(&self) -> Result<(), Invalid> {
        if self.status != 0 {
            return Err(Invalid::UnknownStatus(self.status));
        }
        if self.len as usize > Self::CAPACITY {
            return Err(Invalid::OutOfRange("len"));
        }
        if std::str::from_utf8(&self.text[..self.len as usize]).is_err() {
            return Err(Invalid::OutOfRange("text"));
        }
        Ok(())
    }
}

impl SimRoom {
    pub fn validate(&self) -> Result<(), Invalid> {
        if self.n_segments as usize > Self::MAX_SEGMENTS {
            return Err(Invalid::OutOfRange("n_segments"));
        }
        if self.n_circles as usize > Self::MAX_CIRCLES {
            return Err(Invalid::OutOfRange("n_circles"));
        }
        if self.n_steps as usize > Self::MAX_STEPS {
            return Err(Invalid::OutOfRange("n_steps"));
        }
        check("segments", self.segments.as_flattened(), SimTruth::MAX_COORD)?;
        check("circles", self.circles.as_flattened(), SimTruth::MAX_COORD)?;
        check("objects", self.objects.as_flattened(), SimTruth::MAX_COORD)?;
        check("places", self.places.as_flattened(), SimTruth::MAX_COORD)?;
        check("footprint", &self.footprint, 10.0)?;
        check("start.xy", &self.start[..2], SimTruth::MAX_COORD)?;
        check("start.yaw", &self.start[2..], 1.0e3)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn good_stylus() -> StylusState {
        StylusState { seq: 1, stamp_ns: 1, status: DeviceStatus::Ok as u32, engagement: Engagement::Engaged as u32, ..Default::default() }
    }

    #[test]
    fn defaults_are_valid() {
        assert_eq!(good_stylus().validate(), Ok(()));
        assert_eq!(ForceCommand::default().validate(), Ok(()));
        assert_eq!(RobotCommand::default().validate(), Ok(()));
        assert_eq!(RobotFeedback::default().validate(), Ok(()));
    }

    #[test]
    fn non_finite_and_out_of_range_are_named() {
        let mut s = good_stylus();
        s.p_m[1] = f64::NAN;
        assert_eq!(s.validate(), Err(Invalid::NonFinite("p_m")));
        s.p_m[1] = 0.9;
        assert_eq!(s.validate(), Err(Invalid::OutOfRange("p_m")));
        let f = ForceCommand { f_e: [8.0, 8.0, 0.0], ..Default::default() };
        assert_eq!(f.validate(), Err(Invalid::OutOfRange("f_e")));
        let c = RobotCommand { eta: [f64::INFINITY, 0.0], ..Default::default() };
        assert_eq!(c.validate(), Err(Invalid::NonFinite("eta.v")));
        let x = Xi { xi_h: 1.5, ..Default::default() };
        assert_eq!(x.validate(), Err(Invalid::OutOfRange("xi.xi_h")));
        let r = RobotFeedback { status: 1 << 20, ..Default::default() };
        assert_eq!(r.validate(), Err(Invalid::UnknownStatus(1 << 20)));
        assert_eq!(SimTruth::default().validate(), Ok(()));
        let t = SimTruth { stage: 2, steps: 1, ..Default::default() };
        assert_eq!(t.validate(), Err(Invalid::OutOfRange("stage")));
        let t = SimTruth { ee: [0.0, f64::NAN, 0.0], ..Default::default() };
        assert_eq!(t.validate(), Err(Invalid::NonFinite("ee")));
        let t = SimTruth { flags: 8, ..Default::default() };
        assert_eq!(t.validate(), Err(Invalid::UnknownStatus(8)));
        assert_eq!(SimRoom::default().validate(), Ok(()));
        let w = SimRoom { n_circles: 33, ..Default::default() };
        assert_eq!(w.validate(), Err(Invalid::OutOfRange("n_circles")));
        let mut w = SimRoom::default();
        w.segments[3][1] = f64::NAN;
        assert_eq!(w.validate(), Err(Invalid::NonFinite("segments")));
        assert_eq!(LaserScan::default().validate(), Ok(()));
        let mut l = LaserScan { beams: 3, range_max: 5.6, ..Default::default() };
        l.ranges[2] = f64::NAN;
        assert_eq!(l.validate(), Err(Invalid::NonFinite("ranges")));
        l.ranges[2] = -1.0;
        assert_eq!(l.validate(), Err(Invalid::OutOfRange("ranges")));
        l.ranges[2] = 1.0;
        l.beams = LaserScan::MAX_BEAMS as u32 + 1;
        assert_eq!(l.validate(), Err(Invalid::OutOfRange("beams")));
        l.beams = 3;
        l.status = 1;
        assert_eq!(l.validate(), Err(Invalid::UnknownStatus(1)));
    }

    #[test]
    fn stamps() {
        assert_eq!(check_stamp(0, 10), Err(Invalid::BadStamp));
        assert_eq!(check_stamp(10, 10), Ok(()));
        assert_eq!(check_stamp(10 + STAMP_SLACK_NS + 1, 10), Err(Invalid::BadStamp));
    }
}
