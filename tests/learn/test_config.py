"""LearnerConfig: defaults, validation (every field), dict round trip."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hoapcom.learn import LearnConfigError, LearnerConfig


def test_defaults_are_the_documented_values() -> None:
    c = LearnerConfig()
    assert (c.n_basis_x, c.n_basis_t) == (10, 10)
    assert (c.x_low, c.x_high, c.t_low, c.t_high) == (-1.0, 0.0, 0.5, 4.0)
    assert (c.width_scale, c.normalized, c.sigma, c.beta) == (1.0, True, 0.02, 0.95)
    assert (c.alpha_v, c.eta, c.use_critic) == (0.2, 0.05, True)
    assert (c.action_low, c.action_high, c.initial_mean) == (-0.3, 0.3, 0.0)
    assert c.alpha_theta == pytest.approx(0.05 * 0.02**2, rel=1e-15)


BAD_VALUES = [
    ("n_basis_x", 1),
    ("n_basis_x", 0),
    ("n_basis_x", 2.5),
    ("n_basis_x", True),
    ("n_basis_t", -3),
    ("x_low", 0.0),  # not < x_high
    ("x_low", math.nan),
    ("x_high", math.inf),
    ("t_low", 4.0),
    ("t_high", math.nan),
    ("width_scale", 0.0),
    ("width_scale", -1.0),
    ("normalized", 1),
    ("sigma", 0.0),
    ("sigma", -0.02),
    ("sigma", math.inf),
    ("action_low", 0.3),
    ("action_high", "0.3"),
    ("initial_mean", 0.5),  # outside [action_low, action_high]
    ("initial_mean", math.nan),
    ("beta", 1.0),
    ("beta", -0.1),
    ("beta", math.nan),
    ("alpha_v", 0.0),
    ("alpha_v", -0.2),
    ("eta", -0.05),
    ("eta", math.inf),
    ("use_critic", "yes"),
]


@pytest.mark.parametrize(("field", "value"), BAD_VALUES)
def test_every_invalid_field_names_field_value_and_range(field: str, value: object) -> None:
    with pytest.raises(LearnConfigError) as err:
        LearnerConfig(**{field: value})
    msg = str(err.value)
    # x_high/t_high/action_high errors are reported on the *_low partner when the pair is out of
    # order; a non-finite or wrongly typed value is reported on the field itself.
    expected = err.value.field
    assert expected is not None and expected in msg
    if field.endswith("_high") and isinstance(value, float) and math.isfinite(value):
        assert expected == field.replace("_high", "_low")
    else:
        assert expected == field
    assert "allowed" in msg
    assert isinstance(err.value, ValueError)


def test_eta_zero_freezes_the_actor_only_with_a_critic() -> None:
    """eta = 0 is policy evaluation (the critic learns); without a critic it learns nothing."""
    assert LearnerConfig(eta=0.0).alpha_theta == 0.0
    with pytest.raises(LearnConfigError, match="eta") as err:
        LearnerConfig(eta=0.0, use_critic=False)
    assert "learns nothing" in str(err.value) and err.value.field == "eta"


def test_eta_overflowing_alpha_theta_is_refused() -> None:
    with pytest.raises(LearnConfigError, match="eta"):
        LearnerConfig(eta=1e308, sigma=1e10)


def test_numbers_are_coerced_and_config_is_frozen() -> None:
    c = LearnerConfig(n_basis_x=np.int64(4), x_high=0, sigma=np.float32(0.5))
    assert type(c.n_basis_x) is int and c.n_basis_x == 4
    assert type(c.x_high) is float and type(c.sigma) is float
    with pytest.raises(AttributeError):
        c.sigma = 1.0  # type: ignore[misc]


def test_dict_round_trip_and_unknown_key() -> None:
    c = LearnerConfig(sigma=0.05, use_critic=False, n_basis_t=7)
    assert LearnerConfig.from_dict(c.to_dict()) == c
    assert LearnerConfig.from_dict({}) == LearnerConfig()
    with pytest.raises(LearnConfigError) as err:
        LearnerConfig.from_dict({"sigma": 0.1, "alpha_theta": 1e-4})
    msg = str(err.value)
    assert "alpha_theta" in msg and "valid fields" in msg and "eta" in msg
    assert err.value.field == "alpha_theta"


def test_replace_revalidates() -> None:
    c = LearnerConfig()
    assert c.replace(beta=0.5).beta == 0.5
    with pytest.raises(LearnConfigError, match="beta"):
        c.replace(beta=1.5)
