"""Dynamic simulator of paper Sect. VII: the robot in a DART world, position controlled.

The controller never sees DART: it reads `state()` (Pinocchio convention) and writes joint
accelerations through `step()`. Actuated joints are ACCELERATION (kinematic) joints, the
locked joints are ACCELERATION joints commanded to zero, and the floating base is PASSIVE, so
the base motion comes only from gravity, contacts and pushes.

Contact model: every collision shape of the URDF is dropped and each foot gets one box of the
sole size (robot.sole_length x sole_width), its bottom face on the robot's sole frame; the
ground is a large thin box with its top at z = 0. Only the feet collide: a fall is detected
(`fallen()`) before another link reaches the floor.

The contact is soft (CFM 0.1, ERP 0.5, DART's process-wide ContactConstraint parameters) and
sub-stepped (5 DART steps per control period): with kinematic joints DART's rigid contact turns
tiny inconsistencies between the feet into large internal forces (docs/design.md, "The simulated contact").
"""

from __future__ import annotations

import ctypes
import functools
import re
from collections.abc import Callable
from dataclasses import dataclass

import dartpy as dart
import numpy as np
import pinocchio as pin

from jismpc.checks import finite_vector
from jismpc.errors import ConfigError
from jismpc.model.robot import Robot
from jismpc.sim.measurement import (
    MIN_NORMAL_FORCE,
    Measurement,
    check_fall_limits,
    fall_detected,
    ground_zmp,
    wrench_of_force,
    zmp_outside,
)

COLLISION_DETECTORS: dict[str, Callable[[], dart.collision.CollisionDetector]] = {
    "dart": dart.collision.DARTCollisionDetector,
    "ode": dart.collision.OdeCollisionDetector,
    "bullet": dart.collision.BulletCollisionDetector,
    "fcl": dart.collision.FCLCollisionDetector,
}

_SIDES = ("left", "right")
_TIME_EPS = 1e-9
# DART reports no contact at exactly zero distance: soles resting at z = 0 would free-fall in the
# first step. Raising the ground top by 10 um makes them touch from the first step.
_GROUND_OVERLAP = 1e-5


@dataclass(frozen=True)
class SimConfig:
    """World, contact and fall-detection settings."""

    dt: float = 0.01  # control period: one step() call
    substeps: int = 5  # DART steps per control period, the joint command held
    friction: float = 0.8
    gravity: float = 9.81
    collision_detector: str = "bullet"
    split_impulse: bool = False
    sole_thickness: float = 0.01
    ground_size: float = 50.0
    enforce_joint_limits: bool = True
    fall_height_ratio: float = 0.6
    fall_tilt_deg: float = 45.0
    contact_cfm: float = 0.1  # DART ContactConstraint constraint-force mixing (DART's default: 1e-5)
    contact_erp: float = 0.5  # penetration error reduced per DART step (DART's default: 0.01)
    contact_max_erv: float = 0.01  # m/s, cap of the penetration-correcting velocity

    def __post_init__(self):
        for name in ("dt", "friction", "gravity", "sole_thickness", "ground_size", "contact_max_erv"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"SimConfig.{name} must be a finite positive number, got {value!r}")
        if self.collision_detector not in COLLISION_DETECTORS:
            raise ConfigError(
                f"SimConfig.collision_detector {self.collision_detector!r} is unknown; "
                f"valid: {sorted(COLLISION_DETECTORS)}"
            )
        check_fall_limits("SimConfig", self.fall_height_ratio, self.fall_tilt_deg)
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int) or self.substeps < 1:
            raise ConfigError(f"SimConfig.substeps must be an integer >= 1, got {self.substeps!r}")
        if not (np.isfinite(self.contact_cfm) and 1e-9 <= self.contact_cfm <= 10.0):
            raise ConfigError(f"SimConfig.contact_cfm must be in [1e-9, 10], got {self.contact_cfm!r}")
        if not (np.isfinite(self.contact_erp) and 0 < self.contact_erp <= 1):
            raise ConfigError(f"SimConfig.contact_erp must be in (0, 1], got {self.contact_erp!r}")

    @property
    def dart_dt(self) -> float:
        """The DART time step, dt / substeps."""
        return self.dt / self.substeps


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


_DART_CONTACT_PARAMETERS = ("ConstraintForceMixing", "ErrorReductionParameter", "MaxErrorReductionVelocity")


@functools.cache
def _dart_contact_functions() -> dict[str, tuple[Callable[[float], None], Callable[[], float]]]:
    """Setter and getter of DART's static ContactConstraint parameters (dartpy binds neither),
    called through the C++ symbols the dartpy extension module exports."""
    library = ctypes.CDLL(dart.__file__)
    functions = {}
    for name in _DART_CONTACT_PARAMETERS:
        try:
            setter = getattr(library, f"_ZN4dart10constraint17ContactConstraint{len(name) + 3}set{name}Ed")
            getter = getattr(library, f"_ZN4dart10constraint17ContactConstraint{len(name) + 3}get{name}Ev")
        except AttributeError as exc:
            raise ConfigError(
                f"this dartpy build does not export ContactConstraint::set{name}; the soft contact needs dartpy 6.20"
            ) from exc
        setter.argtypes, setter.restype = [ctypes.c_double], None
        getter.argtypes, getter.restype = [], ctypes.c_double
        functions[name] = (setter, getter)
    return functions


def dart_contact_parameters() -> dict[str, float]:
    """DART's contact parameters in effect now (process-wide): CFM, ERP, max error-reduction velocity."""
    return {name: getter() for name, (_, getter) in _dart_contact_functions().items()}


def _set_dart_contact_parameters(config: SimConfig) -> None:
    values = (config.contact_cfm, config.contact_erp, config.contact_max_erv)
    for (setter, _), value in zip(_dart_contact_functions().values(), values):
        setter(value)


def _negligible_inertia() -> dart.dynamics.Inertia:
    return dart.dynamics.Inertia(1e-9, np.zeros(3), 1e-12 * np.eye(3))


# an <inertial> block whose mass is zero (Talos' camera frames): DART would warn about it and keep mass 0
_ZERO_MASS_INERTIAL = re.compile(
    r"<inertial>(?:(?!</inertial>).)*?<mass\s+value=\"0(?:\.0*)?\"\s*/>.*?</inertial>", re.DOTALL
)


def _load_skeleton(robot: Robot) -> dart.dynamics.Skeleton:
    """The robot's URDF in DART, collision shapes dropped; massless links (no inertial tag, or
    mass 0) get a negligible inertia instead of DART's default 1 kg or a singular one."""
    loader = dart.utils.DartLoader()
    for package, folder in robot.packages.items():  # the URDF's package:// meshes (jismpc.model.robot.package_folders)
        loader.addPackageDirectory(package, str(folder))
    options = dart.utils.DartLoader.Options()
    options.mDefaultInertia = _negligible_inertia()
    loader.setOptions(options)
    urdf = _ZERO_MASS_INERTIAL.sub("", robot.urdf_path.read_text())
    skeleton = loader.parseSkeletonString(urdf, dart.common.Uri(str(robot.urdf_path)))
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


def _add_sole_box(
    skeleton: dart.dynamics.Skeleton, robot: Robot, side: str, config: SimConfig
) -> tuple[dart.dynamics.BoxShape, dart.dynamics.ShapeNode]:
    """A sole-sized collision box on the foot link, its bottom face on the sole frame, and its node."""
    link, sole = _sole_in_body(robot, getattr(robot, f"{side}_sole"))
    body = _body(skeleton, link)
    h = config.sole_thickness
    box = dart.dynamics.BoxShape(np.array([robot.sole_length, robot.sole_width, h]))
    node = body.createShapeNode(box, f"jismpc_{side}_sole_box")
    node.setRelativeTransform(_isometry(sole * pin.SE3(np.eye(3), np.array([0.0, 0.0, h / 2]))))
    node.createCollisionAspect()
    node.createDynamicsAspect().setFrictionCoeff(config.friction)
    return box, node


def _ground(config: SimConfig) -> dart.dynamics.Skeleton:
    """A fixed thin box whose top face is the plane z = 0 (raised by _GROUND_OVERLAP)."""
    ground = dart.dynamics.Skeleton("ground")
    _, body = ground.createWeldJointAndBodyNodePair()
    thickness = 0.1
    node = body.createShapeNode(
        dart.dynamics.BoxShape(np.array([config.ground_size, config.ground_size, thickness])), "ground_box"
    )
    node.setRelativeTransform(_isometry(pin.SE3(np.eye(3), np.array([0.0, 0.0, _GROUND_OVERLAP - thickness / 2]))))
    node.createCollisionAspect()
    node.createDynamicsAspect().setFrictionCoeff(config.friction)
    return ground


def _dof_index(skeleton: dart.dynamics.Skeleton, joint: str) -> int:
    node = skeleton.getJoint(joint)
    if node is None or node.getNumDofs() != 1:
        raise ConfigError(f"joint {joint!r} is not a 1-dof joint of the DART skeleton")
    return node.getIndexInSkeleton(0)


class Simulation:
    """A DART world with `robot` on flat ground, driven by joint accelerations (paper Sect. VII)."""

    commands = "joint_acc"  # what step() takes (jismpc.sim.ideal.IdealLoop takes the whole nu_dot)

    def __init__(self, robot: Robot, config: SimConfig = SimConfig(), push: Push | None = None):
        if not isinstance(config, SimConfig):
            raise ConfigError(f"config must be a SimConfig, got {type(config).__name__}")
        if push is not None and not isinstance(push, Push):
            raise ConfigError(f"push must be a Push or None, got {type(push).__name__}")
        self.robot, self.config, self.push = robot, config, push
        self.skeleton = _load_skeleton(robot)
        # kept alive so that contacts hand back these very Python objects (compared with `is`)
        boxes = {side: _add_sole_box(self.skeleton, robot, side, config) for side in _SIDES}
        self._sole_boxes = {side: box for side, (box, _) in boxes.items()}
        self._sole_nodes = [node for _, node in boxes.values()]
        # the boxes' bottom-face corners in their nodes' frames, homogeneous columns
        h, half = config.sole_thickness, np.array([robot.sole_length, robot.sole_width]) / 2
        self._face = np.array(
            [[sx * half[0], sy * half[1], -h / 2, 1.0] for sx, sy in ((1, 1), (1, -1), (-1, -1), (-1, 1))]
        ).T
        self._torso = _body(self.skeleton, robot.torso)
        self._base = self.skeleton.getRootJoint()
        if self._base.getType() != "FreeJoint":
            raise ConfigError(
                f"the DART root joint of {robot.urdf_path.name} is a {self._base.getType()}, not a FreeJoint"
            )
        self._setup_joints()
        _dart_contact_functions()  # fail here, not in step(), on a dartpy without the symbols
        self.world = dart.simulation.World()
        self.world.setTimeStep(config.dart_dt)
        asleep = self.world.getDeactivationOptions()  # DART 6.20 puts bodies still for 0.5 s to sleep,
        asleep.mEnabled = False  # after which a standing robot ignores its commands and loses its contacts
        self.world.setDeactivationOptions(asleep)
        self.world.setGravity(np.array([0.0, 0.0, -config.gravity]))
        self.world.addSkeleton(self.skeleton)
        self.world.addSkeleton(_ground(config))
        solver = self.world.getConstraintSolver()
        solver.setCollisionDetector(COLLISION_DETECTORS[config.collision_detector]())
        solver.setSplitImpulseEnabled(config.split_impulse)
        self._steps = 0
        self._push_applied = False
        self._wrenches, self._outside = np.zeros((len(_SIDES), 6)), 0.0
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
        q = robot.q0 if q is None else finite_vector("q", q, robot.nq)
        v = np.zeros(robot.nv) if v is None else finite_vector("v", v, robot.nv)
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
        self._wrenches, self._outside = np.zeros((len(_SIDES), 6)), 0.0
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
        """Apply joint accelerations (robot.joint_names order) for one control period config.dt,
        held over config.substeps DART steps; the measured contact wrenches are their average, the ZMP's
        distance outside the loaded soles the largest of the sub-steps'."""
        ddq = finite_vector("joint_acc", joint_acc, self.robot.nj)
        self._push_applied = self.push is not None and self.push.active(self.time)
        _set_dart_contact_parameters(self.config)  # process-wide in DART: this simulation's, now
        wrenches, self._outside = np.zeros((len(_SIDES), 6)), 0.0
        for _ in range(self.config.substeps):
            self._command[self._idx] = self._limited(ddq) if self.config.enforce_joint_limits else ddq
            self.skeleton.setCommands(self._command)
            if self._push_applied:
                self._torso.addExtForce(self.push.force, self._torso.getLocalCOM(), False, True)
            faces = [(n.getWorldTransform().matrix() @ self._face)[:2].T for n in self._sole_nodes]
            self.world.step()  # detects the contacts where the soles are now (faces), then moves them
            step_wrenches = self._contact_wrenches()
            wrenches += step_wrenches
            loaded = [face for face, w in zip(faces, step_wrenches) if w[2] > MIN_NORMAL_FORCE]
            self._outside = max(self._outside, zmp_outside(ground_zmp(step_wrenches.sum(axis=0)), loaded))
        self._wrenches = wrenches / self.config.substeps
        self._steps += 1

    def _contact_wrenches(self) -> np.ndarray:
        """Ground wrench (force, moment about the world origin) on each sole at the last DART step."""
        wrenches = np.zeros((len(_SIDES), 6))
        for contact in self.world.getLastCollisionResult().getContacts():
            side, sign = self._foot_of(contact)
            if side is None:
                continue
            force = sign * np.asarray(contact.force, dtype=np.float64)
            wrenches[_SIDES.index(side)] += wrench_of_force(np.asarray(contact.point, dtype=np.float64), force)
        return wrenches

    def _limited(self, ddq: np.ndarray) -> np.ndarray:
        """Clip ddq so that the next semi-implicit Euler position q + (dq + ddq h) h, h the DART
        step, stays within limits."""
        dt = self.config.dart_dt
        q = self.skeleton.getPositions()[self._idx]
        dq = self.skeleton.getVelocities()[self._idx]
        low = ((self.robot.q_min - q) / dt - dq) / dt
        high = ((self.robot.q_max - q) / dt - dq) / dt
        return np.clip(ddq, low, high)

    def measure(self) -> Measurement:
        """Contact-based ZMP, loaded feet (both averaged over the last control period), base pose
        and CoM after the last step."""
        total = self._wrenches.sum(axis=0)
        per_foot = {side: self._wrenches[i, :3].copy() for i, side in enumerate(_SIDES)}
        base = self.skeleton.getRootBodyNode().getWorldTransform()
        return Measurement(
            t=self.time,
            zmp=ground_zmp(total),
            contact_normal_force=float(total[2]),
            feet_in_contact=tuple(bool(per_foot[s][2] > MIN_NORMAL_FORCE) for s in _SIDES),
            base_pos=np.asarray(base.translation(), dtype=np.float64).copy(),
            base_rpy=pin.rpy.matrixToRpy(base.rotation()),
            com=np.asarray(self.skeleton.getCOM(), dtype=np.float64).copy(),
            push_active=self._push_applied,
            foot_forces=per_foot,
            zmp_outside_soles=self._outside,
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
        return fall_detected(base_z, self._base_height0, up, self.config.fall_height_ratio, self.config.fall_tilt_deg)
