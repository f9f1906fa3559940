//! Fixed-layout samples exchanged by the three teleoperation processes over iceoryx2, the
//! service names they travel on, and what every process shares besides: config errors and
//! `[ipc]`, the monotonic clock, process plumbing (signals, logging, exit codes, systemd), the
//! off-thread hand-over of the real-time loops, the device facts more than one process reads,
//! and the counting allocator the allocation tests use.
//!
//! Every sample is `#[repr(C)]`, pointer-free, f64 in SI units, and starts with the same
//! header: a sequence number, a CLOCK_MONOTONIC timestamp in ns and a status word. The
//! `type_name` carries a version: a layout change bumps it, and a process built against the
//! old layout then fails to open the service (iceoryx2 reports incompatible types) instead of
//! misreading bytes.

use iceoryx2::prelude::ZeroCopySend;

pub mod alloc_count;
mod config;
pub mod devices;
pub mod geom;
pub mod ipc;
pub mod notify;
pub mod offthread;
pub mod process;
pub mod recorded;
pub mod rng;
pub mod rt;
mod services;
mod validity;

pub use config::{finite, ordered, positive, within, ConfigError, IpcConfig, KNOWN_SECTIONS};
pub use services::{ServiceNames, LATEST_VALUE_BUFFER, MAX_NODES, MAX_PUBLISHERS, MAX_SUBSCRIBERS};
pub use validity::{check_stamp, Invalid};

/// CLOCK_MONOTONIC in ns: the time base of every sample timestamp (same clock in all processes).
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime only writes the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until the absolute CLOCK_MONOTONIC time `t_ns` (the clock of [`now_ns`]), so a
/// periodic loop does not drift; a signal ends the sleep early (the caller checks its stop flag
/// and its deadline).
pub fn sleep_until(t_ns: u64) {
    let ts = libc::timespec { tv_sec: (t_ns / 1_000_000_000) as libc::time_t, tv_nsec: (t_ns % 1_000_000_000) as libc::c_long };
    // SAFETY: the timespec is valid; a null remainder is allowed with TIMER_ABSTIME.
    unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
}

/// The switching coefficients ξ of SPEC section 3, carried with every command so a receiver
/// and a recording know which blend produced it.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[repr(C)]
#[type_name("teleop_Xi_v1")]
pub struct Xi {
    /// base forward-velocity gain (1 = navigation)
    pub xi_v: f64,
    /// base turn-rate gain
    pub xi_omega: f64,
    /// arm joint-1 gain, 1 − ξ_ω
    pub xi_theta: f64,
    /// arm reach gain, 1 − ξ_v
    pub xi_r: f64,
    /// arm height gain and arm-force weight (1 = manipulation)
    pub xi_h: f64,
}

/// Stylus device status word.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum DeviceStatus {
    Starting = 0,
    Ok = 1,
    /// device reported an error; forces are zero
    Fault = 2,
    Stopping = 3,
}

/// State of the mapping process, carried in every sample it sends and in its logs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum MapperStatus {
    /// no stylus sample seen yet
    Starting = 0,
    Running = 1,
    /// stylus silent or invalid for longer than its deadline: hold the robot, zero force
    StylusStale = 2,
    /// robot feedback silent: no driving blind, no robot-derived force
    RobotStale = 3,
    /// blending back from a hold to live references
    Resuming = 4,
    Fault = 5,
    /// shutting down: the last samples command a safe state
    Stopping = 6,
    /// the stylus is live but not engaged (no hand, docked, clutched, or not yet through
    /// neutral: [`Engagement`]): hold the robot, zero force
    Disengaged = 7,
    /// the robot's feedback is back after a lost link (silent for `lost_link_ms`): held, zero
    /// force, until the stylus passes through neutral
    AwaitNeutral = 8,
}

impl MapperStatus {
    pub const ALL: [MapperStatus; 9] = [
        MapperStatus::Starting,
        MapperStatus::Running,
        MapperStatus::StylusStale,
        MapperStatus::RobotStale,
        MapperStatus::Resuming,
        MapperStatus::Fault,
        MapperStatus::Stopping,
        MapperStatus::Disengaged,
        MapperStatus::AwaitNeutral,
    ];

    pub fn from_u32(v: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|s| *s as u32 == v)
    }

    pub fn name(self) -> &'static str {
        match self {
            MapperStatus::Starting => "starting",
            MapperStatus::Running => "running",
            MapperStatus::StylusStale => "stylus_stale",
            MapperStatus::RobotStale => "robot_stale",
            MapperStatus::Resuming => "resuming",
            MapperStatus::Fault => "fault",
            MapperStatus::Stopping => "stopping",
            MapperStatus::Disengaged => "disengaged",
            MapperStatus::AwaitNeutral => "await_neutral",
        }
    }

    /// The name of a status word as carried in a sample ("unknown" if it is none).
    pub fn name_of(v: u32) -> &'static str {
        Self::from_u32(v).map(Self::name).unwrap_or("unknown")
    }
}

/// Whether a hand holds the stylus and the robot may follow it, as the haptic driver decides
/// (`haptic_driver::engage`). The robot moves only while `Engaged`; every other state holds it
/// (zero base command, the arm where it is, no force).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Engagement {
    /// no hand on the stylus: it was let go, or a configured deadman is not held (the zero of
    /// a sample, so a zeroed sample never moves the robot)
    Released = 0,
    /// the stylus rests in its inkwell
    Docked = 1,
    /// a hand holds the stylus, which has not passed through neutral since it was taken up
    AwaitNeutral = 2,
    /// the robot follows the stylus
    Engaged = 3,
    /// the clutch is held: the stylus moves without moving the robot (indexing)
    Clutched = 4,
    /// the stylus moved as if let go: the robot holds and the force is off for a few tens of
    /// ms while the presence detector checks (then `Released`, or back to `Engaged`)
    Checking = 5,
}

impl Engagement {
    pub const ALL: [Engagement; 6] =
        [Engagement::Released, Engagement::Docked, Engagement::AwaitNeutral, Engagement::Engaged, Engagement::Clutched, Engagement::Checking];

    pub fn from_u32(v: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|s| *s as u32 == v)
    }

    pub fn name(self) -> &'static str {
        match self {
            Engagement::Released => "released",
            Engagement::Docked => "docked",
            Engagement::AwaitNeutral => "await_neutral",
            Engagement::Engaged => "engaged",
            Engagement::Clutched => "clutched",
            Engagement::Checking => "checking",
        }
    }

    /// The name of an engagement word as carried in a sample ("unknown" if it is none).
    pub fn name_of(v: u32) -> &'static str {
        Self::from_u32(v).map(Self::name).unwrap_or("unknown")
    }
}

/// Operating mode of a robot command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Mode {
    /// hold: zero base velocity, arm holds its last target
    Hold = 0,
    /// manual switching: stylus drives the base
    Navigation = 1,
    /// manual switching: stylus drives the arm
    Manipulation = 2,
    /// automatic switching: ξ blends base and arm (Eqs. 8–9; case S3 without a known target)
    Blended = 3,
    /// reach-aware switching (case S3): ξ blends by the target's reach margin
    ReachAware = 4,
}

/// Robot driver status bits.
pub mod driver_status {
    pub const CONNECTED: u32 = 1 << 0;
    /// no fresh robot command within the deadman time: base commanded to zero
    pub const DEADMAN: u32 = 1 << 1;
    /// one of the sensor inputs (laser, joints, odometry) is older than its deadline
    pub const SENSORS_STALE: u32 = 1 << 2;
    pub const FAULT: u32 = 1 << 3;
    /// the backend is the built-in simulator
    pub const SIMULATED: u32 = 1 << 4;
    /// the IK target was unreachable and clamped to the reachable boundary
    pub const IK_CLAMPED: u32 = 1 << 5;
    pub const GRIPPER_HOLDING: u32 = 1 << 6;
    /// a guard node on the robot's computer relays the base command (and stops the base when
    /// the command goes stale)
    pub const GUARDED: u32 = 1 << 7;
    /// `reach_margin` holds the current target's margin (a target is known)
    pub const REACH_KNOWN: u32 = 1 << 8;
    /// `contact_surface` holds a contact model (the fingertip presses on a surface it knows)
    pub const CONTACT_MODEL: u32 = 1 << 9;
    pub const ALL: u32 = (1 << 10) - 1;
}

/// Stylus buttons (OpenHaptics bit 0 and bit 1).
pub mod buttons {
    pub const FIRST: u32 = 1 << 0;
    pub const SECOND: u32 = 1 << 1;
    pub const ALL: u32 = FIRST | SECOND;
}

/// haptic-driver → teleopd, every device tick (1 kHz).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[repr(C)]
#[type_name("teleop_StylusState_v2")]
pub struct StylusState {
    pub seq: u64,
    pub stamp_ns: u64,
    /// [`DeviceStatus`]
    pub status: u32,
    /// debounced [`buttons`], less any the engagement takes (a deadman or clutch button)
    pub buttons: u32,
    /// [`Engagement`]
    pub engagement: u32,
    #[serde(skip)]
    pub _reserved: u32,
    /// the six Omni joint angles in the paper's convention (θ3 relative to link 2), rad
    pub joints: [f64; 6],
    /// stylus position from the neutral point: x away from the operator, y left, z up, m
    pub p_m: [f64; 3],
    /// Q_m = (θ1 rad, r_m m, h_m m), Eq. (1)
    pub q_m: [f64; 3],
}

/// teleopd → haptic-driver, answering one stylus sample.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[repr(C)]
#[type_name("teleop_ForceCommand_v2")]
pub struct ForceCommand {
    pub seq: u64,
    pub stamp_ns: u64,
    /// [`MapperStatus`]
    pub status: u32,
    #[serde(skip)]
    pub _reserved: u32,
    /// the stylus sequence number this force answers
    pub stylus_seq: u64,
    /// F_e in the stylus frame (x away from the operator, y left, z up), N, already bounded
    pub f_e: [f64; 3],
    pub xi: Xi,
    /// the share of `f_e` that is the measured contact force (ξ_h·f_tou through the mapping),
    /// N: the haptic driver's passivity controller watches this part; the rest of `f_e` is the
    /// paper's conservative virtual forces
    pub f_contact: [f64; 3],
}

/// teleopd → robot-proxy.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[repr(C)]
#[type_name("teleop_RobotCommand_v2")]
pub struct RobotCommand {
    pub seq: u64,
    pub stamp_ns: u64,
    /// [`MapperStatus`]
    pub status: u32,
    /// [`Mode`]
    pub mode: u32,
    pub stylus_seq: u64,
    /// η = (v forward m/s, ω rad/s), Eq. (10)
    pub eta: [f64; 2],
    /// Q_s = (θ1 rad, r m, h m), Eq. (11); robot-proxy turns it into joint targets (its IK)
    pub q_s: [f64; 3],
    /// gripper finger opening, m per finger
    pub gripper: f64,
    pub xi: Xi,
}

/// robot-proxy → teleopd, at the driver rate.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[repr(C)]
#[type_name("teleop_RobotFeedback_v3")]
pub struct RobotFeedback {
    pub seq: u64,
    pub stamp_ns: u64,
    /// [`driver_status`] bits
    pub status: u32,
    #[serde(skip)]
    pub _reserved: u32,
    /// sequence number of the last robot command applied
    pub command_seq: u64,
    /// d: distance to the nearest target or obstacle, m
    pub d: f64,
    /// d_bo: base → nearest obstacle, base frame (x forward, y left), m
    pub d_bo: [f64; 2],
    /// d_st: end effector → target, base frame, m
    pub d_st: [f64; 3],
    /// f_tou: measured end-effector contact force, base frame, N
    pub f_tou: [f64; 3],
    /// arm joint angles, kinematic convention, rad
    pub arm_joints: [f64; 5],
    /// gripper finger opening, m
    pub gripper: f64,
    /// base velocity in the base frame (forward m/s, left m/s, yaw rate rad/s)
    pub base_velocity: [f64; 3],
    /// odometry pose (x m, y m, yaw rad) in the odometry frame
    pub odom: [f64; 3],
    /// the target's distance from the arm's reachable set from where the base stands, m: > 0
    /// outside it (the base must still approach), ≤ 0 inside; valid with
    /// [`driver_status::REACH_KNOWN`], else 0
    pub reach_margin: f64,
    /// the contact model (`robot_proxy::contact`): a horizontal surface the fingertip presses on,
    /// as (θ1 rad, r m where it touched, h m at which the contact force is zero, stiffness N/m)
    /// in Q_s's coordinates; valid with [`driver_status::CONTACT_MODEL`], else zeros
    pub contact_surface: [f64; 4],
}

impl RobotFeedback {
    /// Whether the status word has `bit` ([`driver_status`]).
    pub fn has(&self, bit: u32) -> bool {
        self.status & bit == bit
    }
}

/// Simulator ground-truth flags ([`SimTruth::flags`]).
pub mod truth_flags {
    /// the gripper holds the current task step's object
    pub const HOLDING: u32 = 1 << 0;
    /// every task step is done
    pub const COMPLETED: u32 = 1 << 1;
    /// the base touches a wall or obstacle now
    pub const IN_CONTACT: u32 = 1 << 2;
    pub const ALL: u32 = (1 << 3) - 1;
}

/// robot-proxy (simulator backend only) → the simulated operator and the task monitor, at the
/// proxy rate: what a person watching the robot through a camera could see, exactly (no sensor
/// noise), in world coordinates. A real robot has no such channel.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[repr(C)]
#[type_name("teleop_SimTruth_v1")]
pub struct SimTruth {
    pub seq: u64,
    pub stamp_ns: u64,
    /// [`truth_flags`] bits
    pub flags: u32,
    /// current task step (index); equals `steps` once the task is done
    pub stage: u32,
    /// number of task steps in the world
    pub steps: u32,
    /// [`Mode`] of the last robot command applied
    pub command_mode: u32,
    /// how many of `route` are set
    pub route_len: u32,
    /// how old the picture was when it reached this station, µs: set by the link's bridge from
    /// its clock estimate, as a camera feed across a link would show its lag (0: made on this
    /// host, or not known; the field was reserved before, so an older peer sends 0, and a
    /// recording made before it reads back as 0)
    #[serde(default)]
    pub age_us: u32,
    /// simulated time since the simulator started, s
    pub t_sim: f64,
    /// base pose in the world (x m, y m, yaw rad)
    pub pose: [f64; 3],
    /// fingertip in the world, m
    pub ee: [f64; 3],
    /// where the fingertip must go for the current step (world, m): the object's centre until
    /// it is held, then the fingertip position that sets it down on its place; `ee` when done
    pub target: [f64; 3],
    /// the current step's spot on the floor (world x, y, m): the object, then its place
    pub goal_xy: [f64; 2],
    /// true distance from the base footprint to the nearest wall or obstacle, m
    pub clearance: f64,
    /// base contacts with walls or obstacles so far
    pub collisions: u64,
    /// finger opening, m
    pub gripper: f64,
    /// ξ of the last robot command applied
    pub xi: Xi,
    /// the current leg's via points (world x, y, m), as the task describes the way
    pub route: [[f64; 2]; SimTruth::MAX_ROUTE],
}

impl SimTruth {
    /// `age_us` for a picture `age_ns` on the way: at least 1, since 0 says "made here".
    pub fn lag_us(age_ns: u64) -> u32 {
        (age_ns / 1000).clamp(1, u32::MAX as u64) as u32
    }
}

/// robot-proxy → the view and the recorders, once per scan (the laser's rate), with either
/// backend: one scan as `sensor_msgs/LaserScan` describes it, in the laser's frame (mounted on
/// the base at `mount`). Invalid returns (REP 117's ±inf, NaN) travel as 0, so every number is
/// finite; a scanner with more than [`LaserScan::MAX_BEAMS`] beams is decimated by a whole
/// factor (`angle_increment` grows with it).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("teleop_LaserScan_v1")]
pub struct LaserScan {
    pub seq: u64,
    pub stamp_ns: u64,
    /// reserved, 0
    pub status: u32,
    /// how many of `ranges` hold beams
    pub beams: u32,
    /// the laser's pose on the base (forward m, left m, yaw rad), base frame
    pub mount: [f64; 3],
    /// beam i points at `angle_min + i·angle_increment` from the laser's forward axis
    /// (counter-clockwise positive), rad
    pub angle_min: f64,
    pub angle_increment: f64,
    pub range_min: f64,
    pub range_max: f64,
    /// m; 0: no valid return
    pub ranges: [f64; LaserScan::MAX_BEAMS],
}

impl Default for LaserScan {
    fn default() -> Self {
        Self {
            seq: 0,
            stamp_ns: 0,
            status: 0,
            beams: 0,
            mount: [0.0; 3],
            angle_min: 0.0,
            angle_increment: 0.0,
            range_min: 0.0,
            range_max: 0.0,
            ranges: [0.0; LaserScan::MAX_BEAMS],
        }
    }
}

impl LaserScan {
    /// Beams a scan carries at most: a Hokuyo UTM-30LX's 1081 (the youBot's URG-04LX has 682).
    pub const MAX_BEAMS: usize = 1081;

    /// The beams in use.
    pub fn ranges(&self) -> &[f64] {
        &self.ranges[..(self.beams as usize).min(Self::MAX_BEAMS)]
    }

    /// A scan of `ranges` (REP 117 values: non-finite or outside [range_min, range_max] is no
    /// return), every `step`-th beam kept so that at most [`LaserScan::MAX_BEAMS`] remain.
    pub fn from_ranges(
        mount: [f64; 3],
        angle_min: f64,
        angle_increment: f64,
        range_min: f64,
        range_max: f64,
        ranges: impl ExactSizeIterator<Item = f64>,
    ) -> Self {
        let n = ranges.len();
        let step = n.div_ceil(Self::MAX_BEAMS).max(1);
        let mut s = LaserScan { mount, angle_min, angle_increment: angle_increment * step as f64, range_min, range_max, ..Default::default() };
        for (i, r) in ranges.step_by(step).take(Self::MAX_BEAMS).enumerate() {
            s.ranges[i] = if r.is_finite() && r >= range_min && r <= range_max { r } else { 0.0 };
            s.beams = i as u32 + 1;
        }
        s
    }
}

/// robot-proxy (simulator backend only) → the view and the recorders, once a second: the world
/// file the simulator loaded, as TOML text (comment and blank lines left out), so that whoever
/// draws or records the scene draws the world the robot is in.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("teleop_SimWorld_v1")]
pub struct SimWorld {
    pub seq: u64,
    pub stamp_ns: u64,
    /// reserved, 0
    pub status: u32,
    /// bytes of `text` in use
    pub len: u32,
    /// UTF-8 TOML (the format of `robot-proxy/src/sim/world.rs`)
    pub text: [u8; SimWorld::CAPACITY],
}

impl Default for SimWorld {
    fn default() -> Self {
        Self { seq: 0, stamp_ns: 0, status: 0, len: 0, text: [0; SimWorld::CAPACITY] }
    }
}

impl SimWorld {
    pub const CAPACITY: usize = 32 * 1024;

    /// A world file's text without its comment and blank lines; None when even that does not
    /// fit in [`SimWorld::CAPACITY`].
    pub fn of_text(toml: &str) -> Option<Self> {
        let mut w = SimWorld::default();
        let mut n = 0;
        for line in toml.lines().filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#')) {
            let end = n + line.len() + 1;
            if end > Self::CAPACITY {
                return None;
            }
            w.text[n..end - 1].copy_from_slice(line.as_bytes());
            w.text[end - 1] = b'\n';
            n = end;
        }
        w.len = n as u32;
        Some(w)
    }

    /// The text (empty if it is not UTF-8: [`SimWorld::validate`] rejects that).
    pub fn text(&self) -> &str {
        std::str::from_utf8(&self.text[..(self.len as usize).min(Self::CAPACITY)]).unwrap_or("")
    }
}

/// robot-proxy (simulator backend only) → the simulated operator, once a second: the room as a
/// person watching the scene sees it — walls and obstacles (as edges and circles, with the
/// height of their top), the task's objects and places, the robot's footprint. World
/// coordinates, m. [`SimWorld`] carries the file itself (for views and recordings); this is its
/// geometry, so that the operator model needs no world-file parser. A real robot has neither.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("teleop_SimRoom_v1")]
pub struct SimRoom {
    pub seq: u64,
    pub stamp_ns: u64,
    pub _reserved: u32,
    /// how many of `segments`, `circles`, `steps` are set
    pub n_segments: u32,
    pub n_circles: u32,
    pub n_steps: u32,
    /// wall and obstacle-polygon edges: (x0, y0, x1, y1, top height, polygon): walls are tall
    /// and have polygon −1, the edges of one closed obstacle polygon share its index ≥ 0, in
    /// order
    pub segments: [[f64; 6]; SimRoom::MAX_SEGMENTS],
    /// round obstacles: (x, y, radius, top height)
    pub circles: [[f64; 4]; SimRoom::MAX_CIRCLES],
    /// per task step: the object (x, y, top z, size) and its place (x, y, surface z, radius)
    pub objects: [[f64; 4]; SimRoom::MAX_STEPS],
    pub places: [[f64; 4]; SimRoom::MAX_STEPS],
    /// the base footprint (length, width) about its centre, m
    pub footprint: [f64; 2],
    /// the base's pose at the start (x, y, yaw)
    pub start: [f64; 3],
}

impl Default for SimRoom {
    fn default() -> Self {
        Self {
            seq: 0,
            stamp_ns: 0,
            _reserved: 0,
            n_segments: 0,
            n_circles: 0,
            n_steps: 0,
            segments: [[0.0; 6]; SimRoom::MAX_SEGMENTS],
            circles: [[0.0; 4]; SimRoom::MAX_CIRCLES],
            objects: [[0.0; 4]; SimRoom::MAX_STEPS],
            places: [[0.0; 4]; SimRoom::MAX_STEPS],
            footprint: [0.0; 2],
            start: [0.0; 3],
        }
    }
}

impl SimRoom {
    pub const MAX_SEGMENTS: usize = 128;
    pub const MAX_CIRCLES: usize = 32;
    pub const MAX_STEPS: usize = 4;

    pub fn segments(&self) -> &[[f64; 6]] {
        &self.segments[..(self.n_segments as usize).min(Self::MAX_SEGMENTS)]
    }

    pub fn circles(&self) -> &[[f64; 4]] {
        &self.circles[..(self.n_circles as usize).min(Self::MAX_CIRCLES)]
    }
}

/// teleop-link's bridge → the view, twice a second: the link to the other station as this
/// station's bridge sees it (what the person at the view should know of the delay).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[repr(C)]
#[type_name("teleop_LinkStatus_v1")]
pub struct LinkStatus {
    pub seq: u64,
    pub stamp_ns: u64,
    /// 1 while the other station answers its probes
    pub up: u32,
    /// 0 the operator's station, 1 the robot's
    pub side: u32,
    /// the newest probe's round trip, and the smallest of the recent ones (the path without
    /// queues), ms
    pub rtt_ms: f64,
    pub rtt_min_ms: f64,
    /// share of the recent probes (the last 50) not answered, 0..1
    pub loss: f64,
    /// the other station's clock minus this one's, ms
    pub offset_ms: f64,
    /// the pacing's share of the configured rates, 0..1, and the queue this side built, ms
    pub pace_scale: f64,
    pub queue_ms: f64,
    /// samples from the link refused (malformed, stale, too old, …) since the start
    pub refused: u64,
}

impl LinkStatus {
    pub fn validate(&self) -> Result<(), Invalid> {
        for (n, v) in [("rtt_ms", self.rtt_ms), ("rtt_min_ms", self.rtt_min_ms), ("offset_ms", self.offset_ms), ("queue_ms", self.queue_ms)] {
            if !v.is_finite() {
                return Err(Invalid::NonFinite(n));
            }
        }
        for (n, v) in [("loss", self.loss), ("pace_scale", self.pace_scale)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(Invalid::OutOfRange(n));
            }
        }
        if self.up > 1 || self.side > 1 {
            return Err(Invalid::OutOfRange("up/side"));
        }
        Ok(())
    }
}

/// haptic-driver → anyone, once a second: the loop's health.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[repr(C)]
#[type_name("teleop_HapticStats_v4")]
pub struct HapticStats {
    pub seq: u64,
    pub stamp_ns: u64,
    /// 1 when the loop runs with real-time priority
    pub realtime: u32,
    #[serde(skip)]
    pub _reserved: u32,
    pub ticks: u64,
    pub overruns: u64,
    pub period_p50_us: f64,
    pub period_p99_us: f64,
    pub period_max_us: f64,
    pub compute_p50_us: f64,
    pub compute_p99_us: f64,
    pub forces_received: u64,
    pub forces_rejected: u64,
    pub forces_stale: u64,
    pub telemetry_dropped: u64,
    /// how far the stylus reaches from the neutral point along x and y (−x, +x, −y, +y), m, by
    /// the device's kinematic model: what `mapping.switching.x_max`/`y_max` must fit
    pub reach: [f64; 4],
    /// the share of ticks that rendered the force answering their own stylus sample
    pub same_tick_fraction: f64,
    /// how long a tick waited for its answer, µs
    pub answer_wait_p50_us: f64,
    pub answer_wait_p99_us: f64,
    /// the passivity observer at the haptic port (`haptic_driver::passivity`): the energy the
    /// hand has put into the contact channel, net, now and at its lowest, mJ (below 0: the
    /// channel gave energy it never took)
    pub port_energy_mj: f64,
    pub worst_energy_mj: f64,
    /// what the passivity controller took out so far, mJ
    pub dissipated_mj: f64,
    /// the controller's largest damping since the previous stats sample, N·s/m
    pub pc_damping_n_s_per_m: f64,
    /// the controller's lowest contact gain β since the previous stats sample: the share of the
    /// contact force it let through (1: all of it)
    pub contact_gain: f64,
    /// the feel of contact so far (`haptic_driver::feel`): time with ξ_h > 0.5, the share of it
    /// that rang, the share at |F| ≥ 3 N
    pub contact_s: f64,
    pub ringing_share: f64,
    pub strong_share: f64,
}

#[cfg(test)]
mod layout_tests {
    use super::*;
    use std::mem::{align_of, size_of};

    // A failing number here means the shared-memory layout changed: bump the type_name version.
    #[test]
    fn sizes_and_alignments_are_fixed() {
        assert_eq!((size_of::<Xi>(), align_of::<Xi>()), (40, 8));
        assert_eq!((size_of::<StylusState>(), align_of::<StylusState>()), (128, 8));
        assert_eq!((size_of::<ForceCommand>(), align_of::<ForceCommand>()), (120, 8));
        assert_eq!((size_of::<RobotCommand>(), align_of::<RobotCommand>()), (120, 8));
        assert_eq!((size_of::<RobotFeedback>(), align_of::<RobotFeedback>()), (240, 8));
        assert_eq!((size_of::<HapticStats>(), align_of::<HapticStats>()), (232, 8));
        assert_eq!((size_of::<LinkStatus>(), align_of::<LinkStatus>()), (80, 8));
        assert_eq!((size_of::<SimTruth>(), align_of::<SimTruth>()), (264, 8));
        assert_eq!((size_of::<LaserScan>(), align_of::<LaserScan>()), (80 + 8 * LaserScan::MAX_BEAMS, 8));
        assert_eq!(LaserScan::MAX_BEAMS, 1081);
        assert_eq!((size_of::<SimWorld>(), align_of::<SimWorld>()), (24 + SimWorld::CAPACITY, 8));
        assert_eq!((size_of::<SimRoom>(), align_of::<SimRoom>()), (7496, 8));
    }

    #[test]
    fn a_world_travels_without_its_comments() {
        let w = SimWorld::of_text("# a room\nstart = { x = 0.0, y = 0.0 }\n\n  # more\n[[walls]]\npoints = [[0, 0], [1, 0]]\n").unwrap();
        assert_eq!(w.text(), "start = { x = 0.0, y = 0.0 }\n[[walls]]\npoints = [[0, 0], [1, 0]]\n");
        assert_eq!(w.validate(), Ok(()));
        assert!(SimWorld::of_text(&"x = 1\n".repeat(SimWorld::CAPACITY / 6 + 1)).is_none());
        let mut bad = w;
        bad.text[0] = 0xff;
        assert_eq!(bad.validate(), Err(Invalid::OutOfRange("text")));
    }

    #[test]
    fn a_long_scan_is_decimated_and_invalid_returns_are_zero() {
        let ranges: Vec<f64> = (0..2200).map(|i| if i % 2 == 0 { 1.0 } else { f64::INFINITY }).collect();
        let s = LaserScan::from_ranges([0.3, 0.0, 0.0], -2.0, 0.002, 0.02, 5.6, ranges.iter().copied());
        // every third beam: 734 of 2200, the increment three times as wide
        assert_eq!(s.beams, 734);
        assert!((s.angle_increment - 0.006).abs() < 1e-12);
        assert_eq!(s.ranges()[0], 1.0);
        assert_eq!(s.ranges()[1], 0.0, "beam 3 was +inf: no return");
        let s = LaserScan::from_ranges([0.0; 3], 0.0, 0.01, 0.02, 5.6, [0.01, f64::NAN, f64::NEG_INFINITY, 3.0].into_iter());
        assert_eq!(s.ranges(), &[0.0, 0.0, 0.0, 3.0]);
        assert_eq!(s.validate(), Ok(()));
    }

    #[test]
    fn header_is_at_the_same_offset_everywhere() {
        macro_rules! off {
            ($t:ty, $f:ident) => {
                std::mem::offset_of!($t, $f)
            };
        }
        for (seq, stamp, status) in [
            (off!(StylusState, seq), off!(StylusState, stamp_ns), off!(StylusState, status)),
            (off!(ForceCommand, seq), off!(ForceCommand, stamp_ns), off!(ForceCommand, status)),
            (off!(RobotCommand, seq), off!(RobotCommand, stamp_ns), off!(RobotCommand, status)),
            (off!(RobotFeedback, seq), off!(RobotFeedback, stamp_ns), off!(RobotFeedback, status)),
            (off!(SimTruth, seq), off!(SimTruth, stamp_ns), off!(SimTruth, flags)),
            (off!(LaserScan, seq), off!(LaserScan, stamp_ns), off!(LaserScan, status)),
            (off!(SimWorld, seq), off!(SimWorld, stamp_ns), off!(SimWorld, status)),
            (off!(SimRoom, seq), off!(SimRoom, stamp_ns), off!(SimRoom, _reserved)),
        ] {
            assert_eq!((seq, stamp, status), (0, 8, 16));
        }
    }
}
