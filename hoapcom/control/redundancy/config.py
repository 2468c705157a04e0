"""The configuration of the redundancy solver: weights, damping, backend (docs/method.md 3.4-3.5).

Weight convention (the paper's numbers read consistently only this way):

* ``mobility_primary`` holds the diagonal of ``W1^-1`` (a *mobility*: large = the joint moves
  freely). Paper: 0.01 on the right-arm joints, 1.0 elsewhere, so the CoM task barely uses the arm.
* ``cost_secondary`` holds the diagonal of ``W2`` (a *cost*: large = the joint is expensive).
  Paper: 3.0 on the "body joints" (every joint not in the right arm), 1.0 on the right arm.

:meth:`RedundancyConfig.paper` is the paper's preset for a robot; any other weights are a
:class:`RedundancyConfig` of their own.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import qpsolvers

from hoapcom.errors import ConfigError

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

_SOLVERS = ("closed_form", "qp")
_ON_FAILURE = ("raise", "damped_least_squares")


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

    @classmethod
    def paper(cls, robot: Any, **kwargs: Any) -> RedundancyConfig:
        """The paper's weights for ``robot`` (its ``right_arm`` joint group); other fields via
        ``kwargs``."""
        return cls.from_right_arm_mask(robot.mask("right_arm"), **kwargs)

    def backend_options(self) -> dict[str, Any]:
        """Settings passed to the QP backend: BACKEND_DEFAULT_OPTIONS overlaid with qp_options."""
        opts = dict(BACKEND_DEFAULT_OPTIONS.get(self.qp_backend, {}))
        opts.update(dict(self.qp_options))  # type: ignore[arg-type]
        if self.qp_backend == "osqp" and _osqp_major() < 1:  # OSQP 0.6 names
            if "polishing" in opts:
                opts["polish"] = opts.pop("polishing")
            opts.pop("raise_error", None)
        return opts
