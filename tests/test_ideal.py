"""The ideal loop: the robot moves exactly as commanded; the ZMP it reports is the motion's, exactly."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from jismpc.app.run import WalkConfig, walk
from jismpc.errors import ConfigError
from jismpc.model.robot import Robot
from jismpc.sim.ideal import IdealConfig, IdealLoop, motion_zmp

G = 9.81


@pytest.fixture(scope="module")
def robot():
    return Robot("g1")


def _zmp_from_momentum_rate(robot, q, v, a, dt=1e-6):
    """The ZMP from a finite difference of Pinocchio's centroidal momentum h = (m c_dot, l) along (q, v, a)."""
    model, data = robot.model, robot.data
    h0 = pin.computeCentroidalMomentum(model, data, q, v).vector.copy()
    c = data.com[0].copy()
    q1, v1 = robot.integrate(q, v, a, dt)
    h1 = pin.computeCentroidalMomentum(model, data, q1, v1).vector.copy()
    h_dot = (h1 - h0) / dt
    f = h_dot[:3] + robot.mass * np.array([0.0, 0.0, G])  # ground force
    tau = h_dot[3:]  # moment about the CoM
    return np.array([c[0] - (c[2] * h_dot[0] + tau[1]) / f[2], c[1] - (c[2] * h_dot[1] - tau[0]) / f[2]]), f[2]


def test_motion_zmp_is_the_zmp_of_the_centroidal_momentum_rate(robot):
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = pin.integrate(robot.model, robot.q0, 0.1 * rng.standard_normal(robot.nv))
        v, a = 0.5 * rng.standard_normal(robot.nv), 0.5 * rng.standard_normal(robot.nv)  # ground force ~ m g
        zmp, f_z = motion_zmp(robot.linearize_one(q, v), a, robot.mass, G)
        ref, f_ref = _zmp_from_momentum_rate(robot, q, v, a)
        assert f_z > 0.5 * robot.mass * G  # away from free fall, where the ZMP is ill-conditioned
        assert np.allclose(zmp, ref, atol=1e-5), (zmp, ref)
        assert f_z == pytest.approx(f_ref, rel=1e-4)


def test_standing_still_needs_the_zmp_under_the_com(robot):
    zmp, f_z = motion_zmp(robot.linearize_one(robot.q0, np.zeros(robot.nv)), np.zeros(robot.nv), robot.mass, G)
    assert np.allclose(zmp, robot.com(robot.q0)[:2], atol=1e-12)
    assert f_z == pytest.approx(robot.mass * G)
    # in free fall no ground force is needed, and there is no ZMP
    lin = robot.linearize_one(robot.q0, np.zeros(robot.nv))
    fall = np.zeros(robot.nv)
    fall[2] = -2 * G  # base accelerating down faster than gravity
    assert np.isnan(motion_zmp(lin, fall, robot.mass, G)[0]).all()


def test_step_integrates_the_command_and_keeps_joints_in_their_limits(robot):
    loop = IdealLoop(robot)
    rng = np.random.default_rng(0)
    a = 0.5 * rng.standard_normal(robot.nv)
    q_next, v_next = robot.integrate(robot.q0, np.zeros(robot.nv), a, loop.config.dt)
    loop.step(a)
    q, v = loop.state()
    assert np.allclose(q, q_next, atol=1e-14) and np.allclose(v, v_next, atol=1e-14)
    assert loop.time == pytest.approx(0.01)
    m = loop.measure()
    assert m.feet_in_contact == (True, True) and not m.push_active and np.isfinite(m.zmp).all()
    j = robot.joint_names.index("left_knee_joint")
    a = np.zeros(robot.nv)
    a[6 + j] = -1e6  # would drive the knee far past its lower limit in one period
    loop.step(a)
    assert loop.state()[0][7 + j] >= robot.q_min[j] - 1e-12
    assert not loop.fallen()


def test_fall_and_bad_input(robot):
    loop = IdealLoop(robot)
    q = robot.q0.copy()
    q[2] *= 0.5
    loop.reset(q)
    assert not loop.fallen()  # measured from where it starts
    loop.reset()
    loop._q[2] *= 0.5
    assert loop.fallen()
    with pytest.raises(ConfigError, match="nu_dot"):
        loop.step(np.zeros(robot.nv - 1))
    with pytest.raises(ConfigError, match="contact_height"):
        IdealConfig(contact_height=0.0)
    with pytest.raises(ConfigError, match="push"):
        from jismpc.sim.dart import Push

        WalkConfig(simulator="ideal", push=Push(0.0, 40.0))
    with pytest.raises(ConfigError, match="simulator"):
        WalkConfig(simulator="mujoco")


def test_the_standard_gait_walks_in_the_ideal_loop():
    result = walk(WalkConfig(gait_overrides={"steps": 3}, simulator="ideal"))
    s = result.summary
    assert s["simulator"] == "ideal" and not s["fell"] and s["qp_failures"] == 0
    assert s["steps_completed"] == 3
    mid = np.mean([[x, y] for x, y, _, _ in s["footsteps_planned"][-2:]], axis=0)
    assert np.linalg.norm(np.array([result.log["com_x"][-1], result.log["com_y"][-1]]) - mid) < 0.03
    # the ZMP the motion needs stays near the soles on the ground (what DART's feet then have to carry);
    # up to 5 cm off for the ~50 ms a landing sole is still 2-3.5 mm up after its planned contact (no
    # touchdown lead: the swing is tracked late) while the moving box already shifts toward it
    assert s["max_zmp_violation_m"] < 0.06


def test_an_experiment_runs_in_the_ideal_loop_and_the_push_campaign_does_not(tmp_path):
    from jismpc.app.experiments import run_experiment

    with pytest.raises(ConfigError, match="push campaign needs DART"):
        run_experiment("push-campaign", tmp_path / "campaign", simulator="ideal")
    with pytest.raises(ConfigError, match="simulator"):
        run_experiment("gaits", tmp_path / "gaits", simulator="mujoco")
    assert not list(tmp_path.iterdir())


def test_outcome_words():
    from jismpc.app.run import outcome

    assert outcome(dict(fell=True, steps_completed=0, steps_planned=4)) == "FELL"
    assert outcome(dict(fell=False, steps_completed=4, steps_planned=4)) == "walked"
    assert outcome(dict(fell=False, steps_completed=1, steps_planned=4)) == "INCOMPLETE"
