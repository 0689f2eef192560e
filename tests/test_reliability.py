"""The cases of issue 29's "Why", one test each: bad input is exit 2 and one line (nothing written), a blow-up is
a fall (exit 1, files written), crafted files are named with their field, the API raises ConfigError."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from jismpc.app.cli import main
from jismpc.errors import ConfigError

WALK0 = ["walk", "--sim", "ideal", "--steps", "0", "--quiet", "--no-replay"]


def run(argv: list[str]) -> tuple[int, str, str]:
    """``jismpc argv`` in this process: (exit status, stdout, stderr); an exception escaping is a traceback."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def assert_bad_input(argv, needle, cwd):
    before = sorted(p.name for p in cwd.iterdir())
    code, _, err = run(argv)
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and lines[0].startswith("jismpc: error:"), err
    assert needle in lines[0], lines[0]
    assert sorted(p.name for p in cwd.iterdir()) == before  # nothing written


BAD_ARGUMENTS = [  # issue 29, 4 and 5: each once a traceback, a MemoryError, a silent run or a flood of OSQP lines
    (["walk", "--controller", "is", "--qp-solver", "daqp"], "--qp-solver"),
    (["walk", "--controller", "is", "--track", "zmp"], "--track"),
    (["walk", "--steps", "100000000"], "--steps"),
    (["walk", "--speed", "1e300"], "--speed"),
    (["walk", "--push", "90,1e300,1.5"], "force_n"),
    (["walk", "--step-duration", "1e6", "--single-support", "5e5"], "--step-duration"),
    (["walk", "--step-duration", "0.001"], "--step-duration"),
    (["walk", "--steps", "2", "--push", "90,50,100"], "inside the plan"),
    (["walk", "--com-height", "50"], "--com-height"),
    (["walk", "--out", ""], "--out"),
    (["push-campaign", "--forces", "30:inf:10"], "--forces"),
    (["push-campaign", "--forces", "1:1e12:1"], "at most 500"),
    (["push-campaign", "--directions", "100000"], "--directions"),
    (["push-campaign", "--forces", "2.225073858507e-311"], "--forces"),  # found by the fuzz suite: radial.png failed
    (["push-campaign", "--time", "1e300"], "--time"),
    (["push-campaign", "--workers", "100000"], "--workers"),
    (["push-campaign", "--controllers", "jis,lqr"], "controllers"),
    (["reach", "--heights", "0.1:1e12:0.001"], "at most 500"),
    (["reach", "--speed", "inf"], "--speed"),
    (["sweep", "--speeds", "0:1e9:1e-9"], "at most 500"),
    (["experiment", "gaits", "--workers", "0"], "--workers"),
    (["walk", "\x1e0"], "unrecognized arguments: \\x1e0"),  # found by the fuzz suite: a control character
    (["walk", "one\ntwo"], "unrecognized arguments: one\\ntwo"),  # broke the one line in two
]


@pytest.mark.parametrize("argv,needle", BAD_ARGUMENTS)
def test_bad_arguments_are_one_line_and_exit_2(tmp_path, monkeypatch, argv, needle):
    monkeypatch.chdir(tmp_path)
    assert_bad_input(argv, needle, tmp_path)


def test_a_simulator_blow_up_is_a_fall_with_its_files(tmp_path, monkeypatch):
    """Issue 29, 5: a state that stops being finite (DART blown up) is a fall: exit 1, summary and log written."""
    from jismpc.sim.ideal import IdealLoop

    state = IdealLoop.state

    def blown(self):
        q, v = state(self)
        return (q * np.nan, v) if self.time > 0.5 else (q, v)

    monkeypatch.setattr(IdealLoop, "state", blown)
    code, out, err = run([*WALK0[:-1], "--steps", "1", "--out", str(tmp_path / "X")])
    assert code == 1 and "FELL" in out and "Traceback" not in err, err
    summary = json.loads((tmp_path / "X" / "summary.json").read_text())
    assert summary["fell"] is True and 0.5 < summary["sim_time_s"] < 0.6


def test_what_a_library_prints_goes_to_stderr(tmp_path):
    """Issue 29, 5: C-level output (OSQP's 'ERROR in validate_data' was ~800 lines on stdout) never reaches stdout."""
    code = (
        "import os, sys, jismpc.app.run as r, jismpc.app.cli as c\n"
        "walk = r.walk\n"
        "def noisy(*a, **k):\n"
        "    os.write(1, b'ERROR in validate_data\\n')\n"
        "    return walk(*a, **k)\n"
        "r.walk = noisy\n"
        f"sys.exit(c.main({[*WALK0, '--out', 'X']!r}))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "ERROR in validate_data" in proc.stderr and "ERROR" not in proc.stdout
    assert proc.stdout.startswith("walked: 0/0 steps")


def test_bounds_beyond_osqps_infinity_are_clipped_silently(capfd):
    """Issue 29, 5: a lower bound of 1e300 passed invalid_data and made OSQP print on stdout."""
    from jismpc.control.qp import QP, OSQPSolver

    A = np.eye(2)
    qp = QP(np.eye(2), np.zeros(2), A, np.array([1e300, -np.inf]), np.array([np.inf, 1e300]))
    solution = OSQPSolver(2, A != 0).solve(qp)
    assert not solution.ok
    assert capfd.readouterr().out == ""


# --- crafted files -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "X"
    code, _, err = run([*WALK0, "--steps", "1", "--out", str(out)])
    assert code == 0, err
    return out


def crafted_run(run_dir, tmp_path, edit):
    copy = tmp_path / "copy"
    shutil.copytree(run_dir, copy)
    edit(copy)
    return copy


def _summary(**changes):
    def edit(folder):
        s = json.loads((folder / "summary.json").read_text())
        s.update(changes)
        (folder / "summary.json").write_text(json.dumps(s))

    return edit


def _log(transform):
    def edit(folder):
        (folder / "log.csv").write_bytes(transform((folder / "log.csv").read_bytes()))

    return edit


def _t_column(value: str):
    def transform(data: bytes) -> bytes:
        lines = data.decode().splitlines()
        last = lines[-1].split(",")
        last[0] = value
        return "\n".join([*lines[:-1], ",".join(last)]).encode()

    return transform


CRAFTED_RUNS = {  # issue 29, 4: replay on these was a traceback (UnicodeDecodeError, matplotlib's mathtext, memory)
    "log.csv not UTF-8": (_log(lambda b: b[:200] + b"\xff\xfe" + b[200:]), "log.csv: not UTF-8"),
    "log.csv truncated mid-row": (_log(lambda b: b[: len(b) // 2]), "log.csv"),
    "log.csv empty": (_log(lambda b: b""), "log.csv: empty"),
    "t reaching 1e12": (_log(_t_column("1e12")), "column 't'"),
    "t NaN": (_log(_t_column("nan")), "column 't'"),
    "controller mathtext": (_summary(controller="$\\frac{1}{$"), "controller"),
    "robot unknown": (_summary(robot="hrp4"), "robot"),
    "gait value text": (_summary(gait={"speed": "$x$"}), "gait"),
    "push absurd": (_summary(push={"angle_deg": 0, "force_n": 1e300, "time_s": 1, "duration_s": 0.1}), "push"),
    "summary not JSON": (lambda f: (f / "summary.json").write_text('{"robot": '), "summary.json: not valid JSON"),
    "summary NaN": (lambda f: (f / "summary.json").write_text('{"robot": NaN}'), "summary.json: not valid JSON"),
}


@pytest.mark.parametrize("case", sorted(CRAFTED_RUNS))
def test_replay_of_a_crafted_run_folder_is_exit_2_naming_the_file(run_dir, tmp_path, monkeypatch, case):
    edit, needle = CRAFTED_RUNS[case]
    folder = crafted_run(run_dir, tmp_path, edit)
    monkeypatch.chdir(tmp_path)
    before = sorted(p.name for p in folder.iterdir())
    code, _, err = run(["replay", str(folder)])
    assert code == 2 and len(err.strip().splitlines()) == 1 and needle in err, err
    assert sorted(p.name for p in folder.iterdir()) == before


def _qp_arrays(**changes):
    arrays = dict(
        H=np.eye(2),
        g=np.zeros(2),
        A=np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]),
        lo=np.array([1.0, -np.inf, -1.0]),
        hi=np.array([np.inf, 0.0, 1.0]),
        row_names=np.array(["push", "limit", "box"]),
        blocks=np.array([[0, 1], [1, 2], [2, 3]]),
    )
    return arrays | changes


def _npz(**changes):
    return lambda path: np.savez(path, **_qp_arrays(**changes))


CRAFTED_QPS = {  # issue 29, 4: BadZipFile, EOFError, IndexError, ... and a 7-column A diagnosed silently
    "0 bytes": (lambda p: p.write_bytes(b""), "not an .npz"),
    "truncated": (lambda p: (_npz()(p), p.write_bytes(p.read_bytes()[:150])), "not"),
    "a .npy": (lambda p: np.save(p.with_suffix(".npy"), np.eye(2)) or p.with_suffix(".npy").rename(p), "not an .npz"),
    "7-column A": (_npz(A=np.ones((3, 7))), "A must have shape (m, 2)"),
    "H not square": (_npz(H=np.ones((2, 3))), "H must be square"),
    "g too short": (_npz(g=np.zeros(1)), "g must have shape (2,)"),
    "NaN in H": (_npz(H=np.full((2, 2), np.nan)), "H holds NaN"),
    "lo above hi": (_npz(lo=np.array([2.0, -np.inf, -1.0]), hi=np.array([1.0, 0.0, 1.0])), "lo <= hi"),
    "blocks past the rows": (_npz(blocks=np.array([[0, 1], [1, 2], [2, 9]])), "blocks"),
    "row names missing": (
        lambda p: np.savez(p, **{k: v for k, v in _qp_arrays().items() if k != "row_names"}),
        "missing ['row_names']",
    ),
    "objects": (_npz(H=np.array([[None, 1], [1, None]], dtype=object)), "Python objects"),
    "complex": (_npz(g=np.zeros(2, dtype=complex)), "real numbers"),
}


@pytest.mark.parametrize("case", sorted(CRAFTED_QPS))
def test_diagnose_of_a_crafted_qp_file_is_exit_2_naming_the_field(tmp_path, monkeypatch, case):
    write, needle = CRAFTED_QPS[case]
    path = tmp_path / "qp_failure.npz"
    write(path)
    monkeypatch.chdir(tmp_path)
    code, _, err = run(["diagnose", str(path)])
    assert code == 2 and len(err.strip().splitlines()) == 1 and needle in err and "qp_failure.npz" in err, err


def test_a_well_formed_qp_file_is_diagnosed(tmp_path):
    np.savez(tmp_path / "qp.npz", **_qp_arrays())
    code, out, err = run(["diagnose", str(tmp_path / "qp.npz")])
    assert code == 0 and "2 variables, 3 constraint rows (push 1, limit 1, box 1)" in out, err


# --- the API ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def controllers():
    from jismpc.app.run import make_plan
    from jismpc.control.ismpc import ISMPC
    from jismpc.control.mpc import JISMPC
    from jismpc.model.robot import Robot
    from jismpc.plan.footstep_plan import GAITS

    robot = Robot("g1")
    plan = make_plan(robot, GAITS["standard"].replace(steps=1))
    return robot, plan, JISMPC(robot, plan), ISMPC(robot, plan)


def test_the_api_raises_config_error_for_bad_types_values_and_sizes(controllers):
    """Issue 29, 7: each was a TypeError, an OverflowError, a MemoryError, accepted or silently truncated."""
    from jismpc.control.feasibility import CentroidalFeasibility, FeasibilityRegion
    from jismpc.control.ismpc import ISMPCParams
    from jismpc.control.mpc import JISMPC, MPCParams

    robot, plan, jis, ism = controllers
    q, v = robot.q0, np.zeros(robot.nv)
    feas = CentroidalFeasibility(10, 20, 0.1, 0.65)
    cases = {
        "JISMPC.step(t='0')": lambda: jis.step("0", q, v),
        "ISMPC.step(t=1e300)": lambda: ism.step(1e300, q, v),
        "JISMPC.step(t=nan)": lambda: jis.step(float("nan"), q, v),
        "complex q": lambda: jis.step(0.0, q + 1j, v),
        "complex v (IS-MPC)": lambda: ism.step(0.0, q, v.astype(complex)),
        "complex com_xy": lambda: jis.step(0.0, q, v, com_xy=np.zeros(2, complex)),
        "q of strings": lambda: ism.step(0.0, np.array(["a"] * robot.nq), v),
        "JISMPC(robot, None)": lambda: JISMPC(robot, None),
        "JISMPC(None, plan)": lambda: JISMPC(None, plan),
        "MPCParams(C=100000)": lambda: MPCParams(C=100000, H=100001),
        "MPCParams(C=2**31)": lambda: MPCParams(C=2**31, H=2**31 + 1),
        "ISMPCParams(H=10**6)": lambda: ISMPCParams(H=10**6),
        "CentroidalFeasibility.f(NaN)": lambda: feas.f(np.array([np.nan, 0.0]), np.zeros(2)),
        "FeasibilityRegion.margin(NaN)": lambda: FeasibilityRegion(np.zeros(2), np.ones(2)).margin(
            np.array([np.nan, 0])
        ),
    }
    for name, call in cases.items():
        with pytest.raises(ConfigError):
            call()
            pytest.fail(f"{name} was accepted")
    assert jis.step(0.0, q, v).ok  # and the controllers still work


def test_the_cores_wrappers_refuse_aliased_output_buffers():
    """Issue 29, 7: condense(K, J, d, out=(P, d)) gave silently wrong results."""
    from jismpc import _core

    C, m, nv = 3, 2, 4
    K, _ = _core.prediction_matrices(C, 0.1)
    rng = np.random.default_rng(0)
    J, d = rng.random((C, m, nv)), rng.random((C, m))
    P, p = np.empty((C * m, C * nv), order="F"), np.empty(C * m)
    expected = _core.condense(K, J, d)
    _core.condense(K, J, d, out=(P, p))
    assert np.array_equal(P, expected[0]) and np.array_equal(p, expected[1])
    with pytest.raises(ConfigError, match="overlaps d"):
        _core.condense(K, J, d, out=(P, d.reshape(-1)))
    with pytest.raises(ConfigError, match="overlaps"):
        _core.condense(K, J, d, out=(P, P.reshape(-1, order="F")[: C * m]))
    H = np.zeros((C * nv, C * nv))
    with pytest.raises(ConfigError, match="overlaps"):
        _core.accumulate_lsq(K, J, d, np.zeros((C, m)), np.ones((C, m)), H, H[0])


@pytest.mark.parametrize("name", ["osqp", "daqp", "proxqp"])
def test_an_unbounded_qp_is_a_failure_not_a_huge_solution(name):
    """Issue 29, 7: with P = 0 and one active row of three variables the project's KKT solve reported x = -4e8 as
    a solution; that solver is gone (docs/solvers.md), and each adapter in its place reports the QP as failed."""
    from jismpc.control.qp import QP
    from jismpc.control.solvers import make_solver

    A = np.array([[1.0, 0.0, 0.0]])
    qp = QP(np.zeros((3, 3)), np.array([1.0, 2.0, 3.0]), A, np.array([1.0]), np.array([1.0]), ("row",), ((0, 1),))
    sol = make_solver(name).solve_qp(qp)
    assert not sol.ok, (sol.status, sol.x)
