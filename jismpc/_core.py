"""The C++ core, ``libjismpc_core``, through cffi's ABI mode, with shape-checked NumPy wrappers.

Every wrapper has the signature and results of its twin in :mod:`jismpc.reference`. Arrays must
be float64 NumPy arrays of the documented shapes (no silent casts). Layouts, as the C header
``csrc/include/jismpc_core.h`` defines them:

- ``C x C`` matrices (``K``, ``M``; returned ``Psi``, ``Psi_v``, ``M``) are column-major: an
  F-ordered array is passed as it is (this module returns F-ordered ones), any other is copied.
- Per-step stacks ``d``, ``e0``, ``W`` (C, m), bounds ``Xz_min``, ``Xz_max`` (N, C) and Jacobians
  ``J`` (C, m, nv) are C-ordered: passed as they are when C-contiguous, copied otherwise.
- Buffers written in place are never copied, so a wrong shape, dtype or layout raises:
  ``H`` (C nv, C nv) C- or F-contiguous (the added term is symmetric), ``g`` contiguous, and
  ``condense(..., out=(P, p))`` with ``P`` F-contiguous (C m, C nv) and ``p`` contiguous (C m,).

Shape, dtype and layout errors raise :class:`~jismpc.errors.ConfigError`; a non-zero status of the
core (non-finite input, ``delta <= 0``, ``eta <= 0``, a kernel that is not lower triangular,
a singular ``M``) raises :class:`~jismpc.errors.CoreError`. Both are ``ValueError``.
"""

from __future__ import annotations

import operator
import sys
from pathlib import Path

import numpy as np
from cffi import FFI

from jismpc.errors import ConfigError, CoreError

CDEF = """
#define JISMPC_OK 0
#define JISMPC_ERR_NULL 1
#define JISMPC_ERR_SIZE 2
#define JISMPC_ERR_ARGUMENT 3
#define JISMPC_ERR_NONFINITE 4
#define JISMPC_ERR_STRUCTURE 5
#define JISMPC_ERR_SINGULAR 6
#define JISMPC_ERR_INTERNAL 7
const char *jismpc_core_version(void);
const char *jismpc_status_message(int status);
int jismpc_prediction_matrices(int C, double delta, double *Psi, double *Psi_v);
int jismpc_free_evolution(int C, int m, double delta, const double *r0, const double *rd0,
                          double *pos, double *vel);
int jismpc_zmp_matrix(int C, double delta, double eta, double *M);
int jismpc_zmp_free(int C, double delta, double x0, double xd0, double *mu);
int jismpc_dcm_row(int C, double delta, double eta, double *Phi_u);
int jismpc_dcm_free(int C, double delta, double eta, double x0, double xd0, double *phi);
int jismpc_anticipative_tail(int C, int H, double delta, double eta, const double *z_ref,
                             double *tail);
int jismpc_dcm_zmp_weights(int C, const double *Phi_u, const double *M, double *y);
int jismpc_feasibility_bounds(int C, int N, const double *Phi_u, const double *M,
                              const double *xu_tail, const double *Xz_min, const double *Xz_max,
                              double *f_min, double *f_max, double *f_center);
int jismpc_feasibility_state_map(int C, double delta, double eta, const double *Phi_u,
                                 const double *M, double *a, double *b);
int jismpc_condense(int C, int m, int nv, const double *K, const double *J, const double *d,
                    double *P, double *p);
int jismpc_accumulate_lsq(int C, int m, int nv, const double *K, const double *J, const double *d,
                          const double *e0, const double *W, double *H, double *g);
"""

LIBRARY = Path(__file__).with_name("libjismpc_core.dylib" if sys.platform == "darwin" else "libjismpc_core.so")

ffi = FFI()
ffi.cdef(CDEF)
_DOUBLES = ffi.typeof("double[]")
_FLOAT64 = np.dtype(np.float64)


def _load():
    """Open the shared library next to this file, or explain how to build it."""
    hint = (
        "install jismpc (pip install .) or build the core in place from the source tree: "
        "cmake -S . -B build -DPython_EXECUTABLE=$(which python) && cmake --build build "
        "&& cmake --install build --prefix ."
    )
    if not LIBRARY.is_file():
        raise ImportError(f"jismpc's C++ core is not built: {LIBRARY} is missing; {hint}")
    try:
        return ffi.dlopen(str(LIBRARY))
    except OSError as exc:
        raise ImportError(f"jismpc's C++ core {LIBRARY} cannot be loaded ({exc}); {hint}") from exc


lib = _load()


def version() -> str:
    """The version compiled into the shared library."""
    return ffi.string(lib.jismpc_core_version()).decode()


def prediction_matrices(C: int, delta: float) -> tuple[np.ndarray, np.ndarray]:
    """``Psi`` and ``Psi_v`` of (8): positions/velocities at k+1..k+C from accelerations at k..k+C-1."""
    C = _count("C", C)
    Psi, Psi_v = _square(C), _square(C)
    if status := lib.jismpc_prediction_matrices(C, delta, _ptr_f(Psi), _ptr_f(Psi_v)):
        _fail("prediction_matrices", status, delta=delta)
    return Psi, Psi_v


def free_evolution(r0: np.ndarray, rd0: np.ndarray, C: int, delta: float) -> tuple[np.ndarray, np.ndarray]:
    """``psi_r^k`` of (8): positions (C, m) and velocities (C, m) at k+1..k+C with zero acceleration."""
    C = _count("C", C)
    r0 = _input("r0", r0, (_length("r0", r0),), "C")
    rd0 = _input("rd0", rd0, r0.shape, "C")
    pos, vel = np.empty((C, r0.size)), np.empty((C, r0.size))
    if status := lib.jismpc_free_evolution(C, r0.size, delta, _ptr(r0), _ptr(rd0), _ptr(pos), _ptr(vel)):
        _fail("free_evolution", status, delta=delta, r0=r0, rd0=rd0)
    return pos, vel


def zmp_matrix(C: int, delta: float, eta: float) -> np.ndarray:
    """``M`` of (11): ZMP at k..k+C-1 from CoM accelerations (lower triangular, -1/eta^2 diagonal)."""
    C = _count("C", C)
    M = _square(C)
    if status := lib.jismpc_zmp_matrix(C, delta, eta, _ptr_f(M)):
        _fail("zmp_matrix", status, delta=delta, eta=eta)
    return M


def zmp_free(x0: float, xd0: float, C: int, delta: float) -> np.ndarray:
    """``mu_x^k`` of (11): CoM positions at k..k+C-1 under zero acceleration."""
    C = _count("C", C)
    mu = np.empty(C)
    if status := lib.jismpc_zmp_free(C, delta, x0, xd0, _ptr(mu)):
        _fail("zmp_free", status, delta=delta, x0=x0, xd0=xd0)
    return mu


def dcm_row(C: int, delta: float, eta: float) -> np.ndarray:
    """``Phi_u`` of (15): the last row of the DCM prediction, x_u^{k+C} from CoM accelerations."""
    C = _count("C", C)
    Phi_u = np.empty(C)
    if status := lib.jismpc_dcm_row(C, delta, eta, _ptr(Phi_u)):
        _fail("dcm_row", status, delta=delta, eta=eta)
    return Phi_u


def dcm_free(x0: float, xd0: float, C: int, delta: float, eta: float) -> float:
    """``phi_x^k`` of (15): x_c^k + (1/eta + C delta) xdot_c^k."""
    C = _count("C", C)
    phi = ffi.new("double *")
    if status := lib.jismpc_dcm_free(C, delta, eta, x0, xd0, phi):
        _fail("dcm_free", status, delta=delta, eta=eta, x0=x0, xd0=xd0)
    return phi[0]


def anticipative_tail(z_ref: np.ndarray, C: int, H: int, delta: float, eta: float) -> float:
    """``x~_u^{k+C}`` of (14) from ZMP reference samples at k+C..k+H (the form of docs/design.md, "Corrections")."""
    C = _count("C", C)
    H = _count("H", H, minimum=C)
    z_ref = _input("z_ref", z_ref, (H - C + 1,), "C")
    tail = ffi.new("double *")
    if status := lib.jismpc_anticipative_tail(C, H, delta, eta, _ptr(z_ref), tail):
        _fail("anticipative_tail", status, delta=delta, eta=eta, z_ref=z_ref)
    return tail[0]


def dcm_zmp_weights(Phi_u: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``y = M^{-T} Phi_u^T``, so that ``Phi_u M^{-1} b = y @ b`` (one triangular solve, no inverse)."""
    Phi_u, M = _dcm_zmp_inputs(Phi_u, M)
    y = np.empty(Phi_u.size)
    if status := lib.jismpc_dcm_zmp_weights(Phi_u.size, _ptr(Phi_u), _ptr_f(M), _ptr(y)):
        _fail("dcm_zmp_weights", status, Phi_u=Phi_u, M=M)
    return y


def feasibility_bounds(
    Phi_u: np.ndarray, M: np.ndarray, xu_tail: np.ndarray, Xz_min: np.ndarray, Xz_max: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(18) and its center (docs/design.md), batched: rows of ``Xz_min/Xz_max`` (N, C), ``xu_tail`` (N,)."""
    Phi_u, M = _dcm_zmp_inputs(Phi_u, M)
    C, N = Phi_u.size, _length("xu_tail", xu_tail)
    xu_tail = _input("xu_tail", xu_tail, (N,), "C")
    Xz_min = _input("Xz_min", Xz_min, (N, C), "C")
    Xz_max = _input("Xz_max", Xz_max, (N, C), "C")
    f_min, f_max, f_center = np.empty(N), np.empty(N), np.empty(N)
    status = lib.jismpc_feasibility_bounds(
        C,
        N,
        _ptr(Phi_u),
        _ptr_f(M),
        _ptr(xu_tail),
        _ptr(Xz_min),
        _ptr(Xz_max),
        _ptr(f_min),
        _ptr(f_max),
        _ptr(f_center),
    )
    if status:
        _fail("feasibility_bounds", status, Phi_u=Phi_u, M=M, xu_tail=xu_tail, Xz_min=Xz_min, Xz_max=Xz_max)
    return f_min, f_max, f_center


def feasibility_state_map(Phi_u: np.ndarray, M: np.ndarray, C: int, delta: float, eta: float) -> tuple[float, float]:
    """``f = a x_c + b xdot_c``: the linear map of Sect. VI-A, f^k = phi^k - Phi_u M^{-1} mu^k."""
    C = _count("C", C)
    Phi_u = _input("Phi_u", Phi_u, (C,), "C")
    M = _input("M", M, (C, C), "F")
    ab = ffi.new("double[2]")
    if status := lib.jismpc_feasibility_state_map(C, delta, eta, _ptr(Phi_u), _ptr_f(M), ab, ab + 1):
        _fail("feasibility_state_map", status, delta=delta, eta=eta, Phi_u=Phi_u, M=M)
    return ab[0], ab[1]


def condense(
    K: np.ndarray, J: np.ndarray, d: np.ndarray, out: tuple[np.ndarray, np.ndarray] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Dense ``P`` (C*m, C*nv) and ``p`` (C*m,) with ``R = P w + p`` for ``r̈^i = J[i] ν̇^i + d[i]``.

    ``out=(P, p)`` writes into preallocated buffers (``P`` F-ordered) and returns them.
    """
    K, J, d = _task_inputs(K, J, d)
    C, m, nv = J.shape
    if out is None:
        P, p = np.empty((C * m, C * nv), order="F"), np.empty(C * m)
    else:
        P = _buffer("out[0] (P)", out[0], (C * m, C * nv), "F")
        p = _buffer("out[1] (p)", out[1], (C * m,), "C")
        _disjoint({"out[0] (P)": P, "out[1] (p)": p}, {"K": K, "J": J, "d": d})
    if status := lib.jismpc_condense(C, m, nv, _ptr_f(K), _ptr(J), _ptr(d), _ptr_f(P), _ptr(p)):
        _fail("condense", status, K=K, J=J, d=d)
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
    """Add ``sum_a ||R_a - r_d,a||^2_{W_a}`` to the QP in place: ``H += P^T W P``, ``g += P^T W (p + e0)``."""
    K, J, d = _task_inputs(K, J, d)
    C, m, nv = J.shape
    e0 = _input("e0", e0, (C, m), "C")
    W = _input("W", W, (C, m), "C")
    H = _buffer("H", H, (C * nv, C * nv), "CF")
    g = _buffer("g", g, (C * nv,), "C")
    _disjoint({"H": H, "g": g}, {"K": K, "J": J, "d": d, "e0": e0, "W": W})
    H_ptr = _ptr(H) if H.flags.c_contiguous else _ptr_f(H)
    if status := lib.jismpc_accumulate_lsq(C, m, nv, _ptr_f(K), _ptr(J), _ptr(d), _ptr(e0), _ptr(W), H_ptr, _ptr(g)):
        _fail("accumulate_lsq", status, K=K, J=J, d=d, e0=e0, W=W)


def _task_inputs(K: np.ndarray, J: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``K`` (C, C), ``J`` (C, m, nv), ``d`` (C, m) in their ABI layouts."""
    _float64("J", J)
    if J.ndim != 3:
        raise ConfigError(f"J: expected a 3-D array (C, m, nv), got shape {J.shape}")
    C, m, _ = J.shape
    return _input("K", K, (C, C), "F"), _input("J", J, J.shape, "C"), _input("d", d, (C, m), "C")


def _dcm_zmp_inputs(Phi_u: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``Phi_u`` (C,) and ``M`` (C, C) in their ABI layouts."""
    C = _length("Phi_u", Phi_u)
    return _input("Phi_u", Phi_u, (C,), "C"), _input("M", M, (C, C), "F")


def _float64(name: str, x: object) -> None:
    if not isinstance(x, np.ndarray) or x.dtype != _FLOAT64:
        got = f"dtype {x.dtype}" if isinstance(x, np.ndarray) else type(x).__name__
        raise ConfigError(f"{name}: expected a float64 numpy array, got {got}")


def _length(name: str, x: object) -> int:
    """The length of a 1-D float64 array."""
    _float64(name, x)
    if x.ndim != 1:
        raise ConfigError(f"{name}: expected a 1-D array, got shape {x.shape}")
    return x.shape[0]


def _input(name: str, x: object, shape: tuple[int, ...], order: str) -> np.ndarray:
    """``x`` checked for dtype and shape, in ``order`` ('C' or 'F'), copied only if it is not already."""
    _float64(name, x)
    if x.shape != shape:
        raise ConfigError(f"{name}: expected shape {shape}, got {x.shape}")
    return np.asarray(x, order=order)


def _in_place(name: str, x: object, shape: tuple[int, ...]) -> np.ndarray:
    """An input read in place at every call (never copied): C-contiguous float64 of ``shape``."""
    _float64(name, x)
    if x.shape != shape:
        raise ConfigError(f"{name}: expected shape {shape}, got {x.shape}")
    if not x.flags.c_contiguous:
        raise ConfigError(f"{name}: expected a C-contiguous array (it is read in place)")
    return x


def _buffer(name: str, x: object, shape: tuple[int, ...], orders: str) -> np.ndarray:
    """A writable output buffer, used in place: contiguous in one of ``orders`` ('C', 'F' or 'CF')."""
    _float64(name, x)
    if x.shape != shape:
        raise ConfigError(f"{name}: expected shape {shape}, got {x.shape}")
    flags = x.flags
    if not flags.writeable:
        raise ConfigError(f"{name}: the array is read-only")
    if not (("C" in orders and flags.c_contiguous) or ("F" in orders and flags.f_contiguous)):
        wanted = " or ".join({"C": "C-contiguous", "F": "F-contiguous (order='F')"}[o] for o in orders)
        raise ConfigError(f"{name}: expected a {wanted} array (it is written in place)")
    return x


def _disjoint(outputs: dict[str, np.ndarray], inputs: dict[str, np.ndarray]) -> None:
    """No output buffer overlaps another one or an input: the core reads its inputs while it writes, so an
    alias (``condense(K, J, d, out=(P, d))``) would give silently wrong results."""
    names = list(outputs)
    for i, name in enumerate(names):
        others = {**{n: outputs[n] for n in names[i + 1 :]}, **inputs}
        for other, x in others.items():
            if np.may_share_memory(outputs[name], x):
                raise ConfigError(f"{name}: overlaps {other} (output buffers must not alias inputs or each other)")


def _count(name: str, value: object, minimum: int = 1) -> int:
    try:
        n = operator.index(value)
    except TypeError:
        raise ConfigError(f"{name}: expected an integer, got {value!r}") from None
    if n < minimum:
        raise ConfigError(f"{name}: must be >= {minimum}, got {n}")
    return n


def _square(C: int) -> np.ndarray:
    return np.empty((C, C), order="F")


def _ptr(a: np.ndarray):
    """A ``double *`` to the memory of a C-contiguous array."""
    return ffi.from_buffer(_DOUBLES, a)


def _ptr_f(a: np.ndarray):
    """A ``double *`` to the memory of an F-contiguous 2-D array (its transpose is C-contiguous)."""
    return ffi.from_buffer(_DOUBLES, a.T)


def _fail(function: str, status: int, **arguments: object) -> None:
    """Raise :class:`CoreError` for a non-zero status, naming the offending argument where it can tell
    (a structure error with a single argument names that one)."""
    message = ffi.string(lib.jismpc_status_message(status)).decode()
    culprits = [name for name, value in arguments.items() if _is_culprit(status, name, value)]
    if status == lib.JISMPC_ERR_STRUCTURE and len(arguments) == 1:
        culprits = list(arguments)
    if culprits:
        message += f" (argument {', '.join(culprits)})"
    raise CoreError(function, status, message)


def _is_culprit(status: int, name: str, value: object) -> bool:
    if status == lib.JISMPC_ERR_NONFINITE:
        return not bool(np.all(np.isfinite(value)))
    if status == lib.JISMPC_ERR_ARGUMENT:
        return name in ("delta", "eta", "reg", "tol") and not value > 0
    if status == lib.JISMPC_ERR_STRUCTURE:
        return name in ("K", "M") and bool(np.triu(value, 1).any())
    return False
