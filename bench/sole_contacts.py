"""How a stance sole touches DART's ground: contact points, patch, and the yaw moment friction must hold.

    python bench/sole_contacts.py                                        # G1 0.3 m/s x 0.6 s, single support 0.4 s
    python bench/sole_contacts.py --robot talos
    python bench/sole_contacts.py --mpc '{"foot_damping": null}'

For every DART step of single support (one sole loaded, after the first second): how many contact points DART
reports under the sole (1: a corner, 2: an edge, 4: flat), the contact patch's extent along x and y, and the
ground's moment about the vertical through the patch's centroid, against what Coulomb friction can hold there
(mu N r, r the patch's half-diagonal). A sole on one corner holds no yaw moment at all: it turns on the ground
(docs/walking-region.md, section 13).
"""

from __future__ import annotations

import argparse

import numpy as np
from swing_probe import add_walk_arguments, walk_settings

from jismpc.app.run import WalkConfig, walk
from jismpc.sim import dart


def record_contacts() -> list[dict]:
    """Wrap the simulation's per-step contact reading so that every DART step's contacts per sole are kept."""
    rows: list[dict] = []
    read = dart.Simulation._contact_wrenches

    def reading(self):
        row = {}
        for contact in self.world.getLastCollisionResult().getContacts():
            side, sign = self._foot_of(contact)
            if side is not None:
                point, force = np.asarray(contact.point, dtype=float), sign * np.asarray(contact.force, dtype=float)
                row.setdefault(side, []).append((point, force))
        rows.append({"t": self.time, "friction": self.config.friction, **row})
        return read(self)

    dart.Simulation._contact_wrenches = reading
    return rows


def single_support(rows: list[dict], side: str, after: float = 1.0) -> dict[str, np.ndarray]:
    """Per DART step with only ``side`` on the ground: points, normal force, yaw moment, patch extent, capacity."""
    out = {k: [] for k in ("points", "normal", "yaw_moment", "extent_x", "extent_y", "capacity")}
    for row in rows:
        if row["t"] < after or side not in row or len(row) != 3:  # t, friction and this side only
            continue
        P = np.array([p for p, _ in row[side]])
        F = np.array([f for _, f in row[side]])
        c = P.mean(axis=0)
        N = F[:, 2].sum()
        dx, dy = np.ptp(P[:, 0]), np.ptp(P[:, 1])
        out["points"].append(len(P))
        out["normal"].append(N)
        out["yaw_moment"].append(np.sum((P[:, 0] - c[0]) * F[:, 1] - (P[:, 1] - c[1]) * F[:, 0]))
        out["extent_x"].append(dx)
        out["extent_y"].append(dy)
        out["capacity"].append(row["friction"] * N * 0.5 * np.hypot(dx, dy))
    return {k: np.asarray(v, dtype=float) for k, v in out.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_walk_arguments(ap, sim="dart")
    ap.set_defaults(speed=0.3, step_duration=0.6, single_support_fraction=0.4 / 0.6, steps=10)
    args = ap.parse_args()
    if args.sim != "dart":
        ap.error("--sim: contacts are DART's; only 'dart'")
    gait, mpc = walk_settings(args)  # --paper-weights and --mpc as the other probes take them
    rows = record_contacts()
    s = walk(WalkConfig(robot=args.robot, gait_overrides=gait, mpc_overrides=mpc, diagnose_failure=False)).summary
    print(
        f"{args.robot}, {args.speed} m/s x {args.step_duration} s: {s['steps_completed']}/{s['steps_planned']} steps, "
        f"fell: {s['fell']}"
    )
    for side in ("left", "right"):
        d = single_support(rows, side)
        if not d["points"].size:
            continue
        counts = np.bincount(d["points"].astype(int), minlength=5)[1:5] / d["points"].size
        ratio = np.abs(d["yaw_moment"]) / np.maximum(d["capacity"], 1e-9)
        print(
            f"{side} sole, {d['points'].size} DART steps of single support: 1 / 2 / 3 / 4 contact points "
            + " / ".join(f"{100 * c:.0f}%" for c in counts)
            + f"; patch x {np.median(d['extent_x']):.3f} m, y {np.median(d['extent_y']):.3f} m (median); "
            f"|yaw moment| median / p90 {np.percentile(np.abs(d['yaw_moment']), 50):.1f} / "
            f"{np.percentile(np.abs(d['yaw_moment']), 90):.1f} Nm; above friction's mu N r in {100 * np.mean(ratio > 1):.1f}%"
        )


if __name__ == "__main__":
    main()
