"""Whole-body redundancy resolution: the CoM/feet task first, the right-fist task in its null space.

METHOD 3.4 (paper eq. 12-15 and 24, corrected) and 3.5 (the QP that replaces the pseudo-inverse).
This module works on matrices only (numpy, scipy, qpsolvers): the kinematics layer hands it the
Jacobians, it hands back joint velocities. Nothing here knows about Pinocchio or PyBullet.

Tasks, for the robot (n = 21 joints):

* level 1 (hard): ``J1 q_dot = v1`` with ``J1 = [J_C - J_rl; J_C - J_ll; J^w_rl; J^w_ll]``
  (12, 21) and ``v1 = [r_dot_C; r_dot_C; 0; 0]`` (12,), m/s for the 6 position rows, rad/s for
  the 6 foot-orientation rows; world-aligned axes.
* level 2 (soft, in the null space of level 1): ``J2 q_dot = v2`` with ``J2 = J_ra`` (3, 21),
  ``v2`` the fist velocity command (3,) m/s, world-aligned.

Weight convention (METHOD 3.4; the paper's numbers read consistently only this way):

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

Usage (pink style: build, inspect, solve)::

    solver = RedundancySolver(RedundancyConfig.from_right_arm_mask(mask))
    lb, ub = velocity_bounds(q, q_min, q_max, dt, v_max)
    problem = solver.build_problem(J1, v1, J2, v2, lb=lb, ub=ub)   # inspect problem.P, ...
    q_dot = solver.solve_problem(problem)      # or solver.solve(J1, v1, J2, v2, lb=lb, ub=ub)
    print(solver.dump_status())
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, TextIO

import numpy as np
import qpsolvers
import scipy.sparse as sp
from scipy.linalg import lapack

from hoapcom.control.osqp_persistent import PersistentOSQP
from hoapcom.errors import (
    ConfigError,
    HoapcomError,
    NoSolutionFound,
    SingularTaskError,
    SolverError,
)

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

# Paper values (METHOD 3.4), mapped onto this module's convention.
PAPER_ARM_MOBILITY = 0.01  # entry of W1^-1 on the right-arm joints (CoM controller)
PAPER_BODY_MOBILITY = 1.0  # entry of W1^-1 elsewhere
PAPER_BODY_COST = 3.0  # entry of W2 on the "body joints" = every non-right-arm joint (arm task)
PAPER_ARM_COST = 1.0  # entry of W2 on the right-arm joints

# Per-backend settings merged under ``RedundancyConfig.qp_options``. OSQP is a first-order method:
# at its default eps 1e-3 it missed the closed form by 0.16 rad/s; these reach 1e-6 on the
# 21-joint problems (measured in tests/control/test_redundancy.py, bench/bench_control.py).
BACKEND_DEFAULT_OPTIONS: dict[str, dict[str, Any]] = {
    "daqp": {},  # dual active set, direct: exact to ~1e-12 with its defaults
    "osqp": {  # polish with a tiny regularisation; the default delta=1e-6 polish can make the
        # answer worse and still report success (osqp/osqp#790)
        "eps_abs": 1e-10,
        "eps_rel": 1e-10,
        "polishing": True,  # OSQP >= 1.0 name ("polish" before; renamed in backend_options)
        "delta": 1e-11,
        "polish_refine_iter": 20,
        "max_iter": 100_000,
        "verbose": False,
        "raise_error": False,  # failures come back as found=False, typed by this module
    },
    "proxqp": {"eps_abs": 1e-12, "eps_rel": 0.0, "rho": 1e-9},  # proximal rho below the default
    # 1e-6, which competes with the lam2^2 curvature and made ProxQP report dual infeasibility
    "quadprog": {},
}

_SPARSE_ONLY_BACKENDS = frozenset({"osqp", "scs", "clarabel", "highs", "piqp", "qpalm"})
_SOLVERS = ("closed_form", "qp")
_ON_FAILURE = ("raise", "damped_least_squares")
# Reciprocal-condition floor of the Cholesky factors of J W^-1 J^T (+ lam^2 I): below it the
# matrix is singular in double precision and the undamped law cannot be evaluated.
_RCOND_MIN = 1e-13


class TaskInputError(HoapcomError, ValueError):
    """A task matrix or vector has the wrong shape or non-finite entries."""


def _osqp_major() -> int:
    try:
        from importlib.metadata import version

        return int(version("osqp").split(".")[0])
    except Exception:  # not installed or unparsable: assume the current API
        return 1


def _check(name: str, value: object, ok: bool, allowed: str) -> None:
    if not ok:
        raise ConfigError(f"RedundancyConfig.{name} = {value!r} is invalid; allowed: {allowed}")


def _weights(name: str, value: object) -> tuple[float, ...]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(
            f"RedundancyConfig.{name} = {value!r} is invalid; allowed: a 1-D sequence of "
            "finite numbers > 0 (one per joint)"
        ) from exc
    _check(
        name,
        value,
        arr.ndim == 1 and arr.size > 0 and bool(np.all(np.isfinite(arr))) and bool(np.all(arr > 0)),
        "a 1-D sequence of finite numbers > 0 (one per joint)",
    )
    return tuple(float(x) for x in arr)


@dataclass(frozen=True)
class RedundancyConfig:
    """Weights, damping and solver choice of :class:`RedundancySolver` (METHOD 3.4-3.5).

    Convention: ``mobility_primary[i]`` is the i-th diagonal entry of ``W1^-1`` (mobility of joint
    i in the CoM/feet task), ``cost_secondary[i]`` the i-th diagonal entry of ``W2`` (cost of
    joint i in the fist task); both dimensionless, one entry per joint in the Jacobians' column
    order. Build the paper's values with :meth:`from_right_arm_mask`.

    Damping ``lam`` enters as ``lam^2 I`` added to ``J W^-1 J^T``, so it carries the task's units
    per rad: m/rad for a position task (it is compared with the weighted singular values of the
    task Jacobian, m/rad). The damped inverse maps a task velocity of norm v to a joint velocity
    of W-norm at most ``v / (2 lam)``.
    """

    mobility_primary: tuple[float, ...]  # -, diag(W1^-1); paper: 0.01 right arm, 1.0 elsewhere
    cost_secondary: tuple[float, ...]  # -, diag(W2); paper: 3.0 body joints, 1.0 right arm
    damping_primary: float = 0.0  # m/rad; 0 = the paper's exact weighted pseudo-inverse (the
    #                               12x21 CoM/feet Jacobian stays full rank while standing)
    damping_secondary: float = 1e-2  # m/rad, choose (METHOD 3.4 "state its size"): sweep on the
    #                                  HOAP-2 right arm (docs/control_derivation.md section 5):
    #                                  worst-case joint rate 12 rad/s for the 0.283 m/s punch peak
    #                                  at any elbow angle, 81 % tracking at the guard pose
    solver: Literal["closed_form", "qp"] = "qp"  # METHOD 3.5: the QP replaces the pseudo-inverse
    qp_backend: str = (
        "daqp"  # fastest installed backend in bench/bench_control.py (exact active set)
    )
    qp_options: Mapping[str, Any] | tuple[tuple[str, Any], ...] = ()  # extra backend settings,
    #                                  merged over BACKEND_DEFAULT_OPTIONS[qp_backend]
    on_failure: Literal["raise", "damped_least_squares"] = "raise"  # METHOD 3.5: typed error, or
    #                                  the closed form damped by fallback_damping and clipped to
    #                                  the box bounds (counted in RedundancySolver.fallback_count)
    fallback_damping: float = 3e-2  # m/rad, choose: floor on both dampings in the fallback; 3x the
    #                                  nominal lam2 so a tick that already failed stays gentle
    #                                  (|q_dot| <= 17 rad/s per m/s of task velocity)
    feasibility_tolerance: float = 1e-6  # task units (m/s, rad/s): a QP answer whose level-1
    #                                  residual or bound violation exceeds this is a failed solve
    activity_tolerance: float = 1e-7  # rad/s: a joint within this of a bound counts as active
    equality_weight: float = 1.0  # rho / lam2^2 in the QP: rho ||J1 q_dot - v1||^2 makes the
    #                                  Hessian positive definite; no effect on the solution
    osqp_persistent: bool = True  # with qp_backend="osqp": one OSQP workspace across ticks,
    #                                  updated and warm-started (osqp_persistent.py), instead of
    #                                  qpsolvers' fresh setup per call; same answers to 1e-6

    def __post_init__(self) -> None:
        mob = _weights("mobility_primary", self.mobility_primary)
        cost = _weights("cost_secondary", self.cost_secondary)
        _check(
            "cost_secondary",
            f"length {len(cost)}",
            len(cost) == len(mob),
            f"one entry per joint, as mobility_primary (length {len(mob)})",
        )
        object.__setattr__(self, "mobility_primary", mob)
        object.__setattr__(self, "cost_secondary", cost)
        fin = math.isfinite
        for name in ("damping_primary", "damping_secondary"):
            v = getattr(self, name)
            _check(
                name,
                v,
                isinstance(v, (int, float, np.floating)) and fin(v) and bool(v >= 0.0),
                "finite, >= 0 m/rad",
            )
            object.__setattr__(self, name, float(v))
        _check("solver", self.solver, self.solver in _SOLVERS, " or ".join(_SOLVERS))
        _check(
            "on_failure", self.on_failure, self.on_failure in _ON_FAILURE, " or ".join(_ON_FAILURE)
        )
        opts = dict(self.qp_options)
        _check("qp_options", self.qp_options, all(isinstance(k, str) for k in opts), "str keys")
        object.__setattr__(self, "qp_options", tuple(sorted(opts.items())))
        if self.solver == "qp":
            _check(
                "qp_backend",
                self.qp_backend,
                self.qp_backend in qpsolvers.available_solvers,
                f"an installed qpsolvers backend {sorted(qpsolvers.available_solvers)} "
                "(pip install 'hoapcom[solvers]' for daqp and proxqp)",
            )
            _check(
                "damping_secondary",
                self.damping_secondary,
                self.damping_secondary > 0.0,
                "> 0 m/rad with solver='qp' (the fist task is a soft task of weight "
                "1/damping_secondary^2); use solver='closed_form' for the undamped law",
            )
        fd = self.fallback_damping
        _check("fallback_damping", fd, fin(fd) and fd > 0.0, "finite, > 0 m/rad")
        for name in ("feasibility_tolerance", "activity_tolerance", "equality_weight"):
            v = getattr(self, name)
            _check(name, v, fin(v) and v > 0.0, "finite, > 0")

    @property
    def n_joints(self) -> int:
        """Number of joints (columns of the Jacobians)."""
        return len(self.mobility_primary)

    @classmethod
    def from_right_arm_mask(
        cls,
        right_arm: Sequence[bool] | np.ndarray,
        *,
        arm_mobility: float = PAPER_ARM_MOBILITY,
        body_mobility: float = PAPER_BODY_MOBILITY,
        body_cost: float = PAPER_BODY_COST,
        arm_cost: float = PAPER_ARM_COST,
        **kwargs: Any,
    ) -> RedundancyConfig:
        """The paper's weights from a joint mask (True on the right-arm joints, Jacobian order).

        ``W1^-1 = diag(arm_mobility on the arm, body_mobility elsewhere)`` and
        ``W2 = diag(arm_cost on the arm, body_cost elsewhere)``; other fields via ``kwargs``.
        """
        mask = np.asarray(right_arm)
        if mask.ndim != 1 or mask.dtype != bool or not mask.any():
            raise ConfigError(
                f"right_arm mask {right_arm!r} is invalid; allowed: a 1-D boolean sequence, one "
                "entry per joint, True on at least one right-arm joint"
            )
        mob = np.where(mask, arm_mobility, body_mobility)
        cost = np.where(mask, arm_cost, body_cost)
        return cls(mobility_primary=tuple(mob), cost_secondary=tuple(cost), **kwargs)

    def backend_options(self) -> dict[str, Any]:
        """Settings passed to the QP backend: BACKEND_DEFAULT_OPTIONS overlaid with qp_options."""
        opts = dict(BACKEND_DEFAULT_OPTIONS.get(self.qp_backend, {}))
        opts.update(dict(self.qp_options))  # type: ignore[arg-type]
        if self.qp_backend == "osqp" and _osqp_major() < 1:  # OSQP 0.6 names
            if "polishing" in opts:
                opts["polish"] = opts.pop("polishing")
            opts.pop("raise_error", None)
        return opts


@dataclass(frozen=True, eq=False)
class TaskData:
    """The inputs of one tick, as given (validated); kept so the status can report residuals.

    ``J1`` (m, n) and ``v1`` (m,): level 1, m/rad | rad/rad and m/s | rad/s. ``J2`` (k, n) m/rad
    and ``v2`` (k,) m/s: the fist task (None for level 1 alone). ``lb``, ``ub`` (n,) rad/s: joint
    velocity bounds; ``G`` (r, n), ``h`` (r,): ``G q_dot <= h``. All world-aligned.
    """

    J1: np.ndarray
    v1: np.ndarray
    J2: np.ndarray | None = None
    v2: np.ndarray | None = None
    lb: np.ndarray | None = None
    ub: np.ndarray | None = None
    G: np.ndarray | None = None
    h: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class RedundancyProblem:
    """The QP of one tick, inspectable before it is solved (qpsolvers' names).

    ``min 1/2 x^T P x + q^T x  s.t.  G x <= h,  A x = b,  lb <= x <= ub``; ``P`` is the Hessian
    (not the null-space projector). The joint velocities are ``q_dot = x`` (rad/s) except in the
    ``"two-level-soft"`` formulation, whose variable is the closed form's null-space vector k
    and ``q_dot = x_offset + x_map @ x``. ``formulation`` names which exact mapping of
    docs/control_derivation.md was used: ``"level1"``, ``"level1-soft"``, ``"two-level"``,
    ``"two-level-soft"``.
    """

    P: np.ndarray  # (n, n) symmetric positive definite
    q: np.ndarray  # (n,)
    G: np.ndarray | None  # (r, n) general inequalities, e.g. the support-polygon bound
    h: np.ndarray | None  # (r,)
    A: np.ndarray | None  # (m, n) = J1 when level 1 is hard (damping_primary = 0)
    b: np.ndarray | None  # (m,) = v1
    lb: np.ndarray | None  # (n,) rad/s
    ub: np.ndarray | None  # (n,) rad/s
    formulation: str
    tasks: TaskData
    x_map: np.ndarray | None = None  # (n, n) q_dot = x_offset + x_map x; None: q_dot = x
    x_offset: np.ndarray | None = None  # (n,) rad/s
    build_time_us: float = 0.0

    @property
    def n(self) -> int:
        """Number of decision variables (= joints)."""
        return self.q.shape[0]

    def q_dot(self, x: np.ndarray) -> np.ndarray:
        """Joint velocities (n,) rad/s from a solution ``x`` of this QP."""
        if self.x_map is None:
            return x
        return self.x_offset + self.x_map @ x  # type: ignore[operator]

    def to_qpsolvers(self, sparse: bool = False) -> qpsolvers.Problem:
        """The same QP as a :class:`qpsolvers.Problem` (CSC matrices if ``sparse``)."""
        P, G, A = self.P, self.G, self.A
        if sparse:
            P = sp.csc_matrix(P)
            G = None if G is None else sp.csc_matrix(G)
            A = None if A is None else sp.csc_matrix(A)
        return qpsolvers.Problem(P, self.q, G, self.h, A, self.b, self.lb, self.ub)

    def __repr__(self) -> str:
        neq = 0 if self.A is None else self.A.shape[0]
        nin = 0 if self.G is None else self.G.shape[0]
        box = "none" if self.lb is None and self.ub is None else "on x"
        var = "q_dot" if self.x_map is None else "k (q_dot = x_offset + x_map k)"
        return (
            f"RedundancyProblem(formulation={self.formulation!r}, x={var}, n={self.n}, "
            f"equalities={neq}, inequalities={nin}, box={box}, "
            f"cond(P)={np.linalg.cond(self.P):.2e})"
        )


@dataclass(frozen=True)
class SolveStatus:
    """What happened in the last solve (PlaCo's dump_status spirit).

    Residuals are infinity norms: level 1 in m/s (CoM/feet position rows) and rad/s (foot
    orientation rows), the fist task in m/s. Joint indices follow the Jacobians' columns.
    """

    solver: str  # "closed_form" or "qp"
    backend: str  # "closed_form", a qpsolvers backend, or "damped_least_squares" (fallback)
    formulation: str
    primary_residual: float  # ||J1 q_dot - v1||_inf, m/s | rad/s (nan if no answer)
    secondary_residual: float | None  # ||J2 q_dot - v2||_inf, m/s; None without a fist task
    at_lower: tuple[int, ...]  # joints at their lower velocity bound
    at_upper: tuple[int, ...]  # joints at their upper velocity bound
    active_inequalities: tuple[int, ...]  # rows of G at h
    bound_violation: float  # rad/s, max amount q_dot leaves [lb, ub] (closed form ignores them)
    q_dot_max: float  # rad/s, ||q_dot||_inf
    build_time_us: float
    solve_time_us: float  # build excluded
    fallback_used: bool
    fallback_count: int  # total since the solver was made (or reset_counters)
    reason: str | None  # why the primary solver failed

    def table(self) -> str:
        """A readable table of tasks, constraints and timing."""
        sec = "-" if self.secondary_residual is None else f"{self.secondary_residual:.3e}"
        soft = "soft" if self.formulation.endswith("soft") else "hard"
        lines = [
            f"redundancy resolution: solver={self.solver} backend={self.backend} "
            f"formulation={self.formulation}",
            f"  {'task':<26}{'priority':<10}{'residual':>11}  units",
            f"  {'CoM/feet task residual':<26}{'1 (' + soft + ')':<10}"
            f"{self.primary_residual:>11.3e}"
            "  m/s (position rows), rad/s (foot orientation rows)",
            f"  {'fist task residual':<26}{'2 (soft)':<10}{sec:>11}  m/s",
            f"  joints at lower bound {list(self.at_lower)}, at upper bound {list(self.at_upper)}",
            f"  active rows of G q_dot <= h: {list(self.active_inequalities)}",
            f"  bound violation {self.bound_violation:.3e} rad/s, max |q_dot| "
            f"{self.q_dot_max:.3e} rad/s",
            f"  time: build {self.build_time_us:.1f} us, solve {self.solve_time_us:.1f} us",
            f"  fallback used: {self.fallback_used} (total {self.fallback_count})"
            + (f"; reason: {self.reason}" if self.reason else ""),
        ]
        return "\n".join(lines)


def velocity_bounds(
    q: np.ndarray,
    q_min: np.ndarray,
    q_max: np.ndarray,
    dt: float,
    v_max: np.ndarray | float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint position limits as velocity bounds for one tick, intersected with velocity limits.

    ``max((q_min - q)/dt, -v_max) <= q_dot <= min((q_max - q)/dt, v_max)``.

    Args:
        q: (n,) rad, current joint angles.
        q_min, q_max: (n,) rad, joint position limits.
        dt: s, tick length (> 0).
        v_max: (n,) or scalar rad/s, joint velocity limits (> 0); None for none.

    Returns:
        (lb, ub), each (n,) rad/s. Where q is beyond a limit by more than v_max dt, lb > ub and
        the QP is infeasible (NoSolutionFound).
    """
    if not (dt > 0.0 and math.isfinite(dt)):
        raise TaskInputError(f"dt = {dt!r} s is invalid; allowed: finite, > 0")
    inv_dt = 1.0 / dt
    lb = (np.asarray(q_min, dtype=float) - q) * inv_dt
    ub = (np.asarray(q_max, dtype=float) - q) * inv_dt
    if v_max is not None:
        vm = np.asarray(v_max, dtype=float)
        if np.any(vm <= 0.0):
            raise TaskInputError(f"v_max = {v_max!r} rad/s is invalid; allowed: > 0")
        np.maximum(lb, -vm, out=lb)
        np.minimum(ub, vm, out=ub)
    return lb, ub


def support_polygon_inequality(
    J_com_xy: np.ndarray,
    com_xy: np.ndarray,
    halfplanes_a: np.ndarray,
    halfplanes_b: np.ndarray,
    dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Keep the CoM ground projection inside a convex polygon after one tick: ``G q_dot <= h``.

    The polygon is ``{p : a_j^T p <= b_j}``; after one tick ``p + dt J_com_xy q_dot`` must stay in
    it, so ``G = dt A J_com_xy``, ``h = b - A p``. With the hard CoM task the CoM velocity is
    already fixed by level 1: this bound is then either inactive or makes the QP infeasible (a
    guard), and it acts as a real constraint only with ``damping_primary > 0``.

    Args:
        J_com_xy: (2, n) m/rad, x and y rows of the CoM Jacobian (relative to the support foot
            when the feet are fixed), world-aligned.
        com_xy: (2,) m, CoM ground projection, world-aligned.
        halfplanes_a: (r, 2) -, outward normals of the polygon's edges.
        halfplanes_b: (r,) m, offsets.
        dt: s, tick length.
    """
    a = np.asarray(halfplanes_a, dtype=float)
    return dt * (a @ J_com_xy), np.asarray(halfplanes_b, dtype=float) - a @ com_xy


def _as_matrix(name: str, x: object, cols: int) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 2 or a.shape[1] != cols:
        raise TaskInputError(f"{name} has shape {a.shape}; expected (rows, {cols})")
    # the sum is finite iff every entry is (barring overflow, which the exact check catches)
    if not math.isfinite(a.sum()) and not np.isfinite(a).all():
        raise TaskInputError(f"{name} has non-finite entries; check the kinematics")
    return a


def _as_vector(name: str, x: object, size: int, allow_inf: bool = False) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != (size,):
        raise TaskInputError(f"{name} has shape {a.shape}; expected ({size},)")
    if allow_inf:
        bad = bool(np.isnan(a).any())
    else:
        bad = not math.isfinite(a.sum()) and not np.isfinite(a).all()
    if bad:
        raise TaskInputError(f"{name} has non-finite entries")
    return a


def _cholesky(S: np.ndarray, what: str, damped: bool) -> np.ndarray:
    """Lower Cholesky factor of the SPD matrix ``S``, or SingularTaskError."""
    L, info = lapack.dpotrf(S, lower=1, clean=1)
    if info == 0:
        d = np.diagonal(L)
        dmax = d.max()
        if dmax > 0.0 and (d.min() / dmax) ** 2 >= _RCOND_MIN:
            return L
    hint = "raise the damping" if damped else "set a damping > 0"
    raise SingularTaskError(
        f"{what} is singular (rank-deficient task Jacobian, e.g. a stretched arm or a lost "
        f"foot row); {hint}"
    )


def _no_solution(backend: str, reason: str) -> NoSolutionFound:
    exc = NoSolutionFound(
        f"QP backend {backend!r} found no solution: {reason}. Check the joint limits and the "
        "commanded velocities, or set on_failure='damped_least_squares'"
    )
    exc.backend = backend  # type: ignore[attr-defined]
    exc.reason = reason  # type: ignore[attr-defined]
    return exc


def _backend_reason(sol: qpsolvers.Solution) -> str:
    info = (sol.extras or {}).get("info")
    status = getattr(info, "status", None)
    if status is not None:
        return f"status {status}"
    return "solver reported no solution (infeasible or failed)"


class RedundancySolver:
    """Joint velocities for the two-level task hierarchy of METHOD 3.4-3.5.

    One instance per robot: it caches the weight vectors, counts solves and fallbacks, and keeps
    the last tick for :meth:`status`. Not thread-safe.
    """

    def __init__(self, config: RedundancyConfig) -> None:
        self.config = config
        self.n = config.n_joints
        self._w1inv = np.asarray(config.mobility_primary)  # diag W1^-1
        self._w1 = 1.0 / self._w1inv  # diag W1
        self._w2 = np.asarray(config.cost_secondary)  # diag W2
        self._w2inv = 1.0 / self._w2
        self._w2w1inv = self._w2 * self._w1inv  # diag W2 W1^-1
        self._w2w1inv2 = self._w2 * self._w1inv**2  # diag W1^-1 W2 W1^-1
        self._l2w2 = config.damping_secondary**2 * self._w2  # diag lam2^2 W2
        self._rho = config.equality_weight * config.damping_secondary**2  # rho, scaled cost
        self._options = config.backend_options()
        self._sparse = config.qp_backend in _SPARSE_ONLY_BACKENDS
        self._osqp = (
            PersistentOSQP(self._options)
            if config.solver == "qp" and config.qp_backend == "osqp" and config.osqp_persistent
            else None
        )
        self.fallback_count = 0
        self.solve_count = 0
        self._last: dict[str, Any] | None = None

    def __repr__(self) -> str:
        c = self.config
        return (
            f"RedundancySolver(n={self.n}, solver={c.solver!r}, backend={c.qp_backend!r}, "
            f"damping=({c.damping_primary}, {c.damping_secondary}) m/rad, "
            f"on_failure={c.on_failure!r}, solves={self.solve_count}, "
            f"fallbacks={self.fallback_count})"
        )

    def reset_counters(self) -> None:
        """Zero ``fallback_count`` and ``solve_count``."""
        self.fallback_count = 0
        self.solve_count = 0

    def tasks(
        self,
        J1: np.ndarray,
        v1: np.ndarray,
        J2: np.ndarray | None = None,
        v2: np.ndarray | None = None,
        *,
        lb: np.ndarray | None = None,
        ub: np.ndarray | None = None,
        G: np.ndarray | None = None,
        h: np.ndarray | None = None,
    ) -> TaskData:
        """Validate one tick's inputs (shapes, finiteness) into a :class:`TaskData`.

        Raises:
            TaskInputError: wrong shape, NaN, or a missing half of a pair (J2/v2, G/h).
        """
        n = self.n
        J1 = _as_matrix("J1", J1, n)
        v1 = _as_vector("v1", v1, J1.shape[0])
        if J1.shape[0] > n:
            raise TaskInputError(f"J1 has {J1.shape[0]} rows > {n} joints: not a redundant task")
        if (J2 is None) != (v2 is None):
            raise TaskInputError("give both J2 and v2, or neither")
        if J2 is not None:
            J2 = _as_matrix("J2", J2, n)
            v2 = _as_vector("v2", v2, J2.shape[0])
        if lb is not None:
            lb = _as_vector("lb", lb, n, allow_inf=True)
        if ub is not None:
            ub = _as_vector("ub", ub, n, allow_inf=True)
        if (G is None) != (h is None):
            raise TaskInputError("give both G and h, or neither")
        if G is not None:
            G = _as_matrix("G", G, n)
            h = _as_vector("h", h, G.shape[0], allow_inf=True)
        return TaskData(J1, v1, J2, v2, lb, ub, G, h)

    # ------------------------------------------------------------------ closed form
    def closed_form(
        self,
        J1: np.ndarray,
        v1: np.ndarray,
        J2: np.ndarray | None = None,
        v2: np.ndarray | None = None,
        *,
        damping_primary: float | None = None,
        damping_secondary: float | None = None,
    ) -> np.ndarray:
        """The paper's law (eq. 13-14, 24 corrected): ``q_dot = J1+ v1 + P k``, (n,) rad/s.

        Ignores inequalities and does not touch the status or counters.

        Args:
            J1: (m, n) level-1 Jacobian (CoM/feet), m/rad and rad/rad rows.
            v1: (m,) level-1 velocity, m/s and rad/s.
            J2: (k, n) m/rad, fist Jacobian, or None for level 1 alone.
            v2: (k,) m/s, fist velocity command.
            damping_primary, damping_secondary: m/rad, override the config's values.

        Raises:
            SingularTaskError: a Gram matrix is singular and its damping is 0.
        """
        t = self.tasks(J1, v1, J2, v2)
        lam1 = self.config.damping_primary if damping_primary is None else damping_primary
        lam2 = self.config.damping_secondary if damping_secondary is None else damping_secondary
        return self._closed_form(t, lam1, lam2)

    def _closed_form(self, t: TaskData, lam1: float, lam2: float) -> np.ndarray:
        J1, v1, J2, v2 = t.J1, t.v1, t.J2, t.v2
        m = J1.shape[0]
        B = J1.T * self._w1inv[:, None]  # (n, m) W1^-1 J1^T
        S = J1 @ B  # (m, m) J1 W1^-1 J1^T
        if lam1 > 0.0:
            S.flat[:: m + 1] += lam1 * lam1
        L = _cholesky(S, "J1 W1^-1 J1^T (CoM/feet task)", lam1 > 0.0)
        if J2 is None or v2 is None:
            q_dot = B @ lapack.dpotrs(L, v1, lower=1)[0]
        else:
            k = J2.shape[0]
            rhs = np.empty((m, 1 + k))
            rhs[:, 0] = v1
            rhs[:, 1:] = (J2 @ B).T
            Y = lapack.dpotrs(L, rhs, lower=1)[0]  # S^-1 [v1, (J2 B)^T]
            q1 = B @ Y[:, 0]  # J1+ v1
            Jt = J2 - Y[:, 1:].T @ J1  # J~ = J2 P = J2 - J2 B S^-1 J1
            JtW = Jt * self._w2inv  # J~ W2^-1
            C = JtW @ Jt.T
            if lam2 > 0.0:
                C.flat[:: k + 1] += lam2 * lam2
            Lc = _cholesky(C, "J~ W2^-1 J~^T (fist task in the null space)", lam2 > 0.0)
            kv = JtW.T @ lapack.dpotrs(Lc, v2 - J2 @ q1, lower=1)[0]  # k = J~+_W2 (v2 - J2 q1)
            # q_dot = q1 + P k,  P k = k - B S^-1 J1 k
            q_dot = q1 + kv - B @ lapack.dpotrs(L, J1 @ kv, lower=1)[0]
        if not np.isfinite(q_dot).all():
            raise SingularTaskError("closed form gave non-finite joint velocities; add damping")
        return q_dot

    # ------------------------------------------------------------------ QP build
    def build_problem(
        self,
        J1: np.ndarray,
        v1: np.ndarray,
        J2: np.ndarray | None = None,
        v2: np.ndarray | None = None,
        *,
        lb: np.ndarray | None = None,
        ub: np.ndarray | None = None,
        G: np.ndarray | None = None,
        h: np.ndarray | None = None,
    ) -> RedundancyProblem:
        """Build (not solve) the QP whose answer equals :meth:`closed_form` when no
        inequality is active.

        Args:
            J1, v1, J2, v2: as :meth:`closed_form`.
            lb, ub: (n,) rad/s joint-velocity bounds (see :func:`velocity_bounds`); +-inf allowed.
            G, h: (r, n), (r,): ``G q_dot <= h`` (e.g. :func:`support_polygon_inequality`).

        Raises:
            SingularTaskError: J1 is rank deficient and damping_primary = 0.
        """
        return self._build(self.tasks(J1, v1, J2, v2, lb=lb, ub=ub, G=G, h=h))

    def _build(self, t: TaskData) -> RedundancyProblem:
        t0 = time.perf_counter_ns()
        n = self.n
        J1, v1, J2, v2 = t.J1, t.v1, t.J2, t.v2
        lam1 = self.config.damping_primary
        lam2 = self.config.damping_secondary
        A = b = x_map = x_offset = None
        G, h, lb, ub = t.G, t.h, t.lb, t.ub
        if J2 is None or v2 is None:
            if lam1 == 0.0:
                # min 1/2 q^T W1 q  s.t.  J1 q = v1                      (eq. 13, k = 0)
                H = np.diag(self._w1)
                c = np.zeros(n)
                A, b, form = J1, v1, "level1"
            else:
                # lam1^2 [1/2 q^T W1 q + 1/(2 lam1^2) ||J1 q - v1||^2]    (damped eq. 13)
                H = J1.T @ J1
                H.flat[:: n + 1] += (lam1 * lam1) * self._w1
                c = -(J1.T @ v1)
                form = "level1-soft"
        elif lam1 == 0.0:
            # lam2^2 [1/2 q^T M q + 1/(2 lam2^2) ||J2 q - v2||^2] + rho/2 ||J1 q - v1||^2
            # s.t. J1 q = v1;  M = W2 - W2 B (B^T W2 B)^-1 B^T W2,  B = W1^-1 J1^T, M q1 = 0
            W2Bt = J1 * self._w2w1inv  # (m, n) (W2 B)^T
            Sm = (J1 * self._w2w1inv2) @ J1.T  # (m, m) B^T W2 B
            L = _cholesky(Sm, "B^T W2 B = J1 W1^-1 W2 W1^-1 J1^T (CoM/feet task)", False)
            Z = lapack.dtrtrs(L, W2Bt, lower=1)[0]  # (m, n), Z^T Z = W2 B (B^T W2 B)^-1 B^T W2
            Z *= lam2
            H = J2.T @ J2
            H += (self._rho * J1.T) @ J1
            H -= Z.T @ Z
            H.flat[:: n + 1] += self._l2w2  # lam2^2 W2
            c = J2.T @ -v2
            c -= J1.T @ (self._rho * v1)
            A, b, form = J1, v1, "two-level"
        else:
            # soft level 1: the closed form's own coordinates. x = k, q_dot = q1 + P k,
            # min 1/2 ||J~ k - e||^2 + lam2^2/2 k^T W2 k,  inequalities mapped through P
            m = J1.shape[0]
            B = J1.T * self._w1inv[:, None]
            S = J1 @ B
            S.flat[:: m + 1] += lam1 * lam1
            L = _cholesky(S, "J1 W1^-1 J1^T + lam1^2 I (CoM/feet task)", True)
            rhs = np.empty((m, n + 1))
            rhs[:, 0] = v1
            rhs[:, 1:] = J1
            Y = lapack.dpotrs(L, rhs, lower=1)[0]
            x_offset = B @ Y[:, 0]  # q1 = J1+ v1
            x_map = -(B @ Y[:, 1:])
            x_map.flat[:: n + 1] += 1.0  # P = I - J1+ J1
            Jt = J2 @ x_map
            H = Jt.T @ Jt
            H.flat[:: n + 1] += (lam2 * lam2) * self._w2
            c = -(Jt.T @ (v2 - J2 @ x_offset))
            rows, rhs_h = [], []
            if ub is not None:
                rows.append(x_map)
                rhs_h.append(ub - x_offset)
            if lb is not None:
                rows.append(-x_map)
                rhs_h.append(x_offset - lb)
            if G is not None and h is not None:
                rows.append(G @ x_map)
                rhs_h.append(h - G @ x_offset)
            G = np.vstack(rows) if rows else None
            h = np.concatenate(rhs_h) if rhs_h else None
            lb = ub = None
            form = "two-level-soft"
        H += H.T
        H *= 0.5
        return RedundancyProblem(
            P=H, q=c, G=G, h=h, A=A, b=b, lb=lb, ub=ub, formulation=form, tasks=t,
            x_map=x_map, x_offset=x_offset, build_time_us=(time.perf_counter_ns() - t0) * 1e-3,
        )  # fmt: skip

    # ------------------------------------------------------------------ QP solve
    def solve_problem(self, problem: RedundancyProblem) -> np.ndarray:
        """Solve a problem from :meth:`build_problem` with the configured backend, (n,) rad/s.

        Raises:
            NoSolutionFound: infeasible bounds, a failed backend, or an answer outside the
                constraints by more than ``feasibility_tolerance`` (with ``on_failure="raise"``);
                attributes ``backend`` and ``reason``.
        """
        t0 = time.perf_counter_ns()
        backend = self.config.qp_backend
        try:
            q_dot = self._qp(problem, backend)
        except NoSolutionFound as exc:
            return self._fail(problem.tasks, problem.formulation, problem.build_time_us, exc, t0)
        self._record(problem.tasks, problem.formulation, problem.build_time_us, q_dot, backend, t0)
        return q_dot

    def _qp(self, pb: RedundancyProblem, backend: str) -> np.ndarray:
        t = pb.tasks
        if t.lb is not None and t.ub is not None and np.any(t.lb > t.ub):
            idx = np.flatnonzero(t.lb > t.ub).tolist()
            raise _no_solution(
                "pre-check", f"lower velocity bound above upper bound at joints {idx}"
            )
        try:
            if self._osqp is not None:
                xs, reason = self._osqp.solve(pb.P, pb.q, pb.A, pb.b, pb.G, pb.h, pb.lb, pb.ub)
            else:
                sol = qpsolvers.solve_problem(
                    pb.to_qpsolvers(self._sparse), solver=backend, **self._options
                )
                xs = sol.x if sol.found else None
                reason = None if xs is not None else _backend_reason(sol)
        except Exception as exc:  # a backend may raise anything: re-type it
            raise _no_solution(backend, f"{type(exc).__name__}: {exc}") from exc
        if xs is None:
            raise _no_solution(backend, reason or "solver reported no solution")
        x = pb.q_dot(xs)
        if not np.isfinite(x).all():
            raise _no_solution(backend, "non-finite solution")
        # check the answer against the tick's own constraints, in q_dot
        tol = self.config.feasibility_tolerance
        if pb.A is not None:
            r = float(np.abs(t.J1 @ x - t.v1).max())
            if r > tol:
                raise _no_solution(backend, f"level-1 residual {r:.2e} > {tol:.1e}")
        if t.lb is not None or t.ub is not None:
            xc = np.clip(x, t.lb, t.ub)
            viol = float(np.abs(xc - x).max())
            if viol > tol:
                raise _no_solution(backend, f"velocity bound violated by {viol:.2e} rad/s")
            x = xc  # within tolerance: snap onto the bounds
        if t.G is not None and t.h is not None:
            viol = float((t.G @ x - t.h).max())
            if viol > tol:
                raise _no_solution(backend, f"G q_dot <= h violated by {viol:.2e}")
        return x

    def _fail(
        self, t: TaskData, form: str, build_us: float, exc: SolverError, t0: int
    ) -> np.ndarray:
        if self.config.on_failure == "raise":
            default = self.config.qp_backend if self.config.solver == "qp" else "closed_form"
            self._record(t, form, build_us, None, str(getattr(exc, "backend", default)), t0, exc)
            raise exc
        fd = self.config.fallback_damping
        try:
            q_dot = self._closed_form(
                t, max(self.config.damping_primary, fd), max(self.config.damping_secondary, fd)
            )
        except SingularTaskError as exc2:  # only with overflow: the inputs are finite
            raise _no_solution("damped_least_squares", str(exc2)) from exc
        if t.lb is not None or t.ub is not None:  # where lb > ub the upper bound wins
            np.clip(q_dot, t.lb, t.ub, out=q_dot)
        self.fallback_count += 1
        self._record(t, form, build_us, q_dot, "damped_least_squares", t0, exc)
        return q_dot

    # ------------------------------------------------------------------ one call per tick
    def solve(
        self,
        J1: np.ndarray,
        v1: np.ndarray,
        J2: np.ndarray | None = None,
        v2: np.ndarray | None = None,
        *,
        lb: np.ndarray | None = None,
        ub: np.ndarray | None = None,
        G: np.ndarray | None = None,
        h: np.ndarray | None = None,
    ) -> np.ndarray:
        """Joint velocities q_dot (n,) rad/s for one tick with the configured solver.

        ``solver="closed_form"`` ignores the inequalities (the status reports their violation);
        ``solver="qp"`` builds and solves the QP. Arguments as :meth:`build_problem`.

        Raises:
            SingularTaskError, NoSolutionFound: with ``on_failure="raise"``; otherwise the
                damped closed form clipped to [lb, ub] is returned and ``fallback_count`` grows.
        """
        t = self.tasks(J1, v1, J2, v2, lb=lb, ub=ub, G=G, h=h)
        if self.config.solver == "qp":
            try:
                problem = self._build(t)
            except SingularTaskError as exc:
                return self._fail(t, "not built", 0.0, exc, time.perf_counter_ns())
            return self.solve_problem(problem)
        t0 = time.perf_counter_ns()
        try:
            q_dot = self._closed_form(t, self.config.damping_primary, self.config.damping_secondary)
        except SingularTaskError as exc:
            return self._fail(t, "closed-form", 0.0, exc, t0)
        self._record(t, "closed-form", 0.0, q_dot, "closed_form", t0)
        return q_dot

    # ------------------------------------------------------------------ status
    def _record(
        self,
        t: TaskData,
        form: str,
        build_us: float,
        q_dot: np.ndarray | None,
        backend: str,
        t0: int,
        exc: Exception | None = None,
    ) -> None:
        self.solve_count += 1
        self._last = {
            "tasks": t,
            "formulation": form,
            "build_time_us": build_us,
            "q_dot": q_dot,
            "backend": backend,
            "solve_time_us": (time.perf_counter_ns() - t0) * 1e-3,
            "reason": None if exc is None else str(exc),
        }

    def status(self) -> SolveStatus | None:
        """Status of the last solve (computed on demand, off the hot path); None before any."""
        last = self._last
        if last is None:
            return None
        t: TaskData = last["tasks"]
        x = last["q_dot"]
        nan = float("nan")
        at_lo: tuple[int, ...] = ()
        at_up: tuple[int, ...] = ()
        act: tuple[int, ...] = ()
        viol = 0.0
        r2: float | None = None if t.J2 is None else nan
        r1 = qmax = nan
        if x is not None:
            tol = self.config.activity_tolerance
            r1 = float(np.abs(t.J1 @ x - t.v1).max())
            if t.J2 is not None:
                r2 = float(np.abs(t.J2 @ x - t.v2).max())
            qmax = float(np.abs(x).max())
            if t.lb is not None:
                at_lo = tuple(np.flatnonzero(x <= t.lb + tol).tolist())
                viol = max(viol, float((t.lb - x).max()))
            if t.ub is not None:
                at_up = tuple(np.flatnonzero(x >= t.ub - tol).tolist())
                viol = max(viol, float((x - t.ub).max()))
            if t.G is not None and t.h is not None:
                act = tuple(np.flatnonzero(t.G @ x >= t.h - tol).tolist())
        return SolveStatus(
            solver=self.config.solver,
            backend=last["backend"],
            formulation=last["formulation"],
            primary_residual=r1,
            secondary_residual=r2,
            at_lower=at_lo,
            at_upper=at_up,
            active_inequalities=act,
            bound_violation=viol,
            q_dot_max=qmax,
            build_time_us=last["build_time_us"],
            solve_time_us=last["solve_time_us"],
            fallback_used=last["backend"] == "damped_least_squares",
            fallback_count=self.fallback_count,
            reason=last["reason"],
        )

    def dump_status(self, file: TextIO | None = sys.stdout) -> str:
        """Print (to ``file``; None for silent) and return a table of the last solve."""
        st = self.status()
        text = "redundancy resolution: no solve yet" if st is None else st.table()
        if file is not None:
            print(text, file=file)
        return text
