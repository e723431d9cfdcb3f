"""The team view's browser page (no external resources: the base may be offline)."""

PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>manetd team view</title>
<style>
body{font:14px sans-serif;margin:0;background:#fafafa}
header{padding:6px 10px;background:#223;color:#eee}
canvas{display:block;width:100vw;height:calc(100vh - 64px);background:#fff}
#legend{padding:4px 10px;color:#333}
</style></head><body>
<header>manetd team view <span id="status">waiting for the team...</span></header>
<canvas id="map"></canvas>
<div id="legend">links: <b style="color:#2a2">good</b> (quality &ge; 0.7),
<b style="color:#e90">fair</b>, <b style="color:#d22">poor</b> (&lt; 0.3),
<b style="color:#999">unmeasured</b>; thick: the agent's path. Grey names: not heard for 3 s.</div>
<script>
"use strict";
const canvas = document.getElementById("map"), ctx = canvas.getContext("2d");
const colour = {base: "#000", agent: "#d00", robot: "#1560bd"};
function linkColour(q) {
  if (q === null || q === undefined) return "#999";
  return q >= 0.7 ? "#2a2" : q >= 0.3 ? "#e90" : "#d22";
}
function draw(team) {
  const nodes = Object.values(team.nodes || {});
  const w = canvas.width = canvas.clientWidth, h = canvas.height = canvas.clientHeight;
  ctx.clearRect(0, 0, w, h);
  document.getElementById("status").textContent =
    nodes.length + " nodes, " + team.accepted + " states received";
  if (!nodes.length) return;
  let x0 = Math.min(...nodes.map(n => n.x_m)), x1 = Math.max(...nodes.map(n => n.x_m));
  let y0 = Math.min(...nodes.map(n => n.y_m)), y1 = Math.max(...nodes.map(n => n.y_m));
  const pad = 3, s = Math.min(w / (x1 - x0 + 2 * pad), h / (y1 - y0 + 2 * pad));
  const px = x => (x - x0 + pad) * s, py = y => h - (y - y0 + pad) * s;
  const at = {};
  nodes.forEach(n => at[n.node] = n);
  nodes.forEach(n => (n.links || []).forEach(l => {
    const o = at[l.id];
    if (!o || l.id < n.node && (o.links || []).some(k => k.id === n.node)) return;
    const path = (n.on_path && n.predecessor === l.id) || (o.on_path && o.predecessor === n.node);
    ctx.strokeStyle = linkColour(l.quality); ctx.lineWidth = path ? 5 : 1.5;
    ctx.beginPath(); ctx.moveTo(px(n.x_m), py(n.y_m)); ctx.lineTo(px(o.x_m), py(o.y_m)); ctx.stroke();
  }));
  nodes.forEach(n => {
    const x = px(n.x_m), y = py(n.y_m), stale = n.age_s > 3;
    ctx.fillStyle = stale ? "#bbb" : colour[n.kind] || "#555";
    ctx.beginPath();
    if (n.kind === "base") ctx.rect(x - 7, y - 7, 14, 14); else ctx.arc(x, y, 6, 0, 2 * Math.PI);
    ctx.fill();
    ctx.strokeStyle = ctx.fillStyle; ctx.lineWidth = 2; ctx.beginPath(); ctx.moveTo(x, y);
    ctx.lineTo(x + 12 * Math.cos(n.theta_rad), y - 12 * Math.sin(n.theta_rad)); ctx.stroke();
    ctx.fillStyle = stale ? "#999" : "#111";
    ctx.fillText(n.node + (n.role ? " (" + n.role + ")" : ""), x + 9, y - 9);
  });
}
async function poll() {
  try { draw(await (await fetch("team.json", {cache: "no-store"})).json()); }
  catch (e) { document.getElementById("status").textContent = "no answer from the base: " + e; }
  setTimeout(poll, 500);
}
poll();
</script></body></html>
"""
