"""One gait, any weights: does JIS-MPC walk it and do its swing feet keep to plan? (docs/walking-region.md)

    python bench/swing_probe.py --speed 0.4 --step-duration 0.8                  # G1's preset weights, ideal loop
    python bench/swing_probe.py --speed 0.4 --step-duration 0.8 --paper-weights  # the paper's (Sect. VII)
    python bench/swing_probe.py --paper-weights --mpc '{"w_acc": 3e-3}'         # the paper's, one changed
    python bench/swing_probe.py --sim dart --robot talos --speed 0.5

Prints the outcome and, per step after the first, the swing as `summary.json`'s `swings` measures it: the apex
reached, the touchdown's delay, the sole's height at the planned touchdown and the landing's distance to its
footprint; then the worst of each against issue 25's ideal-loop bounds (1 cm, 0.05 s, 3 mm, 1 cm). Runs in
seconds in the ideal loop (``--sim ideal``, the default), a minute or two in DART.
"""

from __future__ import annotations

import argparse
import json

from jismpc.app.run import WalkConfig, walk
from jismpc.control.mpc import MPCParams
from jismpc.model.robot import ROBOTS

BOUNDS = {"apex_error_m": 0.01, "touchdown_delay_s": 0.05, "height_at_land_m": 0.003, "landing_error_m": 0.01}


def paper_weights(robot: str) -> dict:
    """MPCParams overrides that undo the robot preset's weights: the paper's, from MPCParams' defaults."""
    defaults = MPCParams()
    return {k: getattr(defaults, k) for k in ROBOTS[robot].mpc if k != "joint_weights"}


def worst(swings: list[dict]) -> dict:
    """The worst of each swing measure over the steps after the first (the first starts from standing)."""
    rows = swings[1:] or swings
    out = {"apex_error_m": max((abs(r["apex_planned_m"] - r["apex_m"]) for r in rows), default=None)}
    for key in ("touchdown_delay_s", "height_at_land_m", "landing_error_m"):
        values = [r[key] for r in rows if r[key] is not None]
        out[key] = max(values) if values else None
    out["missed_touchdowns"] = sum(r["touchdown_s"] is None for r in rows)
    return out


def add_walk_arguments(ap: argparse.ArgumentParser, sim: str) -> None:
    """The gait, loop and weights of one probe walk (this script's and bench/zmp_gap.py's)."""
    ap.add_argument("--robot", choices=sorted(ROBOTS), default="g1")
    ap.add_argument("--speed", type=float, default=0.4, help="m/s")
    ap.add_argument("--step-duration", type=float, default=0.8, help="s")
    ap.add_argument("--single-support-fraction", type=float, default=0.7, help="of the step duration")
    ap.add_argument("--steps", type=int, default=6)
    ap.add_argument("--sim", choices=("ideal", "dart"), default=sim)
    ap.add_argument("--paper-weights", action="store_true", help="the paper's weights instead of the robot preset's")
    ap.add_argument("--mpc", type=json.loads, default={}, help="further MPCParams overrides, JSON")


def walk_settings(args: argparse.Namespace) -> tuple[dict, dict]:
    """(gait overrides, MPCParams overrides) of add_walk_arguments' flags."""
    T = args.step_duration
    gait = dict(speed=args.speed, step_duration=T, single_support=args.single_support_fraction * T, steps=args.steps)
    return gait, {**(paper_weights(args.robot) if args.paper_weights else {}), **args.mpc}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_walk_arguments(ap, sim="ideal")
    ap.add_argument("--swing-law", choices=("quintic", "cubic"), default=None)
    args = ap.parse_args()
    gait, mpc = walk_settings(args)
    if args.swing_law:
        gait["swing_time_law"] = args.swing_law
    config = WalkConfig(
        robot=args.robot, gait_overrides=gait, simulator=args.sim, mpc_overrides=mpc, diagnose_failure=False
    )
    s = walk(config).summary
    print(
        f"{args.robot} {args.speed} m/s x {args.step_duration} s ({args.sim}), overrides {mpc or 'none'}: "
        f"{'FELL' if s['fell'] else 'walked'} {s['steps_completed']}/{s['steps_planned']}, "
        f"{s['qp_failures']} QP failures"
    )
    for r in s["swings"][1:]:
        delay = "never" if r["touchdown_s"] is None else f"{r['touchdown_delay_s']:+.2f} s"
        print(
            f"  {r['foot']:>5s} lands {r['t_land']:.2f} s: apex {100 * r['apex_m']:.1f} of "
            f"{100 * r['apex_planned_m']:.1f} cm, touchdown {delay}, "
            + (
                ""
                if r["height_at_land_m"] is None
                else f"{1e3 * r['height_at_land_m']:.1f} mm up at the plan's touchdown"
            )
            + ("" if r["landing_error_m"] is None else f", {1e3 * r['landing_error_m']:.1f} mm from the footprint")
        )
    w = worst(s["swings"])
    print(
        "  worst: "
        + ", ".join(
            f"{k} {'-' if v is None else f'{v:.3f}'}"
            + ("" if k not in BOUNDS or v is None else (" ok" if v <= BOUNDS[k] else f" (bound {BOUNDS[k]})"))
            for k, v in w.items()
        )
    )


if __name__ == "__main__":
    main()
