// A small canvas plotter for the dashboard: rolling time series and an x-y path.
// Hand-written because no browser plotting library can be had here without a CDN or npm
// (uPlot, MIT, is not on PyPI nor in an installed package); matplotlib does not run in a
// page.  About 150 lines, no build step; each plot redraws at most once per animation frame,
// only when a frame changed it (7 plots at 30 frames/s).
(() => {
"use strict";

const COLORS = ["#2b6cb0", "#c05621", "#2f855a", "#b83280", "#4a5568", "#d69e2e"];

function niceStep(span, n) {
  const raw = span / Math.max(n, 1);
  const p = Math.pow(10, Math.floor(Math.log10(raw)));
  for (const m of [1, 2, 5, 10]) if (m * p >= raw) return m * p;
  return 10 * p;
}

function fmt(v) {
  const a = Math.abs(v);
  if (a === 0) return "0";
  if (a >= 1000 || a < 0.01) return v.toExponential(1);
  return String(+v.toFixed(a >= 10 ? 1 : 3));
}

class Canvas {
  constructor(el) {
    this.el = el;
    this.ctx = el.getContext("2d");
    this.dirty = true;
  }
  fit() {
    const r = window.devicePixelRatio || 1;
    const w = Math.round(this.el.clientWidth * r), h = Math.round(this.el.clientHeight * r);
    if (this.el.width !== w || this.el.height !== h) { this.el.width = w; this.el.height = h; }
    this.ctx.setTransform(r, 0, 0, r, 0, 0);
    return [this.el.clientWidth, this.el.clientHeight];
  }
  axes(x0, x1, y0, y1, w, h, pad) {
    const c = this.ctx;
    c.clearRect(0, 0, w, h);
    c.font = "11px system-ui, sans-serif";
    c.strokeStyle = "#e2e6ea"; c.fillStyle = "#59636e"; c.lineWidth = 1;
    const X = (x) => pad.l + (x - x0) / (x1 - x0) * (w - pad.l - pad.r);
    const Y = (y) => h - pad.b - (y - y0) / (y1 - y0) * (h - pad.t - pad.b);
    const sx = niceStep(x1 - x0, 6), sy = niceStep(y1 - y0, 4);
    c.textAlign = "center"; c.textBaseline = "top";
    for (let x = Math.ceil(x0 / sx) * sx; x <= x1; x += sx) {
      c.beginPath(); c.moveTo(X(x), pad.t); c.lineTo(X(x), h - pad.b); c.stroke();
      c.fillText(fmt(x), X(x), h - pad.b + 2);
    }
    c.textAlign = "right"; c.textBaseline = "middle";
    for (let y = Math.ceil(y0 / sy) * sy; y <= y1; y += sy) {
      c.beginPath(); c.moveTo(pad.l, Y(y)); c.lineTo(w - pad.r, Y(y)); c.stroke();
      c.fillText(fmt(y), pad.l - 3, Y(y));
    }
    return [X, Y];
  }
  legend(labels, w) {
    const c = this.ctx;
    c.textAlign = "left"; c.textBaseline = "top";
    let x = 50;
    labels.forEach((s, i) => {
      c.fillStyle = s.color || COLORS[i % COLORS.length];
      c.fillRect(x, 4, 10, 3);
      c.fillStyle = "#1d232a";
      c.fillText(s.label, x + 13, 0);
      x += 18 + c.measureText(s.label).width;
      if (x > w - 40) x = 50;
    });
  }
}

// Rolling time series: push(t, [v0, v1, ...]); keeps `window` seconds of t.
class TimePlot extends Canvas {
  constructor(el, series, window_s = 10) {
    super(el);
    this.series = series;
    this.window = window_s;
    this.t = [];
    this.v = series.map(() => []);
  }
  push(t, values) {
    if (this.t.length && t < this.t[this.t.length - 1]) this.clear();  // time went back
    this.t.push(t);
    values.forEach((y, i) => this.v[i].push(y));
    while (this.t.length > 2 && this.t[0] < t - this.window) {
      this.t.shift(); this.v.forEach((a) => a.shift());
    }
    this.dirty = true;
  }
  clear() { this.t = []; this.v = this.series.map(() => []); }
  draw() {
    if (!this.dirty) return;
    this.dirty = false;
    const [w, h] = this.fit();
    if (this.t.length < 2) { this.ctx.clearRect(0, 0, w, h); return; }
    const x1 = this.t[this.t.length - 1], x0 = Math.min(this.t[0], x1 - 1e-3);
    let lo = Infinity, hi = -Infinity;
    for (const a of this.v) for (const y of a) if (y != null) { lo = Math.min(lo, y); hi = Math.max(hi, y); }
    if (!isFinite(lo)) return;
    if (hi - lo < 1e-9) { lo -= 1; hi += 1; }
    const m = (hi - lo) * 0.08;
    const [X, Y] = this.axes(x0, x1, lo - m, hi + m, w, h, { l: 46, r: 8, t: 14, b: 16 });
    const c = this.ctx;
    this.series.forEach((s, i) => {
      c.strokeStyle = s.color || COLORS[i % COLORS.length];
      c.lineWidth = s.width || 1.5;
      c.setLineDash(s.dash || []);
      c.beginPath();
      let pen = false;
      for (let k = 0; k < this.t.length; k++) {
        const y = this.v[i][k];
        if (y == null) { pen = false; continue; }
        if (pen) c.lineTo(X(this.t[k]), Y(y)); else { c.moveTo(X(this.t[k]), Y(y)); pen = true; }
      }
      c.stroke();
    });
    c.setLineDash([]);
    this.legend(this.series, w);
  }
}

// x-y path with equal axes and the newest pose as an arrow.
class PathPlot extends Canvas {
  constructor(el) { super(el); this.x = []; this.y = []; this.pose = null; }
  push(x, y, yaw) {
    const n = this.x.length;
    if (n && Math.hypot(x - this.x[n - 1], y - this.y[n - 1]) < 1e-3) { this.pose = [x, y, yaw]; return; }
    this.x.push(x); this.y.push(y); this.pose = [x, y, yaw];
    if (this.x.length > 5000) { this.x.shift(); this.y.shift(); }
    this.dirty = true;
  }
  draw() {
    if (!this.dirty) return;
    this.dirty = false;
    const [w, h] = this.fit();
    if (!this.pose) { this.ctx.clearRect(0, 0, w, h); return; }
    let x0 = Math.min(...this.x, 0), x1 = Math.max(...this.x, 1);
    let y0 = Math.min(...this.y, -1), y1 = Math.max(...this.y, 1);
    const pad = { l: 46, r: 8, t: 8, b: 16 };
    // equal scale in x and y
    const sx = (x1 - x0) / (w - pad.l - pad.r), sy = (y1 - y0) / (h - pad.t - pad.b);
    const s = Math.max(sx, sy) * 1.1;
    const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
    x0 = cx - s * (w - pad.l - pad.r) / 2; x1 = cx + s * (w - pad.l - pad.r) / 2;
    y0 = cy - s * (h - pad.t - pad.b) / 2; y1 = cy + s * (h - pad.t - pad.b) / 2;
    const [X, Y] = this.axes(x0, x1, y0, y1, w, h, pad);
    const c = this.ctx;
    c.strokeStyle = COLORS[0]; c.lineWidth = 2; c.beginPath();
    this.x.forEach((x, i) => (i ? c.lineTo(X(x), Y(this.y[i])) : c.moveTo(X(x), Y(this.y[i]))));
    c.stroke();
    const [px, py, yaw] = this.pose, L = 12;
    c.save(); c.translate(X(px), Y(py)); c.rotate(-yaw);
    c.fillStyle = "#c53030"; c.beginPath();
    c.moveTo(L, 0); c.lineTo(-L * 0.6, L * 0.5); c.lineTo(-L * 0.6, -L * 0.5); c.closePath(); c.fill();
    c.restore();
  }
}

window.EpwPlot = { TimePlot, PathPlot };
})();
