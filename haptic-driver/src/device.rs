//! One trait for every haptic device backend. The mock lives here (it is pure: a scripted
//! stylus); the OpenHaptics backend lives in the binary because it loads libHD.so.

use crate::script::StylusSource;

/// One reading of the device, already in the paper's joint convention.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Reading {
    pub joints: [f64; 6],
    /// raw button bits (bit 0 first button, bit 1 second), not yet debounced
    pub buttons: u32,
}

/// What `probe` reports and what the loop needs to know about the device.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DeviceInfo {
    pub model: String,
    pub serial: String,
    pub driver_version: String,
    /// HD_NOMINAL_MAX_FORCE, N
    pub nominal_max_force_n: f64,
    /// HD_NOMINAL_MAX_CONTINUOUS_FORCE, N
    pub nominal_max_continuous_force_n: f64,
    /// HD_UPDATE_RATE, Hz
    pub update_rate_hz: f64,
    /// usable workspace box (min xyz, max xyz) in the device's own frame, mm
    pub workspace_mm: [f64; 6],
    pub calibrated: bool,
}

/// A device error by its OpenHaptics name where there is one.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceError {
    pub code: u32,
    pub name: &'static str,
    pub detail: String,
}

impl std::fmt::Display for DeviceError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} (0x{:04x}): {}", self.name, self.code, self.detail)
    }
}

impl std::error::Error for DeviceError {}

pub trait HapticDevice {
    fn info(&self) -> DeviceInfo;
    /// Reads the device at loop time `t_s` (seconds since start). Must not allocate.
    fn read(&mut self, t_s: f64) -> Result<Reading, DeviceError>;
    /// Renders a force in our stylus frame (N). Must not allocate.
    fn write_force(&mut self, f: [f64; 3]) -> Result<(), DeviceError>;
}

/// The mock backend: joints from a scripted or programmatic source; forces are recorded as the
/// last value written so tests can read them.
pub struct MockDevice<S: StylusSource> {
    pub source: S,
    pub last_force: [f64; 3],
    pub forces_written: u64,
    pub nominal_max_force_n: f64,
}

impl<S: StylusSource> MockDevice<S> {
    pub fn new(source: S, nominal_max_force_n: f64) -> Self {
        Self { source, last_force: [0.0; 3], forces_written: 0, nominal_max_force_n }
    }
}

impl<S: StylusSource> HapticDevice for MockDevice<S> {
    fn info(&self) -> DeviceInfo {
        DeviceInfo {
            model: "mock (scripted stylus)".into(),
            serial: "MOCK-0001".into(),
            driver_version: env!("CARGO_PKG_VERSION").into(),
            nominal_max_force_n: self.nominal_max_force_n,
            nominal_max_continuous_force_n: 0.88,
            update_rate_hz: 1000.0,
            workspace_mm: [-80.0, -60.0, -35.0, 80.0, 60.0, 35.0],
            calibrated: true,
        }
    }

    fn read(&mut self, t_s: f64) -> Result<Reading, DeviceError> {
        let (joints, buttons) = self.source.sample(t_s);
        Ok(Reading { joints, buttons })
    }

    fn write_force(&mut self, f: [f64; 3]) -> Result<(), DeviceError> {
        self.last_force = f;
        self.forces_written += 1;
        self.source.feel(f);
        Ok(())
    }
}
