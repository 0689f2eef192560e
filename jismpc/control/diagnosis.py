"""Why a QP has no solution: which of its constraints conflict.

:func:`diagnose` drops one group of rows at a time (a named block of :class:`~jismpc.control.qp.QP`, then the
finer groups inside the blocks that matter, e.g. one joint's limits at every node) and asks an LP
solver whether the rest is feasible. A block whose removal makes the QP feasible is part of the conflict;
a block without which it stays infeasible is not needed to explain it.

    qp = QP.load("runs/walk-.../qp_failure.npz")
    print(diagnose(qp).describe())
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linprog

from jismpc.control.qp import QP, invalid_data

FEASIBLE, INFEASIBLE, UNDECIDED, INVALID = "feasible", "infeasible", "undecided", "invalid data"


# HiGHS's choice (dual simplex here), then its interior point, then its dual simplex by name: on a QP of
# G1's long-step (682 rows, entries from 4e-9 to 0.54) the simplex stopped numerically where the
# interior point proved it infeasible
LP_METHODS = ("highs", "highs-ipm", "highs-ds")


def feasibility(A: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> str:
    """Is ``lo <= A x <= hi`` feasible? HiGHS (SciPy's ``linprog``) on the zero-cost LP over those rows,
    which decides it where OSQP can stop at its iteration limit: ``FEASIBLE``, ``INFEASIBLE`` or
    ``UNDECIDED`` (each of ``LP_METHODS`` failed numerically)."""
    eq = lo == hi
    upper, lower = np.isfinite(hi) & ~eq, np.isfinite(lo) & ~eq
    lp = dict(
        A_ub=np.vstack([A[upper], -A[lower]]),
        b_ub=np.concatenate([hi[upper], -lo[lower]]),
        A_eq=A[eq] if eq.any() else None,
        b_eq=lo[eq] if eq.any() else None,
        bounds=(None, None),
    )
    for method in LP_METHODS:
        verdict = {0: FEASIBLE, 2: INFEASIBLE}.get(linprog(np.zeros(A.shape[1]), method=method, **lp).status)
        if verdict is not None:
            return verdict
    return UNDECIDED


@dataclass(frozen=True)
class Conflict:
    """The verdicts: the QP's constraints as they are, and without each group of rows."""

    verdict: str  # FEASIBLE, INFEASIBLE, UNDECIDED or INVALID (non-finite data, a lower bound above an upper one)
    without: dict[str, str]  # block name -> verdict with that block dropped
    groups: dict[str, str] = field(default_factory=dict)  # finer group (e.g. one joint's limits) -> verdict

    def culprits(self, level: str = "blocks") -> list[str]:
        """The blocks (or finer groups) whose removal alone makes the constraints feasible."""
        verdicts = self.without if level == "blocks" else self.groups
        return [name for name, v in verdicts.items() if v == FEASIBLE]

    def as_dict(self) -> dict:
        return dict(
            verdict=self.verdict,
            feasible_without=self.culprits(),
            infeasible_without=[n for n, v in self.without.items() if v == INFEASIBLE],
            undecided_without=[n for n, v in self.without.items() if v == UNDECIDED],
            feasible_without_group=self.culprits("groups"),
        )

    def describe(self) -> str:
        if self.verdict == FEASIBLE:
            return "the constraints are feasible: the solver stopped short of the solution (no conflict)"
        if self.verdict == INVALID:
            return "the QP data are invalid (non-finite values or a lower bound above an upper one)"
        if self.verdict == UNDECIDED:
            return "feasibility undecided (the LP solver failed numerically)"
        if not self.culprits():
            return "infeasible; no single block explains it (infeasible without each one)"
        text = f"infeasible; feasible without any one of: {', '.join(self.culprits())}"
        if fine := self.culprits("groups"):
            text += f" (or without only: {', '.join(fine)})"
        return text


def diagnose(qp: QP, groups: dict[str, np.ndarray] | None = None) -> Conflict:
    """Drop each named block of ``qp`` in turn, then each of ``groups`` (name -> row indices, e.g. one
    joint's limits) inside a block the conflict needs."""
    rows = np.arange(qp.A.shape[0])
    if invalid_data(qp.lo, qp.hi, A=qp.A) or np.any(qp.lo == np.inf) or np.any(qp.hi == -np.inf):
        return Conflict(INVALID, {})

    def without(drop: np.ndarray) -> str:
        keep = np.setdiff1d(rows, drop)
        return feasibility(qp.A[keep], qp.lo[keep], qp.hi[keep])

    verdict = feasibility(qp.A, qp.lo, qp.hi)
    if verdict != INFEASIBLE:
        return Conflict(verdict, {})
    blocks = {name: np.arange(a, b) for name, (a, b) in zip(qp.row_names, qp.blocks)}
    by_block = {name: without(r) for name, r in blocks.items()}
    needed = [blocks[name] for name, v in by_block.items() if v == FEASIBLE]
    fine = {}
    for name, r in (groups or {}).items():
        if any(np.isin(r, b).all() for b in needed):
            fine[name] = without(np.asarray(r))
    return Conflict(verdict, by_block, fine)
