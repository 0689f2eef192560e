"""Velocity commands (jismpc.plan.velocity): the planner's footprints for constant commands, the stop, the limits,
the re-plan that keeps the step in progress and the references continuous, set_velocity on both controllers,
the schedule file and the walk it steers."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from jismpc.errors import ConfigError
from jismpc.plan import footsteps, velocity
from jismpc.plan.footstep_plan import FEET, GAITS, FootstepPlan
from jismpc.plan.footsteps import Footprint
from jismpc.plan.velocity import Command, Schedule, Stance, VelocityLimits, VelocityPlanner, read_schedule

W = 0.1  # m, each foot's lateral offset from the walking frame
SOLE, BOX = (0.2, 0.08), (0.1, 0.05)
RIGHT, LEFT = Footprint(0.0, -W, 0.0, "right"), Footprint(0.0, W, 0.0, "left")
STANCE = Stance.of(RIGHT, LEFT)
GAIT = GAITS["standard"]  # 1 s steps (0.7 s single support), 1 s initial double support


def xyyaw(prints):
    return np.array([[f.x, f.y, f.yaw] for f in prints])


def standing_plan() -> FootstepPlan:
    return FootstepPlan.from_footsteps(GAIT.replace(steps=0), [RIGHT, LEFT], *SOLE, zmp_box=BOX)


# --- the planner ----------------------------------------------------------------------------------------


def test_a_forward_command_walks_strides_of_vx_times_the_step_then_closes():
    prints = velocity.footprints(RIGHT, LEFT, Command(0.2), 1.0, STANCE, 3)
    assert [f.side for f in prints] == ["right", "left", "right", "left"]
    np.testing.assert_allclose(xyyaw(prints), [[0.2, -W, 0], [0.4, W, 0], [0.6, -W, 0], [0.6, W, 0]], atol=1e-12)
    first = velocity.footprints(RIGHT, LEFT, Command(0.2), 1.0, STANCE, 2, first=0.0)  # from rest: in place
    np.testing.assert_allclose(xyyaw(first), [[0.0, -W, 0], [0.2, W, 0], [0.2, -W, 0]], atol=1e-12)


def test_a_sidestep_leads_with_the_foot_on_its_side_the_other_closing_to_the_standing_width():
    """vy 0.05 m/s, 1 s steps: the left foot's steps move the frame 0.1 m left, the right foot's 0 (it closes)."""
    prints = velocity.footprints(LEFT, RIGHT, Command(0.0, 0.05), 1.0, STANCE, 3)  # the left foot first
    np.testing.assert_allclose(
        xyyaw(prints), [[0, 0.1 + W, 0], [0, 0.1 - W, 0], [0, 0.2 + W, 0], [0, 0.2 - W, 0]], atol=1e-12
    )
    footsteps.check([LEFT, RIGHT, *prints], *SOLE)  # no crossing, no overlap: never narrower than standing
    prints = velocity.footprints(RIGHT, LEFT, Command(0.0, 0.05), 1.0, STANCE, 3)  # the trailing foot first
    np.testing.assert_allclose(xyyaw(prints), [[0, -W, 0], [0, 0.1 + W, 0], [0, 0.1 - W, 0]], atol=1e-12)
    # (its first step stays in place; no closing step: the right foot is already beside the left)
    right = velocity.footprints(LEFT, RIGHT, Command(0.0, -0.05), 1.0, STANCE, 2)  # to the right: the right leads
    np.testing.assert_allclose(xyyaw(right), [[0, W, 0], [0, -0.1 - W, 0], [0, -0.1 + W, 0]], atol=1e-12)


def test_a_turn_in_place_turns_the_frame_wz_times_the_step_about_the_feet_midpoint():
    prints = velocity.footprints(RIGHT, LEFT, Command(0.0, 0.0, 0.3), 0.5, STANCE, 2)
    c, s = math.cos(0.15), math.sin(0.15)
    c2, s2 = math.cos(0.3), math.sin(0.3)
    np.testing.assert_allclose(
        xyyaw(prints), [[W * s, -W * c, 0.15], [-W * s2, W * c2, 0.3], [W * s2, -W * c2, 0.3]], atol=1e-12
    )


def test_a_walking_turn_follows_the_arc_of_the_command():
    """vx 0.2 m/s, wz 0.2 rad/s: the frame moves on the circle of radius vx / wz = 1 m (the exact integral)."""
    prints = velocity.footprints(RIGHT, LEFT, Command(0.2, 0.0, 0.2), 1.0, STANCE, 4)
    for k, f in enumerate(prints[:4], 1):
        theta = 0.2 * k
        origin = np.array([math.sin(theta), 1.0 - math.cos(theta)])  # the arc's point after k steps
        side = -W if f.side == "right" else W
        np.testing.assert_allclose(f.xy, origin + side * np.array([-math.sin(theta), math.cos(theta)]), atol=1e-12)
        assert f.yaw == pytest.approx(theta, abs=1e-12)
    assert prints[-1].yaw == prints[-2].yaw and prints[-1].side == "right"  # closing beside the last


def test_a_zero_command_brings_the_feet_side_by_side_or_does_not_step():
    landed = Footprint(0.3, -0.05, 0.2, "right")  # the swing's landing, turned 0.2 rad
    support = Footprint(0.1, 0.1, 0.0, "left")
    (close,) = velocity.footprints(support, landed, Command(), 1.0, STANCE, 5)
    assert close.side == "left" and close.yaw == pytest.approx(0.2)
    rel = footsteps.rotation(0.2).T @ (close.xy - landed.xy)  # in the landed foot's frame: beside it, 2 W
    np.testing.assert_allclose(rel, [0.0, 2 * W], atol=1e-12)
    assert velocity.footprints(RIGHT, LEFT, Command(), 1.0, STANCE, 5) == []  # standing already: no step


def test_limits_refuse_or_clamp_a_command_naming_the_component():
    limits = VelocityLimits()
    with pytest.raises(ConfigError, match=r"vx = 0.5 m/s is 0.5 m a 1 s step, beyond \[-0.15, 0.3\] m"):
        limits.check(Command(0.5), 1.0)
    with pytest.raises(ConfigError, match="wz = -0.9 rad/s"):
        limits.check(Command(0.0, 0.0, -0.9), 0.5)  # 0.45 rad a 0.5 s step, beyond 0.4
    assert limits.check(Command(0.5, -0.2, 0.9), 1.0, clamp=True) == Command(0.3, -0.08, 0.4)
    assert limits.check(Command(0.5), 0.5) == Command(0.5)  # per step: 0.25 m a 0.5 s step is within 0.3 m
    with pytest.raises(ConfigError, match="MAX_STEP_YAW"):
        VelocityLimits(turn=0.6)
    with pytest.raises(ConfigError, match="vx"):
        Command(float("nan"))


# --- the re-plan ----------------------------------------------------------------------------------------


def references(plan: FootstepPlan, times) -> dict:
    times = np.asarray(times, dtype=float)
    return plan._references(times) | {"ZMP reference": plan.zmp_reference(times)}


@pytest.mark.parametrize(
    "t", [3.3, 3.75, 4.0]
)  # mid-swing of step 2 (lifts at 3, lands at 3.7), double support, a lift
def test_a_replan_keeps_the_step_in_progress_and_the_references_continuous(t):
    plan = standing_plan()
    planner = VelocityPlanner(plan, preview=3.0)
    planner.set(Command(0.2), 0.0)
    for tk in np.arange(0.0, t, 0.01):  # a controller's steps: the plan topped up after each lift-off
        planner.update(tk)
    kept = 2 + plan.steps_lifted(t)
    old_prints, before = list(plan.footprints), references(plan, [t, t + 0.01])
    planner.set(Command(0.1, 0.05, 0.3), t)
    assert plan.footprints[:kept] == old_prints[:kept]  # the swing in progress lands where it was to
    assert plan.footprints[kept].yaw == pytest.approx(0.3) and plan.footprints[kept] != old_prints[kept]
    after = references(plan, [t, t + 0.01])
    for name in before:
        np.testing.assert_allclose(after[name], before[name], rtol=0, atol=1e-9, err_msg=name)
    later = plan.footsteps[kept].t_lift + 0.35
    assert not np.allclose(references(plan, [later])["ZMP box"], 0)  # the new footprints are followed further on
    assert plan.footstep_count - plan.steps_lifted(t) == planner.ahead + 1  # ahead at the command, then the close


def test_a_stop_closes_the_feet_and_a_stopped_walk_cannot_restart():
    plan = standing_plan()
    planner = VelocityPlanner(plan, preview=3.0)
    planner.set(Command(0.2), 0.0)
    for tk in np.arange(0.0, 3.3, 0.01):
        planner.update(tk)
    planner.set(Command(), 3.3)
    last, close = plan.footprints[-2:]
    assert (
        plan.footstep_count == 4 and close.x == pytest.approx(last.x) and abs(close.y - last.y) == pytest.approx(2 * W)
    )
    end = plan.duration
    assert not planner.update(5.0) and plan.duration == end  # a stop is not topped up
    with pytest.raises(ConfigError, match="stop is under way"):
        planner.set(Command(0.2), 4.8)  # after the closing step landed (4.7 s): the box is sliding to the midpoint
    assert plan.duration == end and plan.footprints[-1] == close


def test_a_replanned_plan_is_the_plan_of_its_footprints_bit_for_bit():
    """replan checks only the steps from the last two kept on: the plan is from_footsteps' of the whole list."""
    plan = standing_plan()
    planner = VelocityPlanner(plan, preview=3.0)
    planner.set(Command(0.2, 0.0, 0.1), 0.0)
    for tk in np.arange(0.0, 12.0, 0.01):
        planner.update(tk)
    planner.set(Command(-0.1, 0.03, -0.2), 12.0)
    ref = FootstepPlan.from_footsteps(plan.gait, plan.footprints, *SOLE, zmp_box=BOX)
    assert ref.footprints == plan.footprints and ref.duration == plan.duration
    t = np.linspace(0.0, plan.duration, 3001)
    for name, value in references(ref, t).items():
        np.testing.assert_array_equal(references(plan, t)[name], value, err_msg=name)


def test_replan_refuses_to_move_a_step_that_lifted():
    plan = standing_plan()
    VelocityPlanner(plan, preview=3.0).set(Command(0.2), 0.0)
    prints = list(plan.footprints)
    prints[2] = Footprint(0.05, prints[2].y, 0.0, prints[2].side)
    with pytest.raises(ConfigError, match="must stay as they are"):
        plan.replan(1.5, prints)  # step 0 lifted at 1.0


@pytest.fixture(scope="module")
def g1():
    from jismpc.model.robot import Robot

    return Robot("g1")


def test_set_velocity_on_jis_mpc_replans_its_plan_and_keeps_its_targets_now(g1):
    from jismpc.app.walk_plan import velocity_plan
    from jismpc.control.ismpc import ISMPC
    from jismpc.control.mpc import JISMPC

    assert JISMPC.set_velocity is ISMPC.set_velocity  # one implementation (velocity.VelocityControl)
    plan = velocity_plan(g1, GAIT)
    ctrl = JISMPC(g1, plan)
    assert ctrl.set_velocity(0.5, 0.0, 0.0, t=0.0, clamp=True) == Command(0.3)
    assert ctrl.plan is plan and plan.footstep_count == ctrl._velocity.ahead + 1
    n = plan.footstep_count
    ctrl._follow_velocity(1.0)  # step 0 lifts: topped up by one
    assert plan.footstep_count == n + 1
    before = ctrl._targets(1.5)
    with pytest.raises(ConfigError, match="wz"):
        ctrl.set_velocity(0.2, 0.0, 2.0)  # refused, the plan unchanged
    assert plan.footstep_count == n + 1
    ctrl._velocity_t = 1.5
    ctrl.set_velocity(0.1, 0.0, 0.2)  # at the last step's time
    after = ctrl._targets(1.5)
    for foot in FEET:
        np.testing.assert_allclose(after["feet"][foot]["now"], before["feet"][foot]["now"], atol=1e-12)
    for key in ("lo", "hi", "z_ref"):
        np.testing.assert_allclose(after[key][0], before[key][0], atol=1e-12)
    np.testing.assert_allclose(after["torso"]["R"][0], before["torso"]["R"][0], atol=1e-12)
    assert ctrl.velocity == Command(0.1, 0.0, 0.2)


def test_set_velocity_on_is_mpc_steers_its_plan_between_steps(g1):
    from jismpc.app.walk_plan import velocity_plan
    from jismpc.control.ismpc import ISMPC

    ctrl = ISMPC(g1, velocity_plan(g1, GAIT))
    q, v = g1.q0.copy(), np.zeros(g1.nv)
    assert ctrl.step(0.0, q, v).ok and ctrl.plan.footstep_count == 0  # standing: no command, no step
    ctrl.set_velocity(0.0, 0.0, 0.2)  # at the last step's time, 0 s
    assert ctrl.plan.footstep_count == ctrl._velocity.ahead + 1 and ctrl.plan.footprints[3].yaw == pytest.approx(0.2)
    assert ctrl.step(0.01, q, v).ok
    ctrl.set_velocity(0.0, 0.0, 0.0)
    assert ctrl.plan.footstep_count == 0  # stopped before the first lift-off: nothing to close


# --- the schedule ---------------------------------------------------------------------------------------

GOOD = "# a comment\ntime,vx,vy,wz\n0, 0.2, 0, 0\n2.5 0.1 0.0 0.2  # turn\n\n4.5 0 0 0\n"
BAD_FILES = [
    ("", "no rows"),
    ("0 0.2 0\n", "s.csv:1: expected 4 numbers"),
    ("0 0.2 0 fast\n", "s.csv:1: expected numbers"),
    ("0 0.2 0 nan\n", "s.csv:1: wz: expected a finite number"),
    ("1 0.2 0 0\n2 0 0 0\n", "s.csv: line 1: the first row's time must be 0"),
    ("0 0.2 0 0\n3 0.1 0 0\n2 0 0 0\n", "s.csv: line 3: times must increase, 2 s after 3 s"),
    ("0 0.2 0 0\n1 0 0 0\n2 0.2 0 0\n3 0 0 0\n", "s.csv: line 2: a zero command stops the walk"),
    ("0 0.2 0 0\n", "s.csv: line 1: the last row must be the stop 0 0 0"),
]


def test_a_schedule_file_is_read_with_comments_a_header_commas_and_whitespace(tmp_path):
    (tmp_path / "s.csv").write_text(GOOD)
    s = read_schedule(tmp_path / "s.csv")
    assert s.as_list() == [[0.0, 0.2, 0.0, 0.0], [2.5, 0.1, 0.0, 0.2], [4.5, 0.0, 0.0, 0.0]]
    assert s.at(2.4) == Command(0.2) and s.at(2.5) == Command(0.1, 0.0, 0.2) and s.at(9.0) == Command()
    assert Schedule.of([(0, 0.2, 0, 0), (4.5, 0, 0, 0)]).rows[1] == (4.5, Command())


@pytest.mark.parametrize("text,needle", BAD_FILES)
def test_a_bad_schedule_file_is_one_error_naming_the_file_and_line(tmp_path, text, needle):
    (tmp_path / "s.csv").write_text(text)
    with pytest.raises(ConfigError) as exc:
        read_schedule(tmp_path / "s.csv")
    assert needle in str(exc.value) and "\n" not in str(exc.value)


def test_a_schedule_whose_footprints_the_checks_refuse_names_the_time_and_the_row():
    """Soles 0.19 m wide 0.2 m apart: turning in place 0.4 rad a step makes them overlap; the plan is unchanged."""
    plan = FootstepPlan.from_footsteps(GAIT.replace(steps=0), [RIGHT, LEFT], 0.2, 0.19, zmp_box=(0.1, 0.1))
    with pytest.raises(
        ConfigError,
        match=r"^velocity_schedule: at t = 0 s, following the row \(0, 0, 0, 0.4\): "
        r"footsteps\[3\] \(step 2 of 5, left\): the sole overlaps",
    ):
        velocity.dry_run(Schedule.of([(0, 0, 0, 0.4), (3, 0, 0, 0)]), plan, 0.01)
    assert plan.footstep_count == 0


def test_a_walk_config_checks_its_schedule_against_the_limits_and_other_sources():
    from jismpc.app.run import WalkConfig

    with pytest.raises(ConfigError, match=r"row 0 \(t = 0 s\): vx = 0.6 m/s"):
        WalkConfig(velocity_schedule=[(0, 0.6, 0, 0), (3, 0, 0, 0)], simulator="ideal")
    with pytest.raises(ConfigError, match="drop footsteps"):
        WalkConfig(velocity_schedule=[(0, 0.2, 0, 0), (3, 0, 0, 0)], footsteps=(0.1, 0, 0))
    with pytest.raises(ConfigError, match="steps: the velocity schedule"):
        WalkConfig(velocity_schedule=[(0, 0.2, 0, 0), (3, 0, 0, 0)], gait_overrides={"steps": 4})


@pytest.mark.parametrize(
    "text,needle",
    [
        ("0 0.2 0 0\n", "the last row must be the stop"),
        ("0 0.9 0 0\n5 0 0 0\n", "vx = 0.9 m/s"),
        (None, "no velocity schedule at"),
    ],
)
def test_cli_a_bad_schedule_is_one_line_and_exit_2(tmp_path, text, needle):
    if text is not None:
        (tmp_path / "s.csv").write_text(text)
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "jismpc", "walk", "--velocity-schedule", "s.csv", "--sim", "ideal", "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2 and len(lines) == 1 and lines[0].startswith("jismpc: error:"), proc.stderr
    assert needle in lines[0] and "Traceback" not in proc.stderr and not out.exists()
    proc = subprocess.run(
        [sys.executable, "-m", "jismpc", "walk", "--velocity-schedule", "s.csv", "--steps", "3"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert proc.returncode == 2 and "--steps: the velocity schedule" in proc.stderr


# --- walks ----------------------------------------------------------------------------------------------

TURN = [(0.0, 0.2, 0.0, 0.0), (2.5, 0.1, 0.0, 0.2), (4.5, 0.0, 0.0, 0.0)]
# The frame moves with the command in force at each lift-off (1, 2, ... s; the first step in place): 0.2 m at
# t = 2, then two steps on the arc of radius 0.1 / 0.2 = 0.5 m (t = 3, 4), then the stop closes the feet (t = 5)
TURN_END = (0.2 + 0.5 * math.sin(0.4), 0.5 * (1 - math.cos(0.4)), 0.4)


def check_turn_walk(summary, tol: float) -> None:
    from jismpc.app.walk_plan import velocity_plan
    from jismpc.model.robot import Robot

    assert not summary["fell"] and summary["qp_failures"] == 0
    assert summary["steps_completed"] == summary["steps_planned"] == 5
    expected = velocity.dry_run(Schedule.of(TURN), velocity_plan(Robot("g1"), GAIT), 0.01)
    np.testing.assert_allclose(
        np.array([f[:3] for f in summary["footsteps_planned"]]), xyyaw(expected.footprints), atol=1e-9
    )  # the re-planned footprints, as walked
    mid = (xyyaw(expected.footprints[-2:])[:, :2]).mean(axis=0) - (xyyaw(expected.footprints[:2])[:, :2]).mean(axis=0)
    np.testing.assert_allclose([*mid, expected.footprints[-1].yaw], TURN_END, atol=1e-9)  # the integrated command
    e = summary["final_base_pose_error"]
    assert e["position_m"] < tol and abs(e["yaw_rad"]) < 0.15


def test_g1_walks_a_velocity_schedule_in_the_ideal_loop():
    from jismpc.app.run import WalkConfig, walk

    summary = walk(WalkConfig(velocity_schedule=TURN, simulator="ideal")).summary
    check_turn_walk(summary, 0.03)
    assert summary["footsteps"]["kind"] == "velocity" and summary["velocity_schedule"][1] == [2.5, 0.1, 0.0, 0.2]


@pytest.mark.slow
def test_g1_walks_a_velocity_schedule_in_dart():
    pytest.importorskip("dartpy")
    from jismpc.app.run import WalkConfig, walk

    check_turn_walk(walk(WalkConfig(velocity_schedule=TURN)).summary, 0.05)
