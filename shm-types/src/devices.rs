//! The facts about the two devices that more than one process relies on, declared once: the
//! haptic-driver's and the robot-proxy's configuration defaults use them, and teleopd reads
//! the same keys of the stack's file (with these defaults) to size its mapping, without
//! depending on either process's crate. Sources: SPEC §2 (an Omni URDF, the youBot driver).

/// The Phantom Omni's published joint limits (θ3 relative to link 2), rad:
/// `haptic.omni.{waist,shoulder,elbow}_limits`.
pub mod omni {
    pub const WAIST_LIMITS: [f64; 2] = [-0.98, 0.98];
    pub const SHOULDER_LIMITS: [f64; 2] = [-0.24, 1.57];
    pub const ELBOW_LIMITS: [f64; 2] = [-0.2, 1.95];
    /// |P_m,xy| at or below this is neutral, m: `haptic.engage.neutral_radius_m`
    pub const NEUTRAL_RADIUS_M: f64 = 0.004;
}

/// The youBot arm's joint conventions and limits: `robot.youbot.*`.
pub mod youbot {
    /// kinematic = driver + offset, rad
    pub const JOINT_OFFSETS: [f64; 5] = [-2.9496, -1.1345, 2.5482, -1.7890, -3.0019];
    /// driver joint limits, rad
    pub const DRIVER_MIN: [f64; 5] = [0.0101, 0.0101, -5.0266, 0.0221, 0.1106];
    pub const DRIVER_MAX: [f64; 5] = [5.8401, 2.6180, -0.0157, 3.4292, 5.6416];
    /// maximum opening per finger, m
    pub const GRIPPER_MAX: f64 = 0.0115;

    /// Joint `i`'s range in the kinematic convention (driver range plus offset), rad.
    pub fn kinematic_range(offsets: &[f64; 5], min: &[f64; 5], max: &[f64; 5], i: usize) -> (f64, f64) {
        (min[i] + offsets[i], max[i] + offsets[i])
    }
}

/// The force the haptic driver renders at most by default, N (`haptic.render.max_force_n`; the
/// paper's 3.5 N bound). The device's own nominal maximum clamps again.
pub const RENDER_MAX_FORCE_N: f64 = 3.5;
