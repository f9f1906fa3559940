//! The guidance force under the simulated operator's hand (a model of a grip: mass, spring,
//! damper, tremor): through one approach with force feedback the stylus must not buzz. The
//! measure is the 2–30 Hz part of the stylus's offset from where the hand means it to be (the
//! voluntary strokes are not in it): the grip's answer to the force and to the tremor. It must
//! stay small enough for the operator to hold the fingertip on the target: 1.5 mm at the stylus
//! is under 5 mm at the fingertip at the mapping's gain of about 3, under half the 12 mm the
//! grasp needs. (Driving before, with only the weak repulsion, it is printed for comparison.)

use haptic_driver::passivity::Controller;
use robot_proxy::sim::world::World;
use teleop_core::cases::Case;
use teleop_core::feedback::ContactSource;
use teleop_lab::approach::{band_rms, record};
use teleop_lab::stack::StackConfig;

fn measure(case: Case, tweak: impl FnOnce(&mut StackConfig)) -> (f64, f64) {
    let mut s = StackConfig::default();
    s.mapping.case = case.config();
    tweak(&mut s);
    let a = record(&s, World::from_toml_str(robot_proxy::sim::driver::DEFAULT_WORLD).unwrap()).unwrap();
    assert!(a.ticks.len() > 2000 && a.free.len() > 2000, "{} approach ticks, {} free ones", a.ticks.len(), a.free.len());
    (band_rms(&a.ticks, |k| k.force_n > 0.5), band_rms(&a.free, |_| true))
}

/// One lockstep task of `case` on the default world with the defaults changed by `tweak`; it
/// must complete (`what` names the run in the message).
fn task(case: Case, what: &str, tweak: impl FnOnce(&mut StackConfig)) -> teleop_lab::task::TaskSummary {
    let mut s = StackConfig::default();
    s.mapping.case = case.config();
    tweak(&mut s);
    let r = teleop_lab::lockstep::run_task(&s, World::from_toml_str(robot_proxy::sim::driver::DEFAULT_WORLD).unwrap(), 600.0).unwrap();
    assert!(r.summary.completed, "{} {what}: {:?}", case.name(), r.summary);
    r.summary
}

#[test]
fn the_stylus_stays_calm_under_the_guidance_force() {
    for case in [Case::S2, Case::C3] {
        let (held, free) = measure(case, |_| {});
        eprintln!("{}: grip offset 2–30 Hz RMS {held:.3} mm under force, {free:.3} mm driving", case.name());
        assert!(held.is_finite() && free.is_finite());
        assert!(held < 1.5, "{}: {held:.3} mm under force ({free:.3} mm driving)", case.name());
    }
}

/// Through the first approach (the default operator, the default world), S3's ξ_v stays with
/// the base until the object is in reach and then hands over within seconds; S2's hovers in the
/// band while the base creeps in (docs/TASK.md measures 2.0 s against 26.1 s). The figure of
/// both is written.
#[test]
fn s3_spends_a_fraction_of_s2s_time_in_the_hand_over_band() {
    let world = World::from_toml_str(robot_proxy::sim::driver::DEFAULT_WORLD).unwrap();
    let mut series = Vec::new();
    let mut band = Vec::new();
    for case in [Case::S2, Case::S3] {
        let mut s = StackConfig::default();
        s.mapping.case = case.config();
        let a = record(&s, world.clone()).unwrap();
        let (pts, b) = teleop_lab::approach::xi_v_series(&a);
        // driving first: ξ_v at 1 in the series' first seconds
        assert!(pts.iter().take_while(|p| p.0 < 5.0).all(|p| p.1 > 0.95), "{}: {:?}", case.name(), &pts[..5]);
        band.push(b);
        series.push((case.name().to_string(), pts));
    }
    eprintln!("hand-over band: S2 {:.1} s, S3 {:.1} s", band[0], band[1]);
    assert!(band[1] < 5.0 && band[1] * 4.0 < band[0], "S2 {:.1} s, S3 {:.1} s", band[0], band[1]);
    let dir = std::env::temp_dir().join(format!("teleop-handover-{}", std::process::id()));
    let files = teleop_lab::plot::plot_handover(&series, "default", &dir).unwrap();
    let svg = std::fs::read_to_string(&files[0]).unwrap();
    // both labelled, each drawn in its own colour (curve and legend swatch)
    assert!(svg.contains("ξ_v, S2") && svg.contains("ξ_v, S3"), "{}", files[0].display());
    let coloured = svg.lines().filter(|l| l.contains("<polyline") && !l.contains("stroke=\"#000000\"")).count();
    assert!(coloured >= 2, "{coloured} coloured curves in {}", files[0].display());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every contact of the default operator's whole task on the default world (grasp, carry,
/// release: every stretch with ξ_h > 0.5), judged on the force the hand gets
/// (`haptic_driver::feel`), three ways:
/// * *before* #24: the measured f_tou, no passivity controller, no field bound. The contact rings
///   and gives the hand energy it never put in;
/// * *passive*: model-mediated contact and TDPA at the port, no field bound. The port's energy
///   stays bounded, but S2's force still rings against the detent the mapping makes near the
///   table (`teleop_core::feedback::FieldBound`);
/// * *after*: the defaults, the field bound too. Both cases hold still.
#[test]
fn contact_holds_still_on_the_passive_channel_and_rings_without_it() {
    let run = |case: Case, contact: ContactSource, controller: Controller, field: f64| {
        task(case, &format!("{contact:?} {controller:?} {field}"), |s| {
            s.mapping.feedback.contact = contact;
            s.mapping.feedback.field_stiffness_n_per_m = field;
            s.haptic.passivity.controller = controller;
        })
    };
    let d = StackConfig::default();
    let (contact, controller, field) = (d.mapping.feedback.contact, d.haptic.passivity.controller, d.mapping.feedback.field_stiffness_n_per_m);
    for case in [Case::C3, Case::S2] {
        let before = run(case, ContactSource::Measured, Controller::Off, 0.0);
        let passive = run(case, contact, controller, 0.0);
        let after = run(case, contact, controller, field);
        let (b, p, a) = (before.feel, passive.feel, after.feel);
        eprintln!(
            "{}: ringing {:.1} % → {:.1} % → {:.1} % of contact, |F| ≥ 3 N {:.1} % → {:.1} % → {:.1} %, worst port energy {:.1} → {:.2} → {:.2} mJ, release {:.1} → {:.1} → {:.1} s",
            case.name(),
            100.0 * b.ringing_share,
            100.0 * p.ringing_share,
            100.0 * a.ringing_share,
            100.0 * b.strong_share,
            100.0 * p.strong_share,
            100.0 * a.strong_share,
            b.worst_energy_mj,
            p.worst_energy_mj,
            a.worst_energy_mj,
            before.phase_s[3],
            passive.phase_s[3],
            after.phase_s[3]
        );
        assert!(b.contact_s > 5.0 && a.contact_s > 5.0, "{b:?} {a:?}");
        // before: the contact rings and the port gives energy away
        assert!(b.ringing_share > 0.05 && b.worst_energy_mj < -10.0, "{}: {b:?}", case.name());
        // passive and after: the port gives back little more than it took (the controller's
        // damping is bounded; the field bound's lag costs S2's worst moment about 1 mJ) ...
        assert!(p.worst_energy_mj > -1.0 && a.worst_energy_mj > -2.0, "{}: {p:?} {a:?}", case.name());
        // ... and the force holds still: C3 under the goal of 1 % on the passive channel alone;
        // S2 rings against the detent until the field bound takes it out (it keeps a remainder,
        // docs/SPEC.md §5.1), and less than before whichever
        let bound = if case == Case::C3 { 0.01 } else { 0.03 };
        assert!(
            p.ringing_share < b.ringing_share && a.ringing_share < bound && a.ringing_share * 5.0 < b.ringing_share,
            "{}: {p:?} {a:?} against {b:?}",
            case.name()
        );
        if case == Case::C3 {
            assert!(p.ringing_share < bound, "C3 passive: {p:?}");
        }
        assert!(a.strong_share < 0.02, "{}: {a:?}", case.name());
    }
}

/// The feel of run `k` of the population's operator `i` (report seed 1) through S2's task on the
/// default world, with `tweak` applied.
fn population_s2(i: u64, k: u64, what: &str, tweak: impl FnOnce(&mut StackConfig)) -> haptic_driver::feel::FeelReport {
    task(Case::S2, &format!("operator {i} run {k}, {what}"), |s| {
        tweak(s);
        s.operator = teleop_lab::evaluation::operator(&s.operator(), 1, i, k);
    })
    .feel
}

/// The detent near the table (`teleop_core::feedback::FieldBound`): operators of the population
/// (report seed 1) who hold the stylus against it through a long reach. Passive contact alone,
/// S2's force rings there; with the field bound it holds still.
#[test]
fn the_field_bound_takes_the_ringing_out_of_the_detent() {
    // runs of the population; those that ring without the bound must hold still with it
    let mut rang = 0;
    for (i, k) in [(1, 0), (2, 0), (0, 0), (1, 1)] {
        let run = |field: f64| population_s2(i, k, &format!("field {field}"), |s| s.mapping.feedback.field_stiffness_n_per_m = field);
        let (off, on) = (run(0.0), run(StackConfig::default().mapping.feedback.field_stiffness_n_per_m));
        eprintln!(
            "S2, operator {i} run {k}: ringing {:.1} % → {:.1} % of contact, |F| ≥ 3 N {:.1} % → {:.1} %",
            100.0 * off.ringing_share,
            100.0 * on.ringing_share,
            100.0 * off.strong_share,
            100.0 * on.strong_share
        );
        assert!(on.worst_energy_mj > -5.0 && on.ringing_share < 0.03, "operator {i} run {k}: {on:?}");
        if off.ringing_share > 0.05 {
            rang += 1;
            assert!(on.ringing_share * 4.0 < off.ringing_share, "operator {i} run {k}: {off:?} → {on:?}");
        }
    }
    assert!(rang > 0, "no run rang against the detent without the bound: the test shows nothing");
}

/// The controller's own chatter (docs/SPEC.md §5.1, "contact gain"): runs of the population
/// (report seed 1) whose S2 force on the default world rang with the plain cut, which took the
/// contact force off for one tick whenever the noisy velocity pointed along it. With the contact
/// gain (the default) the first two hold under the goal of 1 %, and the one that rang most rings
/// a fifth as much (other runs keep 1–2.5 %; docs/TASK.md, "The contact gain"); the port's
/// worst energy stays within the 5 mJ the detent test allows.
#[test]
fn the_contact_gain_takes_the_chatter_out_of_the_passivity_controller() {
    for (i, k, under_goal) in [(0, 0, true), (1, 0, true), (1, 3, false)] {
        let run = |recovery: f64| population_s2(i, k, &format!("recovery {recovery}"), |s| s.haptic.passivity.contact_recovery_per_s = recovery);
        let (plain, gain) = (run(0.0), run(StackConfig::default().haptic.passivity.contact_recovery_per_s));
        eprintln!(
            "S2, operator {i} run {k}: ringing {:.1} % → {:.1} % of contact, |F| ≥ 3 N {:.1} % → {:.1} %, worst port energy {:.2} → {:.2} mJ",
            100.0 * plain.ringing_share,
            100.0 * gain.ringing_share,
            100.0 * plain.strong_share,
            100.0 * gain.strong_share,
            plain.worst_energy_mj,
            gain.worst_energy_mj
        );
        assert!(plain.ringing_share > 0.01, "operator {i} run {k} no longer rings with the plain cut: the test shows nothing: {plain:?}");
        assert!(gain.ringing_share * 4.0 < plain.ringing_share && gain.worst_energy_mj > -5.0, "operator {i} run {k}: {plain:?} → {gain:?}");
        if under_goal {
            assert!(gain.ringing_share < 0.01, "operator {i} run {k}: {plain:?} → {gain:?}");
        }
    }
}
