"""The ZMP box of a turned footprint (jismpc.plan.sole_box) and the plan's moving box built from it (jismpc.plan.footstep_plan):
inside the rotated sole with the margin, the largest of its shape, continuous, unchanged on straight plans."""

from __future__ import annotations

import math

import numpy as np
import pytest

from jismpc.errors import ConfigError
from jismpc.model.robot import ROBOTS
from jismpc.plan import sole_box
from jismpc.plan.footstep_plan import FEET, GAITS, FootstepPlan
from jismpc.plan.footsteps import repeat

PRESET_SIZES = {name: ((p.sole_length, p.sole_width), p.zmp_box, p.zmp_margin) for name, p in ROBOTS.items()}


@pytest.mark.parametrize(
    "sole,box,margin",
    [
        ((0.2, 0.075), (0.1, 0.065), 0.005),
        ((0.21, 0.13), (0.1, 0.1), 0.005),
        ((0.2, 0.1), (0.19, 0.02), 0.0),
        ((0.3, 0.05), (0.05, 0.04), 0.002),
    ],
)
def test_the_fitted_box_is_inside_the_rotated_sole_and_the_largest_of_its_shape(sole, box, margin):
    """Random yaws: every corner inside the sole less the margin; the box scaled by 1 + 1e-6 leaves it, unless it
    is the given box (which then fits with room); the aspect ratio is kept; at yaw 0 the given box, exactly."""
    rng = np.random.default_rng(3)
    center = np.array([0.4, -0.2])
    for yaw in np.concatenate([rng.uniform(-math.pi, math.pi, 300), [0.0, math.pi / 2, -math.pi, 0.3]]):
        fitted = sole_box.fitted_box(box, sole, yaw, margin)
        assert np.all(sole_box.inside_sole(sole_box.corners(center, fitted), center, yaw, sole, margin))
        assert fitted[0] * box[1] == pytest.approx(fitted[1] * box[0], rel=1e-12)
        if np.all(fitted == np.array(box)):
            assert sole_box.fits(box, sole, yaw, margin)
        else:
            assert np.all(fitted < np.array(box))
            bigger = sole_box.corners(center, fitted * (1 + 1e-6))
            assert not np.all(sole_box.inside_sole(bigger, center, yaw, sole, margin, tol=0.0)), yaw
    assert np.all(sole_box.fitted_box(box, sole, 0.0, margin) == np.array(box))


def test_the_presets_boxes_shrink_as_the_sole_turns():
    """G1's box fills its sole's width less the margin: it shrinks from the first turn, to 0.709 of itself at
    0.3 rad; never under 1 cm on any preset (the worst yaw keeps G1 at 0.545 of its box, Talos at 0.849, Romeo at 0.781)."""
    sole, box, margin = PRESET_SIZES["g1"]
    assert np.all(sole_box.fitted_box(box, sole, 0.01, margin) < np.array(box))
    assert sole_box.fitted_box(box, sole, 0.3, margin)[0] / box[0] == pytest.approx(0.709, abs=1e-3)
    for name, (sole, box, margin) in PRESET_SIZES.items():
        worst = min(sole_box.fitted_box(box, sole, y, margin)[0] / box[0] for y in np.linspace(0, math.pi, 3001))
        assert worst == pytest.approx({"g1": 0.545, "talos": 0.849, "romeo": 0.781}[name], abs=1e-3)


LEFT, RIGHT = (0.0, 0.1185, 0.0), (0.0, -0.1185, 0.0)


def g1_plan(prints, gait=GAITS["standard"]) -> FootstepPlan:
    sole, box, margin = PRESET_SIZES["g1"]
    return FootstepPlan.from_footsteps(gait, prints, *sole, zmp_box=box, zmp_margin=margin)


def test_g1_turns_0_3_rad_and_the_moving_box_is_continuous_and_inside_the_soles():
    """repeat(0.1, 0, 0.1) over 5 steps (footprints up to 0.3 rad), refused before (the box fitted G1's soles up
    to 0.104 rad): accepted. Its box at 1 ms steps: size and bounds continuous (a jump no larger than the
    sampling allows), and in single support inside the support sole less the margin."""
    plan = g1_plan(repeat(LEFT, RIGHT, 0.1, 0.0, 0.1, steps=5, first_swing="right"))
    assert [round(f.yaw, 6) for f in plan.footprints] == [0, 0, 0, 0.1, 0.2, 0.3, 0.3]
    t = plan.sample(-0.5, 1e-3, int((plan.duration + 1.0) / 1e-3))
    lo, hi = plan.zmp_box(t)
    size = plan.zmp_box_size(t)
    np.testing.assert_allclose(hi - lo, size, atol=1e-15)
    g = plan.gait
    size_rate = np.abs(np.diff(plan.boxes, axis=0)).max() / (g.double_support / 2)  # the mean's half-way starts too
    assert np.abs(np.diff(size, axis=0)).max() <= size_rate * 1e-3 + 1e-12
    center_rate = 2 * 0.3 / g.double_support  # 0.3 m at most between footprints here
    assert np.abs(np.diff(lo, axis=0)).max() <= (center_rate + size_rate) * 1e-3
    assert size.min() < 0.05 and np.all(size[0] == plan.box_size)  # shrunk on the turned soles, not at rest
    refs = {foot: plan.foot_references(foot, t) for foot in FEET}
    single = 0
    for i, x in enumerate(t):
        ph = plan.phase(x)
        if ph.support != "double":
            single += 1
            p, yaw = refs[ph.support][0][i, :2], refs[ph.support][3][i]
            assert np.all(
                sole_box.inside_sole(
                    sole_box.corners((lo[i] + hi[i]) / 2, size[i]), p, yaw, plan.sole_size, plan.zmp_margin, tol=1e-12
                )
            ), x
    assert single > 3000


@pytest.mark.parametrize("name", list(GAITS))
@pytest.mark.parametrize("robot", list(PRESET_SIZES))
def test_straight_plans_are_unchanged_bit_for_bit(name, robot):
    """With the presets' sizes and margin, a straight plan's footsteps, references and box at sample times are
    those of the plan without a margin (whose box was the preset's at every node before): identical."""
    sole, box, margin = PRESET_SIZES[robot]
    gait = GAITS[name].replace(steps=6)
    a = FootstepPlan(gait, LEFT, RIGHT, *sole, zmp_box=box, zmp_margin=margin)
    b = FootstepPlan(gait, LEFT, RIGHT, *sole, zmp_box=box)
    t = np.linspace(-0.5, a.duration + 0.5, 1701)
    assert [(f.foot, *f.position, f.yaw, f.t_lift, f.t_land) for f in a.footsteps] == [
        (f.foot, *f.position, f.yaw, f.t_lift, f.t_land) for f in b.footsteps
    ]
    for foot in FEET:
        for x, y in zip(a.foot_references(foot, t), b.foot_references(foot, t)):
            np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a.zmp_reference(t), b.zmp_reference(t))
    center = b.zmp_reference(t)
    for x, y in zip(a.zmp_box(t), (center - b.box_size / 2.0, center + b.box_size / 2.0)):  # the old formula
        np.testing.assert_array_equal(x, y)
    assert np.all(a.zmp_box_size(t) == np.array(box))


def test_a_box_shrunk_under_a_centimeter_is_refused_naming_the_step_and_its_yaw():
    sole, box = (0.2, 0.03), (0.15, 0.02)  # a narrow sole, a long box: 0.67 cm wide at yaw 0.5
    with pytest.raises(
        ConfigError,
        match=r"footsteps\[0\] \(the initial right\): at yaw 0\.500 rad the world-aligned "
        r"ZMP box \(0\.15, 0\.02\) shrinks to \(0\.\d+, 0\.0067\) m .* under MIN_BOX_SIDE",
    ):
        FootstepPlan(GAITS["standard"], (0.0, 0.1, 0.5), (0.05, -0.1, 0.5), *sole, zmp_box=box, zmp_margin=0.0)
    prints = repeat((0.0, 0.1, 0.0), (0.0, -0.1, 0.0), 0.1, 0.0, 0.2, steps=4)  # footprints 0, 0.2, 0.4, 0.6
    with pytest.raises(ConfigError, match=r"footsteps\[4\] \(step 3 of 4, \w+\): at yaw 0\.400 rad"):
        FootstepPlan.from_footsteps(GAITS["standard"], prints, *sole, zmp_box=box)
    FootstepPlan.from_footsteps(GAITS["standard"], prints[:4], *sole, zmp_box=box)  # up to 0.2 rad: 1.3 cm wide
    FootstepPlan(GAITS["standard"], (0.0, 0.1, 0.0), (0.0, -0.1, 0.0), *sole, zmp_box=(0.15, 0.005))  # given, unshrunk
    with pytest.raises(ConfigError, match=r"zmp_box \(0\.15, 0\.02\) does not fit .* zmp_margin=0\.006, even unturned"):
        FootstepPlan(GAITS["standard"], (0.0, 0.1, 0.0), (0.0, -0.1, 0.0), *sole, zmp_box=box, zmp_margin=0.006)


def test_g1_walks_a_0_3_rad_turn_in_the_ideal_loop():
    """repeat(0.1, 0, 0.1) over 5 steps, refused before this box: measured 5/5, no QP failure, the base 2.4 cm
    and +0.042 rad from where the plan leaves it (DART: 5/5, 2.4 cm, +0.042 rad; docs/footsteps.md)."""
    from jismpc.app.run import WalkConfig, walk

    s = walk(WalkConfig(footsteps=(0.1, 0.0, 0.1), simulator="ideal", gait_overrides={"steps": 5})).summary
    assert not s["fell"] and s["qp_failures"] == 0 and s["steps_completed"] == s["steps_planned"] == 5
    assert [f[2] for f in s["footsteps_planned"]] == pytest.approx([0, 0, 0, 0.1, 0.2, 0.3, 0.3])
    assert s["final_base_pose_error"]["position_m"] < 0.05 and abs(s["final_base_pose_error"]["yaw_rad"]) < 0.1
