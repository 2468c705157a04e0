"""GaussianBasis (partition of unity, layout, batch) and AffineStateScaler."""

from __future__ import annotations

import numpy as np
import pytest
from hoapcom.learn import (
    AffineStateScaler,
    GaussianBasis,
    LearnConfigError,
    LearnerConfig,
    StateError,
)


@pytest.fixture
def basis() -> GaussianBasis:
    return GaussianBasis.from_config(LearnerConfig())


def _random_states(rng: np.random.Generator, n: int, margin: float) -> np.ndarray:
    """States uniform in the box grown by margin x its size on each side: (n, 2)."""
    lo, hi = np.array([-1.0, 0.5]), np.array([0.0, 4.0])
    size = hi - lo
    return rng.uniform(lo - margin * size, hi + margin * size, size=(n, 2))


@pytest.mark.parametrize("margin", [0.0, 0.5, 50.0])
def test_partition_of_unity_inside_and_outside_the_box(basis: GaussianBasis, margin: float) -> None:
    rng = np.random.default_rng(3)
    X = _random_states(rng, 300, margin)
    for x in X:
        phi = basis(x)
        assert phi.shape == (100,)
        assert np.all(phi >= 0.0)
        assert phi.sum() == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(basis.batch(X).sum(axis=1), 1.0, atol=1e-12)


def test_far_outside_the_box_tends_to_the_nearest_corner(basis: GaussianBasis) -> None:
    phi = basis(np.array([1e6, -1e6]))  # far right in s_x, far before t_low
    assert np.isfinite(phi).all()
    assert phi.reshape(basis.shape)[-1, 0] == pytest.approx(1.0)


def test_unnormalised_is_the_plain_gaussian_and_peaks_at_centres() -> None:
    b = GaussianBasis(n_x=4, n_t=3, x_range=(-1.0, 0.0), t_range=(0.5, 4.0), normalized=False)
    centres = b.centres
    assert centres.shape == (12, 2)
    wx, wt = b.widths
    assert wx == pytest.approx(1.0 / 3.0) and wt == pytest.approx(3.5 / 2.0)
    x = np.array([-0.4, 1.1])
    expected = np.exp(
        -0.5 * ((x[0] - centres[:, 0]) / wx) ** 2 - 0.5 * ((x[1] - centres[:, 1]) / wt) ** 2
    )
    np.testing.assert_allclose(b(x), expected, rtol=1e-13)
    for i, c in enumerate(centres):
        assert b(c)[i] == pytest.approx(1.0)
        assert int(np.argmax(b(c))) == i


def test_layout_is_sx_major(basis: GaussianBasis) -> None:
    """Index i = i_x * n_t + i_t: moving along t changes the fast index."""
    c = basis.centres
    np.testing.assert_allclose(c[:10, 0], -1.0)  # first row: s_x = x_low
    np.testing.assert_allclose(c[:10, 1], np.linspace(0.5, 4.0, 10))
    np.testing.assert_allclose(c[::10, 0], np.linspace(-1.0, 0.0, 10))


def test_width_scale_changes_the_width_only() -> None:
    b1 = GaussianBasis(n_x=5, n_t=5, width_scale=1.0)
    b2 = GaussianBasis(n_x=5, n_t=5, width_scale=0.5)
    np.testing.assert_allclose(b2.widths, 0.5 * b1.widths)
    np.testing.assert_allclose(b1.centres, b2.centres)
    x = b1.centres[12]  # the middle centre: the narrower basis is more peaked there
    assert b2(x)[12] > b1(x)[12]


def test_batch_equals_single_calls(basis: GaussianBasis) -> None:
    X = _random_states(np.random.default_rng(4), 50, 0.3)
    Phi = basis.batch(X)
    assert Phi.shape == (50, 100)
    for x, row in zip(X, Phi, strict=True):
        np.testing.assert_allclose(row, basis(x), rtol=1e-12, atol=1e-300)


def test_returned_phi_is_not_aliased_unless_out_is_given(basis: GaussianBasis) -> None:
    a = basis(np.array([-0.2, 1.0]))
    a_copy = a.copy()
    b = basis(np.array([-0.8, 3.0]))
    np.testing.assert_array_equal(a, a_copy)  # a second call did not overwrite the first
    out = np.empty(100)
    res = basis(np.array([-0.8, 3.0]), out=out)
    assert res is out
    np.testing.assert_array_equal(out, b)
    with pytest.raises(StateError):
        basis(np.array([-0.8, 3.0]), out=np.empty(99))


@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros((1, 2)), np.array([np.nan, 1.0])])
def test_bad_states_are_refused(basis: GaussianBasis, bad: np.ndarray) -> None:
    with pytest.raises(StateError):
        basis(bad)


def test_bad_basis_arguments_name_the_field() -> None:
    with pytest.raises(LearnConfigError, match="n_basis_x"):
        GaussianBasis(n_x=1)
    with pytest.raises(LearnConfigError, match="x_low"):
        GaussianBasis(x_range=(0.0, -1.0))


def test_affine_scaler_maps_range_onto_box_and_back() -> None:
    sc = AffineStateScaler(x_range_m=(-0.04, 0.06))
    assert sc.to_box(-0.04) == pytest.approx(-1.0)
    assert sc.to_box(0.06) == pytest.approx(0.0)
    assert sc.to_box(0.01) == pytest.approx(-0.5)
    assert sc.to_box(0.16) == pytest.approx(1.0)  # no clipping outside the range
    for x in (-0.1, 0.0, 0.023):
        assert sc.to_metres(sc.to_box(x)) == pytest.approx(x, abs=1e-15)
    np.testing.assert_allclose(sc.state(0.01, 2.0), [-0.5, 2.0])
    with pytest.raises(LearnConfigError, match="x_range_m"):
        AffineStateScaler(x_range_m=(0.1, 0.1))
    with pytest.raises(LearnConfigError, match="box"):
        AffineStateScaler(x_range_m=(0.0, 0.1), box=(0.0, np.nan))


# --- the compact time support (learner.t_support) -------------------------------------------
def _compact(c: float = 2.0) -> GaussianBasis:
    return GaussianBasis(n_x=5, n_t=12, t_range=(2.0, 4.0), normalized=False, t_support=c)


def test_compact_support_is_the_cut_and_shifted_gaussian() -> None:
    b, plain = _compact(2.0), GaussianBasis(n_x=5, n_t=12, t_range=(2.0, 4.0), normalized=False)
    wx, wt = b.widths
    assert wt == pytest.approx(2.0 / 11.0)
    cut = np.exp(-0.5 * 2.0**2)
    rng = np.random.default_rng(5)
    for x in np.column_stack([rng.uniform(-1.5, 0.5, 400), rng.uniform(1.0, 5.0, 400)]):
        z = (x[1] - b.centres[:, 1]) / wt
        h = np.where(np.abs(z) < 2.0, np.exp(-0.5 * z**2) - cut, 0.0)
        g = np.exp(-0.5 * ((x[0] - b.centres[:, 0]) / wx) ** 2)
        np.testing.assert_allclose(b(x), g * h, rtol=1e-12, atol=1e-15)
        # inside its support each feature is the plain one minus the constant tail
        inside = np.abs(z) < 2.0
        np.testing.assert_allclose(b(x)[inside], plain(x)[inside] - g[inside] * cut, atol=1e-15)


def test_compact_support_vanishes_exactly_outside_and_is_continuous_at_the_cut() -> None:
    b = _compact(2.0)
    wt = b.widths[1]
    assert b.support_start == pytest.approx(2.0 - 2.0 * wt)
    assert b.support_end == pytest.approx(4.0 + 2.0 * wt)
    for t in (0.5, 1.0, b.support_start - 1e-9, b.support_end + 1e-9, 6.0):
        phi = b(np.array([-0.5, t]))
        assert not phi.any(), t  # exactly 0.0, every feature
    # the first feature just inside its support is about (distance) * its slope: continuous
    eps = 1e-6
    phi = b(np.array([-0.5, b.support_start + eps])).reshape(b.shape)
    assert 0.0 < phi[:, 0].max() < 1e-5
    # the support widths count from every centre
    assert b.support_start == pytest.approx(b.centres[0, 1] - 2.0 * wt)


def test_compact_support_batch_equals_one_at_a_time() -> None:
    b = _compact(3.0)
    X = np.column_stack(
        [np.linspace(-1.2, 0.2, 301), np.linspace(1.0, 4.9, 301)]
    )  # across both cuts
    B = b.batch(X)
    for i, x in enumerate(X):
        np.testing.assert_allclose(B[i], b(x), rtol=1e-13, atol=1e-16)
    assert (B[X[:, 1] < b.support_start] == 0.0).all()


def test_without_a_support_the_basis_never_vanishes() -> None:
    b = GaussianBasis(n_x=5, n_t=12, t_range=(2.0, 4.0), normalized=False)
    assert b.support_start == -np.inf and b.support_end == np.inf
    assert b(np.array([-0.5, 0.5])).max() > 0.0


@pytest.mark.parametrize(
    ("kw", "field"),
    [({"t_support": 0.5, "normalized": False}, "t_support"), ({"t_support": 2.0}, "t_support")],
)
def test_bad_support_settings_are_refused_with_the_field(kw: dict, field: str) -> None:
    with pytest.raises(LearnConfigError, match=field):
        LearnerConfig(**kw)
    with pytest.raises(LearnConfigError, match=field):
        GaussianBasis(**kw)
