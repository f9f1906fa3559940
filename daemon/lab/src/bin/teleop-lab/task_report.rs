//! `teleopd task-report`: the paper's task with a population of simulated operators — every
//! case on every world, N operators × K runs each — as Markdown tables: task time with its
//! 95 % confidence interval, success, collisions, peak force, the paired ratios that separate
//! switching, mapping and force feedback, and (`--sensitivity`) S2/S1 over the unknowns. A
//! measurement, not a test.

use anyhow::{bail, Context, Result};
use robot_proxy::sim::world::World;
use std::fmt::Write as _;
use std::path::PathBuf;
use teleop_core::cases::Case;
use teleop_lab::evaluation::{self, cell, paired_ratio, wilson, RunResult, RunSpec};
use teleop_lab::stack::StackConfig;
use teleop_link::model::LinkParams;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// world files (default: config/worlds/{default,narrow,far,cabinet,hall}.toml)
    #[arg(long, value_delimiter = ',')]
    pub worlds: Vec<PathBuf>,
    /// cases (default: all seven names; S1 = C1 and S2 = C5 run once each, as S1 and S2)
    #[arg(long, value_delimiter = ',', value_parser = crate::parse_case)]
    pub cases: Vec<Case>,
    /// the real processes through `teleopd demo` (minutes per run) instead of the lockstep
    /// loop on simulated time (about a second per run)
    #[arg(long)]
    pub real: bool,
    /// per-run bound, s
    #[arg(long, default_value_t = 600.0)]
    pub seconds: f64,
    /// write the Markdown here (it is also printed)
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// also every run as a JSON line here (condition, operator, run, the task figures with
    /// the time per phase, the slips)
    #[arg(long)]
    pub runs_json: Option<PathBuf>,
    /// simulated operators drawn from the population (haptic-driver/operator/src/population.rs)
    #[arg(long, default_value_t = 3)]
    pub operators: u64,
    /// runs per operator (each with its own motor noise)
    #[arg(long, default_value_t = 5)]
    pub repeats: u64,
    /// the population's seed: the same seed gives the same operators and runs
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// threads for the lockstep runs (0: one per core); `--real` runs one at a time
    #[arg(long, default_value_t = 0)]
    pub jobs: usize,
    /// also S2 / S1 over the unknowns (x_max, neutral, gains, laser noise, d, decision time,
    /// world scale), on the first world
    #[arg(long)]
    pub sensitivity: bool,
    /// the passivity controller at the haptic port for every run: `tdpa` or `off`
    /// (default: `haptic.passivity.controller`)
    #[arg(long, value_parser = crate::parse_controller)]
    pub passivity: Option<haptic_driver::passivity::Controller>,
    /// the contact force for every run: `model` (the robot's surface against this tick's arm
    /// reference) or `measured` (default: `mapping.feedback.contact`)
    #[arg(long, value_parser = crate::parse_contact)]
    pub contact: Option<teleop_core::feedback::ContactSource>,
    /// the two stations apart, at each of these round trips (ms): the lockstep loop's link
    /// model, or with `--real` the demo's `--link zenoh` through the relay; every case and
    /// world at each
    #[arg(long, value_delimiter = ',')]
    pub rtt_ms: Vec<f64>,
    /// with `--rtt-ms`: the jitter each way, ± this share of the one-way delay
    #[arg(long, default_value_t = 0.1)]
    pub jitter: f64,
    /// with `--rtt-ms`: the share of samples (datagrams, with `--real`) lost each way
    #[arg(long, default_value_t = 0.01)]
    pub loss: f64,
    /// with `--rtt-ms`, on the lockstep loop (and a `--real` report's lockstep reference): each
    /// channel at the bridges' configured rate (`link.command_hz`, `feedback_hz`, `truth_hz`)
    /// times this share, never below `link.min_hz` / `min_truth_hz`, as a bridge paced to it
    /// sends (its summary's `pace_scale_p50`); without it every sample crosses at the proxy's
    /// rate
    #[arg(long)]
    pub pace: Option<f64>,
}

/// The paper's Table 3, simulated robot: T_task S1, S2 (s).
const PAPER_SIM_S: [f64; 2] = [82.5, 64.4];

fn default_worlds() -> Vec<PathBuf> {
    ["default", "narrow", "far", "cabinet", "hall"].iter().map(|w| PathBuf::from(format!("config/worlds/{w}.toml"))).collect()
}

/// One column of the evaluation: a case, possibly with a changed configuration or world.
#[derive(Clone)]
struct Condition {
    /// world name, case label, variant label
    world: String,
    case: Case,
    label: String,
    variant: String,
    stack: StackConfig,
    world_def: World,
    world_path: PathBuf,
    /// the link between the stations (ideal: one host), and its pacing on the lockstep loop
    link: LinkParams,
    pace: Option<f64>,
}

fn load_world(p: &PathBuf) -> Result<(String, World)> {
    let text = std::fs::read_to_string(p).with_context(|| format!("cannot read world {}", p.display()))?;
    let world = World::from_toml_str(&text).map_err(|e| anyhow::anyhow!("world {}: {e}", p.display()))?;
    Ok((p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(), world))
}

fn with_case(stack: &StackConfig, case: Case) -> StackConfig {
    let mut s = stack.clone();
    s.mapping.case = case.config();
    s
}

/// S1 with the constant mapping's base gain set to S2's k_v: the two systems at equal gains.
fn s1_at_k_v(stack: &StackConfig) -> StackConfig {
    let mut s = with_case(stack, Case::S1);
    s.mapping.constant_scale.base_gain = s.mapping.gains.k_v;
    s
}

const S1_KV: &str = "S1 at k_v";

/// (choice) Lockstep runs per operator behind a `--real` report's comparison.
const REFERENCE_REPEATS: u64 = 10;

fn run_lockstep(c: &Condition, spec: &RunSpec, seed: u64, seconds: f64) -> RunResult {
    let mut s = c.stack.clone();
    s.operator = evaluation::operator(&s.operator(), seed, spec.operator, spec.repeat);
    // each run its own losses and jitter, the same for every case (paired)
    let link = teleop_lab::lockstep::Link { params: c.link, seed: seed ^ (spec.operator << 32) ^ (spec.repeat << 16) ^ 0x5eed, pace: c.pace };
    match teleop_lab::lockstep::run_task_over(&s, c.world_def.clone(), seconds, link, |_| {}) {
        Ok(r) => RunResult { spec: *spec, summary: r.summary, slips: r.slips, presses: r.presses, gave_up: r.gave_up, error: None },
        Err(e) => failed(spec, e),
    }
}

/// A run that did not run, and why.
fn failed(spec: &RunSpec, e: String) -> RunResult {
    RunResult {
        spec: *spec,
        summary: teleop_lab::task::TaskMonitor::new(0.0).summary(),
        slips: Default::default(),
        presses: [0; 2],
        gave_up: None,
        error: Some(e),
    }
}

/// One run through the real processes: `teleopd demo` on a stack file with this run's operator.
fn run_real(c: &Condition, spec: &RunSpec, seed: u64, seconds: f64) -> RunResult {
    let fail = |e: String| failed(spec, e);
    let mut s = c.stack.clone();
    s.operator = evaluation::operator(&s.operator(), seed, spec.operator, spec.repeat);
    let tag = format!("{}-{}-{}-{}", std::process::id(), spec.condition, spec.operator, spec.repeat);
    let dir = std::env::temp_dir();
    let cfg = dir.join(format!("teleop-task-{tag}.toml"));
    let json = dir.join(format!("teleop-task-{tag}.json"));
    let text = match toml::to_string(&s) {
        Ok(t) => t,
        Err(e) => return fail(format!("cannot write the run's configuration: {e}")),
    };
    if let Err(e) = std::fs::write(&cfg, text) {
        return fail(format!("cannot write {}: {e}", cfg.display()));
    }
    let exe = match std::env::current_exe() {
        Ok(x) => x,
        Err(e) => return fail(e.to_string()),
    };
    let mut cmd = std::process::Command::new(exe);
    cmd.args(["demo", "--case", c.case.name(), "--seconds", &seconds.to_string(), "--no-view", "--summary-json"]).arg(&json);
    if c.link != LinkParams::IDEAL {
        let p = &c.link;
        cmd.args(["--link", "zenoh", "--rtt-ms", &(p.delay_ns as f64 * 2e-6).to_string(), "--jitter-ms", &(p.jitter_ns as f64 * 1e-6).to_string()]);
        cmd.args(["--loss", &p.loss.to_string()]);
    }
    let st = cmd.arg("--world").arg(&c.world_path).arg("--config").arg(&cfg).stdin(std::process::Stdio::null()).stderr(std::process::Stdio::null()).status();
    let _ = std::fs::remove_file(&cfg);
    let text = match std::fs::read_to_string(&json) {
        Ok(t) => t,
        Err(_) => return fail(format!("demo exited {st:?} without a summary")),
    };
    let _ = std::fs::remove_file(&json);
    let v: serde_json::Value = match serde_json::from_str(&text) {
        Ok(v) => v,
        Err(e) => return fail(e.to_string()),
    };
    match teleop_lab::study::TaskResult::from_summary(&v) {
        Ok(summary) => {
            let op = &v["operator"];
            let slips = serde_json::from_value(op["slips"].clone()).unwrap_or_default();
            let presses = [op["presses_first"].as_u64().unwrap_or(0), op["presses_second"].as_u64().unwrap_or(0)];
            RunResult { spec: *spec, summary, slips, presses, gave_up: op["gave_up"].as_str().map(String::from), error: None }
        }
        Err(e) => fail(format!("demo summary: {e}")),
    }
}

fn fmt_ci(m: f64, h: f64) -> String {
    if m.is_finite() && h.is_finite() {
        format!("{m:.1} ± {h:.1}")
    } else {
        fmt_num(m, 1)
    }
}

/// A figure with `decimals` decimals, "—" where there is none (one run has no SD; a cell without
/// a completed run has no phase times).
fn fmt_num(v: f64, decimals: usize) -> String {
    if v.is_finite() {
        format!("{v:.decimals$}")
    } else {
        "—".into()
    }
}

fn fmt_ratio(r: Option<(f64, f64, f64, usize)>) -> String {
    match r {
        Some((m, lo, hi, n)) if n >= 2 => format!("{m:.2} [{lo:.2}, {hi:.2}]"),
        Some((m, _, _, _)) => format!("{m:.2}"),
        None => "—".into(),
    }
}

/// The sensitivity rows: (label, what changes), each run for S1 and S2 on the first world.
fn sensitivity(stack: &StackConfig, world: &World) -> Vec<(String, StackConfig, World)> {
    let mut v: Vec<(String, StackConfig, World)> = Vec::new();
    let mut add = |label: &str, f: &dyn Fn(&mut StackConfig), w: World| {
        let mut s = stack.clone();
        f(&mut s);
        v.push((label.to_string(), s, w));
    };
    let w = world.clone();
    add("as configured", &|_| {}, w.clone());
    add("x_max, y_max = 0.10 m (SPEC §3's first default)", &|s| (s.mapping.switching.x_max, s.mapping.switching.y_max) = (0.10, 0.10), w.clone());
    add(
        "x_max, y_max × 0.7",
        &|s| (s.mapping.switching.x_max, s.mapping.switching.y_max) = (0.7 * s.mapping.switching.x_max, 0.7 * s.mapping.switching.y_max),
        w.clone(),
    );
    add("neutral point 1 cm nearer the operator", &|s| s.haptic.omni.neutral[0] -= 0.01, w.clone());
    add("S1's base gain = k_v", &|s| s.mapping.constant_scale.base_gain = s.mapping.gains.k_v, w.clone());
    add("laser noise σ = 0", &|s| s.robot.sim.laser_noise_std = 0.0, w.clone());
    add("laser noise σ = 3 cm", &|s| s.robot.sim.laser_noise_std = 0.03, w.clone());
    add("d does not see the target's table", &|s| s.robot.sim.d_sees_target_table = false, w.clone());
    add("decision time (KLM M) × 0.5", &|s| s.operator.mental_ms *= 0.5, w.clone());
    add("decision time (KLM M) × 2", &|s| s.operator.mental_ms *= 2.0, w.clone());
    add("world layout × 0.8", &|_| {}, world.scaled(0.8));
    add("world layout × 1.5", &|_| {}, world.scaled(1.5));
    v
}

pub fn run(mut args: Args) -> Result<i32> {
    let mut stack = StackConfig::load(args.config.as_deref(), None).map_err(|e| anyhow::anyhow!("{e}"))?;
    if let Some(c) = args.passivity {
        stack.haptic.passivity.controller = c;
    }
    if let Some(a) = args.contact {
        stack.mapping.feedback.contact = a;
    }
    if args.worlds.is_empty() {
        args.worlds = default_worlds();
    }
    if args.cases.is_empty() {
        args.cases = vec![Case::S1, Case::C2, Case::C3, Case::C4, Case::S2, Case::S3];
    }
    if !(args.seconds.is_finite() && args.seconds > 0.0) {
        bail!("--seconds must be positive");
    }
    if args.operators == 0 || args.repeats == 0 {
        bail!("--operators and --repeats must be at least 1");
    }
    if args.real && args.sensitivity {
        bail!("--sensitivity runs on the lockstep loop only (it is hundreds of runs)");
    }
    let jobs = if args.real {
        1
    } else if args.jobs > 0 {
        args.jobs
    } else {
        std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
    };

    if let Some(s) = args.pace {
        if !(s.is_finite() && s > 0.0 && s <= 1.0) {
            bail!("--pace must be a share of the configured rates within (0, 1] (got {s})");
        }
        if args.rtt_ms.is_empty() {
            bail!("--pace paces a link: give --rtt-ms");
        }
    }
    let links: Vec<(String, LinkParams)> = if args.rtt_ms.is_empty() {
        vec![(String::new(), LinkParams::IDEAL)]
    } else {
        let mut v = Vec::new();
        for &rtt in &args.rtt_ms {
            let p = LinkParams::from_rtt_ms(rtt, rtt * 0.5 * args.jitter, args.loss).map_err(|e| anyhow::anyhow!("--rtt-ms/--jitter/--loss: {e}"))?;
            v.push((format!(" @ {rtt} ms"), p));
        }
        v
    };
    let mut conds: Vec<Condition> = Vec::new();
    let mut first_world = None;
    for (p, (at, link)) in args.worlds.iter().flat_map(|w| links.iter().map(move |l| (w, l))) {
        let (world_name, world) = load_world(p)?;
        let name = format!("{world_name}{at}");
        let link = *link;
        let pace = args.pace.filter(|_| link != LinkParams::IDEAL);
        first_world.get_or_insert((world_name.clone(), world.clone(), p.clone()));
        for &case in &args.cases {
            conds.push(Condition {
                world: name.clone(),
                case,
                label: case.system().label(),
                variant: String::new(),
                stack: with_case(&stack, case),
                world_def: world.clone(),
                world_path: p.clone(),
                link,
                pace,
            });
            if case.c_name() == Case::C1 {
                conds.push(Condition {
                    world: name.clone(),
                    case,
                    label: S1_KV.into(),
                    variant: String::new(),
                    stack: s1_at_k_v(&stack),
                    world_def: world.clone(),
                    world_path: p.clone(),
                    link,
                    pace,
                });
            }
        }
    }
    let main_conds = conds.len();
    if args.sensitivity {
        let (name, world, path) = first_world.clone().expect("a world");
        for (label, s, w) in sensitivity(&stack, &world) {
            for case in [Case::S1, Case::S2] {
                conds.push(Condition {
                    world: name.clone(),
                    case,
                    label: case.name().into(),
                    variant: label.clone(),
                    stack: with_case(&s, case),
                    world_def: w.clone(),
                    world_path: path.clone(),
                    link: LinkParams::IDEAL,
                    pace: None,
                });
            }
        }
    }
    let specs = evaluation::plan(conds.len(), args.operators, args.repeats);
    eprintln!("task-report: {} runs ({} conditions × {} operators × {} runs) on {jobs} thread(s)", specs.len(), conds.len(), args.operators, args.repeats);
    let t0 = std::time::Instant::now();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let results = evaluation::run_all(
        &specs,
        jobs,
        |spec| {
            let c = &conds[spec.condition];
            if args.real {
                run_real(c, spec, args.seed, args.seconds)
            } else {
                run_lockstep(c, spec, args.seed, args.seconds)
            }
        },
        |r| {
            let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            let c = &conds[r.spec.condition];
            if n.is_multiple_of(20) || args.real || !r.summary.completed {
                let p = r.summary.phase_s;
                let what = if r.summary.completed {
                    format!("{:.1} s (phases {:.1} / {:.1} / {:.1} / {:.1} s)", r.summary.t_task_s, p[0], p[1], p[2], p[3])
                } else {
                    r.gave_up.clone().or(r.error.clone()).unwrap_or_else(|| "not completed".into())
                };
                eprintln!("[{n}/{}] {} {} {} operator {} run {}: {what}", specs.len(), c.world, c.label, c.variant, r.spec.operator, r.spec.repeat);
            }
        },
    );
    let took = t0.elapsed().as_secs_f64();
    // the real runs' reference: the same operators on the lockstep loop, with enough runs each
    // that its own interval is narrow (seconds per run)
    let lockstep_repeats = args.repeats.max(REFERENCE_REPEATS);
    let reference = if args.real {
        let specs = evaluation::plan(main_conds, args.operators, lockstep_repeats);
        let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
        eprintln!("task-report: the lockstep reference, {} runs", specs.len());
        evaluation::run_all(&specs, cores, |spec| run_lockstep(&conds[spec.condition], spec, args.seed, args.seconds), |_| {})
    } else {
        Vec::new()
    };
    if let Some(p) = &args.runs_json {
        let mut lines = String::new();
        for (r, real) in results.iter().map(|r| (r, args.real)).chain(reference.iter().map(|r| (r, false))) {
            let c = &conds[r.spec.condition];
            let v = serde_json::json!({
                "world": c.world, "case": c.label, "variant": c.variant, "operator": r.spec.operator, "run": r.spec.repeat,
                "real": real, "task": r.summary.to_json(), "slips": r.slips, "presses": r.presses,
                "gave_up": r.gave_up, "error": r.error,
            });
            writeln!(lines, "{v}")?;
        }
        std::fs::write(p, lines).with_context(|| format!("cannot write {}", p.display()))?;
    }
    let of = |k: usize| -> Vec<&RunResult> { results.iter().filter(|r| r.spec.condition == k).collect() };
    let find = |world: &str, label: &str, variant: &str| conds.iter().position(|c| c.world == world && c.label == label && c.variant == variant);

    let mut md = String::new();
    let how = if args.real {
        "the three real processes (`teleopd demo`), real time, one run at a time"
    } else {
        "the lockstep loop on simulated time (`teleop_lab::lockstep`)"
    };
    writeln!(
        md,
        "{} operators × {} runs per cell, population seed {}, bound {:.0} s per run, {how}; {} runs in {:.0} s.",
        args.operators,
        args.repeats,
        args.seed,
        args.seconds,
        specs.len(),
        took
    )?;
    writeln!(md, "T_task: mean over operators of each operator's mean over its completed runs, ± the 95 % CI over operators (t, N − 1 df); within: the SD of one operator's runs.")?;
    if let Some(scale) = args.pace {
        let hz = teleop_lab::lockstep::Link { pace: Some(scale), ..teleop_lab::lockstep::Link::IDEAL }.periods_ns().map(|p| 1e9 / p as f64);
        writeln!(
            md,
            "The lockstep link paced to {scale} of the bridges' rates: commands {:.0} Hz, feedback {:.0} Hz, truth {:.0} Hz (`--pace`; a round trip of 0 without loss is one host, not paced).",
            hz[0], hz[1], hz[2]
        )?;
    }
    writeln!(md)?;
    writeln!(md, "| world | case | T_task (s) | within SD (s) | completed | collisions (runs) | peak \\|F_e\\| (N) | mode switches | slips: forgotten / double / repositions / replans | hand: suspected / refuted / gone |")?;
    writeln!(md, "|---|---|---|---|---|---|---|---|---|---|")?;
    let mut reasons: Vec<String> = Vec::new();
    for (k, c) in conds.iter().enumerate().take(main_conds) {
        let st = cell(&of(k));
        let (lo, hi) = wilson(st.completed, st.runs);
        writeln!(
            md,
            "| {} | {} | {} | {} | {}/{} [{:.0}–{:.0} %] | {} ({}) | {} | {} | {} / {} / {} / {} | {} / {} / {} |",
            c.world,
            c.label,
            fmt_ci(st.t_mean, st.t_ci),
            fmt_num(st.t_sd_within, 1),
            st.completed,
            st.runs,
            100.0 * lo,
            100.0 * hi,
            st.collisions,
            st.runs_with_collision,
            fmt_num(st.peak_force_mean, 2),
            fmt_num(st.switches_mean, 1),
            st.slips.forgotten_modes,
            st.slips.double_presses,
            st.slips.repositions,
            st.slips.replans,
            st.hand[0],
            st.hand[1],
            st.hand[2]
        )?;
        for r in st.reasons {
            let line = format!("{} {}: {r}", c.world, c.label);
            if !reasons.contains(&line) {
                reasons.push(line);
            }
        }
    }
    if !reasons.is_empty() {
        writeln!(md)?;
        writeln!(md, "Runs that ended without the task done, and why:")?;
        writeln!(md)?;
        for r in &reasons {
            writeln!(md, "- {r}")?;
        }
    }
    writeln!(md)?;
    writeln!(
        md,
        "The feel of contact, cases with force feedback (contact: {}; passivity controller: {}): over every stretch with ξ_h > 0.5, the share of contact time whose rendered force rings (a 1 s window with 6 or more half-cycles of ≥ 0.5 N in 3–15 Hz, `haptic_driver::feel`), the share at |F| ≥ 3 N, and the passivity observer's worst energy at the haptic port (below 0: the contact channel gave the hand energy it never took); mean over operators ± 95 % CI.",
        match stack.mapping.feedback.contact {
            teleop_core::feedback::ContactSource::Model => "model-mediated",
            teleop_core::feedback::ContactSource::Measured => "measured",
        },
        match stack.haptic.passivity.controller {
            haptic_driver::passivity::Controller::Tdpa => "TDPA",
            haptic_driver::passivity::Controller::Off => "off",
        }
    )?;
    writeln!(md)?;
    writeln!(md, "| world | case | contact (s per run) | ringing (% of contact) | \\|F\\| ≥ 3 N (% of contact) | worst port energy (mJ) | time per phase: to table / grasp / to place / release (s) |")?;
    writeln!(md, "|---|---|---|---|---|---|---|")?;
    for (k, c) in conds.iter().enumerate().take(main_conds) {
        if !c.stack.mapping.case.force_feedback {
            continue;
        }
        let runs = of(k);
        let st = cell(&runs);
        let n = runs.len().max(1) as f64;
        let contact = runs.iter().map(|r| r.summary.feel.contact_s).sum::<f64>() / n;
        let pct = |(m, h): (f64, f64)| fmt_ci(100.0 * m, 100.0 * h);
        let done: Vec<_> = runs.iter().filter(|r| r.summary.completed).collect();
        let phase = |i: usize| fmt_num(done.iter().map(|r| r.summary.phase_s[i]).sum::<f64>() / done.len() as f64, 1);
        writeln!(
            md,
            "| {} | {} | {contact:.1} | {} | {} | {} | {} / {} / {} / {} |",
            c.world,
            c.label,
            pct(st.ringing),
            pct(st.strong),
            fmt_ci(st.worst_energy_mj.0, st.worst_energy_mj.1),
            phase(0),
            phase(1),
            phase(2),
            phase(3)
        )?;
    }
    writeln!(md)?;
    writeln!(md, "Paired ratios (each operator against itself, geometric mean over operators [95 % CI]): S2 against the baseline at its own and at equal gains, and S2 against each case that differs from it in one thing.")?;
    writeln!(md)?;
    writeln!(md, "| world | S2 / S1 | S2 / S1 at k_v | switching: S2 / C3 | mapping: S2 / C4 | force feedback: S2 / C2 |")?;
    writeln!(md, "|---|---|---|---|---|---|")?;
    // each world at each round trip, in the order run
    let mut worlds: Vec<String> = Vec::new();
    for c in conds.iter().take(main_conds) {
        if !worlds.contains(&c.world) {
            worlds.push(c.world.clone());
        }
    }
    let s2 = Case::S2.system().label();
    for w in &worlds {
        let ratio = |label: &str| match (find(w, label, ""), find(w, &s2, "")) {
            (Some(a), Some(b)) => fmt_ratio(paired_ratio(&of(a), &of(b))),
            _ => "—".into(),
        };
        writeln!(
            md,
            "| {w} | {} | {} | {} | {} | {} |",
            ratio(&Case::S1.system().label()),
            ratio(S1_KV),
            ratio(&Case::C3.system().label()),
            ratio(&Case::C4.system().label()),
            ratio(&Case::C2.system().label())
        )?;
    }
    if args.cases.contains(&Case::S3) {
        writeln!(md)?;
        writeln!(md, "Case S3 (reach-aware switching, beyond the paper) against S2 and S1, paired by operator; the time per completed run in the hand-over band (0.05 < ξ_v < 0.95), mean ± 95 % CI over operators:")?;
        writeln!(md)?;
        writeln!(md, "| world | T_task S3 (s) | S3 / S2 | S3 / S1 at k_v | S3 / S1 | hand-over band S2 (s) | hand-over band S3 (s) | collisions S2, S3 | peak \\|F_e\\| S2, S3 (N) |")?;
        writeln!(md, "|---|---|---|---|---|---|---|---|---|")?;
        let s3 = Case::S3.label();
        for w in &worlds {
            let pair = |a: &str, b: &str| match (find(w, a, ""), find(w, b, "")) {
                (Some(a), Some(b)) => fmt_ratio(paired_ratio(&of(a), &of(b))),
                _ => "—".into(),
            };
            let stat = |label: &str| find(w, label, "").map(|k| cell(&of(k)));
            let (Some(c2), Some(c3)) = (stat(&s2), stat(&s3)) else { continue };
            writeln!(
                md,
                "| {w} | {} | {} | {} | {} | {} | {} | {}, {} | {}, {} |",
                fmt_ci(c3.t_mean, c3.t_ci),
                pair(&s2, &s3),
                pair(S1_KV, &s3),
                pair(&Case::S1.system().label(), &s3),
                fmt_ci(c2.handover_mean, c2.handover_ci),
                fmt_ci(c3.handover_mean, c3.handover_ci),
                c2.collisions,
                c3.collisions,
                fmt_num(c2.peak_force_mean, 2),
                fmt_num(c3.peak_force_mean, 2)
            )?;
        }
    }
    if args.real {
        writeln!(md)?;
        writeln!(md, "The real processes against the lockstep loop, the same operators ({lockstep_repeats} lockstep runs each): T_task mean ± 95 % CI over operators; real / lockstep paired by operator [95 % CI]; real − lockstep over runs (Welch) [95 % CI]. They agree when both intervals hold 1 and 0.")?;
        writeln!(md)?;
        writeln!(md, "| world | case | real T_task (s) | completed | lockstep T_task (s) | completed | real / lockstep | real − lockstep (s) | agree |")?;
        writeln!(md, "|---|---|---|---|---|---|---|---|---|")?;
        for (k, c) in conds.iter().enumerate().take(main_conds) {
            let real = of(k);
            let lock: Vec<&RunResult> = reference.iter().filter(|r| r.spec.condition == k).collect();
            let (cr, cl) = (cell(&real), cell(&lock));
            let ratio = paired_ratio(&lock, &real);
            let diff = evaluation::welch_difference(&evaluation::completed_times(&lock), &evaluation::completed_times(&real));
            let agree = match evaluation::agree(ratio, diff) {
                Some(true) => "yes",
                Some(false) => "no",
                None => "too few runs",
            };
            let diff = diff.map_or("—".into(), |(d, h)| format!("{d:+.1} [{:+.1}, {:+.1}]", d - h, d + h));
            writeln!(
                md,
                "| {} | {} | {} | {}/{} | {} | {}/{} | {} | {diff} | {agree} |",
                c.world,
                c.label,
                fmt_ci(cr.t_mean, cr.t_ci),
                cr.completed,
                cr.runs,
                fmt_ci(cl.t_mean, cl.t_ci),
                cl.completed,
                cl.runs,
                fmt_ratio(ratio)
            )?;
        }
    }
    writeln!(md)?;
    writeln!(md, "| | T_task S1 (s) | T_task S2 (s) | S2 / S1 |")?;
    writeln!(md, "|---|---|---|---|")?;
    writeln!(
        md,
        "| paper, Table 3 (simulated robot, 3 operators × 5 runs) | {:.1} | {:.1} | {:.2} |",
        PAPER_SIM_S[0],
        PAPER_SIM_S[1],
        PAPER_SIM_S[1] / PAPER_SIM_S[0]
    )?;
    for w in &worlds {
        if let (Some(a), Some(b)) = (find(w, &Case::S1.system().label(), ""), find(w, &s2, "")) {
            let (ca, cb) = (cell(&of(a)), cell(&of(b)));
            writeln!(
                md,
                "| ours, {w} world | {} | {} | {} |",
                fmt_ci(ca.t_mean, ca.t_ci),
                fmt_ci(cb.t_mean, cb.t_ci),
                fmt_ratio(paired_ratio(&of(a), &of(b)))
            )?;
        }
    }
    if args.sensitivity {
        let (name, _, _) = first_world.expect("a world");
        writeln!(md)?;
        writeln!(md, "Sensitivity of S2 / S1 on the {name} world (the same operators and runs in every row):")?;
        writeln!(md)?;
        writeln!(md, "| change | T_task S1 (s) | T_task S2 (s) | S2 / S1 | completed S1, S2 |")?;
        writeln!(md, "|---|---|---|---|---|")?;
        let mut k = main_conds;
        while k + 1 < conds.len() {
            let (a, b) = (of(k), of(k + 1));
            let (ca, cb) = (cell(&a), cell(&b));
            writeln!(
                md,
                "| {} | {} | {} | {} | {}/{}, {}/{} |",
                conds[k].variant,
                fmt_ci(ca.t_mean, ca.t_ci),
                fmt_ci(cb.t_mean, cb.t_ci),
                fmt_ratio(paired_ratio(&a, &b)),
                ca.completed,
                ca.runs,
                cb.completed,
                cb.runs
            )?;
            k += 2;
        }
    }
    print!("{md}");
    if let Some(p) = &args.out {
        std::fs::write(p, &md).with_context(|| format!("cannot write {}", p.display()))?;
    }
    Ok(0)
}
