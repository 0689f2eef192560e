"""What a closed loop reports after each control period, whether DART (`jismpc.sim.dart`) or the ideal
loop (`jismpc.sim.ideal`), and the one fall test both apply."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from jismpc.errors import ConfigError

MIN_NORMAL_FORCE = 1e-6  # N; below this a foot is not considered loaded


@dataclass(frozen=True)
class Measurement:
    """What the loop measures after a step (world frame, SI units).

    In DART, zmp comes from the ground contact forces (NaN without contact) and foot_forces holds
    the total ground force on each sole ("left", "right"), both averaged over the DART sub-steps of
    the control period that just ended; in the ideal loop zmp is the one the commanded motion needs
    and the split between the feet is not measured (NaN). push_active tells whether the push acted.
    zmp_outside_soles is the ZMP's distance outside the soles on the ground (0 inside): in DART the
    largest over the sub-steps, each sub-step's contact ZMP against the soles where DART detected its
    contacts (before that step moved them; a sole sliding 0.7 rad/s moves its corners 0.2 mm a period).
    """

    t: float
    zmp: np.ndarray
    contact_normal_force: float
    feet_in_contact: tuple[bool, bool]
    base_pos: np.ndarray
    base_rpy: np.ndarray
    com: np.ndarray
    push_active: bool
    foot_forces: dict[str, np.ndarray]
    zmp_outside_soles: float


def fall_detected(base_z: float, base_z0: float, torso_up_z: float, height_ratio: float, tilt_deg: float) -> bool:
    """Base below ``height_ratio`` of its start height, or torso tilted beyond ``tilt_deg`` (``torso_up_z``:
    the z component of the torso's z axis); a non-finite state counts as a fall."""
    if not (np.isfinite(base_z) and np.isfinite(torso_up_z)):
        return True
    tilt = np.degrees(np.arccos(np.clip(torso_up_z, -1.0, 1.0)))
    return bool(base_z < height_ratio * base_z0 or tilt > tilt_deg)


def check_fall_limits(owner: str, height_ratio: float, tilt_deg: float) -> None:
    """Validate the two limits of :func:`fall_detected` of config ``owner`` (ConfigError naming the field)."""
    if not 0 < height_ratio < 1:
        raise ConfigError(f"{owner}.fall_height_ratio must be in (0, 1), got {height_ratio!r}")
    if not 0 < tilt_deg < 180:
        raise ConfigError(f"{owner}.fall_tilt_deg must be in (0, 180), got {tilt_deg!r}")


def ground_zmp(wrench: np.ndarray) -> np.ndarray:
    """ZMP on the ground plane z = 0 from the ground wrench (f, tau) about the world origin: the
    point where the horizontal moment vanishes; NaN without a normal force."""
    f, tau = wrench[:3], wrench[3:]
    if f[2] <= MIN_NORMAL_FORCE:
        return np.full(2, np.nan)
    return np.array([-tau[1] / f[2], tau[0] / f[2]])


def wrench_of_force(p: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(f, p x f): a point force as a wrench about the origin (np.cross's arithmetic, without its overhead)."""
    (px, py, pz), (fx, fy, fz) = p.tolist(), f.tolist()
    return np.array([fx, fy, fz, py * fz - pz * fy, pz * fx - px * fz, px * fy - py * fx])


def sole_corners(position: np.ndarray, rotation: np.ndarray, length: float, width: float) -> np.ndarray:
    """The ground projections (4 x 2) of the corners of a sole frame's length x width rectangle."""
    half = rotation[:2, :2] * (np.array([length, width]) / 2)
    return position[:2] + np.array([(1, 1), (1, -1), (-1, -1), (-1, 1)], dtype=np.float64) @ half.T


def zmp_outside(zmp: np.ndarray, corners: list[np.ndarray]) -> float:
    """Distance (m) of ``zmp`` outside the convex hull of the soles' ``corners`` (0 inside, and 0 with a
    NaN ZMP or no sole)."""
    if not corners or not np.all(np.isfinite(zmp)):
        return 0.0
    return distance_outside_hull(zmp, np.concatenate(corners))


def distance_outside_hull(p: np.ndarray, pts: np.ndarray) -> float:
    """Distance from ``p`` to the convex hull of 2-D points ``pts`` (0 inside), in plain float
    arithmetic (a handful of points per step: NumPy's per-call overhead dominated)."""
    px, py = (float(c) for c in p)
    hull = _convex_hull(pts)
    inside, best = len(hull) >= 3, math.inf
    for (ax, ay), (bx, by) in zip(hull, hull[1:] + hull[:1]):
        ex, ey = bx - ax, by - ay
        if ex * (py - ay) - ey * (px - ax) < 0:
            inside = False
        length2 = ex * ex + ey * ey
        s = min(max(((px - ax) * ex + (py - ay) * ey) / length2, 0.0), 1.0) if length2 > 0 else 0.0
        dx, dy = px - (ax + s * ex), py - (ay + s * ey)
        best = min(best, math.sqrt(dx * dx + dy * dy))
    return 0.0 if inside else best


def _convex_hull(pts: np.ndarray) -> list[tuple[float, float]]:
    """Counter-clockwise convex hull (monotone chain) of 2-D points, as (x, y) tuples."""
    points = sorted(set(map(tuple, pts.round(12).tolist())))
    if len(points) < 3:
        return points

    def half(points):
        out = []
        for p in points:
            while (
                len(out) >= 2
                and ((out[-1][0] - out[-2][0]) * (p[1] - out[-2][1]) - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0]))
                <= 0
            ):
                out.pop()
            out.append(p)
        return out

    lower, upper = half(points), half(points[::-1])
    return lower[:-1] + upper[:-1]
