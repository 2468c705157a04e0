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
- :class:`ActionLog` keeps the actions of the episode under way and the raw observation: a
  checkpoint taken between two steps of an episode stores them, and a resume replays them on a
  fresh env (the simulation is deterministic) to the very state the checkpoint left.
- :func:`new_model` builds a fresh model of the run's settings; its training state as
  checkpoint data is :mod:`hoapcom.app.sb3_state`'s.

:class:`Sb3Policy` is a saved model's deterministic policy with the ``mean_action(state)`` of
the other learners, so the evaluations, ``python -m hoapcom.evaluate`` and
``python -m hoapcom.robustness`` play it through the one episode loop like any other policy
(:func:`hoapcom.app.sb3_state.policy_from_state`).

Importing this module needs gymnasium; building or loading a model needs the ``[rl]`` extra
(:func:`hoapcom.app.rl_extra.require`).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from hoapcom.app.config import RunConfig
from hoapcom.app.rl_extra import require

__all__ = [
    "ActionLog",
    "Sb3Policy",
    "SpacesOnly",
    "action_log",
    "algorithm",
    "make_gym_env",
    "new_model",
    "observation",
]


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
    """Keeps the actions of the episode under way (float64, as given) and the last raw
    observation; cleared at every reset."""

    def __init__(self, env: gym.Env) -> None:  # type: ignore[type-arg]
        super().__init__(env)
        self.actions: list[np.ndarray] = []
        self.raw_obs: np.ndarray | None = None

    def reset(self, **kwargs: Any) -> Any:
        self.actions = []
        obs, info = self.env.reset(**kwargs)
        self.raw_obs = np.array(obs, dtype=np.float64, copy=True)
        return obs, info

    def step(self, action: Any) -> Any:
        self.actions.append(np.array(action, dtype=np.float64, copy=True).reshape(-1))
        obs, *rest = self.env.step(action)
        self.raw_obs = np.array(obs, dtype=np.float64, copy=True)
        return (obs, *rest)

    @property
    def episode_return(self) -> float:
        """The paper's return of the episode under way (the env's own float64 sum)."""
        unwrapped: Any = self.env.unwrapped  # the PunchGymEnv
        return float(unwrapped.punch_env.outcome.episode_return)


def observation_space() -> gym.spaces.Box:
    """The normalised observation's box: the learner's box maps onto [-1, 1]; a fall ends the
    episode near its edge, and the raw observation is bounded by 0.5 m."""
    return gym.spaces.Box(-10.0, 10.0, shape=(2,), dtype=np.float32)


def action_space() -> gym.spaces.Box:
    """The normalised action (PunchGymEnv's with ``normalize_actions``)."""
    return gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float64)


def make_gym_env(config: RunConfig) -> gym.Env:  # type: ignore[type-arg]
    """The run's PunchGymEnv with the action log, then the normalised observation."""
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
    assert base.action_space == action_space()
    return gym.wrappers.TransformObservation(
        ActionLog(base),
        lambda o: observation(config, scaler.state(float(o[0]), float(o[1]))),
        observation_space(),
    )


def action_log(env: Any) -> ActionLog:
    """The ActionLog inside a wrapped env (a Monitor, a TransformObservation, ...)."""
    while not isinstance(env, ActionLog):
        env = env.env
    return env


class SpacesOnly(gym.Env):  # type: ignore[type-arg]
    """The normalised spaces without a simulation: what a model needs to be rebuilt for play."""

    def __init__(self) -> None:
        self.observation_space = observation_space()
        self.action_space = action_space()

    def reset(self, **kwargs: Any) -> Any:
        raise RuntimeError("SpacesOnly has no simulation: play the policy with Sb3Policy")

    def step(self, action: Any) -> Any:
        raise RuntimeError("SpacesOnly has no simulation: play the policy with Sb3Policy")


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


# ----------------------------------------------------------------------------- the model


def new_model(config: RunConfig, seed: int, venv: Any) -> Any:
    """A fresh PPO or SAC model of the run's settings, seeded by the seed, logging nowhere."""
    from stable_baselines3.common.logger import Logger

    lc = config.learner
    kwargs: dict[str, Any] = {
        "learning_rate": lc.rl_learning_rate,
        "seed": seed,
        "device": "cpu",
        "verbose": 0,
    }
    policy_kwargs: dict[str, Any] = {}
    if lc.rl_net_arch:
        policy_kwargs["net_arch"] = list(lc.rl_net_arch)
    if lc.rl_batch_size:
        kwargs["batch_size"] = lc.rl_batch_size
    if lc.kind == "ppo":
        kwargs["n_steps"] = lc.rl_n_steps
        policy_kwargs["log_std_init"] = lc.rl_log_std_init
    else:
        kwargs["learning_starts"] = lc.rl_learning_starts
    kwargs["policy_kwargs"] = policy_kwargs
    model = algorithm(lc.kind)("MlpPolicy", venv, **kwargs)
    # SB3 would make a log folder under /tmp at every learn call; the run folder is the log
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model
