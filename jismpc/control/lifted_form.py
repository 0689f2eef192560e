"""JIS-MPC's QP in its lifted (sparse) form for OSQP (``formulation="sparse"``, jismpc.control.lifted): the same tasks
and constraints as the condensed QP, with the task states as variables."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from jismpc.control import torso
from jismpc.control.contacts import _pose_errors, _sole_pose
from jismpc.control.lifted import LiftedQP, LiftedSpec, support_mask
from jismpc.control.params import FEET
from jismpc.control.qp import SparseQP
from jismpc.errors import ConfigError


class LiftedForm:
    """The lifted QP of JIS-MPC (a mixin of :class:`jismpc.control.mpc.JISMPC`)."""

    def _setup_lifted(self) -> None:
        """Pattern and constant values of the lifted QP (jismpc.control.lifted) for this robot and options."""
        p, C, nv, nj, W = self.params, self.params.C, self.nv, self.nj, self._W
        model, robot = self.robot.model, self.robot
        joints = np.zeros((nj, nv), dtype=bool)
        joints[:, 6:] = np.eye(nj, dtype=bool)
        masks = dict(
            torso=support_mask(model, robot._torso_id, 3),
            lf=support_mask(model, robot._lf_id, 6),
            rf=support_mask(model, robot._rf_id, 6),
            com=np.ones((3, nv), dtype=bool),
            joints=joints,
            l=np.ones((3, nv), dtype=bool),
        )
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
            C=C,
            nv=nv,
            nj=nj,
            delta=p.delta,
            eta=self.eta,
            masks=masks,
            W_pos=W_pos,
            W_vel=W_vel,
            w_acc=p.w_acc,
            w_f=p.w_f,
            f_map=(self.feas.a, self.feas.b),
            zmp_gains=(self.g_ly, self.g_lx),
            contact_gains=self._contact_gains[:6].copy(),
            track=p.track,
            zmp_height=p.zmp_height,
            q_limits=(self.robot.q_min, self.robot.q_max) if p.joint_limits else None,
        )
        self._lifted = L = LiftedQP(spec)
        self._J_all = np.zeros((C, L.m_all, nv))
        self._J_all[:, L.task["joints"]] = self._S
        self._d_all = np.zeros((C, L.m_all))

    def _assemble_lifted(self, q, v, lin, com_xy, com_vel_xy, tg) -> dict:
        """This iteration's values of the lifted QP (same tasks and constraints as :meth:`_assemble`)."""
        p, C, L = self.params, self.params.C, self._lifted
        task, J, d = L.task, self._J_all, self._d_all
        for name, Jt, dt in (
            ("torso", lin.J_torso, lin.d_torso),
            ("lf", lin.lf_J, lin.lf_d),
            ("rf", lin.rf_J, lin.rf_d),
            ("com", lin.J_com, lin.d_com),
            ("l", lin.A_l, lin.d_l),
        ):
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
            targets_pos[:, task[tag].start + 3 : task[tag].start + 6] = torso.turns(ref["yaw"])  # as mpc's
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
        centers = (
            dict(f_center=0.5 * (f_min[1:] + f_max[1:]))
            if p.track == "feasibility"
            else dict(zmp_center=0.5 * (tg["lo"][:C] + tg["hi"][:C]))
        )
        L.fill(
            self.k,
            J,
            d,
            rd0,
            p0,
            self._w_shift,
            zmp0=zmp0,
            tail=self.feas.tail_weights @ tg["z_ref"][C : p.H + 1],
            box=(tg["lo"][:C], tg["hi"][:C]),
            contacts=contacts,
            targets_pos=targets_pos,
            targets_vel=targets_vel,
            **centers,
        )
        x0 = L.x0.copy()
        return dict(f=f_now, f_min=f_min[0], f_max=f_max[0], margin=margin, errors=errors, x0=x0)

    def sparse_qp(self) -> SparseQP:
        """A copy of the lifted QP of the last iteration (formulation="sparse")."""
        L = self._lifted
        if L is None or self._last is None:
            raise ConfigError("sparse_qp: needs formulation='sparse' and one iteration run")
        return SparseQP(L.P_matrix, L.q.copy(), L.A.copy(), L.lo.copy(), L.hi.copy())
