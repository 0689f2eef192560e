"""The command line: bad input is one line on stderr, exit status 2, and nothing written."""

from __future__ import annotations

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
    (["push-campaign", "--forces", "30:10:10"], "--forces"),
    (["experiment", "dance"], "name"),
    (["fly"], "command"),
]


@pytest.mark.parametrize("argv,needle", BAD)
def test_bad_input_is_one_line_and_exit_2(tmp_path, argv, needle):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "jismpc", *argv, *(["--out", str(out)] if argv[0] == "walk" else [])],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("jismpc: error:"), proc.stderr
    assert needle in lines[0]
    assert "Traceback" not in proc.stderr
    assert not out.exists() and not (tmp_path / "runs").exists()


def test_help_lists_the_commands():
    proc = subprocess.run([sys.executable, "-m", "jismpc", "--help"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0
    for command in ("walk", "replay", "push-campaign", "experiment"):
        assert command in proc.stdout
