"""The wheel built from the repo: every package in it, one import name, and the core install.

The wheel is built from a copy of the source tree (setuptools writes its build folder beside
the sources). Installed alone it loads the model outside the tree; installed with its core
dependencies only (``pip install hoapcom``, no extras) into a fresh virtual environment,
``hoapcom.kinematics`` and ``hoapcom.control`` import with no PyBullet present.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile

import pytest

from .conftest import REPO


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> str:
    out = tmp_path_factory.mktemp("dist")
    src = tmp_path_factory.mktemp("src") / "hoapcom"
    shutil.copytree(
        REPO,
        src,
        ignore=shutil.ignore_patterns(
            ".git", ".venv", "runs", "build", "dist", "*.egg-info", "__pycache__", "results"
        ),
    )
    subprocess.run(
        [
            sys.executable,
            "-m",
            "build",
            "--wheel",
            "--no-isolation",
            "--outdir",
            str(out),
            str(src),
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    (whl,) = out.glob("hoapcom-*.whl")
    return str(whl)


def test_wheel_contains_urdf_and_packages(wheel: str) -> None:
    names = zipfile.ZipFile(wheel).namelist()
    assert "hoapcom/urdf/hoap2.urdf" in names
    assert "hoapcom/app/presets/cmaes.toml" in names
    # every module of the source tree, sim/ and learn/ under hoapcom/
    for root, pkg in ((REPO / "hoapcom", "hoapcom"), (REPO / "sim", "hoapcom/sim")):
        for path in root.rglob("*.py"):
            assert f"{pkg}/{path.relative_to(root).as_posix()}" in names, path
    for path in (REPO / "learn").rglob("*.py"):
        assert f"hoapcom/learn/{path.relative_to(REPO / 'learn').as_posix()}" in names, path
    # one import name: nothing installs as a generic top-level package (sim, learn, tests)
    assert {n.split("/")[0] for n in names if "/" in n} <= {"hoapcom"} | {
        n.split("/")[0] for n in names if n.split("/")[0].endswith(".dist-info")
    }


def test_installed_wheel_loads_model(wheel: str, tmp_path) -> None:
    """Install the wheel alone into a fresh directory and import from there, cwd outside the repo.

    The dependencies (pinocchio, ...) come from the running environment; the directory is first on
    ``sys.path``, so ``hoapcom`` (and its URDF) must come from the wheel, not the source tree.
    """
    site = tmp_path / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--no-deps",
            "--no-index",
            "-q",
            "--target",
            str(site),
            wheel,
        ],
        check=True,
        capture_output=True,
    )
    code = (
        "import hoapcom, hoapcom.robot as r, hoapcom.kinematics as k; rob = r.load_hoap2();"
        "print(hoapcom.__file__); print(r.hoap2_urdf_path()); print(round(rob.mass, 3), rob.n)"
    )
    env = dict(os.environ, PYTHONPATH=str(site))
    res = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        check=True,
    )
    pkg, path, numbers = res.stdout.strip().splitlines()
    assert pkg.startswith(str(site)) and path.startswith(str(site)), res.stdout
    assert str(REPO) not in pkg + path
    assert numbers == "7.16 21"


def test_the_core_install_imports_the_library_without_pybullet(wheel: str, tmp_path) -> None:
    """``pip install hoapcom`` (no extras) in a fresh venv: the library imports, PyBullet is not
    installed, and none of the simulator, the learners or the application is loaded."""
    venv = tmp_path / "core"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, capture_output=True)
    py = venv / "bin" / "python"
    res = subprocess.run(
        [str(py), "-m", "pip", "install", "-q", wheel], capture_output=True, text=True
    )
    assert res.returncode == 0, res.stderr[-2000:]
    code = (
        "import importlib.util, sys\n"
        "import hoapcom.kinematics as hk, hoapcom.control.redundancy as hr\n"
        "import hoapcom.control.balance, hoapcom.control.tasks\n"
        "robot = hk.load_hoap2(); kin = hk.Kinematics(robot); kin.update(robot.standing)\n"
        "solver = hr.RedundancySolver(hr.RedundancyConfig.paper(robot))\n"
        "q_dot = solver.solve(hr.TaskData(kin.primary_task_jacobian(), [0.0] * 12))\n"
        "print(importlib.util.find_spec('pybullet') is None, round(robot.mass, 2))\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('pybullet', 'cma', 'tqdm')"
        " or m.startswith(('hoapcom.sim', 'hoapcom.learn', 'hoapcom.app'))))\n"
    )
    res = subprocess.run([str(py), "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    first, loaded = res.stdout.strip().splitlines()
    assert first == "True 7.16" and loaded == "[]"
