// The dashboard: frames from /events (Server-Sent Events, ~30 Hz), commands by POST.
(() => {
"use strict";

const $ = (id) => document.getElementById(id);
// the bridge's token when it is open to a network (the page opened as /?token=...)
const TOKEN = new URLSearchParams(location.search).get("token");
const { TimePlot, PathPlot } = window.EpwPlot;
const R = "#2b6cb0", L = "#c05621";
const plots = {
  pos: new TimePlot($("c-pos"), [
    { label: "α right", color: R }, { label: "ref right", color: R, dash: [4, 3], width: 1 },
    { label: "α left", color: L }, { label: "ref left", color: L, dash: [4, 3], width: 1 }]),
  vel: new TimePlot($("c-vel"), [
    { label: "ω right", color: R }, { label: "ref right", color: R, dash: [4, 3], width: 1 },
    { label: "ω left", color: L }, { label: "ref left", color: L, dash: [4, 3], width: 1 }]),
  err: new TimePlot($("c-err"), [{ label: "right", color: R }, { label: "left", color: L }]),
  v: new TimePlot($("c-v"), [
    { label: "v_d right", color: R, dash: [4, 3] }, { label: "v_q right", color: R },
    { label: "v_d left", color: L, dash: [4, 3] }, { label: "v_q left", color: L }]),
  iq: new TimePlot($("c-iq"), [{ label: "i_q right", color: R }, { label: "i_q left", color: L }]),
  delta: new TimePlot($("c-delta"), [
    { label: "δ taken", color: "#4a5568", dash: [4, 3] }, { label: "δ shaped", color: "#2f855a" }]),
  path: new PathPlot($("c-path")),
};
const live = { frames: 0, last: null, errors: 0 };
window.epwLive = live;

const f3 = (v, d = 3) => (v == null ? "—" : Number(v).toFixed(d));
const side = (a, i, d) => (a == null ? "—" : f3(a[i], d));
function setPair(id, a, d) { $(id + "-r").textContent = side(a, 0, d); $(id + "-l").textContent = side(a, 1, d); }
function badge(el, text, level) {
  el.textContent = text;
  el.className = "badge " + ({ OK: "ok", WARN: "warn", ERROR: "error" }[level] || "");
}

function show(f) {
  live.frames += 1;
  live.last = f;
  $("t").textContent = f3(f.t, 3);
  $("rtf").textContent = f3(f.rtf, 2);
  if (f.drive) {
    const lvl = f.drive.state === "running" ? f.drive.level : "ERROR";
    badge($("drive-state"), f.drive.state, lvl);
    $("drive-state").title = f.drive.message || "";
    $("brake").textContent = f.drive.brake || "—";
  }
  setPair("pos", f.pos, 3); setPair("ref-pos", f.ref_pos, 3);
  setPair("vel", f.vel, 3); setPair("ref-vel", f.ref_vel, 3);
  setPair("ref-ahead", f.ref_ahead, 3); setPair("err", f.err_mm, 4);
  setPair("iq", f.iq, 3);
  for (const [k, i] of [["v-r", 0], ["v-l", 1]]) {
    $(k).textContent = f.vd && f.vq ? `${f3(f.vd[i], 2)} / ${f3(f.vq[i], 2)}` : "—";
  }
  if (f.pose) {
    $("xy").textContent = `${f3(f.pose[0])}, ${f3(f.pose[1])}`;
    $("yaw").textContent = f3(f.pose[2]);
  }
  $("speed").textContent = f3(f.v);
  $("delta").textContent = f.delta ? `${f3(f.delta[0])} / ${f3(f.delta[1])}` : "—";
  $("grade").textContent = f3(f.grade);
  if (f.stats) $("late").textContent = `${f.stats.late_commands ?? "—"} / ${f.stats.missed_commands ?? "—"}`;
  $("nodes").textContent = Object.entries(f.nodes || {}).map(([n, l]) => `${n} ${l}`).join(", ") || "—";
  if (f.stop) $("stop-status").textContent = `safe stop: ${f.stop.state}` +
    (f.stop.message ? ` (${f.stop.message})` : "");
  const t = f.ws_t;
  if (t != null && f.pos && f.vel) {
    const rp = f.ref_pos || [null, null], rv = f.ref_vel || [null, null];
    plots.pos.push(t, [f.pos[0], rp[0], f.pos[1], rp[1]]);
    plots.vel.push(t, [f.vel[0], rv[0], f.vel[1], rv[1]]);
    if (f.err_mm) plots.err.push(t, f.err_mm);
  }
  if (f.t != null) {
    if (f.vd && f.vq) plots.v.push(f.t, [f.vd[0], f.vq[0], f.vd[1], f.vq[1]]);
    if (f.iq) plots.iq.push(f.t, f.iq);
    if (f.delta) plots.delta.push(f.t, f.delta);
  }
  if (f.pose) plots.path.push(f.pose[0], f.pose[1], f.pose[2]);
}

function frameLoop() {
  for (const p of Object.values(plots)) p.draw();
  requestAnimationFrame(frameLoop);
}
requestAnimationFrame(frameLoop);
window.addEventListener("resize", () => Object.values(plots).forEach((p) => (p.dirty = true)));

function connect() {
  const es = new EventSource(TOKEN ? "/events?token=" + encodeURIComponent(TOKEN) : "/events");
  es.onopen = () => badge($("conn"), "live", "OK");
  es.onmessage = (ev) => {
    try { show(JSON.parse(ev.data)); } catch (e) { live.errors += 1; }
  };
  es.onerror = () => badge($("conn"), "reconnecting", "WARN");  // EventSource retries itself
}
connect();

async function post(path, body) {
  const headers = { "Content-Type": "application/json" };
  if (TOKEN) headers["Authorization"] = "Bearer " + TOKEN;
  const r = await fetch(path, { method: "POST", headers, body: JSON.stringify(body || {}) });
  return r.json();
}

// steering: at most one command per 100 ms while dragging, and the final value
const steer = $("steer");
let steerTimer = null;
function sendSteer() {
  steerTimer = null;
  post("/api/steer", { delta: Number(steer.value) });
}
steer.addEventListener("input", () => {
  $("steer-value").textContent = (Number(steer.value) >= 0 ? "+" : "") + Number(steer.value).toFixed(2);
  if (steerTimer === null) steerTimer = setTimeout(sendSteer, 100);
});
steer.addEventListener("change", sendSteer);
$("centre").addEventListener("click", () => {
  steer.value = 0; steer.dispatchEvent(new Event("input")); sendSteer();
});
$("stop").addEventListener("click", () => {
  $("stop-status").textContent = "safe stop: sent";
  post("/api/stop");
});
})();
