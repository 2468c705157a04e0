"""The Python snippets of README.md and docs/control.md run as written."""

from __future__ import annotations

import json
import re

import pytest

from .conftest import REPO


def _snippets(path):
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


@pytest.mark.parametrize("doc", ["README.md", "docs/control.md"])
def test_doc_snippets_run(doc: str) -> None:
    blocks = _snippets(REPO / doc)
    assert blocks, f"no python snippet in {doc}"
    for code in blocks:
        exec(compile(code, doc, "exec"), {})


# Every committed run folder's summary, so that a new folder cannot go unreported; eta02 is the
# single-seed point of the eta sweep, reported in docs/learning.md ("Sweep after the fix").
_RESULTS = REPO / "docs" / "results"
REPORTED_ELSEWHERE = {"eta02"}
RUNS = sorted(
    p.parent.relative_to(_RESULTS).as_posix()
    for p in _RESULTS.rglob("summary.json")
    if p.parent.relative_to(_RESULTS).as_posix() not in REPORTED_ELSEWHERE
)


def test_the_summary_list_finds_the_committed_runs() -> None:
    """Guards the glob above: an empty RUNS would make the report test pass vacuously."""
    for run in ("repro", "phase2", "phase3b", "nt20decay", "fixedstep", "step/eta0.8_tilt2"):
        assert run in RUNS


@pytest.mark.parametrize("run", RUNS)
def test_reproduction_report_quotes_committed_summary(run: str) -> None:
    """docs/reproduction.md states the learned momentum and ratio that summary.json holds."""
    summary = json.loads((REPO / "docs" / "results" / run / "summary.json").read_text())
    report = (REPO / "docs" / "reproduction.md").read_text()
    mean, std = summary["learned_momentum_mean"], summary["learned_momentum_std"]
    quoted = f"{mean:.4f} +- {std:.4f}"
    assert quoted in report, f"docs/reproduction.md does not quote {run}'s result {quoted}"
    ratio = f"{summary['ratio']:.2f}x"
    assert ratio in report, f"docs/reproduction.md does not quote {run}'s ratio {ratio}"
