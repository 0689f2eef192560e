"""JIS-MPC's deadline (``MPCParams.deadline_ms``): the solve gets what is left of it, and a solve that fails, is
stopped or has no time left gives way to the previous plan shifted by one control step."""

from __future__ import annotations

import time

import numpy as np

from jismpc.control.qp import QPSolution


class Deadline:
    """The solve in time and its fallback (a mixin of :class:`jismpc.control.mpc.JISMPC`)."""

    def _solve_in_time(self, solve, spent_ms: float) -> tuple[QPSolution, bool]:
        """``solve()`` with what is left of ``deadline_ms`` as the solver's time limit; ``(solution, stopped)``:
        stopped when there was no time left (not solved) or the solver ran into its limit."""
        deadline = self.params.deadline_ms
        if not deadline or self.iterations == 0:  # the first step sets the solver up
            return solve(), False
        left = deadline - spent_ms
        if left <= 0:
            return QPSolution(
                x=np.zeros(0),
                y=np.zeros(0),
                status=f"deadline: {spent_ms:.1f} ms spent before the solve",
                ok=False,
                iterations=0,
                prim_res=np.inf,
                dual_res=np.inf,
            ), True
        self._solver.time_limit_ms = left
        t0 = time.perf_counter()
        sol = solve()  # OSQP's status "run time limit reached", DAQP's, ProxQP's and PIQP's "time limit"
        return sol, not sol.ok and ("time limit" in sol.status or 1e3 * (time.perf_counter() - t0) >= left)

    def _accept(self, sol: QPSolution, w_shift: np.ndarray, stopped: bool = False) -> np.ndarray:
        """Keep the QP solution, or fall back to the shifted previous plan when the solve failed or was
        stopped by the deadline (not counted as a QP failure), checked against this iteration's QP rows."""
        if sol.ok:
            self._w = sol.x[: self.n].reshape(self.params.C, self.nv)
            self._y = sol.y
            return self._w
        self.failures += not stopped
        self.fallbacks += 1
        self._w = w_shift
        self._y = None
        self.fallback_violation = float(self._last_qp.violation(w_shift.reshape(-1)).max(initial=0.0))
        return self._w

    @staticmethod
    def _active(A, lo, hi, blocks, x: np.ndarray, tol: float = 1e-6) -> dict[str, int]:
        """Inequality rows at a bound, per block (the ZMP box, contacts off, joint limits)."""
        Ax = A @ x
        act = (lo < hi) & ((Ax - lo < tol) | (hi - Ax < tol))
        return {
            name: int(act[a:b].sum())
            for name, (a, b) in blocks.items()
            if name in ("zmp", "contact_left", "contact_right", "joint_limits")
        }
