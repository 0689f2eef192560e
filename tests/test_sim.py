"""The DART simulator against Pinocchio's model and basic mechanics (G1)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial import ConvexHull

from jismpc.errors import ConfigError
from jismpc.model.robot import Robot
from jismpc.sim.dart import Push, SimConfig, Simulation, dart_contact_parameters
from jismpc.sim.measurement import sole_corners, zmp_outside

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
    q = np.concatenate(
        [
            rng.uniform(-1, 1, 3),
            pin.Quaternion(pin.exp3(rng.normal(size=3))).coeffs(),
            rng.uniform(robot.q_min, robot.q_max),
        ]
    )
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


def test_zero_mass_links_load_without_dart_warnings(capfd):
    """Talos' camera frames have <mass value="0"/>: they load massless, and DART prints nothing about them."""
    talos = Robot("talos")
    skeleton = Simulation(talos).skeleton
    err = capfd.readouterr().err
    assert "zero mass" not in err, err
    assert skeleton.getBodyNode("rgbd_rgb_frame").getMass() < 1e-6
    assert skeleton.getMass() == pytest.approx(talos.mass, rel=1e-6)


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
    the (kinematic) joints do; the joints integrate their commands by semi-implicit Euler over N
    sub-steps: v+ = v + dt a, q+ = q + dt v + dt^2 (N + 1) / (2 N) a."""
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
        n = sim.config.substeps
        np.testing.assert_allclose(q1[7:], q[7:] + dt * v[6:] + dt**2 * (n + 1) / (2 * n) * ddq, atol=1e-12)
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
    corners = np.array(
        [
            (M.act(np.array([sx * robot.sole_length / 2, sy * robot.sole_width / 2, 0])))[:2]
            for M in soles0
            for sx in (-1, 1)
            for sy in (-1, 1)
        ]
    )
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
        impulse += dt * (sum(m.foot_forces.values()) + (push.force if m.push_active else 0.0) - [0, 0, robot.mass * G])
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
    with pytest.raises(ConfigError, match="substeps"):
        SimConfig(substeps=0)
    with pytest.raises(ConfigError, match="contact_erp"):
        SimConfig(contact_erp=0.0)
    with pytest.raises(ConfigError, match="contact_cfm"):
        SimConfig(contact_cfm=-1.0)


# ---------------------------------------------------------------- contact consistency
# A kinematically consistent motion: the held soles have zero velocity (up to a feedback on the
# measured sole velocity), the CoM follows a rest-to-rest quintic; joints regularized to q0.


def held_soles_acceleration(
    robot: Robot,
    q: np.ndarray,
    v: np.ndarray,
    com_ref,
    held: tuple[str, ...],
    swing: tuple[str, np.ndarray] | None = None,
) -> np.ndarray:
    """nu_dot with J nu_dot + Jdot nu = -20 J nu on the held soles (hard), the CoM acceleration
    p_dd + 100 (p - c) + 20 (p_d - c_d) and a swing sole position, kept flat (optional), as tasks."""
    model, data = robot.model, robot.data
    pin.forwardKinematics(model, data, q, v, np.zeros(robot.nv))
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    rows, rhs = [], []
    for sole in held:
        fid = robot.frame_id(sole)
        J = pin.getFrameJacobian(model, data, fid, LWA)
        rows.append(J)
        rhs.append(-pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector - 20.0 * J @ v)
    c = pin.centerOfMass(model, data, q, v, np.zeros(robot.nv))
    p, p_d, p_dd = com_ref
    tasks = [
        (
            pin.jacobianCenterOfMass(model, data, q),
            p_dd + 100.0 * (p - c) + 20.0 * (p_d - data.vcom[0]) - data.acom[0],
            10.0,
        )
    ]
    if swing is not None:
        fid = robot.frame_id(swing[0])
        J = pin.getFrameJacobian(model, data, fid, LWA)
        error = np.concatenate([swing[1] - data.oMf[fid].translation, -pin.log3(data.oMf[fid].rotation)])
        tasks.append(
            (J, 100.0 * error - 20.0 * J @ v - pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector, 10.0)
        )
    S = np.eye(robot.nv)[6:]
    tasks.append((S, 100.0 * (robot.q0[7:] - q[7:]) - 20.0 * v[6:], 0.1))
    A = np.vstack([w * J for J, _, w in tasks])
    b = np.concatenate([w * r for _, r, w in tasks])
    J_held = np.vstack(rows)
    kkt = np.block([[A.T @ A + 1e-9 * np.eye(robot.nv), J_held.T], [J_held, np.zeros((len(J_held),) * 2)]])
    return np.linalg.solve(kkt, np.concatenate([A.T @ b, np.concatenate(rhs)]))[: robot.nv]


def centroidal_zmp(robot: Robot, q: np.ndarray, v: np.ndarray, nu_dot: np.ndarray) -> np.ndarray:
    """ZMP of a motion from Newton-Euler on the centroidal momentum: the ground point where the
    moment of m (c_dd + g) and l_dot about the CoM has no horizontal component."""
    model, data = robot.model, robot.data
    pin.computeCentroidalMomentumTimeVariation(model, data, q, v, nu_dot)
    c = pin.centerOfMass(model, data, q, v, nu_dot)
    f = data.dhg.linear + robot.mass * np.array([0.0, 0.0, G])
    l_dot = data.dhg.angular
    return np.array([c[0] - (l_dot[1] + c[2] * f[0]) / f[2], c[1] + (l_dot[0] - c[2] * f[1]) / f[2]])


def quintic(t: float, duration: float, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, ...]:
    s = min(t / duration, 1.0)
    return (
        a + (b - a) * s**3 * (10 - 15 * s + 6 * s**2),
        (b - a) * 30 * s**2 * (1 - s) ** 2 / duration,
        (b - a) * 60 * s * (1 - s) * (1 - 2 * s) / duration**2,
    )


def weight_shift(robot: Robot, config: SimConfig, shift: np.ndarray, duration: float = 1.0) -> dict:
    """Shift the CoM by `shift` in double support; per control step: sole forces, |measured ZMP -
    ZMP of the commanded motion|, and how far the soles moved."""
    sim = Simulation(robot, config)
    soles0 = sole_placements(robot, robot.q0)
    c0 = robot.com(robot.q0)
    fz, zmp_error, slip = [], [], []
    for k in range(int(round((duration + 0.2) / config.dt))):
        q, v = sim.state()
        nu_dot = held_soles_acceleration(
            robot, q, v, quintic(k * config.dt, duration, c0, c0 + shift), (robot.left_sole, robot.right_sole)
        )
        expected = centroidal_zmp(robot, q, v, nu_dot)
        sim.step(nu_dot[6:])
        m = sim.measure()
        fz.append([m.foot_forces[s][2] for s in ("left", "right")])
        zmp_error.append(np.linalg.norm(m.zmp - expected) if np.all(np.isfinite(m.zmp)) else np.inf)
        slip.append(
            max(
                np.linalg.norm(M.translation - M0.translation)
                for M, M0 in zip(sole_placements(robot, sim.state()[0]), soles0)
            )
        )
    return dict(fz=np.array(fz), zmp_error=np.array(zmp_error), slip=np.array(slip))


def test_double_support_weight_shift_keeps_both_feet_loaded(robot):
    """The CoM moves 6 cm toward the left foot and 3 cm down (ZMP up to 8 cm off the midpoint,
    4 cm inside the left sole's inner edge): both feet stay loaded, the contact ZMP follows the
    ZMP of the commanded motion and the soles stay put."""
    run = weight_shift(robot, SimConfig(), np.array([0.0, 0.06, -0.03]))
    assert run["fz"].min() > 20.0
    assert run["fz"][-1, 0] > 4 * run["fz"][-1, 1]  # the load went left
    assert run["zmp_error"].max() < 2e-3
    assert run["slip"].max() < 1e-4


def test_rigid_dart_contact_unloads_a_foot_in_double_support(robot):
    """The same motion with DART's rigid contact (CFM 1e-5, ERP 0.01) and one DART step per
    control period: the force split is left to rounding, a foot unloads and the contact ZMP
    leaves the commanded one by centimeters."""
    rigid = SimConfig(substeps=1, contact_cfm=1e-5, contact_erp=0.01, contact_max_erv=0.1)
    run = weight_shift(robot, rigid, np.array([0.0, 0.06, -0.03]))
    assert run["fz"].min() == 0.0
    assert run["zmp_error"].max() > 2e-2


def test_single_support_stance_holds(robot):
    """CoM over the left sole (2 s, ZMP at most 13 mm past it), then the right sole lifted 3 cm
    and held: the stance sole does not move and the contact ZMP is the commanded motion's."""
    config = SimConfig()
    sim = Simulation(robot, config)
    left0, right0 = sole_placements(robot, robot.q0)
    c0 = robot.com(robot.q0)
    c1 = np.array([left0.translation[0], left0.translation[1], c0[2] - 0.02])
    errors = []
    for k in range(300):
        t = k * config.dt
        q, v = sim.state()
        com = quintic(t, 2.0, c0, c1)
        if t < 2.2:
            nu_dot = held_soles_acceleration(robot, q, v, com, (robot.left_sole, robot.right_sole))
        else:
            lift = quintic(t - 2.2, 0.5, right0.translation, right0.translation + [0.0, 0.0, 0.03])[0]
            nu_dot = held_soles_acceleration(robot, q, v, com, (robot.left_sole,), swing=(robot.right_sole, lift))
        expected = centroidal_zmp(robot, q, v, nu_dot)
        sim.step(nu_dot[6:])
        m = sim.measure()
        if t >= 2.3:
            assert m.feet_in_contact == (True, False)
            errors.append(np.linalg.norm(m.zmp - expected))
    left, right = sole_placements(robot, sim.state()[0])
    assert np.linalg.norm(left.translation - left0.translation) < 1e-4
    assert np.linalg.norm(pin.log3(left.rotation)) < 1e-3
    assert right.translation[2] == pytest.approx(0.03, abs=2e-3)
    assert np.median(errors) < 1e-3 and max(errors) < 3e-3


def test_soft_contact_creeps_little(robot):
    """8 N pushing the standing robot for 1 s moves its soles by less than 0.2 mm."""
    sim = Simulation(robot, push=Push(180.0, 8.0, time_s=0.1, duration_s=1.0))
    soles0 = sole_placements(robot, robot.q0)
    for _ in range(120):
        q, v = sim.state()
        sim.step(posture_command(robot, q, v))
    for M, M0 in zip(sole_placements(robot, sim.state()[0]), soles0):
        assert np.linalg.norm(M.translation - M0.translation) < 2e-4


def test_each_simulation_applies_its_own_contact_parameters(robot):
    """DART's contact parameters are process-wide; a step applies the stepping simulation's. The
    steady sinking of the standing robot grows with CFM / ERP (3x here)."""
    configs = (SimConfig(contact_cfm=0.1), SimConfig(contact_cfm=0.3))
    sims = [Simulation(robot, config) for config in configs]
    for _ in range(30):
        for sim, config in zip(sims, configs):
            q, v = sim.state()
            sim.step(posture_command(robot, q, v))
            assert dart_contact_parameters() == pytest.approx(
                {
                    "ConstraintForceMixing": config.contact_cfm,
                    "ErrorReductionParameter": config.contact_erp,
                    "MaxErrorReductionVelocity": config.contact_max_erv,
                }
            )
    depth = [np.mean([c.penetrationDepth for c in sim.world.getLastCollisionResult().getContacts()]) for sim in sims]
    assert depth[1] / depth[0] == pytest.approx(3.0, rel=0.1)


@pytest.mark.parametrize("detector", ["dart", "ode", "bullet", "fcl"])
def test_collision_detector_is_applied(robot, detector):
    sim = Simulation(robot, SimConfig(collision_detector=detector))
    assert sim.world.getConstraintSolver().getCollisionDetector().getType() == detector
    for _ in range(20):
        q, v = sim.state()
        sim.step(posture_command(robot, q, v))
    assert sim.measure().contact_normal_force == pytest.approx(robot.mass * G, rel=0.02)


def test_passive_base_dynamics_match_pinocchio(sim, robot):
    """In the air DART's base acceleration under given joint accelerations is the one that keeps
    Pinocchio's centroidal momentum rate at m g: DART's inertias are Pinocchio's."""
    rng = np.random.default_rng(6)
    for _ in range(3):
        q = robot.q0.copy()
        q[2] += 1.0
        q[7:] = np.clip(q[7:] + rng.normal(scale=0.2, size=robot.nj), robot.q_min, robot.q_max)
        v = rng.normal(scale=0.5, size=robot.nv)
        ddq = rng.normal(scale=5.0, size=robot.nj)
        sim.reset(q, v)
        command = np.zeros(sim.skeleton.getNumDofs())
        command[[sim.skeleton.getJoint(n).getIndexInSkeleton(0) for n in robot.joint_names]] = ddq
        sim.skeleton.setCommands(command)
        sim.skeleton.computeForwardDynamics()
        dart_acc = sim.skeleton.getAccelerations()
        A_g = pin.computeCentroidalMap(robot.model, robot.data, q).copy()
        pin.computeCentroidalMomentumTimeVariation(robot.model, robot.data, q, v, np.zeros(robot.nv))
        rate = np.concatenate([[0.0, 0.0, -robot.mass * G], np.zeros(3)]) - robot.data.dhg.vector
        nu_dot = np.concatenate([np.linalg.solve(A_g[:, :6], rate - A_g[:, 6:] @ ddq), ddq])
        pin.forwardKinematics(robot.model, robot.data, q, v, nu_dot)
        base = pin.getFrameClassicalAcceleration(robot.model, robot.data, robot.frame_id("pelvis"), LWA)
        np.testing.assert_allclose(dart_acc[0:3], base.angular, atol=1e-8)
        np.testing.assert_allclose(dart_acc[3:6], base.linear, atol=1e-8)


def test_zmp_outside_soles_by_hand():
    # a 0.2 x 0.1 sole at (1, 0) turned 90 degrees spans x 0.95..1.05, y -0.1..0.1
    R = pin.rpy.rpyToMatrix(0.0, 0.0, np.pi / 2)
    turned = sole_corners(np.array([1.0, 0.0, 0.0]), R, 0.2, 0.1)
    assert np.allclose(sorted(map(tuple, turned.round(12))), [(0.95, -0.1), (0.95, 0.1), (1.05, -0.1), (1.05, 0.1)])
    assert zmp_outside(np.array([1.04, 0.09]), [turned]) == 0.0
    assert zmp_outside(np.array([1.08, 0.0]), [turned]) == pytest.approx(0.03, abs=1e-12)
    assert zmp_outside(np.array([1.08, 0.14]), [turned]) == pytest.approx(0.05, abs=1e-12)  # past the corner
    # two soles: the hull between them counts as inside; a NaN ZMP or no sole on the ground as 0
    other = sole_corners(np.array([1.0, 0.5, 0.0]), R, 0.2, 0.1)
    assert zmp_outside(np.array([1.0, 0.25]), [turned, other]) == 0.0
    assert zmp_outside(np.array([1.0, 0.25]), [turned]) == pytest.approx(0.15, abs=1e-12)
    assert zmp_outside(np.full(2, np.nan), [turned]) == 0.0 and zmp_outside(np.zeros(2), []) == 0.0
    # against scipy's hull of random points: 0 exactly for the points inside it
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(8, 2))
    hull = ConvexHull(pts)
    for p in rng.normal(size=(200, 2)):
        inside = np.all(hull.equations[:, :2] @ p + hull.equations[:, 2] <= 0)
        assert (zmp_outside(p, [pts]) == 0.0) == inside
