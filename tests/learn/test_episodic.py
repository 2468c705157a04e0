"""The episodic learners (PGPE, CMA-ES): convergence on toy objectives, the ask/tell contract,
bit-exact checkpoints, and typed errors for bad settings."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hoapcom.learn import (
    CMAES,
    PGPE,
    CheckpointError,
    DivergenceError,
    LearnConfigError,
    LearnerConfig,
    LearnError,
    StateError,
    centered_ranks,
    episodic_learner_from_state,
    load_checkpoint,
    make_episodic_learner,
    save_checkpoint,
)

DIM = 10
TARGET = np.linspace(-0.8, 0.9, DIM)  # the optimum of the toy objectives


def quadratic(x: np.ndarray) -> float:
    """A 10-D ill-conditioned quadratic to maximise (condition 10): 0 at TARGET."""
    return -float(np.sum(np.logspace(0, 1, DIM) * (x - TARGET) ** 2))


LEARNERS = {
    "pgpe": lambda rng: PGPE(DIM, 20, 0.3, rng),
    "cmaes-full": lambda rng: CMAES(DIM, 12, 0.3, rng, covariance="full"),
    "cmaes-diagonal": lambda rng: CMAES(DIM, 12, 0.3, rng, covariance="diagonal"),
}


def run(learner, objective, generations: int) -> None:
    for _ in range(generations):
        cand = learner.ask()
        learner.tell([objective(x) for x in cand])


# stated budgets: generations (x population = episodes) to get within 0.01 of the optimum
BUDGET = {"pgpe": 400, "cmaes-full": 150, "cmaes-diagonal": 150}


@pytest.mark.parametrize("name", sorted(LEARNERS))
def test_converges_on_a_10d_quadratic_within_its_budget(name: str) -> None:
    learner = LEARNERS[name](np.random.default_rng(3))
    start = np.linalg.norm(learner.theta - TARGET)
    run(learner, quadratic, BUDGET[name])
    err = float(np.linalg.norm(learner.theta - TARGET))
    assert start > 1.0
    assert err < 0.01, f"{name}: |theta - optimum| = {err:.3g} after {BUDGET[name]} generations"


# |theta - optimum| reached within BUDGET with N(0, 0.1^2) noise on every return (from 2.1)
NOISY_TOLERANCE = {"pgpe": 0.15, "cmaes-full": 0.4, "cmaes-diagonal": 0.4}


@pytest.mark.parametrize("name", sorted(LEARNERS))
def test_finds_the_best_arm_of_a_noisy_bandit(name: str) -> None:
    """A continuous bandit: each return is -|x - x*|^2 plus N(0, 0.1^2) noise (from a generator
    of its own). The mean still ends near the best arm; PGPE's symmetric pairs average the
    noise best."""
    noise = np.random.default_rng(99)

    def noisy(x: np.ndarray) -> float:
        return -float(np.sum((x - TARGET) ** 2)) + 0.1 * float(noise.standard_normal())

    learner = LEARNERS[name](np.random.default_rng(5))
    run(learner, noisy, BUDGET[name])
    err = float(np.linalg.norm(learner.theta - TARGET))
    assert err < NOISY_TOLERANCE[name], f"{name}: |theta - optimum| = {err:.3g} under noise"


@pytest.mark.parametrize("name", sorted(LEARNERS))
def test_a_checkpoint_continues_bit_for_bit(name: str, tmp_path) -> None:
    a = LEARNERS[name](np.random.default_rng(11))
    run(a, quadratic, 7)
    save_checkpoint(tmp_path / "l.npz", {"learner": a.state_dict()})
    b = LEARNERS[name](np.random.default_rng(12345))  # another generator: replaced on load
    b.load_state_dict(load_checkpoint(tmp_path / "l.npz")["learner"])
    assert b.generation == a.generation == 7
    assert b.episodes == a.episodes
    run(a, quadratic, 5)
    run(b, quadratic, 5)
    assert a.theta.tobytes() == b.theta.tobytes()
    assert a.search_std.tobytes() == b.search_std.tobytes()
    assert np.array_equal(a.ask(), b.ask())


@pytest.mark.parametrize("name", sorted(LEARNERS))
def test_same_seed_same_candidates_and_no_global_random_state(name: str) -> None:
    np.random.seed(0)  # noqa: NPY002 - the legacy global state cma would use by default
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    a, b = LEARNERS[name](np.random.default_rng(1)), LEARNERS[name](np.random.default_rng(1))
    run(a, quadratic, 3)
    run(b, quadratic, 3)
    assert np.array_equal(a.ask(), b.ask())
    # cma drew from our generator only, never from numpy's global one
    assert np.array_equal(np.random.get_state()[1], before)  # noqa: NPY002
    c = LEARNERS[name](np.random.default_rng(2))
    run(c, quadratic, 3)
    assert not np.array_equal(a.ask(), c.ask())


def test_pgpe_samples_symmetric_pairs_and_adapts_each_sigma() -> None:
    learner = PGPE(DIM, 8, 0.2, np.random.default_rng(0))
    cand = learner.ask()
    mean = np.array(learner.theta)
    np.testing.assert_allclose(
        cand[0::2] + cand[1::2], np.broadcast_to(2 * mean, (4, DIM)), atol=1e-15
    )
    run(learner, quadratic, 200)
    std = np.array(learner.search_std)
    assert std.max() < 0.2  # shrank near the optimum
    assert std.max() / std.min() > 1.5  # per weight: the stiff axes shrink more


def test_pgpe_baseline_shaping_also_converges() -> None:
    learner = PGPE(DIM, 20, 0.3, np.random.default_rng(3), shaping="baseline")
    run(learner, lambda x: 10.0 + quadratic(x), 400)
    assert float(np.linalg.norm(learner.theta - TARGET)) < 0.05


def test_centered_ranks() -> None:
    f = centered_ranks(np.array([3.0, -5.0, 10.0, 0.0]))
    np.testing.assert_allclose(f, [1 / 6, -0.5, 0.5, -1 / 6])
    assert math.isclose(float(centered_ranks(np.arange(7.0)).sum()), 0.0, abs_tol=1e-12)
    # invariant to increasing transformations (a fall's penalty only has to rank last)
    r = np.array([0.3, -5.0, 0.9, 0.1])
    np.testing.assert_array_equal(centered_ranks(r), centered_ranks(np.exp(r)))


def test_ask_tell_contract() -> None:
    learner = CMAES(DIM, 6, 0.1, np.random.default_rng(0))
    with pytest.raises(LearnError, match="without a preceding ask"):
        learner.tell(np.zeros(6))
    cand = learner.ask()
    assert cand.shape == (6, DIM) and not cand.flags.writeable
    assert learner.ask() is cand  # asking twice draws nothing new
    with pytest.raises(LearnError, match="between ask"):
        learner.state_dict()
    with pytest.raises(StateError, match="6 returns"):
        learner.tell(np.zeros(5))
    with pytest.raises(DivergenceError, match="episode return"):
        learner.tell([0.0, 1.0, math.nan, 0.0, 0.0, 0.0])
    learner.tell(np.arange(6.0))
    assert learner.generation == 1 and learner.episodes == 6


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"population": 1}, "population"),
        ({"population": 0}, "population"),
        ({"kind": "pgpe", "population": 7}, "population"),
        ({"sigma": 0.0}, "sigma"),
        ({"sigma": -0.01}, "sigma"),
        ({"sigma": math.nan}, "sigma"),
        ({"kind": "reinforce"}, "kind"),
        ({"cmaes_covariance": "sparse"}, "cmaes_covariance"),
        ({"pgpe_shaping": "softmax"}, "pgpe_shaping"),
        ({"pgpe_lr_mean": 0.0}, "pgpe_lr_mean"),
        ({"pgpe_sigma_max_change": 1.5}, "pgpe_sigma_max_change"),
        ({"pgpe_momentum": 1.0}, "pgpe_momentum"),
    ],
)
def test_bad_settings_are_typed_errors_naming_the_field(changes: dict, field: str) -> None:
    base = {"kind": "cmaes"}
    with pytest.raises(LearnConfigError) as info:
        LearnerConfig(**{**base, **changes})
    assert info.value.field == field
    assert field in str(info.value)


@pytest.mark.parametrize("bad", [1, 0, -3])
def test_learner_classes_refuse_a_population_below_two(bad: int) -> None:
    for cls in (PGPE, CMAES):
        with pytest.raises(LearnConfigError, match="population") as info:
            cls(DIM, bad, 0.1, np.random.default_rng(0))
        assert info.value.field == "population"


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_learner_classes_refuse_a_bad_sigma(bad: float) -> None:
    for cls in (PGPE, CMAES):
        with pytest.raises(LearnConfigError, match="sigma") as info:
            cls(DIM, 4, bad, np.random.default_rng(0))
        assert info.value.field == "sigma"


def test_a_checkpoint_of_one_kind_is_refused_by_another() -> None:
    pgpe_cfg = LearnerConfig(kind="pgpe", population=4, n_basis_x=2, n_basis_t=5)
    cma_cfg = pgpe_cfg.replace(kind="cmaes")
    state = make_episodic_learner(pgpe_cfg, np.random.default_rng(0)).state_dict()
    with pytest.raises(CheckpointError, match="pgpe learner, but learner.kind = 'cmaes'"):
        episodic_learner_from_state(cma_cfg, state)
    with pytest.raises(CheckpointError, match="not a cmaes state dict"):
        make_episodic_learner(cma_cfg, np.random.default_rng(0)).load_state_dict(state)
    ac_state = {"format": "learn.ActorCritic", "theta": np.zeros(10)}
    with pytest.raises(CheckpointError, match="actor_critic learner"):
        episodic_learner_from_state(cma_cfg, ac_state)


def test_a_checkpoint_with_other_settings_is_refused() -> None:
    a = PGPE(DIM, 4, 0.1, np.random.default_rng(0))
    b = PGPE(DIM, 4, 0.1, np.random.default_rng(0), lr_mean=0.5)
    with pytest.raises(CheckpointError, match="settings"):
        b.load_state_dict(a.state_dict())


def test_cmaes_replay_is_checked_against_the_stored_state() -> None:
    a = CMAES(DIM, 6, 0.1, np.random.default_rng(0))
    run(a, quadratic, 4)
    d = a.state_dict()
    d["state"]["returns"] = d["state"]["returns"].copy()
    d["state"]["returns"][2] = d["state"]["returns"][2][::-1]  # other ranks, another path
    with pytest.raises(CheckpointError, match="replaying"):
        CMAES(DIM, 6, 0.1, np.random.default_rng(0)).load_state_dict(d)
    d = a.state_dict()
    d["state"]["returns"] = d["state"]["returns"][:3]
    with pytest.raises(CheckpointError, match="inconsistent"):
        CMAES(DIM, 6, 0.1, np.random.default_rng(0)).load_state_dict(d)


def test_auto_covariance_is_diagonal_from_100_weights() -> None:
    assert CMAES(99, 4, 0.1, np.random.default_rng(0)).covariance == "full"
    assert CMAES(100, 4, 0.1, np.random.default_rng(0)).covariance == "diagonal"


def test_make_episodic_learner_uses_the_basis_and_initial_mean() -> None:
    cfg = LearnerConfig(kind="cmaes", population=6, n_basis_x=3, n_basis_t=4, initial_mean=0.01)
    learner = make_episodic_learner(cfg, np.random.default_rng(0))
    assert learner.n == 12 and learner.population == 6
    np.testing.assert_array_equal(learner.theta, np.full(12, 0.01))
    with pytest.raises(LearnConfigError, match="not an episodic learner"):
        make_episodic_learner(LearnerConfig(), np.random.default_rng(0))
