"""Input checks shared by the modules: one clear ConfigError naming the argument."""

from __future__ import annotations

import math
import numbers

import numpy as np

from .errors import ConfigError


def finite_vector(name: str, x, size: int) -> np.ndarray:
    """``x`` as a float64 vector of ``size`` finite numbers, or a ConfigError naming ``name``."""
    x = np.asarray(x, dtype=np.float64)
    if x.shape != (size,):
        raise ConfigError(f"{name} must have shape ({size},), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ConfigError(f"{name} contains non-finite values")
    return x


def horizon(C, H, delta: float, control_dt: float) -> None:
    """The MPC grid: ``C >= 2`` control steps, a preview ``H > C``, ``0 < control_dt <= delta``."""
    if not (isinstance(C, int) and C >= 2):
        raise ConfigError(f"C: expected an integer >= 2, got {C!r}")
    if not (isinstance(H, int) and H > C):
        raise ConfigError(f"H: expected an integer > C = {C}, got {H!r}")
    if control_dt > delta:
        raise ConfigError(f"control_dt: must not exceed delta = {delta}, got {control_dt}")


def real(name: str, value: object) -> float:
    """``value`` as a finite float (not a bool), or a ConfigError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ConfigError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def positive(name: str, value: object) -> float:
    """``value`` as a finite float > 0, or a ConfigError naming ``name``."""
    if real(name, value) <= 0.0:
        raise ConfigError(f"{name} must be > 0, got {value!r}")
    return float(value)
