"""Move blocking (``MPCParams.blocking``): the condensed QP solved over groups of accelerations, each held over its
nodes, ``w = B w_b`` with ``B = N kron I_nv``."""

from __future__ import annotations

import numpy as np

from jismpc.control.params import FEET
from jismpc.control.qp import QP


class MoveBlocking:
    """The blocked QP of JIS-MPC (a mixin of :class:`jismpc.control.mpc.JISMPC`)."""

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
