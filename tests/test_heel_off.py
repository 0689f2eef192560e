"""Heel-off: the toe-strip boxes, the planned pitch, the toe edge's Jacobian and drift against finite
differences, and the condensed QP's pivot rows holding the toe edge while the heel rises."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from jismpc.errors import ConfigError
from jismpc.control.heel_off import (
    HeelOff,
    edge_linearization,
    long_strides,
    pivot_offset,
    planned_pitch,
    slide_boxes,
    strike_pitch,
)
from jismpc.sim.ideal import IdealLoop
from jismpc.control.mpc import JISMPC, MPCParams
from jismpc.plan.footstep_plan import GAITS
from jismpc.model.robot import Robot
from jismpc.app.run import make_plan

CFG = HeelOff(theta=0.5)


@pytest.fixture(scope="module")
def robot():
    return Robot("g1")


@pytest.fixture(scope="module")
def plan(robot):
    return make_plan(robot, GAITS["long-step"].replace(steps=4))


def test_settings_are_validated():
    with pytest.raises(ConfigError, match="heel_off.theta"):
        HeelOff(theta=-0.1)
    with pytest.raises(ConfigError, match="heel_off.hold must be a finite number"):
        HeelOff(hold=float("nan"))
    with pytest.raises(ConfigError, match="heel_off.strike"):
        HeelOff(strike=True)
    with pytest.raises(ConfigError, match=r"unknown field\(s\) \['pitch'\]; valid: \['theta'"):
        HeelOff.of({"pitch": 0.5})
    assert HeelOff.of({"theta": 0.4}) == HeelOff(theta=0.4)
    assert MPCParams(heel_off={"theta": 0.4}).heel_off == HeelOff(theta=0.4)


def test_long_strides(plan):
    strides = long_strides(plan, CFG)
    # the first step is in place (first_step 0) and the last closes the feet; every other is a 0.5 m stride
    assert [s.swing for s in strides] == list(plan.footsteps[3:-1])
    for s in strides:
        assert s.swing.position[0] - s.stance.position[0] == pytest.approx(0.5)
        nxt = [f for f in plan.footsteps if f.foot == s.stance.foot and f.t_lift > s.swing.t_land]
        assert s.t_off == pytest.approx(nxt[0].t_lift if nxt else plan.duration)
    assert long_strides(plan, HeelOff(min_stride=0.6)) == ()


def test_toe_strip_boxes_and_planned_pitch(plan, robot):
    s = long_strides(plan, CFG)[0]
    half, bx = robot.sole_length / 2, plan.box_size[0]
    toe = s.stance.position[0] + half
    times = np.array(
        [s.swing.t_land - 0.5, s.swing.t_land - 0.1, s.swing.t_land + 0.01, s.t_off - 0.01, s.t_off + 0.01]
    )
    lo, hi = plan.zmp_box(times)
    z = plan.zmp_reference(times)
    lo0, hi0, z0 = lo.copy(), hi.copy(), z.copy()
    slide_boxes(long_strides(plan, CFG), CFG, times, lo, hi, z, bx, half)
    np.testing.assert_array_equal(lo[[0, 4]], lo0[[0, 4]])  # before the slide and after the lift-off: untouched
    np.testing.assert_array_equal(hi[:, 1], hi0[:, 1])  # y is the moving box's
    assert (lo[1, 0], hi[1, 0]) == pytest.approx((toe - CFG.strip, toe))  # on the toe strip before touchdown
    assert lo[2, 0] == pytest.approx(toe - CFG.strip) and lo[3, 0] >= toe - CFG.strip  # rear edge held at the toe
    assert hi[3, 0] == pytest.approx(s.swing.position[0] + bx / 2, abs=0.02)  # ...while sliding onto the front sole
    np.testing.assert_allclose(z[1:4, 0], 0.5 * (lo[1:4, 0] + hi[1:4, 0]))
    np.testing.assert_array_equal(z[:, 1], z0[:, 1])
    t0 = s.swing.t_land - CFG.hold
    assert planned_pitch(long_strides(plan, CFG), CFG, s.stance.foot, t0) == (
        0.0,
        pytest.approx(CFG.theta / (s.t_off - t0)),
    )
    assert planned_pitch(long_strides(plan, CFG), CFG, s.stance.foot, s.t_off)[0] == pytest.approx(CFG.theta)
    assert planned_pitch(long_strides(plan, CFG), CFG, s.swing.foot, t0) == (0.0, 0.0)


def test_edge_point_jacobian_and_drift_by_finite_differences(robot):
    rng = np.random.default_rng(3)
    q = pin.integrate(robot.model, robot.q0, 0.3 * rng.standard_normal(robot.nv))
    v = rng.standard_normal(robot.nv)
    offset = np.array([robot.sole_length / 2, 0.0, 0.0])

    def edge(qx, vx):
        lin = robot.linearize(qx[None], vx[None])
        return edge_linearization(lin, "lf", offset)

    e, eps = edge(q, v), 1e-6
    for k in range(robot.nv):  # J_e column k: the edge point's velocity for a unit v along k
        dq = np.zeros(robot.nv)
        dq[k] = eps
        fd = (
            edge(pin.integrate(robot.model, q, dq), v).lf_pos[0] - edge(pin.integrate(robot.model, q, -dq), v).lf_pos[0]
        ) / (2 * eps)
        np.testing.assert_allclose(e.lf_J[0, :3, k], fd, atol=1e-6)
    # the drift: the edge point's acceleration at nu_dot = 0, d/dt (J_e(q) v) along q' = v
    q_plus, q_minus = pin.integrate(robot.model, q, eps * v), pin.integrate(robot.model, q, -eps * v)
    fd = (edge(q_plus, v).lf_J[0, :3] @ v - edge(q_minus, v).lf_J[0, :3] @ v) / (2 * eps)
    np.testing.assert_allclose(e.lf_d[0, :3], fd, atol=1e-5)
    np.testing.assert_allclose(
        e.lf_pos[0], robot.sole_placements(q)["lf"][0] + robot.sole_placements(q)["lf"][1] @ offset
    )


def test_pivot_rows_hold_the_toe_edge_and_lift_the_heel(robot):
    """A plan whose first step is a full 0.5 m stride: in its double support the rear sole pivots. Without a
    simulator, the QP's motion keeps the rear toe edge still (within 2 mm) while the heel rises by at least
    the planned pitch, and the rows are active in the QP (pivot nodes counted)."""
    gait = GAITS["long-step"].replace(
        steps=2,
        first_step=1.0,
        initial_double_support=0.4,
        com_height_offset=-0.02,
        swing_time_law="cubic",
        swing_height=0.04,
    )
    plan = make_plan(robot, gait)
    params = MPCParams(
        heel_off=CFG,
        qp_solver="proxqp",
        delta=0.05,
        C=20,
        H=40,
        w_acc=1e-2,
        w_feet=3e4,
        w_feet_vel=50.0,
        w_torso=3.0,
        w_com_height=100.0,
        w_l=(1e-2, 1e-2, 1.0),
    )
    pytest.importorskip("proxsuite")
    mpc = JISMPC(robot, plan, params, com_height=robot.com_height - 0.02)
    loop = IdealLoop(robot)
    s = long_strides(plan, CFG)[0]
    rear = "lf" if s.stance.foot == "left" else "rf"
    toe0 = pitch = None
    while loop.time < s.t_off - 0.02:
        q, v = loop.state()
        out = mpc.step(loop.time, q, v)
        assert out.ok, (loop.time, out.status)
        loop.step(out.nu_dot)
        p, R = robot.sole_placements(loop.state()[0])[rear]
        toe = p + R @ np.array([robot.sole_length / 2, 0.0, 0.0])
        if loop.time >= s.swing.t_land + 0.02:  # in the double support, pivoting
            toe0 = toe if toe0 is None else toe0
            np.testing.assert_allclose(toe, toe0, atol=2e-3)
            pitch = pin.rpy.matrixToRpy(R)[1]
    assert mpc.pivot_nodes > 0
    assert toe0 is not None and abs(toe0[2]) < 2e-3
    theta_end, _ = planned_pitch(mpc._strides, CFG, s.stance.foot, s.t_off - 0.02)
    assert pitch >= theta_end - 0.05, (pitch, theta_end)


def test_pivot_offset_is_the_rotation_about_the_edge():
    half = 0.1
    for theta in (0.4, -0.25):  # heel up about the toe; toe up about the heel
        e = np.array([np.sign(theta) * half, 0.0, 0.0])
        R = pin.rpy.rpyToMatrix(0.0, theta, 0.0)
        expected = e - R @ e  # the center moved so that the edge point stays where the flat sole had it
        (dx, dz), (dx_dot, dz_dot) = pivot_offset(np.array([theta]), np.array([1.0]), half)
        np.testing.assert_allclose([dx[0], dz[0]], expected[[0, 2]], atol=1e-12)
        eps = 1e-7
        (dx2, dz2), _ = pivot_offset(np.array([theta + eps]), np.array([1.0]), half)
        np.testing.assert_allclose([dx_dot[0], dz_dot[0]], [(dx2[0] - dx[0]) / eps, (dz2[0] - dz[0]) / eps], atol=1e-6)


def test_heel_strike_pitch_and_box(plan, robot):
    cfg = HeelOff(theta=0.5, strike=0.2, tilt=0.3, roll=0.18)
    strides = long_strides(plan, cfg)
    s = strides[0]
    foot, t_land = s.swing.foot, s.swing.t_land
    assert strike_pitch(strides, cfg, foot, t_land - 0.3) == pytest.approx((0.0, -0.2 / 0.3))
    assert strike_pitch(strides, cfg, foot, t_land - 1e-9)[0] == pytest.approx(-0.2)
    assert strike_pitch(strides, cfg, foot, t_land + 0.09) == pytest.approx((-0.1, 0.2 / 0.18))
    assert strike_pitch(strides, cfg, foot, t_land + 0.18) == (0.0, 0.0)
    assert strike_pitch(strides, HeelOff(), foot, t_land - 0.1) == (0.0, 0.0)  # strike 0: lands flat
    half = robot.sole_length / 2
    times = np.array([t_land + 0.1, t_land + 0.2])
    lo, hi = plan.zmp_box(times)
    z = plan.zmp_reference(times)
    slide_boxes(strides, cfg, times, lo, hi, z, plan.box_size[0], half)
    heel = s.swing.position[0] - half
    assert hi[0, 0] <= heel + cfg.strip + 1e-12 and lo[0, 0] <= hi[0, 0]  # behind the heel edge while it rolls
    assert hi[1, 0] > heel + cfg.strip  # then onto the front sole
