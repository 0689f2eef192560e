"""jismpc.control.solvers.nullspace: the equalities' null space (E Z = 0, Z orthonormal, E x_p = b), the reduced QP's
optimum equal to the full one's with KKT multipliers on every row, dependent and inconsistent equality rows."""

from __future__ import annotations

import numpy as np
import pytest

from jismpc.control.qp import QP
from jismpc.control.solvers import make_solver, residuals
from jismpc.control.solvers.daqp import DAQPSettings
from jismpc.control.solvers.nullspace import eliminate


def _random_qp(seed: int, n: int = 12, n_eq: int = 4, n_in: int = 10) -> QP:
    """A strictly convex, feasible QP: ``n_eq`` equality rows, ``n_in`` two-sided inequality rows, one inactive row."""
    rng = np.random.default_rng(seed)
    L = rng.standard_normal((n, n))
    A = rng.standard_normal((n_eq + n_in + 1, n))
    x_eq = rng.standard_normal(n)
    Ax = A[: n_eq + n_in] @ x_eq  # x_eq meets every row: the QP is feasible
    lo = np.r_[Ax[:n_eq], Ax[n_eq:] - 0.3, -np.inf]
    hi = np.r_[Ax[:n_eq], Ax[n_eq:] + 0.3, np.inf]
    return QP(L @ L.T + 0.1 * np.eye(n), 5 * rng.standard_normal(n), A, lo, hi)


def _kkt(qp: QP, x: np.ndarray, y: np.ndarray) -> None:
    """Feasible, stationary, multipliers of the right sign and complementary (OSQP's convention)."""
    prim, dual = residuals(qp, x, y)
    assert prim <= 1e-9 and dual <= 1e-9 * (1 + np.abs(qp.g).max()), (prim, dual)
    Ax, eq = qp.A @ x, qp.lo == qp.hi
    up, down = ~eq & (y > 0), ~eq & (y < 0)  # at the upper bound, at the lower one
    assert np.all(qp.hi[up] - Ax[up] <= 1e-9) and np.all(Ax[down] - qp.lo[down] <= 1e-9)
    assert np.all(y[~np.isfinite(qp.lo) & ~np.isfinite(qp.hi)] == 0)


@pytest.mark.parametrize("seed", range(5))
def test_null_space_basis_and_particular_point(seed):
    qp = _random_qp(seed)
    red = eliminate(qp)
    E, b = qp.A[red.rows.eq], qp.lo[red.rows.eq]
    assert red.rank == 4 and red.Z.shape == (12, 8)
    assert np.abs(E @ red.Z).max() < 1e-12
    assert np.abs(red.Z.T @ red.Z - np.eye(8)).max() < 1e-12
    assert np.abs(E @ red.x_p - b).max() < 1e-12
    assert red.A.shape == (10, 8)  # the inequality rows only: neither the equalities nor the inactive row


@pytest.mark.parametrize("seed", range(5))
def test_reduced_optimum_is_the_full_optimum_with_kkt_multipliers(seed):
    qp = _random_qp(seed)
    full = make_solver("daqp", DAQPSettings(eliminate_equalities=False)).solve_qp(qp)
    reduced = make_solver("daqp").solve_qp(qp)
    assert full.ok and reduced.ok
    assert np.abs(reduced.x - full.x).max() < 1e-9 * (1 + np.abs(full.x).max())
    assert np.abs(reduced.y - full.y).max() < 1e-7 * (1 + np.abs(full.y).max())
    _kkt(qp, reduced.x, reduced.y)
    assert np.sum(np.abs(reduced.y[4:14]) > 1e-9) > 0  # some inequality binds: the test checks its multiplier


def test_a_dependent_equality_row_is_dropped_with_multiplier_zero():
    qp = _random_qp(7)
    A = np.insert(qp.A, 4, 2.0 * qp.A[1] - qp.A[3], axis=0)  # row 4 = 2 row1 - row3, and so is its bound
    b = 2.0 * qp.lo[1] - qp.lo[3]
    dup = QP(qp.H, qp.g, A, np.insert(qp.lo, 4, b), np.insert(qp.hi, 4, b))
    red = eliminate(dup)
    assert red.rank == 4 and red.Z.shape[1] == 8
    sol = make_solver("daqp").solve_qp(dup)
    ref = make_solver("daqp").solve_qp(qp)
    assert sol.ok and np.abs(sol.x - ref.x).max() < 1e-9 * (1 + np.abs(ref.x).max())
    _kkt(dup, sol.x, sol.y)


def test_inconsistent_equalities_are_a_primal_infeasible_solve():
    qp = _random_qp(8)
    A = np.insert(qp.A, 4, qp.A[1], axis=0)  # the same row as row 1 with another right-hand side
    b = qp.lo[1] + 1.0
    bad = QP(qp.H, qp.g, A, np.insert(qp.lo, 4, b), np.insert(qp.hi, 4, b))
    assert eliminate(bad) is None
    sol = make_solver("daqp").solve_qp(bad)
    assert not sol.ok and sol.status == "primal infeasible"


def test_a_qp_without_equalities_passes_through():
    qp = _random_qp(9, n_eq=0)
    red = eliminate(qp)
    assert red.rank == 0 and np.array_equal(red.H, qp.H) and red.A.shape == (10, 12)
    sol = make_solver("daqp").solve_qp(qp)
    assert sol.ok
    _kkt(qp, sol.x, sol.y)


def test_an_equality_only_qp_reduces_to_no_rows_and_solves():
    qp = _random_qp(10, n_in=0)
    keep = qp.lo == qp.hi  # drop the inactive row too: equalities only
    qp = QP(qp.H, qp.g, qp.A[keep], qp.lo[keep], qp.hi[keep])
    assert eliminate(qp).A.shape == (0, 8)
    sol = make_solver("daqp").solve_qp(qp)
    assert sol.ok
    _kkt(qp, sol.x, sol.y)


def test_a_solve_with_non_finite_multipliers_is_retried_cold_then_failed_not_raised(monkeypatch):
    """DAQP has returned a finite x with NaN multipliers (G1, heel-off, a hot start): the adapter retries from
    the equalities alone and, still non-finite, reports a failed solve instead of raising in the map back."""
    qp = _random_qp(11)
    solver = make_solver("daqp")
    good = solver.solve_qp(qp)
    real, calls = solver.lib.solve, []

    def nan_multipliers(*args, **kwargs):
        x, fval, flag, info = real(*args, **kwargs)
        calls.append(args[5].copy())
        return x, fval, flag, dict(info, lam=np.full_like(info["lam"], np.nan))

    monkeypatch.setattr(solver.lib, "solve", nan_multipliers)
    sol = solver.solve_qp(qp, good.x, good.y)
    assert not sol.ok and sol.status == "solved with non-finite values"
    assert len(calls) == 2 and calls[0].any() and not calls[1].any()  # hot, then cold (no row marked active)
    assert solver.cold_retries == 1
