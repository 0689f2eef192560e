"""The C++ core's kernels of the lifted QP (jismpc.control.lifted): the velocity rows (7) and the per-iteration fill,
shape-checked like every kernel of :mod:`jismpc._core` (whose library and helpers they use)."""

from __future__ import annotations

import functools

import numpy as np

from jismpc._core import (
    _buffer,
    _disjoint,
    _fail,
    _float64,
    _in_place,
    _input,
    _length,
    _ptr,
    ffi,
    lib,
)
from jismpc.errors import ConfigError


def lifted_dynamics(
    J: np.ndarray,
    d: np.ndarray,
    rd0: np.ndarray,
    mask: np.ndarray,
    delta: float,
    out: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(7) lifted: CSC values of ``blkdiag(-delta J_i)`` on ``mask`` (m, nv) and the velocity rows' right-hand sides.

    ``out=(values, b)`` writes into contiguous buffers of sizes (C * mask.sum(),) and (C m,).
    """
    _float64("J", J)
    if J.ndim != 3:
        raise ConfigError(f"J: expected a 3-D array (C, m, nv), got shape {J.shape}")
    C, m, nv = J.shape
    J = _input("J", J, J.shape, "C")
    d = _input("d", d, (C, m), "C")
    rd0 = _input("rd0", rd0, (m,), "C")
    if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (m, nv):
        got = f"{mask.dtype} {mask.shape}" if isinstance(mask, np.ndarray) else type(mask).__name__
        raise ConfigError(f"mask: expected a bool array of shape {(m, nv)}, got {got}")
    mask = np.ascontiguousarray(mask)
    nnz = C * int(np.count_nonzero(mask))
    if out is None:
        values, b = np.empty(nnz), np.empty(C * m)
    else:
        values = _buffer("out[0] (values)", out[0], (nnz,), "C")
        b = _buffer("out[1] (b)", out[1], (C * m,), "C")
        _disjoint({"out[0] (values)": values, "out[1] (b)": b}, {"J": J, "d": d, "rd0": rd0})
    status = lib.jismpc_lifted_dynamics(
        C,
        m,
        nv,
        delta,
        _ptr(J),
        _ptr(d),
        _ptr(rd0),
        ffi.from_buffer("unsigned char[]", mask),
        nnz,
        _ptr(values),
        _ptr(b),
    )
    if status == lib.JISMPC_ERR_STRUCTURE:
        _fail("lifted_dynamics", status, J=J)  # J nonzero outside its mask
    if status:
        _fail("lifted_dynamics", status, delta=delta, J=J, d=d, rd0=rd0)
    return values, b


LIFTED_FILL_OUT = ("values", "b_vel", "b_pos", "q_pos", "q_vel", "V", "P")


def lifted_fill(
    J: np.ndarray,
    d: np.ndarray,
    rd0: np.ndarray,
    p0: np.ndarray,
    mask: np.ndarray,
    delta: float,
    w: np.ndarray,
    W_pos: np.ndarray,
    W_vel: np.ndarray,
    target_pos: np.ndarray,
    target_vel: np.ndarray,
    out: tuple[np.ndarray, ...] | None = None,
) -> tuple[np.ndarray, ...]:
    """(7)-(9) lifted, one iteration's arithmetic: :func:`lifted_dynamics`' values and velocity right-hand
    sides, the position rows' right-hand sides, the tracking terms ``-W * target`` and the warm-start
    states V (C, m), P (C, m_pos) reached by the accelerations ``w`` (C, nv), returned flat in
    ``LIFTED_FILL_OUT`` order (or written into ``out``, contiguous buffers of those sizes)."""
    inputs = dict(J=J, d=d, rd0=rd0, p0=p0, w=w, W_pos=W_pos, W_vel=W_vel, target_pos=target_pos, target_vel=target_vel)
    for name, x in inputs.items():
        _float64(name, x)
    fill = LiftedFill(mask=mask, delta=delta, out=out, **{name: np.ascontiguousarray(x) for name, x in inputs.items()})
    fill()
    return fill.out


class LiftedFill:
    """:func:`lifted_fill` bound to fixed buffers, for the controller's loop: the arguments are checked once
    here (every array used in place: C-contiguous float64 of the right shape, ``out`` writable), and each
    call reads the buffers' current values. The core still checks every value (finite, J zero off the
    mask) at every call."""

    def __init__(self, J, d, rd0, p0, mask, delta, w, W_pos, W_vel, target_pos, target_vel, out=None):
        _float64("J", J)
        if J.ndim != 3:
            raise ConfigError(f"J: expected a 3-D array (C, m, nv), got shape {J.shape}")
        C, m, nv = J.shape
        m_pos = _length("p0", p0)
        if not 0 < m_pos <= m:
            raise ConfigError(f"p0: expected 1..{m} task positions, got {m_pos}")
        inputs = dict(
            J=(J, J.shape),
            d=(d, (C, m)),
            rd0=(rd0, (m,)),
            p0=(p0, (m_pos,)),
            w=(w, (C, nv)),
            W_pos=(W_pos, (C, m_pos)),
            W_vel=(W_vel, (C, m)),
            target_pos=(target_pos, (C, m_pos)),
            target_vel=(target_vel, (C, m)),
        )
        self.arrays = {name: _in_place(name, x, shape) for name, (x, shape) in inputs.items()}
        if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (m, nv):
            got = f"{mask.dtype} {mask.shape}" if isinstance(mask, np.ndarray) else type(mask).__name__
            raise ConfigError(f"mask: expected a bool array of shape {(m, nv)}, got {got}")
        self.mask = np.ascontiguousarray(mask).copy()
        nnz = C * int(np.count_nonzero(self.mask))
        sizes = (nnz, C * m, C * m_pos, C * m_pos, C * m, C * m, C * m_pos)
        if out is None:
            out = tuple(np.empty(n) for n in sizes)
        elif len(out) != len(sizes):
            raise ConfigError(f"out: expected {len(sizes)} buffers {LIFTED_FILL_OUT}, got {len(out)}")
        self.out = tuple(
            _buffer(f"out[{k}] ({name})", x, (n,), "C")
            for k, (name, x, n) in enumerate(zip(LIFTED_FILL_OUT, out, sizes))
        )
        _disjoint({f"out[{k}] ({name})": x for k, (name, x) in enumerate(zip(LIFTED_FILL_OUT, self.out))}, self.arrays)
        delta = float(delta)
        a = self.arrays
        pointers = dict(
            J=_ptr(a["J"]),
            d=_ptr(a["d"]),
            rd0=_ptr(a["rd0"]),
            p0=_ptr(a["p0"]),
            mask=ffi.from_buffer("unsigned char[]", self.mask),
            w=_ptr(a["w"]),
            W_pos=_ptr(a["W_pos"]),
            W_vel=_ptr(a["W_vel"]),
            target_pos=_ptr(a["target_pos"]),
            target_vel=_ptr(a["target_vel"]),
            **{name: _ptr(x) for name, x in zip(LIFTED_FILL_OUT, self.out)},
        )
        # the arguments bound once in the core's struct (the pointers kept alive with it): a call passes one
        self._struct = ffi.new(
            "jismpc_lifted_fill_args *", dict(C=C, m=m, m_pos=m_pos, nv=nv, delta=delta, nnz=nnz, **pointers)
        )
        self._pointers = pointers
        self._call = functools.partial(lib.jismpc_lifted_fill_packed, self._struct)
        self.delta = delta

    def __call__(self) -> None:
        status = self._call()
        if status:
            self._fail(status)

    def _fail(self, status: int) -> None:
        if status == lib.JISMPC_ERR_STRUCTURE:
            _fail("lifted_fill", status, J=self.arrays["J"])
        _fail("lifted_fill", status, delta=self.delta, **self.arrays)
