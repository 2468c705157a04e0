"""One tick's redundancy problem: the validated task inputs and the QP built from them.

:class:`TaskData` holds the stacked levels as given (level 1 hard, level 2 soft in its null
space); :class:`RedundancyProblem` the QP (qpsolvers' names) that equals the closed form when no
inequality is active; :func:`velocity_bounds` and :func:`support_polygon_inequality` build the
inequalities the QP can keep and the pseudo-inverse cannot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import qpsolvers
import scipy.sparse as sp

from hoapcom.errors import HoapcomError


class TaskInputError(HoapcomError, ValueError):
    """A task matrix or vector has the wrong shape or non-finite entries."""


@dataclass(frozen=True, eq=False)
class TaskData:
    """One tick's redundancy problem as matrices: the two task levels and the inequalities.

    ``J1`` (m, n) and ``v1`` (m,): level 1 (hard: the CoM/feet task), m/rad | rad/rad and
    m/s | rad/s. ``J2`` (k, n) m/rad and ``v2`` (k,) m/s: level 2 (soft, in the null space of
    level 1: the fist task), or None for level 1 alone. ``lb``, ``ub`` (n,) rad/s: joint-velocity
    bounds (+-inf allowed, see :func:`velocity_bounds`); ``G`` (r, n), ``h`` (r,): ``G q_dot <=
    h`` (see :func:`support_polygon_inequality`). All world-aligned; n is J1's column count.

    Constructing one validates it (shapes, finiteness, pairs given together) and stores float
    arrays; the solver's methods take it, and it is kept in the status so residuals can be
    reported. Built from task objects by :meth:`RedundancySolver.solve_tasks`.

    Raises:
        TaskInputError: a wrong shape, NaN (or inf outside the bounds), a missing half of a pair
            (J2/v2, G/h), or a level 1 with more rows than joints.
    """

    J1: np.ndarray
    v1: np.ndarray
    J2: np.ndarray | None = None
    v2: np.ndarray | None = None
    lb: np.ndarray | None = None
    ub: np.ndarray | None = None
    G: np.ndarray | None = None
    h: np.ndarray | None = None

    def __post_init__(self) -> None:
        J1 = np.asarray(self.J1, dtype=float)
        if J1.ndim != 2:
            raise TaskInputError(f"J1 has shape {J1.shape}; expected (rows, joints)")
        n = J1.shape[1]
        J1 = as_matrix("J1", J1, n)
        if J1.shape[0] > n:
            raise TaskInputError(f"J1 has {J1.shape[0]} rows > {n} joints: not a redundant task")
        fields = {"J1": J1, "v1": as_vector("v1", self.v1, J1.shape[0])}
        if (self.J2 is None) != (self.v2 is None):
            raise TaskInputError("give both J2 and v2, or neither")
        if self.J2 is not None:
            J2 = fields["J2"] = as_matrix("J2", self.J2, n)
            fields["v2"] = as_vector("v2", self.v2, J2.shape[0])
        for name in ("lb", "ub"):
            if getattr(self, name) is not None:
                fields[name] = as_vector(name, getattr(self, name), n, allow_inf=True)
        if (self.G is None) != (self.h is None):
            raise TaskInputError("give both G and h, or neither")
        if self.G is not None:
            G = fields["G"] = as_matrix("G", self.G, n)
            fields["h"] = as_vector("h", self.h, G.shape[0], allow_inf=True)
        for name, value in fields.items():
            object.__setattr__(self, name, value)

    @property
    def n(self) -> int:
        """Number of joints (the columns of J1)."""
        return int(self.J1.shape[1])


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


def as_matrix(name: str, x: object, cols: int) -> np.ndarray:
    """``x`` as a finite float matrix with ``cols`` columns, or TaskInputError naming it."""
    a = np.asarray(x, dtype=float)
    if a.ndim != 2 or a.shape[1] != cols:
        raise TaskInputError(f"{name} has shape {a.shape}; expected (rows, {cols})")
    # the sum is finite iff every entry is (barring overflow, which the exact check catches)
    if not math.isfinite(a.sum()) and not np.isfinite(a).all():
        raise TaskInputError(f"{name} has non-finite entries; check the kinematics")
    return a


def as_vector(name: str, x: object, size: int, allow_inf: bool = False) -> np.ndarray:
    """``x`` as a float vector of ``size`` entries without NaN (and without inf unless
    ``allow_inf``), or TaskInputError naming it."""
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
