"""The live view's page: one self-contained HTML document (no external scripts, styles or fonts; the
machine may have no network). It connects to ``/ws`` on its own origin (passing on ``?token=``), shows
each binary message as the video image (object URLs, one loading at a time, the previous one
revoked once the next is shown), renders each record
message (marker poses, detections, arm joints, anything else as key/value) and the stats counters.

For tests and scripts, ``window.live`` holds ``frames`` (JPEGs received), ``shown`` (pictures displayed,
also the "frames" counter), ``records``, ``lastRecord`` and ``lastStats``.
"""

from __future__ import annotations

#: Response headers of the page: nothing cached, nothing loaded from elsewhere, no referrer (the token).
PAGE_HEADERS = {
    "Cache-Control": "no-store",
    "Content-Security-Policy": (
        "default-src 'none'; img-src blob:; style-src 'unsafe-inline'; script-src 'unsafe-inline'; "
        "connect-src 'self'"
    ),
    "Referrer-Policy": "no-referrer",
    "X-Content-Type-Options": "nosniff",
}

PAGE_HTML = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>robosight live</title>
<style>
  :root { color-scheme: dark; }
  body { margin: 0; background: #15171a; color: #d8dde3; font: 14px/1.4 system-ui, sans-serif; }
  header { display: flex; flex-wrap: wrap; gap: 6px 18px; align-items: baseline; padding: 8px 14px;
           background: #1f2328; border-bottom: 1px solid #30363d; }
  header b { color: #fff; font-size: 15px; }
  .stat { font-variant-numeric: tabular-nums; white-space: nowrap; }
  .stat span { color: #8b949e; margin-right: 4px; }
  #status.ok { color: #3fb950; } #status.bad { color: #f85149; }
  main { display: flex; flex-wrap: wrap; gap: 14px; padding: 14px; align-items: flex-start; }
  #view { flex: 1 1 560px; min-width: 320px; }
  #video { display: block; max-width: 100%; background: #000; min-height: 120px; image-rendering: auto; }
  #panel { flex: 1 1 380px; min-width: 300px; max-height: calc(100vh - 90px); overflow: auto; }
  h3 { margin: 10px 0 4px; font-size: 13px; color: #8b949e; text-transform: uppercase; letter-spacing: .04em; }
  table { border-collapse: collapse; width: 100%; font-variant-numeric: tabular-nums; font-size: 13px; }
  th, td { padding: 2px 6px; text-align: right; border-bottom: 1px solid #2a2f36; white-space: nowrap; }
  th { color: #8b949e; font-weight: 600; } td.l, th.l { text-align: left; }
  .err { color: #f85149; margin: 6px 0; } .muted { color: #8b949e; } .held { color: #d29922; }
  pre { background: #0d1117; padding: 8px; overflow: auto; max-height: 320px; font-size: 12px; }
</style>
</head>
<body>
<header>
  <b>robosight live</b>
  <span id="status" class="bad">connecting</span>
  <span class="stat"><span>pipeline</span><b id="stat-fps">–</b> fps</span>
  <span class="stat"><span>latency</span><b id="stat-latency">–</b> ms</span>
  <span class="stat"><span>capture</span><b id="stat-capture">–</b> ms</span>
  <span class="stat"><span>frames</span><b id="frame-count">0</b></span>
  <span class="stat"><span>sent</span><b id="stat-sent">0</b></span>
  <span class="stat"><span>dropped</span><b id="stat-dropped">0</b></span>
  <span class="stat"><span>clients</span><b id="stat-clients">–</b></span>
</header>
<main>
  <div id="view"><img id="video" alt="waiting for the first frame"></div>
  <div id="panel">
    <div id="records" class="muted">waiting for the first record</div>
    <details id="raw"><summary class="muted">raw record</summary><pre id="raw-json"></pre></details>
  </div>
</main>
<script>
"use strict";
const live = window.live = { frames: 0, shown: 0, records: 0, lastRecord: null, lastStats: null };
const $ = (id) => document.getElementById(id);
const token = new URLSearchParams(location.search).get("token");

function esc(v) {
  return String(v).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]);
}
function num(v, digits) {
  return (v === null || v === undefined || !isFinite(v)) ? "–" : Number(v).toFixed(digits);
}
function at(list, k, digits) { return Array.isArray(list) ? num(list[k], digits) : "–"; }
function table(title, head, rows) {
  const th = head.map((h, k) => `<th class="${k === 0 ? "l" : ""}">${esc(h)}</th>`).join("");
  const body = rows.map((r) => "<tr>" + r.map((c, k) => `<td class="${k === 0 ? "l" : ""}">${c}</td>`).join("") + "</tr>").join("");
  return `<h3>${esc(title)}</h3><table><tr>${th}</tr>${body || `<tr><td class="l muted" colspan="${head.length}">none</td></tr>`}</table>`;
}

function markersHtml(markers) {
  const rows = markers.map((m) => [
    esc(m.id) + (m.track_id !== undefined ? ` <span class="muted">#${esc(m.track_id)}</span>` : ""),
    at(m.xyz_m, 0, 3), at(m.xyz_m, 1, 3), at(m.xyz_m, 2, 3),
    at(m.rpy_deg, 0, 1), at(m.rpy_deg, 1, 1), at(m.rpy_deg, 2, 1),
    num(m.distance_m, 3), num(m.reprojection_error_px, 2) + (m.ambiguous ? " ?" : ""),
  ]);
  return table(`markers (${markers.length})`,
    ["id", "x m", "y m", "z m", "roll°", "pitch°", "yaw°", "dist m", "err px"], rows);
}
function bodiesHtml(bodies) {
  const rows = Object.entries(bodies).map(([name, b]) => [esc(name),
    at(b.xyz_m, 0, 3), at(b.xyz_m, 1, 3), at(b.xyz_m, 2, 3),
    at(b.rpy_deg, 0, 1), at(b.rpy_deg, 1, 1), at(b.rpy_deg, 2, 1),
    num(b.reprojection_error_px, 2), Array.isArray(b.inlier_ids) ? b.inlier_ids.length : "–"]);
  return table("bodies", ["body", "x m", "y m", "z m", "roll°", "pitch°", "yaw°", "err px", "markers"], rows);
}
function objectsHtml(objects) {
  const rows = objects.map((o) => [
    o.tracker_id !== undefined ? "#" + esc(o.tracker_id) : "–",
    esc(o.class_name !== undefined ? o.class_name : o.class_id), num(o.confidence, 2),
    Array.isArray(o.xyxy_px) ? o.xyxy_px.map((v) => num(v, 0)).join(", ") : "–",
    Array.isArray(o.position_cam_m) ? o.position_cam_m.map((v) => num(v, 3)).join(", ") : "–",
  ]);
  return table(`detections (${objects.length})`, ["track", "class", "conf", "box px", "xyz cam m"], rows);
}
function armHtml(arm) {
  if (!arm) return '<h3>arm</h3><div class="muted">no arm estimate</div>';
  const names = arm.joint_names || [];
  const rows = names.map((n, k) => [esc(n), at(arm.q_deg, k, 2), at(arm.q_std_deg, k, 2),
    (arm.held && arm.held[k]) ? '<span class="held">held</span>' : "estimated"]);
  const end = arm.T_base_end_xyz_m;
  const info = `<div class="muted">${esc(arm.method)}, ${esc(arm.n_markers)} markers, rms ${num(arm.rms_px, 2)} px` +
    (Array.isArray(end) ? `, end effector ${end.map((v) => num(v, 3)).join(", ")} m (base)` : "") + "</div>";
  return table("arm joints", ["joint", "q°", "±1σ°", ""], rows) + info;
}
function otherHtml(rec, known) {
  const rows = Object.entries(rec).filter(([k]) => !known.has(k)).map(([k, v]) => {
    const text = (typeof v === "number") ? String(Math.round(v * 1e6) / 1e6) : JSON.stringify(v);
    return [esc(k), esc(text.length > 120 ? text.slice(0, 117) + "…" : text)];
  });
  return rows.length ? table("fields", ["field", "value"], rows) : "";
}

function renderRecord(msg) {
  const rec = msg.record;
  const parts = [`<div><b>frame ${esc(msg.index)}</b> <span class="muted">t ${num(msg.t, 3)} s` +
    (rec && rec.source ? ` · ${esc(rec.source)}` : "") + "</span></div>"];
  if (msg.error) parts.push(`<div class="err">${esc(msg.error)}</div>`);
  const known = new Set(["t", "index", "source"]);
  if (rec && typeof rec === "object") {
    if (Array.isArray(rec.markers)) { parts.push(markersHtml(rec.markers)); known.add("markers"); }
    if (rec.bodies && typeof rec.bodies === "object") { parts.push(bodiesHtml(rec.bodies)); known.add("bodies"); }
    if (Array.isArray(rec.objects)) { parts.push(objectsHtml(rec.objects)); known.add("objects"); }
    if ("arm" in rec) { parts.push(armHtml(rec.arm)); known.add("arm"); }
    parts.push(otherHtml(rec, known));
  }
  $("records").className = "";
  $("records").innerHTML = parts.join("");
  if ($("raw").open) $("raw-json").textContent = JSON.stringify(rec, null, 1);
}

function renderStats(s) {
  $("stat-fps").textContent = num(s.fps, 1);
  $("stat-latency").textContent = num(s.latency_ms, 1);
  $("stat-capture").textContent = num(s.capture_latency_ms, 1);
  $("stat-sent").textContent = s.sent;
  $("stat-dropped").textContent = s.dropped;
  $("stat-clients").textContent = s.clients;
}

// One picture loads at a time; a frame that arrives meanwhile waits (a newer one replaces it). So the
// shown picture is always a complete one, and at most two object URLs are alive.
const video = $("video");
let shownUrl = null, loadingUrl = null, nextData = null;
function load(data) {
  loadingUrl = URL.createObjectURL(new Blob([data], { type: "image/jpeg" }));
  video.src = loadingUrl;
}
function loaded(ok) {
  if (ok) {
    if (shownUrl) URL.revokeObjectURL(shownUrl);
    shownUrl = loadingUrl;
    live.shown += 1;
    $("frame-count").textContent = live.shown;
  } else {
    URL.revokeObjectURL(loadingUrl);
  }
  loadingUrl = null;
  if (nextData) { const data = nextData; nextData = null; load(data); }
}
video.onload = () => loaded(true);
video.onerror = () => loaded(false);
function showFrame(data) {
  live.frames += 1;
  if (loadingUrl) nextData = data; else load(data);
}

function onText(text) {
  let msg;
  try { msg = JSON.parse(text); } catch (e) { return; }
  if (msg.type === "record") { live.records += 1; live.lastRecord = msg; renderRecord(msg); }
  else if (msg.type === "stats") { live.lastStats = msg; renderStats(msg); }
}

function connect() {
  const scheme = location.protocol === "https:" ? "wss:" : "ws:";
  const ws = new WebSocket(`${scheme}//${location.host}/ws` + (token ? "?token=" + encodeURIComponent(token) : ""));
  ws.binaryType = "arraybuffer";
  ws.onopen = () => { $("status").textContent = "live"; $("status").className = "ok"; };
  ws.onmessage = (ev) => { if (typeof ev.data === "string") onText(ev.data); else showFrame(ev.data); };
  ws.onclose = () => {
    $("status").textContent = "disconnected, retrying"; $("status").className = "bad";
    setTimeout(connect, 1000);
  };
}
$("raw").addEventListener("toggle", () => { if ($("raw").open && live.lastRecord) renderRecord(live.lastRecord); });
connect();
</script>
</body>
</html>
"""
