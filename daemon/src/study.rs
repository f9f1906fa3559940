//! The user study with people (SPEC §6, issue 7): one [`Trial`] per run of the task, its CSV
//! form, the per-participant trial order, the interactive session that prompts for the NASA-TLX
//! ratings after each run, the per-case report like the paper's Table 3 and the boxplots like
//! its Fig. 16. Pure: the caller owns the processes, the terminal and the files (the boxplots
//! write SVG files, like [`crate::plot`]).
//!
//! Case names: a trial records the case as it was asked for (S1 or C1, S2 or C5); the report
//! groups by configuration, i.e. by the C name ([`Case::c_name`]), and labels "C1 (S1)", "C5 (S2)".

use std::collections::HashMap;
use std::fmt::Write as _;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::prelude::*;

use crate::cases::Case;
use crate::tlx::{self, SCALES};

/// The six NASA-TLX scales I1..I6, in order.
pub const SCALE_NAMES: [&str; SCALES] =
    ["mental demand", "physical demand", "temporal demand", "performance", "effort", "frustration"];

/// The CSV's first line; the columns in this order.
pub const CSV_HEADER: &str =
    "participant,trial,case,world,t_task_s,success,collisions,mode_switches,i1,i2,i3,i4,i5,i6,p_o,started_utc";

/// The paper's averaged results (Table 3), shown beside ours for reference: `[S1, S2]`.
pub const PAPER_T_TASK_SIM_S: [f64; 2] = [82.5, 64.4];
pub const PAPER_T_TASK_REAL_S: [f64; 2] = [75.6, 56.3];
pub const PAPER_P_O_SIM: [f64; 2] = [80.7, 60.2];
pub const PAPER_P_O_REAL: [f64; 2] = [83.3, 62.5];

/// What one run of the task reports: the `"task"` object of `teleopd demo --summary-json`
/// (NaN where a figure is missing or the task did not complete).
pub use crate::task::TaskSummary as TaskResult;

impl TaskResult {
    /// Reads `summary["task"]`. Numbers may be `null` (JSON has no NaN) except `t_task_s` of a
    /// completed task, which must be a finite number ≥ 0; a not-completed task's time is NaN
    /// whatever the summary says (it is the time bound, not a task time).
    pub fn from_summary(summary: &serde_json::Value) -> Result<TaskResult, String> {
        let task = summary.get("task").filter(|t| t.is_object()).ok_or("the summary has no `task` object")?;
        let completed =
            task.get("completed").and_then(|v| v.as_bool()).ok_or("`task.completed` must be true or false")?;
        let count = |k: &str| {
            task.get(k).and_then(|v| v.as_u64()).ok_or_else(|| format!("`task.{k}` must be a whole number ≥ 0"))
        };
        let number = |k: &str| match task.get(k) {
            None | Some(serde_json::Value::Null) => Ok(f64::NAN),
            Some(v) => v.as_f64().ok_or_else(|| format!("`task.{k}` must be a number or null")),
        };
        let t = number("t_task_s")?;
        if completed && !(t.is_finite() && t >= 0.0) {
            return Err(format!("`task.t_task_s` of a completed task must be a number ≥ 0 (got {t})"));
        }
        Ok(TaskResult {
            completed,
            t_task_s: if completed { t } else { f64::NAN },
            mode_switches: count("mode_switches")?,
            collisions: count("collisions")?,
            min_obstacle_distance_m: number("min_obstacle_distance_m")?,
            peak_force_n: number("peak_force_n")?,
        })
    }
}

/// One trial of one participant: a run of the task and the ratings given after it.
#[derive(Debug, Clone, PartialEq)]
pub struct Trial {
    /// non-empty, no comma, quote, line break or surrounding white space
    pub participant: String,
    /// position in the participant's trial order, from 1
    pub trial: u32,
    /// as asked for (S1 stays S1); printed by [`Case::name`]
    pub case: Case,
    /// the world file as given, or `default` for the built-in world; no comma
    pub world: String,
    /// finite ≥ 0 when `success`, NaN otherwise
    pub t_task_s: f64,
    /// the task completed
    pub success: bool,
    pub collisions: u64,
    pub mode_switches: u64,
    /// NASA-TLX I1..I6, each 0..100 in steps of 5
    pub ratings: [f64; SCALES],
    /// Eq. (16), the mean of the six ratings
    pub p_o: f64,
    /// when the run started, RFC 3339 UTC to the second (`2024-05-01T09:30:00Z`)
    pub started_utc: String,
}

impl Trial {
    /// A validated trial with P_o computed (Eq. 16).
    pub fn new(
        participant: &str,
        trial: u32,
        case: Case,
        world: &str,
        task: &TaskResult,
        ratings: [f64; SCALES],
        started_utc: &str,
    ) -> Result<Trial, String> {
        let field = |k: &str, r: Result<(), String>| r.map_err(|e| format!("{k}: {e}"));
        field("participant", check_participant(participant))?;
        field("world", check_world(world))?;
        field("started_utc", parse_rfc3339_utc(started_utc).map(|_| ()))?;
        if trial == 0 {
            return Err("trial: the index counts from 1".into());
        }
        for (i, r) in ratings.iter().enumerate() {
            field(&format!("I{}", i + 1), check_rating(*r))?;
        }
        let t_task_s = if task.completed { task.t_task_s } else { f64::NAN };
        field("t_task_s", check_t_task(t_task_s, task.completed))?;
        Ok(Trial {
            participant: participant.to_string(),
            trial,
            case,
            world: world.to_string(),
            t_task_s,
            success: task.completed,
            collisions: task.collisions,
            mode_switches: task.mode_switches,
            ratings,
            p_o: tlx::p_o(&ratings)?,
            started_utc: started_utc.to_string(),
        })
    }

    /// The trial's CSV row in [`CSV_HEADER`]'s order, without a line break. Numbers are
    /// written in Rust's shortest round-trip form, so reading gives back the same values; a
    /// missing task time is `NaN`.
    pub fn to_csv_line(&self) -> String {
        let mut s = format!(
            "{},{},{},{},{},{},{},{}",
            self.participant,
            self.trial,
            self.case.name(),
            self.world,
            self.t_task_s,
            self.success,
            self.collisions,
            self.mode_switches
        );
        for r in &self.ratings {
            let _ = write!(s, ",{r}");
        }
        let _ = write!(s, ",{},{}", self.p_o, self.started_utc);
        s
    }
}

/// Participant ids go unquoted into the CSV and are compared byte for byte.
pub fn check_participant(p: &str) -> Result<(), String> {
    if p.trim().is_empty() {
        return Err("the participant id must not be empty".into());
    }
    if p.trim() != p {
        return Err(format!("the participant id `{p}` must not start or end with white space"));
    }
    if p.contains([',', '"']) || p.chars().any(char::is_control) {
        return Err(format!("the participant id `{}` must not contain a comma, a quote or a control character", p.escape_debug()));
    }
    Ok(())
}

/// World names go unquoted into the CSV.
pub fn check_world(w: &str) -> Result<(), String> {
    if w.is_empty() {
        return Err("the world must not be empty".into());
    }
    if w.contains([',', '"']) || w.chars().any(char::is_control) {
        return Err(format!("the world `{}` must not contain a comma, a quote or a control character", w.escape_debug()));
    }
    Ok(())
}

/// The rule of [`tlx::p_o`] for one rating: finite, within 0..100, a multiple of 5 (to 1e-9).
fn check_rating(r: f64) -> Result<(), String> {
    crate::tlx::check_rating(r).map_err(|e| match e {
        crate::tlx::BadRating::NonFinite => format!("{r} is not a finite number"),
        crate::tlx::BadRating::OutOfRange => format!("{r} is outside 0..100"),
        crate::tlx::BadRating::NotAStep => format!("{r} is not a multiple of 5"),
    })
}

fn check_t_task(t: f64, success: bool) -> Result<(), String> {
    match (success, t.is_nan()) {
        (true, _) if !(t.is_finite() && t >= 0.0) => {
            Err(format!("a successful trial needs a finite task time ≥ 0 (got {t})"))
        }
        (false, false) => Err(format!("an unsuccessful trial has no task time: write NaN (got {t})")),
        _ => Ok(()),
    }
}

/// One rating typed at the prompt for scale index `scale` (0 = I1 … 5 = I6): a number,
/// surrounding white space ignored, 0..100 in steps of 5.
pub fn parse_rating(s: &str, scale: usize) -> Result<f64, String> {
    let name = SCALE_NAMES.get(scale).ok_or_else(|| format!("there is no NASA-TLX scale with index {scale} (0..5)"))?;
    let t = s.trim();
    let bad = || {
        let got = if t.is_empty() { "nothing".to_string() } else { t.to_string() };
        format!("I{} ({name}) must be 0..100 in steps of 5 (got {got})", scale + 1)
    };
    // "inf" and "nan" parse as f64 but are no ratings; check_rating refuses them
    let r: f64 = t.parse().map_err(|_| bad())?;
    check_rating(r).map_err(|_| bad())?;
    Ok(r)
}

/// Parses a file written with [`CSV_HEADER`] and [`Trial::to_csv_line`]: the header first, then
/// one trial per line; blank lines are skipped. Every value is validated as [`Trial::new`]
/// does, P_o is recomputed and a stored P_o that differs by more than 1e-9 is refused, and a
/// participant may have each trial index once. Errors name the line (from 1) and the column.
pub fn parse_csv(text: &str) -> Result<Vec<Trial>, String> {
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim_end_matches('\r')));
    let header = lines.by_ref().find(|(_, l)| !l.trim().is_empty());
    match header {
        None => return Err(format!("the file is empty: expected the header `{CSV_HEADER}`")),
        Some((n, h)) if h.trim_start_matches('\u{feff}') != CSV_HEADER => {
            return Err(format!("line {n}: expected the header `{CSV_HEADER}` (got `{h}`)"));
        }
        Some(_) => {}
    }
    let columns: Vec<&str> = CSV_HEADER.split(',').collect();
    let mut seen: HashMap<(String, u32), usize> = HashMap::new();
    let mut out = Vec::new();
    for (n, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let cells: Vec<&str> = line.split(',').collect();
        if cells.len() != columns.len() {
            return Err(format!("line {n}: expected {} columns, got {}", columns.len(), cells.len()));
        }
        let at = |c: usize, e: String| format!("line {n}, column `{}`: {e}", columns[c]);
        let whole = |c: usize| -> Result<u64, String> {
            cells[c].parse::<u64>().map_err(|_| at(c, format!("`{}` is not a whole number ≥ 0", cells[c])))
        };
        let number = |c: usize| -> Result<f64, String> {
            cells[c].parse::<f64>().map_err(|_| at(c, format!("`{}` is not a number", cells[c])))
        };
        let participant = cells[0];
        check_participant(participant).map_err(|e| at(0, e))?;
        let trial = cells[1]
            .parse::<u32>()
            .ok()
            .filter(|&t| t >= 1)
            .ok_or_else(|| at(1, format!("`{}` is not a trial index (a whole number from 1)", cells[1])))?;
        let case: Case = cells[2].parse().map_err(|e| at(2, e))?;
        let world = cells[3];
        check_world(world).map_err(|e| at(3, e))?;
        let t_task_s = number(4)?;
        let success = match cells[5] {
            "true" => true,
            "false" => false,
            other => return Err(at(5, format!("`{other}` is neither true nor false"))),
        };
        check_t_task(t_task_s, success).map_err(|e| at(4, e))?;
        let collisions = whole(6)?;
        let mode_switches = whole(7)?;
        let mut ratings = [0.0; SCALES];
        for (i, r) in ratings.iter_mut().enumerate() {
            *r = number(8 + i)?;
            check_rating(*r).map_err(|e| at(8 + i, e))?;
        }
        let p_o = tlx::p_o(&ratings).map_err(|e| format!("line {n}: {e}"))?;
        let stored = number(14)?;
        let agrees = (stored - p_o).abs() <= 1e-9; // false for a stored NaN
        if !agrees {
            return Err(at(14, format!("{stored} disagrees with the mean of i1..i6 ({p_o})")));
        }
        parse_rfc3339_utc(cells[15]).map_err(|e| at(15, e))?;
        if let Some(first) = seen.insert((participant.to_string(), trial), n) {
            return Err(at(1, format!("participant `{participant}` has trial {trial} already (line {first})")));
        }
        out.push(Trial {
            participant: participant.to_string(),
            trial,
            case,
            world: world.to_string(),
            t_task_s,
            success,
            collisions,
            mode_switches,
            ratings,
            p_o,
            started_utc: cells[15].to_string(),
        });
    }
    Ok(out)
}

// ---------------------------------------------------------------------------------------------
// Time stamps without a date crate: the proleptic Gregorian calendar (H. Hinnant's algorithms).

fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

fn days_from_civil(y: i64, m: u32, d: u32) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y.rem_euclid(400);
    let mp = i64::from(if m > 2 { m - 3 } else { m + 9 });
    let doy = (153 * mp + 2) / 5 + i64::from(d) - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Seconds since the Unix epoch as RFC 3339 UTC to the second, e.g. `2023-11-14T22:13:20Z`.
pub fn utc_rfc3339(unix_s: i64) -> String {
    let (y, mo, d) = civil_from_days(unix_s.div_euclid(86_400));
    let s = unix_s.rem_euclid(86_400);
    format!("{y:04}-{mo:02}-{d:02}T{:02}:{:02}:{:02}Z", s / 3600, s / 60 % 60, s % 60)
}

/// The inverse of [`utc_rfc3339`]: exactly `YYYY-MM-DDTHH:MM:SSZ` naming a real instant
/// (no 30 February, no leap second); returns seconds since the Unix epoch.
pub fn parse_rfc3339_utc(s: &str) -> Result<i64, String> {
    let bad = || format!("`{s}` is not an RFC 3339 UTC time to the second (like 2024-05-01T09:30:00Z)");
    let b = s.as_bytes();
    let shape_ok = b.len() == 20
        && b.iter().enumerate().all(|(i, c)| match i {
            4 | 7 => *c == b'-',
            10 => *c == b'T',
            13 | 16 => *c == b':',
            19 => *c == b'Z',
            _ => c.is_ascii_digit(),
        });
    if !shape_ok {
        return Err(bad());
    }
    let num = |r: std::ops::Range<usize>| s[r].parse::<i64>().map_err(|_| bad());
    let (y, mo, d, h, mi, se) = (num(0..4)?, num(5..7)?, num(8..10)?, num(11..13)?, num(14..16)?, num(17..19)?);
    if !(1..=12).contains(&mo) || !(1..=31).contains(&d) || h > 23 || mi > 59 || se > 59 {
        return Err(bad());
    }
    let t = days_from_civil(y, mo as u32, d as u32) * 86_400 + h * 3600 + mi * 60 + se;
    // a day past the month's end comes back as another date
    if utc_rfc3339(t) != s {
        return Err(bad());
    }
    Ok(t)
}

// ---------------------------------------------------------------------------------------------
// Trial order

/// FNV-1a, 64 bit: a stable hash of the participant id (std's hasher may change between
/// releases, which would change the orders).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ u64::from(*b)).wrapping_mul(0x0000_0100_0000_01b3))
}

/// splitmix64 (Steele, Lea, Flood 2014; Vigna's reference constants).
#[derive(Debug, Clone)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (n ≥ 1) by the multiply-high map; its bias, below n/2⁶⁴, is
    /// irrelevant for ordering a few dozen trials.
    pub fn below(&mut self, n: usize) -> usize {
        ((u128::from(self.next_u64()) * n as u128) >> 64) as usize
    }
}

/// The trials of one participant: every (case, world) pair `repeats` times, unshuffled as
/// `repeats` blocks of cases × worlds (case-major). With `randomise`, the whole list is
/// Fisher–Yates shuffled by [`SplitMix64`] seeded with `seed ^ fnv1a64(participant)`: each
/// participant gets an order of their own, and the same (participant, seed) gives it again,
/// so a session can be resumed. (choice) The paper randomised the order without saying how;
/// a full shuffle (not one block per repeat) is the plainest reading.
pub fn trial_order(
    participant: &str,
    cases: &[Case],
    worlds: &[String],
    repeats: u32,
    randomise: bool,
    seed: u64,
) -> Vec<(Case, String)> {
    let mut order = Vec::with_capacity(cases.len() * worlds.len() * repeats as usize);
    for _ in 0..repeats {
        for c in cases {
            for w in worlds {
                order.push((*c, w.clone()));
            }
        }
    }
    if randomise {
        let mut rng = SplitMix64(seed ^ fnv1a64(participant.as_bytes()));
        for i in (1..order.len()).rev() {
            order.swap(i, rng.below(i + 1));
        }
    }
    order
}

// ---------------------------------------------------------------------------------------------
// The interactive session

/// How the CSV file must be prepared before a session appends to it.
#[derive(Debug, Clone, PartialEq)]
pub struct CsvPlan {
    /// the trials already in the file
    pub existing: Vec<Trial>,
    /// the file is absent or blank: write [`CSV_HEADER`] first
    pub write_header: bool,
    /// the file does not end with a line break: write one first, so no row is glued to the last
    pub needs_newline: bool,
}

/// Checks an existing CSV (`None`: no file yet) before appending: its header and every row must
/// parse, so a session never adds to a file the report could not read.
pub fn plan_csv(existing: Option<&str>) -> Result<CsvPlan, String> {
    let text = existing.unwrap_or("");
    let needs_newline = !text.is_empty() && !text.ends_with('\n');
    if text.trim().is_empty() {
        return Ok(CsvPlan { existing: Vec::new(), write_header: true, needs_newline });
    }
    Ok(CsvPlan { existing: parse_csv(text)?, write_header: false, needs_newline })
}

/// Writes what [`CsvPlan`] says must precede the first new row, and flushes.
pub fn begin_csv(plan: &CsvPlan, csv: &mut impl Write) -> Result<(), String> {
    let io = |e: std::io::Error| format!("cannot write the CSV: {e}");
    if plan.needs_newline {
        csv.write_all(b"\n").map_err(io)?;
    }
    if plan.write_header {
        writeln!(csv, "{CSV_HEADER}").map_err(io)?;
    }
    csv.flush().map_err(io)
}

/// Where a participant's session continues: the number of trials of `order` already recorded.
/// The participant's trials in the file must be trials 1..=m of this very order (same case and
/// world at each index); anything else means other settings, and is refused rather than mixed.
pub fn resume_at(existing: &[Trial], participant: &str, order: &[(Case, String)]) -> Result<usize, String> {
    let mut mine: Vec<&Trial> = existing.iter().filter(|t| t.participant == participant).collect();
    mine.sort_by_key(|t| t.trial);
    let hint = "the same --cases, --worlds, --repeats, --randomise and --seed resume a session; \
                otherwise use another participant id or another file";
    if mine.len() > order.len() {
        return Err(format!(
            "participant `{participant}` has {} trials in the file, more than the {} of this order: {hint}",
            mine.len(),
            order.len()
        ));
    }
    for (i, t) in mine.iter().enumerate() {
        let (case, world) = &order[i];
        if t.trial as usize != i + 1 || t.case != *case || t.world != *world {
            return Err(format!(
                "participant `{participant}` has trial {} ({} on {}) in the file, but trial {} of this order is {} on {world}: {hint}",
                t.trial,
                t.case.name(),
                t.world,
                i + 1,
                case.name()
            ));
        }
    }
    Ok(mine.len())
}

/// How a session ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SessionEnd {
    /// every trial of the order is recorded
    Complete,
    /// the experimenter typed `q` at a start prompt
    Quit,
    /// the input ended (a trial whose ratings were not all given is not recorded)
    Eof,
}

#[derive(Debug, Clone, PartialEq)]
pub struct SessionOutcome {
    /// the trials this session appended, in order
    pub recorded: Vec<Trial>,
    pub end: SessionEnd,
}

/// One participant's session over `order`, from index `start` (see [`resume_at`]).
#[derive(Debug, Clone)]
pub struct Session<'a> {
    pub participant: &'a str,
    pub order: &'a [(Case, String)],
    pub start: usize,
}

enum Line {
    Text(String),
    Eof,
}

fn read_line(input: &mut impl BufRead) -> Result<Line, String> {
    let mut s = String::new();
    match input.read_line(&mut s) {
        Ok(0) => Ok(Line::Eof),
        Ok(_) => Ok(Line::Text(s.trim().to_string())),
        Err(e) => Err(format!("cannot read the input: {e}")),
    }
}

impl Session<'_> {
    /// Runs the trials, prompting on `prompts` and reading answers from `input`:
    ///
    /// 1. "Trial k/n: case C on world W — press Enter to start (q to stop)"; `q` stops;
    /// 2. `run_trial(case, world)` runs the task; if it fails, the message is shown and the same
    ///    trial is offered again;
    /// 3. the six ratings I1..I6, each re-asked until [`parse_rating`] accepts it;
    /// 4. the row is appended to `csv` and flushed at once, so a crash loses at most the trial
    ///    being rated.
    ///
    /// `now_utc` gives the start time stamp (RFC 3339, see [`utc_rfc3339`]). End of input at
    /// any prompt ends the session cleanly ([`SessionEnd::Eof`]); the rows written stay.
    pub fn run(
        &self,
        input: &mut impl BufRead,
        prompts: &mut impl Write,
        csv: &mut impl Write,
        mut now_utc: impl FnMut() -> String,
        mut run_trial: impl FnMut(Case, &str) -> Result<TaskResult, String>,
    ) -> Result<SessionOutcome, String> {
        check_participant(self.participant)?;
        let pe = |e: std::io::Error| format!("cannot write the prompt: {e}");
        let n = self.order.len();
        let mut recorded = Vec::new();
        let outcome = |recorded, end| Ok(SessionOutcome { recorded, end });
        for (k, (case, world)) in self.order.iter().enumerate().skip(self.start) {
            let (task, started) = loop {
                write!(prompts, "Trial {}/{n}: case {} on world {world} — press Enter to start (q to stop) ", k + 1, case.name())
                    .map_err(pe)?;
                prompts.flush().map_err(pe)?;
                match read_line(input)? {
                    Line::Eof => {
                        writeln!(prompts, "\nend of input: stopping").map_err(pe)?;
                        return outcome(recorded, SessionEnd::Eof);
                    }
                    Line::Text(t) if t.eq_ignore_ascii_case("q") => return outcome(recorded, SessionEnd::Quit),
                    Line::Text(_) => {}
                }
                let started = now_utc();
                match run_trial(*case, world) {
                    Ok(task) => break (task, started),
                    Err(e) => writeln!(prompts, "  the run failed: {e}\n  (not recorded; the same trial again)").map_err(pe)?,
                }
            };
            let shown = if task.completed {
                writeln!(
                    prompts,
                    "  completed in {:.1} s, {} mode switches, {} collisions",
                    task.t_task_s, task.mode_switches, task.collisions
                )
            } else {
                writeln!(prompts, "  not completed, {} mode switches, {} collisions", task.mode_switches, task.collisions)
            };
            shown.map_err(pe)?;
            let mut ratings = [0.0; SCALES];
            for (i, r) in ratings.iter_mut().enumerate() {
                *r = loop {
                    write!(prompts, "  I{} ({}), 0..100 in steps of 5: ", i + 1, SCALE_NAMES[i]).map_err(pe)?;
                    prompts.flush().map_err(pe)?;
                    let Line::Text(t) = read_line(input)? else {
                        writeln!(prompts, "\nend of input: trial {} not recorded, stopping", k + 1).map_err(pe)?;
                        return outcome(recorded, SessionEnd::Eof);
                    };
                    match parse_rating(&t, i) {
                        Ok(r) => break r,
                        Err(e) => writeln!(prompts, "  {e}").map_err(pe)?,
                    }
                };
            }
            let index = u32::try_from(k + 1).map_err(|_| "more trials than a u32 counts".to_string())?;
            let trial = Trial::new(self.participant, index, *case, world, &task, ratings, &started)?;
            writeln!(csv, "{}", trial.to_csv_line())
                .and_then(|_| csv.flush())
                .map_err(|e| format!("cannot append trial {} to the CSV: {e}", k + 1))?;
            writeln!(prompts, "  recorded trial {}/{n}: P_o = {:.1}", k + 1, trial.p_o).map_err(pe)?;
            recorded.push(trial);
        }
        outcome(recorded, SessionEnd::Complete)
    }
}

// ---------------------------------------------------------------------------------------------
// Report

/// The configuration groups in table order: C1..C5.
const GROUPS: [Case; 5] = [Case::C1, Case::C2, Case::C3, Case::C4, Case::C5];

/// The C name a trial's case is grouped under (S1 → C1, S2 → C5).
pub fn group_of(case: Case) -> Case {
    case.c_name()
}

/// "C1 (S1)", "C2", …, "C5 (S2)".
pub fn group_label(group: Case) -> String {
    group.c_name().label()
}

/// Per-case figures over all participants.
#[derive(Debug, Clone, PartialEq)]
pub struct CaseStats {
    /// the C name (C1..C5)
    pub case: Case,
    pub n: usize,
    pub n_success: usize,
    /// over the successful trials; NaN without any
    pub t_task_mean_s: f64,
    /// sample standard deviation (n − 1) over the successful trials; NaN with fewer than two
    pub t_task_sd_s: f64,
    /// I1..I6 over all trials (a failed run is rated too)
    pub ratings_mean: [f64; SCALES],
    /// over all trials
    pub p_o_mean: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// distinct participant ids
    pub participants: usize,
    /// the cases present, in the order C1..C5
    pub cases: Vec<CaseStats>,
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// Sample standard deviation; NaN for fewer than two values.
fn sample_sd(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return f64::NAN;
    }
    let m = mean(v);
    (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

/// The trials of each group present, in the order C1..C5.
fn grouped(trials: &[Trial]) -> Vec<(Case, Vec<&Trial>)> {
    GROUPS
        .iter()
        .map(|g| (*g, trials.iter().filter(|t| group_of(t.case) == *g).collect::<Vec<_>>()))
        .filter(|(_, ts)| !ts.is_empty())
        .collect()
}

fn success_times(ts: &[&Trial]) -> Vec<f64> {
    ts.iter().filter(|t| t.success).map(|t| t.t_task_s).collect()
}

/// Per-case means like the paper's Table 3.
pub fn report(trials: &[Trial]) -> Report {
    let mut ids: Vec<&str> = trials.iter().map(|t| t.participant.as_str()).collect();
    ids.sort_unstable();
    ids.dedup();
    let cases = grouped(trials)
        .into_iter()
        .map(|(case, ts)| {
            let times = success_times(&ts);
            let mut ratings_mean = [0.0; SCALES];
            for (i, m) in ratings_mean.iter_mut().enumerate() {
                *m = mean(&ts.iter().map(|t| t.ratings[i]).collect::<Vec<_>>());
            }
            CaseStats {
                case,
                n: ts.len(),
                n_success: times.len(),
                t_task_mean_s: mean(&times),
                t_task_sd_s: sample_sd(&times),
                ratings_mean,
                p_o_mean: mean(&ts.iter().map(|t| t.p_o).collect::<Vec<_>>()),
            }
        })
        .collect();
    Report { participants: ids.len(), cases }
}

fn fixed1(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.1}")
    } else {
        "—".into()
    }
}

impl Report {
    /// A Markdown table like the paper's Table 3, then the paper's values for reference.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        let n_trials: usize = self.cases.iter().map(|c| c.n).sum();
        let _ = writeln!(s, "{} trials by {} participants.\n", n_trials, self.participants);
        let _ = writeln!(s, "| case | n | success | T_task (s), mean ± sd | P_o | I1 | I2 | I3 | I4 | I5 | I6 |");
        let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
        for c in &self.cases {
            let t = match (c.t_task_mean_s.is_finite(), c.t_task_sd_s.is_finite()) {
                (true, true) => format!("{:.1} ± {:.1}", c.t_task_mean_s, c.t_task_sd_s),
                (true, false) => fixed1(c.t_task_mean_s),
                _ => "—".into(),
            };
            let _ = write!(s, "| {} | {} | {}/{} | {t} | {} |", group_label(c.case), c.n, c.n_success, c.n, fixed1(c.p_o_mean));
            for m in &c.ratings_mean {
                let _ = write!(s, " {} |", fixed1(*m));
            }
            s.push('\n');
        }
        let _ = writeln!(
            s,
            "\nT_task over the successful trials (sd: sample standard deviation); P_o (Eq. 16) and \
             I1..I6 over all trials. I1 {}, I2 {}, I3 {}, I4 {}, I5 {}, I6 {}.",
            SCALE_NAMES[0], SCALE_NAMES[1], SCALE_NAMES[2], SCALE_NAMES[3], SCALE_NAMES[4], SCALE_NAMES[5]
        );
        let _ = writeln!(
            s,
            "\nPaper, Table 3: T_task S1 {} s / S2 {} s simulated, {} / {} s real; P_o {} / {} simulated, {} / {} real.",
            PAPER_T_TASK_SIM_S[0],
            PAPER_T_TASK_SIM_S[1],
            PAPER_T_TASK_REAL_S[0],
            PAPER_T_TASK_REAL_S[1],
            PAPER_P_O_SIM[0],
            PAPER_P_O_SIM[1],
            PAPER_P_O_REAL[0],
            PAPER_P_O_REAL[1]
        );
        let get = |g: Case| self.cases.iter().find(|c| c.case == g);
        if let (Some(s1), Some(s2)) = (get(Case::C1), get(Case::C5)) {
            let ratio = s2.t_task_mean_s / s1.t_task_mean_s;
            if ratio.is_finite() {
                let _ = writeln!(
                    s,
                    "\nT_task S2/S1: {ratio:.2} here; paper {:.2} simulated, {:.2} real.",
                    PAPER_T_TASK_SIM_S[1] / PAPER_T_TASK_SIM_S[0],
                    PAPER_T_TASK_REAL_S[1] / PAPER_T_TASK_REAL_S[0]
                );
            }
        }
        s
    }
}

// ---------------------------------------------------------------------------------------------
// Boxplots

/// Quantile `p` ∈ [0, 1] of ascending `sorted` values by linear interpolation between order
/// statistics (Hyndman & Fan type 7, the default of R and NumPy): h = (n − 1)·p,
/// q = x[⌊h⌋] + (h − ⌊h⌋)·(x[⌊h⌋+1] − x[⌊h⌋]). NaN for no values.
pub fn quantile_sorted(sorted: &[f64], p: f64) -> f64 {
    let n = sorted.len();
    if n == 0 {
        return f64::NAN;
    }
    let h = (n - 1) as f64 * p.clamp(0.0, 1.0);
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(n - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// Tukey's box: quartiles by [`quantile_sorted`], whiskers at the most extreme values within
/// 1.5 IQR of the box, the values beyond them outliers.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxStats {
    pub n: usize,
    pub q1: f64,
    pub median: f64,
    pub q3: f64,
    pub whisker_lo: f64,
    pub whisker_hi: f64,
    /// ascending
    pub outliers: Vec<f64>,
}

impl BoxStats {
    /// None without finite values (non-finite values are ignored).
    pub fn of(values: &[f64]) -> Option<BoxStats> {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let (q1, median, q3) = (quantile_sorted(&v, 0.25), quantile_sorted(&v, 0.5), quantile_sorted(&v, 0.75));
        let iqr = q3 - q1;
        let (lo_fence, hi_fence) = (q1 - 1.5 * iqr, q3 + 1.5 * iqr);
        let inside = || v.iter().copied().filter(|x| (lo_fence..=hi_fence).contains(x));
        Some(BoxStats {
            n: v.len(),
            q1,
            median,
            q3,
            whisker_lo: inside().fold(f64::INFINITY, f64::min),
            whisker_hi: inside().fold(f64::NEG_INFINITY, f64::max),
            outliers: v.iter().copied().filter(|x| !(lo_fence..=hi_fence).contains(x)).collect(),
        })
    }
}

const BOX_COLORS: &[RGBColor] = &crate::plot::COLORS;

/// The x axis of a boxplot: slot i (one per case) is centred on i, from −0.5 to k − 0.5, with a
/// tick at each centre only (plotters' f64 axis picks its own "nice" ticks).
struct Slots(usize);

impl Ranged for Slots {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let frac = (v + 0.5) / self.0 as f64;
        limit.0 + (frac * f64::from(limit.1 - limit.0)).round() as i32
    }

    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            Vec::new()
        } else {
            (0..self.0).map(|i| i as f64).collect()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        -0.5..self.0 as f64 - 0.5
    }
}

/// A tick value without float noise or trailing zeros: 100, 2.5, 0.3.
fn tick(v: f64) -> String {
    format!("{v:.2}").trim_end_matches('0').trim_end_matches('.').to_string()
}

/// One box per group; x positions 0..k with the group labels as ticks.
fn draw_boxes(path: &Path, title: &str, y_desc: &str, y: (f64, f64), groups: &[(Case, Vec<f64>)]) -> Result<PathBuf, String> {
    let err = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let labels: Vec<String> = groups.iter().map(|(g, v)| format!("{} (n = {})", group_label(*g), v.len())).collect();
    {
        let root = SVGBackend::new(path, (720, 480)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let k = groups.len().max(1);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(Slots(k), y.0..y.1)
            .map_err(|e| err(&e))?;
        let label_of = |x: &f64| labels.get(x.round() as usize).cloned().unwrap_or_default();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_desc("case")
            .y_desc(y_desc)
            .x_label_formatter(&label_of)
            .y_label_formatter(&|v| tick(*v))
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(|e| err(&e))?;
        for (i, (g, values)) in groups.iter().enumerate() {
            let Some(b) = BoxStats::of(values) else { continue };
            let colour = BOX_COLORS[GROUPS.iter().position(|c| c == g).unwrap_or(0)];
            let x = i as f64;
            let (w, cap) = (0.3, 0.12);
            let line = colour.stroke_width(2);
            chart
                .draw_series([
                    Rectangle::new([(x - w, b.q1), (x + w, b.q3)], colour.mix(0.25).filled()),
                    Rectangle::new([(x - w, b.q1), (x + w, b.q3)], line),
                ])
                .map_err(|e| err(&e))?;
            let segments = [
                ([(x - w, b.median), (x + w, b.median)], colour.stroke_width(3)),
                ([(x, b.q3), (x, b.whisker_hi)], line),
                ([(x, b.q1), (x, b.whisker_lo)], line),
                ([(x - cap, b.whisker_hi), (x + cap, b.whisker_hi)], line),
                ([(x - cap, b.whisker_lo), (x + cap, b.whisker_lo)], line),
            ];
            chart.draw_series(segments.map(|(p, s)| PathElement::new(p.to_vec(), s))).map_err(|e| err(&e))?;
            chart
                .draw_series(b.outliers.iter().map(|o| Circle::new((x, *o), 4, colour.stroke_width(2))))
                .map_err(|e| err(&e))?;
        }
        root.present().map_err(|e| err(&e))?;
    }
    Ok(path.to_path_buf())
}

/// Boxplots like the paper's Fig. 16, written into `out_dir` (created if missing), one box per
/// case present (C1..C5): `tlx_I1.svg` … `tlx_I6.svg` and `tlx_P_o.svg` over all trials on the
/// axis 0..100, and `t_task.svg` over the successful trials. Returns the paths in that order.
pub fn boxplots(trials: &[Trial], out_dir: &Path) -> Result<Vec<PathBuf>, String> {
    if trials.is_empty() {
        return Err("no trials to plot".into());
    }
    std::fs::create_dir_all(out_dir).map_err(|e| format!("{}: {e}", out_dir.display()))?;
    let groups = grouped(trials);
    let per = |f: &dyn Fn(&Trial) -> f64| -> Vec<(Case, Vec<f64>)> {
        groups.iter().map(|(g, ts)| (*g, ts.iter().map(|t| f(t)).collect())).collect()
    };
    let mut out = Vec::with_capacity(SCALES + 2);
    for (i, name) in SCALE_NAMES.iter().enumerate() {
        out.push(draw_boxes(
            &out_dir.join(format!("tlx_I{}.svg", i + 1)),
            &format!("NASA-TLX I{}: {name}", i + 1),
            "rating",
            (0.0, 100.0),
            &per(&|t| t.ratings[i]),
        )?);
    }
    out.push(draw_boxes(
        &out_dir.join("tlx_P_o.svg"),
        "NASA-TLX P_o (Eq. 16): overall workload",
        "P_o",
        (0.0, 100.0),
        &per(&|t| t.p_o),
    )?);
    let times: Vec<(Case, Vec<f64>)> = groups.iter().map(|(g, ts)| (*g, success_times(ts))).collect();
    let t_max = times.iter().flat_map(|(_, v)| v.iter().copied()).fold(0.0, f64::max);
    out.push(draw_boxes(
        &out_dir.join("t_task.svg"),
        "T_task over the successful trials",
        "T_task (s)",
        (0.0, (1.1 * t_max).max(1.0)),
        &times,
    )?);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const T0: &str = "2024-05-01T09:30:00Z";

    fn task(completed: bool, t: f64) -> TaskResult {
        TaskResult {
            completed,
            t_task_s: t,
            mode_switches: 3,
            collisions: 1,
            min_obstacle_distance_m: 0.2,
            peak_force_n: 2.5,
        }
    }

    fn trial(p: &str, k: u32, case: Case, t: Option<f64>, ratings: [f64; 6]) -> Trial {
        Trial::new(p, k, case, "default", &task(t.is_some(), t.unwrap_or(f64::NAN)), ratings, T0).unwrap()
    }

    const R: [f64; 6] = [80.0, 75.0, 90.0, 60.0, 85.0, 95.0];

    fn csv_of(ts: &[Trial]) -> String {
        let mut s = format!("{CSV_HEADER}\n");
        for t in ts {
            s.push_str(&t.to_csv_line());
            s.push('\n');
        }
        s
    }

    // ---- records and CSV

    #[test]
    fn a_trial_line_and_its_parse() {
        let t = trial("P01", 2, Case::S2, Some(64.25), R);
        assert_eq!(t.p_o, 485.0 / 6.0);
        assert_eq!(
            t.to_csv_line(),
            format!("P01,2,S2,default,64.25,true,1,3,80,75,90,60,85,95,{},2024-05-01T09:30:00Z", 485.0 / 6.0)
        );
        assert_eq!(CSV_HEADER.split(',').count(), t.to_csv_line().split(',').count());
        let failed = trial("P01", 3, Case::C3, None, [0.0; 6]);
        assert!(failed.t_task_s.is_nan() && !failed.success);
        assert!(failed.to_csv_line().starts_with("P01,3,C3,default,NaN,false,"));
        let parsed = parse_csv(&csv_of(&[t.clone(), failed.clone()])).unwrap();
        assert_eq!(parsed[0], t);
        assert_eq!(parsed[1].to_csv_line(), failed.to_csv_line());
        assert!(parsed[1].t_task_s.is_nan());
        // CRLF, blank lines and a byte-order mark are tolerated; a header-only file has no trials
        let crlf = format!("\u{feff}{CSV_HEADER}\r\n\r\n{}\r\n\n", t.to_csv_line());
        assert_eq!(parse_csv(&crlf).unwrap(), vec![t]);
        assert_eq!(parse_csv(&format!("{CSV_HEADER}\n")).unwrap(), vec![]);
    }

    #[test]
    fn a_not_completed_task_has_no_time_even_if_the_run_gives_one() {
        let t = Trial::new("P", 1, Case::S1, "w.toml", &task(false, 300.0), R, T0).unwrap();
        assert!(t.t_task_s.is_nan());
    }

    #[test]
    fn trial_new_refuses_bad_values_naming_the_field() {
        let new = |p: &str, k, w: &str, tk: TaskResult, r, s: &str| Trial::new(p, k, Case::S1, w, &tk, r, s).unwrap_err();
        let ok = task(true, 10.0);
        assert_eq!(new("", 1, "w", ok, R, T0), "participant: the participant id must not be empty");
        assert!(new("a,b", 1, "w", ok, R, T0).starts_with("participant: "));
        assert!(new(" a", 1, "w", ok, R, T0).contains("white space"));
        assert!(new("a\nb", 1, "w", ok, R, T0).contains("control character"));
        assert!(new("P", 1, "a,b.toml", ok, R, T0).starts_with("world: "));
        assert!(new("P", 1, "", ok, R, T0).starts_with("world: "));
        assert!(new("P", 1, "w", ok, R, "yesterday").starts_with("started_utc: "));
        assert_eq!(new("P", 0, "w", ok, R, T0), "trial: the index counts from 1");
        let mut r = R;
        r[2] = 37.0;
        assert_eq!(new("P", 1, "w", ok, r, T0), "I3: 37 is not a multiple of 5");
        r[2] = 105.0;
        assert_eq!(new("P", 1, "w", ok, r, T0), "I3: 105 is outside 0..100");
        assert!(new("P", 1, "w", task(true, f64::NAN), R, T0).starts_with("t_task_s: a successful trial"));
        assert!(new("P", 1, "w", task(true, -1.0), R, T0).starts_with("t_task_s: "));
    }

    /// A valid row whose cell `col` is replaced by `value`.
    fn with_cell(col: &str, value: &str) -> String {
        let t = trial("P01", 1, Case::C2, Some(50.0), [50.0; 6]);
        let i = CSV_HEADER.split(',').position(|c| c == col).unwrap();
        let mut cells: Vec<String> = t.to_csv_line().split(',').map(String::from).collect();
        cells[i] = value.into();
        // two good rows first, so the bad one is line 4
        let good = [trial("P00", 1, Case::C2, Some(1.0), [0.0; 6]), trial("P00", 2, Case::C2, Some(1.0), [0.0; 6])];
        format!("{}{}\n", csv_of(&good), cells.join(","))
    }

    #[test]
    fn every_csv_error_names_line_and_column() {
        let cases: [(&str, &str, &str); 23] = [
            ("participant", "", "line 4, column `participant`: the participant id must not be empty"),
            ("participant", " P", "line 4, column `participant`: the participant id ` P` must not start or end with white space"),
            ("participant", "P\"", "line 4, column `participant`: the participant id `P\\\"` must not contain a comma, a quote or a control character"),
            ("trial", "0", "line 4, column `trial`: `0` is not a trial index (a whole number from 1)"),
            ("trial", "x", "line 4, column `trial`: `x` is not a trial index (a whole number from 1)"),
            ("case", "C9", "line 4, column `case`: unknown case `C9`: expected one of S1, S2, C1, C2, C3, C4, C5"),
            ("world", "", "line 4, column `world`: the world must not be empty"),
            ("t_task_s", "abc", "line 4, column `t_task_s`: `abc` is not a number"),
            ("t_task_s", "-2", "line 4, column `t_task_s`: a successful trial needs a finite task time ≥ 0 (got -2)"),
            ("t_task_s", "NaN", "line 4, column `t_task_s`: a successful trial needs a finite task time ≥ 0 (got NaN)"),
            ("t_task_s", "inf", "line 4, column `t_task_s`: a successful trial needs a finite task time ≥ 0 (got inf)"),
            ("success", "yes", "line 4, column `success`: `yes` is neither true nor false"),
            ("success", "false", "line 4, column `t_task_s`: an unsuccessful trial has no task time: write NaN (got 50)"),
            ("collisions", "-1", "line 4, column `collisions`: `-1` is not a whole number ≥ 0"),
            ("mode_switches", "1.5", "line 4, column `mode_switches`: `1.5` is not a whole number ≥ 0"),
            ("i1", "x", "line 4, column `i1`: `x` is not a number"),
            ("i3", "37", "line 4, column `i3`: 37 is not a multiple of 5"),
            ("i6", "105", "line 4, column `i6`: 105 is outside 0..100"),
            ("i2", "NaN", "line 4, column `i2`: NaN is not a finite number"),
            ("p_o", "50.5", "line 4, column `p_o`: 50.5 disagrees with the mean of i1..i6 (50)"),
            ("p_o", "", "line 4, column `p_o`: `` is not a number"),
            ("p_o", "NaN", "line 4, column `p_o`: NaN disagrees with the mean of i1..i6 (50)"),
            ("started_utc", "2024-02-30T00:00:00Z", "line 4, column `started_utc`: `2024-02-30T00:00:00Z` is not an RFC 3339 UTC time to the second (like 2024-05-01T09:30:00Z)"),
        ];
        for (col, value, message) in cases {
            assert_eq!(parse_csv(&with_cell(col, value)).unwrap_err(), message, "{col} = {value:?}");
        }
        // a stored P_o within 1e-9 of the mean is accepted
        assert!(parse_csv(&with_cell("p_o", "50.0000000001")).is_ok());
        assert!(parse_csv(&with_cell("p_o", "50.000000002")).is_err());
    }

    #[test]
    fn csv_structure_errors() {
        assert_eq!(parse_csv("").unwrap_err(), format!("the file is empty: expected the header `{CSV_HEADER}`"));
        assert_eq!(parse_csv("\n \n").unwrap_err(), format!("the file is empty: expected the header `{CSV_HEADER}`"));
        let e = parse_csv("\nparticipant,trial\n").unwrap_err();
        assert_eq!(e, format!("line 2: expected the header `{CSV_HEADER}` (got `participant,trial`)"));
        let e = parse_csv(&format!("{CSV_HEADER}\nP,1,S1\n")).unwrap_err();
        assert_eq!(e, "line 2: expected 16 columns, got 3");
        let t = trial("P", 1, Case::S1, Some(5.0), R);
        let e = parse_csv(&format!("{CSV_HEADER}\n{}\n\n{}\n", t.to_csv_line(), t.to_csv_line())).unwrap_err();
        assert_eq!(e, "line 4, column `trial`: participant `P` has trial 1 already (line 2)");
        // the same index for another participant is fine
        let u = trial("Q", 1, Case::S1, Some(5.0), R);
        assert_eq!(parse_csv(&csv_of(&[t, u])).unwrap().len(), 2);
    }

    #[test]
    fn time_stamps() {
        assert_eq!(utc_rfc3339(0), "1970-01-01T00:00:00Z");
        assert_eq!(utc_rfc3339(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(utc_rfc3339(1_700_000_000), "2023-11-14T22:13:20Z");
        assert_eq!(utc_rfc3339(-1), "1969-12-31T23:59:59Z");
        assert_eq!(parse_rfc3339_utc("2023-11-14T22:13:20Z"), Ok(1_700_000_000));
        assert_eq!(parse_rfc3339_utc("2000-02-29T00:00:00Z"), Ok(951_782_400));
        for bad in [
            "2023-02-29T00:00:00Z",
            "2023-13-01T00:00:00Z",
            "2023-00-01T00:00:00Z",
            "2023-01-01T24:00:00Z",
            "2023-01-01T00:60:00Z",
            "2023-01-01T00:00:60Z",
            "2023-01-01T00:00:00+01:00",
            "2023-01-01 00:00:00Z",
            "2023-01-01T00:00:00.5Z",
            "",
        ] {
            assert!(parse_rfc3339_utc(bad).is_err(), "{bad}");
        }
    }

    proptest! {
        #[test]
        fn time_stamps_round_trip(t in -2_000_000_000i64..8_000_000_000) {
            prop_assert_eq!(parse_rfc3339_utc(&utc_rfc3339(t)), Ok(t));
        }

        #[test]
        fn csv_round_trips(
            steps in prop::array::uniform6(0u32..=20),
            t in prop::option::of(0.0f64..1e4),
            k in 1u32..1000,
            c in 0usize..7,
            coll in 0u64..100,
            secs in 0i64..4_000_000_000,
        ) {
            let ratings = steps.map(|s| 5.0 * s as f64);
            let tk = TaskResult { collisions: coll, ..task(t.is_some(), t.unwrap_or(f64::NAN)) };
            let tr = Trial::new("P-7", k, Case::ALL[c], "worlds/narrow.toml", &tk, ratings, &utc_rfc3339(secs)).unwrap();
            let back = parse_csv(&csv_of(std::slice::from_ref(&tr))).unwrap();
            prop_assert_eq!(back.len(), 1);
            prop_assert_eq!(back[0].to_csv_line(), tr.to_csv_line());
            prop_assert_eq!(back[0].p_o, tr.p_o);
            prop_assert_eq!(back[0].t_task_s.to_bits(), tr.t_task_s.to_bits());
        }
    }

    #[test]
    fn ratings_typed_at_the_prompt() {
        assert_eq!(parse_rating("35", 2), Ok(35.0));
        assert_eq!(parse_rating(" 35 \n", 2), Ok(35.0));
        assert_eq!(parse_rating("0", 0), Ok(0.0));
        assert_eq!(parse_rating("100", 5), Ok(100.0));
        assert_eq!(parse_rating("37", 2).unwrap_err(), "I3 (temporal demand) must be 0..100 in steps of 5 (got 37)");
        assert_eq!(parse_rating("-5", 0).unwrap_err(), "I1 (mental demand) must be 0..100 in steps of 5 (got -5)");
        assert_eq!(parse_rating("105", 1).unwrap_err(), "I2 (physical demand) must be 0..100 in steps of 5 (got 105)");
        assert_eq!(parse_rating("abc", 3).unwrap_err(), "I4 (performance) must be 0..100 in steps of 5 (got abc)");
        assert_eq!(parse_rating("", 4).unwrap_err(), "I5 (effort) must be 0..100 in steps of 5 (got nothing)");
        assert_eq!(parse_rating("nan", 5).unwrap_err(), "I6 (frustration) must be 0..100 in steps of 5 (got nan)");
        assert!(parse_rating("inf", 5).is_err());
        assert!(parse_rating("35", 6).unwrap_err().contains("no NASA-TLX scale with index 6"));
    }

    #[test]
    fn task_result_from_the_demo_summary() {
        let v = serde_json::json!({"seconds": 70.0, "task": {"completed": true, "t_task_s": 63.5, "mode_switches": 4,
            "collisions": 0, "min_obstacle_distance_m": 0.31, "peak_force_n": 2.9}});
        let t = TaskResult::from_summary(&v).unwrap();
        assert_eq!(
            t,
            TaskResult { completed: true, t_task_s: 63.5, mode_switches: 4, collisions: 0, min_obstacle_distance_m: 0.31, peak_force_n: 2.9 }
        );
        let v = serde_json::json!({"task": {"completed": false, "t_task_s": 300.0, "mode_switches": 0, "collisions": 2,
            "min_obstacle_distance_m": null}});
        let t = TaskResult::from_summary(&v).unwrap();
        assert!(!t.completed && t.t_task_s.is_nan() && t.min_obstacle_distance_m.is_nan() && t.peak_force_n.is_nan());
        assert_eq!(t.collisions, 2);
        let err = |v: serde_json::Value| TaskResult::from_summary(&v).unwrap_err();
        assert_eq!(err(serde_json::json!({"seconds": 1})), "the summary has no `task` object");
        assert_eq!(err(serde_json::json!({"task": {"completed": 1}})), "`task.completed` must be true or false");
        assert_eq!(
            err(serde_json::json!({"task": {"completed": true, "t_task_s": null, "mode_switches": 0, "collisions": 0}})),
            "`task.t_task_s` of a completed task must be a number ≥ 0 (got NaN)"
        );
        assert_eq!(
            err(serde_json::json!({"task": {"completed": true, "t_task_s": 1.0, "mode_switches": -1, "collisions": 0}})),
            "`task.mode_switches` must be a whole number ≥ 0"
        );
        assert_eq!(
            err(serde_json::json!({"task": {"completed": true, "t_task_s": 1.0, "mode_switches": 1, "collisions": 0, "peak_force_n": "x"}})),
            "`task.peak_force_n` must be a number or null"
        );
    }

    // ---- trial order

    #[test]
    fn hash_and_prng_reference_values() {
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x8594_4171_f739_67e8);
        let mut r = SplitMix64(0);
        assert_eq!(r.next_u64(), 0xe220_a839_7b1d_cdaf);
        assert_eq!(r.next_u64(), 0x6e78_9e6a_a1b9_65f4);
        for n in [1, 2, 7, 100] {
            assert!((0..200).all(|_| r.below(n) < n));
        }
    }

    fn worlds() -> Vec<String> {
        vec!["default".into(), "worlds/narrow.toml".into()]
    }

    fn sorted(mut v: Vec<(Case, String)>) -> Vec<(usize, String)> {
        let mut out: Vec<(usize, String)> = v.drain(..).map(|(c, w)| (Case::ALL.iter().position(|x| *x == c).unwrap(), w)).collect();
        out.sort();
        out
    }

    #[test]
    fn unshuffled_order_is_blocks_of_cases_by_worlds() {
        let o = trial_order("P1", &[Case::S1, Case::S2], &worlds(), 2, false, 99);
        let expect: Vec<(Case, String)> = [(Case::S1, 0), (Case::S1, 1), (Case::S2, 0), (Case::S2, 1)]
            .iter()
            .cycle()
            .take(8)
            .map(|(c, w)| (*c, worlds()[*w].clone()))
            .collect();
        assert_eq!(o, expect);
        assert_eq!(trial_order("someone else", &[Case::S1, Case::S2], &worlds(), 2, false, 7), expect);
        assert!(trial_order("P1", &[Case::S1], &worlds(), 0, true, 1).is_empty());
    }

    #[test]
    fn shuffled_order_per_participant() {
        let cases = [Case::C1, Case::C2, Case::C3, Case::C4, Case::C5];
        let plain = trial_order("P1", &cases, &worlds(), 2, false, 0);
        let a = trial_order("P1", &cases, &worlds(), 2, true, 0);
        let b = trial_order("P2", &cases, &worlds(), 2, true, 0);
        assert_eq!(a.len(), 20);
        assert_eq!(sorted(a.clone()), sorted(plain.clone()), "a permutation");
        assert_eq!(sorted(b.clone()), sorted(plain.clone()));
        assert_ne!(a, plain);
        assert_ne!(a, b, "each participant has an order of their own");
        assert_eq!(a, trial_order("P1", &cases, &worlds(), 2, true, 0), "reproducible");
        assert_ne!(a, trial_order("P1", &cases, &worlds(), 2, true, 1), "the seed matters");
    }

    #[test]
    fn shuffles_are_roughly_uniform() {
        // over 600 participants, each of 3 cases comes first about 200 times
        let cases = [Case::S1, Case::C3, Case::S2];
        let mut first = [0usize; 3];
        for p in 0..600 {
            let o = trial_order(&format!("P{p}"), &cases, &["default".into()], 1, true, 42);
            first[cases.iter().position(|c| *c == o[0].0).unwrap()] += 1;
        }
        assert!(first.iter().all(|&n| (150..=250).contains(&n)), "{first:?}");
    }

    proptest! {
        #[test]
        fn any_shuffle_is_a_permutation(p in "[A-Za-z0-9]{1,8}", seed in any::<u64>(), repeats in 0u32..4) {
            let cases = [Case::S1, Case::C2, Case::S2];
            let plain = trial_order(&p, &cases, &worlds(), repeats, false, seed);
            let shuffled = trial_order(&p, &cases, &worlds(), repeats, true, seed);
            prop_assert_eq!(sorted(shuffled), sorted(plain));
        }
    }

    // ---- the session

    /// Records the CSV bytes present at each flush.
    #[derive(Default)]
    struct Csv {
        buf: Vec<u8>,
        at_flush: Vec<String>,
    }

    impl Write for Csv {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.buf.extend_from_slice(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            self.at_flush.push(String::from_utf8(self.buf.clone()).unwrap());
            Ok(())
        }
    }

    struct Run {
        calls: Vec<(Case, String)>,
        results: Vec<Result<TaskResult, String>>,
    }

    impl Run {
        fn new(results: Vec<Result<TaskResult, String>>) -> Run {
            Run { calls: Vec::new(), results }
        }
        fn call(&mut self, c: Case, w: &str) -> Result<TaskResult, String> {
            self.calls.push((c, w.to_string()));
            self.results.remove(0)
        }
    }

    fn order2() -> Vec<(Case, String)> {
        vec![(Case::S1, "default".into()), (Case::S2, "worlds/b.toml".into())]
    }

    fn session(
        order: &[(Case, String)],
        start: usize,
        input: &str,
        csv: &mut Csv,
        run: &mut Run,
    ) -> (Result<SessionOutcome, String>, String) {
        let mut prompts = Vec::new();
        let mut clock = 0;
        let s = Session { participant: "P01", order, start };
        let out = s.run(
            &mut input.as_bytes(),
            &mut prompts,
            csv,
            || {
                clock += 60;
                utc_rfc3339(1_700_000_000 + clock)
            },
            |c, w| run.call(c, w),
        );
        (out, String::from_utf8(prompts).unwrap())
    }

    #[test]
    fn a_full_session_prompts_validates_and_appends() {
        let plan = plan_csv(None).unwrap();
        assert!(plan.write_header && !plan.needs_newline);
        let mut csv = Csv::default();
        begin_csv(&plan, &mut csv).unwrap();
        let mut run = Run::new(vec![Ok(task(true, 70.0)), Ok(task(false, 300.0))]);
        let input = "\n80\n37\n75\nabc\n\n90\n60\n85\n95\n\n-5\n105\n0\n0\n0\n0\n0\n0\n";
        let (out, prompts) = session(&order2(), 0, input, &mut csv, &mut run);
        let out = out.unwrap();
        assert_eq!(out.end, SessionEnd::Complete);
        assert_eq!(run.calls, order2());
        assert!(prompts.contains("Trial 1/2: case S1 on world default — press Enter to start (q to stop)"), "{prompts}");
        assert!(prompts.contains("Trial 2/2: case S2 on world worlds/b.toml — press Enter to start (q to stop)"));
        assert!(prompts.contains("  I1 (mental demand), 0..100 in steps of 5: "));
        assert!(prompts.contains("completed in 70.0 s, 3 mode switches, 1 collisions"));
        assert!(prompts.contains("not completed"));
        for e in [
            "I2 (physical demand) must be 0..100 in steps of 5 (got 37)",
            "I3 (temporal demand) must be 0..100 in steps of 5 (got abc)",
            "I3 (temporal demand) must be 0..100 in steps of 5 (got nothing)",
            "I1 (mental demand) must be 0..100 in steps of 5 (got -5)",
            "I1 (mental demand) must be 0..100 in steps of 5 (got 105)",
        ] {
            assert!(prompts.contains(e), "missing `{e}` in {prompts}");
        }
        // I2 asked twice, I3 three times in trial 1; I1 three times in trial 2
        assert_eq!(prompts.matches("I3 (temporal demand), 0..100").count(), 3 + 1);
        assert_eq!(prompts.matches("I1 (mental demand), 0..100").count(), 1 + 3);
        let text = String::from_utf8(csv.buf.clone()).unwrap();
        let back = parse_csv(&text).unwrap();
        let lines = |ts: &[Trial]| ts.iter().map(Trial::to_csv_line).collect::<Vec<_>>();
        assert_eq!(lines(&back), lines(&out.recorded), "NaN ≠ NaN, so compare the rows");
        assert_eq!(back.len(), 2);
        assert_eq!((back[0].trial, back[0].case, back[0].world.as_str()), (1, Case::S1, "default"));
        assert_eq!(back[0].ratings, R);
        assert_eq!(back[0].t_task_s, 70.0);
        assert_eq!(back[0].started_utc, "2023-11-14T22:14:20Z");
        assert_eq!((back[1].trial, back[1].success, back[1].p_o), (2, false, 0.0));
        assert!(back[1].t_task_s.is_nan());
        assert_eq!(back[1].started_utc, "2023-11-14T22:15:20Z");
        // the header was flushed before any trial, then each row as soon as it was rated
        assert_eq!(csv.at_flush[0], format!("{CSV_HEADER}\n"));
        let after_first = csv.at_flush.iter().find(|s| s.lines().count() == 2).expect("a flush after trial 1");
        assert!(after_first.ends_with(&format!("{}\n", back[0].to_csv_line())));
    }

    #[test]
    fn q_stops_and_eof_stops_keeping_what_was_recorded() {
        let mut csv = Csv::default();
        let mut run = Run::new(vec![Ok(task(true, 70.0))]);
        let (out, _) = session(&order2(), 0, "\n5\n5\n5\n5\n5\n5\n q \n", &mut csv, &mut run);
        let out = out.unwrap();
        assert_eq!((out.end, out.recorded.len()), (SessionEnd::Quit, 1));
        assert_eq!(run.calls.len(), 1, "q before trial 2 runs nothing");

        // end of input at a start prompt
        let mut csv = Csv::default();
        let mut run = Run::new(vec![Ok(task(true, 70.0))]);
        let (out, prompts) = session(&order2(), 0, "\n5\n5\n5\n5\n5\n5\n", &mut csv, &mut run);
        let out = out.unwrap();
        assert_eq!((out.end, out.recorded.len()), (SessionEnd::Eof, 1));
        assert!(prompts.ends_with("end of input: stopping\n"));
        assert_eq!(String::from_utf8(csv.buf).unwrap().lines().count(), 1);

        // end of input in the middle of the ratings: that trial is not recorded
        let mut csv = Csv::default();
        let mut run = Run::new(vec![Ok(task(true, 70.0)), Ok(task(true, 50.0))]);
        let (out, prompts) = session(&order2(), 0, "\n5\n5\n5\n5\n5\n5\n\n10\n10", &mut csv, &mut run);
        let out = out.unwrap();
        assert_eq!((out.end, out.recorded.len()), (SessionEnd::Eof, 1));
        assert_eq!(run.calls.len(), 2);
        assert!(prompts.contains("end of input: trial 2 not recorded, stopping"));
        let rows = String::from_utf8(csv.buf).unwrap();
        assert_eq!(rows.lines().count(), 1);
        assert!(rows.starts_with("P01,1,S1,"));
    }

    #[test]
    fn a_failed_run_is_offered_again() {
        let mut csv = Csv::default();
        let mut run = Run::new(vec![Err("demo exited with 70".into()), Ok(task(true, 42.0))]);
        let order = &order2()[..1];
        let (out, prompts) = session(order, 0, "\n\n5\n5\n5\n5\n5\n5\n", &mut csv, &mut run);
        let out = out.unwrap();
        assert_eq!(out.end, SessionEnd::Complete);
        assert_eq!(run.calls, vec![(Case::S1, "default".to_string()); 2]);
        assert!(prompts.contains("the run failed: demo exited with 70"));
        assert_eq!(prompts.matches("Trial 1/1:").count(), 2);
        assert_eq!(out.recorded[0].t_task_s, 42.0);
        assert_eq!(out.recorded[0].trial, 1);
    }

    #[test]
    fn a_resumed_session_continues_the_order() {
        let order = trial_order("P01", &[Case::S1, Case::S2, Case::C3], &["default".into()], 1, true, 5);
        // trial 1 recorded earlier, in a file without a final line break
        let first = Trial::new("P01", 1, order[0].0, &order[0].1, &task(true, 10.0), R, T0).unwrap();
        let other = Trial::new("P02", 1, Case::C4, "default", &task(true, 10.0), R, T0).unwrap();
        let old = format!("{CSV_HEADER}\n{}\n{}", other.to_csv_line(), first.to_csv_line());
        let plan = plan_csv(Some(&old)).unwrap();
        assert!(!plan.write_header && plan.needs_newline);
        let start = resume_at(&plan.existing, "P01", &order).unwrap();
        assert_eq!(start, 1);
        let mut csv = Csv { buf: old.clone().into_bytes(), at_flush: vec![] };
        begin_csv(&plan, &mut csv).unwrap();
        let mut run = Run::new(vec![Ok(task(true, 20.0)), Ok(task(true, 30.0))]);
        let (out, prompts) = session(&order, start, "\n5\n5\n5\n5\n5\n5\n\n5\n5\n5\n5\n5\n5\n", &mut csv, &mut run);
        assert_eq!(out.unwrap().end, SessionEnd::Complete);
        assert!(!prompts.contains("Trial 1/3"));
        assert!(prompts.contains("Trial 2/3"));
        assert_eq!(run.calls, order[1..].to_vec());
        let all = parse_csv(&String::from_utf8(csv.buf).unwrap()).unwrap();
        assert_eq!(all.len(), 4);
        assert_eq!(all[..2], [other.clone(), first.clone()]);
        assert_eq!(all.iter().filter(|t| t.participant == "P01").map(|t| t.trial).collect::<Vec<_>>(), [1, 2, 3]);
        assert_eq!(resume_at(&all, "P01", &order), Ok(3), "all done");
        assert_eq!(resume_at(&all, "P03", &order), Ok(0), "a new participant");
    }

    #[test]
    fn resume_refuses_another_order_and_bad_files() {
        let order = vec![(Case::S1, "default".to_string()), (Case::S2, "default".to_string())];
        let wrong = Trial::new("P01", 1, Case::S2, "default", &task(true, 10.0), R, T0).unwrap();
        let e = resume_at(std::slice::from_ref(&wrong), "P01", &order).unwrap_err();
        assert!(e.starts_with("participant `P01` has trial 1 (S2 on default) in the file, but trial 1 of this order is S1 on default"), "{e}");
        let gap = Trial { trial: 2, case: Case::S2, ..wrong.clone() };
        assert!(resume_at(&[gap], "P01", &order).unwrap_err().contains("has trial 2"));
        let many: Vec<Trial> = (1..=3).map(|k| Trial { trial: k, ..wrong.clone() }).collect();
        assert!(resume_at(&many, "P01", &order).unwrap_err().contains("has 3 trials in the file, more than the 2"));
        // a file that does not parse is not appended to
        assert_eq!(plan_csv(Some("a,b\n")).unwrap_err(), format!("line 1: expected the header `{CSV_HEADER}` (got `a,b`)"));
        let blank = plan_csv(Some("\n")).unwrap();
        assert!(blank.write_header && !blank.needs_newline && blank.existing.is_empty());
        let mut csv = Csv::default();
        begin_csv(&plan_csv(Some(" ")).unwrap(), &mut csv).unwrap();
        assert_eq!(String::from_utf8(csv.buf).unwrap(), format!("\n{CSV_HEADER}\n"));
    }

    #[test]
    fn a_session_needs_a_valid_participant() {
        let s = Session { participant: "a,b", order: &order2(), start: 0 };
        let e = s.run(&mut "".as_bytes(), &mut Vec::new(), &mut Vec::new(), String::new, |_, _| unreachable!()).unwrap_err();
        assert!(e.contains("comma"), "{e}");
    }

    // ---- report

    fn study() -> Vec<Trial> {
        vec![
            trial("A", 1, Case::S1, Some(10.0), [10.0, 20.0, 30.0, 40.0, 50.0, 60.0]),
            trial("A", 2, Case::S2, Some(8.0), [0.0; 6]),
            trial("B", 1, Case::C1, Some(15.0), [20.0, 20.0, 30.0, 40.0, 50.0, 60.0]),
            trial("B", 2, Case::C5, None, [100.0; 6]),
            trial("C", 1, Case::S1, None, [30.0, 50.0, 60.0, 70.0, 80.0, 90.0]),
            trial("C", 2, Case::C3, Some(20.0), [50.0; 6]),
        ]
    }

    #[test]
    fn report_means_by_hand() {
        let r = report(&study());
        assert_eq!(r.participants, 3);
        let names: Vec<Case> = r.cases.iter().map(|c| c.case).collect();
        assert_eq!(names, [Case::C1, Case::C3, Case::C5], "grouped by C name, in C order");
        let c1 = &r.cases[0];
        assert_eq!((c1.n, c1.n_success), (3, 2));
        assert_eq!(c1.t_task_mean_s, 12.5);
        // sd of {10, 15}: sqrt((2.5² + 2.5²)/1)
        assert!((c1.t_task_sd_s - 12.5f64.sqrt()).abs() < 1e-12);
        assert_eq!(c1.ratings_mean, [20.0, 30.0, 40.0, 50.0, 60.0, 70.0]);
        // P_o of the three: 35, 36.666…, 63.333… → 45
        assert!((c1.p_o_mean - 45.0).abs() < 1e-12);
        let c3 = &r.cases[1];
        assert_eq!((c3.n, c3.n_success, c3.t_task_mean_s), (1, 1, 20.0));
        assert!(c3.t_task_sd_s.is_nan(), "one time has no sample sd");
        let c5 = &r.cases[2];
        assert_eq!((c5.n, c5.n_success, c5.t_task_mean_s, c5.p_o_mean), (2, 1, 8.0, 50.0));
        assert_eq!(c5.ratings_mean, [50.0; 6]);
    }

    #[test]
    fn report_markdown_table() {
        let md = report(&study()).markdown();
        assert!(md.starts_with("6 trials by 3 participants.\n"), "{md}");
        assert!(md.contains("| case | n | success | T_task (s), mean ± sd | P_o | I1 | I2 | I3 | I4 | I5 | I6 |\n"));
        assert!(md.contains("| C1 (S1) | 3 | 2/3 | 12.5 ± 3.5 | 45.0 | 20.0 | 30.0 | 40.0 | 50.0 | 60.0 | 70.0 |\n"), "{md}");
        assert!(md.contains("| C3 | 1 | 1/1 | 20.0 | 50.0 |"), "{md}");
        assert!(md.contains("| C5 (S2) | 2 | 1/2 | 8.0 | 50.0 |"), "{md}");
        assert!(md.contains(
            "Paper, Table 3: T_task S1 82.5 s / S2 64.4 s simulated, 75.6 / 56.3 s real; P_o 80.7 / 60.2 simulated, 83.3 / 62.5 real."
        ));
        assert!(md.contains("T_task S2/S1: 0.64 here; paper 0.78 simulated, 0.74 real."), "{md}");
        // no successful trial: a dash, and no ratio
        let none = vec![trial("A", 1, Case::S1, None, R), trial("A", 2, Case::S2, Some(3.0), R)];
        let md = report(&none).markdown();
        assert!(md.contains("| C1 (S1) | 1 | 0/1 | — | 80.8 |"), "{md}");
        assert!(!md.contains("S2/S1"));
    }

    // ---- boxplots

    #[test]
    fn quartiles_by_hand() {
        assert!(quantile_sorted(&[], 0.5).is_nan());
        assert_eq!(quantile_sorted(&[7.0], 0.25), 7.0);
        let v = [1.0, 2.0, 3.0, 4.0];
        // h = 3p: 0.75 → 1.75, 1.5 → 2.5, 2.25 → 3.25
        assert_eq!([quantile_sorted(&v, 0.25), quantile_sorted(&v, 0.5), quantile_sorted(&v, 0.75)], [1.75, 2.5, 3.25]);
        assert_eq!([quantile_sorted(&v, 0.0), quantile_sorted(&v, 1.0)], [1.0, 4.0]);
        // n = 10, h = 9p: 2.25 → 3.25, 4.5 → 5.5, 6.75 → 7.75; IQR 4.5, fences −3.5 and 14.5
        let b = BoxStats::of(&[100.0, 9.0, 8.0, 7.0, 6.0, 5.0, 4.0, 3.0, 2.0, 1.0]).unwrap();
        assert_eq!(
            b,
            BoxStats { n: 10, q1: 3.25, median: 5.5, q3: 7.75, whisker_lo: 1.0, whisker_hi: 9.0, outliers: vec![100.0] }
        );
        // ratings: 50 50 55 60 95 → q1 50, median 55, q3 60, IQR 10, upper fence 75
        let b = BoxStats::of(&[95.0, 50.0, 60.0, 55.0, 50.0, f64::NAN]).unwrap();
        assert_eq!((b.n, b.q1, b.median, b.q3, b.whisker_lo, b.whisker_hi), (5, 50.0, 55.0, 60.0, 50.0, 60.0));
        assert_eq!(b.outliers, [95.0]);
        assert!(BoxStats::of(&[f64::NAN]).is_none());
    }

    #[test]
    fn boxplot_files_per_scale_with_every_case() {
        let dir = std::env::temp_dir().join(format!("daemon-study-box-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut trials = study();
        // one I1 outlier in C3: 50 50 50 50 100
        for (k, i1) in [(3, 50.0), (4, 50.0), (5, 50.0), (6, 100.0)] {
            trials.push(trial("C", k, Case::C3, Some(20.0), [i1, 50.0, 50.0, 50.0, 50.0, 50.0]));
        }
        let files = boxplots(&trials, &dir.join("nested")).unwrap();
        let names: Vec<String> = files.iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
        assert_eq!(names, ["tlx_I1.svg", "tlx_I2.svg", "tlx_I3.svg", "tlx_I4.svg", "tlx_I5.svg", "tlx_I6.svg", "tlx_P_o.svg", "t_task.svg"]);
        let titles = ["mental demand", "physical demand", "temporal demand", "performance", "effort", "frustration", "P_o", "T_task"];
        for (p, title) in files.iter().zip(titles) {
            let svg = std::fs::read_to_string(p).unwrap();
            assert!(svg.contains("<svg") && svg.trim_end().ends_with("</svg>"), "{}", p.display());
            assert!(svg.contains(title), "{} lacks its title", p.display());
            for label in ["C1 (S1)", "C3", "C5 (S2)"] {
                assert!(svg.contains(label), "{} lacks `{label}`", p.display());
            }
            assert!(!svg.contains("C2") && !svg.contains("C4"), "only the cases present");
            assert!(svg.contains("<rect"), "boxes drawn in {}", p.display());
        }
        let circles = |i: usize| std::fs::read_to_string(&files[i]).unwrap().matches("<circle").count();
        assert_eq!(circles(0), 1, "the one I1 outlier");
        assert_eq!(circles(1), 0);
        assert!(std::fs::read_to_string(&files[0]).unwrap().contains("C3 (n = 5)"));
        // T_task counts the successful trials only
        assert!(std::fs::read_to_string(&files[7]).unwrap().contains("C1 (S1) (n = 2)"));
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(boxplots(&[], &dir).unwrap_err(), "no trials to plot");
    }
}
