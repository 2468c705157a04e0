"""The run's progress events: typed, picklable (worker queues, Ray), shown by the progress bar."""

from __future__ import annotations

import pickle

from hoapcom.app.events import BaselinePlayed, EpisodeDone, GenerationDone, SeedStarted
from hoapcom.app.progress import Progress


def test_events_survive_a_trip_between_processes() -> None:
    events = [
        SeedStarted(3, 120),
        EpisodeDone(3, 120, 0.051, 12.5, False, True),
        GenerationDone(1, 7, 112, 16, {"momentum": 0.08, "fell": False}, 2),
        BaselinePlayed(0.0348),
    ]
    assert [pickle.loads(pickle.dumps(e)) for e in events] == events


def test_the_bar_counts_episodes_falls_and_shows_the_ratio() -> None:
    bar = Progress(total=100, initial=0, enabled=True, window=2)
    try:
        bar.handle(BaselinePlayed(0.04))
        bar.handle(SeedStarted(0, 0))  # nothing to show
        bar.handle(EpisodeDone(0, 0, 0.05, 1.0, False, False))
        bar.handle(EpisodeDone(0, 1, None, -5.0, True, False))
        bar.handle(EpisodeDone(0, 2, 0.07, 1.0, False, False))
        bar.handle(EpisodeDone(0, 3, 0.09, 1.0, False, False))
        assert bar.bar.n == 4 and bar.falls == 1
        assert bar.recent[0] == [0.07, 0.09]  # the window's last two measured momenta
        bar.handle(GenerationDone(1, 0, 16, 16, {"momentum": 0.08, "jumped": True}, 3))
        assert bar.bar.n == 20 and bar.falls == 4 and bar.baseline == 0.04
    finally:
        bar.close()
