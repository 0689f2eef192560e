"""The lifted (sparse, non-condensed) form of the JIS-MPC QP, for OSQP.

The same problem as the condensed QP of :mod:`jismpc.control.mpc` (the paper's), with the predicted
task states kept as variables and tied to the accelerations by the double integrator (7)-(9),
one banded row per state, so that the Hessian is (block-)diagonal and every row is local in time:

    x = (nu_dot^k .. nu_dot^{k+C-1} | V^{k+1} .. V^{k+C} | P^{k+1} .. P^{k+C} | Z^k .. Z^{k+C-1})

``V``: velocities of the tasks (torso, soles, CoM, joints) and the angular momentum l;
``P``: positions of the same tasks but l; ``Z``: the ZMP (x, y). Rows:

- dynamics (7), (9): ``V^{i+1} - V^i - delta J_i nu_dot^i = delta d_i`` and
  ``P^{i+1} - P^i - delta/2 (V^i + V^{i+1}) = 0`` (= delta V^i + delta^2/2 (J_i nu_dot^i + d_i));
- ZMP definition (11): ``Z^i = x_c^i - Xddot_c^i / eta^2 + M_l Ldot^i`` with
  ``Xddot_c^i = (Xdot_c^{i+1} - Xdot_c^i) / delta`` and ``Ldot^i = (l^{i+1} - l^i) / delta``; with
  ``zmp_height="varying"`` the terms of :mod:`jismpc.control.zmp_height`, the CoM height's among them;
- stability (15): ``x_c^{k+C} + xdot_c^{k+C} / eta = x~_u^{k+C}``;
- ZMP box (12) on Z; contact (17) on the soles' V and P (bounds +-inf off contact, so the
  pattern never changes); joint limits on the joints' P.

Only the ``-delta J_i`` entries of A change from one iteration to the next (filled by the core's
``lifted_dynamics``), and the ZMP definition's with a varying height, with q, l and u; P is constant
for a controller.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from jismpc.control.zmp_height import ZMP_HEIGHTS, ZMPTerms, constant_height_terms
from jismpc.errors import ConfigError

# Rows of the stacked task (m_all of them): positions and velocities for all but l (velocity only).
TASK_ROWS = ("torso", "lf", "rf", "com", "joints", "l")


@dataclass(frozen=True)
class LiftedSpec:
    """What fixes the pattern and the constant values of the lifted QP for one controller."""

    C: int
    nv: int
    nj: int
    delta: float
    eta: float
    masks: dict[str, np.ndarray]  # structural nonzeros (rows, nv) of each task's Jacobian, TASK_ROWS order
    W_pos: np.ndarray  # (C, m_pos) weights on P^{k+1..k+C}
    W_vel: np.ndarray  # (C, m_all) weights on V^{k+1..k+C}
    w_acc: float  # W_nu_dot
    w_f: float
    f_map: tuple[float, float]  # f = a x_c + b xdot_c (Sect. VI-A)
    zmp_gains: tuple[float, float]  # M_ly, M_lx of (11) (docs/design.md, "Corrections")
    contact_gains: np.ndarray  # (6,) the feedback gains of (17)
    track: str  # "feasibility" or "zmp"
    q_limits: tuple[np.ndarray, np.ndarray] | None  # (q_min, q_max), None: no joint-limit rows
    zmp_height: str = "constant"  # "varying": (11)'s values per iteration, with the CoM height's terms


class LiftedQP:
    """Pattern, constant values and per-iteration values of the lifted QP."""

    def __init__(self, spec: LiftedSpec):
        self.spec = s = spec
        self.rows = {name: s.masks[name].shape[0] for name in TASK_ROWS}
        starts = np.cumsum([0] + [self.rows[name] for name in TASK_ROWS])
        self.task = {name: slice(int(starts[i]), int(starts[i + 1])) for i, name in enumerate(TASK_ROWS)}
        self.m_all = int(starts[-1])
        self.m_pos = self.task["l"].start
        self.mask = np.vstack([s.masks[name] for name in TASK_ROWS]).astype(bool)
        self._bound = None  # (key, LiftedFill, J, d) of fill
        self._inputs: dict[str, np.ndarray] = {}
        if self.mask.shape != (self.m_all, s.nv):
            raise ConfigError(f"masks: expected {s.nv} columns each, got {self.mask.shape}")
        C = s.C
        self.n_nu = C * s.nv
        self.off_V = self.n_nu
        self.off_P = self.off_V + C * self.m_all
        self.off_Z = self.off_P + C * self.m_pos
        self.n = self.off_Z + 2 * C
        if s.zmp_height not in ZMP_HEIGHTS:
            raise ConfigError(f"zmp_height: expected one of {list(ZMP_HEIGHTS)}, got {s.zmp_height!r}")
        self._row_blocks()
        self._build_A()
        self._build_P()
        self.q = np.zeros(self.n)
        self.x0 = np.zeros(self.n)  # the warm start written by fill()
        self.lo, self.hi = np.full(self.m, -np.inf), np.full(self.m, np.inf)
        if s.q_limits is not None:
            a, b = self.blocks["joint_limits"]
            self.lo[a:b], self.hi[a:b] = np.tile(s.q_limits[0], C), np.tile(s.q_limits[1], C)

    # ------------------------------------------------------------------ indices
    def V(self, i, r):
        """Variable index of the velocity state r at node k+1+i."""
        return self.off_V + np.asarray(i) * self.m_all + r

    def P(self, i, r):
        """Variable index of the position state r at node k+1+i."""
        return self.off_P + np.asarray(i) * self.m_pos + r

    def Z(self, i, axis):
        """Variable index of the ZMP (axis 0: x, 1: y) at node k+i."""
        return self.off_Z + 2 * np.asarray(i) + axis

    def _row_blocks(self) -> None:
        s, C = self.spec, self.spec.C
        sizes = [
            ("velocity", C * self.m_all),
            ("position", C * self.m_pos),
            ("zmp_definition", 2 * C),
            ("stability", 2),
            ("zmp", 2 * C),
            ("contact_left", 6 * C),
            ("contact_right", 6 * C),
        ]
        if s.q_limits is not None:
            sizes.append(("joint_limits", C * s.nj))
        starts = np.cumsum([0] + [n for _, n in sizes])
        self.blocks = {name: (int(starts[i]), int(starts[i + 1])) for i, (name, _) in enumerate(sizes)}
        self.m = int(starts[-1])

    # ------------------------------------------------------------------ constant pattern
    def _build_A(self) -> None:
        """The pattern of A in CSC order: the nu_dot columns first (the only values that change)."""
        s, C, m_all, m_pos = self.spec, self.spec.C, self.m_all, self.m_pos
        rows, cols, vals = [], [], []

        def add(r, c, v):
            r, c = np.broadcast_arrays(np.asarray(r), np.asarray(c))
            rows.append(r.ravel())
            cols.append(c.ravel())
            vals.append(np.broadcast_to(np.asarray(v, dtype=float), r.shape).ravel())

        # -delta J_i at rows (i, r), columns (i, c): in the order lifted_dynamics writes them
        c_idx, r_idx = np.nonzero(self.mask.T)
        i = np.arange(C)[:, None]
        add(i * m_all + r_idx, i * s.nv + c_idx, np.nan)
        self.nnz_nu = C * r_idx.size
        nodes = np.arange(C)[:, None]
        later = np.arange(C - 1)[:, None]
        every = np.arange(m_all)[None, :]
        pos = np.arange(m_pos)[None, :]
        v0, p0 = self.blocks["velocity"][0], self.blocks["position"][0]
        # dynamics, velocity rows: +V^{i+1} - V^i
        add(v0 + nodes * m_all + every, self.V(nodes, every), 1.0)
        add(v0 + (later + 1) * m_all + every, self.V(later, every), -1.0)
        # dynamics, position rows: +P^{i+1} - P^i - delta/2 (V^i + V^{i+1})
        add(p0 + nodes * m_pos + pos, self.P(nodes, pos), 1.0)
        add(p0 + (later + 1) * m_pos + pos, self.P(later, pos), -1.0)
        add(p0 + nodes * m_pos + pos, self.V(nodes, pos), -s.delta / 2)
        add(p0 + (later + 1) * m_pos + pos, self.V(later, pos), -s.delta / 2)
        # ZMP definition (11): Z^i - x^i - (k_acc (xdot^{i+1} - xdot^i) + k_l (l^{i+1} - l^i)) / delta
        # [- k_z z^i - k_zdd (zdot^{i+1} - zdot^i) / delta] = k_0 (node k: its known states on the right)
        z0, com, l = self.blocks["zmp_definition"][0], self.task["com"].start, self.task["l"].start
        varying = s.zmp_height == "varying"
        self._zmp_entries = {}  # (name, axis) -> entry indices, for fill's values with a varying height
        for axis, l_row in enumerate((1, 0)):
            now, prev = z0 + 2 * nodes + axis, z0 + 2 * (later + 1) + axis
            add(now, self.Z(nodes, axis), 1.0)
            add(prev, self.P(later, com + axis), -1.0)
            groups = [
                ("acc", now, self.V(nodes, com + axis)),
                ("acc_prev", prev, self.V(later, com + axis)),
                ("l", now, self.V(nodes, l + l_row)),
                ("l_prev", prev, self.V(later, l + l_row)),
            ]
            if varying:
                groups += [
                    ("zdd", now, self.V(nodes, com + 2)),
                    ("zdd_prev", prev, self.V(later, com + 2)),
                    ("z", prev, self.P(later, com + 2)),
                ]
            for name, r, c in groups:
                first = sum(x.size for x in rows)
                add(r, c, np.nan)
                self._zmp_entries[name, axis] = np.arange(first, first + np.broadcast(r, c).size)
        # stability (15): x^{k+C} + xdot^{k+C} / eta
        st = self.blocks["stability"][0]
        for axis in range(2):
            add(st + axis, self.P(C - 1, com + axis), 1.0)
            add(st + axis, self.V(C - 1, com + axis), 1.0 / s.eta)
        # ZMP box (10) on Z, turned with the feet: rows (i, box axis r), columns Z(i, axis), values R(psi_i)^T
        first = sum(x.size for x in rows)
        add(
            self.blocks["zmp"][0] + 2 * nodes[:, :, None] + np.arange(2)[None, :, None],
            self.Z(nodes[:, :, None], np.arange(2)[None, None, :]),
            np.nan,
        )
        self._box_entries = np.arange(first, first + 4 * C)  # in (i, r, axis) order
        # contact (17): V + gain P per sole row
        six = np.arange(6)[None, :]
        for foot, tag in (("left", "lf"), ("right", "rf")):
            row = self.blocks[f"contact_{foot}"][0] + 6 * nodes + six
            add(row, self.V(nodes, self.task[tag].start + six), 1.0)
            add(row, self.P(nodes, self.task[tag].start + six), s.contact_gains[None, :])
        if s.q_limits is not None:
            joints = np.arange(s.nj)[None, :]
            add(
                self.blocks["joint_limits"][0] + nodes * s.nj + joints,
                self.P(nodes, self.task["joints"].start + joints),
                1.0,
            )
        rows, cols, vals = (np.concatenate(x) for x in (rows, cols, vals))
        tags = np.arange(1, rows.size + 1, dtype=float)  # where each entry lands in CSC order
        A = sp.csc_matrix((tags, (rows, cols)), shape=(self.m, self.n))
        A.sort_indices()
        if A.nnz != rows.size:
            raise AssertionError("lifted A: duplicate entries")
        order = A.data.astype(np.int64) - 1
        if not np.array_equal(order[: self.nnz_nu], np.arange(self.nnz_nu)):
            raise AssertionError("lifted A: the nu_dot columns are not first in CSC order")
        self._csc_of = np.empty_like(order)
        self._csc_of[order] = np.arange(order.size)  # entry index -> its place in CSC order
        A.data = vals[order]
        self.A = A
        self.Ax = A.data  # values in CSC order; [:nnz_nu] rewritten every iteration
        self._write_zmp_terms(constant_height_terms(s.C, s.eta, s.zmp_gains))  # (11)'s, until set otherwise
        self._write_box_yaw(np.zeros(C))

    def set_zmp_terms(self, terms: ZMPTerms) -> None:
        """(11)'s terms (2, C) at k..k+C-1 into the ZMP definition's entries of A (``zmp_height="varying"``)."""
        if self.spec.zmp_height != "varying":
            raise ConfigError("set_zmp_terms: this pattern has (11)'s constant values (zmp_height='constant')")
        if terms.k_acc.shape != (2, self.spec.C):
            raise ConfigError(f"set_zmp_terms: expected terms of shape (2, {self.spec.C}), got {terms.k_acc.shape}")
        self._write_zmp_terms(terms)

    def _write_box_yaw(self, psi: np.ndarray) -> None:
        """(10)'s rows R(psi_i)^T Z^i: the box's yaw (C,) at k..k+C-1 into A's values."""
        c, s = np.cos(psi), np.sin(psi)
        self.Ax[self._csc_of[self._box_entries]] = np.stack([c, s, -s, c], axis=1).reshape(-1)

    def _write_zmp_terms(self, terms: ZMPTerms) -> None:
        d = self.spec.delta
        values = {"acc": -terms.k_acc / d, "l": -terms.k_l / d, "zdd": -terms.k_zdd / d}
        for (name, axis), entries in self._zmp_entries.items():
            if name == "z":
                value = -terms.k_z[axis, 1:]
            elif name.endswith("_prev"):
                value = -values[name[:-5]][axis, 1:]
            else:
                value = values[name][axis]
            self.Ax[self._csc_of[entries]] = value
        self.terms = terms

    def zmp_rhs0(self, rd0: np.ndarray, p0: np.ndarray) -> np.ndarray:
        """The right side of (11)'s rows at k (2,): its terms in the states at k (``rd0``, ``p0``)."""
        t, d, com, l = self.terms, self.spec.delta, self.task["com"].start, self.task["l"].start
        out = np.empty(2)
        for axis, l_row in enumerate((1, 0)):
            out[axis] = (
                t.k_0[axis, 0]
                + p0[com + axis]
                - t.k_acc[axis, 0] * rd0[com + axis] / d
                + t.k_z[axis, 0] * p0[com + 2]
                - t.k_zdd[axis, 0] * rd0[com + 2] / d
                - t.k_l[axis, 0] * rd0[l + l_row] / d
            )
        return out

    def _build_P(self) -> None:
        """The constant Hessian (upper triangle): weights on nu_dot, V, P, Z; the f term couples (x, xdot)."""
        s, C = self.spec, self.spec.C
        diag = np.zeros(self.n)
        diag[: self.n_nu] = s.w_acc
        diag[self.off_V : self.off_P] = s.W_vel.reshape(-1)
        diag[self.off_P : self.off_Z] = s.W_pos.reshape(-1)
        rows, cols, vals = [np.arange(self.n)], [np.arange(self.n)], [diag]
        com, nodes = self.task["com"].start, np.arange(C)
        a, b = s.f_map
        if s.track == "feasibility":
            for axis in range(2):
                Pi, Vi = self.P(nodes, com + axis), self.V(nodes, com + axis)
                diag[Pi] += s.w_f * a * a
                diag[Vi] += s.w_f * b * b
                rows.append(Vi)  # V comes before P: (V, P) is in the upper triangle
                cols.append(Pi)
                vals.append(np.full(C, s.w_f * a * b))
        else:
            diag[self.off_Z :] += s.w_f
        self.P_matrix = sp.csc_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(self.n, self.n)
        )
        self.P_matrix.sort_indices()

    # ------------------------------------------------------------------ per-iteration values
    def fill(
        self,
        kernels,
        J,
        d,
        rd0,
        p0,
        w,
        *,
        zmp0,
        tail,
        box,
        contacts,
        targets_pos,
        targets_vel,
        f_center=None,
        zmp_center=None,
    ) -> None:
        """Write this iteration's values of A (the -delta J_i), q, l and u in place, and the warm start ``x0``.

        ``J`` (C, m_all, nv), ``d`` (C, m_all): the stacked task Jacobians and drifts; ``rd0``
        (m_all,), ``p0`` (m_pos,): the tasks' velocities and positions at k; ``w`` (C, nv): the
        accelerations of the warm start (:meth:`states`); ``zmp0`` (2,): the constant part of Z^k
        (:meth:`zmp_rhs0`: x_c + xdot_c/(delta eta^2) - M_l l / delta at k, constant height); ``tail`` (2,);
        ``box`` = (psi (C,), lo, hi (C, 2)), the ZMP box turned with the feet (``R(psi)^T Z`` in [lo, hi]); ``contacts`` = {foot: (on (C,), rhs (C, 6))};
        ``targets_pos`` (C, m_pos), ``targets_vel`` (C, m_all); ``f_center`` (C, 2) at k+1..k+C
        (feasibility tracking) or ``zmp_center`` (C, 2) at k..k+C-1 (ZMP tracking). With
        ``zmp_height="varying"``, :meth:`set_zmp_terms` first (``zmp0`` is :meth:`zmp_rhs0`'s). The arithmetic
        over every state is the core's ``lifted_fill``; the few scalars left are set here.
        """
        s, lo, hi, q, x0 = self.spec, self.lo, self.hi, self.q, self.x0
        (va, vb), (pa, pb) = self.blocks["velocity"], self.blocks["position"]
        V, P = x0[self.off_V : self.off_P], x0[self.off_P : self.off_Z]
        fill = self._filler(kernels, J, d)
        for name, value in (
            ("rd0", rd0),
            ("p0", p0),
            ("w", w),
            ("target_pos", targets_pos),
            ("target_vel", targets_vel),
        ):
            np.copyto(self._inputs[name], value)
        fill()
        hi[va:vb], hi[pa:pb] = lo[va:vb], lo[pa:pb]
        x0[: self.n_nu] = w.reshape(-1)
        x0[self.off_Z :] = self._zmp_states(V.reshape(s.C, -1), P.reshape(s.C, -1), rd0, zmp0).reshape(-1)
        a, b = self.blocks["zmp_definition"]
        lo[a:b] = self.terms.k_0.T.reshape(-1)
        lo[a : a + 2] = zmp0
        hi[a:b] = lo[a:b]
        a, b = self.blocks["stability"]
        lo[a:b] = hi[a:b] = tail
        a, b = self.blocks["zmp"]
        self._write_box_yaw(box[0])
        lo[a:b], hi[a:b] = box[1].reshape(-1), box[2].reshape(-1)
        for foot, (on, rhs) in contacts.items():
            a, b = self.blocks[f"contact_{foot}"]
            on6 = np.repeat(on, 6)
            lo[a:b] = np.where(on6, rhs.reshape(-1), -np.inf)
            hi[a:b] = np.where(on6, rhs.reshape(-1), np.inf)
        q[: self.n_nu] = 0.0
        q[self.off_Z :] = 0.0
        nodes, com = np.arange(s.C), self.task["com"].start
        if f_center is not None:
            fa, fb = s.f_map
            for axis in range(2):
                q[self.P(nodes, com + axis)] -= s.w_f * fa * f_center[:, axis]
                q[self.V(nodes, com + axis)] -= s.w_f * fb * f_center[:, axis]
        if zmp_center is not None:
            q[self.off_Z :] = -s.w_f * zmp_center.reshape(-1)

    def _filler(self, kernels, J, d):
        """The kernels' ``LiftedFill`` bound to J, d (the caller's, read in place), this QP's input
        buffers and its A, l, q, x0 slices; bound again when J, d or the kernels change."""
        key = (id(kernels), id(J), id(d))
        if self._bound is None or self._bound[0] != key:
            s, C = self.spec, self.spec.C
            (va, vb), (pa, pb) = self.blocks["velocity"], self.blocks["position"]
            self._inputs = dict(
                rd0=np.zeros(self.m_all),
                p0=np.zeros(self.m_pos),
                w=np.zeros((C, s.nv)),
                target_pos=np.zeros((C, self.m_pos)),
                target_vel=np.zeros((C, self.m_all)),
            )
            i = self._inputs
            args = (
                J,
                d,
                i["rd0"],
                i["p0"],
                self.mask,
                s.delta,
                i["w"],
                s.W_pos,
                s.W_vel,
                i["target_pos"],
                i["target_vel"],
            )
            out = (
                self.Ax[: self.nnz_nu],
                self.lo[va:vb],
                self.lo[pa:pb],
                self.q[self.off_P : self.off_Z],
                self.q[self.off_V : self.off_P],
                self.x0[self.off_V : self.off_P],
                self.x0[self.off_P : self.off_Z],
            )
            bind = getattr(kernels, "bind", None)  # mpc's timed kernels time each call
            fill = bind("LiftedFill", *args, out=out) if bind else kernels.LiftedFill(*args, out=out)
            self._bound = (key, fill, J, d)  # J, d kept alive: their ids stay theirs
        return self._bound[1]

    def _zmp_states(self, V, P, rd0, zmp0) -> np.ndarray:
        """Z^k..Z^{k+C-1} (C, 2) of the ZMP definition rows (11) at the task states V, P (C, m_all), (C, m_pos)."""
        t, d, com, l = self.terms, self.spec.delta, self.task["com"].start, self.task["l"].start
        dV = V - np.vstack([rd0, V[:-1]])
        Z = np.empty((self.spec.C, 2))
        for axis, l_row in enumerate((1, 0)):
            Z[:, axis] = (
                t.k_0[axis]
                + t.k_acc[axis] * dV[:, com + axis] / d
                + t.k_zdd[axis] * dV[:, com + 2] / d
                + t.k_l[axis] * dV[:, l + l_row] / d
            )
            Z[1:, axis] += P[:-1, com + axis] + t.k_z[axis, 1:] * P[:-1, com + 2]
            # node k: its states at k are in zmp0 (with k_0), the rest as above
            Z[0, axis] = (
                zmp0[axis]
                + (
                    t.k_acc[axis, 0] * V[0, com + axis]
                    + t.k_zdd[axis, 0] * V[0, com + 2]
                    + t.k_l[axis, 0] * V[0, l + l_row]
                )
                / d
            )
        return Z

    def states(self, w, J, d, rd0, p0, zmp0) -> np.ndarray:
        """The full lifted vector consistent with accelerations ``w`` (C, nv): the dynamics rows
        integrated forward (a warm start that satisfies every equality but the constraints on states)."""
        s = self.spec
        x = np.empty(self.n)
        x[: self.n_nu] = w.reshape(-1)
        acc = np.einsum("imc,ic->im", J, w) + d  # task accelerations at k..k+C-1
        V = rd0 + s.delta * np.cumsum(acc, axis=0)
        V_prev = np.vstack([rd0, V[:-1]])
        P = p0 + np.cumsum(0.5 * s.delta * (V_prev[:, : self.m_pos] + V[:, : self.m_pos]), axis=0)
        x[self.off_V : self.off_P] = V.reshape(-1)
        x[self.off_P : self.off_Z] = P.reshape(-1)
        x[self.off_Z :] = self._zmp_states(V, P, rd0, zmp0).reshape(-1)
        return x


def support_mask(model, frame_id: int, rows: int) -> np.ndarray:
    """Structural nonzeros (rows, nv) of a frame Jacobian: the columns of the joints that move the frame."""
    mask = np.zeros((rows, model.nv), dtype=bool)
    for joint in model.supports[model.frames[frame_id].parentJoint]:
        j = model.joints[joint]
        if j.idx_v >= 0:
            mask[:, j.idx_v : j.idx_v + j.nv] = True
    return mask
