"""Your own control loop around JIS-MPC: here an ideal integrator stands in for the robot.

    python examples/own_loop.py [--steps N] [--robot g1|talos]

Every 10 ms: read the state (Pinocchio convention), call ``mpc.step``, apply the accelerations. At the
end the soles must stand on the plan's last two footprints and the torso must be upright.
"""

import argparse

import numpy as np

from jismpc.app.run import make_plan
from jismpc.control.mpc import JISMPC
from jismpc.model.robot import Robot
from jismpc.plan.footstep_plan import GAITS

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--steps", type=int, default=6, help="footsteps to walk (default 6)")
ap.add_argument("--robot", default="g1", choices=["g1", "talos"], help="robot preset (default g1)")
args = ap.parse_args()

robot = Robot(args.robot)
plan = make_plan(robot, GAITS["standard"].replace(steps=args.steps))
mpc = JISMPC(robot, plan)  # the robot preset's weights
dt = mpc.params.control_dt
q, v = robot.q0.copy(), np.zeros(robot.nv)  # standing still where the plan starts
for k in range(round(plan.duration / dt)):
    t = k * dt
    out = mpc.step(t, q, v)  # a real robot: measured q, v in; out.joint_acc to the joints
    q, v = robot.integrate(q, v, out.nu_dot, dt)  # the whole acceleration, base included, over dt
    if k % 50 == 0 or not out.ok:
        print(
            f"t={t:5.2f} s  steps {plan.steps_completed(t)}/{plan.footstep_count}  base x={q[0]:+.3f} m  "
            f"QP {out.status}  margin {100 * out.feasibility_margin:+.1f} cm"
        )

last = {step.foot: step for step in plan.footsteps}  # each foot's last footprint
soles = robot.sole_placements(q)
errors = {
    side: float(np.linalg.norm(soles[tag][0] - last[side].position))  # xy and height (footprints at z = 0)
    for side, tag in (("left", "lf"), ("right", "rf"))
}
tilt = float(np.degrees(np.arccos(np.clip(np.cos(robot.base_rpy(q)[:2]).prod(), -1, 1))))
print(
    f"done: {mpc.failures} QP failures, soles {1000 * errors['left']:.1f} / {1000 * errors['right']:.1f} mm "
    f"from their last footprints, pelvis tilt {tilt:.1f} deg"
)
if mpc.failures or max(errors.values()) > 0.02 or tilt > 20:
    raise SystemExit("the robot is not where the plan put it")
