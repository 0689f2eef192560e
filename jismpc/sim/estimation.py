"""CoM Kalman filter of paper Sect. VII: per axis a double integrator driven by the CoM
acceleration, corrected by the measured CoM position (and, optionally, velocity).

Per axis, with x = (p, p_dot) and the acceleration u held over dt:
    x_{k+1} = A x_k + B u_k + B w_k,   A = [[1, dt], [0, 1]],   B = (dt^2 / 2, dt),
where w_k ~ N(0, acc_noise^2) is the acceleration the model does not know (contacts, pushes),
so Q = acc_noise^2 B B^T. The three axes share the model and the noises, hence one 2x2
covariance P and one gain; the state is filtered as a (3, 2) array, one row per axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jismpc.errors import ConfigError

_POSITION = np.array([[1.0, 0.0]])
_POSITION_VELOCITY = np.eye(2)


@dataclass(frozen=True)
class KalmanConfig:
    """Sampling time [s], noise standard deviations and the covariance set by `reset`."""

    dt: float = 0.01
    acc_noise: float = 1.0  # m/s^2, unmodelled CoM acceleration
    pos_noise: float = 1e-3  # m, CoM position measurement
    vel_noise: float = 1e-2  # m/s, CoM velocity measurement (when one is given)
    initial_pos_std: float = 1e-3
    initial_vel_std: float = 0.1

    def __post_init__(self):
        for name in ("dt", "acc_noise", "pos_noise", "vel_noise", "initial_pos_std", "initial_vel_std"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"KalmanConfig.{name} must be a finite positive number, got {value!r}")


def _vector3(name: str, x) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.shape != (3,):
        raise ConfigError(f"{name} must have shape (3,), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ConfigError(f"{name} contains non-finite values")
    return x


class CoMKalmanFilter:
    """Double-integrator Kalman filter on the CoM, one 2-state filter per axis (x, y, z).

    x is (3, 2): one row (p, p_dot) per axis; P is the 2x2 covariance all axes share.
    """

    def __init__(self, config: KalmanConfig = KalmanConfig()):
        if not isinstance(config, KalmanConfig):
            raise ConfigError(f"config must be a KalmanConfig, got {type(config).__name__}")
        self.config = config
        dt = config.dt
        self.A = np.array([[1.0, dt], [0.0, 1.0]])
        self.B = np.array([dt * dt / 2, dt])
        self.Q = config.acc_noise**2 * np.outer(self.B, self.B)
        self._R_pos = np.array([[config.pos_noise**2]])
        self._R_pos_vel = np.diag([config.pos_noise**2, config.vel_noise**2])
        self.reset(np.zeros(3))

    def reset(self, p: np.ndarray, v: np.ndarray | None = None) -> None:
        """Restart from CoM position p and velocity v (default 0), with the configured covariance."""
        p = _vector3("p", p)
        v = np.zeros(3) if v is None else _vector3("v", v)
        self.x = np.stack([p, v], axis=1)
        self.P = np.diag([self.config.initial_pos_std**2, self.config.initial_vel_std**2])

    @property
    def p(self) -> np.ndarray:
        """Estimated CoM position (3,)."""
        return self.x[:, 0].copy()

    @property
    def v(self) -> np.ndarray:
        """Estimated CoM velocity (3,)."""
        return self.x[:, 1].copy()

    def predict(self, acc: np.ndarray) -> None:
        """Time update over dt with the CoM acceleration acc (3,) held constant."""
        acc = _vector3("acc", acc)
        self.x = self.x @ self.A.T + acc[:, None] * self.B
        self.P = self.A @ self.P @ self.A.T + self.Q

    def correct(self, p_meas: np.ndarray, v_meas: np.ndarray | None = None) -> None:
        """Measurement update (Joseph form) with the measured CoM position, and velocity if given."""
        z = _vector3("p_meas", p_meas)[:, None]
        H, R = _POSITION, self._R_pos
        if v_meas is not None:
            z = np.stack([z[:, 0], _vector3("v_meas", v_meas)], axis=1)
            H, R = _POSITION_VELOCITY, self._R_pos_vel
        S = H @ self.P @ H.T + R
        K = np.linalg.solve(S, H @ self.P).T  # P H^T S^-1 (P, S symmetric)
        self.x = self.x + (z - self.x @ H.T) @ K.T
        I_KH = np.eye(2) - K @ H
        self.P = I_KH @ self.P @ I_KH.T + K @ R @ K.T

    def update(
        self, p_meas: np.ndarray, acc: np.ndarray, v_meas: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """One filter step: predict with the acceleration applied over the last dt (what the
        controller commanded), correct with the new measurement; returns (p_est, v_est)."""
        self.predict(acc)
        self.correct(p_meas, v_meas)
        return self.p, self.v
