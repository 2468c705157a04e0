"""hoapcom.sim.uncertainty: the ranges, the draws and the sweeps against closed forms, and the
refusals of bad ranges."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hoapcom.sim.config import WorldConfig
from hoapcom.sim.errors import SimConfigError
from hoapcom.sim.uncertainty import (
    PARAMETERS,
    UncertaintyConfig,
    apply_point,
    draw_worlds,
    held_out_generator,
    sweep_points,
)

from hoapcom.app.config import RunConfigError
from hoapcom.app.sources import load_run_config

WORLD = WorldConfig()
RANGES = UncertaintyConfig()


def test_a_draw_is_reproducible_from_its_seed_and_the_test_stream_is_its_own() -> None:
    a = draw_worlds(WORLD, RANGES, 20, held_out_generator())
    b = draw_worlds(WORLD, RANGES, 20, held_out_generator())
    assert [d.point for d in a] == [d.point for d in b] and [d.world for d in a] == [
        d.world for d in b
    ]
    other = draw_worlds(WORLD, RANGES, 20, np.random.default_rng(2007))  # a training-style seed
    assert [d.point for d in a] != [d.point for d in other]


def test_every_draw_lies_in_its_ranges_and_factors_are_log_uniform() -> None:
    draws = draw_worlds(WORLD, RANGES, 2000, held_out_generator(1))
    for name in PARAMETERS:
        lo, hi = RANGES.bounds(name)
        v = np.array([d.point[name] for d in draws])
        assert v.min() >= lo and v.max() <= hi, name
    # log-uniform on [0.5, 2]: half of the draws below 1, a quarter below 1/sqrt(2)
    f = np.array([d.point["floor_stiffness"] for d in draws])
    assert np.mean(f < 1.0) == pytest.approx(0.5, abs=0.04)
    assert np.mean(f < 2**-0.5) == pytest.approx(0.25, abs=0.04)
    gap = np.array([d.point["ball_gap"] for d in draws])  # uniform on [0, 1.5 mm]
    assert np.mean(gap < 0.00075) == pytest.approx(0.5, abs=0.04)


def test_corner_draws_sit_on_the_edges_each_with_probability_one_half() -> None:
    draws = draw_worlds(WORLD, RANGES, 400, np.random.default_rng(3), corners=True)
    for name in PARAMETERS:
        lo, hi = RANGES.bounds(name)
        v = np.array([d.point[name] for d in draws])
        assert set(v.tolist()) == {lo, hi}, name
        assert np.mean(v == hi) == pytest.approx(0.5, abs=0.08), name
    again = draw_worlds(WORLD, RANGES, 400, np.random.default_rng(3), corners=True)
    assert [d.world for d in draws] == [d.world for d in again]
    # a fixed parameter stays fixed
    fixed = RANGES.replace(ball_gap=(0.001, 0.001))
    (d,) = draw_worlds(WORLD, fixed, 1, np.random.default_rng(0), corners=True)
    assert d.point["ball_gap"] == 0.001


def test_a_point_sets_the_world_and_the_floor_keeps_its_damping_ratio() -> None:
    point = {
        "servo_stiffness": 0.8,
        "servo_damping_ratio": 1.1,
        "floor_stiffness": 2.0,
        "floor_damping_ratio": 0.9,
        "floor_friction": 0.6,
        "ball_mass": 1.2,
        "ball_stiffness": 0.7,
        "ball_gap": 0.001,
    }
    w = apply_point(WORLD, point)
    assert w.pd_kp == pytest.approx(240.0) and w.pd_damping_ratio == pytest.approx(0.77)
    assert w.floor_stiffness == pytest.approx(6.0e4) and w.floor_friction == 0.6
    assert w.ball_mass == pytest.approx(0.12) and w.ball_stiffness == pytest.approx(7.0e3)
    assert w.ball_gap == 0.001
    # zeta = c / (2 sqrt(k m)) of a spring-damper contact: scaled by the ratio factor alone
    zeta = lambda world: world.floor_damping / (2 * math.sqrt(world.floor_stiffness))  # noqa: E731
    assert zeta(w) == pytest.approx(0.9 * zeta(WORLD), rel=1e-12)
    assert apply_point(WORLD, {}) == WORLD
    assert apply_point(WORLD, RANGES.nominal(WORLD)) == WORLD


def test_a_draw_as_overrides_reads_back_to_the_same_world() -> None:
    for d in draw_worlds(WORLD, RANGES, 5, held_out_generator()):
        assert load_run_config(None, d.overrides()).world == d.world


def test_a_sweep_goes_from_the_nominal_to_each_edge() -> None:
    pts = sweep_points(WORLD, RANGES, "floor_stiffness", 4)
    low = [v for s, v, _ in pts if s == "low"]
    high = [v for s, v, _ in pts if s == "high"]
    assert (
        low == pytest.approx([0.5**0.25, 0.5**0.5, 0.5**0.75, 0.5])
        and low[-1] == 0.5
        and high[-1] == 2.0
    )
    assert high == pytest.approx([2**0.25, 2**0.5, 2**0.75, 2.0])
    gap = sweep_points(WORLD, RANGES, "ball_gap", 2)  # a value: linear from the world's 0.5 mm
    assert [s for s, _, _ in gap] == ["low", "low", "high", "high"]
    assert [v for _, v, _ in gap] == pytest.approx([0.00025, 0.0, 0.001, 0.0015])
    for _, v, d in gap:
        assert d.world.ball_gap == v and d.world.pd_kp == WORLD.pd_kp
    fixed = UncertaintyConfig(ball_mass=(1.0, 1.0))
    assert sweep_points(WORLD, fixed, "ball_mass", 3) == []


@pytest.mark.parametrize(
    "field, value, allowed",
    [
        ("floor_friction", (0.0, 1.0), "> 0"),
        ("floor_stiffness", (-1.0, 2.0), "> 0"),
        ("servo_stiffness", (1.2, 0.8), "low <= high"),
        ("ball_mass", (0.9,), "low <= high"),
        ("ball_gap", (0.0, 0.1), "<= 0.05"),
    ],
)
def test_a_bad_range_is_refused_naming_the_field(field, value, allowed) -> None:
    with pytest.raises(SimConfigError, match=allowed) as exc:
        UncertaintyConfig(**{field: value})
    assert field in str(exc.value)
    with pytest.raises(RunConfigError, match=f"uncertainty.*{field}"):
        load_run_config(None, [f"uncertainty.{field}={list(value)}"])


def test_unknown_parameters_and_bad_counts_are_refused_with_the_known_ones() -> None:
    with pytest.raises(RunConfigError, match="servo_stiffness"):
        load_run_config(None, ["uncertainty.servo_gain=[0.9, 1.1]"])
    with pytest.raises(SimConfigError, match="floor_friction"):
        RANGES.bounds("friction")
    with pytest.raises(SimConfigError, match="known ones"):
        apply_point(WORLD, {"gravity": 1.0})
    with pytest.raises(SimConfigError, match=">= 1"):
        draw_worlds(WORLD, RANGES, 0, held_out_generator())
    with pytest.raises(SimConfigError, match="at least 1"):
        sweep_points(WORLD, RANGES, "ball_mass", 0)
