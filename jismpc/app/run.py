"""A closed-loop walk: robot + footstep plan + controller + DART, logged and summarized.

This is the only place where the controller meets the simulator, and it uses nothing but
the controller's public API (measured state in, joint accelerations out)::

    result = walk(WalkConfig(robot="g1", gait="standard"), out_dir="runs/standard")
    result.summary["fell"], result.summary["iter_ms"]["median"]
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from jismpc import bounds, checks
from jismpc.app.report import (  # noqa: F401  (LOG_BASE, TIMING_PARTS, REAL_TIME_BUDGET_MS: re-exported)
    LOG_BASE,
    REAL_TIME_BUDGET_MS,
    TIMING_PARTS,
    _log_row,
    _log_soles,
    _summary,
    applied_tuning,
)
from jismpc.app.runs import write_json, write_log
from jismpc.app.walk_plan import (
    check_footsteps,
    check_velocity,
    make_plan,
    velocity_plan,
)
from jismpc.errors import ConfigError
from jismpc.model.presets import canonical, preset_of, preset_record
from jismpc.model.robot import GaitTuning, Robot, RobotPreset
from jismpc.plan import sources, velocity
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
    # timing fields override the gait preset's), a (dx, dy, dyaw) repeat of the gait's steps (sources.Repeat)
    # or a sources.ToPose. Checked with the robot when the config is made (its soles, the ZMP box, the legs' reach)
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
        object.__setattr__(self, "footsteps", sources.source(self.footsteps))
        src = self.footsteps
        if self.velocity_schedule is not None:
            object.__setattr__(self, "velocity_schedule", velocity.Schedule.of(self.velocity_schedule))
            if src is not None:
                raise ConfigError("velocity_schedule: the commands place the footprints; drop footsteps")
            for name in ("steps", "speed"):
                if name in self.gait_overrides:
                    raise ConfigError(f"{name}: the velocity schedule sets the steps and strides; drop the override")
        if src is not None:
            if "steps" in self.gait_overrides and not isinstance(src, sources.Repeat):
                raise ConfigError(
                    f"steps: the footstep {'file' if isinstance(src, sources.PlanFile) else 'target'} "
                    f"sets the number of steps; drop the override"
                )
            if "speed" in self.gait_overrides and not src.uses_speed:
                raise ConfigError("speed: a footstep file or repeat sets the strides itself; drop the override")
        # validates the overrides, then their bounds (the push against the plan's duration below, for a footstep list)
        steered = self.velocity_schedule is not None
        bounds.check_walk(self.gait_params(), self.push if src is None and not steered else None)
        bounds.check_options(self.controller, self.track, self.mpc_overrides, _settings(self.controller))
        controller_params(self)  # their values: the params are built (and checked) now, not when the walk starts
        if src is not None:
            check_footsteps(self)
        if steered:
            check_velocity(self)

    def gait_params(self) -> GaitParams:
        """The gait preset with the robot's tuning, a plan file's timing (and step count) and the overrides."""
        src = self.footsteps
        timing = src.timing if isinstance(src, sources.PlanFile) else {}
        gait = GAITS[self.gait].replace(**{**self.tuning().gait, **timing, **self.gait_overrides})
        if isinstance(src, sources.PlanFile):
            gait = gait.replace(steps=len(src.prints) - 2, first_swing=src.prints[0].side)
        return gait

    def tuning(self) -> GaitTuning:
        """What the robot preset changes in this gait preset (none with ``gait_tuning=False``)."""
        return preset_of(self.robot).gaits.get(self.gait, GaitTuning()) if self.gait_tuning else GaitTuning()


def controller_params(config: WalkConfig):
    """The controller's params this walk runs with: JIS-MPC's the robot preset's, its tuning of the gait, then the
    overrides (MPCParams.for_robot); the IS-MPC baseline's its defaults with the overrides."""
    if config.controller == "jis":
        from jismpc.control.mpc import MPCParams

        return MPCParams.for_preset(
            preset_of(config.robot),
            joint_limits=config.joint_limits,
            track=config.track,
            **{"deadline_ms": config.deadline_ms, **config.tuning().mpc, **config.mpc_overrides},
        )
    from jismpc.control.ismpc import ISMPCParams

    return ISMPCParams(joint_limits=config.joint_limits, **config.mpc_overrides)


def check_tuning(preset) -> None:
    """A robot preset's GaitTuning names gait presets (jismpc.plan.footstep_plan.GAITS), GaitParams fields and
    MPCParams fields only (ConfigError naming the valid ones)."""
    from jismpc.control.mpc import MPCParams

    unknown = sorted(set(preset.gaits) - set(GAITS))
    if unknown:
        raise ConfigError(
            f"RobotPreset {preset.name}: gaits {unknown} are not gait presets; valid gaits: {sorted(GAITS)}"
        )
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


def gait_preset(robot: str, gait: str) -> GaitParams:
    """The gait preset as ``robot`` walks it: jismpc.plan.footstep_plan.GAITS with the robot preset's GaitTuning."""
    return WalkConfig(robot=robot, gait=gait).gait_params()


def make_controller(config: WalkConfig, robot: Robot, plan: FootstepPlan, kernels=None):
    """JIS-MPC or the IS-MPC baseline (jismpc.control.controller.Controller) with :func:`controller_params`;
    ``kernels``: the condensed model's module, the C++ core (None) or its NumPy twin (the bench's A/B)."""
    z_c = config.gait_params().target_com_height(robot.com_height)
    if config.controller == "jis":
        from jismpc.control.mpc import JISMPC as controller
    else:
        from jismpc.control.ismpc import ISMPC as controller
    return controller(robot, plan, controller_params(config), com_height=z_c, kernels=kernels)


@dataclass
class WalkResult:
    summary: dict
    log: dict[str, list]
    out_dir: Path | None


def walk(
    config: WalkConfig,
    out_dir: str | Path | None = None,
    progress: Callable[[float, float], None] | None = None,
    sim_config=None,
    on_step: Callable[[float, np.ndarray], None] | None = None,
) -> WalkResult:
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
        fell = _run_loop(
            config, robot, plan, ctrl, sim, kf, log, iter_ms, zmp_violation, margins, progress, failures := [], on_step
        )
    except KeyboardInterrupt:  # SIGINT/SIGTERM: write what was run (summary "interrupted"), then pass it on
        interrupted, fell = True, False
        _trim(log, iter_ms, zmp_violation, margins)
    first_failure = failures[0] if failures else None
    gait = plan.gait  # re-planned by velocity commands: the steps walked
    wall = time.perf_counter() - wall0
    if interrupted and not iter_ms:  # nothing ran: what the run was, and that it was interrupted
        summary = dict(
            robot=robot.name,
            controller=config.controller,
            simulator=config.simulator,
            fell=False,
            steps_planned=gait.steps,
            steps_completed=0,
            sim_time_s=0.0,
            qp_failures=0,
        )
    else:
        summary = _summary(
            config, robot, plan, gait, ctrl, sim, log, iter_ms, zmp_violation, margins, fell, wall, q_start
        )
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


def _run_loop(
    config, robot, plan, ctrl, sim, kf, log, iter_ms, zmp_violation, margins, progress, failures, on_step=None
) -> bool:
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
        zmp_violation.append(0.0 if fell else m.zmp_outside_soles)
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
