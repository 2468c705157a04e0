"""Control tasks as objects (hoapcom.control.tasks) and the solver's list-of-tasks entry."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hoapcom.control.redundancy import RedundancyConfig, RedundancySolver, TaskData
from hoapcom.control.tasks import ComFeetTask, FramePositionTask, stack_tasks
from hoapcom.errors import ConfigError
from hoapcom.kinematics import Kinematics


@pytest.fixture
def kin(hoap2, rng):
    k = Kinematics(hoap2)
    q = hoap2.standing + 0.05 * rng.standard_normal(hoap2.n)
    k.update(np.clip(q, hoap2.q_min, hoap2.q_max))
    return k


def _fist_task(hoap2, kin, rng, weight=1.0):
    task = FramePositionTask(hoap2.hand, gain=20.0, weight=weight)
    R = pin.exp3(0.1 * rng.standard_normal(3))
    task.set_target(np.array([0.21, -0.05, 0.02]), np.array([0.3, 0.0, 0.0]), R)
    return task, R


def test_frame_position_task_velocity_is_reference_plus_gain_times_error(hoap2, kin, rng):
    task, R = _fist_task(hoap2, kin, rng)
    p = R.T @ kin.position(hoap2.hand)
    np.testing.assert_allclose(task.position(kin), p, atol=1e-15)
    expected = R @ (np.array([0.3, 0.0, 0.0]) + 20.0 * (np.array([0.21, -0.05, 0.02]) - p))
    np.testing.assert_allclose(task.compute_velocity(kin), expected, atol=1e-12)
    np.testing.assert_allclose(
        task.compute_error(kin), R @ (np.array([0.21, -0.05, 0.02]) - p), atol=1e-15
    )


def test_frame_position_jacobian_matches_finite_differences(hoap2, kin):
    task = FramePositionTask(hoap2.hand, gain=1.0)
    J = task.compute_jacobian(kin)
    q0 = kin.q.copy()
    eps = 1e-6
    fd = np.empty_like(J)
    for i in range(hoap2.n):
        ends = []
        for sign in (1.0, -1.0):
            q = q0.copy()
            q[i] += sign * eps
            kin.update(q)
            ends.append(kin.position(hoap2.hand).copy())
        fd[:, i] = (ends[0] - ends[1]) / (2 * eps)
    kin.update(q0)
    np.testing.assert_allclose(J, fd, atol=1e-6)


def test_com_feet_task_at_rest_commands_the_reference_velocity(hoap2):
    kin = Kinematics(hoap2)
    kin.update(hoap2.standing)
    task = ComFeetTask(hoap2.feet, com_gain=20.0, rotation_gain=20.0)
    lf, rf = hoap2.feet
    R_wt = np.eye(3)
    task.set_references(
        com_velocity=np.array([0.05, -0.01]),
        com_target=kin.com.copy(),  # no CoM error
        origin=np.zeros(3),
        feet_world=[kin.position(lf).copy(), kin.position(rf).copy()],  # no drift
        torso_rotation=R_wt,
        foot_rotations_torso=[kin.rotation(lf).copy(), kin.rotation(rf).copy()],
    )
    v = task.compute_velocity(kin)
    np.testing.assert_allclose(v[:6], [0.05, -0.01, 0.0, 0.05, -0.01, 0.0], atol=1e-15)
    np.testing.assert_allclose(v[6:], 0.0, atol=1e-15)
    np.testing.assert_allclose(task.compute_error(kin), 0.0, atol=1e-15)
    assert task.compute_jacobian(kin).shape == (12, hoap2.n)
    assert "com_gain=20.0 1/s" in repr(task)


def test_solve_tasks_equals_solve_on_the_stacked_rows(hoap2, kin, rng):
    solver = RedundancySolver(RedundancyConfig.paper(hoap2))
    com = ComFeetTask(hoap2.feet, 20.0, 20.0)
    lf, rf = hoap2.feet
    com.set_references(
        com_velocity=np.array([0.02, 0.0]),
        com_target=kin.com + 0.001,
        origin=np.zeros(3),
        feet_world=[kin.position(lf) + 0.0005, kin.position(rf)],
        torso_rotation=np.eye(3),
        foot_rotations_torso=[kin.rotation(lf), kin.rotation(rf)],
    )
    fist, _ = _fist_task(hoap2, kin, rng)
    q_dot = solver.solve_tasks(kin, [com], [fist])
    J1, v1 = stack_tasks(kin, [com])
    J2, v2 = stack_tasks(kin, [fist])
    ref = RedundancySolver(RedundancyConfig.paper(hoap2)).solve(TaskData(J1, v1, J2, v2))
    assert q_dot.tobytes() == ref.tobytes()  # the same rows, the same answer, bit for bit
    np.testing.assert_allclose(J1 @ q_dot, v1, atol=1e-9)  # level 1 holds exactly


def test_a_soft_task_weight_scales_its_rows_by_its_square_root(hoap2, kin, rng):
    a, _ = _fist_task(hoap2, kin, np.random.default_rng(1))
    b, _ = _fist_task(hoap2, kin, np.random.default_rng(1), weight=4.0)
    Ja, va = stack_tasks(kin, [a])
    Jb, vb = stack_tasks(kin, [b])
    np.testing.assert_allclose(Jb, 2.0 * Ja)
    np.testing.assert_allclose(vb, 2.0 * va)
    J, v = stack_tasks(kin, [a, b])
    assert J.shape == (6, hoap2.n) and v.shape == (6,)


def test_bad_task_settings_are_typed_errors(hoap2):
    with pytest.raises(ConfigError, match="gain"):
        FramePositionTask(hoap2.hand, gain=0.0)
    with pytest.raises(ConfigError, match="weight"):
        FramePositionTask(hoap2.hand, gain=1.0, weight=-1.0)
    with pytest.raises(ConfigError, match="two sole frames"):
        ComFeetTask(hoap2.feet[:1], 1.0, 1.0)
    with pytest.raises(ConfigError, match="at least one task"):
        stack_tasks(None, [])  # type: ignore[arg-type]


def test_the_solver_prints_nothing_by_default(hoap2, kin, capsys):
    solver = RedundancySolver(RedundancyConfig.paper(hoap2))
    solver.solve(TaskData(kin.primary_task_jacobian(), np.zeros(12)))
    text = solver.dump_status()
    assert "residual" in text and capsys.readouterr().out == ""
