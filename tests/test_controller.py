"""Both controllers implement jismpc.control.controller.Controller, and status() counts what their steps did."""

from __future__ import annotations

import numpy as np
import pytest

from jismpc.app.walk_plan import make_plan
from jismpc.control.controller import Controller, ControllerStatus
from jismpc.control.ismpc import ISMPC
from jismpc.control.mpc import JISMPC, MPCParams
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
