"""A closed-loop walk: robot + footstep plan + controller + DART, logged and summarized.

This is the only place where the controller meets the simulator, and it uses nothing but
the controller's public API (measured state in, joint accelerations out)::

    result = walk(WalkConfig(robot="g1", gait="standard"), out_dir="runs/standard")
    result.summary["fell"], result.summary["iter_ms"]["median"]
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from jismpc import bounds, checks
from jismpc.app.runs import write_json, write_log
from jismpc.app.swings import swing_report
from jismpc.app.walk_plan import (
    check_footsteps,
    check_velocity,
    final_base_pose_error,
    footsteps_report,
    make_plan,
    velocity_plan,
)
from jismpc.errors import ConfigError
from jismpc.model.presets import canonical, preset_of, preset_record
from jismpc.model.robot import GaitTuning, Robot, RobotPreset
from jismpc.plan import footsteps as fsteps
from jismpc.plan import velocity
from jismpc.plan.footstep_plan import GAITS, FootstepPlan, GaitParams
from jismpc.sim.estimation import CoMKalmanFilter, KalmanConfig

CONTROLLERS = ("jis", "is")
SIMULATORS = ("dart", "ideal")  # jismpc.sim.dart.Simulation, jismpc.sim.ideal.IdealLoop


@dataclass(frozen=True)
class WalkConfig:
    """One run: which robot, gait (preset + explicit overrides), controller and disturbance."""

    robot: str | RobotPreset = "g1"  # a built-in preset's name or a RobotPreset (jismpc.model.presets)
    gait: str = "standard"
    gait_overrides: dict = field(default_factory=dict)  # GaitParams fields, e.g. {"speed": 0.2}
    controller: str = "jis"
    joint_limits: bool = True
    track: str = "feasibility"
    push: object | None = None  # jismpc.sim.dart.Push
    kalman: bool = True  # filter the measured CoM (paper Sect. VII)
    mpc_overrides: dict = field(default_factory=dict)  # MPCParams / ISMPCParams fields
    diagnose_failure: bool = True  # name the conflicting constraints of the first failed QP (a few seconds)
    simulator: str = "dart"  # or "ideal": the robot moves exactly as commanded (jismpc.sim.ideal)
    # the robot preset's GaitTuning of this gait (robot.RobotPreset.gaits); False: the gait as jismpc.plan.footstep_plan.GAITS
    # has it, with the robot's own weights
    gait_tuning: bool = True
    # where the footprints come from (jismpc.plan.footsteps): None, the gait's straight walk; a plan file's path (its
    # timing fields override the gait preset's), a (dx, dy, dyaw) repeat of the gait's steps (footsteps.Repeat)
    # or a footsteps.ToPose. Checked with the robot when the config is made (its soles, the ZMP box, the legs' reach)
    footsteps: object = None
    # ms, JIS-MPC's deadline per step() in this simulated loop (MPCParams.deadline_ms). 0, the default: none, the
    # simulator waits for the controller, so a run's outcome does not depend on the machine's load; > 0 emulates
    # a real-time loop. Either way summary.json counts the steps over REAL_TIME_BUDGET_MS (over_budget_steps)
    deadline_ms: float = 0.0
    # velocity commands (jismpc.plan.velocity.Schedule, a schedule file's path, or rows (time, vx, vy, wz)): the walk
    # starts standing and calls the controller's set_velocity at each row's time; None: no commands. Instead of
    # ``footsteps``; checked when the config is made (a dry run of the plan: its strides, the push inside it)
    velocity_schedule: object = None

    def __post_init__(self):
        object.__setattr__(self, "robot", canonical(self.robot))  # a built-in preset as its name
        if self.gait not in GAITS:
            raise ConfigError(f"gait: unknown {self.gait!r}; valid: {sorted(GAITS)}")
        check_tuning(preset_of(self.robot))
        if self.controller not in CONTROLLERS:
            raise ConfigError(f"controller: unknown {self.controller!r}; valid: {list(CONTROLLERS)}")
        if self.simulator not in SIMULATORS:
            raise ConfigError(f"simulator: unknown {self.simulator!r}; valid: {list(SIMULATORS)}")
        if self.simulator == "ideal" and self.push is not None:
            raise ConfigError("push: the ideal loop applies no forces; push with simulator 'dart'")
        bounds.DEADLINE.check("deadline_ms", self.deadline_ms)
        if self.deadline_ms and self.controller != "jis":
            raise ConfigError("deadline_ms: JIS-MPC's option; the IS-MPC baseline has no deadline")
        object.__setattr__(self, "footsteps", fsteps.source(self.footsteps))
        src = self.footsteps
        if self.velocity_schedule is not None:
            object.__setattr__(self, "velocity_schedule", velocity.Schedule.of(self.velocity_schedule))
            if src is not None:
                raise ConfigError("velocity_schedule: the commands place the footprints; drop footsteps")
            for name in ("steps", "speed"):
                if name in self.gait_overrides:
                    raise ConfigError(f"{name}: the velocity schedule sets the steps and strides; drop the override")
        if src is not None:
            if "steps" in self.gait_overrides and not isinstance(src, fsteps.Repeat):
                raise ConfigError(f"steps: the footstep {'file' if isinstance(src, fsteps.PlanFile) else 'target'} "
                                  f"sets the number of steps; drop the override")
            if "speed" in self.gait_overrides and not src.uses_speed:
                raise ConfigError("speed: a footstep file or repeat sets the strides itself; drop the override")
        # validates the overrides, then their bounds (the push against the plan's duration below, for a footstep list)
        steered = self.velocity_schedule is not None
        bounds.check_walk(self.gait_params(), self.push if src is None and not steered else None)
        bounds.check_options(self.controller, self.track, self.mpc_overrides, _settings(self.controller))
        self.controller_params()  # their values: the params are built (and checked) now, not when the walk starts
        if src is not None:
            check_footsteps(self)
        if steered:
            check_velocity(self)

    def gait_params(self) -> GaitParams:
        """The gait preset with the robot's tuning, a plan file's timing (and step count) and the overrides."""
        src = self.footsteps
        timing = src.timing if isinstance(src, fsteps.PlanFile) else {}
        gait = GAITS[self.gait].replace(**{**self.tuning().gait, **timing, **self.gait_overrides})
        if isinstance(src, fsteps.PlanFile):
            gait = gait.replace(steps=len(src.prints) - 2, first_swing=src.prints[0].side)
        return gait

    def controller_params(self):
        """The controller's params (MPCParams or ISMPCParams) this walk runs with."""
        return controller_params(self)

    def tuning(self) -> GaitTuning:
        """What the robot preset changes in this gait preset (none with ``gait_tuning=False``)."""
        return preset_of(self.robot).gaits.get(self.gait, GaitTuning()) if self.gait_tuning else GaitTuning()


def controller_params(config: WalkConfig):
    """The controller's params this walk runs with: JIS-MPC's the robot preset's, its tuning of the gait, then the
    overrides (MPCParams.for_robot); the IS-MPC baseline's its defaults with the overrides."""
    if config.controller == "jis":
        from jismpc.control.mpc import MPCParams

        return MPCParams.for_preset(preset_of(config.robot), joint_limits=config.joint_limits, track=config.track,
                                    **{"deadline_ms": config.deadline_ms, **config.tuning().mpc, **config.mpc_overrides})
    from jismpc.control.ismpc import ISMPCParams

    return ISMPCParams(joint_limits=config.joint_limits, **config.mpc_overrides)


def check_tuning(preset) -> None:
    """A robot preset's GaitTuning names gait presets (jismpc.plan.footstep_plan.GAITS), GaitParams fields and
    MPCParams fields only (ConfigError naming the valid ones)."""
    from jismpc.control.mpc import MPCParams

    unknown = sorted(set(preset.gaits) - set(GAITS))
    if unknown:
        raise ConfigError(f"RobotPreset {preset.name}: gaits {unknown} are not gait presets; valid gaits: {sorted(GAITS)}")
    for gait, tuning in preset.gaits.items():
        checks.fields_of(f"RobotPreset {preset.name}: gaits[{gait!r}].gait", tuning.gait, GaitParams)
        checks.fields_of(f"RobotPreset {preset.name}: gaits[{gait!r}].mpc", tuning.mpc, MPCParams)


def _settings(controller: str) -> set[str]:
    """The names of the controller's params (what ``mpc_overrides`` may set)."""
    from dataclasses import fields

    if controller == "jis":
        from jismpc.control.mpc import MPCParams as params
    else:
        from jismpc.control.ismpc import ISMPCParams as params
    return {f.name for f in fields(params)}


def applied_tuning(config: WalkConfig) -> dict | None:
    """The robot's GaitTuning as the run applied it (its MPC part to JIS-MPC only), or None."""
    t = config.tuning()
    applied = {"gait": dict(t.gait), "mpc": dict(t.mpc) if config.controller == "jis" else {}}
    return applied if applied["gait"] or applied["mpc"] else None


def gait_preset(robot: str, gait: str) -> GaitParams:
    """The gait preset as ``robot`` walks it: jismpc.plan.footstep_plan.GAITS with the robot preset's GaitTuning."""
    return WalkConfig(robot=robot, gait=gait).gait_params()


def make_controller(config: WalkConfig, robot: Robot, plan: FootstepPlan):
    """JIS-MPC or the IS-MPC baseline (jismpc.control.controller.Controller) with :func:`controller_params`."""
    z_c = config.gait_params().target_com_height(robot.com_height)
    if config.controller == "jis":
        from jismpc.control.mpc import JISMPC

        return JISMPC(robot, plan, controller_params(config), com_height=z_c)
    from jismpc.control.ismpc import ISMPC

    return ISMPC(robot, plan, controller_params(config), com_height=z_c)


@dataclass
class WalkResult:
    summary: dict
    log: dict[str, list]
    out_dir: Path | None


REAL_TIME_BUDGET_MS = 8.0  # a 100 Hz loop's share for the controller (MPCParams.deadline_ms's default)
TIMING_PARTS = ("linearize", "assemble", "solve", "other")  # MPCOutput.timings_ms: parts of one step()
LOG_BASE = ["t", "base_x", "base_y", "base_z", "base_roll", "base_pitch", "base_yaw", "com_x", "com_y", "com_z",
            "zmp_x", "zmp_y", "zmp_min_x", "zmp_max_x", "zmp_min_y", "zmp_max_y", "feasibility_margin",
            "qp_status", "iter_ms", *(f"ms_{part}" for part in TIMING_PARTS), "push_fx", "push_fy", "push_fz", "zmp_pred_x", "zmp_pred_y",
            "left_contact", "right_contact", "torso_err_rad", "l_x", "l_y", "l_z", "qp_iterations",
            "left_sole_x", "left_sole_y", "left_sole_z", "right_sole_x", "right_sole_y", "right_sole_z",
            "left_sole_z_ref", "right_sole_z_ref"]


def walk(config: WalkConfig, out_dir: str | Path | None = None,
         progress: Callable[[float, float], None] | None = None, sim_config=None,
         on_step: Callable[[float, np.ndarray], None] | None = None) -> WalkResult:
    """Simulate ``config`` (in DART, or the ideal loop) until the plan ends or the robot falls; write
    results to ``out_dir``. ``sim_config``: a SimConfig (DART) or IdealConfig (ideal loop). ``on_step(t, q)``
    after each control step (a live viewer): the simulated time and configuration; it must not modify q."""
    robot = Robot(config.robot)
    if config.velocity_schedule is None:
        plan = make_plan(robot, config.gait_params(), config.footsteps)
    else:  # standing; the schedule's first row (t = 0) starts the walk (set_velocity re-plans it in place)
        plan = velocity_plan(robot, config.gait_params())
    gait = plan.gait  # a footstep list's: its steps
    ctrl = make_controller(config, robot, plan)
    sim = _make_loop(config, robot, sim_config)
    sim.reset()
    dt = sim.config.dt
    kf = CoMKalmanFilter(KalmanConfig(dt=dt))
    q, v = sim.state()
    q_start = q.copy()
    lin = robot.linearize(q[None], v[None])
    kf.reset(lin.com[0], lin.com_vel[0])
    log = {k: [] for k in LOG_BASE + [f"q_{n}" for n in robot.joint_names]}
    iter_ms, zmp_violation, margins = [], [], []
    wall0 = time.perf_counter()
    interrupted = False
    try:
        fell = _run_loop(config, robot, plan, ctrl, sim, kf, log, iter_ms, zmp_violation, margins,
                         progress, failures := [], on_step)
    except KeyboardInterrupt:  # SIGINT/SIGTERM: write what was run (summary "interrupted"), then pass it on
        interrupted, fell = True, False
        _trim(log, iter_ms, zmp_violation, margins)
    first_failure = failures[0] if failures else None
    gait = plan.gait  # re-planned by velocity commands: the steps walked
    wall = time.perf_counter() - wall0
    if interrupted and not iter_ms:  # nothing ran: what the run was, and that it was interrupted
        summary = dict(robot=robot.name, controller=config.controller, simulator=config.simulator, fell=False,
                       steps_planned=gait.steps, steps_completed=0, sim_time_s=0.0, qp_failures=0)
    else:
        summary = _summary(config, robot, plan, gait, ctrl, sim, log, iter_ms, zmp_violation, margins, fell, wall,
                           q_start)
    summary["interrupted"] = interrupted
    summary["robot_preset"] = preset_record(robot.preset)  # how to rebuild the robot (jismpc.app.render.load_run)
    summary["first_qp_failure"] = _failure_report(first_failure, ctrl, config.diagnose_failure and not interrupted)
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        write_log(out_dir / "log.csv", log)
        if first_failure is not None and first_failure[1].qp is not None:
            first_failure[1].qp.save(out_dir / FAILED_QP_FILE)
            summary["first_qp_failure"]["qp_file"] = FAILED_QP_FILE
        write_json(out_dir / "summary.json", summary)
    if interrupted:
        raise KeyboardInterrupt
    return WalkResult(summary, log, out_dir)


def _trim(log: dict[str, list], *lists: list) -> None:
    """Cut the log's columns and ``lists`` to the rows every one of them has (an interrupt can land mid-row)."""
    rows = min([len(c) for c in log.values()] + [len(x) for x in lists])
    for column in [*log.values(), *lists]:
        del column[rows:]


def _run_loop(config, robot, plan, ctrl, sim, kf, log, iter_ms, zmp_violation, margins, progress,
              failures, on_step=None) -> bool:
    """The closed loop of :func:`walk` until the plan ends (a velocity command moves its end), appending to its
    lists; True if the robot fell (or the simulator's state stopped being finite: a blow-up is a fall)."""
    fell, com_acc = False, np.zeros(3)
    rows = config.velocity_schedule.rows if config.velocity_schedule is not None else ()
    row, k = 0, 0
    while k < int(round(plan.duration / sim.config.dt)):
        k += 1
        t = sim.time
        while row < len(rows) and rows[row][0] <= t + velocity.LIFT_TOLERANCE:  # the schedule's next command
            ctrl.set_velocity(*rows[row][1].as_list(), t=t)
            row += 1
        q, v = sim.state()
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            return True
        lin = robot.linearize(q[None], v[None])
        if config.kalman:
            p_est, v_est = kf.update(lin.com[0], com_acc)
            com_xy, com_vel_xy = p_est[:2], v_est[:2]
        else:
            com_xy, com_vel_xy = lin.com[0, :2], lin.com_vel[0, :2]
        t0 = time.perf_counter()
        out = ctrl.step(t, q, v, com_xy=com_xy, com_vel_xy=com_vel_xy)
        iter_ms.append(1e3 * (time.perf_counter() - t0))
        if not out.ok and not failures:
            failures.append((t, out))
        com_acc = lin.J_com[0] @ out.nu_dot + lin.d_com[0]
        sim.step(out.nu_dot if sim.commands == "nu_dot" else out.joint_acc)
        m = sim.measure()
        margins.append(out.feasibility_margin)
        q_next = sim.state()[0]
        if not np.all(np.isfinite(q_next)):  # the simulator blew up: a fall (its row is not logged)
            return True
        soles = robot.sole_placements(q_next)
        fell = sim.fallen()
        # not at the step that falls: its state can be anything (G1 without joint limits: the base 22 km down)
        zmp_violation.append(0.0 if fell else _box_violation(m, soles, robot))
        _log_row(log, m, out, robot, sim, q_next, iter_ms[-1])
        _log_soles(log, soles, plan, sim.time)
        if progress is not None:
            progress(sim.time, plan.duration)
        if on_step is not None:
            on_step(sim.time, q_next)
        if fell:
            break
    return fell


FAILED_QP_FILE = "qp_failure.npz"


def outcome(summary: dict) -> str:
    """One word for a run: FELL, walked (every planned step taken) or INCOMPLETE (standing, steps missing:
    e.g. the ideal loop, where nothing can fall over, under plans that no longer walk)."""
    if summary.get("fell"):
        return "FELL"
    return "walked" if summary.get("steps_completed") == summary.get("steps_planned") else "INCOMPLETE"


def _make_loop(config: WalkConfig, robot: Robot, sim_config):
    if config.simulator == "ideal":
        from jismpc.sim.ideal import IdealConfig, IdealLoop

        return IdealLoop(robot, sim_config or IdealConfig())
    from jismpc.sim.dart import SimConfig, Simulation

    return Simulation(robot, sim_config or SimConfig(), push=config.push)


def _failure_report(failure, ctrl, diagnose_it: bool) -> dict | None:
    """The first failed QP: when, the solver's status and, with ``diagnose_it``, the verdict of
    :func:`jismpc.control.diagnosis.diagnose` on it (which constraints conflict, or that it was feasible after
    all); ``conflict`` is None when the controller kept no QP (or ``diagnose_it`` is off)."""
    if failure is None:
        return None
    t, out = failure
    report = dict(t_s=float(t), status=out.status, qp_file=None, conflict=None)
    if diagnose_it and out.qp is not None and out.qp.row_names:
        from jismpc.control.diagnosis import diagnose

        conflict = diagnose(out.qp, ctrl.row_groups())
        report["conflict"] = dict(conflict.as_dict(), text=conflict.describe())
    return report


def _box_violation(m, soles: dict, robot: Robot) -> float:
    """Distance (m) of the measured ZMP outside the soles (placements ``soles``) actually in contact (0 inside)."""
    zmp = m.zmp
    if not np.all(np.isfinite(zmp)):
        return 0.0
    corners = []
    half = np.array([robot.sole_length, robot.sole_width]) / 2
    for inside, tag in zip(m.feet_in_contact, ("lf", "rf")):
        if inside:
            R = soles[tag][1][:2, :2]
            c = soles[tag][0][:2]
            corners += [c + R @ (half * s) for s in ((1, 1), (1, -1), (-1, -1), (-1, 1))]
    if not corners:
        return 0.0
    return _distance_outside_hull(zmp, np.array(corners))


def _distance_outside_hull(p: np.ndarray, pts: np.ndarray) -> float:
    """Distance from ``p`` to the convex hull of 2-D points ``pts`` (0 inside), in plain float
    arithmetic (a handful of points per control step: NumPy's per-call overhead dominated)."""
    px, py = (float(c) for c in p)
    hull = _convex_hull(pts)
    inside, best = True, math.inf
    for (ax, ay), (bx, by) in zip(hull, hull[1:] + hull[:1]):
        ex, ey = bx - ax, by - ay
        if ex * (py - ay) - ey * (px - ax) < 0:
            inside = False
        s = min(max(((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey), 0.0), 1.0)
        dx, dy = px - (ax + s * ex), py - (ay + s * ey)
        best = min(best, math.sqrt(dx * dx + dy * dy))
    return 0.0 if inside else best


def _convex_hull(pts: np.ndarray) -> list[tuple[float, float]]:
    """Counter-clockwise convex hull (monotone chain) of 2-D points, as (x, y) tuples."""
    points = sorted(set(map(tuple, pts.round(12).tolist())))
    if len(points) < 3:
        return points

    def half(points):
        out = []
        for p in points:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(points), half(points[::-1])
    return lower[:-1] + upper[:-1]


def _log_row(log, m, out, robot, sim, q, ms) -> None:
    force = sim.push.force if (sim.push is not None and m.push_active) else np.zeros(3)
    row = dict(
        t=m.t, base_x=m.base_pos[0], base_y=m.base_pos[1], base_z=m.base_pos[2],
        base_roll=m.base_rpy[0], base_pitch=m.base_rpy[1], base_yaw=m.base_rpy[2],
        com_x=m.com[0], com_y=m.com[1], com_z=m.com[2], zmp_x=m.zmp[0], zmp_y=m.zmp[1],
        zmp_min_x=out.zmp_box[0][0], zmp_max_x=out.zmp_box[1][0], zmp_min_y=out.zmp_box[0][1],
        zmp_max_y=out.zmp_box[1][1], feasibility_margin=out.feasibility_margin, qp_status=out.status,
        iter_ms=ms, push_fx=force[0], push_fy=force[1], push_fz=force[2], zmp_pred_x=out.zmp_pred[0],
        zmp_pred_y=out.zmp_pred[1], left_contact=int(m.feet_in_contact[0]), right_contact=int(m.feet_in_contact[1]),
        torso_err_rad=out.task_errors.get("torso_rad", math.nan), l_x=out.l[0], l_y=out.l[1], l_z=out.l[2],
        qp_iterations=out.iterations,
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


def _summary(config, robot, plan, gait, ctrl, sim, log, iter_ms, zmp_violation, margins, fell, wall,
             q_start=None) -> dict:
    q, _ = sim.state()
    qj = np.array([log[f"q_{n}"] for n in robot.joint_names])
    viol = np.maximum(0.0, np.maximum(robot.q_min[:, None] - qj, qj - robot.q_max[:, None]))
    ms = np.array(iter_ms)
    completed = _steps_taken(plan, log)
    status = ctrl.status()
    return dict(
        robot=robot.name, controller=config.controller, simulator=config.simulator,
        gait=dict(speed=gait.speed if config.velocity_schedule is None and (config.footsteps is None
                                                                            or config.footsteps.uses_speed) else None,
                  step_duration=gait.step_duration, single_support=gait.single_support,
                  steps=gait.steps, com_height=gait.target_com_height(robot.com_height)),
        footsteps=footsteps_report(config.footsteps, gait, config.velocity_schedule),
        joint_limits=config.joint_limits, track=config.track,
        **status.settings,
        gait_tuning=applied_tuning(config), fell=bool(fell),
        steps_planned=plan.footstep_count if hasattr(plan, "footstep_count") else gait.steps,
        steps_completed=completed, sim_time_s=float(sim.time), wall_time_s=float(wall),
        real_time_factor=float(sim.time / wall) if wall > 0 else math.nan,
        iterations=status.iterations,
        iter_ms=dict(median=float(np.median(ms)), p95=float(np.percentile(ms, 95)), max=float(ms.max())),
        iter_parts_ms=_part_medians(log),
        over_budget_steps=int(np.count_nonzero(ms[1:] > REAL_TIME_BUDGET_MS)),  # the first: the solver's setup
        qp_failures=status.qp_failures, deadline_misses=status.deadline_misses,
        fallbacks=status.fallbacks, max_zmp_violation_m=float(max(zmp_violation, default=0.0)),
        pivot_nodes=status.pivot_nodes,  # (17) node blocks held at a sole's edge (heel_off)
        joint_limit_violation_rad=float(viol.max(initial=0.0)),
        feasibility_margin_min_m=float(min(margins, default=math.nan)),
        final_base_position=[float(x) for x in q[:3]],
        final_base_pose_error=final_base_pose_error(plan, q if q_start is None else q_start, q),
        arm_swing_opposition=arm_swing_opposition(robot, log),
        footsteps_planned=[[float(f.position[0]), float(f.position[1]), float(f.yaw), f.foot] for f in plan.footsteps],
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
        torso_error_rad=dict(rms=float(np.sqrt(np.mean(torso[finite] ** 2))) if finite.any() else math.nan,
                             max=float(torso[finite].max()) if finite.any() else math.nan),
        pelvis_tilt_max_rad=float(tilt.max(initial=0.0)),
        com_height_m=dict(min=float(z.min(initial=math.inf)), max=float(z.max(initial=-math.inf)),
                          target=float(com_height_target)),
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
