//! systemd integration: the unit files verify, the install script stages everything, and each
//! process speaks systemd's notify protocol (READY, WATCHDOG while its loop runs, STOPPING).

use std::os::unix::net::UnixDatagram;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use teleop_tests::{bin, bin_dir, repo, unique_prefix, Proc};

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("teleop-sd-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn assert_has(unit: &str, text: &str, needles: &[&str]) {
    for needle in needles {
        assert!(text.contains(needle), "{unit} lacks `{needle}`");
    }
}

#[test]
fn units_verify_and_carry_the_required_settings() {
    let dir = tmp("units");
    let units = [
        "teleop.target",
        "teleop-haptic.service",
        "teleop-mapping.service",
        "teleop-robot.service",
        "teleop-guard.service",
        "teleop-view.service",
        "teleop-link@.service",
    ];
    for u in units {
        let text = std::fs::read_to_string(repo().join("systemd").join(u)).unwrap();
        if u.ends_with(".service") {
            // every service: notify with a watchdog, unprivileged user, no restart on a bad config
            assert_has(u, &text, &["Type=notify", "WatchdogSec=", "User=teleop", "Group=teleop", "RestartPreventExitStatus=78"]);
        }
        if u == "teleop-link@.service" {
            // a bridge per station, the instance names the side; no real-time privilege
            assert_has(
                u,
                &text,
                &["Restart=on-failure", "RemoveIPC=no", "ExecStart=/usr/local/bin/teleop-link bridge --side %i --config /etc/teleop/teleop.toml"],
            );
            assert!(!text.contains("AmbientCapabilities") && !text.contains("LimitRTPRIO"), "{u} needs no privilege");
            let target = std::fs::read_to_string(repo().join("systemd/teleop.target")).unwrap();
            assert!(!target.contains("teleop-link"), "the bridge is per station: teleop.target does not want it");
        } else if u == "teleop-guard.service" {
            // the robot's computer: restarted whatever the exit (but a bad config), never given
            // up on, no real-time limits, not part of the workstation's target
            assert_has(
                u,
                &text,
                &[
                    "Restart=always",
                    "StartLimitIntervalSec=0",
                    "ExecStart=/usr/local/bin/robot-proxy guard --config /etc/teleop/teleop.toml",
                    "EnvironmentFile=-/etc/teleop/ros.env",
                    "WantedBy=multi-user.target",
                ],
            );
            assert!(!text.contains("PartOf=teleop.target") && !text.contains("Restart=on-failure"), "{u}");
        } else if u == "teleop-view.service" {
            // the view: optional (the target does not want it), unprivileged, on loopback
            assert_has(
                u,
                &text,
                &["Restart=on-failure", "RemoveIPC=no", "PartOf=teleop.target", "teleopd view --config /etc/teleop/teleop.toml", "--listen 127.0.0.1:"],
            );
            assert!(!text.contains("AmbientCapabilities") && !text.contains("LimitRTPRIO"), "{u} needs no privilege");
            let target = std::fs::read_to_string(repo().join("systemd/teleop.target")).unwrap();
            assert!(!target.contains("teleop-view"), "the view is optional: teleop.target does not want it");
        } else if u.ends_with(".service") {
            assert_has(
                u,
                &text,
                &[
                    "Restart=on-failure",
                    "RemoveIPC=no",
                    "LimitRTPRIO=",
                    "LimitMEMLOCK=infinity",
                    "AmbientCapabilities=CAP_SYS_NICE CAP_IPC_LOCK",
                    "--config /etc/teleop/teleop.toml",
                    "PartOf=teleop.target",
                ],
            );
        }
        // Point ExecStart at the binaries just built so verify can check them.
        let text = text.replace("/usr/local/bin/", &format!("{}/", bin_dir().display()));
        std::fs::write(dir.join(u), text).unwrap();
    }
    // a template verifies as an instance of it
    std::fs::copy(dir.join("teleop-link@.service"), dir.join("teleop-link@operator.service")).unwrap();
    let units: Vec<&str> = units.iter().map(|u| if *u == "teleop-link@.service" { "teleop-link@operator.service" } else { u }).collect();
    let out = std::process::Command::new("systemd-analyze")
        .arg("verify")
        .arg("--man=no")
        .args(units.iter().map(|u| dir.join(u)))
        .output()
        .expect("systemd-analyze (Debian package systemd) is needed: scripts/test.sh installs it");
    let stderr = String::from_utf8_lossy(&out.stderr);
    // verify may mention the dialout group or the teleop user being absent on a build machine;
    // anything else is a real problem in a unit.
    let problems: Vec<&str> =
        stderr.lines().filter(|l| !l.trim().is_empty()).filter(|l| !l.contains("Failed to resolve user") && !l.contains("Failed to resolve group")).collect();
    assert!(out.status.success() && problems.is_empty(), "systemd-analyze verify:\n{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn install_script_stages_binaries_units_and_config() {
    let dest = tmp("install");
    let profile = bin_dir().file_name().unwrap().to_string_lossy().to_string();
    let run = |args: &[&str]| {
        let st = std::process::Command::new("bash")
            .arg(repo().join("scripts/install.sh"))
            .args(args)
            .env("DESTDIR", &dest)
            .env("NO_BUILD", "1")
            .env("PROFILE", &profile)
            .env("TARGET_DIR", bin_dir().parent().unwrap())
            .status()
            .unwrap();
        assert!(st.success(), "install.sh {args:?} failed");
    };
    run(&[]);
    for b in ["haptic-driver", "teleopd", "robot-proxy"] {
        assert!(dest.join("usr/local/bin").join(b).exists(), "{b} installed");
    }
    for u in ["teleop.target", "teleop-haptic.service", "teleop-mapping.service", "teleop-robot.service", "teleop-view.service", "teleop-link@.service"] {
        assert!(dest.join("etc/systemd/system").join(u).exists(), "{u} installed");
    }
    let cfg = std::fs::read_to_string(dest.join("etc/teleop/teleop.toml")).unwrap();
    assert!(cfg.contains("root_path = \"/var/lib/teleop/iceoryx2\""));
    // The staged config is valid for the installed binary.
    let st = std::process::Command::new(dest.join("usr/local/bin/teleopd"))
        .args(["check-config", "--config"])
        .arg(dest.join("etc/teleop/teleop.toml"))
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    run(&["--uninstall"]);
    assert!(!dest.join("usr/local/bin/teleopd").exists());
    assert!(!dest.join("etc/systemd/system/teleop.target").exists());
    assert!(dest.join("etc/teleop/teleop.toml").exists(), "uninstall keeps the config");
    run(&["--purge"]);
    assert!(!dest.join("etc/teleop").exists());

    // The robot's computer: the guard only, and a ROS environment file for it.
    run(&["--robot-guard"]);
    assert!(dest.join("usr/local/bin/robot-proxy").exists());
    assert!(dest.join("etc/systemd/system/teleop-guard.service").exists());
    for absent in ["usr/local/bin/teleopd", "usr/local/bin/haptic-driver", "etc/systemd/system/teleop.target", "etc/systemd/system/teleop-robot.service"] {
        assert!(!dest.join(absent).exists(), "--robot-guard installed {absent}");
    }
    let env = std::fs::read_to_string(dest.join("etc/teleop/ros.env")).unwrap();
    assert!(env.contains("ROS_MASTER_URI="), "{env}");
    // the staged config is valid for the guard
    let st = std::process::Command::new(dest.join("usr/local/bin/robot-proxy"))
        .args(["eval", "fk", "--config"])
        .arg(dest.join("etc/teleop/teleop.toml"))
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    run(&["--robot-guard", "--uninstall"]);
    assert!(!dest.join("usr/local/bin/robot-proxy").exists() && !dest.join("etc/systemd/system/teleop-guard.service").exists());
    assert!(dest.join("etc/teleop/ros.env").exists(), "uninstall keeps the configuration");
    run(&["--robot-guard", "--purge"]);
    assert!(!dest.join("etc/teleop").exists());
    std::fs::remove_dir_all(&dest).ok();
}

/// Collects datagrams from the notify socket for `d`.
fn collect(sock: &UnixDatagram, d: Duration) -> Vec<String> {
    let end = Instant::now() + d;
    let mut out = Vec::new();
    let mut buf = [0u8; 512];
    while Instant::now() < end {
        sock.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
        if let Ok(n) = sock.recv(&mut buf) {
            out.push(String::from_utf8_lossy(&buf[..n]).to_string());
        }
    }
    out
}

fn notify_protocol(name: &str, command: &str, extra: &[&str]) {
    let prefix = unique_prefix("sd");
    let mut args = vec![command, "--prefix", prefix.as_str()];
    args.extend_from_slice(extra);
    notify_protocol_of(name, &format!("{name}-{command}"), &args);
}

/// `args`: the whole command line after the binary's name.
fn notify_protocol_of(name: &str, tag: &str, args: &[&str]) {
    let dir = tmp(&format!("notify-{tag}"));
    let path = dir.join("notify.sock");
    let sock = UnixDatagram::bind(&path).unwrap();
    let child =
        std::process::Command::new(bin(name)).args(args).env("NOTIFY_SOCKET", &path).env("WATCHDOG_USEC", "200000").env_remove("WATCHDOG_PID").spawn().unwrap();
    let mut p = Proc { name: name.into(), child };
    let first = collect(&sock, Duration::from_millis(1500));
    assert!(first.iter().any(|m| m.contains("READY=1")), "{name}: no READY=1 in {first:?}");
    let pings = first.iter().filter(|m| m.as_str() == "WATCHDOG=1").count();
    assert!(pings >= 3, "{name}: {pings} watchdog pings in 1.5 s at WATCHDOG_USEC=200000: {first:?}");
    // A stopped loop must stop the pings.
    p.signal(libc::SIGSTOP);
    // Drop what it sent before it stopped: all that is queued 50 ms on (a timed collect would
    // leave it queued if this test stalled through those 50 ms).
    std::thread::sleep(Duration::from_millis(50));
    sock.set_nonblocking(true).unwrap();
    while sock.recv(&mut [0u8; 512]).is_ok() {}
    sock.set_nonblocking(false).unwrap();
    let frozen = collect(&sock, Duration::from_millis(400));
    p.signal(libc::SIGCONT);
    assert!(!frozen.iter().any(|m| m == "WATCHDOG=1"), "{name}: pinged while stopped: {frozen:?}");
    let again = collect(&sock, Duration::from_millis(500));
    assert!(again.iter().any(|m| m == "WATCHDOG=1"), "{name}: no pings after SIGCONT: {again:?}");
    p.signal(libc::SIGTERM);
    let last = collect(&sock, Duration::from_millis(1000));
    assert!(last.iter().any(|m| m.starts_with("STOPPING=1")), "{name}: no STOPPING=1 in {last:?}");
    let st = p.wait_timeout(Duration::from_secs(5)).expect("stopped");
    assert!(st.success(), "{name} exited {st:?}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn haptic_driver_speaks_the_notify_protocol() {
    notify_protocol("haptic-driver", "run", &["--allow-non-rt"]);
}

#[test]
fn teleopd_speaks_the_notify_protocol() {
    notify_protocol("teleopd", "run", &[]);
}

#[test]
fn the_view_speaks_the_notify_protocol() {
    notify_protocol("teleopd", "view", &["--listen", "127.0.0.1:0"]);
}

#[test]
fn robot_proxy_speaks_the_notify_protocol() {
    notify_protocol("robot-proxy", "run", &[]);
}

#[test]
fn the_link_bridge_speaks_the_notify_protocol_while_it_dials() {
    let dir = tmp("notify-link-certs");
    let st = std::process::Command::new(bin("teleop-link")).args(["certs", "--out"]).arg(&dir).output().unwrap();
    assert!(st.status.success(), "{st:?}");
    // nobody listens on this port: the operator's bridge dials all along
    let port = std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let d = dir.display();
    let cfg = dir.join("teleop.toml");
    std::fs::write(
        &cfg,
        format!(
            "[link]\nrobot_endpoint = \"127.0.0.1:{port}\"\nca = \"{d}/ca.pem\"\n[link.operator]\ncertificate = \"{d}/operator.pem\"\nprivate_key = \"{d}/operator.key\"\ncommon_name = \"operator\"\n"
        ),
    )
    .unwrap();
    let prefix = unique_prefix("sdlink");
    let cfg = cfg.to_str().unwrap().to_owned();
    notify_protocol_of("teleop-link", "link-bridge", &["bridge", "--side", "operator", "--config", &cfg, "--prefix", &prefix]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn robot_proxy_guard_speaks_the_notify_protocol() {
    // No master on this port: the guard is ready and its loop runs (and pings) while it waits.
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let master = format!("http://127.0.0.1:{port}");
    notify_protocol_of("robot-proxy", "guard", &["guard", "--ros-master", &master]);
}
