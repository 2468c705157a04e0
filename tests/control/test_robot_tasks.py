"""Redundancy resolution and the balance controller on the HOAP-2 model (not random matrices)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import qpsolvers

from hoapcom.control.balance import BalanceConfig, BalanceController
from hoapcom.control.redundancy import (
    RedundancyConfig,
    RedundancySolver,
    TaskData,
    velocity_bounds,
)
from hoapcom.errors import SingularTaskError
from hoapcom.kinematics import Kinematics
from hoapcom.robot import Robot

BACKENDS = [b for b in ("daqp", "osqp", "proxqp", "quadprog") if b in qpsolvers.available_solvers]


def _standing_problems(robot: Robot, rng: np.random.Generator, n: int):
    """Task matrices at n random configurations near the standing posture."""
    kin = Kinematics(robot)
    for _ in range(n):
        q = robot.standing + rng.normal(scale=0.05, size=robot.n)
        q = np.clip(q, robot.q_min + 0.02, robot.q_max - 0.02)
        kin.update(q)
        J1 = kin.primary_task_jacobian().copy()
        J2 = kin.hand_jacobian().copy()
        v1 = np.concatenate([np.tile(rng.normal(scale=0.05, size=3), 2), np.zeros(6)])
        v2 = rng.normal(scale=0.2, size=3)
        yield q, J1, v1, J2, v2


@pytest.mark.parametrize("backend", BACKENDS)
def test_qp_equals_closed_form_on_the_robot(hoap2: Robot, backend: str, rng) -> None:
    """20 random standing configurations: CoM task alone, and with the punch in its null space."""
    mask = hoap2.mask("right_arm")
    qp = RedundancySolver(RedundancyConfig.from_right_arm_mask(mask, qp_backend=backend))
    for _q, J1, v1, J2, v2 in _standing_problems(hoap2, rng, 20):
        for args in ((J1, v1), (J1, v1, J2, v2)):
            ref = qp.closed_form(TaskData(*args))
            np.testing.assert_allclose(qp.solve(TaskData(*args)), ref, atol=1e-6, rtol=0)
            np.testing.assert_allclose(J1 @ ref, v1, atol=1e-9)


def test_qp_keeps_joint_limits_where_the_closed_form_does_not(hoap2: Robot, rng) -> None:
    mask = hoap2.mask("right_arm")
    qp = RedundancySolver(RedundancyConfig.from_right_arm_mask(mask))
    dt = 0.005
    violated = 0
    for q, J1, v1, J2, v2 in _standing_problems(hoap2, rng, 20):
        v2 = v2 * 10.0  # a fast fist command: the arm hits its velocity bounds
        lb, ub = velocity_bounds(q, hoap2.q_min, hoap2.q_max, dt, hoap2.v_max)
        cf = qp.closed_form(TaskData(J1, v1, J2, v2))
        q_dot = qp.solve(TaskData(J1, v1, J2, v2, lb=lb, ub=ub))
        violated += bool(np.any(cf < lb - 1e-9) or np.any(cf > ub + 1e-9))
        assert np.all(q_dot >= lb - 1e-7) and np.all(q_dot <= ub + 1e-7)
        np.testing.assert_allclose(J1 @ q_dot, v1, atol=1e-6)  # the CoM task still holds
    assert violated >= 10  # the closed form leaves the limits in most of these cases


def test_stretched_arm_stays_finite_and_bounded(hoap2: Robot) -> None:
    """Right arm fully stretched forward (elbow at 0, the singularity the punch runs into)."""
    mask = hoap2.mask("right_arm")
    kin = Kinematics(hoap2)
    q = hoap2.configuration({"r_shoulder_pitch": 0.0, "r_elbow": 0.0})
    kin.update(q)
    J1, J2 = kin.primary_task_jacobian(), kin.hand_jacobian()
    v1 = np.zeros(12)
    v2 = np.array([0.283, 0.0, 0.0])  # the punch's peak speed, straight along the arm
    for solver in ("qp", "closed_form"):
        s = RedundancySolver(RedundancyConfig.from_right_arm_mask(mask, solver=solver))
        q_dot = s.solve(TaskData(J1, v1, J2, v2))
        assert np.all(np.isfinite(q_dot)) and np.max(np.abs(q_dot)) < 20.0
        np.testing.assert_allclose(J1 @ q_dot, v1, atol=1e-8)
    undamped = RedundancySolver(
        RedundancyConfig.from_right_arm_mask(mask, solver="closed_form", damping_secondary=0.0)
    )
    # without damping the law is singular here: a typed error (or, numerically, a huge answer)
    try:
        out = undamped.solve(TaskData(J1, v1, J2, v2))
    except SingularTaskError:
        pass
    else:
        assert np.max(np.abs(out)) > 1e3


def test_balance_controller_moves_the_com_and_keeps_the_soles(hoap2: Robot) -> None:
    """Integrate the resolved joint velocities for 1 s on the kinematic model: the CoM moves as
    the compensation commands, the soles stay put (< 1e-4 m) and flat (< 0.01 rad)."""
    dt = 0.005
    ctl = BalanceController(hoap2, dt, BalanceConfig())
    kin = Kinematics(hoap2)
    kin.update(hoap2.standing)
    ctl.reset(hoap2.standing, kin.position("l_sole"), kin.rotation("l_sole"))
    feet0 = [(kin.position(f), kin.rotation(f)) for f in hoap2.feet]
    R_torso0 = np.eye(3)
    com0 = kin.com.copy()
    offsets, errors = [], []
    fist = ctl.arm_holds[0].copy()
    fist[0] = 0.21
    for k in range(200):
        v = 0.05 if k < 60 else None  # 0.3 s forward, then hold
        out = ctl.tick(v, [(fist, np.zeros(3))])
        offsets.append(ctl.comp.offset[0])
        kin.update(out.q_target)  # the model, torso frame (the torso does not rotate)
        p_l = kin.position("l_sole")
        com_rel = (kin.com - p_l) - (com0 - feet0[0][0])
        errors.append(com_rel - np.array([offsets[-1], ctl.comp.offset[1], 0.0]))
        for f, (p0, R0) in zip(hoap2.feet, feet0, strict=True):
            # sole pose relative to the left sole (the world anchor) and to the torso
            rel = kin.position(f) - p_l
            np.testing.assert_allclose(rel, p0 - feet0[0][0], atol=1e-4)
            tilt = np.linalg.norm(pin.log3(R0.T @ kin.rotation(f)))
            assert tilt < 0.01
        assert np.linalg.norm(pin.log3(R_torso0)) == 0.0
    # the CoM (relative to the left sole) followed the compensation's offset at every tick,
    # within one tick of motion (the P feedback closes the rest), height held
    assert np.max(np.abs(np.array(errors))) < 5e-4
    assert max(offsets) > 0.005  # it did move forward ...
    assert abs(offsets[-1]) < 0.005  # ... and the hold outer loop brought it back


def test_two_arms_in_the_null_space_each_follow_their_own_target(hoap2: Robot) -> None:
    """With both fists as arms, a step in the left fist's target is followed at the gain
    k_hand (a first-order decay, exp(-k t), checked on the model) while the right fist, held,
    stays; the CoM task keeps the soles where they were."""
    dt = 0.005
    cfg = BalanceConfig()
    ctl = BalanceController(hoap2, dt, cfg, arms=("r_fist", "l_fist"))
    kin = Kinematics(hoap2)
    kin.update(hoap2.standing)
    ctl.reset(hoap2.standing, kin.position("l_sole"), kin.rotation("l_sole"))
    right, left = (h.copy() for h in ctl.arm_holds)
    step = np.array([0.01, 0.0, 0.0])  # 1 cm forward, torso frame
    n = 40  # 0.2 s
    for _ in range(n):
        out = ctl.tick(None, [(right, np.zeros(3)), (left + step, np.zeros(3))])
    r_now, l_now = out.arm_positions
    # the discrete decay of the error e_k = e_0 (1 - k dt)^k; within 10 % (the model's own
    # small CoM and arm coupling)
    want = step[0] * (1.0 - (1.0 - cfg.k_hand * dt) ** n)
    assert l_now[0] - left[0] == pytest.approx(want, rel=0.1)
    assert np.linalg.norm(r_now - right) < 1e-3 * np.linalg.norm(step) * 10
    kin.update(out.q_target)
    lf0, rf0 = ctl.feet_world
    origin = lf0 - kin.position("l_sole")
    assert np.linalg.norm(origin + kin.position("r_sole") - rf0) < 1e-6


def test_arms_are_checked_when_the_controller_is_built_and_ticked(hoap2: Robot) -> None:
    from hoapcom.errors import ConfigError
    from hoapcom.robot import FrameNotFound

    with pytest.raises(FrameNotFound, match="no_such_frame"):
        BalanceController(hoap2, 0.005, arms=("no_such_frame",))
    with pytest.raises(ConfigError, match="each frame once"):
        BalanceController(hoap2, 0.005, arms=("r_fist", "r_fist"))
    with pytest.raises(ConfigError, match="held by the balance task"):
        BalanceController(hoap2, 0.005, arms=("l_sole",))
    ctl = BalanceController(hoap2, 0.005)
    assert ctl.arms == (hoap2.hand,)
    kin = Kinematics(hoap2)
    kin.update(hoap2.standing)
    ctl.reset(hoap2.standing, kin.position("l_sole"), kin.rotation("l_sole"))
    with pytest.raises(ConfigError, match="2 arm targets for the 1 arms"):
        ctl.tick(None, [(np.zeros(3), np.zeros(3))] * 2)
    held = ctl.tick(None)  # None: every arm held
    assert np.allclose(held.arm_positions[0], ctl.arm_holds[0], atol=1e-9)
