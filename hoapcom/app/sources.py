"""Where a run configuration comes from: presets, TOML or JSON files, ``--set`` overrides.

Sources, later ones win: the defaults of :class:`hoapcom.app.config.RunConfig` (the paper's)
or a preset (``hoapcom/app/presets/NAME.toml``), a file (``--config FILE``), ``--set
section.field=value`` (the value in TOML syntax; a bare word is a string). Unknown sections or
fields raise :class:`~hoapcom.app.config.RunConfigError` naming the key and the valid ones.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from hoapcom.app.config import (
    MAX_SEEDS,
    SECTIONS,
    RunConfig,
    RunConfigError,
    build_config,
    full_dict,
    merge_config,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "DEFAULT_PRESET",
    "PRESETS",
    "add_config_arguments",
    "load_run_config",
    "parse_override",
    "parse_seeds",
    "preset_config",
    "read_config_file",
]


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
                if int(hi) - int(lo) + 1 > MAX_SEEDS:  # refused before the range is built
                    raise RunConfigError(
                        f"--seeds {part}: {int(hi) - int(lo) + 1} seeds; at most {MAX_SEEDS} in "
                        "one run (split a larger study into runs)",
                        field="run.seeds",
                        value=part,
                    )
                seeds += range(int(lo), int(hi) + 1)
            else:
                seeds.append(int(part))
    except RunConfigError:
        raise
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
    d = merge_config(full_dict(), (base or RunConfig()).to_dict(), "config")
    if path is not None:
        d = merge_config(d, read_config_file(path), str(path))
    for item in overrides:
        d = merge_config(d, parse_override(item), f"--set {item}")
    return build_config(d, str(path) if path is not None else "config")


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


def _read_presets() -> dict[str, str]:
    """The presets in hoapcom/app/presets/, each with its --help line: the file's first line,
    ``#: what it is`` (a preset is added by adding its file)."""
    from importlib.resources import files

    found = {}
    for entry in sorted(files("hoapcom.app").joinpath("presets").iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".toml"):
            first = entry.read_text(encoding="utf-8").partition("\n")[0]
            if not first.startswith("#: "):
                raise RunConfigError(  # pragma: no cover - a preset file without its help line
                    f"preset {entry.name}: its first line must be '#: <what it is>' (the --help "
                    "line)"
                )
            found[entry.name[: -len(".toml")]] = first[3:].strip()
    return found


#: the presets a new run can start from (hoapcom/app/presets/NAME.toml), with their --help line
PRESETS = _read_presets()
DEFAULT_PRESET = "cmaes"


def preset_config(name: str) -> RunConfig:
    """The run configuration of preset ``name`` (hoapcom/app/presets/NAME.toml)."""
    from importlib.resources import as_file, files

    if name not in PRESETS:
        raise RunConfigError(f"--preset {name!r}: unknown; the presets are {sorted(PRESETS)}")
    with as_file(files("hoapcom.app") / "presets" / f"{name}.toml") as path:
        return load_run_config(path)
