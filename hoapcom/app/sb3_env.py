"""The punch as Stable-Baselines3 sees it: normalised observations and actions, a model's state.

A deep-RL baseline (``learner.kind = "ppo"`` or ``"sac"``, :mod:`hoapcom.app.sb3_seed`) learns
on :class:`hoapcom.sim.gym_env.PunchGymEnv` with the run's task, world and balance settings,
so its episodes follow the same rules as every other learner's: the stand after the episode and
the heel rule are falls, the reward is the paper's.

- **observation**: the state the basis learners see (:func:`hoapcom.app.adapters.make_scaler`:
  CoM x in the learner's box, t in seconds) mapped affinely onto [-1, 1] by the basis' box
  (``learner.x_low..x_high``, ``learner.t_low..t_high``): :func:`observation`. A fixed map,
  so no running statistics to checkpoint (no ``VecNormalize``).
- **action**: the env's ``normalize_actions``: the box [-1, 1] means
  [``learner.action_low``, ``learner.action_high``] m/s.
- :class:`ActionLog` keeps the actions of the episode under way: a checkpoint taken between two
  steps of an episode stores them, and a resume replays them on a fresh env (the simulation is
  deterministic) to the very state the checkpoint left.
- :class:`Sb3Learner` is a model's training state as checkpoint data: the model in
  Stable-Baselines3's own zip format (bytes), the random generators it draws from (torch's,
  numpy's and Python's global ones, the action space's), the unfinished episode's actions and,
  for SAC, the filled part of the replay buffer as arrays.

:class:`Sb3Policy` is a saved model's deterministic policy with the ``mean_action(state)`` of
the other learners, so the evaluations, ``python -m hoapcom.evaluate`` and
``python -m hoapcom.robustness`` play it through the one episode loop like any other policy.

Importing this module needs gymnasium; building or loading a model needs the ``[rl]`` extra
(:func:`hoapcom.app.rl_extra.require`).
"""

from __future__ import annotations

import io
import math
import random
from typing import Any

import gymnasium as gym
import numpy as np

from hoapcom.app.config import RunConfig
from hoapcom.app.rl_extra import require
from hoapcom.learn import CheckpointError, rng_from_state, rng_state

__all__ = [
    "ActionLog",
    "Sb3Learner",
    "Sb3Policy",
    "algorithm",
    "make_gym_env",
    "observation",
    "policy_from_state",
]

#: the replay buffer's arrays kept in a checkpoint (SB3's ReplayBuffer fields)
BUFFER_FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def algorithm(kind: str) -> Any:
    """Stable-Baselines3's class for ``learner.kind`` (ppo: PPO, sac: SAC)."""
    sb3 = require()
    return {"ppo": sb3.PPO, "sac": sb3.SAC}[kind]


def observation(config: RunConfig, state: np.ndarray) -> np.ndarray:
    """The normalised observation of a basis state (CoM x in the learner's box, t [s])."""
    lc = config.learner
    x = 2.0 * (float(state[0]) - lc.x_low) / (lc.x_high - lc.x_low) - 1.0
    t = 2.0 * (float(state[1]) - lc.t_low) / (lc.t_high - lc.t_low) - 1.0
    return np.array([x, t], dtype=np.float32)


class ActionLog(gym.Wrapper):  # type: ignore[type-arg]
    """Keeps the actions of the episode under way (cleared at every reset)."""

    def __init__(self, env: gym.Env) -> None:  # type: ignore[type-arg]
        super().__init__(env)
        self.actions: list[np.ndarray] = []

    def reset(self, **kwargs: Any) -> Any:
        self.actions = []
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> Any:
        self.actions.append(np.array(action, dtype=np.float32, copy=True).reshape(-1))
        return self.env.step(action)


def make_gym_env(config: RunConfig) -> ActionLog:
    """The run's PunchGymEnv with normalised observations, the action log outermost."""
    from hoapcom.app.adapters import make_scaler
    from hoapcom.sim.gym_env import PunchGymEnv

    scaler = make_scaler(config)
    base = PunchGymEnv(
        config.task,
        config.balance,
        config.world,
        action_bound=config.learner.action_high,
        normalize_actions=True,
    )
    # the raw observation (CoM x [m], t [s]) is bounded by 0.5 m: the normalised one stays
    # near [-1, 1] within the learner's box, and a fall ends the episode near its edge
    space = gym.spaces.Box(-10.0, 10.0, shape=(2,), dtype=np.float32)
    env = gym.wrappers.TransformObservation(
        base,
        lambda o: observation(config, scaler.state(float(o[0]), float(o[1]))),
        space,
    )
    return ActionLog(env)


class Sb3Policy:
    """A Stable-Baselines3 model's deterministic policy as ``mean_action(state) -> m/s``."""

    zero_until = -math.inf  # acts from the first step: no shared start

    def __init__(self, model: Any, config: RunConfig, episode: int) -> None:
        self.model = model
        self.config = config
        self.episode = episode

    def mean_action(self, state: np.ndarray) -> float:
        a, _ = self.model.predict(observation(self.config, state), deterministic=True)
        bound = self.config.learner.action_high
        return float(np.clip(float(np.asarray(a).reshape(-1)[0]), -1.0, 1.0)) * bound


# ----------------------------------------------------------------------------- the state


class Sb3Learner:
    """A Stable-Baselines3 model's training state between two steps, as checkpoint data.

    ``model`` is the zip of ``model.save`` (None: no step taken yet); ``episode`` the finished
    training episodes; ``timesteps`` the environment steps; ``rng`` the generators' states;
    ``last_obs`` and ``last_episode_starts`` what the model steps from next; ``actions`` the
    unfinished episode's actions (normalised); ``buffer`` SAC's replay buffer (filled part).
    """

    def __init__(
        self,
        kind: str,
        episode: int = 0,
        timesteps: int = 0,
        model: bytes | None = None,
        rng: dict[str, Any] | None = None,
        last_obs: np.ndarray | None = None,
        last_episode_starts: np.ndarray | None = None,
        actions: np.ndarray | None = None,
        buffer: dict[str, Any] | None = None,
    ) -> None:
        self.kind = kind
        self.episode = int(episode)
        self.timesteps = int(timesteps)
        self.model = model
        self.rng = rng
        self.last_obs = last_obs
        self.last_episode_starts = last_episode_starts
        self.actions = np.zeros((0, 1), np.float32) if actions is None else actions
        self.buffer = buffer

    # --- capture from a live model, restore into one
    def capture(self, model: Any, log: ActionLog) -> None:
        """Take the live model's state (after a step)."""
        import torch

        buf = io.BytesIO()
        model.save(buf)
        self.model = buf.getvalue()
        self.timesteps = int(model.num_timesteps)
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
        self.actions = (
            np.stack(log.actions).astype(np.float32)
            if log.actions
            else np.zeros((0, 1), np.float32)
        )
        rb = getattr(model, "replay_buffer", None)
        if rb is not None:
            n = rb.buffer_size if rb.full else rb.pos
            self.buffer = {"pos": int(rb.pos), "full": bool(rb.full)}
            for name in BUFFER_FIELDS:
                self.buffer[name] = np.array(getattr(rb, name)[:n], copy=True)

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

    def restore_buffer(self, model: Any) -> None:
        """Fill SAC's fresh replay buffer with the captured part."""
        rb = getattr(model, "replay_buffer", None)
        if rb is None or self.buffer is None:
            return
        b = self.buffer
        for name in BUFFER_FIELDS:
            part = np.asarray(b[name])
            getattr(rb, name)[: len(part)] = part
        rb.pos, rb.full = int(b["pos"]), bool(b["full"])

    # --- as checkpoint data
    def state_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "kind": self.kind,
            "episode": self.episode,
            "timesteps": self.timesteps,
            "actions": self.actions,
        }
        if self.model is not None:
            d["model"] = np.frombuffer(self.model, dtype=np.uint8).copy()
            d["rng"] = self.rng
            d["last_obs"] = self.last_obs
            d["last_episode_starts"] = self.last_episode_starts
        if self.buffer is not None:
            d["buffer"] = self.buffer
        return d

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> Sb3Learner:
        try:
            model = state.get("model")
            return cls(
                str(state["kind"]),
                int(state["episode"]),
                int(state["timesteps"]),
                None if model is None else np.asarray(model, dtype=np.uint8).tobytes(),
                state.get("rng"),
                None if model is None else np.asarray(state["last_obs"]),
                None if model is None else np.asarray(state["last_episode_starts"]),
                np.asarray(state["actions"], dtype=np.float32).reshape(-1, 1),
                state.get("buffer"),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise CheckpointError(
                f"the Stable-Baselines3 learner state is incomplete ({exc!r}): delete the seed "
                "folder to retrain it"
            ) from None


def policy_from_state(config: RunConfig, state: dict[str, Any]) -> Sb3Policy:
    """The deterministic policy of a checkpoint's Stable-Baselines3 learner state."""
    learner = Sb3Learner.from_state_dict(state)
    if learner.model is None:
        raise CheckpointError(
            "the Stable-Baselines3 checkpoint holds no model yet (no step trained): train it "
            "further, or play a checkpoint written after its first step"
        )
    model = algorithm(config.learner.kind).load(io.BytesIO(learner.model), device="cpu")
    return Sb3Policy(model, config, learner.episode)
