"""What a closed loop reports after each control period, whether DART (`jismpc.sim.dart`) or the ideal
loop (`jismpc.sim.ideal`), and the one fall test both apply."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jismpc.errors import ConfigError

MIN_NORMAL_FORCE = 1e-6  # N; below this a foot is not considered loaded


@dataclass(frozen=True)
class Measurement:
    """What the loop measures after a step (world frame, SI units).

    In DART, zmp comes from the ground contact forces (NaN without contact) and foot_forces holds
    the total ground force on each sole ("left", "right"), both averaged over the DART sub-steps of
    the control period that just ended; in the ideal loop zmp is the one the commanded motion needs
    and the split between the feet is not measured (NaN). push_active tells whether the push acted.
    """

    t: float
    zmp: np.ndarray
    contact_normal_force: float
    feet_in_contact: tuple[bool, bool]
    base_pos: np.ndarray
    base_rpy: np.ndarray
    com: np.ndarray
    push_active: bool
    foot_forces: dict[str, np.ndarray]


def fall_detected(base_z: float, base_z0: float, torso_up_z: float, height_ratio: float, tilt_deg: float) -> bool:
    """Base below ``height_ratio`` of its start height, or torso tilted beyond ``tilt_deg`` (``torso_up_z``:
    the z component of the torso's z axis); a non-finite state counts as a fall."""
    if not (np.isfinite(base_z) and np.isfinite(torso_up_z)):
        return True
    tilt = np.degrees(np.arccos(np.clip(torso_up_z, -1.0, 1.0)))
    return bool(base_z < height_ratio * base_z0 or tilt > tilt_deg)


def check_fall_limits(owner: str, height_ratio: float, tilt_deg: float) -> None:
    """Validate the two limits of :func:`fall_detected` of config ``owner`` (ConfigError naming the field)."""
    if not 0 < height_ratio < 1:
        raise ConfigError(f"{owner}.fall_height_ratio must be in (0, 1), got {height_ratio!r}")
    if not 0 < tilt_deg < 180:
        raise ConfigError(f"{owner}.fall_tilt_deg must be in (0, 180), got {tilt_deg!r}")


def ground_zmp(wrench: np.ndarray) -> np.ndarray:
    """ZMP on the ground plane z = 0 from the ground wrench (f, tau) about the world origin: the
    point where the horizontal moment vanishes; NaN without a normal force."""
    f, tau = wrench[:3], wrench[3:]
    if f[2] <= MIN_NORMAL_FORCE:
        return np.full(2, np.nan)
    return np.array([-tau[1] / f[2], tau[0] / f[2]])


def wrench_of_force(p: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(f, p x f): a point force as a wrench about the origin (np.cross's arithmetic, without its overhead)."""
    (px, py, pz), (fx, fy, fz) = p.tolist(), f.tolist()
    return np.array([fx, fy, fz, py * fz - pz * fy, pz * fx - px * fz, px * fy - py * fx])
