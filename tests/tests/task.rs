//! The README's demo is the paper's task: `teleopd demo --case S1|S2` runs the three real
//! processes with the simulated operator on the default world until the object is on its place,
//! and reports the task figures. (Every case on every world in the lockstep loop: daemon/lab/tests/task.rs.)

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
    assert!(t_task > 0.0 && t_task < 600.0, "{case}: complete within the run bound: {t}");
    // it stopped at completion, not at the bound
    assert!(s["seconds"].as_f64().unwrap() < t_task + 5.0, "{case}: {s}");
    assert_eq!(t["collisions"], 0, "{case}: {t}");
    assert!(t["min_obstacle_distance_m"].as_f64().unwrap() > 0.0);
    let op = &s["operator"];
    assert!(op["presses_second"].as_u64().unwrap() >= 2, "{case}: grasp and release: {op}");
    assert!(op["gave_up"].is_null(), "{case}: {op}");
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
    // the feel of its contact, from the haptic driver's own meter and passivity observer
    let f = &s["feel"];
    let n = |k: &str| f[k].as_f64().unwrap_or_else(|| panic!("feel.{k}: {f}"));
    eprintln!("S2, real processes: {f}");
    assert!(n("contact_s") > 5.0, "the grasp and the release are contact time: {f}");
    assert!((0.0..=1.0).contains(&n("ringing_share")) && (0.0..=1.0).contains(&n("strong_share")), "{f}");
    assert_eq!(s["passivity_controller"], "tdpa", "{s}");
    // the port gives back little more than it took (the controller's bound lets a few mJ
    // through on a loaded machine: −0.1 and −7.9 mJ in two quiet runs here, against hundreds of
    // mJ for the measured contact without the controller in the lockstep loop). A run may need
    // nothing taken out at all: with the held load tared out, one of 15 lockstep S2 runs on
    // this world dissipated 0 mJ, and so did a CI run
    assert!(n("worst_energy_mj") > -20.0 && n("dissipated_mj") >= 0.0, "{f}");
    assert!((0.0..=1.0).contains(&n("lowest_contact_gain")), "{f}");
    // the controller cuts the contact force only beyond its damping, within the damping's bound
    let damping = n("peak_damping_n_s_per_m");
    assert!(damping > 0.0 || n("lowest_contact_gain") == 1.0, "a cut without damping: {f}");
    assert!(damping <= 10.0, "beyond the documented bound: {f}");
}

#[test]
fn a_task_that_cannot_be_done_is_refused_with_the_reason() {
    let world = teleop_tests::repo().join("tests/fixtures/deep_table.toml");
    let summary = std::env::temp_dir().join(format!("teleop-deep-table-{}.json", std::process::id()));
    let out = std::process::Command::new(teleop_tests::bin("teleopd"))
        .args(["demo", "--case", "S2", "--seconds", "60", "--no-view", "--prefix", &teleop_tests::unique_prefix("deep")])
        .arg("--world")
        .arg(&world)
        .arg("--summary-json")
        .arg(&summary)
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(78), "refused as a configuration error: {err}");
    assert!(err.contains("cannot be done") && err.contains("out of the arm's reach"), "{err}");
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    assert!(s["infeasible"].as_str().unwrap().contains("(3.80, 0.00)"), "{s}");
    std::fs::remove_file(summary).ok();
}

/// `teleopd task-report` on cells of one run per operator: the within-operator SD does not exist
/// there, and the table says so with "—" rather than printing NaN.
#[test]
fn a_report_of_one_run_per_operator_prints_no_nan() {
    let dir = std::env::temp_dir().join(format!("teleop-task-report-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let md = dir.join("table.md");
    let world = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/worlds/default.toml");
    let out = std::process::Command::new(teleop_tests::bin("teleopd"))
        .args(["task-report", "--cases", "S3", "--operators", "2", "--repeats", "1", "--worlds"])
        .arg(&world)
        .arg("--out")
        .arg(&md)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(&md).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    assert!(!text.to_lowercase().contains("nan"), "{text}");
    let row = text.lines().find(|l| l.starts_with("| default | S3 |")).unwrap_or_else(|| panic!("{text}"));
    let cells: Vec<&str> = row.split('|').map(str::trim).collect();
    assert_eq!(cells[4], "—", "within SD of one run: {row}");
    assert!(cells[3].contains('±'), "T_task over two operators has a CI: {row}");
}
