//! The mapping core per case (SPEC §6) and under supervision: each case computes what SPEC
//! §3–5 say, the buttons do what `cases.rs` documents, stale and bad inputs hold, and fresh
//! inputs blend back without a step. Synthetic samples on a synthetic 1 kHz clock.

use proptest::prelude::*;
use shm_types::{buttons, DeviceStatus, Engagement, MapperStatus, Mode, RobotFeedback, StylusState};
use teleop_core::cases::{Case, SupervisionConfig};
use teleop_core::config::TeleopdConfig;
use teleop_core::guidance;
use teleop_core::mapper::{Mapper, Outputs};
use teleop_core::xi::{self, XiLaw};

const MS: u64 = 1_000_000;
const RESUME_MS: u64 = 300;

fn stack(case: Case) -> TeleopdConfig {
    let mut s = TeleopdConfig::default();
    s.mapping.case = case.config();
    // these tests hold the paper's equations tick by tick; the field bound spreads a change of
    // F_e over time (its own tests are in feedback.rs, its effect in the lab's feel tests)
    s.mapping.feedback.field_stiffness_n_per_m = 0.0;
    s.validate().unwrap();
    s
}

/// The stylus as the test holds it.
#[derive(Debug, Clone, Copy)]
struct Hand {
    p_m: [f64; 3],
    q_m: [f64; 3],
    buttons: u32,
}

/// What the robot reports.
#[derive(Debug, Clone, Copy)]
struct World {
    d: f64,
    d_bo: [f64; 2],
    d_st: [f64; 3],
    f_tou: [f64; 3],
    /// the target's reach margin, if the robot side knows a target (case S3's input)
    margin: Option<f64>,
}

const HAND: Hand = Hand { p_m: [0.03, 0.02, 0.0], q_m: [0.3, 0.15, 0.05], buttons: 0 };
const FAR: World = World { d: 2.0, d_bo: [2.0, 0.0], d_st: [1.0, 0.0, 0.0], f_tou: [0.0; 3], margin: None };

struct Sim {
    core: Mapper,
    now: u64,
    seq_s: u64,
    seq_f: u64,
    last: Option<Outputs>,
    /// what the stylus samples say of the hand
    engagement: Engagement,
}

impl Sim {
    fn new(stack: &TeleopdConfig) -> Self {
        Sim { core: Mapper::new(stack), now: 1_000_000_000, seq_s: 0, seq_f: 0, last: None, engagement: Engagement::Engaged }
    }

    fn case(case: Case) -> Self {
        Self::new(&stack(case))
    }

    fn stylus_sample(&mut self, h: Hand, status: DeviceStatus) -> StylusState {
        self.seq_s += 1;
        StylusState {
            seq: self.seq_s,
            stamp_ns: self.now,
            status: status as u32,
            buttons: h.buttons,
            engagement: self.engagement as u32,
            _reserved: 0,
            joints: [0.0; 6],
            p_m: h.p_m,
            q_m: h.q_m,
        }
    }

    /// One 1 ms tick: the stylus sample (if any), feedback (if any, every 10th tick like a
    /// 100 Hz driver), then the step.
    fn tick(&mut self, hand: Option<Hand>, world: Option<World>) -> Outputs {
        self.now += MS;
        if let Some(w) = world {
            if (self.now / MS).is_multiple_of(10) {
                self.seq_f += 1;
                let f = RobotFeedback {
                    seq: self.seq_f,
                    stamp_ns: self.now,
                    status: if w.margin.is_some() { shm_types::driver_status::REACH_KNOWN } else { 0 },
                    d: w.d,
                    d_bo: w.d_bo,
                    d_st: w.d_st,
                    f_tou: w.f_tou,
                    reach_margin: w.margin.unwrap_or(0.0),
                    ..Default::default()
                };
                self.core.on_feedback(&f, self.now);
            }
        }
        if let Some(h) = hand {
            let s = self.stylus_sample(h, DeviceStatus::Ok);
            self.core.on_stylus(&s, self.now);
        }
        let out = self.core.step(self.now);
        self.last = Some(out);
        out
    }

    fn run(&mut self, ms: u64, hand: Option<Hand>, world: Option<World>) -> Vec<Outputs> {
        (0..ms).map(|_| self.tick(hand, world)).collect()
    }

    /// Live inputs until the start-up blend is over.
    fn settle(&mut self, hand: Hand, world: World) -> Outputs {
        self.run(RESUME_MS + 20, Some(hand), Some(world));
        let out = self.tick(Some(hand), Some(world));
        assert_eq!(self.core.status(), MapperStatus::Running);
        out
    }

    /// Presses and holds a button for `ms` ticks, then releases it for as long.
    fn click(&mut self, hand: Hand, world: World, button: u32, ms: u64) -> Outputs {
        self.run(ms, Some(Hand { buttons: hand.buttons | button, ..hand }), Some(world));
        self.run(ms, Some(hand), Some(world));
        self.tick(Some(hand), Some(world))
    }
}

fn xi5(o: &Outputs) -> [f64; 5] {
    let x = o.command.xi;
    [x.xi_v, x.xi_omega, x.xi_theta, x.xi_r, x.xi_h]
}

fn close(a: f64, b: f64, tol: f64, what: &str) {
    assert!((a - b).abs() <= tol, "{what}: {a} vs {b} (tol {tol})");
}

fn close3(a: [f64; 3], b: [f64; 3], tol: f64, what: &str) {
    for i in 0..3 {
        close(a[i], b[i], tol, &format!("{what}[{i}]"));
    }
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// The mapped θ_s1 for Q_m's waist angle: the affine map of SPEC §4 (mirrored by default),
/// asymmetric (range onto range) or constant-scale (scale 1 about the range centres).
fn theta_s1(stack: &TeleopdConfig, asymmetric: bool, theta_m: f64) -> f64 {
    let ((m0, m1), (s0, s1)) = (stack.devices.theta_m1, stack.devices.theta_s1);
    assert!(stack.mapping.gains.theta1_mirror);
    if asymmetric {
        let k = -(s1 - s0) / (m1 - m0);
        k * theta_m + (s1 - k * m0)
    } else {
        -stack.mapping.constant_scale.arm_scale * theta_m + 0.5 * (s0 + s1) + 0.5 * (m0 + m1) * stack.mapping.constant_scale.arm_scale
    }
}

#[test]
fn starting_before_any_stylus() {
    let stack = stack(Case::S2);
    let mut sim = Sim::new(&stack);
    for out in sim.run(50, None, Some(FAR)) {
        assert_eq!(out.command.status, MapperStatus::Starting as u32);
        assert_eq!(out.force.status, MapperStatus::Starting as u32);
        assert_eq!(out.command.mode, Mode::Hold as u32);
        assert_eq!(out.command.eta, [0.0; 2]);
        assert_eq!(out.force.f_e, [0.0; 3]);
        assert_eq!(out.command.stylus_seq, 0);
        // the carrying pose T_s: ξ_s = 0
        close3(out.command.q_s, [theta_s1(&stack, true, 0.0), 0.1, 0.2], 1e-12, "q_s");
    }
    assert_eq!(sim.core.status(), MapperStatus::Starting);
}

#[test]
fn manual_cases_toggle_on_a_first_button_press_edge() {
    for case in [Case::S1, Case::C1, Case::C3] {
        let mut sim = Sim::case(case);
        let out = sim.settle(HAND, FAR);
        // starts in navigation: ξ_b = 1, ξ_s = 0
        assert_eq!(xi5(&out), [1.0, 1.0, 0.0, 0.0, 0.0], "{case:?}");
        assert_eq!(out.command.mode, Mode::Navigation as u32);
        // held for 200 ticks: one toggle, not one per tick
        let pressed = Hand { buttons: buttons::FIRST, ..HAND };
        for out in sim.run(200, Some(pressed), Some(FAR)) {
            assert_eq!(xi5(&out), [0.0, 0.0, 1.0, 1.0, 1.0], "{case:?}: manipulation while held");
            assert_eq!(out.command.mode, Mode::Manipulation as u32);
        }
        let out = sim.tick(Some(HAND), Some(FAR));
        assert_eq!(xi5(&out), [0.0, 0.0, 1.0, 1.0, 1.0], "{case:?}: release does not toggle");
        assert_eq!(sim.core.mode_switches, 1);
        assert!(!sim.core.navigation());
        let out = sim.click(HAND, FAR, buttons::FIRST, 30);
        assert_eq!(xi5(&out), [1.0, 1.0, 0.0, 0.0, 0.0], "{case:?}: second press back to navigation");
        assert_eq!(sim.core.mode_switches, 2);
        // ξ does not depend on d in the manual cases
        let near = World { d: 0.05, ..FAR };
        let out = sim.run(50, Some(HAND), Some(near)).pop().unwrap();
        assert_eq!(xi5(&out), [1.0, 1.0, 0.0, 0.0, 0.0], "{case:?}");
    }
}

#[test]
fn s3_takes_xi_from_the_reach_margin_and_says_when_it_has_none() {
    let stack = stack(Case::S3);
    let (sw, ra) = (&stack.mapping.switching, &stack.mapping.reach_aware);
    let mut sim = Sim::new(&stack);
    sim.settle(HAND, FAR);
    for d in [0.1, 0.25, 0.35, 2.0] {
        for p in [[0.04, 0.0, 0.0], [-0.03, 0.03, 0.01]] {
            let hand = Hand { p_m: p, ..HAND };
            let (xn, yn) = xi::normalise(sw, p[0], p[1]);
            for margin in [Some(0.2), Some(0.0), Some(-0.02), Some(-0.1), None] {
                let out = sim.run(11, Some(hand), Some(World { d, margin, ..FAR })).pop().unwrap();
                let want = xi::reach_aware_xi(sw, ra, d, xn, yn, margin);
                assert_eq!(out.command.xi, want, "d {d} p {p:?} margin {margin:?}");
                assert_eq!(out.force.xi, want);
                // with a target the mode says reach-aware; without one S3 switched as S2 did
                let mode = if margin.is_some() { Mode::ReachAware } else { Mode::Blended };
                assert_eq!(out.command.mode, mode as u32, "margin {margin:?}");
                if margin.is_none() {
                    assert_eq!(want, xi::xi(sw, d, xn, yn));
                }
            }
        }
    }
}

#[test]
fn automatic_cases_follow_eqs_8_and_9_and_ignore_the_first_button() {
    for case in [Case::S2, Case::C2, Case::C4, Case::C5] {
        let stack = stack(case);
        let mut sim = Sim::new(&stack);
        sim.settle(HAND, FAR);
        for d in [0.0, 0.1, 0.15, 0.25, 0.35, 0.6, 2.0] {
            for p in [[0.05, 0.0, 0.0], [-0.08, 0.03, 0.01], [0.2, -0.12, 0.0]] {
                let hand = Hand { p_m: p, ..HAND };
                let out = sim.run(11, Some(hand), Some(World { d, ..FAR })).pop().unwrap();
                // x̃ = x_m/x_max, ỹ = y_m/y_max, clamped (Eq. 7)
                let sw = &stack.mapping.switching;
                let (xn, yn) = ((p[0] / sw.x_max).clamp(-1.0, 1.0), (p[1] / sw.y_max).clamp(-1.0, 1.0));
                assert_eq!(out.x_norm, [xn, yn]);
                let want = xi::xi(&stack.mapping.switching, d, xn, yn);
                assert_eq!(out.command.xi, want, "{case:?} d {d} p {p:?}");
                assert_eq!(out.force.xi, want);
                assert_eq!(out.command.mode, Mode::Blended as u32);
                assert_eq!(out.d, d);
            }
        }
        // Algorithm 1's ends, by hand: far → navigation, near pushing forward → manipulation
        let far = sim.run(11, Some(HAND), Some(World { d: 2.0, ..FAR })).pop().unwrap();
        assert!(far.command.xi.xi_v > 0.999 && far.command.xi.xi_h < 1e-6, "{case:?} {:?}", far.command.xi);
        let fwd = Hand { p_m: [0.05, 0.0, 0.0], ..HAND };
        let near = sim.run(11, Some(fwd), Some(World { d: 0.05, ..FAR })).pop().unwrap();
        assert!(near.command.xi.xi_v < 0.01 && near.command.xi.xi_h > 0.999, "{case:?} {:?}", near.command.xi);
        let before = sim.run(11, Some(HAND), Some(FAR)).pop().unwrap();
        let after = sim.click(HAND, FAR, buttons::FIRST, 20);
        assert_eq!(before.command.xi, after.command.xi, "{case:?}: the first button does not switch");
        assert_eq!(sim.core.mode_switches, 0);
    }
}

#[test]
fn constant_scale_and_asymmetric_mappings_use_their_gains() {
    let hand = Hand { p_m: [0.04, -0.03, 0.0], q_m: [0.4, 0.15, 0.06], buttons: 0 };
    // manual cases: ξ is exactly 0/1, so the references are the gains times the stylus
    for (case, asym) in [(Case::C1, false), (Case::S1, false), (Case::C3, true)] {
        let stack = stack(case);
        let (k_v, k_w, k_r, k_h) = if asym { (1.5, 1.0, 1.6, 1.5) } else { (1.0, 1.0, 1.0, 1.0) };
        // T_s = (0.1, 0.2) asymmetric; the constant-scale mapping's own (t_r, t_h) = (0.23, 0.04)
        let (t_r, t_h) = if asym { (0.1, 0.2) } else { (0.23, 0.04) };
        let mut sim = Sim::new(&stack);
        let nav = sim.settle(hand, FAR);
        close(nav.command.eta[0], k_v * 0.04, 1e-12, "v");
        close(nav.command.eta[1], k_w * -0.03, 1e-12, "ω");
        // navigation: the arm rests at the carrying pose T_s
        close3(nav.command.q_s, [theta_s1(&stack, asym, 0.0), t_r, t_h], 1e-12, "carrying pose");
        // manipulation: η = 0, Q_s = K_s·Q_m + T_s (the blend after the toggle is a jump in S1:
        // ξ jumps, and so does Q_s)
        let man = sim.click(hand, FAR, buttons::FIRST, 10);
        assert_eq!(man.command.eta, [0.0; 2], "{case:?}");
        close3(man.command.q_s, [theta_s1(&stack, asym, 0.4), k_r * 0.15 + t_r, k_h * 0.06 + t_h], 1e-12, &format!("{case:?} q_s"));
    }
    // automatic cases: the same ξ, different gains
    let eta = |case: Case| {
        let mut sim = Sim::case(case);
        sim.settle(hand, FAR).command.eta
    };
    let (c4, c5) = (eta(Case::C4), eta(Case::C5));
    let xi = xi::xi(&TeleopdConfig::default().mapping.switching, 2.0, 0.4, -0.3);
    close(c4[0], xi.xi_v * 1.0 * 0.04, 1e-12, "C4 v");
    close(c5[0], xi.xi_v * 1.5 * 0.04, 1e-12, "C5 v");
    close(c4[1], xi.xi_omega * 1.0 * -0.03, 1e-12, "C4 ω");
    close(c5[1], xi.xi_omega * 1.0 * -0.03, 1e-12, "C5 ω");
}

#[test]
fn force_feedback_is_on_or_off_with_the_case() {
    // obstacle 0.5 m ahead: f_rep = −3/(9·0.25 + 1) = −0.923077 N along x (corrected Eq. 14);
    // target 0.1 m ahead: f_att = 2·tanh(10·0.1) = 1.523188 N along x (Eq. 15), plus f_tou
    let w = World { d: 2.0, d_bo: [0.5, 0.0], d_st: [0.1, 0.0, 0.0], f_tou: [0.0, 0.0, -0.5], margin: None };
    let f_rep = -3.0 / 3.25;
    let f_att = 2.0 * 1.0f64.tanh();
    for case in [Case::C1, Case::C2, Case::S1] {
        let mut sim = Sim::case(case);
        for out in sim.run(RESUME_MS + 50, Some(HAND), Some(w)) {
            assert_eq!(out.force.f_e, [0.0; 3], "{case:?}: no force feedback");
        }
        let out = sim.click(HAND, w, buttons::FIRST, 5);
        assert_eq!(out.force.f_e, [0.0; 3], "{case:?}");
    }
    // C3: manual, force on: navigation feels f_b, manipulation f_s (ξ_v, ξ_h are 0/1), each
    // put onto the stylus through the mapping at the hand's pose (teleop_core::guidance)
    let stack = stack(Case::C3);
    let mapping = stack.case_mapping().unwrap();
    let sw = &stack.mapping.switching;
    let on_stylus = |xi: &shm_types::Xi, automatic: bool| {
        guidance::jacobians(&mapping, sw, if automatic { XiLaw::Distance(w.d) } else { XiLaw::Button }, HAND.p_m, HAND.q_m, xi).expect("a regular pose")
    };
    let mut sim = Sim::case(Case::C3);
    let nav = sim.settle(HAND, w);
    // navigation far from everything: the base follows the stylus one for one, so f_b is as is
    close3(nav.force.f_e, [f_rep, 0.0, 0.0], 1e-9, "C3 navigation F_e = f_b");
    close3(nav.terms.f_b, [f_rep, 0.0, 0.0], 1e-9, "f_b");
    close3(nav.terms.f_s, [0.0; 3], 1e-12, "f_s: the parked arm does not follow the stylus");
    let man = sim.click(HAND, w, buttons::FIRST, 5);
    let want = guidance::stylus_forces(&on_stylus(&man.command.xi, false), &man.command.xi, [f_rep, 0.0], [f_att, 0.0, -0.5]).1;
    close3(man.force.f_e, want, 1e-9, "C3 manipulation F_e = f_s on the stylus");
    close(norm(man.force.f_e), norm([f_att, 0.0, -0.5]), 1e-9, "|F_e| = |f_s|: the magnitude is the paper's");
    // C4, C5, S2: automatic, force on: F_e = ξ_v·f_b + ξ_h·f_s
    for case in [Case::C4, Case::C5, Case::S2] {
        let stack = self::stack(case);
        let mapping = stack.case_mapping().unwrap();
        let mut sim = Sim::case(case);
        let out = sim.settle(HAND, w);
        let x = out.command.xi;
        let j = guidance::jacobians(&mapping, &stack.mapping.switching, XiLaw::Distance(w.d), HAND.p_m, HAND.q_m, &x).unwrap();
        let (fb, fs) = guidance::stylus_forces(&j, &x, [f_rep, 0.0], [f_att, 0.0, -0.5]);
        let want = std::array::from_fn(|i| x.xi_v * fb[i] + x.xi_h * fs[i]);
        close3(out.force.f_e, want, 1e-9, &format!("{case:?} F_e"));
        assert!(out.force.f_e[0] < -0.9, "{case:?}: far from the target the obstacle dominates");
    }
    // the bound: a 10 N contact force is rendered at 3.5 N
    let hard = World { f_tou: [0.0, 0.0, -10.0], ..w };
    let mut sim = Sim::case(Case::C3);
    sim.settle(HAND, hard);
    let out = sim.click(HAND, hard, buttons::FIRST, 5);
    close(norm(out.force.f_e), 3.5, 1e-9, "|F_e| bounded");
}

#[test]
fn the_second_button_toggles_the_gripper_in_every_case() {
    let open = TeleopdConfig::default().devices.gripper_max;
    for case in Case::ALL {
        let mut sim = Sim::case(case);
        let out = sim.settle(HAND, FAR);
        assert_eq!(out.command.gripper, open, "{case:?}: starts open");
        let before = out.command.xi;
        let pressed = Hand { buttons: buttons::SECOND, ..HAND };
        for out in sim.run(100, Some(pressed), Some(FAR)) {
            assert_eq!(out.command.gripper, 0.0, "{case:?}: closed while held, once");
        }
        let out = sim.run(50, Some(HAND), Some(FAR)).pop().unwrap();
        assert_eq!(out.command.gripper, 0.0, "{case:?}: stays closed after release");
        assert_eq!(out.command.xi, before, "{case:?}: the second button does not switch");
        let out = sim.click(HAND, FAR, buttons::SECOND, 10);
        assert_eq!(out.command.gripper, open, "{case:?}: open again");
        // both buttons at once: both act
        let both = sim.click(HAND, FAR, buttons::FIRST | buttons::SECOND, 10);
        assert_eq!(both.command.gripper, 0.0);
        assert_eq!(sim.core.navigation(), case.config().switching != teleop_core::cases::Switching::Manual);
    }
}

/// A stylus position that drives the base and moves the arm at once (d between d1 and d2).
const MIDWAY: World = World { d: 0.25, d_bo: [0.25, 0.0], d_st: [0.1, 0.05, 0.0], f_tou: [0.0; 3], margin: None };
const BUSY: Hand = Hand { p_m: [0.02, 0.06, 0.0], q_m: [0.5, 0.2, 0.08], buttons: 0 };

#[test]
fn a_silent_stylus_holds_the_robot_after_20_ms() {
    for case in Case::ALL {
        let mut sim = Sim::case(case);
        let live = sim.settle(BUSY, MIDWAY);
        assert!(live.command.eta[1].abs() > 0.005, "{case:?}: a moving base to stop: {:?}", live.command.eta);
        // silent for up to 20 ms: still running on the last sample
        for out in sim.run(20, None, Some(MIDWAY)) {
            assert_eq!(out.command.status, MapperStatus::Running as u32, "{case:?}");
        }
        let held = sim.run(100, None, Some(MIDWAY));
        for out in &held {
            assert_eq!(out.command.status, MapperStatus::StylusStale as u32, "{case:?}");
            assert_eq!(out.force.status, MapperStatus::StylusStale as u32);
            assert_eq!(out.command.mode, Mode::Hold as u32);
            assert_eq!(out.command.eta, [0.0; 2], "{case:?}: base stops");
            assert_eq!(out.force.f_e, [0.0; 3], "{case:?}: no force");
            assert_eq!(out.command.q_s, live.command.q_s, "{case:?}: the arm holds");
            assert_eq!(out.command.stylus_seq, live.command.stylus_seq);
        }
    }
}

#[test]
fn stale_robot_feedback_stops_the_base_and_the_force_but_not_the_arm() {
    let stack = stack(Case::C3);
    let w = World { d_bo: [0.4, 0.0], ..FAR };
    let mut sim = Sim::new(&stack);
    sim.settle(HAND, w);
    // manipulation, where the arm follows the stylus and F_e = f_s ≠ 0
    let man = sim.click(HAND, w, buttons::FIRST, 5);
    assert!(norm(man.force.f_e) > 0.5);
    // navigation too, for a moving base
    sim.click(HAND, w, buttons::FIRST, 5);
    // feedback stops: still fresh up to 200 ms after the last sample (every 10 ms)
    let outs = sim.run(189, Some(HAND), None);
    assert!(outs.iter().all(|o| o.command.status == MapperStatus::Running as u32));
    assert!(outs.last().unwrap().command.eta[0] > 0.02);
    let outs = sim.run(30, Some(HAND), None);
    let stale: Vec<_> = outs.iter().filter(|o| o.command.status == MapperStatus::RobotStale as u32).collect();
    assert!(stale.len() >= 19, "robot stale after 200 ms: {} of 30", stale.len());
    for o in &stale {
        assert_eq!(o.command.eta, [0.0; 2], "no driving blind");
        assert_eq!(o.force.f_e, [0.0; 3], "no robot-derived force");
    }
    // the arm mapping continues: in manipulation Q_s follows Q_m
    let out = sim.click(HAND, w, buttons::FIRST, 1);
    assert!(!sim.core.navigation());
    let moved = Hand { q_m: [0.2, 0.2, 0.1], ..HAND };
    let out2 = sim.run(20, Some(moved), None).pop().unwrap();
    assert_eq!(out2.command.status, MapperStatus::RobotStale as u32);
    assert_ne!(out.command.q_s, out2.command.q_s);
    close3(out2.command.q_s, [theta_s1(&stack, true, 0.2), 1.6 * 0.2 + 0.1, 1.5 * 0.1 + 0.2], 1e-12, "q_s follows");
    assert_eq!(out2.force.f_e, [0.0; 3]);
}

/// Consecutive outputs while resuming: status Resuming then Running, and every reference moves
/// at most by (its whole distance)·dt/resume_ms per tick.
fn check_blend(outs: &[Outputs], from: &Outputs, eta_target: [f64; 2], q_target: [f64; 3], what: &str) {
    let tick = 1.0 / RESUME_MS as f64;
    let first = &outs[0];
    assert_eq!(first.command.status, MapperStatus::Resuming as u32, "{what}");
    // the first live tick sends what the hold sent
    for i in 0..2 {
        close(first.command.eta[i], from.command.eta[i], 1e-12, &format!("{what} first η"));
    }
    close3(first.command.q_s, from.command.q_s, 1e-12, &format!("{what} first q_s"));
    let mut prev = from;
    let mut saw_running = false;
    for o in outs {
        for (i, t) in eta_target.iter().enumerate() {
            let step = (o.command.eta[i] - prev.command.eta[i]).abs();
            assert!(step <= (t - from.command.eta[i]).abs() * tick + 1e-12, "{what}: η[{i}] stepped by {step}");
        }
        for (i, t) in q_target.iter().enumerate() {
            let step = (o.command.q_s[i] - prev.command.q_s[i]).abs();
            assert!(step <= (t - from.command.q_s[i]).abs() * tick + 1e-12, "{what}: q_s[{i}] stepped by {step}");
        }
        let status = MapperStatus::from_u32(o.command.status).unwrap();
        if saw_running {
            assert_eq!(status, MapperStatus::Running, "{what}");
        } else if status == MapperStatus::Running {
            saw_running = true;
        } else {
            assert_eq!(status, MapperStatus::Resuming, "{what}");
        }
        prev = o;
    }
    assert!(saw_running, "{what}: back to running");
    let last = outs.last().unwrap();
    for (e, t) in last.command.eta.iter().zip(eta_target) {
        close(*e, t, 1e-12, what);
    }
    close3(last.command.q_s, q_target, 1e-12, what);
}

#[test]
fn a_returning_stylus_blends_back_without_a_step() {
    for case in Case::ALL {
        let mut sim = Sim::case(case);
        let first = sim.settle(BUSY, MIDWAY);
        sim.run(50, None, Some(MIDWAY));
        let held = sim.last.unwrap();
        assert_eq!(held.command.status, MapperStatus::StylusStale as u32);
        // the hand moved while the stylus was silent: the live references differ from the held
        let moved = Hand { p_m: [-0.03, -0.05, 0.0], q_m: [-0.4, 0.12, 0.02], buttons: 0 };
        let outs = sim.run(RESUME_MS + 30, Some(moved), Some(MIDWAY));
        // what a fresh core with no history computes for the moved hand
        let mut fresh = Sim::case(case);
        let target = fresh.settle(moved, MIDWAY);
        assert!(target.command.eta != first.command.eta);
        check_blend(&outs, &held, target.command.eta, target.command.q_s, &format!("{case:?}"));
    }
}

#[test]
fn returning_robot_feedback_blends_the_base_back() {
    for case in [Case::S2, Case::C3, Case::C4] {
        let mut sim = Sim::case(case);
        let live = sim.settle(BUSY, MIDWAY);
        sim.run(250, Some(BUSY), None);
        let stale = sim.last.unwrap();
        assert_eq!(stale.command.status, MapperStatus::RobotStale as u32);
        assert_eq!(stale.command.eta, [0.0; 2]);
        // feedback again (the first sample arrives within 10 ticks): η and F_e ramp from 0, Q_s
        // was never held
        let mut outs = sim.run(RESUME_MS + 40, Some(BUSY), Some(MIDWAY));
        let back = outs.iter().position(|o| o.command.status != MapperStatus::RobotStale as u32).unwrap();
        assert!(back < 10);
        let outs: Vec<_> = outs.drain(back..).collect();
        check_blend(&outs, &stale, live.command.eta, live.command.q_s, &format!("{case:?} robot back"));
        for o in &outs {
            assert!(norm(o.force.f_e) <= norm(live.force.f_e) + 1e-12);
        }
    }
}

#[test]
fn both_inputs_back_together_blend_linearly() {
    for case in [Case::S2, Case::C3] {
        let mut sim = Sim::case(case);
        let live = sim.settle(BUSY, MIDWAY);
        sim.run(250, None, None);
        assert_eq!(sim.last.unwrap().command.status, MapperStatus::StylusStale as u32);
        // both back: the stylus ramp starts at once, the robot's with the first feedback sample;
        // η follows the later of the two, never their product (which would step up to 2× as fast)
        let mut outs = sim.run(RESUME_MS + 40, Some(BUSY), Some(MIDWAY));
        let back = outs.iter().position(|o| o.command.status != MapperStatus::RobotStale as u32).unwrap();
        assert!((1..10).contains(&back), "{back}");
        let from = outs[back - 1];
        assert_eq!(from.command.eta, [0.0; 2]);
        let outs: Vec<_> = outs.drain(back..).collect();
        check_blend(&outs, &from, live.command.eta, live.command.q_s, &format!("{case:?} both back"));
    }
}

#[test]
fn a_stylus_that_says_it_stops_or_failed_holds_at_once() {
    let mut sim = Sim::case(Case::S1);
    let live = sim.settle(BUSY, FAR);
    sim.now += MS;
    let mut s = sim.stylus_sample(Hand { buttons: buttons::ALL, ..BUSY }, DeviceStatus::Stopping);
    s.p_m = [0.2, 0.2, 0.0];
    sim.core.on_stylus(&s, sim.now);
    let out = sim.core.step(sim.now);
    assert_eq!(out.command.status, MapperStatus::StylusStale as u32, "no 20 ms wait");
    assert_eq!(out.command.eta, [0.0; 2]);
    assert_eq!(out.command.q_s, live.command.q_s);
    assert_eq!(out.command.gripper, live.command.gripper, "its buttons are ignored");
    assert!(sim.core.navigation());
    // a device fault: status fault, hold
    sim.now += MS;
    let s = sim.stylus_sample(BUSY, DeviceStatus::Fault);
    sim.core.on_stylus(&s, sim.now);
    let out = sim.core.step(sim.now);
    assert_eq!(out.command.status, MapperStatus::Fault as u32);
    assert_eq!(out.force.f_e, [0.0; 3]);
    assert_eq!(out.command.eta, [0.0; 2]);
    // the device back: blend back
    let outs = sim.run(RESUME_MS + 10, Some(BUSY), Some(FAR));
    assert_eq!(outs[0].command.status, MapperStatus::Resuming as u32);
    assert_eq!(outs.last().unwrap().command.status, MapperStatus::Running as u32);
}

#[test]
fn an_input_ages_from_its_stamp_not_from_its_arrival() {
    let mut sim = Sim::case(Case::S2);
    sim.settle(BUSY, MIDWAY);
    // this loop stalled 25 ms: the sample it finds now was stamped before the stall, and the
    // one after it is only 5 ms late, still fresh
    let mut s = sim.stylus_sample(BUSY, DeviceStatus::Ok);
    sim.now += 25 * MS;
    sim.core.on_stylus(&s, sim.now);
    assert_eq!(sim.core.step(sim.now).command.status, MapperStatus::StylusStale as u32, "stale at once");
    s = sim.stylus_sample(BUSY, DeviceStatus::Ok);
    sim.now += 5 * MS;
    sim.core.on_stylus(&s, sim.now);
    assert!(sim.core.stylus_fresh(sim.now));
    // feedback stamped 190 ms before it arrives has 10 ms left, not 200
    sim.seq_f += 1;
    let f = RobotFeedback { seq: sim.seq_f, stamp_ns: sim.now - 190 * MS, d: 2.0, ..Default::default() };
    sim.core.on_feedback(&f, sim.now);
    assert!(sim.core.robot_fresh(sim.now + 10 * MS) && !sim.core.robot_fresh(sim.now + 11 * MS));
    // a stamp ahead of the arrival (within the gate's slack) buys no extra time
    let ahead = sim.stylus_sample(BUSY, DeviceStatus::Ok);
    let ahead = StylusState { stamp_ns: sim.now + 30 * MS, ..ahead };
    sim.core.on_stylus(&ahead, sim.now);
    assert!(sim.core.stylus_fresh(sim.now + 20 * MS) && !sim.core.stylus_fresh(sim.now + 21 * MS));
}

#[test]
fn outputs_a_receiver_would_reject_become_a_fault_hold() {
    // a configuration whose base gains map beyond what a robot command may carry (2 m/s): the
    // loader refuses it, and the core still holds (Fault) if one is built in code anyway
    let mut stack = stack(Case::C1);
    stack.mapping.limits.v_max = 3.0;
    stack.mapping.constant_scale.base_gain = 30.0;
    assert_eq!(stack.validate().unwrap_err().key, "mapping.limits.v_max");
    let mut sim = Sim::new(&stack);
    let fast = Hand { p_m: [0.1, 0.0, 0.0], ..HAND };
    let outs = sim.run(RESUME_MS + 50, Some(fast), Some(FAR));
    let mut faults = 0;
    for o in &outs {
        assert_eq!(o.command.validate(), Ok(()));
        assert_eq!(o.force.validate(), Ok(()));
        if o.command.status == MapperStatus::Fault as u32 {
            faults += 1;
            assert_eq!(o.command.eta, [0.0; 2]);
            assert_eq!(o.command.mode, Mode::Hold as u32);
        }
    }
    assert!(faults > 0 && sim.core.faults == faults, "{faults} faults, core counted {}", sim.core.faults);
    // a slower hand is fine again, and blends back from the hold
    let slow = Hand { p_m: [0.05, 0.0, 0.0], ..HAND };
    let outs = sim.run(RESUME_MS + 20, Some(slow), Some(FAR));
    assert_eq!(outs.last().unwrap().command.status, MapperStatus::Running as u32);
    close(outs.last().unwrap().command.eta[0], 1.5, 1e-12, "30·0.05");
    // (the first tick changed the hand, not the blend)
    for w in outs[1..].windows(2) {
        assert!((w[1].command.eta[0] - w[0].command.eta[0]).abs() <= 1.5 / RESUME_MS as f64 + 1e-12);
    }
}

#[test]
fn supervision_deadlines_come_from_the_configuration() {
    let mut stack = stack(Case::S2);
    stack.mapping.supervision = SupervisionConfig { stylus_stale_ms: 50.0, robot_stale_ms: 500.0, resume_ms: 0.0, lost_link_ms: 1000.0 };
    let mut sim = Sim::new(&stack);
    // resume_ms = 0: no blend at all
    sim.tick(Some(HAND), Some(FAR));
    let out = sim.run(10, Some(HAND), Some(FAR)).pop().unwrap();
    assert_eq!(out.command.status, MapperStatus::Running as u32);
    let outs = sim.run(60, None, Some(FAR));
    assert!(outs[..49].iter().all(|o| o.command.status == MapperStatus::Running as u32));
    assert!(outs[51..].iter().all(|o| o.command.status == MapperStatus::StylusStale as u32));
}

fn arb_hand() -> impl Strategy<Value = Option<Hand>> {
    prop::option::weighted(
        0.8,
        (prop::array::uniform3(-0.3..0.3f64), -1.0..1.0f64, 0.05..0.26f64, -0.1..0.2f64, 0u32..4).prop_map(|(p, t, r, h, b)| Hand {
            p_m: p,
            q_m: [t, r, h],
            buttons: b,
        }),
    )
}

fn arb_world() -> impl Strategy<Value = Option<World>> {
    prop::option::weighted(
        0.9,
        (0.0..5.0f64, prop::array::uniform2(-3.0..3.0f64), prop::array::uniform3(-1.0..1.0f64), prop::array::uniform3(-20.0..20.0f64))
            .prop_map(|(d, d_bo, d_st, f_tou)| World { d, d_bo, d_st, f_tou, margin: None }),
    )
}

#[test]
fn a_stylus_not_engaged_holds_the_robot_and_its_buttons_do_nothing() {
    for e in [Engagement::Released, Engagement::Docked, Engagement::AwaitNeutral, Engagement::Clutched, Engagement::Checking] {
        let mut sim = Sim::case(Case::S2);
        let live = sim.settle(HAND, FAR);
        assert!(live.command.eta[0] > 0.0, "the stylus drives while engaged");
        sim.engagement = e;
        let gripper = live.command.gripper;
        for out in sim.run(200, Some(Hand { buttons: buttons::SECOND, ..HAND }), Some(FAR)) {
            assert_eq!(out.command.status, MapperStatus::Disengaged as u32, "{e:?}");
            assert_eq!((out.command.eta, out.force.f_e, out.command.mode), ([0.0; 2], [0.0; 3], Mode::Hold as u32), "{e:?}");
            assert_eq!(out.command.q_s, live.command.q_s, "{e:?}: the arm holds");
            assert_eq!(out.command.gripper, gripper, "{e:?}: a press while disengaged toggles nothing");
        }
        // engaged again: the references blend back from the hold, no step
        sim.engagement = Engagement::Engaged;
        let outs = sim.run(RESUME_MS + 20, Some(HAND), Some(FAR));
        assert!(outs.windows(2).all(|w| (w[1].command.eta[0] - w[0].command.eta[0]).abs() < 0.01), "{e:?}");
        assert_eq!(outs.last().unwrap().command.status, MapperStatus::Running as u32);
    }
}

#[test]
fn re_engaging_re_anchors_the_arm_so_it_takes_up_from_where_it_stopped() {
    // C3 in manipulation: Q_s follows Q_m
    let mut sim = Sim::case(Case::C3);
    sim.settle(HAND, FAR);
    let before = sim.click(HAND, FAR, buttons::FIRST, 5);
    let before = sim.run(RESUME_MS + 20, Some(HAND), Some(FAR)).pop().unwrap_or(before);
    assert_eq!(before.command.mode, Mode::Manipulation as u32);
    // clutched, the stylus moves 40 mm in reach and 30 mm down; released there
    sim.engagement = Engagement::Clutched;
    let moved = Hand { q_m: [HAND.q_m[0] - 0.1, HAND.q_m[1] + 0.04, HAND.q_m[2] - 0.03], ..HAND };
    sim.run(100, Some(moved), Some(FAR));
    sim.engagement = Engagement::Engaged;
    let after = sim.run(RESUME_MS + 20, Some(moved), Some(FAR));
    for o in &after {
        for i in 0..3 {
            assert!(
                (o.command.q_s[i] - before.command.q_s[i]).abs() < 1e-9,
                "the arm took up where it stopped: {:?} vs {:?}",
                o.command.q_s,
                before.command.q_s
            );
        }
    }
    // and from there it follows the stylus's moves, not its position
    let further = Hand { q_m: [moved.q_m[0], moved.q_m[1] + 0.01, moved.q_m[2]], ..moved };
    let o = sim.run(50, Some(further), Some(FAR)).pop().unwrap();
    assert!((o.command.q_s[1] - before.command.q_s[1] - 0.01 * TeleopdConfig::default().mapping.gains.k_r).abs() < 1e-6, "{:?}", o.command.q_s);
    // a refuted suspicion (checking) is no indexing: no re-anchor
    let mut sim = Sim::case(Case::C3);
    sim.settle(HAND, FAR);
    sim.click(HAND, FAR, buttons::FIRST, 5);
    sim.run(RESUME_MS + 20, Some(HAND), Some(FAR));
    sim.engagement = Engagement::Checking;
    sim.run(30, Some(moved), Some(FAR));
    sim.engagement = Engagement::Engaged;
    let o = sim.run(RESUME_MS + 20, Some(moved), Some(FAR)).pop().unwrap();
    assert!((o.command.q_s[1] - before.command.q_s[1] - 0.04 * TeleopdConfig::default().mapping.gains.k_r).abs() < 1e-6, "{:?}", o.command.q_s);
}

proptest! {
    /// Whatever valid inputs arrive, with whatever gaps: every output is a valid sample, |F_e| is
    /// bounded, and no state but running/resuming drives the base or pushes the hand.
    #[test]
    fn outputs_are_always_valid_and_holds_are_still(
        case in prop::sample::select(Case::ALL.to_vec()),
        steps in prop::collection::vec((arb_hand(), arb_world(), 1u64..40, prop::sample::select(Engagement::ALL.to_vec())), 1..60),
    ) {
        let mut sim = Sim::case(case);
        for (hand, world, ms, engagement) in steps {
            sim.engagement = engagement;
            for _ in 0..ms {
                let o = sim.tick(hand, world);
                if hand.is_some() && engagement != Engagement::Engaged {
                    prop_assert_eq!(o.command.status, MapperStatus::Disengaged as u32);
                }
                prop_assert_eq!(o.command.validate(), Ok(()));
                prop_assert_eq!(o.force.validate(), Ok(()));
                prop_assert!(norm(o.force.f_e) <= 3.5 + 1e-9);
                prop_assert_eq!(o.command.status, o.force.status);
                let status = MapperStatus::from_u32(o.command.status).unwrap();
                if !matches!(status, MapperStatus::Running | MapperStatus::Resuming) {
                    prop_assert_eq!(o.command.eta, [0.0; 2]);
                    prop_assert_eq!(o.force.f_e, [0.0; 3]);
                }
                if !case.config().force_feedback {
                    prop_assert_eq!(o.force.f_e, [0.0; 3]);
                }
            }
        }
    }
}

#[test]
fn after_a_lost_link_the_robot_resumes_only_from_neutral_and_the_arm_takes_up_where_it_stopped() {
    // C3 in manipulation (Q_s follows Q_m), and S2 (the base follows P_m)
    let mut sim = Sim::case(Case::C3);
    sim.settle(HAND, FAR);
    sim.click(HAND, FAR, buttons::FIRST, 5);
    let before = sim.run(RESUME_MS + 20, Some(HAND), Some(FAR)).pop().unwrap();
    assert_eq!(before.command.mode, Mode::Manipulation as u32);
    // a short drop-out (300 ms): stale, then back without any neutral
    sim.run(300, Some(HAND), None);
    let o = sim.run(RESUME_MS + 30, Some(HAND), Some(FAR)).pop().unwrap();
    assert_eq!(o.command.status, MapperStatus::Running as u32, "a short drop-out is no lost link");
    // the link dies; once it is found stale the stylus moves 40 mm in reach and stays 30 mm off
    // neutral. While only stale the arm follows; once lost (1 s) it goes back to where it was
    // when the feedback went silent, and holds.
    let moved = Hand { p_m: [0.03, 0.0, 0.0], q_m: [HAND.q_m[0], HAND.q_m[1] + 0.04, HAND.q_m[2]], ..HAND };
    sim.run(250, Some(HAND), None);
    let lost = sim.run(1250, Some(moved), None);
    assert!(lost[..600].iter().all(|o| o.command.status == MapperStatus::RobotStale as u32 && o.command.q_s != before.command.q_s), "stale: the arm follows");
    assert!(lost[1000..].iter().all(|o| o.command.q_s == before.command.q_s && o.command.mode == Mode::Hold as u32), "lost: held as it was");
    assert!(lost[1000..].iter().all(|o| o.command.eta == [0.0; 2] && o.force.f_e == [0.0; 3]));
    assert_eq!(sim.core.lost_links, 1);
    // the feedback is back; the stylus is still 30 mm out: held, and a press does nothing
    let gripper = before.command.gripper;
    let waiting = sim.run(500, Some(Hand { buttons: buttons::SECOND, ..moved }), Some(FAR));
    assert!(waiting[20..].iter().all(|o| o.command.status == MapperStatus::AwaitNeutral as u32 && o.command.eta == [0.0; 2] && o.force.f_e == [0.0; 3]));
    assert!(waiting.iter().all(|o| o.command.q_s == before.command.q_s && o.command.gripper == gripper));
    // at neutral (p_m 2 mm) it resumes; the arm continues from where it stopped, no step
    let neutral = Hand { p_m: [0.002, 0.0, 0.0], ..moved };
    let back = sim.run(RESUME_MS + 30, Some(neutral), Some(FAR));
    assert_eq!(back.last().unwrap().command.status, MapperStatus::Running as u32);
    for o in &back {
        close3(o.command.q_s, before.command.q_s, 1e-9, "re-anchored: the 40 mm moved while the link was down do not count");
    }
    let further = Hand { q_m: [neutral.q_m[0], neutral.q_m[1] + 0.01, neutral.q_m[2]], ..neutral };
    let o = sim.run(50, Some(further), Some(FAR)).pop().unwrap();
    close(o.command.q_s[1] - before.command.q_s[1], 0.01 * TeleopdConfig::default().mapping.gains.k_r, 1e-6, "and it follows the moves from there");

    // S2: the base does not start on the feedback's return, only from neutral
    let mut sim = Sim::case(Case::S2);
    let live = sim.settle(HAND, FAR);
    assert!(live.command.eta[0] > 0.0);
    sim.run(1200, Some(HAND), None);
    let waiting = sim.run(300, Some(HAND), Some(FAR));
    assert!(waiting.iter().all(|o| o.command.eta == [0.0; 2]), "the stylus 36 mm forward: the base waits");
    let o = sim.run(RESUME_MS + 30, Some(Hand { p_m: [0.0, 0.0, 0.0], ..HAND }), Some(FAR)).pop().unwrap();
    assert_eq!(o.command.status, MapperStatus::Running as u32);
    let o = sim.run(100, Some(HAND), Some(FAR)).pop().unwrap();
    assert!(o.command.eta[0] > 0.0, "and then drives again");
}
