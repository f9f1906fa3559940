//! The task on simulated time: the three processes' pure cores — the haptic pipeline with the
//! simulated operator on the mock device, teleopd's [`Mapper`], robot-proxy's [`Proxy`] on the
//! simulator — stepped together in one loop, 1 ms per haptic tick and the proxy at its rate.
//! The haptic side runs the device's own control loop ([`HapticDevice::control`]) on a
//! [`SimClock`], as the process runs it on the wall clock. Nothing here is real time and
//! nothing crosses shared memory: it runs a 2-minute task in about a second, for the tests and
//! `teleopd task-report`. `teleopd demo` runs the same task with the real processes.
//!
//! Between teleopd and robot-proxy sits a [`Link`]: each command, each feedback sample and each
//! ground truth the operator sees waits its one-way delay ([`teleop_link::model`], the relay's
//! model) or is lost, and arrives stamped with its arrival, as the bridges restamp. The ideal link
//! delivers in the same tick, as one host does. The task's own monitor watches the robot, not
//! the delayed picture.

use crate::stack::StackConfig;
use crate::task::{TaskMonitor, TaskSummary};
use haptic_driver::device::{HapticDevice, MockDevice, ServoAction, SimClock};
use haptic_driver::engage::EngageCounters;
use haptic_driver::pipeline::Pipeline;
use haptic_driver::script::{Script, StylusSource};
use haptic_operator::{Mind, Operator, Phase, Planner, Slips};
use robot_proxy::driver::RobotDriver;
use robot_proxy::proxy::{Proxy, ProxyLimits};
use robot_proxy::sim::driver::SimDriver;
use robot_proxy::sim::world::World;
use robot_proxy::sim::Simulator;
use shm_types::{DeviceStatus, SimTruth};
use std::cell::Cell;
use std::collections::VecDeque;
use std::rc::Rc;
use teleop_core::mapper::Mapper;
use teleop_link::model::{LinkModel, LinkParams};

/// The link between the stations: the same delay, jitter and loss each way.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Link {
    pub params: LinkParams,
    /// the losses' and the jitter's seed
    pub seed: u64,
    /// `Some(scale)`: each channel goes at the bridges' configured rate (`link.command_hz`,
    /// `feedback_hz`, `truth_hz`) times `scale`, never slower than `link.min_hz` and
    /// `min_truth_hz`, as a paced bridge sends (`teleop_link::pace`, a fixed scale where the
    /// bridge's moves); `None`: every sample at the proxy's rate
    pub pace: Option<f64>,
}

impl Link {
    pub const IDEAL: Link = Link { params: LinkParams::IDEAL, seed: 1, pace: None };

    /// `params` with `seed`, every sample at the proxy's rate.
    pub fn new(params: LinkParams, seed: u64) -> Self {
        Self { params, seed, pace: None }
    }

    /// How old a picture that was `age_ns` on the way reads on arrival, µs (0 on one host), as
    /// the operator's bridge sets `SimTruth::age_us`.
    fn picture_lag_us(&self, age_ns: u64) -> u32 {
        if self.params == LinkParams::IDEAL {
            0
        } else {
            SimTruth::lag_us(age_ns)
        }
    }

    /// The period of one channel configured at `hz` with the floor `min_hz`, ns (0: every
    /// sample).
    fn period_ns(&self, hz: f64, min_hz: f64) -> u64 {
        match self.pace {
            Some(scale) => teleop_link::pace::period(scale, (1e9 / hz) as u64, (1e9 / min_hz) as u64),
            None => 0,
        }
    }

    /// The periods of the commands, the feedback and the picture at the bridges' default
    /// rates (`[link]`), ns (0: every sample).
    pub fn periods_ns(&self) -> [u64; 3] {
        let lc = teleop_link::config::LinkConfig::default();
        [self.period_ns(lc.command_hz, lc.min_hz), self.period_ns(lc.feedback_hz, lc.min_hz), self.period_ns(lc.truth_hz, lc.min_truth_hz)]
    }
}

/// One channel one way: samples in flight with when they arrive.
struct Lane<T> {
    model: LinkModel,
    /// (arrival, sending, sample)
    flight: VecDeque<(u64, u64, T)>,
    /// a sample goes only once this long has passed since the last one sent (the newest then:
    /// a latest-value bridge), ns
    period_ns: u64,
    next_ns: u64,
}

impl<T: Copy> Lane<T> {
    fn paced(link: &Link, channel: u64, period_ns: u64) -> Self {
        Self { model: LinkModel::new(link.params, link.seed.wrapping_mul(31).wrapping_add(channel)), flight: VecDeque::new(), period_ns, next_ns: 0 }
    }
    fn send(&mut self, now: u64, v: T) {
        if now < self.next_ns {
            return;
        }
        self.next_ns = now + self.period_ns;
        if let Some(due) = self.model.schedule(now) {
            self.flight.push_back((due, now, v));
        }
    }
    /// The next sample that has arrived by `now`, in order.
    fn arrived(&mut self, now: u64) -> Option<T> {
        self.arrived_aged(now).map(|(v, _)| v)
    }
    /// [`Self::arrived`], with how long it was on the way, ns.
    fn arrived_aged(&mut self, now: u64) -> Option<(T, u64)> {
        let (due, sent, v) = *self.flight.front().filter(|(due, _, _)| *due <= now)?;
        self.flight.pop_front();
        Some((v, due - sent))
    }
}

pub struct LockstepRun {
    pub summary: TaskSummary,
    /// simulated seconds run
    pub seconds: f64,
    pub presses: [u64; 2],
    /// what the operator got wrong or redid
    pub slips: Slips,
    /// why the operator gave up (the task cannot be done), if it did
    pub gave_up: Option<String>,
}

/// The operator, fed the truth the loop hands it between two ticks (as the process's operator
/// reads `sim/truth` at the start of its tick), its plans made at once (the process makes them
/// on a companion thread, a few ms later).
struct Watching {
    op: Operator,
    truth: Rc<Cell<Option<(f64, SimTruth)>>>,
    planner: Planner,
    phase: Rc<Cell<(Phase, Mind)>>,
    /// the engagement the stack shows
    indicator: haptic_driver::engage::Indicator,
}

impl StylusSource for Watching {
    fn sample(&mut self, t_s: f64) -> ([f64; 6], u32) {
        if let Some((t, truth)) = self.truth.take() {
            self.op.perceive(t, &truth);
        }
        self.op.see_engagement(self.indicator.get());
        let out = self.op.sample(t_s);
        self.phase.set((self.op.phase(), self.op.mind()));
        if let Some(req) = self.op.take_request() {
            let plan = self.planner.plan(&req);
            self.op.accept(&plan);
        }
        out
    }

    fn feel(&mut self, f: [f64; 3]) {
        self.op.feel(f)
    }

    /// A plan that failed or a leg re-planned too often: the operator stops, and so does the run.
    fn hand(&self) -> haptic_driver::script::Hand {
        self.op.hand()
    }

    fn finished(&self) -> bool {
        self.op.finished()
    }
}

/// One haptic tick of a lockstep run, for traces and plots.
#[derive(Debug, Clone, Copy)]
pub struct Tick {
    /// simulated seconds since the start
    pub t: f64,
    pub stylus: shm_types::StylusState,
    /// what the mapper commanded, and what the device rendered (the damper included), N
    pub f_e: [f64; 3],
    pub rendered: [f64; 3],
    /// the contact's share of f_e (the rest is the paper's virtual fields), N
    pub f_contact: [f64; 3],
    pub xi: shm_types::Xi,
    pub status: u32,
    /// the base command η (v m/s, ω rad/s) and the arm reference Q_s teleopd sent
    pub eta: [f64; 2],
    pub q_s: [f64; 3],
    /// the robot's distance d the mapper used, m, and the newest ground truth
    pub d: f64,
    /// the newest feedback's contact model (θ1, r, h, k; zeros without one)
    pub contact_surface: [f64; 4],
    pub truth: SimTruth,
    /// what the operator is doing, and thinks
    pub phase: Phase,
    pub mind: Mind,
}

/// Runs the task of `world` with the case in `stack.mapping.case` until it completes or
/// `max_seconds` of simulated time pass.
pub fn run_task(stack: &StackConfig, world: World, max_seconds: f64) -> Result<LockstepRun, String> {
    run_task_with(stack, world, max_seconds, |_| {})
}

/// [`run_task`], showing every tick to `on_tick`.
pub fn run_task_with(stack: &StackConfig, world: World, max_seconds: f64, on_tick: impl FnMut(&Tick)) -> Result<LockstepRun, String> {
    run_task_over(stack, world, max_seconds, Link::IDEAL, on_tick)
}

/// [`run_task_with`] with the two stations apart, joined by `link`.
pub fn run_task_over(stack: &StackConfig, world: World, max_seconds: f64, link: Link, on_tick: impl FnMut(&Tick)) -> Result<LockstepRun, String> {
    stack.validate().map_err(|e| e.to_string())?;
    if let Err(why) = crate::feasibility::check(stack, &world) {
        let summary = TaskMonitor::new(0.0).summary();
        return Ok(LockstepRun { summary, seconds: 0.0, presses: [0; 2], slips: Slips::default(), gave_up: Some(why) });
    }
    let r = &stack.robot;
    let sim = Simulator::new(world, r.youbot.clone(), r.base.clone(), r.sim.clone()).map_err(|e| e.to_string())?;
    let room = sim.world().to_room(r.sim.footprint)?;
    let h = &stack.haptic;
    let mut op = Operator::new(stack.operator(), h.omni.clone(), crate::operator_switching(stack.mapping.case.switching));
    // what the view would show of the link
    op.see_link(link.params.delay_ns as f64 * 2e-9);
    let truth = Rc::new(Cell::new(None));
    let phase = Rc::new(Cell::new((Phase::Waiting, Mind::default())));
    let pipe = Pipeline::new(h, h.nominal_max_force_n);
    let source = Watching { op, truth: truth.clone(), planner: Planner::new(&room), phase: phase.clone(), indicator: pipe.indicator.clone() };
    let watched = |t_s: f64, tr: &SimTruth| truth.set(Some((t_s, *tr)));
    let run = drive(stack, sim, source, pipe, max_seconds, true, &link, &phase, watched, on_tick)?;
    let op = &run.device.source.op;
    let summary = TaskSummary { feel: run.pipe.feel_report(), hand: run.pipe.engage.counters, ..run.monitor.summary() };
    Ok(LockstepRun { summary, seconds: run.seconds, presses: op.presses, slips: op.slips, gave_up: op.gave_up() })
}

/// A scripted stylus ([`Script`], with its `hand` column) driving the robot in `world` for
/// `seconds` of simulated time, every tick shown to `on_tick`: the hardware-in-the-loop tests'
/// lockstep twin. Returns the engagement's counters.
pub fn run_script_with(stack: &StackConfig, world: World, script: Script, seconds: f64, on_tick: impl FnMut(&Tick)) -> Result<EngageCounters, String> {
    stack.validate().map_err(|e| e.to_string())?;
    let r = &stack.robot;
    let sim = Simulator::new(world, r.youbot.clone(), r.base.clone(), r.sim.clone()).map_err(|e| e.to_string())?;
    let pipe = Pipeline::new(&stack.haptic, stack.haptic.nominal_max_force_n);
    let phase = Cell::new((Phase::Waiting, Mind::default()));
    let run = drive(stack, sim, script, pipe, seconds, false, &Link::IDEAL, &phase, |_, _| {}, on_tick)?;
    Ok(run.pipe.engage.counters)
}

/// What [`drive`] leaves behind.
struct Driven<S: StylusSource> {
    device: MockDevice<S, SimClock>,
    pipe: Pipeline,
    monitor: TaskMonitor,
    seconds: f64,
}

/// The loop every lockstep run shares: `source` on the mock device, the pipeline, the mapper,
/// the proxy and the simulator, until `max_seconds` pass (or the task completes, with
/// `until_done`), teleopd and the robot's station joined by `link`. `on_truth` sees the ground
/// truth at the proxy's rate, as it arrives on the operator's station.
#[allow(clippy::too_many_arguments)]
fn drive<S: StylusSource>(
    stack: &StackConfig,
    sim: Simulator,
    source: S,
    mut pipe: Pipeline,
    max_seconds: f64,
    until_done: bool,
    link: &Link,
    phase: &Cell<(Phase, Mind)>,
    mut on_truth: impl FnMut(f64, &SimTruth),
    mut on_tick: impl FnMut(&Tick),
) -> Result<Driven<S>, String> {
    let r = &stack.robot;
    let mut driver = SimDriver::new(sim, r.sim.step_rate_hz);
    let limits = ProxyLimits { deadman_ns: (r.deadman_ms * 1e6) as u64, max_v: r.base.max_v, max_omega: r.base.max_omega };
    let mut proxy = Proxy::new(r.youbot.clone(), limits).with_contact_model(r.contact_model.clone()).with_memory(r.memory.clone(), r.sim.footprint);
    let mut scan = Box::<shm_types::LaserScan>::default();
    let mut core = Mapper::new(&stack.teleopd());
    let h = &stack.haptic;
    let tick_ns = h.period_ns();
    let t0_ns: u64 = 1_000_000_000;
    // the first tick is due one period after the clock's start: at t0
    let clock = SimClock { now_ns: t0_ns - tick_ns };
    let mut device = MockDevice::with_clock(source, h.nominal_max_force_n, tick_ns, clock).with_omni(h.omni.clone());

    let robot_every = (r.period_ns() / tick_ns).max(1);
    let ticks = (max_seconds * 1e9 / tick_ns as f64).ceil() as u64;
    let mut monitor = TaskMonitor::new(0.0);
    let mut fb_seq = 0;
    let (mut last_d, mut last_truth) = (f64::NAN, SimTruth::default());
    let mut last_surface = [0.0; 4];
    let mut n = 0;
    let mut failure = None;
    let [p_command, p_feedback, p_truth] = link.periods_ns();
    let (mut commands, mut feedback, mut seen) = (Lane::paced(link, 1, p_command), Lane::paced(link, 2, p_feedback), Lane::paced(link, 3, p_truth));
    let stop = ServoAction { force: [0.0; 3], stop: true };
    device
        .control(&mut |t| {
            let reading = match &t.reading {
                _ if n >= ticks || (until_done && monitor.completed()) => return stop,
                Ok(r) => *r,
                Err(e) => {
                    failure = Some(e.to_string());
                    return stop;
                }
            };
            let now = t.now_ns;
            let t_s = (now - t0_ns) as f64 * 1e-9;
            let stylus = pipe.stylus_sample(now, &reading, DeviceStatus::Ok);
            core.on_stylus(&stylus, now);
            let out = core.step(now);
            monitor.on_force(&out.force);
            let force = pipe.force(now, Some(&out.force));
            let command = out.command;
            on_tick(&Tick {
                t: t_s,
                stylus,
                f_e: out.force.f_e,
                rendered: force,
                f_contact: out.force.f_contact,
                xi: command.xi,
                status: command.status,
                eta: command.eta,
                q_s: command.q_s,
                d: last_d,
                contact_surface: last_surface,
                truth: last_truth,
                phase: phase.get().0,
                mind: phase.get().1,
            });
            if n % robot_every == 0 {
                commands.send(now, command);
                while let Some(c) = commands.arrived(now) {
                    proxy.on_command(now, &shm_types::RobotCommand { stamp_ns: now, ..c });
                }
                let st = driver.read(now);
                if driver.scan(&mut scan) {
                    proxy.on_scan(now, &scan);
                }
                let dc = proxy.tick(now, &st);
                if let Err(e) = driver.write(now, &dc) {
                    failure = Some(e);
                    return stop;
                }
                fb_seq += 1;
                feedback.send(now, proxy.feedback(fb_seq, now, &st));
                while let Some(fb) = feedback.arrived(now) {
                    last_d = fb.d;
                    last_surface = fb.contact_surface;
                    core.on_feedback(&shm_types::RobotFeedback { stamp_ns: now, ..fb }, now);
                }
                let tr = driver.sim.truth(fb_seq, now, Some(&command));
                last_truth = tr;
                monitor.on_truth(t_s, &tr);
                seen.send(now, tr);
                while let Some((tr, age)) = seen.arrived_aged(now) {
                    // restamped with its arrival, its lag kept, as the operator's bridge does
                    on_truth(t_s, &SimTruth { stamp_ns: now, age_us: link.picture_lag_us(age), ..tr });
                }
            }
            n += 1;
            ServoAction { force, stop: false }
        })
        .map_err(|e| e.to_string())?;
    if let Some(e) = failure {
        return Err(e);
    }
    Ok(Driven { device, pipe, monitor, seconds: (n * tick_ns) as f64 * 1e-9 })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lane_delays_in_order_loses_its_share_and_the_ideal_one_delivers_at_once() {
        let link = Link::new(LinkParams::from_rtt_ms(300.0, 15.0, 0.1).unwrap(), 5);
        let mut lane = Lane::paced(&link, 1, 0);
        let ms = 1_000_000u64;
        let (mut got, mut last) = (Vec::new(), 0u64);
        for i in 0..2000u64 {
            let now = i * 5 * ms;
            lane.send(now, i);
            while let Some((v, on_the_way)) = lane.arrived_aged(now) {
                assert!(v >= last, "in order");
                last = v;
                let age = now - v * 5 * ms;
                assert!((135 * ms..=170 * ms).contains(&age), "150 ms ± 15 ms one way (and a 5 ms tick): {} ms", age / ms);
                // its time on the way, to the ns, and no more than its age at this tick
                assert!(on_the_way <= age && age - on_the_way < 5 * ms, "{on_the_way} ns on the way, {age} ns old");
                assert_eq!(link.picture_lag_us(on_the_way) as u64, on_the_way / 1000);
                got.push(v);
            }
        }
        let lost = 2000 - got.len() - lane.flight.len();
        assert!((120..280).contains(&lost), "a tenth lost: {lost}");
        let mut ideal = Lane::paced(&Link::IDEAL, 1, 0);
        ideal.send(7, 'x');
        assert_eq!(ideal.arrived_aged(7), Some(('x', 0)));
        assert_eq!(Link::IDEAL.picture_lag_us(0), 0, "one host: made here");
        assert_eq!(link.picture_lag_us(0), 1, "across a link a lag is always told");
    }

    #[test]
    fn a_paced_lane_sends_the_configured_rate_times_the_scale_but_never_below_its_floor() {
        let ms = 1_000_000u64;
        let paced = |scale: f64| Link { pace: Some(scale), ..Link::new(LinkParams::from_rtt_ms(100.0, 0.0, 0.0).unwrap(), 5) };
        // 200 Hz at half: every 10 ms; at 9 %: 18 Hz, held at the 20 Hz floor; 50 Hz at 9 %: 10 Hz
        assert_eq!(paced(0.5).period_ns(200.0, 20.0), 10 * ms);
        assert_eq!(paced(0.09).period_ns(200.0, 20.0), 50 * ms);
        assert_eq!(paced(0.09).period_ns(50.0, 10.0), 100 * ms);
        assert_eq!(paced(0.09).periods_ns(), [50 * ms, 50 * ms, 100 * ms], "the bridges' default rates: commands, feedback, picture");
        assert_eq!(paced(1.0).period_ns(200.0, 20.0), 5 * ms);
        assert_eq!(Link::new(LinkParams::IDEAL, 1).period_ns(200.0, 20.0), 0, "unpaced: every sample");
        let link = paced(0.09);
        let mut lane = Lane::paced(&link, 1, link.period_ns(200.0, 20.0));
        let mut got = Vec::new();
        for i in 0..200u64 {
            let now = i * 5 * ms;
            lane.send(now, i);
            while let Some(v) = lane.arrived(now) {
                got.push(v);
            }
        }
        // offered every 5 ms for 1 s, one in ten sent, each 50 ms after the last, delayed 50 ms
        assert_eq!(got, (0..19).map(|k| k * 10).collect::<Vec<_>>());
    }
}
