"""Fuzzing the command line (issue 29, 7): one Hypothesis property per command. Random argument vectors end in exit
status 0, 1 or 2, never in a traceback, and nothing is written outside the --out folder (or a default runs/ one).

CI runs a few examples per command (cheap runs: ``walk --sim ideal --steps 0``, the campaign's and the sweep's
walks and reach's inverse kinematics replaced by stand-ins, so the property covers the command line, its checks
and its files). A long run, outside CI::

    JISMPC_FUZZ_EXAMPLES=10000 python -m pytest tests/test_fuzz_cli.py
"""

from __future__ import annotations

import contextlib
import io
import os
import tempfile
from concurrent.futures import Future
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jismpc.app.cli import main

EXAMPLES = int(os.environ.get("JISMPC_FUZZ_EXAMPLES", "12"))
FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=EXAMPLES <= 50,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

NASTY = [
    "",
    " ",
    "0",
    "-0",
    "1",
    "-1",
    "2",
    "0.5",
    "0.7",
    "1e300",
    "-1e300",
    "1e-300",
    "nan",
    "inf",
    "-inf",
    "1e12",
    "100000000",
    "2147483648",
    "abc",
    "$\\frac{1}{$",
    "0:1e12:1e-6",
    "30:inf:10",
    "0.1:0.3:0.1",
    "0.2,0.3",
    ",",
    "30:180:10",
    "90,50,1.5",
    "90,1e300,1.5",
    "0,40,0.5,0.1",
    "g1",
    "talos",
    "jis",
    "is",
    "jis,is",
    "zmp",
    "osqp",
    "daqp",
    "standard",
    "short-step",
    "varying",
    "afile",
    "afile/sub",
    "link",
    "full",
    "o",
    "o/deeper",
    "/dev/null",
    "-h-",
    "--",
    "\x00",
    "é",
    "0.6,0.7",
]
VALUES = st.one_of(
    st.sampled_from(NASTY),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**12), 10**12).map(str),
    st.text(max_size=6),
)
PATHS = st.sampled_from(["o", "o/deeper", "full", "link", "afile", "afile/sub", "", "/dev/null", "runs", "o\x00x"])
# footstep plan files: the sandbox's standing.json (G1's soles, no step) and broken.json, or any path above
PLANS = st.one_of(st.sampled_from(["standing.json", "broken.json", "missing.json"]), PATHS)
TRIPLES = st.one_of(
    st.sampled_from(["0,0,0", "0,0.05,0", "-0.1,0,0", "0.1,0,0.6", "0,0.3,0", "1e300,0,0", "0,0"]), VALUES
)
STANDING = (
    '{"footsteps": [{"x": 0, "y": -0.1185, "yaw": 0, "side": "right"},\n'
    '               {"x": 0, "y": 0.1185, "yaw": 0, "side": "left"}], "single_support": 0.6}\n'
)

FLAGS = {  # flag -> value strategy (None: a switch)
    "walk": {
        "--robot": VALUES,
        "--gait": VALUES,
        "--speed": VALUES,
        "--step-duration": VALUES,
        "--single-support": VALUES,
        "--com-height": VALUES,
        "--controller": VALUES,
        "--track": VALUES,
        "--zmp-height": VALUES,
        "--qp-solver": VALUES,
        "--push": VALUES,
        "--no-joint-limits": None,
        "--no-gait-tuning": None,
        "--out": PATHS,
        "--overwrite": None,
        "--step": TRIPLES,
    },
    # without --steps 0 (FIXED): a plan file and a target set the count; cheap ones walk 0 steps, e.g. --to 0,0,0
    "walk-plan": {
        "--robot": VALUES,
        "--gait": VALUES,
        "--step-duration": VALUES,
        "--single-support": VALUES,
        "--speed": VALUES,
        "--com-height": VALUES,
        "--footsteps": PLANS,
        "--to": TRIPLES,
        "--no-gait-tuning": None,
        "--out": PATHS,
        "--overwrite": None,
    },
    "plan": {
        "--robot": VALUES,
        "--gait": VALUES,
        "--speed": VALUES,
        "--step-duration": VALUES,
        "--steps": VALUES,
        "--single-support": VALUES,
        "--step": TRIPLES,
        "--to": TRIPLES,
        "--no-gait-tuning": None,
    },
    "push-campaign": {
        "--robot": VALUES,
        "--controllers": VALUES,
        "--directions": VALUES,
        "--forces": VALUES,
        "--time": VALUES,
        "--duration": VALUES,
        "--speed": VALUES,
        "--workers": VALUES,
        "--mode": VALUES,
        "--scheduler": VALUES,
        "--out": PATHS,
        "--overwrite": None,
    },
    "sweep": {
        "--robot": VALUES,
        "--controller": VALUES,
        "--speeds": VALUES,
        "--step-durations": VALUES,
        "--single-support-fractions": VALUES,
        "--max-stride": VALUES,
        "--steps": VALUES,
        "--sim": VALUES,
        "--workers": VALUES,
        "--out": PATHS,
        "--overwrite": None,
    },
    "reach": {
        "--robot": VALUES,
        "--gait": VALUES,
        "--speed": VALUES,
        "--step-duration": VALUES,
        "--single-support": VALUES,
        "--heights": VALUES,
        "--pelvis-yaw": VALUES,
        "--arm-range": VALUES,
        "--heel-toe": VALUES,
        "--out": PATHS,
        "--overwrite": None,
    },
    "experiment": {"--robot": VALUES, "--workers": VALUES, "--sim": VALUES, "--out": PATHS, "--overwrite": None},
}
FIXED = {
    "walk": ["--sim", "ideal", "--steps", "0", "--no-replay", "--quiet"],
    "push-campaign": ["--quiet"],
    "walk-plan": ["--sim", "ideal", "--no-replay", "--quiet"],
    "plan": [],
    "sweep": ["--quiet", "--steps", "1"],
    "reach": [],
    "experiment": ["--quiet"],
}


def argv_of(command: str, positional=None):
    flags = FLAGS[command]
    pair = st.sampled_from(sorted(flags)).flatmap(
        lambda f: st.just([f]) if flags[f] is None else flags[f].map(lambda v, f=f: [f, v])
    )
    name = command.removesuffix("-plan")  # walk-plan: the walk command with other flags
    return st.lists(pair, max_size=6).map(
        lambda pairs: [
            name,
            *([] if positional is None else [positional]),
            *FIXED[command],
            *(x for p in pairs for x in p),
        ]
    )


@contextlib.contextmanager
def sandbox():
    """A fresh current folder holding a file, a non-empty folder, a link and a victim file outside them."""
    old = os.getcwd()
    with tempfile.TemporaryDirectory() as root:
        base = Path(root) / "cwd"
        base.mkdir()
        (base / "afile").write_text("a file")
        (base / "full").mkdir()
        (base / "full" / "keep.txt").write_text("keep")
        (Path(root) / "victim.txt").write_text("precious")
        (base / "link").symlink_to(Path(root) / "victim.txt")
        (base / "standing.json").write_text(STANDING)
        (base / "broken.json").write_text(STANDING.replace("0.1185", '"x"', 1))
        os.chdir(base)
        try:
            yield base
        finally:
            os.chdir(old)


def tree(base: Path) -> dict[str, bytes | None]:
    out = {}
    for path in sorted(base.parent.rglob("*")):
        rel = str(path.relative_to(base.parent))
        out[rel] = path.read_bytes() if path.is_file() and not path.is_symlink() else None
    return out


def outs_of(argv: list[str]) -> list[str]:
    outs = [argv[i + 1] for i, a in enumerate(argv[:-1]) if a in ("--out", "--ou")]
    return outs + [a.split("=", 1)[1] for a in argv if a.startswith("--out=")]


def check(argv: list[str]) -> int:
    """Run ``jismpc argv`` in a sandbox: an exit status in {0, 1, 2}, no traceback, new files only under --out."""
    with sandbox() as base:
        before = tree(base)
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(argv)
            except SystemExit as exc:  # argparse's --help (a value of "-h" reads as the flag)
                code = exc.code
        assert code in (0, 1, 2), (argv, code, err.getvalue())
        assert "Traceback" not in err.getvalue()
        if code == 2:
            assert len([x for x in err.getvalue().splitlines() if x.strip()]) == 1, err.getvalue()
        after = tree(base)
        allowed = [Path("cwd") / "runs"] + [Path("cwd") / o for o in outs_of(argv) if o.strip() and "\x00" not in o]
        for rel, data in after.items():
            if rel in before and before[rel] == data:
                continue
            path = Path(rel)
            assert rel not in before or (base.parent / rel).is_dir(), f"{rel} changed: {argv}"
            assert any(
                path == a
                or a in path.parents
                or path.name.startswith(f"{a.name}.incomplete")
                or (path in a.parents and (base.parent / rel).is_dir())
                for a in allowed
            ), f"{rel} written: {argv}"  # (the target's parents: made for it)
        assert (base.parent / "victim.txt").read_text() == "precious"
        return code


# --- stand-ins for the expensive work (same signatures, same outputs' shapes) ---------------------------


@contextlib.contextmanager
def _serial_pool(executor="process", workers=None, scheduler=None):
    from jismpc.app.jobs import _check_executor

    _check_executor(executor, workers, scheduler)

    def submit(fn, arg):
        future = Future()
        future.set_result(fn(arg))
        return future

    yield submit, set


def _walk_stand_in(config, out_dir=None, progress=None, sim_config=None):
    push = config.push.force_n if config.push is not None else 0.0
    steps = config.gait_params().steps
    summary = dict(
        fell=push > 100.0,
        sim_time_s=1.0,
        wall_time_s=0.1,
        steps_completed=steps,
        steps_planned=steps,
        qp_failures=0,
        max_zmp_violation_m=0.0,
    )
    return SimpleNamespace(summary=summary)


def _run_walk_stand_in(job):
    Path(job.run_dir).mkdir(parents=True, exist_ok=True)
    swings = [
        dict(
            apex_m=0.05,
            apex_planned_m=0.06,
            height_at_land_m=0.001,
            touchdown_s=1.0,
            touchdown_delay_s=0.01,
            landing_error_m=0.002,
        )
    ]
    summary = dict(
        fell=False,
        qp_failures=0,
        steps_completed=1,
        steps_planned=1,
        swings=swings,
        iter_ms=dict(median=1.0, p95=2.0, max=3.0),
        max_zmp_violation_m=0.0,
    )
    row = dict(label=job.label, fell=False, steps_completed=1, steps_planned=1, error=None)
    return dict(row=row, trace=None, summary=summary)


def _stride_reach_stand_in(robot, step_length, step_duration, single_support, heights, problem):
    event = dict(reachable=True, residual=0.0, at_limits=(), com_ahead_m=0.1)
    return [dict(com_height_m=float(z), window_m=None, margin_m=None, touchdown=event, lift_off=event) for z in heights]


@pytest.fixture
def stand_ins(monkeypatch):
    import jismpc.app.campaign as campaign
    import jismpc.app.experiments as experiments
    import jismpc.app.jobs as jobs
    import jismpc.app.sweep as sweep
    import jismpc.control.reach as reach

    monkeypatch.setattr(campaign, "job_pool", _serial_pool)
    monkeypatch.setattr(jobs, "job_pool", _serial_pool)  # run_jobs's (the sweep's and the experiments')
    monkeypatch.setattr(campaign, "walk", _walk_stand_in)
    monkeypatch.setattr(sweep, "run_walk", _run_walk_stand_in)
    monkeypatch.setattr(experiments, "run_walk", _run_walk_stand_in)
    monkeypatch.setattr(reach, "stride_reach", _stride_reach_stand_in)


# --- one property per command ---------------------------------------------------------------------------


@pytest.mark.parametrize("command", ["walk", "walk-plan", "plan", "push-campaign", "sweep", "reach"])
@FUZZ
@given(data=st.data())
def test_fuzz_command(stand_ins, command, data):
    check(data.draw(argv_of(command), label="argv"))


@FUZZ
@given(
    argv=st.sampled_from(["gaits", "joint-limits", "tracking", "push-campaign", "dance", ""]).flatmap(
        lambda name: argv_of("experiment", positional=name)
    )
)
def test_fuzz_experiment(stand_ins, argv):
    check(argv)


@FUZZ
@given(argv=st.lists(st.one_of(st.sampled_from(["--robot", "--out", "-x", "walk", "fly"]), VALUES), max_size=5))
def test_fuzz_any_argument_vector(argv):
    """Without a command or with junk: bad input (argparse's own errors included) is exit 2 and one line."""
    check(argv)


@FUZZ
@given(
    summary=st.binary(max_size=300) | st.sampled_from([b'{"robot": "g1"}', b"[]", b"\xff\xfe", b'{"a": NaN}']),
    log=st.binary(max_size=300) | st.sampled_from([b"t\n1e12\n", b"t,base_x\n0,0\n", b"", b"\x00" * 10]),
)
def test_fuzz_replay_files(summary, log):
    """replay on a folder whose summary.json and log.csv hold random bytes: exit 2, one line naming a file,
    nothing written."""
    with sandbox() as base:
        (base / "o").mkdir()
        (base / "o" / "summary.json").write_bytes(summary)
        (base / "o" / "log.csv").write_bytes(log)
        err = io.StringIO()
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            code = main(["replay", "o"])
        assert code == 2 and len(err.getvalue().strip().splitlines()) == 1, err.getvalue()
        assert "summary.json" in err.getvalue() or "log.csv" in err.getvalue()
        assert sorted(p.name for p in (base / "o").iterdir()) == ["log.csv", "summary.json"]


ARRAYS = st.sampled_from([(), (0,), (1,), (2,), (3,), (2, 2), (3, 2), (2, 3), (3, 7), (1, 1, 1)]).flatmap(
    lambda shape: st.sampled_from([np.float64, np.int64, np.complex128, np.bool_, np.str_]).map(
        lambda dtype: np.ones(shape, dtype=dtype) if dtype is not np.str_ else np.full(shape, "a")
    )
)


@FUZZ
@given(
    arrays=st.dictionaries(st.sampled_from(["H", "g", "A", "lo", "hi", "row_names", "blocks", "x"]), ARRAYS),
    raw=st.none() | st.binary(max_size=200),
)
def test_fuzz_diagnose_files(arrays, raw):
    """diagnose on an .npz of random arrays (or random bytes): exit 0 or 2, never a traceback."""
    with sandbox() as base:
        path = base / "qp.npz"
        if raw is not None:
            path.write_bytes(raw)
        else:
            np.savez(path, **arrays)
        err = io.StringIO()
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            code = main(["diagnose", str(path)])
        assert code in (0, 2), err.getvalue()
        if code == 2:
            assert len(err.getvalue().strip().splitlines()) == 1 and "qp.npz" in err.getvalue()
