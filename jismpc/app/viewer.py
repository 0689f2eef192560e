"""meshcat for jismpc: its local server started and always shut down, the robot's visual geometry loaded
through Pinocchio's MeshcatVisualizer, and the live view of `jismpc walk --view`.

meshcat is imported here only, when a viewer is asked for: a missing or broken install is a ConfigError."""

from __future__ import annotations

import contextlib
import functools
import io
import sys
import threading
import warnings
from collections.abc import Iterator

import coal
import numpy as np
import pinocchio as pin

from jismpc.app.render import geometry_mesh, reduced_visual_model, simplify
from jismpc.errors import ConfigError
from jismpc.model.robot import Robot

ROBOT_NODE = "robot"  # the robot's geometry: ROBOT_NODE/visuals/<geometry name>
REPLY_TIMEOUT_MS = 60_000  # longest wait for the server's answer to one command
GROUND_COLOR, GRID_COLOR, GRID = 0xE4E7EB, 0xC3C8D0, 0.5  # GRID: m between lines
BACKGROUND = ([0.96, 0.97, 0.98], [0.80, 0.83, 0.88])  # top, bottom


def import_meshcat():
    """The meshcat package (with its geometry and animation modules) and Pinocchio's MeshcatVisualizer."""
    try:
        with warnings.catch_warnings():  # pyzmq's deprecation of an event loop meshcat's server module imports
            warnings.simplefilter("ignore", DeprecationWarning)
            import meshcat
            import meshcat.animation
            import meshcat.geometry
            from pinocchio.visualize import MeshcatVisualizer
    except Exception as e:  # not installed, or an install that fails on import
        raise ConfigError(
            f"the 3-D viewer needs the meshcat package (pip install meshcat); importing it failed: "
            f"{type(e).__name__}: {e}"
        ) from e
    return meshcat, MeshcatVisualizer


@contextlib.contextmanager
def meshcat_server() -> Iterator:
    """A meshcat.Visualizer with its own server process on the loopback interface, shut down on exit
    (also on an exception or Ctrl-C). Works headless: no browser is needed to fill the scene."""
    meshcat, _ = import_meshcat()
    said = io.StringIO()
    try:
        with contextlib.redirect_stdout(
            said
        ):  # it prints its URL (the live view says it itself), or its server's output
            vis = meshcat.Visualizer()
    except Exception as e:
        output = " ".join(said.getvalue().split())[-500:]
        raise ConfigError(
            f"meshcat's server did not start: {type(e).__name__}: {e}" + (f"; it said: {output}" if output else "")
        ) from e
    try:
        socket = vis.window.zmq_socket
        socket.setsockopt(_zmq().RCVTIMEO, REPLY_TIMEOUT_MS)  # a dead server raises instead of hanging
        socket.setsockopt(_zmq().SNDTIMEO, REPLY_TIMEOUT_MS)
        yield vis
    finally:
        _shut_down(vis)


def _zmq():
    import zmq  # meshcat's dependency

    return zmq


def _shut_down(vis) -> None:
    window = vis.window
    with contextlib.suppress(Exception):
        window.zmq_socket.close(linger=0)
    process = getattr(window, "server_proc", None)
    if process is not None and process.poll() is None:
        process.kill()
        process.wait(timeout=30)
    if process is not None:
        for stream in (process.stdout, process.stderr):
            if stream is not None:
                stream.close()


@functools.cache
def visual_model(robot_name: str, cell: float | None) -> pin.GeometryModel:
    """The robot's visual geometry for meshcat: the URDF's meshes as they are (cell None; G1's weigh
    14 MB), or each simplified on a grid of `cell` m (Box and Cylinder visuals kept). Cached: do not modify."""
    geom = reduced_visual_model(robot_name)
    if cell is None:
        return geom
    out = pin.GeometryModel()
    for g in geom.geometryObjects:
        if not isinstance(g.geometry, coal.BVHModelBase):
            out.addGeometryObject(pin.GeometryObject(g))
            continue
        # the loaded vertices already carry meshScale (Talos's mirrored meshes): the copy gets scale 1
        mesh = simplify(geometry_mesh(g), cell)
        bvh = coal.BVHModelOBBRSS()
        bvh.beginModel(len(mesh.triangles), len(mesh.vertices))
        bvh.addVertices(np.asarray(mesh.vertices, dtype=np.float64))
        bvh.addTriangles(np.asarray(mesh.triangles, dtype=np.int64))
        bvh.endModel()
        copy = pin.GeometryObject(
            g.name, g.parentJoint, g.parentFrame, g.placement, bvh, "", np.ones(3), g.overrideMaterial, g.meshColor
        )
        out.addGeometryObject(copy)
    return out


def robot_visualizer(vis, robot: Robot, cell: float | None):
    """Pinocchio's MeshcatVisualizer on `vis`, the robot's visuals loaded under ROBOT_NODE."""
    _, MeshcatVisualizer = import_meshcat()
    viz = MeshcatVisualizer(robot.model, visual_model=visual_model(robot.name, cell))
    viz.initViewer(viewer=vis)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        viz.loadViewerModel(rootNodeName=ROBOT_NODE)
    failed = [w for w in caught if issubclass(w.category, UserWarning)]
    if failed:  # a visual it could not load: say which instead of showing a robot with a part missing
        raise ConfigError(f"meshcat: {failed[0].message}")
    return viz


def geometry_placements(viz, qs: np.ndarray) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Node names, world placements oMg (N, G, 4, 4, rigid: no scale) of the visuals at configurations qs,
    and their mesh scales (G, 3)."""
    model, data, geom, gdata = viz.model, viz.data, viz.visual_model, viz.visual_data
    names = [viz.getViewerNodeName(g, pin.GeometryType.VISUAL) for g in geom.geometryObjects]
    poses = np.empty((len(qs), geom.ngeoms, 4, 4))
    for k, q in enumerate(qs):
        pin.forwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, geom, gdata)
        poses[k] = [m.homogeneous for m in gdata.oMg]
    return names, poses, np.array([g.meshScale for g in geom.geometryObjects])


def add_ground(vis, center: np.ndarray, reach: float = 5.0, size: float = 60.0) -> None:
    """A floor of `size` m around `center` (x, y), its top just below z = 0, with a 0.5 m grid `reach` m
    around the center (instead of meshcat's 20 m one at the origin); a light background, no axes."""
    mg = import_meshcat()[0].geometry
    node = vis["run/ground"]
    node.set_object(mg.Box([size, size, 0.01]), mg.MeshBasicMaterial(color=GROUND_COLOR))
    node.set_transform(pin.SE3(np.eye(3), np.array([center[0], center[1], -0.006])).homogeneous)
    ticks = np.arange(-np.ceil(reach / GRID), np.ceil(reach / GRID) + 1) * GRID
    x0, y0 = np.round(np.asarray(center, dtype=float) / GRID) * GRID
    lines = [[[x0 + a, y0 + ticks[0], 0], [x0 + a, y0 + ticks[-1], 0]] for a in ticks]
    lines += [[[x0 + ticks[0], y0 + a, 0], [x0 + ticks[-1], y0 + a, 0]] for a in ticks]
    segments = np.array(lines, dtype=np.float32).reshape(-1, 3) - [0, 0, 0.0005]
    vis["run/grid"].set_object(mg.LineSegments(mg.PointsGeometry(segments.T), mg.LineBasicMaterial(color=GRID_COLOR)))
    for name in ("/Grid", "/Axes"):
        vis[name].set_property("visible", False)
    vis["/Background"].set_property("top_color", BACKGROUND[0])
    vis["/Background"].set_property("bottom_color", BACKGROUND[1])


def set_camera(vis, offset: np.ndarray) -> None:
    """The camera at `offset` (world x, y, z) from its orbit target, the origin of /Cameras/default."""
    x, y, z = offset  # meshcat's camera node is y-up: world (x, y, z) is (x, z, -y) there
    vis["/Cameras/default/rotated/<object>"].set_property("position", [float(x), float(z), float(-y)])


class LiveView:
    """The robot in a browser while a walk runs: call it with (t, q) after each control step; every
    `every`-th call hands q to a sender thread, which shows the newest one it has (the loop never waits
    for meshcat). Use as a context manager: the thread and the server stop with it."""

    def __init__(self, robot_name: str, every: int = 5, cell: float = 0.01, out=sys.stdout):
        if not (isinstance(every, int) and every >= 1):
            raise ConfigError(f"LiveView.every must be an int >= 1, got {every!r}")
        self.robot, self.every, self.cell, self.out = Robot(robot_name), every, cell, out
        self.calls, self.shown, self.error = 0, 0, None
        self._server, self.viz, self._thread = None, None, None
        self._latest: np.ndarray | None = None
        self._wake, self._stop = threading.Event(), threading.Event()

    def __enter__(self) -> LiveView:
        self._server = meshcat_server()
        vis = self._server.__enter__()
        try:
            self.viz = robot_visualizer(vis, self.robot, self.cell)
            add_ground(vis, np.zeros(2))
            set_camera(vis, np.array([1.6, -2.6, 0.5]))
            self._show(self.robot.q0)
            print(
                f"live view: open {vis.url()} in a browser (it closes when the walk's command ends)",
                file=self.out,
                flush=True,
            )
        except BaseException:
            self._server.__exit__(*sys.exc_info())
            raise
        self._thread = threading.Thread(target=self._send, name="jismpc-live-view", daemon=True)
        self._thread.start()
        return self

    def __call__(self, t: float, q: np.ndarray) -> None:
        self.calls += 1
        if self.calls % self.every == 0 and np.all(np.isfinite(q)):
            self._latest = np.array(q, dtype=float)
            self._wake.set()

    def _show(self, q: np.ndarray) -> None:
        self.viz.display(q)
        target = pin.SE3(np.eye(3), np.array([q[0], q[1], 0.5]))  # the camera's orbit target follows the base
        self.viz.viewer["/Cameras/default"].set_transform(target.homogeneous)

    def _send(self) -> None:
        while not self._stop.is_set():
            self._wake.wait()
            self._wake.clear()
            q, self._latest = self._latest, None
            if q is None:
                continue
            try:
                self._show(q)
                self.shown += 1
            except Exception as e:  # the server went away: the walk goes on without its view
                self.error = f"{type(e).__name__}: {e}"
                print(f"live view stopped: {self.error}", file=sys.stderr, flush=True)
                return

    def __exit__(self, *exc) -> None:
        if self._thread is not None:
            self._stop.set()
            self._wake.set()
            self._thread.join(timeout=REPLY_TIMEOUT_MS / 1000)
            self._thread = None
        server, self._server = self._server, None
        if server is not None:
            server.__exit__(*exc)
