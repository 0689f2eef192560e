"""JIS-MPC: its QP is the paper's, OSQP's answer is the QP's exact answer, and it walks (kinematically)."""

from __future__ import annotations

import numpy as np
import pytest

from jismpc.app.run import make_plan
from jismpc.control.mpc import JISMPC, MPCParams
from jismpc.control.qp import solve_active_set
from jismpc.model.robot import Robot
from jismpc.plan.footstep_plan import GAITS

DT = 0.01


@pytest.fixture(scope="module")
def robot():
    return Robot("g1")


@pytest.fixture(scope="module", params=["daqp", "osqp"])
def rollout(robot, request):
    """Open-loop kinematic rollout of the standard gait (2 steps), re-planning every 10 ms, with
    the default solver and with OSQP (ADMM: exact only where it polishes)."""
    plan = make_plan(robot, GAITS["standard"].replace(steps=2))
    mpc = JISMPC(robot, plan, MPCParams(qp_solver=request.param))
    q, v = robot.q0.copy(), np.zeros(robot.nv)
    record = dict(t=[], q=[], v=[], out=[])
    for k in range(int(round(plan.duration / DT))):
        t = k * DT
        out = mpc.step(t, q, v, keep_qp=(k % 40 == 0))
        record["t"].append(t)
        record["q"].append(q)
        record["v"].append(v)
        record["out"].append(out)
        q, v = robot.integrate(q, v, out.nu_dot, DT)
    record["q_end"], record["plan"], record["mpc"] = q, plan, mpc
    return record


def test_rollout_walks_the_plan(robot, rollout):
    plan, mpc = rollout["plan"], rollout["mpc"]
    assert mpc.failures == 0
    qs = np.array(rollout["q"] + [rollout["q_end"]])
    lin = robot.linearize(qs, np.zeros((len(qs), robot.nv)))
    times = np.array(rollout["t"] + [rollout["t"][-1] + DT])
    for foot, pos in (("left", lin.lf_pos), ("right", lin.rf_pos)):
        for step in (f for f in plan.footsteps[2:] if f.foot == foot):
            k = int(np.searchsorted(times, step.t_land + 0.3))  # after the landing has settled
            assert np.linalg.norm(pos[k] - step.position) < 0.01, (foot, step.t_land, pos[k], step.position)
        # a support foot stays still: once settled (0.3 s after touchdown, the landing velocity
        # decays through the nodes of (17)), it moves less than 2 mm over its contact interval
        contact = np.array([plan.in_contact(foot, t) for t in times])
        starts = np.flatnonzero(np.diff(contact.astype(int)) == 1) + 1
        for a, b in zip(np.r_[0, starts], np.r_[np.flatnonzero(np.diff(contact.astype(int)) == -1) + 1, len(times)]):
            seg = pos[a + (30 if a else 0) : b]
            if len(seg):
                assert np.ptp(seg, axis=0).max() < 2e-3, (foot, times[a], np.ptp(seg, axis=0))
    end = plan.footsteps[-2].position[:2] / 2 + plan.footsteps[-1].position[:2] / 2
    assert np.linalg.norm(lin.com[-1, :2] - end) < 0.02  # ends over its feet
    assert np.abs(robot.base_rpy(rollout["q_end"])[:2]).max() < 0.1  # upright


def test_predicted_zmp_in_box_and_joint_limits_hold(robot, rollout):
    for out in rollout["out"]:
        lo, hi = out.zmp_box
        assert np.all(out.zmp_pred >= lo - 1e-4) and np.all(out.zmp_pred <= hi + 1e-4)
    qj = np.array([q[7:] for q in rollout["q"]])
    # (the rows bound the joints at the prediction nodes, delta apart; the 10 ms steps in between
    # overshoot by at most 0.6 mrad, measured, on the ankle roll)
    assert np.all(qj >= robot.q_min - 1e-3) and np.all(qj <= robot.q_max + 1e-3)


def test_solutions_satisfy_the_qp_constraints(rollout):
    recorded = [out for out in rollout["out"] if out.qp is not None]
    assert len(recorded) >= 5
    for out in recorded:
        x = out.w.reshape(-1)
        viol = out.qp.block_violation(x)
        scale = 1.0 + np.abs(out.qp.A @ x).max()
        assert max(viol.values()) < 1e-4 * scale, viol


def test_applied_accelerations_match_an_exact_solve(robot, rollout):
    """The first-step nu_dot against the exact optimum (an active-set solve of the same QP).

    Tolerances: 1e-6 relative for DAQP (an active-set solver: exact) and for OSQP where its polishing succeeded (most
    solves), 5e-2 for OSQP otherwise (ADMM's eps-accuracy).
    """
    nv = robot.nv
    admm = rollout["mpc"].params.qp_solver == "osqp"
    recorded = [o for o in rollout["out"] if o.qp is not None]
    exact_ones = 0
    for out in recorded:
        x = out.w.reshape(-1)
        exact = solve_active_set(out.qp, x)
        assert out.qp.violation(exact).max() < 1e-7 * (1 + np.abs(out.qp.A @ exact).max())
        err = np.linalg.norm(x[:nv] - exact[:nv]) / (1e-3 + np.linalg.norm(exact[:nv]))
        sharp = out.polished or not admm
        assert err < (1e-6 if sharp else 5e-2), (out.polished, err)
        assert out.qp.objective(exact) <= out.qp.objective(x) + 1e-9 * (1 + abs(out.qp.objective(x)))
        exact_ones += sharp
    assert exact_ones >= 0.7 * len(recorded)


def test_qp_has_every_term_of_the_paper(robot, rollout):
    out = next(o for o in rollout["out"] if o.qp is not None)
    C, nv, nj = 10, robot.nv, robot.nj
    names = out.qp.row_names
    assert names == ("stability", "zmp", "contact_left", "contact_right", "joint_limits")
    sizes = {n: b - a for n, (a, b) in zip(names, out.qp.blocks)}
    assert sizes == {
        "stability": 2,
        "zmp": 2 * C,
        "contact_left": 6 * C,
        "contact_right": 6 * C,
        "joint_limits": C * nj,
    }
    assert out.qp.n == C * nv
    # the stability rows are equalities; the Hessian is symmetric positive definite
    a, b = out.qp.blocks[0]
    np.testing.assert_array_equal(out.qp.lo[a:b], out.qp.hi[a:b])
    np.testing.assert_allclose(out.qp.H, out.qp.H.T, atol=1e-9)
    assert np.linalg.eigvalsh(out.qp.H).min() > 0


def test_joint_limits_option_and_zmp_tracking_option(robot):
    plan = make_plan(robot, GAITS["standard"].replace(steps=1))
    free = JISMPC(robot, plan, MPCParams(joint_limits=False))
    assert "joint_limits" not in free._blocks
    zmp = JISMPC(robot, plan, MPCParams(track="zmp"))
    out = zmp.step(0.0, robot.q0, np.zeros(robot.nv))
    assert out.ok


def test_bad_inputs_are_clear_errors(robot):
    plan = make_plan(robot, GAITS["standard"].replace(steps=1))
    mpc = JISMPC(robot, plan)
    v = np.zeros(robot.nv)
    with pytest.raises(ValueError, match="q: expected shape"):
        mpc.step(0.0, robot.q0[:-1], v)
    with pytest.raises(ValueError, match="v: contains NaN"):
        mpc.step(0.0, robot.q0, np.full(robot.nv, np.nan))
    with pytest.raises(ValueError, match="com_xy"):
        mpc.step(0.0, robot.q0, v, com_xy=[0.0, np.nan])
    with pytest.raises(ValueError, match="track"):
        MPCParams(track="center")
    with pytest.raises(ValueError, match="H"):
        MPCParams(C=10, H=5)
    with pytest.raises(ValueError, match="w_feet"):
        MPCParams(w_feet=-1.0)
    with pytest.raises(ValueError, match="joint_weights"):
        MPCParams(joint_weights={"left_hip_yaw_joint": -1.0})
    with pytest.raises(ValueError, match=r"unknown joint\(s\) \['left_hip_yow'\]; valid: .*left_hip_yaw_joint"):
        JISMPC(robot, plan, MPCParams(joint_weights={"left_hip_yow": 0.5}))


def test_joint_weights_replace_the_presets_by_name(robot):
    """MPCParams.joint_weights (G1's preset: the hip yaws 0.5) replaces W_qj of the joints it names, scaled by
    w_joints; the others keep the robot preset's."""
    plan = make_plan(robot, GAITS["standard"].replace(steps=1))
    preset = robot.joint_regulation_weights
    mpc = JISMPC(
        robot, plan, MPCParams(joint_weights={"left_hip_yaw_joint": 0.5, "left_knee_joint": 0.2}, w_joints=2.0)
    )
    W = dict(zip(np.array(robot.joint_names)[mpc._reg], mpc._W["joints"][0]))
    assert W["left_hip_yaw_joint"] == 1.0 and W["left_knee_joint"] == 0.4
    assert W["right_hip_yaw_joint"] == 2.0 * preset[robot.joint_index("right_hip_yaw_joint")]
    assert len(W) == np.count_nonzero(preset) + 1  # the knee joins the regulated joints


def test_failed_qp_falls_back_to_the_shifted_plan(robot):
    """An infeasible QP (a CoM state far outside F^k) is reported and the previous plan is reused."""
    plan = make_plan(robot, GAITS["standard"].replace(steps=1))
    mpc = JISMPC(robot, plan)
    first = mpc.step(0.0, robot.q0, np.zeros(robot.nv))
    assert first.ok
    out = mpc.step(0.01, robot.q0, np.zeros(robot.nv), com_xy=np.array([0.0, 0.5]), com_vel_xy=np.array([0.0, 2.0]))
    assert not out.ok and out.status.startswith("fallback:")
    assert out.feasibility_margin < 0
    assert mpc.failures == 1
    assert out.qp is not None  # kept for inspection
    assert np.all(np.isfinite(out.joint_acc))


def _swing_velocity_error(robot, plan, t, q, v, w, delta, t_land) -> float:
    """RMS error of the right sole's linear velocity to the plan's at the nodes before touchdown,
    the state integrated exactly (piecewise-constant accelerations ``w``) from ``(q, v)``."""
    errs = []
    for i, acc in enumerate(w):
        q, v = robot.integrate(q, v, acc, delta)
        if t + (i + 1) * delta >= t_land:
            break
        lin = robot.linearize(q[None], v[None])
        ref_vel = plan.foot_references("right", np.array([t + (i + 1) * delta]))[1][0]
        errs.append(lin.rf_J[0, :3] @ v - ref_vel)
    return float(np.sqrt(np.mean(np.square(errs))))


def test_swing_velocity_task_tracks_the_plan_velocity(robot, rollout):
    """W_fv > 0 pulls the predicted swing velocity at the nodes toward the plan's (w_feet_vel = 0
    is the paper's position-only task); both controllers start from the same state and guess."""
    plan, times = rollout["plan"], np.array(rollout["t"])
    swing = next(s for s in plan.footsteps if s.foot == "right" and np.isfinite(s.t_lift))
    k = int(np.searchsorted(times, swing.t_lift + 0.2))  # mid-swing, rising
    t, q, v, guess = times[k], rollout["q"][k], rollout["v"][k], rollout["out"][k - 1].w
    errors = {}
    for w_fv in (0.0, 50.0):
        mpc = JISMPC(robot, plan, MPCParams(w_feet_vel=w_fv))
        mpc._w = guess.copy()  # the same auxiliary trajectory for both
        out = mpc.step(t, q, v)
        assert out.ok
        errors[w_fv] = _swing_velocity_error(robot, plan, t, q, v, out.w, mpc.params.delta, swing.t_land)
    assert errors[50.0] < 0.9 * errors[0.0], errors
    with pytest.raises(ValueError, match="w_feet_vel"):
        MPCParams(w_feet_vel=-1.0)


@pytest.fixture(scope="module")
def twin_qps(robot):
    """The condensed QP of a walk's iterations (standing, single support) from the C++ core and its twin."""
    from jismpc import _core, reference

    plan = make_plan(robot, GAITS["standard"].replace(steps=2))
    params = MPCParams.for_robot(robot, qp_solver="osqp")
    mpcs = [JISMPC(robot, plan, params, kernels=k) for k in (_core, reference)]
    q, v = robot.q0.copy(), np.zeros(robot.nv)
    pairs = []
    for k in range(121):
        outs = [m.step(k * DT, q, v, keep_qp=(k % 40 == 0)) for m in mpcs]
        if k % 40 == 0:
            pairs.append((outs[0].qp, outs[1].qp))
        q, v = robot.integrate(q, v, outs[0].nu_dot, DT)
    return pairs


def test_core_assembles_the_qp_its_numpy_twin_does(twin_qps):
    """Every matrix of the paper's condensed QP: the C++ core = jismpc.reference to 1e-10 (relative to its size)."""
    for core, twin in twin_qps:
        assert core.row_names == twin.row_names and core.blocks == twin.blocks
        for name in ("H", "g", "A", "lo", "hi"):
            a, b = getattr(core, name), getattr(twin, name)
            finite = np.isfinite(a)
            assert np.array_equal(finite, np.isfinite(b)), name
            scale = 1.0 + np.abs(b[finite]).max()
            assert np.abs(a[finite] - b[finite]).max() <= 1e-10 * scale, name


def test_kernels_must_be_the_core_or_a_twin_with_its_functions(robot):
    import types

    from jismpc.errors import ConfigError

    plan = make_plan(robot, GAITS["standard"].replace(steps=1))
    with pytest.raises(ConfigError, match="missing .*condense"):
        JISMPC(robot, plan, kernels=types.ModuleType("half"))
    with pytest.raises(ConfigError, match="kernels: expected jismpc._core"):
        JISMPC(robot, plan, kernels="numpy")
