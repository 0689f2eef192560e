"""The ZMP of (10) without its constant CoM height: the terms of the ZMP rows (11) to first order in the
CoM's vertical motion, about the auxiliary trajectory.

(10) holds the CoM height constant. The ZMP of a motion whose CoM also moves vertically (moments about the
ZMP, the ground at z = 0; ``ideal.motion_zmp``) is, with ``gain`` the M_l gain of (11) on ldot_y (x) or
ldot_x (y),

    x_z = x_c - (z_c xddot_c - g gain ldot) / (g + zddot_c).

Long strides vault the CoM by 2-5 cm at +-2 m/s^2: G1's long-step gait with heel-off, without a simulator,
puts the constant-height ZMP 0.5-2.6 cm from the motion's. About the auxiliary trajectory's CoM height
``zbar``, accelerations ``cbar``, ``zbar_dd`` and angular-momentum rate ``ldot_bar`` (``a = g + zbar_dd``):

    x_z ~ x_c + k_acc xddot_c + k_z z_c + k_zdd zddot_c + k_l ldot + k_0,
    k_acc = -zbar / a,   k_z = -cbar / a,   k_zdd = (zbar cbar - g gain ldot_bar) / a^2,
    k_l = g gain / a,    k_0 = cbar zbar / a - k_zdd zbar_dd,

exact where the motion is the auxiliary one. Constant height: k_acc = -1/eta^2, k_l = gain, the rest 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jismpc.errors import ConfigError
from jismpc.reference import GRAVITY

ZMP_HEIGHTS = ("constant", "varying")
# g + zddot_c is held at >= A_MIN g: where the auxiliary CoM is near free fall the ZMP is undefined (no ground
# force), and those nodes' rows are linearized as if it fell at (1 - A_MIN) g
A_MIN = 0.1


@dataclass(frozen=True)
class ZMPTerms:
    """Per axis (x, y) and node k..k+C-1, each (2, C): the coefficients of the module docstring."""

    k_acc: np.ndarray
    k_z: np.ndarray
    k_zdd: np.ndarray
    k_l: np.ndarray
    k_0: np.ndarray


def constant_height_terms(C: int, eta: float, gains: tuple[float, float]) -> ZMPTerms:
    """(10) as the paper writes it: ``k_acc = -1/eta^2``, ``k_l`` the M_l gains (M_ly for x, M_lx for y)."""
    zero = np.zeros((2, C))
    return ZMPTerms(
        np.full((2, C), -1.0 / eta**2), zero, zero, np.repeat(np.asarray(gains, float)[:, None], C, 1), zero
    )


def varying_height_terms(lin, w: np.ndarray, gains: tuple[float, float]) -> ZMPTerms:
    """The first-order terms at the linearization ``lin`` (C samples) of the auxiliary accelerations ``w`` (C, nv)."""
    C = lin.com.shape[0]
    if w.shape != (C, lin.J_com.shape[2]):
        raise ConfigError(f"w: expected the auxiliary accelerations ({C}, {lin.J_com.shape[2]}), got {w.shape}")
    c_dd = np.einsum("cij,cj->ci", lin.J_com, w) + lin.d_com  # (C, 3)
    l_dot = np.einsum("cij,cj->ci", lin.A_l, w) + lin.d_l
    z, z_dd = lin.com[:, 2], c_dd[:, 2]
    a = np.maximum(GRAVITY + z_dd, A_MIN * GRAVITY)
    out = {name: np.empty((2, C)) for name in ("k_acc", "k_z", "k_zdd", "k_l", "k_0")}
    for axis, (l_row, gain) in enumerate(((1, gains[0]), (0, gains[1]))):
        c = c_dd[:, axis]
        k_zdd = (z * c - GRAVITY * gain * l_dot[:, l_row]) / a**2
        out["k_acc"][axis] = -z / a
        out["k_z"][axis] = -c / a
        out["k_zdd"][axis] = k_zdd
        out["k_l"][axis] = GRAVITY * gain / a
        out["k_0"][axis] = c * z / a - k_zdd * z_dd
    return ZMPTerms(**out)
