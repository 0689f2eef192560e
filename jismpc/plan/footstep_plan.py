"""Footstep plan and reference trajectories the MPC tracks (paper Sect. IV-A and VII).

A straight walk along the feet's initial heading at an average speed, or any footstep list
(:meth:`FootstepPlan.from_footsteps`, jismpc.plan.footsteps: the straight walk is one of its generators),
with the paper's reference profiles: swing feet linear in x/y (the yaw turning from lift-off to
landing on the same time law) and parabolic in z, and the *moving box* ZMP region (IV-A), world-aligned,
whose center is also the ZMP approximation x̃_z of the anticipative tail (14). Each footprint holds the given
box where it fits its turned sole with the margin, else the largest box of its shape that does
(jismpc.plan.sole_box); in double support the box's size slides between the two footprints' as its center does. Independent of the robot
model: feet are given as sole poses and sizes.

Timeline (s, from t = 0):
  [0, initial_double_support)          double support, box: held at the feet midpoint, then sliding
                                       to the first support foot during the last double_support seconds
  per step k: [t_lift, t_land)         single support, box on the support sole
              [t_land, next t_lift)    double support, box slides to the foot that just landed
  after the last touchdown             final double support, box slides to the feet midpoint
                                       and stays there forever.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from jismpc import checks
from jismpc.errors import ConfigError
from jismpc.plan import footsteps, sole_box, sources
from jismpc.plan.gait import GAITS, SWING_TIME_LAWS, GaitParams  # noqa: F401  (re-exported: the plans' gaits)
from jismpc.plan.moving_box import MovingBox

FEET = ("left", "right")


def _other(foot: str) -> str:
    return "right" if foot == "left" else "left"


@dataclass(frozen=True, eq=False)
class Footstep:
    """A footprint: sole center (z = 0, read-only) and yaw, occupied from ``t_land``
    after a swing from ``t_lift`` (both -inf for the feet's initial footprints)."""

    foot: str
    position: np.ndarray
    yaw: float
    t_lift: float
    t_land: float

    def __post_init__(self) -> None:
        self.position.setflags(write=False)


@dataclass(frozen=True)
class Phase:
    """Gait phase at a time; ``step`` is -1 in the initial double support, else the step
    whose single support is running or has just ended."""

    support: str
    swing_foot: str | None
    step: int
    progress: float
    t_phase_end: float


def _pose(name: str, value: object) -> np.ndarray:
    pose = np.asarray(value, dtype=np.float64)
    if pose.shape != (3,) or not np.all(np.isfinite(pose)):
        raise ConfigError(f"{name} must be a finite (x, y, yaw), got {value!r}")
    return pose


class FootstepPlan(MovingBox):
    """Footsteps, swing-foot references and the moving ZMP box of a walk: the straight walk of ``gait`` from
    the two initial soles, or (:meth:`from_footsteps`) a list of footprints (jismpc.plan.footsteps)."""

    def __init__(
        self,
        gait: GaitParams,
        left_sole: tuple[float, float, float],
        right_sole: tuple[float, float, float],
        sole_length: float,
        sole_width: float,
        zmp_box: tuple[float, float] = (0.1, 0.1),
        zmp_margin: float = 0.0,
    ):
        self._sizes(gait, sole_length, sole_width, zmp_box, zmp_margin)
        poses = {"left": _pose("left_sole", left_sole), "right": _pose("right_sole", right_sole)}
        self._build(gait, footsteps.check(footsteps.straight(gait, poses["left"], poses["right"]), *self.sole_size))

    @classmethod
    def from_footsteps(
        cls,
        gait: GaitParams,
        prints,
        sole_length: float,
        sole_width: float,
        zmp_box: tuple[float, float] = (0.1, 0.1),
        zmp_margin: float = 0.0,
    ) -> FootstepPlan:
        """The plan of a footstep list: the two initial soles (the first entry's foot swings first), then one
        footprint per step, sides alternating; each a jismpc.plan.footsteps.Footprint or ``(x, y, yaw, side)``.
        The gait gives the timing and the swing; its ``steps`` and ``first_swing`` become the list's, its
        ``speed`` and ``first_step`` are unused. Checked by :func:`jismpc.plan.footsteps.check`, and each footprint's
        ZMP box (jismpc.plan.sole_box) must keep both sides >= MIN_BOX_SIDE: ConfigError naming the entry."""
        plan = cls.__new__(cls)
        plan._sizes(gait, sole_length, sole_width, zmp_box, zmp_margin)
        prints = footsteps.check(prints, sole_length, sole_width)
        plan._build(gait.replace(steps=len(prints) - 2, first_swing=prints[0].side), prints)
        return plan

    def _sizes(self, gait: GaitParams, sole_length: float, sole_width: float, zmp_box, zmp_margin: float) -> None:
        """Sole and box sizes and the margin, checked: the box must fit the unturned sole with the margin."""
        if not isinstance(gait, GaitParams):
            raise ConfigError(f"gait must be a GaitParams, got {type(gait).__name__}")
        self.sole_size = np.array(
            [checks.positive("sole_length", sole_length), checks.positive("sole_width", sole_width)]
        )
        box = np.asarray(zmp_box, dtype=np.float64)
        if box.shape != (2,) or not np.all(np.isfinite(box)) or np.any(box <= 0.0):
            raise ConfigError(f"zmp_box must be two positive sizes (bx, by), got {zmp_box!r}")
        if checks.real("zmp_margin", zmp_margin) < 0.0:
            raise ConfigError(f"zmp_margin must be >= 0, got {zmp_margin!r}")
        if not sole_box.fits(box, self.sole_size, 0.0, zmp_margin):
            raise ConfigError(
                f"zmp_box {tuple(float(x) for x in box)} does not fit inside the sole (sole_length="
                f"{sole_length}, sole_width={sole_width}) with zmp_margin={zmp_margin}, even unturned"
            )
        self.box_size = box  # the preset's box: every footprint's where it fits (at yaw 0 at least)
        self.zmp_margin = float(zmp_margin)

    def _build(self, gait: GaitParams, prints: list[footsteps.Footprint]) -> None:
        """Timed footsteps, tracks, box knots and phases of checked footprints (both constructors)."""
        self.gait = gait
        self.footprints = prints
        first = self.footprints[:2]
        self.heading = footsteps.mean_yaw(first[0].yaw, first[1].yaw)
        self.footsteps = [Footstep(f.side, np.array([f.x, f.y, 0.0]), f.yaw, -math.inf, -math.inf) for f in first]
        self.step_times = self._step_times(gait, self.footprints)  # (step duration, single support) per step
        # k steps of the gait's plus what the steps before k take more: exactly the gait's grid without timing of
        # their own (a summed grid moves phase changes by an ulp, onto or off the loop's clock ticks)
        extra = np.concatenate([[0.0], np.cumsum([step - gait.step_duration for step, _ in self.step_times])])
        for k, (f, (_, single)) in enumerate(zip(self.footprints[2:], self.step_times)):
            t_lift = float(gait.initial_double_support + k * gait.step_duration + extra[k])
            self.footsteps.append(Footstep(f.side, np.array([f.x, f.y, 0.0]), f.yaw, t_lift, t_lift + single))
        n = gait.steps
        walking = float((n - 1) * gait.step_duration + extra[n - 1] + self.step_times[-1][1]) if n else 0.0
        self.duration = gait.initial_double_support + walking + gait.final_double_support
        self._tracks = {foot: self._foot_track(foot) for foot in FEET}
        self._turns = any(np.any(self._tracks[foot][1] != self._tracks[foot][1][0]) for foot in FEET)
        self.boxes = self._fit_boxes()
        self._knot_t, self._knot_c, self._knot_s = self._box_knots()
        self._knot_y = self._box_yaw_knots()
        self._box_constant = bool(np.all(self._knot_s == self.box_size))
        self._lands = np.array([f.t_land for f in self.footsteps[2:]])
        self._lifts = np.array([f.t_lift for f in self.footsteps[2:]])
        self._segments = self._build_segments()
        self._seg_start = np.array([s[0] for s in self._segments])

    @staticmethod
    def _step_times(gait: GaitParams, prints) -> list[tuple[float, float]]:
        """(step duration, single support) of each step: its footprint's own (jismpc.plan.footsteps.Footprint) or
        the gait's, checked as a gait's are; a ConfigError naming the entry otherwise."""
        times = []
        n = len(prints) - 2
        for i, f in enumerate(prints[2:], start=2):
            step = gait.step_duration if f.step_duration is None else f.step_duration
            single = gait.single_support if f.single_support is None else f.single_support
            if f.timed:
                try:
                    gait.replace(step_duration=step, single_support=single)
                except ConfigError as exc:
                    raise ConfigError(f"{footsteps.entry(i, n, f.side)}: {exc}") from None
            times.append((step, single))
        return times

    def steps_lifted(self, t: float) -> int:
        """Number of planned steps whose lift-off time is <= t (the swing in progress included)."""
        return int(np.searchsorted(self._lifts, t, side="right"))

    def replan(self, t: float, prints) -> None:
        """Replace, in place, the footprints of the steps that lift off after ``t`` (jismpc.plan.velocity): ``prints``
        is the whole new list, the initial soles and the steps lifted by ``t`` unchanged; the timing is the
        gait's. Checked as :meth:`from_footsteps` checks, and the references at ``t`` (feet, contacts, ZMP box,
        heading) must not move: a ConfigError otherwise, the plan unchanged."""
        t = checks.time("t", t)
        kept = 2 + self.steps_lifted(t)
        prints = [footsteps.Footprint.of(f, f"footsteps[{i}]") for i, f in enumerate(prints)]
        if len(prints) < kept or prints[:kept] != self.footprints[:kept]:
            raise ConfigError(
                f"replan at t = {t:g} s: the first {kept} footprints (the initial soles and the steps "
                f"lifted off by then) must stay as they are"
            )
        try:  # the steps from the last two kept on (the kept ones were checked): a re-plan a step, at any length
            prints = prints[: kept - 2] + footsteps.check(prints[kept - 2 :], *self.sole_size)
        except ConfigError:
            footsteps.check(prints, *self.sole_size)  # the error, naming the entry in the whole list
            raise
        new = FootstepPlan.__new__(FootstepPlan)
        new._sizes(self.gait, *self.sole_size, self.box_size, self.zmp_margin)
        new._build(self.gait.replace(steps=len(prints) - 2), prints)
        now = np.array([t], dtype=np.float64)
        before = self._references(now)
        after = new._references(now)
        for name in before:
            if not np.allclose(before[name], after[name], rtol=0.0, atol=1e-9):
                raise ConfigError(
                    f"replan at t = {t:g} s: the {name} reference would jump from "
                    f"{np.round(before[name], 4).tolist()} to {np.round(after[name], 4).tolist()} "
                    f"(a walk whose stop is under way cannot restart)"
                )
        self.__dict__.update(new.__dict__)

    def _references(self, times: np.ndarray) -> dict[str, np.ndarray]:
        psi, lo, hi = self.zmp_box_turned(times)
        out = {"ZMP box": np.concatenate([psi[:, None], lo, hi], axis=1), "heading": self.heading_at(times)}
        for foot in FEET:
            pos, vel, acc, yaw = self.foot_references(foot, times)
            out[f"{foot} sole"] = np.concatenate([pos, vel, acc, yaw[:, None]], axis=1)
            out[f"{foot} contact"] = self.contacts(foot, times).astype(float)
        return out

    def to_json(self) -> str:
        """The plan as a footstep file (jismpc.plan.footsteps): its footprints and the gait's timing."""
        return sources.to_json(self.footprints, {k: getattr(self.gait, k) for k in footsteps.TIMING_FIELDS})

    @property
    def footstep_count(self) -> int:
        """Number of planned steps (the initial footprints excluded)."""
        return self.gait.steps

    # --- construction -------------------------------------------------------------
    def _foot_track(self, foot: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        prints = [f for f in self.footsteps if f.foot == foot]
        return (
            np.array([f.position for f in prints]),
            np.array([f.yaw for f in prints]),
            np.array([f.t_lift for f in prints[1:]]),
            np.array([f.t_land for f in prints[1:]]),
        )

    def _build_segments(self) -> list[tuple[float, float, str, str | None, int]]:
        """(start, end, support, swing foot, step) of every phase, in time order."""
        g = self.gait
        steps = self.footsteps[2:]
        first_end = steps[0].t_lift if steps else g.initial_double_support
        segments = [(0.0, first_end, "double", None, -1)]
        if not steps:
            segments.append((first_end, self.duration, "double", None, -1))
        for k, step in enumerate(steps):
            end = steps[k + 1].t_lift if k + 1 < len(steps) else self.duration
            segments.append((step.t_lift, step.t_land, _other(step.foot), step.foot, k))
            segments.append((step.t_land, end, "double", None, k))
        return segments

    # --- queries ------------------------------------------------------------------
    @staticmethod
    def sample(t0: float, dt: float, n: int) -> np.ndarray:
        """Times t0 + dt * (0..n-1), e.g. the MPC's control or preview instants."""
        return t0 + dt * np.arange(n, dtype=np.float64)

    def phase(self, t: float) -> Phase:
        """The gait phase at time t (clamped to [0, duration])."""
        i = int(np.clip(np.searchsorted(self._seg_start, t, side="right") - 1, 0, len(self._segments) - 1))
        start, end, support, swing, step = self._segments[i]
        progress = float(np.clip((t - start) / (end - start), 0.0, 1.0))
        return Phase(support, swing, step, progress, end)

    def in_contact(self, foot: str, t: float) -> bool:
        """False only while ``foot`` swings, t in [t_lift, t_land)."""
        return bool(self.contacts(foot, np.array([t], dtype=np.float64))[0])

    def contacts(self, foot: str, times: np.ndarray) -> np.ndarray:
        """:meth:`in_contact` at N times (bool array)."""
        return ~np.isnan(self._contact_span(foot, self._times(times))[0])

    def supports(self, foot: str, times: np.ndarray) -> np.ndarray:
        """Whether ``foot`` is the support foot of (17) at N times: the stance foot in single
        support; in double support the foot that was already down (its contact began first; for
        the initial stance, the one that lifts last), until it lifts."""
        t = self._times(times)
        (s_me, e_me), (s_ot, e_ot) = self._contact_span(foot, t), self._contact_span(_other(foot), t)
        first = (s_me < s_ot) | ((s_me == s_ot) & (e_me >= e_ot))
        return ~np.isnan(s_me) & (np.isnan(s_ot) | first)

    def _contact_span(self, foot: str, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(start, end) of the contact ``foot`` is in at each time (NaN while it swings)."""
        _, _, lifts, lands = self._track(foot)
        j = np.searchsorted(lifts, t, side="right") - 1  # the last lift at or before t
        start, end = np.full(t.size, -np.inf), np.full(t.size, np.inf)
        start[j >= 0] = lands[j[j >= 0]]
        later = j + 1 < lifts.size
        end[later] = lifts[j[later] + 1]
        swinging = t < start
        return np.where(swinging, np.nan, start), np.where(swinging, np.nan, end)

    def steps_completed(self, t: float) -> int:
        """Number of planned steps whose touchdown time is <= t."""
        return int(np.searchsorted(self._lands, t, side="right"))

    def foot_reference(self, foot: str, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Sole reference (pos, vel, acc, yaw) at time t; see :meth:`foot_references`."""
        p, v, a, yaw = self.foot_references(foot, np.array([t], dtype=np.float64))
        return p[0], v[0], a[0], float(yaw[0])

    def foot_references(
        self, foot: str, times: np.ndarray, lead: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Swing profile of Sect. VII at N times: a straight x/y segment and a parabola in z,
        ``z = 4 h s (1 - s)``, both as functions of the path parameter ``s(tau)``, the quintic
        ``10 tau^3 - 15 tau^4 + 6 tau^5`` of the swing's time fraction ``tau`` (or the gait's
        ``swing_time_law``). The path is the
        paper's; the time law starts and ends with zero velocity and acceleration, matching
        the contact constraint (17) that holds the foot still right before lift-off and after
        touchdown (a linear-in-time profile would land at 0.9 m/s on the standard gait). The
        footprint (zero velocity) while in contact. With ``lead`` > 0 the time law spans the
        single support minus ``lead`` and the sole then rests on its next footprint until its
        contact starts (JIS-MPC's ``touchdown_lead``)."""
        shortest = float(np.min(self._lands - self._lifts, initial=self.gait.single_support))
        if not (np.isfinite(lead) and 0.0 <= lead < shortest):
            raise ConfigError(f"lead: expected a time in [0, single_support={shortest}), got {lead!r}")
        t = self._times(times)
        prints, yaws, lifts, lands = self._track(foot)
        j = np.searchsorted(lifts, t, side="right") - 1
        jc = np.clip(j, 0, None)
        swinging = (j >= 0) & (t < lands[jc]) if lands.size else np.zeros(t.size, dtype=bool)
        landed = np.where(swinging, jc, j + 1)
        pos, vel, acc = prints[landed].copy(), np.zeros((t.size, 3)), np.zeros((t.size, 3))
        yaw = yaws[landed]
        if np.any(swinging):
            k = jc[swinging]
            T = lands[k] - lifts[k] - lead  # each swing's own single support
            s, ds, dds = SWING_TIME_LAWS[self.gait.swing_time_law](np.minimum((t[swinging] - lifts[k]) / T, 1.0), T)
            p0, p1 = prints[k], prints[k + 1]
            h = self.gait.swing_height
            step = p1[:, :2] - p0[:, :2]
            pos[swinging, :2] = p0[:, :2] + s[:, None] * step
            vel[swinging, :2] = ds[:, None] * step
            acc[swinging, :2] = dds[:, None] * step
            pos[swinging, 2] = 4.0 * h * s * np.maximum(0.0, 1.0 - s)
            vel[swinging, 2] = 4.0 * h * (1.0 - 2.0 * s) * ds
            acc[swinging, 2] = 4.0 * h * ((1.0 - 2.0 * s) * dds - 2.0 * ds**2)
            yaw[swinging] = yaws[k] + s * (yaws[k + 1] - yaws[k])
        return pos, vel, acc, yaw

    def heading_at(self, times: np.ndarray) -> np.ndarray:
        """The plan's heading psi (N,) at N times: the circular mean ``atan2(sin a + sin b, cos a + cos b)`` of the
        feet's reference yaws a, b, relative to the initial heading. The yaws are unwrapped and less than pi
        apart (each footprint turns at most MAX_STEP_YAW from its neighbour), so it is their mean's turn
        ``((a - a0) + (b - b0)) / 2``: continuous, and exactly 0 while the feet keep their initial yaws."""
        if not self._turns:  # no footprint turns: 0 without sampling the feet's references
            return np.zeros(self._times(times).size)
        a, b = (self.foot_references(foot, times)[3] - self._track(foot)[1][0] for foot in FEET)
        return 0.5 * (a + b)

    def double_support_after(self, k: int) -> float:
        """The double support (s) after step ``k`` (0-based) lands: until the next step lifts off, or the plan ends."""
        steps = self.footsteps[2:]
        if not (isinstance(k, (int, np.integer)) and 0 <= k < len(steps)):
            raise ConfigError(f"k: expected a step index in [0, {len(steps) - 1}], got {k!r}")
        end = steps[k + 1].t_lift if k + 1 < len(steps) else self.duration
        return end - steps[k].t_land

    def _track(self, foot: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        if foot not in self._tracks:
            raise ConfigError(f"foot must be one of {FEET}, got {foot!r}")
        return self._tracks[foot]

    @staticmethod
    def _times(times: np.ndarray) -> np.ndarray:
        t = np.asarray(times, dtype=np.float64)
        if t.ndim > 1 or np.isnan(t).any():
            raise ConfigError(f"times must be a 1-D array of numbers, got shape {t.shape}")
        return t.reshape(-1)
