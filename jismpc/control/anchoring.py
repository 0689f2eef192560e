"""The task prediction (8) anchored to the auxiliary trajectory (``MPCParams.prediction="anchored"``).

The paper predicts a task ``r`` over the horizon with the double integrator (8) in task space, its
acceleration ``J(q̄^i) ν̇^i + J̇ ν̄^i`` held for δ from the measured state. The auxiliary trajectory it is
linearized about follows the double integrator (7) in *joint* space, and along it the two differ: the
task's acceleration is not constant while the joints' is. On G1's 0.4 m/s gait the free response of (8)
is 2-10 cm from the auxiliary trajectory's own soles at the horizon's far nodes (docs/walking-region.md).

Anchoring keeps (8)'s sensitivities ``K`` (Psi, Psi_v, ...) and replaces its value at the linearization
point by the auxiliary trajectory's exact one: ``R(w) = R_aux + K (J w + d) - K (J w̄ + d)``, i.e. the
prediction gains the *defect* ``R_aux - R_(8)(w̄)``, per node. It is exact at ``w = w̄`` and first order
off it, and every task, the ZMP and DCM rows and the contacts get it alike, so they stay consistent.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def split(lin, C: int) -> tuple:
    """A :class:`~jismpc.model.robot.Linearization` of the auxiliary samples k..k+C into the samples k..k+C-1 (where the accelerations
    act, (7)) and the nodes k+1..k+C (where the tasks are predicted)."""
    cls = type(lin)  # jismpc.model.robot.Linearization
    return (
        cls(**{name: value[:C] for name, value in lin.__dict__.items()}),
        cls(**{name: value[1 : C + 1] for name, value in lin.__dict__.items()}),
    )


def defect(
    K: np.ndarray, J: np.ndarray, d: np.ndarray, w: np.ndarray, free: np.ndarray, exact: np.ndarray
) -> np.ndarray:
    """``exact - (free + K (J w + d))`` (C, m): how far (8) from the same start, driven by the auxiliary
    accelerations ``w`` (C, nv), lands from the auxiliary trajectory's values ``exact`` at the nodes."""
    return exact - free - K @ (np.einsum("cij,cj->ci", J, w) + d)


def velocities(J: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Task velocities ``J[i] v[i]`` (C, m) at the nodes."""
    return np.einsum("cij,cj->ci", J, v)


def orientation_errors(R: np.ndarray, R_ref: np.ndarray) -> np.ndarray:
    """``log3(R[i] R_ref[i]^T)`` (C, 3): the torso task's error at each node (``R_ref`` (3, 3): one for all)."""
    return np.array([pin.log3(Ri @ Ti.T) for Ri, Ti in zip(R, np.broadcast_to(R_ref, np.shape(R)), strict=True)])


def sole_poses(pos: np.ndarray, rot: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """The sole task (8)'s 6-D value at each node: its position, and its orientation error to a flat sole at
    that node's ``yaw``."""
    out = np.empty((len(pos), 6))
    out[:, :3] = pos
    for i, (R, y) in enumerate(zip(rot, yaw)):
        out[i, 3:] = pin.log3(R @ pin.rpy.rpyToMatrix(0.0, 0.0, float(y)).T)
    return out
