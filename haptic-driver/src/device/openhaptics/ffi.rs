//! The HDAPI as this backend sees it: the header values, the entry points resolved from the
//! loaded library, its error codes and names, and where the library is looked for.

use super::{DeviceError, MAX_DRAIN};
use std::ffi::{c_char, c_double, c_int, c_uint, c_ulong, c_ushort, c_void, CStr};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The values of the public OpenHaptics headers (`hdDefines.h`, `hdScheduler.h`, HDAPI 3.x).
#[allow(dead_code)] // a header transcription: not every value is used
pub mod hd {
    pub const HD_SUCCESS: u32 = 0x0000;
    pub const HD_INVALID_ENUM: u32 = 0x0100;
    pub const HD_INVALID_VALUE: u32 = 0x0101;
    pub const HD_INVALID_OPERATION: u32 = 0x0102;
    pub const HD_INVALID_INPUT_TYPE: u32 = 0x0103;
    pub const HD_BAD_HANDLE: u32 = 0x0104;
    pub const HD_WARM_MOTORS: u32 = 0x0200;
    pub const HD_EXCEEDED_MAX_FORCE: u32 = 0x0201;
    pub const HD_EXCEEDED_MAX_FORCE_IMPULSE: u32 = 0x0202;
    pub const HD_EXCEEDED_MAX_VELOCITY: u32 = 0x0203;
    pub const HD_FORCE_ERROR: u32 = 0x0204;
    pub const HD_DEVICE_FAULT: u32 = 0x0300;
    pub const HD_DEVICE_ALREADY_INITIATED: u32 = 0x0301;
    pub const HD_COMM_ERROR: u32 = 0x0302;
    pub const HD_COMM_CONFIG_ERROR: u32 = 0x0303;
    pub const HD_TIMER_ERROR: u32 = 0x0304;
    pub const HD_ILLEGAL_BEGIN: u32 = 0x0400;
    pub const HD_ILLEGAL_END: u32 = 0x0401;
    pub const HD_FRAME_ERROR: u32 = 0x0402;
    pub const HD_INVALID_PRIORITY: u32 = 0x0500;
    pub const HD_SCHEDULER_FULL: u32 = 0x0501;
    pub const HD_INVALID_LICENSE: u32 = 0x0600;

    pub const HD_CURRENT_BUTTONS: u32 = 0x2000;
    /// HDboolean: 0 while the stylus rests in the inkwell, 1 out of it (public drivers agree;
    /// the API reference does not say)
    pub const HD_CURRENT_INKWELL_SWITCH: u32 = 0x2002;
    pub const HD_CURRENT_POSITION: u32 = 0x2050;
    pub const HD_CURRENT_JOINT_ANGLES: u32 = 0x2100;
    pub const HD_CURRENT_GIMBAL_ANGLES: u32 = 0x2150;
    pub const HD_DEVICE_MODEL_TYPE: u32 = 0x2501;
    pub const HD_DEVICE_DRIVER_VERSION: u32 = 0x2502;
    pub const HD_DEVICE_VENDOR: u32 = 0x2503;
    pub const HD_DEVICE_SERIAL_NUMBER: u32 = 0x2504;
    pub const HD_USABLE_WORKSPACE_DIMENSIONS: u32 = 0x2551;
    pub const HD_CALIBRATION_STYLE: u32 = 0x2555;
    pub const HD_UPDATE_RATE: u32 = 0x2600;
    pub const HD_NOMINAL_MAX_FORCE: u32 = 0x2603;
    pub const HD_NOMINAL_MAX_CONTINUOUS_FORCE: u32 = 0x2604;
    pub const HD_CURRENT_FORCE: u32 = 0x2700;
    pub const HD_FORCE_OUTPUT: u32 = 0x4000;

    pub const HD_MAX_SCHEDULER_PRIORITY: u16 = u16::MAX;
    pub const HD_CALIBRATION_OK: u32 = 0x5000;
    pub const HD_CALIBRATION_NEEDS_UPDATE: u32 = 0x5001;
    pub const HD_CALIBRATION_NEEDS_MANUAL_INPUT: u32 = 0x5002;
    pub const HD_CALIBRATION_ENCODER_RESET: u32 = 1 << 0;
    pub const HD_CALIBRATION_AUTO: u32 = 1 << 1;
    pub const HD_CALIBRATION_INKWELL: u32 = 1 << 2;
    pub const HD_INVALID_HANDLE: u32 = 0xFFFF_FFFF;
    pub const HD_CALLBACK_DONE: u32 = 0;
    pub const HD_CALLBACK_CONTINUE: u32 = 1;
}
use hd::*;

// Errors of this backend that are not HD error codes (outside HDAPI's 16-bit range).
pub const ERR_LIBRARY: u32 = 0x1_0001;
pub const ERR_SYMBOL: u32 = 0x1_0002;
pub const ERR_CLOSED: u32 = 0x1_0003;
/// the servo callback stopped being called (scheduler not started, or hung)
pub const ERR_STALLED: u32 = 0x1_0004;

/// The name of an HD error code, as in `hdDefines.h` (and of this backend's own codes).
pub fn error_name(code: u32) -> &'static str {
    match code {
        HD_SUCCESS => "HD_SUCCESS",
        HD_INVALID_ENUM => "HD_INVALID_ENUM",
        HD_INVALID_VALUE => "HD_INVALID_VALUE",
        HD_INVALID_OPERATION => "HD_INVALID_OPERATION",
        HD_INVALID_INPUT_TYPE => "HD_INVALID_INPUT_TYPE",
        HD_BAD_HANDLE => "HD_BAD_HANDLE",
        HD_WARM_MOTORS => "HD_WARM_MOTORS",
        HD_EXCEEDED_MAX_FORCE => "HD_EXCEEDED_MAX_FORCE",
        HD_EXCEEDED_MAX_FORCE_IMPULSE => "HD_EXCEEDED_MAX_FORCE_IMPULSE",
        HD_EXCEEDED_MAX_VELOCITY => "HD_EXCEEDED_MAX_VELOCITY",
        HD_FORCE_ERROR => "HD_FORCE_ERROR",
        HD_DEVICE_FAULT => "HD_DEVICE_FAULT",
        HD_DEVICE_ALREADY_INITIATED => "HD_DEVICE_ALREADY_INITIATED",
        HD_COMM_ERROR => "HD_COMM_ERROR",
        HD_COMM_CONFIG_ERROR => "HD_COMM_CONFIG_ERROR",
        HD_TIMER_ERROR => "HD_TIMER_ERROR",
        HD_ILLEGAL_BEGIN => "HD_ILLEGAL_BEGIN",
        HD_ILLEGAL_END => "HD_ILLEGAL_END",
        HD_FRAME_ERROR => "HD_FRAME_ERROR",
        HD_INVALID_PRIORITY => "HD_INVALID_PRIORITY",
        HD_SCHEDULER_FULL => "HD_SCHEDULER_FULL",
        HD_INVALID_LICENSE => "HD_INVALID_LICENSE",
        ERR_LIBRARY => "LIBHD_LOAD_FAILED",
        ERR_SYMBOL => "LIBHD_SYMBOL_MISSING",
        ERR_CLOSED => "HD_DEVICE_CLOSED",
        ERR_STALLED => "HD_SERVO_STALLED",
        _ => "HD_UNKNOWN_ERROR",
    }
}

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct HdErrorInfo {
    pub(super) error_code: c_uint,
    pub(super) internal_error_code: c_int,
    pub(super) hhd: c_uint,
}

pub(super) type HdCallback = unsafe extern "C" fn(*mut c_void) -> c_uint;

/// The HDAPI entry points we use, copied out of the loaded library (which outlives them: it is
/// opened RTLD_NODELETE and kept in [`HdDevice`]).
#[derive(Clone, Copy)]
pub(super) struct Api {
    pub(super) init_device: unsafe extern "C" fn(*const c_char) -> c_uint,
    pub(super) disable_device: unsafe extern "C" fn(c_uint),
    pub(super) make_current_device: unsafe extern "C" fn(c_uint),
    pub(super) begin_frame: unsafe extern "C" fn(c_uint),
    pub(super) end_frame: unsafe extern "C" fn(c_uint),
    pub(super) enable: unsafe extern "C" fn(c_uint),
    pub(super) disable: unsafe extern "C" fn(c_uint),
    pub(super) get_doublev: unsafe extern "C" fn(c_uint, *mut c_double),
    pub(super) get_integerv: unsafe extern "C" fn(c_uint, *mut c_int),
    /// optional: `hdGetBooleanv` (HDboolean is an unsigned char)
    pub(super) get_booleanv: Option<unsafe extern "C" fn(c_uint, *mut u8)>,
    pub(super) set_doublev: unsafe extern "C" fn(c_uint, *const c_double),
    pub(super) get_string: unsafe extern "C" fn(c_uint) -> *const c_char,
    pub(super) get_error: unsafe extern "C" fn() -> HdErrorInfo,
    pub(super) get_error_string: unsafe extern "C" fn(c_uint) -> *const c_char,
    pub(super) check_calibration: unsafe extern "C" fn() -> c_uint,
    pub(super) update_calibration: unsafe extern "C" fn(c_uint),
    pub(super) start_scheduler: unsafe extern "C" fn(),
    pub(super) stop_scheduler: unsafe extern "C" fn(),
    pub(super) schedule_asynchronous: unsafe extern "C" fn(HdCallback, *mut c_void, c_ushort) -> c_ulong,
    pub(super) unschedule: unsafe extern "C" fn(c_ulong),
    /// optional: `hdWaitForCompletion(handle, HD_WAIT_CHECK_STATUS)`
    pub(super) wait_for_completion: Option<unsafe extern "C" fn(c_ulong, c_uint) -> u8>,
}

impl Api {
    pub(super) fn resolve(lib: &libloading::Library, path: &Path) -> Result<Api, DeviceError> {
        fn sym<T: Copy>(lib: &libloading::Library, path: &Path, name: &str) -> Result<T, DeviceError> {
            let cname = format!("{name}\0");
            // SAFETY: T is the C prototype of `name` in the OpenHaptics headers.
            unsafe { lib.get::<T>(cname.as_bytes()) }.map(|s| *s).map_err(|e| DeviceError {
                code: ERR_SYMBOL,
                name: error_name(ERR_SYMBOL),
                detail: format!("{} has no `{name}` ({e}): not an OpenHaptics HD library", path.display()),
            })
        }
        Ok(Api {
            init_device: sym(lib, path, "hdInitDevice")?,
            disable_device: sym(lib, path, "hdDisableDevice")?,
            make_current_device: sym(lib, path, "hdMakeCurrentDevice")?,
            begin_frame: sym(lib, path, "hdBeginFrame")?,
            end_frame: sym(lib, path, "hdEndFrame")?,
            enable: sym(lib, path, "hdEnable")?,
            disable: sym(lib, path, "hdDisable")?,
            get_doublev: sym(lib, path, "hdGetDoublev")?,
            get_integerv: sym(lib, path, "hdGetIntegerv")?,
            get_booleanv: sym(lib, path, "hdGetBooleanv").ok(),
            set_doublev: sym(lib, path, "hdSetDoublev")?,
            get_string: sym(lib, path, "hdGetString")?,
            get_error: sym(lib, path, "hdGetError")?,
            get_error_string: sym(lib, path, "hdGetErrorString")?,
            check_calibration: sym(lib, path, "hdCheckCalibration")?,
            update_calibration: sym(lib, path, "hdUpdateCalibration")?,
            start_scheduler: sym(lib, path, "hdStartScheduler")?,
            stop_scheduler: sym(lib, path, "hdStopScheduler")?,
            schedule_asynchronous: sym(lib, path, "hdScheduleAsynchronous")?,
            unschedule: sym(lib, path, "hdUnschedule")?,
            wait_for_completion: sym(lib, path, "hdWaitForCompletion").ok(),
        })
    }

    pub(super) fn pop_error(&self) -> Option<HdErrorInfo> {
        // SAFETY: hdGetError takes no arguments and returns HDErrorInfo by value.
        let e = unsafe { (self.get_error)() };
        (e.error_code != HD_SUCCESS).then_some(e)
    }

    /// All pending errors, most recent first (the HD error stack's order).
    pub(super) fn drain(&self) -> Vec<HdErrorInfo> {
        let mut v = Vec::new();
        while v.len() < MAX_DRAIN {
            match self.pop_error() {
                Some(e) => v.push(e),
                None => break,
            }
        }
        v
    }

    /// `hdGetErrorString`, or "" when the library has none. Does not allocate.
    pub(super) fn describe(&self, code: u32) -> &'static str {
        // SAFETY: hdGetErrorString returns NULL or a static NUL-terminated string.
        let p = unsafe { (self.get_error_string)(code) };
        if p.is_null() {
            return "";
        }
        // SAFETY: checked non-NULL; static per the HDAPI docs.
        std::str::from_utf8(unsafe { CStr::from_ptr(p) }.to_bytes()).unwrap_or("")
    }

    /// The pending errors as one DeviceError (the most recent decides the code), or None.
    pub(super) fn error(&self, context: &str) -> Option<DeviceError> {
        let errs = self.drain();
        let first = *errs.first()?;
        let mut detail = format!("{context}: {}", self.explain(first));
        for e in &errs[1..] {
            let _ = write!(detail, "; earlier: {} (0x{:04x}), {}", error_name(e.error_code), e.error_code, self.explain(*e));
        }
        Some(DeviceError { code: first.error_code, name: error_name(first.error_code), detail })
    }

    pub(super) fn explain(&self, e: HdErrorInfo) -> String {
        let mut s = String::new();
        write_explanation(&mut s, self.describe(e.error_code), e);
        s
    }

    pub(super) fn string(&self, pname: u32) -> String {
        // SAFETY: hdGetString returns NULL or a NUL-terminated string owned by the library.
        let p = unsafe { (self.get_string)(pname) };
        if p.is_null() {
            return String::new();
        }
        // SAFETY: checked non-NULL.
        unsafe { CStr::from_ptr(p) }.to_string_lossy().trim().to_string()
    }

    pub(super) fn doubles<const N: usize>(&self, pname: u32) -> [f64; N] {
        // NaN marks values the library did not write.
        let mut v = [f64::NAN; N];
        // SAFETY: `v` has room for the N values this parameter has.
        unsafe { (self.get_doublev)(pname, v.as_mut_ptr()) };
        v
    }

    pub(super) fn integer(&self, pname: u32) -> i32 {
        // room for 4 in case a library writes more than one value
        let mut v = [0 as c_int; 4];
        // SAFETY: as above.
        unsafe { (self.get_integerv)(pname, v.as_mut_ptr()) };
        v[0]
    }
}

/// "<description> (internal error code N, device handle H)", bounded by the writer.
pub(super) fn write_explanation(w: &mut impl std::fmt::Write, description: &str, e: HdErrorInfo) {
    let desc = if description.is_empty() { "no description" } else { description };
    let _ = write!(w, "{desc} (internal error code {}, device handle 0x{:x})", e.internal_error_code, e.hhd);
}

pub(super) fn lib_error(detail: String) -> DeviceError {
    DeviceError { code: ERR_LIBRARY, name: error_name(ERR_LIBRARY), detail }
}

/// Where to look for libHD, in order (see the module docs). With `explicit`, only that.
pub fn library_candidates(explicit: Option<&Path>) -> Vec<PathBuf> {
    if let Some(p) = explicit {
        return vec![p.to_path_buf()];
    }
    let mut v = vec![PathBuf::from("libHD.so")];
    let mut dirs: Vec<PathBuf> = ["/usr/lib", "/usr/lib64", "/usr/local/lib", "/usr/lib/x86_64-linux-gnu"].iter().map(PathBuf::from).collect();
    for edition in ["/opt/OpenHaptics/Developer", "/opt/OpenHaptics/Academic"] {
        let mut versions: Vec<PathBuf> = std::fs::read_dir(edition).into_iter().flatten().flatten().map(|e| e.path()).filter(|p| p.is_dir()).collect();
        versions.sort();
        versions.reverse(); // newest version first
        for ver in versions {
            dirs.push(ver.join("lib"));
            dirs.push(ver.join("lib64"));
        }
    }
    for d in dirs {
        let plain = d.join("libHD.so");
        if plain.exists() {
            v.push(plain);
        }
        let mut versioned: Vec<PathBuf> = std::fs::read_dir(&d)
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("libHD.so.")))
            .collect();
        versioned.sort();
        versioned.reverse();
        v.extend(versioned);
    }
    v
}

pub(super) fn load(explicit: Option<&Path>) -> Result<(libloading::Library, PathBuf), DeviceError> {
    let mut tried = Vec::new();
    for path in library_candidates(explicit) {
        // RTLD_NODELETE: libHD keeps global state and threads of its own; it must never be
        // unmapped under them, so a probe followed by a run, or a late drop, cannot unload it.
        // SAFETY: loading a library runs its initialisers; libHD's are the vendor's.
        let r = unsafe { libloading::os::unix::Library::open(Some(&path), libloading::os::unix::RTLD_NOW | libc::RTLD_NODELETE) };
        match r {
            Ok(lib) => return Ok((lib.into(), path)),
            Err(e) => tried.push(format!("{}: {e}", path.display())),
        }
    }
    let hint = if explicit.is_some() {
        "check the path given by --hd-library / haptic.hd_library"
    } else {
        "install OpenHaptics for Linux (with the Geomagic Touch / PHANTOM device driver), or give its \
         libHD.so with --hd-library PATH / haptic.hd_library (or put its directory on LD_LIBRARY_PATH)"
    };
    Err(lib_error(format!("cannot load the OpenHaptics library ({hint}); tried: {}", tried.join("; "))))
}

/// What to check when hdInitDevice fails, by code.
pub(super) fn init_hint(code: u32) -> &'static str {
    match code {
        HD_DEVICE_ALREADY_INITIATED => {
            "the device is already in use: stop the other program holding it (another haptic-driver, \
             Touch_Diagnostic / PHANToMTest, a ROS omni node)"
        }
        HD_INVALID_LICENSE => {
            "the OpenHaptics licence is missing or invalid for this installation (developer/academic \
             edition, or a deployment licence)"
        }
        _ => {
            "check: the device name (haptic.device_name; empty = the default device, otherwise a name \
             configured in Touch_Setup / PHANToM Configuration, e.g. \"Default Device\"); that the device \
             is plugged in and powered (LED), and seen by the OS (lsusb / the FireWire bus); permissions on \
             its device node (/dev/ttyACM* for the USB Geomagic Touch, /dev/fw* for the FireWire Phantom \
             Omni: add the user to its group or install a udev rule); the driver configuration (run \
             Touch_Setup / PHANToM Configuration once; GTDD_HOME for the Touch driver); and the \
             OpenHaptics installation and licence"
        }
    }
}
