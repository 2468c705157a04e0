"""The punch task as a Gymnasium environment (optional extra: ``pip install "hoapcom[gym]"``).

:class:`PunchGymEnv` wraps :class:`hoapcom.sim.episode.PunchEnv` for learners other than ours:

- observation: ``Box((2,), float64)`` = (CoM x relative to the support-polygon centre [m],
  t [s]), bounds ``[-0.5, 0.5] m`` x ``[0, episode_length + control_dt] s``. The episode ends
  (fall) when the CoM is 3 cm outside the support polygon, so the CoM never gets near 0.5 m;
  t starts at ``policy_start`` (0.5 s) and reaches ``episode_length`` (4.5 s), the extra tick
  of headroom covering the float rounding of the simulated clock.
- action: ``Box((1,), float64)``, the target CoM x velocity [m/s] in
  ``[-action_bound, action_bound]`` (default 0.3 m/s); with ``normalize_actions=True`` the box
  is ``[-1, 1]`` (Stable-Baselines3's convention) and ``a`` means ``a * action_bound`` m/s.
  Actions outside are clipped to the box; a non-finite action raises
  :class:`hoapcom.sim.errors.PolicyError`. Gymnasium cannot express PunchEnv's "hold"
  (``None``) action; 0 m/s is not hold.
- one step = one learning period (50 ms), 80 steps per default episode.
- reward: eq. 26 exactly as PunchEnv gives it, ``(t - 2.5) |v_ball|``, and ``-5`` (and the
  end) when both feet leave the ground or the robot falls.
- ``terminated`` on jump, fall *and* at the episode's end time: the horizon is part of the task
  and t is in the observation, so the last state is a true terminal state (no value to bootstrap
  past it). ``truncated`` is always False; the registered id has no ``TimeLimit`` wrapper.
- ``info``: ``{"t": s, "reason": None | "jumped" | "fell" | "end"}`` every step, plus
  ``"outcome"`` (:meth:`hoapcom.sim.episode.Outcome.to_dict`: momentum, fell, jumped, ZMP
  margin, ...)
  on the last step.
- ``reset(seed=, options=)``: the simulation is deterministic, so ``seed`` only seeds
  ``self.np_random`` (Gymnasium's contract); no option is read, an unknown key raises.
- ``render_mode``: None or ``"rgb_array"`` (:func:`hoapcom.sim.render.render_rgb`, headless).

``import hoapcom.sim`` registers it when gymnasium is installed (nothing else registers at
import time), one id per task (:func:`gym_id`: ``hoapcom/Punch-v0`` for the punch), then::

    import gymnasium as gym
    import hoapcom.sim  # registers "hoapcom/Punch-v0"

    env = gym.make("hoapcom/Punch-v0", task=TaskConfig(recovery_time=1.0), normalize_actions=True)
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from hoapcom.sim.config import TaskConfig, WorldConfig
from hoapcom.sim.errors import PolicyError

if TYPE_CHECKING:
    from hoapcom.sim.render import Camera
    from hoapcom.sim.task import Task

    from hoapcom.control.balance import BalanceConfig

__all__ = ["ENV_ID", "PunchGymEnv", "gym_id", "register"]

ENV_ID = "hoapcom/Punch-v0"
COM_X_BOUND = 0.5  # m, observation bound on CoM x (a fall ends the episode well before)


class PunchGymEnv(gym.Env[np.ndarray, np.ndarray]):
    """Gymnasium view of :class:`hoapcom.sim.episode.PunchEnv` (the module docstring gives the
    spaces).

    ``task``/``balance``/``world`` configure the episode, the controller and the world
    (defaults: the paper's values; ``task`` may be a :class:`~hoapcom.sim.task.Task` of your
    own, played with its ``config``); ``kind``, which a registered id passes, is the task played
    (``task.kind`` if None; a ``task`` of another kind than the default's is refused);
    ``action_bound`` [m/s] is the largest target velocity;
    ``normalize_actions`` makes the action box [-1, 1]; ``render_width``, ``render_height``
    [px] and ``camera`` set the ``rgb_array`` frames.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}  # one frame per 50 ms step

    def __init__(
        self,
        task: TaskConfig | Task | None = None,
        balance: BalanceConfig | None = None,
        world: WorldConfig | None = None,
        render_mode: str | None = None,
        action_bound: float = 0.3,
        normalize_actions: bool = False,
        render_width: int = 320,
        render_height: int = 320,
        camera: Camera | None = None,
        kind: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode = {render_mode!r} is not supported: use None or 'rgb_array'"
            )
        if not (isinstance(action_bound, (int, float)) and 0 < action_bound <= 1.0):
            raise ValueError(
                f"action_bound = {action_bound!r} m/s is out of range: must be in (0, 1]"
            )
        from hoapcom.sim.episode import PunchEnv  # PyBullet and the controller: only when built
        from hoapcom.sim.task import Task

        played: Task | TaskConfig
        if isinstance(task, Task):  # a task of your own, its settings in task.config
            if kind is not None and task.name != kind:
                raise ValueError(
                    f"a {type(task).__name__} (task {task.name!r}) for the env of the task "
                    f"{kind!r}: build PunchGymEnv(task=...) directly, or make {gym_id(kind)} "
                    "with a TaskConfig"
                )
            played, task = task, task.config
        else:
            task = task or TaskConfig()
            if kind is not None and task.kind != kind:
                if task.kind != TaskConfig().kind:
                    raise ValueError(
                        f"task.kind = {task.kind!r} for the env of the task {kind!r}: make the "
                        f"id of that task ({gym_id(task.kind)}), or leave task.kind out"
                    )
                task = task.replace(kind=kind)
            played = task
        self.task = task
        self.render_mode = render_mode
        self.render_size = (int(render_width), int(render_height))
        self.camera = camera
        self._env: PunchEnv | None = PunchEnv(played, balance, world)
        self.action_bound = float(action_bound)
        self.normalize_actions = bool(normalize_actions)
        self._scale = self.action_bound if self.normalize_actions else 1.0
        box = 1.0 if self.normalize_actions else self.action_bound
        self._box = box  # the action bound (1, or the physical bound in m/s)
        self.action_space = spaces.Box(-box, box, shape=(1,), dtype=np.float64)
        t_max = self.task.episode_length + self._env.control_dt
        self.observation_space = spaces.Box(
            low=np.array([-COM_X_BOUND, 0.0]),
            high=np.array([COM_X_BOUND, t_max]),
            dtype=np.float64,
        )

    @property
    def punch_env(self) -> Any:
        """The wrapped :class:`hoapcom.sim.episode.PunchEnv` (world, controller, outcome)."""
        if self._env is None:
            raise RuntimeError("the environment is closed")
        return self._env

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode at t = policy_start (0.5 s); returns (observation, info)."""
        super().reset(seed=seed)
        if options:
            raise ValueError(
                f"PunchGymEnv.reset reads no options, got {sorted(options)}; configure the task "
                "with PunchGymEnv(task=TaskConfig(...))"
            )
        obs = self.punch_env.reset(seed)
        return obs.astype(np.float64, copy=True), {"t": float(obs[1]), "reason": None}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Run 50 ms at the target CoM x velocity ``action`` (1,) m/s."""
        a = np.asarray(action, dtype=np.float64)
        if a.size != 1:
            raise PolicyError(
                f"action must hold one target CoM x velocity [m/s], got shape {a.shape}"
            )
        v = float(a.reshape(()))
        if math.isfinite(v):
            box = float(self._box)
            v = min(max(v, -box), box) * self._scale
        # a NaN or inf goes through: PunchEnv raises PolicyError naming the time
        obs, reward, done, info = self.punch_env.step(v)
        reason = info["reason"] if info["reason"] is not None else ("end" if done else None)
        out: dict[str, Any] = {"t": float(obs[1]), "reason": reason}
        if done:
            out["outcome"] = self.punch_env.outcome.to_dict()
        return obs.astype(np.float64, copy=True), float(reward), bool(done), False, out

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """(H, W, 3) uint8 frame of the current state for ``render_mode="rgb_array"``, else None."""
        if self.render_mode != "rgb_array":
            return None
        from hoapcom.sim.render import render_rgb

        w, h = self.render_size
        return render_rgb(self.punch_env.world, w, h, self.camera)

    def close(self) -> None:
        """Disconnect the PyBullet client; calling it twice is fine."""
        if self._env is not None:
            self._env.close()
            self._env = None


def gym_id(kind: str) -> str:
    """The Gymnasium id of the task ``kind``: ``hoapcom/<Kind>-v0`` (``punch``:
    ``hoapcom/Punch-v0``; ``two_hand_push``: ``hoapcom/TwoHandPush-v0``)."""
    return f"hoapcom/{''.join(part.title() for part in kind.split('_'))}-v0"


def register() -> bool:
    """Register one id per task (:func:`gym_id`; :data:`ENV_ID` for the punch) with Gymnasium
    if it is importable; returns whether they are registered.

    Safe to call more than once. No ``TimeLimit``: the episode terminates at its end time. A
    task of your own (``task.kind = "module:Class"``) has no id: build ``PunchGymEnv(task=...)``
    or register one with ``kwargs={"kind": ...}``.
    """
    try:
        import gymnasium
    except ImportError:  # pragma: no cover - this module imports gymnasium already
        return False
    from hoapcom.sim.tasks import task_names

    for kind in task_names():
        env_id = gym_id(kind)
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id, entry_point="hoapcom.sim.gym_env:PunchGymEnv", kwargs={"kind": kind}
            )
    return True
