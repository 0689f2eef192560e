"""Move blocking (``MPCParams.blocking``): the condensed QP over groups of accelerations, each held over its nodes.

``w = B w_b`` with ``B = N kron I``: the blocked QP is the full one restricted to such sequences, the contact
rows (17) of a group's inner nodes freed (one held acceleration cannot keep a sole still at two nodes of a
moving Jacobian). Its optimum is the full QP's optimum among blocked sequences, and it satisfies every row
it keeps."""

from __future__ import annotations

import time

import numpy as np
import pytest

from jismpc.app.run import WalkConfig, make_controller, make_plan
from jismpc.control.mpc import MPCParams
from jismpc.control.qp import QP
from jismpc.control.solvers import make_solver
from jismpc.control.solvers.base import failed
from jismpc.errors import ConfigError
from jismpc.model.robot import Robot
from jismpc.sim.ideal import IdealLoop

GROUPS = (1, 1, 1, 1, 2, 2, 2)  # C = 10
# G1's weights of before session 23 (W_nu_dot 1e-2, feet 3e3): with W_nu_dot 1e-4 and the feet at 5e3 the blocked QP was infeasible
# at 1.2 s, where the full one is not (docs/walking-region.md, section 18); these tests need a feasible mid-swing state
MPC = {"qp_solver": "daqp", "prediction": "anchored", "w_acc": 1e-2, "w_feet": 3e3, "blocking": GROUPS}


@pytest.fixture(scope="module")
def robot():
    return Robot("g1")


def _walk_to(robot, t_end: float, mpc: dict):
    """G1's 0.4 m/s gait in the ideal loop up to ``t_end`` (mid-swing of its first step at 1.2 s)."""
    config = WalkConfig(
        gait_overrides=dict(speed=0.4, step_duration=0.8, single_support=0.56, steps=3),
        simulator="ideal",
        mpc_overrides=mpc,
    )
    plan = make_plan(robot, config.gait_params())
    ctrl = make_controller(config, robot, plan)
    sim = IdealLoop(robot)
    sim.reset()
    out = None
    while sim.time < t_end - 1e-9:
        q, v = sim.state()
        out = ctrl.step(sim.time, q, v)
        assert out.ok, out.status
        sim.step(out.nu_dot)
    return ctrl, out


@pytest.fixture(scope="module")
def mid_swing(robot):
    return _walk_to(robot, 1.2, MPC)


def _expand(z: np.ndarray, nv: int) -> np.ndarray:
    rows = np.repeat(np.arange(len(GROUPS)), GROUPS)
    return z.reshape(len(GROUPS), nv)[rows].reshape(-1)


def _inner_contact_rows(ctrl) -> np.ndarray:
    starts = np.cumsum((0,) + GROUPS)
    inner = [i for a, e in zip(starts[:-1], starts[1:]) for i in range(a, e - 1)]
    rows = []
    for foot in ("left", "right"):
        a, _ = ctrl._blocks[f"contact_{foot}"]
        rows += [a + 6 * i + j for i in inner for j in range(6)]
    return np.array(rows)


def test_blocked_qp_is_the_full_qp_on_blocked_sequences(mid_swing):
    """Objective and rows of the blocked QP at z equal the full QP's at w = B z (random z), to 1e-10 relative."""
    ctrl, _ = mid_swing
    full, blocked = ctrl.condensed_qp(), ctrl.blocked_qp()
    rng = np.random.default_rng(0)
    for _ in range(3):
        z = rng.standard_normal(blocked.n)
        w = _expand(z, ctrl.nv)
        assert blocked.objective(z) == pytest.approx(full.objective(w), rel=1e-10)
        np.testing.assert_allclose(blocked.A @ z, full.A @ w, rtol=1e-10, atol=1e-10 * np.abs(full.A @ w).max())
    freed = _inner_contact_rows(ctrl)
    kept = np.setdiff1d(np.arange(full.A.shape[0]), freed)
    assert np.all(np.isinf(blocked.lo[freed])) and np.all(np.isinf(blocked.hi[freed]))
    np.testing.assert_array_equal(blocked.lo[kept], full.lo[kept])
    np.testing.assert_array_equal(blocked.hi[kept], full.hi[kept])
    assert np.any(np.isfinite(full.lo[freed])), "mid-swing the support foot's inner-node rows are held in the full QP"


def test_step_returns_the_optimum_among_blocked_sequences(mid_swing):
    """The step's plan holds each group's acceleration, satisfies every kept row, and is the full QP's optimum
    with the groups' accelerations tied by equality rows (solved separately, DAQP): equal to 1e-6."""
    ctrl, out = mid_swing
    full, nv = ctrl.condensed_qp(), ctrl.nv
    w = out.w.reshape(-1)
    starts = np.cumsum((0,) + GROUPS)
    for a, e in zip(starts[:-1], starts[1:]):
        np.testing.assert_array_equal(out.w[a:e], np.broadcast_to(out.w[a], (e - a, nv)))
    lo, hi = full.lo.copy(), full.hi.copy()
    lo[_inner_contact_rows(ctrl)], hi[_inner_contact_rows(ctrl)] = -np.inf, np.inf
    tie = []
    for a, e in zip(starts[:-1], starts[1:]):
        for i in range(a + 1, e):
            row = np.zeros((nv, full.n))
            row[:, a * nv : (a + 1) * nv], row[:, i * nv : (i + 1) * nv] = np.eye(nv), -np.eye(nv)
            tie.append(row)
    A = np.vstack([full.A, *tie])
    tied = QP(
        full.H,
        full.g,
        A,
        np.concatenate([lo, np.zeros(A.shape[0] - lo.size)]),
        np.concatenate([hi, np.zeros(A.shape[0] - hi.size)]),
    )
    ref = make_solver("daqp").solve_qp(tied)
    assert ref.ok, ref.status
    assert tied.violation(w).max() < 1e-6
    np.testing.assert_allclose(w, ref.x, atol=1e-6 * max(1.0, np.abs(ref.x).max()))


def test_groups_of_one_are_no_blocking(robot):
    """blocking = (1,) * C is the unblocked controller, step for step (1e-8)."""
    _, plain = _walk_to(robot, 0.3, {"qp_solver": "daqp", "prediction": "anchored"})
    _, ones = _walk_to(robot, 0.3, {"qp_solver": "daqp", "prediction": "anchored", "blocking": (1,) * 10})
    np.testing.assert_allclose(ones.w, plain.w, atol=1e-8 * max(1.0, np.abs(plain.w).max()))


@pytest.mark.parametrize("groups", [(1, 2), (0, 10), (-1, 11), (1.5, 8.5), (True,) * 10, "ab", 3])
def test_bad_groups_are_rejected_with_the_rule(groups):
    with pytest.raises(ConfigError, match="blocking: expected positive whole group sizes summing to C=10"):
        MPCParams(blocking=groups)


def test_blocking_takes_any_sequence_of_group_sizes():
    assert MPCParams(blocking=np.array([5, 5])).blocking == (5, 5)


def test_a_failed_blocked_qp_is_kept_as_solved(robot, monkeypatch):
    """A failed step keeps the QP the solver got, over the groups: the full QP can be feasible where the blocked one
    is not, so `jismpc diagnose` must judge the blocked one."""
    ctrl, _ = _walk_to(robot, 0.3, MPC)
    got = []

    def fail(qp, x0=None, y0=None):
        got.append(qp)
        return failed("primal infeasible", qp.n, qp.A.shape[0], x0, time.perf_counter())

    monkeypatch.setattr(ctrl._solver, "solve_qp", fail)
    q, v = ctrl._last[1], ctrl._last[2]
    out = ctrl.step(0.31, q, v)
    assert not out.ok and out.qp is got[0]
    assert out.qp.n == len(GROUPS) * ctrl.nv < ctrl.condensed_qp().n
