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
        handover_s: 0.0,
        phase_s: [0.0; 4],
        feel: Default::default(),
        hand: Default::default(),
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
    assert_eq!(t.to_csv_line(), format!("P01,2,S2,default,64.25,true,1,3,80,75,90,60,85,95,{},2024-05-01T09:30:00Z", 485.0 / 6.0));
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
        ("case", "C9", "line 4, column `case`: unknown case `C9`: expected one of S1, S2, S3, C1, C2, C3, C4, C5"),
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
        (
            "started_utc",
            "2024-02-30T00:00:00Z",
            "line 4, column `started_utc`: `2024-02-30T00:00:00Z` is not an RFC 3339 UTC time to the second (like 2024-05-01T09:30:00Z)",
        ),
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
        TaskResult {
            completed: true,
            t_task_s: 63.5,
            mode_switches: 4,
            collisions: 0,
            min_obstacle_distance_m: 0.31,
            peak_force_n: 2.9,
            handover_s: 0.0,
            phase_s: [0.0; 4],
            feel: Default::default(),
            hand: Default::default()
        }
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
    let expect: Vec<(Case, String)> =
        [(Case::S1, 0), (Case::S1, 1), (Case::S2, 0), (Case::S2, 1)].iter().cycle().take(8).map(|(c, w)| (*c, worlds()[*w].clone())).collect();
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

fn session(order: &[(Case, String)], start: usize, input: &str, csv: &mut Csv, run: &mut Run) -> (Result<SessionOutcome, String>, String) {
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
    assert!(md.contains("Paper, Table 3: T_task S1 82.5 s / S2 64.4 s simulated, 75.6 / 56.3 s real; P_o 80.7 / 60.2 simulated, 83.3 / 62.5 real."));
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
    assert_eq!(b, BoxStats { n: 10, q1: 3.25, median: 5.5, q3: 7.75, whisker_lo: 1.0, whisker_hi: 9.0, outliers: vec![100.0] });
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
