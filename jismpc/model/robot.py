"""Robot model layer: a reduced Pinocchio model from example-robot-data, its task frames, and
the quantities the MPC linearizes along its trajectory (paper Sect. III)."""

from __future__ import annotations

import importlib.metadata
import pathlib
import re
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from jismpc.checks import finite_vector
from jismpc.errors import ConfigError
from jismpc.model.preset import GaitTuning, RobotPreset  # noqa: F401  (re-exported: the model's data)
from jismpc.model.robots import ROBOTS  # noqa: F401  (re-exported)

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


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
        raise ConfigError(
            f"preset {preset.name}: URDF {preset.urdf!r} not found in example-robot-data's "
            f"{robots}; a URDF of your own: give its absolute path"
        )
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
        self.package_dirs = [str(pathlib.Path(d).expanduser()) for d in self.preset.package_dirs] + [
            str(self.package_dir)
        ]
        try:
            full = pin.buildModelFromUrdf(str(self.urdf_path), pin.JointModelFreeFlyer())
        except (RuntimeError, ValueError) as exc:
            raise ConfigError(
                f"preset {self.name}: Pinocchio cannot read the URDF {self.urdf_path}: {str(exc).strip()}"
            ) from None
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
            [self.preset.joint_regulation.get(n, 0.0) for n in self.joint_names], dtype=np.float64
        )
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
        raise ConfigError(
            f"preset {self.name}: balance_joints {self.preset.balance_joints} cannot make the "
            f"soles flat with the CoM over them from this posture (residual {np.linalg.norm(r):.2e})"
        )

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
        return {
            tag: (placement.translation.copy(), placement.rotation.copy())
            for tag, fid in (("lf", self._lf_id), ("rf", self._rf_id))
            for placement in [pin.updateFramePlacement(self.model, self.data, fid)]
        }

    def linearize(self, qs: np.ndarray, vs: np.ndarray) -> Linearization:
        """Per sample: r, J_r and J̇_r ν̄ of CoM, soles and torso; l, A_l and Ȧ_l ν̄ (paper (4)-(9))."""
        qs, vs = self._samples(qs, vs)
        N, nv = qs.shape[0], self.nv
        vec, rot, jac6, jac3 = (N, 3), (N, 3, 3), (N, 6, nv), (N, 3, nv)
        arrays = dict(
            com=vec,
            com_vel=vec,
            J_com=jac3,
            d_com=vec,
            torso_rot=rot,
            J_torso=jac3,
            d_torso=vec,
            l=vec,
            A_l=jac3,
            d_l=vec,
            lf_pos=vec,
            lf_rot=rot,
            lf_J=jac6,
            lf_d=(N, 6),
            rf_pos=vec,
            rf_rot=rot,
            rf_J=jac6,
            rf_d=(N, 6),
        )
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
        for pos, R, J, d, fid in (
            (lin.lf_pos, lin.lf_rot, lin.lf_J, lin.lf_d, self._lf_id),
            (lin.rf_pos, lin.rf_rot, lin.rf_J, lin.rf_d, self._rf_id),
        ):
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
