"""Gait presets as data: the timing and shape of a straight walk (:class:`GaitParams`, validated), the paper's
three gaits (:data:`GAITS`) and the swing's rest-to-rest time laws."""

from __future__ import annotations

import dataclasses
import numbers
from dataclasses import dataclass

import numpy as np

from jismpc import bounds, checks
from jismpc.errors import ConfigError
from jismpc.plan.footsteps import FEET


def _quintic(tau: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rest-to-rest time law s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 and its time derivatives."""
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    ds = 30.0 * tau**2 * (1.0 - tau) ** 2 / T
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / T**2
    return s, ds, dds


def _cubic(tau: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rest-to-rest time law s(tau) = 3 tau^2 - 2 tau^3 (peak speed 1.5x the mean, the quintic's 1.875x;
    the acceleration jumps at lift-off and touchdown) and its time derivatives."""
    return tau**2 * (3.0 - 2.0 * tau), 6.0 * tau * (1.0 - tau) / T, (6.0 - 12.0 * tau) / T**2


SWING_TIME_LAWS = {"quintic": _quintic, "cubic": _cubic}


@dataclass(frozen=True)
class GaitParams:
    """Timing and shape of a straight walk (paper Sect. VII, "Reference trajectories").

    ``first_swing`` defaults to "right": the left foot is the first support, so the box
    first moves left. ``com_height`` None means the robot's nominal CoM height plus
    ``com_height_offset``; an explicit ``com_height`` is used as is.
    """

    speed: float
    step_duration: float
    single_support: float
    steps: int = 10
    com_height: float | None = None
    com_height_offset: float = 0.0
    swing_height: float = 0.06
    swing_time_law: str = "quintic"  # s(tau) of the swing's path: "quintic" (the paper's) or "cubic"
    first_swing: str = "right"
    initial_double_support: float = 1.0
    final_double_support: float = 1.0
    # the first step's advance, in step lengths: 0 (in place, as the paper's code plans it) gives the CoM a
    # step to start moving; with 1 G1's short-step gait falls after 5 steps in DART
    first_step: float = 0.0

    def __post_init__(self) -> None:
        if checks.real("speed", self.speed) < 0.0:
            raise ConfigError(f"speed must be >= 0, got {self.speed!r}")
        for name in (
            "step_duration",
            "single_support",
            "initial_double_support",
            "final_double_support",
            "swing_height",
        ):
            checks.positive(name, getattr(self, name))
        if self.single_support >= self.step_duration:
            raise ConfigError(
                f"single_support must be inside (0, step_duration={self.step_duration}), got {self.single_support!r}"
            )
        if isinstance(self.steps, bool) or not isinstance(self.steps, numbers.Integral) or self.steps < 0:
            raise ConfigError(f"steps must be an integer >= 0, got {self.steps!r}")
        if self.com_height is not None:
            checks.positive("com_height", self.com_height)
        checks.real("com_height_offset", self.com_height_offset)
        if not 0.0 <= checks.real("first_step", self.first_step) <= 1.0:
            raise ConfigError(f"first_step must be in [0, 1] step lengths, got {self.first_step!r}")
        if self.swing_time_law not in SWING_TIME_LAWS:
            raise ConfigError(f"swing_time_law must be one of {list(SWING_TIME_LAWS)}, got {self.swing_time_law!r}")
        if self.first_swing not in FEET:
            raise ConfigError(f"first_swing must be one of {FEET}, got {self.first_swing!r}")
        bounds.check_walk(self)  # the physical bounds the command line checks too (jismpc.bounds)

    @property
    def double_support(self) -> float:
        """Double-support time of each step (s)."""
        return self.step_duration - self.single_support

    @property
    def step_length(self) -> float:
        """Distance between consecutive footprints along the heading (m)."""
        return self.speed * self.step_duration

    def target_com_height(self, nominal: float) -> float:
        """Desired CoM height z_{c,d}: explicit ``com_height``, else nominal + offset."""
        if self.com_height is not None:
            return float(self.com_height)
        return checks.positive("nominal", nominal) + self.com_height_offset

    def replace(self, **overrides: object) -> GaitParams:
        """A copy with some fields overridden (validated again)."""
        names = [f.name for f in dataclasses.fields(self)]
        unknown = sorted(set(overrides) - set(names))
        if unknown:
            raise ConfigError(f"unknown gait parameter(s) {unknown}; valid: {names}")
        return dataclasses.replace(self, **overrides)


GAITS: dict[str, GaitParams] = {
    "standard": GaitParams(speed=0.3, step_duration=1.0, single_support=0.7),
    "long-step": GaitParams(speed=0.5, step_duration=1.0, single_support=0.7, com_height_offset=-0.01),
    "short-step": GaitParams(speed=0.3, step_duration=0.6, single_support=0.4),
}
