"""The walking region: a grid of gaits (speed x step duration x single-support fraction), each walked once.

Every gait of the grid is ``jismpc walk --gait standard --speed V --step-duration T --single-support f*T
--steps N`` (the same robot, controller and weights), run in parallel on the campaign executor
(:func:`jismpc.app.campaign.run_jobs`, the workers of :func:`jismpc.app.experiments.run_walk`); gaits whose
stride V*T exceeds ``max_stride`` are skipped. ``run_sweep`` writes::

    out_dir/region.json  one record per gait (walked, where it fell, QP failures, the swing feet's worst
                         errors against their plan, iteration times), the grid and the command
    out_dir/region.png   one heat map per single-support fraction: speed x step duration, walked /
                         fell at step k / not walked / skipped
    out_dir/gaits/<label>/  each gait's own run folder (summary.json, log.csv, plots)

A gait *walked* when ``jismpc walk`` would exit 0 on it with every planned step taken: no fall, no
QP failure, steps_completed == steps_planned.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from jismpc import bounds
from jismpc.app.campaign import Progress, run_jobs
from jismpc.app.experiments import WalkJob, run_walk
from jismpc.app.run import CONTROLLERS, SIMULATORS, WalkConfig, write_json
from jismpc.errors import ConfigError
from jismpc.model.presets import canonical, preset_of, preset_record, robot_name
from jismpc.model.robot import RobotPreset

SWEEP_GAIT = "standard"  # the preset whose timing the grid overrides (its other settings stay)
STATUSES = ("walked", "fell", "not walked", "skipped")  # "not walked": standing, with QP failures or steps missing


@dataclass(frozen=True)
class SweepConfig:
    """The grid and how each of its gaits is walked."""

    robot: str | RobotPreset = "g1"
    controller: str = "jis"
    speeds: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
    step_durations: tuple[float, ...] = (0.5, 0.6, 0.8, 1.0)
    single_support_fractions: tuple[float, ...] = (0.6, 0.7, 0.8)
    max_stride: float = 0.4
    steps: int = 8
    simulator: str = "dart"
    mpc: dict = field(
        default_factory=dict
    )  # the controller's params overrides for every gait (MPCParams / ISMPCParams)

    def __post_init__(self):
        object.__setattr__(
            self, "robot", canonical(self.robot)
        )  # a name, or a custom RobotPreset (jismpc.model.presets)
        if self.controller not in CONTROLLERS:
            raise ConfigError(f"controller: unknown {self.controller!r}; valid: {list(CONTROLLERS)}")
        if self.simulator not in SIMULATORS:
            raise ConfigError(f"simulator: unknown {self.simulator!r}; valid: {list(SIMULATORS)}")
        if not isinstance(self.mpc, dict):
            raise ConfigError(f"mpc: expected a dict of the controller's params, got {self.mpc!r}")
        for name, bound in (
            ("speeds", bounds.SPEED),
            ("step_durations", bounds.STEP_DURATION),
            ("single_support_fractions", bounds.FRACTION),
        ):
            values = getattr(self, name)
            if not isinstance(values, tuple) or not values:
                raise ConfigError(f"{name}: expected a non-empty tuple of numbers, got {values!r}")
            for v in values:
                bound.check(name, v)
            if len(set(values)) != len(values):
                raise ConfigError(f"{name}: repeated values in {values!r}")
        size = len(self.speeds) * len(self.step_durations) * len(self.single_support_fractions)
        if size > bounds.SWEEP_GAITS:
            raise ConfigError(f"grid: {size} gaits, at most {bounds.SWEEP_GAITS} allowed")
        bounds.STRIDE.check("max_stride", self.max_stride)
        bounds.STEPS.check("steps", self.steps)
        for T in self.step_durations:
            for f in self.single_support_fractions:
                try:
                    bounds.check_gait(0.0, T, f * T)
                except ConfigError as exc:
                    raise ConfigError(f"grid: step duration {T:g} s x fraction {f:g}: {exc}") from None
        labels = [g["label"] for g in self.gaits()]
        if len(set(labels)) != len(labels):
            raise ConfigError("grid: values closer than 6 significant digits name the same gait; space them out")
        if not any(not _skipped(v * T, self.max_stride) for v in self.speeds for T in self.step_durations):
            raise ConfigError(f"grid: every gait's stride exceeds max_stride = {self.max_stride:g} m; nothing to walk")

    def gaits(self) -> list[dict]:
        """Every gait of the grid (fractions, then step durations, then speeds), with ``skipped``."""
        return [
            dict(
                label=f"v{v:g}-T{T:g}-ss{f:g}",
                speed=v,
                step_duration=T,
                single_support=round(f * T, 12),
                fraction=f,
                stride=round(v * T, 12),
                skipped=_skipped(v * T, self.max_stride),
            )
            for f in self.single_support_fractions
            for T in self.step_durations
            for v in self.speeds
        ]

    def walk_config(self, gait: dict) -> WalkConfig:
        overrides = dict(
            speed=gait["speed"],
            step_duration=gait["step_duration"],
            single_support=gait["single_support"],
            steps=self.steps,
        )
        return WalkConfig(
            robot=self.robot,
            gait=SWEEP_GAIT,
            gait_overrides=overrides,
            controller=self.controller,
            simulator=self.simulator,
            mpc_overrides=dict(self.mpc),
        )


def _skipped(stride: float, max_stride: float) -> bool:
    return stride > max_stride + 1e-9


def run_sweep(
    config: SweepConfig,
    out_dir: Path,
    workers: int | None = None,
    quiet: bool = False,
    executor: str = "process",
    scheduler: str | None = None,
    command: str | None = None,
) -> dict:
    """Walk every gait of ``config`` not skipped; write region.json and region.png into ``out_dir``."""
    if not isinstance(config, SweepConfig):
        raise ConfigError(f"config: expected a SweepConfig, got {type(config).__name__}")
    out_dir = Path(out_dir)
    gaits = config.gaits()
    jobs = [
        WalkJob(g["label"], config.walk_config(g), None, str(out_dir / "gaits" / g["label"]))
        for g in gaits
        if not g["skipped"]
    ]  # WalkConfig validates every gait before anything runs
    records = {g["label"]: _record(g, None) for g in gaits}
    progress = Progress(f"sweep {config.robot} {config.controller}", len(jobs), quiet)

    def on_result(job: WalkJob, result: dict) -> list:
        gait = next(g for g in gaits if g["label"] == job.label)
        record = records[job.label] = _record(gait, result)
        progress.tick(
            f"{job.label}: {record['status']}"
            + (
                f" at step {record['fell_at_step']}"
                if record["fell"]
                else f" {record['steps_completed']}/{record['steps_planned']} steps"
            )
        )
        return []

    t0 = time.perf_counter()

    def table(interrupted: bool) -> dict:
        return dict(
            robot=robot_name(config.robot),
            controller=config.controller,
            simulator=config.simulator,
            robot_preset=preset_record(preset_of(config.robot)),
            grid=asdict(config) | dict(robot=robot_name(config.robot), gait_preset=SWEEP_GAIT),
            command=command,
            walked=sum(r["walked"] for r in records.values()),
            gaits_run=len(jobs),
            wall_time_s=time.perf_counter() - t0,
            interrupted=interrupted,
            gaits=[records[g["label"]] for g in gaits],
        )

    (out_dir / "gaits").mkdir(parents=True, exist_ok=True)
    try:
        run_jobs(run_walk, jobs, on_result, executor=executor, workers=workers, scheduler=scheduler)
    except KeyboardInterrupt:  # the gaits walked so far (the others: status "interrupted"), then pass it on
        for g in gaits:
            if not g["skipped"] and records[g["label"]]["status"] == "skipped":
                records[g["label"]]["status"] = "interrupted"
        write_json(out_dir / "region.json", table(interrupted=True))
        raise
    region = table(interrupted=False)
    write_json(out_dir / "region.json", region)
    plot_region(region, out_dir / "region.png")
    return region


def _record(gait: dict, result: dict | None) -> dict:
    """One gait's line of region.json from run_walk's result (None: skipped)."""
    keys = ("label", "speed", "step_duration", "single_support", "fraction", "stride")
    record = {k: gait[k] for k in keys} | dict(
        status="skipped",
        walked=False,
        fell=False,
        steps_completed=None,
        steps_planned=None,
        fell_at_step=None,
        qp_failures=None,
        swings=None,
        iter_ms=None,
        max_zmp_violation_m=None,
        run_dir=None,
        error=None,
    )
    if result is None:
        return record
    record["run_dir"] = f"gaits/{gait['label']}"
    s = result["summary"]
    if s is None:  # the controller or the simulator raised: a fall, with its message
        return record | dict(status="fell", fell=True, error=result["row"]["error"])
    walked = not s["fell"] and s["qp_failures"] == 0 and s["steps_completed"] == s["steps_planned"]
    record.update(
        walked=walked,
        fell=s["fell"],
        steps_completed=s["steps_completed"],
        steps_planned=s["steps_planned"],
        qp_failures=s["qp_failures"],
        iter_ms=s["iter_ms"],
        max_zmp_violation_m=s["max_zmp_violation_m"],
        swings=worst_swing(s["swings"]),
        fell_at_step=s["steps_completed"] + 1 if s["fell"] else None,
        status="walked" if walked else "fell" if s["fell"] else "not walked",
    )
    return record


def worst_swing(swings: list[dict]) -> dict:
    """The worst of summary.json's ``swings`` over the steps: apex error (|apex - planned|), sole height at
    the planned touchdown, touchdown lateness, landing distance to the footprint (m, s; None unmeasured)."""

    def worst(values):
        values = [v for v in values if v is not None and math.isfinite(v)]
        return max(values) if values else None

    return dict(
        swings=len(swings),
        without_touchdown=sum(r["touchdown_s"] is None for r in swings),
        apex_error_m=worst(abs(r["apex_m"] - r["apex_planned_m"]) if r["apex_m"] is not None else None for r in swings),
        height_at_land_m=worst(r["height_at_land_m"] for r in swings),
        touchdown_delay_s=worst(r["touchdown_delay_s"] for r in swings),
        landing_error_m=worst(r["landing_error_m"] for r in swings),
    )


COLORS = {"walked": "#4caf50", "fell": "#e53935", "not walked": "#fb8c00", "skipped": "#d0d0d0"}


def plot_region(region: dict, path: Path) -> Path:
    """One panel per single-support fraction: speed (x) by step duration (y), one colored cell per gait."""
    return plot_regions([region], path)


def plot_regions(regions: list[dict], path: Path) -> Path:
    """:func:`plot_region` of each region (a robot and controller each, the same fractions), one row each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    grid = regions[0]["grid"]
    speeds, durations, fractions = grid["speeds"], grid["step_durations"], grid["single_support_fractions"]
    cmap = ListedColormap([COLORS[s] for s in STATUSES])
    fig, axes = plt.subplots(
        len(regions),
        len(fractions),
        figsize=(1.2 + 0.75 * len(speeds) * len(fractions), 0.6 + len(regions) * (1.0 + 0.55 * len(durations))),
        dpi=110,
        squeeze=False,
    )
    for row, region in zip(axes, regions):
        by_key = {(r["fraction"], r["step_duration"], r["speed"]): r for r in region["gaits"]}
        for ax, f in zip(row, fractions):
            cells = [[STATUSES.index(by_key[(f, T, v)]["status"]) for v in speeds] for T in durations]
            ax.imshow(cells, cmap=cmap, vmin=-0.5, vmax=len(STATUSES) - 0.5, origin="lower", aspect="auto")
            for i, T in enumerate(durations):
                for j, v in enumerate(speeds):
                    ax.text(j, i, _cell_text(by_key[(f, T, v)]), ha="center", va="center", fontsize=7)
            ax.set_xticks(range(len(speeds)), [f"{v:g}" for v in speeds], fontsize=8)
            ax.set_yticks(range(len(durations)), [f"{T:g}" for T in durations], fontsize=8)
            ax.set_xlabel("speed (m/s)", fontsize=8)
            ax.set_title(f"{_region_title(region)}, single support {f:g} T", fontsize=9)
        label = "step duration T (s)"
        if len(regions) > 1:
            label = f"{_region_title(region)}: {region['walked']} of {region['gaits_run']}\n{label}"
        row[0].set_ylabel(label, fontsize=8)
    if len(regions) == 1:
        g = regions[0]["grid"]
        fig.suptitle(
            f"{_region_title(regions[0])}: {regions[0]['walked']} of {regions[0]['gaits_run']} gaits walked "
            f"(stride <= {g['max_stride']:g} m, {g['steps']}-step plans)",
            fontsize=9,
        )
    fig.legend(handles=[Patch(color=COLORS[s], label=s) for s in STATUSES], loc="lower center", ncol=4, fontsize=8)
    fig.tight_layout(rect=(0, 0.08 / len(regions), 1, 1 - 0.05 / len(regions)))
    fig.savefig(path)
    plt.close(fig)
    return path


def _region_title(region: dict) -> str:
    sim = " (ideal loop)" if region["simulator"] == "ideal" else ""
    return f"{region['robot']}, {region['controller']}{sim}"


def _cell_text(record: dict) -> str:
    """The step the gait fell at, its steps taken (walked or not), or nothing (skipped)."""
    if record["status"] == "skipped":
        return ""
    if record["fell"]:
        return f"fell {record['fell_at_step']}" if record["fell_at_step"] is not None else "fell"
    text = f"{record['steps_completed']}/{record['steps_planned']}"
    return text if record["walked"] else f"{text}\nQP {record['qp_failures']}"
