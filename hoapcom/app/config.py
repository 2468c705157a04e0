"""The run configuration of ``hoapcom.train`` and ``hoapcom.evaluate``: one frozen dataclass.

:class:`RunConfig` holds the run's own fields (episodes, seeds, checkpoint cadence, the CoM-x
state scaling) and the nested configurations of the learner
(:class:`hoapcom.learn.LearnerConfig`), the
simulator (:class:`hoapcom.sim.config.SimConfig`) and the balance controller
(:class:`hoapcom.control.balance.BalanceConfig`). Defaults reproduce the paper.

Sources of a configuration, later ones win:

1. the defaults of the dataclasses;
2. a file (``--config FILE``): TOML with the sections ``[run]``, ``[learner]``, ``[sim]``,
   ``[balance]`` (and ``[balance.pid]``, ``[balance.compensation]``), or the ``config.json`` a
   run wrote (same structure);
3. ``--set section.field=value`` overrides (value in TOML syntax; bare words are strings).

Unknown sections or fields raise :class:`RunConfigError` naming the offending key and listing
the valid ones; out-of-range values raise it naming the field, the value and the allowed range.

This module is part of the composition root (it imports ``hoapcom.sim.config``, a plain dataclass
module; PyBullet is not imported).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hoapcom.control.balance import BalanceConfig
from hoapcom.control.compensation import ZmpCompensationConfig
from hoapcom.control.pendulum import PendulumPidConfig
from hoapcom.errors import ConfigError, HoapcomError
from hoapcom.learn import LearnConfigError, LearnerConfig
from hoapcom.learn.config import BASIS_FIELDS
from hoapcom.sim.config import SimConfig
from hoapcom.sim.errors import SimConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "PAPER_SNAPSHOT_TIMES",
    "RESULT_SECTIONS",
    "RunConfig",
    "RunConfigError",
    "load_run_config",
    "parse_override",
    "parse_seeds",
]

# The paper's Fig. 6: snapshots of the punch at these times [s].
PAPER_SNAPSHOT_TIMES: tuple[float, ...] = (1.832, 2.868, 3.492, 3.705, 3.858)

SECTIONS = ("run", "learner", "sim", "balance")
# Fields whose change changes what a seed learns (a resumed run must keep them).
RESULT_SECTIONS = ("learner", "sim", "balance")
RESULT_RUN_FIELDS = ("state_x_range_m", "init_from", "init_policy")
# the fields that name a source run: left out of a from-zero run's config.json
_INIT_FIELDS = ("init_from", "init_policy")
# which file of the init_from run's seed_N/ a second phase starts from
INIT_POLICIES = ("checkpoint.npz", "averaged.npz", "best.npz")


class RunConfigError(ConfigError):
    """A run-configuration key is unknown, or a value is out of range / of the wrong type.

    ``field`` is the dotted name (``"learner.eta"``) when known.
    """

    def __init__(self, message: str, *, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


def _fail(name: str, value: object, allowed: str) -> None:
    raise RunConfigError(
        f"[run] {name} = {value!r} is out of range: allowed is {allowed}", field=f"run.{name}"
    )


def _is_int(v: object) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_real(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


@dataclass(frozen=True)
class RunConfig:
    """One training run: what to run, how often to checkpoint, and the nested configurations.

    Units: seconds, metres. The nested configs carry their own units and sources.
    """

    episodes: int = 3000  # paper: about 3000 episodes to converge (METHOD.md 6)
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)  # paper: learning curve = mean of 5 runs
    checkpoint_every: int = 50  # choose: episodes between checkpoints (~4 min of one core);
    #   an interruption loses at most this many episodes; one checkpoint is ~20 kB
    eval_every: int = 0  # choose: every N episodes also run the deterministic policy (no
    #   exploration, no learning: does not change the result) into evals.csv, keeping the
    #   best one that stood as seed_N/best.npz (hoapcom.best_policy); 0 = off
    average_tail: float = 0.5  # choose: with eval_every > 0, also play the policy whose theta is
    #   the mean of the evaluations' theta over this last fraction of the seed's episodes, kept
    #   as seed_N/averaged.npz (hoapcom.tail_average; tail averaging); 0 = off. Half: the usual
    #   tail of iterate averaging. Does not change the learning.
    state_x_range_m: tuple[float, float] = (-0.047, 0.047)  # choose (METHOD.md 6): CoM x [m]
    #   relative to the support-polygon centre mapped onto the learner's box (-1, 0). The HOAP-2
    #   sole is 0.094 m long, so this is the reachable range (the polygon's x extent).
    moving_average_window: int = 50  # paper Fig. 4: 50-episode moving average
    converge_fraction: float = 0.95  # choose: episodes_to_converge = first episode at which the
    #   moving average has covered this fraction of its rise (see hoapcom.figures)
    snapshot_times: tuple[float, ...] = PAPER_SNAPSHOT_TIMES  # paper Fig. 6 [s]; () = no strip
    init_from: str = ""  # choose: a run folder; each seed starts from the actor and critic
    #   weights of its seed_N/checkpoint.npz there (a second learning phase with other learner
    #   settings, e.g. a smaller sigma), counting its own episodes from 0; "" = from zero (paper).
    #   A relative path is taken from the working directory.
    init_policy: str = "checkpoint.npz"  # choose: which of the init_from run's seed_N/ files to
    #   start from: checkpoint.npz (its final policy), averaged.npz (its tail-averaged policy,
    #   hoapcom.tail_average) or best.npz (its best standing evaluation, hoapcom.best_policy)
    learner: LearnerConfig = field(default_factory=LearnerConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    balance: BalanceConfig = field(default_factory=BalanceConfig)

    def __post_init__(self) -> None:
        """Coerce lists to tuples and check every range."""
        if not _is_int(self.episodes) or not 1 <= self.episodes <= 10_000_000:
            _fail("episodes", self.episodes, "an integer in [1, 10000000]")
        seeds: Any = self.seeds
        if _is_int(seeds):
            seeds = (seeds,)
        if not isinstance(seeds, list | tuple) or not seeds:
            _fail("seeds", self.seeds, "a non-empty list of distinct integers >= 0")
        if not all(_is_int(s) and 0 <= s < 2**32 for s in seeds) or len(set(seeds)) != len(seeds):
            _fail("seeds", self.seeds, "a non-empty list of distinct integers in [0, 2**32)")
        object.__setattr__(self, "seeds", tuple(int(s) for s in seeds))
        if not _is_int(self.checkpoint_every) or self.checkpoint_every < 1:
            _fail("checkpoint_every", self.checkpoint_every, "an integer >= 1 (episodes)")
        if not _is_int(self.eval_every) or self.eval_every < 0:
            _fail("eval_every", self.eval_every, "an integer >= 0 (episodes; 0 = off)")
        if not _is_real(self.average_tail) or not 0.0 <= self.average_tail <= 1.0:
            _fail("average_tail", self.average_tail, "a number in [0, 1] (a fraction; 0 = off)")
        object.__setattr__(self, "average_tail", float(self.average_tail))
        rng = self.state_x_range_m
        if (
            not isinstance(rng, list | tuple)
            or len(rng) != 2
            or not all(_is_real(v) for v in rng)
            or not rng[0] < rng[1]
            or max(abs(rng[0]), abs(rng[1])) > 0.5
        ):
            _fail(
                "state_x_range_m",
                rng,
                "[low, high] in metres with finite low < high and |low|, |high| <= 0.5",
            )
        object.__setattr__(self, "state_x_range_m", (float(rng[0]), float(rng[1])))
        if not _is_int(self.moving_average_window) or self.moving_average_window < 1:
            _fail("moving_average_window", self.moving_average_window, "an integer >= 1")
        if not _is_real(self.converge_fraction) or not 0.0 < self.converge_fraction <= 1.0:
            _fail("converge_fraction", self.converge_fraction, "0 < converge_fraction <= 1")
        object.__setattr__(self, "converge_fraction", float(self.converge_fraction))
        times = self.snapshot_times
        if not isinstance(times, list | tuple) or not all(_is_real(t) and t >= 0 for t in times):
            _fail("snapshot_times", times, "a list of times >= 0 [s] (empty: no snapshot strip)")
        object.__setattr__(self, "snapshot_times", tuple(float(t) for t in times))
        if not isinstance(self.init_from, str):
            _fail("init_from", self.init_from, 'a run folder path as a string ("" = from zero)')
        if self.init_policy not in INIT_POLICIES:
            _fail("init_policy", self.init_policy, f"one of {', '.join(INIT_POLICIES)}")
        for name, cls in (
            ("learner", LearnerConfig),
            ("sim", SimConfig),
            ("balance", BalanceConfig),
        ):
            if not isinstance(getattr(self, name), cls):
                raise RunConfigError(
                    f"RunConfig.{name} must be a {cls.__name__}, got "
                    f"{type(getattr(self, name)).__name__}",
                    field=name,
                )
        if self.learner.episodic and self.eval_every:
            _fail(
                "eval_every",
                self.eval_every,
                f"0 with learner.kind = {self.learner.kind!r}: an episodic learner plays its mean "
                "policy every generation already (seed_N/evals.csv)",
            )
        if self.balance.redundancy is not None:
            raise RunConfigError(
                "RunConfig.balance.redundancy must be None (the paper's weights): the run file "
                "cannot record a custom RedundancyConfig",
                field="balance.redundancy",
            )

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

    def to_dict(self) -> dict[str, Any]:
        """The resolved configuration, JSON-serialisable, sections as in a TOML file."""
        return {
            "run": self.run_dict(),
            "learner": self.learner.to_dict(),
            "sim": self.sim.to_dict(),
            "balance": _balance_to_dict(self.balance),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "config") -> RunConfig:
        """Build from a (possibly partial) sectioned mapping; missing keys take defaults.

        ``where`` names the source in error messages (a file name, ``--set``).
        """
        merged = merge_config(_full_dict(), d, where)
        return _build(merged, where)

    def result_differences(self, other: RunConfig) -> list[str]:
        """Dotted names of the fields that change what a seed learns and differ from other's."""
        diffs = [f"run.{k}" for k in RESULT_RUN_FIELDS if getattr(self, k) != getattr(other, k)]
        mine, theirs = self.to_dict(), other.to_dict()
        for section in RESULT_SECTIONS:
            diffs += [f"{section}.{k}" for k in _diff_keys(mine[section], theirs[section])]
        return diffs

    def replace(self, **changes: Any) -> RunConfig:
        """A copy with some top-level fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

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
            if self.sim.recovery_time:
                rule.append(f"{self.sim.recovery_time:g} s stand counted")
            if self.sim.max_foot_tilt_deg:
                rule.append(f"heel lift > {self.sim.max_foot_tilt_deg:g} deg a fall")
            return (
                f"{self.episodes_to_train} episodes ({self.generations} generations of "
                f"{c.population}) x seeds {list(self.seeds)}; {c.kind}{extra}, initial sigma "
                f"{c.sigma}, {basis}; episode {self.sim.episode_length} s"
                + (f"; {', '.join(rule)}" if rule else "")
            )
        return (
            f"{self.episodes} episodes x seeds {list(self.seeds)}; "
            f"{'actor-critic' if c.use_critic else 'GPOMDP'} sigma={c.sigma}"
            f"{f'->{c.sigma_final} over {c.sigma_decay_episodes}' if c.sigma_final else ''} "
            f"beta={c.beta} "
            f"alpha_v={c.alpha_v} eta={c.eta}; episode {self.sim.episode_length} s"
        )


def _full_dict() -> dict[str, Any]:
    """The defaults as a sectioned dict with every key, init_from and init_policy included."""
    d = RunConfig().to_dict()
    d["run"].update({k: _default(k) for k in _INIT_FIELDS})
    return d


def _default(name: str) -> Any:
    return next(f.default for f in dataclasses.fields(RunConfig) if f.name == name)


def _diff_keys(a: Mapping[str, Any], b: Mapping[str, Any], prefix: str = "") -> list[str]:
    out = []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, Mapping) and isinstance(vb, Mapping):
            out += _diff_keys(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out.append(f"{prefix}{k}")
    return out


# ---------------------------------------------------------------------------------- balance
_BALANCE_NESTED: dict[str, type] = {
    "pid": PendulumPidConfig,
    "compensation": ZmpCompensationConfig,
}


def _balance_to_dict(b: BalanceConfig) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in dataclasses.fields(b):
        if f.name == "redundancy":
            continue  # always None here: the paper's weights for this robot
        v = getattr(b, f.name)
        is_instance = dataclasses.is_dataclass(v) and not isinstance(v, type)
        out[f.name] = dataclasses.asdict(v) if is_instance else v  # type: ignore[arg-type]
    return out


def _balance_from_dict(d: Mapping[str, Any]) -> BalanceConfig:
    kwargs = dict(d)
    for name, cls in _BALANCE_NESTED.items():
        if name in kwargs:
            kwargs[name] = cls(**kwargs[name])
    return BalanceConfig(**kwargs)


# ---------------------------------------------------------------------------------- building
def _build(d: Mapping[str, Any], where: str) -> RunConfig:
    """Construct the dataclasses from a complete, key-checked dict; wrap range errors."""
    parts: dict[str, Any] = {}
    builders = {
        "learner": LearnerConfig.from_dict,
        "sim": SimConfig.from_dict,
        "balance": _balance_from_dict,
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
    """Deep-merge new onto base; every key of new must exist in base (RunConfigError if not)."""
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


# ---------------------------------------------------------------------------------- sources
def read_config_file(path: str | Path) -> dict[str, Any]:
    """Read a TOML file (or a run's config.json) into a sectioned dict; RunConfigError if bad."""
    path = Path(path)
    if not path.is_file():
        raise RunConfigError(f"config file {path} does not exist: check the --config path")
    try:
        if path.suffix == ".json":
            data = json.loads(path.read_text())
        else:
            with path.open("rb") as f:
                data = tomllib.load(f)
    except (OSError, ValueError, tomllib.TOMLDecodeError) as exc:
        raise RunConfigError(f"cannot read config file {path}: {exc}") from None
    if not isinstance(data, dict):
        raise RunConfigError(f"config file {path} must hold tables [run], [learner], [sim]")
    return data


def parse_override(item: str) -> dict[str, Any]:
    """``"section.field=value"`` -> ``{"section": {"field": value}}`` (value in TOML syntax).

    Nested sections: ``"balance.pid.k_p=3"``. A value that is not valid TOML is taken as a
    string (``sim.servo=position``).
    """
    if "=" not in item:
        raise RunConfigError(
            f"--set {item!r}: expected section.field=value, e.g. --set learner.eta=0.1"
        )
    key, raw = item.split("=", 1)
    parts = [p.strip() for p in key.strip().split(".")]
    if len(parts) < 2 or not all(parts):
        raise RunConfigError(
            f"--set {item!r}: the key must be section.field, e.g. learner.eta; sections are "
            f"{', '.join(SECTIONS)}"
        )
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    out: dict[str, Any] = {parts[-1]: value}
    for p in reversed(parts[:-1]):
        out = {p: out}
    return out


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"0,1,2"``, ``"0-4"`` or a mix (``"0-2,7"``) -> a tuple of seeds."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part[1:]:
                lo, hi = part.split("-", 1)
                if int(hi) < int(lo):
                    raise ValueError(part)
                seeds += range(int(lo), int(hi) + 1)
            else:
                seeds.append(int(part))
    except ValueError:
        raise RunConfigError(
            f"--seeds {text!r}: expected integers separated by commas or a range, e.g. 0,1,2 or 0-4"
        ) from None
    return tuple(seeds)


def load_run_config(
    path: str | Path | None = None,
    overrides: Iterable[str] = (),
    base: RunConfig | None = None,
) -> RunConfig:
    """Defaults (or base) <- file <- ``--set`` overrides, validated."""
    d = merge_config(_full_dict(), (base or RunConfig()).to_dict(), "config")
    if path is not None:
        d = merge_config(d, read_config_file(path), str(path))
    for item in overrides:
        d = merge_config(d, parse_override(item), f"--set {item}")
    return _build(d, str(path) if path is not None else "config")


#: The exception types that mean "bad input" (a user error, reported without a traceback).
USER_ERRORS: tuple[type[Exception], ...] = (
    RunConfigError,
    LearnConfigError,
    SimConfigError,
    ConfigError,
    HoapcomError,
)


def add_config_arguments(
    parser: argparse.ArgumentParser, config_help: str, set_example: str
) -> None:
    """The ``--config FILE`` and repeatable ``--set SECTION.FIELD=VALUE`` options of the CLIs.

    They land in ``args.config`` and ``args.overrides``; :func:`load_run_config` reads them.
    """
    parser.add_argument("--config", metavar="FILE", help=config_help)
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.FIELD=VALUE",
        help=f"override one field, e.g. --set {set_example} (repeatable)",
    )


def config_error_types() -> tuple[type[Exception], ...]:
    """The exception types that mean "bad configuration" (user error)."""
    return USER_ERRORS


# ---------------------------------------------------------------------------------- presets
#: the presets a new run can start from (hoapcom/app/presets/NAME.toml), with their --help line
PRESETS = {
    "cmaes": "separable CMA-ES from zero, 1000 episodes x 5 seeds, the stand after the episode "
    "and a heel lift counted as falls",
    "pgpe": "PGPE with the same rule, basis and budget",
    "paper": "the paper's protocol (actor-critic, 10 x 10 basis, sigma 0.02, 3000 episodes x 5 "
    "seeds, the paper's episode rule)",
}
DEFAULT_PRESET = "cmaes"


def preset_config(name: str) -> RunConfig:
    """The run configuration of preset ``name`` (hoapcom/app/presets/NAME.toml)."""
    from importlib.resources import as_file, files

    if name not in PRESETS:
        raise RunConfigError(f"--preset {name!r}: unknown; the presets are {sorted(PRESETS)}")
    with as_file(files("hoapcom.app") / "presets" / f"{name}.toml") as path:
        return load_run_config(path)
