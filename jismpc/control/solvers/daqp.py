"""DAQP (a dual active-set method, dense) on the condensed QP, hot-started from the previous active set.

DAQP's ``Model`` is its workspace for a sequence of similar problems (memory allocated once in
``setup``, no allocation in ``solve``; DAQP's recommended interface for real-time use). Every row of
``A`` is passed each time, so the shape never changes: equalities carry DAQP's IMMUTABLE|ACTIVE sense,
inactive rows (no finite bound) infinite bounds, and the hot start marks the rows whose multipliers in
``y0`` (the previous solution's) are nonzero as active at the side of their sign, which is how DAQP
is warm-started: from a working set, not from a primal point.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .base import DenseQP, QPSolution, QPSolver, residuals, validate

_STATUS = {
    1: "solved",
    2: "solved",
    -1: "primal infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration limit",
    -5: "nonconvex",
    -6: "overdetermined initial active set",
    -7: "time limit",
}
_EQUALITY, _ACTIVE, _LOWER = 5, 1, 2  # DAQP sense bits: IMMUTABLE|ACTIVE, ACTIVE, LOWER


@dataclass(frozen=True)
class DAQPSettings:
    """DAQP settings (its names; its defaults but for an explicit iteration limit). ``hot_tol``: a
    multiplier of ``y0`` this large (relative to the largest) marks its row active in the hot start."""

    primal_tol: float = 1e-6
    dual_tol: float = 1e-12
    iter_limit: int = 2000
    hot_tol: float = 1e-9

    def __post_init__(self):
        validate(self, positive=("primal_tol", "dual_tol"), nonnegative=("hot_tol",), counts=("iter_limit",))


class DAQPAdapter(QPSolver):
    name, package, Settings = "daqp", "daqp", DAQPSettings
    _model, cold_retries = None, 0  # cold_retries: hot starts DAQP could not use, solved again cold

    def _data(self, qp: DenseQP):
        self._qp = qp
        self._eq = qp.lo == qp.hi
        return (
            np.ascontiguousarray(qp.H, dtype=float),
            np.ascontiguousarray(qp.g, dtype=float),
            np.ascontiguousarray(qp.A, dtype=float),
            np.ascontiguousarray(qp.hi, dtype=float),
            np.ascontiguousarray(qp.lo, dtype=float),
        )

    def _setup(self, qp: DenseQP) -> None:
        H, g, A, hi, lo = self._data(qp)
        self._model = self.lib.Model()
        self._model.setup(H, g, A, hi, lo, self._sense(None))
        s = self.settings
        self._model.settings = dict(
            primal_tol=s.primal_tol, dual_tol=s.dual_tol, iter_limit=s.iter_limit, time_limit=self.time_limit_ms * 1e-3
        )

    def _update(self, qp: DenseQP) -> None:
        H, g, A, hi, lo = self._data(qp)
        self._model.update(H=H, f=g, A=A, bupper=hi, blower=lo)

    def _sense(self, y0: np.ndarray | None) -> np.ndarray:
        sense = np.zeros(self._eq.size, dtype=np.int32)
        if y0 is not None:
            tol = self.settings.hot_tol * (1.0 + np.abs(y0).max(initial=0.0))
            sense[y0 > tol] = _ACTIVE
            sense[y0 < -tol] = _ACTIVE | _LOWER
        sense[~(np.isfinite(self._qp.lo) | np.isfinite(self._qp.hi))] = 0  # never active
        sense[self._eq] = _EQUALITY
        return sense

    def _run(self, y0):
        self._model.update(sense=self._sense(y0))
        x, _, flag, info = self._model.solve()
        return np.asarray(x, dtype=float), int(flag), info

    def _solve(self, x0, y0) -> QPSolution:
        t0 = time.perf_counter()
        if self.time_limit_ms * 1e-3 != self._model.settings["time_limit"]:
            self._model.settings = dict(time_limit=self.time_limit_ms * 1e-3)
        x, flag, info = self._run(y0)
        if y0 is not None and not (flag > 0 and np.all(np.isfinite(x))):
            # a hot-start working set DAQP could not use (G1's heel-off rows: a singular one, "solved" with
            # NaNs on 23 of 300 recorded long-step QPs): solved again from the equalities alone
            self.cold_retries += 1
            x, flag, info = self._run(None)
        if bad := self._unsolved(_STATUS.get(int(flag), f"exitflag {int(flag)}"), x, x0, t0, int(info["iterations"])):
            return bad
        y = np.asarray(info["lam"], dtype=float)
        prim, dual = residuals(self._qp, x, y)
        return QPSolution(
            x=x,
            y=y,
            status="solved",
            ok=True,
            iterations=int(info["iterations"]),
            prim_res=prim,
            dual_res=dual,
            solve_ms=1e3 * (time.perf_counter() - t0),
            polished=True,
        )
