"""The robot model layer: reduction, standing posture, and the Jacobians/drifts the MPC uses."""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial import ConvexHull

from jismpc.errors import ConfigError
from jismpc.model.robot import ROBOTS, GaitTuning, Robot

NAMES = sorted(ROBOTS)
COM_HEIGHT = {"g1": (0.6, 0.7), "talos": (0.85, 1.0), "romeo": (0.6, 0.7)}


@pytest.fixture(scope="module", params=NAMES)
def robot(request) -> Robot:
    return Robot(request.param)


def random_state(robot: Robot, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A configuration near q0 (joint noise, random base pose) and a random velocity."""
    q = robot.q0.copy()
    q[7:] = np.clip(q[7:] + rng.uniform(-0.2, 0.2, robot.nj), robot.q_min, robot.q_max)
    q[:3] = rng.uniform(-1.0, 1.0, 3)
    quat = rng.standard_normal(4)
    q[3:7] = quat / np.linalg.norm(quat)
    return q, rng.standard_normal(robot.nv)


def full_model_configuration(robot: Robot, q: np.ndarray) -> tuple[pin.Model, np.ndarray]:
    """The unreduced model and the configuration equal to q with locked joints at their values."""
    full = pin.buildModelFromUrdf(str(robot.urdf_path), pin.JointModelFreeFlyer())
    q_full = pin.neutral(full)
    q_full[:7] = q[:7]
    values = dict(robot.locked_joints) | {n: q[7 + i] for i, n in enumerate(robot.joint_names)}
    for name, value in values.items():
        q_full[full.joints[full.getJointId(name)].idx_q] = value
    return full, q_full


def test_reduced_to_paper_joints(robot: Robot):
    full = pin.buildModelFromUrdf(str(robot.urdf_path), pin.JointModelFreeFlyer())
    movable = {n for n, j in zip(full.names[2:], full.joints[2:]) if j.nv > 0}
    assert 18 <= robot.nj <= 22 and robot.nj == len(robot.joint_names)
    assert robot.nq == robot.nv + 1 and robot.model.joints[1].shortname() == "JointModelFreeFlyer"
    assert set(robot.joint_names) == set(robot.preset.actuated_joints)
    assert set(robot.locked_joints) == movable - set(robot.joint_names)
    assert not set(robot.locked_joints) & set(robot.model.names)
    assert robot.q_min.shape == robot.q_max.shape == robot.v_max.shape == (robot.nj,)
    assert np.all(robot.v_max > 0) and np.all(robot.q_min < robot.q_max)


# the paper's W_qj x 1e3 (chest pitch 10, yaw 5, shoulder pitch 10, roll 50, elbow 5, hip yaw 5); G1 holds its
# waist pitch 50x stronger (its preset says why); Romeo has no chest pitch joint
PAPER_W_QJ = {
    "talos": [5, 5, 5, 5, 5, 10, 10, 10, 50, 50],
    "g1": [5, 5, 5, 5, 5, 10, 10, 50, 50, 500],
    "romeo": [5, 5, 5, 5, 5, 10, 10, 50, 50],
}


def test_joint_regulation_weights_match_paper(robot: Robot):
    w = robot.joint_regulation_weights
    assert np.count_nonzero(w) == len(PAPER_W_QJ[robot.name])
    assert sorted(w[w > 0] * 1e3) == pytest.approx(PAPER_W_QJ[robot.name])
    for name, weight in robot.preset.joint_regulation.items():
        assert w[robot.joint_index(name)] == weight


@pytest.mark.parametrize("seed", [0, 1])
def test_task_jacobians_match_finite_differences(robot: Robot, seed: int):
    rng = np.random.default_rng(seed)
    q, v = random_state(robot, rng)
    dv = rng.standard_normal(robot.nv)
    eps = 1e-6
    lin = robot.linearize(
        np.array([pin.integrate(robot.model, q, s * eps * dv) for s in (-1, 0, 1)]), np.tile(v, (3, 1))
    )

    def slope(x):
        return (x[2] - x[0]) / (2 * eps)

    def rot_slope(R):
        return pin.log3(R[2] @ R[0].T) / (2 * eps)

    np.testing.assert_allclose(slope(lin.com), lin.J_com[1] @ dv, atol=1e-6)
    for pos, rot, J in ((lin.lf_pos, lin.lf_rot, lin.lf_J), (lin.rf_pos, lin.rf_rot, lin.rf_J)):
        np.testing.assert_allclose(slope(pos), J[1, :3] @ dv, atol=1e-6)
        np.testing.assert_allclose(rot_slope(rot), J[1, 3:] @ dv, atol=1e-6)
    np.testing.assert_allclose(rot_slope(lin.torso_rot), lin.J_torso[1] @ dv, atol=1e-6)
    np.testing.assert_allclose(slope(lin.qj), dv[6:], atol=1e-6)


@pytest.mark.parametrize("seed", [2, 3])
def test_drifts_match_finite_differences_at_constant_velocity(robot: Robot, seed: int):
    """Along q(t) = q ⊕ tν with ν constant (ν̇ = 0): d/dt (J(q(t)) ν) = J̇ν, the drift term."""
    rng = np.random.default_rng(seed)
    q, v = random_state(robot, rng)
    h = 1e-5
    lin = robot.linearize(np.array([pin.integrate(robot.model, q, s * h * v) for s in (-1, 0, 1)]), np.tile(v, (3, 1)))

    def slope(J):
        return (J[2] @ v - J[0] @ v) / (2 * h)

    np.testing.assert_allclose(slope(lin.J_com), lin.d_com[1], atol=1e-5)
    np.testing.assert_allclose(slope(lin.lf_J), lin.lf_d[1], atol=1e-5)
    np.testing.assert_allclose(slope(lin.rf_J), lin.rf_d[1], atol=1e-5)
    np.testing.assert_allclose(slope(lin.J_torso), lin.d_torso[1], atol=1e-5)
    np.testing.assert_allclose(slope(lin.A_l), lin.d_l[1], atol=1e-5 * robot.mass)
    np.testing.assert_allclose(lin.com_vel[1], lin.J_com[1] @ v, atol=1e-12)
    np.testing.assert_allclose((lin.com[2] - lin.com[0]) / (2 * h), lin.com_vel[1], atol=1e-6)


def test_centroidal_quantities_match_pinocchio_and_full_model(robot: Robot):
    rng = np.random.default_rng(4)
    q, v = random_state(robot, rng)
    lin = robot.linearize_one(q, v)
    data = robot.model.createData()
    h = pin.computeCentroidalMomentum(robot.model, data, q, v)
    np.testing.assert_allclose(lin.l[0], h.angular, atol=1e-12)
    np.testing.assert_allclose(lin.A_l[0] @ v, h.angular, atol=1e-12)
    full, q_full = full_model_configuration(robot, q)
    assert robot.mass == pytest.approx(pin.computeTotalMass(full), rel=1e-12)
    np.testing.assert_allclose(lin.com[0], pin.centerOfMass(full, full.createData(), q_full), atol=1e-12)
    np.testing.assert_allclose(robot.com(q), lin.com[0], atol=1e-12)


def test_linearize_ignores_what_other_pinocchio_calls_left_in_the_robot_data(robot: Robot):
    """Pinocchio's computeCentroidalMapTimeVariation reads data.vcom[0] without computing it: after a
    centerOfMass(q, v) or computeCentroidalMomentum at another state on the same data, a user's call
    for instance, its drift Ȧ_l ν was off by tens of kg m^2/s^2. linearize must not depend on such leftovers."""
    rng = np.random.default_rng(6)
    q, v = random_state(robot, rng)
    q2, v2 = random_state(robot, rng)
    fresh = Robot(robot.preset).linearize_one(q, v)
    for leftover in (pin.centerOfMass, pin.computeCentroidalMomentum):
        leftover(robot.model, robot.data, q2, v2)
        lin = robot.linearize_one(q, v)
        for name in ("com", "J_com", "d_com", "A_l", "d_l", "lf_d", "rf_d", "d_torso"):
            np.testing.assert_allclose(getattr(lin, name), getattr(fresh, name), atol=1e-10, err_msg=name)


def test_linearize_batch_equals_single_samples(robot: Robot):
    rng = np.random.default_rng(5)
    states = [random_state(robot, rng) for _ in range(3)]
    batch = robot.linearize(np.array([s[0] for s in states]), np.array([s[1] for s in states]))
    for i, (q, v) in enumerate(states):
        one = robot.linearize_one(q, v)
        for f in dataclasses.fields(batch):
            np.testing.assert_array_equal(getattr(batch, f.name)[i], getattr(one, f.name)[0])


def sole_poses(robot: Robot, q: np.ndarray) -> list[pin.SE3]:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return [data.oMf[robot.frame_id(s)].copy() for s in (robot.left_sole, robot.right_sole)]


def test_standing_configuration(robot: Robot):
    left, right = sole_poses(robot, robot.q0)
    for sole in (left, right):
        assert sole.translation[2] == pytest.approx(0.0, abs=1e-9)
        np.testing.assert_allclose(sole.rotation, np.eye(3), atol=1e-9)
    np.testing.assert_allclose(left.translation[:2], right.translation[:2] * [1, -1], atol=1e-6)
    assert left.translation[1] > 0.05
    mid = (left.translation + right.translation) / 2
    np.testing.assert_allclose(mid, 0.0, atol=1e-9)
    com = robot.com(robot.q0)
    assert np.linalg.norm(com[:2] - mid[:2]) < 0.01
    lo, hi = COM_HEIGHT[robot.name]
    assert lo < robot.com_height < hi and robot.com_height == pytest.approx(com[2])
    assert np.all(robot.q0[7:] >= robot.q_min) and np.all(robot.q0[7:] <= robot.q_max)
    np.testing.assert_allclose(robot.base_rpy(robot.q0), 0.0, atol=1e-12)


def test_knees_bent_lower_the_com_by_5_to_8_percent(robot: Robot):
    straight = robot.q0.copy()
    for name in robot.preset.actuated_joints[:12]:
        straight[7 + robot.joint_index(name)] = 0.0
    sole_z = sole_poses(robot, straight)[0].translation[2]
    ratio = robot.com_height / (robot.com(straight)[2] - sole_z)
    assert 0.92 <= ratio <= 0.95


def foot_contact_points(robot: Robot, foot: str) -> np.ndarray:
    """Lowest points of the foot link's collision spheres / boxes, in the foot frame (URDF data)."""
    link = next(e for e in ET.parse(robot.urdf_path).getroot().iter("link") if e.get("name") == foot)
    points = []
    for collision in link.iter("collision"):
        center = np.array([float(x) for x in collision.find("origin").get("xyz").split()])
        sphere, box = collision.find("geometry/sphere"), collision.find("geometry/box")
        if sphere is not None:
            points.append(center - [0, 0, float(sphere.get("radius"))])
        if box is not None:
            half = np.array([float(x) for x in box.get("size").split()]) / 2
            points += [center + half * [sx, sy, -1] for sx in (-1, 1) for sy in (-1, 1)]
    return np.array(points)


def foot_mesh_points(robot: Robot, foot: str) -> np.ndarray:
    """Vertices of the foot link's (binary STL) visual mesh, in the foot frame (URDF data)."""
    link = next(e for e in ET.parse(robot.urdf_path).getroot().iter("link") if e.get("name") == foot)
    visual = link.find("visual")
    assert visual.find("origin").get("rpy").split() == ["0", "0", "0"]
    origin = np.array([float(x) for x in visual.find("origin").get("xyz").split()])
    path = robot.package_dir / visual.find("geometry/mesh").get("filename").removeprefix("package://")
    data = path.read_bytes()
    n = int(np.frombuffer(data[80:84], dtype="<u4")[0])
    facets = np.frombuffer(data[84 : 84 + 50 * n], dtype=np.dtype([("n", "<3f4"), ("v", "<9f4"), ("a", "<u2")]))
    return facets["v"].reshape(-1, 3).astype(float) + origin


def _inside(points: np.ndarray, hull: ConvexHull, tol: float) -> bool:
    return bool(np.all(points @ hull.equations[:, :2].T + hull.equations[:, 2] <= tol))


def _rectangle(center, length: float, width: float) -> np.ndarray:
    return np.array(center) + np.array([[sx * length / 2, sy * width / 2] for sx in (-1, 1) for sy in (-1, 1)])


def foot_collision_mesh_points(robot: Robot, foot: str) -> np.ndarray:
    """Vertices of the foot link's collision mesh, in the foot frame (Pinocchio's geometry of the URDF)."""
    from jismpc.app.render import geometry_mesh

    full = pin.buildModelFromUrdf(str(robot.urdf_path), pin.JointModelFreeFlyer())
    geom = pin.buildGeomFromUrdf(full, str(robot.urdf_path), pin.COLLISION, package_dirs=robot.package_dirs)
    (g,) = [g for g in geom.geometryObjects if full.frames[g.parentFrame].name == foot]
    vertices = geometry_mesh(g).vertices * g.meshScale
    return vertices @ g.placement.rotation.T + g.placement.translation


def test_sole_rectangle_is_the_foot_footprint(robot: Robot):
    """Talos: the sole is its foot's collision box. G1: the bounding rectangle of its foot mesh's flat
    bottom (the URDF's four contact spheres are MuJoCo's simplification); that footprint is rounded, so
    the rectangle's corners overhang it, but the ZMP box lies inside it. Romeo: inside the flat bottom of its
    foot's collision mesh (wider on the outer side: the right sole's offset is the left's mirror image)."""
    p = robot.preset
    if robot.name == "romeo":
        for side, foot in (("left", p.left_foot), ("right", p.right_foot)):
            offset = p.sole_offsets()[side]
            points = foot_collision_mesh_points(robot, foot)
            low = points[points[:, 2] < points[:, 2].min() + 3e-3]
            assert offset[2] == pytest.approx(low[:, 2].min(), abs=1e-4)
            lo, hi = low[:, :2].min(axis=0), low[:, :2].max(axis=0)
            assert np.all(offset[:2] - [p.sole_length / 2, p.sole_width / 2] >= lo)
            assert np.all(offset[:2] + [p.sole_length / 2, p.sole_width / 2] <= hi)
            np.testing.assert_allclose([p.sole_length, p.sole_width], hi - lo, atol=5e-3)
            assert _inside(_rectangle(offset[:2], *p.zmp_box), ConvexHull(low[:, :2]), 0.0)
        return
    for foot in (p.left_foot, p.right_foot):
        if robot.name == "g1":
            points = foot_mesh_points(robot, foot)
            low = points[points[:, 2] < points[:, 2].min() + 1e-3]
            assert p.sole_offset[2] == pytest.approx(low[:, 2].min(), abs=1e-3)
            lo, hi = low[:, :2].min(axis=0), low[:, :2].max(axis=0)
            np.testing.assert_allclose(p.sole_offset[:2], (lo + hi) / 2, atol=2e-3)
            np.testing.assert_allclose([p.sole_length, p.sole_width], hi - lo, atol=1e-2)
            assert p.sole_length <= hi[0] - lo[0] and p.sole_width <= hi[1] - lo[1]
            hull = ConvexHull(low[:, :2])
            assert _inside(_rectangle(p.sole_offset[:2], *p.zmp_box), hull, 5e-4)
            continue
        points = foot_contact_points(robot, foot)
        assert p.sole_offset[2] == pytest.approx(points[:, 2].min(), abs=1e-9)
        hull = ConvexHull(points[np.isclose(points[:, 2], points[:, 2].min()), :2])
        assert _inside(_rectangle(p.sole_offset[:2], p.sole_length, p.sole_width), hull, 1e-9)
        assert p.sole_length * p.sole_width >= 0.85 * hull.volume
    assert np.all(robot.zmp_box <= 0.1)
    assert robot.zmp_box[0] < robot.sole_length and robot.zmp_box[1] < robot.sole_width


def test_integrate_is_the_double_integrator(robot: Robot):
    rng = np.random.default_rng(6)
    q, v = random_state(robot, rng)
    a, dt = rng.standard_normal(robot.nv), 0.1
    q_next, v_next = robot.integrate(q, v, a, dt)
    np.testing.assert_allclose(v_next, v + a * dt, atol=1e-15)
    np.testing.assert_allclose(q_next[7:], q[7:] + v[6:] * dt + a[6:] * dt**2 / 2, atol=1e-14)
    np.testing.assert_allclose(q_next, pin.integrate(robot.model, q, v * dt + a * dt**2 / 2), atol=1e-15)
    assert np.linalg.norm(q_next[3:7]) == pytest.approx(1.0, abs=1e-12)


def test_base_rpy_inverts_rpy_to_matrix(robot: Robot):
    q = robot.q0.copy()
    rpy = np.array([0.1, -0.2, 0.3])
    q[3:7] = pin.SE3ToXYZQUAT(pin.SE3(pin.rpy.rpyToMatrix(rpy), np.zeros(3)))[3:]
    np.testing.assert_allclose(robot.base_rpy(q), rpy, atol=1e-12)


def test_bad_inputs_raise_config_error(robot: Robot):
    q, v = robot.q0, np.zeros(robot.nv)
    with pytest.raises(ConfigError, match="qs"):
        robot.linearize(q[None, :-1], v[None])
    with pytest.raises(ConfigError, match="vs"):
        robot.linearize(q[None], np.full((1, robot.nv), np.nan))
    with pytest.raises(ConfigError, match="vs"):
        robot.linearize(np.tile(q, (2, 1)), v[None])
    bad_quat = q.copy()
    bad_quat[3:7] = [0.0, 0.0, 0.0, 2.0]
    with pytest.raises(ConfigError, match="quaternion"):
        robot.com(bad_quat)
    with pytest.raises(ConfigError, match="dt"):
        robot.integrate(q, v, v, 0.0)
    with pytest.raises(ConfigError, match="a must"):
        robot.integrate(q, v, v[:-1], 0.1)
    with pytest.raises(ConfigError, match="left_sole") as info:
        robot.frame_id("no_such_frame")
    assert robot.torso in str(info.value)
    with pytest.raises(ConfigError, match=robot.joint_names[0]):
        robot.joint_index("no_such_joint")


def test_invalid_presets_are_rejected():
    with pytest.raises(ConfigError, match="talos"):
        Robot("nao")
    g1 = ROBOTS["g1"]
    with pytest.raises(ConfigError, match="zmp_box"):
        dataclasses.replace(g1, zmp_box=(0.1, g1.sole_width))
    with pytest.raises(ConfigError, match="joint_regulation"):
        dataclasses.replace(g1, joint_regulation={"left_wrist_roll_joint": 1.0})
    with pytest.raises(ConfigError, match="valid"):
        Robot(dataclasses.replace(g1, posture={"no_such_joint": 0.1}))
    with pytest.raises(ConfigError, match="must be a GaitTuning"):
        dataclasses.replace(g1, gaits={"long-step": {"gait": {}}})
    # the keys are checked by the layers that read them: the walk's config (GaitTuning) and MPCParams.for_robot
    from jismpc.app.run import check_tuning
    from jismpc.control.mpc import MPCParams

    with pytest.raises(ConfigError, match="valid gaits: .*long-step"):
        check_tuning(dataclasses.replace(g1, gaits={"sprint": GaitTuning()}))
    with pytest.raises(ConfigError, match=r"gaits\['long-step'\].gait .*'com_offset'.*valid: .*com_height_offset"):
        check_tuning(dataclasses.replace(g1, gaits={"long-step": GaitTuning(gait={"com_offset": -0.05})}))
    with pytest.raises(ConfigError, match=r"gaits\['standard'\].mpc .*'w_foot'.*valid: .*w_feet"):
        check_tuning(dataclasses.replace(g1, gaits={"standard": GaitTuning(mpc={"w_foot": 1.0})}))
    with pytest.raises(ConfigError, match=r"g1: mpc .*'w_foot'.*valid: .*w_feet"):
        MPCParams.for_robot(Robot(dataclasses.replace(g1, mpc={"w_foot": 1.0})))


def test_gait_tuning_sits_between_the_presets_and_explicit_overrides():
    """A robot's GaitTuning changes its gait preset (data, not branches); explicit overrides still win; JIS-MPC
    gets its MPC settings, the IS-MPC baseline the gait's only; gait_tuning=False gives jismpc.plan.footstep_plan.GAITS's."""
    from jismpc.app.run import WalkConfig, gait_preset, make_controller, make_plan
    from jismpc.plan.footstep_plan import GAITS

    tuning = ROBOTS["g1"].gaits["long-step"]
    tuned = WalkConfig(robot="g1", gait="long-step")
    assert tuned.tuning() is tuning
    assert tuned.gait_params() == gait_preset("g1", "long-step") == GAITS["long-step"].replace(**tuning.gait)
    assert WalkConfig(robot="g1", gait="long-step", gait_tuning=False).gait_params() == GAITS["long-step"]
    assert WalkConfig(robot="talos", gait="long-step").gait_params() == GAITS["long-step"]  # no tuning
    assert WalkConfig(robot="g1", gait="standard").gait_params() == GAITS["standard"]
    explicit = WalkConfig(robot="g1", gait="long-step", gait_overrides={"swing_height": 0.05})
    assert explicit.gait_params().swing_height == 0.05
    assert explicit.gait_params().com_height_offset == tuning.gait["com_height_offset"]
    robot = Robot("g1")
    plan = make_plan(robot, GAITS["long-step"].replace(steps=2))
    params = make_controller(tuned, robot, plan).params
    assert params.qp_solver == "daqp"  # the default
    assert params.delta == tuning.mpc["delta"] == 0.05 and params.C == 20 and params.w_feet == tuning.mpc["w_feet"]
    assert params.w_torso == ROBOTS["g1"].mpc["w_torso"]  # what the tuning does not name: the robot's
    mine = dataclasses.replace(tuned, mpc_overrides={"delta": 0.1, "C": 10, "H": 20, "qp_solver": "osqp"})
    params = make_controller(mine, robot, plan).params
    assert params.delta == 0.1 and params.C == 10 and params.qp_solver == "osqp"
    baseline = make_controller(dataclasses.replace(tuned, controller="is"), robot, plan).params
    assert not hasattr(baseline, "heel_off")


def test_sole_placements_are_the_linearization_poses():
    robot = Robot("g1")
    r = np.random.default_rng(3)
    q = robot.q0.copy()
    q[7:] += r.normal(scale=0.2, size=robot.nj)
    lin = robot.linearize(q[None], r.normal(size=(1, robot.nv)))
    soles = robot.sole_placements(q)
    for tag in ("lf", "rf"):
        np.testing.assert_array_equal(soles[tag][0], getattr(lin, f"{tag}_pos")[0])
        np.testing.assert_array_equal(soles[tag][1], getattr(lin, f"{tag}_rot")[0])
