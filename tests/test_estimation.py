"""CoM Kalman filter on synthetic double-integrator trajectories."""

from __future__ import annotations

import numpy as np
import pytest

from jismpc.errors import ConfigError
from jismpc.sim.estimation import CoMKalmanFilter, KalmanConfig

DT = 0.01


def trajectory(steps: int, acc_noise: float, seed: int):
    """True CoM positions/velocities of x+ = A x + B (u + w), the known inputs u, the unknown w."""
    rng = np.random.default_rng(seed)
    u = np.cumsum(rng.normal(scale=0.3, size=(steps, 3)), axis=0) * 0.1  # smooth commanded accelerations
    w = rng.normal(scale=acc_noise, size=(steps, 3)) if acc_noise > 0 else np.zeros((steps, 3))
    p, v = np.zeros((steps + 1, 3)), np.zeros((steps + 1, 3))
    p[0], v[0] = [0.01, -0.02, 0.7], [0.1, 0.0, -0.05]
    for k in range(steps):
        a = u[k] + w[k]
        p[k + 1] = p[k] + DT * v[k] + DT**2 / 2 * a
        v[k + 1] = v[k] + DT * a
    return p, v, u


def run(kf: CoMKalmanFilter, p_meas: np.ndarray, u: np.ndarray, v_meas: np.ndarray | None = None):
    out = [kf.update(p_meas[k + 1], u[k], None if v_meas is None else v_meas[k + 1]) for k in range(len(u))]
    return np.array([o[0] for o in out]), np.array([o[1] for o in out])


def test_exact_without_noise():
    p, v, u = trajectory(500, 0.0, seed=0)
    kf = CoMKalmanFilter(KalmanConfig(dt=DT))
    kf.reset(p[0], v[0])
    p_est, v_est = run(kf, p, u)
    np.testing.assert_allclose(p_est, p[1:], atol=1e-12)
    np.testing.assert_allclose(v_est, v[1:], atol=1e-10)


def test_converges_from_a_wrong_initial_velocity_with_exact_measurements():
    p, v, u = trajectory(300, 0.0, seed=1)
    kf = CoMKalmanFilter(KalmanConfig(dt=DT))
    kf.reset(p[0], v[0] + [0.3, -0.3, 0.2])
    p_est, v_est = run(kf, p, u)
    assert np.abs(v_est[-1] - v[-1]).max() < 1e-4
    assert np.abs(v_est[-1] - v[-1]).max() < 1e-3 * np.abs(v_est[0] - v[1]).max()


def test_noisy_measurements_are_filtered_and_the_covariance_is_consistent():
    sigma_p, sigma_a = 5e-3, 0.5
    config = KalmanConfig(dt=DT, acc_noise=sigma_a, pos_noise=sigma_p)
    p, v, u = trajectory(3000, sigma_a, seed=2)
    rng = np.random.default_rng(3)
    p_meas = p + rng.normal(scale=sigma_p, size=p.shape)
    kf = CoMKalmanFilter(config)
    kf.reset(p_meas[0], np.zeros(3))
    errors, nees = [], []
    for k in range(len(u)):
        p_est, v_est = kf.update(p_meas[k + 1], u[k])
        e = np.stack([p_est - p[k + 1], v_est - v[k + 1]], axis=1)
        errors.append(e)
        nees.append(np.einsum("ai,ij,aj->a", e, np.linalg.inv(kf.P), e))
    errors, nees = np.array(errors[200:]), np.array(nees[200:])
    rms_p = np.sqrt(np.mean(errors[..., 0] ** 2))
    rms_v = np.sqrt(np.mean(errors[..., 1] ** 2))
    assert rms_p < 0.5 * sigma_p
    assert rms_v < 0.1 * np.sqrt(2) * sigma_p / DT  # far below differentiating the measurements
    assert 1.6 < nees.mean() < 2.4  # chi-square with 2 dof: the reported covariance is the real one


def test_velocity_measurement_reduces_the_velocity_error():
    sigma_p, sigma_v, sigma_a = 5e-3, 1e-2, 0.5
    config = KalmanConfig(dt=DT, acc_noise=sigma_a, pos_noise=sigma_p, vel_noise=sigma_v)
    p, v, u = trajectory(2000, sigma_a, seed=4)
    rng = np.random.default_rng(5)
    p_meas = p + rng.normal(scale=sigma_p, size=p.shape)
    v_meas = v + rng.normal(scale=sigma_v, size=v.shape)
    errors = []
    for with_velocity in (False, True):
        kf = CoMKalmanFilter(config)
        kf.reset(p_meas[0])
        _, v_est = run(kf, p_meas, u, v_meas if with_velocity else None)
        errors.append(np.sqrt(np.mean((v_est[200:] - v[201:]) ** 2)))
    assert errors[1] < 0.7 * errors[0]
    assert errors[1] < sigma_v


def test_bad_shapes_and_values_raise_config_error():
    kf = CoMKalmanFilter()
    with pytest.raises(ConfigError, match="p"):
        kf.reset(np.zeros(2))
    with pytest.raises(ConfigError, match="acc"):
        kf.update(np.zeros(3), np.zeros(4))
    with pytest.raises(ConfigError, match="p_meas"):
        kf.update(np.zeros((3, 1)), np.zeros(3))
    with pytest.raises(ConfigError, match="p_meas"):
        kf.update(np.array([0.0, np.nan, 0.0]), np.zeros(3))
    with pytest.raises(ConfigError, match="v_meas"):
        kf.update(np.zeros(3), np.zeros(3), v_meas=np.zeros(6))
    with pytest.raises(ConfigError, match="dt"):
        KalmanConfig(dt=0.0)
    with pytest.raises(ConfigError, match="pos_noise"):
        KalmanConfig(pos_noise=-1.0)
