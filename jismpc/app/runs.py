"""Run folders as a transaction: a command's results appear whole under their name, or not at all.

``RunFolder(target, overwrite)`` checks the output path before any work (an existing file, a
non-empty folder without ``overwrite``, a path through a file, a symbolic link: ConfigError) and
creates a fresh, private working folder ``.<name>.partial-<random>`` beside the target; the command
writes only there. ``commit()`` renames it into place (with ``overwrite`` the old folder is replaced
whole, never merged); ``abandon()`` (on an interrupt or an error) renames it to ``<name>.incomplete``
(``-2``, ``-3``, ... if taken) with whatever the command wrote. Two runs aiming at the same target hold
distinct working folders; the second to finish finds the target taken and keeps its results as
``<name>.incomplete`` with a ConfigError, so no run's results are lost or mixed. See docs/runs.md.

``write_json`` (strict JSON: NaN and infinity as null) and ``write_log`` (CSV) are how a run's files are
written. ``fresh_name(kind)`` is a default target: ``runs/<kind>-<date>-<time>-<6 random hex>``.
:func:`write_bytes` and :func:`write_text` replace a file by renaming a new one onto its name, so a
symbolic link at that name is replaced, never followed.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import secrets
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from jismpc.errors import ConfigError

INCOMPLETE = ".incomplete"


def fresh_name(kind: str, root: str | Path = "runs") -> Path:
    """A default run folder: the time to the second plus a random suffix (two runs in one second differ)."""
    return Path(root) / f"{kind}-{time.strftime('%Y%m%d-%H%M%S')}-{secrets.token_hex(3)}"


def check_target(target: object, overwrite: bool = False) -> Path:
    """``target`` as a Path a run may be written to, or a ConfigError naming the problem."""
    if not isinstance(target, (str, os.PathLike)) or not str(target).strip() or "\x00" in str(target):
        raise ConfigError(f"out: expected a folder path, got {str(target)!r}")
    path = Path(target)
    if path.name in ("", ".", "..") or path.resolve() == Path.cwd().resolve() or path.resolve() == Path("/"):
        raise ConfigError(f"out: {str(target)!r} is not a folder of its own (name one inside it)")
    if path.is_symlink():
        raise ConfigError(f"out: {path} is a symbolic link; name a real folder")
    for parent in path.parents:
        if parent.exists() and not parent.is_dir():
            raise ConfigError(f"out: {parent} is not a folder")
    if path.exists():
        if not path.is_dir():
            raise ConfigError(f"out: {path} exists and is not a folder")
        if any(path.iterdir()) and not overwrite:
            raise ConfigError(
                f"out: {path} exists and is not empty; name a new folder or pass --overwrite (which replaces it whole)"
            )
    return path


class RunFolder:
    """The working folder of one run and its target; a context manager that commits on success and
    abandons on any exception (KeyboardInterrupt included), re-raising it."""

    def __init__(self, target: str | Path, overwrite: bool = False):
        self.target = check_target(target, overwrite)
        self.overwrite = bool(overwrite)
        parent = self.target.parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
            self.work = parent / f".{self.target.name}.partial-{secrets.token_hex(4)}"
            self.work.mkdir()
        except OSError as exc:
            raise ConfigError(f"out: cannot create a folder beside {self.target} ({exc.strerror})") from None
        self.final: Path | None = None

    def __enter__(self) -> RunFolder:
        return self

    def __exit__(self, kind, exc, tb) -> bool:
        if kind is None:
            self.commit()
        elif self.final is None and issubclass(kind, ConfigError):  # bad input: nothing written
            shutil.rmtree(self.work, ignore_errors=True)
        elif self.final is None:
            print(f"jismpc: partial results in {self.abandon()}/", file=sys.stderr)
        return False

    def commit(self) -> Path:
        """Rename the working folder to the target (replacing an old one with ``overwrite``)."""
        old = None
        if self.target.exists() and self.target.is_dir() and not self.target.is_symlink():
            if any(self.target.iterdir()):
                if not self.overwrite:
                    kept = self.abandon()
                    raise ConfigError(
                        f"out: {self.target} was written by another run meanwhile; these results are in {kept}"
                    )
                old = self.target.parent / f".{self.target.name}.old-{secrets.token_hex(4)}"
                os.rename(self.target, old)
            else:
                self.target.rmdir()
        os.rename(self.work, self.target)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        self.final = self.target
        return self.target

    def abandon(self) -> Path:
        """Rename the working folder to ``<name>.incomplete`` (the first free one)."""
        base = self.target.parent / f"{self.target.name}{INCOMPLETE}"
        path, i = base, 2
        while True:
            try:
                if not path.exists() and not path.is_symlink():
                    os.rename(self.work, path)
                    break
            except OSError:
                pass
            path, i = Path(f"{base}-{i}"), i + 1
        self.final = path
        return path


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a new file renamed onto it (a link at ``path`` is replaced)."""
    path = Path(path)
    tmp = path.parent / f".{path.name}.{secrets.token_hex(4)}.tmp"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o644)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_text(path: str | Path, text: str) -> Path:
    return write_bytes(path, text.encode("utf-8"))


def save_figure(fig, path: str | Path, **kwargs) -> Path:
    """``fig.savefig`` into ``path`` (its format from the suffix) through :func:`write_bytes`."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format=Path(path).suffix.lstrip(".") or "png", **kwargs)
    return write_bytes(path, buffer.getvalue())


def strict_json(obj):
    """``obj`` with every non-finite number (NaN, inf: a metric a run could not measure) as None, so that
    the files load in any JSON reader, not only Python's."""
    if isinstance(obj, dict):
        return {k: strict_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict_json(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def write_json(path: Path, obj) -> None:
    """``obj`` as strict JSON (:func:`strict_json`), indented (a new file renamed onto ``path``:
    write_text, which never follows a link)."""
    write_text(path, json.dumps(strict_json(obj), indent=2, allow_nan=False))


def write_log(path: Path, log: dict[str, list]) -> None:
    """The log as CSV, a header and one row per control step (through write_text)."""
    keys = list(log)
    buffer = io.StringIO(newline="")
    w = csv.writer(buffer)
    w.writerow(keys)
    for row in zip(*(log[k] for k in keys)):
        w.writerow([f"{x:.6g}" if isinstance(x, float) else x for x in row])
    write_text(path, buffer.getvalue())
