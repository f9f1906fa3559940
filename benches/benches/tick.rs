//! Per-tick compute of the three processes: each part alone (uncached, on fixed inputs), and
//! the tick the running processes do (with their IK caches) on a stream of changing stylus
//! samples; the heap allocations of each (counted by a wrapping global allocator) and the
//! per-tick time distribution of the running tick are printed first.
//!
//! `cargo bench -p teleop-benches --bench tick` (release profile; see BENCHMARKS.md).
//!
//! Names: `youbot_ik_*_uncached` call `robot_proxy::kinematics::ik` directly, as nothing in the
//! running tick does; `teleopd_tick_*` and `whole_tick_*` run the processes' own code
//! (`Mapper::step`, `Proxy::tick`, which caches the IK of the last Q_s). `*_motion` streams the
//! built-in mock motion (drive, turn, then move the arm: Q_s changes on most manipulation ticks,
//! a cache miss each), `*_carrying_pose` only its driving part (Q_s stays at the carrying pose:
//! every tick a cache hit). Criterion's figure for a stream is the mean over the stretch of it
//! each sample covers; the per-tick median is the printed distribution.

use criterion::{criterion_group, criterion_main, Criterion};
use haptic_driver::device::Reading;
use haptic_driver::kinematics;
use haptic_driver::pipeline::Pipeline;
use robot_proxy::mecanum;
use robot_proxy::proxy::{Proxy, ProxyLimits};
use shm_types::alloc_count::{per_call, Counting};
use shm_types::driver_status::CONNECTED;
use shm_types::ipc::Gate;
use shm_types::{DeviceStatus, ForceCommand, RobotCommand, RobotFeedback, StylusState};
use std::hint::black_box;
use std::time::Instant;
use teleop_benches::iox::engaged_pipeline;
use teleop_core::feedback;
use teleop_core::mapper::Mapper;
use teleop_core::xi;
use teleop_lab::stack::StackConfig;

#[global_allocator]
static GLOBAL: Counting = Counting::system();

const MS: u64 = 1_000_000;

/// A stylus pushed forward and to the left, joints in the paper convention (the parts' input).
const JOINTS: [f64; 6] = [0.12, 0.7, 0.45, 0.1, -0.2, 0.3];

/// The haptic loop's rate over robot-proxy's (1 kHz / 100 Hz, the defaults): the proxy ticks,
/// and its feedback reaches teleopd, on every 10th haptic tick.
const PROXY_EVERY: u64 = 10;

/// Where the built-in mock motion (`Script::default_motion`) stops driving and turning the base
/// and starts moving the arm, s into its loop: a 0.5 s rest, then forward and back, left, right
/// and back (1.0 + 0.5, 1.0 + 0.3, 0.8 + 0.4, 1.2 + 0.4, 0.8 + 0.3 s of move + hold).
const DRIVE_PART_S: f64 = 7.2;

/// One tick's input: the stylus joints and what the robot's sensors report.
#[derive(Clone, Copy)]
struct Input {
    joints: [f64; 6],
    state: RobotFeedback,
}

/// Far from everything (d = 2 m): ξ_s = 0 exactly (every tanh saturates), so Q_s is the
/// carrying pose and the base drives.
fn far() -> RobotFeedback {
    RobotFeedback { status: CONNECTED, d: 2.0, d_bo: [2.0, 0.3], d_st: [2.5, 0.0, 0.1], ..Default::default() }
}

/// At the target (d = 0.12 m, below d1): ξ_s ≈ 1, Q_s follows the stylus; the arm touches.
fn near() -> RobotFeedback {
    RobotFeedback {
        status: CONNECTED,
        d: 0.12,
        d_bo: [0.6, 0.1],
        d_st: [0.12, -0.03, 0.05],
        f_tou: [0.0, 0.0, 0.4],
        arm_joints: [0.1, 0.3, 0.9, 0.4, 0.0],
        ..Default::default()
    }
}

/// The built-in mock motion sampled at 1 kHz, one loop (or its first `until_s`), with the robot
/// far while the stylus drives and turns, and at the target while it moves the arm.
fn motion(until_s: f64) -> Vec<Input> {
    let script = haptic_driver::script::Script::default_motion();
    let n = (script.duration_s().min(until_s) * 1e3).round() as usize;
    (0..n)
        .map(|k| {
            let t = k as f64 * 1e-3;
            Input { joints: script.sample(t).0, state: if t < DRIVE_PART_S { far() } else { near() } }
        })
        .collect()
}

fn feedback_of(seq: u64, now: u64, st: &RobotFeedback) -> RobotFeedback {
    RobotFeedback { seq, stamp_ns: now, status: CONNECTED | shm_types::driver_status::SIMULATED, ..*st }
}

/// teleopd's work per wake-up (run.rs without the ports and the recorder): admit the stylus
/// sample (and, every 10th tick, robot feedback), `Mapper::step` — ξ, mapping, force.
struct TeleopdTick {
    inputs: Vec<Input>,
    /// the stylus samples of `inputs`, renumbered and restamped as they are replayed
    samples: Vec<StylusState>,
    core: Mapper,
    gates: [Gate; 2],
    k: usize,
    n: u64,
    now: u64,
}

impl TeleopdTick {
    fn new(inputs: Vec<Input>) -> Self {
        let stack = StackConfig::default();
        let mut pipe = engaged_pipeline(&stack.haptic);
        let samples = inputs.iter().map(|i| pipe.stylus_sample(MS, &Reading { joints: i.joints, buttons: 0, docked: None }, DeviceStatus::Ok)).collect();
        Self { inputs, samples, core: Mapper::new(&stack.teleopd()), gates: Default::default(), k: 0, n: 0, now: 1_000 * MS }
    }

    fn tick(&mut self) -> RobotCommand {
        self.now += MS;
        self.n += 1;
        let now = self.now;
        let mut s = self.samples[self.k];
        (s.seq, s.stamp_ns) = (self.n, now);
        if self.n.is_multiple_of(PROXY_EVERY) {
            let fb = feedback_of(self.n / PROXY_EVERY, now - MS / 2, &self.inputs[self.k].state);
            if self.gates[1].admit(&fb, now).is_ok() {
                self.core.on_feedback(&fb, now);
            }
        }
        self.k = (self.k + 1) % self.inputs.len();
        if self.gates[0].admit(&s, now).is_ok() {
            self.core.on_stylus(&s, now);
        }
        let out = self.core.step(now);
        black_box(out.force);
        out.command
    }
}

/// One 1 ms tick of the running system, without shared memory: the haptic pipeline (FK, the
/// stylus sample, the force answering it rendered), teleopd's gates and `Mapper::step`, and on
/// every 10th tick robot-proxy's (its 100 Hz): admit the newest command, `Proxy::tick` (IK through
/// its cache, limits), the wheel speeds (Eq. 3), the feedback it publishes.
struct WholeTick {
    inputs: Vec<Input>,
    pipe: Pipeline,
    core: Mapper,
    proxy: Proxy,
    base: mecanum::MecanumParams,
    /// stylus, feedback (teleopd); force (haptic driver); command (proxy)
    gates: [Gate; 4],
    /// the newest command and feedback, waiting in their ports
    cmd: Option<RobotCommand>,
    fb: Option<RobotFeedback>,
    k: usize,
    n: u64,
    now: u64,
    fb_seq: u64,
}

impl WholeTick {
    fn new(inputs: Vec<Input>) -> Self {
        Self::with(inputs, StackConfig::default())
    }

    /// The contact path as it was before issue 24: measured contact, no passivity controller,
    /// no contact model (the feel meter and the contact-share bookkeeping still run).
    fn measured_contact(inputs: Vec<Input>) -> Self {
        let mut stack = StackConfig::default();
        stack.haptic.passivity.controller = haptic_driver::passivity::Controller::Off;
        stack.mapping.feedback.contact = teleop_core::feedback::ContactSource::Measured;
        stack.robot.contact_model.enabled = false;
        Self::with(inputs, stack)
    }

    fn with(inputs: Vec<Input>, stack: StackConfig) -> Self {
        let limits = ProxyLimits { deadman_ns: 100 * MS, max_v: stack.robot.base.max_v, max_omega: stack.robot.base.max_omega };
        Self {
            inputs,
            pipe: engaged_pipeline(&stack.haptic),
            core: Mapper::new(&stack.teleopd()),
            proxy: Proxy::new(stack.robot.youbot.clone(), limits).with_contact_model(stack.robot.contact_model.clone()),
            base: stack.robot.base.clone(),
            gates: Default::default(),
            cmd: None,
            fb: None,
            k: 0,
            n: 0,
            now: 1_000 * MS,
            fb_seq: 0,
        }
    }

    /// The rendered force and the command teleopd sent.
    fn tick(&mut self) -> ([f64; 3], RobotCommand) {
        self.now += MS;
        self.n += 1;
        let now = self.now;
        let input = self.inputs[self.k];
        self.k = (self.k + 1) % self.inputs.len();
        // haptic-driver: reading → stylus sample
        let s = self.pipe.stylus_sample(now, &Reading { joints: input.joints, buttons: 0, docked: None }, DeviceStatus::Ok);
        // teleopd, woken by the sample: admit it and the newest feedback, step
        if self.gates[0].admit(&s, now).is_ok() {
            self.core.on_stylus(&s, now);
        }
        if let Some(fb) = self.fb.take() {
            if self.gates[1].admit(&fb, now).is_ok() {
                self.core.on_feedback(&fb, now);
            }
        }
        let out = self.core.step(now);
        self.cmd = Some(out.command);
        // haptic-driver: admit the force, render
        let f: Option<ForceCommand> = self.gates[2].admit(&out.force, now).is_ok().then_some(out.force);
        let rendered = self.pipe.force(now, f.as_ref());
        // robot-proxy at its rate: the newest command, IK (cached), limits, wheel speeds, feedback
        if self.n.is_multiple_of(PROXY_EVERY) {
            if let Some(c) = self.cmd.take() {
                if self.gates[3].admit(&c, now).is_ok() {
                    self.proxy.on_command(now, &c);
                }
            }
            let dc = self.proxy.tick(now, &input.state);
            let (vx, vy) = mecanum::paper_from_base(dc.twist.forward, dc.twist.left);
            black_box(mecanum::wheels_from_twist(&self.base, vx, vy, dc.twist.yaw_rate));
            self.fb_seq += 1;
            self.fb = Some(self.proxy.feedback(self.fb_seq, now, &input.state));
        }
        (rendered, out.command)
    }
}

/// Over `loops` passes of a stream: how often Q_s changed (the proxy's IK cache missed), how often
/// that Q_s needs the clamped IK, and each tick's time (Instant-timed: includes ~2 clock reads).
fn stream_profile(name: &str, inputs: &[Input], loops: usize) -> (u64, u64) {
    let youbot = StackConfig::default().robot.youbot;
    let mut w = WholeTick::new(inputs.to_vec());
    let (mut misses, mut clamped, mut last, mut held) = (0u64, 0u64, [f64::NAN; 3], 0u64);
    let mut ns = Vec::with_capacity(inputs.len() * loops);
    for _ in 0..inputs.len() * loops {
        let t0 = Instant::now();
        let (_, c) = black_box(w.tick());
        ns.push(t0.elapsed().as_nanos() as u64);
        held += (c.status != shm_types::MapperStatus::Running as u32) as u64;
        if c.q_s != last {
            misses += 1;
            clamped += robot_proxy::kinematics::ik(&youbot, c.q_s).clamped as u64;
            last = c.q_s;
        }
    }
    ns.sort_unstable();
    let q = |p: f64| ns[((ns.len() - 1) as f64 * p).round() as usize] as f64 / 1e3;
    println!(
        "  {name:<26} {:>6} ticks ({held} not running): Q_s changed on {misses} ({clamped} clamped); per tick p50 {:.2} µs, p90 {:.2}, p99 {:.2}, max {:.1}",
        ns.len(),
        q(0.5),
        q(0.9),
        q(0.99),
        q(1.0)
    );
    (misses, clamped)
}

fn parts(c: &mut Criterion) {
    let stack = StackConfig::default();
    let m = &stack.mapping;
    let omni = &stack.haptic.omni;
    let youbot = &stack.robot.youbot;
    let base = &stack.robot.base;
    let mapping = stack.teleopd().case_mapping().expect("default config is valid");
    let x = xi::xi(&m.switching, 0.42, 0.3, -0.2);
    let q_m = kinematics::q_m(omni, &JOINTS);
    let p_m = kinematics::p_m(omni, &JOINTS);
    // the force's own cost: the stylus Jacobians are computed once here (they have their own line)
    let jac = teleop_core::guidance::jacobians(&mapping, &m.switching, teleop_core::xi::XiLaw::Distance(0.42), p_m, q_m, &x);
    let q_s = mapping.q_s(&x, q_m);
    let carry = mapping.carrying_pose();
    let reach_target = robot_proxy::kinematics::fk(youbot, &[0.0, 0.5, 1.0, 0.8, 0.0]);
    let full = motion(f64::INFINITY);
    let driving = motion(DRIVE_PART_S);
    let mut pipe = engaged_pipeline(&stack.haptic);
    let mut t = 1_000 * MS;
    let fc = ForceCommand { seq: 1, stamp_ns: t, f_e: [0.3, -0.2, 0.1], ..Default::default() };

    println!("heap allocations per call (10 000 calls each; a stream: one loop of it):");
    let report = |name: &str, a: f64| println!("  {name:<26} {a}");
    report(
        "omni_fk",
        per_call(10_000, || {
            black_box((kinematics::p_m(omni, black_box(&JOINTS)), kinematics::q_m(omni, black_box(&JOINTS))));
        }),
    );
    report(
        "xi",
        per_call(10_000, || {
            let (xn, yn) = xi::normalise(&m.switching, black_box(p_m[0]), black_box(p_m[1]));
            black_box(xi::xi(&m.switching, black_box(0.42), xn, yn));
        }),
    );
    report(
        "mapping",
        per_call(10_000, || {
            black_box((mapping.eta(black_box(&x), black_box(p_m)), mapping.q_s(black_box(&x), black_box(q_m))));
        }),
    );
    report(
        "force",
        per_call(10_000, || {
            black_box(feedback::feedback(
                &m.feedback,
                black_box(&x),
                black_box([0.42, 0.1]),
                black_box([0.12, -0.03, 0.05]),
                black_box([0.0, 0.0, 0.4]),
                jac.as_ref(),
            ));
        }),
    );
    report(
        "youbot_ik",
        per_call(10_000, || {
            black_box(robot_proxy::kinematics::ik(youbot, black_box(q_s)));
        }),
    );
    report(
        "mecanum",
        per_call(10_000, || {
            black_box(mecanum::wheels_from_twist(base, black_box(0.0), black_box(0.3), black_box(0.2)));
        }),
    );
    let mut tt = TeleopdTick::new(full.clone());
    report(
        "teleopd_tick_motion",
        per_call(full.len() as u64, || {
            black_box(tt.tick());
        }),
    );
    let mut wt = WholeTick::new(full.clone());
    report(
        "whole_tick_motion",
        per_call(full.len() as u64, || {
            black_box(wt.tick());
        }),
    );
    println!();

    // Which path the youBot IK takes: in reach (closed form) or clamped to the reachable set
    // (a numeric search), and how often the running tick has to call it at all.
    println!("youBot IK: carrying pose {carry:?} clamped = {}", robot_proxy::kinematics::ik(youbot, carry).clamped);
    println!("youBot IK: fixed part-bench target {q_s:?} clamped = {}", robot_proxy::kinematics::ik(youbot, q_s).clamped);
    println!("youBot IK: reachable target {reach_target:?} clamped = {}", robot_proxy::kinematics::ik(youbot, reach_target).clamped);
    println!("the running whole tick on the mock motion (3 loops; the proxy's IK runs on every 10th tick at most):");
    stream_profile("whole_tick_motion", &full, 3);
    let (misses, _) = stream_profile("whole_tick_carrying_pose", &driving, 3);
    // the stream must be what its name says: one IK at the start, cache hits afterwards
    assert!(misses <= 1, "the carrying-pose stream changed Q_s {misses} times");
    println!();

    let mut g = c.benchmark_group("tick");
    g.bench_function("omni_fk", |b| b.iter(|| (kinematics::p_m(omni, black_box(&JOINTS)), kinematics::q_m(omni, black_box(&JOINTS)))));
    g.bench_function("stylus_sample", |b| {
        b.iter(|| {
            t += MS;
            let s: StylusState = pipe.stylus_sample(t, black_box(&Reading { joints: JOINTS, buttons: 0, docked: None }), DeviceStatus::Ok);
            s
        })
    });
    // the same without the presence detector (issue 26): its cost, side by side
    let mut no_presence = stack.haptic.clone();
    no_presence.engage.presence.enabled = false;
    let mut bare = engaged_pipeline(&no_presence);
    g.bench_function("stylus_sample_without_presence", |b| {
        b.iter(|| {
            t += MS;
            let s: StylusState = bare.stylus_sample(t, black_box(&Reading { joints: JOINTS, buttons: 0, docked: None }), DeviceStatus::Ok);
            s
        })
    });
    g.bench_function("xi", |b| {
        b.iter(|| {
            let (xn, yn) = xi::normalise(&m.switching, black_box(p_m[0]), black_box(p_m[1]));
            xi::xi(&m.switching, black_box(0.42), xn, yn)
        })
    });
    g.bench_function("stylus_jacobians", |b| {
        b.iter(|| {
            teleop_core::guidance::jacobians(
                &mapping,
                &m.switching,
                teleop_core::xi::XiLaw::Distance(black_box(0.42)),
                black_box(p_m),
                black_box(q_m),
                black_box(&x),
            )
        })
    });
    g.bench_function("mapping", |b| b.iter(|| (mapping.eta(black_box(&x), black_box(p_m)), mapping.q_s(black_box(&x), black_box(q_m)))));
    g.bench_function("force", |b| {
        b.iter(|| {
            feedback::feedback(&m.feedback, black_box(&x), black_box([0.42, 0.1]), black_box([0.12, -0.03, 0.05]), black_box([0.0, 0.0, 0.4]), jac.as_ref())
        })
    });
    g.bench_function("youbot_ik_clamped_uncached", |b| b.iter(|| robot_proxy::kinematics::ik(youbot, black_box(q_s))));
    g.bench_function("youbot_ik_reachable_uncached", |b| b.iter(|| robot_proxy::kinematics::ik(youbot, black_box(reach_target))));
    g.bench_function("mecanum", |b| b.iter(|| mecanum::wheels_from_twist(base, black_box(0.0), black_box(0.3), black_box(0.2))));
    let mut tr = engaged_pipeline(&stack.haptic);
    let mut ft = t;
    g.bench_function("force_render", |b| {
        b.iter(|| {
            ft += MS;
            let c = ForceCommand { stamp_ns: ft, ..fc };
            tr.force(ft, Some(black_box(&c)))
        })
    });
    let mut tt = TeleopdTick::new(full.clone());
    g.bench_function("teleopd_tick_motion", |b| b.iter(|| tt.tick()));
    let mut tt = TeleopdTick::new(driving.clone());
    g.bench_function("teleopd_tick_carrying_pose", |b| b.iter(|| tt.tick()));
    let mut wt = WholeTick::measured_contact(full.clone());
    g.bench_function("whole_tick_motion_measured_contact", |b| b.iter(|| wt.tick()));
    let mut wt = WholeTick::new(full);
    g.bench_function("whole_tick_motion", |b| b.iter(|| wt.tick()));
    let mut wt = WholeTick::new(driving);
    g.bench_function("whole_tick_carrying_pose", |b| b.iter(|| wt.tick()));
    g.finish();
}

criterion_group!(benches, parts);
criterion_main!(benches);
