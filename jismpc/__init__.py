"""jismpc: Joint-Level IS-MPC, a whole-body MPC for humanoid walking (Belvedere et al.).

The layers, each importing only those below it (tests/test_layers.py):

- ``jismpc.app``: the walk loop, CLI, campaigns, sweeps, plots, replay;
- ``jismpc.sim``: DART, the ideal loop, the measured state and its CoM filter;
- ``jismpc.control``: JIS-MPC (the paper's QP and its blocks, feasibility, solvers), the IS-MPC baseline;
- ``jismpc.plan`` (footsteps, the plan's references) and ``jismpc.model`` (robot presets, the Pinocchio model);
- the core: the C++ kernels (``_core``) and their NumPy twin (``reference``), checks, bounds, file readers.

The names a user's loop needs are importable from here: ``from jismpc import Robot, JISMPC, GAITS, make_plan``.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_API = {
    "Robot": "jismpc.model.robot",
    "RobotPreset": "jismpc.model.robot",
    "ROBOTS": "jismpc.model.robot",
    "FootstepPlan": "jismpc.plan.footstep_plan",
    "GaitParams": "jismpc.plan.footstep_plan",
    "GAITS": "jismpc.plan.footstep_plan",
    "JISMPC": "jismpc.control.mpc",
    "MPCParams": "jismpc.control.mpc",
    "ISMPC": "jismpc.control.ismpc",
    "ISMPCParams": "jismpc.control.ismpc",
    "Controller": "jismpc.control.controller",
    "IdealLoop": "jismpc.sim.ideal",
    "Simulation": "jismpc.sim.dart",
    "make_plan": "jismpc.app.walk_plan",
    "WalkConfig": "jismpc.app.run",
    "walk": "jismpc.app.run",
    "ConfigError": "jismpc.errors",
}
__all__ = sorted(_API)


def __getattr__(name: str):
    """The public API, imported on first use (``import jismpc`` stays light)."""
    if name in _API:
        return getattr(importlib.import_module(_API[name]), name)
    raise AttributeError(f"module 'jismpc' has no attribute {name!r}; the API: {', '.join(__all__)}")
