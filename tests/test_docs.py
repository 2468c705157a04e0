"""The docs hold: their Python snippets run, their commands run (in a short form), every number
the results page quotes is its run's summary.json, and the generated reference pages are current.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from .conftest import REPO

RESULTS = REPO / "docs" / "results"
RESULTS_PAGE = REPO / "docs" / "results.md"


def _snippets(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


@pytest.mark.parametrize("doc", ["README.md", "docs/control.md", "docs/sim.md"])
def test_doc_snippets_run(doc: str) -> None:
    blocks = _snippets(REPO / doc)
    assert blocks, f"no python snippet in {doc}"
    for code in blocks:
        exec(compile(code, doc, "exec"), {})


# ------------------------------------------------------------------------ the quoted commands
# Every `python -m hoapcom.JOB ...` line of the README and the quickstart, and the short form the
# test runs in its place (same job, same options, a tiny budget). A command added to the docs
# without a short form here fails test_every_quoted_command_has_a_short_form.
TINY = [
    "--set", "learner.population=2", "--set", "task.episode_length=1.6",
    "--set", "task.punch_start=1.0", "--set", "task.reward_time_offset=0.5",
    "--set", "task.recovery_time=0", "--set", "run.snapshot_times=[]",
]  # fmt: skip
SHORT_FORMS: dict[str, list[str]] = {
    "python -m hoapcom.train --episodes 4 --seeds 0 --out runs/smoke": [
        "train", "--episodes", "2", "--seeds", "0", "--out", "{tmp}/smoke", "--workers", "1",
        "--no-progress", *TINY,
    ],
    "python -m hoapcom.evaluate --policy runs/smoke/seed_0/checkpoint.npz --out runs/smoke_eval "
    "--snapshots": [
        "evaluate", "--policy", "{tmp}/smoke/seed_0/checkpoint.npz", "--out", "{tmp}/smoke_eval",
    ],
    "python -m hoapcom.train": ["train", "--help"],
    "python -m hoapcom.train --preset paper": ["train", "--preset", "paper", "--help"],
    "python -m hoapcom.train --resume runs/smoke --episodes 6": [
        "train", "--resume", "{tmp}/smoke", "--episodes", "4", "--workers", "1", "--no-progress",
    ],
    "python -m hoapcom.evaluate --policy runs/smoke/seed_0/best.npz --out runs/smoke_best": [
        "evaluate", "--policy", "{tmp}/smoke/seed_0/best.npz", "--out", "{tmp}/smoke_best",
    ],
    "python -m hoapcom.robustness runs/smoke": [
        "robustness", "{tmp}/smoke", "--perturbation", "nominal", "--recovery", "0.2",
    ],
    "python -m hoapcom.compare runs/compare docs/results/paper docs/results/repro "
    "docs/results/pgpe": ["compare", "{tmp}/compare", "{tmp}/smoke"],
}  # fmt: skip


def _quoted_commands() -> set[str]:
    found = set()
    for doc in (REPO / "README.md", REPO / "docs" / "quickstart.md"):
        for block in re.findall(r"```bash\n(.*?)```", doc.read_text(), flags=re.S):
            text = block.replace("\\\n", " ")
            for line in text.splitlines():
                line = line.split("  #")[0].strip()
                m = re.search(r"python -m hoapcom\.\S.*", line)
                if m and "pytest" not in line:
                    found.add(" ".join(m.group(0).split()))
    return found


def test_every_quoted_command_has_a_short_form() -> None:
    quoted = _quoted_commands()
    assert quoted, "no hoapcom command found in the README or the quickstart"
    missing = quoted - set(SHORT_FORMS)
    assert not missing, f"commands in the docs without a short form in this test: {missing}"


def test_the_quoted_commands_run_in_a_short_form(tmp_path: Path) -> None:
    """In order: a tiny smoke run, its evaluation, a resume, robustness, compare."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    for command in SHORT_FORMS.values():
        argv = [a.replace("{tmp}", str(tmp_path)) for a in command]
        proc = subprocess.run(
            [sys.executable, "-m", f"hoapcom.{argv[0]}", *argv[1:]],
            capture_output=True,
            text=True,
            cwd=REPO,
            env=env,
            timeout=600,
        )
        assert proc.returncode == 0, f"{shlex.join(argv)}:\n{proc.stderr[-2000:]}"
    assert json.loads((tmp_path / "smoke" / "summary.json").read_text())["episodes"] == 4
    assert (tmp_path / "compare" / "comparison.md").is_file()


# ------------------------------------------------------------------------ the results page
RUNS = sorted(p.parent.name for p in RESULTS.glob("*/summary.json"))


def test_the_results_page_finds_the_committed_runs() -> None:
    """Guards the glob above: an empty RUNS would make the quote test pass vacuously."""
    assert {"paper", "repro"} <= set(RUNS)


@pytest.mark.parametrize("run", RUNS)
def test_the_results_page_quotes_each_run_as_its_summary(run: str) -> None:
    summary = json.loads((RESULTS / run / "summary.json").read_text())
    page = RESULTS_PAGE.read_text()
    mean, std = summary["learned_momentum_mean"], summary["learned_momentum_std"]
    quoted = f"{mean:.4f} +- {std:.4f}"
    assert quoted in page, f"docs/results.md does not quote {run}'s result {quoted}"
    ratio = f"{summary['ratio']:.2f}x"
    assert ratio in page, f"docs/results.md does not quote {run}'s ratio {ratio}"
    best = summary.get("best_evaluated_policy") or {}
    if best.get("ratio") is not None:
        assert f"{best['ratio']:.2f}x" in page, f"{run}'s best standing plays"
    assert f"docs/results/{run}" in page, f"docs/results.md does not name the folder of {run}"


def test_the_results_page_quotes_the_comparison_table() -> None:
    table = (RESULTS / "compare" / "comparison.md").read_text()
    page = RESULTS_PAGE.read_text()
    for line in table.splitlines():
        if line.startswith("| "):
            assert line in page, f"docs/results.md lacks the comparison row {line!r}"


def test_the_generated_reference_pages_are_current() -> None:
    proc = subprocess.run(
        [sys.executable, "tools/make_config_reference.py", "--check"],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_the_results_folder_stays_small() -> None:
    # a committed run is its summary, metrics, figures, final policies and robustness plays
    # (1.7-3.1 MB); a run folder with its training checkpoints or videos is far larger
    def size(folder: Path) -> int:
        return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())

    for run in sorted(p for p in RESULTS.iterdir() if p.is_dir()):
        assert size(run) < 3.5e6, (
            f"{run.name} holds {size(run) / 1e6:.1f} MB: commit what the docs cite"
        )
    total = size(RESULTS)
    assert total < 20e6, f"docs/results/ holds {total / 1e6:.1f} MB: commit only what the docs cite"


def test_the_site_builds_strictly(tmp_path: Path) -> None:
    """mkdocs build --strict: every page in the nav, every link and API reference resolves."""
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings")
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "s")],
        capture_output=True,
        text=True,
        cwd=REPO,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (tmp_path / "s" / "api" / "index.html").is_file()
