//! The operator model in isolation: what it sees when, how the hand meets the force and the
//! device, how it takes a plan. Closed-loop behaviour (every case completes every world) is
//! tested through the lockstep loop in teleop-lab.

use super::*;
use haptic_driver::kinematics::{position, OmniParams};
use shm_types::SimRoom;

fn operator(seed: u64, switching: Switching) -> Operator {
    let p = OperatorParams { seed, ..Default::default() };
    p.validate("operator").unwrap();
    Operator::new(p, OmniParams::default(), switching)
}

/// The robot at the origin facing +x, the goal `goal` ahead, stage 0 of one.
fn truth(t: f64, goal: [f64; 2]) -> SimTruth {
    SimTruth { t_sim: t, steps: 1, goal_xy: goal, command_mode: Mode::Navigation as u32, clearance: 2.0, ..Default::default() }
}

/// A room 8 × 6 m, walls only, one object ahead at (3, 0) and its place behind.
fn open_room() -> SimRoom {
    let mut w = SimRoom { footprint: [0.58, 0.38], start: [0.0, 0.0, 0.0], ..Default::default() };
    let c = [[-2.0, -3.0], [6.0, -3.0], [6.0, 3.0], [-2.0, 3.0], [-2.0, -3.0]];
    for k in 0..4 {
        w.segments[k] = [c[k][0], c[k][1], c[k + 1][0], c[k + 1][1], 2.0, -1.0];
    }
    w.n_segments = 4;
    w.n_steps = 1;
    w.objects[0] = [3.0, 0.0, 0.2, 0.03];
    w.places[0] = [-1.0, 0.0, 0.0, 0.06];
    w
}

/// The stylus tip from neutral, by the device's own kinematics, for the joints `q`.
fn tip_of(q: &[f64; 6]) -> Vector3<f64> {
    let omni = OmniParams::default();
    position(&omni, q) - Vector3::from(omni.neutral)
}

#[test]
fn nothing_is_acted_on_before_the_reaction_time() {
    let mut op = operator(1, Switching::Automatic);
    op.perceive(0.0, &truth(0.0, [3.0, 0.0]));
    let reaction = OperatorParams::default().reaction_ms * 1e-3;
    let mut t = 0.0;
    while t < reaction - 0.002 {
        op.sample(t);
        assert!(op.take_request().is_none(), "asked for a plan at {t:.3} s, before the {reaction} s reaction time");
        t += 1e-3;
    }
    op.sample(reaction + 0.001);
    let req = op.take_request().expect("a plan request once the sample is seen");
    assert_eq!(req.goal, [3.0, 0.0]);
    assert_eq!(op.phase(), Phase::Planning);
}

#[test]
fn a_stale_plan_is_ignored_and_an_impossible_task_ends_with_its_reason() {
    let mut op = operator(1, Switching::Manual);
    op.perceive(0.0, &truth(0.0, [3.0, 0.0]));
    op.sample(0.5);
    let req = op.take_request().unwrap();
    let mut old = Planner::new(&open_room()).plan(&req);
    old.seq = req.seq.wrapping_sub(1);
    op.accept(&old);
    assert_eq!(op.phase(), Phase::Planning, "an answer to an older request changes nothing");
    let mut none = old;
    (none.seq, none.outcome) = (req.seq, Outcome::OutOfReach { closest: 0.9 });
    op.accept(&none);
    assert_eq!(op.phase(), Phase::GaveUp);
    use haptic_driver::script::{Hand, StylusSource};
    assert_eq!(op.hand(), Hand::Released, "it lets go of the stylus");
    assert!(!op.finished(), "the device runs on while the stylus falls");
    let why = op.gave_up().expect("a reason");
    assert!(why.contains("out of the arm's reach") && why.contains("0.90"), "{why}");
    // its hand goes back to rest, and the device's loop ends LET_GO_S later
    for k in 0..2000 {
        op.sample(0.5 + k as f64 * 1e-3);
    }
    assert!(op.tip.norm() < 0.01, "tip {:?} after giving up", op.tip);
    assert!(op.finished(), "a source that gave up ends the device's loop");
}

#[test]
fn on_a_straight_route_it_pushes_forward_and_holds_the_middle_sideways() {
    let mut op = operator(3, Switching::Automatic);
    let goal = [3.0, 0.0];
    op.perceive(0.0, &truth(0.0, goal));
    op.sample(0.3);
    let req = op.take_request().unwrap();
    let plan = Planner::new(&open_room()).plan(&req);
    assert_eq!(plan.outcome, Outcome::Route);
    op.accept(&plan);
    assert_eq!(op.phase(), Phase::Drive);
    // the robot has not moved yet: the operator pushes towards the route, straight ahead
    let mut tip = Vector3::zeros();
    for k in 300..1500 {
        let t = k as f64 * 1e-3;
        if k % 10 == 0 {
            op.perceive(t, &truth(t, goal));
        }
        tip = tip_of(&op.sample(t).0);
    }
    assert!(tip.x > 0.01, "forward is +x on the stylus (Eq. 10: v = ξ_v·k_v·x_m): tip {tip:?}");
    assert!(tip.y.abs() < 0.3 * tip.x.abs(), "no turn on a straight route: tip {tip:?}");
}

#[test]
fn a_felt_force_gives_way_against_the_grip_until_the_hand_adapts() {
    let p = OperatorParams::default();
    let mut op = operator(5, Switching::Automatic);
    op.feel([1.0, 0.0, 0.0]);
    let mut x = Vec::new();
    for k in 0..8000 {
        let q = op.sample(k as f64 * 1e-3).0;
        x.push(tip_of(&q).x);
    }
    // the hand's stiffness takes the force at first (1 N / 300 N/m ≈ 3.3 mm) ...
    let early = x[300];
    let expect = 1.0 / p.hand_stiffness;
    assert!(early > 0.5 * expect && early < 1.5 * expect, "{early} m after 0.3 s against {expect} m");
    // ... and the hand learns to push against it (force_adapt_ms): most of the give is gone
    let late = x[7999];
    assert!(late.abs() < 0.3 * expect, "{late} m after 8 s");
}

#[test]
fn the_tip_never_leaves_the_device_whatever_it_is_told() {
    let omni = OmniParams::default();
    let mut op = operator(9, Switching::Automatic);
    // a goal far off to the side and a force that keeps pushing out
    op.perceive(0.0, &truth(0.0, [0.0, 40.0]));
    op.sample(0.3);
    op.take_request();
    op.feel([0.0, 3.0, 3.0]);
    for k in 300..5000 {
        let (q, _) = op.sample(k as f64 * 1e-3);
        assert!(q.iter().all(|v| v.is_finite()), "{q:?}");
        assert!(omni.within_limits(&q), "joints {q:?} beyond the device's limits at {k} ms");
    }
}

#[test]
fn the_same_seed_moves_the_same_and_another_seed_differently() {
    let run = |seed| {
        let mut op = operator(seed, Switching::Automatic);
        op.feel([0.2, -0.1, 0.0]);
        (0..3000).map(|k| op.sample(k as f64 * 1e-3).0).collect::<Vec<_>>()
    };
    assert_eq!(run(11), run(11));
    assert_ne!(run(11), run(12), "the tremor is the operator's own");
}

#[test]
fn a_population_differs_but_every_operator_is_valid() {
    let base = OperatorParams::default();
    let ops: Vec<_> = (0..12).map(|i| population::sample(&base, 1, i, 0)).collect();
    for (i, o) in ops.iter().enumerate() {
        o.validate("operator").unwrap_or_else(|e| panic!("operator {i}: {e}"));
    }
    let spread = |f: fn(&OperatorParams) -> f64| {
        let v: Vec<f64> = ops.iter().map(f).collect();
        v.iter().cloned().fold(f64::NEG_INFINITY, f64::max) - v.iter().cloned().fold(f64::INFINITY, f64::min)
    };
    assert!(spread(|o| o.reaction_ms) > 10.0);
    assert!(spread(|o| o.mental_ms) > 100.0);
    assert!(spread(|o| o.throughput_bits_s) > 0.2);
}

#[test]
fn a_learnt_stand_off_without_a_spot_falls_back_to_the_trained_one_before_giving_up() {
    let mut op = operator(1, Switching::ReachAware);
    op.perceive(0.0, &truth(0.0, [3.0, 0.0]));
    op.sample(0.5);
    let first = op.take_request().unwrap();
    assert_eq!(first.gap, op.p.auto_gap);
    // the base was seen to stop 10 cm farther out than planned
    op.gap_seen = op.p.auto_gap + 0.1;
    op.start_planning(0.5, &truth(0.5, [3.0, 0.0]));
    let learnt = op.take_request().unwrap();
    assert!((learnt.gap - (op.p.auto_gap + 0.1)).abs() < 1e-12, "{learnt:?}");
    let mut none = Planner::new(&open_room()).plan(&learnt);
    none.outcome = Outcome::OutOfReach { closest: 0.9 };
    op.accept(&none);
    assert_eq!(op.phase(), Phase::Planning, "no spot that far out is no reason to stop");
    assert!(!haptic_driver::script::StylusSource::finished(&op));
    let trained = op.take_request().expect("asked again");
    assert_eq!(trained.gap, op.p.auto_gap);
    none.seq = trained.seq;
    op.accept(&none);
    assert_eq!(op.phase(), Phase::GaveUp, "with the trained stand-off the reason stands");
    assert!(op.gave_up().unwrap().contains("out of the arm's reach"));
}

#[test]
fn across_a_link_a_stroke_shows_in_a_picture_taken_once_its_last_command_arrived() {
    let mut op = operator(1, Switching::Automatic);
    op.see_link(0.3);
    let st = Stroke { from: Vector3::zeros(), to: Vector3::new(0.0, 0.0, 0.01), t0: 9.5, t1: 10.0 };
    let lagged = |ms: u32| SimTruth { age_us: ms * 1000, ..truth(10.0, [1.0, 0.0]) };
    // a picture that does not tell its lag, or tells less than half the round trip: one round
    // trip after the stroke's end
    for lag in [0, 1, 100] {
        assert!(!op.stroke_seen(&st, 10.3, 10.29, &lagged(lag)), "lag {lag} ms");
        assert!(op.stroke_seen(&st, 10.31, 10.31, &lagged(lag)), "lag {lag} ms");
    }
    // one held up in the robot's queue arrives as late but was taken before the stroke ended
    assert!(!op.stroke_seen(&st, 10.31, 10.31, &lagged(400)));
    assert!(!op.stroke_seen(&st, 10.6, 10.54, &lagged(400)), "taken at 10.14 s");
    assert!(op.stroke_seen(&st, 10.6, 10.56, &lagged(400)), "taken at 10.16 s, half a round trip after");
    // not before the stroke itself is done, however fresh the picture
    assert!(!op.stroke_seen(&st, 9.9, 10.4, &lagged(1)));
    // on one host (no round trip), any picture after the stroke's end
    op.see_link(0.0);
    assert!(op.stroke_seen(&st, 10.0, 10.0, &lagged(0)));
}
