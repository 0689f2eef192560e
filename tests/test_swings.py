"""The swing report read from a log: apex, touchdown time and speed, landing error, on a log made up
from the plan's own swing reference played back late and lower, so every number is known."""

from __future__ import annotations

import numpy as np
import pytest

from jismpc.app.swings import describe, swing_report
from jismpc.plan.footstep_plan import GAITS, FootstepPlan

DT, DELAY, SCALE = 0.01, 0.05, 0.5


def _made_up_log(plan: FootstepPlan, t_end: float) -> dict:
    """Each sole follows its reference DELAY late with heights scaled by SCALE; it carries load
    from when it is back on the ground (z = 0) after a swing."""
    t = DT * np.arange(1, int(round(t_end / DT)) + 1)
    log = {"t": list(t)}
    for side in ("left", "right"):
        pos = plan.foot_references(side, t - DELAY)[0]
        pos[:, 2] *= SCALE
        for i, axis in enumerate("xyz"):
            log[f"{side}_sole_{axis}"] = list(pos[:, i])
        log[f"{side}_contact"] = list((plan.contacts(side, t - DELAY)).astype(float))
    return log


def test_swing_report_reads_apex_touchdown_speed_and_landing_error():
    plan = FootstepPlan(GAITS["standard"].replace(steps=3), (0.0, 0.1, 0.0), (0.0, -0.1, 0.0), 0.2, 0.08, (0.1, 0.05))
    log = _made_up_log(plan, plan.duration)
    report = swing_report(plan, log)
    steps = plan.footsteps[2:]
    assert [r["foot"] for r in report] == [s.foot for s in steps]
    for r, step in zip(report, steps):
        assert r["apex_planned_m"] == 0.06
        assert r["apex_m"] == pytest.approx(SCALE * 0.06, abs=1e-4)  # the quintic's apex sampled every 10 ms
        assert r["touchdown_s"] == pytest.approx(step.t_land + DELAY)
        assert r["touchdown_delay_s"] == pytest.approx(DELAY)
        # the approach over the control step before the one the contact starts in
        z2, z1 = plan.foot_references(step.foot, np.array([step.t_land - 2 * DT, step.t_land - DT]))[0][:, 2]
        assert r["touchdown_speed_m_s"] == pytest.approx(SCALE * (z2 - z1) / DT, rel=1e-9)
        assert r["landing_error_m"] == pytest.approx(0.0, abs=1e-12)
        # at the planned touchdown the sole is where its reference was DELAY earlier, SCALE as high
        z_late = plan.foot_references(step.foot, np.array([step.t_land - DELAY]))[0][0, 2]
        assert z_late > 5e-4 and r["height_at_land_m"] == pytest.approx(SCALE * z_late, rel=1e-9)


def test_a_swing_cut_short_by_the_log_has_no_touchdown_and_later_steps_none():
    plan = FootstepPlan(GAITS["standard"].replace(steps=3), (0.0, 0.1, 0.0), (0.0, -0.1, 0.0), 0.2, 0.08, (0.1, 0.05))
    first = plan.footsteps[2]
    report = swing_report(plan, _made_up_log(plan, first.t_land - 0.1))
    assert len(report) == 1
    assert report[0]["touchdown_s"] is None and report[0]["touchdown_speed_m_s"] is None
    assert report[0]["height_at_land_m"] is None  # the log ends before the planned touchdown
    assert 0.0 < report[0]["apex_m"] <= SCALE * 0.06 + 1e-12
    assert swing_report(plan, {"t": [0.01]}) == []


def test_the_one_line_description_names_the_ranges():
    plan = FootstepPlan(GAITS["standard"].replace(steps=3), (0.0, 0.1, 0.0), (0.0, -0.1, 0.0), 0.2, 0.08, (0.1, 0.05))
    report = swing_report(plan, _made_up_log(plan, plan.duration))
    text = describe(report)
    assert text.startswith("swing feet: apex 3.0-3.0 cm of 6.0, touchdown +0.05 to +0.05 s") and "without" not in text
    up = 1000 * report[0]["height_at_land_m"]
    assert text.endswith(f"{up:.1f}-{up:.1f} mm up at the planned touchdown")
    cut = describe(swing_report(plan, _made_up_log(plan, plan.footsteps[2].t_land - 0.1)))
    assert cut.endswith("1 swing(s) without touchdown") and "touchdown +" not in cut
    assert describe([]) == ""
