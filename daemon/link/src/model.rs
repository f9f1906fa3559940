//! A link between the stations as a model: a one-way delay, jitter about it and a share of
//! packets lost, each packet on its own. The relay applies it to real datagrams; the lockstep
//! loop applies it to samples on simulated time.
//!
//! Jitter is the delay wandering within ±`jitter`, as a path's queues fill and drain: a new
//! level is drawn uniformly every `max(20 ms, 4·jitter)` and the delay moves linearly between
//! levels. So its mean stays the configured delay, and it changes by at most half a ms per ms
//! of time, slower than packets follow one another: nothing is reordered (netem's independent
//! per-packet jitter reorders, and QUIC takes a packet overtaken by three others for lost, which a
//! single route does not do). A packet still never leaves before the one ahead of it, and the
//! delay never goes below zero.

use shm_types::rng::XorShift64;

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LinkParams {
    /// one-way delay, ns
    pub delay_ns: u64,
    /// jitter about it, ± ns
    pub jitter_ns: u64,
    /// share of packets lost, 0..1
    pub loss: f64,
}

impl LinkParams {
    pub const IDEAL: LinkParams = LinkParams { delay_ns: 0, jitter_ns: 0, loss: 0.0 };

    /// Half of `rtt_ms` each way, with `jitter_ms` and `loss` (0..1).
    pub fn from_rtt_ms(rtt_ms: f64, jitter_ms: f64, loss: f64) -> Result<Self, String> {
        if !(rtt_ms.is_finite() && (0.0..=10_000.0).contains(&rtt_ms)) {
            return Err(format!("round trip must be within 0..10000 ms (got {rtt_ms})"));
        }
        if !(jitter_ms.is_finite() && (0.0..=5_000.0).contains(&jitter_ms)) {
            return Err(format!("jitter must be within 0..5000 ms (got {jitter_ms})"));
        }
        if !(loss.is_finite() && (0.0..1.0).contains(&loss)) {
            return Err(format!("loss must be within 0..1, a share, not a percentage (got {loss})"));
        }
        Ok(Self { delay_ns: (rtt_ms * 0.5e6) as u64, jitter_ns: (jitter_ms * 1e6) as u64, loss })
    }
}

/// One direction of the link.
#[derive(Debug, Clone)]
pub struct LinkModel {
    pub p: LinkParams,
    rng: XorShift64,
    last_due: u64,
    /// the jitter's levels (−1..1) at the start and end of the current span, and that span (ns)
    levels: [f64; 2],
    span: [u64; 2],
    pub passed: u64,
    pub lost: u64,
}

impl LinkModel {
    pub fn new(p: LinkParams, seed: u64) -> Self {
        let mut rng = XorShift64::new(seed);
        let levels = [2.0 * rng.next_f64() - 1.0, 2.0 * rng.next_f64() - 1.0];
        Self { p, rng, last_due: 0, levels, span: [0, Self::span_ns(&p)], passed: 0, lost: 0 }
    }

    fn span_ns(p: &LinkParams) -> u64 {
        (4 * p.jitter_ns).max(20_000_000)
    }

    /// The jitter at `now`, −1..1.
    fn level(&mut self, now: u64) -> f64 {
        while now >= self.span[1] {
            let next_end = if now - self.span[1] > Self::span_ns(&self.p) { now } else { self.span[1] };
            self.levels = [self.levels[1], 2.0 * self.rng.next_f64() - 1.0];
            self.span = [next_end, next_end + Self::span_ns(&self.p)];
        }
        let [t0, t1] = self.span;
        let a = (now.saturating_sub(t0)) as f64 / (t1 - t0) as f64;
        self.levels[0] + (self.levels[1] - self.levels[0]) * a
    }

    /// When a packet that enters at `now` leaves, or `None` when it is lost.
    pub fn schedule(&mut self, now: u64) -> Option<u64> {
        if self.p.loss > 0.0 && self.rng.next_f64() < self.p.loss {
            self.lost += 1;
            return None;
        }
        let j = self.p.jitter_ns as f64 * self.level(now);
        let delay = (self.p.delay_ns as f64 + j).max(0.0) as u64;
        let due = (now + delay).max(self.last_due);
        self.last_due = due;
        self.passed += 1;
        Some(due)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    const MS: u64 = 1_000_000;

    #[test]
    fn delay_jitter_and_loss_are_what_was_asked_and_nothing_overtakes() {
        let p = LinkParams::from_rtt_ms(700.0, 35.0, 0.01).unwrap();
        assert_eq!((p.delay_ns, p.jitter_ns), (350 * MS, 35 * MS));
        let mut m = LinkModel::new(p, 7);
        let (mut last, mut sum, mut lo, mut hi) = (0, 0u64, u64::MAX, 0);
        let n = 100_000u64;
        for i in 0..n {
            let now = i * 5 * MS;
            if let Some(due) = m.schedule(now) {
                assert!(due >= last, "packet {i} overtook the one before");
                last = due;
                let d = due - now;
                (sum, lo, hi) = (sum + d, lo.min(d), hi.max(d));
            }
        }
        assert!(m.lost > 800 && m.lost < 1200, "1 % of 100000 lost, give or take (got {})", m.lost);
        let mean = sum as f64 / m.passed as f64 / MS as f64;
        assert!((mean - 350.0).abs() < 2.0, "mean one-way delay {mean} ms");
        assert!(lo >= 315 * MS && hi <= 385 * MS, "within the jitter: {lo}..{hi}");
        assert!(lo < 325 * MS && hi > 375 * MS, "and using it: {lo}..{hi}");
    }

    #[test]
    fn an_ideal_link_passes_everything_at_once_and_bad_numbers_are_refused() {
        let mut m = LinkModel::new(LinkParams::IDEAL, 1);
        assert_eq!(m.schedule(123), Some(123));
        assert!(LinkParams::from_rtt_ms(-1.0, 0.0, 0.0).is_err());
        assert!(LinkParams::from_rtt_ms(100.0, f64::NAN, 0.0).is_err());
        assert!(LinkParams::from_rtt_ms(100.0, 10.0, 1.0).unwrap_err().contains("share"));
    }
}
