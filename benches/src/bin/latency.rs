//! `teleop-latency`: the stack's latency, jitter and resource use in one run, against the raw
//! transports on the same machine (BENCHMARKS.md explains the method).
//!
//! ```text
//! teleop-latency [--seconds N] [--json FILE] [--rate-hz 1000] [--phases stack,raw,ros1,robot-sim,robot-ros1,jitter,view,same-tick,link]
//! teleop-latency --median-of RUN.json... [--json MEDIANS.json] [--markdown MEDIANS.md]
//! ```
//!
//! It starts everything it measures itself: the stack's binaries (beside this executable), an
//! echo peer (this executable again, hidden subcommands), `rosmaster`, `cyclictest`.

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use serde_json::{json, Value};
use shm_types::now_ns;
use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};
use teleop_benches::iox::{DriverView, Pinger, StylusSource};
use teleop_benches::procs::{self, Proc};
use teleop_benches::ros::{self, CmdVelListener, Master};
use teleop_benches::stats::{ratio, Summary};
use teleop_benches::{cyclictest, iox, rt};

#[derive(Parser)]
#[command(name = "teleop-latency", version, about = "Latency, jitter and resource harness of the teleoperation stack")]
#[command(args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    peer: Option<Peer>,
    /// measuring time of each phase (each round-trip mode, the jitter run, cyclictest), s
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// write the results as JSON here
    #[arg(long)]
    json: Option<PathBuf>,
    /// rate of the paced round trips and of the stylus stream, Hz (the haptic loop's 1 kHz)
    #[arg(long, default_value_t = 1000.0)]
    rate_hz: f64,
    /// SCHED_FIFO priority of the harness's paced loop and of cyclictest (the haptic loop's 80)
    #[arg(long, default_value_t = 80)]
    rt_priority: i32,
    /// the ROS 1 echo node: `roslibrust` (this executable), `rospy`, or `both` (ros1_us is
    /// then roslibrust's, ros1_rospy_us rospy's)
    #[arg(long, default_value = "both")]
    ros1_peer: String,
    /// phases to run, comma-separated: stack, raw, ros1, robot-sim, robot-ros1, jitter (the
    /// whole stack at 1 kHz: haptic period jitter, cyclictest, and each process's CPU share and
    /// peak RSS), view (the jitter run twice, side by side: without the live view, and with it
    /// serving one page in headless Chromium and a client that stops reading; the view's CPU
    /// share and RSS), same-tick (the jitter run with the haptic tick's answer wait off and on,
    /// then cyclictest: same-tick fraction, wait, jitter against cyclictest), link (round
    /// trips through the link's bridge pair on 127.0.0.1 against raw Zenoh between the same
    /// sessions), link-load (both bridges carrying what teleopd and robot-proxy publish at their
    /// rates, for --seconds: each bridge's CPU share and peak RSS)
    #[arg(long, value_delimiter = ',', default_value = "stack,raw,ros1,robot-sim,robot-ros1,jitter,same-tick,link,link-load")]
    phases: Vec<String>,
    /// rate of the link phase's round trips, Hz (below the bridges' 200 Hz, so that each
    /// command finds its slot open)
    #[arg(long, default_value_t = 100.0)]
    link_hz: f64,
    /// discarded start of each round-trip phase, s
    #[arg(long, default_value_t = 1.0)]
    warmup: f64,
    /// keep the work directory (child logs, stats files)
    #[arg(long)]
    keep: bool,
    /// measure nothing: the medians over these runs' `--json` files (written to `--json`,
    /// as markdown to `--markdown` and stdout)
    #[arg(long, num_args = 1.., value_name = "RUN_JSON")]
    median_of: Vec<PathBuf>,
    /// with --median-of: write the markdown report here too
    #[arg(long, requires = "median_of")]
    markdown: Option<PathBuf>,
}

#[derive(Subcommand)]
enum Peer {
    /// raw iceoryx2 echo peer (started by the harness)
    #[command(name = "__echo-iox", hide = true)]
    EchoIox {
        #[arg(long)]
        prefix: String,
        #[arg(long, default_value_t = 20.0)]
        deadline_ms: f64,
    },
    /// roslibrust echo node (started by the harness)
    #[command(name = "__echo-ros1", hide = true)]
    EchoRos1 {
        #[arg(long)]
        master: String,
    },
}

fn main() {
    let cli = Cli::parse();
    let r = match &cli.peer {
        Some(Peer::EchoIox { prefix, deadline_ms }) => iox::echo(prefix, Duration::from_secs_f64(deadline_ms / 1e3)),
        Some(Peer::EchoRos1 { master }) => ros::echo(master),
        None if !cli.median_of.is_empty() => median_of(&cli),
        None => harness(&cli),
    };
    if let Err(e) = r {
        eprintln!("teleop-latency: {e:#}");
        std::process::exit(1);
    }
}

fn median_of(cli: &Cli) -> Result<()> {
    let mut runs = Vec::new();
    for f in &cli.median_of {
        let text = std::fs::read_to_string(f).with_context(|| format!("read {}", f.display()))?;
        runs.push(serde_json::from_str::<Value>(&text).with_context(|| format!("{} is not JSON", f.display()))?);
    }
    let files: Vec<String> = cli.median_of.iter().map(|f| f.display().to_string()).collect();
    let m = teleop_benches::median::medians(&runs, &files);
    let md = teleop_benches::median::markdown(&m);
    print!("{md}");
    if let Some(p) = &cli.json {
        std::fs::write(p, serde_json::to_string_pretty(&m)?).with_context(|| format!("write {}", p.display()))?;
    }
    if let Some(p) = &cli.markdown {
        std::fs::write(p, &md).with_context(|| format!("write {}", p.display()))?;
    }
    Ok(())
}

/// One round-trip measurement in both modes.
#[derive(Default)]
struct Trip {
    free: Option<(Summary, u64)>,
    paced: Option<(Summary, u64)>,
}

struct Ctx<'a> {
    cli: &'a Cli,
    dir: PathBuf,
    n: u32,
    errors: serde_json::Map<String, Value>,
}

impl Ctx<'_> {
    fn prefix(&mut self, tag: &str) -> String {
        self.n += 1;
        format!("bench{}{}{}", std::process::id(), tag, self.n)
    }

    /// Starts a workspace binary `run --prefix P --die-with-parent …`, its output in a log file.
    fn start(&self, name: &str, prefix: &str, extra: &[&str], env: &[(&str, &str)]) -> Result<Proc> {
        let bin = procs::sibling(name)?;
        let log = std::fs::File::create(self.dir.join(format!("{name}-{prefix}.log")))?;
        let mut cmd = Command::new(bin);
        cmd.args(["run", "--prefix", prefix, "--die-with-parent"]).args(extra).stdout(log.try_clone()?).stderr(log);
        for (k, v) in env {
            cmd.env(k, v);
        }
        Proc::spawn(name, &mut cmd)
    }

    fn fail(&mut self, phase: &str, e: anyhow::Error) {
        eprintln!("teleop-latency: {phase}: {e:#}");
        self.errors.insert(phase.into(), json!(format!("{e:#}")));
    }
}

fn check_alive(procs: &mut [&mut Proc]) -> Result<()> {
    for p in procs.iter_mut() {
        if let Some(c) = p.exited() {
            bail!("{} exited early with code {c}", p.name);
        }
    }
    Ok(())
}

/// Round trips through whatever answers on `pinger`'s prefix for `seconds` after the warm-up:
/// back to back (`rate_hz` = 0, at normal priority: a spinning SCHED_FIFO thread would be
/// throttled) or paced at `rate_hz` under SCHED_FIFO `prio`, like the haptic loop.
fn iox_trips(pinger: &mut Pinger, rate_hz: f64, prio: i32, seconds: f64, warmup: f64, mut view: Option<&mut DriverView>) -> (Summary, u64) {
    let period = if rate_hz > 0.0 { (1e9 / rate_hz) as u64 } else { 0 };
    if period > 0 {
        if let Err(e) = rt::set_priority(prio) {
            eprintln!("teleop-latency: {e}: the paced loop runs at normal priority");
        }
    }
    let mut rtt = Vec::with_capacity(if period > 0 { (seconds * rate_hz) as usize + 16 } else { 1 << 20 });
    pinger.lost = 0;
    let start = now_ns();
    let t_measure = start + (warmup * 1e9) as u64;
    let t_end = t_measure + (seconds * 1e9) as u64;
    let mut next = start;
    let mut lost_in_warmup = 0;
    while now_ns() < t_end {
        if period > 0 {
            next += period;
            rt::sleep_until(next);
        }
        if let Some(v) = view.as_deref_mut() {
            v.poll();
        }
        let (s, r) = pinger.ping(Duration::from_millis(100));
        if let Some(v) = view.as_deref_mut() {
            v.stylus_stamps.insert(s.seq, s.stamp_ns);
        }
        if now_ns() < t_measure {
            lost_in_warmup += r.is_none() as u64;
            // the driver-side latencies of the warm-up do not count either
            if let Some(v) = view.as_deref_mut() {
                v.latencies_ns.clear();
            }
            continue;
        }
        if let Some(v) = r {
            rtt.push(v);
        }
        if period > 0 {
            let now = now_ns();
            if now > next + period {
                next = now - (now - next) % period;
            }
        }
    }
    let _ = rt::set_priority(0);
    (Summary::from_ns(&mut rtt), pinger.lost - lost_in_warmup)
}

fn stack_phase(cx: &mut Ctx, trip: &mut Trip, robot_sim: &mut Option<(Summary, u64)>) -> Result<()> {
    let cli = cx.cli;
    let p = cx.prefix("s");
    let mut proxy = cx.start("robot-proxy", &p, &[], &[])?;
    let mut teleopd = cx.start("teleopd", &p, &[], &[])?;
    let mut pinger = Pinger::open(&p, StylusSource::mock_motion())?;
    let mut view = DriverView::open(&pinger.ipc)?;
    if !pinger.wait_for_peer(Duration::from_secs(20)) {
        check_alive(&mut [&mut proxy, &mut teleopd])?;
        bail!("teleopd did not answer within 20 s");
    }
    trip.free = Some(iox_trips(&mut pinger, 0.0, 0, cli.seconds, cli.warmup, None));
    check_alive(&mut [&mut proxy, &mut teleopd])?;
    trip.paced = Some(iox_trips(&mut pinger, cli.rate_hz, cli.rt_priority, cli.seconds, cli.warmup, Some(&mut view)));
    check_alive(&mut [&mut proxy, &mut teleopd])?;
    *robot_sim = Some((Summary::from_ns(&mut view.latencies_ns), 0));
    teleopd.stop();
    proxy.stop();
    Ok(())
}

fn raw_phase(cx: &mut Ctx, trip: &mut Trip) -> Result<()> {
    let cli = cx.cli;
    let p = cx.prefix("r");
    let log = std::fs::File::create(cx.dir.join(format!("echo-iox-{p}.log")))?;
    let mut cmd = Command::new(std::env::current_exe()?);
    cmd.args(["__echo-iox", "--prefix", &p]).stdout(log.try_clone()?).stderr(log);
    let mut echo = Proc::spawn("iceoryx2 echo", &mut cmd)?;
    let mut pinger = Pinger::open(&p, StylusSource::mock_motion())?;
    if !pinger.wait_for_peer(Duration::from_secs(20)) {
        check_alive(&mut [&mut echo])?;
        bail!("the iceoryx2 echo peer did not answer within 20 s");
    }
    trip.free = Some(iox_trips(&mut pinger, 0.0, 0, cli.seconds, cli.warmup, None));
    trip.paced = Some(iox_trips(&mut pinger, cli.rate_hz, cli.rt_priority, cli.seconds, cli.warmup, None));
    check_alive(&mut [&mut echo])?;
    echo.stop();
    Ok(())
}

fn ros1_phase(cx: &mut Ctx, master: &Master, peer: &str, trip: &mut Trip) -> Result<()> {
    let cli = cx.cli;
    let mut echo = ros::start_echo(peer, master)?;
    let warm = Duration::from_secs_f64(cli.warmup);
    let r = ros::pings(&master.uri, cli.seconds, 0.0, warm);
    check_alive(&mut [&mut echo])?;
    let r = r?;
    trip.free = Some({
        let mut v = r.rtt_ns;
        (Summary::from_ns(&mut v), r.lost)
    });
    if let Err(e) = rt::set_priority(cli.rt_priority) {
        eprintln!("teleop-latency: {e}");
    }
    let r = ros::pings(&master.uri, cli.seconds, cli.rate_hz, warm);
    let _ = rt::set_priority(0);
    let r = r?;
    trip.paced = Some({
        let mut v = r.rtt_ns;
        (Summary::from_ns(&mut v), r.lost)
    });
    echo.stop();
    Ok(())
}

/// Stylus → robot command as the driver sees it, through teleopd and robot-proxy with the
/// `sim` or the `ros1` backend: the stylus steps between ±3 cm along x every 50 ms (drive
/// forward / backward), and each step's latency is the time until the driver gets the first
/// velocity command of the new sign — for ros1 a ROS subscriber of `cmd_vel` (the youBot
/// driver's place), for sim the proxy tick that applies it (its feedback names the command and
/// carries the tick's stamp).
fn robot_phase(cx: &mut Ctx, backend: &str, master: Option<&Master>) -> Result<(Summary, u64)> {
    let cli = cx.cli;
    let p = cx.prefix(if backend == "ros1" { "y" } else { "m" });
    let mut env: Vec<(&str, &str)> = Vec::new();
    let dir = master.map(|m| m.dir.to_string_lossy().into_owned()).unwrap_or_default();
    if let Some(m) = master {
        env = vec![("ROS_MASTER_URI", m.uri.as_str()), ("ROS_IP", "127.0.0.1"), ("ROS_HOSTNAME", "127.0.0.1"), ("ROS_HOME", dir.as_str())];
    }
    let mut proxy = cx.start("robot-proxy", &p, &["--backend", backend], &env)?;
    let mut teleopd = cx.start("teleopd", &p, &[], &[])?;
    let listener = match master {
        Some(m) => Some(CmdVelListener::start(&m.uri, "/cmd_vel")?),
        None => None,
    };
    let mut pinger = Pinger::open(&p, StylusSource::steps(0.03, Duration::from_millis(50))?)?;
    let mut view = DriverView::open(&pinger.ipc)?;
    let mut signs = iox::SeqRing::new();
    let period = (1e9 / cli.rate_hz) as u64;
    if let Err(e) = rt::set_priority(cli.rt_priority) {
        eprintln!("teleop-latency: {e}");
    }
    let start = now_ns();
    // the proxy registers with the master and the subscriptions connect in the background
    let t_measure = start + ((cli.warmup + if master.is_some() { 2.0 } else { 0.5 }) * 1e9) as u64;
    let t_end = t_measure + (cli.seconds * 1e9) as u64;
    let (mut next, mut last_sign, mut steps) = (start, 0.0, Vec::new());
    while now_ns() < t_end {
        next += period;
        rt::sleep_until(next);
        view.poll();
        let (s, sign) = pinger.source.sample(now_ns());
        pinger.publish(s);
        signs.insert(s.seq, (sign > 0.0) as u64);
        if sign != last_sign {
            if s.stamp_ns >= t_measure {
                steps.push((s.stamp_ns, sign));
            }
            last_sign = sign;
        }
        let now = now_ns();
        if now > next + period {
            next = now - (now - next) % period;
        }
    }
    let _ = rt::set_priority(0);
    let alive = check_alive(&mut [&mut proxy, &mut teleopd]);
    let msgs = match listener {
        Some(l) => l.finish()?,
        None => view.applied.iter().filter_map(|&(t, seq)| signs.get(seq).map(|up| (t, if up == 1 { 1.0 } else { -1.0 }))).collect(),
    };
    if let Err(e) = alive {
        let log = std::fs::read_to_string(cx.dir.join(format!("robot-proxy-{p}.log"))).unwrap_or_default();
        let last = log.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("").to_owned();
        bail!("{e:#} (robot-proxy: {last})");
    }
    teleopd.stop();
    proxy.stop();
    if msgs.is_empty() {
        bail!("no robot command reached the driver (is robot-proxy's {backend} backend connected?)");
    }
    let mut lat = iox::step_latencies(&steps, &msgs);
    let missed = steps.len() as u64 - lat.len() as u64;
    Ok((Summary::from_ns(&mut lat), missed))
}

struct Jitter {
    haptic: Value,
    jitter: Summary,
    resources: Value,
}

/// What the view phase adds to a jitter run: the view, a page open on it, a stalled client.
struct ViewLoad {
    view: Proc,
    browser: Option<Proc>,
    _stalled: Option<std::net::TcpStream>,
    profile: PathBuf,
}

impl ViewLoad {
    /// `teleop-lab view` on the stack's prefix, a headless Chromium with its page, and a
    /// WebSocket client that completes the handshake and never reads again.
    fn start(cx: &Ctx, prefix: &str) -> Result<ViewLoad> {
        use std::io::{BufRead, Write};
        let bin = procs::sibling("teleop-lab")?;
        let log = std::fs::File::create(cx.dir.join(format!("view-{prefix}.log")))?;
        let mut cmd = Command::new(bin);
        cmd.args(["view", "--prefix", prefix, "--listen", "127.0.0.1:0", "--die-with-parent"]).stdout(std::process::Stdio::piped()).stderr(log);
        let mut view = Proc::spawn("view", &mut cmd)?;
        let out = view.child.stdout.take().context("view stdout")?;
        let mut line = String::new();
        std::io::BufReader::new(out).read_line(&mut line)?;
        let url = line.split_whitespace().find(|w| w.starts_with("http://")).with_context(|| format!("the view printed no URL: {line:?}"))?.to_owned();
        let addr: std::net::SocketAddr = url.trim_start_matches("http://").trim_end_matches('/').parse()?;
        let profile = cx.dir.join(format!("chromium-{prefix}"));
        let browser = match procs::tool("chromium", "chromium") {
            Ok(chromium) => {
                let mut c = Command::new(chromium);
                c.args([
                    "--headless=new",
                    "--no-sandbox",
                    "--disable-gpu",
                    "--disable-dev-shm-usage",
                    "--no-first-run",
                    "--disable-background-networking",
                    "--window-size=1024,768",
                ])
                .arg(format!("--user-data-dir={}", profile.display()))
                .arg(&url)
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null());
                Some(Proc::spawn("chromium", &mut c)?)
            }
            Err(e) => {
                eprintln!("teleop-latency: {e}: the view runs without a page");
                None
            }
        };
        let mut s = std::net::TcpStream::connect(addr)?;
        write!(s, "GET /ws HTTP/1.1\r\nHost: {addr}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n")?;
        // the page loads and connects
        std::thread::sleep(Duration::from_secs(3));
        Ok(ViewLoad { view, browser, _stalled: Some(s), profile })
    }

    fn stop(mut self) {
        if let Some(b) = self.browser.as_mut() {
            b.stop();
        }
        self.view.stop();
        let _ = std::fs::remove_dir_all(&self.profile);
    }
}

fn percentiles(v: &Value) -> Option<Summary> {
    let f = |k: &str| v.get(k).and_then(Value::as_f64);
    Some(Summary { n: 0, min: f64::NAN, mean: f64::NAN, p50: f("p50")?, p99: f("p99")?, p999: f("p999")?, max: f("max")? })
}

/// The whole stack at 1 kHz (haptic-driver on the mock device, teleopd, robot-proxy on the
/// simulator) for `seconds`: the haptic loop's own period statistics, and each process's CPU
/// share and peak RSS from /proc.
/// `haptic_extra`: more arguments for haptic-driver (the same-tick phase's `--answer-wait-us`).
fn jitter_phase(cx: &mut Ctx, with_view: bool, haptic_extra: &[&str]) -> Result<Jitter> {
    let cli = cx.cli;
    let p = cx.prefix("j");
    let stats = cx.dir.join(format!("haptic-{p}.json"));
    let t_stats = cx.dir.join(format!("teleopd-{p}.json"));
    let secs = format!("{}", cli.seconds + cli.warmup);
    let mut proxy = cx.start("robot-proxy", &p, &[], &[])?;
    let mut teleopd = cx.start("teleopd", &p, &["--stats-json", t_stats.to_str().unwrap_or_default()], &[])?;
    std::thread::sleep(Duration::from_millis(300));
    let load = if with_view { Some(ViewLoad::start(cx, &p)?) } else { None };
    let t_start = Instant::now();
    let mut args = vec!["--seconds", &secs, "--stats-json", stats.to_str().unwrap_or_default()];
    args.extend_from_slice(haptic_extra);
    let mut haptic = cx.start("haptic-driver", &p, &args, &[])?;
    std::thread::sleep(Duration::from_secs_f64(cli.warmup));
    check_alive(&mut [&mut proxy, &mut teleopd, &mut haptic])?;
    let mut pids = vec![("haptic-driver", haptic.pid()), ("teleopd", teleopd.pid()), ("robot-proxy", proxy.pid())];
    if let Some(l) = &load {
        pids.push(("view", l.view.pid()));
        if let Some(b) = &l.browser {
            pids.push(("chromium (main process)", b.pid()));
        }
    }
    let snap = |pid: u32| procs::cpu_ticks(pid).map(|t| (t, Instant::now()));
    let t0: Vec<_> = pids.iter().map(|(_, pid)| snap(*pid)).collect();
    let until = t_start + Duration::from_secs_f64(cli.seconds + cli.warmup - 0.3);
    std::thread::sleep(until.saturating_duration_since(Instant::now()));
    let t1: Vec<_> = pids.iter().map(|(_, pid)| snap(*pid)).collect();
    let mut res = serde_json::Map::new();
    for (i, (name, pid)) in pids.iter().enumerate() {
        let cpu = match (t0[i], t1[i]) {
            (Some(a), Some(b)) => procs::cpu_percent(a, b),
            _ => f64::NAN,
        };
        let hwm = procs::status_kib(*pid, "VmHWM").map(|k| k as f64 / 1024.0).unwrap_or(f64::NAN);
        let rss = procs::status_kib(*pid, "VmRSS").map(|k| k as f64 / 1024.0).unwrap_or(f64::NAN);
        res.insert((*name).into(), json!({ "cpu_percent_of_one_core": cpu, "peak_rss_mib": hwm, "rss_mib": rss }));
    }
    let code = haptic.wait_exit(Duration::from_secs(10));
    if let Some(l) = load {
        l.stop();
    }
    teleopd.stop();
    proxy.stop();
    match code {
        Some(0) => {}
        Some(77) => bail!("haptic-driver refused to run without real-time scheduling (run the harness as root or with CAP_SYS_NICE + CAP_IPC_LOCK)"),
        other => bail!("haptic-driver ended with {other:?} (log: {})", cx.dir.join(format!("haptic-driver-{p}.log")).display()),
    }
    let text = std::fs::read_to_string(&stats).with_context(|| format!("haptic stats {}", stats.display()))?;
    let v: Value = serde_json::from_str(&text)?;
    let period = percentiles(&v["haptic_loop"]["period_us"]).context("haptic stats without haptic_loop.period_us")?;
    let nominal = 1e6 / 1000.0; // the default haptic.rate_hz
    let mut jitter = period.minus(nominal);
    jitter.n = v["haptic_loop"]["ticks"].as_u64().unwrap_or(0);
    let answer_path =
        std::fs::read_to_string(&t_stats).ok().and_then(|t| serde_json::from_str::<Value>(&t).ok()).map_or(Value::Null, |t| t["answer_path_us"].clone());
    Ok(Jitter {
        haptic: json!({
            "same_tick": v["haptic_loop"]["same_tick"],
            "teleopd_answer_path_us": answer_path,
            "period_us": v["haptic_loop"]["period_us"],
            "compute_us": v["haptic_loop"]["compute_us"],
            "ticks": v["haptic_loop"]["ticks"],
            "overruns": v["haptic_loop"]["overruns"],
            "realtime": v["realtime"],
            "rt_pool": v["rt_pool"],
            "telemetry_dropped": v["haptic_loop"]["telemetry_dropped"],
        }),
        jitter,
        resources: Value::Object(res),
    })
}

/// The link's scratch files and processes: a lab's certificates, a configuration per use (a
/// port pair of its own), the `teleop-link` children with their logs.
struct LinkRig {
    bin: PathBuf,
    dir: PathBuf,
    certs: PathBuf,
    key_prefix: String,
}

impl LinkRig {
    fn new(cx: &Ctx) -> Result<LinkRig> {
        let bin = procs::sibling("teleop-link")?;
        let certs = cx.dir.join("link-certs");
        if !certs.join("ca.pem").exists() {
            let st = Command::new(&bin).args(["certs", "--out"]).arg(&certs).stdout(std::process::Stdio::null()).status()?;
            if !st.success() {
                bail!("teleop-link certs failed");
            }
        }
        Ok(LinkRig { bin, dir: cx.dir.clone(), certs, key_prefix: format!("bench{}", std::process::id()) })
    }

    fn config(&self, name: &str) -> Result<String> {
        let p = self.dir.join(name);
        std::fs::write(&p, teleop_benches::link::config_text(&self.certs, &self.key_prefix, teleop_benches::link::udp_port_pair()?))?;
        Ok(p.display().to_string())
    }

    fn spawn(&self, name: &str, args: &[&str]) -> Result<Proc> {
        let log = std::fs::File::create(self.dir.join(format!("{}.log", name.replace(' ', "-"))))?;
        let mut cmd = Command::new(&self.bin);
        cmd.args(args).arg("--die-with-parent").stdout(log.try_clone()?).stderr(log);
        Proc::spawn(name, &mut cmd)
    }

    /// Both stations' bridges on prefixes `po` and `pr`: (operator, robot, their stats files).
    fn bridges(&self, tag: &str, po: &str, pr: &str) -> Result<(Proc, Proc, PathBuf, PathBuf)> {
        let cfg = self.config(&format!("link-{tag}.toml"))?;
        let (so, sr) = (self.dir.join(format!("bridge-operator-{tag}.json")), self.dir.join(format!("bridge-robot-{tag}.json")));
        let robot = self.spawn(
            &format!("robot bridge {tag}"),
            &["bridge", "--side", "robot", "--config", &cfg, "--prefix", pr, "--stats-json", &sr.display().to_string()],
        )?;
        let operator = self.spawn(
            &format!("operator bridge {tag}"),
            &["bridge", "--side", "operator", "--config", &cfg, "--prefix", po, "--stats-json", &so.display().to_string()],
        )?;
        Ok((operator, robot, so, sr))
    }
}

fn read_json(p: &std::path::Path) -> Value {
    std::fs::read_to_string(p).ok().and_then(|t| serde_json::from_str::<Value>(&t).ok()).unwrap_or(Value::Null)
}

/// A process's CPU ticks, and when they were read.
type Snap = Option<(u64, Instant)>;

/// CPU share over a span and peak RSS of each (name, pid), from two snapshots.
struct CpuSpan(Vec<(&'static str, u32, Snap)>);

impl CpuSpan {
    fn start(procs_: &[(&'static str, u32)]) -> CpuSpan {
        CpuSpan(procs_.iter().map(|(n, pid)| (*n, *pid, procs::cpu_ticks(*pid).map(|t| (t, Instant::now())))).collect())
    }
    fn end(&self) -> serde_json::Map<String, Value> {
        let mut res = serde_json::Map::new();
        for (name, pid, a) in &self.0 {
            let b = procs::cpu_ticks(*pid).map(|t| (t, Instant::now()));
            let cpu = match (a, b) {
                (Some(a), Some(b)) => procs::cpu_percent(*a, b),
                _ => f64::NAN,
            };
            let hwm = procs::status_kib(*pid, "VmHWM").map(|k| k as f64 / 1024.0).unwrap_or(f64::NAN);
            res.insert((*name).into(), json!({ "cpu_percent_of_one_core": cpu, "peak_rss_mib": hwm }));
        }
        res
    }
}

/// The link's bridges (issue 25): round trips at `--link-hz` on 127.0.0.1, first raw Zenoh
/// between the two stations' sessions (`teleop-link raw-zenoh`, as Zenoh's own z_ping/z_pong:
/// the same QUIC and mutual TLS, keys, QoS and frame sizes), then through the bridge pair (a
/// command published and notified on the operator station's iceoryx2 prefix, carried by both
/// bridges, answered on the robot station's prefix by a feedback naming it, carried back). The
/// bridges' CPU share and peak RSS are taken over the measured span.
fn link_phase(cx: &mut Ctx) -> Result<Value> {
    use std::sync::atomic::{AtomicBool, Ordering};
    use teleop_benches::link::{self, LinkPinger};
    let cli = cx.cli;
    let (po, pr) = (cx.prefix("lo"), cx.prefix("lr"));
    let rig = LinkRig::new(cx)?;
    let (hz, secs, warm) = (format!("{}", cli.link_hz), format!("{}", cli.seconds), cli.warmup.max(2.0));

    let raw_cfg = rig.config("link-raw.toml")?;
    let mut echo = rig.spawn("raw zenoh echo", &["raw-zenoh", "--side", "robot", "--config", &raw_cfg])?;
    let raw_json = cx.dir.join("raw-zenoh.json");
    let rj = raw_json.display().to_string();
    let mut ping = rig.spawn(
        "raw zenoh ping",
        &["raw-zenoh", "--side", "operator", "--config", &raw_cfg, "--hz", &hz, "--seconds", &secs, "--warmup", &format!("{warm}"), "--json", &rj],
    )?;
    let code = ping.wait_exit(Duration::from_secs_f64(cli.seconds + warm + 30.0));
    check_alive(&mut [&mut echo])?;
    echo.stop();
    if code != Some(0) {
        ping.stop();
        bail!("teleop-link raw-zenoh (operator) ended with {code:?}");
    }
    let raw = read_json(&raw_json);
    let mut raw_ns: Vec<u64> = raw["rtt_ns"].as_array().map(|a| a.iter().filter_map(Value::as_u64).collect()).unwrap_or_default();
    let raw_s = (Summary::from_ns(&mut raw_ns), raw["lost"].as_u64().unwrap_or(0));

    let (mut operator, mut robot, so, sr) = rig.bridges("trips", &po, &pr)?;
    let stop = std::sync::Arc::new(AtomicBool::new(false));
    let echo = link::echo(pr.clone(), stop.clone());
    let measured = (|| -> Result<_> {
        let mut pinger = LinkPinger::open(&po)?;
        let up = Instant::now() + Duration::from_secs(30);
        while pinger.ping(Duration::from_millis(100)).is_none() {
            check_alive(&mut [&mut robot, &mut operator])?;
            if Instant::now() > up {
                bail!("no round trip through the bridges within 30 s");
            }
        }
        let period = (1e9 / cli.link_hz) as u64;
        let start = now_ns();
        let t_measure = start + (warm * 1e9) as u64;
        let t_end = t_measure + (cli.seconds * 1e9) as u64;
        let (mut next, mut rtt, mut lost) = (start, Vec::new(), 0u64);
        let mut span = None;
        while now_ns() < t_end {
            next += period;
            rt::sleep_until(next);
            let r = pinger.ping(Duration::from_millis(100));
            if now_ns() < t_measure {
                continue;
            }
            span.get_or_insert_with(|| CpuSpan::start(&[("operator bridge", operator.pid()), ("robot bridge", robot.pid())]));
            match r {
                Some(v) => rtt.push(v),
                None => lost += 1,
            }
        }
        Ok(((Summary::from_ns(&mut rtt), lost), span.map(|s| s.end()).unwrap_or_default()))
    })();
    stop.store(true, Ordering::Relaxed);
    let _ = echo.join();
    check_alive(&mut [&mut robot, &mut operator])?;
    operator.stop();
    robot.stop();
    let (bridged, res) = measured?;
    let wakes = |v: &Value| json!({ "by_event": v["woken_by_event"], "by_timer": v["woken_by_timer"] });
    Ok(json!({
        "rate_hz": cli.link_hz,
        "raw_zenoh_us": sj(&Some(raw_s)),
        "bridge_pair_us": sj(&Some(bridged)),
        "ratios": {
            "bridge_over_raw_p50": ratio(bridged.0.p50, raw_s.0.p50),
            "bridge_over_raw_p99": ratio(bridged.0.p99, raw_s.0.p99),
        },
        "resources": res,
        "sender_wakes": { "operator": wakes(&read_json(&so)), "robot": wakes(&read_json(&sr)) },
    }))
}

/// The bridges' cost in a run (issue 25: at most 5 % of a core and 30 MiB each at 200 Hz): both
/// carry what the stations publish at their own rates ([`teleop_benches::link::stations`]:
/// teleopd's commands at 1 kHz, robot-proxy's feedback and truth at `robot.rate_hz`, 100 Hz,
/// and its scans at 10 Hz) at the configured link rates, for `--seconds` after the warm-up.
fn link_load_phase(cx: &mut Ctx) -> Result<Value> {
    use std::sync::atomic::{AtomicBool, Ordering};
    let cli = cx.cli;
    let (po, pr) = (cx.prefix("wo"), cx.prefix("wr"));
    let rig = LinkRig::new(cx)?;
    let (mut operator, mut robot, so, sr) = rig.bridges("load", &po, &pr)?;
    let stop = std::sync::Arc::new(AtomicBool::new(false));
    let robot_hz = 100.0;
    let stations = teleop_benches::link::stations(po.clone(), pr.clone(), robot_hz, stop.clone());
    std::thread::sleep(Duration::from_secs_f64(cli.warmup.max(3.0)));
    let span = CpuSpan::start(&[("operator bridge", operator.pid()), ("robot bridge", robot.pid())]);
    std::thread::sleep(Duration::from_secs_f64(cli.seconds));
    let mut res = span.end();
    stop.store(true, Ordering::Relaxed);
    let _ = stations.join();
    check_alive(&mut [&mut robot, &mut operator])?;
    operator.stop();
    robot.stop();
    for (name, st) in [("operator bridge", read_json(&so)), ("robot bridge", read_json(&sr))] {
        let sent: u64 = st["outbound"].as_array().map(|a| a.iter().filter_map(|c| c["sent"].as_u64()).sum()).unwrap_or(0);
        if let Some(v) = res.get_mut(name) {
            v["sent"] = json!(sent);
            v["woken_by_event"] = st["woken_by_event"].clone();
            v["woken_by_timer"] = st["woken_by_timer"].clone();
        }
    }
    Ok(json!({ "robot_hz": robot_hz, "resources": res }))
}

fn row(name: &str, s: &Option<(Summary, u64)>, lost_label: &str) {
    match s {
        Some((s, lost)) => println!(
            "  {name:<34} {:>8} {:>9.1} {:>9.1} {:>9.1} {:>9.1}   {lost_label}{}",
            s.n,
            s.p50,
            s.p99,
            s.p999,
            s.max,
            if lost_label.is_empty() { String::new() } else { lost.to_string() }
        ),
        None => println!("  {name:<34} {:>8}", "-"),
    }
}

fn sj(s: &Option<(Summary, u64)>) -> Value {
    match s {
        Some((s, lost)) => {
            let mut v = serde_json::to_value(s).unwrap_or(Value::Null);
            v["lost"] = json!(lost);
            v
        }
        None => Value::Null,
    }
}

fn ratios(stack: &Option<(Summary, u64)>, raw: &Option<(Summary, u64)>, ros1: &Option<(Summary, u64)>) -> Value {
    let g = |s: &Option<(Summary, u64)>, f: fn(&Summary) -> f64| s.as_ref().map(|(s, _)| f(s)).unwrap_or(f64::NAN);
    json!({
        "stack_over_raw_p50": ratio(g(stack, |s| s.p50), g(raw, |s| s.p50)),
        "stack_over_raw_p99": ratio(g(stack, |s| s.p99), g(raw, |s| s.p99)),
        "ros1_over_stack_p99": ratio(g(ros1, |s| s.p99), g(stack, |s| s.p99)),
    })
}

fn machine() -> Value {
    let uname = Command::new("uname").arg("-srvm").output().map(|o| String::from_utf8_lossy(&o.stdout).trim().to_owned()).unwrap_or_default();
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0);
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .unwrap_or_default()
        .lines()
        .find_map(|l| l.strip_prefix("model name").map(|v| v.trim_start_matches([' ', '\t', ':']).to_owned()))
        .unwrap_or_default();
    let governor = std::fs::read_to_string("/sys/devices/system/cpu/cpu0/cpufreq/scaling_governor")
        .map(|s| s.trim().to_owned())
        .unwrap_or_else(|_| "none (no cpufreq in this guest)".into());
    let date =
        Command::new("date").arg("-u").arg("+%Y-%m-%dT%H:%M:%SZ").output().map(|o| String::from_utf8_lossy(&o.stdout).trim().to_owned()).unwrap_or_default();
    json!({ "kernel": uname, "cores": cores, "cpu": model, "governor": governor, "date": date })
}

fn harness(cli: &Cli) -> Result<()> {
    let known = ["stack", "raw", "ros1", "robot-sim", "robot-ros1", "jitter", "view", "same-tick", "link", "link-load"];
    for p in &cli.phases {
        if !known.contains(&p.as_str()) {
            bail!("unknown phase `{p}` (known: {})", known.join(", "));
        }
    }
    if !(cli.seconds > 0.0 && cli.rate_hz > 0.0) {
        bail!("--seconds and --rate-hz must be positive");
    }
    let want = |p: &str| cli.phases.iter().any(|q| q == p);
    // Fail early, and say what is missing.
    for name in ["teleopd", "robot-proxy", "haptic-driver"] {
        procs::sibling(name)?;
    }
    if want("ros1") || want("robot-ros1") {
        procs::tool("rosmaster", "python3-rosmaster")?;
    }
    if want("jitter") || want("same-tick") {
        procs::tool("cyclictest", "rt-tests")?;
    }
    if want("view") {
        procs::sibling("teleop-lab")?;
    }
    if want("link") || want("link-load") {
        procs::sibling("teleop-link")?;
    }
    let dir = std::env::temp_dir().join(format!("teleop-latency-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let load_before = procs::loadavg();
    println!(
        "teleop-latency: {} s per phase, paced at {} Hz, SCHED_FIFO {}, load average {:.2} {:.2} {:.2}",
        cli.seconds, cli.rate_hz, cli.rt_priority, load_before[0], load_before[1], load_before[2]
    );
    let mut cx = Ctx { cli, dir: dir.clone(), n: 0, errors: serde_json::Map::new() };

    let (mut stack, mut raw, mut ros1, mut ros1_py) = (Trip::default(), Trip::default(), Trip::default(), Trip::default());
    let peers: Vec<&str> = match cli.ros1_peer.as_str() {
        "both" => vec!["roslibrust", "rospy"],
        "roslibrust" => vec!["roslibrust"],
        "rospy" => vec!["rospy"],
        other => bail!("unknown --ros1-peer `{other}` (roslibrust, rospy or both)"),
    };
    let (mut robot_age, mut robot_sim, mut robot_ros1) = (None, None, None);
    if want("stack") {
        println!("  stack: teleopd + robot-proxy (sim) ...");
        if let Err(e) = stack_phase(&mut cx, &mut stack, &mut robot_age) {
            cx.fail("stack", e);
        }
    }
    if want("robot-sim") {
        println!("  stylus steps -> robot command applied by robot-proxy's sim backend ...");
        match robot_phase(&mut cx, "sim", None) {
            Ok(r) => robot_sim = Some(r),
            Err(e) => cx.fail("robot-sim", e),
        }
    }
    if want("raw") {
        println!("  raw iceoryx2 echo ...");
        if let Err(e) = raw_phase(&mut cx, &mut raw) {
            cx.fail("raw", e);
        }
    }
    if want("ros1") || want("robot-ros1") {
        match Master::start(&dir.join("ros")) {
            Err(e) => cx.fail("ros1", e),
            Ok(master) => {
                if want("ros1") {
                    for (i, peer) in peers.iter().enumerate() {
                        println!("  ROS 1 round trip ({peer} echo) ...");
                        let trip = if i == 0 { &mut ros1 } else { &mut ros1_py };
                        if let Err(e) = ros1_phase(&mut cx, &master, peer, trip) {
                            cx.fail(&format!("ros1 ({peer})"), e);
                        }
                    }
                }
                if want("robot-ros1") {
                    println!("  stylus -> cmd_vel through robot-proxy's ros1 backend ...");
                    match robot_phase(&mut cx, "ros1", Some(&master)) {
                        Ok(r) => robot_ros1 = Some(r),
                        Err(e) => cx.fail("robot-ros1", e),
                    }
                }
            }
        }
    }
    let (mut jit, mut cyc) = (None, None);
    if want("jitter") {
        println!("  full stack at 1 kHz: haptic loop period, CPU, RSS ...");
        match jitter_phase(&mut cx, false, &[]) {
            Ok(j) => jit = Some(j),
            Err(e) => cx.fail("jitter", e),
        }
        println!("  cyclictest ...");
        match cyclictest::run(cli.rt_priority, (1e6 / 1000.0) as u64, (cli.seconds * 1000.0) as u64, None) {
            Ok((s, cmd)) => cyc = Some((s, cmd)),
            Err(e) => cx.fail("cyclictest", e),
        }
    }
    // The view's phase: the same jitter run without and with the view, one after the other.
    let mut views: Option<(Jitter, Jitter)> = None;
    if want("view") {
        println!("  full stack at 1 kHz, without and with the live view (a page open, a stalled client) ...");
        match jitter_phase(&mut cx, false, &[]).and_then(|a| Ok((a, jitter_phase(&mut cx, true, &[])?))) {
            Ok(v) => views = Some(v),
            Err(e) => cx.fail("view", e),
        }
    }
    // Same-tick closure: the stack at 1 kHz with the wait off and on (the configured budget),
    // one after the other, and cyclictest after them, all against the same floor.
    let mut same_tick = Value::Null;
    if want("same-tick") {
        println!("  full stack at 1 kHz, same-tick wait off and on, then cyclictest ...");
        let r = jitter_phase(&mut cx, false, &["--answer-wait-us", "0"]).and_then(|off| {
            let on = jitter_phase(&mut cx, false, &[])?;
            let (cyc, _) = cyclictest::run(cli.rt_priority, (1e6 / 1000.0) as u64, (cli.seconds * 1000.0) as u64, None)?;
            Ok((off, on, cyc))
        });
        match r {
            Ok((off, on, cyc)) => {
                let side = |j: &Jitter| {
                    let st = &j.haptic["same_tick"];
                    json!({
                        "fraction": st["fraction"],
                        "misses": st["misses"],
                        "live_ticks": st["live_ticks"],
                        "wait_us": st["wait_us"],
                        "lag_ticks": st["lag_ticks"],
                        "budget_us": st["budget_us"],
                        "mode": st["mode"],
                        "jitter_us": sj(&Some((j.jitter, 0))),
                        "jitter_over_cyclictest_p999": ratio(j.jitter.p999, cyc.p999),
                        "overruns": j.haptic["overruns"],
                        "teleopd_answer_path_us": j.haptic["teleopd_answer_path_us"],
                        "resources": j.resources,
                    })
                };
                println!();
                println!("  {:<34} {:>9} {:>9} {:>9} {:>12} {:>12}", "same-tick closure", "fraction", "wait p50", "wait p99", "jitter p99.9", "/cyclictest");
                for (name, j) in [("wait off", &off), ("wait on", &on)] {
                    let st = &j.haptic["same_tick"];
                    let f = |k: &str| st["wait_us"][k].as_f64().unwrap_or(f64::NAN);
                    println!(
                        "  {name:<34} {:>9.4} {:>9.1} {:>9.1} {:>12.1} {:>12.2}",
                        st["fraction"].as_f64().unwrap_or(f64::NAN),
                        f("p50"),
                        f("p99"),
                        j.jitter.p999,
                        ratio(j.jitter.p999, cyc.p999)
                    );
                }
                println!("  cyclictest p99.9 {:.1} us", cyc.p999);
                same_tick = json!({ "off": side(&off), "on": side(&on), "cyclictest_us": sj(&Some((cyc, 0))) });
            }
            Err(e) => cx.fail("same-tick", e),
        }
    }
    let mut link_out = Value::Null;
    if want("link") {
        println!("  the link: raw Zenoh, then the bridge pair, on 127.0.0.1 at {} Hz ...", cli.link_hz);
        match link_phase(&mut cx) {
            Ok(v) => link_out = v,
            Err(e) => cx.fail("link", e),
        }
    }
    let mut link_load = Value::Null;
    if want("link-load") {
        println!("  the link's bridges carrying a run's channels at their rates ...");
        match link_load_phase(&mut cx) {
            Ok(v) => link_load = v,
            Err(e) => cx.fail("link-load", e),
        }
    }
    let load_after = procs::loadavg();

    println!();
    println!("  {:<34} {:>8} {:>9} {:>9} {:>9} {:>9}", "round trip / latency (us)", "n", "p50", "p99", "p99.9", "max");
    row("stack stylus->force, free", &stack.free, "lost ");
    row("raw iceoryx2, free", &raw.free, "lost ");
    row(&format!("ROS 1 ({}), free", peers[0]), &ros1.free, "lost ");
    if peers.len() > 1 {
        row(&format!("ROS 1 ({}), free", peers[1]), &ros1_py.free, "lost ");
    }
    row(&format!("stack stylus->force, {} Hz", cli.rate_hz), &stack.paced, "lost ");
    row(&format!("raw iceoryx2, {} Hz", cli.rate_hz), &raw.paced, "lost ");
    row(&format!("ROS 1 ({}), {} Hz", peers[0], cli.rate_hz), &ros1.paced, "lost ");
    if peers.len() > 1 {
        row(&format!("ROS 1 ({}), {} Hz", peers[1], cli.rate_hz), &ros1_py.paced, "lost ");
    }
    row("stylus age at sim driver tick", &robot_age, "");
    row("stylus step->sim driver", &robot_sim, "missed ");
    row("stylus step->cmd_vel, ros1 driver", &robot_ros1, "missed ");
    let jitter_s = jit.as_ref().map(|j| (j.jitter, 0));
    let cyc_s = cyc.as_ref().map(|(s, _)| (*s, 0));
    row("haptic period - 1000 us", &jitter_s, "");
    row("cyclictest latency", &cyc_s, "");
    let mut free_r = ratios(&stack.free, &raw.free, &ros1.free);
    let mut paced_r = ratios(&stack.paced, &raw.paced, &ros1.paced);
    if peers.len() > 1 {
        free_r["ros1_rospy_over_stack_p99"] = ratios(&stack.free, &raw.free, &ros1_py.free)["ros1_over_stack_p99"].clone();
        paced_r["ros1_rospy_over_stack_p99"] = ratios(&stack.paced, &raw.paced, &ros1_py.paced)["ros1_over_stack_p99"].clone();
    }
    let jr = ratio(jitter_s.map(|s| s.0.p999).unwrap_or(f64::NAN), cyc_s.map(|s| s.0.p999).unwrap_or(f64::NAN));
    let f = |v: &Value, k: &str| v[k].as_f64().map(|x| format!("{x:.2}")).unwrap_or_else(|| "-".into());
    println!();
    println!("  ratios (targets)                   free      {} Hz", cli.rate_hz);
    println!("  stack/raw p50                 {:>9} {:>9}", f(&free_r, "stack_over_raw_p50"), f(&paced_r, "stack_over_raw_p50"));
    println!("  stack/raw p99    (<= 1.25)    {:>9} {:>9}", f(&free_r, "stack_over_raw_p99"), f(&paced_r, "stack_over_raw_p99"));
    println!("  ROS 1/stack p99  (>= 10)      {:>9} {:>9}   ({})", f(&free_r, "ros1_over_stack_p99"), f(&paced_r, "ros1_over_stack_p99"), peers[0]);
    if peers.len() > 1 {
        println!(
            "  ROS 1/stack p99  (>= 10)      {:>9} {:>9}   ({})",
            f(&free_r, "ros1_rospy_over_stack_p99"),
            f(&paced_r, "ros1_rospy_over_stack_p99"),
            peers[1]
        );
    }
    println!("  jitter/cyclictest p99.9 (<= 1.2)  {}", if jr.is_nan() { "-".into() } else { format!("{jr:.2}") });
    if let Some(j) = &jit {
        println!();
        println!("  per process at 1 kHz (targets <= 5 % of a core, <= 20 MiB)");
        if let Value::Object(m) = &j.resources {
            for (name, v) in m {
                println!(
                    "  {name:<16} CPU {:>6.2} %   peak RSS {:>7.1} MiB",
                    v["cpu_percent_of_one_core"].as_f64().unwrap_or(f64::NAN),
                    v["peak_rss_mib"].as_f64().unwrap_or(f64::NAN)
                );
            }
        }
        println!("  haptic loop: compute {} us, overruns {}, rt pool {}", j.haptic["compute_us"], j.haptic["overruns"], j.haptic["rt_pool"]);
    }
    if let Some((without, with)) = &views {
        println!();
        println!("  haptic period - 1000 us           {:>8} {:>9} {:>9} {:>9} {:>9}", "n", "p50", "p99", "p99.9", "max");
        row("without the view", &Some((without.jitter, 0)), "");
        row("with the view, a page, a stalled one", &Some((with.jitter, 0)), "");
        if let Some(v) = with.resources.get("view") {
            println!(
                "  view: CPU {:.2} % of a core, RSS {:.1} MiB (peak {:.1} MiB) with one page open (targets <= 5 %, <= 50 MiB)",
                v["cpu_percent_of_one_core"].as_f64().unwrap_or(f64::NAN),
                v["rss_mib"].as_f64().unwrap_or(f64::NAN),
                v["peak_rss_mib"].as_f64().unwrap_or(f64::NAN)
            );
        }
    }
    if !link_out.is_null() {
        let s = |k: &str| serde_json::from_value::<Summary>(link_out[k].clone()).ok().map(|s| (s, link_out[k]["lost"].as_u64().unwrap_or(0)));
        println!();
        println!("  {:<34} {:>8} {:>9} {:>9} {:>9} {:>9}", format!("link round trip, {} Hz (us)", cli.link_hz), "n", "p50", "p99", "p99.9", "max");
        row("raw Zenoh (QUIC, mTLS)", &s("raw_zenoh_us"), "lost ");
        row("bridge pair (iceoryx2 both ends)", &s("bridge_pair_us"), "lost ");
        let f = |k: &str| link_out["ratios"][k].as_f64().map(|x| format!("{x:.2}")).unwrap_or_else(|| "-".into());
        println!("  bridge pair / raw Zenoh: p50 {}, p99 {} (target p99 <= 1.2)", f("bridge_over_raw_p50"), f("bridge_over_raw_p99"));
        if let Value::Object(m) = &link_out["resources"] {
            for (name, v) in m {
                println!(
                    "  {name:<16} CPU {:>6.2} %   peak RSS {:>7.1} MiB",
                    v["cpu_percent_of_one_core"].as_f64().unwrap_or(f64::NAN),
                    v["peak_rss_mib"].as_f64().unwrap_or(f64::NAN)
                );
            }
        }
    }
    if let Value::Object(m) = &link_load["resources"] {
        println!();
        println!(
            "  the bridges carrying a run's channels (commands 1 kHz, feedback and truth {} Hz, scans 10 Hz; targets <= 5 %, <= 30 MiB)",
            link_load["robot_hz"]
        );
        for (name, v) in m {
            println!(
                "  {name:<16} CPU {:>6.2} %   peak RSS {:>7.1} MiB   sent {}",
                v["cpu_percent_of_one_core"].as_f64().unwrap_or(f64::NAN),
                v["peak_rss_mib"].as_f64().unwrap_or(f64::NAN),
                v["sent"]
            );
        }
    }
    for (k, v) in &cx.errors {
        println!("  ! {k}: {}", v.as_str().unwrap_or_default());
    }

    let mut ratios_all = free_r.clone();
    ratios_all["jitter_over_cyclictest_p999"] = json!(jr);
    let out = json!({
        "stack_us": sj(&stack.free),
        "raw_iceoryx2_us": sj(&raw.free),
        "ros1_us": sj(&ros1.free),
        "ros1_rospy_us": sj(&ros1_py.free),
        "jitter_us": sj(&jitter_s),
        "cyclictest_us": sj(&cyc_s),
        "ratios": ratios_all,
        "paced": {
            "rate_hz": cli.rate_hz,
            "stack_us": sj(&stack.paced),
            "raw_iceoryx2_us": sj(&raw.paced),
            "ros1_us": sj(&ros1.paced),
            "ros1_rospy_us": sj(&ros1_py.paced),
            "ratios": paced_r,
        },
        "robot_command_us": { "sim_step": sj(&robot_sim), "ros1_step": sj(&robot_ros1), "sim_sample_age": sj(&robot_age) },
        "haptic": jit.as_ref().map(|j| j.haptic.clone()).unwrap_or(Value::Null),
        "resources": jit.as_ref().map(|j| j.resources.clone()).unwrap_or(Value::Null),
        "cyclictest_command": cyc.as_ref().map(|(_, c)| c.clone()),
        "view": views.as_ref().map(|(a, b)| json!({
            "jitter_without_us": sj(&Some((a.jitter, 0))),
            "jitter_with_us": sj(&Some((b.jitter, 0))),
            "haptic_without": a.haptic,
            "haptic_with": b.haptic,
            "resources_with": b.resources,
        })),
        "same_tick": same_tick,
        "link": link_out,
        "link_load": link_load,
        "settings": { "seconds": cli.seconds, "rate_hz": cli.rate_hz, "link_hz": cli.link_hz, "rt_priority": cli.rt_priority, "ros1_peer": cli.ros1_peer, "warmup_s": cli.warmup, "phases": cli.phases },
        "machine": machine(),
        "load_average": { "before": load_before, "after": load_after },
        "errors": cx.errors,
    });
    if let Some(path) = &cli.json {
        std::fs::write(path, serde_json::to_string_pretty(&out)?).with_context(|| format!("write {}", path.display()))?;
        println!("\n  JSON written to {}", path.display());
    }
    if cli.keep {
        println!("  logs kept in {}", dir.display());
    } else {
        let _ = std::fs::remove_dir_all(&dir);
    }
    Ok(())
}
