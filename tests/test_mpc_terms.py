"""Every cost term of the paper's QP (Sect. V) is in JIS-MPC's Hessian, with the paper's form.

For each weight, doubling it changes the condensed Hessian by exactly (delta w) x P^T W P, where
P is built here independently from the robot's linearization with the NumPy twin: the task's
kernel (Psi for positions, Psi_v for velocities and the angular momentum of (9), a Psi + b Psi_v
for f) applied to the task's Jacobian.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from jismpc import reference as ref
from jismpc.app.run import make_plan
from jismpc.control.mpc import JISMPC, MPCParams
from jismpc.model.robot import Robot
from jismpc.plan.footstep_plan import GAITS


@pytest.fixture(scope="module")
def setup():
    robot = Robot("g1")
    plan = make_plan(robot, GAITS["standard"].replace(steps=2))
    base = MPCParams()
    C = base.C
    # at rest from q0 with a zero previous solution, the auxiliary trajectory is q0 at every node
    lin = robot.linearize(np.repeat(robot.q0[None], C, axis=0), np.zeros((C, robot.nv)))
    Psi, Psi_v = ref.prediction_matrices(C, base.delta)

    def qp(params):
        mpc = JISMPC(robot, plan, params)
        return mpc.step(0.0, robot.q0, np.zeros(robot.nv), keep_qp=True).qp, mpc

    def hessian(params):
        return qp(params)[0].H

    qp0, mpc0 = qp(base)
    H0 = qp0.H
    return robot, plan, base, lin, Psi, Psi_v, H0, mpc0, hessian, qp


def gauss_newton(K, J, W):
    P, _ = ref.condense(K, J, np.zeros(J.shape[:2]))
    return P.T @ (np.tile(W, K.shape[0])[:, None] * P)


def test_each_weight_scales_its_own_term(setup):
    robot, plan, base, lin, Psi, Psi_v, H0, mpc0, hessian, _ = setup
    C, nj = base.C, robot.nj
    S = np.zeros((nj, robot.nv))
    S[:, 6:] = np.eye(nj)
    wq = np.asarray(robot.joint_regulation_weights)
    K_f = mpc0.feas.a * Psi + mpc0.feas.b * Psi_v
    stack = lambda M: np.repeat(M[None], C, axis=0)  # noqa: E731
    terms = {
        "w_torso": gauss_newton(Psi, lin.J_torso, np.ones(3)),
        "w_feet": gauss_newton(Psi, lin.lf_J, np.ones(6)) + gauss_newton(Psi, lin.rf_J, np.ones(6)),
        "w_com_height": gauss_newton(Psi, lin.J_com[:, 2:3], np.ones(1)),
        "w_f": gauss_newton(K_f, lin.J_com[:, :2], np.ones(2)),
        "w_acc": np.eye(C * robot.nv),
        "w_joints": gauss_newton(Psi, stack(S), wq) + base.w_qdot_ratio * gauss_newton(Psi_v, stack(S), wq),
        "w_qdot_ratio": gauss_newton(Psi_v, stack(S), base.w_joints * wq),
    }
    for name, term in terms.items():
        w = getattr(base, name)
        H1 = hessian(dataclasses.replace(base, **{name: 2 * w}))
        np.testing.assert_allclose(H1 - H0, w * term, atol=1e-9 * (1 + np.abs(term).max() * w), err_msg=name)
    # the angular momentum of (9), per axis weights W_l
    w_l = np.array(base.w_l)
    H1 = hessian(dataclasses.replace(base, w_l=tuple(2 * w_l)))
    np.testing.assert_allclose(H1 - H0, gauss_newton(Psi_v, lin.A_l, w_l), atol=1e-9)


def test_zmp_tracking_replaces_feasibility_tracking(setup):
    """--track zmp: the f term leaves the Hessian and W_f weighs the ZMP rows (11) instead."""
    robot, plan, base, lin, Psi, Psi_v, H0, mpc0, hessian, qp = setup
    qp_zmp, _ = qp(dataclasses.replace(base, track="zmp"))
    K_f = mpc0.feas.a * Psi + mpc0.feas.b * Psi_v
    without_f = H0 - base.w_f * gauss_newton(K_f, lin.J_com[:, :2], np.ones(2))
    a, b = dict(zip(qp_zmp.row_names, qp_zmp.blocks))["zmp"]
    P_z = qp_zmp.A[a:b]  # the ZMP rows of (12) are P_z w + p_z
    np.testing.assert_allclose(qp_zmp.H - without_f, base.w_f * P_z.T @ P_z, atol=1e-8)


def test_contact_press_lowers_the_height_target_of_17(setup):
    """(17) holds ``v + lambda e = 0`` with the height error measured to ``contact_press`` below the
    ground: only the height rows of the feet in contact move, by ``-contact_gain * contact_press``."""
    robot, plan, base, _, _, _, _, _, _, qp = setup
    press = 1e-3
    q0, _ = qp(dataclasses.replace(base, contact_press=0.0))
    q1, _ = qp(dataclasses.replace(base, contact_press=press))
    for foot in ("left", "right"):
        a, b = q0.blocks[q0.row_names.index(f"contact_{foot}")]
        on = np.isfinite(q0.lo[a:b]).reshape(base.C, 6)
        assert on[:, 0].sum() >= base.C - 1 and (on == on[:, :1]).all()  # in contact over the first second
        np.testing.assert_array_equal(np.isfinite(q1.lo[a:b]), on.reshape(-1))
        shift = np.where(on, q1.lo[a:b].reshape(base.C, 6) - np.where(on, q0.lo[a:b].reshape(base.C, 6), 0), 0)
        expected = np.where(on, np.array([0, 0, -base.contact_gain * press, 0, 0, 0]), 0.0)
        np.testing.assert_allclose(shift, expected, atol=1e-9)
        np.testing.assert_array_equal(q1.hi[a:b][on.reshape(-1)], q1.lo[a:b][on.reshape(-1)])  # equalities
    np.testing.assert_allclose(q1.H, q0.H, atol=1e-9)


def test_landing_speed_presses_a_hovering_sole_deeper(setup):
    """A landing sole (planned in contact, not yet down) ``h`` above the ground is pressed to
    ``landing_speed / gain - h`` below it, so (17) brings it down at ``landing_speed``; on the ground, or
    up again after it was down, only ``contact_press`` acts."""
    robot, plan, base, _, _, _, _, _, _, _ = setup
    speed, h = 0.02, 1e-3
    lifted = robot.q0.copy()
    lifted[2] += h  # both soles 1 mm up, planned in contact

    def height_rhs(params, q):
        qp = JISMPC(robot, plan, params).step(0.0, q, np.zeros(robot.nv), keep_qp=True).qp
        a, b = qp.blocks[qp.row_names.index("contact_left")]
        return qp.lo[a:b].reshape(base.C, 6)[:, 2]

    for q, depth in ((lifted, speed / base.contact_gain - h), (robot.q0, base.contact_press)):
        shift = height_rhs(dataclasses.replace(base, landing_speed=speed), q) - height_rhs(base, q)
        np.testing.assert_allclose(shift, -base.contact_gain * (depth - base.contact_press), atol=1e-9)
    # once down, a sole that rises again (rocking on an edge) is held by contact_press alone
    mpc = JISMPC(robot, plan, dataclasses.replace(base, landing_speed=speed))
    mpc.step(0.0, robot.q0, np.zeros(robot.nv))
    qp = mpc.step(0.01, lifted, np.zeros(robot.nv), keep_qp=True).qp
    a, b = qp.blocks[qp.row_names.index("contact_left")]
    again = JISMPC(robot, plan, base)
    again.step(0.0, robot.q0, np.zeros(robot.nv))
    ref_qp = again.step(0.01, lifted, np.zeros(robot.nv), keep_qp=True).qp
    np.testing.assert_allclose(qp.lo[a:b], ref_qp.lo[a:b], atol=1e-12)


def test_landing_speed_lands_a_hovering_sole_sooner():
    """In the ideal loop, from rest with both soles 1.5 mm up, landing_speed 2 cm/s brings them to
    0.25 mm in 0.2 s; contact_press's exponential alone (10/s), to 0.65 mm."""
    from jismpc.sim.ideal import IdealLoop

    robot = Robot("g1")
    plan = make_plan(robot, GAITS["standard"].replace(steps=2))
    heights = {}
    for speed in (0.0, 0.02):
        mpc, loop = JISMPC(robot, plan, MPCParams(landing_speed=speed)), IdealLoop(robot)
        q = robot.q0.copy()
        q[2] += 1.5e-3
        loop.reset(q)
        for k in range(20):
            q, v = loop.state()
            loop.step(mpc.step(0.01 * k, q, v).nu_dot)
        heights[speed] = robot.linearize_one(*loop.state()).lf_pos[0, 2]
    assert 0.0 < heights[0.02] < 4e-4 < 6e-4 < heights[0.0]
    with pytest.raises(ValueError, match="landing_speed"):
        MPCParams(landing_speed=-0.01)


def test_contact_press_is_validated():
    for name, bad in (("contact_press", -1e-4), ("contact_press", 0.01), ("contact_press", float("nan"))):
        with pytest.raises(ValueError, match=name):
            MPCParams(**{name: bad})


def test_anchor_is_where_the_sole_first_is_down(setup):
    """A sole in contact is anchored (heel-off's toe edge is measured from there): while it is still 5 mm up
    the anchor follows it (no pull toward where it was at the planned contact time), then stays at its
    first pose on the ground, through a later 2 mm slide."""
    robot, plan, base, _, _, _, _, _, _, _ = setup
    mpc = JISMPC(robot, plan, base)
    sole_x0 = robot.sole_placements(robot.q0)["lf"][0][0]

    def step(dx, dz, t):
        q = robot.q0.copy()
        q[0] += dx
        q[2] += dz
        mpc.step(t, q, np.zeros(robot.nv))
        return mpc.anchors["left"][0] - sole_x0

    assert step(0.003, 0.005, 0.0) == pytest.approx(0.003, abs=1e-9)  # up: the anchor follows the sole
    assert step(0.001, 0.0005, 0.01) == pytest.approx(0.001, abs=1e-9)  # down (0.5 mm): anchored here
    assert step(0.003, 0.0, 0.02) == pytest.approx(0.001, abs=1e-9)  # slid 2 mm: the anchor stays
    assert JISMPC(robot, plan, base).anchors == {"left": None, "right": None}  # before any iteration
