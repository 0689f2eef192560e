"""IS-MPC baseline (Scianca et al., T-RO 2020) with fixed footsteps, and its whole-body kinematic tracker.

Two QPs per control step, both solved by OSQP (set up once, values updated in place):

1. :class:`LIPMPC`: the LIP at constant CoM height ``z_c`` (``eta = sqrt(g / z_c)``), per axis the
   third-order model with state ``s = (x_c, xdot_c, x_z)`` and input the ZMP velocity ``xdot_z``,
   piecewise constant over C prediction intervals. Constraints: the ZMP in the plan's moving box
   at the C samples and the stability constraint ``x_u^{k+C} = x~_u^{k+C}`` with the anticipative
   tail (14) of JIS-MPC (same weights, :class:`~jismpc.control.feasibility.CentroidalFeasibility`).
   Cost: ZMP velocities and ZMP tracking of the box center.
2. :class:`KinematicTracker`: one weighted least-squares QP on ``nu_dot`` at the current instant
   (CoM, swing foot, torso, angular-momentum damping, posture, regularization), support feet as
   equalities and joint limits as acceleration bounds.

The LIP restarts every step from the measured (or filtered) CoM position and velocity; its ZMP is
the controller's own state (the previous plan's ZMP one control period later), since the API
gives no ZMP measurement. The controller never touches a simulator::

    ctrl = ISMPC(robot, plan)
    out = ctrl.step(t, q, v)           # out.joint_acc -> the robot's acceleration-controlled joints
"""

from __future__ import annotations

import numbers
import time
from dataclasses import dataclass, field
from types import ModuleType

import numpy as np
import pinocchio as pin

from jismpc import checks
from jismpc.control import torso
from jismpc.control.controller import ControllerStatus, Restart
from jismpc.control.lip import LIPMPC, LIPHorizon, LIPSolution, lip_discretization  # noqa: F401
from jismpc.control.mpc import FEET, MPCOutput
from jismpc.control.qp import QP, OSQPSettings, OSQPSolver, QPSolution
from jismpc.errors import ConfigError
from jismpc.model.robot import Robot
from jismpc.plan.footstep_plan import FootstepPlan
from jismpc.plan.velocity import VelocityControl


def _check(name: str, value, low: float = 0.0, strict: bool = True) -> None:
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and np.isfinite(value)
    if not (ok and (value > low if strict else value >= low)):
        raise ConfigError(f"{name}: expected a finite number {'>' if strict else '>='} {low}, got {value!r}")


@dataclass(frozen=True)
class TaskGains:
    """Weight and PD gains of one tracker task: ``a_des = a_ref + kd (v_ref - v) + kp (p_ref - p)``."""

    weight: float
    kp: float
    kd: float

    def __post_init__(self):
        _check("weight", self.weight)
        _check("kp", self.kp, strict=False)
        _check("kd", self.kd, strict=False)


@dataclass(frozen=True)
class ISMPCParams:
    """Horizon and LIP weights, tracker weights/gains and options; validated on construction.

    Tracker gains are critically damped (``kd = 2 sqrt(kp)``): 10 rad/s for the CoM and the torso,
    20 rad/s for the swing foot (it follows a 0.7 s swing closely), 5 rad/s for the posture. Task
    weights are relative: CoM and swing foot 1, torso 0.1, angular momentum 2.5 (per unit mass, so
    the same on G1 and Talos; measured in DART: G1's standard gait walks with 1 to 5, falls with
    0.5 or without, whether the yaw axis is damped or not); the posture weight scales the robot
    preset's W_qj (the joints JIS-MPC regulates: chest, shoulders, elbows, hip yaw), so it only
    resolves redundancy; ``w_reg`` keeps the Hessian positive definite.
    """

    delta: float = 0.1  # s, prediction step
    C: int = 10  # control horizon steps (T_C = 1 s)
    H: int = 20  # preview steps of the anticipative tail (T_H = 2 s)
    control_dt: float = 0.01  # s, how often step() is called
    w_zmp_vel: float = 1.0  # LIP cost on the ZMP velocities
    w_zmp: float = 100.0  # LIP cost on the ZMP distance to the moving-box center
    com: TaskGains = TaskGains(1.0, 100.0, 20.0)
    swing_foot: TaskGains = TaskGains(1.0, 400.0, 40.0)
    torso: TaskGains = TaskGains(0.1, 100.0, 20.0)
    momentum: TaskGains = TaskGains(2.5, 0.0, 10.0)
    posture: TaskGains = TaskGains(1.0, 25.0, 10.0)
    w_reg: float = 1e-6  # ||nu_dot||^2
    contact_time_constant: float = 0.05  # s, a support sole above its footprint is brought down
    joint_limits: bool = True
    limit_horizon: float = 0.05  # s, look-ahead of the joint-limit acceleration bounds
    osqp: OSQPSettings = field(default_factory=OSQPSettings)

    def __post_init__(self):
        for name in ("delta", "control_dt", "w_zmp_vel", "w_zmp", "w_reg", "contact_time_constant", "limit_horizon"):
            _check(name, getattr(self, name))
        checks.horizon(self.C, self.H, self.delta, self.control_dt)
        for name in ("com", "swing_foot", "torso", "momentum", "posture"):
            if not isinstance(getattr(self, name), TaskGains):
                raise ConfigError(f"{name}: expected a TaskGains, got {getattr(self, name)!r}")
        if not isinstance(self.joint_limits, bool):
            raise ConfigError(f"joint_limits: expected True or False, got {self.joint_limits!r}")
        if not isinstance(self.osqp, OSQPSettings):
            raise ConfigError(f"osqp: expected an OSQPSettings, got {self.osqp!r}")


@dataclass
class CoMReference:
    """Desired CoM position, velocity and acceleration (3,) at the current instant."""

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray


@dataclass
class TrackerSolution:
    nu_dot: np.ndarray
    sol: QPSolution
    qp: QP
    errors: dict[str, float]


class KinematicTracker:
    """Whole-body tracker: ``min sum_i ||J_i nu_dot + Jdot_i nu - a_i||^2_{W_i} + w_reg ||nu_dot||^2``.

    Cost tasks (LOCAL_WORLD_ALIGNED Jacobians, ``a_i`` feedforward plus PD):
    - CoM (3): the LIP acceleration as feedforward, PD toward the state the LIP started from (zero
      in x, y unless that state is a filtered estimate), z held at ``z_c``;
    - swing foot (6): the plan's position, velocity, acceleration; orientation toward the plan's yaw;
    - torso orientation (3): toward its orientation at ``q0`` (upright) turned by the plan's heading now
      (jismpc.control.torso), zero angular velocity;
    - centroidal angular momentum (3), per unit mass: ``Ldot = -kd L``. The LIP's ZMP assumes
      ``Ldot = 0``; undamped, the swing leg's lift-off moved G1's real ZMP up to 20 cm off the
      LIP's in a kinematic walk, and in DART onto the stance sole's inner edge (the LIP QP then
      infeasible, a fall after 3 steps of the standard gait);
    - posture (nj): joints toward ``q0``, per-joint weights the preset's W_qj.
    Equalities, per support foot: zero velocity one control period ahead, ``J (nu + dt nu_dot) =
    v_d``, i.e. ``J nu_dot + Jdot nu = (v_d - J nu) / dt``: the contact constraint (17) on the
    tracker's one-step horizon, which is (3) once the foot is still. ``v_d = 0`` except downward
    when the sole is above its footprint (a foot that touched down short is brought onto the ground).
    Bounds: ``q + qdot T + u T^2 / 2`` within ``[q_min, q_max]`` for the look-ahead ``T``.
    """

    def __init__(self, robot: Robot, params: ISMPCParams):
        self.robot, self.params = robot, params
        self.nv, self.nj = robot.nv, robot.nj
        self.q_ref = robot.q0[7:].copy()
        self.R_torso_ref = robot.linearize(robot.q0[None], np.zeros((1, self.nv))).torso_rot[0].copy()
        self._w_q = np.asarray(robot.joint_regulation_weights, dtype=float)
        self._reg = np.flatnonzero(self._w_q > 0)
        self._S = np.zeros((self.nj, self.nv))
        self._S[:, 6:] = np.eye(self.nj)
        sizes = [("contact_left", 6), ("contact_right", 6)]
        sizes += [("joint_limits", self.nj)] if params.joint_limits else []
        starts = np.cumsum([0] + [s for _, s in sizes])
        self.blocks = {name: (int(starts[i]), int(starts[i + 1])) for i, (name, _) in enumerate(sizes)}
        mask = np.ones((int(starts[-1]), self.nv), dtype=bool)
        if params.joint_limits:
            a, b = self.blocks["joint_limits"]
            mask[a:b] = self._S != 0
        self._solver = OSQPSolver(self.nv, mask, params.osqp)
        self._y_dual: np.ndarray | None = None

    def tasks(self, t: float, q, v, lin, com_ref: CoMReference, plan: FootstepPlan) -> tuple[list, dict]:
        """``(J, d, a_des, weight)`` of every cost task at ``(q, v)``, and the task errors."""
        p = self.params
        tasks, errors = [], {}
        J_com, d_com = lin.J_com[0], lin.d_com[0]
        a_com = com_ref.acc + p.com.kd * (com_ref.vel - J_com @ v) + p.com.kp * (com_ref.pos - lin.com[0])
        tasks.append((J_com, d_com, a_com, p.com.weight))
        errors["com_height_m"] = float(lin.com[0, 2] - com_ref.pos[2])
        for foot, tag in zip(FEET, ("lf", "rf")):
            pos_ref, vel_ref, acc_ref, yaw = plan.foot_reference(foot, t)
            pos, R, J = getattr(lin, f"{tag}_pos")[0], getattr(lin, f"{tag}_rot")[0], getattr(lin, f"{tag}_J")[0]
            errors[f"{foot}_foot_m"] = float(np.linalg.norm(pos - pos_ref))
            if plan.in_contact(foot, t):
                continue
            e_R = pin.log3(pin.rpy.rpyToMatrix(0.0, 0.0, yaw) @ R.T)  # world-frame rotation error
            twist = J @ v
            g = p.swing_foot
            a_lin = acc_ref + g.kd * (vel_ref - twist[:3]) + g.kp * (pos_ref - pos)
            a_ang = -g.kd * twist[3:] + g.kp * e_R
            tasks.append((J, getattr(lin, f"{tag}_d")[0], np.concatenate([a_lin, a_ang]), g.weight))
        e_t = pin.log3(torso.references(self.R_torso_ref, plan.heading_at(np.array([t])))[0] @ lin.torso_rot[0].T)
        J_t = lin.J_torso[0]
        tasks.append((J_t, lin.d_torso[0], p.torso.kp * e_t - p.torso.kd * (J_t @ v), p.torso.weight))
        errors["torso_rad"] = float(np.linalg.norm(e_t))
        m = self.robot.mass  # per unit mass (m^2/s^2): one weight fits robots of any size
        tasks.append((lin.A_l[0] / m, lin.d_l[0] / m, -p.momentum.kd * lin.l[0] / m, p.momentum.weight))
        a_q = p.posture.kp * (self.q_ref - q[7:]) - p.posture.kd * v[6:]
        tasks.append((self._S, np.zeros(self.nj), a_q, p.posture.weight * self._w_q))
        errors["joints_rad"] = float(np.linalg.norm(q[7:][self._reg] - self.q_ref[self._reg]))
        errors["angular_momentum"] = float(np.linalg.norm(lin.l[0]))
        return tasks, errors

    def qp(self, t: float, q, v, tasks: list, lin, plan: FootstepPlan) -> QP:
        """Cost from ``tasks``; support-foot equalities; joint-limit acceleration bounds."""
        p = self.params
        H = p.w_reg * np.eye(self.nv)
        g = np.zeros(self.nv)
        for J, d, a, w in tasks:
            WJ = np.multiply(w, J.T)  # w: one weight, or one per task row
            H += WJ @ J
            g += WJ @ (d - a)
        m = max(b for _, b in self.blocks.values())
        A = np.zeros((m, self.nv))
        lo, hi = np.full(m, -np.inf), np.full(m, np.inf)
        for foot, tag in zip(FEET, ("lf", "rf")):
            a, b = self.blocks[f"contact_{foot}"]
            J = getattr(lin, f"{tag}_J")[0]
            A[a:b] = J
            if plan.in_contact(foot, t):
                v_d = np.zeros(6)
                v_d[2] = min(0.0, plan.foot_reference(foot, t)[0][2] - getattr(lin, f"{tag}_pos")[0, 2])
                v_d[2] /= p.contact_time_constant
                lo[a:b] = hi[a:b] = -getattr(lin, f"{tag}_d")[0] + (v_d - J @ v) / p.control_dt
        if p.joint_limits:
            a, b = self.blocks["joint_limits"]
            T = p.limit_horizon
            free = q[7:] + T * v[6:]
            A[a:b] = self._S
            lo[a:b] = 2.0 * (self.robot.q_min - free) / T**2
            hi[a:b] = 2.0 * (self.robot.q_max - free) / T**2
        names = tuple(self.blocks)
        return QP(H, g, A, lo, hi, names, tuple(self.blocks[n] for n in names))

    def solve(
        self, t: float, q, v, lin, com_ref: CoMReference, plan: FootstepPlan, nu_guess: np.ndarray
    ) -> TrackerSolution:
        """``nu_dot`` at ``(q, v)``; ``nu_guess`` warm-starts OSQP and is returned when it fails."""
        tasks, errors = self.tasks(t, q, v, lin, com_ref, plan)
        qp = self.qp(t, q, v, tasks, lin, plan)
        sol = self._solver.solve(qp, nu_guess, self._y_dual)
        self._y_dual = sol.y if sol.ok else None
        nu_dot = sol.x if sol.ok else nu_guess
        J_com, d_com, a_com, _ = tasks[0]
        errors["com_acc_residual"] = float(np.linalg.norm(J_com @ nu_dot + d_com - a_com))
        return TrackerSolution(nu_dot, sol, qp, errors)


class ISMPC(Restart, VelocityControl):
    """The IS-MPC baseline for a :class:`~jismpc.model.robot.Robot` walking a :class:`~jismpc.plan.footstep_plan.FootstepPlan`.

    Same ``step`` API and :class:`~jismpc.control.mpc.MPCOutput` as :class:`~jismpc.control.mpc.JISMPC`; there
    ``f`` is the DCM ``x_u^k`` and ``f_min``/``f_max`` the LIP problem's region (:meth:`LIPMPC.region`).
    """

    def __init__(
        self,
        robot: Robot,
        plan: FootstepPlan,
        params: ISMPCParams = ISMPCParams(),
        com_height: float | None = None,
        kernels: ModuleType | None = None,  # the C++ core (None) or its NumPy twin (jismpc.reference): tests
    ):
        for name, value, kind in (
            ("robot", robot, Robot),
            ("plan", plan, FootstepPlan),
            ("params", params, ISMPCParams),
        ):
            if not isinstance(value, kind):
                raise ConfigError(f"{name}: expected a {kind.__name__}, got {type(value).__name__}")
        self.robot, self.plan, self.params = robot, plan, params
        self.z_c = float(com_height if com_height is not None else robot.com_height)
        if not (np.isfinite(self.z_c) and 0.1 < self.z_c < 3.0):
            raise ConfigError(f"com_height: expected a height in (0.1, 3) m, got {com_height!r}")
        self._kernels = kernels
        self._reset_state()

    def _reset_state(self) -> None:
        """The LIP QP and the tracker with fresh warm starts, the previous solution, the counters (at
        construction, and by :meth:`reset`)."""
        p, robot = self.params, self.robot
        self.lip = LIPMPC(p.C, p.H, p.delta, self.z_c, p.w_zmp_vel, p.w_zmp, self._kernels, p.osqp)
        self.eta = self.lip.eta
        self.tracker = KinematicTracker(robot, p)
        self._U = np.zeros((p.C, 2))  # previous ZMP velocities
        self._grid: int | None = None  # grid interval of the previous step
        self._zmp: np.ndarray | None = None  # the LIP's ZMP, set under the CoM at the first step
        self._nu_dot = np.zeros(robot.nv)
        self.failures = 0
        self.iterations = 0

    def status(self) -> ControllerStatus:
        """The counters so far (jismpc.control.controller.Controller): no deadline, no fallback plan, flat soles."""
        return ControllerStatus(
            iterations=self.iterations,
            qp_failures=self.failures,
            settings=dict(qp_solver="osqp", zmp_height="constant", heel_off=None),
        )

    def row_groups(self) -> None:
        """No finer row groups than the QP's named blocks."""
        return None

    def _guess(self, t: float) -> np.ndarray:
        """Previous ZMP velocities, shifted by the grid intervals elapsed since the last step."""
        n = 0 if self._grid is None else min(max(self.lip.grid_index(t) - self._grid, 0), self.params.C)
        return np.vstack([self._U[n:], np.repeat(self._U[-1:], n, axis=0)])

    def step(
        self,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        com_xy: np.ndarray | None = None,
        com_vel_xy: np.ndarray | None = None,
        keep_qp: bool = False,
    ) -> MPCOutput:
        """One iteration at time ``t`` from the measured ``(q, v)`` (Pinocchio convention).

        ``com_xy``/``com_vel_xy``: the filtered CoM (x, y) state when an estimator runs; by
        default the model's CoM at ``(q, v)``. ``keep_qp`` returns the LIP QP in the output.
        """
        t = self._plan_time(t)
        q, v, com_xy, com_vel_xy = checks.measured_state(self.robot.nq, self.robot.nv, q, v, com_xy, com_vel_xy)
        self._follow_velocity(t)  # a velocity command (set_velocity) tops the plan up
        p = self.params
        t0 = time.perf_counter()
        lin = self.robot.linearize(q[None], v[None])
        com_xy = lin.com[0, :2].copy() if com_xy is None else com_xy
        com_vel_xy = lin.com_vel[0, :2].copy() if com_vel_xy is None else com_vel_xy
        if self._zmp is None:
            self._zmp = com_xy.copy()  # at rest the ZMP is under the CoM
        s0 = np.vstack([com_xy, com_vel_xy, self._zmp])
        t1 = time.perf_counter()
        hz = self.lip.horizon(self.plan, t)
        x_u, region = self.lip.region(s0, hz)
        lip = self.lip.solve(s0, hz, self._guess(t))
        self._U, self._grid = lip.U, self.lip.grid_index(t)
        s_next = self.lip.advance(s0, hz, lip.U, p.control_dt)
        # feedforward: the LIP's mean CoM acceleration over the coming control period
        com_ref = CoMReference(
            np.append(com_xy, self.z_c), np.append(com_vel_xy, 0.0), np.append((s_next[1] - s0[1]) / p.control_dt, 0.0)
        )
        trk = self.tracker.solve(t, q, v, lin, com_ref, self.plan, self._nu_dot)
        t2 = time.perf_counter()
        self._nu_dot, self._zmp = trk.nu_dot, s_next[2].copy()
        ok = lip.sol.ok and trk.sol.ok
        self.iterations += 1
        self.failures += int(not ok)
        solve_ms = lip.sol.solve_ms + trk.sol.solve_ms
        lo, hi = self.plan.zmp_box(np.array([t]))
        return MPCOutput(
            joint_acc=trk.nu_dot[6:].copy(),
            nu_dot=trk.nu_dot.copy(),
            status=_status(lip.sol, trk.sol),
            ok=ok,
            iterations=lip.sol.iterations + trk.sol.iterations,
            feasibility_margin=region.margin(x_u),
            f=x_u,
            f_min=region.f_min,
            f_max=region.f_max,
            zmp_pred=s0[2].copy(),
            zmp_box=(lo[0], hi[0]),
            zmp_box_turned=tuple(x[0] for x in self.plan.zmp_box_turned(np.array([t]))),
            timings_ms={"linearize": 1e3 * (t1 - t0), "assemble": 1e3 * (t2 - t1) - solve_ms, "solve": solve_ms},
            task_errors=trk.errors,
            active={
                "zmp": _active(lip.qp, lip.U.T.reshape(-1), *self.lip.blocks["zmp"]),
                "joint_limits": _active(trk.qp, trk.nu_dot, *self.tracker.blocks.get("joint_limits", (0, 0))),
            },
            qp=lip.qp if (keep_qp or not lip.sol.ok) else (trk.qp if not trk.sol.ok else None),
        )


def _status(lip: QPSolution, trk: QPSolution) -> str:
    """OSQP's status; failed solves are named after "fallback:" (the previous command is reused)."""
    failed = [f"{name}:{s.status}" for name, s in (("lip", lip), ("tracker", trk)) if not s.ok]
    return "fallback:" + ",".join(failed) if failed else (lip.status if lip.status != "solved" else trk.status)


def _active(qp: QP, x: np.ndarray, a: int, b: int, tol: float = 1e-6) -> int:
    """Number of inequality rows a..b of ``qp`` at a bound for ``x``."""
    Ax = qp.A[a:b] @ x
    ineq = qp.lo[a:b] < qp.hi[a:b]
    return int((ineq & ((Ax - qp.lo[a:b] < tol) | (qp.hi[a:b] - Ax < tol))).sum())
