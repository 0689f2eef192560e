"""Input checks shared by the modules: one clear ConfigError naming the argument."""

from __future__ import annotations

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
