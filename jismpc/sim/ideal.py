"""The ideal loop: the robot moves exactly as the controller commands, no simulator.

Each control period integrates the whole commanded generalized acceleration ``nu_dot`` (base
included) as the controller's own prediction does, paper (7); joint positions stay within their
limits as in DART. Nothing pushes back, so nothing can roll a foot or unload it: the ZMP it
reports is the one the commanded motion needs from the ground (centroidal dynamics (5) with the
CoM height and vertical acceleration as they are, not the constant-height (11)), and a run's
ZMP violation says how far that point leaves the soles, i.e. what a real foot would have to
support. It tells the controller's limits from the simulator's: ``jismpc walk --sim ideal``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from jismpc.checks import finite_vector
from jismpc.errors import ConfigError
from jismpc.model.robot import Robot
from jismpc.sim.measurement import Measurement, check_fall_limits, fall_detected, sole_corners, zmp_outside


@dataclass(frozen=True)
class IdealConfig:
    dt: float = 0.01  # control period: one step() call
    contact_height: float = 0.002  # m: a sole this close to the ground counts as in contact
    enforce_joint_limits: bool = True
    gravity: float = 9.81
    fall_height_ratio: float = 0.6  # as jismpc.sim.dart.SimConfig
    fall_tilt_deg: float = 45.0

    def __post_init__(self):
        for name in ("dt", "contact_height", "gravity"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"IdealConfig.{name} must be a finite positive number, got {value!r}")
        check_fall_limits("IdealConfig", self.fall_height_ratio, self.fall_tilt_deg)


def motion_zmp(lin, nu_dot: np.ndarray, mass: float, gravity: float) -> tuple[np.ndarray, float]:
    """ZMP on the ground z = 0 of the motion ``nu_dot`` at the linearized state ``lin`` (sample 0), and
    the normal ground force it needs: contact force ``m (c_ddot + g e_z)``, moment ``l_dot`` about the
    CoM (5); the point of zero horizontal moment. NaN where the motion needs no upward force."""
    c, c_dd = lin.com[0], lin.J_com[0] @ nu_dot + lin.d_com[0]
    l_dot = lin.A_l[0] @ nu_dot + lin.d_l[0]
    f_z = mass * (gravity + c_dd[2])
    if f_z <= 0:
        return np.full(2, np.nan), float(f_z)
    x = c[0] - (c[2] * mass * c_dd[0] + l_dot[1]) / f_z
    y = c[1] - (c[2] * mass * c_dd[1] - l_dot[0]) / f_z
    return np.array([x, y]), float(f_z)


class IdealLoop:
    """``robot`` moved by the commanded ``nu_dot``, with the interface of :class:`jismpc.sim.dart.Simulation`."""

    commands = "nu_dot"  # step() takes the whole generalized acceleration, base included
    push = None  # nothing acts on the robot but its command

    def __init__(self, robot: Robot, config: IdealConfig = IdealConfig()):
        if not isinstance(config, IdealConfig):
            raise ConfigError(f"config must be an IdealConfig, got {type(config).__name__}")
        self.robot, self.config = robot, config
        self._torso_id = robot.frame_id(robot.torso)
        self.reset()

    @property
    def time(self) -> float:
        return self._steps * self.config.dt

    def reset(self, q: np.ndarray | None = None, v: np.ndarray | None = None) -> None:
        """Start at configuration ``q`` (default robot.q0) with velocity ``v`` (default 0)."""
        robot = self.robot
        self._q = robot.q0.copy() if q is None else finite_vector("q", q, robot.nq).copy()
        self._v = np.zeros(robot.nv) if v is None else finite_vector("v", v, robot.nv).copy()
        self._steps = 0
        self._zmp, self._f_z = np.full(2, np.nan), float("nan")
        self._base_height0 = float(self._q[2])

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return self._q.copy(), self._v.copy()

    def step(self, nu_dot: np.ndarray) -> None:
        """Apply ``nu_dot`` (robot.nv) for one control period; joint accelerations are clipped so that
        the joints end the period within their limits."""
        a = finite_vector("nu_dot", nu_dot, self.robot.nv).copy()
        dt, q, v = self.config.dt, self._q, self._v
        if self.config.enforce_joint_limits:
            free = q[7:] + dt * v[6:]
            a[6:] = np.clip(a[6:], 2 * (self.robot.q_min - free) / dt**2, 2 * (self.robot.q_max - free) / dt**2)
        lin = self.robot.linearize_one(q, v)
        self._zmp, self._f_z = motion_zmp(lin, a, self.robot.mass, self.config.gravity)
        self._q, self._v = self.robot.integrate(q, v, a, dt)
        self._steps += 1

    def measure(self) -> Measurement:
        """The ZMP the last period's motion needed (NaN with no sole on the ground), which soles are
        on the ground (within ``contact_height``), base pose and CoM after it."""
        soles = self.robot.sole_placements(self._q)
        on_ground = tuple(bool(soles[tag][0][2] < self.config.contact_height) for tag in ("lf", "rf"))
        zmp = self._zmp.copy() if any(on_ground) else np.full(2, np.nan)
        length, width = self.robot.sole_length, self.robot.sole_width
        corners = [sole_corners(*soles[tag], length, width) for tag, down in zip(("lf", "rf"), on_ground) if down]
        return Measurement(
            t=self.time,
            zmp=zmp,
            contact_normal_force=self._f_z,
            feet_in_contact=on_ground,
            base_pos=self._q[:3].copy(),
            base_rpy=self.robot.base_rpy(self._q),
            com=self.robot.com(self._q),
            push_active=False,
            foot_forces={side: np.full(3, np.nan) for side in ("left", "right")},
            zmp_outside_soles=zmp_outside(zmp, corners),
        )

    def fallen(self) -> bool:
        """Base below fall_height_ratio of its start height or torso tilted beyond fall_tilt_deg."""
        if not np.all(np.isfinite(self._q)):
            return True
        model, data = self.robot.model, self.robot.data
        pin.framesForwardKinematics(model, data, self._q)
        up = data.oMf[self._torso_id].rotation[2, 2]
        return fall_detected(
            self._q[2], self._base_height0, up, self.config.fall_height_ratio, self.config.fall_tilt_deg
        )
