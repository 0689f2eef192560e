"""The torso's reference follows the plan's heading (FootstepPlan.heading_at, jismpc.control.torso): the heading of a
straight plan is exactly 0, a turning plan's rises with its steps between the feet's yaws; both controllers
report no torso error at a state turned by it, and the torso turns with the feet in the ideal loop."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from jismpc.app.run import make_plan
from jismpc.control import torso
from jismpc.errors import ConfigError
from jismpc.model.robot import Robot
from jismpc.plan import sources
from jismpc.plan.footstep_plan import GAITS, FootstepPlan
from jismpc.plan.footsteps import repeat

SOLE, BOX = (0.2, 0.1), (0.06, 0.04)  # the box fits the sole up to 0.67 rad
LEFT, RIGHT = (0.3, -0.1, 0.04), (0.3, -0.3, -0.02)  # toed out: the initial heading is 0.01 rad


def test_a_straight_plan_has_a_constant_heading_exactly():
    plan = FootstepPlan(GAITS["standard"].replace(steps=5), LEFT, RIGHT, *SOLE, zmp_box=BOX)
    t = np.linspace(-1.0, plan.duration + 1.0, 2001)
    np.testing.assert_array_equal(plan.heading_at(t), np.zeros(t.size))
    np.testing.assert_array_equal(torso.references(np.eye(3), plan.heading_at(t[:3])), np.tile(np.eye(3), (3, 1, 1)))
    with pytest.raises(ConfigError, match="times"):
        plan.heading_at(np.zeros((2, 2)))


def test_a_turning_plan_heading_rises_a_step_at_a_time_between_the_feet():
    plan = FootstepPlan.from_footsteps(
        GAITS["standard"], repeat(LEFT, RIGHT, 0.1, 0.0, 0.1, steps=6), *SOLE, zmp_box=BOX
    )
    t = np.arange(-0.5, plan.duration + 0.5, 1e-3)
    psi = plan.heading_at(t)
    a, b = (plan.foot_references(foot, t)[3] for foot in ("left", "right"))
    circular = np.arctan2(np.sin(a) + np.sin(b), np.cos(a) + np.cos(b)) - plan.heading
    np.testing.assert_allclose(psi, circular, rtol=0, atol=1e-12)  # the feet's circular mean from the start's
    assert np.all(psi >= np.minimum(a, b) - plan.heading - 1e-12) and np.all(
        psi <= np.maximum(a, b) - plan.heading + 1e-12
    )
    assert np.abs(np.diff(psi)).max() < 1e-3  # continuous: at most 0.3 rad/s on this 1 ms grid
    landed = plan.heading_at(np.array([s.t_land + 0.1 for s in plan.footsteps[2:]]))  # each double support
    # 0.1 rad a step; the first step (in place) turns none, the next and the closing one one foot each
    np.testing.assert_allclose(np.diff(landed), [0.05, 0.1, 0.1, 0.1, 0.05], atol=1e-12)
    assert psi[-1] == pytest.approx(0.4, abs=1e-12) and psi[0] == 0.0


@pytest.fixture(scope="module")
def g1():
    return Robot("g1")


def test_the_heading_rate_is_zero_on_a_straight_plan_and_the_heading_s_derivative_on_a_turning_one():
    straight = FootstepPlan(GAITS["standard"].replace(steps=5), LEFT, RIGHT, *SOLE, zmp_box=BOX)
    t = np.linspace(-1.0, straight.duration + 1.0, 2001)
    np.testing.assert_array_equal(torso.heading_rates(straight.heading_at, t), np.zeros(t.size))
    plan = FootstepPlan.from_footsteps(
        GAITS["standard"], repeat(LEFT, RIGHT, 0.1, 0.0, 0.1, steps=6), *SOLE, zmp_box=BOX
    )
    t = np.arange(-0.5, plan.duration + 0.5, 1e-3)
    rate = torso.heading_rates(plan.heading_at, t)
    psi = plan.heading_at(t)
    np.testing.assert_allclose(np.gradient(psi, t), rate, rtol=0, atol=2e-3 * np.abs(rate).max())
    turned = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))])  # trapezoid
    np.testing.assert_allclose(turned, psi - psi[0], rtol=0, atol=1e-5)
    assert rate.min() >= 0.0 and rate.max() > 0.1  # a left turn's swings, still in double support


def test_the_momentum_reference_is_the_whole_body_turning_rigidly_at_the_rate(g1):
    """``I_zz`` (ccrba) against ``A_l`` of the rigid rotation about the vertical through the CoM, at a bent q."""
    q = g1.q0.copy()
    q[7:] += 0.1 * np.sin(np.arange(g1.nj))
    q[7:] = np.clip(q[7:], g1.q_min, g1.q_max)
    lin = g1.linearize(q[None], np.zeros((1, g1.nv)))
    R = pin.Quaternion(*q[[6, 3, 4, 5]]).matrix()
    spin = np.zeros(g1.nv)  # 1 rad/s about z through the CoM, in the free flyer's local coordinates
    spin[:3] = R.T @ np.cross([0.0, 0.0, 1.0], q[:3] - lin.com[0])
    spin[3:6] = R.T @ [0.0, 0.0, 1.0]
    rate = np.array([0.0, 0.3, -0.2])
    l_ref = torso.momentum_references(g1.model, g1.model.createData(), q, rate)
    np.testing.assert_allclose(l_ref[:, 2], (lin.A_l[0] @ spin)[2] * rate, rtol=1e-12, atol=1e-12)
    assert np.all(l_ref[:, :2] == 0.0) and l_ref[1, 2] > 0.0
    np.testing.assert_array_equal(torso.momentum_references(g1.model, None, q, np.zeros(4)), np.zeros((4, 3)))


def test_the_torso_error_is_zero_at_a_state_turned_by_the_heading(g1):
    from jismpc.control.ismpc import ISMPC
    from jismpc.control.mpc import JISMPC, MPCParams

    plan = make_plan(g1, GAITS["standard"].replace(steps=4), sources.Repeat(0.1, 0.0, 0.05))
    t = plan.footsteps[3].t_lift + 0.35  # mid-swing, turning
    psi = float(plan.heading_at(np.array([t]))[0])
    assert 0.01 < psi < 0.04
    q = g1.q0.copy()
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(0.0, 0.0, psi) @ pin.Quaternion(*g1.q0[[6, 3, 4, 5]]).matrix()).coeffs()
    for ctrl in (JISMPC(g1, plan), JISMPC(g1, plan, MPCParams.for_robot(g1, prediction="anchored")), ISMPC(g1, plan)):
        assert ctrl.step(t, q, np.zeros(g1.nv)).task_errors["torso_rad"] < 1e-12
        assert ctrl.step(t, g1.q0.copy(), np.zeros(g1.nv)).task_errors["torso_rad"] == pytest.approx(psi, rel=1e-6)


def _torso_yaw(robot: Robot, log: dict, i: int) -> float:
    """The torso frame's yaw at log row ``i`` (base pose and joints as logged)."""
    q = np.empty(robot.nq)
    q[:3] = [log[f"base_{c}"][i] for c in "xyz"]
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(*(log[f"base_{c}"][i] for c in ("roll", "pitch", "yaw")))).coeffs()
    q[7:] = [log[f"q_{name}"][i] for name in robot.joint_names]
    R = robot.linearize(q[None], np.zeros((1, robot.nv))).torso_rot[0]
    return math.atan2(R[1, 0], R[0, 0])


def test_g1_turns_its_torso_with_the_feet_in_the_ideal_loop(g1):
    """0.1 rad in 4 steps (measured while G1's world-aligned box refused turns beyond 0.104 rad). Measured: the torso ends 0.006 rad off the
    plan's final heading (-0.095 with the standing reference). Its final_base_pose_error yaw is -0.071 rad
    (-0.072 with l_ref = 0, -0.070 with the standing torso reference), the straight 4 steps' -0.071: G1's
    pelvis drift, the same on every plan; the turn itself it follows."""
    from jismpc.app.run import WalkConfig, walk

    res = walk(WalkConfig(footsteps=(0.1, 0.0, 0.05), simulator="ideal", gait_overrides={"steps": 4}))
    s = res.summary
    assert not s["fell"] and s["qp_failures"] == 0 and s["steps_completed"] == 4
    turn = float(np.mean([f[2] for f in s["footsteps_planned"][-2:]]))
    assert turn == pytest.approx(0.1)
    error = _torso_yaw(g1, res.log, -1) - _torso_yaw(g1, res.log, 0) - turn
    assert abs(error) < 0.03
    assert s["final_base_pose_error"]["position_m"] < 0.05 and abs(s["final_base_pose_error"]["yaw_rad"]) < 0.12


@pytest.mark.slow  # DART, about 25 s
def test_talos_turns_its_torso_with_the_feet_in_dart():
    """0.3 rad in 5 steps. Measured: 5/5, the torso ends 0.006 rad off the plan's heading (-0.303 with the
    standing reference); the pelvis follows with the turning l_ref (final_base_pose_error yaw -0.058 rad;
    -0.210 with l_ref = 0, -0.183 with the standing torso reference too)."""
    from jismpc.app.run import WalkConfig, walk

    res = walk(WalkConfig(robot="talos", footsteps=(0.1, 0.0, 0.1), gait_overrides={"steps": 5}))
    s = res.summary
    assert not s["fell"] and s["qp_failures"] == 0 and s["steps_completed"] == 5
    robot = Robot("talos")
    error = _torso_yaw(robot, res.log, -1) - _torso_yaw(robot, res.log, 0) - 0.3
    assert abs(error) < 0.05
    assert s["final_base_pose_error"]["position_m"] < 0.05 and abs(s["final_base_pose_error"]["yaw_rad"]) < 0.12


def test_talos_pelvis_turns_with_the_plan_with_the_turning_momentum_reference(monkeypatch):
    """0.3 rad in 5 steps, ideal loop, the hip yaws at the paper's regulation (``joint_weights`` {}, as the
    preset was before it regulated them at 0.5): with l_ref,i = (0, 0, I_zz psi_dot_i) the base ends -0.032 rad
    off the plan's heading, with l_ref = 0 (the paper's) -0.185 (the straight 5 steps: -0.014). The preset's
    hip yaws hold the pelvis either way (measured +0.001 and +0.000 rad)."""
    from jismpc.app.run import WalkConfig, walk

    plan = dict(robot="talos", footsteps=(0.1, 0.0, 0.1), simulator="ideal", gait_overrides={"steps": 5})
    yaw = {}
    for name in ("turning", "zero"):
        if name == "zero":
            monkeypatch.setattr(torso, "momentum_references", lambda model, data, q, rate: np.zeros((np.size(rate), 3)))
        for hips, config in (
            ("paper", WalkConfig(**plan, mpc_overrides={"joint_weights": {}})),
            ("preset", WalkConfig(**plan)),
        ):
            s = walk(config).summary
            assert not s["fell"] and s["qp_failures"] == 0 and s["steps_completed"] == 5
            yaw[name, hips] = s["final_base_pose_error"]["yaw_rad"]
    assert abs(yaw["turning", "paper"]) < 0.07 and abs(yaw["zero", "paper"]) > 0.14
    assert abs(yaw["zero", "paper"]) - abs(yaw["turning", "paper"]) > 0.1
    assert abs(yaw["turning", "preset"]) < 0.03 and abs(yaw["zero", "preset"]) < 0.03
