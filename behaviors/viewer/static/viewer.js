// botlab viewer: one page for a live run (WebSocket frames) and a recorded one (timeline).
// Plain JS + canvas, no build step. State for tests and the console: window.botlab.
"use strict";

const $ = (id) => document.getElementById(id);
const STATUS_NAME = { R: "running", S: "success", F: "failure", "-": "idle" };

const B = window.botlab = {
  info: null, frame: null, mode: null, framesReceived: 0,
  mapVersion: 0, mapLoaded: false, cameraLoaded: false,
  selected: null, changes: [], trail: { true: [], est: [] },
  layers: { map: true, walls: true, particles: true, scan: true, path: true, crates: true, trail: true },
  view: null,          // {cx, cy, scale}: world point at the canvas centre, px per metre
  send: (cmd) => send(cmd),
};

let ws = null;
let mapImg = null;
let drawPending = false;
let wantTick = null, inFlight = false, playing = false, playTimer = null;

// ---------------------------------------------------------------------------------- start
async function start() {
  let info;
  try {
    info = await (await fetch("/api/info")).json();
  } catch (e) {
    setStatus("DISCONNECTED");
    banner("cannot reach the botlab server");
    return;
  }
  setInfo(info);
  if (info.mode === "replay") startReplay(info);
  else connect();
}

function setInfo(info) {
  B.info = info;
  B.mode = info.mode;
  $("mission").textContent = info.mission || "";
  $("mode").textContent = info.mode;
  $("live-controls").hidden = info.mode !== "live";
  $("timeline").hidden = info.mode !== "replay";
  buildTree(info.tree || []);
  if (!B.view) fit();
  scheduleDraw();
}

// ---------------------------------------------------------------------------------- live
function connect() {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  ws = new WebSocket(`${proto}//${location.host}/ws?ack=1`);   // acks: a slow page skips frames
  ws.onmessage = (ev) => {
    const msg = JSON.parse(ev.data);
    if (msg.type === "hello") { const hadTree = B.info && B.info.tree && B.info.tree.length; setInfo(msg); if (!hadTree) fit(); }
    else if (msg.type === "frame") liveFrame(msg);
    else if (msg.type === "control") controls(msg);
    else if (msg.type === "error") banner(msg.message);
    else if (msg.type === "ended") ended(msg);
  };
  ws.onclose = () => {
    if (B.ended) { if (B.frame && B.frame.run) setStatus(B.frame.run.status); return; }
    setStatus("DISCONNECTED");
    banner("connection to the run lost (the run ended, or the server stopped); retrying…");
    setTimeout(() => { if (!B.ended) start(); }, 1500);
  };
}

function send(cmd) {
  if (B.mode === "live" && ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify({ cmd }));
}

function liveFrame(f) {
  B.framesReceived += 1;
  B.ackPending = f.tick;
  const last = B.trail.true.length ? B.trail.true[B.trail.true.length - 1] : null;
  if (f.true && (!last || Math.hypot(f.true[0] - last[0], f.true[1] - last[1]) > 0.01)) B.trail.true.push(f.true.slice(0, 2));
  const lastE = B.trail.est.length ? B.trail.est[B.trail.est.length - 1] : null;
  if (f.est && (!lastE || Math.hypot(f.est[0] - lastE[0], f.est[1] - lastE[1]) > 0.01)) B.trail.est.push(f.est.slice(0, 2));
  if (B.trail.true.length > 4000) B.trail.true.splice(0, 1000);
  if (B.trail.est.length > 4000) B.trail.est.splice(0, 1000);
  f.trail = B.trail;
  showFrame(f);
  controls(f.run || {});
  if (f.run && f.run.ended) {
    B.ended = true;
    setStatus(f.run.status);
    banner(`run ended: ${f.run.status}${f.run.reason ? " — " + f.run.reason : ""}`);
  }
}

function controls(state) {
  if (B.mode !== "live") return;
  const over = B.ended || (B.frame && B.frame.run && B.frame.run.ended) || state.estop;
  $("btn-pause").disabled = over || state.paused;
  $("btn-resume").disabled = over || !state.paused;
  $("btn-step").disabled = over;
  $("btn-estop").disabled = over && !!state.estop;
  if (!(B.frame && B.frame.run && B.frame.run.ended)) setStatus(state.estop ? "STOPPED" : state.paused ? "PAUSED" : "RUNNING");
}

function ended(msg) {
  B.ended = true;
  if (msg.replay) {
    banner("the run ended; opening its replay…");
    const tick = B.frame ? B.frame.tick : "";
    setTimeout(() => { history.replaceState(null, "", `#tick=${tick}`); location.reload(); }, 600);
  } else if (B.frame && B.frame.run) {
    setStatus(B.frame.run.status);
  }
}

// ---------------------------------------------------------------------------------- replay
function startReplay(info) {
  const scrub = $("scrub");
  scrub.min = info.first_tick; scrub.max = info.last_tick; scrub.value = info.first_tick;
  $("tick-end").textContent = info.last_tick;
  if (info.status) banner(`recorded run: ${info.status}${info.reason ? " — " + info.reason : ""}`
    + (info.recorded_view ? "" : " (recorded before the viewer: statuses, poses and the final map only)"));
  scrub.addEventListener("input", () => goTo(+scrub.value));
  $("btn-play").onclick = togglePlay;
  $("btn-prev-change").onclick = () => jumpChange(-1);
  $("btn-next-change").onclick = () => jumpChange(+1);
  drawMarks();
  const asked = /tick=(\d+)/.exec(location.hash);      // a shared moment: ...#tick=N
  goTo(asked ? +asked[1] : info.first_tick);
}

function goTo(tick) {
  const info = B.info;
  tick = Math.max(info.first_tick, Math.min(info.last_tick, Math.round(tick)));
  $("scrub").value = tick;
  history.replaceState(null, "", `#tick=${tick}`);
  wantTick = tick;
  pump();
}

async function pump() {
  if (inFlight || wantTick === null) return;
  const tick = wantTick;
  wantTick = null;
  inFlight = true;
  try {
    const f = await (await fetch(`/api/frame?tick=${tick}`)).json();
    B.framesReceived += 1;
    showFrame(f);
  } catch (e) {
    banner(`cannot read tick ${tick}: ${e}`);
  } finally {
    inFlight = false;
    if (wantTick !== null) pump();
  }
}

function togglePlay() {
  playing = !playing;
  $("btn-play").textContent = playing ? "❚❚" : "▶";
  if (playTimer) clearInterval(playTimer);
  if (!playing) return;
  const fps = 20;
  playTimer = setInterval(() => {
    const speed = +$("play-speed").value;
    const dt = B.info.t_end / Math.max(1, B.info.last_tick - B.info.first_tick + 1);
    const step = Math.max(1, Math.round(speed / fps / (dt || 0.02)));
    const next = +$("scrub").value + step;
    if (next > B.info.last_tick) { togglePlay(); return; }
    goTo(next);
  }, 1000 / fps);
}

function jumpChange(dir) {
  const now = +$("scrub").value;
  const ticks = B.changes.map((c) => c.tick);
  const target = dir > 0 ? ticks.find((t) => t > now) : ticks.slice().reverse().find((t) => t < now);
  if (target !== undefined) goTo(target);
}

function drawMarks() {
  const c = $("marks"), info = B.info;
  if (!info || info.mode !== "replay") return;
  const w = c.clientWidth, h = c.clientHeight, dpr = window.devicePixelRatio || 1;
  c.width = w * dpr; c.height = h * dpr;
  const g = c.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, w, h);
  const inset = 8, span = Math.max(1, info.last_tick - info.first_tick);
  const x = (tick) => inset + (w - 2 * inset) * (tick - info.first_tick) / span;
  g.fillStyle = "#90a4ae";
  for (const e of info.events || []) g.fillRect(x(e.tick) - 0.5, 6, 1, 6);
  g.fillStyle = "#c62828";
  for (const f of info.failures || []) g.fillRect(x(f.tick) - 1, 3, 2, 9);
  g.fillStyle = "#1565c0";
  for (const ch of B.changes) g.fillRect(x(ch.tick) - 1, 0, 2, 5);
}

// ---------------------------------------------------------------------------------- panels
function buildTree(nodes) {
  const box = $("tree");
  box.innerHTML = "";
  for (const n of nodes) {
    const row = document.createElement("div");
    row.className = "node";
    row.dataset.path = n.path;
    row.dataset.status = "-";
    row.style.paddingLeft = `${4 + 14 * n.depth}px`;
    row.title = n.path;
    row.innerHTML = `<span class="dot"></span><span class="name"></span><span class="type"></span><span class="fb"></span>`;
    row.querySelector(".name").textContent = n.name;
    row.querySelector(".type").textContent = n.type && n.type !== n.name ? n.type : "";
    row.onclick = () => selectNode(n.path);
    box.appendChild(row);
  }
}

function updateTree(nodes) {
  for (const row of $("tree").children) {
    const st = nodes[row.dataset.path];
    if (!st) continue;
    if (row.dataset.status !== st[0]) row.dataset.status = st[0];
    const fb = row.querySelector(".fb");
    if (fb.textContent !== st[1]) { fb.textContent = st[1]; fb.title = st[1]; }
  }
  if (B.selected && nodes[B.selected]) {
    const [s, fb] = nodes[B.selected];
    $("node-feedback").textContent = `${STATUS_NAME[s] || s}${fb ? ": " + fb : ""}`;
    for (const li of $("node-changes").children) li.classList.toggle("current", +li.dataset.tick === B.frame.tick);
  }
}

async function selectNode(path) {
  B.selected = path;
  for (const row of $("tree").children) row.classList.toggle("selected", row.dataset.path === path);
  $("node-panel").hidden = false;
  $("node-title").textContent = path;
  const list = $("node-changes");
  list.innerHTML = "";
  B.changes = [];
  if (B.mode === "replay") {
    $("node-nav").hidden = false;
    const data = await (await fetch(`/api/node?path=${encodeURIComponent(path)}`)).json();
    B.changes = data.changes;
    for (const ch of data.changes) {
      const li = document.createElement("li");
      li.dataset.tick = ch.tick;
      li.textContent = `tick ${ch.tick} (t ${ch.t.toFixed(2)} s): ${STATUS_NAME[ch.from] || ch.from} → ${STATUS_NAME[ch.to] || ch.to}`
        + (ch.why ? ` — ${ch.why}` : "");
      li.onclick = () => goTo(ch.tick);
      list.appendChild(li);
    }
    drawMarks();
  }
  if (B.frame) updateTree(B.frame.nodes || {});
}

function updateBlackboard(bb) {
  const table = $("bb");
  const keys = Object.keys(bb || {});
  if (table.rows.length !== keys.length || [...table.rows].some((r, i) => r.cells[0].textContent !== keys[i])) {
    table.innerHTML = "";
    for (const k of keys) { const r = table.insertRow(); r.insertCell().textContent = k; r.insertCell(); }
  }
  keys.forEach((k, i) => { const c = table.rows[i].cells[1]; if (c.textContent !== bb[k]) c.textContent = bb[k]; });
}

function showFrame(f) {
  B.frame = f;
  $("time").textContent = f.t.toFixed(2);
  $("tick").textContent = f.tick;
  $("speed").textContent = f.vel ? `v ${f.vel[0].toFixed(2)} m/s  ω ${f.vel[1].toFixed(2)} rad/s` : "";
  updateTree(f.nodes || {});
  updateBlackboard(f.bb);
  if (B.mode === "replay" && f.run) setStatus(f.run.status);
  if (f.map && f.map.url !== (mapImg && mapImg.dataset.url)) {
    const img = new Image();
    img.dataset.url = f.map.url;
    img.onload = () => { mapImg = img; mapImg.meta = f.map; B.mapLoaded = true; B.mapVersion += 1; scheduleDraw(); };
    img.src = f.map.url;
  } else if (!f.map && B.mode === "replay") {
    mapImg = null;
  }
  if (f.camera) {
    $("camera-panel").hidden = false;
    const cam = $("camera");
    if (cam.dataset.url !== f.camera.url && !cam.dataset.loading) {
      cam.dataset.loading = "1";
      cam.onload = cam.onerror = () => { delete cam.dataset.loading; B.cameraLoaded = true; };
      cam.dataset.url = f.camera.url;
      cam.src = f.camera.url;
    }
  }
  scheduleDraw();
}

function setStatus(s) {
  const el = $("status");
  el.textContent = s;
  el.dataset.state = s;
}

function banner(text) {
  const b = $("banner");
  b.hidden = !text;
  b.textContent = text || "";
}

// ---------------------------------------------------------------------------------- drawing
const canvas = $("canvas");

function worldBounds() {
  const w = (B.info && B.info.world) || {};
  if (w.bounds) return w.bounds;
  const pts = [];
  for (const p of Object.values(w.places || {})) pts.push(p);
  const f = B.frame;
  if (f && f.map) pts.push([f.map.origin[0], f.map.origin[1]], [f.map.origin[0] + f.map.w * f.map.res, f.map.origin[1] + f.map.h * f.map.res]);
  if (f && f.est) pts.push(f.est);
  if (!pts.length) return [-2, -2, 2, 2];
  const xs = pts.map((p) => p[0]), ys = pts.map((p) => p[1]);
  return [Math.min(...xs) - 0.5, Math.min(...ys) - 0.5, Math.max(...xs) + 0.5, Math.max(...ys) + 0.5];
}

function fit() {
  const [x0, y0, x1, y1] = worldBounds();
  const w = canvas.clientWidth || 800, h = canvas.clientHeight || 600;
  B.view = { cx: (x0 + x1) / 2, cy: (y0 + y1) / 2, scale: 0.92 * Math.min(w / (x1 - x0), h / (y1 - y0)) };
  scheduleDraw();
}

function w2c(x, y) {
  const v = B.view;
  return [canvas.clientWidth / 2 + (x - v.cx) * v.scale, canvas.clientHeight / 2 - (y - v.cy) * v.scale];
}

function scheduleDraw() {
  if (drawPending) return;
  drawPending = true;
  requestAnimationFrame(() => {
    drawPending = false;
    draw();
    if (B.ackPending !== undefined) {               // drawn: the server may send the next frame
      if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify({ ack: B.ackPending }));
      B.ackPending = undefined;
    }
  });
}

function draw() {
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth, h = canvas.clientHeight;
  if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
    canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr);
  }
  const g = canvas.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, w, h);
  if (!B.view) return;
  const f = B.frame || {}, world = (B.info && B.info.world) || {}, L = B.layers, s = B.view.scale;

  if (L.map && mapImg && mapImg.meta) {
    const m = mapImg.meta;
    const [cx, cy] = w2c(m.origin[0], m.origin[1] + m.h * m.res);
    g.imageSmoothingEnabled = false;
    g.globalAlpha = 0.9;
    g.drawImage(mapImg, cx, cy, m.w * m.res * s, m.h * m.res * s);
    g.globalAlpha = 1;
  }
  if (L.walls && world.edges) {
    g.strokeStyle = "rgba(40,40,40,.55)"; g.lineWidth = 1.5;
    g.beginPath();
    for (const e of world.edges) { const a = w2c(e[0], e[1]), b = w2c(e[2], e[3]); g.moveTo(a[0], a[1]); g.lineTo(b[0], b[1]); }
    g.stroke();
  }
  g.font = "11px system-ui"; g.fillStyle = "#546e7a"; g.strokeStyle = "#546e7a"; g.lineWidth = 1;
  const spots = {};                                   // places at one spot share a label ("home, start")
  for (const [name, p] of Object.entries(world.places || {})) {
    const key = `${p[0].toFixed(2)},${p[1].toFixed(2)}`;
    (spots[key] = spots[key] || { p, names: [] }).names.push(name);
  }
  for (const { p, names } of Object.values(spots)) {
    const [x, y] = w2c(p[0], p[1]);
    g.beginPath(); g.moveTo(x - 4, y); g.lineTo(x + 4, y); g.moveTo(x, y - 4); g.lineTo(x, y + 4); g.stroke();
    g.fillText(names.join(", "), x + 5, y - 4);
  }
  if (L.trail && f.trail) {
    polyline(g, f.trail.true, "rgba(46,125,50,.65)", 1.5);
    polyline(g, f.trail.est, "rgba(21,101,192,.55)", 1.2);
  }
  if (L.path && f.path && f.path.length) {
    polyline(g, f.path, "#8e24aa", 2.5);
    const end = f.path[f.path.length - 1];
    dot(g, end[0], end[1], 4, "#8e24aa");
  }
  g.strokeStyle = "#78909c"; g.lineWidth = 1.5;
  for (const b of f.blacklist || []) { const [x, y] = w2c(b[0], b[1]); g.beginPath(); g.moveTo(x - 4, y - 4); g.lineTo(x + 4, y + 4); g.moveTo(x - 4, y + 4); g.lineTo(x + 4, y - 4); g.stroke(); }
  for (const [key, p] of Object.entries(f.marks || {})) {
    const [x, y] = w2c(p[0], p[1]);
    g.fillStyle = key.includes("frontier") ? "#c828c8" : "#ef6c00";
    g.beginPath(); g.moveTo(x, y - 7); g.lineTo(x + 6, y); g.lineTo(x, y + 7); g.lineTo(x - 6, y); g.closePath(); g.fill();
    g.fillStyle = "#333"; g.fillText(key, x + 8, y + 4);
  }
  if (L.crates) {
    for (const c of f.true_crates || []) square(g, c.x, c.y, c.th, c.size || 0.15, c.carried ? "rgba(141,110,99,.35)" : "rgba(141,110,99,.75)", null, `${c.id}${c.level ? " L" + c.level : ""}`);
    for (const c of f.crates || []) {
      square(g, c.x, c.y, c.th, 0.15, c.seen ? "rgba(251,192,45,.55)" : null, "#1565c0", null);
      const [x, y] = w2c(c.x, c.y);
      g.strokeStyle = "rgba(21,101,192,.5)"; g.beginPath(); g.arc(x, y, Math.max(2, 2 * c.std * s), 0, 2 * Math.PI); g.stroke();
    }
  }
  if (L.particles) {
    g.fillStyle = "rgba(229,57,53,.55)";
    for (const p of f.particles || []) { const [x, y] = w2c(p[0], p[1]); g.fillRect(x - 1, y - 1, 2, 2); }
  }
  if (L.scan && f.scan) {
    g.fillStyle = "rgba(255,87,34,.85)";
    for (const [wx, wy] of scanPoints(f)) {
      const [x, y] = w2c(wx, wy);
      g.fillRect(x - 1.5, y - 1.5, 3, 3);
    }
  }
  const radius = world.robot_radius || 0.1;
  if (f.true) robot(g, f.true, radius, "rgba(46,125,50,.25)", "#2e7d32");
  if (f.est) {
    if (f.cov) ellipse(g, f.est, f.cov);
    robot(g, f.est, radius, null, "#1565c0");
  }
}

function scanPoints(f) {
  // The server sends the scan as world points, each ray drawn from the estimate at its own time
  // (hal.messages.scan_to_world, as topdown.png and the video). Runs recorded before that hold
  // robot-frame rays, drawn here from the one pose they were recorded with.
  if (f.scan.pts) return f.scan.pts;
  const p = f.scan_pose || f.est;
  if (!p || !f.scan.r) return [];
  return f.scan.r.map((r, i) => [p[0] + r * Math.cos(p[2] + f.scan.th[i]), p[1] + r * Math.sin(p[2] + f.scan.th[i])]);
}

function polyline(g, pts, color, width) {
  if (!pts || pts.length < 2) return;
  g.strokeStyle = color; g.lineWidth = width;
  g.beginPath();
  pts.forEach((p, i) => { const [x, y] = w2c(p[0], p[1]); if (i) g.lineTo(x, y); else g.moveTo(x, y); });
  g.stroke();
}

function dot(g, x, y, r, color) {
  const [cx, cy] = w2c(x, y);
  g.fillStyle = color; g.beginPath(); g.arc(cx, cy, r, 0, 2 * Math.PI); g.fill();
}

function robot(g, p, radius, fill, stroke) {
  const [x, y] = w2c(p[0], p[1]);
  const r = Math.max(4, radius * B.view.scale);
  g.beginPath(); g.arc(x, y, r, 0, 2 * Math.PI);
  if (fill) { g.fillStyle = fill; g.fill(); }
  g.strokeStyle = stroke; g.lineWidth = 2; g.stroke();
  g.beginPath(); g.moveTo(x, y); g.lineTo(x + r * Math.cos(p[2]), y - r * Math.sin(p[2])); g.stroke();
}

function ellipse(g, p, cov) {
  // 2-sigma ellipse of the particles' x, y spread; a wedge of +-2 sigma heading.
  const [sx, sy, rho, sth] = cov;
  const a = sx * sx, b = rho * sx * sy, d = sy * sy;
  const tr = a + d, det = a * d - b * b, disc = Math.sqrt(Math.max(0, tr * tr / 4 - det));
  const l1 = tr / 2 + disc, l2 = Math.max(0, tr / 2 - disc);
  const ang = Math.abs(b) < 1e-12 ? (a >= d ? 0 : Math.PI / 2) : Math.atan2(l1 - a, b);
  const s = B.view.scale, [x, y] = w2c(p[0], p[1]);
  g.fillStyle = "rgba(21,101,192,.18)"; g.strokeStyle = "rgba(21,101,192,.8)"; g.lineWidth = 1;
  g.beginPath(); g.ellipse(x, y, Math.max(1.5, 2 * Math.sqrt(l1) * s), Math.max(1.5, 2 * Math.sqrt(l2) * s), -ang, 0, 2 * Math.PI);
  g.fill(); g.stroke();
  if (sth > 0.005) {
    const r = 0.25 * s;
    g.beginPath(); g.moveTo(x, y); g.arc(x, y, r, -(p[2] + 2 * sth), -(p[2] - 2 * sth)); g.closePath();
    g.fillStyle = "rgba(21,101,192,.12)"; g.fill();
  }
}

function square(g, x, y, th, size, fill, stroke, label) {
  const h = size / 2, c = Math.cos(th), sn = Math.sin(th);
  const pts = [[h, h], [-h, h], [-h, -h], [h, -h]].map(([u, v]) => w2c(x + c * u - sn * v, y + sn * u + c * v));
  g.beginPath(); pts.forEach(([px, py], i) => (i ? g.lineTo(px, py) : g.moveTo(px, py))); g.closePath();
  if (fill) { g.fillStyle = fill; g.fill(); }
  if (stroke) { g.strokeStyle = stroke; g.lineWidth = 2; g.stroke(); }
  const face = w2c(x + c * h, y + sn * h);            // the tag's face (+x, the pallet side)
  g.strokeStyle = "#111"; g.lineWidth = 2;
  g.beginPath(); g.moveTo(...w2c(x + c * h - sn * h * 0.6, y + sn * h + c * h * 0.6)); g.lineTo(...w2c(x + c * h + sn * h * 0.6, y + sn * h - c * h * 0.6)); g.stroke();
  if (label) { g.fillStyle = "#3e2723"; g.fillText(label, face[0] + 3, face[1] - 3); }
}

// ---------------------------------------------------------------------------------- input
let drag = null;
canvas.addEventListener("mousedown", (e) => { drag = { x: e.clientX, y: e.clientY, cx: B.view.cx, cy: B.view.cy }; canvas.style.cursor = "grabbing"; });
window.addEventListener("mouseup", () => { drag = null; canvas.style.cursor = "grab"; });
window.addEventListener("mousemove", (e) => {
  if (!drag) return;
  B.view.cx = drag.cx - (e.clientX - drag.x) / B.view.scale;
  B.view.cy = drag.cy + (e.clientY - drag.y) / B.view.scale;
  scheduleDraw();
});
canvas.addEventListener("wheel", (e) => {
  e.preventDefault();
  const rect = canvas.getBoundingClientRect(), v = B.view;
  const mx = e.clientX - rect.left - rect.width / 2, my = e.clientY - rect.top - rect.height / 2;
  const wx = v.cx + mx / v.scale, wy = v.cy - my / v.scale;
  v.scale *= Math.exp(-e.deltaY * 0.0015);
  v.cx = wx - mx / v.scale; v.cy = wy + my / v.scale;
  scheduleDraw();
}, { passive: false });
canvas.addEventListener("dblclick", fit);
$("btn-fit").onclick = fit;
window.addEventListener("resize", () => { scheduleDraw(); drawMarks(); });
for (const box of document.querySelectorAll("#layers input")) box.onchange = () => { B.layers[box.dataset.layer] = box.checked; scheduleDraw(); };
$("btn-pause").onclick = () => send("pause");
$("btn-resume").onclick = () => send("resume");
$("btn-step").onclick = () => send("step");
$("btn-estop").onclick = () => send("estop");
window.addEventListener("keydown", (e) => {
  if (e.target.tagName === "INPUT" && e.target.type !== "range") return;
  if (B.mode === "live") {
    if (e.key === " ") { e.preventDefault(); send(B.frame && B.frame.run && B.frame.run.paused ? "resume" : "pause"); }
    else if (e.key === "s") send("step");
  } else if (B.mode === "replay") {
    if (e.key === " ") { e.preventDefault(); togglePlay(); }
    else if (e.key === "ArrowRight" && e.target.id !== "scrub") goTo(+$("scrub").value + (e.shiftKey ? 50 : 1));
    else if (e.key === "ArrowLeft" && e.target.id !== "scrub") goTo(+$("scrub").value - (e.shiftKey ? 50 : 1));
  }
});

start();
