"""An offline 3-D replay of a logged run on meshcat: one HTML file holding meshcat's viewer (three.js
inlined), the robot's meshes (Pinocchio's MeshcatVisualizer) and a recorded animation with meshcat's own
time slider (Animations > default > time, in seconds of the run), plus the ground, the planned
footprints, the moving ZMP box, the CoM and ZMP traces and the push arrow.

`replay.html#t=2.5` opens paused at 2.5 s of the run."""

from __future__ import annotations

import html
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from jismpc.app.render import RunLog, frame_rows, load_run
from jismpc.app.runs import write_text
from jismpc.app.viewer import (
    add_ground,
    geometry_placements,
    import_meshcat,
    meshcat_server,
    robot_visualizer,
    set_camera,
)
from jismpc.errors import ConfigError
from jismpc.files import TURNED_BOX_COLUMNS

FOOT_COLORS = {"left": 0x2A6FDB, "right": 0xE0457B}
COM_COLOR, ZMP_COLOR, BOX_COLOR, PUSH_COLOR = 0xF28E2B, 0x7B3FB3, 0x2CA25F, 0xD62728
PUSH_GAP = 0.1  # m between the arrow's tip and the torso frame (about the torso's surface)


@dataclass(frozen=True)
class ReplayStyle:
    """Frame rate of the recorded animation, how finely the meshes are kept, the push arrow's scale and
    whether the camera follows the robot."""

    fps: float = 25.0
    cell: float | None = 0.006  # mesh simplification grid (m); None: the URDF's meshes as they are (G1: 20 MB)
    push_scale: float = 0.004  # push arrow length per newton (m/N)
    follow: bool = True  # the camera's orbit target moves with the CoM

    def __post_init__(self):
        if not (1 <= self.fps <= 100):
            raise ConfigError(f"ReplayStyle.fps must be in [1, 100], got {self.fps!r}")
        if self.cell is not None and not (0 < self.cell <= 0.05):
            raise ConfigError(f"ReplayStyle.cell must be None or in (0, 0.05] m, got {self.cell!r}")
        if not self.push_scale > 0:
            raise ConfigError(f"ReplayStyle.push_scale must be > 0, got {self.push_scale!r}")
        if not isinstance(self.follow, bool):
            raise ConfigError(f"ReplayStyle.follow must be a bool, got {self.follow!r}")


def write_replay(run_dir: str | Path, style: ReplayStyle = ReplayStyle()) -> Path:
    """Write `run_dir/replay.html`, the run animated at style.fps, openable offline in any browser."""
    run = load_run(run_dir)
    rows = frame_rows(run.t, style.fps)
    with meshcat_server() as vis:
        page = _scene(vis, run, rows, style)
    out = run.path / "replay.html"
    write_text(out, _with_hud(page, run))  # a new file renamed onto the name: never through a link
    return out


def _scene(vis, run: RunLog, rows: np.ndarray, style: ReplayStyle) -> str:
    """Fill meshcat's scene with the run and return its static page."""
    meshcat = import_meshcat()[0]
    mg = meshcat.geometry
    c = run.columns
    qs = run.configurations(rows)
    viz = robot_visualizer(vis, run.robot, style.cell)
    viz.display(qs[0])
    com = np.stack([c["com_x"], c["com_y"], c["com_z"]], axis=1)[rows]
    zmp = np.stack([c["zmp_x"], c["zmp_y"], np.full(len(c["t"]), 0.004)], axis=1)[rows]
    steps = run.summary["footsteps_planned"]
    xy = np.array([s[:2] for s in steps] + [com[0, :2], com[-1, :2]], dtype=float)
    add_ground(vis, (xy.min(axis=0) + xy.max(axis=0)) / 2, reach=float(np.ptp(xy, axis=0).max()) / 2 + 3.0)
    _footprints(vis, mg, steps, run.robot.sole_length, run.robot.sole_width)
    _trace(vis["run/com_trace"], mg, com, COM_COLOR)
    _trace(vis["run/zmp_trace"], mg, zmp, ZMP_COLOR)
    vis["run/com"].set_object(mg.Sphere(0.018), mg.MeshLambertMaterial(color=COM_COLOR))
    vis["run/zmp"].set_object(mg.Sphere(0.013), mg.MeshLambertMaterial(color=ZMP_COLOR))
    box = mg.MeshLambertMaterial(color=BOX_COLOR, opacity=0.45)
    vis["run/zmp_box"].set_object(mg.Box([1.0, 1.0, 0.004]), box)

    animation = meshcat.animation.Animation(default_framerate=style.fps)
    at = [animation.at_frame(vis, float(t) * style.fps) for t in run.t[rows]]  # keyed at the run's times
    _record_robot(at, viz, qs)
    _record_markers(at, run, rows, com, zmp)
    if run.summary.get("push"):
        _arrow(vis["run/push"], mg)
        _record_push(at, run, rows, qs, style)
    height = float(np.nanmean(com[:, 2]))
    set_camera(vis, np.array([1.3, -2.4, 0.35]) * max(height, 0.3) / 0.65)
    if style.follow:
        _record_camera(at, com, height)
    else:
        vis["/Cameras/default"].set_transform(_translation([*com[0, :2], height]))
    vis.set_animation(animation, play=True, repetitions=1)
    return vis.static_html()


def _translation(p) -> np.ndarray:
    return pin.SE3(np.eye(3), np.asarray(p, dtype=float)).homogeneous


def _footprints(vis, mg, steps: list, length: float, width: float) -> None:
    """Each planned footprint: a thin box of the sole's size, turned by its yaw."""
    for k, (x, y, yaw, side) in enumerate(steps):
        node = vis[f"run/footsteps/{k}_{side}"]
        node.set_object(mg.Box([length, width, 0.003]), mg.MeshLambertMaterial(color=FOOT_COLORS[side], opacity=0.5))
        node.set_transform(pin.SE3(pin.rpy.rpyToMatrix(0, 0, yaw), np.array([x, y, 0.0015])).homogeneous)


def _trace(node, mg, points: np.ndarray, color: int) -> None:
    """The path through `points` (N, 3) as line segments, with a gap wherever a point is not finite
    (the ZMP in flight)."""
    ok = np.all(np.isfinite(points), axis=1)
    keep = ok[:-1] & ok[1:]
    pairs = np.stack([points[:-1][keep], points[1:][keep]], axis=1).reshape(-1, 3)
    if len(pairs):
        node.set_object(
            mg.LineSegments(
                mg.PointsGeometry(pairs.T.astype(np.float32)), mg.LineBasicMaterial(color=color, linewidth=2)
            )
        )


def _arrow(node, mg) -> None:
    """A unit arrow along +y (three.js cylinders' axis) from its tail at the origin to its tip at y = 1."""
    material = mg.MeshLambertMaterial(color=PUSH_COLOR)
    node["shaft"].set_object(mg.Cylinder(0.78, 0.022), material)
    node["shaft"].set_transform(_translation([0, 0.39, 0]))
    node["head"].set_object(mg.Cylinder(0.22, radiusTop=0.0, radiusBottom=0.06), material)
    node["head"].set_transform(_translation([0, 0.89, 0]))


def _record_robot(at: list, viz, qs: np.ndarray) -> None:
    """Each visual's world pose in each frame (position and quaternion tracks; a constant scale track for
    a scaled mesh, so that three.js composes T R S as Pinocchio does)."""
    names, poses, scales = geometry_placements(viz, qs)
    for k, frame in enumerate(poses):
        for name, M, scale in zip(names, frame, scales):
            node = at[k][name]
            node.set_property("position", "vector3", [float(v) for v in M[:3, 3]])
            node.set_property("quaternion", "quaternion", _quaternion(M[:3, :3]))
            if k in (0, len(poses) - 1) and not np.allclose(scale, 1):
                node.set_property("scale", "vector3", [float(v) for v in scale])


def _quaternion(R: np.ndarray) -> list[float]:
    return [float(v) for v in pin.Quaternion(R).normalized().coeffs()]  # x, y, z, w: three.js's order


def _record_markers(at: list, run: RunLog, rows: np.ndarray, com: np.ndarray, zmp: np.ndarray) -> None:
    """The CoM and ZMP dots and the ZMP box (turned with the feet where the log has it, else world-aligned),
    hidden in the frames where they are not defined."""
    c = run.columns
    box = np.stack([c["zmp_min_x"], c["zmp_max_x"], c["zmp_min_y"], c["zmp_max_y"]], axis=1)[rows]
    turned = all(k in c for k in TURNED_BOX_COLUMNS)
    if turned:
        yaw, size = c["zmp_box_yaw"][rows], np.stack([c["zmp_box_length"], c["zmp_box_width"]], axis=1)[rows]
    for k, frame in enumerate(at):
        frame["run/com"].set_property("position", "vector3", [float(v) for v in com[k]])
        seen = bool(np.all(np.isfinite(zmp[k])))
        frame["run/zmp"].set_property("visible", "boolean", seen)
        if seen:
            frame["run/zmp"].set_property("position", "vector3", [float(v) for v in zmp[k]])
        x0, x1, y0, y1 = box[k]
        seen = bool(np.all(np.isfinite(box[k])) and x1 > x0 and y1 > y0)
        frame["run/zmp_box"].set_property("visible", "boolean", seen)
        if seen:
            frame["run/zmp_box"].set_property("position", "vector3", [float(x0 + x1) / 2, float(y0 + y1) / 2, 0.002])
            if turned and np.all(np.isfinite(size[k])) and np.isfinite(yaw[k]):
                frame["run/zmp_box"].set_property(
                    "quaternion", "quaternion", _quaternion(pin.rpy.rpyToMatrix(0, 0, yaw[k]))
                )
                frame["run/zmp_box"].set_property("scale", "vector3", [float(size[k][0]), float(size[k][1]), 1.0])
            else:
                frame["run/zmp_box"].set_property("scale", "vector3", [float(x1 - x0), float(y1 - y0), 1.0])


def _strongest_push_rows(run: RunLog, rows: np.ndarray) -> np.ndarray:
    """For each frame, the log row of largest push force among the rows nearest to that frame,
    so that a push shorter than a frame still shows."""
    c = run.columns
    force = np.linalg.norm(np.stack([c["push_fx"], c["push_fy"], c["push_fz"]], axis=1), axis=1)
    owner = np.searchsorted((run.t[rows[:-1]] + run.t[rows[1:]]) / 2, run.t)
    bounds = np.searchsorted(owner, np.arange(len(rows) + 1))
    return np.array([b + int(np.argmax(force[b:e])) for b, e in zip(bounds[:-1], bounds[1:])])


def push_forces(run: RunLog, rows: np.ndarray) -> np.ndarray:
    """The push force (N, 3) each frame shows."""
    c = run.columns
    return np.stack([c["push_fx"], c["push_fy"], c["push_fz"]], axis=1)[_strongest_push_rows(run, rows)]


def _record_push(at: list, run: RunLog, rows: np.ndarray, qs: np.ndarray, style: ReplayStyle) -> None:
    """The arrow into the torso frame, along the force, its length push_scale per newton; hidden when
    no force acts."""
    robot = run.robot
    data, fid = robot.model.createData(), robot.frame_id(robot.torso)
    for frame, q, f in zip(at, qs, push_forces(run, rows)):
        arrow = frame["run/push"]
        magnitude = float(np.linalg.norm(f))
        arrow.set_property("visible", "boolean", magnitude > 0)
        if magnitude == 0:
            continue
        pin.framesForwardKinematics(robot.model, data, q)
        d = f / magnitude
        length = magnitude * style.push_scale
        tail = data.oMf[fid].translation - d * (PUSH_GAP + length)
        arrow.set_property("position", "vector3", [float(v) for v in tail])
        arrow.set_property(
            "quaternion",
            "quaternion",
            _quaternion(pin.Quaternion.FromTwoVectors(np.array([0.0, 1.0, 0.0]), d).toRotationMatrix()),
        )
        arrow.set_property("scale", "vector3", [length] * 3)


def _record_camera(at: list, com: np.ndarray, height: float) -> None:
    """The orbit target (and so the camera) on the CoM's ground track at the mean CoM height."""
    for frame, p in zip(at, com):
        if np.all(np.isfinite(p[:2])):
            frame["/Cameras/default"].set_property("position", "vector3", [float(p[0]), float(p[1]), height])


def _with_hud(page: str, run: RunLog) -> str:
    """meshcat's page with a title, a heads-up box (run, outcome, legend), `#t=` seeking, and errors shown
    (and kept in <html data-errors> for the tests)."""
    marker = "<body>"
    if page.count("</body>") != 1 or marker not in page:
        raise ConfigError("meshcat's static page has an unexpected layout (no single <body>...</body>)")
    lines = "".join(f"<div>{html.escape(x)}</div>" for x in _info(run))
    hud = _HUD.replace("%TITLE%", html.escape(run.title())).replace("%INFO%", lines)
    page = page.replace("<title>MeshCat</title>", f"<title>{html.escape(run.title())} — jismpc replay</title>", 1)
    page = page.replace(marker, marker + _ERRORS, 1)
    return page.replace("</body>", hud + _SEEK + "</body>", 1).strip() + "\n"  # meshcat's starts with blanks


def _info(run: RunLog) -> list[str]:
    """Lines of the heads-up display."""
    s = run.summary
    lines = [f"simulated {run.t[-1] - run.t[0]:.2f} s"]
    if isinstance(s.get("fell"), bool):
        lines.append("the robot FELL" if s["fell"] else "the robot stayed up")
    if s.get("push"):
        p = s["push"]
        lines.append(
            f"push {p['force_n']:g} N from {p['angle_deg']:g}° at t = {p['time_s']:g} s for {p['duration_s']:g} s"
        )
    return lines


_ERRORS = """
<script>
document.documentElement.dataset.errors = "";
function jismpcError(text, show) {  // every error is kept in <html data-errors>; an uncaught one also shows
  document.documentElement.dataset.errors += text + "\\n";
  const box = document.getElementById("jismpc-error");
  if (box && show) { box.textContent = "This replay could not load: " + text; box.style.display = "block"; }
}
window.addEventListener("error", (e) => jismpcError(String(e.message), true));
window.addEventListener("unhandledrejection", (e) => jismpcError(String(e.reason), true));
const consoleError = console.error.bind(console);
console.error = (...args) => { jismpcError(args.map(String).join(" "), false); consoleError(...args); };
</script>"""

_HUD = """
<div id="jismpc-hud" style="position:absolute;top:10px;left:10px;padding:8px 11px;border-radius:8px;
 background:rgba(255,255,255,0.85);font:13px/1.35 system-ui,sans-serif;color:#1d2330;max-width:40em">
<div style="font-weight:600">%TITLE%</div>%INFO%
<div style="color:#5a6272">CoM: orange · ZMP: purple · ZMP box: green · steps: blue left, pink right ·
 push: red. The run's time: Animations &gt; default &gt; time, on the right.</div>
<div id="jismpc-error" style="display:none;color:#c62828;font-weight:600"></div></div>"""

_SEEK = """
<script>
(() => {
  const m = /^#t=([0-9.]+)$/.exec(window.location.hash);  // replay.html#t=3.2: paused at 3.2 s
  const t = m ? Number(m[1]) : null;  // the animation's clock is the run's
  const wait = setInterval(() => {
    const a = viewer.animator;
    if (!a.actions.length) return;
    clearInterval(wait);
    viewer.gui.open();  // meshcat's controls, where Animations > default > time is the time slider
    if (t !== null) { a.pause(); a.seek(t); a.display_progress(t); }
    document.documentElement.dataset.frames = String(a.actions.length);
    document.documentElement.dataset.duration = String(a.duration);
  }, 50);
})();
</script>"""
