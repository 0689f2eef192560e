"""Replay of a logged run: HTML viewer (parsed and screenshotted in headless Chromium), snapshot strip,
mesh simplification and mesh placement, and the errors on bad run folders."""

from __future__ import annotations

import base64
import csv
import json
import math
import os
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from PIL import Image

from jismpc.errors import ConfigError
from jismpc.app.render import (LOG_COLUMNS, Mesh, SnapshotStyle, frame_rows, load_run, simplify, visual_scene,
                           write_snapshots)
from jismpc.app.replay import ReplayStyle, write_replay
from jismpc.model.robot import Robot

DURATION, SPEED = 1.5, 0.2
PUSH = {"angle_deg": 225.0, "force_n": 140.0, "time_s": 0.8, "duration_s": 0.1}


def make_run(path: Path, robot_name: str = "g1", push: dict | None = PUSH) -> Path:
    """A synthetic run folder: the robot at q0 sliding forward, arms swinging, airborne for 0.1 s."""
    robot = Robot(robot_name)
    path.mkdir(parents=True, exist_ok=True)
    steps = [[0.1 * (k + 1), 0.1 * (1 - 2 * (k % 2)), 0.05 * k, ("left", "right")[k % 2]] for k in range(4)]
    summary = {"robot": robot_name, "controller": "jis", "gait": {"speed": SPEED, "step_duration": 1.0, "steps": 4},
               "sim_time_s": DURATION, "footsteps_planned": steps, "push": push, "fell": False,
               "zmp_box_size": list(robot.zmp_box)}
    (path / "summary.json").write_text(json.dumps(summary))
    arms = [robot.joint_index(n) for n in robot.joint_names if "shoulder_pitch" in n]
    with (path / "log.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(list(LOG_COLUMNS) + [f"q_{n}" for n in robot.joint_names])
        for t in np.arange(0.0, DURATION + 1e-9, 0.01):
            q = robot.q0.copy()
            q[0] += SPEED * t
            for sign, j in zip((1, -1), arms):
                q[7 + j] += sign * 0.6 * np.sin(2 * np.pi * t)
            com = robot.com(q)
            zmp = ["", ""] if 0.5 <= t < 0.6 else [com[0], com[1]]
            force = [0.0, 0.0, 0.0]
            if push and push["time_s"] <= t < push["time_s"] + push["duration_s"]:
                a = math.radians(push["angle_deg"])
                force = [-push["force_n"] * math.cos(a), -push["force_n"] * math.sin(a), 0.0]
            writer.writerow([f"{t:.2f}", *q[:3], *robot.base_rpy(q), *com, *zmp,
                             com[0] - 0.05, com[0] + 0.05, com[1] - 0.02, com[1] + 0.02,
                             0.01, "solved", 3.0, *force, *q[7:]])
    return path


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    return make_run(tmp_path_factory.mktemp("run") / "g1")


@pytest.fixture(scope="module")
def replay(run_dir) -> tuple[Path, dict]:
    out = write_replay(run_dir)
    return out, _payload(out.read_text(encoding="utf-8"))


class _Page(HTMLParser):
    """Collects every tag's attributes and the text of each <script>."""

    def __init__(self):
        super().__init__()
        self.attrs: list[tuple[str, dict]] = []
        self.scripts: list[tuple[dict, str]] = []
        self._in_script: dict | None = None

    def handle_starttag(self, tag, attrs):
        self.attrs.append((tag, dict(attrs)))
        if tag == "script":
            self._in_script = dict(attrs)
            self.scripts.append((self._in_script, ""))

    def handle_endtag(self, tag):
        if tag == "script":
            self._in_script = None

    def handle_data(self, data):
        if self._in_script is not None:
            attrs, text = self.scripts[-1]
            self.scripts[-1] = (attrs, text + data)


def _payload(text: str) -> dict:
    page = _Page()
    page.feed(text)
    data = [s for a, s in page.scripts if a.get("id") == "replay-data"]
    assert len(data) == 1 and page.scripts[-1][0] == {}
    return {"page": page, **json.loads(data[0])}


def _decode(b64: str, dtype: str) -> np.ndarray:
    return np.frombuffer(base64.b64decode(b64), dtype=dtype)


# ---------------------------------------------------------------------------------------------------- meshes

def _sphere(radius: float, n: int = 40) -> Mesh:
    """Closed, outward-wound UV sphere."""
    th, ph = np.meshgrid(np.linspace(0, np.pi, n + 1)[1:-1], np.linspace(0, 2 * np.pi, 2 * n, endpoint=False),
                         indexing="ij")
    ring = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1).reshape(-1, 3)
    v = radius * np.vstack([[0, 0, 1], ring, [0, 0, -1]])
    m, idx = 2 * n, lambda i, j: 1 + i * 2 * n + j % (2 * n)
    tris = [[0, idx(0, j), idx(0, j + 1)] for j in range(m)]
    for i in range(n - 2):
        for j in range(m):
            tris += [[idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)], [idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)]]
    tris += [[len(v) - 1, idx(n - 2, j + 1), idx(n - 2, j)] for j in range(m)]
    return Mesh(v, np.array(tris))


def _volume(mesh: Mesh) -> float:
    """Signed volume (divergence theorem): positive for outward winding."""
    a, b, c = (mesh.vertices[mesh.triangles[:, k]] for k in range(3))
    return float(np.einsum("ij,ij->", a, np.cross(b, c)) / 6)


@pytest.mark.parametrize("cell", [0.01, 0.03, 0.08])
def test_simplify_stays_near_the_surface_and_keeps_orientation(cell):
    sphere = _sphere(0.5)
    small = simplify(sphere, cell)
    assert 0 < len(small.triangles) < len(sphere.triangles)
    assert small.triangles.max() == len(small.vertices) - 1  # no unused vertex
    t = small.triangles
    assert np.all((t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 0] != t[:, 2]))
    # each merged vertex is the mean of vertices of one grid cell: within a cell diagonal of the input
    gap = np.min(np.linalg.norm(small.vertices[:, None] - sphere.vertices[None], axis=2), axis=1)
    assert gap.max() <= cell * math.sqrt(3)
    radius = np.linalg.norm(small.vertices, axis=1)
    assert np.all(np.abs(radius - 0.5) <= cell * math.sqrt(3))
    exact = 4 / 3 * math.pi * 0.5**3
    assert _volume(small) > 0 and abs(_volume(small) - exact) / exact < 6 * cell / 0.5


def test_a_mesh_smaller_than_a_cell_is_kept():
    tiny = _sphere(0.001, n=6)
    tiny = Mesh(tiny.vertices + 0.005, tiny.triangles)  # inside the grid cell [0, 0.01)^3
    assert simplify(tiny, 0.01) is tiny


@pytest.mark.parametrize("robot", ["g1", "talos"])
def test_visual_windings_point_outward(robot):
    """Snapshots cull back faces (correcting mirrored placements): every mesh must be wound outward
    (Talos's arm_right_7 mesh is stored inward)."""
    scene = visual_scene(robot, 1e-9)
    for v in scene.visuals:
        assert _volume(scene.meshes[v.mesh]) > 0, v.name


def test_simplify_at_a_fine_grid_is_the_identity():
    sphere = _sphere(0.5, n=12)
    same = simplify(sphere, 1e-7)
    assert len(same.triangles) == len(sphere.triangles)
    np.testing.assert_allclose(np.sort(same.vertices[same.triangles].reshape(-1, 9), axis=0),
                               np.sort(sphere.vertices[sphere.triangles].reshape(-1, 9), axis=0), atol=1e-12)


def test_meshes_placed_on_the_reduced_model_match_the_full_urdf(tmp_path):
    """Body poses of the reduced model times the stored placements = the full model's geometry placements
    (Talos: mirrored meshes, primitive shapes, locked head and grippers)."""
    run = load_run(make_run(tmp_path / "talos", "talos"))
    robot, scene = run.robot, visual_scene("talos", 0.006)
    q = run.configurations(np.array([len(run.t) // 3]))[0]
    q[7:] += np.random.default_rng(0).uniform(-0.3, 0.3, robot.nj)
    full = pin.buildModelFromUrdf(str(robot.urdf_path), pin.JointModelFreeFlyer())
    geom = pin.buildGeomFromUrdf(full, str(robot.urdf_path), pin.VISUAL, package_dirs=[str(robot.package_dir)])
    q_full = pin.neutral(full)
    q_full[:7] = q[:7]
    for name, value in robot.locked_joints.items():
        q_full[full.joints[full.getJointId(name)].idx_q] = value
    for k, name in enumerate(robot.joint_names):
        q_full[full.joints[full.getJointId(name)].idx_q] = q[7 + k]
    data, gdata = full.createData(), geom.createData()
    pin.forwardKinematics(full, data, q_full)
    pin.updateGeometryPlacements(full, data, geom, gdata)
    poses = scene.body_poses(robot, q[None])[0]
    assert len(scene.visuals) == geom.ngeoms
    for v in scene.visuals:
        g = geom.getGeometryId(v.name)
        expected = gdata.oMg[g].homogeneous @ np.diag(np.append(geom.geometryObjects[g].meshScale, 1.0))
        np.testing.assert_allclose(poses[v.body] @ v.placement, expected, atol=1e-9, err_msg=v.name)
    # each mesh file stored once: one stored mesh per file, a different one for each file
    files = {(geom.geometryObjects[geom.getGeometryId(v.name)].meshPath, v.mesh) for v in scene.visuals}
    files = {(path, mesh) for path, mesh in files if Path(path).is_file()}
    assert len({path for path, _ in files}) == len(files) == len({mesh for _, mesh in files}) > 10


# ---------------------------------------------------------------------------------------------------- replay

def test_frame_rows_are_evenly_spaced_and_cover_the_run():
    t = np.round(np.arange(0.0, 2.337, 0.01), 2)
    rows = frame_rows(t, 25.0)
    assert len(rows) == math.floor((t[-1] - t[0]) * 25) + 1
    np.testing.assert_allclose(t[rows], t[0] + np.arange(len(rows)) / 25, atol=0.005 + 1e-12)
    assert rows[0] == 0 and t[-1] - t[rows[-1]] < 1 / 25


def test_replay_html_is_self_contained_with_the_decimated_frames(replay, run_dir):
    out, data = replay
    text = out.read_text(encoding="utf-8")
    page, run = data["page"], load_run(run_dir)
    fps = ReplayStyle().fps
    F, B = len(data["times"]), data["bodies"]
    assert F == math.floor(DURATION * fps + 1e-9) + 1
    np.testing.assert_allclose(np.diff(data["times"]), 1 / fps, atol=0.0101)
    # offline: no external resource, no URL at all
    for tag, attrs in page.attrs:
        for key in ("src", "href"):
            assert key not in attrs, f"<{tag} {key}=...> references a resource"
    for needle in ("http://", "https://", "//cdn", "import(", "@import"):
        assert needle not in text
    assert out.stat().st_size < 2_500_000, f"{out.stat().st_size} bytes"
    # per frame only body poses; the root body follows the logged base pose
    poses = _decode(data["poses"], "<f4").reshape(F, B, 7)
    np.testing.assert_allclose(np.linalg.norm(poses[..., 3:], axis=2), 1, atol=1e-6)
    rows = frame_rows(run.t, fps)
    c = run.columns
    root = visual_scene("g1", ReplayStyle().cell).joints.index(1)
    np.testing.assert_allclose(poses[:, root, :3], np.stack([c["base_x"], c["base_y"], c["base_z"]], 1)[rows],
                               atol=1e-6)
    for k, i in enumerate(rows):
        R = pin.Quaternion(poses[k, root, 3:].astype(np.float64)).normalized().toRotationMatrix()
        np.testing.assert_allclose(R, pin.rpy.rpyToMatrix(c["base_roll"][i], c["base_pitch"][i],
                                                          c["base_yaw"][i]), atol=1e-5)
    # each mesh once, quantized vertices within one step of the simplified mesh
    scene = visual_scene("g1", ReplayStyle().cell)
    assert len(data["meshes"]) == len(scene.meshes) and len(data["visuals"]) == len(scene.visuals)
    for m, mesh in zip(data["meshes"], scene.meshes):
        p = _decode(m["positions"], "<u2").reshape(-1, 3) * np.array(m["step"]) + np.array(m["offset"])
        np.testing.assert_allclose(p, mesh.vertices, atol=float(np.max(m["step"])))
        idx = _decode(m["indices"], "<u4" if m["wide"] else "<u2")
        assert idx.max() < len(p) and len(idx) == mesh.triangles.size
    # the push shows, at its logged magnitude, exactly in the frames overlapping its interval
    force = np.linalg.norm(_decode(data["push"], "<f4").reshape(F, 3), axis=1)
    times = np.array(data["times"])
    inside = (times > PUSH["time_s"] - 0.5 / fps) & (times < PUSH["time_s"] + PUSH["duration_s"] + 0.5 / fps)
    np.testing.assert_allclose(force[inside], PUSH["force_n"], rtol=1e-6)
    assert np.all(force[~inside] == 0)
    zmp = _decode(data["zmp"], "<f4").reshape(F, 2)
    assert np.isnan(zmp).any() and np.isfinite(zmp).any()


def test_a_push_shorter_than_a_frame_still_shows(tmp_path):
    push = {**PUSH, "time_s": 0.81, "duration_s": 0.01}
    data = _payload(write_replay(make_run(tmp_path / "run", push=push)).read_text(encoding="utf-8"))
    force = np.linalg.norm(_decode(data["push"], "<f4").reshape(-1, 3), axis=1)
    assert np.count_nonzero(force) == 1 and force.max() == pytest.approx(push["force_n"], rel=1e-6)


def _chromium() -> str | None:
    return next((p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome", "chrome")) if p),
                None)


@pytest.mark.skipif(_chromium() is None, reason="no chromium/chrome on PATH (Debian: apt-get install chromium)")
def test_replay_renders_in_a_headless_browser(replay, tmp_path):
    out, data = replay
    shot = tmp_path / "shot.png"
    t_push = PUSH["time_s"] + 0.02
    command = [_chromium(), "--headless", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
               "--hide-scrollbars", f"--user-data-dir={tmp_path / 'profile'}", "--window-size=900,700",
               "--virtual-time-budget=3000", f"--screenshot={shot}", f"{out.resolve().as_uri()}#t={t_push}"]
    if os.geteuid() == 0:
        command.insert(2, "--no-sandbox")
    subprocess.run(command, capture_output=True, timeout=120, check=False)
    assert shot.is_file(), "chromium wrote no screenshot"
    image = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    assert image.shape == (700, 900, 3)
    assert image.std() > 10
    assert len(np.unique(image.reshape(-1, 3) // 8, axis=0)) > 50
    view = image[140:600, 200:700]  # away from the heads-up display and the control bar
    chroma = view.max(axis=2) - view.min(axis=2)
    robot = (chroma <= 2) & (view.max(axis=2) < 235) & (view.max(axis=2) > 15)  # the robot is shaded gray
    assert robot.mean() > 0.02, f"robot-gray pixels: {robot.mean():.4f}"
    red = (view[..., 0] > 120) & (view[..., 1] < 80) & (view[..., 2] < 80)  # push arrow
    assert red.sum() > 50


# ------------------------------------------------------------------------------------------------- snapshots

def test_snapshots_show_the_robot_in_every_panel(run_dir):
    style = SnapshotStyle(panels=4, panel_width_px=200, height_px=400)
    out = write_snapshots(run_dir, style)
    image = np.asarray(Image.open(out).convert("RGB")).astype(int)
    assert (image.shape[1], image.shape[0]) == style.size_px
    assert len(np.unique(image.reshape(-1, 3) // 8, axis=0)) > 30
    pushed = []
    for p in range(style.panels):
        panel = image[30:, p * style.panel_width_px:(p + 1) * style.panel_width_px]
        chroma = panel.max(axis=2) - panel.min(axis=2)
        robot = (chroma <= 2) & (panel.max(axis=2) < 200)
        assert robot.mean() > 0.03, f"panel {p}: robot pixels {robot.mean():.4f}"
        columns = np.nonzero(robot)[1]
        assert abs(columns.mean() - style.panel_width_px / 2) < 0.2 * style.panel_width_px  # centered on it
        red = (panel[..., 0] > 150) & (panel[..., 1] < 90) & (panel[..., 2] < 90)
        pushed.append(red.sum() > 30)
    assert sum(pushed) == 1 and not pushed[0] and not pushed[-1]


# ---------------------------------------------------------------------------------------------------- errors

def _edit_log(path: Path, edit) -> None:
    rows = list(csv.reader((path / "log.csv").open()))
    (path / "log.csv").write_text("\n".join(",".join(r) for r in edit(rows)) + "\n")


def _edit_summary(path: Path, edit) -> None:
    summary = json.loads((path / "summary.json").read_text())
    edit(summary)
    (path / "summary.json").write_text(json.dumps(summary))


BAD_RUNS = {
    "not a folder": (lambda p: p / "nowhere", "is not a folder"),
    "no summary": (lambda p: (p / "summary.json").unlink() or p, "summary.json not found"),
    "no log": (lambda p: (p / "log.csv").unlink() or p, "log.csv not found"),
    "bad json": (lambda p: (p / "summary.json").write_text("{robot: g1") and p, "not valid JSON"),
    "unknown robot": (lambda p: _edit_summary(p, lambda s: s.update(robot="hrp4")) or p, "valid robots"),
    "bad footstep": (lambda p: _edit_summary(p, lambda s: s["footsteps_planned"].append([0, 0, 0, "middle"])) or p,
                     "footsteps_planned[4]"),
    "bad push": (lambda p: _edit_summary(p, lambda s: s.update(push={"force_n": 10})) or p, "push must be"),
    "missing column": (lambda p: _edit_log(p, lambda r: [x[:-1] for x in r]) or p, "missing columns"),
    "short row": (lambda p: _edit_log(p, lambda r: r[:5] + [r[5][:-2]] + r[6:]) or p, "line 6 has"),
    "text in a number column": (lambda p: _edit_log(p, lambda r: r[:3] + [["oops"] + r[3][1:]] + r[4:]) or p,
                                "column 't'"),
    "time not increasing": (lambda p: _edit_log(p, lambda r: r[:1] + r[1:][::-1]) or p, "strictly increasing"),
    "empty joint angle": (lambda p: _edit_log(p, lambda r: r[:9] + [r[9][:-1] + [""]] + r[10:]) or p,
                          "is not finite at line 10"),
    "header only": (lambda p: _edit_log(p, lambda r: r[:1]) or p, "no data rows"),
}


@pytest.mark.parametrize("writer", [write_replay, write_snapshots])
@pytest.mark.parametrize("case", sorted(BAD_RUNS))
def test_bad_run_folders_raise_config_error(tmp_path, case, writer):
    corrupt, message = BAD_RUNS[case]
    path = corrupt(make_run(tmp_path / "run", push=None))
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        writer(path)
    assert not (tmp_path / "run" / "replay.html").exists() and not (tmp_path / "run" / "snapshots.png").exists()


@pytest.mark.parametrize("bad", [dict(fps=0.0), dict(cell=0.0), dict(push_scale=-1.0)])
def test_replay_style_is_validated(bad):
    with pytest.raises(ConfigError, match=next(iter(bad))):
        ReplayStyle(**bad)


@pytest.mark.parametrize("bad", [dict(panels=0), dict(height_px=10), dict(elevation_deg=80.0)])
def test_snapshot_style_is_validated(bad):
    with pytest.raises(ConfigError):
        SnapshotStyle(**bad)
