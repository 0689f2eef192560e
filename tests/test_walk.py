"""Closed loop in DART: the controller, through its public API only, walks a short plan."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from jismpc.app.plots import write_walk_plots
from jismpc.app.run import WalkConfig, make_controller, walk
from jismpc.app.walk_plan import make_plan
from jismpc.control.mpc import MPCParams
from jismpc.model.robot import ROBOTS, Robot


@pytest.mark.parametrize("robot", ["talos", "g1"])
def test_short_walk_in_dart(tmp_path, robot):
    result = walk(WalkConfig(robot=robot, gait_overrides={"steps": 2}), out_dir=tmp_path)
    s = result.summary
    assert not s["fell"]
    assert s["qp_failures"] == 0 and s["first_qp_failure"] is None
    assert not (tmp_path / "qp_failure.npz").exists()
    assert s["steps_completed"] == s["steps_planned"] == 2  # measured: each foot in contact at its footprint
    # the ZMP of DART's contact forces, against the soles where DART detected them: inside, to the contacts' depth
    assert s["max_zmp_violation_m"] <= 1e-4
    assert s["joint_limit_violation_rad"] <= 1e-9
    # standing at the end; with the paper's weights the pelvis of Talos tilts up to ~0.4 rad
    # (docs/limitations.md), a fall tilts it past 0.8 rad (45 deg) or drops it
    tilt = max(abs(result.log["base_roll"][-1]), abs(result.log["base_pitch"][-1]))
    assert tilt < 0.5
    assert result.log["base_z"][-1] > 0.85 * result.log["base_z"][0]
    last = np.array(s["footsteps_planned"][-2:], dtype=object)
    mid = np.mean([[float(x), float(y)] for x, y, _, _ in last], axis=0)
    com = np.array([result.log["com_x"][-1], result.log["com_y"][-1]])
    assert np.linalg.norm(com - mid) < 0.05  # standing over its final footsteps
    # the files a user loads
    assert json.loads((tmp_path / "summary.json").read_text())["steps_completed"] == 2
    header = (tmp_path / "log.csv").read_text().splitlines()[0].split(",")
    for column in (
        "t",
        "base_x",
        "zmp_x",
        "zmp_min_x",
        "feasibility_margin",
        "qp_status",
        "iter_ms",
        "ms_linearize",
        "ms_assemble",
        "ms_solve",
        "ms_other",
        "left_sole_z",
        "right_sole_z_ref",
    ):
        assert column in header
    # the step's parts, as timed inside it, add up to less than the step timed around it
    parts = np.array([result.log[f"ms_{p}"] for p in ("linearize", "assemble", "solve", "other")])
    assert np.all(parts >= 0) and np.all(parts.sum(axis=0) <= np.array(result.log["iter_ms"]) + 1e-6)
    assert s["iter_parts_ms"]["solve"] == pytest.approx(np.median(parts[2]))
    # each swing lifted the foot, landed it softly (kinematic joints pass a landing speed on to the whole
    # body) on its footprint, within the double support that follows
    assert [r["foot"] for r in s["swings"]] == [f[3] for f in s["footsteps_planned"][2:]]
    posture = s["posture"]  # as upright as the log says: the pelvis tilt is the angle of its z axis to vertical
    tilt = np.arccos(np.cos(result.log["base_roll"]) * np.cos(result.log["base_pitch"]))
    assert posture["pelvis_tilt_max_rad"] == pytest.approx(tilt.max()) and posture["pelvis_tilt_max_rad"] < 0.5
    assert (
        0
        < posture["torso_error_rad"]["rms"]
        <= posture["torso_error_rad"]["max"]
        == pytest.approx(max(result.log["torso_err_rad"]))
    )
    z = posture["com_height_m"]
    assert z["min"] == min(result.log["com_z"]) and abs(z["target"] - s["gait"]["com_height"]) < 1e-12
    for r in s["swings"]:
        assert 0.01 < r["apex_m"] <= r["apex_planned_m"] + 0.01, r
        assert 0.0 <= r["touchdown_delay_s"] <= s["gait"]["step_duration"] - s["gait"]["single_support"], r
        assert r["touchdown_speed_m_s"] < 0.1 and r["landing_error_m"] < 0.05, r

    assert [c for c in header if c.startswith("q_")] == [f"q_{name}" for name in Robot(robot).joint_names]
    paths = write_walk_plots(tmp_path, result.log, s)
    assert [p.name for p in paths] == ["topview.png", "com_height.png", "feasibility.png", "feet.png"]
    for path in paths:
        assert path.stat().st_size > 10_000


def test_the_first_failed_qp_is_saved_and_diagnosed(shoved_run):
    """A 300 N shove from behind: the QPs fail and the robot falls; the run keeps the first failed QP
    (replayable .npz) and says whether its constraints conflict, which an exact solver confirms."""
    import csv

    from jismpc.control.diagnosis import FEASIBLE, INFEASIBLE
    from jismpc.control.qp import QP
    from jismpc.control.solvers import make_solver

    _, run_dir = shoved_run
    s = json.loads((run_dir / "summary.json").read_text())
    assert s["fell"] and s["qp_failures"] > 0
    f = s["first_qp_failure"]
    assert 0.2 <= f["t_s"] < s["sim_time_s"] and f["status"].startswith("fallback:")
    with open(run_dir / "log.csv") as fh:
        statuses = [row["qp_status"] for row in csv.DictReader(fh)]
    assert statuses[int(round(f["t_s"] / 0.01))] == f["status"]
    qp = QP.load(run_dir / f["qp_file"])
    assert qp.row_names == ("stability", "zmp", "contact_left", "contact_right", "joint_limits")
    verdict = f["conflict"]["verdict"]
    assert verdict in (FEASIBLE, INFEASIBLE)
    sol = make_solver("daqp").solve_qp(qp)  # an exact active-set solver
    assert sol.ok == (verdict == FEASIBLE)
    if sol.ok:  # OSQP stopped at its iteration limit short of a solution that exists
        assert qp.violation(sol.x).max() < 1e-8 and "stopped short" in f["conflict"]["text"]


def test_g1_survives_a_40_n_push_from_225_deg_during_the_0_2_m_s_gait():
    """Issue #5's push: 40 N from 225 deg (rear right) at t = 3 s for 0.1 s, at the torso."""
    from jismpc.sim.dart import Push

    result = walk(WalkConfig(robot="g1", gait_overrides={"speed": 0.2, "steps": 6}, push=Push(225.0, 40.0, 3.0, 0.1)))
    s, log = result.summary, result.log
    t, fx, fy = (np.asarray(log[k]) for k in ("t", "push_fx", "push_fy"))
    pushed = np.hypot(fx, fy) > 0
    assert pushed.sum() == 10 and t[pushed].min() == pytest.approx(3.01)  # 10 steps of 10 ms, logged at their end
    np.testing.assert_allclose([fx[pushed][0], fy[pushed][0]], 40.0 * np.array([0.5**0.5, 0.5**0.5]), rtol=1e-9)
    assert not s["fell"] and s["qp_failures"] == 0
    assert s["steps_completed"] == s["steps_planned"] == 6
    assert s["max_zmp_violation_m"] <= 1e-4


def test_g1_walks_the_default_10_step_standard_gait():
    """`jismpc walk` with no flags: G1, the paper's standard gait, 10 steps (issue #5's main result)."""
    result = walk(WalkConfig())
    s, log = result.summary, result.log
    assert (s["robot"], s["gait"]["steps"]) == ("g1", 10)
    assert not s["fell"] and s["qp_failures"] == 0
    assert s["steps_completed"] == s["steps_planned"] == 10
    assert s["max_zmp_violation_m"] <= 1e-4
    assert max(np.abs(log["base_roll"]).max(), np.abs(log["base_pitch"]).max()) < 0.5  # upright throughout
    assert s["footsteps_planned"][-1][0] == pytest.approx(2.4)  # the first step in place, then 0.3 m each
    assert s["final_base_position"][0] > 2.2
    assert s["arm_swing_opposition"] > 0.5  # the arms swing against the legs


@pytest.mark.parametrize("robot,steps", [("g1", 8), ("talos", 6)])
def test_walks_the_short_step_gait(robot, steps):
    """Issue #5: the short-step gait (0.3 m/s, 0.6 s steps, 0.4 s single support) in DART. G1 falls after
    4 steps with (17)'s x/y/yaw feedback to the pose a late sole had at its planned contact time
    (an option since removed), Talos at 3.05 s with its earlier preset (measured; docs/limitations.md)."""
    result = walk(WalkConfig(robot=robot, gait="short-step", gait_overrides={"steps": steps}))
    s, log = result.summary, result.log
    assert not s["fell"] and s["qp_failures"] == 0
    assert s["steps_completed"] == s["steps_planned"] == steps
    assert s["max_zmp_violation_m"] <= 1e-4
    assert max(np.abs(log["base_roll"]).max(), np.abs(log["base_pitch"]).max()) < 0.3
    goal = np.mean([[x, y] for x, y, _, _ in s["footsteps_planned"][-2:]], axis=0)
    assert np.linalg.norm(np.array([log["com_x"][-1], log["com_y"][-1]]) - goal) < 0.05


@pytest.mark.slow  # a walk of more than 20 s
def test_talos_walks_the_long_step_gait_with_the_anchored_prediction():
    """Issue #5's long-step (0.5 m steps, 1 s each) on Talos in DART at the paper's sampling (0.1 s), through the
    first full 1.0 m swing: with its preset's anchored (8) it walks; with the paper's (8), whose free response
    drifts from the trajectory it is linearized about, it falls in that swing (measured: 2 steps, 44 failed QPs;
    before anchoring it needed the horizon sampled every 0.05 s)."""
    config = WalkConfig(robot="talos", gait="long-step", gait_overrides={"steps": 4})
    assert make_controller(config, Robot("talos"), make_plan(Robot("talos"), config.gait_params())).params.delta == 0.1
    paper = walk(dataclasses.replace(config, mpc_overrides={"prediction": "paper"})).summary
    assert paper["fell"] and paper["steps_completed"] <= 2
    result = walk(config)
    s, log = result.summary, result.log
    assert not s["fell"] and s["qp_failures"] == 0
    assert s["steps_completed"] == 4  # the full 1.0 m swings and the closing step landed, loaded (landing_speed)
    assert s["max_zmp_violation_m"] <= 1e-4
    goal = np.mean([[x, y] for x, y, _, _ in s["footsteps_planned"][-2:]], axis=0)
    assert np.linalg.norm(np.array([log["com_x"][-1], log["com_y"][-1]]) - goal) < 0.05
    assert log["base_z"][-1] > 0.9 * log["base_z"][0]


@pytest.mark.slow  # a walk of more than 20 s
def test_g1_keeps_its_heading_through_a_long_short_step_walk():
    """G1's short-step gait, 14 steps in DART: the hip yaws' regulation (robot.py) holds the pelvis's yaw
    within 0.3 rad (measured 0.17); with the paper's weight on them it wandered to 0.7 rad and G1 fell
    after 11 steps."""
    result = walk(WalkConfig(robot="g1", gait="short-step", gait_overrides={"steps": 14}))
    s, log = result.summary, result.log
    assert not s["fell"] and s["qp_failures"] == 0
    assert s["steps_completed"] == s["steps_planned"] == 14
    assert s["max_zmp_violation_m"] <= 1e-4
    assert np.abs(log["base_yaw"]).max() < 0.3


@pytest.mark.slow  # a walk of more than 20 s
def test_g1_walks_the_long_step_gait_at_its_tuning():
    """Issue #5's long-step on G1 in DART, 8 steps of 0.5 m: with the robot's GaitTuning (the CoM 5 cm low, the
    cubic swing, the 0.05 s grid; flat soles, the paper's ZMP rows) it walks the plan with no QP failure and the
    measured ZMP in the soles (docs/walking-region.md, section 16: 10 and 20 steps walk too)."""
    result = walk(WalkConfig(robot="g1", gait="long-step", gait_overrides={"steps": 8}))
    s, log = result.summary, result.log
    assert s["heel_off"] is None and s["zmp_height"] == "constant" and s["qp_solver"] == "daqp"
    tuning = ROBOTS["g1"].gaits["long-step"]
    assert s["gait_tuning"] == {"gait": tuning.gait, "mpc": tuning.mpc}
    assert {k: tuning.mpc[k] for k in ("delta", "C", "H")} == {"delta": 0.05, "C": 20, "H": 40}
    assert abs(s["gait"]["com_height"] - (Robot("g1").com_height - 0.05)) < 1e-12
    assert not s["fell"] and s["qp_failures"] == 0
    assert s["steps_completed"] == s["steps_planned"] == 8
    assert s["max_zmp_violation_m"] <= 1e-4 and s["joint_limit_violation_rad"] <= 1e-9
    goal = np.mean([[x, y] for x, y, _, _ in s["footsteps_planned"][-2:]], axis=0)
    assert goal[0] > 2.9  # 0.5 m steps: the first in place, the closing pair 3 m ahead
    assert np.linalg.norm(np.array([log["com_x"][-1], log["com_y"][-1]]) - goal) < 0.05
    assert max(abs(log["base_roll"][-1]), abs(log["base_pitch"][-1])) < 0.3
    assert log["base_z"][-1] > 0.85 * log["base_z"][0]


@pytest.mark.parametrize("robot,steps", [("g1", 6), ("talos", 4)])
def test_is_mpc_baseline_walks_the_standard_gait_in_dart(robot, steps):
    """Issue #6: the LIP-based IS-MPC + kinematic tracker, through the same controller API and DART loop.
    On G1 it fell at the third step before its tracker damped the angular momentum (README)."""
    result = walk(WalkConfig(robot=robot, controller="is", gait_overrides={"steps": steps}))
    s, log = result.summary, result.log
    assert s["controller"] == "is"
    assert not s["fell"] and s["qp_failures"] == 0
    assert s["steps_completed"] == s["steps_planned"] == steps
    assert s["max_zmp_violation_m"] <= 1e-4
    assert max(abs(log["base_roll"][-1]), abs(log["base_pitch"][-1])) < 0.3
    goal = np.mean([[x, y] for x, y, _, _ in s["footsteps_planned"][-2:]], axis=0)
    assert np.linalg.norm(np.array([log["com_x"][-1], log["com_y"][-1]]) - goal) < 0.05


def test_result_files_are_strict_json(tmp_path):
    """A metric a run could not measure (NaN, inf) is written as null: summary.json, campaign.json and the
    experiment tables load in any JSON reader, not only Python's (which alone accepts NaN)."""
    from jismpc.app.run import write_json

    def refuse(constant):
        raise AssertionError(f"non-standard JSON constant {constant}")

    obj = dict(
        a=float("nan"),
        b=[np.float64(np.inf), 1.5, np.int64(3)],
        c=dict(d=-np.inf, e=(np.float32(0.5),)),
        f="x",
        g=None,
        h=True,
    )
    write_json(tmp_path / "x.json", obj)
    loaded = json.loads((tmp_path / "x.json").read_text(), parse_constant=refuse)
    assert loaded == dict(a=None, b=[None, 1.5, 3], c=dict(d=None, e=[0.5]), f="x", g=None, h=True)


@pytest.mark.slow  # two walks of more than 20 s
def test_g1_walks_0_4_m_s_with_and_without_foot_damping():
    """G1's 0.4 m/s x 0.8 s gait in DART walks, upright, to its last footprints. With the weights before session 23
    (the paper's (8), W_nu_dot 1e-2) only G1's foot damping carried it: without it the stance sole rocked between its
    side edges and G1 fell in its second full step (docs/walking-region.md, sections 10 and 18). Today's weights walk
    it either way."""
    gait = dict(speed=0.4, step_duration=0.8, single_support=0.56, steps=5)
    assert MPCParams.for_robot(Robot("g1")).foot_damping == (100.0, 20.0)  # G1's preset
    plain = walk(WalkConfig(gait_overrides=gait, mpc_overrides={"foot_damping": None})).summary
    assert not plain["fell"] and plain["qp_failures"] == 0 and plain["steps_completed"] == 5
    result = walk(WalkConfig(gait_overrides=gait))
    s, log = result.summary, result.log
    assert not s["fell"] and s["qp_failures"] == 0 and s["steps_completed"] == s["steps_planned"] == 5
    assert s["max_zmp_violation_m"] <= 1e-4
    assert max(np.abs(log["base_roll"]).max(), np.abs(log["base_pitch"]).max()) < 0.3
    goal = np.mean([[x, y] for x, y, _, _ in s["footsteps_planned"][-2:]], axis=0)
    assert np.linalg.norm(np.array([log["com_x"][-1], log["com_y"][-1]]) - goal) < 0.05
