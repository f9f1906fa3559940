//! What a bridge does with a frame from the link before anything of it reaches iceoryx2:
//! structure, layout, validity, order, age; then the restamp into the local clock.
//!
//! **The restamp.** A sample leaves its station stamped with that host's CLOCK_MONOTONIC. Its
//! age on arrival is `now − (stamp − θ)` with θ the other clock's offset ([`ClockSync`]). A
//! sample older than `max_age` is refused. One that passes is published here stamped with its
//! *arrival*, so that every staleness rule downstream (robot-proxy's deadman, teleopd's
//! `robot_stale_ms`) means "no fresh sample has arrived for X" and a delayed but steady link
//! keeps the robot going, while a dead one stops it within the same deadman as on a LAN. The
//! age itself is kept in the bridge's statistics (and bounds what may arrive at all).

use crate::clock::ClockSync;
use crate::wire::{self, Header, Malformed, Plain};
use shm_types::ipc::{Gate, Sample};
use shm_types::Invalid;

/// Why a frame from the link was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Refused {
    Malformed(Malformed),
    /// the sample itself: non-finite, out of range, or not newer than the newest accepted
    Invalid(Invalid),
    /// older on arrival than `max_age`
    TooOld {
        age_ns: u64,
    },
    /// no clock exchange with the other station yet: its age cannot be told
    Unsynced,
}

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refused::Malformed(m) => write!(f, "malformed: {m}"),
            Refused::Invalid(i) => write!(f, "invalid sample: {i}"),
            Refused::TooOld { age_ns } => write!(f, "{:.1} ms old on arrival", *age_ns as f64 * 1e-6),
            Refused::Unsynced => write!(f, "no clock estimate of the other station yet"),
        }
    }
}

/// Counts of one inbound channel, for the bridge's statistics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct InletCounts {
    pub received: u64,
    pub accepted: u64,
    pub malformed: u64,
    /// wrong layout version (a peer built against another struct)
    pub layout: u64,
    /// non-finite or out of range
    pub invalid: u64,
    /// not newer than the newest accepted (reordered on the way, or replayed)
    pub stale_order: u64,
    pub too_old: u64,
    pub unsynced: u64,
    /// frames that never arrived (gaps in the frame numbers)
    pub lost: u64,
}

impl InletCounts {
    /// frames that arrived and were not let through
    pub fn refused(&self) -> u64 {
        self.malformed + self.layout + self.invalid + self.stale_order + self.too_old + self.unsynced
    }
}

/// The acceptance rule of one inbound channel.
#[derive(Debug, Clone)]
pub struct Inlet {
    gate: Gate,
    max_age_ns: u64,
    pub counts: InletCounts,
    /// age on arrival of the newest accepted sample, ns
    pub last_age_ns: u64,
    last_frame: u64,
}

impl Inlet {
    pub fn new(max_age_ns: u64) -> Self {
        Self { gate: Gate::default(), max_age_ns, counts: InletCounts::default(), last_age_ns: 0, last_frame: 0 }
    }

    /// Judges a frame whose header was read, arrived at local time `now`; returns the sample
    /// restamped with its arrival, and its age.
    pub fn admit<T: Plain + Sample + StampMut>(&mut self, frame: &[u8], h: &Header, now: u64, clock: &ClockSync) -> Result<(T, u64), Refused> {
        self.counts.received += 1;
        // a bridge that restarted numbers from 1 again: no loss to count across it
        // (the frames sent before this bridge subscribed are not lost)
        if h.frame > self.last_frame {
            if self.last_frame > 0 {
                self.counts.lost += h.frame - self.last_frame - 1;
            }
            self.last_frame = h.frame;
        } else if h.frame + 1000 < self.last_frame {
            self.last_frame = h.frame;
        }
        let r = self.judge::<T>(frame, h, now, clock);
        match &r {
            Ok((_, age)) => {
                self.counts.accepted += 1;
                self.last_age_ns = *age;
            }
            Err(Refused::Malformed(Malformed::Layout)) => self.counts.layout += 1,
            Err(Refused::Malformed(_)) => self.counts.malformed += 1,
            Err(Refused::Invalid(Invalid::Replayed)) => self.counts.stale_order += 1,
            Err(Refused::Invalid(_)) => self.counts.invalid += 1,
            Err(Refused::TooOld { .. }) => self.counts.too_old += 1,
            Err(Refused::Unsynced) => self.counts.unsynced += 1,
        }
        r
    }

    fn judge<T: Plain + Sample + StampMut>(&mut self, frame: &[u8], h: &Header, now: u64, clock: &ClockSync) -> Result<(T, u64), Refused> {
        let mut s: T = wire::decode(frame, h).map_err(Refused::Malformed)?;
        let remote_now = clock.to_remote(now).ok_or(Refused::Unsynced)?;
        // order and validity in the sender's clock, where its stamps are monotonic; the
        // shared gate is what every local receiver runs too (it counts only for us)
        self.gate.admit(&s, remote_now).map_err(Refused::Invalid)?;
        let made_here = clock.to_local(s.stamp_ns()).ok_or(Refused::Unsynced)?;
        let age = now.saturating_sub(made_here);
        if age > self.max_age_ns {
            return Err(Refused::TooOld { age_ns: age });
        }
        s.set_stamp(now);
        s.set_age(age);
        Ok((s, age))
    }
}

/// A sample whose stamp the bridge may rewrite.
pub trait StampMut {
    fn set_stamp(&mut self, ns: u64);
    /// Its age on arrival, for a sample that carries it.
    fn set_age(&mut self, _age_ns: u64) {}
}

macro_rules! stamp_mut {
    ($($t:ty),*) => {$( impl StampMut for $t { fn set_stamp(&mut self, ns: u64) { self.stamp_ns = ns; } } )*};
}
stamp_mut!(shm_types::RobotCommand, shm_types::RobotFeedback, shm_types::LaserScan, shm_types::SimWorld, shm_types::SimRoom);

/// The picture keeps its lag: the operator (a person at the view, or the simulated one) judges
/// what it shows by when it was taken.
impl StampMut for shm_types::SimTruth {
    fn set_stamp(&mut self, ns: u64) {
        self.stamp_ns = ns;
    }
    fn set_age(&mut self, age_ns: u64) {
        self.age_us = Self::lag_us(age_ns);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::channels::Channel;
    use shm_types::{MapperStatus, RobotCommand};
    const MS: u64 = 1_000_000;
    /// the robot's host booted 5000 s after the operator's
    const OFFSET: i64 = -5_000_000 * MS as i64;

    /// A command made at operator time `made`, framed.
    fn frame(seq: u64, made: u64, v: f64) -> (Vec<u8>, Header) {
        let cmd = RobotCommand { seq, stamp_ns: made, status: MapperStatus::Running as u32, eta: [v, 0.0], ..Default::default() };
        let mut buf = Vec::new();
        wire::encode(&mut buf, Channel::RobotCommand, made, seq, &cmd);
        let h = wire::header(&buf).unwrap();
        (buf, h)
    }

    /// operator time → robot time
    fn robot(t_op: u64) -> u64 {
        (t_op as i64 + OFFSET) as u64
    }

    #[test]
    fn a_sample_350_ms_on_the_way_arrives_restamped_with_its_arrival_and_its_age_kept() {
        // the robot's bridge, whose "other station" is the operator: offset = −OFFSET
        let mut c = ClockSync::default();
        let t1 = robot(6_000_000 * MS);
        c.sent(t1);
        let t2 = (t1 as i64 + 350 * MS as i64 - OFFSET) as u64;
        c.answered(t1, t2, t2, t1 + 700 * MS).unwrap();
        let mut inlet = Inlet::new(1000 * MS);
        let made = 6_001_000 * MS;
        let (buf, h) = frame(1, made, 0.3);
        let arrival = robot(made + 350 * MS);
        let (s, age): (RobotCommand, u64) = inlet.admit(&buf, &h, arrival, &c).unwrap();
        assert_eq!((s.stamp_ns, age, s.eta[0]), (arrival, 350 * MS, 0.3));
        // too old: held up 1.2 s somewhere
        let (buf, h) = frame(2, made + 10 * MS, 0.3);
        assert_eq!(inlet.admit::<RobotCommand>(&buf, &h, robot(made + 1210 * MS), &c).unwrap_err(), Refused::TooOld { age_ns: 1200 * MS });
        // overtaken on the way: an older one after a newer one
        let (buf, h) = frame(4, made + 30 * MS, 0.3);
        inlet.admit::<RobotCommand>(&buf, &h, robot(made + 380 * MS), &c).unwrap();
        let (buf, h) = frame(3, made + 20 * MS, 0.3);
        assert_eq!(inlet.admit::<RobotCommand>(&buf, &h, robot(made + 381 * MS), &c).unwrap_err(), Refused::Invalid(Invalid::Replayed));
        // non-finite
        let (mut buf, h) = frame(5, made + 40 * MS, f64::NAN);
        assert!(matches!(inlet.admit::<RobotCommand>(&buf, &h, robot(made + 390 * MS), &c), Err(Refused::Invalid(Invalid::NonFinite(_)))));
        // another layout
        buf[8] ^= 1;
        let h = wire::header(&buf).unwrap();
        assert_eq!(inlet.admit::<RobotCommand>(&buf, &h, robot(made + 391 * MS), &c).unwrap_err(), Refused::Malformed(Malformed::Layout));
        let k = inlet.counts;
        assert_eq!((k.received, k.accepted, k.too_old, k.stale_order, k.invalid, k.layout), (6, 2, 1, 1, 1, 1));
    }

    #[test]
    fn a_picture_keeps_its_age_on_arrival() {
        // the operator's bridge, the robot's clock 5000 s ahead
        let mut c = ClockSync::default();
        let t1 = 6_000_000 * MS;
        c.sent(t1);
        let t2 = (t1 as i64 + 150 * MS as i64 - OFFSET) as u64;
        c.answered(t1, t2, t2, t1 + 300 * MS).unwrap();
        let made = 6_001_000 * MS;
        let truth = shm_types::SimTruth { seq: 1, stamp_ns: (made as i64 - OFFSET) as u64, ..Default::default() };
        let mut buf = Vec::new();
        wire::encode(&mut buf, Channel::SimTruth, truth.stamp_ns, 1, &truth);
        let h = wire::header(&buf).unwrap();
        // 150 ms on the way and 270 ms in a queue
        let (s, age): (shm_types::SimTruth, u64) = Inlet::new(1000 * MS).admit(&buf, &h, made + 420 * MS, &c).unwrap();
        assert_eq!((s.stamp_ns, age, s.age_us), (made + 420 * MS, 420 * MS, 420_000));
    }

    #[test]
    fn nothing_passes_before_the_clocks_are_compared() {
        let mut inlet = Inlet::new(1000 * MS);
        let (buf, h) = frame(1, 1000 * MS, 0.0);
        assert_eq!(inlet.admit::<RobotCommand>(&buf, &h, 2000 * MS, &ClockSync::default()).unwrap_err(), Refused::Unsynced);
        assert_eq!(inlet.counts.unsynced, 1);
    }
}
