// replay view: the plan of a run drawn from the log, stepped and scrubbed in the page.
// Everything the plan needs is loaded once (/api/scene, /api/rows); the explain panel,
// the timeline plot and the 3D frame are asked of the server on demand.
"use strict";

const view = (window.replayView = { ready: false });
const $ = (id) => document.getElementById(id);
const canvas = $("plan");
const ctx = canvas.getContext("2d");
const GOLDEN = 0.618033988749895;

let scene, tickStarts, agentOf, xy, frame = 0, nFrames = 1, playing = false, last = null;
let selected = null, fit = null;
const layers = { ids: true, trails: true, density: false, exits: true };

async function load() {
  scene = await (await fetch("/api/scene")).json();
  const buffer = await (await fetch("/api/rows")).arrayBuffer();
  const T = scene.times.length, N = scene.n_rows;
  tickStarts = new Int32Array(buffer, 0, T + 1);
  agentOf = new Int32Array(buffer, 4 * (T + 1), N);
  xy = new Float32Array(buffer, 4 * (T + 1 + N), 2 * N);
  const start = scene.times[0], end = scene.times[T - 1], fps = scene.fps;
  // The animation's frame grid: from the first tick to one at or just after the last.
  nFrames = Math.floor((end - start) * fps + 1e-6) + 1;
  if ((nFrames - 1) / fps < end - start - 1e-9) nFrames += 1;
  $("scrub").max = nFrames - 1;
  $("name").textContent = scene.name;
  fitView();
  draw();
  view.ready = true;
  $("status").textContent = "ready";
}

function frameTime(f) { return scene.times[0] + f / scene.fps; }

function tickAt(t) { // the log's tick nearest t
  const times = scene.times;
  let lo = 0, hi = times.length - 1;
  while (hi - lo > 1) { const mid = (lo + hi) >> 1; if (times[mid] <= t) lo = mid; else hi = mid; }
  return Math.abs(times[hi] - t) < Math.abs(times[lo] - t) ? hi : lo;
}

function fitView() {
  let [x0, y0, x1, y1] = scene.bounds;
  for (const ring of scene.walkable) for (const [x, y] of ring) {
    x0 = Math.min(x0, x); y0 = Math.min(y0, y); x1 = Math.max(x1, x); y1 = Math.max(y1, y);
  }
  const margin = 0.5, w = canvas.width, h = canvas.height;
  const scale = Math.min(w / (x1 - x0 + 2 * margin), h / (y1 - y0 + 2 * margin));
  const ox = (w - scale * (x1 - x0)) / 2 - scale * x0, oy = (h + scale * (y1 - y0)) / 2 + scale * y0;
  fit = { scale, ox, oy };
}

function toScreen(x, y) { return [fit.ox + fit.scale * x, fit.oy - fit.scale * y]; }
function toWorld(px, py) { return [(px - fit.ox) / fit.scale, (fit.oy - py) / fit.scale]; }

function hue(id) { // the renderer's colour by id: hsv(id * golden ratio, 0.65, 0.85)
  const h = ((id * GOLDEN) % 1 + 1) % 1;
  return `hsl(${Math.round(360 * h)}, 60%, 52%)`;
}

function path(ring) {
  ctx.moveTo(...toScreen(ring[0][0], ring[0][1]));
  for (const [x, y] of ring.slice(1)) ctx.lineTo(...toScreen(x, y));
  ctx.closePath();
}

function drawGeometry() {
  ctx.beginPath();
  for (const ring of scene.walkable) path(ring);
  ctx.fillStyle = "#ecebe6"; ctx.fill("evenodd");
  ctx.strokeStyle = "#777"; ctx.lineWidth = 1.5; ctx.stroke();
  ctx.fillStyle = "#8a8f98";
  for (const rings of scene.obstacles) { ctx.beginPath(); for (const r of rings) path(r); ctx.fill("evenodd"); }
  if (!layers.exits) return;
  for (const exit of scene.exits) {
    ctx.beginPath(); path(exit);
    ctx.fillStyle = "rgba(20,160,60,0.4)"; ctx.fill(); ctx.strokeStyle = "#148c3c"; ctx.stroke();
  }
  ctx.font = "12px sans-serif";
  for (const area of scene.areas) {
    ctx.beginPath(); path(area.polygon);
    ctx.fillStyle = "rgba(40,90,220,0.15)"; ctx.fill(); ctx.strokeStyle = "#285adc"; ctx.stroke();
    const [x, y] = toScreen(area.polygon[0][0], area.polygon[0][1]);
    ctx.fillStyle = "#285adc"; ctx.fillText(area.name, x + 3, y - 3);
  }
}

function drawDensity(k) { // classic density: agents per 1 m cell / 1 m²
  const counts = new Map();
  for (let r = tickStarts[k]; r < tickStarts[k + 1]; r++) {
    const key = Math.floor(xy[2 * r]) + "," + Math.floor(xy[2 * r + 1]);
    counts.set(key, (counts.get(key) || 0) + 1);
  }
  for (const [key, n] of counts) {
    const [cx, cy] = key.split(",").map(Number);
    const [x0, y0] = toScreen(cx, cy + 1);
    const u = Math.min(n / 4, 1);
    ctx.fillStyle = `rgba(${Math.round(250 - 60 * u)},${Math.round(200 - 200 * u)},40,${0.25 + 0.5 * u})`;
    ctx.fillRect(x0, y0, fit.scale, fit.scale);
  }
}

function drawTrails(k, t) {
  const since = t - scene.trail_s, trails = new Map();
  let first = k;
  while (first > 0 && scene.times[first - 1] >= since) first--;
  for (let j = first; j <= k; j++) {
    for (let r = tickStarts[j]; r < tickStarts[j + 1]; r++) {
      const a = agentOf[r];
      if (!trails.has(a)) trails.set(a, []);
      trails.get(a).push(toScreen(xy[2 * r], xy[2 * r + 1]));
    }
  }
  ctx.lineWidth = 1.5;
  for (const [a, points] of trails) {
    if (points.length < 2) continue;
    ctx.beginPath(); ctx.moveTo(...points[0]);
    for (const p of points.slice(1)) ctx.lineTo(...p);
    ctx.strokeStyle = hue(scene.agent_ids[a]); ctx.globalAlpha = 0.6; ctx.stroke(); ctx.globalAlpha = 1;
  }
}

function drawAgents(k) {
  const radius = Math.max(3, 0.25 * fit.scale);
  ctx.font = "11px sans-serif"; ctx.textAlign = "center";
  for (let r = tickStarts[k]; r < tickStarts[k + 1]; r++) {
    const id = scene.agent_ids[agentOf[r]];
    const [x, y] = toScreen(xy[2 * r], xy[2 * r + 1]);
    ctx.beginPath(); ctx.arc(x, y, radius, 0, 2 * Math.PI);
    ctx.fillStyle = hue(id); ctx.fill();
    ctx.strokeStyle = "#333"; ctx.lineWidth = 1; ctx.stroke();
    if (id === selected) {
      ctx.beginPath(); ctx.arc(x, y, radius + 4, 0, 2 * Math.PI);
      ctx.strokeStyle = "#ffb000"; ctx.lineWidth = 3; ctx.stroke();
    }
    if (layers.ids || id === selected) { ctx.fillStyle = "#111"; ctx.fillText(String(id), x, y - radius - 3); }
  }
  ctx.textAlign = "start";
}

function draw() {
  const t = frameTime(frame), k = tickAt(t);
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  drawGeometry();
  if (layers.density) drawDensity(k);
  if (layers.trails) drawTrails(k, t);
  drawAgents(k);
  $("time").textContent = `t = ${t.toFixed(2)} s  frame ${frame}`;
  $("scrub").value = frame;
  if (document.activeElement !== $("jump")) $("jump").value = t.toFixed(2);
}

function setFrame(f) { frame = Math.max(0, Math.min(nFrames - 1, Math.round(f))); draw(); }

function tick(now) {
  if (!playing) { last = null; return; }
  if (last !== null) {
    const advance = ((now - last) / 1000) * scene.fps * Number($("speed").value);
    view.clock = (view.clock || frame) + advance;
    setFrame(view.clock);
    if (frame >= nFrames - 1) setPlaying(false);
  }
  last = now;
  requestAnimationFrame(tick);
}

function setPlaying(on) {
  playing = on; view.clock = frame;
  $("play").textContent = on ? "pause" : "play";
  if (on) requestAnimationFrame(tick);
}

view.screenOf = (id) => { // canvas pixel of an agent at the current tick (tests, tools)
  const k = tickAt(frameTime(frame));
  for (let r = tickStarts[k]; r < tickStarts[k + 1]; r++)
    if (scene.agent_ids[agentOf[r]] === id) return toScreen(xy[2 * r], xy[2 * r + 1]);
  return null;
};
view.frame = () => frame;
view.setFrame = setFrame;

async function select(id) {
  selected = id; draw();
  if (id === null) return;
  const t = frameTime(frame);
  $("panel").textContent = `agent ${id}: explaining ...`;
  const reply = await fetch(`/api/explain?agent=${id}&t=${t}`);
  const report = await reply.json();
  $("panel").textContent = reply.ok ? report.text : report.error;
  $("timeline").src = `/api/timeline.png?agent=${id}&t=${t}`;
}

canvas.addEventListener("click", (event) => {
  const box = canvas.getBoundingClientRect();
  const px = (event.clientX - box.left) * (canvas.width / box.width);
  const py = (event.clientY - box.top) * (canvas.height / box.height);
  const k = tickAt(frameTime(frame));
  let best = null, bestD = Math.max(12, 0.5 * fit.scale);
  for (let r = tickStarts[k]; r < tickStarts[k + 1]; r++) {
    const [x, y] = toScreen(xy[2 * r], xy[2 * r + 1]);
    const d = Math.hypot(x - px, y - py);
    if (d < bestD) { bestD = d; best = scene.agent_ids[agentOf[r]]; }
  }
  select(best);
});

document.addEventListener("keydown", (event) => {
  if (event.target.tagName === "INPUT" && event.target.type === "number") return;
  if (event.code === "Space") { event.preventDefault(); setPlaying(!playing); }
  else if (event.code === "ArrowRight") { event.preventDefault(); setFrame(frame + 1); }
  else if (event.code === "ArrowLeft") { event.preventDefault(); setFrame(frame - 1); }
});

$("play").onclick = () => setPlaying(!playing);
$("back").onclick = () => setFrame(frame - 1);
$("forward").onclick = () => setFrame(frame + 1);
$("scrub").oninput = (e) => setFrame(Number(e.target.value));
$("jump").onchange = (e) => setFrame((Number(e.target.value) - scene.times[0]) * scene.fps);
for (const box of document.querySelectorAll("[data-layer]"))
  box.onchange = () => { layers[box.dataset.layer] = box.checked; draw(); };
$("render3d").onclick = () => {
  const names = [...document.querySelectorAll("[data-overlay]:checked")].map((b) => b.dataset.overlay);
  $("status").textContent = "rendering 3D frame ...";
  const img = $("frame");
  img.onload = () => { $("status").textContent = "ready"; };
  img.onerror = () => { $("status").textContent = "3D frame failed"; };
  img.src = `/api/frame.png?t=${frameTime(frame)}&overlay=${names.join(",")}`;
};

load().catch((err) => { $("status").textContent = `failed: ${err}`; });
