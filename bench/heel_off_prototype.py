"""Diagnostic prototype, not part of the package: heel-off walking for G1's long-step gait.

Reproduces docs/investigations.md, "heel-off and a gentler swing". It patches a ``JISMPC`` (the
condensed formulation) at run time:

- For strides of at least ``min_stride``, the stance sole's ZMP box slides to its toe edge over the
  last ``slide + hold`` s of single support, ending on a strip ``[toe - strip, toe]``. Through the
  double support that follows, the box slides on from that toe edge to the front sole, its rear edge
  held at the toe.
- Wherever a sole in contact has the box within 1 cm of its toe edge or beyond, (17) holds the toe
  edge (point, roll, yaw). The sole may pitch heel-up only, and by at least a planned pitch that rises
  linearly to ``theta_rear`` at its lift-off. The sole's flat pose task is dropped at those nodes.
- Optionally the swing's time law is a cubic (peak speed 1.5x the mean) instead of the quintic.

Variants tried in DART, all falling (docs/investigations.md): ``--unpitch`` (the swing reference starts from
the heel-off pose), ``--actual-toe`` (the toe strip at the landed sole's toe), ``--late-boxes`` (a double
support's boxes wait for a late touchdown), ``--recover`` (a failed QP solved again without joint limits).
The toe edge's drift here omits omega x (omega x r) (the package's jismpc.heel_off has it).

    python bench/heel_off_prototype.py --sim ideal               # 8/8 steps, no QP failure (about 1 min)
    python bench/heel_off_prototype.py --theta-rear 0.5 --com-height-offset -0.02 --w-feet 3e4   # DART: 4 steps, falls at 6.1 s
    python bench/heel_off_prototype.py --swing-height 0.04 --theta-rear 0.5 --com-height-offset -0.02 --w-feet 3e4 \
        --mpc '{"w_l": [1e-2, 1e-2, 1.0]}'   # DART: 8/8 steps, no QP failure; with --steps 10 falls at 8.2 s

ProxQP (``pip install .[dense]``) solves the condensed QP in about 50 ms; ``--solver osqp`` takes ~250 ms.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pinocchio as pin

from jismpc import mpc as mpc_module
from jismpc import plan as plan_module
from jismpc.cli import _fresh_dir
from jismpc.run import WalkConfig, outcome, walk


@dataclass(frozen=True)
class HeelOff:
    theta_rear: float = 0.35  # rad, planned heel pitch at the rear foot's lift-off
    slide: float = 0.2  # s, the stance box's slide to its toe edge
    hold: float = 0.15  # s, on the toe strip before touchdown
    strip: float = 0.005  # m, the toe strip's length
    min_stride: float = 0.3  # m, shorter strides stay flat-footed
    late_boxes: bool = False  # a double support's boxes wait for the landing sole to be down (late_times)
    actual_toe: bool = False  # the toe strip at the landed sole's toe (else the planned footprint's)
    unpitch: float = 0.0  # fraction of the swing over which its reference returns from the lift-off pose to flat (0: flat at once)


@functools.cache  # asked at every node of every iteration; a plan's footsteps do not change
def _strides(plan, cfg: HeelOff):
    """(stance footstep, swing footstep, the stance foot's next lift-off) of each long stride."""
    f, out = plan.footsteps, []
    for k, swing in enumerate(f[2:]):
        stance = [s for s in f[: k + 2] if s.foot != swing.foot][-1]
        if swing.position[0] - stance.position[0] >= cfg.min_stride:
            later = [s for s in f[k + 3:] if s.foot == stance.foot]
            out.append((stance, swing, later[0].t_lift if later else plan.duration))
    return out


def rear_pitch(plan, cfg: HeelOff, foot: str, t: float) -> tuple[float, float]:
    """Planned heel-up pitch of ``foot`` at ``t`` and its rate: from the toe strip's start to lift-off."""
    for stance, swing, t_off in _strides(plan, cfg):
        t0 = swing.t_land - cfg.hold
        if stance.foot == foot and t0 <= t <= t_off:
            rate = cfg.theta_rear / (t_off - t0)
            return rate * (t - t0), rate
    return 0.0, 0.0


def swing_pitch(plan, cfg: HeelOff, foot: str, t: float) -> tuple[float, float]:
    """Pitch of the swing reference of ``foot`` at ``t`` and its rate: from ``theta_rear`` at a heel-off
    lift-off down to flat over the first ``unpitch`` of the swing, on a quintic (0 elsewhere)."""
    if cfg.unpitch <= 0:
        return 0.0, 0.0
    T = cfg.unpitch * plan.gait.single_support
    for stance, _, t_off in _strides(plan, cfg):
        if stance.foot == foot and t_off <= t < t_off + T:
            tau = (t - t_off) / T
            return cfg.theta_rear * (1.0 - tau**3 * (10 - 15 * tau + 6 * tau**2)), -cfg.theta_rear * 30 * tau**2 * (1 - tau)**2 / T
    return 0.0, 0.0


def late_times(plan, times, late: dict) -> np.ndarray:
    """Box times warped for late touchdowns: ``late`` maps a footstep to how late its sole came down (s);
    its double support's boxes then start sliding at the actual touchdown and catch up by the lift-off."""
    out = np.array(times, dtype=float)
    T = plan.gait.double_support
    for step in plan.footsteps[2:]:
        d = min(late.get(id(step), 0.0), 0.8 * T)
        if d > 0:
            inside = (out >= step.t_land) & (out < step.t_land + T)
            out[inside] = step.t_land + np.maximum(0.0, out[inside] - step.t_land - d) * T / (T - d)
    return out


def heel_off_boxes(plan, cfg: HeelOff, times, lo, hi, z, half_sole: float, landed: dict | None = None) -> None:
    """The box of the module docstring, written into ``lo``, ``hi`` and their center ``z`` (x only);
    ``landed`` maps a stance footstep to the x where its sole actually is, if not where planned."""
    bx = plan.box_size[0] / 2
    for stance, swing, t_off in _strides(plan, cfg):
        xs, xf = (landed or {}).get(id(stance), stance.position[0]), swing.position[0]
        toe = xs + half_sole
        t0 = swing.t_land - cfg.hold - cfg.slide
        for j, t in enumerate(times):
            if t0 <= t < swing.t_land:
                s = min(1.0, (t - t0) / cfg.slide)
                lo[j, 0] = (xs - bx) + s * (toe - cfg.strip - (xs - bx))
                hi[j, 0] = (xs + bx) + s * (toe - (xs + bx))
            elif swing.t_land <= t < t_off:
                c = toe + (t - swing.t_land) / (t_off - swing.t_land) * (xf - toe)
                lo[j, 0], hi[j, 0] = max(c - bx, toe - cfg.strip), max(c + bx, toe)
            else:
                continue
            z[j, 0] = 0.5 * (lo[j, 0] + hi[j, 0])


def edge_linearization(lin, tag: str, offset: np.ndarray) -> SimpleNamespace:
    """The sole ``tag``'s linearization moved to the point ``offset`` (sole frame): v_e = v - [r]x w."""
    R, J, d, pos = (getattr(lin, f"{tag}_{k}") for k in ("rot", "J", "d", "pos"))
    Je, de, pe = J.copy(), d.copy(), pos.copy()
    for i in range(len(R)):
        r = R[i] @ offset
        Je[i, :3] -= pin.skew(r) @ J[i, 3:]
        de[i, :3] -= pin.skew(r) @ d[i, 3:]
        pe[i] += r
    return SimpleNamespace(**{f"{tag}_rot": R, f"{tag}_J": np.ascontiguousarray(Je),
                              f"{tag}_d": np.ascontiguousarray(de), f"{tag}_pos": pe})


def install_recovery(stats: dict) -> None:
    """A failed QP is solved again with the joint-limit rows freed (the simulator still enforces the limits)."""
    init = mpc_module.JISMPC.__init__

    def __init__(self, *args, **kwargs):
        init(self, *args, **kwargs)
        solve = self._solver.solve

        def solve_or_recover(qp, x0=None, y0=None):
            sol = solve(qp, x0, y0)
            if sol.ok or "joint_limits" not in self._blocks:
                return sol
            a, b = self._blocks["joint_limits"]
            lo, hi = qp.lo.copy(), qp.hi.copy()
            lo[a:b] -= 10.0  # widened, not dropped: the dense solvers keep one workspace per row split
            hi[a:b] += 10.0
            again = solve(dataclasses.replace(qp, lo=lo, hi=hi), x0, None)
            stats["recovered" if again.ok else "unrecovered"] = stats.get("recovered" if again.ok else "unrecovered", 0) + 1
            return again if again.ok else sol

        self._solver.solve = solve_or_recover

    mpc_module.JISMPC.__init__ = __init__


def install(cfg: HeelOff, cubic_swing: bool) -> dict:
    """Patch JISMPC (and the swing time law); returns counters of the pivot nodes used."""
    stats = {"toe_nodes": 0}
    targets, assemble = mpc_module.JISMPC._targets, mpc_module.JISMPC._assemble

    def _targets(self, t):
        tg = targets(self, t)
        times = t + self.params.delta * np.arange(self.params.C + self.params.H + 1)
        lo, hi, z = tg["lo"].copy(), tg["hi"].copy(), tg["z_ref"].copy()
        heel_off_boxes(self.plan, cfg, times, lo, hi, z, self.robot.sole_length / 2)
        tg.update(lo=lo, hi=hi, z_ref=z)
        return tg

    def _assemble(self, t, q, v, lin, com_xy, com_vel_xy, tg):
        C, half = self.params.C, self.robot.sole_length / 2
        nodes_t = t + self.params.delta * np.arange(1, C + 1)
        if cfg.actual_toe:  # the toe strip where the stance sole landed, not where it was planned
            landed = {id(st): self._anchors[st.foot][0] for st, _, t_off in _strides(self.plan, cfg)
                      if st.t_land <= t <= t_off and self._anchors[st.foot] is not None}
            if landed:
                times = t + self.params.delta * np.arange(self.params.C + self.params.H + 1)
                lo, hi, z = tg["lo"].copy(), tg["hi"].copy(), tg["z_ref"].copy()
                heel_off_boxes(self.plan, cfg, times, lo, hi, z, half, landed)
                tg = dict(tg, lo=lo, hi=hi, z_ref=z)
        if cfg.late_boxes:
            late = self.__dict__.setdefault("_late", {})
            T = self.plan.gait.double_support
            for step in self.plan.footsteps[2:]:
                if step.t_land <= t < step.t_land + T and id(step) not in late.get("down", set()):
                    z = getattr(lin, ("lf" if step.foot == "left" else "rf") + "_pos")[0][2]
                    if z > 3e-3:
                        late[id(step)] = t - step.t_land + self.params.control_dt
                    else:
                        late.setdefault("down", set()).add(id(step))
            if any(k != "down" for k in late):
                times = t + self.params.delta * np.arange(self.params.C + self.params.H + 1)
                warped = late_times(self.plan, times, late)
                if not np.array_equal(warped, times):
                    z_ref = self.plan.zmp_reference(warped)
                    h = 0.5 * self.plan.box_size
                    lo, hi = z_ref - h, z_ref + h
                    heel_off_boxes(self.plan, cfg, warped, lo, hi, z_ref, half)
                    tg = dict(tg, lo=lo, hi=hi, z_ref=z_ref)
                    stats["late_box_iterations"] = stats.get("late_box_iterations", 0) + 1
        pivots = {}
        for foot, tag in (("left", "lf"), ("right", "rf")):
            hard = tg["hard"][foot][1:]
            prints = self._footprints(foot, lin, tag, tg["feet"][foot], tg["contact"][foot])
            pivots[tag] = (foot, prints, [i for i in range(C) if hard[i] and tg["lo"][i + 1, 0] >= prints[i, 0] + half - 0.01])
        lsq = type(self)._lsq

        def lsq_without_pivoting_soles(H, g, K, J, d, e0, W):
            for tag, (foot, _, nodes) in pivots.items():
                if J is getattr(lin, f"{tag}_J"):  # the foot's pose task, and its velocity task
                    if nodes:
                        W = W.copy()
                        W[nodes] = 0.0
                    theta, rate = np.array([swing_pitch(self.plan, cfg, foot, ti) for ti in nodes_t]).T
                    if not theta.any():
                        continue
                    e0 = e0.copy()  # the reference pivots about the toe: center ahead and up, sole pitched heel-up
                    if K is self.Psi:
                        e0[:, 0] -= half * (1.0 - np.cos(theta))
                        e0[:, 2] -= half * np.sin(theta)
                        e0[:, 4] -= theta
                    else:  # the velocity task: the same reference's rates
                        e0[:, 0] -= half * np.sin(theta) * rate
                        e0[:, 2] -= half * np.cos(theta) * rate
                        e0[:, 4] -= rate
                    stats["unpitched_nodes"] = stats.get("unpitched_nodes", 0) + int(np.count_nonzero(theta))
            lsq(self, H, g, K, J, d, e0, W)

        self._lsq = lsq_without_pivoting_soles
        try:
            qp, extra = assemble(self, t, q, v, lin, com_xy, com_vel_xy, tg)
        finally:
            del self._lsq
        lam = self._contact_gains[4]
        for tag, (foot, prints, nodes) in pivots.items():
            if not nodes:
                continue
            toe = prints.copy()
            toe[:, 0] += half
            A6, rhs = self._contact_rows(edge_linearization(lin, tag, np.array([half, 0.0, 0.0])), v, tag, toe)
            a, _ = self._blocks[f"contact_{foot}"]
            for i in nodes:
                rows = slice(a + 6 * i, a + 6 * i + 6)
                qp.A[rows], qp.lo[rows], qp.hi[rows] = A6[6 * i : 6 * i + 6], rhs[6 * i : 6 * i + 6], rhs[6 * i : 6 * i + 6]
                theta, rate = rear_pitch(self.plan, cfg, foot, nodes_t[i])
                qp.lo[a + 6 * i + 4] += lam * theta + rate  # pitch + lam (e - theta) >= rate: heel up
                qp.hi[a + 6 * i + 4] = np.inf
                stats["toe_nodes"] += 1
        return qp, extra

    mpc_module.JISMPC._targets, mpc_module.JISMPC._assemble = _targets, _assemble
    if cubic_swing:
        plan_module._quintic = lambda tau, T: (tau**2 * (3 - 2 * tau), 6 * tau * (1 - tau) / T, (6 - 12 * tau) / T**2)
    return stats


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim", choices=("dart", "ideal"), default="dart")
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--com-height-offset", type=float, default=-0.01, help="m from G1's nominal (gait: -0.01)")
    ap.add_argument("--swing-height", type=float, default=None, help="m (gait preset: 0.06)")
    ap.add_argument("--theta-rear", type=float, default=0.35)
    ap.add_argument("--hold", type=float, default=0.15)
    ap.add_argument("--slide", type=float, default=0.2)
    ap.add_argument("--recover", action="store_true", help="re-solve a failed QP without the joint limits")
    ap.add_argument("--late-boxes", action="store_true", help="double-support boxes wait for a late touchdown")
    ap.add_argument("--actual-toe", action="store_true", help="toe strip at the landed sole's toe")
    ap.add_argument("--unpitch", type=float, default=0.0, help="fraction of the swing that returns its reference to flat")
    ap.add_argument("--swing", choices=("cubic", "quintic"), default="cubic")
    ap.add_argument("--w-feet", type=float, default=None, help="feet weight (preset 3e3)")
    ap.add_argument("--solver", choices=("proxqp", "osqp"), default="proxqp")
    ap.add_argument("--mpc", type=json.loads, default={}, help='further MPCParams overrides, JSON: \'{"w_torso": 10}\'')
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    stats = install(HeelOff(theta_rear=args.theta_rear, slide=args.slide, hold=args.hold, unpitch=args.unpitch, actual_toe=args.actual_toe, late_boxes=args.late_boxes), args.swing == "cubic")
    if args.recover:
        install_recovery(stats)
    mpc = {"formulation": "condensed", "qp_solver": args.solver}
    if args.w_feet is not None:
        mpc["w_feet"] = args.w_feet
    mpc.update(args.mpc)
    config = WalkConfig(robot="g1", gait="long-step", simulator=args.sim, mpc_overrides=mpc,
                        gait_overrides={"steps": args.steps, "com_height_offset": args.com_height_offset,
                                        **({} if args.swing_height is None else {"swing_height": args.swing_height})})
    last = [0.0]

    def progress(t: float, duration: float) -> None:  # a line per simulated second, for long runs
        if t >= last[0] + 1.0:
            last[0] = t
            print(f"t = {t:.1f} of {duration:.1f} s, {stats}", flush=True)

    result = walk(config, out_dir=args.out or _fresh_dir("heel-off"), progress=progress)
    s = result.summary
    print(f"{outcome(s)}: {s['steps_completed']}/{s['steps_planned']} steps, {s['sim_time_s']:.2f} s simulated, "
          f"QP failures {s['qp_failures']}, max ZMP violation {1e3 * s['max_zmp_violation_m']:.1f} mm, toe-pivot nodes {stats['toe_nodes']}, unpitched nodes {stats.get('unpitched_nodes', 0)}, recovered {stats.get('recovered', 0)}/{stats.get('recovered', 0) + stats.get('unrecovered', 0)}; results in {result.out_dir}/")


if __name__ == "__main__":
    main()
