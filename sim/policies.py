"""CoM-velocity policies: every 50 ms, state (CoM x [m], t [s]) in, target CoM x velocity [m/s] out.

CoM x is the measured CoM relative to the support-polygon centre (what ``PunchEnv`` observes).

``None`` as an action means "hold": the controller's outer loop brings the CoM back to its
initial point (the paper's baseline). Built in: :class:`HoldPolicy`, :class:`ConstantPolicy`,
:class:`PiecewisePolicy`; :func:`parse_policy` turns ``"hold"`` / ``"constant:0.05"`` into one.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

from hoapcom.sim.errors import PolicyError


@runtime_checkable
class Policy(Protocol):
    """A CoM-velocity policy."""

    def __call__(self, com_x: float, t: float) -> float | None:
        """Target CoM x velocity [m/s] at CoM x [m, from the polygon centre], t [s]; None: hold."""
        ...


class HoldPolicy:
    """The paper's baseline: hold the CoM at its initial point (outer loop ``K_C``)."""

    def __call__(self, com_x: float, t: float) -> None:
        return None

    def __repr__(self) -> str:
        return "HoldPolicy()"


class ConstantPolicy:
    """A constant target CoM x velocity ``v`` [m/s] for ``t_on <= t < t_off``, hold elsewhere.

    Held for the whole episode (the default window), any v that is not tiny walks the CoM out of
    the support polygon; a window around the stroke (e.g. 3.5-4.0 s) is the useful probe.
    """

    def __init__(self, v: float, t_on: float = 0.0, t_off: float = math.inf) -> None:
        if not math.isfinite(v) or abs(v) > 1.0:
            raise PolicyError(f"constant policy velocity {v!r} m/s must be finite and |v| <= 1")
        if not t_on < t_off:
            raise PolicyError(f"constant policy window needs t_on < t_off, got {t_on}, {t_off}")
        self.v = float(v)
        self.t_on = float(t_on)
        self.t_off = float(t_off)

    def __call__(self, com_x: float, t: float) -> float | None:
        return self.v if self.t_on <= t < self.t_off else None

    def __repr__(self) -> str:
        return f"ConstantPolicy({self.v}, t_on={self.t_on}, t_off={self.t_off})"


class PiecewisePolicy:
    """Constant target CoM x velocities on disjoint windows, hold elsewhere.

    ``segments`` is a sequence of ``(v, t_on, t_off)``; e.g. ``[(-0.03, 3.0, 3.5), (0.06, 3.5,
    3.8)]`` draws the CoM back before the stroke and drives it forward during it.
    """

    def __init__(self, segments: list[tuple[float, float, float]]) -> None:
        if not segments:
            raise PolicyError("a piecewise policy needs at least one segment V@T0-T1")
        parts = sorted((ConstantPolicy(*seg) for seg in segments), key=lambda p: p.t_on)
        for a, b in zip(parts, parts[1:], strict=False):
            if b.t_on < a.t_off:
                raise PolicyError(
                    f"policy windows overlap: {a.t_on}-{a.t_off} s and {b.t_on}-{b.t_off} s"
                )
        self.parts = parts

    def __call__(self, com_x: float, t: float) -> float | None:
        for p in self.parts:
            if p.t_on <= t < p.t_off:
                return p.v
        return None

    def __repr__(self) -> str:
        segs = ", ".join(f"({p.v}, {p.t_on}, {p.t_off})" for p in self.parts)
        return f"PiecewisePolicy([{segs}])"


def parse_policy(spec: str) -> Policy:
    """``"hold"``, ``"constant:V"``, ``"constant:V@T0-T1"`` or several windows joined by ``+``:
    ``"constant:-0.03@3.0-3.5+0.06@3.5-3.8"`` (V in m/s, windows in s, hold outside them)."""
    if spec == "hold":
        return HoldPolicy()
    if spec.startswith("constant:"):
        body = spec.split(":", 1)[1]
        try:
            if "@" not in body:
                return ConstantPolicy(float(body))
            segments = []
            for part in body.split("+"):
                v_s, window = part.split("@", 1)
                t0, t1 = (float(x) for x in window.split("-", 1))
                segments.append((float(v_s), t0, t1))
        except ValueError:
            raise PolicyError(
                f"cannot read {spec!r}; use e.g. constant:0.05, constant:0.1@3.5-4.0 or "
                "constant:-0.03@3.0-3.5+0.06@3.5-3.8"
            ) from None
        if len(segments) == 1:
            return ConstantPolicy(*segments[0])
        return PiecewisePolicy(segments)
    raise PolicyError(f"unknown policy {spec!r}; use 'hold', 'constant:V' or a checkpoint path")
