"""Pure-NumPy twin of the C++ core: the condensed prediction model of JIS-MPC.

Every function here has a C++ counterpart in ``csrc/`` (wrapped by :mod:`jismpc._core`)
with the same name, arguments and results; the tests require both to agree to 1e-10.
Notation follows the paper (Belvedere et al., Sect. III-VI): ``C`` control steps of
length ``delta``, ``eta = sqrt(g / z_c)``. Per-step quantities are stacked along the
first axis: ``J[i]`` is the task Jacobian at step ``k + i`` of the auxiliary trajectory,
``d[i]`` its drift ``J̇ ν̄`` (the task acceleration at zero generalized acceleration).

A *kernel* ``K`` is a ``C x C`` lower-triangular matrix that maps the per-step task
accelerations ``(r̈^k .. r̈^{k+C-1})`` to a predicted sequence: ``Psi`` (positions at
``k+1..k+C``), ``Psi_v`` (velocities), ``M`` (ZMP at ``k..k+C-1``) or any linear
combination. Condensing a task means replacing ``r̈^i = J[i] ν̇^i + d[i]``.
"""

from __future__ import annotations

import numpy as np

GRAVITY = 9.81


def prediction_matrices(C: int, delta: float) -> tuple[np.ndarray, np.ndarray]:
    """``Psi`` and ``Psi_v`` of (8): positions/velocities at k+1..k+C from accelerations at k..k+C-1."""
    a = np.arange(C)[:, None]
    i = np.arange(C)[None, :]
    lower = i <= a
    Psi = np.where(lower, delta**2 * (a - i + 0.5), 0.0)
    Psi_v = np.where(lower, delta, 0.0)
    return Psi, Psi_v


def free_evolution(r0: np.ndarray, rd0: np.ndarray, C: int, delta: float) -> tuple[np.ndarray, np.ndarray]:
    """``psi_r^k`` of (8): positions (C, m) and velocities (C, m) at k+1..k+C with zero acceleration."""
    steps = delta * np.arange(1, C + 1)[:, None]
    return r0[None, :] + steps * rd0[None, :], np.repeat(rd0[None, :], C, axis=0)


def zmp_matrix(C: int, delta: float, eta: float) -> np.ndarray:
    """``M`` of (11): ZMP at k..k+C-1 from CoM accelerations (lower triangular, -1/eta^2 diagonal)."""
    Psi, _ = prediction_matrices(C, delta)
    M = -np.eye(C) / eta**2
    M[1:, :] += Psi[:-1, :]
    return M


def zmp_free(x0: float, xd0: float, C: int, delta: float) -> np.ndarray:
    """``mu_x^k`` of (11): CoM positions at k..k+C-1 under zero acceleration."""
    return x0 + delta * np.arange(C) * xd0


def angular_momentum_zmp_gains(mass: float) -> tuple[float, float]:
    """Diagonal gains of ``M_lx = +I/(mg)`` and ``M_ly = -I/(mg)`` in (11) (docs/design.md, "Corrections")."""
    return 1.0 / (mass * GRAVITY), -1.0 / (mass * GRAVITY)


def dcm_row(C: int, delta: float, eta: float) -> np.ndarray:
    """``Phi_u`` of (15): the last row of the DCM prediction, x_u^{k+C} from CoM accelerations."""
    i = np.arange(C)
    return delta**2 * (C - i - 0.5) + delta / eta


def dcm_free(x0: float, xd0: float, C: int, delta: float, eta: float) -> float:
    """``phi_x^k`` of (15): x_c^k + (1/eta + C delta) xdot_c^k."""
    return x0 + (1.0 / eta + C * delta) * xd0


def anticipative_tail(z_ref: np.ndarray, C: int, H: int, delta: float, eta: float) -> float:
    """``x~_u^{k+C}`` of (14) from ZMP reference samples at k+C..k+H (the form of docs/design.md, "Corrections")."""
    if z_ref.shape != (H - C + 1,):
        raise ValueError(f"z_ref: expected shape ({H - C + 1},), got {z_ref.shape}")
    decay = np.exp(-eta * delta * np.arange(H - C))
    return (1.0 - np.exp(-eta * delta)) * decay @ z_ref[:-1] + np.exp(-eta * (H - C) * delta) * z_ref[-1]


def dcm_zmp_weights(Phi_u: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``y = M^{-T} Phi_u^T``, so that ``Phi_u M^{-1} b = y @ b`` (one triangular solve, no inverse)."""
    return _solve_upper(M.T, Phi_u)


def feasibility_bounds(
    Phi_u: np.ndarray, M: np.ndarray, xu_tail: np.ndarray, Xz_min: np.ndarray, Xz_max: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(18) and its center (docs/design.md), batched: rows of ``Xz_min/Xz_max`` (N, C), ``xu_tail`` (N,).

    Returns ``(f_min, f_max, f_center)``, each (N,).
    """
    y = dcm_zmp_weights(Phi_u, M)
    f_min = xu_tail - Xz_min @ y
    f_max = xu_tail - Xz_max @ y
    return f_min, f_max, 0.5 * (f_min + f_max)


def feasibility_state_map(Phi_u: np.ndarray, M: np.ndarray, C: int, delta: float, eta: float) -> tuple[float, float]:
    """``f = a x_c + b xdot_c``: the linear map of Sect. VI-A, f^k = phi^k - Phi_u M^{-1} mu^k."""
    y = dcm_zmp_weights(Phi_u, M)
    a = 1.0 - y.sum()
    b = 1.0 / eta + C * delta - delta * (np.arange(C) @ y)
    return float(a), float(b)


def condense(K: np.ndarray, J: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Dense ``P`` (C*m, C*nv) and ``p`` (C*m,) with ``R = P w + p`` for ``r̈^i = J[i] ν̇^i + d[i]``.

    Block (a, i) of ``P`` is ``K[a, i] J[i]``; ``p[a] = sum_i K[a, i] d[i]`` (the free-evolution
    term of the task's own initial state is added by the caller).
    """
    C, m, nv = J.shape
    P = (K[:, None, :, None] * J.transpose(1, 0, 2)[None, :, :, :]).reshape(C * m, C * nv)
    p = (K @ d).reshape(C * m)
    return P, p


def accumulate_lsq(
    K: np.ndarray,
    J: np.ndarray,
    d: np.ndarray,
    e0: np.ndarray,
    W: np.ndarray,
    H: np.ndarray,
    g: np.ndarray,
) -> None:
    """Add ``sum_a ||R_a - r_d,a||^2_{W_a}`` to the QP: ``H += P^T W P``, ``g += P^T W (p + e0)``.

    ``e0`` (C, m) is the task's free evolution minus its target, ``W`` (C, m) diagonal weights.
    The cost is ``1/2 w^T H w + g^T w`` up to a constant when H and g start at zero and the
    caller multiplies by 2 (OSQP's convention); here the exact Gauss-Newton terms are added.
    """
    P, p = condense(K, J, d)
    Wf = W.reshape(-1)
    H += P.T @ (Wf[:, None] * P)
    g += P.T @ (Wf * (p + e0.reshape(-1)))


def _solve_upper(U: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Back substitution for an upper-triangular ``U`` (kept explicit: the core does the same)."""
    n = b.shape[0]
    x = np.zeros(n)
    for r in range(n - 1, -1, -1):
        x[r] = (b[r] - U[r, r + 1 :] @ x[r + 1 :]) / U[r, r]
    return x
