"""The ZMP box of (10) in the feet's frames: the plan's turned box (FootstepPlan.zmp_box_turned) against hand-computed
corners, its rows in the condensed QP (jismpc.control.zmp_rows.turned_box_rows), and a turning
walk whose ZMP stays in the turned box."""

from __future__ import annotations

import math

import numpy as np
import pytest

from jismpc.app.walk_plan import make_plan
from jismpc.control.mpc import JISMPC, MPCParams
from jismpc.control.zmp_rows import turned_box_rows
from jismpc.model.robot import Robot
from jismpc.plan.footstep_plan import GAITS, FootstepPlan

# G1's box (0.1 x 0.065 m) about a support sole at (0.1, 0.2) turned 0.4 rad: its corners by hand, world frame,
# center + R(0.4) (+-0.05, +-0.0325); cos 0.4 = 0.921061, sin 0.4 = 0.389418
CORNERS = {
    (+1, +1): (0.1 + 0.046053 - 0.012656, 0.2 + 0.019471 + 0.029934),
    (-1, +1): (0.1 - 0.046053 - 0.012656, 0.2 - 0.019471 + 0.029934),
    (-1, -1): (0.1 - 0.046053 + 0.012656, 0.2 - 0.019471 - 0.029934),
    (+1, -1): (0.1 + 0.046053 + 0.012656, 0.2 + 0.019471 - 0.029934),
}


CORNER_SIGNS = ((1, 1), (-1, 1), (-1, -1), (1, -1))


def _turned_plan() -> FootstepPlan:
    """The first step's support is the left sole, at (0.1, 0.2) turned 0.4 rad (the right one beside it)."""
    gait = GAITS["standard"].replace(steps=2)
    prints = [(0.12, -0.02, 0.4, "right"), (0.1, 0.2, 0.4, "left"), (0.2, 0.0, 0.4, "right"), (0.18, 0.22, 0.4, "left")]
    return FootstepPlan.from_footsteps(gait, prints, 0.2, 0.075, (0.1, 0.065), 0.005)


def test_the_turned_box_has_the_hand_computed_corners():
    plan = _turned_plan()
    t = np.array([plan.footsteps[2].t_lift + 0.3])  # single support on the left sole
    psi, lo, hi = plan.zmp_box_turned(t)
    assert psi[0] == pytest.approx(0.4, abs=1e-12)
    assert plan.zmp_reference(t)[0] == pytest.approx((0.1, 0.2), abs=1e-12)
    c, s = math.cos(0.4), math.sin(0.4)
    for (i, j), corner in CORNERS.items():
        local = np.array([c * corner[0] + s * corner[1], c * corner[1] - s * corner[0]])  # R^T corner
        np.testing.assert_allclose(local, [(lo, hi)[i > 0][0, 0], (lo, hi)[j > 0][0, 1]], atol=1e-6)
    # the world-aligned box of the region (18) holds the turned box's center, inside the sole
    w_lo, w_hi = plan.zmp_box(t)
    assert np.all(w_lo[0] < (0.1, 0.2)) and np.all((0.1, 0.2) < w_hi[0])


def test_rows_hold_the_corners_on_their_bounds_and_refuse_a_point_outside():
    """turned_box_rows with the ZMP = w (P_z = I): each hand-computed corner puts two rows exactly on their bounds."""
    plan = _turned_plan()
    C = 4
    t = plan.footsteps[2].t_lift + 0.3 + 0.0 * np.arange(C)
    box = plan.zmp_box_turned(t)
    A, lo, hi = turned_box_rows(np.eye(2 * C), np.zeros(2 * C), box)
    for (i, j), corner in CORNERS.items():
        w = np.concatenate([np.full(C, corner[0]), np.full(C, corner[1])])
        rows = A @ w
        assert np.all(rows >= lo - 1e-6) and np.all(rows <= hi + 1e-6)
        np.testing.assert_allclose(rows[:C], (lo, hi)[i > 0][:C], atol=1e-6)  # along the sole
        np.testing.assert_allclose(rows[C:], (lo, hi)[j > 0][C:], atol=1e-6)  # across it
    # a point 1 cm beyond the sole's toe edge of the box, in the box's x direction, is outside
    out = np.array([0.1 + 0.06 * math.cos(0.4), 0.2 + 0.06 * math.sin(0.4)])
    rows = A @ np.concatenate([np.full(C, out[0]), np.full(C, out[1])])
    assert np.all(rows[:C] > hi[:C] + 0.009)
    # (0.045, 0.03) m from the center is inside the world-aligned box of the same size, outside the turned one:
    # along the sole 0.921 * 0.045 + 0.389 * 0.03 = 0.0531 > 0.05
    rows = A @ np.concatenate([np.full(C, 0.1 + 0.045), np.full(C, 0.2 + 0.03)])
    assert np.all(rows[:C] > hi[:C] + 0.003)


def test_at_yaw_zero_the_rows_are_the_world_aligned_ones():
    rng = np.random.default_rng(0)
    C, n = 5, 7
    P, p = rng.normal(size=(2 * C, n)), rng.normal(size=2 * C)
    lo, hi = rng.normal(size=(C, 2)), rng.normal(size=(C, 2)) + 3
    A, l, h = turned_box_rows(P, p, (np.zeros(C), lo, hi))
    assert np.array_equal(A, P) and np.array_equal(l, lo.T.reshape(-1) - p) and np.array_equal(h, hi.T.reshape(-1) - p)


@pytest.fixture(scope="module")
def robot():
    return Robot("g1")


def test_a_turning_walk_keeps_its_zmp_in_the_turned_box(robot):
    """G1, ideal loop, 0.25 rad a step: at every iteration the solution's ZMP at k is inside the box turned by the
    plan's yaw there (10 um), and the box turns (its yaw reaches 0.5 rad)."""
    plan = make_plan(robot, GAITS["standard"].replace(steps=4), (0.05, 0.0, 0.25))
    params = MPCParams.for_robot(robot)
    mpc = JISMPC(robot, plan, params)
    q, v, dt = robot.q0.copy(), np.zeros(robot.nv), params.control_dt
    turned = 0.0
    for k in range(int(round(plan.duration / dt))):
        out = mpc.step(k * dt, q, v)
        assert out.ok, k
        psi, lo, hi = plan.zmp_box_turned(np.array([k * dt]))
        c, s = math.cos(psi[0]), math.sin(psi[0])
        z = out.zmp_pred
        local = np.array([c * z[0] + s * z[1], c * z[1] - s * z[0]])
        assert np.all(local >= lo[0] - 1e-5) and np.all(local <= hi[0] + 1e-5), (k, local, lo, hi)
        turned = max(turned, abs(psi[0]))
        q, v = robot.integrate(q, v, out.nu_dot, dt)
    assert turned == pytest.approx(0.5, abs=1e-9)
    # the contact constraint (17) holds each sole on its turned footprint: its corners where the footprint's are,
    # (x, y) + (+-L/2 cos psi -+ W/2 sin psi, +-L/2 sin psi +- W/2 cos psi), within 8 mm (the landing's own error:
    # 5.2 mm at the presets' weights of session 23, under 5 before)
    L, W = robot.sole_length, robot.sole_width
    soles = robot.sole_placements(q)
    for step in plan.footsteps[-2:]:
        x, y, psi = step.position[0], step.position[1], step.yaw
        c, s = math.cos(psi), math.sin(psi)
        by_hand = [(x + a * L / 2 * c - b * W / 2 * s, y + a * L / 2 * s + b * W / 2 * c) for a, b in CORNER_SIGNS]
        pos, R = soles["lf" if step.foot == "left" else "rf"]
        placed = [pos[:2] + R[:2, :2] @ (a * L / 2, b * W / 2) for a, b in CORNER_SIGNS]
        assert abs(psi) == pytest.approx(0.5)
        np.testing.assert_allclose(placed, by_hand, atol=8e-3, err_msg=step.foot)


def test_the_ismpc_lip_keeps_its_zmp_samples_in_the_turned_box(robot):
    """IS-MPC's LIP QP over a turned support (0.4 rad): Z = x_z^k + D U at the samples inside R(psi) box."""
    from jismpc.control.lip import LIPMPC

    plan = _turned_plan()
    lip = LIPMPC(10, 20, 0.1, robot.com_height)
    t = 0.0  # at rest: the box (turned 0.4 rad) held between the feet, then sliding toward the left sole
    hz = lip.horizon(plan, t)
    s0 = np.array([[0.11, 0.09], [0.0, 0.0], [0.11, 0.09]])  # at rest over the feet: CoM, velocity, ZMP (x, y columns)
    sol = lip.solve(s0, hz, np.zeros((10, 2)))
    assert sol.sol.ok
    Z = s0[2] + hz.D @ sol.U
    psi, lo, hi = hz.box
    assert np.ptp(psi) == 0.0 and psi[0] == pytest.approx(0.4)
    local = np.stack([np.cos(psi) * Z[:, 0] + np.sin(psi) * Z[:, 1], np.cos(psi) * Z[:, 1] - np.sin(psi) * Z[:, 0]], 1)
    assert np.all(local >= lo - 1e-5) and np.all(local <= hi + 1e-5)


def test_a_runs_log_holds_the_turned_box_and_the_replay_draws_it(tmp_path):
    """log.csv's zmp_box_yaw/length/width are the plan's turned box at each step; the replay's box turns."""
    from jismpc.app.replay import ReplayStyle, write_replay
    from jismpc.app.run import WalkConfig, walk

    result = walk(
        WalkConfig(footsteps=(0.05, 0.0, 0.25), gait_overrides={"steps": 3}, simulator="ideal"), tmp_path / "run"
    )
    log, summary = result.log, result.summary
    assert summary["qp_failures"] == 0
    yaw = np.asarray(log["zmp_box_yaw"])
    assert yaw.max() == pytest.approx(0.25) and yaw.min() == 0.0
    np.testing.assert_allclose(log["zmp_box_length"], summary["zmp_box_size"][0], atol=1e-12)
    np.testing.assert_allclose(log["zmp_box_width"], summary["zmp_box_size"][1], atol=1e-12)
    from test_replay import _commands  # the replay tests' reader of meshcat's recorded commands

    page = write_replay(tmp_path / "run", ReplayStyle(fps=5)).read_text(encoding="utf-8")
    box = _commands(page)["set_animation"]["/meshcat/run/zmp_box"]
    _, quats = box["quaternion"]  # (x, y, z, w) per frame: a turn about z by the box's yaw
    turned = 2 * np.arctan2(quats[:, 2], quats[:, 3])
    assert turned.max() == pytest.approx(0.25, abs=1e-6) and np.abs(quats[:, :2]).max() < 1e-12
    np.testing.assert_allclose(box["scale"][1][:, :2], np.broadcast_to(summary["zmp_box_size"], (len(quats), 2)))
