//! Raw Zenoh round trips between the two stations' sessions, with no bridge and no iceoryx2:
//! the floor the latency harness (`teleop-latency --phases link`) holds the bridge pair against.
//! The same session settings (QUIC, mutual TLS, the robot's access rule), the same keys, QoS and
//! frame sizes as the bridges': a command's frame out, answered by a feedback frame.

use crate::outbound::publisher;
use crate::session;
use anyhow::{anyhow, Result};
use serde::Serialize;
use shm_types::{now_ns, RobotCommand, RobotFeedback};
use teleop_link::channels::{Channel, Side};
use teleop_link::config::LinkConfig;
use teleop_link::wire;
use zenoh::Wait;

/// an answer later than this counts as lost
const TIMEOUT_NS: u64 = 100_000_000;

#[derive(Debug, Default, Serialize)]
pub struct RawReport {
    /// round trips after the warm-up, ns, in the order they came
    pub rtt_ns: Vec<u64>,
    pub sent: u64,
    /// pings of the measured span never answered
    pub lost: u64,
}

/// The robot's side: answers each command frame with a feedback frame of the same number, from
/// Zenoh's callback, until `stop`.
pub fn echo(cfg: &LinkConfig, stop: &dyn Fn() -> bool) -> Result<()> {
    let session = zenoh::open(session::config(cfg, Side::Robot)?).wait().map_err(|e| anyhow!("zenoh session: {e}"))?;
    let c = Channel::RobotFeedback;
    let answer = publisher(&session, c.key(&cfg.key_prefix, Side::Robot), c.best_effort(), false)?;
    let key = Channel::RobotCommand.key(&cfg.key_prefix, Side::Robot);
    let _sub = session
        .declare_subscriber(key.clone())
        .callback(move |s| {
            let bytes = s.payload().to_bytes();
            let Ok(h) = wire::header(&bytes) else { return };
            let mut buf = Vec::with_capacity(wire::HEADER + size_of::<RobotFeedback>());
            let fb = RobotFeedback { seq: h.frame, stamp_ns: now_ns(), ..Default::default() };
            wire::encode(&mut buf, c, now_ns(), h.frame, &fb);
            let _ = answer.put(buf).wait();
        })
        .wait()
        .map_err(|e| anyhow!("zenoh subscriber `{key}`: {e}"))?;
    while !stop() {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let _ = session.close().wait();
    Ok(())
}

/// The operator's side, as Zenoh's own `z_ping` does it: a command frame out, then the answer
/// taken from the subscriber's channel on this thread (not in Zenoh's callback), a round trip
/// every 1/`hz` s; the first `warmup_s` (the session coming up) do not count.
pub fn ping(cfg: &LinkConfig, hz: f64, seconds: f64, warmup_s: f64) -> Result<RawReport> {
    let session = zenoh::open(session::config(cfg, Side::Operator)?).wait().map_err(|e| anyhow!("zenoh session: {e}"))?;
    let c = Channel::RobotCommand;
    let out = publisher(&session, c.key(&cfg.key_prefix, Side::Robot), c.best_effort(), true)?;
    let key = Channel::RobotFeedback.key(&cfg.key_prefix, Side::Robot);
    let sub = session.declare_subscriber(key.clone()).wait().map_err(|e| anyhow!("zenoh subscriber `{key}`: {e}"))?;
    let period = (1e9 / hz) as u64;
    let start = now_ns();
    let (t_measure, t_end) = (start + (warmup_s * 1e9) as u64, start + ((warmup_s + seconds) * 1e9) as u64);
    let mut r = RawReport { rtt_ns: Vec::with_capacity((hz * seconds) as usize + 16), ..Default::default() };
    let (mut frame, mut next) = (0u64, start);
    let mut buf = Vec::with_capacity(wire::HEADER + size_of::<RobotCommand>());
    while now_ns() < t_end && !shm_types::process::stop_requested() {
        next += period;
        shm_types::sleep_until(next);
        frame += 1;
        let t0 = now_ns();
        wire::encode(&mut buf, c, t0, frame, &RobotCommand { seq: frame, stamp_ns: t0, ..Default::default() });
        let _ = out.put(buf.clone()).wait();
        let end = t0 + TIMEOUT_NS;
        let rtt = loop {
            let left = end.saturating_sub(now_ns());
            match sub.recv_timeout(std::time::Duration::from_nanos(left)) {
                Ok(Some(s)) if wire::header(&s.payload().to_bytes()).is_ok_and(|h| h.frame == frame) => break Some(now_ns() - t0),
                Ok(Some(_)) => continue,
                _ => break None,
            }
        };
        if t0 >= t_measure {
            r.sent += 1;
            match rtt {
                Some(v) => r.rtt_ns.push(v),
                None => r.lost += 1,
            }
        }
    }
    let _ = session.close().wait();
    Ok(r)
}
