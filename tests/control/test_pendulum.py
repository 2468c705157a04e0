"""Tests of hoapcom.control.pendulum: the inverted-pendulum PID on a simulated LIP."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import pytest

from hoapcom.control.pendulum import (
    InvertedPendulumPid,
    PendulumPidConfig,
    capture_point,
    closed_loop_poles,
    is_stable,
    stability_margin,
)
from hoapcom.control.zmp import box_polygon, support_polygon_margin
from hoapcom.errors import ConfigError

W2 = 45.0  # s^-2
W = math.sqrt(W2)
DT = 1e-3  # s


def lip_step(x: np.ndarray, v: np.ndarray, p: np.ndarray, dt: float = DT) -> None:
    """Exact step of x_ddot = w^2 (x - p) with p held over dt (both axes, in place)."""
    c, s = math.cosh(W * dt), math.sinh(W * dt)
    y = x - p
    x[:] = p + y * c + v * (s / W)
    v[:] = y * (W * s) + v * c


def simulate(
    cfg: PendulumPidConfig,
    t_end: float,
    v_ref: np.ndarray | Callable[[float], np.ndarray] | None = None,
    polygon: np.ndarray | None = None,
    x0: tuple[float, float] = (0.0, 0.0),
    v0: tuple[float, float] = (0.0, 0.0),
    x_ref: np.ndarray | None = None,
    push: tuple[float, np.ndarray] | None = None,
) -> dict[str, np.ndarray]:
    """LIP with p = p_obj. v_ref: (2,) constant or callable t -> (2,); x_ref: use the outer loop."""
    pid = InvertedPendulumPid(cfg, DT)
    x = np.array(x0, dtype=float)
    v = np.array(v0, dtype=float)
    pid.reset(x, x)
    if v_ref is None:
        v_ref = np.zeros(2)
    n = int(round(t_end / DT))
    out = {k: np.zeros((n, 2)) for k in ("x", "v", "p", "int_e")}
    out["clamped"] = np.zeros(n, dtype=bool)
    for i in range(n):
        t = i * DT
        if push is not None and abs(t - push[0]) < 0.5 * DT:
            v += push[1]
        if x_ref is not None:
            vr = pid.outer_loop(x_ref, x)
        else:
            vr = v_ref(t) if callable(v_ref) else v_ref
        p = pid.step(v, vr, polygon)
        out["p"][i] = p
        out["clamped"][i] = pid.clamped
        out["int_e"][i] = pid.status()["int_e"]
        lip_step(x, v, p)
        out["x"][i] = x
        out["v"][i] = v
    return out


def expm(a: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a Taylor series (test-only, independent)."""
    k = max(0, int(math.ceil(math.log2(max(np.abs(a).sum(axis=1).max(), 1e-300)))) + 1)
    b = a / 2.0**k
    e = np.eye(a.shape[0])
    term = np.eye(a.shape[0])
    for j in range(1, 25):
        term = term @ b / j
        e = e + term
    for _ in range(k):
        e = e @ e
    return e


def continuous_velocity_step(cfg: PendulumPidConfig, v_ref: float, times: np.ndarray) -> np.ndarray:
    """x_dot(t) of the continuous LIP + PID (p = p_obj) from rest, constant v_ref from t = 0.

    State (x, v, p, z = int e, f = filtered e_dot, 1): x' = v, v' = w^2 (x - p),
    p' = K_P (v - v_ref) + K_I z + K_D f, z' = v - v_ref, and f' = (w^2 (x - p) - f) / tau for a
    cutoff 1 / (2 pi tau) (f = e_dot = w^2 (x - p) exactly when the filter is off).
    """
    kp, ki, kd = cfg.k_p, cfg.k_i, cfg.k_d
    a = np.zeros((6, 6))
    a[0, 1] = 1.0
    a[1, [0, 2]] = W2, -W2
    a[2, [1, 3, 5]] = kp, ki, -kp * v_ref
    a[3, [1, 5]] = 1.0, -v_ref
    if cfg.derivative_cutoff_hz > 0.0:
        rate = 2.0 * math.pi * cfg.derivative_cutoff_hz
        a[2, 4] = kd
        a[4, [0, 2, 4]] = rate * W2, -rate * W2, -rate
    else:
        a[2, [0, 2]] += kd * W2, -kd * W2
    s0 = np.array([0, 0, 0, 0, 0, 1.0])
    return np.array([(expm(a * t) @ s0)[1] for t in times])


# --------------------------------------------------------------------------- capture point


@pytest.mark.parametrize("x0, v0", [(0.01, 0.1), (0.03, -0.2), (-0.02, 0.05)])
def test_the_capture_point_is_where_a_held_zmp_stops_the_com(x0: float, v0: float) -> None:
    height = 9.81 / W2  # m, so that w^2 = g / height = W2
    xi = capture_point(x0, v0, height)
    ends = []
    for dp in (0.0, -1e-3, 1e-3):  # the ZMP held at the capture point, 1 mm short, 1 mm past
        x, v, p = np.array([x0, 0.0]), np.array([v0, 0.0]), np.array([xi + dp, 0.0])
        for _ in range(3000):  # 3 s, exact steps of the pendulum
            lip_step(x, v, p)
        ends.append((x[0], v[0]))
    (x_at, v_at), (x_short, _), (x_past, _) = ends
    assert x_at == pytest.approx(xi, abs=1e-6) and abs(v_at) < 1e-4  # comes to rest over it
    assert x_short > xi + 0.1  # a ZMP short of the capture point cannot stop it: runs away
    assert x_past < xi - 0.1  # one past it throws the CoM back


def test_capture_point_needs_a_positive_height() -> None:
    with pytest.raises(ConfigError, match="height"):
        capture_point(0.0, 0.1, 0.0)


# --------------------------------------------------------------------------- stability theory


def test_method_gains_are_stable_with_triple_pole_at_minus_6() -> None:
    c = PendulumPidConfig()
    assert is_stable(c.k_p, c.k_i, c.k_d, c.omega2)
    poles = closed_loop_poles(c.k_p, c.k_i, c.k_d, 45.0)
    np.testing.assert_allclose(poles, -6.0, atol=1e-4)
    assert c.stability_margin() == pytest.approx(6.0, abs=1e-4)
    # stable for any w^2 > K_I / (K_D (K_P - 1)) = 5 s^-2
    assert is_stable(c.k_p, c.k_i, c.k_d, 5.01) and not is_stable(c.k_p, c.k_i, c.k_d, 4.99)


@pytest.mark.parametrize(
    "gains",
    [
        dict(k_p=3.4, k_i=4.8, k_d=0.0),
        dict(k_p=0.8, k_i=4.8, k_d=0.4),
        dict(k_p=1.0, k_i=4.8, k_d=0.4),
        dict(k_p=3.4, k_i=0.0, k_d=0.4),
        dict(k_p=3.4, k_i=50.0, k_d=0.4),  # w^2 K_D (K_P - 1) = 43.2 < K_I
    ],
)
def test_gains_outside_the_region_are_unstable(gains: dict[str, float]) -> None:
    assert not is_stable(omega2=W2, **gains)


def test_routh_hurwitz_agrees_with_polynomial_roots() -> None:
    rng = np.random.default_rng(7)
    agree = 0
    for _ in range(400):
        k_p, k_i, k_d = rng.uniform(0.0, 5.0), rng.uniform(0.0, 30.0), rng.uniform(0.0, 0.6)
        w2 = rng.uniform(5.0, 80.0)
        roots = np.roots([1.0, w2 * k_d, w2 * (k_p - 1.0), w2 * k_i])
        by_roots = bool(np.all(roots.real < -1e-9))
        if abs(np.max(roots.real)) < 1e-6:
            continue  # on the boundary: numerically undecidable
        assert is_stable(k_p, k_i, k_d, w2) == by_roots
        assert (stability_margin(k_p, k_i, k_d, w2) > 0) == by_roots
        agree += 1
    assert agree > 350


# --------------------------------------------------------------------------- closed loop, LIP


def test_velocity_step_is_tracked_with_zero_steady_state_error() -> None:
    cfg = PendulumPidConfig()
    v_ref = np.array([0.02, -0.01])
    wide = box_polygon([-1.0, -1.0], [1.0, 1.0])
    r = simulate(cfg, 3.0, v_ref, wide)
    assert not r["clamped"].any()
    np.testing.assert_allclose(r["v"][-1], v_ref, atol=2e-6)
    # the ZMP runs under the CoM at constant velocity: p -> x (LIP equilibrium)
    np.testing.assert_allclose(r["p"][-1], r["x"][-1], atol=1e-4)


@pytest.mark.parametrize("cutoff", [0.0, 40.0])
def test_velocity_step_response_matches_continuous_closed_loop(cutoff: float) -> None:
    cfg = PendulumPidConfig(derivative_cutoff_hz=cutoff)
    r = simulate(cfg, 2.0, np.array([0.02, 0.0]))
    idx = np.arange(49, 2000, 50)
    ref = continuous_velocity_step(cfg, 0.02, (idx + 1) * DT)
    # discretisation (1 ms, one tick of measurement delay) costs well under 1 % of v_ref
    assert np.max(np.abs(r["v"][idx, 0] - ref)) < 0.01 * 0.02
    assert np.max(ref) > 0.02  # sanity of the reference itself


def test_objective_zmp_first_moves_backward_when_accelerating_forward() -> None:
    r = simulate(PendulumPidConfig(), 2.0, np.array([0.02, 0.0]))
    px = r["p"][:, 0]
    i_min = int(np.argmin(px))
    assert px[i_min] < -2e-3  # about 2.6 mm behind the start
    assert i_min * DT < 0.2
    assert px[-1] > 0.02  # later well in front, under the moving CoM
    assert np.all(r["v"][:, 0] >= -1e-12)  # the CoM never moves backward


def test_objective_zmp_stays_inside_shrunk_polygon_when_clamped() -> None:
    cfg = PendulumPidConfig()
    poly = box_polygon([-0.008, -0.05], [0.05, 0.05])
    # a short forward velocity pulse: the backward ZMP swing (~6.6 mm) hits the rear bound
    r = simulate(cfg, 4.0, lambda t: np.array([0.05 if t < 0.3 else 0.0, 0.0]), poly)
    assert r["clamped"].sum() > 50
    margins = np.array([support_polygon_margin(p, poly) for p in r["p"][::10]])
    assert margins.min() >= cfg.zmp_margin - 1e-12
    assert r["p"][:, 0].min() == pytest.approx(-0.008 + cfg.zmp_margin, abs=1e-12)
    # it recovers and stops
    assert abs(r["v"][-1, 0]) < 1e-6 and not r["clamped"][-500:].any()


@pytest.mark.parametrize(
    "gains",
    [dict(k_d=0.0), dict(k_p=0.8), dict(k_i=80.0)],
)
def test_gains_outside_the_region_diverge_at_the_predicted_rate(gains: dict[str, float]) -> None:
    cfg = PendulumPidConfig(check_stability=False, integral_limit=math.inf, **gains)
    sigma = -cfg.stability_margin()  # growth rate of the unstable mode, 1/s
    assert sigma > 0
    t_end = 8.0
    r = simulate(cfg, t_end, v0=(1e-3, 0.0))
    a = np.abs(r["x"][:, 0])
    n = a.size
    # envelope over 1 s windows (the unstable pair oscillates at ~10 rad/s): e^sigma per second
    w1 = a[n - 3000 : n - 2000].max()
    w2 = a[n - 1000 :].max()
    assert math.log(w2 / w1) / 2.0 == pytest.approx(sigma, rel=0.1)
    assert a.max() > 30 * 1e-3 / W  # grew far beyond the initial perturbation scale


def test_stable_gains_damp_the_same_perturbation() -> None:
    r = simulate(PendulumPidConfig(), 4.0, v0=(1e-3, -1e-3))
    assert np.max(np.abs(r["v"][-1])) < 1e-9
    # the integral of e is the position error: the CoM returns to where it started (up to the
    # rectangle rule's v0 dt / 2 = 5e-7 m on the first tick)
    assert np.max(np.abs(r["x"][-1])) < 1e-6


def test_outer_loop_law() -> None:
    pid = InvertedPendulumPid(PendulumPidConfig(k_c=3.0), DT)
    v = pid.outer_loop(np.array([0.1, -0.2]), np.array([0.05, 0.0]))
    np.testing.assert_allclose(v, [0.15, -0.6])
    out = np.empty(2)
    assert pid.outer_loop(np.zeros(2), np.ones(2), out=out) is out
    np.testing.assert_allclose(out, [-3.0, -3.0])


# With the derivative on the measurement, K_C = 4 leaves an oscillatory pair (-1.30 +- 7.0j)
# almost as slow as the real pole (-1.195): a single decay rate does not describe the error there.
@pytest.mark.parametrize(
    ("k_c", "on_measurement"),
    [(1.0, False), (2.0, False), (4.0, False), (1.0, True), (2.0, True)],
)
def test_outer_loop_moves_to_and_holds_a_position_after_a_push(
    k_c: float, on_measurement: bool
) -> None:
    cfg = PendulumPidConfig(k_c=k_c, derivative_on_measurement=on_measurement)
    # the outer-loop closed loop: (s^3 + w^2 K_D s^2 + w^2 (K_P-1) s + w^2 K_I) s
    #   + w^2 K_C (K_D s^2 + K_P s + K_I) = 0, derived by hand with v_ref = K_C (x_ref - x);
    #   with the derivative on the measurement the K_D K_C s^2 term is absent
    kd_kc = 0.0 if on_measurement else cfg.k_d * k_c
    quartic = np.roots(
        [
            1.0,
            W2 * cfg.k_d,
            W2 * (cfg.k_p - 1.0 + kd_kc),
            W2 * (cfg.k_i + cfg.k_p * k_c),
            W2 * cfg.k_i * k_c,
        ]
    )
    assert np.all(quartic.real < 0)
    slowest = -np.max(quartic.real)  # 1/s; a real pole, 0.76 .. 1.43 over K_C = 1 .. 4
    x_ref = np.array([0.01, -0.005])
    r = simulate(cfg, 12.0, x_ref=x_ref, push=(6.0, np.array([0.03, 0.03])))
    err = np.abs(r["x"] - x_ref)
    # the CoM moves to the new reference at the rate of the slowest closed-loop pole ...
    rate = np.log(err[2999] / err[4999]) / 2.0
    np.testing.assert_allclose(rate, slowest, rtol=0.02)
    assert np.all(err[5999] < 1e-4)
    # ... a push of 3 cm/s displaces it by about 1 mm ...
    excursion = np.max(err[6000:], axis=0)
    assert np.all(excursion > 5e-4)
    # ... and it comes back to x_ref (e^(-0.76 * 6) = 1 % is the slowest case's bound)
    assert np.all(err[-1] < 0.01 * excursion)


def test_without_outer_loop_the_com_does_not_go_to_the_reference() -> None:
    r = simulate(PendulumPidConfig(), 4.0, v_ref=np.zeros(2))
    assert np.max(np.abs(r["x"])) == 0.0


# --------------------------------------------------------------------------- state, anti-windup


def test_anti_windup_freezes_integral_only_in_the_outward_direction() -> None:
    # no D term: a change of the error then moves p_obj smoothly (no derivative kick)
    cfg = PendulumPidConfig(k_d=0.0, check_stability=False)
    pid = InvertedPendulumPid(cfg, DT)
    pid.reset(np.zeros(2), np.zeros(2))
    poly = box_polygon([-0.02, -0.5], [0.02, 0.5])
    vel = np.array([0.1, 0.02])  # constant error e = (0.1, 0.02) m/s
    int_x_at_clamp = None
    for i in range(1000):
        pid.step(vel, np.zeros(2), poly)
        st = pid.status()
        if st["clamped"] and int_x_at_clamp is None:
            int_x_at_clamp = st["int_e"][0]
            n_clamp = i
    st = pid.status()
    assert int_x_at_clamp is not None and n_clamp < 200
    assert st["clamped"]
    assert st["p_obj"][0] == pytest.approx(0.02 - cfg.zmp_margin, abs=1e-15)
    # x integral frozen since the clamp; y (tangential, free) integrated all along
    assert st["int_e"][0] == pytest.approx(int_x_at_clamp, abs=1e-15)
    assert st["int_e"][1] == pytest.approx(0.02 * 1000 * DT, rel=1e-9)
    # an error pulling back inside integrates again at once
    pid.step(np.array([-0.1, 0.02]), np.zeros(2), poly)
    assert pid.status()["int_e"][0] == pytest.approx(int_x_at_clamp - 0.1 * DT, abs=1e-15)


def test_integral_limit_bounds_the_integral() -> None:
    pid = InvertedPendulumPid(PendulumPidConfig(integral_limit=0.01), DT)
    pid.reset(np.zeros(2), np.zeros(2))
    for _ in range(2000):
        pid.step(np.array([0.05, -0.05]), np.zeros(2))
    np.testing.assert_allclose(pid.status()["int_e"], [0.01, -0.01])


def test_first_step_values_and_status() -> None:
    cfg = PendulumPidConfig()
    pid = InvertedPendulumPid(cfg, DT)
    pid.reset(np.array([0.01, 0.02]), np.array([0.003, -0.004]))
    p = pid.step(np.array([0.0, 0.0]), np.array([0.02, 0.0]))
    # no derivative kick on the first tick: p = p0 + (K_P e + K_I e dt) dt
    e = -0.02
    np.testing.assert_allclose(p, [0.003 + (cfg.k_p * e + cfg.k_i * e * DT) * DT, -0.004])
    with pytest.raises(ValueError):
        p[0] = 1.0  # read-only view
    st = pid.status()
    assert set(st) == set(InvertedPendulumPid.STATUS_UNITS)
    np.testing.assert_allclose(st["e"], [e, 0.0])
    np.testing.assert_allclose(st["hold_reference"], [0.01, 0.02])
    assert st["clamped"] is False
    # second tick: the filtered derivative of a constant error stays zero
    pid.step(np.array([0.0, 0.0]), np.array([0.02, 0.0]))
    np.testing.assert_array_equal(pid.status()["e_dot"], [0.0, 0.0])
    assert "m/s^2" in pid.dump_status() and "k_p=3.4" in repr(pid)


def test_derivative_filter_is_first_order_low_pass() -> None:
    fc = 40.0
    pid = InvertedPendulumPid(PendulumPidConfig(derivative_cutoff_hz=fc), DT)
    pid.reset(np.zeros(2), np.zeros(2))
    pid.step(np.zeros(2), np.zeros(2))
    # a ramp in e of slope 1 m/s^2: e_dot -> 1 with time constant 1/(2 pi fc)
    for i in range(1, 11):
        pid.step(np.array([i * DT, 0.0]), np.zeros(2))
    expected = 1.0 - math.exp(-2 * math.pi * fc * 10 * DT)
    assert pid.status()["e_dot"][0] == pytest.approx(expected, rel=1e-9)


# --------------------------------------------------------------------------- configuration


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("k_p", -1.0),
        ("k_p", math.nan),
        ("k_i", -0.1),
        ("k_d", -0.4),
        ("k_d", math.inf),
        ("k_c", -2.0),
        ("omega2", 0.0),
        ("omega2", math.nan),
        ("zmp_margin", -0.001),
        ("zmp_margin", 0.2),
        ("integral_limit", 0.0),
        ("integral_limit", math.nan),
        ("derivative_cutoff_hz", -1.0),
    ],
)
def test_bad_config_field_raises_config_error_naming_it(field: str, value: float) -> None:
    kwargs = {field: value, "check_stability": False}
    with pytest.raises(ConfigError, match=field) as info:
        PendulumPidConfig(**kwargs)
    assert repr(value) in str(info.value)
    assert "allowed" in str(info.value)


def test_unstable_gains_are_rejected_unless_asked_for() -> None:
    with pytest.raises(ConfigError, match="k_d"):
        PendulumPidConfig(k_d=0.0)
    with pytest.raises(ConfigError, match="omega2"):
        PendulumPidConfig(k_p=0.9)
    assert PendulumPidConfig(k_d=0.0, check_stability=False).k_d == 0.0


def test_config_is_frozen_and_dt_is_validated() -> None:
    cfg = PendulumPidConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.k_p = 1.0  # type: ignore[misc]
    for dt in (0.0, -1e-3, math.nan):
        with pytest.raises(ConfigError, match="dt"):
            InvertedPendulumPid(cfg, dt)
