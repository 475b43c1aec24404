// xfuzzy explore: the page. Plain JavaScript and canvas; every string from the server is shown with
// textContent (never as HTML). window.explore holds the last data, for the tests and the curious.
"use strict";

const app = {
  info: null, state: null, occlusion: null, trajectory: null, pose: null, step: 0,
  busy: 0, fine: false, timer: null, drag: null, timing: {},  // timing: ms marks of the last move's panels
};
window.explore = app;
const $ = (id) => document.getElementById(id);
const KEY_TURN = Math.PI / 36, KEY_MOVE = 0.05, HANDLE = 0.35, PLAY_MS = 50;

function status(text, error) {
  const el = $("status");
  el.textContent = text;
  el.className = error ? "error" : "";
}

async function getJSON(path, params) {
  const query = params ? "?" + new URLSearchParams(params).toString() : "";
  const res = await fetch(path + query, { cache: "no-store" });
  const data = await res.json();
  if (!res.ok) throw new Error(data.error || res.statusText);
  return data;
}

function poseParams(pose) {
  return { x: String(pose[0]), y: String(pose[1]), theta: String(pose[2]) };
}

function samePose(a, b) {
  return a && b && a[0] === b[0] && a[1] === b[1] && a[2] === b[2];
}

function fixed(v, d) {
  return v === null || v === undefined ? "none" : v.toFixed(d === undefined ? 3 : d);
}

function sci(v) {
  if (v === null || v === undefined) return "none";
  if (v === 0) return "0";
  return Math.abs(v) < 1e-3 || Math.abs(v) >= 1e4 ? v.toExponential(2) : v.toPrecision(3);
}

function cell(row, text, cls) {
  const td = document.createElement("td");
  td.textContent = text;
  if (cls) td.className = cls;
  row.appendChild(td);
  return td;
}

// ------------------------------------------------------------------ the fixed part (from /api/info)
function buildTables(info) {
  const names = info.controller.input_names;
  const sensors = $("sensors").tBodies[0], sens = $("sensitivity").tBodies[0], rules = $("rules").tBodies[0];
  names.forEach((name, k) => {
    const r = sensors.insertRow();
    cell(r, name, "text");
    ["lidar", "cnn", "reg", "prob", "read"].forEach((what) => {
      cell(r, "-", what === "cnn" || what === "reg" || what === "prob" ? "cnn" : "").id = `${what}-${k + 1}`;
    });
    const s = sens.insertRow();
    cell(s, name, "text");
    ["grad", "flip", "flipv"].forEach((what) => { cell(s, "-").id = `${what}-${k + 1}`; });
  });
  info.controller.rules.forEach((text, i) => {
    const r = rules.insertRow();
    r.id = `rule-${i + 1}`;
    cell(r, `R${i + 1}`, "text");
    cell(r, text, "text");
    cell(r, "-", "mu");
    cell(r, "-", "raw");
    cell(r, "-", "log");
    const w = cell(r, "-", "w");
    w.id = `w-${i + 1}`;
  });
  const box = $("memberships");
  names.forEach((name, k) => {
    const fig = document.createElement("figure");
    const c = document.createElement("canvas");
    c.width = 260; c.height = 110; c.id = `mf-${k + 1}`;
    const cap = document.createElement("figcaption");
    cap.textContent = name;
    fig.appendChild(c); fig.appendChild(cap); box.appendChild(fig);
  });
}

function setup(info) {
  app.info = info;
  $("label").textContent = info.label;
  $("world-name").textContent = info.world.name;
  document.body.classList.toggle("lidar", !info.camera);
  $("camera-panel").hidden = !info.camera;
  if (info.camera) {
    for (const id of ["frame", "occlusion"]) { $(id).width = info.camera.width; $(id).height = info.camera.height; }
  }
  $("steps").max = String(info.limits.max_play_steps);
  buildTables(info);
  const s = info.world.start_poses[0];
  app.pose = s ? [s[0], s[1], s[2]] : centre(info.world.bounds);
  drawWorld();
  requestState();
}

function centre(b) { return [(b[0] + b[2]) / 2, (b[1] + b[3]) / 2, 0]; }

// ------------------------------------------------------------------ the top view
function view() {
  const c = $("world"), b = app.info.world.bounds, pad = 10;
  const scale = Math.min((c.width - 2 * pad) / (b[2] - b[0]), (c.height - 2 * pad) / (b[3] - b[1]));
  return {
    scale,
    toCanvas: (x, y) => [pad + (x - b[0]) * scale, c.height - pad - (y - b[1]) * scale],
    toWorld: (px, py) => [b[0] + (px - pad) / scale, b[1] + (c.height - pad - py) / scale],
  };
}
app.toPage = (x, y) => {  // page coordinates of a world point (the tests drag with them)
  const r = $("world").getBoundingClientRect(), p = view().toCanvas(x, y);
  return [r.left + p[0] * r.width / $("world").width, r.top + p[1] * r.height / $("world").height];
};

function handlePoint(pose) {
  const d = app.info.robot.radius + HANDLE;
  return [pose[0] + d * Math.cos(pose[2]), pose[1] + d * Math.sin(pose[2])];
}

function polygonPath(ctx, v, points) {
  ctx.beginPath();
  points.forEach((p, i) => { const q = v.toCanvas(p[0], p[1]); if (i) ctx.lineTo(q[0], q[1]); else ctx.moveTo(q[0], q[1]); });
}

function drawWorld() {
  const c = $("world"), ctx = c.getContext("2d"), v = view(), info = app.info, b = info.world.bounds;
  ctx.clearRect(0, 0, c.width, c.height);
  polygonPath(ctx, v, [[b[0], b[1]], [b[2], b[1]], [b[2], b[3]], [b[0], b[3]]]);
  ctx.closePath(); ctx.strokeStyle = "#333"; ctx.lineWidth = 2; ctx.stroke();
  for (const o of info.world.obstacles) {
    polygonPath(ctx, v, o.polygon); ctx.closePath();
    ctx.fillStyle = "#bbb"; ctx.fill(); ctx.strokeStyle = "#555"; ctx.stroke();
  }
  drawTrajectory(ctx, v);
  drawLidar(ctx, v);
  drawRobot(ctx, v);
}

function drawTrajectory(ctx, v) {
  const t = app.trajectory;
  if (!t) return;
  ctx.lineWidth = 2;
  ctx.strokeStyle = "rgba(200, 60, 60, 0.35)";
  polygonPath(ctx, v, t.poses); ctx.stroke();
  ctx.strokeStyle = "#c83c3c";
  polygonPath(ctx, v, t.poses.slice(0, app.step + 1)); ctx.stroke();
}

function drawLidar(ctx, v) {
  const s = app.state;
  if (!s || !samePose(s.pose, app.pose)) return;
  const p = app.pose, sectors = app.info.lidar.sectors, range = app.info.lidar.max_range;
  sectors.forEach((edge, k) => {
    const d = s.lidar_in_range[k] ? s.lidar[k] : range;
    const c0 = v.toCanvas(p[0], p[1]);
    ctx.beginPath(); ctx.moveTo(c0[0], c0[1]);
    for (let j = 0; j <= 8; j++) {
      const a = p[2] + edge[0] + (edge[1] - edge[0]) * j / 8;
      const q = v.toCanvas(p[0] + d * Math.cos(a), p[1] + d * Math.sin(a));
      ctx.lineTo(q[0], q[1]);
    }
    ctx.closePath();
    ctx.fillStyle = s.lidar_in_range[k] ? `hsla(${40 + 50 * k}, 80%, 50%, 0.25)` : "rgba(120, 120, 120, 0.08)";
    ctx.fill();
  });
}

function drawRobot(ctx, v) {
  const p = app.pose, r = app.info.robot.radius * v.scale, c = v.toCanvas(p[0], p[1]);
  const h = v.toCanvas(...handlePoint(p));
  ctx.beginPath(); ctx.arc(c[0], c[1], r, 0, 2 * Math.PI);
  ctx.fillStyle = "#4a7bd0"; ctx.fill(); ctx.strokeStyle = "#123"; ctx.lineWidth = 1.5; ctx.stroke();
  ctx.beginPath(); ctx.moveTo(c[0], c[1]); ctx.lineTo(h[0], h[1]); ctx.strokeStyle = "#123"; ctx.stroke();
  ctx.beginPath(); ctx.arc(h[0], h[1], 6, 0, 2 * Math.PI); ctx.fillStyle = "#fff"; ctx.fill(); ctx.stroke();
  $("pose-line").textContent = `x = ${p[0].toFixed(3)} m, y = ${p[1].toFixed(3)} m, heading = ${(p[2] * 180 / Math.PI).toFixed(1)} deg`;
}

// ------------------------------------------------------------------ moving the robot
function inside(pt, poly) {
  let odd = false;
  for (let i = 0, j = poly.length - 1; i < poly.length; j = i++) {
    const a = poly[i], b = poly[j];
    if ((a[1] > pt[1]) !== (b[1] > pt[1]) && pt[0] < (b[0] - a[0]) * (pt[1] - a[1]) / (b[1] - a[1]) + a[0]) odd = !odd;
  }
  return odd;
}

function allowed(x, y) {
  const b = app.info.world.bounds, m = 1e-3;
  if (!(x > b[0] + m && x < b[2] - m && y > b[1] + m && y < b[3] - m)) return false;
  return !app.info.world.obstacles.some((o) => inside([x, y], o.polygon));
}

function wrap(a) { return Math.atan2(Math.sin(a), Math.cos(a)); }

function moveTo(pose, keepTrajectory) {
  if (!allowed(pose[0], pose[1])) return;
  stopPlay();
  if (!keepTrajectory) { app.trajectory = null; scrubber(); }
  app.pose = [pose[0], pose[1], pose[2]];
  app.timing = { moved: performance.now() };
  drawWorld();
  requestState();
}
app.moveTo = moveTo;

function pointer(ev) {
  const c = $("world"), r = c.getBoundingClientRect();
  return view().toWorld((ev.clientX - r.left) * c.width / r.width, (ev.clientY - r.top) * c.height / r.height);
}

function onDown(ev) {
  if (!app.pose) return;
  const w = pointer(ev), h = handlePoint(app.pose), s = view().scale;
  if (Math.hypot(w[0] - h[0], w[1] - h[1]) * s < 10) app.drag = { mode: "turn" };
  else if (Math.hypot(w[0] - app.pose[0], w[1] - app.pose[1]) <= app.info.robot.radius * 1.3) {
    app.drag = { mode: "move", dx: app.pose[0] - w[0], dy: app.pose[1] - w[1] };
  } else return;
  $("world").setPointerCapture(ev.pointerId);
  ev.preventDefault();
}

function onMove(ev) {
  if (!app.drag) return;
  const w = pointer(ev), p = app.pose;
  if (app.drag.mode === "turn") moveTo([p[0], p[1], Math.atan2(w[1] - p[1], w[0] - p[0])]);
  else moveTo([w[0] + app.drag.dx, w[1] + app.drag.dy, p[2]]);
}

function onKey(ev) {
  const p = app.pose, keys = {
    ArrowLeft: [p[0], p[1], wrap(p[2] + KEY_TURN)],
    ArrowRight: [p[0], p[1], wrap(p[2] - KEY_TURN)],
    ArrowUp: [p[0] + KEY_MOVE * Math.cos(p[2]), p[1] + KEY_MOVE * Math.sin(p[2]), p[2]],
    ArrowDown: [p[0] - KEY_MOVE * Math.cos(p[2]), p[1] - KEY_MOVE * Math.sin(p[2]), p[2]],
  };
  if (!p || !(ev.key in keys)) return;
  ev.preventDefault();
  moveTo(keys[ev.key]);
}

// ------------------------------------------------------------------ asking the server (latest pose wins)
const pending = { state: false };

async function requestState() {
  if (app.busy) { pending.state = true; return; }
  const pose = app.pose.slice();
  app.busy++;
  app.fine = false;
  try {
    const s = await getJSON("/api/state", poseParams(pose));
    if (samePose(pose, app.pose)) {
      app.state = s;
      showState(s);
      drawWorld();
      app.timing.state = performance.now();
      status(`computed in ${s.ms.toFixed(1)} ms`);
      if (app.info.camera) await requestOcclusion(pose);
    }
  } catch (e) {
    status(String(e.message), true);
  } finally {
    app.busy--;
  }
  if (pending.state) { pending.state = false; requestState(); } else if (!app.info.camera) app.fine = true;
}

// The maps come after the state, coarse first, then fine; a newer pose cuts the sequence short. (Asking for
// the coarse map beside the state did not bring it sooner on the two loaded cores, and slowed the state.)
async function requestOcclusion(pose) {
  for (const stride of app.info.limits.strides) {
    if (!samePose(pose, app.pose) || pending.state) return;
    const o = await getJSON("/api/occlusion", { ...poseParams(pose), stride: String(stride) });
    if (!samePose(pose, app.pose)) return;
    app.occlusion = o;
    drawOcclusion(o);
    app.timing[`map${stride}`] = performance.now();
  }
  app.fine = true;
}

// ------------------------------------------------------------------ the panels
function showState(s) {
  const n = app.info.controller.input_names.length;
  for (let k = 0; k < n; k++) {
    $(`lidar-${k + 1}`).textContent = fixed(s.lidar[k]) + (s.lidar_in_range[k] ? "" : " (out)");
    $(`read-${k + 1}`).textContent = fixed(s.read_as[k]);
    $(`grad-${k + 1}`).textContent = fixed(s.gradient[k]);
    $(`flip-${k + 1}`).textContent = s.flip_delta[k] === null ? "none in range" : fixed(s.flip_delta[k]);
    $(`flipv-${k + 1}`).textContent = fixed(s.flip_value[k]);
    if (s.cnn) {
      $(`cnn-${k + 1}`).textContent = fixed(s.cnn.distances[k]) + (s.cnn.in_range[k] ? "" : " (out)");
      $(`reg-${k + 1}`).textContent = fixed(s.cnn.regression[k]);
      $(`prob-${k + 1}`).textContent = fixed(s.cnn.probability[k]);
    }
  }
  $("steer").textContent = s.steer.toFixed(3);
  $("steer-band").textContent = s.cnn ? `band ${s.cnn.band[0].toFixed(2)} to ${s.cnn.band[1].toFixed(2)}` +
    (s.cnn.unsure ? " (unsure: the CNN's reading could change the decision)" : "") : "";
  $("steer-dir").textContent = s.steer > 0 ? "(turns left)" : s.steer < 0 ? "(turns right)" : "(straight)";
  const fail = [s.would_fail.collision ? "too close to a wall" : "", s.would_fail.lost_wall ? "S1 lost the wall" : ""];
  $("would-fail").textContent = fail.filter(Boolean).length ? "; here the episode would end: " + fail.filter(Boolean).join(", ") : "";
  $("why").textContent = s.why ? s.why.sentence : "";
  if (s.surface) drawSurface(s.surface);
  showRules(s);
  if (s.frame) drawFrame(s.frame);
  drawMemberships(s);
}

// The steering over the two inputs it is most sensitive to at this state (x to the right, y up).
function drawSurface(surf) {
  const canvas = $("surface"), ctx = canvas.getContext("2d");
  const nx = surf.x.length, ny = surf.y.length, w = canvas.width, h = canvas.height;
  let bound = 1e-9;
  surf.steer.forEach((row) => row.forEach((v) => { bound = Math.max(bound, Math.abs(v)); }));
  const cw = w / nx, ch = h / ny;
  for (let i = 0; i < nx; i++) {
    for (let j = 0; j < ny; j++) {
      const t = surf.steer[i][j] / bound; // -1 (right, red) .. 1 (left, blue)
      const r = t < 0 ? 255 : Math.round(255 * (1 - t)), b = t > 0 ? 255 : Math.round(255 * (1 + t));
      const g = Math.round(255 * (1 - Math.abs(t)));
      ctx.fillStyle = `rgb(${r},${g},${b})`;
      ctx.fillRect(i * cw, h - (j + 1) * ch, Math.ceil(cw), Math.ceil(ch));
    }
  }
  const span = (v, axis) => (v - axis[0]) / (axis[axis.length - 1] - axis[0]);
  const px = span(surf.point[0], surf.x) * w, py = h - span(surf.point[1], surf.y) * h;
  ctx.strokeStyle = "black";
  ctx.lineWidth = 2;
  ctx.beginPath();
  ctx.arc(px, py, 5, 0, 2 * Math.PI);
  ctx.stroke();
  $("surface-axes").textContent = `${surf.x_name} (across) and ${surf.y_name} (up)`;
}

function showRules(s) {
  s.normalised.forEach((w, i) => {
    const row = $(`rule-${i + 1}`);
    row.className = i === s.dominant ? "dominant" : "";
    row.querySelector("td.mu").textContent = s.membership[i].map((m) => sci(m)).join(" / ");
    row.querySelector("td.raw").textContent = sci(s.raw[i]);
    row.querySelector("td.log").textContent = s.log10_raw[i].toFixed(2);
    const td = $(`w-${i + 1}`);
    td.textContent = w.toFixed(3);
    const bar = document.createElement("span");
    bar.className = "bar";
    bar.style.width = `${Math.round(60 * w)}px`;
    td.appendChild(bar);
  });
}

function decodeFrame(frame) {
  const bytes = atob(frame.rgb), n = frame.width * frame.height, rgba = new Uint8ClampedArray(4 * n);
  for (let i = 0; i < n; i++) {
    rgba[4 * i] = bytes.charCodeAt(3 * i);
    rgba[4 * i + 1] = bytes.charCodeAt(3 * i + 1);
    rgba[4 * i + 2] = bytes.charCodeAt(3 * i + 2);
    rgba[4 * i + 3] = 255;
  }
  return new ImageData(rgba, frame.width, frame.height);
}

function drawFrame(frame) {
  $("frame").getContext("2d").putImageData(decodeFrame(frame), 0, 0);
}

function drawOcclusion(o) {
  const rows = o.map, h = rows.length, w = rows[0].length;
  let top = 0;
  rows.forEach((r) => r.forEach((v) => { if (v !== null) top = Math.max(top, Math.abs(v)); }));
  const img = new ImageData(w, h), grey = app.state && app.state.frame ? decodeFrame(app.state.frame).data : null;
  for (let y = 0; y < h; y++) {
    for (let x = 0; x < w; x++) {
      const v = rows[y][x], i = 4 * (y * w + x);
      const g = grey ? (grey[i] + grey[i + 1] + grey[i + 2]) / 6 + 40 : 128;
      if (v === null) { img.data.set([150, 150, 150, 255], i); continue; }
      const a = top > 0 ? Math.abs(v) / top : 0;
      const c = v >= 0 ? [220, 40, 40] : [40, 80, 220];
      img.data.set([g + a * (c[0] - g), g + a * (c[1] - g), g + a * (c[2] - g), 255], i);
    }
  }
  $("occlusion").getContext("2d").putImageData(img, 0, 0);
  $("occlusion-label").textContent = `${o.stride} px patches, largest |value| ${sci(top)} rad/s, ${o.ms.toFixed(0)} ms`;
}

function drawMemberships(s) {
  const ctl = app.info.controller, xs = ctl.curves.x, lo = ctl.universe[0], hi = ctl.universe[1];
  ctl.input_names.forEach((name, k) => {
    const c = $(`mf-${k + 1}`), ctx = c.getContext("2d"), px = (x) => 4 + (x - lo) / (hi - lo) * (c.width - 8);
    const py = (m) => c.height - 14 - m * (c.height - 22);
    ctx.clearRect(0, 0, c.width, c.height);
    ctl.curves.mu[k].forEach((curve, i) => {
      ctx.beginPath();
      curve.forEach((m, g) => { if (g) ctx.lineTo(px(xs[g]), py(m)); else ctx.moveTo(px(xs[g]), py(m)); });
      ctx.strokeStyle = i === s.dominant ? "#c83c3c" : "rgba(60, 60, 60, 0.35)";
      ctx.lineWidth = i === s.dominant ? 2.5 : 1;
      ctx.stroke();
    });
    const x = px(Math.min(Math.max(s.read_as[k], lo), hi));
    ctx.beginPath(); ctx.moveTo(x, 2); ctx.lineTo(x, c.height - 14); ctx.strokeStyle = "#4a7bd0"; ctx.lineWidth = 2; ctx.stroke();
    ctx.fillStyle = "#333"; ctx.font = "10px sans-serif";
    ctx.fillText(`${lo} m`, 2, c.height - 2); ctx.fillText(`${hi} m`, c.width - 28, c.height - 2);
    ctx.fillText(`${name} = ${s.read_as[k].toFixed(2)}`, c.width / 2 - 30, c.height - 2);
  });
}

// ------------------------------------------------------------------ play, stop, scrub
function scrubber() {
  const t = app.trajectory, slider = $("step");
  slider.disabled = !t;
  slider.max = t ? String(t.steps) : "0";
  slider.value = String(app.step);
  $("step-label").textContent = t ? String(app.step) : "-";
  $("step-count").textContent = t ? String(t.steps) : "-";
}

function showStep(t) {
  const traj = app.trajectory;
  app.step = t;
  scrubber();
  const p = traj.poses[t];
  app.pose = [p[0], p[1], p[2]];
  drawWorld();
  requestState();
}

async function play() {
  stopPlay();
  const steps = Math.max(1, Math.min(app.info.limits.max_play_steps, Math.floor(Number($("steps").value) || 1)));
  $("play").disabled = true;
  status("driving...");
  try {
    const t = await getJSON("/api/play", { ...poseParams(app.pose), steps: String(steps) });
    app.trajectory = t;
    const end = t.survived ? "survived every step" : t.collision ? "collision" : t.lost_wall ? "lost the wall" : "stopped";
    $("play-summary").textContent = `${t.steps} of ${t.max_steps} steps (${end}); ${t.laps.toFixed(2)} laps; computed in ${t.ms.toFixed(0)} ms`;
    app.step = 0;
    $("stop").disabled = false;
    app.timer = setInterval(() => {
      if (app.step >= t.steps) { stopPlay(); return; }
      showStep(app.step + 1);
    }, PLAY_MS);
  } catch (e) {
    status(String(e.message), true);
  } finally {
    $("play").disabled = false;
  }
}

function stopPlay() {
  if (app.timer !== null) clearInterval(app.timer);
  app.timer = null;
  $("stop").disabled = true;
}

function onScrub() {
  stopPlay();
  showStep(Number($("step").value));
}

window.addEventListener("DOMContentLoaded", async () => {
  const c = $("world");
  c.addEventListener("pointerdown", onDown);
  c.addEventListener("pointermove", onMove);
  c.addEventListener("pointerup", () => { app.drag = null; });
  c.addEventListener("keydown", onKey);
  $("play").addEventListener("click", play);
  $("stop").addEventListener("click", stopPlay);
  $("step").addEventListener("input", onScrub);
  try {
    setup(await getJSON("/api/info"));
  } catch (e) {
    status(String(e.message), true);
  }
});
