"""The built-in robot presets (data): G1, Talos and Romeo from example-robot-data, with the weights they share."""

from __future__ import annotations

from jismpc.model.preset import GaitTuning, RobotPreset


def _paper_regulation(
    chest_pitch: str | None,
    chest_yaw: str,
    shoulder_pitch: tuple[str, str],
    shoulder_roll: tuple[str, str],
    elbow: tuple[str, str],
    hip_yaw: tuple[str, str],
) -> dict[str, float]:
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

# MPCParams overrides the presets share (measured in DART: docs/walking-region.md, section 18): the anchored
# prediction (8), with which the paper's W_nu_dot no longer diverges on G1 (section 1), W_nu_dot 1e-3 with the feet
# at 5e3 (W_nu_dot 1e-2 with 3e3 left the swing 4-5 cm low and 0.2 s late; G1 walks 54 of its 75 grid gaits and
# Talos 65 of 81 with these, supersets of the 44 and 58 with those), the CoM-height weight (100) keeping the height
# within 1-2 cm (the ZMP row assumes it constant), the angular-momentum weights (3e-3) that stop the whole body
# pitching forward in the final double support, the torso weight (3) and the swing-velocity term that keep the
# posture (with the paper's 1e-2 the torso turns 0.6-0.7 rad from its reference in the ideal loop).
_WALK_WEIGHTS = {
    "prediction": "anchored",
    "w_acc": 1e-3,
    "w_feet": 5e3,
    "w_feet_vel": 50.0,
    "w_torso": 3.0,
    "w_com_height": 100.0,
    "w_l": (3e-3, 3e-3, 1.0),
}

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
            "left_hip_pitch_joint": -0.42,
            "right_hip_pitch_joint": -0.42,
            "left_knee_joint": 0.85,
            "right_knee_joint": 0.85,
            "left_ankle_pitch_joint": -0.43,
            "right_ankle_pitch_joint": -0.43,
            "left_shoulder_roll_joint": 0.2,
            "right_shoulder_roll_joint": -0.2,
            "left_elbow_joint": 0.3,
            "right_elbow_joint": 0.3,
        },
        # the paper's W_qj, the waist pitch 50x stronger: with 1e-2 the pelvis pitches forward a little more
        # at every step (0.5 rad after 7 steps, measured in DART), the waist pitch saturates and the torso
        # follows it down
        joint_regulation={
            **_paper_regulation(
                "waist_pitch_joint",
                "waist_yaw_joint",
                ("left_shoulder_pitch_joint", "right_shoulder_pitch_joint"),
                ("left_shoulder_roll_joint", "right_shoulder_roll_joint"),
                ("left_elbow_joint", "right_elbow_joint"),
                ("left_hip_yaw_joint", "right_hip_yaw_joint"),
            ),
            "waist_pitch_joint": 0.5,
        },
        zmp_box=(0.1, 0.065),
        balance_joints=(
            "left_hip_pitch_joint",
            "right_hip_pitch_joint",
            "left_ankle_pitch_joint",
            "right_ankle_pitch_joint",
        ),
        elbows=("left_elbow_joint", "right_elbow_joint"),
        # JIS-MPC regulates the hip yaws 100x the paper's W_qj: with 5e-3 nothing holds the pelvis's yaw (the
        # torso task holds the torso's, the waist yaw turns between them); it wandered 0.3 rad in the standard
        # gait and 0.7 in the short-step, which fell after 11 steps (DART, 14- and 20-step plans; 5e-2: +-0.5
        # rad). The IS-MPC baseline's tracker keeps the preset's (its posture task falls over with these).
        # JIS-MPC's ankles also turn a stance sole that rolled onto an edge back flat (foot damping, critically damped
        # at 10 rad/s): the ZMP box leaves 5 mm of the 7.5 cm sole a side (Talos's and Romeo's 15 mm), and without it
        # the sole rocks between its side edges: G1 then falls at 0.4 m/s and in the 11th step of the short-step
        # gait (DART; its grid walks 44 gaits of 75 with it, 40 without; Talos's 57 of 81 with, 58 without:
        # docs/walking-region.md, section 13)
        mpc={
            **_WALK_WEIGHTS,
            "joint_weights": {"left_hip_yaw_joint": 0.5, "right_hip_yaw_joint": 0.5},
            "foot_damping": (100.0, 20.0),
        },
        gaits={
            "long-step": GaitTuning(
                gait={"com_height_offset": -0.05, "swing_time_law": "cubic"},
                mpc={"delta": 0.05, "C": 20, "H": 40, "prediction": "paper", "w_acc": 1e-2, "w_feet": 3e3},
                why="G1's flat soles barely span a 0.5 m stride, and only with the CoM 4-6 cm low (jismpc reach): "
                "the CoM 5 cm low (0.607 m); the swing on the cubic time law, and the horizon sampled every 0.05 s "
                "(docs/walking-region.md, section 16: with the quintic law it falls after 2 steps, at the 0.1 s "
                "sampling after 2; the heel-off, the varying ZMP height, the 4 cm apex and the landing speed "
                "this tuning had are no longer needed); and G1's earlier weights (the paper's (8), W_nu_dot 1e-2, "
                "the feet at 3e3): with the robot's own the pelvis's yaw swings +-0.5 rad and G1 falls within two "
                "steps (section 18)",
            )
        },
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
            "leg_left_3_joint": -0.45,
            "leg_right_3_joint": -0.45,
            "leg_left_4_joint": 0.9,
            "leg_right_4_joint": 0.9,
            "leg_left_5_joint": -0.45,
            "leg_right_5_joint": -0.45,
            "arm_left_1_joint": 0.2,
            "arm_right_1_joint": -0.2,
            "arm_left_2_joint": 0.2,
            "arm_right_2_joint": -0.2,
            "arm_left_4_joint": -0.5,
            "arm_right_4_joint": -0.5,
        },
        joint_regulation=_paper_regulation(
            "torso_2_joint",
            "torso_1_joint",
            ("arm_left_1_joint", "arm_right_1_joint"),
            ("arm_left_2_joint", "arm_right_2_joint"),
            ("arm_left_4_joint", "arm_right_4_joint"),
            ("leg_left_1_joint", "leg_right_1_joint"),
        ),
        zmp_box=(0.1, 0.1),
        balance_joints=("leg_left_3_joint", "leg_right_3_joint", "leg_left_5_joint", "leg_right_5_joint"),
        elbows=("arm_left_4_joint", "arm_right_4_joint"),
        # measured in DART, 10 steps: with _WALK_WEIGHTS the standard and short-step gaits walk with the torso
        # within 0.12 rad; with the paper's weights they walk leaning up to 0.59 rad (standard), and with the
        # paper's plus w_feet_vel 50 (an earlier release's preset) the short-step falls at 3.05 s. The anchored
        # prediction (8) and the landing press walk 19 of the 23 gaits of docs/walking-region.md's grid (stride
        # <= 0.5 m) against 16 with the paper's (8), and the long-step at the paper's 0.1 s sampling (with the
        # paper's (8) it falls in its first full stride there and needed 0.05 s). The hip yaws regulated at 0.15
        # (30x the paper's): with the paper's 5e-3 nothing holds the pelvis's yaw between the feet and the torso
        # (its torso_1 yaw turns between them), which the closing step threw 0.2 rad off on the standard gait and
        # which lagged 0.18 rad behind a turn; at G1's and Romeo's 0.5 the grid's 0.5 m/s x 1 s gait falls after
        # 5 steps (18 of 23), at 0.15 the grid walks the same 19 as with 5e-3 (docs/footsteps.md, "The walks of
        # the footstep issue")
        mpc={
            **_WALK_WEIGHTS,
            "landing_speed": 0.05,
            "joint_weights": {"leg_left_1_joint": 0.15, "leg_right_1_joint": 0.15},
        },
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
            "LHipPitch": -0.425,
            "RHipPitch": -0.425,
            "LKneePitch": 0.85,
            "RKneePitch": 0.85,
            "LAnklePitch": -0.425,
            "RAnklePitch": -0.425,
            "LShoulderPitch": 1.5,
            "RShoulderPitch": 1.5,
            "LShoulderYaw": 0.6,
            "RShoulderYaw": -0.6,
            "LElbowRoll": -0.5,
            "RElbowRoll": 0.5,
            "LElbowYaw": -1.05,
            "RElbowYaw": 1.05,
            "LWristRoll": -0.4,
            "RWristRoll": -0.4,
            "LWristYaw": -0.3,
            "RWristYaw": -0.3,
            "LWristPitch": -0.2,
            "RWristPitch": -0.2,
        },
        # the paper's W_qj; Romeo's trunk turns about its yaw axis only (no chest pitch joint)
        joint_regulation=_paper_regulation(
            None,
            "TrunkYaw",
            ("LShoulderPitch", "RShoulderPitch"),
            ("LShoulderYaw", "RShoulderYaw"),
            ("LElbowYaw", "RElbowYaw"),
            ("LHipYaw", "RHipYaw"),
        ),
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
