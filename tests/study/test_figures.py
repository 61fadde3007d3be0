"""Figures 6-8 read alone: the seed in the title, a legend entry saying where an episode
was terminated, one unit per axis, distinct styles, the end of each episode marked."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest

from crowrow_env.study import figures


def _trace(n: int, terminated: bool, offset: float) -> dict[str, np.ndarray]:
    t = np.arange(n) * 0.01
    feats = np.column_stack([offset + 10 * np.cos(t), 200 + t, 0.1 * np.sin(t), np.ones(n)])
    return {"t": t, "x": 1.5 * t, "y": offset + 0.1 * np.sin(t), "theta": 0.05 * np.cos(t),
            "features_measured": feats, "v": np.full(n, 1.5), "omega": 0.1 * np.sin(t),
            "omega_L": 7.5 + np.sin(t), "omega_R": 7.5 - np.sin(t),
            "cross_track_error": offset + 0.1 * np.sin(t) - 0.0,
            "terminated": np.array([float(terminated)])}


@pytest.fixture()
def captured(monkeypatch: pytest.MonkeyPatch) -> list[plt.Figure]:
    figs: list[plt.Figure] = []
    monkeypatch.setattr(figures, "_save", lambda fig, path: figs.append(fig))
    return figs


TRACES = {"IBVS": _trace(180, True, 0.3), "RIBVS": _trace(1000, False, 0.0),
          "UVC": _trace(1000, False, -0.1)}


@pytest.mark.parametrize("draw", [
    lambda: figures.fig6(TRACES, 480, Path("unused"), seed=1000000),
    lambda: figures.fig7(TRACES, Path("unused"), seed=1000000),
    lambda: figures.fig8(TRACES, Path("unused"), seed=1000000),
])
def test_each_figure_names_its_seed_and_the_terminated_episode(draw, captured) -> None:  # noqa: ANN001
    draw()
    (fig,) = captured
    assert "seed 1000000" in fig._suptitle.get_text()
    (legend,) = fig.legends
    labels = [t.get_text() for t in legend.get_texts()]
    assert "IBVS (terminated at 1.8 s)" in labels and "RIBVS" in labels and "UVC" in labels
    for ax in fig.axes:
        ylabel = ax.get_ylabel()
        assert ylabel.count("(") == 1, ylabel  # one quantity, one unit per axis
        styles = {(ln.get_color(), ln.get_linestyle()) for ln in ax.get_lines()
                  if len(ln.get_xdata()) > 1
                  and ln.get_color() not in ("black", figures.ROW_COLOUR)}
        assert len(styles) == 3, (ylabel, styles)  # distinct colour and line style each
        ends = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 1
                and ln.get_marker() in ("X", "o")]
        assert len(ends) == 3, ylabel  # the end of each episode is marked
        assert sum(ln.get_marker() == "X" for ln in ends) == 1
    ibvs = [ln for ax in fig.axes for ln in ax.get_lines()
            if ln.get_color() == figures.STYLES["IBVS"]["color"] and len(ln.get_xdata()) > 1]
    assert ibvs and all(ln.get_zorder() > 3 and ln.get_linewidth() > 1.5 for ln in ibvs)
    plt.close(fig)


def test_fig7_puts_y_and_theta_on_separate_axes_and_the_row_apart_from_the_colours(
        captured) -> None:  # noqa: ANN001
    figures.fig7(TRACES, Path("unused"), seed=1)
    (fig,) = captured
    ylabels = [ax.get_ylabel() for ax in fig.axes]
    assert "y_r (m)" in ylabels and "θ_r (rad)" in ylabels
    colours = {s["color"] for s in figures.STYLES.values()} | {s["color"] for s in figures._MORE}
    assert figures.ROW_COLOUR not in colours
    plt.close(fig)


def test_fig6_right_panel_is_the_image_path_not_a_copy_of_the_left(captured) -> None:  # noqa: ANN001
    figures.fig6(TRACES, 480, Path("unused"), seed=1)
    (fig,) = captured
    xlabels = sorted(ax.get_xlabel() for ax in fig.axes)
    assert "x_v (px)" in xlabels
    ylabels = [ax.get_ylabel() for ax in fig.axes]
    assert ylabels.count("e_x (px)") == 1 and "y_v (px)" in ylabels
    plt.close(fig)


def test_figures_write_pngs(tmp_path: Path) -> None:
    figures.fig6(TRACES, 480, tmp_path / "f6.png", seed=3)
    figures.fig7(TRACES, tmp_path / "f7.png", seed=3)
    figures.fig8(TRACES, tmp_path / "f8.png", seed=3)
    for n in ("f6", "f7", "f8"):
        assert (tmp_path / f"{n}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
