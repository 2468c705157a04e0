"""Episodic policy search behind one ask/tell interface (PGPE, CMA-ES).

An episodic learner searches the weights ``theta`` of a deterministic policy directly: each
generation it proposes ``population`` candidate weight vectors (:meth:`EpisodicLearner.ask`),
the caller plays each as one deterministic episode and reports the episode returns in the
same order (:meth:`EpisodicLearner.tell`), and the learner moves its search distribution.
Its current deterministic policy is the distribution's mean, :attr:`EpisodicLearner.theta`.

Randomness comes only from the ``numpy.random.Generator`` given at construction, and
:meth:`EpisodicLearner.state_dict` holds everything needed to continue bit for bit, the
generator included. State dicts are plain dicts of numpy arrays and JSON values (no pickle),
so :func:`hoapcom.learn.save_checkpoint` can store them.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np
from hoapcom.learn.errors import (
    CheckpointError,
    LearnConfigError,
    LearnError,
    StateError,
    divergence,
)


class EpisodicLearner(ABC):
    """Base class: the ask/tell bookkeeping every episodic learner shares.

    Subclasses implement :meth:`_sample` (the candidates of the next generation, (population,
    n)), :meth:`_update` (move the distribution given the returns of those candidates) and the
    state of their distribution (:meth:`_state`, :meth:`_load_state`).
    """

    kind: ClassVar[str]
    format: ClassVar[str]
    version: ClassVar[int] = 1
    #: whether tell() takes one inequality constraint per candidate (see :meth:`tell`)
    constrained: bool = False

    def __init__(
        self,
        n: int,
        population: int,
        sigma: float,
        rng: np.random.Generator,
        theta0: np.ndarray | None = None,
    ) -> None:
        """n weights, ``population`` candidates per generation, initial search std ``sigma``
        [units of theta] around ``theta0`` (default zeros); every draw from ``rng``."""
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise LearnConfigError(f"n = {n!r}: the number of weights must be an int >= 1")
        if (
            isinstance(population, bool)
            or not isinstance(population, int | np.integer)
            or population < 2
        ):
            raise LearnConfigError(
                f"population = {population!r} is out of range: allowed is an integer >= 2 "
                "(candidates per generation)",
                field="population",
                value=population,
            )
        if not isinstance(sigma, int | float) or not (math.isfinite(sigma) and sigma > 0.0):
            raise LearnConfigError(
                f"sigma = {sigma!r} is out of range: allowed is a finite number > 0 (the "
                "initial search std of the weights)",
                field="sigma",
                value=sigma,
            )
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        self.n = int(n)
        self.population = int(population)
        self.sigma0 = float(sigma)
        self.rng = rng
        theta = np.zeros(self.n) if theta0 is None else self._weights("theta0", theta0)
        self._theta0 = theta.copy()
        self.generation = 0  # generations told so far
        self._pending: np.ndarray | None = None

    # ---------------------------------------------------------------- the interface
    @property
    @abstractmethod
    def theta(self) -> np.ndarray:
        """The mean of the search distribution (n,): the current deterministic policy."""

    @property
    @abstractmethod
    def search_std(self) -> np.ndarray:
        """The current per-weight search std (n,) [units of theta] (for reports)."""

    @property
    def restarts(self) -> list[int]:
        """The generations at which the search was restarted (a learner without restarts:
        none)."""
        return []

    def restart(self, theta: np.ndarray, sigma_factor: float) -> None:
        """Restart the search around ``theta`` (learners that support it: CMA-ES)."""
        raise LearnError(f"{self.kind}: this learner has no restart")

    @property
    def episodes(self) -> int:
        """Candidate episodes told so far (generation * population)."""
        return self.generation * self.population

    @property
    def asked(self) -> bool:
        """True between ask() and the tell() that answers it."""
        return self._pending is not None

    def ask(self) -> np.ndarray:
        """The candidates of the next generation: (population, n), a read-only array.

        Asking again before tell() returns the same candidates (nothing is drawn twice).
        """
        if self._pending is None:
            cand = np.array(self._sample(), dtype=float)
            if cand.shape != (self.population, self.n):  # pragma: no cover - subclass bug
                raise LearnError(f"{self.kind}: sampled {cand.shape}, not {self.candidates_shape}")
            if not np.isfinite(cand).all():
                raise divergence(f"{self.kind} candidate weights", episode=self.episodes)
            cand.flags.writeable = False
            self._pending = cand
        return self._pending

    def tell(
        self,
        returns: Any,
        constraints: Any = None,
        mean: tuple[float, float] | None = None,
    ) -> None:
        """Report the episode returns of the asked candidates, in the order ask() gave them.

        A :attr:`constrained` learner also needs each candidate's constraint value
        ``constraints`` (population,), feasible when <= 0, and ``mean`` = (return, constraint
        value) of the current mean :attr:`theta` played this generation, before the update.
        """
        if self._pending is None:
            raise LearnError(f"{self.kind}: tell() without a preceding ask()")
        r = self._finite_per_candidate("returns", returns)
        if not self.constrained:
            if constraints is not None or mean is not None:
                raise LearnError(
                    f"{self.kind}: this learner takes no constraint (build it constrained, "
                    "or tell() the returns only)"
                )
            self._update(self._pending, r)
        else:
            if constraints is None or mean is None:
                raise LearnError(
                    f"{self.kind}: a constrained learner needs tell(returns, constraints, "
                    "mean=(mean return, mean constraint))"
                )
            g = self._finite_per_candidate("constraints", constraints)
            m = np.asarray(mean, dtype=float)
            if m.shape != (2,) or not np.isfinite(m).all():
                raise StateError(
                    f"{self.kind}: mean must be (return, constraint value) of the mean policy, "
                    f"two finite numbers, got {mean!r}"
                )
            self._update_constrained(self._pending, r, g, (float(m[0]), float(m[1])))
        self._pending = None
        self.generation += 1

    def _finite_per_candidate(self, what: str, values: Any) -> np.ndarray:
        v = np.asarray(values, dtype=float)
        if v.shape != (self.population,):
            raise StateError(
                f"{self.kind}: tell() needs {self.population} {what} (one per candidate, in "
                f"order), got shape {v.shape}"
            )
        if not np.isfinite(v).all():
            raise divergence(
                "episode return" if what == "returns" else f"candidate {what}",
                episode=self.episodes,
                detail=f"{what} {v.tolist()}",
                hint="the environment returned it: check the simulator / reward computation",
            )
        return v

    def _update_constrained(
        self, candidates: np.ndarray, returns: np.ndarray, g: np.ndarray, mean: tuple[float, float]
    ) -> None:  # pragma: no cover - only constrained subclasses are built constrained
        raise NotImplementedError

    @property
    def candidates_shape(self) -> tuple[int, int]:
        return (self.population, self.n)

    # ---------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict[str, Any]:
        """The learner between generations: settings, distribution, generation, generator."""
        if self._pending is not None:
            raise LearnError(
                f"{self.kind}: state_dict() between ask() and tell(): checkpoint after tell()"
            )
        return {
            "format": self.format,
            "version": self.version,
            "kind": self.kind,
            "n": self.n,
            "population": self.population,
            "sigma0": self.sigma0,
            "settings": self._settings(),
            "theta0": self._theta0.copy(),
            "theta": np.array(self.theta, dtype=float),  # the mean (derived; for readers)
            "generation": self.generation,
            "episode": self.episodes,
            "state": self._state(),
        }

    def load_state_dict(self, d: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` output written by a learner built like this one."""
        if not isinstance(d, dict) or d.get("format") != self.format:
            found = d.get("format") if isinstance(d, dict) else type(d).__name__
            raise CheckpointError(
                f"not a {self.kind} state dict (format {found!r}, expected {self.format!r}): "
                "resume with the learner.kind the checkpoint was written by"
            )
        if d.get("version") != self.version:
            raise CheckpointError(
                f"{self.kind} state dict version {d.get('version')!r}, this code reads "
                f"{self.version}: use the matching hoapcom version"
            )
        mine = {
            "n": self.n,
            "population": self.population,
            "sigma0": self.sigma0,
            "settings": self._settings(),
        }
        diff = sorted(k for k in mine if d.get(k) != mine[k])
        theta0 = np.asarray(d.get("theta0"))
        if theta0.shape != self._theta0.shape or not np.array_equal(theta0, self._theta0):
            diff.append("theta0")
        if diff:
            raise CheckpointError(
                f"{self.kind} checkpoint differs from this learner in {diff}: build the learner "
                "with the checkpoint's own configuration"
            )
        gen = d.get("generation")
        if isinstance(gen, bool) or not isinstance(gen, int) or gen < 0:
            raise CheckpointError(f"checkpoint 'generation' must be an int >= 0, got {gen!r}")
        self._load_state(d.get("state"), gen)
        self.generation = gen
        self._pending = None

    # ---------------------------------------------------------------- for subclasses
    @abstractmethod
    def _sample(self) -> np.ndarray: ...

    @abstractmethod
    def _update(self, candidates: np.ndarray, returns: np.ndarray) -> None: ...

    @abstractmethod
    def _settings(self) -> dict[str, Any]:
        """The learner's own hyper-parameters as JSON values (checked on load)."""

    @abstractmethod
    def _state(self) -> dict[str, Any]: ...

    @abstractmethod
    def _load_state(self, state: Any, generation: int) -> None: ...

    def _weights(self, what: str, value: Any, error: type[Exception] = StateError) -> np.ndarray:
        arr = np.asarray(value)
        if arr.shape != (self.n,) or arr.dtype.kind not in "fiu" or not np.isfinite(arr).all():
            raise error(
                f"{what} must be a finite float array of shape ({self.n},), got {arr.dtype} "
                f"{arr.shape}"
            )
        return np.array(arr, dtype=np.float64)

    def __repr__(self) -> str:
        std = self.search_std
        return (
            f"{type(self).__name__}(n={self.n}, population={self.population}, "
            f"generation={self.generation}, search std {std.min():.3g}..{std.max():.3g})"
        )


def centered_ranks(returns: np.ndarray) -> np.ndarray:
    """Fitness shaping: the returns' ranks mapped evenly onto [-0.5, 0.5] (ties by position).

    The highest return gets 0.5, the lowest -0.5; the mean over a generation is 0. Invariant to
    any increasing transformation of the returns (a fall's penalty only has to rank last).
    """
    r = np.asarray(returns, dtype=float)
    ranks = np.empty(len(r))
    ranks[np.argsort(r, kind="stable")] = np.arange(len(r), dtype=float)
    return ranks / (len(r) - 1) - 0.5
