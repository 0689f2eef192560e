"""``bench/zmp_gap.py``'s decomposition, in the ideal loop where two of its three gaps must vanish.

The ideal loop moves the robot exactly as commanded, base included, and reports the ZMP of that motion: so the
base gap and the sensor gap are zero to rounding, and the model gap is the QP's ZMP rows against the centroidal
dynamics (5) of its own command: a few mm with the paper's constant-height rows (10), well under a millimetre
with ``zmp_height="varying"`` (docs/walking-region.md, section 7)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from jismpc.app.run import WalkConfig
from jismpc.model.robot import Robot

BENCH = Path(__file__).resolve().parents[1] / "bench"


@pytest.fixture(scope="module")
def zmp_gap():
    sys.path.insert(0, str(BENCH))  # zmp_gap imports swing_probe, its neighbour
    try:
        spec = importlib.util.spec_from_file_location("zmp_gap", BENCH / "zmp_gap.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(BENCH))
    return module


# varying: first order about the auxiliary trajectory; with the presets' weights of session 23, median 0.007 mm,
# p90 0.06, max 1.4 (the constant rows: 1.3, 6.3, 9.0)
@pytest.mark.parametrize("zmp_height, bound_mm", [("constant", None), ("varying", 2.0)])
def test_only_the_model_gap_remains_in_the_ideal_loop(zmp_gap, zmp_height, bound_mm):
    config = WalkConfig(
        gait_overrides=dict(speed=0.4, step_duration=0.8, single_support=0.56, steps=3),
        simulator="ideal",
        kalman=False,
        mpc_overrides={"qp_solver": "daqp", "prediction": "anchored", "zmp_height": zmp_height},
    )
    rows, contacts, fell, timings = zmp_gap.record(Robot("g1"), config, t_end=1.6)
    assert not fell and len(rows) == 160 and set(timings) >= {"linearize", "assemble", "solve", "other"}
    walking = rows[60:]  # from 0.6 s: the first step's single support and on
    assert np.abs(walking[:, 1:3]).max() < 1e-9, "ideal loop: the realized base is the commanded one"
    np.testing.assert_allclose(walking[:, 3:5], 0.0, atol=1e-8)
    model_mm = 1e3 * walking[:, 0]
    if bound_mm is None:
        assert np.median(model_mm) > 0.5, "the constant-height rows ignore the CoM's vertical motion"
    else:
        assert model_mm.max() < bound_mm and np.median(model_mm) < 0.05
