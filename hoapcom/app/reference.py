"""The configuration reference: every field of a run configuration as a Markdown page.

:func:`configuration_markdown` walks :class:`hoapcom.app.config.RunConfig` and its sections
(``[run]``, ``[learner]``, ``[world]``, ``[task]``, ``[balance]``, ``[uncertainty]`` and the
balance controller's nested tables) with :func:`hoapcom.configs.field_docs`, so the page lists
each field's type, unit, default, allowed range and meaning exactly as the dataclasses declare
them.
:func:`cli_markdown` collects the ``--help`` of every command. ``tools/make_config_reference.py``
writes them to ``docs/configuration.md``; a test checks that
the committed page is current.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from typing import Any

from hoapcom.app.config import SECTIONS, RunConfig
from hoapcom.app.sources import PRESETS
from hoapcom.configs import Config, field_docs

HEADER = """# Configuration reference

A run is configured in TOML sections; every field below can also be set on the command line as
`--set SECTION.FIELD=VALUE` (the value in TOML syntax, e.g. `--set learner.sigma=0.02` or
`--set run.seeds=[0,1]`). Precedence: the preset < `--config FILE` < `--set` <
`--episodes` / `--seeds`. A run folder's `config.json` holds the full configuration it ran with.
Unknown fields and values out of range are refused with an error that names the field.

This page is generated from the configuration dataclasses (`tools/make_config_reference.py`).

## Presets

`python -m hoapcom.train --preset NAME` (files in `hoapcom/app/presets/`):

| preset | what |
|---|---|
"""


def _cell(value: Any) -> str:
    text = repr(value) if not isinstance(value, str) else f'"{value}"'
    return text.replace("|", "\\|")


def _table(cls: type, prefix: str) -> tuple[list[str], list[tuple[str, type]]]:
    rows = ["| field | type | unit | default | allowed | meaning |", "|---|---|---|---|---|---|"]
    nested: list[tuple[str, type]] = []
    for d in field_docs(cls):
        if prefix == "run" and d.name in SECTIONS:
            continue  # the sections have their own tables
        field = next(f for f in dataclasses.fields(cls) if f.name == d.name)
        factory = field.default_factory
        if factory is not dataclasses.MISSING and isinstance(factory(), Config):
            nested.append((f"{prefix}.{d.name}", type(factory())))
            continue
        allowed = d.allowed.replace("|", "\\|")
        rows.append(
            f"| `{d.name}` | {d.type} | {d.unit} | `{_cell(d.default)}` | {allowed} | {d.doc} |"
        )
    return rows, nested


def configuration_markdown() -> str:
    """The configuration reference page (Markdown)."""
    out = [HEADER.rstrip("\n")]
    out += [f"| `{name}` | {what} |" for name, what in PRESETS.items()]
    out.append("")
    pending: list[tuple[str, type]] = [("run", RunConfig)]
    pending += [(s, type(getattr(RunConfig(), s))) for s in SECTIONS if s != "run"]
    while pending:
        prefix, cls = pending.pop(0)
        rows, nested = _table(cls, prefix)
        doc = " ".join((cls.__doc__ or "").strip().split("\n\n")[0].split()).replace("``", "`")
        out += [f"## `[{prefix}]`", "", f"{cls.__name__}: {doc}", "", *rows, ""]
        pending = nested + pending
    return "\n".join(out).rstrip() + "\n"


#: the commands on the command-line page, in order
COMMANDS = ("train", "evaluate", "robustness", "compare", "figures")

CLI_HEADER = """# Command line

Every job is a module: `python -m hoapcom.JOB`. Exit codes, shared by all: 0 done; 2 bad
configuration or usage; 3 a missing or corrupt checkpoint or run folder; 4 the learner diverged
(NaN); 1 a crash; 130 interrupted. The configuration fields that `--set` takes are on the
[configuration](configuration.md) page.

This page is generated from each command's `--help` (`tools/make_config_reference.py`).
"""


def cli_markdown(commands: tuple[str, ...] = COMMANDS) -> str:
    """The command-line page: each command's ``--help`` text (at 100 columns)."""
    out = [CLI_HEADER]
    env = {**os.environ, "COLUMNS": "100"}
    for name in commands:
        text = subprocess.run(
            [sys.executable, "-m", f"hoapcom.{name}", "--help"],
            capture_output=True,
            text=True,
            check=True,
            env=env,
        ).stdout
        out += [f"## `python -m hoapcom.{name}`", "", "```text", text.rstrip(), "```", ""]
    return "\n".join(out).rstrip() + "\n"
