//! The proxy's own logic, the same for every backend: validate robot commands, deadman, IK
//! from Q_s to joint targets within limits, η to a base twist within limits (and within what
//! the obstacle memory allows on the laser's blind side, [`crate::memory`]), gripper.

use crate::contact::{ContactModelParams, PayloadTare, SurfaceEstimator};
use crate::driver::{BaseTwist, DriverCommand};
use crate::kinematics::{self, YouBotParams};
use crate::memory::{MemoryParams, ObstacleMemory};
use shm_types::ipc::Sample;
use shm_types::{driver_status, LaserScan, MapperStatus, RobotCommand, RobotFeedback};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProxyLimits {
    pub deadman_ns: u64,
    pub max_v: f64,
    pub max_omega: f64,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct ProxyCounts {
    /// commands accepted and applied
    pub applied: u64,
    /// commands refused by the proxy's own checks (beyond the sample gate)
    pub refused: u64,
    /// ticks spent in deadman (zero velocity, arm held)
    pub deadman_ticks: u64,
    /// IK targets clamped to the reachable workspace
    pub ik_clamped: u64,
}

pub struct Proxy {
    youbot: YouBotParams,
    limits: ProxyLimits,
    /// newest accepted command and where its age counts from ([`Sample::age_origin`])
    last: Option<(RobotCommand, u64)>,
    /// arm pose held while in deadman: where the arm was when commands stopped
    hold: Option<[f64; 5]>,
    gripper: f64,
    last_clamped: bool,
    ik_cache: ([f64; 3], kinematics::IkSolution),
    /// the contact model sent with the feedback, and the held load taken out of f_tou
    surface: SurfaceEstimator,
    tare: PayloadTare,
    /// the obstacle memory for the blind side, and the odometry of the last tick
    pub memory: Option<ObstacleMemory>,
    odom: Option<[f64; 3]>,
    /// the laser on the base (forward, left, m) and half its field of view (rad), from its scans
    laser_mount: [f64; 2],
    fov_half: f64,
    pub counts: ProxyCounts,
}

impl Proxy {
    pub fn new(youbot: YouBotParams, limits: ProxyLimits) -> Self {
        let ik_cache = ([f64::NAN; 3], kinematics::ik(&youbot, [0.0, 0.3, 0.3]));
        let contact = ContactModelParams::default();
        let tare = PayloadTare::new(&contact);
        let surface = SurfaceEstimator::new(contact);
        Self {
            youbot,
            limits,
            last: None,
            hold: None,
            gripper: 0.0,
            last_clamped: false,
            ik_cache,
            surface,
            tare,
            memory: None,
            odom: None,
            laser_mount: [0.0; 2],
            fov_half: std::f64::consts::PI,
            counts: ProxyCounts::default(),
        }
    }

    /// With an obstacle memory for the laser's blind side (`footprint` = (length, width), m).
    pub fn with_memory(mut self, p: MemoryParams, footprint: [f64; 2]) -> Self {
        self.memory = p.enabled.then(|| ObstacleMemory::new(p, footprint));
        self
    }

    /// A laser scan, taken at the odometry pose of the last tick.
    pub fn on_scan(&mut self, now_ns: u64, scan: &LaserScan) {
        if let (Some(m), Some(o)) = (self.memory.as_mut(), self.odom) {
            m.on_scan(now_ns as f64 * 1e-9, o, scan);
            self.laser_mount = [scan.mount[0], scan.mount[1]];
            let last = scan.angle_min + scan.angle_increment * (scan.beams.max(1) - 1) as f64;
            self.fov_half = scan.angle_min.abs().max(last.abs());
        }
    }

    /// With this contact model's settings (the default's otherwise).
    pub fn with_contact_model(mut self, p: ContactModelParams) -> Self {
        self.tare = PayloadTare::new(&p);
        self.surface = SurfaceEstimator::new(p);
        self
    }

    /// Takes a command that passed the sample gate. A command saying the mapper holds or stops
    /// is honoured as a hold.
    pub fn on_command(&mut self, now_ns: u64, cmd: &RobotCommand) {
        if cmd.gripper > self.youbot.gripper_max + 1e-9 {
            self.counts.refused += 1;
            return;
        }
        // from its stamp, not its arrival: a proxy that stalled must not give an old command a
        // whole new deadman time
        self.last = Some((*cmd, cmd.age_origin(now_ns)));
    }

    pub fn deadman(&self, now_ns: u64) -> bool {
        match &self.last {
            None => true,
            Some((_, t)) => now_ns.saturating_sub(*t) > self.limits.deadman_ns,
        }
    }

    /// The command for the driver this tick, from the newest command and the measured state.
    pub fn tick(&mut self, now_ns: u64, measured: &RobotFeedback) -> DriverCommand {
        if let Some(m) = self.memory.as_mut() {
            let usable = measured.has(driver_status::CONNECTED) && m.on_odom(measured.odom);
            self.odom = usable.then_some(measured.odom);
        }
        if measured.has(driver_status::CONNECTED) {
            self.tare.update(now_ns, measured.f_tou, measured.gripper);
            if self.surface.enabled() {
                let tip = kinematics::fk(&self.youbot, &measured.arm_joints);
                self.surface.update(now_ns, tip, self.tare.touching(measured.f_tou), measured.base_velocity, measured.gripper);
            }
        }
        let Some((c, _)) = self.last.filter(|_| !self.deadman(now_ns)) else {
            self.counts.deadman_ticks += 1;
            // Zero velocity every tick (the youBot driver keeps the last one forever) and the arm
            // where it is now: holding the old target could still be moving it.
            // Until the driver has measured the arm, there is no pose to hold: don't capture
            // the zeros of an empty state (that would command the candle pose).
            if !measured.has(driver_status::CONNECTED) {
                self.hold = None;
            }
            let arm = *self.hold.get_or_insert(measured.arm_joints);
            return DriverCommand { twist: BaseTwist::default(), arm, gripper: self.gripper };
        };
        self.hold = None;
        // Only a running mapper drives the base; one that holds or stops still names the arm
        // pose to keep in its Q_s.
        let drive = c.status == MapperStatus::Running as u32 || c.status == MapperStatus::Resuming as u32;
        let mut out = self.apply(&c, !drive);
        if let Some(m) = self.memory.as_mut() {
            let (v, w) = m.limit(now_ns as f64 * 1e-9, self.odom, out.twist.forward, out.twist.yaw_rate);
            (out.twist.forward, out.twist.yaw_rate) = (v, w);
        }
        out
    }

    fn apply(&mut self, c: &RobotCommand, hold_base: bool) -> DriverCommand {
        // cached: a constant reference (the arm at rest) would redo the slow clamped search
        if self.ik_cache.0 != c.q_s {
            self.ik_cache = (c.q_s, kinematics::ik(&self.youbot, c.q_s));
        }
        let sol = self.ik_cache.1;
        self.last_clamped = sol.clamped;
        self.counts.ik_clamped += sol.clamped as u64;
        self.counts.applied += 1;
        self.gripper = c.gripper.clamp(0.0, self.youbot.gripper_max);
        let twist = if hold_base {
            BaseTwist::default()
        } else {
            BaseTwist {
                // η = (v, ω): v forward, ω counter-clockwise; the youBot base never strafes here.
                forward: c.eta[0].clamp(-self.limits.max_v, self.limits.max_v),
                left: 0.0,
                yaw_rate: c.eta[1].clamp(-self.limits.max_omega, self.limits.max_omega),
            }
        };
        DriverCommand { twist, arm: sol.joints, gripper: self.gripper }
    }

    /// The robot feedback sample for this tick: the driver's reading `st` with the header, the
    /// command applied, the proxy's own status bits (DEADMAN, IK_CLAMPED) and d within range.
    pub fn feedback(&self, seq: u64, now_ns: u64, st: &RobotFeedback) -> RobotFeedback {
        let mut status = st.status & !(driver_status::DEADMAN | driver_status::IK_CLAMPED | driver_status::CONTACT_MODEL);
        if self.deadman(now_ns) {
            status |= driver_status::DEADMAN;
        }
        if self.last_clamped {
            status |= driver_status::IK_CLAMPED;
        }
        let surface = self.surface.surface();
        if surface.is_some() {
            status |= driver_status::CONTACT_MODEL;
        }
        let (d, d_bo) = self.remembered_d(now_ns, st);
        RobotFeedback {
            contact_surface: surface.unwrap_or_default(),
            seq,
            stamp_ns: now_ns,
            status,
            command_seq: self.last.map(|(c, _)| c.seq).unwrap_or(0),
            d: d.clamp(0.0, RobotFeedback::MAX_DISTANCE),
            d_bo,
            f_tou: self.tare.touching(st.f_tou),
            ..*st
        }
    }

    /// d and d_bo with the blind side: while the base backs up, a remembered obstacle outside
    /// the laser's view that is nearer than what it sees takes their place, so that ξ_v slows
    /// the reverse and the repulsion pushes the hand forward, as for one ahead.
    fn remembered_d(&self, now_ns: u64, st: &RobotFeedback) -> (f64, [f64; 2]) {
        let reversing = st.base_velocity[0] < -0.005 || self.last.is_some_and(|(c, _)| c.eta[0] < 0.0);
        let (Some(m), Some(o), true) = (&self.memory, self.odom, reversing) else { return (st.d, st.d_bo) };
        let Some((b, _)) = m.nearest_unseen(now_ns as f64 * 1e-9, o, self.fov_half) else { return (st.d, st.d_bo) };
        // from the laser, as d_bo is (the simulator's and the ROS backend's laser mount)
        let from_laser = [b[0] - self.laser_mount[0], b[1] - self.laser_mount[1]];
        let r = from_laser[0].hypot(from_laser[1]);
        if r < st.d {
            (r, from_laser)
        } else {
            (st.d, st.d_bo)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::MapperStatus;

    const MS: u64 = 1_000_000;

    #[test]
    fn the_feedback_carries_the_touching_force_without_the_held_load() {
        let limits = ProxyLimits { deadman_ns: 80 * MS, max_v: 0.8, max_omega: 1.5 };
        let w = -0.2 * 9.81;
        let held = RobotFeedback { status: driver_status::CONNECTED, gripper: 0.004, f_tou: [0.0, 0.0, w], ..Default::default() };
        let mut on = Proxy::new(YouBotParams::default(), limits);
        let mut off = Proxy::new(YouBotParams::default(), limits).with_contact_model(ContactModelParams { tare_payload: false, ..Default::default() });
        for k in 0..100 {
            on.tick(k * 10 * MS, &held);
            off.tick(k * 10 * MS, &held);
        }
        assert!(on.feedback(1, 990 * MS, &held).f_tou[2].abs() < 1e-6, "carried: no touching force");
        assert_eq!(off.feedback(1, 990 * MS, &held).f_tou, [0.0, 0.0, w], "off: the sensor as it reads");
    }

    #[test]
    fn the_deadman_counts_from_the_command_stamp_when_it_arrives_late() {
        let mut p = Proxy::new(YouBotParams::default(), ProxyLimits { deadman_ns: 80 * MS, max_v: 0.8, max_omega: 1.5 });
        let now = 10_000 * MS;
        let cmd = |seq, stamp_ns| RobotCommand { seq, stamp_ns, status: MapperStatus::Running as u32, ..Default::default() };
        // the proxy stalled: a command sent 90 ms ago is found now, already past the deadman
        p.on_command(now, &cmd(1, now - 90 * MS));
        assert!(p.deadman(now));
        // one sent 70 ms ago has 10 ms left
        p.on_command(now, &cmd(2, now - 70 * MS));
        assert!(!p.deadman(now + 10 * MS) && p.deadman(now + 10 * MS + 1));
        // a stamp ahead of the arrival buys no extra time
        p.on_command(now, &cmd(3, now + 30 * MS));
        assert!(!p.deadman(now + 80 * MS) && p.deadman(now + 80 * MS + 1));
    }

    #[test]
    fn with_the_memory_a_blind_reverse_is_slow_and_odometry_that_jumps_keeps_it_slow() {
        let limits = ProxyLimits { deadman_ns: 80 * MS, max_v: 0.8, max_omega: 1.5 };
        let mut p = Proxy::new(YouBotParams::default(), limits).with_memory(MemoryParams::default(), [0.58, 0.38]);
        let st = RobotFeedback { status: driver_status::CONNECTED, d: 2.0, d_bo: [2.0, 0.0], ..Default::default() };
        let back =
            |seq, now| RobotCommand { seq, stamp_ns: now, status: MapperStatus::Running as u32, eta: [-0.2, 0.0], q_s: [0.0, 0.3, 0.3], ..Default::default() };
        p.on_command(MS, &back(1, MS));
        let out = p.tick(MS, &st);
        assert_eq!(out.twist.forward, -MemoryParams::default().unseen_reverse_v, "nothing seen behind: the blind limit");
        // a NaN odometry: no pose, still blind (never a free path)
        let bad = RobotFeedback { odom: [f64::NAN, 0.0, 0.0], ..st };
        p.on_command(2 * MS, &back(2, 2 * MS));
        assert_eq!(p.tick(2 * MS, &bad).twist.forward, -MemoryParams::default().unseen_reverse_v);
        // without the memory the proxy passes the reverse as it was
        let mut plain = Proxy::new(YouBotParams::default(), limits);
        plain.on_command(MS, &back(1, MS));
        assert_eq!(plain.tick(MS, &st).twist.forward, -0.2);
    }
}
