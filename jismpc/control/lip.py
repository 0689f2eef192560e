"""The LIP MPC of the IS-MPC baseline (Scianca et al., T-RO 2020): per axis the third-order LIP at constant CoM
height, state ``(x_c, xdot_c, x_z)``, input the ZMP velocity, the ZMP in the plan's moving box and the stability
constraint with JIS-MPC's anticipative tail; one OSQP QP, set up once, values updated in place."""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType

import numpy as np
import scipy.linalg

from jismpc.control.feasibility import CentroidalFeasibility, FeasibilityRegion
from jismpc.control.qp import QP, OSQPSettings, OSQPSolver, QPSolution
from jismpc.control.zmp_rows import turned_box_rows
from jismpc.plan.footstep_plan import FootstepPlan
from jismpc.reference import GRAVITY


def lip_discretization(eta: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ``(A_d, B_d)`` of the LIP ``xddot_c = eta^2 (x_c - x_z)``, ``xdot_z = u`` over ``dt``.

    ``e = x_c - x_z`` obeys ``e'' = eta^2 e`` with ``e' = xdot_c - u``: the hyperbolic closed form.
    """
    ch, sh = np.cosh(eta * dt), np.sinh(eta * dt)
    A = np.array([[ch, sh / eta, 1.0 - ch], [eta * sh, ch, -eta * sh], [0.0, 0.0, 1.0]])
    B = np.array([dt - sh / eta, 1.0 - ch, dt])
    return A, B


@dataclass(frozen=True)
class LIPHorizon:
    """The LIP prediction over one horizon and the plan sampled on it (per-axis arrays: columns x, y).

    The samples ``times`` are the next C points of the global grid ``n delta``: the first interval
    ``tau[0]`` shrinks from delta to control_dt between grid points, so the previous solution stays
    representable as time advances, and the ZMP (linear between samples) stays in the box (linear
    between the plan's phase changes, on the grid for the preset gaits) at every instant, not only
    at the samples.
    """

    times: np.ndarray  # (C,) t_{k+1}..t_{k+C}
    tau: np.ndarray  # (C,) interval lengths
    phi: np.ndarray  # (3,) x_u^{k+C} = phi @ s^k + Phi_U @ U
    Phi_U: np.ndarray  # (C,)
    D: np.ndarray  # (C, C) ZMP at the samples = x_z^k + D @ U
    y: np.ndarray  # (C,) > 0: Phi_U @ U = -y @ (Z - x_z^k)
    lo: np.ndarray  # (C, 2) moving box at the samples
    hi: np.ndarray
    center: np.ndarray
    tail: np.ndarray  # (2,) anticipative tail x~_u^{k+C} (14)
    box: tuple  # (psi, lo, hi) at the samples: the box turned with the feet (FootstepPlan.zmp_box_turned)


@dataclass
class LIPSolution:
    """ZMP velocities ``U`` (C, 2) (columns x, y) and how OSQP found them."""

    U: np.ndarray
    sol: QPSolution
    qp: QP


class LIPMPC:
    """The LIP IS-MPC QP over ZMP velocities ``(u_x^k..u_x^{k+C-1}, u_y^k..u_y^{k+C-1})``.

    Cost ``sum_i tau_i / delta (w_zmp_vel u_i^2 + w_zmp (x_z^{i+1} - center^{i+1})^2)`` per axis;
    constraints: stability ``x_u^{k+C} = x~_u^{k+C}`` (2 rows), ZMP in the box turned with the feet at the
    samples (2C: along the box's x axis, then its y).
    """

    def __init__(
        self,
        C: int,
        H: int,
        delta: float,
        com_height: float,
        w_zmp_vel: float = 1.0,
        w_zmp: float = 100.0,
        kernels: ModuleType | None = None,  # the C++ core (None) or its NumPy twin (jismpc.reference)
        osqp: OSQPSettings = OSQPSettings(),
    ):
        self.feas = CentroidalFeasibility(C, H, delta, com_height, kernels)
        self.C, self.H, self.delta = C, H, float(delta)
        self.eta = float(np.sqrt(GRAVITY / com_height))
        self.w_zmp_vel, self.w_zmp = w_zmp_vel, w_zmp
        A_d, self._B_d = lip_discretization(self.eta, self.delta)
        self._powers = [np.linalg.matrix_power(A_d, i) for i in range(C)]
        self.blocks = {"stability": (0, 2), "zmp": (2, 2 + 2 * C)}
        lower = np.tril(np.ones((C, C), dtype=bool))
        # the turned box's rows mix the axes (both blocks lower-triangular): a fixed pattern for any plan
        mask = np.vstack(
            [np.kron(np.eye(2, dtype=bool), np.ones((1, C), dtype=bool)), np.kron(np.ones((2, 2), dtype=bool), lower)]
        )
        self._solver = OSQPSolver(2 * C, mask, osqp)
        self._y_dual: np.ndarray | None = None

    def grid_index(self, t: float) -> int:
        """Index n of the grid interval [n delta, (n+1) delta) that holds t."""
        return int(np.floor(t / self.delta + 1e-9))

    def horizon(self, plan: FootstepPlan, t: float) -> LIPHorizon:
        """The LIP model condensed on the grid after ``t``, and the plan's box and tail on it."""
        C, delta = self.C, self.delta
        times = delta * (self.grid_index(t) + 1 + np.arange(C))
        tau = np.diff(np.concatenate([[t], times]))
        A_0, B_0 = lip_discretization(self.eta, tau[0])
        r_u = np.array([1.0, 1.0 / self.eta, 0.0])  # x_u = x_c + xdot_c / eta (13)
        phi = r_u @ self._powers[C - 1] @ A_0
        Phi_U = np.array([r_u @ self._powers[C - 1 - j] @ (B_0 if j == 0 else self._B_d) for j in range(C)])
        D = np.tril(np.ones((C, C))) * tau[None, :]
        y = -scipy.linalg.solve_triangular(D.T, Phi_U, lower=False)
        lo, hi = plan.zmp_box(times)
        z_tail = plan.zmp_reference(times[-1] + delta * np.arange(self.H - C + 1))
        z_ref = plan.zmp_reference(times)
        return LIPHorizon(
            times,
            tau,
            phi,
            Phi_U,
            D,
            y,
            lo,
            hi,
            z_ref,
            self.feas.tail_weights @ z_tail,
            plan.zmp_box_turned(times, z_ref),
        )

    def region(self, s0: np.ndarray, hz: LIPHorizon) -> tuple[np.ndarray, FeasibilityRegion]:
        """The DCM ``x_u^k`` (2,) and the LIP problem's feasibility region, an interval per axis.

        The LIP counterpart of Proposition 1: stability and ZMP constraints admit a solution iff
        ``y @ lo <= phi s^k + (sum y) x_z^k - x~_u^{k+C} <= y @ hi``, and since
        ``phi s^k = e^{eta T} x_u^k + phi_z x_z^k`` this bounds the current DCM.
        """
        x_u = s0[0] + s0[1] / self.eta
        shift = hz.tail - (hz.phi[2] + hz.y.sum()) * s0[2]
        return x_u, FeasibilityRegion((shift + hz.y @ hz.lo) / hz.phi[0], (shift + hz.y @ hz.hi) / hz.phi[0])

    def qp(self, s0: np.ndarray, hz: LIPHorizon) -> QP:
        """The QP from the LIP state ``s0`` (3, 2): rows x_c, xdot_c, x_z; columns x, y."""
        w = hz.tau / self.delta
        I2 = np.eye(2)
        P = np.kron(I2, self.w_zmp_vel * np.diag(w) + self.w_zmp * hz.D.T @ (w[:, None] * hz.D))
        z0 = s0[2]
        g = self.w_zmp * np.concatenate([hz.D.T @ (w * (z0[j] - hz.center[:, j])) for j in range(2)])
        A_z, lo_z, hi_z = turned_box_rows(np.kron(I2, hz.D), np.repeat(z0, self.C), hz.box)  # Z = x_z^k + D U
        A = np.vstack([np.kron(I2, hz.Phi_U[None, :]), A_z])
        eq = hz.tail - hz.phi @ s0
        lo = np.concatenate([eq, lo_z])
        hi = np.concatenate([eq, hi_z])
        names = tuple(self.blocks)
        return QP(P, g, A, lo, hi, names, tuple(self.blocks[n] for n in names))

    def solve(self, s0: np.ndarray, hz: LIPHorizon, U_guess: np.ndarray) -> LIPSolution:
        """Solve from ``s0``, warm-started at ``U_guess`` (C, 2), which is kept when OSQP fails."""
        qp = self.qp(s0, hz)
        sol = self._solver.solve(qp, U_guess.T.reshape(-1), self._y_dual)
        self._y_dual = sol.y if sol.ok else None
        return LIPSolution(sol.x.reshape(2, self.C).T if sol.ok else U_guess, sol, qp)

    def advance(self, s0: np.ndarray, hz: LIPHorizon, U: np.ndarray, dt: float) -> np.ndarray:
        """LIP state (3, 2) after ``dt`` under the piecewise-constant ZMP velocities ``U``."""
        s, i, left = s0.copy(), 0, dt
        while left > 1e-12 and i < self.C:
            h = min(left, hz.tau[i])
            A, B = lip_discretization(self.eta, h)
            s = A @ s + np.outer(B, U[i])
            left -= h
            i += 1
        return s
