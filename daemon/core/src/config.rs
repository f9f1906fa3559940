//! `[mapping]`: the parameters of the switching coefficients (SPEC §3, [`crate::xi`]), the
//! hybrid mapping (§4, [`crate::mapping`]), the force feedback (§5, [`crate::feedback`]), the
//! cases (§6, [`crate::cases`]) and the supervision of the mapping loop; and what teleopd reads
//! of the stack's file as a whole. Each parameter's default is declared once, beside its
//! equation; `config/teleop.toml` documents them all and a test holds it to these defaults.

use serde::{Deserialize, Serialize};
use shm_types::{process, ConfigError, IpcConfig};
use std::path::Path;

use crate::cases::{CaseConfig, MappingKind, SupervisionConfig};
use crate::devices::DeviceRanges;
use crate::feedback::FeedbackConfig;
use crate::mapping::{ConstantScaleConfig, GainsConfig, LimitsConfig, Mapping};
use crate::xi::SwitchingConfig;

/// All of `[mapping]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct MappingConfig {
    pub switching: SwitchingConfig,
    pub gains: GainsConfig,
    pub limits: LimitsConfig,
    pub feedback: FeedbackConfig,
    pub constant_scale: ConstantScaleConfig,
    /// `[mapping.case]`: which of the paper's cases runs (default S2)
    pub case: CaseConfig,
    /// `[mapping.supervision]`: input deadlines
    pub supervision: SupervisionConfig,
    /// `[mapping.reach_aware]`: case S3's switching law
    pub reach_aware: crate::xi::ReachAwareConfig,
    /// `[mapping.realtime]`: how teleopd's loop thread is scheduled
    pub realtime: RealtimeConfig,
}

/// `[mapping.realtime]`: teleopd wakes on every stylus sample and the haptic tick may be waiting
/// for its answer (`haptic.answer_wait_us`), so its loop thread runs under SCHED_FIFO, below
/// the haptic loop: a busy machine then cannot delay the answer behind ordinary work.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeConfig {
    /// SCHED_FIFO priority of the loop thread (0: normal scheduling); keep it below
    /// `haptic.rt_priority`. Without the right to it teleopd warns and runs at normal priority.
    pub rt_priority: i32,
    /// pin the loop thread to this CPU (-1: no pinning)
    pub cpu: i32,
}

impl Default for RealtimeConfig {
    fn default() -> Self {
        Self { rt_priority: 70, cpu: -1 }
    }
}

impl RealtimeConfig {
    pub fn validate(&self, p: &str) -> Result<(), ConfigError> {
        if !(0..=98).contains(&self.rt_priority) {
            return Err(ConfigError::new(format!("{p}.rt_priority"), "a SCHED_FIFO priority 1..98, or 0 for normal scheduling"));
        }
        if self.cpu < -1 {
            return Err(ConfigError::new(format!("{p}.cpu"), "a CPU index, or -1 for no pinning"));
        }
        Ok(())
    }
}

impl MappingConfig {
    /// Checks every rule; `key_prefix` is the section name (normally `"mapping"`). The checks
    /// against the devices are [`TeleopdConfig::validate`]'s.
    pub fn validate(&self, key_prefix: &str) -> Result<(), ConfigError> {
        self.switching.validate(&format!("{key_prefix}.switching"))?;
        self.gains.validate(&format!("{key_prefix}.gains"))?;
        self.limits.validate(&format!("{key_prefix}.limits"))?;
        // The carrying pose T_s must survive the clamp box, or ξ_s = 0 would not rest at T_s.
        let (g, l) = (&self.gains, &self.limits);
        if !(l.r_range[0] <= g.t_r && g.t_r <= l.r_range[1]) {
            return Err(ConfigError::new(format!("{key_prefix}.gains.t_r"), format!("must lie inside limits.r_range {:?} (the carrying pose)", l.r_range)));
        }
        let c = &self.constant_scale;
        for (k, v, r) in [("t_r", c.t_r, l.r_range), ("t_h", c.t_h, l.h_range)] {
            if !(r[0] <= v && v <= r[1]) {
                return Err(ConfigError::new(
                    format!("{key_prefix}.constant_scale.{k}"),
                    format!("must lie inside limits.{}_range {r:?} (the constant-scale carrying pose)", &k[2..]),
                ));
            }
        }
        if !(l.h_range[0] <= g.t_h && g.t_h <= l.h_range[1]) {
            return Err(ConfigError::new(format!("{key_prefix}.gains.t_h"), format!("must lie inside limits.h_range {:?} (the carrying pose)", l.h_range)));
        }
        self.feedback.validate(&format!("{key_prefix}.feedback"))?;
        self.constant_scale.validate(&format!("{key_prefix}.constant_scale"))?;
        self.supervision.validate(&format!("{key_prefix}.supervision"))?;
        self.reach_aware.validate(&format!("{key_prefix}.reach_aware"), &self.switching)?;
        self.realtime.validate(&format!("{key_prefix}.realtime"))
    }

    /// The mapping the case selects, sized by the devices' ranges. Validates first (keys under
    /// `mapping.`).
    pub fn mapping(&self, devices: &DeviceRanges) -> Result<Mapping, ConfigError> {
        self.validate("mapping")?;
        let (m, s) = (devices.theta_m1, devices.theta_s1);
        match self.case.mapping {
            MappingKind::Asymmetric => Mapping::asymmetric(&self.gains, &self.limits, m, s),
            MappingKind::Constant => Mapping::constant_scale(&self.constant_scale, &self.gains, &self.limits, m, s),
        }
    }
}

/// Everything teleopd reads of the stack's file: `[ipc]`, `[mapping]`, and the device ranges
/// from the peers' sections ([`DeviceRanges`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TeleopdConfig {
    pub ipc: IpcConfig,
    pub mapping: MappingConfig,
    pub devices: DeviceRanges,
}

/// The sections of the file teleopd reads typed; the peers' sections are read for their device
/// ranges only (their owners check them whole).
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
struct FileView {
    ipc: IpcConfig,
    mapping: MappingConfig,
    haptic: serde::de::IgnoredAny,
    robot: serde::de::IgnoredAny,
    operator: serde::de::IgnoredAny,
    link: serde::de::IgnoredAny,
}

impl TeleopdConfig {
    /// Reads and validates the file (None: built-in defaults); `prefix` overrides `ipc.prefix`.
    pub fn load(path: Option<&Path>, prefix: Option<&str>) -> Result<Self, ConfigError> {
        let text = process::read_config_text(path)?;
        let mut cfg = Self::from_toml_str(&text)?;
        if let Some(p) = prefix {
            cfg.ipc.prefix = p.to_owned();
        }
        cfg.validate()?;
        Ok(cfg)
    }

    /// The configuration a file's text gives (not validated).
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let view: FileView = toml::from_str(text).map_err(|e| process::toml_error(text, &e))?;
        let table: toml::Table = toml::from_str(text).map_err(|e| process::toml_error(text, &e))?;
        Ok(Self { ipc: view.ipc, mapping: view.mapping, devices: DeviceRanges::from_file(&table)? })
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        self.ipc.validate()?;
        self.mapping.validate("mapping")?;
        self.devices.validate()?;
        let bound = self.mapping.feedback.force_bound_n;
        let device = self.devices.render_max_force_n;
        if bound > device {
            return Err(ConfigError::new(
                "mapping.feedback.force_bound_n",
                format!("{bound} N is above the device maximum haptic.render.max_force_n = {device} N"),
            ));
        }
        // The mapper's clamps must fit the sample's own bounds, or every command would be
        // rejected downstream as out of range.
        let l = &self.mapping.limits;
        if l.v_max > shm_types::RobotCommand::MAX_V {
            return Err(ConfigError::new(
                "mapping.limits.v_max",
                format!("{} m/s is above what a robot command may carry ({} m/s)", l.v_max, shm_types::RobotCommand::MAX_V),
            ));
        }
        if l.omega_max > shm_types::RobotCommand::MAX_OMEGA {
            return Err(ConfigError::new(
                "mapping.limits.omega_max",
                format!("{} rad/s is above what a robot command may carry ({} rad/s)", l.omega_max, shm_types::RobotCommand::MAX_OMEGA),
            ));
        }
        self.case_mapping().map(|_| ())
    }

    /// The mapping this configuration's case selects.
    pub fn case_mapping(&self) -> Result<Mapping, ConfigError> {
        self.mapping.mapping(&self.devices)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::feedback::FRepForm;
    use crate::xi::{alpha_denominator, N_MAX};

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct File {
        #[serde(default)]
        mapping: MappingConfig,
    }

    fn err(cfg: &MappingConfig) -> ConfigError {
        cfg.validate("mapping").expect_err("must be rejected")
    }

    fn assert_err(cfg: &MappingConfig, key: &str, words: &[&str]) {
        let e = err(cfg);
        assert_eq!(e.key, key, "{e}");
        for w in words {
            assert!(e.reason.contains(w), "reason `{}` lacks `{w}`", e.reason);
        }
    }

    #[test]
    fn defaults_are_spec_values_and_valid() {
        let c = MappingConfig::default();
        c.validate("mapping").unwrap();
        let s = &c.switching;
        // x_max, y_max fit the default Omni's reach (issue 14); the rest are SPEC's
        assert_eq!((s.x_max, s.y_max, s.d1, s.d2, s.k, s.n), (0.0441, 0.1385, 0.15, 0.35, 30.0, 2));
        let g = &c.gains;
        assert_eq!((g.k_v, g.k_omega, g.k_r, g.k_h, g.t_r, g.t_h), (1.5, 1.0, 1.6, 1.5, 0.1, 0.2));
        let f = &c.feedback;
        assert_eq!((f.k_b1, f.k_b2, f.k_s1, f.k_s2, f.force_bound_n), (3.0, 9.0, 2.0, 10.0, 3.5));
        assert_eq!(f.f_rep_form, FRepForm::Corrected);
    }

    #[test]
    fn empty_and_partial_toml_fill_in_defaults() {
        let f: File = toml::from_str("").unwrap();
        assert_eq!(f.mapping, MappingConfig::default());
        let f: File = toml::from_str(
            "[mapping.switching]\nd2 = 0.4\n[mapping.feedback]\nf_rep_form = \"printed\"\n\
             [mapping.limits]\nr_range = [0.05, 0.5]\n",
        )
        .unwrap();
        assert_eq!(f.mapping.switching.d2, 0.4);
        assert_eq!(f.mapping.switching.d1, 0.15);
        assert_eq!(f.mapping.feedback.f_rep_form, FRepForm::Printed);
        assert_eq!(f.mapping.limits.r_range, [0.05, 0.5]);
        f.mapping.validate("mapping").unwrap();
    }

    #[test]
    fn defaults_round_trip_through_toml() {
        let text = toml::to_string(&MappingConfig::default()).unwrap();
        let back: MappingConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, MappingConfig::default());
    }

    #[test]
    fn unknown_keys_are_rejected_at_every_level() {
        for text in [
            "[mapping]\nd1 = 0.1\n",
            "[mapping.switching]\nd3 = 0.1\n",
            "[mapping.gains]\nk_theta1 = 2.0\n",
            "[mapping.limits]\nv_min = 0.0\n",
            "[mapping.feedback]\nk_b3 = 1.0\n",
            "[mapping.constant_scale]\nscale = 1.0\n",
            "[mapping.other]\n",
        ] {
            let e = toml::from_str::<File>(text).expect_err(text).to_string();
            assert!(e.contains("unknown field"), "{text}: {e}");
        }
    }

    #[test]
    fn bad_types_and_forms_are_rejected_by_serde() {
        for text in [
            "[mapping.switching]\nn = 1.5\n",
            "[mapping.switching]\nn = -1\n",
            "[mapping.feedback]\nf_rep_form = \"paper\"\n",
            "[mapping.limits]\nr_range = [0.1]\n",
        ] {
            assert!(toml::from_str::<File>(text).is_err(), "{text}");
        }
    }

    #[test]
    fn d1_must_be_positive() {
        let mut c = MappingConfig::default();
        c.switching.d1 = 0.0;
        assert_err(&c, "mapping.switching.d1", &["positive"]);
        c.switching.d1 = f64::NAN;
        assert_err(&c, "mapping.switching.d1", &["positive"]);
    }

    #[test]
    fn d2_must_be_positive() {
        let mut c = MappingConfig::default();
        c.switching.d2 = -0.35;
        assert_err(&c, "mapping.switching.d2", &["positive"]);
    }

    #[test]
    fn d1_must_be_below_d2() {
        let mut c = MappingConfig::default();
        c.switching.d1 = 0.35;
        assert_err(&c, "mapping.switching.d1", &["must be below d2 (0.35)"]);
        c.switching.d1 = 0.5;
        assert_err(&c, "mapping.switching.d1", &["must be below d2"]);
    }

    #[test]
    fn large_d2_is_rejected_for_alpha_denominator() {
        let mut c = MappingConfig::default();
        for d2 in [1.0, 1.2, 3.0] {
            c.switching.d2 = d2;
            assert_err(&c, "mapping.switching.d2", &["α's denominator", "strictly positive", "x̃ = 1.000"]);
        }
        // just below the analytic limit tanh(17.5) it is accepted
        c.switching.d2 = 0.99;
        c.validate("mapping").unwrap();
    }

    #[test]
    fn alpha_denominator_minimum_is_at_an_endpoint() {
        // the concavity argument in alpha_denominator_min, checked numerically
        for d2 in [0.2, 0.35, 0.7, 0.95] {
            let ends = alpha_denominator(0.15, d2, -1.0).min(alpha_denominator(0.15, d2, 1.0));
            for i in 0..=1000 {
                let x = -1.0 + i as f64 / 500.0;
                assert!(alpha_denominator(0.15, d2, x) >= ends - 1e-15);
            }
        }
    }

    #[test]
    fn x_max_and_y_max_must_be_positive() {
        let mut c = MappingConfig::default();
        c.switching.x_max = 0.0;
        assert_err(&c, "mapping.switching.x_max", &["positive"]);
        let mut c = MappingConfig::default();
        c.switching.y_max = f64::INFINITY;
        assert_err(&c, "mapping.switching.y_max", &["positive finite"]);
    }

    #[test]
    fn k_must_be_positive() {
        let mut c = MappingConfig::default();
        c.switching.k = -30.0;
        assert_err(&c, "mapping.switching.k", &["positive"]);
    }

    #[test]
    fn n_must_be_a_positive_integer() {
        let mut c = MappingConfig::default();
        c.switching.n = 0;
        assert_err(&c, "mapping.switching.n", &["positive integer", "got 0"]);
        c.switching.n = N_MAX + 1;
        assert_err(&c, "mapping.switching.n", &["at most 100"]);
    }

    #[test]
    fn gains_must_be_positive() {
        for (key, set) in [
            ("k_v", (|g: &mut GainsConfig| g.k_v = 0.0) as fn(&mut GainsConfig)),
            ("k_omega", |g| g.k_omega = -1.0),
            ("k_r", |g| g.k_r = f64::NAN),
            ("k_h", |g| g.k_h = 0.0),
        ] {
            let mut c = MappingConfig::default();
            set(&mut c.gains);
            assert_err(&c, &format!("mapping.gains.{key}"), &["positive"]);
        }
    }

    #[test]
    fn offsets_must_be_finite_and_inside_the_clamp_box() {
        let mut c = MappingConfig::default();
        c.gains.t_r = f64::NAN;
        assert_err(&c, "mapping.gains.t_r", &["finite"]);
        let mut c = MappingConfig::default();
        c.gains.t_h = f64::NEG_INFINITY;
        assert_err(&c, "mapping.gains.t_h", &["finite"]);
        let mut c = MappingConfig::default();
        c.gains.t_r = 0.6;
        assert_err(&c, "mapping.gains.t_r", &["inside limits.r_range", "carrying pose"]);
        let mut c = MappingConfig::default();
        c.gains.t_h = -0.2;
        assert_err(&c, "mapping.gains.t_h", &["inside limits.h_range"]);
    }

    #[test]
    fn velocity_limits_must_be_positive() {
        let mut c = MappingConfig::default();
        c.limits.v_max = 0.0;
        assert_err(&c, "mapping.limits.v_max", &["positive"]);
        let mut c = MappingConfig::default();
        c.limits.omega_max = -1.0;
        assert_err(&c, "mapping.limits.omega_max", &["positive"]);
    }

    #[test]
    fn arm_ranges_must_be_ordered_and_finite() {
        let mut c = MappingConfig::default();
        c.limits.r_range = [0.5, 0.1];
        assert_err(&c, "mapping.limits.r_range", &["min < max"]);
        let mut c = MappingConfig::default();
        c.limits.h_range = [f64::NAN, 0.6];
        assert_err(&c, "mapping.limits.h_range", &["finite min < max"]);
    }

    #[test]
    fn feedback_gains_must_be_positive() {
        for (key, set) in [
            ("k_b1", (|f: &mut FeedbackConfig| f.k_b1 = 0.0) as fn(&mut FeedbackConfig)),
            ("k_b2", |f| f.k_b2 = -9.0),
            ("k_s1", |f| f.k_s1 = f64::NAN),
            ("k_s2", |f| f.k_s2 = 0.0),
        ] {
            let mut c = MappingConfig::default();
            set(&mut c.feedback);
            assert_err(&c, &format!("mapping.feedback.{key}"), &["positive"]);
        }
    }

    #[test]
    fn force_bound_must_be_positive() {
        let mut c = MappingConfig::default();
        c.feedback.force_bound_n = 0.0;
        assert_err(&c, "mapping.feedback.force_bound_n", &["positive", "got 0"]);
    }

    #[test]
    fn constant_scale_gains_must_be_positive() {
        let mut c = MappingConfig::default();
        c.constant_scale.base_gain = 0.0;
        assert_err(&c, "mapping.constant_scale.base_gain", &["positive"]);
        let mut c = MappingConfig::default();
        c.constant_scale.arm_scale = -1.0;
        assert_err(&c, "mapping.constant_scale.arm_scale", &["positive"]);
        let mut c = MappingConfig::default();
        c.constant_scale.t_h = 0.9;
        assert_err(&c, "mapping.constant_scale.t_h", &["h_range"]);
    }

    #[test]
    fn the_mapping_is_built_from_a_valid_configuration_only() {
        let mut c = MappingConfig::default();
        c.switching.d2 = 2.0;
        assert_eq!(c.mapping(&DeviceRanges::DEFAULT).unwrap_err().key, "mapping.switching.d2");
        let mut c = MappingConfig::default();
        assert_eq!(c.mapping(&DeviceRanges::DEFAULT).unwrap().kind(), MappingKind::Asymmetric);
        c.case.mapping = MappingKind::Constant;
        assert_eq!(c.mapping(&DeviceRanges::DEFAULT).unwrap().kind(), MappingKind::Constant);
    }

    #[test]
    fn key_prefix_is_used() {
        let mut c = MappingConfig::default();
        c.switching.k = 0.0;
        assert_eq!(c.validate("profile.mapping").unwrap_err().key, "profile.mapping.switching.k");
    }
}
