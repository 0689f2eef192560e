"""The scripts in examples/ run, in their short versions (a few steps), and report what they promise."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def run_example(name: str, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args], capture_output=True, text=True, timeout=timeout
    )


def test_own_loop_ends_on_the_plans_footprints():
    run = run_example("own_loop.py", "--steps", "2")
    assert run.returncode == 0, run.stdout + run.stderr
    assert "done: 0 QP failures" in run.stdout and "steps 2/2" in run.stdout


def test_push_walks_through_a_push():
    pytest.importorskip("dartpy")
    run = run_example("push.py", "--steps", "2", "--time", "2.0", "--force", "30")
    assert run.returncode == 0, run.stdout + run.stderr
    assert run.stdout.startswith("walked: 2/2 steps, 0 QP failures, pushed 30 N")


def test_own_robot_walks_from_its_script_and_its_file(tmp_path):
    """examples/own_robot.py: its preset walks from the script (ideal loop, 2 steps), and the same file is a
    --robot preset file for the command line."""
    run = run_example("own_robot.py", "--steps", "2", "--sim", "ideal")
    assert run.returncode == 0, run.stdout + run.stderr
    assert "my-talos: 20 joints" in run.stdout and "walked: 2/2 steps, QP failures 0" in run.stdout
    plan = subprocess.run(
        [sys.executable, "-m", "jismpc", "plan", "--robot", str(EXAMPLES / "own_robot.py"), "--steps", "1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert plan.returncode == 0 and '"footsteps"' in plan.stdout, plan.stderr


def test_examples_take_steps():
    for script in sorted(EXAMPLES.glob("*.py")):
        run = run_example(script.name, "--help", timeout=60)
        assert run.returncode == 0 and "--steps" in run.stdout, script.name


PLANS = EXAMPLES / "plans"


def test_the_plan_files_are_what_make_plans_writes(tmp_path):
    """examples/plans/*.json (issue #26's walks) are make_plans.py's output, byte for byte."""
    run = run_example("plans/make_plans.py", "--out", str(tmp_path))
    assert run.returncode == 0, run.stdout + run.stderr
    made = sorted(p.name for p in tmp_path.glob("*.json"))
    assert made == sorted(p.name for p in PLANS.glob("*.json")) and "turn_in_place_g1.json" in made
    for name in made:
        assert (tmp_path / name).read_text() == (PLANS / name).read_text(), name


def _turn_in_place(simulator: str) -> dict:
    """G1 walks examples/plans/turn_in_place_g1.json: 90 degrees in the first 8 steps, back in the next 7."""
    from jismpc.app.run import WalkConfig, walk

    s = walk(WalkConfig(robot="g1", footsteps=str(PLANS / "turn_in_place_g1.json"), simulator=simulator)).summary
    yaws = [f[2] for f in s["footsteps_planned"]]
    assert max(yaws) == pytest.approx(math.pi / 2) and yaws.index(max(yaws)) <= 2 + 7 and yaws[-2:] == [0, 0]
    assert not s["fell"] and s["qp_failures"] == 0 and s["steps_completed"] == s["steps_planned"] == 15
    assert s["final_base_pose_error"]["position_m"] < 0.05 and abs(s["final_base_pose_error"]["yaw_rad"]) < 0.1
    return s


def test_g1_turns_90_degrees_in_place_and_back_in_the_ideal_loop():
    """Issue #26's bar in the ideal loop (its ZMP is not physical: no ZMP check). Measured: 15/15, 0 QP failures,
    2.0 cm and +0.060 rad."""
    _turn_in_place("ideal")


@pytest.mark.slow  # DART, about 30 s
def test_g1_turns_90_degrees_in_place_and_back_in_dart():
    """Issue #26's bar in DART, the measured ZMP inside the soles too. Measured: 15/15, 0 QP failures, 2.1 cm
    and +0.061 rad (before the sole's yaw targets followed the swing over the horizon: +0.120 rad)."""
    s = _turn_in_place("dart")
    assert s["max_zmp_violation_m"] < 1e-4
