"""The iteration-time benchmark and the dense QP backends.

A smoke run of ``bench/iter_time.py`` must write the benchmark contract of docs/design.md with finite,
positive, self-consistent numbers. Each installed dense backend must solve recorded JIS-MPC
QPs (as recorded, and pushed against the ZMP bounds so that inequalities are active) within
their constraints, with OSQP's multiplier convention, to OSQP's solution.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from jismpc.app.run import WalkConfig, make_controller, make_plan
from jismpc.control.mpc import JISMPC, MPCParams
from jismpc.control.qp import QP, OSQPSolver, solve_active_set
from jismpc.control.solvers import available
from jismpc.model.robot import Robot
from jismpc.plan.footstep_plan import GAITS

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "bench" / "iter_time.py"
X_TOL = 1e-4  # |x_backend[:nv] - x_osqp[:nv]|_inf / (1 + |x_osqp[:nv]|_inf)
OBJ_TOL = 1e-8  # |f_backend - f_osqp| / (1 + |f_osqp|)
VIOLATION_TOL = 1e-7  # constraint violation, same units as the rows (m, rad, m/s)


def load_bench():
    """``bench/iter_time.py`` as a module (``bench/`` is not a package)."""
    if "iter_time" not in sys.modules:
        spec = importlib.util.spec_from_file_location("iter_time", BENCH)
        module = importlib.util.module_from_spec(spec)
        sys.modules["iter_time"] = module  # dataclasses look their module up while being defined
        spec.loader.exec_module(module)
    return sys.modules["iter_time"]


def run_bench(*args: str, tmp_path: Path) -> subprocess.CompletedProcess:
    # the environment as it is: the installed package (or the caller's PYTHONPATH) is the one benchmarked
    return subprocess.run(
        [sys.executable, str(BENCH), *args], capture_output=True, text=True, cwd=tmp_path, timeout=120
    )


# ---------------------------------------------------------------------------- the benchmark
@pytest.fixture(scope="module")
def smoke(tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("bench")
    out = tmp / "bench.json"
    proc = run_bench(
        "--iterations",
        "5",
        "--samples",
        "2",
        "--walk-seconds",
        "0.2",
        "--walks",
        "g1:standard",
        "--walk-steps",
        "2",
        "--json",
        str(out),
        "--quiet",
        tmp_path=tmp,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""  # --quiet
    assert "assemble speedup" in proc.stdout and "g1:standard" in proc.stdout
    return json.loads(out.read_text())


def _positive(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0


def test_contract_keys_are_finite_positive_numbers(smoke):
    for key in ("median", "p95", "max"):
        assert _positive(smoke["iter_ms"][key]), key
    for part in ("linearize", "assemble", "solve", "other"):
        assert _positive(smoke["breakdown_ms"][part]), part
    assert _positive(smoke["assemble_speedup_vs_numpy"])
    for key in ("variables", "eq", "ineq"):
        assert isinstance(smoke["qp"][key], int) and smoke["qp"][key] > 0, key
    assert _positive(smoke["real_time_factor"])
    m = smoke["machine"]
    assert _positive(m["cores"]) and all(isinstance(m[k], str) and m[k] for k in ("cpu", "python", "numpy", "osqp"))


def test_numbers_are_consistent(smoke):
    """Order statistics are ordered, the parts fit in the total, the QP has the controller's size."""
    for s in (smoke["iter_ms"], *smoke["parts_ms"].values()):
        assert s["median"] <= s["p95"] <= s["max"]
    b = smoke["breakdown_ms"]
    assert b["linearize"] + b["assemble"] + b["solve"] <= smoke["iter_ms"]["max"]
    robot = Robot("g1")
    params = make_controller(WalkConfig(), robot, make_plan(robot, GAITS["standard"])).params
    assert smoke["loop_solver"] == params.qp_solver  # no --qp-solver: the robot preset's solver in the loop
    q = smoke["qp"]
    assert q["variables"] == params.C * robot.nv
    assert q["eq"] + q["ineq"] <= q["rows"]
    assert smoke["timed_iterations"] == 4  # iteration 0 (the solver's setup) is not timed
    it = smoke["solver_iterations"]
    assert 0 <= it["median"] <= it["p95"] <= it["max"]
    cl = smoke["closed_loop"]
    assert smoke["real_time_factor"] == pytest.approx(cl["sim_time_s"] / cl["wall_time_s"], rel=1e-9)
    assert cl["sim_time_s"] == pytest.approx(0.2, abs=0.011) or cl["fell"]
    loop = f"{smoke['loop_solver']} (in loop)"
    assert set(smoke["qp_solvers"]) == {loop, *(f"{b} (cold)" for b in available())}
    for name, s in smoke["qp_solvers"].items():
        assert _positive(s["solve_ms"]["median"]) and s["failures"] == 0, name


def test_the_walks_are_the_users_walks(smoke):
    """The per-gait table: one closed-loop walk in DART per entry, with its step time and parts from its summary."""
    (row,) = smoke["walks"]
    assert row["walk"] == "g1:standard" and row["outcome"] == "walked" and row["steps"] == "2/2"
    assert row["qp_failures"] == 0 and row["iterations"] > 100
    assert row["deadline_ms"] == 0 and row["fallbacks"] == row["deadline_misses"] == 0  # jismpc walk's: none
    assert 0 <= row["over_budget_steps"] < row["iterations"]
    ms = row["iter_ms"]
    assert 0 < ms["median"] <= ms["p95"] <= ms["max"]
    parts = row["parts_ms"]
    assert all(_positive(parts[p]) for p in ("linearize", "solve", "other")) and parts["assemble"] >= 0
    assert sum(parts.values()) <= ms["p95"]
    assert _positive(row["real_time_factor"])


@pytest.mark.parametrize(
    "args, flag",
    [
        (("--qp-solver", "cplex"), "--qp-solver"),
        (("--walks", "g1:sprint"), "--walks"),
        (("--walks", "nao:standard"), "--walks"),
        (("--walk-steps", "0"), "--walk-steps"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, flag):
    proc = run_bench(*args, tmp_path=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and flag in lines[0] and ("daqp" in lines[0] or flag != "--qp-solver")
    assert proc.stdout == ""


def test_kkt_certificate_accepts_the_optimum_and_rejects_a_perturbation(recorded):
    bench = load_bench()
    qp = recorded["pushed"]
    x = solve_active_set(qp, OSQPSolver(qp.n, qp.A != 0).solve(qp).x)
    assert max(bench.kkt_residuals(qp, x).values()) < 1e-9
    rng = np.random.default_rng(0)
    Ax = qp.A @ x
    active = (qp.lo == qp.hi) | (np.abs(Ax - qp.lo) < 1e-7) | (np.abs(Ax - qp.hi) < 1e-7)
    assert np.sum(active & (qp.lo < qp.hi)) >= 1
    dx = rng.standard_normal(qp.n)
    dx -= np.linalg.pinv(qp.A[active]) @ (qp.A[active] @ dx)  # a feasible move along the active set
    r = bench.kkt_residuals(qp, x + 1e-2 * dx)
    assert r["primal"] < 1e-9 and r["stationarity"] > 1e-6


# ---------------------------------------------------------------------------- dense backends
@pytest.fixture(scope="module")
def recorded() -> dict[str, QP]:
    """A QP recorded from the controller on its kinematic rollout, and the same QP with a
    gradient pushing the ZMP against its upper bounds (same feasible set, inequalities active)."""
    robot = Robot("g1")
    plan = make_plan(robot, GAITS["standard"].replace(steps=1))
    # fixed weights (an earlier G1 preset): these tests compare solvers on one given QP whatever the
    # presets become (the pushed QP is ill-posed for some weights: OSQP then stops at max_iter)
    ctrl = JISMPC(robot, plan, MPCParams(w_acc=1e-2, w_feet=2e3, w_feet_vel=50.0, w_torso=3.0))
    q, v = robot.q0.copy(), np.zeros(robot.nv)
    for k in range(3):
        out = ctrl.step(0.01 * k, q, v, keep_qp=True)
        q, v = robot.integrate(q, v, out.nu_dot, 0.01)
    qp = out.qp
    a, b = qp.blocks[qp.row_names.index("zmp")]
    push = 10.0 * np.abs(qp.H).max()  # reaches the bounds (asserted below), not so far as to be ill-posed
    pushed = QP(qp.H, qp.g - push * qp.A[a:b].sum(axis=0), qp.A, qp.lo, qp.hi, qp.row_names, qp.blocks)
    return {"recorded": qp, "pushed": pushed, "nv": robot.nv}


@pytest.fixture(scope="module")
def osqp_solutions(recorded) -> dict:
    out = {}
    for name in ("recorded", "pushed"):
        qp = recorded[name]
        sol = OSQPSolver(qp.n, qp.A != 0).solve(qp)
        assert sol.ok
        # the reference is the exact optimum from OSQP's active set (OSQP alone may stop unpolished)
        out[name] = dataclasses.replace(sol, x=solve_active_set(qp, sol.x))
    ineq = recorded["pushed"].lo < recorded["pushed"].hi
    assert np.sum(np.abs(out["pushed"].y[ineq]) > 1e-6) >= 1, "the pushed QP should have active inequalities"
    return out


# the adapters against an exact optimum, their warm starts and the registry's errors: tests/test_solvers.py


def test_baseline_steps_an_ab_controller_on_the_same_states(tmp_path):
    out = tmp_path / "ab.json"
    proc = run_bench(
        "--iterations",
        "5",
        "--samples",
        "2",
        "--walk-seconds",
        "0.2",
        "--walks",
        "none",
        "--qp-solver",
        "daqp",
        "--baseline",
        "qp_solver=proxqp",
        "--json",
        str(out),
        "--quiet",
        tmp_path=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    assert "A/B on the same states" in proc.stdout
    doc = json.loads(out.read_text())
    b = doc["baseline"]
    assert b["overrides"] == {"qp_solver": "proxqp"}
    assert doc["loop_solver"] == "daqp" and b["loop_solver"] == "proxqp"  # --qp-solver, then the override
    assert "condensed QP solved by daqp" in proc.stdout
    assert _positive(b["iter_ms"]["median"]) and _positive(b["real_time_factor"])
    assert b["qp_failures"] == doc["qp_failures"] == 0
    assert b["nu_dot_max_diff"] < 1e-6  # the same exact optimum either way


def test_baseline_takes_controller_options_too(tmp_path):
    """An MPCParams field as the A/B change: the varying-height ZMP rows, timed on the same states."""
    out = tmp_path / "ab.json"
    proc = run_bench(
        "--iterations",
        "5",
        "--samples",
        "2",
        "--walk-seconds",
        "0.2",
        "--walks",
        "none",
        "--qp-solver",
        "osqp",
        "--baseline",
        "zmp_height=varying",
        "--json",
        str(out),
        "--quiet",
        tmp_path=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    b = json.loads(out.read_text())["baseline"]
    assert b["overrides"] == {"zmp_height": "varying"} and _positive(b["iter_ms"]["median"])
    assert b["walk"] == {"zmp_height": "varying"}  # the A/B walk's summary: the option reached its controller


def test_bad_baseline_override_is_exit_2(tmp_path):
    # eps_abs: an OSQP setting, not an MPCParams field (the solvers' settings are their adapters')
    for bad in (
        "no_such_field=1",
        "eps_abs=1e-7",
        "missing-equals",
        "zmp_height=exact",
        "qp_solver=cplex",
        'qp_settings={"hot_start": tru}',  # not JSON
        'qp_settings={"eps_abs": 1e-7}',  # not a DAQP setting: the error lists DAQP's
    ):
        proc = run_bench("--baseline", bad, "--quiet", tmp_path=tmp_path)
        assert proc.returncode == 2 and proc.stderr.startswith("error: --baseline"), (bad, proc.stderr)
