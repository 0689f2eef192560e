"""Record the condensed QPs of a closed-loop walk in DART, for replaying them through every solver.

    python bench/record_qps.py --robot g1 --gait standard --iterations 300 --out /tmp/qps/g1_standard.npz

The walk is ``jismpc.app.run.walk`` as the user runs it (the robot's and gait's settings, its QP solver
unless ``--qp-solver`` names one); the controller is wrapped so that ``--iterations`` consecutive steps
after ``--skip`` keep the condensed QP of the iteration (the QP every adapter solves). The walk stops there.
"""

from __future__ import annotations

import argparse
import os
import sys
from contextlib import contextmanager
from pathlib import Path

if __name__ == "__main__":
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

import jismpc.app.run as run
from jismpc.control.qp import QP


class _Enough(Exception):
    """Raised once the QPs wanted are recorded: the walk stops there."""


class _Keeper:
    """A controller whose first ``limit`` steps keep their condensed QP (the walk stops after them)."""

    def __init__(self, ctrl, qps: list, limit: int, skip: int):
        self._ctrl, self._qps, self._limit, self._skip = ctrl, qps, limit, skip
        self._seen = 0

    def step(self, t, q, v, com_xy=None, com_vel_xy=None, keep_qp=False):
        if len(self._qps) >= self._limit:
            raise _Enough
        self._seen += 1
        keep = self._seen > self._skip
        out = self._ctrl.step(t, q, v, com_xy=com_xy, com_vel_xy=com_vel_xy, keep_qp=keep_qp or keep)
        if keep:
            self._qps.append(out.qp)
        return out

    def __getattr__(self, name):
        return getattr(self._ctrl, name)


@contextmanager
def keeping(qps: list, limit: int, skip: int, params: list | None = None):
    """Walks inside it record their QPs into ``qps`` (and their controller's params into ``params``)."""
    original = run.make_controller

    def make(*args):
        ctrl = original(*args)
        if params is not None:
            params.append(ctrl.params)
        return _Keeper(ctrl, qps, limit, skip)

    run.make_controller = make
    try:
        yield
    finally:
        run.make_controller = original


def record(
    robot: str, gait: str, iterations: int, skip: int = 0, mpc: dict | None = None
) -> tuple[list[QP], tuple[int, float]]:
    """The condensed QPs of ``iterations`` consecutive steps after ``skip`` (fewer if the plan ends or the
    robot falls first), and the horizon's sampling ``(C, delta)`` they were built with."""
    qps: list[QP] = []
    params: list = []
    config = run.WalkConfig(robot=robot, gait=gait, diagnose_failure=False, mpc_overrides=mpc or {})
    with keeping(qps, iterations, skip, params):
        try:
            run.walk(config)
        except _Enough:
            pass
    return qps, (params[0].C, params[0].delta)


def save(path: Path, qps: list[QP], sampling: tuple[int, float]) -> None:
    """The QPs stacked into one .npz (``QP.save``'s fields with a leading iteration axis)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    first = qps[0]
    np.savez_compressed(
        path,
        H=np.stack([q.H for q in qps]),
        g=np.stack([q.g for q in qps]),
        A=np.stack([q.A for q in qps]),
        lo=np.stack([q.lo for q in qps]),
        hi=np.stack([q.hi for q in qps]),
        row_names=np.array(first.row_names),
        blocks=np.array(first.blocks, dtype=int).reshape(-1, 2),
        C=np.array(sampling[0]),
        delta=np.array(sampling[1]),
    )


def load(path: str | Path) -> list[QP]:
    """The condensed QPs of a recording (the lifted QPs of an older recording, ``s_*``, are ignored)."""
    with np.load(path) as f:
        z = {k: f[k] for k in ("H", "g", "A", "lo", "hi", "row_names", "blocks")}  # each access decompresses
    names = tuple(str(s) for s in z["row_names"])
    blocks = tuple(tuple(int(v) for v in b) for b in z["blocks"])
    return [QP(z["H"][k], z["g"][k], z["A"][k], z["lo"][k], z["hi"][k], names, blocks) for k in range(len(z["g"]))]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", default="g1")
    ap.add_argument("--gait", default="standard")
    ap.add_argument("--iterations", type=int, default=300)
    ap.add_argument("--skip", type=int, default=0, help="control steps walked before the recording starts")
    ap.add_argument("--qp-solver", default=None, help="the solver the recorded walk runs with (default: the robot's)")
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    qps, sampling = record(a.robot, a.gait, a.iterations, a.skip, {"qp_solver": a.qp_solver} if a.qp_solver else None)
    save(Path(a.out), qps, sampling)
    print(f"{a.robot} {a.gait}: {len(qps)} QPs (n={qps[0].n}, m={qps[0].A.shape[0]}) -> {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
