//! `[link]`: the two stations' bridges. One file can serve both (the demo's does): each bridge
//! reads the shared keys and its own station's table, `[link.operator]` or `[link.robot]`.
//! Every default is declared here once; `config/teleop.toml` documents each key.

use crate::channels::Side;
use shm_types::{positive, within, ConfigError};

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    /// the Zenoh key prefix of both bridges' channels (`<key_prefix>/robot_command`, …)
    pub key_prefix: String,
    /// where the robot's bridge listens (QUIC over UDP), host:port
    pub robot_listen: String,
    /// where the operator's bridge finds it, host:port (the robot's address, or a relay's)
    pub robot_endpoint: String,
    /// the newest command goes out at this rate, Hz
    pub command_hz: f64,
    /// the newest feedback goes out at this rate, Hz (the world as it comes)
    pub feedback_hz: f64,
    /// the newest laser scan, at most this often, Hz (for the view and the recordings: the
    /// robot's own guard reads every scan on its station)
    pub laser_hz: f64,
    /// the simulator's ground truth (what a camera would show the operator), Hz: a link with
    /// loss gets no more bandwidth than its congestion control allows, and the truth is most of it
    pub truth_hz: f64,
    /// pace the outbound channels to what the link carries (`teleop_link::pace`); off, each goes
    /// at its configured rate whatever the link does (to measure the difference)
    pub pace: bool,
    /// however the pacing slows a link, commands and feedback go at least this often, Hz (the
    /// robot's deadman and teleopd's staleness rule count from their arrivals)
    pub min_hz: f64,
    /// and the simulator's ground truth (what the operator sees) at least this often, Hz
    pub min_truth_hz: f64,
    /// a sample older than this on arrival is refused, ms
    pub max_age_ms: f64,
    /// clock probes per second during the run
    pub probe_hz: f64,
    /// the link counts as down when no probe was answered for this long, ms
    pub down_after_ms: f64,
    /// the lab's certificate authority, which signed both stations' certificates (PEM)
    pub ca: String,
    /// check that the robot's certificate names the host connected to (its subjectAltName)
    pub verify_name: bool,
    pub operator: StationConfig,
    pub robot: StationConfig,
}

/// One station's identity on the link.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StationConfig {
    /// its certificate (PEM), signed by `link.ca`
    pub certificate: String,
    /// the certificate's private key (PEM)
    pub private_key: String,
    /// the certificate's subject common name: the identity the other station's access rule
    /// admits (only `operator`'s may publish commands)
    pub common_name: String,
}

const DIR: &str = "/etc/teleop/link";

impl StationConfig {
    fn default_for(side: Side) -> Self {
        let n = side.name();
        Self { certificate: format!("{DIR}/{n}.pem"), private_key: format!("{DIR}/{n}.key"), common_name: n.into() }
    }
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self {
            key_prefix: "teleop".into(),
            robot_listen: "0.0.0.0:7447".into(),
            robot_endpoint: "127.0.0.1:7447".into(),
            command_hz: 200.0,
            feedback_hz: 200.0,
            truth_hz: 50.0,
            laser_hz: 10.0,
            pace: true,
            min_hz: 20.0,
            min_truth_hz: 10.0,
            max_age_ms: 1000.0,
            probe_hz: 10.0,
            down_after_ms: 1000.0,
            ca: format!("{DIR}/ca.pem"),
            verify_name: true,
            operator: StationConfig::default_for(Side::Operator),
            robot: StationConfig::default_for(Side::Robot),
        }
    }
}

fn host_port(key: &str, v: &str) -> Result<(), ConfigError> {
    let ok = v.rsplit_once(':').is_some_and(|(h, p)| !h.is_empty() && p.parse::<u16>().is_ok());
    if ok {
        Ok(())
    } else {
        Err(ConfigError::new(key, format!("must be host:port (got `{v}`)")))
    }
}

impl LinkConfig {
    pub fn station(&self, side: Side) -> &StationConfig {
        match side {
            Side::Operator => &self.operator,
            Side::Robot => &self.robot,
        }
    }

    /// The numbers and names; the files are the bridge's to check (it parses them).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let p = &self.key_prefix;
        if p.is_empty() || !p.chars().all(|c| c.is_ascii_alphanumeric() || "_-/".contains(c)) || p.starts_with('/') || p.ends_with('/') {
            return Err(ConfigError::new("link.key_prefix", format!("`{p}` must be letters, digits, `_`, `-` and inner `/`")));
        }
        host_port("link.robot_listen", &self.robot_listen)?;
        host_port("link.robot_endpoint", &self.robot_endpoint)?;
        within("link.command_hz", self.command_hz, 1.0, 1000.0, "Hz")?;
        within("link.feedback_hz", self.feedback_hz, 1.0, 1000.0, "Hz")?;
        within("link.truth_hz", self.truth_hz, 1.0, 1000.0, "Hz")?;
        within("link.laser_hz", self.laser_hz, 0.1, 1000.0, "Hz")?;
        within("link.min_hz", self.min_hz, 1.0, self.command_hz.min(self.feedback_hz), "Hz (and at most command_hz and feedback_hz)")?;
        within("link.min_truth_hz", self.min_truth_hz, 0.1, self.truth_hz, "Hz (and at most truth_hz)")?;
        within("link.max_age_ms", self.max_age_ms, 1.0, 10_000.0, "ms")?;
        within("link.probe_hz", self.probe_hz, 0.5, 100.0, "Hz")?;
        positive("link.down_after_ms", self.down_after_ms)?;
        for side in [Side::Operator, Side::Robot] {
            let s = self.station(side);
            let n = side.name();
            if s.common_name.is_empty() {
                return Err(ConfigError::new(format!("link.{n}.common_name"), "must not be empty"));
            }
            for (k, v) in [("certificate", &s.certificate), ("private_key", &s.private_key)] {
                if v.is_empty() {
                    return Err(ConfigError::new(format!("link.{n}.{k}"), "must name a PEM file"));
                }
            }
        }
        if self.operator.common_name == self.robot.common_name {
            return Err(ConfigError::new(
                "link.robot.common_name",
                "must differ from link.operator.common_name: the access rule tells the stations apart by it",
            ));
        }
        Ok(())
    }
}

/// `[link]` of the shared file (absent: the defaults), validated.
pub fn from_toml(text: &str) -> Result<LinkConfig, ConfigError> {
    #[derive(serde::Deserialize, Default)]
    struct File {
        #[serde(default)]
        link: LinkConfig,
    }
    let table: toml::Table = toml::from_str(text).map_err(|e| shm_types::process::toml_error(text, &e))?;
    let only_link: toml::Table = table.into_iter().filter(|(k, _)| k == "link").collect();
    let f: File = only_link.try_into().map_err(|e: toml::de::Error| {
        let msg = e.message().to_string();
        let key = msg.split('`').nth(1).map(|k| format!("link.{k}")).unwrap_or_else(|| "link".into());
        ConfigError::new(key, msg)
    })?;
    f.link.validate()?;
    Ok(f.link)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_bad_keys_are_named() {
        assert_eq!(from_toml("").unwrap(), LinkConfig::default());
        let e = from_toml("[link]\ncommand_hz = 0.0\n").unwrap_err();
        assert_eq!(e.key, "link.command_hz");
        let e = from_toml("[link]\nrobot_endpoint = \"nowhere\"\n").unwrap_err();
        assert_eq!(e.key, "link.robot_endpoint");
        let e = from_toml("[link]\nspeed = 3\n").unwrap_err();
        assert_eq!(e.key, "link.speed");
        let e = from_toml("[link.robot]\ncertificate = \"a\"\nprivate_key = \"b\"\ncommon_name = \"operator\"\n").unwrap_err();
        assert_eq!(e.key, "link.robot.common_name");
        let c = from_toml("[haptic]\nx = 1\n[link]\nmax_age_ms = 500.0\n").unwrap();
        assert_eq!(c.max_age_ms, 500.0);
    }
}
