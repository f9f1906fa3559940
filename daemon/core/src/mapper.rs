//! The mapper: the mapping loop's pure core. One call per wake-up turns the newest stylus sample
//! and robot feedback into a force command and a robot command, for whichever case is
//! configured, and supervises its inputs (stale → hold; fresh again → blend back, never step)
//! and the stylus's engagement (no hand, docked, clutched, not yet at neutral → hold; the arm
//! mapping re-anchored on each re-engagement, so the arm takes up from where it stopped).

use crate::cases::{CaseConfig, Switching};
use crate::config::{MappingConfig, TeleopdConfig};
use crate::feedback::{self, ForceTerms};
use crate::guidance;
use crate::mapping::Mapping;
use crate::xi::{self, XiLaw};
use shm_types::ipc::Sample;
use shm_types::{buttons, driver_status, DeviceStatus, Engagement, ForceCommand, MapperStatus, Mode, RobotCommand, RobotFeedback, StylusState, Xi};

/// Everything one step produced, for the ports and for the recorder.
#[derive(Debug, Clone, Copy, Default)]
pub struct Outputs {
    pub force: ForceCommand,
    pub command: RobotCommand,
    pub terms: ForceTerms,
    /// normalised stylus position (x̃, ỹ), Eq. (7)
    pub x_norm: [f64; 2],
    pub d: f64,
}

pub struct Mapper {
    cfg: MappingConfig,
    case: CaseConfig,
    mapping: Mapping,
    gripper_max: f64,
    stylus_stale_ns: u64,
    robot_stale_ns: u64,
    resume_ns: f64,
    lost_link_ns: u64,
    neutral_radius_m: f64,

    /// newest samples, each with where its age counts from ([`Sample::age_origin`])
    stylus: Option<(StylusState, u64)>,
    feedback: Option<(RobotFeedback, u64)>,
    status: MapperStatus,
    /// manual switching: true = navigation (stylus drives the base)
    navigation: bool,
    gripper_open: bool,
    buttons: u32,
    /// 0 → 1 while the references blend back after a stylus hold (or a fault)
    stylus_ramp: Ramp,
    /// 0 → 1 while η and the force blend back after robot feedback went stale
    robot_ramp: Ramp,
    /// the arm reference last sent; a hold keeps it, a resume blends away from it
    held_q_s: [f64; 3],
    last_q_s: [f64; 3],
    seq_force: u64,
    seq_cmd: u64,
    pub mode_switches: u64,
    /// ticks whose outputs failed the sample checks and were replaced by a hold
    pub faults: u64,
    /// ticks whose force inputs were unusable (a singular stylus pose, a non-finite vector):
    /// no force from them
    pub force_rejected: u64,
    /// ticks whose F_e the field bound cut ([`feedback::FieldBound`])
    pub field_bounded: u64,
    field: feedback::FieldBound,
    /// δ: the arm mapping's anchor, Q_m − δ is what maps to Q_s (indexing; zero until the first
    /// re-engagement)
    anchor: [f64; 3],
    /// Q_m of the last engaged stylus sample
    engaged_q_m: Option<[f64; 3]>,
    engaged: bool,
    /// times the arm mapping was re-anchored
    pub reanchors: u64,
    /// since when the robot's feedback has been stale, and the arm reference and Q_m then
    stale_since: Option<(u64, [f64; 3], Option<[f64; 3]>)>,
    /// a lost link: everything held until the feedback is back and the stylus at neutral
    await_neutral: bool,
    /// lost links
    pub lost_links: u64,
}

/// A linear 0 → 1 ramp that starts at the first live tick after a hold, so that tick sends
/// exactly what the hold sent and the next ones move away from it at a bounded rate.
#[derive(Debug, Clone, Copy, Default)]
struct Ramp {
    since: Option<u64>,
}

impl Ramp {
    fn reset(&mut self) {
        self.since = None;
    }

    fn value(&mut self, now_ns: u64, over_ns: f64) -> f64 {
        let since = *self.since.get_or_insert(now_ns);
        if over_ns <= 0.0 {
            1.0
        } else {
            (now_ns.saturating_sub(since) as f64 / over_ns).min(1.0)
        }
    }
}

impl Mapper {
    /// `cfg` must be validated ([`TeleopdConfig::load`] does).
    pub fn new(cfg: &TeleopdConfig) -> Self {
        let mapping = cfg.case_mapping().expect("validated at load");
        let sup = cfg.mapping.supervision;
        let carry = mapping.carrying_pose();
        Self {
            cfg: cfg.mapping.clone(),
            case: cfg.mapping.case,
            mapping,
            gripper_max: cfg.devices.gripper_max,
            stylus_stale_ns: (sup.stylus_stale_ms * 1e6) as u64,
            robot_stale_ns: (sup.robot_stale_ms * 1e6) as u64,
            resume_ns: sup.resume_ms * 1e6,
            lost_link_ns: (sup.lost_link_ms * 1e6) as u64,
            neutral_radius_m: cfg.devices.neutral_radius_m,
            stylus: None,
            feedback: None,
            status: MapperStatus::Starting,
            navigation: true,
            gripper_open: true,
            buttons: 0,
            stylus_ramp: Ramp::default(),
            robot_ramp: Ramp::default(),
            held_q_s: carry,
            last_q_s: carry,
            seq_force: 0,
            seq_cmd: 0,
            mode_switches: 0,
            faults: 0,
            force_rejected: 0,
            field_bounded: 0,
            field: feedback::FieldBound::default(),
            anchor: [0.0; 3],
            engaged_q_m: None,
            engaged: false,
            reanchors: 0,
            stale_since: None,
            await_neutral: false,
            lost_links: 0,
        }
    }

    pub fn status(&self) -> MapperStatus {
        self.status
    }

    pub fn case(&self) -> CaseConfig {
        self.case
    }

    /// A stylus sample that passed the sample gate. Button edges act here, once per press.
    /// A sample whose device status is not `Ok` (the driver stopping, or the device failed)
    /// carries no live reading: from it on the loop holds as for a silent stylus (status
    /// `StylusStale`, or `Fault` for a device fault), and its buttons are ignored.
    ///
    /// A stylus not engaged holds the robot too, and its button presses are ignored (a
    /// dropped stylus must not toggle the gripper). On re-engagement the arm mapping is
    /// re-anchored by how far the stylus moved while disengaged.
    pub fn on_stylus(&mut self, s: &StylusState, now_ns: u64) {
        if s.status != DeviceStatus::Ok as u32 {
            self.stylus = Some((*s, s.age_origin(now_ns)));
            return;
        }
        // after a lost link the stylus's moves meanwhile are not the operator's intent: nothing
        // is anchored or pressed until it has been back at neutral (`step`)
        if self.await_neutral {
            self.buttons = s.buttons;
            self.stylus = Some((*s, s.age_origin(now_ns)));
            return;
        }
        let engaged = s.engagement == Engagement::Engaged as u32;
        // a refuted suspicion (a few tens of ms) is not an indexing: no re-anchor after it
        let checking = s.engagement == Engagement::Checking as u32;
        if engaged || checking {
            if let (false, Some(q_a), false) = (self.engaged, self.engaged_q_m, checking) {
                self.anchor = std::array::from_fn(|i| self.anchor[i] + s.q_m[i] - q_a[i]);
                self.reanchors += 1;
            }
            if engaged {
                self.engaged_q_m = Some(s.q_m);
            }
        }
        self.engaged = engaged || (checking && self.engaged);
        let pressed = if engaged { s.buttons & !self.buttons } else { 0 };
        self.buttons = s.buttons;
        if pressed & buttons::FIRST != 0 && self.case.switching == Switching::Manual {
            self.navigation = !self.navigation;
            self.mode_switches += 1;
        }
        if pressed & buttons::SECOND != 0 {
            self.gripper_open = !self.gripper_open;
        }
        self.stylus = Some((*s, s.age_origin(now_ns)));
    }

    pub fn on_feedback(&mut self, f: &RobotFeedback, now_ns: u64) {
        self.feedback = Some((*f, f.age_origin(now_ns)));
    }

    /// A live stylus: its newest sample is recent (by [`Sample::age_origin`]) and the device
    /// reported it `Ok`.
    pub fn stylus_fresh(&self, now_ns: u64) -> bool {
        matches!(self.stylus, Some((s, t)) if s.status == DeviceStatus::Ok as u32 && now_ns.saturating_sub(t) <= self.stylus_stale_ns)
    }

    pub fn robot_fresh(&self, now_ns: u64) -> bool {
        matches!(self.feedback, Some((_, t)) if now_ns.saturating_sub(t) <= self.robot_stale_ns)
    }

    /// True in manual cases while the stylus drives the base.
    pub fn navigation(&self) -> bool {
        self.navigation
    }

    /// One tick at `now_ns`. What each input state produces:
    ///
    /// * a live stylus that is not engaged (`StylusState::engagement`) → `Disengaged`: held as
    ///   for a silent stylus;
    /// * no stylus sample yet → `Starting`; stylus silent beyond `stylus_stale_ms`, or its
    ///   driver said it stops → `StylusStale` (`Fault` if the device reported a fault): η = 0,
    ///   Q_s held at its last value, F_e = 0, mode `Hold`;
    /// * robot feedback silent beyond `robot_stale_ms` (or none yet) → `RobotStale`: η = 0 and
    ///   F_e = 0 (no driving blind, nothing robot-derived to feel), while the arm keeps following
    ///   the stylus;
    /// * robot feedback silent beyond `lost_link_ms` → a lost link: `RobotStale` with the arm
    ///   held too, then, once the feedback is back, `AwaitNeutral` (held) until the stylus is at
    ///   neutral (|P_m,xy| ≤ `haptic.engage.neutral_radius_m`); the arm mapping re-anchors there;
    /// * an input back after a hold → `Resuming`: Q_s blends from the held value to the live one,
    ///   η and F_e from 0 to theirs, linearly over `resume_ms`, then `Running`;
    /// * outputs that fail the sample checks (a configuration that maps beyond what a sample may
    ///   carry) → `Fault`: a hold is sent instead, and the references blend back once the
    ///   outputs are valid again.
    pub fn step(&mut self, now_ns: u64) -> Outputs {
        let gripper = if self.gripper_open { self.gripper_max } else { 0.0 };
        let robot_fresh = self.robot_fresh(now_ns);
        if !robot_fresh {
            self.robot_ramp.reset();
        }
        if robot_fresh {
            self.stale_since = None;
        } else if self.feedback.is_some() {
            let (since, q_s, q_m) = *self.stale_since.get_or_insert((now_ns, self.last_q_s, self.engaged_q_m));
            if !self.await_neutral && now_ns.saturating_sub(since) >= self.lost_link_ns {
                // A lost link. Take it as lost from its first silent tick (what was sent since
                // may never have arrived; the robot's deadman holds the arm where it was): hold
                // the arm reference of then, and re-anchor when the operator is back at neutral,
                // so that the stylus's moves since do not count.
                self.await_neutral = true;
                self.engaged = false;
                self.last_q_s = q_s;
                self.engaged_q_m = q_m;
                self.lost_links += 1;
            }
        }

        let Some((s, _)) = self.stylus.filter(|_| self.stylus_fresh(now_ns)) else {
            // No live stylus: hold. η = 0, the arm keeps its last reference, no force.
            self.status = match self.stylus {
                None => MapperStatus::Starting,
                Some((s, _)) if s.status == DeviceStatus::Fault as u32 => MapperStatus::Fault,
                Some(_) => MapperStatus::StylusStale,
            };
            return self.hold(now_ns);
        };
        if self.await_neutral {
            if robot_fresh && s.p_m[0].hypot(s.p_m[1]) <= self.neutral_radius_m {
                // the next stylus sample re-anchors the arm mapping (it finds `engaged` false)
                self.await_neutral = false;
            }
            self.status = if robot_fresh { MapperStatus::AwaitNeutral } else { MapperStatus::RobotStale };
            return self.hold(now_ns);
        }
        if s.engagement != Engagement::Engaged as u32 {
            self.status = MapperStatus::Disengaged;
            return self.hold(now_ns);
        }
        // the arm maps from the anchored stylus (indexing); the base and ξ from where it is
        let q_m: [f64; 3] = std::array::from_fn(|i| s.q_m[i] - self.anchor[i]);
        let fb = self.feedback.map(|(f, _)| f);
        // Without any feedback yet, d is "far": nothing near, drive mode.
        let d = fb.map(|f| f.d).unwrap_or(RobotFeedback::MAX_DISTANCE);
        let (xn, yn) = xi::normalise(&self.cfg.switching, s.p_m[0], s.p_m[1]);
        // S3 needs the target's reach margin; without one (no target known) it is S2, and its
        // mode says so (Blended, not ReachAware).
        let margin = fb.filter(|f| f.has(driver_status::REACH_KNOWN)).map(|f| f.reach_margin);
        let sw = &self.cfg.switching;
        let (xi_now, mode, law) = match self.case.switching {
            Switching::Automatic => (xi::xi(sw, d, xn, yn), Mode::Blended, XiLaw::Distance(d)),
            Switching::ReachAware => {
                let ra = &self.cfg.reach_aware;
                let mode = if margin.is_some() { Mode::ReachAware } else { Mode::Blended };
                (xi::reach_aware_xi(sw, ra, d, xn, yn, margin), mode, XiLaw::Reach { d, margin, cfg: ra })
            }
            Switching::Manual => (xi::manual_xi(self.navigation), if self.navigation { Mode::Navigation } else { Mode::Manipulation }, XiLaw::Button),
        };
        let mut eta = self.mapping.eta(&xi_now, s.p_m);
        let target_q_s = self.mapping.q_s(&xi_now, q_m);
        // Blend back after a hold so neither the arm reference nor η nor the force steps.
        let b_s = self.stylus_ramp.value(now_ns, self.resume_ns);
        let b_r = if robot_fresh { self.robot_ramp.value(now_ns, self.resume_ns) } else { 0.0 };
        let q_s = std::array::from_fn(|i| self.held_q_s[i] + b_s * (target_q_s[i] - self.held_q_s[i]));
        let fc = &self.cfg.feedback;
        let mut terms = match (self.case.force_feedback, robot_fresh, fb) {
            (true, true, Some(f)) => {
                let j = guidance::jacobians(&self.mapping, sw, law, s.p_m, q_m, &xi_now);
                // model-mediated contact: the robot's surface against this tick's own reference
                let f_tou = match fc.contact {
                    feedback::ContactSource::Model if f.has(driver_status::CONTACT_MODEL) => feedback::model_contact(fc, f.contact_surface, q_s, f.f_tou),
                    _ => f.f_tou,
                };
                let mut t = feedback::feedback(fc, &xi_now, f.d_bo, f.d_st, f_tou, j.as_ref());
                self.force_rejected += t.rejected as u64;
                self.field_bounded += self.field.apply(fc, now_ns, s.p_m, &mut t) as u64;
                t
            }
            _ => {
                self.field.reset();
                ForceTerms::default()
            }
        };
        // b_r = 0 while the robot is stale: no driving blind, no robot-derived force. The smaller
        // of the two, not their product, so η stays linear (rate ≤ 1/resume_ms) when both restart.
        let b = b_s.min(b_r);
        eta = [eta[0] * b, eta[1] * b];
        terms.f_e = terms.f_e.map(|f| f * b);
        terms.f_contact = terms.f_contact.map(|f| f * b);

        self.status = if !robot_fresh {
            MapperStatus::RobotStale
        } else if b_s < 1.0 || b_r < 1.0 {
            MapperStatus::Resuming
        } else {
            MapperStatus::Running
        };
        let out = self.build(now_ns, s.seq, mode, xi_now, eta, q_s, gripper, terms, [xn, yn], d);
        if out.command.validate().is_ok() && out.force.validate().is_ok() {
            return self.commit(out);
        }
        // Never send what a receiver would reject: hold instead, and blend back afterwards.
        self.faults += 1;
        self.status = MapperStatus::Fault;
        self.hold(now_ns)
    }

    /// η = 0, Q_s held, no force, for the current status; restarts the stylus ramp.
    fn hold(&mut self, now_ns: u64) -> Outputs {
        let gripper = if self.gripper_open { self.gripper_max } else { 0.0 };
        self.stylus_ramp.reset();
        self.field.reset();
        self.held_q_s = self.last_q_s;
        let stylus_seq = self.stylus.map(|(s, _)| s.seq).unwrap_or(0);
        let out = self.build(now_ns, stylus_seq, Mode::Hold, Xi::default(), [0.0; 2], self.held_q_s, gripper, ForceTerms::default(), [0.0; 2], f64::NAN);
        self.commit(out)
    }

    /// The samples for these values, numbered with the next sequence numbers (not yet taken).
    #[allow(clippy::too_many_arguments)]
    fn build(
        &mut self,
        now_ns: u64,
        stylus_seq: u64,
        mode: Mode,
        xi: Xi,
        eta: [f64; 2],
        q_s: [f64; 3],
        gripper: f64,
        terms: ForceTerms,
        x_norm: [f64; 2],
        d: f64,
    ) -> Outputs {
        let status = self.status as u32;
        Outputs {
            force: ForceCommand { seq: self.seq_force + 1, stamp_ns: now_ns, status, _reserved: 0, stylus_seq, f_e: terms.f_e, xi, f_contact: terms.f_contact },
            command: RobotCommand { seq: self.seq_cmd + 1, stamp_ns: now_ns, status, mode: mode as u32, stylus_seq, eta, q_s, gripper, xi },
            terms,
            x_norm,
            d,
        }
    }

    /// Takes the sequence numbers and remembers Q_s as the last reference sent.
    fn commit(&mut self, out: Outputs) -> Outputs {
        self.last_q_s = out.command.q_s;
        self.seq_force = out.force.seq;
        self.seq_cmd = out.command.seq;
        out
    }

    /// The last samples before stopping: zero force, zero base velocity, the arm holds.
    pub fn safe_stop(&mut self, now_ns: u64) -> Outputs {
        self.status = MapperStatus::Stopping;
        self.hold(now_ns)
    }
}
