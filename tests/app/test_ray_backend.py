"""hoapcom.train --backend ray on a local two-CPU Ray cluster: the bits of the local backend.

The runs are those of tests/app/test_train_episodic.py (the shortened task, generations of 4
candidates, 2 generations) and of tests/app/test_train.py (the actor-critic, a few episodes).
Skipped where Ray is not installed (``pip install "hoapcom[ray]"``).
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ray = pytest.importorskip("ray")

from hoapcom.learn import load_checkpoint  # noqa: E402

from hoapcom.app import train, train_cli  # noqa: E402
from hoapcom.app.run_folder import EVAL_COLUMNS  # noqa: E402
from hoapcom.app.sources import load_run_config  # noqa: E402

from .test_train import REPO, SHORT, _rows  # noqa: E402
from .test_train_episodic import _assert_same_run, _config  # noqa: E402

WALL_KEYS = ("train_wall_seconds", "written", "wall_seconds", "machine")


@pytest.fixture(scope="module")
def cluster() -> Any:
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def local_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ray_reference") / "local"
    train.run_training(_config("cmaes"), out, progress=False, workers=1, figures=False)
    return out


def _comparable(x: Any) -> Any:
    """x without its wall times (keys, and the wall_seconds cells of table rows)."""
    if isinstance(x, dict):
        cols = x.get("columns")
        out = {}
        for k, v in x.items():
            if k in WALL_KEYS or "per_minute" in k:
                continue
            if k == "rows" and cols and "wall_seconds" in cols:
                i = list(cols).index("wall_seconds")
                v = [[c for j, c in enumerate(r) if j != i] for r in v]
            elif k == "row" and len(v) == len(EVAL_COLUMNS):
                v = [c for j, c in enumerate(v) if EVAL_COLUMNS[j] != "wall_seconds"]
            out[k] = _comparable(v)
        return out
    if isinstance(x, np.ndarray):
        return ("array", x.dtype.str, x.shape, x.tobytes())  # bit for bit
    if isinstance(x, list | tuple):
        return [_comparable(v) for v in x]
    return x


def _checkpoint(run: Path, seed: int = 0) -> Any:
    return _comparable(load_checkpoint(run / f"seed_{seed}" / "checkpoint.npz"))


def _files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))  # no locks


def _json(path: Path) -> Any:
    return _comparable(json.loads(path.read_text()))


def test_an_episodic_run_on_ray_gives_the_local_bits(
    cluster: Any, local_run: Path, tmp_path: Path
) -> None:
    out = tmp_path / "ray"
    train.run_training(
        _config("cmaes"), out, progress=False, workers=2, figures=False, backend="ray"
    )
    _assert_same_run(out, local_run)  # learner state, metrics.csv, evals.csv
    assert _checkpoint(out) == _checkpoint(local_run)
    for name in ("baseline.json", "summary.json", "seed_0/final_eval.json", "seed_0/best.npz"):
        if name.endswith(".npz"):
            assert _comparable(load_checkpoint(out / name)) == _comparable(
                load_checkpoint(local_run / name)
            )
            continue
        assert _json(out / name) == _json(local_run / name), name
    sitting = json.loads((out / "sittings.jsonl").read_text().splitlines()[-1])
    assert sitting["backend"] == "ray" and sitting["workers"] == 2


@pytest.mark.slow
def test_an_actor_killed_mid_generation_changes_no_bit(
    cluster: Any, local_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    killed: list[str] = []

    def kill_one() -> None:
        names = sorted(n for n in ray.util.list_named_actors() if n.startswith("hoapcom-rollouts-"))
        ray.kill(ray.get_actor(names[0]))
        killed.append(names[0])

    def after_generation(seed: int, generation: int) -> None:
        if generation == 1:  # generation 2 starts now: kill a worker in its first episodes
            threading.Timer(0.3, kill_one).start()

    out = tmp_path / "killed"
    train.run_training(
        _config("cmaes"),
        out,
        progress=False,
        workers=2,
        evaluate=False,
        backend="ray",
        on_episode=after_generation,
    )
    assert killed
    assert "played again on a fresh worker" in capsys.readouterr().err
    _assert_same_run(out, local_run)
    assert _checkpoint(out) == _checkpoint(local_run)


@pytest.mark.slow
def test_actor_critic_seeds_run_as_ray_tasks_with_the_local_bits(
    cluster: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = load_run_config(None, [*SHORT, "run.episodes=2", "run.seeds=[0,1]", "run.eval_every=2"])
    train.run_training(cfg, tmp_path / "local", progress=False, workers=2, figures=False)
    marker = tmp_path / "kill_once"
    marker.write_text("")

    def die_once(seed: int, episode: int, marker: str = str(marker)) -> None:
        import os

        if seed == 0 and episode == 0 and os.path.exists(marker):
            os.unlink(marker)
            os._exit(1)  # the task's worker process dies after seed 0's first episode

    train.run_training(
        cfg,
        tmp_path / "ray",
        progress=False,
        workers=2,
        figures=False,
        backend="ray",
        on_episode=die_once,
    )
    assert not marker.exists()
    assert "continues from its last checkpoint" in capsys.readouterr().err
    a, b = tmp_path / "local", tmp_path / "ray"
    assert _rows(a / "metrics.csv") == _rows(b / "metrics.csv")
    assert _json(a / "summary.json") == _json(b / "summary.json")
    for s in (0, 1):  # the driver wrote every file the tasks wrote on their nodes
        files = _files(a / f"seed_{s}")
        assert _files(b / f"seed_{s}") == files
        assert _checkpoint(a, s) == _checkpoint(b, s)
        assert _rows(a / f"seed_{s}" / "evals.csv") == _rows(b / f"seed_{s}" / "evals.csv")
        for name in files:
            if name.endswith(".json"):
                assert _json(a / f"seed_{s}" / name) == _json(b / f"seed_{s}" / name), name


def test_an_unreachable_ray_address_is_an_error_naming_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "never"
    args = ["--out", str(out), "--backend", "ray", "--ray-address", "127.0.0.1:1"]
    assert train_cli.main([*args, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "--ray-address 127.0.0.1:1" in err and "ray start --head" in err
    assert not out.exists()  # nothing written
    assert train_cli.main(["--out", str(out), "--ray-address", "127.0.0.1:1"]) == 2
    assert "needs --backend ray" in capsys.readouterr().err


def test_without_ray_the_backend_names_the_install_command(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now raises ImportError
    out = tmp_path / "never"
    code = train_cli.main(["--out", str(out), "--backend", "ray", "--workers", "1"])
    assert code == 2
    assert 'pip install "hoapcom[ray]"' in capsys.readouterr().err
    assert not out.exists()


def test_the_local_backend_never_imports_ray() -> None:
    code = (
        "import sys, hoapcom.app.train_cli, hoapcom.app.jobs, hoapcom.app.ray_backend; "
        "assert 'ray' not in sys.modules, 'ray imported'"
    )
    subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True)


@pytest.mark.slow
def test_batches_in_flight_on_ray_come_back_whole_and_in_order(cluster: Any) -> None:
    """Several batches submitted together share the actors and each comes back whole, in its
    own order, with the plays of the batches played one at a time."""
    from hoapcom.app.ray_backend import RayExecutor

    config = _config("cmaes")
    n = 10 * 20  # the shortened runs' 10 x 20 basis
    rng = np.random.default_rng(4)
    batches = [[rng.normal(0.0, 0.01, n) for _ in range(k)] for k in (2, 1, 3)]
    ex = RayExecutor(config, 2)
    try:
        solo = [ex.play(b) for b in batches]
        tickets = [ex.submit(b) for b in batches]
        got = {}
        while len(got) < len(tickets):
            t, plays = ex.next_batch()
            assert not isinstance(plays, BaseException)
            got[t] = plays
    finally:
        ex.close()

    def outcomes(plays: list) -> list:
        return [{k: v for k, v in p.outcome.items() if k != "wall_seconds"} for p in plays]

    for t, want in zip(tickets, solo, strict=True):
        assert outcomes(got[t]) == outcomes(want)
        assert [p.trajectory for p in got[t]] == [p.trajectory for p in want]


def test_a_robust_run_on_ray_gives_the_local_bits(cluster: Any, tmp_path: Path) -> None:
    """Every candidate on K drawn worlds: Ray's actors build the worlds as the local pool does."""
    from .test_robust import _config as robust_config
    from .test_robust import world_toy

    config = robust_config().replace(seeds=(0,))
    local, remote = tmp_path / "local", tmp_path / "ray"
    for out, backend, workers in ((local, "local", 1), (remote, "ray", 2)):
        train.run_training(
            config, out, progress=False, workers=workers, figures=False, backend=backend,
            env_factory=world_toy,
        )  # fmt: skip
    a = load_checkpoint(local / "seed_0" / "checkpoint.npz")["learner"]
    b = load_checkpoint(remote / "seed_0" / "checkpoint.npz")["learner"]
    assert a["theta"].tobytes() == b["theta"].tobytes()
    worlds = (local / "seed_0" / "worlds.csv").read_text()
    assert (remote / "seed_0" / "worlds.csv").read_text() == worlds
