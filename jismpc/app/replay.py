"""An offline 3-D replay of a logged run: one self-contained HTML file with a small inlined WebGL2 viewer.

The file holds each (simplified) mesh once and, per frame, only the world poses of the bodies; the
viewer draws ground, planned footsteps, the moving ZMP box, CoM and ZMP traces and the push."""

from __future__ import annotations

import base64
import html
import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from jismpc.app.render import RunLog, VisualScene, frame_rows, load_run, visual_scene
from jismpc.app.runs import write_text
from jismpc.errors import ConfigError


@dataclass(frozen=True)
class ReplayStyle:
    """Frame rate of the replay and how finely the meshes are kept."""

    fps: float = 25.0
    cell: float = 0.006  # mesh simplification grid (m)
    push_scale: float = 0.004  # push arrow length per newton (m/N)

    def __post_init__(self):
        if not (1 <= self.fps <= 100):
            raise ConfigError(f"ReplayStyle.fps must be in [1, 100], got {self.fps!r}")
        if not (0 < self.cell <= 0.05):
            raise ConfigError(f"ReplayStyle.cell must be in (0, 0.05] m, got {self.cell!r}")
        if not self.push_scale > 0:
            raise ConfigError(f"ReplayStyle.push_scale must be > 0, got {self.push_scale!r}")


def write_replay(run_dir: str | Path, style: ReplayStyle = ReplayStyle()) -> Path:
    """Write `run_dir/replay.html`, the run animated at style.fps, openable offline in any browser."""
    run = load_run(run_dir)
    payload = replay_payload(run, visual_scene(run.robot.name, style.cell), style)
    out = run.path / "replay.html"
    write_text(out, _page(run.title(), payload))  # a new file renamed onto the name: never through a link
    return out


def replay_payload(run: RunLog, scene: VisualScene, style: ReplayStyle) -> dict:
    """Everything the viewer draws, binary arrays as base64 little-endian."""
    rows = frame_rows(run.t, style.fps)
    c = run.columns
    qs = run.configurations(rows)
    poses = scene.body_poses(run.robot, qs)
    push_rows = _strongest_push_rows(run, rows)
    return {
        "times": [round(float(x), 4) for x in run.t[rows]],
        "meshes": [_mesh_payload(m.vertices, m.triangles) for m in scene.meshes],
        "visuals": [{"mesh": v.mesh, "body": v.body, "matrix": _floats(v.placement.T.ravel()),
                     "color": _floats(v.color)} for v in scene.visuals],
        "bodies": len(scene.joints),
        "poses": _b64(_pose7(poses)),
        "com": _b64(np.stack([c["com_x"], c["com_y"], c["com_z"]], axis=1)[rows]),
        "zmp": _b64(np.stack([c["zmp_x"], c["zmp_y"]], axis=1)[rows]),
        "zmp_box": _b64(np.stack([c["zmp_min_x"], c["zmp_max_x"], c["zmp_min_y"], c["zmp_max_y"]], axis=1)[rows]),
        "push": _b64(np.stack([c["push_fx"], c["push_fy"], c["push_fz"]], axis=1)[push_rows]),
        "push_point": _b64(_torso_positions(run, qs)),
        "push_scale": style.push_scale,
        "footsteps": run.summary["footsteps_planned"],
        "sole": [run.robot.sole_length, run.robot.sole_width],
        "height": scene.standing_height(run.robot),
        "info": _info(run),
    }


def _strongest_push_rows(run: RunLog, rows: np.ndarray) -> np.ndarray:
    """For each frame, the log row of largest push force among the rows nearest to that frame,
    so that a push shorter than a frame still shows."""
    c = run.columns
    force = np.linalg.norm(np.stack([c["push_fx"], c["push_fy"], c["push_fz"]], axis=1), axis=1)
    owner = np.searchsorted((run.t[rows[:-1]] + run.t[rows[1:]]) / 2, run.t)
    bounds = np.searchsorted(owner, np.arange(len(rows) + 1))
    return np.array([b + int(np.argmax(force[b:e])) for b, e in zip(bounds[:-1], bounds[1:])])


def _torso_positions(run: RunLog, qs: np.ndarray) -> np.ndarray:
    """World position of the torso frame (where pushes are applied) at each frame."""
    robot = run.robot
    data, fid = robot.model.createData(), robot.frame_id(robot.torso)
    out = np.empty((len(qs), 3))
    for k, q in enumerate(qs):
        pin.framesForwardKinematics(robot.model, data, q)
        out[k] = data.oMf[fid].translation
    return out


def _pose7(poses: np.ndarray) -> np.ndarray:
    """(N, B, 4, 4) homogeneous placements -> (N, B, 7) position + quaternion (x, y, z, w)."""
    out = np.empty(poses.shape[:2] + (7,))
    for idx in np.ndindex(*poses.shape[:2]):
        out[idx][:3] = poses[idx][:3, 3]
        out[idx][3:] = pin.Quaternion(poses[idx][:3, :3]).coeffs()
    return out


def _mesh_payload(vertices: np.ndarray, triangles: np.ndarray) -> dict:
    """Vertices quantized to 16 bits over their bounding box; 16- or 32-bit indices."""
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    step = np.maximum(hi - lo, 1e-9) / 65535
    quantized = np.round((vertices - lo) / step).astype("<u2")
    wide = len(vertices) > 65535
    return {"offset": _floats(lo), "step": _floats(step), "positions": _b64(quantized, "<u2"),
            "indices": _b64(triangles, "<u4" if wide else "<u2"), "wide": wide}


def _floats(x: np.ndarray) -> list[float]:
    return [float(v) for v in np.asarray(x, dtype=np.float64).ravel()]


def _b64(x: np.ndarray, dtype: str = "<f4") -> str:
    return base64.b64encode(np.ascontiguousarray(x, dtype=dtype).tobytes()).decode("ascii")


def _info(run: RunLog) -> list[str]:
    """Lines of the heads-up display."""
    s = run.summary
    lines = [f"simulated {run.t[-1] - run.t[0]:.2f} s"]
    if isinstance(s.get("fell"), bool):
        lines.append("the robot FELL" if s["fell"] else "the robot stayed up")
    if s.get("push"):
        p = s["push"]
        lines.append(f"push {p['force_n']:g} N from {p['angle_deg']:g}° at t = {p['time_s']:g} s "
                     f"for {p['duration_s']:g} s")
    return lines


def _page(title: str, payload: dict) -> str:
    parts = {"TITLE": html.escape(title), "SCRIPT": _VIEWER_JS,
             "DATA": json.dumps(payload, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")}
    return re.sub(r"%(TITLE|DATA|SCRIPT)%", lambda m: parts[m.group(1)], _TEMPLATE)


_TEMPLATE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>%TITLE% — jismpc replay</title>
<style>
html, body { margin: 0; height: 100%; overflow: hidden; background: #eef0f3;
  font: 13px/1.35 system-ui, -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; color: #1d2330; }
canvas#view { position: absolute; inset: 0; width: 100%; height: 100%; display: block; touch-action: none; }
#hud { position: absolute; top: 10px; left: 10px; padding: 8px 11px; border-radius: 8px;
  background: rgba(255, 255, 255, 0.82); box-shadow: 0 1px 4px rgba(0, 0, 0, 0.15); max-width: 46em; }
#hud h1 { font-size: 14px; margin: 0 0 3px; }
#hud .fell { color: #c62828; font-weight: 600; }
#legend span { display: inline-block; margin-right: 10px; white-space: nowrap; }
#legend i { display: inline-block; width: 14px; height: 4px; margin-right: 4px; vertical-align: middle; }
#bar { position: absolute; left: 10px; right: 10px; bottom: 10px; display: flex; gap: 10px; align-items: center;
  padding: 7px 11px; border-radius: 8px; background: rgba(255, 255, 255, 0.86);
  box-shadow: 0 1px 4px rgba(0, 0, 0, 0.15); }
#bar input[type=range] { flex: 1; }
#bar button { min-width: 5.5em; }
#bar label { white-space: nowrap; }
#clock { font-variant-numeric: tabular-nums; min-width: 10em; }
#help { color: #5a6272; font-size: 12px; }
#error { position: absolute; top: 40%; width: 100%; text-align: center; font-size: 16px; display: none; }
</style>
</head>
<body>
<canvas id="view"></canvas>
<div id="hud"><h1>%TITLE%</h1><div id="info"></div>
<div id="legend"><span><i style="background:#f28e2b"></i>CoM</span><span><i style="background:#7b3fb3"></i>ZMP</span>
<span><i style="background:#2ca25f"></i>ZMP box</span><span><i style="background:#2a6fdb"></i>left step</span>
<span><i style="background:#e0457b"></i>right step</span><span><i style="background:#d62728"></i>push</span></div></div>
<div id="bar"><button id="play" type="button">Pause</button>
<input id="slider" type="range" min="0" value="0" step="1" aria-label="time">
<span id="clock"></span>
<select id="speed" aria-label="playback speed"><option value="0.25">0.25×</option><option value="0.5">0.5×</option>
<option value="1" selected>1×</option><option value="2">2×</option></select>
<label><input id="follow" type="checkbox" checked> follow</label>
<span id="help">drag: orbit · shift/right-drag: pan · wheel: zoom · space: play/pause · ←/→: step</span></div>
<div id="error">This replay needs WebGL2, which this browser does not provide.</div>
<script type="application/json" id="replay-data">%DATA%</script>
<script>
%SCRIPT%
</script>
</body>
</html>
"""

_VIEWER_JS = r""""use strict";
const D = JSON.parse(document.getElementById("replay-data").textContent);
const F = D.times.length, B = D.bodies;

function buffer(b64) {
  const s = atob(b64), u = new Uint8Array(s.length);
  for (let i = 0; i < s.length; i++) u[i] = s.charCodeAt(i);
  return u.buffer;
}
const f32 = (b64) => new Float32Array(buffer(b64));
const POSES = f32(D.poses), COM = f32(D.com), ZMP = f32(D.zmp), BOX = f32(D.zmp_box);
const PUSH = f32(D.push), PUSH_AT = f32(D.push_point);

// ---- 4x4 column-major matrices
function mul(a, b) {
  const o = new Float32Array(16);
  for (let c = 0; c < 4; c++) for (let r = 0; r < 4; r++) {
    let s = 0; for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k]; o[c * 4 + r] = s;
  }
  return o;
}
function perspective(fovy, aspect, near, far) {
  const f = 1 / Math.tan(fovy / 2), o = new Float32Array(16);
  o[0] = f / aspect; o[5] = f; o[10] = (far + near) / (near - far); o[11] = -1; o[14] = 2 * far * near / (near - far);
  return o;
}
function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
function normalize(a) { const n = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / n, a[1] / n, a[2] / n]; }
function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
function lookAt(eye, target, up) {
  const z = normalize(sub(eye, target)), x = normalize(cross(up, z)), y = cross(z, x);
  return new Float32Array([x[0], y[0], z[0], 0, x[1], y[1], z[1], 0, x[2], y[2], z[2], 0,
    -dot(x, eye), -dot(y, eye), -dot(z, eye), 1]);
}
function poseMatrix(p, i) {  // position + quaternion (x, y, z, w) at p[i..i+7]
  const [tx, ty, tz, x, y, z, w] = p.subarray(i, i + 7);
  return new Float32Array([1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w), 0,
    2 * (x * y - z * w), 1 - 2 * (x * x + z * z), 2 * (y * z + x * w), 0,
    2 * (x * z + y * w), 2 * (y * z - x * w), 1 - 2 * (x * x + y * y), 0, tx, ty, tz, 1]);
}
function frameOfAxis(origin, axis, length, radius) {  // maps the unit +z arrow onto origin + length * axis
  const z = normalize(axis), h = Math.abs(z[2]) < 0.9 ? [0, 0, 1] : [1, 0, 0];
  const x = normalize(cross(h, z)), y = cross(z, x);
  return new Float32Array([x[0] * radius, x[1] * radius, x[2] * radius, 0, y[0] * radius, y[1] * radius,
    y[2] * radius, 0, z[0] * length, z[1] * length, z[2] * length, 0, origin[0], origin[1], origin[2], 1]);
}
const IDENTITY = new Float32Array([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]);

// ---- WebGL2 setup
const canvas = document.getElementById("view");
const gl = canvas.getContext("webgl2", { alpha: false, antialias: true, stencil: true });
if (!gl) { document.getElementById("error").style.display = "block"; throw new Error("WebGL2 unavailable"); }

function program(vs, fs) {
  const p = gl.createProgram();
  for (const [type, src] of [[gl.VERTEX_SHADER, vs], [gl.FRAGMENT_SHADER, fs]]) {
    const s = gl.createShader(type);
    gl.shaderSource(s, "#version 300 es\nprecision highp float;\n" + src); gl.compileShader(s);
    if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
    gl.attachShader(p, s);
  }
  gl.bindAttribLocation(p, 0, "a_pos"); gl.linkProgram(p);
  if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
  const u = {};
  for (let i = 0; i < gl.getProgramParameter(p, gl.ACTIVE_UNIFORMS); i++) {
    const name = gl.getActiveUniform(p, i).name; u[name] = gl.getUniformLocation(p, name);
  }
  return { p, u };
}
const VS = `in vec3 a_pos; uniform mat4 u_proj, u_view, u_model; uniform float u_size;
out vec3 v_eye; out vec3 v_world;
void main() { vec4 w = u_model * vec4(a_pos, 1.0); vec4 e = u_view * w; v_world = w.xyz; v_eye = e.xyz;
  gl_Position = u_proj * e; gl_PointSize = u_size; }`;
const SHADED = program(VS, `in vec3 v_eye; in vec3 v_world; uniform vec3 u_color, u_light; out vec4 o;
void main() { vec3 n = normalize(cross(dFdx(v_eye), dFdy(v_eye))); vec3 v = normalize(-v_eye);
  float key = max(dot(n, u_light), 0.0), fill = max(dot(n, v), 0.0);
  float spec = pow(max(dot(n, normalize(u_light + v)), 0.0), 48.0);
  o = vec4(u_color * (0.30 + 0.55 * key + 0.25 * fill) + 0.10 * spec, 1.0); }`);
const FLAT = program(VS, `in vec3 v_eye; in vec3 v_world; uniform vec4 u_rgba; uniform bool u_round; out vec4 o;
void main() { if (u_round && length(gl_PointCoord - 0.5) > 0.5) discard; o = u_rgba; }`);
const GROUND = program(VS, `in vec3 v_eye; in vec3 v_world; uniform vec3 u_center, u_sky; out vec4 o;
void main() { vec2 c = floor(v_world.xy / 0.5); float k = mod(c.x + c.y, 2.0);
  vec3 col = mix(vec3(0.87, 0.89, 0.92), vec3(0.80, 0.83, 0.88), k);
  vec2 g = abs(fract(v_world.xy / 0.1 + 0.5) - 0.5) / fwidth(v_world.xy / 0.1);
  col *= mix(0.94, 1.0, clamp(min(g.x, g.y), 0.0, 1.0));
  o = vec4(mix(col, u_sky, smoothstep(6.0, 18.0, length(v_world.xy - u_center.xy))), 1.0); }`);

function vao(positions, indices) {
  const a = gl.createVertexArray(); gl.bindVertexArray(a);
  const vb = gl.createBuffer(); gl.bindBuffer(gl.ARRAY_BUFFER, vb); gl.bufferData(gl.ARRAY_BUFFER, positions, gl.STATIC_DRAW);
  gl.enableVertexAttribArray(0); gl.vertexAttribPointer(0, 3, gl.FLOAT, false, 0, 0);
  let count = positions.length / 3, type = null;
  if (indices) {
    const ib = gl.createBuffer(); gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, ib);
    gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, indices, gl.STATIC_DRAW);
    count = indices.length; type = indices instanceof Uint32Array ? gl.UNSIGNED_INT : gl.UNSIGNED_SHORT;
  }
  gl.bindVertexArray(null);
  return { a, vb, count, type };
}
function draw(obj, mode, count) {
  gl.bindVertexArray(obj.a);
  if (obj.type) gl.drawElements(mode, count ?? obj.count, obj.type, 0); else gl.drawArrays(mode, 0, count ?? obj.count);
}

const MESHES = D.meshes.map((m) => {
  const q = new Uint16Array(buffer(m.positions)), p = new Float32Array(q.length);
  for (let i = 0; i < q.length; i++) p[i] = m.offset[i % 3] + m.step[i % 3] * q[i];
  return vao(p, m.wide ? new Uint32Array(buffer(m.indices)) : new Uint16Array(buffer(m.indices)));
});

// ---- static and per-frame overlay geometry
function quad(x0, y0, x1, y1, z) { return [x0, y0, z, x1, y0, z, x1, y1, z, x0, y0, z, x1, y1, z, x0, y1, z]; }
const GROUND_QUAD = vao(new Float32Array(quad(-50, -50, 50, 50, 0)));
function footCorners(s) {
  const [x, y, yaw] = s, c = Math.cos(yaw), n = Math.sin(yaw), L = D.sole[0] / 2, W = D.sole[1] / 2;
  return [[L, W], [-L, W], [-L, -W], [L, -W]].map(([a, b]) => [x + c * a - n * b, y + n * a + c * b, 0.002]);
}
const STEPS = { left: [], right: [] };
for (const s of D.footsteps) {
  const k = footCorners(s);
  STEPS[s[3]].push({ fill: vao(new Float32Array([...k[0], ...k[1], ...k[2], ...k[0], ...k[2], ...k[3]])),
    line: vao(new Float32Array(k.flat())) });
}
function ribbon(points, stride, z, half, vertical) {  // strip through points[k*stride..] (z = const if given),
  // widened horizontally, or vertically if `vertical`; segments touching NaN stay empty
  const out = new Float32Array(Math.max(F - 1, 0) * 18);
  for (let k = 0; k + 1 < F; k++) {
    const a = [points[k * stride], points[k * stride + 1]], b = [points[(k + 1) * stride], points[(k + 1) * stride + 1]];
    const za = z ?? points[k * stride + 2], zb = z ?? points[(k + 1) * stride + 2];
    const dx = b[0] - a[0], dy = b[1] - a[1], len = Math.hypot(dx, dy);
    if (!(len > 0) || ![...a, ...b, za, zb].every(Number.isFinite)) continue;
    const px = vertical ? 0 : -dy / len * half, py = vertical ? 0 : dx / len * half, pz = vertical ? half : 0;
    out.set([a[0] + px, a[1] + py, za + pz, a[0] - px, a[1] - py, za - pz, b[0] + px, b[1] + py, zb + pz,
      b[0] + px, b[1] + py, zb + pz, a[0] - px, a[1] - py, za - pz, b[0] - px, b[1] - py, zb - pz], k * 18);
  }
  return vao(out);
}
const COM_TRACE = [ribbon(COM, 3, null, 0.006, false), ribbon(COM, 3, null, 0.006, true)];
const COM_SHADOW = ribbon(COM, 3, 0.003, 0.004, false);
const ZMP_TRACE = ribbon(ZMP, 2, 0.004, 0.005);
const DYNAMIC = vao(new Float32Array(18));  // rewritten each frame: box fill, markers
function setDynamic(values) {
  gl.bindBuffer(gl.ARRAY_BUFFER, DYNAMIC.vb); gl.bufferData(gl.ARRAY_BUFFER, new Float32Array(values), gl.DYNAMIC_DRAW);
}
function arrowMesh(n) {  // unit arrow along +z: shaft radius 1 to z = 0.75, head radius 2.6 to z = 1
  const p = [], idx = [];
  for (const [r0, z0, r1, z1] of [[1, 0, 1, 0.75], [2.6, 0.75, 0, 1], [0, 0, 1, 0], [0, 0.75, 2.6, 0.75]]) {
    const base = p.length / 3;
    for (let i = 0; i <= n; i++) {
      const a = 2 * Math.PI * i / n; p.push(r0 * Math.cos(a), r0 * Math.sin(a), z0, r1 * Math.cos(a), r1 * Math.sin(a), z1);
    }
    for (let i = 0; i < n; i++) { const j = base + 2 * i; idx.push(j, j + 2, j + 1, j + 1, j + 2, j + 3); }
  }
  return vao(new Float32Array(p), new Uint16Array(idx));
}
const ARROW = arrowMesh(24);

// ---- camera and state
const state = { frame: 0, time: D.times[0], playing: true, speed: 1, follow: true,
  az: -1.15, el: 0.28, dist: 2.2 * D.height, target: [0, 0, 0], pan: [0, 0, 0], dirty: true };
const LIGHT = normalize([-0.45, -0.55, 0.9]), SKY = [0.933, 0.941, 0.953];
function basePosition(k) { const i = (k * B) * 7; return [POSES[i], POSES[i + 1], POSES[i + 2]]; }
function eyeAndTarget() {
  const base = basePosition(state.frame);
  const t = state.follow ? [base[0] + state.pan[0], base[1] + state.pan[1], 0.45 * D.height + state.pan[2]]
    : state.target;
  state.target = t;
  const c = Math.cos(state.el);
  return [[t[0] + state.dist * c * Math.cos(state.az), t[1] + state.dist * c * Math.sin(state.az),
    t[2] + state.dist * Math.sin(state.el)], t];
}

function render() {
  const dpr = window.devicePixelRatio || 1, w = Math.round(canvas.clientWidth * dpr), h = Math.round(canvas.clientHeight * dpr);
  if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
  gl.viewport(0, 0, w, h);
  gl.clearColor(SKY[0], SKY[1], SKY[2], 1); gl.clearStencil(0);
  gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT | gl.STENCIL_BUFFER_BIT);
  gl.enable(gl.DEPTH_TEST); gl.depthFunc(gl.LEQUAL);
  const [eye, target] = eyeAndTarget(), view = lookAt(eye, target, [0, 0, 1]);
  const proj = perspective(0.7, w / Math.max(h, 1), 0.03, 120), k = state.frame;
  for (const P of [SHADED, FLAT, GROUND]) {
    gl.useProgram(P.p); gl.uniformMatrix4fv(P.u.u_proj, false, proj); gl.uniformMatrix4fv(P.u.u_view, false, view);
    gl.uniformMatrix4fv(P.u.u_model, false, IDENTITY);
  }
  gl.useProgram(GROUND.p); gl.uniform3fv(GROUND.u.u_center, target); gl.uniform3fv(GROUND.u.u_sky, SKY);
  draw(GROUND_QUAD, gl.TRIANGLES);

  gl.useProgram(FLAT.p); gl.uniform1i(FLAT.u.u_round, 0); gl.uniform1f(FLAT.u.u_size, 1);
  gl.enable(gl.BLEND); gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA); gl.depthMask(false);
  const rgba = (r, g, b, a) => gl.uniform4f(FLAT.u.u_rgba, r, g, b, a);
  for (const [side, c] of [["left", [0.16, 0.44, 0.86]], ["right", [0.88, 0.27, 0.48]]]) {
    for (const s of STEPS[side]) { rgba(...c, 0.28); draw(s.fill, gl.TRIANGLES); rgba(...c, 0.9); draw(s.line, gl.LINE_LOOP); }
  }
  const bx = BOX.subarray(4 * k, 4 * k + 4);
  if (bx.every(Number.isFinite)) {
    setDynamic(quad(bx[0], bx[2], bx[1], bx[3], 0.005)); rgba(0.17, 0.64, 0.37, 0.35); draw(DYNAMIC, gl.TRIANGLES);
    setDynamic([bx[0], bx[2], 0.005, bx[1], bx[2], 0.005, bx[1], bx[3], 0.005, bx[0], bx[3], 0.005]);
    rgba(0.10, 0.50, 0.28, 1); draw(DYNAMIC, gl.LINE_LOOP, 4);
  }
  rgba(0.95, 0.56, 0.17, 0.45); draw(COM_SHADOW, gl.TRIANGLES, 6 * k);
  rgba(0.48, 0.25, 0.70, 0.95); draw(ZMP_TRACE, gl.TRIANGLES, 6 * k);

  // planar shadow of the robot along the light, each pixel darkened once (stencil)
  const S = new Float32Array([1, 0, 0, 0, 0, 1, 0, 0, -LIGHT[0] / LIGHT[2], -LIGHT[1] / LIGHT[2], 0, 0, 0, 0, 0.001, 1]);
  gl.enable(gl.STENCIL_TEST); gl.stencilFunc(gl.EQUAL, 0, 0xff); gl.stencilOp(gl.KEEP, gl.KEEP, gl.INCR);
  rgba(0.1, 0.12, 0.18, 0.22);
  for (const v of D.visuals) {
    gl.uniformMatrix4fv(FLAT.u.u_model, false, mul(S, mul(poseMatrix(POSES, (k * B + v.body) * 7), v.m)));
    draw(MESHES[v.mesh], gl.TRIANGLES);
  }
  gl.disable(gl.STENCIL_TEST); gl.depthMask(true); gl.disable(gl.BLEND);

  gl.useProgram(SHADED.p);
  const l = [view[0] * LIGHT[0] + view[4] * LIGHT[1] + view[8] * LIGHT[2],
    view[1] * LIGHT[0] + view[5] * LIGHT[1] + view[9] * LIGHT[2], view[2] * LIGHT[0] + view[6] * LIGHT[1] + view[10] * LIGHT[2]];
  gl.uniform3fv(SHADED.u.u_light, l);
  for (const v of D.visuals) {
    gl.uniformMatrix4fv(SHADED.u.u_model, false, mul(poseMatrix(POSES, (k * B + v.body) * 7), v.m));
    gl.uniform3fv(SHADED.u.u_color, v.color); draw(MESHES[v.mesh], gl.TRIANGLES);
  }
  const f = PUSH.subarray(3 * k, 3 * k + 3), fn = Math.hypot(f[0], f[1], f[2]);
  if (fn > 0) {
    const d = normalize(Array.from(f)), len = fn * D.push_scale, at = PUSH_AT.subarray(3 * k, 3 * k + 3);
    const tail = [0, 1, 2].map((i) => at[i] - d[i] * (0.1 * D.height + len));
    gl.uniformMatrix4fv(SHADED.u.u_model, false, frameOfAxis(tail, d, len, 0.012));
    gl.uniform3fv(SHADED.u.u_color, [0.84, 0.15, 0.16]); draw(ARROW, gl.TRIANGLES);
  }

  gl.useProgram(FLAT.p); gl.uniformMatrix4fv(FLAT.u.u_model, false, IDENTITY);
  gl.enable(gl.BLEND); rgba(0.95, 0.56, 0.17, 0.9); for (const r of COM_TRACE) draw(r, gl.TRIANGLES, 6 * k);
  gl.disable(gl.DEPTH_TEST); gl.uniform1i(FLAT.u.u_round, 1); gl.uniform1f(FLAT.u.u_size, 11 * dpr);
  const com = COM.subarray(3 * k, 3 * k + 3), zmp = ZMP.subarray(2 * k, 2 * k + 2);
  setDynamic([com[0], com[1], com[2]]); rgba(0.95, 0.56, 0.17, 1); draw(DYNAMIC, gl.POINTS, 1);
  if (Number.isFinite(zmp[0]) && Number.isFinite(zmp[1])) {
    setDynamic([zmp[0], zmp[1], 0.006]); rgba(0.48, 0.25, 0.70, 1); draw(DYNAMIC, gl.POINTS, 1);
  }
  gl.disable(gl.BLEND);
}
for (const v of D.visuals) v.m = new Float32Array(v.matrix);

// ---- playback and interaction
const slider = document.getElementById("slider"), clock = document.getElementById("clock");
const playButton = document.getElementById("play");
slider.max = String(F - 1);
for (const line of D.info) {
  const div = document.createElement("div"); div.textContent = line;
  if (/FELL/.test(line)) div.className = "fell";
  document.getElementById("info").appendChild(div);
}
function frameAt(t) {
  let lo = 0, hi = F - 1;
  while (lo < hi) { const mid = (lo + hi + 1) >> 1; if (D.times[mid] <= t) lo = mid; else hi = mid - 1; }
  return lo;
}
function show(k) {
  state.frame = Math.max(0, Math.min(F - 1, k)); slider.value = String(state.frame);
  clock.textContent = `t = ${D.times[state.frame].toFixed(2)} / ${D.times[F - 1].toFixed(2)} s`; state.dirty = true;
}
function setPlaying(p) { state.playing = p; playButton.textContent = p ? "Pause" : "Play"; }
playButton.onclick = () => {
  if (!state.playing && state.frame === F - 1) state.time = D.times[0];
  setPlaying(!state.playing); playButton.blur();
};
slider.oninput = () => { setPlaying(false); show(Number(slider.value)); state.time = D.times[state.frame]; };
document.getElementById("speed").onchange = (e) => { state.speed = Number(e.target.value); };
document.getElementById("follow").onchange = (e) => {
  state.follow = e.target.checked; state.pan = [0, 0, 0]; state.dirty = true;
};
window.addEventListener("keydown", (e) => {
  if (e.target.closest("input, select, button")) return;  // the focused control handles its own keys
  if (e.key === " ") { playButton.onclick(); e.preventDefault(); }
  if (e.key === "ArrowRight" || e.key === "ArrowLeft") {
    setPlaying(false); show(state.frame + (e.key === "ArrowRight" ? 1 : -1)); state.time = D.times[state.frame];
  }
});
let drag = null;
canvas.addEventListener("contextmenu", (e) => e.preventDefault());
canvas.addEventListener("pointerdown", (e) => {
  drag = { x: e.clientX, y: e.clientY, pan: e.shiftKey || e.button === 2 }; canvas.setPointerCapture(e.pointerId);
});
canvas.addEventListener("pointerup", () => { drag = null; });
canvas.addEventListener("pointermove", (e) => {
  if (!drag) return;
  const dx = e.clientX - drag.x, dy = e.clientY - drag.y; drag.x = e.clientX; drag.y = e.clientY;
  if (drag.pan) {
    const s = state.dist / canvas.clientHeight, ca = Math.cos(state.az), sa = Math.sin(state.az);
    const move = [(sa * dx) * s, (-ca * dx) * s, dy * s];
    for (const key of ["pan", "target"]) state[key] = state[key].map((v, i) => v + move[i]);
  } else {
    state.az -= dx * 0.008; state.el = Math.max(-0.1, Math.min(1.5, state.el + dy * 0.008));
  }
  state.dirty = true;
});
canvas.addEventListener("wheel", (e) => {
  state.dist = Math.max(0.3, Math.min(40, state.dist * Math.exp(e.deltaY * 0.001))); state.dirty = true; e.preventDefault();
}, { passive: false });
window.addEventListener("resize", () => { state.dirty = true; });

let last = null;
function tick(now) {
  if (last !== null && state.playing) {
    state.time += (now - last) / 1000 * state.speed;
    if (state.time > D.times[F - 1]) { state.time = D.times[F - 1]; setPlaying(false); }
    if (frameAt(state.time) !== state.frame || state.dirty) show(frameAt(state.time));
  }
  last = now;
  if (state.dirty) { state.dirty = false; render(); }
  requestAnimationFrame(tick);
}
const start = /^#t=([0-9.]+)$/.exec(window.location.hash);  // replay.html#t=3.2 opens paused at 3.2 s
if (start) { setPlaying(false); state.time = Number(start[1]); }
show(frameAt(state.time));
requestAnimationFrame(tick);
"""
