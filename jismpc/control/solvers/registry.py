"""The solver adapters by name: ``make_solver("osqp")``; an unknown name or a missing package is a
:class:`~jismpc.errors.ConfigError` that lists the valid names (and says what to install)."""

from __future__ import annotations

import dataclasses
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


def _adapter(name: str) -> type[QPSolver]:
    """The adapter class (its module imports without the solver's package)."""
    check_name(name)
    module, cls, _ = SOLVERS[name]
    return getattr(importlib.import_module(f"{__package__}.{module}"), cls)


def make_settings(name: str, fields: dict):
    """The settings dataclass of adapter ``name`` with ``fields`` over its defaults; a ConfigError that lists
    the valid field names for an unknown one."""
    settings_cls = _adapter(name).Settings
    if not isinstance(fields, dict):
        raise ConfigError(f"qp_settings: expected a dict of {name} settings, got {fields!r}")
    valid = [f.name for f in dataclasses.fields(settings_cls)]
    if unknown := sorted(set(fields) - set(valid)):
        raise ConfigError(f"qp_settings: unknown {name} setting(s) {unknown}; valid: {valid}")
    return settings_cls(**fields)


def make_solver(name: str, settings=None, **options) -> QPSolver:
    """The adapter ``name`` with its settings dataclass ``settings`` (its defaults when None; a dict: those
    fields over the defaults) and adapter ``options`` (e.g. ``A_mask`` for OSQP)."""
    check_name(name)
    package = SOLVERS[name][2]
    try:
        adapter = _adapter(name)
        if isinstance(settings, dict):
            settings = make_settings(name, settings)
        return adapter(**options) if settings is None else adapter(settings, **options)
    except ImportError as exc:
        raise ConfigError(
            f"qp_solver {name!r}: needs the {package!r} package (pip install {package}); installed: {list(available())}"
        ) from exc
