"""A dense QP kept separate from its solver: ``min 1/2 x^T H x + g^T x  s.t.  lo <= A x <= hi``.

:class:`QP` is plain data: inspect it, check a candidate solution, save it to ``.npz``
when a solve fails. :class:`OSQPSolver` sets OSQP up once for a fixed sparsity pattern
and afterwards only updates values in place, warm-starting every solve.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from jismpc.errors import ConfigError
from jismpc.files import read_qp_arrays

from .solvers.base import QPSolution  # noqa: F401  (one solution type for every solver)

INF = np.inf


@dataclass
class QP:
    H: np.ndarray  # (n, n) symmetric
    g: np.ndarray  # (n,)
    A: np.ndarray  # (m, n)
    lo: np.ndarray  # (m,)
    hi: np.ndarray  # (m,)
    row_names: tuple[str, ...] = ()  # one label per constraint block, see ``blocks``
    blocks: tuple[tuple[int, int], ...] = ()  # (start, stop) rows of each named block

    @property
    def n(self) -> int:
        return self.H.shape[0]

    def violation(self, x: np.ndarray) -> np.ndarray:
        """Per-row constraint violation (>= 0) of ``x``."""
        Ax = self.A @ x
        return np.maximum(0.0, np.maximum(self.lo - Ax, Ax - self.hi))

    def block_violation(self, x: np.ndarray) -> dict[str, float]:
        v = self.violation(x)
        return {name: float(v[a:b].max(initial=0.0)) for name, (a, b) in zip(self.row_names, self.blocks)}

    def objective(self, x: np.ndarray) -> float:
        return float(0.5 * x @ self.H @ x + self.g @ x)

    @classmethod
    def load(cls, path: str | Path) -> QP:
        """A QP written by :meth:`save`, checked (shapes, finiteness, blocks: jismpc.files.read_qp_arrays)."""
        a = read_qp_arrays(Path(path))
        return cls(
            a["H"].astype(np.float64),
            a["g"].astype(np.float64),
            a["A"].astype(np.float64),
            a["lo"].astype(np.float64),
            a["hi"].astype(np.float64),
            tuple(str(s) for s in a["row_names"]),
            tuple((int(b[0]), int(b[1])) for b in a["blocks"]),
        )

    def save(self, path: str | Path) -> Path:
        """Write the problem to ``path`` (.npz) so a failure can be replayed offline."""
        path = Path(path)
        np.savez_compressed(
            path,
            H=self.H,
            g=self.g,
            A=self.A,
            lo=self.lo,
            hi=self.hi,
            row_names=np.array(self.row_names),
            blocks=np.array(self.blocks, dtype=int).reshape(-1, 2),
        )
        return path


@dataclass(frozen=True)
class OSQPSettings:
    """OSQP settings for the condensed JIS-MPC QP (dense, badly scaled: weights 1e-5 .. 5e2).

    Tolerances are tight because the first-step accelerations are applied to the robot;
    the warm start from the shifted previous solution keeps iteration counts low.
    ``adaptive_rho_interval`` is fixed (not time-based) so runs are reproducible.
    """

    eps_abs: float = 1e-6
    eps_rel: float = 1e-6
    # 4000 left one QP unfinished (feasible: "the solver stopped short") in G1's quarter circle and zigzag of
    # docs/footsteps.md's walks of the footstep issue; OSQP solves those in 2350-5050 (the condensed QP saved)
    max_iter: int = 10000
    adaptive_rho: bool = True
    adaptive_rho_interval: int = 25
    polish: bool = True
    scaling: int = 0  # Ruiz equilibration slows OSQP 3x on this QP and hurts accuracy (measured)
    rho: float = 0.1
    sigma: float = 1e-6
    check_termination: int = 10

    def as_kwargs(self) -> dict:
        return dict(
            eps_abs=self.eps_abs,
            eps_rel=self.eps_rel,
            max_iter=self.max_iter,
            adaptive_rho=self.adaptive_rho,
            adaptive_rho_interval=self.adaptive_rho_interval,
            polishing=self.polish,
            scaling=self.scaling,
            rho=self.rho,
            sigma=self.sigma,
            check_termination=self.check_termination,
            warm_starting=True,
            verbose=False,
        )


def invalid_data(lo: np.ndarray, hi: np.ndarray, **values: np.ndarray) -> str:
    """Why this QP data is invalid, or "": a non-finite value in one of ``values`` (named), or a lower
    bound above its upper one (or NaN). OSQP would reject it, and its update keeps the previous problem
    on a rejection; an LP solver raises on it."""
    for name, x in values.items():
        if not np.all(np.isfinite(x)):
            return f"{name} has {int(np.count_nonzero(~np.isfinite(x)))} non-finite values"
    bad = np.flatnonzero(~(lo <= hi))  # NaN bounds count as bad
    if bad.size:
        return f"lo > hi (or NaN) at {bad.size} rows, first row {int(bad[0])}"
    return ""


class OSQPSolver:
    """OSQP on a fixed pattern (the upper triangle of ``H``, the nonzeros of ``A_mask``) with these settings:
    :class:`jismpc.control.solvers.osqp.OSQPAdapter` with ``solve(qp, x0, y0)``, for the IS-MPC baseline."""

    def __init__(self, n: int, A_mask: np.ndarray, settings: OSQPSettings = OSQPSettings()):
        from .solvers.osqp import OSQPAdapter
        from .solvers.osqp import OSQPSettings as Settings

        if A_mask.ndim != 2 or A_mask.shape[1] != n:
            raise ConfigError(f"A_mask: expected shape (m, {n}), got {A_mask.shape}")
        self.n, self.m, self.settings = n, A_mask.shape[0], settings
        s = settings
        self._adapter = OSQPAdapter(
            Settings(
                eps_abs=s.eps_abs,
                eps_rel=s.eps_rel,
                max_iter=s.max_iter,
                rho=s.rho,
                sigma=s.sigma,
                adaptive_rho=s.adaptive_rho,
                adaptive_rho_interval=s.adaptive_rho_interval,
                polishing=s.polish,
                scaling=s.scaling,
                check_termination=s.check_termination,
            ),
            A_mask=A_mask,
        )

    def solve(self, qp: QP, x0: np.ndarray | None = None, y0: np.ndarray | None = None) -> QPSolution:
        """Solve ``qp`` (same pattern every call), warm-started from ``(x0, y0)`` when given."""
        if qp.A.shape != (self.m, self.n):
            raise ConfigError(f"qp.A: expected shape {(self.m, self.n)}, got {qp.A.shape}")
        return self._adapter.solve_qp(qp, x0, y0)


def solve_active_set(qp: QP, x_guess: np.ndarray, tol: float = 1e-7, max_changes: int = 50) -> np.ndarray:
    """Exact solution of ``qp`` by a primal-dual active-set refinement started from ``x_guess``.

    The working set starts as the equalities plus the rows ``x_guess`` (e.g. OSQP's answer) has at
    a bound; each round solves the equality-constrained KKT system exactly, then adds the most
    violated row or drops the row whose multiplier has the wrong sign, until the KKT conditions
    hold. Used by the tests to check the accelerations OSQP applies.
    """
    eq = qp.lo == qp.hi
    Ax = qp.A @ x_guess
    scale = 1.0 + np.abs(Ax)
    side = np.where(np.abs(Ax - qp.hi) <= 1e-5 * scale, 1, np.where(np.abs(Ax - qp.lo) <= 1e-5 * scale, -1, 0))
    side[eq] = 1
    for _ in range(max_changes):
        rows = np.flatnonzero(side != 0)
        b = np.where(side[rows] > 0, qp.hi[rows], qp.lo[rows])
        A = qp.A[rows]
        r = rows.size
        K = np.block([[qp.H, A.T], [A, np.zeros((r, r))]])
        sol = np.linalg.lstsq(K, np.concatenate([-qp.g, b]), rcond=None)[0]
        x, lam = sol[: qp.n], sol[qp.n :]
        viol = qp.violation(x)
        worst = int(np.argmax(viol))
        if viol[worst] > tol * (1.0 + abs(Ax[worst])):
            side[worst] = 1 if (qp.A[worst] @ x) > qp.hi[worst] else -1
            continue
        wrong = (side[rows] * lam < -tol) & ~eq[rows]
        if not wrong.any():
            return x
        side[rows[np.argmin(np.where(wrong, side[rows] * lam, np.inf))]] = 0
    raise RuntimeError("solve_active_set: no KKT point within the allowed working-set changes")
