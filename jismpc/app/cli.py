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
from pathlib import Path

# One BLAS thread: the QPs are small, and on a 2-core machine shared with the simulator two
# OpenBLAS threads made a 260x260 factorization 2x slower at the median and 300x at p95.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from jismpc.app.arguments import add_out, bounded, file_path, json_object, number, push, robot, step, target, values
from jismpc.app.commands import (  # noqa: F401  (walk_exit_status, Progress: re-exported)
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EXIT_OK,
    LIVE_VIEW_EVERY,
    Progress,
    cmd_diagnose,
    cmd_experiment,
    cmd_plan,
    cmd_push_campaign,
    cmd_reach,
    cmd_replay,
    cmd_sweep,
    cmd_walk,
    walk_exit_status,
)
from jismpc.control.zmp_height import ZMP_HEIGHTS
from jismpc.errors import ConfigError, JisMpcError

_ROBOT_HELP = (
    "humanoid: a preset ({}), a Python file defining a RobotPreset, or package.module:NAME "
    "(docs/your-robot.md; default %(default)s)"
)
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

    parser.add_argument(
        "--robot", type=robot, default="g1", metavar="ROBOT", help=_ROBOT_HELP.format(", ".join(sorted(ROBOTS)))
    )
    parser.add_argument(
        "--gait",
        choices=list(GAITS),
        default="standard",
        help="gait preset (docs/experiments.md): "
        + "; ".join(f"{name} {g.speed:g} m/s, {g.step_duration:g} s steps" for name, g in GAITS.items())
        + " (default %(default)s)",
    )
    parser.add_argument("--speed", type=bounded(bounds.SPEED), help="walking speed, m/s (default: the gait preset's)")
    parser.add_argument(
        "--step-duration",
        type=bounded(bounds.STEP_DURATION),
        help="s per step, single + double support (default: the gait preset's)",
    )
    parser.add_argument(
        "--single-support",
        type=bounded(bounds.SINGLE_SUPPORT),
        help="s of each step on one foot, less than --step-duration (default: the gait preset's)",
    )


def _footstep_flags(parser: argparse.ArgumentParser, with_file: bool) -> None:
    """--footsteps (walk), --step and --to: where the footprints come from (default: the gait's straight walk)."""
    group = parser.add_mutually_exclusive_group()
    if with_file:
        group.add_argument(
            "--footsteps",
            type=file_path,
            metavar="PLAN.json",
            help="walk a footstep plan file (docs/footsteps.md; `jismpc plan` writes one)",
        )
        group.add_argument(
            "--velocity-schedule",
            type=file_path,
            metavar="FILE",
            help="steer the walk with velocity commands: rows `time vx vy wz` (s, m/s, rad/s in the "
            "heading frame), piecewise constant, the first at 0, the last the stop 0 0 0 "
            "(docs/footsteps.md)",
        )
    group.add_argument(
        "--step",
        type=step,
        metavar="DX,DY,DYAW",
        help="--steps steps, each footprint DX, DY m from the previous in its heading frame, turned DYAW rad",
    )
    group.add_argument(
        "--to",
        type=target,
        metavar="X,Y,YAW",
        help="turn, walk (strides up to speed x step duration) and turn to the pose X, Y m, YAW rad (world)",
    )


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
    w.add_argument(
        "--com-height",
        type=bounded(bounds.COM_HEIGHT),
        help="desired CoM height, m (default: the gait preset's, from the robot's nominal one)",
    )
    w.add_argument(
        "--no-gait-tuning",
        action="store_true",
        help="the gait preset as the paper gives it, without the robot's tuning of it (a GaitTuning in "
        "jismpc.model.robot.ROBOTS; a tuned run prints what it applied)",
    )
    w.add_argument(
        "--controller",
        choices=CONTROLLERS,
        default="jis",
        help="jis: JIS-MPC (joint-level, the paper's); is: the IS-MPC baseline (LIP + inverse kinematics) "
        "(default %(default)s)",
    )
    w.add_argument("--no-joint-limits", action="store_true", help="drop the joint-limit constraints (16)")
    w.add_argument(
        "--track",
        choices=("feasibility", "zmp"),
        default="feasibility",
        help="JIS-MPC's cost: feasibility: keep the feasibility variable inside its region (the paper's); "
        "zmp: track the ZMP box's center (default %(default)s)",
    )
    w.add_argument(
        "--zmp-height",
        choices=ZMP_HEIGHTS,
        help="JIS-MPC's ZMP rows: the paper's constant CoM height, or with the CoM's vertical motion "
        "(default: the robot's gait preset, else constant)",
    )
    w.add_argument(
        "--qp-solver",
        choices=("daqp", "osqp", "proxqp", "piqp"),
        help="QP solver of JIS-MPC (default: daqp; proxqp, piqp: pip install jismpc[dense]; docs/solvers.md)",
    )
    w.add_argument(
        "--push",
        type=push,
        help="ANGLE_DEG,FORCE_N[,TIME_S[,DURATION_S]] (angle: where it comes from, 0 = front, "
        "counter-clockwise; default: no push)",
    )
    w.add_argument(
        "--deadline-ms",
        type=bounded(bounds.DEADLINE),
        default=0.0,
        help="JIS-MPC's deadline per iteration, emulating a real-time loop (a late solve gives way to the "
        "previous plan, docs/solvers.md); default 0: none, the simulator waits, so the outcome does not "
        "depend on the machine's load. summary.json counts the iterations over 8 ms either way",
    )
    w.add_argument(
        "--sim",
        choices=SIMULATORS,
        default="dart",
        help="dart: the DART physics simulator; ideal: no simulator, the robot moves exactly as "
        "commanded (tells the controller's limits from DART's) (default %(default)s)",
    )
    add_out(w, "walk")
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    w.add_argument("--no-replay", action="store_true", help="skip replay.html and snapshots.png")
    w.add_argument(
        "--view",
        action="store_true",
        help="watch the walk live in a browser: prints meshcat's local URL once, then shows the robot "
        f"every {LIVE_VIEW_EVERY} control steps (needs pip install meshcat; default: off)",
    )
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
    c.add_argument(
        "--robot", type=robot, default="g1", metavar="ROBOT", help=_ROBOT_HELP.format(", ".join(sorted(ROBOTS)))
    )
    c.add_argument(
        "--controllers",
        default="jis,is",
        help="comma-separated controllers to push, from jis (JIS-MPC) and is (IS-MPC) (default %(default)s)",
    )
    c.add_argument(
        "--directions",
        type=bounded(bounds.DIRECTIONS),
        default=12,
        help="number of push directions, equally spaced from 0 deg = from the front, counter-clockwise "
        "(90 deg: from the left) (default %(default)s: every 30 deg)",
    )
    c.add_argument(
        "--forces",
        type=values(bounds.CAMPAIGN_FORCE),
        default="30:180:10",
        help="push forces to try, N, LO:HI:STEP or A,B,C (default %(default)s)",
    )
    c.add_argument(
        "--time",
        type=bounded(bounds.PUSH_TIME),
        default=3.0,
        help="s after the plan's start the push begins (default %(default)s)",
    )
    c.add_argument(
        "--duration", type=bounded(bounds.PUSH_DURATION), default=0.1, help="s the push lasts (default %(default)s)"
    )
    c.add_argument(
        "--speed",
        type=bounded(bounds.SPEED),
        default=0.2,
        help="walking speed of the push gait (the standard gait's timing), m/s (default %(default)s)",
    )
    c.add_argument("--workers", type=bounded(bounds.WORKERS), default=None, help=_WORKERS_HELP)
    c.add_argument(
        "--mode",
        choices=("bisect", "grid"),
        default="bisect",
        help="bisect: binary search per direction (survival is nearly monotone in force); grid: every "
        "force (default %(default)s)",
    )
    add_out(c, "campaign")
    c.add_argument("--quiet", action="store_true", help=_QUIET_HELP)
    k = sub.add_parser("reach", help="can the legs span the gait's double support? (whole-body inverse kinematics)")
    _robot_and_gait(k)
    k.add_argument(
        "--heights", type=values(bounds.COM_HEIGHT), help="CoM heights LO:HI:STEP in m (default: nominal -12..+2 cm)"
    )
    k.add_argument(
        "--pelvis-yaw",
        type=number(float, 0.0),
        default=0.0,
        help="rad the pelvis may turn, the waist turning the torso back (default 0)",
    )
    k.add_argument(
        "--arm-range",
        type=number(float, 0.0),
        default=0.0,
        help="rad each arm joint may leave the standing posture (default 0)",
    )
    k.add_argument(
        "--heel-toe",
        type=number(float, 0.0),
        default=0.0,
        help="rad the rear sole may turn on its toe and the front one on its heel (default 0: flat)",
    )
    add_out(k, None)
    e = sub.add_parser("experiment", help="reproduce an experiment of the paper's Sect. VII")
    e.add_argument(
        "name",
        choices=("gaits", "joint-limits", "tracking", "push-campaign"),
        help="which experiment (docs/experiments.md)",
    )
    e.add_argument(
        "--robot", type=robot, default="g1", metavar="ROBOT", help=_ROBOT_HELP.format(", ".join(sorted(ROBOTS)))
    )
    e.add_argument("--workers", type=bounded(bounds.WORKERS), default=None, help=_WORKERS_HELP)
    e.add_argument(
        "--sim",
        choices=SIMULATORS,
        default="dart",
        help="ideal: the runs without a simulator (jismpc walk --sim ideal); not for push-campaign "
        "(default %(default)s)",
    )
    add_out(e, "experiment-<name>")
    e.add_argument("--quiet", action="store_true", help=_QUIET_HELP)
    s = sub.add_parser("sweep", help="the walking region: walk a grid of gaits, write region.json and region.png")
    s.add_argument(
        "--robot", type=robot, default="g1", metavar="ROBOT", help=_ROBOT_HELP.format(", ".join(sorted(ROBOTS)))
    )
    s.add_argument(
        "--controller",
        choices=CONTROLLERS,
        default="jis",
        help="jis: JIS-MPC; is: the IS-MPC baseline (default %(default)s)",
    )
    s.add_argument(
        "--speeds",
        type=values(bounds.SPEED),
        default="0:0.6:0.1",
        help="m/s, LO:HI:STEP or A,B,C (default %(default)s)",
    )
    s.add_argument(
        "--step-durations",
        type=values(bounds.STEP_DURATION),
        default="0.5,0.6,0.8,1.0",
        help="s, LO:HI:STEP or A,B,C (default %(default)s)",
    )
    s.add_argument(
        "--single-support-fractions",
        type=values(bounds.FRACTION),
        default="0.6,0.7,0.8",
        help="single support as a fraction of the step duration, in (0, 1) (default %(default)s)",
    )
    s.add_argument(
        "--max-stride",
        type=bounded(bounds.STRIDE),
        default=0.4,
        help="m: gaits whose stride speed x step duration exceeds it are skipped (default %(default)s)",
    )
    s.add_argument(
        "--steps", type=bounded(bounds.STEPS), default=8, help="steps of each gait's plan (default %(default)s)"
    )
    s.add_argument(
        "--sim",
        choices=SIMULATORS,
        default="dart",
        help="dart: the DART simulator; ideal: no simulator, the robot moves exactly as commanded "
        "(default %(default)s)",
    )
    s.add_argument(
        "--mpc",
        type=json_object,
        default={},
        help="the controller's parameters for every gait, a JSON object of MPCParams (or, with --controller "
        'is, ISMPCParams) fields, e.g. \'{"prediction": "paper"}\' (default: the robot preset\'s)',
    )
    s.add_argument("--workers", type=bounded(bounds.WORKERS), default=None, help="parallel walks (default: the cores)")
    add_out(s, "sweep")
    s.add_argument("--quiet", action="store_true", help=_QUIET_HELP)
    for sp in (c, e, s):
        sp.add_argument(
            "--executor",
            choices=("process", "dask"),
            default="process",
            help="process: a local process pool; dask: run the jobs on a Dask cluster (pip install "
            "'dask[distributed]') (default %(default)s)",
        )
        sp.add_argument("--scheduler", help="Dask scheduler address (default: a local cluster)")
    return p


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
    original, sys.stdout = (
        sys.stdout,
        open(os.dup(saved), "w", buffering=1, encoding=sys.stdout.encoding, errors=sys.stdout.errors, closefd=True),
    )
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
        command = {
            "walk": cmd_walk,
            "plan": cmd_plan,
            "replay": cmd_replay,
            "diagnose": cmd_diagnose,
            "push-campaign": cmd_push_campaign,
            "experiment": cmd_experiment,
            "reach": cmd_reach,
            "sweep": cmd_sweep,
        }[args.command]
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
