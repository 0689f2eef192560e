"""The command line's argument types: numbers inside jismpc.bounds, LO:HI:STEP grids, pushes, footstep sources,
output folders.

Each is an argparse ``type=`` (or adds flags); a bad value is an ``argparse.ArgumentTypeError`` whose
message the parser turns into one line and exit status 2.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from jismpc.errors import ConfigError


def number(kind, lo=None, strict=False):
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not math.isfinite(value) or (lo is not None and (value <= lo if strict else value < lo)):
            bound = f"> {lo}" if strict else f">= {lo}"
            raise argparse.ArgumentTypeError(f"expected a finite number {bound}, got {text!r}")
        return value

    return parse


def push(text: str):
    from jismpc.sim.dart import Push

    parts = text.split(",")
    if not 2 <= len(parts) <= 4:
        raise argparse.ArgumentTypeError(f"expected ANGLE_DEG,FORCE_N[,TIME_S[,DURATION_S]], got {text!r}")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected numbers in ANGLE_DEG,FORCE_N[,TIME_S[,DURATION_S]], got {text!r}"
        ) from None
    keys = ("angle_deg", "force_n", "time_s", "duration_s")
    try:
        return Push(**dict(zip(keys, values)))
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def json_object(text: str) -> dict:
    """A JSON object (settings overrides: names to values); its names are checked by the config that takes it."""
    import json

    try:
        value = json.loads(text, parse_constant=lambda name: (_ for _ in ()).throw(ValueError(f"{name} is not JSON")))
    except (ValueError, RecursionError) as exc:
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {text!r} ({exc})") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f'expected a JSON object {{"name": value, ...}}, got {text!r}')
    return value


def bounded(bound):
    """One number inside ``bound`` (jismpc.bounds), as an argparse type."""

    def parse(text: str):
        try:
            value = float(text) if not bound.integer else int(text)
        except (ValueError, OverflowError):
            raise argparse.ArgumentTypeError(f"expected {bound.describe()}, got {text!r}") from None
        try:
            return bound.check("value", value)
        except ConfigError:
            raise argparse.ArgumentTypeError(f"expected {bound.describe()}, got {text!r}") from None

    return parse


def values(bound):
    """LO:HI:STEP or A,B,C inside ``bound`` (jismpc.bounds), as an argparse type."""
    from jismpc.bounds import parse_values

    def parse(text: str) -> tuple[float, ...]:
        try:
            return tuple(parse_values("values", text, bound))
        except ConfigError as exc:
            raise argparse.ArgumentTypeError(str(exc).removeprefix("values: ")) from None

    return parse


def _triple(text: str, names: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers {names}, got {text!r}") from None
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected three finite numbers {names}, got {text!r}")
    return values


def step(text: str):
    """DX,DY,DYAW: a repeated step (jismpc.plan.sources.Repeat)."""
    from jismpc.plan.sources import Repeat

    try:
        return Repeat(*_triple(text, "DX,DY,DYAW"))
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def target(text: str):
    """X,Y,YAW: a target pose in the world frame (jismpc.plan.sources.ToPose)."""
    from jismpc.plan.sources import ToPose

    try:
        return ToPose(*_triple(text, "X,Y,YAW"))
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def robot(text: str):
    """A built-in preset's name, a Python file defining a RobotPreset or package.module:NAME (jismpc.model.presets)."""
    from jismpc.model.presets import load_preset
    from jismpc.model.robot import Robot

    try:
        preset = load_preset(text)
        if not isinstance(preset, str):
            Robot(preset)  # its model against its URDF: a bad joint or frame is bad input, before any file is written
        return preset
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def file_path(text: str) -> Path:
    if not text.strip() or "\x00" in text:
        raise argparse.ArgumentTypeError(f"expected a file path, got {text!r}")
    return Path(text)


def out_path(text: str) -> Path:
    if not text.strip() or "\x00" in text:
        raise argparse.ArgumentTypeError(f"expected a folder path, got {text!r}")
    return Path(text)


def add_out(parser: argparse.ArgumentParser, kind: str | None) -> None:
    """--out and --overwrite (docs/runs.md: a run folder appears whole under its name, or not at all)."""
    default = f"default: a new runs/{kind}-<time>-<random> folder" if kind else "default: write no file"
    parser.add_argument("--out", type=out_path, help=f"output folder, new or empty ({default})")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out folder whole")
