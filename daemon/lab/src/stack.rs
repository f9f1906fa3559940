//! The whole stack's configuration (one TOML file, all six sections) and the checks that span
//! sections: what `teleopd check-config` and the lab tools load.

use haptic_driver::config::HapticConfig;
use haptic_operator::OperatorParams;
use robot_proxy::config::RobotConfig;
use serde::{Deserialize, Serialize};
use shm_types::{process, ConfigError, IpcConfig};
use std::path::Path;
use teleop_core::config::{MappingConfig, TeleopdConfig};
use teleop_core::devices::DeviceRanges;
use teleop_link::config::LinkConfig;

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StackConfig {
    pub ipc: IpcConfig,
    pub haptic: HapticConfig,
    pub mapping: MappingConfig,
    pub robot: RobotConfig,
    /// the simulated operator (`haptic_operator`): read by the lab and by haptic-driver's
    /// `--operator` mock, ignored by the other processes
    pub operator: OperatorParams,
    /// the link between the stations (`teleop-link`): read by the bridges, checked here
    pub link: LinkConfig,
}

impl StackConfig {
    /// Reads and validates the file (None: built-in defaults); `prefix` overrides `ipc.prefix`.
    pub fn load(path: Option<&Path>, prefix: Option<&str>) -> Result<Self, ConfigError> {
        let text = process::read_config_text(path)?;
        let mut cfg: StackConfig = toml::from_str(&text).map_err(|e| process::toml_error(&text, &e))?;
        if let Some(p) = prefix {
            cfg.ipc.prefix = p.to_owned();
        }
        cfg.validate()?;
        Ok(cfg)
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        self.ipc.validate()?;
        self.haptic.validate()?;
        self.mapping.validate("mapping")?;
        self.robot.validate()?;
        self.operator.validate("operator")?;
        self.link.validate()?;
        self.teleopd().validate()
    }

    /// What the peers' sections tell the mapping ([`DeviceRanges`]), from their typed values.
    pub fn devices(&self) -> DeviceRanges {
        let y = &self.robot.youbot;
        let w = self.haptic.omni.waist_limits;
        DeviceRanges {
            theta_m1: (w[0], w[1]),
            theta_s1: robot_proxy::kinematics::kinematic_limits(y)[0],
            gripper_max: y.gripper_max,
            render_max_force_n: self.haptic.render.max_force_n,
            neutral_radius_m: self.haptic.engage.neutral_radius_m,
        }
    }

    /// teleopd's view of this configuration.
    pub fn teleopd(&self) -> TeleopdConfig {
        TeleopdConfig { ipc: self.ipc.clone(), mapping: self.mapping.clone(), devices: self.devices() }
    }

    /// The simulated operator for this configuration's case: `[operator]` with its belief
    /// of the mapping taken from the case's mapping (the operator trained on the system it
    /// uses): the base gains and the arm gains' magnitudes, and where the arm sits on the base.
    pub fn operator(&self) -> OperatorParams {
        let mut op = self.operator.clone();
        op.arm_mount = self.robot.sim.arm_mount;
        // where Eq. 8 has all but stopped the base: d (from the laser) a few cm below d1 (S3:
        // below its obstacle stop's stop_d1); the footprint's front is the laser's setback
        // nearer the table than the laser itself (a laser ahead of the front: a negative setback)
        let setback = self.robot.sim.footprint[0] / 2.0 - self.robot.sim.laser_mount[0];
        let d1 = match self.mapping.case.switching {
            teleop_core::cases::Switching::ReachAware => self.mapping.reach_aware.stop_d1,
            _ => self.mapping.switching.d1,
        };
        op.auto_gap = (d1 - 0.05 - setback).max(haptic_operator::plan::PARK_GAP);
        if let Ok(m) = self.teleopd().case_mapping() {
            op.belief_k_b = m.k_b().map(f64::abs);
            op.belief_k_s = m.k_s().map(f64::abs);
            // park where the fingertip sits with the stylus at rest, in manipulation
            let n = self.haptic.omni.neutral;
            let all = shm_types::Xi { xi_v: 0.0, xi_omega: 0.0, xi_theta: 1.0, xi_r: 1.0, xi_h: 1.0 };
            let rest = m.q_s(&all, [0.0, n[0].hypot(n[1]), n[2]])[1];
            op.standoff = rest.clamp(0.2, op.arm_reach - 0.02);
        }
        op
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load_str(s: &str) -> Result<StackConfig, ConfigError> {
        let path = std::env::temp_dir().join(format!("stack-{}-{}.toml", std::process::id(), s.len()));
        std::fs::write(&path, s).unwrap();
        let r = StackConfig::load(Some(&path), None);
        std::fs::remove_file(&path).ok();
        r
    }

    #[test]
    fn auto_gap_is_where_the_footprint_stops_not_the_laser() {
        // the laser 5 cm behind the footprint's front: when it reads d1 − 5 cm, the front is 5 cm
        // nearer the table than that
        let mut s = StackConfig::default();
        s.mapping.case = teleop_core::cases::Case::S2.config();
        s.robot.sim.laser_mount[0] = s.robot.sim.footprint[0] / 2.0 - 0.05;
        let d1 = s.mapping.switching.d1;
        assert!((s.operator().auto_gap - (d1 - 0.05 - 0.05).max(haptic_operator::plan::PARK_GAP)).abs() < 1e-12);
        // a laser ahead of the front (the default, 1 cm): the front is 1 cm farther than it reads
        let s = StackConfig { mapping: s.mapping.clone(), ..StackConfig::default() };
        let ahead = s.robot.sim.laser_mount[0] - s.robot.sim.footprint[0] / 2.0;
        assert!((s.operator().auto_gap - (d1 - 0.05 + ahead)).abs() < 1e-12, "{}", s.operator().auto_gap);
    }

    #[test]
    fn the_example_file_loads_and_equals_the_defaults() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/teleop.toml");
        let cfg = StackConfig::load(Some(&p), None).expect("config/teleop.toml is valid");
        assert_eq!(cfg, StackConfig::default(), "the example documents the defaults");
    }

    #[test]
    fn teleopd_reads_the_same_device_ranges_as_the_peers_typed_sections() {
        let example = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/teleop.toml")).unwrap();
        for text in [
            String::new(),
            example,
            "[haptic.omni]\nwaist_limits = [-0.7, 0.9]\n[haptic.render]\nmax_force_n = 2.5\n\
             [robot.youbot]\ngripper_max = 0.01\noffsets = [-2.5, -1.1345, 2.5482, -1.789, -3.0019]\n\
             driver_min = [0.2, 0.0101, -5.0266, 0.0221, 0.1106]\n[mapping.feedback]\nforce_bound_n = 2.0\n"
                .to_string(),
        ] {
            let stack: StackConfig = toml::from_str(&text).unwrap();
            let view = TeleopdConfig::from_toml_str(&text).unwrap();
            assert_eq!(view, stack.teleopd(), "{text}");
        }
    }

    #[test]
    fn the_default_stylus_range_fits_the_default_omni() {
        // what `haptic-driver calibrate` finds for the default device and neutral point
        let reach = haptic_driver::calibrate::model_reach(&haptic_driver::kinematics::OmniParams::default());
        let (x_max, y_max) = haptic_driver::calibrate::half_ranges(&reach);
        let s = StackConfig::default().mapping.switching;
        assert!((s.x_max - x_max).abs() < 1e-4 && (s.y_max - y_max).abs() < 1e-4, "{s:?} vs {x_max}, {y_max}");
    }

    #[test]
    fn force_bound_above_the_device_maximum_is_rejected() {
        let e = load_str("[mapping.feedback]\nforce_bound_n = 5.0\n").unwrap_err();
        assert_eq!(e.key, "mapping.feedback.force_bound_n");
        assert!(e.reason.contains("device maximum"), "{}", e.reason);
    }

    #[test]
    fn errors_name_the_key_in_every_section() {
        assert_eq!(load_str("[mapping.switching]\nd1 = 0.5\n").unwrap_err().key, "mapping.switching.d1");
        assert_eq!(load_str("[haptic]\nrate_hz = 5.0\n").unwrap_err().key, "haptic.rate_hz");
        assert_eq!(load_str("[haptic]\nanswer_wait_us = 900.0\n").unwrap_err().key, "haptic.answer_wait_us");
        assert_eq!(load_str("[haptic]\nanswer_wait = \"sleep\"\n").unwrap_err().key, "haptic.answer_wait");
        assert_eq!(load_str("[mapping.realtime]\nrt_priority = 99\n").unwrap_err().key, "mapping.realtime.rt_priority");
        assert_eq!(load_str("[robot]\ndeadman_ms = 1.0\n").unwrap_err().key, "robot.deadman_ms");
        assert_eq!(load_str("[ipc]\nprefix = \"a b\"\n").unwrap_err().key, "ipc.prefix");
        assert_eq!(load_str("[haptic.render]\nmax_force_n = -1.0\n").unwrap_err().key, "haptic.render.max_force_n");
        let e = load_str("[robot]\nbogus_key = 1\n").unwrap_err();
        assert_eq!(e.key, "bogus_key");
        assert!(e.reason.contains("unknown field"), "{}", e.reason);
        assert_eq!(load_str("[mapping.limits]\nv_max = 2.5\n").unwrap_err().key, "mapping.limits.v_max");
        assert_eq!(load_str("[mapping.limits]\nomega_max = 5.0\n").unwrap_err().key, "mapping.limits.omega_max");
        let e = load_str("[mapping.switching]\nd2 = 1.2\n").unwrap_err();
        assert_eq!(e.key, "mapping.switching.d2");
    }
}
