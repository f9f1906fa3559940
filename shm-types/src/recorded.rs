//! The samples as recordings carry them: one JSON object per sample, with a JSON schema per
//! sample type, under one topic per service leaf (`stylus`, `force`, `robot_command`,
//! `robot_feedback`, `haptic_stats`, `laser`, `sim/truth`, `sim/world`, and with the stations
//! apart `link/status`).
//!
//! Each message is the sample's fields by name, preceded by `timestamp` = the sample's stamp as
//! `{"sec", "nsec"}` (CLOCK_MONOTONIC: the same epoch as the recording's log times), the shape
//! Foxglove and Lichtblick read as a time. Reserved fields are left out. The schema is derived
//! from the serialised form of an example sample, so it cannot drift from the messages: every
//! property typed (`integer`, `number`, `object` with `properties`, `array` with `items`), no
//! `null` and no unions, which is the subset Lichtblick parses.

use crate::ipc::Sample;
use crate::{ForceCommand, HapticStats, LaserScan, LinkStatus, RobotCommand, RobotFeedback, SimTruth, SimWorld, StylusState};
use serde::de::DeserializeOwned;
use serde::ser::SerializeStruct;
use serde::{Deserialize, Serialize, Serializer};
use serde_json::{json, Map, Value};

/// A sample type that recordings carry.
pub trait Recorded: Sample + Serialize + DeserializeOwned {
    /// the topic: the service's leaf name
    const TOPIC: &'static str;
    /// the schema's name
    const SCHEMA_NAME: &'static str;
    /// A sample with every field present (arrays non-empty), from which the schema is derived.
    fn example() -> Self;
}

macro_rules! recorded {
    ($($t:ty => $topic:literal, $schema:literal);* $(;)?) => {$(
        impl Recorded for $t {
            const TOPIC: &'static str = $topic;
            const SCHEMA_NAME: &'static str = $schema;
            fn example() -> Self {
                Self::default()
            }
        }
    )*};
}

recorded! {
    StylusState => "stylus", "teleop.StylusState";
    ForceCommand => "force", "teleop.ForceCommand";
    RobotCommand => "robot_command", "teleop.RobotCommand";
    RobotFeedback => "robot_feedback", "teleop.RobotFeedback";
    HapticStats => "haptic_stats", "teleop.HapticStats";
    SimTruth => "sim/truth", "teleop.SimTruth";
    LinkStatus => "link/status", "teleop.LinkStatus";
}

impl Recorded for LaserScan {
    const TOPIC: &'static str = "laser";
    const SCHEMA_NAME: &'static str = "teleop.LaserScan";
    fn example() -> Self {
        LaserScan { beams: 1, ..Default::default() }
    }
}

impl Recorded for SimWorld {
    const TOPIC: &'static str = "sim/world";
    const SCHEMA_NAME: &'static str = "teleop.SimWorld";
    fn example() -> Self {
        SimWorld::default()
    }
}

/// Every topic a recording may hold.
pub const TOPICS: [&str; 9] = [
    StylusState::TOPIC,
    ForceCommand::TOPIC,
    RobotCommand::TOPIC,
    RobotFeedback::TOPIC,
    HapticStats::TOPIC,
    LaserScan::TOPIC,
    SimTruth::TOPIC,
    SimWorld::TOPIC,
    LinkStatus::TOPIC,
];

/// `{"sec", "nsec"}` of a stamp in ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    pub sec: u32,
    pub nsec: u32,
}

impl Time {
    pub fn of(ns: u64) -> Self {
        Self { sec: (ns / 1_000_000_000) as u32, nsec: (ns % 1_000_000_000) as u32 }
    }
}

#[derive(Serialize)]
struct Stamped<'a, T: Serialize> {
    timestamp: Time,
    #[serde(flatten)]
    sample: &'a T,
}

/// Appends the JSON message of `s` to `out`.
pub fn write_json<T: Recorded>(s: &T, out: &mut Vec<u8>) -> serde_json::Result<()> {
    serde_json::to_writer(out, &Stamped { timestamp: Time::of(s.stamp_ns()), sample: s })
}

/// The JSON message of `s`.
pub fn to_json<T: Recorded>(s: &T) -> String {
    let mut v = Vec::with_capacity(512);
    // serialising plain numbers and arrays cannot fail
    let _ = write_json(s, &mut v);
    String::from_utf8(v).unwrap_or_default()
}

/// A sample back from its JSON message (the `timestamp` is the stamp again and is skipped).
pub fn from_json<T: Recorded>(data: &[u8]) -> serde_json::Result<T> {
    serde_json::from_slice(data)
}

/// The JSON schema of `T`'s messages (see the module docs).
pub fn schema<T: Recorded>() -> String {
    let example = serde_json::from_str::<Value>(&to_json(&T::example())).unwrap_or(Value::Null);
    let mut root = schema_of(&example);
    if let Value::Object(m) = &mut root {
        m.insert("title".into(), json!(T::SCHEMA_NAME));
        m.insert("$schema".into(), json!("https://json-schema.org/draft/2020-12/schema"));
    }
    root.to_string()
}

fn schema_of(v: &Value) -> Value {
    match v {
        Value::Object(o) => {
            let props: Map<String, Value> = o.iter().map(|(k, v)| (k.clone(), schema_of(v))).collect();
            json!({ "type": "object", "properties": props })
        }
        Value::Array(a) => json!({ "type": "array", "items": a.first().map(schema_of).unwrap_or(json!({ "type": "number" })) }),
        Value::Number(n) if n.is_f64() => json!({ "type": "number" }),
        Value::Number(_) => json!({ "type": "integer" }),
        Value::Bool(_) => json!({ "type": "boolean" }),
        Value::String(_) => json!({ "type": "string" }),
        Value::Null => json!({ "type": "number" }),
    }
}

// The scan's JSON carries only the beams in use.
impl Serialize for LaserScan {
    fn serialize<S: Serializer>(&self, ser: S) -> Result<S::Ok, S::Error> {
        let mut s = ser.serialize_struct("LaserScan", 9)?;
        s.serialize_field("seq", &self.seq)?;
        s.serialize_field("stamp_ns", &self.stamp_ns)?;
        s.serialize_field("status", &self.status)?;
        s.serialize_field("beams", &self.beams)?;
        s.serialize_field("mount", &self.mount)?;
        s.serialize_field("angle_min", &self.angle_min)?;
        s.serialize_field("angle_increment", &self.angle_increment)?;
        s.serialize_field("range_min", &self.range_min)?;
        s.serialize_field("range_max", &self.range_max)?;
        s.serialize_field("ranges", self.ranges())?;
        s.end()
    }
}

#[derive(Deserialize)]
struct ScanJson {
    seq: u64,
    stamp_ns: u64,
    status: u32,
    mount: [f64; 3],
    angle_min: f64,
    angle_increment: f64,
    range_min: f64,
    range_max: f64,
    ranges: Vec<f64>,
}

impl<'de> Deserialize<'de> for LaserScan {
    fn deserialize<D: serde::Deserializer<'de>>(de: D) -> Result<Self, D::Error> {
        let j = ScanJson::deserialize(de)?;
        if j.ranges.len() > LaserScan::MAX_BEAMS {
            return Err(serde::de::Error::custom(format!("{} beams, at most {}", j.ranges.len(), LaserScan::MAX_BEAMS)));
        }
        let mut s = LaserScan {
            seq: j.seq,
            stamp_ns: j.stamp_ns,
            status: j.status,
            beams: j.ranges.len() as u32,
            mount: j.mount,
            angle_min: j.angle_min,
            angle_increment: j.angle_increment,
            range_min: j.range_min,
            range_max: j.range_max,
            ..Default::default()
        };
        s.ranges[..j.ranges.len()].copy_from_slice(&j.ranges);
        Ok(s)
    }
}

// The world's JSON carries its text as a string.
impl Serialize for SimWorld {
    fn serialize<S: Serializer>(&self, ser: S) -> Result<S::Ok, S::Error> {
        let mut s = ser.serialize_struct("SimWorld", 4)?;
        s.serialize_field("seq", &self.seq)?;
        s.serialize_field("stamp_ns", &self.stamp_ns)?;
        s.serialize_field("status", &self.status)?;
        s.serialize_field("text", self.text())?;
        s.end()
    }
}

#[derive(Deserialize)]
struct WorldJson {
    seq: u64,
    stamp_ns: u64,
    status: u32,
    text: String,
}

impl<'de> Deserialize<'de> for SimWorld {
    fn deserialize<D: serde::Deserializer<'de>>(de: D) -> Result<Self, D::Error> {
        let j = WorldJson::deserialize(de)?;
        if j.text.len() > SimWorld::CAPACITY {
            return Err(serde::de::Error::custom(format!("a world of {} bytes, at most {}", j.text.len(), SimWorld::CAPACITY)));
        }
        let mut w = SimWorld { seq: j.seq, stamp_ns: j.stamp_ns, status: j.status, len: j.text.len() as u32, ..Default::default() };
        w.text[..j.text.len()].copy_from_slice(j.text.as_bytes());
        Ok(w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Xi;

    /// Every property of `msg` is in `schema` with its type, and every property of the schema is
    /// in the message.
    fn conforms(msg: &Value, schema: &Value, path: &str) {
        let ty = schema["type"].as_str().unwrap_or_else(|| panic!("{path}: no type in {schema}"));
        match msg {
            Value::Object(o) => {
                assert_eq!(ty, "object", "{path}");
                let props = schema["properties"].as_object().unwrap();
                assert_eq!(props.len(), o.len(), "{path}: {:?} vs {:?}", props.keys().collect::<Vec<_>>(), o.keys().collect::<Vec<_>>());
                for (k, v) in o {
                    conforms(v, &props[k], &format!("{path}.{k}"));
                }
            }
            Value::Array(a) => {
                assert_eq!(ty, "array", "{path}");
                for v in a {
                    conforms(v, &schema["items"], &format!("{path}[]"));
                }
            }
            Value::Number(n) if n.is_f64() => assert_eq!(ty, "number", "{path}"),
            Value::Number(_) => assert!(ty == "integer" || ty == "number", "{path}: {ty}"),
            Value::String(_) => assert_eq!(ty, "string", "{path}"),
            other => panic!("{path}: unexpected {other}"),
        }
    }

    fn round_trip<T: Recorded + PartialEq + std::fmt::Debug>(s: T) {
        let text = to_json(&s);
        let schema: Value = serde_json::from_str(&schema::<T>()).unwrap();
        assert_eq!(schema["type"], "object");
        conforms(&serde_json::from_str(&text).unwrap(), &schema, T::TOPIC);
        assert!(!schema.to_string().contains("null"), "{}: no null types", T::TOPIC);
        let back: T = from_json(text.as_bytes()).unwrap();
        assert_eq!(back, s, "{}", T::TOPIC);
    }

    #[test]
    fn every_sample_round_trips_and_matches_its_schema() {
        let xi = Xi { xi_v: 0.25, xi_omega: 0.5, xi_theta: 0.5, xi_r: 0.75, xi_h: 1.0 };
        round_trip(StylusState {
            seq: 3,
            stamp_ns: 1_500_000_123,
            status: 1,
            buttons: 2,
            engagement: crate::Engagement::Engaged as u32,
            _reserved: 0,
            joints: [0.1; 6],
            p_m: [0.01, -0.02, 0.03],
            q_m: [0.1, 0.2, 0.3],
        });
        round_trip(ForceCommand { seq: 4, stamp_ns: 2_000_000_001, status: 1, stylus_seq: 3, f_e: [0.5, -0.25, 1.0], xi, ..Default::default() });
        round_trip(RobotCommand { seq: 5, stamp_ns: 7, status: 4, mode: 3, stylus_seq: 3, eta: [0.1, -0.2], q_s: [0.1, 0.3, 0.2], gripper: 0.01, xi });
        round_trip(RobotFeedback {
            seq: 6,
            stamp_ns: 8,
            status: 17,
            d: 1.5,
            arm_joints: [0.1, 0.2, 0.3, 0.4, 0.5],
            odom: [1.0, 2.0, 0.5],
            ..Default::default()
        });
        round_trip(HapticStats { seq: 1, stamp_ns: 9, ticks: 1000, period_p99_us: 1020.5, ..Default::default() });
        round_trip(SimTruth {
            seq: 2,
            stamp_ns: 10,
            stage: 1,
            steps: 1,
            route_len: 2,
            age_us: 170_000,
            route: [[1.0, 2.0], [3.0, 4.0], [0.0; 2], [0.0; 2]],
            xi,
            ..Default::default()
        });
        let mut scan =
            LaserScan { seq: 3, stamp_ns: 11, beams: 3, mount: [0.3, 0.0, 0.0], angle_min: -2.0, angle_increment: 0.01, range_max: 5.6, ..Default::default() };
        scan.ranges[..3].copy_from_slice(&[1.0, 0.0, 2.5]);
        round_trip(scan);
        round_trip(LaserScan::default());
        round_trip(SimWorld { seq: 1, stamp_ns: 12, ..SimWorld::of_text("start = { x = 1.0, y = 2.0 }\n").unwrap() });
        round_trip(LinkStatus {
            seq: 2,
            stamp_ns: 13,
            up: 1,
            rtt_ms: 301.5,
            rtt_min_ms: 300.25,
            loss: 0.02,
            offset_ms: -1.5,
            pace_scale: 0.5,
            queue_ms: 12.0,
            refused: 3,
            ..Default::default()
        });
    }

    #[test]
    fn the_stamp_is_a_time_and_reserved_fields_are_left_out() {
        let f = ForceCommand { stamp_ns: 12_000_000_345, _reserved: 9, ..Default::default() };
        let v: Value = serde_json::from_str(&to_json(&f)).unwrap();
        assert_eq!(v["timestamp"], json!({ "sec": 12, "nsec": 345 }));
        assert!(v.get("_reserved").is_none());
        let scan = LaserScan { beams: 2, ..Default::default() };
        let v: Value = serde_json::from_str(&to_json(&scan)).unwrap();
        assert_eq!(v["ranges"].as_array().unwrap().len(), 2, "only the beams in use");
        let too_many = format!(
            r#"{{"seq":1,"stamp_ns":1,"status":0,"mount":[0,0,0],"angle_min":0,"angle_increment":0,"range_min":0,"range_max":1,"ranges":[{}]}}"#,
            vec!["0"; 1082].join(",")
        );
        assert!(from_json::<LaserScan>(too_many.as_bytes()).is_err());
    }

    #[test]
    fn a_picture_recorded_before_it_carried_its_lag_reads_back_with_none() {
        let mut v: Value = serde_json::from_str(&to_json(&SimTruth { seq: 4, stamp_ns: 5, age_us: 9, ..Default::default() })).unwrap();
        v.as_object_mut().unwrap().remove("age_us").expect("recorded now");
        let old: SimTruth = from_json(v.to_string().as_bytes()).unwrap();
        assert_eq!((old.seq, old.age_us), (4, 0));
    }
}
