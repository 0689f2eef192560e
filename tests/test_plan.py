"""Footstep plan, swing references and moving ZMP box (paper Sect. IV-A, VII)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull

from jismpc.errors import ConfigError
from jismpc.plan.footstep_plan import FEET, GAITS, FootstepPlan, GaitParams

SOLE = (0.2, 0.1)
HALF_SOLE = np.array(SOLE) / 2


def make_plan(
    gait: GaitParams, yaw: float = 0.0, box=(0.06, 0.04), origin=(0.3, -0.2), stagger: float = 0.0
) -> FootstepPlan:
    """Feet 0.2 m apart around ``origin``, heading ``yaw``, left foot ``stagger`` ahead."""
    d, n = np.array([math.cos(yaw), math.sin(yaw)]), np.array([-math.sin(yaw), math.cos(yaw)])
    left = np.asarray(origin) + 0.1 * n + stagger * d
    right = np.asarray(origin) - 0.1 * n
    return FootstepPlan(gait, (*left, yaw), (*right, yaw), *SOLE, zmp_box=box)


def heading_frame(plan: FootstepPlan) -> tuple[np.ndarray, np.ndarray]:
    return (
        np.array([math.cos(plan.heading), math.sin(plan.heading)]),
        np.array([-math.sin(plan.heading), math.cos(plan.heading)]),
    )


def sole_corners(xy: np.ndarray, yaw: float) -> np.ndarray:
    R = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    return xy[:2] + (np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * HALF_SOLE) @ R.T


def box_corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])


PLANS = [(name, steps, yaw) for name in GAITS for steps in (0, 1, 2, 10) for yaw in (0.0, 0.3)]


# --- configuration -------------------------------------------------------------------
def test_presets_match_paper():
    s, ls, ss = GAITS["standard"], GAITS["long-step"], GAITS["short-step"]
    assert (s.speed, s.step_duration, s.single_support) == (0.3, 1.0, 0.7)
    assert (ls.speed, ls.step_duration, ls.single_support, ls.com_height_offset) == (0.5, 1.0, 0.7, -0.01)
    assert (ss.speed, ss.step_duration, ss.single_support) == (0.3, 0.6, 0.4)
    assert s.double_support == pytest.approx(0.3) and ss.double_support == pytest.approx(0.2)
    for g in GAITS.values():
        assert g.steps >= 8 and g.swing_height == 0.06 and g.com_height is None
    assert ls.target_com_height(0.77) == pytest.approx(0.76)
    assert ls.replace(com_height=0.7).target_com_height(0.77) == 0.7
    assert s.step_length == pytest.approx(0.3)


BAD_GAITS = [
    ("speed", -0.1),
    ("speed", math.nan),
    ("step_duration", 0.0),
    ("step_duration", -1.0),
    ("step_duration", math.inf),
    ("single_support", 0.0),
    ("single_support", 1.0),
    ("single_support", 1.3),
    ("steps", -1),
    ("steps", 2.5),
    ("steps", True),
    ("swing_height", 0.0),
    ("swing_height", -0.01),
    ("initial_double_support", 0.0),
    ("final_double_support", -1.0),
    ("com_height", 0.0),
    ("com_height", math.inf),
    ("com_height_offset", math.nan),
    ("first_swing", "middle"),
]


@pytest.mark.parametrize("name,value", BAD_GAITS)
def test_gait_validation_names_the_argument(name, value):
    with pytest.raises(ConfigError, match=name) as info:
        GAITS["standard"].replace(**{name: value})
    assert isinstance(info.value, ValueError)


def test_replace_overrides_and_rejects_unknown_fields():
    g = GAITS["standard"].replace(speed=0.2, steps=3)
    assert (g.speed, g.steps, g.step_duration) == (0.2, 3, 1.0)
    with pytest.raises(ConfigError, match="valid:.*speed"):
        GAITS["standard"].replace(sped=0.2)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(box=(0.25, 0.05)), "zmp_box"),
        (dict(box=(0.1, 0.12)), "zmp_box"),
        (dict(box=(0.1, -0.01)), "zmp_box"),
    ],
)
def test_box_must_fit_the_sole(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        make_plan(GAITS["standard"], **kwargs)
    make_plan(GAITS["standard"], box=(0.2, 0.1))  # the sole itself is allowed
    # fits the sole unrotated, too wide or too long rotated: shrunk (jismpc.plan.sole_box, tests/test_sole_box.py)
    for box, yaw in (((0.1, 0.1), 0.3), ((0.2, 0.08), 0.1)):
        plan = make_plan(GAITS["standard"], box=box, yaw=yaw)
        assert np.all(plan.boxes < np.array(box)) and np.all(plan.zmp_box_size([2.0]) < np.array(box))


def test_plan_input_validation():
    g = GAITS["standard"]
    with pytest.raises(ConfigError, match="overlap"):
        FootstepPlan(g, (0.0, 0.04, 0.0), (0.0, -0.04, 0.0), *SOLE)
    with pytest.raises(ConfigError, match="overlap"):  # apart now, side by side after step 1
        FootstepPlan(g, (0.5, 0.04, 0.0), (0.0, -0.04, 0.0), *SOLE)
    with pytest.raises(ConfigError, match="left_sole"):
        FootstepPlan(g, (0.0, -0.1, 0.0), (0.0, 0.1, 0.0), *SOLE)
    with pytest.raises(ConfigError, match="right_sole"):
        FootstepPlan(g, (0.0, 0.1, 0.0), (0.0, -0.1), *SOLE)
    with pytest.raises(ConfigError, match="sole_width"):
        FootstepPlan(g, (0.0, 0.1, 0.0), (0.0, -0.1, 0.0), 0.2, 0.0)
    with pytest.raises(ConfigError, match="gait"):
        FootstepPlan(dict(speed=0.3), (0.0, 0.1, 0.0), (0.0, -0.1, 0.0), *SOLE)
    plan = make_plan(g)
    with pytest.raises(ConfigError, match="foot"):
        plan.foot_reference("middle", 1.0)
    with pytest.raises(ConfigError, match="times"):
        plan.zmp_box(np.array([0.0, math.nan]))


# --- footprints and timing -------------------------------------------------------------
@pytest.mark.parametrize("first", (0.0, 1.0))
@pytest.mark.parametrize("name,steps,yaw", PLANS)
def test_footprints_spacing_timing_and_final_feet_together(name, steps, yaw, first):
    g = GAITS[name].replace(steps=steps, first_step=first)
    plan = make_plan(g, yaw=yaw)
    d, n = heading_frame(plan)
    fs = plan.footsteps
    assert len(fs) == steps + 2 == plan.footstep_count + 2
    assert fs[0].foot == g.first_swing and fs[1].foot != fs[0].foot
    landings = fs[2:]
    for k, f in enumerate(landings):
        assert f.foot == fs[k].foot  # step k moves the foot of footsteps[k] ...
        assert f.position[2] == 0.0 and f.yaw == pytest.approx(yaw)
        assert f.position[:2] @ n == pytest.approx(fs[k].position[:2] @ n)  # ... keeping its lateral offset
        assert f.t_lift == pytest.approx(g.initial_double_support + k * g.step_duration)
        assert f.t_land - f.t_lift == pytest.approx(g.single_support)
    along = np.array([f.position[:2] @ d for f in fs])
    # step k lands (k + first_step) step lengths ahead of the initial support; the last closes beside the previous
    expected = along[1] + (np.arange(steps - 1) + first) * g.step_length
    np.testing.assert_allclose(along[2:-1], expected, atol=1e-12)
    if steps >= 3:
        travel = np.abs(along[2:] - along[:-2])  # each swing: the stride between its footprints
        np.testing.assert_allclose(travel[[0, -1]], [first * g.step_length, g.step_length], atol=1e-12)
        np.testing.assert_allclose(travel[1], (1 + first) * g.step_length, atol=1e-12)
        np.testing.assert_allclose(travel[2:-1], 2 * g.step_length, atol=1e-12)
    assert along[-1] == pytest.approx(along[-2])  # feet together at the end
    end = landings[-1].t_land if steps else g.initial_double_support
    assert plan.duration == pytest.approx(end + g.final_double_support)


def test_staggered_start_still_spaces_and_closes():
    plan = make_plan(GAITS["standard"].replace(steps=5, first_step=1.0), stagger=0.07)
    d, _ = heading_frame(plan)
    along = np.array([f.position[:2] @ d for f in plan.footsteps])
    np.testing.assert_allclose(np.diff(along[1:-1]), 0.3, atol=1e-12)
    assert along[-1] == pytest.approx(along[-2])


def test_first_step_is_validated():
    for bad in (-0.1, 1.5, math.nan, True):
        with pytest.raises(ConfigError, match="first_step"):
            GAITS["standard"].replace(first_step=bad)


@pytest.mark.parametrize("name", list(GAITS))
def test_support_foot_is_the_stance_and_in_double_support_the_foot_already_down(name):
    """``supports``: exactly one foot at every time; the stance foot in single support; in each
    double support the foot that was down before it (the initial stance: the foot lifting last)."""
    plan = make_plan(GAITS[name].replace(steps=4))
    t = np.arange(-0.5, plan.duration + 0.5, 0.01)
    s = {foot: plan.supports(foot, t) for foot in FEET}
    c = {foot: plan.contacts(foot, t) for foot in FEET}
    assert np.all(s["left"] ^ s["right"])
    for foot in FEET:
        assert np.all(c[foot][s[foot]])  # the support foot is in contact
    fs = plan.footsteps
    assert plan.supports(fs[1].foot, [0.0])[0]  # initial stance: the first swing's other foot
    for prev, step in zip(fs[1:], fs[2:]):  # after each touchdown the previous stance keeps the support ...
        assert plan.supports(prev.foot, [step.t_land + 1e-6])[0]
    for step, nxt in zip(fs[2:], fs[3:]):  # ... until it lifts: then the landed foot has it
        assert plan.supports(step.foot, [nxt.t_lift + 1e-6])[0]


# --- swing-foot references ---------------------------------------------------------------
@pytest.mark.parametrize("name", list(GAITS))
def test_swing_is_continuous_and_matches_its_derivatives(name):
    g = GAITS[name].replace(steps=4)
    plan = make_plan(g, yaw=0.3)
    t = np.arange(-0.5, plan.duration + 0.5, 1e-4)
    # the quintic time law peaks at ds/dt = 1.875 / T_ss
    v_max = 1.875 * (2 * g.step_length + 4 * g.swing_height) / g.single_support
    for foot in FEET:
        p, v, a, _ = plan.foot_references(foot, t)
        jumps = np.linalg.norm(np.diff(p, axis=0), axis=1)
        assert jumps.max() <= v_max * 1e-4 * 1.001
        assert p[:, 2].min() >= 0.0 and p[:, 2].max() <= g.swing_height + 1e-12
        # finite differences at interior swing times
        for f in (f for f in plan.footsteps[2:] if f.foot == foot):
            ts = np.linspace(f.t_lift + 1e-3, f.t_land - 1e-3, 7)
            h = 1e-6
            pp, vp, _, _ = plan.foot_references(foot, ts + h)
            pm, vm, _, _ = plan.foot_references(foot, ts - h)
            _, v0, a0, _ = plan.foot_references(foot, ts)
            np.testing.assert_allclose((pp - pm) / (2 * h), v0, atol=1e-6)
            np.testing.assert_allclose((vp - vm) / (2 * h), a0, atol=1e-5)


@pytest.mark.parametrize("name", list(GAITS))
def test_swing_endpoints_apex_and_fixed_support(name):
    g = GAITS[name].replace(steps=4)
    plan = make_plan(g, yaw=0.3)
    fs = plan.footsteps
    for k, f in enumerate(fs[2:]):
        start, support = fs[k], fs[k + 1]
        p, v, _, yaw = plan.foot_reference(f.foot, f.t_lift)
        np.testing.assert_array_equal(p, start.position)  # leaves the footprint at z = 0
        assert yaw == start.yaw == pytest.approx(0.3)
        p, _, _, _ = plan.foot_reference(f.foot, math.nextafter(f.t_land, -math.inf))
        np.testing.assert_allclose(p, f.position, atol=1e-12)  # reaches the next one at z = 0
        p, v, a, _ = plan.foot_reference(f.foot, f.t_land)
        np.testing.assert_array_equal(p, f.position)
        assert not v.any() and not a.any()
        p, _, _, _ = plan.foot_reference(f.foot, (f.t_lift + f.t_land) / 2)
        assert p[2] == pytest.approx(g.swing_height, abs=1e-14)
        np.testing.assert_allclose(p[:2], (start.position[:2] + f.position[:2]) / 2, atol=1e-14)
        ts = np.linspace(f.t_lift - g.double_support / 2, f.t_land + g.double_support / 2, 50)
        ps, vs, _, _ = plan.foot_references(support.foot, ts)
        np.testing.assert_array_equal(ps, np.broadcast_to(support.position, ps.shape))
        assert not vs.any()


def test_contact_phase_and_steps_completed_agree():
    g = GAITS["short-step"].replace(steps=5)
    plan = make_plan(g)
    t = np.arange(-0.3, plan.duration + 0.5, 0.01)
    completed = [plan.steps_completed(x) for x in t]
    assert completed[0] == 0 and completed[-1] == 5 and np.all(np.diff(completed) >= 0)
    for f_k, f in enumerate(plan.footsteps[2:]):
        assert plan.steps_completed(f.t_land) == f_k + 1
        assert plan.steps_completed(math.nextafter(f.t_land, -math.inf)) == f_k
        before_lift = math.nextafter(f.t_lift, -math.inf)
        assert plan.in_contact(f.foot, before_lift) and not plan.in_contact(f.foot, f.t_lift)
        assert plan.in_contact(f.foot, f.t_land)
        assert not plan.in_contact(f.foot, math.nextafter(f.t_land, -math.inf))
        ph = plan.phase(f.t_lift)
        assert (ph.swing_foot, ph.step, ph.progress, ph.t_phase_end) == (f.foot, f_k, 0.0, f.t_land)
        assert plan.phase(before_lift).support == "double" and plan.phase(f.t_land).support == "double"
    for x in t:
        ph = plan.phase(x)
        assert 0.0 <= ph.progress <= 1.0 and (ph.t_phase_end > x or x >= plan.duration)
        contact = {foot: plan.in_contact(foot, x) for foot in FEET}
        if ph.support == "double":
            assert ph.swing_foot is None and all(contact.values())
        else:
            assert ph.swing_foot != ph.support and contact[ph.support] and not contact[ph.swing_foot]
        for foot in FEET:
            assert (plan.foot_reference(foot, x)[0][2] > 0) <= (not contact[foot])


# --- moving ZMP box ----------------------------------------------------------------------
def inside_hull(points: np.ndarray, hull_points: np.ndarray, tol: float = 1e-9) -> bool:
    eq = ConvexHull(hull_points).equations
    return bool(np.all(points @ eq[:, :2].T + eq[:, 2] <= tol))


def assert_box_in_support_polygon(plan: FootstepPlan, t: np.ndarray) -> None:
    lo, hi = plan.zmp_box(t)
    np.testing.assert_allclose(hi - lo, plan.zmp_box_size(t), atol=1e-12)
    refs = {foot: plan.foot_references(foot, t) for foot in FEET}
    for i, x in enumerate(t):
        corners = box_corners(lo[i], hi[i])
        ph = plan.phase(x)
        if ph.support == "double":
            hull = np.vstack([sole_corners(refs[f][0][i], refs[f][3][i]) for f in FEET])
            assert inside_hull(corners, hull), (x, corners)
        else:
            p, yaw = refs[ph.support][0][i], refs[ph.support][3][i]
            R = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
            local = (corners - p[:2]) @ R
            assert np.all(np.abs(local) <= HALF_SOLE + 1e-12), (x, local)


@pytest.mark.parametrize("box", [(0.06, 0.04), (0.15, 0.09)])  # the second shrinks at yaw 0.3
@pytest.mark.parametrize("name,steps,yaw", PLANS)
def test_box_stays_in_the_support_polygon(name, steps, yaw, box):
    plan = make_plan(GAITS[name].replace(steps=steps), yaw=yaw, box=box)
    assert_box_in_support_polygon(plan, np.arange(-0.2, plan.duration + 0.3, 0.02))


@pytest.mark.parametrize("name", list(GAITS))
def test_box_center_moves_at_the_average_speed_and_settles(name):
    g = GAITS[name].replace(first_step=1.0)
    plan = make_plan(g)
    d, _ = heading_frame(plan)
    fs = plan.footsteps
    t0, t1 = fs[2].t_lift, fs[-1].t_lift  # support phases of the first and last step
    c0, c1 = plan.zmp_reference([t0, t1])
    assert (c1 - c0) @ d / (t1 - t0) == pytest.approx(g.speed, rel=1e-12)
    for k, f in enumerate(fs[2:]):  # single support: centered on the support sole
        np.testing.assert_allclose(plan.zmp_reference([(f.t_lift + f.t_land) / 2])[0], fs[k + 1].position[:2])
    start, end = (fs[0].position[:2] + fs[1].position[:2]) / 2, (fs[-1].position[:2] + fs[-2].position[:2]) / 2
    np.testing.assert_allclose(plan.zmp_reference([-5.0, 0.0])[0], start, atol=1e-15)
    far = np.array([plan.duration, plan.duration + 3.0, 1e6, math.inf])
    np.testing.assert_allclose(plan.zmp_reference(far), np.broadcast_to(end, (4, 2)), atol=1e-15)
    lo, hi = plan.zmp_box(far)
    np.testing.assert_allclose(lo, np.broadcast_to(end - plan.box_size / 2, (4, 2)), atol=1e-15)
    np.testing.assert_allclose(hi, np.broadcast_to(end + plan.box_size / 2, (4, 2)), atol=1e-15)
    c = plan.zmp_reference(plan.sample(-1.0, 1e-3, int((plan.duration + 2.0) / 1e-3)))
    speed_bound = 2 * g.step_length / g.double_support + 0.2 / g.double_support
    assert np.linalg.norm(np.diff(c, axis=0), axis=1).max() <= speed_bound * 1e-3  # continuous


def test_vectorized_and_scalar_versions_agree():
    plan = make_plan(GAITS["standard"].replace(steps=3), yaw=0.3)
    t = np.random.default_rng(0).uniform(-1.0, plan.duration + 1.0, 200)
    for foot in FEET:
        vec = plan.foot_references(foot, t)
        for i, x in enumerate(t):
            p, v, a, yaw = plan.foot_reference(foot, x)
            np.testing.assert_array_equal(p, vec[0][i])
            np.testing.assert_array_equal(v, vec[1][i])
            np.testing.assert_array_equal(a, vec[2][i])
            assert yaw == vec[3][i]
    lo, hi = plan.zmp_box(t)
    for i, x in enumerate(t):
        lo1, hi1 = plan.zmp_box(np.array([x]))
        np.testing.assert_array_equal(lo1[0], lo[i])
        np.testing.assert_array_equal(hi1[0], hi[i])
    np.testing.assert_array_equal(plan.sample(0.5, 0.1, 4), 0.5 + 0.1 * np.arange(4))


@settings(max_examples=25, deadline=None)
@given(
    speed=st.floats(0.0, 0.5),
    step_duration=st.floats(0.4, 1.5),
    ss_ratio=st.floats(0.3, 0.9),
    steps=st.integers(0, 5),
    yaw=st.floats(-math.pi, math.pi),
    stagger=st.floats(-0.1, 0.1),
    first=st.sampled_from(FEET),
)
def test_random_gaits_keep_the_box_supported(speed, step_duration, ss_ratio, steps, yaw, stagger, first):
    g = GaitParams(
        speed=speed,
        step_duration=step_duration,
        single_support=ss_ratio * step_duration,
        steps=steps,
        first_swing=first,
    )
    plan = make_plan(g, yaw=yaw, box=(0.05, 0.03), stagger=stagger)
    assert_box_in_support_polygon(plan, np.linspace(-0.1, plan.duration + 0.1, 120))


@pytest.mark.parametrize("name", list(GAITS))
def test_swing_starts_and_lands_at_rest(name):
    """Zero velocity and acceleration at lift-off and touchdown, as the contact constraint needs."""
    g = GAITS[name].replace(steps=3)
    plan = make_plan(g, yaw=0.0)
    for f in plan.footsteps[2:]:
        for t in (f.t_lift, f.t_land - 1e-9):
            _, v, a, _ = plan.foot_reference(f.foot, t)
            np.testing.assert_allclose(v, 0.0, atol=1e-6)
            np.testing.assert_allclose(a, 0.0, atol=1e-3)


@pytest.mark.parametrize("lead", [0.0, 0.1, 0.25])
def test_swing_with_a_lead_lands_early_and_rests_on_its_footprint(lead):
    """With ``lead`` the time law spans [t_lift, t_land - lead]; the sole then rests on its footprint."""
    g = GAITS["standard"].replace(steps=3)
    plan = make_plan(g, yaw=0.2)
    for f in plan.footsteps[2:]:
        ts = np.linspace(f.t_land - lead, f.t_land, 6)[:-1] if lead else np.array([f.t_land])
        p, v, a, yaw = plan.foot_references(f.foot, ts, lead)
        np.testing.assert_allclose(p, np.broadcast_to(f.position, p.shape), atol=1e-12)
        np.testing.assert_allclose(np.concatenate([v, a]), 0.0, atol=1e-12)
        np.testing.assert_allclose(yaw, f.yaw)
        mid = f.t_lift + (g.single_support - lead) / 2
        p, _, _, _ = plan.foot_references(f.foot, np.array([mid]), lead)
        assert p[0, 2] == pytest.approx(g.swing_height, abs=1e-12)
        p, v, _, _ = plan.foot_references(f.foot, np.array([f.t_land - lead - 0.05]), lead)
        assert p[0, 2] > 1e-4 and v[0, 2] < 0.0  # still descending 50 ms before it
        assert not plan.in_contact(f.foot, f.t_land - 1e-6) and plan.in_contact(f.foot, f.t_land)
    for bad in (-0.01, g.single_support, math.nan):
        with pytest.raises(ValueError, match="lead"):
            plan.foot_references("left", np.array([1.0]), bad)


def test_swing_time_law_cubic():
    with pytest.raises(ConfigError, match=r"swing_time_law must be one of \['quintic', 'cubic'\]"):
        GAITS["standard"].replace(swing_time_law="linear")
    gait = GAITS["standard"].replace(steps=2, swing_time_law="cubic")
    plan = FootstepPlan(gait, (0.0, 0.1, 0.0), (0.0, -0.1, 0.0), 0.2, 0.08, (0.1, 0.05))
    step = plan.footsteps[3]
    T = gait.single_support
    mid = step.t_lift + T / 2
    pos, vel, _, _ = plan.foot_references(step.foot, np.array([step.t_lift, mid, step.t_land]))
    start = plan.footsteps[1].position if step.foot == plan.footsteps[1].foot else plan.footsteps[0].position
    travel = step.position[0] - start[0]
    np.testing.assert_allclose(pos[1, 0], start[0] + travel / 2)  # s(1/2) = 1/2
    np.testing.assert_allclose(vel[1, 0], 1.5 * travel / T)  # peak speed 1.5x the mean (quintic: 1.875x)
    np.testing.assert_allclose(vel[[0, 2], 0], 0.0, atol=1e-12)


@pytest.mark.parametrize(
    "field,value",
    [("speed", 1e300), ("step_duration", 1e6), ("steps", 100_000_000), ("swing_height", 10.0), ("com_height", 50.0)],
)
def test_gait_params_built_directly_keep_to_the_physical_bounds(field, value):
    """The API's GaitParams checks jismpc.bounds as the command line does (issue 29: one place defines them)."""
    kw = dict(speed=0.3, step_duration=1.0, single_support=0.7)
    if field == "step_duration":
        kw["single_support"] = 0.7 * value
    kw[field] = value
    with pytest.raises(ConfigError, match=field):
        GaitParams(**kw)
