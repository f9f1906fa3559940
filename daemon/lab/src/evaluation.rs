//! The task evaluation's arithmetic: a population of simulated operators (N operators × K runs
//! each) per case and world, run in parallel, and the statistics the report gives — each
//! case's mean task time with a 95 % confidence interval over operators, the success rate,
//! collisions, peak force, and paired ratios between cases (each operator against itself, as
//! in a within-subject study).
//!
//! Operators are drawn by [`haptic_operator::population::sample`]; operator i is the
//! same person in every case and world of a report, and its run k has the same motor-noise
//! seed in every case (common random numbers: the paired ratios compare like with like).

use crate::task::TaskSummary;
use haptic_operator::{population, OperatorParams, Slips};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// One run of the plan: which operator, which of its runs, and the index of the condition
/// (case, world, variant) the caller runs it in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunSpec {
    pub condition: usize,
    pub operator: u64,
    pub repeat: u64,
}

#[derive(Debug, Clone)]
pub struct RunResult {
    pub spec: RunSpec,
    pub summary: TaskSummary,
    pub slips: Slips,
    pub presses: [u64; 2],
    /// why the task could not be done, when the operator or the feasibility check said so
    pub gave_up: Option<String>,
    /// a run that failed to run at all (bad configuration, a process that died)
    pub error: Option<String>,
}

/// The motor-noise seed of operator `i`'s run `k` in a report seeded `seed`.
pub fn run_seed(seed: u64, i: u64, k: u64) -> u64 {
    seed.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ (i << 32) ^ k.wrapping_add(0x9E37)
}

/// Operator `i` of the population for a report seeded `seed`, run `k`, on top of `base` (the
/// case's operator: its beliefs of the mapping and the task settings).
pub fn operator(base: &OperatorParams, seed: u64, i: u64, k: u64) -> OperatorParams {
    population::sample(base, seed, i, run_seed(seed, i, k))
}

/// Every (condition, operator, run) of a report.
pub fn plan(conditions: usize, operators: u64, repeats: u64) -> Vec<RunSpec> {
    let mut v = Vec::new();
    for condition in 0..conditions {
        for operator in 0..operators {
            for repeat in 0..repeats {
                v.push(RunSpec { condition, operator, repeat });
            }
        }
    }
    v
}

/// Runs `specs` on `jobs` threads (each run on one thread, start to end); results in plan
/// order. `progress` hears of each run as it ends.
pub fn run_all<F>(specs: &[RunSpec], jobs: usize, run: F, progress: impl Fn(&RunResult) + Sync) -> Vec<RunResult>
where
    F: Fn(&RunSpec) -> RunResult + Sync,
{
    let next = AtomicUsize::new(0);
    let out: Mutex<Vec<Option<RunResult>>> = Mutex::new(vec![None; specs.len()]);
    std::thread::scope(|s| {
        for _ in 0..jobs.max(1).min(specs.len().max(1)) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(spec) = specs.get(i) else { break };
                let r = run(spec);
                progress(&r);
                out.lock().unwrap()[i] = Some(r);
            });
        }
    });
    out.into_inner().unwrap().into_iter().map(|r| r.expect("every run ran")).collect()
}

/// Two-sided 95 % quantile of Student's t with `df` degrees of freedom.
pub fn t975(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080,
        2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::NAN,
        d if d <= 30 => T[d - 1],
        d if d <= 60 => 2.000 + (2.042 - 2.000) * (60 - d) as f64 / 30.0,
        _ => 1.96,
    }
}

/// Mean and the 95 % half-width (t over n − 1) of `xs`; the half-width is NaN below 2 values.
pub fn mean_ci(xs: &[f64]) -> (f64, f64) {
    let n = xs.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let m = xs.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return (m, f64::NAN);
    }
    let var = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64;
    (m, t975(n - 1) * (var / n as f64).sqrt())
}

/// Wilson's 95 % interval for `k` successes in `n`.
pub fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let (k, n, z) = (k as f64, n as f64, 1.96);
    let p = k / n;
    let c = (p + z * z / (2.0 * n)) / (1.0 + z * z / n);
    let h = z * ((p * (1.0 - p) + z * z / (4.0 * n)) / n).sqrt() / (1.0 + z * z / n);
    (c - h, c + h)
}

/// One condition's figures over its runs.
#[derive(Debug, Clone, PartialEq)]
pub struct CellStats {
    pub runs: usize,
    pub completed: usize,
    /// mean T_task over operators (each operator's mean over its completed runs) and its 95 %
    /// half-width over operators, s
    pub t_mean: f64,
    pub t_ci: f64,
    /// the spread of one operator's runs about its own mean (pooled SD), s
    pub t_sd_within: f64,
    pub collisions: u64,
    pub runs_with_collision: usize,
    pub peak_force_mean: f64,
    pub switches_mean: f64,
    /// time in the hand-over band per completed run: mean over operators (each operator's mean)
    /// and its 95 % half-width, s
    pub handover_mean: f64,
    pub handover_ci: f64,
    /// the feel of contact (`haptic_driver::feel`) over the runs that had contact: each
    /// operator's mean share of contact time that rang and that was at ≥ 3 N, and the passivity
    /// observer's worst energy (mJ), as mean ± 95 % half-width over operators
    pub ringing: (f64, f64),
    pub strong: (f64, f64),
    pub worst_energy_mj: (f64, f64),
    pub slips: Slips,
    /// the presence detector over the runs: (suspected, refuted, hands found gone)
    pub hand: [u64; 3],
    /// the reasons runs gave up or failed, distinct, in order
    pub reasons: Vec<String>,
}

/// Each operator's mean of `f` over its runs where `f` has a value, with the operator (in order;
/// operators without a value are left out).
fn per_operator(runs: &[&RunResult], f: impl Fn(&RunResult) -> Option<f64>) -> Vec<(u64, f64)> {
    let mut ops: Vec<u64> = runs.iter().map(|r| r.spec.operator).collect();
    ops.sort_unstable();
    ops.dedup();
    ops.into_iter()
        .filter_map(|o| {
            let v: Vec<f64> = runs.iter().filter(|r| r.spec.operator == o).filter_map(|r| f(r)).collect();
            (!v.is_empty()).then(|| (o, v.iter().sum::<f64>() / v.len() as f64))
        })
        .collect()
}

/// The operators' mean task times in `runs` (one value per operator with a completed run).
fn per_operator_means(runs: &[&RunResult]) -> Vec<(u64, f64)> {
    per_operator(runs, |r| r.summary.completed.then_some(r.summary.t_task_s))
}

/// [`per_operator`]'s means alone.
fn operator_means(runs: &[&RunResult], f: impl Fn(&RunResult) -> Option<f64>) -> Vec<f64> {
    per_operator(runs, f).into_iter().map(|(_, m)| m).collect()
}

pub fn cell(runs: &[&RunResult]) -> CellStats {
    let means = operator_means(runs, |r| r.summary.completed.then_some(r.summary.t_task_s));
    let (t_mean, t_ci) = mean_ci(&means);
    // pooled within-operator SD
    let (mut ss, mut df) = (0.0, 0usize);
    for (o, m) in per_operator_means(runs) {
        let t: Vec<f64> = runs.iter().filter(|r| r.spec.operator == o && r.summary.completed).map(|r| r.summary.t_task_s).collect();
        ss += t.iter().map(|x| (x - m).powi(2)).sum::<f64>();
        df += t.len().saturating_sub(1);
    }
    let mut slips = Slips::default();
    let mut reasons: Vec<String> = Vec::new();
    for r in runs {
        slips.forgotten_modes += r.slips.forgotten_modes;
        slips.double_presses += r.slips.double_presses;
        slips.repositions += r.slips.repositions;
        slips.replans += r.slips.replans;
        for why in r.gave_up.iter().chain(&r.error) {
            if !reasons.contains(why) {
                reasons.push(why.clone());
            }
        }
    }
    let n = runs.len().max(1) as f64;
    let band = operator_means(runs, |r| r.summary.completed.then_some(r.summary.handover_s));
    let (handover_mean, handover_ci) = mean_ci(&band);
    let contact =
        |f: fn(&haptic_driver::feel::FeelReport) -> f64| mean_ci(&operator_means(runs, |r| (r.summary.feel.contact_s > 0.0).then(|| f(&r.summary.feel))));
    CellStats {
        handover_mean,
        handover_ci,
        ringing: contact(|f| f.ringing_share),
        strong: contact(|f| f.strong_share),
        worst_energy_mj: contact(|f| f.worst_energy_mj),
        runs: runs.len(),
        completed: runs.iter().filter(|r| r.summary.completed).count(),
        t_mean,
        t_ci,
        t_sd_within: if df > 0 { (ss / df as f64).sqrt() } else { f64::NAN },
        collisions: runs.iter().map(|r| r.summary.collisions).sum(),
        runs_with_collision: runs.iter().filter(|r| r.summary.collisions > 0).count(),
        peak_force_mean: runs.iter().map(|r| r.summary.peak_force_n).sum::<f64>() / n,
        switches_mean: runs.iter().map(|r| r.summary.mode_switches as f64).sum::<f64>() / n,
        slips,
        hand: [
            runs.iter().map(|r| r.summary.hand.suspected).sum(),
            runs.iter().map(|r| r.summary.hand.refuted).sum(),
            runs.iter().map(|r| r.summary.hand.presence_lost).sum(),
        ],
        reasons,
    }
}

/// The ratio of `b`'s task time to `a`'s, paired by operator (each operator's mean in b over
/// its mean in a), as the geometric mean over operators with its 95 % interval (t on the log
/// ratios). Operators without a completed run in both are left out; None below 1.
pub fn paired_ratio(a: &[&RunResult], b: &[&RunResult]) -> Option<(f64, f64, f64, usize)> {
    let ma = per_operator_means(a);
    let mb = per_operator_means(b);
    let logs: Vec<f64> = ma.iter().filter_map(|(o, x)| mb.iter().find(|(p, _)| p == o).map(|(_, y)| (y / x).ln())).collect();
    if logs.is_empty() {
        return None;
    }
    let (m, h) = mean_ci(&logs);
    Some((m.exp(), (m - h).exp(), (m + h).exp(), logs.len()))
}

/// The completed runs' task times in `runs`.
pub fn completed_times(runs: &[&RunResult]) -> Vec<f64> {
    runs.iter().filter(|r| r.summary.completed).map(|r| r.summary.t_task_s).collect()
}

/// Mean of `b` minus mean of `a` with its 95 % half-width by Welch's t (unequal variances,
/// Welch–Satterthwaite degrees of freedom, rounded down); None below two values in either.
pub fn welch_difference(a: &[f64], b: &[f64]) -> Option<(f64, f64)> {
    if a.len() < 2 || b.len() < 2 {
        return None;
    }
    let mv = |x: &[f64]| {
        let n = x.len() as f64;
        let m = x.iter().sum::<f64>() / n;
        (m, x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0), n)
    };
    let ((ma, va, na), (mb, vb, nb)) = (mv(a), mv(b));
    let (sa, sb) = (va / na, vb / nb);
    let se2 = sa + sb;
    if se2 == 0.0 {
        return Some((mb - ma, 0.0));
    }
    let df = se2 * se2 / (sa * sa / (na - 1.0) + sb * sb / (nb - 1.0));
    Some((mb - ma, t975(df.floor().max(1.0) as usize) * se2.sqrt()))
}

/// Whether two loops agree: the paired ratio's interval holds 1 and the difference's holds 0;
/// None with fewer than two operators in the ratio or no difference.
pub fn agree(ratio: Option<(f64, f64, f64, usize)>, diff: Option<(f64, f64)>) -> Option<bool> {
    match (ratio, diff) {
        (Some((_, lo, hi, n)), Some((d, h))) if n >= 2 => Some(lo <= 1.0 && 1.0 <= hi && d - h <= 0.0 && 0.0 <= d + h),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(op: u64, k: u64, t: f64) -> RunResult {
        RunResult {
            spec: RunSpec { condition: 0, operator: op, repeat: k },
            summary: TaskSummary {
                completed: t.is_finite(),
                t_task_s: t,
                mode_switches: 3,
                collisions: 0,
                min_obstacle_distance_m: 0.1,
                peak_force_n: 1.0,
                handover_s: 0.0,
                phase_s: [0.0; 4],
                feel: Default::default(),
                hand: Default::default(),
            },
            slips: Slips::default(),
            presses: [3, 2],
            gave_up: None,
            error: None,
        }
    }

    #[test]
    fn t_quantiles_and_intervals() {
        assert_eq!(t975(2), 4.303);
        assert_eq!(t975(1000), 1.96);
        let (m, h) = mean_ci(&[1.0, 2.0, 3.0]);
        assert_eq!(m, 2.0);
        assert!((h - 4.303 * (1.0f64 / 3.0).sqrt()).abs() < 1e-12);
        let (lo, hi) = wilson(15, 15);
        assert!(lo > 0.79 && lo < 0.81 && hi == 1.0, "{lo} {hi}");
    }

    #[test]
    fn cells_average_operators_not_runs() {
        // operator 0: 100, 110; operator 1: 200 and a failure
        let rs = [run(0, 0, 100.0), run(0, 1, 110.0), run(1, 0, 200.0), run(1, 1, f64::NAN)];
        let refs: Vec<&RunResult> = rs.iter().collect();
        let c = cell(&refs);
        assert_eq!((c.runs, c.completed), (4, 3));
        assert_eq!(c.t_mean, (105.0 + 200.0) / 2.0);
        assert!((c.t_sd_within - 50f64.sqrt()).abs() < 1e-9, "{}", c.t_sd_within);
    }

    #[test]
    fn ratios_pair_each_operator_with_itself() {
        let a = [run(0, 0, 100.0), run(1, 0, 200.0), run(2, 0, 50.0)];
        let b = [run(0, 0, 80.0), run(1, 0, 160.0), run(2, 0, 40.0)];
        let (r, lo, hi, n) = paired_ratio(&a.iter().collect::<Vec<_>>(), &b.iter().collect::<Vec<_>>()).unwrap();
        assert_eq!(n, 3);
        assert!((r - 0.8).abs() < 1e-12 && (lo - 0.8).abs() < 1e-9 && (hi - 0.8).abs() < 1e-9, "{r} {lo} {hi}");
    }

    #[test]
    fn welch_matches_a_worked_example() {
        // equal sizes and variances: df = 2n - 2, half-width t * sqrt(2 s^2 / n)
        let a = [1.0, 2.0, 3.0, 4.0];
        let b = [3.0, 4.0, 5.0, 6.0];
        let (d, h) = welch_difference(&a, &b).unwrap();
        assert_eq!(d, 2.0);
        let s2 = 5.0 / 3.0;
        assert!((h - t975(6) * (2.0 * s2 / 4.0f64).sqrt()).abs() < 1e-12, "{h}");
        // unequal variances: Welch-Satterthwaite df = 2.05, rounded down to 2
        let c = [10.0, 20.0, 30.0];
        let (d, h) = welch_difference(&a, &c).unwrap();
        assert_eq!(d, 17.5);
        let se2: f64 = (5.0 / 3.0) / 4.0 + 100.0 / 3.0;
        let df = se2 * se2 / ((5.0f64 / 12.0).powi(2) / 3.0 + (100.0f64 / 3.0).powi(2) / 2.0);
        assert_eq!(df.floor(), 2.0);
        assert!((h - t975(2) * se2.sqrt()).abs() < 1e-12, "{h}");
        assert_eq!(welch_difference(&[1.0], &b), None);
    }

    #[test]
    fn two_loops_agree_when_both_intervals_hold_no_difference() {
        assert_eq!(agree(Some((1.02, 0.94, 1.10, 3)), Some((2.4, 9.0))), Some(true));
        assert_eq!(agree(Some((1.2, 1.05, 1.4, 3)), Some((20.0, 30.0))), Some(false), "the ratio's interval misses 1");
        assert_eq!(agree(Some((1.02, 0.94, 1.10, 3)), Some((12.0, 9.0))), Some(false), "the difference's misses 0");
        assert_eq!(agree(Some((1.0, 1.0, 1.0, 1)), Some((0.0, 1.0))), None, "one operator");
        assert_eq!(agree(Some((1.0, 0.9, 1.1, 3)), None), None);
    }

    #[test]
    fn runs_in_parallel_and_in_order() {
        let specs = plan(2, 3, 2);
        assert_eq!(specs.len(), 12);
        let out = run_all(&specs, 2, |s| run(s.operator, s.repeat, 10.0 * (s.condition * 100 + s.operator as usize * 10 + s.repeat as usize) as f64), |_| {});
        for (s, r) in specs.iter().zip(&out) {
            assert_eq!(&r.spec.operator, &s.operator);
            assert_eq!(r.summary.t_task_s, 10.0 * (s.condition * 100 + s.operator as usize * 10 + s.repeat as usize) as f64);
        }
    }
}
