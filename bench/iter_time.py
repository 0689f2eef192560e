"""Milliseconds per JIS-MPC iteration, with a breakdown and ratios (docs/design.md, the benchmark's contract).

Replays N control steps of the standard gait through the controller (C++ core) and, on the
very same states, through its NumPy twin (same QP, NumPy kernels); times every step and its parts
(linearize = Pinocchio along the auxiliary trajectory, assemble = the core's condensing kernels,
solve = the QP solver on the paper's condensed QP, other = the rest of ``step()``); on a sample of
the states records the condensed QP the loop solved and solves it with every solver compared
(OSQP and the other adapters of ``jismpc.control.solvers``) against an exact, KKT-certified
solution; and runs a short closed loop in DART for the real-time factor. The loop's solver is the
robot preset's (``MPCParams.qp_solver``) unless ``--qp-solver`` names one.

    python bench/iter_time.py [--robot g1|talos] [--iterations N] [--json FILE]
                              [--qp-solver osqp|proxqp|daqp|piqp|all] [--source kinematic|dart]
                              [--samples K] [--walk-seconds S]
                              [--baseline KEY=VALUE ...] [--walks all|none|ROBOT:GAIT[:push],...]
                              [--walk-steps N] [--quiet]

Then it walks the standard, short-step and long-step gaits of both robots and a 40 N push in DART, as
``jismpc walk`` runs them (``bench/gait_walks.py``: ~10 min; ``--walks none`` skips them), and prints per walk
the step time (median / p95 / max), its parts, deadline misses and the real-time factor.

``--baseline KEY=VALUE`` (repeatable; MPCParams fields, e.g. ``qp_solver=daqp``, ``zmp_height=varying``
or ``qp_settings={"eliminate_equalities": false}``) steps a second controller with those settings on the very same states,
interleaved with the first, and walks it in DART too: a before/after comparison within one run, as ratios that a shared machine's
load changes hit alike.

States come from a kinematic rollout (the controller's accelerations integrated every 10 ms,
no simulator) or, with ``--source dart``, from ``walk``'s closed loop in DART (as far as it gets).
BLAS runs on one thread unless OPENBLAS_NUM_THREADS says otherwise: on a busy 2-core machine a
second OpenBLAS thread doubles the median time of a 260x260 factorization and adds
second-long stalls.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.metadata
import importlib.util
import json
import math
import os
import platform
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

if __name__ == "__main__":
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before NumPy loads OpenBLAS
if importlib.util.find_spec("jismpc") is None:  # run from a source checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

import jismpc.app.run as run
from jismpc import reference
from jismpc.control.mpc import MPCParams
from jismpc.control.qp import QP, solve_active_set
from jismpc.control.solvers import SOLVERS as ADAPTERS
from jismpc.control.solvers import QPSolver, available, make_solver
from jismpc.control.solvers.osqp import OSQPSettings
from jismpc.errors import ConfigError
from jismpc.model.robot import ROBOTS, Robot
from jismpc.plan.footstep_plan import GAITS

sys.path.insert(0, str(Path(__file__).resolve().parent))  # bench/gait_walks.py, its neighbour
from gait_walks import WALKS, format_table, parse_walks, walk_table  # noqa: E402

PARTS = ("linearize", "assemble", "solve", "other")
DT = 0.01  # s, control period of the rollout and of the simulator
SOLVERS = tuple(ADAPTERS)


@dataclass(frozen=True)
class BenchConfig:
    """What to replay and how much of it."""

    robot: str = "g1"
    iterations: int = 300
    qp_solver: str = "all"  # the loop's solver and the side-by-side's; "all": the preset's, every installed one
    source: str = "kinematic"
    samples: int = 20
    walk_seconds: float = 2.7  # simulated time of the closed loop timed for the real-time factor
    progress: bool = True
    baseline: tuple[tuple[str, object], ...] = ()  # MPCParams overrides of an A/B controller; () = none
    walks: str = "all"  # closed-loop walks in DART, per gait and robot (bench/gait_walks.py): all, none, or a list
    walk_steps: int | None = None  # their steps (None: each gait preset's)

    def __post_init__(self):
        if self.robot not in ROBOTS:
            raise ConfigError(f"--robot: unknown {self.robot!r}; valid: {sorted(ROBOTS)}")
        if not (isinstance(self.iterations, int) and self.iterations >= 3):
            raise ConfigError(f"--iterations: expected an integer >= 3, got {self.iterations!r}")
        if self.qp_solver not in (*SOLVERS, "all"):
            raise ConfigError(f"--qp-solver: unknown {self.qp_solver!r}; valid: {[*SOLVERS, 'all']}")
        if self.source not in ("kinematic", "dart"):
            raise ConfigError(f"--source: unknown {self.source!r}; valid: ['kinematic', 'dart']")
        if not (isinstance(self.samples, int) and self.samples >= 1):
            raise ConfigError(f"--samples: expected an integer >= 1, got {self.samples!r}")
        if not (math.isfinite(self.walk_seconds) and self.walk_seconds >= 0.1):
            raise ConfigError(f"--walk-seconds: expected at least 0.1 s, got {self.walk_seconds!r}")
        if self.baseline:
            self.baseline_overrides()  # ConfigError naming a bad field or value
        parse_walks(self.walks)  # ConfigError naming a bad walk
        if self.walk_steps is not None and not (isinstance(self.walk_steps, int) and self.walk_steps >= 1):
            raise ConfigError(f"--walk-steps: expected an integer >= 1, got {self.walk_steps!r}")

    def loop_overrides(self) -> dict:
        """The MPCParams overrides of the timed controller: its solver when ``--qp-solver`` names one."""
        return {} if self.qp_solver == "all" else {"qp_solver": self.qp_solver}

    def baseline_overrides(self) -> dict | None:
        """The A/B controller's MPCParams overrides (on top of :meth:`loop_overrides`), None without."""
        if not self.baseline:
            return None
        fields = {f.name for f in dataclasses.fields(MPCParams)} - {"heel_off", "w_l"}
        mpc = {}
        for key, value in self.baseline:
            if key not in fields:
                raise ConfigError(f"--baseline: unknown field {key!r}; valid: MPCParams {sorted(fields)}")
            mpc[key] = value
        try:
            MPCParams(**{**self.loop_overrides(), **mpc})  # the values checked
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"--baseline: {exc}") from None
        return {**self.loop_overrides(), **mpc}

    def solvers(self) -> tuple[str, ...]:
        """The QP solvers of the side-by-side; a named dense backend must be installed."""
        if self.qp_solver == "all":
            return ("osqp", *(n for n in available() if n != "osqp"))
        if self.qp_solver != "osqp":
            make_solver(self.qp_solver)  # ConfigError naming the missing package
        return ("osqp",) if self.qp_solver == "osqp" else ("osqp", self.qp_solver)


class Progress:
    """One line per tenth of a long loop on stderr (silent when disabled)."""

    def __init__(self, enabled: bool):
        self.enabled = enabled

    def say(self, text: str) -> None:
        if self.enabled:
            print(text, file=sys.stderr, flush=True)

    def tick(self, what: str, i: int, n: int) -> None:
        if self.enabled and (i + 1) % max(1, n // 10) == 0:
            self.say(f"  {what}: {i + 1}/{n}")


@dataclass
class State:
    """What one controller call receives."""

    t: float
    q: np.ndarray
    v: np.ndarray
    com_xy: np.ndarray | None = None
    com_vel_xy: np.ndarray | None = None


@dataclass
class Sample:
    """A recorded QP with what the controller did with it in the loop."""

    qp: QP  # the paper's condensed QP
    nu_dot: np.ndarray
    solve_ms: float
    ok: bool


@dataclass
class Record:
    """Per-iteration timings (ms) of the core controller and of its NumPy twin, and sampled QPs."""

    solver: str = ""  # the QP solver of the loop (MPCParams.qp_solver)
    parts: dict[str, list[float]] = field(default_factory=lambda: {p: [] for p in PARTS})
    total: list[float] = field(default_factory=list)
    numpy_assemble: list[float] = field(default_factory=list)
    iterations: list[int] = field(default_factory=list)  # the solver's, per step
    failures: int = 0
    samples: list[Sample] = field(default_factory=list)
    baseline: Record | None = None  # the A/B controller's timings on the same states (--baseline)
    baseline_nu_dot_diff: float = 0.0  # the largest |nu_dot - nu_dot of the A/B controller|, relative


# ---------------------------------------------------------------------------- controllers and states
def plan_steps(robot: Robot, iterations: int) -> int:
    """Fewest footsteps of the standard gait whose plan lasts the ``iterations`` control steps."""
    steps = 1
    while run.make_plan(robot, GAITS["standard"].replace(steps=steps)).duration < iterations * DT:
        steps += 1
    return steps


def walk_overrides(robot: Robot, seconds: float) -> dict:
    """Gait overrides for the start of the standard gait lasting about ``seconds``: as many whole
    footsteps as fit, or no footstep and shortened double supports when even none fits."""
    fits = [k for k in range(1, 100) if run.make_plan(robot, GAITS["standard"].replace(steps=k)).duration <= seconds]
    if fits:
        return {"steps": fits[-1]}
    rest = min(1.0, seconds / 2)
    return {"steps": 0, "initial_double_support": rest, "final_double_support": rest}


def controllers(robot: Robot, steps: int, mpc: dict | None = None, baseline: dict | None = None):
    """The controller ``walk`` would build for the standard gait (with the MPCParams overrides ``mpc``,
    e.g. its ``qp_solver``; none: the robot preset's), its NumPy twin, and (with ``baseline`` MPCParams
    overrides) the A/B controller, else None."""
    plan = run.make_plan(robot, GAITS["standard"].replace(steps=steps))

    def make(kernels=None, **overrides):
        return run.make_controller(
            run.WalkConfig(robot=robot.name, gait_overrides={"steps": steps}, mpc_overrides=overrides),
            robot,
            plan,
            kernels,
        )

    mpc = mpc or {}
    return make(**mpc), make(reference, **mpc), (None if baseline is None else make(**baseline))


def _copy(x) -> np.ndarray | None:
    return None if x is None else np.array(x, dtype=float)


class _Recorder:
    """Wraps a controller to keep every state it is stepped on (``walk`` exposes no per-step hook)."""

    def __init__(self, ctrl, states: list[State]):
        self._ctrl, self._states = ctrl, states

    def step(self, t, q, v, com_xy=None, com_vel_xy=None, keep_qp=False):
        self._states.append(State(float(t), _copy(q), _copy(v), _copy(com_xy), _copy(com_vel_xy)))
        return self._ctrl.step(t, q, v, com_xy=com_xy, com_vel_xy=com_vel_xy, keep_qp=keep_qp)

    def __getattr__(self, name):
        return getattr(self._ctrl, name)


@contextmanager
def recording(states: list[State]):
    """Make ``run.walk`` build recording controllers for the duration of the block."""
    original = run.make_controller
    run.make_controller = lambda *args: _Recorder(original(*args), states)
    try:
        yield
    finally:
        run.make_controller = original


def closed_loop(
    robot_name: str, gait_overrides: dict, progress: Progress, mpc: dict | None = None
) -> tuple[dict, list[State]]:
    """Walk the standard gait with ``gait_overrides`` in DART (the controller with the MPCParams
    overrides ``mpc`` when given); its summary (plus the wall time spent in the controller) and the
    states it ran through."""
    states: list[State] = []
    config = run.WalkConfig(robot=robot_name, gait_overrides=gait_overrides, mpc_overrides=mpc or {})
    last = [0.0]

    def tick(t: float, duration: float) -> None:
        if t - last[0] >= duration / 10:
            last[0] = t
            progress.say(f"  DART walk: {t:.1f}/{duration:.1f} s simulated")

    with recording(states):
        result = run.walk(config, progress=tick)
    summary = dict(result.summary, controller_s=1e-3 * float(np.sum(result.log["iter_ms"])))
    return summary, states


# ---------------------------------------------------------------------------- the timed replay
def timed_step(ctrl, state: State, keep_qp: bool):
    """One controller call; its output and its wall time (ms). With ``keep_qp`` the iteration's
    condensed QP is attached to the output afterwards, outside the timing."""
    t0 = time.perf_counter()
    out = ctrl.step(state.t, state.q, state.v, com_xy=state.com_xy, com_vel_xy=state.com_vel_xy)
    ms = 1e3 * (time.perf_counter() - t0)
    if keep_qp:
        out.qp = ctrl.condensed_qp()
    return out, ms


def replay(
    core, twin, robot: Robot, n: int, states: list[State] | None, n_samples: int, progress: Progress, baseline=None
) -> Record:
    """Step the core controller and its NumPy twin (and the A/B controller ``baseline``) on the same
    ``n`` states, timing them.

    Without recorded ``states`` the states come from the kinematic rollout of the core
    controller's own accelerations. Iteration 0 (the solver's setup) is run but not timed. The A/B
    controller steps before the core controller on odd iterations, after it on even ones.
    """
    sampled = set(np.linspace(1, n - 1, min(n_samples, n - 1)).round().astype(int).tolist())
    rec = Record(
        solver=core.params.qp_solver,
        baseline=None if baseline is None else Record(solver=baseline.params.qp_solver),
    )
    state = State(0.0, robot.q0.copy(), np.zeros(robot.nv))
    for i in range(n):
        if states is not None:
            state = states[i]
        if baseline is not None and i % 2:
            b_out, b_total = timed_step(baseline, state, keep_qp=False)
        out, total = timed_step(core, state, keep_qp=i in sampled)
        if baseline is not None and not i % 2:
            b_out, b_total = timed_step(baseline, state, keep_qp=False)
        twin_out, _ = timed_step(twin, state, keep_qp=False)
        if i > 0:
            _record(rec, out, total, twin_out)
            if baseline is not None:
                _record(rec.baseline, b_out, b_total, twin_out)
                diff = np.abs(out.nu_dot - b_out.nu_dot).max() / (1.0 + np.abs(b_out.nu_dot).max())
                rec.baseline_nu_dot_diff = max(rec.baseline_nu_dot_diff, float(diff))
        if i in sampled:
            rec.samples.append(Sample(out.qp, out.nu_dot.copy(), out.timings_ms["solve"], out.ok))
        if states is None:
            q, v = robot.integrate(state.q, state.v, out.nu_dot, DT)
            state = State((i + 1) * DT, q, v)
        progress.tick("iterations", i, n)
    return rec


def _record(rec: Record, out, total: float, twin_out) -> None:
    ms = out.timings_ms
    for part in PARTS[:3]:
        rec.parts[part].append(ms[part])
    rec.parts["other"].append(total - sum(ms[p] for p in PARTS[:3]))
    rec.total.append(total)
    rec.numpy_assemble.append(twin_out.timings_ms["assemble"])
    rec.iterations.append(out.iterations)
    rec.failures += not out.ok


# ---------------------------------------------------------------------------- exact reference
def kkt_residuals(qp: QP, x: np.ndarray, tol: float = 1e-7) -> dict[str, float]:
    """KKT conditions of the QP at ``x`` on its active set: primal violation, stationarity
    ``|H x + g + A_a^T y|`` and wrong-signed multipliers (y >= 0 at an upper bound, <= 0 at a
    lower one), relative; all three near zero certify ``x`` as the exact optimum (H > 0)."""
    Ax = qp.A @ x
    scale = 1.0 + np.abs(Ax)
    eq = qp.lo == qp.hi
    at_lo = ~eq & (np.abs(Ax - qp.lo) <= tol * scale)
    at_hi = ~eq & (np.abs(Ax - qp.hi) <= tol * scale)
    rows = np.flatnonzero(eq | at_lo | at_hi)
    grad = qp.H @ x + qp.g
    y = np.linalg.lstsq(qp.A[rows].T, -grad, rcond=None)[0]
    size = 1.0 + np.max(np.abs(grad))
    wrong = np.concatenate([-y[at_hi[rows]], y[at_lo[rows]], [0.0]])
    return dict(
        primal=float(np.max(qp.violation(x) / scale, initial=0.0)),
        stationarity=float(np.max(np.abs(grad + qp.A[rows].T @ y), initial=0.0) / size),
        dual_sign=float(max(0.0, wrong.max()) / size),
    )


def exact_solution(qp: QP, guess: np.ndarray, tol: float = 1e-8) -> tuple[np.ndarray, bool]:
    """The optimum on the active set of ``guess`` and whether the KKT conditions certify it."""
    x = solve_active_set(qp, guess)
    return x, max(kkt_residuals(qp, x).values()) <= tol


# ---------------------------------------------------------------------------- QP side-by-side
def osqp_solver(samples: list[Sample], settings: OSQPSettings) -> QPSolver:
    """OSQP's adapter on the union of the recorded constraint patterns, set up on the first sample (untimed)."""
    mask = np.any([s.qp.A != 0 for s in samples], axis=0)
    solver = make_solver("osqp", settings, A_mask=mask)
    solver.solve_qp(samples[0].qp)
    return solver


def solver_for(name: str, samples: list[Sample], settings: OSQPSettings) -> QPSolver:
    """The adapter ``name`` (OSQP with ``settings``), set up and warmed on the first sample."""
    if name == "osqp":
        return osqp_solver(samples, settings)
    solver = make_solver(name)
    solver.solve_qp(samples[0].qp)
    return solver


def cold_solve(solver: QPSolver, qp: QP):
    """A solve without warm start (OSQP, which otherwise starts from its last solution, from zeros)."""
    if solver.name == "osqp":
        return solver.solve_qp(qp, np.zeros(qp.n), np.zeros(qp.A.shape[0]))
    return solver.solve_qp(qp)


@dataclass
class Trial:
    """One solver on one recorded QP, judged against the exact optimum's first step ``ref``."""

    solve_ms: float
    nu_dot: np.ndarray
    ok: bool
    violation: float | None  # None when only the first step of the solution is known
    ref: np.ndarray

    @property
    def error(self) -> float:
        return float(np.max(np.abs(self.nu_dot - self.ref)))


def compare_solvers(
    samples: list[Sample], names: tuple[str, ...], settings: OSQPSettings, nv: int, progress: Progress, loop: str
) -> tuple[dict, int]:
    """Time and accuracy of the first-step accelerations ``x[:nv]`` of each solver (OSQP with
    ``settings``) against the exact optimum, and of the loop's solver ``loop`` as it ran."""
    solvers = {name: solver_for(name, samples, settings) for name in names}
    guess_from = next((n for n in ("daqp", "proxqp") if n in solvers), "osqp")
    in_loop = f"{loop} (in loop)"
    trials: dict[str, list[Trial]] = {in_loop: [], **{f"{n} (cold)": [] for n in names}}
    certified = 0
    for k, s in enumerate(samples):
        runs = {name: cold_solve(solver, s.qp) for name, solver in solvers.items()}
        x_ref, ok = exact_solution(s.qp, runs[guess_from].x)
        certified += ok
        ref = x_ref[:nv]
        trials[in_loop].append(Trial(s.solve_ms, s.nu_dot, s.ok, None, ref))
        for name, sol in runs.items():
            x = sol.x
            trials[f"{name} (cold)"].append(Trial(sol.solve_ms, x[:nv], sol.ok, float(s.qp.violation(x).max()), ref))
        progress.tick("QP side-by-side", k, len(samples))
    return {label: _solver_stats(t) for label, t in trials.items()}, certified


def _solver_stats(trials: list[Trial]) -> dict:
    err = np.array([t.error for t in trials])
    rel = err / np.array([1.0 + np.max(np.abs(t.ref)) for t in trials])
    violations = [t.violation for t in trials if t.violation is not None]
    return dict(
        solve_ms=stats([t.solve_ms for t in trials]),
        nu_dot_err=dict(median=float(np.median(err)), max=float(err.max())),
        nu_dot_rel_err_max=float(rel.max()),
        max_violation=max(violations) if violations else None,
        failures=int(sum(not t.ok for t in trials)),
    )


def osqp_cost_model(
    samples: list[Sample], settings: OSQPSettings, iterations: int = 200, repeats: int = 3
) -> dict[str, float]:
    """Median cost (ms) of one OSQP solve's pieces on the recorded condensed QPs: data update with
    the numeric refactorization of the KKT matrix, one ADMM iteration, OSQP's solution polishing."""
    # the same ADMM path in every solver, OSQP's own pieces only
    fixed = dataclasses.replace(settings, adaptive_rho_interval=10**9)
    one = osqp_solver(samples, dataclasses.replace(fixed, max_iter=1, check_termination=0, polishing=False))
    many = osqp_solver(
        samples, dataclasses.replace(fixed, max_iter=iterations + 1, check_termination=0, polishing=False)
    )
    plain = osqp_solver(samples, dataclasses.replace(fixed, polishing=False))
    polished = osqp_solver(samples, dataclasses.replace(fixed, polishing=True))
    converged = [cold_solve(polished, s.qp) for s in samples]  # from there both polish variants stop at once
    t_one = _sweep(one, samples, repeats)
    t_iter = (_sweep(many, samples, repeats) - t_one) / iterations
    t_polish = _paired(polished, plain, samples, converged, repeats)
    cost = dict(
        update_refactor=float(np.median(t_one)),
        per_iteration=float(np.median(t_iter)),
        polish=float(np.median(t_polish)),
    )
    return cost


def _sweep(solver, samples: list[Sample], repeats: int) -> np.ndarray:
    """Best-of-``repeats`` cold solve time (ms) of each sample; each repeat sweeps all samples, so
    that every solve sees new data (OSQP is ~4 ms faster when the data did not change)."""
    return np.min([[cold_solve(solver, s.qp).solve_ms for s in samples] for _ in range(repeats)], axis=0)


def _paired(a, b, samples: list[Sample], warm: list, repeats: int) -> np.ndarray:
    """Per sample, the best-of-``repeats`` time (ms) of solver ``a`` minus that of ``b``, both
    warm-started alike and run back to back so that a change of load hits both."""

    def best_difference(s: Sample, w) -> float:
        t = np.array([[x.solve_qp(s.qp, w.x, w.y).solve_ms for x in (a, b)] for _ in range(repeats)])
        return float(t[:, 0].min() - t[:, 1].min())

    return np.array([best_difference(s, w) for s, w in zip(samples, warm)])


# ---------------------------------------------------------------------------- report
def stats(x) -> dict[str, float]:
    x = np.asarray(x, dtype=float)
    return dict(median=float(np.median(x)), p95=float(np.percentile(x, 95)), max=float(x.max()))


def machine() -> dict:
    """Where the numbers were measured."""
    cpu = platform.processor() or platform.machine()
    try:
        names = [
            ln.split(":", 1)[1].strip()
            for ln in Path("/proc/cpuinfo").read_text().splitlines()
            if ln.startswith("model name")
        ]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    versions = {}
    for dist in ("numpy", "osqp", "proxsuite", "daqp", "pin"):
        try:
            versions[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    return dict(
        cpu=cpu,
        cores=os.cpu_count(),
        python=platform.python_version(),
        **versions,
        load_avg_1min=load,
        openblas_threads=os.environ.get("OPENBLAS_NUM_THREADS"),
    )


def qp_size(samples: list[Sample]) -> dict[str, int]:
    """Variables and median equality / inequality row counts of the recorded QPs (rows with no finite bound excluded)."""
    eq = [int(np.sum(s.qp.lo == s.qp.hi)) for s in samples]
    bounded = [int(np.sum((np.isfinite(s.qp.lo) | np.isfinite(s.qp.hi)) & (s.qp.lo < s.qp.hi))) for s in samples]
    return dict(
        variables=int(samples[0].qp.n),
        eq=int(np.median(eq)),
        ineq=int(np.median(bounded)),
        eq_min=min(eq),
        eq_max=max(eq),
        rows=int(samples[0].qp.A.shape[0]),
    )


def bench(config: BenchConfig) -> dict:
    """Run the whole benchmark and return the JSON document of docs/design.md's benchmark contract."""
    progress = Progress(config.progress)
    names = config.solvers()
    robot = Robot(config.robot)
    steps = plan_steps(robot, config.iterations)
    states, walk_summary = None, None
    if config.source == "dart":
        progress.say(f"closed loop in DART ({steps} footsteps) to record states and the real-time factor")
        walk_summary, states = closed_loop(config.robot, {"steps": steps}, progress, config.loop_overrides())
        if len(states) < 3:
            raise ConfigError(f"--source dart: the closed loop ran only {len(states)} steps; need at least 3")
    n = config.iterations if states is None else min(config.iterations, len(states))
    core, twin, ab = controllers(robot, steps, config.loop_overrides(), config.baseline_overrides())
    progress.say(f"replaying {n} iterations ({config.source} states), core and NumPy twin, {core.params.qp_solver}")
    rec = replay(core, twin, robot, n, states, config.samples, progress, ab)
    progress.say(f"QP side-by-side on {len(rec.samples)} recorded QPs: {', '.join(names)}")
    settings = OSQPSettings()  # the OSQP adapter's own
    solvers, certified = compare_solvers(rec.samples, names, settings, robot.nv, progress, rec.solver)
    cost = osqp_cost_model(rec.samples, settings)
    if walk_summary is None:
        overrides = walk_overrides(robot, config.walk_seconds)
        progress.say(f"closed loop in DART ({overrides}) for the real-time factor")
        walk_summary, _ = closed_loop(config.robot, overrides, progress, config.loop_overrides())
    ab_walk = None
    if config.baseline:
        progress.say(f"closed loop in DART, A/B controller ({dict(config.baseline)})")
        ab_walk, _ = closed_loop(
            config.robot,
            overrides if config.source != "dart" else {"steps": steps},
            progress,
            config.baseline_overrides(),
        )
    doc = report(config, n, rec, solvers, certified, cost, walk_summary, ab_walk)
    doc["walks"] = walk_table(parse_walks(config.walks), config.walk_steps, say=progress.say)
    return doc


def report(
    config: BenchConfig,
    n: int,
    rec: Record,
    solvers: dict,
    certified: int,
    cost: dict,
    walk_summary: dict,
    ab_walk: dict | None = None,
) -> dict:
    core = np.median(rec.parts["assemble"])
    extra = {}
    if rec.baseline is not None:
        b = rec.baseline
        extra["baseline"] = dict(
            overrides=dict(config.baseline),
            loop_solver=b.solver,
            iter_ms=stats(b.total),
            parts_ms={p: stats(v) for p, v in b.parts.items()},
            solver_iterations=stats(b.iterations),
            qp_failures=b.failures,
            nu_dot_max_diff=rec.baseline_nu_dot_diff,
            real_time_factor=float(ab_walk["real_time_factor"]) if ab_walk else None,
            walk={k: ab_walk[k] for k, _ in config.baseline if k in ab_walk} if ab_walk else {},
        )  # as its summary says
    return dict(
        **extra,
        robot=config.robot,
        source=config.source,
        loop_solver=rec.solver,
        iterations=n,
        timed_iterations=len(rec.total),
        iter_ms=stats(rec.total),
        breakdown_ms={p: float(np.median(v)) for p, v in rec.parts.items()},
        parts_ms={p: stats(v) for p, v in rec.parts.items()},
        numpy_assemble_ms=stats(rec.numpy_assemble),
        assemble_speedup_vs_numpy=float(np.median(rec.numpy_assemble) / core),
        solver_iterations=stats(rec.iterations),
        qp_failures=rec.failures,
        qp=qp_size(rec.samples),
        qp_solvers=solvers,
        qp_samples=len(rec.samples),
        reference_certified=certified,
        osqp_cost_ms=cost,
        machine=machine(),
        real_time_factor=float(walk_summary["real_time_factor"]),
        closed_loop=dict(
            sim_time_s=walk_summary["sim_time_s"],
            wall_time_s=walk_summary["wall_time_s"],
            controller_s=walk_summary["controller_s"],
            fell=walk_summary["fell"],
            iter_ms=walk_summary["iter_ms"],
            qp_failures=walk_summary["qp_failures"],
        ),
    )


def table(doc: dict) -> str:
    """The human-readable summary printed on stdout."""
    q = doc["qp"]
    lines = [
        f"JIS-MPC iteration time: {doc['robot']}, {doc['timed_iterations']} timed iterations "
        f"({doc['source']} states), condensed QP solved by {doc['loop_solver']}: {q['variables']} "
        f"variables, {q['eq']} eq ({q['eq_min']}-{q['eq_max']}) + {q['ineq']} ineq rows",
        f"{'part [ms]':<22s}{'median':>9s}{'p95':>9s}{'max':>9s}",
    ]
    rows = [*doc["parts_ms"].items(), ("total", doc["iter_ms"]), ("assemble (NumPy twin)", doc["numpy_assemble_ms"])]
    lines += [f"{name:<22s}{s['median']:9.2f}{s['p95']:9.2f}{s['max']:9.2f}" for name, s in rows]
    it = doc["solver_iterations"]
    lines.append(
        f"assemble speedup vs NumPy (core kernels vs their twin, same work): "
        f"{doc['assemble_speedup_vs_numpy']:.2f}x;  {doc['loop_solver']} iterations median {it['median']:.0f}, "
        f"p95 {it['p95']:.0f}, max {it['max']:.0f};  QP failures {doc['qp_failures']}"
    )
    if (b := doc.get("baseline")) is not None:
        lines.append(
            f"\nA/B on the same states, interleaved: baseline = {b['overrides']} ({b['loop_solver']} in its loop)"
        )
        lines.append(
            f"{'part [ms]':<22s}{'baseline median':>16s}{'p95':>9s}{'max':>9s}{'this/baseline':>15s}{'p95':>7s}"
        )
        rows = [*b["parts_ms"].items(), ("total", b["iter_ms"])]
        mine = {**doc["parts_ms"], "total": doc["iter_ms"]}
        for name, s in rows:
            ratio = mine[name]["median"] / s["median"] if s["median"] > 0 else float("nan")
            ratio95 = mine[name]["p95"] / s["p95"] if s["p95"] > 0 else float("nan")
            lines.append(f"{name:<22s}{s['median']:16.2f}{s['p95']:9.2f}{s['max']:9.2f}{ratio:15.2f}{ratio95:7.2f}")
        rtf, it = b["real_time_factor"], b["solver_iterations"]
        lines.append(
            f"baseline: {b['loop_solver']} iterations median {it['median']:.0f}, max {it['max']:.0f}, QP failures "
            f"{b['qp_failures']}; largest nu_dot difference {b['nu_dot_max_diff']:.1e} (relative)"
            + (f"; real-time factor {rtf:.3f}" if rtf is not None else "")
        )
    lines.append(
        f"\nQP solvers on {doc['qp_samples']} recorded QPs, error of the applied x[:nv] against the exact "
        f"optimum (KKT-certified on {doc['reference_certified']}/{doc['qp_samples']}):"
    )
    lines.append(
        f"{'solver':<20s}{'median ms':>10s}{'p95 ms':>9s}{'err median':>12s}{'err max':>10s}"
        f"{'max viol':>10s}{'failed':>7s}"
    )
    for name, s in doc["qp_solvers"].items():
        lines.append(
            f"{name:<20s}{s['solve_ms']['median']:10.2f}{s['solve_ms']['p95']:9.2f}"
            f"{s['nu_dot_err']['median']:12.2e}{s['nu_dot_err']['max']:10.2e}{_fmt(s['max_violation']):>10s}"
            f"{s['failures']:7d}"
        )
    c = doc["osqp_cost_ms"]
    lines.append(
        f"OSQP cost per solve: update + refactorization {c['update_refactor']:.2f} ms, "
        f"{c['per_iteration']:.3f} ms per iteration, polish {c['polish']:.2f} ms"
    )
    cl = doc["closed_loop"]
    lines.append(
        f"\nreal-time factor (DART closed loop, {cl['sim_time_s']:.2f} s simulated in {cl['wall_time_s']:.1f} s, "
        f"{cl['controller_s']:.1f} s of it in the controller{', fell' if cl['fell'] else ''}): "
        f"{doc['real_time_factor']:.3f}"
    )
    if doc.get("walks"):
        lines.append("\nclosed-loop walks in DART, as `jismpc walk` runs them (bench/gait_walks.py):")
        lines.append(format_table(doc["walks"]))
    m = doc["machine"]
    lines.append(
        f"machine: {m['cpu']}, {m['cores']} cores, load {m['load_avg_1min']:.1f}, Python {m['python']}, "
        f"numpy {m.get('numpy')}, osqp {m.get('osqp')}"
    )
    return "\n".join(lines)


def _override(text: str) -> tuple[str, object]:
    """``KEY=VALUE`` with VALUE a bool (true/false), an int, a float, a JSON object or a string."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise ConfigError(f"--baseline: expected KEY=VALUE, got {text!r}")
    if value.startswith("{"):
        try:
            return key, json.loads(value)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"--baseline {key}: {value!r} is not a JSON object ({exc.msg})") from None
    if value.lower() in ("true", "false"):
        return key, value.lower() == "true"
    for kind in (int, float):
        try:
            return key, kind(value)
        except ValueError:
            pass
    return key, value


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.1e}"


def parse(argv: list[str] | None) -> tuple[BenchConfig, str | None]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", default="g1", help=f"one of {sorted(ROBOTS)}")
    ap.add_argument("--iterations", type=int, default=BenchConfig.iterations, help="control steps to replay")
    ap.add_argument("--json", default=None, help="write the results to this file")
    ap.add_argument(
        "--qp-solver",
        default="all",
        help=f"the loop's solver, compared with OSQP on the recorded QPs: one of {[*SOLVERS, 'all']} "
        "(all: the robot preset's in the loop, every installed one compared)",
    )
    ap.add_argument("--source", default="kinematic", help="states: kinematic (rollout) or dart (closed loop)")
    ap.add_argument("--samples", type=int, default=BenchConfig.samples, help="recorded QPs for the side-by-side")
    ap.add_argument(
        "--walk-seconds",
        type=float,
        default=BenchConfig.walk_seconds,
        help="simulated seconds of the DART walk for the real-time factor (kinematic source)",
    )
    ap.add_argument(
        "--baseline",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="MPCParams override of an A/B controller timed on the same states (repeatable)",
    )
    ap.add_argument(
        "--walks",
        default="all",
        help=f"closed-loop walks in DART: all ({','.join(WALKS)}), none, or ROBOT:GAIT[:push],...",
    )
    ap.add_argument("--walk-steps", type=int, default=None, help="steps of each walk (default: its gait preset's)")
    ap.add_argument("--quiet", action="store_true", help="no progress on stderr")
    a = ap.parse_args(argv)
    config = BenchConfig(
        robot=a.robot,
        iterations=a.iterations,
        qp_solver=a.qp_solver,
        source=a.source,
        samples=a.samples,
        walk_seconds=a.walk_seconds,
        progress=not a.quiet,
        baseline=tuple(_override(text) for text in a.baseline),
        walks=a.walks,
        walk_steps=a.walk_steps,
    )
    return config, a.json


def main(argv: list[str] | None = None) -> int:
    try:
        config, json_path = parse(argv)
        doc = bench(config)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(table(doc))
    if json_path:
        Path(json_path).write_text(json.dumps(doc, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
