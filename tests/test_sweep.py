"""jismpc sweep: a grid of gaits walked in parallel, region.json and region.png; bad grids are exit 2."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from jismpc.app.sweep import SweepConfig, _record, worst_swing
from jismpc.errors import ConfigError


def _sweep(tmp_path, *flags, out="region"):
    return subprocess.run(
        [sys.executable, "-m", "jismpc", "sweep", "--quiet", *flags, "--out", str(tmp_path / out)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )


def test_a_two_gait_grid_writes_its_region(tmp_path):
    """Two gaits in the ideal loop (1-step plans), one more skipped for its stride: a record per gait, the
    grid and the command in region.json, a PNG heat map, each walked gait's run folder under gaits/."""
    proc = _sweep(
        tmp_path,
        "--sim",
        "ideal",
        "--steps",
        "1",
        "--speeds",
        "0.1,0.2,0.5",
        "--step-durations",
        "1.0",
        "--single-support-fractions",
        "0.7",
        "--workers",
        "2",
    )
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "region"
    region = json.loads((out / "region.json").read_text())
    assert region["grid"]["speeds"] == [0.1, 0.2, 0.5] and region["grid"]["max_stride"] == 0.4
    assert region["command"].startswith("jismpc sweep") and "--speeds 0.1,0.2,0.5" in region["command"]
    gaits = {(g["speed"], g["step_duration"], g["single_support"]): g for g in region["gaits"]}
    assert set(gaits) == {(0.1, 1.0, 0.7), (0.2, 1.0, 0.7), (0.5, 1.0, 0.7)}
    skipped = gaits[(0.5, 1.0, 0.7)]
    assert skipped["status"] == "skipped" and skipped["run_dir"] is None and not skipped["walked"]
    for v in (0.1, 0.2):
        g = gaits[(v, 1.0, 0.7)]
        assert g["stride"] == pytest.approx(v)
        assert g["walked"] == (
            not g["fell"] and g["qp_failures"] == 0 and g["steps_completed"] == g["steps_planned"] == 1
        )
        assert g["status"] == ("walked" if g["walked"] else "fell" if g["fell"] else "not walked")
        assert set(g["iter_ms"]) == {"median", "p95", "max"} and g["max_zmp_violation_m"] >= 0
        summary = json.loads((out / g["run_dir"] / "summary.json").read_text())
        assert summary["gait"]["speed"] == v and summary["gait"]["single_support"] == 0.7
        assert g["swings"] == json.loads(json.dumps(worst_swing(summary["swings"])))
        assert g["swings"]["swings"] == 1 and g["swings"]["apex_error_m"] >= 0
    assert region["gaits_run"] == 2 and region["walked"] == sum(g["walked"] for g in region["gaits"])
    assert (out / "region.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"{region['walked']} of 2 gaits walked" in proc.stdout


BAD = [
    (["--speeds", ""], "--speeds"),
    (["--speeds", ","], "no values"),
    (["--speeds", "nan"], "--speeds"),
    (["--speeds", "0:inf:0.1"], "--speeds"),
    (["--speeds", "-0.1,0.2"], "--speeds"),
    (["--speeds", "0.6:0:0.1"], "--speeds"),
    (["--speeds", "0:1e12:1e-6"], "at most 500"),
    (["--step-durations", "0,1"], "--step-durations"),
    (["--single-support-fractions", "0.7,1"], "(0, 1)"),
    (["--single-support-fractions", "0"], "(0, 1)"),
    (["--speeds", "0:1:0.01", "--step-durations", "0.5:2:0.1"], "at most 500"),
    (["--max-stride", "-1"], "--max-stride"),
    (["--speeds", "0.5,0.6", "--step-durations", "1.0", "--max-stride", "0.1"], "nothing to walk"),
    (["--single-support-fractions", "0.99", "--step-durations", "0.5"], "double support"),
    (["--controller", "lqr"], "--controller"),
    (["--mpc", "{bad"], "--mpc"),
    (["--mpc", "[1]"], "JSON object"),
    (["--mpc", '{"w_acc": NaN}'], "NaN is not JSON"),
    (["--mpc", '{"w_nope": 1}'], "valid: ['C'"),
    (["--mpc", '{"w_acc": -1}'], "w_acc"),
]


def test_the_sweeps_settings_reach_every_gait():
    config = SweepConfig(
        speeds=(0.1, 0.2),
        step_durations=(1.0,),
        single_support_fractions=(0.7,),
        mpc={"prediction": "anchored", "w_feet": 1e3},
    )
    walks = [config.walk_config(g) for g in config.gaits()]
    assert all(w.mpc_overrides == {"prediction": "anchored", "w_feet": 1e3} for w in walks) and len(walks) == 2
    with pytest.raises(ConfigError, match="mpc"):
        SweepConfig(mpc=[("w_acc", 1.0)])


@pytest.mark.parametrize("flags,needle", BAD)
def test_a_bad_grid_is_one_line_and_exit_2(tmp_path, flags, needle):
    proc = _sweep(tmp_path, "--sim", "ideal", *flags)
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2 and len(lines) == 1 and lines[0].startswith("jismpc: error:"), proc.stderr
    assert needle in lines[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "region").exists()


def test_the_grid_is_the_issues_region():
    """The default grid with strides <= 0.4 m: 75 gaits to walk (7 speeds x 4 durations x 3 fractions, minus the
    long strides); a bad config is a ConfigError naming the field."""
    gaits = SweepConfig().gaits()
    assert len(gaits) == 84 and sum(not g["skipped"] for g in gaits) == 75
    assert all(g["stride"] <= 0.4 + 1e-9 for g in gaits if not g["skipped"])
    for kwargs, name in (
        (dict(speeds=()), "speeds"),
        (dict(speeds=(0.1, float("nan"))), "speeds"),
        (dict(single_support_fractions=(1.5,)), "single_support_fractions"),
        (dict(steps=10**9), "steps"),
        (dict(controller="x"), "controller"),
        (dict(speeds=(0.1, 0.1000000001)), "same gait"),
    ):
        with pytest.raises(ConfigError, match=name):
            SweepConfig(**kwargs)


def test_a_gait_that_raised_is_a_fall_and_the_worst_swing_is_the_worst():
    gait = SweepConfig().gaits()[1]
    record = _record(gait, dict(summary=None, row=dict(error="QPFailure: boom")))
    assert record["status"] == "fell" and record["fell"] and record["error"] == "QPFailure: boom"
    swings = [
        dict(
            apex_m=0.05,
            apex_planned_m=0.06,
            height_at_land_m=0.002,
            touchdown_s=1.0,
            touchdown_delay_s=0.01,
            landing_error_m=0.003,
        ),
        dict(
            apex_m=0.065,
            apex_planned_m=0.06,
            height_at_land_m=0.001,
            touchdown_s=None,
            touchdown_delay_s=None,
            landing_error_m=None,
        ),
    ]
    worst = worst_swing(swings)
    assert worst["apex_error_m"] == pytest.approx(0.01) and worst["height_at_land_m"] == 0.002
    assert worst["touchdown_delay_s"] == 0.01 and worst["without_touchdown"] == 1 and worst["swings"] == 2


def _region(controller: str, walked: set) -> dict:
    """A crafted 2 x 1 x 1 region: the gaits at V 0.1 and 0.2 (T 1.0, fraction 0.7), those in ``walked`` walked."""
    gaits = []
    for v in (0.1, 0.2):
        ok = v in walked
        gaits.append(
            dict(
                label=f"v{v:g}-T1-ss0.7",
                speed=v,
                step_duration=1.0,
                fraction=0.7,
                status="walked" if ok else "fell",
                walked=ok,
                fell=not ok,
                fell_at_step=None if ok else 3,
                steps_completed=8 if ok else 2,
                steps_planned=8,
                qp_failures=0,
            )
        )
    grid = dict(speeds=[0.1, 0.2], step_durations=[1.0], single_support_fractions=[0.7], max_stride=0.4, steps=8)
    return dict(
        robot="g1", controller=controller, simulator="dart", grid=grid, gaits=gaits, walked=len(walked), gaits_run=2
    )


def test_regions_side_by_side(tmp_path):
    """bench/regions.py: per sweep the gaits walked, per fraction, the gaits one controller walks and the other
    does not, and one figure with a row per sweep (jismpc.app.sweep.plot_regions)."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("regions", Path(__file__).parents[1] / "bench" / "regions.py")
    regions = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(regions)
    import json

    for name, region in (("g1-jis", _region("jis", {0.1, 0.2})), ("g1-is", _region("is", {0.1}))):
        (tmp_path / name).mkdir()
        (tmp_path / name / "region.json").write_text(json.dumps(region))
    jis, is_ = regions.load(tmp_path / "g1-jis"), regions.load(tmp_path / "g1-is")
    lines = regions.table([jis, is_])
    assert lines[2] == "| g1-jis | g1 | jis | 2 of 2 | 2 of 2 |" and lines[3] == "| g1-is | g1 | is | 1 of 2 | 1 of 2 |"
    assert regions.only_in(jis, is_) == ["v0.2-T1-ss0.7"] and regions.only_in(is_, jis) == []
    from jismpc.app.sweep import plot_regions

    png = plot_regions([jis, is_], tmp_path / "regions.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
