"""Dynamic simulator of paper Sect. VII: the robot in a DART world, position controlled.

The controller never sees DART: it reads `state()` (Pinocchio convention) and writes joint
accelerations through `step()`. Actuated joints are ACCELERATION (kinematic) joints, the
locked joints are ACCELERATION joints commanded to zero, and the floating base is PASSIVE, so
the base motion comes only from gravity, contacts and pushes.

Contact model: every collision shape of the URDF is dropped and each foot gets one box of the
sole size (robot.sole_length x sole_width), its bottom face on the robot's sole frame; the
ground is a large thin box with its top at z = 0. Only the feet collide: a fall is detected
(`fallen()`) before another link reaches the floor.
Defaults chosen on G1 shifting its weight onto one foot, lifting and re-landing the other
(8 s, PD-tracked joint references): with Bullet and no split impulse the stance foot stayed
within 0.23 mm, the normal force within 20 N of m g and the ZMP moved smoothly (0.003 mm
step to step). DART's and ODE's detectors dropped every contact of the loaded foot for one
step (a 1 mm free fall and a 2 m g spike); split impulse made the single-support ZMP jump
by ~20 mm from step to step (the 4 corner forces trade places); FCL behaved like Bullet.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import dartpy as dart
import numpy as np
import pinocchio as pin

from jismpc.errors import ConfigError
from jismpc.robot import Robot

COLLISION_DETECTORS: dict[str, Callable[[], dart.collision.CollisionDetector]] = {
    "dart": dart.collision.DARTCollisionDetector,
    "ode": dart.collision.OdeCollisionDetector,
    "bullet": dart.collision.BulletCollisionDetector,
    "fcl": dart.collision.FCLCollisionDetector,
}

_SIDES = ("left", "right")
_MIN_NORMAL_FORCE = 1e-6  # N; below this a foot is not considered loaded
_TIME_EPS = 1e-9
# DART reports no contact at exactly zero distance: soles resting at z = 0 would free-fall
# g dt^2 = 1 mm in the first step, then creep back up at the solver's 1 %/step error reduction
# for seconds. Raising the ground top by 10 um makes them touch from the first step.
_GROUND_OVERLAP = 1e-5


@dataclass(frozen=True)
class SimConfig:
    """World, contact and fall-detection settings."""

    dt: float = 0.01
    friction: float = 0.8
    gravity: float = 9.81
    collision_detector: str = "bullet"
    split_impulse: bool = False
    sole_thickness: float = 0.01
    ground_size: float = 50.0
    enforce_joint_limits: bool = True
    fall_height_ratio: float = 0.6
    fall_tilt_deg: float = 45.0

    def __post_init__(self):
        for name in ("dt", "friction", "gravity", "sole_thickness", "ground_size"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"SimConfig.{name} must be a finite positive number, got {value!r}")
        if self.collision_detector not in COLLISION_DETECTORS:
            raise ConfigError(f"SimConfig.collision_detector {self.collision_detector!r} is unknown; "
                              f"valid: {sorted(COLLISION_DETECTORS)}")
        if not 0 < self.fall_height_ratio < 1:
            raise ConfigError(f"SimConfig.fall_height_ratio must be in (0, 1), got {self.fall_height_ratio!r}")
        if not 0 < self.fall_tilt_deg < 180:
            raise ConfigError(f"SimConfig.fall_tilt_deg must be in (0, 180), got {self.fall_tilt_deg!r}")


@dataclass(frozen=True)
class Push:
    """A constant force on the torso during [time_s, time_s + duration_s).

    angle_deg is the direction the force comes FROM (paper Fig. 4): 0 = from the front (+x),
    counter-clockwise seen from above; the force points the opposite way.
    """

    angle_deg: float
    force_n: float
    time_s: float = 3.0
    duration_s: float = 0.1

    def __post_init__(self):
        if not np.isfinite(self.angle_deg):
            raise ConfigError(f"Push.angle_deg must be finite, got {self.angle_deg!r}")
        if not (np.isfinite(self.force_n) and self.force_n >= 0):
            raise ConfigError(f"Push.force_n must be finite and >= 0, got {self.force_n!r}")
        if not (np.isfinite(self.time_s) and self.time_s >= 0):
            raise ConfigError(f"Push.time_s must be finite and >= 0, got {self.time_s!r}")
        if not (np.isfinite(self.duration_s) and self.duration_s > 0):
            raise ConfigError(f"Push.duration_s must be finite and > 0, got {self.duration_s!r}")

    @property
    def force(self) -> np.ndarray:
        """World-frame force vector -F (cos a, sin a, 0)."""
        a = np.deg2rad(self.angle_deg)
        return -self.force_n * np.array([np.cos(a), np.sin(a), 0.0])

    def active(self, t: float) -> bool:
        """Whether the push acts during a step starting at time t."""
        return self.time_s - _TIME_EPS <= t < self.time_s + self.duration_s - _TIME_EPS


@dataclass(frozen=True)
class Measurement:
    """What the simulator measures after a step (world frame, SI units).

    zmp comes from the ground contact forces (NaN without contact); foot_forces holds the total
    ground force on each sole ("left", "right"); push_active tells whether the push acted
    during the step that just ended.
    """

    t: float
    zmp: np.ndarray
    contact_normal_force: float
    feet_in_contact: tuple[bool, bool]
    base_pos: np.ndarray
    base_rpy: np.ndarray
    com: np.ndarray
    push_active: bool
    foot_forces: dict[str, np.ndarray]


def _negligible_inertia() -> dart.dynamics.Inertia:
    return dart.dynamics.Inertia(1e-9, np.zeros(3), 1e-12 * np.eye(3))


def _load_skeleton(robot: Robot) -> dart.dynamics.Skeleton:
    """The robot's URDF in DART, collision shapes dropped; massless links (no inertial tag, or
    mass 0) get a negligible inertia instead of DART's default 1 kg or a singular one."""
    loader = dart.utils.DartLoader()
    loader.addPackageDirectory("example-robot-data", str(robot.package_dir / "example-robot-data"))
    options = dart.utils.DartLoader.Options()
    options.mDefaultInertia = _negligible_inertia()
    loader.setOptions(options)
    skeleton = loader.parseSkeleton(dart.common.Uri(str(robot.urdf_path)))
    if skeleton is None:
        raise ConfigError(f"DART could not parse the URDF {robot.urdf_path}")
    for body in skeleton.getBodyNodes():
        if body.getMass() <= 0:
            body.setInertia(_negligible_inertia())
        for shape in body.getShapeNodes():
            if shape.hasCollisionAspect():
                shape.removeCollisionAspect()
    return skeleton


def _body(skeleton: dart.dynamics.Skeleton, name: str) -> dart.dynamics.BodyNode:
    body = skeleton.getBodyNode(name)
    if body is None:
        raise ConfigError(f"no DART body {name!r}; valid: {[b.getName() for b in skeleton.getBodyNodes()]}")
    return body


def _isometry(placement: pin.SE3) -> dart.math.Isometry3:
    transform = dart.math.Isometry3()
    transform.set_matrix(placement.homogeneous)
    return transform


def _sole_in_body(robot: Robot, sole: str) -> tuple[str, pin.SE3]:
    """Name of the link carrying a sole frame, and the sole placement in that link."""
    frame = robot.model.frames[robot.frame_id(sole)]
    parent = robot.model.frames[frame.parentFrame]
    if parent.parentJoint != frame.parentJoint:
        raise ConfigError(f"sole frame {sole!r} and its parent frame {parent.name!r} sit on different joints")
    return parent.name, parent.placement.inverse() * frame.placement


def _add_sole_box(skeleton: dart.dynamics.Skeleton, robot: Robot, side: str,
                  config: SimConfig) -> dart.dynamics.BoxShape:
    """A sole-sized collision box on the foot link, its bottom face on the sole frame."""
    link, sole = _sole_in_body(robot, getattr(robot, f"{side}_sole"))
    body = _body(skeleton, link)
    h = config.sole_thickness
    box = dart.dynamics.BoxShape(np.array([robot.sole_length, robot.sole_width, h]))
    node = body.createShapeNode(box, f"jismpc_{side}_sole_box")
    node.setRelativeTransform(_isometry(sole * pin.SE3(np.eye(3), np.array([0.0, 0.0, h / 2]))))
    node.createCollisionAspect()
    node.createDynamicsAspect().setFrictionCoeff(config.friction)
    return box


def _ground(config: SimConfig) -> dart.dynamics.Skeleton:
    """A fixed thin box whose top face is the plane z = 0 (raised by _GROUND_OVERLAP)."""
    ground = dart.dynamics.Skeleton("ground")
    _, body = ground.createWeldJointAndBodyNodePair()
    thickness = 0.1
    node = body.createShapeNode(dart.dynamics.BoxShape(np.array([config.ground_size, config.ground_size, thickness])),
                                "ground_box")
    node.setRelativeTransform(_isometry(pin.SE3(np.eye(3), np.array([0.0, 0.0, _GROUND_OVERLAP - thickness / 2]))))
    node.createCollisionAspect()
    node.createDynamicsAspect().setFrictionCoeff(config.friction)
    return ground


def _dof_index(skeleton: dart.dynamics.Skeleton, joint: str) -> int:
    node = skeleton.getJoint(joint)
    if node is None or node.getNumDofs() != 1:
        raise ConfigError(f"joint {joint!r} is not a 1-dof joint of the DART skeleton")
    return node.getIndexInSkeleton(0)


def _zmp(points: np.ndarray, forces: np.ndarray) -> tuple[np.ndarray, float]:
    """ZMP on the ground plane z = 0 from point contact forces: the point of zero horizontal moment."""
    fz = float(forces[:, 2].sum()) if len(forces) else 0.0
    if fz <= _MIN_NORMAL_FORCE:
        return np.full(2, np.nan), fz
    x = (points[:, 0] * forces[:, 2] - points[:, 2] * forces[:, 0]).sum() / fz
    y = (points[:, 1] * forces[:, 2] - points[:, 2] * forces[:, 1]).sum() / fz
    return np.array([x, y]), fz


class Simulation:
    """A DART world with `robot` on flat ground, driven by joint accelerations (paper Sect. VII)."""

    def __init__(self, robot: Robot, config: SimConfig = SimConfig(), push: Push | None = None):
        if not isinstance(config, SimConfig):
            raise ConfigError(f"config must be a SimConfig, got {type(config).__name__}")
        if push is not None and not isinstance(push, Push):
            raise ConfigError(f"push must be a Push or None, got {type(push).__name__}")
        self.robot, self.config, self.push = robot, config, push
        self.skeleton = _load_skeleton(robot)
        # kept alive so that contacts hand back these very Python objects (compared with `is`)
        self._sole_boxes = {side: _add_sole_box(self.skeleton, robot, side, config) for side in _SIDES}
        self._torso = _body(self.skeleton, robot.torso)
        self._base = self.skeleton.getRootJoint()
        if self._base.getType() != "FreeJoint":
            raise ConfigError(f"the DART root joint of {robot.urdf_path.name} is a {self._base.getType()}, "
                              "not a FreeJoint")
        self._setup_joints()
        self.world = dart.simulation.World()
        self.world.setTimeStep(config.dt)
        self.world.setGravity(np.array([0.0, 0.0, -config.gravity]))
        self.world.addSkeleton(self.skeleton)
        self.world.addSkeleton(_ground(config))
        solver = self.world.getConstraintSolver()
        solver.setCollisionDetector(COLLISION_DETECTORS[config.collision_detector]())
        solver.setSplitImpulseEnabled(config.split_impulse)
        self._steps = 0
        self._push_applied = False
        self._base_height0 = 0.0
        self.reset()

    def _setup_joints(self) -> None:
        """Base PASSIVE; actuated and locked joints ACCELERATION; index maps to Pinocchio's order."""
        robot, skeleton = self.robot, self.skeleton
        self._base.setActuatorType(dart.dynamics.ActuatorType.PASSIVE)
        self._idx = np.array([_dof_index(skeleton, n) for n in robot.joint_names], dtype=np.intp)
        self._locked_idx = np.array([_dof_index(skeleton, n) for n in robot.locked_joints], dtype=np.intp)
        self._locked_q = np.array(list(robot.locked_joints.values()), dtype=np.float64)
        known = set(robot.joint_names) | set(robot.locked_joints)
        for joint in skeleton.getJoints():
            if joint.getName() == self._base.getName() or joint.getNumDofs() == 0:
                continue
            if joint.getName() not in known:
                raise ConfigError(f"DART joint {joint.getName()!r} is neither actuated nor locked in the robot model")
            joint.setActuatorType(dart.dynamics.ActuatorType.ACCELERATION)
        self._command = np.zeros(skeleton.getNumDofs())

    @property
    def time(self) -> float:
        """Simulated time since the last reset, in seconds."""
        return self._steps * self.config.dt

    def reset(self, q: np.ndarray | None = None, v: np.ndarray | None = None) -> None:
        """Place the robot at Pinocchio configuration q (default robot.q0) with velocity v (default 0)."""
        robot = self.robot
        q = robot.q0 if q is None else self._vector("q", q, robot.nq)
        v = np.zeros(robot.nv) if v is None else self._vector("v", v, robot.nv)
        norm = np.linalg.norm(q[3:7])
        if abs(norm - 1.0) > 1e-6:
            raise ConfigError(f"q[3:7] must be a unit quaternion (x, y, z, w), its norm is {norm}")
        rotation = pin.Quaternion(q[6], q[3], q[4], q[5]).normalized().toRotationMatrix()
        positions = np.zeros(self.skeleton.getNumDofs())
        positions[0:3] = pin.log3(rotation)
        positions[3:6] = q[0:3]
        positions[self._idx] = q[7:]
        positions[self._locked_idx] = self._locked_q
        velocities = np.zeros_like(positions)
        velocities[0:3] = rotation @ v[3:6]
        velocities[3:6] = rotation @ v[0:3]
        velocities[self._idx] = v[6:]
        self.skeleton.setPositions(positions)
        self.skeleton.setVelocities(velocities)
        self.skeleton.resetAccelerations()
        self.skeleton.clearExternalForces()
        self.world.setTime(0.0)
        self.world.getConstraintSolver().clearLastCollisionResult()
        self._steps = 0
        self._push_applied = False
        self._base_height0 = float(q[2])

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) in the reduced Pinocchio model's convention: quaternion (x, y, z, w) with w >= 0,
        base linear and angular velocity in the base frame, joints in robot.joint_names order.

        DART 6.20's FreeJoint holds (rotation vector, position) and (angular velocity, linear
        velocity of the base origin), both velocities in world coordinates.
        """
        positions = self.skeleton.getPositions()
        velocities = self.skeleton.getVelocities()
        rotation = pin.exp3(positions[0:3])
        quat = pin.Quaternion(rotation).coeffs()
        if quat[3] < 0:
            quat = -quat
        q = np.concatenate([positions[3:6], quat, positions[self._idx]])
        v = np.concatenate([rotation.T @ velocities[3:6], rotation.T @ velocities[0:3], velocities[self._idx]])
        return q, v

    def step(self, joint_acc: np.ndarray) -> None:
        """Apply joint accelerations (robot.joint_names order) for one step of config.dt."""
        ddq = self._vector("joint_acc", joint_acc, self.robot.nj)
        if self.config.enforce_joint_limits:
            ddq = self._limited(ddq)
        self._command[self._idx] = ddq
        self.skeleton.setCommands(self._command)
        self._push_applied = self.push is not None and self.push.active(self.time)
        if self._push_applied:
            self._torso.addExtForce(self.push.force, self._torso.getLocalCOM(), False, True)
        self.world.step()
        self._steps += 1

    def _limited(self, ddq: np.ndarray) -> np.ndarray:
        """Clip ddq so that the next semi-implicit Euler position q + (dq + ddq dt) dt stays within limits."""
        dt = self.config.dt
        q = self.skeleton.getPositions()[self._idx]
        dq = self.skeleton.getVelocities()[self._idx]
        low = ((self.robot.q_min - q) / dt - dq) / dt
        high = ((self.robot.q_max - q) / dt - dq) / dt
        return np.clip(ddq, low, high)

    def measure(self) -> Measurement:
        """Contact-based ZMP, loaded feet, base pose and CoM after the last step."""
        points, forces = [], []
        per_foot = {side: np.zeros(3) for side in _SIDES}
        for contact in self.world.getLastCollisionResult().getContacts():
            side, sign = self._foot_of(contact)
            if side is None:
                continue
            force = sign * np.asarray(contact.force, dtype=np.float64)
            points.append(np.asarray(contact.point, dtype=np.float64))
            forces.append(force)
            per_foot[side] += force
        zmp, fz = _zmp(np.reshape(points, (-1, 3)), np.reshape(forces, (-1, 3)))
        base = self.skeleton.getRootBodyNode().getWorldTransform()
        return Measurement(
            t=self.time,
            zmp=zmp,
            contact_normal_force=fz,
            feet_in_contact=tuple(bool(per_foot[s][2] > _MIN_NORMAL_FORCE) for s in _SIDES),
            base_pos=np.asarray(base.translation(), dtype=np.float64).copy(),
            base_rpy=pin.rpy.matrixToRpy(base.rotation()),
            com=np.asarray(self.skeleton.getCOM(), dtype=np.float64).copy(),
            push_active=self._push_applied,
            foot_forces=per_foot,
        )

    def _foot_of(self, contact: dart.collision.Contact) -> tuple[str | None, float]:
        """Which sole a contact belongs to, and the sign turning contact.force into the force on it."""
        first, second = contact.collisionObject1.getShape(), contact.collisionObject2.getShape()
        for side, box in self._sole_boxes.items():
            if first is box:
                return side, 1.0
            if second is box:
                return side, -1.0
        return None, 0.0

    def fallen(self) -> bool:
        """Base below fall_height_ratio of its reset height, or torso tilted beyond fall_tilt_deg."""
        base_z = self.skeleton.getRootBodyNode().getWorldTransform().translation()[2]
        up = self._torso.getWorldTransform().rotation()[2, 2]
        tilt = np.degrees(np.arccos(np.clip(up, -1.0, 1.0)))
        return bool(base_z < self.config.fall_height_ratio * self._base_height0 or tilt > self.config.fall_tilt_deg)

    @staticmethod
    def _vector(name: str, x, size: int) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (size,):
            raise ConfigError(f"{name} must have shape ({size},), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ConfigError(f"{name} contains non-finite values")
        return x
