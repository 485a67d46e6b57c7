/**
 * @file teacher/web_page.hpp
 * @brief The browser teacher's single page (HTML, CSS, JavaScript, SVG drawing), as a string.
 *        MIT License.
 *
 * The page long-polls `/api/state`, draws both segments as looping SVG animations (walls, the
 * task's target in red when the server sends it, the path so far, links, bodies: the server
 * sends nothing else; a lone body that moves little also gets a magnified inset), and posts
 * answers to `/api/answer`.  Keys: 1 or ArrowLeft (left is better), 2 or ArrowRight (right is better),
 * = (about equal), s (can't tell: skip).  Between sessions it plots the learning curve.
 * It takes the access token from its own `?token=` and sends it as X-Metapref-Token.
 */
#ifndef METAPREF_TEACHER_WEB_PAGE_HPP
#define METAPREF_TEACHER_WEB_PAGE_HPP

#include <string_view>

namespace metapref {

inline constexpr std::string_view kWebTeacherPage = R"PAGE(<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>metapref: which is better?</title>
<style>
  body { font-family: system-ui, sans-serif; margin: 0; background: #f4f5f7; color: #222; }
  header { background: #26324a; color: #fff; padding: 10px 20px; display: flex; justify-content: space-between; align-items: center; }
  header h1 { font-size: 18px; margin: 0; font-weight: 600; }
  #progress { font-size: 14px; }
  main { max-width: 980px; margin: 18px auto; padding: 0 16px; }
  .pair { display: flex; gap: 20px; justify-content: center; }
  .panel { background: #fff; border-radius: 8px; box-shadow: 0 1px 3px rgba(0,0,0,.15); padding: 10px; text-align: center; }
  .panel h2 { font-size: 15px; margin: 2px 0 8px; }
  svg.scene { width: 420px; height: 420px; background: #fbfbfd; border: 1px solid #ccd; }
  .buttons { display: flex; gap: 12px; justify-content: center; margin: 18px 0 6px; flex-wrap: wrap; }
  button { font-size: 16px; padding: 10px 18px; border-radius: 6px; border: 1px solid #667; background: #fff; cursor: pointer; }
  button.primary { background: #2f6fdb; color: #fff; border-color: #2f6fdb; }
  button:disabled { opacity: .45; cursor: default; }
  kbd { font-size: 12px; border: 1px solid #999; border-radius: 3px; padding: 0 4px; margin-left: 6px; background: #eee; color: #333; }
  #message { text-align: center; min-height: 22px; color: #a22; }
  #status { text-align: center; font-size: 20px; margin: 30px 0 10px; }
  #curvebox { text-align: center; }
  #bar { height: 6px; background: #dde; border-radius: 3px; margin-top: 4px; width: 220px; }
  #bar div { height: 6px; background: #7fd17f; border-radius: 3px; width: 0; }
  footer { text-align: center; font-size: 12px; color: #777; margin: 14px 0; }
  .hidden { display: none; }
</style>
</head>
<body>
<header>
  <h1>Which behaviour is better?</h1>
  <div><div id="progress">connecting&hellip;</div><div id="bar"><div></div></div></div>
</header>
<main>
  <div id="labelling" class="hidden">
    <div class="pair" id="comparison" data-id="">
      <div class="panel"><h2>Left</h2><svg class="scene" id="left" viewBox="0 0 1 1"></svg></div>
      <div class="panel"><h2>Right</h2><svg class="scene" id="right" viewBox="0 0 1 1"></svg></div>
    </div>
    <div class="buttons">
      <button class="primary" id="btn-left">Left is better<kbd>1</kbd></button>
      <button id="btn-equal">About equal<kbd>=</kbd></button>
      <button id="btn-skip">Can't tell (skip)<kbd>s</kbd></button>
      <button class="primary" id="btn-right">Right is better<kbd>2</kbd></button>
    </div>
  </div>
  <div id="between" class="hidden">
    <div id="status"></div>
    <div id="curvebox"><svg id="curve" width="520" height="260" viewBox="0 0 520 260"></svg></div>
  </div>
  <div id="message"></div>
  <footer>Each animation loops over one short piece of behaviour; the path so far is drawn as a line; a red disc marks the target, where the task has one.
    <button id="btn-stop" style="font-size:12px;padding:3px 8px;margin-left:12px">Stop giving feedback</button></footer>
</main>
<script>
"use strict";
const token = new URLSearchParams(location.search).get("token") || "";
const NS = "http://www.w3.org/2000/svg";
let state = null, version = -1, sentId = null, busy = false;

function el(name, attrs, parent) {
  const e = document.createElementNS(NS, name);
  for (const k in attrs) e.setAttribute(k, attrs[k]);
  if (parent) parent.appendChild(e);
  return e;
}
async function api(path, opts) {
  opts = opts || {};
  opts.headers = Object.assign({"X-Metapref-Token": token}, opts.headers || {});
  const r = await fetch(path, opts);
  let body = {};
  try { body = await r.json(); } catch (e) { body = {error: "unreadable response"}; }
  return {status: r.status, body};
}
const sleep = ms => new Promise(res => setTimeout(res, ms));
function say(text) { document.getElementById("message").textContent = text || ""; }

// One looping animation per panel.
const anims = {};
function setupScene(svgId, d) {
  const svg = document.getElementById(svgId);
  while (svg.firstChild) svg.removeChild(svg.firstChild);
  anims[svgId] = null;
  if (!d || !d.drawable || d.frames.length === 0) {
    svg.setAttribute("viewBox", "0 0 1 1");
    const t = el("text", {x: 0.5, y: 0.5, "font-size": 0.05, "text-anchor": "middle"}, svg);
    t.textContent = "No drawing for this task";
    return;
  }
  const [x0, y0] = d.lower, [x1, y1] = d.upper, w = x1 - x0, h = y1 - y0, s = Math.max(w, h);
  svg.setAttribute("viewBox", `${x0} ${-y1} ${w} ${h}`);
  const g = el("g", {transform: "scale(1,-1)"}, svg);
  el("rect", {x: x0, y: y0, width: w, height: h, fill: "#fbfbfd", stroke: "#99a", "stroke-width": s * 0.004}, g);
  for (const [a, b, c, e, width] of d.walls)
    el("line", {x1: a, y1: b, x2: c, y2: e, stroke: "#555", "stroke-width": Math.max(width, s * 0.01), "stroke-linecap": "butt"}, g);
  const goal = d.goal ? el("g", {class: "goal"}, g) : null;
  if (goal) {  // the target: a red disc with a cross at its centre
    const [gx, gy, gr] = d.goal, r = Math.max(gr, s * 0.015);
    el("circle", {cx: gx, cy: gy, r, fill: "rgba(220,40,40,0.25)", stroke: "#d22", "stroke-width": s * 0.004}, goal);
    el("line", {x1: gx - r, y1: gy, x2: gx + r, y2: gy, stroke: "#d22", "stroke-width": s * 0.003}, goal);
    el("line", {x1: gx, y1: gy - r, x2: gx, y2: gy + r, stroke: "#d22", "stroke-width": s * 0.003}, goal);
  }
  const path = el("polyline", {fill: "none", stroke: "#e08a2a", "stroke-width": s * 0.008, "stroke-linejoin": "round", points: ""}, g);
  const start = el("circle", {r: s * 0.012, fill: "none", stroke: "#e08a2a", "stroke-width": s * 0.004}, g);
  const links = el("g", {}, g), bodies = el("g", {}, g);
  if (d.frames[0].bodies.length) { start.setAttribute("cx", d.frames[0].bodies[0][0]); start.setAttribute("cy", d.frames[0].bodies[0][1]); }
  // A magnified inset when a lone body (no links: as the text plot's zoom) moves little, in the
  // corner farthest from it.  Poses (arms, the cheetah, the block) are drawn full size.
  let inset = null;
  const xs = [], ys = [];
  for (const f of d.frames) if (f.bodies.length) { xs.push(f.bodies[0][0]); ys.push(f.bodies[0][1]); }
  if (xs.length && !d.frames.some(f => f.links.length)) {
    const ext = Math.max(Math.max(...xs) - Math.min(...xs), Math.max(...ys) - Math.min(...ys), s * 1e-4);
    if (ext < 0.15 * s) {
      const size = 0.34 * s, k = Math.min(size * 0.7 / ext, 500);
      const cx = (Math.max(...xs) + Math.min(...xs)) / 2, cy = (Math.max(...ys) + Math.min(...ys)) / 2;
      const pad = size / 2 + 0.02 * s;
      let best = null;
      for (const [ix, iy] of [[x1 - pad, y1 - pad], [x0 + pad, y1 - pad], [x1 - pad, y0 + pad], [x0 + pad, y0 + pad]]) {
        const dist = Math.hypot(ix - cx, iy - cy);
        if (!best || dist > best[2]) best = [ix, iy, dist];
      }
      const [ix, iy] = best;
      el("rect", {x: ix - size / 2, y: iy - size / 2, width: size, height: size, fill: "#fff", stroke: "#99a", "stroke-width": s * 0.003}, g);
      const ig = el("g", {transform: `translate(${ix} ${iy}) scale(${k}) translate(${-cx} ${-cy})`}, g);
      const ipath = el("polyline", {fill: "none", stroke: "#e08a2a", "stroke-width": s * 0.008 / k, "stroke-linejoin": "round", points: ""}, ig);
      const istart = el("circle", {cx: xs[0], cy: ys[0], r: s * 0.012 / k, fill: "none", stroke: "#e08a2a", "stroke-width": s * 0.004 / k}, ig);
      const idot = el("circle", {r: s * 0.016 / k, fill: "#2f6fdb", stroke: "#123", "stroke-width": s * 0.003 / k}, ig);
      const t = el("text", {x: ix - size / 2 + 0.012 * s, y: -(iy + size / 2) + 0.04 * s, "font-size": 0.03 * s, fill: "#667"}, svg);
      t.textContent = "zoom \u00d7" + (k >= 10 ? Math.round(k) : k.toFixed(1));
      inset = {ipath, idot, istart};
    }
  }
  anims[svgId] = {d, s, path, links, bodies, inset, last: -1};
}
function drawFrame(a, t) {
  if (a.last === t) return;
  a.last = t;
  const f = a.d.frames[t];
  const pts = [];
  for (let k = 0; k <= t; ++k) if (a.d.frames[k].bodies.length) pts.push(a.d.frames[k].bodies[0][0] + "," + a.d.frames[k].bodies[0][1]);
  a.path.setAttribute("points", pts.join(" "));
  if (a.inset && f.bodies.length) {
    a.inset.ipath.setAttribute("points", pts.join(" "));
    a.inset.idot.setAttribute("cx", f.bodies[0][0]);
    a.inset.idot.setAttribute("cy", f.bodies[0][1]);
  }
  while (a.links.firstChild) a.links.removeChild(a.links.firstChild);
  while (a.bodies.firstChild) a.bodies.removeChild(a.bodies.firstChild);
  for (const [p, q, r, u, width] of f.links) {
    el("line", {x1: p, y1: q, x2: r, y2: u, stroke: "#3b5998", "stroke-width": Math.max(width, a.s * 0.01), "stroke-linecap": "round"}, a.links);
    el("circle", {cx: p, cy: q, r: Math.max(width, a.s * 0.01) * 0.7, fill: "#223"}, a.links);
  }
  for (const [x, y, r] of f.bodies) el("circle", {cx: x, cy: y, r: Math.max(r, a.s * 0.02), fill: "#2f6fdb", stroke: "#123", "stroke-width": a.s * 0.003}, a.bodies);
}
function tick(now) {
  for (const id in anims) {
    const a = anims[id];
    if (!a) continue;
    const n = a.d.frames.length, hold = 6;  // frames, then a short pause on the last one
    const k = Math.floor(now / 150) % (n + hold);
    drawFrame(a, Math.min(k, n - 1));
  }
  requestAnimationFrame(tick);
}
requestAnimationFrame(tick);

function drawCurve(points) {
  const svg = document.getElementById("curve");
  while (svg.firstChild) svg.removeChild(svg.firstChild);
  const W = 520, H = 260, L = 60, R = 12, T = 14, B = 40;
  el("rect", {x: L, y: T, width: W - L - R, height: H - T - B, fill: "#fff", stroke: "#bbc"}, svg);
  const lab = el("text", {x: W / 2, y: H - 6, "font-size": 12, "text-anchor": "middle"}, svg);
  lab.textContent = "environment steps";
  const ylab = el("text", {x: 14, y: H / 2, "font-size": 12, "text-anchor": "middle", transform: `rotate(-90 14 ${H / 2})`}, svg);
  ylab.textContent = "evaluation return";
  if (!points || points.length === 0) {
    const t = el("text", {x: W / 2, y: H / 2, "font-size": 13, "text-anchor": "middle", fill: "#777"}, svg);
    t.textContent = "no evaluation yet";
    return;
  }
  let xs = points.map(p => p[0]), ys = points.map(p => p[1]);
  let xmin = Math.min(...xs), xmax = Math.max(...xs), ymin = Math.min(...ys), ymax = Math.max(...ys);
  if (xmax === xmin) { xmax += 1; xmin -= 1; }
  if (ymax === ymin) { ymax += 1; ymin -= 1; }
  const X = x => L + (x - xmin) / (xmax - xmin) * (W - L - R), Y = y => H - B - (y - ymin) / (ymax - ymin) * (H - T - B);
  el("polyline", {points: points.map(p => X(p[0]) + "," + Y(p[1])).join(" "), fill: "none", stroke: "#2f6fdb", "stroke-width": 2}, svg);
  for (const p of points) el("circle", {cx: X(p[0]), cy: Y(p[1]), r: 3, fill: "#2f6fdb"}, svg);
  const fmt = v => Math.abs(v) >= 1000 ? v.toExponential(1) : (+v.toFixed(2)).toString();
  for (const [v, y] of [[ymin, Y(ymin)], [ymax, Y(ymax)]]) { const t = el("text", {x: L - 4, y: y + 4, "font-size": 11, "text-anchor": "end"}, svg); t.textContent = fmt(v); }
  for (const [v, x] of [[xmin, X(xmin)], [xmax, X(xmax)]]) { const t = el("text", {x, y: H - B + 14, "font-size": 11, "text-anchor": "middle"}, svg); t.textContent = fmt(v); }
}

function render() {
  const s = state;
  const total = s.budget > 0 ? `${s.totalAnswered} of ${s.budget} answered in this run` : `${s.totalAnswered} answered in this run`;
  let prog = total;
  if (s.phase === "labelling" && s.comparison)
    prog = `Session ${s.session + 1}: comparison ${s.comparison.index + 1} of ${s.sessionSize} · ` + total;
  document.getElementById("progress").textContent = prog;
  document.querySelector("#bar div").style.width = (s.budget > 0 ? Math.min(100, 100 * s.totalAnswered / s.budget) : 0) + "%";
  const labelling = s.phase === "labelling" && s.comparison;
  document.getElementById("labelling").classList.toggle("hidden", !labelling);
  document.getElementById("between").classList.toggle("hidden", !!labelling);
  document.getElementById("btn-stop").disabled = s.stopped || s.phase === "done";
  if (labelling) {
    const box = document.getElementById("comparison");
    if (box.dataset.id !== s.comparison.id) {
      setupScene("left", s.comparison.left);
      setupScene("right", s.comparison.right);
      box.dataset.id = s.comparison.id;
    }
    const waiting = sentId === s.comparison.id;
    for (const b of document.querySelectorAll(".buttons button")) b.disabled = waiting || busy;
  } else {
    document.getElementById("comparison").dataset.id = "";
    const text = {waiting: "Waiting for the first comparisons (the agent is exploring)…",
                  training: "Training: the agent is learning from your answers. New comparisons will appear here.",
                  done: s.stopped ? "Feedback stopped. Thank you!" : "The run is over. Thank you!"}[s.phase] || s.phase;
    document.getElementById("status").textContent = text;
    document.getElementById("status").dataset.phase = s.phase;
    drawCurve(s.curve);
  }
  document.body.dataset.phase = s.phase;
}

async function answer(label) {
  if (!state || state.phase !== "labelling" || !state.comparison || busy) return;
  const id = state.comparison.id;
  if (sentId === id) return;
  busy = true; render();
  try {
    const r = await api("/api/answer", {method: "POST", headers: {"Content-Type": "application/json"}, body: JSON.stringify({id, label})});
    if (r.status === 200) { sentId = id; say(""); }
    else say(r.body.error || ("error " + r.status));
  } catch (e) { say("could not send the answer; try again"); }
  busy = false; render();
}

async function poll() {
  for (;;) {
    try {
      const r = await api(`/api/state?since=${version}&wait=10000`);
      if (r.status === 200) { state = r.body; version = state.version; render(); }
      else { say(r.body.error || ("error " + r.status)); await sleep(2000); }
    } catch (e) { say("connection lost; retrying…"); await sleep(1000); }
  }
}

document.getElementById("btn-left").onclick = () => answer("left");
document.getElementById("btn-right").onclick = () => answer("right");
document.getElementById("btn-equal").onclick = () => answer("equal");
document.getElementById("btn-skip").onclick = () => answer("skip");
document.getElementById("btn-stop").onclick = async () => {
  if (!confirm("Stop giving feedback for the rest of this run?")) return;
  const r = await api("/api/stop", {method: "POST", headers: {"Content-Type": "application/json"}, body: "{}"});
  if (r.status !== 200) say(r.body.error || ("error " + r.status));
};
document.addEventListener("keydown", e => {
  if (e.ctrlKey || e.metaKey || e.altKey) return;
  const k = e.key;
  if (k === "1" || k === "ArrowLeft") answer("left");
  else if (k === "2" || k === "ArrowRight") answer("right");
  else if (k === "=" || k === "e") answer("equal");
  else if (k === "s" || k === "S") answer("skip");
  else return;
  e.preventDefault();
});
poll();
</script>
</body>
</html>
)PAGE";

}  // namespace metapref

#endif
