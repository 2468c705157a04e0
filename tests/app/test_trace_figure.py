"""The traces figure's verdict line says what the outcome says."""

from __future__ import annotations

import numpy as np
from hoapcom.sim.outcome import Outcome
from hoapcom.sim.trace import EpisodeTrace, MonitorRecord, RecordedEpisode

from hoapcom.app.trace_figure import trace_verdict


def _recorded(outcome: Outcome, t_last: float, recovery: float = 1.0) -> RecordedEpisode:
    z = np.zeros(3)
    mon = MonitorRecord(
        t_last, z, 0.0, np.zeros(2), z, z, z, np.zeros(21), z, np.array([0, 0, 0, 1.0])
    )
    return RecordedEpisode(
        trace=EpisodeTrace(monitors=[mon]),
        transitions=[],
        outcome=outcome,
        polygon=np.zeros((4, 2)),
        com0=z,
        episode_length=4.5,
        recovery_time=recovery,
        max_foot_tilt_deg=2.0,
        fall_margin=0.03,
    )


def test_standing_hit() -> None:
    o = Outcome(momentum=0.0871, hit=True, hit_time=3.83)
    assert trace_verdict(_recorded(o, 5.5)) == (
        "ball momentum 0.0871 kg m/s, hit at 3.830 s; stood through the 1 s stand"
    )


def test_a_fall_in_the_stand_and_one_in_the_episode() -> None:
    o = Outcome(momentum=0.09, hit=True, hit_time=3.8, fell=True, fell_in_recovery=True)
    assert trace_verdict(_recorded(o, 4.92)).endswith(
        "fell at t = 4.92 s, in the stand after the episode"
    )
    o = Outcome(hit=False, fell=True)
    assert trace_verdict(_recorded(o, 3.2, 0.0)) == (
        "ball momentum 0.0000 kg m/s, no hit; fell at t = 3.20 s, in the episode"
    )
    o = Outcome(jumped=True)
    assert "jumped at t = 3.20 s" in trace_verdict(_recorded(o, 3.2, 0.0))
