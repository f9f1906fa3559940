//! The Zenoh session of one station: QUIC only, mutual TLS with the lab's CA, no scouting,
//! and on the robot's side an access rule that admits only the operator's identity.
//!
//! Two QUIC links make one Zenoh transport (`max_links = 2`): a reliable stream on `port` for
//! declarations and the world, and unreliable datagrams on `port + 1` for the latest-value
//! channels, so that a lost command is superseded by the next instead of holding every later one
//! behind its retransmission (as one TCP or QUIC stream would, for a round trip each time).

use anyhow::{anyhow, Result};
use serde_json::json;
use teleop_link::channels::{Channel, Side};
use teleop_link::config::LinkConfig;

fn split(hp: &str) -> (String, u16) {
    let (h, p) = hp.rsplit_once(':').expect("validated host:port");
    (h.to_owned(), p.parse().expect("validated port"))
}

/// `quic/host:port` and `quic/host:port+1?rel=0`
pub fn endpoints(hp: &str) -> [String; 2] {
    let (h, p) = split(hp);
    let h = if h.contains(':') && !h.starts_with('[') { format!("[{h}]") } else { h };
    [format!("quic/{h}:{p}"), format!("quic/{h}:{}?rel=0", p.wrapping_add(1))]
}

/// The access rule of the robot's bridge: under "deny", only `operator_cn` may put commands and
/// its clock probes, subscribe to what the robot sends, and receive it.
pub fn robot_acl(cfg: &LinkConfig) -> serde_json::Value {
    let k = |c: Channel, s: Side| c.key(&cfg.key_prefix, s);
    let mut inbound = vec![k(Channel::RobotCommand, Side::Robot), k(Channel::Ping, Side::Operator), k(Channel::Pong, Side::Robot)];
    inbound.dedup();
    let mut outbound: Vec<String> = Channel::sent_by(Side::Robot).map(|c| k(c, Side::Robot)).collect();
    outbound.extend([k(Channel::Ping, Side::Robot), k(Channel::Pong, Side::Operator)]);
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": [
            { "id": "operator_puts", "permission": "allow", "flows": ["ingress"], "messages": ["put"], "key_exprs": inbound },
            { "id": "operator_subscribes", "permission": "allow", "flows": ["ingress", "egress"], "messages": ["declare_subscriber"], "key_exprs": [format!("{}/**", cfg.key_prefix)] },
            { "id": "to_operator", "permission": "allow", "flows": ["egress"], "messages": ["put"], "key_exprs": outbound },
        ],
        "subjects": [{ "id": "operator", "cert_common_names": [cfg.operator.common_name] }],
        "policies": [{ "rules": ["operator_puts", "operator_subscribes", "to_operator"], "subjects": ["operator"] }],
    })
}

/// The session's configuration for `side`; `connect` overrides where the operator connects (a
/// relay's address), `listen` where the robot listens.
pub fn config(cfg: &LinkConfig, side: Side) -> Result<zenoh::Config> {
    let s = cfg.station(side);
    let tls = json!({
        "root_ca_certificate": cfg.ca,
        "enable_mtls": true,
        "verify_name_on_connect": cfg.verify_name,
        "listen_certificate": s.certificate,
        "listen_private_key": s.private_key,
        "connect_certificate": s.certificate,
        "connect_private_key": s.private_key,
    });
    let mut c = json!({
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "transport": {
            "unicast": { "max_links": 2, "open_timeout": 3000, "accept_timeout": 3000 },
            "link": { "protocols": ["quic"], "tls": tls },
        },
        "adminspace": { "enabled": false },
    });
    match side {
        Side::Robot => {
            c["mode"] = json!("router");
            c["listen"] = json!({ "endpoints": endpoints(&cfg.robot_listen) });
            c["access_control"] = robot_acl(cfg);
        }
        Side::Operator => {
            c["mode"] = json!("client");
            // keep trying: the robot's station may come up later, or the link may be down
            // one transport over both links ("allOf"); a plain list would dial one of them only
            c["connect"] = json!({ "endpoints": [{ "strategy": "allOf", "locators": endpoints(&cfg.robot_endpoint) }], "timeout_ms": -1, "exit_on_failure": false,
                                   "retry": { "period_init_ms": 200, "period_max_ms": 1000, "period_increase_factor": 2 } });
        }
    }
    zenoh::Config::from_json5(&c.to_string()).map_err(|e| anyhow!("zenoh configuration: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_two_links_and_the_rule_name_what_they_should() {
        assert_eq!(endpoints("10.0.0.2:7447"), ["quic/10.0.0.2:7447".to_owned(), "quic/10.0.0.2:7448?rel=0".to_owned()]);
        assert_eq!(endpoints("::1:9000")[0], "quic/[::1]:9000");
        let acl = robot_acl(&LinkConfig::default());
        let puts = acl["rules"][0]["key_exprs"].as_array().unwrap();
        assert!(puts.iter().any(|k| k == "teleop/robot_command"));
        assert!(!puts.iter().any(|k| k == "teleop/robot_feedback"), "the operator cannot pose as the robot");
        for side in [Side::Operator, Side::Robot] {
            config(&LinkConfig::default(), side).unwrap();
        }
    }
}
