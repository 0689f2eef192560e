"""A DART walk with a push, through jismpc.app.run.walk (the loop `jismpc walk` runs: Kalman-filtered CoM,
fall test, log and summary).

    python examples/push.py [--steps N] [--angle DEG] [--force N] [--time S] [--out DIR]

The angle is the direction the force comes from (the paper's Fig. 4): 0 = from the front, counter-clockwise
seen from above. Exit status 0 if the robot walked every planned step.
"""

import argparse

from jismpc.app.run import WalkConfig, outcome, walk
from jismpc.sim.dart import Push

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--steps", type=int, default=6, help="footsteps to walk (default 6)")
ap.add_argument("--angle", type=float, default=225.0, help="where the push comes from, deg (default 225)")
ap.add_argument("--force", type=float, default=40.0, help="push force, N (default 40)")
ap.add_argument("--time", type=float, default=3.0, help="push start, s (default 3.0), for 0.1 s")
ap.add_argument("--out", default=None, help="write summary.json and log.csv here")
args = ap.parse_args()

config = WalkConfig(
    robot="g1",
    gait="standard",
    gait_overrides={"steps": args.steps, "speed": 0.2},
    push=Push(args.angle, args.force, args.time, 0.1),
)
result = walk(config, args.out)
s = result.summary
print(
    f"{outcome(s)}: {s['steps_completed']}/{s['steps_planned']} steps, {s['qp_failures']} QP failures, "
    f"pushed {args.force:g} N from {args.angle:g} deg at {args.time:g} s, final base x = {s['final_base_position'][0]:.2f} m"
)
raise SystemExit(0 if outcome(s) == "walked" else 1)
