"""Which cost or constraint makes one JIS-MPC QP plan its swing below the reference? (docs/walking-region.md)

    python bench/qp_terms.py --t 3.2          # G1, 0.4 m/s x 0.8 s, paper's weights, anchored: the left foot lifting
    python bench/qp_terms.py --t 3.0 --preset # G1's preset weights

Walks the gait in the ideal loop up to ``--t``, then re-solves that iteration's condensed QP (DAQP) with one
term removed at a time (a cost's weight zeroed, W_nu_dot near zero, the feet's weight x10, or a constraint
block freed) and prints the swinging sole's planned height and x at the next six nodes beside the reference.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
from swing_probe import paper_weights

from jismpc.app.run import WalkConfig, make_controller, make_plan
from jismpc.control.solvers import make_solver
from jismpc.model.robot import Robot
from jismpc.sim.ideal import IdealLoop

COSTS = {
    "torso": ("torso",),
    "angular momentum": ("l",),
    "CoM height": ("com_z",),
    "joint regulation": ("joints", "joint_vel"),
    "feasibility": ("f",),
}
BLOCKS = ("zmp", "stability", "joint_limits")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t", type=float, default=3.2, help="s, the iteration to dissect")
    ap.add_argument("--speed", type=float, default=0.4)
    ap.add_argument("--step-duration", type=float, default=0.8)
    ap.add_argument("--preset", action="store_true", help="G1's preset weights (default: the paper's)")
    ap.add_argument("--prediction", choices=("paper", "anchored"), default="anchored")
    args = ap.parse_args()
    T = args.step_duration
    mpc = {**({} if args.preset else paper_weights("g1")), "qp_solver": "daqp", "prediction": args.prediction}
    config = WalkConfig(
        gait_overrides=dict(speed=args.speed, step_duration=T, single_support=0.7 * T, steps=8),
        simulator="ideal",
        mpc_overrides=mpc,
    )
    robot = Robot("g1")
    plan = make_plan(robot, config.gait_params())
    ctrl = make_controller(config, robot, plan)
    sim = IdealLoop(robot)
    sim.reset()
    while sim.time < args.t - 1e-9:
        q, v = sim.state()
        sim.step(ctrl.step(sim.time, q, v).nu_dot)
    q, v = sim.state()
    ctrl.step(sim.time, q, v)
    p, (t, _, _, lin, *_) = ctrl.params, ctrl._last
    times = t + p.delta * np.arange(1, p.C + 1)
    side = "left" if not plan.contacts("left", times)[:6].all() else "right"
    tag = {"left": "lf", "right": "rf"}[side]
    ref = plan.foot_references(side, times)[0]
    J, w_bar = getattr(lin, f"{tag}_J")[:, :3], ctrl._w_shift
    start = getattr(ctrl._nodes, f"{tag}_pos") if ctrl._nodes is not None else None
    solver = make_solver("daqp")

    def planned(w: np.ndarray) -> np.ndarray:
        """The sole's positions at the nodes by the QP's own (anchored) prediction."""
        if start is None:
            raise SystemExit("qp_terms needs --prediction anchored (its sole prediction is read from the nodes)")
        return start + ctrl.Psi @ np.einsum("cij,cj->ci", J, w - w_bar)

    def solve(free: str | None = None) -> np.ndarray | None:
        qp, _ = ctrl._assemble(*ctrl._last)
        if free is not None:
            a, b = ctrl._blocks[free]
            qp.lo[a:b], qp.hi[a:b] = -1e20, 1e20
            if free == "stability":
                qp.A[a:b], qp.lo[a:b], qp.hi[a:b] = 0.0, 0.0, 0.0
        sol = solver.solve_qp(qp)
        return sol.x.reshape(p.C, ctrl.nv) if sol.ok else None

    W0, P0 = {k: w.copy() for k, w in ctrl._W.items()}, ctrl.params
    print(f"t = {t:.2f} s, the {side} sole; nodes {np.round(times[:6], 2)}")
    print(f"{'reference':24s} z {np.round(1e3 * ref[:6, 2], 1)} mm   x {np.round(1e3 * ref[:6, 0])} mm")
    variants = [("as is", {}, None)] + [
        (f"without {name}", dict.fromkeys(keys, 0.0), None) for name, keys in COSTS.items()
    ]
    variants += [("W_nu_dot 1e-8", {"w_acc": 1e-8}, None), ("feet x10", {"foot": 10.0}, None)]
    variants += [(f"without {block}", {}, block) for block in BLOCKS]
    for name, change, free in variants:
        ctrl._W, ctrl.params = {k: w.copy() for k, w in W0.items()}, P0
        for key, factor in change.items():
            if key == "w_acc":
                ctrl.params = dataclasses.replace(P0, w_acc=factor)
            else:
                ctrl._W[key] = W0[key] * factor
        w = solve(free)
        if w is None:
            print(f"{name:24s} QP failed")
            continue
        r = planned(w)
        print(f"{name:24s} z {np.round(1e3 * r[:6, 2], 1)} mm   x {np.round(1e3 * r[:6, 0])} mm")
    ctrl._W, ctrl.params = W0, P0


if __name__ == "__main__":
    main()
