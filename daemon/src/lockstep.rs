//! The task on simulated time: the three processes' pure cores — the haptic pipeline with the
//! simulated operator on the mock device, teleopd's [`Core`], robot-proxy's [`Proxy`] on the
//! simulator — stepped together in one loop, 1 ms per haptic tick and the proxy at its rate.
//! Nothing here is real time and nothing crosses shared memory: it runs a 2-minute task in
//! about a second, for the tests and `teleopd task-report`. `teleopd demo` runs the same task with
//! the real processes.

use crate::core::Core;
use crate::stack::StackConfig;
use crate::task::{TaskMonitor, TaskSummary};
use haptic_driver::device::{HapticDevice, MockDevice};
use haptic_driver::operator::Operator;
use haptic_driver::pipeline::Pipeline;
use robot_proxy::driver::RobotDriver;
use robot_proxy::proxy::{Proxy, ProxyLimits};
use robot_proxy::sim::world::World;
use robot_proxy::sim::Simulator;
use robot_proxy::sim_driver::SimDriver;
use shm_types::DeviceStatus;

pub struct LockstepRun {
    pub summary: TaskSummary,
    /// simulated seconds run
    pub seconds: f64,
    pub presses: [u64; 2],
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
    let op = Operator::new(h.operator.clone(), h.omni.clone(), stack.mapping.case.switching.operator());
    let mut device = MockDevice::new(op, h.nominal_max_force_n);
    let mut pipe = Pipeline::new(h, h.nominal_max_force_n);

    let t0_ns: u64 = 1_000_000_000;
    let tick_ns = h.period_ns();
    let robot_every = (r.period_ns() / tick_ns).max(1);
    let ticks = (max_seconds * 1e9 / tick_ns as f64).ceil() as u64;
    let mut monitor = TaskMonitor::new(0.0);
    let mut fb_seq = 0;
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
            let truth = driver.sim.truth(fb_seq, now, Some(&command));
            device.source.perceive(t_s, &truth);
            monitor.on_truth(t_s, &truth);
        }
        n += 1;
    }
    Ok(LockstepRun { summary: monitor.summary(), seconds: (n * tick_ns) as f64 * 1e-9, presses: device.source.presses })
}
