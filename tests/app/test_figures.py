"""hoapcom.app.figures and the comparison figure: PDF + 300-dpi PNG, units, labels for short runs.

Every figure is drawn from rows made up here (no simulation): the checks read the matplotlib
figure as it is saved (``save_figure`` wrapped) and the files it writes.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hoapcom.learn import GaussianBasis, LearnerConfig
from matplotlib.ticker import MaxNLocator
from PIL import Image

from hoapcom.app import compare, figures, plotting
from hoapcom.app.config import RunConfig

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def saved(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """The figures as they are saved (the plot functions close them afterwards)."""
    figs: list[Any] = []
    real = figures.save_figure

    def keep(fig: Any, path: Any) -> tuple[Path, Path]:
        figs.append(fig)
        return real(fig, path)

    monkeypatch.setattr(figures, "save_figure", keep)
    monkeypatch.setattr(compare, "save_figure", keep)
    return figs


def _texts(fig: Any) -> list[str]:
    """Every title, axis label and legend entry of a figure (colour bars included)."""
    out = [fig._suptitle.get_text()] if fig._suptitle is not None else []
    for ax in fig.axes:
        out += [ax.get_title(), ax.get_xlabel(), ax.get_ylabel()]
        leg = ax.get_legend()
        if leg is not None:
            out += [t.get_text() for t in leg.get_texts()]
    return [t for t in out if t]


def _assert_paper_ready(fig: Any, png: Path) -> None:
    """PNG (300 dpi) and PDF with the same stem; no figure numbers or box units in the text."""
    pdf = png.with_suffix(".pdf")
    assert png.suffix == ".png" and png.read_bytes()[:8] == PNG_MAGIC
    assert pdf.read_bytes()[:5] == b"%PDF-"
    dpi = Image.open(png).info["dpi"]
    assert dpi[0] == pytest.approx(300, abs=0.5)
    for text in _texts(fig):
        assert "Fig." not in text and "box units" not in text, text
        assert " mu " not in f" {text} ", text


def _is_integer(axis: Any) -> bool:
    loc = axis.get_major_locator()
    return isinstance(loc, MaxNLocator) and loc._integer


def _rows(n: int, seeds: tuple[int, ...] = (0, 1)) -> list[dict[str, Any]]:
    rng = np.random.default_rng(1)
    return [
        {"seed": s, "episode": e, "momentum": 0.04 + 0.01 * rng.random(), "return": rng.random()}
        for s in seeds
        for e in range(n)
    ]


def test_plot_window_adapts_to_the_run_length() -> None:
    assert plotting.plot_window(50, 4) == 1  # raw episodes
    assert plotting.plot_window(50, 8) == 2
    assert plotting.plot_window(50, 100) == 25
    assert plotting.plot_window(50, 3000) == 50
    assert plotting.plot_window(1, 3000) == 1
    assert plotting.average_label(1) == "per episode"
    assert plotting.average_label(50) == "50-episode moving average"


def test_save_figure_writes_pdf_and_300_dpi_png_of_one_stem(tmp_path: Path) -> None:
    plt = plotting.pyplot()
    fig, _ = plt.subplots()
    for given in ("a.png", "a.pdf", "a"):
        png, pdf = plotting.save_figure(fig, tmp_path / "sub" / given)
        assert (png.name, pdf.name) == ("a.png", "a.pdf")
        assert png.read_bytes()[:8] == PNG_MAGIC and pdf.read_bytes()[:5] == b"%PDF-"
    plt.close(fig)


def test_four_episode_learning_curve_claims_no_50_episode_window(
    tmp_path: Path, saved: list[Any]
) -> None:
    png = figures.plot_learning_curve(
        _rows(4), tmp_path / "learning_curve.png", window=50, baseline=0.037, learned={0: 0.05}
    )
    assert png == tmp_path / "learning_curve.png"
    (fig,) = saved
    _assert_paper_ready(fig, png)
    texts = " | ".join(_texts(fig))
    assert "50-episode" not in texts and "moving average" not in texts
    assert "per episode" in fig.axes[0].get_title()
    assert fig.axes[0].get_ylabel() == "ball momentum [kg m/s]"
    assert fig.axes[1].get_ylabel() == "episode return [m]"
    assert _is_integer(fig.axes[1].xaxis)


def test_long_learning_curve_keeps_the_runs_window(tmp_path: Path, saved: list[Any]) -> None:
    figures.plot_learning_curve(_rows(300, (0,)), tmp_path / "lc.png", window=50, paper=None)
    assert "50-episode moving average" in saved[0].axes[0].get_title()


def test_policy_curve_units_integer_ticks_and_files(tmp_path: Path, saved: list[Any]) -> None:
    evals = [
        {"seed": s, "episode": 10 * g, "momentum": 0.04 + 0.002 * g, "fell": g == 2, "jumped": 0}
        for s in (0, 1)
        for g in range(4)
    ]
    png = figures.plot_policy_curve(evals, tmp_path / "curve.png", baseline=0.037)
    _assert_paper_ready(saved[0], png)
    ax = saved[0].axes[0]
    assert "[kg m/s]" in ax.get_ylabel() and _is_integer(ax.xaxis)


def test_policy_map_in_physical_units(tmp_path: Path, saved: list[Any]) -> None:
    cfg = LearnerConfig()
    theta = np.random.default_rng(0).normal(0.0, 0.05, GaussianBasis.from_config(cfg).n_features)
    traj = {"t": [0.5, 1.0, 2.0, 3.5], "com_x_m": [0.0, 0.002, -0.004, 0.01]}
    png = figures.plot_policy_map(
        cfg, theta, (-0.047, 0.047), tmp_path / "map.png", trajectory=traj
    )
    fig = saved[0]
    _assert_paper_ready(fig, png)
    ax, cbar = fig.axes[0], fig.axes[1]
    assert ax.get_xlabel() == "t [s]" and ax.get_ylabel().endswith("[cm]")
    assert cbar.get_ylabel() == "mean target CoM x velocity [m/s]"
    assert len(fig.axes) == 2  # no secondary axis in the learner's box units
    line = ax.get_lines()[0]  # the trajectory, in cm
    np.testing.assert_allclose(line.get_ydata(), [0.0, 0.2, -0.4, 1.0])


def test_trajectory_figure(tmp_path: Path, saved: list[Any]) -> None:
    traj = {
        "t": [0.5 + 0.05 * k for k in range(8)],
        "com_x_m": [0.001 * k for k in range(8)],
        "action": [None, None, 0.04, 0.04, 0.04, None, None, None],
        "reward": [0.0] * 6 + [0.3, 0.35],
    }
    png = figures.plot_trajectory(traj, tmp_path / "traj", punch_start=0.6)
    assert png == tmp_path / "traj.png"
    fig = saved[0]
    _assert_paper_ready(fig, png)
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels == ["CoM x [cm]", "target CoM x\nvelocity [m/s]", "step reward [m]"]
    assert fig.axes[2].get_xlabel() == "t [s]"


def _fake_run(root: Path, n_episodes: int) -> Path:
    """A finished actor-critic run folder, as far as compare.plot_curves reads one."""
    run = root / f"run{n_episodes}"
    (run / "seed_0").mkdir(parents=True)
    (run / "config.json").write_text(json.dumps(RunConfig().to_dict()))
    lines = ["seed,episode,momentum"] + [f"0,{e},{0.04 + 0.001 * e}" for e in range(n_episodes)]
    (run / "seed_0" / "metrics.csv").write_text("\n".join(lines) + "\n")
    final = {"episode": n_episodes, "outcome": {"momentum": 0.05, "fell": False}}
    (run / "seed_0" / "final_eval.json").write_text(json.dumps(final))
    return run


def test_comparison_figure_of_a_four_episode_run(tmp_path: Path, saved: list[Any]) -> None:
    runs = [_fake_run(tmp_path, 4), _fake_run(tmp_path, 400)]
    rows = [
        {"learner": "actor_critic", "basis": "10 x 10", "seeds": [0], "baseline_momentum": 0.037}
    ] * 2
    written = compare.plot_curves(runs, rows, tmp_path / "out" / "learning_curves")
    assert [p.name for p in written] == ["learning_curves.png", "learning_curves.pdf"]
    fig = saved[0]
    _assert_paper_ready(fig, written[0])
    short, long = fig.axes[0].get_title(), fig.axes[1].get_title()
    assert "50-episode" not in short and "per episode" in short
    assert "50-episode moving average" in long
    assert all(_is_integer(ax.xaxis) for ax in fig.axes)
    assert "[-]" in fig.axes[0].get_ylabel()
    assert not math.isnan(fig.axes[0].get_lines()[0].get_ydata()[0])


def test_tradeoff_figure_places_each_policy_at_its_held_out_share(
    tmp_path: Path, saved: list[Any]
) -> None:
    held = {"worlds": 50, "plays": 250, "standing": 200, "ratio_mean": 2.1}
    rows = [
        {"learner": "cmaes", "seeds": [0, 1], "ratio_mean": 2.48, "held_out": held,
         "best_standing_play": {"ratio_mean": 2.5, "held_out": None}},
        {"learner": "pgpe", "seeds": [0, 1], "ratio_mean": 1.83, "held_out": None},
    ]  # fmt: skip
    assert compare.plot_tradeoff([rows[1]], tmp_path / "none") == []  # nothing played
    written = compare.plot_tradeoff(rows, tmp_path / "out" / "tradeoff")
    assert [p.name for p in written] == ["tradeoff.png", "tradeoff.pdf"]
    fig = saved[0]
    _assert_paper_ready(fig, written[0])
    (ax,) = fig.axes
    nominal, link, mean = ax.get_lines()[:3]
    assert list(nominal.get_xdata()) == [80.0] and list(nominal.get_ydata()) == [2.48]
    assert list(link.get_ydata()) == [2.48, 2.1] and list(mean.get_ydata()) == [2.1]
    assert "cmaes, final" in _texts(fig) and "50 held-out worlds" in ax.get_xlabel()


def test_a_figures_png_is_a_palette_image_close_to_its_full_colour_render(tmp_path) -> None:
    import io

    import numpy as np
    from PIL import Image

    from hoapcom.app.plotting import PNG_COLOURS, PNG_DPI, pyplot, save_figure

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(4, 3))
    x = np.linspace(0, 6, 200)
    for k in range(6):
        ax.plot(x, np.sin(x + k), label=f"seed {k}")
    ax.imshow(np.outer(np.linspace(0, 1, 50), np.ones(50)), extent=(0, 6, -1, 1), alpha=0.5)
    ax.legend()
    full = io.BytesIO()
    fig.savefig(full, dpi=PNG_DPI, format="png")
    png, pdf = save_figure(fig, tmp_path / "fig")
    plt.close(fig)
    assert pdf.is_file()
    with Image.open(png) as im:
        assert im.mode == "P" and len(im.getcolors()) <= PNG_COLOURS
        small = np.asarray(im.convert("RGB"), dtype=float)
    with Image.open(full) as im:
        rgb = np.asarray(im.convert("RGB"), dtype=float)
    assert small.shape == rgb.shape
    # within a level of 255 on average, all but one pixel in a thousand within 40 (antialiasing)
    diff = np.abs(small - rgb)
    assert diff.mean() < 1.0 and np.percentile(diff, 99.9) < 40
    assert png.stat().st_size < len(full.getvalue())


def test_comparison_figures_draw_the_papers_ratio_for_punch_runs_only(
    tmp_path: Path, saved: list[Any]
) -> None:
    held = {"worlds": 50, "plays": 250, "standing": 200, "ratio_mean": 2.1}
    row = {"learner": "cmaes", "seeds": [0], "ratio_mean": 2.48, "held_out": held}
    compare.plot_tradeoff([row], tmp_path / "punch")  # a row of an older comparison: a punch
    compare.plot_tradeoff([dict(row, task="bag")], tmp_path / "bag")
    compare.plot_tradeoff([row, dict(row, task="bag")], tmp_path / "both")
    punch, bag, both = (_texts(fig) for fig in saved)
    assert "paper: 2.3x" in punch and "ball momentum / hold baseline [-]" in punch
    assert "paper: 2.3x" not in bag and "bag swing momentum / hold baseline [-]" in bag
    assert "paper: 2.3x" not in both and "score / hold baseline [-]" in both
