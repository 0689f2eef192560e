"""The iteration time the user gets: closed-loop walks in DART, one per gait and robot, as ``jismpc walk`` runs them.

    python bench/gait_walks.py                                    # every walk of WALKS (~10 min)
    python bench/gait_walks.py --walks g1:standard,talos:long-step --steps 4 --json /tmp/walks.json
    python bench/gait_walks.py --qp-solver proxqp                 # every walk with another of JIS-MPC's adapters

A walk is ``ROBOT:GAIT`` (a gait preset of ``jismpc.plan.footstep_plan.GAITS``) or ``ROBOT:GAIT:push`` (the push campaign's
40 N from 225 deg at 3 s for 0.1 s). Per walk: outcome, steps, QP failures, deadline misses and fallbacks, the
controller's step time (median / p95 / max), the median of its parts, and the real-time factor (simulated over
wall time, the simulator's own time included), and how many steps took longer than a 100 Hz loop's 8 ms. The
controller is the one ``jismpc walk`` builds: the robot's preset and its gait tuning, without a deadline unless
``--deadline-ms`` asks for one (as ``jismpc walk --deadline-ms``). ``bench/iter_time.py`` prints the same table
(``--walks``).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass

from jismpc.app.run import TIMING_PARTS, WalkConfig, outcome, walk
from jismpc.control.solvers import SOLVERS, make_solver
from jismpc.errors import ConfigError
from jismpc.model.robot import ROBOTS
from jismpc.plan.footstep_plan import GAITS
from jismpc.sim.dart import Push

WALKS = (
    "g1:standard",
    "g1:short-step",
    "g1:long-step",
    "talos:standard",
    "talos:short-step",
    "talos:long-step",
    "g1:standard:push",
    "talos:standard:push",
)
PUSH = Push(225.0, 40.0, 3.0, 0.1)
PUSHED_STEPS = 6  # a pushed walk takes at least this many steps: its plan must outlast the push at 3 s


@dataclass(frozen=True)
class Walk:
    """One walk of the table: a robot, a gait preset, pushed or not."""

    robot: str
    gait: str
    push: bool = False

    @classmethod
    def parse(cls, text: str) -> Walk:
        parts = text.strip().split(":")
        if len(parts) not in (2, 3) or (len(parts) == 3 and parts[2] != "push"):
            raise ConfigError(f"--walks: {text!r} is not ROBOT:GAIT or ROBOT:GAIT:push")
        if parts[0] not in ROBOTS:
            raise ConfigError(f"--walks: unknown robot {parts[0]!r} in {text!r}; valid: {sorted(ROBOTS)}")
        if parts[1] not in GAITS:
            raise ConfigError(f"--walks: unknown gait {parts[1]!r} in {text!r}; valid: {sorted(GAITS)}")
        return cls(parts[0], parts[1], len(parts) == 3)

    @property
    def name(self) -> str:
        return f"{self.robot}:{self.gait}" + (":push" if self.push else "")


def parse_walks(text: str) -> tuple[Walk, ...]:
    """``all`` (WALKS), ``none``, or a comma-separated list of walks."""
    if text == "none":
        return ()
    return tuple(Walk.parse(w) for w in (WALKS if text == "all" else text.split(",")))


def run_walk(w: Walk, steps: int | None = None, deadline_ms: float = 0.0, qp_solver: str | None = None) -> dict:
    """One closed-loop walk in DART (``qp_solver``: JIS-MPC's, None: the preset's); its row, from the summary."""
    if steps is not None and w.push:
        steps = max(steps, PUSHED_STEPS)
    gait = {"steps": steps} if steps is not None else {}
    s = walk(
        WalkConfig(
            robot=w.robot,
            gait=w.gait,
            gait_overrides=gait,
            push=PUSH if w.push else None,
            diagnose_failure=False,
            deadline_ms=deadline_ms,
            mpc_overrides={} if qp_solver is None else {"qp_solver": qp_solver},
        )
    ).summary
    return dict(
        walk=w.name,
        outcome=outcome(s),
        steps=f"{s['steps_completed']}/{s['steps_planned']}",
        qp_failures=s["qp_failures"],
        over_budget_steps=s["over_budget_steps"],
        deadline_ms=deadline_ms,
        deadline_misses=s["deadline_misses"],
        fallbacks=s["fallbacks"],
        iter_ms=s["iter_ms"],
        parts_ms=s["iter_parts_ms"],
        real_time_factor=s["real_time_factor"],
        qp_solver=s["qp_solver"],
        iterations=s["iterations"],
    )


def walk_table(
    walks: tuple[Walk, ...], steps: int | None = None, say=None, deadline_ms: float = 0.0, qp_solver: str | None = None
) -> list[dict]:
    rows = []
    for w in walks:
        if say is not None:
            say(f"walking {w.name} in DART")
        rows.append(run_walk(w, steps, deadline_ms, qp_solver))
    return rows


def format_table(rows: list[dict]) -> str:
    head = (
        f"{'walk':<22s}{'outcome':>9s}{'steps':>7s}{'QP fail':>8s}{'> 8 ms':>7s}{'fallbk':>7s}{'median':>8s}{'p95':>7s}"
        f"{'max':>7s}  " + " / ".join(TIMING_PARTS) + " (median ms)  real-time"
    )
    lines = [head]
    for r in rows:
        ms, parts = r["iter_ms"], r["parts_ms"]
        split = " / ".join("-" if parts[p] is None else f"{parts[p]:.2f}" for p in TIMING_PARTS)
        lines.append(
            f"{r['walk']:<22s}{r['outcome']:>9s}{r['steps']:>7s}{r['qp_failures']:8d}{r['over_budget_steps']:7d}"
            f"{r['fallbacks']:7d}"
            f"{ms['median']:8.2f}{ms['p95']:7.2f}{ms['max']:7.1f}  {split:<36s}{r['real_time_factor']:6.2f}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--walks", default="all", help=f"all, none, or ROBOT:GAIT[:push],...; all = {','.join(WALKS)}")
    ap.add_argument(
        "--steps",
        type=int,
        default=None,
        help=f"steps of every walk (default: each gait preset's; a pushed walk at least {PUSHED_STEPS})",
    )
    ap.add_argument(
        "--deadline-ms",
        type=float,
        default=0.0,
        help="JIS-MPC's deadline per step, as jismpc walk --deadline-ms (default 0: none)",
    )
    ap.add_argument(
        "--qp-solver", default=None, help=f"JIS-MPC's QP solver, one of {list(SOLVERS)} (default: the preset's)"
    )
    ap.add_argument("--json", default=None, help="write the rows to this file")
    a = ap.parse_args(argv)
    try:
        walks = parse_walks(a.walks)
        if a.steps is not None and a.steps < 1:
            raise ConfigError(f"--steps: expected at least 1, got {a.steps}")
        if a.qp_solver is not None:
            make_solver(a.qp_solver)  # an unknown name or a missing package: ConfigError listing the valid ones
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        say = lambda text: print(text, file=sys.stderr)  # noqa: E731
        rows = walk_table(walks, a.steps, say=say, deadline_ms=a.deadline_ms, qp_solver=a.qp_solver)
    except ConfigError as exc:  # a deadline out of bounds, checked by WalkConfig
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(format_table(rows))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
