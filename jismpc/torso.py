"""The torso task's reference (8) on a turning plan, for JIS-MPC and IS-MPC alike: the standing torso
orientation ``R_0`` turned about the vertical by the plan's heading (:meth:`FootstepPlan.heading_at`)."""

from __future__ import annotations

import numpy as np


def references(R_0: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """``R_ref,i = R_z(psi_i) R_0`` (N, 3, 3) at the N headings ``psi_i`` (``R_0`` exactly where psi_i = 0)."""
    psi = np.asarray(heading, dtype=np.float64).reshape(-1)
    R_z = np.zeros((psi.size, 3, 3))
    R_z[:, 0, 0] = R_z[:, 1, 1] = np.cos(psi)
    R_z[:, 1, 0] = np.sin(psi)
    R_z[:, 0, 1] = -R_z[:, 1, 0]
    R_z[:, 2, 2] = 1.0
    return R_z @ R_0


def turns(heading: np.ndarray) -> np.ndarray:
    """``log3(R_ref,i R_ref,0^T) = (0, 0, psi_i - psi_0)`` (N - 1, 3), i = 1..N-1: the targets of an orientation
    error ``e`` taken against ``R_ref,0``; ``e - turn_i`` is the error to ``R_ref,i`` to first order."""
    psi = np.asarray(heading, dtype=np.float64).reshape(-1)
    out = np.zeros((psi.size - 1, 3))
    out[:, 2] = psi[1:] - psi[0]
    return out
