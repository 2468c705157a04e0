"""The training job's progress bar (tqdm): episodes done, and the latest numbers of each seed."""

from __future__ import annotations

import sys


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

    def handle(self, msg: tuple) -> None:
        kind = msg[0]
        if kind == "generation":  # an episodic learner's generation: its mean policy's play
            _, seed, gen, _episodes, population, mean, falls = msg
            self.falls += falls
            self.bar.update(population)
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
        elif kind == "episode":
            _, seed, _idx, momentum, _ret, fell, jumped = msg
            buf = self.recent.setdefault(seed, [])
            if momentum is not None:
                buf.append(float(momentum))
                del buf[: -self.window]
            self.falls += int(fell or jumped)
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
        elif kind == "baseline":
            self.baseline = msg[1]

    def write(self, text: str) -> None:
        self.bar.write(text, file=sys.stderr)

    def close(self) -> None:
        self.bar.close()
