//! The OpenHaptics backend: a Phantom Omni / Geomagic Touch through 3D Systems' `libHD.so`
//! (HDAPI), loaded at run time with `libloading` and never linked, because it is proprietary
//! and absent from most build machines. The test double `tests/hd-fake` (libhd_fake.so) has the
//! same C ABI.
//!
//! Where the library is looked for ([`library_candidates`]): the explicit path
//! (`--hd-library PATH` / `haptic.hd_library`) and nothing else when one is given; otherwise
//! `libHD.so` through the dynamic loader (LD_LIBRARY_PATH, the ld.so cache, /lib, /usr/lib),
//! then `libHD.so` and `libHD.so.*` in /usr/lib, /usr/lib64, /usr/local/lib,
//! /usr/lib/x86_64-linux-gnu and /opt/OpenHaptics/{Developer,Academic}/<version>/lib{,64}
//! (newest version first).
//!
//! The servo loop runs inside OpenHaptics' own scheduler thread: [`HdDevice::run`] schedules one
//! asynchronous callback at HD_MAX_SCHEDULER_PRIORITY that does one hdBeginFrame/hdEndFrame per
//! servo tick and calls the caller's `tick` closure in between.

mod ffi;
mod servo;

pub use ffi::{error_name, hd, library_candidates, ERR_CLOSED, ERR_LIBRARY, ERR_STALLED, ERR_SYMBOL};

use super::{DeviceError, DeviceInfo, HapticDevice, Reading, ServoAction, ServoTick};
use ffi::hd::*;
use ffi::{init_hint, load, Api};
use servo::{servo_callback, ServoCtx, ServoFlags};
use std::ffi::CString;
use std::fmt::Write as _;
use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// No servo tick for this long ends [`HdDevice::run`] with [`ERR_STALLED`].
const STALL_TIMEOUT: Duration = Duration::from_secs(1);
/// How often the calling thread looks at the flags while the servo loop runs.
const POLL: Duration = Duration::from_millis(10);
/// How long a stop request waits for the callback's last (zero-force) frame.
const STOP_GRACE: Duration = Duration::from_millis(200);
/// hdGetError is drained at most this many times (a broken library might never say HD_SUCCESS).
pub(crate) const MAX_DRAIN: usize = 64;
/// Bytes reserved for the error detail built on the servo thread (no allocation there).
const SERVO_DETAIL_CAP: usize = 256;

/// An open OpenHaptics device with force output enabled. Closed (hdDisableDevice) by
/// [`HdDevice::run`] when the loop ends, or on drop.
pub struct HdDevice {
    api: Api,
    hhd: u32,
    info: DeviceInfo,
    /// the style hdUpdateCalibration is called with (0: none we do automatically)
    calibration_style: u32,
    /// the device has an inkwell switch (its calibration styles include INKWELL) and the
    /// library reads booleans: HD_CURRENT_INKWELL_SWITCH is read every tick
    inkwell: bool,
    library_path: PathBuf,
    closed: bool,
    // Last: the function pointers in `api` point into it.
    _lib: libloading::Library,
}

impl HdDevice {
    /// dlopen (see [`library_candidates`]), hdInitDevice(name or NULL = default device),
    /// hdCheckCalibration (and hdUpdateCalibration when it says NEEDS_UPDATE), hdEnable
    /// (HD_FORCE_OUTPUT), then the device's identification and limits. Every HD error by its
    /// name with the internal code; a failed hdInitDevice says what to check.
    pub fn open(library: Option<&Path>, device_name: Option<&str>) -> Result<HdDevice, DeviceError> {
        let (lib, library_path) = load(library)?;
        let api = Api::resolve(&lib, &library_path)?;
        let stale = api.drain(); // errors of earlier users of this process's library
        if !stale.is_empty() {
            tracing::debug!(count = stale.len(), "discarded stale OpenHaptics errors");
        }

        let name = device_name.filter(|n| !n.is_empty());
        let cname = match name.map(CString::new).transpose() {
            Ok(c) => c,
            Err(_) => {
                return Err(DeviceError { code: HD_INVALID_VALUE, name: error_name(HD_INVALID_VALUE), detail: "the device name contains a NUL byte".into() })
            }
        };
        let shown = match name {
            Some(n) => format!("hdInitDevice(\"{n}\")"),
            None => "hdInitDevice(HD_DEFAULT_DEVICE)".to_string(),
        };
        // SAFETY: NULL or a NUL-terminated string that outlives the call.
        let hhd = unsafe { (api.init_device)(cname.as_ref().map_or(std::ptr::null(), |c| c.as_ptr())) };
        let init_err = api.error(&format!("{shown} failed"));
        if hhd == HD_INVALID_HANDLE || init_err.is_some() {
            let mut e = init_err.unwrap_or_else(|| DeviceError {
                code: HD_DEVICE_FAULT,
                name: error_name(HD_DEVICE_FAULT),
                detail: format!("{shown} returned HD_INVALID_HANDLE without an error"),
            });
            if hhd != HD_INVALID_HANDLE {
                // SAFETY: a handle hdInitDevice returned.
                unsafe { (api.disable_device)(hhd) };
                let _ = api.drain();
            }
            let _ = write!(e.detail, "; library {}. {}", library_path.display(), init_hint(e.code));
            return Err(e);
        }

        // From here on, dropping `dev` disables the device.
        let mut dev = HdDevice {
            api,
            hhd,
            info: DeviceInfo {
                model: String::new(),
                serial: String::new(),
                driver_version: String::new(),
                nominal_max_force_n: 0.0,
                nominal_max_continuous_force_n: 0.0,
                update_rate_hz: 0.0,
                workspace_mm: [0.0; 6],
                calibrated: false,
            },
            calibration_style: 0,
            inkwell: false,
            library_path,
            closed: false,
            _lib: lib,
        };
        // SAFETY: the handle hdInitDevice returned.
        unsafe { (api.make_current_device)(hhd) };
        dev.fail_if_error("hdMakeCurrentDevice")?;

        dev.calibrate();

        // SAFETY: a plain capability enum.
        unsafe { (api.enable)(HD_FORCE_OUTPUT) };
        dev.fail_if_error("hdEnable(HD_FORCE_OUTPUT)")?;

        let finite_or_zero = |v: f64| if v.is_finite() { v } else { 0.0 };
        dev.info.model = api.string(HD_DEVICE_MODEL_TYPE);
        dev.info.serial = api.string(HD_DEVICE_SERIAL_NUMBER);
        dev.info.driver_version = api.string(HD_DEVICE_DRIVER_VERSION);
        dev.fail_if_error("reading the device identification (hdGetString)")?;
        dev.info.nominal_max_force_n = finite_or_zero(api.doubles::<1>(HD_NOMINAL_MAX_FORCE)[0]);
        dev.info.nominal_max_continuous_force_n = finite_or_zero(api.doubles::<1>(HD_NOMINAL_MAX_CONTINUOUS_FORCE)[0]);
        dev.info.update_rate_hz = api.integer(HD_UPDATE_RATE) as f64;
        dev.info.workspace_mm = api.doubles::<6>(HD_USABLE_WORKSPACE_DIMENSIONS).map(finite_or_zero);
        dev.fail_if_error("reading the device limits (HD_NOMINAL_MAX_FORCE, HD_UPDATE_RATE, HD_USABLE_WORKSPACE_DIMENSIONS)")?;
        tracing::info!(
            model = %dev.info.model, serial = %dev.info.serial, driver = %dev.info.driver_version,
            vendor = %api.string(HD_DEVICE_VENDOR), library = %dev.library_path.display(),
            max_force_n = dev.info.nominal_max_force_n, rate_hz = dev.info.update_rate_hz,
            calibrated = dev.info.calibrated, "OpenHaptics device open"
        );
        let _ = api.drain(); // the vendor string is informational only
        Ok(dev)
    }

    pub fn info(&self) -> DeviceInfo {
        self.info.clone()
    }

    /// The libHD that was loaded.
    #[allow(dead_code)] // for `probe` output and logs, as the caller sees fit
    pub fn library_path(&self) -> &Path {
        &self.library_path
    }

    fn fail_if_error(&self, context: &str) -> Result<(), DeviceError> {
        match self.api.error(context) {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// hdCheckCalibration, and hdUpdateCalibration when it reports NEEDS_UPDATE, in the style
    /// the device supports: AUTO, else INKWELL (the Omni's). A device that needs manual input
    /// (the stylus into the inkwell) is left to the servo loop, which keeps checking and updates
    /// as soon as it can. **(choice)** ENCODER_RESET is never done automatically: it zeroes the
    /// encoders wherever the arm happens to be, so it needs the operator holding the arm in its
    /// reset pose (use the vendor's setup tool). Calibration errors are warnings.
    fn calibrate(&mut self) {
        let api = self.api;
        let styles = api.integer(HD_CALIBRATION_STYLE) as u32;
        self.calibration_style = [HD_CALIBRATION_AUTO, HD_CALIBRATION_INKWELL].into_iter().find(|s| styles & s != 0).unwrap_or(0);
        // (choice) only a device that calibrates in an inkwell has the switch; elsewhere the
        // value would read "docked" for ever
        self.inkwell = styles & HD_CALIBRATION_INKWELL != 0 && api.get_booleanv.is_some();
        // SAFETY: no arguments.
        let mut status = unsafe { (api.check_calibration)() };
        if status == HD_CALIBRATION_NEEDS_UPDATE && self.calibration_style != 0 {
            // SAFETY: a style the device reported as supported.
            unsafe { (api.update_calibration)(self.calibration_style) };
            // SAFETY: no arguments.
            status = unsafe { (api.check_calibration)() };
            tracing::info!(style = self.calibration_style, ok = status == HD_CALIBRATION_OK, "calibration updated");
        }
        if let Some(e) = api.error("calibration") {
            tracing::warn!("OpenHaptics calibration: {e}");
        }
        self.info.calibrated = status == HD_CALIBRATION_OK;
        match status {
            HD_CALIBRATION_OK => {}
            HD_CALIBRATION_NEEDS_MANUAL_INPUT => tracing::warn!(
                "the device needs calibrating: put the stylus into the inkwell (the servo loop updates the \
                 calibration as soon as the device allows it)"
            ),
            HD_CALIBRATION_NEEDS_UPDATE if styles & HD_CALIBRATION_ENCODER_RESET != 0 && self.calibration_style == 0 => {
                tracing::warn!(
                    "the device needs an encoder-reset calibration: hold the arm in its reset position and \
                     calibrate with the vendor's setup tool (Touch_Setup / PHANToM Test); positions may be offset"
                )
            }
            HD_CALIBRATION_NEEDS_UPDATE => {
                tracing::warn!("the device still needs a calibration update (supported styles 0x{styles:x}); positions may be offset")
            }
            other => tracing::warn!("hdCheckCalibration returned an unknown status 0x{other:04x}"),
        }
    }

    /// Runs the servo loop inside the device's scheduler (see the module docs) until `tick`
    /// asks to stop, an HD error occurs, the servo stalls, or `process::stop_requested()`.
    ///
    /// Each servo tick, between hdBeginFrame/hdEndFrame: HD_CURRENT_JOINT_ANGLES,
    /// HD_CURRENT_GIMBAL_ANGLES, HD_CURRENT_BUTTONS and (on a device with an inkwell)
    /// HD_CURRENT_INKWELL_SWITCH (0 while the stylus rests in it) → [`from_openhaptics`] → `Reading`;
    /// `tick(Ok(reading), now_ns)` (CLOCK_MONOTONIC, `shm_types::now_ns`); its force →
    /// [`force_to_openhaptics`] → HD_CURRENT_FORCE. The force written is zero when `stop` is set,
    /// and is scaled down to HD_NOMINAL_MAX_FORCE (the device would refuse it with
    /// HD_EXCEEDED_MAX_FORCE) or zeroed if not finite: a last guard, the pipeline already
    /// bounds it.
    ///
    /// On an error the loop writes a zero-force frame and calls `tick(Err(e), now)` exactly once,
    /// so the caller can publish a fault: on the servo thread for an HD error in a frame (its
    /// detail is built without allocating), on the calling thread after the scheduler stopped
    /// for a stall. Afterwards: hdStopScheduler, hdUnschedule (if still scheduled),
    /// hdDisable(HD_FORCE_OUTPUT), hdDisableDevice. Returns the error that stopped the loop.
    /// A panic in `tick` stops the loop the same way (zero force, device closed) and is then
    /// resumed on the calling thread.
    pub fn run<F>(&mut self, tick: F) -> Result<(), DeviceError>
    where
        F: FnMut(Result<Reading, DeviceError>, u64) -> ServoAction,
    {
        if self.closed {
            return Err(DeviceError {
                code: ERR_CLOSED,
                name: error_name(ERR_CLOSED),
                detail: "the device was closed by an earlier run; open it again".into(),
            });
        }
        let api = self.api;
        let flags = ServoFlags::default();
        let mut ctx = ServoCtx {
            tick,
            flags: &flags,
            api,
            hhd: self.hhd,
            max_force_n: self.info.nominal_max_force_n,
            calibration_style: self.calibration_style,
            inkwell: self.inkwell,
            needs_calibration: !self.info.calibrated,
            detail: String::with_capacity(SERVO_DETAIL_CAP),
            failure: None,
            panic: None,
        };

        // SOUNDNESS of handing `ctx` (and the !Send closure in it) to the servo thread as a raw
        // pointer: `ctx` lives on this stack frame until after hdStopScheduler has returned, and
        // while the scheduler runs this thread touches nothing but the atomics in `flags` (a
        // separate object, so no &mut aliases them) - it sleeps and polls. So the closure's state
        // is used by one thread at a time: the servo thread from the first callback until
        // hdStopScheduler (which joins it) returns, then this thread again; the scheduler's
        // start/stop synchronisation orders those uses. This is a scoped hand-over, like
        // std::thread::scope with exclusive access. The one thing it does not cover: state that
        // depends on thread identity (thread-locals) would see the servo thread's.
        let ctx_ptr: *mut ServoCtx<'_, F> = &mut ctx;
        // SAFETY: `servo_callback::<F>` is given exactly a `*mut ServoCtx<F>`, valid as argued.
        let handle = unsafe { (api.schedule_asynchronous)(servo_callback::<F>, ctx_ptr.cast(), HD_MAX_SCHEDULER_PRIORITY) };
        if let Some(e) = api.error("hdScheduleAsynchronous") {
            // The callback never ran: report on this thread.
            let now = shm_types::now_ns();
            let _ = (ctx.tick)(Err(e.clone()), now);
            self.close();
            return Err(e);
        }
        // Errors after this point are read on the thread that caused them: the servo callback
        // pops its own, and this thread only after hdStopScheduler (the error stack may be
        // shared between threads).
        // SAFETY: no arguments.
        unsafe { (api.start_scheduler)() };

        let mut stalled = false;
        let mut last_ticks = 0;
        let mut last_progress = Instant::now();
        loop {
            std::thread::sleep(POLL);
            if flags.finished.load(Ordering::Acquire) {
                break;
            }
            if shm_types::process::stop_requested() {
                flags.stop.store(true, Ordering::Release);
                let t = Instant::now();
                while !flags.finished.load(Ordering::Acquire) && t.elapsed() < STOP_GRACE {
                    std::thread::sleep(Duration::from_millis(1));
                }
                break;
            }
            let ticks = flags.ticks.load(Ordering::Relaxed);
            if ticks != last_ticks {
                last_ticks = ticks;
                last_progress = Instant::now();
            } else if last_progress.elapsed() > STALL_TIMEOUT {
                stalled = true;
                flags.stop.store(true, Ordering::Release);
                break;
            }
            if flags.calibrated.swap(false, Ordering::AcqRel) {
                tracing::info!("device calibration updated during the servo loop");
                self.info.calibrated = true;
            }
        }
        if flags.calibrated.swap(false, Ordering::AcqRel) {
            self.info.calibrated = true;
        }

        // SAFETY: no arguments. When this returns the servo thread no longer runs our callback.
        unsafe { (api.stop_scheduler)() };
        let finished = flags.finished.load(Ordering::Acquire);
        let still_scheduled = !finished
            && api.wait_for_completion.is_none_or(|w| {
                // SAFETY: a handle hdScheduleAsynchronous returned; HD_WAIT_CHECK_STATUS = 0.
                unsafe { w(handle, 0) != 0 }
            });
        if still_scheduled {
            // SAFETY: as above.
            unsafe { (api.unschedule)(handle) };
        }
        // From here on `ctx` is this thread's again.
        let mut result = match ctx.failure {
            Some((info, context)) => {
                let mut detail = format!("{context}: {}", api.explain(info));
                if let Some(more) = api.error("errors that followed") {
                    let _ = write!(detail, "; {}", more.detail);
                }
                Err(DeviceError { code: info.error_code, name: error_name(info.error_code), detail })
            }
            None => Ok(()),
        };
        if stalled && ctx.panic.is_none() {
            let mut e = api.error("the servo callback stopped being called").unwrap_or_else(|| DeviceError {
                code: ERR_STALLED,
                name: error_name(ERR_STALLED),
                detail: String::new(),
            });
            let _ = write!(
                e.detail,
                "{}no servo tick for {} ms after {last_ticks} ticks (scheduler not started, or hung)",
                if e.detail.is_empty() { "" } else { "; " },
                STALL_TIMEOUT.as_millis()
            );
            let now = shm_types::now_ns();
            if let Err(p) = catch_unwind(AssertUnwindSafe(|| (ctx.tick)(Err(e.clone()), now))) {
                ctx.panic = Some(p);
            }
            result = Err(e);
        }
        if let Some(e) = api.error("after the servo loop") {
            tracing::debug!("OpenHaptics errors after the servo loop: {e}");
        }
        self.close();
        if let Some(p) = ctx.panic.take() {
            resume_unwind(p);
        }
        result
    }

    /// hdDisable(HD_FORCE_OUTPUT), hdDisableDevice. Idempotent.
    fn close(&mut self) {
        if self.closed {
            return;
        }
        self.closed = true;
        let api = self.api;
        // SAFETY: `run` stopped the scheduler (or it was never started); our handle.
        unsafe {
            (api.make_current_device)(self.hhd);
            (api.disable)(HD_FORCE_OUTPUT);
            (api.disable_device)(self.hhd);
        }
        if let Some(e) = api.error("closing the device") {
            tracing::debug!("{e}");
        }
    }
}

impl Drop for HdDevice {
    fn drop(&mut self) {
        self.close();
    }
}

/// open, read the device's information, close.
pub fn probe(library: Option<&Path>, device_name: Option<&str>) -> Result<DeviceInfo, DeviceError> {
    let dev = HdDevice::open(library, device_name)?;
    Ok(dev.info())
    // dropping `dev` disables the device
}

impl HapticDevice for HdDevice {
    fn info(&self) -> DeviceInfo {
        self.info.clone()
    }

    /// The device's servo thread is the clock: each callback is one tick, due one servo period
    /// (HD_UPDATE_RATE) after the last.
    fn control(&mut self, tick: &mut dyn FnMut(&ServoTick) -> ServoAction) -> Result<(), DeviceError> {
        let rate = if self.info.update_rate_hz > 0.0 { self.info.update_rate_hz } else { 1000.0 };
        let period = (1e9 / rate) as u64;
        let mut last = None;
        self.run(|reading, now| {
            let deadline = last.map_or(now, |t: u64| t + period);
            last = Some(now);
            tick(&ServoTick { now_ns: now, deadline_ns: deadline, reading })
        })
    }
}

#[cfg(test)]
mod tests;
