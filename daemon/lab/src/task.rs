//! The paper's task as a score: from the simulator's ground truth and the force commands, the
//! figures `teleopd demo` reports (`"task"` in its summary) and the task report tabulates.

use serde::Serialize;
use shm_types::{truth_flags, ForceCommand, MapperStatus, Mode, SimTruth};

/// The task figures of one run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TaskSummary {
    pub completed: bool,
    /// from the start of the run to the object set down on its place, s (NaN if not completed;
    /// serialised as null)
    pub t_task_s: f64,
    /// navigation ↔ manipulation changes, see [`TaskMonitor`]
    pub mode_switches: u64,
    /// base contacts with walls or obstacles
    pub collisions: u64,
    /// the base footprint's smallest true distance to any wall or obstacle (the tables it parks
    /// at included), m
    pub min_obstacle_distance_m: f64,
    /// the largest |F_e| the mapper commanded, N
    pub peak_force_n: f64,
    /// time the running mapper spent in the hand-over band, 0.05 < ξ_v < 0.95 (neither the
    /// base's nor the arm's alone), s; 0 in the manual cases
    pub handover_s: f64,
    /// time spent in each phase before completion (to the work table, grasp, to the place,
    /// release; [`Phase`]), s: where a run's time went (0 in records written before it was kept)
    pub phase_s: [f64; 4],
    /// the feel of contact on the stylus (the rendered force over every stretch with ξ_h > 0.5)
    /// and the passivity observer's worst energy; zero where the run did not report it
    pub feel: haptic_driver::feel::FeelReport,
    /// what the presence detector did (`haptic_driver::engage`): suspected releases, refuted
    /// ones, hands found gone
    pub hand: haptic_driver::engage::EngageCounters,
}

impl TaskSummary {
    pub fn to_json(&self) -> serde_json::Value {
        let num = |v: f64| if v.is_finite() { serde_json::json!(v) } else { serde_json::Value::Null };
        let mut v = serde_json::json!({
            "completed": self.completed,
            "t_task_s": num(self.t_task_s),
            "mode_switches": self.mode_switches,
            "collisions": self.collisions,
            "min_obstacle_distance_m": num(self.min_obstacle_distance_m),
            "peak_force_n": self.peak_force_n,
            "handover_s": self.handover_s,
            "phase_s": self.phase_s,
        });
        // the feel is the haptic driver's: a run that did not report it carries none
        if self.hand != haptic_driver::engage::EngageCounters::default() {
            v["hand"] = serde_json::json!(self.hand);
        }
        if self.feel != haptic_driver::feel::FeelReport::default() {
            v["feel"] = serde_json::json!(self.feel);
        }
        v
    }
}

/// Where the task stands, as a person watching the robot would say it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Phase {
    /// driving to the table the object stands on
    ToWorkTable,
    /// at the work table, reaching for the object
    Grasp,
    /// carrying the object to its place
    ToPlace,
    /// at the place, setting the object down
    Release,
    Done,
}

/// (choice) Within this distance from the base centre to the step's spot on the floor (the
/// object, then its place) the robot is at the table: the final approach and the arm's work.
/// The youBot parks its 0.58 m base with the spot about 0.5 m ahead of its centre.
pub const AT_TABLE_M: f64 = 0.8;

impl Phase {
    pub const ALL: [Phase; 5] = [Phase::ToWorkTable, Phase::Grasp, Phase::ToPlace, Phase::Release, Phase::Done];

    /// The phase of the task the truth describes.
    pub fn of(t: &SimTruth) -> Phase {
        if t.flags & truth_flags::COMPLETED != 0 {
            return Phase::Done;
        }
        let holding = t.flags & truth_flags::HOLDING != 0;
        let near = (t.pose[0] - t.goal_xy[0]).hypot(t.pose[1] - t.goal_xy[1]) < AT_TABLE_M;
        match (holding, near) {
            (false, false) => Phase::ToWorkTable,
            (false, true) => Phase::Grasp,
            (true, false) => Phase::ToPlace,
            (true, true) => Phase::Release,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Phase::ToWorkTable => "to the work table",
            Phase::Grasp => "grasp",
            Phase::ToPlace => "to the place",
            Phase::Release => "release",
            Phase::Done => "done",
        }
    }
}

/// The task clock T_task of a run seen through its truth samples, on simulated time (so a replay
/// shows the same clock): it starts at the first truth sample whose last command came from a
/// working mapper (mode not `hold`), the moment the stack is up, and stops at completion. A
/// watcher that joined a run already under way counts from the simulator's start instead, and
/// says so ([`TaskClock::joined_late`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TaskClock {
    start: Option<f64>,
    end: Option<f64>,
    now: f64,
    seen: bool,
    pub joined_late: bool,
}

impl TaskClock {
    pub fn on_truth(&mut self, t: &SimTruth) {
        let first = !self.seen;
        self.seen = true;
        self.now = t.t_sim;
        if self.start.is_none() && t.command_mode != Mode::Hold as u32 {
            // already driving on the first sample seen (and not just started): joined late
            self.joined_late = first && t.t_sim > 2.0;
            self.start = Some(if self.joined_late { 0.0 } else { t.t_sim });
        }
        if self.end.is_none() && self.start.is_some() && t.flags & truth_flags::COMPLETED != 0 {
            self.end = Some(t.t_sim);
        }
    }

    /// Seconds of T_task so far (the final figure once completed); None before the start.
    pub fn seconds(&self) -> Option<f64> {
        self.start.map(|s| self.end.unwrap_or(self.now) - s)
    }

    pub fn completed(&self) -> bool {
        self.end.is_some()
    }

    /// The clock as it stood at simulated time `now` of the run this one watched whole (a
    /// replay's playhead).
    pub fn at(&self, now: f64) -> TaskClock {
        TaskClock { start: self.start.filter(|s| *s <= now), end: self.end.filter(|e| *e <= now), now, ..*self }
    }
}

/// Watches a run. A mode switch is a change of the dominant motion: navigation while ξ_v > 0.6,
/// manipulation once ξ_v < 0.4 (hysteresis, so a blend hovering at one value is one switch, not
/// many), counted only in commands of a running mapper (a hold sends ξ = 0 and is no switch).
/// In the manual cases ξ_v is 0 or 1, so this counts the button toggles the robot obeyed; in
/// the automatic ones, the blends that went through.
#[derive(Debug, Clone)]
pub struct TaskMonitor {
    start_s: f64,
    completed_at: Option<f64>,
    navigating: Option<bool>,
    mode_switches: u64,
    collisions: u64,
    min_clearance: f64,
    peak_force: f64,
    handover_s: f64,
    last_force_stamp: Option<u64>,
    phase_s: [f64; 4],
    /// the previous truth sample's time and phase
    last_truth: Option<(f64, Phase)>,
}

/// The hand-over band of [`TaskSummary::handover_s`].
pub const HANDOVER_BAND: (f64, f64) = (0.05, 0.95);

impl TaskMonitor {
    /// `start_s`: the run's start on the clock later calls use.
    pub fn new(start_s: f64) -> Self {
        Self {
            start_s,
            completed_at: None,
            navigating: None,
            mode_switches: 0,
            collisions: 0,
            min_clearance: f64::INFINITY,
            peak_force: 0.0,
            handover_s: 0.0,
            last_force_stamp: None,
            phase_s: [0.0; 4],
            last_truth: None,
        }
    }

    pub fn on_truth(&mut self, now_s: f64, t: &SimTruth) {
        if self.completed_at.is_some() {
            return;
        }
        self.collisions = self.collisions.max(t.collisions);
        if t.clearance.is_finite() {
            self.min_clearance = self.min_clearance.min(t.clearance);
        }
        if t.flags & truth_flags::COMPLETED != 0 {
            self.completed_at = Some(now_s);
        }
        // the time since the previous sample counts in the phase it showed (from the start on)
        let (since, phase) = self.last_truth.unwrap_or((self.start_s, Phase::ToWorkTable));
        if let Some(i) = Phase::ALL[..4].iter().position(|p| *p == phase) {
            self.phase_s[i] += (now_s - since).max(0.0);
        }
        self.last_truth = Some((now_s, Phase::of(t)));
    }

    pub fn on_force(&mut self, f: &ForceCommand) {
        if self.completed_at.is_some() {
            return;
        }
        let n = (f.f_e[0].powi(2) + f.f_e[1].powi(2) + f.f_e[2].powi(2)).sqrt();
        if n.is_finite() {
            self.peak_force = self.peak_force.max(n);
        }
        let running = f.status == MapperStatus::Running as u32 || f.status == MapperStatus::Resuming as u32;
        // the time since the previous force (at most 20 ms: a gap is not time in the band)
        let dt = self.last_force_stamp.map_or(0.0, |p| (f.stamp_ns.saturating_sub(p) as f64 * 1e-9).min(0.02));
        self.last_force_stamp = Some(f.stamp_ns);
        if !running || !f.xi.xi_v.is_finite() {
            return;
        }
        if f.xi.xi_v > HANDOVER_BAND.0 && f.xi.xi_v < HANDOVER_BAND.1 {
            self.handover_s += dt;
        }
        let now = match self.navigating {
            None => f.xi.xi_v >= 0.5,
            Some(true) => f.xi.xi_v >= 0.4,
            Some(false) => f.xi.xi_v > 0.6,
        };
        if self.navigating.is_some_and(|was| was != now) {
            self.mode_switches += 1;
        }
        self.navigating = Some(now);
    }

    pub fn completed(&self) -> bool {
        self.completed_at.is_some()
    }

    pub fn summary(&self) -> TaskSummary {
        TaskSummary {
            completed: self.completed(),
            t_task_s: self.completed_at.map(|t| t - self.start_s).unwrap_or(f64::NAN),
            mode_switches: self.mode_switches,
            collisions: self.collisions,
            min_obstacle_distance_m: if self.min_clearance.is_finite() { self.min_clearance } else { f64::NAN },
            peak_force_n: self.peak_force,
            handover_s: self.handover_s,
            phase_s: self.phase_s,
            feel: Default::default(),
            hand: Default::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::Xi;

    #[test]
    fn the_phase_follows_holding_and_the_distance_to_the_spot() {
        let at = |x: f64, flags: u32| SimTruth { pose: [x, 0.0, 0.0], goal_xy: [3.0, 0.0], flags, ..Default::default() };
        assert_eq!(Phase::of(&at(0.0, 0)), Phase::ToWorkTable);
        assert_eq!(Phase::of(&at(2.5, 0)), Phase::Grasp);
        assert_eq!(Phase::of(&at(0.0, truth_flags::HOLDING)), Phase::ToPlace);
        assert_eq!(Phase::of(&at(2.9, truth_flags::HOLDING)), Phase::Release);
        assert_eq!(Phase::of(&at(2.9, truth_flags::COMPLETED)), Phase::Done);
        let names: Vec<&str> = Phase::ALL.iter().map(|p| p.name()).collect();
        assert_eq!(names, ["to the work table", "grasp", "to the place", "release", "done"]);
    }

    #[test]
    fn the_task_clock_runs_from_the_first_command_to_completion_on_simulated_time() {
        let t = |t_sim: f64, mode: Mode, flags: u32| SimTruth { t_sim, command_mode: mode as u32, flags, ..Default::default() };
        let mut c = TaskClock::default();
        c.on_truth(&t(0.5, Mode::Hold, 0));
        assert_eq!(c.seconds(), None);
        c.on_truth(&t(1.0, Mode::Blended, 0));
        c.on_truth(&t(11.0, Mode::Blended, 0));
        assert_eq!(c.seconds(), Some(10.0));
        c.on_truth(&t(21.0, Mode::Hold, truth_flags::COMPLETED));
        c.on_truth(&t(30.0, Mode::Hold, truth_flags::COMPLETED));
        assert!(c.completed() && !c.joined_late);
        assert_eq!(c.seconds(), Some(20.0), "stopped at completion");
        assert_eq!(c.at(6.0).seconds(), Some(5.0), "a replay's playhead");
        assert!(!c.at(6.0).completed());
        assert_eq!(c.at(0.7).seconds(), None);
        // joined a run under way: counts from the simulator's start
        let mut late = TaskClock::default();
        late.on_truth(&t(40.0, Mode::Navigation, 0));
        assert!(late.joined_late);
        assert_eq!(late.seconds(), Some(40.0));
    }

    fn force(xi_v: f64, status: MapperStatus, f: f64) -> ForceCommand {
        ForceCommand { status: status as u32, f_e: [f, 0.0, 0.0], xi: Xi { xi_v, ..Default::default() }, ..Default::default() }
    }

    #[test]
    fn counts_switches_with_hysteresis_and_ignores_holds() {
        let mut m = TaskMonitor::new(10.0);
        for v in [1.0, 0.9, 0.55, 0.45, 0.41, 0.45, 0.3, 0.5, 0.59, 0.2, 0.7, 1.0] {
            m.on_force(&force(v, MapperStatus::Running, 0.0));
        }
        // 1 → (0.3: manipulation) → (0.7: navigation)
        assert_eq!(m.summary().mode_switches, 2);
        m.on_force(&force(0.0, MapperStatus::StylusStale, 0.0));
        assert_eq!(m.summary().mode_switches, 2, "a hold's ξ = 0 is no switch");
        m.on_force(&force(0.0, MapperStatus::Running, 0.0));
        assert_eq!(m.summary().mode_switches, 3);
    }

    #[test]
    fn time_in_the_hand_over_band_counts_between_force_stamps() {
        let mut m = TaskMonitor::new(0.0);
        let ms = 1_000_000u64;
        for (k, v) in [1.0, 0.9, 0.5, 0.2, 0.04, 0.3].into_iter().enumerate() {
            m.on_force(&ForceCommand { stamp_ns: (k as u64 + 1) * ms, ..force(v, MapperStatus::Running, 0.0) });
        }
        // in the band: 0.9, 0.5, 0.2, 0.3 (1 ms each); a 50 ms gap counts 20 ms at most
        assert!((m.summary().handover_s - 0.004).abs() < 1e-12, "{}", m.summary().handover_s);
        m.on_force(&ForceCommand { stamp_ns: 56 * ms, ..force(0.5, MapperStatus::Running, 0.0) });
        assert!((m.summary().handover_s - 0.024).abs() < 1e-12);
        // a hold is no time in the band
        m.on_force(&ForceCommand { stamp_ns: 57 * ms, ..force(0.5, MapperStatus::StylusStale, 0.0) });
        assert!((m.summary().handover_s - 0.024).abs() < 1e-12);
    }

    #[test]
    fn task_time_collisions_clearance_and_peak_force() {
        let mut m = TaskMonitor::new(10.0);
        m.on_force(&force(1.0, MapperStatus::Running, -2.5));
        let mut t = SimTruth { clearance: 0.8, collisions: 0, ..Default::default() };
        m.on_truth(11.0, &t);
        t.clearance = 0.12;
        t.collisions = 1;
        m.on_truth(12.0, &t);
        assert!(!m.completed());
        assert!(m.summary().t_task_s.is_nan());
        t.flags = truth_flags::COMPLETED;
        t.clearance = 0.5;
        m.on_truth(42.5, &t);
        m.on_force(&force(1.0, MapperStatus::Running, 3.3));
        let s = m.summary();
        assert!(s.completed);
        assert_eq!(s.t_task_s, 32.5);
        assert_eq!(s.collisions, 1);
        assert_eq!(s.min_obstacle_distance_m, 0.12);
        assert_eq!(s.peak_force_n, 2.5, "nothing after completion counts");
        let j = s.to_json();
        assert_eq!(j["t_task_s"], 32.5);
        assert_eq!(TaskMonitor::new(0.0).summary().to_json()["t_task_s"], serde_json::Value::Null);
    }

    #[test]
    fn the_time_per_phase_adds_up_to_the_task_time() {
        let mut m = TaskMonitor::new(0.0);
        let at = |x: f64, flags: u32| SimTruth { pose: [x, 0.0, 0.0], goal_xy: [3.0, 0.0], flags, ..Default::default() };
        // driving until 10 s, at the table until 25 s, carrying until 40 s, placing until 46 s
        m.on_truth(5.0, &at(0.0, 0));
        m.on_truth(10.0, &at(2.5, 0));
        m.on_truth(25.0, &at(0.0, truth_flags::HOLDING));
        m.on_truth(30.0, &at(0.0, truth_flags::HOLDING));
        m.on_truth(40.0, &at(2.9, truth_flags::HOLDING));
        m.on_truth(46.0, &at(2.9, truth_flags::COMPLETED));
        m.on_truth(50.0, &at(0.0, truth_flags::COMPLETED));
        let s = m.summary();
        assert_eq!(s.phase_s, [10.0, 15.0, 15.0, 6.0]);
        assert_eq!(s.phase_s.iter().sum::<f64>(), s.t_task_s);
        assert_eq!(s.to_json()["phase_s"], serde_json::json!([10.0, 15.0, 15.0, 6.0]));
    }
}
