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

``constrained=True`` adds one inequality constraint ``g <= 0`` per candidate (for the punch: the
episode's largest sole tilt over its bound), handled by ``cma``'s augmented Lagrangian
(``cma.constraints_handler.AugmentedLagrangian``, Atamna et al. 2017): each generation its
coefficients are set from the candidates' returns and constraint values and updated from the
mean's, and CMA-ES ranks the candidates by ``-return + penalty(g)``. The penalty grows with
how far each candidate violates the constraint, so the ranking sees a near miss and a wide miss
apart instead of one cliff, and the coefficients adapt until the mean lies on the boundary.
Its state is rebuilt by the same replay (the constraint values and the mean's
plays are stored with the returns).

:meth:`CMAES.restart` starts a new strategy around a given point (for the punch: the best
standing play of the run so far) with a fraction of the current per-weight search stds as its
initial stds (``cma``'s ``CMA_stds``): a local search after the global one. Restarts are part of
the state and replayed at their generation.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from hoapcom.learn.checkpoint import rng_from_state, rng_state
from hoapcom.learn.config import COVARIANCES
from hoapcom.learn.episodic import EpisodicLearner
from hoapcom.learn.errors import CheckpointError, LearnConfigError, LearnError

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
        constrained: bool = False,
    ) -> None:
        """See the module docstring."""
        super().__init__(n, population, sigma, rng, theta0)
        self.covariance = resolve_covariance(covariance, self.n)
        self.constrained = bool(constrained)
        self._rng0 = rng_state(self.rng)
        self._history: list[np.ndarray] = []
        self._g_history: list[np.ndarray] = []
        self._mean_history: list[tuple[float, float]] = []
        self._restarts: list[tuple[int, np.ndarray, float]] = []
        self._es = self._new_strategy()
        self._al = self._new_lagrangian()

    def _new_lagrangian(self) -> Any:
        if not self.constrained:
            return None
        from cma.constraints_handler import AugmentedLagrangian

        al = AugmentedLagrangian(self.n)
        al.logging = False
        return al

    def _new_strategy(
        self, x0: np.ndarray | None = None, sigma0: float | None = None, stds: Any = None
    ) -> Any:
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
        if stds is not None:
            opts["CMA_stds"] = stds
        x = self._theta0.copy() if x0 is None else x0.copy()
        return cma.CMAEvolutionStrategy(x, self.sigma0 if sigma0 is None else sigma0, opts)

    @property
    def restarts(self) -> list[int]:
        """The generations at which the strategy was restarted (:meth:`restart`)."""
        return [g for g, _, _ in self._restarts]

    def restart(self, theta: np.ndarray, sigma_factor: float) -> None:
        """A new strategy around ``theta`` (n,), each weight's initial search std
        ``sigma_factor`` times its current one; between generations only."""
        if self.asked:
            raise LearnError(f"{self.kind}: restart() between ask() and tell()")
        x = self._weights("restart theta", theta, LearnConfigError)
        f = float(sigma_factor)
        if not (math.isfinite(f) and f > 0.0):
            raise LearnConfigError(
                f"restart sigma_factor = {sigma_factor!r}: allowed is a finite number > 0",
                field="restart_sigma_factor",
                value=sigma_factor,
            )
        self._apply_restart(x, f)
        self._restarts.append((self.generation, x.copy(), f))

    def _apply_restart(self, theta: np.ndarray, factor: float) -> None:
        stds = np.array(self._es.stds, dtype=float)
        self._es = self._new_strategy(theta, factor, stds)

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

    def _update_constrained(
        self, candidates: np.ndarray, returns: np.ndarray, g: np.ndarray, mean: tuple[float, float]
    ) -> None:
        # cma minimises: f = -return; one constraint per candidate
        f = (-returns).tolist()
        gs = [[float(x)] for x in g]
        self._al.set_coefficients(f, gs)
        self._al.update(-mean[0], [mean[1]])
        penalised = [fi + float(sum(self._al(gi))) for fi, gi in zip(f, gs, strict=True)]
        self._es.tell([c.copy() for c in candidates], penalised)
        self._history.append(returns.copy())
        self._g_history.append(g.copy())
        self._mean_history.append(mean)

    @property
    def lagrangian(self) -> tuple[float, float] | None:
        """The augmented Lagrangian's coefficients (lambda, mu) of the constraint, or None."""
        if self._al is None or self._al.lam is None:
            return None
        return float(np.ravel(self._al.lam)[0]), float(np.ravel(self._al.mu)[0])

    def _settings(self) -> dict[str, Any]:
        # "constrained" only when set, so that unconstrained checkpoints keep their settings
        s: dict[str, Any] = {"covariance": self.covariance}
        if self.constrained:
            s["constrained"] = True
        return s

    def _state(self) -> dict[str, Any]:
        import cma

        state: dict[str, Any] = {
            "cma_version": cma.__version__,  # for the reader; the replay check decides
            "rng_start": self._rng0,
            "returns": np.array(self._history, dtype=float).reshape(-1, self.population),
            "mean": np.array(self._es.mean, dtype=float),
            "step_size": float(self._es.sigma),
            "rng": rng_state(self.rng),
        }
        if self._restarts:
            state["restart_generations"] = np.array([g for g, _, _ in self._restarts])
            state["restart_thetas"] = np.array([t for _, t, _ in self._restarts], dtype=float)
            state["restart_factors"] = np.array([f for _, _, f in self._restarts], dtype=float)
        if self.constrained:
            state["constraints"] = np.array(self._g_history, dtype=float).reshape(
                -1, self.population
            )
            state["mean_plays"] = np.array(self._mean_history, dtype=float).reshape(-1, 2)
            lag = self.lagrangian
            state["lagrangian"] = np.array([math.nan, math.nan] if lag is None else lag)
        return state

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
        if self.constrained:
            try:
                gs = np.asarray(state["constraints"], dtype=float)
                means = np.asarray(state["mean_plays"], dtype=float)
                lag = np.asarray(state["lagrangian"], dtype=float)
            except (KeyError, TypeError, ValueError) as exc:
                raise CheckpointError(
                    f"constrained CMA-ES checkpoint has no constraint history ({exc!r})"
                ) from None
            if gs.shape != returns.shape or means.shape != (generation, 2):
                raise CheckpointError(
                    f"CMA-ES checkpoint holds constraints {gs.shape} and mean plays "
                    f"{means.shape} for {generation} generations: the file is inconsistent"
                )
        try:
            restarts = {
                int(g): (np.asarray(t, dtype=float), float(f))
                for g, t, f in zip(
                    np.asarray(state.get("restart_generations", []), dtype=int),
                    np.asarray(state.get("restart_thetas", np.zeros((0, self.n))), dtype=float),
                    np.asarray(state.get("restart_factors", []), dtype=float),
                    strict=True,
                )
            }
        except (TypeError, ValueError) as exc:
            raise CheckpointError(f"CMA-ES checkpoint restarts are unreadable ({exc!r})") from None
        if any(g > generation or t.shape != (self.n,) for g, (t, _) in restarts.items()):
            raise CheckpointError("CMA-ES checkpoint restarts are inconsistent with its history")
        self.rng = rng_from_state(rng0)
        self._rng0 = rng_state(self.rng)
        self._history, self._g_history, self._mean_history = [], [], []
        self._restarts = []
        self._es = self._new_strategy()
        self._al = self._new_lagrangian()
        for k in range(generation + 1):
            if k in restarts:
                t, f = restarts[k]
                self._apply_restart(t, f)
                self._restarts.append((k, t.copy(), f))
            if k == generation:
                break
            r = returns[k]
            cand = np.array(self._es.ask(), dtype=float)
            if self.constrained:
                self._update_constrained(cand, r, gs[k], (float(means[k, 0]), float(means[k, 1])))
            else:
                self._update(cand, r)
        same = (
            np.array_equal(np.asarray(self._es.mean, dtype=float), mean)
            and float(self._es.sigma) == step
            and rng_state(self.rng) == rng_end
        )
        if self.constrained:
            now = self.lagrangian
            same = same and np.array_equal(
                np.array([math.nan, math.nan] if now is None else now), lag, equal_nan=True
            )
        if not same:
            raise CheckpointError(
                "CMA-ES checkpoint: replaying its generations does not reproduce the stored "
                "mean, step size and generator state (another cma or numpy version?); resume "
                "with the versions that wrote it"
            )
