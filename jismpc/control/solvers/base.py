"""The interface every QP solver adapter has: ``min 1/2 x^T H x + g^T x  s.t.  lo <= A x <= hi``.

A QP here is anything with dense ``H, g, A, lo, hi`` arrays (:class:`jismpc.control.qp.QP`); this package
depends on nothing else of the controller. Rows with ``lo == hi`` are equalities, rows with no finite
bound are inactive (a contact row of a swinging foot). The multipliers ``y`` follow OSQP's convention
on every row of ``A``: ``H x + g + A^T y = 0``, ``y > 0`` at an upper bound, ``y < 0`` at a lower one.

    solver = make_solver("daqp")        # jismpc.control.solvers.registry
    solver.setup(qp)                    # once: shapes (and sparsity pattern)
    sol = solver.solve()
    solver.update(next_qp)              # values in place, same shape
    sol = solver.solve(x0=sol.x, y0=sol.y)   # warm (OSQP, ProxQP) or hot (DAQP: active set of y0) start
"""

from __future__ import annotations

import importlib
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from jismpc.errors import ConfigError


class DenseQP(Protocol):
    H: np.ndarray
    g: np.ndarray
    A: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


@dataclass
class QPSolution:
    """One solve: the primal-dual pair, the solver's status and its own residuals."""

    x: np.ndarray
    y: np.ndarray
    status: str
    ok: bool
    iterations: int
    prim_res: float
    dual_res: float
    solve_ms: float = field(default=0.0)
    polished: bool = False  # an exact active-set solution (an active-set solver's, or OSQP's polishing)


def failed(status: str, n: int, m: int, x0: np.ndarray | None, t0: float) -> QPSolution:
    """A solve that did not run or did not finish: ``x0`` (or zeros) returned, not ok."""
    x = np.array(x0, dtype=float) if x0 is not None else np.zeros(n)
    return QPSolution(
        x=x,
        y=np.zeros(m),
        status=status,
        ok=False,
        iterations=0,
        prim_res=np.inf,
        dual_res=np.inf,
        solve_ms=1e3 * (time.perf_counter() - t0),
    )


def invalid(qp: DenseQP) -> str:
    """Why ``qp`` cannot be handed to a solver, or "": a non-finite value in H, g or A, or lo > hi (or NaN)."""
    for name in ("H", "g", "A"):
        x = getattr(qp, name)
        if not np.all(np.isfinite(x)):
            return f"invalid data: {name} has {int(np.count_nonzero(~np.isfinite(x)))} non-finite values"
    bad = np.flatnonzero(~(qp.lo <= qp.hi))
    if bad.size:
        return f"invalid data: lo > hi (or NaN) at {bad.size} rows, first row {int(bad[0])}"
    return ""


@dataclass(frozen=True)
class Rows:
    """Which rows of ``lo <= A x <= hi`` are equalities, which inequalities (a finite bound), which inactive."""

    eq: np.ndarray
    ineq: np.ndarray

    @classmethod
    def of(cls, qp: DenseQP) -> Rows:
        eq = qp.lo == qp.hi
        return cls(np.flatnonzero(eq), np.flatnonzero((np.isfinite(qp.lo) | np.isfinite(qp.hi)) & ~eq))

    def full_y(self, m: int, y_eq: np.ndarray, y_in: np.ndarray) -> np.ndarray:
        y = np.zeros(m)
        y[self.eq], y[self.ineq] = y_eq, y_in
        return y


class QPSolver(ABC):
    """A solver on QPs of one shape: ``setup`` once, then ``update`` values and ``solve`` each iteration.

    ``time_limit_ms`` (0: none) is passed on as the solver's own time limit where it has one (OSQP,
    DAQP), as an iteration cap where it has not; ``last`` is the last solution."""

    name: str = ""
    package: str = ""  # the solver's Python module, imported on construction (``self.lib``)
    Settings: type | None = None  # the adapter's settings dataclass (its defaults when none is given)

    def __init__(self, settings=None):
        self.settings = settings if settings is not None else (self.Settings() if self.Settings else None)
        self.lib = importlib.import_module(self.package) if self.package else None
        self.n = self.m = 0
        self.last: QPSolution | None = None
        self.time_limit_ms = 0.0
        self._ready = False
        self._ms_per_iteration = 0.0  # measured: what a time limit allows, for solvers that cap iterations instead

    @property
    def status(self) -> str:
        return self.last.status if self.last is not None else "not solved"

    def setup(self, qp: DenseQP) -> None:
        """Allocate for the shape of ``qp`` (and its sparsity pattern, for sparse solvers) and load its values."""
        self.n, self.m = qp.H.shape[0], qp.A.shape[0]
        self._setup(qp)
        self._ready = True

    def update(self, qp: DenseQP) -> None:
        """New values of the same shape, in place (set up on first use)."""
        if not self._ready:
            return self.setup(qp)
        if qp.A.shape != (self.m, self.n) or qp.H.shape != (self.n, self.n):
            raise ConfigError(
                f"{self.name}: update expects H {(self.n, self.n)} and A {(self.m, self.n)}, "
                f"got H {qp.H.shape} and A {qp.A.shape}; set up a new solver for a new shape"
            )
        self._update(qp)

    def solve(self, x0: np.ndarray | None = None, y0: np.ndarray | None = None) -> QPSolution:
        """Solve the QP last set up or updated, warm/hot-started from ``(x0, y0)`` when given."""
        if not self._ready:
            raise ConfigError(f"{self.name}: solve before setup")
        self.last = self._solve(x0, y0)
        return self.last

    def solve_qp(self, qp: DenseQP, x0: np.ndarray | None = None, y0: np.ndarray | None = None) -> QPSolution:
        """``update(qp)`` then ``solve(x0, y0)``; invalid data (NaN, lo > hi) is a failed solve, not an error."""
        t0 = time.perf_counter()
        if reason := invalid(qp):
            self.last = failed(reason, qp.H.shape[0], qp.A.shape[0], x0, t0)
            return self.last
        self.update(qp)
        sol = self.solve(x0, y0)
        sol.solve_ms = 1e3 * (time.perf_counter() - t0)
        if sol.iterations > 0:  # a running mean of the whole solve (update included) per iteration
            per = sol.solve_ms / sol.iterations
            self._ms_per_iteration = per if not self._ms_per_iteration else 0.8 * self._ms_per_iteration + 0.2 * per
        return sol

    def iteration_cap(self, max_iter: int) -> int:
        """``max_iter``, or fewer under a time limit: as many iterations as the limit allows at the time per
        iteration measured so far (for solvers with no time limit of their own: ProxQP, PIQP)."""
        if not (self.time_limit_ms and self._ms_per_iteration):
            return max_iter
        return max(1, min(max_iter, int(self.time_limit_ms / self._ms_per_iteration)))

    def _unsolved(
        self, status: str, x: np.ndarray, x0, t0: float, iterations: int, capped: bool = False
    ) -> QPSolution | None:
        """None when ``status`` is "solved" and ``x`` finite; else the failed solution (status "time limit"
        when ``capped``: the solver stopped at the iteration cap a time limit set)."""
        if status == "solved" and np.all(np.isfinite(x)):
            return None
        sol = failed("time limit" if capped else status, self.n, self.m, x0, t0)
        sol.iterations = iterations
        return sol

    @abstractmethod
    def _setup(self, qp: DenseQP) -> None: ...

    @abstractmethod
    def _update(self, qp: DenseQP) -> None: ...

    @abstractmethod
    def _solve(self, x0: np.ndarray | None, y0: np.ndarray | None) -> QPSolution: ...


def validate(
    settings,
    positive: tuple[str, ...] = (),
    nonnegative: tuple[str, ...] = (),
    counts: tuple[str, ...] = (),
    flags: tuple[str, ...] = (),
) -> None:
    """A settings dataclass's fields checked: finite and > 0 (``positive``), finite and >= 0 (``nonnegative``),
    integers >= 1 (``counts``), True or False (``flags``); a ConfigError naming the solver and the field otherwise."""
    who = type(settings).__name__
    for name in positive + nonnegative:
        value = getattr(settings, name)
        low_ok = value > 0 if name in positive else value >= 0
        if not (isinstance(value, (int, float)) and np.isfinite(value) and low_ok):
            raise ConfigError(f"{who}.{name}: expected a number {'>' if name in positive else '>='} 0, got {value!r}")
    for name in counts:
        value = getattr(settings, name)
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
            raise ConfigError(f"{who}.{name}: expected an integer >= 1, got {value!r}")
    for name in flags:
        if not isinstance(getattr(settings, name), bool):
            raise ConfigError(f"{who}.{name}: expected True or False, got {getattr(settings, name)!r}")


@dataclass(frozen=True)
class Tolerances:
    """The settings an augmented-Lagrangian or interior-point solver shares (ProxQP's, PIQP's names):
    absolute and relative tolerance, iteration limit."""

    eps_abs: float = 1e-9
    eps_rel: float = 0.0
    max_iter: int = 1000

    def __post_init__(self):
        validate(self, positive=("eps_abs",), nonnegative=("eps_rel",), counts=("max_iter",))


def residuals(qp: DenseQP, x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """``(max violation of lo <= A x <= hi, |H x + g + A^T y|_inf)``: the primal and dual residuals."""
    Ax = qp.A @ x
    prim = float(np.max(np.maximum(0.0, np.maximum(qp.lo - Ax, Ax - qp.hi)), initial=0.0))
    return prim, float(np.max(np.abs(qp.H @ x + qp.g + qp.A.T @ y), initial=0.0))
