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

Traces = Mapping[str, Mapping[str, NDArray]]



def _save(fig: plt.Figure, path: Path) -> None:
    """Lay out, write (PNG, 110 dpi) and close ``fig``."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

def _masked(trace: Mapping[str, NDArray], col: int, offset: float = 0.0) -> NDArray:
    f = np.asarray(trace["features_measured"], float)
    out = f[:, col] - offset
    return np.where(f[:, 3] > 0.5, out, np.nan)


def fig6(traces: Traces, H: int, path: Path) -> None:
    """Image errors and image coordinates over time (Fig. 6 (a)-(f))."""
    fig, ax = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    specs = [(0, 0.0, "e_x (px)", "x_v (px)"), (1, H / 2, "e_y (px)", "y_v (px)"),
             (2, 0.0, "e_θ (rad)", "θ_v (rad)")]
    for name, tr in traces.items():
        for i, (col, target, le, lc) in enumerate(specs):
            ax[i, 0].plot(tr["t"], _masked(tr, col, target), lw=0.8, label=name)
            ax[i, 1].plot(tr["t"], _masked(tr, col), lw=0.8, label=name)
            ax[i, 0].set_ylabel(le)
            ax[i, 1].set_ylabel(lc)
    for a in ax[-1]:
        a.set_xlabel("t (s)")
    ax[0, 0].legend()
    fig.suptitle("Fig. 6: image errors (left) and image coordinates (right), measured")
    _save(fig, path)


def fig7(traces: Traces, path: Path, row_y: float = 0.0) -> None:
    """Robot coordinates over time and the trajectory over the field (Fig. 7)."""
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    for name, tr in traces.items():
        line, = ax[0].plot(tr["t"], tr["y"], lw=0.9, label=f"{name} y_r")
        ax[0].plot(tr["t"], tr["theta"], lw=0.9, ls="--", color=line.get_color(),
                   label=f"{name} θ_r")
        ax[1].plot(tr["x"], tr["y"], lw=0.9, label=name)
    ax[1].axhline(row_y, color="g", lw=2, alpha=0.4, label="followed row")
    ax[0].set_xlabel("t (s)")
    ax[0].set_ylabel("y_r (m), θ_r (rad)")
    ax[1].set_xlabel("x (m)")
    ax[1].set_ylabel("y (m)")
    ax[0].legend(fontsize=7, ncol=2)
    ax[1].legend(fontsize=7)
    fig.suptitle("Fig. 7: robot coordinates and trajectory")
    _save(fig, path)


def fig8(traces: Traces, path: Path) -> None:
    """v, omega and the wheel speeds over time (Fig. 8)."""
    fig, ax = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    for name, tr in traces.items():
        ax[0, 0].plot(tr["t"], tr["v"], lw=0.8, label=name)
        ax[0, 1].plot(tr["t"], tr["omega"], lw=0.8, label=name)
        ax[1, 0].plot(tr["t"], tr["omega_L"], lw=0.8, label=name)
        ax[1, 1].plot(tr["t"], tr["omega_R"], lw=0.8, label=name)
    for a, lab in zip(ax.flat, ("v (m/s)", "ω (rad/s)", "ω_L (rad/s)", "ω_R (rad/s)")):
        a.set_ylabel(lab)
    for a in ax[-1]:
        a.set_xlabel("t (s)")
    ax[0, 0].legend()
    fig.suptitle("Fig. 8: robot inputs and wheel speeds")
    _save(fig, path)


def speed_sweep(speeds: NDArray, rmse: Mapping[str, tuple[NDArray, NDArray]],
                path: Path, success: Mapping[str, NDArray] | None = None) -> None:
    """RMSE of e_x (mean and 95% CI over seeds) against v_d, per controller; with
    ``success``, a second panel of the fraction of successful episodes."""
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
