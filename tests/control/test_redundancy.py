"""Tests of hoapcom.control.redundancy: the closed form (docs/method.md 3.4) and its QP (3.5).

Random full-row-rank matrices of the robot's shapes (n = 21 joints, a 12-row CoM/feet task, a
3-row fist task); no robot model. Two scales: "unit" (N(0, 1) entries, the harder conditioning
for the QP since the fist task's singular values are ~300x lam2) and "robot" (position rows
~0.1 m/rad like the HOAP-2's ~0.1 m links). The stretched-arm tests use the HOAP-2 right arm's
own geometry (urdf/hoap2_params.json), written out here in a few lines.
"""

from __future__ import annotations

import dataclasses
import io
import math
import warnings

import numpy as np
import pytest
import qpsolvers

from hoapcom.control.redundancy import (
    PAPER_ARM_COST,
    PAPER_ARM_MOBILITY,
    PAPER_BODY_COST,
    PAPER_BODY_MOBILITY,
    RedundancyConfig,
    RedundancyProblem,
    RedundancySolver,
    SolveStatus,
    TaskData,
    TaskInputError,
    support_polygon_inequality,
    velocity_bounds,
)
from hoapcom.errors import (
    ConfigError,
    HoapcomError,
    NoSolutionFound,
    SingularTaskError,
    SolverError,
)

N, M, K = 21, 12, 3
ARM = np.zeros(N, dtype=bool)
ARM[17:21] = True  # the right-arm columns of these tests (any 4 would do)
BACKENDS = list(qpsolvers.available_solvers)
AGREE = 1e-6  # rad/s: closed form vs QP, every installed backend reaches it (see below)

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")  # OSQP status chatter


def _status(solver: RedundancySolver) -> SolveStatus:
    """The status of the solver's last solve (there must have been one)."""
    status = solver.status()
    assert status is not None, "no solve yet"
    return status


def random_tasks(
    rng: np.random.Generator, scale: str = "unit"
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(J1, v1, J2, v2), full row rank, of the robot's shapes."""
    J1 = rng.standard_normal((M, N))
    J2 = rng.standard_normal((K, N))
    v1 = rng.standard_normal(M)
    v2 = rng.standard_normal(K)
    if scale == "robot":
        J1[:6] *= 0.1  # m/rad: CoM minus foot position rows
        J2 *= 0.1  # m/rad
        v1 *= 0.05  # m/s, rad/s
        v2 *= 0.1  # m/s
    assert np.linalg.matrix_rank(np.vstack([J1, J2])) == M + K
    return J1, v1, J2, v2


def make(**kw) -> RedundancySolver:
    return RedundancySolver(RedundancyConfig.from_right_arm_mask(ARM, **kw))


def null_basis(J: np.ndarray) -> np.ndarray:
    """Orthonormal basis (n, n - rank) of null(J)."""
    _, s, vt = np.linalg.svd(J)
    return vt[np.sum(s > 1e-10) :].T


# ------------------------------------------------------------------ closed form vs QP


@pytest.mark.parametrize("scale", ["unit", "robot"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_qp_equals_closed_form_level1(backend: str, scale: str) -> None:
    """min 1/2 q^T W1 q s.t. J1 q = v1 is eq. 13 (k = 0), on 20 random problems."""
    rng = np.random.default_rng(11)
    s = make(qp_backend=backend)
    for _ in range(20):
        J1, v1, _, _ = random_tasks(rng, scale)
        qc = s.closed_form(TaskData(J1, v1))
        qq = s.solve(TaskData(J1, v1))
        assert np.max(np.abs(qq - qc)) < AGREE
        assert np.max(np.abs(J1 @ qq - v1)) < 1e-9
        assert _status(s).formulation == "level1"


@pytest.mark.parametrize("scale", ["unit", "robot"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_qp_equals_closed_form_two_levels(backend: str, scale: str) -> None:
    """The weights of docs/control_derivation.md reproduce eq. 24 (damped) to 1e-6.

    OSQP reaches this only with BACKEND_DEFAULT_OPTIONS (eps 1e-10, polishing with delta 1e-11);
    ProxQP only with its proximal rho lowered to 1e-9. DAQP is exact with its defaults.
    """
    rng = np.random.default_rng(12)
    s = make(qp_backend=backend)
    worst = 0.0
    for _ in range(20):
        J1, v1, J2, v2 = random_tasks(rng, scale)
        qc = s.closed_form(TaskData(J1, v1, J2, v2))
        qq = s.solve(TaskData(J1, v1, J2, v2))
        worst = max(worst, float(np.max(np.abs(qq - qc))))
        assert np.max(np.abs(J1 @ qq - v1)) < 1e-9  # the CoM/feet task stays a hard equality
    assert worst < AGREE
    assert _status(s).formulation == "two-level"
    assert s.fallback_count == 0


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("lam1", [0.05, 0.3])
def test_qp_equals_damped_closed_form_soft_level1(backend: str, lam1: float) -> None:
    """damping_primary > 0: level 1 is soft; both soft formulations match the closed form."""
    rng = np.random.default_rng(13)
    s = make(qp_backend=backend, damping_primary=lam1)
    for _ in range(20):
        J1, v1, J2, v2 = random_tasks(rng)
        assert np.max(np.abs(s.solve(TaskData(J1, v1)) - s.closed_form(TaskData(J1, v1)))) < AGREE
        assert _status(s).formulation == "level1-soft"
        assert (
            np.max(
                np.abs(s.solve(TaskData(J1, v1, J2, v2)) - s.closed_form(TaskData(J1, v1, J2, v2)))
            )
            < AGREE
        )
        assert _status(s).formulation == "two-level-soft"


def test_hessian_properties_of_the_derivation() -> None:
    """M = W2 - W2 B (B^T W2 B)^-1 B^T W2: M q1 = 0, PSD, null(M) = range(B), PD on null(J1)."""
    rng = np.random.default_rng(14)
    s = make()
    w1inv = np.asarray(s.config.mobility_primary)
    w2 = np.asarray(s.config.cost_secondary)
    for _ in range(5):
        J1, v1, J2, v2 = random_tasks(rng)
        B = w1inv[:, None] * J1.T
        W2B = w2[:, None] * B
        Mm = np.diag(w2) - W2B @ np.linalg.solve(B.T @ W2B, W2B.T)
        q1 = s.closed_form(TaskData(J1, v1))
        assert np.max(np.abs(Mm @ q1)) < 1e-12
        assert np.max(np.abs(Mm @ B)) < 1e-12
        ev = np.linalg.eigvalsh(Mm)
        assert ev.min() > -1e-12 and np.sum(ev > 1e-9) == N - M
        Nb = null_basis(J1)
        assert np.linalg.eigvalsh(Nb.T @ Mm @ Nb).min() > 1e-3
        # the built Hessian is PD (the rho term) and has the derivation's value
        pb = s.build_problem(TaskData(J1, v1, J2, v2))
        lam2 = s.config.damping_secondary
        rho = s.config.equality_weight * lam2**2
        H = lam2**2 * Mm + J2.T @ J2 + rho * J1.T @ J1
        assert np.max(np.abs(pb.P - H)) < 1e-12
        assert np.max(np.abs(pb.q + J2.T @ v2 + rho * J1.T @ v1)) < 1e-12
        assert np.linalg.eigvalsh(pb.P).min() > 0.0


# ------------------------------------------------------------------ properties of the law


@pytest.mark.parametrize("with_secondary", [False, True])
def test_level1_residual_is_zero(with_secondary: bool) -> None:
    rng = np.random.default_rng(21)
    s = make(solver="closed_form")
    for _ in range(20):
        J1, v1, J2, v2 = random_tasks(rng)
        q = s.solve(TaskData(J1, v1, *((J2, v2) if with_secondary else ())))
        assert np.max(np.abs(J1 @ q - v1)) < 1e-10
        assert _status(s).primary_residual < 1e-10


def test_level1_minimises_the_weighted_norm() -> None:
    """Among all q with J1 q = v1, eq. 13 has the least q^T W1 q (perturb in null(J1))."""
    rng = np.random.default_rng(22)
    s = make(solver="closed_form")
    w1 = 1.0 / np.asarray(s.config.mobility_primary)
    for _ in range(20):
        J1, v1, _, _ = random_tasks(rng)
        q = s.solve(TaskData(J1, v1))
        Nb = null_basis(J1)
        assert np.max(np.abs(Nb.T @ (w1 * q))) < 1e-9  # stationarity: W1 q in range(J1^T)
        cost = q @ (w1 * q)
        for _ in range(10):
            qp = q + Nb @ (1e-3 * rng.standard_normal(Nb.shape[1]))
            assert np.max(np.abs(J1 @ qp - v1)) < 1e-10
            assert qp @ (w1 * qp) > cost


def test_paper_weights_keep_the_arm_out_of_the_com_task() -> None:
    """Mobility 0.01 on the arm: the CoM task moves the arm ~100x less than a unit weight."""
    rng = np.random.default_rng(23)
    J1, v1, _, _ = random_tasks(rng)
    paper = make(solver="closed_form").solve(TaskData(J1, v1))
    flat = make(solver="closed_form", arm_mobility=1.0).solve(TaskData(J1, v1))
    assert np.linalg.norm(paper[ARM]) < 0.05 * np.linalg.norm(flat[ARM])


def test_secondary_task_achieved_exactly_when_feasible() -> None:
    """Small damping and a reachable fist velocity: J2 q = v2 exactly, level 1 untouched."""
    rng = np.random.default_rng(24)
    cf = make(solver="closed_form", damping_secondary=1e-7)
    qp = make(damping_secondary=1e-4)
    for _ in range(20):
        J1, v1, J2, v2 = random_tasks(rng)
        q = cf.solve(TaskData(J1, v1, J2, v2))
        assert np.max(np.abs(J2 @ q - v2)) < 1e-9
        assert np.max(np.abs(J1 @ q - v1)) < 1e-10
        q = qp.solve(TaskData(J1, v1, J2, v2))
        assert _status(qp).secondary_residual < 1e-6
        assert _status(qp).primary_residual < 1e-9
    # undamped closed form: J~ has full row rank, so the fist task is met to rounding
    J1, v1, J2, v2 = random_tasks(rng)
    q = cf.closed_form(TaskData(J1, v1, J2, v2), damping_secondary=0.0)
    assert np.max(np.abs(J2 @ q - v2)) < 1e-10


def test_two_level_answer_minimises_the_derived_cost() -> None:
    """The closed form minimises lam2^2/2 q^T M q + 1/2 ||J2 q - v2||^2 on J1 q = v1."""
    rng = np.random.default_rng(25)
    s = make(solver="closed_form")
    lam2 = s.config.damping_secondary
    w1inv = np.asarray(s.config.mobility_primary)
    w2 = np.asarray(s.config.cost_secondary)
    for _ in range(10):
        J1, v1, J2, v2 = random_tasks(rng)
        B = w1inv[:, None] * J1.T
        W2B = w2[:, None] * B
        Mm = np.diag(w2) - W2B @ np.linalg.solve(B.T @ W2B, W2B.T)

        def cost(q: np.ndarray, J2=J2, v2=v2, Mm=Mm) -> float:
            r = J2 @ q - v2
            return 0.5 * lam2**2 * q @ Mm @ q + 0.5 * r @ r

        q = s.solve(TaskData(J1, v1, J2, v2))
        Nb = null_basis(J1)
        for _ in range(10):
            assert cost(q + Nb @ (1e-3 * rng.standard_normal(Nb.shape[1]))) > cost(q)


# ------------------------------------------------------------------ inequalities


@pytest.mark.parametrize("backend", BACKENDS)
def test_qp_keeps_velocity_bounds_the_closed_form_violates(backend: str) -> None:
    """Bounds at 70 % of the closed form's peak: QP inside them, CoM/feet equality still held."""
    rng = np.random.default_rng(31)
    s = make(qp_backend=backend)
    ref = make(qp_backend="daqp")  # exact active set: the cross-backend reference
    cf = make(solver="closed_form")
    solved = 0
    for _ in range(20):
        J1, v1, J2, v2 = random_tasks(rng, "robot")
        q_cf = cf.closed_form(TaskData(J1, v1, J2, v2))
        cap = 0.7 * np.max(np.abs(q_cf))
        lb, ub = np.full(N, -cap), np.full(N, cap)
        cf.solve(TaskData(J1, v1, J2, v2, lb=lb, ub=ub))
        assert _status(cf).bound_violation > 0.0  # the closed form ignores them
        try:
            q_ref = ref.solve(TaskData(J1, v1, J2, v2, lb=lb, ub=ub))
        except NoSolutionFound:
            continue  # equality and box incompatible for this draw
        q = s.solve(TaskData(J1, v1, J2, v2, lb=lb, ub=ub))
        solved += 1
        assert np.all(q >= lb) and np.all(q <= ub)
        assert np.max(np.abs(J1 @ q - v1)) < 1e-9
        st = _status(s)
        assert st.bound_violation == 0.0
        assert len(st.at_lower) + len(st.at_upper) >= 1
        assert np.max(np.abs(q - q_ref)) < 1e-6
        # the level-1 part moved too: q is not q1 + P k for the closed form's k
        assert np.max(np.abs(q - q_cf)) > 1e-3
    assert solved >= 15


def test_velocity_bounds_from_position_and_velocity_limits() -> None:
    q = np.array([0.0, 0.99, -0.995, 0.5])
    lb, ub = velocity_bounds(q, np.full(4, -1.0), np.full(4, 1.0), 1e-3, 5.0)
    np.testing.assert_allclose(lb, [-5.0, -5.0, -5.0, -5.0])
    np.testing.assert_allclose(ub, [5.0, 5.0, 5.0, 5.0])
    lb, ub = velocity_bounds(q, np.full(4, -1.0), np.full(4, 1.0), 0.01, 5.0)
    np.testing.assert_allclose(ub, [5.0, 1.0, 5.0, 5.0])
    np.testing.assert_allclose(lb, [-5.0, -5.0, -0.5, -5.0])
    lb, ub = velocity_bounds(q, np.full(4, -1.0), np.full(4, 1.0), 0.01)
    np.testing.assert_allclose(ub, (1.0 - q) / 0.01)
    with pytest.raises(TaskInputError):
        velocity_bounds(q, -np.ones(4), np.ones(4), 0.0)
    with pytest.raises(TaskInputError):
        velocity_bounds(q, -np.ones(4), np.ones(4), 1e-3, -1.0)


def test_position_limit_beyond_reach_is_infeasible() -> None:
    """A joint 0.1 rad past its limit with v_max dt = 0.005 rad: lb > ub, NoSolutionFound."""
    rng = np.random.default_rng(32)
    J1, v1, J2, v2 = random_tasks(rng, "robot")
    q = np.zeros(N)
    q[3] = 1.1
    lb, ub = velocity_bounds(q, np.full(N, -1.0), np.full(N, 1.0), 1e-3, 5.0)
    assert lb[3] > ub[3]
    with pytest.raises(NoSolutionFound) as err:
        make().solve(TaskData(J1, v1, J2, v2, lb=lb, ub=ub))
    assert err.value.backend == "pre-check"
    assert "[3]" in err.value.reason


@pytest.mark.parametrize("backend", BACKENDS)
def test_infeasible_qp_raises_then_falls_back(backend: str) -> None:
    """|q_dot| <= 1e-4 rad/s cannot give a CoM velocity of ~1 m/s: the backend says so."""
    rng = np.random.default_rng(33)
    J1, v1, J2, v2 = random_tasks(rng)
    lb, ub = np.full(N, -1e-4), np.full(N, 1e-4)
    s = make(qp_backend=backend)
    with pytest.raises(NoSolutionFound) as err:
        s.solve(TaskData(J1, v1, J2, v2, lb=lb, ub=ub))
    assert err.value.backend == backend
    assert backend in str(err.value)
    assert isinstance(err.value, SolverError) and isinstance(err.value, HoapcomError)
    assert _status(s).fallback_used is False
    assert math.isnan(_status(s).primary_residual)
    fb = make(qp_backend=backend, on_failure="damped_least_squares")
    for i in range(3):
        q = fb.solve(TaskData(J1, v1, J2, v2, lb=lb, ub=ub))
        assert np.all(np.isfinite(q)) and np.all(q >= lb) and np.all(q <= ub)
        assert fb.fallback_count == i + 1
    st = _status(fb)
    assert st.fallback_used and st.backend == "damped_least_squares" and st.fallback_count == 3
    assert "found no solution" in st.reason
    assert "fallback used: True (total 3)" in fb.dump_status(file=None)
    fb.reset_counters()
    assert fb.fallback_count == 0


def test_support_polygon_inequality_with_soft_level1() -> None:
    """The CoM bound G q_dot <= h holds; with the hard CoM task it can only be a guard."""
    rng = np.random.default_rng(34)
    J1, v1, J2, v2 = random_tasks(rng, "robot")
    Jc = J1[:2]  # the CoM x, y rows of this random "robot"
    box_a = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    box_b = np.array([0.03, 0.03, 0.02, 0.02])
    com = np.array([0.0299, 0.0])
    G, h = support_polygon_inequality(Jc, com, box_a, box_b, dt=0.01)
    assert G.shape == (4, N) and h.shape == (4,)
    v1 = v1.copy()
    v1[0] = 0.5  # pushes the CoM out through x = 0.03 m within the tick
    soft = make(damping_primary=0.05)
    q = soft.solve(TaskData(J1, v1, J2, v2, G=G, h=h))
    assert np.all(G @ q <= h + 1e-9)
    assert 0 in _status(soft).active_inequalities
    with pytest.raises(NoSolutionFound):  # hard CoM task vs the bound: infeasible, not ignored
        make().solve(TaskData(J1, v1, J2, v2, G=G, h=h))


# ------------------------------------------------------------------ singularities


def nearly_parallel_J2(rng: np.random.Generator, eps: float) -> np.ndarray:
    a, b, c = rng.standard_normal((3, N))
    return np.vstack([a, a + eps * b, c])


@pytest.mark.parametrize("eps", [1e-6, 1e-9, 0.0])
def test_singular_secondary_task_needs_damping(eps: float) -> None:
    """Nearly parallel fist rows (a stretched arm): damped output bounded, undamped blows up."""
    rng = np.random.default_rng(41)
    J1, v1, _, v2 = random_tasks(rng)
    J2 = nearly_parallel_J2(rng, eps)
    s = make(solver="closed_form")
    lam2 = s.config.damping_secondary
    q = s.solve(TaskData(J1, v1, J2, v2))
    assert np.all(np.isfinite(q))
    # bound of the damped inverse: ||W2^{1/2} k|| <= ||e|| / (2 lam2), and q = q1 + P k
    q1 = s.closed_form(TaskData(J1, v1))
    e = v2 - J2 @ q1
    w2 = np.asarray(s.config.cost_secondary)
    P = np.eye(N) - (np.asarray(s.config.mobility_primary)[:, None] * J1.T) @ np.linalg.solve(
        (J1 * np.asarray(s.config.mobility_primary)) @ J1.T, J1
    )
    bound = np.linalg.norm(P, 2) * np.linalg.norm(e) / (2 * lam2) / math.sqrt(w2.min())
    assert np.linalg.norm(q - q1) <= bound * (1 + 1e-9)
    try:
        q0 = s.closed_form(TaskData(J1, v1, J2, v2), damping_secondary=0.0)
    except SingularTaskError:
        pass
    else:
        assert np.linalg.norm(q0) > 100 * np.linalg.norm(q)
    # the QP with damping agrees with the damped closed form even here
    qq = make().solve(TaskData(J1, v1, J2, v2))
    assert np.max(np.abs(qq - q)) < 1e-5 * max(1.0, np.max(np.abs(q)))


# HOAP-2 right arm (urdf/hoap2_params.json): shoulder pitch (y), roll (z), yaw (x), elbow (y); elbow
# 0.101 m from the shoulder, fist tip 0.249 m from it with the arm straight.
_ARM_AXES = np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0], [0, 1, 0]], dtype=float)


def _rot(a: np.ndarray, t: float) -> np.ndarray:
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(t) * k + (1 - math.cos(t)) * k @ k


def hoap2_arm(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fist position (3,) m and its Jacobian (3, 4) m/rad, shoulder frame."""
    R = np.eye(3)
    axes = []
    for i in range(3):
        axes.append(R @ _ARM_AXES[i])
        R = R @ _rot(_ARM_AXES[i], q[i])
    elbow = R @ np.array([0.101, 0.0, 0.0])
    axes.append(R @ _ARM_AXES[3])
    fist = elbow + R @ _rot(_ARM_AXES[3], q[3]) @ np.array([0.148, 0.0, 0.0])
    cols = [np.cross(axes[i], fist) for i in range(3)] + [np.cross(axes[3], fist - elbow)]
    return fist, np.column_stack(cols)


def test_hoap2_arm_jacobian_matches_finite_differences() -> None:
    q = np.array([0.3, -0.2, 0.4, -0.6])
    p, J = hoap2_arm(q)
    fd = np.column_stack([(hoap2_arm(q + 1e-7 * e)[0] - p) / 1e-7 for e in np.eye(4)])
    assert np.max(np.abs(J - fd)) < 1e-6
    assert abs(np.linalg.norm(hoap2_arm(np.zeros(4))[0]) - 0.249) < 1e-12


@pytest.mark.parametrize("bend_deg", [0.0, 1.0, 3.0])
def test_stretched_hoap2_arm_punch(bend_deg: float) -> None:
    """Fist pushed radially at the punch's peak 0.283 m/s near full stretch (arm joints only).

    The default damping (1e-2 m/rad) keeps every joint below 15 rad/s (the 1/(2 lam) bound is
    14.2 rad/s per 0.283 m/s); undamped, the same command asks for tens of rad/s or is singular.
    """
    fist, Ja = hoap2_arm(np.array([0.0, 0.0, 0.0, -math.radians(bend_deg)]))
    rng = np.random.default_rng(42)
    J1, v1, _, _ = random_tasks(rng, "robot")
    v1[:] = 0.0  # CoM held still: only the arm can move the fist
    J2 = np.zeros((3, N))
    J2[:, ARM] = Ja
    v2 = 0.283 * fist / np.linalg.norm(fist)
    s = make(solver="closed_form", arm_mobility=1.0)
    q = s.solve(TaskData(J1, v1, J2, v2))
    assert np.all(np.isfinite(q)) and np.max(np.abs(q)) < 15.0
    qq = make(arm_mobility=1.0).solve(TaskData(J1, v1, J2, v2))
    assert np.max(np.abs(qq - q)) < 1e-6
    try:
        q0 = s.closed_form(TaskData(J1, v1, J2, v2), damping_secondary=0.0)
    except SingularTaskError:
        assert bend_deg == 0.0  # the radial row of J2 is exactly zero at full stretch
    else:
        assert np.max(np.abs(q0)) > 40.0


def test_rank_deficient_primary_task() -> None:
    """A repeated CoM/feet row: undamped law impossible (typed error), fallback counted."""
    rng = np.random.default_rng(43)
    J1, v1, J2, v2 = random_tasks(rng)
    J1[5] = J1[4]
    v1[5] = v1[4]
    for solver in ("closed_form", "qp"):
        with pytest.raises(SingularTaskError):
            make(solver=solver).solve(TaskData(J1, v1, J2, v2))
    with pytest.raises(SingularTaskError):
        make().build_problem(TaskData(J1, v1, J2, v2))
    fb = make(on_failure="damped_least_squares")
    q = fb.solve(TaskData(J1, v1, J2, v2))
    assert np.all(np.isfinite(q)) and fb.fallback_count == 1
    assert "singular" in _status(fb).reason
    q_soft = make(damping_primary=1e-2).solve(
        TaskData(J1, v1, J2, v2)
    )  # damping handles it directly
    assert np.all(np.isfinite(q_soft))


# ------------------------------------------------------------------ build / status / config


def test_build_is_separate_from_solve_and_inspectable() -> None:
    rng = np.random.default_rng(51)
    J1, v1, J2, v2 = random_tasks(rng)
    s = make()
    lb, ub = np.full(N, -10.0), np.full(N, 10.0)
    pb = s.build_problem(TaskData(J1, v1, J2, v2, lb=lb, ub=ub))
    assert isinstance(pb, RedundancyProblem)
    assert pb.P.shape == (N, N) and pb.A is J1 and pb.b is v1 and pb.x_map is None
    assert np.allclose(pb.P, pb.P.T)
    assert "two-level" in repr(pb)
    assert s.status() is None and s.dump_status(file=None).endswith("no solve yet")
    q = s.solve_problem(pb)
    sol = qpsolvers.solve_problem(pb.to_qpsolvers(), solver="daqp")
    np.testing.assert_allclose(q, sol.x, atol=1e-12)
    np.testing.assert_allclose(q, s.solve(TaskData(J1, v1, J2, v2, lb=lb, ub=ub)), atol=1e-12)
    soft = make(damping_primary=0.1).build_problem(TaskData(J1, v1, J2, v2, lb=lb, ub=ub))
    assert soft.formulation == "two-level-soft" and soft.x_map is not None
    assert soft.G.shape == (2 * N, N) and soft.lb is None


def test_status_and_dump_status() -> None:
    rng = np.random.default_rng(52)
    J1, v1, J2, v2 = random_tasks(rng, "robot")
    s = make()
    q_cf = s.closed_form(TaskData(J1, v1, J2, v2))
    cap = 0.8 * np.max(np.abs(q_cf))
    s.solve(TaskData(J1, v1, J2, v2, lb=np.full(N, -cap), ub=np.full(N, cap)))
    st = _status(s)
    assert st.backend == "daqp" and st.solver == "qp" and not st.fallback_used
    assert st.primary_residual < 1e-9 and st.secondary_residual > 0.0
    assert st.at_lower or st.at_upper
    assert st.solve_time_us > 0.0 and st.build_time_us > 0.0
    assert st.q_dot_max == pytest.approx(cap)
    buf = io.StringIO()
    text = s.dump_status(file=buf)
    assert buf.getvalue().strip() == text
    for label in ("CoM/feet task residual", "fist task residual", "m/s", "rad/s", "daqp"):
        assert label in text
    assert str(list(st.at_upper)) in text
    assert "RedundancySolver(n=21" in repr(s)


def test_paper_weights_from_mask() -> None:
    cfg = RedundancyConfig.from_right_arm_mask(ARM)
    mob = np.asarray(cfg.mobility_primary)
    cost = np.asarray(cfg.cost_secondary)
    assert (PAPER_ARM_MOBILITY, PAPER_BODY_MOBILITY) == (0.01, 1.0)
    assert (PAPER_BODY_COST, PAPER_ARM_COST) == (3.0, 1.0)
    assert np.all(mob[ARM] == 0.01) and np.all(mob[~ARM] == 1.0)
    assert np.all(cost[~ARM] == 3.0) and np.all(cost[ARM] == 1.0)
    assert cfg.n_joints == N and cfg.damping_primary == 0.0 and cfg.damping_secondary == 1e-2
    assert cfg.solver == "qp" and cfg.qp_backend == "daqp" and cfg.on_failure == "raise"
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.solver = "closed_form"  # type: ignore[misc]
    hash(cfg)  # tuples inside: usable as a key, serialisable
    full = RedundancyConfig(mobility_primary=mob, cost_secondary=cost)
    assert full == cfg


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"mobility_primary": [1.0] * N, "cost_secondary": [1.0] * (N - 1)}, "cost_secondary"),
        ({"mobility_primary": [1.0] * (N - 1) + [0.0], "cost_secondary": [1.0] * N}, "mobility"),
        ({"mobility_primary": [1.0] * (N - 1) + [np.nan], "cost_secondary": [1.0] * N}, "mob"),
        ({"mobility_primary": [[1.0] * N], "cost_secondary": [1.0] * N}, "mobility_primary"),
        ({"damping_primary": -1.0}, "damping_primary"),
        ({"damping_secondary": math.inf}, "damping_secondary"),
        ({"damping_secondary": 0.0}, "damping_secondary"),  # the QP needs it > 0
        ({"solver": "pinv"}, "solver"),
        ({"qp_backend": "no_such_solver"}, "qp_backend"),
        ({"on_failure": "ignore"}, "on_failure"),
        ({"fallback_damping": 0.0}, "fallback_damping"),
        ({"feasibility_tolerance": -1e-6}, "feasibility_tolerance"),
        ({"equality_weight": 0.0}, "equality_weight"),
    ],
)
def test_config_validation(kwargs: dict, field: str) -> None:
    base = {"mobility_primary": [1.0] * N, "cost_secondary": [1.0] * N}
    with pytest.raises(ConfigError, match=field) as err:
        RedundancyConfig(**{**base, **kwargs})
    assert isinstance(err.value, ValueError)
    assert "allowed" in str(err.value)


def test_config_accepts_undamped_closed_form_and_rejects_bad_masks() -> None:
    cfg = RedundancyConfig.from_right_arm_mask(ARM, solver="closed_form", damping_secondary=0.0)
    assert cfg.damping_secondary == 0.0
    for bad in (np.zeros(N, dtype=bool), np.ones((2, N), dtype=bool), [0, 1, 1]):
        with pytest.raises(ConfigError):
            RedundancyConfig.from_right_arm_mask(bad)


def test_task_input_validation() -> None:
    rng = np.random.default_rng(53)
    J1, v1, J2, v2 = random_tasks(rng)
    s = make()
    bad_J1 = J1.copy()
    bad_J1[2, 3] = np.nan
    cases = [
        ((J1[:, :-1], v1), {}),
        ((J1, v1[:-1]), {}),
        ((bad_J1, v1), {}),
        ((J1, v1, J2), {}),
        ((J1, v1, J2, v2), {"lb": np.zeros(N - 1)}),
        ((J1, v1, J2, v2), {"G": np.zeros((2, N))}),
        ((np.vstack([J1, J1]), np.concatenate([v1, v1])), {}),
    ]
    for args, kw in cases:
        with pytest.raises(TaskInputError):
            s.solve(TaskData(*args, **kw))
    # infinite bounds are allowed (no limit), NaN bounds are not
    q = s.solve(TaskData(J1, v1, J2, v2, lb=np.full(N, -np.inf), ub=np.full(N, np.inf)))
    assert np.all(np.isfinite(q))
    with pytest.raises(TaskInputError):
        s.solve(TaskData(J1, v1, J2, v2, lb=np.full(N, np.nan)))


def test_task_data_is_validated_once_and_typed() -> None:
    """A TaskData validates when built (its arrays are floats of checked shapes); the solver
    takes only a TaskData of its own joint count, and says how to build one."""
    rng = np.random.default_rng(57)
    J1, v1, J2, v2 = random_tasks(rng)
    t = TaskData(J1.tolist(), list(v1), J2, v2, ub=np.full(N, 1.0))
    assert t.n == N and isinstance(t.J1, np.ndarray) and t.J1.dtype == float
    np.testing.assert_array_equal(t.J1, J1)
    s = make()
    np.testing.assert_array_equal(s.solve(t), s.solve(TaskData(J1, v1, J2, v2, ub=np.ones(N))))
    with pytest.raises(TypeError, match=r"TaskData\(J1, v1"):
        s.solve(J1)  # type: ignore[arg-type]
    with pytest.raises(TaskInputError, match="1 joint columns; this solver's config has 21"):
        s.closed_form(TaskData(np.ones((1, 1)), [0.0]))
    with pytest.raises(TaskInputError, match="both J2 and v2"):
        TaskData(J1, v1, J2)
    with pytest.raises(TaskInputError, match=r"J1 has shape \(21,\)"):
        TaskData(J1[0], v1)


def test_qp_options_override_backend_defaults() -> None:
    cfg = RedundancyConfig.from_right_arm_mask(ARM, qp_backend="osqp", qp_options={"eps_abs": 1e-3})
    opts = cfg.backend_options()
    assert opts["eps_abs"] == 1e-3 and opts.get("polishing", opts.get("polish")) is True
    if "osqp" in BACKENDS:
        rng = np.random.default_rng(54)
        J1, v1, J2, v2 = random_tasks(rng)
        s = RedundancySolver(cfg)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            q = s.solve(TaskData(J1, v1, J2, v2))
        assert np.all(np.isfinite(q))
