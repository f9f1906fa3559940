//! Bad input never reaches a driver: 100,000+ malformed samples of every type (NaN, ±inf, out
//! of range, replayed sequence numbers, zero or future timestamps) mixed with valid ones go
//! through the receivers' gate and the consumers behind it; each bad one is rejected and
//! counted, and everything that comes out is finite and within limits. Malformed configuration
//! files are refused with an error, never a panic.

use haptic_driver::config::HapticConfig;
use haptic_driver::pipeline::Pipeline;
use robot_proxy::kinematics::kinematic_limits;
use robot_proxy::proxy::{Proxy, ProxyLimits};
use shm_types::ipc::{Gate, Sample};
use shm_types::*;
use teleop_core::config::TeleopdConfig;
use teleop_core::mapper::Mapper;
use teleop_lab::stack::StackConfig;

/// SplitMix64: reproducible without a dependency.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn f(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn pick(&mut self, n: u64) -> u64 {
        self.next() % n
    }
    /// A value that breaks a field: NaN, ±inf, or far out of range.
    fn poison(&mut self) -> f64 {
        match self.pick(4) {
            0 => f64::NAN,
            1 => f64::INFINITY,
            2 => f64::NEG_INFINITY,
            _ => self.f(1e3, 1e300) * if self.pick(2) == 0 { 1.0 } else { -1.0 },
        }
    }
}

const N: usize = 25_000; // per type: 100,000 in all, about half of them bad

/// Breaks one sample in one of the ways a sender can: a poisoned field, a replayed sequence
/// number, a zero or future stamp. Returns whether it was broken.
fn maybe_break<T: Sample>(rng: &mut Rng, s: &mut T, fields: &mut [&mut f64], seq: &mut u64, stamp: &mut u64, now: u64) -> bool {
    let _ = s;
    if *seq <= 1 {
        // The very first sample of a stream is good: a receiver cannot tell a replay of
        // nothing from a publisher that started.
        return false;
    }
    match rng.pick(8) {
        0 | 1 => {
            let i = rng.pick(fields.len() as u64) as usize;
            *fields[i] = rng.poison();
            true
        }
        2 => {
            *seq = seq.saturating_sub(1 + rng.pick(5));
            *stamp = stamp.saturating_sub(1_000_000_000);
            true
        }
        3 => {
            *stamp = if rng.pick(2) == 0 { 0 } else { now + 10_000_000_000 };
            true
        }
        _ => false,
    }
}

#[test]
fn malformed_robot_commands_never_reach_the_driver() {
    let stack = StackConfig::default();
    let limits = ProxyLimits { deadman_ns: 100_000_000, max_v: stack.robot.base.max_v, max_omega: stack.robot.base.max_omega };
    let mut proxy = Proxy::new(stack.robot.youbot.clone(), limits);
    let lim = kinematic_limits(&stack.robot.youbot);
    let mut gate = Gate::default();
    let mut rng = Rng(1);
    let mut now = 1_000_000_000u64;
    let (mut bad, mut seq) = (0u64, 0u64);
    for _ in 0..N {
        now += 1_000_000;
        seq += 1;
        let mut c = RobotCommand {
            seq,
            stamp_ns: now,
            status: MapperStatus::Running as u32,
            mode: Mode::Blended as u32,
            eta: [rng.f(-0.5, 0.5), rng.f(-1.0, 1.0)],
            q_s: [rng.f(-2.0, 2.0), rng.f(0.1, 0.5), rng.f(0.0, 0.5)],
            gripper: rng.f(0.0, 0.0115),
            xi: Xi { xi_v: 1.0, xi_omega: 1.0, ..Default::default() },
            ..Default::default()
        };
        let (mut s2, mut st2) = (c.seq, c.stamp_ns);
        let mut copy = c;
        let broke = {
            let RobotCommand { eta, q_s, gripper, xi, .. } = &mut copy;
            let [e0, e1] = eta;
            let [q0, q1, q2] = q_s;
            maybe_break(&mut rng, &mut c, &mut [e0, e1, q0, q1, q2, gripper, &mut xi.xi_h], &mut s2, &mut st2, now)
        };
        copy.seq = s2;
        copy.stamp_ns = st2;
        bad += broke as u64;
        if gate.admit(&copy, now).is_ok() {
            assert!(!broke || copy.validate().is_ok(), "a broken command passed the gate: {copy:?}");
            proxy.on_command(now, &copy);
        }
        if !broke {
            // keep the valid stream's sequence running even after a replay
            seq = seq.max(s2);
        }
        let dc = proxy.tick(now, &RobotFeedback::default());
        for v in [dc.twist.forward, dc.twist.left, dc.twist.yaw_rate, dc.gripper].iter().chain(dc.arm.iter()) {
            assert!(v.is_finite(), "non-finite value reached the driver: {dc:?}");
        }
        assert!(dc.twist.forward.abs() <= limits.max_v && dc.twist.yaw_rate.abs() <= limits.max_omega);
        for (j, (lo, hi)) in dc.arm.iter().zip(lim) {
            assert!(*j >= lo - 1e-9 && *j <= hi + 1e-9, "arm target {j} outside [{lo}, {hi}]");
        }
    }
    assert_eq!(gate.counts.rejected, bad, "every broken command counted: {:?}", gate.counts);
    assert_eq!(gate.counts.received, N as u64);
}

#[test]
fn malformed_stylus_and_feedback_never_move_the_robot_or_the_hand() {
    let stack = TeleopdConfig::default();
    let mut core = Mapper::new(&stack);
    let (mut gs, mut gf) = (Gate::default(), Gate::default());
    let mut rng = Rng(2);
    let mut now = 1_000_000_000u64;
    let (mut bad_s, mut bad_f) = (0u64, 0u64);
    let (mut seq_s, mut seq_f) = (0u64, 0u64);
    for _ in 0..N {
        now += 1_000_000;
        seq_s += 1;
        let mut s = StylusState {
            seq: seq_s,
            stamp_ns: now,
            status: DeviceStatus::Ok as u32,
            buttons: rng.pick(4) as u32,
            engagement: shm_types::Engagement::Engaged as u32,
            _reserved: 0,
            joints: [rng.f(-0.9, 0.9), rng.f(0.0, 1.0), rng.f(0.0, 1.0), 0.0, 0.0, 0.0],
            p_m: [rng.f(-0.05, 0.05), rng.f(-0.1, 0.1), rng.f(-0.03, 0.03)],
            q_m: [rng.f(-0.9, 0.9), rng.f(0.1, 0.25), rng.f(-0.05, 0.1)],
        };
        let (mut a, mut b) = (s.seq, s.stamp_ns);
        let mut c = s;
        let broke = {
            let StylusState { p_m, q_m, joints, .. } = &mut c;
            let [p0, p1, p2] = p_m;
            let [q0, q1, q2] = q_m;
            let [j0, ..] = joints;
            maybe_break(&mut rng, &mut s, &mut [p0, p1, p2, q0, q1, q2, j0], &mut a, &mut b, now)
        };
        c.seq = a;
        c.stamp_ns = b;
        bad_s += broke as u64;
        if gs.admit(&c, now).is_ok() {
            core.on_stylus(&c, now);
        }
        if !broke {
            seq_s = seq_s.max(a);
        }
        if rng.pick(10) == 0 {
            seq_f += 1;
            let mut f = RobotFeedback {
                seq: seq_f,
                stamp_ns: now,
                status: driver_status::CONNECTED | driver_status::SIMULATED,
                d: rng.f(0.0, 5.0),
                d_bo: [rng.f(-2.0, 2.0), rng.f(-2.0, 2.0)],
                d_st: [rng.f(-1.0, 1.0), rng.f(-1.0, 1.0), rng.f(-0.5, 0.5)],
                f_tou: [0.0, 0.0, rng.f(-5.0, 0.0)],
                ..Default::default()
            };
            let (mut a, mut b) = (f.seq, f.stamp_ns);
            let mut c = f;
            let broke = {
                let RobotFeedback { d, d_bo, f_tou, .. } = &mut c;
                let [b0, b1] = d_bo;
                let [t0, t1, t2] = f_tou;
                maybe_break(&mut rng, &mut f, &mut [d, b0, b1, t0, t1, t2], &mut a, &mut b, now)
            };
            c.seq = a;
            c.stamp_ns = b;
            bad_f += broke as u64;
            if gf.admit(&c, now).is_ok() {
                core.on_feedback(&c, now);
            }
            if !broke {
                seq_f = seq_f.max(a);
            }
        }
        let out = core.step(now);
        assert_eq!(out.command.validate(), Ok(()), "robot command out of range: {:?}", out.command);
        assert_eq!(out.force.validate(), Ok(()), "force command out of range: {:?}", out.force);
        let n = out.force.f_e.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!(n <= stack.mapping.feedback.force_bound_n + 1e-9);
    }
    assert_eq!(gs.counts.rejected, bad_s, "stylus: {:?}", gs.counts);
    assert_eq!(gf.counts.rejected, bad_f, "feedback: {:?}", gf.counts);
    assert!(bad_s > 5_000 && bad_f > 500);
}

#[test]
fn malformed_force_commands_never_reach_the_device() {
    let cfg = HapticConfig::default();
    let mut pipe = Pipeline::new(&cfg, 3.3);
    let mut gate = Gate::default();
    let mut rng = Rng(3);
    let mut now = 1_000_000_000u64;
    let (mut bad, mut seq) = (0u64, 0u64);
    for _ in 0..N {
        now += 1_000_000;
        seq += 1;
        let mut f = ForceCommand {
            seq,
            stamp_ns: now,
            status: MapperStatus::Running as u32,
            f_e: [rng.f(-2.0, 2.0), rng.f(-2.0, 2.0), rng.f(-2.0, 2.0)],
            ..Default::default()
        };
        let (mut a, mut b) = (f.seq, f.stamp_ns);
        let mut c = f;
        let broke = {
            let [x, y, z] = &mut c.f_e;
            maybe_break(&mut rng, &mut f, &mut [x, y, z, &mut c.xi.xi_v], &mut a, &mut b, now)
        };
        c.seq = a;
        c.stamp_ns = b;
        bad += broke as u64;
        let admitted = gate.admit(&c, now).is_ok().then_some(c);
        if !broke {
            seq = seq.max(a);
        }
        let out = pipe.force(now, admitted.as_ref());
        let n = out.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!(out.iter().all(|v| v.is_finite()) && n <= 3.3 + 1e-9, "device force {out:?}");
    }
    assert_eq!(gate.counts.rejected, bad, "{:?}", gate.counts);
}

#[test]
fn malformed_configuration_files_are_refused_with_an_error() {
    let example = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/teleop.toml")).unwrap();
    let lines: Vec<&str> = example.lines().collect();
    let value_lines: Vec<usize> = (0..lines.len()).filter(|&i| lines[i].contains(" = ") && !lines[i].starts_with('#')).collect();
    let mut rng = Rng(4);
    let dir = std::env::temp_dir().join(format!("teleop-badcfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (mut refused, mut accepted) = (0, 0);
    for k in 0..2000 {
        let mut l: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
        let i = value_lines[rng.pick(value_lines.len() as u64) as usize];
        let key = l[i].split(" = ").next().unwrap().to_string();
        l[i] = match rng.pick(7) {
            0 => format!("{key} = nan"),
            1 => format!("{key} = -1e300"),
            2 => format!("{key} = \"text\""),
            3 => format!("{key} = [1, 2"),
            4 => format!("{key}_typo = 1"),
            5 => format!("{key} = 0"),
            _ => format!("{key} = {}", rng.f(-10.0, 10.0)),
        };
        let path = dir.join(format!("c{k}.toml"));
        std::fs::write(&path, l.join("\n")).unwrap();
        // teleopd's own view of the file never panics either, and refuses what it reads badly
        match std::panic::catch_unwind(|| TeleopdConfig::load(Some(&path), None)) {
            Err(_) => panic!("teleopd loading a malformed config panicked: line `{}`", l[i]),
            Ok(Err(e)) => assert!(!e.key.is_empty() && !e.reason.is_empty(), "error names key and reason: {e:?}"),
            Ok(Ok(cfg)) => assert_eq!(cfg.validate(), Ok(())),
        }
        match std::panic::catch_unwind(|| StackConfig::load(Some(&path), None)) {
            Err(_) => panic!("loading a malformed config panicked: line `{}`", l[i]),
            Ok(Err(e)) => {
                refused += 1;
                assert!(!e.key.is_empty() && !e.reason.is_empty(), "error names key and reason: {e:?}");
            }
            Ok(Ok(cfg)) => {
                accepted += 1;
                assert_eq!(cfg.validate(), Ok(()));
            }
        }
    }
    std::fs::remove_dir_all(&dir).ok();
    assert!(refused > 1000, "refused {refused}, accepted {accepted}");
}
