"""IS-MPC baseline: LIP model and feasibility region, kinematic tracker, open-loop walk on G1."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from jismpc.control.ismpc import ISMPC, LIPMPC, CoMReference, ISMPCParams, TaskGains, lip_discretization
from jismpc.control.qp import solve_active_set
from jismpc.errors import ConfigError
from jismpc.model.robot import Robot
from jismpc.plan.footstep_plan import GAITS, FootstepPlan
from jismpc.reference import GRAVITY, anticipative_tail
from jismpc.sim.ideal import motion_zmp

DT = 0.01
STEPS = 4


def yaw_of(R: np.ndarray) -> float:
    return float(np.arctan2(R[1, 0], R[0, 0]))


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot("g1")


@pytest.fixture(scope="module")
def plan(robot) -> FootstepPlan:
    lin = robot.linearize(robot.q0[None], np.zeros((1, robot.nv)))
    return FootstepPlan(
        GAITS["standard"].replace(steps=STEPS),
        (*lin.lf_pos[0, :2], yaw_of(lin.lf_rot[0])),
        (*lin.rf_pos[0, :2], yaw_of(lin.rf_rot[0])),
        robot.sole_length,
        robot.sole_width,
        zmp_box=tuple(robot.zmp_box),
    )


@pytest.fixture(scope="module")
def lip(robot) -> LIPMPC:
    return LIPMPC(10, 20, 0.1, robot.com_height)


# --- LIP model --------------------------------------------------------------------------
@pytest.mark.parametrize("eta,dt", [(3.9, 0.01), (3.9, 0.1), (2.5, 0.07)])
def test_lip_discretization_matches_the_ode(eta, dt):
    rng = np.random.default_rng(0)
    A, B = lip_discretization(eta, dt)
    for _ in range(5):
        s0, u = rng.normal(size=3), rng.normal()
        ode = solve_ivp(lambda t, s: [s[1], eta**2 * (s[0] - s[2]), u], (0.0, dt), s0, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(A @ s0 + B * u, ode.y[:, -1], atol=1e-9)
    A1, B1 = lip_discretization(eta, 0.3 * dt)
    A2, B2 = lip_discretization(eta, 0.7 * dt)
    np.testing.assert_allclose(A2 @ A1, A, atol=1e-12)
    np.testing.assert_allclose(A2 @ B1 + B2, B, atol=1e-12)


@pytest.mark.parametrize("t", [0.0, 1.234, 2.95])
def test_horizon_predicts_the_simulated_lip(lip, plan, t):
    """ZMP samples and x_u^{k+C} of the condensed model equal an interval-by-interval simulation."""
    rng = np.random.default_rng(1)
    hz = lip.horizon(plan, t)
    assert 0.0 < hz.tau[0] <= lip.delta + 1e-12 and np.allclose(hz.tau[1:], lip.delta)
    np.testing.assert_allclose(hz.times / lip.delta, np.round(hz.times / lip.delta), atol=1e-9)
    assert np.all(hz.y > 0)
    s0, U = rng.normal(size=(3, 2)), rng.normal(size=(lip.C, 2))
    s, zmp = s0.copy(), []
    for tau, u in zip(hz.tau, U):
        A, B = lip_discretization(lip.eta, tau)
        s = A @ s + np.outer(B, u)
        zmp.append(s[2])
    np.testing.assert_allclose(s0[2] + hz.D @ U, zmp, atol=1e-12)
    np.testing.assert_allclose(hz.phi @ s0 + hz.Phi_U @ U, s[0] + s[1] / lip.eta, atol=1e-9)
    np.testing.assert_allclose(lip.advance(s0, hz, U, 0.25), _simulate(lip, hz, s0, U, 0.25), atol=1e-8)
    z_tail = plan.zmp_reference(hz.times[-1] + lip.delta * np.arange(lip.H - lip.C + 1))
    expected = [anticipative_tail(z_tail[:, j], lip.C, lip.H, lip.delta, lip.eta) for j in range(2)]
    np.testing.assert_allclose(hz.tail, expected, atol=1e-12)


def _simulate(lip, hz, s0, U, T):
    """The LIP ODE integrated numerically interval by interval up to ``T`` (checks ``advance``)."""
    s, t = s0.copy(), 0.0
    for tau, u in zip(hz.tau, U):
        h = min(tau, T - t)
        if h <= 0:
            break
        for j in range(2):
            rhs = lambda _, x, u=u[j]: [x[1], lip.eta**2 * (x[0] - x[2]), u]
            s[:, j] = solve_ivp(rhs, (0.0, h), s[:, j], rtol=1e-12, atol=1e-12).y[:, -1]
        t += h
    return s


# --- feasibility region (the LIP counterpart of Proposition 1) ---------------------------
def test_region_predicts_osqp_verdict(lip, plan):
    rng = np.random.default_rng(2)
    verdicts = {True: 0, False: 0}
    for t in (0.3, 1.05, 1.83, 2.5, 4.96):
        hz = lip.horizon(plan, t)
        center = plan.zmp_reference(np.array([t]))[0]
        lo, hi = plan.zmp_box(np.array([t]))
        assert np.all(hz.y @ (hz.hi - hz.lo) > 0)
        for _ in range(40):
            s0 = np.vstack([center, rng.uniform(-0.5, 0.5, 2), rng.uniform(lo[0] - 0.02, hi[0] + 0.02)])
            _, F = lip.region(s0, hz)  # F^k depends on x_z^k only: aim the DCM around it
            width = F.f_max - F.f_min
            s0[0] = rng.uniform(F.f_min - width / 2, F.f_max + width / 2) - s0[1] / lip.eta
            x_u, F = lip.region(s0, hz)
            margin = F.margin(x_u)
            if abs(margin) < 1e-4:
                continue
            res = lip.solve(s0, hz, np.zeros((lip.C, 2)))
            assert res.sol.ok == (margin > 0), (t, margin, res.sol.status)
            verdicts[res.sol.ok] += 1
            if res.sol.ok:
                assert res.qp.violation(res.U.T.reshape(-1)).max() < 1e-5
    assert min(verdicts.values()) >= 20, verdicts


@pytest.mark.parametrize("side", ["min", "max"])
def test_region_border_is_sharp(lip, plan, side):
    """Moving the DCM 1 mm across a bound of F^k flips OSQP's verdict."""
    hz = lip.horizon(plan, 1.23)
    s0 = np.vstack([plan.zmp_reference(np.array([1.23]))[0], np.zeros(2), plan.zmp_reference(np.array([1.23]))[0]])
    _, F = lip.region(s0, hz)
    bound = getattr(F, f"f_{side}")
    sign = 1.0 if side == "min" else -1.0
    for offset, feasible in ((1e-3, True), (-1e-3, False)):
        s = s0.copy()
        s[0] = bound + sign * offset - s[1] / lip.eta  # x_u^k = bound +- 1 mm on both axes
        x_u, F2 = lip.region(s, hz)
        assert (F2.margin(x_u) > 0) == feasible
        assert lip.solve(s, hz, np.zeros((lip.C, 2))).sol.ok == feasible


# --- open-loop kinematic walk -------------------------------------------------------------
def _kinematic_walk(robot, plan, params):
    """Integrate the returned nu_dot every 10 ms (no simulator), re-planning at every step; per step
    also the multibody ZMP, from the CoM acceleration and the angular momentum rate that nu_dot makes."""
    ctrl = ISMPC(robot, plan, params)
    q, v = robot.q0.copy(), np.zeros(robot.nv)
    rows = []
    for k in range(int(round((plan.duration + 0.5) / DT))):
        t = k * DT
        out = ctrl.step(t, q, v)
        lin = robot.linearize(q[None], v[None])
        zmp, _ = motion_zmp(lin, out.nu_dot, robot.mass, GRAVITY)
        q_next, v_next = robot.integrate(q, v, out.nu_dot, DT)
        com_vel_next = robot.linearize(q_next[None], v_next[None]).com_vel[0]
        rows.append(
            dict(
                t=t,
                q=q,
                v=v,
                out=out,
                lf=lin.lf_pos[0],
                rf=lin.rf_pos[0],
                com=lin.com[0],
                com_vel=lin.com_vel[0],
                com_acc=(com_vel_next - lin.com_vel[0]) / DT,
                zmp=zmp,
            )
        )
        q, v = q_next, v_next
    return ctrl, rows, (q, v)


@pytest.fixture(scope="module")
def walk(robot, plan):
    return _kinematic_walk(robot, plan, ISMPCParams())


def test_walk_every_solve_succeeds_inside_the_region(walk):
    ctrl, rows, _ = walk
    assert ctrl.failures == 0 and ctrl.iterations == len(rows)
    assert all(r["out"].ok and r["out"].status == "solved" for r in rows)
    assert min(r["out"].feasibility_margin for r in rows) > 0.0
    assert set(rows[0]["out"].timings_ms) == {"linearize", "assemble", "solve"}


def test_feet_land_on_the_planned_footsteps(walk, plan):
    _, rows, _ = walk
    for step in plan.footsteps[2:]:
        k = int(round(step.t_land / DT)) + 5
        pos = rows[k]["lf" if step.foot == "left" else "rf"]
        assert np.linalg.norm(pos - step.position) < 0.01, (step.foot, step.t_land, pos, step.position)


def test_support_feet_stay_still(walk, plan):
    _, rows, _ = walk
    t = np.array([r["t"] for r in rows])
    for foot, key in (("left", "lf"), ("right", "rf")):
        P = np.array([r[key] for r in rows])
        contact = np.array([plan.in_contact(foot, ti) for ti in t])
        starts = np.flatnonzero(contact & ~np.r_[False, contact[:-1]])
        for a in starts:
            b = a + np.argmin(contact[a:]) if not contact[a:].all() else len(t)
            a1 = a + 1  # one control period for the deadbeat stop at touchdown
            assert np.linalg.norm(P[a1:b] - P[a1], axis=1).max() < 2e-3, (foot, t[a])


def test_lip_zmp_stays_in_the_moving_box(walk):
    _, rows, _ = walk
    for r in rows:
        lo, hi = r["out"].zmp_box
        z = r["out"].zmp_pred
        assert np.all(z >= lo - 1e-6) and np.all(z <= hi + 1e-6), (r["t"], z, lo, hi)


def test_com_follows_the_lip(walk):
    """The whole-body CoM obeys the LIP with the planned ZMP: xddot = eta^2 (x_c - x_z), z at z_c.

    Within a few mm: the angular-momentum damping competes with the CoM task (without it the
    median is 0.7 mm, the largest error 8 mm; with it 3 mm and 2.5 cm, at a swing foot's lift-off)."""
    ctrl, rows, _ = walk
    err = []
    for r, nxt in zip(rows[:-1], rows[1:]):
        zmp_mid = 0.5 * (r["out"].zmp_pred + nxt["out"].zmp_pred)
        com_mid = 0.5 * (r["com"][:2] + nxt["com"][:2])
        err.append(np.linalg.norm(com_mid - r["com_acc"][:2] / ctrl.eta**2 - zmp_mid))
    err = np.array(err)
    assert np.median(err) < 4e-3 and err.max() < 3e-2, (np.median(err), err.max())
    heights = np.array([r["com"][2] for r in rows])
    assert np.abs(heights - ctrl.z_c).max() < 3e-3
    assert ctrl.eta == pytest.approx(np.sqrt(GRAVITY / ctrl.z_c))


def test_momentum_damping_keeps_the_real_zmp_near_the_lips(walk, robot, plan):
    """The LIP's ZMP assumes a constant angular momentum: the multibody ZMP (CoM acceleration and
    angular momentum rate) strays from it at each lift-off unless the tracker damps the momentum
    (measured on G1: up to 20 cm undamped, 6 cm damped)."""
    undamped = ISMPCParams(momentum=TaskGains(1e-12, 0.0, 0.0))
    off = {}
    for name, (_, rows, _) in (("damped", walk), ("undamped", _kinematic_walk(robot, plan, undamped))):
        off[name] = max(np.linalg.norm(r["zmp"] - r["out"].zmp_pred) for r in rows)
    assert off["damped"] < 0.08 and off["damped"] < 0.5 * off["undamped"], off


def test_joint_limits_hold(walk, robot):
    _, rows, (q, _) = walk
    qs = np.array([r["q"][7:] for r in rows] + [q[7:]])
    assert np.all(qs >= robot.q_min - 1e-9) and np.all(qs <= robot.q_max + 1e-9)


def test_ends_upright_near_the_final_footsteps(walk, robot, plan):
    ctrl, _, (q, v) = walk
    lin = robot.linearize(q[None], v[None])
    left, right = plan.footsteps[-1], plan.footsteps[-2]
    assert {left.foot, right.foot} == {"left", "right"}
    last = {s.foot: s.position for s in (left, right)}
    assert np.linalg.norm(lin.lf_pos[0] - last["left"]) < 0.01
    assert np.linalg.norm(lin.rf_pos[0] - last["right"]) < 0.01
    assert np.abs(robot.base_rpy(q)[:2]).max() < 0.02
    assert np.linalg.norm(lin.com[0, :2] - (last["left"][:2] + last["right"][:2]) / 2) < 0.02
    assert np.linalg.norm(lin.com_vel[0]) < 0.05
    assert lin.com[0, 2] == pytest.approx(ctrl.z_c, abs=3e-3)


def test_tracker_solution_is_the_exact_qp_optimum(walk, robot, plan):
    """OSQP's nu_dot equals the KKT solution on its active set, and support feet keep (17)."""
    ctrl, rows, _ = walk
    for r in rows[::60]:
        q, v, t = r["q"], r["v"], r["t"]
        lin = robot.linearize(q[None], v[None])
        ref = CoMReference(lin.com[0].copy(), lin.com_vel[0].copy(), np.array([0.1, -0.2, 0.0]))
        sol = ctrl.tracker.solve(t, q, v, lin, ref, plan, np.zeros(robot.nv))
        assert sol.sol.ok
        exact = solve_active_set(sol.qp, sol.nu_dot)
        np.testing.assert_allclose(sol.nu_dot, exact, atol=1e-4 * (1 + np.abs(exact).max()))
        q1, v1 = robot.integrate(q, v, sol.nu_dot, DT)
        lin1 = robot.linearize(q1[None], v1[None])
        for foot, tag in (("left", "lf"), ("right", "rf")):
            if plan.in_contact(foot, t):  # (17) one control period ahead: the sole's twist vanishes
                J, d = getattr(lin, f"{tag}_J")[0], getattr(lin, f"{tag}_d")[0]
                assert np.linalg.norm(J @ v + DT * (J @ sol.nu_dot + d)) < 1e-3
                assert np.linalg.norm(getattr(lin1, f"{tag}_J")[0] @ v1) < 1e-3


# --- bad inputs ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs,word",
    [
        (dict(delta=0.0), "delta"),
        (dict(C=1), "C"),
        (dict(H=10), "H"),
        (dict(control_dt=0.2), "control_dt"),
        (dict(w_zmp=-1.0), "w_zmp"),
        (dict(limit_horizon=float("nan")), "limit_horizon"),
        (dict(com=(1.0, 2.0, 3.0)), "com"),
        (dict(joint_limits="yes"), "joint_limits"),
        (dict(contact_time_constant=0), "contact_time_constant"),
        (dict(momentum=(2.5, 0.0, 10.0)), "momentum"),
    ],
)
def test_bad_params_raise(kwargs, word):
    with pytest.raises(ConfigError, match=word):
        ISMPCParams(**kwargs)


@pytest.mark.parametrize(
    "kwargs,word",
    [
        (dict(weight=0.0), "weight"),
        (dict(kp=-1.0), "kp"),
        (dict(kd=float("inf")), "kd"),
    ],
)
def test_bad_gains_raise(kwargs, word):
    with pytest.raises(ConfigError, match=word):
        TaskGains(**{**dict(weight=1.0, kp=1.0, kd=1.0), **kwargs})


def test_bad_controller_inputs_raise(robot, plan):
    with pytest.raises(ConfigError, match="com_height"):
        ISMPC(robot, plan, com_height=-0.5)
    with pytest.raises(ConfigError, match="robot"):
        ISMPC("g1", plan)
    with pytest.raises(ConfigError, match="params"):
        ISMPC(robot, plan, params=dataclasses.asdict(ISMPCParams()))
    ctrl = ISMPC(robot, plan, ISMPCParams())
    q, v = robot.q0, np.zeros(robot.nv)
    for args, word in (
        ((0.0, q[:-1], v), "q"),
        ((0.0, q, np.full(robot.nv, np.nan)), "v"),
        ((float("nan"), q, v), "t"),
        ((0.0, q, v, np.zeros(3)), "com_xy"),
        ((0.0, q, v, None, [np.inf, 0.0]), "com_vel_xy"),
    ):
        with pytest.raises(ConfigError, match=word):
            ctrl.step(*args)
    assert ctrl.iterations == 0
