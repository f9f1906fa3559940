//! The other station's clock, estimated the way NTP does from four timestamps per exchange:
//! t1 ping sent (here), t2 ping received (there), t3 pong sent (there), t4 pong received (here).
//!
//! offset θ = ((t2 − t1) + (t3 − t4)) / 2 (their clock minus ours), round trip
//! δ = (t4 − t1) − (t3 − t2). A path whose two directions take equally long gives θ exactly;
//! queueing makes one direction longer, so of the last [`WINDOW`] exchanges the one with the
//! smallest δ is trusted (as Sapientia's framework does with 40 exchanges before a run, and NTP's
//! clock filter does continuously). The window slides during the run, so a drifting clock is
//! followed.

/// exchanges kept; at the bridges' 10 Hz probe rate, the last 4 s
pub const WINDOW: usize = 40;
/// pings awaiting their answer: at 50 Hz, a round trip of 1.2 s
pub const OUTSTANDING: usize = 64;

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Exchange {
    offset_ns: i64,
    rtt_ns: u64,
}

/// Why an exchange was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BadExchange {
    /// the pong answers a ping this side never sent (or long ago), or one already answered
    Unknown,
    /// t4 < t1 or t3 < t2: a clock went back, or the numbers are garbage
    Backwards,
}

#[derive(Debug, Clone)]
pub struct ClockSync {
    window: [Exchange; WINDOW],
    len: usize,
    next: usize,
    /// pings sent and not yet answered (their t1, 0: free), oldest overwritten
    outstanding: [u64; OUTSTANDING],
    next_out: usize,
    pub exchanges: u64,
    pub refused: u64,
}

impl Default for ClockSync {
    fn default() -> Self {
        Self { window: [Exchange::default(); WINDOW], len: 0, next: 0, outstanding: [0; OUTSTANDING], next_out: 0, exchanges: 0, refused: 0 }
    }
}

impl ClockSync {
    /// A ping goes out at local time `t1`.
    pub fn sent(&mut self, t1: u64) {
        self.outstanding[self.next_out] = t1;
        self.next_out = (self.next_out + 1) % OUTSTANDING;
    }

    /// The answer to a ping: returns the exchange's round trip, ns.
    pub fn answered(&mut self, t1: u64, t2: u64, t3: u64, t4: u64) -> Result<u64, BadExchange> {
        let slot = self.outstanding.iter().position(|t| *t == t1 && t1 != 0);
        let Some(slot) = slot else {
            self.refused += 1;
            return Err(BadExchange::Unknown);
        };
        if t4 < t1 || t3 < t2 {
            self.refused += 1;
            return Err(BadExchange::Backwards);
        }
        self.outstanding[slot] = 0;
        let (t1, t2, t3, t4) = (t1 as i128, t2 as i128, t3 as i128, t4 as i128);
        let rtt = ((t4 - t1) - (t3 - t2)).max(0) as u64;
        let offset = (((t2 - t1) + (t3 - t4)) / 2).clamp(i64::MIN as i128, i64::MAX as i128) as i64;
        self.window[self.next] = Exchange { offset_ns: offset, rtt_ns: rtt };
        self.next = (self.next + 1) % WINDOW;
        self.len = (self.len + 1).min(WINDOW);
        self.exchanges += 1;
        Ok(rtt)
    }

    fn best(&self) -> Option<Exchange> {
        self.window[..self.len].iter().copied().min_by_key(|e| e.rtt_ns)
    }

    /// Their clock minus ours, ns, once an exchange has been made.
    pub fn offset_ns(&self) -> Option<i64> {
        self.best().map(|e| e.offset_ns)
    }

    /// The round trip of the exchange the offset comes from, ns: the offset is right to within
    /// half of it.
    pub fn best_rtt_ns(&self) -> Option<u64> {
        self.best().map(|e| e.rtt_ns)
    }

    /// Their time `t_remote` in our clock.
    pub fn to_local(&self, t_remote: u64) -> Option<u64> {
        self.offset_ns().map(|o| (t_remote as i128 - o as i128).clamp(0, u64::MAX as i128) as u64)
    }

    /// Our time `t_local` in their clock.
    pub fn to_remote(&self, t_local: u64) -> Option<u64> {
        self.offset_ns().map(|o| (t_local as i128 + o as i128).clamp(0, u64::MAX as i128) as u64)
    }
}

/// The share of recent probes lost, for the view: the last [`RECENT`] probes sent, each marked
/// when answered. Those sent before the first answer (the other station not yet listening) do
/// not count, nor do those still on their way.
#[derive(Debug, Clone)]
pub struct ProbeLoss {
    /// (t1, answered), oldest overwritten; t1 = 0: free
    sent: [(u64, bool); RECENT],
    next: usize,
    first_answered: Option<u64>,
}

/// probes the loss counts over; at the bridges' 10 Hz, the last 5 s
pub const RECENT: usize = 50;

impl Default for ProbeLoss {
    fn default() -> Self {
        Self { sent: [(0, false); RECENT], next: 0, first_answered: None }
    }
}

impl ProbeLoss {
    pub fn sent(&mut self, t1: u64) {
        self.sent[self.next] = (t1, false);
        self.next = (self.next + 1) % RECENT;
    }

    pub fn answered(&mut self, t1: u64) {
        if let Some(p) = self.sent.iter_mut().find(|p| p.0 == t1 && t1 != 0) {
            p.1 = true;
        }
        self.first_answered.get_or_insert(t1);
    }

    /// Of the probes sent before `before` (the newer may still be on their way) and since the
    /// first answer, the share not answered; 0 before any answer.
    pub fn loss(&self, before: u64) -> f64 {
        let Some(first) = self.first_answered else { return 0.0 };
        let old = self.sent.iter().filter(|p| p.0 != 0 && p.0 < before && p.0 >= first);
        let (n, lost) = old.fold((0u32, 0u32), |(n, l), p| (n + 1, l + !p.1 as u32));
        if n == 0 {
            0.0
        } else {
            lost as f64 / n as f64
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    const MS: u64 = 1_000_000;

    /// An exchange over a path of `up` and `down` one-way delays, their clock `offset` ahead,
    /// `hold` spent answering.
    fn exchange(c: &mut ClockSync, t1: u64, offset: i64, up: u64, down: u64, hold: u64) -> Result<u64, BadExchange> {
        c.sent(t1);
        let t2 = (t1 + up) as i64 + offset;
        let t3 = t2 + hold as i64;
        let t4 = (t3 - offset) as u64 + down;
        c.answered(t1, t2 as u64, t3 as u64, t4)
    }

    #[test]
    fn a_symmetric_path_gives_the_offset_exactly_whatever_its_delay() {
        let mut c = ClockSync::default();
        assert_eq!(c.offset_ns(), None);
        let offset = 5_000_000 * MS as i64; // 5000 s ahead, as another host's uptime would be
        assert_eq!(exchange(&mut c, 1000 * MS, offset, 350 * MS, 350 * MS, MS), Ok(700 * MS));
        assert_eq!(c.offset_ns(), Some(offset));
        assert_eq!(c.to_local(c.to_remote(1234).unwrap()), Some(1234));
    }

    #[test]
    fn the_smallest_round_trip_wins_so_queueing_on_one_way_does_not_bias_it() {
        let mut c = ClockSync::default();
        let offset = -3_000 * MS as i64;
        // jitter piled onto the uplink: each of these alone would be off by half its excess
        for (i, extra) in [40, 25, 33, 2, 18].into_iter().enumerate() {
            exchange(&mut c, (10_000 + i as u64 * 100) * MS, offset, (150 + extra) * MS, 150 * MS, 0).unwrap();
        }
        assert_eq!(c.best_rtt_ns(), Some(302 * MS));
        assert_eq!(c.offset_ns(), Some(offset + MS as i64), "off by half the excess of the best exchange only");
    }

    #[test]
    fn the_window_slides_so_a_clock_that_drifts_is_followed() {
        let mut c = ClockSync::default();
        exchange(&mut c, 1000 * MS, 0, MS, MS, 0).unwrap(); // a very fast exchange, long ago
        for i in 0..WINDOW as u64 {
            exchange(&mut c, (2000 + i * 100) * MS, 7 * MS as i64, 5 * MS, 5 * MS, 0).unwrap();
        }
        assert_eq!(c.offset_ns(), Some(7 * MS as i64), "the old exchange left the window");
    }

    #[test]
    fn stray_late_and_backwards_answers_are_refused() {
        let mut c = ClockSync::default();
        assert_eq!(c.answered(1, 2, 3, 4), Err(BadExchange::Unknown), "never sent");
        c.sent(100);
        c.sent(200); // a round trip longer than the probe period: both await their answers
        assert_eq!(c.answered(200, 300, 290, 400), Err(BadExchange::Backwards));
        assert_eq!(c.answered(200, 250, 251, 150), Err(BadExchange::Backwards));
        assert_eq!(c.answered(200, u64::MAX, u64::MAX, 400), Ok(200));
        assert!(c.offset_ns().unwrap() > 0, "a huge offset saturates, it does not wrap");
        assert_eq!(c.answered(200, u64::MAX, u64::MAX, 400), Err(BadExchange::Unknown), "answered twice");
        assert_eq!(c.answered(100, 150, 160, 260), Ok(150), "the earlier ping's answer, late");
        for t in 1000..1000 + OUTSTANDING as u64 {
            c.sent(t);
        }
        c.sent(5000);
        assert_eq!(c.answered(1000, 1001, 1002, 6000), Err(BadExchange::Unknown), "too long ago: its slot went to a newer ping");
        assert_eq!((c.exchanges, c.refused), (2, 5));
    }

    #[test]
    fn the_loss_counts_the_recent_probes_answered_from_the_first_answer_on() {
        let mut l = ProbeLoss::default();
        for t in 1..=5 {
            l.sent(t * MS); // the other station not there yet
        }
        assert_eq!(l.loss(u64::MAX), 0.0, "no answer yet: nothing known");
        for t in 6..=25 {
            l.sent(t * MS);
            if t % 4 != 0 {
                l.answered(t * MS);
            }
        }
        // 6..=25: 20 probes, 5 of them (8, 12, 16, 20, 24) never answered; 1..=5 do not count
        assert!((l.loss(u64::MAX) - 0.25).abs() < 1e-12, "{}", l.loss(u64::MAX));
        // those sent from 24 on may still be on their way: 6..=23, 4 lost of 18
        assert!((l.loss(24 * MS) - 4.0 / 18.0).abs() < 1e-12);
        l.answered(999 * MS); // an answer to a probe long gone changes nothing
        for t in 26..=(25 + RECENT as u64) {
            l.sent(t * MS);
            l.answered(t * MS);
        }
        assert_eq!(l.loss(u64::MAX), 0.0, "the lost ones left the window");
    }
}
