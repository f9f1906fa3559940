//! How fast a bridge may send: a delay-based rate control (in the manner of LEDBAT, RFC 6817) on
//! the one-way delay of its own clock probes.
//!
//! QUIC's congestion control (loss-based, Cubic in quinn) gives a lossy long link only a few
//! packets per round trip; what a sender offers beyond that waits in the QUIC connection's send
//! queue, so every later sample arrives later still (SPEC 8). Neither Zenoh nor quinn tells how
//! full that queue is, but the probes wait in it too: their one-way delay t2 − t1 (the other
//! station's clock at arrival minus ours at sending) is the path's delay plus this side's queue
//! plus a constant clock offset. Its smallest value over the last [`BUCKETS`]·[`BUCKET_NS`] is
//! taken for the empty queue, so the difference is the queue this bridge built, whichever clock is
//! ahead, and without the other direction's queue (the other bridge's to mind).
//!
//! The rate is a scale (`min_scale`..1) on every outbound channel's configured rate.
//! - A queue above the target cuts it, at most once per round trip plus the queue's own wait (a
//!   cut shows no sooner). The queue grows at (offered − carried)/carried, so the cut offers
//!   [`DRAIN`] times what the link carried, and the queue drains.
//! - Below the target it grows in proportion to the room left, by up to [`GAIN`] per round trip
//!   ([`SLOW_START_GAIN`] until a queue first forms), so a long link grows slowly and a LAN at once.
//!
//! The target is `max(target_ns, target_share · base round trip)`, 25 ms and a quarter: above
//! the wander of a path's delay (±10 % of a round trip's worth of jitter spans a fifth of it), so
//! that jitter alone does not throttle the link. A long link thus carries up to a quarter of its
//! round trip of queue at the peaks: the price of learning, a round trip late, what it carries.

/// how long one bucket of the base delay's history covers, ns
pub const BUCKET_NS: u64 = 2_000_000_000;
/// buckets of history: the base delay is the smallest of the last 40 s
pub const BUCKETS: usize = 20;
/// over the target: offer this share of what the link carried, and cut by at most half at once
pub const DRAIN: f64 = 0.85;
pub const DECREASE_MAX: f64 = 0.5;
/// the largest multiplicative increase per round trip, until the queue first passed the target
/// and after
pub const SLOW_START_GAIN: f64 = 0.25;
pub const GAIN: f64 = 0.08;
/// a round trip shorter than this counts as this long for the increase (a LAN's 0.1 ms would
/// make the step as large as it wants)
const MIN_RTT_NS: u64 = 10_000_000;
/// longer gaps between answers count as this long (a link back from silence starts gently)
const MAX_DT_NS: u64 = 1_000_000_000;
/// answered probes kept for the queue's growth, and the shortest span it is taken over
const HISTORY: usize = 32;
const MIN_SPAN_NS: u64 = 200_000_000;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaceParams {
    /// the smallest share of the configured rates
    pub min_scale: f64,
    /// the queueing delay allowed at least, ns
    pub target_ns: u64,
    /// and at least this share of the base round trip
    pub target_share: f64,
}

impl Default for PaceParams {
    fn default() -> Self {
        Self { min_scale: 0.02, target_ns: 25_000_000, target_share: 0.25 }
    }
}

#[derive(Debug, Clone)]
pub struct Pacer {
    p: PaceParams,
    scale: f64,
    /// the smallest t2 − t1 per bucket (i64::MAX: empty); `cur` is filling, from `bucket_start`
    mins: [i64; BUCKETS],
    cur: usize,
    bucket_start: u64,
    last_update: Option<u64>,
    last_decrease: u64,
    /// the queue this side built, as of the last answered probe, ns
    pub queue_ns: u64,
    pub decreases: u64,
    slow_start: bool,
    /// (t1, queue) of the last answered probes
    history: [Option<(u64, u64)>; HISTORY],
    next_history: usize,
}

impl Pacer {
    /// Starts at `min_scale`: nothing is known of the path before the first answer.
    pub fn new(p: PaceParams) -> Self {
        Self {
            p,
            scale: p.min_scale,
            mins: [i64::MAX; BUCKETS],
            cur: 0,
            bucket_start: 0,
            last_update: None,
            last_decrease: 0,
            queue_ns: 0,
            decreases: 0,
            slow_start: true,
            history: [None; HISTORY],
            next_history: 0,
        }
    }

    pub fn scale(&self) -> f64 {
        self.scale
    }

    pub fn target_ns(&self, base_rtt_ns: u64) -> u64 {
        self.p.target_ns.max((self.p.target_share * base_rtt_ns as f64) as u64)
    }

    fn base_delay(&mut self, now: u64, fwd: i64) -> i64 {
        if self.last_update.is_none() {
            self.bucket_start = now;
        }
        while now >= self.bucket_start + BUCKET_NS {
            self.bucket_start += BUCKET_NS;
            self.cur = (self.cur + 1) % BUCKETS;
            self.mins[self.cur] = i64::MAX;
            // a long silence: nothing of before is worth keeping but the last bucket
            if now - self.bucket_start > BUCKET_NS * BUCKETS as u64 {
                self.bucket_start = now;
            }
        }
        self.mins[self.cur] = self.mins[self.cur].min(fwd);
        *self.mins.iter().min().expect("BUCKETS > 0")
    }

    /// A probe sent at `t1` (this station's clock) arrived at `t2` (the other's), answered at
    /// local time `now`; `rtt_ns` is the round trip the clock estimate trusts (its smallest).
    pub fn answered(&mut self, now: u64, t1: u64, t2: u64, rtt_ns: u64) {
        let fwd = (t2 as i128 - t1 as i128).clamp(i64::MIN as i128 / 2, i64::MAX as i128 / 2) as i64;
        let base = self.base_delay(now, fwd);
        self.queue_ns = (fwd - base) as u64;
        let dt = self.last_update.map_or(0, |t| now.saturating_sub(t)).min(MAX_DT_NS);
        self.last_update = Some(now);
        let target = self.target_ns(rtt_ns);
        let rtt = rtt_ns.max(MIN_RTT_NS);
        let growth = self.growth(t1, self.queue_ns, MIN_SPAN_NS);
        // a queue that begins to form ends the fast start (as HyStart does), before it overshoots
        if self.queue_ns > target / 2 {
            self.slow_start = false;
        }
        if self.queue_ns > target {
            self.slow_start = false;
            // a cut shows in the queue a round trip and the queue's own wait later
            if now.saturating_sub(self.last_decrease) > rtt + self.queue_ns {
                // the queue grows at (offered − carried) / carried: offer DRAIN times what the
                // link carried, so that it drains
                let cut = (DRAIN / (1.0 + growth.max(0.0))).clamp(DECREASE_MAX, DRAIN);
                self.scale = (self.scale * cut).max(self.p.min_scale);
                self.last_decrease = now;
                self.decreases += 1;
            }
        } else if now.saturating_sub(self.last_decrease) > rtt {
            let room = 1.0 - self.queue_ns as f64 / target as f64;
            let gain = if self.slow_start { SLOW_START_GAIN } else { GAIN };
            self.scale = (self.scale * (1.0 + gain * room * dt as f64 / rtt as f64)).min(1.0);
        }
    }

    /// How fast the queue grew over the last `span`, s per s (0 when unknown).
    fn growth(&mut self, t1: u64, q: u64, span: u64) -> f64 {
        let then = self.history.iter().flatten().filter(|(t, _)| t1.saturating_sub(*t) <= span).min_by_key(|(t, _)| *t).copied();
        self.history[self.next_history] = Some((t1, q));
        self.next_history = (self.next_history + 1) % HISTORY;
        match then {
            Some((t, q0)) if t1 > t => (q as f64 - q0 as f64) / (t1 - t) as f64,
            _ => 0.0,
        }
    }

    /// The period of a channel configured at `period_ns`, at the current scale, but never longer
    /// than `floor_ns`.
    pub fn period(&self, period_ns: u64, floor_ns: u64) -> u64 {
        period(self.scale, period_ns, floor_ns)
    }
}

/// [`Pacer::period`] at `scale` (for a sender on another thread than the pacer's).
pub fn period(scale: f64, period_ns: u64, floor_ns: u64) -> u64 {
    ((period_ns as f64 / scale) as u64).min(floor_ns.max(period_ns))
}

#[cfg(test)]
mod tests {
    use super::*;
    const MS: u64 = 1_000_000;

    /// A bottleneck of `capacity` packets per second with a one-way delay; a sender that offers
    /// `rate · scale` packets per second, probing 10 times a second. Returns the queue delays seen
    /// after the first `settle` seconds and the mean scale then.
    fn run(rtt_ms: u64, rate: f64, capacity: f64, jitter_ms: f64, seconds: u64, offset: i64) -> (Vec<u64>, f64) {
        let (delay, settle) = (rtt_ms * MS / 2, 20 * 1000 * MS);
        let mut p = Pacer::new(PaceParams::default());
        let mut backlog = 0.0f64; // packets waiting
        let (step, mut now) = (MS, 0u64);
        let mut probes: std::collections::VecDeque<(u64, u64, u64)> = Default::default(); // t1, t2, answer time
        let (mut queues, mut scales) = (Vec::new(), Vec::new());
        while now < seconds * 1000 * MS {
            backlog = (backlog + rate * p.scale() * 1e-3 - capacity * 1e-3).max(0.0);
            if now % (100 * MS) == 0 {
                let wait = (backlog / capacity * 1e9) as u64;
                let j = (jitter_ms * ((now as f64 / 400e6).sin())) * MS as f64;
                let t2 = (now + delay + wait) as i64 + j as i64 + offset;
                probes.push_back((now, t2 as u64, now + 2 * delay + wait));
            }
            while probes.front().is_some_and(|(_, _, at)| *at <= now) {
                let (t1, t2, _) = probes.pop_front().unwrap();
                p.answered(now, t1, t2, rtt_ms * MS);
                if now > settle {
                    queues.push(p.queue_ns);
                    scales.push(p.scale());
                }
            }
            now += step;
        }
        let mean = scales.iter().sum::<f64>() / scales.len() as f64;
        (queues, mean)
    }

    #[test]
    fn a_link_that_carries_less_than_offered_gets_a_bounded_queue_and_uses_what_it_carries() {
        // 250 packets/s offered, 40 carried (a lossy 700 ms round trip's congestion window)
        for (rtt, offset) in [(700, 0i64), (300, 5_000_000_000_000), (100, -123_456_789)] {
            let (q, scale) = run(rtt, 250.0, 40.0, 0.0, 120, offset);
            let worst = *q.iter().max().unwrap();
            let target = (rtt as f64 * 0.25).max(25.0);
            assert!((worst as f64) < 4.0 * target * MS as f64, "{rtt} ms: the queue stays near its target ({} ms)", worst / MS);
            // without the pacer the backlog would grow by 210 packets a second, 5 s of delay a second
            assert!(scale * 250.0 > 0.5 * 40.0, "{rtt} ms: uses at least half of what the link carries ({:.1}/s)", scale * 250.0);
            assert!(scale * 250.0 < 1.2 * 40.0, "{rtt} ms: and not much more ({:.1}/s)", scale * 250.0);
        }
    }

    #[test]
    fn a_link_with_room_runs_at_the_configured_rate_and_jitter_alone_does_not_throttle_it() {
        let (_, scale) = run(700, 250.0, 1000.0, 35.0, 60, 0);
        assert!(scale > 0.95, "mean scale {scale}");
        let (_, scale) = run(0, 250.0, 1000.0, 0.0, 30, 0);
        assert!(scale > 0.99, "LAN: mean scale {scale}");
    }

    #[test]
    fn the_floor_and_the_bounds_hold() {
        let mut p = Pacer::new(PaceParams::default());
        assert_eq!(p.scale(), 0.02);
        assert_eq!(p.period(5 * MS, 25 * MS), 25 * MS, "never slower than the floor");
        assert_eq!(p.period(20 * MS, 1000 * MS), 1000 * MS);
        // garbage stamps: no NaN, no overflow, the scale stays within its bounds
        for (i, (t1, t2)) in [(u64::MAX, 0), (0, u64::MAX), (5, 5), (u64::MAX, u64::MAX)].into_iter().enumerate() {
            p.answered(i as u64 * 100 * MS, t1, t2, u64::MAX / 4);
            assert!((0.02..=1.0).contains(&p.scale()), "{}", p.scale());
        }
    }
}
