//! teleop-lab: the stack's lab commands. Users call them through `teleopd` (`teleopd demo`,
//! `view`, `study`, `task-report`, `plot`, `check-config`, `eval tlx`), which hands them here, so the
//! mapping process itself links none of this.

mod demo;
mod demo_link;
mod study;
mod task_report;
mod view;

use clap::{Parser, Subcommand, ValueEnum};
use shm_types::process::{self, exit};
use std::path::{Path, PathBuf};
use teleop_core::cases::Case;
use teleop_lab::stack::StackConfig;

#[derive(Parser)]
#[command(name = "teleopd", version, about = "Automatic-switching haptic teleoperation: the lab commands")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(clap::Args, Clone)]
struct Common {
    /// the stack's TOML file (default: built-in defaults)
    #[arg(long)]
    config: Option<PathBuf>,
    /// service-name prefix, overriding `ipc.prefix`
    #[arg(long)]
    prefix: Option<String>,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum LinkArg {
    Zenoh,
}

#[derive(Subcommand)]
enum Cmd {
    /// Start the three processes on the built-in simulator and show what flows.
    Demo {
        #[command(flatten)]
        common: Common,
        /// the paper's case to run (S1, S2, C1..C5), overriding `[mapping.case]`
        #[arg(long, value_parser = parse_case)]
        case: Option<Case>,
        /// have the mapping process record to this file: `*.mcap` as MCAP (every sample of every
        /// channel, for Foxglove, Lichtblick or `teleopd view --replay`), else CSV (one row per
        /// tick, for `teleopd plot run`)
        #[arg(long)]
        record: Option<PathBuf>,
        /// stop after this many seconds (on the simulator the run stops earlier, when the task
        /// is done)
        #[arg(long, default_value_t = 600.0)]
        seconds: f64,
        /// who holds the stylus: the simulated operator on the mock device (default with the
        /// simulator), or the device the configuration names (a person; default with ros1)
        #[arg(long, value_enum)]
        stylus: Option<StylusArg>,
        /// write a JSON summary here
        #[arg(long)]
        summary_json: Option<PathBuf>,
        /// robot backend: the built-in simulator (default) or a real youBot on a ROS 1 master
        #[arg(long, value_enum, default_value = "sim")]
        robot: RobotArg,
        /// ROS master URI for `--robot ros1` (default: robot.ros1.master_uri or ROS_MASTER_URI)
        #[arg(long, value_name = "URI")]
        ros_master: Option<String>,
        /// simulator world file (default: robot.sim.world, the built-in default world)
        #[arg(long)]
        world: Option<PathBuf>,
        /// with `--robot ros1`: the proxy publishes its base twist for the guard node on the
        /// robot's computer (`robot-proxy run --guarded`)
        #[arg(long)]
        guarded: bool,
        /// serve the live view here (port 0: any free port); the URL is printed once
        #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:8765", conflicts_with = "no_view")]
        view: std::net::SocketAddr,
        /// run without the live view
        #[arg(long)]
        no_view: bool,
        /// the processes' own log (their INFO lines; warnings and errors show on the terminal
        /// too), default: teleop-demo-<prefix>.log in the temporary directory
        #[arg(long, value_name = "FILE")]
        log: Option<PathBuf>,
        /// `zenoh`: the robot's station apart from the operator's, their channels carried by
        /// `teleop-link` bridges through an emulated link (as root, each station in a network
        /// namespace of its own)
        #[arg(long, value_enum)]
        link: Option<LinkArg>,
        /// with `--link zenoh`: the round trip the link adds, ms
        #[arg(long, default_value_t = 0.0, requires = "link")]
        rtt_ms: f64,
        /// with `--link zenoh`: jitter about each way's delay, ± ms
        #[arg(long, default_value_t = 0.0, requires = "link")]
        jitter_ms: f64,
        /// with `--link zenoh`: the share of datagrams lost each way, 0..1
        #[arg(long, default_value_t = 0.0, requires = "link")]
        loss: f64,
        /// with `--link zenoh`: both stations on this host's loopback even as root
        #[arg(long, requires = "link")]
        link_loopback: bool,
    },
    /// Serve the live view of the task in the browser: the stack's samples as they come, or a
    /// recording with pause, speed and seek.
    View(view::ViewArgs),
    /// Record a user-study session (NASA-TLX ratings after each trial), or `study report` on one.
    Study(study::StudyArgs),
    /// Run every case on every world (the paper's task) and write a Markdown table of the task
    /// figures beside the paper's Table 3.
    TaskReport(task_report::Args),
    /// Draw SVG figures.
    Plot {
        #[command(subcommand)]
        what: PlotCmd,
    },
    /// Evaluate the NASA-TLX workload (Eq. 16): JSON lines on stdin, one JSON line per input.
    Eval {
        what: EvalKind,
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Validate a configuration file (every section) and print the effective configuration.
    CheckConfig {
        #[arg(long)]
        config: Option<PathBuf>,
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum EvalKind {
    Tlx,
}

#[derive(Subcommand)]
enum PlotCmd {
    /// The switching coefficients and force laws of a configuration (like Figs. 7 and 10).
    Coefficients {
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
    /// A recording of `teleopd run --record` (like Figs. 11–13), status changes marked.
    Run {
        file: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// the case named in the titles (default: the one the recording names)
        #[arg(long)]
        case: Option<String>,
    },
    /// ξ_v through the first approach for several cases side by side (lockstep, the configured
    /// operator), like the paper's Fig. 12: `handover_xi_v.svg`, and each case's time in the
    /// hand-over band.
    Handover {
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long, value_parser = parse_case, value_delimiter = ',', default_value = "S2,S3")]
        cases: Vec<Case>,
        /// world file (default: the built-in default world)
        #[arg(long)]
        world: Option<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
    /// The stylus, |F_e| and ξ_v through the first approach of the simulated operator (lockstep).
    Approach {
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long, value_parser = parse_case, default_value = "S2")]
        case: Case,
        /// world file (default: the built-in default world)
        #[arg(long)]
        world: Option<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
}

fn parse_case(s: &str) -> Result<Case, String> {
    s.parse()
}

fn parse_contact(s: &str) -> Result<teleop_core::feedback::ContactSource, String> {
    match s {
        "model" => Ok(teleop_core::feedback::ContactSource::Model),
        "measured" => Ok(teleop_core::feedback::ContactSource::Measured),
        _ => Err(format!("`{s}`: the contact is `model` or `measured`")),
    }
}

fn parse_controller(s: &str) -> Result<haptic_driver::passivity::Controller, String> {
    match s {
        "tdpa" => Ok(haptic_driver::passivity::Controller::Tdpa),
        "off" => Ok(haptic_driver::passivity::Controller::Off),
        _ => Err(format!("`{s}`: the passivity controller is `tdpa` or `off`")),
    }
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum StylusArg {
    Operator,
    Device,
}

#[derive(Clone, Copy, ValueEnum)]
enum RobotArg {
    Sim,
    Ros1,
}

fn demo_robot_args(robot: RobotArg, ros_master: Option<String>, world: Option<PathBuf>, guarded: bool) -> Vec<String> {
    let mut v = vec![
        "--backend".to_string(),
        match robot {
            RobotArg::Sim => "sim",
            RobotArg::Ros1 => "ros1",
        }
        .to_string(),
    ];
    if let Some(m) = ros_master {
        v.extend(["--ros-master".to_string(), m]);
    }
    if guarded {
        v.push("--guarded".to_string());
    }
    if let Some(w) = world {
        v.extend(["--world".to_string(), w.display().to_string()]);
    }
    v
}

/// The simulated world's task can be done with this robot (`world`: the `--world` file, else
/// the configured one, else the built-in default, as robot-proxy picks it). A file that does
/// not read or parse is robot-proxy's to report.
fn demo_feasible(cfg: &StackConfig, world: Option<&Path>) -> Result<(), String> {
    let path = world.map(|p| p.display().to_string()).unwrap_or_else(|| cfg.robot.sim.world.trim().to_string());
    let text = if path.is_empty() || (path == robot_proxy::sim::SimParams::default().world && !Path::new(&path).exists()) {
        robot_proxy::sim::driver::DEFAULT_WORLD.to_string()
    } else {
        match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(_) => return Ok(()),
        }
    };
    match robot_proxy::sim::world::World::from_toml_str(&text) {
        Ok(w) => teleop_lab::feasibility::check(cfg, &w),
        Err(_) => Ok(()),
    }
}

/// The world a lockstep plot runs on: the `--world` file, else the built-in default.
fn plot_world(world: Option<&Path>) -> Result<robot_proxy::sim::world::World, String> {
    let text = match world {
        Some(p) => std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))?,
        None => robot_proxy::sim::driver::DEFAULT_WORLD.to_string(),
    };
    robot_proxy::sim::world::World::from_toml_str(&text).map_err(|e| format!("world: {}: {}", e.key, e.reason))
}

fn load(common: &Common) -> Result<StackConfig, i32> {
    match StackConfig::load(common.config.as_deref(), common.prefix.as_deref()) {
        Ok(c) => Ok(c),
        Err(e) => {
            eprintln!("teleopd: {e}");
            Err(exit::CONFIG)
        }
    }
}

fn main() {
    let cli = Cli::parse();
    process::init_logging("teleopd");
    let code = match cli.cmd {
        Cmd::Demo {
            common,
            case,
            record,
            seconds,
            stylus,
            summary_json,
            robot,
            ros_master,
            world,
            guarded,
            view,
            no_view,
            log,
            link,
            rtt_ms,
            jitter_ms,
            loss,
            link_loopback,
        } => {
            match load_case(&common, case) {
                Ok(cfg) => {
                    let sim = matches!(robot, RobotArg::Sim);
                    if guarded && sim {
                        eprintln!("teleopd demo: --guarded needs --robot ros1 (the simulator has no guard to relay to)");
                        std::process::exit(exit::CONFIG);
                    }
                    let operator = stylus.unwrap_or(if sim { StylusArg::Operator } else { StylusArg::Device }) == StylusArg::Operator;
                    if operator && !sim {
                        eprintln!("teleopd demo: the simulated operator needs the simulator (it watches the simulator's ground truth); use --stylus device with --robot ros1");
                        std::process::exit(exit::CONFIG);
                    }
                    let mut haptic_args = vec!["--allow-non-rt".to_string()];
                    if operator {
                        let switching = teleop_lab::operator_switching(cfg.mapping.case.switching).name();
                        haptic_args.extend(["--device".into(), "mock".into(), "--operator".into(), switching.into()]);
                    }
                    // A task that cannot be done ends here, with the reason, instead of timing out.
                    if operator {
                        if let Err(why) = demo_feasible(&cfg, world.as_deref()) {
                            eprintln!("teleopd demo: the task cannot be done: {why}");
                            if let Some(p) = &summary_json {
                                let _ = std::fs::write(p, serde_json::json!({ "infeasible": why, "clean_shutdown": true }).to_string() + "\n");
                            }
                            std::process::exit(exit::CONFIG);
                        }
                    }
                    // The simulated operator acts on what it was told of the mapping (its gains, where
                    // to park): the processes get the stack with that filled in.
                    let effective = if operator {
                        let mut eff = cfg.clone();
                        eff.operator = eff.operator();
                        let path = std::env::temp_dir().join(format!("teleop-demo-{}.toml", std::process::id()));
                        match toml::to_string(&eff).map_err(|e| e.to_string()).and_then(|t| std::fs::write(&path, t).map_err(|e| e.to_string())) {
                            Ok(()) => Some(path),
                            Err(e) => {
                                eprintln!("teleopd demo: cannot write the effective configuration: {e}");
                                std::process::exit(exit::INTERNAL);
                            }
                        }
                    } else {
                        None
                    };
                    let code = demo::run(demo::DemoArgs {
                        config: effective.clone().or_else(|| common.config.clone()),
                        seconds,
                        summary_json,
                        haptic_args,
                        mapping_args: demo_mapping_args(case, record.as_deref()),
                        robot_args: demo_robot_args(robot, ros_master, world, guarded),
                        prefix: common.prefix.clone(),
                        task: sim,
                        view: (!no_view).then_some(view),
                        log,
                        link: link.map(|LinkArg::Zenoh| demo_link::LinkArgs { rtt_ms, jitter_ms, loss, netns: !link_loopback, base: cfg.link.clone() }),
                    })
                    .unwrap_or_else(|e| {
                        eprintln!("teleopd demo: {e:#}");
                        exit::INTERNAL
                    });
                    if let Some(p) = effective {
                        let _ = std::fs::remove_file(p);
                    }
                    code
                }
                Err(c) => c,
            }
        }
        Cmd::View(args) => view::main(args),
        Cmd::Study(args) => study::run(args).unwrap_or_else(|e| {
            eprintln!("teleopd study: {e:#}");
            1
        }),
        Cmd::TaskReport(a) => task_report::run(a).unwrap_or_else(|e| {
            eprintln!("teleopd task-report: {e:#}");
            1
        }),
        Cmd::Plot { what } => plot(what),
        Cmd::Eval { what: EvalKind::Tlx, config } => match load(&Common { config, prefix: None }) {
            Ok(_) => match process::eval_lines(std::io::stdin().lock(), std::io::stdout().lock(), teleop_lab::tlx::eval_tlx) {
                Ok(0) => exit::OK,
                Ok(_) => 1,
                Err(e) => {
                    eprintln!("teleopd eval: {e}");
                    exit::INTERNAL
                }
            },
            Err(c) => c,
        },
        Cmd::CheckConfig { config } => match load(&Common { config, prefix: None }) {
            Ok(cfg) => {
                println!("{}", toml::to_string_pretty(&cfg).unwrap_or_default());
                exit::OK
            }
            Err(c) => c,
        },
    };
    std::process::exit(code);
}

/// The configuration with `--case` applied (and checked again: the case picks the mapping).
fn load_case(common: &Common, case: Option<Case>) -> Result<StackConfig, i32> {
    let mut cfg = load(common)?;
    let Some(case) = case else { return Ok(cfg) };
    cfg.mapping.case = case.config();
    if let Err(e) = cfg.validate() {
        eprintln!("teleopd: --case {}: {e}", case.name());
        return Err(exit::CONFIG);
    }
    Ok(cfg)
}

fn demo_mapping_args(case: Option<Case>, record: Option<&Path>) -> Vec<String> {
    let mut v = Vec::new();
    if let Some(c) = case {
        v.extend(["--case".to_string(), c.name().to_string()]);
    }
    if let Some(r) = record {
        v.extend(["--record".to_string(), r.display().to_string()]);
    }
    v
}

fn plot(what: PlotCmd) -> i32 {
    let written = match what {
        PlotCmd::Coefficients { config, out } => match load(&Common { config, prefix: None }) {
            Ok(cfg) => teleop_lab::plot::plot_coefficients(&cfg.mapping, &out),
            Err(c) => return c,
        },
        PlotCmd::Run { file, out, case } => {
            let text = match std::fs::read_to_string(&file) {
                Ok(t) => t,
                Err(e) => {
                    eprintln!("teleopd plot run: {}: {e}", file.display());
                    return 1;
                }
            };
            let rows = match teleop_core::record::parse_csv(&text) {
                Ok(r) => r,
                Err(e) => {
                    eprintln!("teleopd plot run: {}: {e}", file.display());
                    return 1;
                }
            };
            let case = case.or_else(|| teleop_core::record::comment_value(&text, "case").map(str::to_owned));
            teleop_lab::plot::plot_run(&rows, case.as_deref().unwrap_or("unknown"), &out)
        }
        PlotCmd::Handover { config, cases, world, out } => {
            let w = match plot_world(world.as_deref()) {
                Ok(w) => w,
                Err(e) => {
                    eprintln!("teleopd plot handover: {e}");
                    return exit::CONFIG;
                }
            };
            let mut series = Vec::new();
            for case in cases {
                let cfg = match load_case(&Common { config: config.clone(), prefix: None }, Some(case)) {
                    Ok(c) => c,
                    Err(c) => return c,
                };
                match teleop_lab::approach::record(&cfg, w.clone()) {
                    Ok(a) => {
                        let (pts, band) = teleop_lab::approach::xi_v_series(&a);
                        println!("{}: {band:.1} s in the hand-over band (0.05 < ξ_v < 0.95) from 10 s before the approach to the grasp", case.name());
                        series.push((case.name().to_string(), pts));
                    }
                    Err(e) => {
                        eprintln!("teleopd plot handover: {}: {e}", case.name());
                        return 1;
                    }
                }
            }
            let name = world.as_ref().and_then(|p| p.file_stem()).map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "default".into());
            teleop_lab::plot::plot_handover(&series, &name, &out)
        }
        PlotCmd::Approach { config, case, world, out } => match load_case(&Common { config, prefix: None }, Some(case)) {
            Ok(cfg) => match plot_world(world.as_deref()) {
                Ok(w) => teleop_lab::approach::record(&cfg, w).and_then(|a| {
                    println!(
                        "grip offset 2–30 Hz RMS: {:.3} mm under force > 0.5 N, {:.3} mm driving",
                        teleop_lab::approach::band_rms(&a.ticks, |k| k.force_n > 0.5),
                        teleop_lab::approach::band_rms(&a.free, |_| true)
                    );
                    teleop_lab::plot::plot_approach(&a.ticks, case.name(), &out)
                }),
                Err(e) => {
                    eprintln!("teleopd plot approach: {e}");
                    return exit::CONFIG;
                }
            },
            Err(c) => return c,
        },
    };
    match written {
        Ok(paths) => {
            for p in paths {
                println!("{}", p.display());
            }
            exit::OK
        }
        Err(e) => {
            eprintln!("teleopd plot: {e}");
            1
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_demo_passes_guarded_on_to_the_proxy() {
        let a = demo_robot_args(RobotArg::Ros1, Some("http://robot:11311".into()), None, true);
        assert_eq!(a, ["--backend", "ros1", "--ros-master", "http://robot:11311", "--guarded"]);
        assert!(!demo_robot_args(RobotArg::Ros1, None, None, false).contains(&"--guarded".to_string()));
    }
}
