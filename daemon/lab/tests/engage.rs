//! Presence and engagement through the whole stack on simulated time: a scripted stylus (its
//! `hand` column lets go and takes up again) on the mock device, whose stylus falls as an
//! Omni's does when nobody holds it, driving the simulated youBot through the mapper and the
//! proxy. The robot must move only under a hand, and only from neutral.

use haptic_driver::engage::ButtonRole;
use haptic_driver::kinematics::inverse_position;
use haptic_driver::script::Script;
use nalgebra::Vector3;
use robot_proxy::sim::world::World;
use shm_types::{Engagement, MapperStatus};
use teleop_lab::lockstep::{run_script_with, Tick};
use teleop_lab::stack::StackConfig;

/// A key of the script: time s, stylus offset from neutral (m), buttons, hand (`1`, `0`, `dock`).
type Key = (f64, [f64; 3], u32, &'static str);

/// The script of `keys` for the default Omni, through its CSV form (the hand column as a user
/// writes it).
fn script(stack: &StackConfig, keys: &[Key]) -> Script {
    let o = &stack.haptic.omni;
    let mut csv = String::from("t,j1,j2,j3,j4,j5,j6,buttons,hand\n");
    for (t, off, b, hand) in keys {
        let q = inverse_position(o, &(Vector3::from(o.neutral) + Vector3::from(*off))).expect("in reach");
        csv.push_str(&format!("{t},{},{},{},0,0,0,{b},{hand}\n", q[0], q[1], q[2]));
    }
    Script::parse(&csv).unwrap()
}

fn world() -> World {
    World::from_toml_str(robot_proxy::sim::driver::DEFAULT_WORLD).unwrap()
}

/// Every tick of `seconds` of the script, and the engagement counters.
fn run(stack: &StackConfig, keys: &[Key], seconds: f64) -> (Vec<Tick>, haptic_driver::engage::EngageCounters) {
    let mut ticks = Vec::new();
    let c = run_script_with(stack, world(), script(stack, keys), seconds, |t| ticks.push(*t)).unwrap();
    (ticks, c)
}

/// The base's speed from the ground truth, m/s, at each tick where it is known (the truth
/// arrives at the proxy's rate: the speed over the last 50 ms of poses).
fn speeds(ticks: &[Tick]) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    for (i, t) in ticks.iter().enumerate().skip(50) {
        let a = &ticks[i - 50];
        if a.truth.t_sim > 0.0 && t.truth.t_sim > a.truth.t_sim {
            let d = (t.truth.pose[0] - a.truth.pose[0]).hypot(t.truth.pose[1] - a.truth.pose[1]);
            out.push((t.t, d / (t.truth.t_sim - a.truth.t_sim)));
        }
    }
    out
}

const FORWARD: [f64; 3] = [0.045, 0.0, 0.0];
const NEUTRAL: [f64; 3] = [0.0; 3];

#[test]
fn a_stylus_let_go_at_full_speed_stops_the_base_within_20_ms_and_the_robot_within_500_ms() {
    let stack = StackConfig::default();
    let keys: &[Key] = &[(0.0, NEUTRAL, 0, "1"), (1.5, FORWARD, 0, "1"), (6.0, FORWARD, 0, "1"), (6.0005, FORWARD, 0, "0"), (9.0, FORWARD, 0, "0")];
    let (ticks, counters) = run(&stack, keys, 9.0);
    let v = speeds(&ticks);
    let before = v.iter().filter(|(t, _)| (5.5..6.0).contains(t)).map(|(_, s)| *s).fold(f64::INFINITY, f64::min);
    assert!(before > 0.05, "the base drove at full speed before the hand let go: {before:.3} m/s");
    // the first sample without a hand
    let gone = ticks.iter().position(|t| t.t >= 6.0005).unwrap();
    let zero = ticks[gone..].iter().position(|t| t.eta == [0.0, 0.0]).expect("the base command went to zero");
    eprintln!("base command zero {zero} ms after the hand let go; {counters:?}");
    assert!(zero <= 20, "the base command went to zero {zero} ms after the first sample without a hand");
    assert!(ticks[gone + zero..].iter().all(|t| t.eta == [0.0, 0.0] && t.status == MapperStatus::Disengaged as u32), "and stayed zero");
    assert!(ticks[gone + zero..].iter().all(|t| t.stylus.engagement != Engagement::Engaged as u32));
    let slow = v.iter().filter(|(t, _)| *t >= 6.5).map(|(_, s)| *s).fold(0.0, f64::max);
    assert!(slow < 0.02, "the base still moves at {slow:.3} m/s 500 ms after the hand let go");
    // the stylus fell, and the force went with the hand
    let end = ticks.last().unwrap();
    assert!(end.stylus.p_m[2] < -0.02, "the stylus fell: {:?}", end.stylus.p_m);
    assert!(ticks[gone + 50..].iter().all(|t| t.rendered == [0.0; 3]), "no force on a stylus nobody holds");
    assert_eq!((counters.presence_lost, counters.regrabs), (1, 0));
}

#[test]
fn a_stack_started_with_the_stylus_away_from_neutral_stays_still_until_neutral() {
    let stack = StackConfig::default();
    let keys: &[Key] =
        &[(0.0, [0.03, 0.02, 0.0], 0, "1"), (4.0, [0.03, 0.02, 0.0], 0, "1"), (5.0, NEUTRAL, 0, "1"), (5.5, NEUTRAL, 0, "1"), (7.0, FORWARD, 0, "1")];
    let (ticks, _) = run(&stack, keys, 8.0);
    let first_q = ticks[0].q_s;
    for t in ticks.iter().filter(|t| t.t < 4.0) {
        assert_eq!(t.eta, [0.0, 0.0], "t = {:.3}", t.t);
        assert_eq!(t.q_s, first_q, "the arm held, t = {:.3}", t.t);
        assert_eq!(t.stylus.engagement, Engagement::AwaitNeutral as u32);
    }
    let v = speeds(&ticks);
    assert!(v.iter().filter(|(t, _)| *t < 4.5).all(|(_, s)| *s < 1e-3), "the base never moved before neutral");
    // through neutral it engages and the stylus drives again
    assert!(ticks.iter().any(|t| t.t > 5.5 && t.stylus.engagement == Engagement::Engaged as u32));
    assert!(v.iter().any(|(t, s)| *t > 7.5 && *s > 0.03), "it drives once engaged");
}

#[test]
fn a_stylus_taken_up_again_away_from_neutral_moves_nothing_until_it_passes_neutral() {
    let stack = StackConfig::default();
    let keys: &[Key] = &[
        (0.0, NEUTRAL, 0, "1"),
        (1.5, FORWARD, 0, "1"),
        (3.0, FORWARD, 0, "1"),
        // let go (the script's joints are not used while the hand is off)
        (3.0005, FORWARD, 0, "0"),
        // taken up 30 mm forward and 10 mm left, held there, then back to neutral, then forward
        (5.0, [0.03, 0.01, 0.0], 0, "1"),
        (8.0, [0.03, 0.01, 0.0], 0, "1"),
        (9.0, NEUTRAL, 0, "1"),
        (9.5, NEUTRAL, 0, "1"),
        (11.0, FORWARD, 0, "1"),
    ];
    let (ticks, counters) = run(&stack, keys, 12.5);
    assert_eq!((counters.presence_lost, counters.regrabs), (1, 1), "{counters:?}");
    let held = ticks.iter().find(|t| t.t >= 3.05).unwrap().q_s;
    for t in ticks.iter().filter(|t| (3.05..8.5).contains(&t.t)) {
        assert_eq!(t.eta, [0.0, 0.0], "t = {:.3}: {:?}", t.t, Engagement::name_of(t.stylus.engagement));
        assert_eq!(t.q_s, held, "the arm held, t = {:.3}", t.t);
    }
    assert!(ticks.iter().filter(|t| (5.5..8.0).contains(&t.t)).all(|t| t.stylus.engagement == Engagement::AwaitNeutral as u32));
    let v = speeds(&ticks);
    assert!(v.iter().filter(|(t, _)| (4.0..8.5).contains(t)).all(|(_, s)| *s < 0.01), "nothing moved before neutral");
    assert!(v.iter().any(|(t, s)| *t > 11.5 && *s > 0.03), "it drives again once through neutral");
    // no step of the arm's reference anywhere
    let jump = ticks.windows(2).map(|w| (0..3).map(|i| (w[1].q_s[i] - w[0].q_s[i]).abs()).fold(0.0, f64::max)).fold(0.0, f64::max);
    assert!(jump < 0.01, "the arm reference stepped by {jump}");
}

#[test]
fn the_clutch_moves_nothing_and_the_arm_takes_up_from_where_it_stopped() {
    let mut stack = StackConfig::default();
    stack.haptic.engage.clutch = ButtonRole::Second;
    // manipulation (manual case, mode button): the stylus moves the arm
    stack.mapping.case = teleop_core::cases::Case::C3.config();
    let up = [0.0, 0.0, 0.02];
    let keys: &[Key] = &[
        (0.0, NEUTRAL, 0, "1"),
        // the first button toggles to manipulation
        (0.5, NEUTRAL, 1, "1"),
        (0.6, NEUTRAL, 0, "1"),
        // raise the arm, then clutch and move the stylus back down and to the side
        (2.0, up, 0, "1"),
        (2.5, up, 2, "1"),
        (4.0, [0.0, 0.02, -0.01], 2, "1"),
        (4.5, NEUTRAL, 2, "1"),
        // let go of the clutch at neutral: the arm takes up from where it stopped
        (5.0, NEUTRAL, 0, "1"),
        (6.5, up, 0, "1"),
    ];
    let (ticks, _) = run(&stack, keys, 7.5);
    let at = |s: f64| ticks.iter().find(|t| t.t >= s).unwrap();
    let raised = at(2.6).q_s;
    assert!(raised[2] > at(0.4).q_s[2] + 0.02, "the arm rose before the clutch: {:?} → {raised:?}", at(0.4).q_s);
    for t in ticks.iter().filter(|t| (2.6..5.0).contains(&t.t)) {
        assert_eq!(t.stylus.engagement, Engagement::Clutched as u32, "t = {:.3}", t.t);
        assert_eq!(t.eta, [0.0, 0.0]);
        assert_eq!(t.q_s, raised, "the clutch moved the arm, t = {:.3}", t.t);
    }
    // after it, the arm continues from the raised pose (no jump back to the stylus's height)
    let jump = ticks.windows(2).filter(|w| w[0].t > 4.9).map(|w| (w[1].q_s[2] - w[0].q_s[2]).abs()).fold(0.0, f64::max);
    assert!(jump < 0.002, "the arm stepped by {jump} m after the clutch");
    assert!(at(7.4).q_s[2] > raised[2] + 0.02, "raising the stylus again raises the arm further: {:?}", at(7.4).q_s);
}

/// The base's collisions so far (the simulator's ground truth) at the end of a run.
fn collisions(ticks: &[Tick]) -> u64 {
    ticks.iter().map(|t| t.truth.collisions).max().unwrap_or(0)
}

/// `keys` on `world` in case S1 (the stylus drives the base one for one: no ξ to slow a reverse
/// near things), with the obstacle memory on or off.
fn blind(world: &str, keys: &[Key], seconds: f64, memory: bool) -> Vec<Tick> {
    let mut stack = StackConfig::default();
    stack.mapping.case = teleop_core::cases::Case::S1.config();
    stack.robot.memory.enabled = memory;
    let mut ticks = Vec::new();
    // a task far off, which nothing here does (a world file needs one)
    let w = World::from_toml_str(&format!("{world}{FAR_TASK}")).unwrap();
    run_script_with(&stack, w, script(&stack, keys), seconds, |t| ticks.push(*t)).unwrap();
    ticks
}

const FAR_TASK: &str = r#"
[[objects]]
name = "cube"
x = -2.5
y = 1.5
size = 0.03
mass = 0.1
[[places]]
name = "spot"
x = -2.5
y = -1.5
radius = 0.06
[[task]]
pick = "cube"
place = "spot"
"#;

const BACK_LEFT: [f64; 3] = [-0.045, 0.03, 0.0];
const BACK_RIGHT: [f64; 3] = [-0.045, -0.03, 0.0];

/// A dead end 0.58 m wide (0.1 m either side of the base): in, then out backwards, turning,
/// without looking.
const DEAD_END: &str = r#"
start = { x = -1.2, y = 0.0, yaw = 0.0 }
[[walls]]
points = [[-3.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-3.0, 2.0], [-3.0, -2.0]]
[[obstacles]]
points = [[-0.8, 0.29], [1.0, 0.29], [1.0, 0.5], [-0.8, 0.5]]
[[obstacles]]
points = [[-0.8, -0.5], [1.0, -0.5], [1.0, -0.29], [-0.8, -0.29]]
[[obstacles]]
points = [[1.0, -0.6], [1.2, -0.6], [1.2, 0.6], [1.0, 0.6]]
"#;

#[test]
fn reversing_out_of_a_dead_end_blindly_never_hits_its_walls() {
    // in at full speed for 22 s (about 1 m), then backwards
    // with the stylus pulled back and to the side, one way then the other
    let keys: &[Key] = &[
        (0.0, NEUTRAL, 0, "1"),
        (1.0, FORWARD, 0, "1"),
        (22.0, FORWARD, 0, "1"),
        (23.0, BACK_LEFT, 0, "1"),
        (38.0, BACK_LEFT, 0, "1"),
        (39.0, BACK_RIGHT, 0, "1"),
        (55.0, BACK_RIGHT, 0, "1"),
    ];
    let without = blind(DEAD_END, keys, 55.0, false);
    assert!(collisions(&without) > 0, "without the memory the blind reverse hits the walls (or the test shows nothing)");
    let with = blind(DEAD_END, keys, 55.0, true);
    assert_eq!(collisions(&with), 0, "with the memory the base stops short of what it saw on the way in");
    // and it did back up (a base that never moves hits nothing either)
    let x_in = with.iter().find(|t| t.t >= 22.0).unwrap().truth.pose[0];
    let x_out = with.last().unwrap().truth.pose[0];
    assert!(x_in > -0.4 && x_out < x_in - 0.1, "in to x = {x_in:.2}, out to {x_out:.2}");
}

/// A table 6 cm to the left of the base's path.
const TABLE_BESIDE: &str = r#"
start = { x = -0.6, y = 0.0, yaw = 0.0 }
[[walls]]
points = [[-3.0, -2.0], [3.0, -2.0], [3.0, 2.0], [-3.0, 2.0], [-3.0, -2.0]]
[[obstacles]]
points = [[-0.3, 0.25], [0.9, 0.25], [0.9, 0.9], [-0.3, 0.9]]
height = 0.7
"#;

#[test]
fn turning_on_the_spot_beside_a_table_never_sweeps_a_corner_into_it() {
    // forward alongside the table, stop beside it, then turn on the spot both ways
    let keys: &[Key] = &[
        (0.0, NEUTRAL, 0, "1"),
        (1.0, FORWARD, 0, "1"),
        (16.0, FORWARD, 0, "1"),
        (17.0, NEUTRAL, 0, "1"),
        (18.0, [0.0, 0.045, 0.0], 0, "1"),
        (28.0, [0.0, 0.045, 0.0], 0, "1"),
        (29.0, [0.0, -0.045, 0.0], 0, "1"),
        (40.0, [0.0, -0.045, 0.0], 0, "1"),
    ];
    let without = blind(TABLE_BESIDE, keys, 40.0, false);
    assert!(collisions(&without) > 0, "without the memory the turn sweeps into the table");
    let with = blind(TABLE_BESIDE, keys, 40.0, true);
    assert_eq!(collisions(&with), 0, "with the memory the turn stops short");
    let beside = with.iter().find(|t| t.t >= 17.5).unwrap().truth.pose;
    assert!(beside[0] > -0.05, "the base drove up beside the table: {beside:?}");
}
