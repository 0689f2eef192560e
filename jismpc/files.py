"""The one validating reader of the files commands read: a run folder's summary.json and log.csv, a QP's .npz,
a footstep plan's JSON.

Every problem (missing, not UTF-8, truncated, not JSON / CSV / npz, a wrong shape or type, NaN or
infinity where a number is needed, a value outside the package's bounds) is a
:class:`~jismpc.errors.ConfigError` naming the file and the field, so a command turns it into one
line and exit status 2. Nothing is executed from a file (no pickles).
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
import zipfile
from pathlib import Path

import numpy as np

from jismpc import bounds
from jismpc.errors import ConfigError

LOG_COLUMNS = (
    "t",
    "base_x",
    "base_y",
    "base_z",
    "base_roll",
    "base_pitch",
    "base_yaw",
    "com_x",
    "com_y",
    "com_z",
    "zmp_x",
    "zmp_y",
    "zmp_min_x",
    "zmp_max_x",
    "zmp_min_y",
    "zmp_max_y",
    "feasibility_margin",
    "qp_status",
    "iter_ms",
    "push_fx",
    "push_fy",
    "push_fz",
)
# (10)'s box turned with the feet (log.csv since the turned box; a replay draws it when the columns are there)
TURNED_BOX_COLUMNS = ("zmp_box_yaw", "zmp_box_length", "zmp_box_width")
NAN_ALLOWED = frozenset(
    {"zmp_x", "zmp_y", "zmp_min_x", "zmp_max_x", "zmp_min_y", "zmp_max_y", "feasibility_margin", "iter_ms"}
    | set(TURNED_BOX_COLUMNS)
)
TEXT_COLUMNS = frozenset({"qp_status"})
SIDES = ("left", "right")
PUSH_KEYS = ("angle_deg", "force_n", "time_s", "duration_s")
CONTROLLERS = ("jis", "is")  # jismpc.app.run.CONTROLLERS (not imported: files sit below the runs)
MAX_BYTES = 512 * 2**20  # a log of 2,000 s at 100 Hz on Talos is ~60 MB
MAX_LOG_SECONDS = 3600.0  # what a replay animates (25 frames a second)
MAX_QP_SIZE = 20_000  # variables or constraint rows of a saved QP


def is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def read_text(file: Path) -> str:
    """The file as UTF-8 text, or a ConfigError (missing, too large, not UTF-8)."""
    file = Path(file)
    if not file.is_file():
        raise ConfigError(f"{file} not found; a run folder holds log.csv and summary.json")
    if file.stat().st_size > MAX_BYTES:
        raise ConfigError(f"{file}: {file.stat().st_size} bytes, more than a run writes ({MAX_BYTES})")
    try:
        return file.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{file}: not UTF-8 text (byte {exc.start})") from None


def read_json_object(file: Path, what: str) -> dict:
    """The JSON object in ``file`` (strict: no NaN or Infinity), or a ConfigError saying why not; ``what`` says
    what the object should hold."""
    text = read_text(file)
    try:
        doc = json.loads(text, parse_constant=_no_constant)
    except _Constant as exc:
        at = re.search(rf"(?<![\w\"]){re.escape(str(exc))}(?![\w\"])", text)
        where = "" if at is None else f" at line {text.count(chr(10), 0, at.start()) + 1}"
        raise ConfigError(f"{file}: not valid JSON ({exc}{where}: JSON has no {exc}, write a finite number)") from None
    except (json.JSONDecodeError, RecursionError) as exc:
        raise ConfigError(f"{file}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise ConfigError(f"{file}: must hold a JSON object{what}, got {type(doc).__name__}")
    return doc


def read_summary(file: Path) -> dict:
    """A run's summary.json: an object with robot, controller, gait, footsteps_planned and push checked (the robot's
    name is a string here; the model layer says whether it names a preset)."""
    summary = read_json_object(file, "")
    for key, kind in (("robot", str), ("controller", str), ("gait", dict), ("footsteps_planned", list)):
        if not isinstance(summary.get(key), kind):
            raise ConfigError(f"{file}: key {key!r} must be a {kind.__name__}, got {summary.get(key)!r}")
    if "robot_preset" in summary:  # how the run's robot is rebuilt (jismpc.model.presets)
        if not (isinstance(summary["robot_preset"], dict) and summary["robot_preset"].get("name") == summary["robot"]):
            raise ConfigError(f"{file}: robot_preset must be an object naming the robot {summary['robot']!r}")
    if summary["controller"] not in CONTROLLERS:
        raise ConfigError(f"{file}: controller: unknown {summary['controller']!r}; valid: {list(CONTROLLERS)}")
    for key, value in summary["gait"].items():
        if not (isinstance(key, str) and key.isidentifier() and (value is None or is_number(value))):
            raise ConfigError(f"{file}: gait: {key!r} must be a number or null, got {value!r}")
    for i, step in enumerate(summary["footsteps_planned"]):
        if not (
            isinstance(step, list)
            and len(step) == 4
            and all(is_number(x) for x in step[:3])
            and step[3] in SIDES
            and all(abs(x) <= bounds.POSITION.hi for x in step[:3])
        ):
            raise ConfigError(f"{file}: footsteps_planned[{i}] must be [x, y, yaw, 'left'|'right'], got {step!r}")
    push = summary.get("push", None)
    if push is not None and not (isinstance(push, dict) and all(is_number(push.get(k)) for k in PUSH_KEYS)):
        raise ConfigError(f"{file}: push must be null or an object with numbers {list(PUSH_KEYS)}, got {push!r}")
    if push is not None:
        for key, bound in (
            ("angle_deg", bounds.PUSH_ANGLE),
            ("force_n", bounds.PUSH_FORCE),
            ("time_s", bounds.PUSH_TIME),
            ("duration_s", bounds.PUSH_DURATION),
        ):
            if not bound.contains(push[key]):
                raise ConfigError(f"{file}: push {key}: expected {bound.describe()}, got {push[key]!r}")
    return summary


class _Constant(ValueError):
    """A NaN or Infinity in a JSON text (json's parse_constant does not say where)."""


def _no_constant(name: str):
    raise _Constant(name)


def read_log(file: Path, joint_names: list[str]) -> dict[str, np.ndarray]:
    """A run's log.csv: the numeric columns a replay needs (``joint_names``: the robot's ``q_<name>``),
    every row complete, finite where it must be, ``t`` strictly increasing and within an hour."""
    rows = list(csv.reader(io.StringIO(read_text(file), newline="")))
    if not rows:
        raise ConfigError(f"{file}: empty, expected a header row and one row per control step")
    header = [h.strip() for h in rows[0]]
    needed = list(LOG_COLUMNS) + [f"q_{n}" for n in joint_names]
    missing = [c for c in needed if c not in header]
    if missing:
        raise ConfigError(f"{file}: missing columns {missing}")
    needed += [c for c in TURNED_BOX_COLUMNS if c in header]  # optional: older logs have none
    data = rows[1:]
    if not data:
        raise ConfigError(f"{file}: no data rows after the header")
    for line, row in enumerate(data, start=2):
        if len(row) != len(header):
            raise ConfigError(f"{file}: line {line} has {len(row)} fields, the header has {len(header)}")
    columns = {
        name: _column(file, name, [row[j] for row in data])
        for j, name in enumerate(header)
        if name in needed and name not in TEXT_COLUMNS
    }
    t = columns["t"]
    if len(data) > 1 and not np.all(np.diff(t) > 0):
        raise ConfigError(f"{file}: column 't' must be strictly increasing")
    if not (bounds.TIME.contains(t[0]) and bounds.TIME.contains(t[-1]) and t[-1] - t[0] <= MAX_LOG_SECONDS):
        raise ConfigError(
            f"{file}: column 't' spans {t[0]:g} to {t[-1]:g} s; a run lasts at most "
            f"{MAX_LOG_SECONDS:g} s within {bounds.TIME.describe()}"
        )
    for name in ("base_x", "base_y", "base_z", "com_x", "com_y", "com_z"):
        if np.abs(columns[name]).max() > bounds.POSITION.hi:
            raise ConfigError(f"{file}: column {name!r} leaves {bounds.POSITION.describe()}")
    return columns


def _column(file: Path, name: str, cells: list[str]) -> np.ndarray:
    try:
        values = np.array([float(c) if c.strip() else np.nan for c in cells], dtype=np.float64)
    except ValueError as exc:
        raise ConfigError(f"{file}: column {name!r} holds a non-number ({exc})") from None
    bad = np.flatnonzero(~np.isfinite(values)) if name not in NAN_ALLOWED else np.flatnonzero(np.isinf(values))
    if bad.size:
        raise ConfigError(f"{file}: column {name!r} is not finite at line {bad[0] + 2}")
    return values


FOOTSTEP_KEYS = ("x", "y", "yaw", "side")
STEP_TIMING_KEYS = ("step_duration", "single_support")  # a step's own timing (optional; not on the initial soles)
# a plan file's optional timing fields (jismpc.plan.footstep_plan.GaitParams'), each inside its bound
TIMING_BOUNDS = {
    "step_duration": bounds.STEP_DURATION,
    "single_support": bounds.SINGLE_SUPPORT,
    "initial_double_support": bounds.STANCE_TIME,
    "final_double_support": bounds.STANCE_TIME,
    "swing_height": bounds.SWING_HEIGHT,
}


def read_footsteps(file: Path) -> dict:
    """A footstep plan (jismpc.plan.footsteps): a JSON object with ``footsteps``, a list of 2 to
    ``bounds.STEPS.hi + 2`` objects ``{"x": m, "y": m, "yaw": rad, "side": "left"|"right"}``, each step's
    optionally with its own ``step_duration`` and ``single_support`` (s), and optional timing fields for every
    step (:data:`TIMING_BOUNDS`). Returns ``{"footsteps": [(x, y, yaw, side, step_duration, single_support),
    ...], "timing": {...}}`` (None where an entry has no timing of its own); the first bad field is a
    ConfigError naming the file and the field."""
    file = Path(file)
    if not file.is_file():
        raise ConfigError(f"footsteps: no plan file at {file}")
    doc = read_json_object(file, " with a 'footsteps' list")
    valid = ["footsteps", *TIMING_BOUNDS]
    unknown = sorted(set(doc) - set(valid))
    if unknown:
        raise ConfigError(f"{file}: unknown key(s) {unknown}; valid: {valid}")
    rows = doc.get("footsteps")
    most = bounds.STEPS.hi + 2
    if not isinstance(rows, list) or not 2 <= len(rows) <= most:
        got = f"{len(rows)} entries" if isinstance(rows, list) else repr(rows)
        raise ConfigError(
            f"{file}: footsteps must be a list of 2 to {most} footprints (the initial left and "
            f"right soles, then one per step), got {got}"
        )
    footsteps = []
    for i, row in enumerate(rows):
        if not isinstance(row, dict):
            raise ConfigError(f"{file}: footsteps[{i}] must be an object with keys {list(FOOTSTEP_KEYS)}, got {row!r}")
        missing = [k for k in FOOTSTEP_KEYS if k not in row]
        extra = sorted(set(row) - set(FOOTSTEP_KEYS) - set(STEP_TIMING_KEYS))
        if missing or extra:
            raise ConfigError(
                f"{file}: footsteps[{i}]: {'missing ' + str(missing) if missing else ''}"
                f"{'; ' if missing and extra else ''}{'unknown ' + str(extra) if extra else ''}; "
                f"valid keys: {list(FOOTSTEP_KEYS)}, optional {list(STEP_TIMING_KEYS)}"
            )
        for key, bound in (("x", bounds.POSITION), ("y", bounds.POSITION), ("yaw", bounds.ANGLE)):
            if not (is_number(row[key]) and bound.contains(row[key])):
                raise ConfigError(f"{file}: footsteps[{i}].{key}: expected {bound.describe()}, got {row[key]!r}")
        if row["side"] not in SIDES:
            raise ConfigError(f"{file}: footsteps[{i}].side: expected one of {list(SIDES)}, got {row['side']!r}")
        own = []
        for key in STEP_TIMING_KEYS:
            bound = TIMING_BOUNDS[key]
            if key in row and not (is_number(row[key]) and bound.contains(row[key])):
                raise ConfigError(f"{file}: footsteps[{i}].{key}: expected {bound.describe()}, got {row[key]!r}")
            own.append(float(row[key]) if key in row else None)
        footsteps.append((float(row["x"]), float(row["y"]), float(row["yaw"]), row["side"], *own))
    timing = {}
    for key, bound in TIMING_BOUNDS.items():
        if key in doc:
            if not (is_number(doc[key]) and bound.contains(doc[key])):
                raise ConfigError(f"{file}: {key}: expected {bound.describe()}, got {doc[key]!r}")
            timing[key] = float(doc[key])
    return {"footsteps": footsteps, "timing": timing}


QP_KEYS = ("H", "g", "A", "lo", "hi", "row_names", "blocks")


def read_qp_arrays(file: Path) -> dict[str, np.ndarray]:
    """The arrays of a QP saved by jismpc.control.qp.QP.save (an .npz), checked: H (n, n) and g (n,) finite, A (m, n)
    finite, lo and hi (m,) not NaN with lo <= hi, row_names (k,) strings, blocks (k, 2) rows in [0, m]."""
    file = Path(file)
    if not file.is_file():
        raise ConfigError(f"path: no QP file at {file}")
    if not zipfile.is_zipfile(file):
        raise ConfigError(f"{file}: not a QP saved by QP.save (not an .npz archive)")
    try:
        with np.load(file, allow_pickle=False) as z:
            missing = [k for k in QP_KEYS if k not in z.files]
            if missing:
                raise ConfigError(f"{file}: not a QP saved by QP.save (missing {missing})")
            arrays = {k: z[k] for k in QP_KEYS}
    except ConfigError:
        raise
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, NotImplementedError) as exc:
        raise ConfigError(
            f"{file}: not a QP saved by QP.save ({type(exc).__name__}: truncated, damaged or holding Python objects)"
        ) from None
    H, g, A, lo, hi, names, blocks = (arrays[k] for k in QP_KEYS)
    for key in ("H", "g", "A", "lo", "hi"):
        if arrays[key].dtype.kind not in "fiu":
            raise ConfigError(f"{file}: {key} must hold real numbers, got dtype {arrays[key].dtype}")
    n = H.shape[0] if H.ndim == 2 else -1
    if H.ndim != 2 or H.shape != (n, n) or not 1 <= n <= MAX_QP_SIZE:
        raise ConfigError(f"{file}: H must be square (n, n) with 1 <= n <= {MAX_QP_SIZE}, got shape {H.shape}")
    m = A.shape[0] if A.ndim == 2 else -1
    if A.ndim != 2 or A.shape[1] != n or m > MAX_QP_SIZE:
        raise ConfigError(f"{file}: A must have shape (m, {n}) (n = H's size), got {A.shape}")
    for key, shape in (("g", (n,)), ("lo", (m,)), ("hi", (m,))):
        if arrays[key].shape != shape:
            raise ConfigError(f"{file}: {key} must have shape {shape}, got {arrays[key].shape}")
    for key in ("H", "g", "A"):
        if not np.all(np.isfinite(arrays[key])):
            raise ConfigError(f"{file}: {key} holds NaN or infinite entries")
    if np.isnan(lo).any() or np.isnan(hi).any() or np.any(lo > hi):
        raise ConfigError(f"{file}: lo and hi must be numbers (or +-inf) with lo <= hi in every row")
    if names.ndim != 1 or names.dtype.kind != "U" or blocks.shape != (len(names), 2) or blocks.dtype.kind not in "iu":
        raise ConfigError(
            f"{file}: row_names (k,) and blocks (k, 2) of integers must match, got {names.shape} and {blocks.shape}"
        )
    if blocks.size and not (np.all(blocks >= 0) and np.all(blocks <= m) and np.all(blocks[:, 0] <= blocks[:, 1])):
        raise ConfigError(f"{file}: blocks must be (start, stop) row ranges within 0..{m}")
    return arrays
