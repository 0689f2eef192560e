"""A headless strip of side-view snapshots of a logged run, like the paper's Figs. 1-3 (matplotlib): the robot's
visual meshes posed along it (jismpc.app.render), shaded, with their shadow, the footprints and the push."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import FancyArrowPatch, Polygon

from jismpc.app.render import RunLog, VisualScene, load_run, visual_scene
from jismpc.app.runs import save_figure
from jismpc.errors import ConfigError
from jismpc.model.robot import Robot


@dataclass(frozen=True)
class SnapshotStyle:
    """Layout of the snapshot strip: panels side by side, each centered on the robot."""

    panels: int = 7
    panel_width_px: int = 300
    height_px: int = 600
    dpi: int = 100
    cell: float = 0.008  # mesh simplification grid (m)
    elevation_deg: float = 10.0  # camera above the horizon, looking at the robot's right side

    def __post_init__(self):
        if not (isinstance(self.panels, int) and self.panels >= 1):
            raise ConfigError(f"SnapshotStyle.panels must be an int >= 1, got {self.panels!r}")
        for name in ("panel_width_px", "height_px", "dpi"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 50):
                raise ConfigError(f"SnapshotStyle.{name} must be an int >= 50, got {getattr(self, name)!r}")
        if not (self.cell > 0 and 0 <= self.elevation_deg < 60):
            raise ConfigError("SnapshotStyle: cell must be > 0 and elevation_deg in [0, 60)")

    @property
    def size_px(self) -> tuple[int, int]:
        """(width, height) of the PNG in pixels."""
        return self.panels * self.panel_width_px, self.height_px


LIGHT = np.array([-0.45, -0.75, 0.85]) / np.linalg.norm([-0.45, -0.75, 0.85])  # toward the key light
GROUND = np.array([0.90, 0.91, 0.93])
SHADOW = np.array([0.74, 0.75, 0.78])
FOOT_COLORS = {"left": "#2a6fdb", "right": "#e0457b"}
COM_COLOR, PUSH_COLOR = "#f28e2b", "#d62728"


def write_snapshots(run_dir: str | Path, style: SnapshotStyle = SnapshotStyle()) -> Path:
    """Render `run_dir/snapshots.png`: side views of the robot at evenly spaced instants of the run."""
    run = load_run(run_dir)
    scene = visual_scene(run.robot.name, style.cell)
    rows = _snapshot_rows(run, style.panels)
    poses = scene.body_poses(run.robot, run.configurations(rows))
    height = scene.standing_height(run.robot)
    width_px, height_px = style.size_px
    fig = Figure(figsize=(width_px / style.dpi, height_px / style.dpi), dpi=style.dpi)
    top = 1 - 30 / height_px
    fig.text(0.008, 1 - 15 / height_px, run.title(), ha="left", va="center", fontsize=10, color="#333333")
    view = _View(np.radians(style.elevation_deg))
    span_v = 1.22 * height
    span_u = span_v * (style.panel_width_px / (height_px * top))
    for p, i in enumerate(rows):
        ax = fig.add_axes((p / style.panels, 0, 1 / style.panels, top))
        center = run.columns["base_x"][i]
        ax.set_xlim(center - span_u / 2, center + span_u / 2)
        ax.set_ylim(-0.12 * height, span_v - 0.12 * height)
        ax.set_axis_off()
        _draw_panel(ax, run, scene, view, poses[p], i, height)
        if p:
            fig.add_artist(Line2D([p / style.panels] * 2, [0.03, top - 0.02], color="#e3e5e8", lw=1.0))
    out = run.path / "snapshots.png"
    save_figure(fig, out, dpi=style.dpi, facecolor="white")
    return out


def _snapshot_rows(run: RunLog, panels: int) -> np.ndarray:
    """Rows at evenly spaced instants; the interior instant nearest the push (if any) moves onto it."""
    t = run.t
    times = np.linspace(t[0], t[-1], panels)
    push = run.summary.get("push")
    if push is not None and panels >= 3 and t[0] <= push["time_s"] <= t[-1]:
        times[1 + np.argmin(np.abs(times[1:-1] - push["time_s"]))] = push["time_s"] + push["duration_s"] / 2
    return np.array([np.argmin(np.abs(t - s)) for s in times])


class _View:
    """Orthographic camera on the robot's right side (-y), `elevation` above the horizon: x to the right."""

    def __init__(self, elevation: float):
        self.depth = np.array([0.0, np.cos(elevation), -np.sin(elevation)])
        self.up = np.array([0.0, np.sin(elevation), np.cos(elevation)])

    def project(self, p: np.ndarray) -> np.ndarray:
        return np.stack([p[..., 0], p @ self.up], axis=-1)


def _draw_panel(ax, run: RunLog, scene: VisualScene, view: _View, poses: np.ndarray, row: int, height: float) -> None:
    vertices = scene.world_vertices(poses)
    _draw_ground(ax, run, view)
    ax.add_collection(
        PolyCollection(_shadow(scene, vertices, view), facecolors=SHADOW, edgecolors="none", antialiaseds=False),
        autolim=False,
    )
    polygons, colors = _shaded_triangles(scene, vertices, view)
    ax.add_collection(PolyCollection(polygons, facecolors=colors, edgecolors=colors, linewidths=0.25), autolim=False)
    com = np.stack([run.columns[f"com_{a}"][: row + 1] for a in "xyz"], axis=1)
    trace = view.project(com)
    ax.plot(trace[:, 0], trace[:, 1], color=COM_COLOR, lw=1.4, alpha=0.9, solid_capstyle="round")
    ax.plot(*trace[-1], "o", ms=5, mfc=COM_COLOR, mec="white", mew=1.0)
    _draw_push(ax, run, view, row, height)
    ax.text(
        0.05,
        0.975,
        f"t = {run.t[row]:.1f} s",
        transform=ax.transAxes,
        ha="left",
        va="top",
        fontsize=11,
        color="#222222",
    )


def _draw_ground(ax, run: RunLog, view: _View) -> None:
    """The floor, fading into the background with distance, and the planned footsteps on it."""
    edges = np.concatenate([[-5.0], np.linspace(0.4, 2.5, 16)])
    for k, (near, far) in enumerate(zip(edges[:-1], edges[1:])):
        floor = np.array([[-1e3, near, 0.0], [1e3, near, 0.0], [1e3, far, 0.0], [-1e3, far, 0.0]])
        color = GROUND + (1.0 - GROUND) * k / (len(edges) - 2)
        ax.add_patch(Polygon(view.project(floor), closed=True, facecolor=color, edgecolor=color, lw=0.5))
    length, width = run.robot.sole_length, run.robot.sole_width
    corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * [length / 2, width / 2]
    for x, y, yaw, side in run.summary["footsteps_planned"]:
        c, s = np.cos(yaw), np.sin(yaw)
        xy = corners @ np.array([[c, s], [-s, c]]) + [x, y]
        ax.add_patch(
            Polygon(
                view.project(np.column_stack([xy, np.zeros(4)])),
                closed=True,
                facecolor=FOOT_COLORS[side],
                alpha=0.35,
                edgecolor=FOOT_COLORS[side],
                lw=0.8,
            )
        )


def _shadow(scene: VisualScene, vertices: list[np.ndarray], view: _View) -> np.ndarray:
    """Robot triangles facing the key light, projected onto z = 0 along it."""
    polygons = []
    for v, vis in zip(vertices, scene.visuals):
        tri = v[scene.meshes[vis.mesh].triangles]
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        lit = normal @ LIGHT * np.sign(np.linalg.det(vis.placement[:3, :3])) > 0
        flat = tri[lit] - tri[lit][..., 2:] * (LIGHT / LIGHT[2])
        polygons.append(view.project(flat))
    return np.concatenate(polygons)


def _shaded_triangles(scene: VisualScene, vertices: list[np.ndarray], view: _View):
    """Front-facing triangles, far to near (painter's order), Lambert-shaded under the key light."""
    polygons, colors, depths = [], [], []
    for v, vis in zip(vertices, scene.visuals):
        tri = v[scene.meshes[vis.mesh].triangles]
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        normal *= np.sign(np.linalg.det(vis.placement[:3, :3]))
        area = np.linalg.norm(normal, axis=1)
        front = (normal @ view.depth < 0) & (area > 0)
        n = normal[front] / area[front, None]
        light = 0.38 + 0.62 * np.clip(n @ LIGHT, 0, None) + 0.18 * np.clip(-(n @ view.depth), 0, None)
        colors.append(np.clip(vis.color * light[:, None], 0, 1))
        polygons.append(view.project(tri[front]))
        depths.append(tri[front].mean(axis=1) @ view.depth)
    order = np.argsort(-np.concatenate(depths), kind="stable")
    return np.concatenate(polygons)[order], np.concatenate(colors)[order]


def _draw_push(ax, run: RunLog, view: _View, row: int, height: float) -> None:
    """A red arrow into the torso while the push acts, from the side the force comes from."""
    force = np.array([run.columns[f"push_f{a}"][row] for a in "xyz"])
    if np.linalg.norm(force) == 0:
        return
    torso = _torso_position(run.robot, run.configurations(np.array([row]))[0])
    direction = force / np.linalg.norm(force)
    tip = torso - 0.1 * height * direction
    tail = tip - 0.004 * np.linalg.norm(force) * direction
    ax.add_patch(
        FancyArrowPatch(
            view.project(tail),
            view.project(tip),
            arrowstyle="-|>",
            mutation_scale=18,
            lw=2.5,
            color=PUSH_COLOR,
            zorder=5,
        )
    )
    ax.text(
        0.05,
        0.92,
        f"push {np.linalg.norm(force):.0f} N",
        transform=ax.transAxes,
        ha="left",
        va="top",
        fontsize=10,
        color=PUSH_COLOR,
    )


def _torso_position(robot: Robot, q: np.ndarray) -> np.ndarray:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return data.oMf[robot.frame_id(robot.torso)].translation.copy()
