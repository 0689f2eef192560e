"""The project's exceptions: one base, so callers can catch everything jismpc raises."""

from __future__ import annotations


class JisMpcError(Exception):
    """Base class of every exception raised by jismpc."""


class ConfigError(JisMpcError, ValueError):
    """A configuration or input is invalid (also a ValueError, as the API promises)."""


class CoreError(JisMpcError, ValueError):
    """The C++ core rejected its inputs (status code and function name attached)."""

    def __init__(self, function: str, status: int, message: str):
        super().__init__(f"{function}: {message} (status {status})")
        self.function = function
        self.status = status


class QPFailure(JisMpcError):
    """The MPC's QP was not solved; carries the solver status and residuals."""

    def __init__(self, status: str, iterations: int, prim_res: float, dual_res: float):
        super().__init__(
            f"QP failed: status={status!r} after {iterations} iterations "
            f"(primal residual {prim_res:.3g}, dual residual {dual_res:.3g})"
        )
        self.status = status
        self.iterations = iterations
        self.prim_res = prim_res
        self.dual_res = dual_res
