"""Where does the measured ZMP part from the one JIS-MPC planned? Three gaps, per support phase (docs/walking-region.md)

    python bench/zmp_gap.py                                              # G1 0.4 m/s x 0.8 s, its preset, DART
    python bench/zmp_gap.py --paper-weights --mpc '{"prediction": "anchored", "qp_solver": "daqp"}'
    python bench/zmp_gap.py --paper-weights --mpc '{"prediction": "anchored", "qp_solver": "daqp", "zmp_height": "varying"}'
    python bench/zmp_gap.py --sim ideal                                  # the model gap alone

At every control step, from the state the controller saw and the command it returned:

1. model: the ZMP of the commanded motion (centroidal dynamics (5) at the commanded generalized acceleration,
   base included: what the ground must supply for it) minus the QP's own ZMP prediction at node k (its rows (11));
2. base: the ZMP of the motion with the base acceleration the simulator realized (joints as commanded) minus
   the commanded motion's: the floating base is not actuated, so it accelerates as the contacts let it;
3. sensor: the simulator's measured ZMP (from its contact forces) minus the ZMP of the realized motion.

It also prints how far the realized base acceleration is from the commanded one, the commanded acceleration of the
soles the simulator has on the ground (a fixed sole cannot follow it: the base does instead) and the soles'
measured velocity there (a sole that rolls or slips). Phases: single / double support as the simulator reports the
contacts, after the first second.
"""

from __future__ import annotations

import argparse

import numpy as np
from swing_probe import add_walk_arguments, walk_settings

from jismpc.app.run import WalkConfig, _make_loop, make_controller, make_plan
from jismpc.model.robot import Robot
from jismpc.sim.ideal import motion_zmp

GRAVITY = 9.81
COLUMNS = (
    "model gap",
    "base gap",
    "sensor gap",
    "base lin. acc. error",
    "base ang. acc. error",
    "commanded sole lin. acc.",
    "commanded sole ang. acc.",
    "sole lin. vel.",
    "sole ang. vel.",
)
UNITS = ("mm", "mm", "mm", "m/s^2", "rad/s^2", "m/s^2", "rad/s^2", "mm/s", "rad/s")
SCALE = (1e3, 1e3, 1e3, 1.0, 1.0, 1.0, 1.0, 1e3, 1.0)


def record(
    robot: Robot, config: WalkConfig, t_end: float, axes: list | None = None
) -> tuple[np.ndarray, np.ndarray, bool, dict]:
    """The closed loop of run.walk without its logging: per step the nine measures of COLUMNS, the number of soles
    on the ground, whether the robot fell, and the iterations' ``timings_ms`` (lists per part). ``axes``, if a
    list: per step the three gaps as signed (x, y) vectors, six numbers, appended to it."""
    plan = make_plan(robot, config.gait_params())
    ctrl = make_controller(config, robot, plan)
    sim = _make_loop(config, robot, None)
    dt, rows, contacts, fell, timings = sim.config.dt, [], [], False, {}
    while sim.time < min(t_end, plan.duration) - 1e-9:
        t, (q, v) = sim.time, sim.state()
        out = ctrl.step(t, q, v)
        for part, ms in out.timings_ms.items():
            timings.setdefault(part, []).append(ms)
        sim.step(out.nu_dot if sim.commands == "nu_dot" else out.joint_acc)
        q2, v2 = sim.state()
        m = sim.measure()
        lin = robot.linearize_one(q, v)
        realized = out.nu_dot.copy()
        realized[:6] = (v2[:6] - v[:6]) / dt  # the base's, in the same (local) coordinates as Pinocchio's v
        z_cmd, _ = motion_zmp(lin, out.nu_dot, robot.mass, GRAVITY)
        z_real, _ = motion_zmp(lin, realized, robot.mass, GRAVITY)
        soles = [np.zeros(4)]
        lin2 = robot.linearize_one(q2, v2)
        for tag, down in zip(("lf", "rf"), m.feet_in_contact):
            if down:
                acc = getattr(lin, f"{tag}_J")[0] @ out.nu_dot + getattr(lin, f"{tag}_d")[0]
                vel = getattr(lin2, f"{tag}_J")[0] @ v2
                soles.append(np.array([np.linalg.norm(x) for x in (acc[:3], acc[3:], vel[:3], vel[3:])]))
        err = realized[:6] - out.nu_dot[:6]
        if axes is not None:
            axes.append(np.concatenate([z_cmd - out.zmp_pred, z_real - z_cmd, m.zmp - z_real]))
        rows.append(
            [
                np.linalg.norm(z_cmd - out.zmp_pred),
                np.linalg.norm(z_real - z_cmd),
                np.linalg.norm(m.zmp - z_real),
                np.linalg.norm(err[:3]),
                np.linalg.norm(err[3:]),
                *np.max(soles, axis=0),
            ]
        )
        contacts.append(sum(m.feet_in_contact))
        if sim.fallen():
            fell = True
            break
    return np.array(rows), np.array(contacts), fell, timings


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_walk_arguments(ap, sim="dart")
    ap.add_argument("--t-end", type=float, default=5.0, help="s of walking to record")
    ap.add_argument("--per-axis", action="store_true", help="also each gap along x and along y, signed")
    args = ap.parse_args()
    gait, mpc = walk_settings(args)
    T = args.step_duration
    config = WalkConfig(robot=args.robot, gait_overrides=gait, simulator=args.sim, mpc_overrides=mpc, kalman=False)
    axes = []
    rows, contacts, fell, timings = record(Robot(args.robot), config, args.t_end, axes)
    axes = np.array(axes)
    t = np.arange(len(rows)) * 0.01
    print(
        f"{args.robot} {args.speed} m/s x {T} s ({args.sim}), overrides {mpc}: {'FELL' if fell else 'standing'} "
        f"after {len(rows) * 0.01:.2f} s; median / p90 over the steps after 1 s"
    )
    parts = " / ".join(f"{part} {np.median(ms[1:]):.2f}" for part, ms in timings.items())  # the first: solver setup
    print(f"  ms per iteration (median): {parts}")
    for phase, n in (("single support", 1), ("double support", 2)):
        mask = (t > 1.0) & (contacts == n)
        if not mask.any():
            continue
        print(f"  {phase} ({int(mask.sum())} steps)")
        for j, (name, unit, scale) in enumerate(zip(COLUMNS, UNITS, SCALE)):
            x = scale * rows[mask, j]
            x = x[np.isfinite(x)]
            if x.size:
                print(f"    {name:26s} {np.median(x):8.3g} / {np.percentile(x, 90):8.3g} {unit}")
        if args.per_axis:
            print("    signed median / p90 of |.| (mm):")
            for j, name in enumerate(COLUMNS[:3]):
                for a, axis in enumerate("xy"):
                    x = 1e3 * axes[mask, 2 * j + a]
                    x = x[np.isfinite(x)]
                    if x.size:
                        print(f"      {name} {axis}   {np.median(x):+8.1f} / {np.percentile(np.abs(x), 90):8.1f}")


if __name__ == "__main__":
    main()
