"""The training job's progress bar (tqdm): episodes done, and the latest numbers of each seed."""

from __future__ import annotations

import sys

from hoapcom.app.events import BaselinePlayed, EpisodeDone, GenerationDone, ProgressEvent


class Progress:
    """tqdm bar over all episodes of all seeds, with the running ball momentum."""

    def __init__(self, total: int, initial: int, enabled: bool, window: int) -> None:
        from tqdm import tqdm

        self.window = window
        self.recent: dict[int, list[float]] = {}
        self.falls = 0
        self.baseline: float | None = None
        self.bar = tqdm(
            total=total,
            initial=initial,
            unit="ep",
            disable=not enabled,
            dynamic_ncols=True,
            smoothing=0.05,
            desc="training",
        )

    def handle(self, event: ProgressEvent) -> None:
        """Show one event of the run (:mod:`hoapcom.app.events`)."""
        if isinstance(event, GenerationDone):  # an episodic learner's: its mean policy's play
            mean, seed, gen = event.mean_outcome, event.seed, event.generation
            self.falls += event.falls
            self.bar.update(event.population)
            m = mean.get("momentum")
            stood = not (mean.get("fell") or mean.get("jumped"))
            post = {
                "mean policy": "-"
                if m is None
                else f"{m:.4f} kg m/s"
                + (f" ({m / self.baseline:.2f}x)" if self.baseline else "")
                + ("" if stood else " falls"),
                "seed": seed,
                "gen": gen,
                "fall/jump": self.falls,
            }
            self.bar.set_postfix(post, refresh=False)
        elif isinstance(event, EpisodeDone):
            seed, momentum = event.seed, event.momentum
            buf = self.recent.setdefault(seed, [])
            if momentum is not None:
                buf.append(float(momentum))
                del buf[: -self.window]
            self.falls += int(event.fell or event.jumped)
            self.bar.update(1)
            means = [sum(b) / len(b) for b in self.recent.values() if b]
            post = {
                "p": f"{sum(means) / len(means):.4f} kg m/s" if means else "-",
                "last": f"s{seed} {momentum:.4f}" if momentum is not None else "-",
                "fall/jump": self.falls,
            }
            if self.baseline:
                post["hold"] = f"{self.baseline:.4f}"
            self.bar.set_postfix(post, refresh=False)
        elif isinstance(event, BaselinePlayed):
            self.baseline = event.momentum

    def write(self, text: str) -> None:
        self.bar.write(text, file=sys.stderr)

    def close(self) -> None:
        self.bar.close()
