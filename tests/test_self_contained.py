"""The repository is self-contained: its code, tests and documentation cite only its own files.

The method is ``docs/method.md`` and the robot's data sheet ``urdf/hoap2_params.json``; nothing may
read or cite the notes that the project started from outside the repository, and the word for a
unit of the project's working history stays out of the code and its documentation (that history
is ``docs/history.md``'s). The forbidden strings are built from pieces, so that this file, which
is scanned too, does not contain them.

Scanned: every file under ``SCANNED`` that git tracks, plus the untracked ones that git does not
ignore (a new file is checked before it is committed), except ``EXCLUDED`` and
``BEING_REWRITTEN``; binary files are left out.
"""

from __future__ import annotations

import re
import subprocess

import pytest

from .conftest import REPO

SCANNED = ("hoapcom", "sim", "learn", "tests", "tools", "docs", "README.md")
#: the project's working history: the one place where its units are named
EXCLUDED = frozenset({"docs/history.md"})
#: being rewritten by hand: scanned again once they are (empty this set then)
BEING_REWRITTEN: frozenset[str] = frozenset()

_WORD = "sess" + "ion"
FORBIDDEN = {
    "the external method notes": re.compile(re.escape("METHOD" + ".md") + "|" + "METH" + r"OD \d"),
    "an issue number": re.compile(r"\b" + "iss" + r"ues?\s+#?\d+", re.IGNORECASE),
    "the external robot data sheet": re.compile(re.escape("HOAP2" + "_DATA")),
    "a path outside the repository": re.compile(
        re.escape(".." + "/shared") + "|" + r"parent\s*/\s*[\"']" + "sha" + r"red[\"']"
    ),
    "the working-history word": re.compile(r"\b" + _WORD + r"s?\b", re.IGNORECASE),
}


def _listed() -> list[str]:
    try:
        out = subprocess.run(
            ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard", "--", *SCANNED],
            cwd=REPO,
            check=True,
            capture_output=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        pytest.skip(f"not a git checkout ({exc})")
    return sorted({p for p in out.decode().split("\0") if p})


def _scanned(path: str) -> bool:
    if path in EXCLUDED or path in BEING_REWRITTEN:
        return False
    return (REPO / path).is_file()


@pytest.fixture(scope="module")
def texts() -> dict[str, str]:
    """path -> text of every scanned file (binary files left out)."""
    out = {}
    for path in filter(_scanned, _listed()):
        data = (REPO / path).read_bytes()
        if b"\0" not in data:
            out[path] = data.decode("utf-8", errors="replace")
    return out


def test_the_scan_finds_the_files(texts: dict[str, str]) -> None:
    """Guards the listing: an empty scan would make the checks below pass vacuously."""
    for path in ("README.md", "docs/method.md", "tests/conftest.py", "tools/make_hoap2_urdf.py"):
        assert path in texts, path
    assert "tests/test_self_contained.py" in texts  # this file is scanned too


def test_the_exclusions_name_existing_files() -> None:
    """A stale entry (the file was renamed or removed) is noticed and taken out."""
    for path in sorted(BEING_REWRITTEN):
        assert (REPO / path).is_file(), f"{path} is gone: remove it from BEING_REWRITTEN"


@pytest.mark.parametrize("what", sorted(FORBIDDEN))
def test_no_file_cites_outside_the_repository(texts: dict[str, str], what: str) -> None:
    pattern = FORBIDDEN[what]
    hits = [
        f"{path}:{n}: {line.strip()[:100]}"
        for path, text in texts.items()
        for n, line in enumerate(text.splitlines(), 1)
        if pattern.search(line)
    ]
    assert not hits, f"{what} in {len(hits)} line(s):\n" + "\n".join(hits)


def test_the_patterns_catch_what_they_are_for() -> None:
    """Each pattern on a line it must find, and on the in-repository names it must let pass."""
    must_find = {
        "the external method notes": "see " + "METHOD" + ".md section 6",
        "the external robot data sheet": "(" + "HOAP2" + "_DATA 5.4)",
        "a path outside the repository": 'SHEET = REPO.parent / "' + "sha" + 'red"',
        "the working-history word": "measured in " + _WORD.capitalize() + " 7",
        "an issue number": "## Kinematics (" + "iss" + "ue 2): wrapper overhead",
    }
    assert FORBIDDEN["the external method notes"].search("defaults are " + "METH" + "OD 3.2's")
    for what, line in must_find.items():
        assert FORBIDDEN[what].search(line), what
    fine = "docs/method.md 3.2, urdf/hoap2_params.json, the sittings of a run, shared cores"
    assert not any(p.search(fine) for p in FORBIDDEN.values())
