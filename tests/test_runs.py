"""Run folders as a transaction (jismpc.app.runs, docs/runs.md): fresh, atomic, never mixed, never through a link;
the output path checked before any work; SIGINT/SIGTERM end a command with 130 and consistent files."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from jismpc.app.runs import RunFolder, check_target, fresh_name, write_text
from jismpc.errors import ConfigError

WALK0 = ["walk", "--sim", "ideal", "--steps", "0", "--quiet", "--no-replay"]


def jismpc(*argv, cwd, timeout=300):
    return subprocess.run(
        [sys.executable, "-m", "jismpc", *argv], capture_output=True, text=True, cwd=cwd, timeout=timeout
    )


def one_error_line(proc) -> str:
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2 and len(lines) == 1 and lines[0].startswith("jismpc: error:"), proc.stderr
    assert "Traceback" not in proc.stderr
    return lines[0]


def test_a_reused_out_is_refused_and_overwrite_replaces_it_whole(tmp_path):
    """Issue 29, 1: a failed run's qp_failure.npz and replay.html must not survive into the next run's folder."""
    out = tmp_path / "X"
    first = jismpc(*WALK0, "--out", str(out), cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    (out / "qp_failure.npz").write_bytes(b"a stale file of another run")
    (out / "replay.html").write_text("another run's replay")
    assert "exists and is not empty" in one_error_line(jismpc(*WALK0, "--out", str(out), cwd=tmp_path))
    assert (out / "replay.html").exists() and (out / "qp_failure.npz").exists()  # refused: untouched
    again = jismpc(*WALK0, "--out", str(out), "--overwrite", cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert not (out / "qp_failure.npz").exists() and not (out / "replay.html").exists()
    assert json.loads((out / "summary.json").read_text())["qp_failures"] == 0
    diagnose = jismpc("diagnose", str(out), cwd=tmp_path)  # no failure of the first run reported
    assert "no QP file" in one_error_line(diagnose)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["X"]  # no working or old folder left beside it


@pytest.mark.parametrize("out", ["", " "])
def test_an_empty_out_is_bad_input(tmp_path, out):
    (tmp_path / "log.csv").write_text("mine")
    assert "--out" in one_error_line(jismpc(*WALK0, "--out", out, cwd=tmp_path))
    assert (tmp_path / "log.csv").read_text() == "mine" and sorted(os.listdir(tmp_path)) == ["log.csv"]


def test_links_are_never_followed(tmp_path):
    """A link in a run folder (X/replay.html -> ../victim.txt) is replaced by the replay, the victim kept; an --out
    that is itself a link is refused."""
    out = tmp_path / "X"
    assert jismpc(*WALK0, "--out", str(out), cwd=tmp_path).returncode == 0
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (out / "replay.html").symlink_to(victim)
    replay = jismpc("replay", str(out), cwd=tmp_path)
    assert replay.returncode == 0, replay.stderr
    assert victim.read_text() == "precious" and not (out / "replay.html").is_symlink()
    assert (out / "replay.html").read_text().startswith("<!DOCTYPE html>")
    (tmp_path / "link").symlink_to(tmp_path / "elsewhere", target_is_directory=True)
    assert "symbolic link" in one_error_line(jismpc(*WALK0, "--out", str(tmp_path / "link"), cwd=tmp_path))
    assert not (tmp_path / "elsewhere").exists()
    (out / "s").symlink_to(victim)  # write_text onto a link replaces the link
    write_text(out / "s", "new")
    assert victim.read_text() == "precious" and (out / "s").read_text() == "new"


def test_the_output_path_is_checked_before_any_work(tmp_path):
    """Issue 29, 3: an --out through a file is refused in the time it takes to start, for every command."""
    (tmp_path / "afile").write_text("")
    for argv in (
        [*WALK0, "--out", "afile/sub"],
        ["reach", "--out", "afile"],
        ["push-campaign", "--directions", "1", "--out", "afile/sub"],
        ["sweep", "--sim", "ideal", "--out", "afile/sub"],
        ["experiment", "tracking", "--sim", "ideal", "--out", "afile"],
    ):
        t0 = time.perf_counter()
        line = one_error_line(jismpc(*argv, cwd=tmp_path))
        assert "afile" in line and time.perf_counter() - t0 < 30, argv
    assert sorted(os.listdir(tmp_path)) == ["afile"]


def test_two_runs_in_the_same_second_get_distinct_folders(tmp_path):
    """Issue 29, 2: without --out two runs started together write two default folders; with the same --out the
    second to finish keeps its results as X.incomplete and says so (exit 2), nothing lost or mixed."""
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "jismpc", *WALK0],
            cwd=tmp_path,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    assert [p.wait(timeout=300) for p in procs] == [0, 0]
    folders = sorted((tmp_path / "runs").iterdir())
    assert len(folders) == 2 and all((f / "summary.json").is_file() for f in folders)
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "jismpc", *WALK0, "--out", "X"],
            cwd=tmp_path,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    codes = sorted(p.wait(timeout=300) for p in procs)
    assert codes == [0, 2]  # the second refused: at its start (X taken) or at its end (kept as X.incomplete)
    assert (tmp_path / "X" / "summary.json").is_file()
    stderr = "".join(p.stderr.read() for p in procs)
    assert "exists and is not empty" in stderr or "X.incomplete" in stderr
    leftovers = [p.name for p in tmp_path.iterdir() if p.name.startswith(".X")]
    assert not leftovers


def test_the_second_of_two_commits_keeps_its_results_aside(tmp_path):
    a, b = RunFolder(tmp_path / "X"), RunFolder(tmp_path / "X")
    (a.work / "summary.json").write_text("a")
    (b.work / "summary.json").write_text("b")
    assert a.commit() == tmp_path / "X"
    with pytest.raises(ConfigError, match="X.incomplete"):
        b.commit()
    assert (tmp_path / "X" / "summary.json").read_text() == "a"
    assert (tmp_path / "X.incomplete" / "summary.json").read_text() == "b"


def test_check_target_and_fresh_names(tmp_path):
    names = {fresh_name("walk") for _ in range(50)}
    assert len(names) == 50 and all(str(n).startswith("runs/walk-") for n in names)
    for bad in ("", ".", "/", None, 3):
        with pytest.raises(ConfigError, match="out"):
            check_target(bad)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "f").write_text("")
    with pytest.raises(ConfigError, match="--overwrite"):
        check_target(tmp_path / "full")
    assert check_target(tmp_path / "full", overwrite=True) == tmp_path / "full"
    (tmp_path / "empty").mkdir()
    assert check_target(tmp_path / "empty") == tmp_path / "empty"  # an empty folder is fresh


def _interrupt_after(argv, cwd, ready, sig, limit=5.0, group=False):
    """Start ``jismpc argv``, send ``sig`` once ``ready()`` holds (to its process group with ``group``, as a
    terminal's Ctrl-C does), check it and its workers are gone within ``limit`` s; (exit status, stderr)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "jismpc", *argv],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=group,
    )
    deadline = time.time() + 240
    while not ready() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.2)
    assert proc.poll() is None, proc.communicate()
    children = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout.split()
    t0 = time.perf_counter()
    os.killpg(proc.pid, sig) if group else proc.send_signal(sig)
    proc.wait(timeout=60)
    elapsed = time.perf_counter() - t0
    assert elapsed < limit, f"took {elapsed:.1f} s to stop"
    time.sleep(0.5)
    alive = [pid for pid in children if _alive(int(pid))]
    assert not alive, f"workers {alive} still running"
    return proc.returncode, proc.stderr.read()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    status = Path(f"/proc/{pid}/status")
    return not (status.exists() and "zombie" in status.read_text())


def test_an_interrupted_walk_leaves_an_incomplete_folder_with_a_partial_summary(tmp_path, sig=signal.SIGINT):
    """Issue 29, 6: SIGINT ends the command within 5 s, exit 130, X.incomplete holds what was run (SIGTERM: the
    sweep's test below)."""

    def started():
        return any(p.name.startswith(".X.partial") for p in tmp_path.iterdir())

    code, stderr = _interrupt_after(
        ["walk", "--steps", "40", "--quiet", "--out", "X"], tmp_path, lambda: started() and time.sleep(3) is None, sig
    )
    assert code == 130 and "X.incomplete" in stderr and "Traceback" not in stderr, stderr
    assert not (tmp_path / "X").exists()
    summary = json.loads((tmp_path / "X.incomplete" / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["steps_completed"] < summary["steps_planned"]
    rows = (tmp_path / "X.incomplete" / "log.csv").read_text().splitlines()
    assert len({len(r.split(",")) for r in rows}) == 1  # every row complete


def test_an_interrupted_campaign_stops_its_workers(tmp_path):
    """Issue 29, 6: push-campaign stops its (two) workers and exits 130 within 5 s; campaign.json says it was
    interrupted; no worker is left running."""
    code, stderr = _interrupt_after(
        ["push-campaign", "--directions", "2", "--forces", "30,60", "--workers", "2", "--quiet", "--out", "C"],
        tmp_path,
        lambda: time.sleep(8) is None,
        signal.SIGINT,
    )
    assert code == 130 and "Traceback" not in stderr, stderr
    data = json.loads((tmp_path / "C.incomplete" / "campaign.json").read_text())
    assert data["interrupted"] is True


def test_an_interrupted_sweep_writes_its_partial_region(tmp_path):
    """SIGTERM to the whole process group (the workers too): still 130 within 5 s and a partial region.json."""
    code, stderr = _interrupt_after(
        [
            "sweep",
            "--speeds",
            "0.1,0.2,0.3",
            "--step-durations",
            "1.0",
            "--single-support-fractions",
            "0.7",
            "--steps",
            "8",
            "--workers",
            "1",
            "--quiet",
            "--out",
            "S",
        ],
        tmp_path,
        lambda: time.sleep(8) is None,
        signal.SIGTERM,
        group=True,
    )
    assert code == 130 and "Traceback" not in stderr, stderr
    region = json.loads((tmp_path / "S.incomplete" / "region.json").read_text())
    assert region["interrupted"] is True
    assert {g["status"] for g in region["gaits"]} <= {"walked", "fell", "not walked", "interrupted"}
    assert "interrupted" in {g["status"] for g in region["gaits"]}
