"""Replay of a logged run: the meshcat page (its commands decoded; opened offline and screenshotted in
headless Chromium), the live view, the snapshot strip, mesh simplification and mesh placement, and the
errors on bad run folders."""

from __future__ import annotations

import base64
import csv
import io
import json
import math
import os
import re
import shutil
import subprocess
import sys
import time
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from PIL import Image

from jismpc.errors import ConfigError
from jismpc.app.render import (
    LOG_COLUMNS,
    Mesh,
    frame_rows,
    load_run,
    reduced_visual_model,
    simplify,
    visual_scene,
)
from jismpc.app.snapshots import SnapshotStyle, write_snapshots
from jismpc.app import render
from jismpc.app import replay as replay_module
from jismpc.app.replay import ReplayStyle, write_replay
from jismpc.app.viewer import LiveView, meshcat_server
from jismpc.model.presets import preset_of
from jismpc.model.robot import Robot

DURATION, SPEED = 1.5, 0.2
PUSH = {"angle_deg": 225.0, "force_n": 140.0, "time_s": 0.8, "duration_s": 0.1}


def make_run(path: Path, robot_name: str = "g1", push: dict | None = PUSH) -> Path:
    """A synthetic run folder: the robot at q0 sliding forward, arms swinging, airborne for 0.1 s."""
    robot = Robot(robot_name)
    path.mkdir(parents=True, exist_ok=True)
    steps = [[0.1 * (k + 1), 0.1 * (1 - 2 * (k % 2)), 0.05 * k, ("left", "right")[k % 2]] for k in range(4)]
    summary = {
        "robot": robot_name,
        "controller": "jis",
        "gait": {"speed": SPEED, "step_duration": 1.0, "steps": 4},
        "sim_time_s": DURATION,
        "footsteps_planned": steps,
        "push": push,
        "fell": False,
        "zmp_box_size": list(robot.zmp_box),
    }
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
            writer.writerow(
                [
                    f"{t:.2f}",
                    *q[:3],
                    *robot.base_rpy(q),
                    *com,
                    *zmp,
                    com[0] - 0.05,
                    com[0] + 0.05,
                    com[1] - 0.02,
                    com[1] + 0.02,
                    0.01,
                    "solved",
                    3.0,
                    *force,
                    *q[7:],
                ]
            )
    return path


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    return make_run(tmp_path_factory.mktemp("run") / "g1")


@pytest.fixture(scope="module")
def replay(run_dir) -> tuple[Path, dict]:
    out = write_replay(run_dir)
    return out, _commands(out.read_text(encoding="utf-8"))


def _commands(text: str) -> dict:
    """meshcat's commands in a static page (msgpack in data: URLs): {"set_object": {path: object}, ...,
    "set_animation": {path: {property: (times, values)}}, "page": the parsed page}."""
    page = _Page()
    page.feed(text)
    out: dict = {"page": page, "set_object": {}, "set_transform": {}, "set_property": {}, "set_animation": {}}
    for blob in re.findall(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)', text):
        cmd = umsgpack.unpackb(base64.b64decode(blob))
        if cmd["type"] == "set_object":
            out["set_object"][cmd["path"]] = cmd["object"]
        elif cmd["type"] == "set_transform":
            out["set_transform"][cmd["path"]] = np.array(cmd["matrix"], dtype=np.float64).reshape(4, 4).T
        elif cmd["type"] == "set_property":
            out["set_property"][(cmd["path"], cmd["property"])] = cmd["value"]
        elif cmd["type"] == "set_animation":
            for a in cmd["animations"]:
                fps = a["clip"]["fps"]
                out["set_animation"][a["path"]] = {
                    t["name"].lstrip("."): (
                        np.array([k["time"] for k in t["keys"]]) / fps,
                        np.array([k["value"] for k in t["keys"]]),
                    )
                    for t in a["clip"]["tracks"]
                }
    return out


class _Page(HTMLParser):
    """Collects every tag's attributes and the text of each <script>."""

    def __init__(self):
        super().__init__()
        self.attrs: list[tuple[str, dict]] = []
        self.scripts: list[str] = []
        self._in_script = False

    def handle_starttag(self, tag, attrs):
        self.attrs.append((tag, dict(attrs)))
        if tag == "script":
            self._in_script = True
            self.scripts.append("")

    def handle_endtag(self, tag):
        if tag == "script":
            self._in_script = False

    def handle_data(self, data):
        if self._in_script:
            self.scripts[-1] += data


# ---------------------------------------------------------------------------------------------------- meshes


def _sphere(radius: float, n: int = 40) -> Mesh:
    """Closed, outward-wound UV sphere."""
    th, ph = np.meshgrid(
        np.linspace(0, np.pi, n + 1)[1:-1], np.linspace(0, 2 * np.pi, 2 * n, endpoint=False), indexing="ij"
    )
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
    np.testing.assert_allclose(
        np.sort(same.vertices[same.triangles].reshape(-1, 9), axis=0),
        np.sort(sphere.vertices[sphere.triangles].reshape(-1, 9), axis=0),
        atol=1e-12,
    )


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


ROBOT = "/meshcat/robot/visuals/"


def test_replay_html_is_one_offline_file_with_the_recorded_frames(replay, run_dir):
    out, data = replay
    page, run = data["page"], load_run(run_dir)
    assert out.read_text(encoding="utf-8").startswith("<!DOCTYPE html>")
    fps = ReplayStyle().fps
    F = math.floor(DURATION * fps + 1e-9) + 1
    # offline: no tag loads anything; the scene's commands are inlined (data: URLs), three.js too
    for tag, attrs in page.attrs:
        for key in ("src", "href"):
            assert key not in attrs, f"<{tag} {key}=...> references a resource"
    bundle = next(s for s in page.scripts if "__webpack_exports__" in s)  # meshcat's viewer with three.js
    assert "MeshCat" in bundle and len(bundle) > 500_000
    for script in page.scripts:
        if script is not bundle:
            assert script.count("fetch(") == script.count('fetch("data:')
    assert out.stat().st_size < 4_000_000, f"{out.stat().st_size} bytes"
    # every visual of the robot is loaded and animated: F frames, 1/fps apart, unit quaternions
    geom = reduced_visual_model("g1")
    names = {ROBOT + g.name for g in geom.geometryObjects}
    assert names <= {p.removesuffix("/<object>") for p in data["set_object"]} | set(data["set_object"])
    animated = data["set_animation"]
    assert names <= set(animated)
    rows = frame_rows(run.t, fps)
    assert len(rows) == F
    for name in names:  # keyed at the run's own times: the slider shows the run's clock
        times, quats = animated[name]["quaternion"]
        np.testing.assert_allclose(times, run.t[rows], atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(quats, axis=1), 1, atol=1e-9)
    # the root body's visual follows the logged base pose (Pinocchio's placement computed here)
    qs = run.configurations(rows)
    root = next(g for g in geom.geometryObjects if g.parentJoint == 1)
    expected = np.array([pin.XYZQUATToSE3(q[:7]).act(root.placement.translation) for q in qs])
    np.testing.assert_allclose(animated[ROBOT + root.name]["position"][1], expected, atol=1e-9)
    # the robot moves: it slides forward and swings its arms
    assert animated[ROBOT + root.name]["position"][1][-1, 0] - expected[0, 0] == pytest.approx(SPEED * 1.48, abs=1e-6)
    arm = next(n for n in names if "shoulder_roll" in n or "elbow" in n)
    q_arm = animated[arm]["quaternion"][1]
    assert np.max(np.abs(q_arm - q_arm[0])) > 0.05
    # the push shows, at its logged magnitude, exactly in the frames overlapping its interval
    times, visible = animated["/meshcat/run/push"]["visible"]
    inside = (times > PUSH["time_s"] - 0.5 / fps) & (times < PUSH["time_s"] + PUSH["duration_s"] + 0.5 / fps)
    np.testing.assert_array_equal(visible, inside)
    times, scale = animated["/meshcat/run/push"]["scale"]
    np.testing.assert_allclose(scale, PUSH["force_n"] * ReplayStyle().push_scale, rtol=1e-9)
    # the ZMP dot hides in flight (no ZMP logged), the ZMP box stays
    times, visible = animated["/meshcat/run/zmp"]["visible"]
    np.testing.assert_array_equal(visible, (times < 0.5 - 1e-9) | (times > 0.6 - 1e-9))
    assert animated["/meshcat/run/zmp_box"]["visible"][1].all()
    # the camera's target follows the CoM; the planned footprints lie at their positions, turned by their yaws
    np.testing.assert_allclose(animated["/Cameras/default"]["position"][1][:, 0], run.columns["com_x"][rows])
    steps = json.loads((run_dir / "summary.json").read_text())["footsteps_planned"]
    for k, (x, y, yaw, side) in enumerate(steps):
        M = data["set_transform"][f"/meshcat/run/footsteps/{k}_{side}"]
        np.testing.assert_allclose(M[:2, 3], [x, y], atol=1e-6)
        np.testing.assert_allclose(M[:3, :3], pin.rpy.rpyToMatrix(0, 0, yaw), atol=1e-6)


def test_a_push_shorter_than_a_frame_still_shows(tmp_path):
    push = {**PUSH, "time_s": 0.81, "duration_s": 0.01}
    data = _commands(write_replay(make_run(tmp_path / "run", push=push)).read_text(encoding="utf-8"))
    _, visible = data["set_animation"]["/meshcat/run/push"]["visible"]
    _, scale = data["set_animation"]["/meshcat/run/push"]["scale"]
    assert np.count_nonzero(visible) == 1 and scale[0, 0] == pytest.approx(push["force_n"] * 0.004, rel=1e-9)


def test_a_run_without_push_has_no_arrow(tmp_path):
    data = _commands(write_replay(make_run(tmp_path / "run", push=None)).read_text(encoding="utf-8"))
    assert not any(p.startswith("/meshcat/run/push") for p in data["set_object"])


def test_talos_mirrored_meshes_keep_their_scale(tmp_path):
    """With the URDF's own meshes (cell None) a mirrored Talos mesh is drawn with its scale, as
    three.js's T R S: the animation holds a constant scale track for it."""
    data = _commands(
        write_replay(make_run(tmp_path / "talos", "talos", push=None), ReplayStyle(cell=None, fps=5)).read_text(
            encoding="utf-8"
        )
    )
    geom = reduced_visual_model("talos")
    mirrored = [g for g in geom.geometryObjects if np.prod(g.meshScale) < 0]
    assert mirrored
    for g in mirrored:
        np.testing.assert_allclose(data["set_animation"][ROBOT + g.name]["scale"][1], [g.meshScale] * 2)
    plain = next(g for g in geom.geometryObjects if np.all(g.meshScale == 1))
    assert "scale" not in data["set_animation"][ROBOT + plain.name]


def _chromium() -> str | None:
    return next((p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome", "chrome")) if p), None)


def _open(page: Path, t: float, shot: Path, profile: Path) -> str:
    """The page at `#t=` in headless Chromium with no network at all: its DOM after 5 s, and a screenshot."""
    command = [
        _chromium(),
        "--headless",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        "--hide-scrollbars",
        f"--user-data-dir={profile}",
        "--window-size=900,700",
        "--host-resolver-rules=MAP * ~NOTFOUND",
        "--proxy-server=127.0.0.1:9",  # nothing reachable
        "--virtual-time-budget=5000",
        "--dump-dom",
        f"--screenshot={shot}",
        f"{page.resolve().as_uri()}#t={t}",
    ]
    if os.geteuid() == 0:
        command.insert(2, "--no-sandbox")
    proc = subprocess.run(command, capture_output=True, text=True, timeout=120, check=False)
    assert shot.is_file(), f"chromium wrote no screenshot: {proc.stderr[-2000:]}"
    return proc.stdout


@pytest.mark.skipif(_chromium() is None, reason="no chromium/chrome on PATH (Debian: apt-get install chromium)")
def test_replay_plays_offline_in_a_headless_browser(replay, tmp_path):
    out, data = replay
    views = {}
    for t in (0.3, PUSH["time_s"] + 0.02):
        shot = tmp_path / f"shot{t}.png"
        dom = _open(out, t, shot, tmp_path / "profile")
        attrs = dict(re.findall(r'data-(\w+)="([^"]*)"', dom[: dom.index(">", dom.index("<html"))]))
        assert attrs.get("errors") == "", f"errors in the page: {attrs.get('errors')!r}"
        assert int(attrs["frames"]) == len(data["set_animation"]), "the animation did not load"
        image = np.asarray(Image.open(shot).convert("RGB")).astype(int)
        assert image.shape == (700, 900, 3)
        views[t] = image[140:600, 200:700]  # away from the heads-up display and meshcat's controls
    for t, view in views.items():
        chroma = view.max(axis=2) - view.min(axis=2)
        robot = (chroma <= 6) & (view.max(axis=2) < 200)  # the robot's gray and black, not the light floor
        assert robot.mean() > 0.02, f"t = {t}: robot pixels {robot.mean():.4f}"
        red = (view[..., 0] > 120) & (view[..., 1] < 80) & (view[..., 2] < 80)  # the push arrow
        assert (red.sum() > 50) == (t > PUSH["time_s"]), f"t = {t}: {red.sum()} red pixels"
    first, second = views.values()
    assert np.mean(np.any(first != second, axis=2)) > 0.01  # the robot moved between the two instants


@pytest.mark.skipif(_chromium() is None, reason="no chromium/chrome on PATH (Debian: apt-get install chromium)")
def test_the_page_keeps_its_errors_for_the_browser_test(tmp_path):
    """What the browser test reads: an uncaught error, a failed promise and console.error all land in
    <html data-errors>."""
    page = tmp_path / "broken.html"
    page.write_text(
        f"<!DOCTYPE html><html><head></head><body>{replay_module._ERRORS}<div id='jismpc-error'></div>"
        "<script>console.error('said'); Promise.reject('refused'); undefinedFunction();</script>"
        "</body></html>"
    )
    dom = _open(page, 0.0, tmp_path / "shot.png", tmp_path / "profile")
    errors = re.search(r'data-errors="([^"]*)"', dom).group(1)
    assert "said" in errors and "refused" in errors and "undefinedFunction" in errors


def test_meshcat_server_stops_even_on_an_error():
    with pytest.raises(RuntimeError, match="inside"):
        with meshcat_server() as vis:
            process = vis.window.server_proc
            assert process.poll() is None
            raise RuntimeError("inside")
    assert process.poll() is not None


def test_without_meshcat_the_replay_is_a_config_error(run_dir, monkeypatch):
    monkeypatch.setitem(sys.modules, "meshcat", None)  # `import meshcat` fails as if it were not installed
    with pytest.raises(ConfigError, match=r"pip install meshcat"):
        write_replay(run_dir)


def test_live_view_shows_every_nth_pose_and_stops():
    text = io.StringIO()
    robot = Robot("g1")
    with LiveView("g1", every=3, out=text) as view:
        process = view.viz.viewer.window.server_proc
        for k in range(7):
            view(0.01 * k, robot.q0)
        for _ in range(200):  # the sender thread shows the newest pose it was handed
            if view.shown:
                break
            time.sleep(0.01)
        assert view.calls == 7 and view.shown >= 1 and view.error is None
    assert re.match(r"live view: open http://127\.0\.0\.1:\d+/static/ in a browser", text.getvalue())
    assert process.poll() is not None
    with pytest.raises(ConfigError, match="every"):
        LiveView("g1", every=0)


def test_walk_view_flag_prints_the_url_once(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "jismpc",
            "walk",
            "--sim",
            "ideal",
            "--steps",
            "0",
            "--quiet",
            "--no-replay",
            "--view",
            "--out",
            str(tmp_path / "w"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("live view: open http://127.0.0.1:") == 1


# ------------------------------------------------------------------------------------------------- snapshots


def test_snapshots_show_the_robot_in_every_panel(run_dir):
    style = SnapshotStyle(panels=4, panel_width_px=200, height_px=400)
    out = write_snapshots(run_dir, style)
    image = np.asarray(Image.open(out).convert("RGB")).astype(int)
    assert (image.shape[1], image.shape[0]) == style.size_px
    assert len(np.unique(image.reshape(-1, 3) // 8, axis=0)) > 30
    pushed = []
    for p in range(style.panels):
        panel = image[30:, p * style.panel_width_px : (p + 1) * style.panel_width_px]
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
    "bad footstep": (
        lambda p: _edit_summary(p, lambda s: s["footsteps_planned"].append([0, 0, 0, "middle"])) or p,
        "footsteps_planned[4]",
    ),
    "bad push": (lambda p: _edit_summary(p, lambda s: s.update(push={"force_n": 10})) or p, "push must be"),
    "missing column": (lambda p: _edit_log(p, lambda r: [x[:-1] for x in r]) or p, "missing columns"),
    "short row": (lambda p: _edit_log(p, lambda r: r[:5] + [r[5][:-2]] + r[6:]) or p, "line 6 has"),
    "text in a number column": (
        lambda p: _edit_log(p, lambda r: r[:3] + [["oops"] + r[3][1:]] + r[4:]) or p,
        "column 't'",
    ),
    "time not increasing": (lambda p: _edit_log(p, lambda r: r[:1] + r[1:][::-1]) or p, "strictly increasing"),
    "empty joint angle": (
        lambda p: _edit_log(p, lambda r: r[:9] + [r[9][:-1] + [""]] + r[10:]) or p,
        "is not finite at line 10",
    ),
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


@pytest.mark.parametrize("bad", [dict(fps=0.0), dict(cell=0.0), dict(push_scale=-1.0), dict(follow="yes")])
def test_replay_style_is_validated(bad):
    with pytest.raises(ConfigError, match=next(iter(bad))):
        ReplayStyle(**bad)


@pytest.mark.parametrize("bad", [dict(panels=0), dict(height_px=10), dict(elevation_deg=80.0)])
def test_snapshot_style_is_validated(bad):
    with pytest.raises(ConfigError):
        SnapshotStyle(**bad)


@pytest.mark.parametrize("name", ["talos", "g1"])
def test_snapshot_meshes_apply_each_visuals_scale_once(name):
    """Each visual of the snapshots' scene (its stored mesh under its placement, URDF scale folded in) is the
    mesh Pinocchio loaded for it (meshScale already applied) under its rigid placement: Talos's mirrored
    right-side meshes are not mirrored back, whichever side's visual came first."""
    preset = preset_of(name)
    scene = render._full_visual_scene(render._model_key(preset), preset)
    geom = reduced_visual_model(name)
    assert len(scene.visuals) == geom.ngeoms
    for g, visual in zip(geom.geometryObjects, scene.visuals):
        M, P = visual.placement, g.placement.homogeneous
        drawn = scene.meshes[visual.mesh].vertices @ M[:3, :3].T + M[:3, 3]
        loaded = render.geometry_mesh(g).vertices @ P[:3, :3].T + P[:3, 3]
        np.testing.assert_allclose(drawn, loaded, atol=1e-9, err_msg=g.name)  # the same file: the same vertex order
