use serde::{Deserialize, Serialize};
use std::fmt;

/// The top-level sections of the one TOML file the three processes share. Each process reads
/// the sections it needs and rejects any top-level key not in this list.
pub const KNOWN_SECTIONS: &[&str] = &["ipc", "haptic", "mapping", "robot", "operator", "link"];

/// A configuration value that cannot be used, naming its key (`mapping.d1`) and why.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    pub key: String,
    pub reason: String,
}

impl ConfigError {
    pub fn new(key: impl Into<String>, reason: impl Into<String>) -> Self {
        Self { key: key.into(), reason: reason.into() }
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "config key `{}`: {}", self.key, self.reason)
    }
}

impl std::error::Error for ConfigError {}

/// `v` is a positive finite number.
pub fn positive(key: impl Into<String>, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(key, format!("must be a positive finite number (got {v})")))
    }
}

/// `v` is a finite number.
pub fn finite(key: impl Into<String>, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::new(key, format!("must be a finite number (got {v})")))
    }
}

/// `v` is finite and within `lo..=hi` (`unit` named after the range, if any).
pub fn within(key: impl Into<String>, v: f64, lo: f64, hi: f64, unit: &str) -> Result<(), ConfigError> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        let unit = if unit.is_empty() { String::new() } else { format!(" {unit}") };
        Err(ConfigError::new(key, format!("must be within {lo}..{hi}{unit} (got {v})")))
    }
}

/// `r` is [min, max] with finite min < max.
pub fn ordered(key: impl Into<String>, r: [f64; 2]) -> Result<(), ConfigError> {
    if r[0].is_finite() && r[1].is_finite() && r[0] < r[1] {
        Ok(())
    } else {
        Err(ConfigError::new(key, format!("must be [min, max] with finite min < max (got {r:?})")))
    }
}

/// `[ipc]`: where a stack's iceoryx2 services live.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IpcConfig {
    /// service-name prefix: two stacks (or two tests) with different prefixes never see each
    /// other's samples. Letters, digits, `_` and `-` only; it also names the iceoryx2 files.
    pub prefix: String,
    /// where iceoryx2 keeps its service and node files (empty: iceoryx2's default, /tmp/iceoryx2).
    /// The systemd units use a state directory owned by the service user.
    pub root_path: String,
}

impl Default for IpcConfig {
    fn default() -> Self {
        Self { prefix: "teleop".into(), root_path: String::new() }
    }
}

impl IpcConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        let p = &self.prefix;
        if p.is_empty() || p.len() > 48 {
            return Err(ConfigError::new("ipc.prefix", "must be 1 to 48 characters"));
        }
        if !p.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
            return Err(ConfigError::new("ipc.prefix", format!("`{p}` may only hold letters, digits, `_` and `-`")));
        }
        if !self.root_path.is_empty() && !self.root_path.starts_with('/') {
            return Err(ConfigError::new("ipc.root_path", "must be an absolute path (or empty for the default)"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn within_names_the_key_the_range_and_the_unit() {
        assert!(within("a.b", 2.0, 1.0, 3.0, "ms").is_ok());
        assert!(within("a.b", 3.0, 1.0, 3.0, "").is_ok(), "the bounds are inside");
        let e = within("a.b", 4.0, 1.0, 3.0, "ms").unwrap_err();
        assert_eq!((e.key.as_str(), e.reason.as_str()), ("a.b", "must be within 1..3 ms (got 4)"));
        let e = within("a.c", f64::NAN, 1.0, 3.0, "").unwrap_err();
        assert_eq!((e.key.as_str(), e.reason.as_str()), ("a.c", "must be within 1..3 (got NaN)"));
    }
}
