//! The servo loop inside OpenHaptics' scheduler thread: one hdBeginFrame/hdEndFrame per tick,
//! the caller's `tick` in between. No allocation, no logging, no locks of ours.

use super::ffi::hd::*;
use super::ffi::{error_name, write_explanation, Api, HdErrorInfo};
use super::{DeviceError, Reading, ServoAction};
use crate::kinematics::{force_to_openhaptics, from_openhaptics};
use nalgebra::Vector3;
use std::any::Any;
use std::ffi::{c_int, c_uint, c_void};
use std::fmt::Write as _;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// Shared between the servo callback and the thread in `run` (atomics only).
#[derive(Default)]
pub(super) struct ServoFlags {
    /// set by `run`: write zero force and finish
    pub(super) stop: AtomicBool,
    /// set by the callback when it returned HD_CALLBACK_DONE for the last time
    pub(super) finished: AtomicBool,
    /// completed servo ticks
    pub(super) ticks: AtomicU64,
    /// the calibration became OK inside the loop (reported once by `run`)
    pub(super) calibrated: AtomicBool,
}

/// Owned by the servo thread while the scheduler runs (see the soundness note in `run`).
pub(super) struct ServoCtx<'a, F> {
    pub(super) tick: F,
    pub(super) flags: &'a ServoFlags,
    pub(super) api: Api,
    pub(super) hhd: u32,
    pub(super) max_force_n: f64,
    pub(super) calibration_style: u32,
    pub(super) inkwell: bool,
    pub(super) needs_calibration: bool,
    /// preallocated room for the detail of the error passed to `tick`
    pub(super) detail: String,
    /// the HD error that ended the loop, and where
    pub(super) failure: Option<(HdErrorInfo, &'static str)>,
    pub(super) panic: Option<Box<dyn Any + Send + 'static>>,
}

/// Zero if any component is not finite; scaled to `max` if longer (`max` ≤ 0: no limit).
pub(super) fn guard_force(f: [f64; 3], max: f64) -> [f64; 3] {
    if !f.iter().all(|v| v.is_finite()) {
        return [0.0; 3];
    }
    let n = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
    if max > 0.0 && n > max {
        let k = max / n;
        return [f[0] * k, f[1] * k, f[2] * k];
    }
    f
}

/// A `fmt::Write` into a String that never grows it past its capacity (so never allocates);
/// after the first cut it drops everything else.
pub(super) struct Bounded<'a>(&'a mut String, bool);

impl<'a> Bounded<'a> {
    pub(super) fn new(s: &'a mut String) -> Self {
        Bounded(s, false)
    }
}

impl std::fmt::Write for Bounded<'_> {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        if self.1 {
            return Ok(());
        }
        let room = self.0.capacity() - self.0.len();
        let mut n = s.len().min(room);
        while !s.is_char_boundary(n) {
            n -= 1;
        }
        self.1 = n < s.len();
        self.0.push_str(&s[..n]);
        Ok(())
    }
}

impl<F> ServoCtx<'_, F>
where
    F: FnMut(Result<Reading, DeviceError>, u64) -> ServoAction,
{
    /// One force write with the frame already open, then hdEndFrame.
    pub(super) fn write_and_end(&self, f: [f64; 3]) {
        // SAFETY: three doubles for HD_CURRENT_FORCE; our device handle.
        unsafe {
            (self.api.set_doublev)(HD_CURRENT_FORCE, f.as_ptr());
            (self.api.end_frame)(self.hhd);
        }
    }

    pub(super) fn zero_force_frame(&self) {
        // SAFETY: our device handle.
        unsafe { (self.api.begin_frame)(self.hhd) };
        self.write_and_end([0.0; 3]);
    }

    /// An HD error ended the loop: zero force, `tick(Err)` once, finish. No allocation: the
    /// detail goes into the preallocated String.
    pub(super) fn fail(&mut self, e: HdErrorInfo, context: &'static str, in_frame: bool) -> c_uint {
        if in_frame {
            self.write_and_end([0.0; 3]);
        } else {
            self.zero_force_frame();
        }
        self.failure = Some((e, context));
        let mut detail = std::mem::take(&mut self.detail);
        {
            let mut w = Bounded::new(&mut detail);
            let _ = write!(w, "{context}: ");
            write_explanation(&mut w, self.api.describe(e.error_code), e);
        }
        let err = DeviceError { code: e.error_code, name: error_name(e.error_code), detail };
        let now = shm_types::now_ns();
        if let Err(p) = catch_unwind(AssertUnwindSafe(|| (self.tick)(Err(err), now))) {
            self.panic = Some(p);
        }
        self.finish()
    }

    pub(super) fn finish(&self) -> c_uint {
        self.flags.finished.store(true, Ordering::Release);
        HD_CALLBACK_DONE
    }

    /// One servo tick. No allocation, no logging, no locks of ours.
    pub(super) fn servo(&mut self) -> c_uint {
        let api = self.api;
        if self.flags.stop.load(Ordering::Acquire) {
            self.zero_force_frame();
            return self.finish();
        }
        if self.needs_calibration {
            // SAFETY: no arguments / a style the device supports.
            match unsafe { (api.check_calibration)() } {
                HD_CALIBRATION_OK => {
                    self.needs_calibration = false;
                    self.flags.calibrated.store(true, Ordering::Release);
                }
                HD_CALIBRATION_NEEDS_UPDATE if self.calibration_style != 0 => unsafe { (api.update_calibration)(self.calibration_style) },
                _ => {}
            }
            if let Some(e) = api.pop_error() {
                return self.fail(e, "calibration in the servo loop", false);
            }
        }

        let (mut joints, mut gimbal, mut buttons, mut out_of_inkwell) = ([0.0f64; 3], [0.0f64; 3], [0 as c_int; 4], [1u8; 4]);
        // SAFETY: our handle; three doubles each, and room for the button bits.
        unsafe {
            (api.begin_frame)(self.hhd);
            (api.get_doublev)(HD_CURRENT_JOINT_ANGLES, joints.as_mut_ptr());
            (api.get_doublev)(HD_CURRENT_GIMBAL_ANGLES, gimbal.as_mut_ptr());
            (api.get_integerv)(HD_CURRENT_BUTTONS, buttons.as_mut_ptr());
            if let (true, Some(get)) = (self.inkwell, api.get_booleanv) {
                get(HD_CURRENT_INKWELL_SWITCH, out_of_inkwell.as_mut_ptr());
            }
        }
        if let Some(e) = api.pop_error() {
            return self.fail(e, "reading the device (hdBeginFrame, HD_CURRENT_JOINT_ANGLES/GIMBAL_ANGLES/BUTTONS)", true);
        }
        let docked = self.inkwell.then_some(out_of_inkwell[0] == 0);
        let reading = Reading { joints: from_openhaptics(joints, gimbal), buttons: buttons[0] as u32, docked };
        let now = shm_types::now_ns();
        let action = match catch_unwind(AssertUnwindSafe(|| (self.tick)(Ok(reading), now))) {
            Ok(a) => a,
            Err(p) => {
                self.panic = Some(p);
                ServoAction { force: [0.0; 3], stop: true }
            }
        };
        let f = if action.stop { [0.0; 3] } else { guard_force(force_to_openhaptics(Vector3::from(action.force)), self.max_force_n) };
        self.write_and_end(f);
        self.flags.ticks.fetch_add(1, Ordering::Relaxed);
        if let Some(e) = api.pop_error() {
            return self.fail(e, "rendering the force (HD_CURRENT_FORCE, hdEndFrame)", false);
        }
        if action.stop {
            return self.finish();
        }
        HD_CALLBACK_CONTINUE
    }
}

/// The scheduler callback: `data` is the `*mut ServoCtx<F>` that `run` scheduled.
pub(super) unsafe extern "C" fn servo_callback<F>(data: *mut c_void) -> c_uint
where
    F: FnMut(Result<Reading, DeviceError>, u64) -> ServoAction,
{
    // SAFETY: see the soundness note in `run`: the pointer is valid and, while the scheduler
    // runs, only this thread uses the context.
    let ctx = unsafe { &mut *(data as *mut ServoCtx<'_, F>) };
    ctx.servo()
}
