"""The plan a walk takes (jismpc.app.run): from the robot's standing soles, the gait's straight walk or a footstep
source (jismpc.plan.footsteps), checked against the robot; and how far the walk's base ended from it."""

from __future__ import annotations

import math

import numpy as np

from jismpc import bounds, checks
from jismpc.errors import ConfigError
from jismpc.model.robot import Robot
from jismpc.plan import footsteps as fsteps
from jismpc.plan import sources
from jismpc.plan.footstep_plan import FootstepPlan, GaitParams

# m, rad: how far a plan file's initial soles may be from the robot's standing ones (the file has them to 4 decimals;
# a controller's reset allows more, jismpc.control.controller.START_TOLERANCE, for a robot that stopped walking)
START_TOLERANCE = (0.005, 0.01)


def make_plan(robot: Robot, gait: GaitParams, footsteps=None, q: np.ndarray | None = None) -> FootstepPlan:
    """The footstep plan that starts from the soles where they stand at ``q`` (default: the standing posture
    ``q0``; a walk that stopped restarts from its measured ``q``, Controller.reset): the straight walk of
    ``gait`` along the feet's heading, or the footprints of ``footsteps`` (a source of
    :func:`jismpc.plan.sources.source`) with the gait's timing. A plan file's initial soles must be those
    (within :data:`START_TOLERANCE`); every step's stride within the legs' reach
    (:func:`jismpc.control.reach.check_strides`)."""
    q = robot.q0 if q is None else checks.measured_state(robot.nq, robot.nv, q, np.zeros(robot.nv))[0]
    lin = robot.linearize(q[None], np.zeros((1, robot.nv)))
    yaw = [float(np.arctan2(R[1, 0], R[0, 0])) for R in (lin.lf_rot[0], lin.rf_rot[0])]
    left, right = (*lin.lf_pos[0, :2], yaw[0]), (*lin.rf_pos[0, :2], yaw[1])
    src = sources.source(footsteps)
    if src is None:
        return FootstepPlan(
            gait, left, right, robot.sole_length, robot.sole_width, tuple(robot.zmp_box), robot.preset.zmp_margin
        )
    prints = src.build(gait, left, right)
    if isinstance(src, sources.PlanFile):
        _check_start(robot, src, {"left": left, "right": right})
    from jismpc.control.reach import check_strides

    try:
        plan = FootstepPlan.from_footsteps(
            gait, prints, robot.sole_length, robot.sole_width, tuple(robot.zmp_box), robot.preset.zmp_margin
        )
        check_strides(robot, plan.footprints, gait.target_com_height(robot.com_height))
    except ConfigError as exc:
        raise ConfigError(f"{src.path}: {exc}" if isinstance(src, sources.PlanFile) else str(exc)) from None
    return plan


def velocity_plan(robot: Robot, gait: GaitParams) -> FootstepPlan:
    """The plan a velocity walk starts from: the robot standing on its soles, no step yet (a command, the
    controller's set_velocity, re-plans it in place: jismpc.plan.velocity)."""
    return make_plan(robot, gait.replace(steps=0), sources.Repeat(0.0))


def check_velocity(config) -> None:
    """A jismpc.app.run.WalkConfig's velocity schedule against its robot: every row within the planner's limits at the
    gait's step duration, then the footprints a walk following it plans (jismpc.plan.velocity.dry_run) within the legs'
    reach, the push inside that plan, heel-off not with a turn."""
    from jismpc.control.reach import check_strides
    from jismpc.plan.velocity import dry_run

    robot, gait, schedule = Robot(config.robot), config.gait_params(), config.velocity_schedule
    schedule.check(gait.step_duration)
    plan = dry_run(schedule, velocity_plan(robot, gait), 0.01)
    try:
        check_strides(robot, plan.footprints, gait.target_com_height(robot.com_height))
    except ConfigError as exc:
        raise ConfigError(f"{schedule.source}: {exc}") from None
    bounds.check_walk(plan.gait, config.push)
    heel_off = {**config.tuning().mpc, **config.mpc_overrides}.get("heel_off") if config.controller == "jis" else None
    if heel_off is not None and any(abs(f.yaw) > 1e-9 for f in plan.footprints):
        raise ConfigError(
            f"{schedule.source}: heel_off (the robot's tuning of this gait, or mpc_overrides) needs "
            f"every footprint at yaw 0, the schedule turns; turn without it (--no-gait-tuning, "
            f"gait_tuning=False)"
        )


def check_footsteps(config) -> None:
    """A jismpc.app.run.WalkConfig's footstep source against its robot (make_plan's checks), its push inside the
    plan, and heel-off (it plans along the x axis) not with turned footprints."""
    plan = make_plan(Robot(config.robot), config.gait_params(), config.footsteps)
    bounds.check_walk(plan.gait, config.push)
    heel_off = {**config.tuning().mpc, **config.mpc_overrides}.get("heel_off") if config.controller == "jis" else None
    if heel_off is not None and any(abs(f.yaw) > 1e-9 for f in plan.footprints):
        raise ConfigError(
            "footsteps: heel_off (the robot's tuning of this gait, or mpc_overrides) needs every "
            "footprint at yaw 0; turn without it (--no-gait-tuning, gait_tuning=False)"
        )


def _check_start(robot: Robot, src, soles: dict) -> None:
    for i, f in enumerate(src.prints[:2]):
        x, y, yaw = soles[f.side]
        off, turn = fsteps.offset((x, y, yaw), (f.x, f.y, f.yaw))
        if off > START_TOLERANCE[0] or turn > START_TOLERANCE[1]:
            raise ConfigError(
                f"{src.path}: footsteps[{i}]: {robot.name}'s {f.side} sole stands at ({x:.4f}, {y:.4f}, "
                f"{yaw:.3f}), the file has ({f.x:.4f}, {f.y:.4f}, {f.yaw:.3f}); the first two entries are "
                f"the robot's standing soles (`jismpc plan` writes them)"
            )


def footsteps_report(src, gait: GaitParams, schedule=None) -> dict:
    """Where the plan's footprints came from (``kind``: straight, repeat, to_pose, file or velocity, with its
    parameters) and ``text``, the words a title gives it."""
    if schedule is not None:
        return dict(
            kind="velocity",
            source=schedule.source,
            rows=len(schedule.rows),
            text=f"{gait.steps} steps steered by {len(schedule.rows)} velocity commands, {gait.step_duration} s each",
        )
    if src is None:
        return dict(kind="straight", text=f"{gait.speed} m/s, {gait.step_duration} s steps")
    return dict(src.as_dict(), text=f"{src.describe(gait.steps)}, {gait.step_duration} s each")


def _base_xy_yaw(q: np.ndarray) -> tuple[np.ndarray, float]:
    x, y, z, w = q[3:7]  # Pinocchio's base quaternion (x, y, z, w)
    return np.array(q[:2], dtype=float), math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def final_base_pose_error(plan: FootstepPlan, q_start: np.ndarray, q_end: np.ndarray) -> dict:
    """The final base against where the plan leaves it: its standing pose relative to the midpoint and heading
    of the initial footprints, carried to those of the last two. ``position_m`` (xy distance), ``x_m``,
    ``y_m`` (world frame) and ``yaw_rad`` (wrapped to [-pi, pi))."""

    def feet(a, b):
        return (a.xy + b.xy) / 2, fsteps.mean_yaw(a.yaw, b.yaw)

    (m0, h0), (m1, h1) = feet(*plan.footprints[:2]), feet(*plan.footprints[-2:])
    (p0, yaw0), (p1, yaw1) = _base_xy_yaw(q_start), _base_xy_yaw(q_end)
    rot = h1 - h0
    expected = m1 + fsteps.rotation(rot) @ (p0 - m0)
    err = p1 - expected
    yaw_err = (yaw1 - (yaw0 + rot) + math.pi) % (2.0 * math.pi) - math.pi
    return dict(position_m=float(np.hypot(*err)), x_m=float(err[0]), y_m=float(err[1]), yaw_rad=float(yaw_err))
