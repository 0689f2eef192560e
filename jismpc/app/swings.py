"""What each swing foot did against its plan: apex height, touchdown time and speed, landing error.

Read from a walk's log (the measured sole positions and the feet's measured load), one record per
planned step whose lift-off the run reached. A swing that the controller tracks with a lag shows a
low apex and a late touchdown; a hard landing shows a high touchdown speed (with kinematic joints
it is passed on to the whole body: docs/limitations.md).
"""

from __future__ import annotations

import numpy as np

from jismpc.plan.footstep_plan import FootstepPlan


def swing_report(plan: FootstepPlan, log: dict) -> list[dict]:
    """One record per planned step lifted off before the log ends (keys below, SI units).

    ``touchdown_s`` is the first logged time after mid-swing at which the foot carries load (``None``,
    as are the other touchdown fields, if it never did); ``touchdown_speed_m_s`` the sole's downward
    speed over the control step before the one the load appears in (the approach, before the impact);
    ``landing_error_m`` the sole's horizontal distance to its footprint at touchdown;
    ``height_at_land_m`` the sole's height at the planned touchdown (the logged sample nearest it;
    ``None`` if the log ends before): how far behind its reference the descent is.
    """
    t = np.asarray(log["t"], dtype=float)
    if t.size < 2:
        return []
    dt = float(t[1] - t[0])
    g = plan.gait
    records = []
    for i, step in enumerate(plan.footsteps[2:]):
        if step.t_lift >= t[-1]:
            break
        side = step.foot
        sole = np.column_stack([np.asarray(log[f"{side}_sole_{a}"], dtype=float) for a in "xyz"])
        loaded = np.asarray(log[f"{side}_contact"], dtype=float) > 0.5
        window = (t >= step.t_lift) & (t <= step.t_land + plan.double_support_after(i))
        after = np.flatnonzero((t > step.t_lift + 0.5 * (step.t_land - step.t_lift)) & loaded)
        record = dict(
            foot=side,
            t_lift=float(step.t_lift),
            t_land=float(step.t_land),
            apex_planned_m=float(g.swing_height),
            apex_m=float(sole[window, 2].max(initial=-np.inf)),
            touchdown_s=None,
            touchdown_delay_s=None,
            touchdown_speed_m_s=None,
            landing_error_m=None,
            height_at_land_m=None,
        )
        if step.t_land <= t[-1]:
            record["height_at_land_m"] = float(sole[np.argmin(np.abs(t - step.t_land)), 2])
        if after.size and after[0] >= 2:
            k = after[0]
            record.update(
                touchdown_s=float(t[k]),
                touchdown_delay_s=float(t[k] - step.t_land),
                touchdown_speed_m_s=float((sole[k - 2, 2] - sole[k - 1, 2]) / dt),
                landing_error_m=float(np.linalg.norm(sole[k, :2] - step.position[:2])),
            )
        records.append(record)
    return records


def describe(records: list[dict]) -> str:
    """One line for people: the range of apexes reached, touchdown delays and speeds ("" without swings)."""
    if not records:
        return ""
    apex = [100 * r["apex_m"] for r in records]
    text = f"swing feet: apex {min(apex):.1f}-{max(apex):.1f} cm of {100 * records[0]['apex_planned_m']:.1f}"
    landed = [r for r in records if r["touchdown_s"] is not None]
    if landed:
        delay = [r["touchdown_delay_s"] for r in landed]
        speed = max(100 * r["touchdown_speed_m_s"] for r in landed)
        text += f", touchdown {min(delay):+.2f} to {max(delay):+.2f} s from the plan at up to {speed:.1f} cm/s"
    heights = [1000 * r["height_at_land_m"] for r in records if r["height_at_land_m"] is not None]
    if heights:
        text += f", {min(heights):.1f}-{max(heights):.1f} mm up at the planned touchdown"
    missed = len(records) - len(landed)
    return text + (f", {missed} swing(s) without touchdown" if missed else "")
