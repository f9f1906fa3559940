//! One trial of one participant, its CSV form and the checks of every field.

use super::*;

/// (NaN where a figure is missing or the task did not complete).
pub use crate::task::TaskSummary as TaskResult;

impl TaskResult {
    /// Reads `summary["task"]`. Numbers may be `null` (JSON has no NaN) except `t_task_s` of a
    /// completed task, which must be a finite number ≥ 0; a not-completed task's time is NaN
    /// whatever the summary says (it is the time bound, not a task time).
    pub fn from_summary(summary: &serde_json::Value) -> Result<TaskResult, String> {
        let task = summary.get("task").filter(|t| t.is_object()).ok_or("the summary has no `task` object")?;
        let completed = task.get("completed").and_then(|v| v.as_bool()).ok_or("`task.completed` must be true or false")?;
        let count = |k: &str| task.get(k).and_then(|v| v.as_u64()).ok_or_else(|| format!("`task.{k}` must be a whole number ≥ 0"));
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
            // (absent from summaries written before it was measured)
            handover_s: number("handover_s").map(|v| if v.is_nan() { 0.0 } else { v })?,
            phase_s: match task.get("phase_s") {
                None | Some(serde_json::Value::Null) => [0.0; 4],
                Some(v) => serde_json::from_value(v.clone()).map_err(|_| "`task.phase_s` must be four numbers".to_string())?,
            },
            // the haptic driver's (top level in a demo summary, in `task` in a lockstep run's)
            feel: match task.get("feel").or_else(|| summary.get("feel")) {
                None | Some(serde_json::Value::Null) => Default::default(),
                Some(v) => serde_json::from_value(v.clone()).map_err(|e| format!("`feel`: {e}"))?,
            },
            hand: match task.get("hand").or_else(|| summary.get("hand")) {
                None | Some(serde_json::Value::Null) => Default::default(),
                Some(v) => serde_json::from_value(v.clone()).map_err(|e| format!("`hand`: {e}"))?,
            },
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
    pub fn new(participant: &str, trial: u32, case: Case, world: &str, task: &TaskResult, ratings: [f64; SCALES], started_utc: &str) -> Result<Trial, String> {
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
        (true, _) if !(t.is_finite() && t >= 0.0) => Err(format!("a successful trial needs a finite task time ≥ 0 (got {t})")),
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
        let whole = |c: usize| -> Result<u64, String> { cells[c].parse::<u64>().map_err(|_| at(c, format!("`{}` is not a whole number ≥ 0", cells[c]))) };
        let number = |c: usize| -> Result<f64, String> { cells[c].parse::<f64>().map_err(|_| at(c, format!("`{}` is not a number", cells[c]))) };
        let participant = cells[0];
        check_participant(participant).map_err(|e| at(0, e))?;
        let trial =
            cells[1].parse::<u32>().ok().filter(|&t| t >= 1).ok_or_else(|| at(1, format!("`{}` is not a trial index (a whole number from 1)", cells[1])))?;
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
