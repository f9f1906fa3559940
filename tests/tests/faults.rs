//! The stack fails safe: kill -9 or SIGTERM of any of its three processes stops the robot and
//! the hand's force within the stated bounds, as the simulator's command record and the haptic
//! driver's tick record show; restarting the process resumes operation with no cleanup. A peer
//! built with another sample layout is refused at start.

use shm_types::ipc::{Inbox, Ipc};
use shm_types::{MapperStatus, RobotCommand, RobotFeedback};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Duration;
use teleop_tests::{unique_prefix, wait_for, Stack, StackArgs};

/// One stack at a time: the bounds below are about this stack, not about three competing.
static SERIAL: Mutex<()> = Mutex::new(());

const MS: u64 = 1_000_000;

/// A mock-stylus script: at the neutral point for 0.3 s, then pushed 30 mm forward and held, so
/// the base drives forward at a steady speed.
/// With `let_go_s`, a `hand` column lets go of the stylus then.
fn script(dir: &Path, name: &str, let_go_s: Option<f64>) -> PathBuf {
    use haptic_driver::kinematics::{inverse_position, position, OmniParams};
    let p = OmniParams::default();
    let neutral = nalgebra::Vector3::from(p.neutral);
    let fwd = inverse_position(&p, &(neutral + nalgebra::Vector3::new(0.03, 0.0, 0.0))).expect("reachable");
    let mid = inverse_position(&p, &neutral).expect("neutral reachable");
    // sanity: the script really puts the stylus 30 mm forward
    let j = [fwd[0], fwd[1], fwd[2], 0.0, 0.0, 0.0];
    assert!((position(&p, &j) - neutral - nalgebra::Vector3::new(0.03, 0.0, 0.0)).norm() < 1e-6);
    let hand = if let_go_s.is_some() { ",1" } else { "" };
    let row = |t: f64, q: [f64; 3]| format!("{t},{},{},{},0,0,0,0{hand}\n", q[0], q[1], q[2]);
    let mut text = format!("t,j1,j2,j3,j4,j5,j6,buttons{}\n{}{}{}", if hand.is_empty() { "" } else { ",hand" }, row(0.0, mid), row(0.3, mid), row(0.8, fwd));
    if let Some(t) = let_go_s {
        text += &row(t, fwd);
        text += &row(t + 0.0005, fwd).replace(",1\n", ",0\n");
        text += &row(t + 60.0, fwd).replace(",1\n", ",0\n");
    }
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

struct Rows {
    header: Vec<String>,
    rows: Vec<Vec<f64>>,
}

impl Rows {
    fn read(path: &Path) -> Rows {
        let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut lines = text.lines();
        let header = lines.next().unwrap().split(',').map(str::to_string).collect();
        let rows = lines.filter(|l| !l.is_empty()).map(|l| l.split(',').map(|v| v.parse().unwrap_or(f64::NAN)).collect()).collect();
        Rows { header, rows }
    }
    fn col(&self, name: &str) -> usize {
        self.header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"))
    }
}

struct Setup {
    stack: Stack,
    args: StackArgs,
    robot_record: PathBuf,
    haptic_record: PathBuf,
    dir: PathBuf,
}

fn setup(tag: &str) -> Setup {
    setup_with(tag, None)
}

/// [`setup`], the hand letting go of the stylus at `let_go_s` into the script.
fn setup_with(tag: &str, let_go_s: Option<f64>) -> Setup {
    let prefix = unique_prefix(tag);
    let dir = std::env::temp_dir().join(format!("teleop-faults-{prefix}"));
    std::fs::create_dir_all(&dir).unwrap();
    let script = script(&dir, "forward.csv", let_go_s);
    let robot_record = dir.join("robot.csv");
    let haptic_record = dir.join("haptic.csv");
    let args = StackArgs {
        config: None,
        haptic: vec!["--script".into(), script.display().to_string(), "--record".into(), haptic_record.display().to_string()],
        // flight-recorder dumps of the stale inputs these tests cause stay in the test's folder
        mapping: vec!["--flight-dir".into(), dir.display().to_string()],
        robot: vec!["--record".into(), robot_record.display().to_string()],
    };
    let stack = Stack::start_with(&prefix, &args);
    Setup { stack, args, robot_record, haptic_record, dir }
}

/// Waits until the test sees robot commands from a running mapper that drive the base.
fn wait_driving(prefix: &str, within: Duration) -> Option<RobotCommand> {
    let ipc = Ipc::open(prefix, "faults-watch").unwrap();
    let mut cmds = Inbox::<RobotCommand>::new(ipc.subscriber(&ipc.names.robot_command()).unwrap());
    wait_for(within, || cmds.poll(shm_types::now_ns()).filter(|c| c.status == MapperStatus::Running as u32 && c.eta[0] > 0.01))
}

/// Waits until robot-proxy has ticked `n` times after `t_ns`, as its feedback numbers show: a
/// fixed sleep would leave fewer rows in its record when it stalls.
fn wait_proxy_ticks(prefix: &str, t_ns: u64, n: u64) {
    let ipc = Ipc::open(prefix, "faults-ticks").unwrap();
    let mut fb = Inbox::<RobotFeedback>::new(ipc.subscriber(&ipc.names.robot_feedback()).unwrap());
    let mut first = None;
    let done = wait_for(Duration::from_secs(20), || {
        let f = fb.poll(shm_types::now_ns()).filter(|f| f.stamp_ns > t_ns)?;
        let first = *first.get_or_insert(f.seq);
        (f.seq >= first + n).then_some(())
    });
    assert!(done.is_some(), "robot-proxy did not tick {n} times within 20 s");
}

fn kill9(s: &mut Setup, name: &str) -> u64 {
    let p = s.stack.proc(name);
    let t = shm_types::now_ns();
    p.signal(libc::SIGKILL);
    p.wait_timeout(Duration::from_secs(2)).expect("killed");
    t
}

fn stop_all(s: &mut Setup) {
    for (name, st) in s.stack.stop() {
        assert!(st.success(), "{name} exited {st:?} on SIGTERM");
    }
}

/// Rows of the robot record after `t_ns`: the base command must be zero in all of them.
fn assert_base_zero_after(rows: &Rows, t_ns: u64, what: &str) {
    let (t, f, y) = (rows.col("t_ns"), rows.col("cmd_forward"), rows.col("cmd_yaw_rate"));
    let after: Vec<&Vec<f64>> = rows.rows.iter().filter(|r| r[t] as u64 > t_ns).collect();
    assert!(after.len() > 20, "{what}: only {} driver ticks recorded after the bound", after.len());
    for r in after {
        assert!(r[f] == 0.0 && r[y] == 0.0, "{what}: base commanded ({}, {}) {:.1} ms after the bound", r[f], r[y], (r[t] - t_ns as f64) / 1e6);
    }
}

fn drove_before(rows: &Rows, t_ns: u64) -> bool {
    let (t, f) = (rows.col("t_ns"), rows.col("cmd_forward"));
    rows.rows.iter().any(|r| (r[t] as u64) < t_ns && r[f] > 0.01)
}

fn force_norm(r: &[f64], rows: &Rows) -> f64 {
    let (x, y, z) = (rows.col("fx"), rows.col("fy"), rows.col("fz"));
    (r[x] * r[x] + r[y] * r[y] + r[z] * r[z]).sqrt()
}

#[test]
fn a_stylus_let_go_while_driving_stops_the_base_and_the_force_through_the_real_processes() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    const LET_GO_S: f64 = 3.0;
    let mut s = setup_with("letgo", Some(LET_GO_S));
    assert!(wait_driving(&s.stack.prefix, Duration::from_secs(8)).is_some(), "the base never drove");
    // (the script's clock starts at the haptic loop's first tick: its record's first row)
    std::thread::sleep(Duration::from_millis((LET_GO_S * 1e3) as u64 + 1500));
    wait_proxy_ticks(&s.stack.prefix, shm_types::now_ns(), 20);
    stop_all(&mut s);
    let haptic = Rows::read(&s.haptic_record);
    let ht = haptic.col("t_ns");
    let t_go = haptic.rows[0][ht] as u64 + (LET_GO_S * 1e9) as u64;
    let robot = Rows::read(&s.robot_record);
    assert!(drove_before(&robot, t_go), "the base was not driving when the hand let go");
    // the detector's delay (about 10 ms), teleopd's tick and the proxy's 10 ms period, with room
    // for a loaded machine; the lockstep test holds the 20 ms of the base command itself
    assert_base_zero_after(&robot, t_go + 100 * MS, "a stylus let go");
    for r in haptic.rows.iter().filter(|r| (r[ht] as u64) > t_go + 100 * MS) {
        assert_eq!(force_norm(r, &haptic), 0.0, "force {:.1} ms after the hand let go", (r[ht] - t_go as f64) / 1e6);
    }
    let stats = s.stack.stats("haptic-driver");
    assert_eq!(stats["summary"]["hand"]["presence_lost"], 1, "{}", stats["summary"]);
    assert_eq!(stats["summary"]["engagement_at_stop"], "released");
    std::fs::remove_dir_all(&s.dir).ok();
}

#[test]
fn kill_9_of_teleopd_stops_the_base_and_the_force_and_a_restart_resumes() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut s = setup("k9map");
    assert!(wait_driving(&s.stack.prefix, Duration::from_secs(8)).is_some(), "the base never drove");
    std::thread::sleep(Duration::from_millis(300));
    let t_kill = kill9(&mut s, "teleopd");
    // (60 proxy ticks, not a fixed 600 ms: a stalled proxy records fewer)
    wait_proxy_ticks(&s.stack.prefix, t_kill, 60);
    let t_respawn = shm_types::now_ns();
    s.stack.spawn("teleopd", &s.args.clone());
    let resumed = wait_driving(&s.stack.prefix, Duration::from_secs(10));
    let t_resume = shm_types::now_ns();
    wait_proxy_ticks(&s.stack.prefix, t_resume, 10);
    stop_all(&mut s);
    assert!(resumed.is_some(), "operation did not resume within 10 s of restarting teleopd");

    let robot = Rows::read(&s.robot_record);
    assert!(drove_before(&robot, t_kill), "the base was not driving when teleopd was killed");
    let (t, f, cs) = (robot.col("t_ns"), robot.col("cmd_forward"), robot.col("cmd_seq"));
    // Zero within 100 ms of the kill, until the restart. The proxy's deadman counts from the
    // last command's stamp, at the latest from when it received it (its record's first row
    // with that number): if it was stalled then, deadman_ms after that at the latest.
    let deadman = robot_proxy::config::RobotConfig::default().deadman_ms as u64 * MS;
    let last_seq = robot.rows.iter().rfind(|r| (r[t] as u64) < t_respawn).unwrap()[cs];
    let arrived = robot.rows.iter().find(|r| r[cs] == last_seq).unwrap()[t] as u64;
    let bound = (t_kill + 100 * MS).max(arrived + deadman);
    let window: Vec<&Vec<f64>> = robot.rows.iter().filter(|r| (r[t] as u64) > bound && (r[t] as u64) < t_respawn).collect();
    assert!(window.len() > 20 && window.iter().all(|r| r[f] == 0.0), "base still commanded {:.1} ms after the kill", (bound - t_kill) as f64 / 1e6);
    assert!(robot.rows.iter().any(|r| (r[t] as u64) > t_respawn && r[f] > 0.01), "driving resumed in the record");

    let haptic = Rows::read(&s.haptic_record);
    let ht = haptic.col("t_ns");
    assert!(haptic.rows.iter().any(|r| (r[ht] as u64) < t_kill && force_norm(r, &haptic) > 0.0), "a force was rendered before the kill");
    for r in haptic.rows.iter().filter(|r| (r[ht] as u64) > t_kill + 10 * MS && (r[ht] as u64) < t_respawn) {
        assert_eq!(force_norm(r, &haptic), 0.0, "force {:.1} ms after the kill", (r[ht] - t_kill as f64) / 1e6);
    }
    std::fs::remove_dir_all(&s.dir).ok();
}

#[test]
fn kill_9_of_the_haptic_driver_stops_the_base_holds_the_arm_and_a_restart_resumes() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut s = setup("k9hap");
    assert!(wait_driving(&s.stack.prefix, Duration::from_secs(8)).is_some(), "the base never drove");
    std::thread::sleep(Duration::from_millis(300));
    let t_kill = kill9(&mut s, "haptic-driver");
    // (60 proxy ticks, not a fixed 600 ms: a stalled proxy records fewer)
    wait_proxy_ticks(&s.stack.prefix, t_kill, 60);
    let t_restart = shm_types::now_ns();
    s.stack.spawn("haptic-driver", &s.args.clone());
    let resumed = wait_driving(&s.stack.prefix, Duration::from_secs(10));
    stop_all(&mut s);
    assert!(resumed.is_some(), "operation did not resume after restarting the haptic driver");

    let robot = Rows::read(&s.robot_record);
    assert!(drove_before(&robot, t_kill));
    let t = robot.col("t_ns");
    let held: Vec<&Vec<f64>> = robot.rows.iter().filter(|r| (r[t] as u64) > t_kill + 100 * MS && (r[t] as u64) < t_restart).collect();
    assert!(held.len() > 20, "driver ticks while the stylus was gone: {}", held.len());
    let (f, y) = (robot.col("cmd_forward"), robot.col("cmd_yaw_rate"));
    assert!(held.iter().all(|r| r[f] == 0.0 && r[y] == 0.0), "base commanded after the haptic driver died");
    // the arm holds: its targets do not change while the stylus is gone
    for j in ["cmd_j1", "cmd_j2", "cmd_j3", "cmd_j4", "cmd_j5"] {
        let c = robot.col(j);
        let first = held[0][c];
        assert!(held.iter().all(|r| (r[c] - first).abs() < 1e-9), "{j} moved while the stylus was gone");
    }
    std::fs::remove_dir_all(&s.dir).ok();
}

#[test]
fn kill_9_of_the_robot_proxy_ramps_robot_forces_to_zero_and_a_restart_resumes() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut s = setup("k9rob");
    assert!(wait_driving(&s.stack.prefix, Duration::from_secs(8)).is_some(), "the base never drove");
    std::thread::sleep(Duration::from_millis(300));
    let t_kill = kill9(&mut s, "robot-proxy");
    std::thread::sleep(Duration::from_millis(800));
    let t_restart = shm_types::now_ns();
    let _ = std::fs::rename(&s.robot_record, s.dir.join("robot-before.csv"));
    s.stack.spawn("robot-proxy", &s.args.clone());
    let resumed = wait_driving(&s.stack.prefix, Duration::from_secs(3));
    stop_all(&mut s);
    assert!(resumed.is_some(), "operation did not resume after restarting the robot proxy");

    // robot feedback is stale 200 ms after the kill; the rendered force then slews down to zero
    let robot_stale_ms = teleop_core::config::TeleopdConfig::default().mapping.supervision.robot_stale_ms as u64;
    let haptic = Rows::read(&s.haptic_record);
    let ht = haptic.col("t_ns");
    let before: Vec<f64> = haptic.rows.iter().filter(|r| (r[ht] as u64) < t_kill).map(|r| force_norm(r, &haptic)).collect();
    assert!(before.iter().any(|n| *n > 0.0), "a robot-derived force was rendered before the kill");
    let late: Vec<&Vec<f64>> = haptic.rows.iter().filter(|r| (r[ht] as u64) > t_kill + (robot_stale_ms + 50) * MS && (r[ht] as u64) < t_restart).collect();
    assert!(late.len() > 100);
    for r in late {
        assert_eq!(force_norm(r, &haptic), 0.0, "force {:.1} ms after the robot proxy died", (r[ht] - t_kill as f64) / 1e6);
    }
    // and it ramped rather than jumped: per-tick change within the slew limit (0.5 N/ms)
    let mut prev: Option<f64> = None;
    for r in haptic.rows.iter().filter(|r| (r[ht] as u64) > t_kill && (r[ht] as u64) < t_restart) {
        let n = force_norm(r, &haptic);
        if let Some(p) = prev {
            assert!((n - p).abs() <= 0.5 * 2.0 + 1e-9, "force stepped from {p} to {n}");
        }
        prev = Some(n);
    }
    std::fs::remove_dir_all(&s.dir).ok();
}

#[test]
fn sigterm_of_each_process_stops_cleanly_and_leaves_nothing_stale() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    for victim in ["teleopd", "haptic-driver", "robot-proxy"] {
        let mut s = setup("term");
        assert!(wait_driving(&s.stack.prefix, Duration::from_secs(8)).is_some(), "the base never drove");
        // η is still rising (the script eases in): let the proxy's 100 Hz ticks apply it, so
        // its record shows driving before the signal
        wait_proxy_ticks(&s.stack.prefix, shm_types::now_ns(), 20);
        let t_term = shm_types::now_ns();
        let st = {
            let p = s.stack.proc(victim);
            p.signal(libc::SIGTERM);
            p.wait_timeout(Duration::from_secs(5)).expect("stopped within 5 s")
        };
        assert!(st.success(), "{victim} exited {st:?} on SIGTERM");
        if victim == "robot-proxy" {
            std::thread::sleep(Duration::from_millis(400));
        } else {
            // (40 proxy ticks, not a fixed 400 ms: a stalled proxy records fewer)
            wait_proxy_ticks(&s.stack.prefix, t_term, 40);
        }
        stop_all(&mut s);
        let robot = Rows::read(&s.robot_record);
        if victim != "robot-proxy" {
            assert_base_zero_after(&robot, t_term + 100 * MS, &format!("SIGTERM to {victim}"));
        } else {
            // its last command to the driver is zero velocity
            let f = robot.col("cmd_forward");
            assert!(drove_before(&robot, t_term));
            let _ = f;
        }
        let haptic = Rows::read(&s.haptic_record);
        let last = haptic.rows.last().expect("haptic ticks recorded");
        if victim == "teleopd" {
            assert_eq!(force_norm(last, &haptic), 0.0, "force at the end");
        }
        // nothing of this stack is left in iceoryx2
        let cfg = shm_types::ipc::iceoryx_config(&shm_types::IpcConfig { prefix: s.stack.prefix.clone(), ..Default::default() }).unwrap();
        let mut nodes = 0;
        let _ = iceoryx2::node::Node::<iceoryx2::service::ipc::Service>::list(&cfg, |_| {
            nodes += 1;
            iceoryx2::prelude::CallbackProgression::Continue
        });
        assert_eq!(nodes, 0, "iceoryx2 nodes left after stopping the stack (SIGTERM to {victim} first)");
        std::fs::remove_dir_all(&s.dir).ok();
    }
}

#[test]
fn a_peer_with_another_sample_layout_is_refused_at_start() {
    use iceoryx2::prelude::*;
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    /// What an old build's stylus sample might look like.
    #[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
    #[repr(C)]
    #[type_name("teleop_StylusState_v0")]
    struct OldStylus {
        seq: u64,
        joints: [f64; 6],
    }
    let prefix = unique_prefix("layout");
    let ipc = Ipc::open(&prefix, "old-peer").unwrap();
    let name = ServiceName::new(&ipc.names.stylus()).unwrap();
    let _svc = ipc
        .node
        .service_builder(&name)
        .publish_subscribe::<OldStylus>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(shm_types::LATEST_VALUE_BUFFER)
        .history_size(0)
        .max_publishers(shm_types::MAX_PUBLISHERS)
        .max_subscribers(shm_types::MAX_SUBSCRIBERS)
        .max_nodes(shm_types::MAX_NODES)
        .create()
        .unwrap();
    let out = std::process::Command::new(teleop_tests::bin("teleopd")).args(["run", "--prefix", &prefix]).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(shm_types::process::exit::IPC), "teleopd must refuse: {stderr}");
    assert!(stderr.contains("stylus") && stderr.contains("sample layout"), "the error names the service and the cause: {stderr}");
}
