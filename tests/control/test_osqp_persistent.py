"""The persistent OSQP workspace: same answers as a fresh setup per call, fewer setups.

References: daqp (exact active set) and the closed form, both independent of OSQP; and
qpsolvers' own per-call OSQP (``osqp_persistent=False``).
"""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers

from hoapcom.control.redundancy import TaskData
from hoapcom.control.redundancy.osqp_persistent import PersistentOSQP
from tests.control.test_redundancy import AGREE, N, make, random_tasks

pytestmark = [
    pytest.mark.filterwarnings("ignore::UserWarning"),
    pytest.mark.skipif("osqp" not in qpsolvers.available_solvers, reason="osqp not installed"),
]


def _drifting_ticks(rng: np.random.Generator, n_ticks: int):
    """A control-like sequence: one random task set, perturbed by 1 % per tick."""
    J1, v1, J2, v2 = random_tasks(rng, "robot")
    for _ in range(n_ticks):
        yield J1, v1, J2, v2
        J1 = J1 + 0.01 * 0.1 * rng.standard_normal(J1.shape)
        J2 = J2 + 0.01 * 0.1 * rng.standard_normal(J2.shape)
        v1 = v1 + 0.01 * 0.05 * rng.standard_normal(v1.shape)
        v2 = v2 + 0.01 * 0.1 * rng.standard_normal(v2.shape)


def test_persistent_equals_fresh_setup_and_daqp_over_a_tick_sequence() -> None:
    rng = np.random.default_rng(71)
    persistent = make(qp_backend="osqp")
    fresh = make(qp_backend="osqp", osqp_persistent=False)
    exact = make(qp_backend="daqp")
    assert persistent._osqp is not None and fresh._osqp is None
    for k, (J1, v1, J2, v2) in enumerate(_drifting_ticks(rng, 30)):
        q = persistent.solve(TaskData(J1, v1, J2, v2))
        assert np.max(np.abs(q - exact.solve(TaskData(J1, v1, J2, v2)))) < AGREE, k
        assert np.max(np.abs(q - fresh.solve(TaskData(J1, v1, J2, v2)))) < AGREE, k
        assert np.max(np.abs(q - exact.closed_form(TaskData(J1, v1, J2, v2)))) < AGREE, k
    assert persistent._osqp.setups == 1  # 30 ticks, one workspace


def test_active_bounds_and_a_change_of_structure() -> None:
    """Bounds that bind, then none, then again: rebuilt when the blocks change, still exact."""
    rng = np.random.default_rng(72)
    s = make(qp_backend="osqp")
    exact = make(qp_backend="daqp")
    ticks = list(_drifting_ticks(rng, 12))
    cap = 0.8 * np.max(np.abs(exact.closed_form(TaskData(*ticks[0]))))
    lb, ub = np.full(N, -cap), np.full(N, cap)
    for k, task in enumerate(ticks):
        bounded = (k // 4) % 2 == 0  # 4 ticks with bounds, 4 without, 4 with
        kw = {"lb": lb, "ub": ub} if bounded else {}
        q = s.solve(TaskData(*task, **kw))
        assert np.max(np.abs(q - exact.solve(TaskData(*task, **kw)))) < AGREE, k
        if bounded:
            assert np.all(q >= lb - 1e-9) and np.all(q <= ub + 1e-9)
    assert s._osqp.setups == 3


def test_direct_use_equalities_inequalities_and_infeasible() -> None:
    """The workspace on its own: a small QP with a known answer, then an infeasible one."""
    solver = PersistentOSQP({"eps_abs": 1e-10, "eps_rel": 1e-10, "polishing": True})
    P = np.diag([2.0, 2.0])
    q = np.array([-2.0, -4.0])  # unconstrained minimum at (1, 2)
    A, b = np.array([[1.0, 1.0]]), np.array([1.0])  # x + y = 1
    x, why = solver.solve(P, q, A, b)
    assert why is None
    np.testing.assert_allclose(x, [0.0, 1.0], atol=1e-8)  # closed form: (0, 1)
    G, h = np.array([[0.0, 1.0]]), np.array([0.5])  # y <= 0.5
    x, why = solver.solve(P, q, A, b, G, h)
    np.testing.assert_allclose(x, [0.5, 0.5], atol=1e-8)
    x, why = solver.solve(P, q, A, b, G, np.array([0.5]), lb=np.array([0.8, 0.5]))
    assert x is None and "infeasible" in why  # x >= 0.8, y >= 0.5 and x + y = 1 contradict
    x, why = solver.solve(P, q)  # no constraints at all
    np.testing.assert_allclose(x, [1.0, 2.0], atol=1e-8)
