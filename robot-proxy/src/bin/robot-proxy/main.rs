//! robot-proxy: drives the youBot (ROS 1) or the built-in simulator (`run`), the guard node for
//! the youBot's computer (`guard`), evaluators (`eval`).

mod record;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use robot_proxy::config::{Backend, RobotConfig};
use robot_proxy::driver::RobotDriver;
use robot_proxy::proxy::{Proxy, ProxyLimits};
use robot_proxy::ros1::Ros1Driver;
use robot_proxy::sim::driver::{SimDriver, DEFAULT_WORLD};
use robot_proxy::sim::world::World;
use robot_proxy::sim::Simulator;
use serde::Deserialize;
use serde_json::json;
use shm_types::ipc::{send, Inbox, Ipc};
use shm_types::process::{self, exit};
use shm_types::{driver_status, ConfigError, IpcConfig, LaserScan, RobotCommand, RobotFeedback, SimRoom, SimTruth, SimWorld};
use std::path::{Path, PathBuf};

#[derive(Parser)]
#[command(name = "robot-proxy", version, about = "youBot side of the teleoperation stack")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run the proxy until SIGINT/SIGTERM.
    Run {
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long)]
        prefix: Option<String>,
        /// backend, overriding `robot.backend`
        #[arg(long)]
        backend: Option<BackendArg>,
        /// simulator world file, overriding `robot.sim.world`
        #[arg(long)]
        world: Option<PathBuf>,
        /// ROS master URI (http://HOST:PORT) for the ros1 backend, overriding `robot.ros1.master_uri`
        #[arg(long, value_name = "URI")]
        ros_master: Option<String>,
        /// ros1: publish the base twist for the guard node to relay (`robot.ros1.guarded = true`)
        #[arg(long)]
        guarded: bool,
        #[arg(long)]
        seconds: Option<f64>,
        /// write every driver command and the reported state as CSV
        #[arg(long)]
        record: Option<PathBuf>,
        #[arg(long)]
        stats_json: Option<PathBuf>,
        #[arg(long, hide = true)]
        die_with_parent: bool,
    },
    /// Run the guard node on the youBot's computer until SIGINT/SIGTERM: relays a guarded
    /// proxy's twist (`robot.guard.input_topic`) to the driver's cmd_vel within the base limits,
    /// and sends zero when that input goes stale or its publisher leaves the master.
    Guard {
        #[arg(long)]
        config: Option<PathBuf>,
        /// ROS master URI (http://HOST:PORT), overriding `robot.ros1.master_uri`
        #[arg(long, value_name = "URI")]
        ros_master: Option<String>,
        /// write every twist published or dropped as CSV (the guard's own clock)
        #[arg(long)]
        record: Option<PathBuf>,
        #[arg(long)]
        stats_json: Option<PathBuf>,
    },
    /// Evaluate youBot kinematics: JSON lines on stdin, one JSON line per input on stdout.
    Eval {
        what: EvalKind,
        #[arg(long)]
        config: Option<PathBuf>,
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum BackendArg {
    Sim,
    Ros1,
}

#[derive(Clone, Copy, ValueEnum)]
enum EvalKind {
    Fk,
    Ik,
    Wheels,
}

/// The sections of the shared file this process reads.
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
struct FileView {
    ipc: IpcConfig,
    haptic: serde::de::IgnoredAny,
    mapping: serde::de::IgnoredAny,
    operator: serde::de::IgnoredAny,
    link: serde::de::IgnoredAny,
    robot: RobotConfig,
}

fn load(path: Option<&Path>, prefix: Option<&str>) -> Result<(IpcConfig, RobotConfig), ConfigError> {
    let text = process::read_config_text(path)?;
    let mut v: FileView = toml::from_str(&text).map_err(|e| process::toml_error(&text, &e))?;
    if let Some(p) = prefix {
        v.ipc.prefix = p.to_owned();
    }
    v.ipc.validate()?;
    v.robot.validate()?;
    Ok((v.ipc, v.robot))
}

fn main() {
    let cli = Cli::parse();
    process::init_logging("robot-proxy");
    let code = match cli.cmd {
        Cmd::Run { config, prefix, backend, world, ros_master, guarded, seconds, record, stats_json, die_with_parent } => {
            if die_with_parent {
                process::die_with_parent();
            }
            process::install_signal_handlers();
            match load(config.as_deref(), prefix.as_deref()) {
                Err(e) => {
                    eprintln!("robot-proxy: {e}");
                    exit::CONFIG
                }
                Ok((ipc, mut cfg)) => {
                    match backend {
                        Some(BackendArg::Sim) => cfg.backend = Backend::Sim,
                        Some(BackendArg::Ros1) => cfg.backend = Backend::Ros1,
                        None => {}
                    }
                    if let Some(w) = world {
                        cfg.sim.world = w.display().to_string();
                    }
                    if let Some(u) = ros_master {
                        cfg.ros1.master_uri = u;
                    }
                    cfg.ros1.guarded |= guarded;
                    if cfg.ros1.guarded && cfg.backend != Backend::Ros1 {
                        eprintln!("robot-proxy: --guarded (robot.ros1.guarded) needs the ros1 backend");
                        std::process::exit(exit::CONFIG);
                    }
                    run(&ipc, &cfg, seconds, record, stats_json).unwrap_or_else(|e| {
                        tracing::error!("{e:#}");
                        exit::IPC
                    })
                }
            }
        }
        Cmd::Guard { config, ros_master, record, stats_json } => {
            process::install_signal_handlers();
            match load(config.as_deref(), None) {
                Err(e) => {
                    eprintln!("robot-proxy: {e}");
                    exit::CONFIG
                }
                Ok((_, mut cfg)) => {
                    if let Some(u) = ros_master {
                        cfg.ros1.master_uri = u;
                    }
                    guard(&cfg, record, stats_json)
                }
            }
        }
        Cmd::Eval { what, config } => match load(config.as_deref(), None) {
            Err(e) => {
                eprintln!("robot-proxy: {e}");
                exit::CONFIG
            }
            Ok((_, cfg)) => {
                let f = |v: &serde_json::Value| match what {
                    EvalKind::Fk => robot_proxy::eval::eval_fk(&cfg.youbot, v),
                    EvalKind::Ik => robot_proxy::eval::eval_ik(&cfg.youbot, v),
                    EvalKind::Wheels => robot_proxy::eval::eval_wheels(&cfg.base, v),
                };
                match process::eval_lines(std::io::stdin().lock(), std::io::stdout().lock(), f) {
                    Ok(0) => exit::OK,
                    Ok(_) => 1,
                    Err(_) => exit::INTERNAL,
                }
            }
        },
    };
    std::process::exit(code);
}

/// The world text: the configured file, or the built-in default world when none is set or the
/// default path does not exist from here.
fn world_text(cfg: &RobotConfig) -> Result<String> {
    let path = cfg.sim.world.trim();
    if path.is_empty() || (path == robot_proxy::sim::SimParams::default().world && !Path::new(path).exists()) {
        return Ok(DEFAULT_WORLD.to_owned());
    }
    std::fs::read_to_string(path).with_context(|| format!("cannot read world file {path}"))
}

/// The simulator on the configured world, its text and the room as the shared room sample carries it.
fn make_driver(cfg: &RobotConfig) -> Result<Result<(SimDriver, String, SimRoom), ConfigError>> {
    let text = world_text(cfg)?;
    let world = match World::from_toml_str(&text) {
        Ok(w) => w,
        Err(e) => return Ok(Err(ConfigError::new(format!("world {}: {}", cfg.sim.world, e.key), e.reason))),
    };
    let room = match world.to_room(cfg.sim.footprint) {
        Ok(w) => w,
        Err(e) => return Ok(Err(ConfigError::new(format!("world {}", cfg.sim.world), e))),
    };
    let sim = match Simulator::new(world, cfg.youbot.clone(), cfg.base.clone(), cfg.sim.clone()) {
        Ok(s) => s,
        Err(e) => return Ok(Err(e)),
    };
    Ok(Ok((SimDriver::new(sim, cfg.sim.step_rate_hz), text, room)))
}

/// The backend in use: the loop drives it through [`RobotDriver`].
#[allow(clippy::large_enum_variant)] // one per process, never moved in the loop
enum Driver {
    Sim(SimDriver),
    Ros1(Ros1Driver),
}

impl RobotDriver for Driver {
    fn read(&mut self, now_ns: u64) -> RobotFeedback {
        match self {
            Driver::Sim(d) => d.read(now_ns),
            Driver::Ros1(d) => d.read(now_ns),
        }
    }

    fn write(&mut self, now_ns: u64, cmd: &robot_proxy::driver::DriverCommand) -> Result<(), String> {
        match self {
            Driver::Sim(d) => d.write(now_ns, cmd),
            Driver::Ros1(d) => d.write(now_ns, cmd),
        }
    }

    fn scan(&mut self, out: &mut LaserScan) -> bool {
        match self {
            Driver::Sim(d) => d.scan(out),
            Driver::Ros1(d) => d.scan(out),
        }
    }
}

fn run(ipc_cfg: &IpcConfig, cfg: &RobotConfig, seconds: Option<f64>, record: Option<PathBuf>, stats_json: Option<PathBuf>) -> Result<i32> {
    let (mut world_text, mut room) = (None, None);
    let mut driver = match cfg.backend {
        Backend::Sim => match make_driver(cfg)? {
            Ok((d, text, r)) => {
                (world_text, room) = (Some(text), Some(r));
                Driver::Sim(d)
            }
            Err(e) => {
                eprintln!("robot-proxy: {e}");
                return Ok(exit::CONFIG);
            }
        },
        // Registers in the background (retrying until the master answers); `connected` in the
        // feedback says when the youBot's joint states arrive.
        Backend::Ros1 => match Ros1Driver::start(&cfg.ros1, &cfg.guard, &cfg.youbot) {
            Ok(d) => {
                tracing::info!(master = d.master_uri(), node = %cfg.ros1.global_node_name(), guarded = cfg.ros1.guarded, "ros1 backend started");
                if cfg.ros1.guarded {
                    tracing::info!(topic = %cfg.ros1.global_topic(&cfg.guard.input_topic), "guarded: the base twist goes to the guard on the robot's computer");
                }
                Driver::Ros1(d)
            }
            Err(e) => {
                eprintln!("robot-proxy: {e}");
                return Ok(exit::CONFIG);
            }
        },
    };
    let simulated = matches!(driver, Driver::Sim(_));
    let ipc = Ipc::open_cfg(ipc_cfg, "robot-proxy")?;
    let n = ipc.names.clone();
    let mut commands = Inbox::<RobotCommand>::new(ipc.subscriber(&n.robot_command())?);
    let fb_pub = ipc.publisher::<RobotFeedback>(&n.robot_feedback())?;
    // once per tick, after everything the tick published: a reader may wait instead of polling
    let tick_out = ipc.notifier(&n.robot_feedback_event())?;
    // The simulator's ground truth, for the simulated operator and the task monitor; a real
    // robot has no such channel.
    let truth_pub = if simulated { Some(ipc.publisher::<SimTruth>(&n.sim_truth())?) } else { None };
    // Each scan whole, for the view and the recorders (the mapping needs only d_bo).
    let laser_pub = ipc.publisher::<LaserScan>(&n.laser())?;
    let mut scan = Box::<LaserScan>::default();
    let (mut scan_seq, mut laser_published) = (0u64, 0u64);
    // The world the simulator loaded, once a second, for whoever draws or records the scene.
    let world = world_text.as_deref().and_then(|t| {
        let w = SimWorld::of_text(t).map(Box::new);
        if w.is_none() {
            tracing::warn!("the world file is larger than {} bytes without comments: not published on sim/world (the view cannot draw it)", SimWorld::CAPACITY);
        }
        w
    });
    let world_pub = if world.is_some() { Some(ipc.publisher::<SimWorld>(&n.sim_world())?) } else { None };
    // ... and its geometry, for the simulated operator (a late subscriber has it within a second)
    let room_pub = if room.is_some() { Some(ipc.publisher::<SimRoom>(&n.sim_room())?) } else { None };
    let world_every = (cfg.rate_hz.round() as u64).max(1);
    let limits = ProxyLimits { deadman_ns: (cfg.deadman_ms * 1e6) as u64, max_v: cfg.base.max_v, max_omega: cfg.base.max_omega };
    let mut proxy = Proxy::new(cfg.youbot.clone(), limits).with_contact_model(cfg.contact_model.clone()).with_memory(cfg.memory.clone(), cfg.sim.footprint);
    let mut recorder = match &record {
        Some(p) => Some(record::create(p).with_context(|| format!("cannot write {}", p.display()))?),
        None => None,
    };
    tracing::info!(backend = ?cfg.backend, rate_hz = cfg.rate_hz, deadman_ms = cfg.deadman_ms, "robot-proxy running");
    let mut sd = shm_types::notify::Notifier::from_env();
    sd.ready();

    let period = cfg.period_ns();
    let t_start = shm_types::now_ns();
    let t_end = seconds.map(|s| t_start + (s * 1e9) as u64);
    let mut next = t_start;
    let (mut seq, mut published, mut truth_published) = (0u64, 0u64, 0u64);
    // the last command received: its mode and ξ are reported in the truth
    let mut last_command: Option<RobotCommand> = None;
    let mut was_deadman = true;
    let mut was_guarded = false;
    let mut guard_seen = false;
    while !process::stop_requested() && t_end.is_none_or(|e| next < e) {
        next += period;
        shm_types::sleep_until(next);
        let now = shm_types::now_ns();
        if let Some(c) = commands.poll(now) {
            proxy.on_command(now, &c);
            last_command = Some(c);
        }
        let st = driver.read(now);
        if driver.scan(&mut scan) {
            proxy.on_scan(now, &scan);
            scan_seq += 1;
            (scan.seq, scan.stamp_ns) = (scan_seq, now);
            if send(&laser_pub, *scan).is_ok() {
                laser_published += 1;
            }
        }
        let dc = proxy.tick(now, &st);
        if let Err(e) = driver.write(now, &dc) {
            tracing::error!("driver: {e}");
            return Ok(exit::DEVICE);
        }
        seq += 1;
        let fb = proxy.feedback(seq, now, &st);
        if send(&fb_pub, fb).is_ok() {
            published += 1;
        }
        if let (Driver::Sim(d), Some(p)) = (&driver, &truth_pub) {
            if send(p, d.sim.truth(seq, now, last_command.as_ref())).is_ok() {
                truth_published += 1;
            }
        }
        if seq % world_every == 1 {
            if let (Some(w), Some(p)) = (&world, &world_pub) {
                let _ = send(p, SimWorld { seq: seq / world_every + 1, stamp_ns: now, ..**w });
            }
            if let (Some(r), Some(p)) = (&room, &room_pub) {
                let _ = send(p, SimRoom { seq: seq / world_every + 1, stamp_ns: now, ..*r });
            }
        }
        let _ = tick_out.notify();
        if let Some(r) = recorder.as_mut() {
            let (pose, collisions) = match &driver {
                Driver::Sim(d) => (d.output().pose, d.output().events.collisions),
                Driver::Ros1(_) => ([f64::NAN; 3], 0),
            };
            r.push(record::Row { t_ns: now, cmd_seq: fb.command_seq, deadman: proxy.deadman(now), cmd: dc, state: st, pose, collisions });
        }
        sd.watchdog();
        let dm = proxy.deadman(now);
        if dm != was_deadman {
            tracing::info!(deadman = dm, "{}", if dm { "commands stopped: base halted, arm holds" } else { "commands resumed" });
            was_deadman = dm;
        }
        let guarded = st.has(driver_status::GUARDED);
        if guarded != was_guarded {
            if guarded {
                tracing::info!("the guard relays the base twist");
            } else {
                tracing::warn!("no guard relays the base twist (none running, stale, or relaying another topic)");
            }
            was_guarded = guarded;
            guard_seen = true;
        } else if cfg.ros1.guarded && !guard_seen && now > t_start + 5_000_000_000 {
            // (once: nobody relays, so the base will not move at all)
            tracing::warn!("guarded, but no guard has relayed the base twist in 5 s: is robot-proxy guard running on the robot's computer?");
            guard_seen = true;
        }
        if now > next + period {
            next = now;
        }
    }
    sd.stopping();
    // Safe state: zero velocity, arm where it is.
    let now = shm_types::now_ns();
    let st = driver.read(now);
    let halt = robot_proxy::driver::DriverCommand { twist: Default::default(), arm: st.arm_joints, gripper: st.gripper };
    let _ = driver.write(now, &halt);
    tracing::info!("robot-proxy stopping");
    let record_dropped = recorder.as_ref().map(|r| r.dropped()).unwrap_or(0);
    if let Some(r) = recorder.take() {
        match r.finish() {
            Ok(rows) if record_dropped == 0 => tracing::info!(rows, "recording complete"),
            Ok(rows) => tracing::warn!(rows, dropped = record_dropped, "recording lost rows (writer too slow)"),
            Err(e) => tracing::error!("recording failed: {e}"),
        }
    }
    if let Some(path) = stats_json {
        let mut s = json!({
            "process": "robot-proxy",
            "services": {
                "robot_command": commands.counts(),
                "robot_feedback": { "published": published },
                "laser": { "published": laser_published },
            },
            "proxy": proxy.counts,
            "memory": proxy.memory.as_ref().map(|m| m.counts),
            "record_dropped": record_dropped,
        });
        match &driver {
            Driver::Sim(d) => {
                s["services"]["sim_truth"] = json!({ "published": truth_published });
                let out = d.output();
                s["sim"] = json!({
                    "pose": out.pose,
                    "collisions": out.events.collisions,
                    "stage": out.events.stage,
                    "task_completed": out.events.task_completed,
                });
            }
            Driver::Ros1(d) => s["ros1"] = json!(d.counts()),
        }
        std::fs::write(path, s.to_string())?;
    }
    // ros1: a last zero velocity, then unregister and wait until the master forgot us.
    if let Driver::Ros1(d) = driver {
        d.shutdown();
    }
    Ok(exit::OK)
}

/// `robot-proxy guard`: no shared memory here, ROS only (it runs on the robot's computer).
fn guard(cfg: &RobotConfig, record: Option<PathBuf>, stats_json: Option<PathBuf>) -> i32 {
    if let Err(e) = cfg.ros1.validate("robot.ros1") {
        eprintln!("robot-proxy: {e} (from --ros-master)");
        return exit::CONFIG;
    }
    let opts =
        robot_proxy::guard::GuardOptions { guard: cfg.guard.clone(), ros1: cfg.ros1.clone(), max_v: cfg.base.max_v, max_omega: cfg.base.max_omega, record };
    let master = cfg.ros1.resolved_master_uri();
    if let Err(e) = robot_proxy::ros1::parse_master_uri(&master) {
        eprintln!("robot-proxy: config key `robot.ros1.master_uri`: {e} (from ROS_MASTER_URI)");
        return exit::CONFIG;
    }
    match robot_proxy::guard::run(opts, master) {
        Ok(report) => {
            if let Some(p) = stats_json {
                let s = json!({ "process": "robot-proxy guard", "guard": report.guard, "node": report.node, "record_rows": report.record_rows });
                if let Err(e) = std::fs::write(&p, s.to_string()) {
                    tracing::error!("cannot write {}: {e}", p.display());
                    return exit::INTERNAL;
                }
            }
            exit::OK
        }
        Err(e) => {
            tracing::error!("guard: {e}");
            exit::INTERNAL
        }
    }
}
