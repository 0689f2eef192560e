"""Proposition 1: the centroidal feasibility region predicts whether stability + ZMP constraints can hold."""

from __future__ import annotations

import numpy as np
import osqp
import pytest
import scipy.sparse as sp

from jismpc.control.feasibility import CentroidalFeasibility, FeasibilityRegion
from jismpc.plan.footstep_plan import GAITS, FootstepPlan

C, H, DELTA, ZC = 10, 20, 0.1, 0.66


@pytest.fixture(scope="module")
def plan():
    gait = GAITS["standard"].replace(steps=4)
    return FootstepPlan(gait, (0.0, 0.12, 0.0), (0.0, -0.12, 0.0), 0.17, 0.05, (0.1, 0.04))


@pytest.fixture(scope="module")
def feas(kernels):
    return CentroidalFeasibility(C, H, DELTA, ZC, kernels)


def osqp_feasible(A: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """OSQP's verdict on {x : lo <= A x <= hi} (a tiny regularized objective)."""
    n = A.shape[1]
    solver = osqp.OSQP()
    solver.setup(
        sp.eye(n, format="csc") * 1e-6,
        np.zeros(n),
        sp.csc_matrix(A),
        lo,
        hi,
        verbose=False,
        eps_abs=1e-9,
        eps_rel=1e-9,
        eps_prim_inf=1e-7,
        max_iter=200000,
        polishing=True,
    )
    status = solver.solve(raise_error=False).info.status
    assert status in ("solved", "primal infeasible", "solved inaccurate"), status
    return status != "primal infeasible"


def centroidal_rows(feas, lo, hi, z_ref, x0, xd0):
    """Stability (15) and ZMP (12) over the CoM accelerations of one axis, as lo <= A x <= hi."""
    mu = x0 + DELTA * np.arange(C) * xd0
    phi = x0 + (1 / feas.eta + C * DELTA) * xd0
    tail = feas.tail_weights @ z_ref[C : H + 1]
    A = np.vstack([feas.M, feas.Phi_u[None]])
    return A, np.concatenate([lo[:C] - mu, [tail - phi]]), np.concatenate([hi[:C] - mu, [tail - phi]])


@pytest.mark.parametrize("t", [0.0, 1.35, 2.2, 3.05])
def test_region_predicts_osqp_verdict(feas, plan, t):
    """On sampled CoM states inside, outside and near the border, F^k's verdict is OSQP's."""
    rng = np.random.default_rng(int(t * 100))
    times = t + DELTA * np.arange(H + 1)
    lo, hi, z_ref = *plan.zmp_box(times), plan.zmp_reference(times)
    region = feas.at(plan, t)
    width = region.f_max - region.f_min
    checked = {True: 0, False: 0}
    for axis in (0, 1):
        for _ in range(40):
            # place f at a chosen position relative to the region, |distance| >= 0.5% of its width
            s = rng.choice(
                [
                    rng.uniform(-1.0, 2.0),
                    rng.uniform(-0.05, -0.005),
                    rng.uniform(1.005, 1.05),
                    rng.uniform(0.005, 0.995),
                ]
            )
            f = region.f_min[axis] + s * width[axis]
            xd0 = rng.uniform(-0.5, 0.5)
            x0 = (f - feas.b * xd0) / feas.a
            inside = 0.0 <= s <= 1.0
            A, l, u = centroidal_rows(feas, lo[:, axis], hi[:, axis], z_ref[:, axis], x0, xd0)
            assert osqp_feasible(A, l, u) == inside, (axis, s, x0, xd0)
            checked[inside] += 1
    assert checked[True] > 10 and checked[False] > 10


def test_convex_combination_is_feasible(feas, plan):
    """The constructive half of the proof, (21)-(23): alpha Xdd_min + (1 - alpha) Xdd_max is feasible."""
    t = 1.35
    times = t + DELTA * np.arange(H + 1)
    lo, hi, z_ref = *plan.zmp_box(times), plan.zmp_reference(times)
    region = feas.at(plan, t)
    for axis in (0, 1):
        for alpha in (0.0, 0.3, 0.5, 1.0):
            f = alpha * region.f_min[axis] + (1 - alpha) * region.f_max[axis]
            xd0 = 0.1
            x0 = (f - feas.b * xd0) / feas.a
            mu = x0 + DELTA * np.arange(C) * xd0
            Xdd = alpha * np.linalg.solve(feas.M, lo[:C, axis] - mu) + (1 - alpha) * np.linalg.solve(
                feas.M, hi[:C, axis] - mu
            )
            zmp = feas.M @ Xdd + mu
            assert np.all(zmp >= lo[:C, axis] - 1e-9) and np.all(zmp <= hi[:C, axis] + 1e-9)
            xu = feas.Phi_u @ Xdd + x0 + (1 / feas.eta + C * DELTA) * xd0
            assert xu == pytest.approx(feas.tail_weights @ z_ref[C:, axis], abs=1e-9)


def test_region_matches_whole_body_qp_on_g1(feas, plan):
    """Proposition 1 with the robot's own CoM Jacobians: the verdict over nu_dot is the region's."""
    from jismpc.model.robot import Robot

    robot = Robot("g1")
    rng = np.random.default_rng(3)
    t = 2.2
    times = t + DELTA * np.arange(H + 1)
    lo, hi, z_ref = *plan.zmp_box(times), plan.zmp_reference(times)
    region = feas.at(plan, t)
    qs = np.repeat(robot.q0[None], C, axis=0)
    lin = robot.linearize(qs, np.zeros((C, robot.nv)))
    nv = robot.nv
    for axis in (0, 1):
        for s in (-0.3, -0.01, 0.02, 0.5, 0.98, 1.01, 1.4):
            f = region.f_min[axis] + s * (region.f_max[axis] - region.f_min[axis])
            xd0 = rng.uniform(-0.3, 0.3)
            x0 = (f - feas.b * xd0) / feas.a
            A_c, l, u = centroidal_rows(feas, lo[:, axis], hi[:, axis], z_ref[:, axis], x0, xd0)
            J = lin.J_com[:, axis]  # (C, nv): xddot^i = J[i] nu_dot^i (+ zero drift at rest)
            A = np.hstack([A_c[:, i : i + 1] * J[i][None] for i in range(C)])
            assert A.shape == (C + 1, C * nv)
            assert osqp_feasible(A, l, u) == (0.0 <= s <= 1.0), (axis, s)


def test_region_margin_and_bad_inputs(feas):
    region = FeasibilityRegion(np.array([-1.0, -2.0]), np.array([1.0, 2.0]))
    assert region.margin(np.zeros(2)) == pytest.approx(1.0)
    assert region.contains(np.array([0.9, -1.9]))
    assert not region.contains(np.array([1.1, 0.0]))
    with pytest.raises(ValueError, match="H"):
        CentroidalFeasibility(10, 5, 0.1, 0.6)
    with pytest.raises(ValueError, match="com_height"):
        CentroidalFeasibility(10, 20, 0.1, -1.0)
    with pytest.raises(ValueError, match="lo"):
        feas.regions(np.zeros((3, 2)), np.zeros((40, 2)), np.zeros((40, 2)), 1)
