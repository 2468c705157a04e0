"""ZMP compensation: from an objective ZMP to a CoM velocity command (docs/method.md 3.3, eq. 3-6).

Derivation (per horizontal axis, cart-table / LIP model, flat floor). For a CoM at x with height
``h = z_com - z_zmp`` above the ZMP plane and total vertical force ``f_z = M (g + z_ddot)``, the
ZMP is ``p = x - M h x_ddot / f_z``. Let the nominal (uncompensated) motion ``x_nom`` have the ZMP
``p_nom`` and write the compensated CoM as ``x = x_nom + dr``. Then

    p = p_nom + dr - M h dr_ddot / f_z,

and asking ``p = p_obj`` gives ``M h dr_ddot = f_z (dr + p_nom - p_obj)``. Its central difference
``dr_ddot ~ (dr[i+1] - 2 dr[i] + dr[i-1]) / dt^2`` is the paper's eq. 3 with its constant corrected:

    dr[i+1] = K (p_nom - p_obj) + dr[i] + (dr[i] - dr[i-1]) + K dr[i],   K = f_z dt^2 / (M h).

``dr`` is the accumulated CoM offset from the nominal CoM (not a per-tick increment); the CoM
velocity command is ``(dr[i+1] - dr[i]) / dt + x_dot_nom`` (eq. 5-6). The recursion alone is
unstable (``dr ~ cosh(w t)`` for a constant input): the inverted-pendulum PID closes the loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from hoapcom.configs import Config, document, setting
from hoapcom.errors import ConfigError
from hoapcom.geometry import readonly_view as _readonly_view

__all__ = ["ZmpCompensationConfig", "ZmpCompensator"]


@document
@dataclass(frozen=True)
class ZmpCompensationConfig(Config):
    """Options of :class:`ZmpCompensator`.

    ``measured_zmp_gain`` g (choose, docs/method.md 3.3: "a small measured-ZMP correction on top
    is an option, default off"): the compensator aims at ``p_obj + g (p_obj - p_meas)`` instead of
    ``p_obj``. If the real ZMP misses the model's by a slowly varying bias ``delta`` (unmodelled
    limb dynamics, a model-mass error), the tracking error shrinks from ``delta`` to
    ``delta / (1 + g)``. The measurement is one tick old, so the correction obeys
    ``c[i] = g (delta - c[i-1]) + ...``, stable for ``g < 1``; 0 (off) is the paper's scheme.
    """

    _error: ClassVar[type[Exception]] = ConfigError

    measured_zmp_gain: float = setting(
        0.0,
        ge=0.0,
        lt=1.0,
        doc="measured-ZMP correction g (choose, docs/method.md 3.3: default off, the paper's)",
    )


class ZmpCompensator:
    """CoM offset that makes the cart-table ZMP follow the objective ZMP, both axes at once.

    State: ``dr[i]`` and ``dr[i-1]``, (2,) m each, world frame (x forward, y left); both zero
    after :meth:`reset`, i.e. the CoM starts on its nominal trajectory at the nominal velocity.

    Args:
        config: options (see :class:`ZmpCompensationConfig`).
        dt: s, control period (> 0).
        mass: kg, total robot mass M (> 0); HOAP-2: 7.16 kg.
    """

    #: Units of the entries of :meth:`status`.
    STATUS_UNITS: dict[str, str] = {
        "dr": "m",
        "dr_prev": "m",
        "com_vel": "m/s",
        "k": "-",
        "p_target": "m",
    }

    def __init__(
        self, config: ZmpCompensationConfig | None = None, dt: float = 1e-3, mass: float = 7.16
    ) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ConfigError(f"dt = {dt!r} s is out of range; allowed: finite, > 0 s")
        if not (math.isfinite(mass) and mass > 0.0):
            raise ConfigError(f"mass = {mass!r} kg is out of range; allowed: finite, > 0 kg")
        self.config = ZmpCompensationConfig() if config is None else config
        self.dt = float(dt)
        self.mass = float(mass)
        self._dr = np.zeros(2)
        self._dr_prev = np.zeros(2)
        self._dr_next = np.zeros(2)
        self._u = np.zeros(2)
        self._target = np.zeros(2)
        self._vel = np.zeros(2)
        self._k = 0.0
        self._vel_view = _readonly_view(self._vel)

    def reset(self) -> None:
        """Zero the offset and its previous value (CoM on the nominal trajectory)."""
        self._dr.fill(0.0)
        self._dr_prev.fill(0.0)
        self._vel.fill(0.0)
        self._k = 0.0

    @property
    def offset(self) -> np.ndarray:
        """(2,) m, world frame: current accumulated CoM offset dr[i] (read-only view)."""
        return _readonly_view(self._dr)

    def gain(self, f_z: float, h: float) -> float:
        """Dimensionless K = f_z dt^2 / (M h) = w^2 dt^2.

        Args:
            f_z: N, total vertical contact force M (g + z_ddot) (> 0).
            h: m, CoM height above the ZMP plane, z_com - z_obj (> 0).
        """
        if not (f_z > 0.0 and math.isfinite(f_z)):
            raise ConfigError(
                f"f_z = {f_z!r} N is out of range; allowed: finite, > 0 N. With no foot on the "
                "ground the compensation is undefined: stop the stack, or pass M (g + z_ddot)"
            )
        if not (h > 0.0 and math.isfinite(h)):
            raise ConfigError(
                f"h = {h!r} m is out of range; allowed: finite, > 0 m (z_com - z_zmp)"
            )
        return f_z * self.dt * self.dt / (self.mass * h)

    def step(
        self,
        p_nom_xy: np.ndarray,
        p_obj_xy: np.ndarray,
        f_z: float,
        h: float,
        p_meas_xy: np.ndarray | None = None,
        com_vel_nom_xy: np.ndarray | None = None,
    ) -> np.ndarray:
        """One tick of eq. 3-6: advance dr and return the CoM velocity command.

        Args:
            p_nom_xy: (2,) m, world frame: ZMP of the nominal motion (static posture: the nominal
                CoM's ground projection). Not the measured ZMP (that counts the offset twice).
            p_obj_xy: (2,) m, world frame: objective ZMP (from the inverted-pendulum PID).
            f_z: N, total vertical force M (g + z_ddot) (> 0).
            h: m, CoM height above the ZMP plane (> 0).
            p_meas_xy: (2,) m, world frame: measured ZMP, used only when
                ``config.measured_zmp_gain > 0``; None (no contact) skips the correction.
            com_vel_nom_xy: (2,) m/s, world frame: nominal CoM velocity; None means 0.

        Returns:
            (2,) m/s, world frame: CoM velocity command ``(dr[i+1] - dr[i]) / dt + x_dot_nom``; a
            read-only view overwritten by the next step (copy it to keep it).
        """
        k = self.gain(f_z, h)
        self._k = k
        dr, dr_prev, dr_next, u, target = (
            self._dr,
            self._dr_prev,
            self._dr_next,
            self._u,
            self._target,
        )
        target[:] = p_obj_xy
        g = self.config.measured_zmp_gain
        if g > 0.0 and p_meas_xy is not None:
            # target = p_obj + g (p_obj - p_meas)
            np.subtract(p_obj_xy, p_meas_xy, out=u)
            u *= g
            target += u
        # u = p_nom - target + dr; dr_next = K u + 2 dr - dr_prev
        np.subtract(p_nom_xy, target, out=u)
        u += dr
        u *= k
        np.multiply(dr, 2.0, out=dr_next)
        dr_next -= dr_prev
        dr_next += u
        # velocity command
        vel = self._vel
        np.subtract(dr_next, dr, out=vel)
        vel *= 1.0 / self.dt
        if com_vel_nom_xy is not None:
            vel += com_vel_nom_xy
        dr_prev[:] = dr
        dr[:] = dr_next
        return self._vel_view

    def status(self) -> dict[str, np.ndarray | float]:
        """State after the last step (copies); units in :attr:`STATUS_UNITS`.

        Keys: ``dr`` (2,) m, ``dr_prev`` (2,) m, ``com_vel`` (2,) m/s, ``p_target`` (2,) m (the
        objective after the optional measured-ZMP correction), all world frame; ``k`` the last K.
        """
        return {
            "dr": self._dr.copy(),
            "dr_prev": self._dr_prev.copy(),
            "com_vel": self._vel.copy(),
            "k": self._k,
            "p_target": self._target.copy(),
        }

    def __repr__(self) -> str:
        return (
            f"ZmpCompensator(dt={self.dt} s, mass={self.mass} kg, "
            f"measured_zmp_gain={self.config.measured_zmp_gain})"
        )
