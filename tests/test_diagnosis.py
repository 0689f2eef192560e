"""The diagnosis of a failed QP names the constraints that conflict, on made-up QPs and on the controller's."""

from __future__ import annotations

import numpy as np
import pytest

from jismpc.app.run import make_plan
from jismpc.control.diagnosis import FEASIBLE, INFEASIBLE, INVALID, LP_METHODS, UNDECIDED, diagnose, feasibility
from jismpc.control.mpc import JISMPC, MPCParams
from jismpc.control.qp import QP
from jismpc.model.robot import Robot
from jismpc.plan.footstep_plan import GAITS


def _qp(rows, lo, hi, names, blocks) -> QP:
    A = np.array(rows, dtype=float)
    n = A.shape[1]
    return QP(np.eye(n), np.zeros(n), A, np.array(lo, float), np.array(hi, float), names, blocks)


def test_two_blocks_that_contradict_each_other_are_named_and_a_third_is_not():
    # push: x0 >= 1; limit: x0 <= 0; box: 0 <= x1 <= 1 (satisfiable alone and with either of the others)
    qp = _qp(
        [[1, 0], [1, 0], [0, 1]], [1, -np.inf, 0], [np.inf, 0, 1], ("push", "limit", "box"), ((0, 1), (1, 2), (2, 3))
    )
    c = diagnose(qp)
    assert c.verdict == INFEASIBLE
    assert c.culprits() == ["push", "limit"]
    assert c.without["box"] == INFEASIBLE
    assert c.as_dict()["infeasible_without"] == ["box"]
    assert "push, limit" in c.describe()


def test_finer_groups_are_tested_inside_the_blocks_the_conflict_needs_only():
    # task: x0 + x1 >= 1; limits: x0 <= 0, x1 <= -0.5; box: |x2| <= 1, x1 <= 0
    qp = _qp(
        [[1, 1, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 1, 0]],
        [1, -np.inf, -np.inf, -1, -np.inf],
        [np.inf, 0, -0.5, 1, 0],
        ("task", "limits", "box"),
        ((0, 1), (1, 3), (3, 5)),
    )
    groups = {"limit x0": np.array([1]), "limit x1": np.array([2]), "box x2": np.array([3])}
    c = diagnose(qp, groups)
    assert c.culprits() == ["task", "limits"]  # without the box, x1 <= -0.5 still leaves x0 + x1 <= -0.5
    # dropping x0's limit alone fixes it; x1's alone does not (the box still holds x1 <= 0)
    assert c.groups == {"limit x0": FEASIBLE, "limit x1": INFEASIBLE}  # the box is not needed: not refined
    assert c.culprits("groups") == ["limit x0"]


def test_a_feasible_qp_has_no_conflict():
    qp = _qp([[1, 0], [0, 1]], [0, 0], [1, 1], ("a", "b"), ((0, 1), (1, 2)))
    assert feasibility(qp.A, qp.lo, qp.hi) == FEASIBLE
    c = diagnose(qp)
    assert c.verdict == FEASIBLE and c.culprits() == [] and "feasible" in c.describe()


@pytest.mark.parametrize("field,row,value", [("A", 0, np.nan), ("lo", 1, np.nan), ("lo", 0, 2.0), ("hi", 1, -np.inf)])
def test_invalid_data_is_named_not_passed_to_the_lp_solver(field, row, value):
    """What the controller reports as "invalid data" (e.g. a NaN from a diverged state) is named as such."""
    qp = _qp([[1, 0], [0, 1]], [0, 0], [1, 1], ("a", "b"), ((0, 1), (1, 2)))
    getattr(qp, field)[row] = value
    c = diagnose(qp)
    assert c.verdict == INVALID and c.culprits() == [] and "invalid" in c.describe()


@pytest.fixture(scope="module")
def controller():
    robot = Robot("g1")
    mpc = JISMPC(robot, make_plan(robot, GAITS["standard"].replace(steps=1)), MPCParams())  # the paper's weights
    assert mpc.step(0.0, robot.q0, np.zeros(robot.nv)).ok
    return robot, mpc


def test_the_controllers_row_groups_follow_its_qp_layout(controller):
    robot, mpc = controller
    qp = mpc.condensed_qp()
    blocks = dict(zip(qp.row_names, qp.blocks))
    groups = mpc.row_groups()
    nv, C = robot.nv, mpc.params.C
    for j, name in enumerate(robot.joint_names):  # node-major rows that read that joint's accelerations only
        rows = groups[f"limits of {name}"]
        assert rows.size == C and np.all((rows >= blocks["joint_limits"][0]) & (rows < blocks["joint_limits"][1]))
        cols = np.flatnonzero(np.any(qp.A[rows] != 0, axis=0))
        assert cols.size and np.all(cols % nv == 6 + j)
    for i in range(C):  # the contact rows at node i + 1 depend on the accelerations of nodes 0..i only
        for foot in ("left", "right"):
            rows = groups[f"contact_{foot} at node {i + 1}"]
            assert np.all((rows >= blocks[f"contact_{foot}"][0]) & (rows < blocks[f"contact_{foot}"][1]))
            assert not np.any(qp.A[rows][:, (i + 1) * nv :])
            assert np.any(qp.A[rows][:, i * nv : (i + 1) * nv])


def test_a_com_state_far_outside_the_feasibility_region_is_a_conflict_of_the_zmp_box_and_joint_limits(controller):
    """The QP OSQP reports infeasible: with the CoM 0.5 m to the side at 2 m/s, keeping the ZMP (11) in
    its box takes a CoM acceleration of eta^2 (c - z) ~ 7 m/s^2 that the joints cannot sustain within
    their limits; without either block the QP is feasible, and the contacts have nothing to do with it."""
    robot, mpc = controller
    out = mpc.step(0.01, robot.q0, np.zeros(robot.nv), com_xy=np.array([0.0, 0.5]), com_vel_xy=np.array([0.0, 2.0]))
    assert not out.ok
    c = diagnose(out.qp, mpc.row_groups())
    assert c.verdict == INFEASIBLE
    assert c.culprits() == ["zmp", "joint_limits"]
    assert c.without["contact_left"] == c.without["contact_right"] == c.without["stability"] == INFEASIBLE
    # no single joint's limits explain it, the limits at any one of the first nodes do
    fine = c.culprits("groups")
    assert "joint limits at node 1" in fine and all(g.startswith("joint limits at node") for g in fine), fine


def test_an_lp_method_that_fails_numerically_hands_over_to_the_next(monkeypatch):
    """HiGHS's simplex can stop numerically on the controller's QPs (G1's long-step) where its interior
    point decides: each of LP_METHODS is tried in turn, and only if all fail is the verdict undecided."""
    import jismpc.control.diagnosis as diagnosis

    real, tried = diagnosis.linprog, []

    def flaky(c, method, **lp):  # every method but the one named in ``works`` fails numerically (status 4)
        tried.append(method)
        res = real(c, method=method, **lp)
        return res if method == works else type(res)(status=4)

    monkeypatch.setattr(diagnosis, "linprog", flaky)
    A, lo, hi = np.array([[1.0, 0.0], [1.0, 0.0]]), np.array([1.0, -np.inf]), np.array([np.inf, 0.0])
    for works in LP_METHODS[1:]:
        tried.clear()
        assert feasibility(A, lo, hi) == INFEASIBLE  # x0 >= 1 and x0 <= 0
        assert tried == list(LP_METHODS[: LP_METHODS.index(works) + 1])
        assert feasibility(A, lo, np.array([np.inf, 2.0])) == FEASIBLE
    works = None
    assert feasibility(A, lo, hi) == UNDECIDED
