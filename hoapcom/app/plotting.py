"""matplotlib for the jobs' figures: the file-only Agg backend, the PNG + PDF writer and the
axis helpers every figure shares."""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = [
    "PNG_COLOURS",
    "PNG_DPI",
    "average_label",
    "integer_ticks",
    "plot_window",
    "pyplot",
    "save_figure",
    "shrink_png",
]

#: resolution of the PNG copy of every figure (the PDF is vector)
PNG_DPI = 300
#: the PNG's palette: a line figure at 300 dpi needs no more, at a third of the file's size
PNG_COLOURS = 256


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg backend (figures go to files; no display is needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, path: str | Path) -> tuple[Path, Path]:
    """Write ``fig`` as ``STEM.png`` (:data:`PNG_DPI`) and ``STEM.pdf``; returns (png, pdf).

    ``path`` may end in ``.png`` or ``.pdf`` (either gives the stem) or be the stem itself.
    The folder is created; the figure is not closed.
    """
    path = Path(path)
    stem = path.with_suffix("") if path.suffix.lower() in (".png", ".pdf") else path
    png, pdf = stem.with_name(stem.name + ".png"), stem.with_name(stem.name + ".pdf")
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=PNG_DPI)
    shrink_png(png)
    fig.savefig(pdf)
    return png, pdf


def shrink_png(path: str | Path) -> Path:
    """Rewrite the opaque PNG ``path`` with a palette of :data:`PNG_COLOURS` colours (median
    cut, no dithering: flat fills stay flat; about 0.25 s for a 300-dpi figure); returns it."""
    from PIL import Image

    path = Path(path)
    with Image.open(path) as im:
        rgb = im.convert("RGB")
    pal = rgb.quantize(
        colors=PNG_COLOURS, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE
    )
    dpi = (PNG_DPI, PNG_DPI)
    pal.save(path, format="PNG", dpi=dpi)
    return path


def integer_ticks(axis: Any) -> None:
    """Ticks on whole numbers only (episodes, generations) on a matplotlib ``axis``."""
    from matplotlib.ticker import MaxNLocator

    axis.set_major_locator(MaxNLocator(integer=True))


def plot_window(window: int, n_episodes: int) -> int:
    """The moving-average window a curve of ``n_episodes`` is drawn with.

    ``window`` (the run's ``moving_average_window``), but at most a quarter of the run so that
    the curve keeps its shape; 1 (the raw episodes, no average) when that is below 2.
    """
    w = min(int(window), int(n_episodes) // 4)
    return w if w >= 2 else 1


def average_label(window: int) -> str:
    """What a curve drawn with :func:`plot_window`'s ``window`` shows, for a title."""
    return "per episode" if window <= 1 else f"{window}-episode moving average"
