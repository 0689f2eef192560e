"""PNG figures of a walk: top view (CoM, ZMP, footsteps, box), CoM height, feasibility margin, swing feet."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jismpc.app.run import outcome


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
    return (
        f"{summary['robot']} / {summary['controller']}-MPC, {plan}: "
        f"{outcome(summary)} ({summary['steps_completed']}/{summary['steps_planned']} steps)"
    )


# the top view's shape: equal axes, at least this much y per x (a long straight walk is no thin strip), at most
# this much (a walk that turns sideways is no tall column); the axes' largest width and height, inches
TOPVIEW_MIN_RATIO, TOPVIEW_MAX_RATIO, TOPVIEW_WIDTH, TOPVIEW_HEIGHT = 0.3, 1.0, 8.5, 5.5


def box_corners(footstep, size) -> np.ndarray:
    """The corners (4, 2) of a ZMP box of ``size`` on ``footstep`` = (x, y, yaw, side), turned with it."""
    x, y, yaw = (float(v) for v in footstep[:3])
    half = np.asarray(size, dtype=float) / 2 * np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]])
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([x, y]) + half @ np.array([[c, s], [-s, c]])


def topview_limits(c: dict, summary: dict, pad: float = 0.05) -> tuple[tuple[float, float], tuple[float, float]]:
    """The top view's x and y limits (m): the footprints' ZMP boxes, the CoM and the ZMP with ``pad`` around, the
    shorter side widened about its center to TOPVIEW_MIN_RATIO of the longer one."""
    corners = np.concatenate([box_corners(f, summary["zmp_box_size"]) for f in summary["footsteps_planned"]] or [[]])
    corners = corners.reshape(-1, 2)
    xs = np.concatenate([corners[:, 0], c["com_x"], c["zmp_x"]])
    ys = np.concatenate([corners[:, 1], c["com_y"], c["zmp_y"]])
    xs, ys = xs[np.isfinite(xs)], ys[np.isfinite(ys)]
    (x0, x1), (y0, y1) = (xs.min() - pad, xs.max() + pad), (ys.min() - pad, ys.max() + pad)
    width, height = x1 - x0, y1 - y0
    if height < TOPVIEW_MIN_RATIO * width:
        mid, height = (y0 + y1) / 2, TOPVIEW_MIN_RATIO * width
        y0, y1 = mid - height / 2, mid + height / 2
    elif width < height / TOPVIEW_MAX_RATIO:
        mid, width = (x0 + x1) / 2, height / TOPVIEW_MAX_RATIO
        x0, x1 = mid - width / 2, mid + width / 2
    return (float(x0), float(x1)), (float(y0), float(y1))


def _topview(out_dir: Path, c: dict, summary: dict) -> Path:
    plt = _plt()
    (x0, x1), (y0, y1) = topview_limits(c, summary)
    ratio = (y1 - y0) / (x1 - x0)
    width = min(TOPVIEW_WIDTH, TOPVIEW_HEIGHT / ratio)
    fig, ax = plt.subplots(figsize=(width + 3.0, width * ratio + 1.0), dpi=110)
    for step in summary["footsteps_planned"]:
        color = "tab:blue" if step[3] == "left" else "tab:red"
        ax.add_patch(plt.Polygon(box_corners(step, summary["zmp_box_size"]), fill=False, ec=color, lw=1.0, alpha=0.8))
        ax.plot(step[0], step[1], "+", color=color, ms=6)
    ax.plot(
        [], [], "s", mfc="none", mec="0.4", label="ZMP box on each footstep,\nturned with it (blue left, red right)"
    )
    ax.plot(c["zmp_x"], c["zmp_y"], ".", color="tab:green", ms=2, label="ZMP (measured)")
    ax.plot(c["com_x"], c["com_y"], color="k", lw=1.6, label="CoM")
    if np.any(np.abs(c["push_fx"]) + np.abs(c["push_fy"]) > 0):
        k = int(np.argmax(np.abs(c["push_fx"]) + np.abs(c["push_fy"])))
        f = np.array([c["push_fx"][k], c["push_fy"][k]])
        s = 0.15 / max(np.linalg.norm(f), 1e-9)
        ax.annotate(
            "",
            xy=(c["com_x"][k], c["com_y"][k]),
            xytext=(c["com_x"][k] - s * f[0], c["com_y"][k] - s * f[1]),
            arrowprops=dict(arrowstyle="->", color="tab:purple", lw=2),
        )
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(_title(summary), fontsize=10)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)  # outside: no footprint hidden
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = out_dir / "topview.png"
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path


def _time_plot(
    out_dir: Path,
    name: str,
    c: dict,
    y: np.ndarray,
    ylabel: str,
    title: str,
    reference: float | None = None,
    label: str | None = None,
    ref_label: str | None = None,
    caption: str | None = None,
    below: str | None = None,
) -> Path:
    """One quantity over time, with an optional horizontal reference line, a caption under the axes and
    (``below``) the region under the reference shaded and labeled."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4.2 if caption else 3), dpi=110)
    ax.plot(c["t"], y, color="k", label=label)
    if reference is not None:
        ax.axhline(reference, color="tab:orange", ls="--", lw=1.0, label=ref_label)
        if below:
            lo = min(float(np.nanmin(y)) if np.any(np.isfinite(y)) else reference, reference)
            top = max(float(np.nanmax(y)) if np.any(np.isfinite(y)) else reference, reference)
            ax.set_ylim(
                min(lo, reference - 0.15 * (top - lo + 1e-9)) - 0.05 * (top - lo + 1e-9), top + 0.1 * (top - lo + 1e-9)
            )
            ax.axhspan(ax.get_ylim()[0], reference, color="tab:red", alpha=0.08, lw=0, label=below)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    if label or ref_label:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)  # outside
    ax.grid(alpha=0.3)
    ax.set_title(title, fontsize=9)
    if caption:
        ax.text(0.0, -0.27, caption, transform=ax.transAxes, fontsize=7.5, va="top", wrap=True)
    fig.tight_layout()
    path = out_dir / name
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path


def _com_height(out_dir: Path, c: dict, summary: dict) -> Path:
    return _time_plot(
        out_dir,
        "com_height.png",
        c,
        c["com_z"],
        "z (m)",
        _title(summary),
        summary["gait"]["com_height"],
        "CoM height (measured)",
        "reference $z_{c,d}$",
    )


MARGIN_CAPTION = (
    "feasibility margin: distance of the feasibility variable f = a x_c + b xdot_c (Sect. VI) to the "
    "nearest bound of its region F, the smaller of x and y (log.csv: feasibility_margin).\n"
    "Positive: f inside F; negative: f outside F by that much. An indicator, not the fall test: a "
    "walk that lands every step can dip below zero around its steps (docs/outputs.md)."
)


def _margin(out_dir: Path, c: dict, summary: dict) -> Path:
    return _time_plot(
        out_dir,
        "feasibility.png",
        c,
        100 * c["feasibility_margin"],
        "margin (cm)\n< 0: f outside F",
        _title(summary) + "\nfeasibility margin of $f^k$ in $F^k$",
        0.0,
        "margin (CoM-position units)",
        "0: f on the border of F",
        caption=MARGIN_CAPTION,
        below="below 0: f outside F",
    )


def _feet(out_dir: Path, c: dict, summary: dict) -> Path:
    """Each sole's height against the swing reference the controller tracks, its measured load shaded."""
    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(10.5, 4.6), dpi=110, sharex=True)
    loaded_label = (
        "foot loaded (within 2 mm\nof the ground)" if summary.get("simulator") == "ideal" else "foot loaded (DART)"
    )
    for ax, side in zip(axes, ("left", "right")):
        loaded = c[f"{side}_contact"] > 0.5
        ax.fill_between(
            c["t"], 0, 1, where=loaded, color="0.88", transform=ax.get_xaxis_transform(), lw=0, label=loaded_label
        )
        ax.plot(c["t"], 100 * c[f"{side}_sole_z_ref"], "--", color="tab:orange", lw=1.0, label="swing reference")
        ax.plot(
            c["t"],
            100 * c[f"{side}_sole_z"],
            color="tab:blue" if side == "left" else "tab:red",
            lw=1.4,
            label=f"{side} sole (measured)",
        )
        for s in summary.get("swings", []):
            if s["foot"] == side and s["touchdown_s"] is not None:
                ax.plot(s["touchdown_s"], 0, "kv", ms=5)
        ax.set_ylabel(f"{side} z (cm)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)  # outside: no peak hidden
    axes[-1].set_xlabel("t (s)")
    axes[0].set_title(_title(summary) + "; \u25bc touchdown", fontsize=9)
    fig.tight_layout()
    path = out_dir / "feet.png"
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_radial(result: dict, path: Path, title: str = "largest push survived") -> Path:
    """Paper Fig. 4: per controller, a filled polar region of the max force survived per direction."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    theta = np.deg2rad(np.asarray(result["directions_deg"], dtype=np.float64))
    fig = plt.figure(figsize=(6.2, 6.2), dpi=110)
    ax = fig.add_subplot(projection="polar")
    ax.set_theta_zero_location("N")  # 0 deg = from the front, i.e. the walking direction, at the top
    ax.set_theta_direction(1)  # counter-clockwise seen from above: 90 deg = from the left
    colors = {"jis": "tab:blue", "is": "tab:orange"}
    for controller, forces in result["max_force_n"].items():
        r = np.asarray(forces, dtype=np.float64)
        closed_t, closed_r = np.append(theta, theta[:1]), np.append(r, r[:1])
        color = colors.get(controller, None)
        label = f"{'JIS' if controller == 'jis' else 'IS'}-MPC"
        ax.fill(closed_t, closed_r, alpha=0.3, color=color)
        ax.plot(closed_t, closed_r, "o-", color=color, lw=1.5, ms=4, label=label)
    ax.set_rmin(0.0)
    ax.set_rmax(max(result["forces_n"]))
    ticks = np.arange(0, 360, 30)
    ax.set_xticks(np.deg2rad(ticks))
    sides = {0: "front", 90: "left", 180: "rear", 270: "right"}
    ax.set_xticklabels([f"{t}°\n{sides[t]}" if t in sides else f"{t}°" for t in ticks])
    ax.set_title(title + "\nangle: where the push comes from (0 = front, counter-clockwise); radius: N", fontsize=9)
    ax.legend(loc="lower left", bbox_to_anchor=(-0.1, -0.12), fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
