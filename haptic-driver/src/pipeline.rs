//! The pure part of one haptic tick: reading → debounced buttons → kinematics → stylus
//! sample, with the engagement; newest force command → bounded, rate-limited, stale-checked
//! device force, none while no hand holds the stylus. The process wraps it with the clock, the
//! device and the shared-memory ports. No allocation.

use crate::buttons::Debouncer;
use crate::config::HapticConfig;
use crate::device::Reading;
use crate::engage::{Engage, EngageInput};
use crate::feel::{FeelMeter, FeelReport};
use crate::kinematics::{self, OmniParams};
use crate::passivity::STALL_MS;
use crate::render::{ForceInput, ForceRenderer};
use shm_types::{DeviceStatus, Engagement, ForceCommand, StylusState};

/// Within this of a joint limit the tip counts as stopped by it, rad.
const LIMIT_MARGIN_RAD: f64 = 0.01;

pub struct Pipeline {
    omni: OmniParams,
    debouncer: Debouncer,
    pub renderer: ForceRenderer,
    /// the feel of contact, on the force rendered
    pub feel: FeelMeter,
    /// presence and engagement ([`crate::engage`])
    pub engage: Engage,
    /// the engagement shown to whoever holds the stylus
    pub indicator: crate::engage::Indicator,
    /// the foot pedal's reader, when a role takes it
    pub pedal: Option<crate::engage::PedalLink>,
    last_sample_ns: Option<u64>,
    seq: u64,
    /// ξ_h of the newest force command, and when the force was last rendered
    xi_h: f64,
    last_force_ns: Option<u64>,
    period_s: f64,
}

impl Pipeline {
    /// `device_max_n`: the nominal maximum force the device reports (the renderer clamps to the
    /// smaller of it and the configured bound).
    pub fn new(cfg: &HapticConfig, device_max_n: f64) -> Self {
        Self {
            omni: cfg.omni.clone(),
            debouncer: Debouncer::from_params(&cfg.buttons),
            renderer: ForceRenderer::new(cfg.render.clone(), cfg.passivity.clone(), device_max_n),
            feel: FeelMeter::new(cfg.rate_hz),
            engage: Engage::new(&cfg.engage, 1e3 / cfg.rate_hz, &cfg.omni),
            indicator: Default::default(),
            pedal: None,
            last_sample_ns: None,
            seq: 0,
            xi_h: 0.0,
            last_force_ns: None,
            period_s: 1.0 / cfg.rate_hz,
        }
    }

    pub fn stylus_sample(&mut self, now_ns: u64, r: &Reading, status: DeviceStatus) -> StylusState {
        self.seq += 1;
        let p_m = kinematics::p_m(&self.omni, &r.joints);
        self.renderer.observe(now_ns, p_m);
        let buttons = self.debouncer.update(r.buttons);
        let dt_s = self.last_sample_ns.map_or(self.period_s, |t| now_ns.saturating_sub(t) as f64 * 1e-9);
        if dt_s * 1e3 > STALL_MS {
            // a stall: the positions before it say nothing of the motion now
            self.engage.forget();
        }
        self.last_sample_ns = Some(now_ns);
        let o = &self.omni;
        let near = |v: f64, [lo, hi]: [f64; 2]| v <= lo + LIMIT_MARGIN_RAD || v >= hi - LIMIT_MARGIN_RAD;
        let at_limit = near(r.joints[0], o.waist_limits) || near(r.joints[1], o.shoulder_limits) || near(r.joints[2], o.elbow_limits);
        let input = EngageInput {
            docked: r.docked,
            buttons,
            p_m,
            joints: [r.joints[0], r.joints[1], r.joints[2]],
            last_force: self.renderer.output(),
            at_limit,
            pedal: self.pedal.as_ref().map_or(crate::engage::Pedal::None, |l| l.get()),
            dt_s,
        };
        let engagement = if status == DeviceStatus::Ok { self.engage.tick(&input) } else { self.engage.state() };
        self.indicator.set(engagement);
        StylusState {
            seq: self.seq,
            stamp_ns: now_ns,
            status: status as u32,
            buttons: self.engage.mapping_buttons(buttons),
            engagement: engagement as u32,
            _reserved: 0,
            joints: r.joints,
            p_m,
            q_m: kinematics::q_m(&self.omni, &r.joints),
        }
    }

    /// The force to render this tick, from the newest valid force command if one arrived.
    pub fn force(&mut self, now_ns: u64, cmd: Option<&ForceCommand>) -> [f64; 3] {
        if let Some(c) = cmd {
            self.xi_h = c.xi.xi_h;
        }
        // no hand, no force: a stylus nobody holds would fly off under it (the renderer's slew
        // fades what was rendered); and while a release is checked, a held stylus shows itself
        // by not falling once the force is gone
        let hand = !matches!(self.engage.state(), Engagement::Released | Engagement::Docked | Engagement::Checking);
        let input = cmd.map(|c| {
            if hand {
                ForceInput { stamp_ns: c.stamp_ns, f: c.f_e, f_contact: c.f_contact }
            } else {
                ForceInput { stamp_ns: c.stamp_ns, f: [0.0; 3], f_contact: [0.0; 3] }
            }
        });
        if !hand {
            self.renderer.mute();
        }
        let f = self.renderer.update(now_ns, input);
        let dt = self.last_force_ns.map(|t| now_ns.saturating_sub(t) as f64 * 1e-9).unwrap_or(self.period_s);
        self.last_force_ns = Some(now_ns);
        let xi_h = if self.renderer.is_stale(now_ns) { 0.0 } else { self.xi_h };
        self.feel.tick(dt, f, xi_h);
        f
    }

    /// Button changes that bounced back before the debounce took them.
    pub fn button_flaps(&self) -> u64 {
        self.debouncer.flaps
    }

    /// The feel of the run so far: the contact meter and the passivity observer.
    pub fn feel_report(&self) -> FeelReport {
        FeelReport::of(&self.feel.figures(), &self.renderer.passivity())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engage::ButtonRole;
    use crate::kinematics::inverse_position;
    use nalgebra::Vector3;
    use shm_types::buttons;

    #[test]
    fn a_bouncing_deadman_never_engages_and_its_flaps_are_counted() {
        let mut cfg = HapticConfig::default();
        cfg.engage.deadman = ButtonRole::First;
        let mut pipe = Pipeline::new(&cfg, 3.3);
        let q = inverse_position(&cfg.omni, &Vector3::from(cfg.omni.neutral)).unwrap();
        let at = |b: u32| Reading { joints: [q[0], q[1], q[2], 0.0, 0.0, 0.0], buttons: b, docked: Some(false) };
        // at neutral, the deadman bouncing: 2 ticks down, 2 up, for a second
        for k in 0..1000u64 {
            let s = pipe.stylus_sample(k * 1_000_000, &at(if (k / 2) % 2 == 0 { buttons::FIRST } else { 0 }), DeviceStatus::Ok);
            assert_eq!(s.engagement, Engagement::Released as u32, "tick {k}");
            assert_eq!(s.buttons & buttons::FIRST, 0, "the deadman's button is not the mapping's");
        }
        assert!(pipe.button_flaps() >= 200, "{}", pipe.button_flaps());
        // held for real: engaged (at neutral)
        let mut last = 0;
        for k in 1000..1010u64 {
            last = pipe.stylus_sample(k * 1_000_000, &at(buttons::FIRST), DeviceStatus::Ok).engagement;
        }
        assert_eq!(last, Engagement::Engaged as u32);
    }
}
