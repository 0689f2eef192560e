"""The stride-reach check: the LIP's periodic gait, and whole-body stances verified by forward kinematics."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from jismpc.control.reach import COLUMNS, EVENTS, GAP, HEADER, StanceProblem, describe_row, lip_events, stride_reach
from jismpc.errors import ConfigError
from jismpc.model.robot import Robot


@pytest.fixture(scope="module")
def g1() -> Robot:
    return Robot("g1")


@pytest.mark.parametrize("L,T,ss,z", [(0.5, 1.0, 0.7, 0.647), (0.3, 0.6, 0.4, 0.657), (0.2, 1.0, 0.7, 0.9)])
def test_lip_events_are_the_periodic_gait(L, T, ss, z):
    """Integrated over one step from the lift-off state, the LIP passes the touchdown value and
    returns to the same state one step length ahead."""
    e = lip_events(L, T, ss, z)
    w2 = 9.81 / z

    def zmp(t):
        return 0.0 if t < ss else L * (t - ss) / (T - ss)

    sol = solve_ivp(
        lambda t, s: [s[1], w2 * (s[0] - zmp(t))],
        (0.0, T),
        [e["lift_off"] - L, e["lift_off_velocity"]],
        t_eval=[ss, T],
        rtol=1e-11,
        atol=1e-12,
        max_step=1e-3,
    )
    assert sol.y[0, 0] == pytest.approx(e["touchdown"], abs=1e-7)
    assert sol.y[0, 1] == pytest.approx(e["lift_off"], abs=1e-7)
    assert sol.y[1, 1] == pytest.approx(e["lift_off_velocity"], abs=1e-7)
    assert e["touchdown"] + e["lift_off"] == pytest.approx(L)  # the gait is symmetric in time


def test_lip_events_reject_bad_timing():
    with pytest.raises(ConfigError, match="single_support"):
        lip_events(0.3, 1.0, 1.0, 0.6)
    with pytest.raises(ConfigError, match="com_height"):
        lip_events(0.3, 1.0, 0.7, 0.0)


def _check_stance(robot: Robot, q: np.ndarray, L: float, com_ahead: float, z: float, width: float, tol=1e-6):
    """Forward kinematics of q, independently of the solver's residual."""
    soles = robot.sole_placements(q)
    for tag, target in (("rf", (0.0, -width / 2, 0.0)), ("lf", (L, width / 2, 0.0))):
        pos, R = soles[tag]
        assert np.allclose(pos, target, atol=tol) and np.allclose(R, np.eye(3), atol=tol)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q0)
    R_standing = data.oMf[robot.frame_id(robot.torso)].rotation.copy()
    pin.framesForwardKinematics(robot.model, data, q)
    assert np.linalg.norm(pin.log3(data.oMf[robot.frame_id(robot.torso)].rotation @ R_standing.T)) < tol
    com = robot.com(q)
    assert com[0] == pytest.approx(com_ahead, abs=tol) and com[2] == pytest.approx(z, abs=tol)
    assert np.all(q[7:] >= robot.q_min - 1e-12) and np.all(q[7:] <= robot.q_max + 1e-12)


def test_standing_is_a_stance(g1):
    problem = StanceProblem(g1)
    com = g1.com(g1.q0)
    s = problem.solve(0.0, com[0], com[2])
    assert s.reachable and s.residual < 1e-8
    _check_stance(g1, s.q, 0.0, com[0], com[2], problem.width)


def test_the_standard_stride_is_reachable_at_nominal_height(g1):
    """G1 walks 0.3 m steps at its nominal CoM height (README): both instants have a stance, with the
    torso upright, the pelvis square and the arms where they stand."""
    problem = StanceProblem(g1)
    z = g1.com_height
    events = lip_events(0.3, 1.0, 0.7, z)
    for event in EVENTS:
        com_ahead = events[event]
        s = problem.solve(0.3, com_ahead, z)
        assert s.reachable, (event, s)
        _check_stance(g1, s.q, 0.3, com_ahead, z, problem.width)
        assert abs(pin.rpy.matrixToRpy(pin.Quaternion(s.q[3:7]).toRotationMatrix())[2]) < 1e-9  # pelvis square
        arms = [i for i, n in enumerate(g1.joint_names) if "shoulder" in n or "elbow" in n]
        assert np.allclose(s.q[7:][arms], g1.q0[7:][arms])


def test_legs_do_not_span_1_3_m(g1):
    """G1's legs are 0.64 m from hip to ankle and its hips 0.13 m apart: soles 1.3 m apart are out of
    reach at any of these heights, even with the pelvis turned and the arms free (at 1.0 m and a
    0.5 m CoM they are not: a lunge)."""
    problem = StanceProblem(g1, pelvis_yaw=0.5, arm_range=1.0)
    assert problem.solve(1.0, 0.5, 0.5).reachable
    for z in (0.5, 0.6, 0.65):
        s = problem.solve(1.3, 0.65, z, starts=2)
        assert not s.reachable and s.residual > 1e-3


def test_the_long_step_needs_a_lower_com(g1):
    """G1's 0.5 m long-step: no stance at the gait's target height (nominal - 1 cm) at either instant;
    both have one 6 cm lower (`jismpc reach --gait long-step`)."""
    rows = stride_reach(g1, 0.5, 1.0, 0.7, [g1.com_height - 0.01, g1.com_height - 0.06])
    high, low = rows
    assert not high["touchdown"]["reachable"] and not high["lift_off"]["reachable"]
    assert low["touchdown"]["reachable"] and low["lift_off"]["reachable"]


def test_stance_problem_validates(g1):
    with pytest.raises(ConfigError, match="pelvis_yaw"):
        StanceProblem(g1, pelvis_yaw=-0.1)
    with pytest.raises(ConfigError, match="com_height"):
        StanceProblem(g1).solve(0.3, 0.1, -0.5)
    with pytest.raises(ConfigError, match="resolution"):
        StanceProblem(g1).window(0.3, 0.6, 0.15, resolution=0.0)


def _row(z, window=None, margin=None, touchdown=(0.137, True, 0.0, ()), lift_off=(0.363, True, 0.0, ())):
    events = {
        name: dict(com_ahead_m=ahead, reachable=ok, residual=residual, at_limits=list(limits))
        for name, (ahead, ok, residual, limits) in (("touchdown", touchdown), ("lift_off", lift_off))
    }
    return dict(com_height_m=z, window_m=window, margin_m=margin, **events)


def test_the_reach_table_columns_line_up():
    """Every row's cells start and end where the header's columns do, whatever they hold: no window, a
    negative margin, a far miss, many joints at their limits, the gait's target mark."""
    rows = [
        _row(
            0.56,
            touchdown=(
                0.137,
                False,
                0.014,
                ("left_ankle_pitch_joint", "right_ankle_pitch_joint", "right_ankle_roll_joint"),
            ),
            lift_off=(0.363, True, 0.0, ("waist_pitch_joint",)),
        ),
        _row(0.6, [0.129, 0.379], 0.010),
        _row(0.607, [-0.138, 1.368], -0.123, lift_off=(1.361, False, 12.3456, ())),
        _row(
            1.2, None, None, touchdown=(0.141, False, 0.029, ("waist_pitch_joint",)), lift_off=(0.359, False, 0.031, ())
        ),
    ]
    lines = [HEADER] + [describe_row(r, target=0.607) for r in rows]
    fixed = sum(width for _, width, _ in COLUMNS) + len(GAP) * len(COLUMNS)
    starts = [sum(w for _, w, _ in COLUMNS[:i]) + len(GAP) * i for i in range(len(COLUMNS) + 1)]
    for line in lines:
        assert len(line) >= fixed - len(GAP) + 1, line
        for start in starts[1:]:
            assert line[start - len(GAP) : start] == GAP, (start, line)
    cells = [[line[a : b - len(GAP)].strip() for a, b in zip(starts, starts[1:])] + [line[fixed:]] for line in lines]
    assert cells[0] == [
        "CoM height",
        "CoM window",
        "margin",
        "touchdown CoM",
        "touchdown",
        "lift-off CoM",
        "lift-off",
        "at limits",
    ]
    assert cells[1] == [
        "0.560 m",
        "none",
        "",
        "+0.137 m",
        "no (14 mm/mrad off)",
        "+0.363 m",
        "reachable",
        "touchdown: left_ankle_pitch right_ankle_pitch right_ankle_roll; lift-off: waist_pitch",
    ]
    assert cells[2][1:3] == ["+0.129..+0.379 m", "+10 mm"] and cells[2][-1] == "-"
    assert cells[3][1:3] == ["-0.138..+1.368 m", "-123 mm"] and cells[3][6] == "no (12346 mm/mrad off)"
    assert cells[3][-1] == "-  <- the gait's target"
    assert cells[4][0] == "1.200 m" and cells[4][-1] == "touchdown: waist_pitch"
    for line in lines[1:]:  # right-aligned numbers end at their column's end
        assert line[starts[1] - len(GAP) - 1] == "m" and line[starts[4] - len(GAP) - 1] == "m"


def test_cli_reach_writes_its_table(tmp_path):
    out = tmp_path / "reach"
    proc = subprocess.run(
        [sys.executable, "-m", "jismpc", "reach", "--heights", "0.657:0.657:0.01", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "reachable at both: 0.657 m" in proc.stdout
    data = json.loads((out / "reach.json").read_text())
    assert data["step_length_m"] == pytest.approx(0.3) and len(data["rows"]) == 1
    assert data["rows"][0]["touchdown"]["reachable"] and data["rows"][0]["lift_off"]["reachable"]


def test_cli_reach_answers_for_the_gaits_own_height():
    """Its exit status is about the gait's target height, added to the table when not asked for: G1's
    long-step (0.5 m steps, the CoM 5 cm low: 0.607 m) has a stance at both instants; 0.6 m steps at that
    height have none."""

    def reach(*args):
        return subprocess.run(
            [sys.executable, "-m", "jismpc", "reach", "--gait", "long-step", *args],
            capture_output=True,
            text=True,
            timeout=300,
        )

    proc = reach("--heights", "0.6:0.6:0.1")
    assert proc.returncode == 0, proc.stderr
    assert "0.607 m" in proc.stdout and "<- the gait's target" in proc.stdout
    assert "reachable at both: 0.600, 0.607 m" in proc.stdout
    proc = reach("--speed", "0.6", "--heights", "0.56:0.56:0.1")
    assert proc.returncode == 1, proc.stderr
    assert "reachable at both: none\n" in proc.stdout


def test_the_window_ends_are_stances_and_bracket_the_standard_stride(g1):
    """The window's two ends are stances (checked by forward kinematics) with the CoM where the table
    says; G1's standard stride at nominal height lies inside its window, the long-step's at the gait's
    target height does not."""
    problem = StanceProblem(g1)
    z = g1.com_height
    events = lip_events(0.3, 1.0, 0.7, z)
    ends = problem.window(0.3, z, 0.15)
    lo, hi = (g1.com(s.q)[0] for s in ends)
    for s, com_ahead in zip(ends, (lo, hi)):
        assert s.reachable
        _check_stance(g1, s.q, 0.3, com_ahead, z, problem.width)
    assert lo + 0.01 < events["touchdown"] and events["lift_off"] < hi - 0.01
    row = stride_reach(g1, 0.5, 1.0, 0.7, [z - 0.01], problem)[0]
    assert row["margin_m"] < -0.03  # G1's flat feet cannot span the 0.5 m long-step at its height


def test_heel_and_toe_pivots_widen_the_window(g1):
    """With the rear sole on its toe edge and the front on its heel edge (up to 0.35 rad) G1 spans the
    0.5 m long-step at 0.61 m, where flat soles do not; a pivoting stance has its edge on the footprint's,
    turns about the sole's y axis only, in the lifting direction, within the bound."""
    z = 0.61
    flat = stride_reach(g1, 0.5, 1.0, 0.7, [z])[0]
    problem = StanceProblem(g1, heel_toe=0.35)
    pivot = stride_reach(g1, 0.5, 1.0, 0.7, [z], problem)[0]
    assert flat["margin_m"] < 0.0 < 0.02 < pivot["margin_m"]
    lo, hi = pivot["window_m"]
    assert lo < flat["window_m"][0] - 0.02 and hi > flat["window_m"][1] + 0.02
    s = problem.solve(0.5, lo + 0.005, z)
    assert s.reachable
    half = g1.sole_length / 2
    soles = g1.sole_placements(s.q)
    for tag, edge, target in (("rf", half, (0.0, -problem.width / 2)), ("lf", -half, (0.5, problem.width / 2))):
        pos, R = soles[tag]
        assert np.allclose(pos + R @ (edge, 0.0, 0.0), (target[0] + edge, target[1], 0.0), atol=1e-6)
        assert np.allclose(R[:, 1], (0.0, 1.0, 0.0), atol=1e-6)
        lift = np.arcsin(-np.sign(edge) * R[2, 0])
        assert -1e-6 <= lift <= 0.35 + 1e-6
    with pytest.raises(ConfigError, match="heel_toe"):
        StanceProblem(g1, heel_toe=2.0)
