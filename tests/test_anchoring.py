"""The anchored prediction: (8)'s sensitivities about the auxiliary trajectory's exact task values.

At the linearization point (w = the shifted previous plan) every row of the anchored QP predicts what the
auxiliary trajectory itself does (forward kinematics along it); the paper's (8) does not, by centimetres on
G1's fast gait. And it is what stops the paper's weights diverging there (docs/walking-region.md)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from jismpc.app.run import WalkConfig, make_controller, make_plan, walk
from jismpc.control import anchoring
from jismpc.control.mpc import MPCParams
from jismpc.errors import ConfigError
from jismpc.model.robot import Robot
from jismpc.plan.footstep_plan import GAITS
from jismpc.sim.ideal import IdealLoop

PAPER = {
    "w_acc": 1e-4,
    "w_feet": 500.0,
    "w_feet_vel": 0.0,
    "w_torso": 1e-2,
    "w_com_height": 1.0,
    "w_l": (1e-4, 1e-4, 1.0),
}  # MPCParams' defaults: the paper's weights in place of G1's preset
FAST = dict(speed=0.4, step_duration=0.8, single_support=0.56)


@pytest.fixture(scope="module")
def robot():
    return Robot("g1")


def _walk_to(robot, t_end: float, prediction: str):
    """G1's 0.4 m/s gait in the ideal loop up to ``t_end``, DAQP on the condensed QP: the controller and state."""
    config = WalkConfig(
        gait_overrides=dict(FAST, steps=4),
        simulator="ideal",
        mpc_overrides={**PAPER, "qp_solver": "daqp", "prediction": prediction},
    )
    plan = make_plan(robot, config.gait_params())
    ctrl = make_controller(config, robot, plan)
    sim = IdealLoop(robot)
    sim.reset()
    while sim.time < t_end - 1e-9:
        q, v = sim.state()
        out = ctrl.step(sim.time, q, v)
        assert out.ok
        sim.step(out.nu_dot)
    return ctrl, sim


def _exact_along_aux(robot, ctrl, q, v):
    """Sole poses/velocities and the CoM at nodes k+1..k+C along the auxiliary trajectory, by forward kinematics."""
    p, w = ctrl.params, ctrl._w_shift
    qq, vv, out = q.copy(), v.copy(), []
    for i in range(p.C):
        qq = pin.integrate(robot.model, qq, vv * p.delta + w[i] * p.delta**2 / 2)
        vv = vv + w[i] * p.delta
        out.append((qq.copy(), vv.copy()))
    return robot.linearize(np.array([a for a, _ in out]), np.array([b for _, b in out]))


@pytest.mark.parametrize("prediction", ["anchored", "paper"])
def test_rows_at_the_linearization_point_are_the_auxiliary_trajectory(robot, prediction):
    """Mid-swing on the fast gait: the contact rows (17) of the support foot and the DCM row (15) evaluated at
    w = w_bar give the auxiliary trajectory's own sole velocity/pose error and DCM. Anchored: to 1e-9; the
    paper's (8): off by more than 1 mm/s somewhere in the horizon."""
    ctrl, sim = _walk_to(robot, 2.1, prediction)
    q, v = sim.state()
    out = ctrl.step(sim.time, q, v, keep_qp=True)
    qp, p, C = out.qp, ctrl.params, ctrl.params.C
    w_bar = ctrl._w_shift.reshape(-1)
    exact = _exact_along_aux(robot, ctrl, q, v)
    # the DCM at k+C, x_c + xdot_c / eta: the stability row says Phi_u (J w + d) + phi = tail
    a, b = ctrl._blocks["stability"]
    dcm = exact.com[-1, :2] + exact.com_vel[-1, :2] / ctrl.eta
    tail = ctrl.feas.tail_weights @ ctrl._last[6]["z_ref"][C : p.H + 1]
    predicted_dcm = tail - (qp.lo[a:b] - qp.A[a:b] @ w_bar)
    # the stance foot's (17), v_sole + lambda e, at the nodes it is held in its current contact
    foot = "right" if ctrl._last[6]["hard"]["right"][1] else "left"
    tag = {"left": "lf", "right": "rf"}[foot]
    held = np.cumprod(ctrl._last[6]["hard"][foot][1:]).astype(bool)
    assert held.sum() >= 3
    a, b = ctrl._blocks[f"contact_{foot}"]
    lhs = (qp.A[a:b] @ w_bar - qp.lo[a:b]).reshape(C, 6)  # the row's predicted v + lambda e at w_bar
    x, y, yaw = ctrl._anchors[foot]  # where (17) holds the sole: where it first was down in this contact
    errors = anchoring.sole_poses(getattr(exact, f"{tag}_pos"), getattr(exact, f"{tag}_rot"), np.full(C, yaw))
    errors[:, :3] -= (x, y, -p.contact_press)
    rows = anchoring.velocities(getattr(exact, f"{tag}_J"), exact.v) + ctrl._contact_gains.reshape(C, 6) * errors
    if prediction == "anchored":
        np.testing.assert_allclose(predicted_dcm, dcm, atol=1e-9)
        np.testing.assert_allclose(lhs[held], rows[held], atol=1e-9)
    else:
        assert max(np.abs(predicted_dcm - dcm).max(), np.abs(lhs[held] - rows[held]).max()) > 1e-4


def test_defect_is_zero_for_a_task_the_double_integrator_predicts_exactly():
    """A task linear in the joints (J constant, no drift) is predicted exactly by (8): no defect."""
    C, nv, delta = 10, 4, 0.1
    from jismpc.reference import free_evolution, prediction_matrices

    Psi, _ = prediction_matrices(C, delta)
    rng = np.random.default_rng(0)
    J = np.repeat(rng.normal(size=(1, 2, nv)), C, axis=0)
    w, q0, v0 = rng.normal(size=(C, nv)), rng.normal(size=nv), rng.normal(size=nv)
    q, v, exact = q0.copy(), v0.copy(), []
    for i in range(C):
        q, v = q + v * delta + w[i] * delta**2 / 2, v + w[i] * delta
        exact.append(J[0] @ q)
    free, _ = free_evolution(J[0] @ q0, J[0] @ v0, C, delta)
    np.testing.assert_allclose(anchoring.defect(Psi, J, np.zeros((C, 2)), w, free, np.array(exact)), 0.0, atol=1e-12)


def test_an_unknown_prediction_is_a_clear_error():
    with pytest.raises(ConfigError, match="prediction"):
        MPCParams(prediction="exact")


@pytest.mark.parametrize("prediction,walks", [("anchored", True), ("paper", False)])
def test_paper_weights_walk_the_fast_gait_only_anchored(prediction, walks):
    """G1, 0.4 m/s x 0.8 s, the paper's weights, the ideal loop: the paper's (8) diverges at the first full
    stride (QP failures, a fall); anchored, it walks all 4 steps with no failure and lands on the plan."""
    config = WalkConfig(
        gait_overrides=dict(FAST, steps=4),
        simulator="ideal",
        diagnose_failure=False,
        mpc_overrides={**PAPER, "qp_solver": "daqp", "prediction": prediction},
    )
    s = walk(config).summary
    if walks:
        assert not s["fell"] and s["qp_failures"] == 0 and s["steps_completed"] == 4
        assert all(r["touchdown_s"] is not None and r["landing_error_m"] < 0.03 for r in s["swings"])
    else:
        assert s["fell"] or s["qp_failures"] > 0


def test_anchored_standard_gait_from_rest(robot):
    """The standard gait's first second from rest: anchoring changes nothing at rest (the aux is exact there)
    and the QPs stay solvable; the feet stay put in the initial double support."""
    plan = make_plan(robot, GAITS["standard"].replace(steps=2))
    from jismpc.control.mpc import JISMPC

    ctrl = JISMPC(robot, plan, MPCParams(prediction="anchored", qp_solver="daqp"))
    sim = IdealLoop(robot)
    sim.reset()
    for _ in range(50):
        q, v = sim.state()
        out = ctrl.step(sim.time, q, v)
        assert out.ok
        sim.step(out.nu_dot)
    soles = robot.sole_placements(sim.state()[0])
    start = robot.sole_placements(robot.q0)
    for tag in ("lf", "rf"):
        assert np.linalg.norm(soles[tag][0] - start[tag][0]) < 1e-3


@pytest.mark.slow
def test_paper_weights_anchored_walk_the_fast_gait_in_dart():
    """The same gait in DART, 8 steps: walks with no QP failure, the measured ZMP inside the soles, every
    swing landed near its footprint (G1's preset falls here in its second step; docs/walking-region.md)."""
    config = WalkConfig(
        gait_overrides=dict(FAST, steps=8),
        diagnose_failure=False,
        mpc_overrides={**PAPER, "qp_solver": "daqp", "prediction": "anchored"},
    )
    s = walk(config).summary
    assert not s["fell"] and s["qp_failures"] == 0 and s["steps_completed"] == 8
    assert s["max_zmp_violation_m"] < 0.005
    assert all(r["touchdown_s"] is not None and r["landing_error_m"] < 0.05 for r in s["swings"])
