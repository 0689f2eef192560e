"""G1's long-step gait (0.5 m steps) in DART at its preset and around it: the walk of
docs/investigations.md ("G1's long-step gait"), with any of the robot's tuning of the gait overridden.

    python bench/long_step.py                                  # the preset: walks 8/8 (1 min)
    python bench/long_step.py --com-height-offset -0.06        # the CoM 1 cm lower: walks
    python bench/long_step.py --swing-law quintic              # falls (1 step)
    python bench/long_step.py --sim ideal                      # without a simulator
    python bench/long_step.py --heel-off null --mpc '{"zmp_height": "constant"}'   # flat soles: falls

The preset (jismpc.model.robot.ROBOTS["g1"].gaits["long-step"]) lowers the CoM 5 cm, lets the rear sole rise on
its toe once the ZMP box is on its toe strip (jismpc.control.heel_off: the condensed QP, solved by DAQP), writes the
ZMP rows with the CoM's vertical motion (jismpc.control.zmp_height) and swings 4 cm on a cubic time law with the
feet's weight 3e4.
"""

from __future__ import annotations

import argparse
import json

from jismpc.app.run import WalkConfig, outcome, walk
from jismpc.app.runs import fresh_name


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim", choices=("dart", "ideal"), default="dart")
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--com-height-offset", type=float, help="m from G1's nominal CoM height (preset: -0.05)")
    ap.add_argument("--swing-height", type=float, help="m (preset: 0.04)")
    ap.add_argument("--swing-law", choices=("cubic", "quintic"), help="the swing's time law (preset: cubic)")
    ap.add_argument(
        "--heel-off",
        type=json.loads,
        default=argparse.SUPPRESS,
        help="HeelOff fields as JSON, or null for flat soles (preset: '{\"theta\": 0.5}')",
    )
    ap.add_argument("--solver", choices=("proxqp", "osqp", "daqp"), help="QP solver (preset: daqp)")
    ap.add_argument("--mpc", type=json.loads, default={}, help="further MPCParams overrides, JSON")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    mpc = {
        **({"heel_off": args.heel_off} if hasattr(args, "heel_off") else {}),
        **({"qp_solver": args.solver} if args.solver else {}),
        **args.mpc,
    }
    given = {
        "com_height_offset": args.com_height_offset,
        "swing_height": args.swing_height,
        "swing_time_law": args.swing_law,
    }
    gait = {"steps": args.steps, **{k: v for k, v in given.items() if v is not None}}
    config = WalkConfig(robot="g1", gait="long-step", simulator=args.sim, mpc_overrides=mpc, gait_overrides=gait)
    last = [0.0]

    def progress(t: float, duration: float) -> None:  # a line per simulated second
        if t >= last[0] + 1.0:
            last[0] = t
            print(f"t = {t:.1f} of {duration:.1f} s", flush=True)

    result = walk(config, out_dir=args.out or fresh_name("long-step"), progress=progress)
    s = result.summary
    print(
        f"{outcome(s)}: {s['steps_completed']}/{s['steps_planned']} steps, {s['sim_time_s']:.2f} s simulated, "
        f"QP failures {s['qp_failures']}, max ZMP violation {1e3 * s['max_zmp_violation_m']:.1f} mm; "
        f"results in {result.out_dir}/"
    )


if __name__ == "__main__":
    main()
