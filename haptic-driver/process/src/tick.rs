//! The shared-memory side of one haptic tick, the same for every backend.

use crate::telemetry::{self, TickRecord};
use haptic_driver::answer::{self, AnswerPort, WaitMode};
use haptic_driver::device::Reading;
use haptic_driver::pipeline::Pipeline;
use iceoryx2::port::listener::Listener;
use shm_types::ipc::{send, Inbox, Svc};
use shm_types::{DeviceStatus, ForceCommand, StylusState};

/// The shared-memory side of one tick, the same for every backend: publish the stylus sample,
/// wait (up to the budget) for the force answering it, hand telemetry over. No allocation, no
/// lock, no log.
pub struct Tick {
    pub pipe: Pipeline,
    pub stylus_pub: shm_types::ipc::Pub<StylusState>,
    pub wake: iceoryx2::port::notifier::Notifier<Svc>,
    pub forces: Inbox<ForceCommand>,
    /// teleopd's force event; only with [`WaitMode::Block`] and a budget (unread, its
    /// notifications would pile up in the socket)
    pub answered: Option<Listener<Svc>>,
    pub answer_wait_ns: u64,
    pub answer_mode: WaitMode,
    pub tele: telemetry::TelemetryTx,
    pub period_ns: u64,
    pub last_tick: u64,
    pub published: u64,
    pub send_errors: u64,
    pub rejected_before: u64,
    /// the stylus sample the rendered force answers
    pub answered_seq: u64,
}

impl Tick {
    /// The ports on `ipc`'s services, counters at zero. `wait_ns` is the answer budget; the force
    /// event is listened to only when `mode` blocks on it and the budget is positive.
    pub fn open(ipc: &shm_types::ipc::Ipc, pipe: Pipeline, tele: telemetry::TelemetryTx, wait_ns: u64, mode: WaitMode, period_ns: u64) -> anyhow::Result<Tick> {
        let n = &ipc.names;
        Ok(Tick {
            pipe,
            stylus_pub: ipc.publisher::<StylusState>(&n.stylus())?,
            wake: ipc.notifier(&n.stylus_event())?,
            forces: Inbox::<ForceCommand>::new(ipc.subscriber(&n.force())?),
            answered: if mode == WaitMode::Block && wait_ns > 0 { Some(ipc.listener(&n.force_event())?) } else { None },
            answer_wait_ns: wait_ns,
            answer_mode: mode,
            tele,
            period_ns,
            last_tick: 0,
            published: 0,
            send_errors: 0,
            rejected_before: 0,
            answered_seq: 0,
        })
    }
}

/// The force port as [`answer::await_answer`] sees it.
struct Port<'a> {
    forces: &'a mut Inbox<ForceCommand>,
    answered: Option<&'a Listener<Svc>>,
}

impl AnswerPort for Port<'_> {
    fn poll(&mut self, now_ns: u64) -> Option<ForceCommand> {
        self.forces.poll(now_ns)
    }

    fn sleep(&mut self, timeout_ns: u64) {
        let Some(l) = self.answered else { return std::hint::spin_loop() };
        if shm_types::ipc::wait_readable(l, timeout_ns) {
            let _ = l.try_wait(|_| {});
        }
    }

    fn now_ns(&mut self) -> u64 {
        shm_types::now_ns()
    }
}

impl Tick {
    /// One tick at time `t0` (its deadline was `deadline`): returns the force to render.
    pub fn step(&mut self, t0: u64, deadline: u64, reading: &Reading) -> [f64; 3] {
        let s = self.pipe.stylus_sample(t0, reading, DeviceStatus::Ok);
        if send(&self.stylus_pub, s).is_ok() {
            self.published += 1;
            let _ = self.wake.notify();
        } else {
            self.send_errors += 1;
        }
        // A stale force means teleopd is missing: no answer will come, so no wait.
        let stale = self.pipe.renderer.is_stale(t0);
        let sent = if self.answer_wait_ns > 0 && !stale { shm_types::now_ns() } else { t0 };
        let mut port = Port { forces: &mut self.forces, answered: self.answered.as_ref() };
        let a = answer::await_answer(&mut port, s.seq, sent, self.answer_wait_ns, self.answer_mode, stale);
        if let Some(c) = &a.cmd {
            self.answered_seq = c.stylus_seq;
        }
        let f = self.pipe.force(t0, a.cmd.as_ref());
        let t1 = shm_types::now_ns();
        let rejected = self.forces.counts().rejected;
        let live = !self.pipe.renderer.is_stale(t0);
        self.tele.push(TickRecord {
            t_ns: t0,
            stylus_seq: s.seq,
            force: f,
            period_ns: t0.saturating_sub(self.last_tick),
            // the tick's own work: the wait is reported apart
            compute_ns: (t1 - t0).saturating_sub(a.wait_ns),
            // started later than one whole period past its deadline
            overrun: t0.saturating_sub(deadline) > self.period_ns,
            force_received: a.cmd.is_some(),
            force_rejected: rejected - self.rejected_before,
            force_stale: !live,
            same_tick: a.same_tick,
            waited: a.waited,
            wait_ns: a.wait_ns,
            // ticks between this sample and the one the rendered force answers
            lag_ticks: if live { s.seq.saturating_sub(self.answered_seq) } else { u64::MAX },
            passivity: self.pipe.renderer.passivity(),
            feel: self.pipe.feel.closed(),
        });
        self.rejected_before = rejected;
        self.last_tick = t0;
        f
    }

    /// A last sample saying the device stops or failed.
    pub fn last_sample(&mut self, status: DeviceStatus) {
        let s = self.pipe.stylus_sample(shm_types::now_ns(), &Reading::default(), status);
        let _ = send(&self.stylus_pub, s);
    }
}
