//! `[mapping]`: the parameters of the switching coefficients (SPEC §3), the hybrid mapping
//! (§4), the force feedback (§5) and the constant-scale baseline mapping (§6).
//!
//! ```toml
//! [mapping.switching]      # Eqs. (7)-(9)
//! x_max = 0.10             # m, normalisation half-range of x_m (choice: 0.10, calibrate per device)
//! y_max = 0.10             # m, normalisation half-range of y_m
//! d1 = 0.15                # m, safe (stop) distance
//! d2 = 0.35                # m, transition distance
//! k = 30.0                 # 1/m, steepness of ξ_h (choice)
//! n = 2                    # exponent of ỹ^(2n) in ξ_ω (choice)
//!
//! [mapping.gains]          # Eqs. (10)-(11), Table 2
//! k_v = 1.5                # 1/s,   v = ξ_v·k_v·x_m
//! k_omega = 1.0            # rad/(m·s), ω = ξ_ω·k_omega·y_m
//! k_r = 1.6                # r_s = ξ_r·k_r·r_m + t_r
//! k_h = 1.5                # h_s = ξ_h·k_h·h_m + t_h
//! t_r = 0.1                # m
//! t_h = 0.2                # m
//!
//! [mapping.limits]         # output clamps
//! v_max = 0.8              # m/s, |v| (youBot base nominal maximum)
//! omega_max = 1.0          # rad/s, |ω|
//! r_range = [0.0, 0.54]    # m, coarse box around the arm's reach (robot-proxy's IK clamps exactly)
//! h_range = [-0.1, 0.65]   # m
//!
//! [mapping.feedback]       # Eqs. (12)-(15)
//! k_b1 = 3.0               # N, repulsion at contact (corrected form)
//! k_b2 = 9.0               # 1/m², repulsion fall-off
//! k_s1 = 2.0               # N, attraction saturation
//! k_s2 = 10.0              # 1/m, attraction steepness
//! force_bound_n = 3.5      # N, bound on |F_e|
//! f_rep_form = "corrected" # or "printed" (Eq. 14 as printed, for comparison)
//!
//! [mapping.constant_scale] # baseline S1 / cases C1, C4
//! base_gain = 1.0          # 1/s and rad/(m·s): v = ξ_v·base_gain·x_m, ω = ξ_ω·base_gain·y_m
//! arm_scale = 1.0          # one scale on θ1, r and h
//! t_r = 0.23               # m, its own offset on r (the stylus neutral → r ≈ 0.45)
//! t_h = 0.04               # m, its own offset on h (the stylus neutral → h ≈ 0.05)
//! ```

use serde::{Deserialize, Serialize};
use shm_types::ConfigError;

use crate::xi::alpha_denominator;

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
    pub case: crate::cases::CaseConfig,
    /// `[mapping.supervision]`: input deadlines
    pub supervision: crate::cases::SupervisionConfig,
}

/// `[mapping.switching]`: normalisation (Eq. 7) and the switching coefficients (Eqs. 8–9).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SwitchingConfig {
    /// max(x_m) of Eq. (7), m. (choice) 0.10 m by default; calibrate per device.
    pub x_max: f64,
    /// max(y_m) of Eq. (7), m. (choice) 0.10 m by default.
    pub y_max: f64,
    /// d1: safe distance at which the base stops, m (paper: 0.15).
    pub d1: f64,
    /// d2: transition distance where navigation starts to give way to manipulation, m (paper: 0.35).
    pub d2: f64,
    /// k: steepness of ξ_h around λ = (d1 + d2)/2, 1/m. (choice) 30: the paper gives none.
    pub k: f64,
    /// n: ξ_ω uses ỹ^(2n). (choice) 2: the paper gives none.
    pub n: u32,
}

impl Default for SwitchingConfig {
    fn default() -> Self {
        Self { x_max: 0.10, y_max: 0.10, d1: 0.15, d2: 0.35, k: 30.0, n: 2 }
    }
}

/// `[mapping.gains]`: K_b = (k_v, k_ω) and the r, h parts of K_s and T_s (Table 2). The θ1 parts
/// k_θ1, T_θ1 are not configured: they follow from the device and robot joint ranges
/// (see [`crate::mapping::Mapping::new`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GainsConfig {
    pub k_v: f64,
    pub k_omega: f64,
    pub k_r: f64,
    pub k_h: f64,
    /// T_r, m: the arm's reach when ξ_r = 0 (carrying pose)
    pub t_r: f64,
    /// T_h, m: the arm's height when ξ_h = 0 (carrying pose)
    pub t_h: f64,
    /// (choice) map the waist range onto joint 1 mirrored (θm1_min → θs1_max): the Omni waist
    /// turns counter-clockwise for positive angles (stylus to the operator's left) while youBot
    /// joint 1 turns clockwise (its axis points down), so the mirrored map swings the arm the
    /// way the hand swings. `false` gives SPEC §4's literal min → min map.
    pub theta1_mirror: bool,
}

impl Default for GainsConfig {
    fn default() -> Self {
        Self { k_v: 1.5, k_omega: 1.0, k_r: 1.6, k_h: 1.5, t_r: 0.1, t_h: 0.2, theta1_mirror: true }
    }
}

/// `[mapping.limits]`: clamps on the mapped references. θ1 is clamped to the robot's joint-1
/// range given to the mapping; r and h to a coarse box (the robot-proxy's IK clamps to the
/// true reachable boundary).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    /// bound on |v|, m/s (youBot base nominal maximum 0.8 m/s)
    pub v_max: f64,
    /// bound on |ω|, rad/s
    pub omega_max: f64,
    /// [min, max] of r_s, m (a_1 + l_s2 + l_s3 + l_s4 ≈ 0.54 m is full stretch)
    pub r_range: [f64; 2],
    /// [min, max] of h_s, m (l_s1 + l_s2 + l_s3 + l_s4 ≈ 0.65 m is straight up)
    pub h_range: [f64; 2],
}

impl Default for LimitsConfig {
    fn default() -> Self {
        Self { v_max: 0.8, omega_max: 1.0, r_range: [0.0, 0.54], h_range: [-0.1, 0.65] }
    }
}

/// Which Eq. (14) to use for f_rep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FRepForm {
    /// (choice) −k_b1·(d/‖d‖)/(k_b2·‖d‖² + 1): grows monotonically to k_b1 at contact.
    Corrected,
    /// −k_b1·d/(k_b1·‖d‖² + 1) as printed: vanishes at d = 0, kept for comparison.
    Printed,
}

/// `[mapping.feedback]`: Eqs. (12)–(15). (choice) the gains: the paper gives none.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FeedbackConfig {
    /// k_b1, N
    pub k_b1: f64,
    /// k_b2, 1/m² (unused by the printed form, which has k_b1 in its place)
    pub k_b2: f64,
    /// k_s1, N
    pub k_s1: f64,
    /// k_s2, 1/m
    pub k_s2: f64,
    /// bound on |F_e|, N (paper: 3.5). The haptic driver clamps again to the device maximum.
    pub force_bound_n: f64,
    pub f_rep_form: FRepForm,
}

impl Default for FeedbackConfig {
    fn default() -> Self {
        Self {
            k_b1: 3.0,
            k_b2: 9.0,
            k_s1: 2.0,
            k_s2: 10.0,
            force_bound_n: 3.5,
            f_rep_form: FRepForm::Corrected,
        }
    }
}

/// `[mapping.constant_scale]`: the baseline "constant-scale position mapping" (SPEC §6), see
/// [`crate::mapping::ConstantScaleMapping`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConstantScaleConfig {
    /// one gain for x_m → v (1/s) and y_m → ω (rad/(m·s))
    pub base_gain: f64,
    /// one scale for θ1, r and h
    pub arm_scale: f64,
    /// T_r', T_h': the constant-scale mapping's own offsets on r and h, m. (choice) Not the
    /// asymmetric T_s = (0.1, 0.2): at scale 1 the Omni's ~0.3 m of height would then span
    /// h = 0.04..0.35 above the arm's base, above every table of the task. T_r' = 0.23 makes
    /// both mappings agree in r at the stylus's neutral point (r_m 0.2175 → r 0.4475, as
    /// 1.6·0.2175 + 0.1); T_h' = 0.04 puts the neutral (h_m 0.011) at h 0.05, the middle of the
    /// heights the task needs (tables 0.10–0.25 m), so the baseline can do the task at all.
    pub t_r: f64,
    pub t_h: f64,
}

impl Default for ConstantScaleConfig {
    fn default() -> Self {
        Self { base_gain: 1.0, arm_scale: 1.0, t_r: 0.23, t_h: 0.04 }
    }
}

fn positive(key: String, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(key, format!("must be a positive finite number (got {v})")))
    }
}

fn finite(key: String, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::new(key, format!("must be a finite number (got {v})")))
    }
}

fn range(key: String, r: [f64; 2]) -> Result<(), ConfigError> {
    if r[0].is_finite() && r[1].is_finite() && r[0] < r[1] {
        Ok(())
    } else {
        Err(ConfigError::new(key, format!("must be [min, max] with finite min < max (got {r:?})")))
    }
}

/// Largest accepted n: ỹ^(2n) is already a step at |ỹ| = 1 long before this.
pub const N_MAX: u32 = 100;

impl MappingConfig {
    /// Checks every rule; `key_prefix` is the section name (normally `"mapping"`). The lead adds
    /// the cross-check of `feedback.force_bound_n` against the device maximum.
    pub fn validate(&self, key_prefix: &str) -> Result<(), ConfigError> {
        self.switching.validate(&format!("{key_prefix}.switching"))?;
        self.gains.validate(&format!("{key_prefix}.gains"))?;
        self.limits.validate(&format!("{key_prefix}.limits"))?;
        // The carrying pose T_s must survive the clamp box, or ξ_s = 0 would not rest at T_s.
        let (g, l) = (&self.gains, &self.limits);
        if !(l.r_range[0] <= g.t_r && g.t_r <= l.r_range[1]) {
            return Err(ConfigError::new(
                format!("{key_prefix}.gains.t_r"),
                format!("must lie inside limits.r_range {:?} (the carrying pose)", l.r_range),
            ));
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
            return Err(ConfigError::new(
                format!("{key_prefix}.gains.t_h"),
                format!("must lie inside limits.h_range {:?} (the carrying pose)", l.h_range),
            ));
        }
        self.feedback.validate(&format!("{key_prefix}.feedback"))?;
        self.constant_scale.validate(&format!("{key_prefix}.constant_scale"))?;
        self.supervision.validate(&format!("{key_prefix}.supervision"))
    }
}

impl SwitchingConfig {
    pub fn validate(&self, p: &str) -> Result<(), ConfigError> {
        positive(format!("{p}.x_max"), self.x_max)?;
        positive(format!("{p}.y_max"), self.y_max)?;
        positive(format!("{p}.d1"), self.d1)?;
        positive(format!("{p}.d2"), self.d2)?;
        if self.d1 >= self.d2 {
            return Err(ConfigError::new(
                format!("{p}.d1"),
                format!("must be below d2 ({})", self.d2),
            ));
        }
        if let Some((x, den)) = alpha_denominator_min(self.d1, self.d2) {
            return Err(ConfigError::new(
                format!("{p}.d2"),
                format!(
                    "too large: α's denominator d1·(tanh(8.5·x̃ + 9) − d2·(x̃ + 1)/2) reaches \
                     {den:.4} at x̃ = {x:.3}, but must stay strictly positive for every x̃ in \
                     [−1, 1]; this needs d2 < tanh(17.5) ≈ 1 m"
                ),
            ));
        }
        positive(format!("{p}.k"), self.k)?;
        if self.n == 0 || self.n > N_MAX {
            return Err(ConfigError::new(
                format!("{p}.n"),
                format!("must be a positive integer, at most {N_MAX} (got {})", self.n),
            ));
        }
        Ok(())
    }
}

/// `None` when α's denominator is strictly positive on all of [−1, 1], else the x̃ where it is
/// smallest and its value. For d1 > 0 the bracket tanh(8.5x̃ + 9) − d2(x̃ + 1)/2 is concave on
/// [−1, 1] (tanh is concave for 8.5x̃ + 9 ≥ 0.5 > 0, the β term is linear), so its minimum is at
/// an endpoint: x̃ = −1 gives tanh(0.5) > 0 always, x̃ = 1 gives tanh(17.5) − d2. The endpoints
/// decide; a dense scan guards that argument against a future change of the formula.
fn alpha_denominator_min(d1: f64, d2: f64) -> Option<(f64, f64)> {
    const STEPS: usize = 2000;
    let mut worst = (-1.0, f64::INFINITY);
    for i in 0..=STEPS {
        let x = -1.0 + 2.0 * i as f64 / STEPS as f64;
        let den = alpha_denominator(d1, d2, x);
        if den.is_nan() || den < worst.1 {
            worst = (x, den);
        }
    }
    if worst.1.is_finite() && worst.1 > 0.0 {
        None
    } else {
        Some(worst)
    }
}

impl GainsConfig {
    pub fn validate(&self, p: &str) -> Result<(), ConfigError> {
        positive(format!("{p}.k_v"), self.k_v)?;
        positive(format!("{p}.k_omega"), self.k_omega)?;
        positive(format!("{p}.k_r"), self.k_r)?;
        positive(format!("{p}.k_h"), self.k_h)?;
        finite(format!("{p}.t_r"), self.t_r)?;
        finite(format!("{p}.t_h"), self.t_h)
    }
}

impl LimitsConfig {
    pub fn validate(&self, p: &str) -> Result<(), ConfigError> {
        positive(format!("{p}.v_max"), self.v_max)?;
        positive(format!("{p}.omega_max"), self.omega_max)?;
        range(format!("{p}.r_range"), self.r_range)?;
        range(format!("{p}.h_range"), self.h_range)
    }
}

impl FeedbackConfig {
    pub fn validate(&self, p: &str) -> Result<(), ConfigError> {
        positive(format!("{p}.k_b1"), self.k_b1)?;
        positive(format!("{p}.k_b2"), self.k_b2)?;
        positive(format!("{p}.k_s1"), self.k_s1)?;
        positive(format!("{p}.k_s2"), self.k_s2)?;
        positive(format!("{p}.force_bound_n"), self.force_bound_n)
    }
}

impl ConstantScaleConfig {
    pub fn validate(&self, p: &str) -> Result<(), ConfigError> {
        positive(format!("{p}.base_gain"), self.base_gain)?;
        positive(format!("{p}.arm_scale"), self.arm_scale)?;
        finite(format!("{p}.t_r"), self.t_r)?;
        finite(format!("{p}.t_h"), self.t_h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
        assert_eq!((s.x_max, s.y_max, s.d1, s.d2, s.k, s.n), (0.10, 0.10, 0.15, 0.35, 30.0, 2));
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
            assert_err(
                &c,
                "mapping.switching.d2",
                &["α's denominator", "strictly positive", "x̃ = 1.000"],
            );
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
    fn key_prefix_is_used() {
        let mut c = MappingConfig::default();
        c.switching.k = 0.0;
        assert_eq!(c.validate("profile.mapping").unwrap_err().key, "profile.mapping.switching.k");
    }
}
