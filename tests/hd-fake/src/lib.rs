//! hd-fake: `libhd_fake.so`, a stand-in for OpenHaptics' proprietary `libHD.so` with the same
//! C ABI (`hdDefines.h`, `hdDevice.h`, `hdScheduler.h`), simulating one Phantom Omni. The
//! haptic-driver's OpenHaptics backend loads it with `--hd-library target/<profile>/libhd_fake.so`.
//!
//! What it simulates:
//! - a scripted smooth stylus motion inside the Omni's joint limits ([`motion::pose`]), the
//!   third joint angle ground-referenced as OpenHaptics reports it, `HD_CURRENT_POSITION`
//!   consistent with it (HD frame: x right, y up, z toward the operator, mm, origin at the
//!   centre of the usable workspace), buttons pressed on a fixed schedule;
//! - a real servo thread at 1 kHz (`hdSetSchedulerRate` changes it) on absolute
//!   `clock_nanosleep(CLOCK_MONOTONIC)` deadlines, calling the scheduled callbacks highest
//!   priority first and dropping a callback when it returns `HD_CALLBACK_DONE`;
//! - frames: `hdBeginFrame` samples the device (frames nest; only the outermost counts), the
//!   force set with `hdSetDoublev(HD_CURRENT_FORCE)` is zeroed at each frame start and sent at
//!   the outermost `hdEndFrame` (zero unless `HD_FORCE_OUTPUT` is enabled; it starts disabled);
//! - the OpenHaptics error stack: every failing call pushes an `HDErrorInfo`, `hdGetError`
//!   pops the most recent one and returns `HD_SUCCESS` when the stack is empty;
//! - `HD_NOMINAL_MAX_FORCE` 3.3 N, `HD_NOMINAL_MAX_CONTINUOUS_FORCE` 0.88 N, `HD_UPDATE_RATE`
//!   1000; a force above 3.3 N pushes `HD_EXCEEDED_MAX_FORCE` and is replaced by zero (with
//!   `HD_MAX_FORCE_CLAMPING` enabled it is clamped instead, without an error).
//!
//! Choices where the real library's behaviour is not public: device handle 1; accepted device
//! names NULL, "", "Default Device", "Default PHANToM" and `$HD_FAKE_DEVICE_NAME` (others fail
//! like a missing device, `HD_DEVICE_FAULT`); `hdSetDoublev` outside a frame pushes
//! `HD_INVALID_OPERATION`; reading device state outside a frame samples the device afresh;
//! `hdScheduleSynchronous` without a running scheduler pushes `HD_INVALID_OPERATION`;
//! `hdStartScheduler` without an initialized device pushes `HD_INVALID_OPERATION`.
//!
//! Environment, read at `hdInitDevice`:
//!
//! | variable | effect |
//! |---|---|
//! | `HD_FAKE_FORCE_LOG=path` | append one line per completed frame, `t_ns fx fy fz` (CLOCK_MONOTONIC ns at `hdBeginFrame`, the force sent in N, HD frame); buffered, written at `hdStopScheduler`, `hdDisableDevice` and every 4 MB |
//! | `HD_FAKE_INIT_FAIL=1` | `hdInitDevice` fails with `HD_DEVICE_FAULT` (what OpenHaptics reports when it cannot initialize a device); any other non-zero number (`0x0303`) is the code to fail with |
//! | `HD_FAKE_ERROR_AFTER_FRAMES=N` | after N completed frames every `hdEndFrame` fails and pushes `HD_FAKE_ERROR_CODE` |
//! | `HD_FAKE_ERROR_CODE=0x0302` | the injected error (default `HD_COMM_ERROR`, 0x0302) |
//! | `HD_FAKE_INTERNAL_ERROR=N` | `internalErrorCode` of injected errors (default -1) |
//! | `HD_FAKE_UNCALIBRATED=1` | `hdCheckCalibration` returns `HD_CALIBRATION_NEEDS_UPDATE` until `hdUpdateCalibration(HD_CALIBRATION_INKWELL)`; `=manual`: `HD_CALIBRATION_NEEDS_MANUAL_INPUT` for the first second (the stylus not yet in the inkwell), then as `1` |
//! | `HD_FAKE_DEVICE_NAME=name` | one more device name `hdInitDevice` accepts |
//! | `HD_FAKE_INKWELL_MS=N` | the stylus rests in the inkwell for the first N ms (`HD_CURRENT_INKWELL_SWITCH` reads 0), then is out of it (1, as it always is without the variable) |
//! | `HD_FAKE_HANG_AFTER_TICKS=N` | after N servo ticks the scheduler keeps running but calls no callback any more (a hung driver), without an error |
//!
//! Numbers are decimal or `0x` hexadecimal.

#![allow(non_snake_case)]

pub mod defs;
pub mod motion;
mod sched;

use defs::*;
use motion::Pose;
use std::ffi::{c_char, c_double, c_int, c_uchar, c_uint, c_ulong, c_ushort, c_void, CStr};
use std::io::Write;
use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard};

pub const NOMINAL_MAX_FORCE_N: f64 = 3.3;
pub const NOMINAL_MAX_CONTINUOUS_FORCE_N: f64 = 0.88;
/// Omni, HD frame, mm: min x, y, z, max x, y, z
pub const USABLE_WORKSPACE_MM: [f64; 6] = [-80.0, -60.0, -35.0, 80.0, 60.0, 35.0];
pub const MAX_WORKSPACE_MM: [f64; 6] = [-210.0, -110.0, -85.0, 210.0, 205.0, 130.0];
const HANDLE: u32 = 1;
const MAX_ERRORS: usize = 64;
const LOG_FLUSH_BYTES: usize = 4 << 20;
const MANUAL_CALIBRATION_NS: u64 = 1_000_000_000;
const SUPPORTED_CALIBRATION: u32 = HD_CALIBRATION_INKWELL;
const ACCEPTED_NAMES: [&str; 3] = ["", "Default Device", "Default PHANToM"];

const MODEL: &[u8] = b"PHANTOM Omni\0";
const VENDOR: &[u8] = b"hd-fake (simulated device, not SensAble)\0";
const SERIAL: &[u8] = b"HDFAKE-00001\0";
const DRIVER_VERSION: &[u8] = concat!("hd-fake ", env!("CARGO_PKG_VERSION"), "\0").as_bytes();
const HDAPI_VERSION: &[u8] = b"3.30.0 (hd-fake)\0";
const FIRMWARE_VERSION: f64 = 192.0;

/// One sample of the device at a frame start.
#[derive(Debug, Clone, Copy, Default)]
struct Snapshot {
    t_ns: u64,
    pose: Pose,
    /// HD_CURRENT_VELOCITY, mm/s, by difference with the previous frame
    velocity: [f64; 3],
}

struct Device {
    initialized: bool,
    t0_ns: u64,
    error_after_frames: Option<u64>,
    error_code: u32,
    internal_code: i32,
    calibration: u32,
    /// while before this time, NEEDS_MANUAL_INPUT
    manual_until_ns: u64,
    /// while before this time, the stylus is in the inkwell
    inkwell_until_ns: u64,
    /// HD_FORCE_OUTPUT .. HD_ONE_FRAME_LIMIT
    caps: [bool; 5],
    depth: u32,
    frames_ok: u64,
    cur: Snapshot,
    last: Snapshot,
    force_cmd: [f64; 3],
    last_force: [f64; 3],
    log_path: Option<PathBuf>,
    log: Vec<u8>,
    errors: [HDErrorInfo; MAX_ERRORS],
    n_errors: usize,
}

const NO_ERROR: HDErrorInfo = HDErrorInfo { error_code: HD_SUCCESS, internal_error_code: 0, hhd: HD_INVALID_HANDLE };

static DEV: Mutex<Device> = Mutex::new(Device {
    initialized: false,
    t0_ns: 0,
    error_after_frames: None,
    error_code: HD_COMM_ERROR,
    internal_code: -1,
    calibration: HD_CALIBRATION_OK,
    manual_until_ns: 0,
    inkwell_until_ns: 0,
    caps: [false; 5],
    depth: 0,
    frames_ok: 0,
    cur: Snapshot { t_ns: 0, pose: Pose { joints: [0.0; 3], gimbal: [0.0; 3], buttons: 0, position: [0.0; 3] }, velocity: [0.0; 3] },
    last: Snapshot { t_ns: 0, pose: Pose { joints: [0.0; 3], gimbal: [0.0; 3], buttons: 0, position: [0.0; 3] }, velocity: [0.0; 3] },
    force_cmd: [0.0; 3],
    last_force: [0.0; 3],
    log_path: None,
    log: Vec::new(),
    errors: [NO_ERROR; MAX_ERRORS],
    n_errors: 0,
});

fn dev() -> MutexGuard<'static, Device> {
    DEV.lock().unwrap_or_else(|e| e.into_inner())
}

fn parse_num(s: &str) -> Option<i64> {
    let s = s.trim();
    let (neg, s) = match s.strip_prefix('-') {
        Some(rest) => (true, rest),
        None => (false, s),
    };
    let v = match s.strip_prefix("0x").or_else(|| s.strip_prefix("0X")) {
        Some(hex) => i64::from_str_radix(hex, 16).ok()?,
        None => s.parse::<i64>().ok()?,
    };
    Some(if neg { -v } else { v })
}

fn env_num(name: &str) -> Option<i64> {
    std::env::var(name).ok().and_then(|v| parse_num(&v))
}

type Vals = ([f64; 6], usize);

fn one(v: f64) -> Vals {
    ([v, 0.0, 0.0, 0.0, 0.0, 0.0], 1)
}

fn three(v: [f64; 3]) -> Vals {
    ([v[0], v[1], v[2], 0.0, 0.0, 0.0], 3)
}

impl Device {
    fn push_error(&mut self, code: u32, internal: i32) {
        let hhd = if self.initialized { HANDLE } else { HD_INVALID_HANDLE };
        if self.n_errors == MAX_ERRORS {
            // full: the oldest error is forgotten
            self.errors.copy_within(1.., 0);
            self.n_errors -= 1;
        }
        self.errors[self.n_errors] = HDErrorInfo { error_code: code, internal_error_code: internal, hhd };
        self.n_errors += 1;
    }

    fn pop_error(&mut self) -> HDErrorInfo {
        if self.n_errors == 0 {
            let hhd = if self.initialized { HANDLE } else { HD_INVALID_HANDLE };
            return HDErrorInfo { hhd, ..NO_ERROR };
        }
        self.n_errors -= 1;
        self.errors[self.n_errors]
    }

    /// false (and HD_BAD_HANDLE pushed) unless the device is initialized and `h` is it
    fn check(&mut self, h: Option<u32>) -> bool {
        let ok = self.initialized && h.is_none_or(|h| h == HANDLE);
        if !ok {
            self.push_error(HD_BAD_HANDLE, 0);
        }
        ok
    }

    fn sample(&self, now: u64) -> Snapshot {
        let pose = motion::pose(now.saturating_sub(self.t0_ns) as f64 * 1e-9);
        let dt = now.saturating_sub(self.cur.t_ns) as f64 * 1e-9;
        let velocity = if self.cur.t_ns != 0 && dt > 0.0 {
            let (p, q) = (pose.position, self.cur.pose.position);
            [(p[0] - q[0]) / dt, (p[1] - q[1]) / dt, (p[2] - q[2]) / dt]
        } else {
            [0.0; 3]
        };
        Snapshot { t_ns: now, pose, velocity }
    }

    fn calibration(&mut self, now: u64) -> u32 {
        if self.calibration == HD_CALIBRATION_NEEDS_MANUAL_INPUT && now >= self.manual_until_ns {
            self.calibration = HD_CALIBRATION_NEEDS_UPDATE;
        }
        self.calibration
    }

    fn values(&self, pname: u32, now: u64) -> Result<Vals, u32> {
        // Inside a frame: the frame's sample; outside: the device now.
        let snap = if self.depth > 0 { self.cur } else { self.sample(now) };
        let cap = |c: u32| self.caps[(c - HD_FORCE_OUTPUT) as usize];
        Ok(match pname {
            HD_CURRENT_BUTTONS => one(snap.pose.buttons as f64),
            HD_LAST_BUTTONS => one(self.last.pose.buttons as f64),
            HD_CURRENT_SAFETY_SWITCH => one(0.0),
            // 0 while the stylus rests in the inkwell, 1 out of it
            HD_CURRENT_INKWELL_SWITCH => one((snap.t_ns >= self.inkwell_until_ns) as u8 as f64),
            HD_CURRENT_POSITION => three(snap.pose.position),
            HD_LAST_POSITION => three(self.last.pose.position),
            HD_CURRENT_VELOCITY => three(snap.velocity),
            HD_LAST_VELOCITY => three(self.last.velocity),
            HD_CURRENT_JOINT_ANGLES => three(snap.pose.joints),
            HD_LAST_JOINT_ANGLES => three(self.last.pose.joints),
            HD_CURRENT_GIMBAL_ANGLES => three(snap.pose.gimbal),
            HD_LAST_GIMBAL_ANGLES => three(self.last.pose.gimbal),
            HD_CURRENT_FORCE => three(self.force_cmd),
            HD_LAST_FORCE => three(self.last_force),
            HD_DEVICE_FIRMWARE_VERSION => one(FIRMWARE_VERSION),
            HD_MAX_WORKSPACE_DIMENSIONS => (MAX_WORKSPACE_MM, 6),
            HD_USABLE_WORKSPACE_DIMENSIONS => (USABLE_WORKSPACE_MM, 6),
            HD_INPUT_DOF => one(6.0),
            HD_OUTPUT_DOF => one(3.0),
            HD_CALIBRATION_STYLE => one(SUPPORTED_CALIBRATION as f64),
            HD_UPDATE_RATE => one(sched::rate_hz() as f64),
            HD_INSTANTANEOUS_UPDATE_RATE => one(sched::instantaneous_rate_hz()),
            HD_NOMINAL_MAX_FORCE => one(NOMINAL_MAX_FORCE_N),
            HD_NOMINAL_MAX_CONTINUOUS_FORCE => one(NOMINAL_MAX_CONTINUOUS_FORCE_N),
            c @ HD_FORCE_OUTPUT..=HD_ONE_FRAME_LIMIT => one(cap(c) as u8 as f64),
            HD_VERSION | HD_DEVICE_MODEL_TYPE | HD_DEVICE_DRIVER_VERSION | HD_DEVICE_VENDOR | HD_DEVICE_SERIAL_NUMBER => return Err(HD_INVALID_INPUT_TYPE),
            _ => return Err(HD_INVALID_ENUM),
        })
    }

    /// Reads `pname` into `out` (converted by `conv`), pushing the error if there is one.
    fn get<T>(&mut self, pname: u32, out: *mut T, conv: impl Fn(f64) -> T) {
        if !self.check(None) {
            return;
        }
        if out.is_null() {
            self.push_error(HD_INVALID_VALUE, 0);
            return;
        }
        match self.values(pname, sched::now_ns()) {
            Ok((v, n)) => {
                for (i, &x) in v[..n].iter().enumerate() {
                    // SAFETY: the HDAPI contract: the caller provides room for the parameter.
                    unsafe { out.add(i).write(conv(x)) };
                }
            }
            Err(code) => self.push_error(code, 0),
        }
    }

    fn flush_log(&mut self) {
        if self.log.is_empty() {
            return;
        }
        if let Some(p) = &self.log_path {
            let r = std::fs::OpenOptions::new().create(true).append(true).open(p).and_then(|mut f| f.write_all(&self.log));
            if let Err(e) = r {
                eprintln!("hd-fake: cannot write HD_FAKE_FORCE_LOG {}: {e}", p.display());
            }
        }
        self.log.clear();
    }
}

// ---------------------------------------------------------------- hdDevice.h

/// # Safety
/// `name` is NULL or a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn hdInitDevice(name: *const c_char) -> c_uint {
    let name = if name.is_null() { None } else { Some(unsafe { CStr::from_ptr(name) }.to_string_lossy().into_owned()) };
    let extra_name = std::env::var("HD_FAKE_DEVICE_NAME").ok();
    let init_fail = env_num("HD_FAKE_INIT_FAIL").unwrap_or(0);
    let internal = env_num("HD_FAKE_INTERNAL_ERROR").unwrap_or(-1) as i32;
    let mut d = dev();
    if d.initialized {
        d.push_error(HD_DEVICE_ALREADY_INITIATED, 0);
        return HD_INVALID_HANDLE;
    }
    if init_fail != 0 {
        let code = if init_fail == 1 { HD_DEVICE_FAULT } else { init_fail as u32 };
        d.push_error(code, internal);
        return HD_INVALID_HANDLE;
    }
    if let Some(n) = &name {
        if !ACCEPTED_NAMES.contains(&n.as_str()) && extra_name.as_deref() != Some(n.as_str()) {
            d.push_error(HD_DEVICE_FAULT, internal);
            return HD_INVALID_HANDLE;
        }
    }
    let now = sched::now_ns();
    d.t0_ns = now;
    d.error_after_frames = env_num("HD_FAKE_ERROR_AFTER_FRAMES").map(|n| n.max(0) as u64);
    d.error_code = env_num("HD_FAKE_ERROR_CODE").map_or(HD_COMM_ERROR, |c| c as u32);
    d.internal_code = internal;
    sched::set_hang_after_ticks(env_num("HD_FAKE_HANG_AFTER_TICKS").map(|n| n.max(0) as u64));
    d.calibration = match std::env::var("HD_FAKE_UNCALIBRATED").as_deref().map(str::trim) {
        Ok("manual") => HD_CALIBRATION_NEEDS_MANUAL_INPUT,
        Ok(v) if !v.is_empty() && v != "0" => HD_CALIBRATION_NEEDS_UPDATE,
        _ => HD_CALIBRATION_OK,
    };
    d.manual_until_ns = now + MANUAL_CALIBRATION_NS;
    d.inkwell_until_ns = now + env_num("HD_FAKE_INKWELL_MS").map_or(0, |ms| ms.max(0) as u64 * 1_000_000);
    d.caps = [false; 5];
    d.depth = 0;
    d.frames_ok = 0;
    d.cur = Snapshot::default();
    d.cur = d.sample(now);
    d.last = d.cur;
    d.force_cmd = [0.0; 3];
    d.last_force = [0.0; 3];
    d.log_path = std::env::var_os("HD_FAKE_FORCE_LOG").filter(|p| !p.is_empty()).map(PathBuf::from);
    d.log.clear();
    d.initialized = true;
    HANDLE
}

#[no_mangle]
pub extern "C" fn hdDisableDevice(h: c_uint) {
    {
        let mut d = dev();
        if !d.check(Some(h)) {
            return;
        }
    }
    // The servo thread takes the device lock; stop it without holding the lock.
    sched::stop();
    let mut d = dev();
    d.flush_log();
    d.initialized = false;
    d.log_path = None;
    d.depth = 0;
}

#[no_mangle]
pub extern "C" fn hdMakeCurrentDevice(h: c_uint) {
    dev().check(Some(h));
}

#[no_mangle]
pub extern "C" fn hdGetCurrentDevice() -> c_uint {
    if dev().initialized {
        HANDLE
    } else {
        HD_INVALID_HANDLE
    }
}

#[no_mangle]
pub extern "C" fn hdBeginFrame(h: c_uint) {
    let mut d = dev();
    if !d.check(Some(h)) {
        return;
    }
    d.depth += 1;
    if d.depth == 1 {
        let s = d.sample(sched::now_ns());
        d.last = d.cur;
        d.cur = s;
        d.force_cmd = [0.0; 3];
    }
}

#[no_mangle]
pub extern "C" fn hdEndFrame(h: c_uint) {
    let mut d = dev();
    if !d.check(Some(h)) {
        return;
    }
    if d.depth == 0 {
        d.push_error(HD_ILLEGAL_END, 0);
        return;
    }
    d.depth -= 1;
    if d.depth > 0 {
        return;
    }
    if d.error_after_frames.is_some_and(|n| d.frames_ok >= n) {
        let (code, internal) = (d.error_code, d.internal_code);
        d.push_error(code, internal);
        return;
    }
    let f = if d.caps[0] { d.force_cmd } else { [0.0; 3] };
    d.last_force = f;
    d.frames_ok += 1;
    if d.log_path.is_some() {
        let t = d.cur.t_ns;
        let _ = writeln!(d.log, "{t} {} {} {}", f[0], f[1], f[2]);
        if d.log.len() >= LOG_FLUSH_BYTES {
            d.flush_log();
        }
    }
}

#[no_mangle]
pub extern "C" fn hdEnable(cap: c_uint) {
    set_cap(cap, true);
}

#[no_mangle]
pub extern "C" fn hdDisable(cap: c_uint) {
    set_cap(cap, false);
}

fn set_cap(cap: u32, on: bool) {
    let mut d = dev();
    if !d.check(None) {
        return;
    }
    match cap {
        HD_FORCE_OUTPUT..=HD_ONE_FRAME_LIMIT => d.caps[(cap - HD_FORCE_OUTPUT) as usize] = on,
        _ => d.push_error(HD_INVALID_ENUM, 0),
    }
}

#[no_mangle]
pub extern "C" fn hdIsEnabled(cap: c_uint) -> c_uchar {
    let mut d = dev();
    if !d.check(None) {
        return 0;
    }
    match cap {
        HD_FORCE_OUTPUT..=HD_ONE_FRAME_LIMIT => d.caps[(cap - HD_FORCE_OUTPUT) as usize] as u8,
        _ => {
            d.push_error(HD_INVALID_ENUM, 0);
            0
        }
    }
}

/// # Safety
/// `params` has room for the parameter's values.
#[no_mangle]
pub unsafe extern "C" fn hdGetDoublev(pname: c_uint, params: *mut c_double) {
    dev().get(pname, params, |v| v);
}

/// # Safety
/// `params` has room for the parameter's values.
#[no_mangle]
pub unsafe extern "C" fn hdGetFloatv(pname: c_uint, params: *mut f32) {
    dev().get(pname, params, |v| v as f32);
}

/// # Safety
/// `params` has room for the parameter's values.
#[no_mangle]
pub unsafe extern "C" fn hdGetIntegerv(pname: c_uint, params: *mut c_int) {
    dev().get(pname, params, |v| v.round() as c_int);
}

/// # Safety
/// `params` has room for the parameter's values.
#[no_mangle]
pub unsafe extern "C" fn hdGetBooleanv(pname: c_uint, params: *mut c_uchar) {
    dev().get(pname, params, |v| (v != 0.0) as c_uchar);
}

/// # Safety
/// `params` points to the parameter's values (3 for HD_CURRENT_FORCE).
#[no_mangle]
pub unsafe extern "C" fn hdSetDoublev(pname: c_uint, params: *const c_double) {
    let mut d = dev();
    if !d.check(None) {
        return;
    }
    if pname != HD_CURRENT_FORCE {
        d.push_error(HD_INVALID_ENUM, 0);
        return;
    }
    if params.is_null() {
        d.push_error(HD_INVALID_VALUE, 0);
        return;
    }
    if d.depth == 0 {
        d.push_error(HD_INVALID_OPERATION, 0);
        return;
    }
    // SAFETY: the HDAPI contract: three doubles for HD_CURRENT_FORCE.
    let mut f = unsafe { [*params, *params.add(1), *params.add(2)] };
    if !f.iter().all(|v| v.is_finite()) {
        d.push_error(HD_INVALID_VALUE, 0);
        return;
    }
    let norm = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
    if norm > NOMINAL_MAX_FORCE_N {
        if d.caps[(HD_MAX_FORCE_CLAMPING - HD_FORCE_OUTPUT) as usize] {
            f = f.map(|v| v * NOMINAL_MAX_FORCE_N / norm);
        } else {
            // like the device's safety: the force is refused and reported
            d.push_error(HD_EXCEEDED_MAX_FORCE, 0);
            f = [0.0; 3];
        }
    }
    d.force_cmd = f;
}

#[no_mangle]
pub extern "C" fn hdGetString(pname: c_uint) -> *const c_char {
    let mut d = dev();
    if pname != HD_VERSION && !d.check(None) {
        return std::ptr::null();
    }
    let s: &[u8] = match pname {
        HD_VERSION => HDAPI_VERSION,
        HD_DEVICE_MODEL_TYPE => MODEL,
        HD_DEVICE_DRIVER_VERSION => DRIVER_VERSION,
        HD_DEVICE_VENDOR => VENDOR,
        HD_DEVICE_SERIAL_NUMBER => SERIAL,
        _ => {
            let code = if d.values(pname, sched::now_ns()).is_ok() { HD_INVALID_INPUT_TYPE } else { HD_INVALID_ENUM };
            d.push_error(code, 0);
            return std::ptr::null();
        }
    };
    s.as_ptr() as *const c_char
}

#[no_mangle]
pub extern "C" fn hdGetError() -> HDErrorInfo {
    dev().pop_error()
}

#[no_mangle]
pub extern "C" fn hdGetErrorString(code: c_uint) -> *const c_char {
    error_text(code).as_ptr() as *const c_char
}

#[no_mangle]
pub extern "C" fn hdCheckCalibration() -> c_uint {
    let mut d = dev();
    if !d.check(None) {
        return 0;
    }
    d.calibration(sched::now_ns())
}

#[no_mangle]
pub extern "C" fn hdUpdateCalibration(style: c_uint) {
    let mut d = dev();
    if !d.check(None) {
        return;
    }
    if style != SUPPORTED_CALIBRATION {
        d.push_error(HD_INVALID_VALUE, 0);
        return;
    }
    // NEEDS_MANUAL_INPUT stays until the stylus is in the inkwell (the first second).
    if d.calibration(sched::now_ns()) == HD_CALIBRATION_NEEDS_UPDATE {
        d.calibration = HD_CALIBRATION_OK;
    }
}

// ---------------------------------------------------------------- hdScheduler.h

#[no_mangle]
pub extern "C" fn hdStartScheduler() {
    let initialized = dev().initialized;
    if !initialized {
        dev().push_error(HD_INVALID_OPERATION, 0);
        return;
    }
    if !sched::start() {
        dev().push_error(HD_TIMER_ERROR, 0);
    }
}

#[no_mangle]
pub extern "C" fn hdStopScheduler() {
    if sched::stop() {
        dev().flush_log();
    }
}

#[no_mangle]
pub extern "C" fn hdSetSchedulerRate(rate: c_ulong) {
    if (100..=4000).contains(&rate) {
        sched::set_rate_hz(rate as u32);
    } else {
        dev().push_error(HD_INVALID_VALUE, 0);
    }
}

/// # Safety
/// `data` stays valid for `cb` while it is scheduled.
#[no_mangle]
pub unsafe extern "C" fn hdScheduleAsynchronous(cb: Option<sched::Callback>, data: *mut c_void, priority: c_ushort) -> c_ulong {
    let Some(cb) = cb else {
        dev().push_error(HD_INVALID_VALUE, 0);
        return 0;
    };
    match sched::schedule_async(cb, data, priority) {
        Ok(h) => h as c_ulong,
        Err(code) => {
            dev().push_error(code, 0);
            0
        }
    }
}

/// # Safety
/// `data` stays valid for `cb` until this returns.
#[no_mangle]
pub unsafe extern "C" fn hdScheduleSynchronous(cb: Option<sched::Callback>, data: *mut c_void, priority: c_ushort) {
    let Some(cb) = cb else {
        dev().push_error(HD_INVALID_VALUE, 0);
        return;
    };
    if let Err(code) = sched::schedule_sync(cb, data, priority) {
        dev().push_error(code, 0);
    }
}

/// HDSchedulerHandle (`unsigned long`) as our u64 handle.
#[allow(clippy::unnecessary_cast)] // c_ulong is u64 on LP64 Linux only
fn handle_u64(h: c_ulong) -> u64 {
    h as u64
}

#[no_mangle]
pub extern "C" fn hdUnschedule(handle: c_ulong) {
    if !sched::remove(handle_u64(handle)) {
        dev().push_error(HD_INVALID_OPERATION, 0);
    }
}

#[no_mangle]
pub extern "C" fn hdWaitForCompletion(handle: c_ulong, code: c_uint) -> c_uchar {
    match code {
        HD_WAIT_CHECK_STATUS => sched::is_scheduled(handle_u64(handle)) as u8,
        HD_WAIT_INFINITE => sched::wait_for(handle_u64(handle)) as u8,
        _ => {
            dev().push_error(HD_INVALID_VALUE, 0);
            0
        }
    }
}

#[no_mangle]
pub extern "C" fn hdGetSchedulerTimeStamp() -> c_double {
    sched::tick_time_s()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_in_decimal_and_hex() {
        assert_eq!(parse_num("0x0302"), Some(0x302));
        assert_eq!(parse_num(" 770 "), Some(770));
        assert_eq!(parse_num("-42"), Some(-42));
        assert_eq!(parse_num("manual"), None);
    }

    #[test]
    fn error_stack_pops_the_most_recent_and_forgets_the_oldest_when_full() {
        let mut d = dev();
        d.n_errors = 0;
        d.push_error(HD_INVALID_ENUM, 1);
        d.push_error(HD_COMM_ERROR, 2);
        assert_eq!(d.pop_error().error_code, HD_COMM_ERROR);
        assert_eq!(d.pop_error().error_code, HD_INVALID_ENUM);
        assert_eq!(d.pop_error().error_code, HD_SUCCESS);
        for i in 0..(MAX_ERRORS as i32 + 3) {
            d.push_error(HD_FRAME_ERROR, i);
        }
        assert_eq!(d.n_errors, MAX_ERRORS);
        assert_eq!(d.pop_error().internal_error_code, MAX_ERRORS as i32 + 2);
        assert_eq!(d.errors[0].internal_error_code, 3, "the three oldest were dropped");
        d.n_errors = 0;
    }
}
