//! What the operator decides at each look (every newly seen sample), phase by phase.

use super::*;
use nalgebra::Matrix3;

/// Stop and re-plan when the base is this far off the route, m.
const OFF_ROUTE: f64 = 0.45;
/// Stop and re-plan when the footprint comes this near something while driving, m.
const TOO_CLOSE: f64 = 0.05;
/// After this many re-plans in one leg the operator gives up (a room it cannot get through).
const MAX_REPLANS: u32 = 40;
/// Automatic: the base has taken the motion over when the seen ξ_v passes this.
const BASE_TOOK_OVER: f64 = 0.45;
/// Automatic: the arm has the motion when the seen ξ_v is below this.
const ARM_HAS_IT: f64 = 0.3;
/// Hold still on the target this long before pressing the gripper button, s.
const DWELL_S: f64 = 0.2;
/// Automatic: after this many nudges that leave the base where it is with the arm still short,
/// the operator concludes the system will not let the base closer here and looks for another
/// spot, trusting the arm 3 cm less.
const STUCK_NUDGES: u32 = 8;
/// (choice) What the operator allows under the stall clearance it saw, m: the footprint
/// rounded to the planner's grid.
const GAP_SEEN_SLACK: f64 = 0.01;
/// Manual: repositions in a row that leave the base where it is (it is at the table) before the
/// operator looks for another spot.
const MANUAL_STUCK: u32 = 3;
/// The base must look still this long before a mode press, s.
const SETTLE_S: f64 = 0.3;

impl Operator {
    pub(super) fn look(&mut self, t: f64, at: f64, s: &SimTruth) {
        self.see_motion(s);
        if s.flags & truth_flags::COMPLETED != 0 {
            self.stroke = None;
            self.aim = Vector3::zeros();
            self.enter(Phase::Done);
            return;
        }
        if matches!(self.phase, Phase::GaveUp | Phase::Done) {
            self.aim = Vector3::zeros();
            return;
        }
        let leg = (s.stage, s.flags & truth_flags::HOLDING != 0);
        if leg != self.leg {
            let first = self.leg.0 == u32::MAX;
            self.leg = leg;
            self.reach_now = self.p.arm_reach;
            self.near_now = 0.0;
            self.auto_stuck = (0, [0.0; 2]);
            self.slips_this_leg = 0;
            // a grasp or a release is followed up by its own phase
            if first || !matches!(self.phase, Phase::Grip | Phase::Lift) {
                self.start_planning(t, s);
                return;
            }
        }
        match self.phase {
            Phase::Waiting => self.start_planning(t, s),
            Phase::Planning => {
                self.aim = Vector3::zeros();
                // a planner that did not answer (no room seen yet): ask again
                if t - self.requested_at > 3.0 {
                    self.start_planning(t, s);
                }
            }
            Phase::Drive => self.drive(t, s),
            Phase::Approach => self.approach(t, s),
            Phase::Switch(to) => self.switch(t, s, to),
            Phase::Reach => self.reach(t, at, s),
            Phase::Grip => self.grip(t, s),
            Phase::Lift => self.lift(t, at, s),
            Phase::Done | Phase::GaveUp => {}
        }
    }

    /// The base's speed and turn rate from the poses seen at least 0.1 s apart, and the mode
    /// and ξ the robot applies.
    fn see_motion(&mut self, s: &SimTruth) {
        self.seen_mode = s.command_mode;
        self.seen_xi_v = s.xi.xi_v;
        self.seen_clearance = s.clearance;
        match self.vel_ref {
            Some((t0, p0)) if s.t_sim >= t0 => {
                let dt = s.t_sim - t0;
                if dt >= 0.1 {
                    let (sn, cs) = p0[2].sin_cos();
                    let v = ((s.pose[0] - p0[0]) * cs + (s.pose[1] - p0[1]) * sn) / dt;
                    self.vel = (v, wrap(s.pose[2] - p0[2]) / dt);
                    self.vel_ref = Some((s.t_sim, s.pose));
                }
            }
            _ => self.vel_ref = Some((s.t_sim, s.pose)),
        }
    }

    fn base_still(&self) -> bool {
        self.vel.0.abs() < STILL.0 && self.vel.1.abs() < STILL.1
    }

    pub(super) fn start_planning(&mut self, t: f64, s: &SimTruth) {
        self.seq = self.seq.wrapping_add(1);
        let m = self.p.arm_mount;
        self.request = Some(PlanRequest {
            seq: self.seq,
            from: s.pose,
            goal: s.goal_xy,
            reach: self.reach_now,
            standoff: self.p.standoff.min(self.reach_now),
            mount: [m[0], m[1]],
            gap: if self.manual() { plan::PARK_GAP } else { self.p.auto_gap.max(self.gap_seen) },
        });
        self.requested_at = t;
        self.stroke = None;
        self.aim = Vector3::zeros();
        self.plan = None;
        self.enter(Phase::Planning);
    }

    fn replan(&mut self, t: f64, s: &SimTruth) {
        self.slips.replans += 1;
        self.slips_this_leg += 1;
        if self.slips_this_leg > MAX_REPLANS {
            // the arm fell short from the spots tried (it trusts it less each time), or no way
            let why = if self.reach_now < self.p.arm_reach - 1e-9 { Outcome::OutOfReach { closest: self.goal_distance(s) } } else { Outcome::NoRoute };
            self.gave_up = Some((why, s.goal_xy, self.reach_now));
            self.aim = Vector3::zeros();
            self.enter(Phase::GaveUp);
            return;
        }
        self.start_planning(t, s);
    }

    /// Per-phase set-up on entering it.
    pub(super) fn on_enter(&mut self, phase: Phase) {
        match phase {
            Phase::Approach => match self.reposition_to.take() {
                // a reposition is judged against the same view: by how far the arm fell short
                Some(s) => self.stop_at = s * (1.0 + self.judgement),
                None => {
                    self.judgement = (self.p.distance_bias + self.p.distance_sd * self.gauss()).clamp(-0.45, 0.45);
                    self.stop_at = self.plan.map(|p| p.park_distance).unwrap_or(self.p.standoff);
                }
            },
            Phase::Reach => {
                // no more turning: the stylus back to the middle sideways first
                let mut centred = self.hand;
                centred.y = 0.0;
                let t = self.last_t.unwrap_or(0.0);
                self.stroke = Some(Stroke { from: self.hand, to: centred, t0: t, t1: t + 2.0 * MIN_STROKE_S });
                self.aim = centred;
                self.stroke_err = f64::INFINITY;
                self.no_progress = 0;
                self.clipped = 0;
                // Eq. 8: pulling back hands the motion to the base; a trained operator pulls back
                // only a little from where the arm took over, and learns where the base does
                self.x_floor = if self.xi_follows_stylus() { self.hand.x - 0.008 } else { f64::NEG_INFINITY };
                self.x_learnt = f64::NEG_INFINITY;
                self.y_limit = f64::INFINITY;
                self.last_stroke = None;
                let r_tip = self.newest_seen.map(|s| self.arm_error(&s)[3]).unwrap_or(0.4);
                self.model = self.believed_model(r_tip.max(0.1));
                self.model0 = self.model;
            }
            _ => {}
        }
    }

    /// Goes on to `next`, in mode `mode` when switching is manual: switches first, unless the
    /// operator forgets to (then it notices when the wrong part moves).
    pub(super) fn enter_with_mode(&mut self, mode: Mode, next: Phase) {
        if !self.manual() || self.seen_mode == mode as u32 {
            self.enter_next(next);
            return;
        }
        if self.chance(self.p.p_forget_mode) {
            self.slips.forgotten_modes += 1;
            self.wrong_mode = Some((mode, self.last_t.unwrap_or(0.0)));
            self.enter_next(next);
            return;
        }
        self.after_switch = next;
        self.enter(Phase::Switch(mode));
    }

    fn enter_next(&mut self, next: Phase) {
        if next == Phase::Planning {
            if let Some(s) = self.newest_seen {
                self.start_planning(self.last_t.unwrap_or(0.0), &s);
                return;
            }
        }
        self.enter(next);
    }

    /// Manual: whether the phase may go on in the mode it needs (`need`). Acting in the wrong
    /// mode after a forgotten switch is seen (the wrong part moves) a reaction time and a
    /// moment later; then, or at once for any other wrong mode, the operator stops and switches
    /// (false: the phase has changed).
    fn in_mode(&mut self, t: f64, need: Mode) -> bool {
        if !self.manual() || self.seen_mode == need as u32 {
            self.wrong_mode = None;
            return true;
        }
        if let Some((m, since)) = self.wrong_mode {
            if m == need && t - since < self.p.reaction_ms * 1e-3 + 0.5 {
                return true;
            }
        }
        self.wrong_mode = None;
        self.stroke = None;
        self.aim = Vector3::zeros();
        self.after_switch = self.phase;
        self.enter(Phase::Switch(need));
        false
    }

    /// Forward push and sideways push for a heading error `alpha` (rad, + = left) and `to_go`
    /// (m) left to drive: the crossover gain on heading, a position loop on the distance,
    /// slower for turns the base cannot make at speed, on the spot when facing away.
    fn steer(&mut self, alpha: f64, to_go: f64) {
        let p = &self.p;
        let [g_v, g_w] = self.believed_k_b();
        let wc = p.crossover_rad_s;
        let y = (wc * alpha / g_w).clamp(-p.turn_reach, p.turn_reach);
        let w_avail = g_w * p.turn_reach;
        let facing = if alpha.abs() > 1.0 { 0.0 } else { alpha.cos().powi(2) };
        let mut v = (wc * to_go).clamp(-g_v * p.drive_reach, g_v * p.drive_reach) * facing;
        let kappa = 2.0 * alpha.sin().abs() / p.lookahead_m;
        if kappa * v.abs() > w_avail {
            v = v.signum() * w_avail / kappa;
        }
        if !self.manual() && v > 0.0 {
            v *= self.push;
        }
        self.aim = Vector3::new(v / g_v, y, 0.0);
    }

    /// Automatic: a push the base does not follow (it slows near things, Eq. 8) is eased off,
    /// step by step; in the open it comes back (`recover`).
    fn ease(&mut self, t: f64, recover_per_s: f64) {
        if self.manual() {
            return;
        }
        let expected = self.believed_k_b()[0] * self.hand.x;
        // stalled: (almost) no motion for the push, not merely slow
        if self.hand.x > 0.1 * self.p.drive_reach && self.vel.0 < (0.15 * expected).min(0.005) {
            let since = *self.stalled_since.get_or_insert(t);
            if t - since > 0.5 {
                self.push = (self.push * 0.8).max(0.05);
                self.stalled_since = Some(t);
            }
        } else {
            self.stalled_since = None;
            if self.vel.0 > 0.6 * expected {
                // one look per sample, 100 Hz
                self.push = (self.push + 0.01 * recover_per_s).min(1.0);
            }
        }
    }

    fn drive(&mut self, t: f64, s: &SimTruth) {
        if !self.in_mode(t, Mode::Navigation) {
            return;
        }
        let Some(plan) = self.plan else { return self.start_planning(t, s) };
        let pts = plan.points();
        let n = pts.len();
        let pos = [s.pose[0], s.pose[1]];
        let yaw = s.pose[2];
        if plan.reverse_first && self.via == 1 && n > 1 {
            let (sn, cs) = yaw.sin_cos();
            let behind = -((pts[1][0] - pos[0]) * cs + (pts[1][1] - pos[1]) * sn);
            if behind > 0.02 {
                let g_v = self.believed_k_b()[0];
                let v = (self.p.crossover_rad_s * behind).min(0.6 * g_v * self.p.drive_reach);
                self.aim = Vector3::new(-v / g_v, 0.0, 0.0);
                return;
            }
            self.via = 2;
        }
        if n < 2 || self.via >= n {
            self.enter(Phase::Approach);
            return;
        }
        let dist = |a: P2, b: P2| (b[0] - a[0]).hypot(b[1] - a[1]);
        // past a point once it is near or its segment is behind
        while self.via < n - 1 {
            let (a, b) = (pts[self.via - 1], pts[self.via]);
            let e = [b[0] - a[0], b[1] - a[1]];
            let l2 = (e[0] * e[0] + e[1] * e[1]).max(1e-12);
            let u = ((pos[0] - a[0]) * e[0] + (pos[1] - a[1]) * e[1]) / l2;
            if dist(pos, b) < 0.5 * self.p.lookahead_m || u >= 1.0 {
                self.via += 1;
            } else {
                break;
            }
        }
        let end = pts[n - 1];
        if self.via == n - 1 && dist(pos, end) < 0.1 {
            self.enter(Phase::Approach);
            return;
        }
        let (a, b) = (pts[self.via - 1], pts[self.via]);
        let off = shm_types::geom::point_segment_distance(pos, a, b);
        if off > OFF_ROUTE || (self.seen_clearance < TOO_CLOSE && self.hand.x > 0.0) {
            return self.replan(t, s);
        }
        let mut remaining = dist(pos, b);
        for w in pts[self.via..].windows(2) {
            remaining += dist(w[0], w[1]);
        }
        let target = lookahead_point(pts, self.via, pos, self.p.lookahead_m);
        let e = to_base(yaw, [target[0] - pos[0], target[1] - pos[1]]);
        self.steer(e[1].atan2(e[0]), remaining);
        self.ease(t, 0.3);
    }

    fn approach(&mut self, t: f64, s: &SimTruth) {
        if !self.in_mode(t, Mode::Navigation) {
            return;
        }
        let Some(plan) = self.plan else { return self.start_planning(t, s) };
        let pos = [s.pose[0], s.pose[1]];
        let yaw = s.pose[2];
        let phi = plan.heading;
        let u = [phi.cos(), phi.sin()];
        let stage = plan.staging();
        let along = (pos[0] - stage[0]) * u[0] + (pos[1] - stage[1]) * u[1];
        let s_true = self.goal_distance(s);
        let judged = s_true * (1.0 + self.judgement);
        // first face the goal (a full sideways push turns the base even once the arm has the
        // stylus)
        let facing_err = wrap(phi - yaw);
        if along < 0.05 && facing_err.abs() > 0.3 && self.since.is_none() {
            if self.seen_clearance < TOO_CLOSE {
                // turning on the spot swings a corner of the footprint into something: stop,
                // and find a way from here (backing out first, if it is that tight)
                return self.replan(t, s);
            }
            self.steer(facing_err, 0.0);
            return;
        }
        // facing it, with the stylus already given to the arm (a switch that hands over by
        // reach does so as soon as the target is in reach, wherever d stands): reach from here
        // (under Eq. 8 a smaller push still lets the base creep closer: that operator goes on)
        if self.switching == Switching::ReachAware && self.seen_xi_v < ARM_HAS_IT && (s_true <= self.reach_now || self.base_still()) {
            self.enter(Phase::Reach);
            return;
        }
        self.since.get_or_insert(t);
        let ahead = [stage[0] + u[0] * (along + self.p.lookahead_m), stage[1] + u[1] * (along + self.p.lookahead_m)];
        let e = to_base(yaw, [ahead[0] - pos[0], ahead[1] - pos[1]]);
        let alpha = e[1].atan2(e[0]);
        if self.manual() {
            let to_go = judged - self.stop_at;
            let touching = self.seen_clearance < 2.0 * plan::PARK_GAP && to_go > 0.0;
            if to_go.abs() < 0.01 || touching || (to_go < 0.0 && to_go > -0.03) {
                self.aim = Vector3::zeros();
                if self.base_still() {
                    self.enter_with_mode(Mode::Manipulation, Phase::Reach);
                }
                return;
            }
            self.steer(alpha, to_go);
        } else {
            if judged < self.near_now {
                // too close for the arm: pull back (the base backs away)
                let g_v = self.believed_k_b()[0];
                let v = (self.p.crossover_rad_s * (self.near_now + 0.02 - judged)).min(0.5 * g_v * self.p.drive_reach);
                self.aim = Vector3::new(-v / g_v, 0.0, 0.0);
                self.stalled_since = None;
                return;
            }
            // the arm already follows the stylus: the fingertip seen near the target is a surer
            // sign than any distance judged
            let err = self.arm_error(s);
            let near = (err[1].powi(2) + err[2].powi(2) + (err[0] * err[3]).powi(2)).sqrt() < 0.1;
            let reachable = judged <= self.reach_now || near;
            let stalled = self.base_still();
            if reachable && (self.seen_xi_v < ARM_HAS_IT || stalled) {
                self.enter(Phase::Reach);
                return;
            }
            // the base is at the table (the operator sees it all but touch): no closer; the
            // arm tries from here
            if self.seen_clearance < plan::PARK_GAP {
                self.aim = Vector3::zeros();
                if stalled || self.seen_xi_v < ARM_HAS_IT {
                    self.enter(Phase::Reach);
                }
                return;
            }
            self.steer(alpha, judged.max(0.05));
            self.ease(t, 1.0);
        }
    }

    fn switch(&mut self, t: f64, _s: &SimTruth, to: Mode) {
        self.stroke = None;
        self.aim = Vector3::zeros();
        if self.seen_mode == to as u32 && !self.pressing(t) {
            self.press = [None; 2];
            let next = self.after_switch;
            self.enter_next(next);
            return;
        }
        if self.pressing(t) || self.hand.norm() > 0.004 || !self.base_still() {
            self.since = None;
            return;
        }
        let since = *self.since.get_or_insert(t);
        if t - since >= SETTLE_S {
            let think = self.think_time();
            self.start_press(t, buttons::FIRST, think, true);
            self.since = None;
        }
    }

    fn reach(&mut self, t: f64, at: f64, s: &SimTruth) {
        if !self.in_mode(t, Mode::Manipulation) {
            return;
        }
        let auto = !self.manual();
        if auto && self.seen_xi_v > BASE_TOOK_OVER && self.vel.0 < -STILL.0 && self.stroke.is_some_and(|st| !st.done(t)) {
            // pulling back made the base back away: not this far back again; forward to there,
            // and look
            self.x_floor = self.hand.x + 0.006;
            self.x_learnt = self.x_floor;
            let mut to = self.hand;
            to.x = self.x_floor;
            self.stroke = Some(Stroke { from: self.hand, to, t0: t, t1: t + MIN_STROKE_S });
            self.aim = to;
            return;
        }
        let moving = self.stroke.is_some_and(|st| !st.done(t));
        // reach-aware: the arm works beside the table, where any turn shows and swings the
        // footprint's corner towards it — the stylus comes well in at once, and stays on its
        // way in (under Eq. 8 the base has backed off by then)
        let ra = self.switching == Switching::ReachAware;
        let beside = ra && self.seen_clearance < TOO_CLOSE;
        let turning = self.vel.1.abs() > 2.0 * STILL.1 || (beside && self.vel.1.abs() > STILL.1);
        let easing_in = ra && self.stroke.is_some_and(|st| !st.done(t) && st.to.y.abs() <= self.y_limit + 1e-9 && self.y_limit < self.hand.y.abs());
        if auto && turning && self.hand.y.abs() > 0.01 && (moving || beside) && !easing_in {
            // a sideways push turned the base: not this far out sideways again
            self.y_limit = (self.hand.y.abs() - if beside { 0.03 } else { 0.006 }).max(0.0);
            let mut to = self.hand;
            to.y = to.y.clamp(-self.y_limit, self.y_limit);
            self.stroke = Some(Stroke { from: self.hand, to, t0: t, t1: t + MIN_STROKE_S });
            self.aim = to;
            return;
        }
        if let Some(st) = self.stroke {
            if !self.stroke_seen(&st, t, at, s) {
                return;
            }
        }
        let err = self.arm_error(s);
        let e = (err[1].powi(2) + err[2].powi(2) + (err[0] * err[3]).powi(2)).sqrt();
        if e > 0.3 {
            if self.switching == Switching::ReachAware && self.base_still() {
                // the base stopped where the arm cannot get there: not this spot again
                self.spot_failed(s);
            }
            // or lost it (the base moved away): look at the room again
            return self.replan(t, s);
        }
        if e < self.p.tolerance {
            let since = *self.since.get_or_insert(t);
            if t - since >= DWELL_S {
                self.grip_holding = self.leg.1;
                self.stroke = None;
                self.enter(Phase::Grip);
                self.start_press(t, buttons::SECOND, 0.0, false);
            }
            return;
        }
        self.since = None;
        // the fingertip error in metres: (swing arc, reach, height)
        let e3 = Vector3::new(err[0] * err[3], err[1], err[2]);
        if let Some((e_before, hand_before)) = self.last_stroke {
            self.no_progress = if e > 0.8 * self.stroke_err { self.no_progress + 1 } else { 0 };
            // what the stroke did teaches the operator how the arm answers the stylus here
            // (Broyden's rank-one update, as in uncalibrated visual servoing)
            let moved = self.hand - hand_before;
            let n2 = moved.norm_squared();
            // (not while the base moves: that is not the arm answering)
            if n2 > 1e-6 && self.vel.0.abs() < 2.0 * STILL.0 && self.vel.1.abs() < STILL.1 {
                let seen = e_before - e3;
                if auto {
                    // with automatic switching each fingertip axis is learnt from its own
                    // stylus axis (swing ← sideways, reach ← forward, height ← up), sign
                    // included: where ξ blends, the reach can run against the stylus
                    for (row, col) in [(0, 1), (1, 0), (2, 2)] {
                        let du = moved[col];
                        if du.abs() > 0.001 {
                            let j0 = self.model0[(row, col)];
                            let fit = (seen[row] - (self.model.row(row) * moved)[0]) / du + self.model[(row, col)];
                            let bound = 3.0 * j0.abs();
                            self.model[(row, col)] = fit.clamp(-bound, bound);
                            if self.model[(row, col)].abs() < 0.2 * j0.abs() {
                                self.model[(row, col)] = 0.2 * j0.abs() * self.model[(row, col)].signum();
                            }
                        }
                    }
                } else {
                    self.model += (seen - self.model * moved) * moved.transpose() / n2;
                }
            }
        }
        // strokes the stylus cannot make, or that get no closer (near the target: for long),
        // mean the arm cannot get there from here
        let limit = if self.xi_follows_stylus() { 5 } else { 3 };
        let far = e > 4.0 * self.p.tolerance;
        if (far && self.no_progress >= limit) || self.clipped >= 3 || self.no_progress >= 3 * limit {
            return self.arm_short(t, s, err);
        }
        // the stroke the model says removes the error, no longer than the operator trusts it
        let j = self.model;
        let lambda2 = 1e-4;
        let step = (j.transpose() * j + Matrix3::identity() * lambda2).try_inverse().map(|m| m * j.transpose() * e3).unwrap_or_else(Vector3::zeros);
        let trust = if self.xi_follows_stylus() { 0.03 } else { 0.08 };
        let step = if step.norm() > trust { step * (trust / step.norm()) } else { step };
        let want = self.hand + step;
        let mut to = want;
        if auto {
            to.x = to.x.max(self.x_floor);
            to.y = to.y.clamp(-self.y_limit, self.y_limit);
        }
        // the target's width in stylus space, along the axis the fingertip answers most to
        let gain = j.svd(false, false).singular_values.max().max(0.1);
        let width = 2.0 * self.p.tolerance / gain;
        let device_clipped = self.stroke_to(t, to, width);
        let floor_clipped = (to - want).norm() > 0.5 * step.norm().max(1e-4);
        self.clipped = if device_clipped || floor_clipped { self.clipped + 1 } else { 0 };
        self.stroke_err = e;
        self.last_stroke = Some((e3, self.hand));
    }

    /// The operator's model of how the fingertip (swing arc, reach, height) moves per metre of
    /// stylus (x, y, z) near where the hand is: its belief of the mapping's gains through the
    /// stylus's geometry (ξ_s = 1, as trained), for the fingertip radius `r_tip`.
    fn believed_model(&self, r_tip: f64) -> Matrix3<f64> {
        let k = self.believed_k_s();
        let q0 = self.q_of_offset(self.hand);
        let mut j = Matrix3::zeros();
        let h = 1e-4;
        for c in 0..3 {
            let mut d = Vector3::zeros();
            d[c] = h;
            let q1 = self.q_of_offset(self.hand + d);
            // the arm swings the way the hand swings (θ1 mirrored to match), reaches out as the
            // stylus comes in, rises as it rises
            j[(0, c)] = k[0] * r_tip * wrap(q1[0] - q0[0]) / h;
            j[(1, c)] = k[1] * (q1[1] - q0[1]) / h;
            j[(2, c)] = k[2] * (q1[2] - q0[2]) / h;
        }
        j
    }

    /// The arm could not get there from where the base stands and will not come closer: the
    /// next spot must be nearer than this one (the arm trusted less) — or, under reach-aware
    /// switching, where the base stopped farther from the table than planned, no nearer the
    /// tables than that (a person learns where the switching stops the base).
    fn spot_failed(&mut self, s: &SimTruth) {
        let s_true = self.goal_distance(s);
        let gap = self.p.auto_gap.max(self.gap_seen);
        // (under Eq. 8 the base still creeps closer, slowly: no spot is ruled out by it)
        let stops = self.switching == Switching::ReachAware && self.seen_clearance.is_finite();
        if stops && self.seen_clearance - GAP_SEEN_SLACK > gap + GAP_SEEN_SLACK {
            // it parked farther out than it planned: that, not the arm, was wrong
            self.gap_seen = self.seen_clearance - GAP_SEEN_SLACK;
            return;
        }
        self.reach_now = (self.reach_now.min(s_true) - 0.03).max(0.1);
    }

    /// The arm cannot get there from here: drive closer (or back) and try again.
    fn arm_short(&mut self, t: f64, s: &SimTruth, err: [f64; 4]) {
        self.slips.repositions += 1;
        self.stroke = None;
        let s_true = self.goal_distance(s);
        let judged = s_true * (1.0 + self.judgement);
        // repositions (manual) or nudges (automatic) in a row that leave the base where it is
        let here = [s.pose[0], s.pose[1]];
        let (n, at) = self.auto_stuck;
        let moved = (here[0] - at[0]).hypot(here[1] - at[1]) > 0.02;
        self.auto_stuck = if n == 0 || moved { (1, here) } else { (n + 1, at) };
        // short, and the base will not come closer here: another spot, trusting the arm less
        let at_table = self.seen_clearance < plan::PARK_GAP;
        let tries = if self.manual() { MANUAL_STUCK } else { STUCK_NUDGES };
        if err[1] > 0.0 && (self.auto_stuck.0 >= tries || (at_table && !self.manual())) {
            self.auto_stuck = (0, here);
            self.spot_failed(s);
            return self.replan(t, s);
        }
        if self.manual() {
            // the fingertip shows how far it falls short (or overshoots): drive that, and a
            // bit; at the stylus's forward limit the arm is as short as it gets (back up), at
            // its near limit as long (closer)
            let step = 0.005;
            let forward_stop = !self.feasible(&(self.hand + Vector3::new(step, 0.0, 0.0)));
            let back_stop = !self.feasible(&(self.hand - Vector3::new(step, 0.0, 0.0)));
            let short_by = match (forward_stop, back_stop) {
                (true, false) => err[1].min(-0.02),
                (false, true) => err[1].max(0.02),
                _ => err[1],
            };
            self.reposition_to = Some((s_true - short_by - 0.03 * short_by.signum()).max(0.1));
            self.enter_with_mode(Mode::Navigation, Phase::Approach);
        } else {
            // automatic: the base answers the push, so the distance is adjusted from here — a
            // little less push lets the base creep closer, a little more stops it and pulls
            // the arm in; then hold and watch
            let nudge = if err[1] > 0.0 { -0.004 } else { 0.004 };
            let mut to = self.hand;
            // easing off on purpose: below the cautious floor, not below the learnt one
            to.x = (to.x + nudge).max(self.x_learnt);
            self.x_floor = self.x_floor.min(to.x);
            self.stroke = Some(Stroke { from: self.hand, to, t0: t, t1: t + 1.5 });
            self.aim = to;
            self.no_progress = 0;
            self.clipped = 0;
            self.last_stroke = None;
            let _ = judged;
        }
    }

    fn grip(&mut self, t: f64, s: &SimTruth) {
        if self.pressing(t) {
            return;
        }
        self.press = [None; 2];
        let holding = s.flags & truth_flags::HOLDING != 0;
        if holding != self.grip_holding {
            if holding {
                self.lift_from = s.ee[2];
                self.enter(Phase::Lift);
            } else if s.stage < s.steps {
                self.enter_with_mode(Mode::Navigation, Phase::Planning);
            }
            return;
        }
        // missed: reach again
        self.enter(Phase::Reach);
    }

    fn lift(&mut self, t: f64, at: f64, s: &SimTruth) {
        if let Some(st) = self.stroke {
            if !self.stroke_seen(&st, t, at, s) {
                return;
            }
        }
        let up = self.lift_from + self.p.lift - s.ee[2];
        if up < 0.2 * self.p.lift || self.clipped >= 1 {
            self.clipped = 0;
            self.stroke = None;
            self.enter_with_mode(Mode::Navigation, Phase::Planning);
            return;
        }
        let to = self.hand + Vector3::new(0.0, 0.0, up / self.believed_k_s()[2]);
        let clipped = self.stroke_to(t, to, 2.0 * self.p.tolerance / self.believed_k_s()[2]);
        self.clipped = clipped as u32;
    }
}

type P2 = [f64; 2];

/// The point `l` ahead along the route from the base's projection onto the segment ending at
/// `pts[via]`, or the route's end.
fn lookahead_point(pts: &[P2], via: usize, pos: P2, l: f64) -> P2 {
    let (a, b) = (pts[via - 1], pts[via]);
    let e = [b[0] - a[0], b[1] - a[1]];
    let len = e[0].hypot(e[1]).max(1e-12);
    let u = (((pos[0] - a[0]) * e[0] + (pos[1] - a[1]) * e[1]) / len).clamp(0.0, len);
    let mut left = l;
    let mut from = [a[0] + e[0] * u / len, a[1] + e[1] * u / len];
    for &to in &pts[via..] {
        let d = (to[0] - from[0]).hypot(to[1] - from[1]);
        if d >= left {
            let f = left / d.max(1e-12);
            return [from[0] + (to[0] - from[0]) * f, from[1] + (to[1] - from[1]) * f];
        }
        left -= d;
        from = to;
    }
    pts[pts.len() - 1]
}
