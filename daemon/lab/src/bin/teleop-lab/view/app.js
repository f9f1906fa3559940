// The live view's page: plain script and canvas, no libraries, nothing from the network.
// Messages (JSON over /ws): `scene` (the world and the robot's geometry), `frame` (the newest
// sample of each channel, with the server's CLOCK_MONOTONIC at the send as `send_ns`), `scan`.
"use strict";

const $ = (id) => document.getElementById(id);
const STATUS_CLASS = {
  running: "running", resuming: "resuming", stylus_stale: "stale", robot_stale: "stale",
  fault: "fault", starting: "idle", stopping: "idle", disengaged: "resuming", await_neutral: "resuming",
};
// shm_types::Engagement, by value: whether a hand holds the stylus and the robot follows it
const ENGAGEMENT = ["released", "docked", "await_neutral", "engaged", "clutched", "checking"];
const HAND_TEXT = {
  released: "let go", docked: "in the inkwell", await_neutral: "to neutral", engaged: "engaged",
  clutched: "clutched", checking: "checking",
};
const HAND_CLASS = {
  released: "fault", docked: "idle", await_neutral: "resuming", engaged: "running", clutched: "resuming", checking: "stale",
};
const MODES = ["hold", "navigation", "manipulation", "blended", "reach-aware"];
const ROBOT_FILL = "#1565c0"; // the base footprint (the browser test looks for this colour)
const PREDICTED_STROKE = "#8e24aa"; // where the robot will be once the commands in flight arrive

let scene = null;          // the last scene message
let frame = null;          // the last frame message
let frameRecv = 0;         // performance.now() when it came
let frameDrawn = true;     // whether it has been drawn
let scan = null;           // the last scan message
let ws = null;
const trail = [];          // the robot's poses, for the path drawn
let trailFrame = null;     // "world" or "odom": a change clears the trail
let lastReplayT = null;    // the replay's playhead at the last draw, s
const offsets = [];        // [recv perf ms, recv perf ms − send monotonic ms], last 10 s
const latencies = [];      // ms, last 300 frames drawn
const drawTimes = [];      // perf ms of the last draws, for the frame rate

// ------------------------------------------------------------------ the connection

function connect() {
  ws = new WebSocket(`ws://${location.host}/ws`);
  ws.onopen = () => { ws.send(JSON.stringify({ type: "hello" })); };
  ws.onmessage = (ev) => {
    let m;
    try { m = JSON.parse(ev.data); } catch (e) { return; }
    const now = performance.now();
    if (m.type === "scene") {
      scene = m;
      setupReplay();
    } else if (m.type === "frame") {
      frame = m;
      frameRecv = now;
      frameDrawn = false;
      offsets.push([now, now - m.send_ns / 1e6]);
      while (offsets.length && offsets[0][0] < now - 10000) offsets.shift();
    } else if (m.type === "scan") {
      scan = m;
    }
  };
  ws.onclose = () => {
    $("status").textContent = "disconnected";
    $("status").className = "idle";
    setTimeout(connect, 1000);
  };
}

// The page's clock minus the server's monotonic clock, ms: the smallest difference seen at
// receipt (the fastest message's transport is the closest to none).
function clockOffset() {
  let best = Infinity;
  for (const o of offsets) best = Math.min(best, o[1]);
  return best;
}

function send(msg) {
  if (ws && ws.readyState === 1) ws.send(JSON.stringify(msg));
}

// ------------------------------------------------------------------ replay controls

function setupReplay() {
  const on = scene && scene.source && scene.source.mode === "replay";
  $("replay").classList.toggle("on", !!on);
  if (on) $("seek").max = String(scene.source.duration_s || 1);
}
$("play").onclick = () => send({ type: frame && frame.replay && frame.replay.paused ? "play" : "pause" });
$("speed").onchange = () => send({ type: "speed", value: Number($("speed").value) });
$("seek").oninput = () => send({ type: "seek", t: Number($("seek").value) });

// ------------------------------------------------------------------ drawing helpers

function fitCanvas(c) {
  const r = c.getBoundingClientRect();
  const dpr = window.devicePixelRatio || 1;
  const w = Math.max(1, Math.round(r.width * dpr)), h = Math.max(1, Math.round(r.height * dpr));
  if (c.width !== w || c.height !== h) { c.width = w; c.height = h; }
  const g = c.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  return [g, r.width, r.height];
}

function arrow(g, x0, y0, x1, y1, color, width) {
  const len = Math.hypot(x1 - x0, y1 - y0);
  if (len < 1) return;
  const a = Math.atan2(y1 - y0, x1 - x0), head = Math.min(10, len * 0.5);
  g.strokeStyle = color; g.fillStyle = color; g.lineWidth = width;
  g.beginPath(); g.moveTo(x0, y0); g.lineTo(x1 - head * 0.6 * Math.cos(a), y1 - head * 0.6 * Math.sin(a)); g.stroke();
  g.beginPath(); g.moveTo(x1, y1);
  g.lineTo(x1 - head * Math.cos(a - 0.4), y1 - head * Math.sin(a - 0.4));
  g.lineTo(x1 - head * Math.cos(a + 0.4), y1 - head * Math.sin(a + 0.4));
  g.closePath(); g.fill();
}

function heightShade(h) {
  // tables (low) light brown, tall furniture and pillars dark grey
  if (h >= 1.0) return "#5f6670";
  const l = 80 - 35 * Math.min(1, h / 1.0);
  return `hsl(30, 30%, ${l}%)`;
}

// ------------------------------------------------------------------ the top view

function worldBounds(robot) {
  const w = scene && scene.world;
  let xs = [], ys = [];
  if (w) {
    for (const s of w.walls) { xs.push(s[0][0], s[1][0]); ys.push(s[0][1], s[1][1]); }
    for (const o of w.obstacles) {
      if (o.circle) { xs.push(o.circle[0] - o.circle[2], o.circle[0] + o.circle[2]); ys.push(o.circle[1] - o.circle[2], o.circle[1] + o.circle[2]); }
      else for (const p of o.polygon) { xs.push(p[0]); ys.push(p[1]); }
    }
    xs.push(w.start[0]); ys.push(w.start[1]);
  }
  if (!xs.length) {
    // no world (a real robot): the odometry path and the robot, at least 4 m across
    for (const p of trail) { xs.push(p[0]); ys.push(p[1]); }
    if (robot) { xs.push(robot.pose[0] - 2, robot.pose[0] + 2); ys.push(robot.pose[1] - 2, robot.pose[1] + 2); }
    if (!xs.length) { xs = [-2, 2]; ys = [-2, 2]; }
  }
  return [Math.min(...xs) - 0.3, Math.min(...ys) - 0.3, Math.max(...xs) + 0.3, Math.max(...ys) + 0.3];
}

function drawWorld(f) {
  const [g, W, H] = fitCanvas($("world"));
  g.clearRect(0, 0, W, H);
  const robot = f && f.robot;
  const [x0, y0, x1, y1] = worldBounds(robot);
  const s = Math.min(W / (x1 - x0), H / (y1 - y0));
  const ox = (W - s * (x1 - x0)) / 2, oy = (H - s * (y1 - y0)) / 2;
  const X = (x) => ox + (x - x0) * s, Y = (y) => H - oy - (y - y0) * s;
  const w = scene && scene.world;
  const truth = f && f.truth;

  // a 1 m grid
  g.strokeStyle = "#eef0f3"; g.lineWidth = 1;
  for (let x = Math.ceil(x0); x <= x1; x++) { g.beginPath(); g.moveTo(X(x), Y(y0)); g.lineTo(X(x), Y(y1)); g.stroke(); }
  for (let y = Math.ceil(y0); y <= y1; y++) { g.beginPath(); g.moveTo(X(x0), Y(y)); g.lineTo(X(x1), Y(y)); g.stroke(); }

  if (w) {
    for (const o of w.obstacles) {
      g.fillStyle = heightShade(o.height); g.strokeStyle = "#3b4048"; g.lineWidth = 1;
      g.beginPath();
      if (o.circle) g.arc(X(o.circle[0]), Y(o.circle[1]), o.circle[2] * s, 0, 2 * Math.PI);
      else { o.polygon.forEach((p, i) => (i ? g.lineTo(X(p[0]), Y(p[1])) : g.moveTo(X(p[0]), Y(p[1])))); g.closePath(); }
      g.fill(); g.stroke();
      if (o.height < 1.0) {
        // the table's height, just inside its far edge (objects stand near the edges)
        const c = o.circle ? [o.circle[0], o.circle[1] + o.circle[2] * 0.6] : centroid(o.polygon);
        const top = o.circle ? Y(c[1]) : Math.min(...o.polygon.map((p) => Y(p[1]))) + 13;
        g.fillStyle = "#3b4048"; g.font = "11px sans-serif"; g.textAlign = "center";
        g.fillText(`${o.height.toFixed(2)} m`, X(c[0]), top);
      }
    }
    g.strokeStyle = "#2b2f36"; g.lineWidth = 3;
    for (const seg of w.walls) { g.beginPath(); g.moveTo(X(seg[0][0]), Y(seg[0][1])); g.lineTo(X(seg[1][0]), Y(seg[1][1])); g.stroke(); }
    // the places
    for (const p of w.places) {
      g.strokeStyle = "#2e7d32"; g.lineWidth = 2; g.setLineDash([4, 3]);
      g.beginPath(); g.arc(X(p.x), Y(p.y), Math.max(5, p.radius * s), 0, 2 * Math.PI); g.stroke(); g.setLineDash([]);
      g.fillStyle = "#2e7d32"; g.font = "11px sans-serif"; g.textAlign = "left";
      g.fillText(p.name, X(p.x) + Math.max(7, p.radius * s) + 2, Y(p.y) + 4);
    }
  }

  // the route hints: through the leg's via points to the current spot
  if (truth && !(truth.flags & 2)) {
    const pts = [[truth.pose[0], truth.pose[1]], ...truth.route, truth.goal_xy];
    g.strokeStyle = "#6a8fd8"; g.lineWidth = 1.5; g.setLineDash([6, 5]);
    g.beginPath(); pts.forEach((p, i) => (i ? g.lineTo(X(p[0]), Y(p[1])) : g.moveTo(X(p[0]), Y(p[1])))); g.stroke();
    g.setLineDash([]);
    for (const p of truth.route) { g.fillStyle = "#6a8fd8"; g.beginPath(); g.arc(X(p[0]), Y(p[1]), 3, 0, 2 * Math.PI); g.fill(); }
  }

  // the path driven
  if (trail.length > 1) {
    g.strokeStyle = "#9aa3ad"; g.lineWidth = 1.5;
    g.beginPath(); trail.forEach((p, i) => (i ? g.lineTo(X(p[0]), Y(p[1])) : g.moveTo(X(p[0]), Y(p[1])))); g.stroke();
  }

  if (robot) drawRobot(g, robot, f, X, Y, s);

  // the objects, where they are now
  const objs = (robot && robot.objects) || (w ? w.objects.map((o) => ({ x: o.x, y: o.y, size: o.size })) : []);
  for (const o of objs) {
    const half = Math.max(4, o.size * s / 2);
    g.fillStyle = "#ff9800"; g.strokeStyle = "#6d3d00"; g.lineWidth = 1.5;
    g.fillRect(X(o.x) - half, Y(o.y) - half, 2 * half, 2 * half);
    g.strokeRect(X(o.x) - half, Y(o.y) - half, 2 * half, 2 * half);
  }

  $("legend").textContent = robot ? (robot.frame === "world" ? "simulator: world frame (truth)" : "real robot: odometry frame (no world)") : "";
}

function centroid(pts) {
  let x = 0, y = 0;
  for (const p of pts) { x += p[0]; y += p[1]; }
  return [x / pts.length, y / pts.length];
}

function drawRobot(g, robot, f, X, Y, s) {
  const [px, py, yaw] = robot.pose;
  const c = Math.cos(yaw), sn = Math.sin(yaw);
  const T = (fx, fy) => [px + c * fx - sn * fy, py + sn * fx + c * fy];

  // the laser scan, from the laser's pose on the base
  if (scan && scan.ranges) {
    const m = scan.mount;
    g.fillStyle = "#d32f2f";
    for (let i = 0; i < scan.ranges.length; i++) {
      const r = scan.ranges[i];
      if (!(r > 0)) continue;
      const a = m[2] + scan.angle_min + i * scan.angle_increment;
      const p = T(m[0] + r * Math.cos(a), m[1] + r * Math.sin(a));
      g.fillRect(X(p[0]) - 1, Y(p[1]) - 1, 2, 2);
    }
  }

  // the base footprint with its heading
  const [L, Wd] = robot.footprint;
  const corners = [[L / 2, Wd / 2], [-L / 2, Wd / 2], [-L / 2, -Wd / 2], [L / 2, -Wd / 2]].map((q) => T(q[0], q[1]));
  g.fillStyle = ROBOT_FILL; g.strokeStyle = "#0b2f66"; g.lineWidth = 1.5;
  g.beginPath(); corners.forEach((p, i) => (i ? g.lineTo(X(p[0]), Y(p[1])) : g.moveTo(X(p[0]), Y(p[1])))); g.closePath();
  g.fill(); g.stroke();
  const nose = T(L / 2 - 0.02, 0), l = T(L / 2 - 0.16, 0.09), r = T(L / 2 - 0.16, -0.09);
  g.fillStyle = "#ffffff";
  g.beginPath(); g.moveTo(X(nose[0]), Y(nose[1])); g.lineTo(X(l[0]), Y(l[1])); g.lineTo(X(r[0]), Y(r[1])); g.closePath(); g.fill();

  // the arm projected on the floor, and the gripper
  if (robot.arm_top) {
    g.strokeStyle = "#e65100"; g.lineWidth = 4; g.lineCap = "round";
    g.beginPath(); robot.arm_top.forEach((p, i) => (i ? g.lineTo(X(p[0]), Y(p[1])) : g.moveTo(X(p[0]), Y(p[1])))); g.stroke();
    const tip = robot.arm_top[robot.arm_top.length - 1], prev = robot.arm_top[robot.arm_top.length - 2];
    const a = Math.atan2(tip[1] - prev[1], tip[0] - prev[0]);
    const open = 0.02 + 2 * (robot.gripper || 0);
    g.lineWidth = 2;
    for (const side of [1, -1]) {
      const bx = tip[0] - 0.03 * Math.cos(a) + side * open / 2 * -Math.sin(a), by = tip[1] - 0.03 * Math.sin(a) + side * open / 2 * Math.cos(a);
      g.beginPath(); g.moveTo(X(bx), Y(by)); g.lineTo(X(bx + 0.04 * Math.cos(a)), Y(by + 0.04 * Math.sin(a))); g.stroke();
    }
    g.lineCap = "butt";
  }

  // the commanded base velocity: forward speed as an arrow, turn rate as an arc
  const cmd = f.cmd;
  if (cmd) {
    const v = cmd.eta[0], w = cmd.eta[1];
    const tip = T(v * 2.0, 0);
    arrow(g, X(px), Y(py), X(tip[0]), Y(tip[1]), "#00a152", 3);
    if (Math.abs(w) > 0.02) {
      const rad = 0.45 * s, sweep = Math.max(-2.5, Math.min(2.5, w * 2.0));
      g.strokeStyle = "#00a152"; g.lineWidth = 2;
      g.beginPath(); g.arc(X(px), Y(py), rad, -yaw, -yaw - sweep, sweep > 0); g.stroke();
    }
  }

  // where it will be once the commands still on their way arrive: an outline ahead of the one
  // last seen, when the two differ by more than a centimetre or a degree
  const q = robot.predicted;
  if (q && (Math.hypot(q[0] - px, q[1] - py) > 0.01 || Math.abs(q[2] - yaw) > 0.0175)) {
    const [L, Wd] = robot.footprint;
    const qc = Math.cos(q[2]), qs = Math.sin(q[2]);
    const Q = (fx, fy) => [q[0] + qc * fx - qs * fy, q[1] + qs * fx + qc * fy];
    const pts = [[L / 2, Wd / 2], [-L / 2, Wd / 2], [-L / 2, -Wd / 2], [L / 2, -Wd / 2], [L / 2 + 0.08, 0]].map((v) => Q(v[0], v[1]));
    g.strokeStyle = PREDICTED_STROKE; g.lineWidth = 3; g.setLineDash([8, 4]);
    g.beginPath(); pts.slice(0, 4).forEach((p, i) => (i ? g.lineTo(X(p[0]), Y(p[1])) : g.moveTo(X(p[0]), Y(p[1])))); g.closePath(); g.stroke();
    g.beginPath(); g.moveTo(X(q[0]), Y(q[1])); g.lineTo(X(pts[4][0]), Y(pts[4][1])); g.stroke();
    g.setLineDash([]);
  }
}

// ------------------------------------------------------------------ the arm's plane

function drawArm(f) {
  const [g, W, H] = fitCanvas($("arm"));
  g.clearRect(0, 0, W, H);
  const robot = f && f.robot;
  const mountH = robot ? robot.arm_mount[2] : 0.1;
  // r from −0.1 to 0.8 m, h (from the floor) from 0 to 0.8 m
  const r0 = -0.1, r1 = 0.8, h0 = 0.0, h1 = 0.8;
  const s = Math.min((W - 30) / (r1 - r0), (H - 20) / (h1 - h0));
  const X = (r) => 25 + (r - r0) * s, Y = (h) => H - 15 - (h - h0) * s;
  g.strokeStyle = "#eef0f3"; g.lineWidth = 1; g.fillStyle = "#9aa3ad"; g.font = "10px sans-serif"; g.textAlign = "right";
  for (let h = 0; h <= h1 + 1e-9; h += 0.1) { g.beginPath(); g.moveTo(X(r0), Y(h)); g.lineTo(X(r1), Y(h)); g.stroke(); g.fillText(h.toFixed(1), X(r0) - 3, Y(h) + 3); }
  g.textAlign = "center";
  for (let r = 0; r <= r1 + 1e-9; r += 0.1) { g.beginPath(); g.moveTo(X(r), Y(h0)); g.lineTo(X(r), Y(h1)); g.stroke(); g.fillText(r.toFixed(1), X(r), H - 3); }

  // the floor and the tables under the arm's plane
  g.fillStyle = heightShade(0.3);
  if (robot && robot.profile) {
    g.beginPath(); g.moveTo(X(robot.profile[0][0]), Y(0));
    const inside = robot.profile.filter((p) => p[0] < r1);
    for (const p of inside) { g.lineTo(X(p[0]), Y(p[1] + mountH)); g.lineTo(X(p[0] + 0.02), Y(p[1] + mountH)); }
    g.lineTo(X(inside[inside.length - 1][0] + 0.02), Y(0)); g.closePath(); g.fill();
  }
  g.strokeStyle = "#2b2f36"; g.lineWidth = 2; g.beginPath(); g.moveTo(X(r0), Y(0)); g.lineTo(X(r1), Y(0)); g.stroke();
  // the base under the arm
  g.fillStyle = ROBOT_FILL; g.fillRect(X(-0.1), Y(mountH), (0.1 + 0.12) * s, mountH * s);
  if (!robot || !robot.chain) { g.fillStyle = "#6b7480"; g.textAlign = "left"; g.fillText("no arm joints yet", X(0), Y(0.5)); return; }

  // the target and the object
  if (robot.target_rh) {
    const [tr, th] = robot.target_rh, x = X(tr), y = Y(th + mountH);
    g.strokeStyle = "#2e7d32"; g.lineWidth = 1.5;
    g.beginPath(); g.moveTo(x - 7, y); g.lineTo(x + 7, y); g.moveTo(x, y - 7); g.lineTo(x, y + 7); g.stroke();
  }
  const held = robot.objects && robot.objects.some((o) => o.held);
  const tip = robot.chain[robot.chain.length - 1];
  if (robot.object_size) {
    const half = Math.max(3, robot.object_size * s / 2);
    const at = held ? tip : robot.target_rh;
    if (at) { g.fillStyle = "#ff9800"; g.fillRect(X(at[0]) - half, Y(at[1] + mountH) - half, 2 * half, 2 * half); }
  }
  // the links
  g.strokeStyle = "#e65100"; g.lineWidth = 5; g.lineCap = "round";
  g.beginPath(); robot.chain.forEach((p, i) => (i ? g.lineTo(X(p[0]), Y(p[1] + mountH)) : g.moveTo(X(p[0]), Y(p[1] + mountH)))); g.stroke();
  g.lineCap = "butt";
  g.fillStyle = "#3b4048";
  for (const p of robot.chain.slice(0, -1)) { g.beginPath(); g.arc(X(p[0]), Y(p[1] + mountH), 4, 0, 2 * Math.PI); g.fill(); }
  g.fillStyle = "#6b7480"; g.textAlign = "right";
  g.fillText(`tip r ${tip[0].toFixed(3)} m, h ${tip[1].toFixed(3)} m, θ1 ${(robot.theta1 * 180 / Math.PI).toFixed(0)}°`, X(r1), 12);
}

// ------------------------------------------------------------------ F_e

function drawForce(f) {
  const [g, W, H] = fitCanvas($("force-arrow"));
  g.clearRect(0, 0, W, H);
  const cx = W / 2 - 8, cy = H / 2, R = Math.min(W, H) / 2 - 12;
  g.strokeStyle = "#d9dde3"; g.lineWidth = 1;
  g.beginPath(); g.arc(cx, cy, R, 0, 2 * Math.PI); g.moveTo(cx - R, cy); g.lineTo(cx + R, cy); g.moveTo(cx, cy - R); g.lineTo(cx, cy + R); g.stroke();
  g.fillStyle = "#9aa3ad"; g.font = "9px sans-serif"; g.textAlign = "center";
  g.fillText("away", cx, cy - R - 2); g.fillText("left", cx - R + 8, cy - 3);
  if (!f || !f.force) return;
  // the stylus frame seen from above: x away from the operator (up), y to the left
  const [fx, fy, fz] = f.force.f_e, full = 3.3;
  arrow(g, cx, cy, cx - fy / full * R, cy - fx / full * R, "#c62828", 3);
  // z as a bar at the side
  const bh = Math.max(-1, Math.min(1, fz / full)) * R;
  g.fillStyle = "#c62828"; g.fillRect(W - 10, cy - Math.max(0, bh), 6, Math.abs(bh));
  g.strokeStyle = "#d9dde3"; g.strokeRect(W - 10, cy - R, 6, 2 * R);
}

// ------------------------------------------------------------------ the texts

function fmtClock(s) {
  if (s === null || s === undefined) return "–";
  const m = Math.floor(s / 60), r = s - 60 * m;
  return `${m}:${r.toFixed(1).padStart(4, "0")}`;
}

function median(v) {
  if (!v.length) return NaN;
  const a = [...v].sort((x, y) => x - y);
  return a[Math.floor(a.length / 2)];
}

function drawTexts(f, now) {
  const cmd = f.cmd, t = f.task || {};
  const replay = f.replay;
  const newest = Math.max(...[f.stylus, f.force, f.cmd].filter((x) => x).map((x) => x.stamp_ns), 0);
  const age = newest ? (f.send_ns - newest) / 1e6 : Infinity;
  $("phase").textContent = t.phase ? (t.steps > 1 ? `${t.phase} (${t.step}/${t.steps})` : t.phase) : (f.truth ? "–" : "no task (real robot)");
  $("clock").textContent = fmtClock(t.clock_s) + (t.completed ? " ✓" : "") + (t.joined_late ? " (since sim start)" : "");
  const st = $("status");
  if (!replay && age > 1000) {
    st.textContent = cmd ? `no data (${(age / 1000).toFixed(0)} s)` : "waiting for the stack";
    st.className = "idle";
  } else if (cmd) {
    const name = ["starting", "running", "stylus_stale", "robot_stale", "resuming", "fault", "stopping", "disengaged", "await_neutral"][cmd.status] || "unknown";
    st.textContent = name.replace("_", " ");
    st.className = STATUS_CLASS[name] || "idle";
  }
  if (f.stylus) {
    const e = ENGAGEMENT[f.stylus.engagement] || "unknown";
    const h = $("hand");
    h.textContent = HAND_TEXT[e] || e;
    h.className = HAND_CLASS[e] || "idle";
    h.dataset.engagement = e;
  }
  // the link to the robot's station, as this station's bridge sees it (none: one host)
  const ln = $("link");
  if (f.link) {
    const l = f.link, silent = !replay && f.send_ns - l.stamp_ns > 2e9;
    // the picture's own lag: a queue on the robot's station makes it older than half a round trip
    const lag = f.truth && f.truth.age_us > 0 ? f.truth.age_us / 1000 : null;
    const picture = lag === null ? "" : ` · picture ${lag.toFixed(0)} ms old`;
    ln.textContent = silent ? "bridge silent" : l.up ? `RTT ${l.rtt_ms.toFixed(0)} ms · loss ${(100 * l.loss).toFixed(1)} % · rate ${(100 * l.pace_scale).toFixed(0)} %${picture}` : "DOWN";
    ln.className = silent || !l.up ? STATUS_CLASS.fault : l.loss > 0.05 || l.rtt_ms > 400 ? STATUS_CLASS.stylus_stale : STATUS_CLASS.running;
    ln.dataset.rttMs = String(l.rtt_ms);
    ln.dataset.loss = String(l.loss);
    ln.dataset.pictureMs = lag === null ? "" : String(lag);
  } else {
    ln.textContent = "one host";
    ln.className = "idle";
  }
  // a real robot: whether a guard node on its computer relays the base twist (GUARDED, bit 7);
  // the simulator has none to report (SIMULATED, bit 4)
  if (f.fb) {
    const g = $("guard");
    const simulated = (f.fb.status & (1 << 4)) !== 0, guarded = (f.fb.status & (1 << 7)) !== 0;
    g.textContent = simulated ? "simulator" : guarded ? "guarded" : "UNGUARDED";
    g.className = simulated ? "idle" : guarded ? STATUS_CLASS.running : STATUS_CLASS.fault;
  }
  if (cmd) {
    const xi = cmd.xi;
    $("xi-v").textContent = xi.xi_v.toFixed(2);
    $("xi-v").dataset.stampNs = String(cmd.stamp_ns);
    $("xi-v").dataset.seq = String(cmd.seq);
    $("xi-h").textContent = xi.xi_h.toFixed(2);
    $("bar-v").style.width = `${100 * xi.xi_v}%`;
    $("bar-h").style.width = `${100 * xi.xi_h}%`;
    const mode = MODES[cmd.mode] || "?";
    $("mode").textContent = mode === "blended" ? `${xi.xi_v >= 0.5 ? "navigation" : "manipulation"} (automatic)` : mode === "hold" ? "hold" : `${mode} (manual)`;
  }
  if (f.force) {
    const [a, b, c] = f.force.f_e;
    $("force").textContent = `|F_e| ${Math.hypot(a, b, c).toFixed(2)} N`;
    $("force").dataset.stampNs = String(f.force.stamp_ns);
  }
  if (f.stats) {
    // the passivity meter (haptic_driver::passivity): the controller's damping against the
    // stack's bound on the total, the share of the contact force it lets through (its lowest
    // over the last stats period) and the energy the hand has put into the contact channel
    const s = f.stats, bound = 10, gain = s.contact_gain ?? 1;
    $("pc-gain").textContent = `${(100 * gain).toFixed(0)} %`;
    $("bar-gain").style.width = `${100 * gain}%`;
    $("pc-damping").textContent = `${s.pc_damping_n_s_per_m.toFixed(1)} N·s/m`;
    $("bar-pc").style.width = `${Math.min(100, (100 * s.pc_damping_n_s_per_m) / bound)}%`;
    $("pc-energy").textContent = `${s.port_energy_mj.toFixed(2)} mJ (worst ${s.worst_energy_mj.toFixed(2)}, taken out ${s.dissipated_mj.toFixed(1)})`;
    $("pc-energy").style.color = s.port_energy_mj < 0 ? "#c62828" : "";
    $("pc-energy").dataset.ringing = String(s.ringing_share);
  }
  const d = [];
  if (cmd) d.push(`η v ${cmd.eta[0].toFixed(2)} m/s, ω ${cmd.eta[1].toFixed(2)} rad/s`);
  if (f.fb) d.push(`d ${f.fb.d.toFixed(2)} m, gripper ${(f.fb.gripper * 1000).toFixed(1)} mm`);
  if (f.truth) d.push(`clearance ${f.truth.clearance.toFixed(2)} m, collisions ${f.truth.collisions}`);
  if (f.stats) d.push(`haptic p99 ${f.stats.period_p99_us.toFixed(0)} µs`);
  $("details").innerHTML = d.join("<br>");
  $("notice").textContent = scene && scene.source && scene.source.truncated ? "truncated recording: playing the complete part" : "";

  if (replay) {
    $("latency").textContent = `replay ${replay.t_s.toFixed(1)} / ${replay.duration_s.toFixed(1)} s`;
    $("replay-time").textContent = `${replay.t_s.toFixed(1)} s`;
    if (document.activeElement !== $("seek")) $("seek").value = String(replay.t_s);
    $("play").textContent = replay.paused ? "play" : "pause";
  } else if (newest) {
    // sample stamp → screen: the server's monotonic clock mapped onto the page's
    const lat = now - (newest / 1e6 + clockOffset());
    if (isFinite(lat)) {
      latencies.push(lat);
      if (latencies.length > 300) latencies.shift();
    }
    const m = median(latencies);
    $("latency").textContent = `latency ${isFinite(m) ? m.toFixed(0) : "–"} ms (median, sample → screen)`;
    $("latency").dataset.medianMs = String(m);
  }
}

// ------------------------------------------------------------------ the loop

function draw(now) {
  requestAnimationFrame(draw);
  drawTimes.push(now);
  while (drawTimes.length && drawTimes[0] < now - 1000) drawTimes.shift();
  $("fps").textContent = `${drawTimes.length} fps`;
  $("fps").dataset.fps = String(drawTimes.length);
  const f = frame;
  if (f && f.robot && f.robot.pose) {
    // a new frame of reference, or a replay sought backwards: the path starts again
    const back = f.replay && lastReplayT !== null && f.replay.t_s < lastReplayT - 0.5;
    lastReplayT = f.replay ? f.replay.t_s : null;
    if (trailFrame !== f.robot.frame || back) { trail.length = 0; trailFrame = f.robot.frame; }
    const last = trail[trail.length - 1], p = f.robot.pose;
    if (!last || Math.hypot(p[0] - last[0], p[1] - last[1]) > 0.02) { trail.push([p[0], p[1]]); if (trail.length > 5000) trail.shift(); }
  }
  drawWorld(f);
  drawArm(f);
  drawForce(f);
  if (f && !frameDrawn) {
    frameDrawn = true;
    drawTexts(f, now);
    document.body.dataset.frames = String(Number(document.body.dataset.frames || 0) + 1);
  }
}

connect();
requestAnimationFrame(draw);
