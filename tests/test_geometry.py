"""Tests of hoapcom.control.zmp: centre of pressure and support-polygon geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hoapcom.errors import ConfigError, HoapcomError
from hoapcom.geometry import (
    DEFAULT_MIN_FORCE,
    SupportRegion,
    box_polygon,
    clamp_to_polygon,
    convex_hull_2d,
    measured_zmp,
    support_polygon_margin,
)

# Rectangle 0.10 m x 0.06 m, x in [-0.04, 0.06], y in [-0.03, 0.03]
RECT = box_polygon([-0.04, -0.03], [0.06, 0.03])


def test_cop_of_four_weighted_corners_matches_hand_computation() -> None:
    pts = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.1, 0.06, 0.0], [0.0, 0.06, 0.001]])
    f = np.array([10.0, 30.0, 40.0, 20.0])
    # by hand: x = (30 + 40) * 0.1 / 100 = 0.07 ; y = (40 + 20) * 0.06 / 100 = 0.036
    p = measured_zmp(pts, f)
    assert p is not None and p.shape == (2,)
    np.testing.assert_allclose(p, [0.07, 0.036], atol=1e-15)


def test_cop_equal_forces_is_centroid_and_out_is_used() -> None:
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(7, 3))
    out = np.zeros(2)
    p = measured_zmp(pts, np.full(7, 5.0), out=out)
    assert p is out
    np.testing.assert_allclose(out, pts[:, :2].mean(axis=0), atol=1e-14)


@pytest.mark.parametrize(
    "forces",
    [np.zeros(3), np.array([1e-9, 0.0, 2e-9]), np.full(3, DEFAULT_MIN_FORCE / 3.0)],
)
def test_zero_or_tiny_force_gives_none(forces: np.ndarray) -> None:
    pts = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]])
    assert measured_zmp(pts, forces) is None


def test_no_contacts_and_zero_threshold_never_divide_by_zero() -> None:
    assert measured_zmp(np.empty((0, 3)), np.empty(0)) is None
    with np.errstate(all="raise"):
        assert measured_zmp(np.ones((2, 3)), np.zeros(2), min_force=0.0) is None
    assert measured_zmp(np.ones((2, 3)), np.array([np.nan, 1.0])) is None
    p = measured_zmp(np.ones((2, 3)), np.array([0.5, 0.5]), min_force=0.0)
    np.testing.assert_allclose(p, [1.0, 1.0])


def test_measured_zmp_rejects_bad_input() -> None:
    with pytest.raises(ConfigError, match="min_force"):
        measured_zmp(np.ones((2, 3)), np.ones(2), min_force=-1.0)
    with pytest.raises(HoapcomError, match="shape"):
        measured_zmp(np.ones((2, 3)), np.ones(3))


@pytest.mark.parametrize(
    ("point", "expected"),
    [
        ((0.01, 0.0), 0.03),  # centre: nearest edges are y = +-0.03
        ((0.05, 0.0), 0.01),  # 1 cm from the front edge x = 0.06
        ((0.0, 0.025), 0.005),
        ((0.06, 0.0), 0.0),  # on the boundary
        ((0.08, 0.0), -0.02),  # 2 cm in front
        ((0.01, -0.05), -0.02),  # 2 cm to the right
        ((0.09, 0.07), -0.05),  # beyond the corner (0.06, 0.03): hypot(0.03, 0.04)
    ],
)
def test_margin_of_rectangle_at_known_points(point: tuple[float, float], expected: float) -> None:
    assert support_polygon_margin(np.array(point), RECT) == pytest.approx(expected, abs=1e-15)


def test_margin_of_triangle_matches_line_distance() -> None:
    tri = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    # the hypotenuse x + y = 1 is at distance (1 - 0.2 - 0.3) / sqrt(2) from (0.2, 0.3)
    assert support_polygon_margin(np.array([0.4, 0.45]), tri) == pytest.approx(
        (1 - 0.85) / math.sqrt(2)
    )
    assert support_polygon_margin(np.array([1.0, 1.0]), tri) == pytest.approx(-1 / math.sqrt(2))


def test_clamp_inside_point_is_unchanged() -> None:
    p, was = clamp_to_polygon(np.array([0.01, 0.0]), RECT, margin=0.005)
    assert not was
    np.testing.assert_array_equal(p, [0.01, 0.0])


@pytest.mark.parametrize(
    ("point", "expected"),
    [
        ((0.1, 0.0), (0.055, 0.0)),  # in front: onto the shrunk front edge
        ((0.0, -0.2), (0.0, -0.025)),  # right
        ((0.058, 0.01), (0.055, 0.01)),  # inside the polygon but inside the margin band
        ((0.2, 0.3), (0.055, 0.025)),  # beyond the corner: the shrunk corner
        ((-1.0, 0.3), (-0.035, 0.025)),
    ],
)
def test_clamp_projects_onto_shrunk_rectangle(
    point: tuple[float, float], expected: tuple[float, float]
) -> None:
    p, was = clamp_to_polygon(np.array(point), RECT, margin=0.005)
    assert was
    np.testing.assert_allclose(p, expected, atol=1e-15)
    assert support_polygon_margin(p, RECT) == pytest.approx(0.005, abs=1e-12)


def test_clamp_is_the_nearest_point_of_a_hexagon() -> None:
    """Independent check: brute-force nearest point among a fine grid of the shrunk region."""
    ang = np.arange(6) * np.pi / 3
    hexa = np.column_stack([0.05 * np.cos(ang), 0.05 * np.sin(ang)])
    region = SupportRegion(hexa, 0.01)
    g = np.linspace(-0.06, 0.06, 481)
    gx, gy = np.meshgrid(g, g)
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    # regular hexagon: the edge normals point at angles 30 + 60 k deg, apothem 0.05 cos 30 deg
    nrm = np.column_stack([np.cos(ang + np.pi / 6), np.sin(ang + np.pi / 6)])
    grid = grid[np.all(grid @ nrm.T <= 0.05 * math.cos(np.pi / 6) - 0.01, axis=1)]
    rng = np.random.default_rng(3)
    for q in rng.uniform(-0.1, 0.1, size=(20, 2)):
        out = np.empty(2)
        was = region.clamp(q, out=out)
        best = grid[np.argmin(np.sum((grid - q) ** 2, axis=1))]
        assert was == (support_polygon_margin(q, hexa) < 0.01)
        # grid spacing 0.25 mm: the exact projection is no farther than the best grid point
        assert np.linalg.norm(out - q) <= np.linalg.norm(best - q) + 1e-12
        assert np.linalg.norm(out - best) < 1e-3
        assert support_polygon_margin(out, hexa) >= 0.01 - 1e-12


def test_clamp_in_place_and_empty_region_fallback() -> None:
    region = SupportRegion(RECT, 0.005)
    q = np.array([1.0, 0.0])
    assert region.clamp(q)
    np.testing.assert_allclose(q, [0.055, 0.0])
    tiny = SupportRegion(RECT, 0.04)  # inradius 0.03 m < margin
    assert tiny.empty
    out = np.empty(2)
    assert tiny.clamp(np.array([0.0, 0.0]), out=out)
    np.testing.assert_allclose(out, [0.01, 0.0])


def test_hull_of_random_points_contains_them_and_is_ccw_convex() -> None:
    rng = np.random.default_rng(42)
    pts = rng.normal(size=(200, 2))
    hull = convex_hull_2d(pts)
    k = hull.shape[0]
    assert 3 <= k < 200
    # every vertex is an input point
    assert all(np.any(np.all(pts == v, axis=1)) for v in hull)
    # strictly convex and counter-clockwise: every turn is a left turn
    e = np.roll(hull, -1, axis=0) - hull
    e_next = np.roll(e, -1, axis=0)
    assert np.all(e[:, 0] * e_next[:, 1] - e[:, 1] * e_next[:, 0] > 0)
    # every input point is inside (or on) the hull
    assert min(support_polygon_margin(p, hull) for p in pts) >= -1e-12
    # and the hull vertices lie on it
    assert max(abs(support_polygon_margin(v, hull)) for v in hull) < 1e-12


def test_hull_of_square_with_interior_collinear_and_duplicate_points() -> None:
    pts = np.array(
        [[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0], [0.5, 0.5], [1, 1], [0, 0.5]], dtype=float
    )
    np.testing.assert_array_equal(convex_hull_2d(pts), [[0, 0], [1, 0], [1, 1], [0, 1]])
    # z is ignored and degenerate sets give K < 3
    np.testing.assert_array_equal(
        convex_hull_2d(np.array([[0, 0, 5.0], [2, 2, 1.0]])), [[0, 0], [2, 2]]
    )
    assert convex_hull_2d(np.array([[1.0, 2.0], [1.0, 2.0]])).shape == (1, 2)


def test_polygon_checks_reject_clockwise_and_nonconvex() -> None:
    with pytest.raises(ConfigError, match="counter-clockwise"):
        support_polygon_margin(np.zeros(2), RECT[::-1])
    dart = np.array([[0.0, 0.0], [1.0, 0.0], [0.2, 0.2], [0.0, 1.0]])
    with pytest.raises(ConfigError, match="convex"):
        SupportRegion(dart, 0.0)
    with pytest.raises(ConfigError, match="margin"):
        SupportRegion(RECT, -0.001)
    with pytest.raises(ConfigError, match="K >= 3"):
        clamp_to_polygon(np.zeros(2), RECT[:2])


def test_polygon_margin_is_support_polygon_margin_bit_for_bit() -> None:
    from hoapcom.geometry import PolygonMargin

    rng = np.random.default_rng(11)
    hexagon = convex_hull_2d(rng.normal(0.0, 0.05, (40, 2)))
    for poly in (RECT, hexagon):
        margin = PolygonMargin(poly)
        # inside, outside beyond an edge and beyond a corner
        for p in rng.uniform(-0.15, 0.15, (500, 2)):
            assert margin(p) == support_polygon_margin(p, poly)
    with pytest.raises(ConfigError, match="counter-clockwise"):
        PolygonMargin(RECT[::-1])
