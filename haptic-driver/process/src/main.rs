//! haptic-driver: the 1 kHz device loop (`run`), device discovery (`probe`), evaluators (`eval`).

mod operated;
mod pedal;
mod telemetry;
mod tick;

use operated::OperatorSource;
use tick::Tick;

/// The real-time thread allocates from a preallocated pool (see `rt_alloc`), never the heap.
#[global_allocator]
static GLOBAL: haptic_driver::rt_alloc::RtAlloc = haptic_driver::rt_alloc::RtAlloc::system();

use anyhow::Result;
use clap::{Parser, Subcommand, ValueEnum};
use haptic_driver::answer::WaitMode;
use haptic_driver::config::{DeviceKind, HapticConfig};
use haptic_driver::device::{openhaptics, HapticDevice, MockDevice, ServoAction};
use haptic_driver::pipeline::Pipeline;
use haptic_driver::script::Script;
use haptic_operator::{Operator, OperatorParams, Switching};
use serde::Deserialize;
use serde_json::json;
use shm_types::ipc::{Inbox, Ipc};
use shm_types::process::{self, exit};
use shm_types::{ConfigError, DeviceStatus, IpcConfig, SimTruth};
use std::path::{Path, PathBuf};

#[derive(Parser)]
#[command(name = "haptic-driver", version, about = "Phantom Omni device loop for the teleoperation stack")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run the device loop until SIGINT/SIGTERM.
    Run {
        #[arg(long)]
        config: Option<PathBuf>,
        /// service-name prefix, overriding `ipc.prefix`
        #[arg(long)]
        prefix: Option<String>,
        /// device backend, overriding `haptic.device`
        #[arg(long)]
        device: Option<Device>,
        /// mock backend: CSV script `t,j1,..,j6,buttons` (overrides `haptic.script`)
        #[arg(long)]
        script: Option<PathBuf>,
        /// mock backend: repeat the script
        #[arg(long = "loop")]
        looped: bool,
        /// mock backend: the simulated operator (`[operator]`) holds the stylus, watching the
        /// simulator's truth, and switches as in the case run (instead of a script)
        #[arg(long, value_name = "SWITCHING", conflicts_with_all = ["script", "looped"])]
        operator: Option<OperatorArg>,
        /// openhaptics backend: path to libHD.so (overrides `haptic.hd_library`)
        #[arg(long)]
        hd_library: Option<PathBuf>,
        /// openhaptics backend: device name (overrides `haptic.device_name`)
        #[arg(long)]
        device_name: Option<String>,
        /// run without real-time priority if it cannot be had (recorded in the stats)
        #[arg(long)]
        allow_non_rt: bool,
        /// how long a tick waits for the force answering its own sample, µs (overrides
        /// `haptic.answer_wait_us`; 0 renders the newest force at once)
        #[arg(long)]
        answer_wait_us: Option<f64>,
        /// how it waits (overrides `haptic.answer_wait`)
        #[arg(long)]
        answer_wait: Option<WaitArg>,
        /// stop after this many seconds
        #[arg(long)]
        seconds: Option<f64>,
        #[arg(long)]
        stats_json: Option<PathBuf>,
        /// write every tick (time, stylus seq, rendered force) as CSV, from the telemetry thread
        #[arg(long)]
        record: Option<PathBuf>,
        #[arg(long, hide = true)]
        die_with_parent: bool,
    },
    /// Print the device's model, serial, nominal forces, workspace, update rate, calibration.
    Probe {
        #[command(flatten)]
        dev: DeviceChoice,
        /// print JSON instead of text
        #[arg(long)]
        json: bool,
    },
    /// Calibrate the stylus range: rest the stylus (the neutral point), then sweep it along x
    /// and y; writes `haptic.omni.neutral` and `mapping.switching.x_max`/`y_max` as TOML.
    Calibrate {
        #[command(flatten)]
        dev: DeviceChoice,
        /// how long to rest the stylus first, s
        #[arg(long, default_value_t = 2.0)]
        rest_seconds: f64,
        /// how long the sweep lasts, s (default: 20 with a device; the mock's scripted sweep)
        #[arg(long)]
        seconds: Option<f64>,
        /// write the TOML fragment here (default: standard output)
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Evaluate Omni kinematics: JSON lines on stdin, one JSON line per input on stdout.
    Eval {
        what: EvalKind,
        #[arg(long)]
        config: Option<PathBuf>,
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum Device {
    Mock,
    Openhaptics,
}

#[derive(Clone, Copy, ValueEnum)]
enum WaitArg {
    Block,
    Spin,
}

impl WaitArg {
    fn mode(self) -> WaitMode {
        match self {
            WaitArg::Block => WaitMode::Block,
            WaitArg::Spin => WaitMode::Spin,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum OperatorArg {
    Manual,
    Automatic,
    ReachAware,
}

impl OperatorArg {
    fn switching(self) -> Switching {
        match self {
            OperatorArg::Manual => Switching::Manual,
            OperatorArg::Automatic => Switching::Automatic,
            OperatorArg::ReachAware => Switching::ReachAware,
        }
    }
}

#[cfg(test)]
mod cli_tests {
    use super::*;

    /// teleopd passes `Switching::name()` as `--operator`: the CLI must read it back.
    #[test]
    fn operator_names_round_trip() {
        for s in [Switching::Manual, Switching::Automatic, Switching::ReachAware] {
            assert_eq!(OperatorArg::from_str(s.name(), false).map(OperatorArg::switching), Ok(s));
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum EvalKind {
    Fk,
}

/// The sections of the shared file this process reads; the others belong to its peers.
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
struct FileView {
    ipc: IpcConfig,
    haptic: HapticConfig,
    operator: OperatorParams,
    mapping: serde::de::IgnoredAny,
    robot: serde::de::IgnoredAny,
    link: serde::de::IgnoredAny,
}

fn load(path: Option<&Path>, prefix: Option<&str>) -> Result<(IpcConfig, HapticConfig, OperatorParams), ConfigError> {
    let text = process::read_config_text(path)?;
    let mut v: FileView = toml::from_str(&text).map_err(|e| process::toml_error(&text, &e))?;
    if let Some(p) = prefix {
        v.ipc.prefix = p.to_owned();
    }
    v.ipc.validate()?;
    v.haptic.validate()?;
    v.operator.validate("operator")?;
    Ok((v.ipc, v.haptic, v.operator))
}

fn main() {
    let cli = Cli::parse();
    process::init_logging("haptic-driver");
    let code = match cli.cmd {
        Cmd::Probe { dev, json } => match dev.load() {
            Err(e) => {
                eprintln!("haptic-driver: {e}");
                exit::CONFIG
            }
            Ok(cfg) => probe(&cfg, json),
        },
        Cmd::Run {
            config,
            prefix,
            device,
            script,
            looped,
            operator,
            hd_library,
            device_name,
            allow_non_rt,
            answer_wait_us,
            answer_wait,
            seconds,
            stats_json,
            record,
            die_with_parent,
        } => {
            if die_with_parent {
                process::die_with_parent();
            }
            process::install_signal_handlers();
            let loaded = load(config.as_deref(), prefix.as_deref()).and_then(|(ipc, mut cfg, op)| {
                if let Some(w) = answer_wait_us {
                    cfg.answer_wait_us = w;
                }
                if let Some(m) = answer_wait {
                    cfg.answer_wait = m.mode();
                }
                // the command line's values answer to the same rules as the file's
                cfg.validate().map(|_| (ipc, cfg, op))
            });
            match loaded {
                Err(e) => {
                    eprintln!("haptic-driver: {e}");
                    exit::CONFIG
                }
                Ok((ipc, mut cfg, op)) => {
                    override_device(&mut cfg, device, hd_library, device_name);
                    if let Some(s) = script {
                        cfg.script = s.display().to_string();
                    }
                    cfg.script_loop |= looped;
                    let switching = operator.map(OperatorArg::switching);
                    if switching.is_some() && cfg.device != DeviceKind::Mock {
                        eprintln!(
                            "haptic-driver: --operator needs the mock device (haptic.device = \"mock\" or --device mock): \
                             the simulated operator cannot hold a real stylus"
                        );
                        exit::CONFIG
                    } else {
                        run(&ipc, &cfg, switching.map(|s| (op, s)), allow_non_rt, seconds, stats_json, record).unwrap_or_else(|e| {
                            tracing::error!("{e:#}");
                            exit::IPC
                        })
                    }
                }
            }
        }
        Cmd::Calibrate { dev, rest_seconds, seconds, out } => match dev.load() {
            Err(e) => {
                eprintln!("haptic-driver: {e}");
                exit::CONFIG
            }
            Ok(cfg) => calibrate(&cfg, rest_seconds, seconds, out.as_deref()),
        },
        Cmd::Eval { what: EvalKind::Fk, config } => match load(config.as_deref(), None) {
            Err(e) => {
                eprintln!("haptic-driver: {e}");
                exit::CONFIG
            }
            Ok((_, cfg, _)) => {
                let f = |v: &serde_json::Value| haptic_driver::eval::eval_fk(&cfg.omni, v);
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

/// The configuration file and the device to use, for the commands that open a device alone.
#[derive(clap::Args)]
struct DeviceChoice {
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(long)]
    device: Option<Device>,
    #[arg(long)]
    hd_library: Option<PathBuf>,
    #[arg(long)]
    device_name: Option<String>,
}

impl DeviceChoice {
    /// The haptic configuration with the command line's device choice applied.
    fn load(self) -> Result<HapticConfig, ConfigError> {
        let (_, mut cfg, _) = load(self.config.as_deref(), None)?;
        override_device(&mut cfg, self.device, self.hd_library, self.device_name);
        Ok(cfg)
    }
}

fn override_device(cfg: &mut HapticConfig, device: Option<Device>, hd_library: Option<PathBuf>, device_name: Option<String>) {
    if let Some(d) = device {
        cfg.device = match d {
            Device::Mock => DeviceKind::Mock,
            Device::Openhaptics => DeviceKind::Openhaptics,
        };
    }
    if let Some(l) = hd_library {
        cfg.hd_library = l.display().to_string();
    }
    if let Some(n) = device_name {
        cfg.device_name = n;
    }
}

fn probe(cfg: &HapticConfig, json: bool) -> i32 {
    let info = match cfg.device {
        DeviceKind::Mock => Ok(MockDevice::new(Script::default_motion(), cfg.nominal_max_force_n, cfg.period_ns()).info()),
        DeviceKind::Openhaptics => openhaptics::probe(
            (!cfg.hd_library.is_empty()).then(|| Path::new(&cfg.hd_library)),
            (!cfg.device_name.is_empty()).then_some(cfg.device_name.as_str()),
        ),
    };
    match info {
        Ok(i) if json => {
            println!("{}", serde_json::to_string_pretty(&i).unwrap_or_default());
            exit::OK
        }
        Ok(i) => {
            println!("model:                    {}", i.model);
            println!("serial:                   {}", i.serial);
            println!("driver version:           {}", i.driver_version);
            println!("nominal max force:        {} N", i.nominal_max_force_n);
            println!("nominal continuous force: {} N", i.nominal_max_continuous_force_n);
            println!("update rate:              {} Hz", i.update_rate_hz);
            println!("usable workspace (mm):    min {:?} max {:?}", &i.workspace_mm[..3], &i.workspace_mm[3..]);
            println!("calibrated:               {}", i.calibrated);
            exit::OK
        }
        Err(e) => {
            eprintln!("haptic-driver probe: {e}");
            exit::DEVICE
        }
    }
}

/// Opens the configured device; the mock plays `mock` (its calibration sweep, or its script).
fn open_device<S: haptic_driver::script::StylusSource + 'static>(cfg: &HapticConfig, mock: S) -> Result<Box<dyn HapticDevice>, String> {
    match cfg.device {
        DeviceKind::Mock => Ok(Box::new(MockDevice::new(mock, cfg.nominal_max_force_n, cfg.period_ns()).with_omni(cfg.omni.clone()))),
        DeviceKind::Openhaptics => {
            let lib = (!cfg.hd_library.is_empty()).then(|| Path::new(&cfg.hd_library));
            let name = (!cfg.device_name.is_empty()).then_some(cfg.device_name.as_str());
            openhaptics::HdDevice::open(lib, name).map(|d| Box::new(d) as Box<dyn HapticDevice>).map_err(|e| format!("OpenHaptics: {e}"))
        }
    }
}

/// `calibrate`: one control loop, the first `rest_s` resting, then the sweep. Samples are
/// collected into room made beforehand (the servo thread must not allocate); nothing is
/// written unless the calibration holds.
fn calibrate(cfg: &HapticConfig, rest_s: f64, seconds: Option<f64>, out: Option<&Path>) -> i32 {
    use haptic_driver::calibrate::{self as cal, Sweep};
    if !(rest_s.is_finite() && (0.5..=60.0).contains(&rest_s)) || seconds.is_some_and(|s| !(s.is_finite() && (0.1..=600.0).contains(&s))) {
        eprintln!("haptic-driver calibrate: --rest-seconds must be within 0.5..60 s and --seconds within 0.1..600 s");
        return exit::CONFIG;
    }
    let sweep = Sweep::new(&cfg.omni, rest_s, 1.0 - 1e-6, 0.2);
    let sweep_s = seconds.unwrap_or(match cfg.device {
        DeviceKind::Mock => sweep.duration_s() - rest_s,
        DeviceKind::Openhaptics => 20.0,
    });
    let mut device = match open_device(cfg, sweep) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("haptic-driver calibrate: {e}");
            return exit::DEVICE;
        }
    };
    let info = device.info();
    eprintln!(
        "calibrating {} ({}): hold the stylus still where you want its neutral point for {rest_s:.1} s, then for {sweep_s:.1} s sweep it fully forward and back and fully left and right, keeping it level",
        info.model, info.serial
    );
    if cfg.device != DeviceKind::Mock && std::io::IsTerminal::is_terminal(&std::io::stdin()) {
        eprintln!("press Enter when the stylus rests at the neutral point");
        let _ = std::io::stdin().read_line(&mut String::new());
    }
    let rate = info.update_rate_hz.max(100.0);
    let cap = |s: f64| (s * rate * 1.2) as usize + 16;
    let (mut rest, mut swept) = (Vec::with_capacity(cap(rest_s)), Vec::with_capacity(cap(sweep_s)));
    let mut first = None;
    let r = device.control(&mut |t| {
        let Ok(reading) = &t.reading else { return ServoAction { force: [0.0; 3], stop: true } };
        let t_s = (t.now_ns - *first.get_or_insert(t.now_ns)) as f64 * 1e-9;
        let p = haptic_driver::kinematics::position(&cfg.omni, &reading.joints);
        let into = if t_s < rest_s { &mut rest } else { &mut swept };
        if into.len() < into.capacity() {
            into.push([p.x, p.y, p.z]);
        }
        ServoAction { force: [0.0; 3], stop: t_s >= rest_s + sweep_s }
    });
    if let Err(e) = r {
        eprintln!("haptic-driver calibrate: device error: {e}");
        return exit::DEVICE;
    }
    match cal::calibrate(&rest, &swept) {
        Err(e) => {
            eprintln!("haptic-driver calibrate: {e}; nothing written");
            1
        }
        Ok(c) => {
            let text = cal::fragment(&c, &format!("{} {}, {} rest and {} sweep samples", info.model, info.serial, rest.len(), swept.len()));
            match out {
                Some(path) => match std::fs::write(path, &text) {
                    Ok(()) => {
                        eprintln!("wrote {} (x_max {:.4} m, y_max {:.4} m)", path.display(), c.x_max, c.y_max);
                        exit::OK
                    }
                    Err(e) => {
                        eprintln!("haptic-driver calibrate: cannot write {}: {e}", path.display());
                        1
                    }
                },
                None => {
                    print!("{text}");
                    exit::OK
                }
            }
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn run(
    ipc_cfg: &IpcConfig,
    cfg: &HapticConfig,
    operator: Option<(OperatorParams, Switching)>,
    allow_non_rt: bool,
    seconds: Option<f64>,
    stats_json: Option<PathBuf>,
    record: Option<PathBuf>,
) -> Result<i32> {
    // Opened before the device: the operator's device subscribes to the simulator's truth.
    let ipc = Ipc::open_cfg(ipc_cfg, "haptic-driver")?;
    let n = ipc.names.clone();
    // the engagement the loop shows, which the simulated operator watches
    let indicator = haptic_driver::engage::Indicator::default();
    let mut device: Box<dyn HapticDevice> = match (cfg.device, operator) {
        (DeviceKind::Mock, Some((params, switching))) => {
            let op = Operator::new(params, cfg.omni.clone(), switching);
            let truth = Inbox::<SimTruth>::new(ipc.subscriber(&n.sim_truth())?);
            // the link's round trip, when the stations are apart (the operator's bridge publishes it)
            let link = Inbox::<shm_types::LinkStatus>::new(ipc.subscriber(&n.link_status())?);
            let source = OperatorSource::new(op, truth, link, ipc_cfg, indicator.clone())?;
            Box::new(MockDevice::new(source, cfg.nominal_max_force_n, cfg.period_ns()).with_omni(cfg.omni.clone()))
        }
        (_, None) => {
            let script = if cfg.script.is_empty() {
                Script::default_motion()
            } else {
                let text = std::fs::read_to_string(&cfg.script).map_err(|e| anyhow::anyhow!("cannot read script {}: {e}", cfg.script))?;
                match Script::parse(&text).and_then(|s| s.check_limits(&cfg.omni).map(|_| s)) {
                    Ok(mut s) => {
                        s.looped = cfg.script_loop;
                        s
                    }
                    Err(e) => {
                        eprintln!("haptic-driver: script {}: {e}", cfg.script);
                        return Ok(exit::CONFIG);
                    }
                }
            };
            match open_device(cfg, script) {
                Ok(d) => d,
                Err(e) => {
                    eprintln!("haptic-driver: {e}");
                    return Ok(exit::DEVICE);
                }
            }
        }
        (DeviceKind::Openhaptics, Some(_)) => unreachable!("refused before: --operator needs the mock"),
    };
    let info = device.info();

    let rt = shm_types::rt::setup(true, cfg.rt_priority, (cfg.cpu >= 0).then_some(cfg.cpu as usize));
    if !rt.realtime() {
        if !allow_non_rt {
            eprintln!(
                "haptic-driver: refusing to run the 1 kHz loop without real-time scheduling:\n  {}\n\
                 Run as root or with CAP_SYS_NICE + CAP_IPC_LOCK (the systemd unit grants them), \
                 or pass --allow-non-rt to run anyway with worse timing.",
                rt.errors.join("\n  ")
            );
            return Ok(exit::RT_REFUSED);
        }
        tracing::warn!("RUNNING WITHOUT REAL-TIME PRIORITY (--allow-non-rt): {}", rt.errors.join("; "));
    }
    let reach = haptic_driver::calibrate::model_reach(&cfg.omni);
    let (tele, tele_thread) = telemetry::spawn(ipc_cfg.clone(), rt.realtime(), 4096, record, reach, (cfg.answer_wait_us, cfg.answer_wait));
    let mut pipe = Pipeline::new(cfg, info.nominal_max_force_n);
    pipe.indicator = indicator;
    if cfg.engage.uses_pedal() {
        let link = haptic_driver::engage::PedalLink::default();
        pedal::spawn(PathBuf::from(&cfg.engage.pedal_device), cfg.engage.pedal_key, link.clone())?;
        pipe.pedal = Some(link);
    }
    let mut tick = Tick::open(&ipc, pipe, tele, cfg.answer_wait_ns(), cfg.answer_wait, cfg.period_ns())?;
    tracing::info!(device = %info.model, rate_hz = cfg.rate_hz, realtime = rt.realtime(), "haptic loop starting");
    let sd = shm_types::notify::Notifier::from_env();
    sd.ready();

    haptic_driver::rt_alloc::init_pool();
    let t_start = shm_types::now_ns();
    let t_end = seconds.map(|s| t_start + (s * 1e9) as u64);
    // One loop for every backend: the device's clock calls the tick. The loop thread (ours for
    // the mock, the device's servo thread for OpenHaptics) allocates from the RT pool.
    haptic_driver::rt_alloc::enter_rt_thread();
    let result = device.control(&mut |t| match &t.reading {
        _ if t_end.is_some_and(|e| t.deadline_ns >= e) => ServoAction { force: [0.0; 3], stop: true },
        Ok(r) => {
            haptic_driver::rt_alloc::enter_rt_thread();
            ServoAction { force: tick.step(t.now_ns, t.deadline_ns, r), stop: false }
        }
        Err(_) => ServoAction { force: [0.0; 3], stop: true },
    });
    haptic_driver::rt_alloc::leave_rt_thread();
    let device_error = result.err();
    let report = device.report();

    sd.stopping();
    // Safe state: the force is zero (written above or by the backend); a last sample says why.
    tick.last_sample(if device_error.is_some() { DeviceStatus::Fault } else { DeviceStatus::Stopping });
    let Tick { forces, published, send_errors, tele, pipe, .. } = tick;
    drop(tele);
    let summary = tele_thread.join().unwrap_or_default();
    let code = match &device_error {
        Some(e) => {
            tracing::error!("device error: force set to zero and the loop stopped: {e}");
            exit::DEVICE
        }
        None => exit::OK,
    };
    tracing::info!(ticks = summary.ticks, overruns = summary.overruns, "haptic-driver stopping");
    if let Some(path) = stats_json {
        let mut s = json!({
            "process": "haptic-driver",
            "services": {
                "stylus": { "published": published },
                "force": forces.counts(),
            },
            "haptic_loop": summary,
            // mock clock only; the device's servo thread keeps its own
            "skipped_periods": report.skipped_periods,
            "realtime": rt,
            "rt_pool": haptic_driver::rt_alloc::stats(),
            "send_errors": send_errors,
            "device": info,
        });
        // `teleopd demo` merges "summary" into its own
        let st = &summary.same_tick;
        s["summary"] = json!({
            "same_tick_fraction": st.fraction,
            "answer_wait_us": { "p50": st.wait_us.p50, "p99": st.wait_us.p99 },
            "feel": pipe.feel_report(),
            "passivity_controller": cfg.passivity.controller,
            // the presence detector and the engagement (`haptic_driver::engage`)
            "hand": pipe.engage.counters,
            "button_flaps": pipe.button_flaps(),
            "engagement_at_stop": pipe.engage.state().name(),
        });
        if let Some(op) = report.source {
            s["operator"] = op.clone();
            s["summary"]["operator"] = op;
        }
        std::fs::write(path, s.to_string())?;
    }
    Ok(code)
}
