"""CMA-ES through the ``cma`` package (Hansen), behind the ask/tell interface.

``covariance="full"`` is the standard (active) CMA-ES; ``"diagonal"`` is separable CMA-ES
(Ros & Hansen 2008, ``cma``'s ``CMA_diagonal``), whose learning rates scale with the dimension
and which suits 100 or more weights; ``"auto"`` picks diagonal from 100 weights on.

Every normal draw comes from the learner's ``numpy.random.Generator`` (``cma``'s ``randn``
option), so a run is reproducible from its seed. ``cma`` keeps a large internal state and is
normally saved with pickle; the checkpoint here is pickle-free instead: it stores the returns
of every generation so far and the generator's state at the start, and
:meth:`CMAES.load_state_dict` rebuilds the strategy by replaying ask/tell. The replay is
checked against the stored mean, step size and generator state bit for bit, so a checkpoint
written by another ``cma`` version that would continue differently is refused.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from hoapcom.learn.checkpoint import rng_from_state, rng_state
from hoapcom.learn.config import COVARIANCES
from hoapcom.learn.episodic import EpisodicLearner
from hoapcom.learn.errors import CheckpointError, LearnConfigError

#: ``covariance="auto"`` uses the diagonal (separable) model from this many weights on
DIAGONAL_FROM = 100


def resolve_covariance(covariance: str, n: int) -> str:
    """``"full"`` or ``"diagonal"`` for ``n`` weights (``"auto"``: diagonal from 100 on)."""
    if covariance not in COVARIANCES:
        raise LearnConfigError(
            f"cmaes_covariance = {covariance!r} is not known: allowed is one of {COVARIANCES}",
            field="cmaes_covariance",
            value=covariance,
        )
    if covariance == "auto":
        return "diagonal" if n >= DIAGONAL_FROM else "full"
    return covariance


class CMAES(EpisodicLearner):
    """CMA-ES (``cma.CMAEvolutionStrategy``) maximising the episode return."""

    kind = "cmaes"
    format = "learn.CMAES"

    def __init__(
        self,
        n: int,
        population: int,
        sigma: float,
        rng: np.random.Generator,
        theta0: np.ndarray | None = None,
        *,
        covariance: str = "auto",
    ) -> None:
        """See the module docstring."""
        super().__init__(n, population, sigma, rng, theta0)
        self.covariance = resolve_covariance(covariance, self.n)
        self._rng0 = rng_state(self.rng)
        self._history: list[np.ndarray] = []
        self._es = self._new_strategy()

    def _new_strategy(self) -> Any:
        import cma

        if self.n < 2:
            raise LearnConfigError(
                f"n = {self.n}: cma's CMA-ES needs at least 2 weights", field="n", value=self.n
            )
        gen = self.rng
        opts = {
            "popsize": self.population,
            "CMA_diagonal": self.covariance == "diagonal",
            "randn": lambda *shape: gen.standard_normal(shape),
            "seed": math.nan,  # the draws come from randn, i.e. from the learner's generator
            "verbose": -9,
            "verb_disp": 0,
            "verb_log": 0,
            # the budget is the caller's: no stopping rule may change what ask() returns
            "tolfun": 0.0,
            "tolfunhist": 0.0,
            "tolx": 0.0,
            "tolstagnation": 10**9,
            "maxiter": math.inf,
            "maxfevals": math.inf,
        }
        return cma.CMAEvolutionStrategy(self._theta0.copy(), self.sigma0, opts)

    @property
    def theta(self) -> np.ndarray:
        v = np.array(self._es.mean, dtype=float)
        v.flags.writeable = False
        return v

    @property
    def search_std(self) -> np.ndarray:
        """sigma times the square root of the covariance's diagonal (n,)."""
        v = np.array(self._es.stds, dtype=float)
        v.flags.writeable = False
        return v

    @property
    def step_size(self) -> float:
        """CMA-ES's global step size sigma [units of theta]."""
        return float(self._es.sigma)

    def _sample(self) -> np.ndarray:
        return np.array(self._es.ask(), dtype=float)

    def _update(self, candidates: np.ndarray, returns: np.ndarray) -> None:
        # cma minimises; copies, so that the caller's arrays stay untouched
        self._es.tell([c.copy() for c in candidates], (-returns).tolist())
        self._history.append(returns.copy())

    def _settings(self) -> dict[str, Any]:
        return {"covariance": self.covariance}

    def _state(self) -> dict[str, Any]:
        import cma

        return {
            "cma_version": cma.__version__,  # for the reader; the replay check decides
            "rng_start": self._rng0,
            "returns": np.array(self._history, dtype=float).reshape(-1, self.population),
            "mean": np.array(self._es.mean, dtype=float),
            "step_size": float(self._es.sigma),
            "rng": rng_state(self.rng),
        }

    def _load_state(self, state: Any, generation: int) -> None:
        if not isinstance(state, dict):
            raise CheckpointError("CMA-ES checkpoint has no 'state' table")
        try:
            returns = np.asarray(state["returns"], dtype=float)
            rng0 = state["rng_start"]
            mean = self._weights("checkpoint 'mean'", state["mean"], CheckpointError)
            step = float(state["step_size"])
            rng_end = state["rng"]
        except (KeyError, TypeError, ValueError) as exc:
            raise CheckpointError(f"CMA-ES checkpoint state is incomplete ({exc!r})") from None
        if returns.shape != (generation, self.population):
            raise CheckpointError(
                f"CMA-ES checkpoint holds returns of shape {returns.shape} for {generation} "
                f"generations of {self.population}: the file is inconsistent"
            )
        self.rng = rng_from_state(rng0)
        self._rng0 = rng_state(self.rng)
        self._history = []
        self._es = self._new_strategy()
        for r in returns:
            cand = np.array(self._es.ask(), dtype=float)
            self._update(cand, r)
        same = (
            np.array_equal(np.asarray(self._es.mean, dtype=float), mean)
            and float(self._es.sigma) == step
            and rng_state(self.rng) == rng_end
        )
        if not same:
            raise CheckpointError(
                "CMA-ES checkpoint: replaying its generations does not reproduce the stored "
                "mean, step size and generator state (another cma or numpy version?); resume "
                "with the versions that wrote it"
            )
