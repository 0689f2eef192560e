"""Heel-off for long strides: the rear sole turns about its toe edge instead of staying flat.

With flat soles a stride is bounded by the legs' reach at touchdown and at the rear foot's lift-off
(:mod:`jismpc.control.reach`); G1's 0.5 m steps do not fit. For each stride of at least ``min_stride``:

- the stance sole's ZMP box slides to its toe edge over the last ``slide + hold`` s of single
  support, ending on the strip ``[toe - strip, toe]``; through the double support that follows the
  box slides on from that toe edge to the front sole, its rear edge held at the toe;
- wherever a sole in contact has the box within ``pivot_tolerance`` of its toe edge or beyond, the
  contact constraint (17) holds the toe edge (its point, roll and yaw) instead of the sole, and lets
  the sole pitch heel-up only, by at least a planned pitch rising linearly to ``theta`` at its lift-off
  (:func:`planned_pitch`); the sole's flat pose task is dropped at those nodes;
- optionally (``strike`` > 0, heel-strike) the swing ends toe-up on a reference pitched about its heel
  edge, and through the first ``roll`` s of the double support (17) holds that heel edge while the sole
  rolls flat on a planned pitch (:func:`strike_pitch`), the box behind the heel edge meanwhile.

Plans walk along the x axis (:class:`jismpc.plan.footstep_plan.FootstepPlan`); used by the condensed JIS-MPC QP.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pinocchio as pin

from jismpc import checks
from jismpc.errors import ConfigError


@dataclass(frozen=True)
class HeelOff:
    """Heel-off settings (s, m, rad)."""

    theta: float = 0.5  # rad, the rear sole's planned heel-up pitch at its lift-off
    slide: float = 0.2  # s, the stance box's slide to the toe edge
    hold: float = 0.15  # s, on the toe strip before the touchdown in front
    strip: float = 0.005  # m, the toe strip's length
    min_stride: float = 0.3  # m, shorter strides stay flat-footed
    pivot_tolerance: float = 0.01  # m, a sole pivots where the box is this close to its toe edge or beyond
    # heel-strike (0: the front sole lands flat): the swing ends toe-up by ``strike`` rad, reached over its last
    # ``tilt`` s, landing on the heel edge, which (17) then holds while the sole rolls flat over ``roll`` s
    strike: float = 0.0
    tilt: float = 0.3
    roll: float = 0.18

    def __post_init__(self):
        for name in ("theta", "slide", "strip", "min_stride", "pivot_tolerance", "tilt", "roll"):
            checks.positive(f"heel_off.{name}", getattr(self, name))
        for name in ("hold", "strike"):
            if checks.real(f"heel_off.{name}", getattr(self, name)) < 0:
                raise ConfigError(f"heel_off.{name} must be >= 0, got {getattr(self, name)!r}")

    @classmethod
    def of(cls, value: HeelOff | dict | None) -> HeelOff | None:
        """A HeelOff from itself, a dict of its fields (presets are data) or None."""
        if value is None or isinstance(value, cls):
            return value
        if isinstance(value, dict):
            unknown = sorted(set(value) - set(cls.__dataclass_fields__))
            if unknown:
                raise ConfigError(f"heel_off: unknown field(s) {unknown}; valid: {list(cls.__dataclass_fields__)}")
            return cls(**value)
        raise ConfigError(f"heel_off: expected a HeelOff, a dict of its fields or None, got {type(value).__name__}")


@dataclass(frozen=True)
class Stride:
    """A long stride: the stance footstep, the swing footstep landing ahead of it, and the stance
    foot's next lift-off (the end of the double support after the swing lands)."""

    stance: object  # plan.Footstep
    swing: object
    t_off: float


def long_strides(plan, cfg: HeelOff) -> tuple[Stride, ...]:
    """The plan's strides of at least ``cfg.min_stride`` along x."""
    steps, out = plan.footsteps, []
    if any(abs(s.yaw) > 1e-9 for s in steps):
        raise ConfigError("heel_off: the plan must walk along the x axis (every footprint at yaw 0)")
    for k, swing in enumerate(steps[2:]):
        stance = [s for s in steps[: k + 2] if s.foot != swing.foot][-1]
        if swing.position[0] - stance.position[0] >= cfg.min_stride:
            later = [s for s in steps[k + 3 :] if s.foot == stance.foot]
            out.append(Stride(stance, swing, later[0].t_lift if later else plan.duration))
    return tuple(out)


def planned_pitch(strides, cfg: HeelOff, foot: str, t: float) -> tuple[float, float]:
    """Least heel-up pitch of ``foot`` at ``t`` and its rate: 0 when its toe strip starts (``hold``
    before the touchdown in front), ``cfg.theta`` at its lift-off; (0, 0) outside."""
    for s in strides:
        t0 = s.swing.t_land - cfg.hold
        if s.stance.foot == foot and t0 <= t <= s.t_off:
            rate = cfg.theta / (s.t_off - t0)
            return rate * (t - t0), rate
    return 0.0, 0.0


def strike_pitch(strides, cfg: HeelOff, foot: str, t: float) -> tuple[float, float]:
    """Planned pitch of the landing sole ``foot`` at ``t`` (toe-up < 0) and its rate: down to ``-strike``
    over the swing's last ``tilt`` s, back to flat over the first ``roll`` s on the ground; (0, 0) outside."""
    if cfg.strike <= 0:
        return 0.0, 0.0
    for s in strides:
        if s.swing.foot != foot:
            continue
        t_land = s.swing.t_land
        if t_land - cfg.tilt <= t < t_land:
            return -cfg.strike * (t - t_land + cfg.tilt) / cfg.tilt, -cfg.strike / cfg.tilt
        if t_land <= t < t_land + cfg.roll:
            return -cfg.strike * (t_land + cfg.roll - t) / cfg.roll, cfg.strike / cfg.roll
    return 0.0, 0.0


def pivot_offset(theta: np.ndarray, rate: np.ndarray, half_sole: float):
    """Where a sole pitched ``theta`` about its toe (theta > 0, heel up) or heel (theta < 0, toe up) edge
    has its center against the flat sole's, and that offset's rate: (dx, dz), (dx', dz') of shape (N,)."""
    sign = np.sign(theta)
    dx, dz = sign * half_sole * (1.0 - np.cos(theta)), half_sole * np.abs(np.sin(theta))
    return (dx, dz), (half_sole * np.abs(np.sin(theta)) * rate, sign * half_sole * np.cos(theta) * rate)


def slide_boxes(
    strides,
    cfg: HeelOff,
    times: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    z: np.ndarray,
    box_x: float,
    half_sole: float,
) -> None:
    """The toe-strip boxes of the module docstring, written in place into the x column of the moving
    box ``lo``, ``hi`` (N, 2) and its center ``z`` at ``times`` (N,); ``box_x`` is the box's length."""
    bx = box_x / 2
    for s in strides:
        xs, xf = s.stance.position[0], s.swing.position[0]
        toe = xs + half_sole
        t0 = s.swing.t_land - cfg.hold - cfg.slide
        for j, t in enumerate(times):
            if t0 <= t < s.swing.t_land:
                a = min(1.0, (t - t0) / cfg.slide)
                lo[j, 0] = (xs - bx) + a * (toe - cfg.strip - (xs - bx))
                hi[j, 0] = (xs + bx) + a * (toe - (xs + bx))
            elif s.swing.t_land <= t < s.t_off:
                c = toe + (t - s.swing.t_land) / (s.t_off - s.swing.t_land) * (xf - toe)
                lo[j, 0], hi[j, 0] = max(c - bx, toe - cfg.strip), max(c + bx, toe)
                if cfg.strike > 0 and t < s.swing.t_land + cfg.roll:  # behind the front heel edge while it rolls
                    hi[j, 0] = min(hi[j, 0], xf - half_sole + cfg.strip)
                    lo[j, 0] = min(lo[j, 0], hi[j, 0])
            else:
                continue
            z[j, 0] = 0.5 * (lo[j, 0] + hi[j, 0])


def edge_linearization(lin, tag: str, offset: np.ndarray) -> SimpleNamespace:
    """Sole ``tag``'s pose, Jacobian and drift moved to the point ``offset`` of the sole frame, for
    (17) on that point, at the samples' velocities ``lin.v``: ``v_e = v - [r]x omega`` (r = R
    offset) and the classical acceleration ``a_e = a - [r]x alpha + omega x (omega x r)``."""
    R, J, d, pos = (getattr(lin, f"{tag}_{k}") for k in ("rot", "J", "d", "pos"))
    Je, de, pe = J.copy(), d.copy(), pos.copy()
    for i in range(len(R)):
        r = R[i] @ offset
        omega = J[i, 3:] @ lin.v[i]
        Je[i, :3] -= pin.skew(r) @ J[i, 3:]
        de[i, :3] += np.cross(d[i, 3:], r) + np.cross(omega, np.cross(omega, r))
        pe[i] += r
    return SimpleNamespace(
        **{
            f"{tag}_rot": R,
            f"{tag}_J": np.ascontiguousarray(Je),
            f"{tag}_d": np.ascontiguousarray(de),
            f"{tag}_pos": pe,
        }
    )
