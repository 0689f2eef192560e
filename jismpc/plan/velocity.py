"""Velocity commands: the footprints of the next steps from a command (vx, vy, wz), and a walk steered by them.

A command is a velocity of the robot's walking frame in its own heading frame: vx forward and vy to the left
(m/s), wz counter-clockwise (rad/s). Each step moves the walking frame by the command over one step duration
(the exact motion of a frame moving at that constant velocity, an arc when wz != 0), turns it by ``wz T``, and
lands the next foot at its lateral offset in the frame (the feet keep their standing separation and their yaw in
the frame; the sides alternate; sideways, the foot on the side of the motion leads and the other closes to the
standing separation). A zero command closes the feet: the next step lands beside the other foot and
the walk stops there, in double support. :func:`footprints` is that planner, as a function of the last two
footprints.

A controller (JIS-MPC, IS-MPC: :class:`VelocityControl`) follows a command while it walks: ``set_velocity``
re-plans the footsteps that have not lifted off yet (the current swing's landing footprint is kept), and every
step it tops the plan up so that it always holds :func:`lookahead` steps at the command past the current one,
then a closing step (the plan is always a whole walk, ending feet together). A command given at time ``t``
moves the steps lifting off after ``t``. Limits (:class:`VelocityLimits`, per step) are refused with a
ConfigError naming the component, or clamped on request.

A schedule (:class:`Schedule`, :func:`read_schedule`) is piecewise constant: rows ``time vx vy wz``, the first at
time 0, the times increasing, the last one the stop ``0 0 0`` (a stop ends the walk: no zero row before it).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from jismpc import bounds, checks
from jismpc.errors import ConfigError
from jismpc.plan.footsteps import FEET, MAX_STEP_YAW, Footprint, mean_yaw, rotation

LIFT_TOLERANCE = 1e-9  # s: a step whose lift-off is this close after t has lifted at t
_SAME = (1e-6, 1e-6)  # m, rad: a foot already this close to its closing footprint does not step


@dataclass(frozen=True)
class Command:
    """A velocity of the walking frame, in its heading frame: vx, vy (m/s), wz (rad/s)."""

    vx: float = 0.0
    vy: float = 0.0
    wz: float = 0.0

    def __post_init__(self) -> None:
        for name in ("vx", "vy", "wz"):
            object.__setattr__(self, name, bounds.VELOCITY.check(name, getattr(self, name)))

    @property
    def zero(self) -> bool:
        return self.vx == 0.0 and self.vy == 0.0 and self.wz == 0.0

    def move(self, duration: float) -> tuple[float, float, float]:
        """The frame's motion (dx, dy, dyaw) over ``duration`` s, dx and dy in its heading frame at the start:
        ``int_0^T R(wz s) (vx, vy) ds``, the chord of the arc when wz != 0."""
        phi = self.wz * duration
        d = np.array([self.vx, self.vy]) * duration
        if abs(phi) > 1e-12:
            d = (math.sin(phi / 2) / (phi / 2)) * (rotation(phi / 2) @ d)
        return float(d[0]), float(d[1]), float(phi)

    def as_list(self) -> list[float]:
        return [self.vx, self.vy, self.wz]


@dataclass(frozen=True)
class VelocityLimits:
    """Per-step bounds of the walking frame's motion: ``forward`` and ``backward`` (m, >= 0), ``side`` (m, the
    frame's shift each step; each foot moves twice that over its own step) and ``turn`` (rad, at most
    jismpc.plan.footsteps.MAX_STEP_YAW: the feet's relative yaw). A command's limit is the step's over the step
    duration (0.3 m forward with 1 s steps: 0.3 m/s)."""

    forward: float = 0.3
    backward: float = 0.15
    side: float = 0.08
    turn: float = 0.4

    def __post_init__(self) -> None:
        for name in ("forward", "backward", "side", "turn"):
            if checks.real(name, getattr(self, name)) < 0.0:
                raise ConfigError(f"{name}: expected a limit >= 0, got {getattr(self, name)!r}")
        if self.turn > MAX_STEP_YAW:
            raise ConfigError(f"turn: expected at most MAX_STEP_YAW = {MAX_STEP_YAW} rad a step, got {self.turn!r}")

    def check(self, command: Command, step_duration: float, clamp: bool = False, name: str = "command") -> Command:
        """``command`` within the limits at ``step_duration``: as is, clamped (``clamp``), or a ConfigError naming
        the component, the limit and both as per-step amounts."""
        T = checks.positive("step_duration", step_duration)
        ranges = {"vx": (-self.backward, self.forward), "vy": (-self.side, self.side), "wz": (-self.turn, self.turn)}
        values = {}
        for comp, (lo, hi) in ranges.items():
            value = getattr(command, comp)
            lo_v, hi_v = lo / T, hi / T
            if not lo_v - 1e-12 <= value <= hi_v + 1e-12:
                if not clamp:
                    unit, per = ("rad/s", "rad") if comp == "wz" else ("m/s", "m")
                    raise ConfigError(
                        f"{name}: {comp} = {value:g} {unit} is {value * T:g} {per} a {T:g} s step, beyond "
                        f"[{lo:g}, {hi:g}] {per} a step ([{lo_v:g}, {hi_v:g}] {unit}; VelocityLimits)"
                    )
                value = min(max(value, lo_v), hi_v)
            values[comp] = value
        return Command(**values)


@dataclass(frozen=True)
class Stance:
    """Where each foot stands in the walking frame: its lateral offset (m) and yaw (rad), from standing soles."""

    offset: dict
    turn: dict

    @classmethod
    def of(cls, a: Footprint, b: Footprint) -> Stance:
        """The stance of two standing footprints of both sides (a plan's initial two)."""
        soles = {f.side: f for f in (a, b)}
        if set(soles) != set(FEET):
            raise ConfigError("stance: expected a left and a right footprint")
        theta = mean_yaw(soles["left"].yaw, soles["right"].yaw)
        mid = (soles["left"].xy + soles["right"].xy) / 2
        normal = rotation(theta)[:, 1]
        return cls({f: float((soles[f].xy - mid) @ normal) for f in FEET}, {f: soles[f].yaw - theta for f in FEET})

    def frame(self, f: Footprint) -> tuple[np.ndarray, float]:
        """The walking frame (origin, heading) that puts ``f`` where it is."""
        theta = f.yaw - self.turn[f.side]
        return f.xy - rotation(theta) @ (0.0, self.offset[f.side]), theta

    def place(self, origin: np.ndarray, theta: float, side: str) -> Footprint:
        """The footprint of ``side`` in the walking frame (origin, heading)."""
        return Footprint(*(origin + rotation(theta) @ (0.0, self.offset[side])), theta + self.turn[side], side)


def footprints(
    support: Footprint,
    last: Footprint,
    command: Command,
    step_duration: float,
    stance: Stance,
    steps: int,
    first: float = 1.0,
) -> list[Footprint]:
    """The footprints after ``support`` then ``last`` (the last two of a list, of both sides): ``steps`` steps each
    moving the walking frame (:class:`Stance`, from ``last``) by ``command`` over ``step_duration`` (the first
    one ``first`` times that: 0 steps in place), then a step closing beside the previous (none if that foot is
    there already). Sideways, the foot on the side of ``vy`` leads: its steps move the frame ``2 vy`` sideways,
    the other foot's 0, so the trailing foot closes to the standing width and the stance never narrows. A
    zero command: only the closing step beside ``last``."""
    if support.side == last.side:
        raise ConfigError(f"footprints: support and last must be of both sides, got two {last.side}")
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
        raise ConfigError(f"steps must be an integer >= 0, got {steps!r}")
    origin, theta = stance.frame(last)
    out, side = [], support.side
    if not command.zero:
        T = checks.positive("step_duration", step_duration)
        lead = "left" if command.vy > 0 else "right"
        moves = {
            foot: Command(command.vx, 2.0 * command.vy if foot == lead else 0.0, command.wz).move(T) for foot in FEET
        }
        for k in range(steps):
            s = first if k == 0 else 1.0
            dx, dy, dyaw = moves[side]
            origin, theta = origin + s * (rotation(theta) @ (dx, dy)), theta + s * dyaw
            out.append(stance.place(origin, theta, side))
            side = last.side if side == support.side else support.side
    close = stance.place(*stance.frame(out[-1] if out else last), side)
    was = out[-2] if len(out) >= 2 else (last if out else support)  # where the closing foot stands
    if np.hypot(*(close.xy - was.xy)) > _SAME[0] or abs(close.yaw - was.yaw) > _SAME[1]:
        out.append(close)
    return out


def lookahead(preview: float, step_duration: float) -> int:
    """Steps at the command a plan keeps past the current one: enough that a controller's preview of
    ``preview`` s never reaches the closing step while the command is not zero."""
    return int(math.ceil(checks.positive("preview", preview) / checks.positive("step_duration", step_duration))) + 1


class VelocityPlanner:
    """Follows a command on a jismpc.plan.footstep_plan.FootstepPlan, re-planning it in place (FootstepPlan.replan)."""

    def __init__(self, plan, preview: float, limits: VelocityLimits | None = None):
        self.plan = plan
        self.limits = VelocityLimits() if limits is None else limits
        self.stance = Stance.of(*plan.footprints[:2])
        self.ahead = lookahead(preview, plan.gait.step_duration)
        self.command: Command | None = None
        self._lifted = -1  # steps lifted off at the last re-plan

    def set(self, command: Command, t: float, clamp: bool = False) -> Command:
        """Follow ``command`` from ``t``: the steps lifting off after ``t`` re-planned. Returns the command
        followed (clamped with ``clamp``); a ConfigError, the plan unchanged, if it is beyond the limits or the
        plan cannot take it (a stop already under way, a footprint the checks refuse)."""
        if not isinstance(command, Command):
            raise ConfigError(f"command: expected a Command, got {type(command).__name__}")
        command = self.limits.check(command, self.plan.gait.step_duration, clamp)
        self._replan(command, checks.time("t", t))
        self.command = command
        return command

    def update(self, t: float) -> bool:
        """Top the plan up at ``t`` (a non-zero command, a step lifted off since the last re-plan): True if re-planned."""
        if self.command is None or self.command.zero:
            return False
        if self.plan.steps_lifted(t + LIFT_TOLERANCE) == self._lifted:
            return False
        self._replan(self.command, t)
        return True

    def _replan(self, command: Command, t: float) -> None:
        plan = self.plan
        kept = 2 + plan.steps_lifted(t + LIFT_TOLERANCE)
        prints = plan.footprints[:kept]
        first = plan.gait.first_step if kept == 2 else 1.0
        prints = prints + footprints(
            prints[-2], prints[-1], command, plan.gait.step_duration, self.stance, self.ahead, first
        )
        if len(prints) - 2 > bounds.STEPS.hi:
            raise ConfigError(
                f"velocity: the walk would plan {len(prints) - 2} steps, more than a plan's "
                f"{bounds.STEPS.hi} (bounds.STEPS)"
            )
        plan.replan(t, prints)
        self._lifted = kept - 2


class VelocityControl:
    """``set_velocity`` for a controller that holds ``plan`` and ``params`` (C, H, delta): JIS-MPC and IS-MPC.
    Its ``step`` calls :meth:`_follow_velocity` first; :meth:`_plan_changed` refreshes what it caches from the plan."""

    velocity_limits: VelocityLimits | None = None  # None: VelocityLimits()
    _velocity: VelocityPlanner | None = None
    _velocity_t: float = 0.0  # the plan's time at the last step
    _t_start: float = 0.0  # the loop's time at the plan's time 0 (a controller's reset moves it)

    def set_velocity(
        self, vx: float, vy: float = 0.0, wz: float = 0.0, t: float | None = None, clamp: bool = False
    ) -> Command:
        """Steer the walk: the footsteps lifting off after ``t`` (the loop's time; default: the last ``step``'s) re-planned
        for the command (vx, vy m/s, wz rad/s, in the heading frame); the swing in progress keeps its footprint.
        A zero command stops the walk, the feet side by side. Returns the command followed (clamped within
        ``velocity_limits`` with ``clamp``, else refused beyond them: ConfigError, the plan unchanged)."""
        if self._velocity is None:
            p = self.params
            self._velocity = VelocityPlanner(self.plan, (p.C + p.H) * p.delta, self.velocity_limits)
        t_plan = self._velocity_t if t is None else t - self._t_start
        command = self._velocity.set(Command(vx, vy, wz), t_plan, clamp)
        self._plan_changed()
        return command

    @property
    def velocity(self) -> Command | None:
        """The command followed (None before any ``set_velocity``)."""
        return None if self._velocity is None else self._velocity.command

    def _follow_velocity(self, t: float) -> None:
        self._velocity_t = t
        if self._velocity is not None and self._velocity.update(t):
            self._plan_changed()

    def _plan_changed(self) -> None:
        """The plan's footsteps changed (a re-plan): refresh what was computed from them."""


# --- schedules ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Schedule:
    """A piecewise-constant command: rows (time s, Command), the first at 0, times increasing, the last the stop."""

    rows: tuple
    source: str = "velocity_schedule"

    def __post_init__(self) -> None:
        rows = []
        for i, row in enumerate(self.rows):
            if isinstance(row, (str, bytes)) or not hasattr(row, "__len__") or len(row) not in (2, 4):
                raise ConfigError(f"{self.source}: row {i}: expected (time, vx, vy, wz), got {row!r}")
            t, cmd = (row[0], row[1]) if len(row) == 2 else (row[0], row[1:])
            try:
                cmd = cmd if isinstance(cmd, Command) else Command(*cmd)
                t = bounds.TIME.check("time", t)
            except (ConfigError, TypeError) as exc:
                raise ConfigError(f"{self.source}: row {i}: {exc}") from None
            rows.append((t, cmd))
        check_rows(rows, self.source, [f"row {i}" for i in range(len(rows))])
        object.__setattr__(self, "rows", tuple(rows))

    @classmethod
    def of(cls, value: object) -> Schedule:
        """A Schedule, a schedule file's path (:func:`read_schedule`) or rows ``(time, vx, vy, wz)``."""
        if isinstance(value, Schedule):
            return value
        if isinstance(value, (str, os.PathLike)):
            return read_schedule(value)
        if isinstance(value, (list, tuple)):
            return cls(tuple(value))
        raise ConfigError(f"velocity_schedule: expected a file's path or rows (time, vx, vy, wz), got {value!r}")

    def check(self, step_duration: float, limits: VelocityLimits | None = None) -> None:
        """Every row within ``limits`` at ``step_duration`` (ConfigError naming the row)."""
        limits = VelocityLimits() if limits is None else limits
        for i, (t, cmd) in enumerate(self.rows):
            limits.check(cmd, step_duration, name=f"{self.source}: row {i} (t = {t:g} s)")

    def at(self, t: float) -> Command:
        """The command in force at ``t`` (the last row at or before it)."""
        times = [row[0] for row in self.rows]
        return self.rows[max(0, int(np.searchsorted(times, t + LIFT_TOLERANCE, side="right")) - 1)][1]

    def as_list(self) -> list[list[float]]:
        return [[t, *cmd.as_list()] for t, cmd in self.rows]


def check_rows(rows: list, source: str, where: list[str]) -> None:
    """The schedule rules on rows (time, Command): a ConfigError naming ``where[i]`` of the first bad row."""
    if not rows:
        raise ConfigError(f"{source}: no rows; expected rows `time vx vy wz`, the last one the stop 0 0 0")
    if rows[0][0] != 0.0:
        raise ConfigError(
            f"{source}: {where[0]}: the first row's time must be 0 (the walk's start), got {rows[0][0]:g}"
        )
    for i in range(1, len(rows)):
        if rows[i][0] <= rows[i - 1][0]:
            raise ConfigError(f"{source}: {where[i]}: times must increase, {rows[i][0]:g} s after {rows[i - 1][0]:g} s")
    for i, (_t, cmd) in enumerate(rows[:-1]):
        if cmd.zero:
            raise ConfigError(f"{source}: {where[i]}: a zero command stops the walk; only the last row may be 0 0 0")
    if not rows[-1][1].zero:
        raise ConfigError(f"{source}: {where[-1]}: the last row must be the stop 0 0 0 (the walk ends there)")


def read_schedule(path: str | os.PathLike) -> Schedule:
    """A schedule file: rows ``time vx vy wz`` separated by commas and/or whitespace, ``#`` comments, blank lines
    and one optional header line (``time,vx,vy,wz``). A ConfigError naming the file and line otherwise."""
    from jismpc.files import read_text

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"no velocity schedule at {path}")
    text = read_text(path)
    rows, where = [], []
    for n, line in enumerate(text.splitlines(), 1):
        fields = line.split("#", 1)[0].replace(",", " ").split()
        if not fields:
            continue
        if not rows and [f.lower() for f in fields] == ["time", "vx", "vy", "wz"]:
            continue
        if len(fields) != 4:
            raise ConfigError(f"{path}:{n}: expected 4 numbers `time vx vy wz`, got {len(fields)}: {line.strip()!r}")
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise ConfigError(f"{path}:{n}: expected numbers `time vx vy wz`, got {line.strip()!r}") from None
        try:
            t = bounds.TIME.check("time", values[0])
            cmd = Command(*values[1:])
        except ConfigError as exc:
            raise ConfigError(f"{path}:{n}: {exc}") from None
        rows.append((t, cmd))
        where.append(f"line {n}")
    check_rows(rows, str(path), where)
    return Schedule(tuple(rows), str(path))


def dry_run(schedule: Schedule, plan, dt: float, preview: float = 3.0, limits: VelocityLimits | None = None):
    """The plan as a walk following ``schedule`` leaves it (re-planned in place, as a controller would, one
    control period ``dt`` at a time: rows applied at the first period at or after their time); the plan."""
    planner = VelocityPlanner(plan, preview, limits)
    rows, i, k = schedule.rows, 0, 0
    while True:
        t = k * dt
        try:
            while i < len(rows) and rows[i][0] <= t + LIFT_TOLERANCE:
                planner.set(rows[i][1], t)
                i += 1
            i_row = i - 1  # a failure now: topping the plan up with the last row's command
            planner.update(t)
        except ConfigError as exc:
            row = schedule.rows[i if i < len(rows) and rows[i][0] <= t + LIFT_TOLERANCE else i_row]
            raise ConfigError(
                f"{schedule.source}: at t = {t:g} s, following the row ({row[0]:g}, "
                f"{', '.join(f'{v:g}' for v in row[1].as_list())}): {exc}"
            ) from None
        if i == len(rows) and t >= plan.duration:
            return plan
        k += 1
