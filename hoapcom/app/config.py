"""The run configuration of ``hoapcom.train`` and ``hoapcom.evaluate``: one frozen dataclass.

:class:`RunConfig` holds the run's own fields (episodes, seeds, checkpoint cadence, the CoM-x
state scaling) and the nested configurations of the learner
(:class:`hoapcom.learn.LearnerConfig`), the simulated world and the punch task
(:class:`hoapcom.sim.config.WorldConfig`, :class:`hoapcom.sim.config.TaskConfig`) and the
balance controller (:class:`hoapcom.control.balance.BalanceConfig`), and the ranges of the
world's parameters that the held-out test worlds are drawn from
(:class:`hoapcom.sim.uncertainty.UncertaintyConfig`, with the robust objective that trains on
them, :mod:`hoapcom.app.robust`). The defaults are the paper's; ``hoapcom/app/presets/*.toml``
are the presets a new run starts from.

Sources of a configuration, later ones win:

1. the defaults of the dataclasses (or a preset, ``--preset NAME``);
2. a file (``--config FILE``): TOML with the sections ``[run]``, ``[learner]``, ``[world]``,
   ``[task]``, ``[balance]`` (and ``[balance.pid]``, ``[balance.compensation]``),
   ``[uncertainty]``, or the ``config.json`` a run wrote (same structure; the ``[sim]`` section
   of older run folders is read as its ``[world]`` and ``[task]`` fields);
3. ``--set section.field=value`` overrides (value in TOML syntax; bare words are strings).

Unknown sections or fields raise :class:`RunConfigError` naming the offending key and listing
the valid ones; out-of-range values raise it naming the field, the value and the allowed range.
Every field is documented where it is declared (:func:`hoapcom.configs.field_docs`).

Longer than 400 lines: every field of the run configuration is declared here with its
unit, range and one line of meaning, which the docs and ``--help`` show.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from hoapcom.configs import Config, document, setting
from hoapcom.control.balance import BalanceConfig
from hoapcom.errors import ConfigError, HoapcomError
from hoapcom.learn import LearnConfigError, LearnerConfig
from hoapcom.learn.config import BASIS_FIELDS
from hoapcom.sim.config import TaskConfig, WorldConfig, check_timing, split_sim
from hoapcom.sim.errors import SimConfigError
from hoapcom.sim.tasks import UnknownTaskError, check_kind
from hoapcom.sim.uncertainty import UncertaintyConfig, objective_words

__all__ = [
    "MAX_SEEDS",
    "PAPER_SNAPSHOT_TIMES",
    "LATER_FIELDS",
    "RESULT_SECTIONS",
    "USER_ERRORS",
    "RunConfig",
    "RunConfigError",
    "merge_config",
    "setting_word",
]

# The paper's Fig. 6: snapshots of the punch at these times [s].
PAPER_SNAPSHOT_TIMES: tuple[float, ...] = (1.832, 2.868, 3.492, 3.705, 3.858)

SECTIONS = ("run", "learner", "world", "task", "balance", "uncertainty")
# Fields whose change changes what a seed learns (a resumed run must keep them).
RESULT_SECTIONS = ("learner", "world", "task", "balance", "uncertainty")
RESULT_RUN_FIELDS = ("state_x_range_m", "init_from", "init_policy")
# Result fields that act only from a later generation on (CMA-ES's restart): a resume may change
# them for a seed that has not reached the old or the new restart (checkpoints.check_checkpoint),
# e.g. a finished global search continued by its local phase.
LATER_FIELDS = ("learner.restart_episodes", "learner.restart_sigma_factor")
# the fields that name a source run: left out of a from-zero run's config.json
_INIT_FIELDS = ("init_from", "init_policy")
# which file of the init_from run's seed_N/ a second phase starts from
INIT_POLICIES = ("checkpoint.npz", "averaged.npz", "best.npz")


class RunConfigError(ConfigError):
    """A run-configuration key is unknown, or a value is out of range / of the wrong type.

    ``field`` is the dotted name (``"learner.eta"``) when known.
    """


def _run_error(message: str, *, field: str | None = None, value: object = None) -> RunConfigError:
    """RunConfig's own fields: the error names them as ``run.<field>``."""
    return RunConfigError(message, field=None if field is None else f"run.{field}", value=value)


@document
@dataclass(frozen=True)
class RunConfig(Config):
    """One training run (``run.*``) and the nested configurations of its parts.

    Units: seconds, metres. The nested configs carry their own units and sources.
    """

    _error: ClassVar[Any] = staticmethod(_run_error)

    episodes: int = setting(
        3000,
        ge=1,
        le=10_000_000,
        doc="training episodes per seed (paper: about 3000); an episodic learner trains whole "
        "generations",
    )
    seeds: tuple[int, ...] = setting(
        (0, 1, 2, 3, 4),
        ge=0,
        lt=2**32,
        doc="the seeds, distinct (paper: the mean of 5 runs); at most 1000 in one run",
    )
    checkpoint_every: int = setting(
        50, ge=1, doc="actor-critic: episodes between checkpoints (an episodic learner: every "
        "generation; ppo and sac: every chunk of learner.rl_n_steps or rl_chunk_steps)",
    )  # fmt: skip
    eval_every: int = setting(
        0,
        ge=0,
        doc="actor-critic: every N episodes also play the deterministic policy (evals.csv, "
        "best.npz); 0 = off. An episodic learner plays its mean every generation; ppo and "
        "sac: at the end of the first chunk past each multiple of N, and of the last",
    )
    average_tail: float = setting(
        0.5,
        ge=0.0,
        le=1.0,
        doc="actor-critic with eval_every: also play the mean theta of the evaluations in this "
        "last fraction of the episodes (averaged.npz); 0 = off",
    )
    state_x_range_m: tuple[float, ...] = setting(
        (-0.047, 0.047),
        ge=-0.5,
        le=0.5,
        unit="m",
        doc="the CoM x range (relative to the support-polygon centre) mapped onto the learner's "
        "box: the HOAP-2 sole's 0.094 m (choose, docs/method.md 6)",
    )
    moving_average_window: int = setting(
        50, ge=1, doc="episodes of the learning curve's moving average (paper Fig. 4: 50)"
    )
    converge_fraction: float = setting(
        0.95,
        gt=0.0,
        le=1.0,
        doc="episodes_to_converge: the moving average has covered this fraction of its rise",
    )
    snapshot_times: tuple[float, ...] = setting(
        PAPER_SNAPSHOT_TIMES,
        ge=0.0,
        unit="s",
        doc="times of the punch snapshots (the paper's Fig. 6); [] = none",
    )
    init_from: str = setting(
        "",
        doc="a run folder whose seeds' policies each seed starts from (a second phase); empty: "
        "from zero",
    )
    init_policy: str = setting(
        "checkpoint.npz",
        choices=INIT_POLICIES,
        doc="which file of the init_from run's seed_N/ to start from",
    )
    learner: LearnerConfig = setting(default_factory=LearnerConfig, doc="the learner")
    world: WorldConfig = setting(default_factory=WorldConfig, doc="the simulated world")
    task: TaskConfig = setting(default_factory=TaskConfig, doc="the punch episode")
    balance: BalanceConfig = setting(default_factory=BalanceConfig, doc="the balance controller")
    uncertainty: UncertaintyConfig = setting(
        default_factory=UncertaintyConfig,
        doc="ranges of the world's parameters (the held-out test worlds of hoapcom.robustness) "
        "and the robust objective that trains on worlds drawn from them",
    )

    def _validate(self) -> None:
        if not self.seeds:
            self._fail("seeds", self.seeds, "a non-empty list of distinct integers >= 0")
        if len(set(self.seeds)) != len(self.seeds):
            self._fail("seeds", self.seeds, "a list of distinct integers (a seed given twice)")
        if len(self.seeds) > MAX_SEEDS:
            self._fail(
                "seeds",
                f"{len(self.seeds)} seeds",
                f"at most {MAX_SEEDS} seeds in one run (split a larger study into runs)",
            )
        rng = self.state_x_range_m
        if len(rng) != 2 or not rng[0] < rng[1]:
            self._fail("state_x_range_m", rng, "[low, high] in metres with low < high")
        if self.learner.episodic and self.eval_every:
            self._fail(
                "eval_every",
                self.eval_every,
                f"0 with learner.kind = {self.learner.kind!r}: an episodic learner plays its mean "
                "policy every generation already (seed_N/evals.csv)",
            )
        if self.uncertainty.worlds and not self.learner.episodic:
            raise RunConfigError(
                f"uncertainty.worlds = {self.uncertainty.worlds} needs an episodic learner "
                f"(learner.kind = cmaes or pgpe), not {self.learner.kind!r}; set it to 0",
                field="uncertainty.worlds",
            )
        if self.learner.rl and self.init_from:
            raise RunConfigError(
                f"init_from = {self.init_from!r} with learner.kind = {self.learner.kind!r}: a "
                'Stable-Baselines3 baseline learns from zero; set init_from to ""',
                field="init_from",
            )
        if self.uncertainty.worlds and self.learner.tilt_constraint_deg:
            raise RunConfigError(
                "uncertainty.worlds > 0 and learner.tilt_constraint_deg > 0 together are not "
                "supported: the heel rule is judged in every world; set one of them to 0",
                field="uncertainty.worlds",
            )
        if self.balance.redundancy is not None:
            raise RunConfigError(
                "RunConfig.balance.redundancy must be None (the paper's weights): the run file "
                "cannot record a custom RedundancyConfig",
                field="balance.redundancy",
            )
        try:
            check_timing(self.world, self.task)
        except SimConfigError as exc:
            raise RunConfigError(str(exc), field="task.learning_dt") from None
        try:
            check_kind(self.task.kind)
        except UnknownTaskError as exc:
            raise RunConfigError(str(exc), field="task.kind", value=self.task.kind) from None

    def play_settings(self) -> dict[str, Any]:
        """``{"world": ..., "task": ...}``: the settings a play record stores beside its
        outcome (final_eval.json, baseline.json, ...), to tell whether it is still current
        (:func:`hoapcom.app.run_folder.same_play_settings`)."""
        return {"world": self.world.to_dict(), "task": self.task.to_dict()}

    def baseline_settings(self) -> dict[str, Any]:
        """:meth:`play_settings` and the balance controller's: what baseline.json stores beside
        the hold play's outcome (:meth:`hoapcom.app.run_folder.RunFolder.baseline_current`)."""
        return {**self.play_settings(), "balance": self.to_dict()["balance"]}

    # ------------------------------------------------------------------------------ dicts
    def run_dict(self) -> dict[str, Any]:
        """The ``[run]`` section: the run's own fields as JSON values.

        A run from zero (``init_from = ""``) has no ``init_from`` and no ``init_policy`` in it:
        they name a source run, and there is none (a missing key reads as its default).
        """
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            if f.name in SECTIONS or (f.name in _INIT_FIELDS and not self.init_from):
                continue
            v = getattr(self, f.name)
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    def feature_differences(self, other: RunConfig) -> list[str]:
        """The fields that make the features differ from ``other``'s ("learner.n_basis_t", ...).

        Weights (theta, w) learned under one of these values mean something else under
        another: the basis (``hoapcom.learn.config.BASIS_FIELDS``) and the CoM-x scaling onto it.
        """
        mine, theirs = self.learner.to_dict(), other.learner.to_dict()
        diffs = [f"learner.{k}" for k in BASIS_FIELDS if mine[k] != theirs[k]]
        if self.state_x_range_m != other.state_x_range_m:
            diffs.append("run.state_x_range_m")
        return diffs

    def controller_changes(self) -> dict[str, Any]:
        """The balance controller's settings that differ from the defaults, by dotted name
        ("balance.compensation.measured_zmp_gain": 0.5, ...); {} for the paper's controller."""
        mine, default = self.to_dict()["balance"], RunConfig().to_dict()["balance"]
        out: dict[str, Any] = {}
        for key in _diff_keys(mine, default):
            value: Any = mine
            for part in key.split("."):
                value = value[part]
            out[f"balance.{key}"] = value
        return out

    def to_dict(self) -> dict[str, Any]:
        """The resolved configuration, JSON-serialisable, sections as in a TOML file."""
        balance = self.balance.to_dict()
        del balance["redundancy"]  # always None here: the paper's weights for this robot
        return {
            "run": self.run_dict(),
            "learner": self.learner.to_dict(),
            "world": self.world.to_dict(),
            "task": self.task.to_dict(),
            "balance": balance,
            "uncertainty": self.uncertainty.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "config") -> RunConfig:
        """Build from a (possibly partial) sectioned mapping; missing keys take defaults.

        ``where`` names the source in error messages (a file name, ``--set``).
        """
        merged = merge_config(full_dict(), d, where)
        return build_config(merged, where)

    def result_differences(self, other: RunConfig) -> list[str]:
        """Dotted names of the fields that change what a seed learns and differ from other's."""
        diffs = [f"run.{k}" for k in RESULT_RUN_FIELDS if getattr(self, k) != getattr(other, k)]
        mine, theirs = self.to_dict(), other.to_dict()
        for section in RESULT_SECTIONS:
            diffs += [f"{section}.{k}" for k in _diff_keys(mine[section], theirs[section])]
        return diffs

    @property
    def generations(self) -> int:
        """Generations an episodic learner trains: ceil(episodes / population) (0: none)."""
        if not self.learner.episodic:
            return 0
        return -(-self.episodes // self.learner.population)

    @property
    def episodes_to_train(self) -> int:
        """Training episodes per seed: ``episodes``, or whole generations for an episodic
        learner (``generations * population``, the first multiple of the population)."""
        if self.learner.episodic:
            return self.generations * self.learner.population
        return self.episodes

    def describe(self) -> str:
        """One line: episodes, seeds, the learner's main knobs."""
        c = self.learner
        if c.episodic:
            basis = f"{c.n_basis_x} x {c.n_basis_t} basis"
            extra = f" ({c.cmaes_covariance} covariance)" if c.kind == "cmaes" else ""
            rule = []
            if self.task.recovery_time:
                rule.append(f"{self.task.recovery_time:g} s stand counted")
            if self.task.max_foot_tilt_deg:
                rule.append(f"heel lift > {self.task.max_foot_tilt_deg:g} deg a fall")
            if self.task.min_zmp_margin:
                rule.append(f"ZMP within {self.task.min_zmp_margin * 1e3:g} mm of the edge a fall")
            if c.restart_episodes:
                rule.append(
                    f"restart around the best standing play after {c.restart_episodes} episodes "
                    f"(step x {c.restart_sigma_factor:g})"
                )
            u = self.uncertainty
            if u.worlds:
                words = objective_words(u.worlds, u.training_draw, u.aggregate, u.cvar_fraction)
                rule.append(
                    f"each candidate {words}"
                    + (f" from episode {u.from_episodes}" if u.from_episodes else "")
                )
            if c.tilt_constraint_deg:
                rule.append(
                    f"sole tilt <= {c.tilt_constraint_deg:g} deg a constraint of the search"
                )
            rule += [f"{k} = {setting_word(v)}" for k, v in self.controller_changes().items()]
            return (
                f"{self.episodes_to_train} episodes ({self.generations} "
                f"generation{'s' if self.generations != 1 else ''} of {c.population}) x seeds "
                f"{list(self.seeds)}; {c.kind}{extra}, initial sigma "
                f"{c.sigma}, {basis}; episode {self.task.episode_length} s"
                + (f"; {', '.join(rule)}" if rule else "")
            )
        if c.rl:
            chunk = (
                f"rollouts of {c.rl_n_steps} steps"
                if c.kind == "ppo"
                else f"{c.rl_chunk_steps} steps a chunk"
            )
            return (
                f"{self.episodes} episodes x seeds {list(self.seeds)}; Stable-Baselines3 "
                f"{c.kind.upper()}, MLP {list(c.rl_net_arch) or 'default'}, learning rate "
                f"{c.rl_learning_rate:g}, {chunk}; episode {self.task.episode_length} s"
            )
        return (
            f"{self.episodes} episodes x seeds {list(self.seeds)}; "
            f"{'actor-critic' if c.use_critic else 'GPOMDP'} sigma={c.sigma}"
            f"{f'->{c.sigma_final} over {c.sigma_decay_episodes}' if c.sigma_final else ''} "
            f"beta={c.beta} "
            f"alpha_v={c.alpha_v} eta={c.eta}; episode {self.task.episode_length} s"
        )


def full_dict() -> dict[str, Any]:
    """The defaults as a sectioned dict with every key, init_from and init_policy included."""
    d = RunConfig().to_dict()
    d["run"].update({k: _default(k) for k in _INIT_FIELDS})
    return d


def _default(name: str) -> Any:
    return next(f.default for f in dataclasses.fields(RunConfig) if f.name == name)


def setting_word(value: Any) -> str:
    """A setting's value as a run line writes it: floats in ``%g``, the rest as they print."""
    return f"{value:g}" if isinstance(value, float) else str(value)


def _diff_keys(a: Mapping[str, Any], b: Mapping[str, Any], prefix: str = "") -> list[str]:
    out = []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, Mapping) and isinstance(vb, Mapping):
            out += _diff_keys(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out.append(f"{prefix}{k}")
    return out


# ---------------------------------------------------------------------------------- building
def build_config(d: Mapping[str, Any], where: str) -> RunConfig:
    """Construct the dataclasses from a complete, key-checked dict; wrap range errors."""
    parts: dict[str, Any] = {}
    builders = {
        "learner": LearnerConfig.from_dict,
        "world": WorldConfig.from_dict,
        "task": TaskConfig.from_dict,
        "balance": BalanceConfig.from_dict,
        "uncertainty": UncertaintyConfig.from_dict,
    }
    for section, build in builders.items():
        try:
            parts[section] = build(d[section])
        except (LearnConfigError, SimConfigError, ConfigError, TypeError, ValueError) as exc:
            raise RunConfigError(
                f"{where}: [{section}] {exc}", field=_field_of(exc, section)
            ) from None
    try:
        return RunConfig(**d["run"], **parts)
    except RunConfigError as exc:
        raise RunConfigError(f"{where}: {exc}", field=exc.field) from None
    except TypeError as exc:  # pragma: no cover - keys are checked before
        raise RunConfigError(f"{where}: [run] {exc}") from None


def _field_of(exc: Exception, section: str) -> str | None:
    name = getattr(exc, "field", None)
    return f"{section}.{name}" if name else None


def merge_config(
    base: Mapping[str, Any], new: Mapping[str, Any], where: str, path: str = ""
) -> dict[str, Any]:
    """Deep-merge new onto base; every key of new must exist in base (RunConfigError if not).

    At the top level a ``[sim]`` section (older run folders, ``--set sim.FIELD``) is read as
    its ``[world]`` and ``[task]`` parts.
    """
    if not path and isinstance(new, Mapping) and "sim" in new and "sim" not in base:
        new = _split_legacy_sim(new, where)
    if not isinstance(new, Mapping):
        raise RunConfigError(
            f"{where}: {_section_name(path) or 'the configuration'} must be a table of "
            f"fields, got {new!r}",
            field=path or None,
        )
    out = {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in base.items()}
    for key, value in new.items():
        dotted = f"{path}.{key}" if path else key
        if key not in base:
            raise RunConfigError(_unknown_message(where, path, key, base), field=dotted)
        if isinstance(base[key], Mapping):
            out[key] = merge_config(base[key], value, where, dotted)
        else:
            if isinstance(value, Mapping):
                raise RunConfigError(
                    f"{where}: {dotted} is a field, not a section; set it with {dotted} = value",
                    field=dotted,
                )
            out[key] = value
    return out


def _split_legacy_sim(new: Mapping[str, Any], where: str) -> dict[str, Any]:
    sim = new["sim"]
    if not isinstance(sim, Mapping):
        raise RunConfigError(f"{where}: [sim] must be a table of fields, got {sim!r}", field="sim")
    try:
        world, task = split_sim(sim)
    except SimConfigError as exc:
        raise RunConfigError(f"{where}: {exc}", field=f"sim.{exc.field}") from None
    out = {k: v for k, v in new.items() if k != "sim"}
    for name, part in (("world", world), ("task", task)):
        if part:
            out[name] = {**dict(out.get(name, {})), **part}
    return out


def _section_name(path: str) -> str:
    return f"[{path}]" if path else ""


def _unknown_message(where: str, path: str, key: str, base: Mapping[str, Any]) -> str:
    if not path:
        return (
            f"{where}: unknown section [{key}]; valid sections are "
            f"{', '.join(f'[{s}]' for s in base)}"
        )
    fields_ = [k for k, v in base.items() if not isinstance(v, Mapping)]
    subs = [f"[{path}.{k}]" for k, v in base.items() if isinstance(v, Mapping)]
    extra = f" (and the sections {', '.join(subs)})" if subs else ""
    return (
        f"{where}: unknown field {key!r} in [{path}]; valid fields are {', '.join(fields_)}{extra}"
    )


#: the most seeds one run takes: each is a folder and a row of every table (a larger study is a
#: sweep of runs)
MAX_SEEDS = 1000

#: The exception types that mean "bad input" (a user error, reported without a traceback).
USER_ERRORS: tuple[type[Exception], ...] = (
    RunConfigError,
    LearnConfigError,
    SimConfigError,
    ConfigError,
    HoapcomError,
)
