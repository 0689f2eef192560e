"""Stance-foot damping (jismpc.control.foot_damping): the tilt of a sole by hand, the ankle accelerations giving the
sole the damping's angular acceleration, nothing for flat soles (the ideal loop), and the parameter's checks."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from jismpc import GAITS, JISMPC, IdealLoop, Robot, make_plan
from jismpc.control.foot_damping import ankle_accelerations, ankle_columns, tilt
from jismpc.control.params import MPCParams
from jismpc.errors import ConfigError


@pytest.fixture(scope="module")
def g1() -> Robot:
    return Robot("g1")


def test_tilt_is_the_rotation_from_flat_at_the_soles_yaw():
    R = pin.rpy.rpyToMatrix(0.0, 0.0, 0.7)
    assert np.allclose(tilt(R), 0.0, atol=1e-15)
    # rolled 0.02 rad about the world's x axis after the yaw (or pitched -0.03 about y): the tilt is that roll, to
    # first order (the tilted sole's yaw moves by the roll times the pitch), and exactly the rotation from flat
    for turn, expected in (
        (pin.rpy.rpyToMatrix(0.02, 0.0, 0.0), [0.02, 0.0]),
        (pin.rpy.rpyToMatrix(0.0, -0.03, 0.0), [0.0, -0.03]),
    ):
        tilted = turn @ R
        theta = tilt(tilted)
        assert np.allclose(theta[:2], expected, atol=1e-5) and abs(theta[2]) < 1e-3
        yaw = np.arctan2(tilted[1, 0], tilted[0, 0])
        np.testing.assert_allclose(pin.exp3(theta) @ pin.rpy.rpyToMatrix(0.0, 0.0, yaw), tilted, atol=1e-14)


def test_the_ankle_joints_are_the_two_nearest_the_sole(g1):
    for sole, side in (("left_sole", "left"), ("right_sole", "right")):
        names = {
            g1.model.names[j] for j in range(2, g1.model.njoints) if g1.model.joints[j].idx_v in ankle_columns(g1, sole)
        }
        assert names == {f"{side}_ankle_roll_joint", f"{side}_ankle_pitch_joint"}


def test_the_ankles_give_the_sole_the_damping_acceleration(g1):
    """At a random posture the ankle accelerations make the sole's angular acceleration about x and y
    -(kp theta + kd omega), checked against Pinocchio's frame acceleration (the drift term removed)."""
    rng = np.random.default_rng(0)
    q = g1.q0.copy()
    q[7:] += rng.uniform(-0.1, 0.1, g1.nj)
    v = rng.normal(scale=0.2, size=g1.nv)
    m, d = g1.model, g1.data
    fid = g1.frame_id("left_sole")
    pin.computeJointJacobians(m, d, q)
    pin.framesForwardKinematics(m, d, q)
    J = pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)
    R = d.oMf[fid].rotation
    cols = ankle_columns(g1, "left_sole")
    da = ankle_accelerations((100.0, 20.0), R, J, v, cols)
    a = np.zeros(g1.nv)
    a[cols] = da
    pin.forwardKinematics(m, d, q, v, a)
    with_da = pin.getFrameClassicalAcceleration(m, d, fid, pin.LOCAL_WORLD_ALIGNED).angular
    pin.forwardKinematics(m, d, q, v, np.zeros(g1.nv))
    drift = pin.getFrameClassicalAcceleration(m, d, fid, pin.LOCAL_WORLD_ALIGNED).angular
    expected = -(100.0 * tilt(R)[:2] + 20.0 * (J[3:5] @ v))
    np.testing.assert_allclose((with_da - drift)[:2], expected, atol=1e-9)


def test_flat_soles_get_nothing_in_the_ideal_loop(g1):
    """The ideal loop keeps the landed soles nearly flat, so damping changes the commands by less than 0.1 (the
    largest change measured: 0.04 rad/s^2 at 1.78 s, of accelerations up to 7; 0.0003 in the first 0.25 s) and the
    walk ends where it did, to 0.1 mm."""
    plan = make_plan(g1, GAITS["standard"].replace(steps=2))
    runs, ends = [], []
    for gains in (None, (100.0, 20.0)):
        mpc = JISMPC(g1, plan, MPCParams.for_robot(g1, foot_damping=gains, deadline_ms=0))
        sim = IdealLoop(g1)
        acc = []
        for k in range(250):
            q, v = sim.state()
            out = mpc.step(k * 0.01, q, v)
            sim.step(out.nu_dot)
            acc.append(out.nu_dot)
        runs.append(np.array(acc))
        ends.append(sim.state()[0])
    assert mpc.failures == 0 and not sim.fallen()
    assert np.abs(runs[1] - runs[0]).max() < 0.1 and np.abs(runs[0]).max() > 1.0
    assert np.abs(runs[1][:25] - runs[0][:25]).max() < 1e-3
    assert np.abs(ends[1][:3] - ends[0][:3]).max() < 1e-4


@pytest.mark.parametrize("gains", [(1.0,), (-1.0, 2.0), (np.nan, 1.0), "ab", 3.0])
def test_bad_gains_are_a_config_error(gains):
    with pytest.raises(ConfigError, match="foot_damping"):
        MPCParams(foot_damping=gains)
