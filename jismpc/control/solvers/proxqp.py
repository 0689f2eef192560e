"""ProxQP (proxsuite's dense backend, a primal-dual augmented Lagrangian method), warm-started.

One dense workspace: every row of ``A`` is a box row ``l <= C x <= u`` (equalities with ``l == u``,
inactive rows with ProxQP's infinite bounds), so that a contact switching a row between an equality
and no constraint keeps the shape and the workspace is only ``update``d, as proxsuite's documentation
recommends for a sequence of QPs; each solve is warm-started from the previous primal-dual pair
(``WARM_START``), without recomputing the preconditioner.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .base import DenseQP, QPSolution, QPSolver, Tolerances

BIG = 1e20  # ProxQP's stand-in for an infinite bound


@dataclass(frozen=True)
class ProxQPSettings(Tolerances):
    """ProxQP settings (its names). ``eps_abs`` is tight because the first-step accelerations are applied:
    on the condensed QP (Hessian condition ~1e6) 1e-6 leaves them ~1e-3 off the optimum. ``max_iter`` also
    serves as the solve's bound when the controller has a deadline (ProxQP has no time limit)."""

    max_iter: int = 10000
    update_preconditioner: bool = False


class ProxQPAdapter(QPSolver):
    name, package, Settings = "proxqp", "proxsuite", ProxQPSettings
    _ws, _inner_per_outer = None, 1.0  # the workspace; ProxQP's inner iterations per outer one, measured

    def _data(self, qp: DenseQP):
        return qp.H, qp.g, np.clip(qp.lo, -BIG, BIG), np.clip(qp.hi, -BIG, BIG)

    def _setup(self, qp: DenseQP) -> None:
        self._ws = self.lib.proxqp.dense.QP(self.n, 0, self.m)
        s = self._ws.settings
        s.eps_abs, s.eps_rel, s.max_iter, s.verbose = (
            self.settings.eps_abs,
            self.settings.eps_rel,
            self.settings.max_iter,
            False,
        )
        H, g, lo, hi = self._data(qp)
        self._ws.init(H, g, None, None, qp.A, lo, hi)

    def _update(self, qp: DenseQP) -> None:
        H, g, lo, hi = self._data(qp)
        self._ws.update(H, g, None, None, qp.A, lo, hi, update_preconditioner=self.settings.update_preconditioner)

    def _solve(self, x0, y0) -> QPSolution:
        t0 = time.perf_counter()
        ws, ps = self._ws, self.lib.proxqp
        # ProxQP's max_iter caps its outer iterations, the count reported (and timed) is of the inner ones
        cap = self.iteration_cap(self.settings.max_iter)
        outer = self.settings.max_iter if cap == self.settings.max_iter else max(1, int(cap / self._inner_per_outer))
        ws.settings.max_iter = outer
        if x0 is not None:
            ws.settings.initial_guess = ps.InitialGuess.WARM_START
            ws.solve(np.asarray(x0, dtype=float), np.zeros(0), np.zeros(self.m) if y0 is None else np.asarray(y0))
        else:
            ws.settings.initial_guess = ps.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
            ws.solve()
        res = ws.results
        x = np.array(res.x, dtype=float)
        status = "solved" if res.info.status == ps.QPSolverOutput.PROXQP_SOLVED else str(res.info.status.name).lower()
        if res.info.iter_ext > 0:
            self._inner_per_outer = 0.8 * self._inner_per_outer + 0.2 * res.info.iter / res.info.iter_ext
        capped = outer < self.settings.max_iter and int(res.info.iter_ext) >= outer
        if bad := self._unsolved(status, x, x0, t0, int(res.info.iter), capped):
            return bad
        return QPSolution(
            x=x,
            y=np.array(res.z, dtype=float),
            status=status,
            ok=True,
            iterations=int(res.info.iter),
            prim_res=float(res.info.pri_res),
            dual_res=float(res.info.dua_res),
            solve_ms=1e3 * (time.perf_counter() - t0),
        )
