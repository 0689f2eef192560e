"""The torso task's reference (8) on a turning plan, for JIS-MPC and IS-MPC alike: the standing torso
orientation ``R_0`` turned about the vertical by the plan's heading (:meth:`FootstepPlan.heading_at`);
and JIS-MPC's angular-momentum reference (9) on it, the whole body turning at the heading's rate."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

# s, the half-width of the central differences of the heading (its swing time law is smooth over it)
RATE_STEP = 1e-4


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


def heading_rates(heading_at: Callable[[np.ndarray], np.ndarray], times: np.ndarray) -> np.ndarray:
    """``psi_dot`` (N,) at N times by central differences of ``heading_at`` (exactly 0 where the heading is 0)."""
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    psi = heading_at(np.concatenate([t + RATE_STEP, t - RATE_STEP]))
    return (psi[: t.size] - psi[t.size :]) / (2.0 * RATE_STEP)


def momentum_references(model: pin.Model, data: pin.Data, q: np.ndarray, rate: np.ndarray) -> np.ndarray:
    """``l_ref,i = (0, 0, I_zz(q) psi_dot_i)`` (N, 3), ``I_zz`` the zz entry of the centroidal composite
    rigid-body inertia at the measured ``q`` (``pin.ccrba``, once per step; ``data`` is overwritten);
    exactly 0, without the call, where every rate is 0."""
    out = np.zeros((np.size(rate), 3))
    if np.any(rate):
        pin.ccrba(model, data, q, np.zeros(model.nv))
        out[:, 2] = data.Ig.inertia[2, 2] * np.asarray(rate, dtype=np.float64).reshape(-1)
    return out
