//! The paper's task with the simulated operator, every case (C1 is S1 and C5 is S2), on every shipped world and on
//! random rooms nobody tuned it on — in the lockstep loop (the three processes' libraries on
//! simulated time). `tests/tests/task.rs` runs S1 and S2 through the real processes.

use robot_proxy::sim::world::World;
use teleop_core::cases::{Case, Switching};
use teleop_lab::lockstep::{run_task, LockstepRun};
use teleop_lab::stack::StackConfig;

/// The run bound, simulated s.
const BOUND_S: f64 = 600.0;
const CASES: [Case; 6] = [Case::S1, Case::C2, Case::C3, Case::C4, Case::S2, Case::S3];

fn world_file(name: &str) -> String {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/worlds").join(format!("{name}.toml"));
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn run(case: Case, world: &str) -> LockstepRun {
    let mut s = StackConfig::default();
    s.mapping.case = case.config();
    run_task(&s, World::from_toml_str(world).unwrap(), BOUND_S).unwrap()
}

fn check(case: Case, world_name: &str, r: &LockstepRun) {
    let t = &r.summary;
    let what = format!("{} on {world_name}: {t:?}, presses {:?}, slips {:?}, gave up {:?}", case.name(), r.presses, r.slips, r.gave_up);
    assert!(t.completed, "{what}");
    assert!(t.t_task_s > 0.0 && t.t_task_s < BOUND_S, "{what}");
    assert_eq!(t.collisions, 0, "{what}");
    assert!(t.min_obstacle_distance_m > 0.0, "{what}");
    assert!(r.presses[1] >= 2, "one gripper press to grasp, one to release at least: {what}");
    match case.config().switching {
        // nav → manip, manip → nav, nav → manip at least, each one the robot obeyed
        Switching::Manual => assert!(r.presses[0] >= 3 && t.mode_switches == r.presses[0], "{what}"),
        _ => assert_eq!(r.presses[0], 0, "no mode button without manual switching: {what}"),
    }
    if case.config().force_feedback {
        assert!(t.peak_force_n > 0.5, "{what}");
    } else {
        assert_eq!(t.peak_force_n, 0.0, "{what}");
    }
}

/// Every case on `text`, two at a time (this machine has two cores).
fn every_run(text: &str) -> Vec<(Case, LockstepRun)> {
    let mut out = Vec::new();
    for pair in CASES.chunks(2) {
        std::thread::scope(|sc| {
            let hs: Vec<_> = pair.iter().map(|&c| (c, sc.spawn(move || run(c, text)))).collect();
            out.extend(hs.into_iter().map(|(c, h)| (c, h.join().unwrap())));
        });
    }
    out
}

fn every_case(world_name: &str, text: &str) {
    for (c, r) in &every_run(text) {
        check(*c, world_name, r);
    }
}

#[test]
fn every_case_completes_the_default_world() {
    assert_eq!(Case::S1.config(), Case::C1.config());
    assert_eq!(Case::S2.config(), Case::C5.config());
    every_case("default", &world_file("default"));
}

#[test]
fn every_case_completes_the_narrow_world() {
    every_case("narrow", &world_file("narrow"));
}

#[test]
fn every_case_completes_the_far_world() {
    every_case("far", &world_file("far"));
}

#[test]
fn every_case_completes_a_table_behind_a_tall_cabinet() {
    every_case("cabinet", &world_file("cabinet"));
}

#[test]
fn every_case_completes_a_hall_with_a_column_and_no_via_points() {
    every_case("hall", &world_file("hall"));
}

/// Random rooms nobody tuned the operator on: no case collides, and a run the operator gave up
/// ends there with its reason (the robot is not left to drift to the bound). (Completion there
/// is measured, not asserted: `teleopd task-report --worlds` on generated rooms, docs/TASK.md.)
#[test]
fn no_case_collides_in_random_rooms() {
    for seed in [1, 2, 3, 4] {
        let text = teleop_lab::random_world::world_toml(seed);
        for (c, r) in &every_run(&text) {
            let what = format!("{} in random room {seed}: {:?}, gave up {:?}", c.name(), r.summary, r.gave_up);
            assert_eq!(r.summary.collisions, 0, "{what}");
            assert!(r.summary.min_obstacle_distance_m > 0.0, "{what}");
            if r.gave_up.is_some() {
                assert!(!r.summary.completed && r.seconds < BOUND_S - 1.0, "{what}, ran {} s", r.seconds);
            }
        }
    }
}

#[test]
fn a_task_that_cannot_be_done_ends_at_once_with_the_reason() {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/deep_table.toml");
    let w = World::from_toml_str(&std::fs::read_to_string(p).unwrap()).unwrap();
    let mut s = StackConfig::default();
    s.mapping.case = Case::S2.config();
    let r = run_task(&s, w, BOUND_S).unwrap();
    assert!(!r.summary.completed);
    assert_eq!(r.seconds, 0.0, "ended before driving");
    let why = r.gave_up.expect("a reason");
    assert!(why.contains("out of the arm's reach") && why.contains("(3.80, 0.00)"), "{why}");
}

#[test]
fn the_lockstep_run_is_deterministic() {
    let text = world_file("default");
    let (a, b) = (run(Case::S2, &text), run(Case::S2, &text));
    assert_eq!(a.summary.t_task_s, b.summary.t_task_s);
    assert_eq!(a.summary.mode_switches, b.summary.mode_switches);
}

/// The stations apart (the lockstep link model, 100 ms round trip, ±5 ms, 1 % lost each way):
/// S2 on the default world is still done, without a collision, and takes longer than on one host
/// for the same operator; the contact stays passive.
#[test]
fn s2_is_done_over_a_100_ms_link_and_takes_longer_than_on_one_host() {
    let mut s = StackConfig::default();
    s.mapping.case = Case::S2.config();
    let world = || World::from_toml_str(&world_file("default")).unwrap();
    let link = teleop_lab::lockstep::Link::new(teleop_link::model::LinkParams::from_rtt_ms(100.0, 5.0, 0.01).unwrap(), 3);
    let mut late = 0u64;
    let apart =
        teleop_lab::lockstep::run_task_over(&s, world(), BOUND_S, link, |t| late += (t.status == shm_types::MapperStatus::RobotStale as u32) as u64).unwrap();
    let here = run_task(&s, world(), BOUND_S).unwrap();
    check(Case::S2, "default over 100 ms", &apart);
    assert!(apart.summary.t_task_s > here.summary.t_task_s, "apart {} s, one host {} s", apart.summary.t_task_s, here.summary.t_task_s);
    assert!(late < 1000, "1 % loss does not make the feedback stale for long ({late} ticks)");
    assert!(apart.summary.feel.worst_energy_mj > -20.0, "the port stays passive: {:?}", apart.summary.feel);
}

/// Over a 300 ms link (±15 ms, 1 % lost each way) the simulated operator moves and waits (it
/// aims each correction from a picture a round trip after its stroke, as the view shows the
/// round trip): S2 and C3 on the default world are done, without a collision, and the contact
/// rings for under 1 % of its time. A closed loop that corrects from the picture of an arm still
/// on its way (the operator before it) overshot, re-planned and gave up here.
#[test]
fn over_a_300_ms_link_the_operator_moves_and_waits_and_the_task_is_done() {
    let link = teleop_lab::lockstep::Link::new(teleop_link::model::LinkParams::from_rtt_ms(300.0, 15.0, 0.01).unwrap(), 3);
    for case in [Case::S2, Case::C3] {
        let mut s = StackConfig::default();
        s.mapping.case = case.config();
        let r = teleop_lab::lockstep::run_task_over(&s, World::from_toml_str(&world_file("default")).unwrap(), BOUND_S, link, |_| {}).unwrap();
        check(case, "default over 300 ms", &r);
        assert!(r.summary.feel.ringing_share < 0.01, "{}: rings {:?}", case.name(), r.summary.feel);
    }
}
