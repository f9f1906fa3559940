//! The README's demo is the paper's task: `teleopd demo --case S1|S2` runs the three real
//! processes with the simulated operator on the default world until the object is on its place,
//! and reports the task figures. (Every case in the lockstep loop: daemon/tests/task.rs.)

use teleop_tests::run_demo;

fn demo(case: &str) -> serde_json::Value {
    let summary = std::env::temp_dir().join(format!("teleop-task-{case}-{}.json", std::process::id()));
    let s = run_demo(case, 600, &summary, &[]);
    std::fs::remove_file(&summary).ok();
    s
}

fn check(case: &str, s: &serde_json::Value) {
    let t = &s["task"];
    assert_eq!(t["completed"], true, "{case}: {t}");
    let t_task = t["t_task_s"].as_f64().unwrap();
    assert!(t_task > 90.0 && t_task < 600.0, "{case}: {t}");
    // it stopped at completion, not at the bound
    assert!(s["seconds"].as_f64().unwrap() < t_task + 5.0, "{case}: {s}");
    assert_eq!(t["collisions"], 0, "{case}: {t}");
    assert!(t["min_obstacle_distance_m"].as_f64().unwrap() > 0.0);
    let op = &s["operator"];
    assert_eq!(op["presses_second"], 2, "{case}: grasp and release: {op}");
    assert_eq!(op["truth_rejected"], 0, "{case}: {op}");
}

#[test]
fn s1_completes_the_default_world_with_the_real_processes() {
    let s = demo("S1");
    check("S1", &s);
    let t = &s["task"];
    assert!(t["mode_switches"].as_u64().unwrap() >= 3, "manual switching: {t}");
    assert_eq!(t["peak_force_n"], 0.0, "S1 has no force feedback: {t}");
}

#[test]
fn s2_completes_the_default_world_with_the_real_processes() {
    let s = demo("S2");
    check("S2", &s);
    assert_eq!(s["operator"]["presses_first"], 0, "automatic switching: no mode button");
    assert!(s["task"]["peak_force_n"].as_f64().unwrap() > 0.5, "{}", s["task"]);
}
