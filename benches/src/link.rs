//! The link's bridges in the harness: round trips through the bridge pair, a command published
//! on the operator station's prefix, answered on the robot station's by a feedback naming it,
//! each side woken by the channel's event as teleopd and robot-proxy notify it.

use anyhow::{bail, Result};
use shm_types::ipc::{send, wait_readable, Ipc};
use shm_types::{now_ns, MapperStatus, RobotCommand, RobotFeedback};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// The bridges' configuration for one host: the robot listens on 127.0.0.1:`port` (and
/// `port` + 1), with the certificates in `certs` (`teleop-link certs --out`).
pub fn config_text(certs: &Path, key_prefix: &str, port: u16) -> String {
    let c = |f: &str| certs.join(f).display().to_string();
    format!(
        "[link]\nkey_prefix = \"{key_prefix}\"\nrobot_listen = \"127.0.0.1:{port}\"\nrobot_endpoint = \"127.0.0.1:{port}\"\nca = \"{}\"\n\
         [link.operator]\ncertificate = \"{}\"\nprivate_key = \"{}\"\ncommon_name = \"operator\"\n\
         [link.robot]\ncertificate = \"{}\"\nprivate_key = \"{}\"\ncommon_name = \"robot\"\n",
        c("ca.pem"),
        c("operator.pem"),
        c("operator.key"),
        c("robot.pem"),
        c("robot.key"),
    )
}

/// A UDP port P on 127.0.0.1 with P + 1 free too, a moment ago (a bridge listens on both).
pub fn udp_port_pair() -> Result<u16> {
    for _ in 0..100 {
        let a = std::net::UdpSocket::bind("127.0.0.1:0")?;
        let p = a.local_addr()?.port();
        if p < 65_000 && std::net::UdpSocket::bind(("127.0.0.1", p + 1)).is_ok() {
            return Ok(p);
        }
    }
    bail!("no two adjacent free UDP ports on 127.0.0.1")
}

/// The robot station's answer: each command on `prefix` is answered by a feedback naming it
/// (`command_seq`), woken by `robot_command/event`, notifying `robot_feedback/event`, until `stop`.
pub fn echo(prefix: String, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<Result<()>> {
    std::thread::spawn(move || {
        let ipc = Ipc::open(&prefix, "bench-link-echo")?;
        let n = ipc.names.clone();
        let cmds = ipc.subscriber::<RobotCommand>(&n.robot_command())?;
        let wake = ipc.listener(&n.robot_command_event())?;
        let fb = ipc.publisher::<RobotFeedback>(&n.robot_feedback())?;
        let out = ipc.notifier(&n.robot_feedback_event())?;
        let mut seq = 0;
        while !stop.load(Ordering::Relaxed) {
            if wait_readable(&wake, 50_000_000) {
                let _ = wake.try_wait(|_| {});
            }
            let mut newest = None;
            while let Ok(Some(c)) = cmds.receive() {
                newest = Some(c.seq);
            }
            if let Some(command_seq) = newest {
                seq += 1;
                let f = RobotFeedback { seq, stamp_ns: now_ns(), status: shm_types::driver_status::CONNECTED, command_seq, d: 1.5, ..Default::default() };
                if send(&fb, f).is_ok() {
                    let _ = out.notify();
                }
            }
        }
        Ok(())
    })
}

/// The operator station's side of the round trips.
pub struct LinkPinger {
    _ipc: Ipc,
    cmd: shm_types::ipc::Pub<RobotCommand>,
    cmd_out: iceoryx2::port::notifier::Notifier<shm_types::ipc::Svc>,
    fb: shm_types::ipc::Sub<RobotFeedback>,
    fb_wake: iceoryx2::port::listener::Listener<shm_types::ipc::Svc>,
    seq: u64,
}

impl LinkPinger {
    pub fn open(prefix: &str) -> Result<Self> {
        let ipc = Ipc::open(prefix, "bench-link-ping")?;
        let n = ipc.names.clone();
        Ok(LinkPinger {
            cmd: ipc.publisher(&n.robot_command())?,
            cmd_out: ipc.notifier(&n.robot_command_event())?,
            fb: ipc.subscriber(&n.robot_feedback())?,
            fb_wake: ipc.listener(&n.robot_feedback_event())?,
            _ipc: ipc,
            seq: 0,
        })
    }

    /// One command out (notified, as teleopd does), then asleep on the feedback's event until
    /// the feedback naming it: ns from just before the send, or None after `timeout`.
    pub fn ping(&mut self, timeout: Duration) -> Option<u64> {
        self.seq += 1;
        let t0 = now_ns();
        let c = RobotCommand { seq: self.seq, stamp_ns: t0, status: MapperStatus::Running as u32, q_s: [0.0, 0.3, 0.3], ..Default::default() };
        if send(&self.cmd, c).is_err() {
            return None;
        }
        let _ = self.cmd_out.notify();
        let end = t0 + timeout.as_nanos() as u64;
        loop {
            while let Ok(Some(f)) = self.fb.receive() {
                if f.command_seq == self.seq {
                    return Some(now_ns() - t0);
                }
            }
            let now = now_ns();
            if now >= end {
                return None;
            }
            if wait_readable(&self.fb_wake, end - now) {
                let _ = self.fb_wake.try_wait(|_| {});
            }
        }
    }
}

/// The two stacks' publishers at their own rates, as teleopd and robot-proxy publish: a command
/// every 1 ms (notified), and on the robot's station every 1/`robot_hz` s the feedback, the
/// truth and, every tenth tick, a 682-beam scan (one notification after all of them), until
/// `stop`. So the bridges carry what they carry in a run, at their configured rates.
pub fn stations(operator: String, robot: String, robot_hz: f64, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<Result<()>> {
    use shm_types::{LaserScan, SimTruth};
    std::thread::spawn(move || {
        let (op, rb) = (Ipc::open(&operator, "bench-link-teleopd")?, Ipc::open(&robot, "bench-link-proxy")?);
        let cmd = op.publisher::<RobotCommand>(&op.names.robot_command())?;
        let cmd_out = op.notifier(&op.names.robot_command_event())?;
        let fb = rb.publisher::<RobotFeedback>(&rb.names.robot_feedback())?;
        let truth = rb.publisher::<SimTruth>(&rb.names.sim_truth())?;
        let laser = rb.publisher::<LaserScan>(&rb.names.laser())?;
        let tick_out = rb.notifier(&rb.names.robot_feedback_event())?;
        let mut scan = Box::new(LaserScan { beams: 682, angle_min: -2.09, angle_increment: 0.006_14, range_min: 0.02, range_max: 5.6, ..Default::default() });
        scan.ranges[..682].fill(2.0);
        let robot_every = ((1e3 / robot_hz).round() as u64).max(1);
        let (start, mut k) = (now_ns(), 0u64);
        while !stop.load(Ordering::Relaxed) {
            k += 1;
            shm_types::sleep_until(start + k * 1_000_000);
            let now = now_ns();
            let c = RobotCommand { seq: k, stamp_ns: now, status: MapperStatus::Running as u32, eta: [0.1, 0.0], q_s: [0.0, 0.3, 0.3], ..Default::default() };
            if send(&cmd, c).is_ok() {
                let _ = cmd_out.notify();
            }
            if k.is_multiple_of(robot_every) {
                let n = k / robot_every;
                let _ = send(
                    &fb,
                    RobotFeedback { seq: n, stamp_ns: now, status: shm_types::driver_status::CONNECTED, command_seq: k, d: 1.5, ..Default::default() },
                );
                let _ = send(&truth, SimTruth { seq: n, stamp_ns: now, ..Default::default() });
                if n.is_multiple_of(10) {
                    (scan.seq, scan.stamp_ns) = (n / 10, now);
                    let _ = send(&laser, *scan);
                }
                let _ = tick_out.notify();
            }
        }
        Ok(())
    })
}
