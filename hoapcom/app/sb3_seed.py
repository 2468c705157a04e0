"""One seed of a deep-RL baseline: Stable-Baselines3's PPO or SAC on the punch.

:class:`Sb3Strategy` is the baselines' part of the one seed loop (:mod:`hoapcom.app.seed_loop`):
a step is one call of the model's ``learn`` for a chunk of environment steps (PPO: one rollout
of ``learner.rl_n_steps`` and its update; SAC: ``learner.rl_chunk_steps`` steps, each with its
gradient step), on the run's :class:`hoapcom.sim.gym_env.PunchGymEnv`
(:func:`hoapcom.app.sb3_env.make_gym_env`) in a ``DummyVecEnv``. Every finished episode is a
``metrics.csv`` row and a progress event; the learning stops at the run's episode budget, in
the middle of a chunk if need be. After every step:

- with ``run.eval_every`` > 0, the first step that has passed a multiple of it plays the
  deterministic policy through the one episode loop (``evals.csv``), and so does the last;
- the checkpoint is written. It holds the weights and optimiser states, the counters, the
  random generators, the actions of the episode under way and SAC's replay buffer
  (:class:`~hoapcom.app.sb3_state.Sb3Learner`, no pickle): a resume rebuilds the model, loads
  them, replays those actions on a fresh env (the simulation is deterministic; the raw
  observation and the return reached are checked against the saved ones) and continues with
  the same bits as a run that was never stopped.

At the budget SB3 stops inside its step: PPO's last partial rollout gets no update and SAC's
last step no gradient step. The strategy completes the bookkeeping SB3 skips there (the next
observation; SAC's last transition), so a finished run can be extended with more episodes; the
extension continues from the final state, which is not the same bits as a run trained to the
larger budget from the start.

:func:`train_sb3_seed` trains a seed that way, evaluates the final policy into
``seed_N/final_eval.json`` and hands the seed on (no selection applies to a baseline: its
final policy is the one reported). torch runs on one thread per process: the seeds run in
parallel workers, and one thread keeps the float sums in one order.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Generator
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from hoapcom.app.adapters import LearnedPolicy, build_env, make_scaler
from hoapcom.app.checkpoints import SeedState
from hoapcom.app.config import RunConfig
from hoapcom.app.events import EpisodeDone, Report
from hoapcom.app.in_process_seed import episode_done, train_in_process
from hoapcom.app.rollouts import Entry, Play, play
from hoapcom.app.run_folder import eval_row, finite_json, metrics_row, plain_values
from hoapcom.app.sb3_env import Sb3Policy, action_log, make_gym_env, new_model
from hoapcom.app.sb3_state import Sb3Learner, model_from_state, policy_from_state
from hoapcom.app.seed_loop import Step
from hoapcom.learn import CheckpointError

__all__ = ["Sb3Strategy", "train_sb3_seed"]


class _Episodes(BaseCallback):  # type: ignore[misc]
    """Counts the finished episodes of a learn call into table rows; stops at the budget."""

    def __init__(self, seed: int, first: int, budget: int, steps: int) -> None:
        super().__init__()
        self.seed, self.next, self.budget = seed, first, budget
        self.rows: list[list[Any]] = []
        self.events: list[EpisodeDone] = []
        self.steps, self.t0 = steps, time.perf_counter()
        self.stopped: dict[str, Any] | None = None  # the locals SB3 stopped in, at the budget

    def _on_step(self) -> bool:
        self.steps += 1
        if not self.locals["dones"][0]:
            return True
        outcome = finite_json(plain_values(self.locals["infos"][0].get("outcome", {})))
        ret = float(outcome.get("episode_return", math.nan))  # the env's float64 sum
        now = time.perf_counter()
        row = metrics_row(self.seed, self.next, ret, self.steps, outcome, now - self.t0)
        self.rows.append(row)
        self.events.append(episode_done(row))
        self.next += 1
        self.steps, self.t0 = 0, now
        if self.next < self.budget:
            return True
        self.stopped = dict(self.locals)
        return False


class Sb3Strategy:
    """The baselines' part of the seed loop (:class:`hoapcom.app.seed_loop.SeedStrategy`):
    a step is one ``learn`` call of a chunk of environment steps, played here."""

    def __init__(self, config: RunConfig, seed: int) -> None:
        import torch

        torch.set_num_threads(1)
        self.config, self.seed = config, seed
        self.scaler = make_scaler(config)
        self.model: Any = None  # built or loaded at the first step
        self.venv: Any = None
        self.eval_env: Any = None
        self.steps = 0  # steps taken by this strategy
        self.partial = 0  # steps of the unfinished episode

    # --- the SeedStrategy protocol
    def new_learner(self, config: RunConfig, seed: int) -> Sb3Learner:
        return Sb3Learner(config.learner.kind)

    def restore(self, path: Path, state: SeedState) -> None:
        learner = state.learner
        if learner.kind != self.config.learner.kind:
            raise CheckpointError(
                f"checkpoint {path} holds a {learner.kind} model, the run is "
                f"{self.config.learner.kind}: resume with its own config, or delete {path.parent}"
            )
        rows = state.rows
        if len(rows) != learner.episode or (rows and rows[-1][1] != learner.episode - 1):
            raise CheckpointError(
                f"checkpoint {path} is inconsistent ({len(rows)} metrics rows for "
                f"{learner.episode} episodes): delete {path.parent} to retrain seed {self.seed}"
            )
        state.eval_learners = [None] * len(state.evals)

    def done(self, state: SeedState) -> bool:
        return bool(state.learner.episode >= self.config.episodes)

    def checkpoint_due(self, state: SeedState, step: Step) -> bool:
        return True

    def step(self, state: SeedState) -> Generator[list[Entry], list[Play], Step]:
        yield from ()  # plays in this process: no batch for a driver
        learner: Sb3Learner = state.learner
        self._ensure_model(learner)
        lc = self.config.learner
        chunk = lc.rl_n_steps if lc.kind == "ppo" else lc.rl_chunk_steps
        first = learner.episode
        counter = _Episodes(self.seed, first, self.config.episodes, self.partial)
        t0 = time.perf_counter()
        self.model.learn(chunk, callback=counter, reset_num_timesteps=False, progress_bar=False)
        if counter.stopped is not None:
            self._finish_stopped_step(counter.stopped)
        wall = time.perf_counter() - t0
        self.partial = counter.steps
        learner.episode = counter.next
        learner.capture(self.model, action_log(self.venv.envs[0]))
        self.steps += 1
        evals = []
        every = self.config.eval_every
        last = learner.episode >= self.config.episodes
        if every and (learner.episode // every > first // every or last):
            t1 = time.perf_counter()
            o, tr = self.play_deterministic(self.policy(learner.episode))
            evals.append(
                eval_row(self.seed, learner.episode, sum(tr["reward"]), o, time.perf_counter() - t1)
            )
        return Step(
            rows=counter.rows,
            evals=evals,
            wall=wall,
            events=list(counter.events),
            index=learner.episode,
            eval_learners=[None] * len(evals),
        )

    # --- the model and its env
    def _finish_stopped_step(self, at: dict[str, Any]) -> None:
        """What SB3 skips when the callback stops it (at the budget): the next observation,
        and SAC's transition of that step (as its collect_rollouts would store it)."""
        model = self.model
        if self.config.learner.kind == "ppo":
            model._last_obs = at["new_obs"]
            model._last_episode_starts = at["dones"]
        else:
            model._store_transition(
                model.replay_buffer,
                at["buffer_actions"],
                at["new_obs"],
                at["rewards"],
                at["dones"],
                at["infos"],
            )
            model._episode_num += 1

    def _ensure_model(self, learner: Sb3Learner) -> None:
        if self.model is not None:
            return
        self.venv = DummyVecEnv([lambda: Monitor(make_gym_env(self.config))])
        if learner.params is None:
            self.model = new_model(self.config, self.seed, self.venv)
            return
        self.model = model_from_state(self.config, learner, self.venv, self.seed)
        self.partial = self._replay(learner)
        learner.restore_rng(self.model)  # last: building and replaying may draw from them

    def _replay(self, learner: Sb3Learner) -> int:
        """Step a fresh env through the unfinished episode's actions to the saved state."""
        monitor = self.venv.envs[0]
        log = action_log(monitor)
        obs, _ = monitor.reset()
        for a in learner.actions:
            obs, _, terminated, truncated, _ = monitor.step(a)
            if terminated or truncated:
                raise CheckpointError(
                    f"seed {self.seed}: the saved episode ended while it was replayed (the "
                    "simulation differs from the one that wrote the checkpoint): resume with "
                    "the same hoapcom and PyBullet, or delete the seed folder"
                )
        saved = np.asarray(learner.last_obs).reshape(-1)
        reached = (np.asarray(obs, np.float32), log.raw_obs, log.episode_return)
        want = (saved, learner.raw_obs, learner.partial_return)
        same = np.array_equal(reached[0], want[0]) and (
            want[1] is None or np.array_equal(np.asarray(reached[1]), want[1])
        )
        if not same or (len(learner.actions) and reached[2] != want[2]):
            raise CheckpointError(
                f"seed {self.seed}: replaying the saved episode reached the state {log.raw_obs} "
                f"and the return {reached[2]!r}, not the saved {learner.raw_obs} and "
                f"{want[2]!r} (the simulation differs from the one that wrote the checkpoint): "
                "resume with the same hoapcom and PyBullet, or delete the seed folder"
            )
        return len(learner.actions)

    def policy(self, episode: int) -> Sb3Policy:
        """The live model's deterministic policy."""
        return Sb3Policy(self.model, self.config, episode)

    def play_deterministic(self, policy: Any) -> tuple[dict[str, Any], dict[str, list[Any]]]:
        """A policy played without exploration through the one episode loop."""
        if self.eval_env is None:
            self.eval_env = build_env(self.config)
        return play(self.eval_env, LearnedPolicy(policy, self.scaler))

    def close(self) -> None:
        for env in (self.venv, self.eval_env):
            if env is not None:
                env.close()
        self.venv = self.eval_env = None


def train_sb3_seed(
    out: Path,
    config: RunConfig,
    seed: int,
    report: Report,
    *,
    evaluate: bool = True,
    parent_pid: int | None = None,
    on_episode: Callable[[int, int], None] | None = None,
) -> None:
    """Train seed ``seed`` to ``config.episodes`` from its checkpoint, then evaluate it.

    As :func:`hoapcom.app.actor_critic_seed.train_actor_critic_seed`: ``report`` gets a
    :class:`~hoapcom.app.events.SeedStarted` and an :class:`~hoapcom.app.events.EpisodeDone`
    per episode (after the step's checkpoint); ``parent_pid``: stop when that process is gone;
    ``on_episode(seed, episodes)`` is called after each step (tests).
    """
    strategy = Sb3Strategy(config, seed)

    def final_policy(st: SeedState) -> Any:
        if strategy.model is not None:  # trained here: the live model
            return strategy.policy(st.episodes)
        return policy_from_state(config, st.learner.state_dict())

    train_in_process(
        out,
        config,
        seed,
        strategy,
        report,
        learner_type=Sb3Learner,
        final_policy=final_policy,
        evaluate=evaluate,
        parent_pid=parent_pid,
        on_step=on_episode,
    )
