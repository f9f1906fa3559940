//! `teleopd run` alone, with this test playing the haptic driver and the robot proxy over the
//! same iceoryx2 services: forces answer the stylus sample they were computed from; bad samples
//! are rejected, counted and never reach an output; a silent stylus is noticed by the WaitSet
//! deadline and holds the robot; silent feedback stops the base; fresh inputs blend back; the
//! recording parses and plots; SIGUSR1 and stale inputs leave flight-recorder files.

use shm_types::ipc::{send, Ipc, Pub, Sub, Svc};
use shm_types::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use teleop_core::record::{comment_value, parse_csv};
use teleop_tests::{bin, unique_prefix, Proc};

const P_M: [f64; 3] = [0.03, 0.04, 0.0];
const Q_M: [f64; 3] = [0.2, 0.15, 0.05];
const D: f64 = 2.0;
/// teleopd's supervision bounds (defaults), in ns as it compares them
const STYLUS_STALE_NS: u64 = 20_000_000;
const ROBOT_STALE_NS: u64 = 200_000_000;

/// A received sample.
#[derive(Clone, Copy)]
struct Got<T> {
    v: T,
}

/// The haptic driver's and the robot proxy's ends of the four services.
struct Peer {
    _ipc: Ipc,
    stylus: Pub<StylusState>,
    wake: iceoryx2::port::notifier::Notifier<Svc>,
    feedback: Pub<RobotFeedback>,
    force_sub: Sub<ForceCommand>,
    cmd_sub: Sub<RobotCommand>,
    seq_s: u64,
    seq_f: u64,
    last_fb: Instant,
    /// stamp of the last feedback sample sent
    last_fb_ns: u64,
    /// stamp of the last stylus sample sent
    last_stylus_ns: u64,
    forces: Vec<Got<ForceCommand>>,
    cmds: Vec<Got<RobotCommand>>,
}

fn good_stylus(seq: u64) -> StylusState {
    StylusState {
        seq,
        stamp_ns: now_ns(),
        status: DeviceStatus::Ok as u32,
        buttons: 0,
        engagement: shm_types::Engagement::Engaged as u32,
        _reserved: 0,
        joints: [0.0; 6],
        p_m: P_M,
        q_m: Q_M,
    }
}

fn good_feedback(seq: u64) -> RobotFeedback {
    RobotFeedback {
        seq,
        stamp_ns: now_ns(),
        status: driver_status::CONNECTED | driver_status::SIMULATED,
        d: D,
        d_bo: [1.5, 0.3],
        d_st: [1.0, 0.2, 0.0],
        f_tou: [0.0; 3],
        ..Default::default()
    }
}

impl Peer {
    fn open(prefix: &str) -> Peer {
        let ipc = Ipc::open(prefix, "supervision-test").unwrap();
        let n = ipc.names.clone();
        Peer {
            stylus: ipc.publisher(&n.stylus()).unwrap(),
            wake: ipc.notifier(&n.stylus_event()).unwrap(),
            feedback: ipc.publisher(&n.robot_feedback()).unwrap(),
            force_sub: ipc.subscriber(&n.force()).unwrap(),
            cmd_sub: ipc.subscriber(&n.robot_command()).unwrap(),
            _ipc: ipc,
            seq_s: 0,
            seq_f: 0,
            last_fb: Instant::now() - Duration::from_secs(1),
            last_fb_ns: 0,
            last_stylus_ns: 0,
            forces: vec![],
            cmds: vec![],
        }
    }

    fn poll(&mut self) {
        while let Ok(Some(s)) = self.force_sub.receive() {
            self.forces.push(Got { v: *s });
        }
        while let Ok(Some(s)) = self.cmd_sub.receive() {
            self.cmds.push(Got { v: *s });
        }
    }

    /// Publishes a stylus sample and wakes teleopd, as haptic-driver's tick does.
    fn send_stylus(&mut self, f: impl FnOnce(&mut StylusState)) -> u64 {
        self.seq_s += 1;
        let mut s = good_stylus(self.seq_s);
        f(&mut s);
        send(&self.stylus, s).unwrap();
        self.last_stylus_ns = s.stamp_ns;
        self.wake.notify().unwrap();
        self.seq_s
    }

    fn send_feedback(&mut self, f: impl FnOnce(&mut RobotFeedback)) {
        self.seq_f += 1;
        let mut s = good_feedback(self.seq_f);
        f(&mut s);
        send(&self.feedback, s).unwrap();
        self.last_fb_ns = s.stamp_ns;
    }

    /// Good feedback at 100 Hz, as the proxy sends it.
    fn feedback_due(&mut self) {
        if self.last_fb.elapsed() >= Duration::from_millis(10) {
            self.send_feedback(|_| {});
            self.last_fb = Instant::now();
        }
    }

    /// Polls until a robot command newer than the `after`-th one satisfies `pred`.
    fn wait_cmd(&mut self, after: usize, timeout: Duration, pred: impl Fn(&RobotCommand) -> bool) -> RobotCommand {
        let end = Instant::now() + timeout;
        loop {
            self.poll();
            if let Some(c) = self.cmds[after.min(self.cmds.len())..].iter().find(|c| pred(&c.v)) {
                return c.v;
            }
            assert!(Instant::now() < end, "no matching robot command within {timeout:?}");
            std::thread::sleep(Duration::from_micros(100));
        }
    }

    /// One haptic tick in lockstep: feedback when due (if `feedback`), a good stylus sample,
    /// then the robot command answering it. Returns that command.
    fn tick(&mut self, feedback: bool) -> RobotCommand {
        let t0 = Instant::now();
        if feedback {
            self.feedback_due();
        }
        let n = self.cmds.len();
        let seq = self.send_stylus(|_| {});
        let c = self.wait_cmd(n, Duration::from_millis(500), |c| c.stylus_seq == seq);
        let left = Duration::from_millis(1).saturating_sub(t0.elapsed());
        std::thread::sleep(left);
        c
    }

    /// `count` ticks; returns every robot command teleopd sent from the one answering the first
    /// tick's sample to the one answering the last, including those its deadline sent between
    /// them (a stalled test leaves the stylus silent beyond it, and that must show).
    fn ticks(&mut self, count: usize, feedback: bool) -> Vec<RobotCommand> {
        let first = self.tick(feedback).seq;
        let mut last = first;
        for _ in 1..count {
            last = self.tick(feedback).seq;
        }
        self.cmds.iter().map(|c| c.v).filter(|c| (first..=last).contains(&c.seq)).collect()
    }

    /// Ticks (with feedback) until teleopd answers `running`: after a hold it blends back
    /// first, so a phase run again starts where its first attempt did. Returns that answer.
    fn until_running(&mut self) -> RobotCommand {
        let end = Instant::now() + Duration::from_secs(10);
        loop {
            let c = self.tick(true);
            if status(&c) == "running" {
                return c;
            }
            assert!(Instant::now() < end, "not back to running within 10 s");
        }
    }

    /// Silence from the stylus for `d` (feedback goes on if `feedback`).
    fn silent(&mut self, d: Duration, feedback: bool) {
        let end = Instant::now() + d;
        while Instant::now() < end {
            if feedback {
                self.feedback_due();
            }
            self.poll();
            std::thread::sleep(Duration::from_micros(500));
        }
    }
}

fn status(c: &RobotCommand) -> &'static str {
    MapperStatus::name_of(c.status)
}

/// η that S2 computes for the test's stylus far from everything (Eqs. 7–10).
fn expected_eta() -> [f64; 2] {
    let cfg = teleop_core::config::TeleopdConfig::default();
    let (x, y) = teleop_core::xi::normalise(&cfg.mapping.switching, P_M[0], P_M[1]);
    let xi = teleop_core::xi::xi(&cfg.mapping.switching, D, x, y);
    [xi.xi_v * 1.5 * P_M[0], xi.xi_omega * 1.0 * P_M[1]]
}

/// Why a phase must be run again: the machine stalled the test (or teleopd) for longer than the
/// 20 ms stylus deadline, and teleopd rightly held the robot. Real failures panic.
#[derive(Debug)]
struct Disturbed(&'static str);

/// Checks a resumption, given every command teleopd sent meanwhile: starts from η = 0, η moves at most by its full value·Δt/300 ms between
/// commands, resuming → running, ends at the live value.
fn check_blend_back(cmds: &[RobotCommand], what: &str) -> Result<(), Disturbed> {
    let target = expected_eta();
    if cmds.iter().any(|c| status(c) == "stylus_stale") {
        return Err(Disturbed("stylus stale while blending back"));
    }
    // The test's port keeps only the newest command: a gap in the numbers means it was stalled
    // while teleopd sent more than one (its deadline's hold among them, unseen).
    if cmds.windows(2).any(|w| w[1].seq != w[0].seq + 1) {
        return Err(Disturbed("commands missed while blending back"));
    }
    assert_eq!(status(&cmds[0]), "resuming", "{what}: first live command");
    assert!(cmds[0].eta[0].abs() < 1e-9 && cmds[0].eta[1].abs() < 1e-9, "{what}: first η {:?}", cmds[0].eta);
    let mut running = false;
    for w in cmds.windows(2) {
        let dt = (w[1].stamp_ns - w[0].stamp_ns) as f64 / 300e6;
        for (i, t) in target.iter().enumerate() {
            let step = (w[1].eta[i] - w[0].eta[i]).abs();
            assert!(step <= t.abs() * dt + 1e-9, "{what}: η[{i}] stepped by {step} in {dt} of the blend");
        }
        match status(&w[1]) {
            "running" => running = true,
            "resuming" => assert!(!running, "{what}: resuming after running"),
            s => panic!("{what}: status {s} while blending back"),
        }
    }
    assert!(running, "{what}: never back to running");
    let last = cmds.last().unwrap();
    assert!((last.eta[0] - target[0]).abs() < 1e-9 && (last.eta[1] - target[1]).abs() < 1e-9, "{what}: η {:?} vs {target:?}", last.eta);
    Ok(())
}

/// η is the live value scaled by one blend factor b ∈ [0, 1] (running: b = 1; holds: b = 0):
/// anything a bad input caused would break the proportion or the bound.
fn assert_live_or_blended(c: &RobotCommand) {
    let t = expected_eta();
    let b = c.eta[0] / t[0];
    assert!((-1e-12..=1.0 + 1e-9).contains(&b), "η {:?} vs live {t:?}", c.eta);
    assert!((c.eta[1] - b * t[1]).abs() < 1e-9, "η {:?} is not a blend of the live {t:?}", c.eta);
    if status(c) == "running" {
        assert!((b - 1.0).abs() < 1e-9, "running with η {:?}, live {t:?}", c.eta);
    }
}

/// Runs a phase again (up to six times) when the machine disturbed it.
fn retry(what: &str, mut f: impl FnMut() -> Result<(), Disturbed>) {
    for attempt in 1..=6 {
        match f() {
            Ok(()) => return,
            Err(Disturbed(why)) => eprintln!("{what}: attempt {attempt} disturbed ({why}); again"),
        }
    }
    panic!("{what}: disturbed six times in a row: the machine is too loaded for this test");
}

fn flight_files(dir: &Path, prefix: &str, reason: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir).map(|rd| rd.filter_map(|e| e.ok()).map(|e| e.path()).collect()).unwrap_or_default();
    v.retain(|p| {
        let n = p.file_name().unwrap().to_string_lossy();
        n.starts_with(&format!("teleopd-flight-{prefix}-")) && n.ends_with(&format!("-{reason}.csv"))
    });
    v
}

#[test]
fn supervision_rejection_recording_and_flight_recorder_end_to_end() {
    let prefix = unique_prefix("sup");
    let dir = teleop_tests::scratch_dir(&prefix);
    let (stats, record, log, flight) = (dir.join("teleopd.json"), dir.join("run.csv"), dir.join("teleopd.log"), dir.join("flight"));
    let child = Command::new(bin("teleopd"))
        .args(["run", "--prefix", &prefix, "--stats-json", stats.to_str().unwrap(), "--record", record.to_str().unwrap()])
        .args(["--flight-dir", flight.to_str().unwrap(), "--flight-seconds", "5"])
        .env("RUST_LOG", "info")
        .env("NO_COLOR", "1")
        .stdin(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .unwrap();
    let mut td = Proc { name: "teleopd".into(), child };
    let mut peer = Peer::open(&prefix);
    let sup = teleop_core::config::TeleopdConfig::default().mapping.supervision;
    assert_eq!(((sup.stylus_stale_ms * 1e6) as u64, (sup.robot_stale_ms * 1e6) as u64), (STYLUS_STALE_NS, ROBOT_STALE_NS));

    // Before any stylus sample, the deadline wakes the loop: `starting`, robot holds.
    let c = peer.wait_cmd(0, Duration::from_secs(10), |_| true);
    assert_eq!(status(&c), "starting");
    assert_eq!(c.eta, [0.0; 2]);

    // Running: each force answers the stylus sample just published.
    let target = expected_eta();
    assert!(target[0] > 0.04 && target[1] > 0.03, "{target:?}");
    let mut last = c;
    let mut running = 0;
    let t_run = Instant::now();
    while running < 300 {
        assert!(t_run.elapsed() < Duration::from_secs(10), "never 300 ticks in a row running");
        let nf = peer.forces.len();
        last = peer.tick(true);
        peer.poll();
        // The force of the same wake-up (same stamp; after a test stalled past the deadline a
        // hold's force carries the same stylus sample). Missing only if the stalled test missed
        // it: then this tick does not count towards the 300.
        let f = peer.forces[nf..].iter().find(|f| f.v.stamp_ns == last.stamp_ns).map(|f| f.v);
        running = match f {
            Some(f) => {
                assert_eq!((f.stylus_seq, f.status), (last.stylus_seq, last.status), "the force answers the same stylus sample");
                if status(&last) == "running" {
                    running + 1
                } else {
                    0
                }
            }
            None => 0,
        };
    }
    assert_eq!(status(&last), "running");
    assert!((last.eta[0] - target[0]).abs() < 1e-9 && (last.eta[1] - target[1]).abs() < 1e-9, "η {:?} vs {target:?}", last.eta);
    let running_q_s = last.q_s;
    let answered = peer.forces.iter().filter(|f| f.v.stylus_seq > 0).count();
    assert!(answered >= 300, "{answered} forces answered stylus samples");
    let f = peer.forces.last().unwrap().v;
    assert!(f.f_e[0] < -0.1, "S2 far from everything: the obstacle repels ({:?})", f.f_e);

    // Bad samples of both inputs, each followed by a good stylus sample that wakes teleopd.
    let (mut bad_s, mut bad_f) = (0u64, 0u64);
    let from = peer.cmds.len();
    for i in 0..60 {
        let n = peer.cmds.len();
        match i % 3 {
            0 => peer.send_stylus(|s| s.p_m[0] = f64::NAN),
            1 => peer.send_stylus(|s| s.p_m[1] = 0.9),
            _ => peer.send_stylus(|s| s.q_m[2] = f64::INFINITY),
        };
        bad_s += 1;
        // the wake-up it caused, with nothing new to use: the last good sample stands
        peer.wait_cmd(n, Duration::from_millis(500), |_| true);
        match i % 4 {
            0 => peer.send_feedback(|f| f.d = f64::NAN),
            1 => peer.send_feedback(|f| f.d = -1.0),
            2 => peer.send_feedback(|f| f.d_bo = [f64::INFINITY, 0.0]),
            _ => peer.send_feedback(|f| f.f_tou = [500.0, 0.0, 0.0]),
        }
        bad_f += 1;
        peer.tick(false);
        peer.tick(true);
    }
    peer.poll();
    for c in &peer.cmds[from..] {
        let c = &c.v;
        assert_eq!(c.validate(), Ok(()));
        // had a bad stylus or distance got in, η would differ (NaN → 0, p_m 0.9 → saturated,
        // d → 0 stops the base)
        assert_live_or_blended(c);
        assert!(c.q_s == running_q_s, "q_s {:?}", c.q_s);
    }
    // running, or blending back after a scheduling stall of this shared machine (one stall
    // means resume_ms of blending): never held because of a bad sample
    let still_running = peer.cmds[from..].iter().filter(|c| matches!(status(&c.v), "running" | "resuming")).count();
    let mut seen: Vec<(&str, usize)> = Vec::new();
    for c in &peer.cmds[from..] {
        match seen.iter_mut().find(|(n, _)| *n == status(&c.v)) {
            Some(e) => e.1 += 1,
            None => seen.push((status(&c.v), 1)),
        }
    }
    assert!(still_running * 10 >= (peer.cmds.len() - from) * 9, "bad samples do not disturb the loop: statuses {seen:?}");
    for f in &peer.forces {
        assert_eq!(f.v.validate(), Ok(()));
        assert!(f.v.f_e.iter().all(|v| v.is_finite() && v.abs() < 3.5));
    }

    // The stylus goes silent: the deadline notices, the robot holds, the force is zero; then it
    // is back and the references blend back, not step.
    retry("stylus stale and back", || {
        // the last stylus sample: teleopd ages it from its stamp (or from when it took it, the
        // stamp of its answer, if that is earlier)
        let answer = peer.until_running();
        let origin = peer.last_stylus_ns.min(answer.stamp_ns);
        let n = peer.cmds.len();
        let nf = peer.forces.len();
        peer.wait_cmd(n, Duration::from_millis(500), |c| c.status == MapperStatus::StylusStale as u32);
        peer.silent(Duration::from_millis(150), true);
        // Judged by teleopd's stamps, not the test's clock (either process may stall): stale
        // exactly when stylus_stale_ms passed since that sample…
        let since: Vec<_> = peer.cmds.iter().map(|g| g.v).filter(|c| c.seq > answer.seq).collect();
        for c in &since {
            let age = c.stamp_ns - origin;
            assert_eq!(status(c) == "stylus_stale", age > STYLUS_STALE_NS, "status {} {age} ns after the last sample", status(c));
        }
        // …and the deadline wakes the loop every ~20 ms without one (the test's one-sample port
        // misses commands while it is stalled: only consecutive numbers tell the period).
        let gaps: Vec<u64> = std::iter::once(answer)
            .chain(since.iter().copied())
            .collect::<Vec<_>>()
            .windows(2)
            .filter(|w| w[1].seq == w[0].seq + 1)
            .map(|w| w[1].stamp_ns - w[0].stamp_ns)
            .collect();
        if gaps.len() < 3 {
            return Err(Disturbed("missed the deadline's commands"));
        }
        assert!(gaps.iter().min().unwrap() < &(2 * STYLUS_STALE_NS), "no wake-up within twice the deadline: {gaps:?} ns");
        let stale: Vec<_> = peer.cmds[n..].iter().map(|g| g.v).skip_while(|c| status(c) != "stylus_stale").collect();
        for c in &stale {
            assert_eq!(status(c), "stylus_stale");
            assert_eq!(c.eta, [0.0; 2], "robot command holds");
            assert_eq!(c.mode, Mode::Hold as u32);
            assert_eq!(c.q_s, running_q_s, "the arm holds");
        }
        let stale_forces: Vec<_> = peer.forces[nf..].iter().filter(|f| f.v.status == MapperStatus::StylusStale as u32).collect();
        assert!(!stale_forces.is_empty() && stale_forces.iter().all(|f| f.v.f_e == [0.0; 3]));
        check_blend_back(&peer.ticks(450, true), "stylus back")
    });

    // The feedback goes silent: after 200 ms no driving blind and no robot-derived force; then
    // it is back and η blends back.
    retry("robot stale and back", || {
        peer.last_fb = Instant::now() - Duration::from_secs(1);
        peer.until_running();
        let (n, nf) = (peer.cmds.len(), peer.forces.len());
        let t_fb = Instant::now();
        let mut cmds = Vec::new();
        while t_fb.elapsed() < Duration::from_millis(450) {
            cmds.push(peer.tick(false));
        }
        assert!(cmds.iter().any(|c| status(c) == "robot_stale"), "status robot_stale");
        // Judged by teleopd's stamps, not the test's clock (either process may stall): robot
        // stale only once robot_stale_ms passed since the last feedback was sent, and by then
        // since teleopd had it (at the latest when it answered this phase's first sample).
        for c in &cmds {
            match status(c) {
                "robot_stale" => {
                    assert!(c.stamp_ns - peer.last_fb_ns > ROBOT_STALE_NS, "robot stale {} ns after the last feedback", c.stamp_ns - peer.last_fb_ns)
                }
                "running" | "resuming" => {
                    assert!(
                        c.stamp_ns - cmds[0].stamp_ns <= ROBOT_STALE_NS,
                        "{} {} ns after teleopd had the last feedback",
                        status(c),
                        c.stamp_ns - cmds[0].stamp_ns
                    )
                }
                _ => {}
            }
        }
        let stale: Vec<_> = cmds.iter().skip_while(|c| status(c) != "robot_stale").collect();
        for c in &stale {
            // (a stalled test may make the stylus stale meanwhile: a hold too)
            assert!(matches!(status(c), "robot_stale" | "stylus_stale"), "{}", status(c));
            assert_eq!(c.eta, [0.0; 2], "no driving blind");
        }
        peer.poll();
        let stale_forces: Vec<_> = peer.forces[nf..].iter().filter(|f| f.v.status == MapperStatus::RobotStale as u32).collect();
        assert!(!stale_forces.is_empty() && stale_forces.iter().all(|f| f.v.f_e == [0.0; 3]), "no robot-derived force");
        // every command teleopd sent meanwhile, not only the answers: a stall of the test
        // shows as a stylus hold, or as a gap where the test's one-sample port missed it
        let all: Vec<_> = peer.cmds[n..].iter().map(|g| g.v).collect();
        if all.iter().any(|c| status(c) == "stylus_stale") || all.windows(2).any(|w| w[1].seq != w[0].seq + 1) {
            return Err(Disturbed("stylus stale, or commands missed, while the robot was stale"));
        }
        peer.last_fb = Instant::now() - Duration::from_secs(1);
        let back: Vec<_> = peer.ticks(450, true).into_iter().skip_while(|c| status(c) == "robot_stale").collect();
        check_blend_back(&back, "feedback back")
    });

    // SIGUSR1: the flight recorder writes its ring (the stylus stays live meanwhile).
    td.signal(libc::SIGUSR1);
    let t_sig = Instant::now();
    let dumped = loop {
        peer.tick(true);
        if let Some(f) = flight_files(&flight, &prefix, "sigusr1").pop() {
            break f;
        }
        assert!(t_sig.elapsed() < Duration::from_secs(3), "no flight-recorder file after SIGUSR1");
    };
    // let the writer finish
    let t_found = Instant::now();
    while t_found.elapsed() < Duration::from_millis(100) {
        peer.tick(true);
    }
    // Stop while the stylus is live (the log must say running -> stopping): samples go on until
    // teleopd exits, so a stall of either process past the 20 ms deadline cannot make it stale.
    peer.tick(true);
    td.signal(libc::SIGTERM);
    let t_term = Instant::now();
    let st = loop {
        peer.send_stylus(|_| {});
        if let Some(st) = td.wait_timeout(Duration::from_millis(1)) {
            break st;
        }
        assert!(t_term.elapsed() < Duration::from_secs(5), "teleopd did not stop within 5 s of SIGTERM");
    };
    assert!(st.success(), "teleopd exited {st:?}");

    let text = std::fs::read_to_string(&dumped).unwrap();
    let ring = parse_csv(&text).unwrap();
    assert_eq!(comment_value(&text, "case"), Some("S2"));
    assert_eq!(comment_value(&text, "reason"), Some("sigusr1"));
    assert!(ring.len() > 1000 && ring.len() <= 5000, "{} rows in a 5 s ring", ring.len());
    assert!(ring.windows(2).all(|w| w[1].t >= w[0].t), "oldest first");
    // and the stale inputs left theirs
    for reason in ["stylus_stale", "robot_stale"] {
        let files = flight_files(&flight, &prefix, reason);
        assert!(!files.is_empty(), "no {reason} flight-recorder file");
        let text = std::fs::read_to_string(&files[0]).unwrap();
        let rows = parse_csv(&text).unwrap();
        assert_eq!(comment_value(&text, "reason"), Some(reason));
        assert_eq!(MapperStatus::name_of(rows.last().unwrap().status), reason, "the dump ends at the event");
    }

    // Counted, all of them.
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert_eq!(s["services"]["stylus"]["rejected"].as_u64(), Some(bad_s), "{s}");
    assert_eq!(s["services"]["robot_feedback"]["rejected"].as_u64(), Some(bad_f), "{s}");
    assert_eq!(s["record_dropped"].as_u64(), Some(0));
    assert_eq!(s["case"], "S2");
    assert_eq!(s["faults"].as_u64(), Some(0));
    assert!(s["flight_dumps"].as_array().unwrap().len() >= 3);

    // The log names every status change.
    let log = std::fs::read_to_string(&log).unwrap();
    for change in [
        "status starting -> resuming",
        "status resuming -> running",
        "status running -> stylus_stale",
        "status stylus_stale -> resuming",
        "status running -> robot_stale",
        "status robot_stale -> resuming",
        "status running -> stopping",
    ] {
        assert!(log.contains(change), "log lacks `{change}`:\n{log}");
    }
    assert!(log.contains("rejected stylus sample") && log.contains("rejected robot feedback sample"), "{log}");

    // The recording: every tick, the case, and only good inputs in it.
    let text = std::fs::read_to_string(&record).unwrap();
    assert_eq!(comment_value(&text, "case"), Some("S2"));
    let rows = parse_csv(&text).unwrap();
    assert_eq!(rows.len() as u64, s["record_rows"].as_u64().unwrap());
    assert_eq!(rows.len() as u64, s["services"]["robot_command"]["published"].as_u64().unwrap() + 1, "one row per tick, and the stop");
    for name in ["starting", "resuming", "running", "stylus_stale", "robot_stale", "stopping"] {
        assert!(rows.iter().any(|r| MapperStatus::name_of(r.status) == name), "no `{name}` row");
    }
    for r in rows.iter().filter(|r| r.status == MapperStatus::Running as u32) {
        assert_eq!(r.p_m, P_M);
        assert_eq!(r.d, D);
        assert!(r.f_e.iter().chain(&r.eta).chain(&r.q_s).all(|v| v.is_finite()));
    }

    // …and plots.
    let figs = dir.join("figs");
    let out = Command::new(bin("teleopd")).args(["plot", "run"]).arg(&record).arg("--out").arg(&figs).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let listed = String::from_utf8_lossy(&out.stdout);
    assert_eq!(listed.lines().count(), 5, "{listed}");
    for name in ["run_stylus.svg", "run_eta.svg", "run_q_s.svg", "run_xi.svg", "run_forces.svg"] {
        let svg = std::fs::read_to_string(figs.join(name)).unwrap();
        assert!(svg.contains("case S2") && svg.contains("stylus_stale") && svg.contains("robot_stale"), "{name}");
    }
    // an unreadable recording is an error, not a figure
    std::fs::write(dir.join("bad.csv"), "t,x\n1,2\n").unwrap();
    let out = Command::new(bin("teleopd")).args(["plot", "run"]).arg(dir.join("bad.csv")).arg("--out").arg(&figs).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("header"));
    std::fs::remove_dir_all(&dir).ok();
}
