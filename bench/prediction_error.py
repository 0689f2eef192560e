"""How far the QP's task-space prediction (paper (7)-(8)) is from the motion its own solution makes.

    python bench/prediction_error.py                                   # G1, 0.4 m/s x 0.8 s, preset weights
    python bench/prediction_error.py --paper-weights --t0 1.0 --t1 2.8 # the paper's weights (they diverge at 2.8 s)
    python bench/prediction_error.py --at-aux --t0 2.0 --t1 2.6        # (8) against its own linearization point

Walks the gait in the ideal loop. Every ``--every`` control steps from ``--t0`` it takes the QP's optimal
acceleration sequence w, integrates it exactly (w held per node, 1 ms substeps on the configuration manifold)
and compares each sole's and the CoM's position at nodes 1, 5 and 10 with what the QP predicted for them:
the double integrator (8) in task space along the auxiliary trajectory the QP was linearized about. Also
prints how far w is from that auxiliary trajectory's accelerations. With ``--at-aux`` the sequence integrated
and predicted is w_bar itself (the shifted previous plan the auxiliary trajectory is integrated from): what
(8) gets wrong with no optimization in between. The condensed QP is used (DAQP), whose
prediction this is. See docs/walking-region.md.
"""

from __future__ import annotations

import argparse

import numpy as np
import pinocchio as pin
from swing_probe import paper_weights

from jismpc.app.run import WalkConfig, make_controller, make_plan
from jismpc.model.robot import ROBOTS, Robot
from jismpc.reference import prediction_matrices
from jismpc.sim.ideal import IdealLoop


def rollout(robot: Robot, q, v, w: np.ndarray, delta: float, substeps: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """Configurations and velocities at nodes 1..C of the accelerations ``w`` (C, nv), each held for ``delta``."""
    h = delta / substeps
    qs, vs = [], []
    for a in w:
        for _ in range(substeps):
            q = pin.integrate(robot.model, q, v * h + a * h * h / 2)
            v = v + a * h
        qs.append(q)
        vs.append(v)
    return np.array(qs), np.array(vs)


def auxiliary(robot: Robot, q, v, w_shift: np.ndarray, delta: float) -> tuple[np.ndarray, np.ndarray]:
    """The samples the QP linearizes about: ``w_shift`` integrated from (q, v), nodes 0..C-1 (JISMPC._auxiliary)."""
    C = len(w_shift)
    qs, vs = np.empty((C, robot.nq)), np.empty((C, robot.nv))
    qs[0], vs[0] = q, v
    for i in range(C - 1):
        qs[i + 1] = pin.integrate(robot.model, qs[i], vs[i] * delta + w_shift[i] * delta**2 / 2)
        vs[i + 1] = vs[i] + w_shift[i] * delta
    return qs, vs


def predicted(lin, tag: str, v, w, Psi, delta) -> np.ndarray:
    """Positions at nodes 1..C of task ``tag`` ("lf", "rf", "com") by (8): r0 + t rdot0 + Psi (J_i w_i + d_i)."""
    if tag == "com":
        r0, J, d = lin.com[0], lin.J_com, lin.d_com
    else:
        r0, J, d = getattr(lin, f"{tag}_pos")[0], getattr(lin, f"{tag}_J")[:, :3], getattr(lin, f"{tag}_d")[:, :3]
    acc = np.einsum("cij,cj->ci", J, w) + d
    return r0 + delta * np.arange(1, len(w) + 1)[:, None] * (J[0] @ v) + Psi @ acc


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", choices=sorted(ROBOTS), default="g1")
    ap.add_argument("--speed", type=float, default=0.4)
    ap.add_argument("--step-duration", type=float, default=0.8)
    ap.add_argument("--paper-weights", action="store_true")
    ap.add_argument("--t0", type=float, default=1.0)
    ap.add_argument("--t1", type=float, default=2.8)
    ap.add_argument("--every", type=int, default=10, help="control steps between two checks")
    ap.add_argument("--at-aux", action="store_true", help="predict and integrate w_bar, not the QP's solution")
    ap.add_argument(
        "--prediction",
        choices=("paper", "anchored"),
        default="paper",
        help="the controller's prediction (this script always measures (8)'s)",
    )
    args = ap.parse_args()
    T = args.step_duration
    mpc = {
        **(paper_weights(args.robot) if args.paper_weights else {}),
        "qp_solver": "daqp",
        "prediction": args.prediction,
    }
    config = WalkConfig(
        robot=args.robot,
        gait_overrides=dict(speed=args.speed, step_duration=T, single_support=0.7 * T, steps=4),
        simulator="ideal",
        mpc_overrides=mpc,
    )
    robot = Robot(args.robot)
    plan = make_plan(robot, config.gait_params())
    ctrl = make_controller(config, robot, plan)
    p = ctrl.params
    Psi, _ = prediction_matrices(p.C, p.delta)
    s = p.control_dt / p.delta
    sim = IdealLoop(robot)
    sim.reset()
    print(
        "t      |w - aux| at nodes 0/5/9 (rad/s^2)   prediction error at nodes 1/5/10 (mm): left sole, right sole, CoM"
    )
    for k in range(int(round(args.t1 / p.control_dt)) + 1):
        t, (q, v) = sim.time, sim.state()
        w_prev = ctrl._w.copy()
        out = ctrl.step(t, q, v)
        if t >= args.t0 - 1e-9 and k % args.every == 0 and out.ok:
            w_shift = (1 - s) * w_prev + s * np.vstack([w_prev[1:], w_prev[-1:]])
            lin = robot.linearize(*auxiliary(robot, q, v, w_shift, p.delta))
            w = w_shift if args.at_aux else out.w
            moved = robot.linearize(*rollout(robot, q, v, w, p.delta))
            actual = {"lf": moved.lf_pos, "rf": moved.rf_pos, "com": moved.com}
            errors = []
            for tag in ("lf", "rf", "com"):
                e = 1e3 * np.abs(predicted(lin, tag, v, w, Psi, p.delta) - actual[tag]).max(axis=1)
                errors.append(f"{e[0]:5.1f}/{e[4]:5.1f}/{e[-1]:6.1f}")
            dw = np.abs(out.w - w_shift).max(axis=1)
            print(f"{t:5.2f}  {dw[0]:6.1f} {dw[5]:6.1f} {dw[9]:6.1f}                       " + "   ".join(errors))
        if not out.ok:
            print(f"{t:5.2f}  QP failed ({out.status})")
            break
        sim.step(out.nu_dot)


if __name__ == "__main__":
    main()
