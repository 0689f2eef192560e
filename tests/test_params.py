"""MPCParams.for_robot: the controller's parameters are the robot preset's, with the caller's overrides on top."""

import pytest

from jismpc.app.run import make_plan
from jismpc.control.mpc import JISMPC, MPCParams
from jismpc.errors import ConfigError
from jismpc.model.robot import ROBOTS, Robot
from jismpc.plan.footstep_plan import GAITS


@pytest.fixture(scope="module")
def g1():
    return Robot("g1")


def test_for_robot_takes_the_preset_weights(g1):
    preset = ROBOTS["g1"].mpc
    params = MPCParams.for_robot(g1)
    assert preset, "G1's preset sets MPC weights"
    for name, value in preset.items():
        if name != "heel_off":
            assert getattr(params, name) == value, name
    assert params != MPCParams(), "the preset differs from the paper's weights"


def test_overrides_win_over_the_preset(g1):
    params = MPCParams.for_robot(g1, w_acc=3e-3, track="zmp")
    assert params.w_acc == 3e-3 and params.track == "zmp"
    assert params.w_feet == ROBOTS["g1"].mpc["w_feet"]


def test_unknown_override_is_an_error(g1):
    with pytest.raises(ConfigError, match=r"unknown \['no_such_weight'\]; valid: .*'w_acc'"):
        MPCParams.for_robot(g1, no_such_weight=1.0)
    with pytest.raises(ConfigError):
        MPCParams.for_robot(g1, w_acc=-1.0)


def test_controller_default_is_the_robots_preset(g1):
    plan = make_plan(g1, GAITS["standard"].replace(steps=1))
    assert JISMPC(g1, plan).params == MPCParams.for_robot(g1)
    assert JISMPC(g1, plan, MPCParams()).params == MPCParams()


def test_a_simulated_walk_has_no_deadline_unless_asked(g1, monkeypatch):
    """run.walk's loop waits for the controller (WalkConfig.deadline_ms = 0), whatever MPCParams' default is;
    a deadline is asked for by WalkConfig (or overridden by the caller's MPCParams fields)."""
    from jismpc.app.run import WalkConfig, make_controller, make_plan

    monkeypatch.setenv("JISMPC_DEADLINE_MS", "8")
    assert MPCParams().deadline_ms == 8.0  # the API's default: a real-time loop's
    plan = make_plan(g1, WalkConfig().gait_params())
    assert make_controller(WalkConfig(), g1, plan).params.deadline_ms == 0.0
    assert make_controller(WalkConfig(deadline_ms=5.0), g1, plan).params.deadline_ms == 5.0
    assert (
        make_controller(WalkConfig(deadline_ms=5.0, mpc_overrides={"deadline_ms": 3.0}), g1, plan).params.deadline_ms
        == 3.0
    )
    for bad in (-1.0, float("nan"), 1e4, True, "8"):
        with pytest.raises(ConfigError, match="deadline_ms"):
            WalkConfig(deadline_ms=bad)
    with pytest.raises(ConfigError, match="IS-MPC baseline has no deadline"):
        WalkConfig(controller="is", deadline_ms=8.0)
