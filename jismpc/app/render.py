"""Seeing a logged run: its folder (summary.json + log.csv), the robot's visual meshes posed along it,
and a headless strip of side-view snapshots like the paper's Figs. 1-3."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from jismpc.errors import ConfigError
from jismpc.files import LOG_COLUMNS, is_number, read_log, read_summary  # noqa: F401 (LOG_COLUMNS: the format)
from jismpc.model.presets import preset_from_record, preset_of, preset_record
from jismpc.model.robot import Robot, RobotPreset

CONTROLLER_LABELS = {"jis": "JIS-MPC", "is": "IS-MPC"}
GAIT_UNITS = {"speed": " m/s", "step_duration": " s", "single_support": " s", "com_height": " m"}


# ----------------------------------------------------------------------------------------------- run folder


@dataclass(frozen=True)
class RunLog:
    """A `jismpc walk` run folder: its summary, the numeric columns of its log, and its robot."""

    path: Path
    summary: dict
    columns: dict[str, np.ndarray]
    robot: Robot

    @property
    def t(self) -> np.ndarray:
        return self.columns["t"]

    def configurations(self, rows: np.ndarray) -> np.ndarray:
        """q = [base position, base quaternion (xyzw) from roll/pitch/yaw, joint angles] at the given rows."""
        c = self.columns
        qs = np.empty((len(rows), self.robot.nq))
        for k, i in enumerate(rows):
            rotation = pin.rpy.rpyToMatrix(c["base_roll"][i], c["base_pitch"][i], c["base_yaw"][i])
            qs[k, :3] = c["base_x"][i], c["base_y"][i], c["base_z"][i]
            qs[k, 3:7] = pin.Quaternion(rotation).coeffs()
        qs[:, 7:] = np.stack([c[f"q_{n}"][rows] for n in self.robot.joint_names], axis=1)
        return qs

    def title(self) -> str:
        """One line naming robot, controller and gait (and a footstep list's source)."""
        s = self.summary
        gait = " · ".join(
            f"{k.replace('_', ' ')} {v:.3g}{GAIT_UNITS.get(k, '')}" if is_number(v) else f"{v}"
            for k, v in s["gait"].items()
            if v is not None
        )
        robot = s["robot"].upper() if len(s["robot"]) <= 3 else s["robot"].capitalize()
        plan = s.get("footsteps")
        if isinstance(plan, dict) and plan.get("kind") not in (None, "straight") and isinstance(plan.get("text"), str):
            gait = f"{plan['text']} · {gait}"
        return f"{robot} · {CONTROLLER_LABELS.get(s['controller'], s['controller'])} · {gait}"


def load_run(run_dir: str | Path) -> RunLog:
    """Read and validate a run folder written by `jismpc walk`."""
    path = Path(run_dir)
    if not path.is_dir():
        raise ConfigError(
            f"run_dir {str(path)!r} is not a folder; expected a `jismpc walk --out` folder "
            f"holding log.csv and summary.json"
        )
    summary = read_summary(path / "summary.json")
    robot = Robot(run_preset(summary, path / "summary.json"))
    return RunLog(path, summary, read_log(path / "log.csv", robot.joint_names), robot)


def run_preset(summary: dict, where: Path) -> RobotPreset | str:
    """The robot preset a run's summary records (its robot_preset; an earlier release's run: its robot's name)."""
    if "robot_preset" not in summary:
        return summary["robot"]
    return preset_from_record(summary["robot_preset"], str(where))


def frame_rows(t: np.ndarray, fps: float) -> np.ndarray:
    """Log rows nearest to the instants t_0 + k/fps, k = 0..floor((t_end - t_0) fps): the decimated frames."""
    times = t[0] + np.arange(int(math.floor((t[-1] - t[0]) * fps + 1e-9)) + 1) / fps
    right = np.searchsorted(t, times).clip(0, len(t) - 1)
    left = (right - 1).clip(0)
    return np.where(np.abs(t[left] - times) <= np.abs(t[right] - times), left, right)


# ---------------------------------------------------------------------------------------------- visual scene


@dataclass(frozen=True)
class Mesh:
    """A triangle mesh in its own frame: vertices (n, 3) and triangles (m, 3) indexing them."""

    vertices: np.ndarray
    triangles: np.ndarray


@dataclass(frozen=True)
class Visual:
    """One mesh on one body: its placement in the body frame (URDF scale folded in) and its color."""

    name: str
    mesh: int
    body: int
    placement: np.ndarray
    color: np.ndarray


@dataclass(frozen=True)
class VisualScene:
    """The robot's visual geometry: each mesh stored once, placed on the joints of the reduced model."""

    meshes: tuple[Mesh, ...]
    visuals: tuple[Visual, ...]
    joints: tuple[int, ...]  # reduced-model joint index of each body

    def body_poses(self, robot: Robot, qs: np.ndarray) -> np.ndarray:
        """World placements oMi (N, B, 4, 4) of the bodies at configurations qs (N, nq)."""
        data = robot.model.createData()
        poses = np.empty((len(qs), len(self.joints), 4, 4))
        for k, q in enumerate(qs):
            pin.forwardKinematics(robot.model, data, q)
            poses[k] = [data.oMi[j].homogeneous for j in self.joints]
        return poses

    def standing_height(self, robot: Robot) -> float:
        """Height of the highest visual vertex when the robot stands at robot.q0."""
        poses = self.body_poses(robot, robot.q0[None])[0]
        return float(max(v[:, 2].max() for v in self.world_vertices(poses)))

    def world_vertices(self, poses: np.ndarray) -> list[np.ndarray]:
        """Vertices of every visual in the world, for one frame of body poses (B, 4, 4)."""
        out = []
        for v in self.visuals:
            M = poses[v.body] @ v.placement
            out.append(self.meshes[v.mesh].vertices @ M[:3, :3].T + M[:3, 3])
        return out


def simplify(mesh: Mesh, cell: float) -> Mesh:
    """Vertex clustering (Rossignac-Borrel): merge the vertices of each grid cell of side `cell` into
    their mean, drop the triangles that collapse or repeat; windings are kept. A mesh that would
    vanish (smaller than a cell) is returned unchanged."""
    keys = np.floor(mesh.vertices / cell).astype(np.int64)
    _, cluster, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    cluster = cluster.ravel()
    vertices = np.zeros((counts.size, 3))
    np.add.at(vertices, cluster, mesh.vertices)
    vertices /= counts[:, None]
    tris = cluster[mesh.triangles]
    tris = tris[(tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 0] != tris[:, 2])]
    tris = tris[np.sort(np.unique(np.sort(tris, axis=1), axis=0, return_index=True)[1])]
    if not len(tris):
        return mesh
    used, tris = np.unique(tris, return_inverse=True)
    return Mesh(vertices[used], tris.reshape(-1, 3))


def visual_scene(robot: RobotPreset | str, cell: float) -> VisualScene:
    """The visual geometry of Robot(robot), each mesh simplified at `cell` (m); visuals are shared
    with a per-model cache: do not modify them."""
    preset = preset_of(robot)
    scene = _full_visual_scene(_model_key(preset), preset)
    return VisualScene(tuple(simplify(m, cell) for m in scene.meshes), scene.visuals, scene.joints)


def _model_key(preset: RobotPreset) -> str:
    """What a robot's model is built from (its preset's model fields), as a cache key."""
    return json.dumps(preset_record(preset)["model"], sort_keys=True)


_GEOMETRY: dict[str, pin.GeometryModel] = {}
_SCENES: dict[str, VisualScene] = {}


def reduced_visual_model(robot: RobotPreset | str) -> pin.GeometryModel:
    """The URDF's visual geometry on the joints of Robot(robot).model: locked joints fold into their parents.
    Shared by a per-model cache: do not modify it."""
    preset = preset_of(robot)
    key = _model_key(preset)
    if key not in _GEOMETRY:
        model = Robot(preset)
        full = pin.buildModelFromUrdf(str(model.urdf_path), pin.JointModelFreeFlyer())
        geom = pin.buildGeomFromUrdf(full, str(model.urdf_path), pin.VISUAL, package_dirs=model.package_dirs)
        q_lock = pin.neutral(full)
        for name, value in model.locked_joints.items():
            q_lock[full.joints[full.getJointId(name)].idx_q] = value
        _GEOMETRY[key] = pin.buildReducedModel(full, geom, [full.getJointId(n) for n in model.locked_joints], q_lock)[1]
    return _GEOMETRY[key]


def _full_visual_scene(key: str, preset: RobotPreset) -> VisualScene:
    """The reduced visual geometry of Robot(preset), each mesh stored once; cached by ``key``."""
    if key not in _SCENES:
        geom = reduced_visual_model(preset)
        keys: dict[tuple, int] = {}
        meshes: list[Mesh] = []
        joints = sorted({g.parentJoint for g in geom.geometryObjects})
        visuals = []
        for g in geom.geometryObjects:
            shape = _shape_key(g)
            if shape not in keys:
                keys[shape] = len(meshes)
                # the loaded vertices carry this visual's meshScale: store the file's own, so that every
                # visual of the mesh applies its own scale once (Talos's right-side meshes are mirrored)
                mesh = geometry_mesh(g)
                meshes.append(_outward(Mesh(mesh.vertices / g.meshScale, mesh.triangles)))
            placement = g.placement.homogeneous @ np.diag(np.append(g.meshScale, 1.0))
            visuals.append(
                Visual(
                    g.name,
                    keys[shape],
                    joints.index(g.parentJoint),
                    placement,
                    np.asarray(g.meshColor[:3], dtype=np.float64),
                )
            )
        _SCENES[key] = VisualScene(tuple(meshes), tuple(visuals), tuple(joints))
    return _SCENES[key]


def _shape_key(g: pin.GeometryObject) -> tuple:
    shape = g.geometry
    if isinstance(shape, coal.Box):
        return ("box", *np.round(shape.halfSide, 9))
    if isinstance(shape, coal.Cylinder):
        return ("cylinder", round(shape.radius, 9), round(shape.halfLength, 9))
    return ("mesh", g.meshPath)


def geometry_mesh(g: pin.GeometryObject) -> Mesh:
    """Triangles of a mesh, box or cylinder visual (a mesh's vertices as loaded: meshScale applied)."""
    shape = g.geometry
    if isinstance(shape, coal.Box):
        return _box(shape.halfSide)
    if isinstance(shape, coal.Cylinder):
        return _cylinder(shape.radius, shape.halfLength)
    if isinstance(shape, coal.BVHModelBase):
        tri = shape.tri_indices
        flat = np.fromiter(
            (tri(i)[k] for i in range(shape.num_tris) for k in range(3)), dtype=np.int64, count=3 * shape.num_tris
        )
        return Mesh(np.array(shape.vertices(), dtype=np.float64), flat.reshape(-1, 3))
    raise ConfigError(
        f"visual {g.name!r}: geometry type {type(shape).__name__} is not supported; supported: meshes, Box, Cylinder"
    )


def _outward(mesh: Mesh) -> Mesh:
    """The mesh wound so that its signed volume (divergence theorem) is positive: normals point out."""
    a, b, c = (mesh.vertices[mesh.triangles[:, k]] for k in range(3))
    if np.einsum("ij,ij->", a, np.cross(b, c)) >= 0:
        return mesh
    return Mesh(mesh.vertices, mesh.triangles[:, ::-1].copy())


def _box(half: np.ndarray) -> Mesh:
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64) * half
    faces = np.array(
        [
            [0, 1, 3],
            [0, 3, 2],
            [4, 6, 7],
            [4, 7, 5],
            [0, 4, 5],
            [0, 5, 1],
            [2, 3, 7],
            [2, 7, 6],
            [0, 2, 6],
            [0, 6, 4],
            [1, 5, 7],
            [1, 7, 3],
        ]
    )
    return Mesh(corners, faces)


def _cylinder(radius: float, half_length: float, segments: int = 24) -> Mesh:
    a = 2 * np.pi * np.arange(segments) / segments
    ring = np.stack([radius * np.cos(a), radius * np.sin(a), np.zeros(segments)], axis=1)
    vertices = np.vstack(
        [ring - [0, 0, half_length], ring + [0, 0, half_length], [[0, 0, -half_length], [0, 0, half_length]]]
    )
    i, j = np.arange(segments), (np.arange(segments) + 1) % segments
    n = segments
    faces = np.vstack(
        [
            np.stack([i, j, n + j], 1),
            np.stack([i, n + j, n + i], 1),
            np.stack([np.full(n, 2 * n), j, i], 1),
            np.stack([np.full(n, 2 * n + 1), n + i, n + j], 1),
        ]
    )
    return Mesh(vertices, faces)


# ------------------------------------------------------------------------------------------------ snapshots
