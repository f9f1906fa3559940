//! `teleopd run`: the mapping process. Wakes on every stylus sample (WaitSet, with the stylus
//! deadline as watchdog so a silent stylus is noticed without a sample), computes with the
//! newest robot feedback, answers with a force command (naming the stylus sample it answers,
//! and notifying the haptic tick that may be waiting for it) and then a robot command. Per tick
//! the loop neither logs nor allocates: it hands a `Row` and the rare status change to the
//! recorder thread (`recorder.rs`) without waking it (it drains its queues every 10 ms), which
//! writes and logs.

use crate::recorder::{self, Event, RecorderTx, Tick};
use anyhow::Result;
use iceoryx2::prelude::*;
use serde_json::json;
use shm_types::ipc::{send, Inbox, Ipc, Sample};
use shm_types::process::{self, exit};
use shm_types::{driver_status, DeviceStatus, ForceCommand, MapperStatus, RobotCommand, RobotFeedback, StylusState};
use std::path::PathBuf;
use std::time::Duration;
use teleop_core::config::TeleopdConfig;
use teleop_core::mapper::Mapper;
use teleop_core::record::Row;

pub struct RunArgs {
    pub stats_json: Option<PathBuf>,
    /// the case's name for logs, recordings and figures (S1, S2, C1..C5)
    pub case: String,
    pub record: Option<PathBuf>,
    pub flight_dir: PathBuf,
    pub flight_seconds: f64,
}

/// Rejections of one input, reported to the recorder at most once a second.
struct RejectWatch {
    input: &'static str,
    reported: u64,
    last_report_ns: u64,
}

impl RejectWatch {
    fn new(input: &'static str) -> Self {
        Self { input, reported: 0, last_report_ns: 0 }
    }

    #[inline]
    fn check<T: std::fmt::Debug + ZeroCopySend + Sample + 'static>(&mut self, inbox: &Inbox<T>, now: u64, t: f64, rec: &mut RecorderTx) {
        let total = inbox.counts().rejected;
        if total > self.reported && now.saturating_sub(self.last_report_ns) >= 1_000_000_000 {
            if let Some(reason) = inbox.last_error {
                rec.event(Event::Rejected { t, input: self.input, reason, total });
            }
            self.reported = total;
            self.last_report_ns = now;
        }
    }
}

pub fn run(cfg: TeleopdConfig, args: RunArgs) -> Result<i32> {
    let (mut rec, rec_thread) = match recorder::spawn(recorder::Settings {
        record: args.record.clone(),
        flight_dir: args.flight_dir.clone(),
        flight_rows: (args.flight_seconds * recorder::ROWS_PER_SECOND).round() as usize,
        ipc: cfg.ipc.clone(),
        case: args.case.clone(),
        range_check: Some((cfg.ipc.clone(), cfg.mapping.switching.clone())),
    }) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("teleopd: {e:#}");
            return Ok(exit::CONFIG);
        }
    };

    let ipc = Ipc::open_cfg(&cfg.ipc, "teleopd")?;
    let n = ipc.names.clone();
    let mut stylus = Inbox::<StylusState>::new(ipc.subscriber(&n.stylus())?);
    let mut feedback = Inbox::<RobotFeedback>::new(ipc.subscriber(&n.robot_feedback())?);
    let wake = ipc.listener(&n.stylus_event())?;
    let force_pub = ipc.publisher::<ForceCommand>(&n.force())?;
    let answered = ipc.notifier(&n.force_event())?;
    let cmd_pub = ipc.publisher::<RobotCommand>(&n.robot_command())?;
    // for a reader that waits instead of polling (the link's bridge)
    let cmd_out = ipc.notifier(&n.robot_command_event())?;
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| anyhow::anyhow!("iceoryx2 waitset: {e:?}"))?;
    let deadline = Duration::from_secs_f64(cfg.mapping.supervision.stylus_stale_ms / 1e3);
    let guard = waitset.attach_deadline(&wake, deadline).map_err(|e| anyhow::anyhow!("iceoryx2 waitset deadline: {e:?}"))?;

    let mut core = Mapper::new(&cfg);
    // The answer path, measured where it ends: wake-up → force out, and stylus stamp → force out
    // (the haptic tick's publish, the wake-up, the compute). Recording never allocates.
    let new_h = || hdrhistogram::Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3).expect("histogram bounds");
    let (mut wake_to_force, mut stylus_to_force) = (new_h(), new_h());
    let (mut published_force, mut published_cmd, mut send_errors) = (0u64, 0u64, 0u64);
    let mut last_status = core.status();
    let mut last_stylus: Option<StylusState> = None;
    let mut last_guarded: Option<bool> = None;
    let (mut stylus_rejects, mut feedback_rejects) = (RejectWatch::new("stylus"), RejectWatch::new("robot feedback"));
    let t_start = shm_types::now_ns();
    let secs = |now: u64| now.saturating_sub(t_start) as f64 * 1e-9;
    tracing::info!(
        prefix = %cfg.ipc.prefix,
        case = %args.case,
        switching = ?cfg.mapping.case.switching,
        mapping = ?cfg.mapping.case.mapping,
        force_feedback = cfg.mapping.case.force_feedback,
        ?deadline,
        record = ?args.record,
        "teleopd running, status {}",
        last_status.name()
    );
    // After the recorder thread is spawned: threads created later would inherit the policy.
    // No mlockall: it would make every mapped page resident (+3.5 MiB) for page faults the
    // loop does not take once warm.
    let rtc = &cfg.mapping.realtime;
    let rt = shm_types::rt::setup(false, rtc.rt_priority, (rtc.cpu >= 0).then_some(rtc.cpu as usize));
    if !rt.errors.is_empty() {
        tracing::warn!("teleopd runs without the real-time set-up of mapping.realtime: {}", rt.errors.join("; "));
    }
    let mut sd = shm_types::notify::Notifier::from_env();
    sd.ready();

    let mut code = exit::OK;
    while !process::stop_requested() {
        let r = waitset.wait_and_process_once(|id| {
            if id.has_event_from(&guard) {
                // consume the wake-ups; the samples themselves are drained below
                let _ = wake.try_wait(|_| {});
            }
            CallbackProgression::Continue
        });
        if let Err(e) = r {
            tracing::error!("waitset failed: {e:?}");
            code = exit::IPC;
            break;
        }
        // The force first: the haptic tick that sent this stylus sample may be waiting for its
        // answer (same-tick closure). The robot command, the guard's state, the recorder and
        // the logs come after it is out.
        let now = shm_types::now_ns();
        let fresh = stylus.poll(now);
        let fb = feedback.poll(now);
        if let Some(fb) = &fb {
            core.on_feedback(fb, now);
        }
        if let Some(s) = &fresh {
            core.on_stylus(s, now);
            last_stylus = Some(*s);
        }
        let out = core.step(now);
        // The force answers a stylus sample; with no new sample there is nothing to answer,
        // and the haptic driver ramps down by itself when forces stop.
        let live = core.stylus_fresh(now);
        let force_due = fresh.is_some() || !live;
        if force_due {
            if send(&force_pub, out.force).is_ok() {
                published_force += 1;
                if let Some(s) = &fresh {
                    let out_ns = shm_types::now_ns();
                    let _ = wake_to_force.record(out_ns.saturating_sub(now).max(1));
                    let _ = stylus_to_force.record(out_ns.saturating_sub(s.stamp_ns).max(1));
                }
                let _ = answered.notify();
            } else {
                send_errors += 1;
            }
        }
        if send(&cmd_pub, out.command).is_ok() {
            published_cmd += 1;
            let _ = cmd_out.notify();
        } else {
            send_errors += 1;
        }
        if let Some(fb) = &fb {
            // (a simulator has no guard to report)
            let guarded = fb.has(driver_status::GUARDED);
            if !fb.has(driver_status::SIMULATED) && last_guarded != Some(guarded) {
                rec.event(Event::Guard { t: secs(now), guarded, first: last_guarded.is_none() });
                last_guarded = Some(guarded);
            }
        }
        let t = secs(now);
        rec.row(Row::new(t, last_stylus.as_ref().filter(|_| live), &out));
        rec.tick(Tick { stylus: fresh, feedback: fb, force: force_due.then_some(out.force), command: out.command });
        if core.status() != last_status {
            let announced = last_stylus.is_some_and(|s| s.status == DeviceStatus::Stopping as u32);
            rec.event(Event::Status { t, from: last_status, to: core.status(), announced });
            last_status = core.status();
        }
        stylus_rejects.check(&stylus, now, t, &mut rec);
        feedback_rejects.check(&feedback, now, t, &mut rec);
        sd.watchdog();
    }

    // Safe state: zero force, zero base velocity, arm holds.
    sd.stopping();
    let now = shm_types::now_ns();
    let out = core.safe_stop(now);
    for _ in 0..3 {
        let _ = send(&force_pub, out.force);
        let _ = send(&cmd_pub, out.command);
    }
    rec.row(Row::new(secs(now), None, &out));
    rec.tick(Tick { stylus: None, feedback: None, force: Some(out.force), command: out.command });
    if core.status() != last_status {
        rec.event(Event::Status { t: secs(now), from: last_status, to: core.status(), announced: true });
    }
    tracing::info!(signal = process::last_signal(), "teleopd stopping");
    let record_dropped = rec.rows_dropped();
    let events_dropped = rec.events_dropped();
    drop(rec);
    let summary = rec_thread.join().unwrap_or_default();
    if record_dropped > 0 {
        tracing::warn!("the recorder queue was full: {record_dropped} rows were dropped (not recorded, not in the flight recorder)");
    }
    if let Some(e) = &summary.record_error {
        tracing::error!("the recording is incomplete: {e}");
    }
    if let Some(p) = &args.record {
        let what = if crate::mcap_out::is_mcap(p) { "messages" } else { "rows" };
        tracing::info!("recorded {} {what} to {}", summary.recorded, p.display());
    }
    let (sc, fc) = (stylus.counts(), feedback.counts());
    if sc.rejected + fc.rejected > 0 {
        tracing::warn!("rejected samples: stylus {}, robot feedback {}", sc.rejected, fc.rejected);
    }
    if let Some(path) = args.stats_json {
        let us = |h: &hdrhistogram::Histogram<u64>| {
            let q = |p: f64| h.value_at_quantile(p) as f64 / 1e3;
            json!({ "n": h.len(), "p50": q(0.5), "p99": q(0.99), "p999": q(0.999), "max": h.max() as f64 / 1e3 })
        };
        let s = json!({
            "process": "teleopd",
            "case": args.case,
            "services": {
                "stylus": sc,
                "robot_feedback": fc,
                "force": { "published": published_force },
                "robot_command": { "published": published_cmd },
            },
            "send_errors": send_errors,
            "realtime": rt,
            "status_at_stop": MapperStatus::name(last_status),
            "status_changes": summary.status_changes,
            "faults": core.faults,
            "force_rejected": core.force_rejected,
            "field_bounded": core.field_bounded,
            "mode_switches": core.mode_switches,
            "answer_path_us": { "wake_to_force": us(&wake_to_force), "stylus_to_force": us(&stylus_to_force) },
            "record_file": args.record,
            "record_rows": summary.recorded,
            "record_error": summary.record_error,
            "record_dropped": record_dropped,
            "events_dropped": events_dropped,
            "flight_dumps": summary.flight_dumps,
            // merged into `teleopd demo`'s summary
            "summary": { "case": args.case, "record_dropped": record_dropped },
        });
        std::fs::write(path, s.to_string())?;
    }
    Ok(code)
}
