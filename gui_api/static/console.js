// Operator console of the studio's robot cameras. Plain JavaScript, no build step, no request
// leaves the API's own origin. Reads (the /console view, previews, events) need no token;
// every control needs the API token, entered once and kept in sessionStorage.
"use strict";

const API = "/api/v1";
const POLL_MS = 200;          // the /console view: five reads a second keep the overlay near the frame
const PLOT_WINDOW_S = 60;     // plots show the last minute
const JOG_PERIOD_MS = 100;    // a jog is valid 300 ms on the controller: resend well inside that
const EVENTS_KEPT = 200;      // events listed, newest first
const FPS_WINDOW_S = 2;       // tile frame rate over the last two seconds
const TOKEN_KEY = "studio.api_token";
const COLOURS = { tracking: "#00e6ff", initializing: "#ffaa00", lost: "#e62828", stopped: "#a0a0a0" };
const LINE_COLOURS = ["#58a6ff", "#f0883e", "#3fb950", "#d2a8ff", "#ff7b72", "#e3b341"];

const state = {
  token: sessionStorage.getItem(TOKEN_KEY) || "",
  view: null,            // the latest GET /console
  rundown: null,         // the run-down on air (scenes in order)
  tiles: new Map(),      // camera id -> tile
  history: { framing: new Map(), likelihood: new Map() },  // series id -> [[t_s, value]]
  pendingTake: null,     // performance.now() of the take click awaiting its on-air highlight
  onairEpoch: 0,         // counts on-air states applied from take replies (see pollView)
  lastTakeMs: null,
};
window.studioConsole = state;  // for the browser tests and the curious operator

const $ = (sel, root = document) => root.querySelector(sel);
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const fmt = (v, digits = 2, unit = "") => (v === null || v === undefined ? "—" : `${Number(v).toFixed(digits)}${unit}`);

function setText(el, text, cls) {
  if (el.textContent !== text) el.textContent = text;
  if (cls !== undefined) el.className = el.className.replace(/\bst-\S+/g, "").trim() + ` st-${cls}`;
}

function notice(text) {
  $("#notice").textContent = text;
}

function showMsg(el, text, error = false) {
  el.textContent = text;
  el.classList.toggle("error", error);
}

// ------------------------------------------------------------------ auth
function applyLock() {
  document.body.classList.toggle("locked", !state.token);
  $("#lock-state").textContent = state.token ? "unlocked" : "locked";
  for (const el of document.querySelectorAll(".ctl, .estop")) el.setAttribute("aria-disabled", String(!state.token));
}

function setToken(token) {
  state.token = token;
  if (token) sessionStorage.setItem(TOKEN_KEY, token);
  else sessionStorage.removeItem(TOKEN_KEY);
  applyLock();
}

$("#auth").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const t = $("#token").value.trim();
  $("#token").value = "";
  if (t) { setToken(t); notice(""); }
});
$("#lock").addEventListener("click", () => setToken(""));

// A control: refused without a token (no request is sent); the reply's detail goes to `msgEl`.
async function control(method, path, body, msgEl) {
  if (!state.token) {
    notice("Controls are locked: enter the API token to unlock them.");
    return null;
  }
  let r;
  try {
    r = await fetch(API + path, {
      method, headers: { "Content-Type": "application/json", Authorization: `Bearer ${state.token}` },
      body: body === undefined ? undefined : JSON.stringify(body),
    });
  } catch (e) {
    if (msgEl) showMsg(msgEl, `no answer from the API: ${e.message}`, true);
    return null;
  }
  const data = await r.json().catch(() => ({}));
  if (r.status === 401 || r.status === 403) {
    setToken("");
    notice(`The API refused the token (${r.status}): enter it again.`);
  }
  if (msgEl) {
    if (r.ok) showMsg(msgEl, "");
    else showMsg(msgEl, `${r.status} ${data.error || ""}: ${data.detail || r.statusText}`, true);
  }
  return { ok: r.ok, status: r.status, data };
}

// ------------------------------------------------------------------ tiles
function makeTile(cam) {
  const el = $("#tile-template").content.firstElementChild.cloneNode(true);
  el.id = `tile-${cam.id}`;
  el.dataset.camera = cam.id;
  el.dataset.robot = cam.robot;
  $(".name", el).textContent = `${cam.id} · ${cam.robot}`;
  $("#tiles").append(el);
  const canvas = $("canvas", el);
  const tile = { id: cam.id, robot: cam.robot, el, canvas, ctx: canvas.getContext("2d"), bitmap: null,
                 frames: 0, frameTimes: [], decoding: false, pending: null, drag: null, cam };
  el.classList.add("nosignal");
  canvas.addEventListener("pointerdown", (ev) => roiDown(tile, ev));
  canvas.addEventListener("pointermove", (ev) => roiMove(tile, ev));
  canvas.addEventListener("pointerup", (ev) => roiUp(tile, ev));
  canvas.addEventListener("pointercancel", () => { tile.drag = null; drawTile(tile); });
  state.tiles.set(cam.id, tile);
  applyLock();  // the new tile's controls
  streamPreview(tile);
  return tile;
}

function indexOfCrlf2(buf, from) {
  for (let i = from; i + 3 < buf.length; i++) {
    if (buf[i] === 13 && buf[i + 1] === 10 && buf[i + 2] === 13 && buf[i + 3] === 10) return i;
  }
  return -1;
}

// The bare MJPEG preview read with fetch: each JPEG is decoded and drawn on the canvas with the
// overlay on top, and counted (the tile's frame rate).
async function streamPreview(tile) {
  const dec = new TextDecoder();
  for (;;) {
    try {
      const r = await fetch(`${API}/cameras/${encodeURIComponent(tile.id)}/preview.mjpeg?overlay=false&fps=30`,
                            { cache: "no-store" });
      if (!r.ok || !r.body) throw new Error(`preview ${r.status}`);
      const reader = r.body.getReader();
      let buf = new Uint8Array(0);
      for (;;) {
        const { value, done } = await reader.read();
        if (done) break;
        const joined = new Uint8Array(buf.length + value.length);
        joined.set(buf);
        joined.set(value, buf.length);
        buf = joined;
        for (;;) {
          const he = indexOfCrlf2(buf, 0);
          if (he < 0) break;
          const m = /Content-Length:\s*(\d+)/i.exec(dec.decode(buf.subarray(0, he)));
          if (!m) { buf = buf.slice(he + 4); continue; }
          const n = Number(m[1]);
          if (buf.length < he + 4 + n) break;
          onJpeg(tile, buf.slice(he + 4, he + 4 + n));
          buf = buf.slice(he + 4 + n);
        }
      }
    } catch (e) {
      // no frames (camera silent, API restarting): show "no picture" and try again
    }
    tile.el.classList.add("nosignal");
    await sleep(1000);
  }
}

function onJpeg(tile, bytes) {
  if (tile.decoding) { tile.pending = bytes; return; }  // keep only the newest while one decodes
  tile.decoding = true;
  createImageBitmap(new Blob([bytes], { type: "image/jpeg" })).then((bmp) => {
    if (tile.bitmap) tile.bitmap.close();
    tile.bitmap = bmp;
    if (tile.canvas.width !== bmp.width || tile.canvas.height !== bmp.height) {
      tile.canvas.width = bmp.width;
      tile.canvas.height = bmp.height;
    }
    tile.el.classList.remove("nosignal");
    drawTile(tile);
  }).catch(() => {}).finally(() => {
    tile.decoding = false;
    if (tile.pending) { const p = tile.pending; tile.pending = null; onJpeg(tile, p); }
  });
}

function tileFps(tile) {
  const t = tile.frameTimes;
  return t.length < 2 ? 0 : (t.length - 1) / ((t[t.length - 1] - t[0]) / 1000);
}

function rect(ctx, roi, w, h) {
  ctx.strokeRect(roi[0] * w, roi[1] * h, (roi[2] - roi[0]) * w, (roi[3] - roi[1]) * h);
}

// The picture, then the ROI (scene's thin, the one in force thick), the frame centre, the
// tracked omega contour in its status colour, and the rectangle being dragged.
// Drawing waits for the next display frame, and every tile changed meanwhile is painted in that
// one frame: one canvas update per frame instead of one per JPEG, poll and pointer move.
const dirtyTiles = new Set();
let paintFrame = null;

function drawTile(tile) {
  dirtyTiles.add(tile);
  if (paintFrame === null) {
    paintFrame = requestAnimationFrame(() => {
      paintFrame = null;
      for (const t of dirtyTiles) paintTile(t);
      dirtyTiles.clear();
    });
  }
}

// The tile's frame rate counts the pictures painted (a JPEG replaced before its display frame is not).
function countPainted(tile) {
  tile.frames += 1;
  const now = performance.now();
  tile.frameTimes.push(now);
  while (tile.frameTimes.length && now - tile.frameTimes[0] > FPS_WINDOW_S * 1000) tile.frameTimes.shift();
  tile.el.dataset.frames = String(tile.frames);
}

function paintTile(tile) {
  const { ctx, canvas } = tile;
  const w = canvas.width, h = canvas.height;
  if (tile.bitmap && tile.bitmap !== tile.painted) { tile.painted = tile.bitmap; countPainted(tile); }
  if (tile.bitmap) ctx.drawImage(tile.bitmap, 0, 0, w, h);
  else { ctx.fillStyle = "#000"; ctx.fillRect(0, 0, w, h); }
  const cam = tile.cam;
  const roi = cam && cam.roi;
  ctx.lineWidth = 2;
  if (roi && roi.effective) {
    if (roi.override && roi.scene_roi) {
      ctx.setLineDash([6, 4]); ctx.strokeStyle = "rgba(255,220,0,.5)"; ctx.lineWidth = 1;
      rect(ctx, roi.scene_roi, w, h);
      ctx.setLineDash([]); ctx.lineWidth = 2;
    }
    ctx.strokeStyle = "#ffdc00";
    rect(ctx, roi.effective, w, h);
  }
  ctx.strokeStyle = "rgba(255,255,255,.7)"; ctx.lineWidth = 1;
  ctx.beginPath();
  ctx.moveTo(w / 2 - 12, h / 2); ctx.lineTo(w / 2 + 12, h / 2);
  ctx.moveTo(w / 2, h / 2 - 12); ctx.lineTo(w / 2, h / 2 + 12);
  ctx.stroke();
  const tr = cam && cam.track;
  if (cam && cam.contour && tr) {
    const sx = w / (tr.width || w), sy = h / (tr.height || h);
    ctx.strokeStyle = COLOURS[tr.status] || "#fff"; ctx.lineWidth = 2;
    ctx.beginPath();
    cam.contour.forEach(([x, y], i) => (i ? ctx.lineTo(x * sx, y * sy) : ctx.moveTo(x * sx, y * sy)));
    ctx.stroke();
    ctx.beginPath();
    ctx.moveTo(tr.x * sx - 6, tr.y * sy); ctx.lineTo(tr.x * sx + 6, tr.y * sy);
    ctx.moveTo(tr.x * sx, tr.y * sy - 6); ctx.lineTo(tr.x * sx, tr.y * sy + 6);
    ctx.stroke();
  }
  if (tile.drag) {
    ctx.strokeStyle = "#58a6ff"; ctx.setLineDash([4, 3]); ctx.lineWidth = 2;
    rect(ctx, normRect(tile.drag), w, h);
    ctx.setLineDash([]);
  }
}

// ------------------------------------------------------------------ ROI by drag
function normPoint(tile, ev) {
  const b = tile.canvas.getBoundingClientRect();
  const c = (v) => Math.min(1, Math.max(0, v));
  return [c((ev.clientX - b.left) / b.width), c((ev.clientY - b.top) / b.height)];
}

function normRect(d) {
  return [Math.min(d.a[0], d.b[0]), Math.min(d.a[1], d.b[1]), Math.max(d.a[0], d.b[0]), Math.max(d.a[1], d.b[1])];
}

function roiDown(tile, ev) {
  if (ev.button !== 0) return;
  if (!state.token) { notice("Controls are locked: enter the API token to set an ROI."); return; }
  const p = normPoint(tile, ev);
  tile.drag = { a: p, b: p };
  tile.canvas.setPointerCapture(ev.pointerId);
}

function roiMove(tile, ev) {
  if (!tile.drag) return;
  tile.drag.b = normPoint(tile, ev);
  drawTile(tile);
}

async function roiUp(tile, ev) {
  if (!tile.drag) return;
  tile.drag.b = normPoint(tile, ev);
  const roi = normRect(tile.drag).map((v) => Math.round(v * 1000) / 1000);
  tile.drag = null;
  drawTile(tile);
  const msg = $(".msg", tile.el);
  if (roi[2] - roi[0] < 0.01 || roi[3] - roi[1] < 0.01) { showMsg(msg, "drag a larger rectangle to set the ROI"); return; }
  const r = await control("PUT", `/cameras/${encodeURIComponent(tile.id)}/roi`, { roi }, msg);
  if (r && r.ok) { tile.cam.roi = r.data; drawTile(tile); }
}

// ------------------------------------------------------------------ the polled view
function trackerWord(cam) {
  if (!cam.tracker_alive) return "offline";
  const st = cam.state && cam.state.state;       // the handover's view: tracking / lost / searching …
  return st || (cam.track ? cam.track.status : "no track");
}

function updateTile(tile, cam, robot, onAirCams) {
  tile.cam = cam;
  const el = tile.el;
  const word = trackerWord(cam);
  setText($(".tracker-state", el), word, word);
  setText($(".likelihood", el), cam.track ? fmt(cam.track.likelihood, 2) : "—");
  if (robot) {
    const st = robot.controller_alive ? robot.status : "offline";
    setText($(".controller-state", el), st, st);
    const motion = robot.moving === null ? "—" : (robot.moving ? "moving" : "stopped");
    setText($(".robot-motion", el), motion, robot.moving ? "moving" : "still");
    setText($(".zoom", el), fmt(robot.zoom_hfov_deg, 1, "° hfov"));
    setText($(".focus", el), fmt(robot.focus_m, 2, " m"));
  }
  const roi = cam.roi && cam.roi.effective;
  setText($(".roi", el), roi ? `${roi.map((v) => v.toFixed(2)).join(", ")}${cam.roi.override ? " (override)" : ""}` : "—");
  el.classList.toggle("on-air", Boolean(onAirCams && cam.id in onAirCams));
  const fps = tileFps(tile);
  el.dataset.fps = fps.toFixed(2);
  setText($(".fps", el), tile.frames ? `${fps.toFixed(1)} fps` : "no picture");
  if (!tile.bitmap || !tile.el.classList.contains("nosignal")) drawTile(tile);
}

function pushHistory(map, id, t, v) {
  if (v === null || v === undefined || !Number.isFinite(v)) return;
  if (!map.has(id)) map.set(id, []);
  const s = map.get(id);
  s.push([t, v]);
  while (s.length && t - s[0][0] > PLOT_WINDOW_S) s.shift();
}

function applyView(view) {
  state.view = view;
  const t = performance.now() / 1000;
  const robots = new Map(view.robots.map((r) => [r.id, r]));
  const onAirCams = view.onair && view.onair.on_air ? view.onair.on_air.cameras : null;
  for (const cam of view.cameras) {
    const tile = state.tiles.get(cam.id) || makeTile(cam);
    updateTile(tile, cam, robots.get(cam.robot), onAirCams);
    pushHistory(state.history.likelihood, cam.id, t, cam.track && cam.track.status !== "stopped" ? cam.track.likelihood : null);
  }
  for (const r of view.robots) pushHistory(state.history.framing, r.id, t, r.framing_error);
  updateEstops(view.robots);
  updateJog(view.robots);
  applyOnAir(view.onair);
  drawPlots();
}

async function pollView() {
  for (;;) {
    try {
      const epoch = state.onairEpoch;
      const r = await fetch(`${API}/console`, { cache: "no-store" });
      if (r.ok) {
        const view = await r.json();
        // a take's reply that came while this poll was under way is newer than the poll's on-air
        // state: keep it, or the highlight would jump back to the scene before the take
        if (state.onairEpoch !== epoch && state.view) view.onair = state.view.onair;
        applyView(view);
      }
    } catch (e) {
      notice(`no answer from the API: ${e.message}`);
    }
    await sleep(POLL_MS);
  }
}

// ------------------------------------------------------------------ e-stop and reset
function updateEstops(robots) {
  const bar = $("#estops");
  for (const r of robots) {
    let b = bar.querySelector(`[data-robot="${r.id}"]`);
    if (!b) {
      b = document.createElement("button");
      b.className = "estop";
      b.dataset.act = "estop";
      b.dataset.robot = r.id;
      bar.append(b);
      applyLock();
    }
    b.classList.toggle("latched", Boolean(r.estop));
    setText(b, r.estop ? `E-STOP ${r.id} (latched)` : `E-STOP ${r.id}`);
  }
}

// ------------------------------------------------------------------ run-down
async function loadRundown(id) {
  const r = await fetch(`${API}/rundowns/${encodeURIComponent(id)}`, { cache: "no-store" });
  if (!r.ok) return;
  state.rundown = await r.json();
  const list = $("#scenes");
  list.textContent = "";
  for (const sc of state.rundown.scenes) {
    const li = document.createElement("li");
    li.dataset.scene = sc.id;
    const label = document.createElement("span");
    label.className = "label";
    label.textContent = sc.name ? `${sc.name}` : sc.id;
    label.title = sc.id;
    const b = document.createElement("button");
    b.className = "ctl";
    b.dataset.act = "take";
    b.dataset.scene = sc.id;
    b.textContent = "Take";
    li.append(label, b);
    list.append(li);
  }
  $("#rundown-id").textContent = state.rundown.name || id;
  applyLock();  // the new take buttons
}

function applyOnAir(onair) {
  if (!onair || !onair.rundown_id) {
    $("#rundown-id").textContent = state.view && !state.view.rundown_alive ? "(run-down service offline)" : "(none loaded)";
    return;
  }
  if (!state.rundown || state.rundown.id !== onair.rundown_id) {
    if (!state.loadingRundown) {
      state.loadingRundown = loadRundown(onair.rundown_id).finally(() => { state.loadingRundown = null; });
    }
    return;
  }
  const onId = onair.on_air ? onair.on_air.scene_id : null;
  const takeId = onair.on_air ? onair.on_air.take_id : null;
  for (const li of document.querySelectorAll("#scenes li")) {
    li.classList.toggle("on-air", li.dataset.scene === onId);
    li.classList.toggle("next", li.dataset.scene === onair.next_scene_id);
  }
  $("#scenes").dataset.onAir = onId || "";
  if (state.pendingTake !== null && takeId !== null && takeId !== state.pendingTake.fromTake) {
    state.lastTakeMs = performance.now() - state.pendingTake.t0;
    state.pendingTake = null;
    showMsg($("#rundown-msg"), `on air ${state.lastTakeMs.toFixed(0)} ms after the click`);
  }
  const body = $("#settle tbody");
  const cams = Object.entries(onair.cameras || {}).sort();
  if (body.children.length !== cams.length) {
    body.textContent = "";
    for (const [cam] of cams) {
      const tr = document.createElement("tr");
      tr.dataset.camera = cam;
      tr.innerHTML = "<td></td><td class='settle-state'></td><td class='settle-s'></td>";
      tr.firstChild.textContent = cam;
      body.append(tr);
    }
  }
  for (const [cam, s] of cams) {
    const tr = body.querySelector(`tr[data-camera="${cam}"]`);
    if (!tr) continue;
    setText($(".settle-state", tr), s.state, s.state);
    tr.title = s.reason || "";
    setText($(".settle-s", tr), s.settle_s === null ? "—" : `${s.settle_s.toFixed(2)} s`);
  }
}

async function take(body) {
  const fromTake = state.view && state.view.onair && state.view.onair.on_air ? state.view.onair.on_air.take_id : null;
  state.pendingTake = { t0: performance.now(), fromTake };
  const r = await control("POST", "/onair/take", body, $("#rundown-msg"));
  if (r && r.ok && state.view) {
    state.onairEpoch += 1;
    state.view.onair = r.data.state;  // the reply carries the new state: highlight now, not at the next poll
    applyOnAir(r.data.state);
  } else {
    state.pendingTake = null;
  }
}

// ------------------------------------------------------------------ manual mode and jog
function updateJog(robots) {
  const sel = $("#jog-robot");
  if (sel.options.length !== robots.length) {
    sel.textContent = "";
    for (const r of robots) sel.append(new Option(`${r.id} (${r.camera})`, r.id));
  }
  const r = robots.find((x) => x.id === sel.value);
  const mode = r ? (r.estop ? "e-stop" : r.mode || "—") : "—";
  setText($("#jog-mode"), mode, mode);
}

const held = new Map();  // axis -> direction of the buttons and keys held now
let jogTimer = null;

function jogRobot() {
  return $("#jog-robot").value;
}

let jogBusy = false;  // one jog request in flight at a time: a slow answer never piles requests up

async function jogSend() {
  if (!held.size) { clearInterval(jogTimer); jogTimer = null; return; }
  if (jogBusy) return;
  const speed = Number($("#jog-speed").value);
  const axes = {};
  for (const [axis, dir] of held) axes[axis] = dir * speed;
  jogBusy = true;
  try {
    const r = await control("POST", `/robots/${encodeURIComponent(jogRobot())}/jog`, axes, $("#jog-msg"));
    if (!r || !r.ok) stopJog();
  } finally {
    jogBusy = false;
  }
}

function startJog(axis, dir) {
  if (!state.token) { notice("Controls are locked: enter the API token to jog."); return; }
  held.set(axis, dir);
  if (!jogTimer) { jogSend(); jogTimer = setInterval(jogSend, JOG_PERIOD_MS); }
}

function endJog(axis) {
  held.delete(axis);
  if (!held.size && jogTimer) { clearInterval(jogTimer); jogTimer = null; }
}

function stopJog() {
  held.clear();
  for (const b of document.querySelectorAll(".jog.held")) b.classList.remove("held");
  if (jogTimer) { clearInterval(jogTimer); jogTimer = null; }
}

for (const b of document.querySelectorAll("#jogpad .jog")) {
  const end = () => { b.classList.remove("held"); endJog(b.dataset.axis); };
  b.addEventListener("pointerdown", (ev) => {
    ev.preventDefault();
    if (!state.token) { notice("Controls are locked: enter the API token to jog."); return; }
    b.classList.add("held");
    startJog(b.dataset.axis, Number(b.dataset.dir));
  });
  b.addEventListener("pointerup", end);
  b.addEventListener("pointerleave", end);
  b.addEventListener("pointercancel", end);
}

const KEYS = { ArrowLeft: ["pan", -1], ArrowRight: ["pan", 1], ArrowUp: ["tilt", 1], ArrowDown: ["tilt", -1],
               "+": ["zoom", 1], "=": ["zoom", 1], "-": ["zoom", -1], "]": ["focus", 1], "[": ["focus", -1] };

function jogKeysActive() {
  const r = state.view && state.view.robots.find((x) => x.id === jogRobot());
  const typing = document.activeElement && ["INPUT", "SELECT", "TEXTAREA"].includes(document.activeElement.tagName)
    && document.activeElement.type !== "range";
  return r && r.mode === "manual" && !typing;
}

document.addEventListener("keydown", (ev) => {
  const k = KEYS[ev.key];
  if (!k || !jogKeysActive()) return;
  ev.preventDefault();
  if (!ev.repeat) startJog(k[0], k[1]);
});
document.addEventListener("keyup", (ev) => {
  const k = KEYS[ev.key];
  if (k) endJog(k[0]);
});
window.addEventListener("blur", stopJog);  // a key released in another window never reaches us
document.addEventListener("visibilitychange", stopJog);

// ------------------------------------------------------------------ button clicks
document.addEventListener("click", async (ev) => {
  const b = ev.target.closest("[data-act]");
  if (!b || b.classList.contains("jog")) return;
  if (!state.token) {
    notice("Controls are locked: enter the API token to unlock them.");
    return;
  }
  const tileEl = b.closest(".tile");
  const msg = tileEl ? $(".msg", tileEl) : null;
  const cam = tileEl ? tileEl.dataset.camera : null;
  const robot = b.dataset.robot || (tileEl ? tileEl.dataset.robot : jogRobot());
  switch (b.dataset.act) {
    case "take":
      await take(b.dataset.scene ? { scene_id: b.dataset.scene } : { action: b.dataset.take });
      break;
    case "tracking":
      await control("POST", `/cameras/${encodeURIComponent(cam)}/tracking`, { action: b.dataset.tracking }, msg);
      break;
    case "roi-clear": {
      const r = await control("PUT", `/cameras/${encodeURIComponent(cam)}/roi`, { roi: null }, msg);
      if (r && r.ok) { const tile = state.tiles.get(cam); tile.cam.roi = r.data; drawTile(tile); }
      break;
    }
    case "estop": {
      const r = await control("POST", `/robots/${encodeURIComponent(robot)}/estop`, { reason: "operator console" });
      if (r && !r.ok) notice(`e-stop ${robot}: ${r.status} ${r.data.detail || ""}`);
      break;
    }
    case "reset":
      await control("POST", `/robots/${encodeURIComponent(robot)}/reset`, {}, msg);
      break;
    case "mode":
      stopJog();
      await control("PUT", `/robots/${encodeURIComponent(jogRobot())}/mode`, { mode: b.dataset.mode }, $("#jog-msg"));
      break;
    default:
      break;
  }
});

// ------------------------------------------------------------------ events (SSE, read with fetch)
function addEvent(ev) {
  const list = $("#event-list");
  const li = document.createElement("li");
  li.dataset.kind = ev.kind;
  const t = document.createElement("span");
  t.className = "t";
  t.textContent = new Date(ev.wall_time * 1000).toLocaleTimeString([], { hour12: false });
  const kind = document.createElement("span");
  kind.className = "kind";
  kind.textContent = ev.kind;
  const where = [ev.source, ev.camera, ev.robot].filter(Boolean).join(" · ");
  li.append(t, kind, document.createTextNode(` ${where}: ${ev.reason}`));
  list.prepend(li);
  while (list.children.length > EVENTS_KEPT) list.lastChild.remove();
}

// fetch rather than EventSource: the stream names each event by its kind, and EventSource
// delivers named events only to listeners of that exact name (the kinds are open-ended).
async function streamEvents() {
  let last = 0;  // the first connection replays the API's buffer of recent events
  const dec = new TextDecoder();
  for (;;) {
    try {
      const r = await fetch(`${API}/events?since=${last}`, { cache: "no-store" });
      if (!r.ok || !r.body) throw new Error(`events ${r.status}`);
      setText($("#events-link"), "live");
      const reader = r.body.getReader();
      let text = "";
      for (;;) {
        const { value, done } = await reader.read();
        if (done) break;
        text += dec.decode(value, { stream: true });
        let cut;
        while ((cut = text.indexOf("\n\n")) >= 0) {
          const block = text.slice(0, cut);
          text = text.slice(cut + 2);
          let id = null, data = "";
          for (const line of block.split("\n")) {
            if (line.startsWith("id: ")) id = Number(line.slice(4));
            else if (line.startsWith("data: ")) data += line.slice(6);
          }
          if (!data) continue;
          if (id !== null && Number.isFinite(id)) last = id;
          try { addEvent(JSON.parse(data)); } catch (e) { /* a malformed event is skipped */ }
        }
      }
    } catch (e) {
      // reconnect below, asking for what was missed
    }
    setText($("#events-link"), "reconnecting");
    await sleep(1000);
  }
}

// ------------------------------------------------------------------ plots
function drawPlot(canvas, series, yMaxMin, unit) {
  const dpr = window.devicePixelRatio || 1;
  const cw = Math.round(canvas.clientWidth * dpr), ch = Math.round(canvas.clientHeight * dpr);
  if (cw && (canvas.width !== cw || canvas.height !== ch)) { canvas.width = cw; canvas.height = ch; }
  const ctx = canvas.getContext("2d");
  const w = canvas.width, h = canvas.height, pad = 28 * dpr;
  ctx.clearRect(0, 0, w, h);
  const now = performance.now() / 1000;
  let ymax = yMaxMin;
  for (const s of series.values()) for (const [, v] of s) ymax = Math.max(ymax, Math.abs(v));
  ctx.font = `${10 * dpr}px system-ui`;
  ctx.fillStyle = "#9aa0a8";
  ctx.strokeStyle = "#343840";
  ctx.lineWidth = 1;
  for (const f of [0, 0.5, 1]) {
    const y = h - 4 * dpr - f * (h - 8 * dpr);
    ctx.beginPath(); ctx.moveTo(pad, y); ctx.lineTo(w, y); ctx.stroke();
    ctx.fillText(`${(f * ymax).toFixed(2)}${unit}`, 2, y + 3 * dpr);
  }
  let i = 0;
  for (const [id, s] of series) {
    const colour = LINE_COLOURS[i++ % LINE_COLOURS.length];
    ctx.strokeStyle = colour; ctx.lineWidth = 1.5 * dpr;
    ctx.beginPath();
    s.forEach(([t, v], k) => {
      const x = pad + (1 - (now - t) / PLOT_WINDOW_S) * (w - pad);
      const y = h - 4 * dpr - (Math.abs(v) / ymax) * (h - 8 * dpr);
      if (k) ctx.lineTo(x, y); else ctx.moveTo(x, y);
    });
    ctx.stroke();
    ctx.fillStyle = colour;
    ctx.fillText(id, w - 60 * dpr, (12 + 12 * (i - 1)) * dpr);
  }
}

let plotFrame = null;
function drawPlots() {
  if (plotFrame) return;
  plotFrame = requestAnimationFrame(() => {
    plotFrame = null;
    drawPlot($("#plot-framing"), state.history.framing, 0.05, "");
    drawPlot($("#plot-likelihood"), state.history.likelihood, 1.0, "");
  });
}

// ------------------------------------------------------------------ start
applyLock();
pollView();
streamEvents();
