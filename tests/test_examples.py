"""The scripts in examples/ run, in their short versions (a few steps), and report what they promise."""

from __future__ import annotations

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
