//! A signal that does not stop the haptic driver (SIGUSR1 asks for a flight-recorder dump) wakes
//! its clock_nanosleep early. The loop must sleep the rest of that period, not skip it: skipping
//! lost a tick per signal (199 of 1500 ticks with ~1300 signals in 1.5 s).

use shm_types::ipc::{Inbox, Ipc};
use shm_types::StylusState;
use std::time::{Duration, Instant};
use teleop_tests::{unique_prefix, wait_for, Proc};

#[test]
fn signals_cost_the_haptic_loop_no_ticks() {
    const SECONDS: f64 = 1.5;
    let prefix = unique_prefix("hsig");
    let dir = teleop_tests::scratch_dir(&prefix);
    let stats = dir.join("haptic.json");
    let ipc = Ipc::open(&prefix, "haptic-signals-test").unwrap();
    let mut stylus = Inbox::<StylusState>::new(ipc.subscriber(&ipc.names.stylus()).unwrap());
    let secs = SECONDS.to_string();
    let mut hd = Proc::start("haptic-driver", &["run", "--prefix", &prefix, "--seconds", &secs, "--stats-json", stats.to_str().unwrap()]);
    // its first sample: the handlers are installed, the loop runs (from about its stamp)
    let first = wait_for(Duration::from_secs(10), || stylus.poll(shm_types::now_ns())).expect("no stylus sample");
    let t_loop = Instant::now();
    let mut sent = 0;
    while t_loop.elapsed() < Duration::from_secs_f64(SECONDS * 0.7) && hd.is_running() {
        hd.signal(libc::SIGUSR1);
        sent += 1;
        std::thread::sleep(Duration::from_micros(700));
    }
    let st = hd.wait_timeout(Duration::from_secs(30)).expect("haptic-driver did not stop");
    // from its first tick to its exit as seen here (later than the real exit, never earlier)
    let ran = Duration::from_nanos(shm_types::now_ns() - first.stamp_ns);
    assert!(st.success(), "haptic-driver exited {st:?}");
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    let l = &s["haptic_loop"];
    let ticks = l["ticks"].as_u64().unwrap() + l["telemetry_dropped"].as_u64().unwrap();
    let skipped = s["skipped_periods"].as_u64().unwrap();
    assert!(sent >= 100, "only {sent} signals sent while it ran ({ticks} ticks)");
    // Every period either ticked or was given up because a tick ran late (a loaded machine
    // moves periods from the first kind to the second); none may vanish to a signal.
    let periods = (SECONDS * 1000.0) as u64;
    assert!(ticks + skipped >= periods - 1, "{ticks} ticks + {skipped} skipped of {periods} periods, {sent} signals");
    assert!(ran >= Duration::from_secs_f64(SECONDS - 0.01), "a {SECONDS} s loop ended after {ran:?}");
    eprintln!("{sent} signals: {ticks} ticks + {skipped} skipped of {periods} periods in {ran:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
