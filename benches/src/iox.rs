//! The iceoryx2 side of the harness: a stylus source that computes its samples as the haptic
//! driver does, the pinger that publishes and notifies exactly as the haptic tick does and
//! waits for the answering force, the raw echo peer, and the driver's view of robot commands.

use anyhow::{anyhow, Result};
use haptic_driver::config::HapticConfig;
use haptic_driver::device::Reading;
use haptic_driver::kinematics;
use haptic_driver::pipeline::Pipeline;
use haptic_driver::script::{Script, StylusSource as _};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use nalgebra::Vector3;
use shm_types::ipc::{send, Inbox, Ipc, Pub, Svc};
use shm_types::{now_ns, process, DeviceStatus, ForceCommand, MapperStatus, RobotCommand, RobotFeedback, StylusState};
use std::time::Duration;

/// Where the stylus is: the built-in mock motion (as `haptic-driver run --device mock`), or a
/// square wave along x (the step input of the ROS 1 driver-side measurement).
enum Motion {
    Script(Script),
    /// the two readings and the half period, ns
    Steps {
        a: Reading,
        b: Reading,
        half_ns: u64,
    },
}

/// The haptic driver's pipeline, the stylus taken up at neutral as a hand would: engaged, so
/// what follows runs the live mapping (a bench that never passed neutral would time a hold).
pub fn engaged_pipeline(cfg: &HapticConfig) -> Pipeline {
    let mut pipe = Pipeline::new(cfg, cfg.nominal_max_force_n);
    let q = kinematics::inverse_position(&cfg.omni, &Vector3::from(cfg.omni.neutral)).expect("the neutral is in reach");
    pipe.stylus_sample(0, &Reading { joints: [q[0], q[1], q[2], 0.0, 0.0, 0.0], buttons: 0, docked: None }, DeviceStatus::Ok);
    pipe
}

/// Builds stylus samples with the haptic driver's own pipeline (debouncer, Omni FK).
pub struct StylusSource {
    pipe: Pipeline,
    motion: Motion,
    t0: u64,
}

impl StylusSource {
    pub fn mock_motion() -> Self {
        let cfg = HapticConfig::default();
        Self { pipe: engaged_pipeline(&cfg), motion: Motion::Script(Script::default_motion()), t0: now_ns() }
    }

    /// The stylus held at neutral ± `dx` m along x (away from / toward the operator), switching
    /// every `half_period`: forward drive, then backward, and so on.
    pub fn steps(dx: f64, half_period: Duration) -> Result<Self> {
        let cfg = HapticConfig::default();
        let reading = |sign: f64| -> Result<Reading> {
            let p = Vector3::from(cfg.omni.neutral) + Vector3::x() * (sign * dx);
            let q = kinematics::inverse_position(&cfg.omni, &p).ok_or_else(|| anyhow!("step target {p:?} out of the Omni's reach"))?;
            Ok(Reading { joints: [q[0], q[1], q[2], 0.0, 0.0, 0.0], buttons: 0, docked: None })
        };
        Ok(Self {
            pipe: engaged_pipeline(&cfg),
            motion: Motion::Steps { a: reading(1.0)?, b: reading(-1.0)?, half_ns: half_period.as_nanos() as u64 },
            t0: now_ns(),
        })
    }

    /// The sample for time `now` (ns) and, for the step motion, the sign of the x offset.
    pub fn sample(&mut self, now: u64) -> (StylusState, f64) {
        let t = now.saturating_sub(self.t0);
        let (reading, sign) = match &mut self.motion {
            Motion::Script(script) => {
                let (joints, buttons) = script.sample(t as f64 * 1e-9);
                (Reading { joints, buttons, docked: None }, 0.0)
            }
            Motion::Steps { a, b, half_ns } => {
                if (t / *half_ns) & 1 == 0 {
                    (*a, 1.0)
                } else {
                    (*b, -1.0)
                }
            }
        };
        (self.pipe.stylus_sample(now, &reading, DeviceStatus::Ok), sign)
    }
}

/// The haptic side of a round trip: stylus publisher + stylus event notifier + force inbox.
pub struct Pinger {
    pub ipc: Ipc,
    stylus: Pub<StylusState>,
    wake: Notifier<Svc>,
    forces: Inbox<ForceCommand>,
    pub source: StylusSource,
    pub lost: u64,
}

impl Pinger {
    pub fn open(prefix: &str, source: StylusSource) -> Result<Self> {
        let ipc = Ipc::open(prefix, "bench-haptic")?;
        let n = ipc.names.clone();
        Ok(Self {
            stylus: ipc.publisher(&n.stylus())?,
            wake: ipc.notifier(&n.stylus_event())?,
            forces: Inbox::new(ipc.subscriber(&n.force())?),
            ipc,
            source,
            lost: 0,
        })
    }

    /// Publishes `s` and wakes its reader, exactly as the haptic tick does.
    pub fn publish(&mut self, s: StylusState) -> bool {
        if send(&self.stylus, s).is_ok() {
            let _ = self.wake.notify();
            true
        } else {
            false
        }
    }

    /// One round trip: a fresh stylus sample out, then spin on the force port until the force
    /// command answering it arrives. Returns (sample, ns from just before the send to the
    /// answer), or None after `timeout` (counted in `lost`).
    pub fn ping(&mut self, timeout: Duration) -> (StylusState, Option<u64>) {
        let (s, _) = self.source.sample(now_ns());
        let t0 = now_ns();
        if !self.publish(s) {
            self.lost += 1;
            return (s, None);
        }
        let limit = timeout.as_nanos() as u64;
        loop {
            let now = now_ns();
            if let Some(f) = self.forces.poll(now) {
                if f.stylus_seq == s.seq {
                    return (s, Some(now - t0));
                }
            }
            if now - t0 > limit {
                self.lost += 1;
                return (s, None);
            }
            std::hint::spin_loop();
        }
    }

    /// Pings until a first answer (the peer is up and connected) or `timeout`.
    pub fn wait_for_peer(&mut self, timeout: Duration) -> bool {
        let end = now_ns() + timeout.as_nanos() as u64;
        while now_ns() < end {
            if self.ping(Duration::from_millis(20)).1.is_some() {
                self.lost = 0;
                return true;
            }
        }
        false
    }
}

/// The raw iceoryx2 echo peer: the same services, sample types and wake-up as `teleopd run`
/// (WaitSet on the stylus event with the stylus deadline attached, drain the samples, answer
/// the newest), and nothing else: no gate, no mapping, no robot command.
pub fn echo(prefix: &str, deadline: Duration) -> Result<()> {
    process::install_signal_handlers();
    process::die_with_parent();
    let ipc = Ipc::open(prefix, "bench-echo")?;
    let n = ipc.names.clone();
    let sub = ipc.subscriber::<StylusState>(&n.stylus())?;
    let wake = ipc.listener(&n.stylus_event())?;
    let force_pub = ipc.publisher::<ForceCommand>(&n.force())?;
    let waitset =
        WaitSetBuilder::new().signal_handling_mode(SignalHandlingMode::Disabled).create::<ipc::Service>().map_err(|e| anyhow!("iceoryx2 waitset: {e:?}"))?;
    let guard = waitset.attach_deadline(&wake, deadline).map_err(|e| anyhow!("iceoryx2 waitset deadline: {e:?}"))?;
    let mut seq = 0;
    while !process::stop_requested() {
        waitset
            .wait_and_process_once(|id| {
                if id.has_event_from(&guard) {
                    let _ = wake.try_wait(|_| {});
                }
                CallbackProgression::Continue
            })
            .map_err(|e| anyhow!("waitset: {e:?}"))?;
        let mut newest = None;
        while let Ok(Some(s)) = sub.receive() {
            newest = Some(s.seq);
        }
        if let Some(stylus_seq) = newest {
            seq += 1;
            let f = ForceCommand { seq, stamp_ns: now_ns(), status: MapperStatus::Running as u32, stylus_seq, ..Default::default() };
            let _ = send(&force_pub, f);
        }
    }
    Ok(())
}

/// seq → value for the most recent `N` sequence numbers (older ones are overwritten).
pub struct SeqRing {
    slots: Vec<(u64, u64)>,
}

impl SeqRing {
    const MASK: u64 = (1 << 16) - 1;

    pub fn new() -> Self {
        Self { slots: vec![(0, 0); (Self::MASK + 1) as usize] }
    }

    pub fn insert(&mut self, seq: u64, v: u64) {
        self.slots[(seq & Self::MASK) as usize] = (seq, v);
    }

    pub fn get(&self, seq: u64) -> Option<u64> {
        let (s, v) = self.slots[(seq & Self::MASK) as usize];
        (s == seq && seq != 0).then_some(v)
    }
}

impl Default for SeqRing {
    fn default() -> Self {
        Self::new()
    }
}

/// Stylus → robot command as the driver sees it: the robot-proxy's feedback names the command
/// it applied (`command_seq`) and is stamped with the proxy tick that applied it; the command
/// names the stylus sample it came from; the stylus sample's stamp is when it was taken. All
/// stamps are CLOCK_MONOTONIC, so latency = feedback stamp − stylus stamp, counted once per
/// newly applied command.
pub struct DriverView {
    commands: Inbox<RobotCommand>,
    feedback: Inbox<RobotFeedback>,
    cmd_to_stylus: SeqRing,
    pub stylus_stamps: SeqRing,
    last_applied: u64,
    /// stylus stamp → driver tick, once per newly applied command
    pub latencies_ns: Vec<u64>,
    /// (driver tick stamp, stylus seq) of each newly applied command
    pub applied: Vec<(u64, u64)>,
}

impl DriverView {
    pub fn open(ipc: &Ipc) -> Result<Self> {
        let n = &ipc.names;
        Ok(Self {
            commands: Inbox::new(ipc.subscriber(&n.robot_command())?),
            feedback: Inbox::new(ipc.subscriber(&n.robot_feedback())?),
            cmd_to_stylus: SeqRing::new(),
            stylus_stamps: SeqRing::new(),
            last_applied: 0,
            latencies_ns: Vec::new(),
            applied: Vec::new(),
        })
    }

    pub fn poll(&mut self) {
        let now = now_ns();
        if let Some(c) = self.commands.poll(now) {
            self.cmd_to_stylus.insert(c.seq, c.stylus_seq);
        }
        if let Some(f) = self.feedback.poll(now) {
            if f.command_seq != self.last_applied {
                self.last_applied = f.command_seq;
                if let Some(stylus_seq) = self.cmd_to_stylus.get(f.command_seq) {
                    self.applied.push((f.stamp_ns, stylus_seq));
                    if let Some(stamp) = self.stylus_stamps.get(stylus_seq) {
                        self.latencies_ns.push(f.stamp_ns.saturating_sub(stamp));
                    }
                }
            }
        }
    }
}

/// For each step of the stylus (`steps`: time of the first sample of the new level and its
/// sign), the delay until the first robot velocity command (`msgs`: receive time, forward
/// velocity) of that sign, if one arrived before the next step. Both lists in time order.
pub fn step_latencies(steps: &[(u64, f64)], msgs: &[(u64, f64)]) -> Vec<u64> {
    let mut out = Vec::new();
    let mut j = 0;
    for (i, &(t, sign)) in steps.iter().enumerate() {
        let next = steps.get(i + 1).map(|s| s.0).unwrap_or(u64::MAX);
        while j < msgs.len() && msgs[j].0 < t {
            j += 1;
        }
        let mut k = j;
        while k < msgs.len() && msgs[k].0 < next {
            if msgs[k].1 * sign > 0.0 {
                out.push(msgs[k].0 - t);
                break;
            }
            k += 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seq_ring_keeps_recent_and_forgets_overwritten() {
        let mut r = SeqRing::new();
        r.insert(5, 50);
        assert_eq!(r.get(5), Some(50));
        assert_eq!(r.get(6), None);
        r.insert(5 + (1 << 16), 7);
        assert_eq!(r.get(5), None, "slot reused by a newer seq");
        assert_eq!(r.get(0), None);
    }

    #[test]
    fn step_detection_by_hand() {
        // steps at 100 (+), 200 (−), 300 (+); commands every 30 with a delay
        let steps = [(100, 1.0), (200, -1.0), (300, 1.0)];
        let msgs = [(90, -0.1), (120, -0.1), (150, 0.2), (180, 0.2), (210, 0.2), (240, -0.2), (330, -0.2), (360, 0.2)];
        assert_eq!(step_latencies(&steps, &msgs), vec![50, 40, 60]);
        // a step that got no answer before the next one yields nothing
        let msgs = [(150, -0.1), (240, -0.2), (360, 0.2)];
        assert_eq!(step_latencies(&steps, &msgs), vec![40, 60]);
        assert!(step_latencies(&steps, &[]).is_empty());
    }

    #[test]
    fn step_source_alternates_and_is_in_reach() {
        let mut s = StylusSource::steps(0.03, Duration::from_millis(10)).unwrap();
        let t0 = s.t0;
        let (a, sa) = s.sample(t0 + 1_000_000);
        let (b, sb) = s.sample(t0 + 11_000_000);
        assert_eq!((sa, sb), (1.0, -1.0));
        assert!((a.p_m[0] - 0.03).abs() < 1e-9 && (b.p_m[0] + 0.03).abs() < 1e-9, "{:?} {:?}", a.p_m, b.p_m);
        assert!(b.seq > a.seq);
    }
}
