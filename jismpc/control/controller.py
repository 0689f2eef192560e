"""The interface every walking controller of this package implements (JIS-MPC, the IS-MPC baseline), and
what the simulated loops, the campaign and a user's own loop rely on: nothing else is probed.

The loop contract: call ``step(t, q, v)`` every ``control_dt`` seconds with the measured state (Pinocchio's
free-flyer convention: ``q`` = base position, base quaternion (x, y, z, w), joint angles; ``v`` = base
linear and angular velocity in the base frame, joint rates), optionally with a filtered CoM position and
velocity (``com_xy``, ``com_vel_xy``). Apply the returned ``joint_acc`` until the next call (a kinematic
integrator needs ``nu_dot`` for the base as well). ``status()`` counts what went wrong so far. ``reset(q, v,
plan, t)`` starts over, on a new plan or the same one, from the measured state: the plan's time 0 is the
loop's time ``t`` from then on.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from jismpc import checks
from jismpc.errors import ConfigError
from jismpc.plan import footsteps as fsteps
from jismpc.plan.footstep_plan import FootstepPlan

START_TOLERANCE = (0.03, 0.1)  # m, rad: how far the measured soles may stand from a new plan's initial footprints


@dataclass(frozen=True)
class ControllerStatus:
    """A controller's counters and the settings a run report names (summary.json)."""

    iterations: int  # step() calls so far
    qp_failures: int  # steps whose QP was not solved (a fallback command was returned)
    deadline_misses: int = 0  # steps longer than the deadline (JIS-MPC's deadline_ms)
    fallbacks: int = 0  # steps that returned the previous plan shifted by one control step
    pivot_nodes: int = 0  # (17) node blocks held at a sole's edge so far (JIS-MPC's heel-off)
    settings: dict = field(default_factory=dict)  # e.g. qp_solver, zmp_height, heel_off (None: not used)


@runtime_checkable
class Controller(Protocol):
    """What the loops call. ``plan`` is the FootstepPlan being walked."""

    plan: object

    def step(
        self,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        com_xy: np.ndarray | None = None,
        com_vel_xy: np.ndarray | None = None,
        keep_qp: bool = False,
    ):
        """One control step: the command (an MPCOutput) for the state ``(q, v)`` at time ``t``."""
        ...

    def status(self) -> ControllerStatus:
        """The counters so far."""
        ...

    def reset(self, q: np.ndarray, v: np.ndarray, plan: FootstepPlan | None = None, t: float = 0.0) -> None:
        """Start over from the measured ``(q, v)`` on ``plan`` (default: the current one), whose time 0 is the
        loop's time ``t``: warm starts, counters and velocity commands cleared."""
        ...

    def row_groups(self) -> dict[str, np.ndarray] | None:
        """Finer row groups of the controller's QP for jismpc.control.diagnosis (None: the named blocks only)."""
        ...


class Restart:
    """``reset`` for the controllers of this package: the state and the plan checked, the clock moved, then the
    controller's own ``_reset_state`` (warm starts, counters). Needs ``robot``, ``plan`` and the velocity mixin's
    ``_velocity`` and ``_t_start`` (jismpc.plan.velocity.VelocityControl)."""

    def reset(self, q: np.ndarray, v: np.ndarray, plan: FootstepPlan | None = None, t: float = 0.0) -> None:
        """Start over from the measured ``(q, v)`` on ``plan`` (default: the current one, from its start), whose
        time 0 is the loop's time ``t``: its two initial footprints must be where the robot's soles stand
        (within START_TOLERANCE; a ConfigError names the sole otherwise). Warm starts, the fallback plan, the
        counters and any velocity command are cleared; the walk a stop ended restarts this way."""
        plan = self.plan if plan is None else plan
        if not isinstance(plan, FootstepPlan):
            raise ConfigError(f"plan: expected a FootstepPlan, got {type(plan).__name__}")
        t = checks.time("t", t)
        q, v, _, _ = checks.measured_state(self.robot.nq, self.robot.nv, q, v)
        check_start(self.robot, plan, q)
        self.plan, self._t_start, self._velocity = plan, t, None
        self._reset_state()

    def _plan_time(self, t: float) -> float:
        """The plan's time at the loop's ``t``: ``t`` less the loop's time at the plan's start (exactly ``t``
        without a reset)."""
        return checks.time("t", t) - self._t_start


def check_start(robot, plan: FootstepPlan, q: np.ndarray, tolerance=START_TOLERANCE) -> None:
    """The robot's soles at ``q`` on the plan's two initial footprints, within ``tolerance`` (m, rad)."""
    soles = robot.sole_placements(q)
    for step in plan.footsteps[:2]:
        pos, rot = soles["lf" if step.foot == "left" else "rf"]
        yaw = float(np.arctan2(rot[1, 0], rot[0, 0]))
        off, turn = fsteps.offset((pos[0], pos[1], yaw), (*step.position[:2], step.yaw))
        if off > tolerance[0] or turn > tolerance[1]:
            raise ConfigError(
                f"plan: the {step.foot} sole stands at ({pos[0]:.3f}, {pos[1]:.3f}, yaw {yaw:.3f}), "
                f"{off:.3f} m and {turn:.3f} rad from the plan's initial footprint ({step.position[0]:.3f}, "
                f"{step.position[1]:.3f}, yaw {step.yaw:.3f}); at most {tolerance[0]} m and {tolerance[1]} rad"
            )
