"""Whole-body redundancy resolution: the CoM/feet task first, the right fist in its null space.

docs/method.md 3.4 (paper eq. 12-15 and 24, corrected) and 3.5 (the QP that replaces the
pseudo-inverse). This package works on matrices only (numpy, scipy, qpsolvers): the kinematics
layer (through the task objects of :mod:`hoapcom.control.tasks`) hands it the Jacobians, it
hands back joint velocities. Nothing here knows about Pinocchio or PyBullet.

Tasks, for the robot (n = 21 joints):

* level 1 (hard): ``J1 q_dot = v1`` with ``J1 = [J_C - J_rl; J_C - J_ll; J^w_rl; J^w_ll]``
  (12, 21) and ``v1 = [r_dot_C; r_dot_C; 0; 0]`` (12,), m/s for the 6 position rows, rad/s for
  the 6 foot-orientation rows; world-aligned axes.
* level 2 (soft, in the null space of level 1): ``J2 q_dot = v2`` with ``J2 = J_ra`` (3, 21),
  ``v2`` the fist velocity command (3,) m/s, world-aligned.

Weight convention (docs/method.md 3.4; the paper's numbers read consistently only this way):

* ``mobility_primary`` holds the diagonal of ``W1^-1`` (a *mobility*: large = the joint moves
  freely). Paper: 0.01 on the right-arm joints, 1.0 elsewhere, so the CoM task barely uses the arm.
* ``cost_secondary`` holds the diagonal of ``W2`` (a *cost*: large = the joint is expensive).
  Paper: 3.0 on the "body joints" (every joint not in the right arm), 1.0 on the right arm.

Both are dimensionless (every joint is revolute, rad). Closed form (``solver="closed_form"``)::

    J1+ = W1^-1 J1^T (J1 W1^-1 J1^T + lam1^2 I)^-1,   P = I - J1+ J1,   J~ = J2 P
    k   = W2^-1 J~^T (J~ W2^-1 J~^T + lam2^2 I)^-1 (v2 - J2 J1+ v1)
    q_dot = J1+ v1 + P k

The QP (``solver="qp"``) gives the same ``q_dot`` when no inequality is active and keeps the
joint position/velocity limits (box) and an optional ``G q_dot <= h`` when one is; the weights
are derived in ``docs/control_derivation.md``. With ``lam1 = 0``::

    min 1/2 q_dot^T H q_dot + c^T q_dot   s.t.  J1 q_dot = v1,  lb <= q_dot <= ub,  G q_dot <= h
    H = lam2^2 (W2 - W2 B (B^T W2 B)^-1 B^T W2) + J2^T J2 + rho J1^T J1,   B = W1^-1 J1^T
    c = -(J2^T v2 + rho J1^T v1)

Usage, task first (as pink and mink): the task objects of :mod:`hoapcom.control.tasks` give
the rows, the solver the joint velocities::

    solver = RedundancySolver(RedundancyConfig.paper(robot))
    lb, ub = velocity_bounds(q, q_min, q_max, dt, v_max)
    q_dot = solver.solve_tasks(kin, [com_task], [hand_task], lb=lb, ub=ub)
    print(solver.dump_status())

Or with matrices, one tick as a :class:`TaskData` (validated when built), the QP inspectable
before it is solved::

    tasks = TaskData(J1, v1, J2, v2, lb=lb, ub=ub)
    problem = solver.build_problem(tasks)      # inspect problem.P, problem.formulation, ...
    q_dot = solver.solve_problem(problem)      # or solver.solve(tasks)

The package, by concept: :mod:`~hoapcom.control.redundancy.config` (weights, damping, backend),
:mod:`~hoapcom.control.redundancy.problem` (one tick's inputs and QP),
:mod:`~hoapcom.control.redundancy.solver` (closed form, QP, fallback),
:mod:`~hoapcom.control.redundancy.backends` (qpsolvers, persistent OSQP) and
:mod:`~hoapcom.control.redundancy.status` (the last solve, as data).
"""

from hoapcom.control.redundancy.config import (
    BACKEND_DEFAULT_OPTIONS,
    PAPER_ARM_COST,
    PAPER_ARM_MOBILITY,
    PAPER_BODY_COST,
    PAPER_BODY_MOBILITY,
    RedundancyConfig,
)
from hoapcom.control.redundancy.problem import (
    RedundancyProblem,
    TaskData,
    TaskInputError,
    support_polygon_inequality,
    velocity_bounds,
)
from hoapcom.control.redundancy.solver import RedundancySolver
from hoapcom.control.redundancy.status import SolveStatus

__all__ = [
    "BACKEND_DEFAULT_OPTIONS",
    "PAPER_ARM_COST",
    "PAPER_ARM_MOBILITY",
    "PAPER_BODY_COST",
    "PAPER_BODY_MOBILITY",
    "RedundancyConfig",
    "RedundancyProblem",
    "RedundancySolver",
    "SolveStatus",
    "TaskData",
    "TaskInputError",
    "support_polygon_inequality",
    "velocity_bounds",
]
