"""The physical and size bounds of every input, in one place (the CLI and the API check against them).

A value outside its bound is refused with one :class:`~jismpc.errors.ConfigError` naming the input,
the bound and the value; nothing is computed first. The bounds are generous for the humanoids this
package walks (G1, Talos: CoM 0.5-1 m high, steps of 0.5-1 s) and tight enough that no input can
make a run take hours, fill the memory, or hand the solver or the simulator numbers it cannot use.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

from jismpc.errors import ConfigError


@dataclass(frozen=True)
class Bound:
    """``lo <= value <= hi`` (``lo < value`` with ``lo_open``), in ``unit``; ``integer`` for counts."""

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False
    integer: bool = False
    hi_open: bool = False

    def describe(self) -> str:
        kind = "an integer" if self.integer else "a finite number"
        unit = f" {self.unit}" if self.unit else ""
        return f"{kind} in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}{unit}"

    def check(self, name: str, value: object) -> float | int:
        """``value`` as a float (int for counts) inside the bound, or a ConfigError naming ``name``."""
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ConfigError(f"{name}: expected {self.describe()}, got {value!r}")
        if self.integer and not isinstance(value, numbers.Integral):
            raise ConfigError(f"{name}: expected {self.describe()}, got {value!r}")
        if not self.contains(value):
            raise ConfigError(f"{name}: expected {self.describe()}, got {value!r}")
        return int(value) if self.integer else float(value)

    def contains(self, value: float) -> bool:
        try:
            value = float(value)
        except (OverflowError, TypeError, ValueError):
            return False
        return (
            math.isfinite(value)
            and (self.lo < value if self.lo_open else self.lo <= value)
            and (value < self.hi if self.hi_open else value <= self.hi)
        )


# the gait (jismpc.plan.footstep_plan.GaitParams)
SPEED = Bound(0.0, 2.0, "m/s")
STEP_DURATION = Bound(0.2, 5.0, "s")
SINGLE_SUPPORT = Bound(0.1, 5.0, "s")  # and < step_duration
DOUBLE_SUPPORT = Bound(0.02, 5.0, "s")  # step_duration - single_support: at least two control steps
STEPS = Bound(0, 200, "steps", integer=True)
DEADLINE = Bound(0.0, 1000.0, "ms")  # a simulated loop's controller deadline (0: none)
COM_HEIGHT = Bound(0.2, 2.0, "m")
SWING_HEIGHT = Bound(0.005, 0.5, "m")
STANCE_TIME = Bound(0.0, 10.0, "s", lo_open=True)  # the initial and final double supports (a plan file's)
# footstep sources (jismpc.plan.footsteps): a repeated step's displacement and turn, a target pose
STEP_OFFSET = Bound(-2.0, 2.0, "m")
STEP_TURN = Bound(-0.5, 0.5, "rad")  # jismpc.plan.footsteps.MAX_STEP_YAW
TARGET = Bound(-100.0, 100.0, "m")  # with strides >= 0.01 m: at most ~14,000 steps, refused beyond STEPS
TARGET_YAW = Bound(-math.pi, math.pi, "rad")
# a push (jismpc.sim.dart.Push)
PUSH_FORCE = Bound(0.0, 5000.0, "N")
PUSH_ANGLE = Bound(-3600.0, 3600.0, "deg")
CAMPAIGN_FORCE = Bound(1.0, 5000.0, "N")  # a push campaign's forces (a radial plot of 1e-311 N fails)
PUSH_DURATION = Bound(0.0, 5.0, "s", lo_open=True)
PUSH_TIME = Bound(0.0, 1000.0, "s")  # and inside the plan
# campaigns and grids
DIRECTIONS = Bound(1, 360, "directions", integer=True)
WORKERS = Bound(1, 256, "workers", integer=True)
FRACTION = Bound(0.0, 1.0, lo_open=True, hi_open=True)  # single support / step duration
STRIDE = Bound(0.0, 2.0, "m", lo_open=True)  # a sweep's largest stride
GRID_POINTS = 500  # values one LO:HI:STEP range may expand to
SWEEP_GAITS = 500  # gaits one sweep may walk
# the controllers (jismpc.control.mpc.MPCParams, jismpc.control.ismpc.ISMPCParams) and their step()
HORIZON_NODES = Bound(2, 1000, "nodes", integer=True)  # C and H
TIME = Bound(-1e6, 1e6, "s")  # a controller's clock
ANGLE = Bound(-1e4, 1e4, "rad")  # a joint angle or a base angle
VELOCITY = Bound(-1e4, 1e4, "m/s or rad/s")  # a joint, base or CoM velocity
POSITION = Bound(-1e5, 1e5, "m")  # a base or CoM position


def check_gait(
    speed: float, step_duration: float, single_support: float, steps: int | None = None, com_height: float | None = None
) -> None:
    """The bounds of one gait; ``single_support`` strictly inside ``step_duration`` with a double support."""
    SPEED.check("speed", speed)
    STEP_DURATION.check("step_duration", step_duration)
    SINGLE_SUPPORT.check("single_support", single_support)
    if not step_duration - single_support >= DOUBLE_SUPPORT.lo - 1e-12:
        raise ConfigError(
            f"single_support: expected at most step_duration - {DOUBLE_SUPPORT.lo:g} s = "
            f"{step_duration - DOUBLE_SUPPORT.lo:g} s (a double support), got {single_support!r}"
        )
    if steps is not None:
        STEPS.check("steps", steps)
    if com_height is not None:
        COM_HEIGHT.check("com_height", com_height)


def plan_duration(gait) -> float:
    """How long a GaitParams' plan lasts (s), as jismpc.plan.footstep_plan.FootstepPlan times it."""
    n = gait.steps
    walking = (n - 1) * gait.step_duration + gait.single_support if n else 0.0
    return gait.initial_double_support + walking + gait.final_double_support


def check_walk(gait, push=None) -> None:
    """A walk's gait (a jismpc.plan.footstep_plan.GaitParams) inside the bounds; its push (jismpc.sim.dart.Push) inside the plan."""
    com_height = gait.com_height
    check_gait(gait.speed, gait.step_duration, gait.single_support, gait.steps, com_height)
    SWING_HEIGHT.check("swing_height", gait.swing_height)
    if push is None:
        return
    PUSH_ANGLE.check("push angle_deg", push.angle_deg)
    PUSH_FORCE.check("push force_n", push.force_n)
    PUSH_DURATION.check("push duration_s", push.duration_s)
    end = plan_duration(gait)
    if not PUSH_TIME.contains(push.time_s) or push.time_s >= end:
        raise ConfigError(f"push time_s: expected a start in [0, {end:g}) s, inside the plan, got {push.time_s!r}")


def check_options(controller: str, track: str, mpc_overrides: dict, settings: set[str]) -> None:
    """Options a controller would ignore or not know: IS-MPC tracks no feasibility region; ``mpc_overrides``
    must name its settings (``settings``: the fields of jismpc.control.mpc.MPCParams or jismpc.control.ismpc.ISMPCParams)."""
    if controller == "is" and track != "feasibility":
        raise ConfigError(f"track: {track!r} is JIS-MPC's option; the IS-MPC baseline tracks the ZMP box's center")
    if not isinstance(mpc_overrides, dict):
        raise ConfigError(f"mpc_overrides: expected a dict, got {type(mpc_overrides).__name__}")
    unknown = sorted(set(mpc_overrides) - settings)
    if unknown:
        raise ConfigError(
            f"mpc_overrides: {unknown} not settings of the {controller!r} controller; valid: {sorted(settings)}"
        )


def parse_values(name: str, text: str, bound: Bound, max_points: int = GRID_POINTS) -> list[float]:
    """``LO:HI:STEP`` (LO, LO + STEP, ... up to HI) or ``A,B,C`` as floats, each inside ``bound``; at most
    ``max_points`` values, counted before any list is built; a ConfigError naming ``name`` otherwise."""
    text = text.strip()
    if ":" in text:
        try:
            lo, hi, step = (float(x) for x in text.split(":"))
        except ValueError:
            raise ConfigError(f"{name}: expected LO:HI:STEP or A,B,C, got {text!r}") from None
        if not all(math.isfinite(x) for x in (lo, hi, step)) or step <= 0 or hi < lo:
            raise ConfigError(f"{name}: expected finite LO <= HI and STEP > 0, got {text!r}")
        count = math.floor((hi - lo) / step + 1e-9) + 1
        if count > max_points:
            raise ConfigError(f"{name}: {text!r} has {count} values, at most {max_points} allowed")
        values = [round(lo + i * step, 12) for i in range(count)]
    else:
        try:
            values = [float(x) for x in text.split(",") if x.strip()]
        except ValueError:
            raise ConfigError(f"{name}: expected LO:HI:STEP or A,B,C, got {text!r}") from None
        if len(values) > max_points:
            raise ConfigError(f"{name}: {len(values)} values, at most {max_points} allowed")
    if not values:
        raise ConfigError(f"{name}: no values in {text!r}")
    for v in values:
        bound.check(name, v)
    if len(set(values)) != len(values):
        raise ConfigError(f"{name}: repeated values in {text!r}")
    return values
