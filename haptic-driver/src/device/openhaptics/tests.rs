use super::servo::{guard_force, Bounded};
use super::*;
use crate::kinematics::OmniParams;
use std::process::Command;

#[test]
fn error_names_follow_hd_defines() {
    let all = [
        (0x0000, "HD_SUCCESS"),
        (0x0100, "HD_INVALID_ENUM"),
        (0x0101, "HD_INVALID_VALUE"),
        (0x0102, "HD_INVALID_OPERATION"),
        (0x0103, "HD_INVALID_INPUT_TYPE"),
        (0x0104, "HD_BAD_HANDLE"),
        (0x0200, "HD_WARM_MOTORS"),
        (0x0201, "HD_EXCEEDED_MAX_FORCE"),
        (0x0202, "HD_EXCEEDED_MAX_FORCE_IMPULSE"),
        (0x0203, "HD_EXCEEDED_MAX_VELOCITY"),
        (0x0204, "HD_FORCE_ERROR"),
        (0x0300, "HD_DEVICE_FAULT"),
        (0x0301, "HD_DEVICE_ALREADY_INITIATED"),
        (0x0302, "HD_COMM_ERROR"),
        (0x0303, "HD_COMM_CONFIG_ERROR"),
        (0x0304, "HD_TIMER_ERROR"),
        (0x0400, "HD_ILLEGAL_BEGIN"),
        (0x0401, "HD_ILLEGAL_END"),
        (0x0402, "HD_FRAME_ERROR"),
        (0x0500, "HD_INVALID_PRIORITY"),
        (0x0501, "HD_SCHEDULER_FULL"),
        (0x0600, "HD_INVALID_LICENSE"),
    ];
    for (code, name) in all {
        assert_eq!(error_name(code), name, "0x{code:04x}");
    }
    assert_eq!(error_name(0x0305), "HD_UNKNOWN_ERROR");
    assert_eq!(error_name(ERR_LIBRARY), "LIBHD_LOAD_FAILED");
    let own = [ERR_LIBRARY, ERR_SYMBOL, ERR_CLOSED, ERR_STALLED];
    assert!(own.iter().all(|&c| c > 0xFFFF && !error_name(c).contains("UNKNOWN")));
}

#[test]
fn guard_force_scales_to_the_maximum_and_zeroes_non_finite() {
    assert_eq!(guard_force([1.0, -2.0, 0.5], 3.3), [1.0, -2.0, 0.5]);
    // |(3, 4, 0)| = 5 → scaled by 3.3/5 = 0.66
    let g = guard_force([3.0, 4.0, 0.0], 3.3);
    assert!((g[0] - 1.98).abs() < 1e-12 && (g[1] - 2.64).abs() < 1e-12 && g[2] == 0.0, "{g:?}");
    assert_eq!(guard_force([f64::NAN, 0.0, 0.0], 3.3), [0.0; 3]);
    assert_eq!(guard_force([f64::INFINITY, 0.0, 0.0], 3.3), [0.0; 3]);
    assert_eq!(guard_force([30.0, 0.0, 0.0], 0.0), [30.0, 0.0, 0.0], "no nominal maximum: no limit");
}

#[test]
fn bounded_writer_never_grows_the_string() {
    let mut s = String::with_capacity(8);
    let cap = s.capacity();
    // 'ñ' is two bytes: with room for 8 the cut falls inside it, so it is left out whole, and
    // so is all that follows
    let text = "abcdefgñhij";
    let _ = write!(Bounded::new(&mut s), "{text}{}", 42);
    assert_eq!(s.capacity(), cap);
    assert!(s.len() <= cap && text.starts_with(&s), "{s:?}");
    if cap == 8 {
        assert_eq!(s, "abcdefg");
    }
}

#[test]
fn library_search_order() {
    let explicit = Path::new("/x/libHD.so");
    assert_eq!(library_candidates(Some(explicit)), vec![explicit.to_path_buf()]);
    let v = library_candidates(None);
    assert_eq!(v[0], PathBuf::from("libHD.so"), "the loader's search path comes first");
    assert!(v[1..].iter().all(|p| p.is_absolute() && p.exists()), "{v:?}");
}

#[test]
fn missing_library_names_the_path() {
    let e = HdDevice::open(Some(Path::new("/nonexistent/libHD.so")), None).err().expect("must fail");
    assert_eq!((e.code, e.name), (ERR_LIBRARY, "LIBHD_LOAD_FAILED"));
    assert!(e.detail.contains("/nonexistent/libHD.so") && e.detail.contains("--hd-library"), "{e}");
}

#[test]
fn a_library_without_hdapi_is_refused() {
    let e = HdDevice::open(Some(Path::new("libc.so.6")), None).err().expect("must fail");
    assert_eq!((e.code, e.name), (ERR_SYMBOL, "LIBHD_SYMBOL_MISSING"));
    assert!(e.detail.contains("hdInitDevice"), "{e}");
}

// ------------------------------------------------------------ against tests/hd-fake
//
// The fake keeps one device per process and reads its HD_FAKE_* variables at hdInitDevice,
// so each case runs in a child process (this test binary, `child_entry`) with its own env.

fn fake_lib() -> PathBuf {
    // target/<profile>/deps/haptic_driver-<hash> → target/<profile>/libhd_fake.so
    let exe = std::env::current_exe().expect("current exe");
    let p = exe.parent().and_then(Path::parent).expect("target dir").join("libhd_fake.so");
    assert!(p.exists(), "{} missing: build it first (`cargo build -p hd-fake`, or `cargo build --workspace`)", p.display());
    p
}

fn tmp(name: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("ohap-{}-{name}", std::process::id()));
    let _ = std::fs::remove_file(&p);
    p
}

fn child(case: &str, env: &[(&str, &str)]) {
    let out = Command::new(std::env::current_exe().unwrap())
        .args(["device::openhaptics::tests::child_entry", "--exact", "--ignored", "--nocapture", "--test-threads=1"])
        .env("OHAP_TEST_CASE", case)
        .env("OHAP_TEST_LIB", fake_lib())
        .envs(env.iter().copied())
        .output()
        .expect("start child");
    let (so, se) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success() && so.contains("1 passed"), "child case {case} failed:\n{so}\n{se}");
}

fn log_lines(p: &Path) -> Vec<(u64, [f64; 3])> {
    std::fs::read_to_string(p)
        .unwrap_or_else(|e| panic!("force log {}: {e}", p.display()))
        .lines()
        .map(|l| {
            let v: Vec<&str> = l.split_whitespace().collect();
            assert_eq!(v.len(), 4, "{l}");
            (v[0].parse().unwrap(), [v[1].parse().unwrap(), v[2].parse().unwrap(), v[3].parse().unwrap()])
        })
        .collect()
}

#[test]
fn fake_open_reports_the_device() {
    child("open", &[]);
}

#[test]
fn fake_servo_loop_reads_joints_and_renders_forces() {
    let log = tmp("run.log");
    child("run", &[("HD_FAKE_FORCE_LOG", log.to_str().unwrap())]);
    let lines = log_lines(&log);
    // 700 ticks: 699 frames with the force, the stopping one with zero
    assert_eq!(lines.len(), 700);
    // our (1, −0.5, 0.25) N (x away, y left, z up) is HD (−y, z, −x) = (0.5, 0.25, −1)
    assert!(lines[..699].iter().all(|(_, f)| *f == [0.5, 0.25, -1.0]), "{:?}", &lines[..3]);
    assert_eq!(lines[699].1, [0.0; 3]);
    assert!(lines.windows(2).all(|w| w[1].0 > w[0].0));
    let span_s = (lines[699].0 - lines[0].0) as f64 * 1e-9;
    assert!((0.69..5.0).contains(&span_s), "700 frames at 1 kHz took {span_s} s");
    let _ = std::fs::remove_file(&log);
}

#[test]
fn fake_inkwell_switch_reads_docked_then_out() {
    child("inkwell", &[("HD_FAKE_INKWELL_MS", "300")]);
}

#[test]
fn fake_forces_beyond_the_nominal_maximum_are_scaled_not_refused() {
    let log = tmp("clamp.log");
    child("clamp", &[("HD_FAKE_FORCE_LOG", log.to_str().unwrap())]);
    let lines = log_lines(&log);
    assert_eq!(lines.len(), 50);
    // our (10, 0, 0) → HD (0, 0, −10) → scaled to 3.3 N; then NaN → zero
    assert!(lines[..25].iter().all(|(_, f)| (f[2] + 3.3).abs() < 1e-12 && f[0] == 0.0 && f[1] == 0.0), "{:?}", lines[0]);
    assert!(lines[25..].iter().all(|(_, f)| *f == [0.0; 3]));
    let _ = std::fs::remove_file(&log);
}

#[test]
fn fake_comm_error_stops_the_loop_with_one_err_tick() {
    let log = tmp("comm.log");
    child(
        "comm_error",
        &[
            ("HD_FAKE_FORCE_LOG", log.to_str().unwrap()),
            ("HD_FAKE_ERROR_AFTER_FRAMES", "100"),
            ("HD_FAKE_ERROR_CODE", "0x0302"),
            ("HD_FAKE_INTERNAL_ERROR", "-42"),
        ],
    );
    assert_eq!(log_lines(&log).len(), 100, "the 101st frame failed and nothing after it reached the device");
    let _ = std::fs::remove_file(&log);
}

#[test]
fn fake_init_failure_says_what_to_check() {
    child("init_fail", &[("HD_FAKE_INIT_FAIL", "1"), ("HD_FAKE_INTERNAL_ERROR", "-7")]);
}

#[test]
fn fake_unknown_device_name_and_double_open_fail() {
    child("names", &[]);
}

#[test]
fn fake_calibration_is_updated_at_open() {
    child("uncalibrated", &[("HD_FAKE_UNCALIBRATED", "1")]);
}

#[test]
fn fake_calibration_needing_the_inkwell_completes_in_the_loop() {
    child("manual_calibration", &[("HD_FAKE_UNCALIBRATED", "manual")]);
}

#[test]
fn fake_stop_request_ends_with_zero_force() {
    let log = tmp("stop.log");
    child("stop_request", &[("HD_FAKE_FORCE_LOG", log.to_str().unwrap())]);
    let lines = log_lines(&log);
    assert!(lines.len() > 50, "{}", lines.len());
    assert_eq!(lines.last().unwrap().1, [0.0; 3]);
    assert!(lines[..50].iter().all(|(_, f)| *f == [0.0, 0.0, -1.0]));
    let _ = std::fs::remove_file(&log);
}

#[test]
fn fake_panic_in_tick_closes_the_device_then_propagates() {
    let log = tmp("panic.log");
    child("panic", &[("HD_FAKE_FORCE_LOG", log.to_str().unwrap())]);
    let lines = log_lines(&log);
    assert_eq!(lines.len(), 20, "19 frames with force and the panicking one with zero");
    assert_eq!(lines[19].1, [0.0; 3]);
    let _ = std::fs::remove_file(&log);
}

#[test]
fn fake_hung_servo_is_detected() {
    child("hang", &[("HD_FAKE_HANG_AFTER_TICKS", "30")]);
}

fn constant(force: [f64; 3], n: u64) -> impl FnMut(Result<Reading, DeviceError>, u64) -> ServoAction {
    let mut k = 0;
    move |r, _| {
        r.expect("no device error expected");
        k += 1;
        ServoAction { force, stop: k >= n }
    }
}

#[test]
#[ignore = "entry point of the child processes that the fake_* tests start"]
fn child_entry() {
    let (Ok(case), Ok(lib)) = (std::env::var("OHAP_TEST_CASE"), std::env::var("OHAP_TEST_LIB")) else {
        panic!("run by the fake_* tests only");
    };
    let lib = PathBuf::from(lib);
    let lib = Some(lib.as_path());
    match case.as_str() {
        "open" => {
            let info = probe(lib, None).unwrap();
            assert_eq!(info.model, "PHANTOM Omni");
            assert_eq!(info.serial, "HDFAKE-00001");
            assert!(info.driver_version.starts_with("hd-fake"), "{}", info.driver_version);
            assert_eq!((info.nominal_max_force_n, info.nominal_max_continuous_force_n), (3.3, 0.88));
            assert_eq!(info.update_rate_hz, 1000.0);
            assert_eq!(info.workspace_mm, [-80.0, -60.0, -35.0, 80.0, 60.0, 35.0]);
            assert!(info.calibrated);
            // probe closed the device: it opens again, by its configured name too
            let dev = HdDevice::open(lib, Some("Default Device")).unwrap();
            assert_eq!(dev.info(), info);
        }
        "run" => {
            let mut dev = HdDevice::open(lib, None).unwrap();
            let (mut readings, mut stamps) = (Vec::with_capacity(700), Vec::with_capacity(700));
            let r = dev.run(|r, now| {
                readings.push(r.expect("no error expected"));
                stamps.push(now);
                ServoAction { force: [1.0, -0.5, 0.25], stop: readings.len() == 700 }
            });
            assert_eq!(r, Ok(()));
            assert_eq!(readings.len(), 700);
            assert!(stamps.windows(2).all(|w| w[1] > w[0]));
            let p = OmniParams::default();
            assert!(readings.iter().all(|r| p.within_limits(&r.joints)), "paper-convention joints inside the Omni limits");
            // the joints move, smoothly: between two readings by no more than the fake's fastest
            // joint (0.94 rad/s) covers in the time between them, plus 0.05 rad for a reading
            // stamped late (a loaded machine may put any gap between two servo ticks)
            let moved = (readings[699].joints[0] - readings[0].joints[0]).abs();
            assert!(moved > 0.1, "waist moved {moved} rad in 0.7 s");
            for (w, t) in readings.windows(2).zip(stamps.windows(2)) {
                let bound = 0.05 + 1.0 * (t[1] - t[0]) as f64 * 1e-9;
                assert!((0..6).all(|i| (w[1].joints[i] - w[0].joints[i]).abs() < bound), "{:?} → {:?} in {} ns", w[0].joints, w[1].joints, t[1] - t[0]);
            }
            // θ3 relative = J3 − J2: the fake's relative elbow stays in 0.04..0.64
            assert!(readings.iter().all(|r| (0.03..0.65).contains(&r.joints[2])), "{:?}", readings[0].joints);
            // button 1 goes down 0.5 s after hdInitDevice (700 ticks take at least 0.7 s)
            assert_eq!(readings[0].buttons & 1, 0);
            assert!(readings.iter().any(|r| r.buttons & 1 == 1));
            let again = dev.run(constant([0.0; 3], 1)).unwrap_err();
            assert_eq!(again.name, "HD_DEVICE_CLOSED");
        }
        "inkwell" => {
            // the Omni calibrates in its inkwell, so it has the switch: in it for the first
            // 300 ms after hdInitDevice, out of it after
            let mut dev = HdDevice::open(lib, None).unwrap();
            let mut docked = Vec::with_capacity(600);
            let r = dev.run(|r, _| {
                docked.push(r.expect("no error expected").docked);
                ServoAction { force: [0.0; 3], stop: docked.len() == 600 }
            });
            assert_eq!(r, Ok(()));
            assert_eq!(docked[0], Some(true), "in the inkwell at the start");
            assert_eq!(docked[599], Some(false), "out of it after 300 ms");
            let flips = docked.windows(2).filter(|w| w[0] != w[1]).count();
            assert_eq!(flips, 1, "one change: {docked:?}");
        }
        "clamp" => {
            let mut dev = HdDevice::open(lib, None).unwrap();
            let mut k = 0;
            let r = dev.run(|r, _| {
                r.unwrap();
                k += 1;
                let force = if k <= 25 { [10.0, 0.0, 0.0] } else { [f64::NAN, 0.0, 0.0] };
                ServoAction { force, stop: k == 50 }
            });
            assert_eq!(r, Ok(()));
        }
        "comm_error" => {
            let mut dev = HdDevice::open(lib, None).unwrap();
            let (mut oks, mut errs) = (0, Vec::new());
            let r = dev.run(|r, _| {
                match r {
                    Ok(_) => oks += 1,
                    Err(e) => errs.push(e),
                }
                ServoAction { force: [0.0, 0.0, 1.0], stop: false }
            });
            let e = r.unwrap_err();
            assert_eq!((e.code, e.name), (0x0302, "HD_COMM_ERROR"));
            assert!(e.detail.contains("internal error code -42") && e.detail.contains("Communication error"), "{e}");
            assert_eq!(oks, 101, "100 good frames, the 101st failed at hdEndFrame");
            assert_eq!(errs.len(), 1);
            assert_eq!((errs[0].code, errs[0].name), (0x0302, "HD_COMM_ERROR"));
            assert!(errs[0].detail.contains("hdEndFrame") && errs[0].detail.contains("-42"), "{}", errs[0]);
        }
        "init_fail" => {
            let e = HdDevice::open(lib, None).err().expect("must fail");
            assert_eq!((e.code, e.name), (0x0300, "HD_DEVICE_FAULT"));
            for needle in ["HD_DEFAULT_DEVICE", "internal error code -7", "/dev/ttyACM", "permissions", "haptic.device_name", "licence"] {
                assert!(e.detail.contains(needle), "`{needle}` missing from: {e}");
            }
        }
        "names" => {
            let e = HdDevice::open(lib, Some("No Such Omni")).err().expect("must fail");
            assert_eq!(e.name, "HD_DEVICE_FAULT");
            assert!(e.detail.contains("hdInitDevice(\"No Such Omni\")"), "{e}");
            let _dev = HdDevice::open(lib, None).unwrap();
            let e = HdDevice::open(lib, None).err().expect("second open must fail");
            assert_eq!(e.name, "HD_DEVICE_ALREADY_INITIATED");
            assert!(e.detail.contains("already in use"), "{e}");
        }
        "uncalibrated" => {
            assert!(HdDevice::open(lib, None).unwrap().info().calibrated, "updated with the inkwell style");
        }
        "manual_calibration" => {
            let mut dev = HdDevice::open(lib, None).unwrap();
            assert!(!dev.info().calibrated);
            // the fake wants the inkwell for 1 s, then accepts the update
            assert_eq!(dev.run(constant([0.0; 3], 1500)), Ok(()));
            assert!(dev.info().calibrated);
        }
        "stop_request" => {
            let mut dev = HdDevice::open(lib, None).unwrap();
            let mut k = 0;
            let r = dev.run(|r, _| {
                r.unwrap();
                k += 1;
                if k == 50 {
                    shm_types::process::request_stop();
                }
                ServoAction { force: [1.0, 0.0, 0.0], stop: false }
            });
            assert_eq!(r, Ok(()));
            assert!((50..2000).contains(&k), "{k} ticks");
        }
        "panic" => {
            let mut dev = HdDevice::open(lib, None).unwrap();
            let mut k = 0;
            let r = catch_unwind(AssertUnwindSafe(|| {
                dev.run(|_, _| {
                    k += 1;
                    if k == 20 {
                        panic!("tick exploded");
                    }
                    ServoAction { force: [0.0, 0.0, 1.0], stop: false }
                })
            }));
            let p = r.expect_err("the panic must come through");
            assert_eq!(p.downcast_ref::<&str>(), Some(&"tick exploded"));
            drop(dev);
            // the device was disabled: it opens again
            HdDevice::open(lib, None).unwrap();
        }
        "hang" => {
            let mut dev = HdDevice::open(lib, None).unwrap();
            let (mut oks, mut errs) = (0, Vec::new());
            let t = Instant::now();
            let r = dev.run(|r, _| {
                match r {
                    Ok(_) => oks += 1,
                    Err(e) => errs.push(e),
                }
                ServoAction { force: [0.0; 3], stop: false }
            });
            let e = r.unwrap_err();
            assert_eq!((e.code, e.name), (ERR_STALLED, "HD_SERVO_STALLED"));
            assert!(e.detail.contains("after 30 ticks"), "{e}");
            assert!(t.elapsed() >= STALL_TIMEOUT, "{:?}", t.elapsed());
            assert_eq!(oks, 30);
            assert_eq!(errs, vec![e], "tick saw the stall once, on the calling thread");
        }
        other => panic!("unknown case {other}"),
    }
}
