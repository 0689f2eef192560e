"""PIQP (a proximal interior-point method, dense backend) on the condensed QP.

An interior-point method cannot start from a previous solution, so there is no warm start; what PIQP
offers for a sequence of QPs is an allocation-free ``update`` of a set-up solver (and reusing its
preconditioner on update), used here. Equalities go to PIQP's ``A x = b`` (an interior-point method
needs an interior to each inequality), the other rows with a finite bound to ``h_l <= G x <= h_u``; a
contact changing which rows are equalities changes those sizes, and PIQP is set up anew for the new
sizes (counted in ``resetups``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .base import DenseQP, QPSolution, QPSolver, Rows, Tolerances, residuals


@dataclass(frozen=True)
class PIQPSettings(Tolerances):
    """PIQP settings (its names). ``max_iter`` also bounds a solve under a deadline (PIQP has no time limit)."""

    eps_rel: float = 1e-10
    max_iter: int = 250
    preconditioner_reuse_on_update: bool = True


class PIQPAdapter(QPSolver):
    name, package, Settings = "piqp", "piqp", PIQPSettings
    _solver, _sizes, resetups = None, None, 0  # resetups: set up anew because the equality count changed

    def _parts(self, qp: DenseQP):
        self._qp, self._rows = qp, Rows.of(qp)
        r = self._rows
        F = np.asfortranarray
        return dict(
            P=F(qp.H), c=qp.g, A=F(qp.A[r.eq]), b=qp.lo[r.eq], G=F(qp.A[r.ineq]), h_l=qp.lo[r.ineq], h_u=qp.hi[r.ineq]
        )

    def _setup(self, qp: DenseQP) -> None:
        parts = self._parts(qp)
        self._solver = self.lib.DenseSolver()
        s = self._solver.settings
        s.eps_abs, s.eps_rel, s.max_iter = self.settings.eps_abs, self.settings.eps_rel, self.settings.max_iter
        s.preconditioner_reuse_on_update, s.verbose = self.settings.preconditioner_reuse_on_update, False
        self._solver.setup(**parts)
        self._sizes = (self._rows.eq.size, self._rows.ineq.size)

    def _update(self, qp: DenseQP) -> None:
        r = Rows.of(qp)
        if (r.eq.size, r.ineq.size) != self._sizes:
            self.resetups += 1
            return self._setup(qp)
        self._solver.update(**self._parts(qp))

    def _solve(self, x0, y0) -> QPSolution:
        t0 = time.perf_counter()
        cap = self.iteration_cap(self.settings.max_iter)
        self._solver.settings.max_iter = cap
        status = self._solver.solve()
        res = self._solver.result
        x = np.array(res.x, dtype=float)
        name = "solved" if status == self.lib.PIQP_SOLVED else str(getattr(status, "name", status)).lower()
        capped = cap < self.settings.max_iter and int(res.info.iter) >= cap
        if bad := self._unsolved(name, x, x0, t0, int(res.info.iter), capped):
            return bad
        # PIQP: P x + c + A^T y + G^T (z_u - z_l) = 0 -> OSQP's y on G's rows is z_u - z_l
        y = self._rows.full_y(self.m, np.asarray(res.y), np.asarray(res.z_u) - np.asarray(res.z_l))
        prim, dual = residuals(self._qp, x, y)
        return QPSolution(
            x=x,
            y=y,
            status=name,
            ok=True,
            iterations=int(res.info.iter),
            prim_res=prim,
            dual_res=dual,
            solve_ms=1e3 * (time.perf_counter() - t0),
        )
