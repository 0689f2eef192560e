"""What each ``jismpc`` command does, once its arguments are parsed (:mod:`jismpc.app.cli` builds the parser and
maps the exit statuses): walk, plan, diagnose, replay, push-campaign, reach, experiment, sweep."""

from __future__ import annotations

import contextlib
import sys
import time

from jismpc.errors import ConfigError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def _gait_overrides(args) -> dict:
    names = {
        "speed": "speed",
        "step_duration": "step_duration",
        "single_support": "single_support",
        "steps": "steps",
        "com_height": "com_height",
    }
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
        raise ConfigError(
            f"--steps: {'the plan file (--footsteps)' if path is not None else 'the target (--to)'} "
            f"sets the number of steps"
        )
    if args.speed is not None and (path is not None or args.step is not None):
        raise ConfigError(
            f"--speed: {'the plan file (--footsteps)' if path is not None else '--step'} sets the strides"
        )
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
    config = WalkConfig(
        robot=args.robot,
        gait=args.gait,
        gait_overrides=_gait_overrides(args),
        controller=args.controller,
        joint_limits=not args.no_joint_limits,
        track=args.track,
        push=args.push,
        mpc_overrides=mpc,
        simulator=args.sim,
        gait_tuning=not args.no_gait_tuning,
        footsteps=_footsteps(args),  # a footstep list checked against the robot here, before any file
        deadline_ms=args.deadline_ms,
        velocity_schedule=args.velocity_schedule,
    )
    with _run_folder(args, "walk") as folder:
        bar = Progress(not args.quiet, f"{config.robot} {config.gait}")
        with _live_view(args.view, config.robot) as view:
            result = walk(config, out_dir=folder.work, progress=bar, on_step=view)
        bar.close()
        write_walk_plots(folder.work, result.log, result.summary)
        if not args.no_replay:
            from jismpc.app.replay import write_replay
            from jismpc.app.snapshots import write_snapshots

            write_replay(folder.work)
            write_snapshots(folder.work)
    out = folder.target
    s = result.summary
    print(
        f"{outcome(s)}: {s['steps_completed']}/{s['steps_planned']} steps, "
        f"{s['sim_time_s']:.2f} s simulated, QP failures {s['qp_failures']}, "
        f"iteration {s['iter_ms']['median']:.1f} ms median ({s['over_budget_steps']} over 8 ms), max ZMP violation {1e3 * s['max_zmp_violation_m']:.1f} mm"
    )
    if swings := describe(s["swings"]):
        print(swings)
    print(_describe_posture(s["posture"]))
    e = s["final_base_pose_error"]
    print(
        f"final base pose: {100 * e['position_m']:.1f} cm and {e['yaw_rad']:+.3f} rad from where the plan leaves it "
        f"({s['footsteps']['text']})"
    )
    if tuning := s["gait_tuning"]:
        settings = ", ".join(f"{k} {v}" for part in ("gait", "mpc") for k, v in tuning[part].items())
        print(
            f"gait tuning of {s['robot']}'s {config.gait} (docs/limitations.md; --no-gait-tuning drops it): {settings}"
        )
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
    return (
        f"posture: torso error {torso['rms']:.2f} rad RMS (max {torso['max']:.2f}), pelvis tilt up to "
        f"{p['pelvis_tilt_max_rad']:.2f} rad, CoM height {z['min']:.3f}-{z['max']:.3f} m (target {z['target']:.3f})"
    )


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

    config = WalkConfig(
        robot=args.robot,
        gait=args.gait,
        gait_overrides=_gait_overrides(args),
        gait_tuning=not args.no_gait_tuning,
        footsteps=_footsteps(args),
    )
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
    from jismpc.app.replay import write_replay
    from jismpc.app.snapshots import write_snapshots

    html, png = write_replay(args.run_dir), write_snapshots(args.run_dir)
    print(f"wrote {html} and {png}")
    return EXIT_OK


def cmd_push_campaign(args) -> int:
    from jismpc.app.campaign import CampaignConfig, describe_directions, run_campaign

    controllers = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
    config = CampaignConfig(
        robot=args.robot,
        controllers=controllers,
        directions=args.directions,
        forces=tuple(args.forces),
        time_s=args.time,
        duration_s=args.duration,
        speed=args.speed,
        mode=args.mode,
    )
    with _run_folder(args, "campaign") as folder:
        result = run_campaign(
            config,
            folder.work,
            workers=args.workers,
            quiet=args.quiet,
            executor=args.executor,
            scheduler=args.scheduler,
        )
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
            write_json(
                folder.work / "reach.json",
                {
                    "robot": robot.name,
                    "gait": args.gait,
                    "step_length_m": gait.step_length,
                    "step_duration_s": gait.step_duration,
                    "single_support_s": gait.single_support,
                    "pelvis_yaw_rad": args.pelvis_yaw,
                    "arm_range_rad": args.arm_range,
                    "heel_toe_rad": args.heel_toe,
                    "target_com_height_m": target,
                    "rows": rows,
                },
            )
    if args.out:
        print(f"results in {folder.target}/reach.json")
    target_row = min(rows, key=lambda r: abs(r["com_height_m"] - target))
    return EXIT_OK if all(target_row[e]["reachable"] for e in EVENTS) else EXIT_FAILED


def _reach_rows(args, robot, gait, heights, target, problem) -> list[dict]:
    from jismpc.control.reach import HEADER, describe_row, describe_summary, stride_reach

    soles = f"on toe and heel (<= {args.heel_toe} rad)" if args.heel_toe else "flat"
    print(
        f"{robot.name}: soles {soles} {gait.step_length:.3f} m apart, torso upright, pelvis yaw <= {args.pelvis_yaw} rad, "
        f"arms within {args.arm_range} rad; CoM where the LIP's periodic gait puts it"
    )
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
        run_experiment(
            args.name,
            folder.work,
            workers=args.workers,
            quiet=args.quiet,
            robot=args.robot,
            executor=args.executor,
            scheduler=args.scheduler,
            simulator=args.sim,
        )
    print(f"results in {folder.target}/ ({args.name}.json, {args.name}.png)")
    return EXIT_OK


def cmd_sweep(args) -> int:
    from jismpc.app.sweep import SweepConfig, run_sweep

    config = SweepConfig(
        robot=args.robot,
        controller=args.controller,
        speeds=args.speeds,
        step_durations=args.step_durations,
        single_support_fractions=args.single_support_fractions,
        max_stride=args.max_stride,
        steps=args.steps,
        simulator=args.sim,
        mpc=args.mpc,
    )
    command = " ".join(["jismpc", *(sys.argv[1:] if args.argv is None else args.argv)])
    with _run_folder(args, "sweep") as folder:
        region = run_sweep(
            config,
            folder.work,
            workers=args.workers,
            quiet=args.quiet,
            executor=args.executor,
            scheduler=args.scheduler,
            command=command,
        )
    out = folder.target
    print(
        f"{region['walked']} of {region['gaits_run']} gaits walked "
        f"({len(region['gaits']) - region['gaits_run']} skipped: stride > {config.max_stride:g} m)"
    )
    print(f"results in {out}/ (region.json, region.png, gaits/)")
    return EXIT_OK
