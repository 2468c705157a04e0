"""CMA-ES with one inequality constraint (cma's augmented Lagrangian): it converges onto the
constraint's boundary with the right multiplier, its checkpoint continues bit for bit, and the
constraint is refused where it does not apply."""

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
    load_checkpoint,
    make_episodic_learner,
    save_checkpoint,
)

DIM = 10
TARGET = np.ones(DIM)  # the unconstrained optimum; the constraint x0 <= 0 cuts it off


def objective(x: np.ndarray) -> float:
    return -float(np.sum((x - TARGET) ** 2))


def constraint(x: np.ndarray) -> float:
    return float(x[0])  # feasible when x0 <= 0: the constrained optimum is x0 = 0, others 1


def run(learner: CMAES, generations: int) -> None:
    for _ in range(generations):
        cand = learner.ask()
        m = np.array(learner.theta)
        learner.tell(
            [objective(c) for c in cand],
            [constraint(c) for c in cand],
            mean=(objective(m), constraint(m)),
        )


def test_converges_onto_the_constraint_boundary() -> None:
    learner = CMAES(DIM, 12, 0.3, np.random.default_rng(0), covariance="diagonal", constrained=True)
    run(learner, 250)
    x = learner.theta
    assert abs(x[0]) < 1e-3, x[0]
    assert np.abs(x[1:] - 1.0).max() < 1e-3
    # the multiplier of x0 <= 0 is d(-f)/dx0 at the optimum: 2 (x0 - 1) = -2, so lambda = 2
    lam, _ = learner.lagrangian
    assert lam == pytest.approx(2.0, rel=0.05)


def test_a_constrained_checkpoint_continues_bit_for_bit(tmp_path) -> None:
    a = CMAES(DIM, 8, 0.3, np.random.default_rng(4), constrained=True)
    run(a, 9)
    save_checkpoint(tmp_path / "c.npz", {"learner": a.state_dict()})
    b = CMAES(DIM, 8, 0.3, np.random.default_rng(77), constrained=True)
    b.load_state_dict(load_checkpoint(tmp_path / "c.npz")["learner"])
    assert b.lagrangian == a.lagrangian
    run(a, 6)
    run(b, 6)
    assert a.theta.tobytes() == b.theta.tobytes()
    assert a.lagrangian == b.lagrangian
    assert np.array_equal(a.ask(), b.ask())


def test_a_tampered_constraint_history_is_refused() -> None:
    a = CMAES(DIM, 8, 0.3, np.random.default_rng(4), constrained=True)
    run(a, 5)
    d = a.state_dict()
    d["state"]["constraints"] = d["state"]["constraints"] + 1.0
    with pytest.raises(CheckpointError, match="replaying"):
        CMAES(DIM, 8, 0.3, np.random.default_rng(0), constrained=True).load_state_dict(d)
    d = a.state_dict()
    del d["state"]["mean_plays"]
    with pytest.raises(CheckpointError, match="constraint history"):
        CMAES(DIM, 8, 0.3, np.random.default_rng(0), constrained=True).load_state_dict(d)


def test_constrained_and_plain_checkpoints_do_not_mix() -> None:
    plain = CMAES(DIM, 8, 0.3, np.random.default_rng(0))
    cons = CMAES(DIM, 8, 0.3, np.random.default_rng(0), constrained=True)
    with pytest.raises(CheckpointError, match="settings"):
        cons.load_state_dict(plain.state_dict())
    with pytest.raises(CheckpointError, match="settings"):
        plain.load_state_dict(cons.state_dict())
    # an unconstrained learner's settings are what they were before the option existed
    assert plain.state_dict()["settings"] == {"covariance": "full"}


def test_tell_needs_the_constraint_exactly_when_constrained() -> None:
    cons = CMAES(DIM, 4, 0.3, np.random.default_rng(0), constrained=True)
    cons.ask()
    with pytest.raises(LearnError, match="constrained learner needs"):
        cons.tell([0.0] * 4)
    with pytest.raises(StateError, match="4 constraints"):
        cons.tell([0.0] * 4, [0.0] * 3, mean=(0.0, 0.0))
    with pytest.raises(StateError, match="mean must be"):
        cons.tell([0.0] * 4, [0.0] * 4, mean=(0.0, math.nan))
    with pytest.raises(DivergenceError):
        cons.tell([0.0] * 4, [0.0, math.nan, 0.0, 0.0], mean=(0.0, 0.0))
    assert cons.asked and cons.generation == 0  # nothing was told
    plain = PGPE(DIM, 4, 0.3, np.random.default_rng(0))
    plain.ask()
    with pytest.raises(LearnError, match="takes no constraint"):
        plain.tell([0.0] * 4, [0.0] * 4, mean=(0.0, 0.0))


def test_the_config_field_builds_a_constrained_cmaes_and_is_refused_elsewhere() -> None:
    cfg = LearnerConfig(kind="cmaes", n_basis_x=2, n_basis_t=5, tilt_constraint_deg=1.8)
    learner = make_episodic_learner(cfg, np.random.default_rng(0))
    assert isinstance(learner, CMAES) and learner.constrained
    assert not make_episodic_learner(
        cfg.replace(tilt_constraint_deg=0.0), np.random.default_rng(0)
    ).constrained
    for kind in ("pgpe", "actor_critic"):
        with pytest.raises(LearnConfigError) as info:
            LearnerConfig(kind=kind, tilt_constraint_deg=1.8)
        assert info.value.field == "tilt_constraint_deg"
    with pytest.raises(LearnConfigError) as info:
        LearnerConfig(kind="cmaes", tilt_constraint_deg=-1.0)
    assert info.value.field == "tilt_constraint_deg"


def test_a_restart_starts_around_the_point_with_scaled_stds_and_replays(tmp_path) -> None:
    a = CMAES(DIM, 8, 0.3, np.random.default_rng(2), covariance="diagonal")
    for _ in range(6):
        cand = a.ask()
        a.tell([objective(c) for c in cand])
    before = np.array(a.search_std)
    point = np.full(DIM, 0.9)
    a.restart(point, 0.1)
    assert a.restarts == [6]
    assert np.array_equal(a.theta, point)
    assert np.allclose(a.search_std, 0.1 * before, rtol=1e-12)
    for _ in range(4):
        cand = a.ask()
        a.tell([objective(c) for c in cand])
    save_checkpoint(tmp_path / "r.npz", {"learner": a.state_dict()})
    b = CMAES(DIM, 8, 0.3, np.random.default_rng(9), covariance="diagonal")
    b.load_state_dict(load_checkpoint(tmp_path / "r.npz")["learner"])
    assert b.restarts == [6]
    assert a.theta.tobytes() == b.theta.tobytes()
    d = a.state_dict()  # before the ask below
    assert np.array_equal(a.ask(), b.ask())
    # a restart recorded past the history is refused
    d["state"]["restart_generations"] = np.array([99])
    with pytest.raises(CheckpointError, match="restarts"):
        CMAES(DIM, 8, 0.3, np.random.default_rng(0), covariance="diagonal").load_state_dict(d)


def test_a_restart_is_refused_mid_generation_and_with_a_bad_step() -> None:
    a = CMAES(DIM, 8, 0.3, np.random.default_rng(2))
    with pytest.raises(LearnConfigError):
        a.restart(np.zeros(DIM), 0.0)
    with pytest.raises(LearnConfigError):
        a.restart(np.zeros(DIM + 1), 0.1)
    a.ask()
    with pytest.raises(LearnError, match="between ask"):
        a.restart(np.zeros(DIM), 0.1)
    for kind in ("pgpe", "actor_critic"):
        with pytest.raises(LearnConfigError) as info:
            LearnerConfig(kind=kind, restart_episodes=16)
        assert info.value.field == "restart_episodes"
    cfg = LearnerConfig(kind="cmaes", population=16, restart_episodes=1000)
    assert cfg.restart_generation == 63
