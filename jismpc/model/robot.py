"""Robot model layer: a reduced Pinocchio model from example-robot-data, its task frames, and
the quantities the MPC linearizes along its trajectory (paper Sect. III)."""

from __future__ import annotations

import importlib.metadata
import numbers
import pathlib
import re
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from jismpc.checks import finite_vector
from jismpc.errors import ConfigError

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


_SEQUENCES = ("actuated_joints", "sole_offset", "right_sole_offset", "zmp_box", "balance_joints", "elbows",
              "package_dirs")  # fields stored as tuples (a list given is converted)
_NAMES = ("name", "urdf", "left_foot", "right_foot", "torso")  # fields that are non-empty strings


@dataclass(frozen=True)
class RobotPreset:
    """Everything robot-specific: which URDF, which joints stay actuated, feet, posture, weights.

    ``urdf``: a path relative to example-robot-data's ``robots/`` folder, or the absolute path of a URDF of
    your own, whose ``package://NAME/...`` meshes are looked up as ``DIR/NAME/...`` for DIR in
    ``package_dirs`` (then example-robot-data's). ``sole_offset``: the left sole's center in the left foot
    frame; the right's is ``right_sole_offset``, by default its mirror image (y negated). ``str(preset)``
    is its name. docs/your-robot.md writes one."""

    name: str
    urdf: str
    actuated_joints: tuple[str, ...]
    left_foot: str
    right_foot: str
    sole_length: float
    sole_width: float
    sole_offset: tuple[float, float, float]
    torso: str
    posture: dict[str, float]  # initial joint angles (unlisted: 0); balance_joints are then re-solved
    joint_regulation: dict[str, float]
    zmp_box: tuple[float, float]
    balance_joints: tuple[str, ...]  # solved at construction: soles flat, CoM x over the soles' midpoint
    zmp_margin: float = 0.005  # minimum clearance (m) between the ZMP box and each sole edge
    elbows: tuple[str, str] = ()  # (left, right) elbow joints: where the arm swing is measured
    mpc: dict = field(default_factory=dict)  # MPCParams overrides for this robot (e.g. weights); {}: the paper's
    gaits: dict = field(default_factory=dict)  # gait name -> GaitTuning: what this robot changes in that preset
    package_dirs: tuple[str, ...] = ()  # folders holding the packages of an own URDF's package:// meshes
    right_sole_offset: tuple[float, float, float] | None = None  # None: sole_offset with y negated

    def __str__(self) -> str:
        return self.name

    def __post_init__(self):
        for name in _SEQUENCES:
            value = getattr(self, name)
            if isinstance(value, (list, tuple, np.ndarray)):
                object.__setattr__(self, name, tuple(v.item() if isinstance(v, np.generic) else v for v in value))
            elif not (name == "right_sole_offset" and value is None):
                raise ConfigError(f"RobotPreset {getattr(self, 'name', '?')}: {name} must be a tuple, got {value!r}")
        for name in _NAMES:
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ConfigError(f"RobotPreset {self.name!r}: {name} must be a non-empty string, "
                                  f"got {getattr(self, name)!r}")
        strings = (("actuated_joints", self.actuated_joints), ("balance_joints", self.balance_joints),
                   ("elbows", self.elbows), ("package_dirs", self.package_dirs))
        for what, names in strings:
            if not all(isinstance(n, str) and n for n in names):
                raise ConfigError(f"RobotPreset {self.name}: {what} must hold non-empty strings, got {names!r}")
        for what, values in (("posture", self.posture), ("joint_regulation", self.joint_regulation)):
            if not isinstance(values, dict) or not all(
                    isinstance(k, str) and isinstance(v, numbers.Real) and np.isfinite(v) for k, v in values.items()):
                raise ConfigError(f"RobotPreset {self.name}: {what} must map joint names to finite numbers, "
                                  f"got {values!r}")
        if len(self.elbows) not in (0, 2):
            raise ConfigError(f"RobotPreset {self.name}: elbows must be () or (left, right), got {self.elbows!r}")
        if len(set(self.actuated_joints)) != len(self.actuated_joints) or not self.actuated_joints:
            raise ConfigError(f"RobotPreset {self.name}: actuated_joints must be non-empty and unique")
        if not (self.sole_length > 0 and self.sole_width > 0):
            raise ConfigError(f"RobotPreset {self.name}: sole_length and sole_width must be > 0")
        for what in ("sole_offset", "right_sole_offset"):
            offset = getattr(self, what)
            if offset is not None and not (len(offset) == 3 and all(isinstance(x, numbers.Real) for x in offset)
                                           and np.all(np.isfinite(offset))):
                raise ConfigError(f"RobotPreset {self.name}: {what} must be a finite 3-vector (m), got {offset!r}")
        if (len(self.zmp_box) != 2 or not all(isinstance(x, numbers.Real) and np.isfinite(x) for x in self.zmp_box)
                or min(self.zmp_box) <= 0):
            raise ConfigError(f"RobotPreset {self.name}: zmp_box must be two positive sizes (x, y)")
        if (self.zmp_box[0] + 2 * self.zmp_margin > self.sole_length + 1e-12
                or self.zmp_box[1] + 2 * self.zmp_margin > self.sole_width + 1e-12):
            raise ConfigError(
                f"RobotPreset {self.name}: zmp_box {self.zmp_box} does not fit in the sole "
                f"({self.sole_length} x {self.sole_width}) with margin {self.zmp_margin}")
        for what, names in (("joint_regulation", self.joint_regulation), ("balance_joints", self.balance_joints),
                            ("elbows", self.elbows)):
            unknown = sorted(set(names) - set(self.actuated_joints))
            if unknown:
                raise ConfigError(f"RobotPreset {self.name}: {what} names non-actuated joints {unknown}; "
                                  f"valid: {list(self.actuated_joints)}")
        if any(w < 0 for w in self.joint_regulation.values()):
            raise ConfigError(f"RobotPreset {self.name}: joint_regulation weights must be >= 0")
        # the keys of mpc and of each GaitTuning are checked by the layers that read them (MPCParams.for_robot,
        # jismpc.app.run.check_tuning): the model layer sits below the controller and the plans
        if not isinstance(self.mpc, dict):
            raise ConfigError(f"RobotPreset {self.name}: mpc must be a dict of MPCParams fields, got {self.mpc!r}")
        if not isinstance(self.gaits, dict):
            raise ConfigError(f"RobotPreset {self.name}: gaits must map gait presets to a GaitTuning")
        for gait, tuning in self.gaits.items():
            if not isinstance(tuning, GaitTuning):
                raise ConfigError(f"RobotPreset {self.name}: gaits[{gait!r}] must be a GaitTuning")

    def sole_offsets(self) -> dict[str, np.ndarray]:
        """Each sole's center in its foot frame ("left", "right"): the right one mirrored unless given."""
        left = np.asarray(self.sole_offset, dtype=np.float64)
        right = left * [1.0, -1.0, 1.0] if self.right_sole_offset is None else np.asarray(self.right_sole_offset, float)
        return {"left": left, "right": right}


@dataclass(frozen=True)
class GaitTuning:
    """What one robot changes in a gait preset (jismpc.plan.footstep_plan.GAITS), as data: GaitParams fields (``gait``)
    and JIS-MPC's MPCParams fields (``mpc``, on top of the robot's own), each with the reason in ``why``.
    Explicit overrides (CLI flags, WalkConfig) still win over both."""

    gait: dict = field(default_factory=dict)
    mpc: dict = field(default_factory=dict)
    why: str = ""


def _paper_regulation(chest_pitch: str | None, chest_yaw: str, shoulder_pitch: tuple[str, str],
                      shoulder_roll: tuple[str, str], elbow: tuple[str, str],
                      hip_yaw: tuple[str, str]) -> dict[str, float]:
    """W_qj of paper Sect. VII: 1e-3 x {chest pitch 10, yaw 5, shoulder pitch 10, roll 50, elbow 5, hip yaw 5}
    (``chest_pitch`` None: a robot without one)."""
    weights = {chest_pitch: 10.0, chest_yaw: 5.0}
    weights.pop(None, None)
    for names, w in ((shoulder_pitch, 10.0), (shoulder_roll, 50.0), (elbow, 5.0), (hip_yaw, 5.0)):
        weights.update({n: w for n in names})
    return {n: 1e-3 * w for n, w in weights.items()}


def _legs(pattern: str, joints: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(pattern.format(side=side, joint=j) for side in ("left", "right") for j in joints)


_G1_LEGS = _legs("{side}_{joint}_joint", ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll"))
_G1_ARMS = _legs("{side}_{joint}_joint", ("shoulder_pitch", "shoulder_roll", "elbow"))
_TALOS_LEGS = _legs("leg_{side}_{joint}_joint", tuple(str(i) for i in range(1, 7)))
_TALOS_ARMS = _legs("arm_{side}_{joint}_joint", ("1", "2", "4"))


def _sides(joints: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(f"{side}{j}" for side in "LR" for j in joints)


_ROMEO_LEGS = _sides(("HipYaw", "HipRoll", "HipPitch", "KneePitch", "AnklePitch", "AnkleRoll"))
# Aldebaran's names: with the arm hanging, ShoulderYaw swings it sideways (the others' shoulder roll) and
# ElbowYaw bends the elbow (ElbowRoll turns the forearm about the upper arm: locked)
_ROMEO_ARMS = _sides(("ShoulderPitch", "ShoulderYaw", "ElbowYaw"))

# MPCParams overrides both presets share (measured in DART, docs/limitations.md). On G1, standard
# gait: with the paper's weights the QP sequence diverges at the first full stride even in a kinematic
# rollout; the acceleration weight (1e-2) keeps it bounded, the CoM-height weight (100) keeps the height
# within 1-2 cm (the ZMP row assumes it constant), the angular-momentum weights (3e-3) stop the whole body
# pitching forward in the final double support, the torso weight (3) and the swing-velocity term keep the
# posture.
_WALK_WEIGHTS = {"w_acc": 1e-2, "w_feet": 3e3, "w_feet_vel": 50.0, "w_torso": 3.0, "w_com_height": 100.0,
                 "w_l": (3e-3, 3e-3, 1.0)}

ROBOTS: dict[str, RobotPreset] = {
    "g1": RobotPreset(
        name="g1",
        urdf="g1_description/urdf/g1_29dof_rev_1_0.urdf",
        actuated_joints=_G1_LEGS + ("waist_yaw_joint", "waist_pitch_joint") + _G1_ARMS,
        left_foot="left_ankle_roll_link",
        right_foot="right_ankle_roll_link",
        # the foot mesh's flat bottom spans x in [-0.066, 0.142], |y| <= 0.038 at z = -0.035 (the URDF's four
        # contact spheres, x in [-0.05, 0.12], |y| <= 0.03, are MuJoCo's simplification); the sole is its
        # bounding rectangle, which overhangs the rounded heel and toe corners (the ZMP box lies inside the
        # footprint). Measured in DART (docs/limitations.md): the standard gait walks on this sole,
        # falls after 3 steps on a polygon following the footprint and after 2 on the spheres' rectangle.
        sole_length=0.2,
        sole_width=0.075,
        sole_offset=(0.038, 0.0, -0.035),
        torso="torso_link",
        posture={
            "left_hip_pitch_joint": -0.42, "right_hip_pitch_joint": -0.42,
            "left_knee_joint": 0.85, "right_knee_joint": 0.85,
            "left_ankle_pitch_joint": -0.43, "right_ankle_pitch_joint": -0.43,
            "left_shoulder_roll_joint": 0.2, "right_shoulder_roll_joint": -0.2,
            "left_elbow_joint": 0.3, "right_elbow_joint": 0.3,
        },
        # the paper's W_qj, the waist pitch 50x stronger: with 1e-2 the pelvis pitches forward a little more
        # at every step (0.5 rad after 7 steps, measured in DART), the waist pitch saturates and the torso
        # follows it down
        joint_regulation={**_paper_regulation(
            "waist_pitch_joint", "waist_yaw_joint",
            ("left_shoulder_pitch_joint", "right_shoulder_pitch_joint"),
            ("left_shoulder_roll_joint", "right_shoulder_roll_joint"),
            ("left_elbow_joint", "right_elbow_joint"),
            ("left_hip_yaw_joint", "right_hip_yaw_joint")), "waist_pitch_joint": 0.5},
        zmp_box=(0.1, 0.065),
        balance_joints=("left_hip_pitch_joint", "right_hip_pitch_joint",
                        "left_ankle_pitch_joint", "right_ankle_pitch_joint"),
        elbows=("left_elbow_joint", "right_elbow_joint"),
        # JIS-MPC regulates the hip yaws 100x the paper's W_qj: with 5e-3 nothing holds the pelvis's yaw (the
        # torso task holds the torso's, the waist yaw turns between them); it wandered 0.3 rad in the standard
        # gait and 0.7 in the short-step, which fell after 11 steps (DART, 14- and 20-step plans; 5e-2: +-0.5
        # rad). The IS-MPC baseline's tracker keeps the preset's (its posture task falls over with these)
        mpc={**_WALK_WEIGHTS, "joint_weights": {"left_hip_yaw_joint": 0.5, "right_hip_yaw_joint": 0.5}},
        gaits={"long-step": GaitTuning(
            gait={"com_height_offset": -0.05, "swing_height": 0.04, "swing_time_law": "cubic"},
            mpc={"heel_off": {"theta": 0.5, "pivot_tolerance": 0.005}, "zmp_height": "varying", "qp_solver": "daqp",
                 "delta": 0.05, "C": 20, "H": 40, "landing_speed": 0.05},
            why="G1's flat soles barely span a 0.5 m stride, and only with the CoM 4-6 cm low (jismpc reach): "
                "the CoM 5 cm low (0.607 m) and the rear sole rising on its toe once the ZMP box is on its "
                "toe strip (heel_off) with the ZMP rows knowing the CoM's vertical motion (zmp_height) walk it "
                "in DART, with the horizon sampled every 0.05 s (docs/walking-region.md, section 9: without "
                "the swing's lower cubic apex, the varying height or these heel-off settings it falls; G1's own "
                "weights do as well as the 3e4 feet and W_l 1e-2 this tuning had); DAQP finishes the heel-off "
                "QPs, OSQP does not",
        )},
    ),
    "talos": RobotPreset(
        name="talos",
        urdf="talos_data/robots/talos_reduced_box.urdf",
        actuated_joints=_TALOS_LEGS + ("torso_1_joint", "torso_2_joint") + _TALOS_ARMS,
        left_foot="leg_left_6_link",
        right_foot="leg_right_6_link",
        # collision box 0.21 x 0.13 x 0.02 centered 0.1 m below the ankle: its bottom face is the sole
        sole_length=0.21,
        sole_width=0.13,
        sole_offset=(0.0, 0.0, -0.11),
        torso="torso_2_link",
        posture={
            "leg_left_3_joint": -0.45, "leg_right_3_joint": -0.45,
            "leg_left_4_joint": 0.9, "leg_right_4_joint": 0.9,
            "leg_left_5_joint": -0.45, "leg_right_5_joint": -0.45,
            "arm_left_1_joint": 0.2, "arm_right_1_joint": -0.2,
            "arm_left_2_joint": 0.2, "arm_right_2_joint": -0.2,
            "arm_left_4_joint": -0.5, "arm_right_4_joint": -0.5,
        },
        joint_regulation=_paper_regulation(
            "torso_2_joint", "torso_1_joint",
            ("arm_left_1_joint", "arm_right_1_joint"),
            ("arm_left_2_joint", "arm_right_2_joint"),
            ("arm_left_4_joint", "arm_right_4_joint"),
            ("leg_left_1_joint", "leg_right_1_joint")),
        zmp_box=(0.1, 0.1),
        balance_joints=("leg_left_3_joint", "leg_right_3_joint", "leg_left_5_joint", "leg_right_5_joint"),
        elbows=("arm_left_4_joint", "arm_right_4_joint"),
        # measured in DART, 10 steps: with _WALK_WEIGHTS the standard and short-step gaits walk with the torso
        # within 0.12 rad; with the paper's weights they walk leaning up to 0.59 rad (standard), and with the
        # paper's plus w_feet_vel 50 (an earlier release's preset) the short-step falls at 3.05 s. The anchored
        # prediction (8) and the landing press walk 19 of the 23 gaits of docs/walking-region.md's grid (stride
        # <= 0.5 m) against 16 with the paper's (8), and the long-step at the paper's 0.1 s sampling (with the
        # paper's (8) it falls in its first full stride there and needed 0.05 s)
        mpc={**_WALK_WEIGHTS, "prediction": "anchored", "landing_speed": 0.05},
    ),
    "romeo": RobotPreset(
        name="romeo",
        urdf="romeo_description/urdf/romeo_small.urdf",  # romeo.urdf: the same robot with finger joints
        actuated_joints=_ROMEO_LEGS + ("TrunkYaw",) + _ROMEO_ARMS,
        left_foot="l_ankle",
        right_foot="r_ankle",
        # the foot's collision mesh is flat underneath, 1-4 mm above the URDF's l_sole frame (0.0684 m below
        # the ankle): x in [-0.0735, 0.1206], y in [-0.0488, 0.0618] on the left foot (the outer side wider),
        # mirrored on the right (docs/robots.md). The sole is that rectangle, trimmed to whole millimetres
        sole_length=0.19,
        sole_width=0.11,
        sole_offset=(0.0235, 0.0065, -0.0675),
        torso="torso",
        posture={
            # knees 0.85 rad (the SRDF's half_sitting: 0.70), the SRDF's arms (wrists, forearm turns locked there)
            "LHipPitch": -0.425, "RHipPitch": -0.425, "LKneePitch": 0.85, "RKneePitch": 0.85,
            "LAnklePitch": -0.425, "RAnklePitch": -0.425,
            "LShoulderPitch": 1.5, "RShoulderPitch": 1.5, "LShoulderYaw": 0.6, "RShoulderYaw": -0.6,
            "LElbowRoll": -0.5, "RElbowRoll": 0.5, "LElbowYaw": -1.05, "RElbowYaw": 1.05,
            "LWristRoll": -0.4, "RWristRoll": -0.4, "LWristYaw": -0.3, "RWristYaw": -0.3,
            "LWristPitch": -0.2, "RWristPitch": -0.2,
        },
        # the paper's W_qj; Romeo's trunk turns about its yaw axis only (no chest pitch joint)
        joint_regulation=_paper_regulation(
            None, "TrunkYaw", ("LShoulderPitch", "RShoulderPitch"), ("LShoulderYaw", "RShoulderYaw"),
            ("LElbowYaw", "RElbowYaw"), ("LHipYaw", "RHipYaw")),
        zmp_box=(0.1, 0.08),
        balance_joints=("LHipPitch", "RHipPitch", "LAnklePitch", "RAnklePitch"),
        elbows=("LElbowYaw", "RElbowYaw"),
        # the shared weights; the hip yaws regulated as G1's, for the same reason (the trunk yaw turns between
        # pelvis and torso): with the paper's 5e-3 the pelvis yaw wandered +-0.2 rad of the hip yaws' +-0.26 in
        # the 0.2 m/s gait and 0.23 in the standard one before its fall; with 0.5, +-0.05 (ideal loop, 8 steps,
        # docs/robots.md)
        mpc={**_WALK_WEIGHTS, "joint_weights": {"LHipYaw": 0.5, "RHipYaw": 0.5}},
    ),
}


def package_share_dir() -> pathlib.Path:
    """The `cmeel.prefix/share` folder of the installed example-robot-data distribution."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:
        raise ConfigError("example-robot-data is not installed (pip install example-robot-data)") from exc
    return pathlib.Path(dist.locate_file("cmeel.prefix/share"))


def _preset(preset: RobotPreset | str) -> RobotPreset:
    from jismpc.model.presets import preset_of  # names: the built-in presets, then those this process has met

    return preset_of(preset)


def urdf_path(preset: RobotPreset) -> pathlib.Path:
    """The preset's URDF file: its own absolute path, or example-robot-data's ``robots/`` folder's."""
    path = pathlib.Path(preset.urdf).expanduser()
    if path.is_absolute():
        if not path.is_file():
            raise ConfigError(f"preset {preset.name}: URDF {path} not found")
        return path
    robots = package_share_dir() / "example-robot-data" / "robots"
    if not (robots / path).is_file():
        raise ConfigError(f"preset {preset.name}: URDF {preset.urdf!r} not found in example-robot-data's "
                          f"{robots}; a URDF of your own: give its absolute path")
    return robots / path


_PACKAGE_URI = re.compile(r"package://([^/\"'\s]+)/")


def package_folders(preset: RobotPreset, urdf: pathlib.Path) -> dict[str, pathlib.Path]:
    """Each ``package://NAME/`` of the URDF -> the folder DIR/NAME, DIR from the preset's package_dirs, then
    example-robot-data's; a package found nowhere is left out (its meshes are visuals only: the simulator's
    contacts are the sole boxes)."""
    dirs = [pathlib.Path(d).expanduser() for d in preset.package_dirs] + [package_share_dir()]
    found = {}
    for name in sorted(set(_PACKAGE_URI.findall(urdf.read_text(errors="replace")))):
        folder = next((d / name for d in dirs if (d / name).is_dir()), None)
        if folder is not None:
            found[name] = folder
    return found


def _full_configuration(model: pin.Model, posture: dict[str, float]) -> np.ndarray:
    """Neutral configuration of the full model with the posture's joint angles written in."""
    q = pin.neutral(model)
    for name, angle in posture.items():
        if not model.existJointName(name):
            raise ConfigError(f"posture names unknown joint {name!r}; valid: {list(model.names[2:])}")
        joint = model.joints[model.getJointId(name)]
        if joint.nq != 1:
            raise ConfigError(f"posture joint {name!r} is not a 1-dof joint")
        q[joint.idx_q] = angle
    return q


def _sole_frames(model: pin.Model, preset: RobotPreset) -> None:
    """Add the `left_sole`/`right_sole` operational frames at the sole centers."""
    offsets = preset.sole_offsets()
    for side, foot in (("left", preset.left_foot), ("right", preset.right_foot)):
        sole, offset = f"{side}_sole", pin.SE3(np.eye(3), offsets[side])
        if not model.existFrame(foot):
            raise ConfigError(f"foot frame {foot!r} not in the model; valid: {[f.name for f in model.frames]}")
        parent = model.getFrameId(foot)
        frame = model.frames[parent]
        model.addFrame(pin.Frame(sole, frame.parentJoint, parent, frame.placement * offset, pin.FrameType.OP_FRAME))


@dataclass(frozen=True)
class Linearization:
    """Task quantities, Jacobians and drifts (J̇ν at ν̇ = 0) at N samples q̄^i, ν̄^i (paper (4)-(9)).

    Sole and torso Jacobians are LOCAL_WORLD_ALIGNED: linear rows give the world velocity of the
    frame origin, angular rows the world angular velocity; drifts are classical accelerations."""

    com: np.ndarray
    com_vel: np.ndarray
    J_com: np.ndarray
    d_com: np.ndarray
    lf_pos: np.ndarray
    lf_rot: np.ndarray
    lf_J: np.ndarray
    lf_d: np.ndarray
    rf_pos: np.ndarray
    rf_rot: np.ndarray
    rf_J: np.ndarray
    rf_d: np.ndarray
    torso_rot: np.ndarray
    J_torso: np.ndarray
    d_torso: np.ndarray
    l: np.ndarray
    A_l: np.ndarray
    d_l: np.ndarray
    qj: np.ndarray
    v: np.ndarray  # (N, nv) the samples' velocities


class Robot:
    """A humanoid from example-robot-data, free-flyer rooted, reduced to its actuated joints."""

    def __init__(self, preset: RobotPreset | str = "g1"):
        self.preset = _preset(preset)
        self.name = self.preset.name
        self.package_dir = package_share_dir()
        self.urdf_path = urdf_path(self.preset)
        # package name -> folder, for the URDF's package:// meshes; package_dirs: their parents (Pinocchio's)
        self.packages = package_folders(self.preset, self.urdf_path)
        self.package_dirs = [str(pathlib.Path(d).expanduser()) for d in self.preset.package_dirs] + [str(self.package_dir)]
        try:
            full = pin.buildModelFromUrdf(str(self.urdf_path), pin.JointModelFreeFlyer())
        except (RuntimeError, ValueError) as exc:
            raise ConfigError(f"preset {self.name}: Pinocchio cannot read the URDF {self.urdf_path}: "
                              f"{str(exc).strip()}") from None
        self.model, self.locked_joints = self._reduce(full)
        _sole_frames(self.model, self.preset)
        self.data = self.model.createData()
        self.nq, self.nv = self.model.nq, self.model.nv
        self.nj = self.nv - 6
        self.joint_names = tuple(self.model.names[2:])
        self.left_sole, self.right_sole, self.torso = "left_sole", "right_sole", self.preset.torso
        self._lf_id, self._rf_id = self.frame_id(self.left_sole), self.frame_id(self.right_sole)
        self._torso_id = self.frame_id(self.torso)
        self._zero_v = np.zeros(self.nv)
        self._zero3 = np.zeros(3)
        self.sole_length, self.sole_width = self.preset.sole_length, self.preset.sole_width
        self.zmp_box = np.asarray(self.preset.zmp_box, dtype=np.float64)
        self.q_min = self.model.lowerPositionLimit[7:].copy()
        self.q_max = self.model.upperPositionLimit[7:].copy()
        self.v_max = self.model.velocityLimit[6:].copy()
        self.joint_regulation_weights = np.array(
            [self.preset.joint_regulation.get(n, 0.0) for n in self.joint_names], dtype=np.float64)
        self.mass = float(pin.computeTotalMass(self.model))
        self.q0 = self._standing_configuration()
        self.com_height = float(self.com(self.q0)[2])

    def _reduce(self, full: pin.Model) -> tuple[pin.Model, dict[str, float]]:
        """Lock every movable joint not in preset.actuated_joints at its posture value."""
        movable = [n for n, j in zip(full.names[1:], full.joints[1:]) if j.nv > 0 and n != "root_joint"]
        unknown = sorted(set(self.preset.actuated_joints) - set(movable))
        if unknown:
            raise ConfigError(f"preset {self.name}: actuated_joints {unknown} not in the URDF; valid: {movable}")
        q_ref = _full_configuration(full, self.preset.posture)
        locked = [n for n in movable if n not in self.preset.actuated_joints]
        locked_values = {n: float(q_ref[full.joints[full.getJointId(n)].idx_q]) for n in locked}
        model = pin.buildReducedModel(full, [full.getJointId(n) for n in locked], q_ref)
        if any(j.nq != 1 or j.nv != 1 for j in model.joints[2:]):
            raise ConfigError(f"preset {self.name}: actuated joints must all be 1-dof revolute/prismatic")
        return model, locked_values

    def _standing_configuration(self) -> np.ndarray:
        """Posture, balance joints solved so both soles are flat with the CoM over their midpoint,
        then the base placed so that the soles rest on z = 0 centered at x = y = 0."""
        q = pin.neutral(self.model)
        for name, angle in self.preset.posture.items():
            if name in self.joint_names:
                q[7 + self.joint_index(name)] = angle
        q = self._balance(q)
        outside = [n for n, x, lo, hi in zip(self.joint_names, q[7:], self.q_min, self.q_max) if not lo <= x <= hi]
        if outside:
            raise ConfigError(f"preset {self.name}: standing posture violates the limits of joints {outside}")
        pin.framesForwardKinematics(self.model, self.data, q)
        q[:3] -= (self.data.oMf[self._lf_id].translation + self.data.oMf[self._rf_id].translation) / 2
        return q

    def _balance(self, q: np.ndarray, iterations: int = 20, tol: float = 1e-10) -> np.ndarray:
        """Gauss-Newton on the balance joints: sole orientations = identity, CoM x = soles' mid x."""
        columns = [6 + self.joint_index(n) for n in self.preset.balance_joints]
        soles = [self.frame_id(s) for s in (self.left_sole, self.right_sole)]
        for _ in range(iterations):
            pin.computeJointJacobians(self.model, self.data, q)
            pin.updateFramePlacements(self.model, self.data)
            com = pin.centerOfMass(self.model, self.data, q, False)
            J_com = pin.jacobianCenterOfMass(self.model, self.data, q, False)
            residual = [pin.log3(self.data.oMf[f].rotation) for f in soles]
            jacobian = [pin.getFrameJacobian(self.model, self.data, f, LWA)[3:] for f in soles]
            mid_x = sum(self.data.oMf[f].translation[0] for f in soles) / 2
            J_mid_x = sum(pin.getFrameJacobian(self.model, self.data, f, LWA)[0] for f in soles) / 2
            r = np.concatenate(residual + [[com[0] - mid_x]])
            if np.linalg.norm(r) < tol:
                return q
            J = np.vstack(jacobian + [J_com[0] - J_mid_x])[:, columns]
            q[[c + 1 for c in columns]] -= np.linalg.lstsq(J, r, rcond=None)[0]
        raise ConfigError(f"preset {self.name}: balance_joints {self.preset.balance_joints} cannot make the "
                          f"soles flat with the CoM over them from this posture (residual {np.linalg.norm(r):.2e})")

    def frame_id(self, name: str) -> int:
        """Index of a frame of the reduced model."""
        if not self.model.existFrame(name):
            raise ConfigError(f"unknown frame {name!r}; valid frames: {[f.name for f in self.model.frames]}")
        return self.model.getFrameId(name)

    def joint_index(self, name: str) -> int:
        """Index of an actuated joint in q[7:] and v[6:]."""
        if name not in self.joint_names:
            raise ConfigError(f"unknown actuated joint {name!r}; valid: {list(self.joint_names)}")
        return self.joint_names.index(name)

    def com(self, q: np.ndarray) -> np.ndarray:
        """CoM position p_c(q) in world coordinates."""
        q = self._configuration(q)
        return pin.centerOfMass(self.model, self.data, q).copy()

    def sole_placements(self, q: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """(position, rotation) of each sole frame ("lf", "rf") at ``q``: linearize()'s lf/rf_pos and _rot
        from forward kinematics alone."""
        q = self._configuration(q)
        pin.forwardKinematics(self.model, self.data, q)
        return {tag: (placement.translation.copy(), placement.rotation.copy())
                for tag, fid in (("lf", self._lf_id), ("rf", self._rf_id))
                for placement in [pin.updateFramePlacement(self.model, self.data, fid)]}

    def linearize(self, qs: np.ndarray, vs: np.ndarray) -> Linearization:
        """Per sample: r, J_r and J̇_r ν̄ of CoM, soles and torso; l, A_l and Ȧ_l ν̄ (paper (4)-(9))."""
        qs, vs = self._samples(qs, vs)
        N, nv = qs.shape[0], self.nv
        vec, rot, jac6, jac3 = (N, 3), (N, 3, 3), (N, 6, nv), (N, 3, nv)
        arrays = dict(com=vec, com_vel=vec, J_com=jac3, d_com=vec, torso_rot=rot, J_torso=jac3, d_torso=vec,
                      l=vec, A_l=jac3, d_l=vec, lf_pos=vec, lf_rot=rot, lf_J=jac6, lf_d=(N, 6),
                      rf_pos=vec, rf_rot=rot, rf_J=jac6, rf_d=(N, 6))
        lin = Linearization(qj=qs[:, 7:].copy(), v=vs.copy(), **{k: np.empty(shape) for k, shape in arrays.items()})
        for i in range(N):
            self._sample(qs[i], vs[i], lin, i)
        return lin

    def linearize_one(self, q: np.ndarray, v: np.ndarray) -> Linearization:
        """linearize() at a single sample (arrays keep their leading axis of length 1)."""
        return self.linearize(self._configuration(q)[None], finite_vector("v", v, self.nv)[None])

    def _sample(self, q: np.ndarray, v: np.ndarray, lin: Linearization, i: int) -> None:
        """Fill sample ``i`` of ``lin``: centroidal map and its variation, then frames at ν̇ = 0.

        computeCentroidalMapTimeVariation fills data.Ag and data.com but leaves data.hg stale; it reads
        data.vcom[0], which it does not compute, and its Ȧ_g ν is right only with that at zero (Pinocchio
        4.1, against finite differences): a centerOfMass(q, v) or computeCentroidalMomentum on this data
        at another state left it set and moved Ȧ_l ν by tens of kg m^2/s^2 (tests/test_robot.py)."""
        model, data = self.model, self.data
        data.vcom[0] = self._zero3
        dAg = pin.computeCentroidalMapTimeVariation(model, data, q, v)
        Ag = data.Ag
        lin.com[i] = data.com[0]
        J_com = lin.J_com[i]
        J_com[:] = Ag[:3] / self.mass
        lin.com_vel[i] = J_com @ v
        lin.d_com[i] = dAg[:3] @ v / self.mass
        lin.A_l[i] = Ag[3:]
        lin.l[i] = Ag[3:] @ v
        lin.d_l[i] = dAg[3:] @ v
        pin.forwardKinematics(model, data, q, v, self._zero_v)
        for pos, R, J, d, fid in ((lin.lf_pos, lin.lf_rot, lin.lf_J, lin.lf_d, self._lf_id),
                                  (lin.rf_pos, lin.rf_rot, lin.rf_J, lin.rf_d, self._rf_id)):
            placement = pin.updateFramePlacement(model, data, fid)
            pos[i] = placement.translation
            R[i] = placement.rotation
            J[i] = pin.getFrameJacobian(model, data, fid, LWA)
            d[i] = pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector
        lin.torso_rot[i] = pin.updateFramePlacement(model, data, self._torso_id).rotation
        lin.J_torso[i] = pin.getFrameJacobian(model, data, self._torso_id, LWA)[3:]
        lin.d_torso[i] = pin.getFrameClassicalAcceleration(model, data, self._torso_id, LWA).angular

    def integrate(self, q: np.ndarray, v: np.ndarray, a: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Double integrator of paper (7) on the Lie group: q ⊕ (ν δ + ν̇ δ²/2), ν + ν̇ δ."""
        q, v, a = self._configuration(q), finite_vector("v", v, self.nv), finite_vector("a", a, self.nv)
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigError(f"dt must be a finite positive time step, got {dt}")
        return pin.integrate(self.model, q, v * dt + a * (dt**2 / 2)), v + a * dt

    def base_rpy(self, q: np.ndarray) -> np.ndarray:
        """Roll, pitch, yaw of the free-flyer base."""
        q = self._configuration(q)
        return pin.rpy.matrixToRpy(pin.XYZQUATToSE3(q[:7]).rotation)

    def _samples(self, qs, vs) -> tuple[np.ndarray, np.ndarray]:
        qs, vs = np.asarray(qs, dtype=np.float64), np.asarray(vs, dtype=np.float64)
        if qs.ndim != 2 or qs.shape[1] != self.nq or qs.shape[0] < 1:
            raise ConfigError(f"qs must have shape (N, {self.nq}) with N >= 1, got {qs.shape}")
        if vs.shape != (qs.shape[0], self.nv):
            raise ConfigError(f"vs must have shape ({qs.shape[0]}, {self.nv}), got {vs.shape}")
        for name, x in (("qs", qs), ("vs", vs)):
            if not np.all(np.isfinite(x)):
                raise ConfigError(f"{name} contains non-finite values")
        self._check_quaternion("qs", qs[:, 3:7])
        return qs, vs

    @staticmethod
    def _check_quaternion(name: str, quat: np.ndarray) -> None:
        if np.any(np.abs(np.linalg.norm(quat, axis=-1) - 1.0) > 1e-6):
            raise ConfigError(f"{name}: the base quaternion q[3:7] must have unit norm")


    def _configuration(self, q) -> np.ndarray:
        q = finite_vector("q", q, self.nq)
        self._check_quaternion("q", q[3:7])
        return q
