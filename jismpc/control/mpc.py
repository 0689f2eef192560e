"""JIS-MPC (paper Sect. III-VI): one condensed QP over generalized accelerations per control step.

Decision variables ``w = (nu_dot^k, ..., nu_dot^{k+C-1})``. Every task is predicted with the
double integrator (7)-(8) linearized along the auxiliary trajectory (the previous solution,
shifted by one control period and re-integrated from the measured state), and condensed by
the C++ core. The controller never touches a simulator: state in, joint accelerations out.

    mpc = JISMPC(robot, plan)
    out = mpc.step(t, q, v)            # out.joint_acc -> the robot's acceleration-controlled joints
"""

from __future__ import annotations

import time
from dataclasses import asdict
from types import ModuleType

import numpy as np
import pinocchio as pin

from jismpc import checks
from jismpc.control import anchoring, torso
from jismpc.control.blocking import MoveBlocking
from jismpc.control.contacts import ContactRows, _sole_pose, _strike_reference, _without
from jismpc.control.controller import ControllerStatus, Restart
from jismpc.control.deadline import Deadline
from jismpc.control.feasibility import CentroidalFeasibility
from jismpc.control.feasibility import kernels as kernels_of
from jismpc.control.foot_damping import ankle_accelerations, ankle_columns
from jismpc.control.heel_off import long_strides
from jismpc.control.layout import QPLayout
from jismpc.control.params import (  # noqa: F401  (re-exported: jismpc.control.mpc is where users find them)
    FEET,
    PREDICTIONS,
    QP_SOLVERS,
    MPCOutput,
    MPCParams,
    joint_weights,
)
from jismpc.control.qp import QP
from jismpc.control.solvers import make_solver
from jismpc.control.targets import PlanTargets
from jismpc.control.timed_kernels import TimedKernels
from jismpc.control.zmp_height import constant_height_terms
from jismpc.control.zmp_rows import ZMPRows, turned_box_rows
from jismpc.errors import ConfigError
from jismpc.plan.footstep_plan import FootstepPlan
from jismpc.plan.velocity import VelocityControl
from jismpc.reference import angular_momentum_zmp_gains


class JISMPC(Restart, VelocityControl, PlanTargets, QPLayout, ContactRows, ZMPRows, MoveBlocking, Deadline):
    """Joint-Level IS-MPC for a :class:`~jismpc.model.robot.Robot` walking a :class:`~jismpc.plan.footstep_plan.FootstepPlan`."""

    def __init__(
        self,
        robot,
        plan,
        params: MPCParams | None = None,
        com_height: float | None = None,
        kernels: ModuleType | None = None,  # the C++ core (None) or its NumPy twin (jismpc.reference): tests
    ):
        from jismpc.model.robot import Robot  # lazy: robot.py's presets import MPCParams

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
        self.k = TimedKernels(kernels_of(kernels))
        self.nv, self.nj = robot.nv, robot.nj
        self.n = p.C * self.nv
        self.feas = CentroidalFeasibility(p.C, p.H, p.delta, self.z_c, kernels)
        self.eta = self.feas.eta
        self.Psi, self.Psi_v = self.k.prediction_matrices(p.C, p.delta)
        self.K_f = np.asfortranarray(self.feas.a * self.Psi + self.feas.b * self.Psi_v)
        # (17)'s feedback: the sole's height, roll and pitch to the ground plane; not its x, y, yaw (a sole
        # held by friction cannot follow that feedback, and the base would accelerate otherwise than planned)
        gains = np.array([0.0, 0.0, params.contact_gain, params.contact_gain, params.contact_gain, 0.0])
        self._contact_gains = np.tile(gains, params.C)
        self.g_lx, self.g_ly = angular_momentum_zmp_gains(robot.mass)
        self._constant_terms = constant_height_terms(p.C, self.eta, (self.g_ly, self.g_lx))
        self._M_lower = self.feas.M + np.eye(p.C) / self.eta**2  # M's strictly lower part: x_c^i from the accelerations
        self.q_ref = robot.q0[7:].copy()
        self._data_Ig = robot.model.createData()  # jismpc.control.torso.momentum_references' ccrba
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
        if p.foot_damping is not None:  # the ankle joints of each sole (jismpc.control.foot_damping)
            self._ankles = {tag: ankle_columns(robot, s) for tag, s in (("lf", "left_sole"), ("rf", "right_sole"))}
        self._layout()
        self._blocking()
        self._reset_state()

    def _reset_state(self) -> None:
        """What a walk changes: the solver's warm start, the previous solution, the soles' contact memory,
        the counters (at construction, and by :meth:`reset`)."""
        p = self.params
        # blocked: a row touches a group where it touches one of its nodes
        mask = self._A_mask if self._N is None else self._group_columns(self._A_mask) > 0
        self._solver = make_solver(p.qp_solver, p.qp_settings, **({"A_mask": mask} if p.qp_solver == "osqp" else {}))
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
            pos += anchoring.defect(
                self.Psi,
                lin.J_torso,
                lin.d_torso,
                w_bar,
                pos,
                anchoring.orientation_errors(anchor.torso_rot, R_ref[1:]),
            )
        else:
            pos -= tg["torso"]["turn"]
        self._lsq(H, g, self.Psi, lin.J_torso, lin.d_torso, pos, self._W["torso"])
        prints = {
            foot: self._footprints(foot, lin, tag, tg["feet"][foot], tg["contact"][foot])
            for foot, tag in zip(FEET, ("lf", "rf"))
        }
        edges = self._edge_pitches(t) if p.heel_off is not None else None
        pivots = self._pivot_nodes(tg, prints, edges)
        r0 = {}
        for foot, tag in zip(FEET, ("lf", "rf")):
            ref = tg["feet"][foot]
            r0[tag] = _sole_pose(lin, tag, ref["yaw"][0])
            J, d = getattr(lin, f"{tag}_J"), getattr(lin, f"{tag}_d")
            pos, vel = k.free_evolution(r0[tag], J[0] @ v, C, p.delta)
            self._sole_prediction(anchor, tag, J, d, ref["yaw"], pos, vel)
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
            dz = anchoring.defect(
                self.Psi, lin.J_com[:, 2:3], lin.d_com[:, 2:3], w_bar, pos, anchor.com[:, 2:3] - self.z_c
            )[:, 0]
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
        f_min, f_max, f_now, margin = self.feas.now(tg["lo"], tg["hi"], tg["z_ref"], p.C + 1, com_xy, com_vel_xy)
        defects = None  # the CoM's (position, velocity, height) at the nodes
        if anchor is not None:  # measured from the model's CoM, applied from the (filtered) com_xy
            fp, fv = k.free_evolution(lin.com[0, :2], lin.com_vel[0, :2], C, p.delta)
            defects = (
                anchoring.defect(self.Psi, Jxy, dxy, w_bar, fp, anchor.com[:, :2]),
                anchoring.defect(self.Psi_v, Jxy, dxy, w_bar, fv, anchor.com_vel[:, :2]),
                dz,
            )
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
        H[np.diag_indices(self.n)] += p.w_acc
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
        A[a:b], lo[a:b], hi[a:b] = turned_box_rows(P_z, p_z, tg["box"])
        for foot, tag in zip(FEET, ("lf", "rf")):
            a, b = self._blocks[f"contact_{foot}"]
            A[a:b], rhs = self._contact_rows(lin, v, tag, prints[foot], anchor)
            on = np.repeat(tg["hard"][foot][1:], 6)
            lo[a:b] = np.where(on, rhs, -np.inf)
            hi[a:b] = np.where(on, rhs, np.inf)
            for edge, nodes in pivots[foot].items():
                if nodes:
                    self._pivot_rows(
                        lin, v, tag, prints[foot], edge, nodes, edges[foot][edge], A[a:b], lo[a:b], hi[a:b]
                    )
        if p.joint_limits:
            a, b = self._blocks["joint_limits"]
            A[a:b] = self._P_q
            pos, _ = k.free_evolution(q[7:], v[6:], C, p.delta)
            lo[a:b] = (self.robot.q_min[None, :] - pos).reshape(-1)
            hi[a:b] = (self.robot.q_max[None, :] - pos).reshape(-1)
        names = tuple(self._blocks)
        qp = QP(H, g, A, lo, hi, names, tuple(self._blocks[nm] for nm in names))
        # a sole heel-off turns on an edge at the first node is tilted by plan: foot damping leaves it alone
        edged = {tag: any(0 in nodes for nodes in pivots[foot].values()) for foot, tag in zip(FEET, ("lf", "rf"))}
        extra = dict(
            f=f_now, f_min=f_min[0], f_max=f_max[0], margin=margin, P_z=P_z, p_z=p_z, errors=errors, edged=edged
        )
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

    def condensed_qp(self) -> QP:
        """The paper's condensed QP of the last iteration."""
        if self._last_qp is None:
            raise ConfigError("condensed_qp: no iteration has run yet")
        return self._last_qp

    def status(self) -> ControllerStatus:
        """The counters so far and the settings a run report names (jismpc.control.controller.Controller)."""
        p = self.params
        return ControllerStatus(
            iterations=self.iterations,
            qp_failures=self.failures,
            deadline_misses=self.deadline_misses,
            fallbacks=self.fallbacks,
            pivot_nodes=self.pivot_nodes,
            settings=dict(
                qp_solver=p.qp_solver,
                zmp_height=p.zmp_height,
                heel_off=None if p.heel_off is None else asdict(p.heel_off),
            ),
        )

    # ------------------------------------------------------------------ the iteration
    def step(
        self,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        com_xy: np.ndarray | None = None,
        com_vel_xy: np.ndarray | None = None,
        keep_qp: bool = False,
    ) -> MPCOutput:
        """One MPC iteration at time ``t`` from the measured ``(q, v)`` (Pinocchio convention).

        ``com_xy``/``com_vel_xy``: the filtered CoM (x, y) state when an estimator runs; by
        default the model's CoM at ``(q, v)``.
        """
        t = self._plan_time(t)
        p = self.params
        q, v, com_xy, com_vel_xy = checks.measured_state(self.robot.nq, self.nv, q, v, com_xy, com_vel_xy)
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
        self._last = (t, q, v, lin, com_xy, com_vel_xy, tg)
        self._w_shift = w_shift
        self._last_qp, extra = self._assemble(t, q, v, lin, com_xy, com_vel_xy, tg)
        solved = self._last_qp  # the QP the solver gets: with blocking, the one over the groups
        if self._N is None:
            t2 = time.perf_counter()

            def solve():
                return self._solver.solve_qp(solved, w_shift.reshape(-1), self._y)
        else:
            solved = self._blocked(self._last_qp)
            t2 = time.perf_counter()

            def solve():
                sol = self._solver.solve_qp(solved, w_shift[self._first].reshape(-1), self._y)
                if sol.ok:  # back to one acceleration per node
                    sol.x = (self._N @ sol.x.reshape(-1, self.nv)).reshape(-1)
                return sol

        sol, stopped = self._solve_in_time(solve, 1e3 * (t2 - t0))
        t3 = time.perf_counter()
        self.iterations += 1
        w = self._accept(sol, w_shift, stopped)
        self.deadline_misses += (
            bool(p.deadline_ms) and self.iterations > 1 and 1e3 * (time.perf_counter() - t0) > p.deadline_ms
        )
        timings = {
            "linearize": 1e3 * (t1 - t0),
            "assemble": 1e3 * self.k.seconds,
            "solve": 1e3 * (t3 - t2),
            "other": 1e3 * (t2 - t1 - self.k.seconds),
        }
        zmp = extra["P_z"][[0, self.params.C]] @ w.reshape(-1) + extra["p_z"][[0, self.params.C]]
        n_act = self._active(self._last_qp.A, self._last_qp.lo, self._last_qp.hi, self._blocks, w.reshape(-1))
        # a failed QP as solved (jismpc diagnose judges the blocked one: blocking can make it infeasible where the
        # full QP is not); a kept one (keep_qp) as assembled
        qp = solved if not sol.ok else (self._last_qp if keep_qp else None)
        nu_dot = w[0].copy()
        if p.foot_damping is not None:  # a landed sole on its edge: the ankle turns it back flat
            for tag in ("lf", "rf"):
                if self._landed[tag] and not extra["edged"][tag]:
                    ankle = self._ankles[tag]
                    R, J = getattr(lin, f"{tag}_rot")[0], getattr(lin, f"{tag}_J")[0]
                    nu_dot[ankle] += ankle_accelerations(p.foot_damping, R, J, v, ankle)
        return MPCOutput(
            joint_acc=nu_dot[6:].copy(),
            nu_dot=nu_dot,
            status=sol.status if sol.ok else f"fallback:{sol.status}",
            ok=sol.ok,
            iterations=sol.iterations,
            feasibility_margin=extra["margin"],
            f=extra["f"],
            f_min=extra["f_min"],
            f_max=extra["f_max"],
            zmp_pred=zmp,
            zmp_box=(tg["lo"][0].copy(), tg["hi"][0].copy()),
            zmp_box_turned=(float(tg["box"][0][0]), tg["box"][1][0].copy(), tg["box"][2][0].copy()),
            timings_ms=timings,
            task_errors=extra["errors"],
            active=n_act,
            qp=qp,
            l=lin.l[0].copy(),
            w=w.copy(),
            polished=sol.polished,
        )
