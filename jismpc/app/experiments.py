"""The experiments of paper Sect. VII as named, parallel batches of walks, each with one table.

``run_experiment("tracking", Path("runs/tracking"), workers=2, quiet=False)`` walks every run
of the preset (each into ``out_dir/<name>/<label>/``: summary.json, log.csv, plots), then
writes ``out_dir/<name>.json`` (one row per run: outcome, QP failures, ZMP and joint-limit
violations, and the experiment's own number) and ``out_dir/<name>.png`` (that number's time
trace, one line per run). ``push-campaign`` runs :mod:`jismpc.app.campaign` with the paper's
settings instead (campaign.json, radial.png).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from jismpc.app.campaign import CampaignConfig, Progress, run_campaign, run_jobs
from jismpc.app.run import WalkConfig, outcome, walk, write_json
from jismpc.errors import ConfigError, JisMpcError
from jismpc.model.presets import canonical
from jismpc.model.robot import Robot, RobotPreset

# metric(robot, log) -> (numbers for the table row, (t, y, y label) to plot)
Trace = tuple[np.ndarray, np.ndarray, str]
Metric = Callable[[Robot, dict], tuple[dict, Trace]]


def arm_joints(robot: Robot) -> list[str]:
    """Actuated joints below the torso link (the arms): the joints whose motion is arm swing."""
    model = robot.model
    torso_joint = model.frames[robot.frame_id(robot.torso)].parentJoint
    names = []
    for j in range(2, model.njoints):
        parent = model.parents[j]
        while parent > 0 and parent != torso_joint:
            parent = model.parents[parent]
        if parent == torso_joint:
            names.append(model.names[j])
    return names


def arm_swing(robot: Robot, log: dict) -> tuple[dict, Trace]:
    """Sect. VII-A: arms swing from the angular-momentum term l_z alone; largest peak-to-peak arm angle."""
    t = np.asarray(log["t"], dtype=np.float64)
    swings = {n: np.asarray(log[f"q_{n}"], dtype=np.float64) for n in arm_joints(robot)}
    name = max(swings, key=lambda n: np.ptp(swings[n]))
    q = swings[name]
    return dict(arm_swing_rad=float(np.ptp(q)), arm_swing_joint=name), (t, q - q[0], f"{name} - initial (rad)")


def joint_margin(robot: Robot, log: dict) -> tuple[dict, Trace]:
    """Sect. VII-A long step: the joint closest to (or furthest beyond) its limit, margin in rad (< 0 beyond)."""
    t = np.asarray(log["t"], dtype=np.float64)
    q = np.array([log[f"q_{n}"] for n in robot.joint_names], dtype=np.float64)
    margin = np.minimum(q - robot.q_min[:, None], robot.q_max[:, None] - q)
    j = int(np.argmin(margin.min(axis=1)))
    name = robot.joint_names[j]
    return (
        dict(tightest_joint=name, tightest_margin_rad=float(margin[j].min())),
        (t, margin[j], "margin to the nearest joint limit (rad)"),
    )


def torso_pitch(robot: Robot, log: dict) -> np.ndarray:
    """World pitch of the torso link per log row, from the logged base pose and joint angles (rad).

    (run.py logs the joint angles read before each control step and the base pose after it:
    one 10 ms step apart.)"""
    model, data = robot.model, robot.model.createData()
    frame = robot.frame_id(robot.torso)
    joints = np.array([log[f"q_{n}"] for n in robot.joint_names], dtype=np.float64)
    pitch = np.empty(joints.shape[1])
    for k in range(joints.shape[1]):
        R = pin.rpy.rpyToMatrix(log["base_roll"][k], log["base_pitch"][k], log["base_yaw"][k])
        base = [log["base_x"][k], log["base_y"][k], log["base_z"][k], *pin.Quaternion(R).coeffs()]
        pin.framesForwardKinematics(model, data, np.concatenate([base, joints[:, k]]))
        pitch[k] = pin.rpy.matrixToRpy(data.oMf[frame].rotation)[1]
    return pitch


def torso_tilt(robot: Robot, log: dict) -> tuple[dict, Trace]:
    """Sect. VII-A short step: torso pitch relative to the standing posture (< 0 = tilted back), degrees."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q0)
    standing = pin.rpy.matrixToRpy(data.oMf[robot.frame_id(robot.torso)].rotation)[1]
    tilt = np.degrees(torso_pitch(robot, log) - standing)
    numbers = dict(
        torso_pitch_rms_deg=float(np.sqrt(np.mean(tilt**2))),
        torso_pitch_min_deg=float(tilt.min()),
        torso_pitch_max_deg=float(tilt.max()),
    )
    return numbers, (np.asarray(log["t"], dtype=np.float64), tilt, "torso pitch vs standing (deg, < 0 = back)")


METRICS: dict[str, Metric] = {"arm_swing": arm_swing, "joint_margin": joint_margin, "torso_tilt": torso_tilt}


@dataclass(frozen=True)
class Experiment:
    """Walks compared in one table; ``compare`` = (a, b): the table also gets b - a of the metric."""

    description: str
    runs: dict[str, WalkConfig]  # label -> walk (the robot is chosen at run time)
    metric: str
    compare: tuple[str, str] | None = None

    def __post_init__(self):
        if self.metric not in METRICS:
            raise ConfigError(f"metric: unknown {self.metric!r}; valid: {sorted(METRICS)}")
        if self.compare is not None and not set(self.compare) <= set(self.runs):
            raise ConfigError(f"compare: {self.compare} must name runs among {list(self.runs)}")


EXPERIMENTS: dict[str, Experiment] = {
    "gaits": Experiment(
        "standard, long-step and short-step gaits with JIS-MPC and IS-MPC (Sect. VII-A, Figs. 2-3)",
        {
            f"{gait}-{c}": WalkConfig(gait=gait, controller=c)
            for gait in ("standard", "long-step", "short-step")
            for c in ("jis", "is")
        },
        "arm_swing",
    ),
    "joint-limits": Experiment(
        "long-step gait with JIS-MPC, with and without the joint-limit constraints (16) (Sect. VII-A)",
        {
            "with-limits": WalkConfig(gait="long-step"),
            "without-limits": WalkConfig(gait="long-step", joint_limits=False),
        },
        "joint_margin",
        compare=("with-limits", "without-limits"),
    ),
    "tracking": Experiment(
        "short-step gait with JIS-MPC tracking the feasibility-region center or the ZMP-box center (Sect. VII-B)",
        {
            "feasibility": WalkConfig(gait="short-step", track="feasibility"),
            "zmp": WalkConfig(gait="short-step", track="zmp"),
        },
        "torso_tilt",
        compare=("feasibility", "zmp"),
    ),
}
NAMES = (*EXPERIMENTS, "push-campaign")
ROW_KEYS = (
    "robot",
    "controller",
    "joint_limits",
    "track",
    "fell",
    "steps_completed",
    "steps_planned",
    "sim_time_s",
    "qp_failures",
    "max_zmp_violation_m",
    "joint_limit_violation_rad",
    "iter_ms",
    "first_qp_failure",
)  # when and why the first QP failed (time, status, conflicting constraints)
_DESCRIPTIVE = ("label", "gait", "speed", "step_duration", "com_height", *ROW_KEYS, "error")


@dataclass(frozen=True)
class WalkJob:
    label: str
    config: WalkConfig
    metric: str | None  # a METRICS name; None: the row and the summary only (jismpc.app.sweep)
    run_dir: str


def run_walk(job: WalkJob) -> dict:
    """Worker side: walk, write the run folder, and return the table row, the metric trace and the summary."""
    from jismpc.app.plots import write_walk_plots

    try:
        result = walk(job.config, out_dir=job.run_dir)
    except JisMpcError as exc:
        return dict(
            row=dict(label=job.label, fell=True, error=f"{type(exc).__name__}: {exc}"), trace=None, summary=None
        )
    write_walk_plots(Path(job.run_dir), result.log, result.summary)
    s = result.summary
    numbers, trace = {}, None
    if job.metric is not None:
        numbers, (t, y, ylabel) = METRICS[job.metric](Robot(job.config.robot), result.log)
        trace = dict(t=t.tolist(), y=y.tolist(), ylabel=ylabel)
    gait = s["gait"]
    row = dict(
        label=job.label,
        gait=job.config.gait,
        speed=gait["speed"],
        step_duration=gait["step_duration"],
        com_height=gait["com_height"],
        **{k: s[k] for k in ROW_KEYS},
        **numbers,
        error=None,
    )
    return dict(row=row, trace=trace, summary=s)


def run_experiment(
    name: str,
    out_dir: Path,
    workers: int | None = None,
    quiet: bool = False,
    robot: str | RobotPreset = "g1",
    executor: str = "process",
    scheduler: str | None = None,
    simulator: str = "dart",
) -> dict:
    """Run experiment ``name`` (one of NAMES) on ``robot``, in DART or the ideal loop (``simulator``, see
    jismpc.sim.ideal); write its json and png into ``out_dir``."""
    if name not in NAMES:
        raise ConfigError(f"name: unknown experiment {name!r}; valid: {list(NAMES)}")
    robot = canonical(robot)  # a name, or a custom RobotPreset (jismpc.model.presets)
    if name == "push-campaign" and simulator != "dart":
        raise ConfigError("simulator: the push campaign needs DART (the ideal loop applies no forces)")
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"out_dir: {out_dir} exists and is not a folder")
    if name == "push-campaign":
        return run_campaign(
            CampaignConfig(robot=robot), out_dir, workers=workers, quiet=quiet, executor=executor, scheduler=scheduler
        )
    exp = EXPERIMENTS[name]
    # WalkConfig validates ``simulator`` (before anything is written)
    jobs = [
        WalkJob(
            label, dataclasses.replace(cfg, robot=robot, simulator=simulator), exp.metric, str(out_dir / name / label)
        )
        for label, cfg in exp.runs.items()
    ]
    progress = Progress(f"experiment {name}", len(jobs), quiet)
    results: dict[str, dict] = {}

    def on_result(job: WalkJob, result: dict) -> list:
        results[job.label] = result
        row = result["row"]
        progress.tick(
            f"{job.label}: {outcome(row)}"
            + (
                f" {row['steps_completed']}/{row['steps_planned']} steps"
                if row.get("error") is None
                else f" ({row['error']})"
            )
        )
        return []

    t0 = time.perf_counter()
    out_dir.mkdir(parents=True, exist_ok=True)
    try:
        run_jobs(run_walk, jobs, on_result, executor=executor, workers=workers, scheduler=scheduler)
    except KeyboardInterrupt:  # the rows of the runs done, then pass it on
        write_json(
            out_dir / f"{name}.json",
            dict(
                experiment=name,
                robot=str(robot),
                simulator=simulator,
                interrupted=True,
                rows=[results[label]["row"] for label in exp.runs if label in results],
            ),
        )
        raise
    rows = [results[label]["row"] for label in exp.runs]
    table = dict(
        experiment=name,
        description=exp.description,
        robot=str(robot),
        simulator=simulator,
        rows=rows,
        difference=_difference(exp, {r["label"]: r for r in rows}),
        wall_time_s=time.perf_counter() - t0,
    )
    write_json(out_dir / f"{name}.json", table)
    plot_traces(
        {label: results[label]["trace"] for label in exp.runs},
        {r["label"]: r for r in rows},
        out_dir / f"{name}.png",
        f"{robot}{' (ideal loop)' if simulator == 'ideal' else ''}: {exp.description}",
    )
    return table


def _difference(exp: Experiment, rows: dict[str, dict]) -> dict:
    """b - a of every numeric metric column, for the experiment's ``compare`` pair (empty without one)."""
    if exp.compare is None:
        return {}
    a, b = (rows[label] for label in exp.compare)
    keys = [k for k, v in a.items() if k not in _DESCRIPTIVE and isinstance(v, float) and isinstance(b.get(k), float)]
    return {"of": f"{exp.compare[1]} - {exp.compare[0]}", **{k: b[k] - a[k] for k in keys}}


def plot_traces(traces: dict[str, dict | None], rows: dict[str, dict], path: Path, title: str) -> Path:
    """One line per run of the experiment's metric over time; legend = label and outcome."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4.5), dpi=110)
    ylabel = ""
    for label, trace in traces.items():
        row = rows[label]
        result = outcome(row)
        if row.get("error") is None:
            result += f" {row['steps_completed']}/{row['steps_planned']}"
        if trace is None:
            ax.plot([], [], label=f"{label}: {result}")
            continue
        ax.plot(trace["t"], trace["y"], lw=1.2, label=f"{label}: {result}")
        ylabel = trace["ylabel"]
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
