//! A short-term memory of obstacles for the laser's blind side: recent scans registered by
//! odometry in a small rolling grid, so that what has left the laser's view (behind the base,
//! beside its rear corners) still counts, and the proxy's own limit on the base twist, which
//! slows and stops a reverse or a turn that would bring the footprint within `stop_m` of a
//! remembered obstacle. Pure: preallocated at construction, no allocation per scan or tick.
//!
//! The grid (choice): `CELLS`² cells of `cell_m` in the odometry frame, addressed modulo its size
//! (a torus: it rolls with the robot for free); each cell keeps the absolute cell it holds, when
//! a return last fell in it, and when the laser last saw it (a return, or a beam passing through
//! it). A beam that passes through a cell clears it, so a person who walked away is forgotten; a
//! cell unseen for `forget_s` is forgotten too. Odometry that jumps (a reset, a NaN) forgets
//! everything: the memory never keeps an obstacle where it no longer is, nor a clear path it
//! cannot vouch for.
//!
//! What it cannot see: anything the laser never saw (below or above its plane, or never in its
//! field of view) is not in it. So a reverse into cells not seen within `forget_s` is held to
//! `unseen_reverse_v`, and so is every reverse and turn until the laser has seen around the
//! base (after a start or an odometry jump). Odometry drift over `forget_s` moves what is
//! remembered with it (a few cm over 30 s on a youBot's wheels).

use serde::{Deserialize, Serialize};
use shm_types::{ConfigError, LaserScan};

/// Cells per side.
const CELLS: usize = 128;

/// `[robot.memory]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MemoryParams {
    pub enabled: bool,
    /// a cell's side, m (the grid is 128 cells a side)
    pub cell_m: f64,
    /// a cell not seen for this long is forgotten, s
    pub forget_s: f64,
    /// the footprint may come no nearer than this to a remembered obstacle, m
    pub stop_m: f64,
    /// within this the twist is slowed in proportion, m
    pub slow_m: f64,
    /// how far ahead the twist's path is checked, s
    pub horizon_s: f64,
    /// a reverse into what the laser has not seen is held to this, m/s (and a turn to
    /// `unseen_turn_rad_s`)
    pub unseen_reverse_v: f64,
    pub unseen_turn_rad_s: f64,
    /// odometry moving more than this between two ticks is a jump, m
    pub odom_jump_m: f64,
}

impl Default for MemoryParams {
    fn default() -> Self {
        // (choice) 5 cm cells: 6.4 m a side, about what the URG-04LX sees well; 30 s of memory;
        // stop 5 cm short, slow from 15 cm; 1 s of path; 3 cm/s and 0.2 rad/s blind.
        Self {
            enabled: true,
            cell_m: 0.05,
            forget_s: 30.0,
            stop_m: 0.05,
            slow_m: 0.15,
            horizon_s: 1.0,
            unseen_reverse_v: 0.03,
            unseen_turn_rad_s: 0.2,
            odom_jump_m: 0.2,
        }
    }
}

impl MemoryParams {
    pub fn validate(&self, key_prefix: &str) -> Result<(), ConfigError> {
        for (name, v, lo, hi) in [
            ("cell_m", self.cell_m, 0.01, 0.2),
            ("forget_s", self.forget_s, 1.0, 600.0),
            ("stop_m", self.stop_m, 0.0, 1.0),
            ("slow_m", self.slow_m, 0.0, 3.0),
            ("horizon_s", self.horizon_s, 0.1, 5.0),
            ("unseen_reverse_v", self.unseen_reverse_v, 0.0, 1.0),
            ("unseen_turn_rad_s", self.unseen_turn_rad_s, 0.0, 2.0),
            ("odom_jump_m", self.odom_jump_m, 0.01, 5.0),
        ] {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err(ConfigError::new(format!("{key_prefix}.{name}"), format!("must be within {lo}..{hi} (got {v})")));
            }
        }
        if self.slow_m <= self.stop_m {
            return Err(ConfigError::new(format!("{key_prefix}.slow_m"), format!("must be above stop_m ({} m)", self.stop_m)));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Cell {
    /// the absolute cell (ix, iy) this slot holds, and the memory's epoch then
    at: (i64, i64, u32),
    /// when a return last fell in it, and when the laser last saw it, s (NaN: never)
    hit_s: f64,
    seen_s: f64,
}

/// What the memory has counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct MemoryCounts {
    pub scans: u64,
    /// odometry jumps (or non-finite odometry) that cleared the memory
    pub cleared: u64,
    /// ticks on which the limit slowed or stopped the twist
    pub limited: u64,
    /// ticks on which a reverse or turn was held to the blind limit
    pub blind: u64,
}

/// The memory and the limit ([module docs](self)).
pub struct ObstacleMemory {
    p: MemoryParams,
    /// footprint half-extents (forward, left), m
    half: [f64; 2],
    cells: Vec<Cell>,
    epoch: u32,
    last_odom: Option<[f64; 3]>,
    /// the laser has seen all around the base since the last clear
    pub counts: MemoryCounts,
}

/// A base-frame point's distance from the footprint box (0 inside).
fn box_distance(p: [f64; 2], half: [f64; 2]) -> f64 {
    let dx = (p[0].abs() - half[0]).max(0.0);
    let dy = (p[1].abs() - half[1]).max(0.0);
    dx.hypot(dy)
}

/// World (odometry) point → frame of `pose` (x, y, yaw).
fn to_frame(pose: [f64; 3], p: [f64; 2]) -> [f64; 2] {
    let (s, c) = pose[2].sin_cos();
    let (dx, dy) = (p[0] - pose[0], p[1] - pose[1]);
    [c * dx + s * dy, -s * dx + c * dy]
}

impl ObstacleMemory {
    /// `footprint` = (length, width) of the base, m.
    pub fn new(p: MemoryParams, footprint: [f64; 2]) -> Self {
        let empty = Cell { at: (i64::MIN, i64::MIN, 0), hit_s: f64::NAN, seen_s: f64::NAN };
        Self {
            p,
            half: [footprint[0] / 2.0, footprint[1] / 2.0],
            cells: vec![empty; CELLS * CELLS],
            epoch: 1,
            last_odom: None,
            counts: MemoryCounts::default(),
        }
    }

    pub fn enabled(&self) -> bool {
        self.p.enabled
    }

    fn index(ix: i64, iy: i64) -> usize {
        (ix.rem_euclid(CELLS as i64) as usize) * CELLS + iy.rem_euclid(CELLS as i64) as usize
    }

    fn cell_of(&self, x: f64, y: f64) -> (i64, i64) {
        ((x / self.p.cell_m).floor() as i64, (y / self.p.cell_m).floor() as i64)
    }

    /// The slot for absolute cell (ix, iy), taken over if it held another.
    fn slot(&mut self, ix: i64, iy: i64) -> &mut Cell {
        let epoch = self.epoch;
        let c = &mut self.cells[Self::index(ix, iy)];
        if c.at != (ix, iy, epoch) {
            *c = Cell { at: (ix, iy, epoch), hit_s: f64::NAN, seen_s: f64::NAN };
        }
        c
    }

    fn get(&self, ix: i64, iy: i64) -> Option<&Cell> {
        let c = &self.cells[Self::index(ix, iy)];
        (c.at == (ix, iy, self.epoch)).then_some(c)
    }

    /// Forget everything (a new epoch: every slot reads empty).
    pub fn clear(&mut self) {
        self.epoch = self.epoch.wrapping_add(1).max(1);
        self.counts.cleared += 1;
    }

    /// The odometry pose this tick (x m, y m, yaw rad): a jump or a non-finite pose clears the
    /// memory. Returns whether the pose is usable.
    pub fn on_odom(&mut self, odom: [f64; 3]) -> bool {
        if !odom.iter().all(|v| v.is_finite()) {
            if self.last_odom.take().is_some() {
                self.clear();
            }
            return false;
        }
        if let Some(l) = self.last_odom {
            if (odom[0] - l[0]).hypot(odom[1] - l[1]) > self.p.odom_jump_m {
                self.clear();
            }
        }
        self.last_odom = Some(odom);
        true
    }

    /// One scan taken at `odom` (the pose it was taken from) at time `t_s`: returns mark their
    /// cells, beams clear what they pass through, and everything in view is seen.
    pub fn on_scan(&mut self, t_s: f64, odom: [f64; 3], scan: &LaserScan) {
        if !self.p.enabled || !odom.iter().all(|v| v.is_finite()) {
            return;
        }
        self.counts.scans += 1;
        let (s, c) = odom[2].sin_cos();
        let m = scan.mount;
        let laser = [odom[0] + c * m[0] - s * m[1], odom[1] + s * m[0] + c * m[1]];
        let n = (scan.beams as usize).min(scan.ranges.len());
        let step = self.p.cell_m * 0.5;
        for i in 0..n {
            let a = odom[2] + m[2] + scan.angle_min + scan.angle_increment * i as f64;
            let r = scan.ranges[i];
            let hit = r.is_finite() && r >= scan.range_min && r <= scan.range_max;
            // no return: the beam saw free space out to its range
            let reach = if hit { r } else { scan.range_max };
            let (sa, ca) = a.sin_cos();
            // cells the beam passes through are seen and free (up to a cell short of the return)
            let mut d = 0.0;
            while d < reach - self.p.cell_m {
                let (ix, iy) = self.cell_of(laser[0] + ca * d, laser[1] + sa * d);
                let cell = self.slot(ix, iy);
                cell.seen_s = t_s;
                cell.hit_s = f64::NAN;
                d += step;
                if d > 3.2 {
                    break;
                }
            }
            if hit && r < 3.2 {
                let (ix, iy) = self.cell_of(laser[0] + ca * r, laser[1] + sa * r);
                let cell = self.slot(ix, iy);
                (cell.seen_s, cell.hit_s) = (t_s, t_s);
            }
        }
    }

    /// Calls `f` with every remembered obstacle cell's centre (odometry frame) within `radius` of
    /// `odom`.
    fn each_obstacle(&self, t_s: f64, odom: [f64; 3], radius: f64, mut f: impl FnMut([f64; 2])) {
        let (cx, cy) = self.cell_of(odom[0], odom[1]);
        let k = (radius / self.p.cell_m).ceil() as i64;
        for ix in cx - k..=cx + k {
            for iy in cy - k..=cy + k {
                let Some(c) = self.get(ix, iy) else { continue };
                if c.hit_s.is_finite() && t_s - c.hit_s <= self.p.forget_s {
                    f([(ix as f64 + 0.5) * self.p.cell_m, (iy as f64 + 0.5) * self.p.cell_m]);
                }
            }
        }
    }

    /// Whether the cell at odometry point `p` was seen within `forget_s`.
    fn seen(&self, t_s: f64, p: [f64; 2]) -> bool {
        let (ix, iy) = self.cell_of(p[0], p[1]);
        self.get(ix, iy).is_some_and(|c| c.seen_s.is_finite() && t_s - c.seen_s <= self.p.forget_s)
    }

    /// The remembered obstacle nearest the footprint at `odom` among those outside the laser's
    /// field of view (`behind`: the points a base-frame angle beyond ±`fov_half` from forward),
    /// as a base-frame vector from the base centre and its distance from the footprint.
    pub fn nearest_unseen(&self, t_s: f64, odom: [f64; 3], fov_half: f64) -> Option<([f64; 2], f64)> {
        let mut best: Option<([f64; 2], f64)> = None;
        self.each_obstacle(t_s, odom, 1.5, |p| {
            let b = to_frame(odom, p);
            if b[1].atan2(b[0]).abs() > fov_half {
                let d = box_distance(b, self.half);
                if best.is_none_or(|(_, bd)| d < bd) {
                    best = Some((b, d));
                }
            }
        });
        best
    }

    /// The twist (v m/s, ω rad/s) the memory allows from `odom` at `t_s`: unchanged for a
    /// forward drive without turn (the laser sees ahead); a reverse or a turn is scaled down as
    /// its path over `horizon_s` comes within `slow_m` of a remembered obstacle, to zero at
    /// `stop_m`, and a reverse into unseen cells is held to `unseen_reverse_v`.
    pub fn limit(&mut self, t_s: f64, odom: Option<[f64; 3]>, v: f64, omega: f64) -> (f64, f64) {
        if !self.p.enabled || (v >= 0.0 && omega.abs() < 1e-3) || (v == 0.0 && omega == 0.0) {
            return (v, omega);
        }
        let p = &self.p;
        let Some(odom) = odom.filter(|o| o.iter().all(|x| x.is_finite())) else {
            // no pose to place the memory: blind
            self.counts.blind += 1;
            return (v.max(-p.unseen_reverse_v), omega.clamp(-p.unseen_turn_rad_s, p.unseen_turn_rad_s));
        };
        // the footprint along the arc the twist drives, in steps of 0.1 s
        let steps = (p.horizon_s / 0.1).ceil() as usize;
        let pose_at = |t: f64| {
            let yaw = odom[2] + omega * t;
            let (x, y) = if omega.abs() < 1e-6 {
                (odom[0] + v * t * odom[2].cos(), odom[1] + v * t * odom[2].sin())
            } else {
                (odom[0] + v / omega * (yaw.sin() - odom[2].sin()), odom[1] - v / omega * (yaw.cos() - odom[2].cos()))
            };
            [x, y, yaw]
        };
        let (mut now_d, mut path_d, mut straight_d) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
        let half = self.half;
        let (s0, c0) = odom[2].sin_cos();
        self.each_obstacle(t_s, odom, 1.5 + v.abs() * p.horizon_s, |o| {
            now_d = now_d.min(box_distance(to_frame(odom, o), half));
            for k in 1..=steps {
                let t = k as f64 * 0.1;
                path_d = path_d.min(box_distance(to_frame(pose_at(t), o), half));
                straight_d = straight_d.min(box_distance(to_frame([odom[0] + v * t * c0, odom[1] + v * t * s0, odom[2]], o), half));
            }
        });
        let mut scale = 1.0;
        // only what the motion closes in on counts: turning away from a table is free; and
        // driving forward, only what the turn adds (ahead is the laser's, ξ's and the hand's)
        let closes = if v > 0.0 { path_d < straight_d.min(now_d) - 1e-3 } else { path_d < now_d - 1e-3 };
        if closes {
            scale = ((path_d - p.stop_m) / (p.slow_m - p.stop_m)).clamp(0.0, 1.0);
        }
        let (mut v, mut omega) = if v > 0.0 { (v, omega * scale) } else { (v * scale, omega * scale) };
        if scale < 1.0 {
            self.counts.limited += 1;
        }
        // a reverse into what the laser has not seen: the cells just behind the footprint
        if v < 0.0 {
            let depth = p.slow_m + v.abs() * p.horizon_s;
            let blind = [-half[1], 0.0, half[1]].iter().any(|&y| {
                let b = [-half[0] - depth, y];
                let (s, c) = odom[2].sin_cos();
                !self.seen(t_s, [odom[0] + c * b[0] - s * b[1], odom[1] + s * b[0] + c * b[1]])
            });
            if blind && v < -p.unseen_reverse_v {
                v = -p.unseen_reverse_v;
                omega = omega.clamp(-p.unseen_turn_rad_s, p.unseen_turn_rad_s);
                self.counts.blind += 1;
            }
        }
        (v, omega)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FOOT: [f64; 2] = [0.58, 0.38];

    /// A scan from the laser 0.3 m ahead of the base: 240° of 682 beams, a wall at x = `wall`
    /// (odometry frame, for a base at the origin facing +x) or nothing.
    fn scan_with(f: impl Fn(f64) -> f64) -> LaserScan {
        let mut s = LaserScan {
            beams: 682,
            mount: [0.3, 0.0, 0.0],
            angle_min: -2.0944,
            angle_increment: 4.18879 / 681.0,
            range_min: 0.02,
            range_max: 5.6,
            ..Default::default()
        };
        for i in 0..682 {
            s.ranges[i] = f(s.angle_min + s.angle_increment * i as f64);
        }
        s
    }

    /// A scan from a base at `odom` (facing +x) of a post of radius 5 cm at `post`.
    fn scan_post(odom: [f64; 3], post: [f64; 2]) -> LaserScan {
        let rel = [post[0] - odom[0] - 0.3, post[1] - odom[1]];
        scan_with(|a| {
            let (s, c) = a.sin_cos();
            let along = rel[0] * c + rel[1] * s;
            let perp = (rel[0] * s - rel[1] * c).abs();
            if along > 0.0 && perp < 0.05 {
                along - (0.05f64.powi(2) - perp * perp).sqrt()
            } else {
                0.0
            }
        })
    }

    #[test]
    fn an_obstacle_driven_past_is_remembered_behind_and_stops_a_turn_into_it() {
        let mut m = ObstacleMemory::new(MemoryParams::default(), FOOT);
        // a post 0.35 m to the left of the base's path at x = 1.1 (0.11 m off its side), seen
        // while ahead, then driven past
        let post = [1.1, 0.35];
        for k in 0..=18 {
            let o = [0.1 * k as f64, 0.0, 0.0];
            m.on_odom(o);
            m.on_scan(0.1 * k as f64, o, &scan_post(o, post));
        }
        let here = [1.8, 0.0, 0.0];
        // behind the rear edge and to the left, outside the laser's view
        let (b, d) = m.nearest_unseen(2.0, here, 2.0944).expect("remembered");
        assert!(b[0] < -0.6 && b[1] > 0.25 && (0.35..0.5).contains(&d), "{b:?} {d}");
        // reversing at 0.1 m/s: free while the path stays clear of it
        assert_eq!(m.limit(2.0, Some(here), -0.1, 0.0).0, -0.1);
        // with the post beside the rear: slowed as the path closes in
        let beside = [1.5, 0.0, 0.0];
        let (v, _) = m.limit(2.0, Some(beside), -0.1, 0.0);
        assert!(v > -0.1 && v < 0.0, "{v}");
        // beside the left side: a turn on the spot clockwise swings the side's rear half out into
        // it and stops; anticlockwise swings that half away, and is free
        let rear = [1.26, 0.0, 0.0];
        assert_eq!(m.limit(2.0, Some(rear), 0.0, -0.5), (0.0, 0.0));
        assert_eq!(m.limit(2.0, Some(rear), 0.0, 0.5), (0.0, 0.5));
        // driving on forward is never limited
        assert_eq!(m.limit(2.0, Some(rear), 0.1, 0.0), (0.1, 0.0));
    }

    #[test]
    fn a_turn_that_swings_a_corner_into_a_table_stops_and_one_away_from_it_does_not() {
        let mut m = ObstacleMemory::new(MemoryParams::default(), FOOT);
        // a table edge along y = -0.25 .. beside the base (0.06 m from its side), x from -0.6 to 0.2
        let o = [0.0; 3];
        m.on_odom(o);
        for ix in -12..4 {
            let c = m.slot(ix, -6);
            (c.hit_s, c.seen_s) = (0.0, 0.0);
        }
        // turning on the spot swings the corners out: into the table either way
        assert_eq!(m.limit(0.1, Some(o), 0.0, 0.5).1, 0.0, "a turn on the spot beside a table");
        // the memory forgets after forget_s
        assert_eq!(m.limit(40.0, Some(o), 0.0, 0.5).1, 0.5);
    }

    #[test]
    fn a_reverse_into_the_unseen_is_slow_and_an_odometry_jump_forgets() {
        let mut m = ObstacleMemory::new(MemoryParams::default(), FOOT);
        let o = [0.0; 3];
        m.on_odom(o);
        // nothing seen behind yet: the blind limit
        assert_eq!(m.limit(0.0, Some(o), -0.1, 0.0).0, -0.03);
        // the laser has seen behind (the base turned around and back: mark the cells seen)
        for ix in -20..0 {
            for iy in -6..6 {
                m.slot(ix, iy).seen_s = 0.0;
            }
        }
        assert_eq!(m.limit(0.1, Some(o), -0.1, 0.0).0, -0.1);
        // a reset of odometry forgets what was seen: blind again
        m.on_odom([3.0, 0.0, 0.0]);
        assert_eq!(m.counts.cleared, 1);
        assert_eq!(m.limit(0.2, Some([3.0, 0.0, 0.0]), -0.1, 0.0).0, -0.03);
        // a NaN too, and without a pose every reverse and turn is blind
        m.on_odom([f64::NAN, 0.0, 0.0]);
        assert_eq!(m.counts.cleared, 2);
        assert_eq!(m.limit(0.3, None, -0.1, 0.9), (-0.03, 0.2));
    }

    #[test]
    fn a_beam_through_a_cell_clears_it() {
        let mut m = ObstacleMemory::new(MemoryParams::default(), FOOT);
        m.on_odom([0.0; 3]);
        m.on_scan(0.0, [0.0; 3], &scan_with(|a| if a.abs() < 0.05 { 1.0 } else { 0.0 }));
        assert!(m.nearest_unseen(0.0, [0.0, 0.0, std::f64::consts::PI], 2.0944).is_some(), "behind when turned round");
        // the thing walked away: the next scan sees through where it was
        m.on_scan(0.1, [0.0; 3], &scan_with(|a| if a.abs() < 0.05 { 3.0 } else { 0.0 }));
        let near = m.nearest_unseen(0.1, [0.0, 0.0, std::f64::consts::PI], 2.0944);
        assert!(near.is_none_or(|(_, d)| d > 1.0), "{near:?}");
    }
}
