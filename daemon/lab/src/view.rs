//! What the live view shows, apart from its server (`teleopd view`, in the binary): the scene
//! (the world the simulator published on `sim/world`, and the robot's fixed geometry), one frame
//! of the newest samples with what is derived from them (the arm in its plane, the objects where
//! they are now, the task phase and clock), and a recording loaded for replay. Pure: no threads,
//! no sockets, no shared memory.
//!
//! Frames are JSON objects the page draws (`type`: `scene`, `frame`, `scan`); each sample in
//! them is its recorded JSON form (`shm_types::recorded`), stamps included, so the page can tell
//! how old what it draws is.

use crate::stack::StackConfig;
use crate::task::{Phase, TaskClock};
use anyhow::{bail, Context, Result};
use robot_proxy::kinematics::{fk, YouBotParams};
use robot_proxy::sim::world::{Shape, World};
use serde_json::{json, Value};
use shm_types::ipc::Sample;
use shm_types::recorded::{self, Recorded};
use shm_types::{driver_status, ForceCommand, HapticStats, LaserScan, LinkStatus, MapperStatus, RobotCommand, RobotFeedback, SimTruth, SimWorld, StylusState};
use std::collections::{BTreeMap, VecDeque};
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

/// The robot's fixed geometry the page needs: from the stack's configuration, the simulator's
/// keys with the simulator and the ros1 keys without it.
#[derive(Debug, Clone)]
pub struct Geometry {
    pub youbot: YouBotParams,
    pub sim_footprint: [f64; 2],
    pub sim_arm_mount: [f64; 3],
    pub ros1_footprint: [f64; 2],
    pub ros1_arm_mount: [f64; 3],
}

impl Geometry {
    pub fn of(cfg: &StackConfig) -> Self {
        let r = &cfg.robot;
        Self {
            youbot: r.youbot.clone(),
            sim_footprint: r.sim.footprint,
            sim_arm_mount: r.sim.arm_mount,
            ros1_footprint: r.ros1.footprint,
            ros1_arm_mount: r.ros1.arm_mount,
        }
    }

    fn base(&self, simulated: bool) -> ([f64; 2], [f64; 3]) {
        if simulated {
            (self.sim_footprint, self.sim_arm_mount)
        } else {
            (self.ros1_footprint, self.ros1_arm_mount)
        }
    }
}

/// The scene message: the world (if a simulator published one) and the robot's geometry.
pub fn scene_json(world: Option<&World>, geo: &Geometry, source: &Value) -> String {
    let world = world.map(|w| {
        let walls: Vec<Value> = w.walls.iter().map(|s| json!([s.a, s.b])).collect();
        let obstacles: Vec<Value> = w
            .obstacles
            .iter()
            .map(|o| match &o.shape {
                Shape::Circle { c, radius } => json!({ "circle": [c[0], c[1], radius], "height": o.height }),
                Shape::Polygon { points } => json!({ "polygon": points, "height": o.height }),
            })
            .collect();
        let objects: Vec<Value> = w.objects.iter().map(|o| json!({ "name": o.name, "x": o.x, "y": o.y, "size": o.size, "top": o.top })).collect();
        let places: Vec<Value> = w.places.iter().map(|p| json!({ "name": p.name, "x": p.x, "y": p.y, "radius": p.radius, "surface": p.surface })).collect();
        let task: Vec<Value> = w.task.iter().map(|t| json!({ "object": t.object, "place": t.place })).collect();
        json!({ "start": w.start, "walls": walls, "obstacles": obstacles, "objects": objects, "places": places, "task": task })
    });
    let (sim_fp, sim_mount) = geo.base(true);
    let (ros_fp, ros_mount) = geo.base(false);
    json!({
        "type": "scene",
        "world": world,
        "robot": { "sim": { "footprint": sim_fp, "arm_mount": sim_mount }, "ros1": { "footprint": ros_fp, "arm_mount": ros_mount } },
        "source": source,
    })
    .to_string()
}

/// The newest sample of each channel, and what is tracked across them.
#[derive(Debug, Clone, Default)]
pub struct Latest {
    pub stylus: Option<StylusState>,
    pub force: Option<ForceCommand>,
    pub cmd: Option<RobotCommand>,
    pub fb: Option<RobotFeedback>,
    pub truth: Option<SimTruth>,
    pub stats: Option<HapticStats>,
    /// the link to the robot's station (the stations apart)
    pub link: Option<shm_types::LinkStatus>,
    pub clock: TaskClock,
    /// without a simulator: the stamp of the first command of a working mapper
    pub first_running_cmd_ns: Option<u64>,
    /// the commands sent lately (seq, stamp, η), for where the robot will be once they arrive
    pub sent: VecDeque<(u64, u64, [f64; 2])>,
}

/// commands kept for the prediction: at 200 Hz, 5 s (a round trip of seconds fits)
const SENT: usize = 1000;
/// the last command counts as held this long (teleopd's period at 200 Hz), ns
const LAST_HELD_NS: u64 = 5_000_000;

/// Where a unicycle at `pose` (x, y, yaw) ends up after the commands `after` the one numbered
/// `applied`, each held until the next one's stamp: the base's motion the robot has been sent but
/// not yet shown. Commands that do not drive (the mapper held) move nothing.
pub fn predicted(pose: [f64; 3], applied: u64, sent: &VecDeque<(u64, u64, [f64; 2])>) -> [f64; 3] {
    let mut p = pose;
    let pending: Vec<_> = sent.iter().filter(|(seq, _, _)| *seq > applied).collect();
    for (i, (_, stamp, eta)) in pending.iter().enumerate() {
        let until = pending.get(i + 1).map_or(stamp + LAST_HELD_NS, |n| n.1);
        let dt = until.saturating_sub(*stamp) as f64 * 1e-9;
        let (v, w) = (eta[0], eta[1]);
        // exact on an arc, the straight line when ω ≈ 0
        if w.abs() < 1e-9 {
            p[0] += v * dt * p[2].cos();
            p[1] += v * dt * p[2].sin();
        } else {
            let th = p[2] + w * dt;
            p[0] += v / w * (th.sin() - p[2].sin());
            p[1] -= v / w * (th.cos() - p[2].cos());
            p[2] = th;
        }
    }
    p
}

fn running(status: u32) -> bool {
    status == MapperStatus::Running as u32 || status == MapperStatus::Resuming as u32
}

impl Latest {
    pub fn on_cmd(&mut self, c: RobotCommand) {
        if self.first_running_cmd_ns.is_none() && running(c.status) {
            self.first_running_cmd_ns = Some(c.stamp_ns);
        }
        if self.sent.len() == SENT {
            self.sent.pop_front();
        }
        self.sent.push_back((c.seq, c.stamp_ns, if running(c.status) { c.eta } else { [0.0; 2] }));
        self.cmd = Some(c);
    }

    pub fn on_truth(&mut self, t: SimTruth) {
        self.clock.on_truth(&t);
        self.truth = Some(t);
    }

    /// The frame message (without the send time, which the server adds per client).
    pub fn frame_json(&self, geo: &Geometry, world: Option<&World>, extra: Option<Value>) -> String {
        let v = |s: Option<Value>| s.unwrap_or(Value::Null);
        let truth = self.truth.map(|t| {
            let mut v = sample_value(&t);
            v["route"] = json!(t.route[..(t.route_len as usize).min(SimTruth::MAX_ROUTE)]);
            v
        });
        let mut f = json!({
            "type": "frame",
            "stylus": v(self.stylus.as_ref().map(sample_value)),
            "force": v(self.force.as_ref().map(sample_value)),
            "cmd": v(self.cmd.as_ref().map(sample_value)),
            "fb": v(self.fb.as_ref().map(sample_value)),
            "truth": v(truth),
            "stats": v(self.stats.as_ref().map(sample_value)),
            "link": v(self.link.as_ref().and_then(|l| serde_json::to_value(l).ok())),
            "robot": self.robot(geo, world),
            "task": self.task(),
        });
        if let Some(e) = extra {
            f["replay"] = e;
        }
        f.to_string()
    }

    fn task(&self) -> Value {
        match &self.truth {
            Some(t) => {
                let phase = Phase::of(t);
                json!({
                    "phase": phase.name(),
                    "step": (t.stage + 1).min(t.steps),
                    "steps": t.steps,
                    "clock_s": self.clock.seconds(),
                    "completed": self.clock.completed(),
                    "joined_late": self.clock.joined_late,
                })
            }
            None => {
                let clock = match (self.first_running_cmd_ns, &self.cmd) {
                    (Some(t0), Some(c)) => Some(c.stamp_ns.saturating_sub(t0) as f64 * 1e-9),
                    _ => None,
                };
                json!({ "phase": Value::Null, "clock_s": clock, "completed": false, "joined_late": false })
            }
        }
    }

    /// The robot as drawn: its pose in the frame drawn (the world with the simulator, the
    /// odometry frame without), the arm's chain in its own plane (r, h from the joint-1 axis
    /// and the arm base) and projected on the floor, the target and what lies under the arm.
    fn robot(&self, geo: &Geometry, world: Option<&World>) -> Value {
        let simulated = self.truth.is_some();
        let (footprint, mount) = geo.base(simulated);
        let pose = match (&self.truth, &self.fb) {
            (Some(t), _) => t.pose,
            (None, Some(fb)) => fb.odom,
            _ => return Value::Null,
        };
        let (s, c) = pose[2].sin_cos();
        let axis = [pose[0] + c * mount[0] - s * mount[1], pose[1] + s * mount[0] + c * mount[1]];
        // where it will be once what was sent arrives (on one host: where it is)
        let ahead = self.fb.map_or(pose, |fb| predicted(pose, fb.command_seq, &self.sent));
        let mut out = json!({
            "frame": if simulated { "world" } else { "odom" },
            "pose": pose,
            "predicted": ahead,
            "footprint": footprint,
            "arm_mount": mount,
            "axis": axis,
        });
        let Some(fb) = &self.fb else { return out };
        let j = fb.arm_joints;
        let p = &geo.youbot;
        let (t2, t23) = (j[1], j[1] + j[2]);
        let p1 = [p.a_1, p.l_s1];
        let p2 = [p1[0] + p.l_s2 * t2.sin(), p1[1] + p.l_s2 * t2.cos()];
        let p3 = [p2[0] + p.l_s3 * t23.sin(), p2[1] + p.l_s3 * t23.cos()];
        let tip = fk(p, &j);
        let chain = [[0.0, 0.0], p1, p2, p3, [tip[1], tip[2]]];
        // joint 1 turns clockwise seen from above (the youBot's URDF axis points down)
        let dir = pose[2] - j[0];
        let (ds, dc) = dir.sin_cos();
        let top: Vec<[f64; 2]> = chain.iter().map(|q| [axis[0] + dc * q[0], axis[1] + ds * q[0]]).collect();
        out["theta1"] = json!(j[0]);
        out["chain"] = json!(chain);
        out["arm_top"] = json!(top);
        out["gripper"] = json!(fb.gripper);
        // the target in the arm's plane
        let target = match &self.truth {
            Some(t) if t.flags & shm_types::truth_flags::COMPLETED == 0 => Some([(t.target[0] - axis[0]).hypot(t.target[1] - axis[1]), t.target[2] - mount[2]]),
            Some(_) => None,
            None if fb.has(driver_status::REACH_KNOWN) || fb.d_st != [0.0; 3] => {
                let a = robot_proxy::kinematics::ee_in_arm_frame(p, &j);
                let q = [a[0] + fb.d_st[0], a[1] + fb.d_st[1], a[2] + fb.d_st[2]];
                Some([q[0].hypot(q[1]), q[2]])
            }
            None => None,
        };
        out["target_rh"] = json!(target);
        if let (Some(w), Some(t)) = (world, &self.truth) {
            // what lies under the arm's plane: the floor and the tables' tops, every 2 cm
            let profile: Vec<[f64; 2]> = (0..=60)
                .map(|k| {
                    let r = k as f64 * 0.02;
                    [r, w.surface_below(axis[0] + dc * r, axis[1] + ds * r, f64::INFINITY) - mount[2]]
                })
                .collect();
            out["profile"] = json!(profile);
            out["objects"] = json!(objects_now(w, t));
            if let Some(step) = w.task.get(t.stage as usize) {
                let o = &w.objects[step.object];
                out["object_size"] = json!(o.size);
            }
        }
        out
    }
}

/// Where each object is now: on its place once its step is done, in the gripper while held,
/// where the truth's target says while it is the current step's, else where the world put it.
fn objects_now(w: &World, t: &SimTruth) -> Vec<Value> {
    let holding = t.flags & shm_types::truth_flags::HOLDING != 0;
    w.objects
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let step = w.task.iter().position(|s| s.object == i);
            let (x, y, held) = match step {
                Some(k) if (k as u32) < t.stage => {
                    let p = &w.places[w.task[k].place];
                    (p.x, p.y, false)
                }
                Some(k) if k as u32 == t.stage && holding => (t.ee[0], t.ee[1], true),
                Some(k) if k as u32 == t.stage => (t.target[0], t.target[1], false),
                _ => (o.x, o.y, false),
            };
            json!({ "x": x, "y": y, "size": o.size, "held": held })
        })
        .collect()
}

fn sample_value<T: Recorded>(s: &T) -> Value {
    serde_json::from_str(&recorded::to_json(s)).unwrap_or(Value::Null)
}

/// The scan message.
pub fn scan_json(s: &LaserScan) -> String {
    let mut v: Value = serde_json::from_str(&recorded::to_json(s)).unwrap_or(Value::Null);
    v["type"] = json!("scan");
    v.to_string()
}

/// The world of a `sim/world` sample, or why it cannot be drawn.
pub fn world_of(w: &SimWorld) -> Result<World> {
    World::from_toml_str(w.text()).map_err(|e| anyhow::anyhow!("the published world does not parse: {}: {}", e.key, e.reason))
}

// ---------------------------------------------------------------------------------------------
// replay

/// A recording, loaded for replay: every channel sorted by stamp. The 1 kHz channels keep one
/// sample per [`REPLAY_PERIOD_NS`] (the page draws at 60 Hz); the others keep every sample.
#[derive(Debug, Default)]
pub struct Recording {
    pub stylus: Vec<StylusState>,
    pub force: Vec<ForceCommand>,
    pub cmd: Vec<RobotCommand>,
    pub fb: Vec<RobotFeedback>,
    pub truth: Vec<SimTruth>,
    pub stats: Vec<HapticStats>,
    pub laser: Vec<Box<LaserScan>>,
    pub world: Vec<Box<SimWorld>>,
    /// the operator station's bridge's view of the link, when the stations were apart
    pub link: Vec<LinkStatus>,
    /// messages per topic in the file (before thinning)
    pub counts: BTreeMap<String, u64>,
    /// first and last log time, ns
    pub t0: u64,
    pub t1: u64,
    /// what was wrong at the end of a file played with `partial`
    pub truncated: Option<String>,
    /// the task clock over the whole run
    pub clock: TaskClock,
    pub first_running_cmd_ns: Option<u64>,
}

/// The thinning of the 1 kHz channels on load, ns.
pub const REPLAY_PERIOD_NS: u64 = 4_000_000;
const MCAP_MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

fn keep<T: Sample>(v: &mut Vec<T>, s: T, thin: bool) {
    if thin && v.last().is_some_and(|l| s.stamp_ns().abs_diff(l.stamp_ns()) < REPLAY_PERIOD_NS) {
        return;
    }
    v.push(s);
}

fn sort<T: Sample>(v: &mut [T]) {
    v.sort_by_key(|s| s.stamp_ns());
}

impl Recording {
    /// Loads a recording of `teleopd run --record FILE.mcap`. A file that is no MCAP, or holds
    /// none of our channels, is an error; so is a truncated one (a crash, a copy in progress)
    /// unless `partial`, which keeps the messages before the break.
    pub fn load(path: &Path, partial: bool) -> Result<Recording> {
        let show = path.display();
        let mut file = std::fs::File::open(path).with_context(|| format!("cannot open {show}"))?;
        let len = file.metadata().map(|m| m.len()).unwrap_or(0);
        let mut head = [0u8; 8];
        if len < 8 || file.read_exact(&mut head).is_err() || &head != MCAP_MAGIC {
            bail!("{show} is not an MCAP recording (it does not start with the MCAP magic bytes)");
        }
        // A finished file ends with the magic too (after the summary and the footer).
        let mut tail = [0u8; 8];
        let complete = len >= 16 && file.seek(SeekFrom::End(-8)).is_ok() && file.read_exact(&mut tail).is_ok() && &tail == MCAP_MAGIC;
        file.seek(SeekFrom::Start(0))?;
        let mut rec = Recording::default();
        let mut broken = None;
        let (mut n, mut first_ok, mut last_ok) = (0u64, u64::MAX, 0u64);
        for item in mcap::io::MessageReader::new(BufReader::with_capacity(1 << 20, file)) {
            let m = match item {
                Ok(m) => m,
                Err(e) => {
                    broken = Some(e.to_string());
                    break;
                }
            };
            n += 1;
            first_ok = first_ok.min(m.log_time);
            last_ok = last_ok.max(m.log_time);
            let topic = m.channel.topic.as_str();
            *rec.counts.entry(topic.to_string()).or_default() += 1;
            if !recorded::TOPICS.contains(&topic) {
                continue;
            }
            if m.channel.message_encoding != "json" {
                bail!("{show}: channel {topic} is encoded as {:?}, not json: not a teleop recording", m.channel.message_encoding);
            }
            let bad = |e: serde_json::Error| anyhow::anyhow!("{show}: a {topic} message at log time {} is not a teleop sample: {e}", m.log_time);
            match topic {
                t if t == StylusState::TOPIC => keep(&mut rec.stylus, recorded::from_json(&m.data).map_err(bad)?, true),
                t if t == ForceCommand::TOPIC => keep(&mut rec.force, recorded::from_json(&m.data).map_err(bad)?, true),
                t if t == RobotCommand::TOPIC => {
                    let c: RobotCommand = recorded::from_json(&m.data).map_err(bad)?;
                    if running(c.status) {
                        rec.first_running_cmd_ns = Some(rec.first_running_cmd_ns.map_or(c.stamp_ns, |t| t.min(c.stamp_ns)));
                    }
                    keep(&mut rec.cmd, c, true)
                }
                t if t == RobotFeedback::TOPIC => keep(&mut rec.fb, recorded::from_json(&m.data).map_err(bad)?, false),
                t if t == SimTruth::TOPIC => keep(&mut rec.truth, recorded::from_json(&m.data).map_err(bad)?, false),
                t if t == HapticStats::TOPIC => keep(&mut rec.stats, recorded::from_json(&m.data).map_err(bad)?, false),
                t if t == LinkStatus::TOPIC => keep(&mut rec.link, recorded::from_json(&m.data).map_err(bad)?, false),
                t if t == LaserScan::TOPIC => rec.laser.push(Box::new(recorded::from_json(&m.data).map_err(bad)?)),
                t if t == SimWorld::TOPIC => {
                    let w: SimWorld = recorded::from_json(&m.data).map_err(bad)?;
                    if rec.world.last().is_none_or(|l| l.text() != w.text()) {
                        rec.world.push(Box::new(w));
                    }
                }
                _ => {}
            }
        }
        if n == 0 {
            match broken {
                Some(e) => bail!("{show} is not a readable MCAP recording: {e}"),
                None => bail!("{show} holds no messages"),
            }
        }
        let ours: u64 = recorded::TOPICS.iter().filter_map(|t| rec.counts.get(*t)).sum();
        if ours == 0 {
            let found: Vec<&String> = rec.counts.keys().collect();
            bail!("{show} is an MCAP file but not a teleop recording: none of its topics {found:?} is one of {:?}", recorded::TOPICS);
        }
        if broken.is_some() || !complete {
            let why = broken.unwrap_or_else(|| "the file ends without its summary and footer".into());
            let msg = format!(
                "{show} is truncated (a crash, or a copy still in progress): {n} complete messages, {:.1} s of the run, then: {why}",
                last_ok.saturating_sub(first_ok) as f64 * 1e-9
            );
            if !partial {
                bail!("{msg}. `--partial` plays the complete part");
            }
            rec.truncated = Some(msg);
        }
        sort(&mut rec.stylus);
        sort(&mut rec.force);
        sort(&mut rec.cmd);
        sort(&mut rec.fb);
        sort(&mut rec.truth);
        sort(&mut rec.stats);
        sort(&mut rec.link);
        rec.laser.sort_by_key(|s| s.stamp_ns);
        for t in &rec.truth {
            rec.clock.on_truth(t);
        }
        let firsts = [
            rec.stylus.first().map(|s| s.stamp_ns),
            rec.force.first().map(|s| s.stamp_ns),
            rec.cmd.first().map(|s| s.stamp_ns),
            rec.fb.first().map(|s| s.stamp_ns),
            rec.truth.first().map(|s| s.stamp_ns),
        ];
        let lasts = [
            rec.stylus.last().map(|s| s.stamp_ns),
            rec.force.last().map(|s| s.stamp_ns),
            rec.cmd.last().map(|s| s.stamp_ns),
            rec.fb.last().map(|s| s.stamp_ns),
            rec.truth.last().map(|s| s.stamp_ns),
        ];
        rec.t0 = firsts.iter().flatten().copied().min().unwrap_or(0);
        rec.t1 = lasts.iter().flatten().copied().max().unwrap_or(rec.t0);
        Ok(rec)
    }

    /// The newest sample of each channel at log time `t`.
    pub fn at(&self, t: u64) -> Latest {
        fn last<T: Sample>(v: &[T], t: u64) -> Option<T> {
            let i = v.partition_point(|s| s.stamp_ns() <= t);
            (i > 0).then(|| v[i - 1])
        }
        let truth = last(&self.truth, t);
        Latest {
            stylus: last(&self.stylus, t),
            force: last(&self.force, t),
            cmd: last(&self.cmd, t),
            fb: last(&self.fb, t),
            truth,
            stats: last(&self.stats, t),
            clock: self.clock.at(truth.map_or(0.0, |s| s.t_sim)),
            first_running_cmd_ns: self.first_running_cmd_ns.filter(|t0| *t0 <= t),
            // (the commands in flight are not predicted in a replay)
            sent: VecDeque::new(),
            link: last(&self.link, t),
        }
    }

    /// The newest scan at log time `t`.
    pub fn scan_at(&self, t: u64) -> Option<&LaserScan> {
        let i = self.laser.partition_point(|s| s.stamp_ns <= t);
        (i > 0).then(|| &*self.laser[i - 1])
    }

    /// The newest world at log time `t` (else the first: a file starts before the world's
    /// first once-a-second sample).
    pub fn world_at(&self, t: u64) -> Option<&SimWorld> {
        let i = self.world.partition_point(|s| s.stamp_ns <= t);
        self.world.get(i.saturating_sub(1)).map(|w| &**w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::{truth_flags, Mode, Xi};

    const WORLD: &str = "start = { x = 0.0, y = 0.0 }\n[[obstacles]]\npoints = [[2.0, -0.5], [3.0, -0.5], [3.0, 0.5], [2.0, 0.5]]\nheight = 0.15\n\
        [[objects]]\nname = \"cube\"\nx = 2.1\ny = 0.0\nsize = 0.03\n[[places]]\nname = \"tray\"\nx = 0.0\ny = 2.0\nradius = 0.06\n\
        [[task]]\npick = \"cube\"\nplace = \"tray\"\n";

    fn geo() -> Geometry {
        Geometry::of(&StackConfig::default())
    }

    #[test]
    fn a_frame_puts_the_arm_in_its_plane_and_the_object_where_it_is() {
        let world = World::from_toml_str(WORLD).unwrap();
        let mut l = Latest::default();
        let truth = SimTruth {
            pose: [1.0, 0.0, 0.0],
            target: [2.1, 0.0, 0.165],
            goal_xy: [2.1, 0.0],
            steps: 1,
            t_sim: 1.0,
            command_mode: Mode::Blended as u32,
            ..Default::default()
        };
        l.on_truth(truth);
        l.fb = Some(RobotFeedback { arm_joints: [0.0, 0.5, 1.0, 0.5, 0.0], ..Default::default() });
        l.on_cmd(RobotCommand { stamp_ns: 5, status: MapperStatus::Running as u32, xi: Xi { xi_v: 0.25, ..Default::default() }, ..Default::default() });
        let f: Value = serde_json::from_str(&l.frame_json(&geo(), Some(&world), None)).unwrap();
        assert_eq!(f["type"], "frame");
        assert_eq!(f["cmd"]["xi"]["xi_v"], 0.25);
        assert_eq!(f["cmd"]["stamp_ns"], 5);
        assert_eq!(f["task"]["phase"], "to the work table", "1.1 m from the cube");
        let r = &f["robot"];
        assert_eq!(r["frame"], "world");
        let mount = geo().sim_arm_mount;
        assert_eq!(r["axis"], json!([1.0 + mount[0], 0.0]));
        // the chain ends at the FK's tip; projected straight ahead (θ1 = 0)
        let tip = fk(&geo().youbot, &[0.0, 0.5, 1.0, 0.5, 0.0]);
        let chain = r["chain"].as_array().unwrap();
        let last = chain.last().unwrap();
        assert!((last[0].as_f64().unwrap() - tip[1]).abs() < 1e-12 && (last[1].as_f64().unwrap() - tip[2]).abs() < 1e-12);
        let top = r["arm_top"].as_array().unwrap();
        assert!((top.last().unwrap()[0].as_f64().unwrap() - (1.0 + mount[0] + tip[1])).abs() < 1e-12);
        // the target 2.1 − 1.167 m ahead, 0.165 − 0.10 m above the arm base
        let t = r["target_rh"].as_array().unwrap();
        assert!((t[0].as_f64().unwrap() - (2.1 - 1.0 - mount[0])).abs() < 1e-9 && (t[1].as_f64().unwrap() - (0.165 - mount[2])).abs() < 1e-9);
        // the table's top under the arm's plane from 0.833 m on
        let profile = r["profile"].as_array().unwrap();
        let h_at = |r: f64| profile.iter().find(|p| (p[0].as_f64().unwrap() - r).abs() < 1e-9).unwrap()[1].as_f64().unwrap();
        assert!((h_at(0.5) + mount[2]).abs() < 1e-12 && (h_at(1.0) - (0.15 - mount[2])).abs() < 1e-12);
        assert_eq!(r["objects"][0]["x"], 2.1);
        // held: in the gripper; placed: on its place
        l.on_truth(SimTruth { flags: truth_flags::HOLDING, ee: [1.5, 0.2, 0.3], ..truth });
        let f: Value = serde_json::from_str(&l.frame_json(&geo(), Some(&world), None)).unwrap();
        assert_eq!((f["robot"]["objects"][0]["x"].as_f64(), f["robot"]["objects"][0]["held"].as_bool()), (Some(1.5), Some(true)));
        l.on_truth(SimTruth { flags: truth_flags::COMPLETED, stage: 1, t_sim: 9.0, ..truth });
        let f: Value = serde_json::from_str(&l.frame_json(&geo(), Some(&world), None)).unwrap();
        assert_eq!(f["robot"]["objects"][0]["y"], 2.0);
        assert_eq!(f["task"]["phase"], "done");
        assert_eq!(f["task"]["clock_s"], 8.0);
    }

    #[test]
    fn the_predicted_pose_runs_the_commands_not_yet_applied() {
        let mut sent = VecDeque::new();
        // 0.5 m/s straight for 1 s (commands 1..=200 every 5 ms), then a quarter turn in place
        for i in 0..200u64 {
            sent.push_back((i + 1, 1_000_000_000 + i * 5_000_000, [0.5, 0.0]));
        }
        let p = predicted([1.0, 2.0, 0.0], 0, &sent);
        assert!((p[0] - 1.5).abs() < 1e-9 && (p[1] - 2.0).abs() < 1e-12, "{p:?}");
        let p = predicted([1.0, 2.0, 0.0], 100, &sent);
        assert!((p[0] - 1.25).abs() < 1e-9, "only the 100 not yet applied: {p:?}");
        assert_eq!(predicted([1.0, 2.0, 0.0], 200, &sent), [1.0, 2.0, 0.0], "all applied: where it was seen");
        // an arc: ω = π/2 rad/s for 1 s at 0.5 m/s ends a quarter circle of radius 1/π on
        let arc: VecDeque<_> = (0..200u64).map(|i| (i + 1, i * 5_000_000, [0.5, std::f64::consts::FRAC_PI_2])).collect();
        let p = predicted([0.0, 0.0, 0.0], 0, &arc);
        let r = 0.5 / std::f64::consts::FRAC_PI_2;
        assert!((p[0] - r).abs() < 1e-9 && (p[1] - r).abs() < 1e-9 && (p[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-9, "{p:?}");
        // a held mapper's commands move nothing
        let mut l = Latest::default();
        l.on_cmd(RobotCommand { seq: 1, stamp_ns: 0, status: MapperStatus::StylusStale as u32, eta: [0.5, 0.0], ..Default::default() });
        assert_eq!(predicted([0.0; 3], 0, &l.sent), [0.0; 3]);
    }

    #[test]
    fn without_a_simulator_the_frame_is_the_odometry_and_the_clock_the_commands() {
        let mut l = Latest { fb: Some(RobotFeedback { odom: [0.5, 0.25, 0.1], ..Default::default() }), ..Default::default() };
        l.on_cmd(RobotCommand { stamp_ns: 1_000_000_000, status: MapperStatus::Running as u32, ..Default::default() });
        l.on_cmd(RobotCommand { stamp_ns: 3_500_000_000, status: MapperStatus::Running as u32, ..Default::default() });
        let f: Value = serde_json::from_str(&l.frame_json(&geo(), None, None)).unwrap();
        assert_eq!(f["robot"]["frame"], "odom");
        assert_eq!(f["robot"]["pose"], json!([0.5, 0.25, 0.1]));
        assert!(f["task"]["phase"].is_null());
        assert_eq!(f["task"]["clock_s"], 2.5);
        let scene: Value = serde_json::from_str(&scene_json(None, &geo(), &json!({}))).unwrap();
        assert!(scene["world"].is_null() && scene["robot"]["ros1"]["footprint"].is_array());
    }

    fn write_recording(path: &Path, cut_at: Option<f64>) {
        let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(path).unwrap())).unwrap();
        let mut ids = HashMap::new();
        let mut put = |w: &mut mcap::Writer<_>, topic: &'static str, schema: &str, seq: u64, t: u64, json: Vec<u8>| {
            let id = *ids.entry(topic).or_insert_with(|| {
                let s = w.add_schema(topic, "jsonschema", schema.as_bytes()).unwrap();
                w.add_channel(s, topic, "json", &Default::default()).unwrap()
            });
            w.write_to_known_channel(&mcap::records::MessageHeader { channel_id: id, sequence: seq as u32, log_time: t, publish_time: t }, &json).unwrap();
        };
        let enc = |v: &dyn Fn(&mut Vec<u8>)| {
            let mut b = Vec::new();
            v(&mut b);
            b
        };
        let world = SimWorld::of_text(WORLD).unwrap();
        for k in 1..=2000u64 {
            let t = 1_000_000_000 + k * 1_000_000;
            let c = RobotCommand {
                seq: k,
                stamp_ns: t,
                status: MapperStatus::Running as u32,
                mode: Mode::Blended as u32,
                xi: Xi { xi_v: k as f64 / 2000.0, ..Default::default() },
                ..Default::default()
            };
            put(&mut w, RobotCommand::TOPIC, &recorded::schema::<RobotCommand>(), k, t, enc(&|b| recorded::write_json(&c, b).unwrap()));
            if k % 10 == 0 {
                let s = SimTruth { seq: k, stamp_ns: t, t_sim: k as f64 * 1e-3, command_mode: Mode::Blended as u32, ..Default::default() };
                put(&mut w, SimTruth::TOPIC, &recorded::schema::<SimTruth>(), k, t, enc(&|b| recorded::write_json(&s, b).unwrap()));
            }
            if k % 1000 == 1 {
                let ws = SimWorld { seq: k, stamp_ns: t, ..world };
                put(&mut w, SimWorld::TOPIC, &recorded::schema::<SimWorld>(), k, t, enc(&|b| recorded::write_json(&ws, b).unwrap()));
            }
            if k % 100 == 0 {
                w.flush().unwrap();
            }
        }
        w.finish().unwrap();
        drop(w);
        if let Some(f) = cut_at {
            let b = std::fs::read(path).unwrap();
            std::fs::write(path, &b[..(b.len() as f64 * f) as usize]).unwrap();
        }
    }

    use std::collections::HashMap;

    #[test]
    fn a_recording_loads_thinned_and_sorted_and_a_cut_or_foreign_one_is_refused() {
        let dir = std::env::temp_dir().join(format!("teleop-lab-rec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let good = dir.join("good.mcap");
        write_recording(&good, None);
        let r = Recording::load(&good, false).unwrap();
        assert_eq!(r.counts["robot_command"], 2000);
        assert_eq!(r.cmd.len(), 500, "1 kHz thinned to one per 4 ms");
        assert_eq!(r.truth.len(), 200);
        assert_eq!(r.world.len(), 1, "the same world twice is kept once");
        assert!(world_of(r.world_at(r.t0).unwrap()).is_ok());
        assert_eq!((r.t0, r.t1), (1_001_000_000, 3_000_000_000));
        let at = r.at(1_500_000_000);
        assert!(at.cmd.unwrap().stamp_ns <= 1_500_000_000 && at.cmd.unwrap().stamp_ns > 1_495_000_000);
        assert_eq!(at.truth.unwrap().stamp_ns, 1_500_000_000);
        assert!(at.clock.seconds().is_some_and(|s| (s - 0.49).abs() < 1e-9), "{:?}", at.clock.seconds());
        assert!(r.at(0).cmd.is_none());

        let cut = dir.join("cut.mcap");
        write_recording(&cut, Some(0.5));
        let e = Recording::load(&cut, false).unwrap_err().to_string();
        assert!(e.contains("is truncated") && e.contains("--partial"), "{e}");
        let p = Recording::load(&cut, true).unwrap();
        assert!(p.truncated.is_some() && p.counts["robot_command"] > 500 && p.counts["robot_command"] < 2000, "{:?}", p.counts);

        let foreign = dir.join("foreign.mcap");
        std::fs::write(&foreign, b"PK\x03\x04 this is a zip, not a recording").unwrap();
        assert!(Recording::load(&foreign, true).unwrap_err().to_string().contains("is not an MCAP recording"));
        std::fs::remove_dir_all(&dir).ok();
    }
}
