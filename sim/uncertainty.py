"""How far the robot it will meet may differ from the simulated one: ranges of the world's
parameters (``[uncertainty]``), reproducible draws from them, and one-at-a-time sweeps.

Each range is a pair ``[low, high]``. A *factor* multiplies the world's own value (the nominal
world is 1.0) and is drawn log-uniformly, so x0.5 and x2 are equally likely; a *value* replaces
the world's value and is drawn uniformly. The defaults are what a robotics user would call
modest for a small humanoid, each taken from the physics of the part:

========================  ============  ==========================================================
servo_stiffness           x0.8 - x1.2   position-servo gain of hobby-class servos varies by about
                                        +-20 % with supply voltage, temperature and unit
servo_damping_ratio       x0.8 - x1.2   the same for their velocity feedback
floor_stiffness           x0.5 - x2     a mat, a carpet or a hard floor under rubber soles
floor_damping_ratio       x0.8 - x1.2   the contact's damping *ratio*: the damping also follows
                                        sqrt(stiffness factor), so a stiffer floor is not an
                                        underdamped one
floor_friction            0.6 - 1.2     rubber soles on a dusty to a clean floor
ball_mass                 x0.8 - x1.2   the ball the paper hits (0.1 kg) and its neighbours
ball_stiffness            x0.7 - x1.4   a softer or harder ball (the contact is a calibrated spring)
ball_gap                  0 - 1.5 mm    where the ball stands: placed by hand within a millimetre
========================  ============  ==========================================================

A draw is a :class:`WorldDraw`: the parameter point and the :class:`WorldConfig` it gives. The
draws of :func:`draw_worlds` come from a ``numpy.random.Generator`` the caller seeds; the test set
of ``python -m hoapcom.robustness --test-worlds`` seeds it from :data:`TEST_SEED` on a stream
(:data:`TEST_STREAM`) that nothing else uses; a robust training run (``worlds = K > 0``) draws
each generation's K worlds from :func:`training_generator` (the run's seed and the generation,
on a stream of its own).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from hoapcom.sim.config import WorldConfig
from hoapcom.sim.errors import SimConfigError

from hoapcom.configs import Config, document, setting

__all__ = [
    "PARAMETERS",
    "TEST_SEED",
    "TEST_STREAM",
    "TRAIN_STREAM",
    "UncertaintyConfig",
    "WorldDraw",
    "apply_point",
    "draw_worlds",
    "sweep_points",
    "held_out_generator",
    "objective_words",
    "training_generator",
]

#: parameter -> (kind, the WorldConfig field it sets); "factor" multiplies, "value" replaces
PARAMETERS: dict[str, tuple[str, str]] = {
    "servo_stiffness": ("factor", "pd_kp"),
    "servo_damping_ratio": ("factor", "pd_damping_ratio"),
    "floor_stiffness": ("factor", "floor_stiffness"),
    "floor_damping_ratio": ("factor", "floor_damping"),
    "floor_friction": ("value", "floor_friction"),
    "ball_mass": ("factor", "ball_mass"),
    "ball_stiffness": ("factor", "ball_stiffness"),
    "ball_gap": ("value", "ball_gap"),
}

#: the held-out test set's seed and stream: ``SeedSequence(TEST_SEED, spawn_key=(TEST_STREAM,))``
TEST_SEED = 2007
TEST_STREAM = 0x7E57
#: the training worlds' stream: ``SeedSequence(run seed, spawn_key=(TRAIN_STREAM, generation))``
TRAIN_STREAM = 0x7A41


def _range(
    default: tuple[float, float], doc: str, unit: str, *, gt: float | None = None,
    ge: float | None = None, le: float | None = None,
) -> Any:  # fmt: skip
    return setting(default, doc=doc, unit=unit, gt=gt, ge=ge, le=le)


@document
@dataclass(frozen=True)
class UncertaintyConfig(Config):
    """Ranges ``[low, high]`` of the world's parameters: factors on the world's value (drawn
    log-uniformly) or values (drawn uniformly); ``[1, 1]`` or ``[v, v]`` fixes one. With
    ``worlds = K > 0`` an episodic learner scores each candidate on K worlds drawn from them."""

    _error: ClassVar[type[Exception]] = SimConfigError

    servo_stiffness: tuple[float, ...] = _range(
        (0.8, 1.2), "factor on world.pd_kp: servo gain spread of small servos", "x", gt=0.0
    )
    servo_damping_ratio: tuple[float, ...] = _range(
        (0.8, 1.2), "factor on world.pd_damping_ratio", "x", gt=0.0
    )
    floor_stiffness: tuple[float, ...] = _range(
        (0.5, 2.0),
        "factor on world.floor_stiffness (the damping follows its square root: the same ratio)",
        "x",
        gt=0.0,
    )
    floor_damping_ratio: tuple[float, ...] = _range(
        (0.8, 1.2), "factor on the floor contact's damping ratio", "x", gt=0.0
    )
    floor_friction: tuple[float, ...] = _range(
        (0.6, 1.2), "the floor's friction coefficient", "", gt=0.0
    )
    ball_mass: tuple[float, ...] = _range((0.8, 1.2), "factor on world.ball_mass", "x", gt=0.0)
    ball_stiffness: tuple[float, ...] = _range(
        (0.7, 1.4), "factor on world.ball_stiffness", "x", gt=0.0
    )
    ball_gap: tuple[float, ...] = _range(
        (0.0, 0.0015), "fist tip to ball surface at t = 0", "m", ge=0.0, le=0.05
    )
    # -- a robust objective for the episodic learners ----------------------------------------
    worlds: int = setting(
        0,
        ge=0,
        le=64,
        doc="K: each candidate is played on K worlds drawn from the ranges, the same K for every "
        "candidate of a generation, redrawn every generation; 0 = the nominal world only",
    )
    aggregate: str = setting(
        "mean",
        choices=("mean", "min", "cvar"),
        doc="a candidate's score over its K worlds: the mean return, the worst, or the mean of "
        "the worst cvar_fraction of them",
    )
    training_draw: str = setting(
        "uniform",
        choices=("uniform", "corners"),
        doc="how the K training worlds are drawn: uniform (as the held-out test set, whatever "
        "this says), or corners: every parameter at its low or its high edge, each with "
        "probability 1/2 (the hardest worlds of the box)",
    )
    cvar_fraction: float = setting(
        0.25, gt=0.0, le=1.0, doc="cvar: the share of the K worlds averaged (ceil(share K))"
    )
    from_episodes: int = setting(
        0,
        ge=0,
        doc="the robust objective from this many training episodes on (e.g. the restart's: a "
        "nominal global search with a robust local phase); 0 = from the start",
    )

    def _validate(self) -> None:
        for name in PARAMETERS:
            r = getattr(self, name)
            if len(r) != 2 or not r[0] <= r[1]:
                self._fail(name, list(r), "[low, high] with low <= high")

    def bounds(self, name: str) -> tuple[float, float]:
        """The range of one parameter; an unknown name is refused with the known ones."""
        if name not in PARAMETERS:
            raise SimConfigError(
                f"unknown uncertain parameter {name!r}: one of {', '.join(PARAMETERS)}",
                field=name,
                value=name,
            )
        lo, hi = getattr(self, name)
        return float(lo), float(hi)

    def nominal(self, world: WorldConfig) -> dict[str, float]:
        """The point of the nominal world: every factor 1, every value the world's own."""
        return {
            name: (1.0 if kind == "factor" else float(getattr(world, field)))
            for name, (kind, field) in PARAMETERS.items()
        }

    def sample(self, rng: np.random.Generator, corners: bool = False) -> dict[str, float]:
        """One point, every parameter drawn in the order of :data:`PARAMETERS`; ``corners``:
        each parameter at its low or its high edge, with probability 1/2."""
        point = {}
        for name, (kind, _) in PARAMETERS.items():
            lo, hi = self.bounds(name)
            if corners:
                point[name] = hi if int(rng.integers(2)) else lo
            elif kind == "factor":
                point[name] = float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
            else:
                point[name] = float(rng.uniform(lo, hi))
        return point


def objective_words(
    worlds: int, draw: str, aggregate: str, cvar_fraction: float | None = None
) -> str:
    """A robust objective in words, e.g. ``on 3 drawn corner worlds (min)``; a candidate on one
    world has no aggregate (``on 1 drawn corner world``); a CVaR's share where it is given."""
    corner = " corner" if draw == "corners" else ""
    if worlds == 1:
        return f"on 1 drawn{corner} world"
    share = aggregate == "cvar" and cvar_fraction is not None
    how = aggregate + (f" of the worst {cvar_fraction:g}" if share else "")
    return f"on {worlds} drawn{corner} worlds ({how})"


@dataclass(frozen=True)
class WorldDraw:
    """One world: its parameter point and the world configuration it gives."""

    index: int
    point: Mapping[str, float]
    world: WorldConfig

    def overrides(self) -> list[str]:
        """The world as ``--set`` strings on top of the nominal world (``world.FIELD=value``),
        every value written so that it reads back to the same float."""
        return [f"world.{k}={v!r}" for k, v in world_fields(self.world).items()]


def world_fields(world: WorldConfig) -> dict[str, float]:
    """The fields an uncertainty point can set, as the world holds them."""
    return {field: float(getattr(world, field)) for _, field in PARAMETERS.values()}


def apply_point(world: WorldConfig, point: Mapping[str, float]) -> WorldConfig:
    """The world at a parameter point (missing parameters stay nominal)."""
    unknown = sorted(set(point) - set(PARAMETERS))
    if unknown:
        raise SimConfigError(
            f"unknown uncertain parameter(s) {unknown}: the known ones are {', '.join(PARAMETERS)}",
            field=unknown[0],
            value=point[unknown[0]],
        )
    changes: dict[str, float] = {}
    for name, (kind, field) in PARAMETERS.items():
        if name not in point or name == "floor_damping_ratio":
            continue
        u = float(point[name])
        changes[field] = u if kind == "value" else float(getattr(world, field)) * u
    # the floor's damping keeps its ratio when the stiffness changes: c = 2 zeta sqrt(k m)
    k = float(point.get("floor_stiffness", 1.0))
    changes["floor_damping"] = (
        float(world.floor_damping) * math.sqrt(k) * float(point.get("floor_damping_ratio", 1.0))
    )
    return dataclasses.replace(world, **changes)


def draw_worlds(
    world: WorldConfig,
    config: UncertaintyConfig,
    n: int,
    rng: np.random.Generator,
    corners: bool = False,
) -> list[WorldDraw]:
    """``n`` worlds drawn from the ranges, in order (the same generator state, the same list);
    ``corners``: at the corners of the ranges' box (:meth:`UncertaintyConfig.sample`)."""
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise SimConfigError(f"worlds: {n!r}; give a whole number >= 1", field="worlds", value=n)
    out = []
    for i in range(n):
        point = config.sample(rng, corners)
        out.append(WorldDraw(i, point, apply_point(world, point)))
    return out


def training_generator(seed: int, generation: int) -> np.random.Generator:
    """The generator of one generation's training worlds (``[uncertainty] worlds > 0``): a
    function of the run's seed and the generation alone, so a resumed run draws the same worlds,
    on a stream (:data:`TRAIN_STREAM`) apart from the held-out test set's."""
    return np.random.default_rng(
        np.random.SeedSequence(int(seed), spawn_key=(TRAIN_STREAM, int(generation)))
    )


def held_out_generator(seed: int = TEST_SEED) -> np.random.Generator:
    """The test set's generator: its own stream, apart from every training seed."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(TEST_STREAM,)))


def sweep_points(
    world: WorldConfig, config: UncertaintyConfig, name: str, steps: int
) -> list[tuple[str, float, WorldDraw]]:
    """A one-at-a-time sweep of one parameter from the nominal world to each edge of its range.

    Returns ``(side, value, draw)`` for ``steps`` evenly spaced points per side (in log for a
    factor), nearest the nominal first; the other parameters stay nominal. A side whose edge is
    the nominal value has no points.
    """
    if steps < 1:
        raise SimConfigError(f"sweep steps: {steps}; give at least 1", field="steps", value=steps)
    lo, hi = config.bounds(name)
    kind, _ = PARAMETERS[name]
    centre = config.nominal(world)[name]
    out: list[tuple[str, float, WorldDraw]] = []
    for side, edge in (("low", lo), ("high", hi)):
        if (side == "low" and edge >= centre) or (side == "high" and edge <= centre):
            continue
        for j in range(1, steps + 1):
            f = j / steps
            if j == steps:
                value = edge
            elif kind == "factor":
                value = float(math.exp(math.log(centre) + f * (math.log(edge) - math.log(centre))))
            else:
                value = float(centre + f * (edge - centre))
            point = {name: value}
            out.append((side, value, WorldDraw(len(out), point, apply_point(world, point))))
    return out
