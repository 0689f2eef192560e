"""Robot presets from anywhere (jismpc.model.presets): by name, as an object, from a Python file or package.module:NAME;
the errors of bad ones; Romeo's preset; a custom-preset run folder replayed without its preset file."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json

import numpy as np
import pinocchio as pin
import pytest

from jismpc.app.cli import main
from jismpc.app.run import WalkConfig
from jismpc.errors import ConfigError
from jismpc.model.presets import load_preset, preset_from_record, preset_of, preset_record
from jismpc.model.robot import ROBOTS, Robot, RobotPreset

MY_TALOS = """import dataclasses
from jismpc.model.robot import ROBOTS
PRESET = dataclasses.replace(ROBOTS["talos"], name="{name}")
"""


def run_cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, out.getvalue(), err.getvalue()


def test_by_name_and_by_object():
    assert WalkConfig(robot="talos").robot == "talos"
    assert WalkConfig(robot=ROBOTS["talos"]).robot == "talos"  # the built-in preset itself: its name
    mine = dataclasses.replace(ROBOTS["talos"], name="talos-object")
    config = WalkConfig(robot=mine)
    assert config.robot is mine and str(mine) == "talos-object" and f"{config.robot}" == "talos-object"
    robot = Robot(mine)
    assert robot.name == "talos-object" and robot.joint_names == Robot("talos").joint_names
    assert preset_of("talos-object") is mine  # met: its name resolves to it (the replay's scene asks by name)
    with pytest.raises(ConfigError, match="differs from the built-in preset"):
        WalkConfig(robot=dataclasses.replace(ROBOTS["g1"], zmp_box=(0.08, 0.05)))
    with pytest.raises(ConfigError, match=r"valid robots: \['g1', 'romeo', 'talos'\]"):
        WalkConfig(robot="nao")
    with pytest.raises(ConfigError, match="expected a preset name or a RobotPreset"):
        WalkConfig(robot=3)


def test_from_a_file_and_from_a_module(tmp_path, monkeypatch):
    file = tmp_path / "my_talos.py"
    file.write_text(MY_TALOS.format(name="talos-file"))
    preset = load_preset(str(file))
    assert isinstance(preset, RobotPreset) and preset.name == "talos-file"
    record = preset_record(preset)
    assert record["source"] == "file" and record["file"] == str(file.resolve()) and len(record["sha256"]) == 64
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "__init__.py").write_text("")
    (tmp_path / "pkg" / "robots.py").write_text(MY_TALOS.format(name="talos-module").replace("PRESET", "MINE"))
    monkeypatch.syspath_prepend(str(tmp_path))
    preset = load_preset("pkg.robots:MINE")
    assert preset.name == "talos-module" and preset_record(preset)["module"] == "pkg.robots:MINE"
    # the only RobotPreset of a file without PRESET
    (tmp_path / "only.py").write_text(MY_TALOS.format(name="talos-only").replace("PRESET", "robot"))
    assert load_preset(str(tmp_path / "only.py")).name == "talos-only"
    assert load_preset("g1") == "g1"
    code, out, _ = run_cli("plan", "--robot", str(file), "--steps", "1")
    assert code == 0 and json.loads(out)["footsteps"][0]["y"] == pytest.approx(-0.085, abs=0.01)


@pytest.mark.parametrize(
    "text, message",
    [
        ("x = 1 / 0\n", "my.py, line 1: ZeroDivisionError: division by zero"),
        ("def f(:\n", "my.py, line 1: SyntaxError"),
        ("x = 1\n", "defines no RobotPreset at module level; name the one to walk PRESET"),
        ("PRESET = 'g1'\n", "PRESET must be a jismpc.model.robot.RobotPreset, got str"),
        (MY_TALOS.format(name="g1"), "differs from the built-in preset of that name"),
        (
            "import dataclasses\nfrom jismpc.model.robot import ROBOTS\n"
            "a = dataclasses.replace(ROBOTS['talos'], name='a')\nb = dataclasses.replace(a, name='b')\n",
            r"defines 2 RobotPresets \(a, b\)",
        ),
        (
            "import dataclasses\nfrom jismpc.model.robot import ROBOTS\n\n"
            "PRESET = dataclasses.replace(ROBOTS['talos'], name='wide', zmp_box=(0.3, 0.1))\n",
            r"my.py, line 4: RobotPreset wide: zmp_box \(0.3, 0.1\) does not fit in the sole",
        ),
    ],
)
def test_bad_preset_files_are_one_line_and_exit_2(tmp_path, text, message):
    file = tmp_path / "my.py"
    file.write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_preset(str(file))
    code, out, err = run_cli("plan", "--robot", str(file))
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert err.startswith("jismpc: error: argument --robot: ")


def test_bad_robot_arguments(tmp_path):
    (tmp_path / "notes.txt").write_text("x")
    for spec, message in [
        ("nao", "unknown robot 'nao'; valid robots: ['g1', 'romeo', 'talos']"),
        (str(tmp_path / "missing.py"), "not found"),
        (str(tmp_path / "notes.txt"), "expected a Python file"),
        ("no_such_module_xyz:PRESET", "cannot import no_such_module_xyz"),
        ("os.path:sep", "sep is a str, not a jismpc.model.robot.RobotPreset"),
        ("os.path:nothing_here", "has no nothing_here"),
        ("a b:c", "expected package.module:NAME"),
    ]:
        code, _, err = run_cli("plan", "--robot", spec)
        assert code == 2 and message in err and len(err.strip().splitlines()) == 1, (spec, err)


def test_model_errors_of_a_custom_preset(tmp_path):
    talos = ROBOTS["talos"]
    with pytest.raises(ConfigError, match="URDF .*nowhere.urdf not found"):
        Robot(dataclasses.replace(talos, name="t1", urdf=str(tmp_path / "nowhere.urdf")))
    with pytest.raises(ConfigError, match="not found in example-robot-data's .*absolute path"):
        Robot(dataclasses.replace(talos, name="t2", urdf="talos_data/robots/nothing.urdf"))
    with pytest.raises(ConfigError, match=r"actuated_joints \['leg_left_7_joint'\] not in the URDF; valid: "):
        Robot(dataclasses.replace(talos, name="t3", actuated_joints=talos.actuated_joints + ("leg_left_7_joint",)))
    with pytest.raises(ConfigError, match="foot frame 'left_foot' not in the model"):
        Robot(dataclasses.replace(talos, name="t4", left_foot="left_foot"))
    with pytest.raises(ConfigError, match="left_foot must be a non-empty string"):
        dataclasses.replace(talos, name="t5", left_foot="")
    with pytest.raises(ConfigError, match="sole_offset must be a finite 3-vector"):
        dataclasses.replace(talos, name="t6", sole_offset=(0.0, 0.0))
    lists = dataclasses.replace(talos, name="t7", actuated_joints=list(talos.actuated_joints), zmp_box=[0.1, 0.1])
    assert lists.actuated_joints == talos.actuated_joints and lists.zmp_box == (0.1, 0.1)


def test_an_own_urdf_by_absolute_path(tmp_path):
    """A URDF outside example-robot-data (here a copy of Talos's) with its meshes' package folder given."""
    robot = Robot("talos")
    own = tmp_path / "own.urdf"
    own.write_text(robot.urdf_path.read_text())
    preset = dataclasses.replace(
        ROBOTS["talos"], name="talos-own", urdf=str(own), package_dirs=(str(robot.package_dir),)
    )
    mine = Robot(preset)
    assert mine.urdf_path == own and mine.packages == robot.packages
    np.testing.assert_allclose(mine.q0, robot.q0)


def test_romeo_preset_loads_and_stands():
    robot = Robot("romeo")
    p = robot.preset
    assert robot.nj == 19 and robot.urdf_path.name == "romeo_small.urdf"
    assert {p.left_foot, p.right_foot, p.torso} <= {f.name for f in robot.model.frames}
    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, robot.q0)
    for side, foot in (("left", p.left_foot), ("right", p.right_foot)):
        sole, ankle = data.oMf[robot.frame_id(f"{side}_sole")], data.oMf[robot.frame_id(foot)]
        assert sole.translation[2] == pytest.approx(0.0, abs=1e-9)  # standing on z = 0, flat
        np.testing.assert_allclose(sole.rotation, np.eye(3), atol=1e-9)
        assert 0.06 < ankle.translation[2] - sole.translation[2] < 0.08  # the sole below the ankle
        # the sole reaches 2.35 cm ahead of the ankle, and outward (the foot is wider on its outer side)
        offset = ankle.rotation.T @ (sole.translation - ankle.translation)
        np.testing.assert_allclose(offset, [0.0235, 0.0065 if side == "left" else -0.0065, -0.0675], atol=1e-9)
    assert np.all(robot.q0[7:] >= robot.q_min) and np.all(robot.q0[7:] <= robot.q_max)
    assert 0.6 < robot.com_height < 0.7
    assert sorted(1e3 * w for w in p.joint_regulation.values()) == pytest.approx([5, 5, 5, 5, 5, 10, 10, 50, 50])
    from jismpc.model.robots import _WALK_WEIGHTS

    assert all(p.mpc[k] == v for k, v in _WALK_WEIGHTS.items())  # the weights G1 and Talos share


def test_sole_offsets_mirror_unless_given():
    talos = ROBOTS["talos"]
    asym = dataclasses.replace(talos, name="asym", sole_offset=(0.01, 0.02, -0.11))
    np.testing.assert_allclose(asym.sole_offsets()["right"], [0.01, -0.02, -0.11])
    own = dataclasses.replace(asym, right_sole_offset=(0.0, 0.0, -0.11))
    np.testing.assert_allclose(own.sole_offsets()["right"], [0.0, 0.0, -0.11])
    assert talos.sole_offsets()["left"].tolist() == talos.sole_offsets()["right"].tolist()


def test_records_rebuild_the_preset(tmp_path):
    assert preset_from_record(preset_record(ROBOTS["g1"]), "here") is ROBOTS["g1"]
    mine = dataclasses.replace(ROBOTS["talos"], name="talos-record", zmp_box=(0.09, 0.09))
    record = json.loads(json.dumps(preset_record(mine)))
    assert record["source"] == "python"
    rebuilt = preset_from_record(record, "summary.json")
    assert rebuilt.zmp_box == (0.09, 0.09) and rebuilt.actuated_joints == mine.actuated_joints
    assert Robot(rebuilt).joint_names == Robot("talos").joint_names
    record["model"]["urdf"] = str(tmp_path / "gone.urdf")
    with pytest.raises(ConfigError, match="gone.urdf not found"):
        Robot(preset_from_record(record, "summary.json"))
    with pytest.raises(ConfigError, match="summary.json: robot_preset must be an object"):
        preset_from_record({"name": "x"}, "summary.json")


def test_a_custom_preset_run_replays_without_its_file(tmp_path):
    """jismpc walk --robot FILE writes the preset's record; replay rebuilds the robot from it after the file
    is gone (the record holds the model fields); a URDF gone is a one-line error."""
    file = tmp_path / "my_talos.py"
    file.write_text(MY_TALOS.format(name="talos-replayed"))
    run = tmp_path / "run"
    code, _, err = run_cli(
        "walk", "--robot", str(file), "--sim", "ideal", "--steps", "0", "--quiet", "--no-replay", "--out", str(run)
    )
    assert code == 0, err
    summary = json.loads((run / "summary.json").read_text())
    record = summary["robot_preset"]
    assert summary["robot"] == record["name"] == "talos-replayed" and record["source"] == "file"
    assert record["file"] == str(file.resolve()) and record["model"]["urdf"] == ROBOTS["talos"].urdf
    file.unlink()
    code, out, err = run_cli("replay", str(run))
    assert code == 0, err
    assert (run / "replay.html").is_file() and "wrote" in out
    record["model"]["urdf"] = str(tmp_path / "gone.urdf")
    record["name"] = summary["robot"] = "talos-gone"
    record["model"]["name"] = "talos-gone"
    (run / "summary.json").write_text(json.dumps(summary))
    code, _, err = run_cli("replay", str(run))
    assert code == 2 and "gone.urdf not found" in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.slow
def test_romeo_walks_at_0_2_m_s_in_dart():
    """Romeo's preset walks the standard gait's steps at 0.2 m/s in DART (at the gait's 0.3 m/s it falls in its
    first full stride, in the ideal loop as in DART: docs/robots.md)."""
    pytest.importorskip("dartpy")
    from jismpc.app.run import walk

    s = walk(WalkConfig(robot="romeo", gait_overrides={"steps": 4, "speed": 0.2})).summary
    assert not s["fell"] and s["steps_completed"] == s["steps_planned"] == 4 and s["qp_failures"] == 0, s
    assert s["robot_preset"]["source"] == "builtin" and s["posture"]["torso_error_rad"]["max"] < 0.3
