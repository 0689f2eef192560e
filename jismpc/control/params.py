"""JIS-MPC's parameters (paper Sect. VII's horizon and weights, and the documented extensions) and one
iteration's output; validated on construction."""

from __future__ import annotations

import numbers
import os
from dataclasses import dataclass, field

import numpy as np

from jismpc import checks
from jismpc.control.foot_damping import check_gains
from jismpc.control.heel_off import HeelOff
from jismpc.control.qp import QP
from jismpc.control.solvers import SOLVERS, check_name
from jismpc.control.solvers.registry import make_settings
from jismpc.control.zmp_height import ZMP_HEIGHTS
from jismpc.errors import ConfigError

FEET = ("left", "right")
_LANDED = 2e-4  # m, a sole planned in contact this low has landed, for landing_speed
_DOWN = 2e-3  # m, a sole planned in contact this low is down: where it is, is its footprint (heel-off's toe edge)
QP_SOLVERS = tuple(SOLVERS)  # jismpc.control.solvers' adapters
PREDICTIONS = ("paper", "anchored")


@dataclass(frozen=True)
class MPCParams:
    """Horizon, weights (paper Sect. VII) and options; validated on construction."""

    delta: float = 0.1  # s, prediction step
    C: int = 10  # control horizon steps (T_C = 1 s)
    H: int = 20  # preview steps of the anticipative tail (T_H = 2 s)
    control_dt: float = 0.01  # s, how often step() is called (for shifting the solution)
    w_acc: float = 1e-4  # W_nu_dot
    w_f: float = 0.5  # W_f, feasibility-center (or ZMP-center) tracking
    w_l: tuple[float, float, float] = (1e-4, 1e-4, 1.0)  # W_l, angular momentum
    w_torso: float = 1e-2  # W_theta_t
    w_feet: float = 500.0  # W_lf = W_rf
    w_feet_vel: float = 0.0  # on the sole's velocity error to the plan's at the nodes (0: the paper's task)
    w_com_height: float = 1.0  # W_zc
    w_joints: float = 1.0  # scale on the robot preset's W_qj
    # W_qj of named joints in place of the robot preset's (before the w_joints scale), e.g. {"left_hip_yaw_joint": 0.5}
    joint_weights: dict = field(default_factory=dict)
    w_qdot_ratio: float = 1e-2  # W_qdot = ratio * W_qj
    contact_gain: float = 10.0  # 1/s, feedback of the sole's height, roll, pitch error in (17)
    # m, the height (17) feeds back is measured to this depth below the ground: a sole planned in contact
    # reaches the ground in finite time (at contact_gain * contact_press) instead of approaching it
    # exponentially and hovering, unloaded, a fraction of a millimetre above it
    contact_press: float = 1e-4
    # m/s, a landing sole (planned in contact, not yet down in this contact, more than 0.2 mm up) is pressed
    # deeper so that (17) brings it down at least this fast; 0: contact_press alone, whose exponential
    # approach takes ~0.4 s from 4 mm up (Talos's closing step of the long-step)
    landing_speed: float = 0.0
    # move blocking: the C accelerations in groups of these sizes (sum C), each group held over its nodes; a
    # group's inner nodes keep their costs and inequalities, and (17) only at its last node. (): none
    blocking: tuple = ()
    joint_limits: bool = True
    track: str = "feasibility"  # or "zmp": the ZMP tracks the moving-box center instead
    # how the tasks' motion over the horizon is predicted: "paper", the double integrator (8) in task space from
    # the measured state, whose free response drifts centimetres from the auxiliary trajectory it is linearized
    # about at the horizon's far nodes (docs/walking-region.md); "anchored", the same sensitivities (8) about
    # the auxiliary trajectory's exact task values at the nodes, so the prediction is exact at the linearization
    # point (jismpc.control.anchoring)
    prediction: str = "paper"
    # the ZMP rows (11): "constant", the paper's (10) at the CoM height target; "varying": with the CoM's
    # vertical motion, to first order about the auxiliary trajectory (jismpc.control.zmp_height). The feasibility
    # region and (15) stay the paper's
    zmp_height: str = "constant"
    # heel-off for long strides (jismpc.control.heel_off; a HeelOff or a dict of its fields): the rear sole turns
    # about its toe edge. None: flat soles, the paper's (17)
    heel_off: HeelOff | None = None
    # stance-foot damping (jismpc.control.foot_damping): (kp 1/s^2, kd 1/s) with which the ankles turn a landed sole
    # that rolled onto an edge back flat, added to the joint accelerations after the QP. None: off (the paper's)
    foot_damping: tuple | None = None
    # an adapter of jismpc.control.solvers ("daqp", "proxqp", "osqp", "piqp") on the paper's condensed QP. DAQP,
    # the default, is exact, hot-started from the previous active set, and reports an infeasible QP in
    # milliseconds (docs/solvers.md)
    qp_solver: str = "daqp"
    # the adapter's settings over its defaults, by the names of its settings dataclass (e.g. DAQPSettings:
    # {"eliminate_equalities": False}); an unknown name is an error that lists the valid ones
    qp_settings: dict = field(default_factory=dict)
    # ms per step() (0: none). The solver gets what is left of it as its time limit (OSQP, DAQP) or iteration
    # cap (ProxQP, PIQP); a solve that fails, is stopped, or has no time left gives way to the previous plan
    # shifted by one control step (JISMPC.fallbacks), a step longer than this is counted (JISMPC.deadline_misses).
    # The first step (the solver's setup) has none. Default: $JISMPC_DEADLINE_MS if set (the tests set 0: they
    # check math, and a shared machine's load would change their answers), else 8
    deadline_ms: float = field(default_factory=lambda: float(os.environ.get("JISMPC_DEADLINE_MS", "8")))

    @classmethod
    def for_robot(cls, robot, **overrides) -> MPCParams:
        """The controller's parameters for ``robot``: its preset's ``mpc`` weights (``robot.preset.mpc``)
        with ``overrides`` (MPCParams fields) on top. ``MPCParams()`` alone is the paper's weights."""
        return cls.for_preset(robot.preset, **overrides)

    @classmethod
    def for_preset(cls, preset, **overrides) -> MPCParams:
        """:meth:`for_robot` from the robot's preset (jismpc.model.robot.RobotPreset), without loading its model."""
        checks.fields_of(f"RobotPreset {preset.name}: mpc", preset.mpc, cls)
        checks.fields_of("MPCParams overrides", overrides, cls)
        return cls(**{**preset.mpc, **overrides})

    def __post_init__(self):
        for name in ("delta", "control_dt", "w_f", "w_acc", "w_torso", "w_feet", "w_com_height"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"{name}: expected a positive number, got {value!r}")
        checks.horizon(self.C, self.H, self.delta, self.control_dt)
        if not (np.isfinite(self.contact_press) and 0.0 <= self.contact_press <= 0.005):
            raise ConfigError(f"contact_press: expected a depth in [0, 0.005] m, got {self.contact_press!r}")
        if not (np.isfinite(self.landing_speed) and 0.0 <= self.landing_speed <= 0.1):
            raise ConfigError(f"landing_speed: expected a speed in [0, 0.1] m/s, got {self.landing_speed!r}")
        if not (np.isfinite(self.w_feet_vel) and self.w_feet_vel >= 0):
            raise ConfigError(f"w_feet_vel: expected a nonnegative number, got {self.w_feet_vel!r}")
        if not isinstance(self.joint_weights, dict) or not all(
            isinstance(w, (int, float)) and np.isfinite(w) and w >= 0 for w in self.joint_weights.values()
        ):
            raise ConfigError(
                f"joint_weights: expected a dict of joint names to weights >= 0, got {self.joint_weights!r}"
            )
        if len(self.w_l) != 3 or min(self.w_l) < 0:
            raise ConfigError(f"w_l: expected three nonnegative weights, got {self.w_l!r}")
        if self.prediction not in PREDICTIONS:
            raise ConfigError(f"prediction: expected one of {list(PREDICTIONS)}, got {self.prediction!r}")
        if self.track not in ("feasibility", "zmp"):
            raise ConfigError(f"track: expected 'feasibility' or 'zmp', got {self.track!r}")
        if self.zmp_height not in ZMP_HEIGHTS:
            raise ConfigError(f"zmp_height: expected one of {list(ZMP_HEIGHTS)}, got {self.zmp_height!r}")
        check_name(self.qp_solver)
        make_settings(self.qp_solver, self.qp_settings)
        try:
            groups = tuple(self.blocking)
        except TypeError:
            groups = None
        if (
            groups is None
            or not all(isinstance(b, numbers.Integral) and not isinstance(b, bool) and b > 0 for b in groups)
            or (groups and sum(groups) != self.C)
        ):
            raise ConfigError(
                f"blocking: expected positive whole group sizes summing to C={self.C} (or ()), got {self.blocking!r}"
            )
        object.__setattr__(self, "blocking", tuple(int(b) for b in groups))
        if not (np.isfinite(self.deadline_ms) and self.deadline_ms >= 0):
            raise ConfigError(f"deadline_ms: expected a time >= 0 ms (0: none), got {self.deadline_ms!r}")
        object.__setattr__(self, "heel_off", HeelOff.of(self.heel_off))
        object.__setattr__(self, "foot_damping", check_gains(self.foot_damping))


@dataclass
class MPCOutput:
    """What one iteration returns: the command and a readable account of how it was found."""

    joint_acc: np.ndarray  # (nj,) u^{*,k}, to apply now
    nu_dot: np.ndarray  # (nv,) first optimal generalized acceleration (base + joints)
    status: str  # OSQP status, or "fallback:<status>" when the previous plan was reused
    ok: bool
    iterations: int
    feasibility_margin: float  # m, distance of f^k to the border of F^k over a (CoM units; < 0 outside)
    f: np.ndarray  # (2,) f^k
    f_min: np.ndarray
    f_max: np.ndarray
    zmp_pred: np.ndarray  # (2,) predicted ZMP at k
    zmp_box: tuple[np.ndarray, np.ndarray]  # (lo, hi) at k: world-aligned, the region (18)'s
    timings_ms: dict[str, float]  # linearize (Pinocchio), assemble (condensing kernels), solve, other (glue)
    task_errors: dict[str, float]
    active: dict[str, int]
    qp: QP | None = None
    # (10)'s box at k, turned with the feet: (yaw psi, lo, hi) of R(psi)^T x_z (FootstepPlan.zmp_box_turned)
    zmp_box_turned: tuple[float, np.ndarray, np.ndarray] | None = None
    l: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))  # centroidal angular momentum now
    w: np.ndarray | None = None  # (C, nv) the whole optimal sequence (or the fallback plan)
    polished: bool = False  # an exact active-set solution (an active-set solver's, or OSQP's polishing)

    def summary(self) -> str:
        """A status dump a person can read."""
        lines = [f"QP {self.status} in {self.iterations} it ({'ok' if self.ok else 'FAILED'})"]
        lines.append(
            f"feasibility margin {self.feasibility_margin * 100:+.2f} cm (CoM units)  f = {np.round(self.f, 4)}"
        )
        lines.append(
            f"ZMP pred ({self.zmp_pred[0]:+.3f}, {self.zmp_pred[1]:+.3f}) m in box "
            f"[{self.zmp_box[0][0]:+.3f}, {self.zmp_box[1][0]:+.3f}] x [{self.zmp_box[0][1]:+.3f}, {self.zmp_box[1][1]:+.3f}]"
        )
        lines += [f"  {k:<22s} {v:.4g}" for k, v in self.task_errors.items()]
        lines.append("  active: " + ", ".join(f"{k} {v}" for k, v in self.active.items()))
        lines.append("  timings: " + ", ".join(f"{k} {v:.2f} ms" for k, v in self.timings_ms.items()))
        return "\n".join(lines)


def joint_weights(robot, overrides: dict) -> np.ndarray:
    """W_qj per actuated joint: the robot preset's, with ``overrides`` (MPCParams.joint_weights) by name."""
    unknown = sorted(set(overrides) - set(robot.joint_names))
    if unknown:
        raise ConfigError(f"joint_weights: unknown joint(s) {unknown}; valid: {list(robot.joint_names)}")
    w = np.asarray(robot.joint_regulation_weights, dtype=float).copy()
    for name, weight in overrides.items():
        w[robot.joint_index(name)] = weight
    return w
