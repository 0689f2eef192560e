"""Both controllers implement jismpc.control.controller.Controller, and status() counts what their steps did."""

from __future__ import annotations

import numpy as np
import pytest

from jismpc.app.walk_plan import make_plan
from jismpc.control.controller import Controller, ControllerStatus
from jismpc.control.ismpc import ISMPC
from jismpc.control.mpc import JISMPC, MPCParams
from jismpc.errors import ConfigError
from jismpc.model.robot import Robot
from jismpc.plan.footstep_plan import GAITS


@pytest.fixture(scope="module")
def robot():
    return Robot("g1")


@pytest.mark.parametrize("kind", ["jis", "is"])
def test_controllers_implement_the_protocol_and_count_their_steps(robot, kind):
    plan = make_plan(robot, GAITS["standard"].replace(steps=2))
    ctrl = JISMPC(robot, plan, MPCParams.for_robot(robot)) if kind == "jis" else ISMPC(robot, plan)
    assert isinstance(ctrl, Controller)
    before = ctrl.status()
    assert isinstance(before, ControllerStatus) and before.iterations == 0 and before.qp_failures == 0
    q, v = robot.q0.copy(), np.zeros(robot.nv)
    for k in range(3):
        out = ctrl.step(0.01 * k, q, v)
        assert out.ok
        q, v = robot.integrate(q, v, out.nu_dot, 0.01)
    after = ctrl.status()
    assert after.iterations == 3 and after.qp_failures == 0 and after.fallbacks == 0
    assert set(after.settings) == {"qp_solver", "zmp_height", "heel_off"}
    groups = ctrl.row_groups()
    assert groups is None if kind == "is" else "joint limits at node 1" in groups


@pytest.mark.parametrize("kind", ["jis", "is"])
def test_reset_starts_over_as_a_new_controller_on_the_loops_clock(robot, kind):
    """After walking, reset(q0, 0, plan, t=T) and steps at T + t give what a fresh controller gives at the plan's
    time (T + t) - T (the same float: at a node on a phase change, 0.0999999999999996 and 0.1 differ)."""
    plan = make_plan(robot, GAITS["standard"].replace(steps=1))
    make = (lambda: JISMPC(robot, plan)) if kind == "jis" else (lambda: ISMPC(robot, plan))
    used, fresh = make(), make()
    q, v = robot.q0.copy(), np.zeros(robot.nv)
    for k in range(60):  # into the first single support
        out = used.step(0.01 * k, q, v)
        q, v = robot.integrate(q, v, out.nu_dot, 0.01)
    used.reset(robot.q0, np.zeros(robot.nv), plan, t=7.25)
    assert used.status().iterations == 0 and used.status().qp_failures == 0
    q, v = robot.q0.copy(), np.zeros(robot.nv)
    for k in range(40):
        a, b = used.step(7.25 + 0.01 * k, q, v), fresh.step((7.25 + 0.01 * k) - 7.25, q, v)
        assert np.allclose(a.nu_dot, b.nu_dot, rtol=0, atol=1e-9), k
        q, v = robot.integrate(q, v, b.nu_dot, 0.01)


def test_reset_refuses_a_plan_away_from_the_soles_and_bad_states(robot):
    plan = make_plan(robot, GAITS["standard"].replace(steps=1))
    mpc = JISMPC(robot, plan)
    q, v = robot.q0.copy(), np.zeros(robot.nv)
    moved = q.copy()
    moved[0] += 0.1  # the robot 10 cm ahead of the plan's soles
    with pytest.raises(ConfigError, match=r"sole stands at .* 0\.100 m"):
        mpc.reset(moved, v, plan)
    mpc.reset(moved, v, make_plan(robot, GAITS["standard"].replace(steps=1), q=moved))  # a plan from there
    bad = q.copy()
    bad[9] = np.nan
    for args, word in (((bad, v), "q"), ((q, v[:-1]), "v"), ((q, v, "plan"), "plan"), ((q, v, plan, np.inf), "t")):
        with pytest.raises(ConfigError, match=word):
            mpc.reset(*args)


def test_a_walk_that_stopped_restarts_on_a_plan_from_where_it_stands(robot):
    """Ideal loop: a 3-step walk (one 0.3 m stride between a step in place and the close), then reset onto
    a new one made from the measured soles; the second walk ends where its plan puts it, no failed QP."""
    from jismpc.sim.ideal import IdealLoop

    gait = GAITS["standard"].replace(steps=3)
    plan = make_plan(robot, gait)
    mpc, sim = JISMPC(robot, plan), IdealLoop(robot)
    dt, t = mpc.params.control_dt, 0.0
    for leg in range(2):
        if leg:
            q, v = sim.state()
            plan = make_plan(robot, gait, q=q)
            mpc.reset(q, v, plan, t=t)
        t_start = t
        while t < t_start + plan.duration - 1e-9:
            q, v = sim.state()
            sim.step(mpc.step(t, q, v).nu_dot)
            t += dt
        assert mpc.failures == 0 and not sim.fallen()
        assert plan.steps_completed(t - t_start) == 3
    q, _ = sim.state()
    feet = robot.sole_placements(q)
    for step in plan.footsteps[-2:]:
        pos = feet["lf" if step.foot == "left" else "rf"][0]
        # the ideal loop lands a 0.3 m stride 11-14 mm off its footprint (docs/walking-region.md, section 18)
        assert np.linalg.norm(pos[:2] - step.position[:2]) < 0.015, (step.foot, pos, step.position)
    assert plan.footsteps[-1].position[0] > 0.58  # two walks of one 0.3 m stride each
