"""ruff finds nothing in the package, the tests, the benchmark and the examples (configuration in pyproject.toml)."""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def ruff_command() -> list[str] | None:
    if importlib.util.find_spec("ruff") is not None:
        return [sys.executable, "-m", "ruff"]
    return [shutil.which("ruff")] if shutil.which("ruff") else None


def test_ruff_check_is_clean():
    ruff = ruff_command()
    if ruff is None:
        pytest.skip("ruff is not installed (pip install '.[test]')")
    run = subprocess.run(
        [*ruff, "check", "--no-cache", "jismpc", "tests", "bench", "examples"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stdout + run.stderr


def test_ruff_format_is_applied():
    ruff = ruff_command()
    if ruff is None:
        pytest.skip("ruff is not installed (pip install '.[test]')")
    run = subprocess.run(
        [*ruff, "format", "--check", "--no-cache", "jismpc", "tests", "bench", "examples"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stdout + run.stderr
