"""The push campaign of paper Sect. VII-C and Fig. 4: the largest push survived per direction.

One run walks the push gait (the standard step timing at ``speed``) and pushes the torso from
direction ``angle_deg`` with ``force_n`` at ``time_s`` for ``duration_s``; it survived if the
robot has not fallen by the end of the run. A run simulates only as long as it must: its plan
has just enough steps to last ``after_push_s`` beyond the push start (the robot walks on for
about 3 s after a 1 s step plan, then stands for the final double support), see
:func:`campaign_steps`.

Survival is nearly monotone in force, so ``mode="bisect"`` binary-searches each (controller,
direction) over the force grid: at most ceil(log2(len(forces) + 1)) runs instead of
len(forces). Runs are independent jobs on a local process pool (spawned workers: a script
calling this must guard its entry point with ``if __name__ == "__main__":``) or on a Dask
cluster (``executor="dask"``, optional ``scheduler`` address; dask is imported only then)::

    result = run_campaign(CampaignConfig(robot="talos"), Path("runs/campaign"), workers=2, quiet=False)
    result["max_force_n"]["jis"]  # one value per direction, 0 if the smallest force already fails
    result["directions"]["jis"][0]  # {"angle_deg": 0.0, "comes_from": "front", "largest_survived_n": 80.0, ...}

``directions`` labels each direction's answer (:func:`direction_entry`); docs/outputs.md lists every key.
"""

from __future__ import annotations

import math
import numbers
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path

from jismpc import bounds
from jismpc.app import plots
from jismpc.app.jobs import (  # noqa: F401  (Progress, run_jobs, default_workers: re-exported)
    EXECUTORS,
    Progress,
    _check_executor,
    default_workers,
    job_pool,
    run_jobs,
)
from jismpc.app.run import CONTROLLERS, WalkConfig, walk, write_json
from jismpc.errors import ConfigError, JisMpcError
from jismpc.model.presets import canonical, preset_of, preset_record, robot_name
from jismpc.model.robot import RobotPreset
from jismpc.plan.footstep_plan import GAITS, GaitParams

MODES = ("bisect", "grid")
PUSH_GAIT = "standard"  # paper: "same step duration as the standard gait"
PAPER_FORCES = tuple(float(f) for f in range(30, 181, 10))


def _is_real(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


@dataclass(frozen=True)
class CampaignConfig:
    """Which pushes to try on which controllers; the defaults are the paper's (Sect. VII-C)."""

    robot: str | RobotPreset = "g1"
    controllers: tuple[str, ...] = CONTROLLERS
    directions: int = 12
    forces: tuple[float, ...] = PAPER_FORCES
    time_s: float = 3.0
    duration_s: float = 0.1
    speed: float = 0.2
    mode: str = "bisect"
    after_push_s: float = 4.0  # the plan lasts at least time_s + after_push_s

    def __post_init__(self):
        object.__setattr__(
            self, "robot", canonical(self.robot)
        )  # a name, or a custom RobotPreset (jismpc.model.presets)
        if not isinstance(self.controllers, tuple) or not self.controllers:
            raise ConfigError(
                f"controllers: expected a non-empty tuple from {list(CONTROLLERS)}, got {self.controllers!r}"
            )
        bad = [c for c in self.controllers if c not in CONTROLLERS]
        if bad or len(set(self.controllers)) != len(self.controllers):
            raise ConfigError(f"controllers: {list(self.controllers)} must be distinct names from {list(CONTROLLERS)}")
        if (
            isinstance(self.directions, bool)
            or not isinstance(self.directions, numbers.Integral)
            or self.directions < 1
        ):
            raise ConfigError(f"directions: expected an integer >= 1, got {self.directions!r}")
        if not isinstance(self.forces, tuple) or not self.forces or not all(_is_real(f) and f > 0 for f in self.forces):
            raise ConfigError(f"forces: expected a non-empty tuple of finite forces > 0 N, got {self.forces!r}")
        if any(b <= a for a, b in zip(self.forces, self.forces[1:])):
            raise ConfigError(f"forces: must be strictly increasing, got {self.forces!r}")
        for name, lo, strict in (
            ("time_s", 0.0, False),
            ("duration_s", 0.0, True),
            ("speed", 0.0, False),
            ("after_push_s", 0.0, True),
        ):
            value = getattr(self, name)
            if not _is_real(value) or value < lo or (strict and value == lo):
                raise ConfigError(f"{name}: expected a finite number {'>' if strict else '>='} {lo}, got {value!r}")
        if self.mode not in MODES:
            raise ConfigError(f"mode: unknown {self.mode!r}; valid: {list(MODES)}")
        if self.duration_s >= self.after_push_s:
            raise ConfigError(
                f"duration_s: the push ({self.duration_s} s) must end within after_push_s ({self.after_push_s} s)"
            )
        bounds.DIRECTIONS.check("directions", self.directions)
        bounds.SPEED.check("speed", self.speed)
        bounds.PUSH_DURATION.check("duration_s", self.duration_s)
        bounds.PUSH_TIME.check("time_s", self.time_s)
        for f in self.forces:
            bounds.CAMPAIGN_FORCE.check("forces", f)
        if len(self.forces) > bounds.GRID_POINTS:
            raise ConfigError(f"forces: {len(self.forces)} forces, at most {bounds.GRID_POINTS} allowed")
        bounds.STEPS.check("steps (the plan lasting time_s + after_push_s)", self.gait().steps)

    @property
    def directions_deg(self) -> list[float]:
        """Directions the pushes come from: 0 = front, counter-clockwise, equally spaced."""
        return [360.0 * i / self.directions for i in range(self.directions)]

    def gait(self) -> GaitParams:
        """The push gait: standard timing at ``speed``, with :func:`campaign_steps` steps."""
        base = GAITS[PUSH_GAIT].replace(speed=self.speed)
        return base.replace(steps=campaign_steps(base, self.time_s + self.after_push_s))


def campaign_steps(gait: GaitParams, min_duration_s: float) -> int:
    """Fewest steps whose plan lasts >= min_duration_s (plan.py: T_ids + (n-1) T + T_ss + T_fds)."""
    fixed = gait.initial_double_support + gait.single_support + gait.final_double_support
    return max(1, math.ceil((min_duration_s - fixed) / gait.step_duration - 1e-9) + 1)


@dataclass(frozen=True)
class PushJob:
    """One campaign run: a walk of ``steps`` steps with one push."""

    robot: str | RobotPreset
    controller: str
    angle_deg: float
    force_n: float
    time_s: float
    duration_s: float
    speed: float
    steps: int

    def walk_config(self) -> WalkConfig:
        from jismpc.sim.dart import Push

        return WalkConfig(
            robot=self.robot,
            gait=PUSH_GAIT,
            gait_overrides=dict(speed=self.speed, steps=self.steps),
            controller=self.controller,
            diagnose_failure=False,  # survival only: no time on why
            push=Push(self.angle_deg, self.force_n, time_s=self.time_s, duration_s=self.duration_s),
        )


def run_push(job: PushJob) -> dict:
    """Simulate one push; a controller or simulator error counts as a fall (message kept, numbers None)."""
    try:
        s = walk(job.walk_config()).summary
    except JisMpcError as exc:
        return dict(
            fell=True,
            error=f"{type(exc).__name__}: {exc}",
            sim_time_s=None,
            wall_time_s=None,
            steps_completed=None,
            steps_planned=job.steps,
            qp_failures=None,
            max_zmp_violation_m=None,
        )
    keys = (
        "fell",
        "sim_time_s",
        "wall_time_s",
        "steps_completed",
        "steps_planned",
        "qp_failures",
        "max_zmp_violation_m",
    )
    return {k: s[k] for k in keys} | dict(error=None)


@dataclass
class ForceSearch:
    """Largest survived force of an ascending grid for one (controller, direction).

    bisect keeps lo (a survived index, -1 = none) and hi (a failed index, len = none) and
    probes their midpoint; grid probes every force. Either way the answer is the largest
    survived force below the smallest failed one (0 N if there is none).
    """

    forces: tuple[float, ...]
    mode: str
    outcomes: dict[int, bool] = field(default_factory=dict)
    _issued: set[int] = field(default_factory=set, init=False, repr=False)

    def __post_init__(self):
        if self.mode not in MODES:
            raise ConfigError(f"mode: unknown {self.mode!r}; valid: {list(MODES)}")

    def next_indices(self) -> list[int]:
        """Force indices to run now (none while a bisection probe is still running)."""
        if self.mode == "grid":
            new = [i for i in range(len(self.forces)) if i not in self._issued]
        else:
            lo, hi = self._bracket()
            running = self._issued - set(self.outcomes)
            new = [(lo + hi) // 2] if hi - lo > 1 and not running else []
        self._issued.update(new)
        return new

    def report(self, index: int, survived: bool) -> None:
        self.outcomes[index] = bool(survived)

    @property
    def max_force(self) -> float:
        lo, _ = self._bracket()
        return float(self.forces[lo]) if lo >= 0 else 0.0

    @property
    def largest_survived(self) -> float | None:
        """:attr:`max_force`, None where no force below the smallest failed one survived."""
        lo, _ = self._bracket()
        return float(self.forces[lo]) if lo >= 0 else None

    @property
    def smallest_failed(self) -> float | None:
        """The smallest force tried that toppled the robot, None if none did."""
        _, hi = self._bracket()
        return float(self.forces[hi]) if hi < len(self.forces) else None

    @property
    def done(self) -> bool:
        """The search has its answer (bisect: the bracket closed; grid: every force run)."""
        if self.mode == "grid":
            return len(self.outcomes) == len(self.forces)
        lo, hi = self._bracket()
        return hi - lo <= 1

    def _bracket(self) -> tuple[int, int]:
        hi = min((i for i, ok in self.outcomes.items() if not ok), default=len(self.forces))
        lo = max((i for i, ok in self.outcomes.items() if ok and i < hi), default=-1)
        return lo, hi


SIDES = ("front", "front-left", "left", "rear-left", "rear", "rear-right", "right", "front-right")


def side(angle_deg: float) -> str:
    """Where a push from ``angle_deg`` comes from, the nearest of :data:`SIDES` (0 deg = front,
    counter-clockwise seen from above: 90 deg = left)."""
    return SIDES[round((angle_deg % 360.0) / 45.0) % 8]


def direction_entry(angle_deg: float, search: ForceSearch) -> dict:
    """One direction's answer, self-describing: the angle, the side, the largest survived force (None where
    the robot fell already at the smallest force tried) and the smallest that toppled it (None: none did)."""
    survived = search.largest_survived
    return dict(
        angle_deg=float(angle_deg),
        comes_from=side(angle_deg),
        largest_survived_n=survived,
        fell_at_smallest_force=survived is None and 0 in search.outcomes and not search.outcomes[0],
        smallest_failed_n=search.smallest_failed,
        survived_every_force=search.smallest_failed is None and search.done,
        runs=len(search.outcomes),
        searched=search.done,
    )


def describe_directions(result: dict) -> str:
    """The campaign's answer as a table, a row per direction, a column per controller: the largest force
    survived (N), "fell at F" where the smallest force F tried toppled the robot, ">= F" where it survived every
    force and "?" where the search did not finish."""

    def cell(e: dict) -> str:
        if not e["searched"]:
            return "?"
        if e["largest_survived_n"] is None:
            return f"fell at {e['smallest_failed_n']:g}"
        return f"{'>= ' if e['survived_every_force'] else ''}{e['largest_survived_n']:g}"

    controllers = list(result["directions"])
    names = {"jis": "JIS-MPC", "is": "IS-MPC"}
    columns = {c: [cell(e) for e in result["directions"][c]] for c in controllers}
    widths = {c: max(len(names.get(c, c)), *map(len, columns[c])) for c in controllers}
    lines = [
        "largest push survived (N) by the direction it comes from (0 deg = front, counter-clockwise):",
        f"{'angle':>9s}  {'from':<11s}" + "".join(f"  {names.get(c, c):>{widths[c]}s}" for c in controllers),
    ]
    for d, angle in enumerate(result["directions_deg"]):
        entry = result["directions"][controllers[0]][d]
        lines.append(
            f"{angle:>5g} deg  {entry['comes_from']:<11s}"
            + "".join(f"  {columns[c][d]:>{widths[c]}s}" for c in controllers)
        )
    return "\n".join(lines)


def max_runs(n_forces: int, mode: str) -> int:
    """Upper bound on the runs of one search: n (grid) or ceil(log2(n + 1)) (bisect)."""
    return n_forces if mode == "grid" else math.ceil(math.log2(n_forces + 1))


# --- parallel jobs -------------------------------------------------------------------


def run_campaign(
    config: CampaignConfig,
    out_dir: Path,
    workers: int | None = None,
    quiet: bool = False,
    executor: str = "process",
    scheduler: str | None = None,
    runner: Callable[[PushJob], dict] = run_push,
) -> dict:
    """Run the campaign, write ``campaign.json`` and ``radial.png`` into ``out_dir``, return the json."""
    if not isinstance(config, CampaignConfig):
        raise ConfigError(f"config: expected a CampaignConfig, got {type(config).__name__}")
    _check_executor(executor, workers, scheduler)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"out_dir: {out_dir} exists and is not a folder")
    steps = config.gait().steps
    searches = {
        (c, d): ForceSearch(config.forces, config.mode) for c in config.controllers for d in range(config.directions)
    }
    progress = Progress(
        f"push campaign ({config.mode})",
        len(searches) * max_runs(len(config.forces), config.mode),
        quiet,
        exact=config.mode == "grid",
    )
    runs: list[dict] = []

    def jobs_of(key: tuple[str, int]) -> list[tuple[tuple[str, int], int, PushJob]]:
        controller, d = key
        return [
            (
                key,
                i,
                PushJob(
                    config.robot,
                    controller,
                    config.directions_deg[d],
                    float(config.forces[i]),
                    config.time_s,
                    config.duration_s,
                    config.speed,
                    steps,
                ),
            )
            for i in searches[key].next_indices()
        ]

    def on_result(item, result: dict) -> list:
        key, i, job = item
        survived = not result["fell"]
        searches[key].report(i, survived)
        t_end = result["sim_time_s"]
        before = bool(result["fell"] and t_end is not None and t_end <= job.time_s + 1e-9)
        runs.append(
            asdict(job) | dict(robot=robot_name(job.robot)) | result | dict(survived=survived, fell_before_push=before)
        )
        progress.tick(
            f"{job.controller} from {job.angle_deg:g} deg, {job.force_n:g} N: {'survived' if survived else 'fell'}"
        )
        return jobs_of(key)

    t0 = time.perf_counter()

    def table(interrupted: bool) -> dict:
        return dict(
            directions_deg=config.directions_deg,
            forces_n=[float(f) for f in config.forces],
            max_force_n={c: [searches[(c, d)].max_force for d in range(config.directions)] for c in config.controllers},
            directions={
                c: [direction_entry(config.directions_deg[d], searches[(c, d)]) for d in range(config.directions)]
                for c in config.controllers
            },
            runs=sorted(runs, key=lambda r: (r["controller"], r["angle_deg"], r["force_n"])),
            wall_time_s=time.perf_counter() - t0,
            interrupted=interrupted,
            config=asdict(config) | dict(robot=robot_name(config.robot), steps=steps, gait=PUSH_GAIT),
            robot_preset=preset_record(preset_of(config.robot)),
        )

    out_dir.mkdir(parents=True, exist_ok=True)
    try:
        run_jobs(
            partial(_run_item, runner),
            [item for key in searches for item in jobs_of(key)],
            on_result,
            executor=executor,
            workers=workers,
            scheduler=scheduler,
        )
    except KeyboardInterrupt:  # the runs so far (max_force_n: of the searches as they stood), then pass it on
        write_json(out_dir / "campaign.json", table(interrupted=True))
        raise
    result = table(interrupted=False)
    write_json(out_dir / "campaign.json", result)
    plots.plot_radial(
        result,
        out_dir / "radial.png",
        title=f"{config.robot}: largest push survived ({config.duration_s:g} s"
        f" at t = {config.time_s:g} s, {config.speed:g} m/s)",
    )
    return result


def _run_item(runner: Callable[[PushJob], dict], item: tuple) -> dict:
    """Worker side of run_campaign: item = (search key, force index, job)."""
    return runner(item[2])
