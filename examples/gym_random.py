"""The Gymnasium environment ``hoapcom/Punch-v0`` with a random agent, or a short PPO run.

One episode with uniformly random target CoM x velocities (the action box, normalised to
[-1, 1] = +-0.3 m/s by default); prints the return, the episode's end and the ball momentum.
With ``--ppo`` and Stable-Baselines3 installed (``pip install stable-baselines3``), PPO trains
for ``--ppo-steps`` environment steps (80 per episode) and plays its deterministic policy once::

    pip install -e ".[gym]"
    python examples/gym_random.py --seed 0
    python examples/gym_random.py --quick          # a 1.6 s episode, the punch at 1.0 s
    python examples/gym_random.py --ppo --ppo-steps 4096
"""

from __future__ import annotations

import argparse
import importlib.util
from typing import Any

import gymnasium as gym
import hoapcom.sim  # noqa: F401  (registers "hoapcom/Punch-v0")
import numpy as np
from hoapcom.sim.config import TaskConfig


def run_episode(env: gym.Env, act: Any) -> tuple[float, int, dict[str, Any]]:
    """Play one episode with ``act(obs) -> action``; (return, steps, last info)."""
    obs, info = env.reset()
    total, steps, done = 0.0, 0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(act(obs))
        total += float(reward)
        steps += 1
        done = terminated or truncated
    return total, steps, info


def report(what: str, result: tuple[float, int, dict[str, Any]]) -> None:
    total, steps, info = result
    mom = info["outcome"]["momentum"]
    print(f"{what}: return {total:.3f} over {steps} steps, end: {info['reason']}")
    print(f"{what}: ball momentum {mom:.4f} kg m/s")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seed", type=int, default=0, help="seeds the random actions")
    p.add_argument("--quick", action="store_true", help="a short episode (1.6 s)")
    p.add_argument("--ppo", action="store_true", help="train PPO (needs stable-baselines3)")
    p.add_argument("--ppo-steps", type=int, default=4096, help="PPO environment steps")
    args = p.parse_args(argv)
    task = (
        TaskConfig(punch_start=1.0, episode_length=1.6, reward_time_offset=0.5)
        if args.quick
        else TaskConfig()
    )
    env = gym.make("hoapcom/Punch-v0", task=task, normalize_actions=True)
    try:
        print(f"observation space {env.observation_space}, action space {env.action_space}")
        env.action_space.seed(args.seed)
        env.reset(seed=args.seed)
        report("random agent", run_episode(env, lambda obs: env.action_space.sample()))
        if args.ppo:
            if importlib.util.find_spec("stable_baselines3") is None:
                print("--ppo: stable-baselines3 is not installed (pip install stable-baselines3)")
                return 0
            from stable_baselines3 import PPO

            model = PPO("MlpPolicy", env, n_steps=min(2048, args.ppo_steps), seed=args.seed)
            model.learn(total_timesteps=args.ppo_steps)

            def act(obs: np.ndarray) -> np.ndarray:
                return model.predict(obs, deterministic=True)[0]

            report(f"PPO after {args.ppo_steps} steps", run_episode(env, act))
    finally:
        env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
