"""The interface every walking controller of this package implements (JIS-MPC, the IS-MPC baseline), and
what the simulated loops, the campaign and a user's own loop rely on: nothing else is probed.

The loop contract: call ``step(t, q, v)`` every ``control_dt`` seconds with the measured state (Pinocchio's
free-flyer convention: ``q`` = base position, base quaternion (x, y, z, w), joint angles; ``v`` = base
linear and angular velocity in the base frame, joint rates), optionally with a filtered CoM position and
velocity (``com_xy``, ``com_vel_xy``). Apply the returned ``joint_acc`` until the next call (a kinematic
integrator needs ``nu_dot`` for the base as well). ``status()`` counts what went wrong so far.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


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

    def step(self, t: float, q: np.ndarray, v: np.ndarray, com_xy=None, com_vel_xy=None, keep_qp: bool = False):
        """One control step: the command (an MPCOutput) for the state ``(q, v)`` at time ``t``."""
        ...

    def status(self) -> ControllerStatus:
        """The counters so far."""
        ...

    def row_groups(self) -> dict[str, np.ndarray] | None:
        """Finer row groups of the controller's QP for jismpc.control.diagnosis (None: the named blocks only)."""
        ...
