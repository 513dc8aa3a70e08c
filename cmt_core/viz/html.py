"""A self-contained interactive HTML viewer of coloured point scenes.

One file, no network: the points and a small canvas-2D viewer (inline JavaScript) are
embedded; it opens offline in any browser. Drag to rotate, wheel to zoom, a selector (or
the ← / → keys) switches scenes, double-click resets the view.
"""

from __future__ import annotations

import html as _html
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

MAX_POINTS = 20_000  #: points kept per scene (a seeded subsample above this)
DECIMALS = 4  #: coordinates are rounded to 0.1 mm


def _scene_payload(scene: Mapping, index: int, max_points: int) -> dict:
    for key in ("points", "colors"):
        if key not in scene:
            raise ValueError(f"scene #{index} needs {key!r} (and 'name')")
    pts, cols = (np.asarray(scene[k].detach().cpu().numpy() if hasattr(scene[k], "detach") else scene[k],
                            dtype=np.float64) for k in ("points", "colors"))
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"scene #{index}: points must have shape (M, 3), got {pts.shape}")
    if cols.shape != pts.shape:
        raise ValueError(f"scene #{index}: colors must have shape {pts.shape} like the points, got {cols.shape}")
    if not (np.isfinite(pts).all() and np.isfinite(cols).all()):
        raise ValueError(f"scene #{index}: points or colors contain NaN or infinity")
    if len(pts) > max_points:
        keep = np.sort(np.random.default_rng(index).choice(len(pts), max_points, replace=False))
        pts, cols = pts[keep], cols[keep]
    rgb = np.clip(np.rint(cols * 255), 0, 255).astype(np.uint8)
    return {
        "name": str(scene.get("name", f"scene {index}")),
        "p": np.round(pts, DECIMALS).ravel().tolist(),
        "c": rgb.tobytes().hex(),
    }


def save_html(
    path: str | os.PathLike,
    scenes: Sequence[Mapping],
    *,
    title: str = "cmt",
    max_points: int = MAX_POINTS,
) -> Path:
    """Write one self-contained interactive HTML viewer of point scenes; returns ``path``.

    scenes: dicts ``{"name": str, "points": (M, 3) metres, "colors": (M, 3) RGB in [0, 1]}``
    (arrays or tensors). Coordinates are rounded to :data:`DECIMALS` decimals and a scene
    of more than ``max_points`` points is subsampled (seeded), so files stay small
    (about 25 bytes a point). Nothing is loaded from the network.
    """
    if not scenes:
        raise ValueError("save_html needs at least one scene")
    payload = [_scene_payload(s, i, int(max_points)) for i, s in enumerate(scenes)]
    data = json.dumps(payload, separators=(",", ":"), ensure_ascii=False)
    data = data.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")
    data = data.replace("\u2028", "\\u2028").replace("\u2029", "\\u2029")
    text = _TEMPLATE.replace("__TITLE__", _html.escape(title)).replace("__DATA__", data)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


_TEMPLATE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>__TITLE__</title>
<style>
html,body{margin:0;height:100%;font:13px system-ui,sans-serif;background:#fff;color:#222}
#bar{position:absolute;top:0;left:0;right:0;padding:6px 10px;background:rgba(255,255,255,.85);
border-bottom:1px solid #ddd;display:flex;gap:12px;align-items:center;flex-wrap:wrap}
#bar .hint{color:#777}
canvas{display:block;width:100%;height:100%;cursor:grab;touch-action:none}
canvas.drag{cursor:grabbing}
</style></head><body>
<div id="bar"><b>__TITLE__</b>
<select id="scene" aria-label="scene"></select>
<label>size <input id="size" type="range" min="0.5" max="6" step="0.25" value="2"></label>
<span id="info"></span>
<span class="hint">drag: rotate &middot; wheel: zoom &middot; &larr;/&rarr;: scene &middot; double-click: reset</span></div>
<canvas id="view"></canvas>
<script>
"use strict";
const SCENES = __DATA__;
const canvas = document.getElementById("view"), ctx = canvas.getContext("2d");
const pick = document.getElementById("scene"), sizeInput = document.getElementById("size");
const info = document.getElementById("info");
let scene = null, elev = 25, azim = -60, zoom = 1;
function prepare(s) {
  if (s.ready) return s;
  const n = s.p.length / 3, pts = new Float64Array(s.p), lo = [1e9, 1e9, 1e9], hi = [-1e9, -1e9, -1e9];
  for (let i = 0; i < n; i++) for (let k = 0; k < 3; k++) {
    const v = pts[3 * i + k]; if (v < lo[k]) lo[k] = v; if (v > hi[k]) hi[k] = v; }
  const c = [0, 1, 2].map(k => (lo[k] + hi[k]) / 2);
  let r = 1e-4;
  for (let i = 0; i < n; i++) {
    for (let k = 0; k < 3; k++) pts[3 * i + k] -= c[k];
    r = Math.max(r, Math.hypot(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2])); }
  const style = new Array(n);
  for (let i = 0; i < n; i++) style[i] = "#" + s.c.substr(6 * i, 6);
  Object.assign(s, {n: n, pts: pts, style: style, radius: r, ready: true,
                    order: new Uint32Array(n), depth: new Float64Array(n), sx: new Float64Array(n), sy: new Float64Array(n)});
  return s;
}
function select(i) {
  scene = prepare(SCENES[i]); pick.value = String(i);
  info.textContent = scene.n + " points, " + (2 * scene.radius * 100).toFixed(1) + " cm across";
  draw();
}
function resize() {
  const dpr = window.devicePixelRatio || 1;
  canvas.width = Math.round(canvas.clientWidth * dpr); canvas.height = Math.round(canvas.clientHeight * dpr);
  draw();
}
function draw() {
  if (!scene) return;
  const s = scene, w = canvas.width, h = canvas.height, dpr = window.devicePixelRatio || 1;
  const e = elev * Math.PI / 180, a = azim * Math.PI / 180;
  const rx = -Math.sin(a), ry = Math.cos(a);
  const ux = -Math.sin(e) * Math.cos(a), uy = -Math.sin(e) * Math.sin(a), uz = Math.cos(e);
  const tx = Math.cos(e) * Math.cos(a), ty = Math.cos(e) * Math.sin(a), tz = Math.sin(e);
  const scale = 0.45 * Math.min(w, h) / s.radius * zoom, cx = w / 2, cy = h / 2 + 14 * dpr;
  const p = s.pts;
  for (let i = 0; i < s.n; i++) {
    const x = p[3 * i], y = p[3 * i + 1], z = p[3 * i + 2];
    s.sx[i] = cx + scale * (rx * x + ry * y);
    s.sy[i] = cy - scale * (ux * x + uy * y + uz * z);
    s.depth[i] = tx * x + ty * y + tz * z;
    s.order[i] = i;
  }
  const d = s.depth;
  s.order.sort((i, j) => d[i] - d[j]);
  ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, w, h);
  const size = parseFloat(sizeInput.value) * dpr * Math.sqrt(zoom), half = size / 2;
  for (let k = 0; k < s.n; k++) {
    const i = s.order[k];
    ctx.fillStyle = s.style[i];
    ctx.fillRect(s.sx[i] - half, s.sy[i] - half, size, size);
  }
}
SCENES.forEach((s, i) => { const o = document.createElement("option"); o.value = String(i); o.textContent = s.name; pick.appendChild(o); });
pick.addEventListener("change", () => select(parseInt(pick.value, 10)));
sizeInput.addEventListener("input", draw);
let dragging = null;
canvas.addEventListener("pointerdown", ev => { dragging = [ev.clientX, ev.clientY]; canvas.setPointerCapture(ev.pointerId); canvas.classList.add("drag"); });
canvas.addEventListener("pointermove", ev => {
  if (!dragging) return;
  azim -= (ev.clientX - dragging[0]) * 0.5; elev += (ev.clientY - dragging[1]) * 0.5;
  elev = Math.max(-89.9, Math.min(89.9, elev)); dragging = [ev.clientX, ev.clientY]; draw();
});
const stop = () => { dragging = null; canvas.classList.remove("drag"); };
canvas.addEventListener("pointerup", stop); canvas.addEventListener("pointercancel", stop);
canvas.addEventListener("wheel", ev => { ev.preventDefault(); zoom *= Math.exp(-ev.deltaY * 0.0015); zoom = Math.max(0.1, Math.min(50, zoom)); draw(); }, {passive: false});
canvas.addEventListener("dblclick", () => { elev = 25; azim = -60; zoom = 1; draw(); });
window.addEventListener("keydown", ev => {
  if (ev.target === pick) return;
  const i = parseInt(pick.value, 10);
  if (ev.key === "ArrowRight") select((i + 1) % SCENES.length);
  if (ev.key === "ArrowLeft") select((i + SCENES.length - 1) % SCENES.length);
});
window.addEventListener("resize", resize);
select(0); resize();
</script></body></html>
"""
