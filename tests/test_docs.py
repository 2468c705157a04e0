"""The Python snippets of README.md and docs/control.md run as written."""

from __future__ import annotations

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
