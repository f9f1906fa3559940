//! What the mapping knows of the two devices: their ranges, read from the peers' own keys of
//! the stack's file (the same values the haptic-driver and the robot-proxy use), with the same
//! defaults ([`shm_types::devices`]). teleopd reads them without depending on either
//! process's crate; `teleopd check-config` checks the whole file, these keys included.

use shm_types::devices::{omni, youbot, RENDER_MAX_FORCE_N};
use shm_types::ConfigError;

/// The device ranges the mapping is sized by.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeviceRanges {
    /// θm1 range, the Omni waist, rad: `haptic.omni.waist_limits`
    pub theta_m1: (f64, f64),
    /// θs1 range, youBot joint 1 in the kinematic convention, rad: `robot.youbot.driver_min[0]`
    /// .. `driver_max[0]`, plus `robot.youbot.offsets[0]`
    pub theta_s1: (f64, f64),
    /// the gripper's full opening per finger, m: `robot.youbot.gripper_max`
    pub gripper_max: f64,
    /// the most force the haptic driver renders, N: `haptic.render.max_force_n`
    pub render_max_force_n: f64,
    /// |P_m,xy| at or below this is neutral, m: `haptic.engage.neutral_radius_m`
    pub neutral_radius_m: f64,
}

impl Default for DeviceRanges {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl DeviceRanges {
    /// The ranges of a file that sets none of the keys.
    pub const DEFAULT: DeviceRanges = DeviceRanges {
        theta_m1: (omni::WAIST_LIMITS[0], omni::WAIST_LIMITS[1]),
        theta_s1: (youbot::DRIVER_MIN[0] + youbot::JOINT_OFFSETS[0], youbot::DRIVER_MAX[0] + youbot::JOINT_OFFSETS[0]),
        gripper_max: youbot::GRIPPER_MAX,
        render_max_force_n: RENDER_MAX_FORCE_N,
        neutral_radius_m: omni::NEUTRAL_RADIUS_M,
    };

    /// Reads the keys from the parsed file (its top-level table). A key that is present but not
    /// of the form its owner accepts is an error naming it; its owner's own checks (run by that
    /// process and by `check-config`) say more.
    pub fn from_file(root: &toml::Table) -> Result<Self, ConfigError> {
        let d = Self::DEFAULT;
        let waist = array::<2>(root, &["haptic", "omni", "waist_limits"])?.unwrap_or(omni::WAIST_LIMITS);
        let offsets = array::<5>(root, &["robot", "youbot", "offsets"])?.unwrap_or(youbot::JOINT_OFFSETS);
        let min = array::<5>(root, &["robot", "youbot", "driver_min"])?.unwrap_or(youbot::DRIVER_MIN);
        let max = array::<5>(root, &["robot", "youbot", "driver_max"])?.unwrap_or(youbot::DRIVER_MAX);
        let r = DeviceRanges {
            theta_m1: (waist[0], waist[1]),
            theta_s1: youbot::kinematic_range(&offsets, &min, &max, 0),
            gripper_max: number(root, &["robot", "youbot", "gripper_max"])?.unwrap_or(d.gripper_max),
            render_max_force_n: number(root, &["haptic", "render", "max_force_n"])?.unwrap_or(d.render_max_force_n),
            neutral_radius_m: number(root, &["haptic", "engage", "neutral_radius_m"])?.unwrap_or(d.neutral_radius_m),
        };
        r.validate()?;
        Ok(r)
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        let ordered = |key: &str, r: (f64, f64)| shm_types::ordered(key, [r.0, r.1]);
        ordered("haptic.omni.waist_limits", self.theta_m1)?;
        ordered("robot.youbot.driver_min", self.theta_s1)?;
        shm_types::positive("robot.youbot.gripper_max", self.gripper_max)?;
        shm_types::positive("haptic.render.max_force_n", self.render_max_force_n)?;
        shm_types::positive("haptic.engage.neutral_radius_m", self.neutral_radius_m)
    }
}

/// The value at `path`, if the file has it.
fn lookup<'a>(root: &'a toml::Table, path: &[&str]) -> Option<&'a toml::Value> {
    let (last, sections) = path.split_last()?;
    let mut t = root;
    for s in sections {
        t = t.get(*s)?.as_table()?;
    }
    t.get(*last)
}

fn as_number(v: &toml::Value) -> Option<f64> {
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

fn number(root: &toml::Table, path: &[&str]) -> Result<Option<f64>, ConfigError> {
    match lookup(root, path) {
        None => Ok(None),
        Some(v) => as_number(v).map(Some).ok_or_else(|| ConfigError::new(path.join("."), "must be a number")),
    }
}

fn array<const N: usize>(root: &toml::Table, path: &[&str]) -> Result<Option<[f64; N]>, ConfigError> {
    let Some(v) = lookup(root, path) else { return Ok(None) };
    let bad = || ConfigError::new(path.join("."), format!("must be an array of {N} numbers"));
    let a = v.as_array().filter(|a| a.len() == N).ok_or_else(bad)?;
    let mut out = [0.0; N];
    for (slot, x) in out.iter_mut().zip(a) {
        *slot = as_number(x).ok_or_else(bad)?;
    }
    Ok(Some(out))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<DeviceRanges, ConfigError> {
        DeviceRanges::from_file(&toml::from_str(text).unwrap())
    }

    #[test]
    fn a_file_without_the_keys_gives_the_defaults() {
        assert_eq!(parse("").unwrap(), DeviceRanges::DEFAULT);
        assert_eq!(parse("[mapping.switching]\nd1 = 0.1\n").unwrap(), DeviceRanges::DEFAULT);
        // the documented youBot joint-1 range: the driver range shifted by its offset
        let (lo, hi) = DeviceRanges::DEFAULT.theta_s1;
        assert!((lo + 2.9395).abs() < 1e-12 && (hi - 2.8905).abs() < 1e-12);
    }

    #[test]
    fn the_peers_keys_are_read() {
        let r = parse(
            "[haptic.omni]\nwaist_limits = [-0.5, 0.7]\n[haptic.render]\nmax_force_n = 2\n\
             [robot.youbot]\ngripper_max = 0.01\noffsets = [-1.0, 0, 0, 0, 0]\n\
             driver_min = [0.5, 0, 0, 0, 0]\ndriver_max = [2.5, 1, 1, 1, 1]\n",
        )
        .unwrap();
        assert_eq!(r.theta_m1, (-0.5, 0.7));
        assert_eq!(r.theta_s1, (-0.5, 1.5));
        assert_eq!((r.gripper_max, r.render_max_force_n), (0.01, 2.0));
    }

    #[test]
    fn a_malformed_key_is_named() {
        assert_eq!(parse("[haptic.omni]\nwaist_limits = [1.0]\n").unwrap_err().key, "haptic.omni.waist_limits");
        assert_eq!(parse("[haptic.omni]\nwaist_limits = [1.0, -1.0]\n").unwrap_err().key, "haptic.omni.waist_limits");
        assert_eq!(parse("[robot.youbot]\ngripper_max = \"wide\"\n").unwrap_err().key, "robot.youbot.gripper_max");
        assert_eq!(parse("[haptic.render]\nmax_force_n = -1.0\n").unwrap_err().key, "haptic.render.max_force_n");
    }
}
