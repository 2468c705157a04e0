"""The import graph, read with ``ast``: the layers import one way only, and no module is long
without saying why.

Layers: the library (``hoapcom.robot``, ``kinematics``, ``geometry``, ``control``, ``configs``,
``errors``), the simulator (``hoapcom.sim``), the learners (``hoapcom.learn``), the application
(``hoapcom.app``, the composition root) and the command-line entry points (``hoapcom.train``,
``evaluate``, ``figures``, ``compare``, ``robustness``).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from .conftest import REPO

# package name -> folder (sim/ and learn/ install as hoapcom.sim and hoapcom.learn)
ROOTS = {"hoapcom": REPO / "hoapcom", "hoapcom.sim": REPO / "sim", "hoapcom.learn": REPO / "learn"}
ENTRY = {"hoapcom.train", "hoapcom.evaluate", "hoapcom.figures", "hoapcom.compare"}
ENTRY |= {"hoapcom.robustness", "hoapcom.entry", "hoapcom.sweep"}
MAX_LINES = 400


def _modules() -> dict[str, Path]:
    out = {}
    for pkg, root in ROOTS.items():
        for path in root.rglob("*.py"):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join([pkg, *parts])] = path
    return out


MODULES = _modules()


def _layer(module: str) -> str:
    if module in ENTRY:
        return "entry"
    for prefix, layer in (
        ("hoapcom.app", "app"),
        ("hoapcom.sim", "sim"),
        ("hoapcom.learn", "learn"),
    ):
        if module == prefix or module.startswith(prefix + "."):
            return layer
    return "library"


def _imports(module: str, path: Path) -> set[str]:
    """Every module this one imports (at the top or inside functions), relative ones resolved."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            found.add(name)
            found |= {f"{name}.{a.name}" for a in node.names if f"{name}.{a.name}" in MODULES}
    return found


# which layers each layer may import (besides third-party packages and itself)
ALLOWED = {
    "library": {"library"},
    "sim": {"library", "sim"},
    "learn": {"learn"},
    "app": {"library", "sim", "learn", "app"},
    "entry": {"app", "entry"},
}


def test_the_walk_sees_every_package() -> None:
    layers = {_layer(m) for m in MODULES}
    assert layers == {"library", "sim", "learn", "app", "entry"}
    assert "hoapcom.control.redundancy.solver" in MODULES and "hoapcom.app.train" in MODULES


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_run_one_way(module: str) -> None:
    mine = _layer(module)
    bad = []
    for name in _imports(module, MODULES[module]):
        if not name.startswith("hoapcom"):
            if mine == "library" and name.split(".")[0] == "pybullet":
                bad.append(name)  # the library never needs the simulator
            continue
        if name == "hoapcom.configs" or name == "hoapcom":
            continue  # the configuration idiom and the package face: every layer may use them
        if _layer(name) not in ALLOWED[mine]:
            bad.append(name)
    assert not bad, f"{module} ({mine}) imports {sorted(bad)}"


def test_no_import_cycle_between_layers() -> None:
    edges = {layer: set() for layer in ALLOWED}
    for module, path in MODULES.items():
        for name in _imports(module, path):
            if name.startswith("hoapcom") and name not in ("hoapcom", "hoapcom.configs"):
                if _layer(name) != _layer(module):
                    edges[_layer(module)].add(_layer(name))

    def reaches(a: str, b: str, seen: set[str]) -> bool:
        return any(n == b or (n not in seen and reaches(n, b, seen | {n})) for n in edges[a])

    cycles = [layer for layer in edges if reaches(layer, layer, {layer})]
    assert not cycles, f"layers in a cycle: {cycles} ({edges})"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_a_long_module_says_why(module: str) -> None:
    path = MODULES[module]
    n = len(path.read_text().splitlines())
    if n <= MAX_LINES:
        return
    doc = ast.get_docstring(ast.parse(path.read_text())) or ""
    assert "Longer than 400 lines:" in doc, f"{module} has {n} lines and no reason at its top"


#: where Python code of the project lives besides the packages
SCRIPTS = ("experiments", "bench", "tools", "examples")


def test_seed_folder_paths_are_built_by_the_run_folder_only() -> None:
    """A run folder's seed_N paths come from hoapcom.app.run_folder (RunFolder.seed)."""
    owner = MODULES["hoapcom.app.run_folder"]
    files = [p for p in MODULES.values() if p != owner]
    files += [p for d in SCRIPTS for p in (REPO / d).rglob("*.py")]
    built = []
    for path in files:
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.JoinedStr) and any(
                isinstance(v, ast.Constant) and str(v.value).endswith("seed_") for v in node.values
            ):
                built.append(f"{path.relative_to(REPO)}:{node.lineno}")
    assert not built, f"seed_N paths built outside the run folder module: {built}"


def test_no_module_imports_itself_through_others() -> None:
    """No circle of modules (imports inside functions and TYPE_CHECKING blocks count too)."""
    graph = {m: {i for i in _imports(m, p) if i in MODULES and i != m} for m, p in MODULES.items()}
    # a package's __init__ that hands names on ties it to its modules both ways: not a circle
    for m in graph:
        graph[m] = {i for i in graph[m] if not m.startswith(i + ".") and not i.startswith(m + ".")}
    state: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                found.append(stack[stack.index(n) :] + [n])
            elif n not in state:
                visit(n)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert not found, f"import circles: {found}"
