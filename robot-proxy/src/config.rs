//! `[robot]`: the robot-proxy's section of the stack's TOML file.

use crate::guard::GuardConfig;
use crate::kinematics::YouBotParams;
use crate::mecanum::MecanumParams;
use crate::ros1::Ros1Config;
use crate::sim::SimParams;
use serde::{Deserialize, Serialize};
use shm_types::ConfigError;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// the built-in youBot simulator (hardware-in-the-loop runs)
    Sim,
    /// the real youBot through `youbot_driver_ros_interface` on a ROS 1 master
    Ros1,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    pub backend: Backend,
    /// driver rate: commands out and feedback published, Hz
    pub rate_hz: f64,
    /// no fresh robot command for this long → zero base velocity, arm holds, ms. (choice) 80 ms:
    /// with the 10 ms driver tick and a few ms of transport, zero velocity reaches the robot
    /// within 100 ms of the last command.
    pub deadman_ms: f64,
    pub youbot: YouBotParams,
    pub base: MecanumParams,
    pub sim: SimParams,
    pub ros1: Ros1Config,
    pub guard: GuardConfig,
    pub contact_model: crate::contact::ContactModelParams,
    pub memory: crate::memory::MemoryParams,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            backend: Backend::Sim,
            rate_hz: 100.0,
            deadman_ms: 80.0,
            youbot: YouBotParams::default(),
            base: MecanumParams::default(),
            sim: SimParams::default(),
            ros1: Ros1Config::default(),
            guard: GuardConfig::default(),
            contact_model: Default::default(),
            memory: Default::default(),
        }
    }
}

impl RobotConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.rate_hz.is_finite() && (10.0..=1000.0).contains(&self.rate_hz)) {
            return Err(ConfigError::new("robot.rate_hz", "must be within 10..1000 Hz"));
        }
        // The deadman must outlast a few driver periods, or it trips between two commands.
        let min_deadman = 2e3 / self.rate_hz;
        if !(self.deadman_ms.is_finite() && self.deadman_ms >= min_deadman && self.deadman_ms <= 1000.0) {
            return Err(ConfigError::new("robot.deadman_ms", format!("must be within {min_deadman:.0}..1000 ms (at least two driver periods)")));
        }
        self.youbot.validate("robot.youbot")?;
        self.base.validate("robot.base")?;
        self.sim.validate("robot.sim")?;
        self.ros1.validate("robot.ros1")?;
        self.guard.validate("robot.guard", &self.ros1)?;
        self.contact_model.validate("robot.contact_model")?;
        self.memory.validate("robot.memory")?;
        // The guarded proxy publishes once per driver tick: the guard's timeout must outlast a
        // few of them, or it zeroes the base between two commands.
        if self.guard.timeout_ms < min_deadman {
            return Err(ConfigError::new(
                "robot.guard.timeout_ms",
                format!("must be at least {min_deadman:.0} ms (two periods of robot.rate_hz, at which the proxy publishes)"),
            ));
        }
        Ok(())
    }

    pub fn period_ns(&self) -> u64 {
        (1e9 / self.rate_hz).round() as u64
    }
}
