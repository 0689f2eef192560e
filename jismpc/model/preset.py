"""A robot preset as data: which URDF, which joints stay actuated, feet and soles, posture, weights
(:class:`RobotPreset`), and what a robot changes in a gait preset (:class:`GaitTuning`); validated on
construction. The built-in presets are in :mod:`jismpc.model.robots`."""

from __future__ import annotations

import numbers
from dataclasses import dataclass, field

import numpy as np

from jismpc.errors import ConfigError

_SEQUENCES = (
    "actuated_joints",
    "sole_offset",
    "right_sole_offset",
    "zmp_box",
    "balance_joints",
    "elbows",
    "package_dirs",
)  # fields stored as tuples (a list given is converted)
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
                raise ConfigError(
                    f"RobotPreset {self.name!r}: {name} must be a non-empty string, got {getattr(self, name)!r}"
                )
        strings = (
            ("actuated_joints", self.actuated_joints),
            ("balance_joints", self.balance_joints),
            ("elbows", self.elbows),
            ("package_dirs", self.package_dirs),
        )
        for what, names in strings:
            if not all(isinstance(n, str) and n for n in names):
                raise ConfigError(f"RobotPreset {self.name}: {what} must hold non-empty strings, got {names!r}")
        for what, values in (("posture", self.posture), ("joint_regulation", self.joint_regulation)):
            if not isinstance(values, dict) or not all(
                isinstance(k, str) and isinstance(v, numbers.Real) and np.isfinite(v) for k, v in values.items()
            ):
                raise ConfigError(
                    f"RobotPreset {self.name}: {what} must map joint names to finite numbers, got {values!r}"
                )
        if len(self.elbows) not in (0, 2):
            raise ConfigError(f"RobotPreset {self.name}: elbows must be () or (left, right), got {self.elbows!r}")
        if len(set(self.actuated_joints)) != len(self.actuated_joints) or not self.actuated_joints:
            raise ConfigError(f"RobotPreset {self.name}: actuated_joints must be non-empty and unique")
        if not (self.sole_length > 0 and self.sole_width > 0):
            raise ConfigError(f"RobotPreset {self.name}: sole_length and sole_width must be > 0")
        for what in ("sole_offset", "right_sole_offset"):
            offset = getattr(self, what)
            if offset is not None and not (
                len(offset) == 3 and all(isinstance(x, numbers.Real) for x in offset) and np.all(np.isfinite(offset))
            ):
                raise ConfigError(f"RobotPreset {self.name}: {what} must be a finite 3-vector (m), got {offset!r}")
        if (
            len(self.zmp_box) != 2
            or not all(isinstance(x, numbers.Real) and np.isfinite(x) for x in self.zmp_box)
            or min(self.zmp_box) <= 0
        ):
            raise ConfigError(f"RobotPreset {self.name}: zmp_box must be two positive sizes (x, y)")
        if (
            self.zmp_box[0] + 2 * self.zmp_margin > self.sole_length + 1e-12
            or self.zmp_box[1] + 2 * self.zmp_margin > self.sole_width + 1e-12
        ):
            raise ConfigError(
                f"RobotPreset {self.name}: zmp_box {self.zmp_box} does not fit in the sole "
                f"({self.sole_length} x {self.sole_width}) with margin {self.zmp_margin}"
            )
        for what, names in (
            ("joint_regulation", self.joint_regulation),
            ("balance_joints", self.balance_joints),
            ("elbows", self.elbows),
        ):
            unknown = sorted(set(names) - set(self.actuated_joints))
            if unknown:
                raise ConfigError(
                    f"RobotPreset {self.name}: {what} names non-actuated joints {unknown}; "
                    f"valid: {list(self.actuated_joints)}"
                )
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
