"""Command line: ``jismpc walk``, ``plan``, ``push-campaign``, ``sweep``, ``replay``, ``diagnose``, ``reach``, ``experiment``.

Exit status: 0 the plan was walked (every step landed on its footprint, no QP failed); 1 the run finished but
the robot fell, a step did not land or a QP failed; 2 bad input (one line on stderr, nothing written); 130 interrupted (SIGINT or SIGTERM: the
workers stopped, the run folder left as <name>.incomplete, docs/runs.md).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
import time
from pathlib import Path

# One BLAS thread: the QPs are small, and on a 2-core machine shared with the simulator two
# OpenBLAS threads made a 260x260 factorization 2x slower at the median and 300x at p95.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from jismpc.app.arguments import add_out, bounded, file_path, json_object, number, push, robot, step, target, values
from jismpc.control.zmp_height import ZMP_HEIGHTS
from jismpc.errors import ConfigError, JisMpcError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


_ROBOT_HELP = ("humanoid: a preset ({}), a Python file defining a RobotPreset, or package.module:NAME "
               "(docs/your-robot.md; default %(default)s)")
_WORKERS_HELP = "parallel runs (default: the cores this process may use)"
_QUIET_HELP = "no progress lines on stderr"


class _Parser(argparse.ArgumentParser):
    """argparse that reports bad input as one line and exit status 2."""

    def error(self, message: str):
        raise ConfigError(message)


def _robot_and_gait(parser: argparse.ArgumentParser) -> None:
    """--robot, --gait and the gait timing flags that override the preset (walk, reach)."""
    from jismpc import bounds
    from jismpc.model.robot import ROBOTS
    from jismpc.plan.footstep_plan import GAITS

    parser.add_argument("--robot", type=robot, default="g1", metavar="ROBOT", help=_ROBOT_HELP.format(", ".join(sorted(ROBOTS))))
    parser.add_argument("--gait", choices=list(GAITS), default="standard",
                        help="gait preset (docs/experiments.md): "
                             + "; ".join(f"{name} {g.speed:g} m/s, {g.step_duration:g} s steps" for name, g in GAITS.items())
                             + " (default %(default)s)")
    parser.add_argument("--speed", type=bounded(bounds.SPEED),
                        help="walking speed, m/s (default: the gait preset's)")
    parser.add_argument("--step-duration", type=bounded(bounds.STEP_DURATION),
                        help="s per step, single + double support (default: the gait preset's)")
    parser.add_argument("--single-support", type=bounded(bounds.SINGLE_SUPPORT),
                        help="s of each step on one foot, less than --step-duration (default: the gait preset's)")


def _footstep_flags(parser: argparse.ArgumentParser, with_file: bool) -> None:
    """--footsteps (walk), --step and --to: where the footprints come from (default: the gait's straight walk)."""
    group = parser.add_mutually_exclusive_group()
    if with_file:
        group.add_argument("--footsteps", type=file_path, metavar="PLAN.json",
                           help="walk a footstep plan file (docs/footsteps.md; `jismpc plan` writes one)")
        group.add_argument("--velocity-schedule", type=file_path, metavar="FILE",
                           help="steer the walk with velocity commands: rows `time vx vy wz` (s, m/s, rad/s in the "
                                "heading frame), piecewise constant, the first at 0, the last the stop 0 0 0 "
                                "(docs/footsteps.md)")
    group.add_argument("--step", type=step, metavar="DX,DY,DYAW",
                       help="--steps steps, each footprint DX, DY m from the previous in its heading frame, turned DYAW rad")
    group.add_argument("--to", type=target, metavar="X,Y,YAW",
                       help="turn, walk (strides up to speed x step duration) and turn to the pose X, Y m, YAW rad (world)")


def build_parser() -> argparse.ArgumentParser:
    from jismpc import bounds
    from jismpc.app.run import CONTROLLERS, SIMULATORS
    from jismpc.model.robot import ROBOTS

    p = _Parser(prog="jismpc", description="Joint-Level IS-MPC: whole-body MPC for humanoid walking.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    w = sub.add_parser("walk", help="walk a footstep plan in DART and write summary, log and plots")
    _robot_and_gait(w)
    w.add_argument("--steps", type=bounded(bounds.STEPS), help="number of steps (default: the gait preset's)")
    _footstep_flags(w, with_file=True)
    w.add_argument("--com-height", type=bounded(bounds.COM_HEIGHT),
                   help="desired CoM height, m (default: the gait preset's, from the robot's nominal one)")
    w.add_argument("--no-gait-tuning", action="store_true",
                   help="the gait preset as the paper gives it, without the robot's tuning of it (a GaitTuning in "
                        "jismpc.model.robot.ROBOTS; a tuned run prints what it applied)")
    w.add_argument("--controller", choices=CONTROLLERS, default="jis",
                   help="jis: JIS-MPC (joint-level, the paper's); is: the IS-MPC baseline (LIP + inverse kinematics) "
                        "(default %(default)s)")
    w.add_argument("--no-joint-limits", action="store_true", help="drop the joint-limit constraints (16)")
    w.add_argument("--track", choices=("feasibility", "zmp"), default="feasibility",
                   help="JIS-MPC's cost: feasibility: keep the feasibility variable inside its region (the paper's); "
                        "zmp: track the ZMP box's center (default %(default)s)")
    w.add_argument("--zmp-height", choices=ZMP_HEIGHTS,
                   help="JIS-MPC's ZMP rows: the paper's constant CoM height, or with the CoM's vertical motion "
                        "(default: the robot's gait preset, else constant)")
    w.add_argument("--qp-solver", choices=("daqp", "osqp", "proxqp", "piqp"),
                   help="QP solver of JIS-MPC (default: the robot's gait preset, else osqp; proxqp, piqp: pip install "
                        "jismpc[dense]; docs/solvers.md)")
    w.add_argument("--push", type=push, help="ANGLE_DEG,FORCE_N[,TIME_S[,DURATION_S]] (angle: where it comes from, 0 = front, "
                        "counter-clockwise; default: no push)")
    w.add_argument("--deadline-ms", type=bounded(bounds.DEADLINE), default=0.0,
                   help="JIS-MPC's deadline per iteration, emulating a real-time loop (a late solve gives way to the "
                        "previous plan, docs/solvers.md); default 0: none, the simulator waits, so the outcome does not "
                        "depend on the machine's load. summary.json counts the iterations over 8 ms either way")
    w.add_argument("--sim", choices=SIMULATORS, default="dart",
                   help="dart: the DART physics simulator; ideal: no simulator, the robot moves exactly as "
                        "commanded (tells the controller's limits from DART's) (default %(default)s)")
    add_out(w, "walk")
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    w.add_argument("--no-replay", action="store_true", help="skip replay.html and snapshots.png")
    w.add_argument("--view", action="store_true",
                   help="watch the walk live in a browser: prints meshcat's local URL once, then shows the robot "
                        f"every {LIVE_VIEW_EVERY} control steps (needs pip install meshcat; default: off)")
    f = sub.add_parser("plan", help="print a footstep plan file (JSON) for `jismpc walk --footsteps`")
    _robot_and_gait(f)
    f.add_argument("--steps", type=bounded(bounds.STEPS), help="number of steps (default: the gait preset's)")
    f.add_argument("--no-gait-tuning", action="store_true", help="the gait preset without the robot's tuning of it")
    _footstep_flags(f, with_file=False)
    r = sub.add_parser("replay", help="re-create replay.html and snapshots.png from a run folder")
    r.add_argument("run_dir", type=Path, help="a run folder of `jismpc walk` (its summary.json and log.csv)")
    d = sub.add_parser("diagnose", help="which constraints of a saved QP conflict (a run folder's qp_failure.npz)")
    d.add_argument("path", type=Path, help="a .npz written by QP.save, or a run folder holding qp_failure.npz")
    c = sub.add_parser("push-campaign", help="largest push survived per direction (the paper's Fig. 4)")
    c.add_argument("--robot", type=robot, default="g1", metavar="ROBOT", help=_ROBOT_HELP.format(", ".join(sorted(ROBOTS))))
    c.add_argument("--controllers", default="jis,is",
                   help="comma-separated controllers to push, from jis (JIS-MPC) and is (IS-MPC) (default %(default)s)")
    c.add_argument("--directions", type=bounded(bounds.DIRECTIONS), default=12,
                   help="number of push directions, equally spaced from 0 deg = from the front, counter-clockwise "
                        "(90 deg: from the left) (default %(default)s: every 30 deg)")
    c.add_argument("--forces", type=values(bounds.CAMPAIGN_FORCE), default="30:180:10",
                   help="push forces to try, N, LO:HI:STEP or A,B,C (default %(default)s)")
    c.add_argument("--time", type=bounded(bounds.PUSH_TIME), default=3.0,
                   help="s after the plan's start the push begins (default %(default)s)")
    c.add_argument("--duration", type=bounded(bounds.PUSH_DURATION), default=0.1,
                   help="s the push lasts (default %(default)s)")
    c.add_argument("--speed", type=bounded(bounds.SPEED), default=0.2,
                   help="walking speed of the push gait (the standard gait's timing), m/s (default %(default)s)")
    c.add_argument("--workers", type=bounded(bounds.WORKERS), default=None, help=_WORKERS_HELP)
    c.add_argument("--mode", choices=("bisect", "grid"), default="bisect",
                   help="bisect: binary search per direction (survival is nearly monotone in force); grid: every "
                        "force (default %(default)s)")
    add_out(c, "campaign")
    c.add_argument("--quiet", action="store_true", help=_QUIET_HELP)
    k = sub.add_parser("reach", help="can the legs span the gait's double support? (whole-body inverse kinematics)")
    _robot_and_gait(k)
    k.add_argument("--heights", type=values(bounds.COM_HEIGHT), help="CoM heights LO:HI:STEP in m (default: nominal -12..+2 cm)")
    k.add_argument("--pelvis-yaw", type=number(float, 0.0), default=0.0,
                   help="rad the pelvis may turn, the waist turning the torso back (default 0)")
    k.add_argument("--arm-range", type=number(float, 0.0), default=0.0,
                   help="rad each arm joint may leave the standing posture (default 0)")
    k.add_argument("--heel-toe", type=number(float, 0.0), default=0.0,
                   help="rad the rear sole may turn on its toe and the front one on its heel (default 0: flat)")
    add_out(k, None)
    e = sub.add_parser("experiment", help="reproduce an experiment of the paper's Sect. VII")
    e.add_argument("name", choices=("gaits", "joint-limits", "tracking", "push-campaign"),
                   help="which experiment (docs/experiments.md)")
    e.add_argument("--robot", type=robot, default="g1", metavar="ROBOT", help=_ROBOT_HELP.format(", ".join(sorted(ROBOTS))))
    e.add_argument("--workers", type=bounded(bounds.WORKERS), default=None, help=_WORKERS_HELP)
    e.add_argument("--sim", choices=SIMULATORS, default="dart",
                   help="ideal: the runs without a simulator (jismpc walk --sim ideal); not for push-campaign "
                        "(default %(default)s)")
    add_out(e, "experiment-<name>")
    e.add_argument("--quiet", action="store_true", help=_QUIET_HELP)
    s = sub.add_parser("sweep", help="the walking region: walk a grid of gaits, write region.json and region.png")
    s.add_argument("--robot", type=robot, default="g1", metavar="ROBOT", help=_ROBOT_HELP.format(", ".join(sorted(ROBOTS))))
    s.add_argument("--controller", choices=CONTROLLERS, default="jis",
                   help="jis: JIS-MPC; is: the IS-MPC baseline (default %(default)s)")
    s.add_argument("--speeds", type=values(bounds.SPEED), default="0:0.6:0.1",
                   help="m/s, LO:HI:STEP or A,B,C (default %(default)s)")
    s.add_argument("--step-durations", type=values(bounds.STEP_DURATION), default="0.5,0.6,0.8,1.0",
                   help="s, LO:HI:STEP or A,B,C (default %(default)s)")
    s.add_argument("--single-support-fractions", type=values(bounds.FRACTION), default="0.6,0.7,0.8",
                   help="single support as a fraction of the step duration, in (0, 1) (default %(default)s)")
    s.add_argument("--max-stride", type=bounded(bounds.STRIDE), default=0.4,
                   help="m: gaits whose stride speed x step duration exceeds it are skipped (default %(default)s)")
    s.add_argument("--steps", type=bounded(bounds.STEPS), default=8,
                   help="steps of each gait's plan (default %(default)s)")
    s.add_argument("--sim", choices=SIMULATORS, default="dart",
                   help="dart: the DART simulator; ideal: no simulator, the robot moves exactly as commanded "
                        "(default %(default)s)")
    s.add_argument("--mpc", type=json_object, default={},
                   help="the controller's parameters for every gait, a JSON object of MPCParams (or, with --controller "
                        "is, ISMPCParams) fields, e.g. '{\"prediction\": \"paper\"}' (default: the robot preset's)")
    s.add_argument("--workers", type=bounded(bounds.WORKERS), default=None, help="parallel walks (default: the cores)")
    add_out(s, "sweep")
    s.add_argument("--quiet", action="store_true", help=_QUIET_HELP)
    for sp in (c, e, s):
        sp.add_argument("--executor", choices=("process", "dask"), default="process",
                        help="process: a local process pool; dask: run the jobs on a Dask cluster (pip install "
                             "'dask[distributed]') (default %(default)s)")
        sp.add_argument("--scheduler", help="Dask scheduler address (default: a local cluster)")
    return p


def _gait_overrides(args) -> dict:
    names = {"speed": "speed", "step_duration": "step_duration", "single_support": "single_support",
             "steps": "steps", "com_height": "com_height"}
    return {field: getattr(args, arg) for arg, field in names.items() if getattr(args, arg, None) is not None}


def _footsteps(args):
    """The footstep source of --footsteps, --step or --to (None: the gait's straight walk), the flags it
    leaves no meaning to refused."""
    path, src = getattr(args, "footsteps", None), args.step or args.to
    if path is not None:
        src = path
    if getattr(args, "velocity_schedule", None) is not None:
        for flag, value in (("--steps", args.steps), ("--speed", args.speed)):
            if value is not None:
                raise ConfigError(f"{flag}: the velocity schedule (--velocity-schedule) sets the steps and strides")
    if args.steps is not None and (path is not None or args.to is not None):
        raise ConfigError(f"--steps: {'the plan file (--footsteps)' if path is not None else 'the target (--to)'} "
                          f"sets the number of steps")
    if args.speed is not None and (path is not None or args.step is not None):
        raise ConfigError(f"--speed: {'the plan file (--footsteps)' if path is not None else '--step'} sets the strides")
    return src


def _run_folder(args, kind: str):
    """The command's RunFolder (jismpc.app.runs), its target checked before any work."""
    from jismpc.app.runs import RunFolder, fresh_name

    return RunFolder(args.out or fresh_name(kind), overwrite=args.overwrite)


class Progress:
    """A one-line progress bar on stderr, only on a terminal."""

    def __init__(self, enabled: bool, label: str):
        self.enabled = enabled and sys.stderr.isatty()
        self.label, self._last = label, -1.0
        self._t0 = time.perf_counter()

    def __call__(self, done: float, total: float) -> None:
        if not self.enabled or done - self._last < 0.05 * total / 20 and done < total:
            return
        self._last = done
        frac = min(1.0, done / total) if total > 0 else 1.0
        bar = "#" * int(30 * frac)
        wall = time.perf_counter() - self._t0
        sys.stderr.write(f"\r{self.label} [{bar:<30s}] {done:5.2f}/{total:.2f} s sim, {wall:5.1f} s wall")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def cmd_walk(args) -> int:
    from jismpc.app.plots import write_walk_plots
    from jismpc.app.run import WalkConfig, outcome, walk
    from jismpc.app.swings import describe

    mpc = {name: getattr(args, name) for name in ("qp_solver", "zmp_height") if getattr(args, name) is not None}
    if "zmp_height" in mpc and args.controller != "jis":
        raise ConfigError("--zmp-height: JIS-MPC's option; the IS-MPC baseline's LIP has a constant height")
    if "qp_solver" in mpc and args.controller != "jis":
        raise ConfigError("--qp-solver: JIS-MPC's option; the IS-MPC baseline solves its QPs with OSQP")
    if args.track != "feasibility" and args.controller != "jis":
        raise ConfigError("--track: JIS-MPC's option; the IS-MPC baseline tracks the ZMP box's center")
    if args.deadline_ms and args.controller != "jis":
        raise ConfigError("--deadline-ms: JIS-MPC's option; the IS-MPC baseline has no deadline")
    config = WalkConfig(robot=args.robot, gait=args.gait, gait_overrides=_gait_overrides(args),
                        controller=args.controller, joint_limits=not args.no_joint_limits, track=args.track,
                        push=args.push, mpc_overrides=mpc, simulator=args.sim, gait_tuning=not args.no_gait_tuning,
                        footsteps=_footsteps(args),  # a footstep list checked against the robot here, before any file
                        deadline_ms=args.deadline_ms, velocity_schedule=args.velocity_schedule)
    with _run_folder(args, "walk") as folder:
        bar = Progress(not args.quiet, f"{config.robot} {config.gait}")
        with _live_view(args.view, config.robot) as view:
            result = walk(config, out_dir=folder.work, progress=bar, on_step=view)
        bar.close()
        write_walk_plots(folder.work, result.log, result.summary)
        if not args.no_replay:
            from jismpc.app.render import write_snapshots
            from jismpc.app.replay import write_replay

            write_replay(folder.work)
            write_snapshots(folder.work)
    out = folder.target
    s = result.summary
    print(f"{outcome(s)}: {s['steps_completed']}/{s['steps_planned']} steps, "
          f"{s['sim_time_s']:.2f} s simulated, QP failures {s['qp_failures']}, "
          f"iteration {s['iter_ms']['median']:.1f} ms median ({s['over_budget_steps']} over 8 ms), max ZMP violation {1e3 * s['max_zmp_violation_m']:.1f} mm")
    if swings := describe(s["swings"]):
        print(swings)
    print(_describe_posture(s["posture"]))
    e = s["final_base_pose_error"]
    print(f"final base pose: {100 * e['position_m']:.1f} cm and {e['yaw_rad']:+.3f} rad from where the plan leaves it "
          f"({s['footsteps']['text']})")
    if tuning := s["gait_tuning"]:
        settings = ", ".join(f"{k} {v}" for part in ("gait", "mpc") for k, v in tuning[part].items())
        print(f"gait tuning of {s['robot']}'s {config.gait} (docs/limitations.md; --no-gait-tuning drops it): {settings}")
    if failure := s["first_qp_failure"]:
        print(_describe_failure(failure))
    print(f"results in {out}/ (summary.json, log.csv, *.png{', replay.html' if not args.no_replay else ''})")
    return walk_exit_status(s)


LIVE_VIEW_EVERY = 5  # control steps between two poses handed to the live view (a thread sends them: a 2-step G1
# walk in DART took 7.3-8.3 s of wall time with it, 7.9-8.1 s without)


def _live_view(enabled: bool, robot: str):
    """`jismpc walk --view`'s meshcat viewer (a context manager, called with (t, q) each step), else a no-op."""
    if not enabled:
        return contextlib.nullcontext()
    from jismpc.app.viewer import LiveView

    return LiveView(robot, every=LIVE_VIEW_EVERY)


def walk_exit_status(summary: dict) -> int:
    """0 for a walk that took every planned step (``outcome`` "walked") with no failed QP, else 1."""
    from jismpc.app.run import outcome

    return EXIT_OK if outcome(summary) == "walked" and summary["qp_failures"] == 0 else EXIT_FAILED


def _describe_posture(p: dict) -> str:
    torso, z = p["torso_error_rad"], p["com_height_m"]
    return (f"posture: torso error {torso['rms']:.2f} rad RMS (max {torso['max']:.2f}), pelvis tilt up to "
            f"{p['pelvis_tilt_max_rad']:.2f} rad, CoM height {z['min']:.3f}-{z['max']:.3f} m (target {z['target']:.3f})")


def _describe_failure(failure: dict) -> str:
    line = f"first QP failure at {failure['t_s']:.2f} s ({failure['status']})"
    if failure["conflict"]:
        line += f": {failure['conflict']['text']}"
    if failure["qp_file"]:
        line += f"; the QP is in {failure['qp_file']}"
    return line


def cmd_plan(args) -> int:
    from jismpc.app.run import WalkConfig, make_plan
    from jismpc.model.robot import Robot

    config = WalkConfig(robot=args.robot, gait=args.gait, gait_overrides=_gait_overrides(args),
                        gait_tuning=not args.no_gait_tuning, footsteps=_footsteps(args))
    plan = make_plan(Robot(config.robot), config.gait_params(), config.footsteps)
    sys.stdout.write(plan.to_json())
    return EXIT_OK


def cmd_diagnose(args) -> int:
    from jismpc.app.run import FAILED_QP_FILE
    from jismpc.control.diagnosis import diagnose
    from jismpc.control.qp import QP

    path = args.path / FAILED_QP_FILE if args.path.is_dir() else args.path
    qp = QP.load(path)  # checked: shapes, finiteness, blocks
    sizes = ", ".join(f"{name} {b - a}" for name, (a, b) in zip(qp.row_names, qp.blocks))
    print(f"{path}: {qp.n} variables, {qp.A.shape[0]} constraint rows ({sizes})")
    print(diagnose(qp).describe())
    return EXIT_OK


def cmd_replay(args) -> int:
    from jismpc.app.render import write_snapshots
    from jismpc.app.replay import write_replay

    html, png = write_replay(args.run_dir), write_snapshots(args.run_dir)
    print(f"wrote {html} and {png}")
    return EXIT_OK


def cmd_push_campaign(args) -> int:
    from jismpc.app.campaign import CampaignConfig, describe_directions, run_campaign

    controllers = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
    config = CampaignConfig(robot=args.robot, controllers=controllers, directions=args.directions,
                            forces=tuple(args.forces), time_s=args.time, duration_s=args.duration,
                            speed=args.speed, mode=args.mode)
    with _run_folder(args, "campaign") as folder:
        result = run_campaign(config, folder.work, workers=args.workers, quiet=args.quiet, executor=args.executor,
                              scheduler=args.scheduler)
    print(describe_directions(result))
    print(f"results in {folder.target}/ (campaign.json, radial.png)")
    return EXIT_OK


def cmd_reach(args) -> int:
    from jismpc.app.run import gait_preset, write_json
    from jismpc.bounds import check_gait
    from jismpc.control.reach import EVENTS, HEIGHT_TOL, StanceProblem
    from jismpc.model.robot import Robot

    gait = gait_preset(args.robot, args.gait).replace(**_gait_overrides(args))
    check_gait(gait.speed, gait.step_duration, gait.single_support)
    robot = Robot(args.robot)
    target = gait.target_com_height(robot.com_height)
    heights = args.heights or [robot.com_height + 0.01 * i for i in range(-12, 3)]
    if min(abs(z - target) for z in heights) >= HEIGHT_TOL:  # the exit status answers for the gait's own height
        heights = sorted([*heights, target])
    problem = StanceProblem(robot, pelvis_yaw=args.pelvis_yaw, arm_range=args.arm_range, heel_toe=args.heel_toe)
    folder = _run_folder(args, "reach") if args.out else contextlib.nullcontext()  # its target checked now
    with folder:
        rows = _reach_rows(args, robot, gait, heights, target, problem)
        if args.out:
            write_json(folder.work / "reach.json", {
                "robot": robot.name, "gait": args.gait, "step_length_m": gait.step_length,
                "step_duration_s": gait.step_duration, "single_support_s": gait.single_support,
                "pelvis_yaw_rad": args.pelvis_yaw, "arm_range_rad": args.arm_range, "heel_toe_rad": args.heel_toe,
                "target_com_height_m": target, "rows": rows})
    if args.out:
        print(f"results in {folder.target}/reach.json")
    target_row = min(rows, key=lambda r: abs(r["com_height_m"] - target))
    return EXIT_OK if all(target_row[e]["reachable"] for e in EVENTS) else EXIT_FAILED


def _reach_rows(args, robot, gait, heights, target, problem) -> list[dict]:
    from jismpc.control.reach import HEADER, describe_row, describe_summary, stride_reach

    soles = f"on toe and heel (<= {args.heel_toe} rad)" if args.heel_toe else "flat"
    print(f"{robot.name}: soles {soles} {gait.step_length:.3f} m apart, torso upright, pelvis yaw <= {args.pelvis_yaw} rad, "
          f"arms within {args.arm_range} rad; CoM where the LIP's periodic gait puts it")
    print(HEADER, flush=True)
    rows = []
    for z in heights:  # a row at a time (a few seconds each)
        rows += stride_reach(robot, gait.step_length, gait.step_duration, gait.single_support, [z], problem)
        print(describe_row(rows[-1], target), flush=True)
    print(describe_summary(rows))
    return rows


def cmd_experiment(args) -> int:
    from jismpc.app.experiments import run_experiment

    if args.name == "push-campaign" and args.sim != "dart":  # before the run folder: bad input writes nothing
        raise ConfigError("--sim: the push campaign needs DART (the ideal loop applies no forces)")
    with _run_folder(args, f"experiment-{args.name}") as folder:
        run_experiment(args.name, folder.work, workers=args.workers, quiet=args.quiet, robot=args.robot,
                       executor=args.executor, scheduler=args.scheduler, simulator=args.sim)
    print(f"results in {folder.target}/ ({args.name}.json, {args.name}.png)")
    return EXIT_OK


def cmd_sweep(args) -> int:
    from jismpc.app.sweep import SweepConfig, run_sweep

    config = SweepConfig(robot=args.robot, controller=args.controller, speeds=args.speeds,
                         step_durations=args.step_durations, single_support_fractions=args.single_support_fractions,
                         max_stride=args.max_stride, steps=args.steps, simulator=args.sim, mpc=args.mpc)
    command = " ".join(["jismpc", *(sys.argv[1:] if args.argv is None else args.argv)])
    with _run_folder(args, "sweep") as folder:
        region = run_sweep(config, folder.work, workers=args.workers, quiet=args.quiet, executor=args.executor,
                           scheduler=args.scheduler, command=command)
    out = folder.target
    print(f"{region['walked']} of {region['gaits_run']} gaits walked "
          f"({len(region['gaits']) - region['gaits_run']} skipped: stride > {config.max_stride:g} m)")
    print(f"results in {out}/ (region.json, region.png, gaits/)")
    return EXIT_OK


def _one_line(message: str) -> str:
    """``message`` with its line breaks and other control characters escaped (an argument can hold them)."""
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in message)


def _interrupt(signum, frame):
    raise KeyboardInterrupt


@contextlib.contextmanager
def _library_output_to_stderr():
    """What a C library prints (OSQP's "ERROR in validate_data", DART's warnings) goes to stderr: file
    descriptor 1 points at stderr while the command runs, and Python's stdout at a copy of the real one.
    Only for a process whose stdout is fd 1 (not under a test's capture)."""
    try:
        real = sys.stdout is sys.__stdout__ and sys.stdout.fileno() == 1
    except (AttributeError, OSError, ValueError):
        real = False
    if not real:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    original, sys.stdout = sys.stdout, open(os.dup(saved), "w", buffering=1, encoding=sys.stdout.encoding,
                                            errors=sys.stdout.errors, closefd=True)
    try:
        yield
    finally:
        try:
            sys.stdout.flush()
        except BrokenPipeError:
            pass
        finally:
            with contextlib.suppress(OSError):
                sys.stdout.close()
            sys.stdout = original
            os.dup2(saved, 1)
            os.close(saved)


def main(argv: list[str] | None = None) -> int:
    """Run one command; its exit status (module docstring). SIGTERM ends it as SIGINT does: exit 130, the run
    folder left as <name>.incomplete (jismpc.app.runs)."""
    handlers = {}
    if threading.current_thread() is threading.main_thread():  # also when started with SIGINT ignored (`cmd &`)
        handlers = {sig: signal.signal(sig, _interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        with _library_output_to_stderr():
            return _main(argv)
    finally:  # a caller's own handlers back (main() called from Python)
        for sig, handler in handlers.items():
            signal.signal(sig, handler)


def _main(argv: list[str] | None) -> int:
    try:
        args = build_parser().parse_args(argv)
        args.argv = argv
        command = {"walk": cmd_walk, "plan": cmd_plan, "replay": cmd_replay, "diagnose": cmd_diagnose, "push-campaign": cmd_push_campaign,
                   "experiment": cmd_experiment, "reach": cmd_reach, "sweep": cmd_sweep}[args.command]
        return command(args)
    except ConfigError as exc:
        print(f"jismpc: error: {_one_line(str(exc))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except JisMpcError as exc:
        print(f"jismpc: {_one_line(str(exc))}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("jismpc: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader left (`jismpc walk | head -1`): the run and its files are done
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit's flush
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
