"""The ball holder cannot be exploited: no release into an overlap, the hit needs a forward fist.

A learner once found that leaning forward before the stroke put the fist inside the (still
intangible) ball; the old rule released it when the fist *tip* crossed the surface while the fist
*box* still overlapped, and the contact spring launched the ball with the fist moving backward
(0.068 kg m/s, twice the baseline, for nothing). These checks use PyBullet's own geometry
(closest points) and the fist's velocity, independent of the holder's code path.
"""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest
from hoapcom.sim.episode import PunchEnv, run_episode


def _lean_then_drift_back(com_x: float, t: float) -> float:
    """6 mm/s forward for 3 s (2.2 cm of lean), then 5 mm/s back: the exploit's shape.

    Under the old rule (tip behind the surface) this policy scored 0.0686 kg m/s, hit at 3.62 s.
    """
    return 0.006 if t < 3.5 else -0.005


def _clearance(w, ball) -> float:
    """Signed ball-to-fist/forearm distance [m] from PyBullet's closest points (9.0: far)."""
    pts = pb.getClosestPoints(ball.body, w.body, 0.05, physicsClientId=w.client)
    return min([cp[8] for cp in pts if cp[4] in w.tool_links] or [9.0])


@pytest.fixture(scope="module")
def lean_log():
    env = PunchEnv()
    w, ball = env.world, env.task.ball
    rows: list[tuple[float, bool, float, float, float]] = []
    step = w.step

    def logged_step() -> None:
        step()
        if env.t >= env.task.config.punch_start - 0.01:
            c = w.client
            fist_vx = pb.getLinkState(
                w.body, ball._fist_link, computeLinkVelocity=1, physicsClientId=c
            )[6][0]
            ball_v = float(np.linalg.norm(pb.getBaseVelocity(ball.body, physicsClientId=c)[0]))
            rows.append((env.t, ball.released, _clearance(w, ball), fist_vx, ball_v))

    w.step = logged_step  # type: ignore[method-assign]
    try:
        _, out = run_episode(env, _lean_then_drift_back)
    finally:
        env.close()
    return rows, out


def test_the_lean_puts_the_fist_inside_the_held_ball(lean_log) -> None:
    """The case the holder must handle does occur (otherwise the checks below prove nothing)."""
    rows, out = lean_log
    assert not out.fell and not out.jumped
    assert out.com_x_max > 0.015
    assert min(r[2] for r in rows if not r[1]) < -0.005  # > 5 mm overlap while held


def test_ball_is_released_only_when_clear(lean_log) -> None:
    rows, _ = lean_log
    first = next(i for i, r in enumerate(rows) if r[1])
    # the release is decided before the tick's physics: the previous tick ended clear
    assert rows[first - 1][2] > 0.0
    assert all(r[4] < 1e-6 for r in rows[:first])  # a held ball does not move


def test_the_ball_is_hit_by_a_fist_moving_forward(lean_log) -> None:
    rows, out = lean_log
    assert out.hit
    moving = next(r for r in rows if r[4] > 1e-3)
    assert moving[3] > 0.0, f"ball set moving at t={moving[0]:.3f} s by a fist moving backward"
