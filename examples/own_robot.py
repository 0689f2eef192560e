"""Your own robot: a RobotPreset written here, walked without editing jismpc (docs/your-robot.md).

    python examples/own_robot.py [--steps N] [--sim dart|ideal] [--out DIR]
    jismpc walk --robot examples/own_robot.py        # the same preset from the command line (its PRESET)
    jismpc reach --robot examples/own_robot.py       # can its legs span the gait's stride?

The URDF here is Talos's from example-robot-data, given by its absolute path as your own would be (with
``package_dirs``: the folders holding the packages its ``package://`` meshes name).
"""

import argparse

from jismpc.model.robot import RobotPreset, package_share_dir

URDF = package_share_dir() / "example-robot-data" / "robots" / "talos_data" / "robots" / "talos_reduced_box.urdf"


def legs(*joints: int) -> tuple[str, ...]:
    return tuple(f"leg_{side}_{j}_joint" for side in ("left", "right") for j in joints)


def arms(*joints: int) -> tuple[str, ...]:
    return tuple(f"arm_{side}_{j}_joint" for side in ("left", "right") for j in joints)


PRESET = RobotPreset(
    name="my-talos",
    urdf=str(URDF),  # an absolute path: your own URDF
    package_dirs=(str(package_share_dir()),),  # where package://example-robot-data/... resolves
    # the joints JIS-MPC moves; every other movable joint (head, wrists, grippers) is locked at its posture value
    actuated_joints=legs(1, 2, 3, 4, 5, 6) + ("torso_1_joint", "torso_2_joint") + arms(1, 2, 4),
    left_foot="leg_left_6_link",  # the links (or frames) the soles hang from
    right_foot="leg_right_6_link",
    # the sole: the bottom face of the foot's collision box (0.21 x 0.13, 0.11 m below the ankle); the offset
    # is the left sole's center in the left foot frame, the right's its mirror image (right_sole_offset: your own)
    sole_length=0.21,
    sole_width=0.13,
    sole_offset=(0.0, 0.0, -0.11),
    torso="torso_2_link",  # the frame the torso task keeps upright
    posture={  # knees bent; hip and ankle pitches are re-solved for flat soles with the CoM between them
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
    balance_joints=legs(3, 5),  # hip and ankle pitches
    # the paper's W_qj (Sect. VII): chest pitch 10, chest yaw 5, shoulder pitch 10, roll 50, elbow 5, hip yaw 5 (x 1e-3)
    joint_regulation={
        "torso_2_joint": 1e-2,
        "torso_1_joint": 5e-3,
        **dict.fromkeys(arms(1), 1e-2),
        **dict.fromkeys(arms(2), 5e-2),
        **dict.fromkeys(arms(4), 5e-3),
        **dict.fromkeys(legs(1), 5e-3),
    },
    zmp_box=(0.1, 0.1),  # where the ZMP may go, centered in the sole (5 mm from its edges at least)
    elbows=("arm_left_4_joint", "arm_right_4_joint"),
    # MPCParams overrides: the weights jismpc's own presets walk with (jismpc.model.robots._WALK_WEIGHTS)
    mpc={
        "w_acc": 1e-2,
        "w_feet": 3e3,
        "w_feet_vel": 50.0,
        "w_torso": 3.0,
        "w_com_height": 100.0,
        "w_l": (3e-3, 3e-3, 1.0),
    },
)

if __name__ == "__main__":
    from jismpc.app.cli import walk_exit_status
    from jismpc.app.run import WalkConfig, outcome, walk
    from jismpc.model.robot import Robot

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=6, help="footsteps to walk (default 6)")
    ap.add_argument("--sim", choices=("dart", "ideal"), default="dart", help="simulator (default dart)")
    ap.add_argument("--out", help="write the run folder here (summary.json, log.csv; `jismpc replay DIR`)")
    args = ap.parse_args()

    robot = Robot(PRESET)  # the model: a bad joint, frame or posture is a ConfigError saying which
    print(f"{robot.name}: {robot.nj} joints, {robot.mass:.1f} kg, CoM {robot.com_height:.3f} m above the soles")
    result = walk(WalkConfig(robot=PRESET, gait_overrides={"steps": args.steps}, simulator=args.sim), out_dir=args.out)
    s = result.summary
    print(f"{outcome(s)}: {s['steps_completed']}/{s['steps_planned']} steps, QP failures {s['qp_failures']}")
    raise SystemExit(walk_exit_status(s))
