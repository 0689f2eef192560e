"""G1's long-step gait with heel-off (jismpc.heel_off), through the package's API: a diagnostic of
docs/investigations.md ("G1's long-step gait"), not a preset. Condensed QP (heel-off has no sparse form).

    python bench/long_step.py                      # DART, 8 steps: falls at 4.6 s (3 steps)
    python bench/long_step.py --sim ideal          # without a simulator
    python bench/long_step.py --com-height-offset -0.05 --solver daqp \
        --mpc '{"w_feet": 3e4, "w_l": [1e-2, 1e-2, 1.0], "zmp_height": "varying"}'   # walks 8/8: a point
        # (the CoM 2 mm higher or lower falls; docs/investigations.md)

Defaults: the heel pitched 0.5 rad at lift-off, the CoM 2 cm below nominal, a 4 cm swing on a cubic time
law, the feet's weight 3e4 and the roll and pitch angular momentum weighted 1e-2: the settings the docs'
heel-off runs start from. ProxQP (``pip install .[dense]``) solves it in ~80 ms per iteration; ``--solver osqp`` is slower.
"""

from __future__ import annotations

import argparse
import json

from jismpc.cli import _fresh_dir
from jismpc.run import WalkConfig, outcome, walk


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim", choices=("dart", "ideal"), default="dart")
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--com-height-offset", type=float, default=-0.02, help="m from G1's nominal CoM height")
    ap.add_argument("--swing-height", type=float, default=0.04)
    ap.add_argument("--swing-law", choices=("cubic", "quintic"), default="cubic")
    ap.add_argument("--heel-off", type=json.loads, default={"theta": 0.5},
                    help='HeelOff fields as JSON, or null for flat soles: \'{"theta": 0.35, "hold": 0.1}\'')
    ap.add_argument("--solver", choices=("proxqp", "osqp", "daqp"), default="proxqp")
    ap.add_argument("--mpc", type=json.loads, default={"w_feet": 3e4, "w_l": [1e-2, 1e-2, 1.0]},
                    help="further MPCParams overrides, JSON")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    mpc = {"formulation": "condensed", "qp_solver": args.solver, "heel_off": args.heel_off, **args.mpc}
    gait = {"steps": args.steps, "com_height_offset": args.com_height_offset, "swing_height": args.swing_height,
            "swing_time_law": args.swing_law}
    config = WalkConfig(robot="g1", gait="long-step", simulator=args.sim, mpc_overrides=mpc, gait_overrides=gait)
    last = [0.0]

    def progress(t: float, duration: float) -> None:  # a line per simulated second
        if t >= last[0] + 1.0:
            last[0] = t
            print(f"t = {t:.1f} of {duration:.1f} s", flush=True)

    result = walk(config, out_dir=args.out or _fresh_dir("long-step"), progress=progress)
    s = result.summary
    print(f"{outcome(s)}: {s['steps_completed']}/{s['steps_planned']} steps, {s['sim_time_s']:.2f} s simulated, "
          f"QP failures {s['qp_failures']}, max ZMP violation {1e3 * s['max_zmp_violation_m']:.1f} mm; "
          f"results in {result.out_dir}/")


if __name__ == "__main__":
    main()
