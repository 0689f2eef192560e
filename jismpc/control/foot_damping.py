"""Stance-foot damping (beyond the paper): the ankle joints turn a landed sole that has rolled onto an edge back
flat, ``alpha = -(kp theta + kd omega)`` about the world's x and y axes (theta: the sole's tilt from flat at its
own yaw, omega: its angular velocity), added to JIS-MPC's joint accelerations after the QP.

Why (docs/walking-region.md, section 10): (17) feeds the tilt back too, but the QP spreads that correction over
every joint and the base, as if the sole could turn on the ground. A sole resting on its edge turns about that
edge, and only its ankle can turn it: with kinematic joints and a narrow sole (G1's, 7.5 cm) the sole otherwise
rocks between its side edges and the walk falls. A sole flat on the ground (the ideal loop) gets nothing.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from jismpc.errors import ConfigError


def check_gains(gains) -> tuple[float, float] | None:
    """``MPCParams.foot_damping``: None (off) or ``(kp, kd)``, both finite and >= 0 (1/s^2, 1/s)."""
    if gains is None:
        return None
    try:
        kp, kd = (float(g) for g in gains)
    except (TypeError, ValueError):
        raise ConfigError(f"foot_damping: expected None or (kp, kd), got {gains!r}") from None
    if not (np.isfinite(kp) and np.isfinite(kd) and kp >= 0 and kd >= 0):
        raise ConfigError(f"foot_damping: expected kp, kd >= 0 (1/s^2, 1/s), got {gains!r}")
    return kp, kd


def ankle_columns(robot, sole: str) -> np.ndarray:
    """The velocity indices of the two joints nearest to ``sole`` on its chain (the ankle's two axes)."""
    model = robot.model
    joint = model.frames[robot.frame_id(sole)].parentJoint
    columns = []
    while len(columns) < 2 and joint > 1:  # 1: the free flyer
        columns.append(model.joints[joint].idx_v)
        joint = model.parents[joint]
    if len(columns) < 2:
        raise ConfigError(f"foot_damping: {sole} needs two joints between it and the base")
    return np.array(columns)


def tilt(R: np.ndarray) -> np.ndarray:
    """The world rotation vector (3,) from a flat sole at R's own yaw to ``R`` (the orientation error of
    jismpc.control.contacts._sole_pose, at the sole's own yaw)."""
    return pin.log3(R @ pin.rpy.rpyToMatrix(0.0, 0.0, np.arctan2(R[1, 0], R[0, 0])).T)


def ankle_accelerations(gains, R: np.ndarray, J: np.ndarray, v: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """The accelerations (2,) of the ankle joints ``columns`` that give the sole (rotation ``R``, frame Jacobian
    ``J`` (6, nv), LOCAL_WORLD_ALIGNED) the angular acceleration ``-(kp theta + kd omega)`` about x and y."""
    kp, kd = gains
    omega = J[3:5] @ v
    alpha = -(kp * tilt(R)[:2] + kd * omega)
    return np.linalg.lstsq(J[3:5][:, columns], alpha, rcond=None)[0]
