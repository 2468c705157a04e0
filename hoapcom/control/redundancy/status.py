"""The status of the last redundancy solve, as data, with a text formatter (PlaCo's
``dump_status`` kept apart from printing)."""

from __future__ import annotations

from dataclasses import dataclass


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
