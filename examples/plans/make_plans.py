"""Write the footstep plan files of issue #26's walks (docs/footsteps.md, "The walks of the footstep issue").

A plan file starts from its robot's standing soles, so each walk has one file per robot:
``examples/plans/<walk>_<robot>.json``. Run ``python examples/plans/make_plans.py`` to rewrite them all
(``--robot`` and ``--walk`` for fewer, ``--out`` elsewhere).

- ``turn_in_place``: a step in place, 6 steps turning the walking frame pi/12 each (90 degrees), the feet
  closing: 8 steps; then 6 steps turning back (-90 degrees) and the close: 15 steps in all.
- ``quarter_circle``: a quarter of a 1 m circle, 8 chords of pi/16 between a step in place and the close: 10
  steps (the footprints of ``jismpc plan --step 0.196034,0,0.19635 --steps 10``), each step pi/16 / 0.2 =
  0.982 s long (0.7 of it on one foot), so the arc is walked at 0.2 m/s.
- ``sidesteps``: 6 sidesteps of 0.08 m to the left, each foot 0.08 m at a step (the left foot out, the
  right one closing to the standing width, never narrower) after a step in place, the left foot in place,
  6 to the right: 14 steps.
- ``zigzag``: 0.2 m strides whose heading turns 15 degrees a step, +15, 0, -15, 0, +15, ...: a 30-degree
  change every two steps, between a step in place and the close: 10 steps. The feet 2 cm wider apart than
  standing (the step in place widens them): at Talos's standing width the swing passes over the other sole.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from jismpc.app.run import make_plan
from jismpc.model.robot import Robot
from jismpc.plan import footsteps as fsteps
from jismpc.plan import sources
from jismpc.plan.footstep_plan import GAITS

HERE = Path(__file__).resolve().parent
ROBOTS = ("g1", "talos", "romeo")
# m each foot: at the standing width Talos's swing passes over the other sole turned 15 degrees in
ZIGZAG_WIDEN = 0.02
# s: the quarter circle's arc of pi/16 a step at 0.2 m/s, 0.7 of each step on one foot (the standard gait's share)
QUARTER_STEP = math.pi / 16 / 0.2
TIMING = {"quarter_circle": {"step_duration": QUARTER_STEP, "single_support": 0.7 * QUARTER_STEP}}


def standing_soles(robot: str) -> dict[str, np.ndarray]:
    """The robot's standing soles (x, y, yaw), as `jismpc plan` starts from them."""
    plan = make_plan(Robot(robot), GAITS["standard"].replace(steps=0), sources.Repeat(0.0))
    return {f.side: np.array([f.x, f.y, f.yaw]) for f in plan.footprints[:2]}


def frame_walk(soles: dict[str, np.ndarray], first_swing: str, frames, widen: float = 0.0) -> list[fsteps.Footprint]:
    """The two standing soles (``first_swing`` first), then one footprint per walking-frame pose (x, y, yaw),
    the sides alternating, each foot at its standing lateral offset (``widen`` m further out) and yaw in the
    frame."""
    other = "left" if first_swing == "right" else "right"
    mid = (soles["left"][:2] + soles["right"][:2]) / 2
    theta0 = fsteps.mean_yaw(soles["left"][2], soles["right"][2])
    lateral = fsteps.rotation(theta0)[:, 1]
    offset = {side: float((soles[side][:2] - mid) @ lateral) for side in soles}
    offset = {side: value + math.copysign(widen, value) for side, value in offset.items()}
    prints = [fsteps.Footprint(*soles[side][:2], float(soles[side][2]), side) for side in (first_swing, other)]
    for k, (x, y, yaw) in enumerate(frames):
        side = first_swing if k % 2 == 0 else other
        xy = np.array([x, y]) + fsteps.rotation(yaw) @ (0.0, offset[side])
        prints.append(fsteps.Footprint(*xy, yaw + float(soles[side][2]) - theta0, side))
    return prints


def moves(start, steps) -> list[tuple[float, float, float]]:
    """Frame poses from ``start`` (x, y, yaw): each (dx, dy, dyaw) moves the frame (dx, dy) in its heading,
    then turns it dyaw."""
    x, y, yaw = start
    out = []
    for dx, dy, dyaw in steps:
        x, y = np.array([x, y]) + fsteps.rotation(yaw) @ (dx, dy)
        yaw += dyaw
        out.append((float(x), float(y), float(yaw)))
    return out


def walks(soles) -> dict[str, list[fsteps.Footprint]]:
    mid = (soles["left"][:2] + soles["right"][:2]) / 2
    start = (*mid, 0.0)
    turn = math.pi / 12
    there = moves(start, [(0, 0, turn)] * 6)
    back = moves(there[-1], [(0, 0, -turn)] * 6)
    arc = math.pi / 16
    chord = 2.0 * math.sin(arc / 2)  # 1 m radius
    circle = moves(start, [(chord, 0, arc)] * 8)
    side = 0.08
    left = [start]
    for _ in range(3):  # the left foot out, the right one closing: each a sidestep of the frame's 0.08 m
        left += [(left[-1][0], left[-1][1] + side, 0.0)] * 2
    right = [left[-1]]
    for _ in range(3):
        right += [(right[-1][0], right[-1][1] - side, 0.0)] * 2
    zig = math.radians(15)
    zigzag = moves(start, [(0.2, 0, zig), (0.2, 0, -zig), (0.2, 0, -zig), (0.2, 0, zig)] * 2)
    return {
        # right in place, left leads the counter-clockwise turn, the last left closes; right leads back
        "turn_in_place": frame_walk(soles, "right", [start, *there, there[-1], *back, back[-1]]),
        "quarter_circle": frame_walk(soles, "right", [start, *circle, circle[-1]]),
        # the right foot steps in place between: the left leads to the left, the right to the right
        "sidesteps": frame_walk(soles, "right", [start, *left[1:], *right]),
        "zigzag": frame_walk(soles, "right", [start, *zigzag, zigzag[-1]], widen=ZIGZAG_WIDEN),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", choices=ROBOTS, action="append", help="default: all")
    parser.add_argument("--walk", action="append", help="default: all")
    parser.add_argument("--out", type=Path, default=HERE, help="folder to write to (default: examples/plans)")
    args = parser.parse_args()
    for robot in args.robot or ROBOTS:
        for name, prints in walks(standing_soles(robot)).items():
            if args.walk and name not in args.walk:
                continue
            path = args.out / f"{name}_{robot}.json"
            path.write_text(sources.to_json(prints, TIMING.get(name)))
            print(f"{path}: {len(prints) - 2} steps")


if __name__ == "__main__":
    main()
