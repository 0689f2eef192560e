"""Centroidal feasibility region of JIS-MPC (paper Sect. VI, Proposition 1).

The stability constraint (15) and the ZMP constraints (12) (with the angular-momentum
term neglected, as in the paper's analysis) admit a solution if and only if
``f^k = phi^k - Phi_u M^{-1} mu^k`` lies in the box ``F^k`` of (18), per axis.
``f`` is linear in the CoM state: ``f = a x_c + b xdot_c``.

Usable on its own::

    region = CentroidalFeasibility(C=10, H=20, delta=0.1, com_height=0.65)
    F = region.at(plan, t)             # the box F^k for the plan's ZMP bounds at time t
    F.contains(region.f(com_xy, vel_xy))
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType

import numpy as np

from jismpc import bounds, checks
from jismpc.errors import ConfigError
from jismpc.reference import GRAVITY

KERNELS = (  # what the C++ core computes (jismpc._core), and its NumPy twin (jismpc.reference) as well
    "prediction_matrices",
    "free_evolution",
    "zmp_matrix",
    "zmp_free",
    "dcm_row",
    "dcm_free",
    "anticipative_tail",
    "dcm_zmp_weights",
    "feasibility_bounds",
    "feasibility_state_map",
    "condense",
    "accumulate_lsq",
)


def kernels(module: ModuleType | None = None) -> ModuleType:
    """The module that computes the condensed model: the C++ core (``None``), or a twin with its functions
    (``jismpc.reference``, the NumPy twin the tests check the core against)."""
    if module is None:
        from jismpc import _core

        return _core
    missing = [name for name in KERNELS if not callable(getattr(module, name, None))]
    if not isinstance(module, ModuleType) or missing:
        raise ConfigError(
            f"kernels: expected jismpc._core or a module with {', '.join(KERNELS)}, got {module!r}"
            + (f" (missing {', '.join(missing)})" if isinstance(module, ModuleType) else "")
        )
    return module


@dataclass(frozen=True)
class FeasibilityRegion:
    """``F^k`` of Proposition 1 for x and y: bounds and center (m), each shape (2,)."""

    f_min: np.ndarray
    f_max: np.ndarray

    @property
    def center(self) -> np.ndarray:
        return 0.5 * (self.f_min + self.f_max)

    def margin(self, f: np.ndarray) -> float:
        """Distance from ``f`` to the nearest bound (m); negative outside the region."""
        f = checks.finite_vector("f", f, 2)
        return float(np.min(np.minimum(f - self.f_min, self.f_max - f)))

    def contains(self, f: np.ndarray) -> bool:
        return self.margin(f) >= 0.0


class CentroidalFeasibility:
    """The matrices of (15) and (18) for a control horizon ``C`` and preview ``H`` (steps of ``delta``)."""

    def __init__(self, C: int, H: int, delta: float, com_height: float, kernels_module: ModuleType | None = None):
        if not (isinstance(C, int) and C >= 1):
            raise ConfigError(f"C: expected a positive integer, got {C!r}")
        if not (isinstance(H, int) and H >= C):
            raise ConfigError(f"H: expected an integer >= C = {C}, got {H!r}")
        bounds.HORIZON_NODES.check("H", H)
        if not (np.isfinite(delta) and delta > 0):
            raise ConfigError(f"delta: expected a positive time step, got {delta!r}")
        if not (np.isfinite(com_height) and com_height > 0):
            raise ConfigError(f"com_height: expected a positive height, got {com_height!r}")
        self.C, self.H, self.delta = C, H, float(delta)
        self.eta = float(np.sqrt(GRAVITY / com_height))
        k = kernels(kernels_module)
        self.M = k.zmp_matrix(C, self.delta, self.eta)
        self.Phi_u = k.dcm_row(C, self.delta, self.eta)
        self.a, self.b = k.feasibility_state_map(self.Phi_u, self.M, C, self.delta, self.eta)
        self._y = k.dcm_zmp_weights(self.Phi_u, self.M)
        # x~_u of (14) is linear in the ZMP reference samples: keep its weights.
        self.tail_weights = np.array([k.anticipative_tail(e, C, H, self.delta, self.eta) for e in np.eye(H - C + 1)])

    @property
    def preview(self) -> int:
        """Number of ZMP-box samples (from k) that one region needs: k..k+H."""
        return self.H + 1

    def f(self, com_xy: np.ndarray, com_vel_xy: np.ndarray) -> np.ndarray:
        """``f^k`` of Sect. VI-A from the CoM position and velocity (x, y)."""
        com_xy, com_vel_xy = (
            checks.finite_vector("com_xy", com_xy, 2),
            checks.finite_vector("com_vel_xy", com_vel_xy, 2),
        )
        return self.a * com_xy + self.b * com_vel_xy

    def now(self, lo, hi, z_ref, count: int, com_xy, com_vel_xy) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """The bounds (18) of ``count`` regions from k (:meth:`regions`), f^k now, and the margin: how far the
        CoM (at rest) is inside the border of F^k, in CoM-position units (negative: outside)."""
        f_min, f_max = self.regions(lo, hi, z_ref, count)
        f_now = self.f(com_xy, com_vel_xy)
        return f_min, f_max, f_now, float(np.min(np.minimum(f_now - f_min[0], f_max[0] - f_now))) / self.a

    def regions(self, lo: np.ndarray, hi: np.ndarray, z_ref: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
        """Bounds (18) for ``count`` consecutive times k, k+1, ...: returns f_min, f_max, each (count, 2).

        ``lo``, ``hi``, ``z_ref``: ZMP box bounds and reference sampled at k, k+1, ... (at least
        ``count - 1 + H + 1`` rows, 2 columns).
        """
        need = count + self.H
        for name, arr in (("lo", lo), ("hi", hi), ("z_ref", z_ref)):
            if arr.ndim != 2 or arr.shape[0] < need or arr.shape[1] != 2:
                raise ConfigError(f"{name}: expected shape (>= {need}, 2), got {arr.shape}")
        C, H = self.C, self.H
        win = np.lib.stride_tricks.sliding_window_view
        tail = np.einsum("j,rcj->rc", self.tail_weights, win(z_ref[C:need], H - C + 1, axis=0)[:count])
        lo_w = win(lo[: count - 1 + C], C, axis=0)[:count]  # (count, 2, C)
        hi_w = win(hi[: count - 1 + C], C, axis=0)[:count]
        f_min = tail - lo_w @ self._y
        f_max = tail - hi_w @ self._y
        return f_min, f_max

    def at(self, plan, t: float) -> FeasibilityRegion:
        """``F^k`` at time ``t`` for a footstep plan's moving ZMP box."""
        times = t + self.delta * np.arange(self.H + 1)
        lo, hi = plan.zmp_box(times)
        f_min, f_max = self.regions(lo, hi, plan.zmp_reference(times), 1)
        return FeasibilityRegion(f_min[0], f_max[0])
