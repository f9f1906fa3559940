//! Medians over repeated harness runs (`teleop-latency --median-of run-1.json run-2.json …`):
//! on a shared machine one run proves little, so BENCHMARKS.md quotes the median of each number
//! over the runs, with the per-run values beside it.
//!
//! The result has the shape of one run's JSON — every numeric leaf replaced by the median of
//! that leaf over the runs where it is a number (a `null`, i.e. a NaN the run could not
//! measure, is left out) — plus `median_of`: the files, and each numeric leaf's per-run values
//! by its dotted path. A ratio's median is the median of the per-run ratios, not a ratio of
//! medians. Non-numeric leaves stay as they are when the runs agree, and become the list of
//! per-run values when they differ (the date, the load).

use serde_json::{json, Map, Value};

/// The median of `v` (the mean of the middle two for an even count); `None` if empty.
pub fn median(v: &[f64]) -> Option<f64> {
    Some(crate::stats::median(v)).filter(|m| !m.is_nan())
}

/// Each leaf of `runs` (per-run values, `None` where a run lacks it), by dotted path, in the
/// order the leaves first appear.
fn leaves<'a>(runs: &[&'a Value], path: &str, out: &mut Vec<(String, Vec<Option<&'a Value>>)>) {
    let objects: Vec<Option<&Map<String, Value>>> = runs.iter().map(|v| v.as_object()).collect();
    if objects.iter().any(Option::is_some) && runs.iter().all(|v| v.is_object() || v.is_null()) {
        let mut keys: Vec<&String> = Vec::new();
        for o in objects.iter().flatten() {
            for k in o.keys() {
                if !keys.contains(&k) {
                    keys.push(k);
                }
            }
        }
        for k in keys {
            let sub: Vec<&Value> = objects.iter().map(|o| o.and_then(|o| o.get(k)).unwrap_or(&Value::Null)).collect();
            let p = if path.is_empty() { k.clone() } else { format!("{path}.{k}") };
            leaves(&sub, &p, out);
        }
    } else {
        out.push((path.to_owned(), runs.iter().map(|v| (!v.is_null()).then_some(*v)).collect()));
    }
}

fn insert(tree: &mut Value, path: &str, v: Value) {
    let mut node = tree;
    let parts: Vec<&str> = path.split('.').collect();
    for (i, p) in parts.iter().enumerate() {
        let obj = node.as_object_mut().expect("an object on the way");
        if i + 1 == parts.len() {
            obj.insert((*p).to_owned(), v);
            return;
        }
        node = obj.entry((*p).to_owned()).or_insert_with(|| json!({}));
    }
}

/// The medians of `runs` (see the module doc); `files` name them in `median_of`.
pub fn medians(runs: &[Value], files: &[String]) -> Value {
    let refs: Vec<&Value> = runs.iter().collect();
    let mut ls = Vec::new();
    leaves(&refs, "", &mut ls);
    let mut tree = json!({});
    let mut values = Map::new();
    for (path, vals) in ls {
        if path.is_empty() {
            continue;
        }
        let nums: Vec<Option<f64>> = vals.iter().map(|v| v.and_then(Value::as_f64).filter(|x| x.is_finite())).collect();
        let numeric = vals.iter().flatten().all(|v| v.is_number()) && nums.iter().any(Option::is_some);
        let v = if numeric {
            let finite: Vec<f64> = nums.iter().flatten().copied().collect();
            values.insert(path.clone(), json!(nums));
            json!(median(&finite))
        } else {
            let present: Vec<&Value> = vals.iter().flatten().copied().collect();
            match present.first() {
                None => Value::Null,
                Some(first) if present.iter().all(|v| v == first) && present.len() == vals.len() => (*first).clone(),
                Some(_) => json!(vals),
            }
        };
        insert(&mut tree, &path, v);
    }
    tree["median_of"] = json!({ "runs": runs.len(), "files": files, "values": values });
    tree
}

/// The numbers the issue sets targets for, with their target, by dotted path.
const HEADLINE: [(&str, &str); 27] = [
    ("ratios.stack_over_raw_p99", "≤ 1.25"),
    ("ratios.stack_over_raw_p50", ""),
    ("ratios.ros1_over_stack_p99", "≥ 10"),
    ("ratios.ros1_rospy_over_stack_p99", "≥ 10"),
    ("ratios.jitter_over_cyclictest_p999", "≤ 1.2"),
    ("paced.ratios.stack_over_raw_p99", "≤ 1.25"),
    ("paced.ratios.ros1_over_stack_p99", "≥ 10"),
    ("paced.ratios.ros1_rospy_over_stack_p99", "≥ 10"),
    ("stack_us.p50", ""),
    ("stack_us.p99", ""),
    ("raw_iceoryx2_us.p50", ""),
    ("raw_iceoryx2_us.p99", ""),
    ("ros1_us.p99", ""),
    ("ros1_rospy_us.p99", ""),
    ("paced.stack_us.p99", ""),
    ("paced.raw_iceoryx2_us.p99", ""),
    ("jitter_us.p999", ""),
    ("cyclictest_us.p999", ""),
    ("robot_command_us.sim_step.p50", ""),
    ("robot_command_us.ros1_step.p50", ""),
    ("robot_command_us.sim_sample_age.p50", ""),
    ("resources.haptic-driver.cpu_percent_of_one_core", "≤ 5"),
    ("resources.teleopd.cpu_percent_of_one_core", "≤ 5"),
    ("resources.robot-proxy.cpu_percent_of_one_core", "≤ 5"),
    ("resources.haptic-driver.peak_rss_mib", "≤ 20"),
    ("resources.teleopd.peak_rss_mib", "≤ 20"),
    ("resources.robot-proxy.peak_rss_mib", "≤ 20"),
];

fn num(v: f64) -> String {
    if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else if v.abs() >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// A markdown report of `medians(...)`: the targeted numbers first, then every numeric leaf.
pub fn markdown(m: &Value) -> String {
    let values = m["median_of"]["values"].as_object().cloned().unwrap_or_default();
    let runs = m["median_of"]["runs"].as_u64().unwrap_or(0);
    let line = |path: &str, target: &str| -> Option<String> {
        let per_run: Vec<Option<f64>> = serde_json::from_value(values.get(path)?.clone()).ok()?;
        let med = per_run.iter().flatten().copied().collect::<Vec<_>>();
        let med = median(&med)?;
        let cells: Vec<String> = per_run.iter().map(|v| v.map(num).unwrap_or_else(|| "–".into())).collect();
        let t = if target.is_empty() { String::new() } else { format!(" | {target}") };
        Some(format!("| `{path}` | **{}**{t} | {} |", num(med), cells.join(", ")))
    };
    let mut s = format!("Medians over {runs} runs of `teleop-latency` (µs, %, MiB; a ratio's median is the median of the per-run ratios).\n\n");
    s += "| number | median | target | per run |\n|---|---|---|---|\n";
    for (p, t) in HEADLINE {
        if let Some(l) = line(p, if t.is_empty() { "–" } else { t }) {
            s += &l;
            s.push('\n');
        }
    }
    s += "\nAll measured numbers:\n\n| number | median | per run |\n|---|---|---|\n";
    // the settings and the machine are the same in every run; the JSON keeps them
    for p in values.keys().filter(|p| !["settings.", "machine.", "load_average.", "haptic.realtime."].iter().any(|k| p.starts_with(k))) {
        if let Some(l) = line(p, "") {
            s += &l;
            s.push('\n');
        }
    }
    let files: Vec<String> = m["median_of"]["files"].as_array().into_iter().flatten().filter_map(|f| f.as_str().map(str::to_owned)).collect();
    s += &format!("\nRuns: {}\n", files.join(", "));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_even_and_empty() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(median(&[7.5]), Some(7.5));
        assert_eq!(median(&[]), None);
    }

    #[test]
    fn numeric_leaves_become_medians_and_nulls_are_left_out() {
        let runs = vec![
            json!({"stack_us": {"p50": 10.0, "p99": 30.0}, "ratios": {"r": 1.0}, "machine": {"kernel": "k", "date": "a"}, "x": null}),
            json!({"stack_us": {"p50": 14.0, "p99": null}, "ratios": {"r": 3.0}, "machine": {"kernel": "k", "date": "b"}, "x": null}),
            json!({"stack_us": {"p50": 12.0, "p99": 50.0}, "ratios": {"r": 2.5}, "machine": {"kernel": "k", "date": "c"}, "x": null}),
        ];
        let m = medians(&runs, &["1.json".into(), "2.json".into(), "3.json".into()]);
        assert_eq!(m["stack_us"]["p50"], json!(12.0));
        // the run that could not measure it does not count
        assert_eq!(m["stack_us"]["p99"], json!(40.0));
        assert_eq!(m["ratios"]["r"], json!(2.5));
        assert_eq!(m["machine"]["kernel"], json!("k"));
        assert_eq!(m["machine"]["date"], json!(["a", "b", "c"]));
        assert_eq!(m["x"], Value::Null);
        assert_eq!(m["median_of"]["runs"], json!(3));
        assert_eq!(m["median_of"]["values"]["stack_us.p99"], json!([30.0, null, 50.0]));
        assert_eq!(m["median_of"]["files"], json!(["1.json", "2.json", "3.json"]));
    }

    #[test]
    fn a_key_only_some_runs_have_and_arrays_are_kept_per_run() {
        let runs = vec![
            json!({"resources": {"teleopd": {"cpu": 8.0}}, "load": [0.5, 0.4]}),
            json!({"resources": null, "load": [0.7, 0.4]}),
            json!({"resources": {"teleopd": {"cpu": 6.0}}, "load": [0.5, 0.4]}),
        ];
        let m = medians(&runs, &[]);
        assert_eq!(m["resources"]["teleopd"]["cpu"], json!(7.0));
        assert_eq!(m["median_of"]["values"]["resources.teleopd.cpu"], json!([8.0, null, 6.0]));
        assert_eq!(m["load"], json!([[0.5, 0.4], [0.7, 0.4], [0.5, 0.4]]));
    }

    #[test]
    fn markdown_lists_the_targets_first_with_per_run_values() {
        let runs = vec![
            json!({"ratios": {"stack_over_raw_p99": 0.9}, "resources": {"teleopd": {"peak_rss_mib": 15.5}}}),
            json!({"ratios": {"stack_over_raw_p99": 1.3}, "resources": {"teleopd": {"peak_rss_mib": 16.0}}}),
            json!({"ratios": {"stack_over_raw_p99": null}, "resources": {"teleopd": {"peak_rss_mib": 15.0}}}),
        ];
        let md = markdown(&medians(&runs, &["a.json".into(), "b.json".into(), "c.json".into()]));
        assert!(md.contains("| `ratios.stack_over_raw_p99` | **1.10** | ≤ 1.25 | 0.90, 1.30, – |"), "{md}");
        assert!(md.contains("| `resources.teleopd.peak_rss_mib` | **15.5** | ≤ 20 | 15.5, 16.0, 15.0 |"), "{md}");
        assert!(md.find("≤ 1.25").unwrap() < md.find("All measured numbers").unwrap());
        assert!(md.contains("Runs: a.json, b.json, c.json"));
        let m = medians(&[json!({"settings": {"seconds": 20.0}, "stack_us": {"p50": 12.0}})], &[]);
        let md = markdown(&m);
        assert!(md.contains("`stack_us.p50`") && !md.contains("settings.seconds"), "{md}");
        assert_eq!(m["settings"]["seconds"], json!(20.0));
    }
}
