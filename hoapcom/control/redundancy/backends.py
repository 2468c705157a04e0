"""The QP backends behind the redundancy solver: qpsolvers, or one persistent OSQP workspace.

A backend gets a :class:`~hoapcom.control.redundancy.problem.RedundancyProblem` and returns its
variable, or raises :class:`hoapcom.errors.NoSolutionFound` with the backend's reason.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import qpsolvers

from hoapcom.control.redundancy.osqp_persistent import PersistentOSQP
from hoapcom.control.redundancy.problem import RedundancyProblem
from hoapcom.errors import NoSolutionFound

_SPARSE_ONLY_BACKENDS = frozenset({"osqp", "scs", "clarabel", "highs", "piqp", "qpalm"})


def no_solution_error(backend: str, reason: str) -> NoSolutionFound:
    return NoSolutionFound(
        f"QP backend {backend!r} found no solution: {reason}. Check the joint limits and the "
        "commanded velocities, or set on_failure='damped_least_squares'",
        backend=backend,
        reason=reason,
    )


def _backend_reason(sol: qpsolvers.Solution) -> str:
    info = (sol.extras or {}).get("info")
    status = getattr(info, "status", None)
    if status is not None:
        return f"status {status}"
    return "solver reported no solution (infeasible or failed)"


def solve_with_backend(
    pb: RedundancyProblem,
    backend: str,
    options: dict[str, Any],
    osqp: PersistentOSQP | None,
) -> np.ndarray:
    """The problem's variable from ``backend`` (through ``osqp`` when given); NoSolutionFound
    with the backend's reason when it finds none."""
    try:
        if osqp is not None:
            xs, reason = osqp.solve(pb.P, pb.q, pb.A, pb.b, pb.G, pb.h, pb.lb, pb.ub)
        else:
            sparse = backend in _SPARSE_ONLY_BACKENDS
            sol = qpsolvers.solve_problem(pb.to_qpsolvers(sparse), solver=backend, **options)
            xs = sol.x if sol.found else None
            reason = None if xs is not None else _backend_reason(sol)
    except Exception as exc:  # a backend may raise anything: re-type it
        raise no_solution_error(backend, f"{type(exc).__name__}: {exc}") from exc
    if xs is None:
        raise no_solution_error(backend, reason or "solver reported no solution")
    return xs
