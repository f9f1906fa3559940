//! The paper's comparison cases (SPEC §6) as three independent switches, and the supervision
//! deadlines of the mapping loop.
//!
//! Buttons, in every case: the SECOND stylus button toggles the gripper (open ↔ closed). The
//! FIRST button toggles navigation ↔ manipulation in the manual-switching cases (S1, C1, C3)
//! and does nothing in the automatic ones (S2, C2, C4, C5), where ξ switches by itself.

use serde::{Deserialize, Serialize};
use shm_types::ConfigError;
use std::str::FromStr;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Switching {
    /// ξ from Eqs. (8)–(9)
    Automatic,
    /// ξ jumps between 0 and 1 on the first button
    Manual,
    /// ξ from the target's reach margin (case S3, beyond the paper; [`crate::xi::reach_aware_xi`])
    #[serde(rename = "reach_aware")]
    ReachAware,
}

impl Switching {
    /// ξ moves by itself (no mode button): Eqs. 8–9 or the reach-aware law.
    pub fn automatic(self) -> bool {
        self != Switching::Manual
    }
}

pub use crate::mapping::MappingKind;

/// `[mapping.case]`
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CaseConfig {
    pub switching: Switching,
    pub mapping: MappingKind,
    pub force_feedback: bool,
}

impl Default for CaseConfig {
    /// S2, the paper's method.
    fn default() -> Self {
        Case::S2.config()
    }
}

/// The named cases of the paper's evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Case {
    S1,
    S2,
    C1,
    C2,
    C3,
    C4,
    C5,
    /// beyond the paper: reach-aware switching, asymmetric mapping, force feedback
    S3,
}

impl Case {
    pub const ALL: [Case; 8] = [Case::S1, Case::S2, Case::C1, Case::C2, Case::C3, Case::C4, Case::C5, Case::S3];

    pub fn config(self) -> CaseConfig {
        use MappingKind::*;
        use Switching::*;
        let (switching, mapping, force_feedback) = match self {
            Case::S1 | Case::C1 => (Manual, Constant, false),
            Case::C2 => (Automatic, Asymmetric, false),
            Case::C3 => (Manual, Asymmetric, true),
            Case::C4 => (Automatic, Constant, true),
            Case::S2 | Case::C5 => (Automatic, Asymmetric, true),
            Case::S3 => (ReachAware, Asymmetric, true),
        };
        CaseConfig { switching, mapping, force_feedback }
    }

    pub fn name(self) -> &'static str {
        match self {
            Case::S1 => "S1",
            Case::S2 => "S2",
            Case::C1 => "C1",
            Case::C2 => "C2",
            Case::C3 => "C3",
            Case::C4 => "C4",
            Case::C5 => "C5",
            Case::S3 => "S3",
        }
    }

    /// S1 is C1 and S2 is C5 (the same configurations): the other name, if the case has one.
    pub fn alias(self) -> Option<Case> {
        [self.system(), self.c_name()].into_iter().find(|&c| c != self)
    }

    /// The name the paper's comparison uses: S1 or S2 where the case is one, else its C name.
    pub fn system(self) -> Case {
        match self {
            Case::C1 => Case::S1,
            Case::C5 => Case::S2,
            c => c,
        }
    }

    /// The name, then its alias in brackets: "S1 (C1)", "C5 (S2)", "C3".
    pub fn label(self) -> String {
        match self.alias() {
            Some(a) => format!("{} ({})", self.name(), a.name()),
            None => self.name().into(),
        }
    }

    /// The name the paper's table of cases uses: C1..C5 (S1 is C1, S2 is C5).
    pub fn c_name(self) -> Case {
        match self {
            Case::S1 => Case::C1,
            Case::S2 => Case::C5,
            c => c,
        }
    }

    /// The case a configuration is (its C name, or S3), if it is one: three of the eight
    /// combinations of the paper's switches are none of its cases.
    pub fn of(cfg: &CaseConfig) -> Option<Case> {
        [Case::C1, Case::C2, Case::C3, Case::C4, Case::C5, Case::S3].into_iter().find(|c| c.config() == *cfg)
    }
}

impl FromStr for Case {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Case::ALL
            .into_iter()
            .find(|c| c.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| format!("unknown case `{s}`: expected one of S1, S2, S3, C1, C2, C3, C4, C5"))
    }
}

/// `[mapping.supervision]`: how long an input may be silent before the loop holds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisionConfig {
    /// no valid stylus sample for this long → robot holds (η = 0, arm holds), force 0, ms
    pub stylus_stale_ms: f64,
    /// no valid robot feedback for this long → η = 0 and no robot-derived force, ms
    pub robot_stale_ms: f64,
    /// after a hold, references blend back to live values over this time, ms
    pub resume_ms: f64,
    /// robot feedback silent this long is a lost link: the arm holds too, and once the feedback
    /// is back the robot resumes only after the stylus passes through neutral, ms
    pub lost_link_ms: f64,
}

impl Default for SupervisionConfig {
    fn default() -> Self {
        Self { stylus_stale_ms: 20.0, robot_stale_ms: 200.0, resume_ms: 300.0, lost_link_ms: 1000.0 }
    }
}

impl SupervisionConfig {
    pub fn validate(&self, p: &str) -> Result<(), ConfigError> {
        for (k, v, lo, hi) in [
            ("stylus_stale_ms", self.stylus_stale_ms, 2.0, 1000.0),
            ("robot_stale_ms", self.robot_stale_ms, 20.0, 5000.0),
            ("resume_ms", self.resume_ms, 0.0, 10_000.0),
            ("lost_link_ms", self.lost_link_ms, 20.0, 60_000.0),
        ] {
            shm_types::within(format!("{p}.{k}"), v, lo, hi, "ms")?;
        }
        if self.lost_link_ms < self.robot_stale_ms {
            return Err(ConfigError::new(
                format!("{p}.lost_link_ms"),
                format!("{} ms is shorter than robot_stale_ms ({} ms)", self.lost_link_ms, self.robot_stale_ms),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn s1_is_c1_and_s2_is_c5_by_every_name() {
        assert_eq!(Case::C1.label(), "C1 (S1)");
        assert_eq!(Case::S2.label(), "S2 (C5)");
        assert_eq!(Case::C3.label(), "C3");
        for c in Case::ALL {
            assert_eq!(c.config(), c.system().config(), "{c:?}");
            assert_eq!(c.alias().map(|a| a.config()).unwrap_or(c.config()), c.config());
            assert_eq!(Case::of(&c.config()), Some(c.c_name()));
            assert_eq!(c.c_name().system(), c.system());
        }
        assert_eq!(Case::C5.system(), Case::S2);
        assert_eq!((Case::S3.label(), Case::S3.alias()), ("S3".to_string(), None));
        assert_eq!("s3".parse::<Case>(), Ok(Case::S3));
    }

    #[test]
    fn cases_follow_spec_section_6() {
        use MappingKind::*;
        use Switching::*;
        let c = |s, m, f| CaseConfig { switching: s, mapping: m, force_feedback: f };
        assert_eq!(Case::C1.config(), c(Manual, Constant, false));
        assert_eq!(Case::C2.config(), c(Automatic, Asymmetric, false));
        assert_eq!(Case::C3.config(), c(Manual, Asymmetric, true));
        assert_eq!(Case::C4.config(), c(Automatic, Constant, true));
        assert_eq!(Case::C5.config(), c(Automatic, Asymmetric, true));
        assert_eq!(Case::S1.config(), Case::C1.config());
        assert_eq!(Case::S2.config(), Case::C5.config());
        assert_eq!(CaseConfig::default(), Case::S2.config());
        assert_eq!("c3".parse::<Case>(), Ok(Case::C3));
        assert!("C9".parse::<Case>().unwrap_err().contains("expected one of"));
        assert_eq!(Case::of(&Case::S1.config()), Some(Case::C1));
        let custom = CaseConfig { switching: Switching::Manual, mapping: MappingKind::Asymmetric, force_feedback: false };
        assert_eq!(Case::of(&custom), None);
    }

    #[test]
    fn supervision_limits_name_the_key() {
        let s = SupervisionConfig { stylus_stale_ms: 0.5, ..Default::default() };
        let e = s.validate("mapping.supervision").unwrap_err();
        assert_eq!(e.key, "mapping.supervision.stylus_stale_ms");
        let s = SupervisionConfig { resume_ms: f64::NAN, ..Default::default() };
        assert_eq!(s.validate("m").unwrap_err().key, "m.resume_ms");
    }
}
