"""The ZMP rows (10)-(11) of JIS-MPC's QP: the ZMP as ``P_z w + p_z`` at the nodes, with the CoM at its height target
(the paper's) or moving vertically (``zmp_height="varying"``, jismpc.control.zmp_height)."""

from __future__ import annotations

import numpy as np

from jismpc.control.zmp_height import varying_height_terms


def turned_box_rows(P_z: np.ndarray, p_z: np.ndarray, box) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(10) in the feet's frames: the ZMP ``x_z^i = P_z w + p_z`` (x rows, then y rows) inside the box turned by
    psi_i, ``lo_i <= R(psi_i)^T x_z^i <= hi_i``, as rows ``A w`` in [lo, hi] (the box's x axis, then its y);
    ``box`` = (psi (C,), lo (C, 2), hi (C, 2)) (jismpc.plan.footstep_plan.FootstepPlan.zmp_box_turned). At psi = 0
    they are the world-aligned rows."""
    psi, lo, hi = box
    C = psi.size
    c, s = np.cos(psi), np.sin(psi)
    Px, Py, px, py = P_z[:C], P_z[C:], p_z[:C], p_z[C:]
    A = np.vstack([c[:, None] * Px + s[:, None] * Py, c[:, None] * Py - s[:, None] * Px])
    r = np.concatenate([c * px + s * py, c * py - s * px])
    return A, lo.T.reshape(-1) - r, hi.T.reshape(-1) - r


class ZMPRows:
    """(11) for JIS-MPC (a mixin of :class:`jismpc.control.mpc.JISMPC`)."""

    def _zmp_terms(self, lin):
        """The ZMP's terms in (11) this iteration (:mod:`jismpc.control.zmp_height`)."""
        if self.params.zmp_height == "varying":
            return varying_height_terms(lin, self._w_shift, (self.g_ly, self.g_lx))
        return self._constant_terms

    def _zmp_rows(self, lin, com_xy, com_vel_xy, defects=None) -> tuple[np.ndarray, np.ndarray]:
        """(11) for x then y: ``X_z = M Xddot_c + M_l Ldot + mu`` as ``P_z w + p_z`` (2C rows); with
        ``zmp_height="varying"`` M's diagonal, M_l and mu per node, and the CoM height's terms. ``defects``:
        the anchored prediction's CoM (position, velocity, height) defects at the nodes (jismpc.control.anchoring)."""
        p, C = self.params, self.params.C
        k, terms, varying = self.k, self._zmp_terms(lin), self.params.zmp_height == "varying"
        if varying:
            S = self._M_lower
            Jz, dz = np.ascontiguousarray(lin.J_com[:, 2:3]), np.ascontiguousarray(lin.d_com[:, 2:3])
            mu_z = k.zmp_free(lin.com[0, 2], lin.com_vel[0, 2], C, p.delta)
        Ps, ps = [], []
        for axis, l_row in enumerate((1, 0)):
            M = np.asfortranarray(S + np.diag(terms.k_acc[axis])) if varying else self.feas.M
            P, pc = k.condense(
                M,
                np.ascontiguousarray(lin.J_com[:, axis : axis + 1]),
                np.ascontiguousarray(lin.d_com[:, axis : axis + 1]),
            )
            pc = pc + k.zmp_free(com_xy[axis], com_vel_xy[axis], C, p.delta) + terms.k_0[axis]
            if varying:  # k_z z_c + k_zdd zddot_c, z_c^i = mu_z^i + (S Zddot_c)^i
                Pz, pz = k.condense(
                    np.asfortranarray(terms.k_z[axis][:, None] * S + np.diag(terms.k_zdd[axis])), Jz, dz
                )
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
