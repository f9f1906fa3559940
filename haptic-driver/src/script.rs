//! Scripted stylus motion for the mock device: a CSV of joint keyframes, sampled by linear
//! interpolation, plus a built-in motion that exercises driving, turning and the arm.
//!
//! ```text
//! t,j1,j2,j3,j4,j5,j6,buttons
//! 0.0,0.0,0.665,0.34,0,0,0,0
//! 1.0,0.2,0.665,0.34,0,0,0,1
//! ```
//!
//! `t` in s, strictly increasing; `j1..j6` the paper-convention joints θ1..θ6 in rad (θ3
//! relative to link 2, see [`crate::kinematics`]); `buttons` the raw button word (0..3). An
//! optional last column `hand` says what the hand does from that row on: `1` holds the stylus,
//! `0` lets go of it (it falls, [`Hand::Released`]; its joints are not used then), `dock` puts
//! it in the inkwell. Without the column the hand always holds it. Blank lines and lines
//! starting with `#` are skipped.

use crate::kinematics::{inverse_position, OmniParams};
use nalgebra::Vector3;
use shm_types::buttons;
use std::f64::consts::PI;

/// The column names the header line must hold, in order.
pub const HEADER: [&str; 8] = ["t", "j1", "j2", "j3", "j4", "j5", "j6", "buttons"];
/// The optional ninth column.
pub const HAND_COLUMN: &str = "hand";

/// One keyframe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScriptRow {
    /// s
    pub t: f64,
    /// θ1..θ6, rad, paper convention
    pub joints: [f64; 6],
    /// raw button word, bits 0 and 1
    pub buttons: u32,
}

/// Something that says where the stylus is at time `t_s` (s since the source started): a
/// script, or later an operator model. Implementations used in the 1 kHz loop must not allocate.
pub trait StylusSource {
    /// (joints θ1..θ6 in the paper's convention, rad; raw button word)
    fn sample(&mut self, t_s: f64) -> ([f64; 6], u32);
    /// Whether the hand holds the stylus as of the last sample. While it does not, the mock
    /// device moves the stylus by its own dynamics and ignores the joints sampled.
    fn hand(&self) -> Hand {
        Hand::Held
    }
    /// The force the device renders (stylus frame, N): a hand holding the stylus feels it.
    fn feel(&mut self, _f: [f64; 3]) {}
    /// What the source has to say after a run (for the stats), if anything.
    fn report(&self) -> Option<serde_json::Value> {
        None
    }
    /// The hand has put the stylus down (the simulated operator gave up): the device's loop
    /// ends, its last sample says `Stopping`, and teleopd halts the robot.
    fn finished(&self) -> bool {
        false
    }
}

/// What the hand does with the stylus.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Hand {
    #[default]
    Held,
    /// let go: the stylus falls under its own weight
    Released,
    /// put in the inkwell
    Docked,
}

/// Keyframes sampled by linear interpolation of the joints; buttons of the last row at or
/// before t; the first row before the start, the last row after the end unless `looped`.
#[derive(Debug, Clone, PartialEq)]
pub struct Script {
    rows: Vec<ScriptRow>,
    /// the hand from each row on (parallel to `rows`)
    hands: Vec<Hand>,
    /// the hand at the last sample
    hand_now: Hand,
    /// Repeat with period `last.t − first.t`. A looped script should end where it starts, or
    /// the stylus jumps at the seam.
    pub looped: bool,
}

fn row_error(line: usize, col: usize, what: &str) -> String {
    format!("line {line}, column {col} (`{}`): {what}", HEADER.get(col - 1).copied().unwrap_or(HAND_COLUMN))
}

impl Script {
    /// Parse the CSV text (not looped; set `looped` afterwards). Errors name the line and column.
    pub fn parse(text: &str) -> Result<Script, String> {
        let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim())).filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let want = HEADER.join(",");
        let Some((hline, header)) = lines.next() else {
            return Err(format!("line 1: missing header `{want}`"));
        };
        let with_hand = header.split(',').map(str::trim).eq(HEADER.iter().copied().chain([HAND_COLUMN]));
        if !with_hand && !header.split(',').map(str::trim).eq(HEADER.iter().copied()) {
            return Err(format!("line {hline}: header must be `{want}` or `{want},{HAND_COLUMN}` (got `{header}`)"));
        }
        let columns = HEADER.len() + with_hand as usize;
        let mut rows: Vec<ScriptRow> = Vec::new();
        let mut hands = Vec::new();
        for (line, text) in lines {
            let fields: Vec<&str> = text.split(',').map(str::trim).collect();
            if fields.len() != columns {
                return Err(format!("line {line}: expected {columns} columns, found {}", fields.len()));
            }
            hands.push(match fields.get(8).copied() {
                None | Some("1") => Hand::Held,
                Some("0") => Hand::Released,
                Some("dock") => Hand::Docked,
                Some(h) => return Err(row_error(line, 9, &format!("`{h}` is not a hand (1 held, 0 let go, dock)"))),
            });
            let mut nums = [0.0; 7];
            for (k, f) in fields[..7].iter().enumerate() {
                let v: f64 = f.parse().map_err(|_| row_error(line, k + 1, &format!("`{f}` is not a number")))?;
                if !v.is_finite() {
                    return Err(row_error(line, k + 1, &format!("`{f}` is not finite")));
                }
                nums[k] = v;
            }
            let b = fields[7];
            let buttons = b
                .parse::<u32>()
                .ok()
                .filter(|v| v & !buttons::ALL == 0)
                .ok_or_else(|| row_error(line, 8, &format!("`{b}` is not a button word (0, 1, 2 or 3)")))?;
            if let Some(prev) = rows.last() {
                if nums[0] <= prev.t {
                    return Err(row_error(line, 1, &format!("t = {} s does not increase (previous row: {} s)", nums[0], prev.t)));
                }
            }
            let mut joints = [0.0; 6];
            joints.copy_from_slice(&nums[1..]);
            rows.push(ScriptRow { t: nums[0], joints, buttons });
        }
        if rows.is_empty() {
            return Err(format!("line {hline}: no data rows after the header"));
        }
        Ok(Script { rows, hands, hand_now: Hand::Held, looped: false })
    }

    /// Build from rows in memory: at least one, all finite, t strictly increasing.
    pub fn from_rows(rows: Vec<ScriptRow>, looped: bool) -> Result<Script, String> {
        if rows.is_empty() {
            return Err("a script needs at least one row".into());
        }
        for (i, r) in rows.iter().enumerate() {
            if !(r.t.is_finite() && r.joints.iter().all(|v| v.is_finite())) {
                return Err(format!("row {i}: t and joints must be finite"));
            }
            if r.buttons & !buttons::ALL != 0 {
                return Err(format!("row {i}: buttons {} has bits other than 0 and 1", r.buttons));
            }
            if i > 0 && r.t <= rows[i - 1].t {
                return Err(format!("row {i}: t = {} s does not increase", r.t));
            }
        }
        let hands = vec![Hand::Held; rows.len()];
        Ok(Script { rows, hands, hand_now: Hand::Held, looped })
    }

    /// What the hand does at `t_s` (as [`Script::sample`] finds the row).
    pub fn hand_at(&self, t_s: f64) -> Hand {
        let t = self.local_t(t_s);
        let i = self.rows.partition_point(|r| r.t <= t);
        self.hands[i.saturating_sub(1)]
    }

    /// `t_s` folded into the script's period when looped.
    fn local_t(&self, t_s: f64) -> f64 {
        let (first, last) = (self.rows[0], self.rows[self.rows.len() - 1]);
        let period = last.t - first.t;
        if self.looped && period > 0.0 && t_s > last.t {
            first.t + (t_s - first.t).rem_euclid(period)
        } else {
            t_s
        }
    }

    pub fn rows(&self) -> &[ScriptRow] {
        &self.rows
    }

    /// last.t − first.t, s (the loop period when looped).
    pub fn duration_s(&self) -> f64 {
        self.rows[self.rows.len() - 1].t - self.rows[0].t
    }

    /// The first row whose θ1..θ3 leave `p`'s limits, as an error naming it.
    pub fn check_limits(&self, p: &OmniParams) -> Result<(), String> {
        match self.rows.iter().position(|r| !p.within_limits(&r.joints)) {
            None => Ok(()),
            Some(i) => {
                let r = &self.rows[i];
                Err(format!(
                    "row {} (t = {} s): θ1..θ3 = {:?} outside the limits waist {:?}, shoulder {:?}, elbow {:?}",
                    i + 1,
                    r.t,
                    &r.joints[..3],
                    p.waist_limits,
                    p.shoulder_limits,
                    p.elbow_limits
                ))
            }
        }
    }

    /// Joints and buttons at `t_s`. No allocation. A non-finite `t_s` gives the first row.
    pub fn sample(&self, t_s: f64) -> ([f64; 6], u32) {
        let rows = &self.rows[..];
        let (first, last) = (rows[0], rows[rows.len() - 1]);
        if !t_s.is_finite() {
            return (first.joints, first.buttons);
        }
        let t = self.local_t(t_s);
        let i = rows.partition_point(|r| r.t <= t);
        if i == 0 {
            return (first.joints, first.buttons);
        }
        if i == rows.len() {
            return (last.joints, last.buttons);
        }
        let (a, b) = (rows[i - 1], rows[i]);
        let s = (t - a.t) / (b.t - a.t);
        let mut j = a.joints;
        for (v, (ja, jb)) in j.iter_mut().zip(a.joints.iter().zip(&b.joints)) {
            *v = ja + s * (jb - ja);
        }
        (j, a.buttons)
    }

    /// The built-in motion for the default Omni (see [`Script::default_motion_for`]).
    pub fn default_motion() -> Script {
        Self::default_motion_for(&OmniParams::default()).expect("the built-in motion fits the default Omni")
    }

    /// A looped ~10 s motion around `p.neutral`, smooth (cosine-eased moves, keyframes every
    /// 20 ms): push forward 40 mm (drive), back; left and right 40 mm (turn); back; up and down
    /// 30 mm (arm height), out 35 mm toward the operator (arm reach, r_m grows); back to the
    /// neutral, where it started. Gimbal joints 0, no buttons. Errors if a point is out of
    /// reach or outside the joint limits of `p`.
    pub fn default_motion_for(p: &OmniParams) -> Result<Script, String> {
        // (target offset from neutral in the device frame m, move s, hold s)
        const MOVES: [([f64; 3], f64, f64); 9] = [
            ([0.04, 0.0, 0.0], 1.0, 0.5),
            ([0.0, 0.0, 0.0], 1.0, 0.3),
            ([0.0, 0.04, 0.0], 0.8, 0.4),
            ([0.0, -0.04, 0.0], 1.2, 0.4),
            ([0.0, 0.0, 0.0], 0.8, 0.3),
            ([0.0, 0.0, 0.03], 0.8, 0.3),
            ([0.0, 0.0, -0.03], 1.2, 0.3),
            ([-0.035, 0.0, 0.0], 0.8, 0.3),
            ([0.0, 0.0, 0.0], 0.8, 0.5),
        ];
        const STEP_S: f64 = 0.02;
        let neutral = Vector3::from(p.neutral);
        let joints_at = |off: Vector3<f64>, t: f64| -> Result<ScriptRow, String> {
            let q = inverse_position(p, &(neutral + off)).ok_or_else(|| format!("offset {off:?} m is out of reach"))?;
            let joints = [q[0], q[1], q[2], 0.0, 0.0, 0.0];
            if !p.within_limits(&joints) {
                return Err(format!("offset {off:?} m needs joints {q:?} outside the limits"));
            }
            Ok(ScriptRow { t, joints, buttons: 0 })
        };
        let mut rows = vec![joints_at(Vector3::zeros(), 0.0)?];
        let mut t = 0.5;
        rows.push(joints_at(Vector3::zeros(), t)?);
        let mut from = Vector3::zeros();
        for (to, move_s, hold_s) in MOVES {
            let to = Vector3::from(to);
            let steps = (move_s / STEP_S).round() as usize;
            for k in 1..=steps {
                let e = 0.5 - 0.5 * (PI * k as f64 / steps as f64).cos();
                rows.push(joints_at(from + (to - from) * e, t + move_s * k as f64 / steps as f64)?);
            }
            t += move_s + hold_s;
            rows.push(joints_at(to, t)?);
            from = to;
        }
        Script::from_rows(rows, true)
    }
}

impl StylusSource for Script {
    fn sample(&mut self, t_s: f64) -> ([f64; 6], u32) {
        self.hand_now = if t_s.is_finite() { self.hand_at(t_s) } else { self.hands[0] };
        Script::sample(self, t_s)
    }
    fn hand(&self) -> Hand {
        self.hand_now
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{p_m, position};
    use proptest::prelude::*;

    const CSV: &str = "t,j1,j2,j3,j4,j5,j6,buttons\n\
        0.0, 0.0, 0.5, 0.2, 0, 0, 0, 0\n\
        # a comment\n\
        \n\
        1.0, 0.2, 0.7, 0.0, 0.1, 0.2, 0.3, 1\r\n\
        3.0, -0.2, 0.7, 0.4, 0.1, 0.2, 0.3, 3\n";

    #[test]
    fn parses_and_interpolates() {
        let s = Script::parse(CSV).unwrap();
        assert_eq!(s.rows().len(), 3);
        assert_eq!(s.duration_s(), 3.0);
        let (j, b) = s.sample(0.5);
        let want = [0.1, 0.6, 0.1, 0.05, 0.1, 0.15];
        assert!(j.iter().zip(want).all(|(a, w)| (a - w).abs() < 1e-12), "{j:?}");
        assert_eq!(b, 0, "buttons of the row at or before t");
        assert_eq!(s.sample(1.0), ([0.2, 0.7, 0.0, 0.1, 0.2, 0.3], 1));
        let (j, b) = s.sample(2.5);
        assert!((j[0] + 0.1).abs() < 1e-12 && (j[2] - 0.3).abs() < 1e-12);
        assert_eq!(b, 1);
        // before the start: the first row; after the end: the last row, held
        assert_eq!(s.sample(-1.0), s.sample(0.0));
        assert_eq!(s.sample(10.0), ([-0.2, 0.7, 0.4, 0.1, 0.2, 0.3], 3));
        assert_eq!(s.sample(f64::NAN), s.sample(0.0));
    }

    #[test]
    fn the_hand_column_lets_go_docks_and_holds_and_names_its_errors() {
        let csv = "t,j1,j2,j3,j4,j5,j6,buttons,hand\n\
            0.0, 0.0, 0.5, 0.2, 0, 0, 0, 0, 1\n\
            1.0, 0.0, 0.5, 0.2, 0, 0, 0, 0, 0\n\
            2.0, 0.0, 0.5, 0.2, 0, 0, 0, 0, dock\n\
            3.0, 0.0, 0.5, 0.2, 0, 0, 0, 0, 1\n";
        let mut s = Script::parse(csv).unwrap();
        let hands: Vec<Hand> = [0.5, 1.5, 2.5, 3.5, -1.0]
            .iter()
            .map(|t| {
                StylusSource::sample(&mut s, *t);
                StylusSource::hand(&s)
            })
            .collect();
        assert_eq!(hands, [Hand::Held, Hand::Released, Hand::Docked, Hand::Held, Hand::Held]);
        // without the column the hand always holds it
        let mut plain = Script::parse(CSV).unwrap();
        StylusSource::sample(&mut plain, 2.0);
        assert_eq!(StylusSource::hand(&plain), Hand::Held);
        let bad = csv.replace("dock", "maybe");
        let e = Script::parse(&bad).unwrap_err();
        assert!(e.contains("line 4, column 9 (`hand`)") && e.contains("maybe"), "{e}");
        let e = Script::parse("t,j1,j2,j3,j4,j5,j6,buttons,hand\n0,0,0.5,0.2,0,0,0,0\n").unwrap_err();
        assert!(e.contains("expected 9 columns"), "{e}");
    }

    #[test]
    fn looped_repeats_with_the_period() {
        let mut s = Script::parse(CSV).unwrap();
        s.looped = true;
        for t in [0.25, 0.5, 1.7, 2.9] {
            let (a, ba) = s.sample(t);
            let (b, bb) = s.sample(t + 3.0);
            let (c, bc) = s.sample(t + 30.0);
            assert!(a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9) && ba == bb, "t = {t}");
            assert!(a.iter().zip(c).all(|(x, y)| (x - y).abs() < 1e-9) && ba == bc, "t = {t}");
        }
        // through the trait, as the mock device calls it
        let src: &mut dyn StylusSource = &mut s;
        assert_eq!(src.sample(4.0).1, 1);
    }

    #[test]
    fn errors_name_line_and_column() {
        let err = |text: &str| Script::parse(text).unwrap_err();
        assert_eq!(err(""), "line 1: missing header `t,j1,j2,j3,j4,j5,j6,buttons`");
        assert!(err("t,j1,j2\n0,0,0").starts_with("line 1: header must be"));
        assert_eq!(err("t,j1,j2,j3,j4,j5,j6,buttons\n"), "line 1: no data rows after the header");
        let h = "t,j1,j2,j3,j4,j5,j6,buttons\n";
        assert_eq!(err(&format!("{h}0,0,0,0,0,0,0")), "line 2: expected 8 columns, found 7");
        assert_eq!(err(&format!("{h}0,0,x,0,0,0,0,0")), "line 2, column 3 (`j2`): `x` is not a number");
        assert_eq!(err(&format!("{h}0,0,0,0,0,0,NaN,0")), "line 2, column 7 (`j6`): `NaN` is not finite");
        assert_eq!(err(&format!("{h}0,0,0,0,0,0,0,4")), "line 2, column 8 (`buttons`): `4` is not a button word (0, 1, 2 or 3)");
        assert_eq!(err(&format!("{h}0,0,0,0,0,0,0,-1")), "line 2, column 8 (`buttons`): `-1` is not a button word (0, 1, 2 or 3)");
        assert_eq!(err(&format!("{h}\n1,0,0,0,0,0,0,0\n1,0,0,0,0,0,0,0")), "line 4, column 1 (`t`): t = 1 s does not increase (previous row: 1 s)");
    }

    #[test]
    fn from_rows_checks_its_input() {
        let r = |t: f64| ScriptRow { t, joints: [0.0; 6], buttons: 0 };
        assert!(Script::from_rows(vec![], false).is_err());
        assert!(Script::from_rows(vec![r(0.0), r(0.0)], false).unwrap_err().contains("does not increase"));
        assert!(Script::from_rows(vec![r(f64::INFINITY)], false).is_err());
        assert!(Script::from_rows(vec![ScriptRow { buttons: 8, ..r(0.0) }], false).is_err());
        assert!(Script::from_rows(vec![r(0.0), r(1.0)], true).unwrap().looped);
    }

    #[test]
    fn check_limits_names_the_row() {
        let p = OmniParams::default();
        let s = Script::parse("t,j1,j2,j3,j4,j5,j6,buttons\n0,0,0.5,0.2,0,0,0,0\n1,0,0.5,-0.3,0,0,0,0").unwrap();
        let e = s.check_limits(&p).unwrap_err();
        assert!(e.starts_with("row 2 (t = 1 s)"), "{e}");
        assert_eq!(Script::default_motion().check_limits(&p), Ok(()));
    }

    #[test]
    fn default_motion_drives_turns_and_moves_the_arm_within_limits() {
        let p = OmniParams::default();
        let s = Script::default_motion();
        assert!(s.looped);
        assert!((8.0..15.0).contains(&s.duration_s()), "{}", s.duration_s());
        let (mut lo, mut hi) = ([f64::MAX; 3], [f64::MIN; 3]);
        let mut t = 0.0;
        while t <= s.duration_s() {
            let (j, b) = s.sample(t);
            assert!(p.within_limits(&j), "t = {t}: {j:?}");
            assert_eq!(b, 0);
            let pm = p_m(&p, &j);
            for k in 0..3 {
                lo[k] = lo[k].min(pm[k]);
                hi[k] = hi[k].max(pm[k]);
            }
            t += 0.001;
        }
        // forward (drive) and back toward the operator, both turns, up and down
        assert!(hi[0] > 0.039 && lo[0] < -0.034, "x {lo:?} {hi:?}");
        assert!(hi[1] > 0.039 && lo[1] < -0.039, "y {lo:?} {hi:?}");
        assert!(hi[2] > 0.029 && lo[2] < -0.029, "z {lo:?} {hi:?}");
        // starts and ends at the neutral, so the loop has no seam
        let (a, _) = s.sample(0.0);
        let (b, _) = s.sample(s.duration_s());
        assert!(p_m(&p, &a).iter().chain(p_m(&p, &b).iter()).all(|v| v.abs() < 1e-12));
        // smooth: no 1 ms step moves the wrist point more than 0.2 mm
        let mut prev = position(&p, &s.sample(0.0).0);
        let mut t = 0.001;
        while t < 3.0 * s.duration_s() {
            let now = position(&p, &s.sample(t).0);
            assert!((now - prev).norm() < 2e-4, "t = {t}");
            prev = now;
            t += 0.001;
        }
    }

    #[test]
    fn default_motion_for_rejects_an_unreachable_neutral() {
        let p = OmniParams { neutral: [-0.26, 0.0, 0.0], ..OmniParams::default() };
        assert!(Script::default_motion_for(&p).is_err());
    }

    proptest! {
        #[test]
        fn samples_stay_between_neighbouring_keyframes(t in -1.0f64..5.0) {
            let s = Script::parse(CSV).unwrap();
            let (j, b) = s.sample(t);
            let rows = s.rows();
            let at_or_before = rows.partition_point(|r| r.t <= t);
            let i = at_or_before.clamp(1, rows.len() - 1);
            let (a, c) = (rows[i - 1], rows[i]);
            for (k, v) in j.iter().enumerate() {
                let (lo, hi) = (a.joints[k].min(c.joints[k]), a.joints[k].max(c.joints[k]));
                prop_assert!(*v >= lo - 1e-12 && *v <= hi + 1e-12, "t = {}: θ{} = {}", t, k + 1, v);
            }
            prop_assert_eq!(b, rows[at_or_before.max(1) - 1].buttons);
        }
    }
}
