"""The wheel built from the repo, installed in a fresh venv, loads the model outside the tree."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile

import pytest

from .conftest import REPO


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> str:
    out = tmp_path_factory.mktemp("dist")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "build",
            "--wheel",
            "--no-isolation",
            "--outdir",
            str(out),
            str(REPO),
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
    for pkg in ("hoapcom/kinematics.py", "hoapcom/sim/__init__.py", "hoapcom/learn/__init__.py"):
        assert pkg in names, pkg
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
