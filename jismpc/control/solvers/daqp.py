"""DAQP (a dual active-set method, dense) on the condensed QP, hot-started from the previous active set.

By default (``eliminate_equalities``) DAQP sees the QP on the null space of its equality rows
(:mod:`.nullspace`): DAQP spends 4-5 ms on the 86-116 equality rows of a JIS-MPC QP (with its own
``eq_reduction`` setting too), which the reduction replaces by 2-3 ms of LAPACK and BLAS
(docs/solvers.md, "Equalities eliminated"). Without it every row of ``A`` is passed: equalities carry
DAQP's IMMUTABLE|ACTIVE sense, inactive rows (no finite bound) infinite bounds. Each QP is one call of
``daqp.solve``: DAQP's ``Model`` workspace, meant for a sequence of problems, spends 1 ms in its
``update`` on a reduced JIS-MPC QP that ``daqp.solve`` sets up and solves in 0.2 ms. The hot start
marks the rows whose multipliers in ``y0`` (the previous solution's) are nonzero as active at the side
of their sign, which is how DAQP is warm-started: from a working set, not from a primal point.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .base import DenseQP, QPSolution, QPSolver, residuals, validate
from .nullspace import eliminate, one_blas_thread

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
    multiplier of ``y0`` this large (relative to the largest) marks its row active in the hot start;
    ``eliminate_equalities``: solve on the equalities' null space (:mod:`.nullspace`)."""

    primal_tol: float = 1e-6
    dual_tol: float = 1e-12
    iter_limit: int = 2000
    hot_tol: float = 1e-9
    eliminate_equalities: bool = True
    hot_start: bool = True

    def __post_init__(self):
        validate(
            self,
            positive=("primal_tol", "dual_tol"),
            nonnegative=("hot_tol",),
            counts=("iter_limit",),
            flags=("eliminate_equalities", "hot_start"),
        )


def _finite(flag: int, x: np.ndarray, y: np.ndarray) -> bool:
    """DAQP solved, and its primal and dual answers are finite."""
    return flag > 0 and bool(np.all(np.isfinite(x)) and np.all(np.isfinite(y)))


class DAQPAdapter(QPSolver):
    name, package, Settings = "daqp", "daqp", DAQPSettings
    cold_retries = 0  # hot starts DAQP could not use, solved again cold

    def _setup(self, qp: DenseQP) -> None:
        self._update(qp)

    def _update(self, qp: DenseQP) -> None:
        self._qp = qp

    def _load(self, qp: DenseQP, eq: np.ndarray) -> None:
        """The arrays DAQP is called on for ``qp``, whose rows ``eq`` are equalities."""
        H, g, A = (np.ascontiguousarray(x, dtype=float) for x in (qp.H, qp.g, qp.A))
        hi, lo = np.ascontiguousarray(qp.hi, dtype=float), np.ascontiguousarray(qp.lo, dtype=float)
        self._rows = A.shape[0]  # the multipliers returned: of these rows, not of the padding below
        if not A.shape[0]:  # DAQP needs a row: an inactive one (an equality-only QP reduced to none)
            A, lo, hi, eq = np.zeros((1, A.shape[1])), np.array([-np.inf]), np.array([np.inf]), np.zeros(1, dtype=bool)
        self._data, self._eq, self._active_ok = (H, g, A, hi, lo), eq, np.isfinite(lo) | np.isfinite(hi)

    def _sense(self, y0: np.ndarray | None) -> np.ndarray:
        sense = np.zeros(self._eq.size, dtype=np.int32)
        if y0 is not None:
            tol = self.settings.hot_tol * (1.0 + np.abs(y0).max(initial=0.0))
            sense[y0 > tol] = _ACTIVE
            sense[y0 < -tol] = _ACTIVE | _LOWER
        sense[~self._active_ok] = 0  # never active
        sense[self._eq] = _EQUALITY
        return sense

    def _run(self, y0, time_limit_s: float):
        st = self.settings
        x, _, flag, info = self.lib.solve(
            *self._data,
            self._sense(y0),
            primal_tol=st.primal_tol,
            dual_tol=st.dual_tol,
            iter_limit=st.iter_limit,
            time_limit=time_limit_s,
        )
        return np.asarray(x, dtype=float), np.asarray(info["lam"], dtype=float)[: self._rows], int(flag), info

    def _solve(self, x0, y0) -> QPSolution:
        with one_blas_thread():
            return self._solve_here(x0, y0)

    def _solve_here(self, x0, y0) -> QPSolution:
        t0 = time.perf_counter()
        qp, reduced = self._qp, None
        y0 = y0 if self.settings.hot_start else None
        if self.settings.eliminate_equalities:
            reduced = eliminate(qp)
            if reduced is None:  # equalities no point meets
                return self._unsolved("primal infeasible", np.zeros(self.n), x0, t0, 0)
            self._load(reduced, np.zeros(reduced.lo.size, dtype=bool))
            y0 = None if y0 is None else y0[reduced.rows.ineq]
        else:
            self._load(qp, qp.lo == qp.hi)
        limit = self.time_limit_ms * 1e-3
        if limit:  # what is left of it after the reduction
            limit = max(limit - (time.perf_counter() - t0), 1e-9)
        x, y, flag, info = self._run(y0, limit)
        if y0 is not None and not _finite(flag, x, y):
            # a hot-start working set DAQP could not use (G1's heel-off rows: a singular one, "solved" with
            # NaNs on 23 of 300 recorded long-step QPs): solved again from the equalities alone
            self.cold_retries += 1
            x, y, flag, info = self._run(None, limit)
        status = _STATUS.get(flag, f"exitflag {flag}")
        if flag > 0 and not _finite(flag, x, y):  # "solved" with NaN in x or the multipliers
            status = "solved with non-finite values"
        if bad := self._unsolved(status, x, x0, t0, int(info["iterations"])):
            return bad
        if reduced is not None:
            x = reduced.x(x)
            y = reduced.y(qp, x, y)
        prim, dual = residuals(qp, x, y)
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
