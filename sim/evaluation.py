"""One deterministic episode of a policy, with no run folder: :func:`evaluate_policy`.

For a script or a notebook that asks "what does this policy do in this world?"::

    from hoapcom.sim.evaluation import evaluate_policy
    from hoapcom.sim.config import WorldConfig

    outcome = evaluate_policy("hold")                                  # the paper's baseline
    soft = evaluate_policy("constant:0.02@3.0-3.6", world=WorldConfig(floor_stiffness=2e4))
    print(outcome.momentum, soft.fell)

``python -m hoapcom.evaluate`` plays through it and adds what a run needs (checkpoints, a
summary file, figures, videos).
"""

from __future__ import annotations

from hoapcom.sim.config import TaskConfig, WorldConfig
from hoapcom.sim.episode import PunchEnv, run_episode
from hoapcom.sim.outcome import Outcome
from hoapcom.sim.policies import Policy, parse_policy

from hoapcom.control.balance import BalanceConfig

__all__ = ["evaluate_policy"]


def evaluate_policy(
    policy: Policy | str,
    *,
    world: WorldConfig | None = None,
    task: TaskConfig | None = None,
    balance: BalanceConfig | None = None,
) -> Outcome:
    """Play ``policy`` for one episode in a fresh world and return the episode's outcome.

    Args:
        policy: a :class:`~hoapcom.sim.policies.Policy` (``policy(com_x, t) -> m/s or None``,
            e.g. a :class:`~hoapcom.sim.policies.LearnedPolicy`), or a spec that
            :func:`~hoapcom.sim.policies.parse_policy` reads (``"hold"``, ``"constant:V"``,
            ``"constant:V@T0-T1"``).
        world, task, balance: the physics, the task's rules and the balance controller's
            settings; None for each default (the paper's).

    The world is built for this call and closed after it, so calls are independent and the
    same arguments give the same outcome bit for bit.
    """
    if isinstance(policy, str):
        policy = parse_policy(policy)
    elif not callable(policy):
        raise TypeError(
            f"policy must be a Policy (a callable (com_x, t) -> m/s or None) or a spec string "
            f"such as 'hold' or 'constant:0.02'; got {type(policy).__name__}"
        )
    env = PunchEnv(task, balance, world)
    try:
        _, outcome = run_episode(env, policy)
    finally:
        env.close()
    return outcome
