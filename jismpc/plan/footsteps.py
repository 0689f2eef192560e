"""Footsteps as data: a list of footprints ``(x, y, yaw, side)``, its checks and its generators.

A footstep list starts with the two initial soles (the foot of the first entry swings first), then one
footprint per step, the sides alternating throughout. The gait (jismpc.plan.footstep_plan.GaitParams) gives the timing:
step ``k`` lifts off at ``initial_double_support + k * step_duration`` and lands ``single_support`` later.
:func:`check` refuses, naming the entry and why, a list whose sides do not alternate, a footprint that lands
on the wrong side of the support foot (the feet cross), soles that overlap (where they stand, or along the
swing's straight path over the support sole), and a footprint turned more than :data:`MAX_STEP_YAW` from
the other foot. What depends on the robot (the world-aligned ZMP box each rotated sole holds, shrunk on a
turned footprint and refused under 1 cm: jismpc.plan.sole_box, jismpc.plan.footstep_plan; the legs' reach: jismpc.control.reach) is
checked where the robot is known.

Generators, each from the initial left and right soles ``(x, y, yaw)``: :func:`straight` (the straight walk
along the feet's heading at the gait's speed), :func:`repeat` (every step the same displacement and turn) and
:func:`to_pose` (turn toward a target, walk to it, turn to its yaw). What a walk builds its footprints
from (a generator's parameters, a plan file) is jismpc.plan.sources.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from jismpc import bounds, checks
from jismpc.errors import ConfigError

FEET = ("left", "right")
# rad, the largest yaw of a footprint relative to the other foot's (the one it lands beside): the feet's
# relative yaw in double support, which the hip yaws (and the pelvis) span. A planner's bound, about Talos's
# inward hip-yaw range (0.35 rad a hip) over both hips; G1's hip yaws reach 2.76 rad each way.
MAX_STEP_YAW = 0.5
TURN_STEP = 0.2  # rad, the per-step turn of to_pose's turns in place (default)
TIMED = ("step_duration", "single_support")  # a step's own timing fields (Footprint, the plan file's entries)
TIMING_FIELDS = ("step_duration", "single_support", "initial_double_support", "final_double_support", "swing_height")
_PATH_SAMPLES = 9  # poses of the swing sole checked along its straight path


@dataclass(frozen=True)
class Footprint:
    """A sole's place on the ground: center (x, y), yaw (rad) and which foot; for a step (not the two initial
    soles), optionally its own timing: ``single_support`` (s, the swing landing here) and ``step_duration`` (s,
    from its lift-off to the next step's), None for the gait's."""

    x: float
    y: float
    yaw: float
    side: str
    step_duration: float | None = None
    single_support: float | None = None

    def __post_init__(self) -> None:
        for name in ("x", "y", "yaw"):
            object.__setattr__(self, name, checks.real(name, getattr(self, name)))
        if self.side not in FEET:
            raise ConfigError(f"side must be one of {list(FEET)}, got {self.side!r}")
        for name in TIMED:
            if getattr(self, name) is not None:
                object.__setattr__(self, name, checks.positive(name, getattr(self, name)))

    @property
    def timed(self) -> bool:
        """Whether it carries timing of its own."""
        return self.step_duration is not None or self.single_support is not None

    @classmethod
    def of(cls, value: object, name: str = "footprint") -> Footprint:
        """``value`` as a Footprint: a Footprint, or a sequence ``(x, y, yaw, side[, step_duration,
        single_support])``."""
        if isinstance(value, Footprint):
            return value
        if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) not in (4, 6):
            raise ConfigError(f"{name}: expected (x, y, yaw, side[, step_duration, single_support]), got {value!r}")
        try:
            return cls(*value)
        except ConfigError as exc:
            raise ConfigError(f"{name}: {exc}") from None

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])


def rotation(yaw: float) -> np.ndarray:
    """The planar rotation (2, 2) by ``yaw``."""
    return np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])


def mean_yaw(a: float, b: float) -> float:
    """The circular mean of two yaws (rad): ``atan2(sin a + sin b, cos a + cos b)``."""
    return math.atan2(math.sin(a) + math.sin(b), math.cos(a) + math.cos(b))


def _wrap(angle: float) -> float:
    """``angle`` in [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def offset(stand, footprint) -> tuple[float, float]:
    """How far a sole standing at ``stand`` (x, y, yaw) is from ``footprint`` (x, y, yaw): the distance (m) and
    the yaw (rad, wrapped). A plan's start check (a plan file's, a controller's reset) bounds both."""
    return math.hypot(stand[0] - footprint[0], stand[1] - footprint[1]), abs(_wrap(stand[2] - footprint[2]))


def corners(xy: np.ndarray, yaw: float, half: np.ndarray) -> np.ndarray:
    """The four corners (4, 2) of a sole of half-size ``half`` centered at ``xy``, turned by ``yaw``."""
    signs = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    return xy[:2] + (signs * half) @ rotation(yaw).T


def overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test on two rectangles given by their corners (4, 2)."""
    for rect in (a, b):
        for edge in (rect[1] - rect[0], rect[3] - rect[0]):
            pa, pb = a @ edge, b @ edge
            if pa.max() <= pb.min() + 1e-12 or pb.max() <= pa.min() + 1e-12:
                return False
    return True


# --- checks ---------------------------------------------------------------------------------------------


def entry(i: int, n: int, side: str) -> str:
    """The name of entry ``i`` of a list of ``n`` steps in messages: ``footsteps[i] (step k of n, side)``."""
    what = "the initial " + side if i < 2 else f"step {i - 1} of {n}, {side}"
    return f"footsteps[{i}] ({what})"


def check(footprints, sole_length: float, sole_width: float) -> list[Footprint]:
    """The list as Footprints, each yaw unwrapped to within pi of the previous footprint's (so a swing
    turns the short way), or a ConfigError naming the first bad entry and why."""
    if isinstance(footprints, (str, bytes)) or not hasattr(footprints, "__iter__"):
        raise ConfigError(f"footsteps: expected a list of (x, y, yaw, side), got {type(footprints).__name__}")
    prints = [Footprint.of(f, f"footsteps[{i}]") for i, f in enumerate(footprints)]
    if len(prints) < 2:
        raise ConfigError(
            f"footsteps: expected the two initial soles then one footprint per step, got {len(prints)} "
            f"entr{'y' if len(prints) == 1 else 'ies'}"
        )
    half = np.array([checks.positive("sole_length", sole_length), checks.positive("sole_width", sole_width)]) / 2
    n = len(prints) - 2
    for i, f in enumerate(prints[:2]):
        if f.timed:
            raise ConfigError(f"{entry(i, n, f.side)}: an initial sole has no step timing (it does not swing)")
    for i in range(1, len(prints)):
        f, prev = prints[i], prints[i - 1]
        where = entry(i, n, f.side)
        if f.side == prev.side:
            raise ConfigError(f"{where}: the sides must alternate (footsteps[{i - 1}] is {prev.side} too)")
        yaw = f.yaw + 2.0 * math.pi * round((prev.yaw - f.yaw) / (2.0 * math.pi))
        if yaw != f.yaw:
            prints[i] = f = dataclasses.replace(f, yaw=yaw)
        local = rotation(prev.yaw).T @ (f.xy - prev.xy)  # in the frame of the foot it lands beside
        if (local[1] <= 0.0) if f.side == "left" else (local[1] >= 0.0):
            away = "right" if f.side == "left" else "left"
            raise ConfigError(
                f"{where}: lands {abs(local[1]):.3f} m to the {away} of the {prev.side} sole "
                f"(footsteps[{i - 1}], in its frame): the feet cross"
            )
        if overlap(corners(f.xy, f.yaw, half), corners(prev.xy, prev.yaw, half)):
            raise ConfigError(
                f"{where}: the sole overlaps the {prev.side} sole (footsteps[{i - 1}]), "
                f"{np.linalg.norm(local):.3f} m apart"
            )
        if abs(f.yaw - prev.yaw) > MAX_STEP_YAW + 1e-12:
            raise ConfigError(
                f"{where}: turned {f.yaw - prev.yaw:+.3f} rad from the {prev.side} sole "
                f"(footsteps[{i - 1}]), beyond MAX_STEP_YAW = {MAX_STEP_YAW} rad"
            )
        if i >= 2:
            _check_path(prints[i - 2], f, prev, half, where, i)
    return prints


def _check_path(start: Footprint, end: Footprint, support: Footprint, half: np.ndarray, where: str, i: int) -> None:
    """The swing sole, along its straight path from ``start`` to ``end`` (turning linearly), clear of the support sole."""
    stance = corners(support.xy, support.yaw, half)
    for s in np.linspace(0.0, 1.0, _PATH_SAMPLES)[1:-1]:
        xy = start.xy + s * (end.xy - start.xy)
        if overlap(corners(xy, start.yaw + s * (end.yaw - start.yaw), half), stance):
            raise ConfigError(
                f"{where}: its swing from footsteps[{i - 2}] passes over the {support.side} sole "
                f"(footsteps[{i - 1}]) at {xy.round(3).tolist()}"
            )


# --- generators -----------------------------------------------------------------------------------------


def _poses(left, right) -> dict[str, np.ndarray]:
    poses = {}
    for side, value in (("left", left), ("right", right)):
        pose = checks.real_array(f"{side}_sole", value)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise ConfigError(f"{side}_sole must be a finite (x, y, yaw), got {value!r}")
        poses[side] = pose
    return poses


def heading(left, right) -> float:
    """The feet's mean yaw (rad)."""
    p = _poses(left, right)
    return mean_yaw(p["left"][2], p["right"][2])


def _other(foot: str) -> str:
    return "right" if foot == "left" else "left"


def straight(gait, left, right) -> list[Footprint]:
    """The straight walk of ``gait`` (a jismpc.plan.footstep_plan.GaitParams) along the feet's heading: step ``k`` lands
    ``k + first_step`` step lengths ahead of the initial support foot, keeping its foot's lateral offset
    and yaw; the last one closes beside the previous."""
    poses = _poses(left, right)
    theta = heading(left, right)
    d = np.array([math.cos(theta), math.sin(theta)])
    normal = np.array([-d[1], d[0]])
    if (poses["left"][:2] - poses["right"][:2]) @ normal <= 0.0:
        raise ConfigError("left_sole must be on the left of right_sole (seen along the heading)")
    swing, support = gait.first_swing, _other(gait.first_swing)
    s_support = poses[support][:2] @ d
    prints = [Footprint(*poses[foot][:2], float(poses[foot][2]), foot) for foot in (swing, support)]
    for k in range(gait.steps):
        foot = swing if k % 2 == 0 else support
        start = poses[foot][:2]
        advance = k + gait.first_step if k < gait.steps - 1 else max(k - 1 + gait.first_step, 0.0)
        s_target = s_support + advance * gait.step_length
        xy = start + (s_target - start @ d) * d
        prints.append(Footprint(*xy, float(poses[foot][2]), foot))
    return prints


def _frame(poses: dict[str, np.ndarray], first_swing: str) -> tuple[np.ndarray, float]:
    """Where the walking frame starts: the feet's midpoint moved along their heading to the first support foot."""
    if first_swing not in FEET:
        raise ConfigError(f"first_swing must be one of {list(FEET)}, got {first_swing!r}")
    theta0 = heading(poses["left"], poses["right"])
    d = rotation(theta0)[:, 0]
    mid = (poses["left"][:2] + poses["right"][:2]) / 2
    return mid + ((poses[_other(first_swing)][:2] - mid) @ d) * d, theta0


def _walk(
    left, right, first_swing: str, moves: list[tuple[float, float, float]], first: float = 0.0
) -> list[Footprint]:
    """The initial soles, then one step per move of a walking frame (:func:`_frame`): the first step's frame
    is the start advanced by ``first`` times ``moves[0]``, each next one the previous advanced by its move
    ``(dx, dy, dyaw)`` (dx, dy in the current heading frame), and the last step closes beside the previous
    (a single step: beside the support foot). Each foot keeps its lateral offset in the frame and its yaw
    relative to it."""
    poses = _poses(left, right)
    origin, theta0 = _frame(poses, first_swing)
    support = _other(first_swing)
    mid = (poses["left"][:2] + poses["right"][:2]) / 2
    offset = {foot: float((poses[foot][:2] - mid) @ rotation(theta0)[:, 1]) for foot in FEET}
    turn = {foot: float(poses[foot][2]) - theta0 for foot in FEET}
    prints = [Footprint(*poses[foot][:2], float(poses[foot][2]), foot) for foot in (first_swing, support)]
    frames = [(origin, theta0)] if len(moves) == 1 else []
    if len(moves) > 1:
        dx, dy, dyaw = moves[0]
        xy, theta = origin + first * (rotation(theta0) @ (dx, dy)), theta0 + first * dyaw
        frames.append((xy, theta))
        for dx, dy, dyaw in moves[1:-1]:
            xy, theta = xy + rotation(theta) @ (dx, dy), theta + dyaw
            frames.append((xy, theta))
        frames.append(frames[-1])  # the last step closes beside the previous
    for k, (xy, theta) in enumerate(frames):
        foot = first_swing if k % 2 == 0 else support
        place = xy + rotation(theta) @ (0.0, offset[foot])
        prints.append(Footprint(*place, theta + turn[foot], foot))
    return prints


def repeat(
    left,
    right,
    dx: float,
    dy: float = 0.0,
    dyaw: float = 0.0,
    steps: int = 10,
    first_swing: str = "right",
    first_step: float = 0.0,
) -> list[Footprint]:
    """``steps`` steps, each footprint displaced from the previous one (the other foot's) by ``(dx, dy)`` in
    the current heading frame and turned by ``dyaw``, the feet keeping their lateral separation; as the
    straight walk, the first step lands ``first_step`` times that ahead (0: beside the support foot) and the
    last one closes beside the previous. ``repeat(dx=L)`` is the straight walk of stride L."""
    for name, value in (("dx", dx), ("dy", dy), ("dyaw", dyaw), ("first_step", first_step)):
        checks.real(name, value)
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
        raise ConfigError(f"steps must be an integer >= 0, got {steps!r}")
    if abs(dyaw) > MAX_STEP_YAW:
        raise ConfigError(f"dyaw: expected at most MAX_STEP_YAW = {MAX_STEP_YAW} rad a step, got {dyaw!r}")
    return _walk(left, right, first_swing, [(float(dx), float(dy), float(dyaw))] * steps, float(first_step))


def to_pose(
    left, right, x: float, y: float, yaw: float, stride: float, turn: float = TURN_STEP, first_swing: str = "right"
) -> list[Footprint]:
    """Turn in place toward the target (x, y) (world frame), walk to it (backward when it lies behind, which
    turns less), turn in place to ``yaw``: the feet's midpoint ends at (x, y) with heading ``yaw``. Each
    turn step at most ``turn`` rad, each stride at most ``stride`` m; a first step in place and a closing
    step as the straight walk."""
    for name, value in (("x", x), ("y", y), ("yaw", yaw)):
        checks.real(name, value)
    checks.positive("turn", turn)
    if turn > MAX_STEP_YAW:
        raise ConfigError(f"turn: expected at most MAX_STEP_YAW = {MAX_STEP_YAW} rad a step, got {turn!r}")
    origin, theta0 = _frame(_poses(left, right), first_swing)
    v = np.array([x, y], dtype=float) - origin
    dist = float(np.hypot(*v))
    moves: list[tuple[float, float, float]] = []

    def turn_by(angle: float) -> None:
        count = math.ceil(abs(angle) / turn - 1e-9)
        if count > 0:
            moves.extend([(0.0, 0.0, angle / count)] * count)

    facing, sign = theta0, 1.0
    if dist > 1e-9:
        if checks.real("stride", stride) <= 0.0:
            raise ConfigError(f"stride must be > 0 to walk {dist:.3f} m to the target, got {stride!r}")
        alpha = _wrap(math.atan2(v[1], v[0]) - theta0)
        if abs(alpha) > math.pi / 2:  # behind: walk backward, turning less
            alpha, sign = _wrap(alpha - math.pi), -1.0
        turn_by(alpha)
        facing = theta0 + alpha
        count = math.ceil(dist / stride - 1e-9)
        moves.extend([(sign * dist / count, 0.0, 0.0)] * count)
    turn_by(_wrap(yaw - facing))
    if len(moves) + 2 > bounds.STEPS.hi:
        raise ConfigError(
            f"to_pose: {len(moves) + 2} steps to the target ({dist:.3f} m with strides up to {stride:g} m), "
            f"more than a plan's {bounds.STEPS.hi}"
        )
    if not moves:
        return _walk(left, right, first_swing, [])
    # the walking frame moves once per step between the first (in place) and the closing one
    return _walk(left, right, first_swing, [moves[0], *moves, moves[-1]], 0.0)
