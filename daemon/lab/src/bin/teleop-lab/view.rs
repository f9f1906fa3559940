//! `teleopd view`: the live view of the task in the browser, a process of its own that only
//! subscribes. One thread takes the newest sample of each channel (latest value; what it is too
//! slow for is overwritten, never queued) and builds a frame at most 60 times a second; an HTTP
//! server (axum on a one-thread tokio runtime) serves the page and a WebSocket per page that
//! sends the newest frame at most 60 times a second. A page that stops reading only stalls its
//! own send, which is given up after a second (the page is dropped); nothing waits for a page.
//! With `--replay FILE` a recording takes the place of shared memory, with pause, speed and seek.
//!
//! The page and its script are compiled in (`view/index.html`, `view/app.js`): nothing is
//! loaded from the network.

use anyhow::{Context, Result};
use axum::extract::ws::{Message, Utf8Bytes, WebSocket, WebSocketUpgrade};
use axum::extract::State;
use axum::http::header;
use axum::response::{Html, IntoResponse};
use axum::routing::get;
use axum::Router;
use serde::Deserialize;
use serde_json::json;
use shm_types::ipc::{Inbox, Ipc};
use shm_types::process::{self, exit};
use shm_types::{ForceCommand, HapticStats, LaserScan, RobotCommand, RobotFeedback, SimTruth, SimWorld, StylusState};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use teleop_lab::stack::StackConfig;
use teleop_lab::view::{scan_json, scene_json, world_of, Geometry, Latest, Recording};
use tokio::sync::watch;

const INDEX_HTML: &str = include_str!("view/index.html");
const APP_JS: &str = include_str!("view/app.js");
/// Frames per second at most, built and sent per page.
const FRAME_HZ: u64 = 60;
/// A page that cannot take one message in this long is dropped.
const SEND_TIMEOUT: Duration = Duration::from_secs(1);
/// Pages served at once at most.
const MAX_CLIENTS: u64 = 16;

#[derive(clap::Args)]
pub struct ViewArgs {
    /// the stack's TOML file (default: built-in defaults): its prefix, and the robot's geometry
    #[arg(long)]
    config: Option<PathBuf>,
    /// service-name prefix, overriding `ipc.prefix`
    #[arg(long)]
    prefix: Option<String>,
    /// where to serve the page (port 0: any free port; the URL is printed)
    #[arg(long, default_value = "127.0.0.1:8765")]
    listen: SocketAddr,
    /// play this recording (`teleopd run|demo --record FILE.mcap`) instead of the live stack
    #[arg(long, value_name = "FILE")]
    replay: Option<PathBuf>,
    /// with --replay: play the complete part of a truncated recording instead of refusing it
    #[arg(long, requires = "replay")]
    partial: bool,
    /// terminate when the parent process dies (used by `demo`)
    #[arg(long, hide = true)]
    die_with_parent: bool,
}

/// What the frame thread and the server share.
struct Shared {
    frame: watch::Sender<Utf8Bytes>,
    scan: watch::Sender<Utf8Bytes>,
    scene: watch::Sender<Utf8Bytes>,
    controls: crossbeam_channel::Sender<Control>,
    clients: AtomicU64,
    malformed: AtomicU64,
    frames: AtomicU64,
    sent: AtomicU64,
    dropped_slow: AtomicU64,
    stop: AtomicBool,
    /// the source could not open shared memory
    failed: AtomicBool,
}

/// What a page may send: the replay's controls (ignored live) and a greeting.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
enum Control {
    Hello,
    Play,
    Pause,
    /// playback speed, 0.05..=32
    Speed {
        value: f64,
    },
    /// seconds from the start of the recording
    Seek {
        t: f64,
    },
}

impl Control {
    fn parse(text: &str) -> Option<Control> {
        let c: Control = serde_json::from_str(text).ok()?;
        match c {
            Control::Speed { value } if !(value.is_finite() && (0.05..=32.0).contains(&value)) => None,
            Control::Seek { t } if !t.is_finite() => None,
            c => Some(c),
        }
    }
}

pub fn run(a: ViewArgs) -> Result<i32> {
    if a.die_with_parent {
        process::die_with_parent();
    }
    process::install_signal_handlers();
    let cfg = match StackConfig::load(a.config.as_deref(), a.prefix.as_deref()) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("teleopd view: {e}");
            return Ok(exit::CONFIG);
        }
    };
    let recording = match &a.replay {
        Some(p) => match Recording::load(p, a.partial) {
            Ok(r) => Some(r),
            Err(e) => {
                eprintln!("teleopd view: --replay: {e:#}");
                return Ok(1);
            }
        },
        None => None,
    };
    if let Some(t) = recording.as_ref().and_then(|r| r.truncated.as_deref()) {
        tracing::warn!("{t}; playing the complete part (--partial)");
    }
    if !a.listen.ip().is_loopback() {
        tracing::warn!("serving on {}: the view has no authentication; anyone who reaches the address sees the robot", a.listen);
    }
    let listener = match std::net::TcpListener::bind(a.listen) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("teleopd view: cannot listen on {}: {e}", a.listen);
            return Ok(exit::CONFIG);
        }
    };
    listener.set_nonblocking(true)?;
    let addr = listener.local_addr()?;

    let (controls_tx, controls_rx) = crossbeam_channel::bounded(64);
    let sh = Arc::new(Shared {
        frame: watch::channel(Utf8Bytes::from_static("")).0,
        scan: watch::channel(Utf8Bytes::from_static("")).0,
        scene: watch::channel(Utf8Bytes::from_static("")).0,
        controls: controls_tx,
        clients: AtomicU64::new(0),
        malformed: AtomicU64::new(0),
        frames: AtomicU64::new(0),
        sent: AtomicU64::new(0),
        dropped_slow: AtomicU64::new(0),
        stop: AtomicBool::new(false),
        failed: AtomicBool::new(false),
    });
    let geo = Geometry::of(&cfg);
    let source_sh = sh.clone();
    let mode = if recording.is_some() { "replay" } else { "live" };
    let source = match recording {
        Some(rec) => {
            let file = a.replay.as_ref().map(|p| p.display().to_string()).unwrap_or_default();
            std::thread::Builder::new().name("view-replay".into()).spawn(move || replay(rec, &file, &geo, &source_sh, controls_rx))?
        }
        None => {
            let ipc = cfg.ipc.clone();
            std::thread::Builder::new().name("view-frames".into()).spawn(move || {
                if let Err(e) = live(&ipc, &geo, &source_sh) {
                    tracing::error!("{e:#}");
                    source_sh.failed.store(true, Ordering::SeqCst);
                    source_sh.stop.store(true, Ordering::SeqCst);
                }
            })?
        }
    };

    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().context("tokio runtime")?;
    let served = rt.block_on(async {
        let listener = tokio::net::TcpListener::from_std(listener)?;
        let app = Router::new()
            .route("/", get(|| async { Html(INDEX_HTML) }))
            .route("/app.js", get(|| async { ([(header::CONTENT_TYPE, "text/javascript; charset=utf-8")], APP_JS) }))
            .route("/stats", get(stats))
            .route("/ws", get(ws_upgrade))
            .with_state(sh.clone());
        // one line on stdout, for people and for `teleopd demo` (which reads the port from it)
        println!("view ({mode}): http://{addr}/");
        use std::io::Write;
        let _ = std::io::stdout().flush();
        shm_types::notify::Notifier::from_env().ready();
        let stopper = sh.clone();
        axum::serve(listener, app)
            .with_graceful_shutdown(async move {
                while !(process::stop_requested() || stopper.stop.load(Ordering::SeqCst)) {
                    tokio::time::sleep(Duration::from_millis(50)).await;
                }
                stopper.stop.store(true, Ordering::SeqCst);
                // the pages' loops end themselves (graceful shutdown waits for them)
                stopper.frame.send_modify(|_| {});
            })
            .await
    });
    sh.stop.store(true, Ordering::SeqCst);
    shm_types::notify::Notifier::from_env().stopping();
    let _ = source.join();
    tracing::info!(
        frames = sh.frames.load(Ordering::Relaxed),
        sent = sh.sent.load(Ordering::Relaxed),
        malformed = sh.malformed.load(Ordering::Relaxed),
        dropped_slow = sh.dropped_slow.load(Ordering::Relaxed),
        "view stopped"
    );
    match served {
        Ok(()) if sh.failed.load(Ordering::SeqCst) => Ok(exit::IPC),
        Ok(()) => Ok(exit::OK),
        Err(e) => {
            tracing::error!("view server: {e}");
            Ok(exit::INTERNAL)
        }
    }
}

async fn stats(State(sh): State<Arc<Shared>>) -> impl IntoResponse {
    let v = json!({
        "clients": sh.clients.load(Ordering::Relaxed),
        "malformed": sh.malformed.load(Ordering::Relaxed),
        "frames": sh.frames.load(Ordering::Relaxed),
        "sent": sh.sent.load(Ordering::Relaxed),
        "dropped_slow": sh.dropped_slow.load(Ordering::Relaxed),
    });
    ([(header::CONTENT_TYPE, "application/json")], v.to_string())
}

async fn ws_upgrade(ws: WebSocketUpgrade, State(sh): State<Arc<Shared>>) -> axum::response::Response {
    if sh.clients.load(Ordering::Relaxed) >= MAX_CLIENTS {
        return (axum::http::StatusCode::SERVICE_UNAVAILABLE, "too many pages open").into_response();
    }
    ws.max_message_size(64 * 1024).on_upgrade(move |socket| page(socket, sh)).into_response()
}

/// One page's WebSocket: the scene, then the newest frame and scan at most [`FRAME_HZ`] times a
/// second; what the page sends is parsed as a [`Control`], anything else counted and ignored.
async fn page(mut socket: WebSocket, sh: Arc<Shared>) {
    sh.clients.fetch_add(1, Ordering::Relaxed);
    let (mut frame, mut scan, mut scene) = (sh.frame.subscribe(), sh.scan.subscribe(), sh.scene.subscribe());
    scene.mark_changed();
    frame.mark_changed();
    scan.mark_changed();
    let mut tick = tokio::time::interval(Duration::from_micros(1_000_000 / FRAME_HZ));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    'page: loop {
        tokio::select! {
            incoming = socket.recv() => match incoming {
                Some(Ok(Message::Text(text))) => match Control::parse(text.as_str()) {
                    Some(c) => { let _ = sh.controls.try_send(c); }
                    None => { sh.malformed.fetch_add(1, Ordering::Relaxed); }
                },
                Some(Ok(Message::Binary(_))) => { sh.malformed.fetch_add(1, Ordering::Relaxed); }
                Some(Ok(Message::Ping(_) | Message::Pong(_))) => {}
                Some(Ok(Message::Close(_))) | None | Some(Err(_)) => break,
            },
            _ = tick.tick() => {
                if sh.stop.load(Ordering::Relaxed) {
                    let _ = tokio::time::timeout(SEND_TIMEOUT, socket.send(Message::Close(None))).await;
                    break;
                }
                for (rx, stamped) in [(&mut scene, false), (&mut frame, true), (&mut scan, false)] {
                    if !rx.has_changed().unwrap_or(false) {
                        continue;
                    }
                    let msg: Utf8Bytes = rx.borrow_and_update().clone();
                    if msg.is_empty() {
                        continue;
                    }
                    // the server's CLOCK_MONOTONIC at the send, for the page's clock mapping
                    let msg = if stamped { Utf8Bytes::from(format!("{{\"send_ns\":{},{}", shm_types::now_ns(), &msg.as_str()[1..])) } else { msg };
                    match tokio::time::timeout(SEND_TIMEOUT, socket.send(Message::Text(msg))).await {
                        Ok(Ok(())) => { sh.sent.fetch_add(1, Ordering::Relaxed); }
                        Ok(Err(_)) => break 'page,
                        Err(_) => {
                            // too slow: the page is dropped, everyone else goes on
                            sh.dropped_slow.fetch_add(1, Ordering::Relaxed);
                            break 'page;
                        }
                    }
                }
            }
        }
    }
    sh.clients.fetch_sub(1, Ordering::Relaxed);
}

fn publish(tx: &watch::Sender<Utf8Bytes>, text: String) {
    tx.send_replace(Utf8Bytes::from(text));
}

/// The live source: the newest sample of every channel, a frame at most [`FRAME_HZ`] times a
/// second (and at least once a second, so a page sees the stack has gone quiet).
fn live(ipc_cfg: &shm_types::IpcConfig, geo: &Geometry, sh: &Shared) -> Result<()> {
    let ipc = Ipc::open_cfg(ipc_cfg, "teleop-view")?;
    let n = ipc.names.clone();
    let mut stylus = Inbox::<StylusState>::new(ipc.subscriber(&n.stylus())?);
    let mut force = Inbox::<ForceCommand>::new(ipc.subscriber(&n.force())?);
    let mut cmd = Inbox::<RobotCommand>::new(ipc.subscriber(&n.robot_command())?);
    let mut fb = Inbox::<RobotFeedback>::new(ipc.subscriber(&n.robot_feedback())?);
    let mut truth = Inbox::<SimTruth>::new(ipc.subscriber(&n.sim_truth())?);
    let mut stats = Inbox::<HapticStats>::new(ipc.subscriber(&n.haptic_stats())?);
    let mut laser = Inbox::<LaserScan>::new(ipc.subscriber(&n.laser())?);
    let mut world_in = Inbox::<SimWorld>::new(ipc.subscriber(&n.sim_world())?);
    let mut link = Inbox::<shm_types::LinkStatus>::new(ipc.subscriber(&n.link_status())?);
    let source = json!({ "mode": "live", "prefix": ipc_cfg.prefix });
    publish(&sh.scene, scene_json(None, geo, &source));
    let mut sd = shm_types::notify::Notifier::from_env();
    let mut latest = Latest::default();
    let mut world: Option<(String, robot_proxy::sim::world::World)> = None;
    let (mut changed, mut last_frame) = (false, Instant::now() - Duration::from_secs(1));
    let period = Duration::from_micros(1_000_000 / FRAME_HZ);
    while !(process::stop_requested() || sh.stop.load(Ordering::Relaxed)) {
        std::thread::sleep(Duration::from_millis(4));
        let now = shm_types::now_ns();
        if let Some(v) = stylus.poll(now) {
            latest.stylus = Some(v);
            changed = true;
        }
        if let Some(v) = force.poll(now) {
            latest.force = Some(v);
            changed = true;
        }
        if let Some(v) = cmd.poll(now) {
            latest.on_cmd(v);
            changed = true;
        }
        if let Some(v) = fb.poll(now) {
            latest.fb = Some(v);
            changed = true;
        }
        if let Some(v) = truth.poll(now) {
            latest.on_truth(v);
            changed = true;
        }
        if let Some(v) = stats.poll(now) {
            latest.stats = Some(v);
        }
        if let Some(v) = link.poll(now) {
            latest.link = Some(v);
            changed = true;
        }
        if let Some(v) = laser.poll(now) {
            publish(&sh.scan, scan_json(&v));
        }
        if let Some(w) = world_in.poll(now) {
            if world.as_ref().is_none_or(|(text, _)| text != w.text()) {
                match world_of(&w) {
                    Ok(parsed) => {
                        publish(&sh.scene, scene_json(Some(&parsed), geo, &source));
                        world = Some((w.text().to_owned(), parsed));
                    }
                    Err(e) => tracing::warn!("{e:#}"),
                }
            }
        }
        if (changed && last_frame.elapsed() >= period) || last_frame.elapsed() >= Duration::from_secs(1) {
            publish(&sh.frame, latest.frame_json(geo, world.as_ref().map(|w| &w.1), None));
            sh.frames.fetch_add(1, Ordering::Relaxed);
            (changed, last_frame) = (false, Instant::now());
        }
        sd.watchdog();
    }
    Ok(())
}

/// The replay source: the recording's samples at a playhead that runs at `speed` unless paused.
fn replay(rec: Recording, file: &str, geo: &Geometry, sh: &Shared, controls: crossbeam_channel::Receiver<Control>) {
    let duration = rec.t1.saturating_sub(rec.t0);
    let source = json!({
        "mode": "replay",
        "file": file,
        "duration_s": duration as f64 * 1e-9,
        "counts": rec.counts,
        "truncated": rec.truncated,
    });
    let mut world: Option<(String, robot_proxy::sim::world::World)> = None;
    let set_world = |world: &mut Option<(String, robot_proxy::sim::world::World)>, w: Option<&SimWorld>| {
        let text = w.map(|w| w.text().to_owned()).unwrap_or_default();
        if world.as_ref().is_some_and(|(t, _)| *t == text) {
            return;
        }
        let parsed = w.and_then(|w| world_of(w).map_err(|e| tracing::warn!("{e:#}")).ok());
        publish(&sh.scene, scene_json(parsed.as_ref(), geo, &source));
        *world = parsed.map(|p| (text, p));
    };
    set_world(&mut world, rec.world_at(rec.t0));
    // paused at the start until the first page says hello, so the first viewer sees it all
    let (mut t, mut speed, mut paused, mut greeted) = (rec.t0, 1.0f64, true, false);
    let mut last_scan = None;
    let mut sd = shm_types::notify::Notifier::from_env();
    let period = Duration::from_micros(1_000_000 / FRAME_HZ);
    let mut last = Instant::now();
    while !(process::stop_requested() || sh.stop.load(Ordering::Relaxed)) {
        std::thread::sleep(period);
        let dt = last.elapsed();
        last = Instant::now();
        for c in controls.try_iter() {
            match c {
                Control::Hello if !greeted => (greeted, paused) = (true, false),
                Control::Hello => {}
                Control::Play => {
                    if t >= rec.t1 {
                        t = rec.t0;
                    }
                    paused = false;
                }
                Control::Pause => paused = true,
                Control::Speed { value } => speed = value,
                Control::Seek { t: s } => t = rec.t0 + (s.clamp(0.0, duration as f64 * 1e-9) * 1e9) as u64,
            }
        }
        if !paused {
            t = t.saturating_add((dt.as_secs_f64() * speed * 1e9) as u64).min(rec.t1);
            if t >= rec.t1 {
                paused = true;
            }
        }
        set_world(&mut world, rec.world_at(t));
        let at = rec.at(t);
        let extra = json!({ "t_s": (t - rec.t0) as f64 * 1e-9, "duration_s": duration as f64 * 1e-9, "paused": paused, "speed": speed });
        publish(&sh.frame, at.frame_json(geo, world.as_ref().map(|w| &w.1), Some(extra)));
        sh.frames.fetch_add(1, Ordering::Relaxed);
        if let Some(s) = rec.scan_at(t) {
            if last_scan != Some(s.stamp_ns) {
                last_scan = Some(s.stamp_ns);
                publish(&sh.scan, scan_json(s));
            }
        }
        sd.watchdog();
    }
}

/// `teleopd view` with a config error or an unreadable replay exits with a message; this is its
/// entry from main.
pub fn main(a: ViewArgs) -> i32 {
    match run(a) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("teleopd view: {e:#}");
            exit::INTERNAL
        }
    }
}
