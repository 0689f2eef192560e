"""Footsteps with their own timing (a Footprint's step_duration and single_support, a plan file's per-entry keys):
the plan's lift-off and touchdown times by hand, each swing on its own time law, bad timing named by entry, the file
round trip, and a walk whose swings touch down on their own times."""

from __future__ import annotations

import json

import numpy as np
import pytest

from jismpc.errors import ConfigError
from jismpc.plan import sources
from jismpc.plan.footstep_plan import GAITS, FootstepPlan
from jismpc.plan.footsteps import Footprint

START = [(0.0, -0.1, 0.0, "right"), (0.0, 0.1, 0.0, "left")]
GAIT = GAITS["standard"]  # 1 s steps, 0.7 s single support, 1 s initial and final double support
# step 0 the gait's; step 1 slow (1.5 s, 1.0 s on one foot); step 2 quick (0.6 s, 0.4 s); step 3 the gait's
STEPS = [
    (0.1, -0.1, 0.0, "right"),
    (0.3, 0.1, 0.0, "left", 1.5, 1.0),
    (0.5, -0.1, 0.0, "right", 0.6, 0.4),
    (0.5, 0.1, 0.0, "left"),
]


def _plan(steps=STEPS) -> FootstepPlan:
    return FootstepPlan.from_footsteps(GAIT, [*START, *steps], 0.2, 0.075, (0.1, 0.065), 0.005)


def test_lift_offs_and_touchdowns_add_up_each_steps_own_timing():
    plan = _plan()
    # by hand: lift-offs 1.0, 1.0 + 1.0, 2.0 + 1.5, 3.5 + 0.6; touchdowns after 0.7, 1.0, 0.4, 0.7
    times = [(f.t_lift, f.t_land) for f in plan.footsteps[2:]]
    np.testing.assert_allclose(times, [(1.0, 1.7), (2.0, 3.0), (3.5, 3.9), (4.1, 4.8)], atol=1e-12)
    assert plan.duration == pytest.approx(4.8 + 1.0)
    assert [plan.double_support_after(k) for k in range(4)] == pytest.approx([0.3, 0.5, 0.2, 1.0])
    assert plan.steps_lifted(3.49) == 2 and plan.steps_lifted(3.5) == 3
    assert plan.phase(3.7).swing_foot == "right" and plan.phase(3.95).swing_foot is None


@pytest.mark.parametrize("k", [1, 2])
def test_each_swing_follows_its_own_time_law(k):
    """The swing's apex is at the middle of its own single support, at the gait's height; it starts and ends
    at rest."""
    plan = _plan()
    step = plan.footsteps[2 + k]
    mid = 0.5 * (step.t_lift + step.t_land)
    pos, vel, _, _ = plan.foot_references(step.foot, np.array([step.t_lift, mid, step.t_land - 1e-9]))
    assert pos[1, 2] == pytest.approx(GAIT.swing_height, abs=1e-12)
    np.testing.assert_allclose(vel[[0, 2]], 0.0, atol=1e-6)
    np.testing.assert_allclose(pos[1, :2], (plan.footsteps[k].position[:2] + step.position[:2]) / 2, atol=1e-12)


def test_straight_timing_is_the_gaits_bit_for_bit():
    """Entries without timing of their own: the same plan as the gait's uniform timing."""
    plain = [f[:4] for f in STEPS]
    a = _plan(plain)
    b = FootstepPlan.from_footsteps(GAIT, [*START, *plain], 0.2, 0.075, (0.1, 0.065), 0.005)
    t = np.linspace(0, a.duration, 301)
    assert [(f.t_lift, f.t_land) for f in a.footsteps] == [(f.t_lift, f.t_land) for f in b.footsteps]
    for foot in ("left", "right"):
        for x, y in zip(a.foot_references(foot, t), b.foot_references(foot, t)):
            assert np.array_equal(x, y)


@pytest.mark.parametrize(
    "steps,match",
    [
        ([STEPS[0], (0.3, 0.1, 0.0, "left", 0.7, 0.7)], r"footsteps\[3\] \(step 2 of 2, left\): .*single_support"),
        ([STEPS[0], (0.3, 0.1, 0.0, "left", -1.0, 0.5)], r"footsteps\[3\].*step_duration"),
        ([STEPS[0], (0.3, 0.1, 0.0, "left", float("nan"), 0.5)], r"footsteps\[3\].*step_duration"),
    ],
)
def test_bad_timing_is_refused_naming_the_entry(steps, match):
    with pytest.raises(ConfigError, match=match):
        _plan(steps)


def test_an_initial_sole_has_no_timing():
    with pytest.raises(ConfigError, match=r"footsteps\[1\] \(the initial left\): an initial sole has no step timing"):
        FootstepPlan.from_footsteps(GAIT, [START[0], (*START[1], 1.0, 0.7), *STEPS], 0.2, 0.075, (0.1, 0.065), 0.005)


def test_the_plan_file_keeps_each_steps_timing(tmp_path):
    plan = _plan()
    path = tmp_path / "plan.json"
    path.write_text(plan.to_json())
    rows = json.loads(path.read_text())["footsteps"]
    assert rows[3]["step_duration"] == 1.5 and rows[3]["single_support"] == 1.0 and "step_duration" not in rows[2]
    prints, timing = sources.load(path)
    assert prints[3] == Footprint(0.3, 0.1, 0.0, "left", 1.5, 1.0) and prints[2].step_duration is None
    again = FootstepPlan.from_footsteps(GAIT.replace(**timing), prints, 0.2, 0.075, (0.1, 0.065), 0.005)
    assert [(f.t_lift, f.t_land) for f in again.footsteps] == [(f.t_lift, f.t_land) for f in plan.footsteps]
    rows[4]["single_support"] = "fast"
    path.write_text(json.dumps({"footsteps": rows}))
    with pytest.raises(ConfigError, match=r"footsteps\[4\]\.single_support"):
        sources.load(path)


def test_a_walk_lands_each_step_on_its_own_time(tmp_path):
    """G1, ideal loop: a plan file with a slow and a quick step walks; summary.json's footstep_times are the
    file's; each swing touches down within 0.15 s after its own planned touchdown, nearer it than the gait's."""
    from jismpc.app.run import WalkConfig, walk
    from jismpc.app.walk_plan import make_plan
    from jismpc.model.robot import Robot

    robot = Robot("g1")
    start = make_plan(robot, GAIT.replace(steps=0)).footprints
    y = [f.y for f in start]
    steps = [
        (0.0, y[0], 0.0, "right"),
        (0.15, y[1], 0.0, "left", 1.4, 0.9),
        (0.3, y[0], 0.0, "right", 0.8, 0.55),
        (0.3, y[1], 0.0, "left"),
    ]
    path = tmp_path / "timed.json"
    path.write_text(sources.to_json([*start, *steps]))
    s = walk(WalkConfig(footsteps=str(path), simulator="ideal"), tmp_path / "run").summary
    assert s["qp_failures"] == 0 and not s["fell"] and s["steps_completed"] == 4
    np.testing.assert_allclose(s["footstep_times"], [(1.0, 1.7), (2.0, 2.9), (3.4, 3.95), (4.2, 4.9)], atol=1e-9)
    uniform = [1.7, 2.7, 3.7, 4.7]  # the touchdowns the gait's own timing would have planned
    for r, other in zip(s["swings"], uniform):
        # G1's swings land late in the ideal loop (0.06-0.13 s here, issue 25), but on their own plan's times
        assert r["touchdown_s"] is not None and 0.0 <= r["touchdown_delay_s"] <= 0.15, r
        assert abs(r["touchdown_s"] - r["t_land"]) <= abs(r["touchdown_s"] - other), r
