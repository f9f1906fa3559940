//! The task on simulated time: the three processes' pure cores — the haptic pipeline with the
//! simulated operator on the mock device, teleopd's [`Core`], robot-proxy's [`Proxy`] on the
//! simulator — stepped together in one loop, 1 ms per haptic tick and the proxy at its rate.
//! Nothing here is real time and nothing crosses shared memory: it runs a 2-minute task in
//! about a second, for tests and parameter sweeps. `teleopd demo` runs the same task with
//! the real processes.

use crate::core::Core;
use crate::stack::StackConfig;
use crate::task::{TaskMonitor, TaskSummary};
use haptic_driver::device::{HapticDevice, MockDevice};
use haptic_driver::operator::{Operator, Phase, Switching};
use haptic_driver::pipeline::Pipeline;
use robot_proxy::driver::RobotDriver;
use robot_proxy::proxy::{Proxy, ProxyLimits};
use robot_proxy::sim::world::World;
use robot_proxy::sim::Simulator;
use robot_proxy::sim_driver::SimDriver;
use shm_types::{DeviceStatus, RobotCommand, SimTruth};


/// One row of the 10 Hz trace.
#[derive(Debug, Clone, Copy)]
pub struct TraceRow {
    pub t: f64,
    pub phase: Phase,
    pub truth: SimTruth,
    pub command: RobotCommand,
    pub force: [f64; 3],
}

pub struct LockstepRun {
    pub summary: TaskSummary,
    /// simulated seconds run
    pub seconds: f64,
    pub trace: Vec<TraceRow>,
    pub presses: [u64; 2],
}

/// The operator's idea of the case's switching.
pub fn switching_of(stack: &StackConfig) -> Switching {
    match stack.mapping.case.switching {
        crate::cases::Switching::Manual => Switching::Manual,
        crate::cases::Switching::Automatic => Switching::Automatic,
    }
}

/// Runs the task of `world` with the case in `stack.mapping.case` until it completes or
/// `max_seconds` of simulated time pass.
pub fn run_task(stack: &StackConfig, world: World, max_seconds: f64) -> Result<LockstepRun, String> {
    stack.validate().map_err(|e| e.to_string())?;
    let r = &stack.robot;
    let sim = Simulator::new(world, r.youbot.clone(), r.base.clone(), r.sim.clone()).map_err(|e| e.to_string())?;
    let mut driver = SimDriver::new(sim, r.sim.step_rate_hz);
    let limits = ProxyLimits { deadman_ns: (r.deadman_ms * 1e6) as u64, max_v: r.base.max_v, max_omega: r.base.max_omega };
    let mut proxy = Proxy::new(r.youbot.clone(), limits);
    let mut core = Core::new(stack);
    let h = &stack.haptic;
    let op = Operator::new(h.operator.clone(), h.omni.clone(), switching_of(stack));
    let mut device = MockDevice::new(op, h.nominal_max_force_n);
    let mut pipe = Pipeline::new(h, h.nominal_max_force_n);

    let t0_ns: u64 = 1_000_000_000;
    let tick_ns = h.period_ns();
    let robot_every = (r.period_ns() / tick_ns).max(1);
    let ticks = (max_seconds * 1e9 / tick_ns as f64).ceil() as u64;
    let mut monitor = TaskMonitor::new(0.0);
    let mut fb_seq = 0;
    let mut trace = Vec::new();
    let mut last_truth = SimTruth::default();
    let mut n = 0;
    while n < ticks && !monitor.completed() {
        let now = t0_ns + n * tick_ns;
        let t_s = (n * tick_ns) as f64 * 1e-9;
        let reading = device.read(t_s).map_err(|e| e.to_string())?;
        let stylus = pipe.stylus_sample(now, &reading, DeviceStatus::Ok);
        core.on_stylus(&stylus, now);
        let out = core.step(now);
        monitor.on_force(&out.force);
        let force = pipe.force(now, Some(&out.force));
        device.write_force(force).map_err(|e| e.to_string())?;
        let command = out.command;

        if n % robot_every == 0 {
            proxy.on_command(now, &command);
            let st = driver.state(now);
            let dc = proxy.tick(now, &st);
            driver.command(now, &dc)?;
            fb_seq += 1;
            core.on_feedback(&proxy.feedback(fb_seq, now, &st, true), now);
            let mut truth = driver.sim.truth();
            truth.seq = fb_seq;
            truth.stamp_ns = now;
            truth.command_mode = command.mode;
            truth.xi = command.xi;
            device.source.perceive(t_s, &truth);
            monitor.on_truth(t_s, &truth);
            last_truth = truth;
        }
        if n % 100 == 0 {
            trace.push(TraceRow { t: t_s, phase: device.source.phase(), truth: last_truth, command, force });
        }
        n += 1;
    }
    Ok(LockstepRun { summary: monitor.summary(), seconds: (n * tick_ns) as f64 * 1e-9, trace, presses: device.source.presses })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cases::Case;

    fn stack(case: Case) -> StackConfig {
        let mut s = StackConfig::default();
        s.mapping.case = case.config();
        s
    }

    fn world(name: &str) -> World {
        let text = std::fs::read_to_string(format!("{}/../config/worlds/{name}.toml", env!("CARGO_MANIFEST_DIR"))).unwrap();
        World::from_toml_str(&text).unwrap()
    }

    /// `cargo test -p daemon --lib sweep -- --ignored --nocapture`: every case on every world.
    #[test]
    #[ignore]
    fn sweep() {
        let worlds: Vec<String> = std::env::var("WORLDS").unwrap_or("default,narrow,far".into()).split(',').map(String::from).collect();
        let cases: Vec<Case> = std::env::var("CASES").unwrap_or("S1,S2,C2,C3,C4".into()).split(',').map(|c| c.parse().unwrap()).collect();
        for w in &worlds {
            for &c in &cases {
                let run = run_task(&stack(c), world(w), 900.0).unwrap();
                eprintln!("{w:8} {:3} {:?} presses {:?}", c.name(), run.summary, run.presses);
                if std::env::var("TRACE").is_ok() {
                    for r in run.trace.iter().step_by(std::env::var("STEP").ok().and_then(|s| s.parse().ok()).unwrap_or(20)) {
                        eprintln!(
                            "  {:6.1} {:?} pose ({:+.2} {:+.2} {:+.2}) ee ({:+.3} {:+.3} {:+.3}) tgt ({:+.3} {:+.3} {:+.3}) fl {} mode {} xi_v {:.2} eta ({:+.3} {:+.3}) clr {:.2}",
                            r.t, r.phase, r.truth.pose[0], r.truth.pose[1], r.truth.pose[2], r.truth.ee[0], r.truth.ee[1], r.truth.ee[2],
                            r.truth.target[0], r.truth.target[1], r.truth.target[2], r.truth.flags, r.command.mode, r.command.xi.xi_v,
                            r.command.eta[0], r.command.eta[1], r.truth.clearance
                        );
                    }
                }
            }
        }
    }
}
