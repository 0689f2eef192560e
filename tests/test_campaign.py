"""Push campaign (paper Sect. VII-C, Fig. 4) and the experiments' metrics."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import matplotlib.image
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jismpc.app.campaign import (
    CampaignConfig,
    ForceSearch,
    PushJob,
    campaign_steps,
    describe_directions,
    job_pool,
    max_runs,
    run_campaign,
    run_push,
    side,
)
from jismpc.errors import ConfigError
from jismpc.app.experiments import arm_joints, joint_margin, run_experiment, torso_tilt
from jismpc.model.robot import Robot
from jismpc.app.run import make_plan

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# the end-to-end campaign: Talos + IS-MPC walks its plan unpushed; 3000 N for 0.1 s (~3 m/s on 90 kg)
# must topple it from any direction
MINI = dict(
    robot="talos", controllers=("is",), directions=2, forces=(60.0, 200.0, 3000.0), time_s=1.5, after_push_s=3.0
)


def _search(forces: tuple[float, ...], mode: str, survives) -> tuple[float, int]:
    """Drive a ForceSearch synchronously; return (answer, runs used)."""
    search, runs = ForceSearch(forces, mode), 0
    while batch := search.next_indices():
        for i in batch:
            search.report(i, survives(i))
            runs += 1
    return search.max_force, runs


forces_st = st.lists(st.integers(1, 400), min_size=1, max_size=20, unique=True).map(
    lambda fs: tuple(float(f) for f in sorted(fs))
)


@settings(max_examples=200, deadline=None)
@given(forces=forces_st, data=st.data())
def test_bisect_equals_grid_on_monotone_survival(forces, data):
    k = data.draw(st.integers(0, len(forces)))  # forces[:k] survive, the rest fail
    expected = forces[k - 1] if k else 0.0
    bisect, used = _search(forces, "bisect", lambda i: i < k)
    grid, all_runs = _search(forces, "grid", lambda i: i < k)
    assert bisect == grid == expected
    assert all_runs == len(forces) and used <= max_runs(len(forces), "bisect") == math.ceil(math.log2(len(forces) + 1))


@settings(max_examples=200, deadline=None)
@given(forces=forces_st, data=st.data())
def test_bisect_answer_is_a_survival_next_to_a_failure(forces, data):
    """Whatever the outcomes (non-monotone too): the answer survived and the next grid force failed."""
    outcome = data.draw(st.lists(st.booleans(), min_size=len(forces), max_size=len(forces)))
    search = ForceSearch(forces, "bisect")
    while batch := search.next_indices():
        for i in batch:
            search.report(i, outcome[i])
    answer = search.max_force
    i = forces.index(answer) if answer else -1
    assert i < 0 or search.outcomes[i] is True
    assert i + 1 == len(forces) or search.outcomes[i + 1] is False


@pytest.fixture(scope="module")
def talos() -> Robot:
    return Robot("talos")


@pytest.mark.parametrize("time_s, after", [(0.0, 1.0), (1.5, 3.0), (3.0, 4.0), (2.95, 4.05), (7.3, 2.5)])
def test_campaign_plan_lasts_just_long_enough(talos, time_s, after):
    gait = CampaignConfig(robot="talos", time_s=time_s, after_push_s=after).gait()
    assert gait.step_duration == 1.0 and gait.single_support == 0.7  # the standard step timing
    assert make_plan(talos, gait).duration >= time_s + after - 1e-9
    if gait.steps > 1:
        assert make_plan(talos, gait.replace(steps=gait.steps - 1)).duration < time_s + after
    assert campaign_steps(gait, time_s + after) == gait.steps


def stub_runner(job: PushJob) -> dict:
    """No simulation: survives below a direction- and controller-dependent threshold."""
    threshold = 100.0 + 60.0 * math.cos(math.radians(job.angle_deg)) + (25.0 if job.controller == "jis" else 0.0)
    fell = job.force_n > threshold
    return dict(
        fell=fell,
        sim_time_s=job.time_s + 0.5 if fell else job.time_s + 3.0,
        wall_time_s=0.0,
        steps_completed=1,
        steps_planned=job.steps,
        qp_failures=0,
        max_zmp_violation_m=0.0,
        error=None,
    )


def test_stub_campaign_bisect_equals_grid(tmp_path):
    """The whole pipeline (process pool, search, json) with a stub runner: both modes agree with the threshold."""
    results = {}
    for mode in ("bisect", "grid"):
        config = CampaignConfig(
            robot="talos", directions=6, forces=tuple(float(f) for f in range(30, 181, 10)), mode=mode
        )
        results[mode] = run_campaign(config, tmp_path / mode, workers=2, quiet=True, runner=stub_runner)
        on_disk = json.loads((tmp_path / mode / "campaign.json").read_text())
        assert on_disk["max_force_n"] == results[mode]["max_force_n"]
    grid, bisect = results["grid"], results["bisect"]
    assert grid["max_force_n"] == bisect["max_force_n"]
    for controller, extra in (("jis", 25.0), ("is", 0.0)):
        for angle, got in zip(grid["directions_deg"], grid["max_force_n"][controller]):
            threshold = 100.0 + 60.0 * math.cos(math.radians(angle)) + extra
            assert got == max([f for f in grid["forces_n"] if f <= threshold], default=0.0)
    assert len(grid["runs"]) == 2 * 6 * 16
    assert len(bisect["runs"]) <= 2 * 6 * max_runs(16, "bisect")


def falls_from_the_left(job: PushJob) -> dict:
    """The stub, except that every push from the left (90 deg) topples the robot."""
    result = stub_runner(job)
    return result | dict(fell=result["fell"] or job.angle_deg == 90.0)


def test_every_direction_of_campaign_json_says_what_it_is(tmp_path):
    """campaign.json's ``directions``: per controller and direction, the angle, where the push comes from and
    the largest survived force, null (not 0) where the smallest force already toppled the robot."""
    forces = (30.0, 60.0, 100.0, 140.0)
    config = CampaignConfig(robot="talos", controllers=("jis", "is"), directions=4, forces=forces)
    result = run_campaign(config, tmp_path, workers=1, quiet=True, runner=falls_from_the_left)
    data = json.loads((tmp_path / "campaign.json").read_text())
    assert data["directions"] == result["directions"]
    for controller, extra in (("jis", 25.0), ("is", 0.0)):
        entries = data["directions"][controller]
        assert [e["angle_deg"] for e in entries] == [0.0, 90.0, 180.0, 270.0]
        assert [e["comes_from"] for e in entries] == ["front", "left", "rear", "right"]
        left = entries[1]
        assert left["largest_survived_n"] is None and left["fell_at_smallest_force"] is True
        assert left["smallest_failed_n"] == 30.0 and not left["survived_every_force"]
        assert data["max_force_n"][controller][1] == 0.0  # the old key keeps its meaning
        for e, old in zip(entries, data["max_force_n"][controller]):
            assert e["searched"] and 1 <= e["runs"] <= max_runs(len(forces), "bisect")
            assert e["largest_survived_n"] == (old or None)
            threshold = 100.0 + 60.0 * math.cos(math.radians(e["angle_deg"])) + extra
            if e["angle_deg"] != 90.0:
                assert e["largest_survived_n"] == max(f for f in forces if f <= threshold)
                assert e["survived_every_force"] == (threshold >= forces[-1]) == (e["smallest_failed_n"] is None)
    table = describe_directions(data).splitlines()
    assert table[1].split() == ["angle", "from", "JIS-MPC", "IS-MPC"]
    assert table[2].split() == ["0", "deg", "front", ">=", "140", ">=", "140"]
    assert table[3].split() == ["90", "deg", "left", "fell", "at", "30", "fell", "at", "30"]
    assert len({len(line) for line in table[1:]}) == 1  # the columns line up


@pytest.mark.parametrize(
    "angle, expected",
    [
        (0.0, "front"),
        (30.0, "front-left"),
        (90.0, "left"),
        (150.0, "rear-left"),
        (180.0, "rear"),
        (-90.0, "right"),
        (330.0, "front-right"),
        (359.0, "front"),
        (720.0, "front"),
    ],
)
def test_side_names_where_a_push_comes_from(angle, expected):
    assert side(angle) == expected


def test_an_unfinished_search_is_not_an_answer():
    search = ForceSearch((30.0, 60.0, 100.0), "bisect")
    search.next_indices()
    assert not search.done and search.largest_survived is None and search.smallest_failed is None
    search.report(1, False)
    search.next_indices()
    search.report(0, False)
    assert search.done and search.largest_survived is None and search.smallest_failed == 30.0


@pytest.fixture(scope="module")
def mini_campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("mini")
    return out, run_campaign(CampaignConfig(**MINI), out, workers=2, quiet=True)


def test_mini_campaign_end_to_end(mini_campaign):
    out, result = mini_campaign
    data = json.loads((out / "campaign.json").read_text())
    assert set(data) >= {"directions_deg", "forces_n", "max_force_n", "directions", "runs", "wall_time_s"}
    assert data["directions_deg"] == [0.0, 180.0] and data["forces_n"] == list(MINI["forces"])
    assert list(data["max_force_n"]) == ["is"] and len(data["max_force_n"]["is"]) == 2
    for d, best in enumerate(data["max_force_n"]["is"]):
        assert best in (0.0, *MINI["forces"]) and best < 3000.0
        runs = [r for r in data["runs"] if r["angle_deg"] == data["directions_deg"][d]]
        assert 1 <= len(runs) <= max_runs(3, "bisect")
        for r in runs:  # the answer separates the survived runs from the failed ones
            assert r["survived"] == (r["force_n"] <= best) == (not r["fell"])
            assert r["steps_planned"] == 3 and r["error"] is None
            if r["fell"] and not r["fell_before_push"]:
                assert r["sim_time_s"] > MINI["time_s"]
            if r["survived"]:
                assert r["sim_time_s"] >= MINI["time_s"] + MINI["after_push_s"] - 1e-6
    png = out / "radial.png"
    assert png.read_bytes()[:8] == PNG_SIGNATURE
    pixels = matplotlib.image.imread(png)
    assert len(np.unique(pixels.reshape(-1, pixels.shape[-1]), axis=0)) > 10


def test_dask_runs_the_same_job(mini_campaign):
    """The Dask executor on a LocalCluster reproduces a run of the process pool exactly (DART is deterministic)."""
    distributed = pytest.importorskip("dask.distributed")
    _, result = mini_campaign
    ref = next(r for r in result["runs"] if r["angle_deg"] == 0.0)
    config = CampaignConfig(**(MINI | dict(directions=1, forces=(ref["force_n"],))))  # one run: from 0 deg
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        got = run_campaign(
            config,
            Path(cluster.scheduler.local_directory) / "campaign",
            quiet=True,
            executor="dask",
            scheduler=cluster.scheduler_address,
        )
    (run,) = got["runs"]
    for key in ("fell", "survived", "sim_time_s", "steps_completed", "qp_failures", "max_zmp_violation_m"):
        assert run[key] == ref[key], key


def test_dask_own_local_cluster():
    pytest.importorskip("dask.distributed")
    with job_pool("dask", workers=1) as (submit, wait_first):
        pending, results = {submit(abs, -k) for k in range(3)}, []
        while pending:
            done = wait_first(pending)
            assert done and done <= pending
            pending -= done
            results += [f.result() for f in done]
    assert sorted(results) == [0, 1, 2]


def test_default_executor_does_not_import_dask():
    code = (
        "import sys\nfrom jismpc.app.campaign import job_pool\n"
        "with job_pool('process', workers=1) as (submit, wait_first):\n"
        "    f = submit(abs, -3); wait_first({f}); assert f.result() == 3\n"
        "import jismpc.app.experiments\nassert 'dask' not in sys.modules, 'dask imported'\n"
    )
    env = os.environ | dict(PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=120)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(robot="hrp4"), "robot"),
        (dict(controllers=()), "controllers"),
        (dict(controllers=("jis", "mpc")), "controllers"),
        (dict(controllers=("is", "is")), "controllers"),
        (dict(controllers="jis"), "controllers"),
        (dict(directions=0), "directions"),
        (dict(directions=2.5), "directions"),
        (dict(directions=True), "directions"),
        (dict(forces=()), "forces"),
        (dict(forces=(30.0, -1.0)), "forces"),
        (dict(forces=(50.0, 40.0)), "forces"),
        (dict(forces=(30.0, math.nan)), "forces"),
        (dict(forces=[30.0]), "forces"),
        (dict(time_s=-1.0), "time_s"),
        (dict(duration_s=0.0), "duration_s"),
        (dict(duration_s=5.0), "duration_s"),
        (dict(speed=math.inf), "speed"),
        (dict(mode="random"), "mode"),
        (dict(after_push_s=0.0), "after_push_s"),
    ],
)
def test_bad_campaign_config(kwargs, name):
    with pytest.raises(ConfigError, match=name):
        CampaignConfig(**kwargs)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(workers=0), "workers"),
        (dict(executor="slurm"), "executor"),
        (dict(scheduler="tcp://x:1"), "scheduler"),
    ],
)
def test_bad_campaign_run_arguments(tmp_path, kwargs, name):
    with pytest.raises(ConfigError, match=name):
        run_campaign(CampaignConfig(), tmp_path, **({"quiet": True} | kwargs), runner=stub_runner)
    with pytest.raises(ConfigError, match=name):
        with job_pool(**kwargs):
            pass
    assert not list(tmp_path.iterdir())


def test_bad_experiment_arguments(tmp_path):
    with pytest.raises(ConfigError, match="name"):
        run_experiment("stairs", tmp_path)
    with pytest.raises(ConfigError, match="robot"):
        run_experiment("gaits", tmp_path, robot="hrp4")
    (tmp_path / "file").write_text("")
    with pytest.raises(ConfigError, match="out_dir"):
        run_experiment("tracking", tmp_path / "file")


def test_an_experiment_row_says_when_and_why_a_run_failed(shoved_run, tmp_path):
    """An experiment's table row carries the run's first QP failure (time, status, conflict), or None."""
    from jismpc.app.run import write_json

    row, run_dir = shoved_run
    assert row["fell"] and row["qp_failures"] > 0
    f = row["first_qp_failure"]
    assert f["t_s"] >= 0.2 and f["status"].startswith("fallback:") and f["conflict"]["text"]
    assert (run_dir / f["qp_file"]).exists()
    assert json.loads((run_dir / "summary.json").read_text())["first_qp_failure"] == f
    write_json(tmp_path / "row.json", row)  # strict JSON, as the experiment tables


def test_run_push_reports_the_walk():
    """A 0.1 s push of 3000 N from the rear (~3 m/s) topples Talos after the push, never before."""
    job = PushJob("talos", "is", 180.0, 3000.0, time_s=1.5, duration_s=0.1, speed=0.2, steps=3)
    r = run_push(job)
    assert r["fell"] and r["error"] is None and r["steps_planned"] == 3
    assert r["sim_time_s"] > 1.5


# --- experiments' metrics --------------------------------------------------------------


def _log(robot: Robot, q: np.ndarray, n: int = 3) -> dict:
    """A log of n identical rows in run.py's columns, from a configuration q."""
    rpy = pin.rpy.matrixToRpy(pin.Quaternion(q[3:7]).toRotationMatrix())
    row = dict(t=0.0, base_x=q[0], base_y=q[1], base_z=q[2], base_roll=rpy[0], base_pitch=rpy[1], base_yaw=rpy[2])
    row |= {f"q_{name}": q[7 + i] for i, name in enumerate(robot.joint_names)}
    log = {k: [float(v)] * n for k, v in row.items()}
    log["t"] = [0.01 * k for k in range(n)]
    return log


@pytest.mark.parametrize("pitch, yaw", [(0.0, 0.0), (-0.2, 0.0), (0.15, 0.4), (-0.3, -1.0)])
def test_torso_tilt_follows_base_pitch(talos, pitch, yaw):
    """Pitching the whole standing robot by theta (any heading) tilts the torso by theta."""
    q = talos.q0.copy()
    R = pin.rpy.rpyToMatrix(0.0, pitch, yaw) @ pin.Quaternion(q[3:7]).toRotationMatrix()
    q[3:7] = pin.Quaternion(R).coeffs()
    numbers, (_, tilt, _) = torso_tilt(talos, _log(talos, q))
    assert np.allclose(tilt, np.degrees(pitch), atol=1e-6)
    assert numbers["torso_pitch_rms_deg"] == pytest.approx(abs(np.degrees(pitch)), abs=1e-6)


def test_arm_joints_move_neither_torso_nor_feet(talos):
    """An arm joint moves no sole and not the torso; every other actuated joint moves one of them."""
    model, data = talos.model, talos.model.createData()
    frames = [talos.frame_id(f) for f in (talos.torso, talos.left_sole, talos.right_sole)]

    def placements(q):
        pin.framesForwardKinematics(model, data, q)
        return [data.oMf[f].homogeneous.copy() for f in frames]

    ref, arms = placements(talos.q0), set(arm_joints(talos))
    assert len(arms) == 6
    for i, name in enumerate(talos.joint_names):
        q = talos.q0.copy()
        q[7 + i] += 0.1
        moved = any(not np.allclose(a, b, atol=1e-12) for a, b in zip(placements(q), ref))
        assert moved != (name in arms), name


def test_joint_margin_finds_the_violated_joint(talos):
    j, excess = 5, 0.03
    q = talos.q0.copy()
    q[7 + j] = talos.q_max[j] + excess
    numbers, (_, margin, _) = joint_margin(talos, _log(talos, q))
    assert numbers["tightest_joint"] == talos.joint_names[j]
    assert numbers["tightest_margin_rad"] == pytest.approx(-excess) and np.allclose(margin, -excess)
