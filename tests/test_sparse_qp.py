"""The lifted (sparse) QP is the paper's condensed QP with the task states kept as variables.

Eliminating the states through the dynamics rows must give back the condensed Hessian, gradient,
constraint rows and bounds exactly (to round-off); OSQP's accelerations on the lifted form must
be the condensed QP's exact optimum and satisfy all its constraints.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from jismpc.errors import ConfigError
from jismpc.mpc import JISMPC, MPCParams
from jismpc.plan import GAITS
from jismpc.qp import solve_active_set
from jismpc.robot import Robot
from jismpc.run import make_plan

DT = 0.01
DEFINITIONS = ("velocity", "position", "zmp_definition")  # rows that define the states from nu_dot


@pytest.fixture(scope="module")
def robot():
    return Robot("g1")


def _recorded(robot, params: MPCParams, steps: int = 120, every: int = 20):
    """(lifted QP, condensed QP, output) on a kinematic rollout of the sparse controller."""
    plan = make_plan(robot, GAITS["standard"].replace(steps=1))
    mpc = JISMPC(robot, plan, params)
    q, v = robot.q0.copy(), np.zeros(robot.nv)
    out_list = []
    for k in range(steps):
        out = mpc.step(k * DT, q, v, keep_qp=(k % every == every - 1))
        assert out.ok, (k, out.status)
        if out.qp is not None:
            out_list.append((out.sparse_qp, out.qp, out))
        q, v = robot.integrate(q, v, out.nu_dot, DT)
    return mpc, out_list


@pytest.fixture(scope="module", params=[dict(), dict(track="zmp", w_feet_vel=5.0, joint_limits=False)],
                ids=["paper", "zmp-tracking"])
def recorded(robot, request):
    return _recorded(robot, MPCParams(formulation="sparse", **request.param))


def _eliminate(mpc, sqp):
    """States as ``s = S w + s0`` from the definition rows; returns T = [I; S], t = [0; s0]."""
    L, n = mpc._lifted, mpc.n
    rows = np.concatenate([np.arange(*L.blocks[name]) for name in DEFINITIONS])
    A = sqp.A.tocsr()[rows].toarray()
    assert np.array_equal(sqp.lo[rows], sqp.hi[rows])
    A_w, A_s = A[:, :n], A[:, n:]
    assert A_s.shape[0] == A_s.shape[1]  # one definition row per state
    S = -np.linalg.solve(A_s, A_w)
    s0 = np.linalg.solve(A_s, sqp.lo[rows])
    return np.vstack([np.eye(n), S]), np.concatenate([np.zeros(n), s0])


def _condensed_order(mpc, name: str) -> np.ndarray:
    """Lifted rows of block ``name`` in the condensed QP's order (ZMP: x rows then y rows)."""
    a, b = mpc._lifted.blocks[name]
    rows = np.arange(a, b)
    if name == "zmp":
        rows = rows.reshape(mpc.params.C, 2).T.reshape(-1)
    return rows


def test_eliminating_the_states_gives_the_condensed_qp(recorded):
    mpc, records = recorded
    assert records
    for sqp, qp, _ in records:
        T, t = _eliminate(mpc, sqp)
        P = (sqp.P + sqp.P.T - sp.diags(sqp.P.diagonal())).toarray()
        H = T.T @ P @ T
        g = T.T @ (P @ t + sqp.q)
        scale = np.abs(qp.H).max()
        np.testing.assert_allclose(H, qp.H, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(g, qp.g, rtol=0, atol=1e-9 * (1 + np.abs(qp.g).max()))
        A = sqp.A.toarray()
        for name, (a, b) in zip(qp.row_names, qp.blocks):
            rows = _condensed_order(mpc, name)
            A_r, shift = A[rows] @ T, A[rows] @ t
            tol = 1e-9 * (1 + np.abs(qp.A[a:b]).max())
            np.testing.assert_allclose(A_r, qp.A[a:b], rtol=0, atol=tol, err_msg=name)
            for lifted, condensed in ((sqp.lo[rows] - shift, qp.lo[a:b]), (sqp.hi[rows] - shift, qp.hi[a:b])):
                finite = np.isfinite(condensed)
                assert np.array_equal(finite, np.isfinite(lifted)), name
                np.testing.assert_allclose(lifted[finite], condensed[finite], rtol=0,
                                           atol=1e-9 * (1 + np.abs(condensed[finite]).max(initial=0)), err_msg=name)


def test_sparse_solution_is_the_condensed_exact_optimum(robot, recorded):
    """OSQP on the lifted form applies the condensed QP's exact accelerations (polished: 1e-6)."""
    mpc, records = recorded
    nv, polished = robot.nv, 0
    for sqp, qp, out in records:
        x = out.w.reshape(-1)
        exact = solve_active_set(qp, x)
        err = np.abs(x[:nv] - exact[:nv]).max() / (1 + np.abs(exact[:nv]).max())
        assert err < (1e-6 if out.polished else 5e-2), (out.polished, err)
        scale = 1.0 + np.abs(qp.A @ x).max()
        assert max(qp.block_violation(x).values()) < 1e-6 * scale, qp.block_violation(x)
        polished += out.polished
    assert polished >= 0.7 * len(records)


def test_pattern_is_fixed_and_only_jacobian_values_change(recorded):
    mpc, records = recorded
    L = mpc._lifted
    first = records[0][0]
    for sqp, _, _ in records[1:]:
        assert np.array_equal(sqp.A.indices, first.A.indices) and np.array_equal(sqp.A.indptr, first.A.indptr)
        np.testing.assert_array_equal(sqp.A.data[L.nnz_nu :], first.A.data[L.nnz_nu :])
        assert sqp.P is first.P


def test_sparse_formulation_options_are_checked():
    with pytest.raises(ConfigError, match="formulation"):
        MPCParams(formulation="banded")
    with pytest.raises(ConfigError, match="formulation"):
        MPCParams(formulation="sparse", qp_solver="daqp")
