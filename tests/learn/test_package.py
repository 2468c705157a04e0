"""The learn package depends on numpy alone, plus ``cma`` in its CMA-ES module, and exports its
public names."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import learn

LEARN_DIR = Path(learn.__file__).resolve().parent


def test_sources_import_only_stdlib_numpy_and_learn() -> None:
    allowed = set(sys.stdlib_module_names) | {"numpy", "learn", "__future__"}
    seen = set()
    for path in sorted(LEARN_DIR.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                seen |= {(path.name, a.name.split(".")[0]) for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                seen.add((path.name, node.module.split(".")[0]))
    bad = sorted((f, m) for f, m in seen if m not in allowed and (f, m) != ("cmaes.py", "cma"))
    assert not bad, f"learn imports outside numpy/stdlib: {bad}"
    assert ("cmaes.py", "cma") in seen  # the CMA-ES engine is the library's, not ours
    assert ("actor_critic.py", "numpy") in seen  # the walk did see the imports


def test_importing_learn_loads_no_heavy_dependency() -> None:
    code = (
        "import sys, learn\n"
        "heavy = {'scipy', 'pybullet', 'pinocchio', 'hoapcom', 'sim', 'qpsolvers', 'matplotlib'}\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in heavy))\n"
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
    for name in learn.__all__:
        assert hasattr(learn, name), name
    assert {"ActorCritic", "LearnerConfig", "save_checkpoint", "DivergenceError"} <= set(
        learn.__all__
    )
