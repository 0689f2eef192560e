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

    python bench/heel_off_prototype.py --sim ideal               # 8/8 steps, no QP failure (about 1 min)
    python bench/heel_off_prototype.py --theta-rear 0.5 --com-height-offset -0.02 --w-feet 3e4   # DART: 4 steps, falls at 6.1 s

ProxQP (``pip install .[dense]``) solves the condensed QP in about 50 ms; ``--solver osqp`` takes ~250 ms.
"""

from __future__ import annotations

import argparse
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


def heel_off_boxes(plan, cfg: HeelOff, times, lo, hi, z, half_sole: float) -> None:
    """The box of the module docstring, written into ``lo``, ``hi`` and their center ``z`` (x only)."""
    bx = plan.box_size[0] / 2
    for stance, swing, t_off in _strides(plan, cfg):
        xs, xf = stance.position[0], swing.position[0]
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
        pivots = {}
        for foot, tag in (("left", "lf"), ("right", "rf")):
            hard = tg["hard"][foot][1:]
            prints = self._footprints(foot, lin, tag, tg["feet"][foot], tg["contact"][foot])
            pivots[tag] = (foot, prints, [i for i in range(C) if hard[i] and tg["lo"][i + 1, 0] >= prints[i, 0] + half - 0.01])
        lsq = type(self)._lsq

        def lsq_without_pivoting_soles(H, g, K, J, d, e0, W):
            for tag, (_, _, nodes) in pivots.items():
                if J is getattr(lin, f"{tag}_J") and nodes:
                    W = W.copy()
                    W[nodes] = 0.0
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
    ap.add_argument("--theta-rear", type=float, default=0.35)
    ap.add_argument("--hold", type=float, default=0.15)
    ap.add_argument("--slide", type=float, default=0.2)
    ap.add_argument("--swing", choices=("cubic", "quintic"), default="cubic")
    ap.add_argument("--w-feet", type=float, default=None, help="feet weight (preset 3e3)")
    ap.add_argument("--solver", choices=("proxqp", "osqp"), default="proxqp")
    ap.add_argument("--mpc", type=json.loads, default={}, help='further MPCParams overrides, JSON: \'{"w_torso": 10}\'')
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    stats = install(HeelOff(theta_rear=args.theta_rear, slide=args.slide, hold=args.hold), args.swing == "cubic")
    mpc = {"formulation": "condensed", "qp_solver": args.solver}
    if args.w_feet is not None:
        mpc["w_feet"] = args.w_feet
    mpc.update(args.mpc)
    config = WalkConfig(robot="g1", gait="long-step", simulator=args.sim, mpc_overrides=mpc,
                        gait_overrides={"steps": args.steps, "com_height_offset": args.com_height_offset})
    result = walk(config, out_dir=args.out or _fresh_dir("heel-off"))
    s = result.summary
    print(f"{outcome(s)}: {s['steps_completed']}/{s['steps_planned']} steps, {s['sim_time_s']:.2f} s simulated, "
          f"QP failures {s['qp_failures']}, toe-pivot nodes {stats['toe_nodes']}; results in {result.out_dir}/")


if __name__ == "__main__":
    main()
