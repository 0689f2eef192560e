"""Fixtures shared across test files."""

from __future__ import annotations

import os

import pytest

# The tests check math, not timing: without a deadline (MPCParams.deadline_ms) a loaded machine does not
# turn a late solve into a fallback; tests/test_solvers.py sets deadline_ms itself to test the fallback.
os.environ.setdefault("JISMPC_DEADLINE_MS", "0")


@pytest.fixture(scope="session", params=["core", "numpy"])
def kernels(request):
    """The condensed model's kernels: the C++ core, then its NumPy twin (jismpc.reference); a controller
    built with either (``kernels=``) must compute the same thing."""
    from jismpc import _core, reference

    return {"core": _core, "numpy": reference}[request.param]


@pytest.fixture(scope="session")
def shoved_run(tmp_path_factory):
    """One DART run in which the QPs fail: G1 shoved with 300 N from behind for 0.1 s at t = 0.2 s,
    walked through the experiments' worker (``run_walk``): its table row and its run folder."""
    from jismpc.app.experiments import WalkJob, run_walk
    from jismpc.app.run import WalkConfig
    from jismpc.sim.dart import Push

    run_dir = tmp_path_factory.mktemp("shove")
    config = WalkConfig(gait_overrides={"steps": 1}, push=Push(180.0, 300.0, 0.2, 0.1))
    return run_walk(WalkJob("shove", config, "torso_tilt", str(run_dir)))["row"], run_dir
