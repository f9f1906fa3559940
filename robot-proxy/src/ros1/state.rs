//! The newest inputs from the subscriptions and the robot state assembled from them (pure).

use super::*;

/// Newest values from the subscriptions, each with its receive time (CLOCK_MONOTONIC ns, the
/// proxy's clock: header stamps come from the robot's clock and are not compared with ours).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Inputs {
    /// registered with the master, as last checked
    pub registered: bool,
    /// another node holds our name on the master
    pub name_taken: bool,
    /// arm joints, driver convention, and when each was received
    pub arm_driver: [f64; 5],
    pub arm_t: [Option<u64>; 5],
    pub gripper: f64,
    pub odom: [f64; 3],
    pub odom_velocity: BaseTwist,
    pub odom_t: Option<u64>,
    pub scan: Option<ScanNearest>,
    pub scan_t: Option<u64>,
    pub wrench: [f64; 3],
    pub wrench_t: Option<u64>,
    pub target: Option<[f64; 3]>,
    pub target_t: Option<u64>,
    /// the newest guard status said it relays our twist topic, and when it arrived
    pub guard_relaying: bool,
    pub guard_t: Option<u64>,
}

/// Deadlines of [`Ros1Config`] in ns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Deadlines {
    pub scan: u64,
    pub joints: u64,
    pub odom: u64,
    pub wrench: u64,
    /// 0 = never
    pub target: u64,
    /// the guard's status (`robot.guard.status_timeout_ms`)
    pub guard_status: u64,
}

impl Deadlines {
    pub fn from_config(c: &Ros1Config, g: &GuardConfig) -> Self {
        let ns = |ms: f64| (ms * 1e6) as u64;
        Self {
            scan: ns(c.scan_timeout_ms),
            joints: ns(c.joints_timeout_ms),
            odom: ns(c.odom_timeout_ms),
            wrench: ns(c.wrench_timeout_ms),
            target: ns(c.target_timeout_ms),
            guard_status: ns(g.status_timeout_ms),
        }
    }
}

fn fresh(t: Option<u64>, now: u64, deadline: u64) -> bool {
    t.is_some_and(|t| now.saturating_sub(t) <= deadline)
}

fn clamp_norm<const N: usize>(v: [f64; N], max: f64) -> [f64; N] {
    let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if n > max {
        v.map(|x| x * max / n)
    } else {
        v
    }
}

/// The driver state from the newest inputs at `now` (pure; allocation-free).
/// - CONNECTED: registered with the master and all five arm joints fresh;
/// - SENSORS_STALE: joints, odometry or laser older than their deadlines (or never seen);
/// - d_st = target − end effector, the end effector placed on the base by `arm_mount` and
///   [`ee_in_arm_frame`] of the measured joints; 0 without a target or joint states;
/// - d = min(|d_bo|, distance from the footprint to the target's (x, y)), at most the scan's
///   range_max (the simulator's rule); [`RobotFeedback::MAX_DISTANCE`] with neither;
/// - reach_margin and REACH_KNOWN: the fresh target's [`reach_margin`] in the arm frame
///   (`arm_mount`), for case S3; without a target none;
/// - f_tou: the newest fresh wrench's force, else 0; FAULT: another node took our name;
/// - GUARDED: guarded, and the newest guard status is fresh and says it relays our topic.
///
/// Values are bounded as the feedback sample's validation requires, so a wild sensor value
/// cannot get the whole feedback rejected downstream.
pub fn assemble(p: &YouBotParams, cfg: &Ros1Config, dl: &Deadlines, i: &Inputs, now: u64) -> RobotFeedback {
    let joints_seen = i.arm_t.iter().all(|t| t.is_some());
    let joints_fresh = i.arm_t.iter().all(|t| fresh(*t, now, dl.joints));
    let odom_fresh = fresh(i.odom_t, now, dl.odom);
    let scan_fresh = fresh(i.scan_t, now, dl.scan);
    let arm_joints = if joints_seen { from_driver(p, &i.arm_driver).map(|a| a.clamp(-std::f64::consts::TAU, std::f64::consts::TAU)) } else { [0.0; 5] };
    let target = i.target.filter(|_| dl.target == 0 || fresh(i.target_t, now, dl.target));
    let d_st = match (target, joints_seen) {
        (Some(t), true) => {
            let a = ee_in_arm_frame(p, &arm_joints);
            let m = cfg.arm_mount;
            let ee = [m[0] + a[0], m[1] + a[1], m[2] + a[2]];
            [t[0] - ee[0], t[1] - ee[1], t[2] - ee[2]]
        }
        _ => [0.0; 3],
    };
    // the target's reach margin from where the base stands (case S3): the target in the arm frame
    let margin = target.map(|t| {
        let m = cfg.arm_mount;
        reach_margin(p, [t[0] - m[0], t[1] - m[1], t[2] - m[2]])
    });
    let margin = margin.filter(|m| m.is_finite()).map(|m| m.clamp(-RobotFeedback::MAX_DISTANCE, RobotFeedback::MAX_DISTANCE));
    let d_bo = i.scan.and_then(|s| s.d_bo);
    let ceiling = i.scan.map(|s| s.range_max).unwrap_or(RobotFeedback::MAX_DISTANCE);
    let to_target = target.map(|t| point_box_distance([t[0], t[1]], [cfg.footprint[0] / 2.0, cfg.footprint[1] / 2.0]));
    let d = d_bo.map(|v| v[0].hypot(v[1])).into_iter().chain(to_target).fold(ceiling, f64::min);
    let lim = RobotFeedback::MAX_DISTANCE;
    let f_tou = if fresh(i.wrench_t, now, dl.wrench) { clamp_norm(i.wrench, RobotFeedback::MAX_CONTACT_N) } else { [0.0; 3] };
    let v = |x: f64| x.clamp(-5.0, 5.0);
    let bit = |on: bool, b: u32| if on { b } else { 0 };
    RobotFeedback {
        status: bit(i.registered && joints_fresh, driver_status::CONNECTED)
            | bit(!(joints_fresh && odom_fresh && scan_fresh), driver_status::SENSORS_STALE)
            | bit(i.name_taken, driver_status::FAULT)
            | bit(cfg.guarded && i.guard_relaying && fresh(i.guard_t, now, dl.guard_status), driver_status::GUARDED)
            | bit(margin.is_some(), driver_status::REACH_KNOWN),
        reach_margin: margin.unwrap_or(0.0),
        d: d.clamp(0.0, lim),
        d_bo: d_bo.unwrap_or([0.0; 2]).map(|x| x.clamp(-lim, lim)),
        d_st: d_st.map(|x| x.clamp(-lim, lim)),
        f_tou,
        arm_joints,
        gripper: i.gripper.clamp(0.0, RobotCommand::MAX_GRIPPER),
        base_velocity: [v(i.odom_velocity.forward), v(i.odom_velocity.left), v(i.odom_velocity.yaw_rate)],
        odom: [i.odom[0].clamp(-1e4, 1e4), i.odom[1].clamp(-1e4, 1e4), i.odom[2]],
        ..Default::default()
    }
}
