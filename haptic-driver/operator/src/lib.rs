//! A simulated operator: a model of a person who watches the robot through a camera and drives
//! the stylus to do the paper's task (navigate → pick → navigate → place), so that every case
//! can be run and timed on the simulator, on any world, without a person. It is a model, not a
//! person: a hardware-in-the-loop test device whose parameters come from the human-motor
//! literature ([`OperatorParams`], each cited), fixed before measuring, never fitted to the
//! paper's times. [`population`] samples operators that differ the way people do.
//!
//! What it sees: [`SimTruth`] samples (robot pose, fingertip, target, mode and ξ of the command
//! the robot applied), each `reaction_ms` after it arrived, and the room ([`plan::Room`], from
//! the `sim/world` sample). What it feels: the rendered force, which moves the stylus tip
//! against the hand's grip (a mass–spring–damper around where the hand means to be). What it
//! does, by [`Phase`]:
//!
//! * **plan**: asks for a route ([`PlanRequest`]); a planner off the loop answers ([`Plan`]):
//!   a collision-free way for the footprint to a staging point, then a straight final approach
//!   facing the goal. A task that cannot be done ends here, with the reason.
//! * **drive**: follows the route. It steers for a point `lookahead_m` ahead with the gain
//!   that puts its loop's crossover at `crossover_rad_s` (McRuer), pushes forward as far as the
//!   speed it wants needs, slows for turns the base cannot make at speed and turns on the spot
//!   when facing away. Deviating, or coming too near something, it stops and re-plans.
//! * **approach**: drives the final line. Manual switching: it stops where it *judges* the arm's
//!   base to be at its stand-off (a judgement with its own bias and scatter). Automatic: it
//!   keeps pushing while the system slows the base, and eases off when the base stalls short
//!   of reach (a smaller push lets the base come closer: the one rule of Eq. 8 a trained user
//!   learns). Reach-aware (case S3): it pushes in until the arm takes over, faces the goal and
//!   reaches; the base no longer follows a pull-back, so it reaches without a floor under its
//!   push.
//! * **switch** (manual): stylus to neutral, wait for the base to stop, think (KLM M), press
//!   (KLM K), and wait to see the mode change; a doubled press (the mode toggles back) is seen
//!   and pressed again. Starting an action in the wrong mode (a forgotten switch) is noticed
//!   when the wrong part moves, and switched then.
//! * **reach**: Fitts'-law strokes (minimum jerk, scattered end points) towards where its belief
//!   of the mapping puts the target, each followed by a look and a correction. Across a link it
//!   moves and waits (Ferrell 1965): the look that aims the next stroke is at a picture that
//!   arrived a round trip (as the view shows it) after the stroke ended. An arm that
//!   falls short makes it drive closer (manual: switch, reposition, switch back).
//! * **grip / lift**: hold still on the target and press the gripper button; lift after a grasp.
//!
//! Everything in the 1 kHz loop is allocation-free; planning is not, and runs elsewhere (the
//! lockstep loop calls the planner between ticks, the process on a companion thread).

pub mod motor;
mod params;
pub mod plan;
pub mod population;
#[cfg(test)]
mod tests;

use haptic_driver::kinematics::{inverse_position, OmniParams};
use motor::{endpoint_sigma, fitts_time, Drift, Stroke, Tremor, MIN_STROKE_S};
use nalgebra::Vector3;
pub use params::OperatorParams;
pub use plan::{Outcome, Plan, PlanRequest, Planner};
use serde::Serialize;
use shm_types::rng::XorShift64;
use shm_types::{buttons, truth_flags, Engagement, Mode, SimTruth};
use std::f64::consts::PI;

/// How the robot's motion is switched in the case being run: the operator knows it (a person is
/// told which system they are using) and presses the mode button only when manual.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Switching {
    Manual,
    /// Eq. 8: ξ moves with the distance and the stylus
    Automatic,
    /// case S3: ξ moves with the target's reach margin; once the arm has it, pulling the stylus
    /// back does not hand the motion back to the base
    ReachAware,
}

impl Switching {
    /// As `haptic-driver run --operator` takes it.
    pub fn name(self) -> &'static str {
        match self {
            Switching::Manual => "manual",
            Switching::Automatic => "automatic",
            Switching::ReachAware => "reach-aware",
        }
    }
}

/// What the operator is doing, for logs and tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// nothing seen yet
    Waiting,
    /// looking at the room for a way (a plan requested, not yet there)
    Planning,
    Drive,
    Approach,
    /// manual cases: stopping and pressing the mode button (towards the mode named)
    Switch(Mode),
    Reach,
    /// pressing the gripper button on the target
    Grip,
    Lift,
    Done,
    /// the task cannot be done (see [`Operator::gave_up`])
    GaveUp,
}

/// What went wrong or had to be redone in a run, for the report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct Slips {
    /// an action begun in the wrong mode (manual)
    pub forgotten_modes: u32,
    /// a mode press doubled (manual)
    pub double_presses: u32,
    /// parked short of reach: drove closer again
    pub repositions: u32,
    /// routes re-planned on the way
    pub replans: u32,
}

/// The operator's working beliefs ([`Operator::mind`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Mind {
    /// automatic: the share of a full push held
    pub push: f64,
    /// the farthest and nearest it now trusts the arm to reach (judged), m
    pub reach: f64,
    pub near: f64,
    /// automatic: how far back the stylus may come in a reach, m
    pub x_floor: f64,
    /// this approach's distance misjudgement (fraction), and the distance it stops at, m
    pub judgement: f64,
    pub stop_at: f64,
    /// where the hand means the stylus to be (from neutral, m): the stylus differs by what the
    /// grip gives to the force and the tremor
    pub hand: [f64; 3],
}

/// Perceived samples kept: ≥ reaction delay × sample rate (2 s at 100 Hz fits).
const PERCEPT_CAPACITY: usize = 256;
/// The neuromuscular lag of a continuous stylus movement, s (McRuer's τN ≈ 0.1 s).
const NEUROMUSCULAR_S: f64 = 0.1;
/// Each mode switch's thinking time scatters with this coefficient of variation.
const MENTAL_CV: f64 = 0.3;
/// A doubled press follows the first this long after its release, s.
const DOUBLE_GAP_S: f64 = 0.15;
/// After a press, the operator waits this long past seeing the release before pressing again.
const PRESS_PATIENCE_S: f64 = 0.8;
/// The base counts as still below these speeds (m/s, rad/s).
const STILL: (f64, f64) = (0.01, 0.03);

/// A button press: thinking until `down_at`, held until `up_at`.
#[derive(Debug, Clone, Copy)]
struct Press {
    bit: u32,
    down_at: f64,
    up_at: f64,
}

pub struct Operator {
    p: OperatorParams,
    omni: OmniParams,
    switching: Switching,
    rng: XorShift64,
    tremor: Tremor,
    drift: Drift,
    /// ring of (time arrived, sample)
    ring: [(f64, SimTruth); PERCEPT_CAPACITY],
    head: usize,
    len: usize,
    /// base forward speed (m/s) and turn rate (rad/s) as seen, and the pose they are measured from
    vel: (f64, f64),
    vel_ref: Option<(f64, [f64; 3])>,
    phase: Phase,
    /// where a switch leads
    after_switch: Phase,
    /// (stage, holding) of the leg in hand
    leg: (u32, bool),
    // planning
    seq: u32,
    request: Option<PlanRequest>,
    requested_at: f64,
    plan: Option<Plan>,
    /// index of the route point being driven to
    via: usize,
    gave_up: Option<(Outcome, [f64; 2], f64)>,
    // the hand: where it means to be now (offset from neutral, device frame, m), the aim of a
    // continuous movement, or the stroke under way
    hand: Vector3<f64>,
    aim: Vector3<f64>,
    stroke: Option<Stroke>,
    force: Vector3<f64>,
    force_comp: Vector3<f64>,
    /// the stylus tip (offset from neutral, m) and its velocity (m/s), held by the grip
    tip: Vector3<f64>,
    tip_v: Vector3<f64>,
    press: [Option<Press>; 2],
    // per-phase memory
    since: Option<f64>,
    /// this approach's judgement error (fraction), the arm-base distance to stop at (m)
    judgement: f64,
    stop_at: f64,
    /// automatic: the fraction of a full push held, and since when the base has stalled
    push: f64,
    stalled_since: Option<f64>,
    /// automatic reach: the stylus may not come back past this (pulling back hands the motion
    /// to the base), m; the reach the operator now trusts the arm with, m
    x_floor: f64,
    /// the part of it learnt from the base backing away (an eased push stays above it)
    x_learnt: f64,
    /// automatic reach: how far sideways the stylus may go (further turns the base), m
    y_limit: f64,
    reach_now: f64,
    /// automatic: the nearest the arm can come in, as the operator learnt it, m (judged)
    near_now: f64,
    /// the arm error before the last stroke, strokes without progress, strokes clipped
    stroke_err: f64,
    /// the fingertip error (swing arc, reach, height; m) and the hand before the last stroke
    last_stroke: Option<(Vector3<f64>, Vector3<f64>)>,
    /// how the operator believes the fingertip answers the stylus here (learnt as it goes)
    model: nalgebra::Matrix3<f64>,
    model0: nalgebra::Matrix3<f64>,
    no_progress: u32,
    clipped: u32,
    lift_from: f64,
    /// manual: the mode the operator forgot to switch to, since when
    wrong_mode: Option<(Mode, f64)>,
    /// manual: the arm-base distance a reposition drives to, m
    reposition_to: Option<f64>,
    /// whether the gripper held the object when the press began
    grip_holding: bool,
    /// re-plans in this leg
    slips_this_leg: u32,
    /// the newest sample seen, and what it showed: the mode and ξ_v applied, the footprint's
    /// clearance
    newest_seen: Option<SimTruth>,
    seen_mode: u32,
    seen_xi_v: f64,
    seen_clearance: f64,
    /// reach-aware: the clearance at which the base would come no closer to a table under the
    /// push, as seen (0 until seen): the operator parks no nearer than that from then on
    gap_seen: f64,
    last_t: Option<f64>,
    /// when the operator gave up and let go of the stylus, s
    gave_up_at: Option<f64>,
    /// the engagement the stack shows (its status light): the robot follows only when engaged
    engagement_seen: Engagement,
    /// the link's round trip as the view shows it, s (0: one host)
    link_rtt_s: f64,
    /// button presses made, by bit (first, second)
    pub presses: [u64; 2],
    pub slips: Slips,
    /// repositions or nudges in a row that left the base where it was (within 2 cm of here)
    auto_stuck: (u32, [f64; 2]),
}

fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

/// World vector → base frame (x forward, y left) for base yaw `yaw`.
fn to_base(yaw: f64, v: [f64; 2]) -> [f64; 2] {
    let (s, c) = yaw.sin_cos();
    [c * v[0] + s * v[1], -s * v[0] + c * v[1]]
}

impl Operator {
    /// `params` must have passed `validate`.
    pub fn new(params: OperatorParams, omni: OmniParams, switching: Switching) -> Self {
        let dt = 1e-3;
        Self {
            rng: XorShift64::new(params.seed),
            tremor: Tremor::new(params.tremor_m, params.tremor_hz, dt),
            drift: Drift::new(0.5),
            reach_now: params.arm_reach,
            near_now: 0.0,
            y_limit: f64::INFINITY,
            stop_at: params.standoff,
            p: params,
            omni,
            switching,
            ring: [(0.0, SimTruth::default()); PERCEPT_CAPACITY],
            head: 0,
            len: 0,
            vel: (0.0, 0.0),
            vel_ref: None,
            phase: Phase::Waiting,
            after_switch: Phase::Waiting,
            leg: (u32::MAX, false),
            seq: 0,
            request: None,
            requested_at: 0.0,
            plan: None,
            via: 0,
            gave_up: None,
            hand: Vector3::zeros(),
            aim: Vector3::zeros(),
            stroke: None,
            force: Vector3::zeros(),
            force_comp: Vector3::zeros(),
            tip: Vector3::zeros(),
            tip_v: Vector3::zeros(),
            press: [None; 2],
            since: None,
            judgement: 0.0,
            push: 1.0,
            stalled_since: None,
            x_floor: f64::NEG_INFINITY,
            x_learnt: f64::NEG_INFINITY,
            stroke_err: f64::INFINITY,
            last_stroke: None,
            model: nalgebra::Matrix3::zeros(),
            model0: nalgebra::Matrix3::zeros(),
            no_progress: 0,
            clipped: 0,
            lift_from: 0.0,
            wrong_mode: None,
            reposition_to: None,
            grip_holding: false,
            slips_this_leg: 0,
            newest_seen: None,
            seen_mode: Mode::Navigation as u32,
            seen_xi_v: 1.0,
            seen_clearance: f64::INFINITY,
            gap_seen: 0.0,
            last_t: None,
            gave_up_at: None,
            engagement_seen: Engagement::Engaged,
            link_rtt_s: 0.0,
            presses: [0; 2],
            slips: Slips::default(),
            auto_stuck: (0, [0.0; 2]),
        }
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// What the operator holds in mind now, for traces.
    pub fn mind(&self) -> Mind {
        Mind {
            push: self.push,
            reach: self.reach_now,
            near: self.near_now,
            x_floor: self.x_floor,
            judgement: self.judgement,
            stop_at: self.stop_at,
            hand: self.hand.into(),
        }
    }

    /// A plan the operator waits for, once: the caller hands it to a [`Planner`] and the answer
    /// to [`Operator::accept`].
    pub fn take_request(&mut self) -> Option<PlanRequest> {
        self.request.take()
    }

    /// A planner's answer; one for an older request is ignored.
    pub fn accept(&mut self, plan: &Plan) {
        if plan.seq != self.seq || self.phase != Phase::Planning {
            return;
        }
        match plan.outcome {
            Outcome::Route => {
                self.plan = Some(*plan);
                self.via = 1;
                self.push = 1.0;
                self.stalled_since = None;
                self.enter_with_mode(Mode::Navigation, Phase::Drive);
            }
            _ if self.gap_seen > self.p.auto_gap => {
                // no spot that far out: the learnt stand-off was a preference, not a limit —
                // ask again as trained (the base does creep closer under some pushes)
                self.gap_seen = 0.0;
                if let Some(s) = self.newest_seen {
                    self.start_planning(self.last_t.unwrap_or(self.requested_at), &s);
                }
            }
            o => {
                let goal = self.newest_seen.map(|s| s.goal_xy).unwrap_or([0.0; 2]);
                self.gave_up = Some((o, goal, self.reach_now));
                self.enter(Phase::GaveUp);
            }
        }
    }

    /// Why the operator stopped, when the task cannot be done.
    pub fn gave_up(&self) -> Option<String> {
        self.gave_up.and_then(|(o, goal, reach)| o.reason(goal, reach))
    }

    /// A sample of the remote state arrived at `t_s` (the source's clock); it is seen
    /// `reaction_ms` later.
    pub fn perceive(&mut self, t_s: f64, truth: &SimTruth) {
        let i = (self.head + self.len) % PERCEPT_CAPACITY;
        self.ring[i] = (t_s, *truth);
        if self.len == PERCEPT_CAPACITY {
            self.head = (self.head + 1) % PERCEPT_CAPACITY;
        } else {
            self.len += 1;
        }
    }

    /// What the stack's status shows of the engagement. A person who sees the robot wait for
    /// neutral brings the stylus back to it; one told that the stack thinks the stylus let go
    /// (a false alarm: the hand is on it) lifts it a little towards neutral, which shows the
    /// hand again. Either way the task resumes once engaged. (A model: the status is seen at
    /// once.)
    pub fn see_engagement(&mut self, e: Engagement) {
        self.engagement_seen = e;
    }

    /// The link's round trip as the view shows it (the stations apart), s. Under a delay people
    /// move and wait (Ferrell 1965): after an aimed stroke they look again only at a picture that
    /// can show its end, taken half a round trip after it (by its lag, when the picture tells
    /// it). Without this the next correction is aimed from a picture of the arm still on its
    /// way, and overshoots. Non-finite or negative: ignored.
    pub fn see_link(&mut self, rtt_s: f64) {
        if rtt_s.is_finite() && rtt_s >= 0.0 {
            self.link_rtt_s = rtt_s.min(10.0);
        }
    }

    /// Whether a stroke's result can show in the picture `s` that arrived at `at`: after the
    /// stroke's end and, across a link, taken once its last command could have reached the
    /// robot, half a round trip after it. The picture was taken its lag (`SimTruth::age_us`, as
    /// the view shows it) before it arrived, and at least half a round trip (a lag told
    /// shorter, a clock estimate's error, does not make the operator look sooner than a round
    /// trip after the stroke). A picture held up in a queue on the robot's station is older
    /// than that: judged by the round trip alone, the operator took a picture from before its
    /// stroke's end for the result, and redid the stroke.
    fn stroke_seen(&self, st: &Stroke, t: f64, at: f64, s: &SimTruth) -> bool {
        let one_way = 0.5 * self.link_rtt_s;
        let lag = (s.age_us as f64 * 1e-6).max(one_way);
        st.done(t) && at - lag >= st.t1 + one_way
    }

    /// The force rendered on the stylus (device frame, N).
    pub fn feel(&mut self, f: [f64; 3]) {
        if f.iter().all(|v| v.is_finite()) {
            self.force = Vector3::from(f);
        }
    }

    /// The newest of the samples that became old enough to be seen since the last call, if any,
    /// with the time it arrived.
    fn newly_seen(&mut self, t_s: f64) -> Option<(f64, SimTruth)> {
        let delay = self.p.reaction_ms * 1e-3;
        let mut newest = None;
        while self.len > 0 && self.ring[self.head].0 + delay <= t_s {
            newest = Some(self.ring[self.head]);
            self.head = (self.head + 1) % PERCEPT_CAPACITY;
            self.len -= 1;
        }
        newest
    }

    /// Joints (paper convention) and the button word at `t_s`.
    pub fn sample(&mut self, t_s: f64) -> ([f64; 6], u32) {
        let dt = self.last_t.map(|l| (t_s - l).clamp(0.0, 0.1)).unwrap_or(0.0);
        self.last_t = Some(t_s);
        if let Some((at, s)) = self.newly_seen(t_s) {
            self.newest_seen = Some(s);
            self.look(t_s, at, &s);
        }
        self.move_hand(t_s, dt);
        let a = (dt / (self.p.force_adapt_ms * 1e-3)).min(1.0);
        self.force_comp += (self.force - self.force_comp) * a;
        // the grip: M·a = K·(hand + tremor − tip) − C·v + (F − what the hand pushes against),
        // semi-implicit Euler at the loop's period (ω·dt ≈ 0.03 at 1 kHz)
        let tremor = self.tremor.step(dt, &mut self.rng);
        let p = &self.p;
        let acc = (p.hand_stiffness * (self.hand + tremor - self.tip) - p.hand_damping * self.tip_v + (self.force - self.force_comp)) / p.hand_mass;
        self.tip_v += acc * dt;
        let free = self.tip + self.tip_v * dt;
        let tip = self.reachable(free);
        if tip != free {
            // the device's limit stops the tip
            self.tip_v = Vector3::zeros();
        }
        self.tip = tip;
        let q = inverse_position(&self.omni, &(Vector3::from(self.omni.neutral) + tip)).unwrap_or([0.0; 3]);
        let mut b = 0;
        for pr in self.press.iter().flatten() {
            if t_s >= pr.down_at && t_s < pr.up_at {
                b |= pr.bit;
            }
        }
        ([q[0], q[1], q[2], 0.0, 0.0, 0.0], b)
    }

    /// The hand follows the stroke under way, or else moves towards its aim with the
    /// neuromuscular lag at bounded speed; a held push wanders with signal-dependent noise.
    fn move_hand(&mut self, t_s: f64, dt: f64) {
        let drift = self.drift.step(dt, &mut self.rng);
        let recentre = match self.engagement_seen {
            Engagement::AwaitNeutral => Some(Vector3::zeros()),
            Engagement::Released => Some(Vector3::new(0.0, 0.0, RELIFT_M)),
            _ => None,
        };
        if let (Some(s), None) = (self.stroke, recentre) {
            self.hand = self.reachable(s.at(t_s));
            return;
        }
        let cv = self.p.motor_cv;
        let aim = recentre.unwrap_or(self.aim);
        let aim = Vector3::new(aim.x * (1.0 + cv * drift[0]), aim.y * (1.0 + cv * drift[1]), aim.z);
        let step = (aim - self.hand) * (dt / NEUROMUSCULAR_S).min(1.0);
        let max = self.p.hand_speed * dt;
        let n = step.norm();
        self.hand += if n > max { step * (max / n) } else { step };
        self.hand = self.reachable(self.hand);
    }

    fn feasible(&self, off: &Vector3<f64>) -> bool {
        inverse_position(&self.omni, &(Vector3::from(self.omni.neutral) + off)).is_some_and(|q| self.omni.within_limits(&[q[0], q[1], q[2], 0.0, 0.0, 0.0]))
    }

    /// The farthest point from the feasible `from` towards `to` (on the segment) that the device
    /// can put the stylus at (bisection); `to` itself if it can.
    fn farthest(&self, from: Vector3<f64>, to: Vector3<f64>, steps: usize) -> Vector3<f64> {
        if self.feasible(&to) {
            return to;
        }
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..steps {
            let mid = 0.5 * (lo + hi);
            if self.feasible(&(from + (to - from) * mid)) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        from + (to - from) * lo
    }

    /// `off` (from neutral) if the device can put the stylus there, else the farthest point
    /// towards it from neutral that it can.
    fn reachable(&self, off: Vector3<f64>) -> Vector3<f64> {
        self.farthest(Vector3::zeros(), off, 20)
    }

    /// From the feasible `from` towards `to` one axis at a time (height, then the horizontal
    /// ones), each as far as the device allows: a hand at the edge of the workspace slides
    /// along it instead of stopping dead.
    fn slide(&self, from: Vector3<f64>, to: Vector3<f64>) -> Vector3<f64> {
        if self.feasible(&to) {
            return to;
        }
        let mut c = self.reachable(from);
        for k in [2, 0, 1] {
            let mut w = c;
            w[k] = to[k];
            c = self.farthest(c, w, 16);
        }
        c
    }

    fn q_of_offset(&self, off: Vector3<f64>) -> [f64; 3] {
        let pos = Vector3::from(self.omni.neutral) + off;
        [pos.y.atan2(-pos.x), pos.x.hypot(pos.y), pos.z]
    }

    /// A unit-variance Gaussian draw.
    fn gauss(&mut self) -> f64 {
        self.rng.gaussian()
    }

    /// A chance `p` comes up.
    fn chance(&mut self, p: f64) -> bool {
        p > 0.0 && self.rng.next_f64() <= p
    }

    fn enter(&mut self, phase: Phase) {
        if phase == Phase::GaveUp && self.gave_up_at.is_none() {
            self.gave_up_at = Some(self.last_t.unwrap_or(0.0));
        }
        self.phase = phase;
        self.since = None;
        self.stalled_since = None;
        self.on_enter(phase);
    }

    /// The mapping's gains as this operator acts on them.
    fn believed_k_b(&self) -> [f64; 2] {
        self.p.belief_k_b.map(|g| g * self.p.belief_scale)
    }

    fn believed_k_s(&self) -> [f64; 3] {
        self.p.belief_k_s.map(|g| g * self.p.belief_scale)
    }

    fn manual(&self) -> bool {
        self.switching == Switching::Manual
    }

    /// The stylus itself moves ξ near the tables (Eq. 8: pulling back hands the motion back to
    /// the base), so the operator reaches with care: a floor under the push, short strokes.
    fn xi_follows_stylus(&self) -> bool {
        self.switching == Switching::Automatic
    }
}

mod behave;

/// How far above neutral a hand told it let go lifts the stylus, m (more than the detector's
/// re-grab distance).
const RELIFT_M: f64 = 0.006;

/// How long the device runs on after the operator let go of it, s: long enough for the stack to
/// find the hand gone and stop the robot.
pub const LET_GO_S: f64 = 1.0;

impl haptic_driver::script::StylusSource for Operator {
    fn sample(&mut self, t_s: f64) -> ([f64; 6], u32) {
        Operator::sample(self, t_s)
    }
    fn feel(&mut self, f: [f64; 3]) {
        Operator::feel(self, f)
    }
    fn hand(&self) -> haptic_driver::script::Hand {
        if self.phase == Phase::GaveUp {
            haptic_driver::script::Hand::Released
        } else {
            haptic_driver::script::Hand::Held
        }
    }
    /// An operator who gave up lets go of the stylus, which falls; the run ends
    /// [`LET_GO_S`] later.
    fn finished(&self) -> bool {
        self.phase == Phase::GaveUp && self.last_t.unwrap_or(0.0) >= self.gave_up_at.unwrap_or(0.0) + LET_GO_S
    }
}

/// The pieces of [`Operator`] its behaviour uses, for `behave`.
impl Operator {
    fn arm_base(&self, pose: [f64; 3]) -> [f64; 2] {
        let m = self.p.arm_mount;
        let (sy, cy) = pose[2].sin_cos();
        [pose[0] + cy * m[0] - sy * m[1], pose[1] + sy * m[0] + cy * m[1]]
    }

    /// From the arm's base to the goal on the floor, where the truth shows the base, m.
    fn goal_distance(&self, s: &SimTruth) -> f64 {
        let m = self.arm_base(s.pose);
        (s.goal_xy[0] - m[0]).hypot(s.goal_xy[1] - m[1])
    }

    /// (swing error rad, reach error m, height error m, fingertip radius m): target minus
    /// fingertip in the arm's cylindrical coordinates; swing counter-clockwise seen from above.
    fn arm_error(&self, s: &SimTruth) -> [f64; 4] {
        let m = self.p.arm_mount;
        let [x, y, yaw] = s.pose;
        let local = |w: [f64; 3]| {
            let b = to_base(yaw, [w[0] - x, w[1] - y]);
            [b[0] - m[0], b[1] - m[1], w[2] - m[2]]
        };
        let (t, e) = (local(s.target), local(s.ee));
        let (rt, re) = (t[0].hypot(t[1]), e[0].hypot(e[1]));
        [wrap(t[1].atan2(t[0]) - e[1].atan2(e[0])), rt - re, t[2] - e[2], re]
    }

    /// The press of `bit` after `think_s`, held `press_ms`; a doubled press with
    /// `p_double_press` when `may_double`.
    fn start_press(&mut self, t_s: f64, bit: u32, think_s: f64, may_double: bool) {
        let down_at = t_s + think_s;
        let up_at = down_at + self.p.press_ms * 1e-3;
        self.press = [Some(Press { bit, down_at, up_at }), None];
        let k = if bit == buttons::FIRST { 0 } else { 1 };
        self.presses[k] += 1;
        if may_double && self.chance(self.p.p_double_press) {
            let d = up_at + DOUBLE_GAP_S;
            self.press[1] = Some(Press { bit, down_at: d, up_at: d + self.p.press_ms * 1e-3 });
            self.presses[k] += 1;
            self.slips.double_presses += 1;
        }
    }

    /// A press is under way (thinking, holding, or the release not yet seen by the robot).
    fn pressing(&self, t_s: f64) -> bool {
        self.press.iter().flatten().any(|p| t_s < p.up_at + self.p.reaction_ms * 1e-3 + PRESS_PATIENCE_S)
    }

    /// KLM M for one switch: lognormal about `mental_ms` with [`MENTAL_CV`].
    fn think_time(&mut self) -> f64 {
        let m = self.p.mental_ms * 1e-3;
        if self.p.motor_cv == 0.0 {
            return m;
        }
        let s = (1.0 + MENTAL_CV * MENTAL_CV).ln().sqrt();
        m * (s * self.gauss() - 0.5 * s * s).exp()
    }

    /// A stroke from where the hand is to `to` (made reachable), aimed at a target `width` wide:
    /// Fitts' time, end point scattered. Returns whether the device clipped most of it.
    fn stroke_to(&mut self, t_s: f64, to: Vector3<f64>, width: f64) -> bool {
        let from = self.hand;
        let d = (to - from).norm();
        let sigma = endpoint_sigma(width) + self.p.motor_cv * d;
        let scatter = if self.p.motor_cv > 0.0 { Vector3::new(self.gauss(), self.gauss(), self.gauss()) * sigma } else { Vector3::zeros() };
        let aim = to + scatter;
        let end = self.slide(from, aim);
        let clipped = d > 1e-4 && (end - aim).norm() > 0.5 * d;
        let mt = fitts_time((end - from).norm(), width, self.p.throughput_bits_s).max(MIN_STROKE_S);
        self.stroke = Some(Stroke { from, to: end, t0: t_s, t1: t_s + mt });
        self.aim = end;
        clipped
    }
}
