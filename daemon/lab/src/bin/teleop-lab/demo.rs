//! `teleopd demo`: the whole stack as three child processes on a private service prefix, the
//! live view beside them (a fourth process, `teleopd view`), a status line, and a JSON summary
//! of what flowed.
//!
//! What a person reads: on a terminal one status line, rewritten in place; elsewhere (a file, a
//! pipe) a plain line every few seconds and no colour. The processes' own output goes to a log
//! file whose path is printed; their warnings and errors (and anything that is not an INFO log
//! line, such as a configuration error) show as well.

use anyhow::{bail, Context, Result};
use crossbeam_channel::{Receiver, Sender};
use serde_json::{json, Value};
use shm_types::ipc::{Inbox, Ipc};
use shm_types::process::{self, exit};
use shm_types::{Engagement, ForceCommand, HapticStats, MapperStatus, RobotCommand, RobotFeedback, SimTruth, StylusState};
use std::fs::File;
use std::io::{BufRead, BufReader, IsTerminal, Read, Write};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use teleop_lab::task::{Phase, TaskMonitor};

pub struct DemoArgs {
    pub config: Option<PathBuf>,
    pub seconds: f64,
    pub summary_json: Option<PathBuf>,
    /// extra arguments for each child, by process name
    pub haptic_args: Vec<String>,
    pub mapping_args: Vec<String>,
    pub robot_args: Vec<String>,
    pub prefix: Option<String>,
    /// the robot is the simulator: score the task and stop when it is done
    pub task: bool,
    /// serve the live view here (None: no view)
    pub view: Option<SocketAddr>,
    /// the processes' log file (None: in the temporary directory)
    pub log: Option<PathBuf>,
    /// the two stations apart, linked by Zenoh through an emulated link (None: one host, one
    /// prefix)
    pub link: Option<crate::demo_link::LinkArgs>,
}

/// What the demo prints on stderr: a status line kept in place on a terminal (cleared before
/// any other line), plain lines when stderr is a file or a pipe.
struct Console {
    tty: bool,
    shown: bool,
}

impl Console {
    fn new() -> Self {
        Self { tty: std::io::stderr().is_terminal(), shown: false }
    }

    fn say(&mut self, line: &str) {
        let mut e = std::io::stderr().lock();
        if self.shown {
            let _ = write!(e, "\r\x1b[2K");
            self.shown = false;
        }
        let _ = writeln!(e, "{line}");
    }

    /// The status line; on a terminal narrower than `line`, `short` (the same without its
    /// tail, the URL printed once above) cut to the width.
    fn status(&mut self, line: &str, short: &str) {
        let mut e = std::io::stderr().lock();
        if self.tty {
            let width = columns();
            let line = if strip_ansi(line).chars().count() < width { line } else { short };
            let _ = write!(e, "\r\x1b[2K{}", fit(line, width));
            let _ = e.flush();
            self.shown = true;
        } else {
            let _ = writeln!(e, "{}", strip_ansi(line));
        }
    }

    fn end(&mut self) {
        if self.shown {
            eprintln!();
            self.shown = false;
        }
    }
}

/// The terminal's width (80 when it cannot be told).
fn columns() -> usize {
    // SAFETY: TIOCGWINSZ fills the winsize we own.
    let mut ws: libc::winsize = unsafe { std::mem::zeroed() };
    let ok = unsafe { libc::ioctl(libc::STDERR_FILENO, libc::TIOCGWINSZ, &mut ws) } == 0;
    if ok && ws.ws_col > 0 {
        ws.ws_col as usize
    } else {
        80
    }
}

/// `line` cut to `width` visible characters (colour codes take no room).
fn fit(line: &str, width: usize) -> String {
    let (mut out, mut visible, mut in_esc) = (String::new(), 0, false);
    for c in line.chars() {
        if c == '\x1b' {
            in_esc = true;
        }
        if !in_esc {
            if visible + 1 >= width {
                break;
            }
            visible += 1;
        }
        out.push(c);
        if in_esc && c == 'm' {
            in_esc = false;
        }
    }
    out + "\x1b[0m"
}

fn strip_ansi(line: &str) -> String {
    let (mut out, mut in_esc) = (String::new(), false);
    for c in line.chars() {
        if c == '\x1b' {
            in_esc = true;
        } else if in_esc {
            in_esc = c != 'm';
        } else {
            out.push(c);
        }
    }
    out
}

/// Whether a line a process printed is one of its own INFO (or quieter) log lines: those go
/// only to the log file. `tracing`'s plain format: `<RFC 3339 time> <LEVEL> <message>`.
fn is_quiet(line: &str) -> bool {
    let line = strip_ansi(line);
    let mut w = line.split_whitespace();
    let stamp = w.next().unwrap_or("");
    let level = w.next().unwrap_or("");
    stamp.starts_with(|c: char| c.is_ascii_digit()) && stamp.contains('T') && matches!(level, "INFO" | "DEBUG" | "TRACE")
}

/// The log file all processes write to, one line at a time, each prefixed with its process.
type Log = Arc<Mutex<File>>;

/// Copies a child's output into the log, and what is not quiet to `loud` (shown by the demo).
fn pipe_output(name: &'static str, out: impl Read + Send + 'static, log: Log, loud: Sender<String>, first_line: Option<Sender<String>>) {
    let _ = std::thread::Builder::new().name(format!("log-{name}")).spawn(move || {
        let mut first_line = first_line;
        for line in BufReader::new(out).lines() {
            let Ok(line) = line else { break };
            if let Ok(mut f) = log.lock() {
                let _ = writeln!(f, "{name}: {}", strip_ansi(&line));
            }
            if let Some(tx) = first_line.take() {
                let _ = tx.send(line.clone());
                continue;
            }
            if !is_quiet(&line) {
                let _ = loud.send(format!("{name}: {}", strip_ansi(&line)));
            }
        }
    });
}

struct Proc {
    name: &'static str,
    child: Child,
    stats: PathBuf,
    exit: Option<i32>,
    /// resident memory, KiB: 5 s into the run (after warm-up) and just before stopping
    rss_warm_kib: Option<u64>,
    rss_end_kib: Option<u64>,
    /// peak resident memory (VmHWM), KiB, just before stopping
    rss_peak_kib: Option<u64>,
    /// CPU time used (user + system), s, just before stopping
    cpu_s: Option<f64>,
}

/// A field of /proc/<pid>/status in KiB (VmRSS, VmHWM).
fn proc_status_kib(pid: u32, field: &str) -> Option<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = text.lines().find(|l| l.starts_with(field))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// User + system CPU time of a process, s (/proc/<pid>/stat fields 14 and 15, in clock ticks).
fn proc_cpu_s(pid: u32) -> Option<f64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // the command name (field 2) may hold spaces; the fields after it do not
    let rest = text.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: u64 = f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?;
    // SAFETY: sysconf only reads a constant.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    (hz > 0).then(|| ticks as f64 / hz as f64)
}

fn sibling(name: &str) -> Result<PathBuf> {
    let me = std::env::current_exe().context("cannot find my own executable")?;
    let p = me.with_file_name(name);
    if !p.exists() {
        bail!(
            "`{}` not found beside `{}`: build all three binaries first with \
             `cargo build --release --workspace` (or run from the same target directory)",
            name,
            me.display()
        );
    }
    Ok(p)
}

/// Where a child's output goes.
#[derive(Clone)]
struct Output {
    log: Log,
    loud: Sender<String>,
}

/// A child to start: its name, binary, wrapper (`ip netns exec NS`), arguments, stats file.
type Spec = (&'static str, PathBuf, Vec<String>, Vec<String>, PathBuf);

/// Starts `bin args` (behind `wrap`, such as `ip netns exec NS`), its output into the log.
fn spawn_cmd(name: &'static str, bin: &Path, wrap: &[String], args: &[String], stats: PathBuf, out: &Output) -> Result<Proc> {
    let mut cmd = match wrap.split_first() {
        Some((w, rest)) => {
            let mut c = Command::new(w);
            c.args(rest).arg(bin);
            c
        }
        None => Command::new(bin),
    };
    cmd.args(args).stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped());
    let mut child = cmd.spawn().with_context(|| format!("cannot start {}", bin.display()))?;
    if let Some(o) = child.stdout.take() {
        pipe_output(name, o, out.log.clone(), out.loud.clone(), None);
    }
    if let Some(e) = child.stderr.take() {
        pipe_output(name, e, out.log.clone(), out.loud.clone(), None);
    }
    Ok(Proc { name, child, stats, exit: None, rss_warm_kib: None, rss_end_kib: None, rss_peak_kib: None, cpu_s: None })
}

/// The live view: `teleop-lab view` on the demo's prefix. Its first line on stdout names its
/// URL (the port, when 0 was asked).
struct View {
    child: Child,
    url: Receiver<String>,
    shown: Option<String>,
    exit: Option<i32>,
    rss_peak_kib: Option<u64>,
}

fn spawn_view(addr: SocketAddr, prefix: &str, config: &Option<PathBuf>, out: &Output) -> Result<View> {
    let me = std::env::current_exe().context("cannot find my own executable")?;
    let mut cmd = Command::new(&me);
    cmd.arg("view").arg("--prefix").arg(prefix).arg("--listen").arg(addr.to_string()).arg("--die-with-parent");
    if let Some(c) = config {
        cmd.arg("--config").arg(c);
    }
    cmd.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped());
    let mut child = cmd.spawn().with_context(|| format!("cannot start {} view", me.display()))?;
    let (tx, url) = crossbeam_channel::bounded(1);
    if let Some(o) = child.stdout.take() {
        pipe_output("view", o, out.log.clone(), out.loud.clone(), Some(tx));
    }
    if let Some(e) = child.stderr.take() {
        pipe_output("view", e, out.log.clone(), out.loud.clone(), None);
    }
    Ok(View { child, url, shown: None, exit: None, rss_peak_kib: None })
}

impl View {
    /// The URL once the view printed it (printed once by the caller).
    fn poll_url(&mut self) -> Option<String> {
        if self.shown.is_some() {
            return None;
        }
        let line = self.url.try_recv().ok()?;
        let url = line.split_whitespace().find(|w| w.starts_with("http://"))?.to_owned();
        self.shown = Some(url.clone());
        Some(url)
    }

    fn exited(&mut self) -> Option<i32> {
        if self.exit.is_none() {
            if let Ok(Some(st)) = self.child.try_wait() {
                self.exit = Some(exit_code(st));
            }
        }
        self.exit
    }

    fn stop(&mut self) {
        if self.exited().is_some() {
            return;
        }
        self.rss_peak_kib = proc_status_kib(self.child.id(), "VmHWM:");
        // SAFETY: kill on our own child's pid.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        let deadline = Instant::now() + Duration::from_secs(5);
        while self.exited().is_none() {
            if Instant::now() > deadline {
                let _ = self.child.kill();
                self.exit = self.child.wait().ok().map(exit_code);
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

fn exit_code(st: std::process::ExitStatus) -> i32 {
    use std::os::unix::process::ExitStatusExt;
    st.code().unwrap_or_else(|| 128 + st.signal().unwrap_or(0))
}

/// The newest sample seen on each channel.
type LastSeen = (Option<StylusState>, Option<ForceCommand>, Option<RobotCommand>, Option<RobotFeedback>, Option<HapticStats>);

/// Listens in on the stack's four channels for the status line.
struct Watch {
    stylus: Inbox<StylusState>,
    force: Inbox<ForceCommand>,
    cmd: Inbox<RobotCommand>,
    fb: Inbox<RobotFeedback>,
    stats: Inbox<HapticStats>,
    truth: Inbox<SimTruth>,
    last_truth: Option<SimTruth>,
    /// the task's score, from the run's clock start on
    monitor: Option<(Instant, TaskMonitor)>,
    last: LastSeen,
    _ipc: Ipc,
}

impl Watch {
    fn open(prefix: &str) -> Result<Self> {
        let ipc = Ipc::open(prefix, "teleopd-demo")?;
        let n = ipc.names.clone();
        Ok(Self {
            stylus: Inbox::new(ipc.subscriber(&n.stylus())?),
            force: Inbox::new(ipc.subscriber(&n.force())?),
            cmd: Inbox::new(ipc.subscriber(&n.robot_command())?),
            fb: Inbox::new(ipc.subscriber(&n.robot_feedback())?),
            stats: Inbox::new(ipc.subscriber(&n.haptic_stats())?),
            truth: Inbox::new(ipc.subscriber(&n.sim_truth())?),
            last_truth: None,
            monitor: None,
            last: (None, None, None, None, None),
            _ipc: ipc,
        })
    }

    fn poll(&mut self) {
        let now = shm_types::now_ns();
        if let Some(v) = self.stylus.poll(now) {
            self.last.0 = Some(v);
        }
        if let Some(v) = self.force.poll(now) {
            if let Some((_, m)) = self.monitor.as_mut() {
                m.on_force(&v);
            }
            self.last.1 = Some(v);
        }
        if let Some(v) = self.truth.poll(now) {
            if let Some((t0, m)) = self.monitor.as_mut() {
                m.on_truth(t0.elapsed().as_secs_f64(), &v);
            }
            self.last_truth = Some(v);
        }
        if let Some(v) = self.cmd.poll(now) {
            self.last.2 = Some(v);
        }
        if let Some(v) = self.fb.poll(now) {
            self.last.3 = Some(v);
        }
        if let Some(v) = self.stats.poll(now) {
            self.last.4 = Some(v);
        }
    }

    /// The status line: the task phase, T_task, ξ_v, |F_e|, the supervision status (coloured
    /// on a terminal) and the view's URL.
    fn line(&self, t_task: f64, url: Option<&str>, colour: bool) -> String {
        let phase = match &self.last_truth {
            Some(t) if t.steps > 1 => format!("{} ({}/{})", Phase::of(t).name(), (t.stage + 1).min(t.steps), t.steps),
            Some(t) => Phase::of(t).name().to_string(),
            None => "-".into(),
        };
        let mut s = format!("{phase:<17}  T_task {t_task:5.1} s");
        match &self.last.2 {
            Some(c) => {
                let status = MapperStatus::name_of(c.status);
                let painted = match (colour, MapperStatus::from_u32(c.status)) {
                    (false, _) => status.to_string(),
                    (true, Some(MapperStatus::Running)) => format!("\x1b[32m{status}\x1b[0m"),
                    (true, Some(MapperStatus::Resuming | MapperStatus::Starting | MapperStatus::Stopping | MapperStatus::Disengaged)) => {
                        format!("\x1b[33m{status}\x1b[0m")
                    }
                    (true, _) => format!("\x1b[31m{status}\x1b[0m"),
                };
                s += &format!("  xi_v {:.2}", c.xi.xi_v);
                if let Some(f) = &self.last.1 {
                    let n = (f.f_e[0].powi(2) + f.f_e[1].powi(2) + f.f_e[2].powi(2)).sqrt();
                    s += &format!("  |F_e| {n:4.2} N");
                }
                s += &format!("  {painted}");
                if let Some(st) = &self.last.0 {
                    s += &format!(" hand {}", Engagement::name_of(st.engagement));
                }
            }
            None => s += "  (no robot command yet)",
        }
        if let Some(fb) = &self.last.3 {
            s += guard_text(fb.status);
        }
        if let Some(u) = url {
            s += &format!("  {u}");
        }
        s
    }
}

/// The status line's word on the guard node (driver_status::GUARDED): a real robot's base is
/// guarded or not; the simulator has no guard, and nothing is said.
fn guard_text(status: u32) -> &'static str {
    use shm_types::driver_status::{GUARDED, SIMULATED};
    match (status & SIMULATED != 0, status & GUARDED != 0) {
        (true, _) => "",
        (false, true) => " guarded",
        (false, false) => " UNGUARDED",
    }
}

/// Runs the demo; returns the process exit code.
pub fn run(args: DemoArgs) -> Result<i32> {
    let bins = [sibling("robot-proxy")?, sibling("teleopd")?, sibling("haptic-driver")?];
    let prefix = args.prefix.clone().unwrap_or_else(|| format!("demo{}", std::process::id()));
    let dir = std::env::temp_dir().join(format!("teleop-demo-{prefix}"));
    std::fs::create_dir_all(&dir)?;
    process::install_signal_handlers();
    let mut console = Console::new();
    let log_path = args.log.clone().unwrap_or_else(|| std::env::temp_dir().join(format!("teleop-demo-{prefix}.log")));
    let log_file = File::create(&log_path).with_context(|| format!("cannot write the log {}", log_path.display()))?;
    let (loud_tx, loud) = crossbeam_channel::unbounded::<String>();
    let out = Output { log: Arc::new(Mutex::new(log_file)), loud: loud_tx };
    console.say(&format!("demo: prefix {prefix}; the processes' log: {}", log_path.display()));
    let mut view = match args.view {
        Some(addr) => match spawn_view(addr, &prefix, &args.config, &out) {
            Ok(v) => Some(v),
            Err(e) => {
                console.say(&format!("demo: no live view: {e:#}"));
                None
            }
        },
        None => None,
    };
    // Shows what the processes said that is not an INFO line, and the view's URL once.
    let tend = |console: &mut Console, view: &mut Option<View>| {
        for line in loud.try_iter() {
            console.say(&line);
        }
        if let Some(v) = view.as_mut() {
            if let Some(url) = v.poll_url() {
                console.say(&format!("view: {url}"));
            }
            if v.shown.is_none() && v.exited().is_some() {
                console.say("demo: the live view did not start (see above); going on without it");
                *view = None;
            }
        }
    };

    let t_spawn = Instant::now();
    let mut procs = Vec::new();
    let link = match &args.link {
        Some(l) => {
            let plan = sibling("teleop-link").and_then(|b| crate::demo_link::prepare(&b, &prefix, &dir, l, &mut |m| console.say(m)).map(|p| (b, p)));
            match plan {
                Ok(p) => Some(p),
                Err(e) => {
                    if let Some(v) = view.as_mut() {
                        v.stop();
                    }
                    return Err(e);
                }
            }
        }
        None => None,
    };
    if let Some((_, plan)) = &link {
        console.say(&format!("demo: the stations {}", plan.how));
    }
    // the stations' staleness rules, fitted to the link's round trip (SPEC 8)
    let config = match &args.link {
        Some(l) => Some(crate::demo_link::station_config(args.config.as_deref(), l.rtt_ms, &dir, &mut |m| console.say(m))?),
        None => args.config.clone(),
    };
    let robot_prefix = link.as_ref().map_or(prefix.clone(), |(_, p)| p.robot_prefix.clone());
    let robot_wrap = link.as_ref().and_then(|(_, p)| p.netns.as_ref()).map(|n| n.wrap(1)).unwrap_or_default();
    let operator_wrap = link.as_ref().and_then(|(_, p)| p.netns.as_ref()).map(|n| n.wrap(0)).unwrap_or_default();
    let mut specs: Vec<Spec> = Vec::new();
    let stack_args = |name: &str, pfx: &str, extra: &[String]| -> (Vec<String>, PathBuf) {
        let stats = dir.join(format!("{name}.json"));
        let mut a: Vec<String> =
            vec!["run".into(), "--prefix".into(), pfx.into(), "--stats-json".into(), stats.display().to_string(), "--die-with-parent".into()];
        if let Some(c) = &config {
            a.extend(["--config".into(), c.display().to_string()]);
        }
        a.extend(extra.iter().cloned());
        (a, stats)
    };
    let (a, st) = stack_args("robot-proxy", &robot_prefix, &args.robot_args);
    specs.push(("robot-proxy", bins[0].clone(), robot_wrap, a, st));
    if let Some((bin, plan)) = &link {
        for (name, wrap, a, st) in &plan.procs {
            specs.push((name, bin.clone(), wrap.clone(), a.clone(), st.clone()));
        }
    }
    let (a, st) = stack_args("teleopd", &prefix, &args.mapping_args);
    specs.push(("teleopd", bins[1].clone(), operator_wrap.clone(), a, st));
    let (a, st) = stack_args("haptic-driver", &prefix, &args.haptic_args);
    specs.push(("haptic-driver", bins[2].clone(), operator_wrap, a, st));
    for (name, bin, wrap, a, st) in specs {
        match spawn_cmd(name, &bin, &wrap, &a, st, &out) {
            Ok(p) => procs.push(p),
            Err(e) => {
                stop_all(&mut procs);
                return Err(e);
            }
        }
    }

    let mut watch = Watch::open(&prefix)?;
    let tty = console.tty;
    let mut last_print = Instant::now();
    let mut failed_early = None;
    // The run's clock starts once all four channels carry samples (the stack is up).
    let up_by = Instant::now() + Duration::from_secs(15);
    while !(watch.last.0.is_some() && watch.last.1.is_some() && watch.last.2.is_some() && watch.last.3.is_some()) {
        std::thread::sleep(Duration::from_millis(10));
        watch.poll();
        tend(&mut console, &mut view);
        for p in procs.iter_mut() {
            if let Ok(Some(st)) = p.child.try_wait() {
                p.exit = Some(exit_code(st));
                failed_early.get_or_insert(p.name);
            }
        }
        if failed_early.is_some() || process::stop_requested() {
            break;
        }
        if Instant::now() > up_by {
            console.say("demo: the stack did not come up within 15 s (no samples on every channel)");
            failed_early.get_or_insert("stack start-up");
            break;
        }
    }
    let t0 = Instant::now();
    let mut operator_stopped = false;
    let operated = args.haptic_args.iter().any(|a| a == "--operator");
    if args.task {
        watch.monitor = Some((t0, TaskMonitor::new(0.0)));
    }
    if failed_early.is_none() {
        console.say(&format!("demo: stack up in {:.1} s, running for at most {} s", t_spawn.elapsed().as_secs_f64(), args.seconds));
    }
    while failed_early.is_none() && t0.elapsed().as_secs_f64() < args.seconds && !process::stop_requested() {
        // 200 Hz: the task score sees every fifth force command and every truth sample
        std::thread::sleep(Duration::from_millis(5));
        watch.poll();
        tend(&mut console, &mut view);
        if watch.monitor.as_ref().is_some_and(|(_, m)| m.completed()) {
            console.say(&format!("demo: task completed in {:.1} s; stopping the stack", t0.elapsed().as_secs_f64()));
            break;
        }
        for p in procs.iter_mut() {
            if let Ok(Some(st)) = p.child.try_wait() {
                p.exit = Some(exit_code(st));
                // the simulated operator put the stylus down (it gave up): the run is over,
                // teleopd has halted the robot on the device's last sample
                if operated && p.name == "haptic-driver" && p.exit == Some(exit::OK) {
                    operator_stopped = true;
                } else {
                    failed_early.get_or_insert(p.name);
                }
            }
        }
        if failed_early.is_some() || operator_stopped {
            break;
        }
        if t0.elapsed() >= Duration::from_secs(5) {
            for p in procs.iter_mut().filter(|p| p.rss_warm_kib.is_none()) {
                p.rss_warm_kib = proc_status_kib(p.child.id(), "VmRSS:");
            }
        }
        if last_print.elapsed() >= Duration::from_millis(if tty { 250 } else { 5000 }) {
            last_print = Instant::now();
            let url = view.as_ref().and_then(|v| v.shown.as_deref());
            let t = t0.elapsed().as_secs_f64();
            console.status(&watch.line(t, url, tty), &watch.line(t, None, tty));
        }
    }
    let elapsed = t0.elapsed().as_secs_f64();
    // the final state, on its own line
    let last = watch.line(elapsed, None, tty);
    console.status(&last, &last);
    console.end();
    if let Some(name) = failed_early {
        console.say(&format!("demo: {name} exited early; stopping the stack"));
    }
    let task = watch.monitor.as_ref().map(|(_, m)| m.summary());
    if task.is_some_and(|t| !t.completed) && !operator_stopped {
        console.say(&format!("demo: the task did not complete within {} s", args.seconds));
    }
    drop(watch);
    // the view first: it only listens, and its node must be gone before the count below
    if let Some(v) = view.as_mut() {
        v.stop();
    }
    for p in procs.iter_mut().filter(|p| p.exit.is_none()) {
        p.rss_end_kib = proc_status_kib(p.child.id(), "VmRSS:");
        p.rss_peak_kib = proc_status_kib(p.child.id(), "VmHWM:");
        p.cpu_s = proc_cpu_s(p.child.id());
    }
    let stopped_cleanly = stop_all(&mut procs);
    let leftovers = leftover_nodes(&prefix) + if robot_prefix != prefix { leftover_nodes(&robot_prefix) } else { 0 };
    // what the processes said while stopping
    std::thread::sleep(Duration::from_millis(50));
    for line in loud.try_iter() {
        console.say(&line);
    }

    let mut summary = summarise(elapsed, &procs, stopped_cleanly && failed_early.is_none() && leftovers == 0);
    if let Some(t) = task {
        summary["task"] = t.to_json();
    }
    if let Some((_, plan)) = &link {
        let st = |n: &str| procs.iter().find(|p| p.name == n).map(read_stats).unwrap_or(Value::Null);
        summary["link"] = crate::demo_link::summary(&st("link-operator"), &st("link-robot"), &st("relay"), &plan.how);
    }
    drop(link);
    if operator_stopped {
        let why = summary["operator"]["gave_up"].as_str().unwrap_or("no reason given").to_string();
        console.say(&format!("demo: the operator gave up after {elapsed:.1} s: {why}"));
    }
    if let Some(v) = &view {
        summary["view"] = json!({ "url": v.shown, "exit": v.exit, "rss_peak_kib": v.rss_peak_kib });
    }
    summary["log"] = json!(log_path);
    if let Some(path) = &args.summary_json {
        std::fs::write(path, serde_json::to_string_pretty(&summary)? + "\n").with_context(|| format!("cannot write {}", path.display()))?;
    }
    print_summary(&summary);
    eprintln!("  log             {}", log_path.display());
    let _ = std::fs::remove_dir_all(&dir);
    let ok = summary["clean_shutdown"].as_bool() == Some(true);
    Ok(if ok { exit::OK } else { procs.iter().filter_map(|p| p.exit).find(|&c| c != 0).unwrap_or(exit::INTERNAL) })
}

/// SIGTERM to each child, haptic side first (so the mapper and proxy see their inputs stop and
/// command the safe state themselves), SIGKILL after 5 s. True when all exited 0 in time.
fn stop_all(procs: &mut [Proc]) -> bool {
    let mut clean = true;
    for p in procs.iter_mut().rev() {
        if p.exit.is_none() {
            // SAFETY: kill on our own child's pid.
            unsafe { libc::kill(p.child.id() as i32, libc::SIGTERM) };
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        while p.exit.is_none() {
            match p.child.try_wait() {
                Ok(Some(st)) => p.exit = Some(exit_code(st)),
                _ if Instant::now() > deadline => {
                    let _ = p.child.kill();
                    p.exit = p.child.wait().ok().map(exit_code);
                    clean = false;
                }
                _ => std::thread::sleep(Duration::from_millis(10)),
            }
        }
        clean &= p.exit == Some(0);
    }
    clean
}

/// iceoryx2 nodes still registered under the demo's prefix after everything stopped: they
/// would be stale state for the next run.
fn leftover_nodes(prefix: &str) -> usize {
    use iceoryx2::prelude::*;
    let Ok(config) = shm_types::ipc::iceoryx_config(&shm_types::IpcConfig { prefix: prefix.into(), ..Default::default() }) else {
        return 0;
    };
    let mut n = 0;
    let _ = Node::<ipc::Service>::list(&config, |_| {
        n += 1;
        CallbackProgression::Continue
    });
    if n > 0 {
        eprintln!("demo: {n} iceoryx2 node(s) left behind under prefix {prefix}");
    }
    n
}

fn read_stats(p: &Proc) -> Value {
    std::fs::read_to_string(&p.stats).ok().and_then(|s| serde_json::from_str(&s).ok()).unwrap_or(Value::Null)
}

fn summarise(seconds: f64, procs: &[Proc], clean: bool) -> Value {
    let stats: Vec<(&str, Value)> = procs.iter().map(|p| (p.name, read_stats(p))).collect();
    let get = |proc_name: &str, service: &str, field: &str| -> u64 {
        stats.iter().find(|(n, _)| *n == proc_name).and_then(|(_, v)| v["services"][service][field].as_u64()).unwrap_or(0)
    };
    // (service, producer, consumer)
    let flows = [
        ("stylus", "haptic-driver", "teleopd"),
        ("force", "teleopd", "haptic-driver"),
        ("robot_command", "teleopd", "robot-proxy"),
        ("robot_feedback", "robot-proxy", "teleopd"),
    ];
    let mut services = serde_json::Map::new();
    for (svc, producer, consumer) in flows {
        services.insert(
            svc.into(),
            json!({
                "published": get(producer, svc, "published"),
                "received": get(consumer, svc, "received"),
                "rejected": get(consumer, svc, "rejected"),
            }),
        );
    }
    let mut processes = serde_json::Map::new();
    for p in procs {
        let growth = p.rss_end_kib.zip(p.rss_warm_kib).map(|(e, w)| e as i64 - w as i64);
        let cpu = p.cpu_s.map(|c| c / seconds.max(1e-9));
        processes
            .insert(p.name.into(), json!({ "exit": p.exit, "rss_peak_kib": p.rss_peak_kib, "rss_growth_kib": growth, "cpu_s": p.cpu_s, "cpu_share": cpu }));
    }
    let haptic = stats.iter().find(|(n, _)| *n == "haptic-driver").map(|(_, v)| v["haptic_loop"].clone()).unwrap_or(Value::Null);
    let mut summary = json!({
        "seconds": seconds,
        "services": services,
        "haptic_loop": haptic,
        "processes": processes,
        "clean_shutdown": clean,
    });
    for (_, v) in &stats {
        if let Some(extra) = v.get("summary").and_then(|s| s.as_object()) {
            for (k, val) in extra {
                summary[k.as_str()] = val.clone();
            }
        }
    }
    summary
}

fn print_summary(s: &Value) {
    eprintln!("demo: {:.1} s, clean shutdown: {}", s["seconds"].as_f64().unwrap_or(0.0), s["clean_shutdown"]);
    if let Some(svcs) = s["services"].as_object() {
        for (k, v) in svcs {
            eprintln!("  {k:<15} published {:>7}  received {:>7}  rejected {:>4}", v["published"], v["received"], v["rejected"]);
        }
    }
    let t = &s["task"];
    if !t.is_null() {
        eprintln!(
            "  task            completed {}, T_task {} s, {} mode switches, {} collisions, min clearance {} m, peak |F_e| {} N",
            t["completed"], t["t_task_s"], t["mode_switches"], t["collisions"], t["min_obstacle_distance_m"], t["peak_force_n"]
        );
    }
    let h = &s["haptic_loop"];
    if !h.is_null() {
        eprintln!(
            "  haptic loop     {} ticks, period p50 {} us p99 {} us max {} us, {} overruns",
            h["ticks"], h["period_us"]["p50"], h["period_us"]["p99"], h["period_us"]["max"], h["overruns"]
        );
    }
    let l = &s["link"];
    if !l.is_null() {
        let n = |k: &str| l[k].as_f64().unwrap_or(f64::NAN);
        eprintln!(
            "  link            RTT p50 {:.1} ms p99 {:.1} ms, probes lost {:.1} %, datagrams lost {:.1} % up {:.1} % down, clock offset {:.3} ms, {} dropped as stale, commands {:.1} ms old on arrival (p50), {} link-down events",
            n("rtt_ms_p50"),
            n("rtt_ms_p99"),
            100.0 * n("probe_loss"),
            100.0 * n("datagram_loss_up"),
            100.0 * n("datagram_loss_down"),
            n("clock_offset_ms"),
            l["dropped_stale"],
            n("command_age_ms_p50"),
            l["down_events"]
        );
        let pace = |side: &str, k: &str| 100.0 * l[side][k].as_f64().unwrap_or(f64::NAN);
        eprintln!(
            "  link pacing     rate p50 {:.0} % (operator's) {:.0} % (robot's) of the configured, {:.1} / {:.1} kB/s; queue p99 {:.0} / {:.0} ms; feedback {:.1} ms old on arrival (p50)",
            pace("pace_operator", "scale_p50"),
            pace("pace_robot", "scale_p50"),
            l["pace_operator"]["kbytes_per_s"].as_f64().unwrap_or(f64::NAN),
            l["pace_robot"]["kbytes_per_s"].as_f64().unwrap_or(f64::NAN),
            l["pace_operator"]["queue_ms_p99"].as_f64().unwrap_or(f64::NAN),
            l["pace_robot"]["queue_ms_p99"].as_f64().unwrap_or(f64::NAN),
            n("feedback_age_ms_p50"),
        );
    }
    let f = &s["feel"];
    if !f.is_null() {
        let n = |k: &str| f[k].as_f64().unwrap_or(f64::NAN);
        eprintln!(
            "  feel            contact {:.1} s: ringing {:.1} %, |F| >= 3 N {:.1} %; passivity ({}): worst port energy {:.2} mJ, {:.1} mJ taken out, peak damping {:.1} N*s/m, contact gain down to {:.2}",
            n("contact_s"),
            100.0 * n("ringing_share"),
            100.0 * n("strong_share"),
            s["passivity_controller"].as_str().unwrap_or("?"),
            n("worst_energy_mj"),
            n("dissipated_mj"),
            n("peak_damping_n_s_per_m"),
            n("lowest_contact_gain")
        );
    }
    if let Some(f) = s["same_tick_fraction"].as_f64() {
        let w = &s["answer_wait_us"];
        eprintln!(
            "  same tick       {:.2} % of live ticks rendered their own answer; wait p50 {:.0} us p99 {:.0} us",
            100.0 * f,
            w["p50"].as_f64().unwrap_or(f64::NAN),
            w["p99"].as_f64().unwrap_or(f64::NAN)
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::driver_status::{CONNECTED, GUARDED, SIMULATED};

    #[test]
    fn the_status_line_names_the_guard_of_a_real_robot_only() {
        assert_eq!(guard_text(CONNECTED | GUARDED), " guarded");
        assert_eq!(guard_text(CONNECTED), " UNGUARDED");
        assert_eq!(guard_text(SIMULATED | CONNECTED), "");
    }

    #[test]
    fn info_lines_are_quiet_and_warnings_errors_and_plain_text_are_not() {
        assert!(is_quiet("2026-12-14T10:00:00.123456Z  INFO teleopd running, status starting"));
        assert!(is_quiet("\x1b[2m2026-12-14T10:00:00.123456Z\x1b[0m \x1b[32m INFO\x1b[0m x"));
        assert!(!is_quiet("2026-12-14T10:00:00.123456Z  WARN status running -> stylus_stale"));
        assert!(!is_quiet("2026-12-14T10:00:00.123456Z ERROR driver: gone"));
        assert!(!is_quiet("robot-proxy: world default.toml: start: missing"));
        assert!(!is_quiet("thread 'main' panicked at src/main.rs:1:1"));
    }

    #[test]
    fn a_status_line_fits_the_terminal_and_colour_takes_no_room() {
        let line = format!("grasp  T_task 12.0 s  \x1b[32mrunning\x1b[0m  {}", "x".repeat(100));
        let cut = fit(&line, 40);
        assert_eq!(strip_ansi(&cut).chars().count(), 39);
        assert!(cut.contains("\x1b[32mrunning"));
        assert_eq!(strip_ansi("a\x1b[31mb\x1b[0mc"), "abc");
    }
}
