"""hoapcom.learn depends on numpy alone, plus ``cma`` in its CMA-ES module, and exports its
public names."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import hoapcom.learn

LEARN_DIR = Path(hoapcom.learn.__file__).resolve().parent


def _top(module: str) -> str:
    """The import's package: hoapcom.learn for its own modules, else the top-level name."""
    if module.startswith("hoapcom.learn") or module == "hoapcom.configs":
        return "hoapcom.learn" if module.startswith("hoapcom.learn") else module
    return module.split(".")[0]


def test_sources_import_only_stdlib_numpy_and_learn() -> None:
    # hoapcom.configs: the stdlib-and-numpy module every package's configuration is declared with
    allowed = set(sys.stdlib_module_names) | {"numpy", "hoapcom.learn", "hoapcom.configs"}
    allowed.add("__future__")
    seen = set()
    for path in sorted(LEARN_DIR.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                seen |= {(path.name, _top(a.name)) for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                seen.add((path.name, _top(node.module)))
    bad = sorted((f, m) for f, m in seen if m not in allowed and (f, m) != ("cmaes.py", "cma"))
    assert not bad, f"learn imports outside numpy/stdlib: {bad}"
    assert ("cmaes.py", "cma") in seen  # the CMA-ES engine is the library's, not ours
    assert ("actor_critic.py", "numpy") in seen  # the walk did see the imports


def test_importing_learn_loads_no_heavy_dependency() -> None:
    code = (
        "import sys, hoapcom.learn\n"
        "heavy = {'scipy', 'pybullet', 'pinocchio', 'qpsolvers', 'matplotlib', 'cma'}\n"
        "mine = {'hoapcom.sim', 'hoapcom.control', 'hoapcom.kinematics', 'hoapcom.robot'}\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in heavy\n"
        "             or any(m == p or m.startswith(p + '.') for p in mine)))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        cwd=LEARN_DIR.parent,
    )
    assert out.stdout.strip() == "[]"


def test_public_names_are_exported() -> None:
    for name in hoapcom.learn.__all__:
        assert hasattr(hoapcom.learn, name), name
    assert {"ActorCritic", "LearnerConfig", "save_checkpoint", "DivergenceError"} <= set(
        hoapcom.learn.__all__
    )
