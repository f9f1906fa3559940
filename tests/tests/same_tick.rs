//! Same-tick closure (`haptic.answer_wait_us`): the haptic tick waits for the force answering its
//! own stylus sample. What is checked here is the logic through the real processes: an answer
//! that comes late is a miss and the tick still renders the newest force; a teleopd that dies
//! costs the wait only until its force is stale, then nothing; a live teleopd's answers are
//! rendered in their own tick. How often, and how long the wait takes, is the benchmark's
//! (`teleop-latency --phases same-tick`), not a test's.

use shm_types::ipc::{send, Inbox, Ipc};
use shm_types::{ForceCommand, HapticStats, StylusState};
use std::collections::VecDeque;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;
use teleop_tests::{scratch_dir, unique_prefix, wait_for, Proc};

fn stats(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn n(v: &serde_json::Value) -> u64 {
    v.as_u64().unwrap_or_else(|| panic!("not a count: {v}"))
}

/// A stand-in teleopd that answers every stylus sample `delay` after it was sent, well past the
/// haptic tick's budget; it stops when `stop` is set.
fn late_peer(prefix: &str, delay: Duration, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<u64> {
    let prefix = prefix.to_owned();
    std::thread::spawn(move || {
        let ipc = Ipc::open(&prefix, "late-teleopd").unwrap();
        let mut stylus = Inbox::<StylusState>::new(ipc.subscriber(&ipc.names.stylus()).unwrap());
        let force = ipc.publisher::<ForceCommand>(&ipc.names.force()).unwrap();
        let answered = ipc.notifier(&ipc.names.force_event()).unwrap();
        let mut due: VecDeque<(u64, u64)> = VecDeque::new();
        let (mut seq, d) = (0u64, delay.as_nanos() as u64);
        while !stop.load(Ordering::Relaxed) {
            let now = shm_types::now_ns();
            if let Some(s) = stylus.poll(now) {
                due.push_back((s.stamp_ns + d, s.seq));
            }
            while due.front().is_some_and(|(t, _)| *t <= now) {
                let (_, stylus_seq) = due.pop_front().unwrap();
                seq += 1;
                let c = ForceCommand { seq, stamp_ns: now, stylus_seq, f_e: [0.2, 0.0, 0.0], ..Default::default() };
                send(&force, c).unwrap();
                let _ = answered.notify();
            }
            std::thread::sleep(Duration::from_micros(100));
        }
        seq
    })
}

#[test]
fn an_answer_after_the_budget_is_a_miss_and_the_tick_renders_the_newest_force() {
    let prefix = unique_prefix("stlate");
    let dir = scratch_dir(&prefix);
    let path = dir.join("haptic.json");
    let stop = Arc::new(AtomicBool::new(false));
    let peer = late_peer(&prefix, Duration::from_millis(2), stop.clone());
    let mut hd =
        Proc::start("haptic-driver", &["run", "--prefix", &prefix, "--seconds", "1.5", "--answer-wait-us", "300", "--stats-json", path.to_str().unwrap()]);
    let st = hd.wait_timeout(Duration::from_secs(30)).expect("haptic-driver did not stop");
    stop.store(true, Ordering::Relaxed);
    let answers = peer.join().unwrap();
    assert!(st.success(), "haptic-driver exited {st:?}");
    let s = stats(&path);
    let t = &s["haptic_loop"]["same_tick"];
    let (live, same, waits, misses) = (n(&t["live_ticks"]), n(&t["same_tick_ticks"]), n(&t["waits"]), n(&t["misses"]));
    eprintln!("{answers} late answers; same tick: {t}");
    // the late answers keep the force live (they are fresh when they come), but never in time
    assert!(live > 500, "only {live} live ticks from {answers} answers: {t}");
    assert_eq!(same, 0, "{t}");
    assert_eq!(waits, misses, "every wait was a miss: {t}");
    // a tick waits unless its force was stale when it started (the first live tick after one);
    // a loaded machine makes a stale spell now and then (6 of 1339 live ticks in one CI run)
    assert!(waits as f64 >= 0.98 * live as f64, "{waits} waits of {live} live ticks: {t}");
    // a miss ends only when the budget is spent
    assert!(t["wait_us"]["p50"].as_f64().unwrap() >= 299.0, "{t}");
    // what is rendered is the newest force: the answer to a sample about two ticks back
    assert!(t["lag_ticks"]["p50"].as_f64().unwrap() >= 2.0, "{t}");
    assert_eq!(t["budget_us"].as_f64(), Some(300.0));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_live_teleopd_is_answered_in_its_own_tick_and_a_dead_one_costs_nothing_once_stale() {
    let prefix = unique_prefix("stlive");
    let dir = scratch_dir(&prefix);
    let (path, record) = (dir.join("haptic.json"), dir.join("ticks.csv"));
    let ipc = Ipc::open(&prefix, "same-tick-test").unwrap();
    let mut hstats = Inbox::<HapticStats>::new(ipc.subscriber(&ipc.names.haptic_stats()).unwrap());
    let mut forces = Inbox::<ForceCommand>::new(ipc.subscriber(&ipc.names.force()).unwrap());
    let mut teleopd = Proc::start("teleopd", &["run", "--prefix", &prefix]);
    let mut hd = Proc::start(
        "haptic-driver",
        &["run", "--prefix", &prefix, "--seconds", "3", "--record", record.to_str().unwrap(), "--stats-json", path.to_str().unwrap()],
    );
    // teleopd answers; a stats sample a second later carries the fraction
    wait_for(Duration::from_secs(10), || forces.poll(shm_types::now_ns())).expect("teleopd never answered");
    let published = wait_for(Duration::from_secs(5), || hstats.poll(shm_types::now_ns()).filter(|h| h.same_tick_fraction > 0.0))
        .expect("no haptic_stats sample with a same-tick fraction");
    assert!(published.answer_wait_p50_us > 0.0 && published.answer_wait_p99_us >= published.answer_wait_p50_us, "{published:?}");
    teleopd.signal(libc::SIGKILL);
    let t_kill = shm_types::now_ns();
    let _ = teleopd.wait_timeout(Duration::from_secs(5));
    let st = hd.wait_timeout(Duration::from_secs(30)).expect("haptic-driver did not stop");
    assert!(st.success(), "haptic-driver exited {st:?}");
    let s = stats(&path);
    let t = &s["haptic_loop"]["same_tick"];
    eprintln!("same tick: {t}");
    assert!(n(&t["same_tick_ticks"]) > 0, "{t}");
    let f = t["fraction"].as_f64().unwrap();
    assert!((f - n(&t["same_tick_ticks"]) as f64 / n(&t["live_ticks"]) as f64).abs() < 1e-9, "{t}");
    assert!(n(&t["misses"]) <= n(&t["waits"]));

    // From the CSV: after the kill the force turns stale within haptic.render.stale_after_ms
    // (5 ms); from then on no tick waits.
    let text = std::fs::read_to_string(&record).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |k: &str| head.iter().position(|h| *h == k).unwrap_or_else(|| panic!("no column {k} in {head:?}"));
    let (ct, cs, cw) = (col("t_ns"), col("same_tick"), col("wait_ns"));
    let rows: Vec<(u64, bool, u64)> = lines
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            (v[ct].parse().unwrap(), v[cs] == "1", v[cw].parse().unwrap())
        })
        .collect();
    let quiet_from = t_kill + 25_000_000;
    let after: Vec<_> = rows.iter().filter(|r| r.0 > quiet_from).collect();
    assert!(after.len() > 1000, "only {} ticks after the kill", after.len());
    let waited_after = after.iter().filter(|r| r.2 > 0).count();
    assert_eq!(waited_after, 0, "{waited_after} of {} ticks waited for a dead teleopd", after.len());
    assert!(rows.iter().any(|r| r.1 && r.0 < t_kill), "no same-tick row before the kill");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_zero_budget_never_waits() {
    let prefix = unique_prefix("stoff");
    let dir = scratch_dir(&prefix);
    let path = dir.join("haptic.json");
    let mut teleopd = Proc::start("teleopd", &["run", "--prefix", &prefix]);
    let mut hd = Proc::start("haptic-driver", &["run", "--prefix", &prefix, "--seconds", "1", "--answer-wait-us", "0", "--stats-json", path.to_str().unwrap()]);
    let st = hd.wait_timeout(Duration::from_secs(30)).expect("haptic-driver did not stop");
    teleopd.stop();
    assert!(st.success());
    let t = &stats(&path)["haptic_loop"]["same_tick"];
    assert!(n(&t["live_ticks"]) > 500, "{t}");
    assert_eq!(n(&t["waits"]), 0, "{t}");
    assert_eq!(t["wait_us"]["max"].as_f64(), Some(0.001), "a zero wait records as the 1 ns bucket: {t}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_budget_is_checked_against_the_period() {
    let out = std::process::Command::new(teleop_tests::bin("haptic-driver"))
        .args(["run", "--prefix", &unique_prefix("stbad"), "--answer-wait-us", "900", "--seconds", "0.1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(78), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("haptic.answer_wait_us"), "{err}");
}
