"""The redundancy solver: the CoM/feet task first, the fist task in its null space.

See :mod:`hoapcom.control.redundancy` for the laws; this module holds the closed form, the QP
built from it, the fallback and the bookkeeping of one tick.

Longer than 400 lines: one class whose closed form, QP and fallback share its cached
weights and its per-tick bookkeeping; splitting it would pass those around.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np
from scipy.linalg import lapack

from hoapcom.control.redundancy.backends import no_solution_error, solve_with_backend
from hoapcom.control.redundancy.config import RedundancyConfig
from hoapcom.control.redundancy.osqp_persistent import PersistentOSQP
from hoapcom.control.redundancy.problem import (
    RedundancyProblem,
    TaskData,
    TaskInputError,
)
from hoapcom.control.redundancy.status import SolveStatus
from hoapcom.errors import NoSolutionFound, SingularTaskError, SolverError

if TYPE_CHECKING:  # the tasks import Pinocchio; the solver itself works on matrices only
    from hoapcom.control.tasks import Task
    from hoapcom.kinematics import Kinematics

# Reciprocal-condition floor of the Cholesky factors of J W^-1 J^T (+ lam^2 I): below it the
# matrix is singular in double precision and the undamped law cannot be evaluated.
_RCOND_MIN = 1e-13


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


class RedundancySolver:
    """Joint velocities for the two-level task hierarchy of docs/method.md 3.4-3.5.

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

    @property
    def warm_started(self) -> bool:
        """Whether a solve depends on the previous one (the persistent OSQP workspace's warm
        start): then a restored controller state does not give the same next tick."""
        return self._osqp is not None

    def reset_counters(self) -> None:
        """Zero ``fallback_count`` and ``solve_count``."""
        self.fallback_count = 0
        self.solve_count = 0

    def _check(self, tasks: TaskData) -> TaskData:
        if not isinstance(tasks, TaskData):
            raise TypeError(
                f"expected a TaskData, got {type(tasks).__name__}: pass "
                "TaskData(J1, v1, J2, v2, lb=lb, ub=ub, G=G, h=h), or task objects to solve_tasks"
            )
        if tasks.n != self.n:
            raise TaskInputError(
                f"the tasks have {tasks.n} joint columns; this solver's config has {self.n} joints"
            )
        return tasks

    # ------------------------------------------------------------------ closed form
    def closed_form(
        self,
        tasks: TaskData,
        *,
        damping_primary: float | None = None,
        damping_secondary: float | None = None,
    ) -> np.ndarray:
        """The paper's law (eq. 13-14, 24 corrected): ``q_dot = J1+ v1 + P k``, (n,) rad/s.

        Ignores the inequalities of ``tasks`` and does not touch the status or counters.

        Args:
            tasks: the two levels (level 2 may be absent).
            damping_primary, damping_secondary: m/rad, override the config's values.

        Raises:
            SingularTaskError: a Gram matrix is singular and its damping is 0.
        """
        t = self._check(tasks)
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
    def build_problem(self, tasks: TaskData) -> RedundancyProblem:
        """Build (not solve) the QP whose answer equals :meth:`closed_form` when no
        inequality is active; its ``lb``, ``ub``, ``G``, ``h`` come from ``tasks``.

        Raises:
            SingularTaskError: J1 is rank deficient and damping_primary = 0.
        """
        return self._build(self._check(tasks))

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
            raise no_solution_error(
                "pre-check", f"lower velocity bound above upper bound at joints {idx}"
            )
        xs = solve_with_backend(pb, backend, self._options, self._osqp)
        x = pb.q_dot(xs)
        if not np.isfinite(x).all():
            raise no_solution_error(backend, "non-finite solution")
        # check the answer against the tick's own constraints, in q_dot
        tol = self.config.feasibility_tolerance
        if pb.A is not None:
            r = float(np.abs(t.J1 @ x - t.v1).max())
            if r > tol:
                raise no_solution_error(backend, f"level-1 residual {r:.2e} > {tol:.1e}")
        if t.lb is not None or t.ub is not None:
            xc = np.clip(x, t.lb, t.ub)
            viol = float(np.abs(xc - x).max())
            if viol > tol:
                raise no_solution_error(backend, f"velocity bound violated by {viol:.2e} rad/s")
            x = xc  # within tolerance: snap onto the bounds
        if t.G is not None and t.h is not None:
            viol = float((t.G @ x - t.h).max())
            if viol > tol:
                raise no_solution_error(backend, f"G q_dot <= h violated by {viol:.2e}")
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
            raise no_solution_error("damped_least_squares", str(exc2)) from exc
        if t.lb is not None or t.ub is not None:  # where lb > ub the upper bound wins
            np.clip(q_dot, t.lb, t.ub, out=q_dot)
        self.fallback_count += 1
        self._record(t, form, build_us, q_dot, "damped_least_squares", t0, exc)
        return q_dot

    # ------------------------------------------------------------------ one call per tick
    def solve(self, tasks: TaskData) -> np.ndarray:
        """Joint velocities q_dot (n,) rad/s for one tick with the configured solver.

        ``solver="closed_form"`` ignores the inequalities (the status reports their violation);
        ``solver="qp"`` builds and solves the QP.

        Raises:
            SingularTaskError, NoSolutionFound: with ``on_failure="raise"``; otherwise the
                damped closed form clipped to [lb, ub] is returned and ``fallback_count`` grows.
        """
        t = self._check(tasks)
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

    def solve_tasks(
        self,
        kin: Kinematics,
        hard: Sequence[Task],
        soft: Sequence[Task] = (),
        *,
        lb: np.ndarray | None = None,
        ub: np.ndarray | None = None,
        G: np.ndarray | None = None,
        h: np.ndarray | None = None,
    ) -> np.ndarray:
        """Joint velocities (n,) rad/s for task objects (:mod:`hoapcom.control.tasks`): the
        way to use the solver, as pink's and mink's ``solve_ik``.

        The ``hard`` tasks' rows form level 1 (equalities), the ``soft`` tasks' rows level 2
        (least squares in the null space of level 1, each block scaled by the square root of
        its task's weight), at the kinematics ``kin``; ``lb``, ``ub`` (n,) rad/s and ``G``,
        ``h`` as in :class:`TaskData`. Then :meth:`solve` on that :class:`TaskData`.
        """
        from hoapcom.control.tasks import stack_tasks

        J1, v1 = stack_tasks(kin, hard)
        J2, v2 = stack_tasks(kin, soft) if soft else (None, None)
        return self.solve(TaskData(J1, v1, J2, v2, lb=lb, ub=ub, G=G, h=h))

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

    def dump_status(self, file: TextIO | None = None) -> str:
        """A table of the last solve (:meth:`SolveStatus.table`), also printed to ``file`` if
        given (nothing is printed by default)."""
        st = self.status()
        text = "redundancy resolution: no solve yet" if st is None else st.table()
        if file is not None:
            print(text, file=file)
        return text
