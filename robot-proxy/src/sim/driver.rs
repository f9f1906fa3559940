//! The simulator behind the driver trait: stepped at its own fixed rate up to the wall-clock
//! time of each call, so its physics do not depend on how regularly the proxy calls it.

use super::{SimCommand, SimOutput, Simulator};
use crate::driver::{DriverCommand, RobotDriver};
use crate::mecanum;
use shm_types::{driver_status, LaserScan, RobotFeedback};

/// The world compiled into the binary: used when `robot.sim.world` is empty.
pub const DEFAULT_WORLD: &str = include_str!("../../../config/worlds/default.toml");

pub struct SimDriver {
    pub sim: Simulator,
    step_s: f64,
    /// wall-clock time the simulation has been advanced to
    sim_now_ns: Option<u64>,
    pending: Option<SimCommand>,
    out: SimOutput,
    /// scans handed out by [`RobotDriver::scan`]
    scans_read: u64,
}

impl SimDriver {
    pub fn new(sim: Simulator, step_rate_hz: f64) -> Self {
        let out = sim.output();
        Self { sim, step_s: 1.0 / step_rate_hz, sim_now_ns: None, pending: None, out, scans_read: 0 }
    }

    /// Advances the simulation to `now_ns` in fixed steps; the first step carries the newest
    /// command (the simulator applies its own latency).
    fn advance(&mut self, now_ns: u64) {
        let start = *self.sim_now_ns.get_or_insert(now_ns);
        let step_ns = (self.step_s * 1e9) as u64;
        let mut t = start;
        // Bounded catch-up: after a long stall, jump rather than replaying seconds of physics.
        let mut budget = 200;
        while t + step_ns <= now_ns && budget > 0 {
            let cmd = self.pending.take();
            self.out = self.sim.step(self.step_s, cmd.as_ref());
            t += step_ns;
            budget -= 1;
        }
        self.sim_now_ns = Some(if budget == 0 { now_ns } else { t });
    }

    pub fn output(&self) -> &SimOutput {
        &self.out
    }
}

impl RobotDriver for SimDriver {
    fn read(&mut self, now_ns: u64) -> RobotFeedback {
        self.advance(now_ns);
        let o = &self.out;
        let holding = if o.events.holding.is_some() { driver_status::GRIPPER_HOLDING } else { 0 };
        let margin = self.sim.reach_margin().filter(|m| m.is_finite()).map(|m| m.clamp(-RobotFeedback::MAX_DISTANCE, RobotFeedback::MAX_DISTANCE));
        let reach = if margin.is_some() { driver_status::REACH_KNOWN } else { 0 };
        RobotFeedback {
            status: driver_status::CONNECTED | driver_status::SIMULATED | holding | reach,
            reach_margin: margin.unwrap_or(0.0),
            d: o.d,
            d_bo: o.d_bo.unwrap_or([0.0; 2]),
            d_st: o.d_st.unwrap_or([0.0; 3]),
            f_tou: o.f_tou,
            arm_joints: o.arm_joints,
            gripper: o.gripper,
            base_velocity: o.base_velocity,
            odom: o.odom,
            ..Default::default()
        }
    }

    fn write(&mut self, now_ns: u64, cmd: &DriverCommand) -> Result<(), String> {
        let (v_x, v_y) = mecanum::paper_from_base(cmd.twist.forward, cmd.twist.left);
        self.pending = Some(SimCommand { twist: [v_x, v_y, cmd.twist.yaw_rate], arm_joints: cmd.arm, gripper: cmd.gripper });
        self.advance(now_ns);
        Ok(())
    }

    fn scan(&mut self, out: &mut LaserScan) -> bool {
        if self.sim.scans() == self.scans_read {
            return false;
        }
        self.scans_read = self.sim.scans();
        *out = self.sim.laser_scan();
        true
    }
}
