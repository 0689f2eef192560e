"""A dense QP kept separate from its solver: ``min 1/2 x^T H x + g^T x  s.t.  lo <= A x <= hi``.

:class:`QP` is plain data: inspect it, check a candidate solution, save it to ``.npz``
when a solve fails. :class:`OSQPSolver` sets OSQP up once for a fixed sparsity pattern
and afterwards only updates values in place, warm-starting every solve.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import osqp
import scipy.sparse as sp

from jismpc.errors import ConfigError
from jismpc.files import read_qp_arrays

from .solvers.base import QPSolution  # noqa: F401  (one solution type for every solver)
from .solvers.osqp import solve_passing_interrupts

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


_OK = {"solved", "solved inaccurate"}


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


def clip_to_infinity(lo: np.ndarray, hi: np.ndarray, infinity: float) -> tuple[np.ndarray, np.ndarray]:
    """Both bounds into [-infinity, infinity] (OSQP's): a finite bound beyond it (a lower bound of 1e300 as
    well as an upper one) would make OSQP print and reject the data; ``lo <= hi`` is kept."""
    return np.clip(lo, -infinity, infinity), np.clip(hi, -infinity, infinity)


def _rejected(reason: str, n: int, m: int, x0: np.ndarray | None, t0: float) -> QPSolution:
    x = np.array(x0, dtype=float) if x0 is not None else np.zeros(n)
    return QPSolution(
        x=x,
        y=np.zeros(m),
        status=f"invalid data: {reason}",
        ok=False,
        iterations=0,
        prim_res=np.inf,
        dual_res=np.inf,
        solve_ms=1e3 * (time.perf_counter() - t0),
    )


def _update(solver: osqp.OSQP, q, lo, hi, Px=None, Ax=None) -> str:
    """OSQP's in-place update with its exit codes checked, or why it failed: the Python wrapper drops them,
    and a rejected update leaves the previous data in place, which the next solve would silently solve."""
    low = getattr(solver, "_solver", None)
    if low is None or not hasattr(low, "update_data_vec") or not hasattr(low, "update_data_mat"):
        solver.update(**{k: v for k, v in dict(q=q, l=lo, u=hi, Px=Px, Ax=Ax).items() if v is not None})
        return ""
    if low.update_data_vec(q=q, l=lo, u=hi):
        return "OSQP rejected q, l, u"
    if low.update_data_mat(P_x=Px, P_i=None, A_x=Ax, A_i=None):
        return "OSQP rejected the matrix values (KKT not quasi-definite)"
    return ""


def _setup(P: sp.csc_matrix, q, A: sp.csc_matrix, lo, hi, **settings) -> tuple[osqp.OSQP | None, str]:
    """A new OSQP workspace, or (None, why not): OSQP raises when its KKT matrix cannot be factored
    (e.g. a non-convex P), and that is a failed QP like any other, not an error of the caller."""
    solver = osqp.OSQP()
    try:
        solver.setup(P, q, A, lo, hi, **settings)
    except (osqp.OSQPException, ValueError) as exc:
        return None, f"OSQP setup failed ({type(exc).__name__} {exc}; KKT not factorizable, e.g. P not convex)"
    return solver, ""


def _workspace(
    solver: osqp.OSQP | None, P: sp.csc_matrix, Px, A: sp.csc_matrix, Ax, q, lo, hi, settings: dict
) -> tuple[osqp.OSQP | None, str]:
    """The OSQP workspace holding this QP: set up on first use (``P``'s pattern with the values ``Px`` when
    given, ``A``'s with ``Ax``), updated in place after that; ``(None, why)`` when OSQP refuses either, so
    that the next QP is set up anew rather than solved against stale data."""
    if solver is None:
        if Px is not None:
            P = P.copy()
            P.data = np.array(Px, dtype=float)
        A = A.copy()
        A.data = np.array(Ax, dtype=float)
        return _setup(P, q, A, lo, hi, **settings)
    reason = _update(solver, q, lo, hi, Px=Px, Ax=Ax)
    return (None, reason) if reason else (solver, "")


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


@dataclass
class SparseQP:
    """A QP in OSQP's own sparse form: ``min 1/2 x^T P x + q^T x  s.t.  lo <= A x <= hi``, ``P`` upper triangular."""

    P: sp.csc_matrix
    q: np.ndarray
    A: sp.csc_matrix
    lo: np.ndarray
    hi: np.ndarray

    def violation(self, x: np.ndarray) -> np.ndarray:
        Ax = self.A @ x
        return np.maximum(0.0, np.maximum(self.lo - Ax, Ax - self.hi))

    def objective(self, x: np.ndarray) -> float:
        Px = self.P @ x + self.P.T @ x - self.P.diagonal() * x
        return float(0.5 * x @ Px + self.q @ x)


class SparseOSQPSolver:
    """OSQP on a fixed sparse pattern (the lifted QP): set up on the first solve, then values updated in place,
    warm-started, its answer polished by OSQP."""

    def __init__(self, P: sp.csc_matrix, A: sp.csc_matrix, settings: OSQPSettings = OSQPSettings()):
        if P.shape != (A.shape[1], A.shape[1]):
            raise ConfigError(f"P: expected shape {(A.shape[1], A.shape[1])}, got {P.shape}")
        self.n, self.m = A.shape[1], A.shape[0]
        self.P, self.A_pattern, self.settings = P, A, settings
        self._solver: osqp.OSQP | None = None
        self._infty = osqp.constant("OSQP_INFTY")

    def solve(
        self,
        q: np.ndarray,
        Ax: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        x0: np.ndarray | None = None,
        y0: np.ndarray | None = None,
    ) -> QPSolution:
        """Solve with new ``q``, A values ``Ax`` (CSC order of the pattern) and bounds; warm-started from ``(x0, y0)``."""
        if Ax.shape != (self.A_pattern.nnz,):
            raise ConfigError(f"Ax: expected {self.A_pattern.nnz} values, got shape {Ax.shape}")
        t0 = time.perf_counter()
        if reason := invalid_data(lo, hi, q=q, A=Ax):
            return _rejected(reason, self.n, self.m, x0, t0)
        lo, hi = clip_to_infinity(lo, hi, self._infty)
        self._solver, reason = _workspace(
            self._solver, self.P, None, self.A_pattern, Ax, q, lo, hi, self.settings.as_kwargs()
        )
        if reason:
            return _rejected(reason, self.n, self.m, x0, t0)
        if x0 is not None:
            self._solver.warm_start(x=x0, y=y0 if y0 is not None else np.zeros(self.m))
        res = solve_passing_interrupts(self._solver)
        status = str(res.info.status)
        x = np.asarray(res.x, dtype=float)
        polished = int(res.info.status_polish) == 1
        return QPSolution(
            x=x,
            y=np.asarray(res.y, dtype=float),
            status=status,
            ok=status in _OK and bool(np.all(np.isfinite(x))),
            iterations=int(res.info.iter),
            prim_res=float(res.info.prim_res),
            dual_res=float(res.info.dual_res),
            solve_ms=1e3 * (time.perf_counter() - t0),
            polished=polished,
            refined_by="osqp" if polished else "",
        )

    def solve_qp(self, qp: SparseQP, x0: np.ndarray | None = None, y0: np.ndarray | None = None) -> QPSolution:
        """:meth:`solve` on a recorded :class:`SparseQP` of this pattern."""
        return self.solve(qp.q, qp.A.data, qp.lo, qp.hi, x0, y0)
