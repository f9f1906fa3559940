//! The live view and the MCAP recordings, end to end: a real browser on a running demo, raw
//! WebSocket clients that misbehave, a reader of MCAP that nobody here wrote (PyPI's `mcap`),
//! replays of good, truncated and foreign files, and a recording that outlives a killed teleopd.
//!
//! Needs Debian's chromium, chromium-driver and python3-selenium, and PyPI's mcap in a venv
//! (`scripts/test.sh` installs them; `TELEOP_MCAP_PYTHON` names the venv's python). Nothing is
//! judged by the test's clock: values are compared with what the demo recorded for the same
//! stamps.

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use teleop_tests::ws::{http_get, Ws};
use teleop_tests::{bin, bin_dir, repo, unique_prefix, wait_for, Stack, StackArgs};

const PHASES: [&str; 5] = ["to the work table", "grasp", "to the place", "release", "done"];

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("teleop-view-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The python with PyPI's `mcap`: `TELEOP_MCAP_PYTHON`, else the venv scripts/test.sh makes.
fn mcap_python() -> PathBuf {
    if let Some(p) = std::env::var_os("TELEOP_MCAP_PYTHON") {
        return PathBuf::from(p);
    }
    let p = bin_dir().parent().unwrap().join("py-venv/bin/python3");
    assert!(p.exists(), "{} missing: run scripts/test.sh (it makes the venv with PyPI's mcap) or set TELEOP_MCAP_PYTHON", p.display());
    p
}

/// PyPI's reader on `path`: (exit code, its JSON).
fn pypi_read(path: &Path) -> (i32, serde_json::Value) {
    let out = Command::new(mcap_python()).arg(repo().join("tests/view/mcap_read.py")).arg(path).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let v = serde_json::from_str(&text).unwrap_or_else(|e| panic!("mcap_read.py: {e}: {text} {}", String::from_utf8_lossy(&out.stderr)));
    (out.status.code().unwrap_or(-1), v)
}

/// `teleopd view --replay FILE` started, and a client connected to it.
fn replay(record: &Path) -> (Lines, Ws) {
    let mut view = Lines::spawn(
        {
            let mut c = Command::new(bin("teleopd"));
            c.args(["view", "--listen", "127.0.0.1:0", "--replay"]).arg(record);
            c
        },
        true,
    );
    let mut seen = Vec::new();
    let addr = addr_of(&view.url(Duration::from_secs(30), &mut seen).unwrap_or_else(|| panic!("{seen:?}")));
    (view, Ws::connect(addr).unwrap())
}

/// A child whose stderr (or stdout) lines arrive on a channel.
struct Lines {
    child: Child,
    rx: std::sync::mpsc::Receiver<String>,
}

impl Lines {
    fn spawn(mut cmd: Command, stdout: bool) -> Lines {
        cmd.stdin(Stdio::null());
        if stdout {
            cmd.stdout(Stdio::piped()).stderr(Stdio::piped());
        } else {
            cmd.stderr(Stdio::piped()).stdout(Stdio::null());
        }
        let mut child = cmd.spawn().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        let mut streams: Vec<Box<dyn std::io::Read + Send>> = vec![Box::new(child.stderr.take().unwrap())];
        if let Some(o) = child.stdout.take() {
            streams.push(Box::new(o));
        }
        for s in streams {
            let tx = tx.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(s).lines().map_while(Result::ok) {
                    let _ = tx.send(line);
                }
            });
        }
        Lines { child, rx }
    }

    /// The first URL printed within `timeout`, with every line read so far.
    fn url(&mut self, timeout: Duration, seen: &mut Vec<String>) -> Option<String> {
        let end = Instant::now() + timeout;
        while let Some(left) = end.checked_duration_since(Instant::now()) {
            match self.rx.recv_timeout(left) {
                Ok(line) => {
                    let url = line.split_whitespace().find(|w| w.starts_with("http://127.0.0.1:")).map(str::to_owned);
                    seen.push(line);
                    if url.is_some() {
                        return url;
                    }
                }
                Err(_) => return None,
            }
        }
        None
    }

    fn signal(&self, sig: i32) {
        // SAFETY: kill on our own child's pid.
        unsafe { libc::kill(self.child.id() as i32, sig) };
    }

    fn wait(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let end = Instant::now() + timeout;
        loop {
            if let Ok(Some(st)) = self.child.try_wait() {
                return Some(st);
            }
            if Instant::now() > end {
                let _ = self.child.kill();
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn rest(&self) -> Vec<String> {
        self.rx.try_iter().collect()
    }
}

impl Drop for Lines {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn addr_of(url: &str) -> SocketAddr {
    url.trim_start_matches("http://").trim_end_matches('/').parse().unwrap()
}

fn stats(addr: SocketAddr) -> serde_json::Value {
    let (code, body) = http_get(addr, "/stats").unwrap();
    assert_eq!(code, 200, "{body}");
    serde_json::from_str(&body).unwrap()
}

/// robot_command stamp → ξ_v, and the message count per topic, of an MCAP recording (read with
/// the mcap crate).
fn read_recording(path: &Path) -> (HashMap<u64, f64>, HashMap<String, u64>) {
    let file = std::fs::File::open(path).unwrap();
    let mut xi = HashMap::new();
    let mut counts = HashMap::new();
    for m in mcap::io::MessageReader::new(BufReader::new(file)) {
        let m = m.unwrap();
        *counts.entry(m.channel.topic.clone()).or_default() += 1;
        if m.channel.topic == "robot_command" {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            xi.insert(v["stamp_ns"].as_u64().unwrap(), v["xi"]["xi_v"].as_f64().unwrap());
        }
    }
    (xi, counts)
}

#[test]
fn the_page_in_a_real_browser_follows_a_demo_and_bad_clients_change_nothing() {
    let dir = tmp("browser");
    let (record, summary) = (dir.join("run.mcap"), dir.join("summary.json"));
    let mut cmd = Command::new(bin("teleopd"));
    cmd.args(["demo", "--seconds", "300", "--view", "127.0.0.1:0", "--prefix", &unique_prefix("view")])
        .arg("--record")
        .arg(&record)
        .arg("--summary-json")
        .arg(&summary);
    let mut demo = Lines::spawn(cmd, false);
    let mut seen = Vec::new();
    let url = demo.url(Duration::from_secs(60), &mut seen).unwrap_or_else(|| panic!("no view URL printed: {seen:?}"));
    let addr = addr_of(&url);

    // The page and its script, compiled in.
    let (code, page) = http_get(addr, "/").unwrap();
    assert_eq!(code, 200);
    for id in [
        "id=\"world\"",
        "id=\"arm\"",
        "id=\"phase\"",
        "id=\"clock\"",
        "id=\"status\"",
        "id=\"hand\"",
        "id=\"xi-v\"",
        "id=\"xi-h\"",
        "id=\"force\"",
        "id=\"pc-damping\"",
        "id=\"pc-gain\"",
        "id=\"pc-energy\"",
    ] {
        assert!(page.contains(id), "the page lacks {id}");
    }
    assert!(!page.contains("https://") && !page.contains("src=\"http"), "nothing is loaded from the network");
    assert_eq!(http_get(addr, "/app.js").unwrap().0, 200);

    // A page that misbehaves: malformed messages are counted and ignored, the page still served.
    let mut bad = Ws::connect(addr).unwrap();
    assert!(bad.recv_type("scene", Duration::from_secs(10)).is_some(), "the scene first");
    assert!(bad.recv_type("frame", Duration::from_secs(30)).is_some(), "frames");
    let before = stats(addr)["malformed"].as_u64().unwrap();
    bad.send_text("not json").unwrap();
    bad.send_text(r#"{"type":"nope"}"#).unwrap();
    bad.send_text(r#"{"type":"speed","value":1e9}"#).unwrap();
    bad.send_binary(&[0xff, 0x00, 0x13]).unwrap();
    bad.send_text(r#"{"type":"hello"}"#).unwrap();
    let counted = wait_for(Duration::from_secs(10), || {
        let n = stats(addr)["malformed"].as_u64().unwrap();
        (n >= before + 4).then_some(n)
    });
    assert_eq!(counted, Some(before + 4), "four malformed messages counted, the greeting not");
    assert!(bad.recv_type("frame", Duration::from_secs(10)).is_some(), "the page is still served after them");
    // A page that stops reading: it is left behind (and dropped once its send stalls), nobody waits.
    let _stalled = Ws::connect(addr).unwrap();

    // A real browser on the page.
    let out = Command::new("/usr/bin/python3")
        .arg(repo().join("tests/view/browser.py"))
        .arg(&url)
        .arg(&dir)
        .output()
        .expect("python3 (Debian's, with python3-selenium)");
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(out.status.success(), "browser.py failed:\n{text}\n{}", String::from_utf8_lossy(&out.stderr));
    let b: serde_json::Value = serde_json::from_str(&text).unwrap();
    let phase = b["phase"].as_str().unwrap();
    assert!(PHASES.contains(&phase.split(" (").next().unwrap()), "#phase shows a task phase: {phase}");
    assert!(b["console"].as_array().unwrap().is_empty(), "console errors: {}", b["console"]);
    assert_eq!(b["guard"], "simulator", "the simulator has no base guard to report");
    // the simulated operator took the stylus up at neutral and holds it
    assert_eq!(b["hand"], "engaged", "the hand indicator");
    let (damping, energy) = (b["pc-damping"].as_str().unwrap(), b["pc-energy"].as_str().unwrap());
    assert!(damping.ends_with("N·s/m") && energy.contains("mJ (worst"), "the passivity meter: {damping:?}, {energy:?}");
    let gain: f64 = b["pc-gain"].as_str().unwrap().trim_end_matches(" %").parse().expect("#pc-gain shows a percentage");
    assert!((0.0..=100.0).contains(&gain), "the contact gain: {}", b["pc-gain"]);
    let shots = b["shots"].as_array().unwrap();
    assert!(shots[0]["inked"].as_f64().unwrap() > 0.02 && shots[0]["colours"].as_u64().unwrap() > 20, "the world is drawn: {}", shots[0]);
    assert!(shots[0]["robot_px"].as_u64().unwrap() > 50, "the robot is drawn: {}", shots[0]);
    assert!(b["robot_moved_px"].as_f64().unwrap() > 3.0, "the robot's pixels moved between screenshots: {}", b["shots"]);
    for (i, f) in b["two_pages_frames"].as_array().unwrap().iter().enumerate() {
        let (a, z) = (f[0].as_u64().unwrap(), f[1].as_u64().unwrap());
        assert!(z > a, "page {} of two did not update: {f}", i + 1);
    }
    eprintln!("browser: latency {} (median {} ms), {} fps", b["latency_text"], b["latency_median_ms"], b["fps"]);

    // While the stalled page is connected, the stack goes on: frames with ever newer stamps.
    let mut stamps = Vec::new();
    let end = Instant::now() + Duration::from_secs(10);
    while stamps.len() < 20 && Instant::now() < end {
        if let Some(f) = bad.recv_type("frame", Duration::from_secs(5)) {
            if let Some(s) = f["cmd"]["stamp_ns"].as_u64() {
                stamps.push(s);
            }
        }
    }
    assert!(stamps.len() >= 20 && stamps.windows(2).all(|w| w[1] >= w[0]) && stamps.last() > stamps.first(), "{stamps:?}");

    // Stop the demo (as Ctrl-C would) and compare what the page showed with the recording.
    demo.signal(libc::SIGINT);
    let st = demo.wait(Duration::from_secs(30)).expect("the demo stops on SIGINT");
    let log = demo.rest();
    assert!(st.success(), "demo exited {st:?}: {log:?}");
    assert!(log.iter().all(|l| !l.contains("\x1b[")), "no colour codes when stderr is not a terminal: {log:?}");
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    assert_eq!(s["clean_shutdown"], true, "{s}");
    assert_eq!(s["view"]["exit"], 0, "{s}");
    let (xi, counts) = read_recording(&record);
    let mut matched = 0;
    for pair in b["xi_v"].as_array().unwrap() {
        let (shown, stamp) = (pair[0].as_str().unwrap(), pair[1].as_str().unwrap().parse::<u64>().unwrap());
        let recorded = xi.get(&stamp).unwrap_or_else(|| panic!("the page showed a robot command (stamp {stamp}) the recording does not hold"));
        assert_eq!(shown, format!("{recorded:.2}"), "#xi-v at stamp {stamp}");
        matched += 1;
    }
    let distinct: std::collections::HashSet<&str> = b["xi_v"].as_array().unwrap().iter().map(|p| p[1].as_str().unwrap()).collect();
    assert!(matched >= 20 && distinct.len() >= 10, "#xi-v follows the stream: {} stamps of {matched}", distinct.len());
    let published = s["services"]["force"]["published"].as_u64().unwrap();
    assert!(counts["force"].abs_diff(published) <= 2, "every force sent is recorded: {} of {published}", counts["force"]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_page_shows_the_link_and_the_robot_where_the_commands_in_flight_will_take_it() {
    let dir = tmp("browser-link");
    let record = dir.join("link.mcap");
    let mut cmd = Command::new(bin("teleopd"));
    cmd.args(["demo", "--seconds", "150", "--view", "127.0.0.1:0", "--prefix", &unique_prefix("viewlink")]);
    cmd.args(["--link", "zenoh", "--rtt-ms", "400", "--jitter-ms", "20", "--loss", "0.01", "--link-loopback", "--record"]).arg(&record);
    let mut demo = Lines::spawn(cmd, false);
    let mut seen = Vec::new();
    let url = demo.url(Duration::from_secs(90), &mut seen).unwrap_or_else(|| panic!("no view URL printed: {seen:?}"));
    let out = Command::new("/usr/bin/python3")
        .arg(repo().join("tests/view/browser.py"))
        .arg(&url)
        .arg(&dir)
        .arg("link")
        .output()
        .expect("python3 (Debian's, with python3-selenium)");
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(out.status.success(), "browser.py failed:\n{text}\n{}", String::from_utf8_lossy(&out.stderr));
    let b: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert!(b["console"].as_array().unwrap().is_empty(), "console errors: {}", b["console"]);
    let rtt = b["link_rtt_ms"].as_f64().unwrap();
    assert!((330.0..3000.0).contains(&rtt), "#link shows the relay's 400 ms round trip: {} ({rtt} ms)", b["link"]);
    assert!(b["link"].as_str().unwrap().contains("loss"), "and the loss: {}", b["link"]);
    let lag = b["link_picture_ms"].as_f64().unwrap_or(f64::NAN);
    assert!((150.0..3000.0).contains(&lag), "and how old the picture is, at least the relay's 200 ms one way: {} ({lag} ms)", b["link"]);
    eprintln!("browser: {} ; shots {}", b["link"], b["shots"]);
    // 400 ms of commands in flight at the base's speed: the outline is a dozen cm ahead
    assert!(b["predicted_px"].as_u64().unwrap() > 20, "the predicted robot is drawn apart from the one last seen: {}", b["shots"]);
    demo.signal(libc::SIGINT);
    let st = demo.wait(Duration::from_secs(30)).expect("the demo stops on SIGINT");
    assert!(st.success(), "demo exited {st:?}: {:?}", demo.rest());

    // The recording carries the link's status (PyPI's mcap reads it), and its replay shows it.
    let (code, r) = pypi_read(&record);
    assert_eq!(code, 0, "a complete file: {r}");
    let l = &r["topics"]["link/status"];
    assert!(l["count"].as_u64().unwrap_or(0) >= 4, "the link's status twice a second: {}", r["topics"]);
    assert!(l["sample"]["rtt_ms"].is_number() && l["schema_encoding"] == "jsonschema", "{l}");
    let truth = &r["topics"]["sim/truth"]["sample"];
    assert!(truth["age_us"].as_u64().is_some_and(|a| a >= 150_000), "the recorded picture keeps its lag across the link: {truth}");
    let (mut view, mut ws) = replay(&record);
    ws.send_text(r#"{"type":"hello"}"#).unwrap();
    let f =
        wait_for(Duration::from_secs(20), || ws.recv_type("frame", Duration::from_secs(2)).filter(|f| f["link"]["rtt_ms"].as_f64().is_some_and(|r| r > 300.0)))
            .expect("a replayed frame shows the recorded link's round trip");
    assert_eq!(f["link"]["side"], 0, "the operator station's bridge: {}", f["link"]);
    view.signal(libc::SIGTERM);
    let _ = view.wait(Duration::from_secs(10));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_recording_opens_in_pypi_mcap_and_replays_with_pause_speed_and_seek() {
    let dir = tmp("replay");
    let (record, summary) = (dir.join("run.mcap"), dir.join("summary.json"));
    let s = teleop_tests::run_demo("S2", 12, &summary, &["--record".as_ref(), record.as_os_str()]);

    // PyPI's mcap: every channel, JSON with a JSON schema, about 1000 force messages a second.
    let (code, r) = pypi_read(&record);
    assert_eq!(code, 0, "a complete file: {r}");
    let topics = r["topics"].as_object().unwrap();
    for t in ["stylus", "force", "robot_command", "robot_feedback", "haptic_stats", "laser", "sim/truth", "sim/world"] {
        let c = &topics.get(t).unwrap_or_else(|| panic!("no channel {t}: {:?}", topics.keys()));
        assert_eq!((c["message_encoding"].as_str(), c["schema_encoding"].as_str()), (Some("json"), Some("jsonschema")), "{t}");
        assert!(c["sample"]["timestamp"]["sec"].is_u64(), "{t}: a stamp as {{sec, nsec}}");
    }
    let force = &topics["force"];
    let n = force["count"].as_u64().unwrap();
    let span = (force["last"].as_u64().unwrap() - force["first"].as_u64().unwrap()) as f64 * 1e-9;
    let rate = n as f64 / span;
    eprintln!("force: {n} messages in {span:.2} s = {rate:.0}/s (teleopd published {})", s["services"]["force"]["published"]);
    assert!(n.abs_diff(s["services"]["force"]["published"].as_u64().unwrap()) <= 2, "every force teleopd sent");
    // one per stylus sample teleopd answered: about the haptic rate (the debug build under load
    // answers fewer, never more)
    assert!(rate > 500.0 && rate < 1050.0, "{rate}/s");

    // Replay: the world, the samples at the playhead, pause, seek and speed.
    let (mut view, mut ws) = replay(&record);
    let scene = ws.recv_type("scene", Duration::from_secs(10)).unwrap();
    assert_eq!(scene["source"]["mode"], "replay");
    let t_of = |ws: &mut Ws| ws.recv_type("frame", Duration::from_secs(10)).map(|f| f["replay"]["t_s"].as_f64().unwrap()).unwrap();
    // the world the simulator published comes with the recording
    assert!(scene["world"]["walls"].as_array().is_some_and(|w| !w.is_empty()), "{scene}");
    ws.send_text(r#"{"type":"hello"}"#).unwrap();
    let t1 = t_of(&mut ws);
    let t2 = wait_for(Duration::from_secs(10), || Some(t_of(&mut ws)).filter(|t| *t > t1)).expect("it plays");
    ws.send_text(r#"{"type":"pause"}"#).unwrap();
    let paused = wait_for(Duration::from_secs(10), || ws.recv_type("frame", Duration::from_secs(2)).filter(|f| f["replay"]["paused"] == true)).unwrap();
    let t_p = paused["replay"]["t_s"].as_f64().unwrap();
    assert!(t_p >= t2);
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(t_of(&mut ws), t_p, "paused");
    ws.send_text(r#"{"type":"seek","t":5.0}"#).unwrap();
    let f = wait_for(Duration::from_secs(10), || {
        ws.recv_type("frame", Duration::from_secs(2)).filter(|f| (f["replay"]["t_s"].as_f64().unwrap() - 5.0).abs() < 1e-6)
    })
    .expect("seek to 5 s");
    assert!(f["cmd"]["stamp_ns"].is_u64() && f["truth"]["stamp_ns"].is_u64(), "the samples at 5 s: {f}");
    ws.send_text(r#"{"type":"speed","value":4}"#).unwrap();
    ws.send_text(r#"{"type":"play"}"#).unwrap();
    let f = wait_for(Duration::from_secs(10), || {
        ws.recv_type("frame", Duration::from_secs(2)).filter(|f| f["replay"]["speed"] == 4.0 && f["replay"]["t_s"].as_f64().unwrap() > 5.0)
    })
    .expect("plays at 4x");
    assert_eq!(f["replay"]["paused"], false);
    view.signal(libc::SIGTERM);
    assert!(view.wait(Duration::from_secs(10)).is_some_and(|s| s.success()), "the replay stops on SIGTERM");

    // A truncated copy is refused with a clear error, or played in part with --partial.
    let bytes = std::fs::read(&record).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 3 / 5]).unwrap();
    let out = Command::new(bin("teleopd")).args(["view", "--listen", "127.0.0.1:0", "--replay"]).arg(&cut).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("is truncated") && err.contains("--partial"), "{err}");
    let mut partial = Lines::spawn(
        {
            let mut c = Command::new(bin("teleopd"));
            c.args(["view", "--listen", "127.0.0.1:0", "--partial", "--replay"]).arg(&cut);
            c
        },
        true,
    );
    let mut seen = Vec::new();
    assert!(partial.url(Duration::from_secs(30), &mut seen).is_some(), "--partial plays the complete part: {seen:?}");
    partial.signal(libc::SIGTERM);
    let _ = partial.wait(Duration::from_secs(10));

    // A foreign file, an empty one, and an MCAP file of something else.
    let foreign = dir.join("foreign.mcap");
    std::fs::write(&foreign, std::fs::read(bin("teleopd")).unwrap().get(..4096).unwrap()).unwrap();
    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let other = dir.join("other.mcap");
    {
        let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&other).unwrap())).unwrap();
        let ch = w.add_channel(0, "/chatter", "cdr", &Default::default()).unwrap();
        w.write_to_known_channel(&mcap::records::MessageHeader { channel_id: ch, sequence: 1, log_time: 1, publish_time: 1 }, b"hello").unwrap();
        w.finish().unwrap();
    }
    for (file, says) in [
        (&foreign, "is not an MCAP recording"),
        (&empty, "is not an MCAP recording"),
        (&other, "not a teleop recording"),
        (&dir.join("missing.mcap"), "cannot open"),
    ] {
        let out = Command::new(bin("teleopd")).args(["view", "--listen", "127.0.0.1:0", "--replay"]).arg(file).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(says), "{}: {err}", file.display());
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_killed_teleopd_leaves_a_recording_readable_up_to_its_last_chunk() {
    let dir = tmp("crash");
    let record = dir.join("crash.mcap");
    let prefix = unique_prefix("crash");
    let mut stack = Stack::start_with(&prefix, &StackArgs { mapping: vec!["--record".into(), record.display().to_string()], ..Default::default() });
    // at least two seconds of stylus samples recorded (the recorder flushes once a second)
    let ok = wait_for(Duration::from_secs(60), || {
        let (_, r) = pypi_read(&record);
        (r["topics"]["force"]["count"].as_u64().unwrap_or(0) >= 2000).then_some(())
    });
    assert!(ok.is_some(), "no recorded chunks");
    stack.proc("teleopd").signal(libc::SIGKILL);
    let _ = stack.proc("teleopd").wait_timeout(Duration::from_secs(5));
    stack.procs.retain(|p| p.name != "teleopd");
    let (code, r) = pypi_read(&record);
    assert_eq!(code, 2, "truncated, read up to the break: {r}");
    assert!(r["topics"]["force"]["count"].as_u64().unwrap() >= 2000 && r["topics"]["stylus"]["count"].as_u64().unwrap() >= 2000, "{r}");
    let e = teleop_lab::view::Recording::load(&record, false).unwrap_err().to_string();
    assert!(e.contains("is truncated"), "{e}");
    let rec = teleop_lab::view::Recording::load(&record, true).unwrap();
    assert!(rec.truncated.is_some() && !rec.force.is_empty() && rec.t1 > rec.t0);
    stack.stop();
    std::fs::remove_dir_all(&dir).ok();
}
