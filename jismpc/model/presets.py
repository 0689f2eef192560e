"""Robot presets from anywhere, and the record that rebuilds a run's robot.

A robot is a built-in preset's name (jismpc.model.robot.ROBOTS) or a :class:`~jismpc.model.robot.RobotPreset` object; the
command line's ``--robot`` also takes a Python file defining one (its ``PRESET``, or its only RobotPreset) or
``package.module:NAME`` (:func:`load_preset`). A run's preset (WalkConfig.robot) must not take a built-in
preset's name unless it is that preset: its run folder names its robot. Names of custom presets this process has met (``Robot(preset)``, a run folder read back) resolve
to them too, so that what gets a robot's name (the replay's scene) finds it.

Every run's summary.json holds :func:`preset_record`: the preset's name, where it came from (built-in, a file
with its SHA-256, a module, a Python object) and its model fields (URDF, joints, feet, soles, posture: all that
Robot() builds the model from). :func:`preset_from_record` rebuilds the preset from it, so a run folder replays
without the preset's file; only the URDF (and meshes) must still be where the record says.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import importlib.util
import sys
import traceback
from pathlib import Path

from jismpc.errors import ConfigError
from jismpc.model.robot import ROBOTS, RobotPreset

# RobotPreset fields that build the model (Robot()); the rest (mpc, gaits) tune the controller
MODEL_FIELDS = tuple(f.name for f in dataclasses.fields(RobotPreset) if f.name not in ("mpc", "gaits"))
SOURCES = ("builtin", "file", "module", "python")

_MET: dict[str, RobotPreset] = {}  # custom presets this process has resolved, by name
_SOURCE = "_jismpc_source"  # attribute a loaded preset carries: where it came from (not a dataclass field)


def valid_robots() -> str:
    return f"valid robots: {sorted(ROBOTS)}, a Python file defining a RobotPreset (PATH.py) or package.module:NAME"


def canonical(robot: RobotPreset | str) -> RobotPreset | str:
    """What WalkConfig.robot keeps: a built-in preset's name (also for that very preset as an object), or a
    custom RobotPreset (met: its name resolves to it from now on)."""
    if isinstance(robot, str):
        preset_of(robot)  # known name, or a ConfigError listing the valid ones
        return robot
    if not isinstance(robot, RobotPreset):
        raise ConfigError(
            f"robot: expected a preset name or a RobotPreset, got {type(robot).__name__}; {valid_robots()}"
        )
    if robot.name in ROBOTS:
        if robot != ROBOTS[robot.name]:
            raise ConfigError(
                f"robot: RobotPreset {robot.name!r} differs from the built-in preset of that name; "
                f"give it a name of its own (dataclasses.replace(preset, name=...))"
            )
        return robot.name
    _MET[robot.name] = robot
    return robot


def preset_of(robot: RobotPreset | str) -> RobotPreset:
    """The RobotPreset of a name (built-in, or a custom preset met in this process) or of a preset (Robot()
    takes any; one named like a built-in preset is not remembered by name)."""
    if isinstance(robot, RobotPreset):
        if robot.name not in ROBOTS:
            _MET[robot.name] = robot
        return robot
    if isinstance(robot, str):
        if robot in ROBOTS:
            return ROBOTS[robot]
        if robot in _MET:
            return _MET[robot]
    raise ConfigError(f"unknown robot {robot!r}; {valid_robots()}")


def robot_name(robot: RobotPreset | str) -> str:
    return robot if isinstance(robot, str) else robot.name


def _mark(preset: RobotPreset, source: dict) -> RobotPreset:
    object.__setattr__(preset, _SOURCE, source)
    return preset


def load_preset(spec: str) -> RobotPreset | str:
    """``--robot``'s value: a built-in name (returned as is), a Python file's preset or ``package.module:NAME``."""
    if not isinstance(spec, str) or not spec.strip():
        raise ConfigError(f"robot: expected a name, got {spec!r}; {valid_robots()}")
    if spec in ROBOTS:
        return spec
    if spec.endswith(".py") or "/" in spec or "\\" in spec:
        return canonical(load_preset_file(spec))
    if ":" in spec:
        return canonical(load_preset_module(spec))
    if spec in _MET:
        return _MET[spec]
    raise ConfigError(f"unknown robot {spec!r}; {valid_robots()}")


def load_preset_file(path: str | Path) -> RobotPreset:
    """Run the Python file and take its ``PRESET`` (a RobotPreset), else the only RobotPreset it defines."""
    file = Path(path).expanduser()
    if not file.is_file():
        raise ConfigError(f"robot preset file {str(file)!r} not found (or not a file)")
    if file.suffix != ".py":
        raise ConfigError(f"robot preset file {str(file)!r}: expected a Python file (.py) defining a RobotPreset")
    file = file.resolve()
    try:
        text = file.read_bytes()
    except OSError as exc:
        raise ConfigError(f"robot preset file {str(file)!r}: cannot read it ({exc.strerror})") from None
    name = f"_jismpc_preset_{hashlib.sha256(str(file).encode()).hexdigest()[:12]}"
    spec = importlib.util.spec_from_file_location(name, file)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses and pickling look the module up
    try:
        spec.loader.exec_module(module)
    except ConfigError as exc:  # a RobotPreset's own validation: it says what is wrong
        sys.modules.pop(name, None)
        raise ConfigError(f"robot preset file {file}{_line(exc, file)}: {exc}") from None
    except Exception as exc:  # noqa: BLE001 (any error of the user's file is bad input, reported in one line)
        sys.modules.pop(name, None)
        raise ConfigError(f"robot preset file {file}{_line(exc, file)}: {type(exc).__name__}: {exc}") from None
    preset = _pick(module, f"robot preset file {file}")
    source = {"source": "file", "file": str(file), "sha256": hashlib.sha256(text).hexdigest()}
    return _mark(dataclasses.replace(preset), source)  # a copy: the mark is this file's


def _line(exc: BaseException, file: Path) -> str:
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if Path(f.filename) == file]
    if isinstance(exc, SyntaxError) and exc.lineno:
        return f", line {exc.lineno}"
    return f", line {frames[-1].lineno}" if frames else ""


def _pick(module, what: str) -> RobotPreset:
    if hasattr(module, "PRESET"):
        if not isinstance(module.PRESET, RobotPreset):
            raise ConfigError(
                f"{what}: PRESET must be a jismpc.model.robot.RobotPreset, got {type(module.PRESET).__name__}"
            )
        return module.PRESET
    found = {k: v for k, v in vars(module).items() if isinstance(v, RobotPreset) and not k.startswith("_")}
    if len(found) != 1:
        which = f"{len(found)} RobotPresets ({', '.join(sorted(found))})" if found else "no RobotPreset"
        raise ConfigError(f"{what}: defines {which} at module level; name the one to walk PRESET")
    return next(iter(found.values()))


def load_preset_module(spec: str) -> RobotPreset:
    """``package.module:NAME``: the RobotPreset NAME of an importable module."""
    module_name, _, attr = spec.partition(":")
    if (
        not module_name
        or not attr
        or not all(p.isidentifier() for p in module_name.split("."))
        or not attr.isidentifier()
    ):
        raise ConfigError(f"robot {spec!r}: expected package.module:NAME; {valid_robots()}")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(f"robot {spec!r}: cannot import {module_name} ({exc})") from None
    except Exception as exc:  # noqa: BLE001 (the user's module failed: bad input, one line)
        raise ConfigError(f"robot {spec!r}: importing {module_name} raised {type(exc).__name__}: {exc}") from None
    if not hasattr(module, attr):
        raise ConfigError(f"robot {spec!r}: module {module_name} has no {attr}")
    preset = getattr(module, attr)
    if not isinstance(preset, RobotPreset):
        raise ConfigError(f"robot {spec!r}: {attr} is a {type(preset).__name__}, not a jismpc.model.robot.RobotPreset")
    return _mark(dataclasses.replace(preset), {"source": "module", "module": spec})


def preset_record(preset: RobotPreset) -> dict:
    """summary.json's ``robot_preset``: the name, where the preset came from and its model fields."""
    if preset.name in ROBOTS and preset == ROBOTS[preset.name]:
        source = {"source": "builtin"}
    else:
        source = dict(getattr(preset, _SOURCE, None) or {"source": "python"})
    model = {}
    for name in MODEL_FIELDS:
        value = getattr(preset, name)
        model[name] = list(value) if isinstance(value, tuple) else dict(value) if isinstance(value, dict) else value
    return {"name": preset.name, **source, "model": model}


def preset_from_record(record: object, where: str) -> RobotPreset:
    """The RobotPreset a ``robot_preset`` record describes (a built-in one: the built-in preset itself)."""
    if not isinstance(record, dict) or record.get("source") not in SOURCES or not isinstance(record.get("name"), str):
        raise ConfigError(
            f"{where}: robot_preset must be an object with a name and a source in {list(SOURCES)}, got {record!r}"
        )
    if record["source"] == "builtin" and record["name"] in ROBOTS:
        return ROBOTS[record["name"]]
    model = record.get("model")
    origin = {"file": f" (from the file {record.get('file')})", "module": f" (from {record.get('module')})"}
    origin = origin.get(record["source"], "")
    if not isinstance(model, dict) or set(model) - set(MODEL_FIELDS) or not {"name", "urdf"} <= set(model):
        raise ConfigError(f"{where}: robot_preset{origin}: model must hold RobotPreset fields {list(MODEL_FIELDS)}")
    try:
        preset = RobotPreset(**model)
    except (ConfigError, TypeError) as exc:
        raise ConfigError(f"{where}: robot_preset {record['name']!r}{origin}: {exc}") from None
    if preset.name in ROBOTS:
        raise ConfigError(f"{where}: robot_preset {preset.name!r}{origin}: a custom preset named like a built-in one")
    canonical(preset)
    return _mark(preset, {k: v for k, v in record.items() if k != "model"})
