//! teleop-link: the bridge between a station's iceoryx2 channels and Zenoh (`bridge`), the
//! emulated link between two bridges (`relay`), and a lab's certificates (`certs`).

mod bridge;
mod certs;
mod outbound;
mod raw;
mod relay;
mod session;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use shm_types::process::{self, exit};
use shm_types::{ConfigError, IpcConfig};
use std::net::SocketAddr;
use std::path::PathBuf;
use teleop_link::channels::Side;
use teleop_link::model::LinkParams;

#[derive(Parser)]
#[command(name = "teleop-link", version, about = "The link between the operator's station and the robot's")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Clone, Copy, ValueEnum)]
enum SideArg {
    Operator,
    Robot,
}

#[derive(Subcommand)]
enum Cmd {
    /// Carry this station's channels over Zenoh until SIGINT/SIGTERM: the operator's sends
    /// robot_command and receives the rest; the robot's the other way round.
    Bridge {
        #[arg(long)]
        side: SideArg,
        #[arg(long)]
        config: Option<PathBuf>,
        /// iceoryx2 prefix of this station's stack, overriding `ipc.prefix`
        #[arg(long)]
        prefix: Option<String>,
        /// where the operator's bridge connects, overriding `link.robot_endpoint` (a relay's address)
        #[arg(long, value_name = "HOST:PORT")]
        connect: Option<String>,
        /// where the robot's bridge listens, overriding `link.robot_listen`
        #[arg(long, value_name = "HOST:PORT")]
        listen: Option<String>,
        #[arg(long)]
        seconds: Option<f64>,
        /// write the link's statistics here as JSON when stopping
        #[arg(long)]
        stats_json: Option<PathBuf>,
        /// pretend this host's clock runs this far ahead (tests of the clock estimate on one host), ms;
        /// a clock set back must still read at least a minute after boot
        #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
        clock_offset_ms: f64,
        #[arg(long, hide = true)]
        die_with_parent: bool,
    },
    /// Relay UDP datagrams between the bridges with a delay, jitter and loss, until `--seconds`
    /// pass, SIGINT/SIGTERM, or the parent dies.
    Relay {
        /// LISTEN=TO: datagrams to LISTEN go on to TO, the answers back (repeat for each link)
        #[arg(long = "forward", value_name = "LISTEN=TO", required = true)]
        forward: Vec<String>,
        /// round trip added, ms (half each way)
        #[arg(long, default_value_t = 0.0)]
        rtt_ms: f64,
        /// jitter about each way's delay, ± ms
        #[arg(long, default_value_t = 0.0)]
        jitter_ms: f64,
        /// share of datagrams lost each way, 0..1
        #[arg(long, default_value_t = 0.0)]
        loss: f64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// stop after this long, s
        #[arg(long, default_value_t = 3600.0)]
        seconds: f64,
        #[arg(long)]
        stats_json: Option<PathBuf>,
        #[arg(long, hide = true)]
        die_with_parent: bool,
    },
    /// Raw Zenoh round trips between the two stations' sessions, no bridge (the latency
    /// harness's floor): the robot's side echoes until SIGTERM, the operator's pings at `--hz`
    /// and writes the round trips as JSON.
    #[command(name = "raw-zenoh", hide = true)]
    RawZenoh {
        #[arg(long)]
        side: SideArg,
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long, default_value_t = 100.0)]
        hz: f64,
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        #[arg(long, default_value_t = 2.0)]
        warmup: f64,
        #[arg(long)]
        json: Option<PathBuf>,
        #[arg(long, hide = true)]
        die_with_parent: bool,
    },
    /// Make a lab's certificate authority and the two stations' certificates and keys in DIR;
    /// with `--add NAME`, one more station's (NAME.pem, NAME.key) signed by the CA already there.
    Certs {
        #[arg(long)]
        out: PathBuf,
        /// add a station named NAME (its common name, unless --cn) under the existing CA
        #[arg(long, value_name = "NAME")]
        add: Option<String>,
        #[arg(long, requires = "add")]
        cn: Option<String>,
        #[arg(long, default_value = "operator")]
        operator_cn: String,
        #[arg(long, default_value = "robot")]
        robot_cn: String,
        /// names and addresses of the robot's station as the operator's bridge dials them
        #[arg(long = "robot-host", default_values_t = ["localhost".to_string(), "127.0.0.1".to_string()])]
        robot_hosts: Vec<String>,
    },
}

fn config_error(e: &ConfigError) -> i32 {
    tracing::error!("{e}");
    eprintln!("teleop-link: {e}");
    exit::CONFIG
}

fn load(config: Option<&std::path::Path>) -> Result<(teleop_link::config::LinkConfig, IpcConfig), ConfigError> {
    let text = process::read_config_text(config)?;
    #[derive(serde::Deserialize, Default)]
    struct Ipc {
        #[serde(default)]
        ipc: IpcConfig,
    }
    let table: toml::Table = toml::from_str(&text).map_err(|e| process::toml_error(&text, &e))?;
    let only: toml::Table = table.into_iter().filter(|(k, _)| k == "ipc").collect();
    let ipc: Ipc = only.try_into().map_err(|e: toml::de::Error| ConfigError::new("ipc", e.message().to_string()))?;
    ipc.ipc.validate()?;
    Ok((teleop_link::config::from_toml(&text)?, ipc.ipc))
}

fn write_json(path: Option<&PathBuf>, v: &impl serde::Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(v)?;
    match path {
        Some(p) => std::fs::write(p, text + "\n").with_context(|| format!("writing {}", p.display())),
        None => {
            println!("{text}");
            Ok(())
        }
    }
}

/// Zenoh's runtimes (receive, accept, transmit, network, application) all on one worker thread,
/// unless the environment says otherwise: a bridge carries a few hundred small samples a second,
/// and every hand-over between Zenoh's own threads costs a wake-up. Measured on 127.0.0.1
/// (BENCHMARKS.md): raw Zenoh round trips halve, and each bridge's CPU share falls by a fifth.
const ZENOH_RUNTIME: &str = "(rx: (handover: app), acc: (handover: app), tx: (handover: app), net: (handover: app), app: (worker_threads: 1))";

fn main() {
    // before anything could start a thread that reads the environment
    if std::env::var_os("ZENOH_RUNTIME").is_none() {
        std::env::set_var("ZENOH_RUNTIME", ZENOH_RUNTIME);
    }
    let cli = Cli::parse();
    process::init_logging("teleop-link");
    process::install_signal_handlers();
    let code = match cli.cmd {
        Cmd::Bridge { side, config, prefix, connect, listen, seconds, stats_json, clock_offset_ms, die_with_parent } => {
            if die_with_parent {
                process::die_with_parent();
            }
            let side = match side {
                SideArg::Operator => Side::Operator,
                SideArg::Robot => Side::Robot,
            };
            let loaded = load(config.as_deref()).and_then(|(mut cfg, mut ipc)| {
                if let Some(p) = prefix {
                    ipc.prefix = p;
                    ipc.validate()?;
                }
                if let Some(c) = connect {
                    cfg.robot_endpoint = c;
                }
                if let Some(l) = listen {
                    cfg.robot_listen = l;
                }
                cfg.validate()?;
                certs::check(&cfg, side)?;
                Ok((cfg, ipc))
            });
            match loaded {
                Err(e) => config_error(&e),
                // a clock set back past this host's boot would read 0 for good (CLOCK_MONOTONIC
                // counts from boot): every stamp 0, no exchange the other side can use
                Ok(_) if !clock_offset_ms.is_finite() || clock_offset_ms * 1e6 + (shm_types::now_ns() as f64) < 60e9 => {
                    eprintln!(
                        "teleop-link: --clock-offset-ms {clock_offset_ms} sets this host's clock back before it booted ({:.0} s ago) or within a minute of it: give a later one",
                        shm_types::now_ns() as f64 * 1e-9
                    );
                    exit::CONFIG
                }
                Ok((cfg, ipc)) => {
                    let opts = bridge::Opts { side, cfg, ipc, seconds, clock_offset_ns: (clock_offset_ms * 1e6) as i64 };
                    match bridge::run(opts).and_then(|s| write_json(stats_json.as_ref(), &s)) {
                        Ok(()) => exit::OK,
                        Err(e) => {
                            tracing::error!("{e:#}");
                            eprintln!("teleop-link: {e:#}");
                            exit::IPC
                        }
                    }
                }
            }
        }
        Cmd::Relay { forward, rtt_ms, jitter_ms, loss, seed, seconds, stats_json, die_with_parent } => {
            if die_with_parent {
                process::die_with_parent();
            }
            let params = LinkParams::from_rtt_ms(rtt_ms, jitter_ms, loss).map_err(|e| ConfigError::new("--rtt-ms/--jitter-ms/--loss", e));
            let pairs: Result<Vec<(SocketAddr, SocketAddr)>, ConfigError> = forward
                .iter()
                .map(|f| {
                    let (l, t) = f.split_once('=').ok_or_else(|| ConfigError::new("--forward", format!("`{f}` is not LISTEN=TO")))?;
                    let parse = |a: &str| a.parse::<SocketAddr>().map_err(|e| ConfigError::new("--forward", format!("`{a}`: {e}")));
                    Ok((parse(l)?, parse(t)?))
                })
                .collect();
            match (params, pairs) {
                (Err(e), _) | (_, Err(e)) => config_error(&e),
                (Ok(p), Ok(pairs)) => {
                    let end = shm_types::now_ns() + (seconds.max(0.0) * 1e9) as u64;
                    let stop = move || process::stop_requested() || shm_types::now_ns() >= end;
                    match relay::run(&pairs, p, seed, &stop).and_then(|s| write_json(stats_json.as_ref(), &s)) {
                        Ok(()) => exit::OK,
                        Err(e) => {
                            eprintln!("teleop-link: {e:#}");
                            exit::INTERNAL
                        }
                    }
                }
            }
        }
        Cmd::RawZenoh { side, config, hz, seconds, warmup, json, die_with_parent } => {
            if die_with_parent {
                process::die_with_parent();
            }
            match load(config.as_deref()).and_then(|(cfg, _)| cfg.validate().map(|_| cfg)) {
                Err(e) => config_error(&e),
                Ok(cfg) => {
                    let r = match side {
                        SideArg::Robot => raw::echo(&cfg, &process::stop_requested),
                        SideArg::Operator => raw::ping(&cfg, hz, seconds, warmup).and_then(|r| write_json(json.as_ref(), &r)),
                    };
                    match r {
                        Ok(()) => exit::OK,
                        Err(e) => {
                            eprintln!("teleop-link: {e:#}");
                            exit::INTERNAL
                        }
                    }
                }
            }
        }
        Cmd::Certs { out, add: Some(name), cn, .. } => {
            let cn = cn.unwrap_or_else(|| name.clone());
            match certs::add(&out, &name, &cn, std::slice::from_ref(&cn)) {
                Ok(()) => {
                    println!("wrote {name}.pem/.key ({cn}) in {}", out.display());
                    exit::OK
                }
                Err(e) => {
                    eprintln!("teleop-link: {e:#}");
                    exit::CONFIG
                }
            }
        }
        Cmd::Certs { out, add: None, operator_cn, robot_cn, robot_hosts, .. } => {
            match certs::refuse_existing(&out).and_then(|_| certs::make(&out, &operator_cn, &robot_cn, &robot_hosts)) {
                Ok(()) => {
                    println!(
                        "wrote ca.pem, ca.key, operator.pem/.key ({operator_cn}), robot.pem/.key ({robot_cn}: {}) in {}",
                        robot_hosts.join(", "),
                        out.display()
                    );
                    exit::OK
                }
                Err(e) => {
                    eprintln!("teleop-link: {e:#}");
                    exit::CONFIG
                }
            }
        }
    };
    std::process::exit(code);
}
