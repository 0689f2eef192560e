"""Input checks shared by the modules: one clear ConfigError naming the argument."""

from __future__ import annotations

import math
import numbers

import numpy as np

from jismpc import bounds
from jismpc.errors import ConfigError


def real_array(name: str, x) -> np.ndarray:
    """``x`` as a float64 array of real numbers (not complex, not objects or strings: NumPy would drop an
    imaginary part silently), or a ConfigError naming ``name``."""
    try:
        raw = np.asarray(x)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}: expected real numbers, got {type(x).__name__} ({exc})") from None
    if raw.dtype.kind not in "biuf":
        raise ConfigError(f"{name}: expected real numbers, got dtype {raw.dtype}")
    return raw.astype(np.float64, copy=False)


def finite_vector(name: str, x, size: int) -> np.ndarray:
    """``x`` as a float64 vector of ``size`` finite real numbers, or a ConfigError naming ``name``."""
    x = real_array(name, x)
    if x.shape != (size,):
        raise ConfigError(f"{name} must have shape ({size},), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ConfigError(f"{name} contains non-finite values")
    return x


def time(name: str, t: object) -> float:
    """A controller's clock reading as a float inside jismpc.bounds.TIME, or a ConfigError naming ``name``."""
    return bounds.TIME.check(name, t)


def measured_state(nq: int, nv: int, q, v, com_xy=None, com_vel_xy=None):
    """A controller's measured state: ``q`` (nq,) and ``v`` (nv,) finite, the optional filtered CoM position and
    velocity (x, y) finite pairs; ConfigError naming the bad one."""
    q, v = real_array("q", q), real_array("v", v)
    for name, arr, size in (("q", q, nq), ("v", v, nv)):
        if arr.shape != (size,):
            raise ConfigError(f"{name}: expected shape ({size},), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ConfigError(f"{name}: contains NaN or inf")
    com = [
        None if arr is None else finite_vector(name, arr, 2)
        for name, arr in (("com_xy", com_xy), ("com_vel_xy", com_vel_xy))
    ]
    return q, v, com[0], com[1]


def horizon(C, H, delta: float, control_dt: float) -> None:
    """The MPC grid: ``C >= 2`` control steps, a preview ``H > C`` (both within jismpc.bounds.HORIZON_NODES),
    ``0 < control_dt <= delta``."""
    if not (isinstance(C, int) and C >= 2):
        raise ConfigError(f"C: expected an integer >= 2, got {C!r}")
    if not (isinstance(H, int) and H > C):
        raise ConfigError(f"H: expected an integer > C = {C}, got {H!r}")
    bounds.HORIZON_NODES.check("C", C)
    bounds.HORIZON_NODES.check("H", H)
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


def fields_of(what: str, overrides: object, cls: type) -> None:
    """``overrides`` is a dict of ``cls``'s dataclass fields, or a ConfigError naming ``what``, the unknown keys and
    the valid ones."""
    from dataclasses import fields

    valid = [f.name for f in fields(cls)]
    if not isinstance(overrides, dict) or set(overrides) - set(valid):
        unknown = sorted(set(overrides) - set(valid)) if isinstance(overrides, dict) else overrides
        raise ConfigError(f"{what} must map {cls.__name__} fields to values; unknown {unknown!r}; valid: {valid}")
