"""Faults around the run folder: a file in the way, a read-only folder, a full disk, a kill while
a checkpoint is written, and two writers at once. In every case the last good checkpoint and
results survive and the message says what to do, with the documented exit code (3: run folder).
"""

from __future__ import annotations

import errno
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from hoapcom.app import train_cli
from hoapcom.app.checkpoints import read_seed_checkpoint
from hoapcom.app.evaluate_cli import main as evaluate_main
from hoapcom.app.run_folder import flock

from .test_train import _cli_args

K = 2  # episodes


@pytest.fixture(scope="module")
def done_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("faults") / "run"
    assert train_cli.main(_cli_args(out, "--episodes", str(K), "--seeds", "0")) == 0
    return out


def _snapshot(run: Path) -> dict[str, bytes]:
    return {
        p.relative_to(run).as_posix(): p.read_bytes()
        for p in sorted(run.rglob("*"))
        if p.is_file() and p.name != ".lock"
    }


def test_out_is_an_existing_file(tmp_path: Path, capsys: Any) -> None:
    (tmp_path / "f").write_text("x")
    for out in (tmp_path / "f", tmp_path / "f" / "inside"):
        code = train_cli.main(_cli_args(out, "--episodes", "1", "--seeds", "0"))
        err = capsys.readouterr().err
        assert code == 3, err
        assert "cannot write the run folder" in err and "Traceback" not in err
    assert (tmp_path / "f").read_text() == "x"


def test_an_empty_out_is_refused(capsys: Any) -> None:
    assert train_cli.main(["--out", "", "--episodes", "1"]) == 2
    assert "--out is empty" in capsys.readouterr().err


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_folder(tmp_path: Path, capsys: Any) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        code = train_cli.main(_cli_args(ro / "run", "--episodes", "1", "--seeds", "0"))
    finally:
        ro.chmod(0o700)
    err = capsys.readouterr().err
    assert code == 3 and "cannot write the run folder" in err


def test_a_full_disk_during_a_checkpoint_keeps_the_last_one(
    done_run: Path, tmp_path: Path, capsys: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """ENOSPC while the next checkpoint is written (monkeypatched: no tmpfs needed)."""
    run = tmp_path / "run"
    shutil.copytree(done_run, run)
    before = read_seed_checkpoint(run / "seed_0" / "checkpoint.npz")
    import hoapcom.learn.checkpoint as ckmod

    real_replace = ckmod.os.replace

    def full(src: str, dst: str) -> None:
        if str(dst).endswith("checkpoint.npz"):
            raise OSError(errno.ENOSPC, "No space left on device", str(dst))
        real_replace(src, dst)

    monkeypatch.setattr(ckmod.os, "replace", full)
    code = train_cli.main(
        ["--resume", str(run), "--episodes", str(2 * K), "--no-progress", "--workers", "1"]
    )
    err = capsys.readouterr().err
    monkeypatch.undo()
    assert code == 3, err  # a run-folder problem, not a crash
    assert "No space left" in err and "Traceback" not in err and "--resume" in err
    after = read_seed_checkpoint(run / "seed_0" / "checkpoint.npz")
    assert after.episode == before.episode  # the last good checkpoint, intact
    assert not list((run / "seed_0").glob("*.tmp*"))  # no half-written file left behind
    # and the run continues once there is space again
    assert train_cli.main(["--resume", str(run), "--no-progress", "--workers", "1"]) == 0
    assert read_seed_checkpoint(run / "seed_0" / "checkpoint.npz").episode == 2 * K


def test_a_kill_while_a_checkpoint_is_written_keeps_the_last_one(
    done_run: Path, tmp_path: Path
) -> None:
    """SIGKILL of a process that has written the temporary file but not yet replaced the
    checkpoint: the checkpoint on disk is the old one, complete, and the run resumes."""
    run = tmp_path / "run"
    shutil.copytree(done_run, run)
    before = (run / "seed_0" / "checkpoint.npz").read_bytes()
    code = (
        "import os, signal, sys\n"
        "import hoapcom.learn.checkpoint as ck\n"
        "real = os.replace\n"
        "def die(src, dst):\n"
        "    if str(dst).endswith('checkpoint.npz'):\n"
        "        os.kill(os.getpid(), signal.SIGKILL)\n"
        "    real(src, dst)\n"
        "os.replace = die\n"
        "from hoapcom.app import train_cli\n"
        f"sys.exit(train_cli.main(['--resume', {str(run)!r}, '--episodes', '{2 * K}', "
        "'--no-progress', '--workers', '1']))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=600)
    assert proc.returncode == -9
    assert (run / "seed_0" / "checkpoint.npz").read_bytes() == before
    assert train_cli.main(["--resume", str(run), "--no-progress", "--workers", "1"]) == 0
    assert read_seed_checkpoint(run / "seed_0" / "checkpoint.npz").episode == 2 * K


def test_two_trainings_in_one_folder(done_run: Path, tmp_path: Path, capsys: Any) -> None:
    run = tmp_path / "run"
    shutil.copytree(done_run, run)
    before = _snapshot(run)
    with flock(run / ".lock", "test"):  # as a training in progress holds it
        code = train_cli.main(["--resume", str(run), "--no-progress", "--workers", "1"])
    err = capsys.readouterr().err
    assert code == 3 and "in use by another hoapcom.train process" in err
    assert _snapshot(run) == before


def test_an_evaluation_into_a_training_folder(done_run: Path, tmp_path: Path, capsys: Any) -> None:
    run = tmp_path / "run"
    shutil.copytree(done_run, run)
    before = _snapshot(run)
    assert evaluate_main(["--policy", "hold", "--out", str(run)]) == 2
    assert "training run's folder" in capsys.readouterr().err
    assert _snapshot(run) == before


def test_a_run_folder_that_lost_its_config_says_how_to_recover(
    done_run: Path, tmp_path: Path, capsys: Any
) -> None:
    run = tmp_path / "run"
    shutil.copytree(done_run, run)
    (run / "config.json").unlink()
    before = _snapshot(run)
    for args in (
        ["--resume", str(run)],
        _cli_args(run, "--episodes", str(K), "--seeds", "0"),
    ):
        code = train_cli.main([*args, "--no-progress", "--workers", "1"])
        err = capsys.readouterr().err
        assert code == 3 and "but no config.json" in err
        assert "put its configuration back" in err and "move the seed_N folders away" in err
    assert _snapshot(run) == before


def test_a_refused_init_from_leaves_no_folder_behind(tmp_path: Path, capsys: Any) -> None:
    out = tmp_path / "new"
    code = train_cli.main(_cli_args(out, "--episodes", "1", "--init-from", str(tmp_path / "x")))
    assert code in (2, 3) and "x" in capsys.readouterr().err
    assert not out.exists()
