"""JIS-MPC (paper Sect. III-VI): one condensed QP over generalized accelerations per control step.

Decision variables ``w = (nu_dot^k, ..., nu_dot^{k+C-1})``. Every task is predicted with the
double integrator (7)-(8) linearized along the auxiliary trajectory (the previous solution,
shifted by one control period and re-integrated from the measured state), and condensed by
the C++ core. The controller never touches a simulator: state in, joint accelerations out.

    mpc = JISMPC(robot, plan)
    out = mpc.step(t, q, v)            # out.joint_acc -> the robot's acceleration-controlled joints
"""

from __future__ import annotations

import numbers
import os
import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from . import anchoring, checks, torso
from .errors import ConfigError
from .feasibility import CentroidalFeasibility, kernels
from .heel_off import HeelOff, edge_linearization, long_strides, pivot_offset, planned_pitch, slide_boxes, strike_pitch
from .lifted import LiftedQP, LiftedSpec, support_mask
from .plan import FootstepPlan
from .qp import QP, OSQPSettings, QPSolution, SparseOSQPSolver, SparseQP
from .reference import angular_momentum_zmp_gains
from .solvers import SOLVERS, check_name, make_solver
from .velocity import VelocityControl
from .zmp_height import ZMP_HEIGHTS, constant_height_terms, varying_height_terms

FEET = ("left", "right")
_LANDED = 2e-4  # m, a sole planned in contact this low has landed, for landing_speed
QP_SOLVERS = tuple(SOLVERS)  # jismpc.solvers' adapters
FORMULATIONS = ("condensed", "sparse")
PREDICTIONS = ("paper", "anchored")


@dataclass(frozen=True)
class MPCParams:
    """Horizon, weights (paper Sect. VII) and options; validated on construction."""

    delta: float = 0.1  # s, prediction step
    C: int = 10  # control horizon steps (T_C = 1 s)
    H: int = 20  # preview steps of the anticipative tail (T_H = 2 s)
    control_dt: float = 0.01  # s, how often step() is called (for shifting the solution)
    w_acc: float = 1e-4  # W_nu_dot
    # on nu_dot minus the shifted previous plan the horizon is linearized about (0: the paper's cost): a
    # trust region that keeps each QP near its linearization point (without it G1 diverges in a
    # kinematic rollout at the first 0.6 m stride)
    w_trust: float = 0.0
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
    # 1/s, feedback of the sole's x, y, yaw error to its touchdown pose in (17); 0: the paper's (17). On the
    # ground a foot cannot follow that feedback (friction holds it), so the base accelerates otherwise than
    # planned and the ZMP with it: with 10, a sole anchored 5 mm off put the measured ZMP 4 cm from the
    # planned one on HRP-4's short-step gait in DART, and G1's short-step fell in its first steps
    anchor_gain: float = 0.0
    # m, the height (17) feeds back is measured to this depth below the ground: a sole planned in contact
    # reaches the ground in finite time (at contact_gain * contact_press) instead of approaching it
    # exponentially and hovering, unloaded, a fraction of a millimetre above it
    contact_press: float = 1e-4
    # m/s, a landing sole (planned in contact, not yet down in this contact, more than 0.2 mm up) is pressed
    # deeper so that (17) brings it down at least this fast; 0: contact_press alone, whose exponential
    # approach takes ~0.4 s from 4 mm up (Talos's closing step of the long-step)
    landing_speed: float = 0.0
    # m, with anchor_gain > 0: a sole planned in contact is anchored where it is once it is this low; until
    # then it is re-anchored at every iteration, so a late touchdown is not pulled back to where the sole
    # was, still in the air, at the planned contact time
    anchor_height: float = 2e-3
    # s, the swing reference ends this long before its contact starts (FootstepPlan.foot_references'
    # lead; 0: the paper's swing). Tracked at delta-spaced nodes the descent lags and the sole lands
    # 0.1-0.2 s late (G1); a lead of 0.1 lands it sooner but, in DART, G1's short-step gait falls with it
    touchdown_lead: float = 0.0
    # move blocking: the C accelerations in groups of these sizes (sum C), each group held over its nodes; a
    # group's inner nodes keep their costs and inequalities, and (17) only at its last node. (): none
    blocking: tuple = ()
    joint_limits: bool = True
    # which feet (17) holds still: "both" feet in contact, or "support": one support foot per node (the
    # paper's wording; in double support the foot that was already down, the landing foot then held by its
    # task only), which walks HRP-4 but makes G1 fall in the first steps (DART, measured)
    contact_feet: str = "both"
    track: str = "feasibility"  # or "zmp": the ZMP tracks the moving-box center instead
    # how the tasks' motion over the horizon is predicted: "paper", the double integrator (8) in task space from
    # the measured state, whose free response drifts centimetres from the auxiliary trajectory it is linearized
    # about at the horizon's far nodes (docs/walking-region.md); "anchored", the same sensitivities (8) about
    # the auxiliary trajectory's exact task values at the nodes, so the prediction is exact at the linearization
    # point (jismpc.anchoring)
    prediction: str = "paper"
    # the ZMP rows (11): "constant", the paper's (10) at the CoM height target; "varying": with the CoM's
    # vertical motion, to first order about the auxiliary trajectory (jismpc.zmp_height). The feasibility
    # region and (15) stay the paper's
    zmp_height: str = "constant"
    # heel-off for long strides (jismpc.heel_off; a HeelOff or a dict of its fields): the rear sole turns
    # about its toe edge. None: flat soles, the paper's (17). Condensed formulation only
    heel_off: HeelOff | None = None
    backend: str = "core"  # "core" (C++) or "numpy" (reference twin)
    # an adapter of jismpc.solvers: "osqp", "daqp", "proxqp", "piqp". OSQP ("auto": on the lifted form) is the
    # one that walks every gait tested; DAQP and ProxQP are faster on the condensed QP, which G1's short-step
    # falls with in DART (docs/solvers.md)
    qp_solver: str = "osqp"
    # "sparse": the lifted twin of the paper's condensed QP (jismpc.lifted; OSQP only, its answer polished),
    # "condensed": the paper's QP itself; "auto": sparse for OSQP, condensed for the others (docs/solvers.md)
    formulation: str = "auto"
    osqp: OSQPSettings = field(default_factory=OSQPSettings)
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
        return cls(**{**robot.preset.mpc, **overrides})

    def __post_init__(self):
        for name in ("delta", "control_dt", "w_f", "w_acc", "w_torso", "w_feet", "w_com_height"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"{name}: expected a positive number, got {value!r}")
        checks.horizon(self.C, self.H, self.delta, self.control_dt)
        if not (np.isfinite(self.touchdown_lead) and 0.0 <= self.touchdown_lead < 1.0):
            raise ConfigError(f"touchdown_lead: expected a time in [0, 1) s, got {self.touchdown_lead!r}")
        if not (np.isfinite(self.contact_press) and 0.0 <= self.contact_press <= 0.005):
            raise ConfigError(f"contact_press: expected a depth in [0, 0.005] m, got {self.contact_press!r}")
        if not (np.isfinite(self.landing_speed) and 0.0 <= self.landing_speed <= 0.1):
            raise ConfigError(f"landing_speed: expected a speed in [0, 0.1] m/s, got {self.landing_speed!r}")
        if not (np.isfinite(self.anchor_height) and self.anchor_height >= 0.0):
            raise ConfigError(f"anchor_height: expected a height >= 0 m, got {self.anchor_height!r}")
        if not (np.isfinite(self.w_trust) and self.w_trust >= 0):
            raise ConfigError(f"w_trust: expected a nonnegative number, got {self.w_trust!r}")
        if not (np.isfinite(self.w_feet_vel) and self.w_feet_vel >= 0):
            raise ConfigError(f"w_feet_vel: expected a nonnegative number, got {self.w_feet_vel!r}")
        if not isinstance(self.joint_weights, dict) or not all(
                isinstance(w, (int, float)) and np.isfinite(w) and w >= 0 for w in self.joint_weights.values()):
            raise ConfigError(f"joint_weights: expected a dict of joint names to weights >= 0, got {self.joint_weights!r}")
        if len(self.w_l) != 3 or min(self.w_l) < 0:
            raise ConfigError(f"w_l: expected three nonnegative weights, got {self.w_l!r}")
        if self.contact_feet not in ("support", "both"):
            raise ConfigError(f"contact_feet: expected 'support' or 'both', got {self.contact_feet!r}")
        if self.prediction not in PREDICTIONS:
            raise ConfigError(f"prediction: expected one of {list(PREDICTIONS)}, got {self.prediction!r}")
        if self.track not in ("feasibility", "zmp"):
            raise ConfigError(f"track: expected 'feasibility' or 'zmp', got {self.track!r}")
        if self.zmp_height not in ZMP_HEIGHTS:
            raise ConfigError(f"zmp_height: expected one of {list(ZMP_HEIGHTS)}, got {self.zmp_height!r}")
        if self.backend not in ("core", "numpy"):
            raise ConfigError(f"backend: expected 'core' or 'numpy', got {self.backend!r}")
        check_name(self.qp_solver)
        try:
            groups = tuple(self.blocking)
        except TypeError:
            groups = None
        if groups is None or not all(isinstance(b, numbers.Integral) and not isinstance(b, bool) and b > 0
                                     for b in groups) or (groups and sum(groups) != self.C):
            raise ConfigError(f"blocking: expected positive whole group sizes summing to C={self.C} (or ()), "
                              f"got {self.blocking!r}")
        object.__setattr__(self, "blocking", tuple(int(b) for b in groups))
        if not (np.isfinite(self.deadline_ms) and self.deadline_ms >= 0):
            raise ConfigError(f"deadline_ms: expected a time >= 0 ms (0: none), got {self.deadline_ms!r}")
        object.__setattr__(self, "heel_off", HeelOff.of(self.heel_off))
        if self.formulation == "auto":
            sparse = (self.qp_solver == "osqp" and self.heel_off is None and self.prediction == "paper"
                      and not self.blocking)
            object.__setattr__(self, "formulation", "sparse" if sparse else "condensed")
        if self.formulation not in FORMULATIONS:
            raise ConfigError(f"formulation: expected one of {list(FORMULATIONS)}, got {self.formulation!r}")
        if self.formulation == "sparse" and self.qp_solver != "osqp":
            raise ConfigError(f"formulation: 'sparse' is solved by OSQP only; qp_solver {self.qp_solver!r} "
                              "needs formulation='condensed'")
        if self.formulation == "sparse" and self.prediction != "paper":
            raise ConfigError("formulation: prediction='anchored' is written in the condensed QP only; use "
                              "formulation='condensed' (or 'auto')")
        if self.formulation == "sparse" and self.blocking:
            raise ConfigError("formulation: blocking groups the condensed QP's accelerations; use "
                              "formulation='condensed' (or 'auto')")
        if self.formulation == "sparse" and self.heel_off is not None:
            raise ConfigError("formulation: heel_off has pivot rows in the condensed QP only; use "
                              "formulation='condensed' (or 'auto')")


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
    zmp_box: tuple[np.ndarray, np.ndarray]  # (lo, hi) at k
    timings_ms: dict[str, float]  # linearize (Pinocchio), assemble (condensing kernels), solve, other (glue)
    task_errors: dict[str, float]
    active: dict[str, int]
    qp: QP | None = None
    l: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))  # centroidal angular momentum now
    w: np.ndarray | None = None  # (C, nv) the whole optimal sequence (or the fallback plan)
    polished: bool = False  # the exact active-set solution (OSQP's polishing or the core's refinement)
    refined_by: str = ""  # "core" (jismpc.qp.ActiveSetRefinement), "osqp" (its polishing) or ""
    sparse_qp: SparseQP | None = None  # with formulation="sparse" and keep_qp: the lifted QP OSQP solved

    def summary(self) -> str:
        """A status dump a person can read."""
        lines = [f"QP {self.status} in {self.iterations} it ({'ok' if self.ok else 'FAILED'})"]
        lines.append(f"feasibility margin {self.feasibility_margin * 100:+.2f} cm (CoM units)  f = {np.round(self.f, 4)}")
        lines.append(
            f"ZMP pred ({self.zmp_pred[0]:+.3f}, {self.zmp_pred[1]:+.3f}) m in box "
            f"[{self.zmp_box[0][0]:+.3f}, {self.zmp_box[1][0]:+.3f}] x [{self.zmp_box[0][1]:+.3f}, {self.zmp_box[1][1]:+.3f}]"
        )
        lines += [f"  {k:<22s} {v:.4g}" for k, v in self.task_errors.items()]
        lines.append("  active: " + ", ".join(f"{k} {v}" for k, v in self.active.items()))
        lines.append("  timings: " + ", ".join(f"{k} {v:.2f} ms" for k, v in self.timings_ms.items()))
        return "\n".join(lines)


class _TimedKernels:
    """The condensing kernels (C++ core or NumPy twin), with the time spent in them accumulated."""

    def __init__(self, module):
        self._module, self.seconds = module, 0.0

    def __getattr__(self, name):
        return self._timed(getattr(self._module, name))

    def _timed(self, fn):
        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - t0

        return timed

    def bind(self, name: str, *args, **kwargs):
        """A kernel bound once to fixed buffers (``module.<name>(...)``), each of its calls timed."""
        return self._timed(getattr(self._module, name)(*args, **kwargs))


def _held(mask: np.ndarray) -> np.ndarray:
    """A foot in contact (or support) now stays held down until node k+1 (``mask`` at k..k+C): the nodes
    are delta apart, so a contact ending before k+1 would otherwise free the foot up to delta early."""
    mask[1] |= mask[0]
    return mask


def _without(W: np.ndarray, nodes: list[int]) -> np.ndarray:
    """Task weights ``W`` (C, rows) with the rows of ``nodes`` zeroed (a copy if any)."""
    if not nodes:
        return W
    W = W.copy()
    W[nodes] = 0.0
    return W


def _strike_reference(theta: np.ndarray, rate: np.ndarray, hard: np.ndarray, half_sole: float,
                      pos: np.ndarray, vel: np.ndarray) -> None:
    """The swing's pose errors ``pos``, ``vel`` (C, 6) against a reference that ends toe-up on its heel edge
    (heel-strike): pitched by ``theta`` (rate ``rate``, per node) about the heel edge, which stays on the
    nominal path; nothing where the sole is held down (``hard``)."""
    theta, rate = np.where(hard, 0.0, theta), np.where(hard, 0.0, rate)
    (dx, dz), (dx_dot, dz_dot) = pivot_offset(theta, rate, half_sole)
    pos[:, 0] -= dx
    pos[:, 2] -= dz
    pos[:, 4] -= theta
    vel[:, 0] -= dx_dot
    vel[:, 2] -= dz_dot
    vel[:, 4] -= rate


def _sole_pose(lin, tag: str, yaw: float) -> np.ndarray:
    """6-D sole task r of (8) now: its position, and its orientation error to a flat sole at ``yaw``."""
    pos, R = getattr(lin, f"{tag}_pos")[0], getattr(lin, f"{tag}_rot")[0]
    return np.concatenate([pos, pin.log3(R @ pin.rpy.rpyToMatrix(0.0, 0.0, yaw).T)])


def _pose_error(lin, tag: str, target: np.ndarray, depth: float = 0.0) -> np.ndarray:
    """6-D sole error to a flat footprint at ``target = (x, y, yaw)``, ``depth`` below the ground z = 0."""
    error = _sole_pose(lin, tag, target[2])
    error[:3] -= (target[0], target[1], -depth)
    return error


def _pose_errors(lin, tag: str, targets: np.ndarray, depth: float = 0.0) -> np.ndarray:
    """:func:`_pose_error` for each row of ``targets`` (C, 3), computed once per run of equal targets."""
    out, last = np.empty((len(targets), 6)), None
    for i, target in enumerate(targets.tolist()):
        if target != last:
            error, last = _pose_error(lin, tag, np.array(target), depth), target
        out[i] = error
    return out


def joint_weights(robot, overrides: dict) -> np.ndarray:
    """W_qj per actuated joint: the robot preset's, with ``overrides`` (MPCParams.joint_weights) by name."""
    unknown = sorted(set(overrides) - set(robot.joint_names))
    if unknown:
        raise ConfigError(f"joint_weights: unknown joint(s) {unknown}; valid: {list(robot.joint_names)}")
    w = np.asarray(robot.joint_regulation_weights, dtype=float).copy()
    for name, weight in overrides.items():
        w[robot.joint_index(name)] = weight
    return w


class JISMPC(VelocityControl):
    """Joint-Level IS-MPC for a :class:`~jismpc.robot.Robot` walking a :class:`~jismpc.plan.FootstepPlan`."""

    def __init__(self, robot, plan, params: MPCParams | None = None, com_height: float | None = None):
        from .robot import Robot  # lazy: robot.py's presets import MPCParams

        if isinstance(robot, Robot) and params is None:  # the robot preset's weights, not the paper's
            params = MPCParams.for_robot(robot)
        for name, value, kind in (("robot", robot, Robot), ("plan", plan, FootstepPlan), ("params", params, MPCParams)):
            if not isinstance(value, kind):
                raise ConfigError(f"{name}: expected a {kind.__name__}, got {type(value).__name__}")
        self.robot, self.plan, self.params = robot, plan, params
        self.z_c = float(com_height if com_height is not None else robot.com_height)
        if not (np.isfinite(self.z_c) and 0.1 < self.z_c < 3.0):
            raise ConfigError(f"com_height: expected a height in (0.1, 3) m, got {com_height!r}")
        p = params
        self.k = _TimedKernels(kernels(p.backend))
        self.nv, self.nj = robot.nv, robot.nj
        self.n = p.C * self.nv
        self.feas = CentroidalFeasibility(p.C, p.H, p.delta, self.z_c, backend=p.backend)
        self.eta = self.feas.eta
        self.Psi, self.Psi_v = self.k.prediction_matrices(p.C, p.delta)
        self.K_f = np.asfortranarray(self.feas.a * self.Psi + self.feas.b * self.Psi_v)
        gains = np.array([params.anchor_gain, params.anchor_gain, params.contact_gain,
                          params.contact_gain, params.contact_gain, params.anchor_gain])
        self._contact_gains = np.tile(gains, params.C)
        self.g_lx, self.g_ly = angular_momentum_zmp_gains(robot.mass)
        self._constant_terms = constant_height_terms(p.C, self.eta, (self.g_ly, self.g_lx))
        self._M_lower = self.feas.M + np.eye(p.C) / self.eta**2  # M's strictly lower part: x_c^i from the accelerations
        self.q_ref = robot.q0[7:].copy()
        self._data_Ig = robot.model.createData()  # jismpc.torso.momentum_references' ccrba
        self.R_torso_ref = robot.linearize(robot.q0[None], np.zeros((1, self.nv))).torso_rot[0].copy()  # R_0, standing
        wq = p.w_joints * joint_weights(robot, p.joint_weights)
        self._reg = np.flatnonzero(wq > 0)  # regulated joints
        self._S = np.zeros((self.nj, self.nv))
        self._S[:, 6:] = np.eye(self.nj)
        self._W = {
            "torso": np.full((p.C, 3), float(p.w_torso)),
            "foot": np.full((p.C, 6), float(p.w_feet)),
            "foot_vel": np.full((p.C, 6), float(p.w_feet_vel)),
            "com_z": np.full((p.C, 1), float(p.w_com_height)),
            "joints": np.tile(wq[self._reg], (p.C, 1)),
            "joint_vel": np.tile(p.w_qdot_ratio * wq[self._reg], (p.C, 1)),
            "l": np.tile(np.asarray(p.w_l, dtype=float), (p.C, 1)),
            "f": np.full((p.C, 2), float(p.w_f)),
        }
        self._layout()
        self._blocking()
        self._lifted: LiftedQP | None = None
        if p.formulation == "sparse":
            self._setup_lifted()
            self._solver = SparseOSQPSolver(self._lifted.P_matrix, self._lifted.A, p.osqp)
        else:
            # blocked: a row touches a group where it touches one of its nodes
            mask = self._A_mask if self._N is None else self._group_columns(self._A_mask) > 0
            self._solver = make_solver(p.qp_solver, **({"A_mask": mask} if p.qp_solver == "osqp" else {}))
        self._w = np.zeros((p.C, self.nv))  # previous solution; zero acceleration as the first guess
        self._y: np.ndarray | None = None
        self._nodes = None  # prediction="anchored": the auxiliary trajectory at k+1..k+C (anchoring.split)
        self._last: tuple | None = None  # (t, q, v, lin, com_xy, com_vel_xy, targets) of the last step
        self._last_qp: QP | None = None  # its condensed QP, once built
        self.failures = 0
        self.deadline_misses = 0  # steps longer than deadline_ms
        self.fallbacks = 0  # steps that returned the shifted previous plan (a failed, stopped or skipped solve)
        self.fallback_violation = 0.0  # the last fallback plan's worst violation of its iteration's QP rows
        self._anchors: dict[str, np.ndarray | None] = {foot: None for foot in FEET}
        self._down: dict[str, bool] = {foot: False for foot in FEET}  # the anchored sole was down
        self._landed: dict[str, bool] = {"lf": False, "rf": False}  # the sole touched in its current contact
        self.iterations = 0
        self._plan_changed()  # heel-off's strides
        self.pivot_nodes = 0  # (17) rows held at a toe edge so far (heel_off)

    def _plan_changed(self) -> None:
        """What is computed from the plan's footsteps (at construction, and after a re-plan: set_velocity)."""
        heel_off = self.params.heel_off
        self._strides = long_strides(self.plan, heel_off) if heel_off is not None else ()

    # ------------------------------------------------------------------ layout
    def _layout(self) -> None:
        """Constraint rows: stability (2, eq), ZMP (2C), contact (6C per foot, eq), joint limits (C nj)."""
        C, nv, nj = self.params.C, self.nv, self.nj
        sizes = [("stability", 2), ("zmp", 2 * C), ("contact_left", 6 * C), ("contact_right", 6 * C)]
        if self.params.joint_limits:
            sizes.append(("joint_limits", C * nj))
        starts = np.cumsum([0] + [s for _, s in sizes])
        self._blocks = {name: (int(starts[i]), int(starts[i + 1])) for i, (name, _) in enumerate(sizes)}
        self.m = int(starts[-1])
        mask = np.zeros((self.m, self.n), dtype=bool)
        lower = np.kron(np.tril(np.ones((C, C), dtype=bool)), np.ones((1, nv), dtype=bool))  # (C, C nv)
        a, b = self._blocks["stability"]
        mask[a:b] = True
        a, b = self._blocks["zmp"]
        mask[a:b] = np.vstack([lower, lower])
        for foot in FEET:
            a, b = self._blocks[f"contact_{foot}"]
            mask[a:b] = np.repeat(lower, 6, axis=0)
        if self.params.joint_limits:
            a, b = self._blocks["joint_limits"]
            self._P_q = np.kron(self.Psi, self._S)  # (C nj, C nv), constant
            mask[a:b] = self._P_q != 0
        self._A_mask = mask

    def _blocking(self) -> None:
        """Move blocking: ``w = B w_b``, ``B = N kron I_nv`` with ``N`` (C, groups) summing a group's nodes."""
        groups = self.params.blocking
        self._N, self._inner, self._first = None, np.zeros(0, dtype=int), np.zeros(0, dtype=int)
        if not groups:
            return
        starts = np.cumsum((0,) + groups)
        self._N = np.zeros((self.params.C, len(groups)))
        for b, (a, e) in enumerate(zip(starts[:-1], starts[1:])):
            self._N[a:e, b] = 1.0
        self._first = starts[:-1]
        self._inner = np.array([i for a, e in zip(starts[:-1], starts[1:]) for i in range(a, e - 1)], dtype=int)

    def _blocked(self, qp: QP) -> QP:
        """The QP over the blocked accelerations, ``B^T H B``, ``B^T g``, ``A B``, with (17) freed at the groups'
        inner nodes: a group's acceleration is held over its nodes, so its sole can be held still at one of them."""
        C, nv, N = self.params.C, self.nv, self._N
        nb = N.shape[1]
        Hn = np.tensordot(N, qp.H.reshape(C, nv, C, nv), axes=(0, 0))  # (nb, nv, C, nv)
        H = np.tensordot(Hn, N, axes=(2, 0)).transpose(0, 1, 3, 2).reshape(nb * nv, nb * nv)
        g = (N.T @ qp.g.reshape(C, nv)).reshape(-1)
        A = self._group_columns(qp.A)
        lo, hi = qp.lo.copy(), qp.hi.copy()
        for foot in FEET:
            a, _ = self._blocks[f"contact_{foot}"]
            rows = (a + 6 * self._inner[:, None] + np.arange(6)).reshape(-1)
            lo[rows], hi[rows] = -np.inf, np.inf
        return QP(H, g, A, lo, hi, qp.row_names, qp.blocks)

    def _group_columns(self, A: np.ndarray) -> np.ndarray:
        """``A B`` (m, groups nv) of rows ``A`` (m, C nv): each group's columns the sum of its nodes'."""
        m, C, nv = A.shape[0], self.params.C, self.nv
        return np.tensordot(A.reshape(m, C, nv), self._N, axes=(1, 0)).transpose(0, 2, 1).reshape(m, -1)

    def blocked_qp(self) -> QP | None:
        """The last iteration's QP as solved with ``blocking`` (over the groups' accelerations), else None."""
        return None if self._N is None or self._last_qp is None else self._blocked(self._last_qp)

    # ------------------------------------------------------------------ auxiliary trajectory
    def _auxiliary(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Shift the previous solution by one control period and integrate it from the measured state: the
        samples k..k+C-1 the accelerations act at, and k+C with ``prediction="anchored"``."""
        p = self.params
        s = p.control_dt / p.delta
        w = self._w
        w_shift = (1.0 - s) * w + s * np.vstack([w[1:], w[-1:]])
        samples = p.C + (p.prediction == "anchored")  # anchored: the nodes k+1..k+C too
        qs = np.empty((samples, self.robot.nq))
        vs = np.empty((samples, self.nv))
        qs[0], vs[0] = q, v
        model, dt2 = self.robot.model, p.delta**2 / 2
        for i in range(samples - 1):  # Robot.integrate without its input checks (q, v were checked in step)
            qs[i + 1] = pin.integrate(model, qs[i], vs[i] * p.delta + w_shift[i] * dt2)
            vs[i + 1] = vs[i] + w_shift[i] * p.delta
        return qs, vs, w_shift

    # ------------------------------------------------------------------ assembly
    def _targets(self, t: float) -> dict:
        """Plan samples over the horizon: feet references and contacts at k+1..k+C, boxes at k..k+C+H, the torso's
        reference R_ref,i (jismpc.torso) at k..k+C, its turns from k and the heading's rate at k+1..k+C."""
        p = self.params
        times = t + p.delta * np.arange(p.C + p.H + 1)  # k..k+C+H
        nodes = times[: p.C + 1]  # k..k+C
        feet, contact = {}, {}
        for foot in FEET:
            pos, vel, _, yaw = self.plan.foot_references(foot, nodes, p.touchdown_lead)
            feet[foot] = dict(now=pos[0], pos=pos[1:], vel=vel[1:], yaw=yaw)  # yaw: at k..k+C
            contact[foot] = _held(self.plan.contacts(foot, nodes))
        hard = contact if p.contact_feet == "both" else {foot: _held(self.plan.supports(foot, nodes)) for foot in FEET}
        z_ref = self.plan.zmp_reference(times)
        lo, hi = self.plan.zmp_box(times)  # the moving box, shrunk where a turned sole needs it (jismpc.sole_box)
        if p.heel_off is not None:
            slide_boxes(self._strides, p.heel_off, times, lo, hi, z_ref, self.plan.box_size[0], self.robot.sole_length / 2)
        heading = self.plan.heading_at(nodes)
        torso_ref = dict(R=torso.references(self.R_torso_ref, heading), turn=torso.turns(heading),
                         rate=torso.heading_rates(self.plan.heading_at, nodes[1:]))
        return dict(feet=feet, contact=contact, hard=hard, lo=lo, hi=hi, z_ref=z_ref, torso=torso_ref)

    def _lsq(self, H, g, K, J, d, e0, W) -> None:
        self.k.accumulate_lsq(K, np.ascontiguousarray(J), np.ascontiguousarray(d), np.ascontiguousarray(e0), W, H, g)

    def _assemble(self, t, q, v, lin, com_xy, com_vel_xy, tg) -> tuple[QP, dict]:
        p, C, nv = self.params, self.params.C, self.nv
        k = self.k
        H = np.zeros((self.n, self.n))
        g = np.zeros(self.n)
        # -- kinematic tasks r (8): torso orientation, feet pose, CoM height, joints
        R_ref = tg["torso"]["R"]
        e_t = pin.log3(lin.torso_rot[0] @ R_ref[0].T)
        anchor, w_bar = self._nodes, self._w_shift
        pos, vel = k.free_evolution(e_t, lin.J_torso[0] @ v, C, p.delta)
        if anchor is not None:
            pos += anchoring.defect(self.Psi, lin.J_torso, lin.d_torso, w_bar, pos,
                                    anchoring.orientation_errors(anchor.torso_rot, R_ref[1:]))
        else:
            pos -= tg["torso"]["turn"]
        self._lsq(H, g, self.Psi, lin.J_torso, lin.d_torso, pos, self._W["torso"])
        prints = {foot: self._footprints(foot, lin, tag, tg["feet"][foot], tg["contact"][foot])
                  for foot, tag in zip(FEET, ("lf", "rf"))}
        edges = self._edge_pitches(t) if p.heel_off is not None else None
        pivots = self._pivot_nodes(tg, prints, edges)
        r0 = {}
        for foot, tag in zip(FEET, ("lf", "rf")):
            ref = tg["feet"][foot]
            r0[tag] = _sole_pose(lin, tag, ref["yaw"][0])
            J, d = getattr(lin, f"{tag}_J"), getattr(lin, f"{tag}_d")
            pos, vel = k.free_evolution(r0[tag], J[0] @ v, C, p.delta)
            if anchor is not None:
                self._anchor_sole(anchor, tag, J, d, ref["yaw"][1:], np.zeros((C, 3)), pos, vel)
            pos[:, :3] -= ref["pos"]
            vel[:, :3] -= ref["vel"]
            if p.heel_off is not None and p.heel_off.strike > 0:
                _strike_reference(*edges[foot]["heel"], tg["hard"][foot][1:], self.robot.sole_length / 2, pos, vel)
            held = pivots[foot]["toe"] + pivots[foot]["heel"]
            self._lsq(H, g, self.Psi, J, d, pos, _without(self._W["foot"], held))
            if p.w_feet_vel > 0:
                self._lsq(H, g, self.Psi_v, J, d, vel, _without(self._W["foot_vel"], held))
        z0, zd0 = lin.com[0, 2], lin.com_vel[0, 2]
        pos, _ = k.free_evolution(np.array([z0 - self.z_c]), np.array([zd0]), C, p.delta)
        dz = None
        if anchor is not None:
            dz = anchoring.defect(self.Psi, lin.J_com[:, 2:3], lin.d_com[:, 2:3], w_bar, pos,
                                  anchor.com[:, 2:3] - self.z_c)[:, 0]
            pos += dz[:, None]
        self._lsq(H, g, self.Psi, lin.J_com[:, 2:3], lin.d_com[:, 2:3], pos, self._W["com_z"])
        S = np.broadcast_to(self._S[self._reg], (C, self._reg.size, nv))
        zero = np.zeros((C, self._reg.size))
        pos, vel = k.free_evolution(q[7:][self._reg] - self.q_ref[self._reg], v[6:][self._reg], C, p.delta)
        self._lsq(H, g, self.Psi, S, zero, pos, self._W["joints"])
        self._lsq(H, g, self.Psi_v, S, zero, vel, self._W["joint_vel"])
        # -- angular momentum (9): l^{i+1} = l^i + delta ldot^i, about l_ref,i (the plan's turn; 0 on a straight one)
        l0 = np.tile(lin.l[0], (C, 1))
        if anchor is not None:
            l0 += anchoring.defect(self.Psi_v, lin.A_l, lin.d_l, w_bar, l0, anchor.l)
        l0 -= torso.momentum_references(self.robot.model, self._data_Ig, q, tg["torso"]["rate"])  # l_ref,i
        self._lsq(H, g, self.Psi_v, lin.A_l, lin.d_l, l0, self._W["l"])
        errors = self._task_errors(q, lin, tg, e_t, r0)
        # -- centroidal quantities: CoM x/y state, ZMP rows (11), DCM row (15), feasibility (18)
        Jxy, dxy = lin.J_com[:, :2], lin.d_com[:, :2]
        f_min, f_max, f_now, margin = self._feasibility_now(com_xy, com_vel_xy, tg)
        defects = None  # the CoM's (position, velocity, height) at the nodes
        if anchor is not None:  # measured from the model's CoM, applied from the (filtered) com_xy
            fp, fv = k.free_evolution(lin.com[0, :2], lin.com_vel[0, :2], C, p.delta)
            defects = (anchoring.defect(self.Psi, Jxy, dxy, w_bar, fp, anchor.com[:, :2]),
                       anchoring.defect(self.Psi_v, Jxy, dxy, w_bar, fv, anchor.com_vel[:, :2]), dz)
        P_z, p_z = self._zmp_rows(lin, com_xy, com_vel_xy, defects)
        if p.track == "feasibility":
            pos, vel = k.free_evolution(com_xy, com_vel_xy, C, p.delta)
            if anchor is not None:
                pos, vel = pos + defects[0], vel + defects[1]
            e0 = self.feas.a * pos + self.feas.b * vel - 0.5 * (f_min[1:] + f_max[1:])
            self._lsq(H, g, self.K_f, Jxy, dxy, e0, self._W["f"])
        else:
            center = 0.5 * (tg["lo"][:C] + tg["hi"][:C])
            r = p_z - center.T.reshape(-1)
            H += p.w_f * P_z.T @ P_z
            g += p.w_f * P_z.T @ r
        H[np.diag_indices(self.n)] += p.w_acc + p.w_trust
        g -= p.w_trust * self._w_shift.reshape(-1)
        # -- constraints
        A = np.zeros((self.m, self.n))
        lo = np.full(self.m, -np.inf)
        hi = np.full(self.m, np.inf)
        a, b = self._blocks["stability"]
        A[a:b] = (self.feas.Phi_u[None, :, None] * Jxy.transpose(1, 0, 2)).reshape(2, self.n)
        phi = np.array([k.dcm_free(com_xy[j], com_vel_xy[j], C, p.delta, self.eta) for j in range(2)])
        tail = self.feas.tail_weights @ tg["z_ref"][C : p.H + 1]
        lo[a:b] = hi[a:b] = tail - phi - self.feas.Phi_u @ dxy
        if defects is not None:  # the DCM x_c + xdot_c / eta at k+C
            lo[a:b] -= defects[0][-1] + defects[1][-1] / self.eta
            hi[a:b] = lo[a:b]
        a, b = self._blocks["zmp"]
        A[a:b] = P_z
        lo[a:b] = tg["lo"][:C].T.reshape(-1) - p_z
        hi[a:b] = tg["hi"][:C].T.reshape(-1) - p_z
        for foot, tag in zip(FEET, ("lf", "rf")):
            a, b = self._blocks[f"contact_{foot}"]
            A[a:b], rhs = self._contact_rows(lin, v, tag, prints[foot], anchor)
            on = np.repeat(tg["hard"][foot][1:], 6)
            lo[a:b] = np.where(on, rhs, -np.inf)
            hi[a:b] = np.where(on, rhs, np.inf)
            for edge, nodes in pivots[foot].items():
                if nodes:
                    self._pivot_rows(lin, v, tag, prints[foot], edge, nodes, edges[foot][edge], A[a:b], lo[a:b], hi[a:b])
        if p.joint_limits:
            a, b = self._blocks["joint_limits"]
            A[a:b] = self._P_q
            pos, _ = k.free_evolution(q[7:], v[6:], C, p.delta)
            lo[a:b] = (self.robot.q_min[None, :] - pos).reshape(-1)
            hi[a:b] = (self.robot.q_max[None, :] - pos).reshape(-1)
        names = tuple(self._blocks)
        qp = QP(H, g, A, lo, hi, names, tuple(self._blocks[nm] for nm in names))
        extra = dict(f=f_now, f_min=f_min[0], f_max=f_max[0], margin=margin, P_z=P_z, p_z=p_z, errors=errors)
        return qp, extra

    def _task_errors(self, q, lin, tg, e_t, r0: dict) -> dict[str, float]:
        """Each task's error now, for the status dump (rad, m, kg m^2/s)."""
        errors = {"torso_rad": float(np.linalg.norm(e_t))}
        for foot, tag in zip(FEET, ("lf", "rf")):
            errors[f"{foot}_foot_m"] = float(np.linalg.norm(r0[tag][:3] - tg["feet"][foot]["now"]))
        errors["com_height_m"] = float(lin.com[0, 2] - self.z_c)
        errors["joints_rad"] = float(np.linalg.norm(q[7:][self._reg] - self.q_ref[self._reg]))
        errors["angular_momentum"] = float(np.linalg.norm(lin.l[0]))
        return errors

    def _feasibility_now(self, com_xy, com_vel_xy, tg):
        """F^k's bounds (18) over the horizon, f^k now, and the margin: how far the CoM (at rest) is
        from the border of F^k, in CoM-position units."""
        f_min, f_max = self.feas.regions(tg["lo"], tg["hi"], tg["z_ref"], self.params.C + 1)
        f_now = self.feas.f(com_xy, com_vel_xy)
        margin = float(np.min(np.minimum(f_now - f_min[0], f_max[0] - f_now))) / self.feas.a
        return f_min, f_max, f_now, margin

    def _contact_rows(self, lin, v, tag: str, targets: np.ndarray, nodes=None) -> tuple[np.ndarray, np.ndarray]:
        """(17) for one foot at k+1..k+C as ``A w = rhs``: zero sole velocity, with the pose error
        to its footprint fed back, ``v + lambda e = 0`` (``e``: height, roll, pitch to the ground
        plane; x, y, yaw to ``targets[a]``). A foot landing late settles onto the ground instead of
        freezing above it, and a landing velocity does not leave a drift."""
        p, C = self.params, self.params.C
        J, d = getattr(lin, f"{tag}_J"), getattr(lin, f"{tag}_d")
        P_v, p_v = self.k.condense(self.Psi_v, J, d)
        P_p, p_p = self.k.condense(self.Psi, J, d)
        pos, vel = self.k.free_evolution(np.zeros(6), J[0] @ v, C, p.delta)
        depth = self._press(lin, tag)
        pos += _pose_errors(lin, tag, targets, depth)
        if nodes is not None:  # anchored: the sole's velocity and pose error at the auxiliary nodes
            self._anchor_sole(nodes, tag, J, d, targets[:, 2], np.column_stack([targets[:, :2], np.full(C, -depth)]),
                              pos, vel)
        gain = self._contact_gains
        return P_v + gain[:, None] * P_p, -(p_v + vel.reshape(-1) + gain * (p_p + pos.reshape(-1)))

    def _anchor_sole(self, nodes, tag: str, J, d, yaw, origin, pos, vel) -> None:
        """Anchor (8)'s prediction of sole ``tag`` (``pos``, ``vel``: (C, 6), in place) to the auxiliary ``nodes``:
        its pose there (position less ``origin`` (C, 3), orientation error to a flat sole at ``yaw``) and velocity."""
        exact = anchoring.sole_poses(getattr(nodes, f"{tag}_pos"), getattr(nodes, f"{tag}_rot"), yaw)
        exact[:, :3] -= origin
        pos += anchoring.defect(self.Psi, J, d, self._w_shift, pos, exact)
        vel += anchoring.defect(self.Psi_v, J, d, self._w_shift, vel, anchoring.velocities(getattr(nodes, f"{tag}_J"), nodes.v))

    def _press(self, lin, tag: str) -> float:
        """The depth (17)'s height is fed back to: contact_press, or deeper for a landing sole (planned in
        contact, not yet down in this contact) so that it comes down at landing_speed at least
        (``gain (h + depth) >= landing_speed``). A sole that was down and rocks up on an edge is not pressed."""
        p, h = self.params, float(getattr(lin, f"{tag}_pos")[0, 2])
        if p.landing_speed > 0 and not self._landed[tag] and h > _LANDED:
            return max(p.contact_press, p.landing_speed / p.contact_gain - h)
        return p.contact_press

    def _footprints(self, foot: str, lin, tag: str, ref: dict, contact: np.ndarray) -> np.ndarray:
        """(x, y, yaw) that ``foot`` is held at, per node k+1..k+C: for its current contact, where it
        first was down (within ``anchor_height``); the planned footprint for a later one. Also notes
        whether the sole has landed in its current contact (within ``_LANDED``), which :meth:`_press` reads
        (a lower bar than ``anchor_height``'s: a sole 1 mm up is still landing)."""
        h = getattr(lin, f"{tag}_pos")[0, 2]
        self._landed[tag] = bool(contact[0]) and (self._landed[tag] or h <= _LANDED)
        if not contact[0]:
            self._anchors[foot], self._down[foot] = None, False
        elif not self._down[foot]:
            # anchored where it first is down: a sole still in the air (landing late) is not pulled back
            pos, R = getattr(lin, f"{tag}_pos")[0], getattr(lin, f"{tag}_rot")[0]
            self._anchors[foot] = np.array([pos[0], pos[1], np.arctan2(R[1, 0], R[0, 0])])
            self._down[foot] = bool(pos[2] <= self.params.anchor_height)
        targets = np.column_stack([ref["pos"][:, :2], ref["yaw"][1:]])
        if self._anchors[foot] is not None:
            targets[np.cumprod(contact[1:]).astype(bool)] = self._anchors[foot]
        return targets

    def _edge_pitches(self, t: float) -> dict[str, dict[str, np.ndarray]]:
        """Planned pitch and its rate, (2, C) at the nodes k+1..k+C, of each sole's toe edge
        (:func:`heel_off.planned_pitch`) and heel edge (:func:`heel_off.strike_pitch`)."""
        p = self.params
        times = t + p.delta * np.arange(1, p.C + 1)
        return {foot: {edge: np.array([pitch(self._strides, p.heel_off, foot, ti) for ti in times]).T
                       for edge, pitch in (("toe", planned_pitch), ("heel", strike_pitch))} for foot in FEET}

    def _pivot_nodes(self, tg: dict, prints: dict, edges: dict | None) -> dict[str, dict[str, list[int]]]:
        """Nodes (0 = k+1) where (17) holds a sole's edge (heel_off), per foot: "toe" where the sole is held
        down and the ZMP box lies within ``pivot_tolerance`` of its toe edge or beyond, "heel" where a
        landing sole rolls flat on its heel edge (heel-strike)."""
        ho, C = self.params.heel_off, self.params.C
        if ho is None:
            return {foot: {"toe": [], "heel": []} for foot in FEET}
        toe = self.robot.sole_length / 2 - ho.pivot_tolerance
        out = {}
        for foot in FEET:
            hard = tg["hard"][foot][1:]
            toes = [i for i in range(C) if hard[i] and tg["lo"][i + 1, 0] >= prints[foot][i, 0] + toe]
            heels = [i for i in range(C) if hard[i] and i not in toes and edges[foot]["heel"][0, i] < 0]
            out[foot] = {"toe": toes, "heel": heels}
        return out

    def _pivot_rows(self, lin, v, tag, prints, edge, nodes, pitch, A, lo, hi) -> None:
        """(17) on the sole's ``edge`` ("toe" or "heel") at ``nodes``, written into the foot's rows ``A``, ``lo``,
        ``hi``: the edge point, roll and yaw held. On the toe the pitch goes heel-up only, by at least the
        planned ``pitch`` (theta, theta_dot per node: ``omega_pitch + lambda (e_pitch - theta) >= theta_dot``);
        on the heel it follows it (the same row, an equality)."""
        p, half = self.params, self.robot.sole_length / 2
        sign = 1.0 if edge == "toe" else -1.0
        points = prints.copy()
        points[:, 0] += sign * half
        lin_e = edge_linearization(lin, tag, np.array([sign * half, 0.0, 0.0]))
        A6, rhs = self._contact_rows(lin_e, v, tag, points)
        for i in nodes:
            rows = slice(6 * i, 6 * i + 6)
            A[rows], lo[rows], hi[rows] = A6[rows], rhs[rows], rhs[rows]
            lo[6 * i + 4] += p.contact_gain * pitch[0, i] + pitch[1, i]
            hi[6 * i + 4] = np.inf if edge == "toe" else lo[6 * i + 4]
        self.pivot_nodes += len(nodes)

    def _zmp_terms(self, lin):
        """The ZMP's terms in (11) this iteration (:mod:`jismpc.zmp_height`)."""
        if self.params.zmp_height == "varying":
            return varying_height_terms(lin, self._w_shift, (self.g_ly, self.g_lx))
        return self._constant_terms

    def _zmp_rows(self, lin, com_xy, com_vel_xy, defects=None) -> tuple[np.ndarray, np.ndarray]:
        """(11) for x then y: ``X_z = M Xddot_c + M_l Ldot + mu`` as ``P_z w + p_z`` (2C rows); with
        ``zmp_height="varying"`` M's diagonal, M_l and mu per node, and the CoM height's terms. ``defects``:
        the anchored prediction's CoM (position, velocity, height) defects at the nodes (jismpc.anchoring)."""
        p, C = self.params, self.params.C
        k, terms, varying = self.k, self._zmp_terms(lin), self.params.zmp_height == "varying"
        if varying:
            S = self._M_lower
            Jz, dz = np.ascontiguousarray(lin.J_com[:, 2:3]), np.ascontiguousarray(lin.d_com[:, 2:3])
            mu_z = k.zmp_free(lin.com[0, 2], lin.com_vel[0, 2], C, p.delta)
        Ps, ps = [], []
        for axis, l_row in enumerate((1, 0)):
            M = np.asfortranarray(S + np.diag(terms.k_acc[axis])) if varying else self.feas.M
            P, pc = k.condense(M, np.ascontiguousarray(lin.J_com[:, axis : axis + 1]),
                               np.ascontiguousarray(lin.d_com[:, axis : axis + 1]))
            pc = pc + k.zmp_free(com_xy[axis], com_vel_xy[axis], C, p.delta) + terms.k_0[axis]
            if varying:  # k_z z_c + k_zdd zddot_c, z_c^i = mu_z^i + (S Zddot_c)^i
                Pz, pz = k.condense(np.asfortranarray(terms.k_z[axis][:, None] * S + np.diag(terms.k_zdd[axis])), Jz, dz)
                P += Pz
                pc += pz + terms.k_z[axis] * mu_z
            A_l = lin.A_l[:, l_row]  # (C, nv): block-diagonal term M_l Ldot
            for i in range(C):
                P[i, i * self.nv : (i + 1) * self.nv] += terms.k_l[axis, i] * A_l[i]
            if defects is not None:  # anchored: the CoM at k+1..k+C-1 as the auxiliary trajectory has it
                pc[1:] += defects[0][:-1, axis]
                if varying:
                    pc[1:] += terms.k_z[axis][1:] * defects[2][:-1]
            Ps.append(P)
            ps.append(pc + terms.k_l[axis] * lin.d_l[:, l_row])
        return np.vstack(Ps), np.concatenate(ps)

    # ------------------------------------------------------------------ lifted (sparse) form
    def _setup_lifted(self) -> None:
        """Pattern and constant values of the lifted QP (jismpc.lifted) for this robot and options."""
        p, C, nv, nj, W = self.params, self.params.C, self.nv, self.nj, self._W
        model, robot = self.robot.model, self.robot
        joints = np.zeros((nj, nv), dtype=bool)
        joints[:, 6:] = np.eye(nj, dtype=bool)
        masks = dict(torso=support_mask(model, robot._torso_id, 3), lf=support_mask(model, robot._lf_id, 6),
                     rf=support_mask(model, robot._rf_id, 6), com=np.ones((3, nv), dtype=bool), joints=joints,
                     l=np.ones((3, nv), dtype=bool))
        m_pos = 18 + nj
        W_pos, W_vel = np.zeros((C, m_pos)), np.zeros((C, m_pos + 3))
        W_pos[:, 0:3] = W["torso"]
        W_pos[:, 3:9] = W_pos[:, 9:15] = W["foot"]
        W_pos[:, 17:18] = W["com_z"]
        W_pos[:, 18 + self._reg] = W["joints"]
        W_vel[:, 3:9] = W_vel[:, 9:15] = W["foot_vel"]
        W_vel[:, 18 + self._reg] = W["joint_vel"]
        W_vel[:, m_pos:] = W["l"]
        spec = LiftedSpec(
            C=C, nv=nv, nj=nj, delta=p.delta, eta=self.eta, masks=masks, W_pos=W_pos, W_vel=W_vel,
            w_acc=p.w_acc, w_trust=p.w_trust, w_f=p.w_f, f_map=(self.feas.a, self.feas.b), zmp_gains=(self.g_ly, self.g_lx),
            contact_gains=self._contact_gains[:6].copy(), track=p.track, zmp_height=p.zmp_height,
            q_limits=(self.robot.q_min, self.robot.q_max) if p.joint_limits else None)
        self._lifted = L = LiftedQP(spec)
        self._J_all = np.zeros((C, L.m_all, nv))
        self._J_all[:, L.task["joints"]] = self._S
        self._d_all = np.zeros((C, L.m_all))

    def _assemble_lifted(self, q, v, lin, com_xy, com_vel_xy, tg) -> dict:
        """This iteration's values of the lifted QP (same tasks and constraints as :meth:`_assemble`)."""
        p, C, L = self.params, self.params.C, self._lifted
        task, J, d = L.task, self._J_all, self._d_all
        for name, Jt, dt in (("torso", lin.J_torso, lin.d_torso), ("lf", lin.lf_J, lin.lf_d),
                             ("rf", lin.rf_J, lin.rf_d), ("com", lin.J_com, lin.d_com), ("l", lin.A_l, lin.d_l)):
            J[:, task[name]] = Jt
            d[:, task[name]] = dt
        e_t = pin.log3(lin.torso_rot[0] @ tg["torso"]["R"][0].T)
        z0, zd0 = lin.com[0, 2], lin.com_vel[0, 2]
        r0, contacts = {}, {}
        targets_pos, targets_vel = np.zeros((C, L.m_pos)), np.zeros((C, L.m_all))
        for foot, tag in zip(FEET, ("lf", "rf")):
            ref = tg["feet"][foot]
            r0[tag] = _sole_pose(lin, tag, ref["yaw"][0])
            targets_pos[:, task[tag].start : task[tag].start + 3] = ref["pos"]
            targets_vel[:, task[tag].start : task[tag].start + 3] = ref["vel"]
            footprints = self._footprints(foot, lin, tag, ref, tg["contact"][foot])
            pose = _pose_errors(lin, tag, footprints, self._press(lin, tag))
            contacts[foot] = (tg["hard"][foot][1:], self._contact_gains[:6] * (r0[tag] - pose))
        targets_pos[:, task["torso"]] = tg["torso"]["turn"]
        targets_vel[:, task["l"]] = torso.momentum_references(self.robot.model, self._data_Ig, q, tg["torso"]["rate"])
        targets_pos[:, task["com"].start + 2] = self.z_c
        targets_pos[:, task["joints"]] = self.q_ref
        errors = self._task_errors(q, lin, tg, e_t, r0)
        l0 = lin.l[0]
        rd0 = np.concatenate([lin.J_torso[0] @ v, lin.lf_J[0] @ v, lin.rf_J[0] @ v, com_vel_xy, [zd0], v[6:], l0])
        p0 = np.concatenate([e_t, r0["lf"], r0["rf"], com_xy, [z0], q[7:]])
        if p.zmp_height == "varying":
            L.set_zmp_terms(self._zmp_terms(lin))
        zmp0 = L.zmp_rhs0(rd0, p0)
        f_min, f_max, f_now, margin = self._feasibility_now(com_xy, com_vel_xy, tg)
        centers = dict(f_center=0.5 * (f_min[1:] + f_max[1:])) if p.track == "feasibility" else \
            dict(zmp_center=0.5 * (tg["lo"][:C] + tg["hi"][:C]))
        L.fill(self.k, J, d, rd0, p0, self._w_shift, zmp0=zmp0, tail=self.feas.tail_weights @ tg["z_ref"][C : p.H + 1],
               box=(tg["lo"][:C], tg["hi"][:C]), contacts=contacts, targets_pos=targets_pos,
               targets_vel=targets_vel, **centers)
        x0 = L.x0.copy()
        return dict(f=f_now, f_min=f_min[0], f_max=f_max[0], margin=margin, errors=errors, x0=x0)

    def sparse_qp(self) -> SparseQP:
        """A copy of the lifted QP of the last iteration (formulation="sparse")."""
        L = self._lifted
        if L is None or self._last is None:
            raise ConfigError("sparse_qp: needs formulation='sparse' and one iteration run")
        return SparseQP(L.P_matrix, L.q.copy(), L.A.copy(), L.lo.copy(), L.hi.copy())

    def condensed_qp(self) -> QP:
        """The paper's condensed QP of the last iteration (built on demand under formulation="sparse")."""
        if self._last is None:
            raise ConfigError("condensed_qp: no iteration has run yet")
        if self._last_qp is None:
            seconds = self.k.seconds
            self._last_qp, _ = self._assemble(*self._last)
            self.k.seconds = seconds
        return self._last_qp

    @property
    def anchors(self) -> dict[str, np.ndarray | None]:
        """(x, y, yaw) where (17) holds each sole in contact with ``anchor_gain`` > 0 (None while it swings)."""
        return {foot: None if a is None else a.copy() for foot, a in self._anchors.items()}

    def row_groups(self) -> dict[str, np.ndarray]:
        """Finer row groups of :meth:`condensed_qp`, for :func:`jismpc.diagnosis.diagnose`: each
        foot's contact rows at each node, each joint's limits at every node, all limits at each node."""
        C, nj = self.params.C, self.nj
        groups = {}
        for foot in FEET:
            a, _ = self._blocks[f"contact_{foot}"]
            groups.update({f"contact_{foot} at node {i + 1}": a + 6 * i + np.arange(6) for i in range(C)})
        if self.params.joint_limits:
            a, _ = self._blocks["joint_limits"]
            groups.update({f"limits of {name}": a + j + nj * np.arange(C) for j, name in enumerate(self.robot.joint_names)})
            groups.update({f"joint limits at node {i + 1}": a + nj * i + np.arange(nj) for i in range(C)})
        return groups

    # ------------------------------------------------------------------ the iteration
    def _check_state(self, q, v, com_xy, com_vel_xy):
        q = checks.real_array("q", q)
        v = checks.real_array("v", v)
        for name, arr, size in (("q", q, self.robot.nq), ("v", v, self.nv)):
            if arr.shape != (size,):
                raise ConfigError(f"{name}: expected shape ({size},), got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ConfigError(f"{name}: contains NaN or inf")
        out = []
        for name, arr in (("com_xy", com_xy), ("com_vel_xy", com_vel_xy)):
            if arr is None:
                out.append(None)
                continue
            out.append(checks.finite_vector(name, arr, 2))
        return q, v, out[0], out[1]

    def step(self, t: float, q, v, com_xy=None, com_vel_xy=None, keep_qp: bool = False) -> MPCOutput:
        """One MPC iteration at time ``t`` from the measured ``(q, v)`` (Pinocchio convention).

        ``com_xy``/``com_vel_xy``: the filtered CoM (x, y) state when an estimator runs; by
        default the model's CoM at ``(q, v)``.
        """
        t = checks.time("t", t)
        p = self.params
        q, v, com_xy, com_vel_xy = self._check_state(q, v, com_xy, com_vel_xy)
        self._follow_velocity(t)  # a velocity command (set_velocity) tops the plan up
        t0 = time.perf_counter()
        qs, vs, w_shift = self._auxiliary(q, v)
        lin = self.robot.linearize(qs, vs)
        self._nodes = None
        if self.params.prediction == "anchored":
            lin, self._nodes = anchoring.split(lin, self.params.C)
        if com_xy is None:
            com_xy = lin.com[0, :2].copy()
        if com_vel_xy is None:
            com_vel_xy = lin.com_vel[0, :2].copy()
        t1 = time.perf_counter()
        self.k.seconds = 0.0
        tg = self._targets(t)
        self._last, self._last_qp = (t, q, v, lin, com_xy, com_vel_xy, tg), None
        self._w_shift = w_shift
        if self._lifted is None:
            self._last_qp, extra = self._assemble(t, q, v, lin, com_xy, com_vel_xy, tg)
            if self._N is None:
                t2 = time.perf_counter()
                def solve():
                    return self._solver.solve_qp(self._last_qp, w_shift.reshape(-1), self._y)
            else:
                reduced = self._blocked(self._last_qp)
                t2 = time.perf_counter()
                def solve():
                    sol = self._solver.solve_qp(reduced, w_shift[self._first].reshape(-1), self._y)
                    if sol.ok:  # back to one acceleration per node
                        sol.x = (self._N @ sol.x.reshape(-1, self.nv)).reshape(-1)
                    return sol
        else:
            extra = self._assemble_lifted(q, v, lin, com_xy, com_vel_xy, tg)
            L = self._lifted
            t2 = time.perf_counter()
            def solve():
                return self._solver.solve(L.q, L.Ax, L.lo, L.hi, extra["x0"], self._y)
        sol, stopped = self._solve_in_time(solve, 1e3 * (t2 - t0))
        t3 = time.perf_counter()
        self.iterations += 1
        w = self._accept(sol, w_shift, stopped, extra)
        self.deadline_misses += bool(p.deadline_ms) and self.iterations > 1 and 1e3 * (time.perf_counter() - t0) > p.deadline_ms
        timings = {"linearize": 1e3 * (t1 - t0), "assemble": 1e3 * self.k.seconds, "solve": 1e3 * (t3 - t2),
                   "other": 1e3 * (t2 - t1 - self.k.seconds)}
        if self._lifted is None:
            zmp = extra["P_z"][[0, self.params.C]] @ w.reshape(-1) + extra["p_z"][[0, self.params.C]]
            n_act = self._active(self._last_qp.A, self._last_qp.lo, self._last_qp.hi, self._blocks, w.reshape(-1))
            sparse_qp = None
        else:
            x = sol.x if sol.ok else extra["x0"]
            zmp = x[L.Z(0, np.arange(2))]
            n_act = self._active(L.A, L.lo, L.hi, L.blocks, x)
            sparse_qp = self.sparse_qp() if keep_qp else None
        qp = self.condensed_qp() if (keep_qp or not sol.ok) else None
        return MPCOutput(
            joint_acc=w[0, 6:].copy(), nu_dot=w[0].copy(),
            status=sol.status if sol.ok else f"fallback:{sol.status}", ok=sol.ok, iterations=sol.iterations,
            feasibility_margin=extra["margin"], f=extra["f"], f_min=extra["f_min"], f_max=extra["f_max"],
            zmp_pred=zmp, zmp_box=(tg["lo"][0].copy(), tg["hi"][0].copy()), timings_ms=timings,
            task_errors=extra["errors"], active=n_act, qp=qp, l=lin.l[0].copy(), w=w.copy(), polished=sol.polished,
            refined_by=sol.refined_by, sparse_qp=sparse_qp,
        )

    def _solve_in_time(self, solve, spent_ms: float) -> tuple[QPSolution, bool]:
        """``solve()`` with what is left of ``deadline_ms`` as the solver's time limit; ``(solution, stopped)``:
        stopped when there was no time left (not solved) or the solver ran into its limit."""
        deadline = self.params.deadline_ms
        if not deadline or self.iterations == 0:  # the first step sets the solver up
            return solve(), False
        left = deadline - spent_ms
        if left <= 0:
            return QPSolution(x=np.zeros(0), y=np.zeros(0), status=f"deadline: {spent_ms:.1f} ms spent before the solve",
                              ok=False, iterations=0, prim_res=np.inf, dual_res=np.inf), True
        self._solver.time_limit_ms = left
        t0 = time.perf_counter()
        sol = solve()  # OSQP's status "run time limit reached", DAQP's, ProxQP's and PIQP's "time limit"
        return sol, not sol.ok and ("time limit" in sol.status or 1e3 * (time.perf_counter() - t0) >= left)

    def _accept(self, sol: QPSolution, w_shift: np.ndarray, stopped: bool = False, extra: dict | None = None) -> np.ndarray:
        """Keep the QP solution, or fall back to the shifted previous plan when the solve failed or was
        stopped by the deadline (not counted as a QP failure), checked against this iteration's QP rows."""
        if sol.ok:
            self._w = sol.x[: self.n].reshape(self.params.C, self.nv)
            self._y = sol.y
            return self._w
        self.failures += not stopped
        self.fallbacks += 1
        self._w = w_shift
        self._y = None
        if self._lifted is None and self._last_qp is not None:
            self.fallback_violation = float(self._last_qp.violation(w_shift.reshape(-1)).max(initial=0.0))
        elif self._lifted is not None and extra is not None:
            L = self._lifted
            z = L.A @ extra["x0"]
            self.fallback_violation = float(np.maximum(0.0, np.maximum(L.lo - z, z - L.hi)).max(initial=0.0))
        return self._w

    @staticmethod
    def _active(A, lo, hi, blocks, x: np.ndarray, tol: float = 1e-6) -> dict[str, int]:
        """Inequality rows at a bound, per block (the ZMP box, contacts off, joint limits)."""
        Ax = A @ x
        act = (lo < hi) & ((Ax - lo < tol) | (hi - Ax < tol))
        return {name: int(act[a:b].sum()) for name, (a, b) in blocks.items()
                if name in ("zmp", "contact_left", "contact_right", "joint_limits")}
