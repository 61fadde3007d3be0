"""Figures 6, 7 and 8 of the paper, and the speed sweep, with matplotlib (Agg).

Each takes ``{controller name: trace}`` (one seed) with the trace arrays of
:mod:`crowrow_env.study.trace`, and writes a PNG.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from crowrow_env.study.outputs import atomic_savefig  # noqa: E402

Traces = Mapping[str, Mapping[str, NDArray]]

#: The followed row's colour in Fig. 7 (a green; no controller is drawn in green).
ROW_COLOUR = "#2ca02c"
#: Line style per known controller: IBVS thick, dashed and on top, so that a short
#: (terminated) episode stays visible; any other name takes the next of :data:`_MORE`.
STYLES: dict[str, dict[str, object]] = {
    "IBVS": {"color": "#d62728", "ls": "--", "lw": 1.8, "zorder": 4},
    "RIBVS": {"color": "#1f77b4", "ls": "-", "lw": 1.1, "zorder": 3},
    "UVC": {"color": "#ff7f0e", "ls": "-.", "lw": 1.1, "zorder": 2},
}
_MORE = ({"color": "#9467bd", "ls": ":", "lw": 1.4}, {"color": "#8c564b", "ls": "-", "lw": 1.0},
         {"color": "#e377c2", "ls": "--", "lw": 1.0}, {"color": "#7f7f7f", "ls": "-.", "lw": 1.0},
         {"color": "#17becf", "ls": ":", "lw": 1.0}, {"color": "#000000", "ls": "-", "lw": 0.8})


def _styles(names: list[str]) -> dict[str, dict[str, object]]:
    extra = iter(_MORE * (1 + len(names) // len(_MORE)))
    return {n: dict(STYLES.get(n) or next(extra)) for n in names}


def _terminated(trace: Mapping[str, NDArray]) -> bool:
    return bool(np.asarray(trace.get("terminated", [0.0])).reshape(-1)[-1] > 0.5)


def _label(name: str, trace: Mapping[str, NDArray]) -> str:
    """The legend entry: the name, and where the episode was terminated early."""
    t = np.asarray(trace["t"], float)
    if _terminated(trace) and t.size:
        return f"{name} (terminated at {t[-1]:.1f} s)"
    return name


def _plot(ax: plt.Axes, x: NDArray, y: NDArray, style: Mapping[str, object],
          terminated: bool, label: str | None = None) -> None:
    """One controller's curve, its end marked: a cross where the episode was
    terminated, a dot where it ran to its end."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ax.plot(x, y, label=label, **style)  # type: ignore[arg-type]  # style: matplotlib kwargs
    ok = np.flatnonzero(np.isfinite(x) & np.isfinite(y))
    if ok.size:
        i = ok[-1]
        ax.plot(x[i], y[i], marker="X" if terminated else "o", ms=9 if terminated else 5,
                color=style["color"], mec="black", mew=0.6, ls="none",
                zorder=float(style.get("zorder", 2)) + 1)  # type: ignore[arg-type]  # as above


def _title(fig: plt.Figure, text: str, seed: int | None) -> None:
    fig.suptitle(text + ("" if seed is None else f" (seed {seed})"), fontsize=12)


def _legend(fig: plt.Figure, ax: plt.Axes) -> None:
    """One figure-wide legend under the title, with a note on the end markers."""
    handles, labels = ax.get_legend_handles_labels()
    from matplotlib.lines import Line2D

    handles += [Line2D([], [], marker="o", color="grey", mec="black", ls="none"),
                Line2D([], [], marker="X", ms=9, color="grey", mec="black", ls="none")]
    labels += ["end of episode", "terminated"]
    fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.955),
               ncol=min(len(labels), 6), fontsize=9, frameon=False)


def _save(fig: plt.Figure, path: Path) -> None:
    """Lay out (room for the title and legend), write (PNG, 110 dpi) and close ``fig``."""
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    try:
        atomic_savefig(fig, path, dpi=110)
    finally:
        plt.close(fig)


def _masked(trace: Mapping[str, NDArray], col: int, offset: float = 0.0) -> NDArray:
    f = np.asarray(trace["features_measured"], float)
    out = f[:, col] - offset
    return np.where(f[:, 3] > 0.5, out, np.nan)


def fig6(traces: Traces, H: int, path: Path, seed: int | None = None, W: int = 640) -> None:
    """Fig. 6: the image errors over time and the path of P in the image.

    Left, one panel per unit: e_x = x_v (px), e_y = y_v - H/2 (px) and e_theta =
    theta_v (rad) against t (s), from the measured features (the paper's (a), (c), (e);
    its coordinates (b), (d), (f) are these curves offset by the targets x_v* = 0,
    y_v* = H/2, theta_v* = 0). Right: P = (x_v, y_v) in the W x H image (F_v pixels,
    origin at the image centre, y_v down), with the image border P slides along and
    its target P* = (0, H/2), the middle of the bottom row.
    """
    names = list(traces)
    st = _styles(names)
    fig = plt.figure(figsize=(12, 8))
    grid = fig.add_gridspec(3, 2, width_ratios=(1.5, 1.0))
    left = [fig.add_subplot(grid[0, 0])]
    left += [fig.add_subplot(grid[i, 0], sharex=left[0]) for i in (1, 2)]
    right = fig.add_subplot(grid[:, 1])
    specs = [(0, 0.0, "e_x (px)"), (1, H / 2, "e_y (px)"), (2, 0.0, "e_θ (rad)")]
    for name, tr in traces.items():
        term = _terminated(tr)
        for ax, (col, target, lab) in zip(left, specs):
            _plot(ax, tr["t"], _masked(tr, col, target), st[name], term,
                  _label(name, tr) if ax is left[0] else None)
            ax.set_ylabel(lab)
        _plot(right, _masked(tr, 0), _masked(tr, 1), st[name], term)
    for ax in left:
        ax.axhline(0.0, color="black", lw=0.6, zorder=1)
        ax.grid(alpha=0.3)
    left[-1].set_xlabel("t (s)")
    right.plot([-W / 2, -W / 2, W / 2, W / 2, -W / 2], [-H / 2, H / 2, H / 2, -H / 2, -H / 2],
               color="black", lw=0.8)
    right.plot([0.0], [H / 2], marker="*", ms=14, color="gold", mec="black", ls="none",
               label="target P* = (0, H/2)", zorder=6)
    right.set_xlim(-W / 2 - 20, W / 2 + 20)
    right.set_ylim(H / 2 + 20, -H / 2 - 20)  # image y_v points down
    right.set_aspect("equal")
    right.set_xlabel("x_v (px)")
    right.set_ylabel("y_v (px)")
    right.set_title("P in the image (measured)", fontsize=10)
    right.legend(fontsize=8, loc="upper right")
    right.grid(alpha=0.3)
    _title(fig, "Fig. 6: image errors (measured features) and the path of P", seed)
    _legend(fig, left[0])
    _save(fig, path)


def fig7(traces: Traces, path: Path, row_y: float | None = None,
         seed: int | None = None) -> None:
    """Fig. 7: y_r (m) and theta_r (rad) over time, each on its own axis, and the
    trajectory over the field (x, y in m) beside the followed row (at ``row_y``; by
    default y - cross-track error of the first trace, the row of a straight field)."""
    names = list(traces)
    st = _styles(names)
    fig = plt.figure(figsize=(12, 7))
    grid = fig.add_gridspec(2, 2, width_ratios=(1.0, 1.2))
    ay = fig.add_subplot(grid[0, 0])
    ath = fig.add_subplot(grid[1, 0], sharex=ay)
    axy = fig.add_subplot(grid[:, 1])
    for name, tr in traces.items():
        term = _terminated(tr)
        _plot(ay, tr["t"], tr["y"], st[name], term, _label(name, tr))
        _plot(ath, tr["t"], tr["theta"], st[name], term)
        _plot(axy, tr["x"], tr["y"], st[name], term)
    if row_y is None:
        first = next(iter(traces.values()))
        row_y = (float(np.median(np.asarray(first["y"]) - first["cross_track_error"]))
                 if "cross_track_error" in first else 0.0)
    axy.axhline(row_y, color=ROW_COLOUR, lw=5, alpha=0.35, label="followed row", zorder=1)
    ay.set_ylabel("y_r (m)")
    ath.set_ylabel("θ_r (rad)")
    ath.set_xlabel("t (s)")
    axy.set_xlabel("x (m)")
    axy.set_ylabel("y (m)")
    axy.set_title("trajectory over the field", fontsize=10)
    axy.legend(fontsize=9, loc="best")
    for ax in (ay, ath, axy):
        ax.grid(alpha=0.3)
    _title(fig, "Fig. 7: robot coordinates and trajectory", seed)
    _legend(fig, ay)
    _save(fig, path)


def fig8(traces: Traces, path: Path, seed: int | None = None) -> None:
    """Fig. 8: the inputs v (m/s) and omega (rad/s) and the wheel speeds omega_L,
    omega_R (rad/s) over time, one panel each."""
    names = list(traces)
    st = _styles(names)
    fig, ax = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    keys = ("v", "omega", "omega_L", "omega_R")
    for name, tr in traces.items():
        term = _terminated(tr)
        for i, (a, key) in enumerate(zip(ax.flat, keys)):
            _plot(a, tr["t"], tr[key], st[name], term, _label(name, tr) if i == 0 else None)
    for a, lab in zip(ax.flat, ("v (m/s)", "ω (rad/s)", "ω_L (rad/s)", "ω_R (rad/s)")):
        a.set_ylabel(lab)
        a.grid(alpha=0.3)
    for a in ax[-1]:
        a.set_xlabel("t (s)")
    _title(fig, "Fig. 8: robot inputs and wheel speeds", seed)
    _legend(fig, ax[0, 0])
    _save(fig, path)


def speed_sweep(speeds: NDArray, rmse: Mapping[str, tuple[NDArray, NDArray]],
                path: Path, success: Mapping[str, NDArray] | None = None) -> None:
    """RMSE of e_x (mean and 95% CI over seeds) against v_d, per controller
    (``rmse[name] = (means, ci)``, ``ci`` the (2, n) distances of the interval's
    [lo, hi] below and above each mean, as matplotlib's ``yerr``); with ``success``, a
    second panel of the fraction of successful episodes."""
    fig, axes = plt.subplots(1, 2 if success else 1, figsize=(11 if success else 6.5, 4.2),
                             squeeze=False)
    ax = axes[0, 0]
    for name, (mean, ci) in rmse.items():
        ax.errorbar(speeds, mean, yerr=ci, marker="o", capsize=3, label=name)
    ax.set_xlabel("v_d (m/s)")
    ax.set_ylabel("RMSE e_x (px)")
    ax.set_title("Speed sweep: RMSE of e_x")
    ax.legend()
    if success:
        ax2 = axes[0, 1]
        for name, frac in success.items():
            ax2.plot(speeds, frac, marker="o", label=name)
        ax2.set_xlabel("v_d (m/s)")
        ax2.set_ylabel("success (fraction of seeds)")
        ax2.set_ylim(-0.05, 1.05)
        ax2.set_title("Speed sweep: success")
        ax2.legend()
    _save(fig, path)
