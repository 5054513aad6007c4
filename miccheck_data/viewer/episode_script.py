"""The episode page's script (inline JavaScript, no libraries) and style sheet.

The script reads the page's data from ``<script type="application/json" id="episode-data">`` and builds
everything from it with ``textContent`` and canvas drawing (no string ever becomes markup). State it
keeps in the DOM, for readers and for the browser test (``tests/data/test_viewer_browser.py``):

* ``#viewer[data-time]``: the current time (s since the episode start), ``[data-playing]`` 1 or 0,
  ``[data-ready]`` 1 once the page is built;
* ``#cursor[data-x]``: the cursor's position as a fraction of the timeline's width;
* each camera ``img[data-camera]`` with ``data-frame-index`` (the camera's own frame index) and
  ``data-frame-time``.

Input: the scrubber, a click or drag on the timeline, the event list, ``#t=SECONDS`` in the address,
space (play/pause), left/right arrows (one 1/30 s step). While the audio plays the cursor follows it.
"""
from __future__ import annotations

__all__ = ["SCRIPT", "STYLE"]

STYLE = """
body{font:14px/1.4 system-ui,sans-serif;margin:0;background:#f4f4f2;color:#222}
header,section{margin:0 16px}
h1{font-size:20px;margin:12px 0 4px}
.meta{color:#555}
.meta b{color:#222}
.labels span{display:inline-block;background:#e3e7ee;border-radius:4px;padding:1px 6px;margin:2px 4px 2px 0}
#cameras{display:flex;gap:12px;flex-wrap:wrap;margin:10px 16px}
figure{margin:0}
figure img{height:240px;image-rendering:auto;background:#000;display:block}
figcaption{font-size:12px;color:#555}
#controls{display:flex;gap:10px;align-items:center;margin:8px 16px}
#scrub{flex:1}
#clock{font-variant-numeric:tabular-nums;min-width:130px}
#timeline{position:relative;margin:0 16px;background:#fff;border:1px solid #ccc;cursor:crosshair;user-select:none}
.lane{display:block;width:100%;border-bottom:1px solid #eee}
.lanename{position:absolute;left:4px;font-size:11px;color:#333;background:rgba(255,255,255,.75);padding:0 3px;pointer-events:none}
#spec{height:120px;image-rendering:auto}
#cursor{position:absolute;top:0;bottom:0;width:2px;margin-left:-1px;background:#d22;pointer-events:none}
.legend{margin:4px 16px;font-size:12px}
.legend span{margin-right:12px;white-space:nowrap}
.legend i{display:inline-block;width:10px;height:10px;margin-right:4px;vertical-align:-1px}
table{border-collapse:collapse;font-size:12px;margin:8px 16px 24px}
td,th{padding:2px 8px;text-align:left;border-bottom:1px solid #ddd;vertical-align:top}
tr.ev{cursor:pointer}
tr.ev:hover{background:#eef}
td.data{font-family:monospace;word-break:break-all}
"""

SCRIPT = r"""
(function () {
"use strict";
const D = JSON.parse(document.getElementById("episode-data").textContent);
const root = document.getElementById("viewer");
const dur = D.duration_s;
const COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
                 "#bcbd22", "#17becf"];
let time = -1;

function make(tag, cls, text) {
  const e = document.createElement(tag);
  if (cls) e.className = cls;
  if (text !== undefined) e.textContent = String(text);
  return e;
}
function lastAtOrBefore(values, t) {  // largest i with values[i] <= t, or -1
  let lo = 0, hi = values.length - 1, best = -1;
  while (lo <= hi) { const m = (lo + hi) >> 1; if (values[m] <= t) { best = m; lo = m + 1; } else hi = m - 1; }
  return best;
}
function colourOf(kind) {
  let h = 0;
  for (const c of kind) h = (h * 31 + c.codePointAt(0)) >>> 0;
  return COLOURS[h % COLOURS.length];
}

// ------------------------------------------------------------------ cameras
const cams = D.cameras.map(function (cam) {
  const fig = make("figure"), img = make("img"), cap = make("figcaption");
  img.alt = "camera " + cam.name;
  img.dataset.camera = cam.name;
  fig.append(img, cap);
  document.getElementById("cameras").append(fig);
  return {cam: cam, img: img, cap: cap, times: cam.frames.map(f => f.t), shown: -2};
});

// ------------------------------------------------------------------ audio time <-> episode time
const audio = document.getElementById("audio");
const knots = D.audio ? D.audio.map : [];
const audioLen = D.audio ? D.audio.samples / D.audio.sample_rate : 0;
const knotA = knots.map(k => k[0]), knotT = knots.map(k => k[1]);
function audioToTime(a) {
  if (!knots.length) return a;
  const k = Math.max(0, lastAtOrBefore(knotA, a));
  return knotT[k] + (a - knotA[k]);
}
function timeToAudio(t) {
  if (!knots.length) return 0;
  const k = lastAtOrBefore(knotT, t);
  if (k < 0) return 0;
  let a = knotA[k] + (t - knotT[k]);
  if (k + 1 < knots.length) a = Math.min(a, knotA[k + 1]);  // inside a capture gap: hold at its end
  return Math.max(0, Math.min(a, audioLen));
}
if (D.audio && D.audio.src) audio.src = D.audio.src;

// ------------------------------------------------------------------ timeline lanes
const tl = document.getElementById("timeline");
const W = D.columns;
function lane(name, height) {
  const c = make("canvas", "lane");
  c.width = W; c.height = height; c.style.height = height + "px";
  const label = make("div", "lanename", name);
  if (!name) label.hidden = true;
  tl.append(c);
  label.style.top = (c.offsetTop + 2) + "px";
  tl.append(label);
  return c.getContext("2d");
}
function axisLane() {
  const g = lane("", 22);
  const step = [0.1, 0.2, 0.5, 1, 2, 5, 10, 20, 30, 60, 120, 300, 600].find(s => dur / s <= 12) || 1200;
  g.fillStyle = "#333"; g.font = "11px sans-serif";
  for (let s = 0; s <= dur + 1e-9; s += step) {
    const x = s / dur * W;
    g.fillRect(x, 0, 1, 6);
    g.fillText(String(Math.round(s * 1000) / 1000), x + 2, 17);
  }
  g.fillText("time (s)", Math.min(step, dur) / dur * W / 2 - 20, 17);  // ticks are >= 100 columns apart
}
if (D.spectrogram) {
  const img = make("img", "lane"); img.id = "spec"; img.alt = "log-Mel spectrogram"; img.src = D.spectrogram;
  img.draggable = false;
  tl.append(img);
  const label = make("div", "lanename", "log-Mel spectrogram, " + D.audio.name); label.style.top = "2px";
  tl.append(label);
}
if (D.audio) {
  let peak = 0;
  for (const mm of D.audio.envelope) peak = Math.max(peak, -mm[0], mm[1]);
  const gain = peak > 0 ? 0.95 / peak : 1;
  const h = 70, g = lane("waveform " + D.audio.name + " (" + D.audio.sample_rate + " Hz, peak " +
                         (peak > 0 ? (20 * Math.log10(peak)).toFixed(1) + " dBFS" : "silent") +
                         (D.audio.gaps ? ", " + D.audio.gaps + " capture gaps" : "") + ")", h);
  g.fillStyle = "#3a6"; g.fillRect(0, h / 2, W, 1);
  D.audio.envelope.forEach(function (mm, x) {
    const y0 = h / 2 - mm[1] * gain * h / 2, y1 = h / 2 - mm[0] * gain * h / 2;
    g.fillRect(x, y0, 1, Math.max(1, y1 - y0));
  });
}
if (D.robot) {
  const h = 110, g = lane("joints (" + D.robot.units + ", each scaled to its range)", h);
  const legend = document.getElementById("joint-legend");
  D.robot.state.forEach(function (ys, j) {
    let lo = Infinity, hi = -Infinity;
    for (const y of ys) { if (y < lo) lo = y; if (y > hi) hi = y; }
    const span = hi > lo ? hi - lo : 1, colour = COLOURS[j % COLOURS.length];
    g.strokeStyle = colour; g.lineWidth = 1.5; g.beginPath();
    ys.forEach(function (y, i) {
      const x = D.robot.t[i] / dur * W, yy = h - 6 - (y - lo) / span * (h - 12);
      if (i) g.lineTo(x, yy); else g.moveTo(x, yy);
    });
    g.stroke();
    const s = make("span"), sw = make("i"); sw.style.background = colour;
    s.append(sw, document.createTextNode(D.robot.joints[j] + " [" + lo.toFixed(1) + ", " + hi.toFixed(1) + "]"));
    legend.append(s);
  });
}
if (D.events.length) {
  const h = 44, g = lane("events", h), legend = document.getElementById("event-legend"), seen = new Set();
  g.font = "10px sans-serif";
  D.events.forEach(function (ev, i) {
    const x = ev.t / dur * W, colour = colourOf(ev.kind);
    g.fillStyle = colour; g.fillRect(x - 1, 14, 2, h - 14);
    if (!seen.has(ev.kind)) {
      seen.add(ev.kind);
      const s = make("span"), sw = make("i"); sw.style.background = colour;
      s.append(sw, document.createTextNode(ev.kind)); legend.append(s);
    }
  });
}
axisLane();
const cursor = make("div"); cursor.id = "cursor"; tl.append(cursor);

// ------------------------------------------------------------------ event table
const tbody = document.getElementById("events-body");
D.events.forEach(function (ev) {
  const tr = make("tr", "ev");
  tr.append(make("td", "", ev.t.toFixed(3)), make("td", "", ev.kind), make("td", "data", ev.data));
  tr.addEventListener("click", () => setTime(ev.t));
  tbody.append(tr);
});

// ------------------------------------------------------------------ time
const scrub = document.getElementById("scrub"), clock = document.getElementById("clock");
scrub.max = String(dur);
function setTime(t, fromAudio) {
  t = Math.max(0, Math.min(dur, Number(t) || 0));
  time = t;
  root.dataset.time = String(t);
  scrub.value = String(t);
  const x = t / dur;
  cursor.style.left = (x * 100) + "%";
  cursor.dataset.x = String(x);
  clock.textContent = t.toFixed(3) + " / " + dur.toFixed(3) + " s";
  for (const v of cams) {
    if (!v.cam.frames.length) continue;
    const k = Math.max(0, lastAtOrBefore(v.times, t)), f = v.cam.frames[k];
    if (k !== v.shown) { v.img.src = f.src; v.shown = k; }
    v.img.dataset.frameIndex = String(f.index);
    v.img.dataset.frameTime = f.t.toFixed(4);
    v.cap.textContent = v.cam.name + " \u00b7 frame " + f.index + " of " + v.cam.total + " at " + f.t.toFixed(3) + " s";
  }
  if (!fromAudio && D.audio && D.audio.src) {
    const a = timeToAudio(t);
    if (Math.abs(audio.currentTime - a) > 1e-3) audio.currentTime = a;
  }
}
scrub.addEventListener("input", () => setTime(scrub.value));
let dragging = false;
function fromPointer(e) { const r = tl.getBoundingClientRect(); setTime((e.clientX - r.left) / r.width * dur); }
tl.addEventListener("pointerdown", function (e) { dragging = true; tl.setPointerCapture(e.pointerId); fromPointer(e); });
tl.addEventListener("pointermove", e => { if (dragging) fromPointer(e); });
tl.addEventListener("pointerup", () => { dragging = false; });

// ------------------------------------------------------------------ playback
const play = document.getElementById("play");
let clockStart = null;  // without audio: playback runs on the page clock
function frame() {
  if (root.dataset.playing !== "1") return;
  if (D.audio && D.audio.src) setTime(audioToTime(audio.currentTime), true);
  else setTime(clockStart[1] + (performance.now() - clockStart[0]) / 1000);
  if (time >= dur) { stop(); return; }
  requestAnimationFrame(frame);
}
function start() {
  if (time >= dur) setTime(0);
  root.dataset.playing = "1"; play.textContent = "pause";
  if (D.audio && D.audio.src) {
    const p = audio.play();
    if (p && p.catch) p.catch(function () { stop(); });
  } else clockStart = [performance.now(), time];
  requestAnimationFrame(frame);
}
function stop() {
  root.dataset.playing = "0"; play.textContent = "play"; audio.pause();
  if (D.audio && D.audio.src) setTime(audioToTime(audio.currentTime), true);  // the cursor rests where the sound stopped
}
play.addEventListener("click", () => (root.dataset.playing === "1" ? stop() : start()));
audio.addEventListener("ended", stop);
document.addEventListener("keydown", function (e) {
  if (e.target.tagName === "INPUT" && e.key !== " ") return;
  if (e.key === " ") { e.preventDefault(); play.click(); }
  else if (e.key === "ArrowRight") setTime(time + 1 / 30);
  else if (e.key === "ArrowLeft") setTime(time - 1 / 30);
});
function fromHash() {
  const m = /[#&]t=([0-9.]+)/.exec(location.hash);
  if (m) setTime(parseFloat(m[1]));
}
window.addEventListener("hashchange", fromHash);
root.dataset.playing = "0";
setTime(0);
fromHash();
root.dataset.ready = "1";
})();
"""
