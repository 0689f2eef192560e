"""PNG figures of a walk: top view (CoM, ZMP, footsteps, box), CoM height, feasibility margin, swing feet."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .run import outcome


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_walk_plots(out_dir: Path, log: dict, summary: dict) -> list[Path]:
    """Write ``topview.png``, ``com_height.png``, ``feasibility.png`` and (when the log has the soles)
    ``feet.png`` into ``out_dir``."""
    col = {k: np.asarray(v, dtype=float) for k, v in log.items() if k != "qp_status"}
    paths = [_topview(out_dir, col, summary), _com_height(out_dir, col, summary), _margin(out_dir, col, summary)]
    if "left_sole_z" in col:
        paths.append(_feet(out_dir, col, summary))
    return paths


def _title(summary: dict) -> str:
    """Robot, controller, the plan in words (summary.json's ``footsteps``; a straight walk's speed and step time)
    and the outcome."""
    g = summary["gait"]
    plan = (summary.get("footsteps") or {}).get("text") or f"{g['speed']} m/s, {g['step_duration']} s steps"
    return (f"{summary['robot']} / {summary['controller']}-MPC, {plan}: "
            f"{outcome(summary)} ({summary['steps_completed']}/{summary['steps_planned']} steps)")


def _topview(out_dir: Path, c: dict, summary: dict) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(10, 4.2), dpi=110)
    bx, by = summary["zmp_box_size"]
    for x, y, yaw, foot in summary["footsteps_planned"]:
        color = "tab:blue" if foot == "left" else "tab:red"
        ax.add_patch(plt.Rectangle((x - bx / 2, y - by / 2), bx, by, fill=False, ec=color, lw=1.0, alpha=0.8))
        ax.plot(x, y, "+", color=color, ms=6)
    ax.plot([], [], "s", mfc="none", mec="0.4", label="ZMP box on each footstep (blue left, red right)")
    ax.plot(c["zmp_x"], c["zmp_y"], ".", color="tab:green", ms=2, label="ZMP (measured)")
    ax.plot(c["com_x"], c["com_y"], color="k", lw=1.6, label="CoM")
    if np.any(np.abs(c["push_fx"]) + np.abs(c["push_fy"]) > 0):
        k = int(np.argmax(np.abs(c["push_fx"]) + np.abs(c["push_fy"])))
        f = np.array([c["push_fx"][k], c["push_fy"][k]])
        s = 0.15 / max(np.linalg.norm(f), 1e-9)
        ax.annotate("", xy=(c["com_x"][k], c["com_y"][k]), xytext=(c["com_x"][k] - s * f[0], c["com_y"][k] - s * f[1]),
                    arrowprops=dict(arrowstyle="->", color="tab:purple", lw=2))
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(_title(summary), fontsize=10)
    ax.legend(loc="upper left", fontsize=8, ncol=3)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = out_dir / "topview.png"
    fig.savefig(path)
    plt.close(fig)
    return path


def _time_plot(out_dir: Path, name: str, c: dict, y: np.ndarray, ylabel: str, title: str,
               reference: float | None = None, label: str | None = None, ref_label: str | None = None) -> Path:
    """One quantity over time, with an optional horizontal reference line."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3), dpi=110)
    ax.plot(c["t"], y, color="k", label=label)
    if reference is not None:
        ax.axhline(reference, color="tab:orange", ls="--", lw=1.0, label=ref_label)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    if label or ref_label:
        ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    path = out_dir / name
    fig.savefig(path)
    plt.close(fig)
    return path


def _com_height(out_dir: Path, c: dict, summary: dict) -> Path:
    return _time_plot(out_dir, "com_height.png", c, c["com_z"], "z (m)", _title(summary),
                      summary["gait"]["com_height"], "CoM height (measured)", "reference $z_{c,d}$")


def _margin(out_dir: Path, c: dict, summary: dict) -> Path:
    return _time_plot(out_dir, "feasibility.png", c, 100 * c["feasibility_margin"], "margin (cm)",
                      "distance of $f^k$ to the border of the feasibility region $F^k$ (CoM-position units)", 0.0)


def _feet(out_dir: Path, c: dict, summary: dict) -> Path:
    """Each sole's height against the swing reference the controller tracks, its measured load shaded."""
    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(9, 4.6), dpi=110, sharex=True)
    for ax, side in zip(axes, ("left", "right")):
        loaded = c[f"{side}_contact"] > 0.5
        ax.fill_between(c["t"], 0, 1, where=loaded, color="0.88", transform=ax.get_xaxis_transform(), lw=0,
                        label="foot loaded (DART)")
        ax.plot(c["t"], 100 * c[f"{side}_sole_z_ref"], "--", color="tab:orange", lw=1.0, label="swing reference")
        ax.plot(c["t"], 100 * c[f"{side}_sole_z"], color="tab:blue" if side == "left" else "tab:red", lw=1.4,
                label=f"{side} sole (measured)")
        for s in summary.get("swings", []):
            if s["foot"] == side and s["touchdown_s"] is not None:
                ax.plot(s["touchdown_s"], 0, "kv", ms=5)
        ax.set_ylabel(f"{side} z (cm)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right", ncol=3)
    axes[-1].set_xlabel("t (s)")
    axes[0].set_title(_title(summary) + "; \u25bc touchdown", fontsize=9)
    fig.tight_layout()
    path = out_dir / "feet.png"
    fig.savefig(path)
    plt.close(fig)
    return path
