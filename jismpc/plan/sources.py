"""What a walk (jismpc.app.run.WalkConfig.footsteps) builds its footprints from: a generator's parameters
(:class:`Repeat`, :class:`ToPose` of jismpc.plan.footsteps) or a plan file (:class:`PlanFile`), and the file
format (:func:`to_json`, :func:`load`)::

    {"footsteps": [{"x": 0.0, "y": -0.1185, "yaw": 0.0, "side": "right"}, ...],
     "step_duration": 1.0, "single_support": 0.7}

with the gait's timing fields optional (jismpc.plan.footsteps.TIMING_FIELDS).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from jismpc import bounds, checks
from jismpc.errors import ConfigError
from jismpc.plan.footsteps import MAX_STEP_YAW, TIMED, TIMING_FIELDS, TURN_STEP, Footprint, repeat, to_pose


@dataclass(frozen=True)
class Repeat:
    """:func:`repeat` of the gait's ``steps``: every footprint (dx, dy) m from the previous one in the current
    heading frame, turned dyaw rad."""

    dx: float
    dy: float = 0.0
    dyaw: float = 0.0

    def __post_init__(self) -> None:
        for name in ("dx", "dy"):
            object.__setattr__(self, name, bounds.STEP_OFFSET.check(name, getattr(self, name)))
        object.__setattr__(self, "dyaw", bounds.STEP_TURN.check("dyaw", self.dyaw))

    uses_speed = False  # the stride is dx, dy: the gait's speed is not used

    def build(self, gait, left, right) -> list[Footprint]:
        return repeat(left, right, self.dx, self.dy, self.dyaw, gait.steps, gait.first_swing, gait.first_step)

    def describe(self, steps: int) -> str:
        return f"{steps} steps of ({self.dx:+g} m, {self.dy:+g} m, {self.dyaw:+g} rad)"

    def as_dict(self) -> dict:
        return {"kind": "repeat", "dx": self.dx, "dy": self.dy, "dyaw": self.dyaw}


@dataclass(frozen=True)
class ToPose:
    """:func:`to_pose` to (x, y, yaw) in the world frame, strides up to the gait's step length (speed x step
    duration), turns up to ``turn`` rad a step; the number of steps is the plan's."""

    x: float
    y: float
    yaw: float
    turn: float = TURN_STEP

    def __post_init__(self) -> None:
        for name in ("x", "y"):
            object.__setattr__(self, name, bounds.TARGET.check(name, getattr(self, name)))
        object.__setattr__(self, "yaw", bounds.TARGET_YAW.check("yaw", self.yaw))
        object.__setattr__(self, "turn", checks.positive("turn", self.turn))
        if self.turn > MAX_STEP_YAW:
            raise ConfigError(f"turn: expected at most MAX_STEP_YAW = {MAX_STEP_YAW} rad a step, got {self.turn!r}")

    uses_speed = True  # the stride is the gait's step length

    def build(self, gait, left, right) -> list[Footprint]:
        return to_pose(left, right, self.x, self.y, self.yaw, gait.step_length, self.turn, gait.first_swing)

    def describe(self, steps: int) -> str:
        return f"{steps} steps to ({self.x:g}, {self.y:g}) m, yaw {self.yaw:g} rad"

    def as_dict(self) -> dict:
        return {"kind": "to_pose", "x": self.x, "y": self.y, "yaw": self.yaw, "turn": self.turn}


@dataclass(frozen=True)
class PlanFile:
    """A plan file (:func:`load`), read and checked when made: its footprints and timing fields."""

    path: Path
    prints: tuple[Footprint, ...] = field(init=False, repr=False, compare=False)
    timing: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "path", Path(self.path))
        prints, timing = load(self.path)
        object.__setattr__(self, "prints", tuple(prints))
        object.__setattr__(self, "timing", timing)

    uses_speed = False  # the footprints set the strides

    def build(self, gait, left, right) -> list[Footprint]:
        return list(self.prints)

    def describe(self, steps: int) -> str:
        return f"{steps} steps of {self.path.name}"

    def as_dict(self) -> dict:
        return {"kind": "file", "path": str(self.path)}


SOURCES = (Repeat, ToPose, PlanFile)


def source(value: object):
    """A walk's footstep source: None (the gait's straight walk), a Repeat, ToPose or PlanFile, a path to a
    plan file (str or os.PathLike), or a ``(dx, dy, dyaw)`` repeat."""
    if value is None or isinstance(value, SOURCES):
        return value
    if isinstance(value, (str, os.PathLike)):
        return PlanFile(Path(value))
    if isinstance(value, (tuple, list)) and len(value) == 3:
        return Repeat(*value)
    raise ConfigError(
        f"footsteps: expected None, a plan file's path, a (dx, dy, dyaw) repeat or one of "
        f"{[c.__name__ for c in SOURCES]}, got {value!r}"
    )


# --- the file -------------------------------------------------------------------------------------------


def to_json(footprints, timing: dict | None = None) -> str:
    """The plan file's text: ``{"footsteps": [...], <timing fields>}`` (:data:`TIMING_FIELDS`), one footprint a
    line (with its own ``step_duration``, ``single_support`` where it has them), lengths and angles rounded to
    1e-9."""
    timing = dict(timing or {})
    unknown = sorted(set(timing) - set(TIMING_FIELDS))
    if unknown:
        raise ConfigError(f"timing: unknown field(s) {unknown}; valid: {list(TIMING_FIELDS)}")
    rows = [Footprint.of(f, f"footsteps[{i}]") for i, f in enumerate(footprints)]

    def number(x: float) -> float:
        return round(x, 9) + 0.0  # + 0.0: no -0.0

    def entry(f: Footprint) -> str:
        own = {k: getattr(f, k) for k in TIMED if getattr(f, k) is not None}
        return json.dumps({"x": number(f.x), "y": number(f.y), "yaw": number(f.yaw), "side": f.side, **own})

    lines = [entry(f) for f in rows]
    fields = [f'"{k}": {json.dumps(float(timing[k]))}' for k in TIMING_FIELDS if k in timing]
    body = ",\n".join(['"footsteps": [\n  ' + ",\n  ".join(lines) + "\n ]", *fields])
    return "{\n " + body.replace('\n"', '\n "') + "\n}\n"


def load(path: str | os.PathLike) -> tuple[list[Footprint], dict[str, float]]:
    """A plan file's footprints and timing fields (checked by :func:`jismpc.files.read_footsteps`)."""
    from jismpc.files import read_footsteps

    doc = read_footsteps(Path(path))
    return [Footprint(*row) for row in doc["footsteps"]], doc["timing"]
