"""Tests of hoapcom.control.compensation: the ZMP-compensation recursion and the full chain."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hoapcom.control.compensation import ZmpCompensationConfig, ZmpCompensator
from hoapcom.control.pendulum import InvertedPendulumPid, PendulumPidConfig
from hoapcom.control.zmp import box_polygon
from hoapcom.errors import ConfigError

M = 7.16  # kg, HOAP-2
G = 9.81  # m/s^2
W2 = 45.0  # s^-2
H = G / W2  # m, CoM height that gives w^2 = 45 s^-2 (0.218 m)
FZ = M * G  # N, standing still
DT = 1e-3  # s


def run_open_loop(u: np.ndarray, n: int, dt: float = DT) -> np.ndarray:
    """dr[1..n] of the recursion for a constant input u = p_nom - p_obj (p_nom = 0)."""
    comp = ZmpCompensator(ZmpCompensationConfig(), dt, M)
    comp.reset()
    out = np.zeros((n, 2))
    for i in range(n):
        comp.step(np.zeros(2), -u, FZ, H)
        out[i] = comp.offset
    return out


def test_gain_is_fz_dt2_over_m_h() -> None:
    comp = ZmpCompensator(ZmpCompensationConfig(), DT, M)
    assert comp.gain(FZ, H) == pytest.approx(W2 * DT**2, rel=1e-14)
    assert comp.gain(2 * FZ, H) == pytest.approx(2 * W2 * DT**2, rel=1e-14)


def test_recursion_matches_exact_discrete_solution() -> None:
    """dr[n+1] - (2 + K) dr[n] + dr[n-1] = K u, dr[0] = dr[-1] = 0 (solved by hand)."""
    u = np.array([0.01, -0.004])
    n = 600
    dr = run_open_loop(u, n)
    k = W2 * DT**2
    lam = math.exp(math.acosh(1.0 + k / 2.0))
    # dr[j] = -u + A lam^j + B lam^-j with A + B = u, A / lam + B lam = u
    a_coef = (lam - 1.0) / (lam - 1.0 / lam)
    b_coef = 1.0 - a_coef
    j = np.arange(1, n + 1)[:, None]
    exact = u * (a_coef * lam**j + b_coef * lam ** (-j) - 1.0)
    np.testing.assert_allclose(dr, exact, rtol=1e-10, atol=1e-16)


def test_recursion_matches_cosh_solution_to_discretisation_accuracy() -> None:
    """M h dr_ddot = f_z (dr + p_nom - p_obj), dr(0) = dr_dot(0) = 0: dr = u (cosh(w t) - 1)."""
    u = np.array([0.01, -0.004])
    t_end = 0.5
    errors = []
    for dt in (1e-3, 5e-4):
        n = int(round(t_end / dt))
        dr = run_open_loop(u, n, dt)
        exact = u * (math.cosh(math.sqrt(W2) * t_end) - 1.0)
        errors.append(np.max(np.abs(dr[-1] - exact) / np.abs(exact)))
    assert errors[0] < 5e-3  # 1 ms: < 0.5 %
    # first order in dt (the start dr[-1] = dr[0] = 0 is a one-sided velocity)
    assert errors[0] / errors[1] == pytest.approx(2.0, rel=0.05)


def test_sign_zmp_behind_nominal_pushes_com_forward() -> None:
    dr = run_open_loop(np.array([0.01, 0.0]), 10)  # p_obj 1 cm behind p_nom
    assert np.all(np.diff(dr[:, 0]) > 0) and np.all(dr[:, 1] == 0.0)


def test_zero_input_keeps_offset_zero_and_passes_nominal_velocity() -> None:
    comp = ZmpCompensator(ZmpCompensationConfig(), DT, M)
    comp.reset()
    p = np.array([0.012, -0.03])
    v_nom = np.array([0.05, -0.01])
    for _ in range(2000):
        v = comp.step(p, p, FZ, H, com_vel_nom_xy=v_nom)
    np.testing.assert_array_equal(comp.offset, [0.0, 0.0])
    np.testing.assert_array_equal(v, v_nom)


def test_velocity_command_integrates_to_the_offset() -> None:
    comp = ZmpCompensator(ZmpCompensationConfig(), DT, M)
    comp.reset()
    rng = np.random.default_rng(5)
    x = np.zeros(2)
    for _ in range(300):
        v = comp.step(np.zeros(2), rng.normal(scale=0.01, size=2), FZ * rng.uniform(0.9, 1.1), H)
        x += v * DT
    np.testing.assert_allclose(x, comp.offset, atol=1e-15)
    with pytest.raises(ValueError):
        v[0] = 1.0  # read-only view
    st = comp.status()
    assert set(st) == set(ZmpCompensator.STATUS_UNITS)
    comp.reset()
    np.testing.assert_array_equal(comp.status()["dr"], [0.0, 0.0])


def test_offset_is_accumulated_not_an_increment() -> None:
    """With p_obj = p_nom + dr the right side vanishes: dr keeps its velocity (it is an offset)."""
    comp = ZmpCompensator(ZmpCompensationConfig(), DT, M)
    comp.reset()
    comp.step(np.zeros(2), np.array([-0.01, 0.0]), FZ, H)  # dr[1] = K * 0.01
    d1 = comp.offset.copy()
    comp.step(d1, np.zeros(2), FZ, H)  # p_nom - p_obj + dr[1] = 2 dr[1] -> dr[2] = 2 dr1 + 2K dr1
    k = W2 * DT**2
    np.testing.assert_allclose(comp.offset, d1 * (2.0 + 2.0 * k) - 0.0, rtol=1e-14)


# --------------------------------------------------------------------------- full chain


def run_chain(
    t_end: float,
    v_ref: np.ndarray,
    gain: float = 0.0,
    zmp_bias: float = 0.0,
    feed_measurement: bool = True,
) -> dict[str, np.ndarray]:
    """PID -> compensation -> kinematic CoM (cart-table) -> ZMP p = x - x_ddot / w^2 (+ bias).

    The CoM follows the velocity command exactly (x[i+1] = x[i] + v_cmd[i] dt); the PID sees the
    CoM velocity of the last tick; the ZMP of tick i is known once x[i+1] is (central difference)
    and is fed to the compensator at tick i + 1.
    """
    pid = InvertedPendulumPid(PendulumPidConfig(), DT)
    comp = ZmpCompensator(ZmpCompensationConfig(measured_zmp_gain=gain), DT, M)
    n = int(round(t_end / DT))
    x = np.zeros((n + 2, 2))  # x[k + 1] is the CoM at tick k (x[0]: tick -1)
    p_nom = np.zeros(2)  # static nominal posture with the CoM over the origin
    pid.reset(x[1], p_nom)
    comp.reset()
    p_obj = np.zeros((n, 2))
    p_real = np.zeros((n, 2))
    poly = box_polygon([-0.5, -0.5], [0.5, 0.5])  # wide: the CoM travels 6 cm in 3 s
    p_meas = None
    for i in range(n):
        vel = (x[i + 1] - x[i]) / DT
        po = pid.step(vel, v_ref, poly)
        p_obj[i] = po
        v_cmd = comp.step(p_nom, po, FZ, H, p_meas_xy=p_meas if feed_measurement else None)
        x[i + 2] = x[i + 1] + v_cmd * DT
        acc = (x[i + 2] - 2.0 * x[i + 1] + x[i]) / DT**2
        p_real[i] = x[i + 1] - acc / W2 + zmp_bias
        p_meas = p_real[i]
    return {"x": x[1:], "p_obj": p_obj, "p": p_real, "offset": comp.offset.copy()}


def test_full_chain_zmp_equals_objective_and_velocity_is_tracked() -> None:
    v_ref = np.array([0.02, -0.01])
    r = run_chain(3.0, v_ref)
    scale = np.max(np.abs(r["p_obj"]))
    assert scale > 0.01
    # the cart-table ZMP of the compensated motion is the objective ZMP, to rounding
    assert np.max(np.abs(r["p"] - r["p_obj"])) < 1e-9 * scale / 1e-2
    # p_obj moved backward first (non-minimum phase) and the CoM ends at the reference velocity
    assert r["p_obj"][:200, 0].min() < -2e-3
    np.testing.assert_allclose((r["x"][-1] - r["x"][-2]) / DT, v_ref, atol=1e-5)
    # the CoM is the nominal CoM (0) plus the accumulated offset
    np.testing.assert_allclose(r["x"][-1], r["offset"], atol=1e-15)


def test_full_chain_with_a_lagging_velocity_servo_still_tracks() -> None:
    """The robot's CoM follows the command through a 5 ms first-order lag (simulated at 0.1 ms);
    its ZMP p = x - x_ddot / w^2 uses the plant's own acceleration. The loop stays stable and p
    stays within 0.5 mm of p_obj while p_obj travels 6 cm."""
    tau, nsub = 0.005, 10
    pid = InvertedPendulumPid(PendulumPidConfig(), DT)
    comp = ZmpCompensator(ZmpCompensationConfig(), DT, M)
    pid.reset(np.zeros(2), np.zeros(2))
    comp.reset()
    x, v, x_last = np.zeros(2), np.zeros(2), np.zeros(2)
    worst = 0.0
    h = DT / nsub
    for _ in range(3000):
        vel = (x - x_last) / DT
        x_last = x.copy()
        po = pid.step(vel, np.array([0.02, -0.01]))
        v_cmd = comp.step(np.zeros(2), po, FZ, H)
        p_sum = np.zeros(2)
        for _ in range(nsub):
            a = (v_cmd - v) / tau
            p_sum += x - a / W2
            x = x + v * h
            v = v + a * h
        worst = max(worst, float(np.max(np.abs(p_sum / nsub - po))))
    assert abs(po[0]) > 0.06
    assert worst < 5e-4
    np.testing.assert_allclose(v, [0.02, -0.01], atol=1e-5)


def test_full_chain_with_wrong_sign_would_not_track() -> None:
    """Control experiment: the chain with p_obj - p_nom swapped runs away (the test can fail)."""
    pid = InvertedPendulumPid(PendulumPidConfig(), DT)
    comp = ZmpCompensator(ZmpCompensationConfig(), DT, M)
    pid.reset(np.zeros(2), np.zeros(2))
    x_prev = np.zeros(2)
    x = np.zeros(2)
    for _ in range(2000):
        po = pid.step((x - x_prev) / DT, np.array([0.02, 0.0]))
        v_cmd = comp.step(np.zeros(2) + 2 * po, po, FZ, H)  # feeds p_nom - p_obj = +p_obj
        x_prev, x = x, x + v_cmd * DT
    assert abs((x[0] - x_prev[0]) / DT - 0.02) > 0.02


@pytest.mark.parametrize("gain", [0.0, 0.5])
def test_measured_zmp_correction_reduces_a_zmp_bias(gain: float) -> None:
    """A real ZMP offset delta (unmodelled moment): error delta / (1 + g), from the fixed point
    c = g (delta - c) of the one-tick-delayed correction."""
    delta = 0.002
    r = run_chain(3.0, np.array([0.02, -0.01]), gain=gain, zmp_bias=delta)
    err = np.mean(r["p"][-1000:] - r["p_obj"][-1000:], axis=0)
    np.testing.assert_allclose(err, delta / (1.0 + gain), rtol=0.01)
    np.testing.assert_allclose((r["x"][-1] - r["x"][-2]) / DT, [0.02, -0.01], atol=1e-4)


def test_measured_zmp_is_ignored_when_gain_is_zero_or_measurement_missing() -> None:
    base = run_chain(1.0, np.array([0.02, 0.0]), gain=0.0, zmp_bias=0.003)
    same = run_chain(1.0, np.array([0.02, 0.0]), gain=0.0, zmp_bias=-0.003)
    np.testing.assert_array_equal(base["x"], same["x"])
    on_but_missing = run_chain(
        1.0, np.array([0.02, 0.0]), gain=0.5, zmp_bias=0.003, feed_measurement=False
    )
    np.testing.assert_array_equal(base["x"], on_but_missing["x"])
    on = run_chain(1.0, np.array([0.02, 0.0]), gain=0.5, zmp_bias=0.003)
    assert np.max(np.abs(on["x"] - base["x"])) > 1e-5


def test_correction_target_formula() -> None:
    comp = ZmpCompensator(ZmpCompensationConfig(measured_zmp_gain=0.25), DT, M)
    comp.reset()
    comp.step(np.zeros(2), np.array([0.01, 0.0]), FZ, H, p_meas_xy=np.array([0.006, 0.002]))
    # target = p_obj + g (p_obj - p_meas) = (0.01 + 0.25 * 0.004, 0 - 0.25 * 0.002)
    np.testing.assert_allclose(comp.status()["p_target"], [0.011, -0.0005], atol=1e-16)
    np.testing.assert_allclose(comp.offset, -W2 * DT**2 * np.array([0.011, -0.0005]), rtol=1e-12)


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize("value", [-0.1, 1.0, 2.0, math.nan])
def test_bad_measured_zmp_gain_raises(value: float) -> None:
    with pytest.raises(ConfigError, match="measured_zmp_gain") as info:
        ZmpCompensationConfig(measured_zmp_gain=value)
    assert repr(value) in str(info.value) and ">= 0 and < 1" in str(info.value)


@pytest.mark.parametrize(("name", "kwargs"), [("dt", {"dt": 0.0}), ("mass", {"mass": -1.0})])
def test_bad_constructor_arguments_raise(name: str, kwargs: dict[str, float]) -> None:
    with pytest.raises(ConfigError, match=name):
        ZmpCompensator(ZmpCompensationConfig(), **kwargs)


@pytest.mark.parametrize(("f_z", "h", "name"), [(0.0, H, "f_z"), (FZ, 0.0, "h"), (FZ, -1, "h")])
def test_bad_per_tick_inputs_raise(f_z: float, h: float, name: str) -> None:
    comp = ZmpCompensator(ZmpCompensationConfig(), DT, M)
    with pytest.raises(ConfigError, match=name):
        comp.step(np.zeros(2), np.zeros(2), f_z, h)
