"""A QP's equality rows eliminated on their null space, for solvers that pay for each equality row.

With ``E x = b`` the equality rows, LAPACK's column-pivoted Householder QR ``E^T P = Q R`` splits
``Q = [Y Z]``: ``Z`` spans the null space of ``E`` (``E Z = 0``) and ``x_p = Y w`` meets ``E x_p = b``.
Every ``x = x_p + Z z`` meets the equalities, and the QP becomes one in ``z`` with the inequality rows only:

    min 1/2 z^T (Z^T H Z) z + (Z^T (H x_p + g))^T z   s.t.  lo - A x_p <= A Z z <= hi - A x_p

Its multipliers are those of the inequality rows; the equalities' follow from stationarity,
``E^T y_eq = -(H x + g + A_in^T y_in)``, which the range ``Y R`` of ``E^T`` solves exactly. A dependent
equality row (a pivot below ``rank_tol`` of the largest) gets multiplier 0, and an inconsistent one makes
the QP primal infeasible. DAQP spends 4-5 ms on the 98 equality rows of a 260-variable JIS-MPC QP that
this reduction (0.8 ms of QR and 1 ms of products, BLAS on one thread) removes (docs/solvers.md, "Equalities
eliminated").
"""

from __future__ import annotations

from contextlib import AbstractContextManager
from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack, solve_triangular
from threadpoolctl import ThreadpoolController

from .base import DenseQP, Rows

_BLAS = None  # threadpoolctl's view of the BLAS libraries loaded (NumPy's and SciPy's OpenBLAS), made on first use


def one_blas_thread() -> AbstractContextManager:
    """BLAS on one thread for the block: these products are too small to share. With OpenBLAS's default of one
    thread a core, the reduction of a JIS-MPC QP took 8.0 ms (median) and up to 135 ms on this 2-core machine,
    against 4.2 and 5.6 ms on one thread (docs/solvers.md); entering and leaving costs about 16 us."""
    global _BLAS
    if _BLAS is None:
        _BLAS = ThreadpoolController()
    return _BLAS.limit(limits=1, user_api="blas")


@dataclass
class ReducedQP:
    """The QP in ``z`` (``H, g, A, lo, hi`` over the inequality rows ``rows.ineq``) and the map back."""

    H: np.ndarray
    g: np.ndarray
    A: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    rows: Rows
    x_p: np.ndarray
    Z: np.ndarray
    _A_in: np.ndarray  # the full QP's inequality rows, for the equalities' multipliers
    _qr: np.ndarray  # LAPACK's QR of E^T P: R in the upper triangle, the reflectors below
    _tau: np.ndarray
    _pivots: np.ndarray  # rows of E in the order the QR took them (the first ``rank`` independent)
    rank: int

    def x(self, z: np.ndarray) -> np.ndarray:
        """The full-space primal point of ``z``."""
        return self.x_p + self.Z @ z

    def y(self, qp: DenseQP, x: np.ndarray, y_in: np.ndarray) -> np.ndarray:
        """Multipliers of every row of ``qp`` (OSQP's convention): ``y_in`` on the inequality rows, the
        equality rows' from stationarity, 0 on inactive and dependent rows."""
        r = qp.H @ x + qp.g + self._A_in.T @ y_in
        y_eq = np.zeros(self.rows.eq.size)
        if self.rank:
            Qt_r = _apply_Q(self._qr, self._tau, r[:, None], "T")[: self.rank, 0]
            y_eq[self._pivots[: self.rank]] = -solve_triangular(self._R, Qt_r)
        return self.rows.full_y(qp.A.shape[0], y_eq, y_in)

    @property
    def _R(self) -> np.ndarray:
        return np.triu(self._qr[: self.rank, : self.rank])


def _apply_Q(qr: np.ndarray, tau: np.ndarray, C: np.ndarray, trans: str = "N") -> np.ndarray:
    """``Q C`` (or ``Q^T C``) with the Householder reflectors of a LAPACK QR, never forming ``Q``."""
    out, _, info = lapack.dormqr("L", trans, qr, tau, np.asfortranarray(C), lwork=max(1, 64 * C.shape[1]))
    if info != 0:
        raise RuntimeError(f"LAPACK dormqr failed with info {info}")
    return out


def eliminate(qp: DenseQP, rank_tol: float = 1e-10, consistency_tol: float = 1e-8) -> ReducedQP | None:
    """``qp`` reduced to the null space of its equality rows; None when the equalities are inconsistent
    (no ``x`` meets them all: the QP is primal infeasible)."""
    rows = Rows.of(qp)
    n = qp.H.shape[0]
    E, b = qp.A[rows.eq], qp.lo[rows.eq]
    A_in = qp.A[rows.ineq]
    if E.shape[0] == 0:
        empty = np.zeros((0, 0))
        return ReducedQP(
            qp.H,
            qp.g,
            A_in,
            qp.lo[rows.ineq],
            qp.hi[rows.ineq],
            rows,
            np.zeros(n),
            np.eye(n),
            A_in,
            empty,
            np.zeros(0),
            np.zeros(0, dtype=int),
            0,
        )
    qr, jpvt, tau, _, info = lapack.dgeqp3(np.asfortranarray(E.T))
    if info != 0:
        raise RuntimeError(f"LAPACK dgeqp3 failed with info {info}")  # an illegal argument: a bug here, not in the QP
    pivots = jpvt - 1
    diag = np.abs(np.diag(qr))[: min(E.shape)]
    rank = int(np.count_nonzero(diag > rank_tol * max(diag.max(initial=0.0), 1e-300)))
    Z = _apply_Q(qr, tau, np.eye(n, n - rank, -rank))  # Q [0; I]: the null space's basis
    w = np.zeros(n)
    if rank:
        w[:rank] = solve_triangular(qr[:rank, :rank], b[pivots[:rank]], trans="T")
    x_p = _apply_Q(qr, tau, w[:, None])[:, 0]  # Y w
    dependent = pivots[rank:]
    if dependent.size and np.max(np.abs(E[dependent] @ x_p - b[dependent])) > consistency_tol * (
        1.0 + np.max(np.abs(b))
    ):
        return None
    HZ = qp.H @ Z
    H_z = Z.T @ HZ
    H_z = 0.5 * (H_z + H_z.T)
    g_z = Z.T @ (qp.H @ x_p + qp.g)
    offset = A_in @ x_p
    return ReducedQP(
        H_z,
        g_z,
        A_in @ Z,
        qp.lo[rows.ineq] - offset,
        qp.hi[rows.ineq] - offset,
        rows,
        x_p,
        Z,
        A_in,
        qr,
        tau,
        pivots,
        rank,
    )
