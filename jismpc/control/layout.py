"""The rows of JIS-MPC's QP: its constraint blocks (stability, ZMP, each foot's contact, joint limits) and the finer
row groups :func:`jismpc.control.diagnosis.diagnose` names."""

from __future__ import annotations

import numpy as np

from jismpc.control.params import FEET


class QPLayout:
    """The QP's row blocks (a mixin of :class:`jismpc.control.mpc.JISMPC`)."""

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

    def row_groups(self) -> dict[str, np.ndarray]:
        """Finer row groups of :meth:`condensed_qp`, for :func:`jismpc.control.diagnosis.diagnose`: each
        foot's contact rows at each node, each joint's limits at every node, all limits at each node."""
        C, nj = self.params.C, self.nj
        groups = {}
        for foot in FEET:
            a, _ = self._blocks[f"contact_{foot}"]
            groups.update({f"contact_{foot} at node {i + 1}": a + 6 * i + np.arange(6) for i in range(C)})
        if self.params.joint_limits:
            a, _ = self._blocks["joint_limits"]
            groups.update(
                {f"limits of {name}": a + j + nj * np.arange(C) for j, name in enumerate(self.robot.joint_names)}
            )
            groups.update({f"joint limits at node {i + 1}": a + nj * i + np.arange(nj) for i in range(C)})
        return groups
