"""Walking regions side by side: the sweeps of `jismpc sweep` (their folders), one row each, and a table.

    jismpc sweep --robot g1 --out runs/g1-jis && jismpc sweep --robot g1 --controller is --out runs/g1-is
    python bench/regions.py runs/g1-jis runs/g1-is --out regions.png

Every sweep must have the same grid (speeds, step durations, single-support fractions). The table gives, per
sweep, the gaits walked of those run, per fraction, and the gaits one controller walks that the other does not
(for two sweeps of one robot).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from jismpc.app.sweep import plot_regions

_GRID = ("speeds", "step_durations", "single_support_fractions")


def load(folder: str) -> dict:
    """A sweep's region.json, with its folder's name as ``name`` (what tells two sweeps of one controller apart)."""
    path = Path(folder) / "region.json"
    try:
        return {**json.loads(path.read_text()), "name": Path(folder).name}
    except (OSError, ValueError) as exc:
        sys.exit(f"regions: {path}: {exc}")


def table(regions: list[dict]) -> list[str]:
    fractions = regions[0]["grid"]["single_support_fractions"]
    lines = [
        "| sweep | robot | controller | walked | " + " | ".join(f"single support {f:g} T" for f in fractions) + " |",
        "|---|---|---|---|" + "---|" * len(fractions),
    ]
    for r in regions:
        run = [g for g in r["gaits"] if g["status"] != "skipped"]
        per = [sum(g["walked"] for g in run if g["fraction"] == f) for f in fractions]
        counts = [sum(1 for g in run if g["fraction"] == f) for f in fractions]
        cells = " | ".join(f"{w} of {n}" for w, n in zip(per, counts))
        lines.append(
            f"| {r['name']} | {r['robot']} | {r['controller']} | {r['walked']} of {r['gaits_run']} | {cells} |"
        )
    return lines


def only_in(a: dict, b: dict) -> list[str]:
    """The gaits ``a`` walks and ``b`` does not (V x T x fraction)."""
    walked_b = {g["label"] for g in b["gaits"] if g["walked"]}
    return [g["label"] for g in a["gaits"] if g["walked"] and g["label"] not in walked_b]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweeps", nargs="+", help="folders written by jismpc sweep")
    ap.add_argument("--out", default="regions.png", help="the figure (default %(default)s)")
    args = ap.parse_args()
    regions = [load(f) for f in args.sweeps]
    grids = {tuple(tuple(r["grid"][k]) for k in _GRID) for r in regions}
    if len(grids) > 1:
        sys.exit("regions: the sweeps have different grids (speeds, step durations or single-support fractions)")
    print("\n".join(table(regions)))
    for a in regions:
        for b in regions:
            if a is not b and a["robot"] == b["robot"]:
                gaits = only_in(a, b)
                print(f"{a['name']} walks {len(gaits)} gaits {b['name']} does not: {', '.join(gaits)}")
    print(f"figure: {plot_regions(regions, Path(args.out))}")


if __name__ == "__main__":
    main()
