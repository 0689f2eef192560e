"""OSQP (ADMM, sparse) on the condensed QP: one workspace on a fixed pattern, values updated in place.

Configured as OSQP's documentation recommends for a sequence of related QPs: the workspace is set up
once and afterwards only ``update``d (no refactorisation of the pattern), every solve warm-started from
the previous primal-dual pair, ``adaptive_rho`` on a fixed iteration interval (reproducible, where the
default interval is a fraction of the setup time), and solution polishing on so that an ADMM answer at
a moderate ``eps`` becomes the exact optimum of its active set.
"""

from __future__ import annotations

import signal
import threading
import time
from dataclasses import asdict, dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from .base import DenseQP, QPSolution, QPSolver, failed, validate

_SIGINT = int(osqp.SolverStatus.OSQP_SIGINT)


def solve_passing_interrupts(solver: osqp.OSQP):
    """``solver.solve()`` with SIGINT held back until it returns, then raised as KeyboardInterrupt as usual.
    OSQP replaces the SIGINT handler while it solves: a Ctrl-C (or the command line's SIGTERM handler's)
    arriving then was either reported as the status "interrupted" (taken for a failed QP) or, past OSQP's
    last check (its polishing), lost, and the walk went on (1 in 4-6 interrupted walks on a loaded machine).
    Blocked in this thread, the signal stays pending and reaches Python's handler once the solve is done."""
    if threading.current_thread() is not threading.main_thread():  # signals go to the main thread only
        res = solver.solve(raise_error=False)
    else:
        held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            res = solver.solve(raise_error=False)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)
    if int(res.info.status_val) == _SIGINT:
        raise KeyboardInterrupt
    return res


_OK = {"solved", "solved inaccurate"}


@dataclass(frozen=True)
class OSQPSettings:
    """OSQP settings (names as OSQP's). ``scaling`` 0: Ruiz equilibration made OSQP slower and less
    accurate on the condensed JIS-MPC QP (its weights span 1e-5 .. 5e2)."""

    eps_abs: float = 1e-5
    eps_rel: float = 1e-5
    max_iter: int = 4000
    rho: float = 0.1
    sigma: float = 1e-6
    adaptive_rho: bool = True
    adaptive_rho_interval: int = 25
    polishing: bool = True
    polish_refine_iter: int = 3
    scaling: int = 0
    check_termination: int = 5

    def __post_init__(self):
        validate(
            self,
            nonnegative=(
                "eps_abs",
                "eps_rel",
                "rho",
                "sigma",
                "adaptive_rho_interval",
                "polish_refine_iter",
                "scaling",
                "check_termination",
            ),
            counts=("max_iter",),
        )


class OSQPAdapter(QPSolver):
    """OSQP on the upper triangle of ``H`` (dense) and the nonzeros of ``A`` (the first QP's, or ``A_mask``).

    A later QP with a nonzero outside that pattern sets the workspace up anew on the union (counted
    in ``resetups``); so does a workspace OSQP refused to update."""

    name = "osqp"

    Settings = OSQPSettings

    def __init__(self, settings: OSQPSettings | None = None, A_mask: np.ndarray | None = None):
        super().__init__(settings)
        self._mask = None if A_mask is None else np.asarray(A_mask, dtype=bool)
        self._solver: osqp.OSQP | None = None
        self.resetups = 0
        self._inf = osqp.constant("OSQP_INFTY")

    def _kwargs(self) -> dict:
        kw = asdict(self.settings)
        kw.update(
            warm_starting=True, verbose=False, time_limit=self.time_limit_ms * 1e-3 if self.time_limit_ms else 1e10
        )
        return kw

    def _setup(self, qp: DenseQP) -> None:
        mask = qp.A != 0 if self._mask is None else self._mask | (qp.A != 0)
        self._mask = mask
        cols, rows = np.tril_indices(self.n)
        self._P_idx = (rows, cols)
        self._P = sp.csc_matrix((qp.H[rows, cols], (rows, cols)), shape=(self.n, self.n))
        self._P.sort_indices()
        A = sp.csc_matrix(np.where(mask, 1.0, 0.0))
        A.sort_indices()
        self._A_idx = (A.indices, np.repeat(np.arange(self.n), np.diff(A.indptr)))
        self._Px = np.ascontiguousarray(qp.H[self._P_idx])
        self._Ax = np.ascontiguousarray(qp.A[self._A_idx])
        self._P.data[:] = self._Px
        A.data[:] = self._Ax
        self._A = A
        self._q, self._lo, self._hi = qp.g.copy(), self._clip(qp.lo), self._clip(qp.hi)
        self._solver, self._limit = osqp.OSQP(), self.time_limit_ms
        try:
            self._solver.setup(self._P, self._q, A, self._lo, self._hi, **self._kwargs())
            self._why = ""
        except (osqp.OSQPException, ValueError) as exc:  # a KKT matrix OSQP cannot factor (H not convex)
            self._solver, self._why = None, f"OSQP setup failed ({type(exc).__name__} {exc}; KKT not factorizable)"

    def _clip(self, b: np.ndarray) -> np.ndarray:
        return np.clip(b, -self._inf, self._inf)

    def _update(self, qp: DenseQP) -> None:
        if np.any((qp.A != 0) & ~self._mask) or self._solver is None:
            self.resetups += 1
            return self._setup(qp)
        self._Px[:] = qp.H[self._P_idx]
        self._Ax[:] = qp.A[self._A_idx]
        self._q, self._lo, self._hi = qp.g, self._clip(qp.lo), self._clip(qp.hi)
        low = self._solver._solver  # the C workspace: its exit codes, which the Python wrapper drops
        if low.update_data_vec(q=self._q, l=self._lo, u=self._hi) or low.update_data_mat(
            P_x=self._Px, P_i=None, A_x=self._Ax, A_i=None
        ):
            self.resetups += 1  # rejected: never solve the previous data
            self._P.data[:], self._A.data[:] = self._Px, self._Ax
            self._setup(qp)

    def _solve(self, x0, y0) -> QPSolution:
        t0 = time.perf_counter()
        if self._solver is None:
            return failed(self._why, self.n, self.m, x0, t0)
        if self._limit != self.time_limit_ms:
            self._solver.update_settings(time_limit=self.time_limit_ms * 1e-3 if self.time_limit_ms else 1e10)
            self._limit = self.time_limit_ms
        if x0 is not None:
            self._solver.warm_start(x=x0, y=y0 if y0 is not None else np.zeros(self.m))
        res = solve_passing_interrupts(self._solver)
        status = str(res.info.status)
        x = np.asarray(res.x, dtype=float)
        ok = status in _OK and bool(np.all(np.isfinite(x)))
        return QPSolution(
            x=x,
            y=np.asarray(res.y, dtype=float),
            status=status,
            ok=ok,
            iterations=int(res.info.iter),
            prim_res=float(res.info.prim_res),
            dual_res=float(res.info.dual_res),
            solve_ms=1e3 * (time.perf_counter() - t0),
            polished=int(res.info.status_polish) == 1,
        )
