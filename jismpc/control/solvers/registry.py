"""The solver adapters by name: ``make_solver("osqp")``; an unknown name or a missing package is a
:class:`~jismpc.errors.ConfigError` that lists the valid names (and says what to install)."""

from __future__ import annotations

import importlib
import importlib.util

from jismpc.errors import ConfigError

from .base import QPSolver

# name -> (module of jismpc.control.solvers, adapter class, pip package)
SOLVERS: dict[str, tuple[str, str, str]] = {
    "osqp": ("osqp", "OSQPAdapter", "osqp"),
    "daqp": ("daqp", "DAQPAdapter", "daqp"),
    "proxqp": ("proxqp", "ProxQPAdapter", "proxsuite"),
    "piqp": ("piqp", "PIQPAdapter", "piqp"),
}
_MODULE = {"osqp": "osqp", "daqp": "daqp", "proxsuite": "proxsuite", "piqp": "piqp"}


def _installed(package: str) -> bool:
    try:
        return importlib.util.find_spec(_MODULE[package]) is not None
    except (ImportError, ValueError):  # a module blocked in sys.modules has no spec
        return False


def available() -> tuple[str, ...]:
    """The adapters whose package is installed."""
    return tuple(name for name, (_, _, package) in SOLVERS.items() if _installed(package))


def check_name(name: str) -> None:
    if name not in SOLVERS:
        raise ConfigError(f"qp_solver: unknown {name!r}; valid: {sorted(SOLVERS)}")


def make_solver(name: str, settings=None, **options) -> QPSolver:
    """The adapter ``name`` with its settings dataclass ``settings`` (its defaults when None) and
    adapter ``options`` (e.g. ``A_mask`` for OSQP)."""
    check_name(name)
    module, cls, package = SOLVERS[name]
    try:
        adapter = getattr(importlib.import_module(f"{__package__}.{module}"), cls)
        return adapter(**options) if settings is None else adapter(settings, **options)
    except ImportError as exc:
        raise ConfigError(
            f"qp_solver {name!r}: needs the {package!r} package (pip install {package}); installed: {list(available())}"
        ) from exc
