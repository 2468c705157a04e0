"""A Stable-Baselines3 model's training state as checkpoint data, without pickle.

:class:`Sb3Learner` holds what a PPO or SAC model continues from between two steps of the seed
loop (:mod:`hoapcom.app.sb3_seed`): the weights and optimiser states as arrays
(``model.get_parameters()``, SAC's entropy coefficient), the step counters, the random
generators SB3 draws from (torch's, numpy's and Python's global ones, the action space's), the
unfinished episode's actions and where they lead, and, for SAC, the filled part of the replay
buffer. A model is rebuilt from the run's config (:func:`hoapcom.app.sb3_env.new_model`) and
loaded with them (:func:`model_from_state`); :func:`policy_from_state` is a checkpoint's
deterministic policy, for the evaluations and the robustness checks.
"""

from __future__ import annotations

import random
from typing import Any

import numpy as np

from hoapcom.app.config import RunConfig
from hoapcom.app.sb3_env import ActionLog, Sb3Policy, SpacesOnly, new_model
from hoapcom.learn import CheckpointError, rng_from_state, rng_state

__all__ = ["BUFFER_FIELDS", "COUNTERS", "Sb3Learner", "model_from_state", "policy_from_state"]

#: the replay buffer's arrays kept in a checkpoint (SB3's ReplayBuffer fields)
BUFFER_FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def _plain(obj: Any) -> Any:
    """A torch state (tensors, dicts with int keys, tuples) as checkpoint values, tagged."""
    import torch

    if isinstance(obj, torch.Tensor):
        return {"t": obj.detach().cpu().numpy().copy()}
    if isinstance(obj, dict):
        return {"d": [[k, _plain(v)] for k, v in obj.items()]}
    if isinstance(obj, tuple):
        return {"u": [_plain(v) for v in obj]}
    if isinstance(obj, list):
        return [_plain(v) for v in obj]
    return obj


def _torch(obj: Any) -> Any:
    """The inverse of :func:`_plain`."""
    import torch

    if isinstance(obj, dict):
        if "t" in obj:
            return torch.from_numpy(np.array(obj["t"], copy=True))
        if "d" in obj:
            return {k: _torch(v) for k, v in obj["d"]}
        return tuple(_torch(v) for v in obj["u"])
    if isinstance(obj, list):
        return [_torch(v) for v in obj]
    return obj


#: the counters a model continues from (SB3 attributes; the rest is rebuilt from the config)
COUNTERS = ("num_timesteps", "_n_updates", "_episode_num")


class Sb3Learner:
    """A Stable-Baselines3 model's training state between two steps, as checkpoint data.

    ``params`` is ``model.get_parameters()`` in checkpoint values (None: no step taken yet),
    with SAC's ``log_ent_coef``; ``episode`` the finished training episodes; ``counters`` the
    model's step counters; ``rng`` the generators' states; ``last_obs`` and
    ``last_episode_starts`` what the model steps from next; ``actions`` the unfinished
    episode's actions (normalised), ``raw_obs`` and ``partial_return`` where they lead (the
    replay's check); ``buffer`` SAC's replay buffer (the filled part).
    """

    def __init__(self, kind: str, episode: int = 0, **state: Any) -> None:
        self.kind = kind
        self.episode = int(episode)
        self.params: dict[str, Any] | None = state.get("params")
        self.counters: dict[str, int] = dict(state.get("counters") or {})
        self.rng: dict[str, Any] | None = state.get("rng")
        self.last_obs: np.ndarray | None = state.get("last_obs")
        self.last_episode_starts: np.ndarray | None = state.get("last_episode_starts")
        actions = state.get("actions")
        self.actions = (
            np.zeros((0, 1)) if actions is None else np.asarray(actions, np.float64).reshape(-1, 1)
        )
        self.raw_obs: np.ndarray | None = state.get("raw_obs")
        self.partial_return = float(state.get("partial_return", 0.0))
        self.buffer: dict[str, Any] | None = state.get("buffer")

    # --- capture from a live model, restore into one
    def capture(self, model: Any, log: ActionLog) -> None:
        """Take the live model's state (after a step)."""
        import torch

        self.params = {k: _plain(v) for k, v in model.get_parameters().items()}
        if getattr(model, "log_ent_coef", None) is not None:
            self.params["log_ent_coef"] = _plain(model.log_ent_coef)
        self.counters = {k: int(getattr(model, k)) for k in COUNTERS}
        np_state: Any = np.random.get_state()  # noqa: NPY002 (SB3 draws from the global one)
        py_state = random.getstate()
        self.rng = {
            "torch": torch.get_rng_state().numpy().copy(),
            "numpy": {
                "keys": np.asarray(np_state[1], dtype=np.uint32).copy(),
                "pos": int(np_state[2]),
                "has_gauss": int(np_state[3]),
                "cached_gaussian": float(np_state[4]),
            },
            "random": {
                "version": int(py_state[0]),
                "state": [int(v) for v in py_state[1]],
                "gauss_next": py_state[2],
            },
            "action_space": rng_state(model.action_space.np_random),
        }
        self.last_obs = np.array(model._last_obs, copy=True)
        self.last_episode_starts = np.array(model._last_episode_starts, copy=True)
        self.actions = np.stack(log.actions).astype(np.float64) if log.actions else np.zeros((0, 1))
        self.raw_obs = None if log.raw_obs is None else log.raw_obs.copy()
        self.partial_return = log.episode_return if log.actions else 0.0
        rb = getattr(model, "replay_buffer", None)
        if rb is not None:
            n = rb.buffer_size if rb.full else rb.pos
            self.buffer = {"pos": int(rb.pos), "full": bool(rb.full)}
            for name in BUFFER_FIELDS:
                self.buffer[name] = np.array(getattr(rb, name)[:n], copy=True)

    def load_into(self, model: Any) -> None:
        """Set a fresh model of the same config to the captured weights, optimisers, counters,
        next observation and replay buffer (not the generators: :meth:`restore_rng`)."""
        import torch

        params = dict(self.params or {})
        log_ent = params.pop("log_ent_coef", None)
        model.set_parameters({k: _torch(v) for k, v in params.items()}, exact_match=True)
        if log_ent is not None:
            with torch.no_grad():
                model.log_ent_coef.copy_(_torch(log_ent))
        for k, v in self.counters.items():
            setattr(model, k, int(v))
        model._last_obs = np.array(self.last_obs, copy=True)
        model._last_episode_starts = np.array(self.last_episode_starts, copy=True)
        rb = getattr(model, "replay_buffer", None)
        if rb is not None and self.buffer is not None:
            b = self.buffer
            for name in BUFFER_FIELDS:
                part = np.asarray(b[name])
                getattr(rb, name)[: len(part)] = part
            rb.pos, rb.full = int(b["pos"]), bool(b["full"])

    def restore_rng(self, model: Any) -> None:
        """Set the global generators and the action space's to the captured states."""
        import torch

        r = self.rng
        if r is None:
            return
        torch.set_rng_state(torch.from_numpy(np.asarray(r["torch"], dtype=np.uint8).copy()))
        n = r["numpy"]
        np.random.set_state(  # noqa: NPY002
            (
                "MT19937",
                np.asarray(n["keys"], dtype=np.uint32),
                int(n["pos"]),
                int(n["has_gauss"]),
                float(n["cached_gaussian"]),
            )
        )
        p = r["random"]
        random.setstate((int(p["version"]), tuple(int(v) for v in p["state"]), p["gauss_next"]))
        model.action_space._np_random = rng_from_state(r["action_space"])

    # --- as checkpoint data
    def state_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"kind": self.kind, "episode": self.episode}
        if self.params is not None:
            d.update(
                params=self.params,
                counters=self.counters,
                rng=self.rng,
                last_obs=self.last_obs,
                last_episode_starts=self.last_episode_starts,
                actions=self.actions,
                raw_obs=self.raw_obs,
                partial_return=self.partial_return,
            )
        if self.buffer is not None:
            d["buffer"] = self.buffer
        return d

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> Sb3Learner:
        try:
            kind, episode = str(state["kind"]), int(state["episode"])
            rest = {k: v for k, v in state.items() if k not in ("kind", "episode")}
            if "params" in rest:
                for key in ("counters", "rng", "last_obs", "last_episode_starts", "actions"):
                    rest[key]  # noqa: B018 (must be there)
            return cls(kind, episode, **rest)
        except (KeyError, TypeError, ValueError) as exc:
            raise CheckpointError(
                f"the Stable-Baselines3 learner state is incomplete ({exc!r}): delete the seed "
                "folder to retrain it"
            ) from None


def model_from_state(config: RunConfig, learner: Sb3Learner, venv: Any, seed: int = 0) -> Any:
    """A model of the run's config with a checkpoint's state loaded (a CheckpointError if it
    does not fit); the generators are the caller's (:meth:`Sb3Learner.restore_rng`)."""
    model = new_model(config, seed, venv)
    try:
        learner.load_into(model)
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise CheckpointError(
            f"the Stable-Baselines3 state does not fit a {learner.kind} model of this config "
            f"({type(exc).__name__}: {str(exc)[:200]}): delete the seed folder to retrain it"
        ) from None
    return model


def policy_from_state(config: RunConfig, state: dict[str, Any]) -> Sb3Policy:
    """The deterministic policy of a checkpoint's Stable-Baselines3 learner state."""
    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv

    learner = Sb3Learner.from_state_dict(state)
    if learner.params is None:
        raise CheckpointError(
            "the Stable-Baselines3 checkpoint holds no model yet (no step trained): train it "
            "further, or play a checkpoint written after its first step"
        )
    torch.set_num_threads(1)
    model = model_from_state(config, learner, DummyVecEnv([SpacesOnly]))
    return Sb3Policy(model, config, learner.episode)
