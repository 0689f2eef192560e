"""The command line: bad input is one line on stderr, exit status 2, and nothing written."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

BAD = [
    (["walk", "--robot", "nao"], "--robot"),
    (["walk", "--push", "45"], "--push"),
    (["walk", "--push", "45,abc"], "--push"),
    (["walk", "--push", "1,2,3,4,5"], "--push"),
    (["walk", "--steps", "-2"], "--steps"),
    (["walk", "--speed", "fast"], "--speed"),
    (["walk", "--speed", "nan"], "--speed"),
    (["walk", "--single-support", "1.5"], "single_support"),
    (["walk", "--gait", "moonwalk"], "--gait"),
    (["walk", "--sim", "mujoco"], "--sim"),
    (["walk", "--sim", "ideal", "--push", "0,40"], "push"),
    (["walk", "--zmp-height", "exact"], "--zmp-height"),
    (["walk", "--controller", "is", "--zmp-height", "varying"], "--zmp-height"),
    (["walk", "--deadline-ms", "-1"], "--deadline-ms"),
    (["walk", "--deadline-ms", "inf"], "--deadline-ms"),
    (["walk", "--controller", "is", "--deadline-ms", "8"], "--deadline-ms"),
    (["push-campaign", "--forces", "30:10:10"], "--forces"),
    (["experiment", "dance"], "name"),
    (["diagnose", "no-such.npz"], "path"),
    (["experiment", "push-campaign", "--sim", "ideal"], "push campaign needs DART"),
    (["reach", "--robot", "nao"], "--robot"),
    (["reach", "--heights", "0.6:0.5:0.1"], "--heights"),
    (["reach", "--pelvis-yaw", "-1"], "--pelvis-yaw"),
    (["reach", "--arm-range", "4"], "arm_range"),
    (["reach", "--heel-toe", "2"], "heel_toe"),
    (["fly"], "command"),
    (["walk", "--footsteps", "no-such.json"], "no plan file at no-such.json"),
    (["walk", "--footsteps", ""], "--footsteps"),
    (["walk", "--step", "0.1,0"], "--step: expected three finite numbers DX,DY,DYAW"),
    (["walk", "--step", "0.1,0,0.7"], "dyaw"),
    (["walk", "--step", "0,0.2,0", "--sim", "ideal"], "footsteps[4] (step 3 of 10, right): the sole overlaps"),
    (["walk", "--step", "0.9,0,0", "--sim", "ideal"], "g1's legs cannot span its stride"),
    (["walk", "--step", "0.1,0,0", "--to", "1,0,0"], "not allowed with argument --step"),
    (["walk", "--to", "1,nan,0"], "--to"),
    (["walk", "--to", "1,0,0", "--steps", "3"], "--steps: the target (--to) sets the number of steps"),
    (["walk", "--step", "0.1,0,0", "--speed", "0.2"], "--speed: --step sets the strides"),
    (["plan", "--footsteps", "p.json"], "unrecognized arguments"),
]


@pytest.mark.parametrize("argv,needle", BAD)
def test_bad_input_is_one_line_and_exit_2(tmp_path, argv, needle):
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "jismpc", *argv, *(["--out", str(out)] if argv[0] == "walk" else [])],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("jismpc: error:"), proc.stderr
    assert needle in lines[0]
    assert "Traceback" not in proc.stderr
    assert not out.exists() and not (tmp_path / "runs").exists()


def test_a_plan_file_written_by_jismpc_plan_walks(tmp_path):
    """`jismpc plan` prints a sidestep plan; `jismpc walk --footsteps` walks it in the ideal loop (exit 0) and
    says where the base ended; a broken file is one line and exit 2."""
    import json

    proc = subprocess.run(
        [sys.executable, "-m", "jismpc", "plan", "--step", "0,0.05,0", "--steps", "4"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert len(doc["footsteps"]) == 6 and doc["step_duration"] == 1.0 and doc["single_support"] == 0.7
    (tmp_path / "side.json").write_text(proc.stdout)
    out = tmp_path / "run"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "jismpc",
            "walk",
            "--footsteps",
            "side.json",
            "--sim",
            "ideal",
            "--quiet",
            "--no-replay",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert (
        "walked: 4/4 steps" in proc.stdout
        and "final base pose:" in proc.stdout
        and "4 steps of side.json" in proc.stdout
    )
    s = json.loads((out / "summary.json").read_text())
    assert s["footsteps"] == dict(kind="file", path="side.json", text="4 steps of side.json, 1.0 s each")
    assert s["final_base_pose_error"]["position_m"] < 0.05 and s["gait"]["speed"] is None
    doc["footsteps"][3]["yaw"] = "a lot"
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    proc = _walk_bad_file(tmp_path)
    assert proc.returncode == 2 and proc.stderr.strip() == (
        "jismpc: error: bad.json: footsteps[3].yaw: expected a finite number in [-10000, 10000] rad, got 'a lot'"
    )
    assert not (tmp_path / "b").exists() and not list(tmp_path.glob(".b.*")) and not list(tmp_path.glob("b.*"))


@pytest.mark.parametrize(
    "case,expected",
    [
        ("crossing", "footsteps[3] (step 2 of 3, left): lands 0.181 m to the right of the right sole"),
        ("1 m stride", "footsteps[3] (step 2, left): g1's legs cannot span its stride, 1.000 m ahead"),
        ("unknown side", "footsteps[3].side: expected one of ['left', 'right'], got 'middle'"),
        ("NaN", "not valid JSON (NaN at line {line}: JSON has no NaN, write a finite number)"),
    ],
)
def test_a_bad_plan_file_is_one_line_naming_the_step_and_exit_2(tmp_path, case, expected):
    """Issue #26's bad plans, each edited into `jismpc plan`'s file, refused before any walk."""
    plan = subprocess.run(
        [sys.executable, "-m", "jismpc", "plan", "--steps", "3"], capture_output=True, text=True, timeout=120
    )
    doc = json.loads(plan.stdout)
    step = doc["footsteps"][3]  # step 2: the left foot's stride
    if case == "crossing":
        step["y"] = -0.3
    elif case == "1 m stride":
        step["x"] = doc["footsteps"][4]["x"] = 1.0
    elif case == "unknown side":
        step["side"] = "middle"
    text = json.dumps(doc, indent=1)
    if case == "NaN":
        text = text.replace(f'"x": {step["x"]}', '"x": NaN', 1)
        expected = expected.format(line=text[: text.index("NaN")].count("\n") + 1)
    (tmp_path / "bad.json").write_text(text)
    proc = _walk_bad_file(tmp_path)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert proc.stderr.startswith("jismpc: error: bad.json: ") and expected in proc.stderr, proc.stderr
    assert not (tmp_path / "b").exists()


def _walk_bad_file(tmp_path):
    """`jismpc walk --footsteps bad.json` in tmp_path (into tmp_path/b, which a refused file never creates)."""
    return subprocess.run(
        [sys.executable, "-m", "jismpc", "walk", "--footsteps", "bad.json", "--out", str(tmp_path / "b")],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )


def test_help_lists_the_commands():
    proc = subprocess.run([sys.executable, "-m", "jismpc", "--help"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0
    for command in ("walk", "plan", "replay", "diagnose", "push-campaign", "experiment", "reach", "sweep"):
        assert command in proc.stdout


def _undocumented(parser) -> list[str]:
    """The options and arguments of every subcommand of ``parser`` without a help string, and those with a
    default (other than off or none) whose help does not say it."""
    import argparse

    missing = []
    commands = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    for name, sub in commands[0].choices.items():
        sub.format_help()  # every %(default)s expands
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            flag = f"{name} {'/'.join(action.option_strings) or action.dest}"
            text = action.help or ""
            if not text.strip() or text == argparse.SUPPRESS:
                missing.append(f"{flag}: no help")
            elif action.default not in (None, False) and "default" not in text:
                missing.append(f"{flag}: help does not give its default {action.default!r}")
    return missing


def test_every_option_of_every_command_has_a_help_with_its_default():
    from jismpc.app.cli import build_parser

    parser = build_parser()
    commands = {a.dest: set(a.choices) for a in parser._actions if a.dest == "command"}["command"]
    assert commands == {"walk", "plan", "replay", "diagnose", "push-campaign", "experiment", "reach", "sweep"}
    assert _undocumented(parser) == []


def test_an_option_without_help_is_caught():
    from jismpc.app.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices["push-campaign"]
    sub.add_argument("--undocumented", type=int)
    sub.add_argument("--silent-default", type=int, default=3, help="a count")
    assert _undocumented(parser) == [
        "push-campaign --undocumented: no help",
        "push-campaign --silent-default: help does not give its default 3",
    ]


def test_push_campaign_help_explains_its_options():
    proc = subprocess.run(
        [sys.executable, "-m", "jismpc", "push-campaign", "--help"], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    text = " ".join(proc.stdout.split())
    for needle in (
        "push forces to try, N",
        "(default 30:180:10)",
        "s the push lasts (default 0.1)",
        "m/s (default 0.2)",
        "0 deg = from the front",
        "(default jis,is)",
    ):
        assert needle in text


def test_diagnose_names_the_conflict_of_a_saved_qp(tmp_path):
    import numpy as np

    from jismpc.control.qp import QP

    # push: x0 >= 1 against limit: x0 <= 0; box: 0 <= x1 <= 1 is not part of it
    qp = QP(
        np.eye(2),
        np.zeros(2),
        np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]]),
        np.array([1.0, -np.inf, 0.0]),
        np.array([np.inf, 0.0, 1.0]),
        ("push", "limit", "box"),
        ((0, 1), (1, 2), (2, 3)),
    )
    qp.save(tmp_path / "qp_failure.npz")
    (tmp_path / "notes.txt").write_text("not a QP")
    for target in (tmp_path, tmp_path / "qp_failure.npz"):  # a run folder or the file itself
        proc = subprocess.run(
            [sys.executable, "-m", "jismpc", "diagnose", str(target)], capture_output=True, text=True, timeout=120
        )
        assert proc.returncode == 0, proc.stderr
        assert "2 variables, 3 constraint rows (push 1, limit 1, box 1)" in proc.stdout
        assert "infeasible; feasible without any one of: push, limit" in proc.stdout
    proc = subprocess.run(
        [sys.executable, "-m", "jismpc", "diagnose", str(tmp_path / "notes.txt")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "not a QP saved by QP.save" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.slow  # a walk of more than 20 s
def test_walk_takes_the_robots_gait_tuning_unless_told_otherwise(tmp_path):
    """G1's long-step from the CLI: the robot's GaitTuning (the CoM 5 cm low, the cubic swing, the 0.05 s grid);
    an explicit flag wins over it; --no-gait-tuning walks the preset as jismpc.plan.footstep_plan has it. Zero steps: the
    initial and final double supports only (2 s)."""
    import json

    from jismpc.control.mpc import MPCParams
    from jismpc.model.robot import Robot

    def summary(*flags):
        out = tmp_path / "-".join(flags or ("tuned",))
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "jismpc",
                "walk",
                "--gait",
                "long-step",
                "--steps",
                "0",
                "--quiet",
                "--no-replay",
                "--sim",
                "ideal",
                "--out",
                str(out),
                *flags,
            ],
            capture_output=True,
            text=True,
            cwd=tmp_path,
            timeout=300,
        )
        assert proc.returncode == 0, proc.stderr
        s = json.loads((out / "summary.json").read_text())
        assert ("gait tuning of g1's long-step" in proc.stdout) == (s["gait_tuning"] is not None), proc.stdout
        return s

    nominal = Robot("g1").com_height
    tuned = summary()
    assert tuned["gait_tuning"]["mpc"] == {
        "delta": 0.05,
        "C": 20,
        "H": 40,
        "prediction": "paper",
        "w_acc": 1e-2,
        "w_feet": 3e3,
    }
    assert tuned["qp_solver"] == MPCParams().qp_solver  # no gait chooses its solver
    assert abs(tuned["gait"]["com_height"] - (nominal - 0.05)) < 1e-9
    assert tuned["gait_tuning"]["gait"]["com_height_offset"] == -0.05 and "qp_solver" not in tuned["gait_tuning"]["mpc"]
    flagged = summary("--com-height", "0.6", "--zmp-height", "varying", "--qp-solver", "proxqp")
    assert flagged["zmp_height"] == "varying" and flagged["qp_solver"] == "proxqp"
    assert abs(flagged["gait"]["com_height"] - 0.6) < 1e-9  # the flag, not the tuning's 5 cm lower
    paper = summary("--no-gait-tuning")
    assert (
        paper["heel_off"] is None and paper["zmp_height"] == "constant" and paper["qp_solver"] == MPCParams().qp_solver
    )
    assert paper["gait_tuning"] is None
    assert abs(paper["gait"]["com_height"] - (nominal - 0.01)) < 1e-9


def test_a_closed_pipe_is_not_a_traceback(tmp_path):
    """`jismpc ... | head -1`: the reader leaves after the first line; the command ends quietly."""
    proc = subprocess.run(
        f"{sys.executable} -m jismpc reach --heights 0.657:0.657:0.01 | head -c 10",
        shell=True,
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert len(proc.stdout) == 10
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr, proc.stderr


@pytest.mark.parametrize(
    "fell, completed, failures, status",
    [
        (False, 8, 0, 0),  # walked
        (True, 3, 0, 1),  # fell
        (False, 7, 0, 1),  # standing, the last step did not land
        (False, 8, 2, 1),  # every step, but QPs failed
    ],
)
def test_walk_exit_status_is_0_only_when_every_step_landed(fell, completed, failures, status):
    from jismpc.app.cli import walk_exit_status

    summary = dict(fell=fell, steps_completed=completed, steps_planned=8, qp_failures=failures)
    assert walk_exit_status(summary) == status
