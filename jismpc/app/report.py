"""What a walk logs and reports: the rows of log.csv, the keys of summary.json (docs/outputs.md), and the
measurements they are made of (the ZMP outside the soles in contact, the steps taken, the posture, the arm swing)."""

from __future__ import annotations

import math
from dataclasses import asdict

import numpy as np

from jismpc import files
from jismpc.app.swings import swing_report
from jismpc.app.walk_plan import final_base_pose_error, footsteps_report
from jismpc.files import LOG_COLUMNS
from jismpc.model.robot import Robot
from jismpc.plan.footstep_plan import FootstepPlan

REAL_TIME_BUDGET_MS = 8.0  # a 100 Hz loop's share for the controller (MPCParams.deadline_ms's default)
TIMING_PARTS = ("linearize", "assemble", "solve", "other")  # MPCOutput.timings_ms: parts of one step()
_REPLAYED = LOG_COLUMNS.index("iter_ms") + 1  # the columns a replay reads (jismpc.files.LOG_COLUMNS) end here
# log.csv's columns before the joints' q_<name>: the replay's, the step's time split, then the diagnostics
LOG_BASE = [
    *LOG_COLUMNS[:_REPLAYED],
    *(f"ms_{part}" for part in TIMING_PARTS),
    *LOG_COLUMNS[_REPLAYED:],
    "zmp_pred_x",
    "zmp_pred_y",
    "left_contact",
    "right_contact",
    "torso_err_rad",
    "l_x",
    "l_y",
    "l_z",
    "qp_iterations",
    *files.TURNED_BOX_COLUMNS,
    "left_sole_x",
    "left_sole_y",
    "left_sole_z",
    "right_sole_x",
    "right_sole_y",
    "right_sole_z",
    "left_sole_z_ref",
    "right_sole_z_ref",
]


def applied_tuning(config) -> dict | None:
    """The robot's GaitTuning as the run applied it (its MPC part to JIS-MPC only), or None."""
    t = config.tuning()
    applied = {"gait": dict(t.gait), "mpc": dict(t.mpc) if config.controller == "jis" else {}}
    return applied if applied["gait"] or applied["mpc"] else None


def _turned_box_row(out) -> dict:
    """(10)'s box at k in the log: its yaw, length (along its x axis) and width; centered as zmp_min/max's."""
    if out.zmp_box_turned is None:  # a controller without it: the world-aligned box
        psi, lo, hi = 0.0, *out.zmp_box
    else:
        psi, lo, hi = out.zmp_box_turned
    return dict(zmp_box_yaw=psi, zmp_box_length=hi[0] - lo[0], zmp_box_width=hi[1] - lo[1])


def _log_row(log, m, out, robot, sim, q, ms) -> None:
    force = sim.push.force if (sim.push is not None and m.push_active) else np.zeros(3)
    row = dict(
        t=m.t,
        base_x=m.base_pos[0],
        base_y=m.base_pos[1],
        base_z=m.base_pos[2],
        base_roll=m.base_rpy[0],
        base_pitch=m.base_rpy[1],
        base_yaw=m.base_rpy[2],
        com_x=m.com[0],
        com_y=m.com[1],
        com_z=m.com[2],
        zmp_x=m.zmp[0],
        zmp_y=m.zmp[1],
        zmp_min_x=out.zmp_box[0][0],
        zmp_max_x=out.zmp_box[1][0],
        zmp_min_y=out.zmp_box[0][1],
        zmp_max_y=out.zmp_box[1][1],
        feasibility_margin=out.feasibility_margin,
        qp_status=out.status,
        iter_ms=ms,
        push_fx=force[0],
        push_fy=force[1],
        push_fz=force[2],
        zmp_pred_x=out.zmp_pred[0],
        zmp_pred_y=out.zmp_pred[1],
        left_contact=int(m.feet_in_contact[0]),
        right_contact=int(m.feet_in_contact[1]),
        torso_err_rad=out.task_errors.get("torso_rad", math.nan),
        l_x=out.l[0],
        l_y=out.l[1],
        l_z=out.l[2],
        qp_iterations=out.iterations,
        **_turned_box_row(out),
        **{f"ms_{part}": out.timings_ms.get(part, math.nan) for part in TIMING_PARTS},
    )
    row.update({f"q_{name}": value for name, value in zip(robot.joint_names, q[7:])})
    for key, value in row.items():
        log[key].append(float(value) if isinstance(value, (np.floating, np.integer)) else value)


def _log_soles(log, soles: dict, plan: FootstepPlan, t: float) -> None:
    """The measured sole positions and the height of the swing reference the controller tracks, at ``t``."""
    for side, tag in (("left", "lf"), ("right", "rf")):
        for axis, value in zip("xyz", soles[tag][0]):
            log[f"{side}_sole_{axis}"].append(float(value))
        log[f"{side}_sole_z_ref"].append(float(plan.foot_references(side, np.array([t]))[0][0, 2]))


def _summary(
    config, robot, plan, gait, ctrl, sim, log, iter_ms, zmp_violation, margins, fell, wall, q_start=None
) -> dict:
    q, _ = sim.state()
    qj = np.array([log[f"q_{n}"] for n in robot.joint_names])
    viol = np.maximum(0.0, np.maximum(robot.q_min[:, None] - qj, qj - robot.q_max[:, None]))
    ms = np.array(iter_ms)
    completed = _steps_taken(plan, log)
    status = ctrl.status()
    return dict(
        robot=robot.name,
        controller=config.controller,
        simulator=config.simulator,
        gait=dict(
            speed=gait.speed
            if config.velocity_schedule is None and (config.footsteps is None or config.footsteps.uses_speed)
            else None,
            step_duration=gait.step_duration,
            single_support=gait.single_support,
            steps=gait.steps,
            com_height=gait.target_com_height(robot.com_height),
        ),
        footsteps=footsteps_report(config.footsteps, gait, config.velocity_schedule),
        joint_limits=config.joint_limits,
        track=config.track,
        **status.settings,
        gait_tuning=applied_tuning(config),
        fell=bool(fell),
        steps_planned=plan.footstep_count if hasattr(plan, "footstep_count") else gait.steps,
        steps_completed=completed,
        sim_time_s=float(sim.time),
        wall_time_s=float(wall),
        real_time_factor=float(sim.time / wall) if wall > 0 else math.nan,
        iterations=status.iterations,
        iter_ms=dict(median=float(np.median(ms)), p95=float(np.percentile(ms, 95)), max=float(ms.max())),
        iter_parts_ms=_part_medians(log),
        over_budget_steps=int(np.count_nonzero(ms[1:] > REAL_TIME_BUDGET_MS)),  # the first: the solver's setup
        qp_failures=status.qp_failures,
        deadline_misses=status.deadline_misses,
        fallbacks=status.fallbacks,
        max_zmp_violation_m=float(max(zmp_violation, default=0.0)),
        pivot_nodes=status.pivot_nodes,  # (17) node blocks held at a sole's edge (heel_off)
        joint_limit_violation_rad=float(viol.max(initial=0.0)),
        feasibility_margin_min_m=float(min(margins, default=math.nan)),
        final_base_position=[float(x) for x in q[:3]],
        final_base_pose_error=final_base_pose_error(plan, q if q_start is None else q_start, q),
        arm_swing_opposition=arm_swing_opposition(robot, log),
        footsteps_planned=[[float(f.position[0]), float(f.position[1]), float(f.yaw), f.foot] for f in plan.footsteps],
        footstep_times=[[float(f.t_lift), float(f.t_land)] for f in plan.footsteps[2:]],
        push=None if config.push is None else asdict(config.push),
        velocity_schedule=None if config.velocity_schedule is None else config.velocity_schedule.as_list(),
        zmp_box_size=[float(x) for x in robot.zmp_box],
        swings=swing_report(plan, log),
        posture=posture_report(log, gait.target_com_height(robot.com_height)),
    )


def _part_medians(log: dict) -> dict[str, float | None]:
    """Median ms of each part of the controller's step() (TIMING_PARTS; None for a part it does not report)."""
    out = {}
    for part in TIMING_PARTS:
        ms = np.asarray(log[f"ms_{part}"], dtype=float)
        ms = ms[np.isfinite(ms)]
        out[part] = float(np.median(ms)) if ms.size else None
    return out


def posture_report(log: dict, com_height_target: float) -> dict:
    """How upright the walk was: the torso task's orientation error (rad, RMS and max), the pelvis tilt
    from vertical (rad, max) and the CoM height's range against its target (m)."""
    torso = np.asarray(log["torso_err_rad"], dtype=float)
    roll, pitch = (np.asarray(log[k], dtype=float) for k in ("base_roll", "base_pitch"))
    tilt = np.arccos(np.clip(np.cos(roll) * np.cos(pitch), -1.0, 1.0))  # angle of the pelvis z axis to vertical
    z = np.asarray(log["com_z"], dtype=float)
    finite = np.isfinite(torso)
    return dict(
        torso_error_rad=dict(
            rms=float(np.sqrt(np.mean(torso[finite] ** 2))) if finite.any() else math.nan,
            max=float(torso[finite].max()) if finite.any() else math.nan,
        ),
        pelvis_tilt_max_rad=float(tilt.max(initial=0.0)),
        com_height_m=dict(
            min=float(z.min(initial=math.inf)), max=float(z.max(initial=-math.inf)), target=float(com_height_target)
        ),
    )


def _steps_taken(plan: FootstepPlan, log: dict, tol: float = 0.05) -> int:
    """Planned steps actually taken in the simulation: 0.3 s after each planned touchdown the
    sole is within ``tol`` (xy) and 1 cm (z) of its footprint, and over 0.1-0.5 s after it the
    foot carried load at least a quarter of the time (a rigid touchdown with kinematic joints
    can flip the whole load between the feet for a few tenths of a second before both share
    it); counted in order until the first miss. The sole positions are the logged ones."""
    t = np.asarray(log["t"])
    taken = 0
    for step in plan.footsteps[2:]:
        a, b, c = np.searchsorted(t, [step.t_land + 0.1, step.t_land + 0.3, step.t_land + 0.5])
        if c >= len(t):
            break
        pos = np.array([log[f"{step.foot}_sole_{axis}"][b] for axis in "xyz"])
        loaded = np.mean(log[f"{step.foot}_contact"][a : c + 1]) >= 0.25
        if not (loaded and np.linalg.norm(pos[:2] - step.position[:2]) < tol and abs(pos[2]) < 0.01):
            break
        taken += 1
    return taken


def _log_configurations(robot: Robot, log: dict) -> np.ndarray:
    """The logged configurations ``q`` (one per row) in the robot model's convention."""
    import pinocchio as pin

    n = len(log["t"])
    qs = np.empty((n, robot.nq))
    qs[:, 0], qs[:, 1], qs[:, 2] = log["base_x"], log["base_y"], log["base_z"]
    for k in range(n):
        R = pin.rpy.rpyToMatrix(log["base_roll"][k], log["base_pitch"][k], log["base_yaw"][k])
        qs[k, 3:7] = pin.Quaternion(R).coeffs()
    qs[:, 7:] = np.column_stack([log[f"q_{name}"] for name in robot.joint_names])
    return qs


def arm_swing_opposition(robot: Robot, log: dict) -> float:
    """Correlation of the elbows' fore-aft offset (left - right) with the feet's (right - left)
    over the run: +1 means the arms swing in perfect opposition to the legs (paper Sect. VII-A)."""
    if not robot.preset.elbows or len(log["t"]) < 10:
        return float("nan")
    qs = _log_configurations(robot, log)
    model, data = robot.model, robot.data
    import pinocchio as pin

    ids = [model.getJointId(name) for name in robot.preset.elbows]
    arms = np.empty(len(qs))
    for k, q in enumerate(qs):
        pin.forwardKinematics(model, data, q)
        arms[k] = data.oMi[ids[0]].translation[0] - data.oMi[ids[1]].translation[0]
    feet = np.asarray(log["right_sole_x"]) - np.asarray(log["left_sole_x"])
    if np.std(arms) < 1e-9 or np.std(feet) < 1e-9:
        return float("nan")
    return float(np.corrcoef(arms, feet)[0, 1])
