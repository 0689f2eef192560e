"""The ZMP rows (11) with the CoM's vertical motion (jismpc.control.zmp_height): the motion's ZMP on the
auxiliary trajectory, to second order off it, where the paper's constant-height rows are off by mm."""

from __future__ import annotations

import csv

import numpy as np
import pinocchio as pin
import pytest

from jismpc.app.run import WalkConfig, make_plan, walk
from jismpc.control.mpc import JISMPC, MPCParams
from jismpc.control.zmp_height import constant_height_terms, varying_height_terms
from jismpc.errors import ConfigError
from jismpc.model.robot import Robot
from jismpc.plan.footstep_plan import GAITS
from jismpc.reference import GRAVITY, angular_momentum_zmp_gains
from jismpc.sim.ideal import motion_zmp

C, DELTA = 10, 0.1


@pytest.fixture(scope="module")
def robot():
    return Robot("g1")


def _rollout(robot, seed: int):
    """A linearization along C nodes of random accelerations w (C, nv) from a perturbed posture."""
    rng = np.random.default_rng(seed)
    w = 0.5 * rng.standard_normal((C, robot.nv))
    qs, vs = np.empty((C, robot.nq)), np.empty((C, robot.nv))
    qs[0], vs[0] = (
        pin.integrate(robot.model, robot.q0, 0.05 * rng.standard_normal(robot.nv)),
        0.3 * rng.standard_normal(robot.nv),
    )
    for i in range(C - 1):
        qs[i + 1] = pin.integrate(robot.model, qs[i], vs[i] * DELTA + w[i] * DELTA**2 / 2)
        vs[i + 1] = vs[i] + w[i] * DELTA
    return robot.linearize(qs, vs), w, rng


def _gains(robot):
    g_lx, g_ly = angular_momentum_zmp_gains(robot.mass)
    return g_ly, g_lx  # x uses M_ly, y uses M_lx


def _exact(robot, c, c_dd, l_dot):
    """The ZMP (2,) of a CoM at c with acceleration c_dd and angular-momentum rate l_dot (ideal.motion_zmp's)."""
    f_z = robot.mass * (GRAVITY + c_dd[2])
    return np.array(
        [c[0] - (c[2] * robot.mass * c_dd[0] + l_dot[1]) / f_z, c[1] - (c[2] * robot.mass * c_dd[1] - l_dot[0]) / f_z]
    )


def _linear(terms, i, c, c_dd, l_dot):
    """The rows' ZMP at node i: x_c + k_acc xddot + k_z z + k_zdd zddot + k_l ldot + k_0."""
    l = np.array([l_dot[1], l_dot[0]])
    return (
        c[:2]
        + terms.k_acc[:, i] * c_dd[:2]
        + terms.k_z[:, i] * c[2]
        + terms.k_zdd[:, i] * c_dd[2]
        + terms.k_l[:, i] * l
        + terms.k_0[:, i]
    )


def test_terms_are_the_motion_zmp_on_the_auxiliary_trajectory_and_second_order_off_it(robot):
    lin, w, rng = _rollout(robot, 0)
    terms = varying_height_terms(lin, w, _gains(robot))
    paper = constant_height_terms(C, np.sqrt(GRAVITY / lin.com[0, 2]), _gains(robot))
    paper_error = 0.0
    for i in range(C):
        c_dd = lin.J_com[i] @ w[i] + lin.d_com[i]
        l_dot = lin.A_l[i] @ w[i] + lin.d_l[i]
        exact = _exact(robot, lin.com[i], c_dd, l_dot)
        np.testing.assert_allclose(_linear(terms, i, lin.com[i], c_dd, l_dot), exact, rtol=0, atol=1e-12)
        paper_error = max(paper_error, np.abs(_linear(paper, i, lin.com[i], c_dd, l_dot) - exact).max())
        dw, dz = rng.standard_normal(robot.nv), 0.02 * rng.standard_normal()
        errors = []
        for eps in (1e-2, 5e-3):  # off the auxiliary trajectory: in the accelerations and the height
            c = lin.com[i] + [0.0, 0.0, eps * dz]
            c_dd_, l_dot_ = lin.J_com[i] @ (w[i] + eps * dw) + lin.d_com[i], lin.A_l[i] @ (w[i] + eps * dw) + lin.d_l[i]
            errors.append(np.abs(_linear(terms, i, c, c_dd_, l_dot_) - _exact(robot, c, c_dd_, l_dot_)).max())
        assert 3.0 < errors[0] / errors[1] < 5.0, (i, errors)  # second order
    assert paper_error > 1e-3, paper_error  # the paper's rows miss the vertical motion by more than a mm here


def test_terms_check_their_input(robot):
    lin, w, _ = _rollout(robot, 1)
    with pytest.raises(ConfigError, match="auxiliary accelerations"):
        varying_height_terms(lin, w[:, :-1], _gains(robot))
    with pytest.raises(ConfigError, match="zmp_height"):
        MPCParams(zmp_height="exact")


def test_the_controllers_zmp_at_k_is_the_motion_zmp_of_its_auxiliary_accelerations(robot):
    """(11) at node k evaluated at the auxiliary accelerations: the motion's ZMP with a varying height
    (1e-9), off by 0.1 mm or more with the paper's constant height."""
    plan = make_plan(robot, GAITS["standard"].replace(steps=1))
    _, w, _ = _rollout(robot, 2)
    errors = {}
    for zmp_height in ("varying", "constant"):
        mpc = JISMPC(robot, plan, MPCParams(zmp_height=zmp_height))
        mpc._w = w.copy()  # a previous plan that moves the CoM vertically
        q, v = robot.q0.copy(), 0.2 * np.random.default_rng(3).standard_normal(robot.nv)
        mpc.step(0.0, q, v)
        lin, w_bar = mpc._last[3], mpc._w_shift
        P_z, p_z = mpc._zmp_rows(lin, lin.com[0, :2], lin.com_vel[0, :2])
        rows = P_z[[0, C]] @ w_bar.reshape(-1) + p_z[[0, C]]
        errors[zmp_height] = np.abs(rows - motion_zmp(lin, w_bar[0], robot.mass, GRAVITY)[0]).max()
    assert errors["varying"] < 1e-9, errors
    assert errors["constant"] > 1e-4, errors


def test_varying_height_predicts_the_ideal_loops_zmp_where_the_papers_rows_miss_it(tmp_path):
    """G1's long-step as jismpc.plan.footstep_plan.GAITS has it (flat soles), two steps without a simulator (the motion's
    ZMP measured exactly): the predicted ZMP within 1.5 mm of the motion's with a varying height; the paper's
    rows miss it by more than 3 mm."""
    worst = {}
    for zmp_height in ("varying", "constant"):
        config = WalkConfig(
            robot="g1",
            gait="long-step",
            simulator="ideal",
            mpc_overrides={"zmp_height": zmp_height},
            gait_overrides={"steps": 2},
            gait_tuning=False,
        )
        result = walk(config, out_dir=tmp_path / zmp_height)
        assert result.summary["steps_completed"] == 2 and result.summary["qp_failures"] == 0, result.summary
        assert result.summary["zmp_height"] == zmp_height
        with open(tmp_path / zmp_height / "log.csv") as f:
            rows = [r for r in csv.DictReader(f) if r["zmp_x"] not in ("", "nan")]
        worst[zmp_height] = max(
            np.hypot(float(r["zmp_x"]) - float(r["zmp_pred_x"]), float(r["zmp_y"]) - float(r["zmp_pred_y"]))
            for r in rows
        )
    assert worst["varying"] < 1.5e-3, worst
    assert worst["constant"] > 3e-3, worst
