"""The DART simulator against Pinocchio's model and basic mechanics (G1)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial import ConvexHull

from jismpc.errors import ConfigError
from jismpc.robot import Robot
from jismpc.sim import Push, SimConfig, Simulation

G = 9.81
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot("g1")


@pytest.fixture(scope="module")
def sim(robot) -> Simulation:
    return Simulation(robot)


def random_state(robot: Robot, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = np.concatenate([rng.uniform(-1, 1, 3), pin.Quaternion(pin.exp3(rng.normal(size=3))).coeffs(),
                        rng.uniform(robot.q_min, robot.q_max)])
    return q, rng.normal(size=robot.nv)


def posture_command(robot: Robot, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """PD posture holding ddq = Kp (q0_j - q_j) - Kd dq_j."""
    return 400.0 * (robot.q0[7:] - q[7:]) - 40.0 * v[6:]


def sole_placements(robot: Robot, q: np.ndarray) -> list[pin.SE3]:
    pin.framesForwardKinematics(robot.model, robot.data, q)
    return [robot.data.oMf[robot.frame_id(s)].copy() for s in (robot.left_sole, robot.right_sole)]


def centroidal(robot: Robot, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CoM velocity and angular momentum about the CoM."""
    h = pin.computeCentroidalMomentum(robot.model, robot.data, q, v)
    return h.linear / robot.mass, h.angular.copy()


def test_mass_matches_pinocchio(sim, robot):
    assert sim.skeleton.getMass() == pytest.approx(robot.mass, rel=1e-6)
    assert min(b.getMass() for b in sim.skeleton.getBodyNodes()) < 1e-6  # massless links stay massless


@pytest.mark.parametrize("seed", [0, 1])
def test_reset_state_round_trip(sim, robot, seed):
    q, v = random_state(robot, seed)
    sim.reset(q, v)
    q_out, v_out = sim.state()
    if np.dot(q_out[3:7], q[3:7]) < 0:
        q_out[3:7] *= -1
    np.testing.assert_allclose(q_out, q, atol=1e-9)
    np.testing.assert_allclose(v_out, v, atol=1e-9)


def test_kinematics_agree_with_pinocchio(sim, robot):
    q, v = random_state(robot, 2)
    sim.reset(q, v)
    np.testing.assert_allclose(sim.skeleton.getCOM(), robot.com(q), atol=1e-9)
    pin.forwardKinematics(robot.model, robot.data, q, v)
    pin.updateFramePlacements(robot.model, robot.data)
    for name in ("pelvis", robot.torso, "left_ankle_roll_link", "right_elbow_link"):
        fid, body = robot.frame_id(name), sim.skeleton.getBodyNode(name)
        np.testing.assert_allclose(body.getWorldTransform().matrix(), robot.data.oMf[fid].homogeneous, atol=1e-9)
        twist = pin.getFrameVelocity(robot.model, robot.data, fid, LWA)
        np.testing.assert_allclose(body.getLinearVelocity(), twist.linear, atol=1e-9)
        np.testing.assert_allclose(body.getAngularVelocity(), twist.angular, atol=1e-9)
    v_com, _ = centroidal(robot, q, v)
    np.testing.assert_allclose(sim.skeleton.getCOMLinearVelocity(), v_com, atol=1e-9)


def test_sole_boxes_sit_on_the_sole_frames(sim, robot):
    """The only collision shape of each foot is a sole-sized box whose bottom face is the sole frame."""
    q, _ = random_state(robot, 3)
    sim.reset(q)
    h = sim.config.sole_thickness
    for sole, placement in zip((robot.left_sole, robot.right_sole), sole_placements(robot, q)):
        link = robot.model.frames[robot.model.frames[robot.frame_id(sole)].parentFrame].name
        boxes = [s for s in sim.skeleton.getBodyNode(link).getShapeNodes() if s.hasCollisionAspect()]
        assert len(boxes) == 1
        np.testing.assert_allclose(boxes[0].getShape().getSize(), [robot.sole_length, robot.sole_width, h])
        bottom = boxes[0].getWorldTransform().matrix() @ pin.SE3(np.eye(3), np.array([0, 0, -h / 2])).homogeneous
        np.testing.assert_allclose(bottom, placement.homogeneous, atol=1e-9)
    colliding = [s for b in sim.skeleton.getBodyNodes() for s in b.getShapeNodes() if s.hasCollisionAspect()]
    assert len(colliding) == 2


def test_flight_conserves_centroidal_momentum(sim, robot):
    """In the air the passive base moves the CoM at -g and keeps the angular momentum, whatever
    the (kinematic) joints do; the joints integrate their commands by semi-implicit Euler."""
    q, v = robot.q0.copy(), np.zeros(robot.nv)
    q[2] += 1.0
    v[6:] = np.random.default_rng(4).normal(scale=0.5, size=robot.nj)
    sim.reset(q, v)
    rng = np.random.default_rng(5)
    dt = sim.config.dt
    for _ in range(20):
        q, v = sim.state()
        v_com, h_ang = centroidal(robot, q, v)
        ddq = rng.normal(scale=5.0, size=robot.nj)
        sim.step(ddq)
        q1, v1 = sim.state()
        np.testing.assert_allclose(v1[6:], v[6:] + dt * ddq, atol=1e-12)
        np.testing.assert_allclose(q1[7:], q[7:] + dt * v1[6:], atol=1e-12)
        v_com1, h_ang1 = centroidal(robot, q1, v1)
        np.testing.assert_allclose(v_com1 - v_com, [0, 0, -G * dt], atol=2e-4)
        np.testing.assert_allclose(h_ang1, h_ang, atol=2e-3)
    assert sim.measure().contact_normal_force == 0.0
    assert np.all(np.isnan(sim.measure().zmp))


def test_joint_limits_are_enforced(sim, robot):
    knee, yaw = robot.joint_index("left_knee_joint"), robot.joint_index("waist_yaw_joint")
    sim.reset()
    for _ in range(100):
        ddq = np.zeros(robot.nj)
        ddq[knee], ddq[yaw] = -500.0, 500.0
        sim.step(ddq)
        q = sim.state()[0][7:]
        assert np.all(q >= robot.q_min - 1e-12) and np.all(q <= robot.q_max + 1e-12)
    assert q[knee] == pytest.approx(robot.q_min[knee], abs=1e-12)
    assert q[yaw] == pytest.approx(robot.q_max[yaw], abs=1e-12)


def test_standing_still_is_quiet(sim, robot):
    sim.reset()
    soles0 = sole_placements(robot, robot.q0)
    corners = np.array([(M.act(np.array([sx * robot.sole_length / 2, sy * robot.sole_width / 2, 0])))[:2]
                        for M in soles0 for sx in (-1, 1) for sy in (-1, 1)])
    hull = ConvexHull(corners)
    mg = robot.mass * G
    for _ in range(200):
        q, v = sim.state()
        sim.step(posture_command(robot, q, v))
        m = sim.measure()
        assert m.feet_in_contact == (True, True)
        assert m.contact_normal_force == pytest.approx(mg, rel=0.02)
        assert np.all(hull.equations[:, :2] @ m.zmp + hull.equations[:, 2] < 0)
        assert np.linalg.norm(m.zmp - m.com[:2]) < 2e-3
        for M, M0 in zip(sole_placements(robot, sim.state()[0]), soles0):
            assert np.linalg.norm(M.translation - M0.translation) < 2e-3
    assert not sim.fallen()
    assert m.t == pytest.approx(2.0)


@pytest.mark.parametrize("angle_deg, direction", [(0.0, (-1.0, 0.0)), (90.0, (0.0, -1.0))])
def test_push_moves_the_robot_away_from_where_it_comes_from(robot, angle_deg, direction):
    push = Push(angle_deg, 60.0, time_s=0.05, duration_s=0.1)
    sim = Simulation(robot, push=push)
    q, v = sim.state()
    v_com0, _ = centroidal(robot, q, v)
    base0, impulse, active = sim.measure().base_pos, np.zeros(3), []
    dt = sim.config.dt
    for _ in range(15):
        q, v = sim.state()
        sim.step(posture_command(robot, q, v))
        m = sim.measure()
        active.append(m.push_active)
        impulse += dt * (sum(m.foot_forces.values()) + (push.force if m.push_active else 0.0)
                         - [0, 0, robot.mass * G])
    assert active == [False] * 5 + [True] * 10
    shift = m.base_pos[:2] - base0[:2]
    assert np.linalg.norm(shift) > 1e-3
    assert np.dot(shift, direction) > 0.99 * np.linalg.norm(shift)
    v_com, _ = centroidal(robot, *sim.state())
    np.testing.assert_allclose(robot.mass * (v_com - v_com0), impulse, atol=0.01 * push.force_n * push.duration_s)


def test_fallen(sim, robot):
    sim.reset()
    assert not sim.fallen()
    q = robot.q0.copy()
    q[3:7] = pin.Quaternion(pin.exp3(np.array([np.deg2rad(50), 0, 0]))).coeffs()
    sim.reset(q)
    assert sim.fallen()


def test_bad_inputs_raise_config_error(sim, robot):
    sim.reset()
    with pytest.raises(ConfigError, match="joint_acc"):
        sim.step(np.zeros(robot.nj + 1))
    with pytest.raises(ConfigError, match="joint_acc"):
        sim.step(np.full(robot.nj, np.nan))
    with pytest.raises(ConfigError, match="q"):
        sim.reset(np.zeros(robot.nq - 1))
    with pytest.raises(ConfigError, match="quaternion"):
        sim.reset(np.zeros(robot.nq))
    with pytest.raises(ConfigError, match="force_n"):
        Push(0.0, -10.0)
    with pytest.raises(ConfigError, match="duration_s"):
        Push(0.0, 10.0, duration_s=0.0)
    with pytest.raises(ConfigError, match="bullet"):
        SimConfig(collision_detector="physx")
    with pytest.raises(ConfigError, match="dt"):
        SimConfig(dt=0.0)
