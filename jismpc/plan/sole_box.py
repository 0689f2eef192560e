"""The world-aligned ZMP box that fits a turned sole (the moving box of paper IV-A on a turning plan).

The controllers constrain the ZMP to an axis-aligned box. A sole of half-sizes (A, B) turned by psi, less a
margin m on every edge, holds a centered axis-aligned box of half-sizes (a, b) if and only if

    a |cos psi| + b |sin psi| <= A - m   and   a |sin psi| + b |cos psi| <= B - m

(the box's corners, seen in the sole's frame). :func:`fitted_box` keeps the preset's box where it fits and
otherwise scales it down, same aspect ratio, to the largest box of that shape that does: one scale
``k = min(1, (A - m) / (a c + b s), (B - m) / (a s + b c))``, unique, and the preset's box exactly whenever it
fits (at psi = 0 in particular, so a straight plan's box is unchanged bit for bit). A box side under
:data:`MIN_BOX_SIDE` is refused by the plan (jismpc.plan.footstep_plan), naming the footprint.
"""

from __future__ import annotations

import math

import numpy as np

MIN_BOX_SIDE = 0.01  # m: a fitted box with a side under 1 cm leaves the ZMP nowhere to go; the plan refuses it
_TOL = 1e-12  # m: a box this far past the sole's usable edge still counts as fitting (the presets' own check)


def usable_half(sole_size, margin: float) -> np.ndarray:
    """Half-sizes (2,) of the sole less ``margin`` on every edge: where the box may reach."""
    return np.asarray(sole_size, dtype=np.float64) / 2.0 - margin


def reach(box_size, yaw: float) -> np.ndarray:
    """Half-extents (2,) of a world-aligned box of size ``box_size`` seen along the axes of a sole turned by ``yaw``."""
    a, b = np.asarray(box_size, dtype=np.float64) / 2.0
    c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
    return np.array([a * c + b * s, a * s + b * c])


def fits(box_size, sole_size, yaw: float, margin: float = 0.0) -> bool:
    """Whether the world-aligned box fits inside the sole turned by ``yaw`` with ``margin`` on every edge."""
    return bool(np.all(reach(box_size, yaw) <= usable_half(sole_size, margin) + _TOL))


def fitted_box(box_size, sole_size, yaw: float, margin: float = 0.0) -> np.ndarray:
    """The box (2,) of the footprint at ``yaw``: ``box_size`` itself (the same array's values) if it fits, else
    ``box_size`` scaled down to the largest box of its aspect ratio inside the turned sole less ``margin``."""
    box = np.asarray(box_size, dtype=np.float64)
    if fits(box, sole_size, yaw, margin):
        return box.copy()
    k = float(np.min(np.maximum(usable_half(sole_size, margin), 0.0) / reach(box, yaw)))
    return min(k, 1.0) * box


def corners(center, box_size) -> np.ndarray:
    """The four corners (4, 2) of a world-aligned box of size ``box_size`` centered at ``center``."""
    h = np.asarray(box_size, dtype=np.float64) / 2.0
    return np.asarray(center, dtype=np.float64) + h * np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]])


def inside_sole(points, center, yaw: float, sole_size, margin: float = 0.0, tol: float = 1e-12) -> np.ndarray:
    """Whether each point (N, 2) lies inside the sole centered at ``center``, turned by ``yaw``, less ``margin``."""
    c, s = math.cos(yaw), math.sin(yaw)
    local = (np.asarray(points, dtype=np.float64) - np.asarray(center, dtype=np.float64)) @ np.array([[c, -s], [s, c]])
    return np.all(np.abs(local) <= usable_half(sole_size, margin) + tol, axis=-1)
