"""QP solvers behind one interface (:class:`QPSolver`): OSQP, DAQP, ProxQP and PIQP adapters.

See ``docs/solvers.md`` for the measured comparison on recorded JIS-MPC QPs."""

from .base import QPSolution, QPSolver, residuals
from .registry import SOLVERS, available, check_name, make_solver

__all__ = ["QPSolution", "QPSolver", "SOLVERS", "available", "check_name", "make_solver", "residuals"]
