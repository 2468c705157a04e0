"""Inverted-pendulum PID: from a CoM velocity reference to an objective ZMP (docs/method.md 3.2).

Pendulum (linear inverted pendulum, LIP) per horizontal axis: ``x_ddot = w^2 (x - p)``.
Outer loop (eq. 11, corrected): ``v_ref = K_C (x_ref - x)``.
Inner loop (eq. 10, sign corrected): ``p_dot_obj = K_P e + K_I int(e) + K_D e_dot`` with
``e = x_dot - v_ref``; ``p_obj = int(p_dot_obj)``, clamped to the support polygon shrunk by a
margin. With ``p = p_obj`` the closed loop is ``s^3 + w^2 K_D s^2 + w^2 (K_P - 1) s + w^2 K_I``.

Both axes (x forward, y left) are handled at once with (2,) arrays, world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from hoapcom.configs import Config, document, setting
from hoapcom.errors import ConfigError
from hoapcom.geometry import SupportRegion
from hoapcom.geometry import readonly_view as _readonly_view
from hoapcom.robot import GRAVITY

__all__ = [
    "InvertedPendulumPid",
    "PendulumPidConfig",
    "capture_point",
    "closed_loop_poles",
    "is_stable",
    "stability_margin",
]


def capture_point(x: float, v: float, height: float, g: float = GRAVITY) -> float:
    """LIP capture point ``x + v / w``, ``w = sqrt(g / height)`` [m], per axis.

    With the ZMP held there the CoM comes to rest over it; with the ZMP anywhere short of it
    the CoM runs away past it. So a capture point beyond the sole's edge means no ankle (ZMP)
    strategy can stop the CoM. Args: CoM position x [m] and velocity v [m/s] along one axis,
    CoM height above the ZMP [m] (> 0), gravity [m/s^2].
    """
    if not height > 0.0:
        raise ConfigError(f"capture_point: CoM height {height!r} m must be > 0")
    return x + v / math.sqrt(g / height)


def is_stable(k_p: float, k_i: float, k_d: float, omega2: float) -> bool:
    """Routh–Hurwitz test of the LIP + PID closed loop (docs/method.md 3.2).

    ``s^3 + w^2 K_D s^2 + w^2 (K_P - 1) s + w^2 K_I`` is Hurwitz iff
    ``K_D > 0, K_P > 1, K_I > 0`` and ``w^2 K_D (K_P - 1) > K_I``.

    Args:
        k_p: dimensionless proportional gain.
        k_i: 1/s integral gain.
        k_d: s derivative gain.
        omega2: s^-2, pendulum ``w^2 = (z_ddot + g) / (z_com - z_zmp)`` (> 0).
    """
    return bool(k_d > 0.0 and k_p > 1.0 and k_i > 0.0 and omega2 * k_d * (k_p - 1.0) > k_i)


def closed_loop_poles(k_p: float, k_i: float, k_d: float, omega2: float) -> np.ndarray:
    """Roots of the continuous closed-loop polynomial (docs/method.md 3.2), for docs and checks.

    Args: as :func:`is_stable` (k_p -, k_i 1/s, k_d s, omega2 s^-2).

    Returns:
        (3,) complex, 1/s: roots of ``s^3 + w^2 K_D s^2 + w^2 (K_P - 1) s + w^2 K_I``.
    """
    return np.roots([1.0, omega2 * k_d, omega2 * (k_p - 1.0), omega2 * k_i])


def stability_margin(k_p: float, k_i: float, k_d: float, omega2: float) -> float:
    """Decay rate of the slowest closed-loop mode, 1/s: ``-max Re(pole)``; > 0 iff stable.

    Args: as :func:`is_stable` (k_p -, k_i 1/s, k_d s, omega2 s^-2).
    """
    return float(-np.max(closed_loop_poles(k_p, k_i, k_d, omega2).real))


@document
@dataclass(frozen=True)
class PendulumPidConfig(Config):
    """Gains and limits of :class:`InvertedPendulumPid`; defaults are docs/method.md 3.2's values.

    The PID gains are constant (eq. 10 of the paper has constant gains); ``omega2`` is used only
    to check stability at construction (``check_stability``). With the defaults the loop stays
    stable for any ``w^2 > K_I / (K_D (K_P - 1)) = 5 s^-2``, i.e. any CoM height below about
    2 m, so scheduling the gains on the measured ``w^2`` is not needed.
    """

    _error: ClassVar[type[Exception]] = ConfigError

    k_p: float = setting(3.4, ge=0.0, doc="proportional gain (docs/method.md 3.2: poles (s+6)^3)")
    k_i: float = setting(4.8, ge=0.0, unit="1/s", doc="integral gain (docs/method.md 3.2)")
    k_d: float = setting(0.40, ge=0.0, unit="s", doc="derivative gain (docs/method.md 3.2)")
    k_c: float = setting(
        2.0,
        ge=0.0,
        unit="1/s",
        doc="outer loop (choose, 1-4 1/s): mid-range, slower than the inner poles at 6 1/s",
    )
    omega2: float = setting(
        45.0, gt=0.0, unit="1/s^2", doc="nominal w^2, for the stability check only"
    )
    zmp_margin: float = setting(
        0.005,
        ge=0.0,
        le=0.05,
        unit="m",
        doc="objective ZMP kept this far inside the support polygon (choose: a tenth of a sole)",
    )
    integral_limit: float = setting(
        0.05,
        gt=0.0,
        finite=False,
        unit="m",
        doc="anti-windup: |int(e)| per axis, a CoM position error (inf disables the limit)",
    )
    derivative_cutoff_hz: float = setting(
        40.0,
        ge=0.0,
        unit="Hz",
        doc="first-order low-pass on e_dot; 0 disables (40 Hz: < 1.5 deg lag at 6 rad/s)",
    )
    derivative_on_measurement: bool = setting(
        True,
        doc="the D term differentiates x_dot, not x_dot - v_ref: the same poles, no kick when "
        "the policy changes v_ref (False: eq. 10 as printed)",
    )
    check_stability: bool = setting(
        True, doc="refuse gains that fail Routh-Hurwitz at omega2 (False to study them)"
    )

    def _validate(self) -> None:
        if self.check_stability and not is_stable(self.k_p, self.k_i, self.k_d, self.omega2):
            raise ConfigError(
                f"PendulumPidConfig gains k_p={self.k_p}, k_i={self.k_i}, k_d={self.k_d} are "
                f"unstable at omega2={self.omega2} s^-2; Routh-Hurwitz needs k_d > 0, k_p > 1, "
                "k_i > 0 and omega2*k_d*(k_p-1) > k_i (or set check_stability=False)",
                field="k_p",
                value=self.k_p,
            )

    def stability_margin(self, omega2: float | None = None) -> float:
        """Decay rate of the slowest closed-loop mode at ``omega2`` (s^-2, default nominal), 1/s."""
        w2 = self.omega2 if omega2 is None else omega2
        return stability_margin(self.k_p, self.k_i, self.k_d, w2)


class InvertedPendulumPid:
    """Inverted-pendulum PID for both horizontal axes: CoM velocity error -> objective ZMP.

    One :meth:`step` per control tick (period ``dt``):

    1. ``e = x_dot - v_ref``;
    2. ``e_dot``: finite difference of e (of x_dot alone with ``derivative_on_measurement``),
       low-passed (first order, ``derivative_cutoff_hz``);
       zero on the first tick after :meth:`reset` (no derivative kick from the initial state);
    3. ``int_e += e dt`` (then clipped per axis to ``+-integral_limit``);
    4. ``p_obj += (K_P e + K_I int_e + K_D e_dot) dt``;
    5. ``p_obj`` is projected onto the support polygon shrunk by ``zmp_margin``.

    Anti-windup (conditional integration, projected): when step 5 moves ``p_obj``, let ``n`` be
    the unit outward direction ``(p_unclamped - p_clamped) / |...|`` (a normal of the shrunk
    polygon there). If ``n . e > 0`` the integral increment of this tick would push ``p_obj``
    further out, so its component along ``n`` is removed (``int_e -= (n . e dt) n``); the
    tangential part keeps integrating, and an error pulling back inside always integrates. The
    ``p_obj`` integrator itself cannot wind up: it is stored clamped.

    Args:
        config: gains and limits.
        dt: s, control period (> 0).
    """

    #: Units of the entries of :meth:`status`.
    STATUS_UNITS: dict[str, str] = {
        "e": "m/s",
        "e_dot": "m/s^2",
        "int_e": "m",
        "p_dot_obj": "m/s",
        "p_obj": "m",
        "clamped": "-",
        "hold_reference": "m",
    }

    def __init__(self, config: PendulumPidConfig | None = None, dt: float = 1e-3) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ConfigError(f"dt = {dt!r} s is out of range; allowed: finite, > 0 s")
        self.config = PendulumPidConfig() if config is None else config
        self.dt = float(dt)
        fc = self.config.derivative_cutoff_hz
        # exact discretisation of the first-order low-pass tau y' = u - y (alpha = 1: no filter)
        self._alpha = 1.0 if fc == 0.0 else 1.0 - math.exp(-2.0 * math.pi * fc * self.dt)
        self._e = np.zeros(2)
        self._e_prev = np.zeros(2)
        self._e_dot = np.zeros(2)
        self._int_e = np.zeros(2)
        self._p_dot = np.zeros(2)
        self._p_obj = np.zeros(2)
        self._p_raw = np.zeros(2)
        self._tmp = np.zeros(2)
        self._tmp2 = np.zeros(2)
        self._v_ref = np.zeros(2)
        self._hold = np.zeros(2)
        self._first = True
        self._clamped = False
        self._region: SupportRegion | None = None
        self._p_obj_view = _readonly_view(self._p_obj)
        self._v_ref_view = _readonly_view(self._v_ref)

    def reset(self, com_xy: np.ndarray, zmp_xy: np.ndarray) -> None:
        """Start from rest: p_obj at the current ZMP, integrals zero, hold reference at the CoM.

        Args:
            com_xy: (2,) m, world frame: current CoM ground projection; stored as
                ``hold_reference`` (the baseline's "hold the CoM at its initial point").
            zmp_xy: (2,) m, world frame: current (measured or nominal) ZMP; initial p_obj, so the
                objective starts where the real ZMP is (bumpless start).
        """
        self._hold[:] = com_xy
        self._p_obj[:] = zmp_xy
        self._e.fill(0.0)
        self._e_prev.fill(0.0)
        self._e_dot.fill(0.0)
        self._int_e.fill(0.0)
        self._p_dot.fill(0.0)
        self._first = True
        self._clamped = False

    @property
    def hold_reference(self) -> np.ndarray:
        """(2,) m, world frame: the CoM position stored by :meth:`reset` (read-only view)."""
        return _readonly_view(self._hold)

    @property
    def p_obj(self) -> np.ndarray:
        """(2,) m, world frame: current objective ZMP (read-only view, updated by step)."""
        return self._p_obj_view

    def outer_loop(
        self, x_ref: np.ndarray, x: np.ndarray, out: np.ndarray | None = None
    ) -> np.ndarray:
        """Position outer loop (eq. 11, corrected): ``v_ref = K_C (x_ref - x)``.

        Args:
            x_ref: (2,) m, world frame: CoM position reference.
            x: (2,) m, world frame: measured CoM position.
            out: optional (2,) array for the result.

        Returns:
            (2,) m/s, world frame: velocity reference. Without ``out`` it is a read-only view of
            an internal buffer, overwritten by the next call: copy it to keep it.
        """
        res = self._v_ref if out is None else out
        np.subtract(x_ref, x, out=res)
        res *= self.config.k_c
        return self._v_ref_view if out is None else out

    def _region_for(self, polygon_xy: np.ndarray) -> SupportRegion:
        r = self._region
        if (
            r is None
            or r.polygon.shape != np.shape(polygon_xy)
            or not np.array_equal(r.polygon, polygon_xy)
        ):
            r = SupportRegion(polygon_xy, self.config.zmp_margin)
            self._region = r
        return r

    def step(
        self,
        com_vel_xy: np.ndarray,
        v_ref_xy: np.ndarray,
        polygon_xy: np.ndarray | SupportRegion | None = None,
    ) -> np.ndarray:
        """One control tick of eq. 10 (corrected): returns the objective ZMP.

        Args:
            com_vel_xy: (2,) m/s, world frame: measured CoM velocity x_dot.
            v_ref_xy: (2,) m/s, world frame: CoM velocity reference (outer loop or policy).
            polygon_xy: support polygon, (K, 2) m, world frame, convex, ccw vertices (see
                ``zmp.convex_hull_2d``; a rectangle from ``zmp.box_polygon``), shrunk internally
                by ``config.zmp_margin`` and cached while it does not change; or a prebuilt
                ``SupportRegion`` (its own margin is used); or None for no bound.

        Returns:
            (2,) m, world frame: objective ZMP p_obj; a read-only view overwritten by the next
            step (copy it to keep it).
        """
        c = self.config
        dt = self.dt
        e, e_prev, e_dot, int_e, tmp = self._e, self._e_prev, self._e_dot, self._int_e, self._tmp
        np.subtract(com_vel_xy, v_ref_xy, out=e)
        # the differentiated signal: e, or x_dot alone (derivative on measurement)
        d_sig = com_vel_xy if c.derivative_on_measurement else e
        if self._first:
            e_prev[:] = d_sig
            self._first = False
        # e_dot: low-passed finite difference
        np.subtract(d_sig, e_prev, out=tmp)
        tmp *= 1.0 / dt
        tmp -= e_dot
        tmp *= self._alpha
        e_dot += tmp
        e_prev[:] = d_sig
        # integral of e (increment kept in tmp for the anti-windup)
        np.multiply(e, dt, out=tmp)
        int_e += tmp
        # p_dot_obj = K_P e + K_I int_e + K_D e_dot
        p_dot = self._p_dot
        np.multiply(e, c.k_p, out=p_dot)
        tmp2 = self._tmp2
        np.multiply(int_e, c.k_i, out=tmp2)
        p_dot += tmp2
        np.multiply(e_dot, c.k_d, out=tmp2)
        p_dot += tmp2
        p_raw = self._p_raw
        np.multiply(p_dot, dt, out=p_raw)
        p_raw += self._p_obj
        self._clamped = False
        if polygon_xy is not None:
            region = (
                polygon_xy
                if isinstance(polygon_xy, SupportRegion)
                else self._region_for(polygon_xy)
            )
            self._clamped = region.clamp(p_raw, out=self._p_obj)
            if self._clamped:
                nx = p_raw[0] - self._p_obj[0]
                ny = p_raw[1] - self._p_obj[1]
                norm = math.hypot(nx, ny)
                if norm > 0.0:
                    nx /= norm
                    ny /= norm
                    push = nx * tmp[0] + ny * tmp[1]  # n . (e dt)
                    if push > 0.0:
                        int_e[0] -= push * nx
                        int_e[1] -= push * ny
        else:
            self._p_obj[:] = p_raw
        np.clip(int_e, -c.integral_limit, c.integral_limit, out=int_e)
        return self._p_obj_view

    @property
    def clamped(self) -> bool:
        """Whether the last step's p_obj was moved onto the shrunk support polygon."""
        return self._clamped

    def status(self) -> dict[str, np.ndarray | bool]:
        """Internal state after the last step (copies); units in :attr:`STATUS_UNITS`.

        Keys: ``e`` (2,) m/s, ``e_dot`` (2,) m/s^2, ``int_e`` (2,) m, ``p_dot_obj`` (2,) m/s,
        ``p_obj`` (2,) m, ``hold_reference`` (2,) m (all world frame), ``clamped`` bool.
        """
        return {
            "e": self._e.copy(),
            "e_dot": self._e_dot.copy(),
            "int_e": self._int_e.copy(),
            "p_dot_obj": self._p_dot.copy(),
            "p_obj": self._p_obj.copy(),
            "clamped": self._clamped,
            "hold_reference": self._hold.copy(),
        }

    def dump_status(self) -> str:
        """Human-readable :meth:`status`, one line per entry with units."""
        lines = [f"InvertedPendulumPid(dt={self.dt} s)"]
        for k, v in self.status().items():
            val = str(v) if isinstance(v, bool) else np.array2string(v, precision=5)
            lines.append(f"  {k:<15} {val} [{self.STATUS_UNITS[k]}]")
        return "\n".join(lines)

    def __repr__(self) -> str:
        c = self.config
        return (
            f"InvertedPendulumPid(k_p={c.k_p}, k_i={c.k_i} 1/s, k_d={c.k_d} s, k_c={c.k_c} 1/s, "
            f"dt={self.dt} s, margin={c.zmp_margin} m)"
        )
