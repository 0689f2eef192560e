"""jismpc.control.solvers: every adapter against an exact KKT-certified optimum on JIS-MPC QPs, its status on an
infeasible QP, warm/hot-start reuse, the registry's errors, and the controller's deadline fallback."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from jismpc.app.run import make_plan
from jismpc.control.mpc import JISMPC, MPCParams
from jismpc.control.qp import QP, solve_active_set
from jismpc.control.solvers import available, make_solver, residuals
from jismpc.errors import ConfigError
from jismpc.model.robot import Robot
from jismpc.plan.footstep_plan import GAITS

ADAPTERS = available()
# error allowed on the first-node accelerations (relative): PIQP, an interior-point method, stops 1e-6..1e-4
# off the vertex of the active set (docs/solvers.md); the others land on it
ACCURACY = {"piqp": 1e-4}
DT = 0.01


@pytest.fixture(scope="module")
def robot():
    return Robot("g1")


def _controller(robot, **params):
    plan = make_plan(robot, GAITS["standard"].replace(steps=2))
    return JISMPC(robot, plan, MPCParams(qp_solver="daqp", **params))


@pytest.fixture(scope="module")
def recorded(robot):
    """Consecutive condensed QPs of a kinematic rollout of G1's standard gait, from standing into the first
    step (iterations 60-66 and 120-126: double support, then the first step's start)."""
    mpc = _controller(robot)
    q, v = robot.q0.copy(), np.zeros(robot.nv)
    qps = []
    for k in range(127):
        out = mpc.step(k * DT, q, v, keep_qp=k in set(range(60, 67)) | set(range(120, 127)))
        if out.qp is not None:
            qps.append(out.qp)
        q, v = robot.integrate(q, v, out.nu_dot, DT)
    return qps


def _exact(qp: QP, guess: np.ndarray) -> np.ndarray:
    """The optimum on the active set of ``guess`` (a dense KKT solve with NumPy), certified by the KKT
    conditions: feasible, stationary with multipliers of the right sign on the active rows."""
    x = solve_active_set(qp, guess)
    Ax = qp.A @ x
    eq = qp.lo == qp.hi
    at_hi = ~eq & np.isclose(Ax, qp.hi, rtol=0, atol=1e-7 * (1 + np.abs(Ax)))
    at_lo = ~eq & ~at_hi & np.isclose(Ax, qp.lo, rtol=0, atol=1e-7 * (1 + np.abs(Ax)))
    rows = np.flatnonzero(eq | at_hi | at_lo)
    grad = qp.H @ x + qp.g
    y = np.linalg.lstsq(qp.A[rows].T, -grad, rcond=None)[0]
    scale = 1 + np.abs(grad).max()
    assert qp.violation(x).max() <= 1e-8
    assert np.abs(grad + qp.A[rows].T @ y).max() <= 1e-8 * scale
    assert (y[at_hi[rows]] >= -1e-8 * scale).all() and (y[at_lo[rows]] <= 1e-8 * scale).all()
    return x


@pytest.mark.parametrize("name", ADAPTERS)
def test_adapter_matches_the_exact_optimum_warm_started_in_sequence(recorded, name):
    solver = make_solver(name)
    prev = None
    nv = recorded[0].n // MPCParams.C
    for qp in recorded:
        sol = solver.solve_qp(qp, *(() if prev is None else (prev.x, prev.y)))
        assert sol.ok, (name, sol.status)
        x = _exact(qp, sol.x)
        scale = 1 + np.abs(x[:nv]).max()
        assert np.abs(sol.x[:nv] - x[:nv]).max() <= ACCURACY.get(name, 1e-5) * scale, name  # the accelerations applied
        prim, dual = residuals(qp, sol.x, sol.y)
        assert prim <= 1e-5 * scale and dual <= 1e-3 * (1 + np.abs(qp.g).max()), (name, prim, dual)
        prev = sol


@pytest.mark.parametrize("name", ADAPTERS)
def test_infeasible_qp_is_a_failed_status_not_an_answer(name):
    # x0 + x1 >= 2 and x0 + x1 <= 1: no point satisfies both
    qp = QP(
        np.eye(2),
        np.zeros(2),
        np.array([[1.0, 1.0], [1.0, 1.0], [1.0, 0.0]]),
        np.array([2.0, -np.inf, -5.0]),
        np.array([np.inf, 1.0, 5.0]),
    )
    sol = make_solver(name).solve_qp(qp)
    assert not sol.ok and sol.status != "solved", (name, sol.status)


@pytest.mark.parametrize("name", ADAPTERS)
def test_invalid_data_is_a_failed_solve(recorded, name):
    bad = dataclasses.replace(recorded[0], g=np.full(recorded[0].n, np.nan))
    sol = make_solver(name).solve_qp(bad)
    assert not sol.ok and sol.status.startswith("invalid data")


def test_a_rejected_osqp_update_is_never_the_previous_problem_solved(recorded, monkeypatch):
    """OSQP keeps its previous problem when it rejects an in-place update (e.g. a KKT matrix that is not
    quasi-definite, which no check before it can foresee), and its Python wrapper drops the exit code: the
    adapter reads it and sets up anew, so the answer is the new QP's."""
    first, later = recorded[0], recorded[-1]
    solver = make_solver("osqp")
    assert solver.solve_qp(first).ok
    low = solver._solver._solver
    monkeypatch.setattr(type(low), "update_data_mat", lambda self, **kwargs: 1, raising=True)
    sol = solver.solve_qp(later)
    monkeypatch.undo()
    fresh = make_solver("osqp").solve_qp(later)
    assert solver.resetups == 1 and sol.ok and fresh.ok
    assert np.abs(sol.x - fresh.x).max() < 1e-6 * (1 + np.abs(fresh.x).max())


def test_a_qp_osqp_cannot_factor_is_a_failed_solve_and_the_next_one_solved(recorded):
    """OSQP raises from its setup when the KKT matrix cannot be factored (a non-convex H): a failed solve with
    the reason, not an exception; the next valid QP is set up anew and solved."""
    qp = recorded[0]
    concave = dataclasses.replace(qp, H=qp.H - 2.0 * np.abs(qp.H).sum(axis=1).max() * np.eye(qp.n))
    solver = make_solver("osqp")
    bad = solver.solve_qp(concave)
    assert not bad.ok and "OSQP setup failed" in bad.status and not np.isfinite(bad.prim_res), bad.status
    good, fresh = solver.solve_qp(qp), make_solver("osqp").solve_qp(qp)
    assert good.ok and np.abs(good.x - fresh.x).max() < 1e-6 * (1 + np.abs(fresh.x).max())


@pytest.mark.parametrize("name", [n for n in ("osqp", "daqp", "proxqp") if n in ADAPTERS])
def test_warm_start_takes_fewer_iterations_than_a_cold_start(recorded, name):
    """The previous QP's answer as the start of the next (as the loop does): fewer iterations over the
    sequence than starting every QP cold, the same optimum."""
    warm, cold = make_solver(name), make_solver(name)
    prev, it_warm, it_cold = None, 0, 0
    for qp in recorded[7:]:
        w = warm.solve_qp(qp, *(() if prev is None else (prev.x, prev.y)))
        c = cold.solve_qp(qp, np.zeros(qp.n), np.zeros(qp.A.shape[0])) if name == "osqp" else cold.solve_qp(qp)
        assert w.ok and c.ok
        if name != "osqp" or (w.polished and c.polished):  # an unpolished ADMM answer is only eps-accurate
            assert np.abs(w.x[:26] - c.x[:26]).max() <= 1e-5 * (1 + np.abs(c.x[:26]).max())
        it_warm, it_cold, prev = it_warm + w.iterations, it_cold + c.iterations, w
    assert it_warm < it_cold, (name, it_warm, it_cold)


@pytest.mark.parametrize("name", ADAPTERS)
def test_a_time_limit_stops_the_solver(recorded, name):
    solver = make_solver(name)
    solver.solve_qp(recorded[0])  # set up; ProxQP and PIQP learn their time per iteration
    solver.time_limit_ms = 1e-6
    sol = solver.solve_qp(recorded[-1])
    if name in ("daqp",) and sol.ok:  # an active-set solve may finish in its first iteration, before any check
        assert sol.iterations <= 2
        return
    assert not sol.ok and "time limit" in sol.status, (name, sol.status)


def test_registry_and_settings_errors_list_the_valid_names():
    with pytest.raises(ConfigError, match="valid: .*daqp.*osqp.*piqp.*proxqp"):
        make_solver("gurobi")
    with pytest.raises(ConfigError, match="qp_solver: unknown 'cplex'; valid"):
        MPCParams(qp_solver="cplex")
    from jismpc.control.solvers.daqp import DAQPSettings
    from jismpc.control.solvers.osqp import OSQPSettings

    with pytest.raises(ConfigError, match="iter_limit"):
        DAQPSettings(iter_limit=0)
    with pytest.raises(ConfigError, match="eps_abs"):
        OSQPSettings(eps_abs=-1.0)
    with pytest.raises(ConfigError, match="deadline_ms"):
        MPCParams(deadline_ms=-1.0)
    with pytest.raises(ConfigError, match=r"unknown daqp setting\(s\) \['eps_abs'\]; valid: .*eliminate_equalities"):
        MPCParams(qp_settings={"eps_abs": 1e-6})
    with pytest.raises(ConfigError, match="hot_start: expected True or False"):
        MPCParams(qp_settings={"hot_start": 1})


def test_daqp_on_the_equalities_null_space_equals_daqp_on_every_row(recorded):
    """The default (equalities eliminated, jismpc.control.solvers.nullspace) and DAQP given every row, each
    hot-started along the recorded sequence: the same optimum, multipliers that satisfy the KKT conditions."""
    reduced, full = make_solver("daqp"), make_solver("daqp", {"eliminate_equalities": False})
    prev_r = prev_f = None
    for qp in recorded:
        r = reduced.solve_qp(qp, *(() if prev_r is None else (prev_r.x, prev_r.y)))
        f = full.solve_qp(qp, *(() if prev_f is None else (prev_f.x, prev_f.y)))
        assert r.ok and f.ok
        assert np.abs(r.x - f.x).max() <= 1e-8 * (1 + np.abs(f.x).max())
        prim, dual = residuals(qp, r.x, r.y)
        assert prim <= 1e-9 * (1 + np.abs(r.x).max()) and dual <= 1e-8 * (1 + np.abs(qp.g).max()), (prim, dual)
        prev_r, prev_f = r, f


@pytest.mark.parametrize("name", ["daqp", "proxqp", "piqp"])
def test_missing_package_is_a_config_error_naming_it(name, monkeypatch):
    import sys

    from jismpc.control.solvers import SOLVERS

    package = SOLVERS[name][2]
    monkeypatch.setitem(sys.modules, package, None)  # makes `import package` raise ImportError
    with pytest.raises(ConfigError, match=f"pip install {package}"):
        make_solver(name)


def test_update_rejects_another_shape(recorded):
    solver = make_solver("daqp")
    solver.setup(recorded[0])
    small = QP(np.eye(2), np.zeros(2), np.eye(2), -np.ones(2), np.ones(2))
    with pytest.raises(ConfigError, match="set up a new solver"):
        solver.update(small)


@pytest.mark.parametrize("qp_solver", ["daqp", "proxqp", "osqp"])
def test_deadline_overrun_returns_the_shifted_plan_counts_it_and_recovers(robot, qp_solver):
    """A deadline no solve can meet: the step returns the previous plan shifted by one control step
    (checked against this iteration's QP rows) without running the solver, counts a deadline miss and a
    fallback (not a QP failure), and the next step with time to solve is solved again."""
    plan = make_plan(robot, GAITS["standard"].replace(steps=2))
    mpc = JISMPC(robot, plan, MPCParams(qp_solver=qp_solver, deadline_ms=1e-6))
    q, v = robot.q0.copy(), np.zeros(robot.nv)
    first = mpc.step(0.0, q, v)  # the first step sets the solver up: no deadline
    assert first.ok and mpc.fallbacks == 0
    q, v = robot.integrate(q, v, first.nu_dot, DT)
    shifted = mpc._auxiliary(q, v)[2]
    late = mpc.step(DT, q, v)
    assert not late.ok and late.status.startswith("fallback:deadline")
    assert late.iterations == 0  # no time was left: the solver did not run, the step returned at once
    np.testing.assert_allclose(late.w, shifted)
    np.testing.assert_allclose(late.nu_dot, shifted[0])
    assert (mpc.fallbacks, mpc.deadline_misses, mpc.failures) == (1, 1, 0)
    assert np.isfinite(mpc.fallback_violation) and mpc.fallback_violation >= 0.0
    mpc.params = dataclasses.replace(mpc.params, deadline_ms=0.0)
    q, v = robot.integrate(q, v, late.nu_dot, DT)
    again = mpc.step(2 * DT, q, v)
    assert again.ok and (mpc.fallbacks, mpc.deadline_misses, mpc.failures) == (1, 1, 0)


def test_a_sigint_during_an_osqp_solve_is_raised_after_it_never_lost():
    """OSQP swaps in its own SIGINT handler while it solves; a Ctrl-C past its last check used to vanish, and the
    walk went on. A stand-in solver that does the same (its own handler, the signal sent to the main thread during
    the solve, a "solved" status) must still end in KeyboardInterrupt once solve_passing_interrupts returns. (The
    command line's process has no other thread a process-directed SIGINT could go to.)"""
    import signal
    import threading
    from types import SimpleNamespace

    from jismpc.control.solvers.osqp import solve_passing_interrupts

    class Swallowing:
        def solve(self, raise_error=False):
            previous = signal.signal(signal.SIGINT, lambda *_: None)  # as OSQP's listener does
            try:
                signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)
            finally:
                signal.signal(signal.SIGINT, previous)
            return SimpleNamespace(info=SimpleNamespace(status_val=1))  # OSQP_SOLVED

    outer = signal.signal(signal.SIGINT, signal.default_int_handler)  # Python's own, whatever a test left
    mask = signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    try:
        with pytest.raises(KeyboardInterrupt):
            solve_passing_interrupts(Swallowing())
            for _ in range(1000):  # the pending signal is handled at the next bytecodes
                pass
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        signal.signal(signal.SIGINT, outer)
