//! `teleopd demo --link zenoh`: the two stations apart. The robot's station (robot-proxy and
//! its bridge) gets an iceoryx2 prefix of its own, as another host would have, and the operator's
//! (haptic-driver, teleopd, its bridge, the view) the demo's. Between the bridges runs the
//! user-space relay with the asked delay, jitter and loss. As root, each station also gets a
//! network namespace of its own, joined by a veth pair; the view stays in the host's, so that a
//! browser here can reach it.

use anyhow::{bail, Context, Result};
use serde_json::{json, Value};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::Command;
use teleop_link::model::LinkParams;

#[derive(Debug, Clone)]
pub struct LinkArgs {
    pub rtt_ms: f64,
    pub jitter_ms: f64,
    pub loss: f64,
    /// a network namespace per station when root (false: both on this host's loopback)
    pub netns: bool,
    /// the configuration's `[link]` (its rates and limits; the demo sets the addresses and
    /// makes the certificates)
    pub base: teleop_link::config::LinkConfig,
}

impl LinkArgs {
    pub fn params(&self) -> Result<LinkParams> {
        LinkParams::from_rtt_ms(self.rtt_ms, self.jitter_ms, self.loss).map_err(|e| anyhow::anyhow!("--rtt-ms/--jitter-ms/--loss: {e}"))
    }
}

/// Two namespaces and the veth pair between them; removed on drop.
pub struct Netns {
    pub names: [String; 2],
    /// the robot station's address on the veth
    pub robot_ip: String,
}

fn ip(args: &[&str]) -> Result<()> {
    let out = Command::new("ip").args(args).output().context("cannot run `ip` (iproute2)")?;
    if !out.status.success() {
        bail!("ip {}: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim());
    }
    Ok(())
}

impl Netns {
    /// `tag` keeps two demos apart (the demo's pid).
    pub fn create(tag: u32) -> Result<Self> {
        let (op, rb) = (format!("tlo{tag}"), format!("tlr{tag}"));
        let (va, vb) = (format!("tlo{tag}v"), format!("tlr{tag}v"));
        let net = format!("10.{}.{}", 200 + (tag / 250) % 50, tag % 250);
        let ns = Netns { names: [op.clone(), rb.clone()], robot_ip: format!("{net}.2") };
        ip(&["netns", "add", &op])?;
        ip(&["netns", "add", &rb])?;
        ip(&["link", "add", &va, "type", "veth", "peer", "name", &vb])?;
        ip(&["link", "set", &va, "netns", &op])?;
        ip(&["link", "set", &vb, "netns", &rb])?;
        for (n, v, a) in [(&op, &va, format!("{net}.1/30")), (&rb, &vb, format!("{net}.2/30"))] {
            ip(&["-n", n, "addr", "add", &a, "dev", v])?;
            ip(&["-n", n, "link", "set", v, "up"])?;
            ip(&["-n", n, "link", "set", "lo", "up"])?;
        }
        Ok(ns)
    }

    /// The command prefix that runs a program in station `i` (0 operator, 1 robot).
    pub fn wrap(&self, i: usize) -> Vec<String> {
        vec!["ip".into(), "netns".into(), "exec".into(), self.names[i].clone()]
    }
}

impl Drop for Netns {
    fn drop(&mut self) {
        for n in &self.names {
            let _ = Command::new("ip").args(["netns", "del", n]).output();
        }
    }
}

/// A UDP port P with P + 1 free too, on `host`.
fn port_pair(host: &str) -> Result<u16> {
    for _ in 0..100 {
        let a = UdpSocket::bind((host, 0))?;
        let p = a.local_addr()?.port();
        if p < 65_000 && UdpSocket::bind((host, p + 1)).is_ok() {
            return Ok(p);
        }
    }
    bail!("no two free UDP ports in a row on {host}")
}

/// Everything the stations and the relay are started with.
pub struct Plan {
    pub robot_prefix: String,
    pub netns: Option<Netns>,
    /// (name, wrapper, arguments of `teleop-link`, stats file)
    pub procs: Vec<(&'static str, Vec<String>, Vec<String>, PathBuf)>,
    pub how: String,
}

/// Certificates for this run, the bridges' `[link]`, the namespaces (as root, when asked).
pub fn prepare(link_bin: &Path, prefix: &str, dir: &Path, a: &LinkArgs, say: &mut dyn FnMut(&str)) -> Result<Plan> {
    let p = a.params()?;
    let netns = if a.netns && unsafe { libc::geteuid() } == 0 {
        match Netns::create(std::process::id()) {
            Ok(n) => Some(n),
            Err(e) => {
                say(&format!("demo: no network namespaces ({e:#}); both stations on this host's loopback"));
                None
            }
        }
    } else {
        None
    };
    let robot_host = netns.as_ref().map_or("127.0.0.1".to_string(), |n| n.robot_ip.clone());
    let certs = dir.join("certs");
    let _ = std::fs::remove_dir_all(&certs);
    let st = Command::new(link_bin)
        .args(["certs", "--out"])
        .arg(&certs)
        .args(["--robot-host", "127.0.0.1", "--robot-host", &robot_host])
        .output()
        .context("teleop-link certs")?;
    if !st.status.success() {
        bail!("teleop-link certs: {}", String::from_utf8_lossy(&st.stderr).trim());
    }
    // ports: the robot's on its own address (a fresh namespace has them all), the relay's here
    let robot_port = if netns.is_some() { 7447 } else { port_pair("127.0.0.1")? };
    let relay_port = port_pair("127.0.0.1")?;
    let c = |f: &str| certs.join(f).display().to_string();
    let mut link = a.base.clone();
    link.key_prefix = prefix.to_owned();
    link.robot_listen = format!("{robot_host}:{robot_port}");
    link.robot_endpoint = format!("127.0.0.1:{relay_port}");
    link.ca = c("ca.pem");
    link.verify_name = true;
    for (st, n) in [(&mut link.operator, "operator"), (&mut link.robot, "robot")] {
        st.certificate = c(&format!("{n}.pem"));
        st.private_key = c(&format!("{n}.key"));
        st.common_name = n.to_owned();
    }
    #[derive(serde::Serialize)]
    struct File<'a> {
        link: &'a teleop_link::config::LinkConfig,
    }
    let config = dir.join("link.toml");
    std::fs::write(&config, toml::to_string(&File { link: &link })?)?;
    let robot_prefix = format!("{prefix}r");
    let cfg = config.display().to_string();
    let wrap = |i: usize| netns.as_ref().map(|n| n.wrap(i)).unwrap_or_default();
    let stats = |n: &str| dir.join(format!("{n}.json"));
    let s = |x: &PathBuf| x.display().to_string();
    let fwd = |a: u16, b: u16| format!("127.0.0.1:{a}={robot_host}:{b}");
    let bridge = |side: &str, pfx: &str, st: &PathBuf| -> Vec<String> {
        ["bridge", "--side", side, "--config", &cfg, "--prefix", pfx, "--stats-json", &s(st), "--die-with-parent"].iter().map(|x| x.to_string()).collect()
    };
    let relay: Vec<String> = [
        "relay".to_string(),
        "--forward".into(),
        fwd(relay_port, robot_port),
        "--forward".into(),
        fwd(relay_port + 1, robot_port + 1),
        "--rtt-ms".into(),
        a.rtt_ms.to_string(),
        "--jitter-ms".into(),
        a.jitter_ms.to_string(),
        "--loss".into(),
        a.loss.to_string(),
        "--stats-json".into(),
        s(&stats("relay")),
        "--die-with-parent".into(),
    ]
    .into();
    let procs = vec![
        ("link-robot", wrap(1), bridge("robot", &robot_prefix, &stats("link-robot")), stats("link-robot")),
        ("relay", wrap(0), relay, stats("relay")),
        ("link-operator", wrap(0), bridge("operator", prefix, &stats("link-operator")), stats("link-operator")),
    ];
    let how = format!(
        "{} apart ({}), round trip +{} ms ± {} ms each way, {:.1} % lost each way",
        if netns.is_some() { "in two network namespaces" } else { "on this host's loopback" },
        netns.as_ref().map_or("no root, or --link-loopback".to_string(), |n| format!("{} and {}", n.names[0], n.names[1])),
        p.delay_ns as f64 * 2e-6,
        p.jitter_ns as f64 * 1e-6,
        p.loss * 100.0
    );
    Ok(Plan { robot_prefix, netns, procs, how })
}

/// The link's part of the summary, from the bridges' and the relay's statistics.
pub fn summary(operator: &Value, robot: &Value, relay: &Value, how: &str) -> Value {
    let stale = |v: &Value| -> u64 {
        v["inbound"].as_array().map_or(0, |a| a.iter().map(|c| c["too_old"].as_u64().unwrap_or(0) + c["stale_order"].as_u64().unwrap_or(0)).sum())
            + v["queue_full"].as_u64().unwrap_or(0)
    };
    let relayed = |dir: &str, k: &str| relay.as_array().map_or(0, |a| a.iter().map(|p| p[dir][k].as_u64().unwrap_or(0)).sum::<u64>());
    let share = |dir: &str| {
        let (l, n) = (relayed(dir, "lost"), relayed(dir, "passed") + relayed(dir, "lost"));
        if n > 0 {
            l as f64 / n as f64
        } else {
            0.0
        }
    };
    let pace = |v: &Value| {
        // what the bridge put onto the link, frames and their headers (not QUIC's or IP's)
        let bytes: u64 = v["outbound"].as_array().map_or(0, |a| a.iter().filter_map(|c| c["bytes"].as_u64()).sum());
        let secs = v["seconds"].as_f64().filter(|s| *s > 0.0);
        json!({ "scale_p50": v["pace_scale_p50"], "scale_min": v["pace_scale_min"], "queue_ms_p50": v["queue_ms_p50"],
                "queue_ms_p99": v["queue_ms_p99"], "decreases": v["pace_decreases"], "kbytes_per_s": secs.map(|s| bytes as f64 / s / 1e3) })
    };
    let fb = operator["inbound"].as_array().and_then(|a| a.iter().find(|c| c["channel"] == "robot_feedback")).cloned().unwrap_or(Value::Null);
    let cmd = robot["inbound"].as_array().and_then(|a| a.iter().find(|c| c["channel"] == "robot_command")).cloned().unwrap_or(Value::Null);
    json!({
        "how": how,
        "rtt_ms_p50": operator["rtt_ms_p50"],
        "rtt_ms_p99": operator["rtt_ms_p99"],
        "probe_loss": operator["probe_loss"],
        "datagram_loss_up": share("up"),
        "datagram_loss_down": share("down"),
        "clock_offset_ms": operator["clock_offset_ms"],
        "dropped_stale": stale(operator) + stale(robot),
        "commands_received": cmd["accepted"],
        "command_age_ms_p50": cmd["age_ms_p50"],
        "command_age_ms_p99": cmd["age_ms_p99"],
        "feedback_received": fb["accepted"],
        "feedback_age_ms_p50": fb["age_ms_p50"],
        "feedback_age_ms_p99": fb["age_ms_p99"],
        "down_events": operator["down_events"].as_u64().unwrap_or(0) + robot["down_events"].as_u64().unwrap_or(0),
        // each bridge's pacing (teleop_link::pace): its share of the configured rates, the queue
        // it built on the link
        "pace_operator": pace(operator),
        "pace_robot": pace(robot),
    })
}

/// The stations' configuration for a link of round trip `rtt_ms`: the staleness rules count from
/// arrivals, and over a lossy long link QUIC holds what it sends for up to a round trip after a
/// loss (its window has to reopen). So robot-proxy's deadman becomes at least 1.5 round trips and
/// 50 ms (1 s at most), teleopd's `robot_stale_ms` at least 1.5 round trips and 100 ms, and
/// `lost_link_ms` at least twice that; a longer one is kept. Written to `dir`, and what changed
/// is said.
pub fn station_config(path: Option<&Path>, rtt_ms: f64, dir: &Path, say: &mut dyn FnMut(&str)) -> Result<PathBuf> {
    let mut s = teleop_lab::stack::StackConfig::load(path, None).map_err(|e| anyhow::anyhow!("{e}"))?;
    let (r, sup) = (&mut s.robot, &mut s.mapping.supervision);
    let before = (r.deadman_ms, sup.robot_stale_ms, sup.lost_link_ms);
    // (robot-proxy's deadman is at most 1 s: a longer link gets that)
    r.deadman_ms = r.deadman_ms.max((1.5 * rtt_ms + 50.0).min(1000.0));
    sup.robot_stale_ms = sup.robot_stale_ms.max(1.5 * rtt_ms + 100.0);
    sup.lost_link_ms = sup.lost_link_ms.max(2.0 * sup.robot_stale_ms);
    let after = (r.deadman_ms, sup.robot_stale_ms, sup.lost_link_ms);
    if after != before {
        say(&format!(
            "demo: for a {rtt_ms} ms round trip: robot.deadman_ms {:.0}, mapping.supervision.robot_stale_ms {:.0}, lost_link_ms {:.0} (were {:.0}, {:.0}, {:.0})",
            after.0, after.1, after.2, before.0, before.1, before.2
        ));
    }
    let out = dir.join("stations.toml");
    std::fs::write(&out, toml::to_string(&s)?).with_context(|| format!("writing {}", out.display()))?;
    Ok(out)
}
