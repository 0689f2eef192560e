"""The walk's figures (jismpc.app.plots): legends outside the data, a top view shaped to the walk, a feasibility
plot that says what a negative margin means."""

from __future__ import annotations

import matplotlib.figure
import numpy as np
import pytest

from jismpc.app import plots
from jismpc.app.run import WalkConfig, walk


@pytest.fixture(scope="module")
def ideal_walk():
    """Two steps of G1's standard gait in the ideal loop (a few seconds)."""
    return walk(WalkConfig(gait_overrides={"steps": 2}, simulator="ideal"))


@pytest.fixture(scope="module")
def figures(ideal_walk, tmp_path_factory):
    """Each PNG write_walk_plots writes: the figure it saved and, as drawn, its legends' and axes' extents."""
    saved, savefig = {}, matplotlib.figure.Figure.savefig

    def keep(fig, path, *args, **kwargs):
        out = savefig(fig, path, *args, **kwargs)
        renderer = fig.canvas.get_renderer()
        fig.extents = (
            [ax.get_legend().get_window_extent(renderer) for ax in fig.axes if ax.get_legend()],
            [ax.get_window_extent(renderer) for ax in fig.axes],
        )
        saved[path.name] = fig
        return out

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(matplotlib.figure.Figure, "savefig", keep)
        plots.write_walk_plots(tmp_path_factory.mktemp("plots"), ideal_walk.log, ideal_walk.summary)
    return saved


def _overlaps(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


@pytest.mark.parametrize("name", ["topview.png", "feet.png", "feasibility.png", "com_height.png"])
def test_no_legend_covers_the_data(figures, name):
    legends, axes = figures[name].extents
    assert legends
    for legend in legends:
        for ax in axes:
            assert not _overlaps(legend, ax), name


def test_the_top_view_has_equal_axes_and_shows_everything(figures, ideal_walk):
    (ax,) = figures["topview.png"].axes
    assert ax.get_aspect() == 1.0
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    log, s = ideal_walk.log, ideal_walk.summary
    feet = np.array([f[:2] for f in s["footsteps_planned"]])
    bx, by = s["zmp_box_size"]
    assert x0 <= feet[:, 0].min() - bx / 2 and feet[:, 0].max() + bx / 2 <= x1
    assert y0 <= feet[:, 1].min() - by / 2 and feet[:, 1].max() + by / 2 <= y1
    assert x0 <= min(log["com_x"]) and max(log["com_x"]) <= x1


def test_a_long_walk_is_no_thin_strip():
    """Ten 0.3 m strides (3 m by 0.3 m of footprints): the top view shows at least 0.3 m of y per m of x."""
    feet = [[0.3 * k, 0.12 * (-1) ** k, 0.0, "left" if k % 2 == 0 else "right"] for k in range(12)]
    summary = dict(zmp_box_size=[0.1, 0.06], footsteps_planned=feet)
    c = {k: np.zeros(3) for k in ("com_x", "com_y", "zmp_x", "zmp_y")}
    (x0, x1), (y0, y1) = plots.topview_limits(c, summary)
    assert x1 - x0 == pytest.approx(3.3 + 0.1 + 0.1)
    assert (y1 - y0) == pytest.approx(plots.TOPVIEW_MIN_RATIO * (x1 - x0))
    assert (y0 + y1) / 2 == pytest.approx(0.0, abs=1e-12)
    tall = dict(zmp_box_size=[0.1, 0.06], footsteps_planned=[[0.0, 3.0 * k, 1.57, "left"] for k in range(3)])
    (x0, x1), (y0, y1) = plots.topview_limits(c, tall)
    assert (y1 - y0) / (x1 - x0) == pytest.approx(plots.TOPVIEW_MAX_RATIO)


def test_the_feasibility_plot_says_what_negative_means(figures):
    fig = figures["feasibility.png"]
    (ax,) = fig.axes
    zero = [line for line in ax.get_lines() if np.allclose(line.get_ydata(), 0.0) and "border" in line.get_label()]
    assert zero, [line.get_label() for line in ax.get_lines()]
    assert ax.get_ylim()[0] < 0.0 < ax.get_ylim()[1]  # the zero line and some of the negative side in view
    assert "< 0" in ax.get_ylabel()
    words = " ".join(t.get_text() for t in ax.texts).replace("\n", " ")
    assert "negative: f outside F" in words and "not the fall test" in words


def test_the_ideal_loop_does_not_claim_dart_loads(figures):
    labels = [t.get_text() for ax in figures["feet.png"].axes for t in ax.get_legend().get_texts()]
    assert not any("DART" in label for label in labels) and any("2 mm" in label for label in labels)


def test_the_top_view_turns_each_box_with_its_footstep(ideal_walk, tmp_path):
    """A footstep at yaw pi/2 gets its box's corners by hand: (0.05, 0.03) half-sizes turned 90 degrees; the
    top view draws that polygon."""
    np.testing.assert_allclose(
        plots.box_corners((1.0, 2.0, np.pi / 2, "left"), (0.1, 0.06)),
        [[0.97, 2.05], [0.97, 1.95], [1.03, 1.95], [1.03, 2.05]],
        atol=1e-12,
    )
    summary = dict(ideal_walk.summary, footsteps_planned=[[0.0, 0.1, 0.0, "left"], [0.2, -0.1, np.pi / 2, "right"]])
    drawn = {}
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(matplotlib.figure.Figure, "savefig", lambda fig, *a, **k: drawn.setdefault("fig", fig))
        plots._topview(tmp_path, ideal_walk.log, summary)
    polygons = [p.get_xy()[:4] for p in drawn["fig"].axes[0].patches]
    np.testing.assert_allclose(polygons[1], plots.box_corners(summary["footsteps_planned"][1], summary["zmp_box_size"]))
    assert np.ptp(polygons[1][:, 0]) == pytest.approx(summary["zmp_box_size"][1])  # turned: its width along x
