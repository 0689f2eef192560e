"""Every QP solver adapter on the same recorded JIS-MPC QPs, warm/hot-started as in the loop.

    python bench/record_qps.py --robot g1 --gait standard --skip 150 --iterations 300 --out /tmp/qps/g1_standard.npz
    python bench/solvers.py /tmp/qps/*.npz [--json FILE] [--solvers osqp,daqp,...]

Each recording (``robot_gait.npz``, see record_qps.py) is replayed in order through every adapter of
``jismpc.control.solvers`` on its condensed QPs. Each solver is warm/hot-started
from its own previous answer: the primal shifted by one control step (as ``JISMPC._auxiliary`` shifts
it), the multipliers as they were. The solvers take turns on each QP (the order rotating), so that the
load of a shared machine hits them alike. Per solver: median/p95/max solve time (update + solve),
iterations, the KKT residuals of its answer (primal violation, stationarity ``|H x + g + A^T y|``,
complementarity ``max min(|y_i|, slack_i)``), and the error of its first-node accelerations against an
exact optimum (the active set of DAQP's answer solved as a dense KKT system with NumPy, certified by the
KKT conditions: ``bench/iter_time.py``'s ``exact_solution``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

if __name__ == "__main__":
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
from iter_time import exact_solution, machine, stats
from record_qps import load

from jismpc.control.mpc import MPCParams
from jismpc.control.solvers import available, make_solver


def kkt(H, g, A, lo, hi, x, y) -> dict[str, float]:
    """Primal violation, stationarity and complementarity of ``(x, y)`` (absolute; ``H`` full)."""
    Ax = A @ x
    prim = np.maximum(0.0, np.maximum(lo - Ax, Ax - hi))
    slack = np.abs(np.where(y > 0, hi - Ax, np.where(y < 0, Ax - lo, 0.0)))
    comp = np.minimum(np.abs(y), slack)  # a multiplier on a row off its bound (an infinite one: |y| itself)
    return dict(
        primal=float(prim.max(initial=0.0)),
        dual=float(np.abs(H @ x + g + A.T @ y).max(initial=0.0)),
        complementarity=float(comp.max(initial=0.0)),
    )


class Shift:
    """The loop's warm start: the previous solution shifted by one control step (``JISMPC._auxiliary``)."""

    def __init__(self, C: int, delta: float, control_dt: float):
        self.C, self.s = C, control_dt / delta

    def __call__(self, x: np.ndarray, n: int) -> np.ndarray:
        w = x[:n].reshape(self.C, -1)
        shifted = (1.0 - self.s) * w + self.s * np.vstack([w[1:], w[-1:]])
        return np.concatenate([shifted.reshape(-1), x[n:]])


def sampling(path: Path) -> tuple[int, float]:
    """The horizon's (C, delta) a recording was made with (bench/record_qps.py stores them)."""
    with np.load(path) as z:
        if "C" in z.files:
            return int(z["C"]), float(z["delta"])
    return MPCParams.C, MPCParams.delta  # a recording from before they were stored: the defaults


def replay(path: Path, names: list[str]) -> dict:
    """One recording through every solver; per-solver statistics."""
    qps = load(path)
    C, delta = sampling(path)
    n = qps[0].n
    nv = n // C
    shift = Shift(C, delta, MPCParams.control_dt)
    solvers = {name: make_solver(name) for name in names}
    rows = {name: [] for name in solvers}
    prev = {name: None for name in solvers}
    certified = 0
    order = list(solvers)
    for k, qp in enumerate(qps):
        results = {}
        for name in order[k % len(order) :] + order[: k % len(order)]:
            p = prev[name]
            x0, y0 = (None, None) if p is None else (shift(p.x, n), p.y)
            sol = solvers[name].solve_qp(qp, x0, y0)
            prev[name] = sol if sol.ok else None
            results[name] = sol
        guess = next((results[g].x for g in ("daqp", "proxqp", "osqp") if g in results and results[g].ok), None)
        x_ref, ok = exact_solution(qp, guess if guess is not None else np.zeros(n))
        certified += ok
        for name, sol in results.items():
            res = kkt(qp.H, qp.g, qp.A, qp.lo, qp.hi, sol.x, sol.y)
            err = float(np.abs(sol.x[:nv] - x_ref[:nv]).max()) if sol.ok else np.nan
            rows[name].append(dict(ms=sol.solve_ms, it=sol.iterations, ok=sol.ok, err=err, **res))
    return dict(
        qps=len(qps),
        n=n,
        m=int(qps[0].A.shape[0]),
        nv=nv,
        certified=certified,
        solvers={name: summarize(r) for name, r in rows.items()},
    )


def summarize(rows: list[dict]) -> dict:
    good = [r for r in rows if r["ok"]]

    def pick(key: str) -> list:
        return [r[key] for r in good] or [np.nan]

    return dict(
        solve_ms=stats([r["ms"] for r in rows]),
        iterations=dict(median=float(np.median(pick("it"))), max=int(np.nanmax(pick("it")))),
        failures=len(rows) - len(good),
        primal_max=float(np.nanmax(pick("primal"))),
        dual_max=float(np.nanmax(pick("dual"))),
        complementarity_max=float(np.nanmax(pick("complementarity"))),
        nu_dot_err=dict(median=float(np.nanmedian(pick("err"))), max=float(np.nanmax(pick("err")))),
    )


def table(doc: dict) -> str:
    lines = [
        "| gait | solver | median ms | p95 ms | max ms | iterations (median/max) | failures | "
        "primal | dual | compl. | first-node error (median/max) |",
        "|" + "---|" * 11,
    ]
    for gait, r in doc["gaits"].items():
        for name, s in r["solvers"].items():
            t = s["solve_ms"]
            lines.append(
                f"| {gait} | {name} | {t['median']:.2f} | {t['p95']:.2f} | {t['max']:.2f} | "
                f"{s['iterations']['median']:g}/{s['iterations']['max']} | {s['failures']} | "
                f"{s['primal_max']:.0e} | {s['dual_max']:.0e} | {s['complementarity_max']:.0e} | "
                f"{s['nu_dot_err']['median']:.0e}/{s['nu_dot_err']['max']:.0e} |"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recordings", nargs="+", help="robot_gait.npz files written by record_qps.py")
    ap.add_argument("--solvers", default=",".join(available()), help=f"comma-separated, of {list(available())}")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    names = [s for s in a.solvers.split(",") if s]
    doc = dict(machine=machine(), solvers=names, gaits={})
    for path in map(Path, a.recordings):
        print(f"replaying {path} ...", file=sys.stderr, flush=True)
        doc["gaits"][path.stem] = replay(path, names)
    print(table(doc))
    for gait, r in doc["gaits"].items():
        print(f"{gait}: {r['qps']} QPs, n={r['n']}, m={r['m']}, {r['certified']} exact references KKT-certified")
    if a.json:
        Path(a.json).write_text(json.dumps(doc, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
