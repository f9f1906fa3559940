//! `[haptic]`: the haptic-driver's section of the stack's TOML file.

use crate::buttons::ButtonParams;
use crate::engage::EngageParams;
use crate::kinematics::OmniParams;
use crate::passivity::PassivityParams;
use crate::render::RenderParams;
use serde::{Deserialize, Serialize};
use shm_types::ConfigError;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DeviceKind {
    /// scripted stylus motion (CSV or the built-in motion), no hardware
    Mock,
    /// a real Phantom Omni / Geomagic Touch through OpenHaptics' libHD.so
    Openhaptics,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HapticConfig {
    /// loop rate of the mock backend, Hz (OpenHaptics runs at the device's servo rate)
    pub rate_hz: f64,
    pub device: DeviceKind,
    /// OpenHaptics device name (empty: the default device)
    pub device_name: String,
    /// path to libHD.so (empty: the loader's search path)
    pub hd_library: String,
    /// mock backend: CSV script `t,j1..j6,buttons` (empty: the built-in motion)
    pub script: String,
    /// mock backend: repeat the script
    pub script_loop: bool,
    /// SCHED_FIFO priority of the loop thread (1..99)
    pub rt_priority: i32,
    /// pin the loop thread to this CPU (-1: no pinning)
    pub cpu: i32,
    /// force the device renders when it reports no nominal maximum, N (an Omni reports 3.3)
    pub nominal_max_force_n: f64,
    /// how long a tick waits for the force answering its own stylus sample, µs (0: render the
    /// newest force at once, which answers the previous tick at best); see [`crate::answer`]
    pub answer_wait_us: f64,
    /// how it waits: on teleopd's force event (`block`) or polling (`spin`)
    pub answer_wait: crate::answer::WaitMode,
    pub omni: OmniParams,
    pub render: RenderParams,
    pub passivity: PassivityParams,
    pub buttons: ButtonParams,
    pub engage: EngageParams,
}

impl Default for HapticConfig {
    fn default() -> Self {
        Self {
            rate_hz: 1000.0,
            device: DeviceKind::Mock,
            device_name: String::new(),
            hd_library: String::new(),
            script: String::new(),
            script_loop: true,
            rt_priority: 80,
            cpu: -1,
            nominal_max_force_n: 3.3,
            answer_wait_us: 500.0,
            answer_wait: crate::answer::WaitMode::Block,
            omni: OmniParams::default(),
            render: RenderParams::default(),
            passivity: PassivityParams::default(),
            buttons: ButtonParams::default(),
            engage: EngageParams::default(),
        }
    }
}

impl HapticConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.rate_hz.is_finite() && (100.0..=10_000.0).contains(&self.rate_hz)) {
            return Err(ConfigError::new("haptic.rate_hz", "must be within 100..10000 Hz"));
        }
        if !(1..=99).contains(&self.rt_priority) {
            return Err(ConfigError::new("haptic.rt_priority", "SCHED_FIFO priorities are 1..99"));
        }
        if self.cpu < -1 {
            return Err(ConfigError::new("haptic.cpu", "a CPU index, or -1 for no pinning"));
        }
        if !(self.nominal_max_force_n.is_finite() && self.nominal_max_force_n > 0.0) {
            return Err(ConfigError::new("haptic.nominal_max_force_n", "must be positive"));
        }
        let period_us = 1e6 / self.rate_hz;
        if !(self.answer_wait_us.is_finite() && (0.0..=0.8 * period_us).contains(&self.answer_wait_us)) {
            return Err(ConfigError::new(
                "haptic.answer_wait_us",
                format!("must be within 0..{:.0} µs (0.8 of the {period_us:.0} µs period: the tick must still make its deadline)", 0.8 * period_us),
            ));
        }
        self.omni.validate("haptic.omni")?;
        self.render.validate("haptic.render")?;
        self.passivity.validate("haptic.passivity", self.render.damping_n_s_per_m)?;
        self.buttons.validate("haptic.buttons")?;
        self.engage.validate("haptic.engage")
    }

    pub fn period_ns(&self) -> u64 {
        (1e9 / self.rate_hz).round() as u64
    }

    pub fn answer_wait_ns(&self) -> u64 {
        (self.answer_wait_us * 1e3).round() as u64
    }
}
