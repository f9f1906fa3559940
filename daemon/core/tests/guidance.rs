//! Forces that point the way to go, through the real mapper (ξ, Eqs. 10–11, the feedback and its
//! mapping onto the stylus): a small step of the stylus along F_e moves the mapped arm reference
//! toward the target, or the base away from the obstacle. Stylus poses are Omni wrist points
//! (θ1, r_m, h_m) with their P_m from the default neutral point; the target is placed relative to
//! the mapped arm reference itself, as the robot would report it with the arm on its reference.

use proptest::prelude::*;
use shm_types::{buttons, DeviceStatus, RobotFeedback, StylusState};
use teleop_core::cases::{Case, SupervisionConfig};
use teleop_core::config::TeleopdConfig;
use teleop_core::guidance::arm_point;
use teleop_core::mapper::{Mapper, Outputs};

/// The default `haptic.omni.neutral`, device frame, m.
const NEUTRAL: [f64; 3] = [-0.217_491_222_853_024, 0.0, 0.010_776_802_734_350];
const MS: u64 = 1_000_000;

/// A stylus pose: the wrist point in cylindrical coordinates (Eq. 1's Q_m) and its P_m.
#[derive(Debug, Clone, Copy)]
struct Pose {
    p_m: [f64; 3],
    q_m: [f64; 3],
}

impl Pose {
    fn at(theta: f64, r: f64, h: f64) -> Pose {
        let p = [-r * theta.cos(), r * theta.sin(), h];
        Pose { p_m: std::array::from_fn(|i| p[i] - NEUTRAL[i]), q_m: [theta, r, h] }
    }

    fn moved(&self, d: [f64; 3]) -> Pose {
        let p: [f64; 3] = std::array::from_fn(|i| self.p_m[i] + NEUTRAL[i] + d[i]);
        Pose::at(p[1].atan2(-p[0]), p[0].hypot(p[1]), p[2])
    }
}

/// What the robot reports, all base frame.
#[derive(Debug, Clone, Copy)]
struct Scene {
    d: f64,
    d_bo: [f64; 2],
    d_st: [f64; 3],
    f_tou: [f64; 3],
}

struct Probe {
    mapper: Mapper,
    cfg: TeleopdConfig,
    now: u64,
    seq: u64,
}

impl Probe {
    /// The case's mapper with no resumption blend (so every live tick maps at once); in a
    /// manual case `manipulate` presses the mode button first.
    fn new(case: Case, manipulate: bool) -> Probe {
        let mut cfg = TeleopdConfig::default();
        cfg.mapping.case = case.config();
        cfg.mapping.supervision = SupervisionConfig { resume_ms: 0.0, ..Default::default() };
        // the field bound off: each probe is one pose's force, not a history of them
        cfg.mapping.feedback.field_stiffness_n_per_m = 0.0;
        cfg.validate().unwrap();
        let mut p = Probe { mapper: Mapper::new(&cfg), cfg, now: 1_000 * MS, seq: 0 };
        if manipulate {
            let pose = Pose::at(0.0, 0.2, 0.0);
            let far = Scene { d: 2.0, d_bo: [2.0, 0.0], d_st: [0.0; 3], f_tou: [0.0; 3] };
            p.tick(pose, far, buttons::FIRST);
            p.tick(pose, far, 0);
            assert!(!p.mapper.navigation());
        }
        p
    }

    fn tick(&mut self, pose: Pose, scene: Scene, buttons: u32) -> Outputs {
        self.now += MS;
        self.seq += 1;
        let fb = RobotFeedback { seq: self.seq, stamp_ns: self.now, d: scene.d, d_bo: scene.d_bo, d_st: scene.d_st, f_tou: scene.f_tou, ..Default::default() };
        self.mapper.on_feedback(&fb, self.now);
        let s = StylusState {
            seq: self.seq,
            stamp_ns: self.now,
            status: DeviceStatus::Ok as u32,
            buttons,
            engagement: shm_types::Engagement::Engaged as u32,
            p_m: pose.p_m,
            q_m: pose.q_m,
            ..Default::default()
        };
        self.mapper.on_stylus(&s, self.now);
        self.mapper.step(self.now)
    }

    /// The base's command without its gains: η̂ = (v/k_v, ω/k_ω).
    fn eta_hat(&self, o: &Outputs) -> [f64; 2] {
        let k = self.cfg.case_mapping().unwrap().k_b();
        [o.command.eta[0] / k[0], o.command.eta[1] / k[1]]
    }
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

fn norm(v: [f64; 3]) -> f64 {
    dist(v, [0.0; 3])
}

/// What a step of `step` m along F_e does, from `pose` in `scene`.
struct Step {
    f_e: [f64; 3],
    /// the mapped arm reference's distance to the target, before and after
    to_target: (f64, f64),
    /// how the mapped arm reference moved, m
    d_x: [f64; 3],
    /// the arm force f_s = f_att + f_tou the robot side stands for (base frame, N)
    f_s: [f64; 3],
    /// f_rep · Δη̂ / |d_bo|-direction: positive when the base's command changed away from the
    /// obstacle
    away: f64,
    /// Δη̂
    d_eta: [f64; 2],
}

fn step_along(case: Case, manipulate: bool, pose: Pose, scene: Scene, target_from_reference: Option<[f64; 3]>, step: f64) -> Option<Step> {
    let mut p = Probe::new(case, manipulate);
    // one tick to find the mapped reference, where the target is placed
    let x0 = arm_point(p.tick(pose, scene, 0).command.q_s);
    let target = target_from_reference.map(|t| [x0[0] + t[0], x0[1] + t[1], x0[2] + t[2]]);
    let scene = Scene { d_st: target.map_or(scene.d_st, |t| std::array::from_fn(|i| t[i] - x0[i])), ..scene };
    let before = p.tick(pose, scene, 0);
    let f = before.force.f_e;
    if norm(f) < 1e-3 {
        return None;
    }
    let after = p.tick(pose.moved(f.map(|c| c * step / norm(f))), scene, 0);
    let (e0, e1) = (p.eta_hat(&before), p.eta_hat(&after));
    let d_eta = [e1[0] - e0[0], e1[1] - e0[1]];
    let n_bo = scene.d_bo[0].hypot(scene.d_bo[1]).max(1e-12);
    let away = -(scene.d_bo[0] * d_eta[0] + scene.d_bo[1] * d_eta[1]) / n_bo;
    let x1 = arm_point(after.command.q_s);
    let to_target = target.map_or((f64::NAN, f64::NAN), |t| (dist(x0, t), dist(x1, t)));
    let att = teleop_core::feedback::f_att(&p.cfg.mapping.feedback, scene.d_st);
    let f_s = std::array::from_fn(|i| att[i] + scene.f_tou[i]);
    Some(Step { f_e: f, to_target, d_x: std::array::from_fn(|i| x1[i] - x0[i]), f_s, away, d_eta })
}

/// 12 stylus poses across the Omni's workspace (waist, reach and height spread), inside the
/// normalised range |x̃|, |ỹ| < 1. (Beyond ±y_max Eq. 9 gives ξ_ω = 1: sideways the stylus
/// turns the base only, so nothing it does moves the arm sideways, and no sideways arm force
/// is felt there.)
fn poses() -> Vec<Pose> {
    let mut v = Vec::new();
    for theta in [-0.5, 0.0, 0.5] {
        for (r, h) in [(0.185, -0.04), (0.21, 0.05), (0.235, 0.0), (0.25, 0.1)] {
            v.push(Pose::at(theta, r, h));
        }
    }
    v
}

/// The measurement that found the defect: at the table (d = 0.05 m) a target 4 cm further out,
/// closer in, above, below, to the left or right of the mapped arm reference; a step of the
/// stylus along F_e must bring the reference closer, in every pose, mapping and case: 3 mm
/// with a button's fixed ξ, 1 mm with automatic switching. (There the stylus also moves the arm
/// through ξ, and some poses are nearly singular: at θm1 = ±0.5 rad, r_m = 0.25 m, a forward
/// push retracts r_m exactly as much as it raises ξ_r, so only a sideways motion reaches
/// further out, and it swings the arm through ξ_θ, which Eq. 9's ỹ^(2n) makes steep. 3 mm is
/// not a small step there; 1 mm is, everywhere.)
#[test]
fn the_arm_reference_follows_the_force_toward_the_target_in_every_direction() {
    let scene = Scene { d: 0.05, d_bo: [0.0; 2], d_st: [0.0; 3], f_tou: [0.0; 3] };
    let mut n = 0;
    for (case, manipulate, step) in [(Case::C3, true, 0.003), (Case::C4, false, 0.001), (Case::C5, false, 0.001)] {
        for pose in poses() {
            let x0 = {
                let mut p = Probe::new(case, manipulate);
                arm_point(p.tick(pose, scene, 0).command.q_s)
            };
            let r = x0[0].hypot(x0[1]);
            let (out, left) = ([x0[0] / r, x0[1] / r, 0.0], [-x0[1] / r, x0[0] / r, 0.0]);
            for (name, dir) in [
                ("further out", out),
                ("closer in", out.map(|c| -c)),
                ("above", [0.0, 0.0, 1.0]),
                ("below", [0.0, 0.0, -1.0]),
                ("to the left", left),
                ("to the right", left.map(|c| -c)),
            ] {
                let s = step_along(case, manipulate, pose, scene, Some(dir.map(|c| c * 0.04)), step)
                    .unwrap_or_else(|| panic!("{case:?} {pose:?}: no force toward a target {name}"));
                assert!(s.to_target.1 < s.to_target.0, "{case:?} {pose:?}, target {name}: {:?} (F_e {:?})", s.to_target, s.f_e);
                n += 1;
            }
        }
    }
    assert_eq!(n, 3 * 12 * 6);
}

/// An obstacle ahead pushes the hand back, and a step back slows the base; one ahead and to
/// the left turns the hand, and the base, to the right.
#[test]
fn the_base_follows_the_force_away_from_the_obstacle() {
    let hand = Pose::at(0.0, 0.2, 0.0); // a little forward of neutral: driving ahead
    for (case, manipulate) in [(Case::C3, false), (Case::C4, false), (Case::C5, false)] {
        let ahead = Scene { d: 2.0, d_bo: [0.6, 0.0], d_st: [0.0; 3], f_tou: [0.0; 3] };
        let s = step_along(case, manipulate, hand, ahead, None, 0.003).expect("a repulsion");
        assert!(s.f_e[0] < 0.0 && s.d_eta[0] < 0.0, "{case:?}: F_e {:?}, Δη̂ {:?}", s.f_e, s.d_eta);
        let left = Scene { d_bo: [0.5, 0.4], ..ahead };
        let s = step_along(case, manipulate, hand, left, None, 0.003).expect("a repulsion");
        assert!(s.f_e[1] < 0.0 && s.d_eta[1] < 0.0, "{case:?}: turns away (right): F_e {:?}, Δη̂ {:?}", s.f_e, s.d_eta);
        assert!(s.away > 0.0);
    }
}

/// Not within 3 % of Eq. 7's clamp at |x̃| = 1 or |ỹ| = 1: ξ's derivative has a kink there, and
/// a step across it sees another one.
fn clear_of_the_clamp(pose: &Pose) -> bool {
    let s = TeleopdConfig::default().mapping.switching;
    let near = |v: f64| (v.abs() - 1.0).abs() < 0.03;
    !near(pose.p_m[0] / s.x_max) && !near(pose.p_m[1] / s.y_max)
}

fn case() -> impl Strategy<Value = (Case, bool)> {
    prop_oneof![Just((Case::C3, false)), Just((Case::C3, true)), Just((Case::C4, false)), Just((Case::C5, false)), Just((Case::S2, false))]
}

fn vec3(lo: f64, hi: f64) -> impl Strategy<Value = [f64; 3]> {
    (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0, lo..hi).prop_filter_map("a direction", |(x, y, z, n)| {
        let m = (x * x + y * y + z * z).sqrt();
        (m > 0.1).then(|| [x / m * n, y / m * n, z / m * n])
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    /// Random poses, distances, targets, contact forces, obstacles and cases: the arm reference
    /// moves along the arm force (toward the target, with the push) or the base's command away
    /// from the obstacle — each alone when it is the only force, one of them when both are.
    #[test]
    fn a_small_step_along_the_force_helps(
        (case, manipulate) in case(),
        theta in -0.9f64..0.9, r in 0.175f64..0.26, h in -0.08f64..0.16,
        d in 0.0f64..1.5,
        obstacle in prop::option::of((0.05f64..1.5, -3.1f64..3.1)),
        target in prop::option::of(vec3(0.005, 0.3)),
        touch in prop::option::of(vec3(0.05, 5.0)),
    ) {
        let d_bo = obstacle.map_or([0.0; 2], |(n, a)| [n * a.cos(), n * a.sin()]);
        let scene = Scene { d, d_bo, d_st: [0.0; 3], f_tou: touch.unwrap_or([0.0; 3]) };
        let pose = Pose::at(theta, r, h);
        prop_assume!(clear_of_the_clamp(&pose));
        let Some(s) = step_along(case, manipulate, pose, scene, target, 1e-4) else { return Ok(()) };
        let along_arm: f64 = (0..3).map(|i| s.d_x[i] * s.f_s[i]).sum();
        let (arm_better, base_better) = (along_arm > 0.0, s.away > 0.0);
        let (has_arm, has_base) = (target.is_some() || touch.is_some(), obstacle.is_some());
        let what = format!("{case:?} {pose:?} {scene:?}: F_e {:?}, ΔX {:?} (f_s {:?}), Δη̂ {:?}", s.f_e, s.d_x, s.f_s, s.d_eta);
        match (has_arm, has_base) {
            (true, false) => {
                prop_assert!(arm_better, "{what}");
                if touch.is_none() {
                    prop_assert!(s.to_target.1 < s.to_target.0, "closer to the target: {:?}, {what}", s.to_target);
                }
            }
            (false, true) => prop_assert!(base_better, "{what}"),
            (true, true) => prop_assert!(arm_better || base_better, "{what}"),
            (false, false) => {}
        }
    }

    /// The push of the environment on the fingertip is felt in its own sense: following it
    /// moves the arm reference the way the fingertip is pushed.
    #[test]
    fn the_contact_force_pushes_the_hand_the_way_the_fingertip_is_pushed(
        theta in -0.9f64..0.9, r in 0.175f64..0.26, h in -0.08f64..0.16, f in vec3(0.5, 5.0),
        (case, manipulate) in prop_oneof![Just((Case::C3, true)), Just((Case::C5, false))],
    ) {
        let scene = Scene { d: 0.05, d_bo: [0.0; 2], d_st: [0.0; 3], f_tou: f };
        let pose = Pose::at(theta, r, h);
        prop_assume!(clear_of_the_clamp(&pose));
        let mut p = Probe::new(case, manipulate);
        let before = p.tick(pose, scene, 0);
        let fe = before.force.f_e;
        prop_assume!(norm(fe) > 1e-3);
        let after = p.tick(pose.moved(fe.map(|c| c * 1e-4 / norm(fe))), scene, 0);
        let (x0, x1) = (arm_point(before.command.q_s), arm_point(after.command.q_s));
        let moved: f64 = (0..3).map(|i| (x1[i] - x0[i]) * f[i]).sum();
        prop_assert!(moved > 0.0, "{pose:?}: f_tou {f:?} F_e {fe:?}");
    }
}

/// Bad values never reach the hand as NaN, and a singular pose is counted.
#[test]
fn a_singular_pose_gives_no_force_and_is_counted() {
    let mut p = Probe::new(Case::C5, false);
    let scene = Scene { d: 0.1, d_bo: [0.3, 0.0], d_st: [0.05, 0.0, 0.0], f_tou: [0.0; 3] };
    // the wrist on the waist axis: its cylindrical coordinates have no direction
    let o = p.tick(Pose { p_m: [0.2175, 0.0, -0.0108], q_m: [0.0, 0.0, 0.0] }, scene, 0);
    assert_eq!(o.force.f_e, [0.0; 3]);
    assert_eq!(p.mapper.force_rejected, 1);
    let o = p.tick(Pose::at(0.1, 0.2, 0.0), scene, 0);
    assert!(o.force.f_e.iter().all(|v| v.is_finite()) && norm(o.force.f_e) > 0.0);
    assert_eq!(p.mapper.force_rejected, 1);
}

proptest! {
    /// The Jacobians are the derivatives of the mapping itself (central differences of ξ,
    /// Eq. 11 and Eq. 10 through the real code), in every case.
    #[test]
    fn the_jacobians_are_the_mappings_derivatives(
        case in prop_oneof![Just(Case::C3), Just(Case::C4), Just(Case::C5)],
        theta in -0.8f64..0.8, r in 0.18f64..0.255, h in -0.06f64..0.14, d in 0.0f64..1.0,
    ) {
        let mut cfg = TeleopdConfig::default();
        cfg.mapping.case = case.config();
        let mapping = cfg.case_mapping().unwrap();
        let sw = &cfg.mapping.switching;
        let automatic = case.config().switching == teleop_core::cases::Switching::Automatic;
        let xi_at = |p: &Pose| {
            if automatic {
                let (x, y) = teleop_core::xi::normalise(sw, p.p_m[0], p.p_m[1]);
                teleop_core::xi::xi(sw, d, x, y)
            } else {
                teleop_core::xi::manual_xi(false)
            }
        };
        let arm = |p: &Pose| arm_point(mapping.q_s(&xi_at(p), p.q_m));
        let base = |p: &Pose| {
            let (e, k) = (mapping.eta(&xi_at(p), p.p_m), mapping.k_b());
            [e[0] / k[0], e[1] / k[1]]
        };
        let pose = Pose::at(theta, r, h);
        let j = teleop_core::guidance::jacobians(&mapping, sw, if automatic { teleop_core::xi::XiLaw::Distance(d) } else { teleop_core::xi::XiLaw::Button }, pose.p_m, pose.q_m, &xi_at(&pose)).unwrap();
        let hstep = 1e-7;
        for c in 0..3 {
            let mut e = [0.0; 3];
            e[c] = hstep;
            let (plus, minus) = (pose.moved(e), pose.moved(e.map(|v| -v)));
            let (a1, a0) = (arm(&plus), arm(&minus));
            let (b1, b0) = (base(&plus), base(&minus));
            for row in 0..3 {
                let num = (a1[row] - a0[row]) / (2.0 * hstep);
                prop_assert!((j.arm[(row, c)] - num).abs() < 1e-4 * (1.0 + num.abs()), "arm[{row},{c}]: {} vs {num} ({case:?} {pose:?} d {d})", j.arm[(row, c)]);
            }
            for row in 0..2 {
                let num = (b1[row] - b0[row]) / (2.0 * hstep);
                prop_assert!((j.base[(row, c)] - num).abs() < 1e-4 * (1.0 + num.abs()), "base[{row},{c}]: {} vs {num} ({case:?} {pose:?} d {d})", j.base[(row, c)]);
            }
        }
    }
}
