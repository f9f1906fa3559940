//! Same-tick closure: after publishing its stylus sample the tick waits, up to a budget, for the
//! force command that answers that very sample (`ForceCommand::stylus_seq`), so the hand feels
//! the answer to where it is now rather than to where it was one period ago. The logic is here,
//! apart from the ports, so it can be tested on a fake clock; the process gives it the force
//! inbox, the force event listener and CLOCK_MONOTONIC.

use serde::{Deserialize, Serialize};
use shm_types::ForceCommand;

/// How the tick waits for its answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WaitMode {
    /// sleep on teleopd's force event (a listener wait with the remaining budget as timeout):
    /// the CPU is free for teleopd meanwhile, so both may share one CPU
    #[default]
    Block,
    /// poll the force port in a loop: no wake-up of our own, but a SCHED_FIFO spinner starves a
    /// teleopd that lands on its CPU for the whole budget
    Spin,
}

/// What the tick needs from the process: the force port, a way to wait and the clock.
pub trait AnswerPort {
    /// The newest admitted force command that arrived since the last call.
    fn poll(&mut self, now_ns: u64) -> Option<ForceCommand>;
    /// Sleep until teleopd says a force is out or `timeout_ns` passed ([`WaitMode::Block`]).
    fn sleep(&mut self, timeout_ns: u64);
    fn now_ns(&mut self) -> u64;
}

/// One tick's answer.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Answer {
    /// the newest force command taken this tick (this tick's answer, or an older one)
    pub cmd: Option<ForceCommand>,
    /// `cmd` answers this tick's own stylus sample
    pub same_tick: bool,
    /// the tick waited (the budget is set and the force was not stale)
    pub waited: bool,
    /// how long it waited, ns (0 when it did not)
    pub wait_ns: u64,
}

/// Takes the newest force command and, unless `skip` (the force is stale: teleopd is missing, so
/// no answer will come) or `budget_ns` is 0, waits until the command answering `seq` is in or
/// the budget, counted from `sent_ns` (when the sample went out), is spent.
pub fn await_answer(port: &mut impl AnswerPort, seq: u64, sent_ns: u64, budget_ns: u64, mode: WaitMode, skip: bool) -> Answer {
    let mut a = Answer { cmd: port.poll(sent_ns), ..Default::default() };
    a.same_tick = a.cmd.is_some_and(|c| c.stylus_seq == seq);
    if a.same_tick || skip || budget_ns == 0 {
        return a;
    }
    a.waited = true;
    let deadline = sent_ns.saturating_add(budget_ns);
    let mut now = port.now_ns();
    while now < deadline {
        match mode {
            WaitMode::Block => port.sleep(deadline - now),
            WaitMode::Spin => std::hint::spin_loop(),
        }
        now = port.now_ns();
        if let Some(c) = port.poll(now) {
            a.cmd = Some(c);
            if c.stylus_seq == seq {
                // A tick preempted in its wait wakes past the deadline and may find an answer
                // made after it: rendered (it is the newest), but not in time. teleopd stamps
                // its force when it computes it, on this host's clock.
                a.same_tick = c.stamp_ns <= deadline;
                break;
            }
        }
    }
    a.wait_ns = now.saturating_sub(sent_ns);
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fake teleopd on a fake clock: it answers stylus sample `seq` at `sent + delay_ns`
    /// (never, if None); every sleep or spin advances the clock.
    struct Fake {
        t: u64,
        sent: u64,
        seq: u64,
        delay_ns: Option<u64>,
        /// an answer to the previous sample, already in the port when the tick starts
        older: Option<ForceCommand>,
        answered: bool,
        sleeps: u32,
        step_ns: u64,
    }

    impl Fake {
        fn new(delay_ns: Option<u64>) -> Self {
            Self { t: SENT, sent: SENT, seq: 7, delay_ns, older: None, answered: false, sleeps: 0, step_ns: 1_000 }
        }
    }

    fn cmd(stylus_seq: u64, stamp_ns: u64) -> ForceCommand {
        ForceCommand { seq: stylus_seq, stamp_ns, stylus_seq, f_e: [0.1, 0.0, 0.0], ..Default::default() }
    }

    impl AnswerPort for Fake {
        fn poll(&mut self, now_ns: u64) -> Option<ForceCommand> {
            if let Some(o) = self.older.take() {
                return Some(o);
            }
            match self.delay_ns {
                Some(d) if !self.answered && now_ns >= self.sent + d => {
                    self.answered = true;
                    Some(cmd(self.seq, self.sent + d))
                }
                _ => None,
            }
        }
        fn sleep(&mut self, timeout_ns: u64) {
            self.sleeps += 1;
            // woken by the answer, or by the timeout
            let wake = match self.delay_ns {
                Some(d) if !self.answered => (self.sent + d).min(self.t + timeout_ns),
                _ => self.t + timeout_ns,
            };
            self.t = wake.max(self.t);
        }
        fn now_ns(&mut self) -> u64 {
            self.t += self.step_ns / 10;
            self.t
        }
    }

    const BUDGET: u64 = 300_000;
    const SENT: u64 = 1_000_000;

    #[test]
    fn an_answer_within_the_budget_is_rendered_the_same_tick() {
        for mode in [WaitMode::Block, WaitMode::Spin] {
            let mut f = Fake::new(Some(40_000));
            let a = await_answer(&mut f, 7, SENT, BUDGET, mode, false);
            assert!(a.same_tick && a.waited, "{mode:?}: {a:?}");
            assert_eq!(a.cmd.unwrap().stylus_seq, 7);
            assert!((40_000..41_000).contains(&a.wait_ns), "{mode:?}: waited {} ns", a.wait_ns);
        }
    }

    #[test]
    fn a_late_answer_is_a_miss_and_the_wait_ends_at_the_budget() {
        for mode in [WaitMode::Block, WaitMode::Spin] {
            let mut f = Fake::new(Some(BUDGET + 50_000));
            f.older = Some(cmd(6, 999_000));
            let a = await_answer(&mut f, 7, SENT, BUDGET, mode, false);
            assert!(!a.same_tick && a.waited);
            // the previous tick's answer is what gets rendered
            assert_eq!(a.cmd.unwrap().stylus_seq, 6);
            assert!((BUDGET..BUDGET + 1_000).contains(&a.wait_ns), "{mode:?}: waited {} ns", a.wait_ns);
        }
    }

    #[test]
    fn an_older_answer_arriving_during_the_wait_does_not_end_it() {
        // the answer to sample 6 arrives late, inside this tick's wait; 7's comes after it
        struct TwoAnswers(Fake, Vec<(u64, ForceCommand)>);
        impl AnswerPort for TwoAnswers {
            fn poll(&mut self, now: u64) -> Option<ForceCommand> {
                let i = self.1.iter().position(|(t, _)| *t <= now)?;
                Some(self.1.remove(i).1)
            }
            fn sleep(&mut self, timeout: u64) {
                let next = self.1.first().map_or(u64::MAX, |(t, _)| *t);
                self.0.t = next.min(self.0.t + timeout);
            }
            fn now_ns(&mut self) -> u64 {
                self.0.now_ns()
            }
        }
        let f = Fake::new(None);
        let s = f.sent;
        let mut p = TwoAnswers(f, vec![(s + 10_000, cmd(6, s + 10_000)), (s + 60_000, cmd(7, s + 60_000))]);
        let a = await_answer(&mut p, 7, s, BUDGET, WaitMode::Block, false);
        assert!(a.same_tick);
        assert_eq!(a.cmd.unwrap().stylus_seq, 7);
        assert!(a.wait_ns >= 60_000);
    }

    #[test]
    fn a_tick_that_oversleeps_its_budget_renders_a_late_answer_as_a_miss() {
        // preempted in its wait: the sleep returns 2 ms after it began, and the answer made at
        // 1.5 ms is in the port by then
        struct Oversleeps(Fake);
        impl AnswerPort for Oversleeps {
            fn poll(&mut self, now: u64) -> Option<ForceCommand> {
                self.0.poll(now)
            }
            fn sleep(&mut self, _timeout: u64) {
                self.0.t += 2_000_000;
            }
            fn now_ns(&mut self) -> u64 {
                self.0.now_ns()
            }
        }
        for (delay, in_time) in [(1_500_000, false), (BUDGET - 1_000, true)] {
            let mut p = Oversleeps(Fake::new(Some(delay)));
            let a = await_answer(&mut p, 7, SENT, BUDGET, WaitMode::Block, false);
            assert_eq!(a.cmd.unwrap().stylus_seq, 7, "the newest force is rendered");
            assert_eq!(a.same_tick, in_time, "answer made {delay} ns after the sample: {a:?}");
            assert!(a.waited && a.wait_ns >= 2_000_000);
        }
    }

    #[test]
    fn a_stale_force_or_a_zero_budget_costs_no_wait() {
        for (budget, skip) in [(BUDGET, true), (0, false)] {
            let mut f = Fake::new(None);
            let t_before = f.t;
            let a = await_answer(&mut f, 7, SENT, budget, WaitMode::Block, skip);
            assert!(!a.waited && !a.same_tick && a.cmd.is_none() && a.wait_ns == 0);
            assert_eq!((f.sleeps, f.t), (0, t_before), "not even the clock was read");
        }
    }

    #[test]
    fn an_answer_already_in_needs_no_wait() {
        let mut f = Fake::new(Some(0));
        let a = await_answer(&mut f, 7, SENT, BUDGET, WaitMode::Block, false);
        assert!(a.same_tick && !a.waited && a.wait_ns == 0 && f.sleeps == 0);
    }

    #[test]
    fn a_dead_teleopd_costs_the_budget_until_the_force_is_stale_then_nothing() {
        // With no answers the renderer turns stale after stale_after_ms; from then on the tick
        // is told to skip. Over 20 ticks with stale after 5: 5 waits of the budget, 15 free.
        let stale_after_ticks = 5;
        let (mut waited, mut total_ns) = (0, 0);
        for tick in 0..20u64 {
            let mut f = Fake::new(None);
            let a = await_answer(&mut f, 7 + tick, SENT, BUDGET, WaitMode::Block, tick >= stale_after_ticks);
            waited += a.waited as u32;
            total_ns += a.wait_ns;
        }
        assert_eq!(waited, 5);
        assert!(total_ns < 5 * (BUDGET + 1_000), "{total_ns}");
    }
}
