"""The C++ core against its NumPy twin (1e-10) and against the physics it encodes."""

from __future__ import annotations

import itertools
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from jismpc import _core as core
from jismpc import reference as ref
from jismpc.errors import ConfigError, CoreError

TOL = 1e-10
STEPS = (1, 2, 5, 10, 16)
TASKS = list(itertools.product(STEPS, (1, 3, 6), (7, 26)))
DELTA, ETA = 0.1, np.sqrt(9.81 / 0.75)


def rng(*key: int) -> np.random.Generator:
    return np.random.default_rng(list(key))


def random_task(C: int, m: int, nv: int, seed: int = 0):
    """A lower-triangular kernel (a combination of Psi, Psi_v and M), Jacobians, drifts, e0, W."""
    r = rng(C, m, nv, seed)
    Psi, Psi_v = core.prediction_matrices(C, DELTA)
    K = r.normal() * Psi + r.normal() * Psi_v + r.normal() * core.zmp_matrix(C, DELTA, ETA)
    J = r.normal(size=(C, m, nv))
    J[:, :, r.random(nv) < 0.3] = 0.0  # Jacobians have zero columns (joints that do not move the task)
    J[r.random(J.shape) < 0.2] = 0.0  # ... and scattered zeros
    return K, J, r.normal(size=(C, m)), r.normal(size=(C, m)), r.uniform(0.1, 10.0, size=(C, m))


def close(a, b) -> bool:
    return np.allclose(a, b, rtol=0.0, atol=TOL * max(1.0, np.max(np.abs(b))))


# --- equality with the reference ----------------------------------------------------------------


@pytest.mark.parametrize("C", STEPS)
def test_prediction_functions_match_reference(C):
    r = rng(C)
    delta, eta = r.uniform(0.01, 0.2), r.uniform(2.0, 5.0)
    x0, xd0 = r.normal(size=2)
    for got, want in zip(core.prediction_matrices(C, delta), ref.prediction_matrices(C, delta)):
        assert close(got, want)
    assert close(core.zmp_matrix(C, delta, eta), ref.zmp_matrix(C, delta, eta))
    assert close(core.zmp_free(x0, xd0, C, delta), ref.zmp_free(x0, xd0, C, delta))
    assert close(core.dcm_row(C, delta, eta), ref.dcm_row(C, delta, eta))
    assert close(core.dcm_free(x0, xd0, C, delta, eta), ref.dcm_free(x0, xd0, C, delta, eta))
    for m in (1, 3, 6):
        r0, rd0 = r.normal(size=m), r.normal(size=m)
        for got, want in zip(core.free_evolution(r0, rd0, C, delta), ref.free_evolution(r0, rd0, C, delta)):
            assert close(got, want)
    for H in (C, C + 1, C + 10):
        z_ref = r.normal(size=H - C + 1)
        assert close(core.anticipative_tail(z_ref, C, H, delta, eta), ref.anticipative_tail(z_ref, C, H, delta, eta))


@pytest.mark.parametrize("C", STEPS)
def test_feasibility_functions_match_reference(C):
    r = rng(C, 1)
    delta, eta, N = r.uniform(0.01, 0.2), r.uniform(2.0, 5.0), 7
    Phi_u, M = ref.dcm_row(C, delta, eta), ref.zmp_matrix(C, delta, eta)  # C-ordered: the copy path
    assert close(core.dcm_zmp_weights(Phi_u, M), ref.dcm_zmp_weights(Phi_u, M))
    xu, lo = r.normal(size=N), r.normal(size=(N, C))
    hi = lo + r.uniform(0.0, 0.2, size=(N, C))
    for got, want in zip(core.feasibility_bounds(Phi_u, M, xu, lo, hi), ref.feasibility_bounds(Phi_u, M, xu, lo, hi)):
        assert close(got, want)
    got = core.feasibility_state_map(Phi_u, M, C, delta, eta)
    assert close(np.array(got), np.array(ref.feasibility_state_map(Phi_u, M, C, delta, eta)))


@pytest.mark.parametrize("C, m, nv", TASKS)
def test_condense_and_accumulate_match_reference(C, m, nv):
    K, J, d, e0, W = random_task(C, m, nv)
    P, p = core.condense(K, J, d)
    P_ref, p_ref = ref.condense(K, J, d)
    assert close(P, P_ref) and close(p, p_ref)
    H0 = rng(C, m, nv, 2).normal(size=(C * nv, C * nv))
    H0 = H0 + H0.T
    g0 = rng(C, m, nv, 3).normal(size=C * nv)
    H, g, H_ref, g_ref = H0.copy(), g0.copy(), H0.copy(), g0.copy()
    core.accumulate_lsq(K, J, d, e0, W, H, g)
    ref.accumulate_lsq(K, J, d, e0, W, H_ref, g_ref)
    assert close(H, H_ref) and close(g, g_ref)
    # ... and the same as forming P explicitly from the core's own condense.
    Wf = W.reshape(-1)
    assert close(H - H0, P.T @ (Wf[:, None] * P))
    assert close(g - g0, P.T @ (Wf * (p + e0.reshape(-1))))


# --- physics and structure ----------------------------------------------------------------------


@pytest.mark.parametrize("C", STEPS)
def test_kernels_integrate_the_double_integrator(C):
    """Psi, Psi_v, M, mu, Phi_u, phi against a step-by-step simulation with piecewise-constant input."""
    r = rng(C, 4)
    delta, eta = r.uniform(0.01, 0.2), r.uniform(2.0, 5.0)
    x0, xd0, acc = r.normal(), r.normal(), r.normal(size=C)
    x, xd = np.empty(C + 1), np.empty(C + 1)
    x[0], xd[0] = x0, xd0
    for i in range(C):
        x[i + 1] = x[i] + delta * xd[i] + 0.5 * delta**2 * acc[i]
        xd[i + 1] = xd[i] + delta * acc[i]
    Psi, Psi_v = core.prediction_matrices(C, delta)
    pos, vel = core.free_evolution(np.array([x0]), np.array([xd0]), C, delta)
    assert close(Psi @ acc + pos[:, 0], x[1:]) and close(Psi_v @ acc + vel[:, 0], xd[1:])
    zmp = x[:-1] - acc / eta**2
    assert close(core.zmp_matrix(C, delta, eta) @ acc + core.zmp_free(x0, xd0, C, delta), zmp)
    dcm = x[C] + xd[C] / eta
    assert close(core.dcm_row(C, delta, eta) @ acc + core.dcm_free(x0, xd0, C, delta, eta), np.array(dcm))


@pytest.mark.parametrize("C", STEPS)
def test_kernel_structure(C):
    """-M is a nonsingular M-matrix (-M^{-1} >= 0); Psi is lower triangular, positive on and below the diagonal."""
    M = core.zmp_matrix(C, DELTA, ETA)
    lower = np.tril(np.ones((C, C), dtype=bool), -1)
    assert np.all(np.triu(M, 1) == 0.0) and np.all(np.diag(M) < 0.0) and np.all(M[lower] >= 0.0)
    assert np.all(-np.linalg.inv(M) >= -TOL)
    Psi, Psi_v = core.prediction_matrices(C, DELTA)
    on_or_below = np.tril(np.ones((C, C), dtype=bool))
    assert np.all(Psi[on_or_below] > 0.0) and np.all(Psi[~on_or_below] == 0.0)
    assert np.all(Psi_v[on_or_below] == DELTA) and np.all(Psi_v[~on_or_below] == 0.0)
    # Phi_u M^{-1} < 0 entrywise: the DCM weights y are negative.
    assert np.all(core.dcm_zmp_weights(core.dcm_row(C, DELTA, ETA), M) < 0.0)


@pytest.mark.parametrize("C, H", [(1, 1), (2, 5), (10, 20), (16, 40)])
def test_anticipative_tail_is_the_integral_14(C, H):
    """(14) for a piecewise-constant ZMP reference held after k+H; a constant reference gives itself."""
    r = rng(C, H)
    z_ref = r.normal(size=H - C + 1)
    assert core.anticipative_tail(np.full(H - C + 1, 0.37), C, H, DELTA, ETA) == pytest.approx(0.37, abs=1e-14)

    def zmp(s: float) -> float:  # s: time since t_{k+C}
        return z_ref[min(int(s / DELTA), H - C)]

    end = (H - C) * DELTA
    pieces = [quad(lambda s: ETA * np.exp(-ETA * s) * zmp(s), j * DELTA, (j + 1) * DELTA)[0] for j in range(H - C)]
    integral = sum(pieces) + np.exp(-ETA * end) * z_ref[-1]
    assert core.anticipative_tail(z_ref, C, H, DELTA, ETA) == pytest.approx(integral, abs=1e-9)


@settings(max_examples=30, deadline=None)
@given(
    C=st.integers(1, 16),
    delta=st.floats(0.02, 0.2),
    height=st.floats(0.3, 1.2),
    seed=st.integers(0, 2**16),
)
def test_feasibility_region_matches_the_constraints(C, delta, height, seed):
    """With ZMP exactly Xz, the CoM accelerations M^{-1}(Xz - mu) give the DCM x_u^{k+C} of (15);
    taking that DCM as the tail, f = a x_c + b xdot_c must equal f_min = f_max of (18)."""
    eta = np.sqrt(9.81 / height)
    r = rng(seed)
    x0, xd0 = r.normal(size=2)
    Xz = r.normal(size=C)
    M, Phi_u = core.zmp_matrix(C, delta, eta), core.dcm_row(C, delta, eta)
    acc = np.linalg.solve(M, Xz - core.zmp_free(x0, xd0, C, delta))
    xu_tail = np.array([Phi_u @ acc + core.dcm_free(x0, xd0, C, delta, eta)])
    a, b = core.feasibility_state_map(Phi_u, M, C, delta, eta)
    f_min, f_max, f_center = core.feasibility_bounds(Phi_u, M, xu_tail, Xz[None, :], Xz[None, :] + 0.1)
    assert f_min[0] == pytest.approx(a * x0 + b * xd0, abs=1e-8 * (1 + abs(xu_tail[0])))
    assert f_min[0] < f_center[0] < f_max[0]  # a wider ZMP box moves f_max up (y < 0)


@pytest.mark.parametrize("C, m, nv", [(1, 1, 7), (5, 3, 7), (10, 6, 26), (16, 3, 26)])
def test_accumulated_quadratic_is_the_least_squares_cost(C, m, nv):
    """cost(w) - cost(0) = 1/2 w^T H w + g^T w exactly, H stays exactly symmetric, and the minimizer of
    two accumulated tasks plus lambda I equals lstsq of the stacked weighted residuals."""
    n = C * nv
    lam = 1e-3
    H, g = lam * np.eye(n), np.zeros(n)
    rows, rhs = [np.sqrt(lam) * np.eye(n)], [np.zeros(n)]
    for seed in (0, 1):
        K, J, d, e0, W = random_task(C, m, nv, seed)
        H_task, g_task = np.zeros((n, n)), np.zeros(n)
        core.accumulate_lsq(K, J, d, e0, W, H_task, g_task)
        core.accumulate_lsq(K, J, d, e0, W, H, g)
        P, p = core.condense(K, J, d)
        sw = np.sqrt(W.reshape(-1))

        def cost(w, P=P, p=p, e0=e0, sw=sw):
            return 0.5 * np.sum((sw * (P @ w + p + e0.reshape(-1))) ** 2)

        w = rng(C, m, nv, seed, 5).normal(size=n)
        assert cost(w) - cost(0 * w) == pytest.approx(0.5 * w @ H_task @ w + g_task @ w, rel=1e-9, abs=1e-9)
        rows.append(sw[:, None] * P)
        rhs.append(-sw * (p + e0.reshape(-1)))
    assert np.array_equal(H, H.T)
    w_star = np.linalg.solve(H, -g)
    w_lstsq = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
    assert np.allclose(w_star, w_lstsq, rtol=1e-6, atol=1e-8)


def test_layouts_in_place_and_out():
    """H in either order is updated in place; out= buffers are filled and returned; copies give the same."""
    C, m, nv = 5, 3, 7
    K, J, d, e0, W = random_task(C, m, nv)
    H_c, g = np.zeros((C * nv, C * nv)), np.zeros(C * nv)
    H_f = np.zeros((C * nv, C * nv), order="F")
    core.accumulate_lsq(K, J, d, e0, W, H_c, g)
    core.accumulate_lsq(np.ascontiguousarray(K), J, d, e0, W, H_f, np.zeros(C * nv))
    assert np.array_equal(H_c, H_f) and np.any(H_c != 0.0)
    out = (np.full((C * m, C * nv), np.nan, order="F"), np.full(C * m, np.nan))
    P, p = core.condense(K, J, d, out=out)
    assert P is out[0] and p is out[1]
    wide = np.zeros((C, m, 2 * nv))
    wide[:, :, ::2] = J  # a non-contiguous J is copied, not rejected
    P2, p2 = core.condense(np.ascontiguousarray(K), wide[:, :, ::2], d)
    assert np.array_equal(P, P2) and np.array_equal(p, p2)
    for a in (K, J, d):
        a.flags.writeable = False  # read-only inputs are fine
    assert np.array_equal(core.condense(K, J, d)[0], P)


# --- bad inputs raise cleanly -------------------------------------------------------------------


def test_bad_shapes_dtypes_and_layouts_raise():
    C, m, nv = 4, 3, 7
    K, J, d, e0, W = random_task(C, m, nv)
    H, g = np.zeros((C * nv, C * nv)), np.zeros(C * nv)
    cases = {
        "J": lambda: core.condense(K, J[:, :, :, None], d),
        "K": lambda: core.condense(K[:-1], J, d),
        "d": lambda: core.accumulate_lsq(K, J, d.T, e0, W, H, g),
        "W": lambda: core.accumulate_lsq(K, J, d, e0, W.astype(np.float32), H, g),
        "e0": lambda: core.accumulate_lsq(K, J, d, e0.tolist(), W, H, g),
        "H": lambda: core.accumulate_lsq(K, J, d, e0, W, np.zeros((C * nv + 2, C * nv + 2))[1:-1, 1:-1], g),
        "g": lambda: core.accumulate_lsq(K, J, d, e0, W, H, np.zeros(2 * C * nv)[::2]),
        "out[0] (P)": lambda: core.condense(K, J, d, out=(np.zeros((C * m, C * nv)), np.zeros(C * m))),
        "z_ref": lambda: core.anticipative_tail(np.zeros(3), 5, 10, DELTA, ETA),
        "Xz_max": lambda: core.feasibility_bounds(np.ones(C), K, np.zeros(2), np.zeros((2, C)), np.zeros((C, 2))),
        "r0": lambda: core.free_evolution(np.zeros((2, 1)), np.zeros(2), C, DELTA),
        "C": lambda: core.zmp_matrix(0, DELTA, ETA),
        "H ": lambda: core.anticipative_tail(np.zeros(1), 5, 4, DELTA, ETA),
    }
    for name, call in cases.items():
        with pytest.raises(ConfigError, match="^" + re.escape(name.strip())):
            call()
    read_only = H.copy()
    read_only.flags.writeable = False
    with pytest.raises(ValueError, match="read-only"):
        core.accumulate_lsq(K, J, d, e0, W, read_only, g)
    assert not H.any() and not g.any()  # nothing was written by the failed calls


def test_core_status_errors_name_the_argument():
    C, m, nv = 4, 3, 7
    K, J, d, e0, W = random_task(C, m, nv)
    bad_J, bad_d, upper_K = J.copy(), d.copy(), K.copy()
    bad_J[1, 2, 3], bad_d[0, 0], upper_K[0, 2] = np.nan, np.inf, 1.0
    H, g = np.zeros((C * nv, C * nv)), np.zeros(C * nv)
    cases = [
        (lambda: core.condense(K, bad_J, d), core.lib.JISMPC_ERR_NONFINITE, "J"),
        (lambda: core.accumulate_lsq(K, J, bad_d, e0, W, H, g), core.lib.JISMPC_ERR_NONFINITE, "d"),
        (lambda: core.accumulate_lsq(upper_K, J, d, e0, W, H, g), core.lib.JISMPC_ERR_STRUCTURE, "K"),
        (lambda: core.zmp_matrix(C, DELTA, 0.0), core.lib.JISMPC_ERR_ARGUMENT, "eta"),
        (lambda: core.dcm_row(C, DELTA, -1.0), core.lib.JISMPC_ERR_ARGUMENT, "eta"),
        (lambda: core.prediction_matrices(C, -DELTA), core.lib.JISMPC_ERR_ARGUMENT, "delta"),
        (lambda: core.dcm_free(np.nan, 0.0, C, DELTA, ETA), core.lib.JISMPC_ERR_NONFINITE, "x0"),
        (
            lambda: core.anticipative_tail(np.array([0.0, np.nan]), C, C + 1, DELTA, ETA),
            core.lib.JISMPC_ERR_NONFINITE,
            "z_ref",
        ),
        (lambda: core.condense(np.zeros((0, 0)), np.zeros((0, m, nv)), np.zeros((0, m))), core.lib.JISMPC_ERR_SIZE, ""),
        (lambda: core.dcm_zmp_weights(np.ones(C), np.tril(np.ones((C, C)), -1)), core.lib.JISMPC_ERR_SINGULAR, ""),
    ]
    for call, status, argument in cases:
        with pytest.raises(CoreError) as info:
            call()
        assert info.value.status == status
        if argument:
            assert f"(argument {argument})" in str(info.value)
    assert not H.any() and not g.any()


def test_raw_abi_rejects_null_pointers_and_bad_sizes():
    """Called directly through cffi, the C functions return status codes instead of crashing."""
    lib, ffi = core.lib, core.ffi
    buf = ffi.new("double[64]")
    assert lib.jismpc_condense(2, 1, 1, ffi.NULL, buf, buf, buf, buf) == lib.JISMPC_ERR_NULL
    assert lib.jismpc_accumulate_lsq(2, -1, 1, buf, buf, buf, buf, buf, buf, buf) == lib.JISMPC_ERR_SIZE
    assert lib.jismpc_zmp_matrix(-3, DELTA, ETA, buf) == lib.JISMPC_ERR_SIZE
    assert lib.jismpc_anticipative_tail(4, 3, DELTA, ETA, buf, buf) == lib.JISMPC_ERR_SIZE
    assert lib.jismpc_feasibility_bounds(2, -1, buf, buf, buf, buf, buf, buf, buf, buf) == lib.JISMPC_ERR_SIZE
    assert lib.jismpc_dcm_row(3, DELTA, float("nan"), buf) == lib.JISMPC_ERR_NONFINITE
    messages = {ffi.string(lib.jismpc_status_message(s)).decode() for s in range(8)}
    assert len(messages) == 8  # one distinct message per status code
    assert ffi.string(lib.jismpc_status_message(99)) == b"unknown status code"


def test_empty_batch_of_feasibility_bounds():
    C = 3
    out = core.feasibility_bounds(
        core.dcm_row(C, DELTA, ETA), core.zmp_matrix(C, DELTA, ETA), np.zeros(0), np.zeros((0, C)), np.zeros((0, C))
    )
    assert all(a.shape == (0,) for a in out)
