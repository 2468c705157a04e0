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

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
import qpsolvers

from hoapcom.configs import Config, document, setting
from hoapcom.errors import ConfigError

# Paper values (docs/method.md 3.4), mapped onto this module's convention.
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


def _osqp_major() -> int:
    try:
        from importlib.metadata import version

        return int(version("osqp").split(".")[0])
    except Exception:  # not installed or unparsable: assume the current API
        return 1


@document
@dataclass(frozen=True)
class RedundancyConfig(Config):
    """Weights, damping and solver choice of :class:`RedundancySolver` (docs/method.md 3.4-3.5).

    Convention: ``mobility_primary[i]`` is the i-th diagonal entry of ``W1^-1`` (mobility of joint
    i in the CoM/feet task), ``cost_secondary[i]`` the i-th diagonal entry of ``W2`` (cost of
    joint i in the fist task); both dimensionless, one entry per joint in the Jacobians' column
    order. Build the paper's values with :meth:`from_right_arm_mask`.

    Damping ``lam`` enters as ``lam^2 I`` added to ``J W^-1 J^T``, so it carries the task's units
    per rad: m/rad for a position task (it is compared with the weighted singular values of the
    task Jacobian, m/rad). The damped inverse maps a task velocity of norm v to a joint velocity
    of W-norm at most ``v / (2 lam)``.
    """

    _error: ClassVar[type[Exception]] = ConfigError

    mobility_primary: tuple[float, ...] = setting(
        gt=0.0, doc="diag(W1^-1), one per joint (paper: 0.01 on the right arm, 1.0 elsewhere)"
    )
    cost_secondary: tuple[float, ...] = setting(
        gt=0.0, doc="diag(W2), one per joint (paper: 3.0 on the body joints, 1.0 on the arm)"
    )
    damping_primary: float = setting(
        0.0,
        ge=0.0,
        unit="m/rad",
        doc="0 = the paper's exact weighted pseudo-inverse (the CoM/feet Jacobian stays full "
        "rank while standing)",
    )
    damping_secondary: float = setting(
        1e-2,
        ge=0.0,
        unit="m/rad",
        doc="the fist task's damping (choose: worst-case 12 rad/s for the punch at any elbow "
        "angle, docs/control_derivation.md 5)",
    )
    solver: Literal["closed_form", "qp"] = setting(
        "qp", doc="qp: the QP that replaces the pseudo-inverse (docs/method.md 3.5)"
    )
    qp_backend: str = setting(
        "daqp", doc="the qpsolvers backend (daqp: the fastest installed, exact active set)"
    )
    qp_options: Mapping[str, Any] | tuple[tuple[str, Any], ...] = setting(
        (), doc="extra backend settings, merged over BACKEND_DEFAULT_OPTIONS[qp_backend]"
    )
    on_failure: Literal["raise", "damped_least_squares"] = setting(
        "raise",
        doc="raise a typed error, or use the closed form damped by fallback_damping, clipped "
        "to the bounds (counted)",
    )
    fallback_damping: float = setting(
        3e-2, gt=0.0, unit="m/rad", doc="floor on both dampings in the fallback (3x lam2)"
    )
    feasibility_tolerance: float = setting(
        1e-6,
        gt=0.0,
        doc="task units: a QP answer whose level-1 residual or bound violation exceeds this "
        "is a failed solve",
    )
    activity_tolerance: float = setting(
        1e-7, gt=0.0, unit="rad/s", doc="a joint within this of a bound counts as active"
    )
    equality_weight: float = setting(
        1.0, gt=0.0, doc="rho / lam2^2: makes the QP's Hessian positive definite (no effect)"
    )
    osqp_persistent: bool = setting(
        True,
        doc="with qp_backend osqp: one workspace across ticks, updated and warm-started",
    )

    def _validate(self) -> None:
        if len(self.cost_secondary) != len(self.mobility_primary):
            self._fail(
                "cost_secondary",
                f"length {len(self.cost_secondary)}",
                f"one entry per joint, as mobility_primary (length {len(self.mobility_primary)})",
            )
        opts = dict(self.qp_options)
        if not all(isinstance(k, str) for k in opts):
            self._fail("qp_options", self.qp_options, "a mapping with str keys")
        object.__setattr__(self, "qp_options", tuple(sorted(opts.items())))
        if self.solver == "qp":
            if self.qp_backend not in qpsolvers.available_solvers:
                self._fail(
                    "qp_backend",
                    self.qp_backend,
                    f"an installed qpsolvers backend {sorted(qpsolvers.available_solvers)} "
                    "(pip install 'hoapcom[solvers]' for daqp and proxqp)",
                )
            if not self.damping_secondary > 0.0:
                self._fail(
                    "damping_secondary",
                    self.damping_secondary,
                    "> 0 m/rad with solver='qp' (the fist task is a soft task of weight "
                    "1/damping_secondary^2); use solver='closed_form' for the undamped law",
                )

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
