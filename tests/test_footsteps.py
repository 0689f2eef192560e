"""Footsteps as data (jismpc.plan.footsteps): the checks name the bad entry, the generators, the plan file, and
FootstepPlan.from_footsteps against the straight plan it generalizes."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from jismpc import bounds
from jismpc.errors import ConfigError
from jismpc.plan import footsteps, sole_box, sources
from jismpc.plan.footstep_plan import FEET, GAITS, FootstepPlan
from jismpc.plan.footsteps import Footprint, repeat, straight, to_pose

SOLE = (0.2, 0.1)
BOX = (0.06, 0.04)  # fits the sole up to +-0.67 rad from the world x axis
LEFT, RIGHT = (0.3, -0.1, 0.0), (0.3, -0.3, 0.0)


def plan_of(prints, gait=GAITS["standard"], box=BOX) -> FootstepPlan:
    return FootstepPlan.from_footsteps(gait, prints, *SOLE, zmp_box=box)


def assert_same_plan(a: FootstepPlan, b: FootstepPlan, atol: float = 0.0) -> None:
    """Footprints, timing, swing references, contacts and the ZMP box at sample times (exactly with atol 0)."""
    assert a.duration == pytest.approx(b.duration, abs=atol) and a.footstep_count == b.footstep_count
    for fa, fb in zip(a.footsteps, b.footsteps, strict=True):
        assert fa.foot == fb.foot and (fa.t_lift, fa.t_land) == (fb.t_lift, fb.t_land)
        np.testing.assert_allclose(fa.position, fb.position, rtol=0, atol=atol)
        assert fa.yaw == pytest.approx(fb.yaw, abs=atol)
    t = np.linspace(-0.5, a.duration + 0.5, 701)
    for foot in FEET:
        for x, y in zip(a.foot_references(foot, t, 0.05), b.foot_references(foot, t, 0.05)):
            np.testing.assert_allclose(x, y, rtol=0, atol=atol)
        np.testing.assert_array_equal(a.contacts(foot, t), b.contacts(foot, t))
        np.testing.assert_array_equal(a.supports(foot, t), b.supports(foot, t))
    for x, y in zip(a.zmp_box(t), b.zmp_box(t)):
        np.testing.assert_allclose(x, y, rtol=0, atol=atol)


# --- the checks name the bad entry -----------------------------------------------------------------------

START = [(0.0, -0.1, 0.0, "right"), (0.0, 0.1, 0.0, "left")]
BAD = [
    ([START[0]], r"footsteps: expected the two initial soles .* got 1 entry"),
    ([*START, (0.3, 0.1, 0.0, "left")], r"footsteps\[2\] \(step 1 of 1, left\): the sides must alternate"),
    ([*START, (0.0, -0.1, 0.0, "right"), (0.3, 0.1, 0.0, "right")], r"footsteps\[3\].*alternate"),
    ([(0.0, 0.1, 0.0, "left"), (0.0, -0.1, 0.0, "left")], r"footsteps\[1\] \(the initial left\).*alternate"),
    (
        [(0.0, 0.1, 0.0, "right"), (0.0, -0.1, 0.0, "left")],
        r"footsteps\[1\] \(the initial left\): lands 0\.200 m to "
        r"the right of the right sole .*the feet cross",
    ),
    (
        [*START, (0.2, -0.1, 0.0, "right"), (0.4, -0.15, 0.0, "left")],
        r"footsteps\[3\] \(step 2 of 2, left\): lands "
        r"0\.050 m to the right .* the feet cross",
    ),
    ([*START, (0.3, 0.15, 0.0, "right")], r"footsteps\[2\].*lands 0\.050 m to the left of the left sole"),
    (
        [*START, (0.3, -0.1, 0.0, "right"), (0.1, -0.2, 0.0, "left")],
        r"footsteps\[3\].*lands 0\.100 m to the right "
        r"of the right sole .*the feet cross",
    ),
    (
        [*START, (0.1, 0.02, 0.0, "right")],
        r"footsteps\[2\] \(step 1 of 1, right\): the sole overlaps the left sole "
        r"\(footsteps\[1\]\)",
    ),
    ([(0.0, -0.04, 0.0, "right"), (0.0, 0.04, 0.0, "left")], r"footsteps\[1\].*overlaps the right sole"),
    (
        [*START, (0.3, -0.1, 0.6, "right")],
        r"footsteps\[2\].*turned \+0\.600 rad from the left sole.*MAX_STEP_YAW = 0\.5",
    ),
    ([*START, (0.3, -0.1, 0.4, "right"), (0.6, 0.1, -0.2, "left")], r"footsteps\[3\].*turned -0\.600 rad"),
    (
        [(-0.4, -0.06, 0.0, "right"), (0.0, 0.0, 0.0, "left"), (0.4, -0.06, 0.0, "right")],
        r"footsteps\[2\].*its swing from footsteps\[0\] passes over the left sole \(footsteps\[1\]\)",
    ),
    ([*START, (math.nan, -0.1, 0.0, "right")], r"footsteps\[2\]: x must be a finite number, got nan"),
    ([*START, (0.3, math.inf, 0.0, "right")], r"footsteps\[2\]: y must be a finite number"),
    ([*START, (0.3, -0.1, 0.0, "middle")], r"footsteps\[2\]: side must be one of \['left', 'right'\]"),
    (
        [*START, (0.3, -0.1, "right")],
        r"footsteps\[2\]: expected \(x, y, yaw, side\[, step_duration, single_support\]\)",
    ),
    ("footsteps.json", r"footsteps: expected a list"),
]


@pytest.mark.parametrize("prints,match", BAD)
def test_a_bad_footstep_list_is_refused_naming_the_entry_and_why(prints, match):
    with pytest.raises(ConfigError, match=match):
        footsteps.check(prints, *SOLE)
    with pytest.raises(ConfigError, match=match):
        plan_of(prints)


def test_a_footprint_turned_beyond_the_box_holds_a_shrunk_box():
    """The controller's box is world-aligned: a footprint turned so far from the x axis that its sole cannot
    hold it holds the largest box of its shape that fits (jismpc.plan.sole_box; more in tests/test_sole_box.py)."""
    prints = repeat(LEFT, RIGHT, 0.1, 0.0, 0.1, steps=6)  # footprints at yaw 0, 0, 0, 0.1, 0.2, 0.3, 0.4, 0.4
    plan = plan_of(prints, box=(0.1, 0.08))
    fits = [sole_box.fits((0.1, 0.08), SOLE, f.yaw) for f in plan.footprints]
    assert fits == [True] * 5 + [False] * 3  # (0.1, 0.08) fits this sole up to 0.221 rad
    assert np.all(plan.boxes[:5] == (0.1, 0.08)) and np.all(plan.boxes[5:] < (0.1, 0.08))
    assert np.all(plan_of(prints).boxes == BOX)  # the small box fits them all


def test_yaws_are_unwrapped_so_a_swing_turns_the_short_way():
    start = [(0.0, 0.1, math.pi - 0.05, "right"), (0.0, -0.1, -math.pi + 0.05, "left")]  # facing -x, 0.1 rad apart
    prints = footsteps.check([*start, (-0.3, 0.1, -math.pi + 0.1, "right")], *SOLE)
    assert prints[1].yaw == pytest.approx(math.pi + 0.05) and prints[2].yaw == pytest.approx(math.pi + 0.1)
    plan = plan_of([*start, (-0.3, 0.1, -math.pi + 0.1, "right")], box=(0.05, 0.03))
    step = plan.footsteps[2]
    _, _, _, yaw = plan.foot_references("right", np.linspace(step.t_lift, step.t_land, 11))
    assert np.all(np.diff(yaw) >= 0) and yaw[-1] - yaw[0] == pytest.approx(0.15)


# --- the straight walk and repeat ------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(GAITS))
@pytest.mark.parametrize(
    "steps,first,first_swing,yaw,stagger",
    [
        (10, 0.0, "right", 0.0, 0.0),
        (1, 0.0, "left", 0.3, 0.0),
        (4, 1.0, "right", -0.7, 0.05),
        (0, 0.0, "right", 0.0, 0.0),
        (5, 0.5, "left", 2.5, -0.08),
    ],
)
def test_the_straight_plan_is_its_footstep_list(name, steps, first, first_swing, yaw, stagger):
    """FootstepPlan(...) and from_footsteps(straight(...)) are the same plan, bit for bit; and repeat(dx=L)
    is the straight walk of stride L (to rounding)."""
    gait = GAITS[name].replace(steps=steps, first_step=first, first_swing=first_swing)
    d, n = np.array([math.cos(yaw), math.sin(yaw)]), np.array([-math.sin(yaw), math.cos(yaw)])
    left, right = (*(0.1 * n + stagger * d), yaw), (*(-0.1 * n), yaw)
    today = FootstepPlan(gait, left, right, *SOLE, zmp_box=BOX)
    assert_same_plan(today, plan_of(straight(gait, left, right), gait))
    repeated = repeat(left, right, gait.step_length, 0.0, 0.0, steps, first_swing, first)
    assert_same_plan(today, plan_of(repeated, gait), atol=1e-12)
    assert plan_of(repeated, gait).gait == gait.replace(first_step=first)


def test_repeat_turns_and_sidesteps_keeping_the_feet_apart():
    """Each footprint is its foot's lateral offset (+-w/2) from a walking frame that moves (dx, dy) in its
    heading frame and turns dyaw each step, after a first step in place and before a closing one."""
    w = 0.2  # LEFT and RIGHT are 0.2 m apart
    move = (0.1, 0.02, 0.1)
    prints = repeat(LEFT, RIGHT, *move, steps=6)
    np.testing.assert_allclose([f.yaw for f in prints], [0, 0, 0, 0.1, 0.2, 0.3, 0.4, 0.4], atol=1e-15)
    frames = [
        f.xy - np.array([-math.sin(f.yaw), math.cos(f.yaw)]) * (w / 2 if f.side == "left" else -w / 2) for f in prints
    ]
    np.testing.assert_allclose(frames[2], (0.3, -0.2), atol=1e-15)  # the first step lands beside the support
    for k in range(2, 6):
        c, s = math.cos(prints[k].yaw), math.sin(prints[k].yaw)
        local = np.array([[c, s], [-s, c]]) @ (frames[k + 1] - frames[k])
        np.testing.assert_allclose(local, move[:2], atol=1e-12)
    np.testing.assert_allclose(frames[7], frames[6], atol=1e-15)  # the last one closes beside the previous
    side = repeat(LEFT, RIGHT, 0.0, 0.05, 0.0, steps=5)  # a sidestep to the left: the feet w -+ 0.05 apart
    gaps = [abs(a.y - b.y) for a, b in zip(side[1:], side[2:])]
    np.testing.assert_allclose(gaps, [w, w + 0.05, w - 0.05, w + 0.05, w], atol=1e-12)
    assert np.ptp([f.x for f in side]) == 0.0


def test_degenerate_repeats_and_poses():
    start = list(footsteps.check(repeat(LEFT, RIGHT, 0.0, 0.0, 0.0, steps=0), *SOLE))
    assert [(f.side, f.x, f.y) for f in start] == [("right", 0.3, -0.3), ("left", 0.3, -0.1)]
    in_place = repeat(LEFT, RIGHT, 0.0, 0.0, 0.0, steps=4)  # four steps in place
    assert [f.side for f in in_place] == ["right", "left"] * 3
    for f in in_place[2:]:
        assert (f.x, f.y, f.yaw) == pytest.approx((0.3, -0.1 if f.side == "left" else -0.3, 0.0), abs=1e-15)
    plan = plan_of(in_place)
    assert plan.footstep_count == 4 and plan.duration == pytest.approx(1.0 + 3 * 1.0 + 0.7 + 1.0)
    standing = plan_of(START)  # no step: the initial and final double supports
    assert standing.footstep_count == 0 and standing.duration == pytest.approx(2.0)
    assert standing.phase(1.0).support == "double" and standing.steps_completed(10.0) == 0
    assert len(to_pose(LEFT, RIGHT, 0.3, -0.2, 0.0, stride=0.2)) == 2  # already there
    with pytest.raises(ConfigError, match="stride must be > 0"):
        to_pose(LEFT, RIGHT, 1.0, -0.2, 0.0, stride=0.0)
    with pytest.raises(ConfigError, match=r"dyaw: expected at most MAX_STEP_YAW = 0.5"):
        repeat(LEFT, RIGHT, 0.1, 0.0, 0.6, steps=3)
    with pytest.raises(ConfigError, match="steps must be an integer"):
        repeat(LEFT, RIGHT, 0.1, steps=-1)
    with pytest.raises(ConfigError, match="first_swing"):
        repeat(LEFT, RIGHT, 0.1, steps=2, first_swing="middle")
    with pytest.raises(ConfigError, match=r"to_pose: 502 steps .* more than a plan's 200"):
        to_pose(LEFT, RIGHT, 50.3, -0.2, 0.0, stride=0.1)
    assert footsteps.MAX_STEP_YAW == bounds.STEP_TURN.hi


@pytest.mark.parametrize(
    "target", [(1.0, -0.2, 0.0), (1.3, 0.5, 0.3), (-0.5, -0.4, -0.2), (0.3, -0.2, 1.0), (-0.6, -0.2, 0.0)]
)
def test_to_pose_turns_walks_and_turns_to_the_target(target):
    stride, turn = 0.25, 0.2
    prints = footsteps.check(to_pose(LEFT, RIGHT, *target, stride=stride, turn=turn), *SOLE)
    end = prints[-2:]
    np.testing.assert_allclose((end[0].xy + end[1].xy) / 2, target[:2], atol=1e-12)
    assert end[0].yaw == pytest.approx(target[2]) and end[1].yaw == pytest.approx(target[2])
    for a, b in zip(prints[1:], prints[2:]):
        assert abs(b.yaw - a.yaw) <= turn + 1e-12
    for a, b in zip(prints, prints[2:]):  # each swing: a stride of at most 2 x stride (the feet leapfrog)
        assert np.linalg.norm(b.xy - a.xy) <= 2 * stride + 0.2 * math.sin(turn) + 1e-9
    headings = [f.yaw for f in prints]
    assert max(np.abs(headings)) <= math.pi / 2 + 1e-9  # behind: walked backward, never turned around
    if target == (-0.6, -0.2, 0.0):  # straight behind: no turn at all
        assert max(np.abs(headings)) == 0.0


# --- swing yaw of a rotated plan -------------------------------------------------------------------------


def test_a_turned_swing_goes_from_its_lift_off_yaw_to_its_landing_yaw():
    gait = GAITS["standard"]
    plan = plan_of(repeat(LEFT, RIGHT, 0.15, 0.0, 0.15, steps=6), gait)
    T = gait.single_support
    for k, step in enumerate(plan.footsteps[2:]):
        lift_off = plan.footsteps[k]  # the same foot's previous footprint
        assert lift_off.foot == step.foot
        t = np.linspace(step.t_lift, step.t_land, 21)
        pos, _, _, yaw = plan.foot_references(step.foot, t)
        assert yaw[0] == pytest.approx(lift_off.yaw, abs=1e-15) and yaw[-1] == pytest.approx(step.yaw, abs=1e-15)
        assert np.all(np.diff(yaw) * np.sign(step.yaw - lift_off.yaw) >= -1e-15)  # monotone
        mid = plan.foot_references(step.foot, np.array([step.t_lift + T / 2]))
        assert mid[3][0] == pytest.approx((lift_off.yaw + step.yaw) / 2)  # the path's time law: s(1/2) = 1/2
        np.testing.assert_allclose(mid[0][0, :2], (lift_off.position[:2] + step.position[:2]) / 2, atol=1e-12)
        before, after = plan.foot_references(step.foot, np.array([step.t_lift - 0.1, step.t_land + 0.1]))[3]
        assert (before, after) == (lift_off.yaw, step.yaw)  # held while in contact
    turned = [s for s in plan.footsteps[2:] if s.yaw != plan.footsteps[plan.footsteps.index(s) - 2].yaw]
    assert len(turned) >= 4


# --- the plan file ---------------------------------------------------------------------------------------


def test_the_plan_file_round_trips(tmp_path):
    gait = GAITS["short-step"].replace(swing_height=0.05)
    plan = plan_of(repeat(LEFT, RIGHT, 0.12, 0.03, 0.1, steps=5), gait)
    path = tmp_path / "plan.json"
    path.write_text(plan.to_json())
    doc = json.loads(path.read_text())
    assert sorted(doc) == sorted(["footsteps", *footsteps.TIMING_FIELDS])
    assert doc["footsteps"][0] == {"x": 0.3, "y": -0.3, "yaw": 0.0, "side": "right"}
    prints, timing = sources.load(path)
    assert timing == {k: getattr(gait, k) for k in footsteps.TIMING_FIELDS}
    again = plan_of(prints, GAITS["standard"].replace(**timing))
    for a, b in zip(plan.footprints, prints, strict=True):
        assert (a.side, a.x, a.y, a.yaw) == pytest.approx((b.side, b.x, b.y, b.yaw), abs=5e-10)  # rounded to 1e-9
    assert_same_plan(plan, again, atol=1e-7)  # (the swing accelerations: ~1e-9 / single_support**2)
    assert sources.to_json(prints, timing) == path.read_text()  # written again: the same text
    path.write_text(sources.to_json(prints[:4]))
    assert sources.load(path) == (prints[:4], {})


BAD_FILES = [
    ("[1, 2]", r"must hold a JSON object"),
    ("{", r"not valid JSON"),
    ('{"footsteps": [], "speed": 0.3}', r"unknown key\(s\) \['speed'\]; valid: \['footsteps', 'step_duration'"),
    ('{"steps": 3}', r"unknown key"),
    ('{"footsteps": {"x": 1}}', r"footsteps must be a list of 2 to 202 footprints"),
    ('{"footsteps": [{"x": 0, "y": 0.1, "yaw": 0, "side": "left"}]}', r"got 1 entries"),
    ('{"footsteps": [S, 3]}', r"footsteps\[1\] must be an object"),
    ('{"footsteps": [S, {"x": 0, "y": -0.1, "side": "right"}]}', r"footsteps\[1\]: missing \['yaw'\]; valid keys"),
    ('{"footsteps": [S, {"x": 0, "y": -0.1, "yaw": 0, "side": "right", "z": 0}]}', r"footsteps\[1\]: unknown \['z'\]"),
    ('{"footsteps": [S, {"x": "0", "y": -0.1, "yaw": 0, "side": "right"}]}', r"footsteps\[1\]\.x: expected a finite"),
    (
        '{"footsteps": [S, {"x": NaN, "y": -0.1, "yaw": 0, "side": "right"}]}',
        r"not valid JSON \(NaN at line 1: JSON has no NaN, write a finite number\)",
    ),
    (
        '{"footsteps": [S, {"x": 0, "y": 1e6, "yaw": 0, "side": "right"}]}',
        r"footsteps\[1\]\.y: expected a finite number "
        r"in \[-100000, 100000\] m, got 1000000",
    ),
    ('{"footsteps": [S, {"x": 0, "y": -0.1, "yaw": true, "side": "right"}]}', r"footsteps\[1\]\.yaw"),
    ('{"footsteps": [S, {"x": 0, "y": -0.1, "yaw": 0, "side": "up"}]}', r"footsteps\[1\]\.side: expected one of"),
    (
        '{"footsteps": [S, {"x": 0, "y": -0.1, "yaw": 0, "side": "right"}], "single_support": -1}',
        r"single_support: expected a finite number in \[0.1, 5\] s, got -1",
    ),
    (
        '{"footsteps": [S, {"x": 0, "y": -0.1, "yaw": 0, "side": "right"}], "final_double_support": 0}',
        r"final_double_support: expected a finite number in \(0, 10\] s",
    ),
]


@pytest.mark.parametrize("text,match", BAD_FILES)
def test_a_bad_plan_file_is_one_error_naming_the_file_and_the_field(tmp_path, text, match):
    path = tmp_path / "bad.json"
    path.write_text(text.replace("S", '{"x": 0, "y": 0.1, "yaw": 0, "side": "left"}'))
    with pytest.raises(ConfigError, match=match) as info:
        sources.load(path)
    assert str(info.value).startswith(f"{path}: ")
    with pytest.raises(ConfigError, match="no plan file at"):
        sources.load(tmp_path / "missing.json")
    path.write_bytes(b"\xff\xfe")
    with pytest.raises(ConfigError, match="not UTF-8"):
        sources.load(path)


def test_a_plan_file_of_too_many_steps_is_refused(tmp_path):
    prints = repeat(LEFT, RIGHT, 0.1, steps=bounds.STEPS.hi + 1)
    path = tmp_path / "long.json"
    path.write_text(sources.to_json(prints))
    with pytest.raises(ConfigError, match="footsteps must be a list of 2 to 202 footprints .* got 203 entries"):
        sources.load(path)


def test_sources_and_their_checks(tmp_path):
    assert sources.source(None) is None
    assert sources.source((0.1, 0.0, 0.05)) == sources.Repeat(0.1, 0.0, 0.05)
    path = tmp_path / "p.json"
    path.write_text(sources.to_json(START))
    src = sources.source(str(path))
    assert isinstance(src, sources.PlanFile) and src.prints == tuple(Footprint(*f) for f in START)
    for bad, match in (
        ((0.1, 0.0), "footsteps: expected None, a plan file's path"),
        ((3.0, 0.0, 0.0), r"dx: expected a finite number in \[-2, 2\] m"),
        ((0.1, 0.0, 0.7), r"dyaw: expected a finite number in \[-0.5, 0.5\] rad"),
        ((0.1, math.nan, 0.0), "dy"),
    ):
        with pytest.raises(ConfigError, match=match):
            sources.source(bad)
    with pytest.raises(ConfigError, match=r"yaw: expected a finite number in \[-3.14159, 3.14159\] rad"):
        sources.ToPose(1.0, 0.0, 4.0)
    with pytest.raises(ConfigError, match="turn: expected at most MAX_STEP_YAW"):
        sources.ToPose(1.0, 0.0, 0.0, turn=0.6)


# --- with the robot: jismpc.app.run ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def g1():
    from jismpc.model.robot import Robot

    return Robot("g1")


def test_a_walk_checks_its_footsteps_against_the_robot(tmp_path, g1):
    from jismpc.app.run import WalkConfig, make_plan

    side = make_plan(g1, GAITS["standard"].replace(steps=4), (0.0, 0.05, 0.0))
    assert side.footstep_count == 4 and [round(f.y, 4) for f in side.footprints[2:]] == [
        -0.1185,
        0.1685,
        -0.0185,
        0.2185,
    ]
    with pytest.raises(
        ConfigError,
        match=r"footsteps\[3\] \(step 2, left\): g1's legs cannot span its stride, 0\.800 m "
        r"ahead of the right sole",
    ):
        make_plan(g1, GAITS["standard"].replace(steps=4), (0.8, 0.0, 0.0))
    turn = make_plan(g1, GAITS["standard"].replace(steps=4), (0.1, 0.0, 0.15))  # refused before: beyond 0.104 rad
    assert turn.zmp_margin == g1.preset.zmp_margin and turn.boxes[-1] == pytest.approx((0.0709, 0.0461), abs=1e-4)
    path = tmp_path / "moved.json"
    path.write_text(sources.to_json([(0.0, -0.1185, 0.0, "right"), (0.02, 0.1185, 0.0, "left")]))
    with pytest.raises(
        ConfigError,
        match=rf"{path}: footsteps\[1\]: g1's left sole stands at \(0.0000, 0.1185, 0.000\), "
        r"the file has \(0.0200, 0.1185, 0.000\)",
    ):
        WalkConfig(footsteps=path)
    path.write_text(
        sources.to_json(
            [(0.0, -0.1185, 0.0, "right"), (0.0, 0.1185, 0.0, "left"), (0.3, 0.1685, 0.0, "right")],
            {"step_duration": 0.8, "single_support": 0.5},
        )
    )
    with pytest.raises(ConfigError, match=rf"{path}: footsteps\[2\] \(step 1 of 1, right\): lands 0.050 m to the left"):
        WalkConfig(footsteps=path)
    path.write_text(
        sources.to_json(
            [(0.0, -0.1185, 0.0, "right"), (0.0, 0.1185, 0.0, "left"), (0.1, -0.1185, 0.0, "right")],
            {"step_duration": 0.8, "single_support": 0.5},
        )
    )
    config = WalkConfig(footsteps=str(path))
    assert (config.gait_params().steps, config.gait_params().step_duration, config.gait_params().single_support) == (
        1,
        0.8,
        0.5,
    )
    for kwargs, match in (
        (dict(footsteps=path, gait_overrides={"steps": 3}), "steps: the footstep file sets"),
        (dict(footsteps=(0.1, 0.0, 0.0), gait_overrides={"speed": 0.2}), "speed: a footstep file or repeat"),
        (dict(footsteps=sources.ToPose(1.0, 0.0, 0.0), gait_overrides={"steps": 3}), "steps: the footstep target"),
        (
            dict(footsteps=(0.1, 0.0, 0.0), gait_overrides={"steps": 2}, simulator="dart", push=_push(3.7)),
            r"push time_s: expected a start in \[0, 3.7\) s",
        ),
        (
            dict(footsteps=(0.1, 0.0, 0.05), mpc_overrides={"heel_off": {"theta": 0.5}}, gait_overrides={"steps": 3}),
            "heel_off .* needs every footprint at yaw 0",
        ),
    ):
        with pytest.raises(ConfigError, match=match):
            WalkConfig(**kwargs)
    WalkConfig(footsteps=(0.1, 0.0, 0.0), gait_overrides={"steps": 2}, push=_push(3.6))
    WalkConfig(footsteps=(0.1, 0.0, 0.05), gait="long-step", gait_tuning=False, gait_overrides={"steps": 4})


def _push(time_s: float):
    from jismpc.sim.dart import Push

    return Push(0.0, 20.0, time_s, 0.1)


def test_the_final_base_pose_error_is_against_where_the_plan_leaves_the_base():
    from jismpc.app.walk_plan import final_base_pose_error, footsteps_report

    plan = plan_of(repeat(LEFT, RIGHT, 0.1, 0.05, 0.1, steps=6))
    start = np.array([0.25, -0.2, 0.7, 0.0, 0.0, 0.0, 1.0])  # standing 5 cm behind the feet's midpoint, yaw 0
    (a, b), turn = plan.footprints[-2:], plan.footprints[-1].yaw
    mid = (a.xy + b.xy) / 2
    there = mid + np.array([-0.05 * math.cos(turn), -0.05 * math.sin(turn)])
    end = np.array([*there, 0.7, 0.0, 0.0, math.sin(turn / 2), math.cos(turn / 2)])
    e = final_base_pose_error(plan, start, end)
    assert e == pytest.approx(dict(position_m=0.0, x_m=0.0, y_m=0.0, yaw_rad=0.0), abs=1e-12)
    end[:2] += (0.03, -0.04)
    end[5:7] = math.sin(turn / 2 - 0.05), math.cos(turn / 2 - 0.05)
    e = final_base_pose_error(plan, start, end)
    assert e == pytest.approx(dict(position_m=0.05, x_m=0.03, y_m=-0.04, yaw_rad=-0.1), abs=1e-12)
    assert footsteps_report(None, GAITS["standard"]) == dict(kind="straight", text="0.3 m/s, 1.0 s steps")
    report = footsteps_report(sources.Repeat(0.0, 0.05, 0.0), GAITS["standard"].replace(steps=6))
    assert report == dict(
        kind="repeat", dx=0.0, dy=0.05, dyaw=0.0, text="6 steps of (+0 m, +0.05 m, +0 rad), 1.0 s each"
    )


@pytest.mark.parametrize("step", [(0.0, 0.05, 0.0), (-0.1, 0.0, 0.0)], ids=["sidestep", "backward"])
def test_g1_walks_a_sidestep_and_a_backward_plan_in_the_ideal_loop(step):
    """Closed loop without a simulator (jismpc.sim.ideal): every step taken, upright, the base where the plan
    leaves it within 5 cm (measured: 2.1 cm both, and -0.06 rad of yaw: the pelvis drifts as on the
    straight walk, -0.08 rad over its 6 steps)."""
    from jismpc.app.run import WalkConfig, walk

    s = walk(WalkConfig(footsteps=step, simulator="ideal", gait_overrides={"steps": 6})).summary
    assert not s["fell"] and s["qp_failures"] == 0 and s["steps_completed"] == s["steps_planned"] == 6
    assert s["posture"]["pelvis_tilt_max_rad"] < 0.2 and s["posture"]["torso_error_rad"]["max"] < 0.2
    assert s["final_base_pose_error"]["position_m"] < 0.05 and abs(s["final_base_pose_error"]["yaw_rad"]) < 0.15
    assert s["footsteps"]["kind"] == "repeat" and s["gait"]["speed"] is None
    planned = np.array([f[:2] for f in s["footsteps_planned"]])
    moved = planned[-2:].mean(axis=0) - planned[:2].mean(axis=0)
    np.testing.assert_allclose(moved, (4 * step[0], 4 * step[1]), atol=1e-9)  # 4 moving steps of 6


@pytest.mark.slow  # DART, about 15 s
def test_g1_walks_a_small_turn_in_dart():
    """0.05 rad a step, 0.1 rad in all (measured before the box shrank on turned footprints, JIS-MPC's own box
    is still the preset's: jismpc.control.mpc takes plan.box_size). Measured:
    4/4, the base 2.0 cm and -0.075 rad from where the plan leaves it (-0.073 with the standing torso reference;
    the straight 4 steps: 2.2 cm and -0.081 rad: G1's pelvis drifts so on any plan)."""
    from jismpc.app.run import WalkConfig, walk

    s = walk(WalkConfig(footsteps=(0.1, 0.0, 0.05), gait_overrides={"steps": 4})).summary
    assert not s["fell"] and s["qp_failures"] == 0 and s["steps_completed"] == s["steps_planned"] == 4
    assert [f[2] for f in s["footsteps_planned"]] == pytest.approx([0, 0, 0, 0.05, 0.1, 0.1])
    assert s["final_base_pose_error"]["position_m"] < 0.05 and abs(s["final_base_pose_error"]["yaw_rad"]) < 0.12
    assert max(r["landing_error_m"] for r in s["swings"]) < 0.02


def test_offset_of_a_sole_from_a_footprint_wraps_the_yaw():
    off, turn = footsteps.offset((0.0, 0.0, 3.1), (0.03, 0.04, -3.1))
    assert off == pytest.approx(0.05, abs=1e-15) and turn == pytest.approx(2 * np.pi - 6.2, abs=1e-12)
