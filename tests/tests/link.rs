//! The link between the stations (`teleop-link`): two real bridges, each on its own iceoryx2
//! prefix as two hosts would be, joined through the user-space relay on 127.0.0.1.

use shm_types::ipc::{send, Inbox, Ipc};
use shm_types::{now_ns, MapperStatus, RobotCommand, RobotFeedback};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};
use teleop_tests::{bin, scratch_dir, unique_prefix, Proc};

/// A UDP port P with P + 1 free too (a bridge listens on both).
fn port_pair() -> u16 {
    loop {
        let a = UdpSocket::bind("127.0.0.1:0").unwrap();
        let p = a.local_addr().unwrap().port();
        if p < 65_000 && UdpSocket::bind(("127.0.0.1", p + 1)).is_ok() {
            return p;
        }
    }
}

fn certs(dir: &Path, operator_cn: &str) -> PathBuf {
    let out = dir.join(format!("certs-{operator_cn}"));
    let st = Command::new(bin("teleop-link")).args(["certs", "--out"]).arg(&out).args(["--operator-cn", operator_cn]).status().unwrap();
    assert!(st.success(), "teleop-link certs failed");
    out
}

/// A config for both stations: the robot listens on port `listen`, the operator dials `endpoint`.
/// `robot_admits` is the operator identity the robot's access rule admits.
fn config(dir: &Path, name: &str, key_prefix: &str, certs: &Path, operator_cn: &str, robot_admits: &str, (listen, endpoint): (u16, u16)) -> PathBuf {
    let c = |f: &str| certs.join(f).display().to_string();
    let text = format!(
        "[link]\nkey_prefix = \"{key_prefix}\"\nrobot_listen = \"127.0.0.1:{listen}\"\nrobot_endpoint = \"127.0.0.1:{endpoint}\"\nca = \"{}\"\n\
         [link.operator]\ncertificate = \"{}\"\nprivate_key = \"{}\"\ncommon_name = \"{operator_cn}\"\n\
         [link.robot]\ncertificate = \"{}\"\nprivate_key = \"{}\"\ncommon_name = \"robot\"\n",
        c("ca.pem"),
        c("operator.pem"),
        c("operator.key"),
        c("robot.pem"),
        c("robot.key"),
    );
    // the robot's own file admits `robot_admits` only
    let text = if robot_admits != operator_cn {
        text.replace(&format!("common_name = \"{operator_cn}\""), &format!("common_name = \"{robot_admits}\""))
    } else {
        text
    };
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn bridge(side: &str, cfg: &Path, prefix: &str, stats: &Path, extra: &[&str]) -> Proc {
    let mut args = vec!["bridge", "--side", side, "--config", cfg.to_str().unwrap(), "--prefix", prefix, "--stats-json", stats.to_str().unwrap()];
    args.extend_from_slice(extra);
    Proc::start("teleop-link", &args)
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap()
}

fn command(seq: u64, v: f64) -> RobotCommand {
    RobotCommand { seq, stamp_ns: now_ns(), status: MapperStatus::Running as u32, eta: [v, 0.1], q_s: [0.0, 0.3, 0.3], ..Default::default() }
}

/// A command seen on the robot's prefix: it, when the test saw it, when it was made.
type Seen = (RobotCommand, u64, u64);

/// Publishes commands on the operator's prefix at 1 kHz while watching the robot's prefix;
/// returns the commands seen on the robot's side, the delays seen, the last feedback seen.
fn drive(op: &Ipc, rb: &Ipc, secs: f64, feedback: bool) -> (Vec<Seen>, Vec<u64>, Option<RobotFeedback>) {
    let cmd_pub = op.publisher::<RobotCommand>(&op.names.robot_command()).unwrap();
    let mut cmd_in = Inbox::new(rb.subscriber::<RobotCommand>(&rb.names.robot_command()).unwrap());
    let fb_pub = rb.publisher::<RobotFeedback>(&rb.names.robot_feedback()).unwrap();
    let mut fb_in = Inbox::new(op.subscriber::<RobotFeedback>(&op.names.robot_feedback()).unwrap());
    let (mut seen, mut delays, mut fb_seen) = (Vec::new(), Vec::new(), None);
    let mut sent_at = std::collections::HashMap::new();
    // `secs` from the first command through (the link may take a few seconds to come up: a
    // handshake datagram lost costs Zenoh's open timeout), or `secs` + 20 s if none comes
    let mut end = Instant::now() + Duration::from_secs_f64(secs + 20.0);
    let mut seq = 0;
    while Instant::now() < end {
        seq += 1;
        let c = command(seq, 0.2 + (seq % 100) as f64 * 1e-3);
        sent_at.insert(seq, c.stamp_ns);
        send(&cmd_pub, c).unwrap();
        if feedback {
            send(&fb_pub, RobotFeedback { seq, stamp_ns: now_ns(), status: shm_types::driver_status::CONNECTED, d: 1.5, ..Default::default() }).unwrap();
        }
        let now = now_ns();
        if let Some(c) = cmd_in.poll(now) {
            // read after the poll: the sample may have been published after `now`
            let now = now_ns();
            let made = sent_at.get(&c.seq).copied().unwrap_or(0);
            delays.push(now - made);
            if seen.is_empty() {
                end = Instant::now() + Duration::from_secs_f64(secs);
            }
            seen.push((c, now, made));
        }
        if let Some(f) = fb_in.poll(now) {
            fb_seen = Some(f);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    (seen, delays, fb_seen)
}

#[test]
fn commands_and_feedback_cross_a_delayed_link_restamped_on_arrival_with_the_clocks_found() {
    let prefix = unique_prefix("link");
    let dir = scratch_dir(&prefix);
    let certs = certs(&dir, "operator");
    let (listen, relay) = (port_pair(), port_pair());
    let cfg = config(&dir, "link.toml", &prefix, &certs, "operator", "operator", (listen, relay));
    let (po, pr) = (format!("{prefix}o"), format!("{prefix}r"));
    let fwd = |a: u16, b: u16| format!("127.0.0.1:{a}=127.0.0.1:{b}");
    let relay_stats = dir.join("relay.json");
    let mut relay_p = Proc::start(
        "teleop-link",
        &[
            "relay",
            "--forward",
            &fwd(relay, listen),
            "--forward",
            &fwd(relay + 1, listen + 1),
            "--rtt-ms",
            "100",
            "--jitter-ms",
            "5",
            "--loss",
            "0.01",
            "--seconds",
            "60",
            "--stats-json",
            relay_stats.to_str().unwrap(),
        ],
    );
    let (rs, os) = (dir.join("robot.json"), dir.join("operator.json"));
    // the robot's host booted 5000 s before the operator's (ahead, not behind: a clock set
    // back past this host's boot would read 0, and CI machines are young)
    let mut robot = bridge("robot", &cfg, &pr, &rs, &["--clock-offset-ms", "5000000"]);
    let mut operator = bridge("operator", &cfg, &po, &os, &[]);
    let (op, rb) = (Ipc::open(&po, "link-test-op").unwrap(), Ipc::open(&pr, "link-test-rb").unwrap());
    let (seen, delays, fb) = drive(&op, &rb, 6.0, true);
    assert!(operator.stop().success() && robot.stop().success());
    relay_p.stop();

    assert!(seen.len() > 100, "commands reached the robot's prefix ({} seen)", seen.len());
    for (c, seen_at, made) in &seen {
        // stamped when it reached the robot's bridge: after the relay's 45 ms at least, and
        // before this test saw it (the machine's load only delays the second)
        assert!(
            c.stamp_ns >= made + 45_000_000 && c.stamp_ns <= *seen_at,
            "restamped with its arrival at the robot's bridge: made {made}, stamp {}, seen {seen_at} (ms after made: {:.1})",
            c.stamp_ns,
            (c.stamp_ns as f64 - *made as f64) * 1e-6
        );
        assert!((c.eta[0] - (0.2 + (c.seq % 100) as f64 * 1e-3)).abs() < 1e-12 && c.eta[1] == 0.1, "the command itself unchanged");
    }
    let mut d = delays.clone();
    d.sort_unstable();
    let median_ms = d[d.len() / 2] as f64 * 1e-6;
    assert!(median_ms >= 45.0, "one way through the relay takes its 50 ms ± 5 (median {median_ms:.1} ms)");
    assert_eq!(fb.map(|f| f.d), Some(1.5), "feedback reached the operator's prefix");

    let r = json(&rs);
    let o = json(&os);
    let off_r = r["clock_offset_ms"].as_f64().unwrap();
    let off_o = o["clock_offset_ms"].as_f64().unwrap();
    // each finds the other within half its best round trip (100 ms ± 10 of relay here, and what
    // a loaded machine adds to one way and not the other)
    assert!((off_r + 5_000_000.0).abs() < 50.0, "the robot's bridge finds the operator's clock 5000 s behind: {off_r} ms");
    assert!((off_o - 5_000_000.0).abs() < 50.0, "the operator's finds the robot's 5000 s ahead: {off_o} ms");
    let rtt = o["rtt_ms_p50"].as_f64().unwrap();
    assert!(rtt >= 95.0, "the probes' round trip includes the relay's 100 ms: {rtt}");
    let cmd = &r["inbound"][0];
    assert_eq!(cmd["channel"], "robot_command");
    let age = cmd["age_ms_p50"].as_f64().unwrap();
    assert!((45.0..5000.0).contains(&age), "the age on arrival is the one-way delay (and the wait for the 200 Hz slot), not 5000 s: {age} ms");
    assert_eq!(cmd["too_old"], 0);
    let rel = json(&relay_stats);
    let lost: u64 = rel.as_array().unwrap().iter().map(|p| p["up"]["lost"].as_u64().unwrap() + p["down"]["lost"].as_u64().unwrap()).sum();
    assert!(lost > 0, "the relay dropped datagrams (1 %): {rel}");
}

#[test]
fn a_peer_without_the_labs_certificate_or_identity_never_gets_a_command_to_the_robot() {
    let prefix = unique_prefix("linksec");
    let dir = scratch_dir(&prefix);
    let lab = certs(&dir, "operator");
    let foreign = certs(&dir, "intruder");
    let listen = port_pair();
    let robot_cfg = config(&dir, "robot.toml", &prefix, &lab, "operator", "operator", (listen, listen));
    let pr = format!("{prefix}r");
    let rs = dir.join("robot.json");
    let mut robot = bridge("robot", &robot_cfg, &pr, &rs, &[]);
    let rb = Ipc::open(&pr, "linksec-rb").unwrap();

    // 1. another CA's certificate: the TLS handshake fails, nothing connects
    // (the intruder's file points its CA at its own, so its own check passes)
    let po = format!("{prefix}o1");
    let cfg1 = config(&dir, "intruder1.toml", &prefix, &foreign, "intruder", "intruder", (listen, listen));
    let s1 = dir.join("intruder1.json");
    let mut intruder = bridge("operator", &cfg1, &po, &s1, &[]);
    let op = Ipc::open(&po, "linksec-op1").unwrap();
    let (seen, _, _) = drive(&op, &rb, 3.0, false);
    intruder.stop();
    assert!(seen.is_empty(), "a peer of another CA got {} commands through", seen.len());
    let s = json(&s1);
    assert_eq!(s["probes_answered"], 0, "it never even exchanged a probe");

    // 2. the lab's CA but an identity the access rule does not name (`mallory`, signed by the
    // lab's own CA), beside the admitted operator at the same time: only the operator's
    // commands reach the robot.
    let st = Command::new(bin("teleop-link")).args(["certs", "--out"]).arg(&lab).args(["--add", "mallory"]).status().unwrap();
    assert!(st.success());
    let mallory_cfg = config(&dir, "mallory.toml", &prefix, &lab, "operator", "operator", (listen, listen));
    let text = std::fs::read_to_string(&mallory_cfg)
        .unwrap()
        .replace("operator.pem", "mallory.pem")
        .replace("operator.key", "mallory.key")
        .replace("common_name = \"operator\"", "common_name = \"mallory\"");
    std::fs::write(&mallory_cfg, text).unwrap();
    let op_cfg = config(&dir, "op.toml", &prefix, &lab, "operator", "operator", (listen, listen));
    let (pm, pok) = (format!("{prefix}m"), format!("{prefix}k"));
    let (sm, sok) = (dir.join("mallory.json"), dir.join("op.json"));
    let mut mallory = bridge("operator", &mallory_cfg, &pm, &sm, &[]);
    let mut good = bridge("operator", &op_cfg, &pok, &sok, &[]);
    let (m_ipc, ok_ipc) = (Ipc::open(&pm, "linksec-m").unwrap(), Ipc::open(&pok, "linksec-k").unwrap());
    let m_pub = m_ipc.publisher::<RobotCommand>(&m_ipc.names.robot_command()).unwrap();
    let ok_pub = ok_ipc.publisher::<RobotCommand>(&ok_ipc.names.robot_command()).unwrap();
    let mut cmd_in = Inbox::new(rb.subscriber::<RobotCommand>(&rb.names.robot_command()).unwrap());
    let (mut from_operator, mut from_mallory) = (0, 0);
    // until 300 of the operator's have arrived (at most 40 s: a link comes up in seconds)
    let end = Instant::now() + Duration::from_secs(40);
    let mut seq = 0;
    while Instant::now() < end && from_operator < 300 {
        seq += 1;
        // mallory runs ahead in sequence and time, so the robot's gate alone would prefer hers
        send(&m_pub, RobotCommand { eta: [0.5, 0.9], seq: seq + 1_000_000, ..command(seq, 0.0) }).unwrap();
        send(&ok_pub, command(seq, 0.1)).unwrap();
        if let Some(c) = cmd_in.poll(now_ns()) {
            if c.eta[1] == 0.9 {
                from_mallory += 1;
            } else {
                from_operator += 1;
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    mallory.stop();
    good.stop();
    robot.stop();
    assert!(from_operator > 200, "the admitted operator's commands arrive ({from_operator})");
    assert_eq!(from_mallory, 0, "none of mallory's");
    let m = json(&sm);
    assert_eq!(m["probes_answered"], 0, "the rule lets mallory not even probe the robot's clock");
}

#[test]
fn a_missing_certificate_or_a_key_of_another_stops_the_bridge_at_start_naming_the_key() {
    let prefix = unique_prefix("linkcfg");
    let dir = scratch_dir(&prefix);
    let lab = certs(&dir, "operator");
    let cfg = config(&dir, "ok.toml", &prefix, &lab, "operator", "operator", (17000, 17000));
    let text = std::fs::read_to_string(&cfg).unwrap();
    let cases = [
        ("missing.toml", text.replace("operator.pem", "nowhere.pem"), "link.operator.certificate"),
        ("wrongkey.toml", text.replace("operator.key", "robot.key"), "link.operator.private_key"),
        ("wrongcn.toml", text.replace("common_name = \"operator\"", "common_name = \"someone\""), "link.operator.common_name"),
        ("noca.toml", text.replace("ca.pem", "robot.key"), "link.ca"),
        ("badrate.toml", text.replace("[link]\n", "[link]\ncommand_hz = -5.0\n"), "link.command_hz"),
    ];
    for (name, body, key) in cases {
        let p = dir.join(name);
        std::fs::write(&p, body).unwrap();
        let out = Command::new(bin("teleop-link")).args(["bridge", "--side", "operator", "--config"]).arg(&p).args(["--prefix", &prefix]).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(78), "{name}: exits as a configuration error: {err}");
        assert!(err.contains(&format!("`{key}`")), "{name}: the message names {key}: {err}");
    }
    // a test clock set back before this host booted would read 0 for good
    let out = Command::new(bin("teleop-link"))
        .args(["bridge", "--side", "operator", "--config"])
        .arg(&cfg)
        .args(["--prefix", &prefix, "--clock-offset-ms", "-1e12"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(78), "{err}");
    assert!(err.contains("--clock-offset-ms") && err.contains("before it booted"), "{err}");
}

/// The robot's station (robot-proxy on the simulator, its bridge), the relay, the operator's
/// bridge; the test drives the base forward through them at 0.2 m/s.
struct Remote {
    po: String,
    pr: String,
    relay_port: u16,
    listen: u16,
    proxy: Proc,
    robot: Proc,
    relay: Option<Proc>,
    operator: Proc,
}

impl Remote {
    fn start(tag: &str) -> Remote {
        let prefix = unique_prefix(tag);
        let dir = scratch_dir(&prefix);
        let certs = certs(&dir, "operator");
        let (listen, relay_port) = (port_pair(), port_pair());
        let cfg = config(&dir, "link.toml", &prefix, &certs, "operator", "operator", (listen, relay_port));
        let (po, pr) = (format!("{prefix}o"), format!("{prefix}r"));
        let proxy = Proc::start("robot-proxy", &["run", "--prefix", &pr, "--stats-json", dir.join("proxy.json").to_str().unwrap()]);
        let robot = bridge("robot", &cfg, &pr, &dir.join("robot.json"), &[]);
        let mut r = Remote { relay: None, operator: bridge("operator", &cfg, &po, &dir.join("operator.json"), &[]), po, pr, relay_port, listen, proxy, robot };
        r.start_relay();
        r
    }

    fn start_relay(&mut self) {
        let fwd = |a: u16, b: u16| format!("127.0.0.1:{a}=127.0.0.1:{b}");
        let (a, b) = (fwd(self.relay_port, self.listen), fwd(self.relay_port + 1, self.listen + 1));
        self.relay = Some(Proc::start("teleop-link", &["relay", "--forward", &a, "--forward", &b, "--rtt-ms", "40", "--jitter-ms", "2", "--seconds", "60"]));
    }
}

/// Drives the base forward at 0.2 m/s from the operator's prefix and watches its speed on the
/// robot's.
struct Driver {
    cmd: shm_types::ipc::Pub<RobotCommand>,
    fb: Inbox<RobotFeedback>,
    t0: Instant,
    seq: u64,
    /// (s since the start, forward speed m/s) as the robot's prefix reports it
    seen: Vec<(f64, f64)>,
    _ipc: (Ipc, Ipc),
}

impl Driver {
    fn new(r: &Remote) -> Driver {
        let (op, rb) = (Ipc::open(&r.po, "remote-op").unwrap(), Ipc::open(&r.pr, "remote-rb").unwrap());
        let cmd = op.publisher::<RobotCommand>(&op.names.robot_command()).unwrap();
        let fb = Inbox::new(rb.subscriber::<RobotFeedback>(&rb.names.robot_feedback()).unwrap());
        Driver { cmd, fb, t0: Instant::now(), seq: 0, seen: Vec::new(), _ipc: (op, rb) }
    }

    /// Drives for `secs`; returns the time it ended.
    fn drive(&mut self, secs: f64) -> f64 {
        let end = self.t0.elapsed().as_secs_f64() + secs;
        while self.t0.elapsed().as_secs_f64() < end {
            self.seq += 1;
            send(&self.cmd, RobotCommand { eta: [0.2, 0.0], ..command(self.seq, 0.2) }).unwrap();
            if let Some(f) = self.fb.poll(now_ns()) {
                self.seen.push((self.t0.elapsed().as_secs_f64(), f.base_velocity[0]));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        end
    }

    /// Drives until the base is seen going 0.15 m/s (the link up), at most 30 s.
    fn until_moving(&mut self) {
        let end = self.t0.elapsed().as_secs_f64() + 30.0;
        while self.t0.elapsed().as_secs_f64() < end && !self.seen.last().is_some_and(|(_, v)| *v > 0.15) {
            self.drive(0.1);
        }
        assert!(self.seen.last().is_some_and(|(_, v)| *v > 0.15), "the base never got going through the link");
    }

    /// The slowest and fastest forward speed seen within [a, b) s.
    fn speeds(&self, a: f64, b: f64) -> (f64, f64) {
        let w = self.seen.iter().filter(|(t, _)| *t >= a && *t < b).map(|x| x.1);
        w.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
    }
}

#[test]
fn the_robot_stops_when_the_link_dies_and_drives_again_when_it_is_back() {
    let mut r = Remote::start("linkdie");
    let mut d = Driver::new(&r);
    d.until_moving();
    let cut = d.drive(3.0);
    let mut relay = r.relay.take().unwrap();
    relay.signal(libc::SIGKILL);
    relay.wait_timeout(Duration::from_secs(2));
    let back = d.drive(3.0);
    r.start_relay();
    let end = d.drive(3.0);
    d.until_moving();
    let end = end.max(d.drive(1.0));
    let (lo, _) = d.speeds(cut - 2.0, cut);
    assert!(lo > 0.15, "driving at 0.2 m/s through the link before it died (slowest {lo})");
    let (_, hi) = d.speeds(cut + 0.6, back);
    assert!(hi < 0.02, "stopped within the deadman and the base's braking once the link died (fastest {hi})");
    let (_, hi) = d.speeds(end - 2.0, end);
    assert!(hi > 0.15, "driving again once the link is back (fastest {hi})");
    for p in [&mut r.operator, &mut r.robot, &mut r.proxy] {
        assert!(p.stop().success());
    }
}

#[test]
fn the_robot_stops_when_either_bridge_is_killed() {
    for victim in ["robot", "operator"] {
        let mut r = Remote::start("linkkill");
        let mut d = Driver::new(&r);
        d.until_moving();
        let cut = d.drive(3.0);
        let p = if victim == "robot" { &mut r.robot } else { &mut r.operator };
        p.signal(libc::SIGKILL);
        p.wait_timeout(Duration::from_secs(2));
        let end = d.drive(3.0);
        let (lo, _) = d.speeds(cut - 2.0, cut);
        assert!(lo > 0.15, "{victim}: driving before the kill (slowest {lo})");
        let (_, hi) = d.speeds(cut + 0.6, end);
        assert!(hi < 0.02, "{victim}'s bridge killed: the base stopped (fastest {hi})");
        assert!(r.proxy.stop().success());
    }
}

#[test]
fn the_demo_runs_the_two_stations_apart_over_a_delayed_lossy_link() {
    let dir = scratch_dir(&unique_prefix("linkdemo"));
    let summary = dir.join("summary.json");
    let extra: Vec<std::ffi::OsString> = ["--link", "zenoh", "--rtt-ms", "100", "--jitter-ms", "10", "--loss", "0.01"].iter().map(Into::into).collect();
    let refs: Vec<&std::ffi::OsStr> = extra.iter().map(|s| s.as_os_str()).collect();
    let s = teleop_tests::run_demo("S2", 25, &summary, &refs);
    let l = &s["link"];
    let rtt = l["rtt_ms_p50"].as_f64().unwrap();
    assert!((95.0..200.0).contains(&rtt), "the probes see the relay's 100 ms round trip: {rtt} ms ({l})");
    assert!(l["commands_received"].as_u64().unwrap() > 1000, "commands crossed: {l}");
    let lost = l["datagram_loss_up"].as_f64().unwrap();
    assert!(lost > 0.0 && lost < 0.05, "the relay dropped about 1 % each way: {lost}");
    let age = l["command_age_ms_p50"].as_f64().unwrap();
    assert!((45.0..300.0).contains(&age), "commands arrive about 50 ms old: {age}");
    for side in ["pace_operator", "pace_robot"] {
        let kb = l[side]["kbytes_per_s"].as_f64().unwrap();
        assert!(kb > 1.0, "{side}: the bridge's bytes per second are reported ({kb})");
    }
    // both stations' processes stopped cleanly, the bridges and the relay among them
    for p in ["robot-proxy", "teleopd", "haptic-driver", "link-robot", "link-operator", "relay"] {
        assert_eq!(s["processes"][p]["exit"], 0, "{p}: {s}");
    }
    assert!(s["services"]["robot_feedback"]["received"].as_u64().unwrap() > 500, "feedback reached teleopd: {s}");
    let how = l["how"].as_str().unwrap();
    if unsafe { libc::geteuid() } == 0 {
        assert!(how.contains("network namespaces"), "as root each station has a namespace of its own: {how}");
    }
}

/// The latency harness's link phase (`teleop-latency --phases link`), end to end: raw Zenoh
/// between the two sessions and the bridge pair are both timed, and each bridge sends as its
/// publisher notifies (the command and feedback events), not only at its slots. No wall-clock
/// bound: that is measured, in BENCHMARKS.md.
#[test]
fn the_latency_harness_times_the_bridge_pair_against_raw_zenoh() {
    let dir = scratch_dir(&unique_prefix("linklat"));
    let out = dir.join("latency.json");
    let st = Command::new(bin("teleop-latency"))
        .args(["--phases", "link", "--seconds", "2", "--warmup", "1", "--json"])
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(st.success(), "teleop-latency --phases link failed");
    let v = json(&out);
    assert_eq!(v["errors"], serde_json::json!({}), "{}", v["errors"]);
    let l = &v["link"];
    for k in ["raw_zenoh_us", "bridge_pair_us"] {
        let n = l[k]["n"].as_u64().unwrap();
        // 2 s at 100 Hz; a few may be lost on a loaded machine
        assert!(n > 150, "{k}: {n} round trips ({l})");
        assert!(l[k]["p50"].as_f64().unwrap() > 0.0, "{k}: {l}");
    }
    assert!(l["ratios"]["bridge_over_raw_p99"].as_f64().unwrap().is_finite(), "{l}");
    for side in ["operator", "robot"] {
        let w = &l["sender_wakes"][side];
        // each round trip's command (the feedback on the robot's side) wakes its bridge once
        assert!(w["by_event"].as_u64().unwrap() > 100, "{side}'s bridge woke by the event: {w}");
    }
    assert!(l["resources"]["robot bridge"]["peak_rss_mib"].as_f64().unwrap() > 1.0, "{l}");
}
