"""Kinematic reach of a stride: can the robot stand in double support with both soles flat a step
apart, the torso upright and the CoM where the walk puts it, inside its joint limits?

The MPC sees the legs' reach only through its linearization, one horizon ahead; this module asks
the whole-body question directly (inverse kinematics, several starts) at the two instants of a step
where the legs are spread widest: the swing foot's touchdown and the rear foot's lift-off, with
the CoM where the LIP's periodic gait puts it (:func:`lip_events`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares

from jismpc import checks
from jismpc.control.lip import lip_discretization
from jismpc.errors import ConfigError
from jismpc.model.robot import Robot

GRAVITY = 9.81


def lip_events(step_length: float, step_duration: float, single_support: float, com_height: float) -> dict[str, float]:
    """CoM ahead of the rear sole at touchdown and at the rear foot's lift-off (and its velocity then),
    in the LIP's periodic gait: the ZMP at the support sole's center in single support, sliding to
    the next one in double support."""
    checks.positive("step_duration", step_duration)
    checks.positive("com_height", com_height)
    if not (np.isfinite(step_length) and step_length >= 0):
        raise ConfigError(f"step_length must be a finite number >= 0, got {step_length!r}")
    if not 0 < single_support < step_duration:
        raise ConfigError(f"single_support must be in (0, step_duration={step_duration}), got {single_support!r}")
    eta = np.sqrt(GRAVITY / com_height)
    A_ss, _ = lip_discretization(eta, single_support)
    A_ds, B_ds = lip_discretization(eta, step_duration - single_support)
    M, b = A_ds @ A_ss, B_ds * step_length / (step_duration - single_support)
    # periodic: (x, xdot) after one step = (x0 + L, xdot0), starting with the ZMP at 0
    x0, v0 = np.linalg.solve(M[:2, :2] - np.eye(2), np.array([step_length, 0.0]) - b[:2])
    touchdown = A_ss @ np.array([x0, v0, 0.0])
    return {"touchdown": float(touchdown[0]), "lift_off": float(x0 + step_length), "lift_off_velocity": float(v0)}


@dataclass(frozen=True)
class Stance:
    """The closest double-support configuration found (``q``, Pinocchio convention). The search is
    local (bounded least squares from a few starts): ``reachable`` False means none was found."""

    q: np.ndarray
    residual: float  # norm of the soles' pose, CoM and torso errors (m, rad)
    reachable: bool
    at_limits: tuple[str, ...]  # actuated joints within 1 mrad of a limit
    x: np.ndarray  # the search's free variables (a start for a neighbouring search)


class StanceProblem:
    """Both soles flat on z = 0, the rear one at (0, -w/2), the front one ``step_length`` ahead at
    (L, w/2) (w: the standing stance width), the torso as when standing, the CoM at ``com_ahead``
    of the rear sole and ``com_height`` above the ground; its lateral place is free.

    ``pelvis_yaw``: how far (rad) the pelvis may turn, the waist turning the torso back; ``arm_range``:
    how far (rad) each joint outside the legs-to-torso chain may leave the standing posture;
    ``heel_toe``: how far (rad) the rear sole may pivot on its toe edge (heel up) and the front one on
    its heel edge (toe up), each edge on its footprint's; 0: both soles flat. ``width``: the soles' lateral
    distance w (m; default: the standing stance's).
    """

    def __init__(
        self,
        robot: Robot,
        pelvis_yaw: float = 0.0,
        arm_range: float = 0.0,
        heel_toe: float = 0.0,
        tol: float = 1e-6,
        width: float | None = None,
    ):
        for name, value, top in (
            ("pelvis_yaw", pelvis_yaw, np.pi),
            ("arm_range", arm_range, np.pi),
            ("heel_toe", heel_toe, np.pi / 2),
        ):
            if not (np.isfinite(value) and 0 <= value <= top):
                raise ConfigError(f"{name} must be in [0, {top:.4g}] rad, got {value!r}")
        self.robot, self.tol, self.heel_toe = robot, tol, float(heel_toe)
        m = robot.model
        self._data = m.createData()
        self._fids = (robot.frame_id(robot.right_sole), robot.frame_id(robot.left_sole))
        self._torso = robot.frame_id(robot.torso)
        q0 = robot.q0
        pin.framesForwardKinematics(m, self._data, q0)
        self._R_torso = self._data.oMf[self._torso].rotation.copy()
        soles = robot.sole_placements(q0)
        self.width = (
            float(abs(soles["lf"][0][1] - soles["rf"][0][1])) if width is None else checks.positive("width", width)
        )
        chain = set()
        for fid in (*self._fids, self._torso):
            chain.update(m.supports[m.frames[fid].parentJoint])
        lo = np.r_[-np.inf, -np.inf, -np.inf, -np.pi, -np.pi, -pelvis_yaw, robot.q_min]
        hi = np.r_[np.inf, np.inf, np.inf, np.pi, np.pi, pelvis_yaw, robot.q_max]
        for j, name in enumerate(robot.joint_names):
            if m.getJointId(name) not in chain:
                lo[6 + j] = max(lo[6 + j], q0[7 + j] - arm_range)
                hi[6 + j] = min(hi[6 + j], q0[7 + j] + arm_range)
        self._x0 = np.r_[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, q0[7:]]  # fixed variables keep these values
        self._free = hi > lo  # least_squares needs lo < hi: fixed variables are left out
        self.lo, self.hi = lo[self._free], hi[self._free]

    def configuration(self, x: np.ndarray) -> np.ndarray:
        """Pinocchio q of the free variables x (of base position, base roll-pitch-yaw, joints)."""
        full = self._x0.copy()
        full[self._free] = x
        return self._q(full)

    @staticmethod
    def _q(x: np.ndarray) -> np.ndarray:
        quat = pin.Quaternion(pin.rpy.rpyToMatrix(*x[3:6])).coeffs()
        return np.concatenate([x[:3], quat, x[6:]])

    def residual(self, x: np.ndarray, step_length: float, com_ahead: float, com_height: float) -> np.ndarray:
        """Soles' pose errors (6 each flat, 7 each with ``heel_toe``), CoM x and z (2), torso orientation (3)."""
        m, d = self.robot.model, self._data
        com = pin.centerOfMass(m, d, self.configuration(x))  # forward kinematics included
        pin.updateFramePlacements(m, d)
        out = []
        for fid, target, edge in zip(self._fids, ((0.0, -self.width / 2), (step_length, self.width / 2)), (1.0, -1.0)):
            placement = d.oMf[fid]
            if self.heel_toe:  # the toe (rear) or heel (front) edge on the ground, turning about the sole's y only
                R, offset = placement.rotation, np.array([edge * self.robot.sole_length / 2, 0.0, 0.0])
                lift = np.arcsin(np.clip(-edge * R[2, 0], -1.0, 1.0))  # the heel's (rear) or toe's (front) rise
                out += [
                    placement.translation + R @ offset - (target[0] + offset[0], target[1], 0.0),
                    R[:, 1] - (0.0, 1.0, 0.0),
                    [max(-lift, 0.0) + max(lift - self.heel_toe, 0.0)],
                ]
            else:
                out += [placement.translation - (*target, 0.0), pin.log3(placement.rotation)]
        out += [
            np.array([com[0] - com_ahead, com[2] - com_height]),
            pin.log3(d.oMf[self._torso].rotation @ self._R_torso.T),
        ]
        return np.concatenate(out)

    def solve(self, step_length: float, com_ahead: float, com_height: float, starts: int = 4) -> Stance:
        """The best of ``starts`` bounded least-squares solves from the standing posture (the first
        unperturbed, the others with seeded joint perturbations)."""
        for name, value in (("step_length", step_length), ("com_ahead", com_ahead), ("com_height", com_height)):
            if not np.isfinite(value):
                raise ConfigError(f"{name} must be finite, got {value!r}")
        if com_height <= 0:
            raise ConfigError(f"com_height must be > 0, got {com_height!r}")
        r = self.robot
        best = None
        for seed in range(starts):
            x0 = np.r_[com_ahead, 0.0, r.q0[2] + com_height - r.com_height, 0.0, 0.0, 0.0, r.q0[7:]]
            if seed:
                x0[6:] += np.random.default_rng(seed).normal(0.0, 0.15, r.nj)
            err, x = self._search(x0[self._free], step_length, com_ahead, com_height)
            if best is None or err < best[0]:
                best = (err, x)
            if err < self.tol:
                break
        return self._stance(*best)

    def window(
        self, step_length: float, com_height: float, start: float, step: float = 0.01, resolution: float = 0.002
    ) -> tuple[Stance, Stance] | None:
        """The stances at the two ends of the interval of CoM places ahead of the rear sole that have
        one at ``com_height``, traced from ``start`` outwards ``step`` at a time (each search starting
        from the last stance, then as :meth:`solve`), each end then bisected to ``resolution`` (from
        the last stance only); None if ``start`` has none."""
        checks.positive("step", step)
        checks.positive("resolution", resolution)
        s = self.solve(step_length, start, com_height)
        if not s.reachable:
            return None
        ends = []
        for direction in (-1.0, 1.0):
            inside, outside, x = start, None, s.x
            while outside is None and abs(inside - start) < step_length + 1.0:
                trial = inside + direction * step
                y = self._from(x, step_length, trial, com_height)
                inside, outside, x = (trial, None, y) if y is not None else (inside, trial, x)
            while outside is not None and abs(outside - inside) > resolution:
                mid = 0.5 * (inside + outside)
                err, y = self._search(x, step_length, mid, com_height)
                inside, outside, x = (mid, outside, y) if err < self.tol else (inside, mid, x)
            ends.append(self._stance(float(np.linalg.norm(self.residual(x, step_length, inside, com_height))), x))
        return ends[0], ends[1]

    def _from(self, x0: np.ndarray, step_length: float, com_ahead: float, com_height: float) -> np.ndarray | None:
        """A stance's free variables, searched from ``x0`` and then as :meth:`solve` does (None if none)."""
        err, x = self._search(x0, step_length, com_ahead, com_height)
        if err < self.tol:
            return x
        s = self.solve(step_length, com_ahead, com_height)
        return s.x if s.reachable else None

    def _search(
        self, x0: np.ndarray, step_length: float, com_ahead: float, com_height: float
    ) -> tuple[float, np.ndarray]:
        """One bounded least-squares solve from the free variables ``x0``: (residual norm, solution)."""
        x0 = np.clip(x0, self.lo + 1e-10, self.hi - 1e-10)
        args = (step_length, com_ahead, com_height)
        sol = least_squares(
            self.residual, x0, bounds=(self.lo, self.hi), args=args, xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=300
        )
        return float(np.linalg.norm(self.residual(sol.x, *args))), sol.x

    def _stance(self, err: float, x: np.ndarray) -> Stance:
        r = self.robot
        q = self.configuration(x)
        at = tuple(n for n, v, a, b in zip(r.joint_names, q[7:], r.q_min, r.q_max) if min(v - a, b - v) < 1e-3)
        return Stance(q, err, err < self.tol, at, x)


EVENTS = ("touchdown", "lift_off")
HEIGHT_TOL = 5e-4  # m: a table row this close to a gait's target height is that height's


def stride_reach(
    robot: Robot,
    step_length: float,
    step_duration: float,
    single_support: float,
    heights,
    problem: StanceProblem | None = None,
) -> list[dict]:
    """Per CoM height: at touchdown and at lift-off (CoM from :func:`lip_events` at that height),
    whether a stance exists, its residual and the joints at their limits; and the window of CoM places
    with a stance (:meth:`StanceProblem.window` from the middle of the double support) with its
    margin, the distance the LIP's double-support travel keeps from its edges (< 0: outside)."""
    problem = problem or StanceProblem(robot)
    rows = []
    for z in heights:
        events = lip_events(step_length, step_duration, single_support, z)
        row = {"com_height_m": float(z)}
        for event in EVENTS:
            s = problem.solve(step_length, events[event], z)
            row[event] = {
                "com_ahead_m": events[event],
                "reachable": s.reachable,
                "residual": s.residual,
                "at_limits": list(s.at_limits),
            }
        row.update(window_m=None, window_at_limits=None, margin_m=None)
        ends = problem.window(step_length, z, 0.5 * (events["touchdown"] + events["lift_off"]))
        if ends is not None:
            lo, hi = (float(robot.com(e.q)[0]) for e in ends)
            row.update(
                window_m=[lo, hi],
                window_at_limits=[list(e.at_limits) for e in ends],
                margin_m=min(events["touchdown"] - lo, hi - events["lift_off"]),
            )
        rows.append(row)
    return rows


def check_strides(robot: Robot, footprints, com_height: float) -> None:
    """Each step of a footstep list (jismpc.plan.footsteps) within the legs' span: for the displacement of the
    landing footprint from the one it lands beside, in that one's frame (forward ``a``, sideways ``w``), a
    stance exists with both soles flat ``|a|`` apart forward and ``|w|`` sideways (the robot is left-right
    symmetric), the torso upright and the CoM midway at ``com_height`` (the legs' most favourable place: a
    necessary condition, not a walk). The feet's relative yaw is not modelled. A ConfigError names the first
    step beyond reach; a few tens of ms per distinct stride."""
    checks.positive("com_height", com_height)
    seen: dict[tuple[float, float], bool] = {}
    problems: dict[float, StanceProblem] = {}
    for i in range(2, len(footprints)):
        f, support = footprints[i], footprints[i - 1]
        c, s = np.cos(support.yaw), np.sin(support.yaw)
        dx, dy = f.x - support.x, f.y - support.y
        ahead, side = round(abs(c * dx + s * dy), 3), round(abs(-s * dx + c * dy), 3)
        if (ahead, side) not in seen:
            problem = problems.setdefault(side, StanceProblem(robot, width=max(side, 1e-3)))
            seen[(ahead, side)] = problem.solve(ahead, ahead / 2, com_height).reachable
        if not seen[(ahead, side)]:
            raise ConfigError(
                f"footsteps[{i}] (step {i - 1}, {f.side}): {robot.name}'s legs cannot span its stride, "
                f"{ahead:.3f} m ahead of the {support.side} sole and {side:.3f} m beside it: no stance "
                f"with both soles flat, the CoM midway at {com_height:.3f} m and the joints in their limits"
            )


# the table's fixed-width columns (name, width, alignment); the joints at their limits follow, free width
COLUMNS = (
    ("CoM height", 10, ">"),
    ("CoM window", 16, "<"),
    ("margin", 8, ">"),
    ("touchdown CoM", 13, ">"),
    ("touchdown", 22, "<"),
    ("lift-off CoM", 12, ">"),
    ("lift-off", 22, "<"),
)
GAP = "  "
HEADER = GAP.join(f"{name:{align}{width}s}" for name, width, align in COLUMNS) + GAP + "at limits"
LEGEND = (
    "CoM window: where a stance exists, the CoM ahead of the rear sole (traced from mid double support); "
    "margin: how far inside it the LIP's travel from touchdown to lift-off stays (< 0: beyond it); "
    "touchdown, lift-off CoM: the CoM ahead of the rear sole at that instant; no (N mm/mrad off): the "
    "closest stance misses by N mm and mrad"
)


def _cells(cells: list[str]) -> str:
    """``cells`` in :data:`COLUMNS`' widths (a cell that does not fit is cut, ending in "~")."""
    out = []
    for text, (_, width, align) in zip(cells, COLUMNS):
        out.append(f"{text if len(text) <= width else text[: width - 1] + '~':{align}{width}s}")
    return GAP.join(out)


def describe_row(row: dict, target: float | None = None) -> str:
    """One line of the table `jismpc reach` prints (:data:`HEADER`): fixed-width columns, then the joints at
    their limits and the gait's target mark."""
    w = row["window_m"]
    cells = [
        f"{row['com_height_m']:.3f} m",
        "none" if w is None else f"{w[0]:+.3f}..{w[1]:+.3f} m",
        "" if w is None else f"{1e3 * row['margin_m']:+.0f} mm",
    ]
    limits = []
    for event in EVENTS:
        e = row[event]
        cells += [
            f"+{e['com_ahead_m']:.3f} m",
            "reachable" if e["reachable"] else f"no ({1e3 * e['residual']:.0f} mm/mrad off)",
        ]
        if names := " ".join(n.removesuffix("_joint") for n in e["at_limits"]):
            limits.append(f"{event.replace('_', '-')}: {names}")
    mark = "  <- the gait's target" if target is not None and abs(row["com_height_m"] - target) < HEIGHT_TOL else ""
    return (_cells(cells) + GAP + ("; ".join(limits) or "-")).rstrip() + mark


def describe_summary(rows: list[dict]) -> str:
    """The table's closing lines: the heights reachable at both instants, and the legend."""
    both = [r["com_height_m"] for r in rows if all(r[e]["reachable"] for e in EVENTS)]
    heights = ", ".join(f"{z:.3f}" for z in both) + " m" if both else "none"
    return f"reachable at both: {heights}\n{LEGEND}"
