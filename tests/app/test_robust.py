"""The robust objective ([uncertainty] worlds = K): every candidate on the same K drawn worlds,
its score the aggregate of its K returns (against an independent count of worlds.csv), the same
bits with one or two workers and after a resume, and the refusals of what it cannot do."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hoapcom.learn import load_checkpoint
from hoapcom.sim.outcome import Outcome
from hoapcom.sim.uncertainty import PARAMETERS, held_out_generator, training_generator

from hoapcom.app import robust, train
from hoapcom.app.config import RunConfig, RunConfigError
from hoapcom.app.rollouts import WORLDS_KEPT, InProcessExecutor, InWorld
from hoapcom.app.sources import load_run_config

SEEDS = (0, 1)
GENS = 3
POP = 4
K = 3


class WorldToyEnv:
    """A deterministic stand-in for PunchEnv whose dynamics depend on its world: the CoM x
    integrates the action times the servo stiffness over 300 N m/rad, and the reward is scaled
    by the floor friction."""

    built: list[float] = []  # the pd_kp of every env built in this process
    closed: list[float] = []

    def __init__(self, config: RunConfig) -> None:
        self.gain = config.world.pd_kp / 300.0
        self.mu = config.world.floor_friction
        WorldToyEnv.built.append(config.world.pd_kp)
        self.outcome = Outcome()

    def reset(self, seed: int | None = None) -> np.ndarray:
        self.x, self.t, self.k = 0.0, 0.5, 0
        self.outcome = Outcome()
        return np.array([self.x, self.t])

    def step(self, action: float | None) -> tuple[np.ndarray, float, bool, dict[str, Any]]:
        self.x += 0.05 * self.gain * (0.0 if action is None else action)
        self.t += 0.05
        self.k += 1
        done = self.k >= 10
        if done:
            self.outcome.momentum = 0.1 * self.x
            self.outcome.fell = self.x > 0.004  # a far lean "falls"
        return np.array([self.x, self.t]), self.mu * (1.0 + 100.0 * self.x), done, {}

    def close(self) -> None:
        WorldToyEnv.closed.append(self.gain * 300.0)


def world_toy(config: RunConfig) -> WorldToyEnv:
    """A picklable env factory (spawned workers import it by name)."""
    return WorldToyEnv(config)


def _config(*extra: str) -> RunConfig:
    return load_run_config(
        None,
        [
            "learner.kind='cmaes'",
            f"learner.population={POP}",
            "learner.sigma=0.3",
            f"run.episodes={POP * GENS}",
            f"run.seeds={list(SEEDS)}",
            "run.snapshot_times=[]",
            f"uncertainty.worlds={K}",
            "uncertainty.aggregate='cvar'",
            "uncertainty.cvar_fraction=0.5",
            *extra,
        ],
    )


def _run(config: RunConfig, out: Path, workers: int = 1, **kw: Any) -> None:
    train.run_training(
        config, out, workers=workers, progress=False, figures=False, env_factory=world_toy, **kw
    )


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _bits(out: Path) -> dict[int, bytes]:
    out_bits = {}
    for s in SEEDS:
        st = load_checkpoint(out / f"seed_{s}" / "checkpoint.npz")["learner"]
        out_bits[s] = st["theta"].tobytes() + st["state"]["returns"].tobytes()
    return out_bits


@pytest.fixture(scope="module")
def run1(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("robust1")
    _run(_config(), out)
    return out


def test_aggregates_against_closed_forms() -> None:
    r = np.array([3.0, -1.0, 2.0, 0.0])
    assert robust.aggregate(r, "mean", 0.25) == 1.0
    assert robust.aggregate(r, "min", 0.25) == -1.0
    assert robust.aggregate(r, "cvar", 0.25) == -1.0  # ceil(0.25 * 4) = 1 world
    assert robust.aggregate(r, "cvar", 0.5) == -0.5  # the worst two
    assert robust.aggregate(r, "cvar", 0.3) == -0.5  # ceil(1.2) = 2
    assert robust.aggregate(r, "cvar", 1.0) == 1.0
    with pytest.raises(ValueError, match="mean, min, cvar"):
        robust.aggregate(r, "median", 0.5)


def test_a_generations_worlds_come_from_the_seed_and_the_generation_alone() -> None:
    c = _config()
    a = robust.generation_worlds(c, 0, 1)
    assert [d.point for d in a] == [d.point for d in robust.generation_worlds(c, 0, 1)]
    assert [d.point for d in a] != [d.point for d in robust.generation_worlds(c, 0, 2)]
    assert [d.point for d in a] != [d.point for d in robust.generation_worlds(c, 1, 1)]
    first = training_generator(0, 1).uniform()
    assert first != held_out_generator(0).uniform()  # the test set's stream is another


def test_corner_training_worlds_leave_the_held_out_set_uniform() -> None:
    """``training_draw = corners``: a generation's worlds sit on the edges of the ranges; the
    held-out test set of the same run is drawn as always."""
    from hoapcom.app import held_out

    c = _config("uncertainty.training_draw='corners'")
    for d in robust.generation_worlds(c, 0, 1):
        for name in PARAMETERS:
            assert d.point[name] in c.uncertainty.bounds(name), name
    assert "corner worlds" in c.describe()
    test_set = [d.point for d in held_out.held_out_worlds(c, 20)]
    assert test_set == [d.point for d in held_out.held_out_worlds(_config(), 20)]
    edges = c.uncertainty.bounds("servo_stiffness")
    assert any(d["servo_stiffness"] not in edges for d in test_set)


def test_every_candidate_meets_the_same_worlds_and_is_told_their_aggregate(run1: Path) -> None:
    for s in SEEDS:
        worlds = _rows(run1 / f"seed_{s}" / "worlds.csv")
        metrics = _rows(run1 / f"seed_{s}" / "metrics.csv")
        assert len(worlds) == GENS * POP * K and len(metrics) == GENS * POP
        for g in range(GENS):
            draws = robust.generation_worlds(_config(), s, g)
            for i in range(POP):
                e = g * POP + i
                mine = [w for w in worlds if int(w["episode"]) == e]
                assert [int(w["world"]) for w in mine] == list(range(K))
                for w, d in zip(mine, draws, strict=True):  # the generation's K worlds, every one
                    assert [float(w[p]) for p in PARAMETERS] == pytest.approx(
                        [d.point[p] for p in PARAMETERS], rel=1e-12
                    )
                returns = sorted(float(w["return"]) for w in mine)
                cvar = sum(returns[: math.ceil(0.5 * K)]) / math.ceil(0.5 * K)
                row = metrics[e]
                assert float(row["return"]) == pytest.approx(cvar, rel=1e-12)
                assert row["fell"] == str(int(any(w["fell"] == "1" for w in mine)))
                momenta = [float(w["momentum"]) for w in mine]
                assert float(row["momentum"]) == pytest.approx(np.mean(momenta), rel=1e-12)
        # the worlds differ in their returns (the draws reach the dynamics)
        assert len({w["return"] for w in worlds[:K]}) == K
        # the mean is played once per generation, in the nominal world
        assert len(_rows(run1 / f"seed_{s}" / "evals.csv")) == GENS


def test_two_workers_and_a_resume_give_the_same_bits(run1: Path, tmp_path: Path) -> None:
    two = tmp_path / "two"
    _run(_config(), two, workers=2)
    assert _bits(two) == _bits(run1)
    part = tmp_path / "part"
    _run(_config().replace(episodes=POP), part)
    _run(_config(), part, resume=True, resume_overrides=lambda c: c.replace(episodes=POP * GENS))
    assert _bits(part) == _bits(run1)
    for s in SEEDS:
        a = (run1 / f"seed_{s}" / "worlds.csv").read_text()
        assert (part / f"seed_{s}" / "worlds.csv").read_text() == a
        assert (two / f"seed_{s}" / "worlds.csv").read_text().splitlines()[0] == a.splitlines()[0]


def test_from_episodes_keeps_the_first_generations_nominal(tmp_path: Path) -> None:
    out = tmp_path / "late"
    _run(_config(f"uncertainty.from_episodes={POP}", "run.seeds=[0]"), out)
    episodes = {int(w["episode"]) for w in _rows(out / "seed_0" / "worlds.csv")}
    assert episodes == set(range(POP, POP * GENS))
    nominal = tmp_path / "nominal"
    _run(_config("uncertainty.worlds=0", "run.seeds=[0]"), nominal)
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_seconds"} for r in rows]  # noqa: E731
    late, nom = (strip(_rows(o / "seed_0" / "metrics.csv")) for o in (out, nominal))
    assert (
        late[:POP] == nom[:POP] and late[POP:] != nom[POP:]
    )  # the nominal generation, bit for bit
    assert "each candidate on 3 drawn worlds (cvar of the worst 0.5) from episode 4" in (
        _config(f"uncertainty.from_episodes={POP}").describe()
    )


def test_a_worker_keeps_a_few_worlds_built() -> None:
    WorldToyEnv.built.clear()
    WorldToyEnv.closed.clear()
    config = _config()
    ex = InProcessExecutor(config, world_toy)
    theta = np.full(config.learner.n_basis_x * config.learner.n_basis_t, 0.2)
    try:
        worlds = [config.world.replace(pd_kp=kp) for kp in (200.0, 250.0, 350.0, 400.0, 450.0)]
        nominal, *other = ex.play([theta, *(InWorld(theta, w) for w in worlds)])
        assert ex.play([InWorld(theta, config.world)])[0].outcome == nominal.outcome
        moms = [p.outcome["momentum"] for p in other]
        assert moms == sorted(moms) and len(set(moms)) == len(worlds)  # stiffer, further
        assert WorldToyEnv.built == [300.0, *(w.pd_kp for w in worlds)]
        assert WorldToyEnv.closed == [200.0]  # the least recently used, past WORLDS_KEPT
        assert WORLDS_KEPT == 4
        ex.play([InWorld(theta, worlds[-1])])  # kept: not built again
        assert len(WorldToyEnv.built) == 1 + len(worlds)
    finally:
        ex.close()


@pytest.mark.parametrize(
    "override, match",
    [
        (["uncertainty.worlds=-1"], "uncertainty.*worlds"),
        (["uncertainty.worlds=65"], "uncertainty.*worlds"),
        (["uncertainty.aggregate='median'"], "mean, min, cvar|cvar"),
        (["uncertainty.cvar_fraction=0"], "cvar_fraction"),
        (["learner.kind='actor_critic'", "uncertainty.worlds=2"], "episodic learner"),
        (["uncertainty.worlds=2", "learner.tilt_constraint_deg=1.5"], "not supported"),
    ],
)
def test_what_it_cannot_do_is_refused_at_load(override: list[str], match: str) -> None:
    with pytest.raises(RunConfigError, match=match):
        load_run_config(None, ["learner.kind='cmaes'", *override])


def test_a_resume_that_changes_the_worlds_or_their_ranges_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "r"
    _run(_config("run.seeds=[0]").replace(episodes=POP), out)
    for change in (
        {"worlds": K + 1},
        {"floor_friction": (0.5, 1.2)},
        {"training_draw": "corners"},
    ):
        with pytest.raises(RunConfigError, match="uncertainty"):
            _run(
                _config("run.seeds=[0]"),
                out,
                resume=True,
                resume_overrides=lambda c, ch=change: c.replace(
                    uncertainty=c.uncertainty.replace(**ch)
                ),
            )
    assert json.loads((out / "config.json").read_text())["uncertainty"]["worlds"] == K
