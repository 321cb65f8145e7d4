// Lightcuts Studio page: plain JavaScript over the JSON API (docs/studio.md).
"use strict";

const $ = (id) => document.getElementById(id);
const studio = {
  scene: null,        // GET /api/scene
  sockets: {},        // socket -> variant
  kd: {},             // edited material -> [r, g, b] (linear)
  camera: null,       // null: the scene's
  latest: null,       // id of our newest request
  shown: null,        // {id, pass, url}
  pinnedUrl: null,
  zoomOne: false,
  trace: [],          // progress-bar states, for tests and debugging: {id, state, pass}
};
window.studio = studio;

// --- colour conversion (kd is linear; <input type=color> is sRGB) ---
const toSrgb = (c) => (c <= 0.0031308 ? 12.92 * c : 1.055 * Math.pow(c, 1 / 2.4) - 0.055);
const toLinear = (c) => (c <= 0.04045 ? c / 12.92 : Math.pow((c + 0.055) / 1.055, 2.4));
function kdToHex(kd) {
  return "#" + kd.map((c) => Math.round(Math.min(1, Math.max(0, toSrgb(c))) * 255).toString(16).padStart(2, "0")).join("");
}
function hexToKd(hex) {
  return [1, 3, 5].map((i) => Math.round(toLinear(parseInt(hex.substr(i, 2), 16) / 255) * 10000) / 10000);
}

function setStatus(text) { $("status").textContent = text; }
function fmt(v, digits = 3) {
  if (typeof v !== "number") return String(v);
  if (Number.isInteger(v)) return v.toLocaleString("en");
  return v.toFixed(digits);
}

// --- vectors for the camera ---
const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
const scale = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const norm = (a) => scale(a, 1 / Math.hypot(a[0], a[1], a[2]));
function rotate(v, axis, angle) { // Rodrigues
  const k = norm(axis), c = Math.cos(angle), s = Math.sin(angle);
  return add(add(scale(v, c), scale(cross(k, v), s)), scale(k, dot(k, v) * (1 - c)));
}
function currentCamera() {
  const c = studio.camera || studio.scene.camera;
  return { position: c.position.slice(), look_at: c.look_at.slice(), up: (c.up || studio.scene.camera.up).slice(), fov: c.fov };
}
function moveCamera(kind, amount = 1) {
  if (kind === "reset") { studio.camera = null; $("fov").value = studio.scene.camera.fov; showFov(); requestRender(); return; }
  const c = currentCamera();
  const up = norm(c.up);
  let off = sub(c.position, c.look_at);
  const step = (5 * Math.PI / 180) * amount;
  if (kind === "left" || kind === "right") off = rotate(off, up, kind === "left" ? -step : step);
  if (kind === "up" || kind === "down") {
    const right = cross(norm(off), up);
    const next = rotate(off, right, kind === "up" ? step : -step);
    if (Math.abs(dot(norm(next), up)) < 0.98) off = next;
  }
  if (kind === "in") off = scale(off, Math.pow(0.9, amount));
  if (kind === "out") off = scale(off, Math.pow(1 / 0.9, amount));
  c.position = add(c.look_at, off);
  studio.camera = c;
  requestRender();
}
function showFov() { $("fov-out").textContent = Number($("fov").value).toFixed(1); }

// --- requests ---
let debounce = null;
function requestRender(delay = 0) {
  clearTimeout(debounce);
  debounce = setTimeout(sendRender, delay);
}
async function sendRender() {
  const quality = document.querySelector('input[name="quality"]:checked').value;
  const body = { sockets: studio.sockets, kd: studio.kd, quality, camera: studio.camera };
  try {
    const r = await fetch("/api/render", { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
    const j = await r.json();
    if (!r.ok) { setStatus("Error: " + j.error); return; }
    studio.latest = j.id;
    setProgress("running", 0, 1, "Queued");
    setStatus("Rendering #" + j.id + "…");
  } catch (e) { setStatus("Error: " + e); }
}

function setProgress(state, done, total, text) {
  const p = $("render-progress");
  p.max = total > 0 ? total : 1;
  p.value = Math.min(done, p.max);
  p.dataset.state = state;
  $("render-text").textContent = text || "";
  studio.trace.push({ id: studio.latest, state, value: p.value / p.max });
  if (studio.trace.length > 500) studio.trace.splice(0, 100);
}

async function showImage(ev) {
  const r = await fetch(`/api/image?id=${ev.id}&pass=${ev.pass}`);
  if (!r.ok || ev.id !== studio.latest) return;
  const blob = await r.blob();
  if (ev.id !== studio.latest) return;
  const url = URL.createObjectURL(blob);
  const img = $("view");
  await new Promise((resolve) => { img.onload = resolve; img.onerror = resolve; img.src = url; });
  if (studio.shown && studio.shown.url !== studio.pinnedUrl) URL.revokeObjectURL(studio.shown.url);
  studio.shown = { id: ev.id, pass: ev.pass, url };
  img.dataset.id = ev.id;
  img.dataset.pass = ev.pass;
  layoutImage();
  for (const [fmtName, el] of [["png", $("download-png")], ["exr", $("download-exr")]]) {
    el.href = `/api/image?id=${ev.id}&pass=${ev.pass}&format=${fmtName}`;
    el.classList.remove("disabled");
    el.removeAttribute("aria-disabled");
  }
  $("pin").disabled = false;
  showStats(ev);
}

function showStats(ev) {
  const s = ev.stats || {};
  const rows = [["Pass", ev.pass + (ev.pass === "preview" ? ` (${ev.width}×${ev.height})` : "")], ["Method", ev.method],
    ["Since request", fmt(ev.seconds, 2) + " s"]];
  if (s.cut_size) rows.push(["Cut size (mean / max)", fmt(s.cut_size.mean, 1) + " / " + fmt(s.cut_size.max)]);
  if (s.shadow_rays !== undefined) rows.push(["Shadow rays", fmt(s.shadow_rays)]);
  if (s.lights) rows.push(["Lights", Object.entries(s.lights).map(([k, v]) => `${k} ${fmt(v)}`).join(", ")]);
  if (s.reused) rows.push(["Stages run", "none: this state was rendered before (times below are that render's)"]);
  else if (s.ran) rows.push(["Stages run", s.ran.join(", ")]);
  if (s.time_s) for (const [k, v] of Object.entries(s.time_s)) if (v > 0) rows.push(["Time: " + k, fmt(v, 3) + " s"]);
  if (s.pmdlc) {
    for (const [k, v] of Object.entries(s.pmdlc)) {
      if (k.endsWith("seconds") || ["gather_points", "cut_reconstruction", "visibility_resolution", "dynamic_refinement", "socket_pixels"].includes(k)) {
        rows.push(["pmdlc: " + k.replace(/_/g, " "), fmt(v, 3) + " s"]);
      }
    }
  }
  if (s.hybrid && typeof s.hybrid === "object") {
    for (const [k, v] of Object.entries(s.hybrid)) if (typeof v === "number" && k.endsWith("seconds")) rows.push(["hybrid: " + k.replace(/_/g, " "), fmt(v, 3) + " s"]);
  }
  const dl = $("stats");
  dl.replaceChildren();
  for (const [k, v] of rows) {
    const dt = document.createElement("dt"); dt.textContent = k;
    const dd = document.createElement("dd"); dd.textContent = v;
    dl.append(dt, dd);
  }
  const note = $("note");
  note.hidden = !ev.note;
  note.textContent = ev.note || "";
}

// --- image layout, zoom, compare ---
function layoutImage() {
  const sc = studio.scene;
  for (const img of [$("view"), $("pinned")]) {
    if (studio.zoomOne) { img.style.width = sc.width + "px"; img.style.height = sc.height + "px"; }
    else {
      const vp = $("viewport");
      const f = Math.min((vp.clientWidth - 2) / sc.width, (vp.clientHeight - 2) / sc.height);
      img.style.width = Math.floor(sc.width * f) + "px"; img.style.height = Math.floor(sc.height * f) + "px";
    }
  }
  // pixelated upscaling only where pixels are the point (1:1 of a preview stays smooth)
  $("view").style.imageRendering = studio.zoomOne && studio.shown && studio.shown.pass === "final" ? "pixelated" : "auto";
  updateCompare();
  updateSocketBox();
}
function setZoom(one) {
  studio.zoomOne = one;
  $("viewport").classList.toggle("one", one);
  $("zoom-1").setAttribute("aria-pressed", String(one));
  $("zoom-fit").setAttribute("aria-pressed", String(!one));
  layoutImage();
}
function updateCompare() {
  const pinned = $("pinned");
  if (!studio.pinnedUrl) { pinned.hidden = true; $("divider").hidden = true; return; }
  const v = Number($("compare").value);
  pinned.hidden = false;
  pinned.style.clipPath = `inset(0 ${100 - v}% 0 0)`;
  const div = $("divider");
  div.hidden = false;
  div.style.left = `calc(${v}% - 1px)`;
}
function pin() {
  if (!studio.shown) return;
  if (studio.pinnedUrl && studio.pinnedUrl !== studio.shown.url) URL.revokeObjectURL(studio.pinnedUrl);
  studio.pinnedUrl = studio.shown.url;
  $("pinned").src = studio.pinnedUrl;
  $("compare").disabled = false; $("unpin").disabled = false;
  setStatus(`Pinned #${studio.shown.id} (${studio.shown.pass}): left of the line is the pinned image`);
  layoutImage();
}
function unpin() {
  studio.pinnedUrl = null;
  $("compare").disabled = true; $("unpin").disabled = true;
  updateCompare();
}
let boxFor = null;
function updateSocketBox() {
  const box = $("socket-box");
  const s = boxFor && studio.scene.sockets.find((x) => x.name === boxFor);
  if (!s || !s.screen_box || studio.camera) { box.hidden = true; return; }
  const img = $("view");
  const f = img.clientWidth / studio.scene.width;
  const [x0, y0, x1, y1] = s.screen_box;
  box.style.left = x0 * f + "px"; box.style.top = y0 * f + "px";
  box.style.width = (x1 - x0) * f + "px"; box.style.height = (y1 - y0) * f + "px";
  box.hidden = false;
}

// --- building the controls ---
function buildControls() {
  const sc = studio.scene;
  $("scene-name").textContent = `${sc.name} · ${sc.width}×${sc.height}`;
  const socks = $("sockets");
  socks.replaceChildren();
  if (!sc.sockets.length) socks.textContent = "This scene has no sockets.";
  for (const s of sc.sockets) {
    const id = "socket-" + s.name;
    const label = document.createElement("label"); label.htmlFor = id; label.textContent = s.name;
    const sel = document.createElement("select"); sel.id = id; sel.dataset.socket = s.name;
    for (const v of s.variants) { const o = document.createElement("option"); o.value = v; o.textContent = v; sel.append(o); }
    sel.addEventListener("change", () => { studio.sockets[s.name] = sel.value; requestRender(); });
    sel.addEventListener("focus", () => { boxFor = s.name; updateSocketBox(); });
    sel.addEventListener("blur", () => { boxFor = null; updateSocketBox(); });
    socks.append(label, sel);
  }
  const mats = $("materials");
  mats.replaceChildren();
  let contentHeading = false;
  for (const m of sc.materials) {
    if (m.socket_content && !contentHeading) {
      // The socket content's materials after the room's, under a heading.
      const h = document.createElement("div"); h.className = "subhead"; h.textContent = "Socket content";
      mats.append(h);
      contentHeading = true;
    }
    const id = "kd-" + m.name;
    const label = document.createElement("label"); label.htmlFor = id; label.textContent = m.name;
    const input = document.createElement("input"); input.type = "color"; input.id = id; input.dataset.material = m.name;
    input.value = kdToHex(m.kd);
    if (!m.editable) {
      input.disabled = true;
      label.title = input.title = "A socket content's material: shown, not editable yet";
      label.classList.add("locked");
    }
    input.addEventListener("input", () => { studio.kd[m.name] = hexToKd(input.value); requestRender(120); });
    mats.append(label, input);
  }
  $("fov").value = sc.camera.fov; showFov();
  showCache(sc.cache);
}

function showCache(c) {
  let text;
  if (c.precomputing) text = "Precomputing a cache… renders go on without it.";
  else if (!c.loaded) text = "No cache: final images are rendered with hybrid MDLC.";
  else text = "A cache is loaded: final images of its view use Precomputed MDLC.";
  if (c.error) text += " Last precomputation failed: " + c.error;
  $("cache-state").textContent = text;
  $("precompute").disabled = !!c.precomputing;
  $("precompute-cancel").disabled = !c.precomputing;
}

async function refreshCache() {
  const r = await fetch("/api/scene");
  if (r.ok) { const j = await r.json(); studio.scene.cache = j.cache; showCache(j.cache); }
}

// --- events ---
function onEvent(ev) {
  switch (ev.type) {
    case "pass":
      if (ev.id === studio.latest) setProgress("running", 0, 1, ev.pass === "preview" ? "Preview…" : "Final…");
      break;
    case "progress":
      if (ev.id === studio.latest) {
        const name = ev.pass === "preview" ? "Preview" : "Final";
        setProgress("running", ev.done, ev.total, `${name}: ${ev.stage} ${Math.round(100 * ev.done / Math.max(1, ev.total))}%`);
      }
      break;
    case "image":
      if (ev.id === studio.latest) {
        showImage(ev);
        setStatus(`#${ev.id}: ${ev.pass} (${ev.method}) in ${fmt(ev.seconds, 2)} s`);
      }
      break;
    case "done":
      if (ev.id === studio.latest) setProgress("done", 1, 1, "Done");
      break;
    case "error":
      if (ev.id === studio.latest) { setProgress("done", 0, 1, "Failed"); setStatus("Render failed: " + ev.error); }
      break;
    case "precompute": {
      const p = $("precompute-progress");
      p.dataset.state = "running"; p.max = Math.max(1, ev.total); p.value = ev.done;
      $("precompute-text").textContent = `${ev.stage} ${Math.round(100 * ev.done / Math.max(1, ev.total))}%`;
      if (ev.stage === "start") refreshCache();
      break;
    }
    case "precompute_done":
    case "precompute_cancelled":
    case "precompute_error": {
      const p = $("precompute-progress");
      p.dataset.state = "done"; p.value = ev.type === "precompute_done" ? p.max : 0;
      $("precompute-text").textContent = ev.type === "precompute_done" ? `done in ${fmt(ev.seconds, 1)} s` :
        ev.type === "precompute_error" ? "failed" : "cancelled";
      refreshCache();
      if (ev.type === "precompute_done") requestRender();
      break;
    }
    default:
  }
}
function connectEvents() {
  const es = new EventSource("/api/events");
  es.onmessage = (m) => { try { onEvent(JSON.parse(m.data)); } catch (e) { console.error(e); } };
  es.onerror = () => setStatus("Connection lost; retrying…");
  es.onopen = () => { if (studio.latest === null) requestRender(); };
}

// --- start ---
async function start() {
  const r = await fetch("/api/scene");
  studio.scene = await r.json();
  buildControls();
  $("zoom-fit").addEventListener("click", () => setZoom(false));
  $("zoom-1").addEventListener("click", () => setZoom(true));
  $("pin").addEventListener("click", pin);
  $("unpin").addEventListener("click", unpin);
  $("pin").disabled = true;
  $("compare").addEventListener("input", updateCompare);
  for (const b of document.querySelectorAll("[data-cam]")) b.addEventListener("click", () => moveCamera(b.dataset.cam));
  $("fov").addEventListener("input", () => {
    showFov();
    const c = currentCamera(); c.fov = Number($("fov").value); studio.camera = c; requestRender(150);
  });
  for (const q of document.querySelectorAll('input[name="quality"]')) q.addEventListener("change", () => requestRender());
  $("precompute").addEventListener("click", async () => {
    const r = await fetch("/api/precompute", { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify({ camera: studio.camera }) });
    if (!r.ok) setStatus("Precompute: " + (await r.json()).error);
    refreshCache();
  });
  $("precompute-cancel").addEventListener("click", () => fetch("/api/precompute", { method: "DELETE" }).then(refreshCache));
  // drag on the image to orbit (fit mode)
  const vp = $("viewport");
  let drag = null;
  vp.addEventListener("pointerdown", (e) => { if (!studio.zoomOne) { drag = { x: e.clientX, y: e.clientY }; vp.setPointerCapture(e.pointerId); } });
  vp.addEventListener("pointerup", (e) => {
    if (!drag) return;
    const dx = (e.clientX - drag.x) / 20, dy = (e.clientY - drag.y) / 20;
    drag = null;
    if (Math.abs(dx) >= 1) moveCamera(dx < 0 ? "left" : "right", Math.abs(dx));
    if (Math.abs(dy) >= 1) moveCamera(dy < 0 ? "down" : "up", Math.abs(dy));
  });
  vp.addEventListener("keydown", (e) => {
    if (studio.zoomOne) return; // arrows scroll at 1:1
    const map = { ArrowLeft: "left", ArrowRight: "right", ArrowUp: "up", ArrowDown: "down", "+": "in", "=": "in", "-": "out" };
    if (map[e.key]) { e.preventDefault(); moveCamera(map[e.key]); }
  });
  document.addEventListener("keydown", (e) => {
    if (e.target.closest("input, select, textarea") || e.ctrlKey || e.metaKey || e.altKey) return;
    if (e.key === "f") setZoom(false);
    if (e.key === "1") setZoom(true);
    if (e.key === "p") pin();
  });
  window.addEventListener("resize", layoutImage);
  connectEvents();
}
start();
