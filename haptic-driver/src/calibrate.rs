//! Calibrating the stylus range to the mapping: the person rests the stylus (that sets the
//! neutral point, where P_m = 0), then sweeps it along x and y; the reach along each axis from
//! the neutral point sets Eq. (7)'s normalisation half-ranges, `mapping.switching.x_max` and
//! `y_max`, each [`RANGE_FRACTION`] of the smaller reach of its two sides (so x̃, ỹ reach ±1
//! a little before the stylus meets its mechanical limit, on both sides). Pure: the caller
//! owns the device loop and the files.

use crate::kinematics::{inverse_position, OmniParams};
use crate::script::StylusSource;
use nalgebra::Vector3;

/// x_max (y_max) = this fraction of the reach along x (y) from the neutral point.
pub const RANGE_FRACTION: f64 = 0.9;
/// A sweep sample counts as on the x (y) axis through the neutral point when it is within this
/// distance of it, m.
pub const AXIS_BAND_M: f64 = 0.015;
/// The rest must stay within this distance of its mean, m.
pub const REST_STILL_M: f64 = 0.003;
/// A sweep must reach at least this far each way along each axis, m.
pub const MIN_REACH_M: f64 = 0.01;

/// Reach from the neutral point, m: [−x, +x, −y, +y] as distances (all ≥ 0).
pub type Reach = [f64; 4];

/// Why a calibration was refused (nothing is written).
#[derive(Debug, Clone, PartialEq)]
pub enum CalibrationError {
    /// no samples in a phase
    NoSamples(&'static str),
    /// the stylus moved this far (m) while it should rest
    NotStill(f64),
    /// the sweep along `axis` reached only `reach` m on its `side` (needs [`MIN_REACH_M`])
    SweepTooSmall { axis: char, side: char, reach: f64 },
}

impl std::fmt::Display for CalibrationError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NoSamples(phase) => write!(f, "no stylus samples during the {phase}"),
            Self::NotStill(m) => write!(
                f,
                "the stylus moved {:.1} mm while it should rest (at most {:.1} mm): rest it in its neutral position and run again",
                m * 1e3,
                REST_STILL_M * 1e3
            ),
            Self::SweepTooSmall { axis, side, reach } => write!(
                f,
                "the sweep reached only {:.1} mm along {side}{axis} from the neutral point (at least {:.0} mm, within {:.0} mm of the {axis} axis): \
                 sweep the stylus fully {} and run again",
                reach * 1e3,
                MIN_REACH_M * 1e3,
                AXIS_BAND_M * 1e3,
                if *axis == 'x' { "forward and back" } else { "left and right" }
            ),
        }
    }
}

impl std::error::Error for CalibrationError {}

/// What a calibration found.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// the neutral point, device frame (x away from the operator, y left, z up), m
    pub neutral: [f64; 3],
    pub reach: Reach,
    pub x_max: f64,
    pub y_max: f64,
}

/// The neutral point: the mean of the rest samples (device frame, m), which must be still.
pub fn neutral_of(rest: &[[f64; 3]]) -> Result<[f64; 3], CalibrationError> {
    if rest.is_empty() {
        return Err(CalibrationError::NoSamples("rest"));
    }
    let n = rest.len() as f64;
    let mean: [f64; 3] = std::array::from_fn(|i| rest.iter().map(|p| p[i]).sum::<f64>() / n);
    let worst = rest.iter().map(|p| (Vector3::from(*p) - Vector3::from(mean)).norm()).fold(0.0, f64::max);
    if worst > REST_STILL_M {
        return Err(CalibrationError::NotStill(worst));
    }
    Ok(mean)
}

/// The reach along each axis among the sweep samples (device frame, m) near that axis through
/// `neutral`.
pub fn reach_of(neutral: [f64; 3], sweep: &[[f64; 3]]) -> Reach {
    let mut r = [0.0f64; 4];
    for p in sweep {
        let d = [p[0] - neutral[0], p[1] - neutral[1], p[2] - neutral[2]];
        if d[1].abs() <= AXIS_BAND_M && d[2].abs() <= AXIS_BAND_M {
            r[0] = r[0].max(-d[0]);
            r[1] = r[1].max(d[0]);
        }
        if d[0].abs() <= AXIS_BAND_M && d[2].abs() <= AXIS_BAND_M {
            r[2] = r[2].max(-d[1]);
            r[3] = r[3].max(d[1]);
        }
    }
    r
}

/// The half-ranges for a reach: x_max, y_max.
pub fn half_ranges(reach: &Reach) -> (f64, f64) {
    (RANGE_FRACTION * reach[0].min(reach[1]), RANGE_FRACTION * reach[2].min(reach[3]))
}

/// The calibration from the rest and sweep samples, or why not.
pub fn calibrate(rest: &[[f64; 3]], sweep: &[[f64; 3]]) -> Result<Calibration, CalibrationError> {
    let neutral = neutral_of(rest)?;
    if sweep.is_empty() {
        return Err(CalibrationError::NoSamples("sweep"));
    }
    let reach = reach_of(neutral, sweep);
    for (k, (axis, side)) in [('x', '−'), ('x', '+'), ('y', '−'), ('y', '+')].into_iter().enumerate() {
        if reach[k] < MIN_REACH_M {
            return Err(CalibrationError::SweepTooSmall { axis, side, reach: reach[k] });
        }
    }
    let (x_max, y_max) = half_ranges(&reach);
    Ok(Calibration { neutral, reach, x_max, y_max })
}

/// The TOML fragment to merge into the stack's file. `source` says where it came from.
pub fn fragment(c: &Calibration, source: &str) -> String {
    let mm = |v: f64| v * 1e3;
    format!(
        "# haptic-driver calibrate: {source}\n\
         # reach from the neutral point: x −{:.1} / +{:.1} mm, y −{:.1} / +{:.1} mm;\n\
         # x_max, y_max = {RANGE_FRACTION} of the smaller side (Eq. 7's normalisation)\n\
         [haptic.omni]\nneutral = [{:.6}, {:.6}, {:.6}]\n\n\
         [mapping.switching]\nx_max = {:.4}\ny_max = {:.4}\n",
        mm(c.reach[0]),
        mm(c.reach[1]),
        mm(c.reach[2]),
        mm(c.reach[3]),
        c.neutral[0],
        c.neutral[1],
        c.neutral[2],
        c.x_max,
        c.y_max
    )
}

/// Whether the stylus can be at `off` from `omni`'s neutral point, inside its joint limits.
fn feasible(omni: &OmniParams, off: Vector3<f64>) -> bool {
    inverse_position(omni, &(Vector3::from(omni.neutral) + off)).is_some_and(|q| omni.within_limits(&[q[0], q[1], q[2], 0.0, 0.0, 0.0]))
}

/// The farthest the stylus gets from the neutral point along `dir` (a unit vector), m, by the
/// device's kinematic model (bisection to 0.1 µm).
pub fn model_reach_along(omni: &OmniParams, dir: Vector3<f64>) -> f64 {
    if !feasible(omni, Vector3::zeros()) {
        return 0.0;
    }
    let (mut lo, mut hi) = (0.0, 1.0);
    while feasible(omni, dir * hi) && hi < 10.0 {
        hi *= 2.0;
    }
    while hi - lo > 1e-7 {
        let mid = 0.5 * (lo + hi);
        if feasible(omni, dir * mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// The device model's reach from its neutral point along ±x and ±y.
pub fn model_reach(omni: &OmniParams) -> Reach {
    [-Vector3::x(), Vector3::x(), -Vector3::y(), Vector3::y()].map(|d| model_reach_along(omni, d))
}

/// The mock's part in a calibration: the stylus rests at the neutral point for `rest_s`, then
/// goes out along +x, −x, +y, −y to `extent` of the model's reach and back, at `speed` m/s,
/// resting [`SWEEP_DWELL_S`] at each end as a hand does against the stop.
pub struct Sweep {
    omni: OmniParams,
    rest_s: f64,
    /// (direction, length) of each out-and-back leg
    legs: [(Vector3<f64>, f64); 4],
    speed: f64,
}

/// How long the mock's stylus stays at each end of its sweep, s: without it the reach is one
/// instant, and a servo loop that skips a few periods there (a loaded machine) reads it short.
pub const SWEEP_DWELL_S: f64 = 0.15;

impl Sweep {
    pub fn new(omni: &OmniParams, rest_s: f64, extent: f64, speed: f64) -> Sweep {
        let r = model_reach(omni);
        let legs = [(Vector3::x(), r[1]), (-Vector3::x(), r[0]), (Vector3::y(), r[3]), (-Vector3::y(), r[2])].map(|(d, n)| (d, n * extent));
        Sweep { omni: omni.clone(), rest_s, legs, speed }
    }

    /// How long the whole motion takes, s.
    pub fn duration_s(&self) -> f64 {
        self.rest_s + self.legs.iter().map(|(_, n)| 2.0 * n / self.speed + SWEEP_DWELL_S).sum::<f64>()
    }

    /// The offset from the neutral point at `t_s`.
    pub fn offset(&self, t_s: f64) -> Vector3<f64> {
        let mut t = t_s - self.rest_s;
        if t <= 0.0 {
            return Vector3::zeros();
        }
        for (d, n) in &self.legs {
            let out = n / self.speed;
            if t < 2.0 * out + SWEEP_DWELL_S {
                let s = if t < out {
                    t * self.speed
                } else if t < out + SWEEP_DWELL_S {
                    *n
                } else {
                    2.0 * n - (t - SWEEP_DWELL_S) * self.speed
                };
                return d * s;
            }
            let leg = 2.0 * out + SWEEP_DWELL_S;
            t -= leg;
        }
        Vector3::zeros()
    }
}

impl StylusSource for Sweep {
    fn sample(&mut self, t_s: f64) -> ([f64; 6], u32) {
        let q = inverse_position(&self.omni, &(Vector3::from(self.omni.neutral) + self.offset(t_s))).unwrap_or([0.0; 3]);
        ([q[0], q[1], q[2], 0.0, 0.0, 0.0], 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::position;

    #[test]
    fn the_default_omni_reaches_49_mm_along_x_and_more_sideways() {
        let r = model_reach(&OmniParams::default());
        // the neutral point is the middle of the wrist's reachable distance: ±49 mm along x
        assert!((r[0] - 0.0489).abs() < 5e-4 && (r[1] - 0.0489).abs() < 5e-4, "{r:?}");
        assert!(r[2] > 0.1 && (r[2] - r[3]).abs() < 1e-6, "{r:?}");
    }

    #[test]
    fn the_scripted_sweep_calibrates_to_the_model() {
        let omni = OmniParams::default();
        // every tick, and a loop that reads one tick in 23 (its ends still land on the dwell)
        for step in [1e-3, 23e-3] {
            let mut s = Sweep::new(&omni, 1.0, 1.0 - 1e-6, 0.1);
            let (mut rest, mut sweep) = (Vec::new(), Vec::new());
            let mut t = 0.0;
            while t < s.duration_s() {
                let (j, _) = s.sample(t);
                let p = position(&omni, &j);
                if t < 1.0 {
                    rest.push([p.x, p.y, p.z])
                } else {
                    sweep.push([p.x, p.y, p.z])
                }
                t += step;
            }
            let c = calibrate(&rest, &sweep).unwrap();
            for i in 0..3 {
                assert!((c.neutral[i] - omni.neutral[i]).abs() < 1e-9);
            }
            let m = model_reach(&omni);
            for i in 0..4 {
                assert!((c.reach[i] - m[i]).abs() < 1e-4, "step {step}: {:?} vs {m:?}", c.reach);
            }
            assert!((c.x_max - RANGE_FRACTION * m[0].min(m[1])).abs() < 1e-4);
            let text = fragment(&c, "test");
            let v: toml::Table = toml::from_str(&text).unwrap();
            assert!((v["mapping"]["switching"]["x_max"].as_float().unwrap() - c.x_max).abs() < 1e-4);
            assert_eq!(v["haptic"]["omni"]["neutral"].as_array().unwrap().len(), 3);
        }
    }

    #[test]
    fn a_restless_rest_or_a_small_sweep_is_refused_with_a_reason() {
        let n = [-0.2, 0.0, 0.01];
        let rest: Vec<_> = (0..100).map(|k| [n[0] + 0.01 * (k % 2) as f64, n[1], n[2]]).collect();
        let e = calibrate(&rest, &[n]).unwrap_err();
        assert!(matches!(e, CalibrationError::NotStill(_)) && e.to_string().contains("rest it"), "{e}");
        let still = vec![n; 100];
        // the stylus never moved
        let e = calibrate(&still, &still).unwrap_err();
        assert!(e.to_string().contains("sweep the stylus fully forward and back"), "{e}");
        // forward and back only
        let fwd: Vec<_> = (-40..=40).map(|k| [n[0] + k as f64 * 1e-3, n[1], n[2]]).collect();
        let e = calibrate(&still, &fwd).unwrap_err();
        assert!(matches!(e, CalibrationError::SweepTooSmall { axis: 'y', .. }), "{e}");
        assert!(matches!(calibrate(&[], &fwd).unwrap_err(), CalibrationError::NoSamples("rest")));
    }
}
