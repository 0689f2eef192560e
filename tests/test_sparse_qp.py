"""The lifted (sparse) QP is the paper's condensed QP with the task states kept as variables.

Eliminating the states through the dynamics rows must give back the condensed Hessian, gradient,
constraint rows and bounds exactly (to round-off); OSQP's accelerations on the lifted form must
be the condensed QP's exact optimum and satisfy all its constraints.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from jismpc.app.run import make_plan
from jismpc.control.mpc import JISMPC, MPCParams
from jismpc.control.qp import solve_active_set
from jismpc.errors import ConfigError
from jismpc.model.robot import Robot
from jismpc.plan.footstep_plan import GAITS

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


@pytest.fixture(
    scope="module",
    params=[dict(), dict(track="zmp", w_feet_vel=5.0, joint_limits=False), dict(zmp_height="varying")],
    ids=["paper", "zmp-tracking", "varying-height"],
)
def recorded(robot, request):
    return _recorded(robot, MPCParams(formulation="sparse", qp_solver="osqp", **request.param))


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


def _assert_condensed(mpc, sqp, qp) -> None:
    """The lifted QP ``sqp`` with its states eliminated is the condensed ``qp`` (to round-off)."""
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
            np.testing.assert_allclose(
                lifted[finite],
                condensed[finite],
                rtol=0,
                atol=1e-9 * (1 + np.abs(condensed[finite]).max(initial=0)),
                err_msg=name,
            )


def test_eliminating_the_states_gives_the_condensed_qp(recorded):
    mpc, records = recorded
    assert records
    for sqp, qp, _ in records:
        _assert_condensed(mpc, sqp, qp)


def test_a_turning_plan_gives_the_condensed_qp_too(robot):
    """The torso's and the angular momentum's per-node references (jismpc.control.torso) while the plan turns: the
    lifted torso targets are the condensed task's turns, the l targets ``(0, 0, I_zz psi_dot_i)``, at a state
    turned half the heading's way (so the error at k is not zero either)."""
    from jismpc.control import torso
    from jismpc.plan import sources

    plan = make_plan(robot, GAITS["standard"].replace(steps=4), sources.Repeat(0.1, 0.0, 0.05))
    t = plan.footsteps[3].t_lift + 0.3  # a swing turning 0.05 rad, the next one starting in the horizon
    mpc = JISMPC(robot, plan, MPCParams(formulation="sparse", qp_solver="osqp"))
    heading = plan.heading_at(t + mpc.params.delta * np.arange(mpc.params.C + 1))
    assert heading[0] > 0.005 and np.ptp(heading) > 0.015
    q = robot.q0.copy()
    q[3:7] = [0.0, 0.0, np.sin(heading[0] / 4), np.cos(heading[0] / 4)]
    out = mpc.step(t, q, np.zeros(robot.nv), keep_qp=True)
    _assert_condensed(mpc, out.sparse_qp, out.qp)
    assert out.task_errors["torso_rad"] == pytest.approx(heading[0] / 2, rel=1e-6)
    np.testing.assert_array_equal(mpc._lifted._inputs["target_pos"][:, mpc._lifted.task["torso"]], torso.turns(heading))
    l_ref = mpc._lifted._inputs["target_vel"][:, mpc._lifted.task["l"]]  # the whole body turning at psi_dot
    rate = torso.heading_rates(plan.heading_at, t + mpc.params.delta * np.arange(1, mpc.params.C + 1))
    np.testing.assert_array_equal(l_ref, torso.momentum_references(robot.model, robot.model.createData(), q, rate))
    assert l_ref[:, 2].max() > 0.01


def test_varying_height_from_rest_is_the_condensed_qp_too(robot):
    """At rest (no CoM acceleration in the auxiliary plan) the varying height's rows still differ from the
    paper's (the measured height, not the target, in M's diagonal); both forms must agree there too."""
    plan = make_plan(robot, GAITS["standard"].replace(steps=1))
    z_c = robot.com_height - 0.02  # a target below the standing height
    qps = {}
    for form in ("sparse", "condensed"):
        for height in ("varying", "constant"):
            mpc = JISMPC(robot, plan, MPCParams(formulation=form, qp_solver="osqp", zmp_height=height), com_height=z_c)
            out = mpc.step(0.0, robot.q0.copy(), np.zeros(robot.nv), keep_qp=True)
            qps[form, height] = (mpc, out)
    mpc, out = qps["sparse", "varying"]
    T, _ = _eliminate(mpc, out.sparse_qp)
    qp = out.qp
    a, b = qp.blocks[qp.row_names.index("zmp")]
    lifted = out.sparse_qp.A.toarray()[_condensed_order(mpc, "zmp")] @ T
    for condensed in (qp.A[a:b], qps["condensed", "varying"][1].qp.A[a:b]):
        np.testing.assert_allclose(lifted, condensed, rtol=0, atol=1e-9 * np.abs(condensed).max())
    assert np.abs(qps["condensed", "constant"][1].qp.A[a:b] - qp.A[a:b]).max() > 1e-4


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
    """Only the -delta J_i values change, and with a varying height (11)'s, which then do change."""
    mpc, records = recorded
    L = mpc._lifted
    fixed = np.ones(L.A.nnz, dtype=bool)
    fixed[: L.nnz_nu] = False
    zmp = L._csc_of[np.concatenate(list(L._zmp_entries.values()))]
    if mpc.params.zmp_height == "varying":
        fixed[zmp] = False
    first = records[0][0]
    for sqp, _, _ in records[1:]:
        assert np.array_equal(sqp.A.indices, first.A.indices) and np.array_equal(sqp.A.indptr, first.A.indptr)
        np.testing.assert_array_equal(sqp.A.data[fixed], first.A.data[fixed])
        assert sqp.P is first.P
    changed = np.abs(records[-1][0].A.data[zmp] - first.A.data[zmp]).max()
    assert (changed > 1e-6) == (mpc.params.zmp_height == "varying"), changed


def test_sparse_formulation_options_are_checked():
    with pytest.raises(ConfigError, match="formulation"):
        MPCParams(formulation="banded")
    with pytest.raises(ConfigError, match="formulation"):
        MPCParams(formulation="sparse", qp_solver="daqp")


def test_fill_in_the_core_matches_its_twin_and_the_warm_start(robot):
    """lifted_fill (core) = its NumPy twin; the warm start it writes is LiftedQP.states()'s."""
    from jismpc import _core, reference

    plan = make_plan(robot, GAITS["standard"].replace(steps=1))
    params = MPCParams(formulation="sparse", qp_solver="osqp")
    mpcs = [JISMPC(robot, plan, params, kernels=k) for k in (_core, reference)]
    q, v = robot.q0.copy(), np.zeros(robot.nv)
    for k in range(25):
        outs = [m.step(k * DT, q, v) for m in mpcs]
        q, v = robot.integrate(q, v, outs[0].nu_dot, DT)
    L_core, L_np = mpcs[0]._lifted, mpcs[1]._lifted
    for name in ("Ax", "q", "lo", "hi", "x0"):
        a, b = getattr(L_core, name), getattr(L_np, name)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-10 * (1 + np.abs(b[np.isfinite(b)]).max()), err_msg=name)
    m = mpcs[0]
    t, q_, v_, lin, com_xy, com_vel_xy, tg = m._last
    J, d = m._J_all, m._d_all
    r = np.random.default_rng(0)
    w = r.normal(size=(m.params.C, m.nv))
    rd0, p0 = r.normal(size=L_core.m_all), r.normal(size=L_core.m_pos)
    spec = L_core.spec
    args = (
        J,
        d,
        rd0,
        p0,
        L_core.mask,
        spec.delta,
        w,
        spec.W_pos,
        spec.W_vel,
        r.normal(size=spec.W_pos.shape),
        r.normal(size=spec.W_vel.shape),
    )
    for got, want in zip(_core.lifted_fill(*args), reference.lifted_fill(*args)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-10 * (1 + np.abs(want).max()))
    x = L_core.states(w, J, d, rd0, p0, np.zeros(2))
    V, P = _core.lifted_fill(*args)[5:]
    np.testing.assert_allclose(V, x[L_core.off_V : L_core.off_P], rtol=0, atol=1e-12)
    np.testing.assert_allclose(P, x[L_core.off_P : L_core.off_Z], rtol=0, atol=1e-12)
    Z = L_core._zmp_states(V.reshape(spec.C, -1), P.reshape(spec.C, -1), rd0, np.zeros(2))
    np.testing.assert_allclose(Z.reshape(-1), x[L_core.off_Z :], rtol=0, atol=1e-12)


def _bad_bounds(lo, hi):
    lo, hi = lo.copy(), hi.copy()
    row = int(np.flatnonzero(np.isfinite(lo) & np.isfinite(hi))[0])
    lo[row], hi[row] = hi[row] + 1.0, hi[row]  # lo > hi
    return lo, hi, row


def test_invalid_data_is_a_reported_failure_never_the_previous_problem_solved(robot, recorded):
    """OSQP's update rejects lo > hi or non-finite values, keeps the previous problem and would solve that; the
    solver reports the rejection instead, and the next valid QP is solved as if set up anew."""
    import dataclasses

    from jismpc.control.qp import OSQPSolver, SparseOSQPSolver

    mpc, records = recorded
    (sqp0, qp0, _), (sqp1, qp1, _) = records[0], records[-1]
    settings = mpc.params.osqp
    solver = SparseOSQPSolver(sqp0.P, sqp0.A, settings)
    assert solver.solve_qp(sqp0).ok
    lo, hi, row = _bad_bounds(sqp1.lo, sqp1.hi)
    for q, Ax, lo_, hi_, why in (
        (sqp1.q, sqp1.A.data, lo, hi, f"first row {row}"),
        (np.where(np.arange(solver.n) == 3, np.nan, sqp1.q), sqp1.A.data, sqp1.lo, sqp1.hi, "q has 1"),
        (sqp1.q, np.where(np.arange(sqp1.A.nnz) == 5, np.inf, sqp1.A.data), sqp1.lo, sqp1.hi, "A has 1"),
    ):
        bad = solver.solve(q, Ax, lo_, hi_)
        assert not bad.ok and bad.status.startswith("invalid data") and why in bad.status, bad.status
    good, fresh = solver.solve_qp(sqp1), SparseOSQPSolver(sqp1.P, sqp1.A, settings).solve_qp(sqp1)
    assert good.ok and np.abs(good.x - fresh.x).max() < 1e-6 * (1 + np.abs(fresh.x).max())

    dense = OSQPSolver(mpc.n, qp0.A != 0, mpc.params.osqp)
    assert dense.solve(qp0).ok
    lo, hi, row = _bad_bounds(qp1.lo, qp1.hi)
    bad = dense.solve(dataclasses.replace(qp1, lo=lo, hi=hi))
    assert not bad.ok and bad.status == f"invalid data: lo > hi (or NaN) at 1 rows, first row {row}"
    good, fresh = dense.solve(qp1), OSQPSolver(mpc.n, qp0.A != 0, mpc.params.osqp).solve(qp1)
    assert good.ok and np.abs(good.x - fresh.x).max() < 1e-6 * (1 + np.abs(fresh.x).max())


def test_a_rejected_osqp_update_is_reported_and_the_solver_set_up_anew(recorded, monkeypatch):
    """OSQP's own rejection of an update (e.g. a KKT matrix that is not quasi-definite, which no check before it
    can foresee) is read from its exit code, reported, and the next solve starts from a fresh setup."""
    from jismpc.control.qp import SparseOSQPSolver

    mpc, records = recorded
    (sqp0, _, _), (sqp1, _, _) = records[0], records[-1]
    solver = SparseOSQPSolver(sqp0.P, sqp0.A, mpc.params.osqp)
    assert solver.solve_qp(sqp0).ok
    low = solver._solver._solver
    monkeypatch.setattr(type(low), "update_data_mat", lambda self, **kwargs: 1, raising=True)
    bad = solver.solve(sqp1.q, sqp1.A.data, sqp1.lo, sqp1.hi)
    assert not bad.ok and "KKT not quasi-definite" in bad.status and solver._solver is None
    monkeypatch.undo()
    good, fresh = solver.solve_qp(sqp1), SparseOSQPSolver(sqp1.P, sqp1.A, mpc.params.osqp).solve_qp(sqp1)
    assert good.ok and np.abs(good.x - fresh.x).max() < 1e-6 * (1 + np.abs(fresh.x).max())


def test_a_first_setup_osqp_cannot_factor_is_a_reported_failure(recorded):
    """OSQP raises from its setup when the KKT matrix cannot be factored (a non-convex P); both OSQP solvers
    report that as a failed QP instead of raising, and the dense one sets up anew on the next valid QP."""
    import dataclasses

    from jismpc.control.qp import OSQPSolver, SparseOSQPSolver

    mpc, records = recorded
    sqp, qp, _ = records[0]
    concave = dataclasses.replace(qp, H=qp.H - 2.0 * np.abs(qp.H).sum(axis=1).max() * np.eye(qp.n))
    dense = OSQPSolver(mpc.n, qp.A != 0, mpc.params.osqp)
    bad = dense.solve(concave)
    assert not bad.ok and "OSQP setup failed" in bad.status and dense._adapter._solver is None, bad.status
    assert not np.isfinite(bad.prim_res)
    good, fresh = dense.solve(qp), OSQPSolver(mpc.n, qp.A != 0, mpc.params.osqp).solve(qp)
    assert good.ok and np.abs(good.x - fresh.x).max() < 1e-6 * (1 + np.abs(fresh.x).max())

    P = sqp.P.copy()
    P.setdiag(P.diagonal() - 2.0 * abs(P).sum(axis=1).max())
    sparse = SparseOSQPSolver(P, sqp.A, mpc.params.osqp)
    bad = sparse.solve_qp(sqp)
    assert not bad.ok and "OSQP setup failed" in bad.status and sparse._solver is None, bad.status
