//! haptic-driver: Phantom Omni kinematics (Eq. 1, Table 1), force rendering and the pure parts
//! of the 1 kHz device loop. The process (`haptic-driver/process`, bin `haptic-driver`) adds the
//! clock, real-time set-up, the devices' I/O and shared memory; the model of a person who holds
//! the stylus lives in `haptic-driver/operator` and plugs into the mock device as a
//! [`script::StylusSource`].

pub mod answer;
pub mod buttons;
pub mod calibrate;
pub mod config;
pub mod device;
pub mod engage;
pub mod eval;
pub mod feel;
pub mod kinematics;
pub mod passivity;
pub mod pipeline;
pub mod render;
pub mod rt_alloc;
pub mod script;
